//! Reference tests of the horizon engine against a brute-force model of the silhouette.
//!
//! The model (module [`reference`]) knows nothing of slabs or bands: it keeps every strip
//! of surface added so far as a plain list (each line's segments, split where its anchors
//! change, with the first anchor defined there) and answers "what is covered at page X" by
//! scanning them. Each line is sampled densely — uniformly along every segment, plus every
//! X where the covered region can change (vertices of earlier lines and anchors), every X
//! where the line crosses a bound of an earlier strip, and points between those — and every
//! sample is classified:
//!
//! * **hidden**: strictly inside (by [`reference::DELTA`], plus the rounding of X times the
//!   slopes) an earlier strip; the engine must not draw it;
//! * **touch**: within that of the covered region; anything goes;
//! * **outside**: farther than that from it. A maximal run of consecutive outside samples
//!   is one visible piece (every crossing is a sample, so nothing hides between them). If
//!   some sample of the run is *far* — farther from every strip than the tolerance grown
//!   perpendicular to that strip's bound, `tol·sqrt(1+s²)` vertically — the engine must
//!   draw every sample of the run: it draws a piece from exact crossing to exact crossing
//!   as soon as it gets farther than the tolerance somewhere.
//!
//! Two behaviours of the engine that differ from that rule, each with a failing test at the
//! end of the file, end a run in the model too, so that the random tests look for other
//! faults: where the line passes from below everything covered into the open (the engine
//! starts a piece of another kind there), and where it runs parallel to the nearest bound
//! (the engine drops such a stretch unless it is significant itself).
//!
//! Vertical lines (edge-on views) are classified at their X against the covered intervals
//! there (earlier vertical lines included, each as its hull extended to its anchor) and
//! against the hull of their own earlier points, which hides what lies behind it.
//!
//! Drawn lengths are bounded by the model too: at least the length of the must-draw runs,
//! at most the total less the length between consecutive hidden samples; and for fixed
//! scenes the drawn length is within 0.1% of the length of the significant pieces.

use glam::DVec2;
use horizon::expr::Expression;
use horizon::grid::Refine;
use horizon::horizon::{Anchor, Horizon, PieceBuf, JOIN_MM};
use horizon::scene::{prepare, Occlusion, Scene};
use horizon::view::View;
use horizon::Lines;
use proptest::prelude::*;
use proptest::sample::Index;
use std::fmt::Write as _;

/// A line handed to the engine: page points, and the indices of its anchors (earlier
/// lines; at each page X the strip reaches to the first of them defined there).
#[derive(Debug, Clone)]
struct Line {
    points: Vec<DVec2>,
    anchors: Vec<usize>,
}

mod reference {
    //! The brute-force model of the covered region. See the file's doc.

    use glam::DVec2;
    use std::collections::HashMap;

    /// How far inside a strip a point must be to count as hidden, and how far outside the
    /// covered region to count as outside, millimetres.
    pub const DELTA: f64 = 1e-7;
    /// Samples closer than this to a vertex of an earlier line (where the slope of a bound
    /// is ambiguous) are never counted as far.
    pub const NEAR_BREAK: f64 = 1e-6;
    /// Extra distance beyond the grown tolerance for a sample to count as far.
    pub const FAR_MARGIN: f64 = 1e-6;

    /// A straight segment with `a.x < b.x`.
    #[derive(Debug, Clone, Copy)]
    pub struct Seg {
        pub a: DVec2,
        pub b: DVec2,
    }

    impl Seg {
        pub fn new(p: DVec2, q: DVec2) -> Seg {
            if p.x <= q.x {
                Seg { a: p, b: q }
            } else {
                Seg { a: q, b: p }
            }
        }

        /// Its Y at `x`, exact at the ends.
        pub fn at(&self, x: f64) -> f64 {
            if x == self.a.x {
                self.a.y
            } else if x == self.b.x {
                self.b.y
            } else {
                self.a.y + (self.b.y - self.a.y) * ((x - self.a.x) / (self.b.x - self.a.x))
            }
        }

        pub fn slope(&self) -> f64 {
            (self.b.y - self.a.y) / (self.b.x - self.a.x)
        }

        pub fn length(&self) -> f64 {
            self.a.distance(self.b)
        }

        /// Where in `[lo, hi]` (inside its own X span) it crosses `o` strictly, if it does.
        pub fn crossing(&self, o: &Seg, lo: f64, hi: f64) -> Option<f64> {
            let (lo, hi) = (lo.max(self.a.x).max(o.a.x), hi.min(self.b.x).min(o.b.x));
            if lo >= hi {
                return None;
            }
            let (du, dv) = (self.at(lo) - o.at(lo), self.at(hi) - o.at(hi));
            if (du < 0.0 && dv > 0.0) || (du > 0.0 && dv < 0.0) {
                Some((lo + (hi - lo) * (du / (du - dv))).clamp(lo, hi))
            } else {
                None
            }
        }
    }

    /// What a line is, for the model.
    #[derive(Debug, Clone)]
    pub enum Shape {
        /// No segment at all (every point equal, or no two finite points in a row).
        Empty,
        /// Strictly monotone in X; the parts between breaks, each with at least two points.
        Monotone(Vec<Vec<DVec2>>),
        /// Every point at page X `.0`; the Ys in order (front to back).
        Vertical(f64, Vec<f64>),
    }

    /// Classifies a line; `Err` for shapes the model does not handle.
    pub fn shape(points: &[DVec2]) -> Result<Shape, String> {
        let mut parts: Vec<Vec<DVec2>> = Vec::new();
        for part in points.split(|p| !p.is_finite()) {
            let mut v = part.to_vec();
            v.dedup();
            if v.len() >= 2 {
                parts.push(v);
            }
        }
        if parts.is_empty() {
            return Ok(Shape::Empty);
        }
        let all: Vec<DVec2> = parts.concat();
        let c = all[0].x;
        if all.iter().all(|p| p.x == c) {
            if parts.len() != 1 {
                return Err("the reference handles vertical lines without breaks only".into());
            }
            return Ok(Shape::Vertical(c, parts[0].iter().map(|p| p.y).collect()));
        }
        let inc = all.windows(2).all(|w| w[1].x > w[0].x);
        let dec = all.windows(2).all(|w| w[1].x < w[0].x);
        if !(inc || dec) {
            return Err("the reference handles lines monotone in X or vertical only".into());
        }
        Ok(Shape::Monotone(parts))
    }

    /// The segments of a line as an anchor, in increasing X: `None` unless it is monotone.
    pub fn anchor_segs(points: &[DVec2]) -> Result<Option<Vec<Seg>>, String> {
        Ok(match shape(points)? {
            Shape::Monotone(parts) => {
                let mut segs: Vec<Seg> = parts
                    .iter()
                    .flat_map(|p| p.windows(2).map(|w| Seg::new(w[0], w[1])))
                    .collect();
                segs.sort_by(|a, b| a.a.x.total_cmp(&b.a.x));
                Some(segs)
            }
            _ => None,
        })
    }

    /// One piece of the region covered by an earlier line: over `[x0, x1]`, between the
    /// line's segment and the anchor's segment (or the line alone where there is no anchor).
    #[derive(Debug, Clone, Copy)]
    pub struct Strip {
        pub item: usize,
        pub x0: f64,
        pub x1: f64,
        pub line: Seg,
        pub anchor: Option<Seg>,
    }

    /// The covered interval of a strip at some X, with the slopes of its bounds.
    #[derive(Debug, Clone, Copy)]
    pub struct Bounds {
        pub lo: f64,
        pub hi: f64,
        pub slope_lo: f64,
        pub slope_hi: f64,
    }

    impl Strip {
        pub fn contains(&self, x: f64) -> bool {
            self.x0 <= x && x <= self.x1
        }

        pub fn at(&self, x: f64) -> Bounds {
            let l = self.line.at(x);
            let sl = self.line.slope().abs();
            match self.anchor {
                None => Bounds {
                    lo: l,
                    hi: l,
                    slope_lo: sl,
                    slope_hi: sl,
                },
                Some(a) => {
                    let q = a.at(x);
                    let sq = a.slope().abs();
                    if (l - q).abs() <= 1e-6 {
                        // Near the crossing of line and anchor either may be the bound.
                        let s = sl.max(sq);
                        Bounds {
                            lo: l.min(q),
                            hi: l.max(q),
                            slope_lo: s,
                            slope_hi: s,
                        }
                    } else if l < q {
                        Bounds {
                            lo: l,
                            hi: q,
                            slope_lo: sl,
                            slope_hi: sq,
                        }
                    } else {
                        Bounds {
                            lo: q,
                            hi: l,
                            slope_lo: sq,
                            slope_hi: sl,
                        }
                    }
                }
            }
        }
    }

    /// What a vertical line covers at its X: its hull, extended to its anchor there.
    #[derive(Debug, Clone, Copy)]
    pub struct VCover {
        pub item: usize,
        pub x: f64,
        pub lo: f64,
        pub hi: f64,
    }

    /// How a sample relates to the covered region.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub enum Class {
        Hidden,
        Touch,
        Outside { far: bool },
    }

    /// One sample of a line.
    #[derive(Debug, Clone, Copy)]
    pub struct Sample {
        /// Position along the line: X for a monotone line, arc length for a vertical one.
        pub t: f64,
        pub x: f64,
        pub y: f64,
        pub class: Class,
        /// Vertical distance from the covered region (infinite where nothing is covered).
        pub dist: f64,
        /// Below everything covered at its X (and something is): the engine draws the
        /// underside as pieces of their own.
        pub underside: bool,
        /// Near a vertex of an earlier line, where what is covered may change.
        pub at_break: bool,
        /// Not surely significant, and a bound runs parallel to the line here: the engine
        /// does not draw such a stretch if that bound is the nearest (see
        /// `a_significant_piece_keeps_its_stretch_along_a_bound`), so it ends a run.
        pub tie: bool,
        /// The engine must draw it.
        pub must: bool,
    }

    /// The model's verdict on one line.
    #[derive(Debug, Clone, Default)]
    pub struct Verdict {
        /// `Some(x)` for a vertical line at x.
        pub vertical: Option<f64>,
        pub samples: Vec<Sample>,
        /// Length of the line that must be drawn: of its significant pieces, from
        /// crossing to crossing.
        pub must_len: f64,
        /// The same, if ties did not end pieces: what the engine should draw.
        pub spec_len: f64,
        /// Length between consecutive hidden samples.
        pub hidden_len: f64,
        /// Length of the line.
        pub total: f64,
    }

    impl Verdict {
        /// Adds the must-draw length between consecutive samples of one segment of a
        /// vertical line. Every bound of what is covered at its X, and of its own hull, is
        /// a sample: so the gap next to a must-draw sample lies in the same visible stretch,
        /// which is significant, and counts whole.
        fn add_lengths(&mut self, samples: &[Sample]) {
            for w in samples.windows(2) {
                if w[0].must || w[1].must {
                    self.must_len += (w[1].y - w[0].y).abs();
                    self.spec_len += (w[1].y - w[0].y).abs();
                }
            }
        }
    }

    /// The samples (in order along a part of a monotone line) that the engine must draw,
    /// and the length it must draw. Runs of outside samples of one kind are visible pieces
    /// (the engine splits a piece where it passes from below everything covered into the
    /// open; see `a_visible_piece_is_not_cut_where_it_leaves_the_underside`); if `ties`,
    /// a tie sample also ends a run (see
    /// `a_significant_piece_keeps_its_stretch_along_a_bound`). A far sample makes a run a
    /// must, from crossing to crossing.
    fn significant_runs(samples: &[Sample], ties: bool) -> (Vec<bool>, f64) {
        let mut arc = vec![0.0; samples.len()];
        for k in 1..samples.len() {
            let (a, b) = (&samples[k - 1], &samples[k]);
            arc[k] = arc[k - 1] + DVec2::new(a.x, a.y).distance(DVec2::new(b.x, b.y));
        }
        let tie = |s: &Sample| ties && s.tie;
        let open = |s: &Sample| matches!(s.class, Class::Outside { .. }) && !tie(s);
        let far = |s: &Sample| s.class == Class::Outside { far: true };
        let mut must = vec![false; samples.len()];
        let mut len = 0.0;
        let mut k = 0;
        while k < samples.len() {
            if !open(&samples[k]) {
                k += 1;
                continue;
            }
            let mut e = k;
            while e < samples.len()
                && open(&samples[e])
                && samples[e].underside == samples[k].underside
            {
                e += 1;
            }
            if samples[k..e].iter().any(far) {
                must[k..e].iter_mut().for_each(|m| *m = true);
                // The gaps before and after the run belong to its piece, unless the kind
                // may change at the run's end (a vertex of an earlier line) or the gap
                // leads to a tie.
                let lo = if k > 0 && !samples[k].at_break && !tie(&samples[k - 1]) {
                    arc[k - 1]
                } else {
                    arc[k]
                };
                let hi = if e < samples.len() && !samples[e - 1].at_break && !tie(&samples[e]) {
                    arc[e]
                } else {
                    arc[e - 1]
                };
                len += hi - lo;
            }
            k = e;
        }
        (must, len)
    }

    /// The covered region: every strip and vertical hull added so far.
    #[derive(Debug, Clone, Default)]
    pub struct Model {
        pub strips: Vec<Strip>,
        pub verticals: Vec<VCover>,
        /// The strips by buckets of page X, [`BUCKET`] wide, that they overlap.
        by_x: HashMap<i64, Vec<usize>>,
        /// X of every vertex of every strip and vertical line, by bucket.
        breaks: HashMap<i64, Vec<f64>>,
    }

    /// Width of the buckets of page X that index the strips, millimetres.
    const BUCKET: f64 = 0.5;

    fn bucket(x: f64) -> i64 {
        (x / BUCKET).floor() as i64
    }

    /// Sorts closed intervals and merges those that overlap or touch.
    pub fn union(mut iv: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
        iv.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut out: Vec<(f64, f64)> = Vec::new();
        for (a, b) in iv {
            match out.last_mut() {
                Some(last) if a <= last.1 => last.1 = last.1.max(b),
                _ => out.push((a, b)),
            }
        }
        out
    }

    fn uniform(a: f64, b: f64, n: usize) -> impl Iterator<Item = f64> {
        (0..=n).map(move |k| {
            let t = k as f64 / n as f64;
            a + (b - a) * t
        })
    }

    impl Model {
        /// Adds line `item` and the strip between it and its anchors: at each X, the first
        /// of them defined there.
        pub fn add(
            &mut self,
            item: usize,
            points: &[DVec2],
            anchors: &[&[DVec2]],
        ) -> Result<(), String> {
            let mut segs: Vec<Vec<Seg>> = Vec::new();
            for a in anchors {
                if let Some(s) = anchor_segs(a)? {
                    segs.push(s);
                }
            }
            let anchor_at = |x: f64| -> Option<f64> {
                segs.iter()
                    .find_map(|a| a.iter().find(|s| s.a.x <= x && x <= s.b.x))
                    .map(|s| s.at(x))
            };
            match shape(points)? {
                Shape::Empty => {}
                Shape::Vertical(c, ys) => {
                    let lo = ys.iter().copied().fold(f64::INFINITY, f64::min);
                    let hi = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    let (lo, hi) = anchor_at(c).map_or((lo, hi), |q| (lo.min(q), hi.max(q)));
                    self.verticals.push(VCover { item, x: c, lo, hi });
                    self.add_break(c);
                }
                Shape::Monotone(parts) => {
                    for part in &parts {
                        for w in part.windows(2) {
                            let line = Seg::new(w[0], w[1]);
                            let mut cuts = vec![line.a.x, line.b.x];
                            for a in &segs {
                                for s in a {
                                    for x in [s.a.x, s.b.x] {
                                        if line.a.x < x && x < line.b.x {
                                            cuts.push(x);
                                        }
                                    }
                                }
                            }
                            cuts.sort_by(f64::total_cmp);
                            cuts.dedup();
                            for c in cuts.windows(2) {
                                let (s, t) = (c[0], c[1]);
                                let aseg = segs.iter().find_map(|a| {
                                    a.iter().copied().find(|g| g.a.x <= s && t <= g.b.x)
                                });
                                self.add_break(s);
                                self.add_break(t);
                                if let Some(g) = aseg {
                                    if let Some(x) = line.crossing(&g, s, t) {
                                        self.add_break(x);
                                    }
                                }
                                for b in bucket(s)..=bucket(t) {
                                    self.by_x.entry(b).or_default().push(self.strips.len());
                                }
                                self.strips.push(Strip {
                                    item,
                                    x0: s,
                                    x1: t,
                                    line,
                                    anchor: aseg,
                                });
                            }
                        }
                    }
                }
            }
            Ok(())
        }

        fn add_break(&mut self, x: f64) {
            let v = self.breaks.entry(bucket(x)).or_default();
            let k = v.partition_point(|&c| c < x);
            if v.get(k) != Some(&x) {
                v.insert(k, x);
            }
        }

        fn near_break(&self, x: f64) -> bool {
            (bucket(x - NEAR_BREAK)..=bucket(x + NEAR_BREAK)).any(|b| {
                self.breaks.get(&b).is_some_and(|v| {
                    let k = v.partition_point(|&c| c < x - NEAR_BREAK);
                    v.get(k).is_some_and(|&c| c <= x + NEAR_BREAK)
                })
            })
        }

        /// The strips that overlap `[p, q]`, each once: from the first bucket of the
        /// range that it is in.
        fn strips_over(&self, p: f64, q: f64) -> impl Iterator<Item = &Strip> {
            let first = bucket(p);
            (first..=bucket(q))
                .filter_map(move |b| self.by_x.get(&b).map(move |ids| (b, ids)))
                .flat_map(move |(b, ids)| {
                    ids.iter()
                        .map(|&i| &self.strips[i])
                        .filter(move |s| bucket(s.x0).max(first) == b && s.x1 >= p && s.x0 <= q)
                })
        }

        /// The covered intervals at `x` with the items they come from, for messages.
        pub fn explain(&self, x: f64) -> String {
            let mut s = String::new();
            for st in self.strips_over(x, x) {
                let b = st.at(x);
                s.push_str(&format!(
                    "\n    item {}: [{}, {}] (slopes {:.3}, {:.3})",
                    st.item, b.lo, b.hi, b.slope_lo, b.slope_hi
                ));
            }
            for v in self.verticals.iter().filter(|v| v.x == x) {
                s.push_str(&format!(
                    "\n    vertical item {}: [{}, {}]",
                    v.item, v.lo, v.hi
                ));
            }
            if s.is_empty() {
                s.push_str(" nothing");
            }
            s
        }

        /// The covered intervals at `x`, merged, vertical hulls at `x` included.
        pub fn cover_at(&self, x: f64) -> Vec<(f64, f64)> {
            let iv: Vec<(f64, f64)> = self
                .strips_over(x, x)
                .map(|s| {
                    let b = s.at(x);
                    (b.lo, b.hi)
                })
                .chain(
                    self.verticals
                        .iter()
                        .filter(|v| v.x == x)
                        .map(|v| (v.lo, v.hi)),
                )
                .collect();
            union(iv)
        }

        /// Classifies the point `(x, y)` of a segment with slope `slope` against `strips`;
        /// `others` are the strips left out as far from the segment, and whether each lies
        /// below it. Besides [`DELTA`], the margins allow for the rounding of `x` (a few
        /// ulps) times the slopes involved: on a steep segment Y is only that exact.
        fn classify(
            &self,
            (strips, others): (&[Strip], &[(Strip, bool)]),
            x: f64,
            y: f64,
            slope: f64,
            tol: f64,
        ) -> Sample {
            let mut hidden = false;
            let mut touch = false;
            let at_break = self.near_break(x);
            let mut far = !at_break;
            let mut dist = f64::INFINITY;
            let mut covered = false;
            let mut below_all = true;
            // Whether a bound here runs parallel to the segment (the engine asks only the
            // bound nearest to the middle of a stretch, which the model does not know).
            let mut parallel = false;
            let ulps = 8.0 * f64::EPSILON * x.abs().max(1.0);
            for s in strips.iter().filter(|s| s.contains(x)) {
                covered = true;
                for g in std::iter::once(s.line).chain(s.anchor) {
                    parallel |= (g.slope() - slope).abs() < 1e-5;
                }
                let b = s.at(x);
                let m = DELTA + ulps * (slope.abs() + b.slope_lo.max(b.slope_hi));
                if b.lo + m < y && y < b.hi - m {
                    hidden = true;
                }
                let d = if y > b.hi {
                    far &= y > b.hi + tol * f64::hypot(1.0, b.slope_hi) + FAR_MARGIN + m;
                    y - b.hi
                } else if y < b.lo {
                    far &= y < b.lo - tol * f64::hypot(1.0, b.slope_lo) - FAR_MARGIN - m;
                    below_all = false;
                    b.lo - y
                } else {
                    far = false;
                    below_all = false;
                    0.0
                };
                touch |= d <= m;
                dist = dist.min(d);
            }
            for (s, below) in others {
                if s.contains(x) {
                    covered = true;
                    below_all &= !below;
                    for g in std::iter::once(s.line).chain(s.anchor) {
                        parallel |= (g.slope() - slope).abs() < 1e-5;
                    }
                }
            }
            let class = if hidden {
                Class::Hidden
            } else if touch {
                Class::Touch
            } else {
                Class::Outside { far }
            };
            let tie = parallel && class != Class::Outside { far: true };
            Sample {
                t: x,
                x,
                y,
                class,
                dist,
                underside: covered && below_all,
                at_break,
                tie,
                must: false,
            }
        }

        /// Whether the point `(x, y)` of a segment with slope `slope` is clearly hidden.
        pub fn hidden_at(&self, x: f64, y: f64, slope: f64, tol: f64) -> bool {
            let near: Vec<Strip> = self.strips_over(x, x).copied().collect();
            self.classify((&near, &[]), x, y, slope, tol).class == Class::Hidden
        }

        /// Classifies the samples of a line against everything added so far.
        pub fn examine(&self, points: &[DVec2], tol: f64, n: usize) -> Result<Verdict, String> {
            match shape(points)? {
                Shape::Empty => Ok(Verdict::default()),
                Shape::Monotone(parts) => Ok(self.examine_monotone(&parts, tol, n)),
                Shape::Vertical(c, ys) => Ok(self.examine_vertical(c, &ys, tol, n)),
            }
        }

        fn examine_monotone(&self, parts: &[Vec<DVec2>], tol: f64, n: usize) -> Verdict {
            let mut v = Verdict::default();
            for part in parts {
                let mut part = part.clone();
                if part[0].x > part[part.len() - 1].x {
                    part.reverse();
                }
                let mut samples: Vec<Sample> = Vec::new();
                for w in part.windows(2) {
                    let seg = Seg::new(w[0], w[1]);
                    v.total += seg.length();
                    let (p, q) = (seg.a.x, seg.b.x);
                    // Strips that stay farther from the segment than any tolerance can make
                    // no difference but to the kind of piece: keep only their spans.
                    let mut near: Vec<Strip> = Vec::new();
                    let mut others: Vec<(Strip, bool)> = Vec::new();
                    for s in self.strips_over(p, q) {
                        let (u, v) = (p.max(s.x0), q.min(s.x1));
                        let mut ys = vec![s.line.at(u), s.line.at(v)];
                        let mut slope = s.line.slope().abs();
                        if let Some(a) = s.anchor {
                            ys.extend([a.at(u), a.at(v)]);
                            slope = slope.max(a.slope().abs());
                        }
                        let lo = ys.iter().copied().fold(f64::INFINITY, f64::min);
                        let hi = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                        let (y0, y1) = (seg.at(u), seg.at(v));
                        let m = tol * f64::hypot(1.0, slope) + 1e-3;
                        if lo > y0.max(y1) + m {
                            others.push((*s, true));
                        } else if hi < y0.min(y1) - m {
                            others.push((*s, false));
                        } else {
                            near.push(*s);
                        }
                    }
                    let strips = (&near[..], &others[..]);
                    let mut xs: Vec<f64> = uniform(p, q, n).collect();
                    for (o, _) in &others {
                        xs.push(o.x0);
                        xs.push(o.x1);
                    }
                    for s in &near {
                        xs.push(s.x0);
                        xs.push(s.x1);
                        for o in std::iter::once(s.line).chain(s.anchor) {
                            if let Some(x) = seg.crossing(&o, s.x0, s.x1) {
                                xs.push(x);
                            }
                        }
                    }
                    xs.retain(|&x| p <= x && x <= q);
                    xs.sort_by(f64::total_cmp);
                    xs.dedup();
                    // Between two special points close together, and next to a vertex of an
                    // earlier line (where the kind of piece may change), a sample of what
                    // lies between.
                    let spacing = (q - p) / n as f64;
                    let mids: Vec<f64> = xs
                        .windows(2)
                        .filter(|w| {
                            w[1] - w[0] < 0.5 * spacing
                                || self.near_break(w[0])
                                || self.near_break(w[1])
                        })
                        .map(|w| 0.5 * (w[0] + w[1]))
                        .filter(|&m| p < m && m < q)
                        .collect();
                    xs.extend(mids);
                    xs.sort_by(f64::total_cmp);
                    xs.dedup();
                    let first = samples.len().saturating_sub(1);
                    for &x in &xs {
                        if x == p && !samples.is_empty() {
                            continue; // the shared vertex, already sampled
                        }
                        samples.push(self.classify(strips, x, seg.at(x), seg.slope(), tol));
                    }
                    // Hidden at both ends of a gap may be by strips that end and start
                    // there: ask in the middle, where the strips are those of the whole gap.
                    for w in samples[first..].windows(2) {
                        if w[0].class == Class::Hidden && w[1].class == Class::Hidden {
                            let x = 0.5 * (w[0].x + w[1].x);
                            if self.classify(strips, x, seg.at(x), seg.slope(), tol).class
                                == Class::Hidden
                            {
                                v.hidden_len +=
                                    DVec2::new(w[0].x, w[0].y).distance(DVec2::new(w[1].x, w[1].y));
                            }
                        }
                    }
                }
                let (must, len) = significant_runs(&samples, true);
                for (s, m) in samples.iter_mut().zip(must) {
                    s.must = m;
                }
                v.must_len += len;
                v.spec_len += significant_runs(&samples, false).1;
                v.samples.extend(samples);
            }
            v
        }

        fn examine_vertical(&self, c: f64, ys: &[f64], tol: f64, n: usize) -> Verdict {
            let cover = self.cover_at(c);
            let mut v = Verdict {
                vertical: Some(c),
                ..Verdict::default()
            };
            let (mut hlo, mut hhi) = (ys[0], ys[0]);
            let mut arc = 0.0;
            for w in ys.windows(2) {
                let (y0, y1) = (w[0], w[1]);
                let (lo, hi) = (y0.min(y1), y0.max(y1));
                v.total += hi - lo;
                let mut zs: Vec<f64> = uniform(y0, y1, n).collect();
                for &(a, b) in &cover {
                    zs.push(a);
                    zs.push(b);
                }
                zs.push(hlo);
                zs.push(hhi);
                zs.retain(|&y| lo <= y && y <= hi);
                zs.sort_by(f64::total_cmp);
                zs.dedup();
                if y1 < y0 {
                    zs.reverse();
                }
                let mut samples: Vec<Sample> = Vec::new();
                for &y in &zs {
                    let outside = |a: f64, b: f64| {
                        if y > b {
                            y - b
                        } else if y < a {
                            a - y
                        } else {
                            0.0
                        }
                    };
                    let to_cover = cover
                        .iter()
                        .map(|&(a, b)| outside(a, b))
                        .fold(f64::INFINITY, f64::min);
                    let dist = to_cover.min(outside(hlo, hhi));
                    let in_cover = cover.iter().any(|&(a, b)| a + DELTA < y && y < b - DELTA);
                    let in_hull = hlo + DELTA < y && y < hhi - DELTA;
                    let class = if in_cover || in_hull {
                        Class::Hidden
                    } else if dist <= DELTA {
                        Class::Touch
                    } else {
                        Class::Outside {
                            far: to_cover > tol + FAR_MARGIN,
                        }
                    };
                    samples.push(Sample {
                        t: arc + (y - y0).abs(),
                        x: c,
                        y,
                        class,
                        dist,
                        underside: false,
                        at_break: false,
                        tie: false,
                        must: class == Class::Outside { far: true },
                    });
                }
                arc += (y1 - y0).abs();
                v.add_lengths(&samples);
                // Every bound at c and of the hull is a sample: hidden at both ends of a gap
                // means hidden all along it.
                for w in samples.windows(2) {
                    if w[0].class == Class::Hidden && w[1].class == Class::Hidden {
                        v.hidden_len += (w[1].y - w[0].y).abs();
                    }
                }
                v.samples.extend(samples);
                hlo = hlo.min(y1);
                hhi = hhi.max(y1);
            }
            v
        }
    }
}

use reference::{Class, Model, Verdict};

/// Runs the engine over `lines` exactly as `scene::remove_hidden` does, keeping every
/// line's pieces.
fn run_engine(lines: &[Line], tol: f64) -> Vec<Vec<Vec<DVec2>>> {
    let mut engine = Horizon::new(tol);
    let mut anchors: Vec<Option<Option<Anchor>>> = vec![None; lines.len()];
    let mut out = Vec::with_capacity(lines.len());
    let mut buf = PieceBuf::default();
    for line in lines {
        for &a in &line.anchors {
            if anchors[a].is_none() {
                anchors[a] = Some(Anchor::new(&lines[a].points));
            }
        }
        let list: Vec<&Anchor> = line
            .anchors
            .iter()
            .filter_map(|&a| anchors[a].as_ref().and_then(|x| x.as_ref()))
            .collect();
        buf.clear();
        engine.process_into(&line.points, &list, &mut buf, None);
        out.push(buf.pieces().map(|p| p.to_vec()).collect());
    }
    out
}

/// The arc-length intervals that the stretches of `piece` cover along the vertical line
/// through the Ys `ys` (consecutive ones distinct), each stretch on one segment in its
/// direction and each after the one before (a piece may jump over a hidden part of the
/// line that retraces it); `None` if it does not run along the line.
fn vertical_spans(ys: &[f64], piece: &[DVec2]) -> Option<Vec<(f64, f64)>> {
    let mut cum = vec![0.0];
    for w in ys.windows(2) {
        cum.push(cum[cum.len() - 1] + (w[1] - w[0]).abs());
    }
    let mut out = Vec::new();
    let mut t = 0.0;
    for w in piece.windows(2) {
        let (p, q) = (w[0].y, w[1].y);
        let span = ys.windows(2).enumerate().find_map(|(k, s)| {
            let (a, b) = (s[0], s[1]);
            let inside = |y: f64| a.min(b) - 1e-9 <= y && y <= a.max(b) + 1e-9;
            let along = (q - p) * (b - a) > 0.0;
            let (u, v) = (cum[k] + (p - a).abs(), cum[k] + (q - a).abs());
            (inside(p) && inside(q) && along && u >= t - 1e-9).then_some((u, v))
        })?;
        t = span.1;
        out.push(span);
    }
    Some(out)
}

/// Distance from `p` to the segment `a`–`b`.
fn dist_to_segment(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let d = b - a;
    let l2 = d.length_squared();
    if l2 == 0.0 {
        return p.distance(a);
    }
    let t = ((p - a).dot(d) / l2).clamp(0.0, 1.0);
    p.distance(a + d * t)
}

fn length(points: &[DVec2]) -> f64 {
    points.windows(2).map(|w| w[0].distance(w[1])).sum()
}

/// Totals over a whole scene.
#[derive(Debug, Clone, Copy, Default)]
struct Totals {
    drawn: f64,
    must: f64,
    spec: f64,
    hidden: f64,
    total: f64,
    samples: usize,
    must_samples: usize,
    hidden_samples: usize,
}

/// Checks the engine's pieces of line `i` against the model's verdict.
fn check_line(
    i: usize,
    line: &Line,
    verdict: &Verdict,
    pieces: &[Vec<DVec2>],
    (model, model_tol): (&Model, f64),
) -> Result<f64, String> {
    let pts = &line.points;
    let show = |pieces: &[Vec<DVec2>]| -> String {
        pieces
            .iter()
            .map(|p| {
                format!(
                    "\n    {:?}",
                    p.iter().map(|v| (v.x, v.y)).collect::<Vec<_>>()
                )
            })
            .collect()
    };
    let fail = |what: String| -> Result<f64, String> {
        Err(format!(
            "line {i} (anchors {:?}): {what}\n  engine pieces:{}",
            line.anchors,
            show(pieces)
        ))
    };
    // Every piece is a polyline along the line (to 1e-7 mm: where slabs 1e-9 mm wide meet a
    // steep segment the engine's crossings are that far off it).
    for (n, piece) in pieces.iter().enumerate() {
        if piece.len() < 2 || piece.iter().any(|p| !p.is_finite()) {
            return fail(format!("piece {n} is degenerate: {piece:?}"));
        }
        for w in piece.windows(2) {
            let on_one = pts.windows(2).any(|s| {
                s[0].is_finite()
                    && s[1].is_finite()
                    && dist_to_segment(w[0], s[0], s[1]) < 1e-7
                    && dist_to_segment(w[1], s[0], s[1]) < 1e-7
            });
            if !on_one {
                return fail(format!(
                    "piece {n} has a stretch {:?} -> {:?} that is not on one segment of the line",
                    w[0], w[1]
                ));
            }
        }
    }
    let drawn: f64 = pieces.iter().map(|p| length(p)).sum();
    if verdict.samples.is_empty() && verdict.total == 0.0 {
        if !pieces.is_empty() {
            return fail("a line without segments has pieces".into());
        }
        return Ok(0.0);
    }
    // The drawn stretches as intervals of X, or of arc length for a vertical line.
    let vertical = verdict.vertical;
    let mut iv: Vec<(f64, f64)> = Vec::new();
    for (n, piece) in pieces.iter().enumerate() {
        if let Some(c) = vertical {
            if piece.iter().any(|p| (p.x - c).abs() > 1e-9) {
                return fail(format!("piece {n} of a vertical line at X = {c} leaves it"));
            }
            let mut ys: Vec<f64> = pts.iter().map(|p| p.y).collect();
            ys.dedup();
            match vertical_spans(&ys, piece) {
                Some(spans) => iv.extend(spans),
                None => {
                    return fail(format!(
                        "piece {n} does not run along the vertical line in its direction"
                    ))
                }
            }
        } else {
            let first = pts.iter().find(|p| p.is_finite()).expect("has points");
            let last = pts
                .iter()
                .rev()
                .find(|p| p.is_finite())
                .expect("has points");
            let dir = (last.x - first.x).signum();
            if piece.windows(2).any(|w| (w[1].x - w[0].x).signum() != dir) {
                return fail(format!(
                    "piece {n} does not follow the line's direction in X"
                ));
            }
            let (a, b) = (piece[0].x, piece[piece.len() - 1].x);
            iv.push((a.min(b), a.max(b)));
        }
    }
    iv.sort_by(|a, b| a.0.total_cmp(&b.0));
    for w in iv.windows(2) {
        if w[1].0 < w[0].1 - 1e-9 {
            return fail(format!(
                "drawn twice: stretches {:?} and {:?} overlap",
                w[0], w[1]
            ));
        }
    }
    let axis = if vertical.is_some() {
        "arc length"
    } else {
        "X"
    };
    for s in &verdict.samples {
        let t = s.t;
        if s.must && !iv.iter().any(|&(a, b)| a - 1e-9 <= t && t <= b + 1e-9) {
            return fail(format!(
                "the point ({}, {}) is clearly visible but not drawn: it lies on a visible \
                 piece that gets farther than the tolerance from the covered region \
                 somewhere (this point: {} mm vertically)\n  covered at X:{}",
                s.x,
                s.y,
                s.dist,
                model.explain(s.x)
            ));
        }
        // The engine joins pieces whose ends are within JOIN_MM: a hidden stretch shorter
        // than that (across a steep bound) may be drawn over. So the line must be hidden
        // a little farther than that on both sides of the point too.
        let joined = || {
            if vertical.is_some() {
                return false;
            }
            let seg = pts
                .windows(2)
                .filter(|w| w[0].is_finite() && w[1].is_finite())
                .map(|w| reference::Seg::new(w[0], w[1]))
                .find(|g| g.a.x <= s.x && s.x <= g.b.x);
            seg.is_none_or(|g| {
                let dx = 2.0 * JOIN_MM / f64::hypot(1.0, g.slope());
                [s.x - dx, s.x + dx].iter().any(|&x| {
                    let x = x.clamp(g.a.x, g.b.x);
                    !model.hidden_at(x, g.at(x), g.slope(), model_tol)
                })
            })
        };
        if s.class == Class::Hidden && iv.iter().any(|&(a, b)| a < t && t < b) && !joined() {
            return fail(format!(
                "the point ({}, {}) is clearly hidden but drawn (inside a drawn {axis} \
                 stretch)\n  covered at X:{}",
                s.x,
                s.y,
                model.explain(s.x)
            ));
        }
    }
    let slack = 1e-7 * (1.0 + pieces.len() as f64);
    if drawn < verdict.must_len - slack {
        return fail(format!(
            "drawn length {drawn} is less than the clearly visible length {}",
            verdict.must_len
        ));
    }
    if drawn > verdict.total - verdict.hidden_len + slack {
        return fail(format!(
            "drawn length {drawn} is more than the length {} less the clearly hidden {}",
            verdict.total, verdict.hidden_len
        ));
    }
    Ok(drawn)
}

/// Runs the engine and the model over `lines` and checks every line.
fn check_lines(lines: &[Line], tol: f64, n: usize) -> Result<Totals, String> {
    let pieces = run_engine(lines, tol);
    let mut model = Model::default();
    let mut t = Totals::default();
    for (i, line) in lines.iter().enumerate() {
        for &a in &line.anchors {
            assert!(a < i, "line {i}: its anchor {a} must come earlier");
        }
        let verdict = model
            .examine(&line.points, tol, n)
            .map_err(|e| format!("line {i}: {e}"))?;
        t.drawn += check_line(i, line, &verdict, &pieces[i], (&model, tol))?;
        t.must += verdict.must_len;
        t.spec += verdict.spec_len;
        t.hidden += verdict.hidden_len;
        t.total += verdict.total;
        t.samples += verdict.samples.len();
        t.must_samples += verdict.samples.iter().filter(|s| s.must).count();
        t.hidden_samples += verdict
            .samples
            .iter()
            .filter(|s| s.class == Class::Hidden)
            .count();
        model
            .add(
                i,
                &line.points,
                &line
                    .anchors
                    .iter()
                    .map(|&a| &lines[a].points[..])
                    .collect::<Vec<_>>(),
            )
            .map_err(|e| format!("line {i}: {e}"))?;
    }
    Ok(t)
}

/// `lines` as Rust code, for reproducing a failure.
fn code(lines: &[Line]) -> String {
    let mut s = String::from("let lines = vec![\n");
    for l in lines {
        let pts: Vec<String> = l
            .points
            .iter()
            .map(|p| {
                if p.is_finite() {
                    format!("({:?}, {:?})", p.x, p.y)
                } else {
                    "(f64::NAN, f64::NAN)".to_string()
                }
            })
            .collect();
        let _ = writeln!(s, "    line(&[{}], &{:?}),", pts.join(", "), l.anchors);
    }
    s.push_str("];");
    s
}

fn line(points: &[(f64, f64)], anchors: &[usize]) -> Line {
    Line {
        points: points.iter().map(|&(x, y)| DVec2::new(x, y)).collect(),
        anchors: anchors.to_vec(),
    }
}

// ---------------------------------------------------------------------------------------
// Random polyline scenes.

/// One random line, before it is resolved against the lines before it.
#[derive(Debug, Clone)]
enum Spec {
    /// A monotone polyline from X `x0` to `x1`, vertex spacing by `steps`.
    Polyline {
        x0: f64,
        x1: f64,
        /// (relative step to the next vertex, Y) per vertex.
        steps: Vec<(f64, f64)>,
        /// Round X and Y to whole millimetres (shared vertices, exact ties).
        grid: bool,
        /// 0, 1: no break; 2: a NaN point inserted; 3: a vertex replaced by NaN.
        brk: u8,
        at: Index,
        /// Vertices moved to (next to) an earlier line's vertex X, and maybe onto its Y:
        /// (vertex, earlier vertex, offset kind, take its Y).
        snaps: Vec<(Index, Index, u8, bool)>,
        anchors: Vec<Index>,
    },
    /// A vertical line at X `x`, or at an earlier line's vertex X.
    Vertical {
        x: f64,
        snap: Option<Index>,
        ys: Vec<f64>,
        grid: bool,
        anchors: Vec<Index>,
    },
    /// A copy of part of an earlier line shifted by `dy`: ties, near ties.
    Copy {
        of: Index,
        dy: f64,
        /// The part: from one point to another (the whole line if they are in the wrong
        /// order).
        from: Index,
        to: Index,
        anchors: Vec<Index>,
    },
}

fn spec() -> impl Strategy<Value = Spec> {
    let anchor = || {
        prop_oneof![
            2 => Just(vec![]),
            4 => prop::collection::vec(any::<Index>(), 1..=1),
            1 => prop::collection::vec(any::<Index>(), 2..=3),
        ]
    };
    prop_oneof![
        6 => (
            0.0..100.0f64,
            0.0..100.0f64,
            prop::collection::vec((0.05..1.0f64, 0.0..50.0f64), 2..=20),
            prop::bool::weighted(0.3),
            0u8..4,
            any::<Index>(),
            prop::collection::vec(
                (any::<Index>(), any::<Index>(), 0u8..4, any::<bool>()),
                0..=3,
            ),
            anchor(),
        )
            .prop_map(|(x0, x1, steps, grid, brk, at, snaps, anchors)| Spec::Polyline {
                x0,
                x1,
                steps,
                grid,
                brk,
                at,
                snaps,
                anchors,
            }),
        1 => (
            0.0..100.0f64,
            prop::option::weighted(0.7, any::<Index>()),
            prop::collection::vec(0.0..50.0f64, 2..=6),
            prop::bool::weighted(0.3),
            anchor(),
        )
            .prop_map(|(x, snap, ys, grid, anchors)| Spec::Vertical {
                x,
                snap,
                ys,
                grid,
                anchors,
            }),
        1 => (
            any::<Index>(),
            prop::sample::select(vec![0.0, 0.004, -0.004, 0.02, -0.3]),
            any::<Index>(),
            any::<Index>(),
            anchor(),
        )
            .prop_map(|(of, dy, from, to, anchors)| Spec::Copy {
                of,
                dy,
                from,
                to,
                anchors,
            }),
    ]
}

/// Resolves specs into lines.
fn build(specs: &[Spec]) -> Vec<Line> {
    let mut out: Vec<Line> = Vec::new();
    for (i, spec) in specs.iter().enumerate() {
        let pick = |a: &[Index]| -> Vec<usize> {
            if i == 0 {
                vec![]
            } else {
                a.iter().map(|ix| ix.index(i)).collect()
            }
        };
        let round = |v: f64, grid: bool| if grid { v.round() } else { v };
        let l = match spec {
            Spec::Polyline {
                x0,
                x1,
                steps,
                grid,
                brk,
                at,
                snaps,
                anchors,
            } => {
                let (x0, mut x1) = (*x0, *x1);
                if (x1 - x0).abs() < 2.0 {
                    x1 = if x0 < 50.0 { x0 + 2.0 } else { x0 - 2.0 };
                }
                let sum: f64 = steps[..steps.len() - 1].iter().map(|s| s.0).sum();
                let mut acc = 0.0;
                let mut pts: Vec<DVec2> = Vec::new();
                for (k, &(w, y)) in steps.iter().enumerate() {
                    let x = if k + 1 == steps.len() {
                        x1
                    } else {
                        x0 + (x1 - x0) * (acc / sum)
                    };
                    acc += w;
                    let p = DVec2::new(round(x, *grid), round(y, *grid));
                    if pts.last().is_none_or(|q| q.x != p.x) {
                        pts.push(p);
                    }
                }
                if pts.len() < 2 {
                    let p = pts[0];
                    pts.push(DVec2::new(p.x + (x1 - x0).signum(), p.y));
                }
                let earlier: Vec<DVec2> = out
                    .iter()
                    .flat_map(|l| l.points.iter())
                    .filter(|p| p.is_finite())
                    .copied()
                    .collect();
                for &(k, e, kind, take_y) in snaps {
                    if earlier.is_empty() {
                        break;
                    }
                    let k = k.index(pts.len());
                    let e = earlier[e.index(earlier.len())];
                    let x = e.x + [0.0, 1e-9, -1e-9, 1e-6][kind as usize];
                    let dir = (pts[pts.len() - 1].x - pts[0].x).signum();
                    let after = |a: f64, b: f64| (b - a) * dir > 0.0;
                    // Only where the line stays strictly monotone.
                    if (k == 0 || after(pts[k - 1].x, x))
                        && (k + 1 == pts.len() || after(x, pts[k + 1].x))
                    {
                        pts[k].x = x;
                        if take_y {
                            pts[k].y = e.y;
                        }
                    }
                }
                let nan = DVec2::splat(f64::NAN);
                match brk {
                    2 => pts.insert(1 + at.index(pts.len() - 1), nan),
                    3 if pts.len() >= 3 => {
                        let k = 1 + at.index(pts.len() - 2);
                        pts[k] = nan;
                    }
                    _ => {}
                }
                Line {
                    points: pts,
                    anchors: pick(anchors),
                }
            }
            Spec::Vertical {
                x,
                snap,
                ys,
                grid,
                anchors,
            } => {
                let earlier: Vec<f64> = out
                    .iter()
                    .flat_map(|l| l.points.iter())
                    .filter(|p| p.is_finite())
                    .map(|p| p.x)
                    .collect();
                let c = match snap {
                    Some(s) if !earlier.is_empty() => earlier[s.index(earlier.len())],
                    _ => round(*x, *grid),
                };
                Line {
                    points: ys.iter().map(|&y| DVec2::new(c, round(y, *grid))).collect(),
                    anchors: pick(anchors),
                }
            }
            Spec::Copy {
                of,
                dy,
                from,
                to,
                anchors,
            } => {
                if i == 0 {
                    line(&[(10.0, 10.0), (60.0, 30.0)], &[])
                } else {
                    let src = &out[of.index(i)].points;
                    let (a, b) = (from.index(src.len()), to.index(src.len()));
                    let part = if a < b { &src[a..=b] } else { &src[..] };
                    Line {
                        points: part.iter().map(|p| *p + DVec2::new(0.0, *dy)).collect(),
                        anchors: pick(anchors),
                    }
                }
            }
        };
        out.push(l);
    }
    out
}

const TOL: f64 = 0.01;

/// The number of cases of a property: `default`, or `PROPTEST_CASES` if set (for longer
/// hunts).
fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: cases(200),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_polylines_match_the_reference(specs in prop::collection::vec(spec(), 2..=15)) {
        let lines = build(&specs);
        let r = check_lines(&lines, TOL, 100);
        prop_assert!(r.is_ok(), "{}\nscene (tolerance {TOL}):\n{}", r.unwrap_err(), code(&lines));
    }
}

// ---------------------------------------------------------------------------------------
// Random surfaces and views through the real pipeline.

#[derive(Debug, Clone)]
enum Term {
    /// a·sin(b·x + c)·cos(d·z)
    Wave(f64, f64, f64, f64),
    /// a·exp(−((x − b)² + (z − c)²)/d)
    Bump(f64, f64, f64, f64),
    /// a·x·z
    Saddle(f64),
}

fn num(v: f64) -> String {
    if v < 0.0 {
        format!("({v:.3})")
    } else {
        format!("{v:.3}")
    }
}

fn expression(terms: &[Term], constant: f64) -> String {
    let mut parts: Vec<String> = terms
        .iter()
        .map(|t| match *t {
            Term::Wave(a, b, c, d) => {
                format!("{}*sin({}*x+{})*cos({}*z)", num(a), num(b), num(c), num(d))
            }
            Term::Bump(a, b, c, d) => format!(
                "{}*exp(-((x-{})^2+(z-{})^2)/{})",
                num(a),
                num(b),
                num(c),
                num(d)
            ),
            Term::Saddle(a) => format!("{}*x*z", num(a)),
        })
        .collect();
    parts.push(num(constant));
    parts.join("+")
}

fn term() -> impl Strategy<Value = Term> {
    prop_oneof![
        (-2.0..2.0f64, 0.2..3.0f64, -3.0..3.0f64, 0.2..3.0f64)
            .prop_map(|(a, b, c, d)| Term::Wave(a, b, c, d)),
        (-2.0..2.0f64, -3.0..3.0f64, -3.0..3.0f64, 0.3..5.0f64)
            .prop_map(|(a, b, c, d)| Term::Bump(a, b, c, d)),
        (-0.5..0.5f64).prop_map(Term::Saddle),
    ]
}

/// A scene through the real pipeline.
#[derive(Debug, Clone)]
struct SceneCase {
    expr: String,
    grid: (usize, usize),
    lines: Lines,
    occlusion: Occlusion,
    refine: Refine,
    az: f64,
    el: f64,
}

impl std::fmt::Display for SceneCase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "expression {:?}, grid {}x{}, lines {:?}, occlusion {:?}, refine {:?}, view {},{}",
            self.expr,
            self.grid.0,
            self.grid.1,
            self.lines,
            self.occlusion,
            self.refine,
            self.az,
            self.el
        )
    }
}

/// Prepares the scene, runs the engine over its items and checks them.
fn check_scene(case: &SceneCase, n: usize) -> Result<Totals, String> {
    let mut scene = Scene::new(Expression::parse(&case.expr).map_err(|e| e.to_string())?);
    scene.grid = case.grid;
    scene.lines = case.lines;
    scene.occlusion = case.occlusion;
    scene.refine = case.refine;
    scene.view = View::new(case.az, case.el).map_err(|e| e.to_string())?;
    let prepared = prepare(&scene).map_err(|e| e.to_string())?;
    let lines: Vec<Line> = prepared
        .items
        .iter()
        .map(|it| Line {
            points: it.points.clone(),
            anchors: it.anchors.clone(),
        })
        .collect();
    check_lines(&lines, scene.tolerance, n).map_err(|e| {
        let mut s = format!("{e}\nscene: {case}");
        let _ = write!(s, "\nitems ({}):", lines.len());
        if lines.len() <= 40 {
            let _ = write!(s, "\n{}", code(&lines));
        }
        s
    })
}

fn scene_case() -> impl Strategy<Value = SceneCase> {
    let az = prop_oneof![
        1 => Just(0.0),
        1 => Just(90.0),
        1 => Just(180.0),
        1 => Just(270.0),
        4 => 0.0..360.0f64,
    ];
    let el = prop_oneof![
        1 => Just(0.0),
        1 => Just(90.0),
        1 => Just(-90.0),
        4 => -89.0..89.0f64,
    ];
    let lines = prop::sample::select(vec![Lines::X, Lines::Z, Lines::Both]);
    let occlusion = prop_oneof![3 => Just(Occlusion::Lines), 1 => Just(Occlusion::Surface)];
    let refine = prop_oneof![
        2 => Just(Refine::Uniform(1)),
        1 => (2usize..=4).prop_map(Refine::Uniform),
        1 => (0.05..0.5f64).prop_map(Refine::Adaptive),
    ];
    (
        prop::collection::vec(term(), 1..=3),
        -1.0..1.0f64,
        (2usize..=25, 2usize..=25),
        lines,
        (occlusion, refine),
        az,
        el,
    )
        .prop_map(|(terms, c, grid, lines, (occlusion, refine), az, el)| {
            // The surface occluders (up to 8 lines per grid interval each way) and the
            // refinement multiply the lines, and the reference is quadratic: keep those
            // small.
            let (grid, refine) = match (occlusion, refine) {
                (Occlusion::Surface, Refine::Uniform(k)) => {
                    ((grid.0.min(4), grid.1.min(4)), Refine::Uniform(k.min(2)))
                }
                (Occlusion::Surface, r) => ((grid.0.min(4), grid.1.min(4)), r),
                (Occlusion::Lines, Refine::Uniform(1)) => (grid, refine),
                (Occlusion::Lines, r) => ((grid.0.min(12), grid.1.min(12)), r),
            };
            SceneCase {
                expr: expression(&terms, c),
                grid,
                lines,
                occlusion,
                refine,
                az,
                el,
            }
        })
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: cases(100),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_surfaces_match_the_reference(case in scene_case()) {
        let r = check_scene(&case, 16);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }
}

// ---------------------------------------------------------------------------------------
// Fixed scenes.

/// Checks a fixed scene and that the engine draws within 0.1% of the clearly visible length.
fn fixed(expr: &str, grid: usize, lines: Lines, az: f64, el: f64) -> Totals {
    fixed_with(
        expr,
        grid,
        lines,
        Occlusion::Lines,
        Refine::Uniform(1),
        az,
        el,
    )
}

/// [`fixed`] with the occlusion and refinement of the pipeline given.
fn fixed_with(
    expr: &str,
    grid: usize,
    lines: Lines,
    occlusion: Occlusion,
    refine: Refine,
    az: f64,
    el: f64,
) -> Totals {
    let case = SceneCase {
        expr: expr.to_string(),
        grid: (grid, grid),
        lines,
        occlusion,
        refine,
        az,
        el,
    };
    let t = check_scene(&case, 16).unwrap_or_else(|e| panic!("{e}"));
    assert!(t.spec > 0.0, "{case}: nothing clearly visible: {t:?}");
    assert!(
        (t.drawn - t.spec).abs() <= 1e-3 * t.spec,
        "{case}: drawn {} mm, clearly visible {} mm (differ by {:.4}%), total {} mm, \
         clearly hidden {} mm",
        t.drawn,
        t.spec,
        100.0 * (t.drawn - t.spec) / t.spec,
        t.total,
        t.hidden
    );
    t
}

#[test]
fn wave_at_30_30() {
    for lines in [Lines::X, Lines::Z, Lines::Both] {
        let t = fixed("sin(x)*cos(z)", 20, lines, 30.0, 30.0);
        assert!(t.hidden > 0.0, "{lines:?}: something must be hidden: {t:?}");
    }
}

#[test]
fn gaussian_edge_on_from_the_front() {
    for lines in [Lines::X, Lines::Z, Lines::Both] {
        fixed("exp(-(x^2+z^2))", 20, lines, 0.0, 0.0);
    }
}

#[test]
fn gaussian_from_the_side_with_edge_on_x_lines() {
    for lines in [Lines::X, Lines::Z, Lines::Both] {
        fixed("exp(-(x^2+z^2))", 20, lines, 90.0, 20.0);
    }
}

#[test]
fn gaussian_straight_down() {
    for lines in [Lines::X, Lines::Z, Lines::Both] {
        let t = fixed("exp(-(x^2+z^2))", 20, lines, 45.0, 90.0);
        assert!(
            (t.drawn - t.total).abs() < 1e-6 * t.total,
            "{lines:?}: from straight above everything is seen: {t:?}"
        );
    }
}

#[test]
fn flat_surface_edge_on_is_one_line() {
    for lines in [Lines::X, Lines::Both] {
        let t = fixed("1", 7, lines, 0.0, 0.0);
        assert!((t.drawn - 190.0).abs() < 1e-6, "{lines:?}: {t:?}");
    }
}

#[test]
fn wave_from_below_and_behind() {
    for lines in [Lines::X, Lines::Z, Lines::Both] {
        fixed("sin(x)*cos(z)", 20, lines, 200.0, -35.0);
    }
}

#[test]
fn wave_with_the_default_pipeline() {
    // Surface occluders and adaptive sampling: many more lines, most of them hidden.
    for lines in [Lines::X, Lines::Both] {
        fixed_with(
            "sin(x)*cos(z)",
            5,
            lines,
            Occlusion::Surface,
            Refine::Adaptive(0.05),
            30.0,
            30.0,
        );
    }
}

#[test]
fn nearly_vertical_segment_among_vertical_lines() {
    // A segment 1e-9 mm wide and 34 mm tall, next to vertical lines at the same X.
    let lines = vec![
        line(&[(46.0, 0.0), (46.0, 0.0)], &[]),
        line(&[(46.0, 0.0), (46.0, 0.0)], &[]),
        line(
            &[
                (26.230895056316484, 0.0),
                (39.23306695067792, 40.77804710916157),
                (80.55877760594987, 0.0),
                (85.93273355062291, 0.0),
                (91.30668949529594, 0.0),
            ],
            &[],
        ),
        line(
            &[
                (46.0, 0.0),
                (46.0, 0.0),
                (46.0, 42.546505613518775),
                (46.0, 0.0),
            ],
            &[],
        ),
        line(
            &[
                (46.0, 0.0),
                (46.0, 0.0),
                (46.0, 42.546505613518775),
                (46.0, 0.0),
            ],
            &[],
        ),
        line(
            &[
                (47.005158714315805, 0.0),
                (45.329972607102796, 49.652695523065304),
                (24.092031620400086, 0.0),
                (22.41684551318708, 0.0),
                (20.74165940597407, 0.0),
                (19.066473298761064, 0.0),
                (17.391287191548056, 0.0),
                (15.716101084335051, 0.0),
                (14.040914977122043, 0.0),
                (12.365728869909034, 0.0),
                (10.690542762696026, 0.0),
                (9.015356655483018, 0.0),
                (7.3401705482700095, 0.0),
                (5.664984441057001, 0.0),
                (0.0, 0.0),
            ],
            &[],
        ),
        line(
            &[
                (82.94121931727781, 0.0),
                (72.76526696385915, 0.0),
                (72.25300755021905, 0.0),
                (71.74074813657896, 0.0),
                (61.94346335517304, 0.0),
                (52.14175025328721, 0.0),
                (48.29048762945817, 0.0),
                (42.017796209864876, 4.057910306800845),
                (41.39731785286538, 0.0),
                (40.885058439225276, 0.0),
                (31.681495891316104, 0.0),
                (25.77463994855085, 0.0),
                (25.262380534910754, 0.0),
                (19.058824339835326, 0.0),
                (15.475757339141893, 0.0),
                (9.673703351349886, 0.0),
                (0.0, 0.0),
            ],
            &[2],
        ),
        line(&[(0.0, 0.0), (2.0, 0.0)], &[]),
        line(
            &[(0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)],
            &[],
        ),
        line(
            &[
                (56.0, 0.0),
                (46.000000001, 0.0),
                (46.0, 34.0),
                (44.0, 0.0),
                (42.0, 0.0),
                (37.0, 0.0),
            ],
            &[],
        ),
    ];
    check_lines(&lines, TOL, 100).unwrap_or_else(|e| panic!("{e}\n{}", code(&lines)));
}

// ---------------------------------------------------------------------------------------
// Regressions: cases the reference found, kept as fixed inputs.

/// A vertical run's strip reaches its anchor at every X where the anchor is defined, the
/// ends of its parts between breaks included. (Found by the reference: at the first vertex
/// after a break, X = 6, `anchor_value` took the segment ending there, the break; fixed in
/// f1cfa25.)
#[test]
fn vertical_run_reaches_its_anchor_after_a_break() {
    let p = |x: f64, y: f64| DVec2::new(x, y);
    let nan = f64::NAN;
    let front = [
        p(0.0, 0.0),
        p(4.0, 0.0),
        p(nan, nan),
        p(6.0, 0.0),
        p(10.0, 0.0),
    ];
    let anchor = Anchor::new(&front).expect("monotone");
    for c in [0.0, 4.0, 6.0, 10.0] {
        let mut h = Horizon::new(TOL);
        h.process(&front, None);
        // The surface from the front line up to y = 3 at X = c, seen edge-on.
        h.process(&[p(c, 2.0), p(c, 3.0)], Some(&anchor));
        let covered = h.covered_at(c);
        assert_eq!(
            covered,
            vec![(0.0, 3.0)],
            "at X = {c} the strip from the vertical run (2..3) down to its anchor (0) \
             must be covered"
        );
        let behind = h.process(&[p(c, 0.0), p(c, 3.0)], None);
        assert!(
            behind.is_empty(),
            "at X = {c} a line behind that strip must be hidden, got {behind:?}"
        );
    }
}

/// A vertical run (an edge-on line) covers only its own X. Two lines without anchors cover
/// only themselves, on both sides of it. (A work-in-progress fast path for one band once
/// let the vertical run's interval at X = 10 leak into the slabs on both sides when the
/// third line crossed X = 10: all of 0..20 between the two lines was covered.)
#[test]
fn a_vertical_run_covers_only_its_own_x() {
    let p = |x: f64, y: f64| DVec2::new(x, y);
    let mut h = Horizon::new(TOL);
    h.process(&[p(0.0, 10.0), p(20.0, 10.0)], None);
    h.process(&[p(10.0, 0.0), p(10.0, 20.0)], None);
    h.process(&[p(0.0, 5.0), p(20.0, 5.0)], None);
    assert_eq!(h.covered_at(10.0), vec![(0.0, 20.0)]);
    for x in [9.0, 11.0] {
        assert_eq!(
            h.covered_at(x),
            vec![(5.0, 5.0), (10.0, 10.0)],
            "at X = {x} only the two lines are covered"
        );
    }
    let between = h.process(&[p(0.0, 7.0), p(20.0, 7.0)], None);
    assert_eq!(
        between.iter().map(|q| length(q)).sum::<f64>(),
        20.0,
        "{between:?}"
    );
}

#[test]
fn lines_without_anchors_leave_the_gap_between_them_open() {
    // Found by the random polylines against a work-in-progress fast path of the engine:
    // a line between two lines that cover only themselves was hidden over 1.5..2.
    let lines = vec![
        line(
            &[
                (0.0, 0.0),
                (24.73098591056322, 0.0),
                (49.46197182112644, 0.0),
                (74.19295773168966, 42.012446638823484),
            ],
            &[],
        ),
        line(
            &[
                (0.0, 0.0),
                (0.5, 0.0),
                (1.0, 0.0),
                (1.5000000000000002, 14.629628104004592),
                (2.0, 36.39717092622458),
            ],
            &[],
        ),
        line(
            &[
                (83.56372025809249, 0.0),
                (55.70914683872833, 0.0),
                (27.854573419364165, 45.19521229511845),
                (0.0, 0.0),
            ],
            &[],
        ),
    ];
    check_lines(&lines, TOL, 100).unwrap_or_else(|e| panic!("{e}\n{}", code(&lines)));
}

#[test]
fn a_hidden_sliver_narrower_than_the_join_distance_may_be_drawn_over() {
    // Line 1 ends in a segment 1e-9 mm wide and 47 mm tall; the strip of line 2 reaches
    // up to it, so line 3 is hidden there over less than JOIN_MM, and the engine joins its
    // pieces across.
    let lines = vec![
        line(&[(42.25174555120562, 0.0), (42.25174555120562, 0.0)], &[]),
        line(
            &[
                (64.32399234919761, 0.0),
                (49.61254582031658, 0.0),
                (42.25174555120562, 0.0),
                (42.25174555020563, 47.65145676530471),
            ],
            &[],
        ),
        line(&[(81.11428079201832, 0.0), (0.0, 0.0)], &[1]),
        line(
            &[
                (94.92696770983196, 0.0),
                (47.60078139610799, 0.0),
                (45.64486308898458, 16.062860843265895),
                (24.932913197726464, 0.0),
                (0.0, 0.0),
            ],
            &[],
        ),
    ];
    check_lines(&lines, TOL, 100).unwrap_or_else(|e| panic!("{e}\n{}", code(&lines)));
}

// ---------------------------------------------------------------------------------------
// The tie rule (module doc of `horizon`), where it cuts pieces that are seen elsewhere.

/// A stretch that stays within the tolerance of the silhouette while running parallel
/// to the bound it is near (slopes within `TIE_SLOPE`) is a tie and is never drawn, even
/// when the same line goes on visibly (module doc of `horizon`): which side of the bound
/// rounding puts it on must not decide whether it is inked twice. Here the line lies
/// 0.005 mm below a line for 10 mm, then rises 5 mm into the open: only the rise is drawn.
#[test]
fn a_tie_along_a_line_is_not_drawn_where_the_line_then_rises() {
    let p = |x: f64, y: f64| DVec2::new(x, y);
    let mut h = Horizon::new(TOL);
    h.process(&[p(0.0, 0.0), p(10.0, 0.0)], None);
    let line = [p(0.0, 0.005), p(10.0, 0.005), p(12.0, 5.0)];
    let pieces = h.process(&line, None);
    let rise = length(&line[1..]);
    let drawn: f64 = pieces.iter().map(|q| length(q)).sum();
    assert!(
        (drawn - rise).abs() < 1e-9,
        "only the rise ({rise} mm) is drawn, got {drawn} mm in {pieces:?}"
    );
}

/// The same rule where the line comes from the open: the part in the open is drawn, the
/// parallel stretch along the other line is not; a line that leaves the bound at a slope
/// beyond `TIE_SLOPE` is a crossing and is drawn whole.
#[test]
fn a_tie_is_cut_from_a_piece_but_a_crossing_is_not() {
    let p = |x: f64, y: f64| DVec2::new(x, y);
    let mut h = Horizon::new(TOL);
    h.process(&[p(0.0, 0.0), p(10.0, 0.0)], None);
    let pieces = h.clone().process(&[p(-5.0, -0.005), p(10.0, -0.005)], None);
    let drawn: f64 = pieces.iter().map(|q| length(q)).sum();
    assert!(
        (drawn - 5.0).abs() < 1e-9,
        "the 5 mm in the open, got {drawn} in {pieces:?}"
    );
    let line = [p(-5.0, -0.005), p(10.0, -0.0051)];
    let pieces = h.process(&line, None);
    let drawn: f64 = pieces.iter().map(|q| length(q)).sum();
    assert!(
        (drawn - length(&line)).abs() < 1e-9,
        "slope 7e-6 against 0: not parallel, drawn whole, got {drawn} in {pieces:?}"
    );
}
