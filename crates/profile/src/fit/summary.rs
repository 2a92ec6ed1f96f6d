//! What the fit reports beyond its constants: the final field of eqs 4.1–4.3 over the fitted
//! bins (for R² and χ² per degree of freedom) and the table of per-radius values.

use super::*;

/// The final field, eq 4.1 with v_r0 from eq 4.2 and F from eq 4.3, against every fitted bin:
/// sums weighted as the fits of eq 4.1 are.
pub(super) struct FieldResiduals {
    /// Σ w (v_r − v_r,fit)².
    pub(super) ss_res: f64,
    /// Σ w (v_r − mean v_r)², the weighted mean.
    pub(super) ss_tot: f64,
    /// Bins fitted.
    pub(super) n_used: usize,
}

/// The residuals of the final field (eqs 4.1–4.3 with `consts`) over the kept bins.
pub(super) fn field_residuals(kept: &[RadiusData], consts: &FitConstants) -> FieldResiduals {
    let (mut ss_res, mut wsum, mut wy) = (0.0, 0.0, 0.0);
    for d in kept {
        for i in 0..d.x.len() {
            let w = d.weight(i);
            let pred = consts.vr0_cm_s(d.r) * (1.0 - consts.f(d.r) * d.x[i]);
            ss_res += w * (d.y[i] - pred).powi(2);
            wsum += w;
            wy += w * d.y[i];
        }
    }
    let ybar = wy / wsum;
    let ss_tot: f64 = kept
        .iter()
        .flat_map(|d| (0..d.x.len()).map(move |i| d.weight(i) * (d.y[i] - ybar).powi(2)))
        .sum();
    let n_used: usize = kept.iter().map(|d| d.x.len()).sum();
    FieldResiduals {
        ss_res,
        ss_tot,
        n_used,
    }
}

/// The per-radius table: the bins of each radius (all, and kept by the cut), eq 4.1 of stage 1
/// (v_r0, F), F(r) of eq 4.3 and the stage-2 v_r0 of eq 4.1 with that F.
pub(super) fn radius_fits(
    data: &[RadiusData],
    kept: &[RadiusData],
    stage1: &[Eq41],
    stage2: &[Stage2Radius],
) -> Vec<RadiusFit> {
    data.iter()
        .zip(kept)
        .zip(stage1.iter().zip(stage2))
        .map(|((d, k), (s1, s2))| RadiusFit {
            r_cm: d.r,
            n_bins: d.x.len(),
            n_used: k.x.len(),
            vr0_stage1_cm_s: s1.vr0,
            vr0_stage1_se_cm_s: s1.vr0_se,
            f_stage1: s1.f,
            f_stage1_se: s1.f_se,
            r2_stage1: s1.r2,
            f_eq43: s2.f,
            vr0_cm_s: s2.vr0,
            vr0_se_cm_s: s2.vr0_se,
            r2_stage2: s2.r2,
        })
        .collect()
}
