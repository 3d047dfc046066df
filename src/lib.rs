//! horizon: exact hidden-line-free wireframes of y = f(x, z) for pen plotters.
//!
//! The pipeline, one module a stage, each handing plain validated data to the next:
//! [`expr`] parses and compiles the expression → [`grid`] samples it on the grid →
//! [`view`] projects the samples to page millimetres and puts the lines in front-to-back
//! order → [`horizon`] removes hidden lines against an exact piecewise-linear silhouette →
//! [`scene`] ties the stages together and collects the visible runs into a
//! [`drawing::Drawing`] → [`output`] writes SVG, HPGL or JSON to any `std::io::Write`.
//!
//! The library never prints and never exits; every failure is an [`Error`].
#![forbid(unsafe_code)]

pub mod contour;
pub mod drawing;
pub mod error;
pub mod expr;
pub mod grid;
pub mod horizon;
pub mod output;
pub mod report;
pub mod scene;
pub mod strokes;
pub mod view;

pub use drawing::{Drawing, Family, Page, Path};
pub use error::{Error, Result};
pub use scene::{plot, Lines, Occlusion, Scene};
