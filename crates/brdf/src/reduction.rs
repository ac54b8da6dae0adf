//! The measurement equation, the paper's Eq. (1), with dark-signal subtraction:
//!
//! ```text
//! f(θi, φi, θr, φr, λ) = (L_r − L_dark) / ((L_o − L_dark) · Ω_r · cos θi)
//! ```
//!
//! L_r is the signal at the measurement geometry, L_o the signal from the reference mirror at
//! (0, 0, 0, 0) (taken as the source radiance), L_dark the dark signal, Ω_r the detector's
//! solid angle in sr. L_r may be below L_dark (noise near zero signal gives a slightly
//! negative reading; that is data, not an error).

use crate::error::{self, BrdfError};

pub mod budget;

/// The reference part of Eq. (1): mirror signal, dark signal and detector solid angle,
/// validated once for a whole scan.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Eq1Reference {
    /// L_o: the reference-mirror signal at (0, 0, 0, 0).
    pub l_o: f64,
    /// L_dark: the dark signal.
    pub l_dark: f64,
    /// Ω_r: the detector solid angle in sr.
    pub omega_r_sr: f64,
}

impl Eq1Reference {
    /// A validated reference: Ω_r > 0, L_o > L_dark, all finite.
    pub fn new(l_o: f64, l_dark: f64, omega_r_sr: f64) -> Result<Self, BrdfError> {
        let r = Self {
            l_o,
            l_dark,
            omega_r_sr,
        };
        r.validate()?;
        Ok(r)
    }

    /// Check Ω_r > 0 and L_o > L_dark (all finite).
    pub fn validate(&self) -> Result<(), BrdfError> {
        error::positive("omega_r_sr", self.omega_r_sr)?;
        let l_dark = error::finite("l_dark", self.l_dark)?;
        let l_o = error::finite("l_o", self.l_o)?;
        if l_o <= l_dark {
            return Err(BrdfError::InvalidParameter {
                name: "l_o",
                requirement: "> l_dark (the reference signal must exceed the dark signal)",
                value: l_o,
            });
        }
        Ok(())
    }

    /// Eq. (1) for the signal `l_r` at incidence `theta_i_deg` ∈ (−90°, 90°).
    pub fn brdf(&self, l_r: f64, theta_i_deg: f64) -> Result<f64, BrdfError> {
        self.validate()?;
        let l_r = error::finite("l_r", l_r)?;
        let theta = error::zenith_deg("theta_i_deg", theta_i_deg)?;
        let cos_i = theta.to_radians().cos();
        Ok((l_r - self.l_dark) / ((self.l_o - self.l_dark) * self.omega_r_sr * cos_i))
    }
}

/// Eq. (1) in one call: f = (L_r − L_dark) / ((L_o − L_dark) Ω_r cos θi).
///
/// Errors: Ω_r ≤ 0, L_o ≤ L_dark, |θi| ≥ 90°, or any input not finite.
pub fn reduce_eq1(
    l_r: f64,
    l_o: f64,
    l_dark: f64,
    omega_r_sr: f64,
    theta_i_deg: f64,
) -> Result<f64, BrdfError> {
    Eq1Reference {
        l_o,
        l_dark,
        omega_r_sr,
    }
    .brdf(l_r, theta_i_deg)
}

/// Eq. (1) run forward, the paper's Eq. (1) solved for the signal: what the detector sees
/// above its dark signal, L_r − L_dark = (L_o − L_dark) · f · Ω_r · cos θi, for a surface of
/// BRDF `brdf` under a source whose reference-mirror signal above dark is `source`
/// (L_o − L_dark). `cos_theta_i` is cos θi of the incidence. A simulated instrument adds its
/// dark signal and its own noise to this.
pub fn eq1_signal(brdf: f64, source: f64, omega_r_sr: f64, cos_theta_i: f64) -> f64 {
    source * brdf * omega_r_sr * cos_theta_i
}

/// The σ of a BRDF reduced by Eq. (1) from a signal L_r of standard deviation `sigma_l_r`:
/// f is linear in L_r, so σ_f = σ_{L_r} / ((L_o − L_dark) · Ω_r · cos θi) (the references taken
/// as exact: their noise is common to a whole curve, a scale and not a scatter).
pub fn eq1_sigma(sigma_l_r: f64, l_o: f64, l_dark: f64, omega_r_sr: f64, cos_theta_i: f64) -> f64 {
    sigma_l_r / ((l_o - l_dark) * omega_r_sr * cos_theta_i)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The forward equation and the reduction are inverses (hand values: L_o − L_dark = 200,
    /// Ω_r = 10⁻³ sr, θi = 60° so cos θi = ½, f = 0.4 sr⁻¹ → L_r − L_dark = 0.04).
    #[test]
    fn forward_and_reduction_are_inverse_and_sigma_scales_like_f() {
        let (l_o, l_dark, omega) = (205.0, 5.0, 1e-3);
        let above = eq1_signal(0.4, l_o - l_dark, omega, 0.5);
        assert!((above - 0.04).abs() < 1e-15, "{above}");
        let f = reduce_eq1(l_dark + above, l_o, l_dark, omega, 60.0).unwrap();
        assert!((f - 0.4).abs() < 1e-12, "{f}");
        // σ_L = 0.004 (a tenth of the signal) is a tenth of f.
        let s = eq1_sigma(0.004, l_o, l_dark, omega, 0.5);
        assert!((s - 0.04).abs() < 1e-15, "{s}");
    }
}
