//! The two stages of the fit: eq 4.1 at each radius (v_r0 and F), then eqs 4.2–4.3 across
//! radii (a0, a1 from v_r0; b0, b1 from F); stage 2 again with F(r) fixed by eq 4.3, and the
//! uncertainty of (b0, b1) carried into that of (a0, a1).

use super::*;

/// The bins of one radius as fit inputs.
#[derive(Debug, Clone)]
pub(super) struct RadiusData {
    pub(super) r: f64,
    pub(super) x: Vec<f64>,
    pub(super) y: Vec<f64>,
    pub(super) w: Option<Vec<f64>>,
}

impl RadiusData {
    pub(super) fn subset(&self, keep: impl Fn(f64) -> bool) -> (RadiusData, RadiusData) {
        let mut kept = RadiusData {
            r: self.r,
            x: vec![],
            y: vec![],
            w: self.w.as_ref().map(|_| vec![]),
        };
        let mut dropped = kept.clone();
        for i in 0..self.x.len() {
            let target = if keep(self.x[i]) {
                &mut kept
            } else {
                &mut dropped
            };
            target.x.push(self.x[i]);
            target.y.push(self.y[i]);
            if let (Some(tw), Some(sw)) = (target.w.as_mut(), self.w.as_ref()) {
                tw.push(sw[i]);
            }
        }
        (kept, dropped)
    }

    pub(super) fn weight(&self, i: usize) -> f64 {
        self.w.as_ref().map_or(1.0, |w| w[i])
    }
}

/// The radii eq 4.1 can fit as fit inputs: at each radius with at least three angles, the
/// abscissa x = (θ/θw)² of eq 4.1, the ordinate v_r and, when `weighted`, the weights 1/se².
/// Radii with fewer angles are left out (and reported); eqs 4.2 and 4.3, two parameters each,
/// need at least three radii.
pub(super) fn radius_data(
    profile: &Profile,
    weighted: bool,
) -> Result<(Vec<RadiusData>, Vec<LeftOutRadius>), FitError> {
    let theta_w = profile.theta_w_deg;
    let (groups, short): (Vec<_>, Vec<_>) =
        profile.radii().into_iter().partition(|g| g.bins.len() >= 3);
    let radii_left_out: Vec<LeftOutRadius> = short
        .iter()
        .map(|g| LeftOutRadius {
            r_cm: g.r_cm,
            n_angles: g.bins.len(),
        })
        .collect();
    if groups.len() < 3 {
        return Err(FitError::TooFewRadii {
            found: groups.len(),
        });
    }
    let data: Vec<RadiusData> = groups
        .iter()
        .map(|g| RadiusData {
            r: g.r_cm,
            x: g.bins.iter().map(|b| b.x2(theta_w)).collect(),
            y: g.bins.iter().map(|b| b.vr_cm_s).collect(),
            w: weighted.then(|| {
                g.bins
                    .iter()
                    .map(|b| b.vr_se_cm_s.map_or(1.0, |se| 1.0 / (se * se)))
                    .collect()
            }),
        })
        .collect();
    Ok((data, radii_left_out))
}

/// Eq 4.2, v_r0 = a0 (1/r) + a1, as a design row in r.
fn eq42_design(r: f64) -> [f64; 2] {
    [1.0 / r, 1.0]
}

/// Eq 4.3, F = b0 + b1 r, as a design row in r.
fn eq43_design(r: f64) -> [f64; 2] {
    [1.0, r]
}

/// Stage 1: eq 4.1 at each radius, then eq 4.2 through its v_r0 and eq 4.3 through its F.
pub(super) struct StageOne {
    /// Eq 4.1 at each kept radius.
    pub(super) radii: Vec<Eq41>,
    /// Eq 4.2 (stage 1): (a0, a1).
    pub(super) eq42: LinFit,
    /// Eq 4.3: (b0, b1), which stage 2 keeps.
    pub(super) eq43: LinFit,
}

/// Stage 1 of section 4.2: eq 4.1 fitted at each radius for (v_r0, F), then eq 4.2 fitted
/// across radii to v_r0 and eq 4.3 to F, each radius weighted by 1/var of its value.
pub(super) fn stage_one(
    kept: &[RadiusData],
    weighted: bool,
    opts: &FitOptions,
) -> Result<StageOne, FitError> {
    let radii: Vec<Eq41> = kept
        .iter()
        .map(|d| fit_eq41(d, opts.se_scaling, weighted))
        .collect::<Result<_, _>>()?;
    let rs: Vec<f64> = kept.iter().map(|d| d.r).collect();
    let across = |what: &str, value: fn(&Eq41) -> f64, var: fn(&Eq41) -> f64, design| {
        let y: Vec<f64> = radii.iter().map(value).collect();
        let v: Vec<f64> = radii.iter().map(var).collect();
        fit_across_radii(
            what,
            &rs,
            &y,
            &v,
            design,
            opts.se_scaling,
            opts.weight_radii,
        )
    };
    let eq42 = across("eq 4.2 (stage 1)", |s| s.vr0, |s| s.vr0_var_w, eq42_design)?;
    let eq43 = across("eq 4.3", |s| s.f, |s| s.f_var_w, eq43_design)?;
    Ok(StageOne { radii, eq42, eq43 })
}

/// Stage-1 fit of eq 4.1 at one radius.
#[derive(Debug, Clone)]
pub(super) struct Eq41 {
    pub(super) vr0: f64,
    pub(super) vr0_se: f64,
    /// Variance of v_r0 used to weight eq 4.2.
    pub(super) vr0_var_w: f64,
    pub(super) f: f64,
    pub(super) f_se: f64,
    pub(super) f_var_w: f64,
    pub(super) r2: f64,
    pub(super) chi2: f64,
}

pub(super) fn fit_eq41(
    d: &RadiusData,
    scaling: SeScaling,
    absolute_weights: bool,
) -> Result<Eq41, FitError> {
    let n = d.x.len();
    let x = DMatrix::from_fn(n, 2, |i, j| if j == 0 { 1.0 } else { d.x[i] });
    let y = DVector::from_column_slice(&d.y);
    let w = d.w.as_ref().map(|w| DVector::from_column_slice(w));
    let fit = wls(&x, &y, w.as_ref(), scaling)
        .map_err(|e| lin_err(format!("eq 4.1 at r = {} cm", d.r), e))?;
    let (c0, c1) = (fit.params[0], fit.params[1]);
    if c0 == 0.0 || !(-c1 / c0).is_finite() {
        return Err(FitError::ZeroCentrelineVelocity { r_cm: d.r });
    }
    let f = -c1 / c0;
    // F = −c1/c0: gradient (c1/c0², −1/c0).
    let g = DVector::from_vec(vec![c1 / (c0 * c0), -1.0 / c0]);
    let var_f = |cov: &DMatrix<f64>| (g.transpose() * cov * &g)[(0, 0)].max(0.0);
    let cov_w = if absolute_weights {
        &fit.cov_unscaled
    } else {
        &fit.cov
    };
    Ok(Eq41 {
        vr0: c0,
        vr0_se: fit.se(0),
        vr0_var_w: cov_w[(0, 0)].max(0.0),
        f,
        f_se: var_f(&fit.cov).sqrt(),
        f_var_w: var_f(cov_w),
        r2: fit.r2,
        chi2: fit.chi2,
    })
}

/// Fits y = p0 g(t) + p1 h(t) across radii (eq 4.2: g = 1/r, h = 1; eq 4.3: g = 1, h = r),
/// weighting by 1/var when every variance is positive.
pub(super) fn fit_across_radii(
    what: &str,
    t: &[f64],
    y: &[f64],
    var: &[f64],
    design: fn(f64) -> [f64; 2],
    scaling: SeScaling,
    weight_radii: bool,
) -> Result<LinFit, FitError> {
    let n = t.len();
    let x = DMatrix::from_fn(n, 2, |i, j| design(t[i])[j]);
    let yv = DVector::from_column_slice(y);
    let weighted = weight_radii && var.iter().all(|v| v.is_finite() && *v > 0.0);
    let w = weighted.then(|| DVector::from_iterator(n, var.iter().map(|v| 1.0 / v)));
    wls(&x, &yv, w.as_ref(), scaling).map_err(|e| lin_err(what, e))
}

/// Per-radius stage-2 result: F(r) from eq 4.3, v_r0, its standard error, the variance that
/// weights eq 4.2, R².
pub(super) struct Stage2Radius {
    pub(super) f: f64,
    pub(super) vr0: f64,
    pub(super) vr0_se: f64,
    pub(super) var_w: f64,
    pub(super) r2: f64,
}

/// Stage 2 of section 4.2 for given (b0, b1): eq 4.1 refitted at each radius for v_r0 alone,
/// with F(r) = b0 + b1 r fixed by eq 4.3, then eq 4.2 fitted again to those v_r0.
pub(super) fn stage_two(
    kept: &[RadiusData],
    b0: f64,
    b1: f64,
    weighted: bool,
    opts: &FitOptions,
) -> Result<(Vec<Stage2Radius>, LinFit), FitError> {
    let mut out = Vec::with_capacity(kept.len());
    for d in kept {
        let f = b0 + b1 * d.r;
        let n = d.x.len();
        let x = DMatrix::from_fn(n, 1, |i, _| 1.0 - f * d.x[i]);
        let y = DVector::from_column_slice(&d.y);
        let w = d.w.as_ref().map(|w| DVector::from_column_slice(w));
        let fit = wls(&x, &y, w.as_ref(), opts.se_scaling)
            .map_err(|e| lin_err(format!("stage 2 eq 4.1 at r = {} cm", d.r), e))?;
        let var_w = if weighted {
            fit.cov_unscaled[(0, 0)]
        } else {
            fit.cov[(0, 0)]
        };
        out.push(Stage2Radius {
            f,
            vr0: fit.params[0],
            vr0_se: fit.se(0),
            var_w: var_w.max(0.0),
            r2: fit.r2,
        });
    }
    let rs: Vec<f64> = kept.iter().map(|d| d.r).collect();
    let vr0: Vec<f64> = out.iter().map(|s| s.vr0).collect();
    let var: Vec<f64> = out.iter().map(|s| s.var_w).collect();
    let eq42 = fit_across_radii(
        "eq 4.2 (stage 2)",
        &rs,
        &vr0,
        &var,
        eq42_design,
        opts.se_scaling,
        opts.weight_radii,
    )?;
    Ok((out, eq42))
}

/// The covariance of (a0, a1) of eq 4.2 after stage 2, with the uncertainty of (b0, b1) of
/// eq 4.3 carried in: stage 2 conditions on F(r), so `eq42.cov` alone is too small; this adds
/// J cov_b Jᵀ, J = ∂(a0, a1)/∂(b0, b1) by central differences of stage 2 (steps of 1e-3 of
/// each standard error). Without finite positive standard errors of (b0, b1) it is
/// `eq42.cov`.
pub(super) fn a_covariance(
    kept: &[RadiusData],
    eq42: &LinFit,
    eq43: &LinFit,
    weighted: bool,
    opts: &FitOptions,
) -> Result<DMatrix<f64>, FitError> {
    let (b0, b1) = (eq43.params[0], eq43.params[1]);
    let mut cov_a = eq42.cov.clone();
    let se_b = [eq43.se(0), eq43.se(1)];
    if se_b.iter().all(|s| s.is_finite() && *s > 0.0) {
        let mut jac = DMatrix::zeros(2, 2);
        for (j, se) in se_b.iter().enumerate() {
            let h = 1e-3 * se;
            let shift = |sign: f64| {
                let (db0, db1) = if j == 0 {
                    (sign * h, 0.0)
                } else {
                    (0.0, sign * h)
                };
                stage_two(kept, b0 + db0, b1 + db1, weighted, opts).map(|(_, f)| f.params)
            };
            let d = (shift(1.0)? - shift(-1.0)?) / (2.0 * h);
            jac.set_column(j, &d);
        }
        cov_a += &jac * &eq43.cov * jac.transpose();
    }
    Ok(cov_a)
}
