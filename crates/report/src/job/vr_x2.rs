//! Figure 24a: v_r against (θ/θw)² at several r with the stage-1 eq 4.1 fit at each radius,
//! measured and model.

use plotters::prelude::*;
use profile::FieldFit;

use super::radii::{bins_at, measured_points, pick_radii, vr_top, RADII_SHOWN};
use super::{Measured, Model};
use crate::error::Result;
use crate::plot::{chart, color, legend, mesh, render, Mark, SIZE};

/// Samples of eq 4.1 at one radius, v_r0 (1 − F x²), for x² in [0, x2_max].
fn eq41_line(vr0: f64, f: f64, x2_max: f64) -> Vec<(f64, f64)> {
    (0..=10)
        .map(|i| {
            let x2 = x2_max * i as f64 / 10.0;
            (x2, vr0 * (1.0 - f * x2))
        })
        .collect()
}

fn radius_fit(fit: Option<&FieldFit>, r: f64) -> Option<&profile::fit::RadiusFit> {
    fit?.radii.iter().find(|x| (x.r_cm - r).abs() < 1e-3)
}

/// Figure 24a: v_r against (θ/θw)² at several r, measured points with the stage-1 eq 4.1 fit
/// at each radius (solid), the model's points (triangles) and its fit (faint).
pub fn vr_x2(measured: &Measured, model: Option<&Model>) -> Result<String> {
    let m = &measured.profile;
    let tw = m.theta_w_deg;
    let radii = pick_radii(m, model.map(|x| &x.profile), RADII_SHOWN);
    let top = vr_top(m, model, &radii);
    let caption = match model {
        Some(x) => format!(
            "v_r against (θ/θw)²: measured (●), {} (▲), eq 4.1 fits",
            x.label
        ),
        None => "v_r against (θ/θw)² with the eq 4.1 fits".into(),
    };
    render("vr-x2", SIZE, |root, meta| {
        let mut chart = chart(root, &caption, 14, 0.0..1.0, 0.0..top)?;
        mesh(&mut chart, "(θ/θw)² (dimensionless)", "v_r (cm/s)")?;
        for (k, r) in radii.iter().enumerate() {
            let c = color(k);
            let ours = bins_at(m, *r);
            measured_points(&mut chart, meta, &ours, |b| b.x2(tw), c, *r)?;
            let x2_max = ours.iter().map(|b| b.x2(tw)).fold(0.0, f64::max);
            if let Some(rf) = radius_fit(measured.fit.as_ref(), *r) {
                let line = eq41_line(rf.vr0_stage1_cm_s, rf.f_stage1, x2_max);
                meta.push(
                    format!("eq 4.1 fit, measured r = {r:.2} cm"),
                    Mark::Line,
                    c,
                    line.len(),
                );
                chart.draw_series(LineSeries::new(line, c.stroke_width(2)))?;
            }
            if let Some(x) = model {
                let theirs = bins_at(&x.profile, *r);
                chart.draw_series(
                    theirs
                        .iter()
                        .map(|b| TriangleMarker::new((b.x2(tw), b.vr_cm_s), 4, c.filled())),
                )?;
                meta.push(
                    format!("model r = {r:.2} cm"),
                    Mark::Triangles,
                    c,
                    theirs.len(),
                );
                if let Some(rf) = radius_fit(x.fit.as_ref(), *r) {
                    let line = eq41_line(rf.vr0_stage1_cm_s, rf.f_stage1, x2_max);
                    chart.draw_series(LineSeries::new(line, c.mix(0.45).stroke_width(2)))?;
                }
            }
        }
        legend(&mut chart, SeriesLabelPosition::LowerLeft)
    })
}
