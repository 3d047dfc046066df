//! The lecture's floating horizon, plainly, over the same lines as horizon's engine: the
//! yardstick for a redesign of the engine, not a second engine.
//!
//! The silhouette is kept as one upper and one lower envelope, each a polyline over page
//! X (a jump is two vertices at one X) in a gap buffer. Every item, in the order horizon
//! hands them to its engine, is merged into each envelope over the union of its vertices
//! and the envelope's, with exact crossings, and what lies beyond an envelope is drawn.
//! That is what horizon's engine does where the silhouette is one band and no ties arise;
//! it leaves out the tolerance, the ties, the holes (several bands), the reaches, vertical
//! runs and identifiers. So it draws a little more than horizon (ties twice), and its cost
//! is what a plain one-band engine with separate envelopes costs — no lower bound.
//!
//! The part of each envelope's gap buffer after the cursor keeps, per block of [`BLOCK`]
//! vertices, at most their least Y: a line below that over a block's X range passes the
//! block in one move (`FLOOR_SKIP=0` turns that off; the drawing is the same).
//!
//! - `RAYON_NUM_THREADS=1 cargo bench --bench floor [-- N [EXPR]]`: both timed, three
//!   rounds, on one thread, and where horizon cuts the page (from 2¹⁸ item points) both
//!   again on two threads, the floor's halves on either side of horizon's middle cut
//!   (horizon itself with its four stripes on a pool of two). The
//!   engine's time is [`scene::remove_hidden`]'s, the collecting of paths included; the
//!   floor's includes measuring what it draws.
//! - `FLOOR_MODE=floor`, `engine` or `prepare`: one pass of one of them (or only the
//!   preparing) on this thread, for an instruction count under cachegrind; `floor` also
//!   prints how many vertices the merges passed in blocks and one by one.
//! - `FLOOR_CHECK=1`: checks every merge into the upper envelope against the envelope's
//!   definition (the lower one is the same code on negated values).

use std::time::Instant;

use glam::DVec2;
use horizon::expr::Expression;
use horizon::scene::{self, Items, Scene};

/// One envelope: a polyline over page X (a jump is two vertices at one X), in a gap
/// buffer: `left` up to the cursor in increasing X, `right` after it reversed.
#[derive(Default)]
struct Envelope {
    left: Vec<DVec2>,
    right: Vec<DVec2>,
    /// Per block of [`BLOCK`] vertices of `right` (by index from the far end), at most
    /// their least Y: a line below it over a block's X range passes it without a step
    /// (see [`SKIP`]). Only what lies ahead of the cursor is skipped, so `left` needs none:
    /// its vertices get theirs as they come back to `right`.
    rmin: Vec<f64>,
    /// Vertices the merges passed in blocks, and one by one.
    skipped: usize,
    stepped: usize,
}

/// Vertices per block of [`Envelope`]'s summaries.
const BLOCK: usize = 32;

/// Whether merges pass blocks of vertices a line is below all over in one move
/// (`FLOOR_SKIP=0` turns it off, to compare).
static SKIP: std::sync::OnceLock<bool> = std::sync::OnceLock::new();

impl Envelope {
    /// Moves the cursor so that `left` holds the vertices with X below `a`.
    fn seek(&mut self, a: f64) {
        while self.left.last().is_some_and(|p| p.x >= a) {
            let p = self.left.pop().expect("checked");
            self.push_right(p);
        }
        let keep = self
            .right
            .iter()
            .rposition(|p| p.x >= a)
            .map_or(0, |i| i + 1);
        if keep < self.right.len() {
            self.move_left(keep);
        }
    }

    /// Moves `right`'s vertices from index `keep` on over to `left`. (A block that loses
    /// vertices keeps its minimum, which is at most theirs still.)
    fn move_left(&mut self, keep: usize) {
        self.left.extend(self.right.drain(keep..).rev());
        self.rmin.truncate(self.right.len().div_ceil(BLOCK));
    }

    fn push_right(&mut self, p: DVec2) {
        if self.right.len().is_multiple_of(BLOCK) {
            self.rmin.push(p.y);
        } else if let Some(m) = self.rmin.last_mut() {
            *m = m.min(p.y);
        }
        self.right.push(p);
    }

    fn pop_right(&mut self) -> DVec2 {
        let r = self.right.pop().expect("an envelope vertex");
        if self.right.len().is_multiple_of(BLOCK) {
            self.rmin.pop();
        }
        r
    }

    /// The envelope's value at `x` between the cursor's neighbours, if defined there.
    fn at_cursor(&self, x: f64) -> Option<f64> {
        let r = *self.right.last()?;
        if r.x == x {
            return Some(r.y);
        }
        let l = *self.left.last()?;
        Some(l.y + (r.y - l.y) * ((x - l.x) / (r.x - l.x)))
    }

    /// Merges the polyline `line` (X strictly increasing), its Y times `sign` (1 or −1),
    /// as the upper envelope of both, and adds to `seen` the page X intervals where it is
    /// above the envelope (or the envelope is not defined).
    fn merge(&mut self, line: &[DVec2], sign: f64, seen: &mut Vec<(f64, f64)>) {
        // The line's points with Y times `sign` (exactly), so the lower envelope is the
        // upper one of negated values.
        let g = |j: usize| DVec2::new(line[j].x, sign * line[j].y);
        let n = line.len();
        let (a, b) = (g(0).x, line[n - 1].x);
        self.seek(a);
        // The envelope's value just right of `s`, if defined there.
        let mut es = self.at_cursor(a);
        let (mut s, mut gs) = (a, g(0).y);
        let mut above = es.is_none_or(|e| gs > e);
        let mut since = a;
        if above {
            if let Some(e) = es {
                self.left.push(DVec2::new(a, e));
            }
            self.left.push(g(0));
        }
        let mut j = 1;
        let skip = *SKIP.get_or_init(|| std::env::var("FLOOR_SKIP").as_deref() != Ok("0"));
        // Where to try a skip again after one failed: past the block it failed on.
        let mut retry = f64::NEG_INFINITY;
        while s < b {
            // A block of vertices ahead that `g` is below all over: passed in one move.
            if skip && !above && s >= retry && !self.right.is_empty() {
                if let Some(e) = es {
                    let k = (self.right.len() - 1) / BLOCK;
                    let far = self.right[k * BLOCK];
                    let low = if e < self.rmin[k] { e } else { self.rmin[k] };
                    if far.x <= b && far.x > s {
                        let mut jj = j;
                        let mut top = gs;
                        while g(jj).x < far.x {
                            top = top.max(g(jj).y);
                            jj += 1;
                        }
                        top = top.max(g(jj).y);
                        if top < low {
                            self.skipped += self.right.len() - k * BLOCK;
                            self.move_left(k * BLOCK);
                            let (p, q) = (g(jj - 1), g(jj));
                            gs = if q.x == far.x {
                                q.y
                            } else {
                                p.y + (q.y - p.y) * ((far.x - p.x) / (q.x - p.x))
                            };
                            j = if q.x == far.x { jj + 1 } else { jj };
                            s = far.x;
                            es = if self.right.is_empty() {
                                None
                            } else {
                                Some(far.y)
                            };
                            if j >= n {
                                break;
                            }
                            continue;
                        }
                    }
                    retry = far.x;
                }
            }
            let gx = g(j).x;
            let next = self.right.last().copied();
            let ex = next.map_or(f64::INFINITY, |p| p.x);
            let t = if gx < ex { gx } else { ex };
            let gt = if t == gx {
                g(j).y
            } else {
                let (p, q) = (g(j - 1), g(j));
                p.y + (q.y - p.y) * ((t - p.x) / (q.x - p.x))
            };
            match (es, next) {
                (Some(e0), Some(r)) => {
                    // Defined all over (s, t): a crossing if the order changes.
                    let e1 = if r.x == t {
                        r.y
                    } else if t == s {
                        e0
                    } else {
                        e0 + (r.y - e0) * ((t - s) / (r.x - s))
                    };
                    let now = gt > e1;
                    if now != above {
                        let (d0, d1) = (gs - e0, gt - e1);
                        let r = d0 / (d0 - d1);
                        let x = if r > 0.0 {
                            (s + (t - s) * r.min(1.0)).min(t)
                        } else {
                            s
                        };
                        let y = if t > s {
                            gs + (gt - gs) * ((x - s) / (t - s))
                        } else {
                            gs
                        };
                        self.left.push(DVec2::new(x, y));
                        if above {
                            seen.push((since, x));
                        } else {
                            since = x;
                        }
                        above = now;
                    }
                    es = Some(e1);
                }
                _ => {
                    // Not defined over (s, t): `g` is all there is.
                    if !above {
                        self.left.push(DVec2::new(s, gs));
                        since = s;
                        above = true;
                    }
                }
            }
            if t == gx {
                if above {
                    self.left.push(g(j));
                }
                j += 1;
            }
            if t == ex {
                let r = self.pop_right();
                self.stepped += 1;
                if es.is_none() {
                    // The envelope starts here.
                    if gt <= r.y {
                        if !self.left.last().is_some_and(|p| p.x == t && p.y == gt) {
                            self.left.push(DVec2::new(t, gt));
                        }
                        seen.push((since, t));
                        above = false;
                    }
                }
                if !above {
                    self.left.push(r);
                }
                es = if self.right.is_empty() {
                    None
                } else {
                    Some(r.y)
                };
            }
            (s, gs) = (t, gt);
        }
        if above {
            seen.push((since, b));
            if let Some(e) = es {
                self.left.push(DVec2::new(b, e));
            }
        }
    }
}

/// The floor engine: the upper envelope, and the lower one with Y negated.
#[derive(Default)]
struct Floor {
    hi: Envelope,
    lo: Envelope,
    run: Vec<DVec2>,
    seen: Vec<(f64, f64)>,
}

impl Floor {
    /// The drawn length of the items, the most vertices held, and the vertices passed in
    /// blocks and one by one: of the items' parts on one side of page X `cut.0` (the right
    /// side, at and after it, if `cut.1`), if given.
    fn run(items: &Items, cut: Option<(f64, bool)>) -> (f64, usize, [usize; 2]) {
        let mut f = Floor::default();
        let (mut drawn, mut peak) = (0.0, 0);
        for item in items.iter() {
            let mut run = std::mem::take(&mut f.run);
            as_run(item.points, &mut run);
            if let Some((c, right)) = cut {
                clip(&mut run, c, right);
            }
            if run.len() < 2 {
                f.run = run;
                continue;
            }
            f.seen.clear();
            f.hi.merge(&run, 1.0, &mut f.seen);
            f.lo.merge(&run, -1.0, &mut f.seen);
            if item.draw {
                drawn += f
                    .seen
                    .iter()
                    .map(|&(s, e)| length_over(&run, s, e))
                    .sum::<f64>();
            }
            f.run = run;
            let held = f.hi.left.len() + f.hi.right.len() + f.lo.left.len() + f.lo.right.len();
            peak = peak.max(held);
        }
        let passed = [f.hi.skipped + f.lo.skipped, f.hi.stepped + f.lo.stepped];
        (drawn, peak, passed)
    }
}

/// The finite points of `pts` into `run`, in increasing X (a line running the other way
/// turned round, as most of horizon's lines are monotone), a point at or before the X of
/// the one before it left out.
fn as_run(pts: &[DVec2], run: &mut Vec<DVec2>) {
    run.clear();
    run.extend(pts.iter().copied().filter(|p| p.is_finite()));
    if run.len() >= 2 && run[0].x > run[run.len() - 1].x {
        run.reverse();
    }
    run.dedup_by(|b, a| b.x <= a.x);
}

/// Keeps the part of the run `g` (X increasing) before page X `c`, or at and after it if
/// `right`, with the point where it crosses `c`.
fn clip(g: &mut Vec<DVec2>, c: f64, right: bool) {
    let k = g.partition_point(|p| p.x < c);
    let at_c = (k > 0 && k < g.len()).then(|| {
        let (p, q) = (g[k - 1], g[k]);
        DVec2::new(c, p.y + (q.y - p.y) * ((c - p.x) / (q.x - p.x)))
    });
    if right {
        g.drain(..k);
        if let Some(p) = at_c.filter(|_| g[0].x > c) {
            g.insert(0, p);
        }
    } else {
        g.truncate(k);
        g.extend(at_c);
    }
}

/// The length of the polyline `g` over page X `[s, e]`.
fn length_over(g: &[DVec2], s: f64, e: f64) -> f64 {
    let at = |p: DVec2, q: DVec2, x: f64| p + (q - p) * ((x - p.x) / (q.x - p.x));
    // From the first segment that ends beyond `s`: a row has many seen stretches.
    let first = g.partition_point(|p| p.x <= s).saturating_sub(1);
    g[first..]
        .windows(2)
        .take_while(|w| w[0].x < e)
        .filter(|w| w[1].x > s)
        .map(|w| {
            let p = if w[0].x < s { at(w[0], w[1], s) } else { w[0] };
            let q = if w[1].x > e { at(w[0], w[1], e) } else { w[1] };
            p.distance(q)
        })
        .sum()
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let n: usize = args.first().and_then(|a| a.parse().ok()).unwrap_or(1000);
    let expr = args.get(1).map_or("sin(x)*cos(z)", |s| s.as_str());
    let mut sc = Scene::new(Expression::parse(expr).expect("the expression parses"));
    sc.grid = (n, n);
    let prepared = scene::prepare(&sc).expect("the scene prepares");
    let items = &prepared.items;
    let segments = items.segments();
    if std::env::var_os("FLOOR_CHECK").is_some() {
        check(items);
        return;
    }
    // The floor's two halves split at horizon's middle cut, the median of the points.
    let cut = {
        let cuts = scene::cuts_of(items);
        cuts.get(cuts.len() / 2).copied()
    };
    // One pass of one of them, on this thread, for an instruction count (less that of
    // `prepare`, which only prepares).
    match std::env::var("FLOOR_MODE").as_deref() {
        Ok("prepare") => return,
        Ok("engine") => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .expect("a pool of one thread");
            let (_, stats) = pool.install(|| scene::remove_hidden(items, sc.tolerance));
            println!("{expr} {n}²: engine drew {:.1} mm", stats.drawn_length);
            return;
        }
        Ok("floor") => {
            let (drawn, peak, [blocks, steps]) = Floor::run(items, None);
            println!(
                "{expr} {n}²: floor drew {drawn:.1} mm, held {peak} vertices; it passed \
                 {blocks} vertices in blocks, {steps} one by one"
            );
            return;
        }
        _ => {}
    }
    for round in 0..3 {
        // Both sides of horizon's cut at once, each on a thread, as its engine runs them.
        if let Some(c) = cut {
            let t = Instant::now();
            let drawn = std::thread::scope(|s| {
                let left = s.spawn(|| Floor::run(items, Some((c, false))).0);
                let right = Floor::run(items, Some((c, true))).0;
                left.join().expect("the left side runs") + right
            });
            let floor = t.elapsed().as_secs_f64();
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(2)
                .build()
                .expect("a pool of two threads");
            let t = Instant::now();
            let (_, stats) = pool.install(|| scene::remove_hidden(items, sc.tolerance));
            let engine = t.elapsed().as_secs_f64();
            println!(
                "{expr} {n}² round {round}, two threads: floor {:.1} ms ({:.0} ns a segment, \
                 drawn {drawn:.1} mm), engine {:.1} ms ({:.0} ns a segment, drawn {:.1} mm)",
                floor * 1e3,
                floor * 1e9 / segments as f64,
                engine * 1e3,
                engine * 1e9 / segments as f64,
                stats.drawn_length,
            );
        }
        let t = Instant::now();
        let (drawn, peak, _) = Floor::run(items, None);
        let floor = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let (_, stats) = scene::remove_hidden(items, sc.tolerance);
        let engine = t.elapsed().as_secs_f64();
        println!(
            "{expr} {n}² round {round}: floor {:.1} ms ({:.0} ns a segment, drawn {drawn:.1} mm, \
             {peak} vertices), engine {:.1} ms ({:.0} ns a segment, drawn {:.1} mm)",
            floor * 1e3,
            floor * 1e9 / segments as f64,
            engine * 1e3,
            engine * 1e9 / segments as f64,
            stats.drawn_length,
        );
    }
}
/// The envelope's vertices in order.
fn all(e: &Envelope) -> Vec<DVec2> {
    e.left.iter().chain(e.right.iter().rev()).copied().collect()
}

/// The largest value of the polyline `v` at `x` (over its segments and jumps there).
fn value(v: &[DVec2], x: f64) -> Option<f64> {
    let mut best: Option<f64> = None;
    for w in v.windows(2) {
        if w[0].x <= x && x <= w[1].x {
            let y = if w[1].x == w[0].x {
                w[0].y.max(w[1].y)
            } else {
                w[0].y + (w[1].y - w[0].y) * ((x - w[0].x) / (w[1].x - w[0].x))
            };
            best = Some(best.map_or(y, |b: f64| b.max(y)));
        }
    }
    best
}

/// Checks each merge of the items into the upper envelope against its definition (the
/// larger of the two at the middle of every interval between their vertices), and says
/// where the first one misses (the lower envelope is the same code on negated values).
fn check(items: &Items) {
    let mut env = Envelope::default();
    let mut seen = Vec::new();
    let mut run = Vec::new();
    for (i, item) in items.iter().enumerate() {
        as_run(item.points, &mut run);
        if run.len() < 2 {
            continue;
        }
        let before = all(&env);
        seen.clear();
        env.merge(&run, 1.0, &mut seen);
        let after = all(&env);
        let sorted = after.windows(2).all(|w| w[0].x <= w[1].x);
        let mut xs: Vec<f64> = before.iter().chain(&run).map(|p| p.x).collect();
        xs.sort_by(f64::total_cmp);
        let mids: Vec<f64> = xs.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
        for &x in mids.iter() {
            let want = match (value(&before, x), value(&run, x)) {
                (Some(a), Some(b)) => Some(a.max(b)),
                (a, b) => a.or(b),
            };
            let got = value(&after, x);
            let ok = match (want, got) {
                (Some(a), Some(b)) => (a - b).abs() < 1e-6,
                (None, None) => true,
                _ => false,
            };
            if !ok || !sorted {
                eprintln!("item {i} at page X {x}: want {want:?}, got {got:?}, sorted {sorted}");
                std::process::exit(1);
            }
        }
    }
    eprintln!("all merges agree");
}
