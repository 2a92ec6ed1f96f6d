//! The rough-wall cut: the (θ/θw)² beyond which the bins near a rough sidewall leave the
//! parabola of eq 4.1, chosen by BIC over the candidate cuts (or fixed by the options).

use super::*;

pub(super) struct Cut {
    pub(super) threshold: Option<f64>,
    pub(super) report: RoughWallCut,
}

pub(super) fn empty_cut(mode: &str) -> RoughWallCut {
    RoughWallCut {
        mode: mode.to_string(),
        applied: false,
        x2_threshold: None,
        theta_threshold_deg: None,
        wall_band_deg: None,
        excluded_bins: 0,
        radii_with_exclusions: 0,
        plateau_mean_vr_cm_s: None,
        plateau_relative_to_vr0: None,
        candidates_admissible: 0,
        bic_no_cut: None,
        bic_best_cut: None,
    }
}

/// Score of one way of splitting the bins: Σ χ² (or RSS) and the parameter count.
pub(super) struct Score {
    pub(super) ss: f64,
    pub(super) k: usize,
    pub(super) plateau_sum: f64,
    pub(super) plateau_n: usize,
    pub(super) plateau_rel_sum: f64,
    pub(super) radii_with_exclusions: usize,
}

pub(super) fn bic(score: &Score, n: usize, weighted: bool, floor: f64) -> f64 {
    let n_f = n as f64;
    let fit_term = if weighted {
        score.ss
    } else {
        n_f * (score.ss.max(floor) / n_f).ln()
    };
    fit_term + score.k as f64 * n_f.ln()
}

/// Scores the split "exclude x ≥ t" (or no cut); `None` when inadmissible.
pub(super) fn score_cut(data: &[RadiusData], t: Option<f64>, scaling: SeScaling) -> Option<Score> {
    let mut score = Score {
        ss: 0.0,
        k: 0,
        plateau_sum: 0.0,
        plateau_n: 0,
        plateau_rel_sum: 0.0,
        radii_with_exclusions: 0,
    };
    let mut consistent = 0;
    for d in data {
        let (kept, dropped) = match t {
            Some(t) => d.subset(|x| x < t),
            None => d.subset(|_| true),
        };
        if kept.x.len() < 3 {
            return None;
        }
        let fit = fit_eq41(&kept, scaling, false).ok()?;
        score.ss += fit.chi2;
        score.k += 2;
        if dropped.x.is_empty() {
            continue;
        }
        score.k += 1;
        score.radii_with_exclusions += 1;
        let wsum: f64 = (0..dropped.x.len()).map(|i| dropped.weight(i)).sum();
        let plateau: f64 = (0..dropped.x.len())
            .map(|i| dropped.weight(i) * dropped.y[i])
            .sum::<f64>()
            / wsum;
        score.ss += (0..dropped.x.len())
            .map(|i| dropped.weight(i) * (dropped.y[i] - plateau).powi(2))
            .sum::<f64>();
        score.plateau_sum += dropped.y.iter().sum::<f64>();
        score.plateau_n += dropped.y.len();
        score.plateau_rel_sum += plateau / fit.vr0;
        let x_out = dropped.x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        // The quadratic fitted to the kept bins reaches v_r ≤ 0 before the outermost bin.
        if fit.vr0 * (1.0 - fit.f * x_out) <= 0.0 {
            consistent += 1;
        }
    }
    if t.is_some() {
        score.k += 1; // the threshold itself
        if score.radii_with_exclusions == 0 || 2 * consistent <= score.radii_with_exclusions {
            return None;
        }
    }
    Some(score)
}

pub(super) fn distinct_x(data: &[RadiusData]) -> Vec<f64> {
    let mut xs: Vec<f64> = data.iter().flat_map(|d| d.x.iter().copied()).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup_by(|a, b| (*a - *b).abs() <= 1e-9);
    xs
}

pub(super) fn describe_cut(
    mode: &str,
    t: f64,
    score: &Score,
    theta_w: f64,
    excluded: usize,
) -> RoughWallCut {
    let theta_t = theta_w * t.max(0.0).sqrt();
    RoughWallCut {
        mode: mode.to_string(),
        applied: excluded > 0,
        x2_threshold: Some(t),
        theta_threshold_deg: Some(theta_t),
        wall_band_deg: Some(theta_w - theta_t),
        excluded_bins: excluded,
        radii_with_exclusions: score.radii_with_exclusions,
        plateau_mean_vr_cm_s: (score.plateau_n > 0)
            .then(|| score.plateau_sum / score.plateau_n as f64),
        plateau_relative_to_vr0: (score.radii_with_exclusions > 0)
            .then(|| score.plateau_rel_sum / score.radii_with_exclusions as f64),
        candidates_admissible: 0,
        bic_no_cut: None,
        bic_best_cut: None,
    }
}

pub(super) fn choose_cut(
    data: &[RadiusData],
    mode: RoughWall,
    theta_w: f64,
    weighted: bool,
    scaling: SeScaling,
) -> Result<Cut, FitError> {
    let excluded_by = |t: f64| data.iter().flat_map(|d| &d.x).filter(|x| **x >= t).count();
    match mode {
        RoughWall::Off => Ok(Cut {
            threshold: None,
            report: empty_cut("off"),
        }),
        RoughWall::Threshold { x2 } => {
            if !(x2.is_finite() && x2 > 0.0) {
                return Err(FitError::InvalidOption(format!(
                    "rough-wall threshold (θ/θw)² = {x2} must be > 0"
                )));
            }
            for d in data {
                let kept = d.x.iter().filter(|x| **x < x2).count();
                if kept < 3 {
                    return Err(FitError::TooFewAngles { r_cm: d.r, kept });
                }
            }
            let excluded = excluded_by(x2);
            let report = match score_cut_any(data, x2, scaling) {
                Some(score) => describe_cut("threshold", x2, &score, theta_w, excluded),
                None => {
                    let mut r = empty_cut("threshold");
                    r.x2_threshold = Some(x2);
                    r.excluded_bins = excluded;
                    r.applied = excluded > 0;
                    r
                }
            };
            Ok(Cut {
                threshold: (excluded > 0).then_some(x2),
                report,
            })
        }
        RoughWall::Auto => {
            let n: usize = data.iter().map(|d| d.x.len()).sum();
            let sum_y2: f64 = data.iter().flat_map(|d| &d.y).map(|y| y * y).sum();
            let floor = (sum_y2 * 1e-28).max(f64::MIN_POSITIVE);
            let base = score_cut(data, None, scaling);
            let bic_no_cut = base.as_ref().map(|s| bic(s, n, weighted, floor));
            let xs = distinct_x(data);
            let mut best: Option<(f64, f64, Score)> = None;
            let mut admissible = 0;
            for pair in xs.windows(2) {
                let t = 0.5 * (pair[0] + pair[1]);
                if let Some(score) = score_cut(data, Some(t), scaling) {
                    admissible += 1;
                    let b = bic(&score, n, weighted, floor);
                    if best.as_ref().is_none_or(|(bb, _, _)| b < *bb) {
                        best = Some((b, t, score));
                    }
                }
            }
            let bic_best_cut = best.as_ref().map(|(b, _, _)| *b);
            let mut cut = match best {
                Some((b, t, score)) if bic_no_cut.is_none_or(|b0| b < b0) => Cut {
                    threshold: Some(t),
                    report: describe_cut("auto", t, &score, theta_w, excluded_by(t)),
                },
                _ => Cut {
                    threshold: None,
                    report: empty_cut("auto"),
                },
            };
            cut.report.candidates_admissible = admissible;
            cut.report.bic_no_cut = bic_no_cut;
            cut.report.bic_best_cut = bic_best_cut;
            Ok(cut)
        }
    }
}

/// Like [`score_cut`] but without the admissibility rule, to describe an imposed cut.
pub(super) fn score_cut_any(data: &[RadiusData], t: f64, scaling: SeScaling) -> Option<Score> {
    let mut score = Score {
        ss: 0.0,
        k: 0,
        plateau_sum: 0.0,
        plateau_n: 0,
        plateau_rel_sum: 0.0,
        radii_with_exclusions: 0,
    };
    for d in data {
        let (kept, dropped) = d.subset(|x| x < t);
        let fit = fit_eq41(&kept, scaling, false).ok()?;
        if !dropped.x.is_empty() {
            score.radii_with_exclusions += 1;
            let mean = dropped.y.iter().sum::<f64>() / dropped.y.len() as f64;
            score.plateau_sum += dropped.y.iter().sum::<f64>();
            score.plateau_n += dropped.y.len();
            score.plateau_rel_sum += mean / fit.vr0;
        }
    }
    Some(score)
}

/// The bins the fits of eqs 4.1–4.3 use: at each radius those below the cut's (θ/θw)²
/// threshold (all of them without a cut). Every radius must keep the three bins eq 4.1 needs.
pub(super) fn apply_cut(
    data: &[RadiusData],
    threshold: Option<f64>,
) -> Result<Vec<RadiusData>, FitError> {
    let kept: Vec<RadiusData> = data
        .iter()
        .map(|d| match threshold {
            Some(t) => d.subset(|x| x < t).0,
            None => d.clone(),
        })
        .collect();
    for d in &kept {
        if d.x.len() < 3 {
            return Err(FitError::TooFewAngles {
                r_cm: d.r,
                kept: d.x.len(),
            });
        }
    }
    Ok(kept)
}
