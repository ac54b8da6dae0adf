//! # specula-brdf — the physics core of Specula
//!
//! Spectral, polarized BRDF models of rough surfaces, after Liu, Liu & Zhou, "Measurement and
//! modeling of spectral polarized BRDF of rough aluminum surface", J. Henan Normal Univ.
//! (Nat. Sci.) 52(3), 113–118 (2024), and the microfacet literature it builds on. Pure Rust, no
//! I/O; builds for native targets and `wasm32-unknown-unknown`.
//!
//! ## Modules
//!
//! | module | what | sources |
//! |---|---|---|
//! | [`geometry`] | directions from (θ, φ), half vector, θ0, α, the in-plane convention | — |
//! | [`fresnel`] | exact complex Fresnel r_s, r_p, R_s, R_p | Born & Wolf |
//! | [`distribution`] | D(α; m): Beckmann, the paper's exponential, SCATMECH exponential, GGX | Beckmann & Spizzichino 1963, Walter et al. 2007, the paper |
//! | [`shadowing`] | G: V-cavity, height-correlated Smith (Beckmann, GGX) | Torrance & Sparrow 1967, Walter et al. 2007, Heitz 2014 |
//! | [`model`] | the model family ([`Model`], [`ModelParams`]) | the paper's Eq. (2), Walter et al. 2007 Eq. 20 |
//! | [`mueller`] | Mueller-matrix (polarimetric) microfacet BRDF | Priest & Germer 2000 |
//! | [`coherent`] | Debye–Waller coherent-specular spike, the lobes' two-angle 1 − e^{−g} | Beckmann & Spizzichino 1963 |
//! | [`optical_constants`] | Al n, k: Lorentz–Drude formula and table [`AL_RAKIC_1998`] | Rakić et al. 1998 |
//! | [`reduction`] | the measurement equation, Eq. (1) | the paper |
//! | [`response`] | the instrument's response: finite aperture and beam divergence, averaged by a polar product rule | Nicodemus et al. 1977, Stroud 1971 |
//! | [`albedo`] | directional albedo ρ(θi) = ∫ f cos θr dΩr ([`Model::directional_albedo`]) | Nicodemus et al. 1977 (NBS Monograph 160) |
//! | [`error`] | [`BrdfError`] | — |
//!
//! ## Conventions
//!
//! * **Angles.** Degrees at the API edge (names end in `_deg`), radians inside (`_rad`);
//!   wavelengths in nm (`_nm`). Zenith angles are signed and must lie in the open interval
//!   (−90°, 90°); azimuths are any finite angle.
//! * **In plane** the source is at φi = 0 and the detector at φr = 180°, so with signed θr the
//!   reflected direction is (−sin θr, 0, cos θr): θr > 0 is the far side of the normal from the
//!   source and θr = θi the specular peak (the paper's figures); θr < 0 is the back-scatter
//!   side (φr = φi). θ0 = |θi + θr|/2 and α = |θi − θr|/2 in plane.
//! * **Polarization.** Illumination is unpolarized (as in the paper); `S`/`P` put an s/p
//!   analyzer on the reflected beam. BRDF^s and BRDF^p are normalized per analyzer so that the
//!   unpolarized BRDF is their mean, (BRDF^s + BRDF^p)/2; each contains the full diffuse term
//!   ρd/π. In plane this is exactly the paper's Eq. (2) with F = R_s or R_p. In Mueller terms,
//!   BRDF = M00 and BRDF^{s,p} = M00 ± M10 ([`mueller`]).
//! * **Normalization** of every D: ∫ D(α) cos α dω = 1 over the hemisphere.
//! * **Errors.** Every fallible function returns [`BrdfError`]; no input makes the library panic
//!   or return NaN.
//!
//! ## Fast paths
//!
//! [`Model::eval_in_plane`] is the in-plane fast path (two `sincos`, one `exp` and one complex
//! square root for Beckmann + V-cavity + complex index). [`Model::eval_in_plane_scan`] evaluates
//! a θr scan at fixed θi, λ and analyzer (the index is looked up once) and
//! [`Model::eval_in_plane_batch`] a slice of arbitrary [`InPlanePoint`]s. For a fit, which
//! evaluates one curve's geometry hundreds of times, [`InPlaneScan`] computes the angles once
//! and [`Model::eval_scan`] evaluates a model on it.
//!
//! ## Gradients
//!
//! [`Model::eval_in_plane_with_gradient`], [`Model::eval_in_plane_scan_with_gradient`] and
//! [`Model::eval_scan_with_gradient`] return, with the values, the analytic derivatives with
//! respect to the flat parameter vector ([`ModelParams::param_names`]): ∂/∂ρd, ∂/∂ρs, ∂D/∂m of
//! every distribution, ∂G/∂m of the Smith functions, ∂R_s,p/∂n and ∂/∂k of the complex
//! Fresnel factor, and the coherent term's ∂/∂σ — the Jacobian of a fit in one pass.
//!
//! ## Features
//!
//! `serde` (on by default): `Serialize`/`Deserialize` for [`ModelParams`] and every type in it,
//! [`Model`] (as its parameters, validated on deserialization), [`Mueller`], [`BrdfParts`],
//! [`InPlanePoint`] and [`Eq1Reference`].
//!
//! ## Example
//!
//! ```
//! use specula_brdf::{Model, Polarization};
//! // The paper's four-parameter Beckmann model: ρd, ρs, m, n.
//! let model = Model::beckmann(0.02, 0.8, 0.15, 1.6)?;
//! let f_s = model.eval_in_plane(30.0, 30.0, 1550.0, Polarization::S)?;
//! let f_p = model.eval_in_plane(30.0, 30.0, 1550.0, Polarization::P)?;
//! assert!(f_s > f_p); // the paper's finding 6
//! # Ok::<(), specula_brdf::BrdfError>(())
//! ```

pub mod albedo;
pub mod coherent;
pub mod distribution;
pub mod elementary;
pub mod error;
pub mod fresnel;
pub mod geometry;
pub mod model;
pub mod mueller;
pub mod optical_constants;
pub mod reduction;
pub mod response;
pub mod shadowing;

pub use albedo::Albedo;
pub use coherent::CoherentSpecular;
pub use distribution::Distribution;
pub use error::BrdfError;
pub use fresnel::{FresnelAmplitudes, Reflectance};
pub use geometry::{Geometry, GeometryScan, InPlaneScan, Vec3, plane_weights};
pub use model::{
    BrdfParts, InPlanePoint, Index, Lobe, Model, ModelParams, Normalization, Polarization,
};
pub use mueller::Mueller;
pub use optical_constants::{AL_RAKIC_1998, aluminium_rakic_ld, aluminium_rakic_table};
pub use reduction::budget::{
    Eq1Budget, Eq1Readings, InstrumentUncertainty, LocalSlopes, Reading, UncertaintyConstants,
    eq1_budget,
};
pub use reduction::{Eq1Reference, eq1_sigma, eq1_signal, reduce_eq1};
pub use response::{Response, ResponseNode, ResponsePoints, ResponseScan, ResponseSpec};
pub use shadowing::Shadowing;
