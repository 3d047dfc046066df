//! The `horizon` binary: parse the command line, run the pipeline, map errors to exit codes.
//!
//! Exit codes: 0 success, 2 bad input (including an output path that cannot be written).
//! An output file is written to a temporary file beside it and renamed into place only
//! when complete, so a failed run never leaves a half-written or clobbered file.
#![forbid(unsafe_code)]

mod cli;
mod huge_pages;

use std::io::Write;
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Parser;

use horizon::expr::Expression;
use horizon::grid::Refine;
use horizon::output::{self, Format};
use horizon::scene::{plot_with_stats, Scene};
use horizon::view::View;

fn main() -> ExitCode {
    // `horizon report EXPR …` takes the same options as a plot, plus its own.
    let mut argv: Vec<std::ffi::OsString> = std::env::args_os().collect();
    let result = if argv.get(1).is_some_and(|a| a == "report") {
        argv.remove(1);
        let args = cli::ReportCli::parse_from(argv);
        huge_pages::restart_for(args.plot.grid.0 * args.plot.grid.1);
        report(&args)
    } else {
        let args = cli::Cli::parse_from(argv);
        huge_pages::restart_for(args.grid.0 * args.grid.1);
        run(&args)
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say(format_args!("error: {e:#}"));
            ExitCode::from(2)
        }
    }
}

/// Writes one message line to standard error. A standard error that is closed or full
/// (`--stats 2>&1 | head -1`, `2>/dev/full`) loses the message and changes nothing else:
/// the exit code is the plot's, not a panic's 101.
fn say(message: std::fmt::Arguments) {
    let _ = writeln!(std::io::stderr().lock(), "{message}");
}

fn run(args: &cli::Cli) -> Result<()> {
    let t0 = Instant::now();
    let expression = Expression::parse(&args.expr)?;
    let t_parse = t0.elapsed();
    let (scene, opts) = scene_from(args, expression)?;

    let t1 = Instant::now();
    let (drawing, stats) = plot_with_stats(&scene)?;
    let t_plot = t1.elapsed();
    if let Some(a) = &stats.auto_clip {
        note_auto_clip(a);
    }

    let out = args.output.as_deref().filter(|p| p.as_os_str() != "-");
    let format: Format = args
        .format
        .map(Into::into)
        .unwrap_or_else(|| cli::format_for(out));
    let t2 = Instant::now();
    // JSON writes the runs themselves: no strokes to plan.
    let plan = if format == Format::Json {
        horizon::strokes::Plan::default()
    } else {
        output::plan(&drawing, format, &opts)
    };
    if format == Format::Hpgl {
        horizon::output::hpgl::check(&drawing, &plan, &opts.device)?;
    }
    match out {
        None => {
            let stdout = std::io::stdout();
            let mut w = std::io::BufWriter::new(stdout.lock());
            output::write(&drawing, &plan, format, &opts, &mut w)
                .context("cannot write to standard output")?;
            w.flush().context("cannot write to standard output")?;
        }
        Some(path) => write_atomically(path, |w| output::write(&drawing, &plan, format, &opts, w))?,
    }
    let t_write = t2.elapsed();
    if args.stats {
        say(format_args!(
            "time: parse {:.3} ms, sample {:.3} ms, hidden-line removal {:.3} ms, write {:.3} ms (plot {:.3} ms)\n\
             evaluations {}, occluders per interval {}x{}, lines {}\n\
             segments in {}, drawn {}, paths {}, drawn length {:.1} mm, silhouette peak {} bands\n\
             error estimate {:.4} mm\n\
             strokes {}, inked {:.1} mm, pen-up travel {:.1} mm, pen lifts {}\n\
             huge pages asked of glibc: {}",
            t_parse.as_secs_f64() * 1e3,
            stats.sample_seconds * 1e3,
            stats.hidden_seconds * 1e3,
            t_write.as_secs_f64() * 1e3,
            t_plot.as_secs_f64() * 1e3,
            stats.evaluations,
            stats.occluders.0,
            stats.occluders.1,
            stats.items,
            stats.segments_in,
            stats.segments_drawn,
            drawing.paths.len(),
            stats.drawn_length,
            stats.peak_breakpoints,
            stats.error_estimate,
            plan.strokes.len(),
            plan.inked,
            plan.travel,
            plan.lifts,
            if huge_pages::asked() { "yes" } else { "no" },
        ));
    }
    Ok(())
}

/// `horizon report`: the scene over the ladder of settings, measured against a much finer
/// reference.
fn report(args: &cli::ReportCli) -> Result<()> {
    let expression = Expression::parse(&args.plot.expr)?;
    let (scene, _) = scene_from(&args.plot, expression)?;
    let ladder = horizon::report::ladder();
    let rows = horizon::report::run_report(&scene, &ladder)?;
    let stdout = std::io::stdout();
    let mut w = std::io::BufWriter::new(stdout.lock());
    if args.csv {
        horizon::report::write_csv(&rows, &mut w)?;
    } else {
        horizon::report::write_table(&rows, &mut w)?;
    }
    w.flush().context("cannot write to standard output")?;
    if let Some(path) = &args.chart {
        write_atomically(path, |w| {
            horizon::report::write_chart_svg(&rows, w).map_err(std::io::Error::other)
        })?;
    }
    Ok(())
}

/// Says on standard error what y range the pole rule chose.
fn note_auto_clip(a: &horizon::grid::AutoClip) {
    let at: Vec<String> = a
        .poles
        .iter()
        .map(|(x, z)| format!("({}, {})", short(*x), short(*z)))
        .collect();
    let range = match (a.clip.lo.is_finite(), a.clip.hi.is_finite()) {
        (true, true) => format!("to {}:{}", short(a.clip.lo), short(a.clip.hi)),
        (false, _) => format!("above {}", short(a.clip.hi)),
        (_, false) => format!("below {}", short(a.clip.lo)),
    };
    say(format_args!(
        "note: f diverges near {}; y is cut {range} (set --y-range MIN:MAX to choose)",
        at.join(" and "),
    ));
}

/// The scene and output options the command line asks for.
fn scene_from(args: &cli::Cli, expression: Expression) -> Result<(Scene, output::Options)> {
    let mut scene = Scene::new(expression);
    scene.x_range = args.x_range;
    scene.z_range = args.z_range;
    scene.grid = args.grid;
    scene.lines = args.lines.into();
    scene.y_range = args.y_range;
    scene.occlusion = args.occlusion.into();
    scene.refine = match args.samples {
        Some(k) if k < 2 => anyhow::bail!("--samples: needs at least 2 points per line, got {k}"),
        Some(k) => {
            // K points per line over n − 1 grid intervals: pieces per interval.
            let n = match scene.lines {
                horizon::Lines::Z => args.grid.1,
                _ => args.grid.0,
            };
            Refine::Uniform((k - 1).div_ceil(n - 1).max(1))
        }
        None => {
            if !(args.tolerance.is_finite() && args.tolerance > 0.0) {
                anyhow::bail!("--tolerance: must be a positive number of mm");
            }
            Refine::Adaptive(args.tolerance)
        }
    };
    scene.view = View::new(args.view.0, args.view.1)?;
    scene.page = if args.landscape {
        horizon::Page {
            width: args.page.height,
            height: args.page.width,
        }
    } else {
        args.page
    };
    scene.margin = args.margin;
    scene.pen_width = args.pen_width;
    scene.height = args.height;
    scene.want_hidden = args.hidden != cli::HiddenArg::Omit;
    if let Some(r) = args.resolution {
        if !(r.is_finite() && r > 0.0) {
            anyhow::bail!("--resolution: must be a positive number of mm");
        }
    }
    if let Some(v) = args.speed {
        if !(v.is_finite() && v > 0.0) {
            anyhow::bail!("--speed: must be a positive number of cm/s");
        }
    }
    let opts = output::Options {
        style: horizon::strokes::Style {
            hidden: match args.hidden {
                cli::HiddenArg::Omit => horizon::strokes::Hidden::Omit,
                cli::HiddenArg::Dashed => horizon::strokes::Hidden::Dashed,
                cli::HiddenArg::Dotted => horizon::strokes::Hidden::Dotted,
                cli::HiddenArg::Pen => horizon::strokes::Hidden::Pen,
            },
            underside: match args.underside {
                cli::UndersideArg::Same => horizon::strokes::Underside::Same,
                cli::UndersideArg::Pen => horizon::strokes::Underside::Pen,
                cli::UndersideArg::Omit => horizon::strokes::Underside::Omit,
            },
            dash: args.dash,
            ..Default::default()
        },
        resolution: args.resolution,
        device: args.device,
        speed: args.speed,
    };
    Ok((scene, opts))
}

/// Writes through `write` into a temporary file beside `path`, then renames it over
/// `path`; on any failure the temporary file is removed and `path` is left as it was.
fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<()> {
    let name = path
        .file_name()
        .with_context(|| format!("output path {} names no file", path.display()))?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if path.is_dir() {
        anyhow::bail!("output path {} is a directory", path.display());
    }
    let tmp = dir.join(format!(
        ".{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| -> std::io::Result<()> {
        let file = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::new(file);
        write(&mut w)?;
        w.flush()?;
        w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(e).with_context(|| format!("cannot write {}", path.display()));
    }
    Ok(())
}

/// A number for a message: six significant digits, no trailing zeros.
fn short(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if (1e-4..1e6).contains(&v.abs()) {
        let digits = (5 - v.abs().log10().floor() as i32).max(0) as usize;
        let t = format!("{v:.digits$}");
        let t = if t.contains('.') {
            t.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            t
        };
        if t == "-0" {
            "0".into()
        } else {
            t
        }
    } else {
        format!("{v:.5e}")
    }
}
