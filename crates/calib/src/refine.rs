//! Beyond the grid (issue 19): surrogates of the job's two objectives over the continuous box
//! its grid spans, new cases between the grid points where the paper's two-stage logic says
//! to look, and the posterior over the parameters.
//!
//! Every decision is a pure function of the job's request and its stored cases (the scheduler
//! only reads and writes rows), and every new case is an ordinary case ([`crate::plan`]'s
//! pipeline: same spec rules, warm start, targets, deterministic id). The statistics are in
//! the `surrogate` crate; this module maps cases to observations and proposals to cases.

use std::collections::HashSet;

use hopper::Preset;
use serde::Serialize;
use serde_json::{Map, Value};
use surrogate::{AcquireOptions, Gp, Observation, Problem, Proposal};
use wire::CaseState;

use crate::{
    base_of, case_at, grid_centre, plan, rank, refine_box, CasePlan, Invalid, JobRequest,
    RankEntry, RankInput, RankingOptions, RefineBox, RefinementEnd, Result,
};

/// A job's cases as the surrogates see them.
#[derive(Clone, Debug, Default)]
pub struct Observations {
    /// Relative ṁ error, with (SE(ṁ)/ṁ_measured)².
    pub mass: Vec<Observation>,
    /// ln(χ²/dof), with its variance (from the field's own SE, else 2/N).
    pub field: Vec<Observation>,
    /// The median count of bins compared.
    pub n_bins: f64,
}

/// A case's point in the box, where every axis of it is a number in its params.
fn point_of(bx: &RefineBox, params: &Map<String, Value>) -> Option<Vec<f64>> {
    bx.domain
        .names
        .iter()
        .map(|n| params.get(n).and_then(Value::as_f64))
        .collect()
}

pub fn observations(
    bx: &RefineBox,
    inputs: &[RankInput],
    measured_mass_flow_g_s: f64,
) -> Observations {
    let mut out = Observations::default();
    let mut bins = Vec::new();
    for i in inputs.iter().filter(|i| i.state == CaseState::Done) {
        let (Some(o), Some(x)) = (&i.objectives, point_of(bx, &i.params)) else {
            continue;
        };
        if !o.mass_flow_rel_err.is_finite() {
            continue;
        }
        // A case without an SE (stored before SEs were) counts as 1 % of ṁ.
        let se = i
            .mass_flow_se_g_s
            .filter(|s| s.is_finite() && *s > 0.0)
            .unwrap_or(0.01 * measured_mass_flow_g_s)
            / measured_mass_flow_g_s;
        out.mass.push(Observation {
            x: x.clone(),
            y: o.mass_flow_rel_err,
            noise_var: se * se,
        });
        if let Some(c) = o.chi2_per_dof.filter(|c| c.is_finite() && *c > 0.0) {
            let n = o.n_bins.unwrap_or(1).max(1) as f64;
            bins.push(n);
            let var = match o.chi2_per_dof_se {
                Some(s) if s.is_finite() => (s / c).powi(2),
                _ => 2.0 / n,
            };
            out.field.push(Observation {
                x,
                y: c.ln(),
                noise_var: var,
            });
        }
    }
    bins.sort_by(f64::total_cmp);
    out.n_bins = bins.get(bins.len() / 2).copied().unwrap_or(0.0);
    out
}

/// What the scheduler does next with a finished grid (or round).
#[derive(Clone, Debug)]
pub enum Next {
    /// Run these cases as round `round`.
    Run {
        round: u32,
        cases: Vec<CasePlan>,
        proposal: Proposal,
    },
    /// Refinement is over (or was never asked for): store the ranking.
    Stop(Option<RefinementEnd>),
}

/// The job's best case by the paper's ranking.
fn best_entry(
    req: &JobRequest,
    preset: Preset,
    inputs: &[RankInput],
    mdot: f64,
) -> Option<RankEntry> {
    rank(inputs.to_vec(), preset, mdot, &req.ranking, true)
        .entries
        .into_iter()
        .find(|e| e.rank == Some(1))
}

/// A coordinate rounded to a thousandth of its axis's width (to 1-2-5 digits), so that case
/// params read as the user would type them.
fn round_to_axis(v: f64, lo: f64, hi: f64) -> f64 {
    let step = 10f64.powf(((hi - lo) / 1000.0).log10().floor());
    ((v / step).round() * step * 1e12).round() / 1e12
}

/// The next round of a job whose every case has finished: new cases, or the end.
/// `workers` is the default batch (free workers); `max_cases` the job's cap.
pub fn next_round(
    req: &JobRequest,
    inputs: &[RankInput],
    measured_mass_flow_g_s: f64,
    workers: usize,
    max_cases: usize,
) -> Result<Next> {
    let Some(opts) = req.refine.clone().filter(|o| o.budget > 0) else {
        return Ok(Next::Stop(None));
    };
    let job = plan(req, max_cases.max(inputs.len()))?;
    let preset = job.preset;
    let (base, base_spec) = base_of(&job.request, preset, job.request.seed.unwrap_or(1))?;
    let grid = job.request.grid.clone().unwrap_or_default();
    let bx = refine_box(&grid, preset, &base)?;
    let rounds = inputs.iter().map(|i| i.round).max().unwrap_or(0);
    let refined = inputs.iter().filter(|i| i.round > 0).count();
    let end = |reason: String| {
        Ok(Next::Stop(Some(RefinementEnd {
            rounds,
            cases: refined,
            budget: opts.budget,
            reason,
        })))
    };
    let left = (opts.budget as usize).saturating_sub(refined);
    if left == 0 {
        return end(format!("budget of {} cases spent", opts.budget));
    }
    let obs = observations(&bx, inputs, measured_mass_flow_g_s);
    if obs.mass.len() < 3 {
        return end(format!(
            "{} cases with a result in the box: too few to fit a surrogate (3 at least)",
            obs.mass.len()
        ));
    }
    let existing: Vec<Vec<f64>> = inputs
        .iter()
        .filter_map(|i| point_of(&bx, &i.params))
        .collect();
    let batch = opts.batch.map_or(workers.max(1), |b| b as usize).min(left);
    let problem = Problem {
        domain: &bx.domain,
        mass: &obs.mass,
        field: &obs.field,
        tolerance: req.ranking.mass_flow_tolerance,
    };
    let acquire = AcquireOptions {
        batch,
        min_improvement: opts.min_improvement,
        min_distance: opts.min_distance,
        seed: job
            .request
            .seed
            .unwrap_or(1)
            .wrapping_add(u64::from(rounds)),
    };
    let proposal = surrogate::propose(&problem, &existing, &acquire)
        .map_err(|e| Invalid::new("refine", format!("surrogate: {e}")))?;
    // Held axes take the best case's value.
    let best = best_entry(req, preset, inputs, measured_mass_flow_g_s);
    let warm_keys: HashSet<String> = job
        .cases
        .iter()
        .filter(|c| c.spec.warm_start.is_some())
        .filter_map(|c| hopper::flow::flow_key(&c.spec).ok())
        .collect();
    let centre = grid_centre(&grid, &base_spec);
    let adaptive = job.request.adaptive.unwrap_or(false);
    let known: HashSet<&str> = inputs.iter().map(|i| i.case_id.as_str()).collect();
    let mut cases = Vec::new();
    for x in &proposal.points {
        let mut params = Map::new();
        for k in &bx.held {
            if let Some(v) = best.as_ref().and_then(|b| b.params.get(k)) {
                params.insert(k.clone(), v.clone());
            }
        }
        for (i, n) in bx.domain.names.iter().enumerate() {
            let v = round_to_axis(x[i], bx.domain.lo[i], bx.domain.hi[i]);
            params.insert(n.clone(), Value::from(v));
        }
        let warm = job.request.warm_start.unwrap_or(false);
        let mut case = case_at(
            preset,
            &base,
            params.clone(),
            warm.then_some(centre),
            adaptive,
        )?;
        if warm {
            let shared = hopper::flow::flow_key(&case.spec)
                .ok()
                .is_some_and(|k| warm_keys.contains(&k));
            if !shared {
                case = case_at(preset, &base, params, None, adaptive)?;
            }
        }
        if !known.contains(case.id.as_str()) && !cases.iter().any(|c: &CasePlan| c.id == case.id) {
            cases.push(case);
        }
    }
    if cases.is_empty() {
        return end(proposal
            .stop
            .clone()
            .unwrap_or_else(|| "the proposed points are cases the job already holds".to_string()));
    }
    Ok(Next::Run {
        round: rounds + 1,
        cases,
        proposal,
    })
}

/// One case on the posterior's page.
#[derive(Clone, Debug, Serialize)]
pub struct PosteriorCase {
    pub case_id: String,
    pub params: Map<String, Value>,
    pub refined: bool,
    pub round: u32,
    pub within_tolerance: Option<bool>,
    pub chi2_per_dof: Option<f64>,
    /// Inside the posterior's 95 % highest-density region.
    pub inside_95: bool,
}

/// The best objective as cases accumulate (grid order, then the rounds).
#[derive(Clone, Debug, Serialize)]
pub struct ConvergencePoint {
    pub cases: usize,
    /// Lowest χ²/dof among the cases so far within the ṁ tolerance (none until one is).
    pub best_chi2_per_dof: Option<f64>,
    /// Smallest |ṁ error| so far.
    pub best_mass_flow_rel_err: f64,
}

/// What `GET /v1/jobs/{id}/posterior` answers.
#[derive(Clone, Debug, Serialize)]
pub struct PosteriorReport {
    /// The parameters of the box, in order.
    pub parameters: Vec<String>,
    pub held: Vec<String>,
    pub posterior: surrogate::Posterior,
    /// Cases with a result in the box.
    pub cases: Vec<PosteriorCase>,
    pub grid_cases_inside_95: usize,
    pub refined_cases: usize,
    /// The job's best case by the paper's ranking (refined cases included).
    pub best: Option<RankEntry>,
    pub surrogates: Surrogates,
    pub convergence: Vec<ConvergencePoint>,
    /// The surrogates' means over each pair of axes, the others at the MAP.
    pub maps: Vec<PairMap>,
    /// The prior of ṁ's error and the field's weight (see [`surrogate::Likelihood`]).
    pub method: String,
}

/// The surrogates over one pair of axes (`x`, `y`: indices into `parameters`), the other
/// axes at the posterior's MAP, on a `PAIR_MAP_N` × `PAIR_MAP_N` grid of cell centres.
#[derive(Clone, Debug, Serialize)]
pub struct PairMap {
    pub x: usize,
    pub y: usize,
    pub xs: Vec<f64>,
    pub ys: Vec<f64>,
    /// χ²/dof from the field surrogate's mean, `[iy][ix]`; absent without a field surrogate.
    pub chi2_per_dof: Option<Vec<Vec<f64>>>,
    /// P(|ṁ error| ≤ tolerance) from the ṁ surrogate, `[iy][ix]`.
    pub p_within_tolerance: Vec<Vec<f64>>,
}

/// Cells per side of a [`PairMap`].
pub const PAIR_MAP_N: usize = 24;

fn pair_maps(
    domain: &surrogate::Domain,
    mass: &Gp,
    field: Option<&Gp>,
    at: &[f64],
    tol: f64,
) -> Vec<PairMap> {
    let d = domain.dim();
    let centres = |i: usize| -> Vec<f64> {
        (0..PAIR_MAP_N)
            .map(|k| {
                domain.lo[i] + (k as f64 + 0.5) / PAIR_MAP_N as f64 * (domain.hi[i] - domain.lo[i])
            })
            .collect()
    };
    let mut out = Vec::new();
    for x in 0..d {
        for y in (x + 1)..d {
            let (xs, ys) = (centres(x), centres(y));
            let point = |vx: f64, vy: f64| {
                let mut p = at.to_vec();
                p[x] = vx;
                p[y] = vy;
                p
            };
            let p_within = ys
                .iter()
                .map(|vy| {
                    xs.iter()
                        .map(|vx| {
                            let (m, v) = mass.predict(&point(*vx, *vy));
                            surrogate::p_within(m, v, tol)
                        })
                        .collect()
                })
                .collect();
            let chi2 = field.map(|f| {
                ys.iter()
                    .map(|vy| {
                        xs.iter()
                            .map(|vx| f.predict(&point(*vx, *vy)).0.exp())
                            .collect()
                    })
                    .collect()
            });
            out.push(PairMap {
                x,
                y,
                xs,
                ys,
                chi2_per_dof: chi2,
                p_within_tolerance: p_within,
            });
        }
    }
    out
}

#[derive(Clone, Debug, Serialize)]
pub struct Surrogates {
    pub mass_flow: surrogate::Hyper,
    pub field: Option<surrogate::Hyper>,
    pub observations: usize,
    pub field_observations: usize,
}

/// The posterior of a job from its stored cases (any cases with results: a job still running
/// gives the posterior of what it has).
pub fn posterior_of(
    req: &JobRequest,
    inputs: &[RankInput],
    measured_mass_flow_g_s: f64,
) -> Result<PosteriorReport> {
    let preset = Preset::parse(req.preset.as_deref().unwrap_or(crate::DEFAULT_PRESET))
        .map_err(|e| Invalid::new("preset", e.to_string()))?;
    let (base, _) = base_of(req, preset, req.seed.unwrap_or(1))?;
    let grid = req.grid.clone().unwrap_or_else(crate::paper_grid);
    let bx = refine_box(&grid, preset, &base)?;
    let obs = observations(&bx, inputs, measured_mass_flow_g_s);
    if obs.mass.len() < 3 {
        return Err(Invalid::new(
            "cases",
            format!(
                "{} cases have results in the box; the posterior needs 3 at least",
                obs.mass.len()
            ),
        ));
    }
    let mass = Gp::fit(&bx.domain, &obs.mass)
        .map_err(|e| Invalid::new("cases", format!("ṁ surrogate: {e}")))?;
    let field = if obs.field.len() >= 3 {
        Some(
            Gp::fit(&bx.domain, &obs.field)
                .map_err(|e| Invalid::new("cases", format!("field surrogate: {e}")))?,
        )
    } else {
        None
    };
    let tol = req.ranking.mass_flow_tolerance;
    let rel_sd = req
        .refine
        .as_ref()
        .and_then(|r| r.mass_flow_rel_sd)
        .unwrap_or(0.5 * tol);
    let lik = surrogate::Likelihood {
        mass_rel_sd: rel_sd,
        n_bins: obs.n_bins,
        birge: field
            .as_ref()
            .map_or(1.0, |f| surrogate::birge_ratio(f, &obs.field)),
    };
    let sampler = surrogate::SamplerOptions {
        seed: req.seed.unwrap_or(1),
        ..Default::default()
    };
    let post = surrogate::posterior(&bx.domain, &mass, field.as_ref(), &lik, &sampler);
    let cases: Vec<PosteriorCase> = inputs
        .iter()
        .filter(|i| i.state == CaseState::Done)
        .filter_map(|i| {
            let x = point_of(&bx, &i.params)?;
            let o = i.objectives.as_ref();
            Some(PosteriorCase {
                case_id: i.case_id.clone(),
                params: i.params.clone(),
                refined: i.round > 0,
                round: i.round,
                within_tolerance: o.map(|o| o.within_tolerance),
                chi2_per_dof: o.and_then(|o| o.chi2_per_dof),
                inside_95: post.inside_95(&bx.domain, &mass, field.as_ref(), &x),
            })
        })
        .collect();
    let mut ordered: Vec<&RankInput> = inputs
        .iter()
        .filter(|i| i.state == CaseState::Done && i.objectives.is_some())
        .collect();
    ordered.sort_by_key(|i| (i.round, i.ord));
    let mut convergence = Vec::new();
    let (mut best_f, mut best_m): (Option<f64>, f64) = (None, f64::INFINITY);
    for (k, i) in ordered.iter().enumerate() {
        if let Some(o) = &i.objectives {
            best_m = best_m.min(o.mass_flow_rel_err.abs());
            if o.within_tolerance {
                if let Some(c) = o.chi2_per_dof {
                    best_f = Some(best_f.map_or(c, |b: f64| b.min(c)));
                }
            }
        }
        convergence.push(ConvergencePoint {
            cases: k + 1,
            best_chi2_per_dof: best_f,
            best_mass_flow_rel_err: best_m,
        });
    }
    let ranking_opts: &RankingOptions = &req.ranking;
    Ok(PosteriorReport {
        parameters: bx.domain.names.clone(),
        held: bx.held.clone(),
        grid_cases_inside_95: cases.iter().filter(|c| !c.refined && c.inside_95).count(),
        refined_cases: cases.iter().filter(|c| c.refined).count(),
        cases,
        best: best_entry(req, preset, inputs, measured_mass_flow_g_s),
        surrogates: Surrogates {
            mass_flow: mass.hyper().clone(),
            field: field.as_ref().map(|f| f.hyper().clone()),
            observations: obs.mass.len(),
            field_observations: obs.field.len(),
        },
        convergence,
        maps: pair_maps(&bx.domain, &mass, field.as_ref(), &post.map, tol),
        method: format!(
            "uniform prior on the box; ṁ measured with relative SD {rel_sd} (plus the ṁ \
             surrogate's variance); field χ² = N·(χ²/dof) from the surrogate of ln χ²/dof, \
             N = {} bins, divided by the Birge ratio {:.3}; {} walkers × {} steps of the \
             affine-invariant ensemble sampler, {} burnt; ṁ tolerance {:.3}",
            lik.n_bins,
            lik.birge,
            sampler.walkers,
            sampler.steps,
            sampler.burn,
            ranking_opts.mass_flow_tolerance
        ),
        posterior: post,
    })
}
