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
