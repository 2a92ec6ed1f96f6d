//! One hopper run: load or make the settled bed, open the orifice, warm up, then measure ṁ
//! and the binned field. The result is plain data in the paper's units.

use std::path::PathBuf;
use std::time::Instant;

use dem::System;
use serde::{Deserialize, Serialize};

use crate::bed::{make_bed, Bed};
use crate::case::{Case, Steps};
use crate::error::{Error, FailureKind, Result};
use crate::flow::FlowState;
use crate::geometry::Geometry;
use crate::measure::{
    profile_csv, steady_stats, CartesianMaps, CartesianSampler, Layer, MassFlowMeter, PolarSampler,
    ProfileBin, SteadyStats,
};
use crate::spec::{CaseSpec, SIMULATOR_VERSION};
pub use crate::system::{build_system, build_system_recycling, feed_mode, G};

/// Below this speed (m/s) a bead is part of the bed, not of the rain (which re-enters at the
/// exit jet's speed, over 0.5 m/s, and only gathers speed as it falls).
const SLOW_M_S: f64 = 0.3;
/// A run whose largest overlap exceeds this fraction of a diameter has blown up.
pub const MAX_OVERLAP_OVER_D: f64 = 0.25;
/// Polar bins of the field: dr = 0.2 cm with edges at 0.05 + k dr cm (bin centres at
/// 2.15, 2.35, … cm, the reference data's radii), dθ = 2°.
pub const POLAR_DR_M: f64 = 0.002;
pub const POLAR_R_OFFSET_M: f64 = 0.0005;
pub const POLAR_DTHETA_DEG: f64 = 2.0;
/// Cells of the Cartesian maps (figures 6–8): 0.2 cm.
const MAP_CELL_M: f64 = 0.002;
/// Batches of the measurement, for the standard errors of the binned field.
pub const FIELD_BATCHES: usize = 10;
/// A bin needs this many samples to be reported.
pub const MIN_BIN_SAMPLES: u64 = 20;
/// A bead "touches" a glass wall (and counts towards the area fraction there) within this
/// fraction of a mean diameter of contact.
const TOUCH_TOLERANCE_OVER_D: f64 = 0.05;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Filling,
    Warmup,
    Measuring,
}

#[derive(Clone, Copy, Debug, Serialize)]
pub struct Progress {
    pub phase: Phase,
    pub sim_time_s: f64,
    /// Of the whole run: 0 at the start, 1 when done (filling counts as its first 20 %).
    pub fraction: f64,
}

pub struct RunOptions<'a> {
    pub threads: usize,
    /// Where settled beds are kept and found (by bed key); none: settle in memory.
    pub bed_dir: Option<PathBuf>,
    pub progress: Option<&'a mut dyn FnMut(&Progress)>,
    /// Set from another thread to stop the run at its next check (about every 1 % of it);
    /// the run then ends with [`Error::Cancelled`].
    pub cancel: Option<&'a std::sync::atomic::AtomicBool>,
    /// Frames of every bead during the discharge (issue 20), handed over between steps.
    pub snapshots: Option<crate::snapshot::Snapshots<'a>>,
}

impl Default for RunOptions<'_> {
    fn default() -> Self {
        Self {
            threads: 1,
            bed_dir: None,
            progress: None,
            cancel: None,
            snapshots: None,
        }
    }
}

/// Where the recycled beads land (issue 14). They re-enter at the top of the column
/// (`height_cm`) as a rain over the hopper's cross-section ([`feed_mode`]), with the velocity
/// they left with, fall and land on the free surface. The check is about that landing: the
/// surface must stay below the re-insertion height, or the feed is put into the bed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reentry {
    /// The free surface where the rain lands: the top of the highest slow bead (under
    /// 30 cm/s; the rain falls at over 50 cm/s) inside the hopper at each sample of the
    /// measurement, highest and mean over the samples.
    pub free_surface_max_cm: f64,
    pub free_surface_mean_cm: f64,
    /// Where recycled beads re-enter (the top of the sidewalls).
    #[serde(default)]
    pub insertion_height_cm: f64,
    /// Re-insertion height less the free surface (its mean over the samples of its highest
    /// point): the rain's free fall.
    pub top_clearance_cm: f64,
    /// Beads recycled during the run; the random positions tried per bead beyond the first
    /// (a position overlapping a bead is rejected: how crowded the top is); the share that
    /// found no free position and were raised over the beads in the way (a crowd at the
    /// re-insertion height).
    #[serde(default)]
    pub recycled: u64,
    #[serde(default)]
    pub retries_per_bead: f64,
    #[serde(default)]
    pub raised_fraction: f64,
    /// The free surface reaches the re-insertion height (clearance under one diameter, or more
    /// than 1 % of the beads raised) or ṁ oscillates: the feed disturbs the flow.
    pub blocked: bool,
}

impl Reentry {
    /// Whether the feed disturbs the flow: the free surface within a diameter of the
    /// re-insertion height (`clearance_m`), more than 1 % of the recycled beads raised over a
    /// crowd at the top, or ṁ oscillating.
    pub fn blocks(
        clearance_m: f64,
        d_mean_m: f64,
        raised_fraction: f64,
        oscillating: bool,
    ) -> bool {
        clearance_m < d_mean_m || raised_fraction > 0.01 || oscillating
    }
}

/// Everything a run measured.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunResult {
    pub simulator_version: String,
    pub spec: CaseSpec,
    pub particles: usize,
    pub fixed_particles: usize,
    pub steps: u64,
    pub dt_s: f64,
    pub collision_time_s: f64,
    pub kn_n_m: f64,
    pub gamma_n_per_s: f64,
    pub settled_height_cm: f64,
    /// The settled bed the run started from (`bed-KEY.json` in the bed directory) and its
    /// solid fraction.
    #[serde(default)]
    pub bed_key: String,
    #[serde(default)]
    pub bed_solid_fraction: f64,
    pub mass_flow_g_s: f64,
    pub mass_flow_se_g_s: f64,
    pub mass_flow: SteadyStats,
    pub reentry: Reentry,
    pub max_overlap_over_d: f64,
    pub wall_time_s: f64,
    pub particle_steps_per_s: f64,
    pub stage_times: dem::StageTimes,
    pub neighbor_rebuilds: u64,
    /// r range (cm) the preset resolves faithfully; comparisons use only these bins.
    pub resolved_r_cm: (f64, f64),
    /// ṁ(t) from the opening of the orifice: (t_s, g/s).
    pub mass_flow_series: Vec<(f64, f64)>,
    /// The warm-up (s): the spec's, or the one a warm start's data decided.
    pub warmup_s: f64,
    /// How a warm-started case began; absent for a cold start.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_start: Option<WarmStartReport>,
    /// How long the case measured and the precision it reached (lever 2); absent in the
    /// results of versions before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measurement: Option<Measurement>,
    /// Glass-wall layers (the camera's view) and the bulk between them.
    pub profile: Vec<ProfileBin>,
    pub profile_bulk: Vec<ProfileBin>,
    pub maps: CartesianMaps,
}

impl RunResult {
    pub fn profile_csv(&self) -> String {
        profile_csv(&self.profile)
    }

    /// The wall-layer profile in memory, as reading its CSV back gives it
    /// ([`crate::measure::model_profile`]).
    pub fn model_profile(&self) -> std::result::Result<profile::Profile, profile::ProfileError> {
        crate::measure::model_profile(&self.profile, self.spec.theta_w_deg)
    }

    pub fn profile_bulk_csv(&self) -> String {
        profile_csv(&self.profile_bulk)
    }

    pub fn massflow_csv(&self) -> String {
        let mut s = String::from("t_s,mass_flow_g_s,window\n");
        for (t, m) in &self.mass_flow_series {
            let w = if *t >= self.warmup_s {
                "measure"
            } else {
                "warmup"
            };
            s.push_str(&format!("{t:.4},{m:.3},{w}\n"));
        }
        s
    }
}

/// Loads the bed for `case` from `bed_dir` or makes (and files) it; two workers that need the
/// same bed at once settle it once ([`crate::cache::get_or_make`]).
pub fn obtain_bed(case: &Case, opts: &mut RunOptions<'_>) -> Result<Bed> {
    let key = case.bed_key();
    let threads = opts.threads;
    let progress = &mut opts.progress;
    let mut make = || {
        let mut cb = |t: f64, _ratio: f64| {
            if let Some(f) = progress.as_mut() {
                f(&Progress {
                    phase: Phase::Filling,
                    sim_time_s: t,
                    fraction: 0.2 * (t / 0.5).min(0.99),
                });
            }
        };
        make_bed(case, threads, &mut cb)
    };
    let Some(dir) = &opts.bed_dir else {
        return make();
    };
    crate::cache::get_or_make(
        &dir.join(format!("bed-{key}.json")),
        |p| crate::cache::remake_unreadable(Bed::load(p), |b| b.key == key),
        make,
        |b, p| b.save(p),
    )
}

/// Runs one case to its result: the spec is validated here ([`Case::new`]), as it arrives
/// from a file, a request or a lease. The entry point of the worker and the CLI.
pub fn run_case(spec: &CaseSpec, opts: RunOptions<'_>) -> Result<RunResult> {
    run(&Case::new(spec.clone())?, opts)
}

/// How long a case measured and the standard errors it reached: of ṁ relative to ṁ, and of
/// the wall-layer field over the resolved range ([`crate::measure::field_rel_se`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    pub measured_s: f64,
    /// Complete batches of the field's standard errors (of 10).
    pub batches: usize,
    /// The targets of the spec were reached before `measure_s`.
    pub stopped_early: bool,
    pub mass_flow_rel_se: Option<f64>,
    pub field_rel_se: Option<f64>,
    pub targets: Option<crate::spec::MeasureTargets>,
}

/// How a warm-started case began (issue 18, lever 1): the flowing state it took over and how
/// its warm-up ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WarmStartReport {
    /// The flowing state ([`crate::flow::flow_key`], `flow-KEY.json` in the bed directory).
    pub flow_key: String,
    /// The source's friction, its discharge time and its ṁ over that discharge's second half.
    pub source_mu: (f64, f64, f64),
    pub source_discharge_s: f64,
    pub source_mass_flow_g_s: f64,
    /// The warm-up the data decided (s, between the spec's floor and `warmup_s`), and the
    /// steadiness test where it ended ([`crate::flow::steadiness`]); `steady: false` means the
    /// warm-up reached its cap without passing.
    pub warmup_s: f64,
    pub test: crate::flow::Steadiness,
    /// The simulated time the case spent before measuring, against the cold warm-up of the
    /// same spec (`warmup_s`): saved_s = warmup_s − warm-up decided.
    pub saved_s: f64,
}

/// Loads the flowing state of a warm-started `case` from `bed_dir` or makes (and files) it:
/// the source discharge ([`crate::flow::source_spec`]) run cold from the bed for its
/// `discharge_s`. Made once per grid, under the lock of its file.
pub fn obtain_flow(case: &Case, bed: &Bed, opts: &mut RunOptions<'_>) -> Result<FlowState> {
    let key = crate::flow::flow_key(case.spec())?;
    let source = Case::new(crate::flow::source_spec(case.spec())?)?;
    let threads = opts.threads;
    let cancel = opts.cancel;
    let make = || -> Result<FlowState> {
        let spec = source.spec();
        let mut sys = build_system(&source, bed.to_particles(spec.rho_kg_m3), threads, true)?;
        let steps = source.steps().warmup;
        let check_every = (steps / 100).max(1);
        let mut done = 0u64;
        while done < steps {
            let n = check_every.min(steps - done);
            sys.run(n);
            done += n;
            check_health(&sys, sys.time(), cancel)?;
        }
        // ṁ over the second half of the discharge, g/s.
        let bins = sys.flux_kg();
        let half = &bins[bins.len() / 2..];
        let mdot = if half.is_empty() {
            0.0
        } else {
            half.iter().sum::<f64>() / (half.len() as f64 * spec.massflow_bin_s) * 1e3
        };
        FlowState::capture(case, &sys, steps, mdot)
    };
    let Some(dir) = &opts.bed_dir else {
        return make();
    };
    crate::cache::get_or_make(
        &dir.join(format!("flow-{key}.json")),
        |p| crate::cache::remake_unreadable(FlowState::load(p), |f| f.key == key),
        make,
        |f, p| f.save(p),
    )
}

/// Runs a validated case to its result.
pub fn run(case: &Case, mut opts: RunOptions<'_>) -> Result<RunResult> {
    let (spec, d, g) = (case.spec(), case.derived(), case.geometry());
    let bed = obtain_bed(case, &mut opts)?;
    let flow = match &spec.warm_start {
        Some(_) => Some(obtain_flow(case, &bed, &mut opts)?),
        None => None,
    };
    let particles = match &flow {
        Some(f) => f.to_particles(spec.rho_kg_m3),
        None => bed.to_particles(spec.rho_kg_m3),
    };
    let mut sys = build_system(case, particles, opts.threads, true)?;
    let Steps {
        warmup: cap_steps,
        measure: meas_steps,
        sample_every,
    } = case.steps();
    let nbatch = FIELD_BATCHES;
    let d_mean = case.d_mean_m();
    let r_max = g.polar(g.half_width(g.height), g.height).0;
    let mut polar = PolarSampler::new(
        g,
        r_max,
        POLAR_DR_M,
        POLAR_R_OFFSET_M,
        POLAR_DTHETA_DEG.to_radians(),
        nbatch,
    );
    let mut cart = CartesianSampler::new(g, MAP_CELL_M);
    let (mut surf_max, mut surf_sum, mut surf_n) = (0.0f64, 0.0f64, 0u64);
    let started = Instant::now();
    // Progress and checks about every 1 % of the longest run the spec allows.
    let planned = cap_steps + meas_steps;
    let check_every = (planned / 100).max(1);
    let report = Reporter { planned };
    // The warm-up: the spec's, or (warm start) until ṁ(t) is steady.
    let mut step = 0u64;
    let mut warm_report = None;
    snapshot_at(&sys, case, 0, &mut opts)?;
    match (&spec.warm_start, &flow) {
        (Some(w), Some(f)) => {
            let (steps, r) = warm_up(&mut sys, case, w, f, &mut opts, &report)?;
            step = steps;
            warm_report = Some(r);
        }
        _ => {
            while step < cap_steps {
                let target = ((step / check_every + 1) * check_every).min(cap_steps);
                advance(&mut sys, case, step, target - step, &mut opts)?;
                step = target;
                check_health(&sys, sys.time(), opts.cancel)?;
                report.at(&mut opts, step, Phase::Warmup, sys.time());
            }
        }
    }
    let warm_steps = step;
    let warmup_s = warm_report.as_ref().map_or(spec.warmup_s, |w| w.warmup_s);
    // The measurement: blocks that end at each sample (and every ~1 % of the run for
    // progress and checks), so the DEM loops stay inside the thread pool.
    let total = warm_steps + meas_steps;
    let mut batches_done = 0usize;
    let mut stopped_early = false;
    while step < total {
        let next_sample = step + sample_every - (step - warm_steps) % sample_every;
        let next_check = (step / check_every + 1) * check_every;
        let target = next_sample.min(next_check).min(total);
        advance(&mut sys, case, step, target - step, &mut opts)?;
        step = target;
        let t = sys.time();
        if (step - warm_steps).is_multiple_of(sample_every) {
            let batch = (((step - warm_steps) as f64 / meas_steps as f64) * nbatch as f64) as usize;
            // A sample that opens a new batch: the batches before it are complete, and the
            // measurement may stop here (lever 2) before this sample is taken.
            if batch > batches_done && batch < nbatch {
                batches_done = batch;
                if let Some(m) = &spec.measure_targets {
                    let measured_s = batch as f64 * spec.measure_s / nbatch as f64;
                    if measured_s + 1e-9 >= m.min_measure_s {
                        let p = precision(&sys, spec, warmup_s, &polar);
                        if p.0.is_some_and(|v| v <= m.mass_flow_rel_se)
                            && p.1.is_some_and(|v| v <= m.field_rel_se)
                        {
                            stopped_early = true;
                            check_health(&sys, t, opts.cancel)?;
                            break;
                        }
                    }
                }
            }
            let surf = sample_frame(&sys, g, d_mean, batch, &mut polar, &mut cart);
            surf_max = surf_max.max(surf);
            surf_sum += surf;
            surf_n += 1;
        }
        check_health(&sys, t, opts.cancel)?;
        report.at(&mut opts, step, Phase::Measuring, t);
    }
    if let Some(every) = snapshot_every(case, &opts) {
        if !step.is_multiple_of(every) {
            snapshot_at(&sys, case, step, &mut opts)?;
        }
    }
    let mut meter = MassFlowMeter::new(spec.massflow_bin_s);
    for (k, m) in sys.flux_kg().iter().enumerate() {
        meter.add((k as f64 + 0.5) * spec.massflow_bin_s, *m);
    }
    let wall = started.elapsed().as_secs_f64();
    let t_end = sys.time();
    let batches = if stopped_early { batches_done } else { nbatch };
    let series = meter.series(t_end);
    let window: Vec<f64> = series
        .iter()
        .filter(|(t, _)| *t >= warmup_s)
        .map(|(_, m)| *m)
        .collect();
    let stats = steady_stats(&window, spec.massflow_bin_s);
    if window.iter().all(|m| *m <= 0.0) {
        return Err(Error::Failed {
            kind: FailureKind::NoFlow,
            detail: "nothing left through the orifice during the measurement (clogged)".into(),
        });
    }
    let mobile = bed.mobile;
    let surface_mean = if surf_n > 0 {
        surf_sum / surf_n as f64
    } else {
        0.0
    };
    let clearance = g.height - surface_mean;
    let recycled = sys.stats.recycled;
    let raised_fraction = sys.stats.reinsert_raised as f64 / recycled.max(1) as f64;
    let retries_per_bead = sys.stats.reinsert_retries as f64 / recycled.max(1) as f64;
    // The wall layer spans both glass walls (or, without them, the two layers one diameter
    // inside the periodic boundaries).
    let walls_in_layer = 2.0;
    let bulk_layers = ((g.b - 2.0 * d_mean) / d_mean).max(1.0);
    let min_samples = MIN_BIN_SAMPLES;
    let profile = polar.profile(Layer::Wall, min_samples, walls_in_layer);
    let measurement = Measurement {
        measured_s: batches as f64 * spec.measure_s / nbatch as f64,
        batches,
        stopped_early,
        mass_flow_rel_se: (stats.mean > 0.0 && stats.se.is_finite()).then(|| stats.se / stats.mean),
        field_rel_se: crate::measure::field_rel_se(&profile, spec.preset.resolved_r_cm()),
        targets: spec.measure_targets.clone(),
    };
    Ok(RunResult {
        simulator_version: SIMULATOR_VERSION.into(),
        spec: spec.clone(),
        particles: mobile,
        fixed_particles: bed.fixed,
        steps: sys.stats.steps,
        dt_s: d.dt,
        collision_time_s: d.tc,
        kn_n_m: d.kn,
        gamma_n_per_s: d.gamma_n,
        settled_height_cm: bed.settled_height_cm,
        bed_key: bed.key.clone(),
        bed_solid_fraction: bed.solid_fraction,
        mass_flow_g_s: stats.mean,
        mass_flow_se_g_s: stats.se,
        reentry: Reentry {
            free_surface_max_cm: surf_max * 100.0,
            free_surface_mean_cm: surface_mean * 100.0,
            insertion_height_cm: g.height * 100.0,
            top_clearance_cm: clearance * 100.0,
            recycled,
            retries_per_bead,
            raised_fraction,
            blocked: Reentry::blocks(clearance, d_mean, raised_fraction, stats.oscillating),
        },
        mass_flow: stats,
        max_overlap_over_d: sys.stats.max_overlap_over_d,
        wall_time_s: wall,
        particle_steps_per_s: mobile as f64 * sys.stats.steps as f64 / wall,
        stage_times: sys.stats.times,
        neighbor_rebuilds: sys.stats.rebuilds,
        resolved_r_cm: spec.preset.resolved_r_cm(),
        mass_flow_series: series,
        warmup_s,
        warm_start: warm_report,
        measurement: Some(measurement),
        profile,
        profile_bulk: polar.profile(Layer::Bulk, min_samples, bulk_layers),
        maps: cart.maps(walls_in_layer),
    })
}

/// Progress of a run as a fraction of the longest run its spec allows (`planned` steps; the
/// filling counts as the first 20 %).
struct Reporter {
    planned: u64,
}

impl Reporter {
    fn at(&self, opts: &mut RunOptions<'_>, step: u64, phase: Phase, t: f64) {
        if let Some(f) = opts.progress.as_mut() {
            f(&Progress {
                phase,
                sim_time_s: t,
                fraction: 0.2 + 0.8 * (step as f64 / self.planned as f64).min(1.0),
            });
        }
    }
}

/// The warm-up of a warm-started case (lever 1): whole mass-flow bins until ṁ(t) is steady by
/// [`crate::flow::steadiness`] over two windows of half the floor, tested at the end of each
/// bin from the floor (`min_warmup_s`) on, at most the spec's `warmup_s`. Returns the steps it
/// took and its report.
fn warm_up(
    sys: &mut System,
    case: &Case,
    w: &crate::spec::WarmStart,
    flow: &FlowState,
    opts: &mut RunOptions<'_>,
    report: &Reporter,
) -> Result<(u64, WarmStartReport)> {
    let (spec, d) = (case.spec(), case.derived());
    let per_bin = ((spec.massflow_bin_s / d.dt).round() as u64).max(1);
    // At least 2 bins (validated), so two windows of at least one bin fit in the floor.
    let floor_bins = ((w.min_warmup_s / spec.massflow_bin_s).round() as u64).max(2);
    let window = (floor_bins / 2) as usize;
    let cap_bins = case.steps().warmup.div_ceil(per_bin).max(floor_bins);
    let (mut step, mut bins) = (0u64, 0u64);
    let test = loop {
        advance(sys, case, step, per_bin, opts)?;
        step += per_bin;
        bins += 1;
        check_health(sys, sys.time(), opts.cancel)?;
        report.at(opts, step, Phase::Warmup, sys.time());
        if bins < floor_bins {
            continue;
        }
        let flux = sys.flux_kg();
        let complete = &flux[..(bins as usize).min(flux.len())];
        match crate::flow::steadiness(complete, window) {
            Some(t) if t.steady || bins >= cap_bins => break t,
            // Fewer complete bins than two windows (no flux yet in the last ones): not steady.
            None if bins >= cap_bins => break crate::flow::Steadiness::unknown(),
            _ => {}
        }
    };
    let warmup_s = bins as f64 * spec.massflow_bin_s;
    Ok((
        step,
        WarmStartReport {
            flow_key: flow.key.clone(),
            source_mu: (flow.mu_g, flow.mu_p, flow.mu_w),
            source_discharge_s: flow.discharge_s,
            source_mass_flow_g_s: flow.mass_flow_g_s,
            warmup_s,
            test,
            saved_s: spec.warmup_s - warmup_s,
        },
    ))
}

/// The snapshot interval in steps (at least one), when the run takes snapshots.
fn snapshot_every(case: &Case, opts: &RunOptions<'_>) -> Option<u64> {
    let dt = case.derived().dt;
    opts.snapshots
        .as_ref()
        .map(|s| ((s.every_s / dt).round() as u64).max(1))
}

/// Hands the frame of `sys` (at `step` steps since the discharge began) to the sink.
fn snapshot_at(sys: &System, case: &Case, step: u64, opts: &mut RunOptions<'_>) -> Result<()> {
    if let Some(s) = opts.snapshots.as_mut() {
        let frame = crate::snapshot::Frame::of(sys, case.geometry(), case.d_mean_m(), step);
        (s.sink)(&frame)
            .map_err(|e| Error::io(format!("writing the snapshot at step {step}"), e))?;
    }
    Ok(())
}

/// `sys.run(n)` from step `from`, stopping at each multiple of the snapshot interval to hand
/// a frame over. Splitting a `System::run` call changes no arithmetic (see its doc), so the
/// run's numbers are the same with snapshots as without.
fn advance(
    sys: &mut System,
    case: &Case,
    from: u64,
    n: u64,
    opts: &mut RunOptions<'_>,
) -> Result<()> {
    let Some(every) = snapshot_every(case, opts) else {
        sys.run(n);
        return Ok(());
    };
    let (mut at, end) = (from, from + n);
    while at < end {
        let to = ((at / every + 1) * every).min(end);
        sys.run(to - at);
        at = to;
        if at.is_multiple_of(every) {
            snapshot_at(sys, case, at, opts)?;
        }
    }
    Ok(())
}

/// The relative standard errors of ṁ (its bins since the warm-up, by batch means) and of the
/// wall-layer field over the preset's resolved range ([`crate::measure::field_rel_se`]), as
/// they stand now.
fn precision(
    sys: &System,
    spec: &CaseSpec,
    warmup_s: f64,
    polar: &PolarSampler,
) -> (Option<f64>, Option<f64>) {
    let bin = spec.massflow_bin_s;
    let first = (warmup_s / bin).round() as usize;
    let last = ((sys.time() / bin + 1e-6).floor() as usize).min(sys.flux_kg().len());
    let mdot = sys.flux_kg().get(first..last).unwrap_or(&[]);
    let stats = steady_stats(mdot, bin);
    let mass = (stats.mean > 0.0 && stats.se.is_finite()).then(|| stats.se / stats.mean);
    let field = crate::measure::field_rel_se(
        &polar.profile(Layer::Wall, MIN_BIN_SAMPLES, 2.0),
        spec.preset.resolved_r_cm(),
    );
    (mass, field)
}

/// One frame of the measurement: every mobile bead inside the hopper into the polar bins of
/// its layer — the layer one diameter thick at each glass wall (the paper's DEM sampling) or
/// the bulk — and, in the wall layer, into the Cartesian maps. Returns the height of the free
/// surface there (the top of the highest slow bead), where the rain lands.
fn sample_frame(
    sys: &System,
    g: &Geometry,
    d_mean: f64,
    batch: usize,
    polar: &mut PolarSampler,
    cart: &mut CartesianSampler,
) -> f64 {
    polar.begin_frame(batch);
    cart.begin_frame();
    let mut surf: f64 = 0.0;
    for i in 0..sys.p.len() {
        if sys.p.is_fixed(i) {
            continue;
        }
        let x = sys.p.pos[i];
        let v = sys.p.vel[i];
        if x.y > 0.0 && v.norm() < SLOW_M_S {
            surf = surf.max(x.y + sys.p.radius[i]);
        }
        if x.y <= 0.0 || x.y > g.height + d_mean {
            continue;
        }
        let (r, theta) = g.polar(x.x, x.y);
        if theta > g.theta_w {
            continue;
        }
        // Velocity components about the apex, folded onto the right half of the wedge.
        let xf = x.x.abs();
        let cxf = if x.x < 0.0 { -v.x } else { v.x };
        let yy = x.y - g.y_apex();
        let c_r = (cxf * xf + v.y * yy) / r;
        let c_t = (cxf * yy - v.y * xf) / r;
        let ri = sys.p.radius[i];
        // Area fraction in the wall layer from the beads touching the glass (its images).
        let wall_layer = x.z < d_mean || x.z > g.b - d_mean;
        let touching = x.z.min(g.b - x.z) < ri + TOUCH_TOLERANCE_OVER_D * d_mean;
        let disc = std::f64::consts::PI * ri * ri;
        let layer = if wall_layer { Layer::Wall } else { Layer::Bulk };
        let area = if wall_layer {
            if touching {
                disc
            } else {
                0.0
            }
        } else {
            disc
        };
        polar.add(layer, batch, r, theta, c_r, c_t, area);
        if wall_layer {
            cart.add(x.x, x.y, v.x, v.y, area);
        }
    }
    surf
}

/// Ends a run that was cancelled or went wrong physically (non-finite state, an overlap past
/// [`MAX_OVERLAP_OVER_D`]) at simulated time `t`.
fn check_health(
    sys: &System,
    t: f64,
    cancel: Option<&std::sync::atomic::AtomicBool>,
) -> Result<()> {
    if cancel.is_some_and(|c| c.load(std::sync::atomic::Ordering::Relaxed)) {
        return Err(Error::Cancelled { sim_time_s: t });
    }
    if sys.stats.non_finite {
        return Err(Error::Failed {
            kind: FailureKind::NonFinite,
            detail: format!("non-finite position at t = {t:.4} s"),
        });
    }
    if sys.stats.max_overlap_over_d > MAX_OVERLAP_OVER_D {
        return Err(Error::Failed {
            kind: FailureKind::BlownUpOverlap,
            detail: format!(
                "overlap reached {:.3} d at t = {t:.4} s (limit {MAX_OVERLAP_OVER_D})",
                sys.stats.max_overlap_over_d
            ),
        });
    }
    Ok(())
}
