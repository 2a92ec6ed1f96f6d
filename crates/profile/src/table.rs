//! What every CSV reader of the crate shares: fields split at commas (quotes stripped),
//! numbers read with the line and column named in every error, duplicate columns refused, and
//! the hopper a field belongs to ([`Wedge`]).

use crate::error::ProfileError;

pub(crate) fn split_fields(line: &str) -> Vec<&str> {
    line.split(',')
        .map(|f| {
            let f = f.trim();
            f.strip_prefix('"')
                .and_then(|g| g.strip_suffix('"'))
                .unwrap_or(f)
                .trim()
        })
        .collect()
}

pub(crate) fn check_duplicate_columns(fields: &[&str], line: usize) -> Result<(), ProfileError> {
    for (i, f) in fields.iter().enumerate() {
        if fields[..i].iter().any(|g| g.eq_ignore_ascii_case(f)) && !f.is_empty() {
            return Err(ProfileError::DuplicateColumn {
                line,
                column: (*f).to_string(),
            });
        }
    }
    Ok(())
}

pub(crate) fn number(text: &str, line: usize, column: &str) -> Result<Option<f64>, ProfileError> {
    if text.is_empty() {
        return Ok(None);
    }
    text.parse::<f64>()
        .map(Some)
        .map_err(|_| ProfileError::NotNumeric {
            line,
            column: column.to_string(),
            value: text.to_string(),
        })
}

pub(crate) fn required_number(text: &str, line: usize, column: &str) -> Result<f64, ProfileError> {
    number(text, line, column)?.ok_or_else(|| ProfileError::MissingValue {
        line,
        column: column.to_string(),
    })
}

/// The hopper a measured field belongs to, as far as reading it needs: θw for every field, and
/// the orifice width for a Cartesian one, whose origin is the orifice centre while (r, θ) are
/// taken about the virtual apex D0 / (2 tan θw) below it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wedge {
    /// Half-angle θw, degrees.
    pub theta_w_deg: f64,
    /// Orifice width D0, cm.
    pub orifice_cm: Option<f64>,
}
