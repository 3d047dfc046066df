//! The checks behind the fuzz targets in `fuzz_targets/`.
//!
//! Each `check_*` takes the raw fuzzer input and panics (assert) if the library
//! misbehaves: the libFuzzer targets only call them, and `tests/regressions.rs` replays the
//! saved inputs in `regressions/<target>/` through the same functions with plain
//! `cargo test`, so a regression input reproduces without any fuzzing tool.

use arbitrary::{Result, Unstructured};
use glam::DVec2;
use horizon::drawing::Page;
use horizon::expr::Expression;
use horizon::grid::Refine;
use horizon::horizon::{Anchor, Horizon, Kind, PieceBuf};
use horizon::scene::{plot, Lines, Occlusion, Scene};
use horizon::view::View;

// ---------------------------------------------------------------------------------------
// Shared helpers

/// Values that tend to break numeric code.
pub const SPECIAL: &[f64] = &[
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    2.0,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::MAX,
    f64::MIN,
    1e308,
    -1e308,
    f64::MIN_POSITIVE,
    -f64::MIN_POSITIVE,
    5e-324,
    -5e-324,
    1e-300,
    1e12,
    -1e12,
    1e15,
    f64::EPSILON,
    std::f64::consts::PI,
    -3.0,
    3.0,
    100.0,
];

/// FNV-1a over the input: a cheap way to derive extra evaluation points from it.
fn fnv(data: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in data {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

static STRICT: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Strict mode: also fail on the known issues that the fuzz targets tolerate by default
/// so that they keep finding new ones (see `regressions/*/README.md`). On when
/// `HORIZON_FUZZ_STRICT` is set, or after `set_strict(true)` (the regression tests).
pub fn strict() -> bool {
    static ENV: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    STRICT.load(std::sync::atomic::Ordering::Relaxed)
        || *ENV.get_or_init(|| std::env::var_os("HORIZON_FUZZ_STRICT").is_some())
}

/// Turns strict mode on or off for this process.
pub fn set_strict(on: bool) {
    STRICT.store(on, std::sync::atomic::Ordering::Relaxed);
}

/// Bit-equal, or both NaN (NaN payloads and signs may differ).
fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

// ---------------------------------------------------------------------------------------
// expr

/// `expr`: bytes → text → [`Expression::parse`]; on success evaluates at fixed special
/// points and points derived from the input, and checks that `eval` and `eval_row` (over
/// rows long enough to span several blocks) agree bit for bit, and with meval's own
/// evaluation, its max/min given the rule for zero ties
/// (`horizon::expr::meval_with_zero_ties`), bit for bit too (or all are NaN). With meval's
/// own max/min the sign of a tie's zero carries on: `23/max(x, z/3)` at (−0, 0) is +inf
/// here and was −inf in meval (regressions/expr/meval-signed-zero-max-divided).
pub fn check_expr(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let Ok(expr) = Expression::parse(&text) else {
        return;
    };

    let mut seed = fnv(data);
    let mut xs: Vec<f64> = vec![
        0.0,
        -0.0,
        1.0,
        -1.0,
        1e308,
        -1e308,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        5e-324,
        0.5,
        -2.5,
        3.0,
    ];
    for k in 0..4 {
        let r = splitmix(&mut seed);
        xs.push(if k % 2 == 0 {
            f64::from_bits(r)
        } else {
            (r >> 11) as f64 / (1u64 << 53) as f64 * 20.0 - 10.0
        });
    }
    let zs: Vec<f64> = vec![
        0.0,
        1.0,
        -1.0,
        1e308,
        -1e308,
        f64::NAN,
        2.5,
        f64::from_bits(splitmix(&mut seed)),
    ];

    // meval as the oracle: Expression documents bit-identical results to meval's, its
    // max/min deciding zero ties as ours do.
    let oracle = horizon::expr::meval_with_zero_ties(expr.source());

    // A long row (crosses the 16..256 block boundaries of eval_row) and the short one.
    let mut long: Vec<f64> = Vec::with_capacity(300);
    for i in 0..300 {
        long.push(if i % 3 == 0 {
            xs[i % xs.len()]
        } else {
            -4.0 + 8.0 * i as f64 / 299.0
        });
    }
    let mut out = Vec::new();
    for &z in &zs {
        for row in [&xs[..], &long[..], &xs[..1], &[][..]] {
            expr.eval_row(row, z, &mut out);
            assert_eq!(out.len(), row.len(), "eval_row output length");
            for (&x, &r) in row.iter().zip(&out) {
                let s = expr.eval(x, z);
                assert!(
                    same(s, r),
                    "eval and eval_row disagree for {:?} at x={x:?} z={z:?}: {s:?} vs {r:?}",
                    expr.source()
                );
            }
        }
        if let Some(f) = &oracle {
            for &x in &xs {
                let m = f(x, z);
                let s = expr.eval(x, z);
                assert!(
                    same(s, m),
                    "eval and meval disagree for {:?} at x={x:?} z={z:?}: {s:?} vs {m:?}",
                    expr.source()
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// engine

/// Largest |coordinate| in the checked (clamped) mode.
pub const CLAMP: f64 = 1e12;
/// In the raw mode, output must be finite while no input coordinate exceeds this.
pub const MODERATE: f64 = 1e150;
pub const MAX_LINES: usize = 64;
/// Outside strict mode, an `engine` input stops once the silhouette holds this many band
/// records (a known blow-up; legitimate inputs of this size stay far below).
pub const BLOWUP_RECORDS: usize = 20_000;
pub const MAX_POINTS: usize = 64;

/// One coordinate.
fn coord(u: &mut Unstructured, prev: f64) -> Result<f64> {
    Ok(match u.int_in_range(0u8..=9)? {
        // Raw bits: anything at all.
        0 => f64::from_bits(u.arbitrary()?),
        1 => SPECIAL[u.choose_index(SPECIAL.len())?],
        // Small integers and tenths: coincidences, ties, collinear points.
        2 | 3 => u.int_in_range(-8i8..=8)? as f64,
        4 => u.int_in_range(-100i16..=100)? as f64 * 0.1,
        // The same as the previous point: vertical runs, flat runs, duplicates.
        5 => prev,
        // A hair away from the previous one.
        6 => {
            let ulps = u.int_in_range(-3i64..=3)?;
            if prev.is_finite() {
                f64::from_bits((prev.to_bits() as i64).wrapping_add(ulps) as u64)
            } else {
                ulps as f64
            }
        }
        7 => prev + u.int_in_range(-1000i32..=1000)? as f64 * 1e-9,
        8 => u.int_in_range(-1_000_000i32..=1_000_000)? as f64 * 1e-3,
        _ => (u.arbitrary::<i32>()? as f64) * 1e3,
    })
}

fn polyline(u: &mut Unstructured, lines: &[&Vec<DVec2>]) -> Result<Vec<DVec2>> {
    let n = u.int_in_range(0..=MAX_POINTS)?;
    let mut pts: Vec<DVec2> = Vec::with_capacity(n);
    // Some lines start as copies (or reversals) of earlier ones: exact ties.
    if !lines.is_empty() && u.ratio(1u8, 6)? {
        let src = &lines[u.choose_index(lines.len())?];
        let shift = if u.ratio(1u8, 2)? {
            0.0
        } else {
            u.int_in_range(-4i8..=4)? as f64 * 0.25
        };
        let rev = u.arbitrary::<bool>()?;
        let it: Box<dyn Iterator<Item = &DVec2>> = if rev {
            Box::new(src.iter().rev())
        } else {
            Box::new(src.iter())
        };
        pts.extend(it.take(n).map(|p| DVec2::new(p.x, p.y + shift)));
    }
    let zigzag = u.ratio(1u8, 8)?;
    let step = u.int_in_range(1i8..=4)? as f64 * 0.5;
    while pts.len() < n {
        let prev = pts.last().copied().unwrap_or(DVec2::ZERO);
        let p = if zigzag {
            let k = pts.len() as f64;
            let x = if pts.len().is_multiple_of(2) {
                k * step
            } else {
                k * step - 1.5 * step
            };
            DVec2::new(x, coord(u, prev.y)?)
        } else {
            DVec2::new(coord(u, prev.x)?, coord(u, prev.y)?)
        };
        pts.push(p);
    }
    Ok(pts)
}

fn clamp_point(p: DVec2) -> DVec2 {
    let c = |v: f64| {
        if v.is_finite() {
            v.clamp(-CLAMP, CLAMP)
        } else {
            v
        }
    };
    DVec2::new(c(p.x), c(p.y))
}

/// Checks the pieces returned for `line` in the geometric (clamped) mode.
fn check_pieces(line: &[DVec2], pieces: &[&[DVec2]], tolerance: f64) {
    check_pieces_with(line, pieces, tolerance, true)
}

/// `overlaps`: also check that no point repeats and nothing is drawn twice (off for
/// hidden pieces outside strict mode: the hidden vertical retrace, a known issue).
fn check_pieces_with(line: &[DVec2], pieces: &[&[DVec2]], tolerance: f64, overlaps: bool) {
    let finite: Vec<DVec2> = line.iter().copied().filter(|p| p.is_finite()).collect();
    if finite.len() < 2 {
        assert!(pieces.is_empty(), "pieces from a line of < 2 finite points");
        return;
    }
    let (mut lo, mut hi) = (finite[0], finite[0]);
    for p in &finite {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let scale = lo.abs().max(hi.abs()).max_element().max(1.0);
    let slack = 1e-9 * scale;
    for (k, piece) in pieces.iter().enumerate() {
        assert!(piece.len() >= 2, "piece {k} has {} points", piece.len());
        for (i, p) in piece.iter().enumerate() {
            assert!(p.is_finite(), "piece {k} point {i} not finite: {p:?}");
            assert!(
                p.x >= lo.x - slack
                    && p.x <= hi.x + slack
                    && p.y >= lo.y - slack
                    && p.y <= hi.y + slack,
                "piece {k} point {i} {p:?} outside the line's box {lo:?}..{hi:?}"
            );
        }
        for (i, w) in piece.windows(2).enumerate() {
            assert!(
                w[0] != w[1] || !overlaps,
                "piece {k} repeats point {i} ({:?}) consecutively",
                w[0]
            );
        }
    }
    // Nothing is drawn twice. Only axis-parallel segments are compared, where a retrace
    // of the line is exact in floating point (so any overlap is a real one); consecutive
    // pieces may still share an end point (a line that runs back over itself and then
    // beyond is drawn as two pieces meeting there, which scene::remove_hidden joins).
    //
    // Known issue (regressions/engine/retrace-within-rounding): a stretch that retraces an
    // earlier part of the line to within rounding is drawn again when its piece is
    // significant elsewhere. Outside strict mode the check therefore runs only on lines
    // whose points all lie on a 1/8 grid, where retraces are exact.
    let on_grid = finite
        .iter()
        .all(|p| (*p * 8.0).fract() == DVec2::ZERO && p.abs().max_element() <= 1e6);
    if !overlaps || (!on_grid && !strict()) {
        return;
    }
    let segs: Vec<(DVec2, DVec2)> = pieces
        .iter()
        .flat_map(|p| p.windows(2).map(|w| (w[0], w[1])))
        .collect();
    let min_overlap = 1e-9 * scale;
    for (i, &(a, b)) in segs.iter().enumerate() {
        for &(c, d) in &segs[i + 1..] {
            let overlap = if a.y == b.y && c.y == d.y && a.y == c.y {
                a.x.max(b.x).min(c.x.max(d.x)) - a.x.min(b.x).max(c.x.min(d.x))
            } else if a.x == b.x && c.x == d.x && a.x == c.x {
                a.y.max(b.y).min(c.y.max(d.y)) - a.y.min(b.y).max(c.y.min(d.y))
            } else {
                continue;
            };
            assert!(
                overlap <= min_overlap,
                "segments {a:?}-{b:?} and {c:?}-{d:?} both drawn (overlap {overlap})"
            );
        }
    }
    let _ = tolerance;
}

/// `engine`: a sequence of polylines, with anchors to earlier lines, through one
/// [`Horizon`]. In the checked mode coordinates are clamped to |v| ≤ [`CLAMP`] and the
/// pieces are checked geometrically; in the raw mode anything goes and only panics and
/// piece sizes are checked.
pub fn check_engine(data: &[u8]) {
    let _ = run_engine(&mut Unstructured::new(data), &mut |_| {});
}

/// One call the `engine` target makes: the line, the indices of its anchor lines (those
/// for which [`Anchor::new`] gave `None` left out), and whether `process` (rather than
/// `process_into`) was used.
#[derive(Debug, Clone)]
pub struct EngineCall {
    pub tolerance: f64,
    pub raw: bool,
    pub line: Vec<DVec2>,
    pub anchors: Vec<usize>,
    pub pieces: Vec<Vec<DVec2>>,
}

/// The calls an `engine` input makes, for triage (runs the checks too).
pub fn engine_lines(data: &[u8]) -> Vec<EngineCall> {
    let mut calls = Vec::new();
    let _ = run_engine(&mut Unstructured::new(data), &mut |c| calls.push(c));
    calls
}

/// `HORIZON_FUZZ_TRACE=1` prints every engine call (for triage; never set when fuzzing).
fn trace() -> bool {
    static TRACE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *TRACE.get_or_init(|| std::env::var_os("HORIZON_FUZZ_TRACE").is_some())
}

/// One planned engine call.
struct Planned {
    line: Vec<DVec2>,
    /// Indices of earlier lines to anchor to (duplicates allowed).
    chosen: Vec<usize>,
    /// Use `process` (single anchor) instead of `process_into`.
    simple: bool,
    /// Clear the output buffer first (otherwise `process_into` appends to it).
    clear: bool,
    /// Ask for the hidden pieces too.
    want_hidden: bool,
    /// `Anchor::new` accepts the line.
    anchorable: bool,
}

/// Checks a `PieceBuf` that `process_into` appended to, against its state `before`, and
/// returns the new pieces.
fn appended(before: &PieceBuf, buf: &PieceBuf, what: &str) -> Vec<Vec<DVec2>> {
    // Bitwise: in the raw mode the points may be NaN, which `==` never matches.
    let bits = |p: &DVec2| (p.x.to_bits(), p.y.to_bits());
    assert!(
        buf.points.len() >= before.points.len()
            && buf
                .points
                .iter()
                .zip(&before.points)
                .all(|(a, b)| bits(a) == bits(b)),
        "{what}: earlier points changed"
    );
    assert!(
        buf.starts.starts_with(&before.starts),
        "{what}: earlier starts changed"
    );
    assert!(
        buf.kinds.starts_with(&before.kinds),
        "{what}: earlier kinds changed"
    );
    assert_eq!(
        buf.kinds.len(),
        buf.starts.len(),
        "{what}: one kind per piece"
    );
    assert!(
        buf.starts.windows(2).all(|w| w[0] < w[1])
            && buf.starts.last().is_none_or(|&s| s < buf.points.len()),
        "{what}: starts out of order"
    );
    if before.starts.is_empty() {
        assert_eq!(
            buf.starts.first().copied().unwrap_or(buf.points.len()),
            before.points.len(),
            "{what}: points outside its pieces"
        );
    }
    // Each piece's reach lies beyond its ends in its own direction of travel there (or
    // at them), and earlier pieces keep theirs.
    assert_eq!(
        buf.reach.len(),
        buf.starts.len(),
        "{what}: one reach per piece"
    );
    assert!(
        buf.reach.starts_with(&before.reach),
        "{what}: earlier reach changed"
    );
    for (p, r) in buf.pieces().zip(&buf.reach).skip(before.starts.len()) {
        let (n, [back, ahead]) = (p.len(), *r);
        // Compared so that NaN (the raw mode's non-finite input) passes.
        let behind = (back - p[0].x) * (p[1].x - p[0].x);
        let past = (ahead - p[n - 1].x) * (p[n - 1].x - p[n - 2].x);
        assert!(
            behind.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater)
                && past.partial_cmp(&0.0) != Some(std::cmp::Ordering::Less),
            "{what}: reach {r:?} not beyond the ends of {p:?}"
        );
    }
    buf.pieces()
        .skip(before.starts.len())
        .map(|p| p.to_vec())
        .collect()
}

fn run_engine(u: &mut Unstructured, log: &mut dyn FnMut(EngineCall)) -> Result<()> {
    let flags: u8 = u.arbitrary()?;
    let raw = flags & 1 != 0;
    let tolerance = match (flags >> 1) & 3 {
        0 => 0.01,
        1 => 0.0,
        2 => u.int_in_range(0u32..=u32::MAX)? as f64 / 4_294_967_296.0,
        _ => u.int_in_range(0u16..=1000)? as f64 * 1e-3,
    };

    // The whole input is decoded first: anchors borrow their lines.
    let mut plan: Vec<Planned> = Vec::new();
    let n_lines = u.int_in_range(1..=MAX_LINES)?;
    for _ in 0..n_lines {
        if u.is_empty() {
            break;
        }
        let lines_so_far: Vec<&Vec<DVec2>> = plan.iter().map(|p| &p.line).collect();
        let mut line = polyline(u, &lines_so_far)?;
        if !raw {
            for p in &mut line {
                *p = clamp_point(*p);
            }
        }
        // Up to three anchors among the earlier lines.
        let mut chosen: Vec<usize> = Vec::new();
        if !plan.is_empty() {
            let k = u.int_in_range(0u8..=3)?;
            for _ in 0..k {
                let a = if u.ratio(1u8, 2)? {
                    plan.len() - 1
                } else {
                    u.choose_index(plan.len())?
                };
                chosen.push(a);
            }
        }
        // Decoded in the same order as before the hidden output existed, so that older
        // saved inputs still mean the same calls.
        let usable = chosen.iter().filter(|&&a| plan[a].anchorable).count();
        let simple = usable <= 1 && u.arbitrary::<bool>()?;
        let clear = !simple && u.arbitrary::<bool>()?;
        let anchorable = Anchor::new(&line).is_some();
        plan.push(Planned {
            line,
            chosen,
            simple,
            clear,
            want_hidden: flags & 8 != 0,
            anchorable,
        });
    }
    let anchors: Vec<Option<Anchor>> = plan.iter().map(|p| Anchor::new(&p.line)).collect();

    let mut engine = Horizon::new(tolerance);
    let mut buf = PieceBuf::default();
    let mut hidden_buf = PieceBuf::default();
    let mut largest: f64 = 0.0;
    let mut segments_so_far = 0usize;
    for (index, call) in plan.iter().enumerate() {
        let line = &call.line;
        let chosen = &call.chosen;
        let list: Vec<&Anchor> = chosen.iter().filter_map(|&a| anchors[a].as_ref()).collect();

        let mut hidden: Vec<Vec<DVec2>> = Vec::new();
        let pieces: Vec<Vec<DVec2>> = if call.simple {
            let pieces = engine.process(line, list.first().copied());
            if trace() {
                eprintln!("process(line = {line:?}, anchors = {chosen:?}) = {pieces:?}");
            }
            pieces
        } else {
            // process_into appends: keep whatever the buffers held before and check it
            // is left alone.
            if call.clear {
                buf.clear();
                hidden_buf.clear();
            }
            let before = buf.clone();
            let hidden_before = hidden_buf.clone();
            let want = call.want_hidden.then_some(&mut hidden_buf);
            engine.process_into(line, &list, &mut buf, want);
            if trace() {
                eprintln!(
                    "process_into(line = {line:?}, anchors = {chosen:?}, hidden = {})\n  buffer before: {before:?}\n  buffer after:  {buf:?}",
                    call.want_hidden
                );
            }
            let new = appended(&before, &buf, "out");
            for k in &buf.kinds[before.kinds.len()..] {
                assert!(*k != Kind::Hidden, "a hidden piece among the visible ones");
            }
            if call.want_hidden {
                hidden = appended(&hidden_before, &hidden_buf, "hidden");
                for k in &hidden_buf.kinds[hidden_before.kinds.len()..] {
                    assert!(*k == Kind::Hidden, "a {k:?} piece among the hidden ones");
                }
            } else {
                assert_eq!(hidden_buf, hidden_before, "hidden buffer touched");
            }
            new
        };
        log(EngineCall {
            tolerance,
            raw,
            line: line.clone(),
            anchors: chosen
                .iter()
                .copied()
                .filter(|&a| anchors[a].is_some())
                .collect(),
            pieces: pieces.clone(),
        });
        for p in pieces.iter().chain(&hidden) {
            assert!(p.len() >= 2, "piece with {} points", p.len());
        }
        // Unclamped, but no coordinate so far large enough for differences or products
        // to overflow: the output must still be finite.
        for p in line.iter().filter(|p| p.is_finite()) {
            largest = largest.max(p.abs().max_element());
        }
        if raw && largest <= MODERATE {
            for p in pieces.iter().chain(&hidden).flatten() {
                assert!(p.is_finite(), "non-finite output {p:?} from moderate input");
            }
        }
        if !raw {
            let refs: Vec<&[DVec2]> = pieces.iter().map(|p| &p[..]).collect();
            check_pieces(line, &refs, tolerance);
            // Hidden pieces: same geometry checks (they are parts of the line too), but
            // known issue (regressions/engine/README.md, hidden vertical retrace): a
            // vertical run that retraces itself is reported as hidden, the same segment
            // more than once, so outside strict mode they skip the double-drawing check.
            let refs: Vec<&[DVec2]> = hidden.iter().map(|p| &p[..]).collect();
            check_pieces_with(line, &refs, tolerance, strict());
        }

        // covered_at: sorted, disjoint, lo <= hi.
        for p in line.iter().take(4) {
            let iv = engine.covered_at(p.x);
            if !raw {
                for w in iv.windows(2) {
                    assert!(w[0].1 < w[1].0, "covered_at not disjoint: {iv:?}");
                }
                // A band whose bounds meet can come out an ulp or so inverted from the
                // interpolation (seen: (2.124087591240877, 2.124087591240876)).
                for &(a, b) in &iv {
                    let slack = 1e-9 * a.abs().max(b.abs()).max(1.0);
                    assert!(a <= b + slack, "covered_at interval reversed: {iv:?}");
                }
            }
        }

        // The silhouette's size. S segments so far (at most the points) make at most
        // 2S + 2L vertex breakpoints and S^2/2 crossings, so at most S^2 + 2S + 2L + 2
        // slabs, zero-width ones included, each with at most S bands.
        segments_so_far += line.len();
        let (s, l) = (segments_so_far, index + 1);
        let bound = s * (s * s + 2 * s + 2 * l + 2) + 64;
        let records = engine.breakpoints();
        assert!(
            !strict() || records <= bound,
            "{records} band records after {l} lines of {s} points in all (bound {bound})"
        );
        if trace() {
            eprintln!(
                "call {index}: {} points, {} anchors, {} pieces, {} band records after",
                line.len(),
                list.len(),
                pieces.len(),
                records
            );
        }
        // Known issue (regressions/engine/README.md, silhouette blow-up): steep segments
        // of large coordinates make the silhouette grow without bound, and the input
        // then times out; outside strict mode such an input is cut short here.
        if records > BLOWUP_RECORDS && !strict() {
            break;
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// plot

/// Expression templates; `A`, `B`, `C` are replaced by fuzzed constants.
pub const TEMPLATES: &[&str] = &[
    "A*sin(B*x)*cos(C*z)",
    "A/(x^2+z^2+B)",
    "sqrt(A-x^2-z^2)",
    "tanh(A*x)",
    "floor(A*x)+z",
    "ln(x)*z",
    "A",
    "A*x^2-B*z^2",
    "x*z/A",
    "max(A*x, B*z)",
    "exp(A*x*z)",
    "(x^2+z^2)^A",
    "tan(A*x+z)",
    "A*atan2(z, x)",
    "x % A + z",
    "signum(x*z)*A",
    "1/(x-A)",
    "sqrt(A*x)+sqrt(B*z)",
    "A*x+B*z+C",
    "abs(x)+abs(z)-A",
];

/// A number for a constant, a range end, an angle: usually tame, sometimes anything.
fn number(u: &mut Unstructured) -> Result<f64> {
    Ok(match u.int_in_range(0u8..=7)? {
        0 => f64::from_bits(u.arbitrary()?),
        1 => SPECIAL[u.choose_index(SPECIAL.len())?],
        2 => u.int_in_range(-1_000_000i32..=1_000_000)? as f64 * 1e-6,
        _ => u.int_in_range(-80i16..=80)? as f64 * 0.125,
    })
}

fn constant_text(v: f64) -> String {
    // `{:?}` prints shortest round-trip text (1e308, 0.1, -3.0; NaN and inf are not
    // numbers to meval, so the parse fails and the input is skipped).
    format!("({v:?})")
}

/// The scene a `plot` input describes, or `None` if the expression does not parse.
pub fn plot_scene(u: &mut Unstructured) -> Result<Option<Scene>> {
    let template = TEMPLATES[u.choose_index(TEMPLATES.len())?];
    let (a, b, c) = (number(u)?, number(u)?, number(u)?);
    let text = template
        .replace('A', &constant_text(a))
        .replace('B', &constant_text(b))
        .replace('C', &constant_text(c));
    let Ok(expr) = Expression::parse(&text) else {
        return Ok(None);
    };
    let mut scene = Scene::new(expr);
    let flags: u16 = u.arbitrary()?;
    let range = |u: &mut Unstructured, flag: bool| -> Result<(f64, f64)> {
        if flag {
            Ok((number(u)?, number(u)?))
        } else {
            let lo = u.int_in_range(-40i8..=40)? as f64 * 0.25;
            let w = u.int_in_range(1u8..=80)? as f64 * 0.125;
            Ok((lo, lo + w))
        }
    };
    scene.x_range = range(u, flags & 1 != 0)?;
    scene.z_range = range(u, flags & 2 != 0)?;
    if flags & 4 != 0 {
        scene.y_range = Some(range(u, flags & 8 != 0)?);
    }
    scene.grid = if flags & 16 != 0 {
        (u.int_in_range(0..=13)?, u.int_in_range(0..=13)?)
    } else {
        (u.int_in_range(2..=12)?, u.int_in_range(2..=12)?)
    };
    scene.lines = match u.int_in_range(0u8..=2)? {
        0 => Lines::X,
        1 => Lines::Z,
        _ => Lines::Both,
    };
    scene.occlusion = if u.arbitrary()? {
        Occlusion::Surface
    } else {
        Occlusion::Lines
    };
    scene.refine = match u.int_in_range(0u8..=3)? {
        0 => Refine::Uniform(u.int_in_range(0..=8)?),
        // Tiny positive tolerances are valid but make every interval refine to
        // grid::MAX_DEPTH (a known performance cliff, see regressions/plot/README.md), so
        // outside strict mode they are raised to 1e-3 mm; zero, negative and non-finite
        // ones are kept (plot must reject them).
        1 => Refine::Adaptive(match number(u)? {
            t if t.is_finite() && t > 0.0 && !strict() => t.max(1e-3),
            t => t,
        }),
        2 => Refine::Adaptive(u.int_in_range(1u16..=1000)? as f64 * 0.01),
        _ => Refine::Adaptive(0.05),
    };
    // The fields are public, so an unchecked View can be built: plot must reject it.
    let azimuth = if u.arbitrary()? {
        u.int_in_range(-720i16..=720)? as f64 * 0.5
    } else {
        number(u)?
    };
    let elevation = if flags & 32 != 0 {
        number(u)?
    } else {
        let e = number(u)?;
        if e.is_finite() {
            e.clamp(-90.0, 90.0)
        } else {
            30.0
        }
    };
    scene.view = View { azimuth, elevation };
    if flags & 64 != 0 {
        scene.height = number(u)?;
    }
    if flags & 128 != 0 {
        scene.page = Page {
            width: number(u)?,
            height: number(u)?,
        };
        scene.margin = number(u)?;
    } else if flags & 256 != 0 {
        scene.page = Page {
            width: u.int_in_range(1u16..=2000)? as f64,
            height: u.int_in_range(1u16..=2000)? as f64,
        };
        scene.margin = u.int_in_range(0u8..=50)? as f64;
    }
    if flags & 512 != 0 {
        scene.pen_width = number(u)?;
    }
    if flags & 1024 != 0 {
        scene.tolerance = number(u)?;
    }
    scene.want_hidden = flags & 2048 != 0;
    Ok(Some(scene))
}

/// `plot`: a scene from a template expression and fuzzed settings through
/// [`horizon::scene::plot`]. Invalid settings must give `Err`; on `Ok` every point must be
/// finite and on the page.
pub fn check_plot(data: &[u8]) {
    let mut u = Unstructured::new(data);
    let Ok(Some(scene)) = plot_scene(&mut u) else {
        return;
    };
    check_scene(&scene);
}

/// The assertions of the `plot` target for one scene.
pub fn check_scene(scene: &Scene) {
    let valid = scene.validate().is_ok();
    let result = plot(scene);
    if !valid {
        assert!(result.is_err(), "plot accepted a scene validate() rejects");
        return;
    }
    let Ok(drawing) = result else { return };
    let Page { width, height } = scene.page;
    for (k, path) in drawing.paths.iter().enumerate() {
        assert!(
            path.points.len() >= 2,
            "path {k} has {} points",
            path.points.len()
        );
        assert!(
            scene.want_hidden || path.kind != Kind::Hidden,
            "path {k} is hidden, but hidden runs were not asked for"
        );
        for (i, p) in path.points.iter().enumerate() {
            assert!(p.is_finite(), "path {k} point {i} not finite: {p:?}");
            // Known issue (regressions/plot/off-page-by-rounding): with no margin a point
            // can land an ulp or so off the page; outside strict mode 1e-9 mm is allowed.
            let e = if strict() { 0.0 } else { 1e-9 };
            assert!(
                (-e..=width + e).contains(&p.x) && (-e..=height + e).contains(&p.y),
                "path {k} point {i} {p:?} off the {width} x {height} page"
            );
        }
    }
    // Known issue (regressions/plot/projection-subnormal-y-extent): when the y extent of
    // the samples is subnormal, the y column and the offset column of the projection
    // overflow (inf, NaN). Outside strict mode only the x and z columns are checked.
    // Known issue 2 (regressions/plot/projection-huge-height): with a height near f64::MAX
    // the fit's scale is 0 and the whole projection NaN (and the drawing empty).
    let known_huge = scene.height > 1e300;
    for row in drawing.projection {
        for (c, v) in row.into_iter().enumerate() {
            assert!(
                v.is_finite() || (!strict() && (known_huge || c == 1 || c == 3)),
                "projection not finite: {:?}",
                drawing.projection
            );
        }
    }
}
