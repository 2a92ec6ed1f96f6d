//! Cartesian PIV fields: `x_cm, y_cm, vx_cm_s, vy_cm_s` (optionally `vx_se_cm_s, vy_se_cm_s`)
//! on whatever (x, y) grid the camera and the PIV software used, origin at the orifice centre,
//! y up — converted to the polar field about the wedge's virtual apex that the fits of
//! section 4 and every comparison work on.
//!
//! Per cell, with X = x and Y = y − y_apex (y_apex = −D0 / (2 tan θw), the apex of
//! [`crate::Profile`]'s polar grid), r = √(X² + Y²), θ = atan(|X| / Y):
//!
//! - v_r (towards the apex) = −(v_x X + v_y Y) / r, se² = (X/r)² se_x² + (Y/r)² se_y²;
//! - v_θ (away from the centreline) = sgn X · (v_x Y − v_y X) / r, se² = (Y/r)² se_x² +
//!   (X/r)² se_y² (the two components' errors taken as independent).
//!
//! The cells are then brought onto polar bins (both halves of the hopper folded onto |θ|,
//! as the DEM folds them): dr equal to the coarser Cartesian spacing, and dθ = θw / n with n
//! the largest number of angles for which a bin at the lower quartile of the cells' radii is
//! still as wide as a cell (at least 3). A bin's value is the intercept at its centre of a
//! local linear fit to the cells within twice its extent, weighted by 1/se² where the SEs
//! are given (plain otherwise), with the intercept's standard error; neighbouring bins share
//! cells, so their errors are correlated. Cells outside the wedge
//! (|θ| > θw, or below the orifice) and masked cells (an empty or NaN velocity, as PIV exports
//! write them) are left out and counted in the profile's notes.

use std::collections::BTreeMap;

use crate::error::ProfileError;
use crate::field::{finite, standard_error};
use crate::table::{check_duplicate_columns, number, required_number, split_fields, Wedge};
use crate::{Bin, Profile};

/// Column names of the Cartesian format.
pub mod col {
    pub const X: &str = "x_cm";
    pub const Y: &str = "y_cm";
    pub const VX: &str = "vx_cm_s";
    pub const VY: &str = "vy_cm_s";
    pub const VX_SE: &str = "vx_se_cm_s";
    pub const VY_SE: &str = "vy_se_cm_s";
}

/// True when the first non-comment line names `x_cm` and not `r_cm`.
pub(crate) fn is_cartesian(text: &str) -> bool {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    text.lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .is_some_and(|l| {
            let f = split_fields(l);
            let has = |n: &str| f.iter().any(|c| c.eq_ignore_ascii_case(n));
            has(col::X) && !has("r_cm")
        })
}

/// One cell in polar form.
struct Cell {
    r: f64,
    theta_deg: f64,
    vr: f64,
    vr_se: Option<f64>,
    vt: f64,
    vt_se: Option<f64>,
}

/// The smallest gap between distinct values.
fn spacing(values: &mut [f64]) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    values
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|g| *g > 1e-9)
        .reduce(f64::min)
}

/// The weighted least-squares fit v = a + b (r − r_c) + c (θ − θ_c) over `cells`: (a, its
/// standard error). With fewer than four cells, or a singular design, the weighted mean.
fn local_linear(
    cells: &[&Cell],
    rc: f64,
    tc: f64,
    v: fn(&Cell) -> f64,
    se: fn(&Cell) -> Option<f64>,
) -> Option<(f64, f64)> {
    if cells.is_empty() {
        return None;
    }
    let w = |c: &Cell| se(c).map_or(1.0, |s| 1.0 / (s * s));
    let mean = || {
        let sw: f64 = cells.iter().map(|c| w(c)).sum();
        let m = cells.iter().map(|c| w(c) * v(c)).sum::<f64>() / sw;
        (m, 1.0 / sw.sqrt())
    };
    if cells.len() < 4 {
        return Some(mean());
    }
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    for c in cells {
        let x = nalgebra::Vector3::new(1.0, c.r - rc, c.theta_deg - tc);
        ata += w(c) * x * x.transpose();
        atb += w(c) * v(c) * x;
    }
    match ata.try_inverse() {
        Some(inv) if inv[(0, 0)] > 0.0 => Some(((inv * atb)[0], inv[(0, 0)].sqrt())),
        _ => Some(mean()),
    }
}

/// Reads a Cartesian field and converts it; see the module docs.
pub(crate) fn read(text: &str, wedge: Wedge) -> Result<Profile, ProfileError> {
    let theta_w = wedge.theta_w_deg;
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut rows = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let (header_line, header) = rows.next().ok_or(ProfileError::MissingHeader {
        line: 1,
        detail: "; the input is empty".into(),
    })?;
    let names = split_fields(header);
    check_duplicate_columns(&names, header_line)?;
    let find = |n: &str| names.iter().position(|c| c.eq_ignore_ascii_case(n));
    let required = |n: &str| {
        find(n).ok_or_else(|| ProfileError::MissingColumn {
            line: header_line,
            column: n.to_string(),
        })
    };
    let (ix, iy, ivx, ivy) = (
        required(col::X)?,
        required(col::Y)?,
        required(col::VX)?,
        required(col::VY)?,
    );
    // Both standard errors or neither: v_r and v_θ mix the two components.
    let se_cols = match (find(col::VX_SE), find(col::VY_SE)) {
        (Some(a), Some(b)) => Some((a, b)),
        (None, None) => None,
        (Some(_), None) => {
            return Err(ProfileError::MissingColumn {
                line: header_line,
                column: col::VY_SE.into(),
            })
        }
        (None, Some(_)) => {
            return Err(ProfileError::MissingColumn {
                line: header_line,
                column: col::VX_SE.into(),
            })
        }
    };
    let d0 = wedge
        .orifice_cm
        .filter(|d| d.is_finite() && *d > 0.0)
        .ok_or(ProfileError::NeedsOrifice { line: header_line })?;
    let tan_w = theta_w.to_radians().tan();
    let y_apex = -0.5 * d0 / tan_w;

    let (mut cells, mut xs, mut ys) = (Vec::new(), Vec::new(), Vec::new());
    let (mut n_read, mut masked, mut outside) = (0usize, 0usize, 0usize);
    for (line, raw) in rows {
        let f = split_fields(raw);
        if f.len() != names.len() {
            return Err(ProfileError::FieldCount {
                line,
                expected: names.len(),
                found: f.len(),
            });
        }
        n_read += 1;
        let x = finite(line, col::X, required_number(f[ix], line, col::X)?)?;
        let y = finite(line, col::Y, required_number(f[iy], line, col::Y)?)?;
        xs.push(x);
        ys.push(y);
        let (vx, vy) = (
            number(f[ivx], line, col::VX)?,
            number(f[ivy], line, col::VY)?,
        );
        let (Some(vx), Some(vy)) = (vx.filter(|v| !v.is_nan()), vy.filter(|v| !v.is_nan())) else {
            masked += 1;
            continue;
        };
        let vx = finite(line, col::VX, vx)?;
        let vy = finite(line, col::VY, vy)?;
        let se = match se_cols {
            Some((a, b)) => {
                let sx = required_number(f[a], line, col::VX_SE)?;
                let sy = required_number(f[b], line, col::VY_SE)?;
                standard_error(line, col::VX_SE, sx)?;
                standard_error(line, col::VY_SE, sy)?;
                Some((sx, sy))
            }
            None => None,
        };
        let (xx, yy) = (x, y - y_apex);
        let r = xx.hypot(yy);
        let theta_deg = xx.abs().atan2(yy).to_degrees();
        if y < 0.0 || theta_deg > theta_w || r <= 0.0 {
            outside += 1;
            continue;
        }
        let (cx, cy) = (xx / r, yy / r);
        let sgn = if xx < 0.0 { -1.0 } else { 1.0 };
        cells.push(Cell {
            r,
            theta_deg,
            vr: -(vx * cx + vy * cy),
            vr_se: se.map(|(sx, sy)| (cx * sx).hypot(cy * sy)),
            vt: sgn * (vx * cy - vy * cx),
            vt_se: se.map(|(sx, sy)| (cy * sx).hypot(cx * sy)),
        });
    }
    if n_read == 0 {
        return Err(ProfileError::NoBins { line: header_line });
    }
    if cells.is_empty() {
        return Err(ProfileError::NoCellsInside {
            line: header_line,
            cells: n_read,
        });
    }

    // The polar grid: dr the coarser Cartesian spacing, dθ as wide as a cell at the lower
    // quartile radius.
    let (dx, dy) = (spacing(&mut xs), spacing(&mut ys));
    let mut rs: Vec<f64> = cells.iter().map(|c| c.r).collect();
    rs.sort_by(f64::total_cmp);
    let r_q1 = rs[rs.len() / 4];
    let h = match (dx, dy) {
        (Some(a), Some(b)) => a.max(b),
        (Some(a), None) | (None, Some(a)) => a,
        (None, None) => r_q1 * theta_w.to_radians() / 3.0,
    };
    let n_theta = ((theta_w.to_radians() * r_q1 / h).floor() as usize).clamp(3, 90);
    let dtheta = theta_w / n_theta as f64;

    // Each polar bin's value is the intercept of a local linear fit v = a + b (r − r_c) +
    // c (θ − θ_c) to the cells within twice its extent, weighted by 1/se²: a plain mean of
    // the cells whose centres fall in the bin would be the field at their mean position,
    // off the bin centre by up to half a cell — a first-order error of a0/r² · h/2 in v_r.
    let mut occupied: BTreeMap<(i64, usize), usize> = BTreeMap::new();
    for c in &cells {
        let ir = (c.r / h).floor() as i64;
        let it = ((c.theta_deg / dtheta).floor() as usize).min(n_theta - 1);
        *occupied.entry((ir, it)).or_default() += 1;
    }
    let with_se = se_cols.is_some();
    let round = |v: f64| (v * 1e9).round() / 1e9;
    let mut bins: Vec<Bin> = Vec::with_capacity(occupied.len());
    for (&(ir, it), &n) in &occupied {
        let (rc, tc) = ((ir as f64 + 0.5) * h, (it as f64 + 0.5) * dtheta);
        let near: Vec<&Cell> = cells
            .iter()
            .filter(|c| (c.r - rc).abs() <= h && (c.theta_deg - tc).abs() <= dtheta)
            .collect();
        // The centre must lie among the cells: at a masked wall the fit would extrapolate a
        // curved profile with a straight line.
        let spans = |f: fn(&Cell) -> f64, c0: f64| {
            near.iter().any(|c| f(c) <= c0) && near.iter().any(|c| f(c) >= c0)
        };
        if !spans(|c| c.theta_deg, tc) || !spans(|c| c.r, rc) {
            continue;
        }
        let local =
            |v: fn(&Cell) -> f64, se: fn(&Cell) -> Option<f64>| local_linear(&near, rc, tc, v, se);
        let (Some((vr, vr_se)), Some((vt, vt_se))) =
            (local(|c| c.vr, |c| c.vr_se), local(|c| c.vt, |c| c.vt_se))
        else {
            continue;
        };
        let mut b = Bin::new(round(rc), round(tc), vr).with_widths(h, dtheta);
        b.vtheta_cm_s = Some(vt.abs());
        if with_se {
            b.vr_se_cm_s = Some(vr_se);
            b.vtheta_se_cm_s = Some(vt_se);
        }
        b.count = Some(n as u64);
        bins.push(b);
    }
    let n_bins = bins.len();
    let mut note = format!(
        "Cartesian field: {} (x, y) cells converted to (r, θ) about the virtual apex {:.4} cm \
         below the orifice centre (D0 = {d0} cm, θw = {theta_w}°){} and averaged onto {n_bins} \
         polar bins of dr = {h} cm, dθ = {dtheta}°",
        cells.len(),
        -y_apex,
        if with_se {
            ", standard errors propagated"
        } else {
            ""
        },
    );
    if outside > 0 || masked > 0 {
        note.push_str(&format!(
            "; {outside} cell(s) outside the wedge and {masked} masked cell(s) left out"
        ));
    }
    let lines: Vec<usize> = (0..n_bins).map(|i| i + 2).collect();
    Ok(Profile::from_checked_bins(bins, &lines, theta_w, header_line)?.with_notes([note]))
}
