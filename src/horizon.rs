//! The horizon-line algorithm: hidden-line removal against an exact silhouette.
//!
//! Lines arrive front to back. Each is first tested against the *silhouette* — the part of
//! the page covered by everything processed before — and its visible pieces are returned;
//! then the strip of surface between it and its *anchor* (the line processed before it that
//! it is joined to by surface) is added to the silhouette.
//!
//! # The silhouette
//! Over page X the silhouette is cut into *slabs* at breakpoints. In each slab it holds a
//! sorted list of disjoint *bands*, each bounded below and above by a straight segment.
//! One band per slab is the classic lower and upper envelope of the lecture; several bands
//! let one page X hold several disjoint covered intervals (what lies behind a hole in the
//! surface shows through it). Every breakpoint comes from a vertex of a line processed so
//! far or from an exact crossing of two such lines; breakpoints across which no bound bends
//! are merged away, so the silhouette keeps only the breakpoints it needs. No pixels, no
//! device units: everything is f64 page millimetres.
//!
//! The slabs live in a gap buffer (`left` in order, `right` reversed): merging a line reads
//! the slabs it spans from `right` and writes the merged ones to `left`, so one merge costs
//! time linear in the line's points plus the breakpoints it spans, and a sequence of short
//! pieces processed in page order (the z-pieces of a wireframe strip) sweeps the silhouette
//! once.
//!
//! # Visibility
//! A piece of a line is drawn where it lies outside every band, from exact crossing to
//! exact crossing, provided that somewhere it gets farther than [`Horizon::tolerance`] from
//! the silhouette (measured perpendicular to the band's bound). So a line that coincides
//! with the silhouette (a tie) is not drawn a second time, while a line that rises out of
//! the silhouette is drawn right from the point where it crosses it. A stretch that stays
//! within the tolerance while running parallel to the bound it is near (slopes within
//! [`TIE_SLOPE`]) is a tie even inside a piece that is seen elsewhere: it is left out, so
//! that which side of the bound rounding puts it on never decides whether it is inked
//! twice.
//!
//! Lines that are vertical on the page (an edge-on family) are handled exactly: a vertical
//! run is tested against the silhouette at its X and against its own earlier points (in
//! the front-to-back order the caller gives), and is remembered as a zero-width slab.

use glam::DVec2;

/// Default visibility tolerance, in page millimetres: a piece of a line is drawn only if
/// it gets farther than this from the silhouette. 0.01 mm is well below a plotter step
/// (0.025 mm) and far above the rounding error of f64 page coordinates.
pub const DEFAULT_TOLERANCE_MM: f64 = 0.01;

/// Bands closer than this, in page millimetres, are one band. An anchor lies on a bound
/// of the silhouette by construction, but interpolation puts it a few ulps off; without
/// this, the strip it joins would start a new band a hair away from the old one.
/// 1e−9 mm is a thousand times the rounding error of page coordinates (≤ 1e4 mm) and a
/// million times below anything a plotter can draw.
pub const TOUCH_MM: f64 = 1e-9;

/// Bound values closer than this many ulps of their rounding scale (see `noise`) are
/// equal within rounding (`touch`); where coordinates are large or bounds steep this takes
/// over from [`TOUCH_MM`], which is absolute. A bound's value is interpolated from values
/// that were themselves interpolated, once per time its slab was split, each time with an
/// error of an ulp or two of that scale: 64 ulps leave room for a few dozen generations. On
/// a page (|X|, |Y| ≤ 300 mm) 64 ulps exceed [`TOUCH_MM`] only for bounds steeper than
/// about 100; at Y ~ 1e12 they are 0.03 mm and more.
pub const TOUCH_ULPS: f64 = 64.0;

/// Pieces whose ends are closer than this, in page millimetres, meet: one continues the
/// other. Crossings computed at the two ends of a shared vertex can differ by rounding.
pub const JOIN_MM: f64 = 1e-9;

/// The most anchors one line can have.
pub const MAX_ANCHORS: usize = 4;

/// An anchor as a sweep reads it: its points, its first segment's identifier, and where
/// the last search of its points stopped ([`count_at_or_before`]'s hint).
type AnchorIn<'a> = (&'a [DVec2], u64, &'a std::cell::Cell<usize>);

/// One band of one slab: covered between `lo` and `hi` for X in `[x0, x1]`, both bounds
/// linear, given by their values at the slab's ends. `x0 == x1` marks a zero-width slab,
/// left by a vertical run, that holds one covered interval at exactly that X.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Rec {
    x0: f64,
    x1: f64,
    lo0: f64,
    lo1: f64,
    hi0: f64,
    hi1: f64,
    /// Which straight segment each bound lies on (see [`Horizon::take_ids`]): neighbouring slabs
    /// whose bounds all lie on the same segments are merged.
    lo_id: u64,
    hi_id: u64,
}

/// Identifiers each engine has for the segments it is given ([`Horizon::take_ids`]):
/// engines take disjoint ranges, so that an anchor made for one engine and shown to
/// another can never share an identifier with that one's own segments.
const IDS_PER_ENGINE: u64 = 1 << 40;

/// An anchor's identifier before the engine that first sees it gives it one.
const NO_ID: u64 = u64::MAX;

impl Rec {
    fn lo(&self, x: f64) -> f64 {
        lerp(self.x0, self.x1, self.lo0, self.lo1, x)
    }
    fn hi(&self, x: f64) -> f64 {
        lerp(self.x0, self.x1, self.hi0, self.hi1, x)
    }
    fn same_slab(&self, o: &Rec) -> bool {
        self.x0 == o.x0 && self.x1 == o.x1
    }
}

/// The rounding scale of a straight bound over an interval, page mm, from its values `v0`,
/// `v1` at the interval's ends, their difference `dv`, and `x_per_width`, the larger |X|
/// of the ends over the interval's width: |v0| + |v1| + |slope|·|X|. A value is off by
/// ulps of the values it was interpolated from, and an X off by an ulp moves it by |slope|
/// ulps of |X|. Without the slope term, two copies of one steep segment (Y ~ 1e12 over an
/// X of 3), rounded differently in different slabs, would be told apart and would cross
/// each other again and again by rounding alone. (The |X| is the interval's own: a scale
/// taken from the largest |X| anywhere would let one far point make every comparison
/// coarse.)
#[inline]
fn noise(v0: f64, v1: f64, dv: f64, x_per_width: f64) -> f64 {
    v0.abs() + v1.abs() + dv.abs() * x_per_width
}

/// A straight bound over the interval being merged: its values at the interval's ends
/// and its rounding scale (see [`noise`]).
#[derive(Debug, Clone, Copy)]
struct Ends {
    u: f64,
    v: f64,
    n: f64,
}

impl Ends {
    fn new(u: f64, v: f64, x_per_width: f64) -> Ends {
        Ends {
            u,
            v,
            n: noise(u, v, v - u, x_per_width),
        }
    }

    /// Whether the two are equal within rounding (see [`touch`]) all over the interval:
    /// at both ends, so in between too.
    fn same(&self, o: &Ends) -> bool {
        let t = touch(self.n, o.n);
        (self.u - o.u).abs() <= t && (self.v - o.v).abs() <= t
    }
}

/// How far apart, in page millimetres, two bounds of rounding scales `na` and `nb` (see
/// [`noise`]) may be at one page X and still be equal within rounding: [`TOUCH_ULPS`]
/// ulps of their scales, but at least [`TOUCH_MM`].
#[inline]
fn touch(na: f64, nb: f64) -> f64 {
    let n = TOUCH_ULPS * f64::EPSILON * (na + nb);
    // A NaN (from an overflowed slope, outside the page domain) keeps the floor.
    if n > TOUCH_MM {
        n
    } else {
        TOUCH_MM
    }
}

/// The value at `x` of the segment from `(x0, v0)` to `(x1, v1)`; exact at both ends.
#[inline]
fn lerp(x0: f64, x1: f64, v0: f64, v1: f64, x: f64) -> f64 {
    if x <= x0 || x1 <= x0 {
        v0
    } else if x >= x1 {
        v1
    } else {
        v0 + (v1 - v0) * ((x - x0) / (x1 - x0))
    }
}

/// Where, in `[u, v]`, a linear function with values `du` at u and `dv` at v is `<= 0`:
/// `None`, or the sub-interval. Decided by the signs at the ends, so the answer is
/// consistent with the values the caller computed.
#[inline]
fn nonpositive(u: f64, v: f64, du: f64, dv: f64) -> Option<(f64, f64)> {
    match (du <= 0.0, dv <= 0.0) {
        (true, true) => Some((u, v)),
        (false, false) => None,
        (true, false) => Some((u, crossing(u, v, du, dv))),
        (false, true) => Some((crossing(u, v, du, dv), v)),
    }
}

/// The X in `[u, v]` where a linear function with values `du`, `dv` of opposite signs
/// vanishes, clamped so rounding can never put it outside the interval.
#[inline]
fn crossing(u: f64, v: f64, du: f64, dv: f64) -> f64 {
    let t = du / (du - dv);
    if t.is_nan() {
        return u;
    }
    (u + (v - u) * t.clamp(0.0, 1.0)).clamp(u, v)
}

/// Where a bound of a band comes from, so that slabs whose bounds all continue the same
/// straight segments can be merged again.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Src {
    /// Bound `hi` (or lo) of band `r` of the input slab.
    Old { r: u32, hi: bool },
    /// Segment `j` of the line being merged.
    Line(u32),
    /// Segment `j` of its anchor.
    Anchor(u32),
}

/// A band being assembled for the output: the sources of its bounds.
#[derive(Debug, Clone, Copy)]
struct OutBand {
    lo: Src,
    hi: Src,
}

/// The state of the polyline being merged and its anchor, for evaluating sources.
struct Inputs<'a> {
    line: &'a [DVec2],
    line_id: u64,
    anchor: &'a [DVec2],
    anchor_id: u64,
    group: &'a [Rec],
    /// Counts the slabs read: sources of one epoch resolve to the same segments.
    epoch: u64,
}

impl Inputs<'_> {
    fn id(&self, s: Src) -> u64 {
        match s {
            Src::Old { r, hi } => {
                let rec = &self.group[r as usize];
                if hi {
                    rec.hi_id
                } else {
                    rec.lo_id
                }
            }
            Src::Line(j) => self.line_id + j as u64,
            Src::Anchor(j) => self.anchor_id + j as u64,
        }
    }
}

#[inline]
fn seg_at(pts: &[DVec2], j: usize, x: f64) -> f64 {
    let (a, b) = (pts[j], pts[j + 1]);
    lerp(a.x, b.x, a.y, b.y, x)
}

/// [`seg_at`] at `u` and at `v`, the value at `u` taken from `kept` where that holds the
/// same segment's at the same X (the last step's `v`, so the same bits); `kept` is then
/// set to the value at `v`.
#[inline(always)]
fn seg_ends(
    pts: &[DVec2],
    j: usize,
    (u, v): (f64, f64),
    kept: &mut (usize, f64, f64),
) -> (f64, f64) {
    let at_u = if kept.0 == j && kept.1 == u {
        kept.2
    } else {
        seg_at(pts, j, u)
    };
    let at_v = seg_at(pts, j, v);
    *kept = (j, v, at_v);
    (at_u, at_v)
}

/// Visible pieces, flat: the points of all pieces one after the other, and where each
/// piece starts. Reused between calls so that processing a line allocates nothing in
/// the common case.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PieceBuf {
    /// The points of every piece, in order.
    pub points: Vec<DVec2>,
    /// Index in `points` where each piece starts; a piece ends where the next starts.
    pub starts: Vec<usize>,
    /// What each piece is.
    pub kinds: Vec<Kind>,
    /// Whether each piece gets farther than the tolerance from the silhouette somewhere.
    /// Always so, except for a piece with an end at one of the engine's cuts
    /// ([`Horizon::set_cut`]): it may go on beyond the cut, where it may be.
    pub significant: Vec<bool>,
    /// For each piece, the page X to which its first and its last point could be carried
    /// on along its line while the line stays *shallow*: hidden, but never deeper inside
    /// the silhouette than the engine's shallow depth ([`Horizon::set_shallow`]). Equal to
    /// the point's own X where nothing shallow follows (the line ends there, or goes
    /// deep at once). A line that ends tangent to a fold of the surface goes behind it
    /// shallowly, so this is how far its true end can lie (see [`crate::contour`]).
    pub reach: Vec<[f64; 2]>,
    /// The same for the line's own first and last point, whether or not a piece starts or
    /// ends there: how far from each the line goes on unseen and shallow (the point's X if
    /// it is seen or deep there), from the last call of [`Horizon::process_into`]. A
    /// caller that cuts one curve into several lines joins these across the cuts.
    pub line_reach: [f64; 2],
    /// The same for the run being swept (in increasing X): from its start, from its end.
    run_reach: [f64; 2],
}

/// How deep a hidden stretch may lie inside the silhouette and still be *shallow* (see
/// [`PieceBuf::reach`]), by default ([`Horizon::set_shallow`]), in visibility tolerances,
/// measured perpendicular to the bound: the error of the line's chords plus that of the
/// chords that make the silhouette, each at most one tolerance where sampling is adaptive
/// and the silhouette resolved.
pub const SHALLOW_TOLERANCES: f64 = 2.0;

/// What a piece of a line is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kind {
    /// Seen, above the silhouette or in a gap of it (or nothing was there yet).
    Visible,
    /// Seen below the whole silhouette: the underside of the surface.
    Underside,
    /// Hidden: inside the silhouette by more than the tolerance somewhere.
    Hidden,
}

impl PieceBuf {
    /// Empties the buffer, keeping its memory.
    pub fn clear(&mut self) {
        self.points.clear();
        self.starts.clear();
        self.kinds.clear();
        self.significant.clear();
        self.reach.clear();
    }

    /// Drops the pieces from piece `first` on.
    pub fn truncate(&mut self, first: usize) {
        if let Some(&start) = self.starts.get(first) {
            self.points.truncate(start);
        }
        self.starts.truncate(first);
        self.kinds.truncate(first);
        self.significant.truncate(first);
        self.reach.truncate(first);
    }

    /// The pieces, each at least two points.
    pub fn pieces(&self) -> impl Iterator<Item = &[DVec2]> + '_ {
        let ends = self
            .starts
            .iter()
            .skip(1)
            .copied()
            .chain(std::iter::once(self.points.len()));
        self.starts
            .iter()
            .zip(ends)
            .map(|(&a, b)| &self.points[a..b])
    }

    /// Reverses the direction of the pieces from piece `first` on, and their order.
    fn reverse_from(&mut self, first: usize) {
        if first >= self.starts.len() {
            return;
        }
        let base = self.starts[first];
        if first + 1 == self.starts.len() {
            // One piece, the usual case: no bookkeeping.
            self.points[base..].reverse();
            self.reach[first].reverse();
            return;
        }
        let lens: Vec<usize> = self.pieces().skip(first).map(|p| p.len()).collect();
        self.points[base..].reverse();
        self.kinds[first..].reverse();
        self.significant[first..].reverse();
        self.reach[first..].reverse();
        for r in &mut self.reach[first..] {
            r.reverse();
        }
        self.starts.truncate(first);
        let mut at = base;
        for len in lens.into_iter().rev() {
            self.starts.push(at);
            at += len;
        }
    }
}

/// Collects visible pieces of one run as they are found, in order along the run.
struct Pieces<'a> {
    buf: &'a mut PieceBuf,
    /// Where the current piece starts in `buf.points`, if one is open.
    cur: Option<usize>,
    significant: bool,
    /// The last point of the current piece lies inside a straight segment of the line (a
    /// silhouette breakpoint), and so does the point before it or at the segment's start,
    /// so a stretch that continues from it along the segment can replace it.
    last_inner: bool,
    /// The kind of the current piece.
    kind: Kind,
    /// The reach of the current piece's start (see [`PieceBuf::reach`]).
    head: f64,
    /// Where the first deep stretch after the current piece starts, once the sweep has
    /// come to it.
    ahead: Option<f64>,
    /// The page X of the end of the last deep stretch or kept piece, or of the run's start:
    /// how far back a piece that starts now reaches.
    back: f64,
    /// The page X where the run ends.
    run_end: f64,
    /// The page X where the first deep stretch or seen stretch starts.
    first: Option<f64>,
    /// The engine's cuts ([`Horizon::set_cut`]), NaN where none.
    cuts: [f64; 2],
}

impl<'a> Pieces<'a> {
    /// Collects the pieces of a run from page X `start` to `end` (increasing) into `buf`.
    fn new(buf: &'a mut PieceBuf, start: f64, end: f64, cuts: [f64; 2]) -> Self {
        Pieces {
            cuts,
            buf,
            cur: None,
            significant: false,
            last_inner: false,
            kind: Kind::Visible,
            head: start,
            ahead: None,
            back: start,
            run_end: end,
            first: None,
        }
    }

    /// Notes that the line lies deeper than shallow (see [`PieceBuf::reach`]) over page X
    /// `[s, e]`, which comes after every stretch added so far.
    fn deep(&mut self, (s, e): (f64, f64)) {
        self.first.get_or_insert(s);
        if self.cur.is_some() && self.ahead.is_none() {
            self.ahead = Some(s);
        }
        if e > self.back {
            self.back = e;
        }
    }

    /// Adds the visible stretch from `a` to `b`; it continues the current piece if that
    /// ends at `a` (within [`JOIN_MM`]). `b_inner`: `b` is no vertex of the line, only a
    /// point on one of its segments, that a continuation may drop.
    fn add(&mut self, a: DVec2, b: DVec2, significant: bool, b_inner: bool, kind: Kind) {
        if a == b {
            return;
        }
        self.first.get_or_insert(a.x);
        let points = &mut self.buf.points;
        let mut replaceable = b_inner;
        if self.cur.is_some()
            && self.kind == kind
            && points.last().is_some_and(|l| l.distance(a) <= JOIN_MM)
        {
            self.ahead = None;
            match points.last_mut() {
                // A stretch that starts at an inner point runs on along its segment (past
                // the segment's end the point would be a vertex): `b` takes its place.
                Some(last) if self.last_inner && *last == a => *last = b,
                // Past a gap `b` stays, inner or not: the point before it may lie on the
                // segment before the vertex passed, and a chord from there that went on
                // along `b`'s segment would leave the vertex farther behind at each step
                // (8.7e-7 mm after five vertices of a nearly straight line at view 135,0).
                _ if self.last_inner => {
                    continue_past_gap(points, a, b);
                    replaceable = false;
                }
                _ => points.push(b),
            }
        } else {
            self.close(a.x);
            self.cur = Some(self.buf.points.len());
            self.kind = kind;
            self.head = if self.back < a.x { self.back } else { a.x };
            self.ahead = None;
            self.buf.points.push(a);
            self.buf.points.push(b);
        }
        self.last_inner = replaceable;
        self.significant |= significant;
    }

    /// Ends the current piece; `next`: the page X where whatever follows it starts.
    fn close(&mut self, next: f64) {
        if let Some(start) = self.cur.take() {
            let end = self.buf.points[self.buf.points.len() - 1].x;
            // One that ends at the cut is kept whatever: beyond the cut it may be seen.
            // (Within [`JOIN_MM`]: a line that crosses the cut next to a vertex meets it
            // in a segment too short to be drawn.)
            let near = |x: f64| self.cuts.iter().any(|&c| (x - c).abs() <= JOIN_MM);
            let at_cut = near(self.buf.points[start].x) || near(end);
            if self.buf.points.len() - start >= 2 && (self.significant || at_cut) {
                let tail = self.ahead.unwrap_or(next);
                self.buf.starts.push(start);
                self.buf.kinds.push(self.kind);
                self.buf.significant.push(self.significant);
                self.buf
                    .reach
                    .push([self.head, if tail > end { tail } else { end }]);
                // One kept only for the cut does not end a shallow stretch: it is most
                // often dropped again, and then the reach runs on over it, as the whole
                // line's would. (If the other side makes it seen, a later piece of this
                // run may claim to reach back over it: a stretch within the tolerance.)
                if end > self.back && self.significant {
                    self.back = end;
                }
            } else {
                self.buf.points.truncate(start);
            }
        }
        self.significant = false;
    }
}

/// [`Pieces::add`] where the piece ends at an inner point and the stretch from `a` to `b`
/// that continues it starts not there but a hair on (within [`JOIN_MM`]: a tie left out
/// between them, most often a slab an ulp wide). A vertex of the line can lie in that
/// hair, and the stretch then runs along the next segment: dropping the inner point for
/// `b`, as when the stretch starts at it, would cut across the corner (by 7 mm in the fuzz
/// finding `far-slanted-retrace`, where the chord then lay along a later part of the line,
/// which was drawn twice). So `a` takes the inner point's place, unless the chord from the
/// point before to `b` passes within [`JOIN_MM`] of the inner point (all on one segment):
/// then neither is needed.
#[cold]
#[inline(never)]
fn continue_past_gap(points: &mut Vec<DVec2>, a: DVec2, b: DVec2) {
    if let Some(inner) = points.pop() {
        let cut_across = points.last().is_none_or(|&before| {
            let (chord, to_inner) = (b - before, inner - before);
            let off = chord.perp_dot(to_inner).abs() / chord.length();
            // A chord of no length gives NaN: `a` is kept.
            off.is_nan() || off > JOIN_MM
        });
        if cut_across {
            points.push(a);
        }
    }
    points.push(b);
}

impl Drop for Pieces<'_> {
    fn drop(&mut self) {
        self.close(self.run_end);
        self.buf.run_reach = [self.first.unwrap_or(self.run_end), self.back];
    }
}

/// Records per block of [`Ahead`]'s summaries: a hidden line passes a block in one move
/// (see [`pass_blocks`]). A longer block is passed whole less often (a line ends in it,
/// or comes near a bound), a shorter one saves less per summary made. Of 8, 16, 32 and
/// 64, 16 took the fewest instructions on the smooth surface at 300² and the spiky and
/// noisy ones at 100².
const BLOCK: usize = 16;

/// The slabs after the cursor, the next one last, with a summary of every block of
/// [`BLOCK`] of them (counted from the far end): what a hidden line must clear to pass the
/// block in one move. A summary is made when first asked for, and forgotten when a record
/// is pushed to its block: the cursor moves most records to and fro once per line, and
/// only the blocks a hidden line reaches are asked for.
#[derive(Debug, Clone, Default)]
struct Ahead {
    recs: Vec<Rec>,
    /// `blocks[k]` sums up the records of `recs[k * BLOCK..]` that were there when it was
    /// made: a superset of those there now, so what it promises holds for them (its
    /// bounds are at least as tight).
    blocks: Vec<Option<Block>>,
}

/// What [`Ahead`] knows of one block of records.
#[derive(Debug, Clone, Copy)]
struct Block {
    /// Every record finite, slopes too (so of positive width), and ending where the one
    /// before it in the block (to its right on the page) starts: side by side over one
    /// interval of page X; and the block's first record (its rightmost) is no band of a
    /// slab whose other bands lie in the block before. (A slab of two bands within the
    /// block needs no test: its bands are disjoint, so no line lies above the lower bound
    /// of the one and below the upper bound of the other, as passing asks of the block's
    /// `lo_max` and `hi_min`. One whose other band is not in the block would be passed as
    /// a slab of one band.)
    plain: bool,
    /// The highest value of any lower bound, and the lowest of any upper bound, page mm.
    lo_max: f64,
    hi_min: f64,
    /// The largest `1 + slope²` of the lower bounds and of the upper bounds, as
    /// [`deeper_than`] computes it.
    lo_sec2: f64,
    hi_sec2: f64,
    /// The largest magnitude of any bound's end value: the scale of the bounds' rounding
    /// (see [`pass_blocks`]).
    mag: f64,
}

impl Block {
    fn of(r: &Rec) -> Block {
        let w = r.x1 - r.x0;
        let (sl, sh) = ((r.lo1 - r.lo0) / w, (r.hi1 - r.hi0) / w);
        let finite = [r.lo0, r.lo1, r.hi0, r.hi1, sl, sh]
            .iter()
            .all(|v| v.is_finite());
        Block {
            plain: finite,
            lo_max: if r.lo1 > r.lo0 { r.lo1 } else { r.lo0 },
            hi_min: if r.hi1 < r.hi0 { r.hi1 } else { r.hi0 },
            lo_sec2: 1.0 + sl * sl,
            hi_sec2: 1.0 + sh * sh,
            mag: largest_magnitude([r.lo0, r.lo1, r.hi0, r.hi1]),
        }
    }

    /// The summary of `recs` (in the order pushed), `below` the record before them.
    fn of_all(recs: &[Rec], below: Option<&Rec>) -> Block {
        let mut m = Block::of(&recs[0]);
        m.plain &= !below.is_some_and(|o| o.same_slab(&recs[0]));
        for w in recs.windows(2) {
            let b = Block::of(&w[1]);
            m.plain &= b.plain && w[0].x0 == w[1].x1;
            // Compared so that a NaN (in a block no longer plain) cannot matter.
            if b.lo_max > m.lo_max {
                m.lo_max = b.lo_max;
            }
            if b.hi_min < m.hi_min {
                m.hi_min = b.hi_min;
            }
            if b.lo_sec2 > m.lo_sec2 {
                m.lo_sec2 = b.lo_sec2;
            }
            if b.hi_sec2 > m.hi_sec2 {
                m.hi_sec2 = b.hi_sec2;
            }
            if b.mag > m.mag {
                m.mag = b.mag;
            }
        }
        m
    }
}

/// The largest of the magnitudes of `values` (0 for none); a NaN among them counts for
/// nothing (callers refuse non-finite values on their own).
fn largest_magnitude<const N: usize>(values: [f64; N]) -> f64 {
    values
        .iter()
        .fold(0.0, |m: f64, v| if v.abs() > m { v.abs() } else { m })
}

impl std::ops::Deref for Ahead {
    type Target = [Rec];
    fn deref(&self) -> &[Rec] {
        &self.recs
    }
}

impl FromIterator<Rec> for Ahead {
    /// The records in the order they are pushed: the far end first.
    fn from_iter<I: IntoIterator<Item = Rec>>(recs: I) -> Ahead {
        let mut ahead = Ahead::default();
        for r in recs {
            ahead.push(r);
        }
        ahead
    }
}

impl Ahead {
    fn push(&mut self, r: Rec) {
        if self.recs.len().is_multiple_of(BLOCK) {
            self.blocks.push(None);
        } else if let Some(b) = self.blocks.last_mut() {
            *b = None;
        }
        self.recs.push(r);
    }

    /// As pushing `recs` one by one.
    fn extend(&mut self, recs: impl Iterator<Item = Rec>) {
        let before = self.recs.len();
        self.recs.extend(recs);
        if self.recs.len() > before {
            if !before.is_multiple_of(BLOCK) {
                if let Some(b) = self.blocks.last_mut() {
                    *b = None;
                }
            }
            self.blocks.resize(self.recs.len().div_ceil(BLOCK), None);
        }
    }

    fn pop(&mut self) -> Option<Rec> {
        let r = self.recs.pop();
        self.blocks.truncate(self.recs.len().div_ceil(BLOCK));
        r
    }

    /// Removes the records from `keep` on, last first, as popping them one by one.
    fn drain_from(&mut self, keep: usize) -> std::iter::Rev<std::vec::Drain<'_, Rec>> {
        self.blocks.truncate(keep.div_ceil(BLOCK));
        self.recs.drain(keep..).rev()
    }

    /// Where the nearest block's records start (it holds `recs[from..]`).
    fn next_block(&self) -> Option<usize> {
        self.blocks.len().checked_sub(1).map(|k| k * BLOCK)
    }

    /// The summary of the nearest block, made if need be.
    fn summary(&mut self) -> Block {
        let k = self.blocks.len() - 1;
        let from = k * BLOCK;
        let (recs, blocks) = (&self.recs, &mut self.blocks);
        *blocks[k].get_or_insert_with(|| {
            Block::of_all(&recs[from..], from.checked_sub(1).map(|i| &recs[i]))
        })
    }
}

/// The hidden-line engine: the silhouette and the operations on it.
#[derive(Debug, Clone)]
pub struct Horizon {
    /// Visibility tolerance in page millimetres (see the module doc).
    tolerance: f64,
    /// How deep, page mm, a hidden stretch is still shallow ([`PieceBuf::reach`]).
    shallow: f64,
    /// Slabs before the cursor, in increasing X.
    left: Vec<Rec>,
    /// Slabs after the cursor, in decreasing X (the next one is `last()`).
    right: Ahead,
    /// The largest number of band records held at once.
    peak: usize,
    /// Buffers reused between merges.
    scratch: Scratch,
    /// The page X of the cuts beyond which other engines take over, one each side of
    /// the stripe of the page this engine is given, NaN where none ([`Horizon::set_cut`]).
    cuts: [f64; 2],
    /// The next segment identifier of this engine ([`Horizon::take_ids`]).
    next_id: u64,
    /// The lower and upper bound of each band of the slab being read, over the interval
    /// being merged. Kept out of [`Scratch`], which is moved in and out per merge.
    ends: Vec<(Ends, Ends)>,
    /// Whether the last strip piece lay inside the silhouette at every step: hidden pieces
    /// come in runs, so the next is tried with [`Horizon::hidden_whole`] first.
    hidden_last: bool,
}

/// Buffers of [`Horizon::merge_monotone`], kept to avoid allocating per interval.
#[derive(Debug, Clone, Default)]
struct Scratch {
    /// The bands of the slab being read.
    group: Vec<Rec>,
    /// Where to split the current interval.
    splits: Vec<f64>,
    /// The bands of a sub-interval, being assembled.
    bands: Vec<OutBand>,
    /// Exactly hidden parts of the current interval.
    hidden: Vec<(f64, f64)>,
    /// Parts of the current interval within the tolerance of a band.
    grown: Vec<(f64, f64)>,
    /// Parts of the current interval deeper inside a band than shallow.
    deep: Vec<(f64, f64)>,
    /// The line being processed, without repeated points.
    line: Vec<DVec2>,
    /// A right-to-left run, reversed.
    rev: Vec<DVec2>,
    /// The slab writer.
    emit: Emitter,
}

fn old_band(r: u32) -> OutBand {
    OutBand {
        lo: Src::Old { r, hi: false },
        hi: Src::Old { r, hi: true },
    }
}

impl Horizon {
    /// An empty silhouette with the given visibility tolerance in page millimetres.
    ///
    /// # Panics
    /// If `tolerance` is negative or not finite: the caller validates settings.
    pub fn new(tolerance: f64) -> Self {
        assert!(
            tolerance.is_finite() && tolerance >= 0.0,
            "tolerance must be a finite non-negative number of millimetres"
        );
        Horizon {
            tolerance,
            shallow: SHALLOW_TOLERANCES * tolerance,
            left: Vec::new(),
            right: Ahead::default(),
            peak: 0,
            scratch: Scratch::default(),
            ends: Vec::new(),
            hidden_last: true,
            cuts: [f64::NAN; 2],
            next_id: {
                static ENGINES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
                let n = ENGINES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                n.wrapping_mul(IDS_PER_ENGINE)
            },
        }
    }

    /// Reserves `n` identifiers for the segments of a line. They are compared for
    /// equality, and for age (the older of two equal bounds is kept), never for their
    /// values: each engine counts its own, in the order it is given its lines, so the
    /// output depends neither on their values nor on threads.
    fn take_ids(&mut self, n: usize) -> u64 {
        let id = self.next_id;
        self.next_id += n as u64;
        id
    }

    /// Declares that the lines this engine is given stop at page X `x`, where another
    /// engine takes them over: a piece with an end there (within [`JOIN_MM`]) is kept
    /// even where it is nowhere farther than the tolerance from the silhouette (it may be
    /// beyond the cut), marked in [`PieceBuf::significant`]; the caller joins it to what
    /// follows and decides. An engine given a stripe of the page has a cut each side.
    ///
    /// # Panics
    /// At a third cut.
    pub fn set_cut(&mut self, x: f64) {
        let slot = self.cuts.iter().position(|c| c.is_nan());
        self.cuts[slot.expect("at most two cuts an engine")] = x;
    }

    /// The visibility tolerance, page millimetres.
    pub fn tolerance(&self) -> f64 {
        self.tolerance
    }

    /// Sets how deep, page mm, a hidden stretch may lie inside the silhouette and still be
    /// shallow ([`PieceBuf::reach`]); [`SHALLOW_TOLERANCES`] tolerances unless set. Where
    /// the silhouette is known to be off by more than the tolerance, a caller sets the
    /// line's error plus that.
    ///
    /// # Panics
    /// If `depth` is negative or not finite.
    pub fn set_shallow(&mut self, depth: f64) {
        assert!(
            depth.is_finite() && depth >= 0.0,
            "shallow depth must be finite, >= 0"
        );
        self.shallow = depth;
    }

    /// How many band records the silhouette holds now (one per band per slab).
    pub fn breakpoints(&self) -> usize {
        self.left.len() + self.right.len()
    }

    /// The most band records the silhouette has held at once.
    pub fn peak_breakpoints(&self) -> usize {
        self.peak
    }

    /// The slabs as text, one band a line: for debugging.
    #[doc(hidden)]
    pub fn debug_dump(&self) -> String {
        self.left
            .iter()
            .chain(self.right.iter().rev())
            .map(|r| {
                format!(
                    "[{:?} {:?}] lo {:?}..{:?} #{} hi {:?}..{:?} #{}\n",
                    r.x0, r.x1, r.lo0, r.lo1, r.lo_id, r.hi0, r.hi1, r.hi_id
                )
            })
            .collect()
    }

    /// The covered intervals at page X `x`, sorted, merged where they overlap: what a
    /// point at `x` must lie outside of to be seen. For tests and diagnostics.
    pub fn covered_at(&self, x: f64) -> Vec<(f64, f64)> {
        let mut iv: Vec<(f64, f64)> = self
            .left
            .iter()
            .chain(self.right.iter().rev())
            .filter(|r| r.x0 <= x && x <= r.x1)
            .map(|r| (r.lo(x), r.hi(x)))
            .collect();
        union_intervals(&mut iv);
        iv
    }

    /// Tests `line` against the silhouette, returns its visible pieces (each a polyline of
    /// at least two points, in the direction of `line`), then adds `line` and the strip of
    /// surface between it and `anchor` to the silhouette.
    ///
    /// `line` is split into runs at non-finite points and where its page X turns; runs
    /// that go right to left are handled mirrored, vertical runs exactly. The points of a
    /// vertical run must come front to back. Where `anchor` is not defined, the line
    /// covers only itself.
    pub fn process(&mut self, line: &[DVec2], anchor: Option<&Anchor>) -> Vec<Vec<DVec2>> {
        let mut buf = PieceBuf::default();
        let anchors: Vec<&Anchor> = anchor.into_iter().collect();
        self.process_into(line, &anchors, &mut buf, None);
        buf.pieces().map(|p| p.to_vec()).collect()
    }

    /// [`Horizon::process`] with a list of anchors, appending the pieces to `out`. At each
    /// page X the strip reaches from the line to the first anchor defined there (so a
    /// piece can be joined to its neighbour piece, and to the line in front of both where
    /// the neighbour does not reach). Hidden pieces go to `hidden` if it is given
    /// (and are not computed otherwise).
    pub fn process_into(
        &mut self,
        line: &[DVec2],
        anchors: &[&Anchor],
        out: &mut PieceBuf,
        hidden: Option<&mut PieceBuf>,
    ) {
        self.process_with(line, anchors.iter().copied(), out, hidden);
    }

    /// [`Horizon::process_into`] with the anchors from an iterator, so that a caller that
    /// keeps its anchors elsewhere need not collect them into a slice for every line.
    ///
    /// # Panics
    /// If there are more than [`MAX_ANCHORS`] anchors.
    pub fn process_with<'b, 'c: 'b>(
        &mut self,
        line: &[DVec2],
        anchors: impl IntoIterator<Item = &'b Anchor<'c>>,
        out: &mut PieceBuf,
        mut hidden: Option<&mut PieceBuf>,
    ) {
        let unused = std::cell::Cell::new(0);
        let mut list = [(&[][..], 0u64, &unused); MAX_ANCHORS];
        let mut count = 0;
        for a in anchors {
            assert!(count < MAX_ANCHORS, "at most {MAX_ANCHORS} anchors");
            // An anchor is numbered when first seen, right after it is made: its segments
            // are older than the line's, as the engine's preference needs.
            if a.id.get() == NO_ID {
                a.id.set(self.take_ids(a.pts.len()));
            }
            list[count] = (&a.pts[..], a.id.get(), &a.hint);
            count += 1;
        }
        let anchors = &list[..count];
        // One segment that is not vertical, as most strip pieces of a wireframe are: one
        // run, itself, in one direction or the other, as the loop below would make it.
        if let [p, q] = *line {
            if p.is_finite() && q.is_finite() && p.x != q.x {
                if p.x < q.x {
                    self.merge_monotone(line, anchors, out, hidden);
                } else {
                    self.merge_backward(&[q, p], anchors, out, hidden);
                }
                out.line_reach = out.run_reach;
                self.peak = self.peak.max(self.breakpoints());
                return;
            }
        }
        let mut pts = std::mem::take(&mut self.scratch.line);
        let mut rev = std::mem::take(&mut self.scratch.rev);
        let first_of_call = out.starts.len();
        let mut line_reach: Option<[f64; 2]> = None;
        let mut i = 0;
        while i < line.len() {
            // One part between breaks, without repeated points.
            pts.clear();
            while i < line.len() && line[i].is_finite() {
                if pts.last() != Some(&line[i]) {
                    pts.push(line[i]);
                }
                i += 1;
            }
            i += 1;
            let mut r = 0;
            while r + 1 < pts.len() {
                let dir = (pts[r + 1].x - pts[r].x).total_cmp(&0.0);
                let mut e = r + 1;
                while e + 1 < pts.len() && (pts[e + 1].x - pts[e].x).total_cmp(&0.0) == dir {
                    e += 1;
                }
                let before = out.starts.len();
                let run = &pts[r..=e];
                match dir {
                    std::cmp::Ordering::Greater => {
                        self.merge_monotone(run, anchors, out, hidden.as_deref_mut())
                    }
                    std::cmp::Ordering::Less => {
                        rev.clear();
                        rev.extend(run.iter().rev());
                        self.merge_backward(&rev, anchors, out, hidden.as_deref_mut());
                    }
                    std::cmp::Ordering::Equal => {
                        let q = anchors.iter().find_map(|a| anchor_value(a.0, run[0].x));
                        self.merge_vertical(run, q, out, hidden.as_deref_mut());
                        out.run_reach = [run[0].x; 2];
                    }
                }
                // From the line's first point: the first run's; from its last: the last's.
                let first_reach = line_reach.map_or(out.run_reach[0], |r| r[0]);
                line_reach = Some([first_reach, out.run_reach[1]]);
                // Runs of one part share their end points: join pieces that meet there.
                if before > first_of_call && before < out.starts.len() {
                    let s0 = out.starts[before];
                    if out.points[s0 - 1] == out.points[s0]
                        && out.kinds[before - 1] == out.kinds[before]
                    {
                        out.points.remove(s0);
                        out.starts.remove(before);
                        out.kinds.remove(before);
                        let significant = out.significant.remove(before);
                        out.significant[before - 1] |= significant;
                        out.reach[before - 1][1] = out.reach.remove(before)[1];
                        for st in &mut out.starts[before..] {
                            *st -= 1;
                        }
                    }
                }
                r = e;
            }
        }
        self.scratch.line = pts;
        self.scratch.rev = rev;
        let own = |p: Option<&DVec2>| p.map_or(f64::NAN, |p| p.x);
        out.line_reach = line_reach.unwrap_or([own(line.first()), own(line.last())]);
        self.peak = self.peak.max(self.breakpoints());
    }

    /// Merges a run whose X strictly decreases, given `reversed` (its X increasing): its
    /// pieces and reaches come out turned back, along the run.
    fn merge_backward(
        &mut self,
        reversed: &[DVec2],
        anchors: &[AnchorIn],
        out: &mut PieceBuf,
        mut hidden: Option<&mut PieceBuf>,
    ) {
        let before = out.starts.len();
        let hidden_before = hidden.as_ref().map_or(0, |h| h.starts.len());
        self.merge_monotone(reversed, anchors, out, hidden.as_deref_mut());
        out.reverse_from(before);
        out.run_reach.reverse();
        if let Some(h) = hidden {
            h.reverse_from(hidden_before);
        }
    }

    /// Moves the cursor so that `left` holds exactly the records that end at or before `x`.
    fn seek(&mut self, x: f64) {
        // As popping the records one by one while they qualify, but moved in one block:
        // a line across the whole page moves every record.
        // (A NaN end moves neither way, as with the comparisons one at a time.)
        // Where the records at the top of `recs` that satisfy `moves` start.
        fn first_moved(recs: &[Rec], moves: impl Fn(&Rec) -> bool) -> usize {
            recs.iter().rposition(|r| !moves(r)).map_or(0, |i| i + 1)
        }
        // Most seeks move a record or two one way and none the other: an empty move costs
        // a drain's set-up and the summaries' bookkeeping for nothing.
        let keep = first_moved(&self.left, |r| r.x1 > x);
        if keep < self.left.len() {
            self.right.extend(self.left.drain(keep..).rev());
        }
        let keep = first_moved(&self.right, |r| r.x1 <= x);
        if keep < self.right.len() {
            self.left.extend(self.right.drain_from(keep));
        }
    }

    /// Merges a run whose X strictly increases.
    fn merge_monotone(
        &mut self,
        line: &[DVec2],
        anchors: &[AnchorIn],
        out: &mut PieceBuf,
        hidden_out: Option<&mut PieceBuf>,
    ) {
        let line_id = self.take_ids(line.len());
        let a = line[0].x;
        let b = line[line.len() - 1].x;
        self.seek(a);
        let tol = self.tolerance;
        let cuts = self.cuts;
        let mut ks = [0usize; MAX_ANCHORS];
        for (kn, an) in ks.iter_mut().zip(anchors) {
            let c = count_at_or_before(an.0, a, an.2.get());
            an.2.set(c);
            *kn = c.saturating_sub(1);
        }
        // The anchors with a segment, in order, with the page X they span: looked at in
        // every step of the sweep.
        let mut spans = [(0usize, 0.0f64, 0.0f64); MAX_ANCHORS];
        let mut n_spans = 0;
        for (n, an) in anchors.iter().enumerate() {
            if an.0.len() >= 2 {
                spans[n_spans] = (n, an.0[0].x, an.0[an.0.len() - 1].x);
                n_spans += 1;
            }
        }
        let spans = &spans[..n_spans];
        // A strip piece hidden whole, with its strip, changes nothing: told without
        // taking the slabs apart and writing them back as they were.
        let piece = line.len() == 2 && hidden_out.is_none();
        if piece && self.hidden_last && hidden_whole_on() {
            let mut deep = std::mem::take(&mut self.scratch.deep);
            deep.clear();
            let hidden = self.hidden_whole(line, anchors, spans, ks, &mut deep);
            if hidden {
                #[cfg(test)]
                HIDDEN_WHOLE.with(|c| c.set((true, c.get().1 + 1)));
                let mut pieces = Pieces::new(out, a, b, cuts);
                for &iv in &deep {
                    pieces.deep(iv);
                }
            }
            self.scratch.deep = deep;
            if hidden {
                return;
            }
        }
        // The sweep's line steps, and those of them inside the one band.
        let (mut line_steps, mut inside_steps) = (0usize, 0usize);
        let mut pieces = Pieces::new(out, a, b, cuts);
        let mut hidden_pieces = hidden_out.map(|h| Pieces::new(h, a, b, cuts));
        // Borrowed field by field, so the scratch buffers need not be moved out and back.
        let Horizon {
            left,
            right,
            scratch: sc,
            ends,
            ..
        } = self;
        let Scratch {
            group,
            splits,
            bands,
            hidden,
            grown,
            deep,
            emit,
            ..
        } = sc;
        let depth = self.shallow;
        emit.open = false;

        // The sweep starts at the start of the slab that holds `a`, so that a slab split
        // at `a` can be merged back if nothing changed there.
        let mut u = match right.last() {
            Some(r) if r.x0 < a => r.x0,
            _ => a,
        };
        let mut j = 0usize; // current segment of the line: line[j]..line[j+1]
        let mut group_end = f64::NEG_INFINITY; // end of the slab (or gap) being read
        let mut in_gap = true;
        let mut epoch = 0u64;
        // The values at the end of the last step of the line's segment and of the one
        // band's bounds, keyed by what they are a function of: the next step starts
        // there, and interpolating again would give the same bits.
        let mut line_at = (usize::MAX, f64::NAN, 0.0);
        let mut band_at = (u64::MAX, f64::NAN, 0.0, 0.0);
        // Up to which page X the anchor found by the last scan of the anchors holds.
        let (mut anchors_until, mut anchors_active) = (f64::NEG_INFINITY, None);

        loop {
            if u >= b && (in_gap || u >= group_end) {
                break;
            }
            if u >= group_end {
                // Zero-width slabs at u belong before whatever starts at u.
                if matches!(right.last(), Some(r) if r.x0 == r.x1 && r.x0 <= u) {
                    emit.flush(left);
                    while let Some(r) = right.last() {
                        if r.x0 == r.x1 && r.x0 <= u {
                            left.push(*r);
                            right.pop();
                        } else {
                            break;
                        }
                    }
                }
                group.clear();
                match right.last() {
                    Some(&first) if first.x0 <= u => {
                        while let Some(r) = right.last() {
                            if r.same_slab(&first) {
                                group.push(*r);
                                right.pop();
                            } else {
                                break;
                            }
                        }
                        in_gap = false;
                        group_end = first.x1;
                        epoch += 1;
                    }
                    Some(r) => {
                        in_gap = true;
                        group_end = r.x0;
                    }
                    None => {
                        in_gap = true;
                        group_end = f64::INFINITY;
                    }
                }
                if u >= b && in_gap {
                    break;
                }
            }
            let line_here = u >= a && u < b;
            line_steps += line_here as usize;

            // The next breakpoint: end of the slab or gap, next vertex of line or anchor.
            let mut v = group_end;
            if line_here {
                while line[j + 1].x <= u {
                    j += 1;
                }
                v = v.min(line[j + 1].x);
            } else if u < a {
                v = v.min(a);
            }
            // The first anchor defined over [u, v] joins the strip. Which one it is, and
            // its segment, change only at an anchor's vertex or first point: until the
            // next of those, the last scan's answer holds.
            let mut active: Option<usize> = None;
            if line_here {
                if u >= anchors_until {
                    (anchors_until, anchors_active) = active_anchor(anchors, spans, &mut ks, u);
                }
                active = anchors_active;
                v = v.min(anchors_until);
            }
            let anchor_here = active.is_some();
            let (anchor, anchor_id, k) = match active {
                Some(n) => (anchors[n].0, anchors[n].1, ks[n]),
                None => (&[][..], 0, 0),
            };
            debug_assert!(v > u, "sweep must advance: {u} -> {v}");

            let inputs = || Inputs {
                line,
                line_id,
                anchor,
                anchor_id,
                group,
                epoch,
            };
            if !line_here {
                if let [r] = group.as_slice() {
                    let ends = (r.lo(u), r.hi(u), r.lo(v), r.hi(v));
                    emit.push_one((u, v), (Lin::lo_of(r), Lin::hi_of(r)), ends, epoch, left);
                } else {
                    bands.clear();
                    bands.extend((0..group.len() as u32).map(old_band));
                    emit.push(u, v, bands, &inputs(), left);
                }
                u = v;
                continue;
            }

            let (pu, pv) = seg_ends(line, j, (u, v), &mut line_at);
            // The common cases in a dense wireframe, with one band and no hidden runs
            // wanted: the line (and its anchor) inside the band — nothing is visible and
            // nothing changes — or the line wholly beyond one bound with its anchor inside:
            // all of it is visible and it becomes that bound.
            if let ([r], None) = (group.as_slice(), hidden_pieces.as_ref()) {
                let (lu, hu) = if band_at.0 == epoch && band_at.1 == u {
                    (band_at.2, band_at.3)
                } else {
                    (r.lo(u), r.hi(u))
                };
                let (lv, hv) = (r.lo(v), r.hi(v));
                band_at = (epoch, v, lv, hv);
                let within = |a: f64, b: f64| lu <= a && a <= hu && lv <= b && b <= hv;
                // Without an anchor the line covers only itself: inside the band that
                // changes nothing, beyond it it is a band of its own (the general path).
                let (qu, qv) = if anchor_here {
                    (seg_at(anchor, k, u), seg_at(anchor, k, v))
                } else {
                    (0.0, 0.0)
                };
                let q_in = anchor_here && within(qu, qv);
                if (q_in || !anchor_here) && within(pu, pv) {
                    inside_steps += 1;
                    if let Some(iv) = deeper_than(r, depth, (u, v, pu, pv), (lu, lv, hu, hv)) {
                        pieces.deep(iv);
                    }
                    let (lo, hi) = (Lin::lo_of(r), Lin::hi_of(r));
                    emit.push_one((u, v), (lo, hi), (lu, hu, lv, hv), epoch, left);
                    u = v;
                    // Inside steps come in runs (most of a hidden line's steps): the
                    // steps that follow, while they are such steps too, in a loop of
                    // their own.
                    if inside_run_on() {
                        let mut at = Cursor {
                            u,
                            j,
                            group_end,
                            epoch,
                            line_at,
                            band_at,
                            anchor_at: (k, v, qv),
                            steps: 0,
                            tried: usize::MAX,
                            anchors: (anchors_until, anchors_active, ks),
                        };
                        inside_run(
                            (line, b),
                            (anchors, spans),
                            depth,
                            &mut at,
                            (group, right),
                            (emit, left, &mut pieces),
                        );
                        Cursor {
                            u,
                            j,
                            group_end,
                            epoch,
                            line_at,
                            band_at,
                            anchors: (anchors_until, anchors_active, ks),
                            ..
                        } = at;
                        line_steps += at.steps;
                        inside_steps += at.steps;
                    }
                    continue;
                }
                let w = r.x1 - r.x0;
                let v_is_vertex = v == line[j + 1].x;
                let at_u = DVec2::new(u, pu);
                let at_v = DVec2::new(v, pv);
                // These decide by the tolerance alone, not by rounding (see [`touch`]), to
                // stay cheap: with a tolerance below the rounding, a line within rounding of
                // the bound can become the bound here where the general path would keep the
                // old one. Nothing is cut here, so at worst a breakpoint that could have
                // merged stays.
                if q_in && pu < lu && pv < lv && clears(lu - pu, lv - pv, tol, (r.lo1 - r.lo0) / w)
                {
                    pieces.add(at_u, at_v, true, !v_is_vertex, Kind::Visible);
                    let lo = seg_lin(line, j, line_id);
                    emit.push_one((u, v), (lo, Lin::hi_of(r)), (pu, hu, pv, hv), epoch, left);
                    u = v;
                    continue;
                }
                if q_in && pu > hu && pv > hv && clears(pu - hu, pv - hv, tol, (r.hi1 - r.hi0) / w)
                {
                    pieces.add(at_u, at_v, true, !v_is_vertex, Kind::Underside);
                    let hi = seg_lin(line, j, line_id);
                    emit.push_one((u, v), (Lin::lo_of(r), hi), (lu, pu, lv, pv), epoch, left);
                    u = v;
                    continue;
                }
                // Beyond one bound and on it at one end, as the pieces and lines of a
                // wireframe strip start or end on the silhouette: what the general path
                // makes of it, without its buffers (see `one_side_step`). The anchor may
                // lie anywhere: rounding often puts it a hair outside the band it bounds
                // (118,629 such steps at 1000², 495,897 at `tanh(50*x)` 200²).
                if anchor_here
                    && ((pu <= lu && pv <= lv) || (pu >= hu && pv >= hv))
                    && one_side_on()
                {
                    let inp = inputs();
                    let step = one_side_step(
                        (r, &inp),
                        (u, v, pu, pv),
                        (lu, lv, hu, hv),
                        (qu, qv),
                        (j, k),
                        (tol, depth),
                    );
                    if let Some((seen, lo, hi)) = step {
                        if let Some((kind, significant)) = seen {
                            pieces.add(at_u, at_v, significant, !v_is_vertex, kind);
                        }
                        // The bounds' ends are their values at u and v, as `Lin::at`
                        // gives them: the one band is written as resolved already.
                        let (lo_lin, hi_lin) = (inp.lin(lo.0), inp.lin(hi.0));
                        let ends = (lo.2.u, hi.2.u, lo.2.v, hi.2.v);
                        emit.push_one((u, v), (lo_lin, hi_lin), ends, epoch, left);
                        u = v;
                        continue;
                    }
                }
            }
            general_step(
                &inputs(),
                (u, v, pu, pv),
                (j, anchor_here.then_some(k)),
                (tol, depth),
                (&mut pieces, hidden_pieces.as_mut()),
                (splits, ends, bands, hidden, grown, deep),
                (emit, left),
            );
            u = v;
        }
        emit.flush(left);
        if piece {
            self.hidden_last = line_steps == inside_steps;
        }
    }

    /// Whether the segment `line` (X increasing) lies inside the silhouette's one band at
    /// every step of [`Horizon::merge_monotone`]'s sweep, with its strip: then the sweep
    /// draws nothing and writes every slab back as it was. Also where the segment lies
    /// deeper than shallow, into `deep`, as the sweep would note it. Read only: `false`
    /// at the first step that the sweep would do otherwise, at a gap, or at a slab it
    /// might not write back as it was (of zero width, of more bands, with crossed bounds,
    /// or on the same segments as the slab before, which it would join) — the sweep then
    /// does it all.
    fn hidden_whole(
        &self,
        line: &[DVec2],
        anchors: &[AnchorIn],
        spans: &[(usize, f64, f64)],
        mut ks: [usize; MAX_ANCHORS],
        deep: &mut Vec<(f64, f64)>,
    ) -> bool {
        let (a, b) = (line[0].x, line[1].x);
        let right = &self.right;
        // The slab being read is `right[next]`; those after it are below it.
        let mut next = right.len();
        let mut u = match right.last() {
            Some(r) if r.x0 < a => r.x0,
            _ => a,
        };
        let mut group_end = f64::NEG_INFINITY;
        let (mut anchors_until, mut anchors_active) = (f64::NEG_INFINITY, None);
        // The values at the end of the last step, where the next one starts.
        let mut at_u: Option<(f64, f64, f64)> = None;
        loop {
            if u >= b && u >= group_end {
                return true;
            }
            if u >= group_end {
                match next.checked_sub(1).map(|n| &right[n]) {
                    Some(r) if r.x0 <= u => {
                        let joins = next < right.len() && {
                            let before = &right[next];
                            before.lo_id == r.lo_id && before.hi_id == r.hi_id
                        };
                        let more_bands = next >= 2 && right[next - 2].same_slab(r);
                        let crossed = r.hi0 < r.lo0 || r.hi1 < r.lo1;
                        if r.x0 == r.x1 || joins || more_bands || crossed {
                            return false;
                        }
                        next -= 1;
                        group_end = r.x1;
                        at_u = None;
                    }
                    // A gap: the segment is seen in it, unless it ends before it.
                    _ => return u >= b,
                }
            }
            let r = &right[next];
            let line_here = u >= a && u < b;
            let mut v = group_end;
            if line_here {
                v = v.min(b);
            } else if u < a {
                v = v.min(a);
            }
            if !line_here {
                u = v;
                continue;
            }
            if u >= anchors_until {
                (anchors_until, anchors_active) = active_anchor(anchors, spans, &mut ks, u);
            }
            v = v.min(anchors_until);
            let (pu, lu, hu) = at_u.unwrap_or_else(|| (seg_at(line, 0, u), r.lo(u), r.hi(u)));
            let (pv, lv, hv) = (seg_at(line, 0, v), r.lo(v), r.hi(v));
            at_u = Some((pv, lv, hv));
            let within = |p: f64, q: f64| lu <= p && p <= hu && lv <= q && q <= hv;
            let strip_within = anchors_active.is_none_or(|n: usize| {
                let (an, k) = (anchors[n].0, ks[n]);
                within(seg_at(an, k, u), seg_at(an, k, v))
            });
            if !(strip_within && within(pu, pv)) {
                return false;
            }
            if let Some(iv) = deeper_than(r, self.shallow, (u, v, pu, pv), (lu, lv, hu, hv)) {
                deep.push(iv);
            }
            u = v;
        }
    }

    /// Merges a vertical run at page X `points[0].x`, its points front to back.
    fn merge_vertical(
        &mut self,
        points: &[DVec2],
        anchor: Option<f64>,
        out: &mut PieceBuf,
        hidden_out: Option<&mut PieceBuf>,
    ) {
        let c = points[0].x;
        self.seek(c);
        // Split a slab that holds c inside it, so the zero-width slab can go between.
        if matches!(self.right.last(), Some(r) if r.x0 < c) {
            let first = *self.right.last().expect("checked");
            let mut group = Vec::new();
            while let Some(r) = self.right.last() {
                if r.same_slab(&first) {
                    group.push(*r);
                    self.right.pop();
                } else {
                    break;
                }
            }
            for r in &group {
                let (l, h) = (r.lo(c), r.hi(c));
                self.left.push(Rec {
                    x1: c,
                    lo1: l,
                    hi1: h,
                    ..*r
                });
            }
            for r in group.iter().rev() {
                let (l, h) = (r.lo(c), r.hi(c));
                self.right.push(Rec {
                    x0: c,
                    lo0: l,
                    hi0: h,
                    ..*r
                });
            }
        }
        // Covered at c: slabs ending at c (and zero-width ones at c), slabs starting at c.
        let mut cover: Vec<(f64, f64)> = Vec::new();
        let mut zero: Vec<(f64, f64)> = Vec::new();
        while let Some(r) = self.left.last() {
            if r.x0 == c && r.x1 == c {
                zero.push((r.lo0, r.hi0));
                self.left.pop();
            } else {
                break;
            }
        }
        // A band's bounds can cross by an ulp or two at a slab's end, where both were
        // interpolated (-8 above -7.999999999999999 in a fuzz input): covered is what lies
        // between them, whichever is above. Read as given, the interval split the run's
        // seen stretch in two that overlapped, and the piece repeated a point.
        let between = |a: f64, b: f64| if b < a { (b, a) } else { (a, b) };
        for r in self.left.iter().rev() {
            if r.x1 != c {
                break;
            }
            cover.push(between(r.lo1, r.hi1));
        }
        for r in self.right.iter().rev() {
            if r.x0 != c {
                break;
            }
            cover.push(between(r.lo0, r.hi0));
        }
        let tol = self.tolerance;
        // Hidden is what lies in a band of the slabs at c, somewhere deeper than the
        // tolerance (as for monotone runs, so that a run along a bound is a tie). The
        // zero-width slabs are earlier vertical lines (and their strips, seen edge-on): a
        // run along one retraces it, a tie as well.
        let (solid, deep) = if hidden_out.is_some() {
            let mut solid = cover.clone();
            union_intervals(&mut solid);
            let deep: Vec<(f64, f64)> = solid
                .iter()
                .filter(|&&(l, h)| l + tol < h - tol)
                .map(|&(l, h)| (l + tol, h - tol))
                .collect();
            (solid, deep)
        } else {
            (Vec::new(), Vec::new())
        };
        cover.extend_from_slice(&zero);
        union_intervals(&mut cover);

        let expanded: Vec<(f64, f64)> = cover.iter().map(|&(l, h)| (l - tol, h + tol)).collect();
        // A vertical run is wholly on one side of a cut: nothing of it goes on beyond.
        let mut pieces = Pieces::new(out, c, c, [f64::NAN; 2]);
        let mut hidden_pieces = hidden_out.map(|h| Pieces::new(h, c, c, [f64::NAN; 2]));
        let lowest = cover.iter().map(|c| c.1).fold(f64::NEG_INFINITY, f64::max);
        let (mut hlo, mut hhi) = (points[0].y, points[0].y);
        for w in points.windows(2) {
            let (y0, y1) = (w[0].y, w[1].y);
            // Outside the run's own earlier part: beyond its hull, in the direction of travel.
            let (s0, s1) = if y1 > y0 {
                (y0.max(hhi), y1)
            } else {
                (y0.min(hlo), y1)
            };
            // Within the hull the run goes back over itself: a tie, neither seen nor hidden
            // (as a monotone run that turns back runs along the bound its way there made).
            if (y1 > y0 && s1 > s0) || (y1 < y0 && s1 < s0) {
                for (a, b) in outside_1d(s0, s1, &cover) {
                    let significant = !outside_1d(a, b, &expanded).is_empty();
                    let kind = if a.min(b) >= lowest && !cover.is_empty() {
                        Kind::Underside
                    } else {
                        Kind::Visible
                    };
                    pieces.add(DVec2::new(c, a), DVec2::new(c, b), significant, false, kind);
                }
                if let Some(hp) = hidden_pieces.as_mut() {
                    for (a, b) in inside_1d(s0, s1, &solid) {
                        let (l, h) = if a < b { (a, b) } else { (b, a) };
                        let significant = deep.iter().any(|&(dl, dh)| l < dh && h > dl);
                        let (pa, pb) = (DVec2::new(c, a), DVec2::new(c, b));
                        hp.add(pa, pb, significant, false, Kind::Hidden);
                    }
                }
            }
            hlo = hlo.min(y1);
            hhi = hhi.max(y1);
        }
        if let Some(q) = anchor {
            hlo = hlo.min(q);
            hhi = hhi.max(q);
        }
        zero.push((hlo, hhi));
        union_intervals(&mut zero);
        let ids = self.take_ids(2 * zero.len());
        for (n, (lo, hi)) in zero.into_iter().enumerate() {
            self.left.push(Rec {
                x0: c,
                x1: c,
                lo0: lo,
                lo1: lo,
                hi0: hi,
                hi1: hi,
                lo_id: ids + 2 * n as u64,
                hi_id: ids + 2 * n as u64 + 1,
            });
        }
    }
}

/// Which anchor joins the strip from page X `u` on, by its place in `anchors` (the first
/// defined there, if any), and up to which page X that holds: the next vertex or first
/// point of any anchor in `spans`. Moves `ks[n]` on to anchor n's segment at `u`.
// Always inlined: left to the compiler it was a call from the sweep's loop, 2.5 % of all
// instructions at `tanh(50*x)` 200².
#[inline(always)]
fn active_anchor(
    anchors: &[AnchorIn],
    spans: &[(usize, f64, f64)],
    ks: &mut [usize; MAX_ANCHORS],
    u: f64,
) -> (f64, Option<usize>) {
    let (mut next, mut active) = (f64::INFINITY, None);
    for &(n, first, last) in spans {
        let an = anchors[n].0;
        if first <= u && u < last {
            let kn = &mut ks[n];
            while an[*kn + 1].x <= u {
                *kn += 1;
            }
            next = next.min(an[*kn + 1].x);
            if active.is_none() && an[*kn].y.is_finite() && an[*kn + 1].y.is_finite() {
                active = Some(n);
            }
        } else if first > u {
            next = next.min(first);
        }
    }
    (next, active)
}

/// Where the sweep of [`Horizon::merge_monotone`] stands, as [`inside_run`] takes it on
/// and hands it back: the page X reached, the line's segment, the end of the slab read,
/// its epoch, the values kept of the last step's end (the line's, the band's), the steps
/// the run took, and the anchors as the last scan found them. (Copied in and out: taken
/// by reference, the sweep's own variables would live in memory all through its loop.)
struct Cursor {
    u: f64,
    j: usize,
    group_end: f64,
    epoch: u64,
    line_at: (usize, f64, f64),
    band_at: (u64, f64, f64, f64),
    /// The anchor's value at the last step's end, keyed as `line_at` (the run's own: the
    /// sweep does not keep it).
    anchor_at: (usize, f64, f64),
    steps: usize,
    /// Where the block [`pass_blocks`] last tried starts.
    tried: usize,
    /// Up to which page X the anchor found by the last scan holds, that anchor, and each
    /// anchor's segment there (see [`active_anchor`]).
    anchors: (f64, Option<usize>, [usize; MAX_ANCHORS]),
}

/// The steps of [`Horizon::merge_monotone`]'s sweep after an inside step, taken here for
/// as long as they are inside steps too: the line (which ends at page X `b`) and its
/// anchor, if one is found there, inside the one band of a slab, nothing of the line
/// seen, nothing of the silhouette changed. Each is the sweep's own step, in the same
/// order on the same values: the next slab read where the last ends (one band, of
/// positive width), the anchors scanned again at an anchor's vertex, the line's segment
/// moved on, the deep stretch noted, the slab written back. At the start of a slab it
/// first tries to pass whole blocks of slabs ([`pass_blocks`]). At the first step that is
/// not such a step, or that might not be, the run stops before it and the sweep takes it
/// (the values kept for it are those the sweep would keep). Out of the sweep's loop, whose
/// every other kind of step it would otherwise carry along (over a quarter of the steps
/// of a dense wireframe at 1000² are inside steps, nine in ten of a noisy surface's).
#[inline(never)]
fn inside_run(
    (line, b): (&[DVec2], f64),
    (anchors, spans): (&[AnchorIn], &[(usize, f64, f64)]),
    depth: f64,
    at: &mut Cursor,
    (group, right): (&mut Vec<Rec>, &mut Ahead),
    (emit, left, pieces): (&mut Emitter, &mut Vec<Rec>, &mut Pieces),
) {
    loop {
        let u = at.u;
        if u >= b {
            return;
        }
        if u >= at.group_end {
            if block_pass_on()
                && pass_blocks(
                    (line, b),
                    (anchors, spans),
                    depth,
                    at,
                    right,
                    (emit, left, pieces),
                )
            {
                continue;
            }
            // Only a slab of one band and positive width that starts here; anything else
            // the sweep reads itself.
            let n = right.len();
            let Some(&first) = right.last() else {
                return;
            };
            if !(first.x0 <= u && first.x0 != first.x1)
                || (n >= 2 && right[n - 2].same_slab(&first))
            {
                return;
            }
            right.pop();
            group.clear();
            group.push(first);
            at.group_end = first.x1;
            at.epoch += 1;
        }
        // The anchor as the sweep finds it: scanned again at an anchor's vertex. The value
        // kept of it belongs to one anchor's segment; another anchor can have the same
        // segment number.
        let (until, active, ks) = &mut at.anchors;
        if u >= *until {
            let was = *active;
            (*until, *active) = active_anchor(anchors, spans, ks, u);
            if *active != was {
                at.anchor_at = (usize::MAX, f64::NAN, 0.0);
            }
        }
        let (until, active, ks) = at.anchors;
        let (anchor, k, anchor_here) = match active {
            Some(n) => (anchors[n].0, ks[n], true),
            None => (&[][..], 0, false),
        };
        let r = group[0];
        let mut j = at.j;
        while line[j + 1].x <= u {
            j += 1;
        }
        at.j = j;
        let v = at.group_end.min(line[j + 1].x).min(until);
        debug_assert!(v > u, "sweep must advance: {u} -> {v}");
        let (pu, pv) = seg_ends(line, j, (u, v), &mut at.line_at);
        let (lu, hu) = if at.band_at.0 == at.epoch && at.band_at.1 == u {
            (at.band_at.2, at.band_at.3)
        } else {
            (r.lo(u), r.hi(u))
        };
        let (lv, hv) = (r.lo(v), r.hi(v));
        at.band_at = (at.epoch, v, lv, hv);
        let within = |a: f64, b: f64| lu <= a && a <= hu && lv <= b && b <= hv;
        let q_in = anchor_here && {
            let (qu, qv) = seg_ends(anchor, k, (u, v), &mut at.anchor_at);
            within(qu, qv)
        };
        if !((q_in || !anchor_here) && within(pu, pv)) {
            return;
        }
        at.steps += 1;
        if let Some(iv) = deeper_than(&r, depth, (u, v, pu, pv), (lu, lv, hu, hv)) {
            pieces.deep(iv);
        }
        let (lo, hi) = (Lin::lo_of(&r), Lin::hi_of(&r));
        emit.push_one((u, v), (lo, hi), (lu, hu, lv, hv), at.epoch, left);
        at.u = v;
    }
}

/// The lowest and the highest value of the polyline `pts` (X strictly increasing) at
/// page X `u`, at `v` and at its vertices between, the largest magnitude of the
/// vertices of the segments from `u` to `v` (the far ends of the first and the last
/// included: interpolation's rounding scales with them), and the segment that holds `v`
/// from the left; the search starts at segment `j` (at or before `u`'s). `None` if a
/// point of those segments is not finite (a break in an anchor).
fn range_over(pts: &[DVec2], mut j: usize, u: f64, v: f64) -> Option<(f64, f64, f64, usize)> {
    while pts[j + 1].x <= u {
        j += 1;
    }
    let finite = |p: DVec2| p.y.is_finite();
    if !finite(pts[j]) || !finite(pts[j + 1]) {
        return None;
    }
    let at_u = seg_at(pts, j, u);
    let (mut lo, mut hi) = (at_u, at_u);
    let first = pts[j].y;
    while pts[j + 1].x < v {
        j += 1;
        let y = pts[j].y;
        if !finite(pts[j + 1]) {
            return None;
        }
        if y < lo {
            lo = y;
        }
        if y > hi {
            hi = y;
        }
    }
    let at_v = seg_at(pts, j, v);
    if at_v < lo {
        lo = at_v;
    }
    if at_v > hi {
        hi = at_v;
    }
    Some((lo, hi, largest_magnitude([first, lo, hi, pts[j + 1].y]), j))
}

/// [`inside_run`] at the start of a slab (page X `at.u`): passes the slabs ahead a block
/// at a time — the rest of the nearest block, then whole ones ([`Ahead`]) — while the line
/// and its anchor lie inside their one band with room to spare, deeper than `depth`. It
/// writes them back and notes the deep stretch as the run's steps would, one step per
/// slab vertex, on the same values: the slabs as they were, one deep stretch from where
/// it starts to where it stops. "Room to spare" is margin beyond rounding: the lowest
/// upper bound of the block less the highest value of the line must exceed the depth
/// and [`TOUCH_MM`] or 64 ulps of the largest value interpolated from, and so on, so that
/// every step of the run would find the same. (`lerp` stays within its two end values
/// unless its parameter rounds to 1 short of the end; then it is within half an ulp of
/// their difference. So the scale is that of every end value it reads: the bounds' ends,
/// and the vertices of the line's and the anchor's segments, the far ends of the first
/// and the last too. Taken from the values at the steps alone, a segment from a vertex at
/// 1e15 mm would go by unseen.) It passes nothing where the anchor found there starts,
/// ends or breaks, or another one starts or ends, within the block, nor where the line
/// ends. Returns whether it passed any slab; the values kept of the last step, and the
/// last scan of the anchors, are then spent.
fn pass_blocks(
    (line, b): (&[DVec2], f64),
    (anchors, spans): (&[AnchorIn], &[(usize, f64, f64)]),
    depth: f64,
    at: &mut Cursor,
    right: &mut Ahead,
    (emit, left, pieces): (&mut Emitter, &mut Vec<Rec>, &mut Pieces),
) -> bool {
    let mut passed = false;
    while let Some(from) = right.next_block() {
        // A block is tried once: the rest of it, tried again slab by slab, would cost
        // more than it can save.
        if at.tried == from {
            break;
        }
        at.tried = from;
        let u = at.u;
        let x1 = right[from].x1;
        if right[right.len() - 1].x0 != u || x1 > b {
            break;
        }
        let blk = right.summary();
        if !blk.plain {
            break;
        }
        let Some((pmin, pmax, pmag, j)) = range_over(line, at.j, u, x1) else {
            break;
        };
        // The anchor over [u, x1], as `active_anchor` finds it at every step: the first
        // whose points span all of it without a break, after only anchors that span none
        // of it; or none at all.
        let mut q = None;
        let mut qmag = 0.0;
        let mut clear = true;
        for &(n, first, last) in spans {
            if x1 <= first || u >= last {
                continue;
            }
            clear = first <= u && x1 <= last;
            if clear {
                match range_over(anchors[n].0, at.anchors.2[n], u, x1) {
                    Some((qmin, qmax, m, _)) => (q, qmag) = (Some((qmin, qmax)), m),
                    None => clear = false,
                }
            }
            break;
        }
        if !clear {
            break;
        }
        let (qmin, qmax) = q.unwrap_or((pmin, pmax));
        let scale = largest_magnitude([blk.mag, pmag, qmag]);
        let e = TOUCH_MM + 64.0 * f64::EPSILON * scale;
        let (lo_top, hi_bottom) = (blk.lo_max + e, blk.hi_min - e);
        let (above, below) = ((pmin - e) - lo_top, hi_bottom - (pmax + e));
        let dd = depth * depth;
        let deep = above > 0.0
            && below > 0.0
            && above * above > dd * blk.lo_sec2
            && below * below > dd * blk.hi_sec2;
        let anchor_inside = q.is_none() || (qmin - e >= lo_top && qmax + e <= hi_bottom);
        if !(deep && anchor_inside) {
            break;
        }
        while right.len() > from {
            let r = right.pop().expect("the block's records");
            at.epoch += 1;
            at.steps += 1;
            let ends = (r.lo0, r.hi0, r.lo1, r.hi1);
            emit.push_one(
                (r.x0, r.x1),
                (Lin::lo_of(&r), Lin::hi_of(&r)),
                ends,
                at.epoch,
                left,
            );
        }
        pieces.deep((u, x1));
        #[cfg(test)]
        PASSED.with(|c| c.set(c.get() + 1));
        at.u = x1;
        at.group_end = x1;
        at.j = j;
        passed = true;
    }
    if passed {
        // Interpolating again gives the same bits as the values the steps would keep,
        // and the anchors scanned again where the passing stopped are those the sweep
        // would find there.
        at.line_at = (usize::MAX, f64::NAN, 0.0);
        at.anchor_at = (usize::MAX, f64::NAN, 0.0);
        at.anchors.0 = f64::NEG_INFINITY;
    }
    passed
}

#[cfg(test)]
thread_local! {
    /// Tests turn [`pass_blocks`] off to hold it to the inside runs' own steps, and count
    /// how often it is asked.
    static BLOCK_PASS: std::cell::Cell<(bool, usize)> = const { std::cell::Cell::new((true, 0)) };
    /// How many times [`pass_blocks`] passed a block (or the rest of one).
    static PASSED: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// Whether inside runs may pass blocks of slabs ([`pass_blocks`]; always, but in tests
/// that turn it off).
#[inline]
fn block_pass_on() -> bool {
    #[cfg(test)]
    return switched_on(&BLOCK_PASS);
    #[cfg(not(test))]
    true
}

#[cfg(test)]
thread_local! {
    /// Tests turn [`inside_run`] off to hold it to the sweep's own steps, and count how
    /// often it is entered.
    static INSIDE_RUN: std::cell::Cell<(bool, usize)> = const { std::cell::Cell::new((true, 0)) };
}

/// Whether the sweep may hand its inside steps to [`inside_run`] (always, but in tests
/// that turn it off).
#[inline]
fn inside_run_on() -> bool {
    #[cfg(test)]
    return switched_on(&INSIDE_RUN);
    #[cfg(not(test))]
    true
}

/// Whether the fast path under the test switch `switch` is on, counting the times it is
/// asked while on (tests only: outside them every fast path is always on).
#[cfg(test)]
fn switched_on(switch: &'static std::thread::LocalKey<std::cell::Cell<(bool, usize)>>) -> bool {
    switch.with(|c| {
        let (on, n) = c.get();
        c.set((on, n + usize::from(on)));
        on
    })
}

/// The buffers of [`general_step`], the engine's own: where to split the interval, the
/// bands' ends over it, the bands being assembled, and the hidden, grown and deep parts
/// of the line (see [`Scratch`]).
type GeneralScratch<'a> = (
    &'a mut Vec<f64>,
    &'a mut Vec<(Ends, Ends)>,
    &'a mut Vec<OutBand>,
    &'a mut Vec<(f64, f64)>,
    &'a mut Vec<(f64, f64)>,
    &'a mut Vec<(f64, f64)>,
);

/// One step of the sweep of [`Horizon::merge_monotone`] by its general path: segment `j`
/// of the line, `(u, v, pu, pv)`, against every band of the slab (`inputs.group`), with
/// segment `k` of the anchor if one is defined there. Kept out of the sweep's loop, which
/// the common one-band steps take without it.
#[inline(never)]
fn general_step(
    inputs: &Inputs,
    (u, v, pu, pv): (f64, f64, f64, f64),
    (j, anchor_k): (usize, Option<usize>),
    (tol, depth): (f64, f64),
    (pieces, hidden_pieces): (&mut Pieces, Option<&mut Pieces>),
    (splits, ends, bands, hidden, grown, deep): GeneralScratch,
    (emit, left): (&mut Emitter, &mut Vec<Rec>),
) {
    let (line, anchor, group) = (inputs.line, inputs.anchor, inputs.group);
    let anchor_here = anchor_k.is_some();
    let k = anchor_k.unwrap_or(0);
    // Split [u, v] where the line or the anchor crosses a bound or each other, so
    // that the order of everything is fixed inside each sub-interval. Only where
    // they are apart by more than rounding at both ends: a "crossing" of two
    // copies of one segment is rounding, and would only cut the slab in two.
    splits.clear();
    // `na`, `nb`: the rounding scales of the two (see [`noise`]), looked at only
    // when the sign changes.
    let cross = |splits: &mut Vec<f64>, du: f64, dv: f64, na: f64, nb: f64| {
        if (du < 0.0 && dv > 0.0) || (du > 0.0 && dv < 0.0) {
            let t = touch(na, nb);
            if du.abs() > t && dv.abs() > t {
                let x = crossing(u, v, du, dv);
                if x > u && x < v {
                    splits.push(x);
                }
            }
        }
    };
    // Everything here over [u, v], with its rounding scale.
    let x_per_w = (if u.abs() > v.abs() { u.abs() } else { v.abs() }) / (v - u);
    let pe = Ends::new(pu, pv, x_per_w);
    let qe = if anchor_here {
        Ends::new(seg_at(anchor, k, u), seg_at(anchor, k, v), x_per_w)
    } else {
        pe
    };
    ends.clear();
    for r in group.iter() {
        let (le, he) = (
            Ends::new(r.lo(u), r.lo(v), x_per_w),
            Ends::new(r.hi(u), r.hi(v), x_per_w),
        );
        ends.push((le, he));
        for b in [le, he] {
            cross(splits, pu - b.u, pv - b.v, pe.n, b.n);
            if anchor_here {
                cross(splits, qe.u - b.u, qe.v - b.v, qe.n, b.n);
            }
        }
    }
    if anchor_here {
        cross(splits, pu - qe.u, pv - qe.v, pe.n, qe.n);
    }
    // What of the line is seen, against the bands grown by the tolerance or, where
    // that is more, by rounding.
    let v_is_vertex = v == line[j + 1].x;
    visible_in(
        (u, v, pu, pv, v_is_vertex),
        group,
        (tol, pe, ends),
        (pieces, hidden_pieces),
        hidden,
        grown,
        (deep, depth),
    );

    if splits.len() > 1 {
        splits.sort_by(f64::total_cmp);
        splits.dedup();
    }
    splits.push(v);

    let mut s = u;
    for &t in splits.iter() {
        if t <= s {
            continue;
        }
        let m = 0.5 * (s + t);
        let pm = seg_at(line, j, m);
        // Each bound of the new band: its source, value at m, and over [u, v].
        let mut lo = (Src::Line(j as u32), pm, pe);
        let mut hi = lo;
        if anchor_here {
            let qm = seg_at(anchor, k, m);
            // Equal within rounding: the anchor (the older segment) is the lower
            // bound, whichever side rounding put it on.
            if qm < pm || qe.same(&pe) {
                lo = (Src::Anchor(k as u32), qm, qe);
            } else {
                hi = (Src::Anchor(k as u32), qm, qe);
            }
        }
        bands.clear();
        let mut placed = false;
        for (r, (rec, &(le, he))) in group.iter().zip(ends.iter()).enumerate() {
            let (lm, hm) = (rec.lo(m), rec.hi(m));
            let old = old_band(r as u32);
            if hm < lo.1 - touch(he.n, lo.2.n) {
                bands.push(old);
            } else if lm > hi.1 + touch(le.n, hi.2.n) {
                if !placed {
                    bands.push(OutBand { lo: lo.0, hi: hi.0 });
                    placed = true;
                }
                bands.push(old);
            } else {
                // One band.
                (lo, hi) = united((lo, hi), old, (lm, le, hm, he), inputs);
            }
        }
        if !placed {
            bands.push(OutBand { lo: lo.0, hi: hi.0 });
        }
        emit.push(s, t, bands, inputs, left);
        s = t;
    }
}

/// Finds the visible stretches of the line segment `(u, v, pu, pv, v_is_vertex)` — from
/// `(u, pu)` to `(v, pv)`, where `v` is or is not a vertex of the line — against the
/// bands of `group` and adds them to `pieces`. `pe` is the segment and `ends` are the
/// bands' bounds over `[u, v]`, with their rounding scales (see [`grow_by`]).
fn visible_in(
    (u, v, pu, pv, v_is_vertex): (f64, f64, f64, f64, bool),
    group: &[Rec],
    (tol, pe, ends): (f64, Ends, &[(Ends, Ends)]),
    (pieces, hidden_pieces): (&mut Pieces, Option<&mut Pieces>),
    hidden: &mut Vec<(f64, f64)>,
    grown: &mut Vec<(f64, f64)>,
    (deep, depth): (&mut Vec<(f64, f64)>, f64),
) {
    let at = |x: f64| DVec2::new(x, lerp(u, v, pu, pv, x));
    if group.is_empty() {
        pieces.add(at(u), at(v), true, !v_is_vertex, Kind::Visible);
        return;
    }
    // Exactly hidden: inside some band, bounds included.
    hidden.clear();
    grown.clear();
    deep.clear();
    for (r, &(le, he)) in group.iter().zip(ends) {
        let (lu, lv, hu, hv) = (le.u, le.v, he.u, he.v);
        if let Some(iv) = inside(u, v, pu - hu, pv - hv, lu - pu, lv - pv) {
            hidden.push(iv);
            if let Some(d) = deeper_than(r, depth, (u, v, pu, pv), (lu, lv, hu, hv)) {
                deep.push(d);
            }
        }
        // Grown by the tolerance, perpendicular to each bound.
        let (el, eh) = grow_by(r, tol, pe.n, (le.n, he.n));
        if let Some(iv) = inside(u, v, pu - hu - eh, pv - hv - eh, lu - el - pu, lv - el - pv) {
            grown.push(iv);
        }
    }
    union_intervals(hidden);
    union_intervals(grown);
    union_intervals(deep);
    // Deep stretches lie inside hidden ones, so each comes wholly before or after a seen
    // stretch: told to `pieces` in order along the line.
    let mut deep_iter = deep.iter().copied().peekable();
    let mut s = u;
    for &(hs, he) in hidden.iter().chain(std::iter::once(&(v, v))) {
        while let Some(d) = deep_iter.next_if(|d| d.0 < s) {
            pieces.deep(d);
        }
        if hs > s {
            // A visible stretch [s, hs]: significant if it leaves the grown bands; the
            // underside if it is below every band (page Y grows downward).
            let significant = !covers(grown, s, hs);
            let m = 0.5 * (s + hs);
            let pm = lerp(u, v, pu, pv, m);
            // A stretch wholly within the tolerance that runs along the nearest bound (a
            // tie) is not seen: which side of the bound rounding put it on must not decide
            // whether it is drawn. One that crosses the bound at an angle is the approach
            // to an exact crossing and belongs to the piece it leads to. A line equal to
            // a bound within rounding all over the interval is a tie whatever the slopes:
            // the silhouette may have kept that bound for it (or for a line along it).
            if !significant
                && (runs_along(group, (u, v, pu, pv), m, pm)
                    || ends.iter().any(|(lo, hi)| pe.same(lo) || pe.same(hi)))
            {
                s = s.max(he);
                continue;
            }
            let kind = if group.iter().all(|r| pm > r.hi(m)) {
                Kind::Underside
            } else {
                Kind::Visible
            };
            pieces.add(at(s), at(hs), significant, hs == v && !v_is_vertex, kind);
        }
        s = s.max(he);
    }
    deep_iter.for_each(|d| pieces.deep(d));
    if let Some(hp) = hidden_pieces {
        // Hidden stretches, drawn only if somewhere deeper inside than the tolerance, so a
        // line lying on the silhouette is not drawn again as hidden.
        for &(hs, he) in hidden.iter() {
            if he > hs {
                let deep = group.iter().zip(ends).any(|(r, &(lo, hi))| {
                    let (el, eh) = grow_by(r, tol, pe.n, (lo.n, hi.n));
                    let (lu, lv, hu, hv) = (r.lo(hs), r.lo(he), r.hi(hs), r.hi(he));
                    let (ps, pe) = (lerp(u, v, pu, pv, hs), lerp(u, v, pu, pv, he));
                    let (a0, a1) = (ps - (hu - eh), pe - (hv - eh));
                    let (b0, b1) = ((lu + el) - ps, (lv + el) - pe);
                    // Deeper than the tolerance, strictly: for linear functions that is so
                    // at the middle of where both are <= 0 unless one is 0 all along there,
                    // as on a bound with tolerance 0 (a line along its own way there).
                    inside(hs, he, a0, a1, b0, b1).is_some_and(|(s, e)| {
                        let m = 0.5 * (s + e);
                        lerp(hs, he, a0, a1, m) < 0.0 && lerp(hs, he, b0, b1, m) < 0.0
                    })
                });
                hp.add(at(hs), at(he), deep, he == v && !v_is_vertex, Kind::Hidden);
            }
        }
    }
}

#[cfg(test)]
thread_local! {
    /// Tests turn [`one_side_step`] off to hold it to the general path, and count how
    /// often it is tried.
    static ONE_SIDE: std::cell::Cell<(bool, usize)> = const { std::cell::Cell::new((true, 0)) };
}

#[cfg(test)]
thread_local! {
    /// Tests turn [`Horizon::hidden_whole`] off to hold it to the sweep, and count the
    /// strip pieces it settles.
    static HIDDEN_WHOLE: std::cell::Cell<(bool, usize)> =
        const { std::cell::Cell::new((true, 0)) };
}

/// Whether a strip piece may be tried with [`Horizon::hidden_whole`] (always, but in tests
/// that turn it off).
#[inline]
fn hidden_whole_on() -> bool {
    #[cfg(test)]
    return HIDDEN_WHOLE.with(|c| c.get().0);
    #[cfg(not(test))]
    true
}

/// Whether the sweep may try [`one_side_step`] (always, but in tests that turn it off).
#[inline]
fn one_side_on() -> bool {
    #[cfg(test)]
    return switched_on(&ONE_SIDE);
    #[cfg(not(test))]
    true
}

/// One step of the sweep over the one band `r` of the slab being read (`inp.group`), for
/// a line segment `(u, v, pu, pv)` that lies beyond one bound or on it at both ends
/// (bounds `(lu, lv, hu, hv)` over `[u, v]`), segment `j` of the line, with its anchor's
/// segment `k` (values `(qu, qv)`): what the line is seen as there — all of `[u, v]`, of
/// a kind, significant unless it stays within the tolerance of the bound, or nothing if
/// it is a tie — and the bounds of the one band the step makes, their ends those the
/// step was given, exactly as the general path of [`Horizon::merge_monotone`] decides
/// them ([`visible_in`], and the union by [`united`]); or `None` where that path might
/// decide anything else (a crossing to split at, a stretch hidden or deep, two bands),
/// to leave the step to it. Such steps, a line that starts or ends on the silhouette and
/// leaves it or runs along it, are a quarter of the steps of a dense wireframe (1000²).
#[inline]
fn one_side_step(
    (r, inp): (&Rec, &Inputs),
    (u, v, pu, pv): (f64, f64, f64, f64),
    (lu, lv, hu, hv): (f64, f64, f64, f64),
    (qu, qv): (f64, f64),
    (j, k): (usize, usize),
    (tol, depth): (f64, f64),
) -> Option<(Option<Seen>, Bound, Bound)> {
    // Nothing crosses anything (the general path splits only where the signs change).
    let changes = |du: f64, dv: f64| (du < 0.0 && dv > 0.0) || (du > 0.0 && dv < 0.0);
    if changes(pu - lu, pv - lv)
        || changes(pu - hu, pv - hv)
        || changes(qu - lu, qv - lv)
        || changes(qu - hu, qv - hv)
        || changes(pu - qu, pv - qv)
    {
        return None;
    }
    let x_per_w = (if u.abs() > v.abs() { u.abs() } else { v.abs() }) / (v - u);
    let pe = Ends::new(pu, pv, x_per_w);
    let qe = Ends::new(qu, qv, x_per_w);
    let (le, he) = (Ends::new(lu, lv, x_per_w), Ends::new(hu, hv, x_per_w));
    // Hidden at an end at most: seen over all of [u, v]. (Never deep there either: a
    // line on or beyond a bound at both ends is nowhere deeper inside than a depth >= 0,
    // the engine's, over a stretch of positive length, which is what `deeper_than` asks.)
    if let Some((s, e)) = inside(u, v, pu - hu, pv - hv, lu - pu, lv - pv) {
        if !(s == e && (s == u || s == v)) {
            return None;
        }
    }
    debug_assert!(deeper_than(r, depth, (u, v, pu, pv), (lu, lv, hu, hv)).is_none());
    // Within the grown band all over is a tie, or a stretch too faint to draw. Only the
    // bound the line is beyond is grown: the other, grown too, is beyond it still.
    let w = r.x1 - r.x0;
    let beyond_lo = pu <= lu && pv <= lv && pu <= hu && pv <= hv;
    let beyond_hi = pu >= hu && pv >= hv && pu >= lu && pv >= lv;
    if !(beyond_lo || beyond_hi) {
        // A band whose bounds rounding has put the wrong way round.
        return None;
    }
    let grown = if beyond_lo {
        let el = grow(tol, (r.lo1 - r.lo0) / w, pe.n, le.n);
        debug_assert_eq!(
            el.to_bits(),
            grow_by(r, tol, pe.n, (le.n, he.n)).0.to_bits()
        );
        nonpositive(u, v, lu - el - pu, lv - el - pv)
    } else {
        let eh = grow(tol, (r.hi1 - r.hi0) / w, pe.n, he.n);
        debug_assert_eq!(
            eh.to_bits(),
            grow_by(r, tol, pe.n, (le.n, he.n)).1.to_bits()
        );
        nonpositive(u, v, pu - hu - eh, pv - hv - eh)
    };
    // The other bound's part of the general path's grown interval, where it is finite,
    // is all of [u, v]; where it is not, that one is empty, and seen there as here.
    debug_assert!(
        covers(grown.as_slice(), u, v) || {
            let (el, eh) = grow_by(r, tol, pe.n, (le.n, he.n));
            let general = inside(u, v, pu - hu - eh, pv - hv - eh, lu - el - pu, lv - el - pv);
            !covers(general.as_slice(), u, v)
        }
    );
    // Within the grown band all over, the line is not significant there, and not seen at
    // all if it runs along the bound or is it within rounding (a tie), as `visible_in`
    // decides it for the one stretch `[u, v]`.
    let significant = !covers(grown.as_slice(), u, v);
    let m = 0.5 * (u + v);
    let pm_line = lerp(u, v, pu, pv, m);
    let tie = !significant
        && (runs_along(std::slice::from_ref(r), (u, v, pu, pv), m, pm_line)
            || pe.same(&le)
            || pe.same(&he));
    let kind = if pm_line > r.hi(m) {
        Kind::Underside
    } else {
        Kind::Visible
    };
    let seen = (!tie).then_some((kind, significant));
    let (pm, qm) = (seg_at(inp.line, j, m), seg_at(inp.anchor, k, m));
    let on_line = (Src::Line(j as u32), pm, pe);
    let on_anchor = (Src::Anchor(k as u32), qm, qe);
    let (lo, hi) = if qm < pm || qe.same(&pe) {
        (on_anchor, on_line)
    } else {
        (on_line, on_anchor)
    };
    let (lm, hm) = (r.lo(m), r.hi(m));
    if hm < lo.1 - touch(he.n, lo.2.n) || lm > hi.1 + touch(le.n, hi.2.n) {
        return None;
    }
    let (lo, hi) = united((lo, hi), old_band(0), (lm, le, hm, he), inp);
    Some((seen, lo, hi))
}

/// A bound of a band being assembled: its source, its value at the middle of the
/// sub-interval, and its ends over the interval being merged.
type Bound = (Src, f64, Ends);

/// How a stretch of a line is seen: its kind, and whether it is significant (gets farther
/// than the tolerance from the silhouette).
type Seen = (Kind, bool);

/// The bounds of the union of the new band `(lo, hi)` with band `old` of the slab, which
/// overlaps it (values `lm`, `hm` at the middle, ends `le`, `he`): the outer bound of
/// each side. Bounds equal within rounding all over the interval keep the oldest
/// segment, whatever the order rounding gave them here, so the next slab, where it may
/// be the other way round, makes the same choice and the two can merge. (Only all over:
/// where they part by more, the union must keep the outer one.)
#[inline]
fn united(
    (mut lo, mut hi): (Bound, Bound),
    old: OutBand,
    (lm, le, hm, he): (f64, Ends, f64, Ends),
    inp: &Inputs,
) -> (Bound, Bound) {
    let older = |a: Src, b: Src| inp.id(a) < inp.id(b);
    let replace_lo = if le.same(&lo.2) {
        older(old.lo, lo.0)
    } else {
        lm < lo.1
    };
    if replace_lo {
        lo = (old.lo, lm, le);
    }
    let replace_hi = if he.same(&hi.2) {
        older(old.hi, hi.0)
    } else {
        hm > hi.1
    };
    if replace_hi {
        hi = (old.hi, hm, he);
    }
    (lo, hi)
}

/// Where the line segment `(u, v, pu, pv)` lies inside band `r` (bounds `(lu, lv, hu, hv)`
/// over `[u, v]`) deeper than `depth` mm, perpendicular to either bound; `None` where it
/// nowhere does over a stretch of positive length.
// Always inlined: left to the compiler it was a call on every inside step. Inlined, the
// whole process took 0.8 % fewer instructions (smooth 300²) and 2.5 % fewer (spiky 100²),
// 0.1 % more at `tanh(50*x)` 200² (cachegrind, one thread).
#[inline(always)]
fn deeper_than(
    r: &Rec,
    depth: f64,
    (u, v, pu, pv): (f64, f64, f64, f64),
    (lu, lv, hu, hv): (f64, f64, f64, f64),
) -> Option<(f64, f64)> {
    let w = r.x1 - r.x0;
    let (sl, sh) = ((r.lo1 - r.lo0) / w, (r.hi1 - r.hi0) / w);
    // Deep at both ends, the common case inside a dense wireframe, is deep all over (the
    // points deep in a band form an interval): told by squares, without roots.
    let (d2l, d2h) = (
        depth * depth * (1.0 + sl * sl),
        depth * depth * (1.0 + sh * sh),
    );
    let (au, av, bu, bv) = (pu - lu, pv - lv, hu - pu, hv - pv);
    let positive = au > 0.0 && av > 0.0 && bu > 0.0 && bv > 0.0;
    if positive && au * au > d2l && av * av > d2l && bu * bu > d2h && bv * bv > d2h {
        return Some((u, v));
    }
    let (dl, dh) = (depth * secant(sl), depth * secant(sh));
    inside(
        u,
        v,
        pu - (hu - dh),
        pv - (hv - dh),
        (lu + dl) - pu,
        (lv + dl) - pv,
    )
    .filter(|&(s, e)| e > s)
}

/// How far, vertically, the lower and the upper bound of `r` are grown (or shrunk) for
/// the tolerance `tol`: `tol` perpendicular to the bound, but at least twice as far as a
/// line of rounding scale `np` can be from it and still be equal to it (see [`touch`]),
/// given the bounds' rounding scales `(nl, nh)`. The silhouette may have kept an older
/// bound in place of one within rounding of it (a tie), and a line along that one is
/// within rounding of it in turn: it must not count as seen either.
#[inline]
fn grow_by(r: &Rec, tol: f64, np: f64, (nl, nh): (f64, f64)) -> (f64, f64) {
    let w = r.x1 - r.x0;
    (
        grow(tol, (r.lo1 - r.lo0) / w, np, nl),
        grow(tol, (r.hi1 - r.hi0) / w, np, nh),
    )
}

/// One bound's part of [`grow_by`]: a bound of slope `s` and rounding scale `nb`.
#[inline]
fn grow(tol: f64, s: f64, np: f64, nb: f64) -> f64 {
    let e = tol * secant(s);
    let t = 2.0 * touch(np, nb);
    // Compared, not `max`ed: a NaN tolerance stays NaN rather than being swallowed.
    if t > e {
        t
    } else {
        e
    }
}

/// Slopes closer than this (page mm per mm) are parallel: a tie. Rounding gives ties a
/// slope difference near 1e−16; a crossing at 0.0001° already has 2e−6.
pub const TIE_SLOPE: f64 = 1e-6;

/// Whether the line segment `(u, v, pu, pv)` runs along the bound nearest to it at `m`.
fn runs_along(group: &[Rec], (u, v, pu, pv): (f64, f64, f64, f64), m: f64, pm: f64) -> bool {
    let slope = (pv - pu) / (v - u);
    let mut best = (f64::INFINITY, 0.0);
    for r in group {
        let w = r.x1 - r.x0;
        for (val, sl) in [
            (r.lo(m), (r.lo1 - r.lo0) / w),
            (r.hi(m), (r.hi1 - r.hi0) / w),
        ] {
            let d = (pm - val).abs();
            if d < best.0 {
                best = (d, sl);
            }
        }
    }
    (slope - best.1).abs() < TIE_SLOPE
}

/// Whether either vertical gap `gu`, `gv` (page mm) to a bound of slope `s` exceeds the
/// tolerance `tol` measured perpendicular to the bound: `gu > e || gv > e` with
/// `e = tol * secant(s)`, bit for bit, but without the square root where a gap exceeds
/// `tol * (1 + |s|)`, which is never less than `e` as rounded (√(1 + s²) ≤ 1 + |s|, with
/// room to spare above rounding unless |s| is below 1e−15, where both round to 1; the
/// bound is used only for |s| < [`CHEAP_SLOPE`], where `1 + |s|` rounds by an ulp at
/// most). In a dense wireframe most lines that leave the silhouette leave it by far more
/// than the tolerance.
#[inline]
fn clears(gu: f64, gv: f64, tol: f64, s: f64) -> bool {
    if s.abs() < CHEAP_SLOPE {
        let bound = tol * (1.0 + s.abs());
        if gu > bound || gv > bound {
            return true;
        }
    }
    let e = tol * secant(s);
    gu > e || gv > e
}

/// Slopes (page mm per mm) below which [`clears`] tries its bound without a root first.
const CHEAP_SLOPE: f64 = 1e8;

/// √(1 + s²): how much farther, vertically, a line of slope `s` is than perpendicularly.
#[inline]
fn secant(s: f64) -> f64 {
    if s.abs() < 1e150 {
        (1.0 + s * s).sqrt()
    } else {
        s.abs()
    }
}

/// The sub-interval of `[u, v]` where both linear functions (given by their end values)
/// are `<= 0`.
#[inline]
fn inside(u: f64, v: f64, au: f64, av: f64, bu: f64, bv: f64) -> Option<(f64, f64)> {
    let (a0, a1) = nonpositive(u, v, au, av)?;
    let (b0, b1) = nonpositive(u, v, bu, bv)?;
    let (s, e) = (a0.max(b0), a1.min(b1));
    (s <= e).then_some((s, e))
}

/// Whether the sorted, disjoint intervals `iv` cover all of `[s, e]`.
fn covers(iv: &[(f64, f64)], s: f64, e: f64) -> bool {
    let mut at = s;
    for &(a, b) in iv {
        if a > at {
            return false;
        }
        at = at.max(b);
        if at >= e {
            return true;
        }
    }
    at >= e
}

/// Sorts intervals and merges those that overlap or touch.
fn union_intervals(iv: &mut Vec<(f64, f64)>) {
    if iv.len() <= 1 {
        return;
    }
    iv.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Merged in place: `w` is the last interval kept (the buffers are reused per merge).
    let mut w = 0;
    for r in 1..iv.len() {
        let (a, b) = iv[r];
        if a <= iv[w].1 {
            iv[w].1 = iv[w].1.max(b);
        } else {
            w += 1;
            iv[w] = (a, b);
        }
    }
    iv.truncate(w + 1);
}

/// The parts of the 1-D segment from `s0` to `s1` (either direction) outside the sorted,
/// disjoint closed intervals `cover`, in the order of travel.
fn outside_1d(s0: f64, s1: f64, cover: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let (lo, hi) = if s0 <= s1 { (s0, s1) } else { (s1, s0) };
    let mut out = Vec::new();
    let mut at = lo;
    for &(a, b) in cover {
        if b < at {
            continue;
        }
        if a >= hi {
            break;
        }
        if a > at {
            out.push((at, a));
        }
        at = at.max(b);
    }
    if at < hi {
        out.push((at, hi));
    }
    if s0 > s1 {
        out.reverse();
        for p in &mut out {
            *p = (p.1, p.0);
        }
    }
    out
}

/// The parts of the 1-D segment from `s0` to `s1` (either direction) inside the sorted,
/// disjoint closed intervals `cover`, of positive length, in the order of travel.
fn inside_1d(s0: f64, s1: f64, cover: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let (lo, hi) = if s0 <= s1 { (s0, s1) } else { (s1, s0) };
    let mut out: Vec<(f64, f64)> = Vec::new();
    for &(a, b) in cover {
        // Compared, not `max`/`min`ed, so that a NaN bound drops the interval.
        let (x, y) = (if a > lo { a } else { lo }, if b < hi { b } else { hi });
        if a <= hi && b >= lo && x < y {
            out.push((x, y));
        }
    }
    if s0 > s1 {
        out.reverse();
        for p in &mut out {
            *p = (p.1, p.0);
        }
    }
    out
}

/// The value of an anchor at `x`, if it is defined there.
fn anchor_value(anchor: &[DVec2], x: f64) -> Option<f64> {
    if anchor.len() < 2 || x < anchor[0].x || x > anchor[anchor.len() - 1].x {
        return None;
    }
    let j = anchor.partition_point(|p| p.x < x);
    // At a vertex the vertex itself answers: the segment before it may be a break.
    if j < anchor.len() && anchor[j].x == x && anchor[j].y.is_finite() {
        return Some(anchor[j].y);
    }
    let j = j.max(1);
    let (p, q) = (anchor[j - 1], anchor[j]);
    let y = lerp(p.x, q.x, p.y, q.y, x);
    (p.y.is_finite() && q.y.is_finite()).then_some(y)
}

/// How many of `pts` (strictly increasing in X) lie at or before page X `x`: the
/// `partition_point` of `p.x <= x`, found by stepping from `hint` (the answer last time)
/// when it is near. The pieces of a strip come in page order, each searching the long
/// line in front of it a little farther on than the one before.
fn count_at_or_before(pts: &[DVec2], x: f64, hint: usize) -> usize {
    /// Steps from the hint before a binary search takes over.
    const NEAR: usize = 8;
    let n = pts.len();
    let mut c = hint.min(n);
    for _ in 0..NEAR {
        if c < n && pts[c].x <= x {
            c += 1;
        } else if c > 0 && x < pts[c - 1].x {
            c -= 1;
        } else {
            return c;
        }
    }
    pts.partition_point(|p| p.x <= x)
}

/// A line prepared to be the anchor of later lines: the surface joins them, so the strip
/// between a line and its anchor is covered.
///
/// Its points have strictly increasing page X; a point with a NaN Y marks a break (the
/// segments on both sides of it are undefined), so holes in the anchor stay open.
#[derive(Debug, Clone)]
pub struct Anchor<'a> {
    /// Borrowed when the line is already finite and strictly increasing in X.
    pts: Points<'a>,
    /// Identifier of its first segment, given by the first engine that sees the anchor
    /// ([`Horizon::take_ids`]); [`NO_ID`] until then.
    id: std::cell::Cell<u64>,
    /// Where the last search in `pts` ended ([`count_at_or_before`]): a hint, never
    /// part of what the anchor is.
    hint: std::cell::Cell<usize>,
}

impl<'a> Anchor<'a> {
    /// Prepares `line` (non-finite points are breaks). `None` if its finite points are
    /// not strictly monotone in page X (a vertical line, for one): such a line joins no
    /// strip.
    pub fn new(line: &'a [DVec2]) -> Option<Anchor<'a>> {
        // A strip piece, one segment: a million of them at grid 1000. Kept in place, not
        // on the heap, and decided here as the general tests below would.
        if let &[a, b] = line {
            if a.is_finite() && b.is_finite() && a.x != b.x {
                return Some(Anchor {
                    id: std::cell::Cell::new(NO_ID),
                    pts: if a.x < b.x {
                        Points::Borrowed(line)
                    } else {
                        Points::Pair([b, a])
                    },
                    hint: Default::default(),
                });
            }
        }
        if line.len() >= 2
            && line.windows(2).all(|w| w[1].x > w[0].x && w[1].is_finite())
            && line[0].is_finite()
        {
            return Some(Anchor {
                id: std::cell::Cell::new(NO_ID),
                pts: Points::Borrowed(line),
                hint: Default::default(),
            });
        }
        // A finite line that runs right to left (a strip piece, say): what the general
        // loop below would make of it is the line reversed.
        if line.len() >= 2
            && line.windows(2).all(|w| w[1].x < w[0].x && w[1].is_finite())
            && line[0].is_finite()
        {
            return Some(Anchor {
                id: std::cell::Cell::new(NO_ID),
                pts: Points::Owned(line.iter().rev().copied().collect()),
                hint: Default::default(),
            });
        }
        // The runs of finite points (repeats dropped); a run of one point is a lone point
        // with no segment on either side, so it joins nothing and is left out.
        let mut runs: Vec<Vec<DVec2>> = vec![Vec::new()];
        for p in line {
            let run = runs.last_mut().expect("never empty");
            if !p.is_finite() {
                if !run.is_empty() {
                    runs.push(Vec::new());
                }
                continue;
            }
            // Repeats dropped, and so is a point at the page X of the one before (a step
            // too short for page X to tell its ends apart, where a traced curve is
            // steepest): a step of no width covers nothing, and kept it would leave the
            // whole line joining no strip.
            if run.last().is_none_or(|l| l.x != p.x) {
                run.push(*p);
            }
        }
        let mut pts: Vec<DVec2> = Vec::with_capacity(line.len());
        for run in runs.iter().filter(|r| r.len() >= 2) {
            let mut run = &run[..];
            if let Some(&last) = pts.last() {
                // The break needs a page X strictly between the runs. Two runs that meet
                // at one page X across it, or an ulp apart (a curve traced to either side
                // of a pole, so closely that both ends round to about the same X), have
                // none: the second starts after its first segment, or the whole line
                // would join no strip at all, and the surface between it and its
                // neighbours would be left out of the silhouette.
                let between = |a: f64, b: f64| {
                    let m = 0.5 * (a + b);
                    (a < m && m < b) || (b < m && m < a)
                };
                while run.len() >= 2 && !between(last.x, run[0].x) {
                    run = &run[1..];
                }
                if run.len() < 2 {
                    continue;
                }
                pts.push(DVec2::new(0.5 * (last.x + run[0].x), f64::NAN));
            }
            pts.extend_from_slice(run);
        }
        if pts.len() < 2 {
            return None;
        }
        if pts[pts.len() - 1].x < pts[0].x {
            pts.reverse();
        }
        pts.windows(2).all(|w| w[1].x > w[0].x).then(|| Anchor {
            id: std::cell::Cell::new(NO_ID),
            pts: Points::Owned(pts),
            hint: Default::default(),
        })
    }
}

impl PartialEq for Anchor<'_> {
    /// The same points and identifiers; the search hint is not compared.
    fn eq(&self, o: &Self) -> bool {
        self.pts == o.pts && self.id.get() == o.id.get()
    }
}

/// The points of an [`Anchor`].
#[derive(Debug, Clone, PartialEq)]
enum Points<'a> {
    Borrowed(&'a [DVec2]),
    Pair([DVec2; 2]),
    Owned(Vec<DVec2>),
}

impl std::ops::Deref for Points<'_> {
    type Target = [DVec2];
    fn deref(&self) -> &[DVec2] {
        match self {
            Points::Borrowed(p) => p,
            Points::Pair(p) => p,
            Points::Owned(p) => p,
        }
    }
}

/// A bound as the straight segment it lies on, with that segment's identifier.
#[derive(Debug, Clone, Copy, Default)]
struct Lin {
    x0: f64,
    v0: f64,
    x1: f64,
    v1: f64,
    id: u64,
}

impl Lin {
    fn at(&self, x: f64) -> f64 {
        lerp(self.x0, self.x1, self.v0, self.v1, x)
    }

    /// The lower bound of `r`.
    fn lo_of(r: &Rec) -> Lin {
        Lin {
            x0: r.x0,
            v0: r.lo0,
            x1: r.x1,
            v1: r.lo1,
            id: r.lo_id,
        }
    }

    /// The upper bound of `r`.
    fn hi_of(r: &Rec) -> Lin {
        Lin {
            x0: r.x0,
            v0: r.hi0,
            x1: r.x1,
            v1: r.hi1,
            id: r.hi_id,
        }
    }
}

impl Inputs<'_> {
    fn lin(&self, s: Src) -> Lin {
        match s {
            Src::Old { r, hi } => {
                let rec = &self.group[r as usize];
                if hi {
                    Lin::hi_of(rec)
                } else {
                    Lin::lo_of(rec)
                }
            }
            Src::Line(j) => seg_lin(self.line, j as usize, self.line_id),
            Src::Anchor(j) => seg_lin(self.anchor, j as usize, self.anchor_id),
        }
    }
}

fn seg_lin(pts: &[DVec2], j: usize, base: u64) -> Lin {
    let (a, b) = (pts[j], pts[j + 1]);
    Lin {
        x0: a.x,
        v0: a.y,
        x1: b.x,
        v1: b.y,
        id: base + j as u64,
    }
}

/// Writes merged slabs to the left of the cursor, joining a slab to the one before it when
/// every bound continues the same straight segment. The values at a slab's right end are
/// computed only when it is written, from the segments its bounds lie on.
#[derive(Debug, Clone, Default)]
struct Emitter {
    x0: f64,
    x1: f64,
    /// Per band: its lower and upper bound, and their values at x0 (one array, so a new
    /// slab costs one push per band).
    bands: Vec<(Lin, Lin, f64, f64)>,
    /// The epoch of the inputs `bands` were last resolved from.
    epoch: u64,
    open: bool,
    /// The open slab's one band's values at `x1`, where the caller of
    /// [`Emitter::push_one`] had them already: what `flush` would interpolate.
    end: Option<(f64, f64)>,
}

impl Emitter {
    /// [`Emitter::push`] of one band whose bounds the caller resolved already: `lo` and
    /// `hi`, with their values at `s` and at `t` as [`Lin::at`] gives them, from inputs of
    /// `epoch`. The common steps of a sweep are one band: this spares resolving its
    /// sources again and interpolating at both ends.
    fn push_one(
        &mut self,
        (s, t): (f64, f64),
        (lo, hi): (Lin, Lin),
        (lo_s, hi_s, lo_t, hi_t): (f64, f64, f64, f64),
        epoch: u64,
        left: &mut Vec<Rec>,
    ) {
        if self.open
            && self.x1 == s
            && self.bands.len() == 1
            && self.bands[0].0.id == lo.id
            && self.bands[0].1.id == hi.id
        {
            self.x1 = t;
            // As in `push`; within one epoch the copies are identical, so the values at
            // `t` are theirs either way.
            if epoch != self.epoch {
                self.epoch = epoch;
                self.bands[0].0 = lo;
                self.bands[0].1 = hi;
            }
            self.end = Some((lo_t, hi_t));
            return;
        }
        self.flush(left);
        self.open = true;
        self.epoch = epoch;
        self.x0 = s;
        self.x1 = t;
        self.bands.clear();
        self.bands.push((lo, hi, lo_s, hi_s));
        self.end = Some((lo_t, hi_t));
    }

    fn push(&mut self, s: f64, t: f64, bands: &[OutBand], inp: &Inputs, left: &mut Vec<Rec>) {
        if bands.is_empty() {
            self.flush(left);
            return;
        }
        let same = self.open
            && self.x1 == s
            && self.bands.len() == bands.len()
            && self
                .bands
                .iter()
                .zip(bands)
                .all(|(a, b)| a.0.id == inp.id(b.lo) && a.1.id == inp.id(b.hi));
        if same {
            // Grown by a push without end values: `flush` interpolates them.
            self.end = None;
            self.x1 = t;
            // Same segments; within one epoch the copies are identical, and across epochs
            // the latest copy's ends are nearest to t (an old slab's own ends give its
            // stored values exactly).
            if inp.epoch != self.epoch {
                self.epoch = inp.epoch;
                for (ob, b) in self.bands.iter_mut().zip(bands) {
                    ob.0 = inp.lin(b.lo);
                    ob.1 = inp.lin(b.hi);
                }
            }
            return;
        }
        self.flush(left);
        self.open = true;
        self.epoch = inp.epoch;
        self.x0 = s;
        self.x1 = t;
        self.bands.clear();
        for b in bands {
            let (lo, hi) = (inp.lin(b.lo), inp.lin(b.hi));
            self.bands.push((lo, hi, lo.at(s), hi.at(s)));
        }
    }

    fn flush(&mut self, left: &mut Vec<Rec>) {
        if !self.open {
            return;
        }
        self.open = false;
        let (x0, x1) = (self.x0, self.x1);
        let rec = |(lo, hi, lo0, hi0): (Lin, Lin, f64, f64), (lo1, hi1): (f64, f64)| Rec {
            x0,
            x1,
            lo0,
            lo1,
            // Bounds that cross by rounding at an exact crossing are made equal.
            hi0: if hi0 < lo0 { lo0 } else { hi0 },
            hi1: if hi1 < lo1 { lo1 } else { hi1 },
            lo_id: lo.id,
            hi_id: hi.id,
        };
        let at_x1 = |lo: &Lin, hi: &Lin| (lo.at(x1), hi.at(x1));
        match (self.end.take(), &self.bands[..]) {
            // One band with its end values known, the common slab.
            (Some(end), &[band]) => left.push(rec(band, end)),
            (end, bands) => {
                for &band in bands {
                    left.push(rec(band, end.unwrap_or_else(|| at_x1(&band.0, &band.1))));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pl(pts: &[(f64, f64)]) -> Vec<DVec2> {
        pts.iter().map(|&(x, y)| DVec2::new(x, y)).collect()
    }

    /// Processes `line` anchored to `anchor` (if any), returning the pieces as tuples.
    fn run(
        h: &mut Horizon,
        line: &[(f64, f64)],
        anchor: Option<&[(f64, f64)]>,
    ) -> Vec<Vec<(f64, f64)>> {
        let pts = anchor.map(pl);
        let a = pts.as_deref().and_then(Anchor::new);
        h.process(&pl(line), a.as_ref())
            .into_iter()
            .map(|p| p.into_iter().map(|v| (v.x, v.y)).collect())
            .collect()
    }

    #[test]
    fn a_continuation_past_a_gap_keeps_the_corner_it_turns() {
        let before = DVec2::new(0.0, 0.0);
        let inner = DVec2::new(7.0, 7.0 - 1e-12);
        // Past the vertex (7, 7), on the next segment toward (172000, 0).
        let (a, b) = (DVec2::new(7.0 + 1e-12, 7.0), DVec2::new(100.0, 6.996));
        let mut points = vec![before, inner];
        continue_past_gap(&mut points, a, b);
        assert_eq!(points, [before, a, b]);
        // All on one segment: the chord passes through the inner point, which goes.
        let (a, b) = (DVec2::new(7.0 + 1e-12, 7.0 + 1e-12), DVec2::new(9.0, 9.0));
        let mut points = vec![before, inner];
        continue_past_gap(&mut points, a, b);
        assert_eq!(points, [before, b]);
    }

    fn close(a: &[Vec<(f64, f64)>], b: &[Vec<(f64, f64)>]) -> bool {
        a.len() == b.len()
            && a.iter().zip(b).all(|(p, q)| {
                p.len() == q.len()
                    && p.iter()
                        .zip(q)
                        .all(|(u, v)| (u.0 - v.0).abs() < 1e-9 && (u.1 - v.1).abs() < 1e-9)
            })
    }

    macro_rules! assert_pieces {
        ($got:expr, $want:expr) => {{
            let got = $got;
            let want: Vec<Vec<(f64, f64)>> = $want;
            assert!(close(&got, &want), "got  {got:?}\nwant {want:?}");
        }};
    }

    /// A silhouette covering 0 ≤ y ≤ 2 over 0 ≤ x ≤ 10: two lines joined by surface.
    fn band_0_2() -> Horizon {
        let mut h = Horizon::new(0.01);
        let l0 = [(0.0, 0.0), (10.0, 0.0)];
        run(&mut h, &l0, None);
        run(&mut h, &[(0.0, 2.0), (10.0, 2.0)], Some(&l0));
        h
    }

    #[test]
    fn first_line_is_drawn_whole() {
        let mut h = Horizon::new(0.01);
        let line = [(0.0, 1.0), (3.0, 2.0), (10.0, 0.5)];
        assert_pieces!(run(&mut h, &line, None), vec![line.to_vec()]);
    }

    #[test]
    fn above_below_and_inside() {
        let mut h = band_0_2();
        assert_eq!(h.covered_at(5.0), vec![(0.0, 2.0)]);
        assert_pieces!(
            run(&mut h.clone(), &[(0.0, 3.0), (10.0, 3.0)], None),
            vec![vec![(0.0, 3.0), (10.0, 3.0)]]
        );
        assert_pieces!(
            run(&mut h.clone(), &[(0.0, -1.0), (10.0, -1.0)], None),
            vec![vec![(0.0, -1.0), (10.0, -1.0)]]
        );
        assert_pieces!(run(&mut h, &[(0.0, 1.0), (10.0, 1.5)], None), vec![]);
    }

    #[test]
    fn one_crossing_is_exact() {
        let mut h = band_0_2();
        assert_pieces!(
            run(&mut h, &[(0.0, 1.0), (10.0, 3.0)], None),
            vec![vec![(5.0, 2.0), (10.0, 3.0)]]
        );
    }

    #[test]
    fn two_crossings() {
        let mut h = band_0_2();
        assert_pieces!(
            run(&mut h, &[(0.0, 3.0), (5.0, 1.0), (10.0, 3.0)], None),
            vec![vec![(0.0, 3.0), (2.5, 2.0)], vec![(7.5, 2.0), (10.0, 3.0)]]
        );
    }

    /// The reach of each piece of `line`, processed against `h` (no anchor).
    fn reach_of(h: &mut Horizon, line: &[(f64, f64)]) -> Vec<[f64; 2]> {
        let mut buf = PieceBuf::default();
        h.process_into(&pl(line), &[], &mut buf, None);
        assert_eq!(buf.reach.len(), buf.starts.len());
        buf.reach
    }

    #[test]
    fn a_piece_reaches_as_far_as_the_line_stays_shallow() {
        // Into the band 0..2 at x = 5, depth (x − 5)/5: deeper than 2 × 0.01 from x = 5.1.
        let reach = reach_of(&mut band_0_2(), &[(0.0, -1.0), (10.0, 1.0)]);
        assert_eq!(reach.len(), 1);
        assert_eq!(reach[0][0], 0.0);
        assert!((reach[0][1] - 5.1).abs() < 1e-9, "{reach:?}");
        // Drawn the other way, the same stretch is ahead of its first point.
        let reach = reach_of(&mut band_0_2(), &[(10.0, 1.0), (0.0, -1.0)]);
        assert!(
            (reach[0][0] - 5.1).abs() < 1e-9 && reach[0][1] == 0.0,
            "{reach:?}"
        );
        // In and out again, never deeper than 0.015: each piece reaches to the other.
        let reach = reach_of(&mut band_0_2(), &[(0.0, -1.0), (5.0, 0.015), (10.0, -1.0)]);
        assert_eq!(reach.len(), 2, "{reach:?}");
        let (end0, start1) = (5.0 * (1.0 / 1.015), 10.0 - 5.0 * (1.0 / 1.015));
        assert!((reach[0][1] - start1).abs() < 1e-9, "{reach:?}");
        assert!((reach[1][0] - end0).abs() < 1e-9, "{reach:?}");
        // Straight in, deep at once: no reach.
        let reach = reach_of(&mut band_0_2(), &[(0.0, -1.0), (5.0, -1.0), (5.0001, 1.0)]);
        assert!(reach[0][1] - 5.0 < 1e-3, "{reach:?}");
        // A line that stays shallow to its end reaches its end.
        let reach = reach_of(&mut band_0_2(), &[(0.0, -1.0), (5.0, 0.0), (10.0, 0.01)]);
        assert_eq!(reach[0][1], 10.0, "{reach:?}");
    }

    #[test]
    fn hidden_ends_but_visible_middle() {
        // The seed's slide 9: both ends of the segment are hidden, yet between two
        // breakpoints of the silhouette it rises above it.
        let mut h = Horizon::new(0.01);
        let floor = [(0.0, -5.0), (10.0, -5.0)];
        run(&mut h, &floor, None);
        run(&mut h, &[(0.0, 2.0), (5.0, 0.0), (10.0, 2.0)], Some(&floor));
        assert_pieces!(
            run(&mut h, &[(0.0, 1.0), (10.0, 1.0)], None),
            vec![vec![(2.5, 1.0), (7.5, 1.0)]]
        );
    }

    #[test]
    fn touching_from_outside_stays_one_piece() {
        let mut h = Horizon::new(0.01);
        let floor = [(0.0, -5.0), (10.0, -5.0)];
        run(&mut h, &floor, None);
        run(&mut h, &[(0.0, 0.0), (5.0, 2.0), (10.0, 0.0)], Some(&floor));
        assert_pieces!(
            run(&mut h.clone(), &[(0.0, 2.0), (10.0, 2.0)], None),
            vec![vec![(0.0, 2.0), (10.0, 2.0)]]
        );
        // Touching from inside: hidden.
        assert_pieces!(
            run(&mut h, &[(0.0, -1.0), (5.0, 2.0), (10.0, -1.0)], None),
            vec![]
        );
    }

    #[test]
    fn collinear_overlap_is_a_tie() {
        let mut h = band_0_2();
        assert_pieces!(
            run(&mut h.clone(), &[(0.0, 2.0), (10.0, 2.0)], None),
            vec![]
        );
        assert_pieces!(
            run(&mut h.clone(), &[(-5.0, 2.0), (5.0, 2.0)], None),
            vec![vec![(-5.0, 2.0), (0.0, 2.0)]]
        );
        // Within the tolerance: still a tie; beyond it: drawn.
        assert_pieces!(
            run(&mut h.clone(), &[(0.0, 2.005), (10.0, 2.005)], None),
            vec![]
        );
        assert_pieces!(
            run(&mut h, &[(0.0, 2.02), (10.0, 2.02)], None),
            vec![vec![(0.0, 2.02), (10.0, 2.02)]]
        );
    }

    #[test]
    fn rising_out_of_a_tie_is_drawn_from_the_crossing() {
        // Runs along the top bound, then leaves it: drawn from where it leaves, not from
        // where it gets a tolerance away.
        let mut h = band_0_2();
        assert_pieces!(
            run(&mut h, &[(0.0, 2.0), (4.0, 2.0), (10.0, 5.0)], None),
            vec![vec![(4.0, 2.0), (10.0, 5.0)]]
        );
    }

    #[test]
    fn beyond_the_current_span() {
        let mut h = band_0_2();
        assert_pieces!(
            run(&mut h, &[(5.0, 1.0), (15.0, 1.0)], None),
            vec![vec![(10.0, 1.0), (15.0, 1.0)]]
        );
        // Now the span reaches 15, where that line alone covers y = 1: a line along it
        // is a tie there and drawn only beyond.
        assert_pieces!(
            run(&mut h, &[(12.0, 1.0), (20.0, 1.0)], None),
            vec![vec![(15.0, 1.0), (20.0, 1.0)]]
        );
    }

    #[test]
    fn truncating_a_piece_buffer_drops_the_pieces_from_there_on() {
        // Four pieces as an engine writes them, from two calls: a line, then one that
        // crosses it twice (underside, seen, underside).
        let mut h = Horizon::new(0.0);
        let mut buf = PieceBuf::default();
        h.process_into(&pl(&[(0.0, 0.0), (1.0, 0.0)]), &[], &mut buf, None);
        let one = buf.clone();
        h.process_into(
            &pl(&[(0.0, 2.0), (0.5, -2.0), (1.0, 2.0)]),
            &[],
            &mut buf,
            None,
        );
        assert_eq!(buf.starts.len(), 4, "{buf:?}");
        let mut cut = buf.clone();
        cut.truncate(4);
        assert_eq!(cut, buf, "nothing to drop");
        cut.truncate(1);
        let pieces: Vec<&[DVec2]> = cut.pieces().collect();
        assert_eq!(pieces, one.pieces().collect::<Vec<_>>());
        assert_eq!(
            (cut.kinds.len(), cut.significant.len(), cut.reach.len()),
            (1, 1, 1)
        );
        cut.truncate(0);
        assert!(cut.points.is_empty() && cut.pieces().next().is_none());
    }

    #[test]
    fn right_to_left_lines_keep_their_direction() {
        let mut h = band_0_2();
        assert_pieces!(
            run(&mut h, &[(10.0, 3.0), (0.0, 1.0)], None),
            vec![vec![(10.0, 3.0), (5.0, 2.0)]]
        );
    }

    /// The fuzz input `vertical-run-across-crossed-bounds` as direct calls: a band whose
    /// bounds cross by an ulp where a slab ends (-8 above -7.999999999999999) split the
    /// seen stretch of a vertical run there in two that overlapped, and its piece
    /// repeated a point.
    #[test]
    fn a_vertical_run_where_bounds_cross_by_an_ulp_repeats_no_point() {
        let p = DVec2::new;
        let mut h = Horizon::new(0.01);
        let first = [p(-8.0, -8.0), p(8.0, -7.999999999999999)];
        h.process(&first, None);
        let second = [
            p(8.0, -7.999999999999999),
            p(-8.0, -8.0),
            p(1.0, -8.0),
            p(1.0, 8.0),
            p(2.220446049250313e-16, 8.0),
            p(2.220446049250313e-16, -8.0),
            p(-8.0, 1e12),
        ];
        let a = Anchor::new(&first).unwrap();
        h.process_into(&second, &[&a, &a, &a], &mut PieceBuf::default(), None);
        let (lo, hi) = h.covered_at(0.0)[0];
        assert!(
            hi < lo,
            "the case needs crossed bounds at x = 0: {lo}..{hi}"
        );
        let pieces = h.process(&[p(0.0, -8.0), p(0.0, 0.0)], None);
        assert_eq!(pieces, vec![vec![p(0.0, -7.999999999999999), p(0.0, 0.0)]]);
    }

    #[test]
    fn vertical_segment_against_the_silhouette() {
        let mut h = band_0_2();
        assert_pieces!(
            run(&mut h.clone(), &[(5.0, 1.0), (5.0, 4.0)], None),
            vec![vec![(5.0, 2.0), (5.0, 4.0)]]
        );
        // At a breakpoint of the silhouette, and crossing the whole band.
        assert_pieces!(
            run(&mut h, &[(10.0, -1.0), (10.0, 3.0)], None),
            vec![
                vec![(10.0, -1.0), (10.0, 0.0)],
                vec![(10.0, 2.0), (10.0, 3.0)]
            ]
        );
    }

    #[test]
    fn vertical_run_hides_itself_front_to_back() {
        let mut h = Horizon::new(0.01);
        assert_pieces!(
            run(
                &mut h,
                &[(20.0, 0.0), (20.0, 3.0), (20.0, 1.0), (20.0, 5.0)],
                None
            ),
            vec![vec![(20.0, 0.0), (20.0, 3.0), (20.0, 5.0)]]
        );
        // It is remembered: a later vertical run at the same X is hidden by it.
        assert_pieces!(
            run(&mut h, &[(20.0, 4.0), (20.0, 6.0)], None),
            vec![vec![(20.0, 5.0), (20.0, 6.0)]]
        );
        assert_eq!(h.covered_at(20.0), vec![(0.0, 6.0)]);
    }

    #[test]
    fn vertical_then_slanted_line_at_the_same_x() {
        let mut h = band_0_2();
        run(&mut h, &[(5.0, 2.0), (5.0, 6.0)], None);
        // A slanted line crosses x = 5 at a single point: the zero-width slab hides
        // nothing of it.
        assert_pieces!(
            run(&mut h, &[(4.0, 3.0), (6.0, 3.0)], None),
            vec![vec![(4.0, 3.0), (6.0, 3.0)]]
        );
    }

    #[test]
    fn hidden_lines_add_no_breakpoints() {
        let mut h = band_0_2();
        let before = h.breakpoints();
        for i in 0..50 {
            let y = 0.5 + 0.02 * i as f64;
            let line: Vec<(f64, f64)> = (0..=20).map(|k| (k as f64 * 0.5, y)).collect();
            assert!(run(&mut h, &line, None).is_empty());
        }
        assert_eq!(h.breakpoints(), before);
    }

    #[test]
    fn a_hole_keeps_two_bands() {
        // Two strips one above the other with nothing between: a line between them is
        // seen through the gap.
        let mut h = Horizon::new(0.01);
        let a = [(0.0, 0.0), (10.0, 0.0)];
        run(&mut h, &a, None);
        run(&mut h, &[(0.0, 1.0), (10.0, 1.0)], Some(&a));
        let c = [(0.0, 3.0), (10.0, 3.0)];
        run(&mut h, &c, None);
        run(&mut h, &[(0.0, 4.0), (10.0, 4.0)], Some(&c));
        assert_eq!(h.covered_at(5.0), vec![(0.0, 1.0), (3.0, 4.0)]);
        assert_pieces!(
            run(&mut h, &[(0.0, 2.0), (10.0, 2.0)], None),
            vec![vec![(0.0, 2.0), (10.0, 2.0)]]
        );
        // A line that leaves one band, crosses the gap and enters the other; on the way it
        // touches the line y = 2 drawn just before (which covers only itself).
        assert_pieces!(
            run(&mut h, &[(0.0, 0.5), (10.0, 3.5)], None),
            vec![vec![(5.0 / 3.0, 1.0), (5.0, 2.0), (25.0 / 3.0, 3.0)]]
        );
    }

    #[test]
    fn anchor_with_a_break_leaves_the_hole_open() {
        let nan = f64::NAN;
        let broken = vec![(0.0, 0.0), (4.0, 0.0), (nan, nan), (6.0, 0.0), (10.0, 0.0)];
        // A lone point between two breaks has no segment: at its X the strip is open too.
        let mut lone = broken.clone();
        lone.splice(3..3, [(5.0, 3.0), (nan, nan)]);
        for a in [broken, lone] {
            let mut h = Horizon::new(0.01);
            run(&mut h, &a, None);
            run(&mut h, &[(0.0, 2.0), (10.0, 2.0)], Some(&a));
            assert_eq!(h.covered_at(2.0), vec![(0.0, 2.0)], "{a:?}");
            assert_eq!(h.covered_at(5.0), vec![(2.0, 2.0)], "{a:?}");
        }
        // Lone points only: no anchor at all.
        assert!(Anchor::new(&pl(&[(88.0, 0.0), (nan, nan), (86.0, 0.0)])).is_none());
    }

    #[test]
    fn push_one_writes_what_push_writes() {
        let line = pl(&[(5.0, 3.0), (6.0, 1.0)]);
        let a = Rec {
            x0: 0.0,
            x1: 4.0,
            lo0: 0.5,
            lo1: 2.5,
            hi0: 5.0,
            hi1: 4.0,
            lo_id: 10,
            hi_id: 11,
        };
        // A second copy of the same segments read in a later epoch, and another slab.
        let b = Rec {
            x0: 4.0,
            x1: 6.0,
            lo0: 2.5,
            lo1: 3.5,
            hi0: 4.0,
            hi1: 3.5,
            ..a
        };
        let c = Rec { lo_id: 12, ..b };
        let line_band = OutBand {
            lo: Src::Line(0),
            hi: Src::Old { r: 0, hi: true },
        };
        // (interval, slab read, epoch, whether the line is the lower bound)
        let steps = [
            ((0.0, 1.0), a, 1, false),
            ((1.0, 2.5), a, 1, false),
            ((2.5, 4.0), a, 1, false),
            ((4.0, 5.0), b, 2, false),
            ((5.0, 5.5), c, 3, true),
            ((5.5, 6.0), c, 3, true),
        ];
        let (mut by_push, mut by_one) = (Vec::new(), Vec::new());
        let (mut e1, mut e2) = (Emitter::default(), Emitter::default());
        for ((s, t), r, epoch, lined) in steps {
            let group = [r];
            let inp = Inputs {
                line: &line,
                line_id: 20,
                anchor: &[],
                anchor_id: 0,
                group: &group,
                epoch,
            };
            let band = if lined { line_band } else { old_band(0) };
            e1.push(s, t, &[band], &inp, &mut by_push);
            let (lo, hi) = (inp.lin(band.lo), inp.lin(band.hi));
            let ends = (lo.at(s), hi.at(s), lo.at(t), hi.at(t));
            e2.push_one((s, t), (lo, hi), ends, epoch, &mut by_one);
        }
        e1.flush(&mut by_push);
        e2.flush(&mut by_one);
        // One slab across the epochs, one along the line.
        assert_eq!(by_push.len(), 2, "{by_push:?}");
        assert_eq!(by_push, by_one);
    }

    /// A strip piece settled by [`Horizon::hidden_whole`] and one swept, from the same
    /// silhouette `h`, anchored to `anchor`: the pieces and reach, the slabs after, and
    /// whether the first was settled without the sweep.
    fn settled_and_swept(
        h: &Horizon,
        piece: [(f64, f64); 2],
        anchor: Option<&[(f64, f64)]>,
    ) -> ((PieceBuf, String), (PieceBuf, String), bool) {
        let anchor_pts = anchor.map(pl);
        let made = anchor_pts.as_deref().and_then(Anchor::new);
        let anchors: Vec<&Anchor> = made.iter().collect();
        let once = |on: bool| {
            let mut e = h.clone();
            e.hidden_last = true;
            HIDDEN_WHOLE.with(|c| c.set((on, 0)));
            let mut out = PieceBuf::default();
            e.process_into(&pl(&piece), &anchors, &mut out, None);
            let settled = HIDDEN_WHOLE.with(|c| c.get().1) > 0;
            HIDDEN_WHOLE.with(|c| c.set((true, 0)));
            ((out, e.debug_dump()), settled)
        };
        let (tried, settled) = once(true);
        let (swept, _) = once(false);
        (tried, swept, settled)
    }

    /// A silhouette of the given slabs, each `[x0, x1, lo0, lo1, hi0, hi1]` and its bounds'
    /// segments `[lo_id, hi_id]`, in increasing X.
    fn slabs(recs: &[([f64; 6], [u64; 2])]) -> Horizon {
        let mut h = Horizon::new(0.01);
        h.right = recs
            .iter()
            .rev()
            .map(|&([x0, x1, lo0, lo1, hi0, hi1], [lo_id, hi_id])| Rec {
                x0,
                x1,
                lo0,
                lo1,
                hi0,
                hi1,
                lo_id,
                hi_id,
            })
            .collect();
        h
    }

    #[test]
    fn hidden_pieces_are_settled_as_the_sweep_settles_them() {
        // Deep inside one band, across two slabs: settled, the slabs untouched.
        let two = slabs(&[
            ([0.0, 5.0, 0.0, 0.0, 2.0, 2.0], [1, 2]),
            ([5.0, 10.0, 0.0, 0.0, 2.0, 2.0], [1, 3]),
        ]);
        let (tried, swept, settled) = settled_and_swept(&two, [(4.0, 1.0), (6.0, 1.0)], None);
        assert!(settled, "a piece hidden whole is settled");
        assert_eq!(tried, swept);
        assert!(tried.0.points.is_empty() && tried.0.run_reach == [4.0, 6.0]);
        assert_eq!(tried.1, two.debug_dump(), "the slabs are as they were");
        // Inside the band but its strip reaches out of it: swept, the band grows.
        let band = band_0_2();
        let above: &[(f64, f64)] = &[(0.0, 5.0), (10.0, 5.0)];
        let (tried, swept, settled) =
            settled_and_swept(&band, [(2.0, 1.0), (3.0, 1.0)], Some(above));
        assert!(!settled, "a strip out of the band is no hidden piece");
        assert_eq!(tried, swept);
        assert_ne!(tried.1, band.debug_dump(), "the strip is added");
        // What the sweep would write otherwise: two slabs on the same segments (it joins
        // them), a zero-width slab, a slab of two bands, bounds crossed by rounding.
        for (what, h) in [
            (
                "joined",
                slabs(&[
                    ([0.0, 5.0, 0.0, 0.0, 2.0, 2.0], [1, 2]),
                    ([5.0, 10.0, 0.0, 0.0, 2.0, 2.0], [1, 2]),
                ]),
            ),
            (
                "zero-width",
                slabs(&[
                    ([0.0, 5.0, 0.0, 0.0, 2.0, 2.0], [1, 2]),
                    ([5.0, 5.0, 0.5, 0.5, 1.5, 1.5], [4, 5]),
                    ([5.0, 10.0, 0.0, 0.0, 2.0, 2.0], [1, 3]),
                ]),
            ),
            (
                "two bands",
                slabs(&[
                    ([0.0, 10.0, 0.0, 0.0, 2.0, 2.0], [1, 2]),
                    ([0.0, 10.0, 3.0, 3.0, 4.0, 4.0], [6, 7]),
                ]),
            ),
            (
                "crossed",
                slabs(&[([0.0, 10.0, 0.0, 0.0, -1.0, 2.0], [1, 2])]),
            ),
        ] {
            let (tried, swept, settled) = settled_and_swept(&h, [(4.0, 0.1), (6.0, 0.1)], None);
            assert!(!settled, "{what}: left to the sweep");
            assert_eq!(tried, swept, "{what}");
        }
    }

    #[test]
    fn a_right_to_left_anchor_runs_left_to_right() {
        let one = pl(&[(3.0, 1.0), (1.0, 2.0)]);
        let two = pl(&[(3.0, 1.0), (2.0, 5.0), (1.0, 2.0)]);
        for line in [one, two] {
            let a = Anchor::new(&line).expect("monotone");
            let back: Vec<DVec2> = line.iter().rev().copied().collect();
            assert_eq!(&a.pts[..], &back[..]);
            // The same strip as the line given left to right.
            let mut h = Horizon::new(0.01);
            h.process(&back, None);
            h.process(&pl(&[(1.0, 0.0), (3.0, 0.0)]), Some(&a));
            assert_eq!(h.covered_at(1.0), vec![(0.0, 2.0)]);
            assert_eq!(h.covered_at(3.0), vec![(0.0, 1.0)]);
        }
    }

    #[test]
    fn hidden_runs_on_request_but_not_for_ties() {
        let mut h = band_0_2();
        let (mut vis, mut hid) = (PieceBuf::default(), PieceBuf::default());
        h.clone().process_into(
            &pl(&[(-2.0, 1.0), (10.0, 1.0)]),
            &[],
            &mut vis,
            Some(&mut hid),
        );
        assert_eq!(
            vis.pieces().collect::<Vec<_>>(),
            vec![&pl(&[(-2.0, 1.0), (0.0, 1.0)])[..]]
        );
        assert_eq!(
            hid.pieces().collect::<Vec<_>>(),
            vec![&pl(&[(0.0, 1.0), (10.0, 1.0)])[..]]
        );
        assert_eq!(hid.kinds, vec![Kind::Hidden]);
        // On the silhouette: neither drawn again nor drawn as hidden.
        let (mut vis, mut hid) = (PieceBuf::default(), PieceBuf::default());
        h.process_into(
            &pl(&[(0.0, 2.0), (10.0, 2.0)]),
            &[],
            &mut vis,
            Some(&mut hid),
        );
        assert!(
            vis.points.is_empty() && hid.points.is_empty(),
            "{vis:?} {hid:?}"
        );
    }

    #[test]
    fn copies_of_a_steep_segment_are_one_bound() {
        // Y ~ 1e12 over an X of 3.3: copies of the segment, interpolated in different slabs,
        // differ by rounding (ulps of 1e12, ~1e-4 mm: far more than TOUCH_MM). They must
        // still be one bound, not bands that cross each other again and again by rounding
        // and cut the slabs at every such crossing.
        const B: f64 = 1e12;
        let mut h = Horizon::new(0.01);
        run(&mut h, &[(-10.0, 0.0), (-6.7, -11.0)], None);
        let there = [(-10.0, -B), (-6.7, -6.7)];
        let back = [(-6.7, -6.7), (-10.0, -B)];
        run(&mut h, &there, None);
        let records = h.breakpoints();
        let covered = h.covered_at(-7.0);
        for i in 0..6 {
            let copy = if i % 2 == 0 { &back } else { &there };
            assert_pieces!(run(&mut h, copy, None), vec![]);
            assert_eq!(h.breakpoints(), records, "after copy {i}");
        }
        assert_eq!(h.covered_at(-7.0).len(), covered.len());
    }

    /// `line` processed with hidden pieces wanted: (visible pieces, hidden pieces).
    fn run_hidden(h: &mut Horizon, line: &[(f64, f64)]) -> (PieceBuf, PieceBuf) {
        let (mut vis, mut hid) = (PieceBuf::default(), PieceBuf::default());
        h.process_into(&pl(line), &[], &mut vis, Some(&mut hid));
        assert!(hid.kinds.iter().all(|&k| k == Kind::Hidden), "{hid:?}");
        (vis, hid)
    }

    fn tuples(buf: &PieceBuf) -> Vec<Vec<(f64, f64)>> {
        buf.pieces()
            .map(|p| p.iter().map(|v| (v.x, v.y)).collect())
            .collect()
    }

    #[test]
    fn a_vertical_retrace_is_a_tie() {
        // The way back lies on the way there: neither drawn again nor hidden, as for the
        // horizontal [(0,0), (10,0), (0,0)].
        for (line, tol) in [
            [(0.0, 0.0), (0.0, -1.0), (0.0, 0.0)],
            [(0.0, 0.0), (10.0, 0.0), (0.0, 0.0)],
        ]
        .iter()
        .flat_map(|l| [(l, 0.01), (l, 0.0)])
        {
            let (vis, hid) = run_hidden(&mut Horizon::new(tol), line);
            assert_eq!(tuples(&vis), vec![line[..2].to_vec()]);
            assert!(hid.points.is_empty(), "{line:?}, tolerance {tol}: {hid:?}");
        }
        // Going back by rounding: no piece repeats a point (once the hidden piece was
        // [(x,-10), (x,-8.000000000000004), (x,-8.000000000000004)]).
        let x = 1e12;
        let line = [
            (x, -8.000000000000004),
            (x, -10.0),
            (x, -8.0),
            (x, -8.000000000000004),
        ];
        let (vis, hid) = run_hidden(&mut Horizon::new(0.01), &line);
        assert!(hid.points.is_empty(), "{hid:?}");
        for p in vis.pieces() {
            assert!(p.windows(2).all(|w| w[0] != w[1]), "{p:?}");
        }
    }

    #[test]
    fn vertical_runs_inside_a_band_are_hidden_once() {
        let h = band_0_2();
        // Up, back (over itself), up again: hidden once, as one piece.
        let (vis, hid) = run_hidden(
            &mut h.clone(),
            &[(5.0, 0.5), (5.0, 1.5), (5.0, 1.0), (5.0, 1.8)],
        );
        assert!(vis.points.is_empty(), "{vis:?}");
        assert_eq!(tuples(&hid), vec![vec![(5.0, 0.5), (5.0, 1.5), (5.0, 1.8)]]);
        // Along the bound, within the tolerance of it: a tie.
        let (vis, hid) = run_hidden(&mut h.clone(), &[(5.0, 1.995), (5.0, 2.0)]);
        assert!(
            vis.points.is_empty() && hid.points.is_empty(),
            "{vis:?} {hid:?}"
        );
        // Out of the band: seen from the bound on, hidden up to it.
        let (vis, hid) = run_hidden(&mut h.clone(), &[(5.0, 1.0), (5.0, 3.0)]);
        assert_eq!(tuples(&vis), vec![vec![(5.0, 2.0), (5.0, 3.0)]]);
        assert_eq!(tuples(&hid), vec![vec![(5.0, 1.0), (5.0, 2.0)]]);
        // Along an earlier vertical line at the same X: it retraces that one, a tie too.
        let mut h = h;
        run(&mut h, &[(20.0, 0.0), (20.0, 5.0)], None);
        let (vis, hid) = run_hidden(&mut h, &[(20.0, 1.0), (20.0, 4.0)]);
        assert!(
            vis.points.is_empty() && hid.points.is_empty(),
            "{vis:?} {hid:?}"
        );
    }

    #[test]
    fn with_tolerance_zero_only_what_is_inside_is_hidden() {
        let mut h = Horizon::new(0.0);
        let l0 = [(0.0, 0.0), (10.0, 0.0)];
        run(&mut h, &l0, None);
        run(&mut h, &[(0.0, 2.0), (10.0, 2.0)], Some(&l0));
        let (_, hid) = run_hidden(&mut h.clone(), &[(0.0, 1.0), (10.0, 1.0)]);
        assert_eq!(tuples(&hid), vec![vec![(0.0, 1.0), (10.0, 1.0)]]);
        // On a bound: a tie, even without a tolerance to be within.
        let (vis, hid) = run_hidden(&mut h.clone(), &[(0.0, 2.0), (10.0, 2.0)]);
        assert!(
            vis.points.is_empty() && hid.points.is_empty(),
            "{vis:?} {hid:?}"
        );
        let (_, hid) = run_hidden(&mut h, &[(5.0, 1.0), (5.0, 2.0)]);
        assert_eq!(tuples(&hid), vec![vec![(5.0, 1.0), (5.0, 2.0)]]);
    }

    #[test]
    fn a_far_point_does_not_coarsen_the_rounding() {
        // The rounding scale is that of the X where values are compared: a line at
        // x = 1e12 does not make lines 0.001 mm apart near x = 0 equal (with the largest
        // |X| so far as the scale, the second one was taken for the first, not drawn).
        let mut h = Horizon::new(0.0);
        run(&mut h, &[(1e12, 5.0), (1e12 + 1.0, 5.0)], None);
        run(&mut h, &[(0.0, 0.0), (1.0, 10.0)], None);
        let second = [(0.0, 0.001), (1.0, 10.001)];
        assert_pieces!(run(&mut h, &second, None), vec![second.to_vec()]);
        assert_eq!(h.covered_at(0.5), vec![(5.0, 5.0), (5.001, 5.001)]);
    }

    #[test]
    fn within_rounding_of_the_silhouette_is_a_tie_even_with_tolerance_zero() {
        // The silhouette may keep an older bound in place of a line within rounding of it
        // (copies_of_a_steep_segment_are_one_bound), so such a line must not count as
        // seen either: else going back over it draws it twice.
        let e = f64::EPSILON;
        let length = |pieces: &[Vec<(f64, f64)>]| -> f64 {
            let d = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).hypot(a.1 - b.1);
            pieces
                .iter()
                .flat_map(|p| p.windows(2))
                .map(|w| d(w[0], w[1]))
                .sum()
        };
        let mut h = Horizon::new(0.0);
        run(&mut h, &[(-0.25, e), (1.0, e)], None);
        // 2e-16 mm from that line: drawn at most once, nowhere twice.
        let pieces = run(&mut h, &[(0.0, 0.0), (-0.25, 0.0), (1.0, 0.0)], None);
        assert!(length(&pieces) <= 1.25, "{pieces:?}");
        // A bound within rounding of another only near one end of an interval does not
        // replace it: the band keeps the outer one, and nothing is drawn twice.
        let mut h = Horizon::new(0.0);
        run(&mut h, &[(-5e-7, 0.0), (1000.0, 3.5)], None);
        run(&mut h, &[(-6.0, 0.0), (0.0, 0.0)], None);
        assert_pieces!(
            run(&mut h, &[(0.0, 0.0), (-0.25, 0.0), (0.1, 0.0)], None),
            vec![vec![(0.0, 0.0), (0.1, 0.0)]]
        );
        // Where the silhouette kept an older bound for a line within rounding of it,
        // going back over that line is a tie too, though its slope differs from the
        // bound's (here by 1.5e-6, more than TIE_SLOPE).
        let mut h = Horizon::new(0.0);
        run(
            &mut h,
            &[(5.5, -9.7), (8.0, 0.0), (7.5, -7.56e-7), (10.0, -7.56e-7)],
            None,
        );
        let pieces = run(
            &mut h,
            &[(6.75, 0.0), (8.0, 0.0), (7.75, 0.0), (9.0, 0.0)],
            None,
        );
        assert!(length(&pieces) <= 2.25, "{pieces:?}");
        // Back over its own way there, to within rounding.
        let pieces = run(
            &mut Horizon::new(0.0),
            &[(0.0, 1e-300), (-0.25, e), (1.0, e)],
            None,
        );
        assert!(length(&pieces) <= 1.25 + 1e-12, "{pieces:?}");
    }

    #[test]
    fn lines_that_turn_are_split_into_runs_and_joined_again() {
        // Right, up the page (vertical, towards smaller Y), then left, staying above what
        // it drew first: one continuous visible path.
        let mut h = Horizon::new(0.01);
        assert_pieces!(
            run(
                &mut h,
                &[(0.0, 0.0), (1.0, 1.0), (1.0, 0.5), (0.5, -1.0), (0.5, -1.0)],
                None
            ),
            vec![vec![(0.0, 0.0), (1.0, 1.0), (1.0, 0.5), (0.5, -1.0)]]
        );
        // Going down the page instead, below what it drew, is the underside: a run of
        // another kind.
        let mut h = Horizon::new(0.01);
        let mut buf = PieceBuf::default();
        h.process_into(
            &pl(&[(0.0, 0.0), (1.0, 1.0), (1.0, 2.0)]),
            &[],
            &mut buf,
            None,
        );
        assert_eq!(buf.kinds, vec![Kind::Visible, Kind::Underside]);
        // Breaks at non-finite points split a line into separate pieces.
        let mut h = Horizon::new(0.01);
        assert_pieces!(
            run(
                &mut h,
                &[
                    (0.0, 0.0),
                    (1.0, 0.0),
                    (f64::NAN, 0.0),
                    (2.0, 0.0),
                    (3.0, 0.0)
                ],
                None
            ),
            vec![vec![(0.0, 0.0), (1.0, 0.0)], vec![(2.0, 0.0), (3.0, 0.0)]]
        );
    }
}
#[cfg(test)]
mod perturbation {
    use super::*;
    use proptest::prelude::*;

    /// Moves a coordinate by `k` ulps.
    fn nudge(v: f64, k: i64) -> f64 {
        if v == 0.0 || k == 0 {
            return v;
        }
        let bits = v.to_bits() as i64;
        f64::from_bits((bits + k) as u64)
    }

    fn drawn(lines: &[Vec<DVec2>]) -> f64 {
        let mut h = Horizon::new(0.01);
        let mut total = 0.0;
        let mut prev: Option<Vec<DVec2>> = None;
        for l in lines {
            let a = prev.as_deref().and_then(Anchor::new);
            for p in h.process(l, a.as_ref()) {
                total += p.windows(2).map(|w| w[0].distance(w[1])).sum::<f64>();
            }
            prev = Some(l.clone());
        }
        total
    }

    /// The bound of `clears` against the secant over a sweep of slopes: 512 mantissas at
    /// every binary exponent the bound is used for.
    #[test]
    fn the_cheap_bound_is_never_below_the_secant() {
        for k in -1074..27 {
            for i in 0..512 {
                let s = 2f64.powi(k) * (1.0 + f64::from(i) / 512.0);
                if s.abs() < CHEAP_SLOPE {
                    for tol in [0.01, 1.0, 0.3] {
                        assert!(tol * secant(s) <= tol * (1.0 + s), "slope {s:e}, tol {tol}");
                    }
                }
            }
        }
    }

    proptest! {
        #![proptest_config(crate::proptest_config(2048))]
        /// The cheap bound of `clears` is never below the tolerance it stands for, so the
        /// shortcut decides as the square root would, over slopes of every magnitude it
        /// is used for and gaps on both sides of the tolerance.
        #[test]
        fn clears_decides_as_the_secant_does(
            mantissa in 1.0f64..2.0,
            exponent in -1074i32..27,
            negative: bool,
            tol in prop_oneof![Just(0.0), 1e-6f64..1.0, Just(0.01)],
            gaps in (0.0f64..4.0, 0.0f64..4.0),
        ) {
            let s = mantissa * 2f64.powi(exponent) * if negative { -1.0 } else { 1.0 };
            let e = tol * secant(s);
            if s.abs() < CHEAP_SLOPE {
                prop_assert!(e <= tol * (1.0 + s.abs()), "slope {:e}, tol {}", s, tol);
            }
            // Gaps near the tolerance, where the decision is close.
            let (gu, gv) = (e * gaps.0, e * gaps.1);
            prop_assert_eq!(clears(gu, gv, tol, s), gu > e || gv > e);
            let next = f64::from_bits(e.to_bits() + 1);
            prop_assert_eq!(clears(next, 0.0, tol, s), next > e);
            prop_assert!(!clears(e, e, tol, s));
        }
    }

    proptest! {
        #![proptest_config(crate::proptest_config(256))]
        /// The search from a hint finds what a binary search finds, wherever the hint is,
        /// at, between, before and after the points.
        #[test]
        fn a_hinted_search_finds_the_partition_point(
            steps in prop::collection::vec(1u8..4, 0..40),
            probes in prop::collection::vec((-2i32..130, 0usize..50), 1..20),
        ) {
            let mut x = 0.0;
            let pts: Vec<DVec2> = steps
                .iter()
                .map(|&s| {
                    x += f64::from(s);
                    DVec2::new(x, 0.0)
                })
                .collect();
            for &(at, hint) in &probes {
                let at = f64::from(at) * 0.5;
                prop_assert_eq!(
                    count_at_or_before(&pts, at, hint),
                    pts.partition_point(|p| p.x <= at),
                    "at {} from hint {} in {:?}", at, hint, steps
                );
            }
        }
    }

    proptest! {
        // A fixed seed: the same 300 cases on every run, so the suite is reproducible
        // (found failures are kept in proptest-regressions/ either way).
        #![proptest_config(ProptestConfig {
            cases: 300,
            rng_seed: proptest::test_runner::RngSeed::Fixed(20261214),
            ..ProptestConfig::default()
        })]
        /// Near-parallel, collinear and touching segments: a few ulps of change in the
        /// input change the drawn length by no more than a few tolerances per line.
        #[test]
        fn a_few_ulps_change_little(
            seed in prop::collection::vec((0u8..4, -50i32..50, -50i32..50), 2..12),
            kick in prop::collection::vec(-4i64..=4, 64),
        ) {
            // Lines built from a few shared values, so that ties, collinear overlaps,
            // touching points and near-parallel crossings are common.
            let mut lines = Vec::new();
            for (n, &(shape, a, b)) in seed.iter().enumerate() {
                let y0 = a as f64 * 0.1;
                let y1 = b as f64 * 0.1;
                let pts: Vec<DVec2> = match shape {
                    0 => vec![DVec2::new(0.0, y0), DVec2::new(10.0, y1)],
                    1 => vec![DVec2::new(0.0, y0), DVec2::new(5.0, y0), DVec2::new(10.0, y1)],
                    2 => vec![DVec2::new(2.0, y0), DVec2::new(8.0, y0 + 1e-13 * n as f64)],
                    _ => vec![DVec2::new(0.0, y1), DVec2::new(5.0, y0), DVec2::new(10.0, y1)],
                };
                lines.push(pts);
            }
            let base = drawn(&lines);
            let mut k = kick.iter().cycle();
            let moved: Vec<Vec<DVec2>> = lines
                .iter()
                .map(|l| {
                    l.iter()
                        .map(|p| DVec2::new(nudge(p.x, *k.next().unwrap()), nudge(p.y, *k.next().unwrap())))
                        .collect()
                })
                .collect();
            let after = drawn(&moved);
            prop_assert!((after - base).abs() <= 5.0 * 0.01 * lines.len() as f64,
                "drawn length {base} became {after}");
        }
    }
}

#[cfg(test)]
mod one_side {
    use super::*;
    use proptest::prelude::*;

    /// A wireframe of `h` (rows of heights) fed to an engine as the scene feeds it: row by
    /// row front to back, each row after the pieces across the strip before it, each
    /// piece anchored to the piece before it and to the row in front, each row to the row
    /// in front and the strip's edge pieces. Page X of point (i, j) is `i + slant·j`, Y
    /// `h − j` (page Y grows downward, so rows further back are higher). Returns every
    /// piece drawn and the silhouette at the end, segment numbers counted from the
    /// engine's first.
    fn wireframe(h: &[Vec<f64>], slant: f64, want_hidden: bool) -> (Vec<PieceBuf>, Vec<Rec>) {
        wireframe_with(h, slant, want_hidden, false)
    }

    /// [`wireframe`], the strip pieces given with their first point twice if `doubled`:
    /// the same line once repeats are dropped, but shown to the engine's general loop
    /// instead of its single-segment path.
    fn wireframe_with(
        h: &[Vec<f64>],
        slant: f64,
        want_hidden: bool,
        doubled: bool,
    ) -> (Vec<PieceBuf>, Vec<Rec>) {
        let mut e = Horizon::new(DEFAULT_TOLERANCE_MM);
        let base = e.next_id;
        let row = |j: usize| -> Vec<DVec2> {
            (0..h[j].len())
                .map(|i| DVec2::new(i as f64 + slant * j as f64, h[j][i] - j as f64))
                .collect()
        };
        let mut drawn = Vec::new();
        let mut run = |e: &mut Horizon, line: &[DVec2], anchors: &[&Anchor]| {
            let (mut vis, mut hid) = (PieceBuf::default(), PieceBuf::default());
            e.process_into(line, anchors, &mut vis, want_hidden.then_some(&mut hid));
            drawn.push(vis);
            drawn.push(hid);
        };
        let first = row(0);
        run(&mut e, &first, &[]);
        let mut front = first;
        for j in 1..h.len() {
            let back = row(j);
            let near = Anchor::new(&front);
            let pieces: Vec<Vec<DVec2>> =
                (0..front.len()).map(|i| vec![front[i], back[i]]).collect();
            let made: Vec<Option<Anchor>> = pieces.iter().map(|p| Anchor::new(p)).collect();
            for i in 0..pieces.len() {
                let mut anchors: Vec<&Anchor> = Vec::new();
                if i > 0 {
                    anchors.extend(made[i - 1].as_ref());
                }
                anchors.extend(near.as_ref());
                if doubled {
                    run(
                        &mut e,
                        &[pieces[i][0], pieces[i][0], pieces[i][1]],
                        &anchors,
                    );
                } else {
                    run(&mut e, &pieces[i], &anchors);
                }
            }
            let mut anchors: Vec<&Anchor> = near.iter().collect();
            anchors.extend(made[0].as_ref());
            anchors.extend(made[made.len() - 1].as_ref());
            run(&mut e, &back, &anchors);
            front = back;
        }
        let rebase = |id: u64| if id == NO_ID { id } else { id - base };
        let silhouette = e
            .left
            .iter()
            .chain(e.right.iter().rev())
            .map(|r| Rec {
                lo_id: rebase(r.lo_id),
                hi_id: rebase(r.hi_id),
                ..*r
            })
            .collect();
        (drawn, silhouette)
    }

    /// The wireframe with a fast path on and off (`switch`: its test switch and count),
    /// and how often it was taken.
    fn both_ways(
        switch: &'static std::thread::LocalKey<std::cell::Cell<(bool, usize)>>,
        h: &[Vec<f64>],
        slant: f64,
        want_hidden: bool,
    ) -> (bool, usize) {
        switch.with(|c| c.set((true, 0)));
        let fast = wireframe(h, slant, want_hidden);
        let taken = switch.with(|c| c.get().1);
        switch.with(|c| c.set((false, 0)));
        let general = wireframe(h, slant, want_hidden);
        switch.with(|c| c.set((true, 0)));
        (fast == general, taken)
    }

    /// Heights `amp·sin(fi·i)·cos(fj·j)` on a 40 × 40 grid.
    fn wave(amp: f64, fi: f64, fj: f64) -> Vec<Vec<f64>> {
        (0..40)
            .map(|j| {
                (0..40)
                    .map(|i| amp * (fi * i as f64).sin() * (fj * j as f64).cos())
                    .collect()
            })
            .collect()
    }

    /// A smooth wave seen from above: the pieces and rows of its strips start and end on
    /// the silhouette, the steps [`one_side_step`] is for, and it takes thousands of them.
    #[test]
    fn a_wave_is_the_same_without_the_one_side_steps() {
        let (same, taken) = both_ways(&ONE_SIDE, &wave(3.0, 0.3, 0.2), 0.4, false);
        assert!(
            same,
            "the one-side steps change the drawing or the silhouette"
        );
        assert!(taken > 1000, "only {taken} one-side steps tried");
    }

    /// A wave with rows close together, its lines hidden behind the crests for long
    /// stretches: taking their inside steps in runs ([`inside_run`]) changes neither the
    /// drawing nor any slab of the silhouette.
    #[test]
    fn a_wave_is_the_same_without_the_inside_runs() {
        let (same, runs) = both_ways(&INSIDE_RUN, &wave(6.0, 0.3, 0.4), 0.4, false);
        assert!(same, "the inside runs change the drawing or the silhouette");
        assert!(runs > 200, "only {runs} inside runs entered");
    }

    /// The same wave: its hidden rows pass whole blocks of slabs ([`pass_blocks`]), and
    /// that changes neither the drawing nor any slab of the silhouette.
    #[test]
    fn a_wave_is_the_same_without_passing_blocks() {
        PASSED.with(|c| c.set(0));
        let (same, _) = both_ways(&BLOCK_PASS, &wave(6.0, 0.3, 0.4), 0.4, false);
        let passed = PASSED.with(|c| c.get());
        assert!(same, "passing blocks changes the drawing or the silhouette");
        assert!(passed > 10, "only {passed} blocks passed");
    }

    /// A line and its anchor, if any, as points.
    type Fed = (Vec<(f64, f64)>, Option<Vec<(f64, f64)>>);

    /// Lines, each with an anchor or none, fed to one engine: every piece and the
    /// silhouette at the end as text (so that even −0 against +0 would show), segment
    /// numbers counted from the engine's first.
    fn sweep_text(lines: &[Fed]) -> String {
        let pl = |pts: &[(f64, f64)]| -> Vec<DVec2> {
            pts.iter().map(|&(x, y)| DVec2::new(x, y)).collect()
        };
        let mut e = Horizon::new(DEFAULT_TOLERANCE_MM);
        let base = e.next_id;
        let mut out = String::new();
        for (line, anchor) in lines {
            let anchor_pts = anchor.as_deref().map(pl);
            let made = anchor_pts.as_deref().and_then(Anchor::new);
            let anchors: Vec<&Anchor> = made.iter().collect();
            let mut buf = PieceBuf::default();
            e.process_into(&pl(line), &anchors, &mut buf, None);
            out += &format!("{buf:?}\n");
        }
        let rebase = |id: u64| if id == NO_ID { id } else { id - base };
        for r in e.left.iter().chain(e.right.iter().rev()) {
            let r = Rec {
                lo_id: rebase(r.lo_id),
                hi_id: rebase(r.hi_id),
                ..*r
            };
            out += &format!("{r:?}\n");
        }
        out
    }

    /// A band from `x0` to `x1` between heights `lo` and `hi`: its lower edge, then its
    /// upper edge anchored to the lower.
    fn band(x0: f64, x1: f64, lo: f64, hi: f64) -> Vec<Fed> {
        let lower = vec![(x0, lo), (x1, lo)];
        vec![
            (lower.clone(), None),
            (vec![(x0, hi), (x1, hi)], Some(lower)),
        ]
    }

    /// The inside runs hand back the steps they must not take: a zero-width slab, a slab
    /// of two bands, a gap, and lines without an anchor, each run into by hidden lines
    /// bending through many slabs. The same pieces and silhouette with the runs as
    /// without them, and the runs entered in every case.
    #[test]
    fn inside_runs_stop_where_the_sweep_must_take_over() {
        let hidden = |s: &mut Vec<Fed>| {
            s.push((
                vec![(0.0, 0.3), (2.0, 1.5), (4.0, 0.5), (10.0, 1.0)],
                Some(vec![(0.0, 0.2), (10.0, 0.2)]),
            ));
            s.push((
                vec![(1.0, 1.0), (2.5, 1.2), (4.5, 0.8), (5.5, 1.1), (9.0, 1.0)],
                None,
            ));
            s.push((
                vec![(0.5, 1.1), (9.5, 0.9)],
                Some(vec![(0.5, 1.0), (9.5, 1.0)]),
            ));
        };
        let mut zero_width = band(0.0, 10.0, 0.0, 2.0);
        zero_width.push((vec![(5.0, 0.5), (5.0, 1.5)], None));
        let mut two_bands = band(0.0, 10.0, 0.0, 2.0);
        two_bands.extend(band(3.0, 7.0, 5.0, 6.0));
        let mut gap = band(0.0, 4.0, 0.0, 2.0);
        gap.extend(band(6.0, 10.0, 0.0, 2.0));
        for (name, mut lines) in [
            ("zero width", zero_width),
            ("two bands", two_bands),
            ("gap", gap),
        ] {
            hidden(&mut lines);
            INSIDE_RUN.with(|c| c.set((true, 0)));
            let fast = sweep_text(&lines);
            let runs = INSIDE_RUN.with(|c| c.get().1);
            INSIDE_RUN.with(|c| c.set((false, 0)));
            let general = sweep_text(&lines);
            INSIDE_RUN.with(|c| c.set((true, 0)));
            assert_eq!(fast, general, "{name}: the inside runs change the sweep");
            assert!(runs > 0, "{name}: no inside run entered");
        }
    }

    /// A band over page X `x0` to `x1` (whole numbers) whose lower edge zigzags by `amp`
    /// (a slab per unit, so a block per 16), bounded above at 10.
    fn zigzag(x0: i32, x1: i32, amp: f64) -> Vec<Fed> {
        let lower: Vec<(f64, f64)> = (x0..=x1)
            .map(|i| (i as f64, if i % 2 == 0 { 0.0 } else { amp }))
            .collect();
        vec![
            (lower.clone(), None),
            (vec![(x0 as f64, 10.0), (x1 as f64, 10.0)], Some(lower)),
        ]
    }

    /// Passing blocks stops where the runs must step slab by slab: at a zero-width slab,
    /// a slab of two bands, a gap at a block's end or within a block, an anchor that
    /// leaves the band, breaks or ends, a line that ends, and a line that comes within
    /// the shallow depth of a bound before it leaves the band. In each case a hidden line
    /// runs into the obstacle from blocks it can pass; the pieces (their reaches too) and
    /// the silhouette are the same as without passing blocks, and some block was passed.
    /// And where vertices far off the page make interpolation round by more than the
    /// values at the steps show, the same pieces and silhouette.
    #[test]
    fn passing_blocks_stops_where_the_runs_must_step() {
        let flat = |x0: f64, x1: f64, y: f64| vec![(x0, y), (x1, y)];
        let hidden = |anchor: Option<Vec<(f64, f64)>>| -> Fed {
            (
                vec![(0.5, 5.0), (30.2, 5.5), (61.7, 4.5), (99.5, 5.0)],
                anchor,
            )
        };
        let below = || Some(flat(0.0, 100.0, 4.0));
        let with = |mut lines: Vec<Fed>, more: Vec<Fed>| {
            lines.extend(more);
            lines
        };
        let band_0_100 = || zigzag(0, 100, 0.1);
        let cases: Vec<(&str, Vec<Fed>)> = vec![
            (
                "zero width",
                with(
                    band_0_100(),
                    vec![(vec![(50.0, 2.0), (50.0, 3.0)], None), hidden(below())],
                ),
            ),
            (
                "two bands",
                with(
                    with(band_0_100(), band(40.0, 60.0, 20.0, 21.0)),
                    vec![hidden(below())],
                ),
            ),
            // 39 slabs of one band, then 5 of two: the leftmost of those is split between
            // two blocks, its lower or its upper band alone in the block to the left.
            (
                "two bands across a block's end, above",
                with(
                    with(band_0_100(), band(56.0, 61.0, 20.0, 21.0)),
                    vec![hidden(below())],
                ),
            ),
            (
                "two bands across a block's end, below",
                with(
                    with(band_0_100(), band(56.0, 61.0, -21.0, -20.0)),
                    vec![hidden(below())],
                ),
            ),
            // 48 slabs after the gap: it falls where a block ends; 47: within one.
            (
                "gap at a block's end",
                with(
                    with(zigzag(0, 47, 0.1), zigzag(52, 100, 0.1)),
                    vec![hidden(below())],
                ),
            ),
            (
                "gap within a block",
                with(
                    with(zigzag(0, 47, 0.1), zigzag(53, 100, 0.1)),
                    vec![hidden(below())],
                ),
            ),
            (
                "anchor that leaves the band",
                with(
                    band_0_100(),
                    vec![hidden(Some(vec![
                        (0.0, 4.0),
                        (40.0, 4.0),
                        (50.0, 12.0),
                        (60.0, 4.0),
                        (100.0, 4.0),
                    ]))],
                ),
            ),
            (
                "anchor with a break",
                with(
                    band_0_100(),
                    vec![hidden(Some(vec![
                        (0.0, 4.0),
                        (45.0, 4.0),
                        (50.0, f64::NAN),
                        (55.0, 12.0),
                        (100.0, 12.0),
                    ]))],
                ),
            ),
            (
                "anchor that ends",
                with(band_0_100(), vec![hidden(Some(flat(0.0, 57.3, 4.0)))]),
            ),
            (
                "line that ends",
                with(
                    band_0_100(),
                    vec![(vec![(0.5, 5.0), (30.2, 5.5), (57.3, 5.0)], None)],
                ),
            ),
            // Within 0.02 of the flat lower bound from 20 to 50, out of the band at 53:
            // the piece seen there reaches back to where the line was last deep.
            (
                "shallow",
                with(
                    zigzag(0, 100, 0.0),
                    vec![(
                        vec![
                            (0.5, 5.0),
                            (19.0, 5.0),
                            (20.0, 0.012),
                            (50.0, 0.012),
                            (53.0, -2.0),
                            (56.0, 5.0),
                            (99.5, 5.0),
                        ],
                        below(),
                    )],
                ),
            ),
        ];
        // Found by review: far vertices (1e15 mm) whose interpolation rounds by more than
        // a margin taken from the values at the steps alone; the bound's far end, and the
        // line's. Nothing need be passed there.
        let far: Vec<(&str, Vec<Fed>)> = vec![
            (
                "far end of a bound",
                vec![
                    (
                        vec![(-2e16, -1e15), (-1e16, -1e15), (0.0, 0.07), (20.0, 0.07)],
                        None,
                    ),
                    (
                        vec![(-2e16, 10.0), (20.0, 10.0)],
                        Some(vec![
                            (-2e16, -1e15),
                            (-1e16, -1e15),
                            (0.0, 0.07),
                            (20.0, 0.07),
                        ]),
                    ),
                    (vec![(-3e16, 0.1), (-0.25, 0.1), (30.0, 0.1)], None),
                ],
            ),
            (
                "far vertex of the line",
                vec![
                    (
                        vec![(-4.0, -10.0), (-3.0, -10.0), (-0.5, -10.0), (20.0, -10.0)],
                        None,
                    ),
                    (
                        vec![(-4.0, 0.1), (-3.0, 0.1), (-0.5, 0.1), (20.0, 0.1)],
                        Some(vec![
                            (-4.0, -10.0),
                            (-3.0, -10.0),
                            (-0.5, -10.0),
                            (20.0, -10.0),
                        ]),
                    ),
                    (vec![(-1e16, -1e15), (0.0, 0.07), (30.0, 0.07)], None),
                ],
            ),
        ];
        let must_pass = cases.len();
        for (n, (name, lines)) in cases.into_iter().chain(far).enumerate() {
            PASSED.with(|c| c.set(0));
            BLOCK_PASS.with(|c| c.set((true, 0)));
            let fast = sweep_text(&lines);
            let passed = PASSED.with(|c| c.get());
            BLOCK_PASS.with(|c| c.set((false, 0)));
            let general = sweep_text(&lines);
            BLOCK_PASS.with(|c| c.set((true, 0)));
            assert_eq!(fast, general, "{name}: passing blocks changes the sweep");
            assert!(passed > 0 || n >= must_pass, "{name}: no block passed");
        }
    }

    /// A wave with rows close together: most strip pieces behind its crests are hidden
    /// whole, and settling them without the sweep ([`Horizon::hidden_whole`]) changes
    /// neither the drawing nor any slab of the silhouette.
    #[test]
    fn hidden_strip_pieces_are_the_same_without_the_sweep() {
        let (same, settled) = both_ways(&HIDDEN_WHOLE, &wave(6.0, 0.3, 0.4), 0.4, false);
        assert!(
            same,
            "settling hidden pieces changes the drawing or the silhouette"
        );
        assert!(settled > 200, "only {settled} strip pieces settled");
    }

    proptest! {
        #![proptest_config(crate::proptest_config(256))]
        /// Random wireframes, heights from a few values (so that ties and touching bounds
        /// are common) or any: the same pieces and the same silhouette, segment numbers
        /// and all, with the one-side steps as without them, with inside runs as without
        /// them, with hidden strip pieces
        /// settled without the sweep as with it, and with the strip pieces (left to right,
        /// right to left, or upright) through the single-segment path of
        /// [`Horizon::process_with`] as through its general loop.
        #[test]
        fn random_wireframes_are_the_same_by_either_path(
            rows in 2usize..8,
            cols in 2usize..10,
            coarse in any::<bool>(),
            values in prop::collection::vec(-40i32..40, 80),
            slant in prop::sample::select(vec![0.0, 0.25, 0.5, -0.5, 1.0, 3.0, -3.0]),
            want_hidden in any::<bool>(),
        ) {
            let h: Vec<Vec<f64>> = (0..rows)
                .map(|j| (0..cols).map(|i| {
                    let v = values[(j * cols + i) % values.len()];
                    if coarse { (v / 10) as f64 } else { v as f64 * 0.137 }
                }).collect())
                .collect();
            let (same, _) = both_ways(&ONE_SIDE, &h, slant, want_hidden);
            prop_assert!(same, "the one-side steps change the drawing or the silhouette");
            let (same, _) = both_ways(&INSIDE_RUN, &h, slant, want_hidden);
            prop_assert!(same, "the inside runs change the drawing or the silhouette");
            let (same, _) = both_ways(&BLOCK_PASS, &h, slant, want_hidden);
            prop_assert!(same, "passing blocks changes the drawing or the silhouette");
            // Hidden pieces are settled only where hidden runs are not wanted.
            let (same, _) = both_ways(&HIDDEN_WHOLE, &h, slant, false);
            prop_assert!(same, "settling hidden pieces changes the drawing or the silhouette");
            let single = wireframe_with(&h, slant, want_hidden, false);
            let general = wireframe_with(&h, slant, want_hidden, true);
            prop_assert_eq!(single, general);
        }
    }
}

#[cfg(test)]
mod anchor_breaks {
    use super::*;

    fn pts(a: &[(f64, f64)]) -> Vec<DVec2> {
        a.iter().map(|&(x, y)| DVec2::new(x, y)).collect()
    }

    fn made(line: &[DVec2]) -> Option<Vec<(f64, f64)>> {
        Anchor::new(line).map(|a| a.pts.iter().map(|p| (p.x, p.y)).collect())
    }

    /// Two runs that meet at one page X across a break: the second starts after its first
    /// segment, with the break between.
    #[test]
    fn runs_meeting_at_a_break_make_an_anchor() {
        let n = f64::NAN;
        let line = pts(&[
            (0.0, 0.0),
            (1.0, 1.0),
            (2.0, 2.0),
            (n, n),
            (2.0, 9.0),
            (3.0, 6.0),
            (4.0, 7.0),
        ]);
        let a = made(&line).expect("an anchor");
        assert_eq!(a[..3], [(0.0, 0.0), (1.0, 1.0), (2.0, 2.0)]);
        assert!(a[3].0 == 2.5 && a[3].1.is_nan(), "the break: {a:?}");
        assert_eq!(a[4..], [(3.0, 6.0), (4.0, 7.0)]);
        // Right to left, the same reversed.
        let back: Vec<DVec2> = line.iter().rev().copied().collect();
        assert!(made(&back).is_some());
    }

    /// Runs an ulp apart have no page X between them for the break.
    #[test]
    fn runs_an_ulp_apart_make_an_anchor() {
        let n = f64::NAN;
        let x: f64 = 139.772_413_359_521_66;
        let next = f64::from_bits(x.to_bits() + 1);
        let line = pts(&[
            (100.0, 0.0),
            (x, 57.0),
            (n, n),
            (next, 0.0),
            (150.0, 1.0),
            (160.0, 2.0),
        ]);
        let a = made(&line).expect("an anchor");
        assert_eq!(a.len(), 5, "{a:?}");
        assert!(a.windows(2).all(|w| w[1].0 > w[0].0));
    }

    /// A step of no width inside a run covers nothing: left out, the rest is the anchor.
    #[test]
    fn a_step_of_no_width_is_left_out() {
        let line = pts(&[(0.0, 0.0), (1.0, 1.0), (1.0, 1.0 + 1e-13), (2.0, 3.0)]);
        assert_eq!(made(&line), Some(vec![(0.0, 0.0), (1.0, 1.0), (2.0, 3.0)]));
    }

    /// A line that turns back is no function of page X: still no anchor, with a break
    /// before it turns or without.
    #[test]
    fn a_line_that_turns_back_makes_none() {
        let n = f64::NAN;
        for tail in [
            &[(1.0, 2.0)][..],
            &[(n, n), (1.0, 2.0), (0.5, 3.0)],
            &[(n, n), (1.0, 2.0), (3.0, 3.0)],
        ] {
            let mut line = vec![(0.0, 0.0), (2.0, 1.0)];
            line.extend_from_slice(tail);
            assert_eq!(made(&pts(&line)), None, "{line:?}");
        }
    }
}
