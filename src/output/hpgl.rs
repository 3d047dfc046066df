//! The drawing as HP-GL for pen plotters.
//!
//! Absolute plotter units, origin at the bottom left with Y up (the page is Y down, so Y
//! is flipped against the page height). The output is `IN;`, then per pen `SP n;` (and
//! `VS v;` if a speed is set), per stroke `PU x,y;` and one or more `PD x,y,x,y,…;`, and
//! finally `PU;` `SP0;`. Every command ends with `;` and a newline, which plotters ignore
//! but line-oriented senders and people reading the file rely on; `PD` lists are cut at
//! [`MAX_PD_PAIRS`] pairs (at most about 13 bytes a pair, so a command stays far below the
//! 1024-byte buffer of an HP 7475A without handshaking).
//!
//! A [`Device`] carries its own plotter unit and plot areas: the HP 7475A's unit is
//! 0.02488 mm, not the standard 0.025 mm, which is 2 mm across A3.

use std::io::{self, Write};

use super::fmt;
use crate::strokes::Plan;
use crate::{Drawing, Error, Page, Result};

/// Plotter units per millimetre of the HP-GL/2 standard: a step of 0.025 mm.
pub const UNITS_PER_MM: f64 = 40.0;

/// Most coordinate pairs in one `PD` command; longer runs continue in another `PD` with
/// the pen still down. Old plotters have small command buffers and some reject long
/// parameter lists.
pub const MAX_PD_PAIRS: usize = 64;

/// A plotter: its unit, pens and plot areas.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Device {
    /// The name used by `--device`.
    pub name: &'static str,
    /// Plotter units per millimetre.
    pub units_per_mm: f64,
    /// Pens in the carousel.
    pub pens: u32,
    /// Plot areas: paper name, width and height in mm of the paper, and the largest x
    /// and y in plotter units (the area runs from 0). Empty: only the HP-GL integer range.
    pub areas: &'static [(&'static str, f64, f64, i64, i64)],
}

/// A generic HP-GL/2 device: 40 units per mm, coordinates checked only against the
/// signed 16-bit range.
pub const GENERIC: Device = Device {
    name: "generic",
    units_per_mm: UNITS_PER_MM,
    pens: 8,
    areas: &[],
};

/// The devices `--device` knows (units and areas from their manuals).
pub const DEVICES: [Device; 4] = [
    GENERIC,
    Device {
        name: "hp7475a",
        units_per_mm: 1.0 / 0.02488,
        pens: 6,
        areas: &[
            ("A4", 297.0, 210.0, 11040, 7721),
            ("A3", 420.0, 297.0, 16158, 11040),
            ("letter", 279.4, 215.9, 10365, 7962),
        ],
    },
    Device {
        name: "hp7550",
        units_per_mm: UNITS_PER_MM,
        pens: 8,
        areas: &[
            ("A4", 297.0, 210.0, 10870, 7600),
            ("A3", 420.0, 297.0, 15970, 10870),
        ],
    },
    Device {
        name: "dxy",
        units_per_mm: UNITS_PER_MM,
        pens: 8,
        areas: &[("A4", 297.0, 210.0, 11880, 8400)],
    },
];

impl Device {
    /// The device called `name`.
    pub fn by_name(name: &str) -> Option<Device> {
        DEVICES
            .iter()
            .copied()
            .find(|d| d.name.eq_ignore_ascii_case(name))
    }

    /// The plot area for `page`: the one for that paper (either orientation), else the
    /// largest. `None` for a device without areas.
    pub fn area(&self, page: Page) -> Option<(&'static str, i64, i64)> {
        let same = |w: f64, h: f64| {
            let near = |a: f64, b: f64| (a - b).abs() < 1.0;
            (near(w, page.width) && near(h, page.height))
                || (near(h, page.width) && near(w, page.height))
        };
        self.areas
            .iter()
            .find(|a| same(a.1, a.2))
            .or_else(|| self.areas.iter().max_by_key(|a| a.3 * a.4))
            .map(|a| (a.0, a.3, a.4))
    }

    fn units_of(&self, page: Page, p: glam::DVec2) -> (i64, i64) {
        (
            to_units(p.x, self.units_per_mm),
            to_units(page.height - p.y, self.units_per_mm),
        )
    }
}

/// Checks that every stroke of `plan` lies inside the device's plot area (or the HP-GL
/// integer range) and that it has enough pens.
pub fn check(drawing: &Drawing, plan: &Plan, device: &Device) -> Result<()> {
    let (mut x1, mut y1) = (i64::MIN, i64::MIN);
    let (mut x0, mut y0) = (i64::MAX, i64::MAX);
    for s in &plan.strokes {
        for p in &s.points {
            let (x, y) = device.units_of(drawing.page, *p);
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
        }
    }
    if let Some(&pen) = plan.pens().iter().max() {
        if pen > device.pens {
            return Err(Error::setting(
                "--device",
                format!(
                    "the drawing needs {pen} pens; the {} has {}",
                    device.name, device.pens
                ),
            ));
        }
    }
    if x0 > x1 {
        return Ok(());
    }
    let (name, xmax, ymax) = device
        .area(drawing.page)
        .unwrap_or(("HP-GL range", 32767, 32767));
    let (xmin, ymin) = if device.areas.is_empty() {
        (-32768, -32768)
    } else {
        (0, 0)
    };
    if x0 < xmin || y0 < ymin || x1 > xmax || y1 > ymax {
        let mm = |u: i64| u as f64 / device.units_per_mm;
        return Err(Error::setting(
            "--device",
            format!(
                "the drawing reaches {:.1} x {:.1} mm but the {} plot area ({name}) is {:.1} x {:.1} mm; \
                 use a larger --margin, a smaller --page or --landscape",
                mm(x1),
                mm(y1),
                device.name,
                mm(xmax),
                mm(ymax)
            ),
        ));
    }
    Ok(())
}

/// Writes `drawing`'s paths as they are, one pen, for the generic device.
pub fn write(drawing: &Drawing, w: &mut impl Write) -> io::Result<()> {
    write_plan(drawing, &Plan::verbatim(&drawing.paths), &GENERIC, None, w)
}

/// Writes the strokes of `plan` as HP-GL for `device` to `w`; `speed` in cm/s adds `VS`.
pub fn write_plan(
    drawing: &Drawing,
    plan: &Plan,
    device: &Device,
    speed: Option<f64>,
    w: &mut impl Write,
) -> io::Result<()> {
    w.write_all(b"IN;\n")?;
    let mut units: Vec<(i64, i64)> = Vec::new();
    // One buffer per stroke: a single write per stroke even to an unbuffered writer.
    let mut line = Vec::new();
    let mut pen = 0;
    for stroke in &plan.strokes {
        units.clear();
        for p in &stroke.points {
            let q = device.units_of(drawing.page, *p);
            // Steps below half a unit round onto the same spot; repeating it would only
            // make the pen dwell.
            if units.last() != Some(&q) {
                units.push(q);
            }
        }
        // A stroke that rounds to one spot would be a dot the screen rendering lacks.
        if units.len() < 2 {
            continue;
        }
        line.clear();
        if stroke.pen != pen {
            pen = stroke.pen;
            line.extend_from_slice(b"SP");
            fmt::write_int(&mut line, pen as i64)?;
            line.extend_from_slice(b";\n");
            if let Some(v) = speed {
                line.extend_from_slice(b"VS");
                fmt::write_fixed(&mut line, v, 1)?;
                line.extend_from_slice(b";\n");
            }
        }
        line.extend_from_slice(b"PU");
        write_pair(&mut line, units[0])?;
        line.extend_from_slice(b";\n");
        for chunk in units[1..].chunks(MAX_PD_PAIRS) {
            line.extend_from_slice(b"PD");
            for (i, &q) in chunk.iter().enumerate() {
                if i > 0 {
                    line.push(b',');
                }
                write_pair(&mut line, q)?;
            }
            line.extend_from_slice(b";\n");
        }
        w.write_all(&line)?;
    }
    if pen == 0 {
        w.write_all(b"SP1;\n")?;
    }
    w.write_all(b"PU;\nSP0;\n")?;
    w.flush()
}

/// Page millimetres to the nearest plotter unit, halves away from zero.
fn to_units(mm: f64, per_mm: f64) -> i64 {
    debug_assert!(
        mm.is_finite(),
        "non-finite coordinate {mm} reached a writer"
    );
    // Page coordinates are bounded by the page, so the cast never saturates. The
    // formatter's rounding is `round` bit for bit, without its call per coordinate.
    fmt::round_half_away(mm * per_mm) as i64
}

fn write_pair(out: &mut Vec<u8>, (x, y): (i64, i64)) -> io::Result<()> {
    fmt::write_int(out, x)?;
    out.push(b',');
    fmt::write_int(out, y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Family, Page, Path};
    use glam::DVec2;

    fn drawing(height: f64, paths: Vec<Vec<(f64, f64)>>) -> Drawing {
        Drawing {
            expression: "x*z".to_string(),
            x_range: [-1.0, 1.0],
            z_range: [-1.0, 1.0],
            projection: [
                [1.0, 0.0, 0.0, 0.0],
                [0.0, -1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
            ],
            page: Page {
                width: 210.0,
                height,
            },
            pen_width: 0.3,
            paths: paths
                .into_iter()
                .map(|pts| Path {
                    family: Family::X,
                    at: 0.0,
                    kind: crate::horizon::Kind::Visible,
                    points: pts.into_iter().map(|(x, y)| DVec2::new(x, y)).collect(),
                })
                .collect(),
        }
    }

    fn render(d: &Drawing) -> String {
        let mut out = Vec::new();
        write(d, &mut out).unwrap();
        String::from_utf8(out).unwrap()
    }

    #[test]
    fn two_paths_exact() {
        let d = drawing(
            100.0,
            vec![
                vec![(10.0, 20.0), (11.0, 21.0), (12.5, 22.25)],
                vec![(0.0, 100.0), (210.0, 0.0)],
            ],
        );
        assert_eq!(
            render(&d),
            "IN;\nSP1;\n\
             PU400,3200;\nPD440,3160,500,3110;\n\
             PU0,0;\nPD8400,4000;\n\
             PU;\nSP0;\n"
        );
    }

    #[test]
    fn empty_drawing() {
        assert_eq!(render(&drawing(297.0, vec![])), "IN;\nSP1;\nPU;\nSP0;\n");
    }

    #[test]
    fn y_is_flipped() {
        // Top left of the page is the top of the plot: y = height in units.
        let d = drawing(297.0, vec![vec![(0.0, 0.0), (0.0, 297.0), (210.0, 148.5)]]);
        let hpgl = render(&d);
        assert!(hpgl.contains("PU0,11880;\nPD0,0,8400,5940;\n"), "{hpgl}");
    }

    #[test]
    fn rounding_and_duplicates() {
        let d = drawing(
            100.0,
            vec![
                // 0.0125 mm is half a unit: rounds away from zero to 1; 0.01 mm rounds to 0.
                vec![
                    (0.0125, 100.0),
                    (0.01, 99.99),
                    (0.02, 100.0),
                    (0.03, 99.99),
                    (1.0, 99.0),
                ],
                // Collapses to a single unit after rounding: skipped entirely.
                vec![(5.0, 5.0), (5.001, 5.002), (4.999, 4.998)],
                // Duplicates only in the middle; the surrounding points remain.
                vec![
                    (1.0, 1.0),
                    (2.0, 2.0),
                    (2.004, 2.004),
                    (2.0, 2.0),
                    (1.0, 1.0),
                ],
            ],
        );
        assert_eq!(
            render(&d),
            "IN;\nSP1;\n\
             PU1,0;\nPD0,0,1,0,40,40;\n\
             PU40,3960;\nPD80,3920,40,3960;\n\
             PU;\nSP0;\n"
        );
    }

    #[test]
    fn pd_chunked_at_max_pairs() {
        // 1 PU point + 64 + 64 + 2 PD points.
        let n = 1 + 2 * MAX_PD_PAIRS + 2;
        let pts = (0..n).map(|i| (i as f64, 10.0)).collect();
        let hpgl = render(&drawing(10.0, vec![pts]));
        let lines: Vec<&str> = hpgl.lines().collect();
        assert_eq!(lines.len(), 2 + 1 + 3 + 2);
        assert_eq!(lines[2], "PU0,0;");
        let pairs = |l: &str| {
            l.trim_start_matches("PD")
                .trim_end_matches(';')
                .split(',')
                .count()
                / 2
        };
        assert!(lines[3..6]
            .iter()
            .all(|l| l.starts_with("PD") && l.ends_with(';')));
        assert_eq!(pairs(lines[3]), MAX_PD_PAIRS);
        assert_eq!(pairs(lines[4]), MAX_PD_PAIRS);
        assert_eq!(pairs(lines[5]), 2);
        assert!(lines[3].starts_with("PD40,0,80,0,"));
        assert!(lines[5].ends_with(&format!("{},0;", (n - 1) * 40)));
        // Exactly 64 pairs needs one PD only.
        let pts = (0..=MAX_PD_PAIRS).map(|i| (i as f64, 0.0)).collect();
        let hpgl = render(&drawing(10.0, vec![pts]));
        assert_eq!(hpgl.matches("PD").count(), 1);
    }

    #[test]
    fn same_bytes_twice() {
        let d = drawing(
            297.0,
            vec![vec![(1.0 / 3.0, 2.0 / 3.0), (100.0 / 7.0, 200.0 / 9.0)]],
        );
        assert_eq!(render(&d), render(&d));
    }

    #[test]
    #[ignore = "size measurement; run with --ignored"]
    fn size_1000_paths_of_200_points() {
        let hpgl = render(&crate::output::json::tests::big_drawing());
        assert_eq!(hpgl.matches("PU").count(), 1001);
        assert!(hpgl.len() < 1000 * 200 * 11, "{} bytes", hpgl.len());
    }
}
