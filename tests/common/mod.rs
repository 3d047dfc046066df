//! What tests/reference.rs and tests/corpus.rs share: a brute-force model of the silhouette
//! ([`reference`]) and the check of the engine's pieces against it ([`check_lines`]).
//!
//! The model (module [`reference`]) knows nothing of slabs or bands: it keeps every strip
//! of surface added so far as a plain list (each line's segments, split where its anchors
//! change, with the first anchor defined there) and answers "what is covered at page X" by
//! scanning them. Each line is sampled densely — uniformly along every segment, plus every
//! X where the covered region can change (vertices of earlier lines and anchors), every X
//! where the line crosses a bound of an earlier strip, and points between those — and every
//! sample is classified:
//!
//! * **hidden**: strictly inside (by [`reference::DELTA`], plus the rounding of X times the
//!   slopes) an earlier strip; the engine must not draw it;
//! * **touch**: within that of the covered region; anything goes;
//! * **outside**: farther than that from it. A maximal run of consecutive outside samples
//!   is one visible piece (every crossing is a sample, so nothing hides between them). If
//!   some sample of the run is *far* — farther from every strip than the tolerance grown
//!   perpendicular to that strip's bound, `tol·sqrt(1+s²)` vertically — the engine must
//!   draw every sample of the run: it draws a piece from exact crossing to exact crossing
//!   as soon as it gets farther than the tolerance somewhere.
//!
//! Two behaviours of the engine that differ from that rule end a run in the model too, so
//! that the random tests look for other faults: where the line passes from below everything covered into the open (the engine
//! starts a piece of another kind there), and where it runs parallel to the nearest bound
//! (the engine drops such a stretch unless it is significant itself).
//!
//! Vertical lines (edge-on views) are classified at their X against the covered intervals
//! there (earlier vertical lines included, each as its hull extended to its anchor) and
//! against the hull of their own earlier points, which hides what lies behind it.
//!
//! Drawn lengths are bounded by the model too: at least the length of the must-draw runs,
//! at most the total less the length between consecutive hidden samples; and for fixed
//! scenes the drawn length is within 0.1% of the length of the significant pieces.
//!
//! Each test crate that says `mod common;` compiles its own copy and uses only part of
//! it; the rest would be dead code there, hence the `allow`.
#![allow(dead_code)]

pub mod reference;

use glam::DVec2;
use horizon::horizon::{Anchor, Horizon, Kind, PieceBuf, JOIN_MM};
use std::fmt::Write as _;

/// A line handed to the engine: page points, and the indices of its anchors (earlier
/// lines; at each page X the strip reaches to the first of them defined there).
#[derive(Debug, Clone)]
pub struct Line {
    pub points: Vec<DVec2>,
    pub anchors: Vec<usize>,
}

use reference::{Class, Model, Verdict};

/// The pieces the engine gives one line, each with its kind.
pub type Pieces = Vec<(Vec<DVec2>, Kind)>;

/// Runs `engine` over `lines` exactly as `scene::remove_hidden` does (each anchor made when
/// a line first names it), handing `visit` each line's pieces as they come.
pub fn each_line(
    lines: &[Line],
    mut engine: Horizon,
    mut visit: impl FnMut(usize, &Line, &PieceBuf) -> Result<(), String>,
) -> Result<(), String> {
    let mut anchors: Vec<Option<Option<Anchor>>> = vec![None; lines.len()];
    let mut buf = PieceBuf::default();
    for (i, line) in lines.iter().enumerate() {
        for &a in &line.anchors {
            if anchors[a].is_none() {
                anchors[a] = Some(Anchor::new(&lines[a].points));
            }
        }
        let list: Vec<&Anchor> = line
            .anchors
            .iter()
            .filter_map(|&a| anchors[a].as_ref().and_then(|x| x.as_ref()))
            .collect();
        buf.clear();
        engine.process_into(&line.points, &list, &mut buf, None);
        visit(i, line, &buf)?;
    }
    Ok(())
}

/// Runs the engine over `lines` exactly as `scene::remove_hidden` does, keeping every
/// line's pieces.
pub fn run_engine(lines: &[Line], tol: f64) -> Vec<Pieces> {
    let mut out = Vec::with_capacity(lines.len());
    each_line(lines, Horizon::new(tol), |_, _, buf| {
        out.push(
            buf.pieces()
                .zip(buf.kinds.iter().copied())
                .map(|(p, k)| (p.to_vec(), k))
                .collect(),
        );
        Ok(())
    })
    .expect("collecting pieces cannot fail");
    out
}

/// The arc-length intervals that the stretches of `piece` cover along the vertical line
/// through the Ys `ys` (consecutive ones distinct), each stretch on one segment in its
/// direction and each after the one before (a piece may jump over a hidden part of the
/// line that retraces it); `None` if it does not run along the line.
pub fn vertical_spans(ys: &[f64], piece: &[DVec2]) -> Option<Vec<(f64, f64)>> {
    let mut cum = vec![0.0];
    for w in ys.windows(2) {
        cum.push(cum[cum.len() - 1] + (w[1] - w[0]).abs());
    }
    let mut out = Vec::new();
    let mut t = 0.0;
    for w in piece.windows(2) {
        let (p, q) = (w[0].y, w[1].y);
        let span = ys.windows(2).enumerate().find_map(|(k, s)| {
            let (a, b) = (s[0], s[1]);
            let inside = |y: f64| a.min(b) - 1e-9 <= y && y <= a.max(b) + 1e-9;
            let along = (q - p) * (b - a) > 0.0;
            let (u, v) = (cum[k] + (p - a).abs(), cum[k] + (q - a).abs());
            (inside(p) && inside(q) && along && u >= t - 1e-9).then_some((u, v))
        })?;
        t = span.1;
        out.push(span);
    }
    Some(out)
}

/// Distance from `p` to the segment `a`–`b`.
pub fn dist_to_segment(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let d = b - a;
    let l2 = d.length_squared();
    if l2 == 0.0 {
        return p.distance(a);
    }
    let t = ((p - a).dot(d) / l2).clamp(0.0, 1.0);
    p.distance(a + d * t)
}

pub fn length(points: &[DVec2]) -> f64 {
    points.windows(2).map(|w| w[0].distance(w[1])).sum()
}

/// Totals over a whole scene.
#[derive(Debug, Clone, Copy, Default)]
pub struct Totals {
    pub drawn: f64,
    pub must: f64,
    pub spec: f64,
    pub hidden: f64,
    pub total: f64,
    pub samples: usize,
    pub must_samples: usize,
    pub hidden_samples: usize,
}

/// Checks the engine's pieces of line `i` against the model's verdict.
pub fn check_line(
    i: usize,
    line: &Line,
    verdict: &Verdict,
    pieces: &[Vec<DVec2>],
    (model, model_tol): (&Model, f64),
) -> Result<f64, String> {
    let pts = &line.points;
    let show = |pieces: &[Vec<DVec2>]| -> String {
        pieces
            .iter()
            .map(|p| {
                format!(
                    "\n    {:?}",
                    p.iter().map(|v| (v.x, v.y)).collect::<Vec<_>>()
                )
            })
            .collect()
    };
    let fail = |what: String| -> Result<f64, String> {
        Err(format!(
            "line {i} (anchors {:?}): {what}\n  engine pieces:{}",
            line.anchors,
            show(pieces)
        ))
    };
    // Every piece is a polyline along the line (to 1e-7 mm: where slabs 1e-9 mm wide meet a
    // steep segment the engine's crossings are that far off it): each stretch on one
    // segment, or across vertices that lie on it (a straight run of several segments).
    let on = |p: DVec2, s: &[DVec2]| {
        s[0].is_finite() && s[1].is_finite() && dist_to_segment(p, s[0], s[1]) < 1e-7
    };
    let segs: Vec<&[DVec2]> = pts.windows(2).collect();
    for (n, piece) in pieces.iter().enumerate() {
        if piece.len() < 2 || piece.iter().any(|p| !p.is_finite()) {
            return fail(format!("piece {n} is degenerate: {piece:?}"));
        }
        for w in piece.windows(2) {
            let on_one = (0..segs.len()).any(|i| {
                on(w[0], segs[i])
                    && (i..segs.len())
                        .take_while(|&j| j == i || dist_to_segment(segs[j][0], w[0], w[1]) < 1e-7)
                        .any(|j| on(w[1], segs[j]))
            });
            if !on_one {
                return fail(format!(
                    "piece {n} has a stretch {:?} -> {:?} that is not on one segment of the line",
                    w[0], w[1]
                ));
            }
        }
    }
    let drawn: f64 = pieces.iter().map(|p| length(p)).sum();
    if verdict.samples.is_empty() && verdict.total == 0.0 {
        if !pieces.is_empty() {
            return fail("a line without segments has pieces".into());
        }
        return Ok(0.0);
    }
    // The drawn stretches as intervals of X, or of arc length for a vertical line.
    let vertical = verdict.vertical;
    let mut iv: Vec<(f64, f64)> = Vec::new();
    for (n, piece) in pieces.iter().enumerate() {
        if let Some(c) = vertical {
            if piece.iter().any(|p| (p.x - c).abs() > 1e-9) {
                return fail(format!("piece {n} of a vertical line at X = {c} leaves it"));
            }
            let mut ys: Vec<f64> = pts.iter().map(|p| p.y).collect();
            ys.dedup();
            match vertical_spans(&ys, piece) {
                Some(spans) => iv.extend(spans),
                None => {
                    return fail(format!(
                        "piece {n} does not run along the vertical line in its direction"
                    ))
                }
            }
        } else {
            let first = pts.iter().find(|p| p.is_finite()).expect("has points");
            let last = pts
                .iter()
                .rev()
                .find(|p| p.is_finite())
                .expect("has points");
            let dir = (last.x - first.x).signum();
            if piece.windows(2).any(|w| (w[1].x - w[0].x).signum() != dir) {
                return fail(format!(
                    "piece {n} does not follow the line's direction in X"
                ));
            }
            let (a, b) = (piece[0].x, piece[piece.len() - 1].x);
            iv.push((a.min(b), a.max(b)));
        }
    }
    iv.sort_by(|a, b| a.0.total_cmp(&b.0));
    for w in iv.windows(2) {
        if w[1].0 < w[0].1 - 1e-9 {
            return fail(format!(
                "drawn twice: stretches {:?} and {:?} overlap",
                w[0], w[1]
            ));
        }
    }
    let axis = if vertical.is_some() {
        "arc length"
    } else {
        "X"
    };
    for s in &verdict.samples {
        let t = s.t;
        if s.must && !iv.iter().any(|&(a, b)| a - 1e-9 <= t && t <= b + 1e-9) {
            return fail(format!(
                "the point ({}, {}) is clearly visible but not drawn: it lies on a visible \
                 piece that gets farther than the tolerance from the covered region \
                 somewhere (this point: {} mm vertically)\n  covered at X:{}",
                s.x,
                s.y,
                s.dist,
                model.explain(s.x)
            ));
        }
        // The engine joins pieces whose ends are within JOIN_MM: a hidden stretch shorter
        // than that (across a steep bound) may be drawn over. So the line must be hidden
        // a little farther than that on both sides of the point too.
        let joined = || {
            if vertical.is_some() {
                return false;
            }
            let seg = pts
                .windows(2)
                .filter(|w| w[0].is_finite() && w[1].is_finite())
                .map(|w| reference::Seg::new(w[0], w[1]))
                .find(|g| g.a.x <= s.x && s.x <= g.b.x);
            seg.is_none_or(|g| {
                let dx = 2.0 * JOIN_MM / f64::hypot(1.0, g.slope());
                [s.x - dx, s.x + dx].iter().any(|&x| {
                    let x = x.clamp(g.a.x, g.b.x);
                    !model.hidden_at(x, g.at(x), g.slope(), model_tol)
                })
            })
        };
        if s.class == Class::Hidden && iv.iter().any(|&(a, b)| a < t && t < b) && !joined() {
            return fail(format!(
                "the point ({}, {}) is clearly hidden but drawn (inside a drawn {axis} \
                 stretch)\n  covered at X:{}",
                s.x,
                s.y,
                model.explain(s.x)
            ));
        }
    }
    let slack = 1e-7 * (1.0 + pieces.len() as f64);
    if drawn < verdict.must_len - slack {
        return fail(format!(
            "drawn length {drawn} is less than the clearly visible length {}",
            verdict.must_len
        ));
    }
    if drawn > verdict.total - verdict.hidden_len + slack {
        return fail(format!(
            "drawn length {drawn} is more than the length {} less the clearly hidden {}",
            verdict.total, verdict.hidden_len
        ));
    }
    Ok(drawn)
}

/// Runs the engine and the model over `lines` and checks every line.
pub fn check_lines(lines: &[Line], tol: f64, n: usize) -> Result<Totals, String> {
    check_pieces(lines, &run_engine(lines, tol), tol, n)
}

/// Checks the engine's `pieces` of `lines` (from [`run_engine`]) against the model, `n`
/// samples per segment.
pub fn check_pieces(
    lines: &[Line],
    pieces: &[Pieces],
    tol: f64,
    n: usize,
) -> Result<Totals, String> {
    check_pieces_every(lines, pieces, tol, n, 1)
}

/// [`check_pieces`] for every `stride`-th line only (lines 0, stride, 2·stride, …): each
/// checked line against everything before it, so the cost falls by about `stride` for a
/// scene too big to check whole.
pub fn check_pieces_every(
    lines: &[Line],
    pieces: &[Pieces],
    tol: f64,
    n: usize,
    stride: usize,
) -> Result<Totals, String> {
    let mut model = Model::default();
    let mut t = Totals::default();
    for (i, line) in lines.iter().enumerate() {
        for &a in &line.anchors {
            assert!(a < i, "line {i}: its anchor {a} must come earlier");
        }
        if i % stride.max(1) == 0 {
            let verdict = model
                .examine(&line.points, tol, n)
                .map_err(|e| format!("line {i}: {e}"))?;
            let own: Vec<Vec<DVec2>> = pieces[i].iter().map(|(p, _)| p.clone()).collect();
            t.drawn += check_line(i, line, &verdict, &own, (&model, tol))?;
            t.must += verdict.must_len;
            t.spec += verdict.spec_len;
            t.hidden += verdict.hidden_len;
            t.total += verdict.total;
            t.samples += verdict.samples.len();
            t.must_samples += verdict.samples.iter().filter(|s| s.must).count();
            t.hidden_samples += verdict
                .samples
                .iter()
                .filter(|s| s.class == Class::Hidden)
                .count();
        }
        model
            .add(
                i,
                &line.points,
                &line
                    .anchors
                    .iter()
                    .map(|&a| &lines[a].points[..])
                    .collect::<Vec<_>>(),
            )
            .map_err(|e| format!("line {i}: {e}"))?;
    }
    Ok(t)
}

/// `lines` as Rust code, for reproducing a failure.
pub fn code(lines: &[Line]) -> String {
    let mut s = String::from("let lines = vec![\n");
    for l in lines {
        let pts: Vec<String> = l
            .points
            .iter()
            .map(|p| {
                if p.is_finite() {
                    format!("({:?}, {:?})", p.x, p.y)
                } else {
                    "(f64::NAN, f64::NAN)".to_string()
                }
            })
            .collect();
        let _ = writeln!(s, "    line(&[{}], &{:?}),", pts.join(", "), l.anchors);
    }
    s.push_str("];");
    s
}

pub fn line(points: &[(f64, f64)], anchors: &[usize]) -> Line {
    Line {
        points: points.iter().map(|&(x, y)| DVec2::new(x, y)).collect(),
        anchors: anchors.to_vec(),
    }
}

/// Runs the engine over `lines` as [`run_engine`] does, with the shallow depth `set` mm,
/// and checks every piece's reach ([`PieceBuf::reach`]) against the model: every point
/// of the line strictly between a piece's end and its reach is unseen but shallow —
/// covered by what came before and no deeper inside it than `shallow`, or outside it but
/// within `tol` of it (a tie, or a stretch too close to be drawn); both perpendicular to
/// the nearer bound, plus `slack` mm. Returns how many points were checked.
pub fn check_reach(
    lines: &[Line],
    tol: f64,
    (set, shallow): (f64, f64),
    slack: f64,
) -> Result<usize, String> {
    let mut engine = Horizon::new(tol);
    engine.set_shallow(set);
    let mut model = Model::default();
    let mut checked = 0;
    each_line(lines, engine, |i, line, buf| {
        for (n, (piece, r)) in buf.pieces().zip(&buf.reach).enumerate() {
            let ends = [(piece[0], piece[1], r[0]), {
                let k = piece.len();
                (piece[k - 1], piece[k - 2], r[1])
            }];
            for (end, inner, limit) in ends {
                for p in beyond(&line.points, end, inner, limit) {
                    checked += 1;
                    shallow_at(&model, p, (tol, shallow), slack).map_err(|e| {
                        format!("line {i} piece {n} {piece:?}, reach {r:?}: at {p}: {e}")
                    })?;
                }
            }
        }
        let own: Vec<&[DVec2]> = line.anchors.iter().map(|&a| &lines[a].points[..]).collect();
        model
            .add(i, &line.points, &own)
            .map_err(|e| format!("line {i}: {e}"))
    })?;
    Ok(checked)
}

/// Points of the polyline `pts` past `end` (a piece's end, on one of its segments, coming
/// from `inner`) in that direction, strictly short of page X `limit`: samples of the
/// stretch a reach claims.
fn beyond(pts: &[DVec2], end: DVec2, inner: DVec2, limit: f64) -> Vec<DVec2> {
    let dir = (end.x - inner.x).signum();
    let span = (limit - end.x) * dir;
    // (A NaN span, from a NaN limit, claims nothing either.)
    if span.partial_cmp(&1e-6) != Some(std::cmp::Ordering::Greater) || dir == 0.0 {
        return Vec::new();
    }
    // The segment holding the end, running the piece's way.
    let Some(j) = pts.windows(2).position(|w| {
        w.iter().all(|p| p.is_finite())
            && (w[1].x - w[0].x) * dir > 0.0
            && dist_to_segment(end, w[0], w[1]) < 1e-6
            && dist_to_segment(inner, w[0], w[1]) < 1e-6
    }) else {
        return Vec::new();
    };
    let (lo, hi) = (end.x + dir * 1e-6 * span, limit - dir * 1e-6 * span);
    (1..16)
        .filter_map(|k| {
            let x = end.x + dir * span * k as f64 / 16.0;
            let x = if dir > 0.0 {
                x.clamp(lo, hi)
            } else {
                x.clamp(hi, lo)
            };
            // Along the line from the end's segment on, while it keeps its way.
            pts[j..]
                .windows(2)
                .take_while(|w| w.iter().all(|p| p.is_finite()) && (w[1].x - w[0].x) * dir > 0.0)
                .find_map(|w| {
                    let (a, b) = (w[0], w[1]);
                    ((x - a.x) * (x - b.x) <= 0.0).then(|| a + (b - a) * ((x - a.x) / (b.x - a.x)))
                })
        })
        .collect()
}

/// Whether `p` lies in the region the model covers, no deeper inside than `shallow`, or
/// outside it within `tol` (perpendicular to the nearer bound) plus `slack`.
fn shallow_at(
    model: &Model,
    p: DVec2,
    (tol, shallow): (f64, f64),
    slack: f64,
) -> Result<(), String> {
    // The covered intervals at p.x, each bound with its slope.
    let mut iv: Vec<(f64, f64, f64, f64)> = model
        .strips
        .iter()
        .filter(|s| s.contains(p.x))
        .map(|s| {
            let b = s.at(p.x);
            (b.lo, b.hi, b.slope_lo, b.slope_hi)
        })
        .collect();
    iv.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut merged: Vec<(f64, f64, f64, f64)> = Vec::new();
    for (lo, hi, sl, sh) in iv {
        match merged.last_mut() {
            Some(m) if lo <= m.1 + 1e-9 => {
                if hi > m.1 {
                    (m.1, m.3) = (hi, sh);
                }
            }
            _ => merged.push((lo, hi, sl, sh)),
        }
    }
    let grown = |depth: f64, s: f64| depth * (1.0 + s * s).sqrt() + slack;
    let Some(&(lo, hi, sl, sh)) = merged
        .iter()
        .find(|m| m.0 - slack <= p.y && p.y <= m.1 + slack)
    else {
        // Outside: then within the tolerance of some covered interval.
        let near = merged
            .iter()
            .any(|m| m.0 - p.y <= grown(tol, m.2) && p.y - m.1 <= grown(tol, m.3));
        return if near {
            Ok(())
        } else {
            Err(format!("seen, farther than {tol} from {merged:?}"))
        };
    };
    let (dl, dh) = (p.y - lo, hi - p.y);
    let allowed = |s: f64| grown(shallow, s);
    if dl > allowed(sl) && dh > allowed(sh) {
        return Err(format!(
            "{dl} below {lo} and {dh} above {hi}: deeper than {shallow}"
        ));
    }
    Ok(())
}
