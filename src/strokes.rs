//! Strokes: what a plotter inks, in the order that is quickest to ink.
//!
//! From the visible (and, on request, hidden) runs of the drawing this stage makes the
//! pen strokes: hidden runs become real dashes or dots (plotters ignore
//! `stroke-dasharray`), runs that meet end to end become one stroke, points that move
//! the drawing by less than the output resolution are dropped (the ends of every run —
//! the exact visibility boundaries — are kept), strokes shorter than the resolution and
//! repeated strokes are left out, and the strokes of each pen are ordered and turned to
//! cut pen-up travel: greedy nearest end, then a bounded 2-opt pass. Everything is
//! deterministic: the same drawing gives the same plan.

use std::borrow::Cow;
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use glam::DVec2;

use crate::drawing::{Family, Path};
use crate::horizon::Kind;

/// Default output resolution of SVG, millimetres: points that move the drawing by less are
/// dropped.
pub const SVG_RESOLUTION_MM: f64 = 0.01;

/// Default dash pattern for `--hidden dashed`: millimetres on, millimetres off.
pub const DEFAULT_DASH: (f64, f64) = (1.0, 1.0);

/// Pattern for `--hidden dotted`: short pen-down dots, millimetres on and off.
pub const DOT: (f64, f64) = (0.1, 0.7);

/// How many neighbours in the order the 2-opt pass tries for each stroke; it makes a
/// fixed number of passes, so its cost is bounded and its result deterministic.
pub const TWO_OPT_WINDOW: usize = 24;

/// Passes of the 2-opt improvement.
pub const TWO_OPT_PASSES: usize = 4;

/// A fast hasher for the integer keys of this module (quantised points): the maps here
/// are only looked up, never iterated, so their hashing decides nothing but speed, and
/// keys come from our own drawing, not from an adversary. (Multiply-rotate, as in
/// rustc's FxHasher.)
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct FastHasher(u64);

impl Hasher for FastHasher {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }

    fn write_u64(&mut self, v: u64) {
        const K: u64 = 0xf135_7aea_2e62_a9c5;
        self.0 = (self.0 ^ v).wrapping_mul(K).rotate_left(26);
    }

    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64);
    }

    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

type FastBuild = BuildHasherDefault<FastHasher>;

/// What becomes of hidden parts of lines.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hidden {
    /// Left out.
    Omit,
    /// Dashed, on a pen of their own.
    Dashed,
    /// Dotted, on a pen of their own.
    Dotted,
    /// Whole, on a pen of their own.
    Pen,
}

/// What becomes of parts seen below the silhouette (the underside of the surface).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Underside {
    /// Drawn with the visible lines.
    Same,
    /// On a pen of their own.
    Pen,
    /// Left out.
    Omit,
}

/// How the drawing is turned into strokes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style {
    /// Hidden parts.
    pub hidden: Hidden,
    /// The underside.
    pub underside: Underside,
    /// Dash pattern (on, off), millimetres, for [`Hidden::Dashed`].
    pub dash: (f64, f64),
    /// Output resolution, millimetres.
    pub resolution: f64,
}

impl Default for Style {
    fn default() -> Self {
        Style {
            hidden: Hidden::Omit,
            underside: Underside::Same,
            dash: DEFAULT_DASH,
            resolution: SVG_RESOLUTION_MM,
        }
    }
}

/// One pen-down stroke.
#[derive(Debug, Clone, PartialEq)]
pub struct Stroke {
    /// The pen (layer) number, from 1.
    pub pen: u32,
    /// Page points, millimetres.
    pub points: Vec<DVec2>,
}

/// The strokes in plotting order, pen by pen, with what plotting them costs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Plan {
    /// The strokes, grouped by pen in increasing pen number.
    pub strokes: Vec<Stroke>,
    /// Length inked, millimetres.
    pub inked: f64,
    /// Pen-up travel from `start` through all strokes, millimetres.
    pub travel: f64,
    /// Pen lifts (one per stroke).
    pub lifts: usize,
}

impl Plan {
    /// The runs as they are, each a stroke of pen 1, unordered and unsimplified.
    pub fn verbatim(paths: &[Path]) -> Plan {
        let strokes: Vec<Stroke> = paths
            .iter()
            .filter(|p| p.points.len() >= 2)
            .map(|p| Stroke {
                pen: 1,
                points: p.points.clone(),
            })
            .collect();
        Plan {
            inked: strokes.iter().map(|s| length(&s.points)).sum(),
            lifts: strokes.len(),
            travel: 0.0,
            strokes,
        }
    }

    /// The pens used, in order.
    pub fn pens(&self) -> Vec<u32> {
        let mut pens: Vec<u32> = self.strokes.iter().map(|s| s.pen).collect();
        pens.dedup();
        pens
    }
}

/// The pen numbers of the three kinds of run under `style` (`None`: left out).
pub fn pens(style: &Style) -> [Option<u32>; 3] {
    let visible = Some(1);
    let mut next = 2;
    let underside = match style.underside {
        Underside::Same => Some(1),
        Underside::Omit => None,
        Underside::Pen => {
            next += 1;
            Some(2)
        }
    };
    let hidden = match style.hidden {
        Hidden::Omit => None,
        _ => Some(next),
    };
    [visible, underside, hidden]
}

/// Makes the plan for `paths` (the drawing's runs) under `style`, starting with the pen
/// at `start`.
pub fn plan(paths: &[Path], style: &Style, start: DVec2) -> Plan {
    let [pv, pu, ph] = pens(style);
    let res = style.resolution;
    // The runs of the drawing are only read: a run that is not cut into dashes nor
    // joined to another is borrowed all the way to simplification, which makes the
    // stroke's own points, so the drawing's points are never copied as a whole.
    let mut runs: Vec<(u32, Cow<'_, [DVec2]>)> = Vec::new();
    // Dash phase carried along each curve across its hidden pieces.
    let mut phase: HashMap<(Family, u64), f64> = HashMap::new();
    for p in paths {
        let pen = match p.kind {
            Kind::Visible => pv,
            Kind::Underside => pu,
            Kind::Hidden => ph,
        };
        let Some(pen) = pen else { continue };
        let pattern = match (p.kind, style.hidden) {
            (Kind::Hidden, Hidden::Dashed) => Some(style.dash),
            (Kind::Hidden, Hidden::Dotted) => Some(DOT),
            _ => None,
        };
        match pattern {
            Some(pat) => {
                let ph = phase.entry((p.family, p.at.to_bits())).or_insert(0.0);
                for d in dashes(&p.points, pat, ph) {
                    runs.push((pen, Cow::Owned(d)));
                }
            }
            None => runs.push((pen, Cow::Borrowed(&p.points))),
        }
    }
    let mut out = Plan::default();
    let mut at = start;
    let mut pen_list: Vec<u32> = runs.iter().map(|r| r.0).collect();
    pen_list.sort_unstable();
    pen_list.dedup();
    for pen in pen_list {
        // Each run is of one pen: move it out rather than copy it.
        let mut of_pen: Vec<Cow<'_, [DVec2]>> = runs
            .iter_mut()
            .filter(|r| r.0 == pen)
            .map(|r| std::mem::take(&mut r.1))
            .collect();
        // Repeats go first, so that a run and its double are not joined into one stroke
        // that goes there and back.
        dedupe(&mut of_pen, res);
        let joined = join(of_pen);
        // Each stroke is simplified on its own: in parallel, the same whatever the threads.
        let mut strokes: Vec<Vec<DVec2>> = {
            use rayon::prelude::*;
            joined.par_iter().map(|s| simplify(s, res)).collect()
        };
        drop(joined);
        strokes.retain(|s| length(s) >= res);
        let ordered = order(strokes, at);
        for s in ordered {
            out.travel += at.distance(s[0]);
            out.inked += length(&s);
            at = s[s.len() - 1];
            out.strokes.push(Stroke { pen, points: s });
        }
    }
    out.lifts = out.strokes.len();
    out
}

/// Length of a polyline.
pub fn length(points: &[DVec2]) -> f64 {
    points.windows(2).map(|w| w[0].distance(w[1])).sum()
}

/// Cuts a polyline into pen-down dashes of pattern (on, off), starting `phase` mm into
/// the pattern and leaving `phase` where the line ends, so the pattern continues on the
/// next piece of the same curve.
pub fn dashes(points: &[DVec2], (on, off): (f64, f64), phase: &mut f64) -> Vec<Vec<DVec2>> {
    let period = on + off;
    let mut out = Vec::new();
    if period.is_nan() || period <= 0.0 || points.len() < 2 {
        return out;
    }
    let mut cur: Vec<DVec2> = Vec::new();
    let mut t = phase.rem_euclid(period); // position within the pattern
    if t < on {
        cur.push(points[0]);
    }
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = a.distance(b);
        let mut s = 0.0; // distance along this segment
        while s < len {
            let (in_on, edge) = if t < on { (true, on) } else { (false, period) };
            let step = (edge - t).min(len - s);
            s += step;
            t += step;
            let p = a.lerp(b, (s / len).min(1.0));
            if in_on {
                cur.push(p);
            }
            if t >= edge - 1e-12 {
                if in_on {
                    if cur.len() >= 2 {
                        out.push(std::mem::take(&mut cur));
                    } else {
                        cur.clear();
                    }
                } else {
                    cur.clear();
                    cur.push(p);
                }
                if t >= period - 1e-12 {
                    t = 0.0;
                }
            }
        }
    }
    if cur.len() >= 2 {
        out.push(cur);
    }
    *phase = t;
    out
}

/// Joins polylines that meet end to end (within 1 nm) into longer ones; a line joined to
/// none is passed on as it came (borrowed or not).
fn join<'a>(mut lines: Vec<Cow<'a, [DVec2]>>) -> Vec<Cow<'a, [DVec2]>> {
    const Q: f64 = 1e6; // 1 nm cells
    let key = |p: DVec2| ((p.x * Q).round() as i64, (p.y * Q).round() as i64);
    let mut ends: HashMap<(i64, i64), Vec<(usize, bool)>, FastBuild> = HashMap::default();
    ends.reserve(2 * lines.len());
    for (i, l) in lines.iter().enumerate() {
        ends.entry(key(l[0])).or_default().push((i, false));
        ends.entry(key(l[l.len() - 1])).or_default().push((i, true));
    }
    let mut used = vec![false; lines.len()];
    let mut take = |p: DVec2, used: &mut Vec<bool>| -> Option<(usize, bool)> {
        let list = ends.get_mut(&key(p))?;
        while let Some((i, at_end)) = list.pop() {
            if !used[i] {
                used[i] = true;
                return Some((i, at_end));
            }
        }
        None
    };
    // The far end of line `j` when it is met at its end (`at_end`) or at its start.
    let far = |l: &[DVec2], at_end: bool| if at_end { l[0] } else { l[l.len() - 1] };
    let mut out = Vec::new();
    let (mut forward, mut backward) = (Vec::new(), Vec::new());
    for i in 0..lines.len() {
        if used[i] {
            continue;
        }
        used[i] = true;
        // A line is read no more once it is used: it can be moved.
        let first = std::mem::take(&mut lines[i]);
        // Forward from the end, then backward from the start: first the lines are found
        // (in the order, and so with the choices, of a chain grown one line at a time),
        // then the chain is assembled once, rather than copied at every line put in
        // front of it.
        forward.clear();
        backward.clear();
        let mut end = first[first.len() - 1];
        while let Some((j, at_end)) = take(end, &mut used) {
            forward.push((j, at_end));
            end = far(&lines[j], at_end);
        }
        let mut start = first[0];
        while let Some((j, at_end)) = take(start, &mut used) {
            backward.push((j, at_end));
            start = far(&lines[j], at_end);
        }
        if forward.is_empty() && backward.is_empty() {
            out.push(first);
            continue;
        }
        let pieces = forward.iter().chain(&backward);
        let len = first.len() + pieces.map(|&(j, _)| lines[j].len() - 1).sum::<usize>();
        let mut chain: Vec<DVec2> = Vec::with_capacity(len);
        // The last line found in front comes first; each piece leaves out the point it
        // shares with what follows it.
        for &(j, at_end) in backward.iter().rev() {
            let l = &lines[j];
            if at_end {
                chain.extend_from_slice(&l[..l.len() - 1]);
            } else {
                chain.extend(l[1..].iter().rev());
            }
        }
        chain.extend_from_slice(&first);
        for &(j, at_end) in &forward {
            let l = &lines[j];
            if at_end {
                chain.extend(l.iter().rev().skip(1));
            } else {
                chain.extend_from_slice(&l[1..]);
            }
        }
        out.push(Cow::Owned(chain));
    }
    out
}

/// Douglas–Peucker: drops points that move the polyline by less than `tol`; keeps both
/// ends.
pub fn simplify(points: &[DVec2], tol: f64) -> Vec<DVec2> {
    let n = points.len();
    if n <= 2 {
        return points.to_vec();
    }
    let mut keep = vec![false; n];
    keep[0] = true;
    keep[n - 1] = true;
    let mut kept = 2;
    let mut stack = vec![(0usize, n - 1)];
    // Squared distances of the points of the current span, reused from span to span.
    let mut squares = vec![0.0; n];
    while let Some((a, b)) = stack.pop() {
        let (pa, pb) = (points[a], points[b]);
        // The distance of `grid::distance_to_segment`, computed the same way up to its
        // final square root, in a loop without branches the compiler can vectorise.
        let d = pb - pa;
        let len2 = d.length_squared();
        let span = &points[a + 1..b];
        let sq = &mut squares[..span.len()];
        if len2 > 0.0 {
            for (s, &p) in sq.iter_mut().zip(span) {
                let t = ((p - pa).dot(d) / len2).clamp(0.0, 1.0);
                *s = (p - (pa + d * t)).length_squared();
            }
        } else {
            for (s, &p) in sq.iter_mut().zip(span) {
                *s = (p - pa).length_squared();
            }
        }
        // No point off the segment: the worst stays at zero (and at index 0, as in a
        // scan from a worst of (0, 0)).
        let (worst, worst_k) = farthest(sq).map_or((0.0, 0), |(w, k)| (w, a + 1 + k));
        if worst > tol {
            keep[worst_k] = true;
            kept += 1;
            stack.push((a, worst_k));
            stack.push((worst_k, b));
        }
    }
    let mut out = Vec::with_capacity(kept);
    out.extend(points.iter().zip(keep).filter_map(|(p, k)| k.then_some(*p)));
    out
}

/// The largest of the square roots of `squares` and the first index where it is reached
/// (`None` if none is positive): what a scan for the first strict maximum of the
/// roots finds, without a root per element. The root is monotone, so the largest root
/// is the root of the largest square (found with independent running maxima the
/// processor overlaps); the first index where it is reached is looked for only when it
/// matters, among the squares close to the largest (a square whose root ties with it is
/// within a few ulps of it).
fn farthest(squares: &[f64]) -> Option<(f64, usize)> {
    let max = |m: f64, s: f64| if s > m { s } else { m };
    let mut lanes = [0.0f64; 4];
    let mut chunks = squares.chunks_exact(4);
    for c in &mut chunks {
        for (m, &s) in lanes.iter_mut().zip(c) {
            *m = max(*m, s);
        }
    }
    let top = chunks
        .remainder()
        .iter()
        .fold(lanes.into_iter().fold(0.0, max), |m, &s| max(m, s));
    if top <= 0.0 {
        return None;
    }
    let root = top.sqrt();
    let near = top * (1.0 - 1e-12);
    // `top` itself is found if nothing before it ties.
    let k = squares
        .iter()
        .position(|&s| s >= near && s.sqrt() == root)?;
    Some((root, k))
}

/// What every repeat of a stroke shares with it: its number of points and its two ends
/// (quantised, the smaller first).
type Signature = (usize, (i64, i64), (i64, i64));

/// Leaves out strokes that repeat another, point for point at the resolution, in either
/// direction.
fn dedupe(strokes: &mut Vec<Cow<'_, [DVec2]>>, res: f64) {
    let q = |p: &DVec2| ((p.x / res).round() as i64, (p.y / res).round() as i64);
    // Equal at the resolution, in this direction or the other.
    let same = |a: &[DVec2], b: &[DVec2]| {
        a.len() == b.len()
            && (a.iter().zip(b).all(|(u, v)| q(u) == q(v))
                || a.iter().zip(b.iter().rev()).all(|(u, v)| q(u) == q(v)))
    };
    // A repeat has the same number of points and the same two ends, in some order: only
    // strokes that agree in these are compared point for point, so a stroke unlike all
    // others costs two quantised points, not all of its own. The kept strokes with each
    // such signature, in order.
    let mut kept: HashMap<Signature, Vec<usize>, FastBuild> = HashMap::default();
    kept.reserve(strokes.len());
    let mut keep = vec![true; strokes.len()];
    for (i, s) in strokes.iter().enumerate() {
        let signature = match (s.first(), s.last()) {
            (Some(f), Some(l)) => {
                let (f, l) = (q(f), q(l));
                (s.len(), f.min(l), f.max(l))
            }
            _ => (0, (0, 0), (0, 0)),
        };
        let others = kept.entry(signature).or_default();
        if others.iter().any(|&j| same(s, &strokes[j])) {
            keep[i] = false;
        } else {
            others.push(i);
        }
    }
    let mut keep = keep.into_iter();
    strokes.retain(|_| keep.next().expect("one flag per stroke"));
}

/// Orders strokes (and turns them) to cut pen-up travel from `start`: nearest end first,
/// then 2-opt over a window.
fn order(strokes: Vec<Vec<DVec2>>, start: DVec2) -> Vec<Vec<DVec2>> {
    let n = strokes.len();
    if n == 0 {
        return strokes;
    }
    // Both searches read only the strokes' ends: one array of them, rather than a trip to
    // each stroke's own heap block at every look (13,000 strokes at spiky 600²).
    let ends: Vec<[DVec2; 2]> = strokes.iter().map(|s| [s[0], s[s.len() - 1]]).collect();
    let mut seq = greedy(&ends, start);
    two_opt(&ends, &mut seq, start);
    in_order(strokes, seq)
}

/// `strokes` in the order `seq` gives, as (stroke, reversed), each stroke in it once.
fn in_order(mut strokes: Vec<Vec<DVec2>>, seq: Vec<(usize, bool)>) -> Vec<Vec<DVec2>> {
    // Each stroke comes once in `seq`: move it.
    seq.into_iter()
        .map(|(i, rev)| {
            let mut s = std::mem::take(&mut strokes[i]);
            if rev {
                s.reverse();
            }
            s
        })
        .collect()
}

/// The greedy order of strokes with ends `ends` from `start`: each time the unused end
/// nearest to where the pen is, ties to the lowest (stroke, end); as (stroke, reversed).
fn greedy(ends: &[[DVec2; 2]], start: DVec2) -> Vec<(usize, bool)> {
    let n = ends.len();
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for e in ends {
        for &p in e {
            lo = lo.min(p);
            hi = hi.max(p);
        }
    }
    let cells = ((2 * n) as f64).sqrt().ceil().max(1.0) as usize;
    let size = ((hi - lo) / cells as f64).max(DVec2::splat(1e-9));
    let cell = |p: DVec2| {
        let c = ((p - lo) / size).floor();
        (
            (c.x.max(0.0) as usize).min(cells - 1),
            (c.y.max(0.0) as usize).min(cells - 1),
        )
    };
    // A bucket grid of the unused ends, each with its point; a used stroke's two ends
    // leave their buckets, so that a search never reads them again. The nearest end is
    // the least (distance, stroke, end), whatever the order within a bucket.
    let mut grid: Vec<Vec<(DVec2, u32, bool)>> = vec![Vec::new(); cells * cells];
    let index = |i: usize| u32::try_from(i).expect("fewer than 2^32 strokes");
    for (i, e) in ends.iter().enumerate() {
        for (end, p) in [(false, e[0]), (true, e[1])] {
            let (cx, cy) = cell(p);
            grid[cy * cells + cx].push((p, index(i), end));
        }
    }
    let mut seq: Vec<(usize, bool)> = Vec::with_capacity(n); // (stroke, reversed)
    let mut at = start;
    for _ in 0..n {
        let (cx, cy) = cell(at);
        let mut best: Option<(f64, u32, bool)> = None;
        let mut ring = 0usize;
        loop {
            let r = ring as isize;
            let mut search = |dx: isize, dy: isize| {
                let (x, y) = (cx as isize + dx, cy as isize + dy);
                if x < 0 || y < 0 || x >= cells as isize || y >= cells as isize {
                    return;
                }
                for &(p, i, end) in &grid[y as usize * cells + x as usize] {
                    let d = at.distance_squared(p);
                    if best.is_none_or(|b| d < b.0 || (d == b.0 && (i, end) < (b.1, b.2))) {
                        best = Some((d, i, end));
                    }
                }
            };
            // The cells of ring `r` only (its rows, then its columns between them): a
            // search far from where strokes are left walks many empty rings.
            for dx in -r..=r {
                search(dx, -r);
                if r > 0 {
                    search(dx, r);
                }
            }
            for dy in 1 - r..r {
                search(-r, dy);
                search(r, dy);
            }
            // Everything within `ring` cells is searched; a nearer end cannot lie farther.
            let reach = ring as f64 * size.x.min(size.y);
            if let Some(b) = best {
                if b.0.sqrt() <= reach || ring >= cells {
                    break;
                }
            } else if ring >= cells {
                break;
            }
            ring += 1;
        }
        let (_, i, end) = best.expect("an unused stroke remains");
        for p in ends[i as usize] {
            let (cx, cy) = cell(p);
            let bucket = &mut grid[cy * cells + cx];
            if let Some(k) = bucket.iter().position(|e| e.1 == i) {
                bucket.swap_remove(k);
            }
        }
        seq.push((i as usize, end));
        at = ends[i as usize][usize::from(!end)];
    }
    seq
}

/// Improves the order by reversing runs of strokes (2-opt) within a window.
///
/// A reversal of `seq[a..=b]` is tried by what it changes: the pen-up moves into `a` and
/// out of `b`. The moves between consecutive strokes (`gap`) and into `a` are kept as
/// they are measured and updated after a reversal, so each try measures only the two
/// moves it would make. Distances are symmetric to the bit, so a kept move is the number
/// measuring it again would give, and the order is the one that measuring every move at
/// every try gives.
fn two_opt(ends: &[[DVec2; 2]], seq: &mut [(usize, bool)], start: DVec2) {
    let first = |&(i, rev): &(usize, bool)| ends[i][usize::from(rev)];
    let last = |&(i, rev): &(usize, bool)| ends[i][usize::from(!rev)];
    let n = seq.len();
    // gap[k]: the move from the end of seq[k] to the start of seq[k + 1].
    let mut gap: Vec<f64> = seq
        .windows(2)
        .map(|w| last(&w[0]).distance(first(&w[1])))
        .collect();
    for _ in 0..TWO_OPT_PASSES {
        let mut improved = false;
        for a in 0..n {
            let before = if a == 0 { start } else { last(&seq[a - 1]) };
            let mut into_a = before.distance(first(&seq[a]));
            for b in a + 1..n.min(a + TWO_OPT_WINDOW) {
                let old = into_a + if b + 1 < n { gap[b] } else { 0.0 };
                // A try whose move into b alone is longer than the two moves it would
                // replace cannot win. Most tries are such, and the square tells them,
                // with room for the roots' rounding.
                let into_b2 = (before - last(&seq[b])).length_squared();
                if into_b2 > old * old * (1.0 + 1e-12) {
                    continue;
                }
                let into_b = into_b2.sqrt();
                let out_b = if b + 1 < n {
                    first(&seq[a]).distance(first(&seq[b + 1]))
                } else {
                    0.0
                };
                if into_b + out_b + 1e-9 < old {
                    seq[a..=b].reverse();
                    for s in &mut seq[a..=b] {
                        s.1 = !s.1;
                    }
                    // The moves within the run are those of before, in reverse order.
                    gap[a..b].reverse();
                    if b + 1 < n {
                        gap[b] = out_b;
                    }
                    if a > 0 {
                        gap[a - 1] = into_b;
                    }
                    into_a = into_b;
                    improved = true;
                }
            }
        }
        if !improved {
            break;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts(v: &[(f64, f64)]) -> Vec<DVec2> {
        v.iter().map(|&(x, y)| DVec2::new(x, y)).collect()
    }

    fn path(kind: Kind, v: &[(f64, f64)]) -> Path {
        Path {
            family: Family::X,
            at: 0.0,
            kind,
            points: pts(v),
        }
    }

    #[test]
    fn pieces_that_meet_become_one_stroke() {
        let paths = vec![
            path(Kind::Visible, &[(0.0, 0.0), (1.0, 0.0)]),
            path(Kind::Visible, &[(2.0, 0.0), (1.0, 0.0)]),
            path(Kind::Visible, &[(2.0, 0.0), (2.0, 1.0)]),
        ];
        let p = plan(&paths, &Style::default(), DVec2::ZERO);
        assert_eq!(p.strokes.len(), 1);
        assert_eq!(p.lifts, 1);
        assert!((p.inked - 3.0).abs() < 1e-12);
        // Straight runs collapse to their ends and corners.
        assert_eq!(p.strokes[0].points.len(), 3);
    }

    #[test]
    fn simplify_keeps_ends_and_drops_what_moves_less_than_the_resolution() {
        let line = pts(&[(0.0, 0.0), (1.0, 0.004), (2.0, 0.0), (3.0, 1.0)]);
        let s = simplify(&line, 0.01);
        assert_eq!(s, pts(&[(0.0, 0.0), (2.0, 0.0), (3.0, 1.0)]));
        assert_eq!(simplify(&line, 0.001).len(), 4);
    }

    #[test]
    fn ordering_cuts_travel_and_turns_strokes() {
        // Strokes along a row, shuffled and some reversed.
        let mut paths = Vec::new();
        for k in [3, 0, 4, 1, 2] {
            let x = k as f64 * 10.0;
            let seg = if k % 2 == 0 {
                [(x, 0.0), (x + 5.0, 0.0)]
            } else {
                [(x + 5.0, 0.0), (x, 0.0)]
            };
            paths.push(path(Kind::Visible, &seg));
        }
        let p = plan(&paths, &Style::default(), DVec2::ZERO);
        assert_eq!(p.strokes.len(), 5);
        assert!((p.travel - 20.0).abs() < 1e-9, "travel {}", p.travel);
        for w in p.strokes.windows(2) {
            assert!(w[0].points[1].x <= w[1].points[0].x);
        }
    }

    #[test]
    fn dashes_are_real_pieces_and_the_pattern_continues() {
        let mut phase = 0.0;
        let d = dashes(&pts(&[(0.0, 0.0), (3.5, 0.0)]), (1.0, 1.0), &mut phase);
        let lens: Vec<f64> = d.iter().map(|s| length(s)).collect();
        assert_eq!(lens.len(), 2);
        assert!((lens[0] - 1.0).abs() < 1e-12 && (lens[1] - 1.0).abs() < 1e-12);
        assert!((phase - 1.5).abs() < 1e-12);
        // The next piece of the same curve starts half-way through a gap.
        let d2 = dashes(&pts(&[(10.0, 0.0), (12.0, 0.0)]), (1.0, 1.0), &mut phase);
        assert_eq!(d2.len(), 1);
        assert!((d2[0][0].x - 10.5).abs() < 1e-12 && (d2[0][1].x - 11.5).abs() < 1e-12);
    }

    #[test]
    fn hidden_and_underside_go_to_their_pens_or_away() {
        let paths = vec![
            path(Kind::Visible, &[(0.0, 0.0), (10.0, 0.0)]),
            path(Kind::Underside, &[(0.0, 5.0), (10.0, 5.0)]),
            path(Kind::Hidden, &[(0.0, 9.0), (10.0, 9.0)]),
        ];
        let omit = plan(&paths, &Style::default(), DVec2::ZERO);
        assert_eq!(omit.pens(), vec![1]);
        assert_eq!(omit.strokes.len(), 2);
        let style = Style {
            hidden: Hidden::Dashed,
            underside: Underside::Pen,
            ..Style::default()
        };
        let p = plan(&paths, &style, DVec2::ZERO);
        assert_eq!(p.pens(), vec![1, 2, 3]);
        let dashes = p.strokes.iter().filter(|s| s.pen == 3).count();
        assert_eq!(dashes, 5);
        let style = Style {
            underside: Underside::Omit,
            ..Style::default()
        };
        assert_eq!(plan(&paths, &style, DVec2::ZERO).strokes.len(), 1);
    }

    #[test]
    fn repeated_and_tiny_strokes_are_left_out() {
        let paths = vec![
            path(Kind::Visible, &[(0.0, 0.0), (10.0, 0.0)]),
            path(Kind::Visible, &[(10.0, 5.0), (0.0, 5.0)]),
            path(Kind::Visible, &[(0.0, 5.0), (10.0, 5.0)]),
            path(Kind::Visible, &[(50.0, 50.0), (50.004, 50.0)]),
        ];
        let p = plan(&paths, &Style::default(), DVec2::ZERO);
        assert_eq!(p.strokes.len(), 2, "{:?}", p.strokes);
    }

    /// Douglas–Peucker as it was first written here: a root per point, the first strict
    /// maximum wins. The fast `simplify` must keep exactly the same points.
    fn simplify_reference(points: &[DVec2], tol: f64) -> Vec<DVec2> {
        let n = points.len();
        if n <= 2 {
            return points.to_vec();
        }
        let mut keep = vec![false; n];
        keep[0] = true;
        keep[n - 1] = true;
        let mut stack = vec![(0usize, n - 1)];
        while let Some((a, b)) = stack.pop() {
            let (pa, pb) = (points[a], points[b]);
            let mut worst = (0.0, 0usize);
            for (k, &p) in points.iter().enumerate().take(b).skip(a + 1) {
                let d = crate::grid::distance_to_segment(p, pa, pb);
                if d > worst.0 {
                    worst = (d, k);
                }
            }
            if worst.0 > tol {
                keep[worst.1] = true;
                stack.push((a, worst.1));
                stack.push((worst.1, b));
            }
        }
        points
            .iter()
            .zip(keep)
            .filter_map(|(p, k)| k.then_some(*p))
            .collect()
    }

    /// Joining as it was first written here, a chain grown one line at a time.
    fn join_reference(mut lines: Vec<Vec<DVec2>>) -> Vec<Vec<DVec2>> {
        const Q: f64 = 1e6;
        let key = |p: DVec2| ((p.x * Q).round() as i64, (p.y * Q).round() as i64);
        let mut ends: HashMap<(i64, i64), Vec<(usize, bool)>> = HashMap::new();
        for (i, l) in lines.iter().enumerate() {
            ends.entry(key(l[0])).or_default().push((i, false));
            ends.entry(key(l[l.len() - 1])).or_default().push((i, true));
        }
        let mut used = vec![false; lines.len()];
        let mut take = |p: DVec2, used: &mut Vec<bool>| -> Option<(usize, bool)> {
            let list = ends.get_mut(&key(p))?;
            while let Some((i, at_end)) = list.pop() {
                if !used[i] {
                    used[i] = true;
                    return Some((i, at_end));
                }
            }
            None
        };
        let mut out = Vec::new();
        for i in 0..lines.len() {
            if used[i] {
                continue;
            }
            used[i] = true;
            let mut chain: Vec<DVec2> = std::mem::take(&mut lines[i]);
            while let Some((j, at_end)) = take(chain[chain.len() - 1], &mut used) {
                let l = &lines[j];
                if at_end {
                    chain.extend(l.iter().rev().skip(1));
                } else {
                    chain.extend(l.iter().skip(1));
                }
            }
            while let Some((j, at_end)) = take(chain[0], &mut used) {
                let l = &lines[j];
                let mut head: Vec<DVec2> = if at_end {
                    l[..l.len() - 1].to_vec()
                } else {
                    l[1..].iter().rev().copied().collect()
                };
                head.extend_from_slice(&chain);
                chain = head;
            }
            out.push(chain);
        }
        out
    }

    #[test]
    fn simplify_picks_the_first_of_tied_farthest_points() {
        // Points 1 and 3 lie equally far from the chord; the first is kept, and then
        // point 3 is decided against the new segment.
        let line = pts(&[(0.0, 0.0), (1.0, 1.0), (2.0, 0.0), (3.0, 1.0), (4.0, 0.0)]);
        assert_eq!(simplify(&line, 0.5), simplify_reference(&line, 0.5));
        assert_eq!(simplify(&line, 0.5)[1], DVec2::new(1.0, 1.0));
        // Points on the chord are all at distance zero: none is kept, even with no
        // tolerance.
        let straight = pts(&[(0.0, 0.0), (1.0, 1.0), (2.0, 2.0)]);
        assert_eq!(simplify(&straight, 0.0), pts(&[(0.0, 0.0), (2.0, 2.0)]));
        // A run that doubles back onto its start: distances from that point.
        let back = pts(&[(1.0, 1.0), (2.0, 2.0), (1.0, 1.0)]);
        assert_eq!(simplify(&back, 0.01), back);
        assert_eq!(farthest(&[0.0, 0.0]), None);
        assert_eq!(farthest(&[1.0, 4.0, 4.0, 2.0]), Some((2.0, 1)));
    }

    #[test]
    fn joins_in_both_directions_as_one_chain() {
        // Met at the end and at the start, each piece either way round.
        let lines = vec![
            pts(&[(2.0, 0.0), (3.0, 0.0)]),
            pts(&[(4.0, 0.0), (3.0, 0.0)]),
            pts(&[(1.0, 0.0), (2.0, 0.0)]),
            pts(&[(1.0, 0.0), (0.0, 0.0)]),
            pts(&[(4.0, 0.0), (5.0, 0.0), (5.0, 1.0)]),
            pts(&[(9.0, 9.0), (9.0, 8.0)]),
        ];
        let borrowed: Vec<Cow<'_, [DVec2]>> = lines.iter().map(|l| Cow::from(&l[..])).collect();
        let joined = join(borrowed);
        assert_eq!(joined.len(), 2);
        let xs: Vec<(f64, f64)> = joined[0].iter().map(|p| (p.x, p.y)).collect();
        assert_eq!(
            xs,
            [
                (0.0, 0.0),
                (1.0, 0.0),
                (2.0, 0.0),
                (3.0, 0.0),
                (4.0, 0.0),
                (5.0, 0.0),
                (5.0, 1.0)
            ]
        );
        // A line joined to none is passed on without a copy.
        assert!(matches!(joined[1], Cow::Borrowed(_)));
        let joined: Vec<Vec<DVec2>> = joined.into_iter().map(Cow::into_owned).collect();
        assert_eq!(joined, join_reference(lines));
    }

    #[test]
    fn repeats_need_every_point_not_just_the_ends() {
        // Same ends and as many points, different middles: both stay. Their reversed
        // repeats go.
        let a = [(0.0, 0.0), (5.0, 1.0), (10.0, 0.0)];
        let b = [(0.0, 0.0), (5.0, -1.0), (10.0, 0.0)];
        let rev = |v: &[(f64, f64)]| v.iter().rev().copied().collect::<Vec<_>>();
        let mut strokes: Vec<Cow<'_, [DVec2]>> = [&a[..], &b[..], &rev(&a), &rev(&b), &a[..]]
            .iter()
            .map(|v| Cow::Owned(pts(v)))
            .collect();
        dedupe(&mut strokes, 0.01);
        assert_eq!(strokes.len(), 2);
        assert_eq!(strokes[0].as_ref(), pts(&a).as_slice());
        assert_eq!(strokes[1].as_ref(), pts(&b).as_slice());
        // Equal at the resolution is a repeat.
        let mut near: Vec<Cow<'_, [DVec2]>> = vec![
            Cow::Owned(pts(&a)),
            Cow::Owned(pts(&[(10.001, 0.0), (5.002, 1.0), (0.0, -0.001)])),
        ];
        dedupe(&mut near, 0.01);
        assert_eq!(near.len(), 1);
    }

    use proptest::prelude::*;

    /// Polylines on a coarse lattice (so ends meet, points repeat and distances tie)
    /// or anywhere.
    fn polylines() -> impl Strategy<Value = Vec<Vec<DVec2>>> {
        let point = prop_oneof![
            (0i32..6, 0i32..6).prop_map(|(x, y)| DVec2::new(f64::from(x), f64::from(y))),
            (0.0..10.0f64, 0.0..10.0f64).prop_map(|(x, y)| DVec2::new(x, y)),
        ];
        prop::collection::vec(prop::collection::vec(point, 2..40), 1..30)
    }

    /// The order by brute force: the nearest unused end each time, found among all of
    /// them, then 2-opt as it was made before the moves were kept (every try measures all
    /// four); the reference for `order`.
    fn order_reference(strokes: Vec<Vec<DVec2>>, start: DVec2) -> Vec<Vec<DVec2>> {
        let n = strokes.len();
        let mut used = vec![false; n];
        let mut seq: Vec<(usize, bool)> = Vec::with_capacity(n); // (stroke, reversed)
        let mut at = start;
        for _ in 0..n {
            let mut best: Option<(f64, usize, bool)> = None;
            for (i, s) in strokes.iter().enumerate().filter(|(i, _)| !used[*i]) {
                for (end, p) in [(false, s[0]), (true, s[s.len() - 1])] {
                    let d = at.distance_squared(p);
                    if best.is_none_or(|b| d < b.0 || (d == b.0 && (i, end) < (b.1, b.2))) {
                        best = Some((d, i, end));
                    }
                }
            }
            let (_, i, end) = best.expect("an unused stroke remains");
            used[i] = true;
            seq.push((i, end));
            let s = &strokes[i];
            at = if end { s[0] } else { s[s.len() - 1] };
        }
        two_opt_reference(&strokes, &mut seq, start);
        in_order(strokes, seq)
    }

    fn two_opt_reference(strokes: &[Vec<DVec2>], seq: &mut [(usize, bool)], start: DVec2) {
        let first = |&(i, rev): &(usize, bool)| {
            let s = &strokes[i];
            if rev {
                s[s.len() - 1]
            } else {
                s[0]
            }
        };
        let last = |&(i, rev): &(usize, bool)| {
            let s = &strokes[i];
            if rev {
                s[0]
            } else {
                s[s.len() - 1]
            }
        };
        let n = seq.len();
        for _ in 0..TWO_OPT_PASSES {
            let mut improved = false;
            for a in 0..n {
                let before = if a == 0 { start } else { last(&seq[a - 1]) };
                for b in a + 1..n.min(a + TWO_OPT_WINDOW) {
                    // Reversing seq[a..=b] swaps which ends meet its neighbours.
                    let old = before.distance(first(&seq[a]))
                        + if b + 1 < n {
                            last(&seq[b]).distance(first(&seq[b + 1]))
                        } else {
                            0.0
                        };
                    let new = before.distance(last(&seq[b]))
                        + if b + 1 < n {
                            first(&seq[a]).distance(first(&seq[b + 1]))
                        } else {
                            0.0
                        };
                    if new + 1e-9 < old {
                        seq[a..=b].reverse();
                        for s in &mut seq[a..=b] {
                            s.1 = !s.1;
                        }
                        improved = true;
                    }
                }
            }
            if !improved {
                break;
            }
        }
    }

    proptest! {
        // As many cases as PROPTEST_CASES asks for (256 by default), from a fixed seed.
        #![proptest_config(crate::proptest_config(ProptestConfig::default().cases))]

        #[test]
        fn simplify_matches_the_reference(
            lines in polylines(),
            tol in prop_oneof![Just(0.0), 0.0..2.0f64],
        ) {
            for l in &lines {
                prop_assert_eq!(simplify(l, tol), simplify_reference(l, tol));
            }
        }

        #[test]
        fn order_matches_the_reference(
            lines in polylines(),
            start in (0.0..10.0f64, 0.0..10.0f64),
        ) {
            let start = DVec2::new(start.0, start.1);
            prop_assert_eq!(order(lines.clone(), start), order_reference(lines, start));
        }

        #[test]
        fn join_matches_the_reference(lines in polylines()) {
            let borrowed: Vec<Cow<'_, [DVec2]>> = lines.iter().map(|l| Cow::from(&l[..])).collect();
            let joined: Vec<Vec<DVec2>> = join(borrowed).into_iter().map(Cow::into_owned).collect();
            prop_assert_eq!(joined, join_reference(lines.clone()));
        }
    }
}
