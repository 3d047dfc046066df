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

/// The proptest settings of the unit tests: `cases` cases from a fixed seed, so that a run
/// of the suite is reproducible and cannot fail by chance (failures found are kept in
/// `proptest-regressions/` either way); `PROPTEST_RNG_SEED=N` hunts with another seed.
#[cfg(test)]
pub(crate) fn proptest_config(cases: u32) -> proptest::test_runner::Config {
    let mut c = proptest::test_runner::Config::with_cases(cases);
    if std::env::var_os("PROPTEST_RNG_SEED").is_none() {
        c.rng_seed = proptest::test_runner::RngSeed::Fixed(20261214);
    }
    c
}
