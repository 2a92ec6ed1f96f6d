//! A request validated and expanded into its cases: the grid's Cartesian product, each case
//! spec with its deterministic id, the measured data checked against the job's hopper.

use hopper::{CaseSpec, Preset, SIMULATOR_VERSION};
use serde_json::{Map, Value};

use crate::{
    datasets, measured_profile, paper_grid, Invalid, JobRequest, Result, DEFAULT_DATASET,
    DEFAULT_MAX_ATTEMPTS, DEFAULT_PRESET,
};

/// One case of a job.
#[derive(Clone, Debug)]
pub struct CasePlan {
    pub id: String,
    pub spec: CaseSpec,
    /// The grid point.
    pub params: Map<String, Value>,
}

/// A validated job: the normalised request (defaults filled in) and its cases.
#[derive(Clone, Debug)]
pub struct JobPlan {
    pub request: JobRequest,
    pub preset: Preset,
    pub cases: Vec<CasePlan>,
    pub measured_csv: String,
    pub measured_mass_flow_g_s: f64,
    pub max_attempts: u32,
}

/// The deterministic id of a case: SHA-256 of the simulator version and the complete spec.
pub fn case_id(spec: &CaseSpec) -> String {
    let json = serde_json::to_string(spec).unwrap_or_default();
    hopper::hash_hex(&format!("{SIMULATOR_VERSION}\n{json}"))
}

fn positive(field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Invalid::new(
            field,
            format!("must be a positive number, got {v}"),
        ))
    }
}

fn hopper_invalid(prefix: &str, e: hopper::Error) -> Invalid {
    match e {
        hopper::Error::Invalid { field, reason } => {
            Invalid::new(format!("{prefix}{field}"), reason)
        }
        other => Invalid::new(prefix.trim_end_matches('.'), other.to_string()),
    }
}

/// Validates a request and expands its grid. `max_cases` caps the grid.
pub fn plan(req: &JobRequest, max_cases: usize) -> Result<JobPlan> {
    let mut req = req.clone();
    let preset_name = req
        .preset
        .clone()
        .unwrap_or_else(|| DEFAULT_PRESET.to_string());
    let preset = Preset::parse(&preset_name).map_err(|e| hopper_invalid("", e))?;
    req.preset = Some(preset_name);
    let seed = req.seed.unwrap_or(1);
    req.seed = Some(seed);
    let max_attempts = req.max_attempts.unwrap_or(DEFAULT_MAX_ATTEMPTS);
    if !(1..=20).contains(&max_attempts) {
        return Err(Invalid::new(
            "max_attempts",
            format!("must be in 1..=20, got {max_attempts}"),
        ));
    }
    req.max_attempts = Some(max_attempts);

    // Ranking options.
    let r = &req.ranking;
    if !(r.mass_flow_tolerance.is_finite()
        && r.mass_flow_tolerance > 0.0
        && r.mass_flow_tolerance < 1.0)
    {
        return Err(Invalid::new(
            "ranking.mass_flow_tolerance",
            format!("must be in (0, 1), got {}", r.mass_flow_tolerance),
        ));
    }
    positive("ranking.field_tolerance", r.field_tolerance)?;
    if let Some(v) = r.r_min_cm {
        positive("ranking.r_min_cm", v)?;
    }
    if let Some(v) = r.r_max_cm {
        positive("ranking.r_max_cm", v)?;
    }
    if let (Some(lo), Some(hi)) = (r.r_min_cm, r.r_max_cm) {
        if lo >= hi {
            return Err(Invalid::new(
                "ranking.r_max_cm",
                format!("must exceed r_min_cm ({lo}), got {hi}"),
            ));
        }
    }

    let (base, base_spec) = base_of(&req, preset, seed)?;

    // Grid.
    let grid = req.grid.clone().unwrap_or_else(paper_grid);
    if grid.is_empty() {
        return Err(Invalid::new("grid", "needs at least one axis"));
    }
    let mut n: usize = 1;
    for (k, vals) in &grid {
        if vals.is_empty() {
            return Err(Invalid::new(
                format!("grid.{k}"),
                "needs at least one value",
            ));
        }
        if k == "preset" {
            return Err(Invalid::new(format!("grid.{k}"), "cannot be a grid axis"));
        }
        n = n.saturating_mul(vals.len());
        if n > max_cases {
            return Err(Invalid::new(
                "grid",
                format!("expands to more than the limit of {max_cases} cases"),
            ));
        }
    }
    req.grid = Some(grid.clone());
    let warm = req.warm_start.unwrap_or(true)
        && !req.overrides.contains_key("warm_start")
        && !grid.contains_key("warm_start");
    req.warm_start = Some(warm);
    let adaptive = req.adaptive.unwrap_or(true)
        && !req.overrides.contains_key("measure_targets")
        && !grid.contains_key("measure_targets");
    req.adaptive = Some(adaptive);
    if let Some(r) = &req.refine {
        crate::validate_refine(r)?;
        if r.budget > 0 {
            crate::refine_box(&grid, preset, &base)?;
            if n + r.budget as usize > max_cases {
                return Err(Invalid::new(
                    "refine.budget",
                    format!(
                        "the grid's {n} cases and a budget of {} exceed the limit of {max_cases} \
                         cases",
                        r.budget
                    ),
                ));
            }
        }
    }
    let centre = grid_centre(&grid, &base_spec);

    let axes: Vec<(&String, &Vec<Value>)> = grid.iter().collect();
    let mut cases = Vec::with_capacity(n);
    let mut seen = std::collections::HashSet::new();
    for idx in 0..n {
        let mut rem = idx;
        let mut params = Map::new();
        // Last axis fastest (mu_g slowest, like the paper's tables).
        let mut picks = vec![0usize; axes.len()];
        for (a, (_, vals)) in axes.iter().enumerate().rev() {
            picks[a] = rem % vals.len();
            rem /= vals.len();
        }
        for (a, (k, vals)) in axes.iter().enumerate() {
            params.insert((*k).clone(), vals[picks[a]].clone());
        }
        let case = case_at(preset, &base, params, warm.then_some(centre), adaptive)?;
        if !seen.insert(case.id.clone()) {
            return Err(Invalid::new(
                "grid",
                format!(
                    "two grid points give the same case ({:?}); remove the duplicate value",
                    case.params
                ),
            ));
        }
        cases.push(case);
    }
    cold_where_a_source_serves_few(&mut cases);

    // Measured data.
    let m = req.measured.clone();
    let (csv, mdot) = match (&m.dataset, &m.profile_csv) {
        (Some(_), Some(_)) => {
            return Err(Invalid::new(
                "measured",
                "give either dataset or profile_csv, not both",
            ))
        }
        (None, Some(csv)) => {
            let mdot = m.mass_flow_g_s.ok_or_else(|| {
                Invalid::new(
                    "measured.mass_flow_g_s",
                    "required with an inline profile_csv",
                )
            })?;
            (csv.clone(), mdot)
        }
        (ds, None) => {
            let id = ds.clone().unwrap_or_else(|| DEFAULT_DATASET.to_string());
            let d = datasets().into_iter().find(|d| d.id == id).ok_or_else(|| {
                Invalid::new(
                    "measured.dataset",
                    format!("unknown dataset {id:?}; bundled: {DEFAULT_DATASET}"),
                )
            })?;
            req.measured.dataset = Some(id);
            (
                d.csv.to_string(),
                m.mass_flow_g_s.unwrap_or(d.mass_flow_g_s),
            )
        }
    };
    positive("measured.mass_flow_g_s", mdot)?;
    req.measured.mass_flow_g_s = Some(mdot);
    measured_profile(&csv, &base_spec)
        .map_err(|e| Invalid::new("measured.profile_csv", e.to_string()))?;

    Ok(JobPlan {
        request: req,
        preset,
        cases,
        measured_csv: csv,
        measured_mass_flow_g_s: mdot,
        max_attempts,
    })
}

/// The case at grid point `params` (any parameters, by their paper names) over the job's base
/// overrides: its spec, warm-started from `centre` when one is given and with the default
/// measurement targets when `adaptive`, and its id. The grid and refinement make their cases
/// here, so a refined case is an ordinary one.
pub(crate) fn case_at(
    preset: Preset,
    base: &Map<String, Value>,
    params: Map<String, Value>,
    centre: Option<(f64, f64, f64)>,
    adaptive: bool,
) -> Result<CasePlan> {
    let mut over = base.clone();
    for (k, v) in &params {
        over.insert(k.clone(), v.clone());
    }
    let spec = CaseSpec::from_overrides(preset, &over).map_err(|e| {
        let Invalid { field, reason } = hopper_invalid("", e);
        if params.contains_key(&field) {
            Invalid::new(
                format!("grid.{field}"),
                format!("{reason} (value {})", params[&field]),
            )
        } else {
            Invalid::new(format!("grid.{field}"), reason)
        }
    })?;
    let spec = if centre.is_some() || adaptive {
        with_start_and_targets(spec, centre, adaptive)?
    } else {
        spec
    };
    Ok(CasePlan {
        id: case_id(&spec),
        spec,
        params,
    })
}

/// The friction a grid's warm start discharges with (issue 18): on each friction axis of the
/// grid its middle value (of the sorted values; the lower of the two middle ones for an even
/// count), off the grid the base spec's. The one source of every case of the grid that
/// differs from another only in friction.
pub fn grid_centre(
    grid: &std::collections::BTreeMap<String, Vec<Value>>,
    base: &CaseSpec,
) -> (f64, f64, f64) {
    let mid = |key: &str, fallback: f64| -> f64 {
        let mut v: Vec<f64> = grid
            .get(key)
            .map(|vals| vals.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default();
        if v.is_empty() {
            return fallback;
        }
        v.sort_by(f64::total_cmp);
        v[(v.len() - 1) / 2]
    };
    (
        mid("mu_g", base.mu_g),
        mid("mu_p", base.mu_p),
        mid("mu_w", base.mu_w),
    )
}

/// Fewest cases a source discharge must serve for a warm start to pay: it costs its
/// `discharge_s` (the cold warm-up) once and saves `warmup_s − min_warmup_s` per case (0.35 s
/// of 0.5 s for `quick`), so one or two cases gain nothing or lose.
pub const MIN_CASES_PER_SOURCE: usize = 3;

/// Cases whose flowing state would serve fewer than [`MIN_CASES_PER_SOURCE`] cases of the
/// job (a grid over the seed, a one-case job) start cold instead; their specs say so, and
/// their ids are those of cold cases.
fn cold_where_a_source_serves_few(cases: &mut [CasePlan]) {
    let key = |c: &CasePlan| hopper::flow::flow_key(&c.spec).ok();
    let mut count = std::collections::HashMap::<String, usize>::new();
    for k in cases.iter().filter_map(key) {
        *count.entry(k).or_default() += 1;
    }
    for c in cases.iter_mut() {
        if key(c).is_some_and(|k| count[&k] < MIN_CASES_PER_SOURCE) {
            c.spec.warm_start = None;
            c.id = case_id(&c.spec);
        }
    }
}

/// `spec` warm-started from the grid's `centre` ([`hopper::WarmStart::from_centre`]) and
/// with the default measurement targets ([`hopper::MeasureTargets::default_for`]), validated
/// again (the warm-up's floor must fit the spec's warm-up and mass-flow bins); an error names
/// the job option to turn off.
fn with_start_and_targets(
    mut spec: CaseSpec,
    centre: Option<(f64, f64, f64)>,
    adaptive: bool,
) -> Result<CaseSpec> {
    if let Some(c) = centre {
        spec.warm_start = Some(hopper::WarmStart::from_centre(&spec, c));
    }
    if adaptive {
        spec.measure_targets = Some(hopper::MeasureTargets::default_for(&spec));
    }
    hopper::Case::new(spec)
        .map(hopper::Case::into_spec)
        .map_err(|e| {
            let Invalid { field, reason } = hopper_invalid("", e);
            let option = if field.starts_with("measure_targets") {
                "adaptive"
            } else {
                "warm_start"
            };
            Invalid::new(
                option,
                format!("{field}: {reason} (give \"{option}\": false to turn it off)"),
            )
        })
}

/// The spec every case of a request starts from (system, then overrides, then the seed),
/// before its grid point is applied. The measured field is read against this hopper — its θw
/// and orifice — for every case, so that a grid over `theta_w_deg` compares each case with
/// the same measured field that [`plan`] validated.
pub fn base_spec(req: &JobRequest) -> Result<CaseSpec> {
    let preset_name = req.preset.as_deref().unwrap_or(DEFAULT_PRESET);
    let preset = Preset::parse(preset_name).map_err(|e| hopper_invalid("", e))?;
    Ok(base_of(req, preset, req.seed.unwrap_or(1))?.1)
}

pub(crate) fn base_of(
    req: &JobRequest,
    preset: Preset,
    seed: u64,
) -> Result<(Map<String, Value>, CaseSpec)> {
    // Base overrides: system, then explicit overrides, then the seed.
    let mut base = match serde_json::to_value(&req.system) {
        Ok(Value::Object(m)) => m,
        _ => Map::new(),
    };
    for (k, v) in &req.overrides {
        if k == "preset" {
            return Err(Invalid::new(
                "overrides.preset",
                "give the preset at the top level",
            ));
        }
        base.insert(k.clone(), v.clone());
    }
    base.insert("seed".into(), Value::from(seed));
    let spec = CaseSpec::from_overrides(preset, &base).map_err(|e| {
        let Invalid { field, reason } = hopper_invalid("", e);
        let prefix = if req.system_has(&field) {
            "system."
        } else {
            "overrides."
        };
        Invalid::new(format!("{prefix}{field}"), reason)
    })?;
    Ok((base, spec))
}

impl JobRequest {
    fn system_has(&self, field: &str) -> bool {
        matches!(serde_json::to_value(&self.system), Ok(Value::Object(m)) if m.contains_key(field))
            && !self.overrides.contains_key(field)
    }
}
