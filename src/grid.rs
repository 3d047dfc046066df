//! Sampling: the expression on an NX × NZ grid.
//!
//! This is the one place that decides what "no surface here" means: a sample that is NaN
//! or ±inf is undefined, and is stored as NaN for every later stage to see as a break.

use crate::error::{Error, Result};
use crate::expr::Expression;

/// The most samples a grid may have. Past this the grid is refused before anything is
/// allocated: each sample costs about 40 bytes along the pipeline (value, page point,
/// silhouette share), so this caps a plot at roughly 1 GB.
pub const MAX_SAMPLES: usize = 25_000_000;

/// Bytes of memory one sample needs along the pipeline, for the refusal message.
const BYTES_PER_SAMPLE: usize = 40;

/// The sampled surface.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// The x of each column, increasing, both ends of the range included.
    pub xs: Vec<f64>,
    /// The z of each row, increasing, both ends of the range included.
    pub zs: Vec<f64>,
    /// `ys[j * xs.len() + i]` = f(xs[i], zs[j]), or NaN where f is not finite.
    pub ys: Vec<f64>,
}

impl Grid {
    /// Samples along x (the number of z-lines).
    pub fn nx(&self) -> usize {
        self.xs.len()
    }
    /// Samples along z (the number of x-lines).
    pub fn nz(&self) -> usize {
        self.zs.len()
    }
    /// The sample at column `i`, row `j` (NaN where undefined).
    pub fn y(&self, i: usize, j: usize) -> f64 {
        self.ys[j * self.xs.len() + i]
    }
    /// The smallest and largest defined sample, or `None` if none is defined.
    pub fn y_extent(&self) -> Option<(f64, f64)> {
        let mut it = self.ys.iter().copied().filter(|y| y.is_finite());
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), y| {
            (if y < lo { y } else { lo }, if y > hi { y } else { hi })
        }))
    }
}

/// `n` evenly spaced values from `lo` to `hi`, both included exactly. Written as a
/// weighted sum, not `lo + t·(hi − lo)`, so that `hi − lo` can never overflow.
pub fn spaced(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let last = (n - 1) as f64;
    (0..n)
        .map(|i| {
            if i == n - 1 {
                hi
            } else {
                let t = i as f64 / last;
                lo * (1.0 - t) + hi * t
            }
        })
        .collect()
}

/// Checks a grid size: both sides at least 2, and no more than [`MAX_SAMPLES`] samples.
pub fn check_size(nx: usize, nz: usize) -> Result<()> {
    if nx < 2 || nz < 2 {
        return Err(Error::setting(
            "--grid",
            format!("each side needs at least 2 samples, got {nx}x{nz}"),
        ));
    }
    match nx.checked_mul(nz) {
        Some(n) if n <= MAX_SAMPLES => Ok(()),
        n => {
            let bytes = n.map_or(f64::INFINITY, |n| n as f64 * BYTES_PER_SAMPLE as f64);
            Err(Error::setting(
                "--grid",
                format!(
                    "{nx}x{nz} would need about {} of memory; the limit is {} samples (about {})",
                    human_bytes(bytes),
                    MAX_SAMPLES,
                    human_bytes((MAX_SAMPLES * BYTES_PER_SAMPLE) as f64)
                ),
            ))
        }
    }
}

fn human_bytes(b: f64) -> String {
    const UNITS: [&str; 6] = ["B", "KB", "MB", "GB", "TB", "PB"];
    let mut v = b;
    let mut u = 0;
    while v >= 1000.0 && u + 1 < UNITS.len() {
        v /= 1000.0;
        u += 1;
    }
    if v.is_finite() {
        format!("{v:.1} {}", UNITS[u])
    } else {
        "more than 1 EB".to_string()
    }
}

/// Samples `expr` on `nx` × `nz` points over the two ranges (both ends included).
pub fn sample(
    expr: &Expression,
    x: (f64, f64),
    z: (f64, f64),
    nx: usize,
    nz: usize,
) -> Result<Grid> {
    check_size(nx, nz)?;
    let xs = spaced(x.0, x.1, nx);
    let zs = spaced(z.0, z.1, nz);
    let mut ys = Vec::with_capacity(nx * nz);
    let mut row = Vec::with_capacity(nx);
    for &zj in &zs {
        expr.eval_row(&xs, zj, &mut row);
        ys.extend(
            row.iter()
                .map(|&y| if y.is_finite() { y } else { f64::NAN }),
        );
    }
    Ok(Grid { xs, zs, ys })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spaced_hits_both_ends_and_never_overflows() {
        let v = spaced(-1.0, 1.0, 5);
        assert_eq!(v, vec![-1.0, -0.5, 0.0, 0.5, 1.0]);
        let w = spaced(-f64::MAX, f64::MAX, 3);
        assert_eq!(w, vec![-f64::MAX, 0.0, f64::MAX]);
        let t = spaced(1e-12, 2e-12, 11);
        assert!(t.windows(2).all(|p| p[1] > p[0]));
    }

    #[test]
    fn sizes_are_checked_before_allocating() {
        assert!(check_size(2, 2).is_ok());
        assert!(check_size(2, 1000).is_ok());
        let e = check_size(1, 10).unwrap_err().to_string();
        assert!(e.contains("at least 2"), "{e}");
        let e = check_size(1_000_000, 1_000_000).unwrap_err().to_string();
        assert!(e.contains("40.0 TB"), "{e}");
        assert!(check_size(usize::MAX, usize::MAX).is_err());
    }

    #[test]
    fn undefined_samples_become_nan() {
        let e = Expression::parse("sqrt(1 - x^2 - z^2)").unwrap();
        let g = sample(&e, (-1.0, 1.0), (-1.0, 1.0), 3, 3).unwrap();
        assert_eq!(g.y(1, 1), 1.0);
        assert!(g.y(0, 0).is_nan());
        let e = Expression::parse("1/x").unwrap();
        let g = sample(&e, (-1.0, 1.0), (0.0, 1.0), 3, 2).unwrap();
        assert!(g.y(1, 0).is_nan(), "inf is undefined too");
        assert_eq!(g.y_extent(), Some((-1.0, 1.0)));
    }
}
