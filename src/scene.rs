//! The scene: all settings of one plot, and the pipeline that turns them into a drawing.
//!
//! [`prepare`] samples the expression, fits the projection to the page and lists the lines
//! as [`Item`]s in the order the horizon engine must see them; [`remove_hidden`] runs the
//! engine over them and collects the visible runs; [`plot`] does both.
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

use crate::drawing::{Drawing, Family, Page, Path};
use crate::error::{Error, Result};
use crate::expr::Expression;
use crate::grid::{self, Grid};
use crate::horizon::{Anchor, Horizon, DEFAULT_TOLERANCE_MM};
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

/// Every setting of one plot.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The compiled expression y = f(x, z).
    pub expression: Expression,
    /// x range sampled, min < max.
    pub x_range: (f64, f64),
    /// z range sampled, min < max.
    pub z_range: (f64, f64),
    /// Samples along x (number of z-lines) and along z (number of x-lines), each ≥ 2.
    pub grid: (usize, usize),
    /// Which families are drawn.
    pub lines: Lines,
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
}

/// A4 portrait, millimetres.
pub const A4: Page = Page {
    width: 210.0,
    height: 297.0,
};

impl Scene {
    /// A scene with the documented defaults: x and z in −3..3, a 40×40 grid, the
    /// wireframe, view 30,30, A4, 10 mm margins, 0.3 mm pen.
    pub fn new(expression: Expression) -> Scene {
        Scene {
            expression,
            x_range: (-3.0, 3.0),
            z_range: (-3.0, 3.0),
            grid: (40, 40),
            lines: Lines::Both,
            view: View::default(),
            page: A4,
            margin: 10.0,
            pen_width: 0.3,
            tolerance: DEFAULT_TOLERANCE_MM,
            height: 0.5,
        }
    }

    /// Checks every setting; the library's entry points call it first.
    pub fn validate(&self) -> Result<()> {
        check_range("--x-range", self.x_range)?;
        check_range("--z-range", self.z_range)?;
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
        if !(self.pen_width.is_finite() && self.pen_width > 0.0) {
            return Err(Error::setting(
                "--pen-width",
                "must be a positive number of mm",
            ));
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return Err(Error::setting(
                "tolerance",
                "must be a non-negative number of mm",
            ));
        }
        if !(self.height.is_finite() && self.height >= 0.0) {
            return Err(Error::setting("--height", "must be a non-negative number"));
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
            format!("the minimum must be less than the maximum, got {lo}:{hi}"),
        ));
    }
    Ok(())
}

/// One line handed to the horizon engine.
#[derive(Debug, Clone, PartialEq)]
pub struct Item {
    /// Page points in processing order; NaN points are breaks (undefined samples).
    pub points: Vec<DVec2>,
    /// The earlier item this one is joined to by surface.
    pub anchor: Option<usize>,
    /// Whether its visible pieces are drawn (otherwise it only hides).
    pub draw: bool,
    /// The family of the curve it belongs to.
    pub family: Family,
    /// Index of that curve within its family (row j for x-lines, column i for z-lines).
    pub line: usize,
    /// The curve's constant coordinate: z for x-lines, x for z-lines.
    pub at: f64,
}

/// A scene ready for hidden-line removal.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The samples.
    pub grid: Grid,
    /// The projection, fitted to the page.
    pub projection: Projection,
    /// The lines, in processing order.
    pub items: Vec<Item>,
}

/// Samples the scene, fits it to the page and orders its lines.
pub fn prepare(scene: &Scene) -> Result<Prepared> {
    scene.validate()?;
    let (nx, nz) = scene.grid;
    let grid = grid::sample(&scene.expression, scene.x_range, scene.z_range, nx, nz)?;
    let Some(y_extent) = grid.y_extent() else {
        return Err(Error::setting(
            "expression",
            "it is undefined (NaN or infinite) at every sample of the domain",
        ));
    };
    let scaling = Scaling::new(scene.x_range, scene.z_range, y_extent, scene.height);
    let samples = (0..nz).flat_map(|j| {
        let g = &grid;
        (0..nx).map(move |i| (g.xs[i], g.y(i, j), g.zs[j]))
    });
    let projection = Projection::new(scaling, scene.view).fit(samples, scene.page, scene.margin);
    let page: Vec<DVec2> = (0..nz)
        .flat_map(|j| {
            let g = &grid;
            (0..nx).map(move |i| projection.to_page(g.xs[i], g.y(i, j), g.zs[j]))
        })
        .collect();
    let items = order_items(&grid, &projection, &page, scene.lines);
    Ok(Prepared {
        grid,
        projection,
        items,
    })
}

/// Lists the lines of `lines` in processing order (see the module doc).
fn order_items(grid: &Grid, proj: &Projection, page: &[DVec2], lines: Lines) -> Vec<Item> {
    let (nx, nz) = (grid.nx(), grid.nz());
    let count = |f: Family| if f == Family::X { nz } else { nx };
    let at = |f: Family, k: usize| {
        if f == Family::X {
            grid.zs[k]
        } else {
            grid.xs[k]
        }
    };
    // Point `t` along line `k` of family `f`.
    let pt = |f: Family, k: usize, t: usize| match f {
        Family::X => page[k * nx + t],
        Family::Z => page[t * nx + k],
    };
    let whole = |f: Family, k: usize, anchor: Option<usize>| Item {
        points: order(count(f.other()), proj.points_ascending(f))
            .into_iter()
            .map(|t| pt(f, k, t))
            .collect(),
        anchor,
        draw: true,
        family: f,
        line: k,
        at: at(f, k),
    };
    let mut items = Vec::new();
    match lines {
        Lines::X | Lines::Z => {
            let f = if lines == Lines::X {
                Family::X
            } else {
                Family::Z
            };
            for k in order(count(f), proj.lines_ascending(f)) {
                let anchor = items.len().checked_sub(1);
                items.push(whole(f, k, anchor));
            }
        }
        Lines::Both => {
            let p = proj.primary();
            let s = p.other();
            let mut prev: Option<(usize, usize)> = None; // (line index, item index)
            for k in order(count(p), proj.lines_ascending(p)) {
                if let Some((kp, ip)) = prev {
                    for b in order(count(s), proj.lines_ascending(s)) {
                        items.push(Item {
                            points: vec![pt(p, kp, b), pt(p, k, b)],
                            anchor: Some(ip),
                            draw: true,
                            family: s,
                            line: b,
                            at: at(s, b),
                        });
                    }
                }
                let anchor = prev.map(|(_, ip)| ip);
                prev = Some((k, items.len()));
                items.push(whole(p, k, anchor));
            }
        }
    }
    items
}

/// Counts from one run of hidden-line removal.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Stats {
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
pub fn remove_hidden(items: &[Item], tolerance: f64) -> (Vec<Path>, Stats) {
    let mut engine = Horizon::new(tolerance);
    let mut anchors: Vec<Option<Option<Anchor>>> = vec![None; items.len()];
    let mut paths: Vec<Path> = Vec::new();
    // The index in `paths` of the last path of each curve, to join runs that meet.
    let mut last: std::collections::HashMap<(Family, usize), usize> = Default::default();
    let mut stats = Stats::default();
    for item in items {
        stats.segments_in += item.points.len().saturating_sub(1);
        let anchor = item.anchor.and_then(|a| {
            anchors[a]
                .get_or_insert_with(|| Anchor::new(&items[a].points))
                .as_ref()
        });
        let pieces = engine.process(&item.points, anchor);
        if !item.draw {
            continue;
        }
        for piece in pieces {
            let key = (item.family, item.line);
            if let Some(&p) = last.get(&key) {
                let path = &mut paths[p];
                if path.points.last() == piece.first() {
                    path.points.extend_from_slice(&piece[1..]);
                    continue;
                }
            }
            last.insert(key, paths.len());
            paths.push(Path {
                family: item.family,
                at: item.at,
                points: piece,
            });
        }
    }
    paths.retain(|p| length(&p.points) >= tolerance);
    stats.peak_breakpoints = engine.peak_breakpoints();
    stats.segments_drawn = paths.iter().map(|p| p.points.len() - 1).sum();
    stats.drawn_length = paths.iter().map(|p| length(&p.points)).sum();
    (paths, stats)
}

/// Length of a polyline.
pub fn length(points: &[DVec2]) -> f64 {
    points.windows(2).map(|w| w[0].distance(w[1])).sum()
}

/// The whole pipeline: samples, projects, removes hidden lines.
pub fn plot(scene: &Scene) -> Result<Drawing> {
    plot_with_stats(scene).map(|(d, _)| d)
}

/// [`plot`], with the counts of the hidden-line stage.
pub fn plot_with_stats(scene: &Scene) -> Result<(Drawing, Stats)> {
    let prepared = prepare(scene)?;
    let (paths, stats) = remove_hidden(&prepared.items, scene.tolerance);
    let drawing = Drawing {
        expression: scene.expression.source().to_string(),
        x_range: [scene.x_range.0, scene.x_range.1],
        z_range: [scene.z_range.0, scene.z_range.1],
        projection: prepared.projection.matrix_rows(),
        page: scene.page,
        pen_width: scene.pen_width,
        paths,
    };
    Ok((drawing, stats))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(expr: &str) -> Scene {
        Scene::new(Expression::parse(expr).unwrap())
    }

    #[test]
    fn wireframe_order_puts_strip_pieces_before_the_far_line() {
        let mut s = scene("x*z");
        s.grid = (3, 4);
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
        let zs: Vec<usize> = p.items[1..4].iter().map(|i| i.line).collect();
        assert_eq!(zs, vec![0, 1, 2]);
        assert_eq!(p.items[1].anchor, Some(0));
        assert_eq!(p.items[4].anchor, Some(0));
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

    #[test]
    fn straight_down_hides_nothing() {
        let mut s = scene("sin(x)*cos(z)");
        s.view = View::new(30.0, 90.0).unwrap();
        s.grid = (6, 6);
        let p = prepare(&s).unwrap();
        let drawn_in: f64 = p.items.iter().map(|i| length(&i.points)).sum();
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
