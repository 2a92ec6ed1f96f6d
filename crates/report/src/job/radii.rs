//! What figures 23 and 24a share: the radii they show, the bins at one, the top of the v_r
//! axis and the measured points with their error bars.

use plotters::prelude::*;
use profile::Profile;

use super::Model;
use crate::plot::{span, swatch, Chart, DrawResult, Mark};

/// Radii (cm) at which both fields have bins, up to `n` spread over the range; the measured
/// radii where the fields share none (the model then has no lines).
pub(super) fn pick_radii(measured: &Profile, model: Option<&Profile>, n: usize) -> Vec<f64> {
    let key = |r: f64| (r * 1e3).round() as i64;
    let ours: Vec<f64> = measured.radii().iter().map(|g| g.r_cm).collect();
    let shared: Vec<f64> = match model {
        Some(m) => {
            let theirs: Vec<i64> = m.radii().iter().map(|g| key(g.r_cm)).collect();
            ours.iter()
                .copied()
                .filter(|r| theirs.contains(&key(*r)))
                .collect()
        }
        None => Vec::new(),
    };
    let all = if shared.is_empty() { ours } else { shared };
    if all.len() <= n {
        return all;
    }
    (0..n)
        .map(|i| all[i * (all.len() - 1) / (n - 1).max(1)])
        .collect()
}

pub(super) fn bins_at(p: &Profile, r: f64) -> Vec<&profile::Bin> {
    p.radii()
        .into_iter()
        .find(|g| (g.r_cm - r).abs() < 1e-3)
        .map(|g| g.bins)
        .unwrap_or_default()
}

/// How many radii figures 23 and 24a show.
pub(super) const RADII_SHOWN: usize = 5;

/// The top of the v_r axis at `radii`: the measured v_r + se and the model's v_r.
pub(super) fn vr_top(m: &Profile, model: Option<&Model>, radii: &[f64]) -> f64 {
    let values = radii.iter().flat_map(|r| {
        let mut v: Vec<f64> = bins_at(m, *r)
            .iter()
            .map(|b| b.vr_cm_s + b.vr_se_cm_s.unwrap_or(0.0))
            .collect();
        if let Some(x) = model {
            v.extend(bins_at(&x.profile, *r).iter().map(|b| b.vr_cm_s));
        }
        v
    });
    span(values.chain([0.0]), 0.06).end
}

/// The measured bins of radius `r` at x = `x_of(bin)`: filled circles with ±se bars, in the
/// legend as "r = … cm".
pub(super) fn measured_points(
    chart: &mut Chart<'_, '_>,
    meta: &mut crate::plot::FigureMeta,
    bins: &[&profile::Bin],
    x_of: impl Fn(&profile::Bin) -> f64,
    c: RGBColor,
    r: f64,
) -> DrawResult {
    chart
        .draw_series(bins.iter().map(|b| {
            let e = b.vr_se_cm_s.unwrap_or(0.0);
            ErrorBar::new_vertical(
                x_of(b),
                b.vr_cm_s - e,
                b.vr_cm_s,
                b.vr_cm_s + e,
                c.stroke_width(1),
                5,
            )
        }))?
        .label(format!("r = {r:.2} cm"))
        .legend(swatch(c));
    chart.draw_series(
        bins.iter()
            .map(|b| Circle::new((x_of(b), b.vr_cm_s), 3, c.filled())),
    )?;
    meta.push(
        format!("measured r = {r:.2} cm"),
        Mark::Circles,
        c,
        bins.len(),
    );
    Ok(())
}
