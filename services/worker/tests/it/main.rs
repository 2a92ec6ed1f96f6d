//! The worker's integration tests, one binary.

mod fit;
