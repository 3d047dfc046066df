//! Reference tests of the horizon engine against the brute-force model of the silhouette
//! in `common` (tests/common/mod.rs, shared with tests/corpus.rs; its doc describes the
//! model and the rule the engine is held to): random polylines, random surfaces through
//! the real pipeline, fixed scenes, regressions the model found, and the tie rule of the
//! engine where it departs from the model's rule.

mod common;

use common::{check_lines, check_pieces, code, length, line, run_engine, Line, Pieces, Totals};
use glam::DVec2;
use horizon::expr::Expression;
use horizon::grid::Refine;
use horizon::horizon::{Anchor, Horizon};
use horizon::scene::{pieces_with_cuts, prepare, Occlusion, Prepared, Scene};
use horizon::view::View;
use horizon::Lines;
use proptest::prelude::*;
use proptest::sample::Index;
use std::fmt::Write as _;

// ---------------------------------------------------------------------------------------
// Random polyline scenes.

/// One random line, before it is resolved against the lines before it.
#[derive(Debug, Clone)]
enum Spec {
    /// A monotone polyline from X `x0` to `x1`, vertex spacing by `steps`.
    Polyline {
        x0: f64,
        x1: f64,
        /// (relative step to the next vertex, Y) per vertex.
        steps: Vec<(f64, f64)>,
        /// Round X and Y to whole millimetres (shared vertices, exact ties).
        grid: bool,
        /// 0, 1: no break; 2: a NaN point inserted; 3: a vertex replaced by NaN.
        brk: u8,
        at: Index,
        /// Vertices moved to (next to) an earlier line's vertex X, and maybe onto its Y:
        /// (vertex, earlier vertex, offset kind, take its Y).
        snaps: Vec<(Index, Index, u8, bool)>,
        anchors: Vec<Index>,
    },
    /// A vertical line at X `x`, or at an earlier line's vertex X.
    Vertical {
        x: f64,
        snap: Option<Index>,
        ys: Vec<f64>,
        grid: bool,
        anchors: Vec<Index>,
    },
    /// A copy of part of an earlier line shifted by `dy`: ties, near ties.
    Copy {
        of: Index,
        dy: f64,
        /// The part: from one point to another (the whole line if they are in the wrong
        /// order).
        from: Index,
        to: Index,
        anchors: Vec<Index>,
    },
}

fn spec() -> impl Strategy<Value = Spec> {
    let anchor = || {
        prop_oneof![
            2 => Just(vec![]),
            4 => prop::collection::vec(any::<Index>(), 1..=1),
            1 => prop::collection::vec(any::<Index>(), 2..=3),
        ]
    };
    prop_oneof![
        6 => (
            0.0..100.0f64,
            0.0..100.0f64,
            prop::collection::vec((0.05..1.0f64, 0.0..50.0f64), 2..=20),
            prop::bool::weighted(0.3),
            0u8..4,
            any::<Index>(),
            prop::collection::vec(
                (any::<Index>(), any::<Index>(), 0u8..4, any::<bool>()),
                0..=3,
            ),
            anchor(),
        )
            .prop_map(|(x0, x1, steps, grid, brk, at, snaps, anchors)| Spec::Polyline {
                x0,
                x1,
                steps,
                grid,
                brk,
                at,
                snaps,
                anchors,
            }),
        1 => (
            0.0..100.0f64,
            prop::option::weighted(0.7, any::<Index>()),
            prop::collection::vec(0.0..50.0f64, 2..=6),
            prop::bool::weighted(0.3),
            anchor(),
        )
            .prop_map(|(x, snap, ys, grid, anchors)| Spec::Vertical {
                x,
                snap,
                ys,
                grid,
                anchors,
            }),
        1 => (
            any::<Index>(),
            prop::sample::select(vec![0.0, 0.004, -0.004, 0.02, -0.3]),
            any::<Index>(),
            any::<Index>(),
            anchor(),
        )
            .prop_map(|(of, dy, from, to, anchors)| Spec::Copy {
                of,
                dy,
                from,
                to,
                anchors,
            }),
    ]
}

/// Resolves specs into lines.
fn build(specs: &[Spec]) -> Vec<Line> {
    let mut out: Vec<Line> = Vec::new();
    for (i, spec) in specs.iter().enumerate() {
        let pick = |a: &[Index]| -> Vec<usize> {
            if i == 0 {
                vec![]
            } else {
                a.iter().map(|ix| ix.index(i)).collect()
            }
        };
        let round = |v: f64, grid: bool| if grid { v.round() } else { v };
        let l = match spec {
            Spec::Polyline {
                x0,
                x1,
                steps,
                grid,
                brk,
                at,
                snaps,
                anchors,
            } => {
                let (x0, mut x1) = (*x0, *x1);
                if (x1 - x0).abs() < 2.0 {
                    x1 = if x0 < 50.0 { x0 + 2.0 } else { x0 - 2.0 };
                }
                let sum: f64 = steps[..steps.len() - 1].iter().map(|s| s.0).sum();
                let mut acc = 0.0;
                let mut pts: Vec<DVec2> = Vec::new();
                for (k, &(w, y)) in steps.iter().enumerate() {
                    let x = if k + 1 == steps.len() {
                        x1
                    } else {
                        x0 + (x1 - x0) * (acc / sum)
                    };
                    acc += w;
                    let p = DVec2::new(round(x, *grid), round(y, *grid));
                    if pts.last().is_none_or(|q| q.x != p.x) {
                        pts.push(p);
                    }
                }
                if pts.len() < 2 {
                    let p = pts[0];
                    pts.push(DVec2::new(p.x + (x1 - x0).signum(), p.y));
                }
                let earlier: Vec<DVec2> = out
                    .iter()
                    .flat_map(|l| l.points.iter())
                    .filter(|p| p.is_finite())
                    .copied()
                    .collect();
                for &(k, e, kind, take_y) in snaps {
                    if earlier.is_empty() {
                        break;
                    }
                    let k = k.index(pts.len());
                    let e = earlier[e.index(earlier.len())];
                    let x = e.x + [0.0, 1e-9, -1e-9, 1e-6][kind as usize];
                    let dir = (pts[pts.len() - 1].x - pts[0].x).signum();
                    let after = |a: f64, b: f64| (b - a) * dir > 0.0;
                    // Only where the line stays strictly monotone.
                    if (k == 0 || after(pts[k - 1].x, x))
                        && (k + 1 == pts.len() || after(x, pts[k + 1].x))
                    {
                        pts[k].x = x;
                        if take_y {
                            pts[k].y = e.y;
                        }
                    }
                }
                let nan = DVec2::splat(f64::NAN);
                match brk {
                    2 => pts.insert(1 + at.index(pts.len() - 1), nan),
                    3 if pts.len() >= 3 => {
                        let k = 1 + at.index(pts.len() - 2);
                        pts[k] = nan;
                    }
                    _ => {}
                }
                Line {
                    points: pts,
                    anchors: pick(anchors),
                }
            }
            Spec::Vertical {
                x,
                snap,
                ys,
                grid,
                anchors,
            } => {
                let earlier: Vec<f64> = out
                    .iter()
                    .flat_map(|l| l.points.iter())
                    .filter(|p| p.is_finite())
                    .map(|p| p.x)
                    .collect();
                let c = match snap {
                    Some(s) if !earlier.is_empty() => earlier[s.index(earlier.len())],
                    _ => round(*x, *grid),
                };
                Line {
                    points: ys.iter().map(|&y| DVec2::new(c, round(y, *grid))).collect(),
                    anchors: pick(anchors),
                }
            }
            Spec::Copy {
                of,
                dy,
                from,
                to,
                anchors,
            } => {
                if i == 0 {
                    line(&[(10.0, 10.0), (60.0, 30.0)], &[])
                } else {
                    let src = &out[of.index(i)].points;
                    let (a, b) = (from.index(src.len()), to.index(src.len()));
                    let part = if a < b { &src[a..=b] } else { &src[..] };
                    Line {
                        points: part.iter().map(|p| *p + DVec2::new(0.0, *dy)).collect(),
                        anchors: pick(anchors),
                    }
                }
            }
        };
        out.push(l);
    }
    out
}

const TOL: f64 = 0.01;

/// The number of cases of a property: `default`, or `PROPTEST_CASES` if set (for longer
/// hunts).
fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The properties' seed: fixed, so a run of the suite is reproducible and cannot fail by
/// chance; `PROPTEST_RNG_SEED=N` hunts with another one.
fn seed() -> proptest::test_runner::RngSeed {
    if std::env::var_os("PROPTEST_RNG_SEED").is_some() {
        ProptestConfig::default().rng_seed
    } else {
        proptest::test_runner::RngSeed::Fixed(20261214)
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: cases(200),
        failure_persistence: None,
        rng_seed: seed(),
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_polylines_match_the_reference(specs in prop::collection::vec(spec(), 2..=15)) {
        let lines = build(&specs);
        let r = check_lines(&lines, TOL, 100);
        prop_assert!(r.is_ok(), "{}\nscene (tolerance {TOL}):\n{}", r.unwrap_err(), code(&lines));
    }

    /// What a piece's reach claims (`PieceBuf::reach`: the line goes on hidden, no deeper
    /// than the shallow depth) holds against the model, for a depth of a few tolerances.
    #[test]
    fn a_reach_runs_over_shallow_hidden_line_only(specs in prop::collection::vec(spec(), 2..=15)) {
        let lines = build(&specs);
        let r = common::check_reach(&lines, TOL, (3.0 * TOL, 3.0 * TOL), 1e-6);
        prop_assert!(r.is_ok(), "{}\nscene (tolerance {TOL}):\n{}", r.unwrap_err(), code(&lines));
    }
}

/// The reach check sees what it checks: a line that goes into a band at a slant reaches
/// as far as it is shallow, which the check accepts, and a claim deeper than the depth the
/// check allows is caught.
#[test]
fn the_reach_check_accepts_the_engine_and_catches_a_deeper_claim() {
    let lines = vec![
        line(&[(0.0, 0.0), (10.0, 0.0)], &[]),
        line(&[(0.0, 2.0), (10.0, 2.0)], &[0]),
        // Into the band at x = 5, 0.2 mm deeper each mm.
        line(&[(0.0, -1.0), (10.0, 1.0)], &[]),
    ];
    let checked = common::check_reach(&lines, TOL, (3.0 * TOL, 3.0 * TOL), 1e-6).unwrap();
    assert!(checked >= 10, "{checked} points checked");
    let err = common::check_reach(&lines, TOL, (0.5, 3.0 * TOL), 1e-6).unwrap_err();
    assert!(err.contains("deeper than"), "{err}");
}

// ---------------------------------------------------------------------------------------
// Random surfaces and views through the real pipeline.

#[derive(Debug, Clone)]
enum Term {
    /// a·sin(b·x + c)·cos(d·z)
    Wave(f64, f64, f64, f64),
    /// a·exp(−((x − b)² + (z − c)²)/d)
    Bump(f64, f64, f64, f64),
    /// a·x·z
    Saddle(f64),
}

fn num(v: f64) -> String {
    if v < 0.0 {
        format!("({v:.3})")
    } else {
        format!("{v:.3}")
    }
}

fn expression(terms: &[Term], constant: f64) -> String {
    let mut parts: Vec<String> = terms
        .iter()
        .map(|t| match *t {
            Term::Wave(a, b, c, d) => {
                format!("{}*sin({}*x+{})*cos({}*z)", num(a), num(b), num(c), num(d))
            }
            Term::Bump(a, b, c, d) => format!(
                "{}*exp(-((x-{})^2+(z-{})^2)/{})",
                num(a),
                num(b),
                num(c),
                num(d)
            ),
            Term::Saddle(a) => format!("{}*x*z", num(a)),
        })
        .collect();
    parts.push(num(constant));
    parts.join("+")
}

fn term() -> impl Strategy<Value = Term> {
    prop_oneof![
        (-2.0..2.0f64, 0.2..3.0f64, -3.0..3.0f64, 0.2..3.0f64)
            .prop_map(|(a, b, c, d)| Term::Wave(a, b, c, d)),
        (-2.0..2.0f64, -3.0..3.0f64, -3.0..3.0f64, 0.3..5.0f64)
            .prop_map(|(a, b, c, d)| Term::Bump(a, b, c, d)),
        (-0.5..0.5f64).prop_map(Term::Saddle),
    ]
}

/// A scene through the real pipeline.
#[derive(Debug, Clone)]
struct SceneCase {
    expr: String,
    grid: (usize, usize),
    lines: Lines,
    occlusion: Occlusion,
    refine: Refine,
    az: f64,
    el: f64,
}

impl std::fmt::Display for SceneCase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "expression {:?}, grid {}x{}, lines {:?}, occlusion {:?}, refine {:?}, view {},{}",
            self.expr,
            self.grid.0,
            self.grid.1,
            self.lines,
            self.occlusion,
            self.refine,
            self.az,
            self.el
        )
    }
}

/// The case's scene, prepared, and its items as lines for the model.
fn prepared(case: &SceneCase) -> Result<(Scene, Prepared, Vec<Line>), String> {
    let mut scene = Scene::new(Expression::parse(&case.expr).map_err(|e| e.to_string())?);
    scene.grid = case.grid;
    scene.lines = case.lines;
    scene.occlusion = case.occlusion;
    scene.refine = case.refine;
    scene.view = View::new(case.az, case.el).map_err(|e| e.to_string())?;
    let prepared = prepare(&scene).map_err(|e| e.to_string())?;
    let lines: Vec<Line> = prepared
        .items
        .iter()
        .map(|it| Line {
            points: it.points.to_vec(),
            anchors: it.anchors.iter().map(|&a| a as usize).collect(),
        })
        .collect();
    Ok((scene, prepared, lines))
}

/// Prepares the scene, runs the engine over its items and checks them.
fn check_scene(case: &SceneCase, n: usize) -> Result<Totals, String> {
    let (scene, _, lines) = prepared(case)?;
    check_lines(&lines, scene.tolerance, n).map_err(|e| {
        let mut s = format!("{e}\nscene: {case}");
        let _ = write!(s, "\nitems ({}):", lines.len());
        if lines.len() <= 40 {
            let _ = write!(s, "\n{}", code(&lines));
        }
        s
    })
}

fn scene_case() -> impl Strategy<Value = SceneCase> {
    // The diagonals too: with a square grid, vertices of many lines share a page X there.
    let az = prop_oneof![
        1 => Just(0.0),
        1 => Just(90.0),
        1 => Just(180.0),
        1 => Just(270.0),
        1 => prop::sample::select(vec![45.0, 135.0, 225.0, 315.0]),
        4 => 0.0..360.0f64,
    ];
    let el = prop_oneof![
        1 => Just(0.0),
        1 => Just(90.0),
        1 => Just(-90.0),
        4 => -89.0..89.0f64,
    ];
    let lines = prop::sample::select(vec![Lines::X, Lines::Z, Lines::Both]);
    let occlusion = prop_oneof![3 => Just(Occlusion::Lines), 1 => Just(Occlusion::Surface)];
    let refine = prop_oneof![
        2 => Just(Refine::Uniform(1)),
        1 => (2usize..=4).prop_map(Refine::Uniform),
        1 => (0.05..0.5f64).prop_map(Refine::Adaptive),
    ];
    (
        prop::collection::vec(term(), 1..=3),
        -1.0..1.0f64,
        prop_oneof![
            (2usize..=25, 2usize..=25),
            (2usize..=25).prop_map(|n| (n, n))
        ],
        lines,
        (occlusion, refine),
        az,
        el,
    )
        .prop_map(|(terms, c, grid, lines, (occlusion, refine), az, el)| {
            // The surface occluders (up to 8 lines per grid interval each way) and the
            // refinement multiply the lines, and the reference is quadratic: keep those
            // small.
            let (grid, refine) = match (occlusion, refine) {
                (Occlusion::Surface, Refine::Uniform(k)) => {
                    ((grid.0.min(4), grid.1.min(4)), Refine::Uniform(k.min(2)))
                }
                (Occlusion::Surface, r) => ((grid.0.min(4), grid.1.min(4)), r),
                (Occlusion::Lines, Refine::Uniform(1)) => (grid, refine),
                (Occlusion::Lines, r) => ((grid.0.min(12), grid.1.min(12)), r),
            };
            SceneCase {
                expr: expression(&terms, c),
                grid,
                lines,
                occlusion,
                refine,
                az,
                el,
            }
        })
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: cases(100),
        failure_persistence: None,
        rng_seed: seed(),
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_surfaces_match_the_reference(case in scene_case()) {
        let r = check_scene(&case, 16);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }

    /// An engine for each stripe between one to three cuts of the page, against the
    /// model.
    #[test]
    fn random_surfaces_cut_into_stripes_match_the_reference(
        case in scene_case(),
        ats in prop::collection::vec(prop_oneof![Just(0.5), 0.0..=1.0f64], 1..4),
    ) {
        let r = check_cut_scene(&case, &ats, 16);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }
}

/// [`check_scene`] with the page cut into stripes at the page X `ats` (fractions of the
/// items' X range, clamped to it), each stripe with its own engine as for a large scene:
/// the pieces joined again across the cuts are held to the same model, and they draw what
/// the uncut engine draws to within rounding, a few tolerances at each place a line
/// crosses a cut.
fn check_cut_scene(case: &SceneCase, ats: &[f64], n: usize) -> Result<(), String> {
    let (scene, prepared, lines) = prepared(case)?;
    let items = &prepared.items;
    let xs = || {
        lines
            .iter()
            .flat_map(|l| &l.points)
            .filter(|p| p.is_finite())
            .map(|p| p.x)
    };
    let (lo, hi) = (
        xs().fold(f64::INFINITY, f64::min),
        xs().fold(f64::NEG_INFINITY, f64::max),
    );
    if lo >= hi {
        return Ok(());
    }
    let mut cuts: Vec<f64> = ats.iter().map(|at| lo + (hi - lo) * at).collect();
    cuts.sort_by(f64::total_cmp);
    cuts.dedup();
    let split = pieces_with_cuts(items, scene.tolerance, &cuts);
    let whole = pieces_with_cuts(items, scene.tolerance, &[]);
    let context = |e: String| {
        let mut s = format!("{e}\nscene: {case}, cut at {cuts:?} (of {lo}..{hi})");
        if lines.len() <= 40 {
            let _ = write!(s, "\n{}", code(&lines));
        }
        s
    };
    check_pieces(&lines, &split, scene.tolerance, n).map_err(context)?;
    // Crossings of a cut: where the two can differ (a piece within the tolerance on one
    // side that the other side's continuation makes seen, rounding at the added point).
    let crossings: usize = lines
        .iter()
        .map(|l| {
            l.points
                .windows(2)
                .filter(|w| w[0].is_finite() && w[1].is_finite())
                .map(|w| {
                    cuts.iter()
                        .filter(|&&c| (w[0].x < c) != (w[1].x < c))
                        .count()
                })
                .sum::<usize>()
        })
        .sum();
    let drawn = |p: &[Pieces]| -> f64 { p.iter().flatten().map(|(q, _)| length(q)).sum() };
    let (a, b) = (drawn(&split), drawn(&whole));
    let slack = 1e-9 * b.max(1.0) + 4.0 * scene.tolerance * crossings as f64;
    if (a - b).abs() > slack {
        return Err(context(format!(
            "cut drawing {a} mm, uncut {b} mm: more apart than {slack} mm"
        )));
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Fixed scenes.

/// Checks a fixed scene and that the engine draws within 0.1% of the clearly visible length.
fn fixed(expr: &str, grid: usize, lines: Lines, az: f64, el: f64) -> Totals {
    fixed_with(
        expr,
        grid,
        lines,
        Occlusion::Lines,
        Refine::Uniform(1),
        az,
        el,
    )
}

/// [`fixed`] with the occlusion and refinement of the pipeline given.
fn fixed_with(
    expr: &str,
    grid: usize,
    lines: Lines,
    occlusion: Occlusion,
    refine: Refine,
    az: f64,
    el: f64,
) -> Totals {
    let case = SceneCase {
        expr: expr.to_string(),
        grid: (grid, grid),
        lines,
        occlusion,
        refine,
        az,
        el,
    };
    let t = check_scene(&case, 16).unwrap_or_else(|e| panic!("{e}"));
    assert!(t.spec > 0.0, "{case}: nothing clearly visible: {t:?}");
    // What is drawn lies between what is clearly visible and that plus the length within
    // the tolerance of a change of visibility (neither clearly visible nor clearly hidden;
    // it grows with the occluder lines near contours).
    let unclear = t.total - t.spec - t.hidden;
    let slack = 1e-6 * t.total;
    assert!(
        t.drawn >= t.spec - slack && t.drawn <= t.spec + unclear + slack,
        "{case}: drawn {} mm, clearly visible {} mm (differ by {:.4}%), unclear {} mm, \
         total {} mm, clearly hidden {} mm",
        t.drawn,
        t.spec,
        100.0 * (t.drawn - t.spec) / t.spec,
        unclear,
        t.total,
        t.hidden
    );
    t
}

#[test]
fn wave_at_30_30() {
    for lines in [Lines::X, Lines::Z, Lines::Both] {
        let t = fixed("sin(x)*cos(z)", 20, lines, 30.0, 30.0);
        assert!(t.hidden > 0.0, "{lines:?}: something must be hidden: {t:?}");
    }
}

#[test]
fn gaussian_edge_on_from_the_front() {
    for lines in [Lines::X, Lines::Z, Lines::Both] {
        fixed("exp(-(x^2+z^2))", 20, lines, 0.0, 0.0);
    }
}

#[test]
fn gaussian_from_the_side_with_edge_on_x_lines() {
    for lines in [Lines::X, Lines::Z, Lines::Both] {
        fixed("exp(-(x^2+z^2))", 20, lines, 90.0, 20.0);
    }
}

#[test]
fn gaussian_straight_down() {
    for lines in [Lines::X, Lines::Z, Lines::Both] {
        let t = fixed("exp(-(x^2+z^2))", 20, lines, 45.0, 90.0);
        assert!(
            (t.drawn - t.total).abs() < 1e-6 * t.total,
            "{lines:?}: from straight above everything is seen: {t:?}"
        );
    }
}

#[test]
fn flat_surface_edge_on_is_one_line() {
    for lines in [Lines::X, Lines::Both] {
        let t = fixed("1", 7, lines, 0.0, 0.0);
        assert!((t.drawn - 190.0).abs() < 1e-6, "{lines:?}: {t:?}");
    }
}

#[test]
fn wave_from_below_and_behind() {
    for lines in [Lines::X, Lines::Z, Lines::Both] {
        fixed("sin(x)*cos(z)", 20, lines, 200.0, -35.0);
    }
}

#[test]
fn wave_with_the_default_pipeline() {
    // Surface occluders and adaptive sampling: many more lines, most of them hidden.
    for lines in [Lines::X, Lines::Both] {
        fixed_with(
            "sin(x)*cos(z)",
            5,
            lines,
            Occlusion::Surface,
            Refine::Adaptive(0.05),
            30.0,
            30.0,
        );
    }
}

#[test]
fn nearly_vertical_segment_among_vertical_lines() {
    // A segment 1e-9 mm wide and 34 mm tall, next to vertical lines at the same X.
    let lines = vec![
        line(&[(46.0, 0.0), (46.0, 0.0)], &[]),
        line(&[(46.0, 0.0), (46.0, 0.0)], &[]),
        line(
            &[
                (26.230895056316484, 0.0),
                (39.23306695067792, 40.77804710916157),
                (80.55877760594987, 0.0),
                (85.93273355062291, 0.0),
                (91.30668949529594, 0.0),
            ],
            &[],
        ),
        line(
            &[
                (46.0, 0.0),
                (46.0, 0.0),
                (46.0, 42.546505613518775),
                (46.0, 0.0),
            ],
            &[],
        ),
        line(
            &[
                (46.0, 0.0),
                (46.0, 0.0),
                (46.0, 42.546505613518775),
                (46.0, 0.0),
            ],
            &[],
        ),
        line(
            &[
                (47.005158714315805, 0.0),
                (45.329972607102796, 49.652695523065304),
                (24.092031620400086, 0.0),
                (22.41684551318708, 0.0),
                (20.74165940597407, 0.0),
                (19.066473298761064, 0.0),
                (17.391287191548056, 0.0),
                (15.716101084335051, 0.0),
                (14.040914977122043, 0.0),
                (12.365728869909034, 0.0),
                (10.690542762696026, 0.0),
                (9.015356655483018, 0.0),
                (7.3401705482700095, 0.0),
                (5.664984441057001, 0.0),
                (0.0, 0.0),
            ],
            &[],
        ),
        line(
            &[
                (82.94121931727781, 0.0),
                (72.76526696385915, 0.0),
                (72.25300755021905, 0.0),
                (71.74074813657896, 0.0),
                (61.94346335517304, 0.0),
                (52.14175025328721, 0.0),
                (48.29048762945817, 0.0),
                (42.017796209864876, 4.057910306800845),
                (41.39731785286538, 0.0),
                (40.885058439225276, 0.0),
                (31.681495891316104, 0.0),
                (25.77463994855085, 0.0),
                (25.262380534910754, 0.0),
                (19.058824339835326, 0.0),
                (15.475757339141893, 0.0),
                (9.673703351349886, 0.0),
                (0.0, 0.0),
            ],
            &[2],
        ),
        line(&[(0.0, 0.0), (2.0, 0.0)], &[]),
        line(
            &[(0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)],
            &[],
        ),
        line(
            &[
                (56.0, 0.0),
                (46.000000001, 0.0),
                (46.0, 34.0),
                (44.0, 0.0),
                (42.0, 0.0),
                (37.0, 0.0),
            ],
            &[],
        ),
    ];
    check_lines(&lines, TOL, 100).unwrap_or_else(|e| panic!("{e}\n{}", code(&lines)));
}

// ---------------------------------------------------------------------------------------
// Regressions: cases the reference found, kept as fixed inputs.

/// A vertical run's strip reaches its anchor at every X where the anchor is defined, the
/// ends of its parts between breaks included. (Found by the reference: at the first vertex
/// after a break, X = 6, `anchor_value` took the segment ending there, the break; fixed in
/// f1cfa25.)
#[test]
fn vertical_run_reaches_its_anchor_after_a_break() {
    let p = |x: f64, y: f64| DVec2::new(x, y);
    let nan = f64::NAN;
    let front = [
        p(0.0, 0.0),
        p(4.0, 0.0),
        p(nan, nan),
        p(6.0, 0.0),
        p(10.0, 0.0),
    ];
    let anchor = Anchor::new(&front).expect("monotone");
    for c in [0.0, 4.0, 6.0, 10.0] {
        let mut h = Horizon::new(TOL);
        h.process(&front, None);
        // The surface from the front line up to y = 3 at X = c, seen edge-on.
        h.process(&[p(c, 2.0), p(c, 3.0)], Some(&anchor));
        let covered = h.covered_at(c);
        assert_eq!(
            covered,
            vec![(0.0, 3.0)],
            "at X = {c} the strip from the vertical run (2..3) down to its anchor (0) \
             must be covered"
        );
        let behind = h.process(&[p(c, 0.0), p(c, 3.0)], None);
        assert!(
            behind.is_empty(),
            "at X = {c} a line behind that strip must be hidden, got {behind:?}"
        );
    }
}

/// A lone point of an anchor (a break on both sides of it) has no segment, so a strip
/// joined to it is open there. (Found by `random_polylines_match_the_reference` about one
/// run in 20 while its seed was random: the engine let the lone point answer at its X, so
/// the vertical run at X = 88.197 covered down to it and hid a line behind from 0 to
/// 31.23; the reference drew that line whole.)
#[test]
fn a_lone_anchor_point_joins_no_strip() {
    let nan = f64::NAN;
    let lines = vec![
        line(&[(88.197, 0.0), (nan, nan), (86.197, 0.0)], &[]),
        line(&[(88.197, 27.38), (88.197, 31.23)], &[0]),
        line(&[(88.197, 0.0), (88.197, 35.49)], &[]),
    ];
    check_lines(&lines, TOL, 100).unwrap();
    let third: f64 = run_engine(&lines, TOL)[2]
        .iter()
        .map(|(p, _)| length(p))
        .sum();
    assert!(
        (third - (35.49 - 31.23 + 27.38)).abs() < 1e-9,
        "the third line is hidden only behind the second one: {third}"
    );
}

/// A vertical run (an edge-on line) covers only its own X. Two lines without anchors cover
/// only themselves, on both sides of it. (A work-in-progress fast path for one band once
/// let the vertical run's interval at X = 10 leak into the slabs on both sides when the
/// third line crossed X = 10: all of 0..20 between the two lines was covered.)
#[test]
fn a_vertical_run_covers_only_its_own_x() {
    let p = |x: f64, y: f64| DVec2::new(x, y);
    let mut h = Horizon::new(TOL);
    h.process(&[p(0.0, 10.0), p(20.0, 10.0)], None);
    h.process(&[p(10.0, 0.0), p(10.0, 20.0)], None);
    h.process(&[p(0.0, 5.0), p(20.0, 5.0)], None);
    assert_eq!(h.covered_at(10.0), vec![(0.0, 20.0)]);
    for x in [9.0, 11.0] {
        assert_eq!(
            h.covered_at(x),
            vec![(5.0, 5.0), (10.0, 10.0)],
            "at X = {x} only the two lines are covered"
        );
    }
    let between = h.process(&[p(0.0, 7.0), p(20.0, 7.0)], None);
    assert_eq!(
        between.iter().map(|q| length(q)).sum::<f64>(),
        20.0,
        "{between:?}"
    );
}

#[test]
fn lines_without_anchors_leave_the_gap_between_them_open() {
    // Found by the random polylines against a work-in-progress fast path of the engine:
    // a line between two lines that cover only themselves was hidden over 1.5..2.
    let lines = vec![
        line(
            &[
                (0.0, 0.0),
                (24.73098591056322, 0.0),
                (49.46197182112644, 0.0),
                (74.19295773168966, 42.012446638823484),
            ],
            &[],
        ),
        line(
            &[
                (0.0, 0.0),
                (0.5, 0.0),
                (1.0, 0.0),
                (1.5000000000000002, 14.629628104004592),
                (2.0, 36.39717092622458),
            ],
            &[],
        ),
        line(
            &[
                (83.56372025809249, 0.0),
                (55.70914683872833, 0.0),
                (27.854573419364165, 45.19521229511845),
                (0.0, 0.0),
            ],
            &[],
        ),
    ];
    check_lines(&lines, TOL, 100).unwrap_or_else(|e| panic!("{e}\n{}", code(&lines)));
}

#[test]
fn a_hidden_sliver_narrower_than_the_join_distance_may_be_drawn_over() {
    // Line 1 ends in a segment 1e-9 mm wide and 47 mm tall; the strip of line 2 reaches
    // up to it, so line 3 is hidden there over less than JOIN_MM, and the engine joins its
    // pieces across.
    let lines = vec![
        line(&[(42.25174555120562, 0.0), (42.25174555120562, 0.0)], &[]),
        line(
            &[
                (64.32399234919761, 0.0),
                (49.61254582031658, 0.0),
                (42.25174555120562, 0.0),
                (42.25174555020563, 47.65145676530471),
            ],
            &[],
        ),
        line(&[(81.11428079201832, 0.0), (0.0, 0.0)], &[1]),
        line(
            &[
                (94.92696770983196, 0.0),
                (47.60078139610799, 0.0),
                (45.64486308898458, 16.062860843265895),
                (24.932913197726464, 0.0),
                (0.0, 0.0),
            ],
            &[],
        ),
    ];
    check_lines(&lines, TOL, 100).unwrap_or_else(|e| panic!("{e}\n{}", code(&lines)));
}

// ---------------------------------------------------------------------------------------
// The tie rule (module doc of `horizon`), where it cuts pieces that are seen elsewhere.

/// A stretch that stays within the tolerance of the silhouette while running parallel
/// to the bound it is near (slopes within `TIE_SLOPE`) is a tie and is never drawn, even
/// when the same line goes on visibly (module doc of `horizon`): which side of the bound
/// rounding puts it on must not decide whether it is inked twice. Here the line lies
/// 0.005 mm below a line for 10 mm, then rises 5 mm into the open: only the rise is drawn.
#[test]
fn a_tie_along_a_line_is_not_drawn_where_the_line_then_rises() {
    let p = |x: f64, y: f64| DVec2::new(x, y);
    let mut h = Horizon::new(TOL);
    h.process(&[p(0.0, 0.0), p(10.0, 0.0)], None);
    let line = [p(0.0, 0.005), p(10.0, 0.005), p(12.0, 5.0)];
    let pieces = h.process(&line, None);
    let rise = length(&line[1..]);
    let drawn: f64 = pieces.iter().map(|q| length(q)).sum();
    assert!(
        (drawn - rise).abs() < 1e-9,
        "only the rise ({rise} mm) is drawn, got {drawn} mm in {pieces:?}"
    );
}

/// The same rule where the line comes from the open: the part in the open is drawn, the
/// parallel stretch along the other line is not; a line that leaves the bound at a slope
/// beyond `TIE_SLOPE` is a crossing and is drawn whole.
#[test]
fn a_tie_is_cut_from_a_piece_but_a_crossing_is_not() {
    let p = |x: f64, y: f64| DVec2::new(x, y);
    let mut h = Horizon::new(TOL);
    h.process(&[p(0.0, 0.0), p(10.0, 0.0)], None);
    let pieces = h.clone().process(&[p(-5.0, -0.005), p(10.0, -0.005)], None);
    let drawn: f64 = pieces.iter().map(|q| length(q)).sum();
    assert!(
        (drawn - 5.0).abs() < 1e-9,
        "the 5 mm in the open, got {drawn} in {pieces:?}"
    );
    let line = [p(-5.0, -0.005), p(10.0, -0.0051)];
    let pieces = h.process(&line, None);
    let drawn: f64 = pieces.iter().map(|q| length(q)).sum();
    assert!(
        (drawn - length(&line)).abs() < 1e-9,
        "slope 7e-6 against 0: not parallel, drawn whole, got {drawn} in {pieces:?}"
    );
}

/// At azimuth 45 the two families' grid vertices fall on the same page X, so a visible
/// stretch often resumes a hair past a vertex, after a tie left out: the piece must turn
/// the corner there, not cut across it (as it did before the fix of the fuzz finding
/// `far-slanted-retrace`: "a stretch … that is not on one segment of the line"; a corner
/// of `floor(x)*z` at grid 200 was cut by 0.06 mm).
#[test]
fn spiky_wireframe_at_45_turns_its_corners() {
    fixed("sin(20*x)*sin(20*z)", 40, Lines::Both, 45.0, 10.0);
}

/// Found by the random surfaces once they looked at the diagonals with square grids: at
/// azimuth 225, elevation 0, a piece of the bump's x-line continued a hair past the
/// vertex (116.875, 107.272) and cut across it, 1.2 mm off the line, before the fix of
/// `far-slanted-retrace`; with the page cut in two or not.
#[test]
fn a_bump_seen_level_along_the_diagonal_turns_its_corners() {
    let case = SceneCase {
        expr: "(-1.729)*exp(-((x-(-2.584))^2+(z-0.000)^2)/0.300)+0.000".to_string(),
        grid: (5, 5),
        lines: Lines::X,
        occlusion: Occlusion::Lines,
        refine: Refine::Uniform(2),
        az: 225.0,
        el: 0.0,
    };
    check_scene(&case, 16).unwrap_or_else(|e| panic!("{e}"));
    for ats in [&[0.5][..], &[0.25, 0.5, 0.75]] {
        check_cut_scene(&case, ats, 16).unwrap_or_else(|e| panic!("{e}"));
    }
}

/// Found with `PROPTEST_CASES=3000` and other seeds (a helper's hunt: 8 cases, all at
/// elevation 0 on a diagonal): lines that lie along the silhouette, reached at each vertex
/// by a crossing a few ulps short of it. Each continuation past such a gap dropped the point
/// as allowed (within `JOIN_MM` of the chord), but the stretches after it then replaced the
/// next point, so the chord ran on past the vertex: the middle of five vertices 8.7e-7 mm
/// off it in the first case, one vertex 7.4e-3 mm off in the second, 1.7e-3 mm in the
/// third.
#[test]
fn lines_along_the_silhouette_keep_their_vertices() {
    let case = |expr: &str, grid, lines, occlusion, refine, az| SceneCase {
        expr: expr.to_string(),
        grid: (grid, grid),
        lines,
        occlusion,
        refine,
        az,
        el: 0.0,
    };
    for case in [
        case(
            "(-0.133)*exp(-((x-(-2.038))^2+(z-0.000)^2)/2.265)+(-0.462)*x*z+0.000",
            4,
            Lines::X,
            Occlusion::Surface,
            Refine::Uniform(1),
            135.0,
        ),
        case(
            "(-0.150)*exp(-((x-0.728)^2+(z-0.127)^2)/3.104)+0.000",
            11,
            Lines::Z,
            Occlusion::Lines,
            Refine::Uniform(1),
            135.0,
        ),
        case(
            "0.854*exp(-((x-0.000)^2+(z-0.120)^2)/1.481)+0.000",
            8,
            Lines::Both,
            Occlusion::Lines,
            Refine::Uniform(2),
            135.0,
        ),
    ] {
        check_scene(&case, 16).unwrap_or_else(|e| panic!("{e}"));
        for ats in [&[0.5][..], &[0.25, 0.5, 0.75]] {
            check_cut_scene(&case, ats, 16).unwrap_or_else(|e| panic!("{e}"));
        }
    }
}
