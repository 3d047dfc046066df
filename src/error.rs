//! The one error type of the library.
//!
//! Every failure the library can report is a variant of [`Error`]. Each variant says what
//! was wrong in words a user of the command line understands; the binary prints it as
//! `error: …` and exits with code 2 for bad input.

use std::fmt;

/// Everything that can go wrong between an expression and a written drawing.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The expression could not be parsed or refers to something that does not exist.
    /// `column` is the 0-based character column the problem starts at, in `input`
    /// (the expression as the user typed it).
    #[error("{}", ExprDisplay { message, input, column: *column })]
    Expression {
        /// What is wrong, e.g. "unknown variable `y`".
        message: String,
        /// The expression as typed.
        input: String,
        /// 0-based character column of the problem in `input`.
        column: usize,
    },
    /// A numeric setting is out of its allowed range or malformed: `what` names the
    /// setting (e.g. "--x-range"), `reason` the problem.
    #[error("{what}: {reason}")]
    Setting {
        /// The setting, as the command line spells it.
        what: String,
        /// Why the value is not accepted.
        reason: String,
    },
    /// Writing the output failed.
    #[error("cannot write output: {0}")]
    Io(#[from] std::io::Error),
}

impl Error {
    /// Shorthand for a [`Error::Setting`].
    pub fn setting(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Setting {
            what: what.into(),
            reason: reason.into(),
        }
    }
}

/// Renders an expression error as the message, the expression and a caret under the column.
struct ExprDisplay<'a> {
    message: &'a str,
    input: &'a str,
    column: usize,
}

impl fmt::Display for ExprDisplay<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Tabs and newlines would move the caret away from its column.
        let shown: String = self
            .input
            .chars()
            .map(|c| if c.is_whitespace() { ' ' } else { c })
            .collect();
        write!(
            f,
            "bad expression: {} (column {})\n  {}\n  {}^",
            self.message,
            self.column + 1,
            shown,
            " ".repeat(self.column)
        )
    }
}

/// A number as messages show it: as typed for everyday magnitudes, in scientific notation
/// for very large or very small ones (so 1e-310 is not 310 zeros).
pub fn num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e9).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn caret_points_at_column() {
        let e = Error::Expression {
            message: "unknown variable `y`".into(),
            input: "x+\ty".into(),
            column: 3,
        };
        let text = e.to_string();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "bad expression: unknown variable `y` (column 4)");
        assert_eq!(lines[1], "  x+ y");
        assert_eq!(lines[2], "     ^");
    }
}
