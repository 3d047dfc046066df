//! A corpus of stiff, extreme and degenerate inputs, run through the real binary.
//!
//! Every case is one command line and one expectation:
//!
//! * **Ok**: the run succeeds in SVG, HPGL and JSON. Each output must have exit code 0,
//!   only finite numbers, no `NaN`/`inf` text, every point on the page ([0, W] × [0, H] in
//!   millimetres for SVG and JSON, 0..=W·40 × 0..=H·40 plotter units for HPGL), no path
//!   shorter than 0.01 mm, and the same bytes on a second run. Standard error must be
//!   empty, or hold exactly the pole rule's `note:` where the case says f has a pole.
//!   JSON is checked further through its projection: every drawn point maps back to a
//!   world point inside the domain, plus whatever the case adds (clip levels, the peak,
//!   edge-on families, lines drawn once, fidelity to f).
//! * **Err**: exit code 2, standard error starts with `error:`, contains the key phrase of
//!   the documented message, and holds no panic; nothing on standard output.
//! * **Ok or Err**: input so extreme that refusing it is as right as drawing it; whichever
//!   happens must be clean.
//!
//! Failures are collected over the whole table and printed as one table (case, format,
//! what failed) rather than stopping at the first. A second table, [`absurd_settings`],
//! runs settings whose cost could explode under a memory and time limit; and
//! [`output_file_is_atomic`] checks the output file is replaced whole or not at all.
//!
//! [`corpus_agrees_with_the_reference`] holds the library's hidden-line removal of every
//! successful case that it can rebuild as a [`Scene`] against the brute-force reference
//! of tests/common (the rule of tests/reference.rs), where f is finite at every sample,
//! and checks that the binary's JSON is exactly what the library draws.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use horizon::expr::Expression;
use horizon::grid::Refine;
use horizon::scene::{prepare, remove_hidden_with, Items, Scene, DEFAULT_SAMPLING_MM};
use horizon::view::View;
use horizon::{Drawing, Lines, Occlusion, Path as DrawnPath};
use serde_json::Value;

mod common;

const BIN: &str = env!("CARGO_BIN_EXE_horizon");

/// Paths shorter than this are never written (`horizon::DEFAULT_TOLERANCE_MM`).
const MIN_PATH_MM: f64 = 0.01;
/// SVG rounds coordinates to 0.001 mm: a path may look this much shorter than it is.
const SVG_ROUNDING_MM: f64 = 0.002;
/// The default sampling tolerance (`--tolerance`), page millimetres.
const SAMPLING_MM: f64 = 0.05;
/// HP-GL plotter units per millimetre.
const UNITS_PER_MM: f64 = 40.0;

// ---------------------------------------------------------------------------------------
// The table
// ---------------------------------------------------------------------------------------

/// What a case must do.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Expect {
    /// Succeed with nothing on standard error.
    Ok,
    /// Succeed, with the pole rule's note on standard error.
    OkNote,
    /// Exit 2 with `error:` and this phrase.
    Err(&'static str),
    /// Either succeed cleanly or exit 2 with `error:`.
    OkOrErr,
}

/// A check on the JSON drawing of a successful run; returns what is wrong.
type Check = fn(&Ctx) -> Vec<String>;

struct Case {
    name: &'static str,
    args: Vec<String>,
    expect: Expect,
    checks: Vec<Check>,
    /// f itself, for the fidelity check (smooth functions only).
    f: Option<fn(f64, f64) -> f64>,
}

fn case(name: &'static str, args: &[&str], expect: Expect) -> Case {
    Case {
        name,
        args: args.iter().map(|s| s.to_string()).collect(),
        expect,
        checks: Vec::new(),
        f: None,
    }
}

fn ok(name: &'static str, args: &[&str]) -> Case {
    case(name, args, Expect::Ok)
}

fn ok_note(name: &'static str, args: &[&str]) -> Case {
    case(name, args, Expect::OkNote)
}

fn err(name: &'static str, args: &[&str], phrase: &'static str) -> Case {
    case(name, args, Expect::Err(phrase))
}

impl Case {
    fn check(mut self, c: Check) -> Case {
        self.checks.push(c);
        self
    }
    /// Checks every drawn segment against f (see [`check_fidelity`]).
    fn follows(mut self, f: fn(f64, f64) -> f64) -> Case {
        self.f = Some(f);
        self.checks.push(check_fidelity);
        self
    }
}

fn corpus() -> Vec<Case> {
    let long_sum = format!("{}x", "x+".repeat(4999)); // 9999 characters
    let too_long = format!("{}x", "x+".repeat(5000)); // 10001 characters
    let deep_power = format!("{}x", "x^".repeat(1000));
    let deep_parens = format!("{}x{}", "(".repeat(3000), ")".repeat(3000));
    let missing = std::env::temp_dir()
        .join(format!("horizon-corpus-missing-{}", std::process::id()))
        .join("no")
        .join("out.svg");
    let missing = missing.to_string_lossy().into_owned();
    let tmp = std::env::temp_dir().to_string_lossy().into_owned();

    let mut cases = vec![
        // --- undefined regions and poles ---
        ok(
            "hemisphere",
            &[
                "sqrt(1-x^2-z^2)",
                "--x-range",
                "-1.2:1.2",
                "--z-range",
                "-1.2:1.2",
            ],
        )
        .check(check_hemisphere),
        ok_note("ln(x)*z", &["ln(x)*z"])
            .check(check_x_positive)
            .check(check_cut_at_note),
        ok_note("1/x", &["1/x"]).check(check_cut_at_note),
        ok_note("pole 1/(x^2+z^2)", &["1/(x^2+z^2)"]).check(check_cut_at_note),
        ok(
            "pole with --y-range 0:5",
            &["1/(x^2+z^2)", "--y-range", "0:5"],
        )
        .check(check_clipped_at_5),
        ok_note("tan(x)", &["tan(x)"]).check(check_cut_at_note),
        // --- smooth peaks: never cut ---
        ok("bump exp(-(x^2+z^2))", &["exp(-(x^2+z^2))"])
            .check(check_peak_whole)
            .follows(|x, z| (-(x * x + z * z)).exp()),
        ok("wave sin(x)*cos(z)", &["sin(x)*cos(z)"])
            .check(check_peak_whole)
            .follows(|x, z| x.sin() * z.cos()),
        ok("narrow peak exp(-100(x^2+z^2))", &["exp(-100*(x^2+z^2))"]).check(check_peak_whole),
        // --- extreme magnitudes ---
        ok(
            "ranges 1e-12 wide",
            &[
                "x*z",
                "--x-range",
                "1e-12:2e-12",
                "--z-range",
                "1e-12:2e-12",
            ],
        )
        .check(check_fills_page)
        .check(|c| c.y_extent_is(1e-24, 4e-24)),
        ok(
            "ranges -1e15:1e15",
            &["x*z", "--x-range", "-1e15:1e15", "--z-range", "-1e15:1e15"],
        )
        .check(check_fills_page)
        .check(|c| c.y_extent_is(-1e30, 1e30)),
        ok(
            "ranges at +-f64::MAX",
            &[
                "x+z",
                "--x-range",
                "-1.7976931348623157e308:1.7976931348623157e308",
                "--z-range",
                "-1e308:1e308",
            ],
        )
        .check(check_fills_page),
        ok("1e300*x*z", &["1e300*x*z"])
            .check(check_fills_page)
            .check(|c| c.y_extent_is(-9e300, 9e300)),
        ok("1e-300*x*z", &["1e-300*x*z"])
            .check(check_fills_page)
            .check(|c| c.y_extent_is(-9e-300, 9e-300)),
        ok("constant 1e308", &["1e308"])
            .check(check_flat)
            .check(check_every_line_once),
        ok("1.7e308*sin(x)*cos(z)", &["1.7e308*sin(x)*cos(z)"]).check(check_fills_page),
        ok("overflow to inf is a hole: 1e308*x*z", &["1e308*x*z"]),
        // Values and ranges below the normal doubles: the projection's entries would
        // exceed f64; refusing is as good as drawing, silently wrong numbers are not.
        case(
            "subnormal values 1e-320*x*z",
            &["1e-320*x*z"],
            Expect::OkOrErr,
        ),
        case(
            "subnormal range 1e-310:2e-310",
            &["x", "--x-range", "1e-310:2e-310"],
            Expect::OkOrErr,
        ),
        // --- stiff functions ---
        ok("tanh(50*x)", &["tanh(50*x)"])
            .check(|c| c.y_extent_is(-1.0, 1.0))
            .follows(|x, _| (50.0 * x).tanh()),
        ok("sin(1/x)", &["sin(1/x)"]).check(|c| c.y_extent_is(-1.0, 1.0)),
        ok("walls floor(4*x)", &["floor(4*x)"]).check(|c| c.y_extent_is(-12.0, 12.0)),
        ok("kinks abs(x)+abs(z)", &["abs(x)+abs(z)"])
            .check(|c| c.y_extent_is(0.0, 6.0))
            .follows(|x, z| x.abs() + z.abs()),
        ok("exp(20*x)", &["exp(20*x)"])
            .check(|c| c.y_extent_is((-60f64).exp(), 60f64.exp()))
            .follows(|x, _| (20.0 * x).exp()),
        // --- views ---
        ok("azimuth 0", &["sin(x)*cos(z)", "--view", "0,30"]).check(check_vertical_z),
        ok("azimuth 90", &["sin(x)*cos(z)", "--view", "90,30"]).check(check_vertical_x),
        ok("azimuth 180", &["sin(x)*cos(z)", "--view", "180,30"]).check(check_vertical_z),
        ok("azimuth 270", &["sin(x)*cos(z)", "--view", "270,30"]).check(check_vertical_x),
        ok(
            "azimuth -100, below",
            &["sin(x)*cos(z)", "--view", "-100,-30"],
        ),
        ok("elevation 0", &["sin(x)*cos(z)", "--view", "30,0"]),
        ok("elevation 90", &["sin(x)*cos(z)", "--view", "30,90"]).check(check_every_line_once),
        ok("elevation -90", &["sin(x)*cos(z)", "--view", "30,-90"]).check(check_every_line_once),
        ok("edge-on both ways 0,0", &["sin(x)*cos(z)", "--view", "0,0"]).check(check_vertical_z),
        ok("flat at elevation 0: ties once", &["1", "--view", "0,0"]).check(check_tie_once),
        // --- grids ---
        ok("grid 2x2", &["sin(x)*cos(z)", "--grid", "2x2"]).follows(|x, z| x.sin() * z.cos()),
        ok("grid 2x1000", &["sin(x)*cos(z)", "--grid", "2x1000"]).follows(|x, z| x.sin() * z.cos()),
        ok("grid 1000x2", &["sin(x)*cos(z)", "--grid", "1000x2"]).follows(|x, z| x.sin() * z.cos()),
        err("grid 1x5", &["x", "--grid", "1x5"], "at least 2"),
        err(
            "grid 1000000x1000000",
            &["x", "--grid", "1000000x1000000"],
            "memory",
        ),
        err("grid ten", &["x", "--grid", "ten"], "whole number"),
        // --- lines, occlusion, sampling ---
        ok("lines x", &["sin(x)*cos(z)", "--lines", "x"]).check(|c| c.only_family("x")),
        ok("lines z", &["sin(x)*cos(z)", "--lines", "z"]).check(|c| c.only_family("z")),
        ok("lines both", &["sin(x)*cos(z)", "--lines", "both"]),
        ok(
            "occlusion lines",
            &["sin(x)*cos(z)", "--occlusion", "lines"],
        ),
        ok(
            "occlusion lines, x only",
            &["sin(x)*cos(z)", "--occlusion", "lines", "--lines", "x"],
        ),
        ok("samples 50", &["sin(x)*cos(z)", "--samples", "50"]),
        ok(
            "samples 50 on a pole",
            &["1/(x^2+z^2)", "--samples", "50", "--y-range", "0:5"],
        )
        .check(check_clipped_at_5),
        // --- expressions ---
        ok("leading y =", &["y = x*z", "--grid", "10"]),
        ok(
            "leading minus",
            &["-x^2+z", "--view", "-40,-20", "--lines", "x"],
        ),
        ok("9999 characters", &[&long_sum, "--grid", "10"]),
        ok("3000 nested parentheses", &[&deep_parens, "--grid", "10"]),
        err(
            "10001 characters",
            &[&too_long],
            "longer than 10000 characters",
        ),
        err("1000 nested powers", &[&deep_power], "nested too deeply"),
        err("unknown variable", &["x+y"], "unknown variable `y`"),
        err("unknown function", &["foo(x)"], "unknown function `foo`"),
        err("empty expression", &[""], "empty"),
        err("unclosed parenthesis", &["sin(x"], "closing parenthesis"),
        err("undefined everywhere", &["sqrt(-1-x^2-z^2)"], "undefined"),
        err(
            "nothing in --y-range",
            &["x", "--y-range", "10:20"],
            "no sample lies",
        ),
        // --- bad settings ---
        err("reversed range", &["x", "--x-range", "3:-3"], "reversed"),
        err("zero-width range", &["x", "--z-range", "1:1"], "zero width"),
        err(
            "NaN range",
            &["x", "--x-range", "NaN:1"],
            "not a finite number",
        ),
        err(
            "infinite range",
            &["x", "--x-range", "-inf:1"],
            "not a finite number",
        ),
        err(
            "non-numeric range",
            &["x", "--z-range", "a:1"],
            "not a number",
        ),
        err("range without colon", &["x", "--x-range", "3"], "MIN:MAX"),
        err("reversed --y-range", &["x", "--y-range", "1:0"], "reversed"),
        err("elevation 91", &["x", "--view", "0,91"], "elevation"),
        err(
            "NaN view",
            &["x", "--view", "nan,30"],
            "not a finite number",
        ),
        err("unknown format", &["x", "-f", "pdf"], "invalid value 'pdf'"),
        err("unknown page", &["x", "--page", "B5"], "is no page"),
        err("page without area", &["x", "--page", "0x50"], "no area"),
        err(
            "margin fills the page",
            &["x", "--margin", "200"],
            "leaves no room",
        ),
        err("samples 1", &["x", "--samples", "1"], "at least 2"),
        err("tolerance 0", &["x", "--tolerance", "0"], "positive"),
        err("pen width 0", &["x", "--pen-width", "0"], "positive"),
        err("negative height", &["x", "--height", "-1"], "non-negative"),
        err(
            "output in a missing folder",
            &["x", "-o", &missing],
            "cannot write",
        ),
        err("output is a folder", &["x", "-o", &tmp], "is a directory"),
    ];
    // The slow cases first, so that they do not finish last on one thread.
    cases.sort_by_key(|c| {
        !c.args
            .iter()
            .any(|a| a.contains("1000") || a.contains("tanh") || a.contains("1/x"))
    });
    cases
}

// ---------------------------------------------------------------------------------------
// Running
// ---------------------------------------------------------------------------------------

#[derive(Clone, Copy, Debug, PartialEq)]
enum Fmt {
    Svg,
    Hpgl,
    Json,
}

impl Fmt {
    fn name(self) -> &'static str {
        match self {
            Fmt::Svg => "svg",
            Fmt::Hpgl => "hpgl",
            Fmt::Json => "json",
        }
    }
}

struct Failure {
    case: String,
    format: &'static str,
    what: String,
}

fn run(args: &[String]) -> Output {
    Command::new(BIN)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("cannot start the horizon binary")
}

fn shown(args: &[String]) -> String {
    let parts: Vec<String> = args
        .iter()
        .map(|a| {
            let a = if a.len() > 40 {
                format!("{}…({} chars)", &a[..20], a.len())
            } else {
                a.clone()
            };
            format!("'{a}'")
        })
        .collect();
    format!("horizon {}", parts.join(" "))
}

/// The page the case's arguments ask for, millimetres.
fn page_of(args: &[String]) -> (f64, f64) {
    let mut page = (210.0, 297.0);
    if let Some(i) = args.iter().position(|a| a == "--page") {
        let v = args[i + 1].to_ascii_lowercase();
        page = match v.as_str() {
            "a5" => (148.0, 210.0),
            "a4" => (210.0, 297.0),
            "a3" => (297.0, 420.0),
            "letter" => (215.9, 279.4),
            other => {
                let (w, h) = other.split_once('x').expect("page WxH");
                (w.parse().unwrap(), h.parse().unwrap())
            }
        };
    }
    if args.iter().any(|a| a == "--landscape") {
        page = (page.1, page.0);
    }
    page
}

/// Grid (nx, nz) the case's arguments ask for.
fn grid_of(args: &[String]) -> (usize, usize) {
    match args.iter().position(|a| a == "--grid") {
        None => (40, 40),
        Some(i) => {
            let v = &args[i + 1];
            match v.split_once('x') {
                Some((a, b)) => (a.parse().unwrap(), b.parse().unwrap()),
                None => {
                    let n = v.parse().unwrap();
                    (n, n)
                }
            }
        }
    }
}

fn run_case(c: &Case, failures: &Mutex<Vec<Failure>>) {
    let fail = |format: &'static str, what: String| {
        failures.lock().unwrap().push(Failure {
            case: c.name.to_string(),
            format,
            what,
        })
    };
    match c.expect {
        Expect::Err(phrase) => {
            let out = run(&c.args);
            for what in err_problems(&out, Some(phrase)) {
                fail("-", what);
            }
        }
        Expect::Ok | Expect::OkNote | Expect::OkOrErr => {
            for format in [Fmt::Svg, Fmt::Hpgl, Fmt::Json] {
                let mut args = c.args.clone();
                args.extend(["-f".to_string(), format.name().to_string()]);
                let first = run(&args);
                if c.expect == Expect::OkOrErr && first.status.code() == Some(2) {
                    for what in err_problems(&first, None) {
                        fail(format.name(), what);
                    }
                    continue;
                }
                let problems = ok_problems(c, format, &args, &first);
                let fatal = first.status.code() != Some(0);
                for what in problems {
                    fail(format.name(), what);
                }
                if fatal {
                    continue;
                }
                let second = run(&args);
                if second.stdout != first.stdout {
                    fail(
                        format.name(),
                        format!(
                            "a second run gave different bytes ({} vs {})",
                            first.stdout.len(),
                            second.stdout.len()
                        ),
                    );
                }
            }
        }
    }
}

/// What is wrong with a run that should have failed as bad input.
fn err_problems(out: &Output, phrase: Option<&str>) -> Vec<String> {
    let mut p = Vec::new();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let first = stderr.lines().next().unwrap_or("").to_string();
    if out.status.code() != Some(2) {
        p.push(format!(
            "{}, expected exit code 2; stderr: {first}",
            out.status
        ));
    }
    if !stderr.starts_with("error:") {
        p.push(format!("stderr does not start with `error:`: {first}"));
    }
    if let Some(phrase) = phrase {
        if !stderr.contains(phrase) {
            p.push(format!("stderr lacks `{phrase}`: {first}"));
        }
    }
    if stderr.contains("panicked") {
        p.push(format!("panicked: {first}"));
    }
    if !out.stdout.is_empty() {
        p.push(format!("{} bytes on stdout", out.stdout.len()));
    }
    p
}

/// What is wrong with a run that should have succeeded.
fn ok_problems(c: &Case, format: Fmt, args: &[String], out: &Output) -> Vec<String> {
    let mut p = Vec::new();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let first = stderr.lines().next().unwrap_or("").to_string();
    if stderr.contains("panicked") {
        p.push(format!(
            "panicked: {}",
            stderr.lines().nth(1).unwrap_or(&first)
        ));
    }
    if out.status.code() != Some(0) {
        p.push(format!("{}; stderr: {first}", out.status));
        return p;
    }
    match c.expect {
        Expect::OkNote => {
            let lines: Vec<&str> = stderr.lines().collect();
            let good = lines.len() == 1
                && lines[0].starts_with("note: ")
                && lines[0].contains("y is cut ")
                && lines[0].contains("--y-range");
            if !good {
                p.push(format!(
                    "stderr should be one `note:` naming the cut and --y-range, got {stderr:?}"
                ));
            }
        }
        _ => {
            if !stderr.is_empty() {
                p.push(format!("stderr should be empty, got {first:?}"));
            }
        }
    }
    let text = match String::from_utf8(out.stdout.clone()) {
        Ok(t) => t,
        Err(_) => {
            p.push("output is not UTF-8".into());
            return p;
        }
    };
    let page = page_of(args);
    match format {
        Fmt::Svg => p.extend(svg_problems(&text, page)),
        Fmt::Hpgl => p.extend(hpgl_problems(&text, page)),
        Fmt::Json => match Drawn::parse(&text, page) {
            Err(e) => p.push(e),
            Ok(d) => {
                p.extend(d.problems(&text));
                let ctx = Ctx {
                    case: c,
                    args,
                    stderr: &stderr,
                    text: &text,
                    d: &d,
                };
                p.extend(ctx.domain_problems());
                for check in &c.checks {
                    p.extend(check(&ctx));
                }
            }
        },
    }
    p
}

/// Text that must never appear in an output (outside the echoed expression).
fn non_finite_text(text: &str) -> Option<&'static str> {
    let lower = text.to_ascii_lowercase();
    ["nan", "inf"].into_iter().find(|w| lower.contains(w))
}

/// A number for a message: plain when moderate, else with an exponent.
fn num(v: f64) -> String {
    if v == 0.0 || (1e-6..1e15).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

fn polyline_length(pts: &[(f64, f64)]) -> f64 {
    pts.windows(2)
        .map(|w| ((w[1].0 - w[0].0).powi(2) + (w[1].1 - w[0].1).powi(2)).sqrt())
        .sum()
}

fn on_page((x, y): (f64, f64), (w, h): (f64, f64)) -> bool {
    x.is_finite() && y.is_finite() && (0.0..=w).contains(&x) && (0.0..=h).contains(&y)
}

// ---------------------------------------------------------------------------------------
// Format checks
// ---------------------------------------------------------------------------------------

fn svg_problems(svg: &str, page: (f64, f64)) -> Vec<String> {
    let mut p = Vec::new();
    if let Some(w) = non_finite_text(svg) {
        p.push(format!("`{w}` in the SVG text"));
    }
    if !svg.starts_with("<svg") || !svg.ends_with("</svg>\n") {
        p.push("not one <svg> document".into());
    }
    let root = &svg[..svg.find('>').unwrap_or(0)];
    let want_w = format!(" width=\"{}mm\"", fmt_mm(page.0));
    let want_h = format!(" height=\"{}mm\"", fmt_mm(page.1));
    if !root.contains(&want_w) || !root.contains(&want_h) {
        p.push(format!("root element {root:?} lacks {want_w} {want_h}"));
    }
    let mut outside = 0;
    let mut bad_numbers = 0;
    let mut short = 0;
    let mut paths = 0;
    for rest in svg.split("<path").skip(1) {
        paths += 1;
        let Some(start) = rest.find(" d=\"").map(|i| i + 4) else {
            p.push("<path> without d".into());
            continue;
        };
        let d = &rest[start..start + rest[start..].find('"').unwrap_or(0)];
        let nums: Vec<Option<f64>> = d
            .split(['M', 'L', ' ', ','])
            .filter(|s| !s.is_empty())
            .map(|s| s.parse::<f64>().ok().filter(|v| v.is_finite()))
            .collect();
        if nums.iter().any(|n| n.is_none()) || nums.len() % 2 == 1 || !d.starts_with('M') {
            bad_numbers += 1;
            continue;
        }
        let pts: Vec<(f64, f64)> = nums
            .chunks(2)
            .map(|c| (c[0].unwrap(), c[1].unwrap()))
            .collect();
        outside += pts.iter().filter(|q| !on_page(**q, page)).count();
        if pts.len() < 2 || polyline_length(&pts) < MIN_PATH_MM - SVG_ROUNDING_MM {
            short += 1;
        }
    }
    if bad_numbers > 0 {
        p.push(format!(
            "{bad_numbers} paths with malformed or non-finite path data"
        ));
    }
    if outside > 0 {
        p.push(format!("{outside} SVG points off the page"));
    }
    if short > 0 {
        p.push(format!("{short} of {paths} SVG paths shorter than 0.01 mm"));
    }
    p
}

/// A page size as the writers print it (0.001 mm, trailing zeros trimmed).
fn fmt_mm(v: f64) -> String {
    let s = format!("{v:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

fn hpgl_problems(text: &str, (w, h): (f64, f64)) -> Vec<String> {
    let mut p = Vec::new();
    if let Some(word) = non_finite_text(text) {
        p.push(format!("`{word}` in the HPGL text"));
    }
    let (xmax, ymax) = (
        (w * UNITS_PER_MM).round() as i64,
        (h * UNITS_PER_MM).round() as i64,
    );
    let cmds: Vec<&str> = text
        .split(';')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect();
    if cmds.first() != Some(&"IN") {
        p.push(format!("does not start with IN; but {:?}", cmds.first()));
    }
    if cmds.len() < 2 || cmds[cmds.len() - 1] != "SP0" || cmds[cmds.len() - 2] != "PU" {
        p.push("does not end with PU;SP0;".into());
    }
    let mut outside = 0;
    let mut bad = Vec::new();
    let mut last: Option<(i64, i64)> = None;
    let mut pen_down_after_pu = true;
    for c in &cmds {
        let (op, rest) = c.split_at(c.len().min(2));
        match op {
            "IN" | "SP" | "VS" if rest.chars().all(|ch| ch.is_ascii_digit() || ch == '.') => {}
            "PU" | "PD" => {
                if rest.is_empty() {
                    continue;
                }
                let nums: Vec<Option<i64>> = rest.split(',').map(|s| s.parse().ok()).collect();
                if nums.iter().any(|n| n.is_none()) || nums.len() % 2 == 1 {
                    bad.push(c.to_string());
                    continue;
                }
                let pairs: Vec<(i64, i64)> = nums
                    .chunks(2)
                    .map(|q| (q[0].unwrap(), q[1].unwrap()))
                    .collect();
                if op == "PU" {
                    if !pen_down_after_pu {
                        bad.push("PU without a PD after the previous PU".into());
                    }
                    pen_down_after_pu = false;
                    if pairs.len() != 1 {
                        bad.push(format!("PU with {} pairs", pairs.len()));
                    }
                } else {
                    pen_down_after_pu = true;
                    if pairs.len() > 64 {
                        bad.push(format!("PD with {} pairs", pairs.len()));
                    }
                    for q in &pairs {
                        if Some(*q) == last {
                            bad.push(format!("repeated point {q:?}"));
                        }
                        last = Some(*q);
                    }
                }
                last = Some(*pairs.last().unwrap());
                outside += pairs
                    .iter()
                    .filter(|(x, y)| !(0..=xmax).contains(x) || !(0..=ymax).contains(y))
                    .count();
            }
            _ => bad.push(c.to_string()),
        }
    }
    if !pen_down_after_pu {
        bad.push("a final PU x,y without PD".into());
    }
    if outside > 0 {
        p.push(format!(
            "{outside} HPGL points outside 0..={xmax} x 0..={ymax}"
        ));
    }
    if !bad.is_empty() {
        bad.truncate(3);
        p.push(format!("malformed HPGL: {bad:?}"));
    }
    p
}

// ---------------------------------------------------------------------------------------
// JSON, read back through its projection
// ---------------------------------------------------------------------------------------

struct DPath {
    family: String,
    at: f64,
    pts: Vec<(f64, f64)>,
}

struct Drawn {
    page: (f64, f64),
    expression: String,
    xr: (f64, f64),
    zr: (f64, f64),
    /// world (x, y, z, 1) → page (X, Y, depth)
    m: [[f64; 4]; 3],
    paths: Vec<DPath>,
}

fn pair(v: &Value) -> Option<(f64, f64)> {
    let a = v.as_array()?;
    if a.len() != 2 {
        return None;
    }
    Some((a[0].as_f64()?, a[1].as_f64()?))
}

impl Drawn {
    fn parse(text: &str, page: (f64, f64)) -> Result<Drawn, String> {
        let v: Value = serde_json::from_str(text).map_err(|e| format!("not JSON: {e}"))?;
        let expression = v["expression"].as_str().ok_or("no expression")?.to_string();
        let xr = pair(&v["domain"]["x"]).ok_or("no domain.x")?;
        let zr = pair(&v["domain"]["z"]).ok_or("no domain.z")?;
        let rows = v["projection"].as_array().ok_or("no projection")?;
        if rows.len() != 3 {
            return Err("projection is not 3 rows".into());
        }
        let mut m = [[0.0; 4]; 3];
        for (i, r) in rows.iter().enumerate() {
            let r = r.as_array().ok_or("projection row")?;
            if r.len() != 4 {
                return Err("projection row is not 4 numbers".into());
            }
            for (j, e) in r.iter().enumerate() {
                m[i][j] = e.as_f64().ok_or("projection entry")?;
            }
        }
        let mut paths = Vec::new();
        for p in v["paths"].as_array().ok_or("no paths")? {
            let family = p["family"].as_str().ok_or("no family")?.to_string();
            let at = p["at"].as_f64().ok_or("no at")?;
            let pts = p["points"]
                .as_array()
                .ok_or("no points")?
                .iter()
                .map(pair)
                .collect::<Option<Vec<_>>>()
                .ok_or("a point is not two numbers")?;
            paths.push(DPath { family, at, pts });
        }
        Ok(Drawn {
            page,
            expression,
            xr,
            zr,
            m,
            paths,
        })
    }

    /// Format-level problems: numbers, page, lengths, text.
    fn problems(&self, text: &str) -> Vec<String> {
        let mut p = Vec::new();
        let body = text.replacen(&serde_json::to_string(&self.expression).unwrap(), "\"\"", 1);
        if let Some(w) = non_finite_text(&body) {
            p.push(format!("`{w}` in the JSON text"));
        }
        let finite = [self.xr.0, self.xr.1, self.zr.0, self.zr.1]
            .iter()
            .chain(self.m.iter().flatten())
            .all(|v| v.is_finite());
        if !finite {
            p.push("non-finite domain or projection".into());
        }
        let mut outside = 0;
        let mut short = 0;
        let mut families = 0;
        for path in &self.paths {
            outside += path.pts.iter().filter(|q| !on_page(**q, self.page)).count();
            if path.pts.len() < 2 || polyline_length(&path.pts) < MIN_PATH_MM {
                short += 1;
            }
            if path.family != "x" && path.family != "z" || !path.at.is_finite() {
                families += 1;
            }
        }
        if outside > 0 {
            p.push(format!("{outside} JSON points off the page"));
        }
        if short > 0 {
            p.push(format!(
                "{short} of {} JSON paths shorter than 0.01 mm",
                self.paths.len()
            ));
        }
        if families > 0 {
            p.push(format!("{families} paths with a bad family or at"));
        }
        if self.paths.is_empty() {
            p.push("nothing drawn".into());
        }
        p
    }

    fn half(r: (f64, f64)) -> f64 {
        0.5 * r.1 - 0.5 * r.0
    }

    /// The parameter along the path (x for an x-line, z for a z-line) of a page point,
    /// normalised to the domain (−1 and 1 at its ends), with its rounding tolerance; `None`
    /// if the projection does not determine it well (the family is edge-on). Normalised
    /// so that ranges near ±f64::MAX do not overflow.
    fn param_n(&self, path: &DPath, q: (f64, f64)) -> Option<(f64, f64)> {
        let m = &self.m[0];
        let (hx, hz) = (Self::half(self.xr), Self::half(self.zr));
        let (cx, cz) = (Self::centre(self.xr), Self::centre(self.zr));
        // X = m0·x + m2·z + m3 = (m0·hx)·u + m0·cx + m2·z + m3 for x = cx + u·hx.
        let (a, b) = (m[0] * hx, m[2] * hz);
        let (coef, rest) = if path.family == "x" {
            (a, m[0] * cx + m[2] * path.at + m[3])
        } else {
            (b, m[2] * cz + m[0] * path.at + m[3])
        };
        if coef.abs().is_nan() || coef.abs() <= 1e-3 * (a.abs() + b.abs()) {
            return None;
        }
        // JSON rounds page points to 1e-6 mm.
        Some(((q.0 - rest) / coef, 1e-5 / coef.abs() + 1e-12))
    }

    /// [`Drawn::param_n`] in world units.
    fn param(&self, path: &DPath, q: (f64, f64)) -> Option<(f64, f64)> {
        let (u, tol) = self.param_n(path, q)?;
        let r = if path.family == "x" { self.xr } else { self.zr };
        Some((Self::centre(r) + u * Self::half(r), tol * Self::half(r)))
    }

    fn centre(r: (f64, f64)) -> f64 {
        0.5 * r.0 + 0.5 * r.1
    }

    /// The world point (x, y, z) of a drawn page point, if the projection determines it.
    fn world(&self, path: &DPath, q: (f64, f64)) -> Option<(f64, f64, f64)> {
        let (t, _) = self.param(path, q)?;
        let (x, z) = if path.family == "x" {
            (t, path.at)
        } else {
            (path.at, t)
        };
        let r = &self.m[1];
        if r[1] == 0.0 {
            return None;
        }
        Some((x, (q.1 - r[0] * x - r[2] * z - r[3]) / r[1], z))
    }

    /// Tolerance on a y read back: 1e-4 mm on the page, in world units.
    fn y_tol(&self) -> f64 {
        1e-4 / self.m[1][1].abs()
    }

    fn page_of(&self, x: f64, y: f64, z: f64) -> (f64, f64) {
        let r = |i: usize| self.m[i][0] * x + self.m[i][1] * y + self.m[i][2] * z + self.m[i][3];
        (r(0), r(1))
    }

    fn worlds(&self) -> Vec<(f64, f64, f64)> {
        self.paths
            .iter()
            .flat_map(|p| p.pts.iter().filter_map(move |q| self.world(p, *q)))
            .collect()
    }
}

struct Ctx<'a> {
    case: &'a Case,
    args: &'a [String],
    stderr: &'a str,
    text: &'a str,
    d: &'a Drawn,
}

impl Ctx<'_> {
    /// Every drawn point maps back into the domain (the projection matches the points)
    /// and every `at` is a coordinate of the domain.
    fn domain_problems(&self) -> Vec<String> {
        let d = self.d;
        let mut p = Vec::new();
        let mut worst: Option<(f64, String)> = None;
        for path in &d.paths {
            let (own, other) = if path.family == "x" {
                (d.xr, d.zr)
            } else {
                (d.zr, d.xr)
            };
            if path.at < other.0 || path.at > other.1 {
                p.push(format!(
                    "{}-line at {} outside the domain",
                    path.family, path.at
                ));
            }
            for q in &path.pts {
                if let Some((u, tol)) = d.param_n(path, *q) {
                    let out = u.abs() - 1.0;
                    if out > tol && worst.as_ref().is_none_or(|w| out / tol > w.0) {
                        let t = d.param(path, *q).unwrap().0;
                        worst = Some((
                            out / tol,
                            format!(
                                "{}-line at {}: point {:?} maps to {}, outside {:?}",
                                path.family,
                                num(path.at),
                                q,
                                num(t),
                                own
                            ),
                        ));
                    }
                }
            }
        }
        if let Some((_, w)) = worst {
            p.push(format!("projection does not match the points: {w}"));
        }
        p
    }

    /// The drawn y (read back) lies in [lo, hi] and spans at least half of it.
    fn y_extent_is(&self, lo: f64, hi: f64) -> Vec<String> {
        let ys: Vec<f64> = self.d.worlds().iter().map(|w| w.1).collect();
        if ys.is_empty() {
            return vec!["no y could be read back".into()];
        }
        let (a, b) = ys
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| {
                (a.min(y), b.max(y))
            });
        let slack = 1e-6 * (hi - lo) + self.d.y_tol();
        let mut p = Vec::new();
        if a < lo - slack || b > hi + slack {
            p.push(format!("drawn y {a:e}..{b:e} leaves {lo:e}..{hi:e}"));
        }
        if b - a < 0.5 * (hi - lo) {
            p.push(format!(
                "drawn y {a:e}..{b:e} covers less than half of {lo:e}..{hi:e}"
            ));
        }
        p
    }

    fn only_family(&self, f: &str) -> Vec<String> {
        let n = self.d.paths.iter().filter(|p| p.family != f).count();
        if n > 0 {
            vec![format!("{n} paths of the other family")]
        } else {
            vec![]
        }
    }

    fn count_family(&self, f: &str) -> usize {
        self.d.paths.iter().filter(|p| p.family == f).count()
    }
}

fn check_hemisphere(c: &Ctx) -> Vec<String> {
    let mut p = Vec::new();
    let w = c.d.worlds();
    let tol = c.d.y_tol();
    let bad = w
        .iter()
        .filter(|(x, y, z)| x * x + z * z > 1.0 + 1e-6 || *y < -tol || *y > 1.0 + tol)
        .count();
    if bad > 0 {
        p.push(format!(
            "{bad} points off the hemisphere's domain or height"
        ));
    }
    // The rim is found by bisection on f: lines run down to y = 0.
    let rim = c
        .d
        .paths
        .iter()
        .flat_map(|path| [path.pts[0], path.pts[path.pts.len() - 1]].map(|q| c.d.world(path, q)))
        .flatten()
        .filter(|w| w.1 < 1e-3)
        .count();
    if rim < 10 {
        p.push(format!("only {rim} path ends reach the rim (y < 1e-3)"));
    }
    p
}

fn check_x_positive(c: &Ctx) -> Vec<String> {
    let bad =
        c.d.paths
            .iter()
            .flat_map(|p| p.pts.iter().map(move |q| (p, q)))
            .filter(|(p, q)| match p.family.as_str() {
                "x" => c.d.param(p, **q).is_some_and(|(x, tol)| x < -tol),
                _ => p.at < 0.0,
            })
            .count();
    if bad > 0 {
        vec![format!(
            "{bad} points drawn where ln(x) is undefined (x < 0)"
        )]
    } else {
        vec![]
    }
}

/// The y range the note names: (lo, hi), infinite where not cut.
fn note_range(stderr: &str) -> Option<(f64, f64)> {
    let rest = stderr.split("y is cut ").nth(1)?;
    let rest = &rest[..rest.find(" (")?];
    if let Some(r) = rest.strip_prefix("to ") {
        let (a, b) = r.split_once(':')?;
        Some((a.parse().ok()?, b.parse().ok()?))
    } else if let Some(r) = rest.strip_prefix("above ") {
        Some((f64::NEG_INFINITY, r.parse().ok()?))
    } else if let Some(r) = rest.strip_prefix("below ") {
        Some((r.parse().ok()?, f64::INFINITY))
    } else {
        None
    }
}

/// Lines end on the clip level the note names, and nothing is drawn beyond it.
fn check_cut_at_note(c: &Ctx) -> Vec<String> {
    let Some((lo, hi)) = note_range(c.stderr) else {
        return vec![format!("cannot read the cut range from {:?}", c.stderr)];
    };
    // The note prints six significant digits.
    let slack = |v: f64| 1e-5 * v.abs() + c.d.y_tol();
    clip_problems(c, lo, hi, slack(lo), slack(hi))
}

fn check_clipped_at_5(c: &Ctx) -> Vec<String> {
    let t = c.d.y_tol();
    clip_problems(c, 0.0, 5.0, t, t)
}

fn clip_problems(c: &Ctx, lo: f64, hi: f64, slo: f64, shi: f64) -> Vec<String> {
    let mut p = Vec::new();
    let w = c.d.worlds();
    let max = w.iter().map(|w| w.1).fold(f64::NEG_INFINITY, f64::max);
    let min = w.iter().map(|w| w.1).fold(f64::INFINITY, f64::min);
    if max > hi + shi || min < lo - slo {
        p.push(format!("drawn y {min}..{max} leaves the cut {lo}..{hi}"));
    }
    let level = if hi.is_finite() { hi } else { lo };
    let slack = if hi.is_finite() { shi } else { slo };
    let on_level = c
        .d
        .paths
        .iter()
        .flat_map(|path| [path.pts[0], path.pts[path.pts.len() - 1]].map(|q| c.d.world(path, q)))
        .flatten()
        .filter(|w| (w.1 - level).abs() <= slack)
        .count();
    if on_level == 0 {
        p.push(format!("no path ends on the clip level {level}"));
    }
    p
}

/// No cut: the JSON equals a run with an explicit, all-embracing --y-range, and the drawn
/// maximum (page top and world y) is the same.
fn check_peak_whole(c: &Ctx) -> Vec<String> {
    let mut args: Vec<String> = c.args.to_vec();
    let f = args.iter().position(|a| a == "-f").unwrap();
    args.insert(f, "-1e300:1e300".into());
    args.insert(f, "--y-range".into());
    let out = run(&args);
    let Ok(other) = Drawn::parse(&String::from_utf8_lossy(&out.stdout), c.d.page) else {
        return vec!["the unclipped run failed".into()];
    };
    let top = |d: &Drawn| {
        let y = d
            .paths
            .iter()
            .flat_map(|p| &p.pts)
            .map(|q| q.1)
            .fold(f64::INFINITY, f64::min);
        let h = d
            .worlds()
            .iter()
            .map(|w| w.1)
            .fold(f64::NEG_INFINITY, f64::max);
        (y, h)
    };
    let (a, b) = (top(c.d), top(&other));
    let mut p = Vec::new();
    if (a.0 - b.0).abs() > 1e-9 || (a.1 - b.1).abs() > c.d.y_tol() {
        p.push(format!(
            "peak cut: page top {} and max y {} vs unclipped {} and {}",
            a.0, a.1, b.0, b.1
        ));
    }
    if out.stdout != c.text.as_bytes() {
        p.push("output differs from the run with --y-range -1e300:1e300".into());
    }
    p
}

/// A constant: every path is straight.
fn check_flat(c: &Ctx) -> Vec<String> {
    let mut bent = 0;
    for path in &c.d.paths {
        let (a, b) = (path.pts[0], path.pts[path.pts.len() - 1]);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len = (dx * dx + dy * dy).sqrt();
        if path
            .pts
            .iter()
            .any(|q| ((q.0 - a.0) * dy - (q.1 - a.1) * dx).abs() / len > 1e-5)
        {
            bent += 1;
        }
    }
    if bent > 0 {
        vec![format!("{bent} paths of a constant are not straight")]
    } else {
        vec![]
    }
}

/// Nothing hides anything: every grid line is one path.
fn check_every_line_once(c: &Ctx) -> Vec<String> {
    let (nx, nz) = grid_of(c.args);
    let (xs, zs) = (c.count_family("x"), c.count_family("z"));
    if (xs, zs) != (nz, nx) {
        vec![format!(
            "{xs} x-paths and {zs} z-paths, expected every line whole: {nz} and {nx}"
        )]
    } else {
        vec![]
    }
}

fn vertical(c: &Ctx, family: &str) -> Vec<String> {
    let bad =
        c.d.paths
            .iter()
            .filter(|p| p.family == family)
            .filter(|p| p.pts.iter().any(|q| q.0 != p.pts[0].0))
            .count();
    if c.count_family(family) == 0 {
        return vec![format!("no {family}-paths")];
    }
    if bad > 0 {
        vec![format!(
            "{bad} edge-on {family}-paths are not exactly vertical"
        )]
    } else {
        vec![]
    }
}

fn check_vertical_z(c: &Ctx) -> Vec<String> {
    vertical(c, "z")
}

fn check_vertical_x(c: &Ctx) -> Vec<String> {
    vertical(c, "x")
}

/// A flat function seen edge-on: all x-lines coincide and are drawn once, across the
/// page less its margins.
fn check_tie_once(c: &Ctx) -> Vec<String> {
    let total: f64 = c.d.paths.iter().map(|p| polyline_length(&p.pts)).sum();
    if (total - 190.0).abs() > 1e-3 {
        vec![format!(
            "drawn length {total} mm, expected one line of 190 mm"
        )]
    } else {
        vec![]
    }
}

/// The drawing is fitted to the page, not collapsed by the magnitudes.
fn check_fills_page(c: &Ctx) -> Vec<String> {
    let xs = c.d.paths.iter().flat_map(|p| &p.pts).map(|q| q.0);
    let (a, b) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    if b - a < 150.0 {
        vec![format!("drawing only {:.3} mm wide", b - a)]
    } else {
        vec![]
    }
}

/// Every drawn segment follows f: the curve at the segment's middle and thirds (in the
/// line's parameter) is within twice the sampling tolerance of the segment on the page.
fn check_fidelity(c: &Ctx) -> Vec<String> {
    let f = c.case.f.expect("fidelity needs f");
    let d = c.d;
    let mut worst = (0.0f64, String::new());
    for path in &d.paths {
        for w in path.pts.windows(2) {
            let (Some((ta, _)), Some((tb, _))) = (d.param(path, w[0]), d.param(path, w[1])) else {
                continue;
            };
            for s in [1.0 / 3.0, 0.5, 2.0 / 3.0] {
                let t = ta + (tb - ta) * s;
                let (x, z) = if path.family == "x" {
                    (t, path.at)
                } else {
                    (path.at, t)
                };
                let q = d.page_of(x, f(x, z), z);
                let dist = segment_distance(q, w[0], w[1]);
                if dist > worst.0 {
                    worst = (
                        dist,
                        format!(
                            "{}-line at {} between {:?} and {:?} misses f by {dist:.3} mm",
                            path.family,
                            num(path.at),
                            w[0],
                            w[1]
                        ),
                    );
                }
            }
        }
    }
    if worst.0 > 2.0 * SAMPLING_MM + 0.002 {
        vec![worst.1]
    } else {
        vec![]
    }
}

fn segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((p.0 - a.0 - t * dx).powi(2) + (p.1 - a.1 - t * dy).powi(2)).sqrt()
}

// ---------------------------------------------------------------------------------------
// The tests
// ---------------------------------------------------------------------------------------

fn table(title: &str, failures: &[Failure]) -> String {
    let mut s = format!("\n{title}: {} failures\n", failures.len());
    let w = failures
        .iter()
        .map(|f| f.case.len())
        .max()
        .unwrap_or(4)
        .max(4);
    let _ = writeln!(s, "{:w$}  {:6}  what failed", "case", "format");
    let _ = writeln!(s, "{}", "-".repeat(w + 30));
    for f in failures {
        let _ = writeln!(s, "{:w$}  {:6}  {}", f.case, f.format, f.what);
    }
    s
}

/// Runs `work` on every case (with its index), on as many threads as the machine has
/// (2 to 8), each taking the next case as it is done.
fn each_case(cases: &[Case], work: impl Fn(usize, &Case) + Sync) {
    let next = AtomicUsize::new(0);
    let threads = std::thread::available_parallelism()
        .map_or(2, |n| n.get())
        .clamp(2, 8);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(c) = cases.get(i) else { break };
                work(i, c);
            });
        }
    });
}

#[test]
fn corpus_of_extreme_inputs() {
    let cases = corpus();
    assert!(cases.len() >= 30);
    let failures = Mutex::new(Vec::new());
    let t0 = Instant::now();
    each_case(&cases, |_, c| run_case(c, &failures));
    let mut failures = failures.into_inner().unwrap();
    let order: Vec<&str> = cases.iter().map(|c| c.name).collect();
    failures.sort_by_key(|f| order.iter().position(|n| *n == f.case));
    eprintln!(
        "{} cases ({} Ok, {} Err) in {:.1} s",
        cases.len(),
        cases
            .iter()
            .filter(|c| !matches!(c.expect, Expect::Err(_)))
            .count(),
        cases
            .iter()
            .filter(|c| matches!(c.expect, Expect::Err(_)))
            .count(),
        t0.elapsed().as_secs_f64()
    );
    if !failures.is_empty() {
        let commands: String = failures
            .iter()
            .map(|f| f.case.as_str())
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .filter_map(|name| cases.iter().find(|c| c.name == name))
            .map(|c| format!("  {}\n", shown(&c.args)))
            .collect();
        panic!("{}\ncommands:\n{commands}", table("corpus", &failures));
    }
}

// ---------------------------------------------------------------------------------------
// Agreement with the brute-force reference
// ---------------------------------------------------------------------------------------

/// Samples per segment of the reference (besides every X where what is covered can
/// change); tests/reference.rs takes 16 on scenes a hundredth the size of these.
const REFERENCE_SAMPLES: usize = 8;

/// The most work ([`reference_work`], in segment pairs) a case may cost the reference
/// for it to be checked whole; a case that costs k times as much has every k-th item
/// checked (against everything before it). Measured in release, two threads on two
/// shared cores: a smooth surface at the default 40×40 grid with 2×2 occluders costs
/// about 3e9 (1 to 3 s), tanh(50*x) and exp(20*x) with 8×1 occluders 2.2e10 (7 to 15 s);
/// a grid of 1000×2 costs 4e11 (7 minutes whole), sin(1/x) and the narrow peak with the
/// full 8×8 occluders 2e11 to 7e11.
const REFERENCE_MAX_WORK: f64 = 1e10;

/// Fewer corpus cases compared than this is a failure: the mapping below lost track of
/// the command line.
const REFERENCE_MIN_CASES: usize = 30;

/// The scene the binary builds for `args` (`scene_from` in src/main.rs), or which
/// argument is not mapped. Every case compared checks the mapping: the binary's JSON
/// must equal the library's drawing of this scene byte for byte.
fn scene_of(args: &[String]) -> Result<Scene, String> {
    let mut scene = Scene::new(Expression::parse(&args[0]).map_err(|e| e.to_string())?);
    let (mut samples, mut tolerance) = (None, DEFAULT_SAMPLING_MM);
    let number = |v: &str| v.parse::<f64>().map_err(|e| format!("{v}: {e}"));
    let pair = |v: &str, sep: char| -> Result<(f64, f64), String> {
        let (a, b) = v.split_once(sep).ok_or(format!("{v}: no `{sep}`"))?;
        Ok((number(a)?, number(b)?))
    };
    let mut rest = args[1..].iter();
    while let Some(flag) = rest.next() {
        let v = rest
            .next()
            .ok_or(format!("{flag} without a value"))?
            .as_str();
        match flag.as_str() {
            "--x-range" => scene.x_range = pair(v, ':')?,
            "--z-range" => scene.z_range = pair(v, ':')?,
            "--y-range" => scene.y_range = Some(pair(v, ':')?),
            "--grid" => scene.grid = grid_of(&[flag.clone(), v.to_string()]),
            "--view" => {
                let (az, el) = pair(v, ',')?;
                scene.view = View::new(az, el).map_err(|e| e.to_string())?;
            }
            "--lines" => {
                scene.lines = match v {
                    "x" => Lines::X,
                    "z" => Lines::Z,
                    "both" => Lines::Both,
                    _ => return Err(format!("--lines {v}")),
                }
            }
            "--occlusion" => {
                scene.occlusion = match v {
                    "surface" => Occlusion::Surface,
                    "lines" => Occlusion::Lines,
                    _ => return Err(format!("--occlusion {v}")),
                }
            }
            "--tolerance" => tolerance = number(v)?,
            "--samples" => samples = Some(v.parse::<usize>().map_err(|e| e.to_string())?),
            other => return Err(format!("`{other}` is not mapped")),
        }
    }
    scene.refine = match samples {
        // K points per line over the grid intervals along it, as the binary counts them.
        Some(k) => {
            let n = match scene.lines {
                Lines::Z => scene.grid.1,
                _ => scene.grid.0,
            };
            Refine::Uniform((k - 1).div_ceil(n - 1).max(1))
        }
        None => Refine::Adaptive(tolerance),
    };
    Ok(scene)
}

/// What became of one case.
enum Compared {
    /// Checked: items and points handed to the engine, and every how many-th item was
    /// checked (1: all).
    Yes {
        items: usize,
        points: usize,
        stride: usize,
    },
    /// Its command line has a setting [`scene_of`] does not map.
    Unmapped(String),
}

/// `remove_hidden`'s paths as its doc describes them, built from the engine's pieces of
/// every item: the pieces of drawn items in order, each continuing the last path of its
/// curve and kind if it starts within `JOIN_MM` of that path's end, and paths shorter
/// than the tolerance dropped. So the pieces the reference checks are what is drawn.
fn paths_from(items: &Items, pieces: &[common::Pieces], tolerance: f64) -> Vec<DrawnPath> {
    let mut paths: Vec<DrawnPath> = Vec::new();
    let mut last = std::collections::HashMap::new();
    for (item, pieces) in items.iter().zip(pieces) {
        if !item.draw {
            continue;
        }
        for (piece, kind) in pieces {
            let key = (*kind, item.family, item.line);
            if let Some(&k) = last.get(&key) {
                let path: &mut DrawnPath = &mut paths[k];
                if path.points[path.points.len() - 1].distance(piece[0])
                    <= horizon::horizon::JOIN_MM
                {
                    path.points.extend_from_slice(&piece[1..]);
                    continue;
                }
            }
            last.insert(key, paths.len());
            paths.push(DrawnPath {
                family: item.family,
                at: item.at,
                kind: *kind,
                points: piece.clone(),
            });
        }
    }
    paths.retain(|p| horizon::scene::length(&p.points) >= tolerance);
    paths
}

/// An estimate of the reference's work on `items`: each segment is classified at samples
/// as many as the earlier segments over its page X, against each of them; so the sum over
/// segments of the square of the segments that share a column of page X with it
/// ([`common::reference::BUCKET`] wide, as the reference indexes them).
fn reference_work(items: &Items) -> f64 {
    let column = |x: f64| (x / common::reference::BUCKET).floor() as i64;
    let spans = || {
        items.iter().flat_map(|i| {
            i.points
                .windows(2)
                .map(|w| column(w[0].x.min(w[1].x))..=column(w[0].x.max(w[1].x)))
        })
    };
    let mut count: std::collections::HashMap<i64, f64> = Default::default();
    for span in spans() {
        for k in span {
            *count.entry(k).or_default() += 1.0;
        }
    }
    spans()
        .map(|span| span.map(|k| count[&k]).sum::<f64>().powi(2))
        .sum()
}

/// Rebuilds the case as a scene, checks the library's hidden-line removal against the
/// reference and the binary's JSON against the library's drawing.
fn compare_case(c: &Case) -> Result<Compared, String> {
    let scene = match scene_of(&c.args) {
        Ok(s) => s,
        Err(e) => return Ok(Compared::Unmapped(e)),
    };
    let prepared = prepare(&scene).map_err(|e| format!("the library fails: {e}"))?;
    let items = &prepared.items;
    let points: usize = items.iter().map(|i| i.points.len()).sum();
    let work = reference_work(items);
    // A case too big to check whole has every k-th line checked, against everything.
    let stride = (work / REFERENCE_MAX_WORK).ceil().max(1.0) as usize;
    let lines: Vec<common::Line> = items
        .iter()
        .map(|i| common::Line {
            points: i.points.to_vec(),
            anchors: i.anchors.iter().map(|&a| a as usize).collect(),
        })
        .collect();
    // The pieces as `remove_hidden` finds them: with the page cut into stripes for a large
    // scene, an engine each.
    let cuts = horizon::scene::cuts_of(items);
    let pieces = if cuts.is_empty() {
        common::run_engine(&lines, scene.tolerance)
    } else {
        horizon::scene::pieces_with_cuts(items, scene.tolerance, &cuts)
    };
    common::check_pieces_every(&lines, &pieces, scene.tolerance, REFERENCE_SAMPLES, stride)
        .map_err(|e| format!("against the reference: {}", e.lines().next().unwrap_or("")))?;
    let shallow = horizon::scene::shallow_depth(&scene, &prepared);
    let (paths, reach, _) = remove_hidden_with(items, scene.tolerance, shallow, false);
    if paths != paths_from(items, &pieces, scene.tolerance) {
        return Err("remove_hidden's paths are not the engine's pieces joined".into());
    }
    // The whole pipeline is those paths with their ends moved to the folds
    // (`horizon::contour`): the binary must write exactly that.
    let mut fixed = paths;
    horizon::scene::fix_fold_ends(&scene, &prepared, &mut fixed, &reach);
    let drawing: Drawing = horizon::plot(&scene).map_err(|e| format!("plot fails: {e}"))?;
    if drawing.paths != fixed {
        return Err("plot's paths are not remove_hidden's with the fold ends fixed".into());
    }
    let mut want = Vec::new();
    horizon::output::json::write(&drawing, &mut want).expect("writes to memory");
    let mut args = c.args.clone();
    args.extend(["-f".to_string(), "json".to_string()]);
    let out = run(&args);
    if out.stdout != want {
        return Err(format!(
            "the binary's JSON ({} bytes) is not the library's drawing ({} bytes)",
            out.stdout.len(),
            want.len()
        ));
    }
    Ok(Compared::Yes {
        items: items.len(),
        points,
        stride,
    })
}

/// Every successful corpus case that maps to a [`Scene`] agrees with the reference (which
/// knows about holes: undefined and cut samples are breaks), the largest ones on every
/// k-th item (see [`REFERENCE_MAX_WORK`]); and the binary draws exactly what the library
/// draws for it.
#[test]
fn corpus_agrees_with_the_reference() {
    let cases: Vec<Case> = corpus()
        .into_iter()
        .filter(|c| matches!(c.expect, Expect::Ok | Expect::OkNote))
        .collect();
    // Per case: what became of it, and the seconds it took.
    type Outcome = (Result<Compared, String>, f64);
    let results: Vec<Mutex<Option<Outcome>>> = cases.iter().map(|_| Mutex::new(None)).collect();
    let t0 = Instant::now();
    each_case(&cases, |i, c| {
        let t = Instant::now();
        let r = compare_case(c);
        *results[i].lock().unwrap() = Some((r, t.elapsed().as_secs_f64()));
    });
    let mut failures = Vec::new();
    let (mut compared, mut unmapped, mut in_part) = (0, 0, 0);
    for (c, r) in cases.iter().zip(results) {
        let (r, secs) = r.into_inner().unwrap().expect("every case ran");
        match r {
            Ok(Compared::Yes {
                items,
                points,
                stride,
            }) => {
                compared += 1;
                in_part += usize::from(stride > 1);
                eprintln!(
                    "  compared {:40} {items:6} items {points:7} points, every {stride:3}. \
                     item checked, {secs:6.2} s",
                    c.name
                );
            }
            Ok(Compared::Unmapped(why)) => {
                unmapped += 1;
                eprintln!("  skipped  {:40} unmapped: {why}", c.name);
            }
            Err(what) => failures.push(Failure {
                case: c.name.to_string(),
                format: "json",
                what,
            }),
        }
    }
    eprintln!(
        "reference: {compared} of {} Ok cases compared ({in_part} of them every k-th item \
         only), skipped {unmapped} unmapped, in {:.1} s",
        cases.len(),
        t0.elapsed().as_secs_f64()
    );
    if !failures.is_empty() {
        panic!("{}", table("corpus against the reference", &failures));
    }
    assert!(
        compared >= REFERENCE_MIN_CASES,
        "only {compared} cases compared with the reference, at least {REFERENCE_MIN_CASES} \
         expected"
    );
}

/// Settings whose cost grows without bound if nothing limits it. Each must end cleanly
/// within a memory and time budget: exit 0, or exit 2 with `error:` naming the setting.
/// The budget is generous: `grid::MAX_SAMPLES` documents about 40 bytes a sample (1 GB
/// for the largest grid), and the grid case here asks for a sixth of that.
#[test]
#[cfg(unix)]
fn absurd_settings() {
    // (name, args, address-space limit in MB, seconds, phrase if refused)
    let cases: [(&str, &[&str], u64, u64, &str); 4] = [
        // The control: an ordinary plot fits the budget easily.
        (
            "control",
            &["sin(x)*cos(z)", "--grid", "100"],
            1024,
            20,
            "-",
        ),
        (
            "samples 1000000",
            &["sin(x)*cos(z)", "--samples", "1000000"],
            1024,
            20,
            "--samples",
        ),
        (
            "tolerance 1e-300",
            &["sin(x)*cos(z)", "--tolerance", "1e-300"],
            1024,
            20,
            "--tolerance",
        ),
        (
            "page 1e300x1e300",
            &["sin(x)*cos(z)", "--page", "1e300x1e300"],
            1024,
            20,
            "--page",
        ),
    ];
    let dir = std::env::temp_dir().join(format!("horizon-corpus-absurd-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let failures = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for (i, (name, args, mb, secs, phrase)) in cases.iter().enumerate() {
            let (dir, failures) = (&dir, &failures);
            s.spawn(move || {
                let out = dir.join(format!("{i}.json"));
                let err = dir.join(format!("{i}.err"));
                let what = bounded_run(args, &out, &err, *mb, *secs, phrase);
                let _ = std::fs::remove_file(&out);
                if let Some(what) = what {
                    failures.lock().unwrap().push(Failure {
                        case: format!(
                            "{name}: {}",
                            shown(&args.iter().map(|s| s.to_string()).collect::<Vec<_>>())
                        ),
                        format: "json",
                        what,
                    });
                }
            });
        }
    });
    let _ = std::fs::remove_dir_all(&dir);
    let failures = failures.into_inner().unwrap();
    if !failures.is_empty() {
        panic!("{}", table("absurd settings", &failures));
    }
}

/// Runs the binary under `ulimit -v` and a deadline; `None` if it ended cleanly.
#[cfg(unix)]
fn bounded_run(
    args: &[&str],
    out: &Path,
    err: &Path,
    mb: u64,
    secs: u64,
    phrase: &str,
) -> Option<String> {
    let mut child = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v \"$1\" || exit 99; shift; exec \"$@\"")
        .arg("sh")
        .arg((mb * 1024).to_string())
        .arg(BIN)
        .args(args)
        .arg("-o")
        .arg(out)
        // Few threads and malloc arenas, so that the address-space limit measures the
        // plot, not the machine's core count.
        .env("RAYON_NUM_THREADS", "2")
        .env("MALLOC_ARENA_MAX", "2")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(err).unwrap())
        .spawn()
        .expect("cannot start sh");
    let deadline = Instant::now() + Duration::from_secs(secs);
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            return Some(format!("still running after {secs} s (killed)"));
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let stderr = std::fs::read_to_string(err).unwrap_or_default();
    let _ = std::fs::remove_file(err);
    let first = stderr.lines().next().unwrap_or("").to_string();
    match status.code() {
        Some(0) if !stderr.contains("panicked") => None,
        Some(2) if stderr.starts_with("error:") && stderr.contains(phrase) => None,
        Some(2) => Some(format!("exit 2 without `error:` naming {phrase}: {first}")),
        Some(c) => Some(format!("exit code {c} within {mb} MB: {first}")),
        None => {
            use std::os::unix::process::ExitStatusExt;
            Some(format!(
                "killed by signal {:?} within {mb} MB (out of memory?): {first}",
                status.signal()
            ))
        }
    }
}

/// The output file is written beside its target and renamed: a good run leaves exactly
/// the file, a failed run leaves an existing file untouched and no temporary behind.
#[test]
fn output_file_is_atomic() {
    let dir: PathBuf =
        std::env::temp_dir().join(format!("horizon-corpus-atomic-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let names = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    let target = dir.join("plot.json");
    let s = |v: &[&str]| v.iter().map(|a| a.to_string()).collect::<Vec<_>>();
    let t = target.to_string_lossy().into_owned();

    let good = run(&s(&["sin(x)*cos(z)", "--grid", "8", "-o", &t]));
    assert_eq!(
        good.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&good.stderr)
    );
    assert_eq!(names(&dir), ["plot.json"]);
    let stdout = run(&s(&["sin(x)*cos(z)", "--grid", "8", "-f", "json"]));
    assert_eq!(
        std::fs::read(&target).unwrap(),
        stdout.stdout,
        "file and stdout differ"
    );

    std::fs::write(&target, "keep me").unwrap();
    for bad in [
        s(&["sqrt(-1-x^2-z^2)", "-o", &t]),
        s(&["x", "--y-range", "10:20", "-o", &t]),
        s(&["x+y", "-o", &t]),
    ] {
        let out = run(&bad);
        assert_eq!(out.status.code(), Some(2), "{}", shown(&bad));
        assert_eq!(
            std::fs::read_to_string(&target).unwrap(),
            "keep me",
            "{}",
            shown(&bad)
        );
        assert_eq!(names(&dir), ["plot.json"], "{}", shown(&bad));
    }
    let _ = std::fs::remove_dir_all(&dir);
}
