//! Facet-normal distributions D(α; m), each normalized so that
//!
//! ```text
//! ∫_hemisphere D(α) cos α dω = 2π ∫_0^{π/2} D(α) cos α sin α dα = 1,
//! ```
//!
//! i.e. the projected facet area per unit macroscopic area is 1. α is the angle between the
//! facet normal (the half vector h) and the mean surface normal; D is zero for α outside
//! \[0, π/2) (the paper's χ\[0,π/2\](α)).
//!
//! Each distribution of "slope form" is D(α) = P(tan α) / cos⁴α, where P is a probability
//! density of the facet slope vector over the plane (∫ P(t) 2πt dt = 1); the sec⁴α is the
//! Jacobian from slope space to solid angle. The paper's exponential form is the exception;
//! see [`paper_exponential`].
//!
//! The functions take t² = tan²α (with 1/cos⁴α = (1 + t²)²) rather than α: the model gets t²
//! directly from the half vector, without a square root or an inverse trigonometric function,
//! and accurately at both ends of the range. [`Distribution::d`] is the form in radians.

use crate::elementary::exp;
use core::f64::consts::PI;

/// The facet-normal distributions offered. New variants can be added without touching
/// callers, who go through [`Distribution::d`] / [`Distribution::d_tan2`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum Distribution {
    /// Beckmann–Spizzichino (Gaussian slopes), [`beckmann`]. m = rms slope.
    Beckmann,
    /// The paper's "exponential" distribution c/(π(4 tan²α + m²)), [`paper_exponential`].
    PaperExponential,
    /// NIST SCATMECH's exponential slope distribution, [`scatmech_exponential`]. m = rms slope.
    ScatmechExponential,
    /// GGX / Trowbridge–Reitz (Walter et al. 2007), [`ggx`]. m = the width parameter α_g.
    Ggx,
}

impl Distribution {
    /// Every distribution, for iteration in tests, benchmarks and user interfaces.
    pub const ALL: [Distribution; 4] = [
        Distribution::Beckmann,
        Distribution::PaperExponential,
        Distribution::ScatmechExponential,
        Distribution::Ggx,
    ];

    /// A short stable name (`"beckmann"`, `"paper-exponential"`, …).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Beckmann => "beckmann",
            Self::PaperExponential => "paper-exponential",
            Self::ScatmechExponential => "scatmech-exponential",
            Self::Ggx => "ggx",
        }
    }

    /// The distribution called `name` (as returned by [`Distribution::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|d| d.name() == name)
    }

    /// D(α; m) for α in radians; 0 outside [0, π/2). `m` must be finite and > 0 (the model
    /// validates it; here a non-positive `m` gives NaN or 0, never a panic).
    pub fn d(&self, alpha_rad: f64, m: f64) -> f64 {
        if !(0.0..PI / 2.0).contains(&alpha_rad) {
            return 0.0;
        }
        let t = alpha_rad.tan();
        self.d_tan2(t * t, m)
    }

    /// D(α; m) from t² = tan²α ≥ 0 (α ∈ [0, π/2)).
    pub fn d_tan2(&self, tan2_alpha: f64, m: f64) -> f64 {
        Prepared::new(*self, m).d_tan2(tan2_alpha)
    }
}

/// Below this m, Beckmann and SCATMECH's exponential are evaluated in log form
/// ([`Prepared`]): their leading constant 1/(πm²) overflows for m < ~1e-154.
pub const NARROW_M: f64 = 1e-100;

/// Above this m, GGX and the paper's exponential are evaluated in their scaled forms
/// ([`Prepared`]): m² (and c(m) ~ m²) overflow for m > ~1e154, and the scaled forms' ∂ ln D/∂m
/// is free of the cancellation of the plain ones at m ≫ tan α.
pub const WIDE_M: f64 = 1e3;

/// How [`Prepared::d_tan2`] evaluates a distribution: the plain form, or for extreme m an
/// algebraically equal form whose constants neither overflow nor underflow (so that the
/// limits m → 0 and m → ∞ come out as the finite values they are, not 0·∞).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Form {
    /// k0 exp(−k1 t²) sec⁴α, k0 = 1/(πm²), k1 = 1/m².
    Beckmann,
    /// exp(k0 − k1 t²) sec⁴α, k0 = −ln(πm²), k1 = 1/m² (m < [`NARROW_M`]).
    BeckmannNarrow,
    /// k0 / (4t² + k1), k0 = c(m)/π, k1 = m².
    PaperExponential,
    /// k0 / (k2 t² + 1), k0 = ĉ(m)/π with ĉ = c/m² ([`paper_exponential_c_over_m2`]),
    /// k2 = 4/m² (m > [`WIDE_M`]).
    PaperExponentialWide,
    /// k0 exp(−k1 t) sec⁴α, k0 = 3/(πm²), k1 = √6/m.
    ScatmechExponential,
    /// exp(k0 − k1 t) sec⁴α, k0 = ln(3/(πm²)), k1 = √6/m (m < [`NARROW_M`]).
    ScatmechExponentialNarrow,
    /// k0 (sec²α / (k1 + t²))², k0 = m²/π, k1 = m².
    Ggx,
    /// k0 (sec²α / (k1 + k2 t²))², k0 = 1/π, k1 = m, k2 = 1/m (m > [`WIDE_M`]):
    /// m²/(m² + t²)² = 1/(m + t²/m)².
    GgxWide,
}

/// A distribution with its m-dependent constants precomputed, for evaluating D many times at
/// one m (a model keeps one per lobe). `Prepared::new(d, m).d_tan2(t²)` is D(α; m) of
/// [`beckmann`], [`paper_exponential`], [`scatmech_exponential`] or [`ggx`], for every finite
/// m > 0: at extreme m ([`NARROW_M`], [`WIDE_M`]) in a form whose constants stay finite, so
/// that D tends to its limit — 0 away from α = 0 for m → 0 (the paper's exponential only
/// logarithmically, c(m) ~ 4/ln(4/m²)); 0 for m → ∞ (Beckmann, SCATMECH, GGX:
/// sec⁴α/(πm²)·{1, 3, 1}), except the paper's exponential, which tends to the uniform 1/π
/// (c(m) → m²). At α = 0 for m → 0 D overflows, as the delta function it tends to must.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prepared {
    form: Form,
    /// The leading constant of each form (see [`Form`]).
    k0: f64,
    /// The width constant of each form.
    k1: f64,
    /// The t² coefficient of the wide forms (unused otherwise).
    k2: f64,
}

impl Prepared {
    /// Precompute the constants of `distribution` at roughness `m`.
    pub fn new(distribution: Distribution, m: f64) -> Self {
        let m2 = m * m;
        let (form, k0, k1, k2) = match distribution {
            Distribution::Beckmann if m < NARROW_M => {
                (Form::BeckmannNarrow, -PI.ln() - 2.0 * m.ln(), 1.0 / m2, 0.0)
            }
            Distribution::Beckmann => (Form::Beckmann, 1.0 / (PI * m2), 1.0 / m2, 0.0),
            Distribution::PaperExponential if m > WIDE_M => {
                let y = (2.0 / m) * (2.0 / m);
                (
                    Form::PaperExponentialWide,
                    paper_exponential_c_over_m2(m) / PI,
                    1.0,
                    y,
                )
            }
            Distribution::PaperExponential => {
                (Form::PaperExponential, paper_exponential_c(m) / PI, m2, 4.0)
            }
            Distribution::ScatmechExponential if m < NARROW_M => (
                Form::ScatmechExponentialNarrow,
                (3.0 / PI).ln() - 2.0 * m.ln(),
                6.0_f64.sqrt() / m,
                0.0,
            ),
            Distribution::ScatmechExponential => (
                Form::ScatmechExponential,
                3.0 / (PI * m2),
                6.0_f64.sqrt() / m,
                0.0,
            ),
            Distribution::Ggx if m > WIDE_M => (Form::GgxWide, 1.0 / PI, m, 1.0 / m),
            Distribution::Ggx => (Form::Ggx, m2 / PI, m2, 0.0),
        };
        Self { form, k0, k1, k2 }
    }

    /// D from t² = tan²α, with sec⁴α = (1 + t²)².
    #[inline]
    pub fn d_tan2(&self, t2: f64) -> f64 {
        let (k0, k1, k2) = (self.k0, self.k1, self.k2);
        let sec2 = 1.0 + t2;
        match self.form {
            // exp(−t²/m²) sec⁴α / (π m²)
            Form::Beckmann => k0 * exp(-t2 * k1) * (sec2 * sec2),
            Form::BeckmannNarrow => exp(k0 - t2 * k1) * (sec2 * sec2),
            // (c/π) / (4t² + m²)
            Form::PaperExponential => k0 / (4.0 * t2 + k1),
            // (ĉ/π) / (4t²/m² + 1)
            Form::PaperExponentialWide => k0 / (k2 * t2 + k1),
            // (3/(π m²)) exp(−√6 t / m) sec⁴α
            Form::ScatmechExponential => k0 * exp(-k1 * t2.sqrt()) * (sec2 * sec2),
            Form::ScatmechExponentialNarrow => exp(k0 - k1 * t2.sqrt()) * (sec2 * sec2),
            // (m²/π) (sec²α / (m² + t²))²
            Form::Ggx => {
                let r = sec2 / (k1 + t2);
                k0 * r * r
            }
            // (1/π) (sec²α / (m + t²/m))²
            Form::GgxWide => {
                let r = sec2 / (k1 + k2 * t2);
                k0 * r * r
            }
        }
    }

    /// The constants of ∂ ln D/∂m at roughness `m` (the `m` this was prepared with), for
    /// the analytic Jacobian of a fit ([`PreparedDm::dln_d_dm`]).
    pub fn dm(&self, m: f64) -> PreparedDm {
        let c = match self.form {
            Form::PaperExponential => paper_exponential_dln_c_dm(m),
            Form::PaperExponentialWide => paper_exponential_dln_c_over_m2_dm(m),
            _ => 0.0,
        };
        PreparedDm {
            form: self.form,
            m,
            inv_m: 1.0 / m,
            k1: self.k1,
            k2: self.k2,
            dln_c: c,
        }
    }
}

/// The per-m constants of ∂ ln D(α; m)/∂m for one distribution ([`Prepared::dm`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreparedDm {
    form: Form,
    m: f64,
    inv_m: f64,
    /// The width constant of [`Prepared`].
    k1: f64,
    /// The t² coefficient of [`Prepared`]'s wide forms.
    k2: f64,
    /// d ln c/dm of the paper's exponential ([`paper_exponential_dln_c_dm`]), or d ln ĉ/dm
    /// in its wide form ([`paper_exponential_dln_c_over_m2_dm`]).
    dln_c: f64,
}

impl PreparedDm {
    /// ∂ ln D/∂m at t² = tan²α, so that ∂D/∂m = D · this (finite wherever D is; where D
    /// underflows to 0 at extreme m this stays finite too, so that D · this is 0):
    ///
    /// * Beckmann ([`beckmann`]): ln D = −t²/m² − 2 ln m + const, so 2(t²/m² − 1)/m;
    /// * the paper's exponential ([`paper_exponential`]): ln D = ln c(m) − ln(4t² + m²) +
    ///   const, so c′/c − 2m/(4t² + m²) ([`paper_exponential_dln_c_dm`]); in the wide form
    ///   ln D = ln ĉ(m) − ln(1 + u) + const with u = 4t²/m², so (ln ĉ)′ + (2/m) u/(1 + u)
    ///   ([`paper_exponential_dln_c_over_m2_dm`]);
    /// * SCATMECH exponential ([`scatmech_exponential`]): ln D = −2 ln m − √6 t/m + const,
    ///   so (√6 t/m − 2)/m;
    /// * GGX ([`ggx`]): ln D = 2 ln m − 2 ln(m² + t²) + const, so 2/m − 4m/(m² + t²); in the
    ///   wide form with v = t²/m² the same as −2(1 − v)/(m(1 + v)).
    #[inline]
    pub fn dln_d_dm(&self, t2: f64) -> f64 {
        let m = self.m;
        match self.form {
            // k1 = 1/m²; clamped so that an overflow (D = 0 there) stays finite.
            Form::Beckmann | Form::BeckmannNarrow => {
                (2.0 * (t2 * self.k1 - 1.0) * self.inv_m).clamp(-f64::MAX, f64::MAX)
            }
            // k1 = m².
            Form::PaperExponential => self.dln_c - 2.0 * m / (4.0 * t2 + self.k1),
            // k2 = 4/m².
            Form::PaperExponentialWide => {
                let u = self.k2 * t2;
                self.dln_c + 2.0 * self.inv_m * (u / (1.0 + u))
            }
            // k1 = √6/m.
            Form::ScatmechExponential | Form::ScatmechExponentialNarrow => {
                ((self.k1 * t2.sqrt() - 2.0) * self.inv_m).clamp(-f64::MAX, f64::MAX)
            }
            // k1 = m².
            Form::Ggx => 2.0 * self.inv_m - 4.0 * m / (self.k1 + t2),
            // k2 = 1/m.
            Form::GgxWide => {
                let v = t2 * self.k2 * self.k2;
                -2.0 * (1.0 - v) / (m * (1.0 + v))
            }
        }
    }
}

/// Beckmann distribution (Beckmann & Spizzichino 1963; Walter et al. 2007 Eq. 25):
///
/// ```text
/// D(α) = exp(−tan²α / m²) / (π m² cos⁴α)
/// ```
///
/// The paper prints P(x) = exp(−x²/m²)/(π m²) with x = tan²α, which would make the exponent
/// tan⁴α; that is a typographical slip — the standard form, used here, has x = tan α (a
/// Gaussian density of the slope vector, P(t) = exp(−t²/m²)/(π m²), times the sec⁴α
/// Jacobian). m is the rms slope: ⟨tan²α⟩ = m². Computed as exp(−t²/m²) (1 + t²)² / (π m²).
pub fn beckmann(tan2_alpha: f64, m: f64) -> f64 {
    Prepared::new(Distribution::Beckmann, m).d_tan2(tan2_alpha)
}

/// The normalization constant c(m) of the paper's exponential distribution
/// [`paper_exponential`], c = 1 / I(m), with I(m) in closed form (derived there).
///
/// With x = (m² − 4)/4: I(m) = (x − ln(1 + x)) / (4x²) (and ln(1 + x) = 2 ln(m/2)); for
/// |x| < 0.1 the cancellation is avoided with the series I = ¼ Σ_k (−x)^k/(k + 2), so that
/// I(2) = 1/8 exactly.
pub fn paper_exponential_c(m: f64) -> f64 {
    let x = (m - 2.0) * (m + 2.0) / 4.0;
    let i = if x.abs() < 0.1 {
        let mut sum = 0.0;
        let mut pow = 1.0; // (−x)^k
        for k in 0..24 {
            sum += pow / f64::from(k + 2);
            pow *= -x;
        }
        0.25 * sum
    } else {
        (x - 2.0 * (m / 2.0).ln()) / (4.0 * x * x)
    };
    1.0 / i
}

/// d ln c/dm of the normalization constant c(m) = 1/I(m) of the paper's exponential
/// distribution ([`paper_exponential_c`]), for the analytic ∂D/∂m.
///
/// With x = (m² − 4)/4 (dx/dm = m/2), L = ln(1 + x) = 2 ln(m/2) and I = (x − L)/(4x²):
///
/// ```text
/// dI/dx = (x²/(1 + x) − 2(x − L)) / (4x³),
/// d ln c/dm = −(m/2) (dI/dx)/I = −(m/2) (x²/(1 + x) − 2(x − L)) / (x (x − L)),
/// ```
///
/// with 1 + x = m²/4 formed directly. For |x| < 0.1 (the same switch as
/// [`paper_exponential_c`]) both I and dI/dx come from the series I = ¼ Σ_k (−x)^k/(k + 2),
/// dI/dx = ¼ Σ_{k≥1} k (−1)^k x^(k−1)/(k + 2), free of the cancellation (dI/dx(0) = −1/12).
pub fn paper_exponential_dln_c_dm(m: f64) -> f64 {
    let x = (m - 2.0) * (m + 2.0) / 4.0;
    if x.abs() < 0.1 {
        let (mut i, mut di) = (0.0, 0.0);
        let mut pow = 1.0; // (−x)^k
        let mut pow_d = 0.0; // d(−x)^k/dx = −k (−x)^(k−1)
        for k in 0..24 {
            let kk = f64::from(k + 2);
            i += pow / kk;
            di += pow_d / kk;
            pow_d = -f64::from(k + 1) * pow;
            pow *= -x;
        }
        -0.5 * m * di / i
    } else {
        // −(m/2)(x²/(1 + x) − 2(x − L)) with 1 + x = m²/4 multiplied out, so that it stays
        // finite as m → 0 (where m²/4 underflows): −(2x²/m − m(x − L)).
        let l = 2.0 * (m / 2.0).ln();
        let xl = x - l;
        -(2.0 * x * x / m - m * xl) / (x * xl)
    }
}

/// ĉ(m) = c(m)/m² of the paper's exponential ([`paper_exponential_c`]), for large m, where
/// m² and c overflow. With y = 4/m² (x = (1 − y)/y, ln(1 + x) = −ln y), c = 1/I and
/// I = (x − ln(1 + x))/(4x²):
///
/// ```text
/// m² I = ((1 − y) + y ln y) / (1 − y)²,   ĉ = (1 − y)² / ((1 − y) + y ln y)  → 1 (m → ∞),
/// ```
///
/// so D = c/(π(4t² + m²)) = ĉ/(π(4t²/m² + 1)) → 1/π. Accurate for m ≫ 2 (y ≪ 1; the model
/// uses it above [`WIDE_M`]); y ln y is taken as 0 where y underflows to 0.
pub fn paper_exponential_c_over_m2(m: f64) -> f64 {
    let y = (2.0 / m) * (2.0 / m);
    let w = if y > 0.0 { y * y.ln() } else { 0.0 };
    (1.0 - y) * (1.0 - y) / ((1.0 - y) + w)
}

/// d ln ĉ/dm of [`paper_exponential_c_over_m2`]. With y = 4/m² (dy/dm = −2y/m) and
/// w = y ln y:
///
/// ```text
/// d ln ĉ/dy = −2/(1 − y) − ln y/((1 − y) + w),
/// d ln ĉ/dm = (2/m) (2y/(1 − y) + w/((1 − y) + w))  → (2y/m)(2 + ln y) (m → ∞).
/// ```
pub fn paper_exponential_dln_c_over_m2_dm(m: f64) -> f64 {
    let y = (2.0 / m) * (2.0 / m);
    let w = if y > 0.0 { y * y.ln() } else { 0.0 };
    (2.0 / m) * (2.0 * y / (1.0 - y) + w / ((1.0 - y) + w))
}

/// The paper's exponential distribution, Eq. (2) text, made a density:
///
/// ```text
/// D_e(α) = c(m) / (π (4 tan²α + m²)),     α ∈ [0, π/2)
/// ```
///
/// **How it is made a density.** As printed it has no sec⁴α factor. Read as a slope density
/// P(t) = c/(π(4t² + m²)) times the sec⁴α Jacobian (like Beckmann), it cannot be normalized:
/// ∫_0^∞ P(t) 2πt dt = (c/4) [ln(4t² + m²)]_0^∞ diverges logarithmically. So the printed form
/// is used directly as D(α), for which the normalization integral converges. With
/// u = cos²α (du = −2 cos α sin α dα, tan²α = (1 − u)/u):
///
/// ```text
/// 2π ∫_0^{π/2} D_e cos α sin α dα = c ∫_0^1 u du / (4(1 − u) + m² u) = c · I(m),
/// I(m) = 1/(m² − 4) − 4 ln(m²/4) / (m² − 4)²        (I(2) = 1/8),
/// ```
///
/// and c(m) = 1/I(m) ([`paper_exponential_c`]); e.g. c(1) = 3.53610, c(0.1) = 0.796967 (the tests
/// check c against quadrature of the printed form). The constant c is
/// degenerate with ρs in the paper's fit; fixing it by normalization removes that
/// degeneracy. `c` is passed in so that a model can compute it once.
pub fn paper_exponential(tan2_alpha: f64, m: f64, c: f64) -> f64 {
    c / (PI * (4.0 * tan2_alpha + m * m))
}

/// [`paper_exponential`] normalized, c = c(m) ([`paper_exponential_c`]).
pub fn paper_exponential_normalized(tan2_alpha: f64, m: f64) -> f64 {
    Prepared::new(Distribution::PaperExponential, m).d_tan2(tan2_alpha)
}

/// NIST SCATMECH's exponential slope distribution, in the same sec⁴ form as Beckmann:
///
/// ```text
/// D(α) = (3 / (π m²)) exp(−√6 tan α / m) / cos⁴α
/// ```
///
/// Normalized: ∫_0^∞ P(t) 2πt dt = (3/(πm²)) · 2π · (m/√6)² = 1; m is the rms slope
/// (⟨tan²α⟩ = m²). (SCATMECH, `Exponential_Distribution` in the microfacet BRDF model.)
pub fn scatmech_exponential(tan2_alpha: f64, m: f64) -> f64 {
    Prepared::new(Distribution::ScatmechExponential, m).d_tan2(tan2_alpha)
}

/// GGX / Trowbridge–Reitz distribution (Walter et al. 2007, Eq. 33):
///
/// ```text
/// D(α) = m² / (π cos⁴α (m² + tan²α)²) = m² (1 + t²)² / (π (m² + t²)²)
/// ```
pub fn ggx(tan2_alpha: f64, m: f64) -> f64 {
    Prepared::new(Distribution::Ggx, m).d_tan2(tan2_alpha)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_outside_hemisphere() {
        for d in Distribution::ALL {
            assert_eq!(d.d(-0.1, 0.3), 0.0);
            assert_eq!(d.d(PI / 2.0, 0.3), 0.0);
            assert_eq!(d.d(2.0, 0.3), 0.0);
        }
    }

    #[test]
    fn wide_forms_equal_the_plain_ones() {
        // At m = 10 and 1e3 (below the switch) the plain and scaled forms are the same
        // function; ĉ = c/m² and its log-derivative d ln c/dm − 2/m.
        for m in [10.0, 1e3] {
            let plain = paper_exponential_c(m) / (m * m);
            assert!((paper_exponential_c_over_m2(m) / plain - 1.0).abs() < 1e-13);
            let dplain = paper_exponential_dln_c_dm(m) - 2.0 / m;
            let dwide = paper_exponential_dln_c_over_m2_dm(m);
            assert!(
                (dwide - dplain).abs() < 1e-9 * (2.0 / m),
                "{dwide} vs {dplain}"
            );
        }
        for t2 in [0.0, 0.3, 4.0, 1e6] {
            let m = WIDE_M;
            let just_above = m * (1.0 + 1e-15);
            for d in [Distribution::PaperExponential, Distribution::Ggx] {
                let a = Prepared::new(d, m).d_tan2(t2);
                let b = Prepared::new(d, just_above).d_tan2(t2);
                assert!((a / b - 1.0).abs() < 1e-12, "{d:?} t² = {t2}: {a} vs {b}");
                let da = Prepared::new(d, m).dm(m).dln_d_dm(t2);
                let db = Prepared::new(d, just_above).dm(just_above).dln_d_dm(t2);
                assert!(
                    (da - db).abs() < 1e-12 * da.abs() + 1e-13 * (4.0 / m),
                    "{d:?}: {da} vs {db}"
                );
            }
        }
        for t2 in [0.0, 1e-210, 1e-200, 1e-198] {
            let m = NARROW_M;
            let just_below = m * (1.0 - 1e-15);
            for d in [Distribution::Beckmann, Distribution::ScatmechExponential] {
                let a = Prepared::new(d, m).d_tan2(t2);
                let b = Prepared::new(d, just_below).d_tan2(t2);
                assert!(
                    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()),
                    "{d:?} t² = {t2}: {a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn paper_c_series_and_closed_form_meet() {
        // Either side of the switch at |x| = 0.1, i.e. m² = 4 ± 0.4.
        let lo = paper_exponential_c((3.6_f64 - 1e-9).sqrt());
        let lo2 = paper_exponential_c((3.6_f64 + 1e-9).sqrt());
        assert!((lo / lo2 - 1.0).abs() < 1e-9);
        let hi = paper_exponential_c((4.4_f64 - 1e-9).sqrt());
        let hi2 = paper_exponential_c((4.4_f64 + 1e-9).sqrt());
        assert!((hi / hi2 - 1.0).abs() < 1e-9);
        assert!((paper_exponential_c(2.0) - 8.0).abs() < 1e-14);
    }
}
