//! The drawing as SVG: a millimetre page, one layer per pen, one `<path>` per stroke.
//!
//! The document (the root and one group per pen) comes from the `svg` crate; each
//! `<path>` element is formatted here, from the `f64` page coordinates through [`fmt`],
//! and handed to the crate as a [`Blob`] that it prints as it is. The crate's own path
//! data is `f32`, which would lose precision on large pages and print numbers in its own
//! way, and its `Path` elements would copy, sort and escape every path's data once more:
//! numbers need no escaping.
//!
//! Each pen is a group `<g inkscape:groupmode="layer" inkscape:label="N">`, the form
//! vpype and the AxiDraw tools read as layer N. The stroke style sits once on each layer
//! instead of on every path, and the path data uses the compact form
//! `M10,20L11,21 12,22`; nothing else is written.

use std::io::{self, Write};

use svg::node::element::Group;
use svg::node::Blob;
use svg::Document;

use super::fmt::{self, SVG_DECIMALS};
use crate::strokes::Plan;
use crate::Drawing;

/// Preview colours by pen: the plotter uses whatever pen is loaded.
const COLOURS: [&str; 4] = ["black", "#1f5fbf", "#9a9a9a", "#bf3f1f"];

/// Writes `drawing`'s paths as they are, one layer.
pub fn write(drawing: &Drawing, w: &mut impl Write) -> io::Result<()> {
    write_plan(drawing, &Plan::verbatim(&drawing.paths), w)
}

/// Writes the strokes of `plan` as a standalone SVG document to `w`.
pub fn write_plan(drawing: &Drawing, plan: &Plan, w: &mut impl Write) -> io::Result<()> {
    let width = fmt::fixed(drawing.page.width, SVG_DECIMALS);
    let height = fmt::fixed(drawing.page.height, SVG_DECIMALS);
    let mut document = Document::new()
        .set("xmlns", "http://www.w3.org/2000/svg")
        .set(
            "xmlns:inkscape",
            "http://www.inkscape.org/namespaces/inkscape",
        )
        .set("width", format!("{width}mm"))
        .set("height", format!("{height}mm"))
        .set("viewBox", format!("0 0 {width} {height}"));
    // The path elements of every stroke, formatted in parallel (each on its own, so the
    // bytes are the same with any threads). A lone moveto draws nothing, so a run with
    // fewer than two points would only add bytes.
    let mut elements: Vec<Option<String>> = {
        use rayon::prelude::*;
        plan.strokes
            .par_iter()
            .map(|s| (s.points.len() >= 2).then(|| path_element(&s.points)))
            .collect()
    };
    let pens = plan.pens();
    let pens = if pens.is_empty() { vec![1] } else { pens };
    for pen in pens {
        let mut group = Group::new()
            .set("inkscape:groupmode", "layer")
            .set("inkscape:label", pen.to_string())
            .set("id", format!("layer{pen}"))
            .set("fill", "none")
            .set("stroke", COLOURS[(pen as usize - 1) % COLOURS.len()])
            .set("stroke-width", fmt::fixed(drawing.pen_width, SVG_DECIMALS))
            .set("stroke-linecap", "round")
            .set("stroke-linejoin", "round");
        for (stroke, element) in plan.strokes.iter().zip(elements.iter_mut()) {
            if stroke.pen != pen {
                continue;
            }
            if let Some(element) = element.take() {
                // Moved, not copied: the crate prints a blob's text as it is.
                group = group.add(Blob::new(element));
            }
        }
        document = document.add(group);
    }
    // Printed straight into the writer, not into a string first: the file is held once.
    write!(w, "{document}")?;
    w.write_all(b"\n")?;
    w.flush()
}

/// `<path d="M x,y L x,y x,y …"/>` without optional whitespace: after `L` further pairs
/// are implicit linetos, so each needs only a separating space.
fn path_element(points: &[glam::DVec2]) -> String {
    // About 16 bytes a point for typical page coordinates; one allocation per path.
    let mut d = Vec::with_capacity(points.len() * 16 + 16);
    d.extend_from_slice(b"<path d=\"");
    for (i, p) in points.iter().enumerate() {
        d.push(match i {
            0 => b'M',
            1 => b'L',
            _ => b' ',
        });
        push_number(&mut d, p.x);
        d.push(b',');
        push_number(&mut d, p.y);
    }
    d.extend_from_slice(b"\"/>");
    String::from_utf8(d).expect("numbers and ASCII only")
}

/// Appends a page coordinate to `d`.
fn push_number(d: &mut Vec<u8>, v: f64) {
    fmt::write_fixed(d, v, SVG_DECIMALS).expect("writing to a Vec cannot fail");
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Family, Page};
    use glam::DVec2;

    fn drawing(paths: Vec<Vec<(f64, f64)>>) -> Drawing {
        Drawing {
            expression: "sin(x) * cos(z) & <x>".to_string(),
            x_range: [-3.0, 3.0],
            z_range: [-2.0, 2.0],
            projection: [
                [1.0, 0.0, 0.0, 105.0],
                [0.0, -1.0, 0.5, 148.5],
                [0.0, 0.0, 1.0, 0.0],
            ],
            page: Page {
                width: 210.0,
                height: 297.0,
            },
            pen_width: 0.35,
            paths: paths
                .into_iter()
                .enumerate()
                .map(|(i, pts)| crate::Path {
                    family: if i % 2 == 0 { Family::X } else { Family::Z },
                    at: i as f64 * 0.25,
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

    /// The `d` attribute of every `<path`, in order.
    fn path_data_of(svg: &str) -> Vec<&str> {
        svg.split("<path")
            .skip(1)
            .map(|rest| {
                let start = rest.find("d=\"").unwrap() + 3;
                let len = rest[start..].find('"').unwrap();
                &rest[start..start + len]
            })
            .collect()
    }

    #[test]
    fn document_and_paths() {
        let d = drawing(vec![
            vec![(10.0, 20.0), (11.0, 21.0), (12.0, 22.0)],
            vec![(0.12345, 296.9996), (209.99951, 0.0004)],
            vec![(5.0, 5.0)],
        ]);
        let svg = render(&d);
        assert!(svg.starts_with("<svg "));
        assert!(svg.ends_with("</svg>\n"));
        assert!(svg.contains(r#"xmlns="http://www.w3.org/2000/svg""#));
        assert!(svg.contains(r#"width="210mm""#));
        assert!(svg.contains(r#"height="297mm""#));
        assert!(svg.contains(r#"viewBox="0 0 210 297""#));
        assert_eq!(svg.matches("<g ").count(), 1);
        for style in [
            r#"fill="none""#,
            r#"stroke="black""#,
            r#"stroke-width="0.35""#,
            r#"stroke-linecap="round""#,
            r#"stroke-linejoin="round""#,
        ] {
            assert_eq!(svg.matches(style).count(), 1, "{style}");
        }
        // The single-point run is skipped.
        assert_eq!(svg.matches("<path").count(), 2);
        assert_eq!(
            path_data_of(&svg),
            ["M10,20L11,21 12,22", "M0.123,297L210,0"]
        );
    }

    #[test]
    fn fractional_page() {
        let mut d = drawing(vec![]);
        d.page = Page {
            width: 215.9,
            height: 279.4,
        };
        d.pen_width = 0.5;
        let svg = render(&d);
        assert!(svg.contains(r#"width="215.9mm""#));
        assert!(svg.contains(r#"height="279.4mm""#));
        assert!(svg.contains(r#"viewBox="0 0 215.9 279.4""#));
        assert!(svg.contains(r#"stroke-width="0.5""#));
        assert_eq!(svg.matches("<path").count(), 0);
    }

    #[test]
    fn numbers_are_clean() {
        let paths = (0..50)
            .map(|i| {
                (0..40)
                    .map(|j| {
                        let t = (i * 40 + j) as f64;
                        ((t * 0.618_033_988_7) % 210.0, (t * 1.324_717_957_2) % 297.0)
                    })
                    .collect()
            })
            .collect();
        let svg = render(&drawing(paths));
        assert!(!svg.contains("NaN"));
        assert!(!svg.contains("inf"));
        assert!(!svg.contains("-0"));
        let data = path_data_of(&svg);
        assert_eq!(data.len(), 50);
        for d in data {
            for number in d.split(['M', 'L', ' ', ',']).filter(|s| !s.is_empty()) {
                let value: f64 = number.parse().unwrap();
                assert!(value.is_finite());
                if let Some((_, frac)) = number.split_once('.') {
                    assert!(frac.len() <= 3, "{number}");
                    assert!(!frac.ends_with('0'), "{number}");
                }
            }
        }
    }

    #[test]
    fn exact_document_with_layers() {
        // The layout every earlier output has: attributes in name order, one element a
        // line, and a layer whose strokes are all too short to draw closed as an empty
        // element. Pinned here so that a change of the `svg` crate cannot move it.
        let d = drawing(vec![]);
        let stroke = |pen, pts: &[(f64, f64)]| crate::strokes::Stroke {
            pen,
            points: pts.iter().map(|&(x, y)| DVec2::new(x, y)).collect(),
        };
        let plan = Plan {
            strokes: vec![
                stroke(1, &[(1.0, 2.0), (3.0, 4.5)]),
                stroke(1, &[(5.0, 6.0), (7.0, 8.0), (9.25, 10.0)]),
                stroke(2, &[(1.0, 1.0)]),
                stroke(3, &[(0.0005, -0.0004), (210.0, 297.0)]),
            ],
            ..Plan::default()
        };
        let mut out = Vec::new();
        write_plan(&d, &plan, &mut out).unwrap();
        let layer = |pen: u32, colour: &str| {
            format!(
                "<g fill=\"none\" id=\"layer{pen}\" inkscape:groupmode=\"layer\" \
                 inkscape:label=\"{pen}\" stroke=\"{colour}\" stroke-linecap=\"round\" \
                 stroke-linejoin=\"round\" stroke-width=\"0.35\""
            )
        };
        let expected = format!(
            "<svg height=\"297mm\" viewBox=\"0 0 210 297\" width=\"210mm\" \
             xmlns=\"http://www.w3.org/2000/svg\" \
             xmlns:inkscape=\"http://www.inkscape.org/namespaces/inkscape\">\n\
             {}>\n<path d=\"M1,2L3,4.5\"/>\n<path d=\"M5,6L7,8 9.25,10\"/>\n</g>\n\
             {}/>\n\
             {}>\n<path d=\"M0.001,0L210,297\"/>\n</g>\n</svg>\n",
            layer(1, "black"),
            layer(2, "#1f5fbf"),
            layer(3, "#9a9a9a"),
        );
        assert_eq!(String::from_utf8(out).unwrap(), expected);
    }

    #[test]
    fn same_bytes_twice() {
        let d = drawing(vec![
            vec![(1.0 / 3.0, 2.0 / 3.0), (100.0 / 7.0, 200.0 / 9.0)],
            vec![(50.5, 60.25), (70.125, 80.0625), (1.0, 1.0)],
        ]);
        assert_eq!(render(&d), render(&d));
    }

    #[test]
    #[ignore = "size measurement; run with --ignored"]
    fn size_1000_paths_of_200_points() {
        let svg = render(&crate::output::json::tests::big_drawing());
        assert_eq!(svg.matches("<path").count(), 1000);
        // About 16 bytes a point at three decimals on an A3 page.
        assert!(svg.len() < 1000 * 200 * 17, "{} bytes", svg.len());
    }
}
