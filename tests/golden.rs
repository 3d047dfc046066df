//! Golden-file tests: the binary's exact output for a few small plots, compared with the
//! files in `tests/golden/`.
//!
//! On a mismatch the test prints where the output first differs, line by line with
//! context, and fails. To accept a deliberate change, run with `HORIZON_BLESS=1`: the
//! golden files are rewritten and the tests STILL FAIL ("golden files regenerated; rerun
//! without HORIZON_BLESS"), so a regenerated golden never passes silently. Inspect the new
//! files (e.g. `git diff tests/golden`, or render an SVG with
//! `rsvg-convert -w 600 -b white f.svg -o f.png`), then rerun without the variable.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::Command;

/// Lines of unchanged context shown before the first difference.
const CONTEXT: usize = 3;
/// Differing lines shown at most.
const SHOWN_DIFFERENCES: usize = 8;
/// Characters of a line shown at most (SVG paths and JSON lines can be long).
const LINE_CHARS: usize = 160;

fn golden_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("golden")
        .join(name)
}

fn blessing() -> bool {
    std::env::var("HORIZON_BLESS").is_ok_and(|v| v == "1")
}

/// Runs the binary with `args` and returns its standard output.
fn render(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_horizon"))
        .args(args)
        .output()
        .expect("cannot start the horizon binary");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && !err.contains("panicked"),
        "horizon {args:?} failed ({:?}):\n{err}",
        out.status.code()
    );
    String::from_utf8(out.stdout).expect("output is not UTF-8")
}

/// `line`, cut to [`LINE_CHARS`] characters around column `around`.
fn clip(line: &str, around: usize) -> String {
    let chars: Vec<char> = line.chars().collect();
    if chars.len() <= LINE_CHARS {
        return line.to_string();
    }
    let start = around
        .saturating_sub(LINE_CHARS / 4)
        .min(chars.len() - LINE_CHARS);
    let end = start + LINE_CHARS;
    let mut s = String::new();
    if start > 0 {
        s.push('…');
    }
    s.extend(&chars[start..end]);
    if end < chars.len() {
        s.push('…');
    }
    s
}

/// The first column (in characters) where `a` and `b` differ.
fn first_column(a: &str, b: &str) -> usize {
    a.chars().zip(b.chars()).take_while(|(x, y)| x == y).count()
}

/// A character for a message, or "the end of the line".
fn describe(c: Option<char>) -> String {
    c.map_or("the end of the line".to_string(), |c| format!("{c:?}"))
}

/// Line `i` of `lines`, if there is one.
fn line<'a>(lines: &[&'a str], i: usize) -> Option<&'a str> {
    lines.get(i).copied()
}

/// A readable report of how `actual` differs from `expected`: line counts, the first
/// differing line and column, a few lines of context, then the differing lines (`-`
/// expected, `+` actual) with 1-based line numbers. `None` when they are equal.
fn diff(expected: &str, actual: &str) -> Option<String> {
    if expected == actual {
        return None;
    }
    let e: Vec<&str> = expected.split('\n').collect();
    let a: Vec<&str> = actual.split('\n').collect();
    let n = e.len().max(a.len());
    let first = (0..n)
        .find(|&i| line(&e, i) != line(&a, i))
        .expect("unequal texts differ in some line");
    let differing = (0..n).filter(|&i| line(&e, i) != line(&a, i)).count();

    let mut out = String::new();
    let _ = writeln!(
        out,
        "expected {} lines, got {}; {differing} lines differ, the first is line {}",
        e.len(),
        a.len(),
        first + 1
    );
    let column = match (line(&e, first), line(&a, first)) {
        (Some(x), Some(y)) => first_column(x, y),
        _ => 0,
    };
    if let (Some(x), Some(y)) = (line(&e, first), line(&a, first)) {
        let _ = writeln!(
            out,
            "line {} first differs at column {} (expected {}, got {})",
            first + 1,
            column + 1,
            describe(x.chars().nth(column)),
            describe(y.chars().nth(column))
        );
    }
    // The first few differing lines, each with CONTEXT unchanged lines around it; runs
    // of unchanged lines between them are elided.
    let shown: Vec<usize> = (first..n)
        .filter(|&i| line(&e, i) != line(&a, i))
        .take(SHOWN_DIFFERENCES)
        .collect();
    let mut printed_to = None::<usize>;
    for &d in &shown {
        let from = d.saturating_sub(CONTEXT);
        let from = printed_to.map_or(from, |p| from.max(p + 1));
        if printed_to.is_some_and(|p| from > p + 1) {
            let _ = writeln!(out, "  {:>5} | …", "");
        }
        let to = (d + CONTEXT).min(n - 1);
        for i in from..=to {
            let (x, y) = (line(&e, i), line(&a, i));
            if x == y {
                let _ = writeln!(out, "  {:>5} | {}", i + 1, clip(x.unwrap(), 0));
                continue;
            }
            let col = match (x, y) {
                (Some(x), Some(y)) => first_column(x, y),
                _ => 0,
            };
            let show = |l: Option<&str>| l.map_or("(no line)".to_string(), |l| clip(l, col));
            let _ = writeln!(out, "- {:>5} | {}", i + 1, show(x));
            let _ = writeln!(out, "+ {:>5} | {}", i + 1, show(y));
        }
        printed_to = Some(to);
    }
    // Differences inside the trailing context were printed too; count by what is left
    // past the last printed line.
    let rest = printed_to.map_or(0, |p| {
        (p + 1..n).filter(|&i| line(&e, i) != line(&a, i)).count()
    });
    if rest > 0 {
        let _ = writeln!(out, "… and {rest} more differing lines");
    }
    Some(out)
}

/// Compares the output of `args` with `tests/golden/<name>`, or rewrites the golden file
/// (and fails) when `HORIZON_BLESS=1`.
fn check(name: &str, args: &[&str]) {
    let actual = render(args);
    let path = golden_path(name);
    if blessing() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &actual)
            .unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
        panic!(
            "golden files regenerated; rerun without HORIZON_BLESS ({} written)",
            path.display()
        );
    }
    let expected = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "cannot read {} ({e}); create it with HORIZON_BLESS=1 cargo test --test golden",
            path.display()
        )
    });
    if let Some(report) = diff(&expected, &actual) {
        panic!(
            "output of `horizon {}` differs from {}:\n{report}\n\
             If the change is intended, regenerate with HORIZON_BLESS=1 and review the diff.",
            args.join(" "),
            path.display()
        );
    }
}

const BUMP: &[&str] = &["exp(-(x^2+z^2))", "--grid", "8", "--view", "30,30"];

fn with<'a>(base: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
    base.iter().chain(extra).copied().collect()
}

#[test]
fn bump_svg() {
    check("bump-8x8-30-30.svg", &with(BUMP, &["-f", "svg"]));
}

#[test]
fn bump_hpgl() {
    check("bump-8x8-30-30.hpgl", &with(BUMP, &["-f", "hpgl"]));
}

#[test]
fn bump_json() {
    check("bump-8x8-30-30.json", &with(BUMP, &["-f", "json"]));
}

#[test]
fn wave_lines_x_svg() {
    check(
        "wave-6x10-lines-x.svg",
        &[
            "sin(x)*cos(z)",
            "--grid",
            "6x10",
            "--lines",
            "x",
            "-f",
            "svg",
        ],
    );
}

#[test]
fn saddle_edge_on_svg() {
    check(
        "saddle-8x8-0-0.svg",
        &["x*z", "--grid", "8", "--view", "0,0", "-f", "svg"],
    );
}

#[test]
fn saddle_edge_on_json() {
    check(
        "saddle-8x8-0-0.json",
        &["x*z", "--grid", "8", "--view", "0,0", "-f", "json"],
    );
}

// The diff report itself.

#[test]
fn diff_reports_first_difference_with_context() {
    let expected = "a\nb\nc\nd\ne\nf\n";
    let actual = "a\nb\nc\nd\nE\nf\n";
    let report = diff(expected, actual).unwrap();
    assert!(
        report.contains("1 lines differ, the first is line 5"),
        "{report}"
    );
    assert!(report.contains("column 1"), "{report}");
    assert!(report.contains("      2 | b"), "{report}");
    assert!(
        !report.contains("      1 | a"),
        "context is 3 lines:\n{report}"
    );
    assert!(report.contains("-     5 | e"), "{report}");
    assert!(report.contains("+     5 | E"), "{report}");
    assert!(report.contains("      6 | f"), "{report}");
    assert_eq!(diff(expected, expected), None);

    // Far apart differences: unchanged lines between them are elided, and only a few
    // differences are listed.
    let expected: String = (0..100).map(|i| format!("line {i}\n")).collect();
    let actual: String = (0..100)
        .map(|i| {
            if i % 20 == 10 {
                format!("LINE {i}\n")
            } else {
                format!("line {i}\n")
            }
        })
        .collect();
    let report = diff(&expected, &actual).unwrap();
    assert!(
        report.contains("5 lines differ, the first is line 11"),
        "{report}"
    );
    assert!(report.contains("      8 | line 7"), "{report}");
    assert!(!report.contains("      7 | line 6"), "{report}");
    assert!(!report.contains("     20 | line 19"), "{report}");
    assert!(report.contains("+    31 | LINE 30"), "{report}");
    assert!(report.contains("…"), "{report}");
    let many: String = (0..100).map(|i| format!("LINE {i}\n")).collect();
    let report = diff(&expected, &many).unwrap();
    assert!(report.contains("… and 89 more differing lines"), "{report}");
}

#[test]
fn diff_reports_missing_lines_and_long_lines() {
    let report = diff("a\nb\n", "a\nb\nc\n").unwrap();
    assert!(report.contains("expected 3 lines, got 4"), "{report}");
    assert!(report.contains("(no line)"), "{report}");

    let long_a = "x".repeat(1000) + "A" + &"y".repeat(1000);
    let long_b = "x".repeat(1000) + "B" + &"y".repeat(1000);
    let report = diff(&long_a, &long_b).unwrap();
    assert!(report.contains("column 1001"), "{report}");
    assert!(report.contains('A') && report.contains('B'), "{report}");
    assert!(report.len() < 1000, "long lines are clipped:\n{report}");
}
