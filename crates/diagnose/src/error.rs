//! Why a diagnosis cannot be computed.

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("the measured profile has no vr_se_cm_s column: a residual cannot be judged against noise that is not stated")]
    NoMeasurementError,
    #[error("the measured profile and the cases share no bin in r = {r_min_cm}–{r_max_cm} cm")]
    NoCommonBins { r_min_cm: f64, r_max_cm: f64 },
    #[error("a profile lacks the bin r = {r_cm} cm, θ = {theta_deg}° of the common layout")]
    LayoutMismatch { r_cm: f64, theta_deg: f64 },
    #[error("observable {index} has zero standard error in both the measurement and the case")]
    ZeroError { index: usize },
}
