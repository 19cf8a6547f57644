//! The crate's error type. Every variant prints as one line that names the file (and the line,
//! table and key where they are known) and says what is wrong, so a binary can print it as is
//! and exit.

use std::fmt;
use std::path::{Path, PathBuf};

use telestab_kernel::KernelError;

/// `path:line` when the line is known, else `path`.
pub(crate) struct Location<'a> {
    pub path: &'a Path,
    pub line: Option<usize>,
}

impl fmt::Display for Location<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(line) => write!(f, "{}:{line}", self.path.display()),
            None => write!(f, "{}", self.path.display()),
        }
    }
}

fn loc(path: &Path, line: &Option<usize>) -> String {
    Location { path, line: *line }.to_string()
}

/// Everything that can go wrong reading, validating, fitting or writing a machine file.
#[derive(Debug, thiserror::Error)]
pub enum MachineError {
    /// A file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },

    /// A file could not be written.
    #[error("{}: cannot write: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },

    /// The text is not valid TOML or CSV, a key is unknown, missing or of the wrong type.
    #[error("{}: {message}", loc(path, line))]
    Syntax {
        /// The file.
        path: PathBuf,
        /// 1-based line, when known.
        line: Option<usize>,
        /// What is wrong, starting with the `[table]` where known.
        message: String,
    },

    /// A required table is missing.
    #[error("{}: [{table}] is missing: {reason}", path.display())]
    MissingTable {
        /// The file.
        path: PathBuf,
        /// The table's name.
        table: &'static str,
        /// Why it is required.
        reason: &'static str,
    },

    /// A value is outside its accepted range or inconsistent with another.
    #[error("{}: [{table}] {key} = {value} {problem}", loc(path, line))]
    Invalid {
        /// The file.
        path: PathBuf,
        /// 1-based line of the value, when known.
        line: Option<usize>,
        /// The table holding the key.
        table: &'static str,
        /// The key.
        key: &'static str,
        /// The value as written (in the file's units).
        value: String,
        /// What is wrong with it, e.g. `is outside [0.3, 10]`.
        problem: String,
    },

    /// The kernel's own validation rejected the converted values.
    #[error("{}: [{table}] rejected by the kernel: {source}", path.display())]
    Kernel {
        /// The file.
        path: PathBuf,
        /// The table that was converted.
        table: &'static str,
        /// The kernel's error.
        #[source]
        source: KernelError,
    },

    /// A [`telestab_kernel::Machine`] was asked for but the file has no mass model.
    #[error(
        "{}: no [mass] table: add [mass] and [boom] (or run `telestab calibrate`), or give --cg and --mass",
        path.display()
    )]
    NoMassModel {
        /// The file.
        path: PathBuf,
    },

    /// The CG fit could not be done.
    #[error("{}: CG fit: {problem}", path.display())]
    Fit {
        /// The CG table.
        path: PathBuf,
        /// What went wrong.
        problem: FitProblem,
    },

    /// The load-cell calibration could not be done.
    #[error("{}: load-cell calibration: {problem}", path.display())]
    LoadCell {
        /// The load-cell table.
        path: PathBuf,
        /// What went wrong.
        problem: LoadCellProblem,
    },
}

/// Why a CG fit failed.
#[derive(Clone, Debug, PartialEq)]
pub enum FitProblem {
    /// Fewer rows marked `use_in_fit` than the model needs.
    TooFewRows {
        /// Rows given.
        rows: usize,
        /// Rows needed.
        needed: usize,
    },
    /// No row with a payload: the unladen mass is not identifiable.
    NoLadenRows,
    /// All rows at one extension: the extension direction (and so the angle map) is not
    /// identifiable.
    OneExtension,
    /// All rows at one boom angle: the boom moments are not identifiable.
    OneAngle,
    /// The data do not determine a parameter (the normal equations are singular).
    Unidentifiable {
        /// The parameter closest to the null direction.
        parameter: &'static str,
        /// Condition number of the scaled normal matrix.
        condition: f64,
    },
    /// Levenberg–Marquardt found no acceptable minimum.
    NoConvergence {
        /// Iterations spent.
        iterations: usize,
    },
    /// The fitted combinations cannot be mapped to a physical mass model with the stated
    /// assumptions.
    Unphysical {
        /// What came out wrong.
        what: &'static str,
        /// Its value (SI).
        value: f64,
    },
}

impl fmt::Display for FitProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FitProblem::TooFewRows { rows, needed } => write!(
                f,
                "{rows} rows marked use_in_fit, the component model needs at least {needed}"
            ),
            FitProblem::NoLadenRows => {
                f.write_str("no row with payload_kg > 0: the unladen mass is not identifiable")
            }
            FitProblem::OneExtension => f.write_str(
                "all rows at one extension: the boom direction (angle map) is not identifiable",
            ),
            FitProblem::OneAngle => {
                f.write_str("all rows at one boom angle: the boom moments are not identifiable")
            }
            FitProblem::Unidentifiable {
                parameter,
                condition,
            } => write!(
                f,
                "the rows do not determine {parameter} (condition number {condition:.1e})"
            ),
            FitProblem::NoConvergence { iterations } => {
                write!(
                    f,
                    "Levenberg-Marquardt did not converge in {iterations} iterations"
                )
            }
            FitProblem::Unphysical { what, value } => {
                write!(
                    f,
                    "{what} = {value:.4} is not physical with the stated assumptions"
                )
            }
        }
    }
}

/// Why a load-cell calibration failed.
#[derive(Clone, Debug, PartialEq)]
pub enum LoadCellProblem {
    /// Not enough rows with `relation = eq` and `use_in_fit = true`.
    TooFewRows {
        /// Rows given.
        rows: usize,
        /// Rows needed.
        needed: usize,
    },
    /// A configuration is outside the machine's range.
    Configuration {
        /// The row label.
        row: String,
        /// The kernel's complaint.
        error: KernelError,
    },
    /// The modelled rear-axle reaction is not positive at a row: the machine would already
    /// have tipped forward there.
    NoRearReaction {
        /// The row label.
        row: String,
        /// The reaction, N.
        reaction_n: f64,
    },
    /// The readings do not span enough range to separate gain from offset.
    OffsetNotIdentifiable,
    /// The fitted gain is outside the kernel's accepted range.
    GainOutOfRange {
        /// The fitted gain.
        gain: f64,
    },
}

impl fmt::Display for LoadCellProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LoadCellProblem::TooFewRows { rows, needed } => write!(
                f,
                "{rows} rows with relation = eq and use_in_fit = true, at least {needed} needed"
            ),
            LoadCellProblem::Configuration { row, error } => write!(f, "row {row}: {error}"),
            LoadCellProblem::NoRearReaction { row, reaction_n } => write!(
                f,
                "row {row}: modelled rear-axle reaction {reaction_n:.0} N is not positive"
            ),
            LoadCellProblem::OffsetNotIdentifiable => f.write_str(
                "the rear-axle reactions of the rows are too close to fit an offset: fit the gain only",
            ),
            LoadCellProblem::GainOutOfRange { gain } => {
                write!(f, "fitted gain {gain:.5} is outside [1e-4, 10]")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_one_line_and_name_file_line_table_and_key() {
        let e = MachineError::Invalid {
            path: PathBuf::from("machines/x.toml"),
            line: Some(4),
            table: "geometry",
            key: "wheelbase_m",
            value: "-1".into(),
            problem: "is outside [0.3, 10]".into(),
        };
        assert_eq!(
            e.to_string(),
            "machines/x.toml:4: [geometry] wheelbase_m = -1 is outside [0.3, 10]"
        );
        let e = MachineError::Fit {
            path: PathBuf::from("t.csv"),
            problem: FitProblem::TooFewRows { rows: 3, needed: 5 },
        };
        assert_eq!(
            e.to_string(),
            "t.csv: CG fit: 3 rows marked use_in_fit, the component model needs at least 5"
        );
        assert!(!e.to_string().contains('\n'));
    }
}
