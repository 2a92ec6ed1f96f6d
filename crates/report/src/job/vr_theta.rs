//! Figure 23: measured v_r against θ at several r, with the model's lines.

use plotters::prelude::*;

use super::radii::{bins_at, measured_points, pick_radii, vr_top, RADII_SHOWN};
use super::{Measured, Model};
use crate::error::Result;
use crate::plot::{chart, color, legend, mesh, render, Mark, SIZE};

/// Figure 23: measured v_r (points with error bars) and the model (lines) against θ at
/// several r.
pub fn vr_theta(measured: &Measured, model: Option<&Model>) -> Result<String> {
    let m = &measured.profile;
    let radii = pick_radii(m, model.map(|x| &x.profile), RADII_SHOWN);
    let theta_w = m.theta_w_deg;
    let top = vr_top(m, model, &radii);
    let caption = match model {
        Some(x) => format!("v_r against θ: measured (points), {} (lines)", x.label),
        None => "v_r against θ: measured".into(),
    };
    render("vr-theta", SIZE, |root, meta| {
        let mut chart = chart(root, &caption, 15, 0.0..theta_w, 0.0..top)?;
        mesh(&mut chart, "θ (degrees)", "v_r (cm/s)")?;
        for (k, r) in radii.iter().enumerate() {
            let c = color(k);
            let ours = bins_at(m, *r);
            measured_points(&mut chart, meta, &ours, |b| b.theta_deg, c, *r)?;
            if let Some(x) = model {
                let theirs = bins_at(&x.profile, *r);
                if !theirs.is_empty() {
                    chart.draw_series(LineSeries::new(
                        theirs.iter().map(|b| (b.theta_deg, b.vr_cm_s)),
                        c.stroke_width(2),
                    ))?;
                    meta.push(format!("model r = {r:.2} cm"), Mark::Line, c, theirs.len());
                }
            }
        }
        if model.is_some() && !meta.series.iter().any(|s| s.mark == Mark::Line) {
            meta.note = Some("the best case has no bins at the measured radii".into());
        }
        legend(&mut chart, SeriesLabelPosition::LowerLeft)
    })
}
