//! The integration tests of `api`, one module per concern, linked as one binary: one
//! link of the dependency tree instead of one per file, which is most of what a fresh build
//! of the tests costs. Run one module with `cargo test --release -p api --test it MODULE`.

mod common;

mod auth;
mod bad_input;
mod hardening;
mod lifecycle;
mod results;
mod worker_env;
