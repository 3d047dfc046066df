//! Hidden-line removal cut into stripes (`horizon::stripes`) against one engine: the same
//! paths up to rounding, whatever the number of stripes and threads; the pieces a cut
//! splits so that one half does not qualify alone; the cases the stripes cannot do
//! exactly, which fall back to one engine.

use glam::DVec2;
use horizon::drawing::{Family, Path};
use horizon::expr::Expression;
use horizon::scene::{
    prepare, remove_hidden_in_stripes, remove_hidden_with, shallow_depth, Items, Scene,
};
use horizon::stripes::{layout, remove_hidden_striped, Layout, Mismatch};
use horizon::view::View;
use horizon::{Lines, Occlusion};

/// How far apart, page mm, a point of the striped paths may be from one engine's: a
/// segment cut at a window edge or a cut gives crossings that differ in the last bits.
const ROUNDING_MM: f64 = 1e-9;

/// The same paths, points within [`ROUNDING_MM`].
fn same_up_to_rounding(a: &[Path], b: &[Path]) -> Result<(), String> {
    if a.len() != b.len() {
        return Err(format!("{} paths against {}", a.len(), b.len()));
    }
    for (n, (p, q)) in a.iter().zip(b).enumerate() {
        if (p.family, p.kind, p.at) != (q.family, q.kind, q.at) {
            return Err(format!(
                "path {n}: {:?} against {:?}",
                (p.family, p.kind),
                (q.family, q.kind)
            ));
        }
        if p.points.len() != q.points.len() {
            return Err(format!(
                "path {n}: {} points against {}",
                p.points.len(),
                q.points.len()
            ));
        }
        for (k, (u, v)) in p.points.iter().zip(&q.points).enumerate() {
            if u.distance(*v) > ROUNDING_MM {
                return Err(format!("path {n} point {k}: {u} against {v}"));
            }
        }
    }
    Ok(())
}

fn scene(expr: &str, grid: usize) -> Scene {
    let mut s = Scene::new(Expression::parse(expr).unwrap());
    s.grid = (grid, grid);
    s
}

/// Scenes of every kind the pipeline makes: wireframes, one family, edge-on families
/// (vertical runs), holes (cut and undefined values), hidden runs wanted.
fn scenes() -> Vec<(String, Scene)> {
    let mut out = Vec::new();
    for (expr, grid) in [
        ("sin(x)*cos(z)", 60),
        ("exp(-(x^2+z^2))", 50),
        ("tanh(5*x)", 40),
        ("sqrt(1-x^2-z^2)", 50),
        ("sin(1/x)", 30),
    ] {
        out.push((format!("{expr} {grid}"), scene(expr, grid)));
    }
    let mut s = scene("1/(x*z)", 40);
    s.y_range = Some((-5.0, 5.0));
    out.push(("1/(x*z) cut".into(), s));
    for (az, el) in [(0.0, 30.0), (90.0, 10.0), (120.0, 20.0), (200.0, -30.0)] {
        let mut s = scene("sin(x)*cos(z)", 40);
        s.view = View::new(az, el).unwrap();
        out.push((format!("view {az},{el}"), s));
    }
    for lines in [Lines::X, Lines::Z] {
        let mut s = scene("sin(x)*cos(z)", 50);
        s.lines = lines;
        s.occlusion = Occlusion::Lines;
        out.push((format!("{lines:?} lines only"), s));
    }
    let mut s = scene("sin(x)*cos(z)", 50);
    s.occlusion = Occlusion::Lines;
    out.push(("occlusion lines".into(), s));
    let mut s = scene("exp(-(x^2+z^2))", 50);
    s.want_hidden = true;
    out.push(("hidden wanted".into(), s));
    out
}

#[test]
fn stripes_draw_what_one_engine_draws() {
    let mut striped = 0;
    for (name, s) in scenes() {
        let p = prepare(&s).unwrap();
        let (one, _, one_stats) = remove_hidden_in_stripes(
            &p.items,
            (s.tolerance, shallow_depth(&s, &p)),
            s.want_hidden,
            1,
        );
        for n in [2, 3, 5, 8] {
            let lay = layout(&p.items, n).expect("points spread over page X");
            if let Ok((paths, _, stats)) = remove_hidden_striped(
                &p.items,
                (s.tolerance, shallow_depth(&s, &p)),
                s.want_hidden,
                &lay,
            ) {
                striped += 1;
                same_up_to_rounding(&one, &paths)
                    .unwrap_or_else(|e| panic!("{name}, {n} stripes: {e}"));
                assert_eq!(stats.segments_in, one_stats.segments_in, "{name}");
            }
            // Whatever the stripes could do, the stage as a whole is one engine's.
            let (all, _, _) = remove_hidden_in_stripes(
                &p.items,
                (s.tolerance, shallow_depth(&s, &p)),
                s.want_hidden,
                n,
            );
            same_up_to_rounding(&one, &all).unwrap_or_else(|e| panic!("{name}, {n}: {e}"));
        }
    }
    // Most of them are done in stripes, not by the fallback.
    assert!(striped >= 40, "only {striped} of 56 striped");
}

#[test]
fn the_drawing_does_not_depend_on_the_threads() {
    let s = scene("sin(x)*cos(z)", 80);
    let p = prepare(&s).unwrap();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            remove_hidden_in_stripes(&p.items, (s.tolerance, shallow_depth(&s, &p)), false, 4)
        })
    };
    let one = run(1);
    assert_eq!(one, run(2));
    assert_eq!(one, run(3));
}

#[test]
fn cuts_avoid_every_point_and_overlaps_stay_inside_the_neighbours() {
    let mut s = scene("sin(x)*cos(z)", 40);
    s.view = View::new(0.0, 30.0).unwrap(); // z-lines vertical: many points share an X
    let p = prepare(&s).unwrap();
    for n in [2, 4, 16, 32] {
        let lay = layout(&p.items, n).unwrap();
        assert!(!lay.cuts.is_empty() && lay.cuts.len() < n, "{n}: {lay:?}");
        assert!(lay.cuts.windows(2).all(|w| w[0] < w[1]));
        assert!(p.items.points().iter().all(|q| !lay.cuts.contains(&q.x)));
        let narrowest = lay
            .cuts
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(f64::INFINITY, f64::min);
        assert!(lay.overlap > 0.0 && lay.overlap <= 0.25 * narrowest + 1e-12);
    }
    // A small scene is not cut by default.
    assert_eq!(horizon::stripes::stripe_count(p.items.points().len()), 1);
}

/// A band covering page Y 0..50 over X 0..100 (two occluder lines joined by surface),
/// then `line`, drawn.
fn over_band(line: &[(f64, f64)]) -> Items {
    let pl =
        |pts: &[(f64, f64)]| -> Vec<DVec2> { pts.iter().map(|&(x, y)| DVec2::new(x, y)).collect() };
    let mut items = Items::new();
    let hide = items.add_curve(false, Family::X, usize::MAX, 0.0);
    items.push(&pl(&[(0.0, 0.0), (100.0, 0.0)]), &[], hide);
    items.push(&pl(&[(0.0, 50.0), (100.0, 50.0)]), &[0], hide);
    let c = items.add_curve(true, Family::X, 0, 1.0);
    items.push(&pl(line), &[], c);
    items
}

/// One cut at X 50, windows reaching 2 mm beyond it.
fn cut_at_50() -> Layout {
    Layout {
        cuts: vec![50.0],
        overlap: 2.0,
    }
}

const TOL: f64 = 0.01;

#[test]
fn a_piece_that_qualifies_on_one_side_of_a_cut_only_is_drawn_whole() {
    for line in [
        // Beyond the tolerance left of the cut, within it right of it up to its end in
        // the overlap: the left stripe saw the piece whole.
        vec![(10.0, 51.0), (20.0, 50.003), (51.0, 50.004)],
        // The mirror image: the right stripe saw it whole.
        vec![(49.0, 50.004), (80.0, 50.003), (90.0, 51.0)],
        // Right to left.
        vec![(51.0, 50.004), (20.0, 50.003), (10.0, 51.0)],
        // Within the tolerance near the cut on both sides, beyond it in both overlaps.
        vec![(30.0, 50.002), (49.0, 50.004), (60.0, 51.0)],
    ] {
        let items = over_band(&line);
        let (one, _, _) = remove_hidden_in_stripes(&items, (TOL, 2.0 * TOL), false, 1);
        assert_eq!(one.len(), 1, "{line:?}: one engine draws it");
        let (paths, _, _) = remove_hidden_striped(&items, (TOL, 2.0 * TOL), false, &cut_at_50())
            .unwrap_or_else(|_| panic!("{line:?}: done in stripes"));
        same_up_to_rounding(&one, &paths).unwrap_or_else(|e| panic!("{line:?}: {e}"));
        // The cut left no vertex: the piece has the line's own points.
        assert_eq!(paths[0].points.len(), one[0].points.len());
    }
}

/// The items over the band for `line` cannot be done in the stripes of the cut at 50, and
/// the stage as a whole draws what one engine draws.
fn falls_back_to_one_engine(line: &[(f64, f64)]) -> Vec<Path> {
    let items = over_band(line);
    let tol = (TOL, 2.0 * TOL);
    assert_eq!(
        remove_hidden_striped(&items, tol, false, &cut_at_50()).map(|_| ()),
        Err(Mismatch)
    );
    let (one, _, _) = remove_hidden_in_stripes(&items, tol, false, 1);
    assert_eq!(remove_hidden_in_stripes(&items, tol, false, 2).0, one);
    one
}

#[test]
fn a_piece_neither_stripe_saw_whole_falls_back_to_one_engine() {
    // Beyond the tolerance only far left of the cut, within it from there to 70: the
    // right stripe sees nothing to draw, the left one sees the piece only up to 52.
    let one = falls_back_to_one_engine(&[(10.0, 51.0), (20.0, 50.003), (70.0, 50.004)]);
    assert_eq!(one.len(), 1);
}

#[test]
fn a_line_that_turns_back_across_a_cut_falls_back_to_one_engine() {
    falls_back_to_one_engine(&[(40.0, 60.0), (60.0, 61.0), (45.0, 62.0)]);
}

#[test]
fn default_stripes_keep_the_scene_as_one_engine_draws_it() {
    // Large enough to be cut by default (2 stripes).
    let s = scene("sin(x)*cos(z)", 400);
    let p = prepare(&s).unwrap();
    let segments = p.items.points().len() - p.items.len();
    assert!(horizon::stripes::stripe_count(segments) >= 2);
    let (striped, _, _) = remove_hidden_with(&p.items, s.tolerance, shallow_depth(&s, &p), false);
    let (one, _, _) =
        remove_hidden_in_stripes(&p.items, (s.tolerance, shallow_depth(&s, &p)), false, 1);
    same_up_to_rounding(&one, &striped).unwrap();
}

/// The ends carried on to folds (`horizon::contour`) are where one engine carries them:
/// each stripe reports how far its pieces' ends reach, and the reach is joined across the
/// cuts and across the items of a curve as one engine joins it.
#[test]
fn stripes_carry_ends_on_to_folds_as_one_engine_does() {
    for (expr, grid) in [("exp(-(x^2+z^2))", 400), ("sin(x)*cos(z)", 400)] {
        let s = scene(expr, grid);
        let p = prepare(&s).unwrap();
        let shallow = shallow_depth(&s, &p);
        let fixed = |stripes: usize| {
            let (mut paths, reach, _) =
                remove_hidden_in_stripes(&p.items, (s.tolerance, shallow), false, stripes);
            horizon::scene::fix_fold_ends(&s, &p, &mut paths, &reach);
            paths
        };
        let one = fixed(1);
        // Something was carried on (fixing added points), and the stripes did the work.
        let (unfixed, _, _) = remove_hidden_in_stripes(&p.items, (s.tolerance, shallow), false, 1);
        let count = |v: &[Path]| v.iter().map(|p| p.points.len()).sum::<usize>();
        assert!(count(&one) > count(&unfixed), "{expr}: nothing carried on");
        for n in [2, 4] {
            let lay = layout(&p.items, n).unwrap();
            let striped = remove_hidden_striped(&p.items, (s.tolerance, shallow), false, &lay);
            assert!(striped.is_ok(), "{expr}, {n}: fell back to one engine");
            same_up_to_rounding(&one, &fixed(n)).unwrap_or_else(|e| panic!("{expr}, {n}: {e}"));
        }
    }
}
