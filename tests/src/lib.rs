//! End-to-end tests of the calibration service live in `tests/`; `e2e-worker` is the worker
//! process they start (the same code as `hopper worker`).
