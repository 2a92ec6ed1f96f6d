//! Errors from reading or building a [`crate::Profile`]: every one names the line (1-based, the
//! header is line 1) and, where there is one, the column, so a user can find the bad cell.

use std::path::PathBuf;

/// Why a profile could not be read or built.
///
/// For a profile built in memory ([`crate::Profile::new`]) the line is the one the bin would
/// have in [`crate::Profile::to_csv_string`]: bin `i` (0-based) is line `i + 2`.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// The file (or string) is empty, or its first line is data rather than a header.
    #[error("line {line}: missing header: the first line must name the columns (r_cm, theta_deg, vr_cm_s, …){detail}")]
    MissingHeader {
        /// Line number (1-based).
        line: usize,
        /// Extra explanation, starting with "; " or empty.
        detail: String,
    },
    /// A required column is absent from the header.
    #[error("line {line}: missing column `{column}` in the header")]
    MissingColumn {
        /// Line number of the header.
        line: usize,
        /// The missing column.
        column: String,
    },
    /// The header names a column twice.
    #[error("line {line}: column `{column}` appears twice in the header")]
    DuplicateColumn {
        /// Line number of the header.
        line: usize,
        /// The repeated column.
        column: String,
    },
    /// A row has a different number of fields from the header.
    #[error("line {line}: expected {expected} fields as in the header, found {found}")]
    FieldCount {
        /// Line number.
        line: usize,
        /// Fields in the header.
        expected: usize,
        /// Fields in this row.
        found: usize,
    },
    /// A required value is empty.
    #[error("line {line}, column `{column}`: missing value")]
    MissingValue {
        /// Line number.
        line: usize,
        /// Column name.
        column: String,
    },
    /// A value is not a number.
    #[error("line {line}, column `{column}`: not a number: {value:?}")]
    NotNumeric {
        /// Line number.
        line: usize,
        /// Column name.
        column: String,
        /// The text found.
        value: String,
    },
    /// A value is NaN or infinite.
    #[error("line {line}, column `{column}`: value is not finite: {value}")]
    NotFinite {
        /// Line number.
        line: usize,
        /// Column name.
        column: String,
        /// The value found.
        value: f64,
    },
    /// θ lies outside [0, θw].
    #[error("line {line}, column `{column}`: theta {value}° is outside [0, {theta_w_deg}] (θw)")]
    ThetaOutOfRange {
        /// Line number.
        line: usize,
        /// Column name (`theta_deg`).
        column: String,
        /// The angle found, degrees.
        value: f64,
        /// The hopper half-angle, degrees.
        theta_w_deg: f64,
    },
    /// r ≤ 0: bins lie above the virtual apex, at r > 0.
    #[error("line {line}, column `{column}`: radius {value} cm must be > 0")]
    NonPositiveRadius {
        /// Line number.
        line: usize,
        /// Column name (`r_cm`).
        column: String,
        /// The radius found, cm.
        value: f64,
    },
    /// A standard error is negative.
    #[error("line {line}, column `{column}`: negative standard error {value}")]
    NegativeStandardError {
        /// Line number.
        line: usize,
        /// Column name.
        column: String,
        /// The value found.
        value: f64,
    },
    /// A standard error is zero, which would give the bin infinite weight (weights are 1/se²).
    #[error("line {line}, column `{column}`: zero standard error (fits weight bins by 1/se²)")]
    ZeroStandardError {
        /// Line number.
        line: usize,
        /// Column name.
        column: String,
    },
    /// Some other value outside its physical range (solid fraction outside [0, 1], a
    /// non-integer count).
    #[error("line {line}, column `{column}`: {problem}")]
    OutOfRange {
        /// Line number.
        line: usize,
        /// Column name.
        column: String,
        /// What is wrong.
        problem: String,
    },
    /// Two rows share the same (r, θ) bin.
    #[error("line {line}, column `theta_deg`: duplicate bin (r = {r_cm} cm, θ = {theta_deg}°), first given on line {first_line}")]
    DuplicateBin {
        /// Line of the second occurrence.
        line: usize,
        /// Bin radius, cm.
        r_cm: f64,
        /// Bin angle, degrees.
        theta_deg: f64,
        /// Line of the first occurrence.
        first_line: usize,
    },
    /// A Cartesian field cannot be placed in (r, θ) without the orifice width: the virtual
    /// apex lies D0 / (2 tan θw) below the orifice centre.
    #[error("line {line}: a Cartesian field (x_cm, y_cm, vx_cm_s, vy_cm_s) is converted to (r, θ) about the wedge's virtual apex, which needs the orifice width D0 (give the orifice width in cm)")]
    NeedsOrifice {
        /// Line of the header.
        line: usize,
    },
    /// No Cartesian cell lies inside the wedge above the orifice.
    #[error("line {line}: none of the {cells} Cartesian cells lies inside the wedge (|θ| ≤ θw about the apex, y ≥ 0)")]
    NoCellsInside {
        /// Line of the header.
        line: usize,
        /// Cells read.
        cells: usize,
    },
    /// The profile has no bins at all.
    #[error("line {line}: no data rows after the header")]
    NoBins {
        /// Line of the header (or 1).
        line: usize,
    },
    /// θw itself is unusable.
    #[error("invalid hopper half-angle θw = {0}°: must be in (0, 90)")]
    InvalidThetaW(f64),
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

impl ProfileError {
    /// The 1-based line the error points at, if it points at one.
    pub fn line(&self) -> Option<usize> {
        use ProfileError::*;
        match self {
            MissingHeader { line, .. }
            | MissingColumn { line, .. }
            | DuplicateColumn { line, .. }
            | FieldCount { line, .. }
            | MissingValue { line, .. }
            | NotNumeric { line, .. }
            | NotFinite { line, .. }
            | ThetaOutOfRange { line, .. }
            | NonPositiveRadius { line, .. }
            | NegativeStandardError { line, .. }
            | ZeroStandardError { line, .. }
            | OutOfRange { line, .. }
            | DuplicateBin { line, .. }
            | NeedsOrifice { line }
            | NoCellsInside { line, .. }
            | NoBins { line } => Some(*line),
            InvalidThetaW(_) | Io { .. } => None,
        }
    }

    /// The column the error points at, if it points at one.
    pub fn column(&self) -> Option<&str> {
        use ProfileError::*;
        match self {
            MissingColumn { column, .. }
            | DuplicateColumn { column, .. }
            | MissingValue { column, .. }
            | NotNumeric { column, .. }
            | NotFinite { column, .. }
            | ThetaOutOfRange { column, .. }
            | NonPositiveRadius { column, .. }
            | NegativeStandardError { column, .. }
            | ZeroStandardError { column, .. }
            | OutOfRange { column, .. } => Some(column),
            DuplicateBin { .. } => Some("theta_deg"),
            MissingHeader { .. }
            | NeedsOrifice { .. }
            | NoCellsInside { .. }
            | FieldCount { .. }
            | NoBins { .. }
            | InvalidThetaW(_)
            | Io { .. } => None,
        }
    }
}
