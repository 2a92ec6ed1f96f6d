//! Reading and writing the measured-profile CSV of the reference README: one row per (r, θ)
//! bin, a header naming the columns, extra columns accepted and ignored.
//!
//! Parsed by hand rather than with a CSV library: the format is plain numbers separated by
//! commas, and hand parsing keeps exact line numbers for every error. Blank lines and lines
//! starting with `#` are skipped; fields may be wrapped in double quotes (without embedded
//! commas).

use std::fmt::Write as _;
use std::path::Path;

use crate::error::ProfileError;
use crate::field::{check_bin, check_theta_w, col, Bin, Profile};
use crate::table::Wedge;
use crate::table::{check_duplicate_columns, number, required_number, split_fields};

/// Where each known column sits in the header.
struct Columns {
    r: usize,
    theta: usize,
    vr: usize,
    vr_se: Option<usize>,
    vtheta: Option<usize>,
    vtheta_se: Option<usize>,
    phi: Option<usize>,
    count: Option<usize>,
    dr: Option<usize>,
    dtheta: Option<usize>,
    n_fields: usize,
}

const KNOWN: [&str; 10] = [
    col::R,
    col::THETA,
    col::VR,
    col::VR_SE,
    col::VTHETA,
    col::VTHETA_SE,
    col::PHI,
    col::COUNT,
    col::DR,
    col::DTHETA,
];

fn parse_header(fields: &[&str], line: usize) -> Result<Columns, ProfileError> {
    let find = |name: &str| fields.iter().position(|f| f.eq_ignore_ascii_case(name));
    check_duplicate_columns(fields, line)?;
    let known = fields
        .iter()
        .filter(|f| KNOWN.iter().any(|k| k.eq_ignore_ascii_case(f)))
        .count();
    if known == 0 {
        let looks_numeric = fields.first().is_some_and(|f| f.parse::<f64>().is_ok());
        let detail = if looks_numeric {
            format!("; line {line} looks like data: {:?}", fields.join(","))
        } else {
            format!("; found {:?}", fields.join(","))
        };
        return Err(ProfileError::MissingHeader { line, detail });
    }
    let required = |name: &str| {
        find(name).ok_or_else(|| ProfileError::MissingColumn {
            line,
            column: name.to_string(),
        })
    };
    Ok(Columns {
        r: required(col::R)?,
        theta: required(col::THETA)?,
        vr: required(col::VR)?,
        vr_se: find(col::VR_SE),
        vtheta: find(col::VTHETA),
        vtheta_se: find(col::VTHETA_SE),
        phi: find(col::PHI),
        count: find(col::COUNT),
        dr: find(col::DR),
        dtheta: find(col::DTHETA),
        n_fields: fields.len(),
    })
}

fn optional_number(
    fields: &[&str],
    idx: Option<usize>,
    line: usize,
    column: &str,
) -> Result<Option<f64>, ProfileError> {
    match idx {
        Some(i) => number(fields[i], line, column),
        None => Ok(None),
    }
}

fn parse_count(text: &str, line: usize) -> Result<Option<u64>, ProfileError> {
    let Some(v) = number(text, line, col::COUNT)? else {
        return Ok(None);
    };
    if !v.is_finite() {
        return Err(ProfileError::NotFinite {
            line,
            column: col::COUNT.to_string(),
            value: v,
        });
    }
    if v < 0.0 || v.fract() != 0.0 || v > u64::MAX as f64 {
        return Err(ProfileError::OutOfRange {
            line,
            column: col::COUNT.to_string(),
            problem: format!("count {v} is not a non-negative integer"),
        });
    }
    Ok(Some(v as u64))
}

fn parse_row(fields: &[&str], cols: &Columns, line: usize) -> Result<Bin, ProfileError> {
    Ok(Bin {
        r_cm: required_number(fields[cols.r], line, col::R)?,
        theta_deg: required_number(fields[cols.theta], line, col::THETA)?,
        vr_cm_s: required_number(fields[cols.vr], line, col::VR)?,
        vr_se_cm_s: optional_number(fields, cols.vr_se, line, col::VR_SE)?,
        vtheta_cm_s: optional_number(fields, cols.vtheta, line, col::VTHETA)?,
        vtheta_se_cm_s: optional_number(fields, cols.vtheta_se, line, col::VTHETA_SE)?,
        phi: optional_number(fields, cols.phi, line, col::PHI)?,
        count: match cols.count {
            Some(i) => parse_count(fields[i], line)?,
            None => None,
        },
        dr_cm: optional_number(fields, cols.dr, line, col::DR)?,
        dtheta_deg: optional_number(fields, cols.dtheta, line, col::DTHETA)?,
    })
}

impl Profile {
    /// Reads a profile in the reference CSV format. `theta_w_deg` is the hopper half-angle
    /// (20° in the paper, [`crate::DEFAULT_THETA_W_DEG`]); θ must lie in [0, θw]. A Cartesian
    /// field is refused here for want of the orifice width: read it with [`Profile::read_csv`].
    ///
    /// Errors name the 1-based line (the header is line 1) and the column.
    pub fn from_csv_str(text: &str, theta_w_deg: f64) -> Result<Profile, ProfileError> {
        Profile::read_csv(
            text,
            Wedge {
                theta_w_deg,
                orifice_cm: None,
            },
        )
    }

    /// Reads a measured field: the polar format of the reference README (`r_cm, theta_deg,
    /// vr_cm_s, …`, optionally with the bin widths `dr_cm, dtheta_deg`) or a Cartesian PIV
    /// field (`x_cm, y_cm, vx_cm_s, vy_cm_s`, optionally `vx_se_cm_s, vy_se_cm_s`; origin at
    /// the orifice centre, y up), which is converted about the virtual apex and averaged onto
    /// polar bins ([`crate::cartesian`]); the profile's [`Profile::notes`] say so.
    pub fn read_csv(text: &str, wedge: Wedge) -> Result<Profile, ProfileError> {
        let theta_w_deg = wedge.theta_w_deg;
        check_theta_w(theta_w_deg)?;
        if crate::cartesian::is_cartesian(text) {
            return crate::cartesian::read(text, wedge);
        }
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut cols: Option<Columns> = None;
        let mut header_line = 1;
        let mut bins = Vec::new();
        let mut lines = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let line = i + 1;
            let trimmed = raw.trim();
            if trimmed.is_empty() || trimmed.starts_with('#') {
                continue;
            }
            let fields = split_fields(trimmed);
            let Some(c) = &cols else {
                cols = Some(parse_header(&fields, line)?);
                header_line = line;
                continue;
            };
            if fields.len() != c.n_fields {
                return Err(ProfileError::FieldCount {
                    line,
                    expected: c.n_fields,
                    found: fields.len(),
                });
            }
            let bin = parse_row(&fields, c, line)?;
            check_bin(&bin, line, theta_w_deg)?;
            bins.push(bin);
            lines.push(line);
        }
        if cols.is_none() {
            return Err(ProfileError::MissingHeader {
                line: 1,
                detail: "; the input is empty".to_string(),
            });
        }
        Profile::from_checked_bins(bins, &lines, theta_w_deg, header_line)
    }

    /// Reads a profile CSV file; see [`Profile::from_csv_str`].
    pub fn from_csv_path(
        path: impl AsRef<Path>,
        theta_w_deg: f64,
    ) -> Result<Profile, ProfileError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ProfileError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Profile::from_csv_str(&text, theta_w_deg)
    }

    /// Reads a measured-field file, polar or Cartesian; see [`Profile::read_csv`].
    pub fn read_csv_path(path: impl AsRef<Path>, wedge: Wedge) -> Result<Profile, ProfileError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ProfileError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Profile::read_csv(&text, wedge)
    }

    /// Writes the profile in the reference CSV format, so the DEM's profiles can be read back
    /// by anything that reads the measured ones. Optional columns appear when any bin has a
    /// value (empty cells where others lack one); numbers are written in Rust's shortest
    /// round-trip form, so reading the text back gives the same bins.
    pub fn to_csv_string(&self) -> String {
        let bins = self.bins();
        let any = |f: fn(&Bin) -> bool| bins.iter().any(f);
        let has_vr_se = any(|b| b.vr_se_cm_s.is_some());
        let has_vtheta = any(|b| b.vtheta_cm_s.is_some());
        let has_vtheta_se = any(|b| b.vtheta_se_cm_s.is_some());
        let has_phi = any(|b| b.phi.is_some());
        let has_count = any(|b| b.count.is_some());
        let has_dr = any(|b| b.dr_cm.is_some());
        let has_dtheta = any(|b| b.dtheta_deg.is_some());
        let mut header = vec![col::R, col::THETA, col::VR];
        let optional = [
            (has_vr_se, col::VR_SE),
            (has_vtheta, col::VTHETA),
            (has_vtheta_se, col::VTHETA_SE),
            (has_phi, col::PHI),
            (has_count, col::COUNT),
            (has_dr, col::DR),
            (has_dtheta, col::DTHETA),
        ];
        header.extend(optional.iter().filter(|(on, _)| *on).map(|(_, name)| *name));
        let mut out = header.join(",");
        out.push('\n');
        let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
        for b in bins {
            let mut row = format!("{},{},{}", b.r_cm, b.theta_deg, b.vr_cm_s);
            if has_vr_se {
                let _ = write!(row, ",{}", opt(b.vr_se_cm_s));
            }
            if has_vtheta {
                let _ = write!(row, ",{}", opt(b.vtheta_cm_s));
            }
            if has_vtheta_se {
                let _ = write!(row, ",{}", opt(b.vtheta_se_cm_s));
            }
            if has_phi {
                let _ = write!(row, ",{}", opt(b.phi));
            }
            if has_count {
                let _ = write!(
                    row,
                    ",{}",
                    b.count.map(|c| c.to_string()).unwrap_or_default()
                );
            }
            if has_dr {
                let _ = write!(row, ",{}", opt(b.dr_cm));
            }
            if has_dtheta {
                let _ = write!(row, ",{}", opt(b.dtheta_deg));
            }
            out.push_str(&row);
            out.push('\n');
        }
        out
    }
}
