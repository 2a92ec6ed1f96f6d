//! Weighted linear least squares on nalgebra's SVD: the one solver every fit in this crate
//! (eqs 4.1, 4.2, 4.3, 4.5) goes through.

use nalgebra::{DMatrix, DVector};

/// How parameter standard errors are derived from the fit covariance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SeScaling {
    /// Covariance (XᵀWX)⁻¹ scaled by the reduced χ² = χ²/(n − p), as for fits where the input
    /// standard errors may be under- or over-estimated (or absent): the standard errors then
    /// reflect the actual scatter about the fit. The default.
    #[default]
    ReducedChi2,
    /// Covariance (XᵀWX)⁻¹ as is: trusts the input standard errors absolutely.
    Absolute,
}

/// Result of a linear fit y ≈ X p.
#[derive(Debug, Clone)]
pub(crate) struct LinFit {
    pub params: DVector<f64>,
    /// Covariance, scaled as requested.
    pub cov: DMatrix<f64>,
    /// Covariance (XᵀWX)⁻¹ unscaled.
    pub cov_unscaled: DMatrix<f64>,
    /// Σ w (y − ŷ)².
    pub chi2: f64,
    /// Weighted R² = 1 − Σw(y−ŷ)² / Σw(y−ȳ_w)²; 1 when the data are constant and fitted
    /// exactly, 0 when constant but not fitted.
    pub r2: f64,
}

impl LinFit {
    pub fn se(&self, i: usize) -> f64 {
        self.cov[(i, i)].max(0.0).sqrt()
    }
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) enum LinFitError {
    /// Fewer points than parameters + 1.
    TooFewPoints { n: usize, p: usize },
    /// The design matrix is (numerically) rank-deficient.
    Singular,
    /// A weight is not finite and positive, or a value is not finite.
    BadInput,
}

/// Fits y ≈ X p minimising Σ wᵢ (yᵢ − (X p)ᵢ)² (wᵢ = 1 when `weights` is None), by SVD of
/// √W X; requires n > p so a residual is left to estimate the scatter.
pub(crate) fn wls(
    x: &DMatrix<f64>,
    y: &DVector<f64>,
    weights: Option<&DVector<f64>>,
    scaling: SeScaling,
) -> Result<LinFit, LinFitError> {
    let (n, p) = x.shape();
    if n <= p {
        return Err(LinFitError::TooFewPoints { n, p });
    }
    let w = match weights {
        Some(w) => w.clone(),
        None => DVector::from_element(n, 1.0),
    };
    if w.iter().any(|wi| !wi.is_finite() || *wi <= 0.0)
        || y.iter().any(|v| !v.is_finite())
        || x.iter().any(|v| !v.is_finite())
    {
        return Err(LinFitError::BadInput);
    }
    let sw = w.map(f64::sqrt);
    let mut a = x.clone();
    for (i, mut row) in a.row_iter_mut().enumerate() {
        row *= sw[i];
    }
    let b = y.component_mul(&sw);
    let svd = a.svd(true, true);
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    if smax.is_nan() || smax <= 0.0 || smin <= smax * 1e-12 {
        return Err(LinFitError::Singular);
    }
    let eps = smax * 1e-14;
    let params = svd.solve(&b, eps).map_err(|_| LinFitError::Singular)?;
    let pinv = svd.pseudo_inverse(eps).map_err(|_| LinFitError::Singular)?;
    let cov_unscaled = &pinv * pinv.transpose();
    let fitted = x * &params;
    let resid = y - fitted;
    let chi2: f64 = resid.iter().zip(w.iter()).map(|(r, wi)| wi * r * r).sum();
    let wsum = w.sum();
    let ybar = y.dot(&w) / wsum;
    let ss_tot: f64 = y
        .iter()
        .zip(w.iter())
        .map(|(yi, wi)| wi * (yi - ybar).powi(2))
        .sum();
    let r2 = r_squared(chi2, ss_tot);
    let dof = n - p;
    let cov = match scaling {
        SeScaling::ReducedChi2 => &cov_unscaled * (chi2 / dof as f64),
        SeScaling::Absolute => cov_unscaled.clone(),
    };
    Ok(LinFit {
        params,
        cov,
        cov_unscaled,
        chi2,
        r2,
    })
}

/// R² from the residual and total sums of squares, with the convention for constant data.
pub(crate) fn r_squared(ss_res: f64, ss_tot: f64) -> f64 {
    if ss_tot > 0.0 {
        1.0 - ss_res / ss_tot
    } else if ss_res <= f64::EPSILON {
        1.0
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn straight_line_exact() {
        let x = DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 1.0, 1.0, 1.0, 2.0, 1.0, 3.0]);
        let y = DVector::from_vec(vec![1.0, 3.0, 5.0, 7.0]);
        let f = wls(&x, &y, None, SeScaling::ReducedChi2).unwrap();
        assert!((f.params[0] - 1.0).abs() < 1e-12);
        assert!((f.params[1] - 2.0).abs() < 1e-12);
        assert!(f.r2 > 1.0 - 1e-12);
        assert!(f.se(1) < 1e-6);
    }

    #[test]
    fn known_covariance() {
        // Unweighted line through x = 0, 1, 2: (XᵀX)⁻¹ = [[5/6, -1/2], [-1/2, 1/2]].
        let x = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 1.0, 1.0, 1.0, 2.0]);
        let y = DVector::from_vec(vec![0.0, 1.0, 0.0]);
        let f = wls(&x, &y, None, SeScaling::Absolute).unwrap();
        assert!((f.cov[(0, 0)] - 5.0 / 6.0).abs() < 1e-12);
        assert!((f.cov[(0, 1)] + 0.5).abs() < 1e-12);
        assert!((f.cov[(1, 1)] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn singular_and_too_few() {
        let x = DMatrix::from_row_slice(3, 2, &[1.0, 2.0, 1.0, 2.0, 1.0, 2.0]);
        let y = DVector::from_vec(vec![1.0, 2.0, 3.0]);
        assert_eq!(
            wls(&x, &y, None, SeScaling::ReducedChi2).unwrap_err(),
            LinFitError::Singular
        );
        let x = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 1.0, 1.0]);
        let y = DVector::from_vec(vec![1.0, 2.0]);
        assert!(matches!(
            wls(&x, &y, None, SeScaling::ReducedChi2),
            Err(LinFitError::TooFewPoints { .. })
        ));
    }
}
