//! The benchmark case of the DEM issue: the `quick` hopper in steady discharge (after at
//! least 0.5 s of flow) with μg = 0.15, μp = 0.4, μw = 0.4, a fixed number of steps timed
//! per thread count, with the time per stage. The counts are timed one after another, or
//! taking turns a few hundred steps at a time ([`Timing::Interleaved`]) so that on a shared,
//! noisy host every count samples the same seconds of it: the fair way to time what a second
//! thread buys.

use std::time::Instant;

use serde::Serialize;

use crate::case::Case;
use crate::error::{Error, Result};
use crate::run::{build_system, obtain_bed, RunOptions};
use crate::spec::CaseSpec;

#[derive(Clone, Debug, Serialize)]
pub struct BenchLine {
    pub preset: String,
    pub particles: usize,
    pub steps: u64,
    pub threads: usize,
    pub particle_steps_per_s: f64,
    pub wall_s: f64,
    /// Seconds per stage over the timed steps.
    pub neighbor_s: f64,
    pub pair_force_s: f64,
    pub gather_wall_s: f64,
    pub integrate_s: f64,
    pub rebuilds: u64,
    pub pairs_listed: usize,
    pub contacts: usize,
    /// Heap bytes of DEM state (particles, lists, histories) per mobile particle.
    pub state_bytes_per_particle: f64,
    /// Peak resident memory of the process so far (MB), from /proc/self/status VmHWM.
    pub peak_rss_mb: Option<f64>,
    pub flow_time_before_timing_s: f64,
    /// How the pair kernel listed the pairs: `avx512`, `portable` (the same forces) or
    /// `scalar` (rolling resistance or adhesion on).
    pub listing: String,
    /// Key of the settled bed the case started from (file `bed-KEY.json` in the bed
    /// directory), so that a peer code can be run from the very same bed.
    pub bed_key: String,
    /// With [`Timing::Interleaved`]: the steps of each turn.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub interleave_steps: Option<u64>,
    /// With [`Timing::Interleaved`] and one thread among the counts: this count's
    /// particle-steps/s over one thread's, both timed over the same stretch of the host.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speedup_vs_1_thread: Option<f64>,
}

/// How the thread counts share the host's time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Timing {
    /// Each count's steps in one stretch, after 200 untimed steps on its pool.
    InTurn,
    /// The counts take turns of this many steps (after 20 untimed steps on the count's pool
    /// at each turn) until each has been timed over all its steps.
    Interleaved(u64),
}

/// Steps run untimed on a new pool before its timing starts (its threads woken, the caches
/// filled with the state).
const WARM_STEPS_IN_TURN: u64 = 200;
const WARM_STEPS_PER_TURN: u64 = 20;

/// What the timed steps of one thread count add up to.
#[derive(Clone, Copy, Default)]
struct Tally {
    wall_s: f64,
    steps: u64,
    times: dem::StageTimes,
    rebuilds: u64,
    /// Simulated time when its first timed step began.
    started_at_s: Option<f64>,
}

impl Tally {
    fn add(&mut self, wall_s: f64, before: &dem::StepStats, after: &dem::StepStats, t0: f64) {
        self.wall_s += wall_s;
        self.steps += after.steps - before.steps;
        self.rebuilds += after.rebuilds - before.rebuilds;
        let (a, b) = (&after.times, &before.times);
        self.times.neighbor_s += a.neighbor_s - b.neighbor_s;
        self.times.pair_force_s += a.pair_force_s - b.pair_force_s;
        self.times.gather_wall_s += a.gather_wall_s - b.gather_wall_s;
        self.times.integrate_s += a.integrate_s - b.integrate_s;
        self.started_at_s.get_or_insert(t0);
    }
}

pub fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Settles (or loads) the bed, discharges for `flow_s` on `warm_threads`, then times `steps`
/// steps for each thread count, continuing the same flow (the counts in turn, or taking
/// turns: `timing`). The trajectory does not depend on the thread count, so whichever count
/// runs a step, the flow is the same. The spec is validated here ([`Case::new`]): the CLI's
/// entry point.
pub fn bench(
    spec: &CaseSpec,
    flow_s: f64,
    steps: u64,
    thread_counts: &[usize],
    listing: dem::Listing,
    timing: Timing,
    opts: RunOptions<'_>,
) -> Result<Vec<BenchLine>> {
    let (turn, warm) = match timing {
        Timing::InTurn => (steps, WARM_STEPS_IN_TURN),
        Timing::Interleaved(0) => {
            return Err(Error::invalid("interleave", "must be at least 1 step"))
        }
        Timing::Interleaved(n) => (n.min(steps), WARM_STEPS_PER_TURN),
    };
    let mut opts = opts;
    let case = Case::new(spec.clone())?;
    let bed = obtain_bed(&case, &mut opts)?;
    let d = case.derived();
    let warm_threads = thread_counts.iter().copied().max().unwrap_or(1);
    let mut sys = build_system(&case, bed.to_particles(spec.rho_kg_m3), warm_threads, true)?;
    sys.set_listing(listing);
    let flow_steps = (flow_s / d.dt).round() as u64;
    sys.run(flow_steps);
    let mut tallies = vec![Tally::default(); thread_counts.len()];
    let mut ends = vec![(0, 0, 0.0, None); thread_counts.len()];
    let mut timed = 0;
    while timed < steps {
        let len = turn.min(steps - timed);
        for (k, &t) in thread_counts.iter().enumerate() {
            sys.set_threads(t)?;
            sys.run(warm);
            let (before, t_sim) = (sys.stats, sys.time());
            let t0 = Instant::now();
            sys.run(len);
            tallies[k].add(t0.elapsed().as_secs_f64(), &before, &sys.stats, t_sim);
            let (listed, contacts) = sys.pair_counts();
            ends[k] = (listed, contacts, sys.memory_bytes() as f64, peak_rss_mb());
        }
        timed += len;
    }
    let rate = |t: &Tally| bed.mobile as f64 * t.steps as f64 / t.wall_s;
    let one = thread_counts
        .iter()
        .position(|&t| t == 1)
        .map(|k| rate(&tallies[k]));
    let interleaved = matches!(timing, Timing::Interleaved(_));
    Ok(thread_counts
        .iter()
        .zip(tallies.iter().zip(&ends))
        .map(|(&t, (tally, &(listed, contacts, bytes, rss)))| BenchLine {
            preset: spec.preset.name().into(),
            particles: bed.mobile,
            steps: tally.steps,
            threads: t,
            particle_steps_per_s: rate(tally),
            wall_s: tally.wall_s,
            neighbor_s: tally.times.neighbor_s,
            pair_force_s: tally.times.pair_force_s,
            gather_wall_s: tally.times.gather_wall_s,
            integrate_s: tally.times.integrate_s,
            rebuilds: tally.rebuilds,
            pairs_listed: listed,
            contacts,
            state_bytes_per_particle: bytes / bed.mobile as f64,
            peak_rss_mb: rss,
            flow_time_before_timing_s: tally.started_at_s.unwrap_or(0.0),
            listing: sys.listing_in_use().into(),
            bed_key: bed.key.clone(),
            interleave_steps: interleaved.then_some(turn),
            speedup_vs_1_thread: one.filter(|_| interleaved).map(|r1| rate(tally) / r1),
        })
        .collect())
}

#[derive(Clone, Debug, Serialize)]
pub struct MemoryLine {
    pub preset: String,
    pub particles: usize,
    pub steps: u64,
    pub threads: usize,
    pub state_bytes_per_particle: f64,
    pub peak_rss_mb: Option<f64>,
    pub particle_steps_per_s: f64,
}

/// Builds the preset's full system from a fresh (unsettled) fill and steps it: the memory a
/// run of that size needs, without the hours of settling a `paper` bed takes. The spec is
/// validated here ([`Case::new`]).
pub fn memory_check(spec: &CaseSpec, steps: u64, threads: usize) -> Result<MemoryLine> {
    let case = Case::new(spec.clone())?;
    let p = crate::bed::fresh_fill(&case)?;
    let mobile = (0..p.len()).filter(|&i| !p.is_fixed(i)).count();
    let mut sys = build_system(&case, p, threads, false)?;
    let t0 = Instant::now();
    sys.run(steps);
    let wall = t0.elapsed().as_secs_f64();
    Ok(MemoryLine {
        preset: spec.preset.name().into(),
        particles: mobile,
        steps,
        threads,
        state_bytes_per_particle: sys.memory_bytes() as f64 / mobile as f64,
        peak_rss_mb: peak_rss_mb(),
        particle_steps_per_s: mobile as f64 * steps as f64 / wall,
    })
}
