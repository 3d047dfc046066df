//! Sampling: the expression on an NX × NZ grid.
//!
//! This is the one place that decides what "no surface here" means: a sample that is NaN
//! or ±inf is undefined, and is stored as NaN for every later stage to see as a break.

use glam::DVec2;

use crate::error::{Error, Result};
use crate::expr::Expression;

/// The most samples a grid may have (2000 × 2000). Past this the grid is refused before
/// anything is allocated: each sample costs about 400 bytes along the pipeline (value,
/// page points of lines and pieces, silhouette share, paths), so this caps a plot at
/// roughly 1.6 GB.
pub const MAX_SAMPLES: usize = 4_000_000;

/// Bytes of memory one sample needs along the pipeline, for the refusal message: measured
/// 335–376 bytes a sample (samples, page points, lines, silhouette, paths, output).
const BYTES_PER_SAMPLE: usize = 400;

/// The sampled surface.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// The x of each column, increasing, both ends of the range included.
    pub xs: Vec<f64>,
    /// The z of each row, increasing, both ends of the range included.
    pub zs: Vec<f64>,
    /// `ys[j * xs.len() + i] = f(xs[i], zs[j])`, or NaN where f is not finite.
    pub ys: Vec<f64>,
}

impl Grid {
    /// Samples along x (the number of z-lines).
    pub fn nx(&self) -> usize {
        self.xs.len()
    }
    /// Samples along z (the number of x-lines).
    pub fn nz(&self) -> usize {
        self.zs.len()
    }
    /// The sample at column `i`, row `j` (NaN where undefined).
    pub fn y(&self, i: usize, j: usize) -> f64 {
        self.ys[j * self.xs.len() + i]
    }
    /// The smallest and largest defined sample, or `None` if none is defined.
    pub fn y_extent(&self) -> Option<(f64, f64)> {
        let mut it = self.ys.iter().copied().filter(|y| y.is_finite());
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), y| {
            (if y < lo { y } else { lo }, if y > hi { y } else { hi })
        }))
    }
}

/// `n` evenly spaced values from `lo` to `hi`, both included exactly. Written as a
/// weighted sum, not `lo + t·(hi − lo)`, so that `hi − lo` can never overflow.
pub fn spaced(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let last = (n - 1) as f64;
    (0..n)
        .map(|i| {
            if i == n - 1 {
                hi
            } else {
                let t = i as f64 / last;
                lo * (1.0 - t) + hi * t
            }
        })
        .collect()
}

/// Checks a grid size: both sides at least 2, and no more than [`MAX_SAMPLES`] samples.
pub fn check_size(nx: usize, nz: usize) -> Result<()> {
    if nx < 2 || nz < 2 {
        return Err(Error::setting(
            "--grid",
            format!("each side needs at least 2 samples, got {nx}x{nz}"),
        ));
    }
    match nx.checked_mul(nz) {
        Some(n) if n <= MAX_SAMPLES => Ok(()),
        n => {
            let bytes = n.map_or(f64::INFINITY, |n| n as f64 * BYTES_PER_SAMPLE as f64);
            Err(Error::setting(
                "--grid",
                format!(
                    "{nx}x{nz} would need about {} of memory; the limit is {} samples (about {})",
                    human_bytes(bytes),
                    MAX_SAMPLES,
                    human_bytes((MAX_SAMPLES * BYTES_PER_SAMPLE) as f64)
                ),
            ))
        }
    }
}

fn human_bytes(b: f64) -> String {
    const UNITS: [&str; 6] = ["B", "KB", "MB", "GB", "TB", "PB"];
    let mut v = b;
    let mut u = 0;
    while v >= 1000.0 && u + 1 < UNITS.len() {
        v /= 1000.0;
        u += 1;
    }
    if v.is_finite() {
        format!("{v:.1} {}", UNITS[u])
    } else {
        "more than 1 EB".to_string()
    }
}

/// Samples `expr` on `nx` × `nz` points over the two ranges (both ends included).
pub fn sample(
    expr: &Expression,
    x: (f64, f64),
    z: (f64, f64),
    nx: usize,
    nz: usize,
) -> Result<Grid> {
    check_size(nx, nz)?;
    Ok(sample_at(expr, spaced(x.0, x.1, nx), spaced(z.0, z.1, nz)))
}

/// Samples `expr` at every `(xs[i], zs[j])`; same layout and rules as [`sample`].
pub fn sample_at(expr: &Expression, xs: Vec<f64>, zs: Vec<f64>) -> Grid {
    use rayon::prelude::*;
    let nx = xs.len();
    let mut ys = vec![0.0; nx * zs.len()];
    // Rows are independent and each row is computed the same way whatever the thread
    // count, so the result is identical with any number of threads.
    ys.par_chunks_mut(nx.max(1))
        .zip(zs.par_iter())
        .for_each_init(Vec::new, |row, (out, &zj)| {
            expr.eval_row(&xs, zj, row);
            for (o, &y) in out.iter_mut().zip(row.iter()) {
                *o = if y.is_finite() { y } else { f64::NAN };
            }
        });
    Grid { xs, zs, ys }
}

/// A note on how the y range was chosen when no `--y-range` was given and the rule cut
/// the surface; `None` when nothing was cut.
#[derive(Debug, Clone, PartialEq)]
pub struct AutoClip {
    /// The range used.
    pub clip: Clip,
    /// Where a pole was found: (x, z) of the largest (or smallest) value probed.
    pub poles: Vec<(f64, f64)>,
}

/// The rule for poles: the y range is the samples' whole extent, unless f diverges. From
/// the most extreme sample of a side (top or bottom), a hill climb inside the domain
/// (`climb`) moves toward ever more extreme values with a step that halves whenever no
/// neighbour is better, down to 2^−30 of a grid spacing. Near a smooth extreme, however
/// narrow, the value has settled long before the last ten halvings; near a pole (1/r,
/// 1/r², ln r, tan) it keeps growing as the climb closes in. A side counts as diverging
/// when its value grows, over those last ten halvings, by more than the distance from the
/// extreme sample to the median sample (and by more than a thousandth of itself). A
/// diverging side is cut at the 2nd (98th) percentile of the samples widened by half the
/// distance between those percentiles, or at the extreme sample if that is nearer.
pub fn auto_clip(expr: &Expression, grid: &Grid) -> Option<AutoClip> {
    // At least eight defined samples.
    grid.ys.iter().filter(|y| y.is_finite()).nth(7)?;
    // The climbs first: a side whose value settles diverges whatever the median, and
    // only a side that may diverge needs the order statistics, which are the costly
    // part for a smooth f (a selection over every sample).
    let probes = [1.0, -1.0].map(|sign| probe(expr, grid, sign));
    if probes.iter().all(Option::is_none) {
        return None;
    }
    let mut v: Vec<f64> = grid.ys.iter().copied().filter(|y| y.is_finite()).collect();
    let Stats {
        q02,
        q50,
        q98,
        lo,
        hi,
    } = order_stats(&mut v);
    let spread = q98 - q02;
    let mut clip = Clip::NONE;
    let mut poles = Vec::new();
    for (sign, probe) in [1.0, -1.0].into_iter().zip(probes) {
        if let Some(at) = probe.and_then(|p| p.diverges(sign * q50)) {
            poles.push(at);
            // Never above the extreme sample: refinement near the pole would find values
            // without bound.
            if sign > 0.0 {
                clip.hi = (q98 + 0.5 * spread).min(hi);
            } else {
                clip.lo = (q02 - 0.5 * spread).max(lo);
            }
        }
    }
    (!poles.is_empty() && clip.lo < clip.hi).then_some(AutoClip { clip, poles })
}

/// The order statistics [`auto_clip`] uses, of the finite values `v` (at least one; left
/// in some order).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stats {
    q02: f64,
    q50: f64,
    q98: f64,
    /// The least and the greatest value.
    lo: f64,
    hi: f64,
}

/// [`Stats`] of `v`, nearest-rank percentiles.
fn order_stats(v: &mut [f64]) -> Stats {
    // Three selections instead of a sort: this runs on every plot. The median's selection
    // leaves the values below it before it and those above after it, so the other two
    // select in those halves only, one on each thread (an order statistic is one value,
    // however it is found).
    let rank = |p: f64| ((v.len() - 1) as f64 * p).round() as usize;
    let (k02, k50, k98) = (rank(0.02), rank(0.5), rank(0.98));
    let (below, &mut q50, above) = v.select_nth_unstable_by(k50, f64::total_cmp);
    // Each selection also leaves the values beyond its rank on its far side: the least
    // value lies among the 2 % below q02, the greatest among those above q98, so only
    // those are searched for them (in the total order, so the same whatever order the
    // selections left them in).
    let ((q02, lo), (q98, hi)) = rayon::join(
        || {
            if k02 < k50 {
                let (tail, &mut q, _) = below.select_nth_unstable_by(k02, f64::total_cmp);
                (q, tail.iter().copied().fold(q, total_min))
            } else {
                (q50, below.iter().copied().fold(q50, total_min))
            }
        },
        || {
            if k98 > k50 {
                let (_, &mut q, tail) = above.select_nth_unstable_by(k98 - k50 - 1, f64::total_cmp);
                (q, tail.iter().copied().fold(q, total_max))
            } else {
                (q50, above.iter().copied().fold(q50, total_max))
            }
        },
    );
    Stats {
        q02,
        q50,
        q98,
        lo,
        hi,
    }
}

/// The lesser of two values in the total order (`a` if they are equal there), so
/// that no NaN is swallowed and −0 and +0 are told apart whatever the grouping.
#[inline]
pub(crate) fn total_min(a: f64, b: f64) -> f64 {
    // Distinct numbers are ordered as numbers; only equal ones (±0) and NaNs need the
    // total order, which costs a few integer steps more on every call (millions per plot).
    if b < a {
        b
    } else if a < b || !b.total_cmp(&a).is_lt() {
        a
    } else {
        b
    }
}

/// The greater of two values in the total order (`a` if they are equal there), so
/// that no NaN is swallowed and −0 and +0 are told apart whatever the grouping.
#[inline]
pub(crate) fn total_max(a: f64, b: f64) -> f64 {
    // As in `total_min`.
    if b > a {
        b
    } else if a > b || !b.total_cmp(&a).is_gt() {
        a
    } else {
        b
    }
}

/// The greatest sample of `sign`·f and where it is: the first in row order (x fastest)
/// if several are equal; −∞ at the domain's first corner if none is greater than −∞.
fn first_greatest(grid: &Grid, sign: f64) -> (f64, (f64, f64)) {
    // Rows in parallel: each row's first greatest, then the first of those with the
    // greatest value (a later row only if greater).
    use rayon::prelude::*;
    let (best, at) = (0..grid.nz())
        .into_par_iter()
        .map(|j| {
            let (mut best, mut at) = (f64::NEG_INFINITY, None);
            for i in 0..grid.nx() {
                let y = sign * grid.y(i, j);
                if y > best {
                    (best, at) = (y, Some((grid.xs[i], grid.zs[j])));
                }
            }
            (best, at)
        })
        .reduce(
            || (f64::NEG_INFINITY, None),
            |a, b| if b.0 > a.0 { b } else { a },
        );
    (best, at.unwrap_or((grid.xs[0], grid.zs[0])))
}

/// What the climb from the most extreme sample of `sign`·f found (see [`auto_clip`]).
#[derive(Debug, Clone, Copy)]
struct Probe {
    /// The extreme sample's value (of `sign`·f).
    best: f64,
    /// How much the value grew over the last ten halvings of the step.
    growth: f64,
    /// Where the climb ended.
    at: (f64, f64),
}

impl Probe {
    /// Where f diverges, if the growth is more than the distance from the extreme sample
    /// to `median` (of `sign`·f); `None` also where that distance is not positive.
    fn diverges(&self, median: f64) -> Option<(f64, f64)> {
        let reach = self.best - median;
        if reach.is_nan() || reach <= 0.0 {
            return None;
        }
        (self.growth > reach).then_some(self.at)
    }
}

/// Climbs from the most extreme sample of `sign`·f; `None` where the value settled (it
/// grew by no more than a thousandth of itself over the last ten halvings) or the climb
/// gave no verdict: no divergence there, whatever the median.
fn probe(expr: &Expression, grid: &Grid, sign: f64) -> Option<Probe> {
    let (nx, nz) = (grid.nx(), grid.nz());
    let (best, at) = first_greatest(grid, sign);
    let f = |x: f64, z: f64| sign * expr.eval(x, z);
    let bounds = (grid.xs[0], grid.xs[nx - 1], grid.zs[0], grid.zs[nz - 1]);
    let h = (
        grid.xs[nx - 1] / (nx - 1) as f64 - grid.xs[0] / (nx - 1) as f64,
        grid.zs[nz - 1] / (nz - 1) as f64 - grid.zs[0] / (nz - 1) as f64,
    );
    let (v20, v30, at) = climb(f, at, best, h, bounds)?;
    let growth = v30 - v20;
    (growth > 1e-3 * v20.abs()).then_some(Probe { best, growth, at })
}

/// Hill climb on `f` from `start` (value `v`): tries 8 neighbours around the current
/// point at step `h` (per axis), moves to the best if it is better, else halves the step;
/// stays inside `bounds` (x0, x1, z0, z1). The star of neighbours turns by the golden
/// angle at every try and the steps are no simple fraction of the grid spacing, so the
/// climb never lands exactly on a pole that sits on a grid point (which would look like a
/// finished climb). Returns the value when the step first reaches 2^−20 and 2^−30 of `h`,
/// and where it ended; `None` if the climb did not get there within its move budget (no
/// verdict).
fn climb(
    f: impl Fn(f64, f64) -> f64,
    start: (f64, f64),
    v: f64,
    h: (f64, f64),
    bounds: (f64, f64, f64, f64),
) -> Option<(f64, f64, (f64, f64))> {
    const GOLDEN_ANGLE: f64 = 2.399_963_229_728_653;
    let (mut at, mut v) = (start, v);
    let mut turn = 0.0f64;
    let mut halvings = 0;
    let mut v20 = v;
    let mut moves = 0;
    while halvings < 30 && moves < 10_000 {
        let scale = 0.707 * 0.5f64.powi(halvings);
        let mut best = (v, at);
        turn += GOLDEN_ANGLE;
        for k in 0..8 {
            let (dz, dx) = (turn + k as f64 * std::f64::consts::FRAC_PI_4).sin_cos();
            let x = (at.0 + dx * h.0 * scale).clamp(bounds.0, bounds.1);
            let z = (at.1 + dz * h.1 * scale).clamp(bounds.2, bounds.3);
            let y = f(x, z);
            if y.is_finite() && y > best.0 {
                best = (y, (x, z));
            }
        }
        if best.0 > v {
            (v, at) = best;
            moves += 1;
        } else {
            halvings += 1;
            if halvings == 20 {
                v20 = v;
            }
        }
    }
    (halvings == 30).then_some((v20, v, at))
}

/// The deepest an interval between two samples is cut in three while refining a line: at
/// most 3^8 = 6561 pieces per grid interval, so that `sin(1/x)` and vertical walls
/// terminate.
pub const MAX_DEPTH: u32 = 8;

/// The most evaluations of f that adaptive refinement spends on one line (one [`Tracer`],
/// its [`Tracer::budget`]; `scene` traces every line and every piece of a line with a new
/// one, and shares a budget for the whole scene out among them, see
/// `scene::SCENE_LINE_EVALS`). Once a line has spent its budget, every interval left (and every part of one still being cut) is evaluated
/// at its thirds once more and taken as it stands: the chord, whatever the thirds miss it
/// by (which `max_dev` reports, as at [`MAX_DEPTH`]), or, where a third is off the kept
/// surface, three pieces with their edges found but nothing inside them looked at again.
/// So a line whose refinement does not converge (f oscillating far faster than the grid)
/// costs at most this plus 2 evaluations an interval, instead of up to 2·3^8 an interval.
///
/// 32 768: four times what the stiffest line measured needs even at the report's
/// reference tolerance of 0.0015 mm (`sin(1/x)` at the default 40×40 grid: 8 160 on its
/// worst line; 4 570 at the default 0.05 mm; `tanh(50*x)`, `floor(4*x)` and
/// `exp(-10000*(x^2+z^2))` under 2 000), so converging lines never reach it; and small
/// enough that a line that does costs milliseconds, not seconds. The evaluations of
/// the edge search count too.
pub const LINE_EVALS: usize = 32_768;

/// Halvings of a parameter interval while searching for the edge of the defined region or
/// a clip level: 2^−48 of a grid interval, at the resolution of f64.
pub const EDGE_STEPS: u32 = 48;

/// The y range that is kept: samples outside it are cut away, as if the surface were not
/// there. `lo = −inf, hi = +inf` keeps everything.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clip {
    /// Lowest y kept.
    pub lo: f64,
    /// Highest y kept.
    pub hi: f64,
}

impl Clip {
    /// Keeps every finite value.
    pub const NONE: Clip = Clip {
        lo: f64::NEG_INFINITY,
        hi: f64::INFINITY,
    };

    /// Whether `y` is a point of the surface that is drawn: finite and within the range.
    #[inline]
    pub fn keeps(&self, y: f64) -> bool {
        y.is_finite() && self.lo <= y && y <= self.hi
    }
}

/// How a line between two samples is sampled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refine {
    /// Cut intervals until the polyline is within this many page millimetres of the
    /// curve (checked at the thirds of each interval), down to [`MAX_DEPTH`] and within
    /// a budget of evaluations ([`Tracer::budget`]).
    Adaptive(f64),
    /// Cut every grid interval into this many equal pieces.
    Uniform(usize),
}

/// Samples one curve of the surface between grid samples.
///
/// `f(t)` is the function along the curve, `page(t, y)` the page point of the curve's
/// point at parameter t with value y. Points are appended to `out`; a NaN point marks a
/// break (the curve leaves the kept surface there). The edge of the kept surface is found
/// by bisection on f, and where it is a clip level, the line ends exactly on it.
pub struct Tracer<'a, F, P> {
    /// f along the curve.
    pub f: F,
    /// Page point of (t, y).
    pub page: P,
    /// The kept y range.
    pub clip: Clip,
    /// The sampling rule.
    pub refine: Refine,
    /// The evaluations of f adaptive refinement may spend (at most [`LINE_EVALS`] for a
    /// line): once spent, the intervals left are taken as they stand (see [`LINE_EVALS`]).
    pub budget: usize,
    /// Evaluations of f made so far.
    pub evals: usize,
    /// The largest distance, page mm, found between a midpoint of the curve and the chord
    /// drawn for it: the a-posteriori error of the sampling.
    pub max_dev: f64,
    /// Where the points go.
    pub out: &'a mut Vec<DVec2>,
    /// The page points of the ends of the current interval, where the caller gave them
    /// ([`Tracer::segment_at`]): `(t, y, page point)`. The page map is pure, so a known
    /// point stands in for a call of `page` on exactly the same (t, y).
    known: [Option<(f64, f64, DVec2)>; 2],
}

impl<'a, F: FnMut(f64) -> f64, P: Fn(f64, f64) -> DVec2> Tracer<'a, F, P> {
    /// A tracer of `f` along a curve with the page map `page`, appending to `out`;
    /// nothing evaluated yet.
    pub fn new(
        f: F,
        page: P,
        clip: Clip,
        refine: Refine,
        budget: usize,
        out: &'a mut Vec<DVec2>,
    ) -> Self {
        Tracer {
            f,
            page,
            clip,
            refine,
            budget,
            evals: 0,
            max_dev: 0.0,
            out,
            known: [None, None],
        }
    }

    fn eval(&mut self, t: f64) -> f64 {
        self.evals += 1;
        (self.f)(t)
    }

    /// The page point of (t, y): a known end of the interval if it is one (the same
    /// bits of t and y), else `page`'s.
    #[inline]
    fn page_of(&self, t: f64, y: f64) -> DVec2 {
        for &(kt, ky, p) in self.known.iter().flatten() {
            if kt.to_bits() == t.to_bits() && ky.to_bits() == y.to_bits() {
                return p;
            }
        }
        (self.page)(t, y)
    }

    #[inline]
    fn push(&mut self, p: DVec2) {
        if self.out.last() != Some(&p) {
            self.out.push(p);
        }
    }

    fn brk(&mut self) {
        if matches!(self.out.last(), Some(p) if !p.is_nan()) {
            self.out.push(DVec2::NAN);
        }
    }

    /// Starts the curve at parameter `t` with value `y`.
    pub fn start(&mut self, t: f64, y: f64) {
        if self.clip.keeps(y) {
            let p = (self.page)(t, y);
            self.push(p);
        }
    }

    /// Whether an interval of predicted sag `bend`, `kept` at both ends, is straight
    /// enough as it is: sampled adaptively, and the samples around it say the curve is
    /// straight to well within the tolerance (no evaluation needed).
    #[inline]
    fn predicted_straight(&self, kept: bool, bend: f64) -> bool {
        predicted_straight(self.refine, kept, bend)
    }

    /// Ends a [`Tracer::predicted_straight`] interval at `pb`, its far end's page point.
    #[inline]
    fn take_straight(&mut self, pb: DVec2, bend: f64) {
        self.max_dev = self.max_dev.max(bend);
        self.push(pb);
    }

    /// [`Tracer::start`] with the page point `p` of (t, y) known (used only where y is
    /// kept): `page` is not called for it.
    pub fn start_at(&mut self, y: f64, p: DVec2) {
        if self.clip.keeps(y) {
            self.push(p);
        }
    }

    /// [`Tracer::segment`] with the page points `pa` of (ta, ya) and `pb` of (tb, yb)
    /// known (each used only where its y is kept): `page` is called for neither, and
    /// the result is that of [`Tracer::segment`], the page map being pure. Whoever
    /// watches the calls of `page` (for values out of some range, say) must look at the
    /// kept ends itself.
    // Inlined for its first test alone, which a dense lattice passes at nearly every
    // interval (a million at 1000²): the rest is out of line in `segment_known`.
    #[inline(always)]
    pub fn segment_at(
        &mut self,
        (ta, ya, pa): (f64, f64, DVec2),
        (tb, yb, pb): (f64, f64, DVec2),
        bend: f64,
    ) {
        // The common case up front, as in `segment`: no page point needed but the end's.
        if self.predicted_straight(self.clip.keeps(ya) && self.clip.keeps(yb), bend) {
            self.take_straight(pb, bend);
            return;
        }
        self.segment_known((ta, ya, pa), (tb, yb, pb), bend);
    }

    /// [`Tracer::segment_at`] past its first test.
    #[inline(never)]
    fn segment_known(
        &mut self,
        (ta, ya, pa): (f64, f64, DVec2),
        (tb, yb, pb): (f64, f64, DVec2),
        bend: f64,
    ) {
        self.known = [
            self.clip.keeps(ya).then_some((ta, ya, pa)),
            self.clip.keeps(yb).then_some((tb, yb, pb)),
        ];
        self.segment(ta, ya, tb, yb, bend);
        self.known = [None, None];
    }

    /// Continues the curve from (ta, ya) — the last point given — to (tb, yb). `bend` is
    /// the chord sag, page mm, that the neighbouring samples predict for this interval
    /// (see [`predicted_sag`]); `f64::INFINITY` if unknown.
    pub fn segment(&mut self, ta: f64, ya: f64, tb: f64, yb: f64, bend: f64) {
        match self.refine {
            Refine::Uniform(n) if n > 1 => {
                let (mut t0, mut y0) = (ta, ya);
                for k in 1..=n {
                    let t1 = if k == n {
                        tb
                    } else {
                        let w = k as f64 / n as f64;
                        ta * (1.0 - w) + tb * w
                    };
                    let y1 = if k == n { yb } else { self.eval(t1) };
                    self.piece(t0, y0, t1, y1, MAX_DEPTH);
                    (t0, y0) = (t1, y1);
                }
            }
            Refine::Uniform(_) => self.piece(ta, ya, tb, yb, MAX_DEPTH),
            Refine::Adaptive(tol) => {
                let kept = self.clip.keeps(ya) && self.clip.keeps(yb);
                if self.predicted_straight(kept, bend) {
                    let p = self.page_of(tb, yb);
                    self.take_straight(p, bend);
                } else if kept {
                    self.thirds(ta, ya, tb, yb, tol, 0);
                } else {
                    self.piece(ta, ya, tb, yb, 0);
                }
            }
        }
    }

    /// An interval, both ends kept, tested at its thirds rather than its midpoint: a
    /// curve whose inflection sits at the midpoint passes through it and would fool a
    /// midpoint test. Accepted as a chord if both thirds are within `tol` of it (or at
    /// [`MAX_DEPTH`], or once the line has spent its budget, whatever they miss by —
    /// which the estimate then reports); else cut in three.
    fn thirds(&mut self, ta: f64, ya: f64, tb: f64, yb: f64, tol: f64, depth: u32) {
        let t1 = ta + (tb - ta) / 3.0;
        let t2 = tb - (tb - ta) / 3.0;
        let (y1, y2) = (self.eval(t1), self.eval(t2));
        let kept = self.clip.keeps(y1) && self.clip.keeps(y2);
        let spent = self.evals >= self.budget;
        if kept || depth >= MAX_DEPTH || spent {
            let (pa, pb) = (self.page_of(ta, ya), self.page_of(tb, yb));
            let d = |t: f64, y: f64| {
                if self.clip.keeps(y) {
                    distance_to_segment(self.page_of(t, y), pa, pb)
                } else {
                    0.0
                }
            };
            let (d1, d2) = (d(t1, y1), d(t2, y2));
            if (d1 <= tol && d2 <= tol && kept) || depth >= MAX_DEPTH || (spent && kept) {
                self.max_dev = self.max_dev.max(d1).max(d2);
                self.push(pb);
                return;
            }
            if spent {
                // A third is off the kept surface: the pieces between the thirds, their
                // edges found, nothing inside them evaluated again. How far the thirds
                // are from the chord is all that is known of the error left there.
                self.max_dev = self.max_dev.max(d1).max(d2);
                self.coarse(ta, ya, t1, y1);
                self.coarse(t1, y1, t2, y2);
                self.coarse(t2, y2, tb, yb);
                return;
            }
        }
        self.piece(ta, ya, t1, y1, depth + 1);
        self.piece(t1, y1, t2, y2, depth + 1);
        self.piece(t2, y2, tb, yb, depth + 1);
    }

    /// One interval without refinement, for a line past its budget: as [`Self::piece`],
    /// but a kept stretch is its chord.
    fn coarse(&mut self, ta: f64, ya: f64, tb: f64, yb: f64) {
        match (self.clip.keeps(ya), self.clip.keeps(yb)) {
            (true, true) => {
                let p = self.page_of(tb, yb);
                self.push(p);
            }
            (true, false) => {
                let (t, y) = self.edge(ta, ya, tb, yb);
                let p = self.page_of(t, y);
                self.push(p);
                self.brk();
            }
            (false, true) => {
                let (t, y) = self.edge(tb, yb, ta, ya);
                self.brk();
                let (p, q) = (self.page_of(t, y), self.page_of(tb, yb));
                self.push(p);
                self.push(q);
            }
            (false, false) => self.brk(),
        }
    }

    /// One interval at refinement depth `depth`.
    fn piece(&mut self, ta: f64, ya: f64, tb: f64, yb: f64, depth: u32) {
        let (ka, kb) = (self.clip.keeps(ya), self.clip.keeps(yb));
        match (ka, kb) {
            (true, true) => {
                let Refine::Adaptive(tol) = self.refine else {
                    let p = self.page_of(tb, yb);
                    self.push(p);
                    return;
                };
                self.thirds(ta, ya, tb, yb, tol, depth);
            }
            (true, false) => {
                let (t, y) = self.edge(ta, ya, tb, yb);
                self.piece(ta, ya, t, y, depth);
                self.brk();
            }
            (false, true) => {
                let (t, y) = self.edge(tb, yb, ta, ya);
                self.brk();
                let p = self.page_of(t, y);
                self.push(p);
                self.piece(t, y, tb, yb, depth);
            }
            (false, false) => self.brk(),
        }
    }

    /// The last kept point between a kept (t_in, y_in) and a dropped (t_out, y_out):
    /// bisection on f; where the far side is a value beyond a clip level, the point is put
    /// exactly on that level.
    fn edge(&mut self, mut t_in: f64, mut y_in: f64, mut t_out: f64, mut y_out: f64) -> (f64, f64) {
        for _ in 0..EDGE_STEPS {
            let tm = 0.5 * (t_in + t_out);
            if tm == t_in || tm == t_out {
                break;
            }
            let ym = self.eval(tm);
            if self.clip.keeps(ym) {
                (t_in, y_in) = (tm, ym);
            } else {
                (t_out, y_out) = (tm, ym);
            }
        }
        let level = if y_out > self.clip.hi {
            self.clip.hi
        } else if y_out < self.clip.lo {
            self.clip.lo
        } else {
            return (t_in, y_in);
        };
        // Both ends are defined: the crossing of the level, on a bracket of f64 width.
        let w = (level - y_in) / (y_out - y_in);
        let t = if w.is_finite() {
            t_in + (t_out - t_in) * w.clamp(0.0, 1.0)
        } else {
            t_in
        };
        (t, level)
    }
}

/// An interval whose predicted sag is below this fraction of the tolerance is taken
/// without evaluating f inside it.
pub const PREDICTED_FRACTION: f64 = 0.25;

/// Whether an interval of predicted sag `bend` (page mm), `kept` at both ends, is straight
/// enough as it is under `refine`: sampled adaptively, and the samples around it say the
/// curve is straight to well within the tolerance. What [`Tracer::segment_at`] decides
/// first; a caller that traces a single such interval can take it as the chord itself.
#[inline]
pub fn predicted_straight(refine: Refine, kept: bool, bend: f64) -> bool {
    kept && matches!(refine, Refine::Adaptive(tol) if bend < PREDICTED_FRACTION * tol)
}

/// The chord sag, page mm, that the samples around interval (i, i + 1) of a line predict
/// for it: an eighth of the larger second difference of their page points at the
/// interval's two ends (the sag of a parabola through three equally spaced points). At the
/// ends of the line only one side is known and used. `page(t)` is the page point of the
/// line's sample t of `n` (NaN where undefined); infinite where no prediction is possible.
pub fn predicted_sag(page: impl Fn(usize) -> DVec2, n: usize, i: usize) -> f64 {
    predicted_sag_of(|i| second_difference(&page, n, i), n, i)
}

/// The length of the second difference of the page points around sample `i` of a line
/// of `n` (`page(i − 1) − 2·page(i) + page(i + 1)`), infinite at the line's ends and
/// where it is not finite: what [`predicted_sag`] takes from the samples.
#[inline]
pub fn second_difference(page: impl Fn(usize) -> DVec2, n: usize, i: usize) -> f64 {
    if i == 0 || i + 1 >= n {
        return f64::INFINITY;
    }
    second_of(page(i - 1), page(i), page(i + 1))
}

/// The length of the second difference `a − 2·b + c` of three page points in a row,
/// infinite where it is not finite: [`second_difference`] away from a line's ends.
#[inline]
pub fn second_of(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    let d = a - 2.0 * b + c;
    if d.is_finite() {
        d.length()
    } else {
        f64::INFINITY
    }
}

/// [`predicted_sag`] from the line's [`second_difference`]s, `second(i)` for sample i
/// (looked up in a table, say, where the same differences serve many intervals).
#[inline]
pub fn predicted_sag_of(second: impl Fn(usize) -> f64, n: usize, i: usize) -> f64 {
    let (a, b) = (second(i), second(i + 1));
    let m = match (a.is_finite(), b.is_finite()) {
        (true, true) => a.max(b),
        (true, false) if i + 2 >= n => a,
        (false, true) if i == 0 => b,
        _ => f64::INFINITY,
    };
    m / 8.0
}

/// Distance from `p` to the segment from `a` to `b`.
pub fn distance_to_segment(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let d = b - a;
    let len2 = d.length_squared();
    if len2 > 0.0 {
        let t = ((p - a).dot(d) / len2).clamp(0.0, 1.0);
        p.distance(a + d * t)
    } else {
        p.distance(a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn total_min_and_max_follow_the_total_order() {
        let values = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            -f64::NAN,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE / 4.0,
            1e300,
        ];
        for a in values {
            for b in values {
                let lt = b.total_cmp(&a).is_lt();
                let gt = b.total_cmp(&a).is_gt();
                let min = if lt { b } else { a };
                let max = if gt { b } else { a };
                assert_eq!(
                    total_min(a, b).to_bits(),
                    min.to_bits(),
                    "min({a:?}, {b:?})"
                );
                assert_eq!(
                    total_max(a, b).to_bits(),
                    max.to_bits(),
                    "max({a:?}, {b:?})"
                );
            }
        }
    }

    /// Values with ties, signed zeros, infinities and a wide range, from a seed.
    fn awkward_values(seed: u64, n: usize) -> Vec<f64> {
        let mut state = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let pool = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            1e300,
            -1e300,
            3.5,
            f64::MIN_POSITIVE,
            2.0,
        ];
        (0..n)
            .map(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let r = state >> 33;
                if r.is_multiple_of(3) {
                    pool[(r as usize / 3) % pool.len()]
                } else {
                    (r % 2001) as f64 - 1000.0
                }
            })
            .collect()
    }

    #[test]
    fn order_statistics_are_those_of_a_sort() {
        for seed in 0..40 {
            for n in [8, 9, 50, 101, 1000] {
                let mut v = awkward_values(seed, n);
                let mut sorted = v.clone();
                sorted.sort_by(f64::total_cmp);
                let rank = |p: f64| sorted[((n - 1) as f64 * p).round() as usize];
                let want = Stats {
                    q02: rank(0.02),
                    q50: rank(0.5),
                    q98: rank(0.98),
                    lo: sorted[0],
                    hi: sorted[n - 1],
                };
                let got = order_stats(&mut v);
                // Bit for bit: -0.0 and 0.0 are told apart.
                let bits = |s: Stats| [s.q02, s.q50, s.q98, s.lo, s.hi].map(f64::to_bits);
                assert_eq!(bits(got), bits(want), "seed {seed}, n {n}");
            }
        }
    }

    #[test]
    fn the_first_greatest_sample_is_the_one_a_row_scan_finds() {
        for seed in 0..40 {
            for (nx, nz) in [(1, 1), (3, 1), (1, 4), (7, 5), (40, 33)] {
                let mut ys = awkward_values(seed, nx * nz);
                // Holes, and on some grids nothing but holes and -inf.
                for (k, y) in ys.iter_mut().enumerate() {
                    if k % 7 == (seed % 7) as usize || seed % 13 == 0 {
                        *y = if k % 2 == 0 {
                            f64::NAN
                        } else {
                            f64::NEG_INFINITY
                        };
                    }
                }
                let grid = Grid {
                    xs: (0..nx).map(|i| i as f64).collect(),
                    zs: (0..nz).map(|j| 10.0 + j as f64).collect(),
                    ys,
                };
                for sign in [1.0, -1.0] {
                    let (mut best, mut at) = (f64::NEG_INFINITY, (grid.xs[0], grid.zs[0]));
                    for j in 0..nz {
                        for i in 0..nx {
                            let y = sign * grid.y(i, j);
                            if y > best {
                                (best, at) = (y, (grid.xs[i], grid.zs[j]));
                            }
                        }
                    }
                    let got = first_greatest(&grid, sign);
                    assert_eq!(got.0.to_bits(), best.to_bits(), "seed {seed} {nx}x{nz}");
                    assert_eq!(got.1, at, "seed {seed} {nx}x{nz} sign {sign}");
                }
            }
        }
    }

    #[test]
    fn spaced_hits_both_ends_and_never_overflows() {
        let v = spaced(-1.0, 1.0, 5);
        assert_eq!(v, vec![-1.0, -0.5, 0.0, 0.5, 1.0]);
        let w = spaced(-f64::MAX, f64::MAX, 3);
        assert_eq!(w, vec![-f64::MAX, 0.0, f64::MAX]);
        let t = spaced(1e-12, 2e-12, 11);
        assert!(t.windows(2).all(|p| p[1] > p[0]));
    }

    #[test]
    fn sizes_are_checked_before_allocating() {
        assert!(check_size(2, 2).is_ok());
        assert!(check_size(2, 1000).is_ok());
        let e = check_size(1, 10).unwrap_err().to_string();
        assert!(e.contains("at least 2"), "{e}");
        let e = check_size(1_000_000, 1_000_000).unwrap_err().to_string();
        assert!(e.contains("400.0 TB"), "{e}");
        assert!(check_size(usize::MAX, usize::MAX).is_err());
    }

    #[test]
    fn undefined_samples_become_nan() {
        let e = Expression::parse("sqrt(1 - x^2 - z^2)").unwrap();
        let g = sample(&e, (-1.0, 1.0), (-1.0, 1.0), 3, 3).unwrap();
        assert_eq!(g.y(1, 1), 1.0);
        assert!(g.y(0, 0).is_nan());
        let e = Expression::parse("1/x").unwrap();
        let g = sample(&e, (-1.0, 1.0), (0.0, 1.0), 3, 2).unwrap();
        assert!(g.y(1, 0).is_nan(), "inf is undefined too");
        assert_eq!(g.y_extent(), Some((-1.0, 1.0)));
    }

    /// Noise in [0, 1) from the bits of t: no refinement of it ever converges.
    fn noise(t: f64) -> f64 {
        (t.to_bits().wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Traces `f` adaptively over `n` intervals of [0, `len`], with the page point (t, y);
    /// returns the points, the evaluations counted by f itself, and the tracer's counts.
    fn trace(
        f: impl Fn(f64) -> f64,
        len: f64,
        n: usize,
        tol: f64,
    ) -> (Vec<DVec2>, usize, usize, f64) {
        let calls = std::cell::Cell::new(0);
        let mut out = Vec::new();
        let mut tracer = Tracer::new(
            |t: f64| {
                calls.set(calls.get() + 1);
                f(t)
            },
            |t: f64, y: f64| DVec2::new(t, y),
            Clip::NONE,
            Refine::Adaptive(tol),
            LINE_EVALS,
            &mut out,
        );
        let ts = spaced(0.0, len, n + 1);
        let y = |t: f64| {
            let v = f(t);
            if v.is_finite() {
                v
            } else {
                f64::NAN
            }
        };
        tracer.start(ts[0], y(ts[0]));
        for w in ts.windows(2) {
            tracer.segment(w[0], y(w[0]), w[1], y(w[1]), f64::INFINITY);
        }
        let (evals, dev) = (tracer.evals, tracer.max_dev);
        (out, calls.get(), evals, dev)
    }

    /// Every point drawn is a point of f (page = (t, y)), in order along the line.
    fn on_f(points: &[DVec2], f: impl Fn(f64) -> f64) -> bool {
        let finite: Vec<&DVec2> = points.iter().filter(|p| p.is_finite()).collect();
        finite.iter().all(|p| f(p.x) == p.y) && finite.windows(2).all(|w| w[0].x < w[1].x)
    }

    #[test]
    fn known_end_points_stand_in_for_the_page_map() {
        // Holes, a clip level crossed, a stiff step and flat stretches, every rule: the
        // line traced with its samples' page points given is the line traced without,
        // with `page` called only for points between the samples.
        let f = |t: f64| {
            if (1.0..1.3).contains(&t) {
                f64::NAN
            } else {
                (3.0 * t).sin() + (20.0 * (t - 2.0)).tanh()
            }
        };
        let clip = Clip { lo: -1.5, hi: 1.2 };
        let page = |t: f64, y: f64| DVec2::new(10.0 * t, 7.0 * y * y - y);
        let ts = spaced(0.0, 3.0, 31);
        let ys: Vec<f64> = ts.iter().map(|&t| f(t)).collect();
        for refine in [
            Refine::Adaptive(0.01),
            Refine::Uniform(3),
            Refine::Uniform(1),
        ] {
            let run = |known: bool| {
                let (calls, mut out) = (std::cell::Cell::new(0), Vec::new());
                let counted = |t: f64, y: f64| {
                    calls.set(calls.get() + 1);
                    page(t, y)
                };
                let mut tracer = Tracer::new(f, counted, clip, refine, LINE_EVALS, &mut out);
                let at = |i: usize| (ts[i], ys[i], page(ts[i], ys[i]));
                if known {
                    tracer.start_at(ys[0], at(0).2);
                } else {
                    tracer.start(ts[0], ys[0]);
                }
                for i in 0..ts.len() - 1 {
                    let bend = if i % 4 == 0 { 0.0 } else { f64::INFINITY };
                    if known {
                        tracer.segment_at(at(i), at(i + 1), bend);
                    } else {
                        tracer.segment(ts[i], ys[i], ts[i + 1], ys[i + 1], bend);
                    }
                }
                let (evals, dev) = (tracer.evals, tracer.max_dev);
                (out, evals, dev.to_bits(), calls.get())
            };
            let (given, plain) = (run(true), run(false));
            let bits = |p: &[DVec2]| -> Vec<[u64; 2]> {
                p.iter().map(|q| [q.x.to_bits(), q.y.to_bits()]).collect()
            };
            assert_eq!(bits(&given.0), bits(&plain.0), "{refine:?}");
            assert_eq!((given.1, given.2), (plain.1, plain.2), "{refine:?}");
            let kept = ys.iter().filter(|&&y| clip.keeps(y)).count();
            assert!(
                given.3 + kept <= plain.3,
                "{refine:?}: {} calls of page with the ends given, {} without",
                given.3,
                plain.3
            );
        }
    }

    #[test]
    fn refinement_that_does_not_converge_stops_at_the_line_budget() {
        let n = 50;
        let (out, calls, evals, dev) = trace(noise, 1.0, n, 1e-3);
        assert_eq!(calls, evals, "the tracer counts every evaluation");
        // Without the budget every interval would be cut to MAX_DEPTH: 2·3^8 evaluations
        // each. With it, the budget, and then 2 for every interval left and for every part
        // of one that was still being cut (at most 2 a level).
        assert!(
            evals >= LINE_EVALS,
            "noise must exhaust the budget: {evals}"
        );
        let bound = LINE_EVALS + 2 * (n + 2 * MAX_DEPTH as usize + 1);
        assert!(evals <= bound, "{evals} evaluations, bound {bound}");
        assert!(out.len() <= evals / 2 + n + 1, "{} points", out.len());
        // The line still runs to its end, through points of f, and the error left where
        // refinement stopped is reported.
        assert_eq!(out.last().map(|p| p.x), Some(1.0));
        assert!(on_f(&out, noise));
        assert!(dev > 0.1, "the error left is reported: {dev}");
    }

    #[test]
    fn the_line_budget_holds_with_holes_and_keeps_them() {
        // Noise undefined a quarter of the time: every interval left may also search for
        // edges (at most one per piece between its thirds, and one per end).
        let f = |t: f64| {
            let v = noise(t);
            if v < 0.25 {
                f64::NAN
            } else {
                v
            }
        };
        let n = 50;
        let (out, calls, evals, dev) = trace(f, 1.0, n, 1e-3);
        assert_eq!(calls, evals);
        assert!(evals >= LINE_EVALS, "{evals}");
        let per_interval = 2 + 5 * EDGE_STEPS as usize;
        let bound = LINE_EVALS + per_interval * (n + 2 * MAX_DEPTH as usize + 1);
        assert!(evals <= bound, "{evals} evaluations, bound {bound}");
        assert!(on_f(&out, f), "only points where f is defined");
        let breaks = out.iter().filter(|p| p.is_nan()).count();
        assert!(
            breaks > n,
            "holes stay holes past the budget: {breaks} breaks"
        );
        assert!(dev > 0.1, "{dev}");
    }

    #[test]
    fn stiff_lines_stay_well_below_the_line_budget() {
        // The stiff functions of the corpus along a line of 312 intervals (the default grid
        // with 8 occluders an interval) across 190 mm of page, 50 mm for one unit of y, at
        // the finest tolerance of the report's reference.
        // (name, f, whether refinement converges everywhere)
        type Case = (&'static str, fn(f64) -> f64, bool);
        let cases: [Case; 4] = [
            ("tanh(50*x)", |x| (50.0 * x).tanh(), true),
            ("floor(4*x)", |x| (4.0 * x).floor(), true),
            ("exp(-10000*x^2)", |x| (-10000.0 * x * x).exp(), true),
            // Does not converge at x = 0 (MAX_DEPTH stops it there).
            ("sin(1/x)", |x| (1.0 / x).sin(), false),
        ];
        let tol = 0.0015;
        for (name, g, converges) in cases {
            let f = |t: f64| 50.0 * g(t / 190.0 * 6.0 - 3.0);
            let (out, _, evals, dev) = trace(f, 190.0, 312, tol);
            assert!(evals < LINE_EVALS / 2, "{name}: {evals} evaluations");
            assert!(!converges || dev <= tol, "{name}: {dev} mm left");
            assert!(on_f(&out, f), "{name}");
        }
    }

    #[test]
    fn poles_are_cut_and_smooth_peaks_are_not() {
        let cases = [
            ("1/(x^2+z^2)", 6, true),
            ("1/(x^2+z^2)", 40, true),
            ("1/(x^2+z^2)", 41, true),
            ("tan(x)", 40, true),
            ("1/x", 40, true),
            ("ln(x^2+z^2)", 40, true),
            ("exp(-(x^2+z^2))", 40, false),
            ("exp(-100*(x^2+z^2))", 40, false),
            ("exp(-10000*(x^2+z^2))", 40, false),
            ("sin(x)*cos(z)", 40, false),
            ("1/(x^2+z^2+0.01)", 40, false),
            ("x*z", 30, false),
            ("sqrt(abs(x))", 40, false),
            ("1/(x-3.0001)", 40, false),
            ("exp(20*x)", 40, false),
            ("tanh(50*x)", 40, false),
            ("1e300*x*z", 40, false),
            ("sin(x)*cos(z)", 2, false),
        ];
        for (f, n, pole) in cases {
            let e = Expression::parse(f).unwrap();
            let g = sample(
                &e,
                (-3.0, 3.0),
                (-3.0, 3.0),
                n,
                if n == 2 { 1000 } else { n },
            )
            .unwrap();
            let a = auto_clip(&e, &g);
            assert_eq!(a.is_some(), pole, "{f} on {n}x{n}: {a:?}");
            if let Some(a) = a {
                let (lo, hi) = g.y_extent().unwrap();
                let within = |c: f64| c.is_infinite() || (lo..=hi).contains(&c);
                assert!(within(a.clip.lo) && within(a.clip.hi), "{f}: {a:?}");
            }
        }
    }
}
