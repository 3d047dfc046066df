//! The view: from world (x, y, z) to page millimetres, and the front-to-back order.
//!
//! Orthographic projection. The world box is first normalised — x and z to [−1, 1], y to
//! [−[`Scaling::height`], +height] — so that any magnitude of input (1e−12 wide ranges,
//! values near 1e308) becomes numbers near 1 before anything is multiplied. Then, with
//! azimuth θ and elevation φ:
//!
//! ```text
//! page right   X  = x·cosθ − z·sinθ
//! horizontal   z' = x·sinθ + z·cosθ        (how far back, ignoring height)
//! page up      U  = y·cosφ + z'·sinφ       (page Y = −U)
//! depth        D  = z'·cosφ − y·sinφ
//! ```
//!
//! At azimuth 0 you stand on the −z side looking toward +z, with x to your right; azimuth
//! 90 puts you on the −x side looking toward +x. Elevation 30 looks down from 30° above
//! the horizon; −30 looks up from below; ±90 is straight down or up.
//!
//! Page X does not depend on y, so the surface points on one vertical page line lie on
//! one straight line of the (x, z) domain, and what can hide a point is what lies in front
//! of it (smaller z') on that line. Hence lines are processed in increasing z': x-lines
//! (constant z = c) by increasing c·sign(cosθ), z-lines (constant x = c) by increasing
//! c·sign(sinθ). Sines and cosines of multiples of 90° are exact, so an edge-on family
//! projects to exactly vertical page lines.

use glam::{DMat4, DVec2, DVec4};

use crate::drawing::{Family, Page};
use crate::error::{Error, Result};

/// Azimuth and elevation, in degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Rotation about the vertical axis, degrees (any finite value).
    pub azimuth: f64,
    /// Angle above the horizon, degrees, in [−90, 90].
    pub elevation: f64,
}

impl View {
    /// A checked view.
    pub fn new(azimuth: f64, elevation: f64) -> Result<View> {
        if !azimuth.is_finite() || !elevation.is_finite() {
            return Err(Error::setting("--view", "angles must be finite numbers"));
        }
        if elevation.abs() > 90.0 {
            return Err(Error::setting(
                "--view",
                format!("elevation must be between -90 and 90 degrees, got {elevation}"),
            ));
        }
        Ok(View { azimuth, elevation })
    }
}

impl Default for View {
    fn default() -> Self {
        View {
            azimuth: 30.0,
            elevation: 30.0,
        }
    }
}

/// Sine and cosine of an angle in degrees, exact at multiples of 90°.
pub fn sin_cos_deg(deg: f64) -> (f64, f64) {
    let r = deg.rem_euclid(360.0);
    if r == 0.0 {
        (0.0, 1.0)
    } else if r == 90.0 {
        (1.0, 0.0)
    } else if r == 180.0 {
        (0.0, -1.0)
    } else if r == 270.0 {
        (-1.0, 0.0)
    } else {
        r.to_radians().sin_cos()
    }
}

/// How the world box is normalised before the rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scaling {
    /// Centre and half-width of the x range.
    pub xc: f64,
    /// Half-width of the x range (> 0).
    pub hx: f64,
    /// Centre of the z range.
    pub zc: f64,
    /// Half-width of the z range (> 0).
    pub hz: f64,
    /// Centre of the y extent.
    pub yc: f64,
    /// Half-height of the y extent (0 for a constant function).
    pub hy: f64,
    /// Half-height of the normalised box relative to its half-width of 1.
    pub height: f64,
}

impl Scaling {
    /// The normalisation for the given ranges. Halves are taken before subtracting, so
    /// `hi − lo` never overflows.
    pub fn new(x: (f64, f64), z: (f64, f64), y: (f64, f64), height: f64) -> Scaling {
        let half = |lo: f64, hi: f64| (0.5 * lo + 0.5 * hi, 0.5 * hi - 0.5 * lo);
        let (xc, hx) = half(x.0, x.1);
        let (zc, hz) = half(z.0, z.1);
        let (yc, hy) = half(y.0, y.1);
        // A y extent so small that its reciprocal overflows (subnormal values) cannot be
        // mapped to millimetres by any f64 matrix: it is drawn flat, like a constant.
        let hy = if (height / hy).is_finite() { hy } else { 0.0 };
        Scaling {
            xc,
            hx,
            zc,
            hz,
            yc,
            hy,
            height,
        }
    }

    /// World to the normalised box; NaN y stays NaN.
    #[inline]
    pub fn apply(&self, x: f64, y: f64, z: f64) -> (f64, f64, f64) {
        let yn = if self.hy > 0.0 {
            (y - self.yc) / self.hy * self.height
        } else {
            // A constant function: flat, but NaN still marks "no surface".
            y * 0.0
        };
        ((x - self.xc) / self.hx, yn, (z - self.zc) / self.hz)
    }
}

/// The complete map from world to page, fitted to the page.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// World normalisation.
    pub scaling: Scaling,
    /// sin θ, cos θ of the azimuth.
    pub st: f64,
    /// cos θ.
    pub ct: f64,
    /// sin φ of the elevation.
    pub sp: f64,
    /// cos φ.
    pub cp: f64,
    /// Millimetres per normalised unit.
    pub scale: f64,
    /// Page X of normalised X = 0.
    pub ox: f64,
    /// Page Y of normalised U = 0.
    pub oy: f64,
}

impl Projection {
    /// A projection with unit scale and no offset; [`Projection::fit`] sets those.
    pub fn new(scaling: Scaling, view: View) -> Projection {
        let (st, ct) = sin_cos_deg(view.azimuth);
        let (sp, cp) = sin_cos_deg(view.elevation);
        Projection {
            scaling,
            st,
            ct,
            sp,
            cp,
            scale: 1.0,
            ox: 0.0,
            oy: 0.0,
        }
    }

    /// Normalised page coordinates (X, U) of a world point, before the page fit.
    #[inline]
    fn xu(&self, x: f64, y: f64, z: f64) -> (f64, f64) {
        let (x, y, z) = self.scaling.apply(x, y, z);
        let zp = x * self.st + z * self.ct;
        (x * self.ct - z * self.st, y * self.cp + zp * self.sp)
    }

    /// The point (X, U) of a world point in the unscaled page plane, what
    /// [`Projection::extent`] boxes: [`Projection::plane_to_page`] of it is exactly
    /// [`Projection::to_page`] of the world point, and does not depend on the fit, so
    /// one pass can both box the points and keep them for the page.
    #[inline]
    pub fn plane(&self, x: f64, y: f64, z: f64) -> DVec2 {
        let (px, pu) = self.xu(x, y, z);
        DVec2::new(px, pu)
    }

    /// The page point of a point of [`Projection::plane`] (with this projection's
    /// rotation and normalisation): the fit's scale and offset.
    #[inline]
    pub fn plane_to_page(&self, q: DVec2) -> DVec2 {
        DVec2::new(self.ox + self.scale * q.x, self.oy - self.scale * q.y)
    }

    /// The box of [`Projection::extent`] grown by one point of [`Projection::plane`]
    /// (skipped if not finite).
    #[inline]
    pub fn extend_extent(e: [f64; 4], q: DVec2) -> [f64; 4] {
        if q.x.is_finite() && q.y.is_finite() {
            Self::union_extent(e, [q.x, q.x, q.y, q.y])
        } else {
            e
        }
    }

    /// The box of the finite page points `points`, as [`Projection::extend_extent`] grows
    /// it from [`Projection::EMPTY_EXTENT`].
    pub fn points_extent(points: &[DVec2]) -> [f64; 4] {
        points
            .iter()
            .fold(Self::EMPTY_EXTENT, |e, &p| Self::extend_extent(e, p))
    }

    /// Scales and centres the projection so that every given world point lands inside
    /// the page less its margins. Points with a NaN y are skipped.
    pub fn fit(
        self,
        points: impl Iterator<Item = (f64, f64, f64)>,
        page: Page,
        margin: f64,
    ) -> Projection {
        let e = self.extent(points);
        self.fit_extent(e, page, margin)
    }

    /// The box `[x0, x1, u0, u1]` of the given world points in the unscaled page plane
    /// (X right, U up), points with a NaN y skipped: what [`Projection::fit`] fits. Boxes
    /// of parts of the points combine with [`Projection::union_extent`] to exactly the
    /// box of all of them (least and greatest values, in any order).
    pub fn extent(&self, points: impl Iterator<Item = (f64, f64, f64)>) -> [f64; 4] {
        points.fold(Self::EMPTY_EXTENT, |e, (x, y, z)| {
            Self::extend_extent(e, self.plane(x, y, z))
        })
    }

    /// The box of no point.
    pub const EMPTY_EXTENT: [f64; 4] = [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];

    /// The box of two boxes of [`Projection::extent`] (finite values or the empty box's
    /// infinities). In the total order, so that even −0 and +0 give the same box however
    /// the points are grouped.
    #[inline]
    pub fn union_extent(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
        use crate::grid::{total_max, total_min};
        [
            total_min(a[0], b[0]),
            total_max(a[1], b[1]),
            total_min(a[2], b[2]),
            total_max(a[3], b[3]),
        ]
    }

    /// [`Projection::fit`] to the box `[x0, x1, u0, u1]` of [`Projection::extent`].
    pub fn fit_extent(mut self, [x0, x1, u0, u1]: [f64; 4], page: Page, margin: f64) -> Projection {
        let (x0, x1, u0, u1) = if !(x0 <= x1 && u0 <= u1) {
            (0.0, 0.0, 0.0, 0.0)
        } else {
            (x0, x1, u0, u1)
        };
        let (aw, ah) = (page.width - 2.0 * margin, page.height - 2.0 * margin);
        let (bw, bh) = (x1 - x0, u1 - u0);
        let sx = if bw > 0.0 { aw / bw } else { f64::INFINITY };
        let sy = if bh > 0.0 { ah / bh } else { f64::INFINITY };
        let s = if sx < sy { sx } else { sy };
        let s = if s.is_finite() { s } else { 1.0 };
        self.scale = s;
        self.ox = margin + 0.5 * (aw - s * bw) - s * x0;
        self.oy = margin + 0.5 * (ah - s * bh) + s * u1;
        self
    }

    /// Page point (millimetres, Y down) of a world point; NaN where y is NaN.
    #[inline]
    pub fn to_page(&self, x: f64, y: f64, z: f64) -> DVec2 {
        self.plane_to_page(self.plane(x, y, z))
    }

    /// The affine map world (x, y, z, 1) → page (X, Y, depth) as a matrix, depth in
    /// millimetres growing away from the viewer.
    pub fn matrix(&self) -> DMat4 {
        let n = &self.scaling;
        let ky = if n.hy > 0.0 { n.height / n.hy } else { 0.0 };
        let norm = DMat4::from_cols(
            DVec4::new(1.0 / n.hx, 0.0, 0.0, 0.0),
            DVec4::new(0.0, ky, 0.0, 0.0),
            DVec4::new(0.0, 0.0, 1.0 / n.hz, 0.0),
            DVec4::new(-n.xc / n.hx, -n.yc * ky, -n.zc / n.hz, 1.0),
        );
        let (st, ct, sp, cp) = (self.st, self.ct, self.sp, self.cp);
        // Rows: X, U, D (z' folded in).
        let rot = DMat4::from_cols(
            DVec4::new(ct, sp * st, cp * st, 0.0),
            DVec4::new(0.0, cp, -sp, 0.0),
            DVec4::new(-st, sp * ct, cp * ct, 0.0),
            DVec4::new(0.0, 0.0, 0.0, 1.0),
        );
        let s = self.scale;
        let page = DMat4::from_cols(
            DVec4::new(s, 0.0, 0.0, 0.0),
            DVec4::new(0.0, -s, 0.0, 0.0),
            DVec4::new(0.0, 0.0, s, 0.0),
            DVec4::new(self.ox, self.oy, 0.0, 1.0),
        );
        page * rot * norm
    }

    /// The first three rows of [`Projection::matrix`].
    pub fn matrix_rows(&self) -> [[f64; 4]; 3] {
        let m = self.matrix();
        [0, 1, 2].map(|r| m.row(r).to_array())
    }

    /// Whether lines of `family` project to vertical page segments (seen edge-on).
    pub fn edge_on(&self, family: Family) -> bool {
        match family {
            Family::X => self.ct == 0.0,
            Family::Z => self.st == 0.0,
        }
    }

    /// The family to process as the primary one in a wireframe: the one closer to
    /// perpendicular to the view (x-lines on a tie).
    pub fn primary(&self) -> Family {
        if self.ct.abs() >= self.st.abs() {
            Family::X
        } else {
            Family::Z
        }
    }

    /// Whether lines of `family` go front to back with increasing index (increasing z
    /// for x-lines, increasing x for z-lines).
    pub fn lines_ascending(&self, family: Family) -> bool {
        match family {
            Family::X => self.ct >= 0.0,
            Family::Z => self.st >= 0.0,
        }
    }

    /// Whether the points along a line of `family` go front to back with increasing
    /// index (x along an x-line, z along a z-line). Matters for edge-on lines, whose
    /// points must come front to back.
    pub fn points_ascending(&self, family: Family) -> bool {
        match family {
            Family::X => self.st >= 0.0,
            Family::Z => self.ct >= 0.0,
        }
    }
}

/// Indices `0..n`, ascending or descending.
pub fn order(n: usize, ascending: bool) -> Vec<usize> {
    if ascending {
        (0..n).collect()
    } else {
        (0..n).rev().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn proj(az: f64, el: f64) -> Projection {
        let s = Scaling::new((-1.0, 1.0), (-1.0, 1.0), (-1.0, 1.0), 1.0);
        Projection::new(s, View::new(az, el).unwrap())
    }

    #[test]
    fn quarter_turns_are_exact() {
        assert_eq!(sin_cos_deg(0.0), (0.0, 1.0));
        assert_eq!(sin_cos_deg(90.0), (1.0, 0.0));
        assert_eq!(sin_cos_deg(-90.0), (-1.0, 0.0));
        assert_eq!(sin_cos_deg(540.0), (0.0, -1.0));
        let (s, c) = sin_cos_deg(30.0);
        assert!((s - 0.5).abs() < 1e-15 && (c - 0.75f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn convention_azimuth_zero_looks_along_plus_z() {
        let p = proj(0.0, 30.0);
        // x to the right.
        assert!(p.to_page(1.0, 0.0, 0.0).x > p.to_page(-1.0, 0.0, 0.0).x);
        // Farther (larger z) appears higher on the page (smaller page Y) from above.
        assert!(p.to_page(0.0, 0.0, 1.0).y < p.to_page(0.0, 0.0, -1.0).y);
        // Larger y is up.
        assert!(p.to_page(0.0, 1.0, 0.0).y < p.to_page(0.0, -1.0, 0.0).y);
        // x-lines go front to back with increasing z, and are not edge-on.
        assert!(p.lines_ascending(Family::X));
        assert!(p.edge_on(Family::Z) && !p.edge_on(Family::X));
        assert_eq!(p.primary(), Family::X);
        // From azimuth 90 z-lines are the primary family.
        assert_eq!(proj(90.0, 30.0).primary(), Family::Z);
        assert!(proj(90.0, 30.0).edge_on(Family::X));
    }

    #[test]
    fn matrix_matches_to_page() {
        let s = Scaling::new((1e-12, 2e-12), (-3.0, 5.0), (-1e300, 1e300), 0.5);
        let page = Page {
            width: 210.0,
            height: 297.0,
        };
        let p = Projection::new(s, View::new(37.0, 21.0).unwrap()).fit(
            [
                (1e-12, -1e300, -3.0),
                (2e-12, 1e300, 5.0),
                (1.5e-12, 0.0, 1.0),
            ]
            .into_iter(),
            page,
            10.0,
        );
        let m = p.matrix();
        for (x, y, z) in [(1e-12, -1e300, -3.0), (1.7e-12, 3e299, 4.0)] {
            let a = p.to_page(x, y, z);
            let b = m * DVec4::new(x, y, z, 1.0);
            assert!(
                (a.x - b.x).abs() < 1e-6 && (a.y - b.y).abs() < 1e-6,
                "{a} {b}"
            );
        }
    }

    #[test]
    fn fit_stays_inside_the_margins_and_centres() {
        let s = Scaling::new((-2.0, 2.0), (-2.0, 2.0), (0.0, 1.0), 0.5);
        let page = Page {
            width: 210.0,
            height: 297.0,
        };
        let pts: Vec<(f64, f64, f64)> = (0..=20)
            .flat_map(|i| {
                (0..=20).map(move |j| {
                    (
                        -2.0 + 0.2 * i as f64,
                        0.05 * j as f64,
                        -2.0 + 0.2 * j as f64,
                    )
                })
            })
            .collect();
        let p = Projection::new(s, View::default()).fit(pts.iter().copied(), page, 15.0);
        let q: Vec<DVec2> = pts.iter().map(|&(x, y, z)| p.to_page(x, y, z)).collect();
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for v in &q {
            x0 = x0.min(v.x);
            x1 = x1.max(v.x);
            y0 = y0.min(v.y);
            y1 = y1.max(v.y);
        }
        assert!(x0 >= 15.0 - 1e-9 && x1 <= 195.0 + 1e-9 && y0 >= 15.0 - 1e-9 && y1 <= 282.0 + 1e-9);
        assert!(((x0 + x1) / 2.0 - 105.0).abs() < 1e-9);
        assert!(((y0 + y1) / 2.0 - 148.5).abs() < 1e-9);
        assert!((x1 - x0 - 180.0).abs() < 1e-9 || (y1 - y0 - 267.0).abs() < 1e-9);
    }
}
