//! The residual map: measured − model v_r over (r, θ) on the bins the ranking compares.

use plotters::prelude::*;
use profile::compare::{compare, CompareOptions};

use super::{Measured, Model};
use crate::error::Result;
use crate::plot::{colorbar, mesh, message, render, span, Mark, Scale, FONT, SIZE};

/// The smallest gap between neighbouring distinct values (the bin width), or `default` when
/// there is a single value.
fn bin_width(mut v: Vec<f64>, default: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
    let gap = v
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(f64::INFINITY, f64::min);
    if gap.is_finite() {
        gap
    } else {
        default
    }
}

/// The residual map: measured − model v_r on the bins both fields have in `r_range_cm` (the
/// bins the ranking compares), over (r, θ).
pub fn residual_map(
    measured: &Measured,
    model: Option<&Model>,
    r_range_cm: (f64, f64),
) -> Result<String> {
    const TITLE: &str = "Residual v_r, measured − best case";
    let Some(x) = model else {
        return message("residual", TITLE, "no case has finished yet");
    };
    let opts = CompareOptions {
        r_min_cm: Some(r_range_cm.0),
        r_max_cm: Some(r_range_cm.1),
        skip_fits: true,
        ..Default::default()
    };
    let cmp = match compare(&measured.profile, &x.profile, &opts) {
        Ok(c) => c,
        Err(e) => {
            let why = match e {
                profile::compare::CompareError::TooFewBins { used, min, .. } => {
                    format!(
                        "only {used} measured bin(s) can be compared, at least {min} are needed,"
                    )
                }
                e => e.to_string(),
            };
            return message(
                "residual",
                TITLE,
                &format!(
                    "{why} in the compared r ∈ [{:.2}, {:.2}] cm (measured r ∈ [{:.2}, {:.2}] cm, model r ∈ [{:.2}, {:.2}] cm)",
                    r_range_cm.0,
                    r_range_cm.1,
                    measured.profile.r_range_cm().0,
                    measured.profile.r_range_cm().1,
                    x.profile.r_range_cm().0,
                    x.profile.r_range_cm().1,
                ),
            );
        }
    };
    let cells: Vec<(f64, f64, f64)> = cmp
        .bins
        .iter()
        .map(|b| (b.r_cm, b.theta_deg, -b.diff_cm_s))
        .filter(|c| c.2.is_finite())
        .collect();
    let dr = bin_width(cells.iter().map(|c| c.0).collect(), 0.2);
    let dt = bin_width(cells.iter().map(|c| c.1).collect(), 2.0);
    let xs = span(
        cells.iter().flat_map(|c| [c.0 - dr / 2.0, c.0 + dr / 2.0]),
        0.0,
    );
    let tw = measured.profile.theta_w_deg;
    let m = cells.iter().map(|c| c.2.abs()).fold(1e-9, f64::max);
    let caption = format!("{TITLE} ({})", x.label);
    render("residual", SIZE, |root, meta| {
        let (left, right) = root.split_horizontally(SIZE.0 - 96);
        let mut chart = ChartBuilder::on(&left)
            .caption(caption, (FONT, 14))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(52)
            .build_cartesian_2d(xs.clone(), 0.0..tw)?;
        mesh(&mut chart, "r (cm)", "θ (degrees)")?;
        chart.draw_series(cells.iter().map(|&(r, t, v)| {
            Rectangle::new(
                [(r - dr / 2.0, t - dt / 2.0), (r + dr / 2.0, t + dt / 2.0)],
                Scale::Diverging.at(0.5 + 0.5 * v / m).filled(),
            )
        }))?;
        meta.push("measured − model", Mark::Cells, BLACK, cells.len());
        colorbar(&right, -m..m, Scale::Diverging, "Δv_r (cm/s)")
    })
}
