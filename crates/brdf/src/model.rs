//! The model family: Lambertian diffuse + one, two or three microfacet lobes (+ an optional coherent
//! specular spike), with every combination of D, G, normalization and refractive index.
//!
//! ```text
//! f = ρd/π + (1 − e^{−g}) Σ_j ρs_j F(θ0) D_j(α; m_j) G(ωi, ωr; m_j) / N(ωi, ωr)
//!          + DW · (Σ_j ρs_j) · F(θi) · g(β) / cos θr          (only with `coherent`)
//! ```
//!
//! with, for a coherent term of rms height σ, the two-angle Rayleigh parameter
//! g = (2πσ(cos θi + cos θr)/λ)² (so that the incoherent part stays reciprocal) and the
//! Debye–Waller factor DW = exp(−(4πσ cos θi/λ)²) of the spike, which equals e^{−g} in the
//! mirror direction (Beckmann & Spizzichino 1963 ch. 5; [`crate::coherent`]); without a
//! coherent term the lobes are not scaled. (β and g(β) are the spike's angle and kernel.)
//!
//! with N the [`Normalization`]: the paper's Eq. (2) as printed,
//! N = π cos θi cos θr sin(θi + θr), or the standard microfacet N = 4 cos θi cos θr.
//! F is R_s, R_p or (R_s + R_p)/2 for [`Polarization::S`], [`Polarization::P`],
//! [`Polarization::Unpolarized`]; out of the plane of incidence the s/p analyzer is in the
//! scattered beam's frame and the facet reflection is rotated into it ([`crate::mueller`]).

use crate::coherent::CoherentSpecular;
use crate::distribution::{self, Distribution};
use crate::error::{self, BrdfError};
use crate::fresnel::{self, Reflectance};
use crate::geometry::{self, Geometry, GeometryScan, InPlaneScan, LocalAngles};
use crate::mueller::{self, Mueller};
use crate::optical_constants;
use crate::shadowing::Shadowing;
use core::f64::consts::{FRAC_1_PI, PI};
use num_complex::Complex64;

mod gradient;
mod scan;

use scan::FacetFresnel;
pub(crate) use scan::ScanColumns;

/// Which BRDF is asked for: the paper's s- or p-analysed BRDF (unpolarized illumination), or
/// the unpolarized BRDF = (BRDF^s + BRDF^p)/2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum Polarization {
    /// s analyzer on the reflected beam: F = R_s; diffuse term ρd/π in full.
    S,
    /// p analyzer on the reflected beam: F = R_p; diffuse term ρd/π in full.
    P,
    /// No analyzer: F = (R_s + R_p)/2.
    Unpolarized,
}

impl Polarization {
    /// All three, for iteration.
    pub const ALL: [Polarization; 3] =
        [Polarization::S, Polarization::P, Polarization::Unpolarized];

    /// A short stable name: `"s"`, `"p"`, `"unpolarized"`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::S => "s",
            Self::P => "p",
            Self::Unpolarized => "unpolarized",
        }
    }

    /// The analyzer called `name` (as returned by [`Polarization::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The reflectance this analyzer sees.
    pub fn pick(&self, r: Reflectance) -> f64 {
        match self {
            Self::S => r.s,
            Self::P => r.p,
            Self::Unpolarized => r.unpolarized(),
        }
    }

    /// The Fresnel reflectance this analyzer sees at `cos_theta` for ε = N², computing only
    /// what is needed (R_s alone for S, R_p alone for P).
    #[inline]
    pub fn fresnel(&self, cos_theta: f64, eps: Complex64) -> f64 {
        match self {
            Self::S => fresnel::fresnel_reflectance_s_eps(cos_theta, eps),
            Self::P => fresnel::fresnel_reflectance_p_eps(cos_theta, eps),
            Self::Unpolarized => fresnel::fresnel_reflectance_eps(cos_theta, eps).unpolarized(),
        }
    }
}

/// The denominator of the specular lobe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Normalization {
    /// The paper's Eq. (2) as printed: f_spec = (ρs/π) F D G / (cos θi cos θr sin(θi + θr)).
    ///
    /// The printed formula is in-plane. We evaluate sin(θi + θr) as sin 2θ0 = 2 sin θ0 cos θ0,
    /// the sine of the angle between ωi and ωr ([`LocalAngles::sin_two_theta0`]). In plane
    /// this *equals* the printed sin(θi + θr) wherever that is positive, i.e. for θr > −θi,
    /// which includes every geometry the paper shows (θr > 0). For θr < −θi (the back-scatter
    /// side beyond retro-reflection) the printed factor is negative and the printed formula
    /// would give a negative BRDF; there we use its absolute value, which is continuous and
    /// keeps f ≥ 0. At exact retro-reflection (θr = −θi, ωr = ωi) the denominator vanishes and
    /// evaluation returns [`BrdfError::SingularGeometry`].
    ///
    /// Reciprocity: with this generalization the lobe is reciprocal everywhere. As printed
    /// (signed sine) it is reciprocal for θr > 0 but *not* on the back-scatter side: exchanging
    /// source and detector maps θi + θr to −(θi + θr), so the printed specular term changes
    /// sign.
    Paper,
    /// The standard microfacet (Cook–Torrance / Walter et al. 2007 Eq. 20) normalization:
    /// f_spec = ρs F D G / (4 cos θi cos θr). Reciprocal, and with ρd + ρs ≤ 1 its directional
    /// albedo is ≤ 1.
    Microfacet,
}

impl Normalization {
    /// The denominator N at the angles `a`: π cos θi cos θr sin 2θ0 (the paper's Eq. (2),
    /// sin(θi + θr) generalized as in [`Normalization::Paper`]) or 4 cos θi cos θr (Walter et
    /// al. 2007 Eq. 20). Eq. (2)'s N vanishes at retro-reflection, an error.
    #[inline]
    pub(crate) fn denominator(&self, a: &LocalAngles) -> Result<f64, BrdfError> {
        Ok(match self {
            Normalization::Microfacet => 4.0 * a.cos_i * a.cos_r,
            Normalization::Paper => {
                let s = a.sin_two_theta0();
                if s <= 0.0 {
                    return Err(BrdfError::SingularGeometry {
                        reason: "the printed Eq. (2) denominator sin(theta_i + theta_r) is 0 \
                                 at retro-reflection (theta_r = -theta_i)",
                    });
                }
                PI * a.cos_i * a.cos_r * s
            }
        })
    }
}

/// Refractive index of the surface (the ambient medium is air, index 1).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Index {
    /// A real index n, the paper's free fit parameter.
    Real(f64),
    /// A complex index n + ik (a metal).
    Complex {
        /// Real part n.
        n: f64,
        /// Extinction coefficient k ≥ 0.
        k: f64,
    },
    /// Aluminium from the tabulated Rakić (1998) spectrum [`optical_constants::AL_RAKIC_1998`]
    /// at the point's wavelength (1000–2600 nm).
    AluminiumRakic,
    /// Aluminium from the Rakić (1998) Lorentz–Drude formula at the point's wavelength
    /// (200–5000 nm).
    AluminiumRakicLd,
}

/// Largest accepted |n| or k: beyond this no material exists and the Fresnel arithmetic
/// would approach overflow.
pub const MAX_INDEX: f64 = 1e6;

fn index_component(name: &'static str, v: f64, allow_zero: bool) -> Result<f64, BrdfError> {
    let ok = v.is_finite() && v <= MAX_INDEX && if allow_zero { v >= 0.0 } else { v > 0.0 };
    if ok {
        Ok(v)
    } else {
        Err(BrdfError::InvalidParameter {
            name,
            requirement: if allow_zero {
                "in [0, 1e6]"
            } else {
                "in (0, 1e6]"
            },
            value: v,
        })
    }
}

impl Index {
    /// Check n ∈ (0, 1e6], k ∈ [0, 1e6].
    pub fn validate(&self) -> Result<(), BrdfError> {
        match *self {
            Self::Real(n) => index_component("n", n, false).map(|_| ()),
            Self::Complex { n, k } => {
                index_component("n", n, false)?;
                index_component("k", k, true).map(|_| ())
            }
            Self::AluminiumRakic | Self::AluminiumRakicLd => Ok(()),
        }
    }

    /// N = n + ik at `lambda_nm` (the wavelength matters only for the tabulated materials).
    pub fn at(&self, lambda_nm: f64) -> Result<Complex64, BrdfError> {
        self.validate()?;
        match *self {
            Self::Real(n) => Ok(Complex64::new(n, 0.0)),
            Self::Complex { n, k } => Ok(Complex64::new(n, k)),
            Self::AluminiumRakic => optical_constants::aluminium_rakic_table(lambda_nm),
            Self::AluminiumRakicLd => optical_constants::aluminium_rakic_ld(lambda_nm),
        }
    }

    /// The Fresnel reflectances at incidence `theta_deg` ∈ (−90°, 90°) and `lambda_nm`.
    pub fn reflectance(&self, theta_deg: f64, lambda_nm: f64) -> Result<Reflectance, BrdfError> {
        let t = error::zenith_deg("theta_deg", theta_deg)?;
        let n = self.at(error::wavelength_nm(lambda_nm)?)?;
        Ok(fresnel::fresnel_reflectance(t.to_radians().cos(), n))
    }

    /// ε = N² if it does not depend on λ.
    fn fixed_eps(&self) -> Option<Complex64> {
        match *self {
            Self::Real(n) => Some(Complex64::new(n * n, 0.0)),
            Self::Complex { n, k } => Some(Complex64::new(n, k).powi(2)),
            Self::AluminiumRakic | Self::AluminiumRakicLd => None,
        }
    }
}

/// One microfacet lobe: its weight ρs, facet distribution D and roughness m.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Lobe {
    /// Specular weight ρs ≥ 0.
    pub rho_s: f64,
    /// Facet-normal distribution.
    pub distribution: Distribution,
    /// Roughness m > 0 (rms slope for Beckmann and SCATMECH exponential).
    pub m: f64,
}

impl Lobe {
    fn validate(&self, rho_name: &'static str, m_name: &'static str) -> Result<(), BrdfError> {
        error::non_negative(rho_name, self.rho_s)?;
        error::positive(m_name, self.m)?;
        Ok(())
    }

    /// Refuse a Smith G that is not derived for this lobe's distribution
    /// ([`Shadowing::compatible_with`]).
    fn check_shadowing(&self, shadowing: Shadowing) -> Result<(), BrdfError> {
        match shadowing.derived_for() {
            Some(own) if own != self.distribution => Err(BrdfError::IncompatibleShadowing {
                shadowing: shadowing.name(),
                derived_for: own.name(),
                distribution: self.distribution.name(),
            }),
            _ => Ok(()),
        }
    }
}

/// All parameters of a model, as one plain struct shared by the CLI, the web page and the
/// bridge (serializable with the `serde` feature, on by default).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ModelParams {
    /// Diffuse (Lambertian) reflectance ρd ≥ 0.
    pub rho_d: f64,
    /// The first (or only) microfacet lobe.
    pub lobe: Lobe,
    /// An optional second lobe with its own D and m (the paper's "multi-model combination").
    #[cfg_attr(feature = "serde", serde(default))]
    pub lobe2: Option<Lobe>,
    /// An optional third lobe (only with a second one), its own D and m. Not written when
    /// absent, so one- and two-lobe model files read and write as before.
    #[cfg_attr(
        feature = "serde",
        serde(default, skip_serializing_if = "Option::is_none")
    )]
    pub lobe3: Option<Lobe>,
    /// Refractive index used in F.
    pub index: Index,
    /// Shadowing/masking function (each lobe evaluates it with its own m).
    pub shadowing: Shadowing,
    /// Denominator of the specular lobes.
    pub normalization: Normalization,
    /// Optional coherent-specular spike ([`crate::coherent`]).
    #[cfg_attr(feature = "serde", serde(default))]
    pub coherent: Option<CoherentSpecular>,
}

impl ModelParams {
    /// The paper's model: one lobe with `distribution`, V-cavity shadowing, the printed
    /// Eq. (2) normalization and a real index n.
    pub fn paper(distribution: Distribution, rho_d: f64, rho_s: f64, m: f64, n: f64) -> Self {
        Self {
            rho_d,
            lobe: Lobe {
                rho_s,
                distribution,
                m,
            },
            lobe2: None,
            lobe3: None,
            index: Index::Real(n),
            shadowing: Shadowing::VCavity,
            normalization: Normalization::Paper,
            coherent: None,
        }
    }

    /// Check every parameter; the error names the first bad one. A Smith shadowing function
    /// must be the one of every lobe's distribution ([`Shadowing::compatible_with`]).
    pub fn validate(&self) -> Result<(), BrdfError> {
        error::non_negative("rho_d", self.rho_d)?;
        self.lobe.validate("rho_s", "m")?;
        self.lobe.check_shadowing(self.shadowing)?;
        if let Some(l) = &self.lobe2 {
            l.validate("rho_s2", "m2")?;
            l.check_shadowing(self.shadowing)?;
        }
        if let Some(l) = &self.lobe3 {
            if self.lobe2.is_none() {
                return Err(BrdfError::InvalidParameter {
                    name: "lobe3",
                    requirement: "a third lobe needs a second lobe (lobe2)",
                    value: l.rho_s,
                });
            }
            l.validate("rho_s3", "m3")?;
            l.check_shadowing(self.shadowing)?;
        }
        self.index.validate()?;
        if let Some(c) = &self.coherent {
            c.validate()?;
        }
        Ok(())
    }

    /// The names of each lobe's weight and roughness in the flat vector, by lobe.
    pub const LOBE_PARAM_NAMES: [(&'static str, &'static str); 3] =
        [("rho_s", "m"), ("rho_s2", "m2"), ("rho_s3", "m3")];

    /// The number of lobes (1 to 3).
    pub fn n_lobes(&self) -> usize {
        1 + usize::from(self.lobe2.is_some()) + usize::from(self.lobe3.is_some())
    }

    /// Lobe `j` (0 = [`Self::lobe`], 1 = [`Self::lobe2`], 2 = [`Self::lobe3`]), if present.
    pub fn lobe_at(&self, j: usize) -> Option<Lobe> {
        match j {
            0 => Some(self.lobe),
            1 => self.lobe2,
            2 => self.lobe3,
            _ => None,
        }
    }

    /// Lobe `j` to change, if present ([`Self::lobe_at`]).
    pub fn lobe_at_mut(&mut self, j: usize) -> Option<&mut Lobe> {
        match j {
            0 => Some(&mut self.lobe),
            1 => self.lobe2.as_mut(),
            2 => self.lobe3.as_mut(),
            _ => None,
        }
    }

    /// The lobes in order.
    pub fn lobes(&self) -> impl Iterator<Item = Lobe> + '_ {
        (0..3).filter_map(|j| self.lobe_at(j))
    }

    /// Names of the flat parameter vector, in order:
    /// `rho_d, rho_s, m, [rho_s2, m2], [rho_s3, m3], [n | n, k], [rms_height_nm]` — the
    /// bracketed groups appear when the model has a second lobe, a third lobe, a real /
    /// complex index, a coherent term.
    /// (The tabulated aluminium index has no free parameter; the coherent term's angular
    /// resolution is an instrument constant, not fitted.)
    pub fn param_names(&self) -> Vec<&'static str> {
        let mut names = vec!["rho_d", "rho_s", "m"];
        if self.lobe2.is_some() {
            names.extend(["rho_s2", "m2"]);
        }
        if self.lobe3.is_some() {
            names.extend(["rho_s3", "m3"]);
        }
        match self.index {
            Index::Real(_) => names.push("n"),
            Index::Complex { .. } => names.extend(["n", "k"]),
            Index::AluminiumRakic | Index::AluminiumRakicLd => {}
        }
        if self.coherent.is_some() {
            names.push("rms_height_nm");
        }
        names
    }

    /// The flat parameter vector, in the order of [`Self::param_names`].
    pub fn params(&self) -> Vec<f64> {
        let mut p = vec![self.rho_d, self.lobe.rho_s, self.lobe.m];
        for l in [&self.lobe2, &self.lobe3].into_iter().flatten() {
            p.extend([l.rho_s, l.m]);
        }
        match self.index {
            Index::Real(n) => p.push(n),
            Index::Complex { n, k } => p.extend([n, k]),
            Index::AluminiumRakic | Index::AluminiumRakicLd => {}
        }
        if let Some(c) = &self.coherent {
            p.push(c.rms_height_nm);
        }
        p
    }

    /// A copy with the free parameters replaced by `p` (order of [`Self::param_names`]),
    /// validated. Errors if `p` has the wrong length or a value is out of its domain.
    pub fn with_params(&self, p: &[f64]) -> Result<Self, BrdfError> {
        let expected = self.param_names().len();
        if p.len() != expected {
            return Err(BrdfError::ParamCount {
                expected,
                got: p.len(),
            });
        }
        let mut out = *self;
        let mut it = p.iter().copied();
        // The length was checked above, so every `next` below yields a value.
        let mut next = || it.next().unwrap_or(f64::NAN);
        out.rho_d = next();
        out.lobe.rho_s = next();
        out.lobe.m = next();
        for l in [&mut out.lobe2, &mut out.lobe3].into_iter().flatten() {
            l.rho_s = next();
            l.m = next();
        }
        match &mut out.index {
            Index::Real(n) => *n = next(),
            Index::Complex { n, k } => {
                *n = next();
                *k = next();
            }
            Index::AluminiumRakic | Index::AluminiumRakicLd => {}
        }
        if let Some(c) = &mut out.coherent {
            c.rms_height_nm = next();
        }
        out.validate()?;
        Ok(out)
    }
}

/// A lobe with its per-lobe constants precomputed.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PreparedLobe {
    rho_s: f64,
    m: f64,
    d: distribution::Prepared,
}

impl PreparedLobe {
    fn new(l: &Lobe) -> Self {
        Self {
            rho_s: l.rho_s,
            m: l.m,
            d: distribution::Prepared::new(l.distribution, l.m),
        }
    }

    #[inline]
    fn d(&self, a: &LocalAngles) -> f64 {
        self.d.d_tan2(a.tan2_alpha)
    }
}

/// One in-plane measurement point, for [`Model::eval_in_plane_batch`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct InPlanePoint {
    /// Signed incidence zenith θi in degrees, in (−90, 90).
    pub theta_i_deg: f64,
    /// Signed reflection zenith θr in degrees, in (−90, 90) (θr = θi is specular).
    pub theta_r_deg: f64,
    /// Wavelength in nm.
    pub lambda_nm: f64,
    /// Analyzer.
    pub pol: Polarization,
}

/// The BRDF split into its terms (sr⁻¹); [`BrdfParts::total`] is the BRDF.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct BrdfParts {
    /// ρd/π.
    pub diffuse: f64,
    /// The microfacet lobes, already multiplied by 1 − exp(−g(θi, θr)) of the coherent term
    /// ([`crate::coherent::incoherent_fraction`]).
    pub incoherent: f64,
    /// The coherent spike (0 without a coherent term).
    pub coherent: f64,
}

impl BrdfParts {
    /// diffuse + incoherent + coherent.
    pub fn total(&self) -> f64 {
        self.diffuse + self.incoherent + self.coherent
    }
}

/// A validated BRDF model. Build it with [`Model::new`] (or [`Model::beckmann`]); read its
/// parameters with [`Model::params`]. Serializes as its [`ModelParams`] (validated on
/// deserialization).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(try_from = "ModelParams", into = "ModelParams")
)]
pub struct Model {
    params: ModelParams,
    lobes: [PreparedLobe; 3],
    n_lobes: usize,
    fixed_eps: Option<Complex64>,
}

impl TryFrom<ModelParams> for Model {
    type Error = BrdfError;
    fn try_from(p: ModelParams) -> Result<Self, BrdfError> {
        Model::new(p)
    }
}

impl From<Model> for ModelParams {
    fn from(m: Model) -> Self {
        m.params
    }
}

impl Model {
    /// A model from validated parameters.
    pub fn new(params: ModelParams) -> Result<Self, BrdfError> {
        params.validate()?;
        let first = PreparedLobe::new(&params.lobe);
        // Unused slots repeat the first lobe (never read: `lobes()` stops at `n_lobes`).
        let prepared = |l: &Option<Lobe>| l.as_ref().map_or(first, PreparedLobe::new);
        let n_lobes = params.n_lobes();
        Ok(Self {
            params,
            lobes: [first, prepared(&params.lobe2), prepared(&params.lobe3)],
            n_lobes,
            fixed_eps: params.index.fixed_eps(),
        })
    }

    /// The paper's model with the Beckmann distribution: V-cavity shadowing, the printed
    /// Eq. (2) normalization, real index `n` — the four parameters ρd, ρs, m, n.
    pub fn beckmann(rho_d: f64, rho_s: f64, m: f64, n: f64) -> Result<Self, BrdfError> {
        Self::new(ModelParams::paper(
            Distribution::Beckmann,
            rho_d,
            rho_s,
            m,
            n,
        ))
    }

    /// The paper's model with its exponential distribution (otherwise as [`Model::beckmann`]).
    pub fn paper_exponential(rho_d: f64, rho_s: f64, m: f64, n: f64) -> Result<Self, BrdfError> {
        Self::new(ModelParams::paper(
            Distribution::PaperExponential,
            rho_d,
            rho_s,
            m,
            n,
        ))
    }

    /// The parameters.
    pub fn params(&self) -> &ModelParams {
        &self.params
    }

    /// Names of the flat parameter vector ([`ModelParams::param_names`]).
    pub fn param_names(&self) -> Vec<&'static str> {
        self.params.param_names()
    }

    /// The flat parameter vector ([`ModelParams::params`]).
    pub fn param_values(&self) -> Vec<f64> {
        self.params.params()
    }

    /// A model with the free parameters replaced by `p` ([`ModelParams::with_params`]).
    pub fn with_params(&self, p: &[f64]) -> Result<Self, BrdfError> {
        Self::new(self.params.with_params(p)?)
    }

    fn lobes(&self) -> &[PreparedLobe] {
        &self.lobes[..self.n_lobes]
    }

    /// ε = N² at `lambda_nm`.
    #[inline]
    fn eps(&self, lambda_nm: f64) -> Result<Complex64, BrdfError> {
        match self.fixed_eps {
            Some(e) => Ok(e),
            None => self.params.index.at(lambda_nm).map(|n| n * n),
        }
    }

    /// The denominator N of the specular lobes ([`Normalization::denominator`]).
    #[inline]
    fn denominator(&self, a: &LocalAngles) -> Result<f64, BrdfError> {
        self.params.normalization.denominator(a)
    }

    /// Σ_j ρs_j D_j G_j / N: the microfacet lobes without F and without 1 − e^{−g}.
    #[inline]
    fn lobe_scale(&self, a: &LocalAngles) -> Result<f64, BrdfError> {
        let denom = self.denominator(a)?;
        // The reciprocal is independent of the lobes, so it is computed alongside them.
        let inv_denom = 1.0 / denom;
        let shadowing = self.params.shadowing;
        let mut sum = 0.0;
        for l in self.lobes() {
            sum += l.rho_s * l.d(a) * shadowing.g(a, l.m);
        }
        Ok(sum * inv_denom)
    }

    /// (1 − e^{−g(θi, θr)}, DW(θi), Σ ρs · g(β)/cos θr) of the coherent term — the lobes'
    /// factor, the spike's weight and its angular factor — or None without one.
    fn coherent_factors(
        &self,
        a: &LocalAngles,
        beta_rad: f64,
        lambda_nm: f64,
    ) -> Option<(f64, f64, f64)> {
        let c = self.params.coherent.as_ref()?;
        let keep = c.incoherent_fraction(a.cos_i, a.cos_r, lambda_nm);
        let dw = c.debye_waller(a.cos_i, lambda_nm);
        let rho: f64 = self.lobes().iter().map(|l| l.rho_s).sum();
        let g = crate::coherent::spike_kernel(beta_rad, c.resolution_deg.to_radians());
        Some((keep, dw, rho * g / a.cos_r))
    }

    /// Assemble the parts and refuse a non-finite result.
    #[inline]
    fn parts(
        &self,
        a: &LocalAngles,
        beta_rad: f64,
        lambda_nm: f64,
        lobe_f: f64,
        spike_f: impl FnOnce() -> f64,
    ) -> Result<BrdfParts, BrdfError> {
        let scale = self.lobe_scale(a)?;
        let diffuse = self.params.rho_d * FRAC_1_PI;
        let parts = match self.coherent_factors(a, beta_rad, lambda_nm) {
            None => BrdfParts {
                diffuse,
                incoherent: scale * lobe_f,
                coherent: 0.0,
            },
            Some((keep, dw, spike)) => BrdfParts {
                diffuse,
                incoherent: keep * scale * lobe_f,
                coherent: dw * spike * spike_f(),
            },
        };
        if parts.total().is_finite() {
            Ok(parts)
        } else {
            Err(BrdfError::SingularGeometry {
                reason: "the BRDF overflows at this geometry",
            })
        }
    }

    /// The in-plane BRDF (sr⁻¹) at signed zeniths θi, θr (degrees, in (−90, 90); φi = 0,
    /// φr = 180°, θr = θi specular), wavelength `lambda_nm`, analyzer `pol`. The fast path
    /// for fitting and plotting; equal to [`Model::eval`] on [`Geometry::in_plane`].
    pub fn eval_in_plane(
        &self,
        theta_i_deg: f64,
        theta_r_deg: f64,
        lambda_nm: f64,
        pol: Polarization,
    ) -> Result<f64, BrdfError> {
        self.eval_parts_in_plane(theta_i_deg, theta_r_deg, lambda_nm, pol)
            .map(|p| p.total())
    }

    /// [`Model::eval_in_plane`] split into diffuse, incoherent and coherent parts.
    pub fn eval_parts_in_plane(
        &self,
        theta_i_deg: f64,
        theta_r_deg: f64,
        lambda_nm: f64,
        pol: Polarization,
    ) -> Result<BrdfParts, BrdfError> {
        let ti = error::zenith_deg("theta_i_deg", theta_i_deg)?;
        let tr = error::zenith_deg("theta_r_deg", theta_r_deg)?;
        let lambda_nm = error::wavelength_nm(lambda_nm)?;
        let eps = self.eps(lambda_nm)?;
        self.in_plane_with_eps(ti, tr, lambda_nm, eps, pol)
    }

    /// The in-plane evaluation once the inputs are validated and ε is known.
    #[inline]
    fn in_plane_with_eps(
        &self,
        ti: f64,
        tr: f64,
        lambda_nm: f64,
        eps: Complex64,
        pol: Polarization,
    ) -> Result<BrdfParts, BrdfError> {
        let (a, beta) = geometry::in_plane_point(ti, ti.to_radians(), tr);
        self.in_plane_at(&a, beta, lambda_nm, eps, pol)
    }

    /// The in-plane evaluation at known angles `a` and β.
    #[inline]
    fn in_plane_at(
        &self,
        a: &LocalAngles,
        beta: f64,
        lambda_nm: f64,
        eps: Complex64,
        pol: Polarization,
    ) -> Result<BrdfParts, BrdfError> {
        let lobe_f = pol.fresnel(a.cos_theta0, eps);
        self.parts(a, beta, lambda_nm, lobe_f, || pol.fresnel(a.cos_i, eps))
    }

    /// The BRDF (sr⁻¹) at a general geometry. For [`Polarization::S`] / [`Polarization::P`]
    /// the analyzer is in the scattered beam's s/p frame (plane of the normal and ωr); out of
    /// plane the facet's Fresnel reflection is rotated into that frame, so this equals
    /// [`Mueller::brdf_s`] / [`Mueller::brdf_p`] of [`Model::mueller`].
    pub fn eval(
        &self,
        geom: &Geometry,
        lambda_nm: f64,
        pol: Polarization,
    ) -> Result<f64, BrdfError> {
        self.eval_parts(geom, lambda_nm, pol).map(|p| p.total())
    }

    /// [`Model::eval`] split into diffuse, incoherent and coherent parts.
    pub fn eval_parts(
        &self,
        geom: &Geometry,
        lambda_nm: f64,
        pol: Polarization,
    ) -> Result<BrdfParts, BrdfError> {
        let lambda_nm = error::wavelength_nm(lambda_nm)?;
        let eps = self.eps(lambda_nm)?;
        let a = geom.local();
        let lobe_f = match pol {
            Polarization::Unpolarized => {
                fresnel::fresnel_reflectance_eps(a.cos_theta0, eps).unpolarized()
            }
            Polarization::S | Polarization::P => {
                let amps = fresnel::fresnel_amplitudes_eps(a.cos_theta0, eps);
                let (s, p) = mueller::analyzer_weights(&mueller::facet_jones_global(geom, &amps));
                if pol == Polarization::S { s } else { p }
            }
        };
        let beta = crate::coherent::angle_to_specular(geom.wi(), geom.wr());
        self.parts(a, beta, lambda_nm, lobe_f, || pol.fresnel(a.cos_i, eps))
    }

    /// Evaluate many in-plane points into `out` (same length). Stops at the first invalid
    /// point and returns its error.
    pub fn eval_in_plane_batch(
        &self,
        points: &[InPlanePoint],
        out: &mut [f64],
    ) -> Result<(), BrdfError> {
        error::same_length(points.len(), out.len())?;
        for (p, o) in points.iter().zip(out.iter_mut()) {
            *o = self.eval_in_plane(p.theta_i_deg, p.theta_r_deg, p.lambda_nm, p.pol)?;
        }
        Ok(())
    }

    /// Evaluate an in-plane θr scan at fixed θi, λ and analyzer into `out` (same length as
    /// `theta_r_deg`). The index is looked up once for the whole scan.
    pub fn eval_in_plane_scan(
        &self,
        theta_i_deg: f64,
        theta_r_deg: &[f64],
        lambda_nm: f64,
        pol: Polarization,
        out: &mut [f64],
    ) -> Result<(), BrdfError> {
        error::same_length(theta_r_deg.len(), out.len())?;
        let ti = error::zenith_deg("theta_i_deg", theta_i_deg)?;
        let lambda_nm = error::wavelength_nm(lambda_nm)?;
        let eps = self.eps(lambda_nm)?;
        for (tr, o) in theta_r_deg.iter().zip(out.iter_mut()) {
            let tr = error::zenith_deg("theta_r_deg", *tr)?;
            *o = self.in_plane_with_eps(ti, tr, lambda_nm, eps, pol)?.total();
        }
        Ok(())
    }

    /// Evaluate a prepared in-plane scan ([`InPlaneScan`]: its angles computed once) at
    /// `lambda_nm` and analyzer `pol` into `out` (same length as the scan): bit for bit
    /// [`Model::eval_in_plane_scan`] on the scan's angles, without recomputing them.
    pub fn eval_scan(
        &self,
        scan: &InPlaneScan,
        lambda_nm: f64,
        pol: Polarization,
        out: &mut [f64],
    ) -> Result<(), BrdfError> {
        error::same_length(scan.len(), out.len())?;
        let lambda_nm = error::wavelength_nm(lambda_nm)?;
        let eps = self.eps(lambda_nm)?;
        // The one-lobe model of a fit: the kernel of `scan` (the same values).
        if self.scan_kernel::<false>(scan.columns(), eps, FacetFresnel::Plane(pol), out, &mut []) {
            return Ok(());
        }
        for ((a, beta), o) in scan.points().iter().zip(out.iter_mut()) {
            *o = self.in_plane_at(a, *beta, lambda_nm, eps, pol)?.total();
        }
        Ok(())
    }

    /// Evaluate a prepared point set ([`GeometryScan`]: any geometries and analyzers, their
    /// angles and analyzer coefficients computed once) at `lambda_nm` into `out` (same length
    /// as the scan): [`Model::eval`] at each point's geometry, to rounding. The one-lobe model
    /// of a fit goes through the kernel of [`Model::eval_scan`] with each point's rotated
    /// analyzer; every other model point by point. Stops at the first invalid point.
    pub fn eval_points(
        &self,
        scan: &GeometryScan,
        lambda_nm: f64,
        out: &mut [f64],
    ) -> Result<(), BrdfError> {
        error::same_length(scan.len(), out.len())?;
        let lambda_nm = error::wavelength_nm(lambda_nm)?;
        let eps = self.eps(lambda_nm)?;
        let (points, facet, spike) = (scan.points(), scan.weights(), scan.spike_weights());
        let fresnel = FacetFresnel::Rotated(facet);
        if self.scan_kernel::<false>(scan.columns(), eps, fresnel, out, &mut []) {
            return Ok(());
        }
        for ((((a, beta), fw), sw), o) in points.iter().zip(facet).zip(spike).zip(out) {
            let lobe_f = fresnel::facet_factor(a.cos_theta0, eps, *fw);
            *o = self
                .parts(a, *beta, lambda_nm, lobe_f, || {
                    fresnel::facet_factor(a.cos_i, eps, *sw)
                })?
                .total();
        }
        Ok(())
    }

    /// The Mueller-matrix BRDF (sr⁻¹) at a general geometry ([`crate::mueller`]):
    /// M = (ρd/π) E00 + (1 − e^{−g}) · [Σ ρs D G / N] · M(J_facet) + DW · spike · M(J_mirror).
    pub fn mueller(&self, geom: &Geometry, lambda_nm: f64) -> Result<Mueller, BrdfError> {
        let lambda_nm = error::wavelength_nm(lambda_nm)?;
        let eps = self.eps(lambda_nm)?;
        let a = geom.local();
        let amps = fresnel::fresnel_amplitudes_eps(a.cos_theta0, eps);
        let facet = mueller::mueller_from_jones(&mueller::facet_jones_global(geom, &amps));
        let scale = self.lobe_scale(a)?;
        let beta = crate::coherent::angle_to_specular(geom.wi(), geom.wr());
        let mut m = match self.coherent_factors(a, beta, lambda_nm) {
            None => facet.scaled(scale),
            Some((keep, dw, spike)) => {
                let mirror = fresnel::fresnel_amplitudes_eps(a.cos_i, eps);
                let mirror = mueller::mueller_from_jones(&mueller::specular_jones(&mirror));
                facet.scaled(keep * scale).plus(&mirror.scaled(dw * spike))
            }
        };
        m.0[0][0] += self.params.rho_d * FRAC_1_PI;
        if m.0.iter().flatten().all(|x| x.is_finite()) {
            Ok(m)
        } else {
            Err(BrdfError::SingularGeometry {
                reason: "the BRDF overflows at this geometry",
            })
        }
    }

    /// Degree of polarization of the scattered light for unpolarized illumination.
    pub fn degree_of_polarization(
        &self,
        geom: &Geometry,
        lambda_nm: f64,
    ) -> Result<f64, BrdfError> {
        self.mueller(geom, lambda_nm)
            .map(|m| m.degree_of_polarization())
    }
}
