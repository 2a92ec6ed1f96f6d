//! The end of a diagnosis: each contender's best recalibrated case, the verdict between them
//! ([`crate::verdict`]) and the [`Report`] of the error before and after, with its conclusion
//! in words. Pure: the recalibrations' observations in, the report out.

use serde_json::{Map, Value};

use crate::attribute::Attribution;
use crate::candidates::{candidate, Effect};
use crate::error::Error;
use crate::report::{Fitted, Report, Summary};
use crate::residual::{Layout, Observation, Residual};
use crate::verdict::{critical_chi2_1, verdict, Decided};

/// A case of the diagnosis: its id, grid point and observation.
#[derive(Clone, Copy, Debug)]
pub struct Case<'a> {
    pub case_id: &'a str,
    pub params: &'a Map<String, Value>,
    pub obs: Observation<'a>,
}

/// One contender's recalibration: every done case of it.
#[derive(Clone, Debug)]
pub struct Recalibration<'a> {
    pub effect: Effect,
    pub cases: Vec<Case<'a>>,
}

/// The report of a diagnosis whose recalibrations (none when the screen named no effect) are
/// done. `best` is the job's best case and `before` its residual; `attribution` is the
/// screen's. Each contender's best recalibrated case is the least χ² over every observable;
/// between the contenders, [`verdict`] decides (the least χ², unless it beats the screen's
/// leader by less than the χ²₁ critical value at `alpha`).
pub fn conclude(
    layout: &Layout,
    measured: &Observation<'_>,
    best: &Case<'_>,
    before: &Residual,
    attribution: Attribution,
    recalibrations: &[Recalibration<'_>],
    alpha: f64,
) -> Result<Report, Error> {
    let mut attribution = attribution;
    let mut bests: Vec<(Effect, Case<'_>, Residual)> = Vec::new();
    for rc in recalibrations {
        let mut best_of: Option<(Case<'_>, Residual)> = None;
        for c in &rc.cases {
            let r = Residual::of(layout, measured, &c.obs, alpha)?;
            if best_of
                .as_ref()
                .is_none_or(|b| r.chi2_total < b.1.chi2_total)
            {
                best_of = Some((*c, r));
            }
        }
        let Some((c, r)) = best_of else {
            continue;
        };
        if let Some(row) = attribution
            .candidates
            .iter_mut()
            .find(|s| s.effect == rc.effect)
        {
            row.chi2_dof_recalibrated = Some(r.chi2_dof_vr);
        }
        bests.push((rc.effect, c, r));
    }
    let screen: Vec<Effect> = attribution.candidates.iter().map(|c| c.effect).collect();
    let totals: Vec<(Effect, f64)> = bests.iter().map(|b| (b.0, b.2.chi2_total)).collect();
    let decided = verdict(&screen, &totals, alpha);
    let n_recal = bests.len();
    let winner = decided.and_then(|(e, _)| bests.into_iter().find(|b| b.0 == e));
    let mut report = Report {
        parameter: None,
        chi2_dof_before: before.chi2_dof_vr,
        chi2_dof_after: None,
        conclusion: String::new(),
        before: Summary::of(best.case_id, best.params.clone(), before),
        after: None,
        residual_before: before.clone(),
        residual_after: None,
        attribution,
    };
    let Some((effect, case, after)) = winner else {
        report.attribution.effect = Effect::None;
        report.conclusion = if before.within_noise {
            format!(
                "none: the best case already fits within noise (χ²/dof {:.2}, p = {:.2}).",
                before.chi2_total / before.dof_total as f64,
                before.p_value
            )
        } else {
            format!(
                "none: no candidate explains the residual significantly beyond friction (χ²/dof {:.2}).",
                before.chi2_dof_vr
            )
        };
        return Ok(report);
    };
    report.attribution.effect = effect;
    report.parameter = candidate(effect).and_then(|c| {
        case.params
            .get(c.param)
            .and_then(Value::as_f64)
            .map(|v| Fitted {
                param: c.param.to_string(),
                value: v,
                unit: c.unit.to_string(),
            })
    });
    report.chi2_dof_after = Some(after.chi2_dof_vr);
    report.after = Some(Summary::of(case.case_id, case.params.clone(), &after));
    let contest = match decided.map(|d| d.1) {
        Some(Decided::ScreenLeader { rival, delta_chi2 }) => format!(
            " Recalibrated {n_recal} contenders; {} left {delta_chi2:.1} less χ², under the \
             χ²₁ critical value {:.2}: the recalibrations cannot tell the two apart, and \
             the screen's leader stands.",
            rival.key(),
            critical_chi2_1(alpha)
        ),
        _ if n_recal > 1 => format!(" Recalibrated {n_recal} contenders; it left the least χ²."),
        _ => String::new(),
    };
    report.conclusion = format!(
        "{}: adding {} = {} cuts the v_r χ²/dof from {:.2} to {:.2} ({}).{contest}",
        effect.key(),
        report.parameter.as_ref().map_or("?", |p| p.param.as_str()),
        report.parameter.as_ref().map_or(f64::NAN, |p| p.value),
        before.chi2_dof_vr,
        after.chi2_dof_vr,
        if after.within_noise {
            "the model now fits within noise"
        } else {
            "a residual remains"
        }
    );
    report.residual_after = Some(after);
    Ok(report)
}
