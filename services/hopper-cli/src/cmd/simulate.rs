//! `hopper simulate`: one hopper run, written as result.json, profile.csv and massflow.csv;
//! with `--snapshots SECONDS`, every bead every SECONDS of simulated time into
//! OUT/snapshots/ (VTK for ParaView, a LAMMPS dump for OVITO; `export::snapshot`).

use std::path::PathBuf;

use anyhow::Context;
use hopper::{CaseSpec, Preset, RunOptions};

#[derive(clap::Args)]
pub struct SimulateArgs {
    /// Case file (TOML or JSON) with parameters in the paper's names; optional.
    pub case: Option<PathBuf>,
    /// Preset the case starts from (smoke, quick, standard, paper); default quick, or the
    /// case file's `preset`.
    #[arg(long)]
    pub preset: Option<String>,
    /// Override one parameter, e.g. `--set mu_g=0.2`; repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Threads for this run (results do not depend on it). Default: all cores.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Where settled beds are cached. Default: $HOPPER_BED_DIR or ./.hopper-beds.
    #[arg(long)]
    pub bed_dir: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Write a snapshot of every bead every SECONDS of simulated time from the opening of
    /// the orifice (and one at the end) into OUT/snapshots/: beads_NNNNN.vtu and beads.pvd
    /// (ParaView), beads.lammpstrj (OVITO), walls.vtp. The run's numbers do not change.
    #[arg(long, value_name = "SECONDS")]
    pub snapshots: Option<f64>,
}

pub fn parse_sets(sets: &[String]) -> anyhow::Result<Vec<(String, String)>> {
    sets.iter()
        .map(|s| {
            s.split_once('=')
                .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
                .with_context(|| format!("--set {s:?}: expected KEY=VALUE"))
        })
        .collect()
}

pub fn default_bed_dir() -> PathBuf {
    std::env::var_os("HOPPER_BED_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(".hopper-beds"))
}

pub fn load_spec(
    case: Option<&PathBuf>,
    preset: Option<&str>,
    sets: &[String],
) -> anyhow::Result<CaseSpec> {
    let text = case
        .map(|p| {
            std::fs::read_to_string(p).with_context(|| format!("reading case file {}", p.display()))
        })
        .transpose()?;
    let preset = preset.map(Preset::parse).transpose()?;
    Ok(CaseSpec::from_file_and_sets(
        preset,
        text.as_deref(),
        &parse_sets(sets)?,
    )?)
}

pub fn threads_or_all(t: Option<usize>) -> usize {
    t.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    })
}

pub fn run(args: SimulateArgs) -> anyhow::Result<std::process::ExitCode> {
    let spec = load_spec(args.case.as_ref(), args.preset.as_deref(), &args.sets)?;
    if let Some(s) = args.snapshots {
        if !(s > 0.0 && s.is_finite()) {
            anyhow::bail!("--snapshots: must be a positive number of seconds, got {s}");
        }
        if s < spec.sample_interval_s {
            anyhow::bail!(
                "--snapshots: {s} s is shorter than the case's sample interval {} s; a frame \
                 of every bead that often would fill the disk",
                spec.sample_interval_s
            );
        }
    }
    let case = hopper::Case::new(spec.clone())?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let snap_dir = args.out.join("snapshots");
    let mut series = args
        .snapshots
        .map(|_| export::snapshot::SeriesWriter::create(&snap_dir, &case))
        .transpose()?;
    let mut sink = |f: &hopper::snapshot::Frame| -> std::io::Result<()> {
        match series.as_mut() {
            Some(w) => w.write(f).map_err(std::io::Error::other),
            None => Ok(()),
        }
    };
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(1000);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} {msg:28} [{bar:40}] {percent:>3}% eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    };
    let mut on_progress = |p: &hopper::Progress| {
        bar.set_position((p.fraction * 1000.0) as u64);
        bar.set_message(format!("{:?} t = {:.3} s", p.phase, p.sim_time_s));
    };
    let result = hopper::run(
        &case,
        RunOptions {
            threads: threads_or_all(args.threads),
            bed_dir: Some(args.bed_dir.unwrap_or_else(default_bed_dir)),
            progress: Some(&mut on_progress),
            cancel: None,
            snapshots: args.snapshots.map(|every_s| hopper::snapshot::Snapshots {
                every_s,
                sink: &mut sink,
            }),
        },
    )?;
    bar.finish_and_clear();
    if let Some(w) = series.take() {
        let n = w.finish()?;
        eprintln!(
            "{n} snapshots in {} (beads.pvd for ParaView, beads.lammpstrj for OVITO)",
            snap_dir.display()
        );
    }
    let json = serde_json::to_string_pretty(&result)?;
    let write = |name: &str, text: &str| -> anyhow::Result<()> {
        let p = args.out.join(name);
        std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))
    };
    write("result.json", &json)?;
    write("profile.csv", &result.profile_csv())?;
    write("profile_bulk.csv", &result.profile_bulk_csv())?;
    write("massflow.csv", &result.massflow_csv())?;
    eprintln!(
        "{} preset, {} particles: ṁ = {:.1} ± {:.1} g/s ({}), max overlap {:.4} d, {:.2e} particle-steps/s, wall {:.1} s",
        spec.preset.name(),
        result.particles,
        result.mass_flow_g_s,
        result.mass_flow_se_g_s,
        if result.mass_flow.steady { "steady" } else { "NOT steady" },
        result.max_overlap_over_d,
        result.particle_steps_per_s,
        result.wall_time_s
    );
    if result.reentry.blocked {
        eprintln!(
            "warning: the feed lands at the top: the free surface is {:.2} cm below the re-insertion height {:.2} cm ({:.1} % of the recycled beads raised over a crowd; ṁ oscillation {:.2} at {:.1} Hz); raise height_cm",
            result.reentry.top_clearance_cm,
            result.reentry.insertion_height_cm,
            100.0 * result.reentry.raised_fraction,
            result.mass_flow.peak_amplitude_rel,
            result.mass_flow.peak_hz
        );
    }
    println!("{}", args.out.join("result.json").display());
    Ok(std::process::ExitCode::SUCCESS)
}
