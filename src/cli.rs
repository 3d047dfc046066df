//! The command line: clap types and the parsers of their values.

use std::path::PathBuf;

use clap::{Parser, ValueEnum};
use horizon::output::Format;
use horizon::{Lines, Page};

/// Hidden-line-free wireframes of y = f(x, z) for pen plotters.
///
/// Samples the expression on a grid, projects it with the view and removes hidden lines
/// with the exact horizon-line algorithm, then writes SVG (millimetre page), HPGL
/// (40 units per mm) or JSON.
///
/// View convention: at azimuth 0 you stand on the -z side looking toward +z, x to your
/// right; azimuth 90 puts you on the -x side looking toward +x. Elevation is the angle
/// above the horizon: 30 looks down at the surface, -30 up at its underside, 90 straight
/// down.
#[derive(Debug, Parser)]
#[command(name = "horizon", version, after_help = EXAMPLES)]
pub struct Cli {
    /// The expression in x and z (meval syntax: + - * / % ^, sin cos tan exp ln sqrt abs
    /// floor ceil round signum min max atan2 …, constants pi and e); a leading `y =` is
    /// accepted.
    #[arg(allow_hyphen_values = true, value_name = "EXPR")]
    pub expr: String,

    /// The x range, MIN:MAX.
    #[arg(long, value_name = "MIN:MAX", default_value = "-3:3", value_parser = parse_range, allow_hyphen_values = true)]
    pub x_range: (f64, f64),

    /// The z range, MIN:MAX.
    #[arg(long, value_name = "MIN:MAX", default_value = "-3:3", value_parser = parse_range, allow_hyphen_values = true)]
    pub z_range: (f64, f64),

    /// The y range kept, MIN:MAX: the surface is cut where f leaves it, and what lies
    /// behind the cut shows through. Default: the whole range, unless f has a pole (then a
    /// range is chosen and said on standard error).
    #[arg(long, value_name = "MIN:MAX", value_parser = parse_range, allow_hyphen_values = true)]
    pub y_range: Option<(f64, f64)>,

    /// Samples N (square) or NXxNZ: NX along x (NX z-lines), NZ along z (NZ x-lines),
    /// both ends included.
    #[arg(long, value_name = "N|NXxNZ", default_value = "40", value_parser = parse_grid, allow_hyphen_values = true)]
    pub grid: (usize, usize),

    /// Which lines to draw: x (constant z), z (constant x) or both (the wireframe).
    #[arg(long, value_enum, default_value_t = LinesArg::Both)]
    pub lines: LinesArg,

    /// What hides the lines: the opaque surface (refined between and across the drawn
    /// lines), or only the drawn lines themselves (the classic ridgeline style).
    #[arg(long, value_enum, default_value_t = OcclusionArg::Surface)]
    pub occlusion: OcclusionArg,

    /// Sample each line adaptively until it is within MM of the true curve on the page
    /// (at most 6561 pieces per grid interval); what is hidden is then decided to within
    /// about twice MM.
    #[arg(long, value_name = "MM", default_value_t = horizon::scene::DEFAULT_SAMPLING_MM, conflicts_with = "samples")]
    pub tolerance: f64,

    /// Sample each line at a fixed K points (evenly, at least the grid points) instead of
    /// adaptively.
    #[arg(long, value_name = "K")]
    pub samples: Option<usize>,

    /// The view AZ,EL in degrees: azimuth about the vertical axis, elevation above the
    /// horizon (see above).
    #[arg(long, value_name = "AZ,EL", default_value = "30,30", value_parser = parse_view, allow_hyphen_values = true)]
    pub view: (f64, f64),

    /// Output file; `-` or absent: standard output.
    #[arg(short, long, value_name = "FILE")]
    pub output: Option<PathBuf>,

    /// Output format; default: from the file extension (.svg, .hpgl/.plt/.hpg, .json),
    /// else svg.
    #[arg(short, long, value_enum)]
    pub format: Option<FormatArg>,

    /// Page: A5, A4, A3, A2, A1, A0, letter, legal, tabloid, or WxH in millimetres.
    #[arg(long, value_name = "SIZE", default_value = "A4", value_parser = parse_page)]
    pub page: Page,

    /// Margin on every side, millimetres.
    #[arg(
        long,
        value_name = "MM",
        default_value_t = 10.0,
        allow_hyphen_values = true
    )]
    pub margin: f64,

    /// Pen width in millimetres (the SVG stroke width).
    #[arg(
        long,
        value_name = "MM",
        default_value_t = 0.3,
        allow_hyphen_values = true
    )]
    pub pen_width: f64,

    /// Height of the surface's box relative to its half-width: the samples' y extent is
    /// drawn from -H to +H while x and z run from -1 to 1.
    #[arg(
        long,
        value_name = "H",
        default_value_t = 0.5,
        allow_hyphen_values = true
    )]
    pub height: f64,

    /// Turn the page to landscape (swap its width and height).
    #[arg(long)]
    pub landscape: bool,

    /// What to do with hidden parts of lines: leave them out, or draw them dashed,
    /// dotted or whole on a pen (layer) of their own.
    #[arg(long, value_enum, default_value_t = HiddenArg::Omit)]
    pub hidden: HiddenArg,

    /// Dash pattern for --hidden dashed: millimetres on, millimetres off.
    #[arg(long, value_name = "ON,OFF", default_value = "1,1", value_parser = parse_dash)]
    pub dash: (f64, f64),

    /// What to do with parts seen from below (the underside): draw them with the rest,
    /// on a pen (layer) of their own, or leave them out.
    #[arg(long, value_enum, default_value_t = UndersideArg::Same)]
    pub underside: UndersideArg,

    /// Output resolution in mm: points that move the drawing by less are dropped, and
    /// nothing shorter is written. Default: one plotter unit for HPGL, 0.01 mm for SVG.
    #[arg(long, value_name = "MM")]
    pub resolution: Option<f64>,

    /// HPGL device: its plotter unit, plot area and pens (generic: 40 units per mm).
    #[arg(long, value_name = "NAME", default_value = "generic", value_parser = parse_device)]
    pub device: horizon::output::hpgl::Device,

    /// HPGL pen speed in cm/s (writes VS).
    #[arg(long, value_name = "CM/S")]
    pub speed: Option<f64>,

    /// Print what the run did (counts, silhouette size, length drawn, times) to standard
    /// error.
    #[arg(long)]
    pub stats: bool,
}

/// `horizon report EXPR [OPTIONS]`: error against run time over a ladder of settings.
///
/// Runs the scene with uniform sampling at several densities and adaptive sampling at
/// several tolerances, in both occlusion modes, measures each drawing against a reference
/// much finer than the finest rung, and prints a table: setting, evaluations, run time,
/// error in mm (largest distance from the drawing to the reference and back), and the
/// length drawn that the reference hides and vice versa.
#[derive(Debug, Parser)]
#[command(name = "horizon report", version)]
pub struct ReportCli {
    /// The scene, with the same options as a plot.
    #[command(flatten)]
    pub plot: Cli,

    /// Write the table as CSV.
    #[arg(long)]
    pub csv: bool,

    /// Also draw error against run time (log-log) to this SVG file.
    #[arg(long, value_name = "FILE.svg")]
    pub chart: Option<PathBuf>,
}

const EXAMPLES: &str = "Examples:
  horizon report 'exp(-(x^2+z^2))' --grid 20 --chart error.svg
  horizon 'sin(x)*cos(z)' -o wave.svg
  horizon 'y = exp(-(x^2+z^2))' --x-range -2:2 --z-range -2:2 --grid 60 --view 40,25 -o bump.hpgl
  horizon '-x^2+z' --x-range -3:3 --view -40,-20 --lines x -f json";

/// `--lines` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LinesArg {
    /// Curves of constant z.
    X,
    /// Curves of constant x.
    Z,
    /// Both families.
    Both,
}

impl From<LinesArg> for Lines {
    fn from(l: LinesArg) -> Lines {
        match l {
            LinesArg::X => Lines::X,
            LinesArg::Z => Lines::Z,
            LinesArg::Both => Lines::Both,
        }
    }
}

/// `--occlusion` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OcclusionArg {
    /// The surface hides.
    Surface,
    /// Only the drawn lines hide.
    Lines,
}

impl From<OcclusionArg> for horizon::Occlusion {
    fn from(o: OcclusionArg) -> horizon::Occlusion {
        match o {
            OcclusionArg::Surface => horizon::Occlusion::Surface,
            OcclusionArg::Lines => horizon::Occlusion::Lines,
        }
    }
}

/// `--hidden` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum HiddenArg {
    /// Leave hidden parts out.
    Omit,
    /// Dashes on their own pen.
    Dashed,
    /// Dots on their own pen.
    Dotted,
    /// Whole lines on their own pen.
    Pen,
}

/// `--underside` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum UndersideArg {
    /// With the visible lines.
    Same,
    /// On their own pen.
    Pen,
    /// Left out.
    Omit,
}

/// `--format` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    /// SVG, millimetre page.
    Svg,
    /// HP-GL, plotter units.
    Hpgl,
    /// JSON with projection and paths.
    Json,
}

impl From<FormatArg> for Format {
    fn from(f: FormatArg) -> Format {
        match f {
            FormatArg::Svg => Format::Svg,
            FormatArg::Hpgl => Format::Hpgl,
            FormatArg::Json => Format::Json,
        }
    }
}

/// The format for an output path: by extension, else SVG.
pub fn format_for(path: Option<&std::path::Path>) -> Format {
    let ext = path
        .and_then(|p| p.extension())
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("hpgl" | "hpg" | "plt" | "hgl") => Format::Hpgl,
        Some("json") => Format::Json,
        _ => Format::Svg,
    }
}

fn number(s: &str, what: &str) -> Result<f64, String> {
    let t = s.trim();
    let v: f64 = t
        .parse()
        .map_err(|_| format!("`{t}` is not a number (in {what})"))?;
    if !v.is_finite() {
        return Err(format!("`{t}` is not a finite number (in {what})"));
    }
    Ok(v)
}

/// `MIN:MAX`, finite, MIN < MAX.
pub fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(':')
        .ok_or_else(|| format!("expected MIN:MAX, got `{s}`"))?;
    let (lo, hi) = (number(a, "MIN")?, number(b, "MAX")?);
    if lo > hi {
        let (l, h) = (horizon::error::num(lo), horizon::error::num(hi));
        return Err(format!("the range {l}:{h} is reversed; write {h}:{l}"));
    }
    if lo == hi {
        return Err(format!(
            "the range {} has zero width",
            horizon::error::num(lo) + ":" + &horizon::error::num(hi)
        ));
    }
    Ok((lo, hi))
}

/// `N` or `NXxNZ`.
pub fn parse_grid(s: &str) -> Result<(usize, usize), String> {
    let t = s.trim();
    let one = |p: &str| -> Result<usize, String> {
        p.trim()
            .parse::<usize>()
            .map_err(|_| format!("`{}` is not a whole number of samples", p.trim()))
    };
    let (nx, nz) = match t.split_once(['x', 'X']) {
        Some((a, b)) => (one(a)?, one(b)?),
        None => {
            let n = one(t)?;
            (n, n)
        }
    };
    horizon::grid::check_size(nx, nz).map_err(|e| match e {
        horizon::Error::Setting { reason, .. } => reason,
        other => other.to_string(),
    })?;
    Ok((nx, nz))
}

/// `AZ,EL` in degrees.
pub fn parse_view(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("expected AZ,EL in degrees, got `{s}`"))?;
    let (az, el) = (number(a, "AZ")?, number(b, "EL")?);
    horizon::view::View::new(az, el).map_err(|e| match e {
        horizon::Error::Setting { reason, .. } => reason,
        other => other.to_string(),
    })?;
    Ok((az, el))
}

/// `ON,OFF` dash lengths in millimetres.
pub fn parse_dash(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("expected ON,OFF in mm, got `{s}`"))?;
    let (on, off) = (number(a, "ON")?, number(b, "OFF")?);
    if on <= 0.0 || off <= 0.0 {
        return Err(format!("dash lengths must be positive, got {on},{off}"));
    }
    Ok((on, off))
}

/// An HPGL device name.
pub fn parse_device(s: &str) -> Result<horizon::output::hpgl::Device, String> {
    horizon::output::hpgl::Device::by_name(s.trim()).ok_or_else(|| {
        let names: Vec<&str> = horizon::output::hpgl::DEVICES
            .iter()
            .map(|d| d.name)
            .collect();
        format!("unknown device `{s}`; known: {}", names.join(", "))
    })
}

/// A page name or `WxH` in millimetres.
pub fn parse_page(s: &str) -> Result<Page, String> {
    let t = s.trim();
    let named = match t.to_ascii_lowercase().as_str() {
        "a5" => Some((148.0, 210.0)),
        "a4" => Some((210.0, 297.0)),
        "a3" => Some((297.0, 420.0)),
        "a2" => Some((420.0, 594.0)),
        "a1" => Some((594.0, 841.0)),
        "a0" => Some((841.0, 1189.0)),
        "letter" => Some((215.9, 279.4)),
        "legal" => Some((215.9, 355.6)),
        "tabloid" => Some((279.4, 431.8)),
        _ => None,
    };
    let (width, height) = match named {
        Some(wh) => wh,
        None => {
            let (a, b) = t.split_once(['x', 'X']).ok_or_else(|| {
                format!("`{t}` is no page: use A5..A0, letter, legal, tabloid or WxH in mm")
            })?;
            (number(a, "page width")?, number(b, "page height")?)
        }
    };
    if width <= 0.0 || height <= 0.0 {
        return Err(format!("page {width}x{height} mm has no area"));
    }
    Ok(Page { width, height })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges() {
        assert_eq!(parse_range("-3:3"), Ok((-3.0, 3.0)));
        assert_eq!(parse_range(" 1e-12 : 2e-12 "), Ok((1e-12, 2e-12)));
        assert!(parse_range("3:-3").unwrap_err().contains("reversed"));
        assert!(parse_range("1:1").unwrap_err().contains("zero width"));
        assert!(parse_range("a:1").unwrap_err().contains("not a number"));
        assert!(parse_range("nan:1").unwrap_err().contains("finite"));
        assert!(parse_range("1e999:1").unwrap_err().contains("finite"));
        assert!(parse_range("1").unwrap_err().contains("MIN:MAX"));
    }

    #[test]
    fn grids() {
        assert_eq!(parse_grid("40"), Ok((40, 40)));
        assert_eq!(parse_grid("2x1000"), Ok((2, 1000)));
        assert!(parse_grid("1x5").unwrap_err().contains("at least 2"));
        assert!(parse_grid("1000000x1000000")
            .unwrap_err()
            .contains("memory"));
        assert!(parse_grid("ten").is_err());
    }

    #[test]
    fn views_and_pages() {
        assert_eq!(parse_view("-40,-20"), Ok((-40.0, -20.0)));
        assert!(parse_view("0,91").unwrap_err().contains("elevation"));
        assert_eq!(parse_page("a3").unwrap().width, 297.0);
        assert_eq!(parse_page("100x50").unwrap().height, 50.0);
        assert!(parse_page("0x50").is_err());
        assert!(parse_page("B5").is_err());
    }

    #[test]
    fn formats_from_extensions() {
        use std::path::Path;
        assert_eq!(format_for(Some(Path::new("a.HPGL"))), Format::Hpgl);
        assert_eq!(format_for(Some(Path::new("a.json"))), Format::Json);
        assert_eq!(format_for(Some(Path::new("a"))), Format::Svg);
        assert_eq!(format_for(None), Format::Svg);
    }
}
