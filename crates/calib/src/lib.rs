//! Calibration jobs: the job request and its validation, the grid expanded into case specs
//! with deterministic ids, each case's objectives against the measured data, and the paper's
//! ranking (ṁ within a tolerance first, then the velocity-field error).
//!
//! No IO, no async: the API and the CLI call this; the store keeps what it returns.

use std::collections::BTreeMap;

use hopper::{CaseSpec, Preset, SIMULATOR_VERSION};
use profile::compare::{compare, CompareOptions};
use profile::{FieldFit, Profile};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

/// The bundled dataset id, the default measured data.
pub const DEFAULT_DATASET: &str = "gs15-d25-smooth";
/// The preset a job runs at unless it says otherwise.
pub const DEFAULT_PRESET: &str = "quick";
/// Default cap on the cases of one job (the API may configure another).
pub const DEFAULT_MAX_CASES: usize = 1000;
pub const DEFAULT_MAX_ATTEMPTS: u32 = 3;

/// A bad request: the field (a dotted path into the job JSON) and why.
#[derive(Clone, Debug, PartialEq, Serialize, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct Invalid {
    pub field: String,
    pub reason: String,
}

impl Invalid {
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

pub type Result<T, E = Invalid> = std::result::Result<T, E>;

/// A bundled measured dataset.
pub struct Dataset {
    pub id: &'static str,
    pub csv: &'static str,
    pub mass_flow_g_s: f64,
    pub provenance: &'static str,
}

/// The datasets that ship inside the binary.
pub fn datasets() -> Vec<Dataset> {
    vec![Dataset {
        id: DEFAULT_DATASET,
        csv: profile::datasets::GS15_D25_SMOOTH,
        mass_flow_g_s: profile::datasets::GS15_D25_SMOOTH_MEASURED_MASS_FLOW_G_S,
        provenance: profile::datasets::GS15_D25_SMOOTH_PROVENANCE,
    }]
}

/// Integer fields of a request as JSON Schema reads them: `11.0` is the integer 11 (a
/// client that holds every number as a double, JavaScript's, sends it so, and
/// `openapi.yaml`'s `type: integer` admits it), `11.5` is not.
pub mod integer {
    use serde::{Deserialize, Deserializer};

    pub fn option<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
    where
        D: Deserializer<'de>,
        T: TryFrom<u64>,
    {
        use serde::de::Error;
        let Some(n) = Option::<serde_json::Number>::deserialize(d)? else {
            return Ok(None);
        };
        let whole = n.as_u64().or_else(|| {
            n.as_f64()
                .filter(|x| x.fract() == 0.0 && *x >= 0.0 && *x < 18_446_744_073_709_551_616.0)
                .map(|x| x as u64)
        });
        let v = whole
            .ok_or_else(|| D::Error::custom(format!("expected a whole number ≥ 0, got {n}")))?;
        T::try_from(v)
            .map(Some)
            .map_err(|_| D::Error::custom(format!("{n} is too large")))
    }

    #[cfg(test)]
    mod tests {
        #[derive(serde::Deserialize)]
        struct T {
            #[serde(default, deserialize_with = "super::option")]
            n: Option<u32>,
        }
        fn n(json: &str) -> Result<Option<u32>, String> {
            serde_json::from_str::<T>(json)
                .map(|t| t.n)
                .map_err(|e| e.to_string())
        }

        #[test]
        fn whole_doubles_are_integers_and_fractions_are_not() {
            assert_eq!(n(r#"{"n": 11}"#), Ok(Some(11)));
            assert_eq!(n(r#"{"n": 11.0}"#), Ok(Some(11)));
            assert_eq!(n(r#"{}"#), Ok(None));
            assert_eq!(n(r#"{"n": null}"#), Ok(None));
            assert!(n(r#"{"n": 11.5}"#)
                .expect_err("11.5")
                .contains("whole number"));
            assert!(n(r#"{"n": -1}"#).expect_err("-1").contains("whole number"));
            assert!(n(r#"{"n": 4294967296}"#)
                .expect_err("2^32")
                .contains("too large"));
            assert!(n(r#"{"n": "3"}"#).is_err());
        }
    }
}

/// Nested objects of a request as JSON Schema reads them: an object and nothing else. serde's
/// derived structs also take an array of their fields in order (`"placement": [null, null]`),
/// which `openapi.yaml` does not admit and no client means.
pub mod object {
    use std::marker::PhantomData;

    use serde::de::value::MapAccessDeserializer;
    use serde::de::{MapAccess, Visitor};
    use serde::{Deserialize, Deserializer};

    struct Map<T>(PhantomData<T>);

    impl<'de, T: Deserialize<'de>> Visitor<'de> for Map<T> {
        type Value = T;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a JSON object")
        }
        fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<T, A::Error> {
            T::deserialize(MapAccessDeserializer::new(map))
        }
    }

    struct OptionMap<T>(PhantomData<T>);

    impl<'de, T: Deserialize<'de>> Visitor<'de> for OptionMap<T> {
        type Value = Option<T>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a JSON object or null")
        }
        fn visit_none<E>(self) -> Result<Option<T>, E> {
            Ok(None)
        }
        fn visit_unit<E>(self) -> Result<Option<T>, E> {
            Ok(None)
        }
        fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Option<T>, D::Error> {
            required(d).map(Some)
        }
    }

    pub fn required<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<T, D::Error> {
        d.deserialize_map(Map(PhantomData))
    }

    pub fn option<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
        d: D,
    ) -> Result<Option<T>, D::Error> {
        d.deserialize_option(OptionMap(PhantomData))
    }

    #[cfg(test)]
    mod tests {
        #[derive(Debug, Default, serde::Deserialize, PartialEq)]
        struct Inner {
            #[serde(default)]
            a: Option<u32>,
        }
        #[derive(Debug, serde::Deserialize)]
        struct T {
            #[serde(default, deserialize_with = "super::option")]
            o: Option<Inner>,
            #[serde(default, deserialize_with = "super::required")]
            r: Inner,
        }

        #[test]
        fn objects_pass_and_arrays_do_not() {
            let t: T = serde_json::from_str(r#"{"o": {"a": 1}, "r": {}}"#).expect("objects");
            assert_eq!(t.o, Some(Inner { a: Some(1) }));
            let t: T = serde_json::from_str(r#"{"o": null}"#).expect("null");
            assert_eq!((t.o, t.r), (None, Inner::default()));
            // Derived, these would be read as {a: null}.
            let e = serde_json::from_str::<T>(r#"{"o": [null]}"#).expect_err("array o");
            assert!(e.to_string().contains("a JSON object"), "{e}");
            let e = serde_json::from_str::<T>(r#"{"r": [null]}"#).expect_err("array r");
            assert!(e.to_string().contains("a JSON object"), "{e}");
        }
    }
}

/// The system of a job: particles, hopper, walls. Every field is optional and overrides the
/// preset's value.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct System {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub d_mean_mm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub d_sd_mm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rho_kg_m3: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub theta_w_deg: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub b_cm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub d0_cm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub height_cm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub front_back_walls: Option<bool>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "integer::option"
    )]
    pub grit: Option<u32>,
}

/// The measured data: a bundled dataset or an inline profile CSV, and the measured ṁ.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Measured {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile_csv: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_flow_g_s: Option<f64>,
}

/// Which velocity-field error orders the cases after the ṁ tolerance.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// Weighted RMSE of v_r over the common bins.
    #[default]
    Rmse,
    /// χ² per degree of freedom over the common bins.
    Chi2,
    /// The combined score.
    Score,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RankingOptions {
    /// |ṁ − ṁ_measured| / ṁ_measured within which a case counts as matching (default 0.05).
    pub mass_flow_tolerance: f64,
    pub metric: Metric,
    /// Narrow the compared r range further (it is always cut to the preset's resolved range).
    pub r_min_cm: Option<f64>,
    pub r_max_cm: Option<f64>,
    /// Relative v_r RMSE that counts as one unit of the combined score (default 0.05).
    pub field_tolerance: f64,
}

impl Default for RankingOptions {
    fn default() -> Self {
        Self {
            mass_flow_tolerance: 0.05,
            metric: Metric::Rmse,
            r_min_cm: None,
            r_max_cm: None,
            field_tolerance: 0.05,
        }
    }
}

/// What a client posts to create a job. Everything is optional: the empty request is the
/// paper's 27-case grid at the default preset on the bundled data.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobRequest {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    #[serde(default, deserialize_with = "object::required")]
    pub system: System,
    /// Any case-spec parameter by its paper name (see `hopper simulate --set`).
    #[serde(default)]
    pub overrides: Map<String, Value>,
    /// Values per parameter; the cases are the Cartesian product. Any spec parameter may be an
    /// axis. Default: μg ∈ {0.10, 0.15, 0.20} × μp ∈ {0.4, 0.5, 0.6} × μw ∈ {0.4, 0.5, 0.6}.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid: Option<BTreeMap<String, Vec<Value>>>,
    #[serde(default, deserialize_with = "object::required")]
    pub measured: Measured,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "integer::option"
    )]
    pub seed: Option<u64>,
    #[serde(default, deserialize_with = "object::required")]
    pub ranking: RankingOptions,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "integer::option"
    )]
    pub max_attempts: Option<u32>,
}

/// The paper's 27-case grid.
pub fn paper_grid() -> BTreeMap<String, Vec<Value>> {
    let f = |v: &[f64]| v.iter().map(|x| Value::from(*x)).collect::<Vec<_>>();
    BTreeMap::from([
        ("mu_g".to_string(), f(&[0.10, 0.15, 0.20])),
        ("mu_p".to_string(), f(&[0.4, 0.5, 0.6])),
        ("mu_w".to_string(), f(&[0.4, 0.5, 0.6])),
    ])
}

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
        let id = case_id(&spec);
        if !seen.insert(id.clone()) {
            return Err(Invalid::new(
                "grid",
                format!(
                    "two grid points give the same case ({params:?}); remove the duplicate value"
                ),
            ));
        }
        cases.push(CasePlan { id, spec, params });
    }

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

/// The spec every case of a request starts from (system, then overrides, then the seed),
/// before its grid point is applied. The measured field is read against this hopper — its θw
/// and orifice — for every case, so that a grid over `theta_w_deg` compares each case with
/// the same measured field that [`plan`] validated.
pub fn base_spec(req: &JobRequest) -> Result<CaseSpec> {
    let preset_name = req.preset.as_deref().unwrap_or(DEFAULT_PRESET);
    let preset = Preset::parse(preset_name).map_err(|e| hopper_invalid("", e))?;
    Ok(base_of(req, preset, req.seed.unwrap_or(1))?.1)
}

fn base_of(req: &JobRequest, preset: Preset, seed: u64) -> Result<(Map<String, Value>, CaseSpec)> {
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

/// A case's objectives against one job's measured data, each kept on its own so that other
/// rankings need no rerun.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Objectives {
    pub mass_flow_g_s: f64,
    pub measured_mass_flow_g_s: f64,
    /// (ṁ − ṁ_measured) / ṁ_measured.
    pub mass_flow_rel_err: f64,
    pub within_tolerance: bool,
    /// The r range (cm) whose bins took part: the preset's resolved range, cut by the job's.
    pub r_range_cm: (f64, f64),
    /// Measured bins compared.
    pub n_bins: Option<usize>,
    /// Measured bins outside the compared r range.
    #[serde(default)]
    pub n_bins_outside_range: Option<usize>,
    /// Measured bins in range that the model's field does not reach.
    #[serde(default)]
    pub n_bins_outside_model: Option<usize>,
    /// Compared bins whose model value was interpolated (the rest coincide with or are
    /// merged from the model's bins).
    #[serde(default)]
    pub n_bins_interpolated: Option<usize>,
    pub vr_rmse_cm_s: Option<f64>,
    /// RMSE over the mean measured v_r of the compared bins.
    pub vr_rel_rmse: Option<f64>,
    pub chi2_per_dof: Option<f64>,
    /// |Δṁ/ṁ| / tolerance + relative RMSE / field tolerance.
    pub score: Option<f64>,
    /// Why the field was not compared (no common bins, …).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field_error: Option<String>,
    /// The run's ṁ(t) passed the steadiness tests (no trend, halves agree).
    #[serde(default)]
    pub steady: Option<bool>,
    /// The heap reached the top or ṁ oscillated: re-entering beads disturbed the flow.
    #[serde(default)]
    pub reentry_blocked: Option<bool>,
}

/// Reads a job's measured field, polar or Cartesian: a Cartesian PIV field is placed about
/// the apex of the job's hopper (its θw and orifice width D0).
pub fn measured_profile(csv: &str, spec: &CaseSpec) -> Result<Profile, profile::ProfileError> {
    Profile::read_csv(
        csv,
        profile::Wedge {
            theta_w_deg: spec.theta_w_deg,
            orifice_cm: Some(spec.d0_cm),
        },
    )
}

/// Reads a DEM run's profile CSV as a [`Profile`], keeping only the columns of the measured
/// format (r, θ, v_r, v_θ and their standard errors) and the sample counts (as `count`, which
/// weight the model's bins when they are merged at a measured grid's edges): the other extra
/// columns (solid fraction, fluctuations) take no part in the fit or the comparison.
pub fn model_profile(csv: &str, theta_w_deg: f64) -> Result<Profile, profile::ProfileError> {
    const KEEP: [&str; 7] = [
        "r_cm",
        "theta_deg",
        "vr_cm_s",
        "vr_se_cm_s",
        "vtheta_cm_s",
        "vtheta_se_cm_s",
        "samples",
    ];
    let mut lines = csv.lines();
    let header: Vec<&str> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(str::trim)
        .collect();
    let keep: Vec<usize> = (0..header.len())
        .filter(|i| KEEP.contains(&header[*i]))
        .collect();
    let mut out = String::with_capacity(csv.len());
    let pick = |fields: &[&str]| {
        keep.iter()
            .map(|i| fields.get(*i).copied().unwrap_or(""))
            .collect::<Vec<_>>()
            .join(",")
    };
    out.push_str(&pick(&header).replace("samples", "count"));
    out.push('\n');
    for l in lines.filter(|l| !l.trim().is_empty()) {
        let f: Vec<&str> = l.split(',').collect();
        out.push_str(&pick(&f));
        out.push('\n');
    }
    Profile::from_csv_str(&out, theta_w_deg)
}

/// A DEM run's profile evaluated on the measured bins ([`profile::regrid`]): as it is where the
/// grids coincide, re-binned or interpolated where they do not, so that one run serves every
/// measured grid. The profile holds the measured bins the model reaches.
pub fn model_profile_on(csv: &str, measured: &Profile) -> Result<Profile, String> {
    let model =
        model_profile(csv, measured.theta_w_deg).map_err(|e| format!("model profile: {e}"))?;
    match profile::regrid::model_on(&model, measured) {
        (Some(p), _) => Ok(p),
        (None, _) => Err("the model's field reaches none of the measured bins".into()),
    }
}

/// The fit of a DEM run's profile as the worker stores it: the two-stage fit of eqs 4.1–4.3
/// over the r range the preset resolves faithfully (beyond it the free surface and the landing
/// recycled beads bend v_r0 and F), as the ranking compares only there. The figures refit with
/// this, so the constants they draw are the stored ones. The error says which step failed.
pub fn fit_model(csv: &str, theta_w_deg: f64, preset: Preset) -> Result<FieldFit, String> {
    let (r_lo, r_hi) = preset.resolved_r_cm();
    let p = model_profile(csv, theta_w_deg).map_err(|e| format!("profile: {e}"))?;
    let p = p
        .restrict_r(Some(r_lo), Some(r_hi))
        .ok_or_else(|| format!("profile: no bins in r ∈ [{r_lo}, {r_hi}] cm"))?;
    profile::fit::fit_two_stage(&p, &profile::FitOptions::default())
        .map_err(|e| format!("fit: {e}"))
}

/// The r range that takes part in a comparison.
pub fn r_range(preset: Preset, opts: &RankingOptions) -> (f64, f64) {
    let (lo, hi) = preset.resolved_r_cm();
    (
        opts.r_min_cm.map_or(lo, |v| v.max(lo)),
        opts.r_max_cm.map_or(hi, |v| v.min(hi)),
    )
}

/// Compares one case's result with the measured data.
pub fn evaluate(
    measured: &Profile,
    measured_mass_flow_g_s: f64,
    model_profile_csv: &str,
    mass_flow_g_s: f64,
    preset: Preset,
    opts: &RankingOptions,
) -> Objectives {
    let rel = (mass_flow_g_s - measured_mass_flow_g_s) / measured_mass_flow_g_s;
    let range = r_range(preset, opts);
    let mut o = Objectives {
        mass_flow_g_s,
        measured_mass_flow_g_s,
        mass_flow_rel_err: rel,
        within_tolerance: rel.abs() <= opts.mass_flow_tolerance,
        r_range_cm: range,
        ..Default::default()
    };
    let model = match model_profile(model_profile_csv, measured.theta_w_deg) {
        Ok(p) => p,
        Err(e) => {
            o.field_error = Some(format!("model profile: {e}"));
            return o;
        }
    };
    let copts = CompareOptions {
        r_min_cm: Some(range.0),
        r_max_cm: Some(range.1),
        skip_fits: true,
        ..Default::default()
    };
    match compare(measured, &model, &copts) {
        Ok(c) => {
            let mean_vr: f64 = c.bins.iter().map(|b| b.vr_measured_cm_s.abs()).sum::<f64>()
                / c.bins.len().max(1) as f64;
            let rel_rmse = (mean_vr > 0.0).then(|| c.vr_rmse_cm_s / mean_vr);
            o.n_bins = Some(c.n_bins);
            o.n_bins_outside_range = Some(c.overlap.outside_range);
            o.n_bins_outside_model = Some(c.overlap.outside_model);
            o.n_bins_interpolated = Some(c.overlap.interpolated);
            o.vr_rmse_cm_s = Some(c.vr_rmse_cm_s);
            o.vr_rel_rmse = rel_rmse;
            o.chi2_per_dof = c.chi2_per_dof;
            o.score =
                rel_rmse.map(|f| rel.abs() / opts.mass_flow_tolerance + f / opts.field_tolerance);
        }
        Err(e) => {
            if let profile::compare::CompareError::TooFewBins {
                used,
                outside_range,
                outside_model,
                ..
            } = &e
            {
                o.n_bins = Some(*used);
                o.n_bins_outside_range = Some(*outside_range);
                o.n_bins_outside_model = Some(*outside_model);
            }
            o.field_error = Some(e.to_string());
        }
    }
    o
}

/// One case as the ranking sees it.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct RankInput {
    pub case_id: String,
    pub ord: i64,
    pub params: Map<String, Value>,
    pub state: String,
    pub mu_g: f64,
    pub mu_p: f64,
    pub mu_w: f64,
    pub mass_flow_g_s: Option<f64>,
    pub a0: Option<f64>,
    pub a1: Option<f64>,
    pub b0: Option<f64>,
    pub b1: Option<f64>,
    pub fit_error: Option<String>,
    pub objectives: Option<Objectives>,
    pub error_kind: Option<String>,
    pub error: Option<String>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RankEntry {
    /// 1 = best; absent for cases without a result.
    pub rank: Option<usize>,
    pub case_id: String,
    pub state: String,
    pub mu_g: f64,
    pub mu_p: f64,
    pub mu_w: f64,
    pub params: Map<String, Value>,
    pub mass_flow_g_s: Option<f64>,
    pub mass_flow_rel_err: Option<f64>,
    pub within_tolerance: Option<bool>,
    pub a0: Option<f64>,
    pub a1: Option<f64>,
    pub b0: Option<f64>,
    pub b1: Option<f64>,
    pub vr_rmse_cm_s: Option<f64>,
    pub vr_rel_rmse: Option<f64>,
    pub chi2_per_dof: Option<f64>,
    /// Measured bins compared, and why the others were not (see [`Objectives`]).
    pub n_bins: Option<usize>,
    pub n_bins_outside_range: Option<usize>,
    pub n_bins_outside_model: Option<usize>,
    pub n_bins_interpolated: Option<usize>,
    pub score: Option<f64>,
    /// Flow diagnostics of the run (see [`Objectives`]): a flagged case is ranked as usual.
    pub steady: Option<bool>,
    pub reentry_blocked: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fit_error: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field_error: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error_kind: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Ranking {
    /// All cases have finished; otherwise the ranking is partial.
    pub complete: bool,
    pub procedure: String,
    pub metric: Metric,
    pub mass_flow_tolerance: f64,
    pub measured_mass_flow_g_s: f64,
    /// The r range (cm) whose bins were compared.
    pub r_range_cm: (f64, f64),
    pub entries: Vec<RankEntry>,
}

fn metric_value(o: &Objectives, m: Metric) -> Option<f64> {
    match m {
        Metric::Rmse => o.vr_rmse_cm_s,
        Metric::Chi2 => o.chi2_per_dof.or(o.vr_rmse_cm_s),
        Metric::Score => o.score,
    }
}

/// The paper's procedure: cases whose ṁ is within the tolerance first, then by the
/// velocity-field error (the metric), ties by the combined score; cases without a result last.
pub fn rank(
    inputs: Vec<RankInput>,
    preset: Preset,
    measured_mass_flow_g_s: f64,
    opts: &RankingOptions,
    complete: bool,
) -> Ranking {
    let key = |i: &RankInput| {
        let o = i.objectives.as_ref();
        let has = o.is_some() && i.state == "done";
        let within = o.is_some_and(|o| o.within_tolerance);
        let m = o
            .and_then(|o| metric_value(o, opts.metric))
            .unwrap_or(f64::INFINITY);
        let s = o.and_then(|o| o.score).unwrap_or(f64::INFINITY);
        let dm = o.map_or(f64::INFINITY, |o| o.mass_flow_rel_err.abs());
        (!has, !within, m, s, dm, i.ord)
    };
    let mut inputs = inputs;
    inputs.sort_by(|a, b| {
        let (ka, kb) = (key(a), key(b));
        ka.0.cmp(&kb.0)
            .then(ka.1.cmp(&kb.1))
            .then(ka.2.total_cmp(&kb.2))
            .then(ka.3.total_cmp(&kb.3))
            .then(ka.4.total_cmp(&kb.4))
            .then(ka.5.cmp(&kb.5))
    });
    let mut next = 1;
    let entries = inputs
        .into_iter()
        .map(|i| {
            let o = i.objectives.clone();
            let rank = (i.state == "done" && o.is_some()).then(|| {
                next += 1;
                next - 1
            });
            RankEntry {
                rank,
                case_id: i.case_id,
                state: i.state,
                mu_g: i.mu_g,
                mu_p: i.mu_p,
                mu_w: i.mu_w,
                params: i.params,
                mass_flow_g_s: i.mass_flow_g_s,
                mass_flow_rel_err: o.as_ref().map(|o| o.mass_flow_rel_err),
                within_tolerance: o.as_ref().map(|o| o.within_tolerance),
                a0: i.a0,
                a1: i.a1,
                b0: i.b0,
                b1: i.b1,
                vr_rmse_cm_s: o.as_ref().and_then(|o| o.vr_rmse_cm_s),
                vr_rel_rmse: o.as_ref().and_then(|o| o.vr_rel_rmse),
                chi2_per_dof: o.as_ref().and_then(|o| o.chi2_per_dof),
                n_bins: o.as_ref().and_then(|o| o.n_bins),
                n_bins_outside_range: o.as_ref().and_then(|o| o.n_bins_outside_range),
                n_bins_outside_model: o.as_ref().and_then(|o| o.n_bins_outside_model),
                n_bins_interpolated: o.as_ref().and_then(|o| o.n_bins_interpolated),
                score: o.as_ref().and_then(|o| o.score),
                steady: o.as_ref().and_then(|o| o.steady),
                reentry_blocked: o.as_ref().and_then(|o| o.reentry_blocked),
                fit_error: i.fit_error,
                field_error: o.and_then(|o| o.field_error),
                error_kind: i.error_kind,
                error: i.error,
            }
        })
        .collect();
    Ranking {
        complete,
        procedure: format!(
            "cases with |ṁ − ṁ_measured| ≤ {:.1} % first, then by {:?} of v_r over the measured bins in the preset's resolved r range, ties by the combined score",
            100.0 * opts.mass_flow_tolerance,
            opts.metric
        )
        .to_lowercase(),
        metric: opts.metric,
        mass_flow_tolerance: opts.mass_flow_tolerance,
        measured_mass_flow_g_s,
        r_range_cm: r_range(preset, opts),
        entries,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req(v: Value) -> JobRequest {
        serde_json::from_value(v).expect("request")
    }

    #[test]
    fn default_job_is_the_papers_27_cases() {
        let p = plan(&JobRequest::default(), 1000).expect("plan");
        assert_eq!(p.cases.len(), 27);
        assert_eq!(p.measured_mass_flow_g_s, 229.0);
        assert_eq!(p.preset, Preset::Quick);
        assert_eq!(p.cases[0].params["mu_g"], 0.10);
        assert_eq!(p.cases[26].params["mu_w"], 0.6);
        let ids: std::collections::HashSet<_> = p.cases.iter().map(|c| c.id.clone()).collect();
        assert_eq!(ids.len(), 27);
    }

    #[test]
    fn smallest_job_and_ids_are_deterministic() {
        let r = req(serde_json::json!({"preset": "smoke",
            "grid": {"mu_g": [0.10, 0.20], "mu_p": [0.4], "mu_w": [0.4]},
            "measured": {"dataset": "gs15-d25-smooth", "mass_flow_g_s": 229}}));
        let a = plan(&r, 1000).expect("plan");
        let b = plan(&r, 1000).expect("plan");
        assert_eq!(a.cases.len(), 2);
        assert_eq!(a.cases[0].id, b.cases[0].id);
        assert_ne!(a.cases[0].id, a.cases[1].id);
        assert_eq!(a.cases[1].spec.mu_g, 0.20);
    }

    #[test]
    fn bad_inputs_name_the_field() {
        let cases = [
            (serde_json::json!({"grid": {"mu_g": [-1.0]}}), "grid.mu_g"),
            (serde_json::json!({"grid": {"nope": [1]}}), "grid.nope"),
            (serde_json::json!({"grid": {"mu_g": []}}), "grid.mu_g"),
            (serde_json::json!({"preset": "huge"}), "preset"),
            (serde_json::json!({"overrides": {"e": 2.0}}), "overrides.e"),
            (
                serde_json::json!({"system": {"d0_cm": -1.0}}),
                "system.d0_cm",
            ),
            (
                serde_json::json!({"measured": {"profile_csv": "a,b\n1,2\n", "mass_flow_g_s": 1}}),
                "measured.profile_csv",
            ),
            (
                serde_json::json!({"measured": {"profile_csv": "r_cm,theta_deg,vr_cm_s\n"}}),
                "measured.mass_flow_g_s",
            ),
            (
                serde_json::json!({"measured": {"dataset": "x"}}),
                "measured.dataset",
            ),
            (
                serde_json::json!({"measured": {"mass_flow_g_s": -3}}),
                "measured.mass_flow_g_s",
            ),
            (
                serde_json::json!({"ranking": {"mass_flow_tolerance": 2}}),
                "ranking.mass_flow_tolerance",
            ),
            (
                serde_json::json!({"grid": {"mu_g": [0.1, 0.2, 0.3], "mu_p": [0.1, 0.2, 0.3], "mu_w": [0.1, 0.2, 0.3, 0.4]}}),
                "grid",
            ),
        ];
        for (v, field) in cases {
            let e = plan(&req(v.clone()), 30).expect_err(&v.to_string());
            assert_eq!(e.field, field, "{v}: {e}");
        }
    }

    #[test]
    fn ranking_puts_mass_flow_matches_first() {
        let mk = |id: &str, mdot: f64, rmse: f64| RankInput {
            case_id: id.into(),
            state: "done".into(),
            mass_flow_g_s: Some(mdot),
            objectives: Some(Objectives {
                mass_flow_rel_err: (mdot - 229.0) / 229.0,
                within_tolerance: ((mdot - 229.0) / 229.0).abs() <= 0.05,
                vr_rmse_cm_s: Some(rmse),
                score: Some(rmse),
                ..Default::default()
            }),
            ..Default::default()
        };
        let failed = RankInput {
            case_id: "f".into(),
            state: "failed".into(),
            ..Default::default()
        };
        let r = rank(
            vec![
                mk("far", 300.0, 0.1),
                failed,
                mk("near-bad", 230.0, 3.0),
                mk("near-good", 225.0, 1.0),
            ],
            Preset::Smoke,
            229.0,
            &RankingOptions::default(),
            true,
        );
        let order: Vec<_> = r
            .entries
            .iter()
            .map(|e| (e.case_id.as_str(), e.rank))
            .collect();
        assert_eq!(
            order,
            vec![
                ("near-good", Some(1)),
                ("near-bad", Some(2)),
                ("far", Some(3)),
                ("f", None)
            ]
        );
        assert_eq!(r.r_range_cm, Preset::Smoke.resolved_r_cm());
    }

    #[test]
    fn evaluate_measured_against_itself() {
        let m = profile::datasets::gs15_d25_smooth().expect("dataset");
        let o = evaluate(
            &m,
            229.0,
            profile::datasets::GS15_D25_SMOOTH,
            229.0,
            Preset::Quick,
            &RankingOptions::default(),
        );
        assert!(o.within_tolerance);
        assert!(o.vr_rmse_cm_s.expect("rmse") < 1e-9, "{o:?}");
        assert!(o.n_bins.expect("bins") > 0);
    }
}

/// What workers and the API say to each other (`/v1/worker/...`).
pub mod wire {
    use serde::{Deserialize, Serialize};
    use serde_json::Value;

    /// Where a worker runs: its host and, under Slurm, its job and array index. Sent with
    /// every lease, heartbeat and result so the views can say where each attempt ran.
    #[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct Placement {
        #[serde(default)]
        pub host: Option<String>,
        /// `SLURM_ARRAY_JOB_ID` for an array task (what `sbatch` printed), else `SLURM_JOB_ID`.
        #[serde(default)]
        pub slurm_job_id: Option<String>,
        /// `SLURM_ARRAY_TASK_ID`.
        #[serde(default, deserialize_with = "crate::integer::option")]
        pub slurm_array_task_id: Option<i64>,
    }

    #[derive(Clone, Debug, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct LeaseRequest {
        /// A name for the worker (host:pid), shown on the case while it runs.
        pub worker: String,
        /// Lease only this job's cases (the Slurm launcher's workers serve one job each).
        #[serde(default)]
        pub job_id: Option<String>,
        /// Seconds of walltime the worker has left for a case: a case of a job whose finished
        /// cases took longer is not leased (it would be killed mid-run and burn an attempt).
        #[serde(default)]
        pub time_left_s: Option<f64>,
        #[serde(default, deserialize_with = "crate::object::option")]
        pub placement: Option<Placement>,
        /// The worker's `hopper::SIMULATOR_VERSION`: an API of another version refuses it.
        #[serde(default)]
        pub simulator_version: Option<String>,
    }

    /// A worker hands its live lease back unfinished (`POST /v1/worker/cases/{id}/release`).
    #[derive(Clone, Debug, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct ReleaseRequest {
        pub lease_token: String,
    }

    /// Set on a `204` lease answer when queued cases exist but none fits the worker's
    /// `time_left_s`: the longest finished case of the job, in seconds.
    pub const EXPECTED_CASE_SECS_HEADER: &str = "hopper-expected-case-secs";

    /// Set on a `204` lease answer to a worker bound to a job (`job_id`) that has nothing
    /// queued or running any more (done, cancelled or deleted): the worker exits now rather
    /// than wait out its idle time on a batch allocation.
    pub const JOB_FINISHED_HEADER: &str = "hopper-job-finished";

    /// Seconds in a Slurm duration: `--time` values (`MM`, `MM:SS`, `HH:MM:SS`, `D-HH`,
    /// `D-HH:MM`, `D-HH:MM:SS`) and squeue's time left (`%L`). `None` for `UNLIMITED`,
    /// `INFINITE`, `NOT_SET`, `INVALID` or text that is not a duration.
    pub fn slurm_duration_secs(text: &str) -> Option<f64> {
        let text = text.trim();
        let num = |s: &str| -> Option<f64> {
            (!s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()))
                .then(|| s.parse::<f64>().ok())
                .flatten()
        };
        let (days, rest) = match text.split_once('-') {
            Some((d, r)) => (Some(num(d)?), r),
            None => (None, text),
        };
        let parts: Vec<f64> = rest.split(':').map(num).collect::<Option<_>>()?;
        let secs = match (days, parts.as_slice()) {
            (None, [m]) => m * 60.0,
            (None, [m, s]) => m * 60.0 + s,
            (None, [h, m, s]) => h * 3600.0 + m * 60.0 + s,
            (Some(d), [h]) => d * 86400.0 + h * 3600.0,
            (Some(d), [h, m]) => d * 86400.0 + h * 3600.0 + m * 60.0,
            (Some(d), [h, m, s]) => d * 86400.0 + h * 3600.0 + m * 60.0 + s,
            _ => return None,
        };
        Some(secs)
    }

    #[derive(Clone, Debug, Serialize, Deserialize)]
    pub struct LeaseResponse {
        pub case_id: String,
        pub lease_token: String,
        /// The complete case spec (`hopper::CaseSpec`).
        pub spec: Value,
        pub attempt: i64,
        /// The lease lasts this long unless renewed; heartbeat every `heartbeat_secs`.
        pub lease_secs: f64,
        pub heartbeat_secs: f64,
    }

    #[derive(Clone, Debug, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct HeartbeatRequest {
        pub lease_token: String,
        #[serde(default)]
        pub progress: Option<f64>,
        #[serde(default)]
        pub phase: Option<String>,
        #[serde(default, deserialize_with = "crate::object::option")]
        pub placement: Option<Placement>,
    }

    #[derive(Clone, Debug, Serialize, Deserialize)]
    pub struct HeartbeatResponse {
        /// `renewed`, `lost` (the lease is gone) or `cancelled` (no live job wants the case).
        pub status: String,
    }

    #[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
    pub struct Fit {
        pub a0: f64,
        pub a1: f64,
        pub b0: f64,
        pub b1: f64,
    }

    #[derive(Clone, Debug, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct ResultRequest {
        pub lease_token: String,
        /// `done` or `failed`.
        pub outcome: String,
        /// The run's `hopper::RunResult` (done).
        #[serde(default)]
        pub result: Option<Value>,
        #[serde(default)]
        pub profile_csv: Option<String>,
        #[serde(default, deserialize_with = "crate::object::option")]
        pub fit: Option<Fit>,
        #[serde(default)]
        pub fit_error: Option<String>,
        /// Failed: a stable key (`non_finite`, `blown_up_overlap`, `no_flow`, `io`, …).
        #[serde(default)]
        pub error_kind: Option<String>,
        #[serde(default)]
        pub error: Option<String>,
        /// Failed: retrying would fail the same way.
        #[serde(default)]
        pub permanent: bool,
        #[serde(default, deserialize_with = "crate::object::option")]
        pub placement: Option<Placement>,
    }

    #[derive(Clone, Debug, Serialize, Deserialize)]
    pub struct ResultResponse {
        /// `accepted`, `requeued` or `duplicate`.
        pub status: String,
    }

    #[cfg(test)]
    mod tests {
        use super::slurm_duration_secs as d;

        #[test]
        fn slurm_durations() {
            assert_eq!(d("30"), Some(1800.0));
            assert_eq!(d("1:59"), Some(119.0));
            assert_eq!(d("01:00:00"), Some(3600.0));
            assert_eq!(d("2-12"), Some(2.0 * 86400.0 + 12.0 * 3600.0));
            assert_eq!(d("1-00:30"), Some(86400.0 + 1800.0));
            assert_eq!(d("1-02:03:04"), Some(86400.0 + 7384.0));
            for bad in [
                "UNLIMITED",
                "INVALID",
                "NOT_SET",
                "",
                "1:2:3:4",
                "-5",
                "1-",
                "a:00",
            ] {
                assert_eq!(d(bad), None, "{bad}");
            }
        }
    }
}
