//! The fit the worker stores, taken from the run's profile in memory, is bit for bit the fit
//! of the profile CSV it posts (the one the figures refit from the store).

use std::path::PathBuf;

use hopper::{CaseSpec, Preset, RunOptions};

#[test]
fn a_smoke_run_fits_in_memory_as_its_csv_does() {
    let beds = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("beds");
    std::fs::create_dir_all(&beds).expect("bed directory");
    let spec = CaseSpec::from_overrides(Preset::Smoke, &Default::default()).expect("smoke spec");
    let run = hopper::run_case(
        &spec,
        RunOptions {
            threads: 2,
            bed_dir: Some(beds),
            progress: None,
            cancel: None,
            snapshots: None,
        },
    )
    .expect("smoke run");
    let csv = run.profile_csv();
    let mem = run.model_profile().expect("in-memory profile");
    let read = calib::model_profile(&csv, spec.theta_w_deg).expect("CSV profile");
    assert_eq!(format!("{mem:?}"), format!("{read:?}"));
    let a = calib::fit_run(&run).expect("in-memory fit");
    let b = calib::fit_model(&csv, spec.theta_w_deg, spec.preset).expect("CSV fit");
    for (x, y) in [(a.a0, b.a0), (a.a1, b.a1), (a.b0, b.b0), (a.b1, b.b1)] {
        assert_eq!(x.to_bits(), y.to_bits(), "{x} vs {y}");
    }
    assert_eq!(format!("{a:?}"), format!("{b:?}"));
    eprintln!("a0 {} a1 {} b0 {} b1 {}", a.a0, a.a1, a.b0, a.b1);
}
