//! The spectral coherent-specular term (beyond the paper).
//!
//! A surface with Gaussian height statistics of rms height σ reflects a fraction
//!
//! ```text
//! DW = exp(−(4π σ cos θi / λ)²)            (Debye–Waller / Rayleigh factor;
//!                                           Beckmann & Spizzichino 1963, ch. 5)
//! ```
//!
//! of its Fresnel reflectance coherently, into the mirror direction. Because DW grows with λ,
//! the near-specular BRDF grows with wavelength while the wide-angle BRDF barely changes — the
//! trend the paper reports (its finding 4).
//!
//! **The incoherent part.** Kirchhoff scattering from a Gaussian surface depends on the pair of
//! directions through the Rayleigh roughness parameter
//!
//! ```text
//! g(θi, θr) = (2π σ (cos θi + cos θr) / λ)²   (Beckmann & Spizzichino 1963, ch. 5;
//!                                              Ogilvy 1991, ch. 4; He et al. 1991)
//! ```
//!
//! (σ times the change of the wave vector's normal component): the coherent field is
//! attenuated by exp(−g/2), so the diffusely scattered intensity carries 1 − exp(−g), which
//! tends to 1 for g ≫ 1, the geometric-optics (facet) limit. The model therefore scales its
//! microfacet lobes by ([`incoherent_fraction`])
//!
//! ```text
//! 1 − exp(−g(θi, θr)),
//! ```
//!
//! which is symmetric in θi and θr, so the incoherent part stays reciprocal. In the mirror
//! direction (θr = θi) g = (4π σ cos θi/λ)² and 1 − exp(−g) = 1 − DW: the spike and the lobe
//! share the specular reflectance there exactly. (Scaling the lobe by 1 − DW(θi), from θi
//! alone, would break reciprocity: exchanging source and detector would change the lobe.)
//! Away from the mirror direction the lobe keeps what g says, so energy is kept only to the
//! extent that the lobe's weight lies where cos θr ≈ cos θi (a narrow lobe); the directional
//! albedo is ρd + ∫ (1 − e^{−g}) f_lobe cos θr dω + DW ρ F(θi).
//!
//! A delta function cannot be measured; the instrument sees it spread over its angular
//! resolution. We model the spike as a normalized Gaussian in the angle β between ωr and the
//! specular direction ωs, of standard deviation w (the angular resolution):
//!
//! ```text
//! f_coh(ωr) = ρ · F(θi) · DW · g(β) / cos θr,
//! g(β) = exp(−β² / (2w²)) / N(w),   N(w) = 2π ∫_0^∞ exp(−β²/(2w²)) sin β dβ = 2π √2 w D(w/√2)
//! ```
//!
//! with D the Dawson integral, so that ∫ f_coh cos θr dω = ρ F DW (exactly, up to the part
//! of the Gaussian that falls below the horizon for near-grazing incidence, which is lost).
//! ρ is the model's total specular weight (ρs, or ρs1 + ρs2 for two lobes); the spike carries
//! the polarization of mirror reflection, F = R_s(θi) or R_p(θi).

use crate::error::{self, BrdfError};
use crate::geometry::{Vec3, specular_direction};
use core::f64::consts::{PI, SQRT_2};

/// Largest accepted angular resolution (standard deviation of the spike), degrees.
pub const MAX_RESOLUTION_DEG: f64 = 10.0;

/// Parameters of the coherent-specular term.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct CoherentSpecular {
    /// rms surface height σ in nm (≥ 0); see [`rms_height_from_ra`].
    pub rms_height_nm: f64,
    /// Angular resolution of the instrument in degrees: the standard deviation w of the
    /// Gaussian spike, in (0, 10]. The paper's goniometer: 2′ = 1/30°.
    pub resolution_deg: f64,
}

impl CoherentSpecular {
    /// Check the parameters.
    pub fn validate(&self) -> Result<(), BrdfError> {
        error::non_negative("rms_height_nm", self.rms_height_nm)?;
        let w = error::positive("resolution_deg", self.resolution_deg)?;
        if w > MAX_RESOLUTION_DEG {
            return Err(BrdfError::InvalidParameter {
                name: "resolution_deg",
                requirement: "<= 10",
                value: w,
            });
        }
        Ok(())
    }

    /// DW for this surface at `cos_theta_i` and `lambda_nm`.
    pub fn debye_waller(&self, cos_theta_i: f64, lambda_nm: f64) -> f64 {
        debye_waller(self.rms_height_nm, cos_theta_i, lambda_nm)
    }

    /// 1 − exp(−g(θi, θr)) for this surface ([`incoherent_fraction`]): the factor of the
    /// microfacet lobes.
    pub fn incoherent_fraction(&self, cos_theta_i: f64, cos_theta_r: f64, lambda_nm: f64) -> f64 {
        incoherent_fraction(self.rms_height_nm, cos_theta_i, cos_theta_r, lambda_nm)
    }

    /// g(β) / cos θr for the pair (ωi, ωr): the angular factor of f_coh.
    pub fn angular_factor(&self, wi: Vec3, wr: Vec3) -> f64 {
        let w = self.resolution_deg.to_radians();
        spike_kernel(angle_to_specular(wi, wr), w) / wr.z
    }
}

/// The Debye–Waller factor exp(−(4π σ cos θi / λ)²) (Beckmann & Spizzichino 1963): the
/// fraction of the specular reflectance reflected coherently by a Gaussian surface of rms
/// height σ. σ and λ in the same unit (nm).
pub fn debye_waller(rms_height_nm: f64, cos_theta_i: f64, lambda_nm: f64) -> f64 {
    let g = 4.0 * PI * rms_height_nm * cos_theta_i / lambda_nm;
    (-g * g).exp()
}

/// The Rayleigh roughness parameter g = (2π σ (cos θi + cos θr) / λ)² of a Gaussian surface
/// of rms height σ for the pair of directions (θi, θr) (Beckmann & Spizzichino 1963, ch. 5;
/// Ogilvy 1991, ch. 4; He, Torrance, Sillion & Greenberg 1991). Symmetric in θi, θr; in the
/// mirror direction g = (4π σ cos θi / λ)², the exponent of [`debye_waller`]. σ and λ in nm.
pub fn roughness_parameter(
    rms_height_nm: f64,
    cos_theta_i: f64,
    cos_theta_r: f64,
    lambda_nm: f64,
) -> f64 {
    let q = 2.0 * PI * rms_height_nm * (cos_theta_i + cos_theta_r) / lambda_nm;
    q * q
}

/// The fraction 1 − exp(−g) of the microfacet lobes that is scattered incoherently, with g the
/// two-angle [`roughness_parameter`] (see the module docs): reciprocal, and 1 − DW(θi) in the
/// mirror direction. Computed as −expm1(−g), accurate for a smooth surface (g → 0).
pub fn incoherent_fraction(
    rms_height_nm: f64,
    cos_theta_i: f64,
    cos_theta_r: f64,
    lambda_nm: f64,
) -> f64 {
    -libm::expm1(-roughness_parameter(
        rms_height_nm,
        cos_theta_i,
        cos_theta_r,
        lambda_nm,
    ))
}

/// ∂/∂σ of [`incoherent_fraction`]: with k = 2π (cos θi + cos θr)/λ and g = (kσ)²,
/// ∂(1 − e^{−g})/∂σ = e^{−g} ∂g/∂σ = 2 k² σ e^{−g} (0 at σ = 0).
pub fn incoherent_fraction_dsigma(
    rms_height_nm: f64,
    cos_theta_i: f64,
    cos_theta_r: f64,
    lambda_nm: f64,
) -> f64 {
    let k = 2.0 * PI * (cos_theta_i + cos_theta_r) / lambda_nm;
    let q = k * rms_height_nm;
    2.0 * k * q * (-q * q).exp()
}

/// rms height σ of a Gaussian surface from its arithmetic mean roughness Ra:
/// Ra = σ √(2/π), so σ = √(π/2) Ra ≈ 1.2533 Ra. (E.g. sample 4#, Ra = 89 nm → σ = 111.5 nm.)
pub fn rms_height_from_ra(ra_nm: f64) -> f64 {
    (PI / 2.0).sqrt() * ra_nm
}

/// The angle β between ωr and the mirror direction of ωi, as 2 asin(|ωr − ωs|/2), which is
/// accurate for small β (unlike acos of the dot product).
pub fn angle_to_specular(wi: Vec3, wr: Vec3) -> f64 {
    let d = (wr - specular_direction(wi)).norm();
    2.0 * (0.5 * d).min(1.0).asin()
}

/// Dawson's integral D(x) = e^{−x²} ∫_0^x e^{t²} dt by its Maclaurin series
/// D(x) = Σ_k (−1)^k 2^k x^{2k+1} / (2k+1)!! (Abramowitz & Stegun 7.1.17 via 7.1.3), for
/// |x| ≤ 0.2 (enough for w ≤ 10°, x = w/√2 ≤ 0.124), where 12 terms reach 1e-17.
pub fn dawson_small(x: f64) -> f64 {
    let x2 = x * x;
    let mut term = x;
    let mut sum = x;
    for k in 1..12 {
        term *= -2.0 * x2 / f64::from(2 * k + 1);
        sum += term;
    }
    sum
}

/// N(w) = 2π ∫_0^∞ exp(−β²/(2w²)) sin β dβ = 2π √2 w D(w/√2) ≈ 2π w² (1 − w²/3): the solid
/// angle normalization of the Gaussian spike of standard deviation `width_rad` (the tail
/// beyond β = π is below 1e-60 for w ≤ 10°).
pub fn spike_normalization(width_rad: f64) -> f64 {
    2.0 * PI * SQRT_2 * width_rad * dawson_small(width_rad / SQRT_2)
}

/// The normalized spike g(β) = exp(−β²/(2w²)) / N(w), with ∫_sphere g dω = 1.
pub fn spike_kernel(beta_rad: f64, width_rad: f64) -> f64 {
    let q = beta_rad / width_rad;
    (-0.5 * q * q).exp() / spike_normalization(width_rad)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dawson_matches_tabulated_value() {
        // A&S Table 7.5: D(0.1) = 0.099335992397852 (e^{−x²}∫e^{t²}).
        assert!((dawson_small(0.1) - 0.099_335_992_397_852).abs() < 1e-15);
    }

    #[test]
    fn debye_waller_hand_value() {
        // σ = 100 nm, θi = 60° (cos = 0.5), λ = 1000 nm → g = 4π·100·0.5/1000 = 0.2π,
        // DW = exp(−0.04π²) = exp(−0.394784) = 0.673825.
        let dw = debye_waller(100.0, 0.5, 1000.0);
        assert!((dw - (-0.04 * PI * PI).exp()).abs() < 1e-15);
        assert!((dw - 0.673_825).abs() < 1e-6);
    }

    #[test]
    fn incoherent_fraction_hand_value() {
        // σ = 100 nm, λ = 1500 nm, cos θi = 0.5, cos θr = 1: g = (2π·100·1.5/1500)² = (0.2π)²
        // = 0.3947842, 1 − e^{−g} = 0.3261745; symmetric; 1 − DW in the mirror direction.
        let g = roughness_parameter(100.0, 0.5, 1.0, 1500.0);
        assert!((g - 0.04 * PI * PI).abs() < 1e-15);
        let f = incoherent_fraction(100.0, 0.5, 1.0, 1500.0);
        assert!((f - 0.326_174_5).abs() < 1e-7, "{f}");
        assert_eq!(f, incoherent_fraction(100.0, 1.0, 0.5, 1500.0));
        let mirror = incoherent_fraction(100.0, 0.5, 0.5, 1000.0);
        assert!((mirror - (1.0 - debye_waller(100.0, 0.5, 1000.0))).abs() < 1e-15);
        // A smooth surface: 1 − e^{−g} ≈ g without cancellation.
        let tiny = incoherent_fraction(1e-6, 1.0, 1.0, 1000.0);
        let g = (4.0 * PI * 1e-9_f64).powi(2);
        assert!((tiny / g - 1.0).abs() < 1e-12);
        // ∂/∂σ by a central difference.
        let h = 1e-4;
        let fd = (incoherent_fraction(100.0 + h, 0.5, 0.8, 1500.0)
            - incoherent_fraction(100.0 - h, 0.5, 0.8, 1500.0))
            / (2.0 * h);
        let d = incoherent_fraction_dsigma(100.0, 0.5, 0.8, 1500.0);
        assert!((d / fd - 1.0).abs() < 1e-7, "{d} vs {fd}");
    }

    #[test]
    fn rejects_bad_parameters() {
        let ok = CoherentSpecular {
            rms_height_nm: 100.0,
            resolution_deg: 1.0 / 30.0,
        };
        assert!(ok.validate().is_ok());
        for (s, w) in [(-1.0, 1.0), (1.0, 0.0), (1.0, 11.0), (f64::NAN, 1.0)] {
            let c = CoherentSpecular {
                rms_height_nm: s,
                resolution_deg: w,
            };
            assert!(c.validate().is_err());
        }
    }
}
