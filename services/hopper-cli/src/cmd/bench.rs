//! `hopper bench`: particle-steps per second of the benchmark case, one JSON line per
//! thread count, with the time per stage and the memory held (`--interleave` for counts
//! timed taking turns).

use std::path::PathBuf;

use hopper::{Preset, RunOptions};

use super::simulate::{default_bed_dir, parse_sets};

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Time only this thread count (default: 1 and all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Preset of the benchmark case (the case is `quick`).
    #[arg(long, default_value = "quick")]
    pub preset: String,
    /// Steps timed per thread count.
    #[arg(long, default_value_t = 10_000)]
    pub steps: u64,
    /// Seconds of discharge before timing, so the flow is steady.
    #[arg(long, default_value_t = 0.5)]
    pub flow_s: f64,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    #[arg(long)]
    pub bed_dir: Option<PathBuf>,
    /// Memory check only: build the preset's full system from an unsettled fill and step it
    /// `--steps` times, printing the peak memory (for `paper`, whose bed takes hours).
    #[arg(long)]
    pub memory: bool,
    /// How the pair kernel lists pairs: `fastest` (AVX-512 where the CPU has it) or
    /// `portable` (one pair at a time), to time the two side by side. Same forces either way.
    #[arg(long, value_enum, default_value_t = ListingArg::Fastest)]
    pub listing: ListingArg,
    /// Time the thread counts taking turns of this many steps instead of one after another,
    /// so that every count sees the same stretch of a shared host; each line then gives its
    /// `speedup_vs_1_thread`. (500 is a good turn: long against a pool's wake-up, short
    /// against the host's moods.)
    #[arg(long, value_name = "STEPS")]
    pub interleave: Option<u64>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ListingArg {
    Fastest,
    Portable,
}

pub fn run(args: BenchArgs) -> anyhow::Result<std::process::ExitCode> {
    let preset = Preset::parse(&args.preset)?;
    let mut sets = parse_sets(&args.sets)?;
    sets.retain(|(k, _)| k != "preset");
    for k in ["mu_g", "mu_p", "mu_w"] {
        if !sets.iter().any(|(s, _)| s == k) {
            sets.push((k.into(), if k == "mu_g" { "0.15" } else { "0.4" }.into()));
        }
    }
    let spec = hopper::CaseSpec::from_file_and_sets(Some(preset), None, &sets)?;
    let all = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let counts: Vec<usize> = match args.threads {
        Some(t) => vec![t],
        None if all > 1 => vec![1, all],
        None => vec![1],
    };
    if args.memory {
        let line = hopper::bench::memory_check(&spec, args.steps, *counts.last().unwrap_or(&1))?;
        println!("{}", serde_json::to_string(&line)?);
        return Ok(std::process::ExitCode::SUCCESS);
    }
    let listing = match args.listing {
        ListingArg::Fastest => dem::Listing::Fastest,
        ListingArg::Portable => dem::Listing::Portable,
    };
    let lines = hopper::bench::bench(
        &spec,
        args.flow_s,
        args.steps,
        &counts,
        listing,
        match args.interleave {
            Some(n) => hopper::bench::Timing::Interleaved(n),
            None => hopper::bench::Timing::InTurn,
        },
        RunOptions {
            threads: all,
            bed_dir: Some(args.bed_dir.unwrap_or_else(default_bed_dir)),
            progress: None,
            cancel: None,
            snapshots: None,
        },
    )?;
    for l in lines {
        println!("{}", serde_json::to_string(&l)?);
    }
    Ok(std::process::ExitCode::SUCCESS)
}
