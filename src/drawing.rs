//! The drawing: what the hidden-line stage hands to the writers.
//!
//! Plain data, already validated: every coordinate is finite and on the page, in page
//! millimetres with X to the right and Y down (as in SVG), origin at the top left corner
//! of the page. Writers only format it.

use glam::DVec2;

/// Which family a drawn curve belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Family {
    /// An x-line: a curve of constant z, x varies.
    X,
    /// A z-line: a curve of constant x, z varies.
    Z,
}

impl Family {
    /// The name used in JSON and messages: "x" or "z".
    pub fn name(self) -> &'static str {
        match self {
            Family::X => "x",
            Family::Z => "z",
        }
    }

    /// The other family.
    pub fn other(self) -> Family {
        match self {
            Family::X => Family::Z,
            Family::Z => Family::X,
        }
    }
}

/// One continuous visible run of a curve, as a polyline of at least two points.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    /// The family of the curve this run is part of.
    pub family: Family,
    /// The constant coordinate of that curve: z for [`Family::X`], x for [`Family::Z`].
    pub at: f64,
    /// Whether the run is seen from above, seen from below (the underside), or hidden.
    pub kind: crate::horizon::Kind,
    /// Page points, millimetres, Y down.
    pub points: Vec<DVec2>,
}

/// The page the drawing sits on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Page {
    /// Width in millimetres.
    pub width: f64,
    /// Height in millimetres.
    pub height: f64,
}

/// A finished drawing, ready to be written in any format.
#[derive(Debug, Clone, PartialEq)]
pub struct Drawing {
    /// The expression as given (after trimming and without a leading `y =`).
    pub expression: String,
    /// The x range sampled, `[min, max]`.
    pub x_range: [f64; 2],
    /// The z range sampled, `[min, max]`.
    pub z_range: [f64; 2],
    /// Rows of the affine map from world `(x, y, z, 1)`, with y = f(x, z) unscaled, to
    /// page `(X, Y, depth)`: millimetres, X right, Y down, depth growing away from the
    /// viewer.
    pub projection: [[f64; 4]; 3],
    /// The page.
    pub page: Page,
    /// Pen width in millimetres (the SVG stroke width).
    pub pen_width: f64,
    /// The visible runs, in drawing order.
    pub paths: Vec<Path>,
}
