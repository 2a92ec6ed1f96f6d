//! What the calibrated model still gets wrong: the residual of a case against the measured
//! data per bin, in ṁ and in the paper's terms, and its χ² against the measurement error.
//!
//! Every comparison here runs on one [`Layout`]: the bins that the measured profile and every
//! model profile involved share, inside the r range the preset resolves. The same layout for
//! the best case, its friction neighbours and the probes is what makes their differences
//! comparable (a probe that lost a bin would otherwise look like a change).

use std::collections::{BTreeSet, HashMap};

use profile::fit::{fit_two_stage, FitOptions};
use profile::Profile;
use serde::{Deserialize, Serialize};
use statrs::function::gamma::gamma_ur;

use crate::error::Error;

/// A velocity field with the mass flow rate that goes with it: a measurement or one DEM case.
#[derive(Clone, Copy, Debug)]
pub struct Observation<'a> {
    pub profile: &'a Profile,
    /// ṁ, g/s.
    pub mass_flow_g_s: f64,
    /// Its standard error, g/s.
    pub mass_flow_se_g_s: f64,
}

/// Which velocity component an entry of the layout holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantity {
    Vr,
    Vtheta,
}

/// Bins are matched on their centres to 10⁻³ cm and 10⁻³ degree.
type BinKey = (i64, i64);

fn key(r_cm: f64, theta_deg: f64) -> BinKey {
    (
        (r_cm * 1000.0).round() as i64,
        (theta_deg * 1000.0).round() as i64,
    )
}

/// The common observables: (quantity, bin) entries, then ṁ last.
#[derive(Clone, Debug)]
pub struct Layout {
    entries: Vec<(Quantity, BinKey)>,
    /// r range the layout was cut to, cm.
    pub r_range_cm: (f64, f64),
}

/// One observable's value and standard error.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Value {
    pub v: f64,
    pub se: f64,
}

impl Layout {
    /// The bins shared by `measured` and every model in `models` inside `r_range_cm`; v_θ
    /// where the measurement has it (and every model does). Errors when the measured profile
    /// carries no standard errors of v_r — a residual cannot be judged against noise
    /// nobody stated — or when nothing is shared.
    pub fn common(
        measured: &Profile,
        models: &[&Profile],
        r_range_cm: (f64, f64),
    ) -> Result<Self, Error> {
        if !measured.has_vr_se() {
            return Err(Error::NoMeasurementError);
        }
        let inside = |r: f64| r >= r_range_cm.0 - 1e-9 && r <= r_range_cm.1 + 1e-9;
        let mut entries: BTreeSet<(Quantity, BinKey)> = BTreeSet::new();
        for b in measured.bins().iter().filter(|b| inside(b.r_cm)) {
            let k = key(b.r_cm, b.theta_deg);
            if b.vr_se_cm_s.is_some() {
                entries.insert((Quantity::Vr, k));
            }
            if b.vtheta_cm_s.is_some() && b.vtheta_se_cm_s.is_some() {
                entries.insert((Quantity::Vtheta, k));
            }
        }
        for m in models {
            let have: HashMap<BinKey, &profile::Bin> = m
                .bins()
                .iter()
                .map(|b| (key(b.r_cm, b.theta_deg), b))
                .collect();
            entries.retain(|(q, k)| {
                have.get(k).is_some_and(|b| match q {
                    Quantity::Vr => true,
                    Quantity::Vtheta => b.vtheta_cm_s.is_some(),
                })
            });
        }
        if !entries.iter().any(|(q, _)| *q == Quantity::Vr) {
            return Err(Error::NoCommonBins {
                r_min_cm: r_range_cm.0,
                r_max_cm: r_range_cm.1,
            });
        }
        Ok(Layout {
            entries: entries.into_iter().collect(),
            r_range_cm,
        })
    }

    /// Observables including ṁ.
    pub fn len(&self) -> usize {
        self.entries.len() + 1
    }

    /// Never true: ṁ is always there.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The v_r bins of the layout.
    pub fn n_vr(&self) -> usize {
        self.entries
            .iter()
            .filter(|(q, _)| *q == Quantity::Vr)
            .count()
    }

    /// The observation's values on this layout (ṁ last). A bin a model lacks would have been
    /// left out of the layout, so every lookup succeeds for the profiles it was built from.
    pub(crate) fn values(&self, o: &Observation<'_>) -> Result<Vec<Value>, Error> {
        let have: HashMap<BinKey, &profile::Bin> = o
            .profile
            .bins()
            .iter()
            .map(|b| (key(b.r_cm, b.theta_deg), b))
            .collect();
        let mut out = Vec::with_capacity(self.len());
        for (q, k) in &self.entries {
            let b = have.get(k).ok_or(Error::LayoutMismatch {
                r_cm: k.0 as f64 / 1000.0,
                theta_deg: k.1 as f64 / 1000.0,
            })?;
            out.push(match q {
                Quantity::Vr => Value {
                    v: b.vr_cm_s,
                    se: b.vr_se_cm_s.unwrap_or(0.0),
                },
                Quantity::Vtheta => Value {
                    v: b.vtheta_cm_s.unwrap_or(0.0),
                    se: b.vtheta_se_cm_s.unwrap_or(0.0),
                },
            });
        }
        out.push(Value {
            v: o.mass_flow_g_s,
            se: o.mass_flow_se_g_s,
        });
        Ok(out)
    }

    pub(crate) fn entry(&self, i: usize) -> Option<(Quantity, f64, f64)> {
        self.entries
            .get(i)
            .map(|(q, k)| (*q, k.0 as f64 / 1000.0, k.1 as f64 / 1000.0))
    }
}

/// One bin of the residual map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ResidualBin {
    pub quantity: Quantity,
    pub r_cm: f64,
    pub theta_deg: f64,
    /// Measured speed, cm/s.
    pub measured_cm_s: f64,
    /// The case's speed, cm/s.
    pub model_cm_s: f64,
    /// Measured − model, cm/s.
    pub diff_cm_s: f64,
    /// √(se_measured² + se_model²), cm/s.
    pub sigma_cm_s: f64,
    /// diff / sigma.
    pub pull: f64,
}

/// The mass-flow part of the residual.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MassFlowResidual {
    pub measured_g_s: f64,
    pub model_g_s: f64,
    /// Measured − model, g/s.
    pub diff_g_s: f64,
    pub sigma_g_s: f64,
    /// (model − measured) / measured, as the ranking reports it.
    pub rel_err: f64,
}

/// ΔF and Δv_r0 at one radius (measured − model), from stage 1 of each field's fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RadiusResidual {
    pub r_cm: f64,
    pub d_vr0_cm_s: f64,
    pub d_f: f64,
}

/// The residual in the paper's terms: differences of the fitted constants (measured − model).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PaperTerms {
    pub d_a0: Option<f64>,
    pub d_a1: Option<f64>,
    pub d_b0: Option<f64>,
    pub d_b1: Option<f64>,
    pub radii: Vec<RadiusResidual>,
    /// Why a fit failed, when one did.
    pub fit_error: Option<String>,
}

/// The residual of one case against the measured data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Residual {
    pub r_range_cm: (f64, f64),
    pub bins: Vec<ResidualBin>,
    pub mass_flow: MassFlowResidual,
    /// v_r bins compared.
    pub n_vr: usize,
    /// Σ pull² over the v_r bins.
    pub chi2_vr: f64,
    /// χ²/dof of v_r (dof = bins: nothing was fitted to this data set's noise).
    pub chi2_dof_vr: f64,
    /// Weighted v_r RMSE, cm/s: √(Σ w d² / Σ w), w = 1/σ².
    pub vr_rmse_cm_s: f64,
    pub n_vtheta: usize,
    pub chi2_dof_vtheta: Option<f64>,
    /// χ² over every observable (v_r, v_θ, ṁ) and its degrees of freedom.
    pub chi2_total: f64,
    pub dof_total: usize,
    /// P(χ² ≥ chi2_total) if the only difference were the stated noise.
    pub p_value: f64,
    /// The model fits within noise at the diagnosis's significance level.
    pub within_noise: bool,
    pub paper: PaperTerms,
}

/// Upper tail of the χ² distribution with `dof` degrees of freedom.
pub fn chi2_sf(x: f64, dof: f64) -> f64 {
    if !(x > 0.0) {
        return 1.0;
    }
    gamma_ur(0.5 * dof, 0.5 * x)
}

impl Residual {
    /// The residual of `model` against `measured` on `layout`; `alpha` is the significance
    /// level of the within-noise test.
    pub fn of(
        layout: &Layout,
        measured: &Observation<'_>,
        model: &Observation<'_>,
        alpha: f64,
    ) -> Result<Self, Error> {
        let ym = layout.values(measured)?;
        let yc = layout.values(model)?;
        let n = layout.len();
        let mut bins = Vec::with_capacity(n - 1);
        let (mut chi2_vr, mut chi2_vt, mut n_vt) = (0.0, 0.0, 0usize);
        let (mut wsum, mut wd2) = (0.0, 0.0);
        for i in 0..n - 1 {
            let Some((q, r_cm, theta_deg)) = layout.entry(i) else {
                continue;
            };
            let sigma = (ym[i].se.powi(2) + yc[i].se.powi(2)).sqrt();
            let diff = ym[i].v - yc[i].v;
            let pull = if sigma > 0.0 { diff / sigma } else { 0.0 };
            match q {
                Quantity::Vr => {
                    chi2_vr += pull * pull;
                    if sigma > 0.0 {
                        wsum += 1.0 / (sigma * sigma);
                        wd2 += diff * diff / (sigma * sigma);
                    }
                }
                Quantity::Vtheta => {
                    chi2_vt += pull * pull;
                    n_vt += 1;
                }
            }
            bins.push(ResidualBin {
                quantity: q,
                r_cm,
                theta_deg,
                measured_cm_s: ym[i].v,
                model_cm_s: yc[i].v,
                diff_cm_s: diff,
                sigma_cm_s: sigma,
                pull,
            });
        }
        let (m, c) = (ym[n - 1], yc[n - 1]);
        let sigma_m = (m.se.powi(2) + c.se.powi(2)).sqrt();
        let pull_m = if sigma_m > 0.0 {
            (m.v - c.v) / sigma_m
        } else {
            0.0
        };
        let n_vr = layout.n_vr();
        let chi2_total = chi2_vr + chi2_vt + pull_m * pull_m;
        let p_value = chi2_sf(chi2_total, n as f64);
        Ok(Residual {
            r_range_cm: layout.r_range_cm,
            bins,
            mass_flow: MassFlowResidual {
                measured_g_s: m.v,
                model_g_s: c.v,
                diff_g_s: m.v - c.v,
                sigma_g_s: sigma_m,
                rel_err: (c.v - m.v) / m.v,
            },
            n_vr,
            chi2_vr,
            chi2_dof_vr: chi2_vr / n_vr as f64,
            vr_rmse_cm_s: if wsum > 0.0 { (wd2 / wsum).sqrt() } else { 0.0 },
            n_vtheta: n_vt,
            chi2_dof_vtheta: (n_vt > 0).then(|| chi2_vt / n_vt as f64),
            chi2_total,
            dof_total: n,
            p_value,
            within_noise: p_value >= alpha,
            paper: paper_terms(measured.profile, model.profile, layout.r_range_cm),
        })
    }
}

/// Fits both fields (eqs 4.1–4.3, two-stage) on the layout's r range and differences them.
fn paper_terms(measured: &Profile, model: &Profile, range: (f64, f64)) -> PaperTerms {
    let fit = |p: &Profile| {
        p.restrict_r(Some(range.0), Some(range.1))
            .ok_or_else(|| "no bins in the r range".to_string())
            .and_then(|p| fit_two_stage(&p, &FitOptions::default()).map_err(|e| e.to_string()))
    };
    match (fit(measured), fit(model)) {
        (Ok(a), Ok(b)) => {
            let theirs: HashMap<i64, &profile::fit::RadiusFit> = b
                .radii
                .iter()
                .map(|r| ((r.r_cm * 1000.0).round() as i64, r))
                .collect();
            PaperTerms {
                d_a0: Some(a.a0 - b.a0),
                d_a1: Some(a.a1 - b.a1),
                d_b0: Some(a.b0 - b.b0),
                d_b1: Some(a.b1 - b.b1),
                radii: a
                    .radii
                    .iter()
                    .filter_map(|r| {
                        theirs
                            .get(&((r.r_cm * 1000.0).round() as i64))
                            .map(|o| RadiusResidual {
                                r_cm: r.r_cm,
                                d_vr0_cm_s: r.vr0_stage1_cm_s - o.vr0_stage1_cm_s,
                                d_f: r.f_stage1 - o.f_stage1,
                            })
                    })
                    .collect(),
                fit_error: None,
            }
        }
        (a, b) => PaperTerms {
            fit_error: Some(
                [
                    a.err().map(|e| format!("measured: {e}")),
                    b.err().map(|e| format!("model: {e}")),
                ]
                .into_iter()
                .flatten()
                .collect::<Vec<_>>()
                .join("; "),
            ),
            ..Default::default()
        },
    }
}
