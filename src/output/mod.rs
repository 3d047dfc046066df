//! Writers: the drawing as SVG, HPGL or JSON.
//!
//! Every writer takes any `std::io::Write` and formats every number through
//! [`fmt`], so the same drawing gives the same bytes on every run.

pub mod fmt;
pub mod hpgl;
pub mod json;
pub mod svg;

/// The output formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// SVG with a millimetre page.
    Svg,
    /// HP-GL in plotter units.
    Hpgl,
    /// JSON with the projection and the visible paths.
    Json,
}

/// How a drawing is written.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Strokes: hidden lines, underside, dashes. Its `resolution` is replaced by the
    /// format's own unless `resolution` below is set.
    pub style: crate::strokes::Style,
    /// Output resolution in mm; `None`: one plotter unit for HPGL, 0.01 mm for SVG.
    pub resolution: Option<f64>,
    /// The HPGL device.
    pub device: hpgl::Device,
    /// HPGL pen speed, cm/s.
    pub speed: Option<f64>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            style: crate::strokes::Style::default(),
            resolution: None,
            device: hpgl::GENERIC,
            speed: None,
        }
    }
}

/// The strokes `format` will write for `drawing` (JSON writes the runs themselves).
pub fn plan(drawing: &crate::Drawing, format: Format, opts: &Options) -> crate::strokes::Plan {
    let resolution = opts.resolution.unwrap_or(match format {
        Format::Hpgl => 1.0 / opts.device.units_per_mm,
        _ => crate::strokes::SVG_RESOLUTION_MM,
    });
    let style = crate::strokes::Style {
        resolution,
        ..opts.style
    };
    // The pen starts at the origin of the plotter: bottom left.
    let start = glam::DVec2::new(0.0, drawing.page.height);
    crate::strokes::plan(&drawing.paths, &style, start)
}

/// Writes `drawing` in `format` to `w`, with the strokes of `plan` for SVG and HPGL.
pub fn write(
    drawing: &crate::Drawing,
    plan: &crate::strokes::Plan,
    format: Format,
    opts: &Options,
    w: &mut impl std::io::Write,
) -> std::io::Result<()> {
    match format {
        Format::Svg => svg::write_plan(drawing, plan, w),
        Format::Hpgl => hpgl::write_plan(drawing, plan, &opts.device, opts.speed, w),
        Format::Json => json::write(drawing, w),
    }
}
