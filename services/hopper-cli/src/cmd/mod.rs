//! One module per subcommand.
pub mod bench;
pub mod calibrate;
pub mod compare;
pub mod diagnose;
pub mod fit;
pub mod posterior;
pub mod ranking;
pub mod report;
pub mod serve;
pub mod simulate;
pub mod status;
pub mod submit;
pub mod worker;
