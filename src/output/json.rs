//! The drawing as JSON: the expression, the sampled domain, the projection and the
//! visible paths, for tools that post-process the geometry.
//!
//! The shape is
//! `{"expression": "...", "domain": {"x": [x0, x1], "z": [z0, z1]},
//! "projection": [[a,b,c,d],[e,f,g,h],[i,j,k,l]],
//! "paths": [{"family": "x", "at": 0.25, "points": [[X,Y],...]}, ...]}`
//! with one line per path. It is written by hand rather than through `serde` so the
//! numbers go through [`fmt`]: world numbers (domain, `at`, projection), which may be
//! as large as 1e300 or as small as 1e-300, in their shortest round-trip form; page
//! points in millimetres with [`JSON_DECIMALS`] decimals.

use std::io::{self, Write};

use super::fmt::{self, JSON_DECIMALS};
use crate::Drawing;

/// Writes `drawing` as one JSON object to `w`, followed by a newline.
pub fn write(drawing: &Drawing, w: &mut impl Write) -> io::Result<()> {
    // One buffer for the header and then for each path line: a single write per path
    // even to an unbuffered writer.
    let mut out = Vec::with_capacity(4096);
    out.extend_from_slice(b"{\"expression\": ");
    let expression = serde_json::to_string(&drawing.expression).map_err(io::Error::other)?;
    out.extend_from_slice(expression.as_bytes());
    out.extend_from_slice(b", \"domain\": {\"x\": ");
    write_world_array(&mut out, &drawing.x_range)?;
    out.extend_from_slice(b", \"z\": ");
    write_world_array(&mut out, &drawing.z_range)?;
    out.extend_from_slice(b"}, \"projection\": [");
    for (i, row) in drawing.projection.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        write_world_array(&mut out, row)?;
    }
    out.extend_from_slice(b"], \"paths\": [");

    for (i, path) in drawing.paths.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        out.extend_from_slice(b"\n{\"family\": \"");
        out.extend_from_slice(path.family.name().as_bytes());
        out.extend_from_slice(b"\", \"at\": ");
        fmt::write_shortest(&mut out, path.at)?;
        // Visible runs carry no kind, so the default output has exactly the documented
        // fields; the underside and hidden runs (when asked for) say what they are.
        match path.kind {
            crate::horizon::Kind::Visible => {}
            crate::horizon::Kind::Underside => out.extend_from_slice(b", \"kind\": \"underside\""),
            crate::horizon::Kind::Hidden => out.extend_from_slice(b", \"kind\": \"hidden\""),
        }
        out.extend_from_slice(b", \"points\": [");
        for (j, p) in path.points.iter().enumerate() {
            if j > 0 {
                out.push(b',');
            }
            out.push(b'[');
            fmt::write_fixed(&mut out, p.x, JSON_DECIMALS)?;
            out.push(b',');
            fmt::write_fixed(&mut out, p.y, JSON_DECIMALS)?;
            out.push(b']');
        }
        out.extend_from_slice(b"]}");
        w.write_all(&out)?;
        out.clear();
    }
    if !drawing.paths.is_empty() {
        out.push(b'\n');
    }
    out.extend_from_slice(b"]}\n");
    w.write_all(&out)?;
    w.flush()
}

fn write_world_array(out: &mut Vec<u8>, values: &[f64]) -> io::Result<()> {
    out.push(b'[');
    for (i, &v) in values.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        fmt::write_shortest(out, v)?;
    }
    out.push(b']');
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::{Family, Page, Path};
    use glam::DVec2;
    use serde_json::Value;

    /// 1000 paths of 200 points with full-precision coordinates on an A3 page: the
    /// worst case for file size, shared by the size measurements of every writer.
    pub(crate) fn big_drawing() -> Drawing {
        // A fixed LCG, so every run measures the same drawing.
        let mut state: u64 = 0x2545_f491_4f6c_dd1d;
        let mut next = move || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let paths = (0..1000)
            .map(|i| Path {
                family: if i % 2 == 0 { Family::X } else { Family::Z },
                at: -3.0 + 6.0 * (i / 2) as f64 / 499.0,
                kind: crate::horizon::Kind::Visible,
                points: (0..200)
                    .map(|_| DVec2::new(next() * 420.0, next() * 297.0))
                    .collect(),
            })
            .collect();
        Drawing {
            expression: "sin(x) * cos(z)".to_string(),
            x_range: [-3.0, 3.0],
            z_range: [-3.0, 3.0],
            projection: [
                [48.5, 0.0, -21.25, 210.0],
                [-7.125, -30.0, -9.5, 170.0],
                [0.3, 0.0, 0.8, 12.0],
            ],
            page: Page {
                width: 420.0,
                height: 297.0,
            },
            pen_width: 0.3,
            paths,
        }
    }

    fn small_drawing() -> Drawing {
        Drawing {
            expression: "sin(x) * \"q\\\" \n é".to_string(),
            x_range: [-1e-300, 1e300],
            z_range: [-0.0, 2.5],
            projection: [
                [1e-12, 0.0, -1.0, 105.0],
                [0.1, -2.0, 1e15, 148.5],
                [1.0 / 3.0, 0.0, 1.0, -0.0],
            ],
            page: Page {
                width: 210.0,
                height: 297.0,
            },
            pen_width: 0.35,
            paths: vec![
                Path {
                    family: Family::X,
                    at: 0.25,
                    kind: crate::horizon::Kind::Visible,
                    points: vec![DVec2::new(10.0, 20.0), DVec2::new(11.1234565, 0.0000004)],
                },
                Path {
                    family: Family::Z,
                    at: -1e-9,
                    kind: crate::horizon::Kind::Visible,
                    points: vec![DVec2::new(0.0, 297.0), DVec2::new(210.0, 1.0 / 3.0)],
                },
            ],
        }
    }

    fn render(d: &Drawing) -> String {
        let mut out = Vec::new();
        write(d, &mut out).unwrap();
        String::from_utf8(out).unwrap()
    }

    fn f(v: &Value) -> f64 {
        v.as_f64().unwrap()
    }

    #[test]
    fn parses_back_with_all_fields() {
        let d = small_drawing();
        let json = render(&d);
        let v: Value = serde_json::from_str(&json).unwrap();
        let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(keys, ["domain", "expression", "paths", "projection"]);

        assert_eq!(v["expression"], d.expression.as_str());

        // Extreme world numbers round-trip exactly.
        assert_eq!(f(&v["domain"]["x"][0]), -1e-300);
        assert_eq!(f(&v["domain"]["x"][1]), 1e300);
        assert_eq!(f(&v["domain"]["z"][0]), 0.0);
        assert_eq!(f(&v["domain"]["z"][1]), 2.5);
        let projection = v["projection"].as_array().unwrap();
        assert_eq!(projection.len(), 3);
        for (row, want) in projection.iter().zip(&d.projection) {
            let row: Vec<f64> = row.as_array().unwrap().iter().map(f).collect();
            assert_eq!(row.as_slice(), want.as_slice());
        }

        let paths = v["paths"].as_array().unwrap();
        assert_eq!(paths.len(), 2);
        assert_eq!(paths[0]["family"], "x");
        assert_eq!(paths[1]["family"], "z");
        assert_eq!(f(&paths[0]["at"]), 0.25);
        assert_eq!(f(&paths[1]["at"]), -1e-9);
        let points: Vec<[f64; 2]> = paths[0]["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| [f(&p[0]), f(&p[1])])
            .collect();
        assert_eq!(points, [[10.0, 20.0], [11.123457, 0.0]]);
        assert_eq!(f(&paths[1]["points"][1][1]), 0.333333);
    }

    #[test]
    fn exact_text() {
        let json = render(&small_drawing());
        let expected = concat!(
            r#"{"expression": "sin(x) * \"q\\\" \n é", "#,
            r#""domain": {"x": [-1e-300,1e300], "z": [0,2.5]}, "#,
            r#""projection": [[1e-12,0,-1,105],[0.1,-2,1e15,148.5],[0.3333333333333333,0,1,0]], "#,
            "\"paths\": [\n",
            r#"{"family": "x", "at": 0.25, "points": [[10,20],[11.123457,0]]},"#,
            "\n",
            r#"{"family": "z", "at": -1e-9, "points": [[0,297],[210,0.333333]]}"#,
            "\n]}\n"
        );
        assert_eq!(json, expected);
    }

    #[test]
    fn no_paths() {
        let mut d = small_drawing();
        d.paths.clear();
        let json = render(&d);
        assert!(json.ends_with("\"paths\": []}\n"));
        let v: Value = serde_json::from_str(&json).unwrap();
        assert_eq!(v["paths"].as_array().unwrap().len(), 0);
    }

    #[test]
    fn same_bytes_twice() {
        let d = small_drawing();
        assert_eq!(render(&d), render(&d));
    }

    #[test]
    #[ignore = "size measurement; run with --ignored"]
    fn size_1000_paths_of_200_points() {
        let json = render(&big_drawing());
        let v: Value = serde_json::from_str(&json).unwrap();
        assert_eq!(v["paths"].as_array().unwrap().len(), 1000);
        assert!(json.len() < 1000 * 200 * 24, "{} bytes", json.len());
    }
}
