//! The integration tests of `hopper-cli`, one module per concern, linked as one binary: one
//! link of the dependency tree instead of one per file, which is most of what a fresh build
//! of the tests costs. Run one module with `cargo test --release -p hopper-cli --test it MODULE`.

mod common;

mod calibrate_cli;
mod export_cli;
mod fit_cli;
mod lammps_cli;
mod report_cli;
mod simulate_cli;
mod status_cli;
