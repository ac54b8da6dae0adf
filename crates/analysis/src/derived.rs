//! Quantities derived from a fit's parameters, with standard errors propagated from its
//! covariance ([`Derived`]).
//!
//! **The F0-scaled specular weight ρs·F(0°).** Each lobe enters the model as ρs·F(θ0) with
//! F(0°) = ((n − 1)² + k²)/((n + 1)² + k²) (Born & Wolf, *Principles of Optics*, 7th ed.,
//! §14.2; the same for s, p and unpolarized light at normal incidence). As n → 1, F → 0 and
//! ρs → ∞ along a valley on which only the product is determined: a fitted ρs of 10³ or 10¹²
//! says nothing, ρs·F(0°) says how bright the lobe is. It is also the quantity energy
//! conservation bounds: with the standard normalization, F ≤ 1 and a lobe albedo ≤ 1 at
//! F = 1 (Walter et al. 2007, Eq. 20 with a normalized D), the lobe reflects at most about
//! ρs·F — so ρs·F(0°) ≲ 1 for a physical surface, while ρs alone has no such bound.
//!
//! The standard error is the first-order (delta-method) propagation
//! σ² = gᵀ C g over the free parameters, g = ∂(ρs F0)/∂(ρs, n, k) =
//! (F0, ρs ∂F0/∂n, ρs ∂F0/∂k), with, for A = (n − 1)² + k², B = (n + 1)² + k²,
//! ∂F0/∂n = 2((n − 1)B − (n + 1)A)/B² and ∂F0/∂k = 2k(B − A)/B² = 8nk/B². A parameter held
//! (fixed or on its bound) contributes nothing; no covariance (a singular Jacobian), no
//! standard error. With the run-shared component the same propagation through the
//! statistical covariance gives the statistical part, and the systematic part is
//! √(σ_c² − σ_stat²) (both from the same g, so the difference is gᵀ(C − C_stat)g ≥ 0).

use serde::{Deserialize, Serialize};
use specula_brdf::{Index, ModelParams};
use specula_fit::FitReport;

use crate::diagnose::f0_of;

/// A quantity derived from the fitted parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Derived {
    /// `rho_s_f0`, `rho_s2_f0`, `rho_s3_f0`: ρs·F(0°) of lobe 1, 2, 3.
    pub name: String,
    /// Its value.
    pub value: f64,
    /// Its standard error, propagated from the covariance (`None` without one): the
    /// combined one when the fit had the run-shared component.
    pub stderr: Option<f64>,
    /// With the run-shared component: the statistical part, propagated from the statistical
    /// covariance (`None` otherwise; [`crate::Uncertainty`]).
    #[serde(default)]
    pub stderr_statistical: Option<f64>,
    /// With the run-shared component: √(stderr² − stderr_statistical²) (`None` otherwise:
    /// not characterised).
    #[serde(default)]
    pub stderr_systematic: Option<f64>,
}

/// F(0°) and its derivatives with respect to n and k (`None` where the index has no such
/// parameter) for `index` at `lambda_nm`.
fn f0_and_gradient(index: Index, lambda_nm: f64) -> Option<(f64, Option<f64>, Option<f64>)> {
    let (n, k, dn, dk) = match index {
        Index::Real(n) => (n, 0.0, true, false),
        Index::Complex { n, k } => (n, k, true, true),
        Index::AluminiumRakic | Index::AluminiumRakicLd => {
            let z = index.at(lambda_nm).ok()?;
            (z.re, z.im, false, false)
        }
    };
    let (f0, d_n, d_k) = f0_with_gradient(n, k);
    Some((f0, dn.then_some(d_n), dk.then_some(d_k)))
}

/// F(0°) = A/B of n + ik ([`f0_of`]; A = (n − 1)² + k², B = (n + 1)² + k²) with
/// ∂F/∂n = 2[(n − 1)B − (n + 1)A]/B² and ∂F/∂k = 2k(B − A)/B² = 8nk/B².
pub(crate) fn f0_with_gradient(n: f64, k: f64) -> (f64, f64, f64) {
    let a = (n - 1.0).powi(2) + k * k;
    let b = (n + 1.0).powi(2) + k * k;
    let d_n = 2.0 * ((n - 1.0) * b - (n + 1.0) * a) / (b * b);
    let d_k = 8.0 * n * k / (b * b);
    (f0_of(n, k), d_n, d_k)
}

/// ρs·F(0°) of every lobe of `params` (the fitted model of `report`, at `lambda_nm` for a
/// tabulated index) with its propagated standard error (see the module documentation).
pub fn specular_f0_weights(
    params: &ModelParams,
    report: &FitReport,
    lambda_nm: f64,
) -> Vec<Derived> {
    let Some((f0, d_n, d_k)) = f0_and_gradient(params.index, lambda_nm) else {
        return Vec::new();
    };
    // Position of each free parameter in the covariance.
    let free: Vec<&str> = report
        .params
        .iter()
        .filter(|p| !p.fixed)
        .map(|p| p.name.as_str())
        .collect();
    let at = |name: &str| free.iter().position(|n| *n == name);
    params
        .lobes()
        .zip(ModelParams::LOBE_PARAM_NAMES)
        .map(|(lobe, (rho, _))| {
            let grad: Vec<(Option<usize>, f64)> = [
                (at(rho), f0),
                (at("n"), d_n.map_or(0.0, |d| lobe.rho_s * d)),
                (at("k"), d_k.map_or(0.0, |d| lobe.rho_s * d)),
            ]
            .into_iter()
            .filter(|(_, g)| *g != 0.0)
            .collect();
            let variance = |c: &Vec<Vec<f64>>| {
                let mut var = 0.0;
                for &(i, gi) in &grad {
                    for &(j, gj) in &grad {
                        if let (Some(i), Some(j)) = (i, j) {
                            var += gi * gj * c[i][j];
                        }
                    }
                }
                var.max(0.0)
            };
            let combined = report.covariance.as_ref().map(variance);
            let statistical = report
                .shared
                .as_ref()
                .and_then(|s| s.covariance_statistical.as_ref())
                .map(variance);
            let systematic = statistical
                .zip(combined)
                .map(|(s, c)| (c - s).max(0.0).sqrt());
            Derived {
                name: format!("{rho}_f0"),
                value: lobe.rho_s * f0,
                stderr: combined.map(f64::sqrt),
                stderr_statistical: statistical.map(f64::sqrt),
                stderr_systematic: systematic,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_derivatives_of_f0_by_hand() {
        // n = 1.5: F0 = 0.25/6.25 = 0.04, ∂F0/∂n = 2(0.5 · 6.25 − 2.5 · 0.25)/6.25² = 0.128.
        let (f0, dn, dk) = f0_and_gradient(Index::Real(1.5), 1550.0).unwrap();
        assert!((f0 - 0.04).abs() < 1e-15);
        assert!((dn.unwrap() - 0.128).abs() < 1e-15);
        assert_eq!(dk, None);
        // n + ik = 1 + 1i: A = 1, B = 5, F0 = 0.2, ∂F0/∂n = 2(0 − 2)/25 = −0.16,
        // ∂F0/∂k = 8/25 = 0.32.
        let (f0, dn, dk) = f0_and_gradient(Index::Complex { n: 1.0, k: 1.0 }, 1550.0).unwrap();
        assert!((f0 - 0.2).abs() < 1e-15);
        assert!((dn.unwrap() + 0.16).abs() < 1e-15);
        assert!((dk.unwrap() - 0.32).abs() < 1e-15);
        // Tabulated: nothing fitted.
        let (_, dn, dk) = f0_and_gradient(Index::AluminiumRakic, 1550.0).unwrap();
        assert_eq!((dn, dk), (None, None));
    }
}
