//! The accuracy report: how far the drawing on paper is from the truth, and at what cost.
//!
//! The error of a plot is measured on the page, in millimetres, between what is drawn and
//! the visible parts of the true surface's curves (the scene's grid lines x = xᵢ and
//! z = zⱼ as exact curves). The truth is stood in for by a *reference* drawing: the same
//! scene with [`Occlusion::Surface`] and adaptive sampling [`REFERENCE_DIVISOR`] times
//! finer than the finest rung of the ladder (at most [`REFERENCE_MM`]).
//!
//! [`run_report`] plots the scene once per [`Rung`] of a [`ladder`] (uniform sampling at
//! several densities, adaptive sampling at several tolerances, each with both occlusion
//! modes), times each run and compares its drawing with the reference:
//!
//! * both drawings are densified to points at most [`DENSIFY_MM`] apart along every path;
//! * the distance of a point to the other drawing is the exact distance to its nearest
//!   segment, found through a uniform grid of cells over the page (segments are cut to at
//!   most one cell and filed in every cell their bounding box touches);
//! * `error_mm` is the Hausdorff distance: the largest distance from a point of the
//!   drawing to the reference, or from a point of the reference to the drawing;
//! * `p99_mm` is the distance within which 99 % of the length of both lies: the error
//!   with the worst percent (typically the ends of lines on contours) left out;
//! * `extra_mm` is the length of the drawing farther than [`THRESHOLD_MM`] from the
//!   reference (drawn where the reference hides or draws nothing), `missing_mm` the length
//!   of the reference farther than [`THRESHOLD_MM`] from the drawing.
//!
//! Hidden runs (paths of kind [`Kind::Hidden`], drawn when a scene asks for them) are not
//! part of the picture and are left out of both drawings; the rungs and the reference are
//! plotted without them. See docs/accuracy.md for what the numbers say.
//!
//! Distances are taken in the rung's own page frame: refinement can find points beyond
//! the grid samples, and the page fit follows them, so two drawings of one scene can differ
//! by a similarity (a scale within a fraction of a percent and a shift). The reference is
//! mapped by that similarity before the comparison (see [`compare`]); what is left is the
//! error of the picture itself.
//!
//! The writers ([`write_table`], [`write_markdown`], [`write_csv`], [`write_chart_svg`])
//! format the rows; the library never prints.

use std::io::Write;
use std::time::Instant;

use glam::DVec2;
use rayon::prelude::*;

use crate::drawing::{Drawing, Path};
use crate::error::Result;
use crate::grid::Refine;
use crate::horizon::Kind;
use crate::scene::{plot, plot_with_stats, Occlusion, Scene, Stats};

/// Points of the densified drawings are at most this far apart along a path, mm.
pub const DENSIFY_MM: f64 = 0.01;

/// A point farther than this from the other drawing counts toward `extra_mm` or
/// `missing_mm`, mm: five times the densification step, a sixth of a 0.3 mm pen, and far
/// above the reference's own sampling error ([`REFERENCE_MM`]) and the engine's visibility
/// tolerance (0.01 mm).
pub const THRESHOLD_MM: f64 = 0.05;

/// The reference is sampled adaptively at the finest adaptive tolerance of the ladder
/// divided by this.
pub const REFERENCE_DIVISOR: f64 = 8.0;

/// The coarsest the reference's adaptive tolerance may be, mm (also used when the ladder
/// has no adaptive rung).
pub const REFERENCE_MM: f64 = 0.0015;

/// Pieces per grid interval of the uniform rungs of [`ladder`].
pub const UNIFORM_PIECES: [usize; 6] = [1, 2, 4, 8, 16, 32];

/// Tolerances, mm, of the adaptive rungs of [`ladder`].
pub const ADAPTIVE_MM: [f64; 6] = [0.4, 0.2, 0.1, 0.05, 0.025, 0.0125];

/// A run faster than this, in milliseconds, is repeated twice more and the median of the
/// three times is kept; a slower one is timed once.
pub const REPEAT_BELOW_MS: f64 = 500.0;

/// Far points: once the distance of a point to the other drawing is known to be `d`, the
/// next points along the path, up to `SKIP_FRACTION · d` of arc length away, are not
/// measured again as long as they are certainly farther than [`THRESHOLD_MM`] (distance is
/// 1-Lipschitz along a path). The largest distance is then exact to this fraction.
const SKIP_FRACTION: f64 = 0.005;

/// The most cells of the spatial grid; the cell size grows past it on big pages.
const MAX_CELLS: f64 = 2.0e6;

/// The smallest cell size, mm.
const MIN_CELL_MM: f64 = 0.25;

/// One setting of the ladder.
#[derive(Debug, Clone, PartialEq)]
pub struct Rung {
    /// A short name, e.g. "uniform 4, surface" or "adaptive 0.05 mm, lines".
    pub name: String,
    /// "uniform" or "adaptive".
    pub strategy: String,
    /// What hides the lines.
    pub occlusion: Occlusion,
    /// How the lines are sampled.
    pub refine: Refine,
}

impl Rung {
    /// The rung for `refine` and `occlusion`, named after them.
    pub fn new(refine: Refine, occlusion: Occlusion) -> Rung {
        let (strategy, setting) = match refine {
            Refine::Uniform(n) => ("uniform", format!("{n}")),
            Refine::Adaptive(t) => ("adaptive", format!("{t} mm")),
        };
        Rung {
            name: format!("{strategy} {setting}, {}", occlusion_name(occlusion)),
            strategy: strategy.to_string(),
            occlusion,
            refine,
        }
    }
}

/// The command-line spelling of an occlusion mode: "surface" or "lines".
pub fn occlusion_name(o: Occlusion) -> &'static str {
    match o {
        Occlusion::Surface => "surface",
        Occlusion::Lines => "lines",
    }
}

/// The default ladder: uniform sampling at [`UNIFORM_PIECES`] pieces per grid interval
/// and adaptive sampling at the tolerances [`ADAPTIVE_MM`], each with surface occlusion
/// and with line occlusion; ordered strategy by strategy, occlusion by occlusion, coarse
/// to fine.
pub fn ladder() -> Vec<Rung> {
    let mut out = Vec::new();
    for occlusion in [Occlusion::Surface, Occlusion::Lines] {
        for n in UNIFORM_PIECES {
            out.push(Rung::new(Refine::Uniform(n), occlusion));
        }
    }
    for occlusion in [Occlusion::Surface, Occlusion::Lines] {
        for t in ADAPTIVE_MM {
            out.push(Rung::new(Refine::Adaptive(t), occlusion));
        }
    }
    out
}

/// The measurements of one rung.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The setting.
    pub rung: Rung,
    /// Evaluations of f ([`Stats::evaluations`]).
    pub evaluations: usize,
    /// Run time of [`plot_with_stats`], milliseconds (median of three for fast runs).
    pub millis: f64,
    /// Hausdorff distance to the reference, mm: the largest distance from the drawing to
    /// the reference and back ([`f64::INFINITY`] if exactly one of them is empty).
    pub error_mm: f64,
    /// Length drawn farther than [`THRESHOLD_MM`] from the reference, mm.
    pub extra_mm: f64,
    /// Length of the reference farther than [`THRESHOLD_MM`] from the drawing, mm.
    pub missing_mm: f64,
    /// The distance within which 99 % of the length of both drawings lies
    /// ([`Comparison::p99_mm`]): the error away from the worst percent (typically the
    /// ends of lines at contours, see docs/accuracy.md).
    pub p99_mm: f64,
}

/// The adaptive tolerance of the reference for `ladder`: the finest adaptive tolerance
/// divided by [`REFERENCE_DIVISOR`], and never coarser than [`REFERENCE_MM`].
pub fn reference_tolerance(ladder: &[Rung]) -> f64 {
    ladder
        .iter()
        .filter_map(|r| match r.refine {
            Refine::Adaptive(t) => Some(t / REFERENCE_DIVISOR),
            Refine::Uniform(_) => None,
        })
        .fold(REFERENCE_MM, f64::min)
}

/// The reference scene for `scene` and `ladder`: surface occlusion, adaptive sampling at
/// [`reference_tolerance`].
pub fn reference_scene(scene: &Scene, ladder: &[Rung]) -> Scene {
    Scene {
        occlusion: Occlusion::Surface,
        refine: Refine::Adaptive(reference_tolerance(ladder)),
        want_hidden: false,
        ..scene.clone()
    }
}

/// Plots `scene` and times it: once if that took [`REPEAT_BELOW_MS`] or more, else three
/// times, keeping the median time. Returns the drawing, its stats and the milliseconds.
pub fn timed_plot(scene: &Scene) -> Result<(Drawing, Stats, f64)> {
    let run = || -> Result<(Drawing, Stats, f64)> {
        let t = Instant::now();
        let (d, s) = plot_with_stats(scene)?;
        Ok((d, s, t.elapsed().as_secs_f64() * 1e3))
    };
    let (drawing, stats, first) = run()?;
    if first >= REPEAT_BELOW_MS {
        return Ok((drawing, stats, first));
    }
    let mut times = [first, run()?.2, run()?.2];
    times.sort_by(f64::total_cmp);
    Ok((drawing, stats, times[1]))
}

/// Plots the reference of `scene` (see [`reference_scene`]), then every rung of `ladder`
/// (timed with [`timed_plot`], one after the other so that runs do not compete), and
/// measures each drawing against the reference with [`compare`].
pub fn run_report(scene: &Scene, ladder: &[Rung]) -> Result<Vec<Row>> {
    let reference = plot(&reference_scene(scene, ladder))?;
    let mut runs = Vec::with_capacity(ladder.len());
    for rung in ladder {
        let s = Scene {
            occlusion: rung.occlusion,
            refine: rung.refine,
            want_hidden: false,
            ..scene.clone()
        };
        runs.push((rung, timed_plot(&s)?));
    }
    Ok(runs
        .into_iter()
        .map(|(rung, (drawing, stats, millis))| {
            let c = compare(&drawing, &reference);
            Row {
                rung: rung.clone(),
                evaluations: stats.evaluations,
                millis,
                error_mm: c.error_mm,
                extra_mm: c.extra_mm,
                missing_mm: c.missing_mm,
                p99_mm: c.p99_mm,
            }
        })
        .collect())
}

/// How one drawing differs from a reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comparison {
    /// The largest distance from a point of the drawing to the reference, mm.
    pub to_reference_mm: f64,
    /// The largest distance from a point of the reference to the drawing, mm.
    pub from_reference_mm: f64,
    /// The larger of the two: the Hausdorff distance, mm.
    pub error_mm: f64,
    /// Length of the drawing farther than [`THRESHOLD_MM`] from the reference, mm.
    pub extra_mm: f64,
    /// Length of the reference farther than [`THRESHOLD_MM`] from the drawing, mm.
    pub missing_mm: f64,
    /// The distance within which 99 % of the length of both lies (the drawing's from the
    /// reference and the reference's from the drawing), mm: the error with the worst
    /// percent left out (read from 50 logarithmic bins a decade: at most 4.7 % high).
    pub p99_mm: f64,
    /// Length of the drawing, mm.
    pub drawn_mm: f64,
    /// Length of the reference, mm.
    pub reference_mm: f64,
    /// The scale of the similarity that took the reference into the drawing's page frame
    /// (1: same page fit).
    pub scale: f64,
}

/// The similarity of the page (scale k, shift t) that takes page points of the
/// projection `from` to those of `to`, when both are the same view fitted differently:
/// `to = k · from + t` on the X and Y rows. Falls back to the identity when `from` is
/// degenerate.
pub fn page_similarity(from: &[[f64; 4]; 3], to: &[[f64; 4]; 3]) -> (f64, DVec2) {
    let norm = |r: &[f64; 4]| (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    let (nf, nt) = (norm(&from[0]) + norm(&from[1]), norm(&to[0]) + norm(&to[1]));
    let k = nt / nf;
    if !(k.is_finite() && k > 0.0) {
        return (1.0, DVec2::ZERO);
    }
    (
        k,
        DVec2::new(to[0][3] - k * from[0][3], to[1][3] - k * from[1][3]),
    )
}

/// Compares `drawing` with `reference` (see the module doc): the reference is first
/// taken into the drawing's page frame by [`page_similarity`] of their projections.
/// Paths of kind [`Kind::Hidden`] (hidden runs, when a scene asks for them) are left out
/// of both.
pub fn compare(drawing: &Drawing, reference: &Drawing) -> Comparison {
    let (k, t) = page_similarity(&reference.projection, &drawing.projection);
    let seen = |p: &&Path| p.kind != Kind::Hidden;
    let mapped: Vec<Vec<DVec2>> = reference
        .paths
        .iter()
        .filter(seen)
        .map(|p| p.points.iter().map(|&q| q * k + t).collect())
        .collect();
    let drawn: Vec<Vec<DVec2>> = drawing
        .paths
        .iter()
        .filter(seen)
        .map(|p| p.points.clone())
        .collect();
    let mut c = compare_polylines(&drawn, &mapped);
    c.scale = k;
    c
}

/// [`compare`] on plain polylines in one page frame: `drawn` against `reference`.
pub fn compare_polylines(drawn: &[Vec<DVec2>], reference: &[Vec<DVec2>]) -> Comparison {
    let drawn_mm: f64 = drawn.iter().map(|p| polyline_length(p)).sum();
    let reference_mm: f64 = reference.iter().map(|p| polyline_length(p)).sum();
    let has = |v: &[Vec<DVec2>]| v.iter().any(|p| !p.is_empty());
    let (hd, hr) = (has(drawn), has(reference));
    let (to, from) = match (hd, hr) {
        (false, false) => (Directed::default(), Directed::default()),
        (true, false) | (false, true) => {
            return Comparison {
                to_reference_mm: if hd { f64::INFINITY } else { 0.0 },
                from_reference_mm: if hr { f64::INFINITY } else { 0.0 },
                error_mm: f64::INFINITY,
                extra_mm: drawn_mm,
                missing_mm: reference_mm,
                p99_mm: f64::INFINITY,
                drawn_mm,
                reference_mm,
                scale: 1.0,
            };
        }
        (true, true) => {
            let bounds = Bounds::of(drawn.iter().chain(reference));
            let ref_index = SegmentGrid::new(reference, bounds);
            let drawn_index = SegmentGrid::new(drawn, bounds);
            (
                directed(drawn, &ref_index),
                directed(reference, &drawn_index),
            )
        }
    };
    Comparison {
        to_reference_mm: to.max,
        from_reference_mm: from.max,
        error_mm: to.max.max(from.max),
        extra_mm: to.far_length,
        missing_mm: from.far_length,
        p99_mm: to.hist.merge(&from.hist).quantile(0.99),
        drawn_mm,
        reference_mm,
        scale: 1.0,
    }
}

/// Length of a polyline, mm.
pub fn polyline_length(points: &[DVec2]) -> f64 {
    points.windows(2).map(|w| w[0].distance(w[1])).sum()
}

/// The points of `points` densified so that consecutive ones are at most `step` apart
/// (every original point kept, each segment cut into equal pieces).
pub fn densify(points: &[DVec2], step: f64) -> Vec<DVec2> {
    let mut out = Vec::with_capacity(points.len());
    if let Some(&first) = points.first() {
        out.push(first);
    }
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        let n = (a.distance(b) / step).ceil().max(1.0) as usize;
        for i in 1..n {
            let s = i as f64 / n as f64;
            out.push(a * (1.0 - s) + b * s);
        }
        out.push(b);
    }
    out
}

/// The result of measuring one set of polylines against another.
#[derive(Debug, Clone, Default)]
struct Directed {
    /// Largest distance of a point.
    max: f64,
    /// Length farther than the threshold.
    far_length: f64,
    /// Length by distance.
    hist: Histogram,
}

/// Bins of a [`Histogram`] per decade of distance.
const BINS_PER_DECADE: f64 = 50.0;
/// The smallest distance a [`Histogram`] tells apart, mm (below it: the first bin).
const HIST_MIN_MM: f64 = 1e-6;
/// Bins of a [`Histogram`]: 1e−6 to 1e4 mm.
const HIST_BINS: usize = 10 * BINS_PER_DECADE as usize + 1;

/// Length by distance, in logarithmic bins (50 a decade, so a percentile read from it is
/// at most 4.7 % high).
#[derive(Debug, Clone)]
struct Histogram(Vec<f64>);

impl Default for Histogram {
    fn default() -> Self {
        Histogram(vec![0.0; HIST_BINS])
    }
}

impl Histogram {
    fn add(&mut self, d: f64, length: f64) {
        let b = if d <= HIST_MIN_MM {
            0
        } else {
            (((d / HIST_MIN_MM).log10() * BINS_PER_DECADE).ceil() as usize).min(HIST_BINS - 1)
        };
        self.0[b] += length;
    }

    fn merge(mut self, other: &Histogram) -> Histogram {
        for (a, b) in self.0.iter_mut().zip(&other.0) {
            *a += b;
        }
        self
    }

    /// The distance within which the fraction `q` of the length lies (the upper edge of
    /// the bin where it is reached); 0 for no length.
    fn quantile(&self, q: f64) -> f64 {
        let total: f64 = self.0.iter().sum();
        if total <= 0.0 {
            return 0.0;
        }
        let mut acc = 0.0;
        for (b, w) in self.0.iter().enumerate() {
            acc += w;
            if acc >= q * total {
                return if b == 0 {
                    HIST_MIN_MM
                } else {
                    HIST_MIN_MM * 10f64.powf(b as f64 / BINS_PER_DECADE)
                };
            }
        }
        f64::INFINITY
    }
}

/// Measures every densified point of `lines` against `index`: the largest distance and
/// the length farther than [`THRESHOLD_MM`] (each point stands for half of each
/// sub-segment it ends). Points certainly far are skipped as [`SKIP_FRACTION`] says; the
/// last point of every path is always measured.
fn directed(lines: &[Vec<DVec2>], index: &SegmentGrid) -> Directed {
    lines
        .par_iter()
        .map(|path| {
            let pts = densify(path, DENSIFY_MM);
            let mut out = Directed::default();
            // The last exactly measured distance and the arc length walked since.
            let mut last: Option<(f64, f64)> = None;
            let mut dists = Vec::with_capacity(pts.len());
            for (i, &p) in pts.iter().enumerate() {
                let step = if i > 0 { pts[i - 1].distance(p) } else { 0.0 };
                let d = match last {
                    Some((de, arc)) => {
                        let arc = arc + step;
                        let end = i + 1 == pts.len();
                        if !end && de - arc > THRESHOLD_MM && arc <= SKIP_FRACTION * de {
                            last = Some((de, arc));
                            // Known to be far; the value stands in for the bound.
                            de - arc
                        } else {
                            let d = index.nearest(p, de + arc);
                            last = Some((d, 0.0));
                            d
                        }
                    }
                    None => {
                        let d = index.nearest(p, f64::INFINITY);
                        last = Some((d, 0.0));
                        d
                    }
                };
                out.max = out.max.max(d);
                dists.push(d);
            }
            for (w, d) in pts.windows(2).zip(dists.windows(2)) {
                let len = w[0].distance(w[1]);
                let far = (d[0] > THRESHOLD_MM) as u8 + (d[1] > THRESHOLD_MM) as u8;
                out.far_length += 0.5 * len * far as f64;
                out.hist.add(d[0], 0.5 * len);
                out.hist.add(d[1], 0.5 * len);
            }
            out
        })
        .reduce(Directed::default, |a, b| Directed {
            max: a.max.max(b.max),
            far_length: a.far_length + b.far_length,
            hist: a.hist.merge(&b.hist),
        })
}

/// An axis-aligned box on the page.
#[derive(Debug, Clone, Copy)]
struct Bounds {
    lo: DVec2,
    hi: DVec2,
}

impl Bounds {
    fn of<'a>(lines: impl Iterator<Item = &'a Vec<DVec2>>) -> Bounds {
        let mut b = Bounds {
            lo: DVec2::splat(f64::INFINITY),
            hi: DVec2::splat(f64::NEG_INFINITY),
        };
        for p in lines.flatten() {
            if p.is_finite() {
                b.lo = b.lo.min(*p);
                b.hi = b.hi.max(*p);
            }
        }
        b
    }
}

/// Segments filed in a uniform grid of square cells (compressed rows: `start[c]..start[c+1]`
/// of `items` are the segments touching cell c).
struct SegmentGrid {
    origin: DVec2,
    cell: f64,
    nx: usize,
    ny: usize,
    start: Vec<u32>,
    items: Vec<u32>,
    segs: Vec<(DVec2, DVec2)>,
}

impl SegmentGrid {
    fn new(lines: &[Vec<DVec2>], b: Bounds) -> SegmentGrid {
        let size = (b.hi - b.lo).max(DVec2::splat(1e-6));
        let cell = (size.x * size.y / MAX_CELLS).sqrt().max(MIN_CELL_MM);
        let origin = b.lo - DVec2::splat(cell);
        let nx = (size.x / cell).ceil() as usize + 3;
        let ny = (size.y / cell).ceil() as usize + 3;
        // Segments cut to at most one cell.
        let mut segs = Vec::new();
        for path in lines {
            if path.len() == 1 {
                segs.push((path[0], path[0]));
            }
            for w in path.windows(2) {
                let (a, b) = (w[0], w[1]);
                let n = (a.distance(b) / cell).ceil().max(1.0) as usize;
                let mut p = a;
                for i in 1..=n {
                    let q = if i == n {
                        b
                    } else {
                        let s = i as f64 / n as f64;
                        a * (1.0 - s) + b * s
                    };
                    segs.push((p, q));
                    p = q;
                }
            }
        }
        let mut g = SegmentGrid {
            origin,
            cell,
            nx,
            ny,
            start: vec![0; nx * ny + 1],
            items: Vec::new(),
            segs,
        };
        let ranges: Vec<(usize, usize, usize, usize)> = g
            .segs
            .iter()
            .map(|&(a, b)| {
                let (i0, j0) = g.cell_of(a.min(b));
                let (i1, j1) = g.cell_of(a.max(b));
                (i0, i1, j0, j1)
            })
            .collect();
        for &(i0, i1, j0, j1) in &ranges {
            for j in j0..=j1 {
                for i in i0..=i1 {
                    g.start[j * nx + i + 1] += 1;
                }
            }
        }
        for c in 0..nx * ny {
            g.start[c + 1] += g.start[c];
        }
        let mut fill = g.start.clone();
        g.items = vec![0; g.start[nx * ny] as usize];
        for (s, &(i0, i1, j0, j1)) in ranges.iter().enumerate() {
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let c = j * nx + i;
                    g.items[fill[c] as usize] = s as u32;
                    fill[c] += 1;
                }
            }
        }
        g
    }

    /// The cell holding `p`, clamped to the grid.
    fn cell_of(&self, p: DVec2) -> (usize, usize) {
        let q = (p - self.origin) / self.cell;
        let i = (q.x.floor().max(0.0) as usize).min(self.nx - 1);
        let j = (q.y.floor().max(0.0) as usize).min(self.ny - 1);
        (i, j)
    }

    /// The distance from `p` to the nearest segment, or `bound` if none is nearer (the
    /// caller knows the distance is at most `bound`).
    fn nearest(&self, p: DVec2, bound: f64) -> f64 {
        let (ci, cj) = self.cell_of(p);
        let (ci, cj) = (ci as isize, cj as isize);
        // Distance from p to the edges of its own cell: everything outside the block of
        // rings 0..=k is at least k·cell + margin away.
        let c0 = self.origin + DVec2::new(ci as f64, cj as f64) * self.cell;
        let rel = p - c0;
        let margin = rel
            .x
            .min(rel.y)
            .min(self.cell - rel.x)
            .min(self.cell - rel.y)
            .max(0.0);
        let mut best = bound;
        let kmax = self.nx.max(self.ny) as isize;
        let visit = |i: isize, j: isize, best: &mut f64| {
            if i < 0 || j < 0 || i >= self.nx as isize || j >= self.ny as isize {
                return;
            }
            let c = j as usize * self.nx + i as usize;
            for &s in &self.items[self.start[c] as usize..self.start[c + 1] as usize] {
                let (a, b) = self.segs[s as usize];
                let d = crate::grid::distance_to_segment(p, a, b);
                if d < *best {
                    *best = d;
                }
            }
        };
        for k in 0..=kmax {
            if k == 0 {
                visit(ci, cj, &mut best);
            } else {
                for i in ci - k..=ci + k {
                    visit(i, cj - k, &mut best);
                    visit(i, cj + k, &mut best);
                }
                for j in cj - k + 1..cj + k {
                    visit(ci - k, j, &mut best);
                    visit(ci + k, j, &mut best);
                }
            }
            if best <= k as f64 * self.cell + margin {
                break;
            }
        }
        best
    }
}

/// A number in a table cell: `inf` for infinity, else `decimals` places.
fn cell(v: f64, decimals: usize) -> String {
    if v.is_infinite() {
        "inf".to_string()
    } else {
        format!("{v:.decimals$}")
    }
}

/// Columns of the tables.
const COLUMNS: usize = 7;

/// The table's columns for one row: setting, evaluations, run time, error, p99, extra,
/// missing.
fn columns(r: &Row) -> [String; COLUMNS] {
    [
        r.rung.name.clone(),
        r.evaluations.to_string(),
        cell(r.millis, 2),
        cell(r.error_mm, 4),
        cell(r.p99_mm, 4),
        cell(r.extra_mm, 1),
        cell(r.missing_mm, 1),
    ]
}

const HEADERS: [&str; COLUMNS] = [
    "setting",
    "evaluations",
    "run time ms",
    "error mm",
    "p99 mm",
    "extra mm",
    "missing mm",
];

/// Writes the rows as an aligned text table: setting, evaluations, run time (ms), error
/// (Hausdorff, mm), p99 (mm), extra and missing length (mm); the setting left-aligned,
/// numbers right-aligned, `inf` for infinity.
pub fn write_table(rows: &[Row], mut w: impl Write) -> Result<()> {
    let body: Vec<[String; COLUMNS]> = rows.iter().map(columns).collect();
    let mut width = HEADERS.map(|h| h.chars().count());
    for r in &body {
        for (c, s) in r.iter().enumerate() {
            width[c] = width[c].max(s.chars().count());
        }
    }
    let line = |cells: [&str; COLUMNS]| -> String {
        let mut s = String::new();
        for (c, v) in cells.iter().enumerate() {
            let pad = width[c] - v.chars().count();
            if c == 0 {
                s.push_str(v);
                s.push_str(&" ".repeat(pad));
            } else {
                s.push_str("  ");
                s.push_str(&" ".repeat(pad));
                s.push_str(v);
            }
        }
        s.trim_end().to_string()
    };
    writeln!(w, "{}", line(HEADERS))?;
    let total: usize = width.iter().sum::<usize>() + 2 * (width.len() - 1);
    writeln!(w, "{}", "-".repeat(total))?;
    for r in &body {
        writeln!(w, "{}", line(r.each_ref().map(|s| s.as_str())))?;
    }
    Ok(())
}

/// Writes the rows as a Markdown table (same columns as [`write_table`]).
pub fn write_markdown(rows: &[Row], mut w: impl Write) -> Result<()> {
    writeln!(w, "| {} |", HEADERS.join(" | "))?;
    writeln!(w, "| --- | ---: | ---: | ---: | ---: | ---: | ---: |")?;
    for r in rows {
        writeln!(w, "| {} |", columns(r).join(" | "))?;
    }
    Ok(())
}

/// Writes the rows as CSV with a header line: name, strategy, occlusion, the sampling
/// parameter (pieces per grid interval or tolerance in mm), evaluations, millis,
/// error_mm, extra_mm, missing_mm, p99_mm. Numbers in full precision (`inf` for
/// infinity).
pub fn write_csv(rows: &[Row], mut w: impl Write) -> Result<()> {
    writeln!(
        w,
        "name,strategy,occlusion,parameter,evaluations,millis,error_mm,extra_mm,missing_mm,p99_mm"
    )?;
    for r in rows {
        let param = match r.rung.refine {
            Refine::Uniform(n) => n.to_string(),
            Refine::Adaptive(t) => t.to_string(),
        };
        writeln!(
            w,
            "\"{}\",{},{},{},{},{},{},{},{},{}",
            r.rung.name.replace('"', "\"\""),
            r.rung.strategy,
            occlusion_name(r.rung.occlusion),
            param,
            r.evaluations,
            r.millis,
            r.error_mm,
            r.extra_mm,
            r.missing_mm,
            r.p99_mm
        )?;
    }
    Ok(())
}

/// Escapes text for SVG.
fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A decade tick label: 0.001, 0.01, …, 1, 10, 1000, 1e+06.
fn decade_label(e: i32) -> String {
    if (-4..=0).contains(&e) {
        format!("{:.*}", (-e) as usize, 10f64.powi(e))
    } else if (1..=5).contains(&e) {
        format!("{}", 10u64.pow(e as u32))
    } else {
        format!("1e{e}")
    }
}

/// A log axis over decades `lo..=hi` (exponents).
struct LogAxis {
    lo: i32,
    hi: i32,
}

impl LogAxis {
    /// The decades enclosing the positive finite values (clamped to `floor`).
    fn of(values: impl Iterator<Item = f64>, floor: f64) -> LogAxis {
        let (mut a, mut b) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.filter(|v| v.is_finite()) {
            let v = v.max(floor);
            a = a.min(v);
            b = b.max(v);
        }
        if a > b {
            (a, b) = (1.0, 10.0);
        }
        let lo = a.log10().floor() as i32;
        let mut hi = (b.log10() - 1e-9).ceil() as i32;
        if hi <= lo {
            hi = lo + 1;
        }
        LogAxis { lo, hi }
    }

    /// Position of `v` in 0..1 along the axis.
    fn t(&self, v: f64) -> f64 {
        (v.log10() - self.lo as f64) / (self.hi - self.lo) as f64
    }
}

/// Writes a chart of error (mm) against run time (ms), both on log axes, as an SVG sized
/// in millimetres: one polyline with markers per strategy × occlusion (in ladder order),
/// decade ticks with labels and minor ticks, dashed guides at 0.1 and 0.025 mm, axis
/// titles and a legend. Errors below 1e−4 mm and times below 1e−3 ms are drawn at those
/// floors; infinite errors are left out.
pub fn write_chart_svg(rows: &[Row], mut w: impl Write) -> Result<()> {
    const W: f64 = 180.0;
    const H: f64 = 120.0;
    let (x0, x1, y0, y1) = (22.0, 128.0, 8.0, 104.0);
    let ms = |r: &Row| r.millis.max(1e-3);
    let mm = |r: &Row| r.error_mm.max(1e-4);
    let shown: Vec<&Row> = rows
        .iter()
        .filter(|r| r.error_mm.is_finite() && r.millis.is_finite())
        .collect();
    let ax = LogAxis::of(shown.iter().map(|r| ms(r)), 1e-3);
    let ay = LogAxis::of(shown.iter().map(|r| mm(r)).chain([0.025, 0.1]), 1e-4);
    let px = |v: f64| x0 + (x1 - x0) * ax.t(v);
    let py = |v: f64| y1 - (y1 - y0) * ay.t(v);
    let f = |v: f64| format!("{v:.3}");

    writeln!(
        w,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}mm" height="{H}mm" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="3">"#
    )?;
    writeln!(
        w,
        r#"<rect x="0" y="0" width="{W}" height="{H}" fill="white"/>"#
    )?;
    // Grid, ticks and labels.
    for e in ax.lo..=ax.hi {
        let x = px(10f64.powi(e));
        writeln!(
            w,
            r##"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="#ddd" stroke-width="0.2"/>"##,
            f(x),
            f(y0),
            f(x),
            f(y1)
        )?;
        writeln!(
            w,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            f(x),
            f(y1 + 5.0),
            decade_label(e)
        )?;
        if e < ax.hi {
            for m in 2..10 {
                let x = px(m as f64 * 10f64.powi(e));
                writeln!(
                    w,
                    r#"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="black" stroke-width="0.2"/>"#,
                    f(x),
                    f(y1),
                    f(x),
                    f(y1 + 1.0)
                )?;
            }
        }
        writeln!(
            w,
            r#"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="black" stroke-width="0.25"/>"#,
            f(x),
            f(y1),
            f(x),
            f(y1 + 2.0)
        )?;
    }
    for e in ay.lo..=ay.hi {
        let y = py(10f64.powi(e));
        writeln!(
            w,
            r##"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="#ddd" stroke-width="0.2"/>"##,
            f(x0),
            f(y),
            f(x1),
            f(y)
        )?;
        writeln!(
            w,
            r#"<text x="{}" y="{}" text-anchor="end">{}</text>"#,
            f(x0 - 3.0),
            f(y + 1.0),
            decade_label(e)
        )?;
        if e < ay.hi {
            for m in 2..10 {
                let y = py(m as f64 * 10f64.powi(e));
                writeln!(
                    w,
                    r#"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="black" stroke-width="0.2"/>"#,
                    f(x0 - 1.0),
                    f(y),
                    f(x0),
                    f(y)
                )?;
            }
        }
        writeln!(
            w,
            r#"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="black" stroke-width="0.25"/>"#,
            f(x0 - 2.0),
            f(y),
            f(x0),
            f(y)
        )?;
    }
    for (g, label) in [(0.1, "0.1 mm"), (0.025, "0.025 mm")] {
        let y = py(g);
        writeln!(
            w,
            r##"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="#888" stroke-width="0.25" stroke-dasharray="1.5 1"/>"##,
            f(x0),
            f(y),
            f(x1),
            f(y)
        )?;
        writeln!(
            w,
            r##"<text x="{}" y="{}" text-anchor="end" fill="#666" font-size="2.5">{label}</text>"##,
            f(x1 - 1.0),
            f(y - 0.8)
        )?;
    }
    writeln!(
        w,
        r#"<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="black" stroke-width="0.3"/>"#,
        f(x0),
        f(y0),
        f(x1 - x0),
        f(y1 - y0)
    )?;
    writeln!(
        w,
        r#"<text x="{}" y="{}" text-anchor="middle" font-size="3.5">run time (ms)</text>"#,
        f(0.5 * (x0 + x1)),
        f(y1 + 11.0)
    )?;
    writeln!(
        w,
        r#"<text x="0" y="0" text-anchor="middle" font-size="3.5" transform="translate(6 {}) rotate(-90)">error (mm)</text>"#,
        f(0.5 * (y0 + y1))
    )?;

    // Series, in order of first appearance.
    let mut keys: Vec<(String, Occlusion)> = Vec::new();
    for r in rows {
        let k = (r.rung.strategy.clone(), r.rung.occlusion);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    const COLORS: [&str; 6] = [
        "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
    ];
    let marker = |square: bool, x: f64, y: f64, color: &str, filled: bool| -> String {
        let fill = if filled { color } else { "white" };
        if !square {
            format!(
                r#"<circle cx="{}" cy="{}" r="1.1" fill="{fill}" stroke="{color}" stroke-width="0.35"/>"#,
                f(x),
                f(y)
            )
        } else {
            format!(
                r#"<rect x="{}" y="{}" width="2" height="2" fill="{fill}" stroke="{color}" stroke-width="0.35"/>"#,
                f(x - 1.0),
                f(y - 1.0)
            )
        }
    };
    for (n, (strategy, occlusion)) in keys.iter().enumerate() {
        let color = COLORS[n % COLORS.len()];
        let square = strategy != "uniform";
        let filled = *occlusion == Occlusion::Surface;
        let dash = if filled {
            ""
        } else {
            r#" stroke-dasharray="2 1""#
        };
        let pts: Vec<(f64, f64)> = shown
            .iter()
            .filter(|r| &r.rung.strategy == strategy && r.rung.occlusion == *occlusion)
            .map(|r| (px(ms(r)), py(mm(r))))
            .collect();
        if pts.len() >= 2 {
            let list: Vec<String> = pts
                .iter()
                .map(|&(x, y)| format!("{},{}", f(x), f(y)))
                .collect();
            writeln!(
                w,
                r#"<polyline points="{}" fill="none" stroke="{color}" stroke-width="0.4"{dash}/>"#,
                list.join(" ")
            )?;
        }
        for &(x, y) in &pts {
            writeln!(w, "{}", marker(square, x, y, color, filled))?;
        }
        // Legend entry.
        let ly = y0 + 4.0 + 6.0 * n as f64;
        let lx = x1 + 6.0;
        writeln!(
            w,
            r#"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="{color}" stroke-width="0.4"{dash}/>"#,
            f(lx),
            f(ly),
            f(lx + 8.0),
            f(ly)
        )?;
        writeln!(w, "{}", marker(square, lx + 4.0, ly, color, filled))?;
        writeln!(
            w,
            r#"<text x="{}" y="{}">{}</text>"#,
            f(lx + 10.0),
            f(ly + 1.0),
            xml(&format!("{strategy}, {}", occlusion_name(*occlusion)))
        )?;
    }
    writeln!(w, "</svg>")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drawing::{Family, Page};
    use crate::expr::Expression;

    fn drawing(paths: Vec<Vec<DVec2>>) -> Drawing {
        Drawing {
            expression: "0".into(),
            x_range: [-1.0, 1.0],
            z_range: [-1.0, 1.0],
            projection: [
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
            ],
            page: Page {
                width: 210.0,
                height: 297.0,
            },
            pen_width: 0.3,
            paths: paths
                .into_iter()
                .map(|points| Path {
                    family: Family::X,
                    at: 0.0,
                    kind: Kind::Visible,
                    points,
                })
                .collect(),
        }
    }

    fn v(x: f64, y: f64) -> DVec2 {
        DVec2::new(x, y)
    }

    /// A small deterministic generator (no dependency needed).
    fn lcg(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn report_ladder_covers_both_strategies_and_occlusions() {
        let l = ladder();
        assert_eq!(l.len(), 24);
        for strategy in ["uniform", "adaptive"] {
            for o in [Occlusion::Surface, Occlusion::Lines] {
                let n = l
                    .iter()
                    .filter(|r| r.strategy == strategy && r.occlusion == o)
                    .count();
                assert_eq!(n, 6, "{strategy} {o:?}");
            }
        }
        assert_eq!(l[3].name, "uniform 8, surface");
        assert_eq!(l[21].name, "adaptive 0.05 mm, lines");
        assert_eq!(reference_tolerance(&l), REFERENCE_MM);
        assert_eq!(reference_tolerance(&l[..6]), REFERENCE_MM);
        let fine = [Rung::new(Refine::Adaptive(0.004), Occlusion::Lines)];
        assert_eq!(reference_tolerance(&fine), 0.0005);
    }

    #[test]
    fn report_identical_drawings_have_no_error() {
        let a = drawing(vec![vec![v(10.0, 10.0), v(50.0, 30.0), v(60.0, 90.0)]]);
        let c = compare(&a, &a);
        assert!(c.error_mm < 1e-12, "{c:?}");
        assert!(c.p99_mm <= 1e-6, "{c:?}");
        assert_eq!(c.extra_mm, 0.0);
        assert_eq!(c.missing_mm, 0.0);
        assert!((c.drawn_mm - c.reference_mm).abs() < 1e-12);
        // A short stray piece among 10 m of agreement moves the error, not the p99.
        let long: Vec<Vec<DVec2>> = (0..100)
            .map(|k| vec![v(10.0, 10.0 + k as f64), v(110.0, 10.0 + k as f64)])
            .collect();
        let mut stray = long.clone();
        stray.push(vec![v(10.0, 10.5), v(12.0, 10.5)]);
        let c = compare(&drawing(stray), &drawing(long));
        assert!((c.error_mm - 0.5).abs() < 1e-9 && c.p99_mm < 1e-5, "{c:?}");
        assert!(
            (c.extra_mm - 2.0).abs() < 1e-9 && c.missing_mm == 0.0,
            "{c:?}"
        );
    }

    #[test]
    fn report_shift_is_the_error_and_counts_as_extra_and_missing_past_the_threshold() {
        let line = |dy: f64| vec![v(10.0, 10.0 + dy), v(110.0, 10.0 + dy)];
        let r = drawing(vec![line(0.0)]);
        // Below the threshold: an error, but nothing extra or missing.
        let c = compare(&drawing(vec![line(0.03)]), &r);
        assert!((c.error_mm - 0.03).abs() < 1e-9, "{c:?}");
        assert!(c.p99_mm >= 0.03 && c.p99_mm <= 0.03 * 1.05, "{c:?}");
        assert_eq!((c.extra_mm, c.missing_mm), (0.0, 0.0));
        // Above: the whole line is extra, and the reference's whole line is missing.
        let c = compare(&drawing(vec![line(0.2)]), &r);
        assert!((c.error_mm - 0.2).abs() < 1e-9, "{c:?}");
        assert!((c.extra_mm - 100.0).abs() < 1e-6 && (c.missing_mm - 100.0).abs() < 1e-6);
    }

    #[test]
    fn report_extra_and_missing_pieces_are_measured() {
        let r = drawing(vec![vec![v(10.0, 10.0), v(110.0, 10.0)]]);
        // The drawing stops 30 mm short and adds a piece 40 mm away.
        let d = drawing(vec![
            vec![v(10.0, 10.0), v(80.0, 10.0)],
            vec![v(20.0, 50.0), v(45.0, 50.0)],
        ]);
        let c = compare(&d, &r);
        // 55 of 195 mm are far: the 99th percentile is far too.
        assert!(c.p99_mm > 20.0, "{c:?}");
        assert!((c.to_reference_mm - 40.0).abs() < 0.2 + 1e-9, "{c:?}");
        assert!((c.from_reference_mm - 30.0).abs() < 1e-9, "{c:?}");
        assert!((c.error_mm - 40.0).abs() < 0.2 + 1e-9);
        assert!((c.extra_mm - 25.0).abs() < 0.02, "{c:?}");
        assert!((c.missing_mm - (30.0 - THRESHOLD_MM)).abs() < 0.02, "{c:?}");
        // An empty drawing misses everything.
        let c = compare(&drawing(vec![]), &r);
        assert!(c.error_mm.is_infinite() && (c.missing_mm - 100.0).abs() < 1e-9);
        let c = compare(&drawing(vec![]), &drawing(vec![]));
        assert_eq!(c.error_mm, 0.0);
    }

    #[test]
    fn report_nearest_matches_brute_force() {
        let mut s = 7u64;
        let mut lines = Vec::new();
        for _ in 0..40 {
            let mut p = v(200.0 * lcg(&mut s), 280.0 * lcg(&mut s));
            let mut line = vec![p];
            for _ in 0..(1 + (lcg(&mut s) * 8.0) as usize) {
                p += v(lcg(&mut s) - 0.5, lcg(&mut s) - 0.5) * 30.0 * lcg(&mut s);
                line.push(p);
            }
            lines.push(line);
        }
        let g = SegmentGrid::new(&lines, Bounds::of(lines.iter()));
        for _ in 0..3000 {
            let p = v(260.0 * lcg(&mut s) - 30.0, 340.0 * lcg(&mut s) - 30.0);
            let brute = lines
                .iter()
                .flat_map(|l| l.windows(2))
                .map(|w| crate::grid::distance_to_segment(p, w[0], w[1]))
                .fold(f64::INFINITY, f64::min);
            let got = g.nearest(p, f64::INFINITY);
            assert!((got - brute).abs() < 1e-9, "{p}: {got} vs {brute}");
        }
    }

    #[test]
    fn report_page_fit_differences_are_not_errors() {
        let a = drawing(vec![vec![v(10.0, 10.0), v(50.0, 30.0)]]);
        let mut b = a.clone();
        // The same view fitted 2 % larger and shifted.
        for r in 0..2 {
            for c in 0..4 {
                b.projection[r][c] *= 1.02;
            }
            b.projection[r][3] += 3.0;
        }
        for p in &mut b.paths[0].points {
            *p = *p * 1.02 + DVec2::splat(3.0);
        }
        let c = compare(&a, &b);
        assert!(c.error_mm < 1e-9, "{c:?}");
        assert!((c.scale - 1.0 / 1.02).abs() < 1e-12);
    }

    #[test]
    fn report_densify_keeps_ends_and_step() {
        let p = densify(
            &[v(0.0, 0.0), v(0.1, 0.0), v(0.1, 0.0), v(0.1, 0.035)],
            0.01,
        );
        assert_eq!(p.first(), Some(&v(0.0, 0.0)));
        assert_eq!(p.last(), Some(&v(0.1, 0.035)));
        assert!(p.windows(2).all(|w| w[0].distance(w[1]) <= 0.01 + 1e-12));
        assert!((polyline_length(&p) - 0.135).abs() < 1e-12);
    }

    fn rows() -> Vec<Row> {
        let l = ladder();
        l.iter()
            .enumerate()
            .map(|(i, rung)| Row {
                rung: rung.clone(),
                evaluations: 1000 * (i + 1),
                millis: 0.5 * (i + 1) as f64,
                error_mm: 1.0 / (i + 1) as f64,
                extra_mm: 12.5,
                missing_mm: if i == 0 { f64::INFINITY } else { 0.0 },
                p99_mm: 0.5 / (i + 1) as f64,
            })
            .collect()
    }

    #[test]
    fn report_table_is_aligned() {
        let mut out = Vec::new();
        write_table(&rows(), &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 2 + 24);
        assert!(lines[0].starts_with("setting") && lines[0].ends_with("missing mm"));
        // Right-aligned numbers: every data line has the same length as the header.
        for l in &lines[2..] {
            assert_eq!(l.len(), lines[0].len(), "{l}");
        }
        assert!(lines[2].contains("uniform 1, surface") && lines[2].ends_with("inf"));
        let mut md = Vec::new();
        write_markdown(&rows(), &mut md).unwrap();
        assert_eq!(String::from_utf8(md).unwrap().lines().count(), 26);
    }

    #[test]
    fn report_csv_has_a_header_and_a_line_per_row() {
        let mut out = Vec::new();
        write_csv(&rows(), &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 25);
        assert_eq!(lines[0].split(',').count(), 10);
        assert_eq!(
            lines[1],
            "\"uniform 1, surface\",uniform,surface,1,1000,0.5,1,12.5,inf,0.5"
        );
        assert!(lines[16].starts_with("\"adaptive 0.05 mm, surface\",adaptive,surface,0.05,"));
    }

    #[test]
    fn report_chart_is_svg_in_mm_with_a_series_per_strategy_and_occlusion() {
        let mut out = Vec::new();
        write_chart_svg(&rows(), &mut out).unwrap();
        let s = String::from_utf8(out).unwrap();
        assert!(s.starts_with(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"180mm\" height=\"120mm\""
        ));
        assert!(s.trim_end().ends_with("</svg>"));
        assert_eq!(s.matches("<polyline").count(), 4);
        assert_eq!(
            s.matches("<circle").count() + s.matches("<rect x=\"").count() - 2,
            24 + 4
        );
        for label in [
            "run time (ms)",
            "error (mm)",
            "uniform, surface",
            "adaptive, lines",
            ">0.1<",
            ">10<",
        ] {
            assert!(s.contains(label), "{label}");
        }
        // Every element is closed: each opening tag is self-closed or has a closing tag.
        let opening = s.matches('<').count() - s.matches("</").count();
        assert_eq!(opening, s.matches("/>").count() + s.matches("</").count());
        assert!(!s.contains("NaN") && !s.contains("inf"));
    }

    #[test]
    fn report_runs_on_a_small_scene() {
        let mut scene = Scene::new(Expression::parse("exp(-(x^2+z^2))").unwrap());
        scene.grid = (8, 8);
        let l = vec![
            Rung::new(Refine::Uniform(1), Occlusion::Lines),
            Rung::new(Refine::Adaptive(0.05), Occlusion::Surface),
            Rung::new(Refine::Adaptive(0.0125), Occlusion::Surface),
        ];
        let rows = run_report(&scene, &l).unwrap();
        assert_eq!(rows.len(), 3);
        for r in &rows {
            assert!(r.evaluations >= 64 && r.millis > 0.0, "{r:?}");
            assert!(r.error_mm.is_finite() && r.extra_mm >= 0.0 && r.missing_mm >= 0.0);
        }
        // Chords of an 8×8 grid are far from the curves; fine adaptive sampling is close.
        assert!(rows[0].error_mm > 1.0, "{:?}", rows[0]);
        assert!(rows[2].error_mm < rows[0].error_mm, "{rows:?}");
        assert!(rows[2].extra_mm < rows[0].extra_mm, "{rows:?}");
    }
}
