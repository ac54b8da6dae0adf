//! Shadowing/masking functions G(ωi, ωr).
//!
//! All take the [`LocalAngles`] of the geometry; cosines are with respect to the mean surface
//! normal (θi, θr, α) or the half vector (θ0 = ∠(ωi, h) = ∠(ωr, h)).

use crate::distribution::Distribution;
use crate::geometry::LocalAngles;
use core::f64::consts::PI;

/// The shadowing/masking functions offered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum Shadowing {
    /// Torrance–Sparrow V-cavity (classic Cook–Torrance), [`v_cavity`]. Independent of m.
    VCavity,
    /// Height-correlated Smith with the Beckmann Λ, [`smith_lambda_beckmann`]; only with
    /// Beckmann lobes ([`Shadowing::compatible_with`]).
    SmithBeckmann,
    /// Height-correlated Smith with the GGX Λ, [`smith_lambda_ggx`]; only with GGX lobes
    /// ([`Shadowing::compatible_with`]).
    SmithGgx,
    /// G = 1 (no shadowing), for comparison.
    Unity,
}

impl Shadowing {
    /// Every shadowing function, for iteration.
    pub const ALL: [Shadowing; 4] = [
        Shadowing::VCavity,
        Shadowing::SmithBeckmann,
        Shadowing::SmithGgx,
        Shadowing::Unity,
    ];

    /// A short stable name.
    pub fn name(&self) -> &'static str {
        match self {
            Self::VCavity => "v-cavity",
            Self::SmithBeckmann => "smith-beckmann",
            Self::SmithGgx => "smith-ggx",
            Self::Unity => "unity",
        }
    }

    /// The shadowing function called `name` (as returned by [`Shadowing::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|g| g.name() == name)
    }

    /// The distribution whose slope statistics this G is derived from, if any: Smith's G is
    /// built from one distribution's Λ (Walter et al. 2007 Eqs. 27 and 34; Heitz 2014 §5), so
    /// Smith-Beckmann belongs to [`Distribution::Beckmann`] and Smith-GGX to
    /// [`Distribution::Ggx`]. The V-cavity (a geometric construction, Torrance & Sparrow
    /// 1967) and G = 1 assume no distribution.
    pub fn derived_for(&self) -> Option<Distribution> {
        match self {
            Self::SmithBeckmann => Some(Distribution::Beckmann),
            Self::SmithGgx => Some(Distribution::Ggx),
            Self::VCavity | Self::Unity => None,
        }
    }

    /// Whether this G may be used with distribution `d`: a Smith G only with its own
    /// distribution ([`Shadowing::derived_for`]). With any other D (the paper's exponential,
    /// SCATMECH's, or the other Smith's) Smith's Λ is not that surface's, the projected-area
    /// identity ∫ G1(ω, h) ⟨ω·h⟩ D(h) dh = cos θ it rests on (Heitz 2014 Eq. 2) fails, and
    /// for the paper's exponential, which is no slope density at all
    /// ([`crate::distribution::paper_exponential`]), no Smith Λ exists. The model refuses
    /// such combinations ([`crate::BrdfError::IncompatibleShadowing`]).
    pub fn compatible_with(&self, d: Distribution) -> bool {
        self.derived_for().is_none_or(|own| own == d)
    }

    /// G for the geometry `a` and roughness `m` (the lobe's m; unused by the V-cavity).
    pub fn g(&self, a: &LocalAngles, m: f64) -> f64 {
        match self {
            Self::VCavity => v_cavity(a.cos_i, a.cos_r, a.cos_alpha, a.cos_theta0),
            Self::SmithBeckmann => smith_height_correlated(
                smith_lambda_beckmann(a.sin_i, a.cos_i, m),
                smith_lambda_beckmann(a.sin_r, a.cos_r, m),
            ),
            Self::SmithGgx => smith_height_correlated(
                smith_lambda_ggx(a.sin_i, a.cos_i, m),
                smith_lambda_ggx(a.sin_r, a.cos_r, m),
            ),
            Self::Unity => 1.0,
        }
    }

    /// G and ∂G/∂m for the geometry `a` and roughness `m`, for the analytic Jacobian of a
    /// fit. G is bit-for-bit [`Shadowing::g`]. The V-cavity and G = 1 do not depend on m
    /// (∂G/∂m = 0); for the height-correlated Smith G2 = 1/(1 + Λi + Λr),
    /// ∂G2/∂m = −G2² (∂Λi/∂m + ∂Λr/∂m) ([`smith_lambda_beckmann_dm`],
    /// [`smith_lambda_ggx_dm`]).
    #[inline]
    pub fn g_and_dm(&self, a: &LocalAngles, m: f64) -> (f64, f64) {
        let g = self.g(a, m);
        let dg = match self {
            Self::VCavity | Self::Unity => 0.0,
            Self::SmithBeckmann => {
                -g * g
                    * (smith_lambda_beckmann_dm(a.sin_i, a.cos_i, m)
                        + smith_lambda_beckmann_dm(a.sin_r, a.cos_r, m))
            }
            Self::SmithGgx => {
                -g * g
                    * (smith_lambda_ggx_dm(a.sin_i, a.cos_i, m)
                        + smith_lambda_ggx_dm(a.sin_r, a.cos_r, m))
            }
        };
        (g, dg)
    }
}

/// Torrance–Sparrow V-cavity shadowing/masking (Torrance & Sparrow 1967; Cook & Torrance
/// 1982, Eq. 4; Walter et al. 2007 Eq. 22 discusses it):
///
/// ```text
/// G = min(1, 2 cos α cos θi / cos θ0, 2 cos α cos θr / cos θ0)
/// ```
///
/// with cos α = n·h, cos θi = n·ωi, cos θr = n·ωr and cos θ0 = ωi·h = ωr·h.
pub fn v_cavity(cos_i: f64, cos_r: f64, cos_alpha: f64, cos_theta0: f64) -> f64 {
    let k = 2.0 * cos_alpha / cos_theta0;
    1.0_f64.min(k * cos_i).min(k * cos_r).max(0.0)
}

/// Smith's Λ for the Beckmann distribution (Walter et al. 2007, Eq. 27 and the text after it;
/// Heitz 2014, "Understanding the masking-shadowing function", Eq. 72), exact erf form:
///
/// ```text
/// a = 1 / (m tan θ),   Λ(a) = (erf(a) − 1)/2 + exp(−a²) / (2a√π)
///                          = (exp(−a²)/(a√π) − erfc(a)) / 2
/// ```
///
/// The erfc form is used to avoid the cancellation of erf(a) − 1 at large a. Λ = 0 at normal
/// incidence (a = ∞).
pub fn smith_lambda_beckmann(sin_theta: f64, cos_theta: f64, m: f64) -> f64 {
    if sin_theta <= 0.0 {
        return 0.0;
    }
    let a = cos_theta / (m * sin_theta);
    0.5 * ((-a * a).exp() / (a * PI.sqrt()) - libm::erfc(a))
}

/// ∂Λ/∂m of the Beckmann Λ ([`smith_lambda_beckmann`]). With a = 1/(m tan θ):
///
/// ```text
/// dΛ/da = −exp(−a²) / (2√π a²)   (the erfc and exp terms' derivatives cancel but one),
/// da/dm = −a/m,   so   ∂Λ/∂m = exp(−a²) / (2√π a m) = exp(−a²) tan θ / (2√π),
/// ```
///
/// the last form (a m = 1/tan θ) finite for every m, also where a underflows (m → ∞, where
/// ∂Λ/∂m → tan θ/(2√π)). 0 at normal incidence (Λ ≡ 0 there).
pub fn smith_lambda_beckmann_dm(sin_theta: f64, cos_theta: f64, m: f64) -> f64 {
    if sin_theta <= 0.0 {
        return 0.0;
    }
    let a = cos_theta / (m * sin_theta);
    (-a * a).exp() * (sin_theta / cos_theta) / (2.0 * PI.sqrt())
}

/// Smith's Λ for GGX (Walter et al. 2007, Eq. 34 in Λ form; Heitz 2014, Eq. 72):
///
/// ```text
/// Λ(θ) = (−1 + √(1 + m² tan²θ)) / 2
/// ```
///
/// Where t = m tan θ is so large that t² overflows (t > 1.3e154) Λ = t/2 to the last bit.
pub fn smith_lambda_ggx(sin_theta: f64, cos_theta: f64, m: f64) -> f64 {
    if sin_theta <= 0.0 {
        return 0.0;
    }
    let t = m * sin_theta / cos_theta;
    let t2 = t * t;
    if t2.is_infinite() {
        return 0.5 * t;
    }
    // (√(1 + t²) − 1)/2 = t² / (2(√(1 + t²) + 1)), free of cancellation at small t.
    t2 / (2.0 * ((1.0 + t2).sqrt() + 1.0))
}

/// ∂Λ/∂m of the GGX Λ ([`smith_lambda_ggx`]). With t = m tan θ, Λ = (√(1 + t²) − 1)/2:
///
/// ```text
/// ∂Λ/∂m = (t / (2√(1 + t²))) · tan θ = t² / (2m √(1 + t²)),
/// ```
///
/// → tan θ/2 where t² overflows (t/√(1 + t²) = 1 in f64 there).
pub fn smith_lambda_ggx_dm(sin_theta: f64, cos_theta: f64, m: f64) -> f64 {
    if sin_theta <= 0.0 {
        return 0.0;
    }
    let tan = sin_theta / cos_theta;
    let t = m * tan;
    let t2 = t * t;
    if t2.is_infinite() {
        return 0.5 * tan;
    }
    0.5 * t * tan / (1.0 + t2).sqrt()
}

/// Height-correlated Smith masking-shadowing (Heitz 2014, Eq. 99; Walter et al. 2007 note
/// after Eq. 23):
///
/// ```text
/// G2(ωi, ωr) = 1 / (1 + Λ(ωi) + Λ(ωr))
/// ```
///
/// (the χ⁺(ω·h) factors are 1 for reflection, where ωi·h = ωr·h = cos θ0 > 0).
pub fn smith_height_correlated(lambda_i: f64, lambda_r: f64) -> f64 {
    1.0 / (1.0 + lambda_i + lambda_r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beckmann_lambda_hand_value() {
        // a = 1: Λ = (erf(1) − 1)/2 + e^{−1}/(2√π) = (0.8427007929 − 1)/2 + 0.1037768
        //         = −0.0786496 + 0.1037768 = 0.0251272 (erf(1) from tables).
        let m = 1.0;
        let theta = f64::to_radians(45.0); // tan θ = 1 → a = 1
        let l = smith_lambda_beckmann(theta.sin(), theta.cos(), m);
        let erf1 = 0.842_700_792_949_715;
        let expected = (erf1 - 1.0) / 2.0 + (-1.0_f64).exp() / (2.0 * PI.sqrt());
        assert!((l - expected).abs() < 1e-15, "{l} vs {expected}");
        assert!((l - 0.025_127_2).abs() < 1e-7);
    }

    #[test]
    fn ggx_lambda_hand_value() {
        // m tan θ = 0.75 → √(1 + 0.5625) = 1.25 → Λ = 0.125.
        let theta = f64::atan(1.5);
        let l = smith_lambda_ggx(theta.sin(), theta.cos(), 0.5);
        assert!((l - 0.125).abs() < 1e-15);
    }

    #[test]
    fn v_cavity_is_one_near_normal_and_falls_at_grazing() {
        assert_eq!(v_cavity(1.0, 1.0, 1.0, 1.0), 1.0);
        // In plane θi = 80°, θr = 80° forward: α = 0, θ0 = 80° → 2·1·cos80/cos80 = 2 → 1.
        let c = f64::to_radians(80.0).cos();
        assert_eq!(v_cavity(c, c, 1.0, c), 1.0);
        // θi = 80°, θr = 0°: α = 40°, θ0 = 40° → 2 cos40 cos80 / cos40 = 2 cos 80° = 0.347.
        let g = v_cavity(
            c,
            1.0,
            f64::to_radians(40.0).cos(),
            f64::to_radians(40.0).cos(),
        );
        assert!((g - 2.0 * c).abs() < 1e-15);
    }
}
