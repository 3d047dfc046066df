//! The drawing as HP-GL for pen plotters.
//!
//! Absolute plotter units, 40 per millimetre, origin at the bottom left with Y up (the
//! page is Y down, so Y is flipped against the page height). The output is
//! `IN;` `SP1;`, then per path `PU x,y;` and one or more `PD x,y,x,y,…;`, and finally
//! `PU;` `SP0;`. Every command ends with `;` and a newline, which plotters ignore but
//! line-oriented senders and people reading the file rely on.

use std::io::{self, Write};

use super::fmt;
use crate::Drawing;

/// Plotter units per millimetre: the HP-GL standard step of 0.025 mm.
pub const UNITS_PER_MM: f64 = 40.0;

/// Most coordinate pairs in one `PD` command; longer runs continue in another `PD` with
/// the pen still down. Old plotters have small command buffers and some reject long
/// parameter lists.
pub const MAX_PD_PAIRS: usize = 64;

/// Writes `drawing` as HP-GL to `w`.
pub fn write(drawing: &Drawing, w: &mut impl Write) -> io::Result<()> {
    w.write_all(b"IN;\nSP1;\n")?;
    let height = drawing.page.height;
    let mut units: Vec<(i64, i64)> = Vec::new();
    // One buffer per path: a single write per path even to an unbuffered writer.
    let mut line = Vec::new();
    for path in &drawing.paths {
        units.clear();
        for p in &path.points {
            let q = (to_units(p.x), to_units(height - p.y));
            // Steps below half a unit round onto the same spot; repeating it would only
            // make the pen dwell.
            if units.last() != Some(&q) {
                units.push(q);
            }
        }
        // A run that rounds to one spot would be a dot the screen rendering lacks.
        if units.len() < 2 {
            continue;
        }
        line.clear();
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
    w.write_all(b"PU;\nSP0;\n")?;
    w.flush()
}

/// Page millimetres to the nearest plotter unit, halves away from zero.
fn to_units(mm: f64) -> i64 {
    debug_assert!(
        mm.is_finite(),
        "non-finite coordinate {mm} reached a writer"
    );
    // Page coordinates are bounded by the page, so the cast never saturates.
    (mm * UNITS_PER_MM).round() as i64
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
