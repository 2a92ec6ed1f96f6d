//! The integration tests of `diagnose`, one module per concern, linked as one binary: one
//! link of the dependency tree instead of one per file, which is most of what a fresh build
//! of the tests costs. Run one module with `cargo test --release -p diagnose --test it MODULE`.

mod attribution;
mod conclusion;
mod world;
