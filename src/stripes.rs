//! Hidden-line removal cut into vertical stripes of the page, the stripes run in parallel.
//!
//! The silhouette at a page X depends only on what was processed at that X: the engine
//! ([`crate::horizon`]) never looks sideways. So the page is cut at a few page X values
//! ([`cuts`]) into *cores*, and each stripe runs its own [`Horizon`] over every item
//! clipped to its *window*, its core widened by an overlap on both sides (the ends at a
//! window edge interpolated on the item's segment), front to back as one engine would.
//! Where an item crosses a cut, the point on the cut is made a vertex of it, computed once
//! on the item's own segment so that both stripes have the very same point. Anchors are
//! handed over whole (the engine reads an anchor only where the line is), made at the same
//! place in the order as one engine makes them, so segment identifiers keep their order
//! and ties are broken alike.
//!
//! A stripe draws only what lies in its core: an item inside the core as the engine gives
//! it, a piece that runs across a cut up to the cut vertex, where it is joined again to the
//! neighbour's part (the vertex dropped: it is no vertex of the line, and the cuts avoid
//! every vertex X, so no vertical run lies on a cut either).
//!
//! # Why the overlap
//! The engine drops a piece that never gets farther than its tolerance from the silhouette.
//! A wireframe's strip pieces start on the line in front and rise from it: cut near its
//! start, such a piece would leave a first part that does not qualify alone. In the
//! window both stripes see a piece that crosses the cut within the overlap whole, and so
//! decide as one engine. A longer piece can still be seen to qualify on one side only
//! (one side has a part ending at the cut, the other none starting there): then the side
//! that found it significant is right, and its own view of the piece beyond the cut, into
//! its overlap, is the missing part, exact as long as it ends inside that overlap. If it
//! does not, the whole stage runs again as one engine ([`Mismatch`]).
//!
//! What else differs from one engine is rounding: a segment cut at a window edge or split
//! at a cut vertex gives crossings that can differ in the last bits (page coordinates are
//! written with 3 or 6 decimals of a millimetre).
//!
//! The cuts and the overlap depend on the data only, never on the number of threads.

use std::collections::HashMap;

use glam::DVec2;
use rayon::prelude::*;

use crate::horizon::{Anchor, Horizon, Kind, PieceBuf};
use crate::scene::{drawn, Collector, Item, Items, Seen, Stats};
use crate::strokes::FastBuild;

/// Segments of engine input per stripe aimed at: a scene below twice this runs as one
/// engine (at 400² a wireframe hands the engine 319,200 segments; grid 40, 3,120).
pub const STRIPE_SEGMENTS: usize = 125_000;

/// The most stripes: enough for unequal stripes to even out over the threads, few
/// enough that the overlaps and the cut lines (a wireframe's primary lines cross every
/// cut) stay a small part of the work.
pub const MAX_STRIPES: usize = 4;

/// Items processed by every stripe before their pieces are joined into paths: the
/// pieces of a chunk are held once as they come from the engine, so a smaller chunk holds
/// less at a time (at 1000² the drawn pieces are about 40 MB in all, 8 chunks), and a
/// larger one makes the stripes wait for each other less often.
pub const CHUNK_ITEMS: usize = 1 << 16;

/// The overlap on each side of a core, in multiples of the median X extent of the items
/// (a wireframe's strip piece): a piece of up to twice that which crosses a cut lies in
/// both windows whole.
pub const OVERLAP_ITEMS: f64 = 2.0;

/// The least overlap on each side of a core, page mm: where a line passes behind a fold
/// of the surface it meets the silhouette tangentially, so its last stretch within the
/// tolerance of it is long (measured at 1000², `sin(x)*cos(z)`, view 30,30: up to about
/// 1–2 mm); a stripe sees such a piece whole if it ends within the overlap.
pub const OVERLAP_MM: f64 = 2.0;

/// The largest overlap, as a share of the narrowest core: the window of a core must not
/// reach past its neighbours' cores.
pub const MAX_OVERLAP_SHARE: f64 = 0.25;

/// Histogram bins over the page width, to place the cuts.
const BINS: usize = 4096;

/// Every how many-th point (and item) places the cuts and sizes the overlap.
const SAMPLE_STEP: usize = 16;

/// How many stripes for `segments` segments of engine input: 1 (no cut) below
/// 2·[`STRIPE_SEGMENTS`].
pub fn stripe_count(segments: usize) -> usize {
    (segments / STRIPE_SEGMENTS).clamp(1, MAX_STRIPES)
}

/// How the stripes lie: the cuts between the cores and the overlap of the windows.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// Page X of the cuts, increasing, none equal to the X of any point.
    pub cuts: Vec<f64>,
    /// How far, page mm, each window reaches beyond its core.
    pub overlap: f64,
}

/// The layout for `items` in `stripes` stripes: cuts that split the finite points into
/// about equal counts, moved off any point's X (so no vertex, and no vertical run, lies on
/// a cut). `None` for one stripe, or when the points do not spread over page X.
pub fn layout(items: &Items, stripes: usize) -> Option<Layout> {
    if stripes < 2 {
        return None;
    }
    let pts = items.points();
    // Where the cuts go decides only how evenly the work is shared, not the drawing:
    // every SAMPLE_STEP-th point is enough to place them.
    let sample = || {
        pts.par_iter()
            .step_by(SAMPLE_STEP)
            .filter(|p| p.is_finite())
    };
    let (lo, hi) = sample()
        .fold(
            || (f64::INFINITY, f64::NEG_INFINITY),
            |(lo, hi), p| (lo.min(p.x), hi.max(p.x)),
        )
        .reduce(
            || (f64::INFINITY, f64::NEG_INFINITY),
            |a, b| (a.0.min(b.0), a.1.max(b.1)),
        );
    // Finite points only: no NaN here.
    if lo >= hi {
        return None;
    }
    let width = (hi - lo) / BINS as f64;
    let bin = |x: f64| (((x - lo) / width) as usize).min(BINS - 1);
    // Integer counts: the sum is the same in any order, so with any threads.
    let hist = sample()
        .fold(
            || vec![0u64; BINS],
            |mut h, p| {
                h[bin(p.x)] += 1;
                h
            },
        )
        .reduce(
            || vec![0u64; BINS],
            |mut a, b| {
                a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
                a
            },
        );
    let total: u64 = hist.iter().sum();
    let k = stripes as u64;
    let mut cuts: Vec<f64> = Vec::with_capacity(stripes - 1);
    let (mut acc, mut next) = (0u64, 1u64);
    for (b, &n) in hist.iter().enumerate() {
        acc += n;
        while next < k && acc * k >= next * total {
            cuts.push(lo + (b + 1) as f64 * width);
            next += 1;
        }
    }
    cuts.retain(|&c| c > lo && c < hi);
    cuts.dedup();
    // No point may lie on a cut (all points, this time): a bin edge that is some point's
    // X moves up by an ulp, rarely.
    while pts.par_iter().any(|p| cuts.contains(&p.x)) {
        for c in cuts.iter_mut() {
            if pts.par_iter().any(|p| p.x == *c) {
                *c = c.next_up();
            }
        }
        cuts.dedup();
    }
    if cuts.is_empty() {
        return None;
    }
    // The median X extent of (every SAMPLE_STEP-th of) the items.
    let mut extents: Vec<f64> = (0..items.len())
        .step_by(SAMPLE_STEP)
        .filter_map(|i| {
            let (a, b) = x_range(items.points_of(i))?;
            Some(b - a)
        })
        .collect();
    if extents.is_empty() {
        return None;
    }
    let mid = extents.len() / 2;
    let median = *extents.select_nth_unstable_by(mid, f64::total_cmp).1;
    let narrowest = cuts
        .windows(2)
        .map(|w| w[1] - w[0])
        .chain([cuts[0] - lo, hi - cuts[cuts.len() - 1]])
        .fold(f64::INFINITY, f64::min);
    let overlap = (OVERLAP_ITEMS * median)
        .max(OVERLAP_MM)
        .min(MAX_OVERLAP_SHARE * narrowest);
    Some(Layout { cuts, overlap })
}

/// The least and greatest X of the finite points, if any.
fn x_range(points: &[DVec2]) -> Option<(f64, f64)> {
    let mut r: Option<(f64, f64)> = None;
    for p in points.iter().filter(|p| p.is_finite()) {
        r = Some(match r {
            None => (p.x, p.x),
            Some((a, b)) => (a.min(p.x), b.max(p.x)),
        });
    }
    r
}

/// The stripe of page X `x`, between cut `s − 1` and cut `s`.
#[inline]
fn stripe_of(cuts: &[f64], x: f64) -> usize {
    cuts.partition_point(|&c| c < x)
}

/// Per item: where it lies.
#[derive(Debug, Clone, Copy)]
struct Place {
    /// First and last core it reaches (first > last: no finite point).
    core: (u8, u8),
    /// First and last window it reaches.
    window: (u8, u8),
    /// Its finite points' page X never decreases (else never increases); meaningful
    /// for an item that reaches two cores, which must be monotone.
    ascending: bool,
    /// It reaches two cores, and all its points are finite (so sorted by X, which a
    /// stripe can search for its window).
    sorted: bool,
}

impl Place {
    const NONE: Place = Place {
        core: (u8::MAX, 0),
        window: (u8::MAX, 0),
        ascending: true,
        sorted: false,
    };
}

#[inline]
fn holds(span: (u8, u8), s: usize) -> bool {
    span.0 as usize <= s && s <= span.1 as usize
}

/// Where `points` lie; `None` if they reach two cores without being monotone in X.
fn place(points: &[DVec2], lay: &Layout) -> Option<Place> {
    let Some((a, b)) = x_range(points) else {
        return Some(Place::NONE);
    };
    let core = (stripe_of(&lay.cuts, a) as u8, stripe_of(&lay.cuts, b) as u8);
    let window = (
        stripe_of(&lay.cuts, a - lay.overlap) as u8,
        stripe_of(&lay.cuts, b + lay.overlap) as u8,
    );
    let (mut up, mut down, mut finite) = (false, false, true);
    if core.0 != core.1 {
        let mut prev: Option<f64> = None;
        for p in points {
            if !p.is_finite() {
                finite = false;
                continue;
            }
            if let Some(q) = prev {
                up |= p.x > q;
                down |= p.x < q;
            }
            prev = Some(p.x);
        }
        if up && down {
            return None;
        }
    }
    Some(Place {
        core,
        window,
        ascending: !down,
        sorted: core.0 != core.1 && finite,
    })
}

/// One core and its window.
#[derive(Debug, Clone, Copy)]
struct Bounds {
    /// The core's cuts (infinite at the page's ends).
    lo: f64,
    hi: f64,
    /// The window's edges.
    wlo: f64,
    whi: f64,
}

/// The point at page X `x` on the segment from `q` to `p`: computed the same way by
/// every stripe, so a cut vertex is the same point on both sides.
#[inline]
fn at_x(q: DVec2, p: DVec2, x: f64) -> DVec2 {
    DVec2::new(x, q.y + (p.y - q.y) * ((x - q.x) / (p.x - q.x)))
}

/// Appends to `out` the parts of `points` inside the window of `b`, a NaN point between
/// parts, with the points on the window's edges and on the core's cuts made vertices;
/// returns those on the cuts `(at lo, at hi)`.
fn clip(points: &[DVec2], b: &Bounds, out: &mut Vec<DVec2>) -> (Option<DVec2>, Option<DVec2>) {
    let inside = |x: f64| b.wlo <= x && x <= b.whi;
    let mut cut_points = (None, None);
    let mut prev: Option<DVec2> = None;
    let mut marks = [0.0f64; 4];
    for &p in points {
        if !p.is_finite() {
            if out.last().is_some_and(|l| l.is_finite()) {
                out.push(DVec2::NAN);
            }
            prev = None;
            continue;
        }
        if let Some(q) = prev {
            // The edges and cuts strictly between q and p, in the order of travel.
            let mut n = 0;
            for m in [b.wlo, b.lo, b.hi, b.whi] {
                if m.is_finite() && ((q.x < m && m < p.x) || (p.x < m && m < q.x)) {
                    marks[n] = m;
                    n += 1;
                }
            }
            if p.x < q.x {
                marks[..n].reverse();
            }
            for &m in &marks[..n] {
                let c = at_x(q, p, m);
                if m == b.lo {
                    cut_points.0 = Some(c);
                } else if m == b.hi {
                    cut_points.1 = Some(c);
                }
                let entering = if p.x > q.x { m == b.wlo } else { m == b.whi };
                if entering && out.last().is_some_and(|l| l.is_finite()) {
                    out.push(DVec2::NAN);
                }
                out.push(c);
            }
        }
        if inside(p.x) {
            out.push(p);
        }
        prev = Some(p);
    }
    cut_points
}

/// A drawn part of a piece, inside a stripe's core: where its points are in the stripe's
/// chunk output, and, if it starts (ends) at a cut vertex, the piece's part before (after)
/// that vertex as this stripe saw it, and whether that part is complete (ends inside the
/// window, not at its edge).
#[derive(Debug, Clone, Copy)]
struct Part {
    item: u32,
    start: u32,
    len: u32,
    kind: Kind,
    /// Starts at the cut vertex it enters the core by.
    head: bool,
    /// Ends at the cut vertex it leaves the core by.
    tail: bool,
    /// The piece before `head` (start, len) and whether it is complete.
    pre: (u32, u32, bool),
    /// The piece after `tail`.
    post: (u32, u32, bool),
    /// The whole piece's reach as this stripe saw it ([`PieceBuf::reach`]).
    reach: [f64; 2],
}

/// Slots of [`Alive`] indexed by item number: the anchors alive at a time are those of
/// about one strip of a wireframe (at 1000², some 2,000 items apart), so they rarely
/// share a slot.
const ALIVE_SLOTS: usize = 1 << 13;

/// The anchors a stripe has made and not yet dropped, by item (`None`: the line joins no
/// strip): in a slot by item number, or, if that slot is taken, in a map.
struct Alive<'a> {
    slots: Vec<Option<(u32, Option<Anchor<'a>>)>>,
    more: HashMap<u32, Option<Anchor<'a>>, FastBuild>,
}

impl Default for Alive<'_> {
    fn default() -> Self {
        Alive {
            slots: (0..ALIVE_SLOTS).map(|_| None).collect(),
            more: HashMap::default(),
        }
    }
}

impl<'a> Alive<'a> {
    #[inline]
    fn get(&self, a: u32) -> Option<&Option<Anchor<'a>>> {
        match &self.slots[a as usize % ALIVE_SLOTS] {
            Some((k, v)) if *k == a => Some(v),
            _ => self.more.get(&a),
        }
    }

    fn insert(&mut self, a: u32, anchor: Option<Anchor<'a>>) {
        let slot = &mut self.slots[a as usize % ALIVE_SLOTS];
        if slot.is_none() {
            *slot = Some((a, anchor));
        } else {
            self.more.insert(a, anchor);
        }
    }

    fn remove(&mut self, a: u32) {
        let slot = &mut self.slots[a as usize % ALIVE_SLOTS];
        if matches!(slot, Some((k, _)) if *k == a) {
            *slot = None;
        } else {
            self.more.remove(&a);
        }
    }
}

/// One stripe's engine, its anchors and what it drew in the current chunk.
struct Stripe<'a> {
    index: usize,
    bounds: Bounds,
    engine: Horizon,
    /// The anchors made and not yet dropped.
    anchors: Alive<'a>,
    line: Vec<DVec2>,
    buf: PieceBuf,
    hidden: PieceBuf,
}

/// What one stripe drew in one chunk: the parts, their points, and the next part to join.
#[derive(Default)]
struct Drawn {
    points: Vec<DVec2>,
    parts: Vec<Part>,
    next: usize,
    /// Per drawn item in the core, in item order: its line's reach from its first and
    /// back from its last point ([`PieceBuf::line_reach`]), where that point lies in this
    /// core (NaN where not).
    line_reach: Vec<(u32, [f64; 2])>,
    next_reach: usize,
}

/// What every stripe reads about the items.
struct Shared<'a> {
    items: &'a Items,
    place: Vec<Place>,
    /// Per item: the stripes that must see it (the windows it reaches, and those its
    /// anchors reach that it is the first to name: they are made then).
    visit: Vec<u32>,
    /// Per item: the last item that names it as an anchor.
    last_use: Vec<u32>,
    want_hidden: bool,
}

impl<'a> Stripe<'a> {
    /// Processes items `range` as one engine would, restricted to this stripe's window;
    /// returns what it drew in its core.
    fn run(&mut self, sh: &Shared<'a>, range: std::ops::Range<usize>) -> Drawn {
        let mut drawn = Drawn::default();
        let s = self.index;
        let bit = 1u32 << s;
        for i in range {
            if sh.visit[i] & bit == 0 {
                continue;
            }
            let item = sh.items.get(i);
            for &a in item.anchors {
                if holds(sh.place[a as usize].window, s) && self.anchors.get(a).is_none() {
                    self.anchors
                        .insert(a, Anchor::new(sh.items.points_of(a as usize)));
                }
            }
            let pl = sh.place[i];
            if holds(pl.window, s) {
                let want = sh.want_hidden && item.draw;
                let anchors = &self.anchors;
                let list = item
                    .anchors
                    .iter()
                    .filter(|&&a| holds(sh.place[a as usize].window, s))
                    .filter_map(|&a| anchors.get(a).and_then(|x| x.as_ref()));
                self.buf.clear();
                self.hidden.clear();
                let (draws, cut_points) = if pl.core == (s as u8, s as u8) {
                    // Inside the core, so inside the window: as it is.
                    self.engine.process_with(
                        item.points,
                        list,
                        &mut self.buf,
                        want.then_some(&mut self.hidden),
                    );
                    (pl.core == (s as u8, s as u8), (None, None))
                } else {
                    self.line.clear();
                    // A sorted item is walked only from the segment that enters the
                    // window to the one that leaves it: the rest adds nothing.
                    let b = &self.bounds;
                    let pts = item.points;
                    let part = match (pl.sorted, pl.ascending) {
                        (true, true) => {
                            let i0 = pts.partition_point(|p| p.x < b.wlo).saturating_sub(1);
                            let i1 = (pts.partition_point(|p| p.x <= b.whi) + 1).min(pts.len());
                            &pts[i0..i1]
                        }
                        (true, false) => {
                            let i0 = pts.partition_point(|p| p.x > b.whi).saturating_sub(1);
                            let i1 = (pts.partition_point(|p| p.x >= b.wlo) + 1).min(pts.len());
                            &pts[i0..i1]
                        }
                        _ => pts,
                    };
                    let cut_points = clip(part, b, &mut self.line);
                    self.engine.process_with(
                        &self.line,
                        list,
                        &mut self.buf,
                        want.then_some(&mut self.hidden),
                    );
                    (holds(pl.core, s), cut_points)
                };
                if item.draw && draws {
                    let (entry, exit) = if pl.ascending {
                        cut_points
                    } else {
                        (cut_points.1, cut_points.0)
                    };
                    let (wentry, wexit) = if pl.ascending {
                        (self.bounds.wlo, self.bounds.whi)
                    } else {
                        (self.bounds.whi, self.bounds.wlo)
                    };
                    // The item's own ends that lie in this core: the first and the last
                    // core it reaches, in its order of travel.
                    let (first_core, last_core) = if pl.ascending {
                        (pl.core.0, pl.core.1)
                    } else {
                        (pl.core.1, pl.core.0)
                    };
                    let lr = self.buf.line_reach;
                    drawn.line_reach.push((
                        i as u32,
                        [
                            if first_core as usize == s {
                                lr[0]
                            } else {
                                f64::NAN
                            },
                            if last_core as usize == s {
                                lr[1]
                            } else {
                                f64::NAN
                            },
                        ],
                    ));
                    let out = Out {
                        points: &mut drawn.points,
                        parts: &mut drawn.parts,
                    };
                    let ends = Ends {
                        entry,
                        exit,
                        wentry,
                        wexit,
                        lo: self.bounds.lo,
                        hi: self.bounds.hi,
                    };
                    out.record(&self.buf, &self.hidden, i as u32, &ends);
                }
            }
            for &a in item.anchors {
                if sh.last_use[a as usize] as usize == i {
                    self.anchors.remove(a);
                }
            }
        }
        drawn
    }
}

/// The cut vertices an item enters and leaves a core by (in its order of travel), the
/// window edges on those sides, and the core's cuts.
struct Ends {
    entry: Option<DVec2>,
    exit: Option<DVec2>,
    wentry: f64,
    wexit: f64,
    lo: f64,
    hi: f64,
}

struct Out<'o> {
    points: &'o mut Vec<DVec2>,
    parts: &'o mut Vec<Part>,
}

impl Out<'_> {
    /// Appends the parts inside the core of the pieces of `buf` and `hidden`.
    fn record(self, buf: &PieceBuf, hidden: &PieceBuf, item: u32, e: &Ends) {
        let visible = buf.pieces().zip(buf.kinds.iter().copied()).zip(&buf.reach);
        let hidden = (hidden.pieces().zip(hidden.kinds.iter().copied())).zip(&hidden.reach);
        let in_core = |x: f64| e.lo <= x && x <= e.hi;
        for ((piece, kind), &reach) in visible.chain(hidden) {
            let ie = e.entry.and_then(|v| piece.iter().position(|p| *p == v));
            let ix = e.exit.and_then(|v| piece.iter().position(|p| *p == v));
            let first = ie.unwrap_or(0);
            let last = ix.unwrap_or(piece.len() - 1);
            // A piece with no cut vertex lies on one side of each: in the core or not.
            if last <= first || (ie.is_none() && ix.is_none() && !in_core(piece[0].x)) {
                continue;
            }
            if ie.is_none() && !in_core(piece[first].x) || ix.is_none() && !in_core(piece[last].x) {
                continue;
            }
            // A part of the piece beyond a cut vertex, complete if its far end is not
            // the window's edge (where the clipped line ended, not the piece).
            let mut beyond = |range: std::ops::Range<usize>, far: DVec2, edge: f64| {
                let start = self.points.len() as u32;
                self.points.extend_from_slice(&piece[range.clone()]);
                (start, range.len() as u32, far.x != edge)
            };
            let pre = match ie {
                Some(k) => beyond(0..k + 1, piece[0], e.wentry),
                None => (0, 0, true),
            };
            let post = match ix {
                Some(k) => beyond(k..piece.len(), piece[piece.len() - 1], e.wexit),
                None => (0, 0, true),
            };
            let start = self.points.len() as u32;
            self.points.extend_from_slice(&piece[first..=last]);
            self.parts.push(Part {
                item,
                start,
                len: (last - first + 1) as u32,
                kind,
                head: ie.is_some(),
                tail: ix.is_some(),
                pre,
                post,
                reach,
            });
        }
    }
}

/// A cut split a piece so that neither stripe saw the missing part of it whole (see the
/// module doc), or an item that reaches two cores is not monotone in page X.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mismatch;

/// [`crate::scene::remove_hidden_with`] over the stripes of `lay`; [`Mismatch`] if it
/// cannot be done exactly so.
///
/// # Panics
/// With more than 32 stripes, or `u32::MAX` items or points or more.
pub fn remove_hidden_striped(
    items: &Items,
    (tolerance, shallow): (f64, f64),
    want_hidden: bool,
    lay: &Layout,
) -> Result<Seen, Mismatch> {
    let n_stripes = lay.cuts.len() + 1;
    assert!(n_stripes <= 32, "at most 32 stripes");
    assert!(
        items.len() < u32::MAX as usize && items.points().len() < u32::MAX as usize,
        "fewer than u32::MAX items and points"
    );
    let place: Vec<Option<Place>> = (0..items.len())
        .into_par_iter()
        .with_min_len(4096)
        .map(|i| place(items.points_of(i), lay))
        .collect();
    if place.iter().any(Option::is_none) {
        return Err(Mismatch);
    }
    let place: Vec<Place> = place.into_iter().flatten().collect();
    let mask = |sp: (u8, u8)| -> u32 { (sp.0..=sp.1).fold(0u32, |m, s| m | 1 << s) };
    let mut last_use = vec![0u32; items.len()];
    let mut named = vec![false; items.len()];
    let mut visit = Vec::with_capacity(items.len());
    let mut stats = Stats::default();
    for i in 0..items.len() {
        let item = items.get(i);
        stats.segments_in += item.points.len().saturating_sub(1);
        let mut m = mask(place[i].window);
        for &a in item.anchors {
            let a = a as usize;
            last_use[a] = last_use[a].max(i as u32);
            if !named[a] {
                named[a] = true;
                m |= mask(place[a].window);
            }
        }
        visit.push(m);
    }
    drop(named);
    let shared = Shared {
        items,
        place,
        visit,
        last_use,
        want_hidden,
    };
    let mut stripes: Vec<Stripe> = (0..n_stripes)
        .map(|index| {
            let lo = if index == 0 {
                f64::NEG_INFINITY
            } else {
                lay.cuts[index - 1]
            };
            let hi = lay.cuts.get(index).copied().unwrap_or(f64::INFINITY);
            let mut engine = Horizon::new(tolerance);
            engine.set_shallow(shallow);
            Stripe {
                index,
                bounds: Bounds {
                    lo,
                    hi,
                    wlo: lo - lay.overlap,
                    whi: hi + lay.overlap,
                },
                engine,
                anchors: Alive::default(),
                line: Vec::new(),
                buf: PieceBuf::default(),
                hidden: PieceBuf::default(),
            }
        })
        .collect();

    let mut join = Joiner::new(items);
    // The pieces of one chunk are joined while the stripes process the next.
    let mut ready: Option<(std::ops::Range<usize>, Vec<Drawn>)> = None;
    let mut start = 0;
    while start < items.len() || ready.is_some() {
        let range = start..(start + CHUNK_ITEMS).min(items.len());
        start = range.end;
        let (joined, next) = rayon::join(
            || match ready.take() {
                Some((r, mut drawn)) => join.chunk(&shared, &mut drawn, r),
                None => Ok(()),
            },
            || {
                (!range.is_empty()).then(|| {
                    let drawn: Vec<Drawn> = stripes
                        .par_iter_mut()
                        .map(|st| st.run(&shared, range.clone()))
                        .collect();
                    (range.clone(), drawn)
                })
            },
        );
        joined?;
        ready = next;
    }
    let (paths, reach) = join.out.finish(tolerance);
    // The cores' silhouettes are disjoint: together they never held more than this
    // (the windows' overlaps counted twice).
    stats.peak_breakpoints = stripes.iter().map(|s| s.engine.peak_breakpoints()).sum();
    (stats.segments_drawn, stats.drawn_length) = drawn(&paths);
    Ok((paths, reach, stats))
}

/// Joins the parts of the stripes into paths, in item order, as one engine's pieces.
struct Joiner {
    out: Collector,
    /// Scratch: the parts of one item, in its order of travel, with their stripes.
    gathered: Vec<(usize, Part)>,
}

impl Joiner {
    fn new(items: &Items) -> Joiner {
        Joiner {
            out: Collector::new(items),
            gathered: Vec::new(),
        }
    }

    /// Continues the last path of `kind` across a cut vertex with `rest` (which starts at
    /// that vertex, the path's last point), whose end reaches `tail`: the vertex is
    /// dropped, one engine has none.
    fn continue_across(&mut self, item: &Item, kind: Kind, rest: &[DVec2], tail: f64) {
        let (path, reach) = self.out.last_path(item, kind);
        debug_assert_eq!(path.points.last(), rest.first());
        // A piece that ends on the cut keeps its end.
        if rest.len() >= 2 {
            path.points.pop();
            path.points.extend_from_slice(&rest[1..]);
            reach[1] = tail;
        }
    }

    fn chunk(
        &mut self,
        sh: &Shared,
        stripes: &mut [Drawn],
        range: std::ops::Range<usize>,
    ) -> Result<(), Mismatch> {
        for i in range {
            let item = sh.items.get(i);
            let pl = sh.place[i];
            if !item.draw || pl.core.0 > pl.core.1 {
                continue;
            }
            let (s0, s1) = (pl.core.0 as usize, pl.core.1 as usize);
            self.gathered.clear();
            for s in s0..=s1 {
                let s = if pl.ascending { s } else { s0 + s1 - s };
                let st = &mut stripes[s];
                while st.next < st.parts.len() && st.parts[st.next].item as usize == i {
                    self.gathered.push((s, st.parts[st.next]));
                    st.next += 1;
                }
            }
            // The item's line reach, from the stripes that hold its first and last point.
            let mut lead_trail = [f64::NAN; 2];
            for st in &mut stripes[s0..=s1] {
                while let Some(&(j, r)) = st.line_reach.get(st.next_reach) {
                    if j as usize != i {
                        break;
                    }
                    st.next_reach += 1;
                    for (have, got) in lead_trail.iter_mut().zip(r) {
                        if !got.is_nan() {
                            *have = got;
                        }
                    }
                }
            }
            self.out.begin(&item, lead_trail[0]);
            // As one engine gives them: the seen pieces along the item, then the hidden.
            if s0 != s1 && sh.want_hidden {
                self.gathered.sort_by_key(|(_, p)| p.kind == Kind::Hidden);
            }
            // Per kind, the part that ended at a cut vertex and waits to be continued.
            let mut pending: [Option<(usize, Part)>; 3] = [None; 3];
            for k in 0..self.gathered.len() {
                let (s, p) = self.gathered[k];
                let kind = p.kind as usize;
                let core = &stripes[s].points[p.start as usize..(p.start + p.len) as usize];
                let mut waiting = pending[kind].take();
                // A part that ended at another cut vertex than this one starts at (the
                // stripe between drew nothing of it) is not continued by this one.
                if let (Some((t, tp)), true) = (waiting, p.head) {
                    let end = tp.start + tp.len - 1;
                    if stripes[t].points[end as usize] != core[0] {
                        waiting = None;
                        self.finish(&item, stripes, (t, tp))?;
                    }
                }
                match (waiting, p.head) {
                    (Some(_), true) => self.continue_across(&item, p.kind, core, p.reach[1]),
                    (None, true) => {
                        // Only this side found it significant: its part before the cut.
                        let (start, len, complete) = p.pre;
                        if !complete {
                            return Err(Mismatch);
                        }
                        // Without the cut vertex, its last point: one engine has none
                        // (unless the piece starts there).
                        let whole = if len < 2 {
                            core.to_vec()
                        } else {
                            let mut w = stripes[s].points
                                [start as usize..(start + len - 1) as usize]
                                .to_vec();
                            w.extend_from_slice(&core[1..]);
                            w
                        };
                        self.out.add(&item, p.kind, &whole, p.reach);
                    }
                    (Some(t), false) => {
                        self.finish(&item, stripes, t)?;
                        self.out.add(&item, p.kind, core, p.reach);
                    }
                    (None, false) => self.out.add(&item, p.kind, core, p.reach),
                }
                if p.tail {
                    pending[kind] = Some((s, p));
                }
            }
            for t in pending.into_iter().flatten() {
                self.finish(&item, stripes, t)?;
            }
            self.out.end(&item, lead_trail[1]);
        }
        Ok(())
    }

    /// A part that ended at a cut vertex and was not continued: only its side found the
    /// piece significant, and its view beyond the cut is the rest, if complete.
    fn finish(
        &mut self,
        item: &Item,
        stripes: &[Drawn],
        (t, tp): (usize, Part),
    ) -> Result<(), Mismatch> {
        let (start, len, complete) = tp.post;
        if !complete {
            return Err(Mismatch);
        }
        let rest = &stripes[t].points[start as usize..(start + len) as usize];
        self.continue_across(item, tp.kind, rest, tp.reach[1]);
        Ok(())
    }
}
