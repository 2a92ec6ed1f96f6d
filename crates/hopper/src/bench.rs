//! The benchmark case of the DEM issue: the `quick` hopper in steady discharge (after at
//! least 0.5 s of flow) with μg = 0.15, μp = 0.4, μw = 0.4, a fixed number of steps timed
//! per thread count, with the time per stage.

use std::time::Instant;

use serde::Serialize;

use crate::case::Case;
use crate::error::Result;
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
}

pub fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Settles (or loads) the bed, discharges for `flow_s` on `warm_threads`, then times `steps`
/// steps for each thread count in turn, continuing the same flow. The spec is validated
/// here ([`Case::new`]): the CLI's entry point.
pub fn bench(
    spec: &CaseSpec,
    flow_s: f64,
    steps: u64,
    thread_counts: &[usize],
    listing: dem::Listing,
    opts: RunOptions<'_>,
) -> Result<Vec<BenchLine>> {
    let mut opts = opts;
    let case = Case::new(spec.clone())?;
    let bed = obtain_bed(&case, &mut opts)?;
    let d = case.derived();
    let warm_threads = thread_counts.iter().copied().max().unwrap_or(1);
    let mut sys = build_system(&case, bed.to_particles(spec.rho_kg_m3), warm_threads, true)?;
    sys.set_listing(listing);
    let flow_steps = (flow_s / d.dt).round() as u64;
    sys.run(flow_steps);
    let mut out = Vec::new();
    for &t in thread_counts {
        sys.set_threads(t)?;
        sys.run(200);
        let before = sys.stats;
        let t0 = Instant::now();
        sys.run(steps);
        let wall = t0.elapsed().as_secs_f64();
        let after = sys.stats;
        let (listed, contacts) = sys.pair_counts();
        out.push(BenchLine {
            preset: spec.preset.name().into(),
            particles: bed.mobile,
            steps,
            threads: t,
            particle_steps_per_s: bed.mobile as f64 * steps as f64 / wall,
            wall_s: wall,
            neighbor_s: after.times.neighbor_s - before.times.neighbor_s,
            pair_force_s: after.times.pair_force_s - before.times.pair_force_s,
            gather_wall_s: after.times.gather_wall_s - before.times.gather_wall_s,
            integrate_s: after.times.integrate_s - before.times.integrate_s,
            rebuilds: after.rebuilds - before.rebuilds,
            pairs_listed: listed,
            contacts,
            state_bytes_per_particle: sys.memory_bytes() as f64 / bed.mobile as f64,
            peak_rss_mb: peak_rss_mb(),
            flow_time_before_timing_s: sys.time() - steps as f64 * d.dt,
            listing: sys.listing_in_use().into(),
            bed_key: bed.key.clone(),
        });
    }
    Ok(out)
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
