//! The brute-force model of the covered region: see the doc of `common` (tests/common/mod.rs).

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
        while e < samples.len() && open(&samples[e]) && samples[e].underside == samples[k].underside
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
pub const BUCKET: f64 = 0.5;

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
                            let aseg = segs
                                .iter()
                                .find_map(|a| a.iter().copied().find(|g| g.a.x <= s && t <= g.b.x));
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
