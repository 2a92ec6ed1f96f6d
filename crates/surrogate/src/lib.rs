//! Surrogates of a calibration's objectives over the continuous box of its parameters, the
//! choice of the next cases to run, and the posterior over the parameters (issue 19).
//!
//! Three pieces, each a pure function of its inputs (no IO, no clock, seeded randomness):
//! - [`Gp`]: Gaussian-process regression with a Matérn-5/2 kernel, one length per axis, and
//!   each observation's own noise variance (a case's SE², known) plus one fitted nugget for
//!   what the SEs miss. Hyperparameters by maximum marginal likelihood (Nelder–Mead from
//!   `argmin`).
//! - [`propose`]: the acquisition of a batch of new points, in the paper's two stages:
//!   while no observed point meets the ṁ tolerance, the probability of meeting it; once one
//!   does, the expected improvement of the field misfit times that probability (constrained
//!   EI), a batch by the kriging believer.
//! - [`posterior`]: the likelihood of the measured ṁ and field given the surrogates, a uniform
//!   prior on the box, sampled by an affine-invariant ensemble (Goodman & Weare 2010); means,
//!   credible intervals, correlations and the directions the data do not pin.
//!
//! The DEM never runs here: the callers (`calib`, the scheduler) turn stored cases into
//! [`Observation`]s and proposals into ordinary cases.

mod acquire;
mod gp;
mod halton;
mod mcmc;
mod posterior;

pub use acquire::*;
pub use gp::*;
pub use halton::halton;
pub use posterior::*;

use serde::{Deserialize, Serialize};

/// Why a surrogate could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Error {
    #[error("{what}: needs at least {need} observations, got {got}")]
    TooFew {
        what: &'static str,
        need: usize,
        got: usize,
    },
    #[error("the box has no axes")]
    NoAxes,
    #[error("axis {name}: lower bound {lo} is not below upper bound {hi}")]
    EmptyAxis { name: String, lo: f64, hi: f64 },
    #[error("observation {index}: {reason}")]
    BadObservation { index: usize, reason: String },
    #[error("the covariance matrix is not positive definite")]
    NotPositiveDefinite,
}

/// The continuous box of a job's parameters: one named axis per refined parameter, in the
/// parameter's own units. The surrogates work on the unit cube; this maps between the two.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Domain {
    pub names: Vec<String>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

impl Domain {
    pub fn new(axes: Vec<(String, f64, f64)>) -> Result<Self, Error> {
        if axes.is_empty() {
            return Err(Error::NoAxes);
        }
        for (name, lo, hi) in &axes {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(Error::EmptyAxis {
                    name: name.clone(),
                    lo: *lo,
                    hi: *hi,
                });
            }
        }
        Ok(Self {
            names: axes.iter().map(|a| a.0.clone()).collect(),
            lo: axes.iter().map(|a| a.1).collect(),
            hi: axes.iter().map(|a| a.2).collect(),
        })
    }

    pub fn dim(&self) -> usize {
        self.names.len()
    }

    /// A point in the parameters' units → the unit cube.
    pub fn to_unit(&self, x: &[f64]) -> Vec<f64> {
        x.iter()
            .enumerate()
            .map(|(i, v)| (v - self.lo[i]) / (self.hi[i] - self.lo[i]))
            .collect()
    }

    /// The unit cube → the parameters' units.
    pub fn from_unit(&self, u: &[f64]) -> Vec<f64> {
        u.iter()
            .enumerate()
            .map(|(i, v)| self.lo[i] + v * (self.hi[i] - self.lo[i]))
            .collect()
    }
}

/// One observed value of an objective at a point (in the parameters' units), with the
/// variance of its noise (a case's own SE², known from the run).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    pub x: Vec<f64>,
    pub y: f64,
    pub noise_var: f64,
}

/// The standard normal distribution's density and distribution function.
pub(crate) fn phi(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

pub(crate) fn cdf(z: f64) -> f64 {
    0.5 * statrs::function::erf::erfc(-z / std::f64::consts::SQRT_2)
}

#[cfg(test)]
mod tests;
