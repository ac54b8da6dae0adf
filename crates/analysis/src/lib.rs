//! # specula-analysis — BRDF fitting and model comparison
//!
//! Fits the models of [`specula_brdf`] to measured curves of [`specula_data`] through the
//! generic least-squares solver [`specula_fit`], and compares models the way the founding
//! paper does (Liu, Liu & Zhou 2024, Fig. 5: the SSE of each facet distribution per sample),
//! and by AIC and BIC.
//!
//! * **A curve** ([`CurveData`]) is one in-plane θr scan at fixed sample, analyzer, λ and θi
//!   ([`curves`] extracts them from a [`specula_data::Dataset`] for any
//!   [`specula_data::Selection`]: one curve, a slice, or the whole cube).
//! * **A model family** ([`ModelSpec`]) is a distribution or two-lobe mixture ([`Family`]),
//!   a normalization (the paper's Eq. (2) or the standard microfacet one), an index model
//!   ([`FresnelSpec`]: real n, complex n + ik, or aluminium from Rakić 1998) and a shadowing
//!   function.
//! * **Fitting** ([`fit_curve`], [`fit_joint`]): log-space residuals by default
//!   (r = ln f_model − ln f_measured, weight f/σ — the delta-method σ of ln f; see
//!   "The objective" below), σ weights when present, the bounds of
//!   [`default_bounds`] (ρd, ρs ≥ 0; m ∈ [0.005, 2]; n ∈ [1, 20]; k ∈ [0, 200]), and
//!   starting values estimated from the curve's floor, peak height and peak width
//!   ([`estimate_start_from`]). Points where f ≤ 0 (log space) or where the model is
//!   undefined (|θ| ≥ 90°, θr = −θi under the paper's normalization) are excluded and
//!   counted in [`Exclusions`] — never silently.
//! * **Joint s + p fits** ([`fit_joint`], [`pair_sp`]) share every parameter — ρd, ρs, the
//!   roughness m and the index n + ik — across both analyzers (the paper fits them apart).
//! * **Comparison** ([`compare`]) per curve, per sample × analyzer and per sample by ΣSSE,
//!   ΣAIC and ΣBIC, with the best model per sample; [`Comparison::table`] prints it.
//! * **Material fits** ([`fit_material`], [`compare_material`]) fit one model to every point
//!   of a sample — any geometry, λ and analyzer — with the roughness shared and ρd, ρs and
//!   the index per band ([`MaterialSharing`]), and set the per-curve m beside the material m
//!   per θi.
//! * **Parameter spectra** ([`parameter_spectra`]) m(λ), n(λ), ρd(λ), ρs(λ) from per-λ fits.
//! * **Batches** ([`fit_curves`], [`fit_curves_models`], [`fit_joint_groups`],
//!   [`run_batch`]) run on all cores with the `parallel` feature (rayon, on by default),
//!   stop promptly when a [`BatchControl::cancel`] flag is set and report progress through
//!   a callback with strictly increasing counts.
//!
//! ## The objective
//!
//! specula-fit minimises Σ (wᵢ rᵢ)². With [`ResidualScale::Log`] (default)
//! rᵢ = ln f_model(θr,i) − ln f_measured,i and wᵢ = f_measured,i/σᵢ for f_measured > 0 (points
//! with f ≤ 0 are excluded and counted): by first-order propagation (JCGM 100:2008, GUM
//! §5.1.2) σ(ln f) ≈ σ_f/f, so wᵢ = 1/σ(ln fᵢ). With [`ResidualScale::Linear`],
//! rᵢ = f_model − f_measured, wᵢ = 1/σᵢ. σ weights are used when [`FitConfig::use_sigma`] is set
//! and every used point has a σ (the result's `weighted` says which). Model values below
//! [`LOG_FLOOR`] are floored before the logarithm (finite, merely large residuals).
//!
//! A curve's run-shared uncertainty ([`CurveData::sigma_run`], fully correlated between its
//! points) enters as a covariance: generalized least squares with V = diag(σ²) + s sᵀ, as
//! one nuisance variable per curve that scales the model (`fitting`'s "The run-shared
//! component"), and each parameter's uncertainty is reported statistical / systematic /
//! combined / expanded (k = 2) in [`Uncertainty`]; without u_run the systematic part is
//! not characterised (`None`).
//!
//! Each curve's angles are computed once ([`specula_brdf::InPlaneScan`]); each residual
//! evaluation builds the [`specula_brdf::Model`] on the stack ([`apply_params`]; no
//! allocation) and evaluates the whole scan with `eval_scan` into the solver's buffer. The
//! Jacobian is analytic ([`Differences::Analytic`], the default): one
//! `eval_scan_with_gradient` per curve gives ∂f/∂p for every parameter (ρd, ρs, m, ρs2, m2,
//! n, k, the rms height) from specula-brdf's closed-form derivatives; its values are
//! `eval_scan`'s, so each residual evaluation is that one scan and keeps the Jacobian for the
//! solver (`specula_fit::Model::residuals_and_jacobian`). [`Differences::Central`]
//! and [`Differences::Forward`] are the earlier semi-analytic Jacobian (∂f/∂ρd = 1/π and, for
//! one lobe without a coherent term, ∂f/∂ρs = (f − ρd/π)/ρs exactly; the other columns
//! central or forward differences with specula-fit's steps), kept as a cross-check.
//! ρd, ρs (ρs2) are iterated as p = eᵘ and m (m2) through a logistic map onto [0.005, 2], so a
//! parameter whose optimum is on its bound converges geometrically onto it instead of
//! creeping (the MINUIT transforms' dp/dq vanishes at the bound); a parameter that ends on its
//! bound is held there (reported `at_bound`, no standard error, not counted as free) and the
//! rest refitted, unless holding it costs SSE. The index n, k keeps specula-fit's bounded
//! transform.
//!
//! ## The search and the warnings
//!
//! Every fit searches for the global minimum ([`search`]: the estimate, the nested models'
//! optima, a variable-projection screen of the nonlinear parameters; [`Search`] sets it,
//! [`Search::single`] is one local fit) and says what the reader must know before trusting
//! the result ([`FitWarning`]: parameters on bounds, a collapsed lobe, undetermined or
//! correlated parameters, an index near 1, a weighted fit outside its σ).
//!
//! No I/O. Builds for `wasm32-unknown-unknown` with `--no-default-features` (no rayon:
//! batches run sequentially, with the same cancellation and progress).
//!
//! ## Example
//!
//! ```
//! use specula_analysis::{CurveData, CurveId, FitConfig, ModelSpec, fit_curve};
//! use specula_brdf::{Distribution, Model, Polarization};
//! let truth = Model::beckmann(0.02, 0.8, 0.15, 1.6)?;
//! let theta_r: Vec<f64> = (0..=80).map(|i| i as f64).collect();
//! let mut f = vec![0.0; theta_r.len()];
//! truth.eval_in_plane_scan(30.0, &theta_r, 1550.0, Polarization::S, &mut f)?;
//! let id = CurveId { sample: "x".into(), polarization: Polarization::S, lambda_nm: 1550.0, theta_i_deg: 30.0 };
//! let curve = CurveData::new(id, theta_r, f, vec![]).unwrap();
//! let fit = fit_curve(&curve, &ModelSpec::paper(Distribution::Beckmann), &FitConfig::default()).unwrap();
//! assert!((fit.params.lobe.m - 0.15).abs() < 1e-6);
//! # Ok::<(), specula_brdf::BrdfError>(())
//! ```

mod batch;
mod compare;
mod curve;
mod derived;
mod diagnose;
mod error;
mod fitting;
mod material;
mod request;
mod response;
pub mod search;
mod spec;
mod spectra;
mod start;
mod uncertainty;

pub use batch::{
    BatchControl, BatchOutcome, ProgressFn, fit_curves, fit_curves_models, fit_joint_groups,
    run_batch,
};
pub use compare::{
    Comparison, CurveComparison, FailureGroup, GroupSummary, ModelOutcome, ModelTotals, compare,
    comparison_from_fits,
};
pub use curve::{CurveData, CurveId, Exclusions, FilterCounts, PointFilter, curves};
pub use derived::{Derived, specular_f0_weights};
pub use diagnose::{
    COLLAPSED_SHARE, CORRELATION_LIMIT, F_LIMIT, F0_NEAR_ONE, FitWarning, N_NEAR_ONE,
    POOR_FIT_CHI2, WarningKind, f0_of,
};
pub use error::AnalysisError;
pub use fitting::{
    CurveFit, Differences, FitConfig, JointFit, LOG_FLOOR, ResidualScale, fit_curve,
    fit_curve_from, fit_joint, fit_joint_from, spec_of,
};
pub use material::{
    CurveRoughness, MATERIAL_STARTS, MAX_JACOBIAN_ENTRIES, MaterialBand, MaterialComparison,
    MaterialFit, MaterialPoints, MaterialSharing, ResidualStats, RoughnessDrift, Sharing,
    THETA_I_ROWS, ThetaIComparison, compare_material, fit_material,
};
pub use request::{
    Choice, ChoiceError, DistributionChoice, FitRequest, FresnelChoice, ModelChoice, ModelSet,
    NormalizationChoice, PolarizationChoice, ResponseRequest, ShadowingChoice,
};
pub use search::{AGREE_RTOL, AT_BEST_RTOL, Search, SearchStart, SearchSummary, StartOrigin};
pub use spec::{
    Family, FresnelSpec, K_MAX, Limit, M_BOUNDS, ModelSpec, N_BOUNDS, PARAM_NAMES, ParamLimits,
    apply_params, default_bounds, distribution_short_name,
};
pub use spectra::{
    ParameterSeries, ParameterSpectrum, joint_parameter_spectra, pair_sp, parameter_spectra,
};
pub use start::{CurveShape, N0_REAL, curve_shape, estimate_start_from, m_from_width};
pub use uncertainty::{COVERAGE_FACTOR, ParamUncertainty, Uncertainty};

/// Starting values for `spec` on `curve` from its shape (its usable points only).
///
/// # Errors
/// As [`estimate_start_from`].
pub fn estimate_start(
    curve: &CurveData,
    spec: &ModelSpec,
) -> Result<specula_brdf::ModelParams, AnalysisError> {
    let id = &curve.id;
    estimate_start_from(
        spec,
        id.theta_i_deg,
        id.lambda_nm,
        id.polarization,
        &curve.theta_r_deg,
        &curve.brdf,
    )
}
