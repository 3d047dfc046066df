//! Exact ends of drawn runs at the folds of the surface.
//!
//! Where a grid curve passes over a fold of the surface (a point of the contour, where
//! the view ray is tangent to the surface), its page image is tangent to the silhouette:
//! an error ε across the silhouette — the chord sag of the occluders, at most the
//! sampling tolerance — moves the end of the visible run by about √(2εR) along the curve
//! (R: the radius of relative curvature), millimetres for ε of a few hundredths. The
//! facing of the surface decides these ends exactly instead.
//!
//! In the normalised box of [`crate::view`] (surface ŷ = g(x̂, ẑ)) the view direction,
//! away from the viewer, is d = (sinθ·cosφ, −sinφ, cosθ·cosφ), and the upward normal is
//! (−g_x, 1, −g_z). The top of the surface faces the viewer where
//!
//! ```text
//! facing = sinφ + cosφ·(sinθ·g_x + cosθ·g_z)  > 0
//! ```
//!
//! A point where the bottom faces the viewer is seen, if at all, from below (the engine's
//! [`Kind::Underside`]): the ray reaches it from under the surface. So a run seen from
//! above ([`Kind::Visible`]) can hold no point with facing < 0, and an underside run no
//! point with facing > 0; and where such a run ends next to a zero of the facing on its
//! curve, with the curve hugging the straight line to that zero, the end belongs at the
//! zero. [`Facing::fix`] applies both rules at the ends of every drawn run: it cuts a run
//! that overshoots a zero back to it (the end on the curve, or on the drawn chord where the
//! curve leaves the page between sparse samples). A run that stops short of a zero is
//! carried on to it only within its *reach*, which the engine reports
//! ([`crate::horizon::PieceBuf::reach`]): as far as the line stays within a small depth
//! behind the silhouette ([`crate::scene::shallow_depth`]: about the errors of the lines
//! and of the silhouette). From the curve alone a fold cannot be told from something in
//! front that hides the rest; a stretch that shallow is drawn within the tolerance either
//! way. Derivatives are central
//! differences of f; the zero is found by bisection on the curve's parameter.

use glam::DVec2;

use crate::drawing::{Family, Page, Path};
use crate::expr::Expression;
use crate::grid::Clip;
use crate::horizon::Kind;
use crate::view::Projection;

/// Facing values within this of zero decide nothing (dimensionless: a slope of the
/// normalised surface). Keeps edge-on flat scenes (facing exactly 0) and difference
/// noise from moving ends.
pub const FACING_EPS: f64 = 1e-7;

/// How far back along a run its end may move to a zero of the facing, page mm: well
/// beyond the √(2εR) error it repairs (3.7 mm seen for ε = 0.06 mm).
pub const MAX_TRIM_MM: f64 = 8.0;

/// Page distance, mm, beyond a run's end at which its curve is probed to tell an end
/// where the engine hid the rest from an end of the curve itself.
const PROBE_MM: f64 = 1e-3;

/// How many times a carried-on end's curve is halved at most to follow it within the
/// tolerance ([`Facing::follow`]): 2⁸ chords, for a stretch no longer than a few
/// millimetres.
const FOLLOW_DEPTH: u32 = 8;

/// Bisection stops when the bracket is this short on the page, mm.
const BISECT_MM: f64 = 1e-5;

/// Relative step of the central differences, of the range's half-width.
const DIFF_STEP: f64 = 1e-6;

/// The facing of one scene's surface along its grid curves.
pub struct Facing<'a> {
    expr: &'a Expression,
    proj: Projection,
    /// g_x = kx · ∂f/∂x, g_z = kz · ∂f/∂z.
    kx: f64,
    kz: f64,
    /// Difference steps in x and z, world units.
    hx: f64,
    hz: f64,
    /// The domain and the y range kept: a run is never carried beyond them.
    x_range: (f64, f64),
    z_range: (f64, f64),
    clip: Clip,
    /// The page, mm: no end is moved off it.
    page: Page,
}

impl<'a> Facing<'a> {
    /// The facing of `expr` under `proj` over the domain, within the y range `clip`, for a
    /// drawing on `page`; `None` for a flat surface (nothing folds).
    pub fn new(
        expr: &'a Expression,
        proj: Projection,
        (x_range, z_range): ((f64, f64), (f64, f64)),
        clip: Clip,
        page: Page,
    ) -> Option<Facing<'a>> {
        let n = &proj.scaling;
        if n.hy.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        let ky = n.height / n.hy;
        let (kx, kz) = (ky * n.hx, ky * n.hz);
        if !(kx.is_finite() && kz.is_finite()) {
            return None;
        }
        Some(Facing {
            expr,
            proj,
            kx,
            kz,
            hx: n.hx * DIFF_STEP,
            hz: n.hz * DIFF_STEP,
            x_range,
            z_range,
            clip,
            page,
        })
    }

    fn on_page(&self, p: DVec2) -> bool {
        (0.0..=self.page.width).contains(&p.x) && (0.0..=self.page.height).contains(&p.y)
    }

    /// The facing at world (x, z); NaN where f is undefined next to it.
    fn facing(&self, x: f64, z: f64) -> f64 {
        let e = self.expr;
        let fx = (e.eval(x + self.hx, z) - e.eval(x - self.hx, z)) / (2.0 * self.hx);
        let fz = (e.eval(x, z + self.hz) - e.eval(x, z - self.hz)) / (2.0 * self.hz);
        let p = &self.proj;
        p.sp + p.cp * (p.st * self.kx * fx + p.ct * self.kz * fz)
    }

    /// World (x, z) of parameter `t` on the curve of `family` at `at`.
    fn xz(family: Family, at: f64, t: f64) -> (f64, f64) {
        match family {
            Family::X => (t, at),
            Family::Z => (at, t),
        }
    }

    /// Page point of parameter `t` on the curve; NaN where f is undefined, clipped, or
    /// `t` is outside the domain.
    fn page(&self, family: Family, at: f64, t: f64) -> DVec2 {
        let (x, z) = Self::xz(family, at, t);
        let (lo, hi) = match family {
            Family::X => self.x_range,
            Family::Z => self.z_range,
        };
        let y = self.expr.eval(x, z);
        if !(lo <= t && t <= hi && self.clip.keeps(y)) {
            return DVec2::NAN;
        }
        self.proj.to_page(x, y, z)
    }

    /// The curve parameter of a page point on the curve: page X is linear in it (page X
    /// does not depend on y). `None` for an edge-on family.
    fn param(&self, family: Family, at: f64, p: DVec2) -> Option<f64> {
        let pr = &self.proj;
        let n = &pr.scaling;
        let xn = (p.x - pr.ox) / pr.scale; // = x̂·cosθ − ẑ·sinθ
        match family {
            Family::X if pr.ct != 0.0 => {
                let zn = (at - n.zc) / n.hz;
                Some(n.xc + n.hx * ((xn + zn * pr.st) / pr.ct))
            }
            Family::Z if pr.st != 0.0 => {
                let x = (at - n.xc) / n.hx;
                Some(n.zc + n.hz * ((x * pr.ct - xn) / pr.st))
            }
            _ => None,
        }
    }

    /// The sign a run of `kind` needs: +1 seen from above, −1 from below.
    fn sign(kind: Kind) -> Option<f64> {
        match kind {
            Kind::Visible => Some(1.0),
            Kind::Underside => Some(-1.0),
            Kind::Hidden => None,
        }
    }

    /// Bisects between `good` (signed facing > 0) and `bad` (< 0) parameters.
    fn zero(&self, family: Family, at: f64, s: f64, mut good: f64, mut bad: f64) -> f64 {
        // The page points of the bracket's ends, kept so each step evaluates f only at the
        // midpoint.
        let (mut pg, mut pb) = (self.page(family, at, good), self.page(family, at, bad));
        for _ in 0..64 {
            let d = pg.distance(pb);
            if d.is_nan() || d <= BISECT_MM {
                break;
            }
            let m = 0.5 * (good + bad);
            let v = s * self.facing_at(family, at, m);
            if v.is_nan() {
                break;
            }
            let pm = self.page(family, at, m);
            if v > 0.0 {
                (good, pg) = (m, pm);
            } else {
                (bad, pb) = (m, pm);
            }
        }
        good
    }

    /// Whether the curve goes on, defined and kept, just beyond `end` coming from `before`:
    /// then the run ends there because the engine hid the rest.
    fn continues(&self, family: Family, at: f64, before: f64, end: f64) -> bool {
        let (a, b) = (self.page(family, at, before), self.page(family, at, end));
        let d = a.distance(b);
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let t = end + (end - before) * (PROBE_MM / d);
        self.page(family, at, t).is_finite()
    }

    fn facing_at(&self, family: Family, at: f64, t: f64) -> f64 {
        let (x, z) = Self::xz(family, at, t);
        self.facing(x, z)
    }

    /// Moves the ends of every seen run onto the zeros of the facing (see the module
    /// doc), carrying an end on no farther than the page X its `reach` gives (one pair a
    /// path: for its first and its last point, see [`crate::horizon::PieceBuf::reach`]).
    /// An end carried on follows its curve to within `follow` mm; runs left shorter than
    /// `min_len` mm are dropped.
    ///
    /// # Panics
    /// If `reach` does not have one pair a path.
    pub fn fix(&self, paths: &mut Vec<Path>, reach: &[[f64; 2]], (follow, min_len): (f64, f64)) {
        use rayon::prelude::*;
        assert_eq!(paths.len(), reach.len(), "one reach a path");
        paths
            .par_iter_mut()
            .zip(reach)
            .for_each(|(p, &r)| self.fix_path(p, r, follow));
        paths.retain(|p| p.points.len() >= 2 && crate::scene::reaches(&p.points, min_len));
    }

    fn fix_path(&self, path: &mut Path, reach: [f64; 2], tol: f64) {
        let Some(s) = Self::sign(path.kind) else {
            return;
        };
        if path.points.len() < 2 {
            return;
        }
        // An edge-on family has no parameter at any point.
        if self.param(path.family, path.at, path.points[0]).is_none() {
            return;
        }
        // The tail, then the head (on the reversed path).
        for limit in [reach[1], reach[0]] {
            self.fix_tail(path, s, (limit, tol));
            path.points.reverse();
        }
    }

    /// The curve parameter of point `i` of `path`, not edge-on: only the few points next
    /// to an end are asked for, of paths of hundreds.
    fn param_of(&self, path: &Path, i: usize) -> f64 {
        self.param(path.family, path.at, path.points[i])
            .unwrap_or(f64::NAN)
    }

    /// Fixes the last end of `path`, carrying it on no farther than page X `limit` and
    /// following its curve to within `tol` mm.
    fn fix_tail(&self, path: &mut Path, s: f64, (limit, tol): (f64, f64)) {
        let (family, at) = (path.family, path.at);
        let n = path.points.len();
        if n < 2 || self.param_of(path, n - 1) == self.param_of(path, n - 2) {
            return;
        }
        let end = self.param_of(path, n - 1);
        let v_end = s * self.facing_at(family, at, end);
        if v_end.is_nan() {
            return;
        }
        if v_end < -FACING_EPS && self.continues(family, at, self.param_of(path, n - 2), end) {
            // Overshoot: walk back to the last point facing the right way, within reach.
            let mut i = n - 1;
            let mut walked = 0.0;
            while i > 0 && walked <= MAX_TRIM_MM {
                walked += path.points[i].distance(path.points[i - 1]);
                let v = s * self.facing_at(family, at, self.param_of(path, i - 1));
                if v.is_nan() {
                    return;
                }
                i -= 1;
                if v > 0.0 {
                    let (t_i, t_next) = (self.param_of(path, i), self.param_of(path, i + 1));
                    let t = self.zero(family, at, s, t_i, t_next);
                    let mut q = self.page(family, at, t);
                    if !self.on_page(q) {
                        // Between sparse samples the curve may leave the page, which is
                        // fitted to the samples: then the end is put on the drawn chord.
                        let (a, b) = (path.points[i], path.points[i + 1]);
                        let w = ((t - t_i) / (t_next - t_i)).clamp(0.0, 1.0);
                        q = a + (b - a) * w;
                    }
                    path.points.truncate(i + 1);
                    if q.is_finite() && q != path.points[i] {
                        path.points.push(q);
                    }
                    return;
                }
            }
            // No zero within reach: the run is not the near side of a fold there (the
            // underside seen over an edge of the domain is labelled seen from above when
            // nothing lies in front of it); keep it.
        }
        if v_end > FACING_EPS {
            self.carry_on(path, s, (limit, tol));
        }
    }

    /// Carries the last end of `path` on to the first zero of the facing ahead, if one lies
    /// within page X `limit`: the line goes on behind the silhouette there, but so
    /// shallowly (the engine's reach) that it is the fold that hides it, or something in
    /// front within the tolerance of it. (The curve alone cannot tell the two apart: a run
    /// cut short by a line in front, with a zero just behind that line, would be drawn on
    /// into the hidden part if the reach did not stop it.)
    fn carry_on(&self, path: &mut Path, s: f64, (limit, tol): (f64, f64)) {
        let (family, at) = (path.family, path.at);
        let n = path.points.len();
        let (end, end_pt) = (self.param_of(path, n - 1), path.points[n - 1]);
        let Some(t_lim) = self.param(family, at, DVec2::new(limit, end_pt.y)) else {
            return;
        };
        if (t_lim - end) * (end - self.param_of(path, n - 2)) <= 0.0 {
            return;
        }
        // Only if the limit lies past the fold (a NaN facing, f undefined there, does not).
        let past = (s * self.facing_at(family, at, t_lim)).partial_cmp(&-FACING_EPS);
        if past != Some(std::cmp::Ordering::Less) {
            return;
        }
        let t0 = self.zero(family, at, s, end, t_lim);
        let q = self.page(family, at, t0);
        let ahead = (q.x - end_pt.x) * (limit - end_pt.x) > 0.0;
        if q.is_finite() && self.on_page(q) && ahead && (q.x - limit) * (q.x - end_pt.x) <= 0.0 {
            self.follow(path, (family, at), (end, end_pt), (t0, q), tol, 0);
        }
    }

    /// Appends the curve from parameter `t0` (page point `p0`, already in `path`) to `t1`
    /// (`p1`): `p1`, after as many points between as keep each chord within `tol` of the
    /// curve at its middle, halving at most [`FOLLOW_DEPTH`] times. A point between that is
    /// undefined or off the page ends the halving there.
    fn follow(
        &self,
        path: &mut Path,
        curve: (Family, f64),
        (t0, p0): (f64, DVec2),
        (t1, p1): (f64, DVec2),
        tol: f64,
        depth: u32,
    ) {
        if depth < FOLLOW_DEPTH {
            let tm = 0.5 * (t0 + t1);
            let pm = self.page(curve.0, curve.1, tm);
            let off = crate::grid::distance_to_segment(pm, p0, p1);
            if pm.is_finite() && self.on_page(pm) && off > tol {
                self.follow(path, curve, (t0, p0), (tm, pm), tol, depth + 1);
                self.follow(path, curve, (tm, pm), (t1, p1), tol, depth + 1);
                return;
            }
        }
        path.points.push(p1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::view::{Scaling, View};

    fn facing(expr: &Expression, view: (f64, f64)) -> Facing<'_> {
        let s = Scaling::new((-3.0, 3.0), (-3.0, 3.0), (0.0, 1.0), 0.5);
        let mut p = Projection::new(s, View::new(view.0, view.1).unwrap());
        p.scale = 30.0;
        p.ox = 100.0;
        p.oy = 100.0;
        let page = Page {
            width: 200.0,
            height: 200.0,
        };
        Facing::new(expr, p, ((-3.0, 3.0), (-3.0, 3.0)), Clip::NONE, page).unwrap()
    }

    #[test]
    fn a_tilted_plane_faces_up_from_above_and_down_from_below() {
        let e = Expression::parse("0.1*x+0.05*z").unwrap();
        for az in [0.0, 30.0, 90.0, 200.0, 300.0] {
            assert!(facing(&e, (az, 30.0)).facing(0.3, -0.2) > 0.0, "az {az}");
            assert!(facing(&e, (az, -30.0)).facing(0.3, -0.2) < 0.0, "az {az}");
        }
    }

    #[test]
    fn facing_is_zero_where_the_view_ray_grazes() {
        // y = −x² in the box of `facing` (ŷ = −x² scaled by 1, x̂ = x/3): g_x = −6x̂·…
        // at z = 0 the facing is sinφ − cosφ·sinθ·6x, zero at x = tanφ/(6 sinθ) for
        // azimuth θ = 60, elevation φ = 30 (sinθ·cosφ·6x = sinφ).
        let e = Expression::parse("-(x^2)").unwrap();
        let f = facing(&e, (60.0, 30.0));
        let t = f.zero(Family::X, 0.0, 1.0, -3.0, 3.0);
        let (sp, cp, st) = (0.5, 0.75f64.sqrt(), 0.75f64.sqrt());
        let exact = sp / (6.0 * cp * st);
        let miss = f
            .page(Family::X, 0.0, t)
            .distance(f.page(Family::X, 0.0, exact));
        assert!(miss < 1e-4, "zero at {t}, exact {exact}, {miss} mm apart");
        assert!(f.facing(t - 0.1, 0.0) > 0.0 && f.facing(t + 0.1, 0.0) < 0.0);
    }

    #[test]
    fn the_parameter_is_recovered_from_the_page_point() {
        let e = Expression::parse("sin(x)*cos(z)").unwrap();
        let f = facing(&e, (30.0, 30.0));
        for t in [-2.5, -0.3, 0.0, 1.7] {
            let p = f.page(Family::X, 0.4, t);
            assert!((f.param(Family::X, 0.4, p).unwrap() - t).abs() < 1e-12);
            let p = f.page(Family::Z, -1.1, t);
            assert!((f.param(Family::Z, -1.1, p).unwrap() - t).abs() < 1e-12);
        }
        // An edge-on family has no parameter on the page.
        let g = facing(&e, (0.0, 30.0));
        assert!(g.param(Family::Z, 0.0, DVec2::new(100.0, 90.0)).is_none());
    }

    fn run(f: &Facing, ts: impl Iterator<Item = f64>) -> Path {
        Path {
            family: Family::X,
            at: 0.0,
            kind: Kind::Visible,
            points: ts.map(|t| f.page(Family::X, 0.0, t)).collect(),
        }
    }

    /// A reach for each path that carries neither end on.
    fn stay(paths: &[Path]) -> Vec<[f64; 2]> {
        paths
            .iter()
            .map(|p| [p.points[0].x, p.points[p.points.len() - 1].x])
            .collect()
    }

    #[test]
    fn a_run_that_stops_short_of_a_fold_is_carried_on_to_it_within_its_reach() {
        let e = Expression::parse("-(x^2)").unwrap();
        let f = facing(&e, (60.0, 30.0));
        let t0 = f.zero(Family::X, 0.0, 1.0, -3.0, 3.0);
        let fold = f.page(Family::X, 0.0, t0);
        let short = || {
            vec![run(
                &f,
                (0..=10).map(|k| -2.0 + (t0 - 0.05 + 2.0) * k as f64 / 10.0),
            )]
        };
        let ends = |p: &Path| (p.points[0], *p.points.last().unwrap());
        // Reach past the fold: the end goes on to it, the start stays.
        let mut paths = short();
        let (start, end) = ends(&paths[0]);
        let beyond = f.page(Family::X, 0.0, t0 + 0.05).x;
        f.fix(&mut paths, &[[start.x, beyond]], (0.01, 0.01));
        let (s2, e2) = ends(&paths[0]);
        assert_eq!(s2, start);
        assert!(e2.distance(fold) < 1e-3, "end {e2:?}, fold {fold:?}");
        // What was added follows the curve: on it, each chord within 0.01 mm at its middle.
        let added = &paths[0].points[10..];
        assert!(added.len() >= 2, "{added:?}");
        for w in added.windows(2) {
            let t = |p: DVec2| f.param(Family::X, 0.0, p).unwrap();
            let mid = f.page(Family::X, 0.0, 0.5 * (t(w[0]) + t(w[1])));
            assert!(crate::grid::distance_to_segment(mid, w[0], w[1]) <= 0.01);
            assert!(w[1].distance(f.page(Family::X, 0.0, t(w[1]))) < 1e-9);
        }
        // Reach short of the fold: left alone.
        let mut paths = short();
        let before = paths[0].points.clone();
        let halfway = 0.5 * (end.x + fold.x);
        f.fix(&mut paths, &[[start.x, halfway]], (0.01, 0.01));
        assert_eq!(paths[0].points, before);
        // The same run drawn the other way: its head is carried on.
        let mut paths = short();
        paths[0].points.reverse();
        f.fix(&mut paths, &[[beyond, start.x]], (0.01, 0.01));
        assert!(paths[0].points[0].distance(fold) < 1e-3);
        assert_eq!(*paths[0].points.last().unwrap(), start);
    }

    #[test]
    fn a_run_drawn_past_a_fold_is_cut_back_to_it() {
        let e = Expression::parse("-(x^2)").unwrap();
        let f = facing(&e, (60.0, 30.0));
        let t0 = f.zero(Family::X, 0.0, 1.0, -3.0, 3.0);
        // Seen from above up to t0; the run overshoots by 0.3 in x.
        let mut paths = vec![run(
            &f,
            (0..=20).map(|k| -2.0 + (t0 + 0.3 + 2.0) * k as f64 / 20.0),
        )];
        let reach = stay(&paths);
        f.fix(&mut paths, &reach, (0.01, 0.01));
        let end = *paths[0].points.last().unwrap();
        assert!(
            end.distance(f.page(Family::X, 0.0, t0)) < 1e-3,
            "end {end:?}"
        );
        // A run that stops short of the fold is left as it is.
        let short: Vec<f64> = (0..=10)
            .map(|k| -2.0 + (t0 - 0.3 + 2.0) * k as f64 / 10.0)
            .collect();
        let mut paths = vec![run(&f, short.iter().copied())];
        let before = paths[0].points.clone();
        let reach = stay(&paths);
        f.fix(&mut paths, &reach, (0.01, 0.01));
        assert_eq!(paths[0].points, before);
    }

    #[test]
    fn a_back_facing_run_at_the_edge_of_the_domain_is_kept() {
        let e = Expression::parse("-(x^2)").unwrap();
        let f = facing(&e, (60.0, 30.0));
        let t0 = f.zero(Family::X, 0.0, 1.0, -3.0, 3.0);
        // From the fold to the far edge x = 3, all of it facing away: the run's end is
        // the end of its curve, not where the engine hid it.
        let mut paths = vec![run(
            &f,
            (0..=10).map(|k| t0 - 0.2 + (3.0 - t0 + 0.2) * k as f64 / 10.0),
        )];
        let before = paths[0].points.clone();
        let reach = stay(&paths);
        f.fix(&mut paths, &reach, (0.01, 0.01));
        assert_eq!(paths[0].points, before);
    }
}
