//! The fuzzers' findings as direct calls of the public API, each asserting what should
//! happen: these fail until the issue is fixed (see `regressions/*/README.md`).

use glam::DVec2;
use horizon::expr::Expression;
use horizon::grid::Refine;
use horizon::horizon::{Horizon, PieceBuf};
use horizon::scene::plot_with_stats;
use horizon::view::View;
use horizon::{plot, Lines, Occlusion, Page, Scene};

fn pts(p: &[(f64, f64)]) -> Vec<DVec2> {
    p.iter().map(|&(x, y)| DVec2::new(x, y)).collect()
}

/// Documented rather than a bug (see `horizon::expr`): meval's `f64::max` fold may return
/// either zero of a tie of 0 and -0, ours gives +0 for max (-0 for min) in both evaluators.
/// So eval and eval_row agree bit for bit, and meval up to the sign of the zero.
/// regressions/expr/meval-signed-zero-max
#[test]
fn evaluators_agree_and_meval_up_to_the_sign_of_zero() {
    for src in ["max(x,0,x^z,-2)", "max(x,0,x^z,0,z)", "min(-x,x^z,0)"] {
        let e = Expression::parse(src).unwrap();
        let ours = e.eval(f64::NEG_INFINITY, -1.0);
        let mut row = Vec::new();
        e.eval_row(&[1.0, f64::NEG_INFINITY, 2.0], -1.0, &mut row);
        assert_eq!(
            ours.to_bits(),
            row[1].to_bits(),
            "{src}: eval {ours:?}, eval_row {:?}",
            row[1]
        );
        let meval = src.parse::<meval::Expr>().unwrap().bind2("x", "z").unwrap();
        let theirs = meval(f64::NEG_INFINITY, -1.0);
        assert!(
            ours == 0.0 && theirs == 0.0,
            "{src}: ours {ours:?}, meval {theirs:?}"
        );
        let want_negative = src.starts_with("min");
        assert_eq!(ours.is_sign_negative(), want_negative, "{src}: {ours:?}");
    }
}

/// Failed at 28b309a, passes since `expr` decides zero ties in max/min; kept as a guard.
/// regressions/expr/eval-row-signed-zero-max
#[test]
fn eval_row_matches_eval_on_signed_zero_ties() {
    let e = Expression::parse("max(x,0,x^z,0,z)").unwrap();
    let mut row = Vec::new();
    e.eval_row(&[f64::NEG_INFINITY], -1.0, &mut row);
    let one = e.eval(f64::NEG_INFINITY, -1.0);
    assert_eq!(
        one.to_bits(),
        row[0].to_bits(),
        "eval {one:?}, eval_row {:?}",
        row[0]
    );
}

/// Failed at 00eeda2, passes at 28b309a; kept as a guard.
/// regressions/plot/projection-subnormal-y-extent
#[test]
fn projection_finite_for_subnormal_y_extent() {
    for src in ["1e-320*x", "1e-308/(x^2+z^2+1.75)"] {
        let drawing = plot(&Scene::new(Expression::parse(src).unwrap())).unwrap();
        assert!(
            drawing.projection.iter().flatten().all(|v| v.is_finite()),
            "{src}: {:?}",
            drawing.projection
        );
    }
}

/// regressions/plot/projection-huge-height
#[test]
fn huge_height_is_an_error_or_a_finite_drawing() {
    // Amplitude above 1: height * y overflows (sin(x)*cos(z) alone stays finite).
    let mut scene = Scene::new(Expression::parse("9.375*sin(x)*cos(z)").unwrap());
    scene.height = f64::MAX;
    if let Ok(drawing) = plot(&scene) {
        assert!(
            drawing.projection.iter().flatten().all(|v| v.is_finite()),
            "{} paths, projection {:?}",
            drawing.paths.len(),
            drawing.projection
        );
    }
}

/// Failed at 00eeda2, passes at 28b309a; kept as a guard.
#[test]
fn retrace_within_rounding_is_not_drawn_twice_small() {
    let pieces = Horizon::new(0.01).process(
        &pts(&[(0.0, 0.0), (10.0, 0.0), (0.0, 1e-14), (-1.0, -1.0)]),
        None,
    );
    let drawn: f64 = pieces
        .iter()
        .flat_map(|p| p.windows(2))
        .map(|w| w[0].distance(w[1]))
        .sum();
    // The line (0,0) -> (10,0), the way back (hidden: it lies 1e-14 mm above), (0,0) -> (-1,-1).
    assert!(
        drawn < 10.0 + 2f64.sqrt() + 1e-9,
        "drawn {drawn} mm: {pieces:?}"
    );
}

/// Slow at 00eeda2 and 28b309a (13 986 147 evaluations, 4 s in release: every interval
/// of every x-line cut to `grid::MAX_DEPTH`), passes since the per-line budget
/// `grid::LINE_EVALS` (561 939 evaluations); kept as a guard.
/// regressions/plot/slow-oscillating-huge-range, as the target decodes it outside strict
/// mode.
#[test]
fn oscillation_far_faster_than_the_grid_is_bounded() {
    let mut s = Scene::new(Expression::parse("(-2.625)*sin((-1.5)*x)*cos((5.625)*z)").unwrap());
    s.x_range = (-3.83829856352522e76, 1.375);
    s.z_range = (-0.5, -0.375);
    s.grid = (8, 3);
    s.lines = Lines::X;
    s.occlusion = Occlusion::Surface;
    s.refine = Refine::Adaptive(0.001);
    s.view = View::new(0.0, 0.0).unwrap();
    let (d, stats) = plot_with_stats(&s).unwrap();
    // The 17 x-lines of the occluder lattice (8x8) reach the budget; the z-pieces
    // converge within a few hundred evaluations each.
    let lines = 2 * 8 + 1;
    let bound = lines * horizon::grid::LINE_EVALS + 1_000_000;
    assert!(
        stats.evaluations <= bound,
        "{} evaluations, bound {bound}",
        stats.evaluations
    );
    // What refinement left undone is in the estimate.
    assert!(
        stats.error_estimate > 0.001,
        "error estimate {}",
        stats.error_estimate
    );
    assert!(!d.paths.is_empty());
}

/// regressions/plot/off-page-by-rounding (found at 28b309a)
#[test]
fn points_stay_on_the_page_with_no_margin() {
    let mut s = Scene::new(Expression::parse("-2.5*atan2(z, x)").unwrap());
    s.x_range = (-1.5, 1.75);
    s.z_range = (-2.75, 2.125);
    s.y_range = Some((-3.5, -2.125));
    s.grid = (3, 3);
    s.lines = Lines::X;
    s.occlusion = Occlusion::Surface;
    s.refine = Refine::Uniform(2);
    s.view = View::new(-334.0, 1.625).unwrap();
    s.page = Page {
        width: 29.0,
        height: 1.0,
    };
    s.margin = 0.0;
    let d = plot(&s).unwrap();
    let off: Vec<_> = d
        .paths
        .iter()
        .flat_map(|p| &p.points)
        .filter(|p| !(0.0..=29.0).contains(&p.x) || !(0.0..=1.0).contains(&p.y))
        .collect();
    assert!(off.is_empty(), "off the page: {off:?}"); // [(-1.7763568394002505e-15, 0.694...)]
}

/// Failed at d994144, passes at fd885fd; kept as a guard.
/// regressions/engine/retrace-within-rounding
#[test]
fn retrace_within_rounding_is_not_drawn_twice() {
    let line = pts(&[
        (-1.0, -7.6000000000000005),
        (-4.6000000000000005, -7.6000000000000005),
        (8.4, -7.600000000000003),
        (8.4, -7.6000000000000005),
        (-4.6000000000000005, -7.6000000000000005),
        (0.0, 0.0),
    ]);
    // Tolerance 0 (allowed by Scene::validate); with 0.01 the way back is not drawn.
    let pieces = Horizon::new(0.0).process(&line, None);
    let drawn: f64 = pieces
        .iter()
        .flat_map(|p| p.windows(2))
        .map(|w| w[0].distance(w[1]))
        .sum();
    // Everything once: 3.6 + 13 (the nearly flat stretch) + the last segment; the way
    // back from 8.4 to -4.6 lies within 3e-15 mm of the way there.
    let once = 3.6 + 13.0 + line[4].distance(line[5]);
    assert!(
        drawn < once + 1e-6,
        "drawn {drawn} mm, {once} mm once: {pieces:?}"
    );
}

/// Failed at d994144, passes at 3bf1cdd; kept as a guard.
/// regressions/engine/README.md, hidden vertical retrace
#[test]
fn vertical_retrace_is_not_reported_hidden() {
    let line = pts(&[(0.0, 0.0), (0.0, -1.0), (0.0, 0.0)]);
    let (mut out, mut hidden) = (PieceBuf::default(), PieceBuf::default());
    Horizon::new(0.01).process_into(&line, &[], &mut out, Some(&mut hidden));
    // The way back coincides with the way there: a tie, neither visible nor hidden, as
    // for the horizontal [(0,0), (10,0), (0,0)].
    let flat = pts(&[(0.0, 0.0), (10.0, 0.0), (0.0, 0.0)]);
    let (mut out2, mut hidden2) = (PieceBuf::default(), PieceBuf::default());
    Horizon::new(0.01).process_into(&flat, &[], &mut out2, Some(&mut hidden2));
    assert!(hidden2.starts.is_empty());
    assert!(
        hidden.starts.is_empty(),
        "hidden: {:?} {:?}",
        hidden.pieces().collect::<Vec<_>>(),
        hidden.kinds
    );
}

/// Failed at d994144, passes at 3bf1cdd; kept as a guard.
/// regressions/engine/hidden-vertical-retrace
#[test]
fn hidden_pieces_repeat_no_point() {
    let x = 1e12;
    let line = pts(&[
        (x, -8.000000000000004),
        (x, -10.0),
        (x, -8.0),
        (x, -8.000000000000004),
    ]);
    let (mut out, mut hidden) = (PieceBuf::default(), PieceBuf::default());
    Horizon::new(0.01).process_into(&line, &[], &mut out, Some(&mut hidden));
    for p in out.pieces().chain(hidden.pieces()) {
        assert!(
            p.windows(2).all(|w| w[0] != w[1]),
            "repeated point in {p:?}"
        );
    }
}

/// Found at d3ce450 (passed at d994144), passes at fd885fd; kept as a guard.
/// regressions/engine/retrace-near-earlier-line
#[test]
fn retrace_near_an_earlier_line_is_not_drawn_twice() {
    let mut engine = Horizon::new(0.0);
    let e = f64::EPSILON;
    engine.process(&pts(&[(-0.25, e), (1.0, e)]), None);
    let pieces = engine.process(&pts(&[(0.0, 0.0), (-0.25, 0.0), (1.0, 0.0)]), None);
    let drawn: f64 = pieces
        .iter()
        .flat_map(|p| p.windows(2))
        .map(|w| w[0].distance(w[1]))
        .sum();
    // The way back over -0.25..0 must not be drawn a second time (it was, 1.5 mm in all).
    assert!(drawn <= 1.25, "drawn {drawn} mm: {pieces:?}");
}

fn drawn_length(pieces: &[Vec<DVec2>]) -> f64 {
    pieces
        .iter()
        .flat_map(|p| p.windows(2))
        .map(|w| w[0].distance(w[1]))
        .sum()
}

/// Found at 8d79376 (passed at d994144), passes at e08868a; kept as a guard.
/// regressions/engine/tie-only-near-one-end
#[test]
fn a_tie_near_one_end_only_keeps_the_outer_bound() {
    let mut engine = Horizon::new(0.0);
    engine.process(&pts(&[(-5e-7, 0.0), (1000.0, 3.5)]), None);
    engine.process(&pts(&[(-6.0, 0.0), (0.0, 0.0)]), None);
    let pieces = engine.process(&pts(&[(0.0, 0.0), (-0.25, 0.0), (0.1, 0.0)]), None);
    // Once [(0,0), (-5e-7,0), (0.1,0)]: the way back over -5e-7..0 drawn again.
    assert!(drawn_length(&pieces) <= 0.1 + 1e-12, "{pieces:?}");
}

/// Found at e08868a (passed at d994144), passes at ebf9d14; kept as a guard.
/// regressions/engine/far-point-coarsens-touch
#[test]
fn a_far_point_does_not_coarsen_the_rounding() {
    let mut engine = Horizon::new(0.0);
    engine.process(&pts(&[(1e12, 5.0), (1e12 + 1.0, 5.0)]), None);
    engine.process(&pts(&[(0.0, 0.0), (1.0, 10.0)]), None);
    // 0.001 mm from the line before: seen (it was taken for that line).
    let pieces = engine.process(&pts(&[(0.0, 0.001), (1.0, 10.001)]), None);
    assert_eq!(pieces.len(), 1, "{pieces:?}");
}

/// Found at ebf9d14 (passed at d994144), passes at e414fc3; kept as a guard.
/// regressions/engine/retrace-along-kept-bound
#[test]
fn retrace_along_a_kept_bound_is_not_drawn_twice() {
    let mut engine = Horizon::new(0.0);
    let first = pts(&[(5.5, -9.7), (8.0, 0.0), (7.5, -7.56e-7), (10.0, -7.56e-7)]);
    engine.process(&first, None);
    let pieces = engine.process(
        &pts(&[(6.75, 0.0), (8.0, 0.0), (7.75, 0.0), (9.0, 0.0)]),
        None,
    );
    // Was 2.25 + 2e-7 mm: 6.75..8 and 7.9999998..9.
    assert!(drawn_length(&pieces) <= 2.25, "{pieces:?}");
}

/// Failed at d994144 (101,618 band records), passes since 6da9a8e (217 at e414fc3); kept as a
/// guard.
/// regressions/engine/README.md, silhouette blow-up (input: regressions/engine/silhouette-blowup)
#[test]
fn silhouette_stays_within_its_combinatorial_bound() {
    const B: f64 = 1e12;
    let lines: [&[(f64, f64)]; 9] = [
        &[
            (-6.7, -9.700000000000001),
            (-10.0, 0.0),
            (-10.0, -B),
            (-6.7, -6.7),
            (-6.800000000000001, -B),
        ],
        &[
            (0.0, -B),
            (-9.5, -9.700000000000001),
            (-6.7, -10.0),
            (-6.800000000000001, -B),
        ],
        &[
            (-6.7, -10.700000000000001),
            (-10.0, 0.0),
            (-6.7, -7.7),
            (-6.7, -11.0),
            (-6.800000000000001, -B),
        ],
        &[(-6.7, -6.7), (-10.0, -B), (-6.7, -6.7)],
        &[
            (-10.0, -B),
            (-6.7, -6.7),
            (-6.7, -10.0),
            (-6.800000000000001, -B),
        ],
        &[
            (-6.7, -6.7),
            (-10.0, -B),
            (-6.7, -6.7),
            (-6.800000000000001, -B),
        ],
        &[(-10.0, 0.0), (-6.7, -11.0), (-6.800000000000001, -B)],
        &[
            (0.0, 0.0),
            (-10.0, 0.0),
            (-6.7, -6.7),
            (-10.0, -B),
            (-6.7, -6.7),
            (-6.7, -10.0),
            (-10.0, -B),
            (-6.7, -6.7),
        ],
        &[
            (0.0, 0.0),
            (-10.0, 0.0),
            (0.0, 1.0),
            (-6.7, -6.7),
            (-10.0, -B),
            (-6.7, -6.7),
            (-6.7, -10.0),
            (-10.0, -B),
            (-6.7, -6.7),
        ],
    ];
    let mut engine = Horizon::new(0.01);
    let mut sizes = Vec::new();
    for l in lines {
        engine.process(&pts(l), None);
        sizes.push(engine.breakpoints());
    }
    // 36 segments: at most 36^2/2 crossings and 2*(36 + 9) vertex breakpoints, so fewer
    // than 36 * (36^2 + 2*36 + 2*9 + 2) band records.
    let bound = 36 * (36 * 36 + 2 * 36 + 2 * 9 + 2);
    assert!(
        engine.breakpoints() <= bound,
        "band records after each line: {sizes:?}"
    );
}

/// regressions/plot/off-page-huge-values: with values near f64::MAX a hidden run was
/// drawn half a page below the page.
#[test]
fn huge_values_stay_on_the_page() {
    let mut s = Scene::new(Expression::parse("(1e308)*sin((1.75)*x)*cos((-9.875)*z)").unwrap());
    s.x_range = (4.0, 5.625);
    s.z_range = (-10.0, -8.125);
    s.grid = (9, 4);
    s.lines = Lines::Both;
    s.occlusion = Occlusion::Lines;
    s.refine = Refine::Uniform(2);
    s.view = View::new(-292.0, 0.0).unwrap();
    s.page = Page {
        width: 1.0,
        height: 1.0,
    };
    s.margin = 0.0;
    s.tolerance = 0.01;
    s.height = 0.5;
    s.want_hidden = true;
    let d = plot(&s).unwrap();
    for (k, p) in d.paths.iter().enumerate() {
        for q in &p.points {
            assert!(
                (0.0..=1.0).contains(&q.x) && (0.0..=1.0).contains(&q.y),
                "path {k} ({:?}, {} points) has {q:?} off the page",
                p.kind,
                p.points.len()
            );
        }
    }
}

/// Failed at 05d7000 and a97330c (found by the engine target), fixed in session 13.
/// regressions/engine/far-slanted-retrace (was open-far-slanted-retrace)
#[test]
fn a_continuation_past_a_vertex_keeps_the_corner() {
    let start = pts(&[
        (0.0, 5e-324),
        (-0.75, -8.700000000000001),
        (3.0, -8.0),
        (2.25, -8.0),
        (6.0, -8.0),
        (5.25, -8.0),
    ]);
    let mut second = start.clone();
    second.extend(pts(&[
        (5.249999999999999, -7.999999999999999),
        (5.249999999999995, -4.6000000000000005),
        (5.249999999999982, -4.599999999999988),
    ]));
    let mut third = start.clone();
    third.extend(pts(&[
        (-1e12, -7.999999999999999),
        (-1e12, 7.0),
        (7.0, 7.0),
        (-9.600000000000001, 7.0),
        (-287.745, -1e12),
        (7.0, -3.5),
        (-1e12, 0.0),
        (4.243991582e-314, 0.0),
        (0.0, -1e12),
        (-1.0, -2.0),
        (-8.0, -4.800000000000001),
        (7.0, -4.8),
        (6.999999, 1.390458961987904e-309),
        (-1e12, 1.39045896198789e-309),
        (-1e12, -3.0),
    ]));
    let mut engine = Horizon::new(0.01);
    let mut buf = PieceBuf::default();
    for line in [&start, &second, &third] {
        buf.clear();
        engine.process_into(line, &[], &mut buf, None);
    }
    let corner = DVec2::new(7.0, 7.0);
    let line = pts(&[
        (0.0, 0.0),
        (2.0, 0.0),
        (2.0, 2.0),
        (2.0, -2.0),
        (2.0, -1.0),
        (-2.0, -8.0),
        (7.0, 7.0),
        (172000.0, 0.0),
        (0.0, 0.0),
    ]);
    let pieces = engine.process(&line, None);
    // Was (2.8, 0) straight to (172000, 0), along the line's way back to (7, 0).
    assert!(
        pieces.iter().flatten().any(|p| p.distance(corner) < 1e-6),
        "the corner (7, 7) is cut: {pieces:?}"
    );
}
