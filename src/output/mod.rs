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
    /// HP-GL in plotter units (40 per millimetre).
    Hpgl,
    /// JSON with the projection and the visible paths.
    Json,
}

/// Writes `drawing` in `format` to `w`.
pub fn write(
    drawing: &crate::Drawing,
    format: Format,
    w: &mut impl std::io::Write,
) -> std::io::Result<()> {
    match format {
        Format::Svg => svg::write(drawing, w),
        Format::Hpgl => hpgl::write(drawing, w),
        Format::Json => json::write(drawing, w),
    }
}
