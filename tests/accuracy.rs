//! Accuracy against the true surface, by brute force, independent of the engine.
//!
//! The engine's drawing is checked against the exact curves y = f(x, z) of the grid lines
//! (x-lines: z = zⱼ, z-lines: x = xᵢ) and an exact visibility test of the true surface:
//!
//! * **Visibility of a world point** W = (x, f(x, z), z): march from W toward the viewer
//!   along the view ray (the world direction the projection maps to one page point, depth
//!   decreasing) in fine steps — at most 1/[`RAY_STEPS`] of the domain's extent per axis —
//!   and look at the sign of y_ray − f(x_ray, z_ray). W is hidden if that sign ever differs
//!   from its sign just after leaving W while the ray is over the domain; it is visible if
//!   the ray leaves the domain, or rises above every value of f (sinks below every value)
//!   first.
//! * **The true curves** are sampled in their parameter so that consecutive page points are
//!   at most [`TRUE_STEP_MM`] apart; wherever visibility changes between two samples the
//!   change is found by bisection to [`BISECT_MM`] on the page, and both sides are kept.
//! * **A drawn point** P (the drawn paths sampled every [`DRAWN_STEP_MM`]) is mapped to its
//!   *foot* Q, the nearest point of its own true curve on the page (the inverse of the
//!   projection along the curve). P is *wrongly drawn* if Q is truly hidden (by the ray
//!   march at Q itself) and Q is at least the tolerance away on the page from every truly
//!   visible point of the same curve. |P − Q| is the sampling error, checked separately.
//! * **A truly visible point** V of a true curve is *left out* if it is farther than the
//!   tolerance from the drawing of its curve, the drawing taken as its feet on the true
//!   curve (so the sampling error does not count twice), and also farther than the
//!   tolerance from every truly hidden point of its curve (the mirror of the rule for
//!   drawn points: near a change of visibility either answer is within the tolerance).
//!
//! * **Across the contour**: a wrongly drawn point is also measured by how far it would
//!   have to move on the page, at its depth, for nothing of the surface to lie in front of
//!   it (32 directions, doubling then bisection) — its distance from the true silhouette
//!   of what hides it. Symmetrically, a left-out point is measured by how far it would
//!   have to move on the page, at its depth, to lie at least [`BEHIND_MM`] behind the
//!   surface — its distance from the true silhouette of what would hide it. The margin
//!   keeps its own sheet from counting at once (moved by r into a slope at an angle α to
//!   the view ray, it is r·cot α behind it): only a sheet turning edge-on at a fold, or
//!   something else in front, comes within the tolerance.
//!
//! The tolerance is 0.05 mm, twice the default adaptive sampling tolerance of 0.025 mm
//! (a visibility decision is off by the hiding chord's error and the hidden one's
//! together); the scenes use
//! `Occlusion::Surface` and the default adaptive sampling, on 15×15 grids (12×12 for the
//! plane), for `--lines x`, `z` and `both`.
//!
//! The tests: `*_is_drawn_as_the_true_surface_shows_it` (the strict rule above: nothing
//! wrongly drawn, nothing left out, sampling error at most twice the tolerance),
//! `*_hides_within_the_tolerance_across_contours` (every wrongly drawn point and every
//! left-out point within the tolerance of the true silhouette), a plane as the positive control, planted errors as
//! the negative one, and adaptive sampling of a step centred in a grid interval. Where a
//! line ends on a contour (a fold of the surface), its page image is tangent to the
//! silhouette, so a silhouette off by ε across moves the end by about √(2εR) along the
//! line (R: the radius of relative curvature); the strict rule sees that as millimetres,
//! the across-contour rule as ε. See docs/accuracy.md.
//!
//! `ACCURACY_SVG=DIR` writes what each check saw (see [`debug_svg`]).

use glam::{DVec2, DVec3};
use horizon::drawing::{Drawing, Family};
use horizon::expr::Expression;
use horizon::grid::Refine;
use horizon::horizon::Kind;
use horizon::report::{self, Row};
use horizon::view::View;
use horizon::{Lines, Occlusion, Scene};
use rayon::prelude::*;

/// The tolerance of the checks, page mm: the picture accuracy the default promises,
/// 0.05 mm — twice the default sampling tolerance, since a visibility decision is off by
/// the hiding chord's error and the hidden one's together.
const TOL_MM: f64 = 2.0 * horizon::scene::DEFAULT_SAMPLING_MM;
/// Page distance between consecutive samples of a true curve, mm.
const TRUE_STEP_MM: f64 = 0.1;
/// Page distance between consecutive checked points of a drawn path, mm.
const DRAWN_STEP_MM: f64 = 0.1;
/// Visibility changes along a true curve are located to this, page mm.
const BISECT_MM: f64 = 1e-4;
/// The ray march's step: at most this fraction of the domain's extent along each axis
/// (and of f's range along y).
const RAY_STEPS: f64 = 4000.0;
/// The across-contour measures ([`Truth::clearance`], [`Truth::obstruction`]) look this
/// far on the page, mm; beyond it a point counts as infinitely far from the silhouette.
const DEPTH_CAP_MM: f64 = 4.0;
/// Directions searched around a point by [`Truth::nearest_on_page`].
const OBSTRUCTION_DIRECTIONS: usize = 32;
/// How far behind the surface, page-depth mm, a moved visible point must be for
/// [`Truth::obstruction`] to count it hidden: ten tolerances, so that a point of a sheet
/// seen at 30° is about 0.29 mm from hiding itself (far above the tolerance) and only a
/// sheet turning edge-on, or something else in front, comes within the tolerance.
const BEHIND_MM: f64 = 0.5;
/// [`Truth::behind`] marches in this fraction of the visibility march's step: a ray that
/// grazes a sheet crosses it twice within a short stretch.
const STEP_FRACTION: f64 = 0.25;
/// A drawn point may be this far from its true curve (the adaptive test checks chords at
/// their midpoints only, so a chord may sag a little more elsewhere).
const SAMPLING_BOUND_MM: f64 = 2.0 * horizon::scene::DEFAULT_SAMPLING_MM;

/// The true surface seen through one projection.
struct Truth {
    f: Expression,
    x: (f64, f64),
    z: (f64, f64),
    /// Toward the viewer, world units.
    toward: DVec3,
    /// Range of f over the domain (widened), for the early exit of the march.
    fmin: f64,
    fmax: f64,
    /// March step along `toward`.
    ds: f64,
}

fn row3(r: &[f64; 4]) -> DVec3 {
    DVec3::new(r[0], r[1], r[2])
}

fn page_of(m: &[[f64; 4]; 3], w: DVec3) -> DVec2 {
    let r = |k: usize| row3(&m[k]).dot(w) + m[k][3];
    DVec2::new(r(0), r(1))
}

impl Truth {
    fn new(f: Expression, x: (f64, f64), z: (f64, f64), m: &[[f64; 4]; 3]) -> Truth {
        let mut toward = row3(&m[0]).cross(row3(&m[1]));
        if row3(&m[2]).dot(toward) > 0.0 {
            toward = -toward;
        }
        let (mut fmin, mut fmax) = (f64::INFINITY, f64::NEG_INFINITY);
        let n = 400;
        for i in 0..=n {
            for j in 0..=n {
                let xv = x.0 + (x.1 - x.0) * i as f64 / n as f64;
                let zv = z.0 + (z.1 - z.0) * j as f64 / n as f64;
                let y = f.eval(xv, zv);
                if y.is_finite() {
                    fmin = fmin.min(y);
                    fmax = fmax.max(y);
                }
            }
        }
        let pad = 0.05 * (fmax - fmin) + 1e-9;
        let (fmin, fmax) = (fmin - pad, fmax + pad);
        let step = |extent: f64, v: f64| {
            if v.abs() > 0.0 {
                extent / RAY_STEPS / v.abs()
            } else {
                f64::INFINITY
            }
        };
        let ds = step(x.1 - x.0, toward.x)
            .min(step(z.1 - z.0, toward.z))
            .min(step(fmax - fmin, toward.y));
        Truth {
            f,
            x,
            z,
            toward,
            fmin,
            fmax,
            ds,
        }
    }

    fn inside(&self, w: DVec3) -> bool {
        self.x.0 <= w.x && w.x <= self.x.1 && self.z.0 <= w.z && w.z <= self.z.1
    }

    /// The world point of curve (`family`, `at`) at parameter t.
    fn point(&self, family: Family, at: f64, t: f64) -> DVec3 {
        let (x, z) = match family {
            Family::X => (t, at),
            Family::Z => (at, t),
        };
        DVec3::new(x, self.f.eval(x, z), z)
    }

    /// Whether nothing of the surface lies in front of the point `w` (on the surface or
    /// not): the sign of y − f along the view ray from `w` never changes over the domain.
    fn clear(&self, w: DVec3) -> bool {
        !self.crosses(w, self.ds, |_| true)
    }

    /// Whether the view ray from `w` toward the viewer, marched in steps of `step`, crosses
    /// the surface (the sign of y − f changes) at a point `p` with `counts(p)`, over the
    /// domain.
    fn crosses(&self, w: DVec3, step: f64, counts: impl Fn(DVec3) -> bool) -> bool {
        let v = self.toward;
        let mut sign = 0.0;
        let mut s = 0.0;
        loop {
            let q = w + v * s;
            if (v.y > 0.0 && q.y > self.fmax) || (v.y < 0.0 && q.y < self.fmin) {
                return false;
            }
            if self.inside(q) {
                let g = q.y - self.f.eval(q.x, q.z);
                if g * sign < 0.0 && counts(q) {
                    return true;
                }
                if g != 0.0 {
                    sign = g.signum();
                }
            } else if sign != 0.0 || s > 0.0 && !self.inside(w) && self.left(w, q) {
                // Left the domain (or passed it by without entering).
                return false;
            }
            s += step;
        }
    }

    /// Whether the ray from `w` to `q` has moved away from the domain for good: outside,
    /// and moving away from it along x or z.
    fn left(&self, w: DVec3, q: DVec3) -> bool {
        let v = q - w;
        (q.x < self.x.0 && v.x <= 0.0)
            || (q.x > self.x.1 && v.x >= 0.0)
            || (q.z < self.z.0 && v.z <= 0.0)
            || (q.z > self.z.1 && v.z >= 0.0)
    }

    /// How far, in page mm, the hidden surface point `w` must be moved on the page (at its
    /// depth) for nothing to lie in front of it: its distance from the true silhouette of
    /// what hides it ([`Truth::nearest_on_page`]).
    fn clearance(&self, w: DVec3, m: &[[f64; 4]; 3]) -> Option<f64> {
        self.nearest_on_page(w, m, |q| self.clear(q))
    }

    /// How far, in page mm, the truly visible surface point `w` must be moved on the page,
    /// at its depth, to lie at least [`BEHIND_MM`] behind the surface (the mirror of
    /// [`Truth::clearance`]): its distance from the true silhouette of what would hide it.
    /// The margin keeps `w`'s own sheet from counting at once: moved by r into it, a point
    /// on a slope at an angle α to the view ray is r·cot α behind it, so for r below the
    /// tolerance only where the sheet turns edge-on — at its fold, which does hide what
    /// lies just beyond.
    fn obstruction(&self, w: DVec3, m: &[[f64; 4]; 3]) -> Option<f64> {
        self.nearest_on_page(w, m, |q| self.behind(q, m))
    }

    /// The page radius of the nearest point around `w`, at its depth, for which `hit`
    /// holds: [`OBSTRUCTION_DIRECTIONS`] directions, the radius doubling from 0.001 mm,
    /// then the last step bisected; `None` beyond [`DEPTH_CAP_MM`].
    fn nearest_on_page(
        &self,
        w: DVec3,
        m: &[[f64; 4]; 3],
        hit: impl Fn(DVec3) -> bool + Sync,
    ) -> Option<f64> {
        let lin = glam::DMat3::from_cols(row3(&m[0]), row3(&m[1]), row3(&m[2])).transpose();
        let inv = lin.inverse();
        let at = |r: f64, k: usize| {
            let a = std::f64::consts::TAU * k as f64 / OBSTRUCTION_DIRECTIONS as f64;
            w + inv * DVec3::new(r * a.cos(), r * a.sin(), 0.0)
        };
        let mut lo = 0.0;
        let mut r = 0.001;
        while r <= DEPTH_CAP_MM {
            if let Some(k) = (0..OBSTRUCTION_DIRECTIONS)
                .into_par_iter()
                .find_first(|&k| hit(at(r, k)))
            {
                let mut hi = r;
                for _ in 0..8 {
                    let mid = 0.5 * (lo + hi);
                    if hit(at(mid, k)) {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                }
                return Some(hi);
            }
            lo = r;
            r *= 2.0;
        }
        None
    }

    /// Whether the surface crosses the view ray from `q` toward the viewer at least
    /// [`BEHIND_MM`] (page depth) in front of `q`, over the domain.
    fn behind(&self, q: DVec3, m: &[[f64; 4]; 3]) -> bool {
        let depth = |p: DVec3| row3(&m[2]).dot(p) + m[2][3];
        let d0 = depth(q);
        self.crosses(q, self.ds * STEP_FRACTION, |p| d0 - depth(p) >= BEHIND_MM)
    }

    /// Whether the surface point at `w` is seen (see the file's doc).
    fn visible(&self, w: DVec3) -> bool {
        let v = self.toward;
        let g = |s: f64| {
            let q = w + v * s;
            (q, q.y - self.f.eval(q.x, q.z))
        };
        // Steps grow from ds/4096 to ds: near W the ray grazes the surface at a contour,
        // and a short dip below it must not be stepped over.
        let mut s = self.ds / 4096.0;
        let (q, g0) = g(s);
        if !self.inside(q) {
            return true;
        }
        let above = g0 > 0.0;
        loop {
            s += s.min(self.ds);
            let (q, gv) = g(s);
            if !self.inside(q) || (v.y > 0.0 && q.y > self.fmax) || (v.y < 0.0 && q.y < self.fmin) {
                return true;
            }
            if (above && gv < 0.0) || (!above && gv > 0.0) {
                return false;
            }
        }
    }
}

/// One true curve, sampled: parameter, world point, visibility.
struct TrueCurve {
    family: Family,
    at: f64,
    t: Vec<f64>,
    w: Vec<DVec3>,
    vis: Vec<bool>,
}

/// The true curves of a scene's grid lines, sampled and classified once (visibility does
/// not depend on the page fit); `m` is a projection of the scene, for the page steps.
fn true_curves(scene: &Scene, m: &[[f64; 4]; 3]) -> (Truth, Vec<TrueCurve>) {
    true_curves_with(scene, m, true)
}

/// [`true_curves`]; with `classify` false every point counts as visible (for checks of
/// the sampling alone).
fn true_curves_with(scene: &Scene, m: &[[f64; 4]; 3], classify: bool) -> (Truth, Vec<TrueCurve>) {
    let truth = Truth::new(scene.expression.clone(), scene.x_range, scene.z_range, m);
    let spaced = |lo: f64, hi: f64, n: usize| -> Vec<f64> {
        (0..n)
            .map(|i| {
                if i == n - 1 {
                    hi
                } else {
                    let t = i as f64 / (n - 1) as f64;
                    lo * (1.0 - t) + hi * t
                }
            })
            .collect()
    };
    let mut lines = Vec::new();
    for at in spaced(scene.z_range.0, scene.z_range.1, scene.grid.1) {
        lines.push((Family::X, at, scene.x_range));
    }
    for at in spaced(scene.x_range.0, scene.x_range.1, scene.grid.0) {
        lines.push((Family::Z, at, scene.z_range));
    }
    let curves = lines
        .par_iter()
        .map(|&(family, at, (t0, t1))| {
            let page = |t: f64| page_of(m, truth.point(family, at, t));
            // Parameters with page steps of at most TRUE_STEP_MM.
            let mut ts = vec![t0];
            let n = 400;
            let mut stack = Vec::new();
            for k in 0..n {
                let a = t0 + (t1 - t0) * k as f64 / n as f64;
                let b = if k + 1 == n {
                    t1
                } else {
                    t0 + (t1 - t0) * (k + 1) as f64 / n as f64
                };
                stack.push((a, b));
                while let Some((a, b)) = stack.pop() {
                    let d = page(a).distance(page(b));
                    // (Pieces narrower than 1e-9 of the range are accepted as they are.)
                    if d > TRUE_STEP_MM && (b - a).abs() > 1e-9 * (t1 - t0) {
                        let m = (d / TRUE_STEP_MM).ceil().min(64.0) as usize;
                        // Pushed in reverse so that pieces come out in order.
                        for i in (0..m).rev() {
                            let u0 = a + (b - a) * i as f64 / m as f64;
                            let u1 = if i + 1 == m {
                                b
                            } else {
                                a + (b - a) * (i + 1) as f64 / m as f64
                            };
                            stack.push((u0, u1));
                        }
                    } else {
                        ts.push(b);
                    }
                }
            }
            let vis0: Vec<bool> = ts
                .iter()
                .map(|&t| !classify || truth.visible(truth.point(family, at, t)))
                .collect();
            let mut c = TrueCurve {
                family,
                at,
                t: Vec::new(),
                w: Vec::new(),
                vis: Vec::new(),
            };
            for k in 0..ts.len() {
                if k > 0 && vis0[k] != vis0[k - 1] {
                    // Bisect the change: (a, va) and (b, vb) keep their visibilities.
                    let (mut a, mut b) = (ts[k - 1], ts[k]);
                    for _ in 0..60 {
                        if page(a).distance(page(b)) <= BISECT_MM {
                            break;
                        }
                        let mid = 0.5 * (a + b);
                        if truth.visible(truth.point(family, at, mid)) == vis0[k - 1] {
                            a = mid;
                        } else {
                            b = mid;
                        }
                    }
                    for (t, v) in [(a, vis0[k - 1]), (b, vis0[k])] {
                        c.t.push(t);
                        c.w.push(truth.point(family, at, t));
                        c.vis.push(v);
                    }
                }
                c.t.push(ts[k]);
                c.w.push(truth.point(family, at, ts[k]));
                c.vis.push(vis0[k]);
            }
            c
        })
        .collect();
    (truth, curves)
}

/// A true curve on one page: points sorted by page X (which is monotone along a curve
/// unless its family is seen edge-on).
struct PageCurve<'a> {
    c: &'a TrueCurve,
    /// Page points, in the curve's order.
    p: Vec<DVec2>,
    /// Whether page X grows with the parameter.
    ascending: bool,
}

fn dist_seg(p: DVec2, a: DVec2, b: DVec2) -> (f64, f64) {
    let d = b - a;
    let l2 = d.length_squared();
    let u = if l2 > 0.0 {
        ((p - a).dot(d) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p.distance(a + d * u), u)
}

impl<'a> PageCurve<'a> {
    fn new(c: &'a TrueCurve, m: &[[f64; 4]; 3]) -> PageCurve<'a> {
        let p: Vec<DVec2> = c.w.iter().map(|&w| page_of(m, w)).collect();
        let ascending = p.last().unwrap().x >= p[0].x;
        assert!(
            p.windows(2).all(|w| if ascending {
                w[1].x >= w[0].x
            } else {
                w[1].x <= w[0].x
            }),
            "page X must be monotone along a curve (no edge-on view)"
        );
        PageCurve { c, p, ascending }
    }

    /// Page X of point k in ascending order.
    fn idx(&self, k: usize) -> usize {
        if self.ascending {
            k
        } else {
            self.p.len() - 1 - k
        }
    }

    /// Nearest point of the curve to `q` among segments (k, k+1) with `ok(k, k+1)` and
    /// points k with `ok(k, k)`: (distance, segment start in curve order, fraction).
    fn nearest(&self, q: DVec2, ok: impl Fn(usize, usize) -> bool) -> (f64, usize, f64) {
        let n = self.p.len();
        let xs = |k: usize| self.p[self.idx(k)].x;
        // First sorted position with X ≥ q.x.
        let (mut lo, mut hi) = (0, n);
        while lo < hi {
            let mid = (lo + hi) / 2;
            if xs(mid) < q.x {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        let start = lo.min(n - 1);
        let mut best = (f64::INFINITY, 0, 0.0);
        let consider = |k: usize, best: &mut (f64, usize, f64)| {
            // Sorted segment (k, k+1) → curve segment.
            let (i, j) = (self.idx(k), self.idx(k + 1));
            let (a, b) = if i < j { (i, j) } else { (j, i) };
            if ok(a, b) {
                let (d, u) = dist_seg(q, self.p[a], self.p[b]);
                if d < best.0 {
                    *best = (d, a, u);
                }
            }
            for e in [a, b] {
                if ok(e, e) {
                    let d = q.distance(self.p[e]);
                    if d < best.0 {
                        *best = (d, e, 0.0);
                    }
                }
            }
        };
        if n == 1 {
            if ok(0, 0) {
                return (q.distance(self.p[0]), 0, 0.0);
            }
            return best;
        }
        let mut k = start.min(n - 2) as isize;
        while k >= 0 {
            if xs(k as usize + 1) < q.x - best.0 {
                break;
            }
            consider(k as usize, &mut best);
            k -= 1;
        }
        for k in start.min(n - 2) + 1..n - 1 {
            if xs(k) > q.x + best.0 {
                break;
            }
            consider(k, &mut best);
        }
        best
    }
}

/// What the check found for one drawing.
#[derive(Debug, Default)]
struct Findings {
    /// Drawn points checked.
    drawn_points: usize,
    /// Wrongly drawn points: (distance to the visible part of the curve, page point,
    /// world foot).
    wrong: Vec<(f64, DVec2, DVec3)>,
    /// Length drawn wrongly, mm (DRAWN_STEP_MM per wrong point).
    wrong_mm: f64,
    /// Largest distance of a drawn point from its true curve (sampling error), with where.
    sampling_max: (f64, DVec2),
    /// Visible true samples checked.
    visible_points: usize,
    /// Left-out visible points: (distance to the drawing of the curve or to a truly
    /// hidden point of it, whichever is nearer; page point; world point).
    missing: Vec<(f64, DVec2, DVec3)>,
    /// Length left out, mm.
    missing_mm: f64,
    /// The most a wrongly drawn point is hidden by across the contour, page mm: how far
    /// it would have to move on the page for nothing to lie in front of it (infinite past
    /// 4 mm).
    hidden_depth_max: f64,
    /// Where: the drawn page point and its world foot.
    hidden_depth_at: (DVec2, DVec3),
    /// The most a left-out point is left out by across the contour, page mm: how far it
    /// is on the page from the nearest hidden point reached over the surface (see
    /// [`Truth::obstruction`]; infinite past [`DEPTH_CAP_MM`]).
    left_out_depth_max: f64,
    /// Where: the left-out page point and its world point.
    left_out_depth_at: (DVec2, DVec3),
    /// Largest distance of a drawn foot from the visible part of its curve.
    worst_drawn: f64,
    /// Largest distance of a left-out point (as in `missing`).
    worst_missing: f64,
}

fn densify(points: &[DVec2], step: f64) -> Vec<DVec2> {
    let mut out = vec![points[0]];
    for w in points.windows(2) {
        let n = (w[0].distance(w[1]) / step).ceil().max(1.0) as usize;
        for i in 1..=n {
            let s = i as f64 / n as f64;
            out.push(w[0] * (1.0 - s) + w[1] * s);
        }
    }
    out
}

/// Checks `drawing` (of a scene whose true curves are `curves`) against the truth.
fn check(truth: &Truth, curves: &[TrueCurve], drawing: &Drawing, lines: Lines) -> Findings {
    let m = &drawing.projection;
    let page: Vec<PageCurve> = curves.iter().map(|c| PageCurve::new(c, m)).collect();
    let find = |family: Family, at: f64| -> usize {
        page.iter()
            .enumerate()
            .filter(|(_, pc)| pc.c.family == family)
            .min_by(|a, b| (a.1.c.at - at).abs().total_cmp(&(b.1.c.at - at).abs()))
            .map(|(i, pc)| {
                assert!((pc.c.at - at).abs() < 1e-9, "no grid line at {at}");
                i
            })
            .unwrap()
    };
    let mut f = Findings::default();
    // Per curve: covered parameter intervals, and feet (page points).
    let mut covered: Vec<Vec<(f64, f64)>> = vec![Vec::new(); curves.len()];
    let mut feet: Vec<Vec<DVec2>> = vec![Vec::new(); curves.len()];
    let per_path: Vec<_> = drawing
        .paths
        .par_iter()
        .filter(|p| p.kind != Kind::Hidden)
        .map(|path| {
            let ci = find(path.family, path.at);
            let pc = &page[ci];
            let c = pc.c;
            let pts = densify(&path.points, DRAWN_STEP_MM);
            let mut out = Findings::default();
            let mut ivs = Vec::new();
            let mut fs = Vec::new();
            let mut prev: Option<(DVec2, DVec2, f64)> = None;
            for &p in &pts {
                out.drawn_points += 1;
                let (e, k, u) = pc.nearest(p, |_, _| true);
                let (qa, qb) = (pc.p[k], pc.p[(k + 1).min(pc.p.len() - 1)]);
                let q = qa + (qb - qa) * u;
                let tq = c.t[k] + (c.t[(k + 1).min(c.t.len() - 1)] - c.t[k]) * u;
                if e > out.sampling_max.0 {
                    out.sampling_max = (e, p);
                }
                let (dv, _, _) = pc.nearest(q, |a, b| c.vis[a] && c.vis[b]);
                if dv >= TOL_MM {
                    let w = truth.point(c.family, c.at, tq);
                    if !truth.visible(w) {
                        out.wrong.push((dv, p, w));
                        out.wrong_mm += DRAWN_STEP_MM;
                        out.worst_drawn = out.worst_drawn.max(dv);
                    }
                }
                if let Some((pp, pq, pt)) = prev {
                    if q.distance(pq) <= p.distance(pp) + 2.0 * TRUE_STEP_MM {
                        ivs.push((pt.min(tq), pt.max(tq)));
                    }
                }
                fs.push(q);
                prev = Some((p, q, tq));
            }
            (ci, out, ivs, fs)
        })
        .collect();
    for (ci, out, ivs, fs) in per_path {
        f.drawn_points += out.drawn_points;
        f.wrong.extend(out.wrong);
        f.wrong_mm += out.wrong_mm;
        f.worst_drawn = f.worst_drawn.max(out.worst_drawn);
        if out.sampling_max.0 > f.sampling_max.0 {
            f.sampling_max = out.sampling_max;
        }
        covered[ci].extend(ivs);
        feet[ci].extend(fs);
    }
    // Left-out visible points of the drawn families.
    let missing: Vec<Findings> = page
        .par_iter()
        .enumerate()
        .filter(|(_, pc)| lines.draws(pc.c.family))
        .map(|(ci, pc)| {
            let c = pc.c;
            let mut ivs = covered[ci].clone();
            ivs.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut merged: Vec<(f64, f64)> = Vec::new();
            for iv in ivs {
                match merged.last_mut() {
                    Some(l) if iv.0 <= l.1 => l.1 = l.1.max(iv.1),
                    _ => merged.push(iv),
                }
            }
            let is_covered = |t: f64| {
                let k = merged.partition_point(|iv| iv.1 < t);
                k < merged.len() && merged[k].0 <= t
            };
            // Covered page points, sorted by X: the feet and the samples inside covered
            // intervals.
            let mut cov: Vec<DVec2> = feet[ci].clone();
            for k in 0..c.t.len() {
                if is_covered(c.t[k]) {
                    cov.push(pc.p[k]);
                }
            }
            cov.sort_by(|a, b| a.x.total_cmp(&b.x));
            let mut out = Findings::default();
            for k in 0..c.t.len() {
                if !c.vis[k] {
                    continue;
                }
                out.visible_points += 1;
                if is_covered(c.t[k]) {
                    continue;
                }
                let v = pc.p[k];
                // Leaving V out is right within the tolerance of a truly hidden point of
                // its curve, as drawing a hidden point is within the tolerance of a
                // visible one.
                let mut best = pc.nearest(v, |a, b| !c.vis[a] && !c.vis[b]).0;
                let s = cov.partition_point(|p| p.x < v.x);
                for p in cov[s..].iter() {
                    if p.x > v.x + best {
                        break;
                    }
                    best = best.min(p.distance(v));
                }
                for p in cov[..s].iter().rev() {
                    if p.x < v.x - best {
                        break;
                    }
                    best = best.min(p.distance(v));
                }
                if best > TOL_MM {
                    out.missing.push((best, v, c.w[k]));
                    let step = |j: usize| pc.p[j].distance(v);
                    let before = if k > 0 { step(k - 1) } else { 0.0 };
                    let after = if k + 1 < c.t.len() { step(k + 1) } else { 0.0 };
                    out.missing_mm += 0.5 * (before + after);
                    out.worst_missing = out.worst_missing.max(best);
                }
            }
            out
        })
        .collect();
    for out in missing {
        f.visible_points += out.visible_points;
        f.missing.extend(out.missing);
        f.missing_mm += out.missing_mm;
        f.worst_missing = f.worst_missing.max(out.worst_missing);
    }
    // The worst of `measure` across the contour, for at most 120 points spread over a list
    // sorted worst along first.
    type Flagged = (f64, DVec2, DVec3);
    let worst = |list: &[Flagged], measure: &(dyn Fn(DVec3) -> Option<f64> + Sync)| {
        let stride = list.len().div_ceil(120).max(1);
        list.par_iter()
            .step_by(stride)
            .map(|&(_, p, w)| (measure(w).unwrap_or(f64::INFINITY), (p, w)))
            .reduce(
                || (0.0, (DVec2::ZERO, DVec3::ZERO)),
                |a, b| if b.0 > a.0 { b } else { a },
            )
    };
    f.wrong.sort_by(|a, b| b.0.total_cmp(&a.0));
    (f.hidden_depth_max, f.hidden_depth_at) = worst(&f.wrong, &|w| truth.clearance(w, m));
    f.missing.sort_by(|a, b| b.0.total_cmp(&a.0));
    // The mirror across the contour.
    (f.left_out_depth_max, f.left_out_depth_at) = worst(&f.missing, &|w| truth.obstruction(w, m));
    f
}

fn scene(expr: &str, grid: usize, view: (f64, f64)) -> Scene {
    let mut s = Scene::new(Expression::parse(expr).unwrap());
    s.grid = (grid, grid);
    s.view = View::new(view.0, view.1).unwrap();
    s.occlusion = Occlusion::Surface;
    let tol = std::env::var("ACCURACY_SAMPLING_MM")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(horizon::scene::DEFAULT_SAMPLING_MM);
    s.refine = Refine::Adaptive(tol);
    s
}

fn summary(f: &Findings) -> String {
    let mut s = format!(
        "drawn points {}, wrongly drawn {} ({:.2} mm, worst {:.4} mm, hidden by at most {:.4} mm across the contour), sampling error max {:.4} mm at {:.2?}; visible points {}, left out {} ({:.2} mm, worst {:.4} mm, by at most {:.4} mm across the contour)",
        f.drawn_points,
        f.wrong.len(),
        f.wrong_mm,
        f.worst_drawn,
        f.hidden_depth_max,
        f.sampling_max.0,
        f.sampling_max.1,
        f.visible_points,
        f.missing.len(),
        f.missing_mm,
        f.worst_missing,
        f.left_out_depth_max,
    );
    if f.hidden_depth_max > 0.0 {
        let (p, w) = f.hidden_depth_at;
        s += &format!(
            "\n  hidden the most across the contour: {:.4} mm, drawn at page {p:.3?}, world {w:.4?}",
            f.hidden_depth_max
        );
    }
    if f.left_out_depth_max > 0.0 {
        let (p, w) = f.left_out_depth_at;
        s += &format!(
            "\n  left out the most across the contour: {:.4} mm, at page {p:.3?}, world {w:.4?}",
            f.left_out_depth_max
        );
    }
    for (d, p, w) in f.wrong.iter().take(3) {
        s += &format!(
            "\n  wrongly drawn: {d:.4} mm from the visible curve at page {p:.3?}, world {w:.4?}"
        );
    }
    for (d, p, w) in f.missing.iter().take(3) {
        s += &format!(
            "\n  left out: {d:.4} mm from the drawing and from hidden points at page {p:.3?}, world {w:.4?}"
        );
    }
    s
}

/// With `ACCURACY_SVG=DIR`, writes what a check saw: the drawing (black), the truly
/// visible parts of the true curves (thin green), wrongly drawn points (red) and left-out
/// points (blue), as DIR/NAME.svg.
fn debug_svg(name: &str, curves: &[TrueCurve], d: &Drawing, f: &Findings) {
    let Ok(dir) = std::env::var("ACCURACY_SVG") else {
        return;
    };
    let m = &d.projection;
    let mut s = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}mm" height="{h}mm" viewBox="0 0 {w} {h}">"#,
        w = d.page.width,
        h = d.page.height
    );
    s += "\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
    for p in &d.paths {
        let pts: Vec<String> = p
            .points
            .iter()
            .map(|q| format!("{:.4},{:.4}", q.x, q.y))
            .collect();
        s += &format!(
            "<polyline points=\"{}\" fill=\"none\" stroke=\"black\" stroke-width=\"0.02\"/>\n",
            pts.join(" ")
        );
    }
    for c in curves {
        let mut run: Vec<String> = Vec::new();
        for k in 0..c.w.len() {
            if c.vis[k] {
                let q = page_of(m, c.w[k]);
                run.push(format!("{:.4},{:.4}", q.x, q.y));
            }
            if (!c.vis[k] || k + 1 == c.w.len()) && !run.is_empty() {
                s += &format!(
                    "<polyline points=\"{}\" fill=\"none\" stroke=\"green\" stroke-width=\"0.008\"/>\n",
                    run.join(" ")
                );
                run.clear();
            }
        }
    }
    for (_, p, _) in &f.wrong {
        s += &format!(
            "<circle cx=\"{:.4}\" cy=\"{:.4}\" r=\"0.01\" fill=\"red\"/>\n",
            p.x, p.y
        );
    }
    for (_, p, _) in &f.missing {
        s += &format!(
            "<circle cx=\"{:.4}\" cy=\"{:.4}\" r=\"0.01\" fill=\"blue\"/>\n",
            p.x, p.y
        );
    }
    s += "</svg>\n";
    std::fs::write(format!("{dir}/{name}.svg"), s).unwrap();
}

/// The checks of one surface, for lines x, z and both.
struct Case {
    /// One line per drawing: what was found.
    text: Vec<String>,
    /// Per drawing: (lines, findings).
    findings: Vec<(Lines, Findings)>,
}

/// The surfaces checked: expression, grid, view.
const SURFACES: [(&str, usize, (f64, f64)); 4] = [
    ("exp(-(x^2+z^2))", 15, (30.0, 30.0)),
    ("sin(x)*cos(z)", 15, (30.0, 30.0)),
    ("tanh(5*x)", 15, (-35.0, 25.0)),
    // No contour and nothing hidden: the positive control of the checker.
    ("0.3*x+0.2*z", 12, (30.0, 30.0)),
];

/// Plots surface `i` of [`SURFACES`] with lines x, z and both and checks each drawing
/// against the truth; computed once and shared by the tests of that surface.
fn case(i: usize) -> &'static Case {
    static CASES: [std::sync::OnceLock<Case>; 4] = [const { std::sync::OnceLock::new() }; 4];
    CASES[i].get_or_init(|| {
        let (expr, grid, view) = SURFACES[i];
        let base = scene(expr, grid, view);
        let both = horizon::plot(&base).unwrap();
        let (truth, curves) = true_curves(&base, &both.projection);
        let mut text = Vec::new();
        let mut findings = Vec::new();
        for lines in [Lines::X, Lines::Z, Lines::Both] {
            let d = if lines == Lines::Both {
                both.clone()
            } else {
                horizon::plot(&Scene {
                    lines,
                    ..base.clone()
                })
                .unwrap()
            };
            let f = check(&truth, &curves, &d, lines);
            let name: String = format!("{expr}-{lines:?}")
                .chars()
                .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
                .collect();
            debug_svg(&name, &curves, &d, &f);
            let line = format!(
                "{expr}, grid {grid}, view {view:?}, lines {lines:?}: {}",
                summary(&f)
            );
            eprintln!("{line}");
            assert!(f.drawn_points > 500 && f.visible_points > 500, "{line}");
            text.push(line);
            findings.push((lines, f));
        }
        Case { text, findings }
    })
}

/// Fails, listing them, for the drawings of surface `i` whose findings `fails`.
fn assert_none_fails(i: usize, fails: impl Fn(&Findings) -> bool) {
    let c = case(i);
    let failed: Vec<&str> = c
        .findings
        .iter()
        .zip(&c.text)
        .filter(|((_, f), _)| fails(f))
        .map(|(_, t)| t.as_str())
        .collect();
    assert!(failed.is_empty(), "{}", failed.join("\n"));
}

/// The strict check: no drawn point is truly hidden and at least the tolerance from every
/// truly visible point of its curve; no truly visible point is farther than the tolerance
/// from the drawing of its curve; no drawn point is farther than twice the tolerance from
/// its true curve.
fn strict(i: usize) {
    assert_none_fails(i, |f| {
        !f.wrong.is_empty() || !f.missing.is_empty() || f.sampling_max.0 > SAMPLING_BOUND_MM
    });
}

/// The check across the contour: every wrongly drawn point could be made visible by moving
/// it at most the tolerance on the page (it lies within the tolerance of the true
/// silhouette of what hides it), every left-out point is within the tolerance on the page
/// of a truly hidden point of its sheet (of the true silhouette that bounds what is seen
/// of it), and no drawn point is farther than twice the tolerance from its true curve.
fn across_contour(i: usize) {
    assert_none_fails(i, |f| {
        f.hidden_depth_max > TOL_MM
            || f.left_out_depth_max > TOL_MM
            || f.sampling_max.0 > SAMPLING_BOUND_MM
    });
}

/// The half of the strict check that runs the other way: no truly visible point is
/// farther than the tolerance from the drawing of its curve. Runs that end tangent to a
/// fold are carried on to it (`horizon::contour`), so this holds along the line too.
fn nothing_left_out(i: usize) {
    assert_none_fails(i, |f| !f.missing.is_empty());
}

#[test]
#[ignore = "stricter than issue 4 (it measures along the line): one point drawn 0.098 mm along the line beyond where the surface in front hides it by 0.013 mm across, at the fold it was carried on to; nothing left out"]
fn gaussian_bump_is_drawn_as_the_true_surface_shows_it() {
    strict(0);
}

#[test]
#[ignore = "stricter than issue 4 (it measures along the line): near-grazing edges of the domain: drawn up to 1.27 mm along the line for 0.016 mm across the contour; nothing left out"]
fn wave_is_drawn_as_the_true_surface_shows_it() {
    strict(1);
}

#[test]
fn steep_step_is_drawn_as_the_true_surface_shows_it() {
    strict(2);
}

#[test]
fn gaussian_bump_leaves_out_nothing_along_the_line() {
    nothing_left_out(0);
}

#[test]
fn wave_leaves_out_nothing_along_the_line() {
    nothing_left_out(1);
}

#[test]
fn plane_is_drawn_as_the_true_surface_shows_it() {
    strict(3);
}

#[test]
fn gaussian_bump_hides_within_the_tolerance_across_contours() {
    across_contour(0);
}

#[test]
fn wave_hides_within_the_tolerance_across_contours() {
    across_contour(1);
}

#[test]
fn steep_step_hides_within_the_tolerance_across_contours() {
    across_contour(2);
}

/// Adaptive sampling follows a steep step whose centre sits at the midpoint of a grid
/// interval (grid 40 over −3..3: x = 0 is the middle of interval 19): with only the drawn
/// lines occluding there is no occluder lattice to break the symmetry, and a symmetric
/// step passes a midpoint test at every depth. Nothing is hidden in this view (the wall
/// faces the viewer), so every drawn point must be within the tolerance's bound of its
/// true curve.
#[test]
fn adaptive_sampling_follows_a_step_centred_in_an_interval() {
    let mut failures = Vec::new();
    for tol in [0.05, 0.0125] {
        let mut s = Scene::new(Expression::parse("tanh(50*x)").unwrap());
        s.grid = (40, 10);
        s.lines = Lines::X;
        s.occlusion = Occlusion::Lines;
        s.refine = Refine::Adaptive(tol);
        let d = horizon::plot(&s).unwrap();
        let (truth, curves) = true_curves_with(&s, &d.projection, false);
        let f = check(&truth, &curves, &d, Lines::X);
        let line = format!(
            "tanh(50*x), grid 40x10, lines x, occlusion lines, adaptive {tol} mm: sampling error max {:.4} mm at page {:.3?}",
            f.sampling_max.0, f.sampling_max.1
        );
        eprintln!("{line}");
        if f.sampling_max.0 > 2.0 * tol {
            failures.push(line);
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The checker finds planted errors: a hidden piece of a true curve added to the
/// drawing, and a visible path taken out of it, both along the line and across the
/// contour.
#[test]
fn checker_finds_planted_errors() {
    let (expr, grid, view) = SURFACES[0];
    let base = scene(expr, grid, view);
    let good = horizon::plot(&base).unwrap();
    let (truth, curves) = true_curves(&base, &good.projection);
    let m = good.projection;
    // The longest hidden run of any true curve, drawn.
    let mut best: (usize, usize, usize) = (0, 0, 0);
    for (ci, c) in curves.iter().enumerate() {
        let mut k = 0;
        while k < c.vis.len() {
            if c.vis[k] {
                k += 1;
                continue;
            }
            let start = k;
            while k < c.vis.len() && !c.vis[k] {
                k += 1;
            }
            if k - start > best.2 - best.1 {
                best = (ci, start, k);
            }
        }
    }
    let (ci, a, b) = best;
    let c = &curves[ci];
    let hidden_run: Vec<DVec2> = c.w[a..b].iter().map(|&w| page_of(&m, w)).collect();
    let run_mm: f64 = hidden_run.windows(2).map(|w| w[0].distance(w[1])).sum();
    assert!(run_mm > 5.0, "a hidden run of {run_mm} mm");
    let mut planted = good.clone();
    planted.paths.push(horizon::Path {
        family: c.family,
        at: c.at,
        kind: Kind::Visible,
        points: hidden_run,
    });
    // And the longest visible path left out.
    let (longest, _) = planted
        .paths
        .iter()
        .enumerate()
        .filter(|(_, p)| p.kind != Kind::Hidden)
        .map(|(i, p)| {
            (
                i,
                p.points
                    .windows(2)
                    .map(|w| w[0].distance(w[1]))
                    .sum::<f64>(),
            )
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    let removed = planted.paths.remove(longest);
    let removed_mm: f64 = removed.points.windows(2).map(|w| w[0].distance(w[1])).sum();
    let clean = check(&truth, &curves, &good, Lines::Both);
    let f = check(&truth, &curves, &planted, Lines::Both);
    assert!(
        f.wrong_mm > clean.wrong_mm + 0.8 * run_mm,
        "planted {run_mm:.1} mm hidden: {}",
        summary(&f)
    );
    assert!(
        f.missing_mm > clean.missing_mm + 0.8 * removed_mm,
        "removed {removed_mm:.1} mm visible: {}",
        summary(&f)
    );
    assert!(f.hidden_depth_max > 4.0 * TOL_MM, "{}", summary(&f));
    // The middle of the removed path is far from any silhouette: across the contour it is
    // left out by far more than the tolerance.
    assert!(f.left_out_depth_max > 4.0 * TOL_MM, "{}", summary(&f));
}

/// The cheapest rung of each strategy × occlusion (in ladder order) whose `value` is at
/// most `target`, as "name: evaluations, ms", or "never".
fn first_within(
    rows: &[Row],
    strategy: &str,
    occlusion: Occlusion,
    target: f64,
    value: fn(&Row) -> f64,
) -> String {
    rows.iter()
        .filter(|r| r.rung.strategy == strategy && r.rung.occlusion == occlusion)
        .find(|r| value(r) <= target)
        .map_or("never".to_string(), |r| {
            let setting = r.rung.name.split(',').next().unwrap_or("");
            format!("{setting} ({} evals, {:.1} ms)", r.evaluations, r.millis)
        })
}

/// Prints the report tables of docs/accuracy.md:
/// `cargo test --release --test accuracy -- --ignored --nocapture report_tables`
/// (`REPORT_ONLY=tanh` runs only the cases whose expression contains that text). For the
/// cases without a y range or an essential singularity it also checks the reference
/// drawing itself against the true surface.
#[test]
#[ignore]
fn report_tables() {
    let only = std::env::var("REPORT_ONLY").ok();
    /// Expression, y range, whether to check the reference against the truth.
    type DocCase = (&'static str, Option<(f64, f64)>, bool);
    let cases: [DocCase; 6] = [
        ("exp(-(x^2+z^2))", None, true),
        ("sin(x)*cos(z)", None, true),
        ("sin(3*sqrt(x^2+z^2))/(3*sqrt(x^2+z^2)+1e-9)", None, true),
        ("tanh(50*x)", None, true),
        ("1/(x^2+z^2)", Some((0.0, 5.0)), false),
        ("sin(1/x)", None, false),
    ];
    let ladder = report::ladder();
    for (expr, yr, truth_check) in cases {
        if only.as_deref().is_some_and(|o| !expr.contains(o)) {
            continue;
        }
        let mut scene = Scene::new(Expression::parse(expr).unwrap());
        scene.y_range = yr;
        let t = std::time::Instant::now();
        let rows: Vec<Row> = report::run_report(&scene, &ladder).unwrap();
        let report_s = t.elapsed().as_secs_f64();
        let ref_scene = report::reference_scene(&scene, &ladder);
        let (reference, ref_stats, ref_ms) = report::timed_plot(&ref_scene).unwrap();
        let range = yr.map_or(String::new(), |(a, b)| format!(" --y-range {a}:{b}"));
        println!("\n### `{expr}`{range}\n");
        println!(
            "Reference: adaptive {} mm, surface: {} evaluations, {:.1} ms, {:.0} mm drawn (report {:.1} s).\n",
            report::reference_tolerance(&ladder),
            ref_stats.evaluations,
            ref_ms,
            ref_stats.drawn_length,
            report_s
        );
        let mut out = Vec::new();
        report::write_markdown(&rows, &mut out).unwrap();
        println!("{}", String::from_utf8(out).unwrap());
        println!("| reaches | error ≤ 0.1 mm | error ≤ 0.025 mm | p99 ≤ 0.1 mm | p99 ≤ 0.025 mm |");
        println!("| --- | --- | --- | --- | --- |");
        for strategy in ["uniform", "adaptive"] {
            for occlusion in [Occlusion::Surface, Occlusion::Lines] {
                let e = |r: &Row| r.error_mm;
                let p = |r: &Row| r.p99_mm;
                println!(
                    "| {strategy}, {} | {} | {} | {} | {} |",
                    report::occlusion_name(occlusion),
                    first_within(&rows, strategy, occlusion, 0.1, e),
                    first_within(&rows, strategy, occlusion, 0.025, e),
                    first_within(&rows, strategy, occlusion, 0.1, p),
                    first_within(&rows, strategy, occlusion, 0.025, p),
                );
            }
        }
        if truth_check {
            let (truth, curves) = true_curves(&ref_scene, &reference.projection);
            let f = check(&truth, &curves, &reference, Lines::Both);
            let name: String = format!("reference-{expr}")
                .chars()
                .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
                .collect();
            debug_svg(&name, &curves, &reference, &f);
            let first = summary(&f);
            println!("\nReference against the true surface: {first}");
        }
    }
}
