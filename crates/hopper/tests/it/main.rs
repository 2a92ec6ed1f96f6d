//! The integration tests of `hopper`, one module per concern, linked as one binary: one
//! link of the dependency tree instead of one per file, which is most of what a fresh build
//! of the tests costs. Run one module with `cargo test --release -p hopper --test it MODULE`.

mod hopper;
mod recycling;
mod warm;
