//! The integration tests of `e2e`, one module per concern, linked as one binary: one
//! link of the dependency tree instead of one per file, which is most of what a fresh build
//! of the tests costs. Run one module with `cargo test --release -p e2e --test it MODULE`.

mod common;

mod chaos;
mod concurrency;
mod dashboard;
mod diagnose;
mod foreign;
mod refine;
mod service;
mod slurm;
