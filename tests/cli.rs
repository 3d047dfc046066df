//! End-to-end tests of the `horizon` binary: exit codes, error messages, where the output
//! goes, output file safety, determinism and the sanity of each output format.
//!
//! Every test runs the real binary (`CARGO_BIN_EXE_horizon`) with `std::process::Command`;
//! tests that touch the file system work in their own directory under the system's
//! temporary directory, removed when the test ends.

use std::collections::BTreeSet;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

// ---------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------

/// Runs the binary with `args`, in `dir` when given.
fn run_in<S: AsRef<OsStr>>(dir: Option<&Path>, args: &[S]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_horizon"));
    cmd.args(args);
    if let Some(d) = dir {
        cmd.current_dir(d);
    }
    cmd.output().expect("cannot start the horizon binary")
}

fn run<S: AsRef<OsStr>>(args: &[S]) -> Output {
    run_in(None, args)
}

fn stderr_of(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn stdout_of(out: &Output) -> String {
    String::from_utf8(out.stdout.clone()).expect("output is not UTF-8")
}

/// Shows a command line in failure messages.
fn shown<S: AsRef<OsStr>>(args: &[S]) -> String {
    let parts: Vec<String> = args
        .iter()
        .map(|a| format!("'{}'", a.as_ref().to_string_lossy()))
        .collect();
    format!("horizon {}", parts.join(" "))
}

/// Runs `args`, asserts success (exit 0, no panic) and returns standard output.
fn ok<S: AsRef<OsStr>>(args: &[S]) -> String {
    let out = run(args);
    let err = stderr_of(&out);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{} should succeed; stderr:\n{err}",
        shown(args)
    );
    assert!(!err.contains("panicked"), "{}: {err}", shown(args));
    stdout_of(&out)
}

/// Runs `args`, asserts it is rejected as bad input: exit code 2, standard error starts
/// with `error:` and holds no panic, nothing on standard output. Returns standard error.
fn bad<S: AsRef<OsStr>>(args: &[S]) -> String {
    let out = run(args);
    let err = stderr_of(&out);
    assert!(
        !err.contains("panicked"),
        "{} panicked:\n{err}",
        shown(args)
    );
    assert_eq!(
        out.status.code(),
        Some(2),
        "{} should exit with 2; stderr:\n{err}",
        shown(args)
    );
    assert!(
        err.starts_with("error:"),
        "{}: stderr should start with `error:`:\n{err}",
        shown(args)
    );
    assert!(
        out.stdout.is_empty(),
        "{}: a failed run wrote to stdout:\n{}",
        shown(args),
        String::from_utf8_lossy(&out.stdout)
    );
    err
}

/// Asserts `args` is rejected and its message contains every phrase in `phrases`.
fn bad_with(args: &[&str], phrases: &[&str]) {
    let err = bad(args);
    for p in phrases {
        assert!(
            err.contains(p),
            "{}: stderr should mention `{p}`:\n{err}",
            shown(args)
        );
    }
}

/// A fresh, empty directory for one test, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir =
            std::env::temp_dir().join(format!("horizon-cli-test-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("cannot create a temporary directory");
        TempDir(dir)
    }

    fn path(&self) -> &Path {
        &self.0
    }

    fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    /// Names of the files in the directory, sorted.
    fn names(&self) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(&self.0)
            .expect("cannot list the temporary directory")
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    /// Asserts no temporary (`*.tmp`, hidden) file is left in the directory.
    fn assert_no_temporaries(&self, when: &str) {
        let left: Vec<String> = self
            .names()
            .into_iter()
            .filter(|n| n.ends_with(".tmp") || n.starts_with('.'))
            .collect();
        assert!(left.is_empty(), "{when}: temporary files left: {left:?}");
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn json(text: &str) -> Value {
    serde_json::from_str(text).unwrap_or_else(|e| panic!("output is not JSON ({e}):\n{text}"))
}

/// The value of attribute `name` on the root `<svg>` element.
fn svg_root_attr<'a>(svg: &'a str, name: &str) -> &'a str {
    let start = svg.find("<svg").expect("no <svg> element");
    let end = start + svg[start..].find('>').expect("unterminated <svg>");
    attr(&svg[start..end], name).unwrap_or_else(|| panic!("<svg> has no {name}"))
}

/// The value of attribute `name` in the tag text `tag`.
fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let start = tag.find(&key)? + key.len();
    let len = tag[start..].find('"')?;
    Some(&tag[start..start + len])
}

/// The `d` attribute of every `<path>` element.
fn svg_path_data(svg: &str) -> Vec<&str> {
    svg.split("<path")
        .skip(1)
        .map(|rest| attr(rest, "d").expect("<path> without d"))
        .collect()
}

/// The points of one SVG path `d` attribute (absolute M/L commands only).
fn svg_points(d: &str) -> Vec<(f64, f64)> {
    let numbers: Vec<f64> = d
        .split(['M', 'L', ' ', ','])
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<f64>()
                .unwrap_or_else(|_| panic!("`{s}` in path data `{d}` is not a number"))
        })
        .collect();
    assert!(numbers.len().is_multiple_of(2), "odd number count in `{d}`");
    numbers.chunks(2).map(|c| (c[0], c[1])).collect()
}

/// Every point of every path in a JSON drawing.
fn json_points(v: &Value) -> Vec<(f64, f64)> {
    v["paths"]
        .as_array()
        .expect("paths is not an array")
        .iter()
        .flat_map(|p| p["points"].as_array().expect("points is not an array"))
        .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
        .collect()
}

/// `n` evenly spaced values from `lo` to `hi`, both included.
fn linspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
        .collect()
}

/// The 3x4 `projection` of a JSON drawing.
fn projection(v: &Value) -> [[f64; 4]; 3] {
    let rows = v["projection"].as_array().expect("projection is no array");
    assert_eq!(rows.len(), 3, "projection has 3 rows");
    let mut m = [[0.0; 4]; 3];
    for (i, row) in rows.iter().enumerate() {
        let row = row.as_array().expect("projection row is no array");
        assert_eq!(row.len(), 4, "projection rows have 4 columns");
        for (j, c) in row.iter().enumerate() {
            m[i][j] = c.as_f64().expect("projection entry is no number");
            assert!(m[i][j].is_finite());
        }
    }
    m
}

/// Page (X, Y) of world (x, y, z) under `m`.
fn project(m: &[[f64; 4]; 3], x: f64, y: f64, z: f64) -> (f64, f64) {
    let row = |r: &[f64; 4]| r[0] * x + r[1] * y + r[2] * z + r[3];
    (row(&m[0]), row(&m[1]))
}

fn distance(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

// ---------------------------------------------------------------------------------------
// Bad input: exit code 2, `error:`, the problem named, no panic
// ---------------------------------------------------------------------------------------

/// The caret's column, in characters, relative to where `expr` starts on the line above it.
fn caret_column(err: &str, expr: &str) -> usize {
    // Whitespace is shown as spaces so the caret lines up.
    let shown: String = expr
        .chars()
        .map(|c| if c.is_whitespace() { ' ' } else { c })
        .collect();
    let lines: Vec<&str> = err.lines().collect();
    let caret_at = lines
        .iter()
        .position(|l| l.trim_start() == "^")
        .unwrap_or_else(|| panic!("no caret line for `{expr}`:\n{err}"));
    assert!(caret_at > 0, "caret line comes first:\n{err}");
    let above = lines[caret_at - 1];
    let start = above
        .find(&shown)
        .unwrap_or_else(|| panic!("the line above the caret does not show `{expr}`:\n{err}"));
    let start_chars = above[..start].chars().count();
    let caret_chars = lines[caret_at].chars().position(|c| c == '^').unwrap();
    assert!(
        caret_chars >= start_chars,
        "caret left of the expression for `{expr}`:\n{err}"
    );
    caret_chars - start_chars
}

/// Asserts `expr` is rejected with `phrase` in the message and a caret under one of
/// `columns` (0-based characters into `expr`; one past the end means "at the end").
fn bad_expression(expr: &str, phrase: &str, columns: &[usize]) {
    let err = bad(&[expr]);
    assert!(
        err.contains(phrase),
        "`{expr}`: stderr should mention `{phrase}`:\n{err}"
    );
    let col = caret_column(&err, expr);
    assert!(
        columns.contains(&col),
        "`{expr}`: caret under column {col}, expected one of {columns:?}:\n{err}"
    );
}

#[test]
fn bad_expressions_point_at_the_problem() {
    bad_expression("x+", "missing operand", &[2]);
    bad_expression("2x", "*", &[1]);
    bad_expression("sin(x", "parenthes", &[3, 5]);
    bad_expression("x)", "parenthes", &[1]);
    bad_expression("log(x)", "log", &[0]);
    bad_expression("atan2(x)", "atan2", &[0, 5]);
    bad_expression("x+y", "`y`", &[2]);
    bad_expression("x + q", "`q`", &[4]);
    bad_expression("sin(x) + foo(z)", "foo", &[9]);
    bad_expression("x +* z", "*", &[3]);
    bad_expression("x z", "*", &[2]);
}

#[test]
fn expression_caret_counts_characters_as_typed() {
    // Leading blanks and a `y =` prefix are part of what was typed: the caret still
    // points into the expression as shown.
    bad_expression("  x + q", "`q`", &[6]);
    bad_expression("y = x + q", "`q`", &[8]);
    // A tab is shown as one space.
    bad_expression("x\t+ q", "`q`", &[4]);
    // Columns count characters, not bytes.
    bad_expression("x + ä", "ä", &[4]);
    bad_expression("ä + q", "ä", &[0]);
}

#[test]
fn blank_expressions_are_errors_not_panics() {
    for expr in ["", "   ", "y =", "y=", "\t"] {
        let err = bad(&[expr]);
        assert!(err.contains("empty"), "`{expr}`: {err}");
    }
}

#[test]
fn bad_ranges() {
    for flag in ["--x-range", "--z-range"] {
        bad_with(&["x", flag, "3:-3"], &[flag, "reversed"]);
        bad_with(&["x", flag, "1:1"], &[flag, "zero width"]);
        bad_with(&["x", flag, "a:b"], &[flag, "not a number"]);
        bad_with(&["x", flag, "nan:1"], &[flag, "finite"]);
        bad_with(&["x", flag, "1:inf"], &[flag, "finite"]);
        bad_with(&["x", flag, "1"], &[flag, "MIN:MAX"]);
    }
}

#[test]
fn bad_grids() {
    bad_with(&["x", "--grid", "1x5"], &["--grid", "at least 2"]);
    bad_with(&["x", "--grid", "5x1"], &["--grid", "at least 2"]);
    bad_with(&["x", "--grid", "0"], &["--grid", "at least 2"]);
    bad_with(&["x", "--grid", "ten"], &["--grid", "ten"]);
    bad_with(&["x", "--grid", "1000000x1000000"], &["--grid", "memory"]);
}

#[test]
fn bad_views_pages_and_formats() {
    bad_with(&["x", "--view", "0,91"], &["--view", "elevation"]);
    bad_with(&["x", "--view", "0,-91"], &["--view", "elevation"]);
    bad_with(&["x", "--view", "30"], &["--view", "AZ,EL"]);
    bad_with(&["x", "--page", "0x10"], &["--page", "area"]);
    bad_with(&["x", "--page", "B7"], &["--page", "B7"]);
    bad_with(&["x", "-f", "pdf"], &["--format", "pdf"]);
    bad_with(&["x", "--format", "pdf"], &["--format", "pdf"]);
}

#[test]
fn undefined_everywhere_is_bad_input() {
    bad_with(&["sqrt(-1)"], &["undefined"]);
}

// ---------------------------------------------------------------------------------------
// Good input
// ---------------------------------------------------------------------------------------

#[test]
fn leading_minus_values_need_no_double_dash() {
    let svg = ok(&["-x^2+z", "--x-range", "-3:3", "--view", "-40,-20"]);
    assert!(svg.starts_with("<svg"), "{svg}");
    // The expression may also come after the options.
    ok(&["--view", "-40,-20", "-x^2+z"]);
    ok(&["-x", "--x-range=-3:3"]);

    let v = json(&ok(&["x", "--z-range", "-1e-12:2e-12", "-f", "json"]));
    assert_eq!(v["domain"]["z"][0].as_f64(), Some(-1e-12));
    assert_eq!(v["domain"]["z"][1].as_f64(), Some(2e-12));
}

#[test]
fn a_successful_plot_is_quiet_on_stderr() {
    // Notes are for when the program decides something on the user's behalf (a pole);
    // a plain plot writes nothing but the drawing.
    let out = run(&["sin(x)*cos(z)", "--grid", "8"]);
    assert_eq!(out.status.code(), Some(0));
    assert_eq!(stderr_of(&out), "", "unexpected output on stderr");
}

#[test]
fn stdout_by_default_and_with_dash() {
    let dir = TempDir::new("stdout");
    let args = ["exp(-(x^2+z^2))", "--grid", "7"];
    let plain = run_in(Some(dir.path()), &args);
    let dash = run_in(
        Some(dir.path()),
        &["exp(-(x^2+z^2))", "--grid", "7", "-o", "-"],
    );
    assert_eq!(plain.status.code(), Some(0));
    assert_eq!(dash.status.code(), Some(0));
    assert!(plain.stdout.starts_with(b"<svg"));
    assert_eq!(plain.stdout, dash.stdout, "`-o -` differs from no -o");
    // `-` is standard output, not a file called `-`.
    assert!(dir.names().is_empty(), "files written: {:?}", dir.names());
}

#[test]
fn format_from_extension_and_override() {
    let dir = TempDir::new("formats");
    let base = ["sin(x)*cos(z)", "--grid", "6"];
    let write = |name: &str, extra: &[&str]| -> String {
        let mut args: Vec<&str> = base.to_vec();
        args.extend_from_slice(extra);
        args.push("-o");
        args.push(name);
        let out = run_in(Some(dir.path()), &args);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}: {}",
            shown(&args),
            stderr_of(&out)
        );
        assert!(out.stdout.is_empty(), "-o {name} also wrote to stdout");
        std::fs::read_to_string(dir.join(name)).expect("output file not written")
    };

    assert!(write("f.svg", &[]).starts_with("<svg"));
    assert!(write("f.hpgl", &[]).starts_with("IN;"));
    assert!(write("f.plt", &[]).starts_with("IN;"));
    assert!(write("F.HPGL", &[]).starts_with("IN;"));
    json(&write("f.json", &[]));
    assert!(write("f.txt", &[]).starts_with("<svg"));
    assert!(write("noext", &[]).starts_with("<svg"));

    // -f wins over the extension.
    json(&write("x.out", &["-f", "json"]));
    assert!(write("y.svg", &["-f", "hpgl"]).starts_with("IN;"));
    assert!(write("z.json", &["-f", "svg"]).starts_with("<svg"));

    // -f applies to standard output too.
    assert!(ok(&["x*z", "--grid", "4", "-f", "hpgl"]).starts_with("IN;"));
    json(&ok(&["x*z", "--grid", "4", "-f", "json", "-o", "-"]));
    dir.assert_no_temporaries("after successful writes");
}

// ---------------------------------------------------------------------------------------
// Output file safety
// ---------------------------------------------------------------------------------------

#[test]
fn failed_run_leaves_existing_output_untouched() {
    let dir = TempDir::new("untouched");
    let file = dir.join("existing.svg");
    let original = b"precious bytes, not an SVG\n".to_vec();
    std::fs::write(&file, &original).unwrap();
    let path = file.to_str().unwrap();

    let failures: [&[&str]; 5] = [
        // The expression fails to parse.
        &["x+", "-o", path],
        // A setting is rejected by the command line parser.
        &["x", "--x-range", "3:-3", "-o", path],
        // A setting is rejected by the pipeline.
        &["x", "--margin", "200", "-o", path],
        // The expression is undefined everywhere: fails after parsing, while plotting.
        &["sqrt(-1)", "-o", path],
        &["x", "--grid", "1x5", "-o", path],
    ];
    for args in failures {
        bad(args);
        assert_eq!(
            std::fs::read(&file).unwrap(),
            original,
            "{} changed the existing file",
            shown(args)
        );
        dir.assert_no_temporaries(&shown(args));
    }
    assert_eq!(dir.names(), ["existing.svg"]);
}

#[test]
fn successful_run_replaces_the_file_and_leaves_no_temporaries() {
    let dir = TempDir::new("replace");
    let file = dir.join("plot.svg");
    std::fs::write(&file, "old").unwrap();
    let out = run_in(Some(dir.path()), &["x*z", "--grid", "5", "-o", "plot.svg"]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr_of(&out));
    let written = std::fs::read_to_string(&file).unwrap();
    assert!(written.starts_with("<svg") && written.ends_with("</svg>\n"));
    assert_eq!(dir.names(), ["plot.svg"]);
}

#[test]
fn output_into_a_missing_directory() {
    let dir = TempDir::new("missing-dir");
    let target = dir.join("no/such/dir/plot.svg");
    let out = run(&["x*z", "--grid", "5", "-o", target.to_str().unwrap()]);
    let err = stderr_of(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains("error:"), "{err}");
    assert!(
        err.contains(target.to_str().unwrap()),
        "message should name {}:\n{err}",
        target.display()
    );
    assert!(!dir.join("no").exists(), "directories were created");
    assert!(dir.names().is_empty(), "{:?}", dir.names());
}

#[test]
fn output_onto_a_directory() {
    let dir = TempDir::new("onto-dir");
    let sub = dir.join("sub");
    std::fs::create_dir(&sub).unwrap();
    std::fs::write(sub.join("keep"), "keep").unwrap();
    let out = run(&["x*z", "--grid", "5", "-o", sub.to_str().unwrap()]);
    let err = stderr_of(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains(sub.to_str().unwrap()), "{err}");
    assert!(sub.is_dir());
    assert_eq!(std::fs::read_to_string(sub.join("keep")).unwrap(), "keep");
    dir.assert_no_temporaries("after writing onto a directory");
}

#[test]
#[cfg(target_os = "linux")]
fn full_standard_output_is_an_error_not_a_panic() {
    let full = std::fs::OpenOptions::new().write(true).open("/dev/full");
    let Ok(full) = full else { return };
    let out = Command::new(env!("CARGO_BIN_EXE_horizon"))
        .args(["sin(x)*cos(z)", "--grid", "20"])
        .stdout(full)
        .output()
        .unwrap();
    let err = stderr_of(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.starts_with("error:"), "{err}");
    assert!(err.contains("standard output"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// Standard error that cannot be written (full, or a pipe whose reader has gone, as in
/// `horizon … --stats 2>&1 | head -1`) loses the messages, nothing else: a plot still
/// writes its file and exits 0, bad input still exits 2. (`eprintln!` panicked there:
/// exit 101.)
#[test]
#[cfg(target_os = "linux")]
fn unwritable_standard_error_changes_no_exit_code() {
    use std::process::Stdio;
    let dir = TempDir::new("stderr-full");
    let file = dir.join("plot.svg");
    let plot = [
        "1/(x^2+z^2)",
        "--grid",
        "21",
        "--stats",
        "-o",
        file.to_str().unwrap(),
    ];
    let full = || std::fs::OpenOptions::new().write(true).open("/dev/full");
    let Ok(stderr) = full() else { return };
    let status = Command::new(env!("CARGO_BIN_EXE_horizon"))
        .args(plot)
        .stderr(stderr)
        .status()
        .unwrap();
    assert_eq!(status.code(), Some(0), "{} with stderr full", shown(&plot));
    let svg = std::fs::read_to_string(&file).expect("the plot is written");
    assert!(svg.contains("<path"), "{svg}");
    std::fs::remove_file(&file).unwrap();

    // A pipe closed by its reader before the plot says anything.
    let mut child = Command::new(env!("CARGO_BIN_EXE_horizon"))
        .args(plot)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stderr.take());
    let status = child.wait().unwrap();
    assert_eq!(
        status.code(),
        Some(0),
        "{} with stderr closed",
        shown(&plot)
    );
    assert!(file.exists(), "the plot is written");

    let bad_args = ["sin(x", "--grid", "20"];
    let status = Command::new(env!("CARGO_BIN_EXE_horizon"))
        .args(bad_args)
        .stderr(full().unwrap())
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert_eq!(
        status.code(),
        Some(2),
        "{} with stderr full",
        shown(&bad_args)
    );
}

// ---------------------------------------------------------------------------------------
// Determinism
// ---------------------------------------------------------------------------------------

#[test]
fn same_input_same_bytes() {
    for format in ["svg", "hpgl", "json"] {
        let args = [
            "sin(x)*cos(z) + 0.3*exp(-(x^2+z^2))",
            "--grid",
            "17x13",
            "--view",
            "35,25",
            "-f",
            format,
        ];
        let a = run(&args);
        let b = run(&args);
        assert_eq!(a.status.code(), Some(0), "{}", stderr_of(&a));
        assert!(!a.stdout.is_empty());
        assert!(a.stdout == b.stdout, "{format}: two runs differ");
    }
}

/// A plot large enough that the hidden-line stage cuts the page into stripes
/// (`scene::SPLIT_POINTS`): the same bytes with one thread, where the stripes' engines
/// take turns, as with several, which share them out, and with the hidden lines too.
#[test]
fn a_cut_page_draws_the_same_whatever_the_threads() {
    let grid = "400x360";
    let (n, m) = (400, 360);
    assert!(n * m + n * (m - 1) + m * (n - 1) >= horizon::scene::SPLIT_POINTS);
    for extra in [&[][..], &["--hidden", "dashed"][..]] {
        let mut args = vec!["sin(2*x)*cos(z)", "--grid", grid, "--view", "40,35"];
        args.extend_from_slice(extra);
        let with = |threads: &str| {
            let out = Command::new(env!("CARGO_BIN_EXE_horizon"))
                .args(&args)
                .env("RAYON_NUM_THREADS", threads)
                .output()
                .unwrap();
            assert_eq!(out.status.code(), Some(0), "{}", stderr_of(&out));
            out.stdout
        };
        let one = with("1");
        assert!(one.len() > 100_000, "a large drawing: {} bytes", one.len());
        assert!(one == with("2"), "{extra:?}: one thread and two differ");
        assert!(one == with("4"), "{extra:?}: one thread and four differ");
    }
}

/// A plot of 512² samples or more (the binary's `huge_pages::SAMPLES`) starts again with
/// glibc's huge pages asked for, where the kernel gives them only to those who ask: the
/// same bytes as without, and `--stats` says which way it ran. A smaller plot, and a user's
/// own `glibc.malloc.hugetlb=0`, are left alone.
#[test]
fn huge_pages_change_the_time_of_a_large_plot_not_its_bytes() {
    let plot = |grid: &str, tunables: Option<&str>| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_horizon"));
        cmd.args([
            "sin(x)*cos(z)",
            "--grid",
            grid,
            "--view",
            "30,30",
            "--stats",
        ]);
        match tunables {
            Some(t) => cmd.env("GLIBC_TUNABLES", t),
            None => cmd.env_remove("GLIBC_TUNABLES"),
        };
        let out = cmd.output().unwrap();
        let err = stderr_of(&out);
        assert_eq!(out.status.code(), Some(0), "grid {grid}: {err}");
        let asked = match err
            .lines()
            .find_map(|l| l.strip_prefix("huge pages asked of glibc: "))
        {
            Some("yes") => true,
            Some("no") => false,
            other => panic!("grid {grid}: no huge pages line ({other:?}) in --stats:\n{err}"),
        };
        (out.stdout, asked)
    };
    let asks = cfg!(all(target_os = "linux", target_env = "gnu"))
        && std::fs::read_to_string("/sys/kernel/mm/transparent_hugepage/enabled")
            .is_ok_and(|m| m.split_whitespace().any(|w| w == "[madvise]"));
    let (large, asked) = plot("512", None);
    assert_eq!(
        asked, asks,
        "512²: huge pages asked for where the kernel needs asking"
    );
    let (plain, asked) = plot("512", Some("glibc.malloc.hugetlb=0"));
    assert!(!asked, "the user's hugetlb=0 stands");
    assert!(
        large.len() > 500_000,
        "a large drawing: {} bytes",
        large.len()
    );
    assert!(
        large == plain,
        "with huge pages and without, the bytes differ"
    );
    let (_, asked) = plot("512x511", None);
    assert!(!asked, "a plot under 512² samples is not started again");
}

/// A plot started again for huge pages keeps its name (started through `/proc/self/exe`,
/// the kernel would call it `exe`): `ps`, `top` and `pkill horizon` find it. Read while
/// the plot waits for its reader, which has taken only the start of the drawing.
#[test]
fn a_plot_started_again_keeps_its_name() {
    use std::io::Read;
    let asks = cfg!(all(target_os = "linux", target_env = "gnu"))
        && std::fs::read_to_string("/sys/kernel/mm/transparent_hugepage/enabled")
            .is_ok_and(|m| m.split_whitespace().any(|w| w == "[madvise]"));
    if !asks {
        eprintln!("no restart for huge pages on this system: nothing to check");
        return;
    }
    let mut child = Command::new(env!("CARGO_BIN_EXE_horizon"))
        .args(["sin(x)*cos(z)", "--grid", "512"])
        .env_remove("GLIBC_TUNABLES")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = child.stdout.take().unwrap();
    // The drawing (about 1 MB) starts after the restart, and fills the pipe long before
    // it ends: the plot is alive, started again, while this reads its name.
    let mut start = [0u8; 16];
    stdout.read_exact(&mut start).unwrap();
    let comm = std::fs::read_to_string(format!("/proc/{}/comm", child.id())).unwrap();
    let mut rest = Vec::new();
    stdout.read_to_end(&mut rest).unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", stderr_of(&out));
    assert!(
        rest.len() > 500_000,
        "a large drawing: {} bytes",
        rest.len()
    );
    assert_eq!(comm.trim_end(), "horizon", "the process's name");
}

#[test]
fn same_bytes_to_file_and_stdout() {
    let dir = TempDir::new("file-vs-stdout");
    for (name, format) in [("a.svg", "svg"), ("a.hpgl", "hpgl"), ("a.json", "json")] {
        let stdout = run(&["x*z", "--grid", "9", "-f", format]).stdout;
        let out = run_in(Some(dir.path()), &["x*z", "--grid", "9", "-o", name]);
        assert_eq!(out.status.code(), Some(0), "{}", stderr_of(&out));
        assert_eq!(std::fs::read(dir.join(name)).unwrap(), stdout, "{name}");
    }
}

// ---------------------------------------------------------------------------------------
// SVG
// ---------------------------------------------------------------------------------------

/// Checks the page attributes and that every path point is finite and on the page.
fn check_svg(svg: &str, width: &str, height: &str, pen: &str) -> Vec<Vec<(f64, f64)>> {
    assert!(svg.starts_with("<svg"), "{svg}");
    assert!(svg.trim_end().ends_with("</svg>"));
    assert_eq!(svg_root_attr(svg, "width"), format!("{width}mm"));
    assert_eq!(svg_root_attr(svg, "height"), format!("{height}mm"));
    assert_eq!(
        svg_root_attr(svg, "viewBox"),
        format!("0 0 {width} {height}")
    );
    let widths: BTreeSet<&str> = svg
        .split("stroke-width=\"")
        .skip(1)
        .map(|r| &r[..r.find('"').unwrap()])
        .collect();
    assert_eq!(widths, BTreeSet::from([pen]), "stroke-width");
    let (w, h): (f64, f64) = (width.parse().unwrap(), height.parse().unwrap());
    let paths: Vec<Vec<(f64, f64)>> = svg_path_data(svg).into_iter().map(svg_points).collect();
    assert!(!paths.is_empty(), "no paths");
    for p in &paths {
        assert!(p.len() >= 2, "a path of fewer than 2 points");
        for &(x, y) in p {
            assert!(x.is_finite() && y.is_finite());
            assert!(
                (0.0..=w).contains(&x) && (0.0..=h).contains(&y),
                "({x}, {y}) off the {w}x{h} page"
            );
        }
    }
    assert!(!svg.contains("NaN") && !svg.contains("inf"));
    paths
}

#[test]
fn svg_default_page_is_a4() {
    let svg = ok(&["sin(x)*cos(z)", "--grid", "12"]);
    check_svg(&svg, "210", "297", "0.3");
}

#[test]
fn svg_named_and_custom_pages() {
    check_svg(
        &ok(&["sin(x)*cos(z)", "--grid", "10", "--page", "A3"]),
        "297",
        "420",
        "0.3",
    );
    check_svg(
        &ok(&["sin(x)*cos(z)", "--grid", "10", "--page", "a5"]),
        "148",
        "210",
        "0.3",
    );
    check_svg(
        &ok(&["sin(x)*cos(z)", "--grid", "10", "--page", "letter"]),
        "215.9",
        "279.4",
        "0.3",
    );
    check_svg(
        &ok(&["sin(x)*cos(z)", "--grid", "10", "--page", "100x50"]),
        "100",
        "50",
        "0.3",
    );
}

#[test]
fn svg_stroke_width_is_the_pen_width() {
    for pen in ["0.5", "0.1", "1.25"] {
        let svg = ok(&["x*z", "--grid", "6", "--pen-width", pen]);
        check_svg(&svg, "210", "297", pen);
    }
}

#[test]
fn drawing_stays_inside_the_margins() {
    // The margin is a promise to the plotter: nothing is drawn in it. SVG rounds to
    // 0.001 mm.
    let eps = 0.0011;
    for (expr, view, margin, page, w, h) in [
        ("sin(x)*cos(z)", "30,30", "10", "A4", 210.0, 297.0),
        ("sin(3*x)*cos(2*z)", "120,60", "25", "A4", 210.0, 297.0),
        ("exp(-(x^2+z^2))", "-40,-20", "5", "100x50", 100.0, 50.0),
        ("x*z", "0,0", "0", "A5", 148.0, 210.0),
    ] {
        let args = [
            expr, "--grid", "9", "--view", view, "--margin", margin, "--page", page,
        ];
        let svg = ok(&args);
        let m: f64 = margin.parse().unwrap();
        for p in svg_path_data(&svg).into_iter().map(svg_points) {
            for (x, y) in p {
                assert!(
                    x >= m - eps && x <= w - m + eps && y >= m - eps && y <= h - m + eps,
                    "{}: ({x}, {y}) in the {m} mm margin",
                    shown(&args)
                );
            }
        }
    }
}

#[test]
fn a_pole_between_samples_does_not_collapse_the_drawing() {
    // 1/x on an even grid never samples x = 0 but diverges between the two middle
    // samples. The drawing must still use the page, not shrink to a line.
    let v = json(&ok(&["1/x", "--grid", "10", "-f", "json"]));
    let pts = json_points(&v);
    assert!(!pts.is_empty());
    let (lo, hi) = pts.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
        (lo.min(p.0), hi.max(p.0))
    });
    assert!(
        hi - lo > 100.0,
        "the drawing spans only {:.3} mm across the page (X {lo}..{hi})",
        hi - lo
    );
}

// ---------------------------------------------------------------------------------------
// HPGL
// ---------------------------------------------------------------------------------------

fn check_hpgl(hpgl: &str, width_mm: f64, height_mm: f64) {
    let lines: Vec<&str> = hpgl.lines().collect();
    assert!(lines.len() >= 4, "{hpgl}");
    assert_eq!(lines[0], "IN;");
    assert!(lines.contains(&"SP1;"), "no SP1;");
    assert_eq!(&lines[lines.len() - 2..], ["PU;", "SP0;"], "ending");
    assert!(hpgl.ends_with('\n'));
    let (max_x, max_y) = (
        (width_mm * 40.0).round() as i64,
        (height_mm * 40.0).round() as i64,
    );
    let mut moves = 0;
    for line in &lines {
        let body = line
            .strip_suffix(';')
            .unwrap_or_else(|| panic!("`{line}` does not end with ;"));
        let (cmd, args) = body.split_at(2.min(body.len()));
        match cmd {
            "IN" | "SP" => continue,
            "PU" | "PD" => {}
            _ => panic!("unexpected HPGL instruction `{line}`"),
        }
        if args.is_empty() {
            continue;
        }
        moves += 1;
        let numbers: Vec<i64> = args
            .split(',')
            .map(|s| {
                s.parse::<i64>()
                    .unwrap_or_else(|_| panic!("`{s}` in `{line}` is not an integer"))
            })
            .collect();
        assert!(
            numbers.len().is_multiple_of(2),
            "odd coordinate count in `{line}`"
        );
        for c in numbers.chunks(2) {
            assert!(
                (0..=max_x).contains(&c[0]) && (0..=max_y).contains(&c[1]),
                "({}, {}) in `{line}` off the {max_x}x{max_y} plotter page",
                c[0],
                c[1]
            );
        }
    }
    assert!(moves > 0, "no pen moves");
}

#[test]
fn hpgl_sanity() {
    check_hpgl(
        &ok(&["sin(x)*cos(z)", "--grid", "12", "-f", "hpgl"]),
        210.0,
        297.0,
    );
    check_hpgl(
        &ok(&[
            "exp(-(x^2+z^2))",
            "--grid",
            "9",
            "-f",
            "hpgl",
            "--page",
            "100x50",
        ]),
        100.0,
        50.0,
    );
    check_hpgl(
        &ok(&[
            "x*z", "--grid", "7", "-f", "hpgl", "--page", "A3", "--view", "-40,-20",
        ]),
        297.0,
        420.0,
    );
}

// ---------------------------------------------------------------------------------------
// JSON
// ---------------------------------------------------------------------------------------

#[test]
fn json_structure() {
    let text = ok(&[
        "y = sin(x)*cos(z)",
        "--x-range",
        "-2:1.5",
        "--z-range",
        "-1:4",
        "--grid",
        "9x7",
        "-f",
        "json",
    ]);
    let v = json(&text);
    assert_eq!(v["expression"], "sin(x)*cos(z)");
    let pair = |v: &Value| -> Vec<f64> {
        let a = v.as_array().expect("domain entry is no array");
        a.iter()
            .map(|n| n.as_f64().expect("not a number"))
            .collect()
    };
    assert_eq!(pair(&v["domain"]["x"]), [-2.0, 1.5]);
    assert_eq!(pair(&v["domain"]["z"]), [-1.0, 4.0]);
    projection(&v);
    let paths = v["paths"].as_array().unwrap();
    assert!(!paths.is_empty());
    let mut families = BTreeSet::new();
    for p in paths {
        let family = p["family"].as_str().expect("family is no string");
        families.insert(family.to_string());
        let at = p["at"].as_f64().expect("at is no number");
        let (lo, hi) = match family {
            // An x-line has constant z, a z-line constant x.
            "x" => (-1.0, 4.0),
            "z" => (-2.0, 1.5),
            other => panic!("unknown family {other}"),
        };
        assert!(
            at >= lo - 1e-12 && at <= hi + 1e-12,
            "{family}-line at {at} outside its range"
        );
        let points = p["points"].as_array().unwrap();
        assert!(points.len() >= 2, "path with {} points", points.len());
        for q in points {
            let q = q.as_array().unwrap();
            assert_eq!(q.len(), 2);
            let (x, y) = (q[0].as_f64().unwrap(), q[1].as_f64().unwrap());
            assert!((0.0..=210.0).contains(&x) && (0.0..=297.0).contains(&y));
        }
    }
    assert_eq!(families, BTreeSet::from(["x".to_string(), "z".to_string()]));
}

#[test]
fn json_lines_selects_the_family() {
    for (lines, want) in [("x", "x"), ("z", "z")] {
        let v = json(&ok(&[
            "sin(x)*cos(z)",
            "--grid",
            "8",
            "--lines",
            lines,
            "-f",
            "json",
        ]));
        let paths = v["paths"].as_array().unwrap();
        assert!(!paths.is_empty());
        for p in paths {
            assert_eq!(p["family"], want, "--lines {lines}");
        }
    }
}

/// Asserts every grid vertex of the x-line at `z` projects (by the JSON's own projection)
/// within 1e-6 mm of a point of a drawn path of that line.
fn assert_vertices_drawn(v: &Value, xs: &[f64], z: f64, f: impl Fn(f64, f64) -> f64) {
    let m = projection(v);
    let line: Vec<(f64, f64)> = v["paths"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["family"] == "x" && (p["at"].as_f64().unwrap() - z).abs() < 1e-9)
        .flat_map(|p| p["points"].as_array().unwrap())
        .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
        .collect();
    assert!(!line.is_empty(), "the x-line at z = {z} is not drawn");
    for &x in xs {
        let page = project(&m, x, f(x, z), z);
        let nearest = line
            .iter()
            .map(|&q| distance(q, page))
            .fold(f64::INFINITY, f64::min);
        assert!(
            nearest <= 1e-6,
            "vertex ({x}, {z}) projects to {page:?}, {nearest} mm from the nearest drawn point"
        );
    }
}

#[test]
fn json_projection_reproduces_the_front_line() {
    // At 30,30 the x-line with the smallest z is in front and fully visible; the surface
    // rises away from the viewer so nothing can hide it.
    let v = json(&ok(&[
        "cos(x) + z/3",
        "--grid",
        "7x5",
        "--view",
        "30,30",
        "--lines",
        "x",
        "-f",
        "json",
    ]));
    let xs = linspace(-3.0, 3.0, 7);
    let front: Vec<&Value> = v["paths"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["at"].as_f64() == Some(-3.0))
        .collect();
    assert_eq!(front.len(), 1, "the front line is drawn in one piece");
    assert_vertices_drawn(&v, &xs, -3.0, |x, z| x.cos() + z / 3.0);
    // Its ends are the path's ends.
    let m = projection(&v);
    let points = front[0]["points"].as_array().unwrap();
    let point = |q: &Value| (q[0].as_f64().unwrap(), q[1].as_f64().unwrap());
    let first = point(&points[0]);
    let last = point(points.last().unwrap());
    let a = project(&m, -3.0, (-3.0f64).cos() - 1.0, -3.0);
    let b = project(&m, 3.0, 3.0f64.cos() - 1.0, -3.0);
    assert!(
        (distance(first, a) <= 1e-6 && distance(last, b) <= 1e-6)
            || (distance(first, b) <= 1e-6 && distance(last, a) <= 1e-6),
        "ends {first:?} {last:?}, expected {a:?} and {b:?}"
    );
}

#[test]
fn json_projection_straight_down_shows_every_vertex() {
    // y = 0 seen from straight above: nothing is hidden, every grid vertex is drawn.
    let v = json(&ok(&[
        "0",
        "--x-range",
        "-2:2",
        "--z-range",
        "-1:1",
        "--grid",
        "5x4",
        "--view",
        "0,90",
        "-f",
        "json",
    ]));
    let m = projection(&v);
    let pts = json_points(&v);
    for x in linspace(-2.0, 2.0, 5) {
        for z in linspace(-1.0, 1.0, 4) {
            let page = project(&m, x, 0.0, z);
            let nearest = pts
                .iter()
                .map(|&q| distance(q, page))
                .fold(f64::INFINITY, f64::min);
            assert!(
                nearest <= 1e-6,
                "vertex ({x}, 0, {z}) → {page:?} is {nearest} mm from every drawn point"
            );
        }
    }
    for z in linspace(-1.0, 1.0, 4) {
        assert_vertices_drawn(&v, &linspace(-2.0, 2.0, 5), z, |_, _| 0.0);
    }
}

#[test]
fn runs_of_one_line_that_meet_are_one_path() {
    // "Runs of one curve that meet end to end become one path": a pen plotter should not
    // lift the pen only to put it down where it already is. Diagonal azimuths (45, 135)
    // split both families into pieces across strips.
    for (expr, grid, view) in [
        ("x*z", "4", "45,15"),
        ("x*z", "10", "45,15"),
        ("x*z", "10", "135,30"),
        ("sin(x)*cos(z)", "10", "30,30"),
        ("sin(x)*cos(z)", "10", "45,30"),
    ] {
        let args = [expr, "--grid", grid, "--view", view, "-f", "json"];
        let v = json(&ok(&args));
        let mut last_end: std::collections::HashMap<(String, u64), (f64, f64)> = Default::default();
        let mut unjoined = Vec::new();
        for p in v["paths"].as_array().unwrap() {
            let key = (
                p["family"].as_str().unwrap().to_string(),
                p["at"].as_f64().unwrap().to_bits(),
            );
            let points = p["points"].as_array().unwrap();
            let pt = |q: &Value| (q[0].as_f64().unwrap(), q[1].as_f64().unwrap());
            let (first, last) = (pt(&points[0]), pt(points.last().unwrap()));
            if let Some(&end) = last_end.get(&key) {
                if distance(end, first) <= 1e-6 {
                    unjoined.push(format!(
                        "{}-line at {}: a path ends and the next starts at {first:?}",
                        key.0, p["at"]
                    ));
                }
            }
            last_end.insert(key, last);
        }
        assert!(
            unjoined.is_empty(),
            "{}: {} runs meet end to end but are separate paths, e.g.\n{}",
            shown(&args),
            unjoined.len(),
            unjoined[..unjoined.len().min(5)].join("\n")
        );
    }
}

// ---------------------------------------------------------------------------------------
// Help
// ---------------------------------------------------------------------------------------

#[test]
fn help_documents_defaults_and_view_convention() {
    let out = run(&["--help"]);
    assert_eq!(out.status.code(), Some(0));
    let help = stdout_of(&out);
    for default in ["[default: -3:3]", "[default: 40]", "[default: 30,30]"] {
        assert!(help.contains(default), "--help lacks `{default}`:\n{help}");
    }
    assert_eq!(help.matches("[default: -3:3]").count(), 2, "x and z ranges");
    // The view convention: where azimuth 0 looks from, and what elevation means.
    let lower = help.to_lowercase();
    for phrase in ["azimuth 0", "elevation", "straight down"] {
        assert!(
            lower.contains(phrase),
            "--help does not explain the view convention (`{phrase}` missing):\n{help}"
        );
    }
}

#[test]
fn short_help_and_version() {
    let out = run(&["-h"]);
    assert_eq!(out.status.code(), Some(0));
    assert!(stdout_of(&out).contains("--view"));
    let out = run(&["--version"]);
    assert_eq!(out.status.code(), Some(0));
    assert!(stdout_of(&out).starts_with("horizon "));
}

#[test]
fn missing_expression_is_bad_input() {
    bad_with(&[] as &[&str], &["EXPR"]);
}
