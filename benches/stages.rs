//! Criterion benches, one group per pipeline stage:
//!
//! - `parse`: [`Expression::parse`] (tokenise, check, compile) of the bench surfaces;
//! - `sample`: [`grid::sample`] of the smooth and the noisy surface at 100², 400², 1000²;
//! - `prepare`: [`scene::prepare`] (sampling, occluder lattice, line building, refit) at
//!   100² and 400², and at 1000² for the smooth surface;
//! - `hidden_line`: [`scene::remove_hidden`] on prepared items — throughput is counted in
//!   grid segments, 2·N·(N−1) for an N×N wireframe, so `1e9 / (elements per second)` is
//!   the time per grid segment in nanoseconds;
//! - `write`: SVG, HPGL and JSON of a 400² drawing into a `Vec<u8>`, stroke planning
//!   included as in the binary (`svg-plan`, `hpgl-plan`: the planning alone).
//!
//! Run all with `cargo bench --bench stages`, one stage with e.g.
//! `cargo bench --bench stages -- hidden_line`. See `docs/performance.md`.
//!
//! With `HORIZON_BENCH_CPU=1` every routine is measured in CPU time of the process (all
//! its threads, from /proc/self/stat in 10 ms ticks, Linux only) instead of wall time, and
//! the groups are named `cpu-…`: on a shared, loaded machine that is what the code costs,
//! while wall time also counts the time other processes held the cores. Sampling and
//! preparing run on every core (rayon), so their CPU time is the sum over the threads.

use std::cell::OnceCell;
use std::hint::black_box;
use std::time::Duration;

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{BenchmarkGroup, BenchmarkId, Criterion, SamplingMode, Throughput};

use horizon::drawing::Drawing;
use horizon::expr::Expression;
use horizon::grid;
use horizon::output::{self, Format};
use horizon::scene::{self, Scene};
use horizon::strokes::Plan;

/// The surfaces: a name for the bench id and the expression.
const SURFACES: [(&str, &str); 4] = [
    ("smooth", "sin(x)*cos(z)"),
    ("spiky", "sin(20*x)*sin(20*z)"),
    ("stiff", "tanh(50*x)"),
    ("noisy", "sin(37*x)*cos(41*z)+0.3*sin(97*x*z)"),
];

/// Grid sides N (an N×N grid).
const SIZES: [usize; 3] = [100, 400, 1000];

/// The default scene (view 30,30, x and z in −3..3, wireframe, surface occlusion) of
/// `expr` on an `n`×`n` grid: what `horizon EXPR --grid N` plots.
fn scene(expr: &str, n: usize) -> Scene {
    let mut s = Scene::new(Expression::parse(expr).expect("bench expression parses"));
    s.grid = (n, n);
    s
}

/// Grid segments of an N×N wireframe: N lines of N−1 segments in each family.
fn grid_segments(n: usize) -> u64 {
    (2 * n * (n - 1)) as u64
}

/// Sets the sampling of the benchmarks of `group`: 10 samples of equal iteration counts
/// (flat sampling) in a 3 s target, so that a multi-second routine runs 1 + 10 times and
/// the whole bench takes minutes on two cores — without flat sampling criterion would
/// run 1 + 2 + … + 10 iterations of it — while a routine of milliseconds still gets
/// many iterations per sample.
fn configure<M: Measurement>(group: &mut BenchmarkGroup<'_, M>) {
    group.sampling_mode(SamplingMode::Flat);
    group.sample_size(10);
    group.warm_up_time(Duration::from_millis(200));
    group.measurement_time(Duration::from_secs(3));
}

fn parse<M: Measurement>(c: &mut Criterion<M>, prefix: &str) {
    let mut group = c.benchmark_group(format!("{prefix}parse"));
    group.warm_up_time(Duration::from_millis(500));
    group.measurement_time(Duration::from_secs(2));
    for (name, src) in SURFACES.iter().chain(&[("pole", "sin(1/x)")]) {
        group.bench_with_input(BenchmarkId::from_parameter(name), src, |b, src| {
            b.iter(|| Expression::parse(black_box(src)).unwrap())
        });
    }
    group.finish();
}

fn sample<M: Measurement>(c: &mut Criterion<M>, prefix: &str) {
    let mut group = c.benchmark_group(format!("{prefix}sample"));
    configure(&mut group);
    for (name, src) in [SURFACES[0], SURFACES[3]] {
        let expr = Expression::parse(src).unwrap();
        for n in SIZES {
            group.throughput(Throughput::Elements((n * n) as u64));
            group.bench_function(BenchmarkId::new(name, n), |b| {
                b.iter(|| grid::sample(&expr, (-3.0, 3.0), (-3.0, 3.0), n, n).unwrap())
            });
        }
    }
    group.finish();
}

fn prepare<M: Measurement>(c: &mut Criterion<M>, prefix: &str) {
    let mut group = c.benchmark_group(format!("{prefix}prepare"));
    configure(&mut group);
    for (name, src) in SURFACES {
        // 1000² only for the smooth surface: the others take seconds a run, and their
        // hidden-line bench below prepares them once anyway.
        for n in SIZES.into_iter().filter(|&n| n < 1000 || name == "smooth") {
            let s = scene(src, n);
            group.throughput(Throughput::Elements(grid_segments(n)));
            group.bench_function(BenchmarkId::new(name, n), |b| {
                b.iter(|| scene::prepare(black_box(&s)).unwrap())
            });
        }
    }
    group.finish();
}

fn hidden_line<M: Measurement>(c: &mut Criterion<M>, prefix: &str) {
    let mut group = c.benchmark_group(format!("{prefix}hidden_line"));
    configure(&mut group);
    for (name, src) in SURFACES {
        for n in SIZES {
            let s = scene(src, n);
            // Prepared on first use, so that a filtered run does not prepare the benches
            // it skips.
            let prepared = OnceCell::new();
            let setup = || {
                let p = scene::prepare(&s).unwrap();
                let (paths, stats) = scene::remove_hidden(&p.items, s.tolerance);
                // What the engine is handed beyond the grid: occluder lines, refinement.
                eprintln!(
                    "hidden_line/{name}/{n}: {} grid segments; engine input {} items, {} \
                     segments (occluders {}x{} per interval); {} paths, {} segments drawn",
                    grid_segments(n),
                    p.items.len(),
                    stats.segments_in,
                    p.occluders.0,
                    p.occluders.1,
                    paths.len(),
                    stats.segments_drawn,
                );
                p
            };
            group.throughput(Throughput::Elements(grid_segments(n)));
            group.bench_function(BenchmarkId::new(name, n), |b| {
                let items = &prepared.get_or_init(setup).items;
                b.iter(|| scene::remove_hidden(black_box(items), s.tolerance))
            });
        }
    }
    group.finish();
}

fn write<M: Measurement>(c: &mut Criterion<M>, prefix: &str) {
    let n = 400;
    let cell = OnceCell::new();
    let drawing = || cell.get_or_init(|| scene::plot(&scene(SURFACES[0].1, n)).unwrap());
    let opts = output::Options::default();
    // As the binary does: plan the pen strokes (SVG and HPGL; JSON writes the runs
    // themselves), then write.
    let plan_and_write = |drawing: &Drawing, format: Format| {
        let plan = if format == Format::Json {
            Plan::default()
        } else {
            output::plan(drawing, format, &opts)
        };
        let mut out = Vec::new();
        output::write(drawing, &plan, format, &opts, &mut out).unwrap();
        out
    };
    let mut group = c.benchmark_group(format!("{prefix}write"));
    configure(&mut group);
    for (name, format) in [
        ("svg", Format::Svg),
        ("hpgl", Format::Hpgl),
        ("json", Format::Json),
    ] {
        group.bench_function(BenchmarkId::new(name, n), |b| {
            let d = drawing();
            b.iter(|| plan_and_write(black_box(d), format))
        });
        if format != Format::Json {
            // The stroke plan alone.
            group.bench_function(BenchmarkId::new(format!("{name}-plan"), n), |b| {
                let d = drawing();
                b.iter(|| output::plan(black_box(d), format, &opts))
            });
        }
    }
    group.finish();
}

fn all<M: Measurement>(mut c: Criterion<M>, prefix: &str) {
    parse(&mut c, prefix);
    sample(&mut c, prefix);
    prepare(&mut c, prefix);
    hidden_line(&mut c, prefix);
    write(&mut c, prefix);
    c.final_summary();
}

fn main() {
    if std::env::var_os("HORIZON_BENCH_CPU").is_some_and(|v| !v.is_empty() && v != "0") {
        all(
            Criterion::default()
                .with_measurement(ProcessCpu)
                .configure_from_args(),
            "cpu-",
        );
    } else {
        all(Criterion::default().configure_from_args(), "");
    }
}

/// CPU time of the whole process (every thread, exited ones included), nanoseconds.
struct ProcessCpu;

/// From /proc/self/stat (user + system time of every thread, in clock ticks of 10 ms on
/// Linux): coarse, but safe code; criterion's long measurement windows average it out.
fn process_cpu_ns() -> u64 {
    let stat = std::fs::read_to_string("/proc/self/stat")
        .expect("HORIZON_BENCH_CPU=1 needs /proc/self/stat (Linux)");
    // Fields after the parenthesised command name; utime and stime are the 14th and 15th.
    let rest = &stat[stat.rfind(')').expect("stat format") + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: u64 = f[11].parse::<u64>().unwrap_or(0) + f[12].parse::<u64>().unwrap_or(0);
    ticks * 10_000_000
}

impl Measurement for ProcessCpu {
    type Intermediate = u64;
    type Value = u64;

    fn start(&self) -> u64 {
        process_cpu_ns()
    }
    fn end(&self, start: u64) -> u64 {
        process_cpu_ns().saturating_sub(start)
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, v: &u64) -> f64 {
        *v as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &CpuFormatter
    }
}

/// Formats CPU nanoseconds as criterion formats wall time, marked "cpu".
struct CpuFormatter;

impl ValueFormatter for CpuFormatter {
    fn scale_values(&self, ns: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = if ns < 1e3 {
            (1.0, "ns cpu")
        } else if ns < 1e6 {
            (1e-3, "µs cpu")
        } else if ns < 1e9 {
            (1e-6, "ms cpu")
        } else {
            (1e-9, "s cpu")
        };
        for v in values {
            *v *= factor;
        }
        unit
    }

    fn scale_throughputs(
        &self,
        typical: f64,
        throughput: &Throughput,
        values: &mut [f64],
    ) -> &'static str {
        let (count, units): (f64, [&'static str; 4]) = match *throughput {
            Throughput::Bytes(b) | Throughput::BytesDecimal(b) => {
                (b as f64, ["B/s", "KB/s", "MB/s", "GB/s"])
            }
            Throughput::Bits(b) => (b as f64, ["b/s", "Kb/s", "Mb/s", "Gb/s"]),
            Throughput::Elements(e) | Throughput::ElementsAndBytes { elements: e, .. } => {
                (e as f64, ["elem/s", "Kelem/s", "Melem/s", "Gelem/s"])
            }
        };
        let per_second = count * 1e9 / typical;
        let k = match per_second {
            r if r < 1e3 => 0,
            r if r < 1e6 => 1,
            r if r < 1e9 => 2,
            _ => 3,
        };
        let denominator = 1e3f64.powi(k as i32);
        for v in values {
            *v = count * 1e9 / *v / denominator;
        }
        units[k]
    }

    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}
