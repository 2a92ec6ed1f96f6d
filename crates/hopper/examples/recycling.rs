//! The recycling study of issue 14: ṁ of one hopper case, and how many contacts join the
//! bottom of the recycled column to its top, for a periodic column or a re-insertion, at a
//! given exit depth.
//!
//! ```sh
//! cargo run --release -p hopper --example recycling -- periodic 0.75 [KEY=VALUE ...]
//! cargo run --release -p hopper --example recycling -- reinsert 2 --preset quick
//! ```
//!
//! Prints one JSON line: the mode, the exit depth, ṁ (mean and standard error over the
//! measuring window), the contacts through the boundary per sample (pairs whose two beads
//! touch only through the column's period: one at the bottom, the other at the top), the share
//! of samples with at least one, and the re-insertion's raises. Beds are cached in
//! `$HOPPER_BED_DIR` (default `.hopper-beds`). Threads: `$THREADS` (default 1).

use std::path::PathBuf;

use dem::{RecycleMode, Vec3};
use hopper::measure::{steady_stats, MassFlowMeter};
use hopper::run::{build_system_recycling, feed_mode, obtain_bed};
use hopper::{Case, CaseSpec, Preset, RunOptions};

fn main() {
    if let Err(e) = run() {
        eprintln!("recycling: {e}");
        std::process::exit(2);
    }
}

fn run() -> Result<(), String> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: recycling periodic|reinsert EXIT_DEPTH_CM [--preset P] [KEY=VALUE ...]";
    let periodic = match args.next().as_deref() {
        Some("periodic") => true,
        Some("reinsert") => false,
        _ => return Err(usage.into()),
    };
    let exit: f64 = args
        .next()
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| usage.to_string())?;
    let mut preset = Preset::Quick;
    let mut sets = vec![("exit_depth_cm".to_string(), exit.to_string())];
    while let Some(a) = args.next() {
        if a == "--preset" {
            let p = args.next().ok_or_else(|| usage.to_string())?;
            preset = Preset::parse(&p).map_err(|e| e.to_string())?;
        } else if let Some((k, v)) = a.split_once('=') {
            sets.push((k.to_string(), v.to_string()));
        } else {
            return Err(format!("{usage}: unexpected {a:?}"));
        }
    }
    let case = CaseSpec::from_file_and_sets(Some(preset), None, &sets)
        .and_then(Case::new)
        .map_err(|e| e.to_string())?;
    let spec = case.spec();
    let threads: usize = std::env::var("THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let bed_dir = std::env::var_os("HOPPER_BED_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(".hopper-beds"));
    let mut opts = RunOptions {
        threads,
        bed_dir: Some(bed_dir),
        ..RunOptions::default()
    };
    let mode = if periodic {
        RecycleMode::Periodic
    } else {
        feed_mode(&case)
    };
    let bed = obtain_bed(&case, &mut opts).map_err(|e| e.to_string())?;
    let mut sys =
        build_system_recycling(&case, bed.to_particles(spec.rho_kg_m3), threads, Some(mode))
            .map_err(|e| e.to_string())?;
    let (lo, hi) = (-case.geometry().exit_depth, case.geometry().height);
    let period = hi - lo;
    let r_max = sys.p.radius.iter().cloned().fold(0.0, f64::max);
    let steps = case.steps();
    let (meas, every) = (steps.measure, steps.sample_every);
    sys.run(steps.warmup);
    let (mut samples, mut with_any, mut total) = (0u64, 0u64, 0u64);
    let (mut peak_sum, mut peak_max) = (0.0f64, 0.0f64);
    let mut done = 0;
    while done < meas {
        let n = every.min(meas - done);
        sys.run(n);
        done += n;
        // Pairs that touch only through the period: a bead in the bottom slab and one in the
        // top slab whose nearest images overlap.
        let p = &sys.p;
        let bottom: Vec<usize> = (0..p.len())
            .filter(|&i| p.pos[i].y < lo + 3.0 * r_max)
            .collect();
        let top: Vec<usize> = (0..p.len())
            .filter(|&j| p.pos[j].y > hi - 3.0 * r_max)
            .collect();
        let mut c = 0u64;
        for &i in &bottom {
            for &j in &top {
                let dv: Vec3 = p.pos[i] + Vec3::new(0.0, period, 0.0) - p.pos[j];
                if dv.norm() < p.radius[i] + p.radius[j] {
                    c += 1;
                }
            }
        }
        // The free surface: the highest slow bead (under 30 cm/s; the feed falls faster).
        let peak = (0..p.len())
            .filter(|&i| p.vel[i].norm() < 0.3 && p.pos[i].y > 0.0)
            .map(|i| p.pos[i].y + p.radius[i])
            .fold(0.0, f64::max);
        peak_sum += peak;
        peak_max = peak_max.max(peak);
        samples += 1;
        total += c;
        with_any += (c > 0) as u64;
    }
    let mut meter = MassFlowMeter::new(spec.massflow_bin_s);
    for (k, m) in sys.flux_kg().iter().enumerate() {
        meter.add((k as f64 + 0.5) * spec.massflow_bin_s, *m);
    }
    let window: Vec<f64> = meter
        .series(sys.time())
        .iter()
        .filter(|(t, _)| *t >= spec.warmup_s)
        .map(|(_, m)| *m)
        .collect();
    let stats = steady_stats(&window, spec.massflow_bin_s);
    println!(
        "{}",
        serde_json::json!({
            "mode": if periodic { "periodic" } else { "reinsert" },
            "preset": preset.name(),
            "exit_depth_cm": spec.exit_depth_cm,
            "height_cm": spec.height_cm,
            "fill_height_cm": spec.fill_height_cm,
            "particles": bed.mobile,
            "mass_flow_g_s": stats.mean,
            "mass_flow_se_g_s": stats.se,
            "contacts_through_boundary_per_sample": total as f64 / samples.max(1) as f64,
            "samples_with_such_contacts": with_any as f64 / samples.max(1) as f64,
            "surface_mean_cm": 100.0 * peak_sum / samples.max(1) as f64,
            "surface_max_cm": 100.0 * peak_max,
            "recycled": sys.stats.recycled,
            "steps": sys.stats.steps,
            "rebuilds": sys.stats.rebuilds,
            "y_range_cm": [
                100.0 * sys.p.pos.iter().map(|x| x.y).fold(f64::INFINITY, f64::min),
                100.0 * sys.p.pos.iter().map(|x| x.y).fold(f64::NEG_INFINITY, f64::max),
            ],
            "x_range_cm": [
                100.0 * sys.p.pos.iter().map(|x| x.x).fold(f64::INFINITY, f64::min),
                100.0 * sys.p.pos.iter().map(|x| x.x).fold(f64::NEG_INFINITY, f64::max),
            ],
            "max_speed_m_s": sys.p.vel.iter().map(|v| v.norm()).fold(0.0, f64::max),
            "reinsert_retries": sys.stats.reinsert_retries,
            "reinsert_raised": sys.stats.reinsert_raised,
        })
    );
    Ok(())
}
