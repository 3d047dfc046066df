//! The scene: all settings of one plot, and the pipeline that turns them into a drawing.
//!
//! [`prepare`] samples the expression, fits the projection to the page and lists the lines
//! as [`Items`] in the order the horizon engine must see them; [`remove_hidden`] runs the
//! engine over them and collects the visible runs; [`plot`] does both.
//!
//! The items are held flat (one array of points for all of them, and a small fixed record
//! per item): a wireframe has one item per strip piece, a million at 1000², and one heap
//! block or two each would cost more than tracing them.
//!
//! A large scene ([`SPLIT_POINTS`]) is cut into stripes at page X ([`cuts_of`]) for the
//! hidden-line stage: what hides a point lies at its page X, so each stripe has an engine
//! of its own, given the items' parts in its stripe, and the pieces of each item are
//! joined again across the cuts ([`pieces_with_cuts`] shows them for tests).
//!
//! # Order of a wireframe (`Lines::Both`)
//! Following the lecture (slides 13–14), the *primary* family is the one closer to
//! perpendicular to the view. Its lines are processed front to back; after each primary
//! line k, the pieces of the other family between line k−1 and line k are processed,
//! front to back among themselves, and only then line k. That order is right because at
//! any page X the point of such a piece lies on the domain line through that X between
//! lines k−1 and k, so it is in front of line k's point (it has the smaller z') and
//! behind everything of strips before. Among the pieces of one strip, the one with the
//! smaller coordinate along the view (x·sign(sin θ) for z-pieces) is in front.
//! Each piece and each line is anchored to line k−1: the surface joins them, so the strip
//! between them is covered once they are processed.

use glam::DVec2;

use crate::contour::Facing;
use crate::drawing::{Drawing, Family, Page, Path};
use crate::error::{num, Error, Result};
use crate::expr::Expression;
use crate::grid::{self, Clip, Grid, Refine};
use crate::horizon::{Anchor, Horizon, Kind, PieceBuf, DEFAULT_TOLERANCE_MM, JOIN_MM};
use crate::view::{order, Projection, Scaling, View};

/// Which lines are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lines {
    /// x-lines only: curves of constant z.
    X,
    /// z-lines only: curves of constant x.
    Z,
    /// Both families: the wireframe.
    Both,
}

impl Lines {
    /// Whether lines of `family` are drawn.
    pub fn draws(self, family: Family) -> bool {
        match self {
            Lines::X => family == Family::X,
            Lines::Z => family == Family::Z,
            Lines::Both => true,
        }
    }
}

/// What hides the drawn lines.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Occlusion {
    /// The opaque surface, refined in both directions to the sampling tolerance: lines
    /// between the drawn ones, and the other family, hide without being drawn.
    Surface,
    /// Only the drawn lines hide (the lecture's classic behaviour, ridgeline style).
    Lines,
}

/// Every setting of one plot.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The compiled expression y = f(x, z).
    pub expression: Expression,
    /// x range sampled, min < max.
    pub x_range: (f64, f64),
    /// z range sampled, min < max.
    pub z_range: (f64, f64),
    /// The y range kept; `None`: the rule of [`grid::auto_clip`].
    pub y_range: Option<(f64, f64)>,
    /// Samples along x (number of z-lines) and along z (number of x-lines), each ≥ 2.
    pub grid: (usize, usize),
    /// Which families are drawn.
    pub lines: Lines,
    /// What hides them.
    pub occlusion: Occlusion,
    /// How finely each line is sampled between grid points.
    pub refine: Refine,
    /// The view.
    pub view: View,
    /// The page, millimetres.
    pub page: Page,
    /// Margin on every side, millimetres.
    pub margin: f64,
    /// Pen width, millimetres.
    pub pen_width: f64,
    /// Visibility tolerance, millimetres (see [`crate::horizon`]).
    pub tolerance: f64,
    /// Height of the normalised box relative to its half-width of 1: the y extent of the
    /// samples is drawn from −height to +height.
    pub height: f64,
    /// Whether hidden runs are wanted too (they are not computed otherwise).
    pub want_hidden: bool,
}

/// A4 portrait, millimetres.
pub const A4: Page = Page {
    width: 210.0,
    height: 297.0,
};

/// Default sampling tolerance, page millimetres: lines are refined until within this of
/// the true curve (a plotter step). What hides and what is hidden are chords alike, so
/// a visibility decision can be off by both their errors: measured up to 1.2 times the
/// tolerance across a contour (tests/accuracy.rs), so the default keeps the picture
/// within 0.05 mm of the true surface — two plotter steps, a sixth of a fine pen.
pub const DEFAULT_SAMPLING_MM: f64 = 0.025;

/// The largest page side, millimetres (10 m): beyond it tolerances in mm mean nothing.
pub const MAX_PAGE_MM: f64 = 10_000.0;

/// The finest sampling tolerance accepted, millimetres (0.1 µm): finer only costs memory.
pub const MIN_SAMPLING_MM: f64 = 1e-4;

/// The smallest visibility tolerance, millimetres: below the rounding of page
/// coordinates a tie could no longer be told from a line (a line that goes back over
/// itself would be inked twice).
pub const MIN_VISIBILITY_MM: f64 = 1e-6;

/// The tallest box `--height` may ask for, relative to its half-width.
pub const MAX_HEIGHT: f64 = 1000.0;

/// The most points a line may be sampled at with `--samples`.
pub const MAX_LINE_POINTS: usize = 100_000;

/// How many primary lines (each with the strip of pieces before it) a wireframe traces at
/// a time, in parallel, before laying them out: enough to keep both threads busy, few
/// enough that the traced buffers stay small next to the laid-out items.
pub const TRACE_BATCH: usize = 32;

/// The most occluder intervals put in a grid interval in [`Occlusion::Surface`] (see
/// `factor`): `tanh(5*x)` at grid 15 needs 9, `tanh(50*x)` at grid 40 13 at 0.05 mm.
pub const MAX_OCCLUDER_REFINE: usize = 16;

/// The occluder intervals per grid interval for a surface that [`MAX_OCCLUDER_REFINE`]
/// would not resolve (see `factor`).
pub const UNRESOLVED_OCCLUDER_REFINE: usize = 8;

/// The most lattice points the occluder refinement may create (about 100 MB of samples
/// and page points); beyond it the refinement is reduced.
pub const MAX_LATTICE: usize = 4_000_000;

impl Scene {
    /// A scene with the documented defaults: x and z in −3..3, a 40×40 grid, the
    /// wireframe, surface occlusion, adaptive sampling to 0.05 mm, view 30,30, A4, 10 mm
    /// margins, 0.3 mm pen.
    pub fn new(expression: Expression) -> Scene {
        Scene {
            expression,
            x_range: (-3.0, 3.0),
            z_range: (-3.0, 3.0),
            y_range: None,
            grid: (40, 40),
            lines: Lines::Both,
            occlusion: Occlusion::Surface,
            refine: Refine::Adaptive(DEFAULT_SAMPLING_MM),
            view: View::default(),
            page: A4,
            margin: 10.0,
            pen_width: 0.3,
            tolerance: DEFAULT_TOLERANCE_MM,
            height: 0.5,
            want_hidden: false,
        }
    }

    /// Checks every setting; the library's entry points call it first.
    pub fn validate(&self) -> Result<()> {
        check_range("--x-range", self.x_range)?;
        check_range("--z-range", self.z_range)?;
        if let Some(r) = self.y_range {
            check_range("--y-range", r)?;
        }
        grid::check_size(self.grid.0, self.grid.1)?;
        View::new(self.view.azimuth, self.view.elevation)?;
        let Page { width, height } = self.page;
        if !(width.is_finite() && height.is_finite() && width > 0.0 && height > 0.0) {
            return Err(Error::setting(
                "--page",
                "width and height must be positive",
            ));
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err(Error::setting(
                "--margin",
                "must be a non-negative number of mm",
            ));
        }
        if 2.0 * self.margin >= width.min(height) {
            return Err(Error::setting(
                "--margin",
                format!(
                    "{} mm on each side leaves no room on a {width} x {height} mm page",
                    self.margin
                ),
            ));
        }
        if width > MAX_PAGE_MM || height > MAX_PAGE_MM {
            return Err(Error::setting(
                "--page",
                format!(
                    "{} x {} mm is larger than the {MAX_PAGE_MM} mm a side this tool plots",
                    num(width),
                    num(height)
                ),
            ));
        }
        if !(self.pen_width.is_finite() && self.pen_width > 0.0) {
            return Err(Error::setting(
                "--pen-width",
                "must be a positive number of mm",
            ));
        }
        if !(self.tolerance.is_finite() && self.tolerance >= MIN_VISIBILITY_MM) {
            return Err(Error::setting(
                "tolerance",
                "must be at least 1e-6 mm (MIN_VISIBILITY_MM)",
            ));
        }
        match self.refine {
            Refine::Adaptive(t) if !(t.is_finite() && t >= MIN_SAMPLING_MM) => {
                return Err(Error::setting(
                    "--tolerance",
                    format!("must be at least {MIN_SAMPLING_MM} mm, got {}", num(t)),
                ));
            }
            Refine::Uniform(0) => {
                return Err(Error::setting("--samples", "must be at least 2"));
            }
            Refine::Uniform(n)
                if n.saturating_mul(self.grid.0.max(self.grid.1)) > MAX_LINE_POINTS =>
            {
                return Err(Error::setting(
                    "--samples",
                    format!("more than {MAX_LINE_POINTS} points per line"),
                ));
            }
            _ => {}
        }
        if !(self.height.is_finite() && (0.0..=MAX_HEIGHT).contains(&self.height)) {
            return Err(Error::setting(
                "--height",
                format!("must be a non-negative number, at most {MAX_HEIGHT}"),
            ));
        }
        Ok(())
    }
}

/// Checks a range: finite, and min < max.
pub fn check_range(what: &str, (lo, hi): (f64, f64)) -> Result<()> {
    if !(lo.is_finite() && hi.is_finite()) {
        return Err(Error::setting(what, "both ends must be finite numbers"));
    }
    if lo >= hi {
        return Err(Error::setting(
            what,
            format!(
                "the minimum must be less than the maximum, got {}:{}",
                num(lo),
                num(hi)
            ),
        ));
    }
    // The page's millimetres per unit of the range reach the page's size over the half
    // width: on the largest page that must stay finite, or the projection overflows.
    if !(MAX_PAGE_MM / (0.5 * hi - 0.5 * lo)).is_finite() {
        return Err(Error::setting(
            what,
            format!(
                "the range {}:{} is too narrow to scale (its width is below about 1.1e-304)",
                num(lo),
                num(hi)
            ),
        ));
    }
    Ok(())
}

/// The most anchors one item has: a far line of a wireframe strip is joined to the line in
/// front and to the strip's two edge pieces (see the module doc).
pub const MAX_ITEM_ANCHORS: usize = 3;

/// One line handed to the horizon engine, as [`Items`] hands it out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Item<'a> {
    /// Page points in processing order; NaN points are breaks.
    pub points: &'a [DVec2],
    /// The earlier items this one is joined to by surface: at each page X the strip
    /// reaches from this line to the first of them that is defined there.
    pub anchors: &'a [u32],
    /// Whether its visible pieces are drawn (otherwise it only hides).
    pub draw: bool,
    /// The family of the curve it belongs to.
    pub family: Family,
    /// Index of that curve within its family's grid lines (row j for x-lines, column i
    /// for z-lines); meaningful only for drawn items.
    pub line: usize,
    /// The curve's constant coordinate: z for x-lines, x for z-lines.
    pub at: f64,
}

/// What [`Items`] keeps of an item besides its points: 24 bytes, a million of them at 1000².
#[derive(Debug, Clone, Copy, PartialEq)]
struct Meta {
    /// Where its points end in [`Items::points`] (they start where the item before ends).
    end: usize,
    /// Its anchors, the unused slots [`NO_ANCHOR`].
    anchors: [u32; MAX_ITEM_ANCHORS],
    /// Its curve in [`Items::curves`].
    curve: u32,
}

/// An unused anchor slot of [`Meta`].
const NO_ANCHOR: u32 = u32::MAX;

/// Item index `x` as an anchor slot of [`Meta`].
///
/// # Panics
/// If it is [`NO_ANCHOR`] or more.
fn anchor_index(x: usize) -> u32 {
    u32::try_from(x)
        .ok()
        .filter(|&x| x != NO_ANCHOR)
        .expect("anchor index below u32::MAX")
}

/// What the items of one curve share (the z-pieces of one z-line across all strips).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Curve {
    draw: bool,
    family: Family,
    line: usize,
    at: f64,
}

/// The lines handed to the horizon engine, in processing order: the points of all of them
/// in one array, per item a small fixed record, and per curve what its items share.
#[derive(Debug, Clone, PartialEq)]
pub struct Items {
    points: Vec<DVec2>,
    meta: Vec<Meta>,
    curves: Vec<Curve>,
    /// The box of `points` as [`Projection::extend_extent`] makes it, kept as they are
    /// pushed (each item's while it is in cache), so that the refit need not read them all
    /// again; `None` once points are replaced.
    extent: Option<[f64; 4]>,
    /// Per item, the last item that names it as an anchor (0 if none), kept as items are
    /// pushed, so that the hidden-line stage need not go over every item's anchors first.
    last_use: Vec<u32>,
}

impl Default for Items {
    fn default() -> Items {
        Items {
            points: Vec::new(),
            meta: Vec::new(),
            curves: Vec::new(),
            extent: Some(Projection::EMPTY_EXTENT),
            last_use: Vec::new(),
        }
    }
}

impl Items {
    /// No items.
    pub fn new() -> Items {
        Items::default()
    }

    /// No items, with room for `points` points and `items` items.
    pub fn with_capacity(points: usize, items: usize) -> Items {
        Items {
            points: Vec::with_capacity(points),
            meta: Vec::with_capacity(items),
            last_use: Vec::with_capacity(items),
            ..Items::default()
        }
    }

    /// How many items there are.
    pub fn len(&self) -> usize {
        self.meta.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.meta.is_empty()
    }

    /// Item `i`.
    ///
    /// # Panics
    /// If `i` is not below [`Items::len`].
    #[inline]
    pub fn get(&self, i: usize) -> Item<'_> {
        let m = &self.meta[i];
        let start = if i == 0 { 0 } else { self.meta[i - 1].end };
        let n = m.anchors.iter().take_while(|&&a| a != NO_ANCHOR).count();
        let c = &self.curves[m.curve as usize];
        Item {
            points: &self.points[start..m.end],
            anchors: &m.anchors[..n],
            draw: c.draw,
            family: c.family,
            line: c.line,
            at: c.at,
        }
    }

    /// The items in order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = Item<'_>> + '_ {
        (0..self.len()).map(|i| self.get(i))
    }

    /// The segments of all items: each item's points less one (none for an item of no
    /// point), counted from where the items end, without making an [`Item`] of each.
    pub fn segments(&self) -> usize {
        let mut start = 0;
        let mut n = 0;
        for m in &self.meta {
            n += (m.end - start).saturating_sub(1);
            start = m.end;
        }
        n
    }

    /// The points of all items, one after the other.
    pub fn points(&self) -> &[DVec2] {
        &self.points
    }

    /// Adds a curve with the fields of [`Item`] its items share; returns its number for
    /// [`Items::push`].
    ///
    /// # Panics
    /// Beyond `u32::MAX` curves.
    pub fn add_curve(&mut self, draw: bool, family: Family, line: usize, at: f64) -> usize {
        assert!(self.curves.len() < u32::MAX as usize, "too many curves");
        self.curves.push(Curve {
            draw,
            family,
            line,
            at,
        });
        self.curves.len() - 1
    }

    /// Appends an item of curve `curve` (from [`Items::add_curve`]).
    ///
    /// # Panics
    /// If it has more than [`MAX_ITEM_ANCHORS`] anchors, an anchor is not an item pushed
    /// before it, or the curve does not exist.
    pub fn push(&mut self, points: &[DVec2], anchors: &[usize], curve: usize) {
        self.push_boxed(points, anchors, curve, Projection::points_extent(points));
    }

    /// Widens the box kept of the points by `e`, the box of points being pushed.
    fn extend_extent(&mut self, e: [f64; 4]) {
        if let Some(k) = &mut self.extent {
            *k = Projection::union_extent(*k, e);
        }
    }

    /// The pieces of one strip, their points one after the other in `points` (whose box
    /// is `extent`), piece `n` ending at `ends[n]` there, of curve `curves[n]`: each
    /// anchored to the piece before it (but the first) and to item `front`, as
    /// [`Items::push`] would push them one by one, in one copy.
    ///
    /// # Panics
    /// As [`Items::push`].
    fn push_strip(
        &mut self,
        points: &[DVec2],
        ends: &[usize],
        (front, curves): (usize, &[usize]),
        extent: [f64; 4],
    ) {
        assert_eq!(ends.len(), curves.len(), "one curve a piece");
        assert!(
            curves.iter().all(|&c| c < self.curves.len()),
            "no such curve"
        );
        let first = self.meta.len();
        let front = anchor_index(front);
        assert!((front as usize) < first, "the anchor is an earlier item");
        // The last piece's anchor is the one before it: checked once for all.
        anchor_index((first + ends.len()).saturating_sub(1));
        self.extend_extent(extent);
        let base = self.points.len();
        self.points.extend_from_slice(points);
        // Each piece is named by the next one, the last by none yet, and `front` by every
        // piece, the last of them last.
        if !ends.is_empty() {
            let last = first + ends.len() - 1;
            self.last_use.extend((first + 1..=last).map(|i| i as u32));
            self.last_use.push(0);
            self.last_use[front as usize] = last as u32;
        }
        self.meta
            .extend(ends.iter().zip(curves).enumerate().map(|(n, (&end, &c))| {
                let mut anchors = [NO_ANCHOR; MAX_ITEM_ANCHORS];
                if n == 0 {
                    anchors[0] = front;
                } else {
                    (anchors[0], anchors[1]) = ((first + n - 1) as u32, front);
                }
                Meta {
                    end: base + end,
                    anchors,
                    curve: c as u32,
                }
            }));
    }

    /// [`Items::push`] of points whose box is `extent`, found already.
    fn push_boxed(&mut self, points: &[DVec2], anchors: &[usize], curve: usize, extent: [f64; 4]) {
        assert!(
            anchors.len() <= MAX_ITEM_ANCHORS,
            "at most {MAX_ITEM_ANCHORS} anchors per item"
        );
        assert!(curve < self.curves.len(), "no curve {curve}");
        let mut a = [NO_ANCHOR; MAX_ITEM_ANCHORS];
        for (slot, &x) in a.iter_mut().zip(anchors) {
            *slot = anchor_index(x);
        }
        let i = self.meta.len() as u32;
        assert!(
            a.iter().all(|&x| x == NO_ANCHOR || x < i),
            "anchors are earlier items"
        );
        self.last_use.push(0);
        for &x in &a[..anchors.len()] {
            // Items are pushed in order: this one is the last to name `x` so far.
            self.last_use[x as usize] = i;
        }
        self.extend_extent(extent);
        self.points.extend_from_slice(points);
        self.meta.push(Meta {
            end: self.points.len(),
            anchors: a,
            curve: curve as u32,
        });
    }

    /// Gives the items named in `replaced` (item, points; in increasing item order) new
    /// points, the rest unchanged; one copy of the point array if anything is replaced.
    pub(crate) fn replace_points(&mut self, mut replaced: Vec<(usize, Vec<DVec2>)>) {
        if replaced.is_empty() {
            return;
        }
        replaced.sort_by_key(|r| r.0);
        let extra: usize = replaced.iter().map(|r| r.1.len()).sum();
        let mut points = Vec::with_capacity(self.points.len() + extra);
        let mut next = replaced.into_iter().peekable();
        let mut start = 0;
        for (i, m) in self.meta.iter_mut().enumerate() {
            match next.next_if(|r| r.0 == i) {
                Some((_, pts)) => points.extend_from_slice(&pts),
                None => points.extend_from_slice(&self.points[start..m.end]),
            }
            start = m.end;
            m.end = points.len();
        }
        self.points = points;
        self.extent = None;
    }
}

/// A scene ready for hidden-line removal.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The grid samples.
    pub grid: Grid,
    /// The projection, fitted to the page.
    pub projection: Projection,
    /// The y range kept.
    pub clip: Clip,
    /// Set when the pole rule chose the y range (see [`grid::auto_clip`]).
    pub auto_clip: Option<grid::AutoClip>,
    /// Occluder lines per grid interval, along x and along z (1: none).
    pub occluders: (usize, usize),
    /// Evaluations of f, grid and refinement together.
    pub evaluations: usize,
    /// A-posteriori error estimate, page mm: the largest miss found between a sampled
    /// midpoint and its chord, or the chord sag left between occluder lines, whichever
    /// is larger.
    pub error_estimate: f64,
    /// The lines, in processing order.
    pub items: Items,
}

/// Positions along one axis: the coordinate, and the grid index if it is a grid line.
type Positions = Vec<(f64, Option<usize>)>;

/// The grid coordinates `g` with `r − 1` evenly spaced positions put in each interval.
fn refined(g: &[f64], r: usize) -> Positions {
    let mut out = Vec::with_capacity((g.len() - 1) * r + 1);
    for (k, w) in g.windows(2).enumerate() {
        out.push((w[0], Some(k)));
        for m in 1..r {
            let t = m as f64 / r as f64;
            out.push((w[0] * (1.0 - t) + w[1] * t, None));
        }
    }
    out.push((g[g.len() - 1], Some(g.len() - 1)));
    out
}

/// One sag of [`sags`] (`along_x` for the z-lines, else the x-lines), the plain way:
/// the reference the tests hold [`sags`] to.
#[cfg(test)]
fn sag(page: &[DVec2], nx: usize, nz: usize, along_x: bool) -> f64 {
    let at = |i: usize, j: usize| page[j * nx + i];
    let mut worst: f64 = 0.0;
    let mut see = |v: f64| {
        if v.is_finite() {
            worst = worst.max(v);
        }
    };
    if along_x {
        for j in 0..nz {
            for i in 1..nx.saturating_sub(1) {
                see((at(i - 1, j) - 2.0 * at(i, j) + at(i + 1, j)).length() / 8.0);
            }
        }
    } else {
        for j in 1..nz.saturating_sub(1) {
            for i in 0..nx {
                see((at(i, j - 1) - 2.0 * at(i, j) + at(i, j + 1)).length() / 8.0);
            }
        }
    }
    for j in 1..nz.saturating_sub(1) {
        for i in 1..nx.saturating_sub(1) {
            let c = at(i, j);
            let (px, pz) = (
                0.5 * (at(i + 1, j) - at(i - 1, j)),
                0.5 * (at(i, j + 1) - at(i, j - 1)),
            );
            let dxx = at(i - 1, j) - 2.0 * c + at(i + 1, j);
            let dzz = at(i, j - 1) - 2.0 * c + at(i, j + 1);
            let dxz =
                0.25 * (at(i + 1, j + 1) - at(i + 1, j - 1) - at(i - 1, j + 1) + at(i - 1, j - 1));
            let (t, cross, across, own) = if along_x {
                (pz, px, dxx, dzz)
            } else {
                (px, pz, dzz, dxx)
            };
            let t2 = t.length_squared();
            if !t2.is_normal() {
                continue;
            }
            let b = -px.dot(pz) / t2;
            if b.abs() > 1.0 {
                continue;
            }
            let n = t.perp() / t2.sqrt();
            let curv = n.dot(across + 2.0 * b * dxz + b * b * own).abs();
            if n.dot(cross).abs() < curv {
                see(curv / 8.0);
            }
        }
    }
    worst
}

/// The [`grid::second_difference`]s of a lattice's page points along each family, laid
/// out as the lattice: every interval of a line predicts its sag from those at its two
/// ends, and each serves the two intervals around it and the two strip pieces across.
struct Seconds {
    /// Along the x-lines (within a row).
    along_x: Vec<f64>,
    /// Along the z-lines (within a column).
    along_z: Vec<f64>,
}

/// The sag, page mm, that the surface between neighbouring lines of one family shows
/// beyond them on the page, per grid interval across the family: first for the z-lines
/// (at the xᵢ, split by occluders along x), then for the x-lines; and the [`Seconds`] of
/// `page`. One pass over the rows, in parallel: both sags share the differences of each
/// point, and a sag is the largest of values never NaN or negative, the same in any
/// order. The occluder count it sets is capped by [`MAX_OCCLUDER_REFINE`] anyway, so a
/// pole cannot blow it up.
///
/// The largest of two estimates over the grid, from second differences of the page
/// samples (sag ≈ |Δ²|/8):
/// * the chord sag of the crossing lines (for z-lines, the x-lines) across one interval;
/// * the *envelope sag*: where the surface folds, the true silhouette is the envelope of
///   the family, and between two lines it bulges beyond both by the sag of the path that
///   crosses the family along the lines' page normal — not along the crossing lines,
///   which also slide along the family: that path's second difference adds the mixed
///   difference and the family's own curvature, Δ² = Δ²ₓₓ + 2b·Δ²ₓ𝓏 + b²·Δ²𝓏𝓏 with
///   b = −(Pₓ·P𝓏)/|P𝓏|² for the z-lines (its normal component counts), counted only
///   where the family folds within an interval (elsewhere the strips between lines
///   cover the surface). Without this term
///   the wave `sin(x)*cos(z)` (grid 15, view 30,30) peeked through 0.064 mm at 0.05 mm.
///   It is left out where |b| > 1 (the families within 45° of each other on the page):
///   there the other family's b is below 1 (their product is cos² of the page angle) and
///   its own estimate bounds the silhouette, which either family's lines trace.
fn sags(page: &[DVec2], nx: usize, nz: usize) -> (f64, f64, Seconds) {
    use rayon::prelude::*;
    let mut seconds = Seconds {
        along_x: vec![0.0; nx * nz],
        along_z: vec![0.0; nx * nz],
    };
    let (sx, sz) = seconds
        .along_x
        .par_chunks_mut(nx)
        .zip(seconds.along_z.par_chunks_mut(nx))
        .enumerate()
        .map(|(j, (row_x, row_z))| {
            let (mut wx, mut wz): (f64, f64) = (0.0, 0.0);
            // Row slices rather than `at`: its index arithmetic and bounds checks cost more
            // than the differences (a million points at 1000²).
            let row = |j: usize| &page[j * nx..(j + 1) * nx];
            let cur = row(j);
            // The rows either side, where both are (across the rows, the second
            // difference needs both).
            let around = (j > 0 && j + 1 < nz).then(|| (row(j - 1), row(j + 1)));
            for i in 0..nx {
                let dx = grid::second_difference(|i| cur[i], nx, i);
                let dz = match around {
                    Some((prev, next)) => grid::second_of(prev[i], cur[i], next[i]),
                    None => f64::INFINITY,
                };
                (row_x[i], row_z[i]) = (dx, dz);
                // The chord sags of the crossing lines (infinite at the ends: not seen).
                if (dx / 8.0).is_finite() {
                    wx = wx.max(dx / 8.0);
                }
                if (dz / 8.0).is_finite() {
                    wz = wz.max(dz / 8.0);
                }
            }
            let Some((prev, next)) = around else {
                return (wx, wz);
            };
            for i in 1..nx.saturating_sub(1) {
                let c = cur[i];
                let (px, pz) = (0.5 * (cur[i + 1] - cur[i - 1]), 0.5 * (next[i] - prev[i]));
                let dxx = cur[i - 1] - 2.0 * c + cur[i + 1];
                let dzz = prev[i] - 2.0 * c + next[i];
                let dxz = 0.25 * (next[i + 1] - prev[i + 1] - next[i - 1] + prev[i - 1]);
                let dot = px.dot(pz);
                if let Some(v) = envelope_sag(pz, px, dxx, dzz, dxz, dot) {
                    wx = wx.max(v);
                }
                if let Some(v) = envelope_sag(px, pz, dzz, dxx, dxz, dot) {
                    wz = wz.max(v);
                }
            }
            (wx, wz)
        })
        .reduce(|| (0.0, 0.0), |a, b| (a.0.max(b.0), a.1.max(b.1)));
    (sx, sz, seconds)
}

/// The envelope sag of [`sags`] at one point, if the family folds there: `t` the family's
/// tangent, `cross` its crossing derivative, `across` and `own` the crossing and the own
/// second difference, `dxz` the mixed one and `dot` the product of the two derivatives.
#[inline]
fn envelope_sag(
    t: DVec2,
    cross: DVec2,
    across: DVec2,
    own: DVec2,
    dxz: DVec2,
    dot: f64,
) -> Option<f64> {
    let t2 = t.length_squared();
    // No tangent (or a subnormal one, whose b would overflow): nothing to say.
    if !t2.is_normal() {
        return None;
    }
    let b = -dot / t2;
    if b.abs() > 1.0 {
        return None;
    }
    let n = t.perp() / t2.sqrt();
    // The lines' offset along the normal, d(s) over the crossing index s: its slope
    // d′ = n·P_cross and curvature d″. The strip between two lines is covered, so the
    // surface bulges beyond them only where d turns within it: where the family folds,
    // |d′| < |d″| within one interval.
    let curv = n.dot(across + 2.0 * b * dxz + b * b * own).abs();
    (n.dot(cross).abs() < curv && (curv / 8.0).is_finite()).then_some(curv / 8.0)
}

/// How many occluder intervals a grid interval needs so that a sag of `sag` mm falls
/// below `tol` (r intervals cut it by r²), if at most [`MAX_OCCLUDER_REFINE`] do. A sag
/// that needs more (a pole's, noise's, a function far faster than the grid: the grid
/// samples say little about what lies between them) gets
/// [`UNRESOLVED_OCCLUDER_REFINE`]: more lines would multiply the cost for an estimate
/// the samples cannot back, and the error estimate reports what is left.
fn factor(sag: f64, tol: f64) -> usize {
    let r = (sag / tol).sqrt().ceil();
    if r > MAX_OCCLUDER_REFINE as f64 {
        UNRESOLVED_OCCLUDER_REFINE
    } else {
        (r as usize).max(1)
    }
}

/// Samples the scene, fits it to the page and orders its lines.
pub fn prepare(scene: &Scene) -> Result<Prepared> {
    scene.validate()?;
    let expr = &scene.expression;
    let (nx, nz) = scene.grid;
    let grid = grid::sample(expr, scene.x_range, scene.z_range, nx, nz)?;
    let evaluations = nx * nz;
    let (clip, auto_clip) = match scene.y_range {
        Some((lo, hi)) => (Clip { lo, hi }, None),
        None => match grid::auto_clip(expr, &grid) {
            Some(a) => (a.clip, Some(a)),
            None => (Clip::NONE, None),
        },
    };
    let kept = |y: f64| if clip.keeps(y) { y } else { f64::NAN };
    let extent = grid
        .ys
        .iter()
        .copied()
        .map(kept)
        .fold(None, |acc: Option<(f64, f64)>, y| {
            if y.is_nan() {
                return acc;
            }
            Some(match acc {
                None => (y, y),
                Some((lo, hi)) => (if y < lo { y } else { lo }, if y > hi { y } else { hi }),
            })
        });
    let Some(y_extent) = extent else {
        return Err(Error::setting(
            "expression",
            if clip == Clip::NONE {
                "it is undefined (NaN or infinite) at every sample of the domain".to_string()
            } else {
                format!("no sample lies in the y range {}:{}", clip.lo, clip.hi)
            },
        ));
    };
    let (prepared, seen) = build(scene, grid, clip, auto_clip, y_extent, evaluations);
    // Refinement can find values far outside those of the grid samples (a spike between
    // them): a box normalised to the samples alone would then make the drawing tall and
    // the refit would shrink it to nothing. Build again with the extent found, once.
    match seen {
        Some((lo, hi))
            if (0.5 * hi - 0.5 * lo) > REFIT_GROWTH * (0.5 * y_extent.1 - 0.5 * y_extent.0) =>
        {
            let again = build(scene, prepared.grid, clip, prepared.auto_clip, (lo, hi), 0);
            let mut p = again.0;
            p.evaluations += prepared.evaluations;
            Ok(p)
        }
        _ => Ok(prepared),
    }
}

/// How much wider than the grid samples' y extent the values found by refinement may be
/// before the box is normalised again with them (a ratio of half-heights).
pub const REFIT_GROWTH: f64 = 2.0;

/// The stages after sampling, with the box normalised to `y_extent`; also the y extent of
/// the values refinement found beyond it, if any.
fn build(
    scene: &Scene,
    grid: Grid,
    clip: Clip,
    auto_clip: Option<grid::AutoClip>,
    y_extent: (f64, f64),
    mut evaluations: usize,
) -> (Prepared, Option<(f64, f64)>) {
    let expr = &scene.expression;
    let (nx, nz) = scene.grid;
    let kept = |y: f64| if clip.keeps(y) { y } else { f64::NAN };
    let scaling = Scaling::new(scene.x_range, scene.z_range, y_extent, scene.height);
    // One pass, row by row in parallel, puts every sample into the unscaled page plane
    // and boxes them (least and greatest values are the same in any order); the fit then
    // scales the kept plane points to the page. Each point is computed alone and the
    // scaling is that of `to_page`, so the threads change nothing.
    use rayon::prelude::*;
    let unfitted = Projection::new(scaling, scene.view);
    let mut page = vec![DVec2::ZERO; nx * nz];
    let extent = page
        .par_chunks_mut(nx)
        .enumerate()
        .map(|(j, row)| {
            let (ys, z) = (&grid.ys[j * nx..(j + 1) * nx], grid.zs[j]);
            let mut e = Projection::EMPTY_EXTENT;
            for ((p, &x), &y) in row.iter_mut().zip(&grid.xs).zip(ys) {
                *p = unfitted.plane(x, kept(y), z);
                e = Projection::extend_extent(e, *p);
            }
            e
        })
        .reduce(|| Projection::EMPTY_EXTENT, Projection::union_extent);
    let projection = unfitted.fit_extent(extent, scene.page, scene.margin);
    page.par_chunks_mut(nx).for_each(|row| {
        for p in row {
            *p = projection.plane_to_page(*p);
        }
    });

    let sag_tol = match scene.refine {
        Refine::Adaptive(t) => t,
        Refine::Uniform(_) => DEFAULT_SAMPLING_MM,
    };
    let (sx, sz, seconds) = sags(&page, nx, nz);
    let (mut rx, mut rz) = match scene.occlusion {
        Occlusion::Lines => (1, 1),
        Occlusion::Surface => (factor(sx, sag_tol), factor(sz, sag_tol)),
    };
    while ((nx - 1) * rx + 1) * ((nz - 1) * rz + 1) > MAX_LATTICE.max(nx * nz) {
        if rx >= rz {
            rx -= 1;
        } else {
            rz -= 1;
        }
    }
    let occluder_sag = match scene.occlusion {
        Occlusion::Lines => 0.0,
        Occlusion::Surface => (sx / (rx * rx) as f64).max(sz / (rz * rz) as f64),
    };
    let scale_before = projection.scale;
    let px = refined(&grid.xs, rx);
    let pz = refined(&grid.zs, rz);
    // Without occluder lines the lattice is the grid itself: borrowed, not copied.
    let refined_lattice = if rx == 1 && rz == 1 {
        None
    } else {
        evaluations += px.len() * pz.len();
        Some(grid::sample_at(
            expr,
            px.iter().map(|p| p.0).collect(),
            pz.iter().map(|p| p.0).collect(),
        ))
    };
    let lattice = refined_lattice.as_ref().unwrap_or(&grid);
    // The second differences are the grid's: they serve the lattice only if it is the
    // grid (a refined one is larger, and its lines work them out as they go).
    let seconds = (rx == 1 && rz == 1).then_some(seconds);
    let lattice_page = if rx == 1 && rz == 1 {
        page
    } else {
        let nxl = px.len();
        let mut out = vec![DVec2::ZERO; nxl * pz.len()];
        out.par_chunks_mut(nxl).enumerate().for_each(|(j, row)| {
            for (i, p) in row.iter_mut().enumerate() {
                *p = projection.to_page(px[i].0, kept(lattice.y(i, j)), pz[j].0);
            }
        });
        out
    };
    let lines = Lines3 {
        scene,
        proj: &projection,
        clip,
        lattice,
        px: &px,
        pz: &pz,
        page: lattice_page,
        seconds,
        y_extent,
    };
    let (mut items, traced) = match (scene.occlusion, scene.lines) {
        (Occlusion::Lines, Lines::X) => lines.single(Family::X),
        (Occlusion::Lines, Lines::Z) => lines.single(Family::Z),
        _ => lines.wireframe(),
    };
    evaluations += traced.evals;
    let sampling_error = traced.dev;
    let projection = refit(&mut items, projection, scene.page, scene.margin);
    let beyond = traced
        .beyond
        .map(|(lo, hi)| (lo.min(y_extent.0), hi.max(y_extent.1)));
    let prepared = Prepared {
        grid,
        projection,
        clip,
        auto_clip,
        occluders: (rx, rz),
        evaluations,
        // The refit scales the page: the estimate scales with it.
        error_estimate: sampling_error.max(occluder_sag) * projection.scale / scale_before,
        items,
    };
    (prepared, beyond)
}

/// Scales and moves every item point, and the projection with them, so that the drawing
/// fills the page less its margins and is centred: refinement can find points beyond the
/// grid samples that the first fit saw. The map is a similarity, so relative errors keep.
fn refit(items: &mut Items, proj: Projection, page: Page, margin: f64) -> Projection {
    use rayon::prelude::*;
    // The box of the finite points, kept while they were pushed or else found in
    // parallel: in the total order, so the same box however the points are grouped
    // (`Projection::union_extent`).
    let all = || {
        items
            .points
            .par_chunks(REFIT_CHUNK)
            .map(Projection::points_extent)
            .reduce(|| Projection::EMPTY_EXTENT, Projection::union_extent)
    };
    debug_assert!(
        items.extent.is_none_or(|e| e == all()),
        "the box kept is the points' box"
    );
    let [x0, x1, y0, y1] = items.extent.unwrap_or_else(all);
    let (lo, hi) = (DVec2::new(x0, y0), DVec2::new(x1, y1));
    if !(lo.x <= hi.x && lo.y <= hi.y) {
        return proj;
    }
    let (aw, ah) = (page.width - 2.0 * margin, page.height - 2.0 * margin);
    let size = hi - lo;
    let kx = if size.x > 0.0 {
        aw / size.x
    } else {
        f64::INFINITY
    };
    let ky = if size.y > 0.0 {
        ah / size.y
    } else {
        f64::INFINITY
    };
    let k = kx.min(ky);
    let k = if k.is_finite() { k } else { 1.0 };
    let new_lo = DVec2::new(
        margin + 0.5 * (aw - k * size.x),
        margin + 0.5 * (ah - k * size.y),
    );
    // Rounding may put a point a few ulps past the page edge when the margin is 0.
    let map = |p: DVec2| {
        let q = new_lo + (p - lo) * k;
        DVec2::new(q.x.clamp(0.0, page.width), q.y.clamp(0.0, page.height))
    };
    // Each point on its own: the threads change nothing.
    items
        .points
        .par_iter_mut()
        .with_min_len(1 << 14)
        .for_each(|p| {
            if p.is_finite() {
                *p = map(*p);
            }
        });
    items.extent = None;
    let o = map(DVec2::new(proj.ox, proj.oy));
    Projection {
        scale: proj.scale * k,
        ox: o.x,
        oy: o.y,
        ..proj
    }
}

/// Points per chunk of the refit's parallel box: large enough that a chunk costs far more
/// than handing it to a thread.
const REFIT_CHUNK: usize = 1 << 16;

/// Builds the lines of a scene from the lattice of samples.
struct Lines3<'a> {
    scene: &'a Scene,
    proj: &'a Projection,
    clip: Clip,
    lattice: &'a Grid,
    /// Lattice positions along x and along z.
    px: &'a Positions,
    pz: &'a Positions,
    /// Page points of the lattice (clipped values NaN), row by row (z), as the lattice.
    page: Vec<DVec2>,
    /// Their second differences along each family, if worked out already.
    seconds: Option<Seconds>,
    /// The y extent the box was normalised to.
    y_extent: (f64, f64),
}

/// A line or piece to trace: family, line, first and last lattice point along it.
type Job = (Family, usize, usize, usize);

/// What tracing one job (or all of them) found besides the points: the evaluations made,
/// the largest sampling error (page mm) and the range of the kept values beyond the y
/// extent.
#[derive(Clone, Copy)]
struct Traced {
    evals: usize,
    dev: f64,
    beyond: Option<(f64, f64)>,
}

/// Widens `beyond`, the range of the kept values found outside `extent`, by `y` if it
/// lies outside (a value not kept must not be given).
#[inline(always)]
fn note_beyond(beyond: &mut Option<(f64, f64)>, (lo, hi): (f64, f64), y: f64) {
    if y < lo || y > hi {
        let (l, h) = beyond.unwrap_or((y, y));
        *beyond = Some((l.min(y), h.max(y)));
    }
}

/// One lattice line as tracing reads it: its point t is entry `base + t·stride` of the
/// lattice's values, page points and second differences.
struct LatticeLine<'s> {
    /// Positions along the line.
    along: &'s [(f64, Option<usize>)],
    ys: &'s [f64],
    page: &'s [DVec2],
    /// The second differences along the line's family, if worked out already.
    seconds: Option<&'s [f64]>,
    base: usize,
    stride: usize,
}

impl LatticeLine<'_> {
    /// Point t: its position along the line, its value and its page point.
    #[inline(always)]
    fn sample(&self, t: usize) -> (f64, f64, DVec2) {
        let i = self.base + t * self.stride;
        (self.along[t].0, self.ys[i], self.page[i])
    }

    /// The sag the samples predict for interval (i, i + 1) ([`grid::predicted_sag`]).
    #[inline(always)]
    fn bend(&self, i: usize) -> f64 {
        let n = self.along.len();
        match self.seconds {
            Some(table) => grid::predicted_sag_of(|t| table[self.base + t * self.stride], n, i),
            None => grid::predicted_sag(|t| self.page[self.base + t * self.stride], n, i),
        }
    }
}

/// Evaluations of f an interval that every line and piece may spend refining at least in
/// the first pass of the scene's budget (`Budget`): depth 0 and 1 of an interval cost
/// 2 + 6.
pub const PROBE_EVALS: usize = 8;

/// The scene's refinement budget, evaluations of f per lattice line (both families
/// counted where both are traced): half of [`grid::LINE_EVALS`], and far above what
/// functions the lattice resolves spend on average (the spike `exp(-10000*(x^2+z^2))` at
/// grid 200, the most measured: about 3 400), so they are refined as if there were no
/// budget; `sin(1e7*x)*cos(1e7*z)` at the default grid is held to 11 M evaluations
/// instead of 34 M.
pub const SCENE_LINE_EVALS: usize = 16_384;

/// The scene's refinement budget while its lines are traced.
///
/// A function that oscillates far faster than the lattice never converges, and at
/// [`grid::MAX_DEPTH`] every interval of every line and piece costs thousands of
/// evaluations and leaves as many segments of noise for the engine. So the scene has a
/// budget, [`SCENE_LINE_EVALS`] per lattice line. Every job (line or piece) is first
/// traced with its share of it by intervals, at least [`PROBE_EVALS`] an interval; the
/// jobs that spent their share (few, for a function the lattice resolves) share what is
/// left equally, up to [`grid::LINE_EVALS`] each, and are traced again if that is more
/// (`Lines3::settle`). A job that never reached its budget is exactly as if it had none,
/// and the shares are fixed before tracing, so the drawing does not depend on threads.
struct Budget {
    shares: Shares,
    /// Evaluations made so far, and the error and extent found by the jobs kept.
    found: Traced,
    /// The jobs that spent their first share: item, job, what the first pass found.
    spent: Vec<(usize, Job, Traced)>,
}

/// The scene's budget and the lattice intervals its jobs span, for the first shares.
#[derive(Clone, Copy)]
struct Shares {
    total: usize,
    intervals: usize,
    /// The share of a job of one interval (a wireframe's strip piece, a million at
    /// 1000²), computed once.
    one: usize,
}

impl Shares {
    fn new(total: usize, intervals: usize) -> Shares {
        let mut s = Shares {
            total,
            intervals,
            one: 0,
        };
        s.one = s.of(1);
        s
    }

    /// The first share of `job`: its part of the budget by intervals, at least
    /// [`PROBE_EVALS`] an interval, at most [`grid::LINE_EVALS`].
    #[inline]
    fn probe(&self, job: &Job) -> usize {
        match job.2.abs_diff(job.3) {
            1 => self.one,
            n => self.of(n),
        }
    }

    /// Whether `job`, traced as `t`, spent its first share (see [`Budget`]).
    #[inline]
    fn spent(&self, job: &Job, t: &Traced) -> bool {
        t.evals >= self.probe(job)
    }

    /// The first share of a job of `n` intervals.
    fn of(&self, n: usize) -> usize {
        let share = (self.total as f64 * n as f64 / self.intervals as f64) as usize;
        share.max(PROBE_EVALS * n).min(grid::LINE_EVALS)
    }
}

impl Budget {
    /// Counts one job of the first pass, traced as item `item`.
    fn record(&mut self, item: usize, job: Job, t: Traced) {
        if self.shares.spent(&job, &t) {
            self.spend(item, job, t);
        } else {
            self.found.join(&t);
        }
    }

    /// Counts a job of the first pass that spent its share, traced as item `item`.
    fn spend(&mut self, item: usize, job: Job, t: Traced) {
        self.found.evals += t.evals;
        self.spent.push((item, job, t));
    }
}

impl Traced {
    /// Nothing traced.
    const NONE: Traced = Traced {
        evals: 0,
        dev: 0.0,
        beyond: None,
    };

    /// Adds another job's evaluations, error and extent: in any order, the same.
    fn join(&mut self, t: &Traced) {
        self.evals += t.evals;
        self.dev = self.dev.max(t.dev);
        if let Some((lo, hi)) = t.beyond {
            let (l0, h0) = self.beyond.unwrap_or((lo, hi));
            self.beyond = Some((l0.min(lo), h0.max(hi)));
        }
    }
}

impl Lines3<'_> {
    fn positions(&self, f: Family) -> &Positions {
        // The positions of the lines of a family: x-lines sit at z positions.
        match f {
            Family::X => self.pz,
            Family::Z => self.px,
        }
    }

    /// Traces line `k` of family `f` from lattice point `t0` to `t1` (either direction),
    /// refined, spending at most about `budget` evaluations (see [`grid::Tracer::budget`]).
    fn trace(&self, job: Job, budget: usize) -> (Vec<DVec2>, Traced) {
        let mut out = Vec::new();
        let t = self.trace_into(job, budget, &mut out);
        (out, t)
    }

    /// Line `k` of family `f` as tracing reads it.
    fn lattice_line(&self, f: Family, k: usize) -> LatticeLine<'_> {
        let nx = self.px.len();
        let (base, stride) = match f {
            Family::X => (k * nx, 1),
            Family::Z => (k, nx),
        };
        LatticeLine {
            along: self.positions(f.other()),
            ys: &self.lattice.ys,
            page: &self.page,
            seconds: self.seconds.as_ref().map(|s| match f {
                Family::X => &s.along_x[..],
                Family::Z => &s.along_z[..],
            }),
            base,
            stride,
        }
    }

    /// A job of one interval (a strip piece, a million of them at 1000²) that the samples
    /// predict straight, sampled adaptively: its chord as the tracer would make it (the
    /// far end left out where it is the near one), and what tracing it found; `None` if
    /// it is not such a job. No tracer, no evaluation.
    #[inline(always)]
    fn chord(
        &self,
        line: &LatticeLine,
        t0: usize,
        t1: usize,
    ) -> Option<(DVec2, Option<DVec2>, Traced)> {
        if t0.abs_diff(t1) != 1 || !matches!(self.scene.refine, Refine::Adaptive(_)) {
            return None;
        }
        let (from, to) = (line.sample(t0), line.sample(t1));
        let kept = self.clip.keeps(from.1) && self.clip.keeps(to.1);
        let bend = line.bend(t0.min(t1));
        if !grid::predicted_straight(self.scene.refine, kept, bend) {
            return None;
        }
        let mut beyond = None;
        for y in [from.1, to.1] {
            note_beyond(&mut beyond, self.y_extent, y);
        }
        let traced = Traced {
            evals: 0,
            dev: 0.0f64.max(bend),
            beyond,
        };
        Some((from.2, (to.2 != from.2).then_some(to.2), traced))
    }

    /// [`Lines3::trace`] into `out`, which must be empty (the tracer compares each point
    /// with the one before).
    fn trace_into(&self, job: Job, budget: usize, out: &mut Vec<DVec2>) -> Traced {
        debug_assert!(out.is_empty(), "the tracer starts a fresh line");
        let (f, k, t0, t1) = job;
        if let Some((near, far, traced)) = self.chord(&self.lattice_line(f, k), t0, t1) {
            out.push(near);
            out.extend(far);
            return traced;
        }
        self.trace_curve_into(job, budget, out)
    }

    /// [`Lines3::trace_into`] of a job that is not a [`Lines3::chord`].
    fn trace_curve_into(&self, job: Job, budget: usize, out: &mut Vec<DVec2>) -> Traced {
        debug_assert!(out.is_empty(), "the tracer starts a fresh line");
        let (f, k, t0, t1) = job;
        let line = self.lattice_line(f, k);
        let c = self.positions(f)[k].0;
        let expr = &self.scene.expression;
        let proj = self.proj;
        let beyond: std::cell::Cell<Option<(f64, f64)>> = std::cell::Cell::new(None);
        let (ylo, yhi) = self.y_extent;
        let note = |y: f64| {
            // Tested here first: the cell is read and written only for a value outside.
            if y < ylo || y > yhi {
                let mut b = beyond.get();
                note_beyond(&mut b, self.y_extent, y);
                beyond.set(b);
            }
        };
        let adaptive = matches!(self.scene.refine, Refine::Adaptive(_));
        let count = t0.abs_diff(t1);
        // The lattice points with their page points, known already: the tracer calls
        // `page` for none of them, so their values beyond the extent are noted here. It
        // would have called it for every kept one (each is an end of a piece it draws).
        let point = |t: usize| {
            let s = line.sample(t);
            if self.clip.keeps(s.1) {
                note(s.1);
            }
            s
        };
        let mut from = point(t0);
        let mut tracer = grid::Tracer::new(
            |t: f64| match f {
                Family::X => expr.eval(t, c),
                Family::Z => expr.eval(c, t),
            },
            |t: f64, y: f64| {
                note(y);
                match f {
                    Family::X => proj.to_page(t, y, c),
                    Family::Z => proj.to_page(c, y, t),
                }
            },
            self.clip,
            self.scene.refine,
            budget,
            &mut *out,
        );
        tracer.start_at(from.1, from.2);
        for i in 0..count {
            let (a, b) = if t0 <= t1 {
                (t0 + i, t0 + i + 1)
            } else {
                (t0 - i, t0 - i - 1)
            };
            let bend = if adaptive {
                line.bend(a.min(b))
            } else {
                f64::INFINITY
            };
            let to = point(b);
            tracer.segment_at(from, to, bend);
            from = to;
        }
        let (evals, mut dev) = (tracer.evals, tracer.max_dev);
        if let Refine::Uniform(_) = self.scene.refine {
            // No midpoints were evaluated: estimate the chord error from the polyline's
            // own bends (half the spacing sags about a quarter as much).
            for w in out.windows(3) {
                if w.iter().all(|p| p.is_finite()) {
                    dev = dev.max(0.25 * grid::distance_to_segment(w[1], w[0], w[2]));
                }
            }
        }
        Traced {
            evals,
            dev: dev.max(0.0),
            beyond: beyond.get(),
        }
    }

    /// The scene's refinement budget for `lattice_lines` lattice lines whose jobs span
    /// `intervals` lattice intervals (see [`Budget`]).
    fn budget(&self, lattice_lines: usize, intervals: usize) -> Budget {
        Budget {
            shares: Shares::new(SCENE_LINE_EVALS * lattice_lines, intervals.max(1)),
            found: Traced::NONE,
            spent: Vec::new(),
        }
    }

    /// The second pass of the budget: the jobs that spent their share are traced again
    /// with an equal part of what is left (if that is more), and their items replaced;
    /// returns what both passes found.
    fn settle(&self, mut b: Budget, items: &mut Items) -> Traced {
        use rayon::prelude::*;
        if !b.spent.is_empty() {
            let left = b.shares.total.saturating_sub(b.found.evals);
            let share = (left / b.spent.len()).min(grid::LINE_EVALS);
            let spent = std::mem::take(&mut b.spent);
            let shares = b.shares;
            let again: Vec<(usize, Option<Vec<DVec2>>, Traced)> = spent
                .into_par_iter()
                .map(|(item, job, first)| {
                    if share > shares.probe(&job) {
                        let (pts, t) = self.trace(job, share);
                        (item, Some(pts), t)
                    } else {
                        // Kept as traced; its evaluations are counted already.
                        (item, None, Traced { evals: 0, ..first })
                    }
                })
                .collect();
            let mut replaced = Vec::new();
            for (item, pts, t) in again {
                b.found.join(&t);
                if let Some(pts) = pts {
                    replaced.push((item, pts));
                }
            }
            items.replace_points(replaced);
        }
        b.found
    }

    /// Adds line `k` of family `f` to `items` as a curve; returns its number.
    fn curve(&self, items: &mut Items, f: Family, k: usize) -> usize {
        let (at, grid_index) = self.positions(f)[k];
        items.add_curve(
            self.scene.lines.draws(f) && grid_index.is_some(),
            f,
            grid_index.unwrap_or(usize::MAX),
            at,
        )
    }

    /// Whole lines of one family, front to back, each anchored to the one before.
    fn single(&self, f: Family) -> (Items, Traced) {
        use rayon::prelude::*;
        let n_along = self.positions(f.other()).len();
        let (t0, t1) = if self.proj.points_ascending(f) {
            (0, n_along - 1)
        } else {
            (n_along - 1, 0)
        };
        let lines = order(self.positions(f).len(), self.proj.lines_ascending(f));
        let mut budget = self.budget(lines.len(), lines.len() * (n_along - 1));
        let shares = budget.shares;
        // Traced in parallel; the order of the items does not depend on the threads.
        let traced: Vec<(Vec<DVec2>, Traced)> = lines
            .par_iter()
            .map(|&k| {
                let job = (f, k, t0, t1);
                self.trace(job, shares.probe(&job))
            })
            .collect();
        let mut items = Items::new();
        for (&k, (pts, t)) in lines.iter().zip(traced) {
            let before: Option<usize> = items.len().checked_sub(1);
            let c = self.curve(&mut items, f, k);
            budget.record(items.len(), (f, k, t0, t1), t);
            items.push(&pts, before.as_slice(), c);
        }
        let traced = self.settle(budget, &mut items);
        (items, traced)
    }

    /// The wireframe order (see the module doc), over every lattice line.
    fn wireframe(&self) -> (Items, Traced) {
        use rayon::prelude::*;
        let p = self.proj.primary();
        let s = p.other();
        let n_s = self.positions(s).len();
        let (t0, t1) = if self.proj.points_ascending(p) {
            (0, n_s - 1)
        } else {
            (n_s - 1, 0)
        };
        let prim = order(self.positions(p).len(), self.proj.lines_ascending(p));
        let sec = order(n_s, self.proj.lines_ascending(s));
        // Lines of n_s − 1 intervals, and a piece of one interval per strip and line.
        let intervals = prim.len() * (n_s - 1) + (prim.len() - 1) * n_s;
        let mut budget = self.budget(prim.len() + n_s, intervals);
        // Every line and piece is traced in parallel, then laid out in processing order,
        // a batch of lines (each with the strip before it) at a time: freed buffers of one
        // batch serve the next, so the copy laid out never coexists with all the traced
        // buffers. A batch is laid out (on one thread, in order) while the next is traced,
        // so that the threads are not left idle meanwhile. The pieces of one strip go into
        // one buffer (points, and where each piece ends): one allocation per strip rather
        // than per piece.
        // With the box of their points, found here on the tracing threads rather than
        // by the layout, which is the one thread of this stage that others wait for.
        // A strip comes as its points, where each piece ends among them, what its pieces
        // that kept within their share found together, and those that spent it (by
        // place in the strip): the layout then copies the strip in one piece, and counts
        // only the pieces that spent their share one by one.
        type Strip = (
            Vec<DVec2>,
            Vec<usize>,
            Traced,
            Vec<(usize, Traced)>,
            [f64; 4],
        );
        type LineAndStrip = ((Vec<DVec2>, Traced, [f64; 4]), Option<Strip>);
        let shares = budget.shares;
        let trace_line_and_strip = |t: usize| -> LineAndStrip {
            let job = (p, prim[t], t0, t1);
            let (pts, traced) = self.trace(job, shares.probe(&job));
            let b = Projection::points_extent(&pts);
            let line = (pts, traced, b);
            let strip = (t > 0).then(|| {
                let (kp, k) = (prim[t - 1], prim[t]);
                let (mut pts, mut ends) = (Vec::new(), Vec::with_capacity(sec.len()));
                let (mut kept, mut spent) = (Traced::NONE, Vec::new());
                let mut one = Vec::new();
                for (n, &b) in sec.iter().enumerate() {
                    let job = (s, b, kp, k);
                    // A chord goes straight into the strip, rather than through a buffer
                    // of its own.
                    if let Some((near, far, traced)) = self.chord(&self.lattice_line(s, b), kp, k) {
                        pts.push(near);
                        pts.extend(far);
                        ends.push(pts.len());
                        // A chord spends no evaluations: never its share.
                        debug_assert!(!shares.spent(&job, &traced));
                        kept.join(&traced);
                        continue;
                    }
                    one.clear();
                    let traced = self.trace_curve_into(job, shares.probe(&job), &mut one);
                    pts.extend_from_slice(&one);
                    ends.push(pts.len());
                    if shares.spent(&job, &traced) {
                        spent.push((n, traced));
                    } else {
                        kept.join(&traced);
                    }
                }
                let b = Projection::points_extent(&pts);
                (pts, ends, kept, spent, b)
            });
            (line, strip)
        };
        // Reserved for the lines and pieces without refinement: the arrays grow to tens
        // of megabytes, and grown step by step they are copied at every step that the
        // allocator cannot remap in place. (Reserved memory that is never written is never
        // touched either.)
        let mut items = Items::with_capacity(
            prim.len() * n_s + (prim.len() - 1) * n_s * 2,
            prim.len() + (prim.len() - 1) * n_s,
        );
        // One curve per secondary line, shared by its pieces in every strip.
        let sec_curves: Vec<usize> = sec.iter().map(|&b| self.curve(&mut items, s, b)).collect();
        let mut prev: Option<usize> = None; // item index of the line before
        let mut lay_out = |batch: &[usize], traced: Vec<LineAndStrip>| {
            for (&t, ((pts, lt, line_box), strip)) in batch.iter().zip(traced) {
                let mut anchors: &[usize] = &[];
                let edges;
                if let Some(ip) = prev {
                    // Each piece is joined to the piece before it in the strip (the cells
                    // between them), and to the line in front where that piece does not
                    // reach.
                    let first = items.len();
                    let (strip, ends, kept, spent, strip_box) =
                        strip.expect("a strip before every line but the first");
                    budget.found.join(&kept);
                    for (n, pt) in spent {
                        budget.spend(first + n, (s, sec[n], prim[t - 1], prim[t]), pt);
                    }
                    items.push_strip(&strip, &ends, (ip, &sec_curves), strip_box);
                    // The far line is joined to the near one, and beyond the near one's ends
                    // to the strip's edge pieces.
                    edges = [ip, first, items.len() - 1];
                    anchors = &edges;
                }
                prev = Some(items.len());
                let c = self.curve(&mut items, p, prim[t]);
                budget.record(items.len(), (p, prim[t], t0, t1), lt);
                items.push_boxed(&pts, anchors, c, line_box);
            }
        };
        let all: Vec<usize> = (0..prim.len()).collect();
        let mut batches = all.chunks(TRACE_BATCH);
        let trace_batch = |batch: &[usize]| -> Vec<LineAndStrip> {
            batch.par_iter().map(|&t| trace_line_and_strip(t)).collect()
        };
        let mut pending = batches.next().map(|b| (b, trace_batch(b)));
        while let Some((batch, traced)) = pending.take() {
            let next = batches.next();
            // The layout stays on this thread: the items grow to tens of megabytes, and
            // grown by a worker thread they came from its own malloc arena, which copies
            // where the main one remaps (a peak up to 20 MB higher at grid 1000).
            rayon::in_place_scope(|scope| {
                scope.spawn(|_| pending = next.map(|b| (b, trace_batch(b))));
                lay_out(batch, traced);
            });
        }
        let traced = self.settle(budget, &mut items);
        (items, traced)
    }
}

/// Counts from one run of hidden-line removal.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stats {
    /// Evaluations of f (grid, occluder lattice, refinement, edge search, pole probe
    /// excluded).
    pub evaluations: usize,
    /// Occluder intervals per grid interval, along x and z.
    pub occluders: (usize, usize),
    /// Lines handed to the engine (drawn and occluders).
    pub items: usize,
    /// Seconds spent sampling and building lines.
    pub sample_seconds: f64,
    /// Seconds spent removing hidden lines.
    pub hidden_seconds: f64,
    /// The y range chosen by the pole rule, if it cut the surface.
    pub auto_clip: Option<grid::AutoClip>,
    /// A-posteriori error estimate, page mm (see [`Prepared::error_estimate`]).
    pub error_estimate: f64,
    /// Segments handed to the engine.
    pub segments_in: usize,
    /// Segments in the drawn paths.
    pub segments_drawn: usize,
    /// The most band records the silhouette held at once.
    pub peak_breakpoints: usize,
    /// Total length drawn, millimetres.
    pub drawn_length: f64,
}

/// Runs the horizon engine over `items` and collects the visible runs of the drawn ones.
/// Runs of one curve that meet end to end (the pieces of a z-line across strips) become
/// one path; paths shorter than `tolerance` are dropped.
pub fn remove_hidden(items: &Items, tolerance: f64) -> (Vec<Path>, Stats) {
    let shallow = crate::horizon::SHALLOW_TOLERANCES * tolerance;
    let (paths, _, stats) = remove_hidden_with(items, tolerance, shallow, false);
    (paths, stats)
}

/// The anchors of the items, each made when an item first names it and dropped after the
/// last item that names it: only those of about one strip are alive at a time. Making
/// them in that order matters — an anchor takes its segment identifiers when the engine
/// first sees it, right after it is made, and the engine prefers the older of two equal
/// bounds.
struct AnchorCache<'a> {
    /// Item → its slot in `slots`, for the anchors alive.
    slot: SlotMap,
    /// Per item: the last item that names it as an anchor ([`Items::last_use`]),
    /// shared by the engines of a cut page.
    last_use: &'a [u32],
    /// The anchors alive (`None`: the line joins no strip, see [`Anchor::new`]).
    slots: Vec<Option<Anchor<'a>>>,
    free: Vec<u32>,
    /// The items whose anchors a sweep drops ([`AnchorCache::release_before`]).
    spent: Vec<u32>,
}

impl<'a> AnchorCache<'a> {
    fn new(last_use: &'a [u32]) -> AnchorCache<'a> {
        AnchorCache {
            slot: SlotMap::default(),
            last_use,
            slots: Vec::new(),
            free: Vec::new(),
            spent: Vec::new(),
        }
    }

    /// Makes the anchors of `item` that are not made yet.
    fn make(&mut self, items: &'a Items, item: &Item) {
        for &a in item.anchors {
            if self.slot.get(a).is_none() {
                let anchor = Anchor::new(items.get(a as usize).points);
                let s = match self.free.pop() {
                    Some(s) => {
                        self.slots[s as usize] = anchor;
                        s
                    }
                    None => {
                        self.slots.push(anchor);
                        (self.slots.len() - 1) as u32
                    }
                };
                self.slot.insert(a, s);
            }
        }
    }

    /// The anchors of `item` that join a strip, in its order.
    fn of<'s>(&'s self, item: &Item<'s>) -> impl Iterator<Item = &'s Anchor<'a>> + 's {
        item.anchors.iter().filter_map(move |&a| {
            let s = self.slot.get(a);
            debug_assert!(s.is_some(), "anchor {a} not made");
            s.and_then(|s| self.slots[s as usize].as_ref())
        })
    }

    /// Drops the anchors that item `i` was the last to name.
    fn release(&mut self, i: usize, item: &Item) {
        for &a in item.anchors {
            if self.last_use[a as usize] as usize == i {
                self.drop_anchor(a);
            }
        }
    }

    /// Drops every anchor whose last item comes before item `end`: an engine given a
    /// stripe of the page sees only the items with a part in it, and may never see the
    /// last item that names an anchor it made.
    fn release_before(&mut self, end: usize) {
        let mut spent = std::mem::take(&mut self.spent);
        spent.clear();
        spent.extend(
            self.slot
                .keys()
                .filter(|&a| (self.last_use[a as usize] as usize) < end),
        );
        for &a in &spent {
            self.drop_anchor(a);
        }
        self.spent = spent;
    }

    fn drop_anchor(&mut self, a: u32) {
        // Never made if no item that names it reached this engine.
        if let Some(s) = self.slot.remove(a) {
            self.slots[s as usize] = None;
            self.free.push(s);
        }
    }
}

/// A map from item index to slot for the anchors alive in one engine: a few at a time, so
/// a table sized to them (open addressing, linear probing) rather than an array over all
/// the items, which an engine for each stripe of a cut page would each fill.
#[derive(Debug, Default)]
struct SlotMap {
    /// Keys, [`SlotMap::EMPTY`] where none; a power of two of them, or none.
    keys: Vec<u32>,
    values: Vec<u32>,
    len: usize,
    /// log2 of the table's size.
    bits: u32,
}

impl SlotMap {
    const EMPTY: u32 = u32::MAX;

    /// Where key `k` is looked for first.
    #[inline]
    fn home(&self, k: u32) -> usize {
        // Fibonacci hashing: consecutive items spread over the table.
        ((u64::from(k).wrapping_mul(0x9E37_79B9_7F4A_7C15)) >> (64 - self.bits)) as usize
    }

    /// The place of key `k` in the table, if it is there.
    #[inline]
    fn find(&self, k: u32) -> Option<usize> {
        if self.len == 0 {
            return None;
        }
        let mask = self.keys.len() - 1;
        let mut i = self.home(k);
        loop {
            match self.keys[i] {
                x if x == k => return Some(i),
                Self::EMPTY => return None,
                _ => i = (i + 1) & mask,
            }
        }
    }

    #[inline]
    fn get(&self, k: u32) -> Option<u32> {
        self.find(k).map(|i| self.values[i])
    }

    /// Sets key `k` (not [`SlotMap::EMPTY`]) to `v`.
    fn insert(&mut self, k: u32, v: u32) {
        debug_assert_ne!(k, Self::EMPTY);
        if (self.len + 1) * 2 > self.keys.len() {
            self.grow();
        }
        let mask = self.keys.len() - 1;
        let mut i = self.home(k);
        while self.keys[i] != Self::EMPTY && self.keys[i] != k {
            i = (i + 1) & mask;
        }
        if self.keys[i] == Self::EMPTY {
            self.len += 1;
        }
        self.keys[i] = k;
        self.values[i] = v;
    }

    /// Removes key `k`, returning its value if it was there.
    fn remove(&mut self, k: u32) -> Option<u32> {
        let mut i = self.find(k)?;
        let v = self.values[i];
        let mask = self.keys.len() - 1;
        // Backward shift: each key after the hole that may sit in it moves into it, so
        // that no search stops at the hole short of its key.
        let mut j = i;
        loop {
            j = (j + 1) & mask;
            let key = self.keys[j];
            if key == Self::EMPTY {
                break;
            }
            let h = self.home(key);
            if (j.wrapping_sub(h) & mask) >= (j.wrapping_sub(i) & mask) {
                self.keys[i] = key;
                self.values[i] = self.values[j];
                i = j;
            }
        }
        self.keys[i] = Self::EMPTY;
        self.len -= 1;
        Some(v)
    }

    /// The keys, in no particular order.
    fn keys(&self) -> impl Iterator<Item = u32> + '_ {
        self.keys.iter().copied().filter(|&k| k != Self::EMPTY)
    }

    fn grow(&mut self) {
        let bits = (self.bits + 1).max(4);
        let old = std::mem::replace(
            self,
            SlotMap {
                keys: vec![Self::EMPTY; 1 << bits],
                values: vec![0; 1 << bits],
                len: 0,
                bits,
            },
        );
        for (k, v) in old.keys.into_iter().zip(old.values) {
            if k != Self::EMPTY {
                self.insert(k, v);
            }
        }
    }
}

/// What the hidden-line stage gives: the paths, each path's reach ([`PieceBuf::reach`],
/// for [`fix_fold_ends`]), and the stage's counts.
pub type Seen = (Vec<Path>, Vec<[f64; 2]>, Stats);

/// [`remove_hidden`], with the hidden runs of drawn lines too if `want_hidden`.
///
/// Also returns, for each path, the page X to which its first and last point could be
/// carried on along its curve over a shallow hidden stretch ([`PieceBuf::reach`]), for
/// [`fix_fold_ends`]; a hidden stretch is shallow up to `shallow` mm deep (see
/// [`shallow_depth`]).
pub fn remove_hidden_with(items: &Items, tolerance: f64, shallow: f64, want_hidden: bool) -> Seen {
    let (paths, reach, mut stats) = seen(items, tolerance, shallow, want_hidden);
    (stats.segments_drawn, stats.drawn_length) = drawn(&paths);
    (paths, reach, stats)
}

/// [`remove_hidden_with`] without the drawn segments and length, for a caller that
/// moves the ends of the paths first.
fn seen(items: &Items, tolerance: f64, shallow: f64, want_hidden: bool) -> Seen {
    let mut out = Collector::new(items);
    let mut stats = Stats::default();
    let settings = (tolerance, shallow, want_hidden, false);
    stats.peak_breakpoints = pieces_of(
        items,
        settings,
        &cuts_of(items),
        |_, item, line_reach, pieces| {
            out.begin(item, line_reach[0]);
            for (kind, piece, reach) in pieces.iter() {
                out.add(item, kind, piece, reach);
            }
            out.end(item, line_reach[1]);
        },
    );
    stats.segments_in = items.segments();
    let (paths, reach) = out.finish(tolerance);
    (paths, reach, stats)
}

/// The visible pieces of every item (drawn or not), in item order, each with its kind,
/// as [`remove_hidden`] finds them with the page cut at `cuts` (increasing; none: not cut)
/// and the default shallow depth: for tests that hold the engines of a cut page to a model.
#[doc(hidden)]
pub fn pieces_with_cuts(
    items: &Items,
    tolerance: f64,
    cuts: &[f64],
) -> Vec<Vec<(Vec<DVec2>, Kind)>> {
    let shallow = crate::horizon::SHALLOW_TOLERANCES * tolerance;
    let mut all = vec![Vec::new(); items.len()];
    pieces_of(
        items,
        (tolerance, shallow, false, true),
        cuts,
        |i, _, _, pieces| {
            all[i] = pieces.iter().map(|(k, p, _)| (p.to_vec(), k)).collect();
        },
    );
    all
}

/// The pieces of one item for [`pieces_of`]'s caller: visible, then hidden, each as
/// (kind, points, reach).
struct ItemPieces<'a> {
    /// Where they are: a buffer and a range of its pieces, per kind of buffer.
    from: [(&'a PieceBuf, (usize, usize)); 2],
}

impl<'a> ItemPieces<'a> {
    fn iter(&self) -> impl Iterator<Item = (Kind, &'a [DVec2], [f64; 2])> + '_ {
        self.from.iter().flat_map(|&(buf, (a, b))| {
            (a..b).map(move |n| {
                let end = buf.starts.get(n + 1).copied().unwrap_or(buf.points.len());
                (buf.kinds[n], &buf.points[buf.starts[n]..end], buf.reach[n])
            })
        })
    }
}

/// Runs the horizon engine over `items`, calling `f(i, item, line_reach, pieces)` for every
/// drawn item (every item if `settings.3`) in item order, with its pieces and its
/// [`PieceBuf::line_reach`]; `settings`: tolerance, shallow depth, whether hidden pieces
/// are wanted. With `cuts`, each stripe between them has an engine of its own, run on the
/// thread pool, and the pieces of an item's parts are joined again ([`stitch`]). Returns
/// the most band records the engines held at once (their sum).
fn pieces_of<'i>(
    items: &'i Items,
    (tolerance, shallow, want_hidden, all): (f64, f64, bool, bool),
    cuts: &[f64],
    mut f: impl FnMut(usize, &Item, [f64; 2], ItemPieces),
) -> usize {
    assert!(
        items.len() < SlotMap::EMPTY as usize,
        "at most {} items",
        SlotMap::EMPTY
    );
    let last_use = &items.last_use;
    let side = |stripe: usize| {
        let mut h = Horizon::new(tolerance);
        h.set_shallow(shallow);
        if stripe > 0 {
            h.set_cut(cuts[stripe - 1]);
        }
        if stripe < cuts.len() {
            h.set_cut(cuts[stripe]);
        }
        Side::new(last_use, h, stripe, (want_hidden, all))
    };
    let (mut vis, mut hid) = (PieceBuf::default(), PieceBuf::default());
    let mut emit = |sides: &[&Batch]| {
        // Each side's parts come in item order and, within an item, along the item.
        let mut at = vec![0usize; sides.len()];
        let mut parts: Vec<(&Batch, &Part)> = Vec::new();
        loop {
            // The next item with a part anywhere (a plain loop: it runs once an item, over
            // every stripe of a cut page).
            let mut i = u32::MAX;
            for (s, side) in sides.iter().enumerate() {
                if let Some(p) = side.parts.get(at[s]) {
                    i = i.min(p.item);
                }
            }
            if i == u32::MAX {
                break;
            }
            let item = items.get(i as usize);
            // The parts of item `i` from every side, in order along it.
            parts.clear();
            for (s, side) in sides.iter().enumerate() {
                while at[s] < side.parts.len() && side.parts[at[s]].item == i {
                    parts.push((side, &side.parts[at[s]]));
                    at[s] += 1;
                }
            }
            parts.sort_by_key(|(_, p)| p.ord);
            // One part with nothing left undecided by a cut, the usual case, goes on as
            // the engine gave it.
            if let [(batch, part)] = parts[..] {
                let decided = |from: &PieceBuf, (a, b): (usize, usize)| {
                    from.significant[a..b].iter().all(|&s| s)
                };
                if decided(&batch.vis, part.vis) && decided(&batch.hid, part.hid) {
                    let from = [(&batch.vis, part.vis), (&batch.hid, part.hid)];
                    f(i as usize, &item, part.line_reach, ItemPieces { from });
                    continue;
                }
            }
            let line_reach = stitch(&parts, &mut vis, &mut hid);
            let from = [(&vis, (0, vis.starts.len())), (&hid, (0, hid.starts.len()))];
            f(i as usize, &item, line_reach, ItemPieces { from });
        }
    };
    let chunks = (0..items.len())
        .step_by(SPLIT_CHUNK)
        .map(|start| start..(start + SPLIT_CHUNK).min(items.len()));
    if cuts.is_empty() {
        let mut one = side(0);
        let mut batch = Batch::default();
        for range in chunks {
            one.run(items, range, None, &mut batch);
            emit(&[&batch]);
        }
        return one.engine.peak_breakpoints();
    }
    let chunks: Vec<std::ops::Range<usize>> = chunks.collect();
    let stripes = cuts.len() + 1;
    let parts = |c: usize| parts_of(items, chunks[c].clone(), cuts);
    let workers = rayon::current_num_threads().min(stripes);
    let sequential = |mut sides: Vec<Side<'i>>, emit: &mut dyn FnMut(&[&Batch])| {
        let mut batches: Vec<Batch> = (0..stripes).map(|_| Batch::default()).collect();
        for (c, range) in chunks.iter().enumerate() {
            let p = parts(c);
            for (side, batch) in sides.iter_mut().zip(&mut batches) {
                side.run(items, range.clone(), Some(&p), batch);
            }
            emit(&batches.iter().collect::<Vec<&Batch>>());
        }
        sides.iter().map(|s| s.engine.peak_breakpoints()).sum()
    };
    if workers < 2 {
        return sequential((0..stripes).map(side).collect(), &mut emit);
    }
    // Each stripe's engine takes the batches of items in order, and runs up to `LEAD`
    // batches ahead of the one collected here. Whichever worker is free runs the stripe
    // furthest behind that may run: the work of a batch lies on the page where its lines
    // do, and it moves as they do, so it is shared out as it comes. The cuts and the
    // engines do not depend on the workers, so neither does the drawing. With one thread
    // asked for (`RAYON_NUM_THREADS=1`: a batch of plots run side by side, say), or where
    // the system refuses every thread, the engines run here in turn.
    let state = std::sync::Mutex::new(Sched {
        emitted: 0,
        next: vec![0; stripes],
        sides: (0..stripes).map(|s| Some(Box::new(side(s)))).collect(),
        done: (0..LEAD)
            .map(|_| (0..stripes).map(|_| None).collect())
            .collect(),
        left: vec![stripes; LEAD],
        parts: (0..LEAD).map(|_| Default::default()).collect(),
        spare: Vec::new(),
        failed: false,
    });
    let wake = std::sync::Condvar::new();
    let lock = || state.lock().unwrap_or_else(|e| e.into_inner());
    let work = || {
        let _failed = Failed(&state, &wake);
        let mut st = lock();
        loop {
            if st.failed {
                return;
            }
            let ready = (0..stripes)
                .filter(|&s| st.sides[s].is_some())
                .filter(|&s| st.next[s] < chunks.len() && st.next[s] < st.emitted + LEAD)
                .min_by_key(|&s| (st.next[s], s));
            let Some(s) = ready else {
                if st.next.iter().all(|&n| n >= chunks.len()) {
                    return;
                }
                st = wake.wait(st).unwrap_or_else(|e| e.into_inner());
                continue;
            };
            let c = st.next[s];
            let mut side = st.sides[s].take().expect("a side not running");
            let mut batch = st.spare.pop().unwrap_or_default();
            let cell = std::sync::Arc::clone(&st.parts[c % LEAD]);
            drop(st);
            // The first engine to run a batch cuts its items for all.
            let p = cell.get_or_init(|| parts(c));
            side.run(items, chunks[c].clone(), Some(p), &mut batch);
            st = lock();
            st.done[c % LEAD][s] = Some(batch);
            st.left[c % LEAD] -= 1;
            st.next[s] += 1;
            st.sides[s] = Some(side);
            wake.notify_all();
        }
    };
    std::thread::scope(|scope| {
        let spawned: Vec<_> = (0..workers)
            .filter(|&w| !refuse_thread(w))
            .filter_map(|w| {
                std::thread::Builder::new()
                    .name(format!("horizon-{w}"))
                    .spawn_scoped(scope, work)
                    .ok()
            })
            .collect();
        if spawned.is_empty() {
            // The engines made for the workers run here instead.
            let sides = lock()
                .sides
                .iter_mut()
                .map(|s| *s.take().expect("idle"))
                .collect();
            return sequential(sides, &mut emit);
        }
        // Should collecting panic, the workers stop rather than wait for it.
        let _failed = Failed(&state, &wake);
        for c in 0..chunks.len() {
            let mut st = lock();
            while st.left[c % LEAD] > 0 && !st.failed {
                st = wake.wait(st).unwrap_or_else(|e| e.into_inner());
            }
            if st.failed {
                break;
            }
            let batches: Vec<Batch> = st.done[c % LEAD]
                .iter_mut()
                .map(|b| b.take().expect("every stripe's batch"))
                .collect();
            drop(st);
            emit(&batches.iter().collect::<Vec<&Batch>>());
            let mut st = lock();
            st.spare.extend(batches);
            st.left[c % LEAD] = stripes;
            st.parts[c % LEAD] = Default::default();
            st.emitted = c + 1;
            wake.notify_all();
        }
        for worker in spawned {
            worker.join().expect("an engine of a stripe panicked");
        }
        let st = lock();
        st.sides
            .iter()
            .map(|s| s.as_ref().map_or(0, |s| s.engine.peak_breakpoints()))
            .sum()
    })
}

/// Batches of items the engines of a cut page may run ahead of the one being collected.
const LEAD: usize = 4;

/// What the workers of a cut page share ([`pieces_of`]).
struct Sched<'a> {
    /// Batches collected so far.
    emitted: usize,
    /// Per stripe: the next batch its engine runs.
    next: Vec<usize>,
    /// The engines, out while they run.
    sides: Vec<Option<Box<Side<'a>>>>,
    /// Per batch in flight (batch mod [`LEAD`]): what each stripe found, the stripes still
    /// to run it, and its items' parts, cut by the first engine that runs it.
    done: Vec<Vec<Option<Batch>>>,
    left: Vec<usize>,
    parts: Vec<std::sync::Arc<std::sync::OnceLock<Parts>>>,
    /// Batches to fill again.
    spare: Vec<Batch>,
    /// Set when a worker panicked: everyone stops, and the join says it.
    failed: bool,
}

/// Sets [`Sched::failed`] when a worker, or the thread collecting, unwinds, so that no
/// one waits for it.
struct Failed<'s, 'a>(&'s std::sync::Mutex<Sched<'a>>, &'s std::sync::Condvar);

impl Drop for Failed<'_, '_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.lock().unwrap_or_else(|e| e.into_inner()).failed = true;
            self.1.notify_all();
        }
    }
}

/// Tests set bit w to have worker w of a cut page refused a thread, as a system may.
#[cfg(test)]
static REFUSE_THREADS: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// Whether worker `w` is refused a thread ([`REFUSE_THREADS`], tests only).
fn refuse_thread(w: usize) -> bool {
    #[cfg(test)]
    return REFUSE_THREADS.load(std::sync::atomic::Ordering::Relaxed) & (1 << w.min(7)) != 0;
    #[cfg(not(test))]
    {
        let _ = w;
        false
    }
}

/// Items whose pieces are found per batch, in every stripe of a cut page at once, before
/// they are collected: a bound on the pieces held waiting.
const SPLIT_CHUNK: usize = 1 << 12;

/// Item points from which the hidden-line stage cuts the page into stripes ([`cuts_of`]):
/// below that, more engines would cost more in setting up than they save.
pub const SPLIT_POINTS: usize = 1 << 18;

/// Stripes the hidden-line stage cuts a large page into ([`cuts_of`]), each with an engine
/// of its own. The engines take the items in one order, front to back, and where a line
/// lies on the page moves with it (at 1000², the right half of the page has most of the
/// work of the first half of the items, the left half most of the rest): with two wide
/// stripes one engine waited for the other, with several narrow ones there is work for
/// every thread all the time.
pub const STRIPES: usize = 4;

/// Where to cut the page for the hidden-line stage, if anywhere: at the page X of
/// [`STRIPES`] − 1 quantiles of the item points (every 64th, so that each stripe has about
/// as many), for scenes of at least [`SPLIT_POINTS`] points; increasing, no two the same.
/// The horizon algorithm is local in page X — what hides a point lies at its X — so each
/// stripe can have its own engine, each given the items' parts in its stripe and the
/// whole anchors, and the pieces are joined again across the cuts. The cuts depend on
/// the points alone, so the drawing does not depend on the threads.
pub fn cuts_of(items: &Items) -> Vec<f64> {
    if items.points.len() < SPLIT_POINTS {
        return Vec::new();
    }
    let mut xs: Vec<f64> = items
        .points
        .iter()
        .step_by(64)
        .filter(|p| p.is_finite())
        .map(|p| p.x)
        .collect();
    if xs.len() < 2 {
        return Vec::new();
    }
    // Each quantile selected among the values above the one before.
    let mut cuts = Vec::with_capacity(STRIPES - 1);
    let mut below = 0;
    for k in 1..STRIPES {
        let at = k * xs.len() / STRIPES;
        let (_, &mut c, _) = xs[below..].select_nth_unstable_by(at - below, f64::total_cmp);
        cuts.push(c);
        below = at;
    }
    cuts.dedup();
    cuts
}

/// One engine of the hidden-line stage and what it found for the items of a batch.
struct Side<'a> {
    engine: Horizon,
    anchors: AnchorCache<'a>,
    /// The stripe of a cut page this engine is given: 0 left of the first cut, k at and
    /// right of cut k − 1 (0 too on a page not cut).
    stripe: usize,
    want_hidden: bool,
    /// Whether the pieces of items not drawn are kept too.
    all: bool,
}

/// The parts of the items of one batch of a cut page in each stripe ([`parts_of`]).
#[derive(Debug, Default)]
struct Parts {
    /// Per stripe, its parts, in item order and along each item.
    of: Vec<Vec<PartOf>>,
    /// The points of the parts that are not their whole item.
    points: Vec<DVec2>,
}

/// One part of an item in [`Parts`]: its item, its place along the item among the parts
/// of all stripes, whether each end is a point a cut added, and its points in
/// [`Parts::points`] (`start` [`PartOf::WHOLE`]: the item's own).
#[derive(Debug, Clone, Copy)]
struct PartOf {
    item: u32,
    ord: u32,
    added: [bool; 2],
    start: u32,
    end: u32,
}

impl PartOf {
    const WHOLE: u32 = u32::MAX;
}

/// Cuts each item of `range` at `cuts` ([`clip`]), once for every stripe.
fn parts_of(items: &Items, range: std::ops::Range<usize>, cuts: &[f64]) -> Parts {
    let mut parts = Parts {
        of: vec![Vec::new(); cuts.len() + 1],
        points: Vec::new(),
    };
    let mut buf = Vec::new();
    let index = |n: usize| u32::try_from(n).expect("a batch's cut points below u32::MAX");
    for i in range {
        let points = items.get(i).points;
        clip(points, cuts, &mut buf, |ord, stripe, pts, added| {
            let (start, end) = if std::ptr::eq(pts, points) {
                (PartOf::WHOLE, 0)
            } else {
                let start = parts.points.len();
                parts.points.extend_from_slice(pts);
                (index(start), index(parts.points.len()))
            };
            parts.of[stripe].push(PartOf {
                item: i as u32,
                ord: ord as u32,
                added,
                start,
                end,
            });
        });
    }
    parts
}

/// What one side found for the drawn items of a batch: the pieces of their parts, one
/// after the other.
#[derive(Debug, Default)]
struct Batch {
    vis: PieceBuf,
    hid: PieceBuf,
    parts: Vec<Part>,
}

/// What one side found for one part of a drawn item.
#[derive(Debug, Clone, Copy)]
struct Part {
    item: u32,
    /// Its place along the item among the parts of all sides.
    ord: u32,
    /// Its pieces in [`Batch::vis`], [`Batch::hid`]: the ranges of pieces.
    vis: (usize, usize),
    hid: (usize, usize),
    line_reach: [f64; 2],
    /// Its ends, and whether each is the point a cut put on a segment of the item.
    ends: [DVec2; 2],
    added: [bool; 2],
}

impl<'a> Side<'a> {
    fn new(
        last_use: &'a [u32],
        engine: Horizon,
        stripe: usize,
        (want_hidden, all): (bool, bool),
    ) -> Self {
        Side {
            engine,
            anchors: AnchorCache::new(last_use),
            stripe,
            want_hidden,
            all,
        }
    }

    /// Processes the items `range` (after all before it), keeping the pieces of the drawn;
    /// on a cut page, the parts of those items in this engine's stripe, `parts`.
    fn run(
        &mut self,
        items: &'a Items,
        range: std::ops::Range<usize>,
        parts: Option<&Parts>,
        out: &mut Batch,
    ) {
        out.vis.clear();
        out.hid.clear();
        out.parts.clear();
        let Some(parts) = parts else {
            for i in range {
                let item = items.get(i);
                self.anchors.make(items, &item);
                self.part(&item, i, 0, item.points, [false; 2], out);
                self.anchors.release(i, &item);
            }
            return;
        };
        let list = &parts.of[self.stripe];
        let mut k = 0;
        while k < list.len() {
            let i = list[k].item as usize;
            let item = items.get(i);
            // The anchors are made only for an item with a part in this stripe.
            self.anchors.make(items, &item);
            while let Some(p) = list.get(k).filter(|p| p.item as usize == i) {
                let pts = match p.start {
                    PartOf::WHOLE => item.points,
                    start => &parts.points[start as usize..p.end as usize],
                };
                self.part(&item, i, p.ord as usize, pts, p.added, out);
                k += 1;
            }
            self.anchors.release(i, &item);
        }
        self.anchors.release_before(range.end);
    }

    /// Processes part `ord` of item `i`, its points `pts`.
    fn part(
        &mut self,
        item: &Item,
        i: usize,
        ord: usize,
        pts: &[DVec2],
        added: [bool; 2],
        out: &mut Batch,
    ) {
        // The engine appends to the batch itself: the pieces of one call are never joined
        // to those before it, so no buffer of the part's own is needed, nor a copy.
        let (vis, hid) = (out.vis.starts.len(), out.hid.starts.len());
        let want = self.want_hidden && item.draw;
        self.engine.process_with(
            pts,
            self.anchors.of(item),
            &mut out.vis,
            want.then_some(&mut out.hid),
        );
        if !item.draw && !self.all {
            out.vis.truncate(vis);
            return;
        }
        let end = |p: Option<&DVec2>| p.copied().unwrap_or(DVec2::NAN);
        out.parts.push(Part {
            item: i as u32,
            ord: ord as u32,
            vis: (vis, out.vis.starts.len()),
            hid: (hid, out.hid.starts.len()),
            line_reach: out.vis.line_reach,
            ends: [end(pts.first()), end(pts.last())],
            added,
        });
    }
}

/// Cuts `points` (NaN points are breaks) at the page X of `cuts` (increasing) into parts
/// each wholly in one stripe between them: calls `f(ord, stripe, part, added)` for each
/// part of two or more points, in order along the line, `stripe` the number of cuts at or
/// left of it, `added[k]` if end `k` of the part is a point put on a segment that crosses
/// a cut (the same bits in both parts it ends). A point at exactly a cut belongs to the
/// stripe right of it and ends the part it closes on the left. A segment across several
/// cuts leaves a part of its own in each stripe it passes. A line with no part of two
/// points is one part as it is, in the stripe of its first finite point: the engine is
/// shown it as without a cut.
fn clip(
    points: &[DVec2],
    cuts: &[f64],
    buf: &mut Vec<DVec2>,
    mut f: impl FnMut(usize, usize, &[DVec2], [bool; 2]),
) {
    let stripe = |x: f64| cuts.partition_point(|&c| c <= x);
    // Most lines lie wholly in one stripe, finite: one part, the line itself, uncopied.
    if let Some(&first) = points.first().filter(|_| points.len() >= 2) {
        let s = stripe(first.x);
        let lo = s.checked_sub(1).map_or(f64::NEG_INFINITY, |k| cuts[k]);
        let hi = cuts.get(s).copied().unwrap_or(f64::INFINITY);
        if points
            .iter()
            .all(|p| p.is_finite() && p.x >= lo && p.x < hi)
        {
            f(0, s, points, [false; 2]);
            return;
        }
    }
    buf.clear();
    let mut ord = 0;
    let mut side = None::<usize>;
    let mut first_added = false;
    let mut prev: Option<DVec2> = None;
    for &q in points {
        if !q.is_finite() {
            if !buf.is_empty() {
                buf.push(q);
            }
            prev = None;
            continue;
        }
        let here = stripe(q.x);
        match (prev, side) {
            (Some(p), Some(mut s)) if s != here => {
                // The segment from p to q crosses the cuts between the two stripes, in
                // order along it: the parts either side of each end at its point there,
                // p or q itself if one lies on the cut.
                while s != here {
                    let (c, next) = if here > s {
                        (cuts[s], s + 1)
                    } else {
                        (cuts[s - 1], s - 1)
                    };
                    let at = if p.x == c {
                        p
                    } else if q.x == c {
                        q
                    } else {
                        DVec2::new(c, p.y + (q.y - p.y) * ((c - p.x) / (q.x - p.x)))
                    };
                    let added = at != p && at != q;
                    if buf.last() != Some(&at) {
                        buf.push(at);
                    }
                    if buf.len() >= 2 {
                        f(ord, s, buf, [first_added, added]);
                        ord += 1;
                    }
                    buf.clear();
                    if at != q {
                        buf.push(at);
                    }
                    first_added = added;
                    s = next;
                }
            }
            (None, Some(s)) if s != here => {
                // Across a break: the part in the other stripe just starts.
                while buf.last().is_some_and(|p| !p.is_finite()) {
                    buf.pop();
                }
                if buf.len() >= 2 {
                    f(ord, s, buf, [first_added, false]);
                    ord += 1;
                }
                buf.clear();
                first_added = false;
            }
            _ => {}
        }
        side = Some(here);
        buf.push(q);
        prev = Some(q);
    }
    if let Some(s) = side {
        while buf.last().is_some_and(|p| !p.is_finite()) {
            buf.pop();
        }
        if buf.len() >= 2 {
            f(ord, s, buf, [first_added, false]);
            ord += 1;
        }
    }
    if ord == 0 {
        let first = points.iter().find(|p| p.is_finite());
        f(
            0,
            first.map_or(cuts.len(), |p| stripe(p.x)),
            points,
            [false; 2],
        );
    }
}

/// Joins the pieces of the parts of one item, in order along it, into `vis` and `hid`:
/// a piece that ends at a cut and the one that starts there in the next part are one
/// (the point the cut added dropped again), kept if seen beyond the tolerance somewhere;
/// reaches that run into a cut are carried on with the next part's. Returns the item's
/// [`PieceBuf::line_reach`].
fn stitch(parts: &[(&Batch, &Part)], vis: &mut PieceBuf, hid: &mut PieceBuf) -> [f64; 2] {
    let meets = |k: usize| parts[k].1.ends[1] == parts[k + 1].1.ends[0];
    // How far the line goes on unseen and shallow from the first point of part `k`, on
    // through the parts after it while it reaches each one's end; and back from the last
    // point of part `k`, through the parts before it.
    let lead_from = |mut k: usize| {
        let mut r = parts[k].1.line_reach[0];
        while k + 1 < parts.len() && r == parts[k].1.ends[1].x && meets(k) {
            k += 1;
            r = parts[k].1.line_reach[0];
        }
        r
    };
    let trail_to = |mut k: usize| {
        let mut r = parts[k].1.line_reach[1];
        while k > 0 && r == parts[k].1.ends[0].x && meets(k - 1) {
            k -= 1;
            r = parts[k].1.line_reach[1];
        }
        r
    };
    for (out, hidden) in [(&mut *vis, false), (&mut *hid, true)] {
        out.clear();
        // Whether the last piece in `out` is the part before's last.
        let mut last_is_prev = false;
        for (k, &(batch, part)) in parts.iter().enumerate() {
            let from = if hidden { &batch.hid } else { &batch.vis };
            let (a, b) = if hidden { part.hid } else { part.vis };
            let joined = k > 0 && meets(k - 1);
            // A reach that runs into the cut goes on as far as the line beyond does.
            if joined && last_is_prev {
                let r = out.reach.last_mut().expect("a piece before");
                if r[1] == parts[k - 1].1.ends[1].x {
                    r[1] = lead_from(k);
                }
            }
            for n in a..b {
                let piece = &from.points
                    [from.starts[n]..from.starts.get(n + 1).copied().unwrap_or(from.points.len())];
                let mut reach = from.reach[n];
                if joined && n == a {
                    if reach[0] == part.ends[0].x {
                        reach[0] = trail_to(k - 1);
                    }
                    // The part before's last piece, if it ends where this one starts.
                    let m = out.starts.len();
                    if last_is_prev
                        && out
                            .points
                            .last()
                            .is_some_and(|l| l.distance(piece[0]) <= JOIN_MM)
                        && out.kinds[m - 1] == from.kinds[n]
                    {
                        // The point the cut added lies on a straight segment: dropped.
                        // (A piece may start or end a hair from it, where the line
                        // crosses the cut next to a vertex.)
                        let added = parts[k - 1].1.added[1];
                        let skip = if added {
                            let at = out.points.pop();
                            usize::from(at == Some(piece[0]))
                        } else {
                            1
                        };
                        out.points.extend_from_slice(&piece[skip..]);
                        out.significant[m - 1] |= from.significant[n];
                        out.reach[m - 1][1] = reach[1];
                        continue;
                    }
                }
                out.starts.push(out.points.len());
                out.points.extend_from_slice(piece);
                out.kinds.push(from.kinds[n]);
                out.significant.push(from.significant[n]);
                out.reach.push(reach);
            }
            last_is_prev = b > a;
        }
        drop_insignificant(out);
    }
    if parts.is_empty() {
        return [f64::NAN; 2];
    }
    [lead_from(0), trail_to(parts.len() - 1)]
}

/// Removes the pieces of `buf` not marked significant.
fn drop_insignificant(buf: &mut PieceBuf) {
    if buf.significant.iter().all(|&s| s) {
        return;
    }
    let old = std::mem::take(buf);
    for (n, piece) in old.pieces().enumerate() {
        if old.significant[n] {
            buf.starts.push(buf.points.len());
            buf.points.extend_from_slice(piece);
            buf.kinds.push(old.kinds[n]);
            buf.significant.push(true);
            buf.reach.push(old.reach[n]);
        }
    }
    buf.line_reach = old.line_reach;
}

/// Collects the pieces the engine gives for the items, in item order, into paths: runs of
/// one curve that meet end to end (the pieces of a z-line across strips) become one path,
/// and each path's reach ([`PieceBuf::reach`]) is joined across the items of its curve
/// ([`Chain`]).
struct Collector {
    paths: Vec<Path>,
    reach: Vec<[f64; 2]>,
    /// Per kind (visible, underside, hidden), family and grid index: the last path and
    /// its last point (kept here so that telling whether a piece continues it needs no
    /// visit to the path itself).
    last: Vec<Vec<(usize, DVec2)>>,
    /// Per family and grid index.
    chains: Vec<Vec<Option<Chain>>>,
    /// The current item's first point, the curve's item before it if it continues that
    /// one, and the last seen path it added to.
    first: DVec2,
    before: Option<Chain>,
    touched: Option<usize>,
}

impl Collector {
    fn new(items: &Items) -> Collector {
        // Per curve, not per item: the items of a curve share its line.
        let lines = items
            .curves
            .iter()
            .filter(|c| c.draw)
            .map(|c| c.line + 1)
            .max()
            .unwrap_or(0);
        Collector {
            paths: Vec::new(),
            reach: Vec::new(),
            last: vec![vec![(usize::MAX, DVec2::NAN); lines]; 6],
            chains: vec![vec![None; lines]; 2],
            first: DVec2::NAN,
            before: None,
            touched: None,
        }
    }

    /// Starts the pieces of drawn `item`, whose line reaches `lead` from its first point
    /// ([`PieceBuf::line_reach`]).
    fn begin(&mut self, item: &Item, lead: f64) {
        self.first = item.points.first().copied().unwrap_or(DVec2::NAN);
        // The curve's item before this one, if this one continues it: the two share the
        // lattice point where they meet, bit for bit.
        let first = self.first;
        self.before = self.chains[item.family as usize][item.line].filter(|c| c.end == first);
        self.touched = None;
        if let Some(p) = self.before.and_then(|c| c.open) {
            self.reach[p][1] = lead;
            self.touched = Some(p);
        }
    }

    /// Adds `piece` of `kind` of the current item, with its reach: it continues the last
    /// path of its kind and curve if it starts within [`JOIN_MM`] of its end.
    fn add(&mut self, item: &Item, kind: Kind, piece: &[DVec2], mut r: [f64; 2]) {
        let (slot, tail) = &mut self.last[kind as usize * 2 + item.family as usize][item.line];
        let end = *piece.last().expect("a piece has points");
        // A path is never empty, so a slot that names one has its last point in `tail`.
        if *slot < self.paths.len() && tail.distance(piece[0]) <= JOIN_MM {
            self.paths[*slot].points.extend_from_slice(&piece[1..]);
            *tail = end;
            self.reach[*slot][1] = r[1];
            if kind != Kind::Hidden {
                self.touched = Some(*slot);
            }
            return;
        }
        *slot = self.paths.len();
        *tail = end;
        if kind != Kind::Hidden {
            self.touched = Some(*slot);
        }
        if let Some(c) = self.before.filter(|_| r[0] == self.first.x) {
            r[0] = c.trail;
        }
        self.reach.push(r);
        self.paths.push(Path {
            family: item.family,
            at: item.at,
            kind,
            points: piece.to_vec(),
        });
    }

    /// Ends the current item, whose line reaches `trail` back from its last point.
    fn end(&mut self, item: &Item, trail: f64) {
        let (Some(&end), first) = (item.points.last(), self.first) else {
            return;
        };
        let trail = match self.before {
            Some(c) if trail == first.x => c.trail,
            _ => trail,
        };
        let reach = &self.reach;
        let open = self.touched.filter(|&p| reach[p][1] == end.x);
        self.chains[item.family as usize][item.line] = Some(Chain { end, trail, open });
    }

    /// The paths no shorter than `tolerance`, and their reach.
    fn finish(self, tolerance: f64) -> (Vec<Path>, Vec<[f64; 2]>) {
        let (mut paths, mut reach) = (self.paths, self.reach);
        let keep: Vec<bool> = paths
            .iter()
            .map(|p| reaches(&p.points, tolerance))
            .collect();
        let mut kept = keep.iter();
        reach.retain(|_| *kept.next().expect("one a path"));
        let mut kept = keep.iter();
        paths.retain(|_| *kept.next().expect("one a path"));
        (paths, reach)
    }
}

/// How a curve that is cut into several items (a z-line into its pieces across strips)
/// goes on unseen but shallow across the cuts: [`PieceBuf::line_reach`] joined, so that
/// a path's [`PieceBuf::reach`] can run on into the next item and back into the one
/// before.
#[derive(Debug, Clone, Copy)]
struct Chain {
    /// The last point of the curve's last item.
    end: DVec2,
    /// The page X to which the curve stays unseen and shallow back from `end`.
    trail: f64,
    /// The path whose last point reaches `end`: carried on into the next item.
    open: Option<usize>,
}

/// Segments and length, mm, of the drawn paths.
fn drawn(paths: &[Path]) -> (usize, f64) {
    use rayon::prelude::*;
    // Each path's length on the pool (a root per segment, 1.3 million at 1000²), summed
    // here in path order: the same bits as one thread gives.
    let lengths: Vec<f64> = paths.par_iter().map(|p| length(&p.points)).collect();
    (
        paths.iter().map(|p| p.points.len() - 1).sum(),
        lengths.iter().sum(),
    )
}

/// Moves the ends of the seen paths onto the folds of the surface ([`Facing::fix`]), each
/// end no farther than its `reach` (from [`remove_hidden_with`]); false (nothing done) for
/// a flat surface.
pub fn fix_fold_ends(
    scene: &Scene,
    prepared: &Prepared,
    paths: &mut Vec<Path>,
    reach: &[[f64; 2]],
) -> bool {
    let ranges = (scene.x_range, scene.z_range);
    match Facing::new(
        &scene.expression,
        prepared.projection,
        ranges,
        prepared.clip,
        scene.page,
    ) {
        Some(f) => {
            // Carried-on ends follow their curve as finely as the lines were sampled (a
            // flat uniform scene estimates no error: then to the visibility tolerance).
            let line = line_error(scene, prepared);
            let follow = if line > 0.0 { line } else { scene.tolerance };
            f.fix(paths, reach, (follow, scene.tolerance));
            true
        }
        None => false,
    }
}

/// The largest error of the silhouette, page mm, at which [`shallow_depth`] lets ends be
/// carried on, unless the lines' own error is larger still: two plotter steps. Beyond it
/// (a surface the occluders cannot resolve,
/// noise) the silhouette is no guide to where a line truly ends, and carrying ends on over
/// "shallow" stretches of it drew `sin(1/x)`'s reference at 0.0015 mm with 156 894 mm
/// of line instead of 70 470 mm (most of it into the oscillations next to x = 0).
pub const SHALLOW_MAX_MM: f64 = 0.05;

/// The error of a scene's lines on the page, mm: the sampling tolerance where sampling is
/// adaptive, else the error estimate (uniform sampling has no tolerance of its own).
pub fn line_error(scene: &Scene, prepared: &Prepared) -> f64 {
    match scene.refine {
        Refine::Adaptive(t) => t,
        Refine::Uniform(_) => prepared.error_estimate,
    }
}

/// How deep, page mm, a hidden stretch may lie behind the silhouette and still be
/// shallow, so that a line's end can be carried on over it to a fold
/// ([`crate::horizon::PieceBuf::reach`]): the engine's visibility tolerance (within it
/// nothing is seen or hidden for sure), plus the line's own error ([`line_error`]), plus
/// twice the silhouette's (the scene's error estimate, at least the line's error); 0 —
/// nothing carried on — where that exceeds both the line's error and [`SHALLOW_MAX_MM`].
/// Twice, because the estimate is the largest miss found at the
/// points sampled, not a bound: where a line runs along its fold for long (the bump's
/// z-line x = 1.46 at grid 40, whose reference at 0.0015 mm has an estimate of
/// 0.0082 mm), a silhouette off by a little more than the estimate stops the reach just
/// short of the fold.
pub fn shallow_depth(scene: &Scene, prepared: &Prepared) -> f64 {
    let line = line_error(scene, prepared);
    let estimate = prepared.error_estimate;
    let silhouette = if estimate > line { estimate } else { line };
    let trusted = if line > SHALLOW_MAX_MM {
        line
    } else {
        SHALLOW_MAX_MM
    };
    let depth = scene.tolerance + line + 2.0 * silhouette;
    // Compared so that a NaN estimate carries nothing on either, nor a sampling tolerance
    // so large (1e308 mm, found by fuzzing) that the depth overflows.
    if silhouette <= trusted && depth.is_finite() {
        depth
    } else {
        0.0
    }
}

/// Length of a polyline.
pub fn length(points: &[DVec2]) -> f64 {
    points.windows(2).map(|w| w[0].distance(w[1])).sum()
}

/// Whether the polyline of finite `points` is at least `len` long: `length(points) >=
/// len`, stopping at the first segment that gets it there (the sum of lengths never
/// shrinks as it goes), as most paths of a drawing do at their first.
pub fn reaches(points: &[DVec2], len: f64) -> bool {
    debug_assert!(
        points.iter().all(|p| p.is_finite()),
        "a polyline of finite points"
    );
    let mut sum = -0.0;
    for w in points.windows(2) {
        sum += w[0].distance(w[1]);
        if sum >= len {
            return true;
        }
    }
    sum >= len
}

/// The whole pipeline: samples, projects, removes hidden lines.
pub fn plot(scene: &Scene) -> Result<Drawing> {
    plot_with_stats(scene).map(|(d, _)| d)
}

/// [`plot`], with the counts of the hidden-line stage.
pub fn plot_with_stats(scene: &Scene) -> Result<(Drawing, Stats)> {
    let t0 = std::time::Instant::now();
    let prepared = prepare(scene)?;
    let t1 = std::time::Instant::now();
    let shallow = shallow_depth(scene, &prepared);
    let (mut paths, reach, mut stats) =
        seen(&prepared.items, scene.tolerance, shallow, scene.want_hidden);
    fix_fold_ends(scene, &prepared, &mut paths, &reach);
    (stats.segments_drawn, stats.drawn_length) = drawn(&paths);
    stats.sample_seconds = (t1 - t0).as_secs_f64();
    stats.hidden_seconds = t1.elapsed().as_secs_f64();
    stats.evaluations = prepared.evaluations;
    stats.occluders = prepared.occluders;
    stats.items = prepared.items.len();
    stats.auto_clip = prepared.auto_clip.clone();
    stats.error_estimate = prepared.error_estimate;
    let drawing = Drawing {
        expression: scene.expression.source().to_string(),
        x_range: [scene.x_range.0, scene.x_range.1],
        z_range: [scene.z_range.0, scene.z_range.1],
        projection: prepared.projection.matrix_rows(),
        page: scene.page,
        pen_width: scene.pen_width,
        paths,
    };
    // The items and samples are freed on the pool, while the caller goes on to write:
    // handing a 1000² wireframe's 80 MB back to the system takes 10–20 ms.
    rayon::spawn(move || drop(prepared));
    Ok((drawing, stats))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A range narrower than the largest page's millimetres can scale is an error that
    /// names it: the fuzz target's x range of 0 to 2.2e−308 passed the old test (the
    /// reciprocal of its half width is finite) and overflowed the projection's x column.
    #[test]
    fn ranges_too_narrow_to_scale_are_errors() {
        let tiny = check_range("--x-range", (0.0, 2.2250738585072014e-308));
        let text = format!("{}", tiny.expect_err("a width of 2.2e-308"));
        assert!(
            text.contains("--x-range") && text.contains("too narrow"),
            "{text}"
        );
        assert!(check_range("--x-range", (0.0, 1.2e-304)).is_ok());
        assert!(check_range("--x-range", (0.0, 1.1e-304)).is_err());
        let mut scene = Scene::new(Expression::parse("abs(x)+abs(z)+1e12").unwrap());
        scene.x_range = (0.0, 1e-300);
        let d = plot(&scene).expect("a narrow range that scales");
        assert!(
            d.projection.iter().flatten().all(|v| v.is_finite()),
            "{:?}",
            d.projection
        );
    }

    proptest! {
        #![proptest_config(crate::proptest_config(64))]
        /// The segment count from where items end is that of the items one by one, and
        /// the box kept as points are pushed is the box of the points.
        #[test]
        fn items_count_their_segments_and_box_their_points(
            lens in prop::collection::vec(0usize..6, 0..20),
            ys in prop::collection::vec(prop::option::weighted(0.9, -1e3f64..1e3), 40),
        ) {
            let mut items = Items::new();
            let c = items.add_curve(true, Family::X, 0, 0.0);
            let mut y = ys.iter().cycle();
            for (i, &n) in lens.iter().enumerate() {
                let pts: Vec<DVec2> = (0..n)
                    .map(|k| DVec2::new(k as f64 - i as f64, y.next().unwrap().unwrap_or(f64::NAN)))
                    .collect();
                items.push(&pts, &[], c);
            }
            let one_by_one: usize = items.iter().map(|i| i.points.len().saturating_sub(1)).sum();
            prop_assert_eq!(items.segments(), one_by_one);
            let all = items.points().iter().fold(Projection::EMPTY_EXTENT, |e, &p| {
                Projection::extend_extent(e, p)
            });
            prop_assert_eq!(items.extent, Some(all));
        }

        /// The last user of each item as an anchor, kept as items are pushed, is the last
        /// item that names it, found by going over all of them.
        #[test]
        fn items_know_the_last_item_that_names_each_one(
            anchors in prop::collection::vec(prop::collection::vec(0usize..1000, 0..=MAX_ITEM_ANCHORS), 1..30),
        ) {
            let mut items = Items::new();
            let c = items.add_curve(true, Family::X, 0, 0.0);
            let mut named: Vec<Vec<usize>> = Vec::new();
            for (i, a) in anchors.iter().enumerate() {
                // Earlier items only, as the scene makes them.
                let a: Vec<usize> = if i == 0 { Vec::new() } else { a.iter().map(|x| x % i).collect() };
                items.push(&[DVec2::ZERO, DVec2::ONE], &a, c);
                named.push(a);
            }
            let mut last = vec![0u32; named.len()];
            for (i, a) in named.iter().enumerate() {
                for &x in a {
                    last[x] = last[x].max(i as u32);
                }
            }
            prop_assert_eq!(&items.last_use, &last);
        }

        /// `reaches` decides as the whole length does, however short the segments.
        #[test]
        fn a_polyline_reaches_a_length_as_its_whole_length_does(
            pts in prop::collection::vec((-1e-2f64..1e-2, -1e-2f64..1e-2), 0..12),
            len in prop::sample::select(vec![0.0, 1e-9, 1e-3, 1e-2, 0.05, 1.0]),
        ) {
            let pts: Vec<DVec2> = pts.iter().map(|&(x, y)| DVec2::new(x, y)).collect();
            prop_assert_eq!(reaches(&pts, len), length(&pts) >= len);
        }

        /// A strip pushed at once is the items its pieces make pushed one by one.
        #[test]
        fn a_strip_pushed_at_once_is_its_pieces_one_by_one(
            // The line in front comes before the strip: at least one item.
            before in 1usize..4,
            lens in prop::collection::vec(0usize..4, 1..12),
        ) {
            let mut one_by_one = Items::new();
            let c0 = one_by_one.add_curve(true, Family::Z, 0, 0.0);
            let c1 = one_by_one.add_curve(true, Family::Z, 1, 1.0);
            for _ in 0..before {
                one_by_one.push(&[DVec2::ZERO, DVec2::ONE], &[], c0);
            }
            let mut at_once = one_by_one.clone();
            let curves: Vec<usize> = (0..lens.len()).map(|n| [c0, c1][n % 2]).collect();
            let (mut points, mut ends) = (Vec::new(), Vec::new());
            let front = before - 1;
            let first = one_by_one.len();
            for (n, &len) in lens.iter().enumerate() {
                let piece: Vec<DVec2> = (0..len).map(|k| DVec2::new(n as f64, k as f64)).collect();
                points.extend_from_slice(&piece);
                ends.push(points.len());
                if n == 0 {
                    one_by_one.push(&piece, &[front], curves[n]);
                } else {
                    one_by_one.push(&piece, &[first + n - 1, front], curves[n]);
                }
            }
            let extent = Projection::points_extent(&points);
            at_once.push_strip(&points, &ends, (front, &curves), extent);
            prop_assert_eq!(at_once, one_by_one);
        }
    }

    /// A panic while the pieces of a cut page are collected reaches the caller: the
    /// workers running ahead stop rather than wait for the batches to be taken.
    #[test]
    fn a_panic_collecting_a_cut_page_is_not_a_hang() {
        let mut s = scene("sin(2*x)*cos(z)");
        s.grid = (400, 360);
        let p = prepare(&s).unwrap();
        let cuts = cuts_of(&p.items);
        assert!(!cuts.is_empty(), "the scene must be cut");
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .expect("a thread pool");
        let run = std::panic::AssertUnwindSafe(|| {
            pool.install(|| {
                pieces_of(
                    &p.items,
                    (s.tolerance, 0.02, false, false),
                    &cuts,
                    |i, _, _, _| {
                        assert!(i < 50_000, "collecting item {i}");
                    },
                )
            })
        });
        let caught = std::panic::catch_unwind(run);
        assert!(caught.is_err(), "the panic reaches the caller");
    }

    /// A cut page draws the same on a pool of one thread (the engines in turn on the
    /// calling thread), two or three, and with threads refused to some of its workers.
    #[test]
    fn a_cut_page_draws_the_same_whatever_the_threads() {
        let mut s = scene("sin(2*x)*cos(z)");
        s.grid = (400, 360);
        s.view = View::new(40.0, 35.0).unwrap();
        let p = prepare(&s).unwrap();
        assert_eq!(
            cuts_of(&p.items).len(),
            STRIPES - 1,
            "the scene must be cut"
        );
        let on = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("a thread pool");
            pool.install(|| remove_hidden(&p.items, s.tolerance))
        };
        let one = on(1);
        assert!(!one.0.is_empty());
        for threads in [2, 3] {
            assert!(one == on(threads), "{threads} threads: the drawing differs");
        }
        for refused in [1, 2, 3] {
            REFUSE_THREADS.store(refused, std::sync::atomic::Ordering::Relaxed);
            let without = on(2);
            REFUSE_THREADS.store(0, std::sync::atomic::Ordering::Relaxed);
            assert!(
                one == without,
                "threads refused ({refused}): the drawing differs"
            );
        }
    }

    /// The finite points of `points` that have a finite neighbour: those on a segment.
    fn on_a_segment(points: &[DVec2]) -> Vec<DVec2> {
        (0..points.len())
            .filter(|&k| points[k].is_finite())
            .filter(|&k| {
                (k > 0 && points[k - 1].is_finite())
                    || points.get(k + 1).is_some_and(|p| p.is_finite())
            })
            .map(|k| points[k])
            .collect()
    }

    proptest! {
        #![proptest_config(crate::proptest_config(512))]
        /// The parts cuts make: each wholly in its stripe, numbered in order; joined at
        /// the points they share they give back the line's finite points in order, with
        /// only points on the cuts added, each marked, and on a segment of the line.
        #[test]
        fn cuts_make_parts_that_give_the_line_back(
            xs in prop::collection::vec(prop_oneof![4 => -4i32..4, 1 => Just(i32::MIN)], 0..12),
            cuts in prop::collection::vec(prop_oneof![Just(0.0), Just(0.5), -3.0..3.0f64], 1..4),
        ) {
            let mut cuts = cuts;
            cuts.sort_by(f64::total_cmp);
            cuts.dedup();
            let on_cut = |x: f64| cuts.contains(&x);
            // Integer X (so points on the cut are common), i32::MIN a break.
            let points: Vec<DVec2> = xs
                .iter()
                .enumerate()
                .map(|(k, &x)| if x == i32::MIN {
                    DVec2::NAN
                } else {
                    DVec2::new(f64::from(x), k as f64)
                })
                .collect();
            let mut parts: Vec<(usize, usize, Vec<DVec2>, [bool; 2])> = Vec::new();
            let mut buf = Vec::new();
            clip(&points, &cuts, &mut buf, |ord, stripe, pts, added| {
                parts.push((ord, stripe, pts.to_vec(), added));
            });
            let finite: Vec<DVec2> = points.iter().copied().filter(|p| p.is_finite()).collect();
            // The points on a segment of the line: a lone point between breaks draws
            // nothing and need be in no part.
            let on_segment = on_a_segment(&points);
            let mut joined: Vec<DVec2> = Vec::new();
            for (n, (ord, stripe, pts, added)) in parts.iter().enumerate() {
                prop_assert_eq!(*ord, n);
                let whole = parts.len() == 1 && pts.len() == points.len();
                let lo = stripe.checked_sub(1).map_or(f64::NEG_INFINITY, |k| cuts[k]);
                let hi = cuts.get(*stripe).copied().unwrap_or(f64::INFINITY);
                for p in pts.iter().filter(|p| p.is_finite()) {
                    let inside = p.x >= lo && p.x < hi || p.x == hi;
                    prop_assert!(whole || inside, "{:?} in {:?} (cuts {:?})", p, parts, cuts);
                }
                if pts.is_empty() {
                    continue;
                }
                let ends = [pts[0], pts[pts.len() - 1]];
                for k in 0..2 {
                    if added[k] {
                        prop_assert!(on_cut(ends[k].x), "{:?} is on no cut", ends[k]);
                        prop_assert!(!finite.contains(&ends[k]));
                    }
                }
                // Its points on a segment (a lone point after a break may come along).
                let seg = on_a_segment(pts);
                for (k, p) in seg.iter().enumerate() {
                    let shared = k == 0 && joined.last() == Some(p);
                    if !(shared || k == 0 && added[0] || p == &ends[1] && added[1]) {
                        joined.push(*p);
                    }
                }
            }
            if !(parts.len() == 1 && parts[0].2.len() == points.len()) {
                prop_assert_eq!(&joined, &on_segment);
            }
            // An added point lies on a segment of the line that crosses its cut: between
            // the Ys of its ends.
            for (_, _, pts, added) in parts.iter().filter(|p| !p.2.is_empty()) {
                for (k, at) in [(0, pts[0]), (1, pts[pts.len() - 1])] {
                    if added[k] {
                        let crossed = points.windows(2).any(|w| {
                            let (p, q) = (w[0], w[1]);
                            (p.x - at.x) * (q.x - at.x) < 0.0
                                && at.y >= p.y.min(q.y)
                                && at.y <= p.y.max(q.y)
                        });
                        prop_assert!(crossed, "{:?} is on no segment across its cut", at);
                    }
                }
            }
        }
    }

    fn scene(expr: &str) -> Scene {
        Scene::new(Expression::parse(expr).unwrap())
    }

    proptest! {
        #![proptest_config(crate::proptest_config(256))]
        /// The anchors' slot map holds what a hash map holds, through growth and removals
        /// (keys from a small range, so that probes collide and shift often).
        #[test]
        fn the_slot_map_is_a_map(ops in prop::collection::vec((0u8..3, 0u32..64, any::<u32>()), 0..400)) {
            let mut map = SlotMap::default();
            let mut model = std::collections::HashMap::new();
            for (op, k, v) in ops {
                match op {
                    0 => {
                        map.insert(k, v);
                        model.insert(k, v);
                    }
                    1 => prop_assert_eq!(map.remove(k), model.remove(&k)),
                    _ => prop_assert_eq!(map.get(k), model.get(&k).copied()),
                }
                prop_assert_eq!(map.len, model.len());
            }
            for k in 0..64 {
                prop_assert_eq!(map.get(k), model.get(&k).copied());
            }
            let mut keys: Vec<u32> = map.keys().collect();
            keys.sort_unstable();
            let mut want: Vec<u32> = model.keys().copied().collect();
            want.sort_unstable();
            prop_assert_eq!(keys, want);
        }
    }

    /// An engine of a stripe drops the anchors it made whose last item it never sees,
    /// once it is past that item.
    #[test]
    fn anchors_whose_last_item_an_engine_never_sees_are_dropped() {
        let mut items = Items::new();
        let c = items.add_curve(true, Family::X, 0, 0.0);
        let line = |y: f64| [DVec2::new(0.0, y), DVec2::new(1.0, y)];
        items.push(&line(0.0), &[], c); // 0
        items.push(&line(1.0), &[0], c); // 1: names 0
        items.push(&line(2.0), &[0], c); // 2: names 0 last
        let mut cache = AnchorCache::new(&items.last_use);
        // An engine that sees item 1 but not item 2.
        cache.make(&items, &items.get(1));
        cache.release(1, &items.get(1));
        assert_eq!(cache.slot.get(0), Some(0), "alive after item 1");
        cache.release_before(2);
        assert_eq!(cache.slot.get(0), Some(0), "item 2 still to come");
        cache.release_before(3);
        assert_eq!(cache.slot.get(0), None, "dropped past item 2");
        assert!(cache.slots.iter().all(Option::is_none));
    }

    /// Every line of a wireframe across a pole joins its strip: traced to either side of
    /// the pole, or steeply, its points can share a page X, and such a line used to make
    /// no anchor, which left the surface between it and its neighbours out of the
    /// silhouette (at `sin(1/x)`, grid 300, the silhouette grew past 20 GB).
    #[test]
    fn lines_across_a_pole_join_their_strips() {
        for (expr, grid) in [
            ("ln(abs(x))", 20),
            ("ln(abs(x))", 40),
            ("1/(x*z)", 40),
            ("ln(abs(x*z))", 40),
        ] {
            let mut s = scene(expr);
            s.grid = (grid, grid);
            let p = prepare(&s).unwrap();
            let mut named = vec![false; p.items.len()];
            for item in p.items.iter() {
                for &a in item.anchors {
                    named[a as usize] = true;
                }
            }
            // A line that is a function of page X, but for steps of no width: a segment
            // of two finite points, and page X never turning back.
            let a_function = |pts: &[DVec2]| {
                let fin: Vec<f64> = pts.iter().filter(|p| p.is_finite()).map(|p| p.x).collect();
                let segment = pts
                    .windows(2)
                    .any(|w| w[0].is_finite() && w[1].is_finite() && w[0].x != w[1].x);
                segment
                    && (fin.windows(2).all(|w| w[1] >= w[0])
                        || fin.windows(2).all(|w| w[1] <= w[0]))
            };
            let unmade: Vec<usize> = (0..p.items.len())
                .filter(|&i| named[i] && a_function(p.items.get(i).points))
                .filter(|&i| Anchor::new(p.items.get(i).points).is_none())
                .collect();
            let functions = (0..p.items.len())
                .filter(|&i| named[i] && a_function(p.items.get(i).points))
                .count();
            assert!(
                functions > 100,
                "{expr} at grid {grid}: {functions} lines to try"
            );
            assert!(
                unmade.is_empty(),
                "{expr} at grid {grid}: no anchor of items {unmade:?}"
            );
        }
    }

    #[test]
    fn ends_are_carried_on_only_where_the_silhouette_is_resolved() {
        let depth = |expr: &str| {
            let s = scene(expr);
            let p = prepare(&s).unwrap();
            (shallow_depth(&s, &p), p.error_estimate)
        };
        // Resolved: the visibility tolerance, the lines' error, twice the silhouette's.
        let (d, e) = depth("exp(-(x^2+z^2))");
        assert!(e <= DEFAULT_SAMPLING_MM, "{e}");
        let want = DEFAULT_TOLERANCE_MM + 3.0 * DEFAULT_SAMPLING_MM;
        assert!((d - want).abs() < 1e-12, "{d}");
        // Unresolvable next to x = 0: nothing is carried on.
        let (d, e) = depth("sin(1/x)");
        assert!(e > SHALLOW_MAX_MM && d == 0.0, "{d} {e}");
        // A sampling tolerance so large that the depth would overflow (fuzz regression
        // shallow-depth-overflow): nothing either, and no panic in the engine.
        let mut s = scene("tan(7.875*x+z)");
        s.refine = Refine::Adaptive(1e308);
        let p = prepare(&s).unwrap();
        assert_eq!(shallow_depth(&s, &p), 0.0);
        plot(&s).unwrap();
    }

    #[test]
    fn replaced_points_keep_the_other_items_and_the_anchors() {
        let p = |x: f64| DVec2::new(x, 0.0);
        let mut items = Items::new();
        let c = items.add_curve(true, Family::X, 0, 0.0);
        items.push(&[p(0.0), p(1.0)], &[], c);
        items.push(&[p(2.0), p(3.0), p(4.0)], &[0], c);
        items.push(&[p(5.0), p(6.0)], &[1, 0], c);
        items.replace_points(vec![(1, vec![p(7.0), p(8.0)])]);
        let got: Vec<(Vec<DVec2>, Vec<u32>)> = items
            .iter()
            .map(|i| (i.points.to_vec(), i.anchors.to_vec()))
            .collect();
        assert_eq!(
            got,
            vec![
                (vec![p(0.0), p(1.0)], vec![]),
                (vec![p(7.0), p(8.0)], vec![0]),
                (vec![p(5.0), p(6.0)], vec![1, 0]),
            ]
        );
    }

    /// Page points of a folding, partly undefined surface on an `nx`×`nz` lattice: the
    /// wave seen from 30,30 with holes (NaN y), a wall of huge values and a flat patch.
    fn rough_page(nx: usize, nz: usize) -> Vec<DVec2> {
        let s = Scaling::new((-3.0, 3.0), (-3.0, 3.0), (-1.0, 1.0), 0.5);
        let p = Projection::new(s, View::default());
        let mut page = Vec::new();
        for j in 0..nz {
            for i in 0..nx {
                let (x, z) = (-3.0 + 6.0 * i as f64 / 9.0, -3.0 + 6.0 * j as f64 / 7.0);
                let y = match (i + 3 * j) % 11 {
                    0 => f64::NAN,
                    5 => 1e300,
                    _ if i < 2 && j < 2 => 0.25,
                    _ => (3.0 * x).sin() * (2.0 * z).cos(),
                };
                page.push(p.to_page(x, y, z) * 50.0);
            }
        }
        page
    }

    #[test]
    fn the_sags_of_one_pass_are_those_of_each_family_alone() {
        for (nx, nz) in [(2, 2), (2, 7), (9, 2), (10, 8), (31, 17)] {
            let page = rough_page(nx, nz);
            let (sx, sz, seconds) = sags(&page, nx, nz);
            assert_eq!(
                sx.to_bits(),
                sag(&page, nx, nz, true).to_bits(),
                "{nx}x{nz}"
            );
            assert_eq!(
                sz.to_bits(),
                sag(&page, nx, nz, false).to_bits(),
                "{nx}x{nz}"
            );
            if nx > 2 && nz > 2 {
                assert!(sx > 0.0 && sz > 0.0, "the wave bends both ways: {sx} {sz}");
            }
            // The tables are the differences each line's intervals predict from.
            for j in 0..nz {
                for i in 0..nx {
                    let row = |i: usize| page[j * nx + i];
                    let column = |j: usize| page[j * nx + i];
                    let (ax, az) = (seconds.along_x[j * nx + i], seconds.along_z[j * nx + i]);
                    assert_eq!(ax.to_bits(), grid::second_difference(row, nx, i).to_bits());
                    assert_eq!(
                        az.to_bits(),
                        grid::second_difference(column, nz, j).to_bits()
                    );
                }
            }
        }
    }

    #[test]
    fn wireframe_order_puts_strip_pieces_before_the_far_line() {
        let mut s = scene("x*z");
        s.grid = (3, 4);
        s.occlusion = Occlusion::Lines;
        let p = prepare(&s).unwrap();
        // Azimuth 30: x-lines primary, 4 of them, with 3 z-pieces in each of 3 strips.
        assert_eq!(p.items.len(), 4 + 3 * 3);
        let fam: String = p.items.iter().map(|i| i.family.name()).collect();
        assert_eq!(fam, "xzzzxzzzxzzzx");
        // Front to back: z increasing for cos θ > 0; z-pieces by x increasing (sin θ > 0).
        let xs: Vec<usize> = p
            .items
            .iter()
            .filter(|i| i.family == Family::X)
            .map(|i| i.line)
            .collect();
        assert_eq!(xs, vec![0, 1, 2, 3]);
        let zs: Vec<usize> = (1..4).map(|i| p.items.get(i).line).collect();
        assert_eq!(zs, vec![0, 1, 2]);
        assert_eq!(p.items.get(1).anchors, [0]);
        assert_eq!(p.items.get(2).anchors, [1, 0]);
        assert_eq!(p.items.get(4).anchors, [0, 1, 3]);
    }

    #[test]
    fn flat_function_edge_on_is_drawn_once() {
        // Elevation 0: every x-line of a flat surface lies on the same page line.
        let mut s = scene("1");
        s.view = View::new(0.0, 0.0).unwrap();
        s.grid = (5, 7);
        let d = plot(&s).unwrap();
        let total: f64 = d.paths.iter().map(|p| length(&p.points)).sum();
        assert!(
            (total - 190.0).abs() < 1e-6,
            "one line across the page width, got {total}"
        );
    }

    /// A spike far narrower than the grid: the samples are ~1e-98..1e-50, the occluder
    /// lattice finds values near 0.03. Normalised to the samples alone, the refit shrank
    /// the drawing to a point and nothing was drawn.
    #[test]
    fn a_spike_between_the_samples_does_not_shrink_the_drawing() {
        let s = scene("exp(-10000*(x^2+z^2))");
        let d = plot(&s).unwrap();
        let (lo, hi) = d
            .paths
            .iter()
            .flat_map(|p| p.points.iter())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.x), hi.max(p.x))
            });
        let width = s.page.width - 2.0 * s.margin;
        assert!(hi - lo > 0.99 * width, "drawing {lo}..{hi} on {width} mm");
        // Every grid line is drawn (nothing stands high enough to hide one).
        assert_eq!(d.paths.len(), 2 * 40, "{} paths", d.paths.len());
    }

    #[test]
    fn refinement_that_cannot_converge_stays_within_the_scene_budget() {
        // Far faster than any lattice: every line and piece spends its share. Without the
        // scene budget each one-interval piece could spend 2·3^8 (5.8 M evaluations here).
        let mut s = scene("sin(1e7*x)*cos(1e7*z)");
        s.grid = (10, 10);
        let p = prepare(&s).unwrap();
        let (rx, rz) = p.occluders;
        let (nx, nz) = (9 * rx + 1, 9 * rz + 1);
        let intervals = nz * (nx - 1) + nx * (nz - 1);
        // The budget; past it, in each of the two passes, 2 evaluations an interval and
        // for each part of an interval still being cut (2 a depth) of every line and
        // piece; edges aside (none here).
        let jobs = nx * nz + nx + nz;
        let past = 2 * (intervals + 2 * grid::MAX_DEPTH as usize * jobs);
        let bound = nx * nz + SCENE_LINE_EVALS * (nx + nz) + 2 * past;
        assert!(p.evaluations <= bound, "{} > {bound}", p.evaluations);
        assert!(p.evaluations > nx * nz + SCENE_LINE_EVALS * (nx + nz) / 2);
        // What was left undone is in the estimate.
        assert!(p.error_estimate > 1.0, "{}", p.error_estimate);
    }

    #[test]
    fn a_function_the_lattice_resolves_never_meets_the_scene_budget() {
        // Stiff, but resolved (sin(1/x) but for the intervals next to x = 0, which
        // MAX_DEPTH ends): the total stays far below the budget.
        for expr in ["sin(1/x)", "tanh(50*x)", "exp(-10000*(x^2+z^2))"] {
            let p = prepare(&scene(expr)).unwrap();
            let (rx, rz) = p.occluders;
            let lines = 39 * (rx + rz) + 2;
            assert!(
                p.evaluations < SCENE_LINE_EVALS * lines / 2,
                "{expr}: {} evaluations",
                p.evaluations
            );
        }
    }

    #[test]
    fn straight_down_hides_nothing() {
        let mut s = scene("sin(x)*cos(z)");
        s.view = View::new(30.0, 90.0).unwrap();
        s.grid = (6, 6);
        let p = prepare(&s).unwrap();
        let drawn_in: f64 = p.items.iter().map(|i| length(i.points)).sum();
        let (paths, _) = remove_hidden(&p.items, s.tolerance);
        let drawn: f64 = paths.iter().map(|p| length(&p.points)).sum();
        assert!(
            (drawn - drawn_in).abs() < 1e-6 * drawn_in,
            "{drawn} vs {drawn_in}"
        );
    }

    #[test]
    fn z_pieces_join_into_whole_z_lines() {
        let mut s = scene("0.01*x");
        s.grid = (4, 6);
        s.view = View::new(20.0, 60.0).unwrap();
        let d = plot(&s).unwrap();
        let z_paths = d.paths.iter().filter(|p| p.family == Family::Z).count();
        assert_eq!(
            z_paths, 4,
            "a plane seen from above shows each z-line whole"
        );
    }

    #[test]
    fn every_azimuth_quadrant_and_edge_on_view_works() {
        for az in [
            0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0, 17.0, -100.0,
        ] {
            for el in [-90.0, -30.0, 0.0, 30.0, 90.0] {
                let mut s = scene("exp(-(x^2+z^2))");
                s.grid = (9, 7);
                s.view = View::new(az, el).unwrap();
                for lines in [Lines::X, Lines::Z, Lines::Both] {
                    s.lines = lines;
                    let d = plot(&s).unwrap();
                    assert!(!d.paths.is_empty(), "az {az} el {el} {lines:?}");
                    for p in &d.paths {
                        for v in &p.points {
                            assert!(v.x >= 0.0 && v.x <= 210.0 && v.y >= 0.0 && v.y <= 297.0);
                        }
                    }
                }
            }
        }
    }
}
