//! The integration tests of `report`, one module per concern, linked as one binary: one
//! link of the dependency tree instead of one per file, which is most of what a fresh build
//! of the tests costs. Run one module with `cargo test --release -p report --test it MODULE`.

mod figures;
