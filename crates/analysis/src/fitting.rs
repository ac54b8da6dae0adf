//! Fitting one curve ([`fit_curve`]) or several curves with shared parameters
//! ([`fit_joint`], e.g. s + p), through specula-fit.
//!
//! ## The objective
//!
//! specula-fit minimises Σ (wᵢ rᵢ)². With [`ResidualScale::Log`] (the default: a BRDF spans
//! several decades between the specular peak and the diffuse floor, and linear residuals
//! would fit the peak only)
//!
//! ```text
//! rᵢ = ln f_model(θr,i) − ln f_measured,i,      wᵢ = f_measured,i / σᵢ,
//! ```
//!
//! for f_measured > 0; points with f ≤ 0 have no logarithm and are excluded and counted
//! ([`Exclusions::non_positive`]). The weight is 1/σ of ln f by the delta method,
//! σ_ln f ≈ σ_f / f (first-order propagation, e.g. JCGM 100:2008 (GUM) §5.1.2). With
//! [`ResidualScale::Linear`], rᵢ = f_model − f_measured and wᵢ = 1/σᵢ. Weights are used
//! when [`FitConfig::use_sigma`] is set and every used point has a σ; otherwise the fit is
//! unweighted (the result's `weighted` says which). A model value below 10⁻³⁰⁰ sr⁻¹
//! (underflow far outside a very narrow lobe) is taken as 10⁻³⁰⁰ in the logarithm, so the
//! residual stays finite and merely large.
//!
//! ## The run-shared component
//!
//! A point's uncertainty has a part independent from point to point (σ) and a part shared
//! by the whole run ([`CurveData::sigma_run`], u_run: L_o, L_dark, Ω_r, the mirror's
//! reflectance; `specula_brdf::reduction::budget`), fully correlated between the points of
//! a curve: the covariance of a curve is V = diag(σ²) + s sᵀ, sᵢ = u_run,i. With
//! [`FitConfig::use_sigma`] and σ and u_run at every used point, the fit is the generalized
//! least squares with that V, as [`specula_fit::fit_shared`] does it: one nuisance variable
//! β ~ N(0, 1) per curve and one extra residual row β (the equivalence, by the Woodbury
//! identity, and the split of the parameters' covariance into statistical and systematic
//! parts are in specula-fit's `shared` module). Otherwise the fit is the one above, bit
//! for bit.
//!
//! The shared part is a normalization, so it scales the **model**, by its relative size
//! εᵢ = u_run,i / f_measured,i: rᵢ = ln f_model,i + β εᵢ − ln f_measured,i in log space (the
//! model times e^(βε), exactly the GLS of ln f with V = diag((σ/f)²) + ε εᵀ) and
//! rᵢ = f_model,i (1 + β εᵢ) − f_measured,i in linear space (the GLS with
//! V = diag(σ²) + (ε∘f_model)(ε∘f_model)ᵀ at each p). Building V from the data,
//! sᵢ = εᵢ f_measured,i, with linear residuals biases the fitted scale (ρd, ρs) low:
//! Peelle's Pertinent Puzzle (G. D'Agostini, Nucl. Instrum. Meth. A 346, 306 (1994), who
//! shows that the normalization must act on the fitted function). The fitted β of each
//! curve is [`Uncertainty::shared_shift`] (in units of u_run); it is not a model
//! parameter.
//!
//! A joint fit ([`fit_joint`]) gets one β per curve: the curves' shared components are
//! taken as independent of each other. That is an approximation — s and p curves of one
//! run share the reference measurement and Ω_r, so their β are in truth correlated, and
//! the joint systematic uncertainty is then somewhat underestimated; a full treatment
//! needs the cross-curve covariance of u_run, which the dataset does not carry.
//!
//! Points at geometries where the model is undefined (|θ| ≥ 90°, the retro-reflection
//! point θr = −θi of the paper's normalization) are excluded and counted
//! ([`Exclusions::undefined_geometry`]); so are non-finite values.
//!
//! ## The evaluation path
//!
//! Each curve's angles are computed once, when it is prepared ([`InPlaneScan`]). Each
//! residual evaluation builds a [`Model`] from the flat parameters on the stack
//! ([`crate::apply_params`], [`Model::new`]: no allocation) and evaluates the scan with
//! [`Model::eval_scan`] into the solver's buffer, then takes logarithms in place.
//! The Jacobian is analytic ([`Differences::Analytic`], the default): one
//! [`Model::eval_scan_with_gradient`] per curve gives ∂f/∂p for every parameter
//! (ρd, ρs, m, ρs2, m2, n, k, the rms height), and ∂ ln f/∂p = (∂f/∂p)/f in log space.
//! Its values are those of [`Model::eval_scan`] bit for bit, so with the analytic Jacobian
//! every residual evaluation is that scan, and the Jacobian is kept for the solver
//! ([`specula_fit::Model::residuals_and_jacobian`]): the Jacobian the iteration then asks
//! for at the same point costs nothing more.
//! [`Differences::Central`] and [`Differences::Forward`] keep the earlier semi-analytic
//! Jacobian for comparison: ∂f/∂ρd = 1/π exactly (the diffuse term is ρd/π), and for a
//! single lobe without a coherent term ∂f/∂ρs = (f − ρd/π)/ρs exactly (f is linear in ρs);
//! the other columns central (forward) differences with specula-fit's step
//! h = ε^(1/3)·|p| (√ε·|p|), one-sided into the box at a bound. The buffers are allocated
//! once per fit.
//!
//! With [`FitConfig::response`] a curve's values are the instrument's average of the model
//! over its beam and aperture (`crate::response`, nodes computed once per curve when it is
//! prepared and read through its analyzer as a point set), and the analytic Jacobian is the
//! average of the nodes' analytic gradients.

use core::cell::{Cell, RefCell};
use core::f64::consts::FRAC_1_PI;

use serde::{Deserialize, Serialize};
use specula_brdf::elementary;
use specula_brdf::{
    BrdfError, InPlaneScan, Model, ModelParams, Polarization, ResponsePoints, ResponseSpec,
};
use specula_fit::{
    FitError, FitOptions, FitReport, Parameter, SharedComponent, ShiftKind, Termination,
};

use crate::derived::{Derived, f0_with_gradient, specular_f0_weights};
use crate::diagnose::{FitWarning, diagnose};
use crate::search::{AGREE_RTOL, Problem, Search, SearchSummary, StartOrigin, search};
use crate::spec::ParamLimits;
use crate::start::estimate_start_from;
use crate::uncertainty::Uncertainty;
use crate::{AnalysisError, CurveData, CurveId, Exclusions, ModelSpec, apply_params};

/// Model values are floored at this before the logarithm.
pub const LOG_FLOOR: f64 = 1e-300;

/// Residuals in log space (default) or linear space.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum ResidualScale {
    /// r = ln f_model − ln f_measured, w = f/σ.
    #[default]
    Log,
    /// r = f_model − f_measured, w = 1/σ.
    Linear,
}

/// How to fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitConfig {
    /// Log (default) or linear residuals.
    pub scale: ResidualScale,
    /// Weight by the measured σ when every used point has one (default true).
    pub use_sigma: bool,
    /// Solver options. The default here is specula-fit's with `ftol = xtol = gtol = 1e-8`
    /// (eight digits of SSE are plenty to rank models, and on an exact curve the iteration
    /// converges quadratically, so the parameters are still found to ~1e-8; the solver's own
    /// default of 30 ε spends iterations polishing noise). Set `multistart` for a
    /// multi-start fit.
    pub options: FitOptions,
    /// How the Jacobian is computed (default analytic).
    pub differences: Differences,
    /// Per-parameter bounds replacing [`crate::default_bounds`], and parameters held fixed
    /// (default none).
    pub limits: ParamLimits,
    /// How the global minimum is searched for (default: [`Search::default`], the global
    /// stage of [`crate::search`]). `options.multistart` is not used: each start of the
    /// search is one local fit.
    pub search: Search,
    /// The instrument's response (finite aperture, beam divergence) the model is convolved
    /// with: each curve's model values are the model averaged over the beam's cone and the
    /// detector's aperture (`specula_brdf::response`), its Jacobian the average of the
    /// nodes' analytic gradients. Default `None`: the point model, bit for bit as before.
    pub response: Option<ResponseSpec>,
}

/// How the Jacobian is computed: analytically (the default), or — for comparison and as a
/// cross-check — with finite differences for the columns other than ρd (and ρs of one lobe).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Differences {
    /// Every column analytic: one [`Model::eval_in_plane_scan_with_gradient`] per curve.
    #[default]
    Analytic,
    /// (r(p + h) − r(p − h))/2h, h = ε^(1/3)|p|: two scans per column, ~10 digits.
    Central,
    /// (r(p + h) − r(p))/h, h = √ε|p|: one scan per column, ~8 digits.
    Forward,
}

impl Default for FitConfig {
    fn default() -> Self {
        Self {
            scale: ResidualScale::Log,
            use_sigma: true,
            options: FitOptions {
                ftol: 1e-8,
                xtol: 1e-8,
                gtol: 1e-8,
                ..FitOptions::default()
            },
            differences: Differences::Analytic,
            limits: ParamLimits::default(),
            search: Search::default(),
            response: None,
        }
    }
}

/// The result of fitting one curve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurveFit {
    /// Which curve.
    pub id: CurveId,
    /// [`ModelSpec::name`] of the model.
    pub model_name: String,
    /// The model family.
    pub spec: ModelSpec,
    /// The fitted parameters (a [`Model`] via [`CurveFit::model`]).
    pub params: ModelParams,
    /// The starting values (estimated from the data unless given).
    pub start: ModelParams,
    /// Residual scale.
    pub scale: ResidualScale,
    /// Whether σ weights were used.
    pub weighted: bool,
    /// Points used.
    pub n_used: usize,
    /// Points left out, by reason.
    pub excluded: Exclusions,
    /// specula-fit's report (parameters ± standard errors, SSE, χ², AIC, BIC, …) of the
    /// result kept; its iteration and evaluation counts are totals over the whole search.
    /// Without a covariance (no standard errors) when the Jacobian is singular there.
    pub report: FitReport,
    /// What the reader must know before trusting the parameters (empty: nothing).
    #[serde(default)]
    pub warnings: Vec<FitWarning>,
    /// The starts of the search and where each ended.
    #[serde(default)]
    pub search: SearchSummary,
    /// ρs·F(0°) of each lobe with its propagated standard error
    /// ([`crate::specular_f0_weights`]): what is determined when n → 1 leaves ρs alone
    /// meaningless.
    #[serde(default)]
    pub derived: Vec<Derived>,
    /// The parameters' standard uncertainties split into statistical, systematic (the
    /// run-shared component; `None`: not characterised) and combined, and the expanded
    /// uncertainty U = k·u_c ([`Uncertainty`]).
    #[serde(default)]
    pub uncertainty: Uncertainty,
}

impl CurveFit {
    /// The fitted model.
    ///
    /// # Errors
    /// Never for a fit produced by this crate (the parameters were validated).
    pub fn model(&self) -> Result<Model, BrdfError> {
        Model::new(self.params)
    }
    /// Sum of squared (weighted) residuals of the objective.
    pub fn sse(&self) -> f64 {
        self.report.sse
    }
    /// Akaike information criterion (specula-fit's, lmfit's definition).
    pub fn aic(&self) -> f64 {
        self.report.aic
    }
    /// Bayesian information criterion.
    pub fn bic(&self) -> f64 {
        self.report.bic
    }
}

/// The result of a joint fit of several curves with one parameter set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointFit {
    /// The curves, in input order (the residual vector is their concatenation).
    pub ids: Vec<CurveId>,
    /// [`ModelSpec::name`].
    pub model_name: String,
    /// The model family.
    pub spec: ModelSpec,
    /// The fitted, shared parameters.
    pub params: ModelParams,
    /// The starting values.
    pub start: ModelParams,
    /// Residual scale.
    pub scale: ResidualScale,
    /// Whether σ weights were used.
    pub weighted: bool,
    /// Points used per curve.
    pub n_used: Vec<usize>,
    /// Points left out, per curve.
    pub excluded: Vec<Exclusions>,
    /// The report (as [`CurveFit::report`]).
    pub report: FitReport,
    /// As [`CurveFit::warnings`].
    #[serde(default)]
    pub warnings: Vec<FitWarning>,
    /// As [`CurveFit::search`].
    #[serde(default)]
    pub search: SearchSummary,
    /// As [`CurveFit::derived`] (at the first curve's λ).
    #[serde(default)]
    pub derived: Vec<Derived>,
    /// As [`CurveFit::uncertainty`], with one shared shift per curve.
    #[serde(default)]
    pub uncertainty: Uncertainty,
}

/// A curve's usable points.
#[derive(Debug, Clone)]
pub(crate) struct Prepared {
    pub theta_i_deg: f64,
    pub lambda_nm: f64,
    pub pol: Polarization,
    pub theta_r: Vec<f64>,
    /// The used points' angles, computed once for all the fit's evaluations.
    pub scan: InPlaneScan,
    pub y: Vec<f64>,
    /// ln y (log scale) or y.
    pub target: Vec<f64>,
    /// σ of each used point, if every one has a usable σ.
    pub sigma: Option<Vec<f64>>,
    /// The run-shared standard uncertainty of each used point, sr⁻¹, if σ is used and every
    /// used point has one ([`CurveData::sigma_run`]).
    pub sigma_run: Option<Vec<f64>>,
    pub excluded: Exclusions,
    /// The instrument response's nodes of the used points, read through the curve's
    /// analyzer ([`FitConfig::response`]).
    pub response: Option<ResponsePoints>,
}

impl Prepared {
    fn weights(&self, scale: ResidualScale) -> Option<Vec<f64>> {
        let s = self.sigma.as_ref()?;
        Some(point_weights(&self.y, s, scale))
    }
}

/// The weights of points with measured values `y` and standard uncertainties `sigma`:
/// f/σ (the delta-method 1/σ of ln f) in log space, 1/σ in linear space (the module
/// documentation, "The objective").
pub(crate) fn point_weights(y: &[f64], sigma: &[f64], scale: ResidualScale) -> Vec<f64> {
    match scale {
        ResidualScale::Log => y.iter().zip(sigma).map(|(y, s)| y / s).collect(),
        ResidualScale::Linear => sigma.iter().map(|s| 1.0 / s).collect(),
    }
}

/// Classifies every point of `curve` for `template`'s normalization and keeps the usable ones.
pub(crate) fn prepare(
    curve: &CurveData,
    template: &ModelParams,
    cfg: &FitConfig,
) -> Result<Prepared, AnalysisError> {
    let model = Model::new(*template)?;
    let response = crate::response::build(cfg.response)?;
    let id = &curve.id;
    let log = cfg.scale == ResidualScale::Log;
    let mut ex = Exclusions {
        out_of_plane: curve.out_of_plane,
        ..Exclusions::default()
    };
    let n = curve.len();
    let (mut theta_r, mut y, mut sigma, mut sigma_run) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for i in 0..n {
        let (tr, f) = (curve.theta_r_deg[i], curve.brdf[i]);
        if !(tr.is_finite() && f.is_finite()) {
            ex.non_finite += 1;
            continue;
        }
        if log && f <= 0.0 {
            ex.non_positive += 1;
            continue;
        }
        match model.eval_in_plane(id.theta_i_deg, tr, id.lambda_nm, id.polarization) {
            Ok(_) => {}
            Err(BrdfError::ZenithOutOfRange { .. } | BrdfError::SingularGeometry { .. }) => {
                ex.undefined_geometry += 1;
                continue;
            }
            Err(e) => return Err(AnalysisError::Model(e)),
        }
        // With a response, every ray of the beam and aperture must be above the horizon.
        if let Some(r) = &response
            && !crate::response::usable(r, id.theta_i_deg, tr)
        {
            ex.undefined_geometry += 1;
            continue;
        }
        theta_r.push(tr);
        y.push(f);
        sigma.push(curve.sigma.get(i).copied().flatten());
        sigma_run.push(curve.sigma_run.get(i).copied().flatten());
    }
    let sigma = if cfg.use_sigma
        && sigma
            .iter()
            .all(|s| s.is_some_and(|s| s.is_finite() && s > 0.0))
    {
        Some(sigma.into_iter().map(|s| s.unwrap_or(1.0)).collect())
    } else {
        None
    };
    let sigma_run = (sigma.is_some()
        && sigma_run
            .iter()
            .all(|s| s.is_some_and(|s| s.is_finite() && s >= 0.0)))
    .then(|| sigma_run.into_iter().map(|s| s.unwrap_or(0.0)).collect());
    let target = if log {
        y.iter().map(|v| v.ln()).collect()
    } else {
        y.clone()
    };
    // Every kept θr (and θi, if a point is kept) passed the model's zenith check above; with
    // none kept the fit fails later with `TooFewPoints`, so the scan's θi does not matter.
    let scan = if theta_r.is_empty() {
        InPlaneScan::new(0.0, &[])?
    } else {
        InPlaneScan::new(id.theta_i_deg, &theta_r)?
    };
    let response = match &response {
        Some(r) => Some(crate::response::scan(
            r,
            id.theta_i_deg,
            &theta_r,
            id.polarization,
        )?),
        None => None,
    };
    Ok(Prepared {
        theta_i_deg: id.theta_i_deg,
        lambda_nm: id.lambda_nm,
        pol: id.polarization,
        theta_r,
        scan,
        y,
        target,
        sigma,
        sigma_run,
        excluded: ex,
        response,
    })
}

/// Reusable buffers of an [`Objective`].
struct Scratch {
    /// Model values at `p_cache` (the last residual evaluation), if `cached`.
    f_cache: Vec<f64>,
    p_cache: Vec<f64>,
    cached: bool,
    /// Model values at the Jacobian's point.
    f: Vec<f64>,
    r_plus: Vec<f64>,
    r_minus: Vec<f64>,
    q: Vec<f64>,
}

/// The least-squares problem for specula-fit: one or more prepared curves, one model.
pub(crate) struct Objective<'a> {
    template: ModelParams,
    segments: &'a [Prepared],
    n_points: usize,
    n_params: usize,
    log: bool,
    differences: Differences,
    /// ρs (index 1) has the exact derivative (f − ρd/π)/ρs: one lobe, no coherent term.
    rho_s_exact: bool,
    /// Bounds of each parameter, for one-sided differences at a bound.
    bounds: Vec<(f64, f64)>,
    /// The map from the solver's unbounded variables to the parameters.
    tf: Vec<Tf>,
    /// Parameters pinned exactly on a bound (their solver variable is ignored).
    pins: Vec<Cell<Option<f64>>>,
    /// Held at the user's value ([`ParamLimits`]), not pinned on a bound by the fit.
    held: Vec<bool>,
    /// The lobe weights' solver variables measured against the index's F(0°) ([`Coupling`]).
    coupling: Option<Coupling>,
    observations: Vec<f64>,
    scratch: RefCell<Scratch>,
    /// The bound watch of [`polish`] ([`specula_fit::Model::stop_at`]): per parameter, the
    /// distances from its lower and upper bound within which a run stops once the
    /// parameter moves closer (0: that bound not watched).
    watch: Cell<Watch>,
    /// The free parameters' distances from their lower and upper bounds at the point the
    /// solver accepted last in this run (`None` before its first), and for how many
    /// accepted points in a row each has been within its watch distance and falling.
    watch_last: Cell<Option<(Watch, [[u8; 2]; MAX_PARAMS])>>,
    /// The minimum of the best start so far, which this run need only reach ([`polish`]).
    agree: Cell<Option<AgreeTarget>>,
    /// Whether the last run stopped on reaching it.
    agreed: Cell<bool>,
}

/// The best start's minimum, for a start whose agreeing with it ends the search: reached
/// where the SSE is within [`AGREE_RTOL`] above the best's (not below: a lower SSE is a
/// better minimum, which the run goes on to) and every parameter within `tol` of the best's.
#[derive(Debug, Clone, Copy)]
pub(crate) struct AgreeTarget {
    sse: f64,
    p: [f64; MAX_PARAMS],
    tol: [f64; MAX_PARAMS],
}

impl AgreeTarget {
    fn reached(&self, p: &[f64], sse: f64) -> bool {
        sse >= self.sse
            && sse <= self.sse * (1.0 + AGREE_RTOL)
            && p.iter()
                .zip(self.p.iter().zip(&self.tol))
                .all(|(x, (b, t))| (x - b).abs() <= *t)
    }
}

/// Largest flat parameter vector of a [`ModelParams`] (ρd, ρs, m, ρs2, m2, n, k, σ_h).
const MAX_PARAMS: usize = 8;

/// Per parameter, a distance from its lower and from its upper bound ([`Objective::watch`]).
type Watch = [[f64; 2]; MAX_PARAMS];

/// The change of variables between a bounded parameter p and the unbounded variable u the
/// solver iterates on:
///
/// * lower bound only: p = lo + eᵘ;
/// * both bounds: the logistic p = lo + (hi − lo)/(1 + e⁻ᵘ);
/// * none: p = u.
///
/// Unlike the MINUIT transforms (p = lo − 1 + √(u² + 1), p = lo + (sin u + 1)(hi − lo)/2),
/// whose dp/du vanishes *at* the bound — so that Levenberg–Marquardt creeps towards a bound
/// for thousands of evaluations when the optimum lies on it (ρd → 0 when a heavy-tailed lobe
/// explains the floor, m → 0.005 when a lobe fits a coherent spike) — these approach the
/// bound geometrically and the iteration stops on ftol within a few steps. The bounds are
/// never exceeded (eᵘ ≥ 0); the report is converted back to p (values, standard errors and
/// covariance by the chain rule, C_p = D C_u D with D = diag(dp/du) — exactly the
/// covariance from the Jacobian in p, since J_u = J_p D).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Tf {
    Identity,
    Exp { lo: f64 },
    Logistic { lo: f64, hi: f64 },
}

impl Tf {
    /// The weights ρd, ρs, ρs2 (and the rms height) get p = lo + eᵘ and the roughness m, m2
    /// the logistic; the index n, k keeps specula-fit's own (MINUIT) bounds — its bounded,
    /// periodic transform keeps the iteration from leaping between the metal (n ≈ 1.5,
    /// k ≈ 15) and dielectric (n → 20, k → 0) branches of the Fresnel factor, which an
    /// unbounded variable lets it do.
    fn for_param(name: &str, lo: f64, hi: f64) -> Self {
        match name {
            "n" | "k" => Self::Identity,
            _ => match (lo.is_finite(), hi.is_finite()) {
                (true, true) => Self::Logistic { lo, hi },
                (true, false) => Self::Exp { lo },
                _ => Self::Identity,
            },
        }
    }
    #[inline]
    fn to_p(self, u: f64) -> f64 {
        match self {
            Self::Identity => u,
            Self::Exp { lo } => lo + elementary::exp(u),
            Self::Logistic { lo, hi } => lo + (hi - lo) / (1.0 + elementary::exp(-u)),
        }
    }
    #[inline]
    fn dp_du(self, u: f64) -> f64 {
        match self {
            Self::Identity => 1.0,
            Self::Exp { .. } => elementary::exp(u),
            Self::Logistic { lo, hi } => {
                let e = elementary::exp(-u.abs());
                (hi - lo) * e / ((1.0 + e) * (1.0 + e))
            }
        }
    }
    /// u of a p strictly inside the box.
    fn to_u(self, p: f64) -> f64 {
        match self {
            Self::Identity => p,
            Self::Exp { lo } => (p - lo).ln(),
            Self::Logistic { lo, hi } => ((p - lo) / (hi - p)).ln(),
        }
    }
}

/// The solver's variables of the lobe weights, measured against the index's normal-incidence
/// reflectance: for a model with a free index n (or n + ik) the weight ρs of each lobe is
///
/// ρs = T(v − L(n, k)),  L = ln(F₀ + F0_FLOOR),  F₀ = ((n − 1)² + k²) / ((n + 1)² + k²),
///
/// where T is the weight's own transform ([`Tf`]) and v the solver's variable. The specular
/// term is ρs·F(θ₀; n, k)·D·G/N (the paper's Eq. (2), `specula_brdf::model`), and
/// F(θ₀) varies with n mostly through its value at normal incidence F₀ (Born & Wolf,
/// *Principles of Optics*, 7th ed., §1.5.3 and §14.2): the data fix ρs·F₀ far better than ρs and
/// n apart — their correlation in a fit of the demo's curves is −0.999 to −0.9998, the
/// direction [`crate::specular_f0_weights`] reports as determined. Where T is eᵘ
/// (p = lo + eᵘ with lo = 0), v = ln ρs + L = ln(ρs·(F₀ + floor)): the solver iterates on the
/// determined combination and on n, along axes it can scale, instead of down a valley. The
/// map is smooth and one to one for every (v, n, k) and keeps T's bounds exactly; the
/// floor keeps L finite at n = 1, k = 0 (F₀ = 0), where no lobe can be seen.
///
/// Its Jacobian ∂p/∂u ([`Objective::dp_du`]) is the identity but for ∂ρs/∂v = T′ and
/// ∂ρs/∂n = −T′·∂L/∂n, ∂ρs/∂k = −T′·∂L/∂k, with ∂L/∂x = (∂F₀/∂x)/(F₀ + floor) and ∂F₀/∂x
/// from [`crate::derived`]'s `f0_with_gradient`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Coupling {
    /// Flat indices of ρs, ρs2, ρs3 (those the model has).
    weights: [Option<usize>; 3],
    /// Flat index of n.
    n: usize,
    /// Flat index of k, for a complex index.
    k: Option<usize>,
}

/// Floor added to F₀ in [`Coupling`]'s logarithm (F₀ of n = 1.066; below it the weights
/// are measured as ρs itself): finite at n = 1, and small against the F₀ of any material
/// the explorer fits (0.04 for glass, ≥ 0.6 for metals).
const F0_FLOOR: f64 = 1e-3;

impl Coupling {
    /// For parameter names with an index n (the weights ρs… follow it); `None` without one.
    fn of(names: &[&str]) -> Option<Self> {
        let at = |x: &str| names.iter().position(|n| *n == x);
        Some(Self {
            n: at("n")?,
            weights: [at("rho_s"), at("rho_s2"), at("rho_s3")],
            k: at("k"),
        })
    }

    /// L(n, k) = ln(F₀ + floor) and ∂L/∂n, ∂L/∂k at the flat parameters `p`.
    fn ln_f0(&self, p: &[f64]) -> (f64, f64, f64) {
        let k = self.k.map_or(0.0, |j| p[j]);
        let (f0, df0_dn, df0_dk) = f0_with_gradient(p[self.n], k);
        let g = f0 + F0_FLOOR;
        (g.ln(), df0_dn / g, df0_dk / g)
    }

    fn weights(&self) -> impl Iterator<Item = usize> + '_ {
        self.weights.iter().flatten().copied()
    }
}

/// [`Objective::chain_rule`]'s factors, the same for every row.
struct Chain<'f> {
    /// ∂p_j/∂u_j (1 for a pinned parameter).
    diag: [f64; MAX_PARAMS],
    /// (w, 0 for n or 1 for k, ∂p_w/∂u_t) of [`Coupling`].
    off_diag: [(usize, usize, f64); 6],
    n_off: usize,
    /// The flat indices of n and k (`usize::MAX`: none).
    targets: [usize; 2],
    /// The model values, when the rows are ∂f/∂p of a log-space fit.
    inv: Option<&'f [f64]>,
}

impl Chain<'_> {
    /// Every row of `out` (N entries each): (∂f/∂p)/f in log space, then times ∂p/∂u.
    fn rows<const N: usize>(&self, out: &mut [f64]) {
        let off = &self.off_diag[..self.n_off];
        let diag: [f64; N] = core::array::from_fn(|j| self.diag[j]);
        for (i, row) in out.chunks_exact_mut(N).enumerate() {
            let s = self.inv.map_or(1.0, |f| {
                let fi = f[i];
                if fi > LOG_FLOOR { 1.0 / fi } else { 0.0 }
            });
            let v: [f64; N] = core::array::from_fn(|j| row[j] * s);
            let mut add = [0.0; 2];
            for &(w, a, dw) in off {
                add[a] += v[w] * dw;
            }
            for ((r, &vj), &g) in row.iter_mut().zip(&v).zip(&diag) {
                *r = vj * g;
            }
            for (&t, &x) in self.targets.iter().zip(&add) {
                if t < N {
                    row[t] = v[t] * diag[t] + x;
                }
            }
        }
    }
}

impl<'a> Objective<'a> {
    pub(crate) fn new(
        template: ModelParams,
        segments: &'a [Prepared],
        log: bool,
        differences: Differences,
        limits: &ParamLimits,
    ) -> Result<Self, AnalysisError> {
        let n_points = segments.iter().map(|s| s.theta_r.len()).sum();
        let names = template.param_names();
        let n_params = names.len();
        let bounds: Vec<(f64, f64)> = names
            .iter()
            .map(|n| limits.bounds(n))
            .collect::<Result<_, _>>()
            .map_err(AnalysisError::InvalidInput)?;
        let tf = names
            .iter()
            .zip(&bounds)
            .map(|(name, &(lo, hi))| Tf::for_param(name, lo, hi))
            .collect();
        let observations = segments
            .iter()
            .flat_map(|s| s.target.iter().copied())
            .collect();
        Ok(Self {
            template,
            segments,
            n_points,
            n_params,
            log,
            differences,
            rho_s_exact: template.n_lobes() == 1 && template.coherent.is_none(),
            bounds,
            tf,
            pins: names
                .iter()
                .map(|n| Cell::new(limits.get(n).fixed))
                .collect(),
            held: names
                .iter()
                .map(|n| limits.get(n).fixed.is_some())
                .collect(),
            coupling: Coupling::of(&names),
            observations,
            scratch: RefCell::new(Scratch {
                f_cache: vec![0.0; n_points],
                p_cache: vec![f64::NAN; n_params],
                cached: false,
                f: vec![0.0; n_points],
                r_plus: vec![0.0; n_points],
                r_minus: vec![0.0; n_points],
                q: vec![0.0; n_params],
            }),
            watch: Cell::new([[0.0; 2]; MAX_PARAMS]),
            watch_last: Cell::new(None),
            agree: Cell::new(None),
            agreed: Cell::new(false),
        })
    }

    /// Sets the bound watch's distances (see [`Objective::watch`]; all 0 turns it off) and
    /// starts a new run of it.
    fn set_watch(&self, tol: Watch) {
        self.watch.set(tol);
        self.watch_last.set(None);
    }

    /// The weighted sum of squares at the parameters `p` (`None` where the model is invalid).
    fn sse_at(&self, p: &[f64], weights: Option<&[f64]>) -> Option<f64> {
        let mut r = vec![0.0; self.n_points];
        if !self.values(p, &mut r) {
            return None;
        }
        self.to_residuals(&mut r);
        let sse = match weights {
            Some(w) => r.iter().zip(w).map(|(r, w)| (r * w) * (r * w)).sum(),
            None => r.iter().map(|r| r * r).sum(),
        };
        Some(sse).filter(|s: &f64| s.is_finite())
    }

    /// The parameters of the solver's variables `u`, in `buf` ([`Tf`], then the weights
    /// through [`Coupling`] at the index reached).
    fn params_of<'b>(&self, u: &[f64], buf: &'b mut [f64; MAX_PARAMS]) -> &'b [f64] {
        let n = u.len().min(MAX_PARAMS);
        for (((b, tf), &uj), pin) in buf.iter_mut().zip(&self.tf).zip(&u[..n]).zip(&self.pins) {
            *b = pin.get().unwrap_or_else(|| tf.to_p(uj));
        }
        if let Some(c) = &self.coupling {
            let (l, _, _) = c.ln_f0(&buf[..n]);
            for j in c.weights.into_iter().flatten() {
                if self.pins[j].get().is_none() {
                    buf[j] = self.tf[j].to_p(u[j] - l);
                }
            }
        }
        &buf[..n]
    }

    /// The parameters of solver variables `u` (pinned ones at their pin).
    fn p_of_u(&self, u: &[f64]) -> Vec<f64> {
        let mut buf = [0.0; MAX_PARAMS];
        self.params_of(u, &mut buf).to_vec()
    }

    /// The solver variables of parameters `p` (inverse of [`Objective::params_of`]).
    fn u_of_p(&self, p: &[f64]) -> Vec<f64> {
        let mut u: Vec<f64> = p.iter().zip(&self.tf).map(|(&v, t)| t.to_u(v)).collect();
        if let Some(c) = &self.coupling {
            let (l, _, _) = c.ln_f0(p);
            for j in c.weights.into_iter().flatten() {
                u[j] += l;
            }
        }
        u
    }

    /// Releases a pin of [`Objective::pin`].
    fn unpin(&self, j: usize) {
        if let Some(c) = self.pins.get(j) {
            c.set(None);
        }
    }

    /// Pins parameter `j` at `value`; returns the (ignored) solver variable to hold fixed.
    fn pin(&self, j: usize, value: f64) -> f64 {
        if let Some(c) = self.pins.get(j) {
            c.set(Some(value));
        }
        0.0
    }

    /// Model values (not residuals) at `p` into `out`; false if the model is invalid there.
    fn values(&self, p: &[f64], out: &mut [f64]) -> bool {
        let Ok(model) = Model::new(apply_params(&self.template, p)) else {
            return false;
        };
        // The scans' point values, or the response's averages where a curve has one.
        crate::response::values(&model, self.segments, out)
    }

    /// Residuals from model values, in place.
    fn to_residuals(&self, out: &mut [f64]) {
        let mut off = 0;
        for seg in self.segments {
            let len = seg.theta_r.len();
            let o = &mut out[off..off + len];
            if self.log {
                for (v, t) in o.iter_mut().zip(&seg.target) {
                    *v = elementary::ln(v.max(LOG_FLOOR)) - t;
                }
            } else {
                for (v, t) in o.iter_mut().zip(&seg.target) {
                    *v -= t;
                }
            }
            off += len;
        }
    }
}

impl specula_fit::Model for Objective<'_> {
    fn n_params(&self) -> usize {
        self.n_params
    }
    fn n_points(&self) -> usize {
        self.n_points
    }
    fn residuals(&self, u: &[f64], out: &mut [f64]) {
        let mut s = self.scratch.borrow_mut();
        let mut buf = [0.0; MAX_PARAMS];
        let p = self.params_of(u, &mut buf);
        if self.values(p, out) {
            // The finite-difference Jacobians reuse these values (the analytic one has its own).
            if self.differences != Differences::Analytic {
                s.f_cache.copy_from_slice(out);
                s.p_cache.copy_from_slice(u);
                s.cached = true;
            }
            self.to_residuals(out);
        } else {
            s.cached = false;
            out.fill(f64::NAN);
        }
    }
    fn jacobian(&self, u: &[f64], out: &mut [f64]) -> bool {
        let mut guard = self.scratch.borrow_mut();
        let s = &mut *guard;
        let mut buf = [0.0; MAX_PARAMS];
        let p = self.params_of(u, &mut buf);
        if self.differences == Differences::Analytic {
            if !self.gradient(p, &mut s.f, out) {
                out.fill(f64::NAN);
                return true;
            }
            self.chain_rule(u, p, Some(&s.f), out);
        } else if !self.differences_jacobian(u, p, s, out) {
            out.fill(f64::NAN);
            return true;
        } else {
            self.chain_rule(u, p, None, out);
        }
        true
    }
    /// With the analytic Jacobian, both from the one gradient scan per segment (its values
    /// are `eval_scan`'s bit for bit, so the residuals are those of `residuals`).
    fn residuals_and_jacobian(&self, u: &[f64], out: &mut [f64], jac: &mut [f64]) -> bool {
        if self.differences != Differences::Analytic {
            return false;
        }
        let mut buf = [0.0; MAX_PARAMS];
        let p = self.params_of(u, &mut buf);
        if self.gradient(p, out, jac) {
            self.chain_rule(u, p, Some(out), jac);
            self.to_residuals(out);
        } else {
            out.fill(f64::NAN);
            jac.fill(f64::NAN);
        }
        true
    }
    fn observations(&self) -> Option<&[f64]> {
        Some(&self.observations)
    }
    /// Stop where the run has reached the best start's minimum ([`Objective::agree`]), or
    /// where the bound watch says so ([`Objective::watch`]): a watched free parameter has
    /// come within its distance of a bound and closer to it at [`WATCH_STEPS`] accepted
    /// points in a row.
    fn stop_at(&self, u: &[f64], sse: f64) -> bool {
        let agree = self.agree.get();
        let tol = self.watch.get();
        let watching = tol.iter().flatten().any(|&t| t > 0.0);
        if agree.is_none() && !watching {
            return false;
        }
        let mut buf = [0.0; MAX_PARAMS];
        let p = self.params_of(u, &mut buf);
        if agree.is_some_and(|a| a.reached(p, sse)) {
            self.agreed.set(true);
            return true;
        }
        if !watching {
            return false;
        }
        let mut d = [[f64::INFINITY; 2]; MAX_PARAMS];
        for (j, &pj) in p.iter().enumerate() {
            if self.pins[j].get().is_none() {
                let (lo, hi) = self.bounds[j];
                d[j] = [pj - lo, hi - pj];
            }
        }
        let Some((last, mut streak)) = self.watch_last.get() else {
            self.watch_last.set(Some((d, [[0; 2]; MAX_PARAMS])));
            return false;
        };
        let mut stop = false;
        for j in 0..p.len() {
            for side in 0..2 {
                let closing =
                    tol[j][side] > 0.0 && d[j][side] <= tol[j][side] && d[j][side] < last[j][side];
                streak[j][side] = if closing {
                    streak[j][side].saturating_add(1)
                } else {
                    0
                };
                stop |= streak[j][side] >= WATCH_STEPS;
            }
        }
        self.watch_last.set(Some((d, streak)));
        stop
    }
}

impl Objective<'_> {
    /// The model's gradient ∂f/∂p at `p` into `out` (model values into `f`); false if the
    /// model is invalid there. [`Objective::chain_rule`] with `f` makes it ∂r/∂u.
    fn gradient(&self, p: &[f64], f: &mut [f64], out: &mut [f64]) -> bool {
        let Ok(model) = Model::new(apply_params(&self.template, p)) else {
            return false;
        };
        // Each segment's analytic gradient: of the point values, or of the instrument's
        // response average.
        crate::response::jacobian(&model, self.segments, f, out)
    }

    /// ∂p/∂u at the solver's variables `u` ([`Tf`] and [`Coupling`]), row-major
    /// (`out[a * n + b]` = ∂p_a/∂u_b); rows and columns of pinned parameters are zero.
    fn dp_du(&self, u: &[f64]) -> [f64; MAX_PARAMS * MAX_PARAMS] {
        let mut buf = [0.0; MAX_PARAMS];
        let p = self.params_of(u, &mut buf);
        self.dp_du_at(u, p)
    }

    /// [`Objective::dp_du`] with the parameters `p` of `u` already at hand.
    fn dp_du_at(&self, u: &[f64], p: &[f64]) -> [f64; MAX_PARAMS * MAX_PARAMS] {
        let n = self.n_params;
        let mut d = [0.0; MAX_PARAMS * MAX_PARAMS];
        let free = |j: usize| self.pins[j].get().is_none();
        let (l, dl_dn, dl_dk) = self.coupling.map_or((0.0, 0.0, 0.0), |c| c.ln_f0(p));
        for (j, (tf, &uj)) in self.tf.iter().zip(u).enumerate() {
            if free(j) {
                let weight = self.coupling.is_some_and(|c| c.weights().any(|w| w == j));
                d[j * n + j] = tf.dp_du(if weight { uj - l } else { uj });
            }
        }
        if let Some(c) = &self.coupling {
            for w in c.weights().filter(|&w| free(w)) {
                let t = d[w * n + w];
                if free(c.n) {
                    d[w * n + c.n] = -t * dl_dn;
                }
                if let Some(k) = c.k.filter(|&k| free(k)) {
                    d[w * n + k] = -t * dl_dk;
                }
            }
        }
        d
    }

    /// Chain rule to the solver's variables, in place, one pass over the rows: with `f`
    /// (the model values of the analytic gradient ∂f/∂p) each row first becomes ∂r/∂p, in
    /// log space ∂ ln f/∂p = (∂f/∂p)/f (0 below [`LOG_FLOOR`], where the floored residual is
    /// constant); then each row times ∂p/∂u at `u` (`p` its parameters;
    /// [`Objective::dp_du`]). A pinned parameter's column is left as it is: the solver does
    /// not read it.
    fn chain_rule(&self, u: &[f64], p: &[f64], f: Option<&[f64]>, out: &mut [f64]) {
        let n = self.n_params;
        let d = self.dp_du_at(u, p);
        let mut diag = [1.0; MAX_PARAMS];
        let mut scaled = false;
        for (j, g) in diag[..n].iter_mut().enumerate() {
            if self.pins[j].get().is_none() {
                *g = d[j * n + j];
                scaled |= *g != 1.0;
            }
        }
        // ∂p/∂u is diagonal but for the weights' entries under n and k ([`Coupling`]; zero
        // where either is pinned): ∂r/∂u_n gains Σ_w ∂r/∂p_w ∂p_w/∂u_n (and ∂r/∂u_k
        // likewise). Those entries as (w, 0 for n or 1 for k, ∂p_w/∂u_t), once for all rows.
        let mut off_diag = [(0, 0, 0.0); 6];
        let mut n_off = 0;
        let mut targets = [usize::MAX; 2];
        if let Some(c) = &self.coupling {
            targets = [c.n, c.k.unwrap_or(usize::MAX)];
            for w in c.weights() {
                for (a, &t) in targets.iter().enumerate().filter(|(_, t)| **t < n) {
                    off_diag[n_off] = (w, a, d[w * n + t]);
                    n_off += 1;
                }
            }
        }
        if !scaled && self.coupling.is_none() && !(self.log && f.is_some()) {
            return;
        }
        let chain = Chain {
            diag,
            off_diag,
            n_off,
            targets,
            inv: f.filter(|_| self.log),
        };
        // The row length a constant: each row's loop unrolled.
        match n {
            1 => chain.rows::<1>(out),
            2 => chain.rows::<2>(out),
            3 => chain.rows::<3>(out),
            4 => chain.rows::<4>(out),
            5 => chain.rows::<5>(out),
            6 => chain.rows::<6>(out),
            7 => chain.rows::<7>(out),
            _ => chain.rows::<MAX_PARAMS>(out),
        }
    }

    /// The semi-analytic Jacobian ∂r/∂p of [`Differences::Central`] and
    /// [`Differences::Forward`]; false if the model is invalid at `p` or a step.
    fn differences_jacobian(&self, u: &[f64], p: &[f64], s: &mut Scratch, out: &mut [f64]) -> bool {
        let n = self.n_params;
        let central = self.differences == Differences::Central;
        // The solver asks for the Jacobian where it last evaluated the residuals: reuse f.
        if s.cached && s.p_cache == u {
            s.f.copy_from_slice(&s.f_cache);
        } else if !self.values(p, &mut s.f) {
            return false;
        }
        s.q.copy_from_slice(p);
        // Exact columns: ρd (index 0; the diffuse term is ρd/π) and, for one lobe, ρs.
        let rho_d = p[0];
        let rho_s = p[1];
        let exact_rho_s = self.rho_s_exact && rho_s > 0.0;
        for (i, &fi) in s.f.iter().enumerate() {
            // In log space ∂ ln f/∂p = (∂f/∂p) / f.
            let scale = if self.log {
                1.0 / fi.max(LOG_FLOOR)
            } else {
                1.0
            };
            out[i * n] = FRAC_1_PI * scale;
            if exact_rho_s {
                out[i * n + 1] = (fi - rho_d * FRAC_1_PI) / rho_s * scale;
            }
        }
        let first_fd = if exact_rho_s { 2 } else { 1 };
        // specula-fit's steps: ε^(1/3)|p| central, √ε|p| forward.
        let rel = if central {
            f64::EPSILON.cbrt()
        } else {
            f64::EPSILON.sqrt()
        };
        for j in first_fd..n {
            let pj = p[j];
            let h0 = rel * if pj == 0.0 { 1.0 } else { pj.abs() };
            let (lo, hi) = self.bounds[j];
            let up_ok = pj + h0 <= hi;
            let down_ok = pj - h0 >= lo;
            let (h, ok) = if central && up_ok && down_ok {
                let (pp, pm) = (pj + h0, pj - h0);
                s.q[j] = pp;
                let a = self.values(&s.q, &mut s.r_plus);
                s.q[j] = pm;
                let b = self.values(&s.q, &mut s.r_minus);
                (pp - pm, a && b)
            } else {
                // Forward (or one-sided into the box at a bound).
                let pd = if up_ok || !down_ok { pj + h0 } else { pj - h0 };
                s.q[j] = pd;
                let a = self.values(&s.q, &mut s.r_plus);
                s.r_minus.copy_from_slice(&s.f);
                (pd - pj, a)
            };
            s.q[j] = pj;
            if !ok {
                return false;
            }
            self.to_residuals(&mut s.r_plus);
            self.to_residuals(&mut s.r_minus);
            for i in 0..self.n_points {
                out[i * n + j] = (s.r_plus[i] - s.r_minus[i]) / h;
            }
        }
        true
    }
}

/// Keeps a starting value strictly inside its box.
fn interior(v: f64, lo: f64, hi: f64) -> f64 {
    if hi.is_finite() && lo.is_finite() {
        let span = hi - lo;
        v.clamp(lo + 1e-4 * span, hi - 1e-4 * span)
    } else if lo.is_finite() && v <= lo {
        lo + 1e-9 * lo.abs().max(1.0)
    } else {
        v
    }
}

/// Converts the solver's report in the unbounded variables u back to the parameters p
/// (see [`Tf`] and [`Coupling`]): values and starting values through the map, the
/// covariance (and, with shared components, its statistical part) by the chain rule
/// C_p = D C_u Dᵀ with D = ∂p/∂u of the free parameters ([`Objective::dp_du`]) — exactly the
/// covariance from the Jacobian in p, since J_u = J_p D — and the standard errors,
/// correlations and systematic parts from it. `at_bound` is set when a value is within
/// [`AT_BOUND_RTOL`] ([`AT_BOUND_RTOL_INDEX`] for n, k) of its bound (relative to the box
/// width, or to its starting value for a one-sided bound).
fn to_parameter_space(mut r: FitReport, obj: &Objective<'_>) -> FitReport {
    let (tf, bounds) = (&obj.tf[..], &obj.bounds[..]);
    let u: Vec<f64> = r.params.iter().map(|p| p.value).collect();
    let values = obj.p_of_u(&u);
    let inits = obj.p_of_u(&r.params.iter().map(|p| p.init).collect::<Vec<_>>());
    let n = obj.n_params;
    let d = obj.dp_du(&u);
    // D restricted to the free parameters, in the covariance's order.
    let free: Vec<usize> = (0..n).filter(|&j| !r.params[j].fixed).collect();
    let to_p = |c: &[Vec<f64>]| -> Vec<Vec<f64>> {
        let k = free.len();
        let dc: Vec<Vec<f64>> = (0..k)
            .map(|a| {
                (0..k)
                    .map(|b| (0..k).map(|m| d[free[a] * n + free[m]] * c[m][b]).sum())
                    .collect()
            })
            .collect();
        (0..k)
            .map(|a| {
                (0..k)
                    .map(|b| (0..k).map(|m| dc[a][m] * d[free[b] * n + free[m]]).sum())
                    .collect()
            })
            .collect()
    };
    let square =
        |c: &Vec<Vec<f64>>| c.len() == free.len() && c.iter().all(|r| r.len() == free.len());
    let covariance = r.covariance.as_ref().filter(|c| square(c)).map(|c| to_p(c));
    let statistical = r
        .shared
        .as_ref()
        .and_then(|s| s.covariance_statistical.as_ref())
        .filter(|c| square(c))
        .map(|c| to_p(c));
    for (j, ((((p, t), &(lo, hi)), pin), &held)) in r
        .params
        .iter_mut()
        .zip(tf)
        .zip(bounds)
        .zip(&obj.pins)
        .zip(&obj.held)
        .enumerate()
    {
        if let Some(v) = pin.get() {
            p.value = v;
            p.init = v;
            p.stderr = None;
            p.stderr_statistical = None;
            p.stderr_systematic = None;
            p.min = lo.is_finite().then_some(lo);
            p.max = hi.is_finite().then_some(hi);
            p.fixed = true;
            p.at_bound = !held;
            continue;
        }
        let init = inits[j];
        p.value = values[j];
        p.init = init;
        // Standard errors come from the covariance (specula-fit gives none without one).
        match (free.iter().position(|&f| f == j), &covariance) {
            (Some(a), Some(c)) => {
                let v = c[a][a].max(0.0);
                let stat = statistical.as_ref().map(|s| s[a][a].max(0.0));
                p.stderr = p.stderr.map(|_| v.sqrt());
                p.stderr_statistical = p.stderr_statistical.and(stat.map(f64::sqrt));
                p.stderr_systematic = p
                    .stderr_systematic
                    .and(stat.map(|s| (v - s).max(0.0).sqrt()));
            }
            _ => {
                p.stderr = None;
                p.stderr_statistical = None;
                p.stderr_systematic = None;
            }
        }
        p.min = lo.is_finite().then_some(lo);
        p.max = hi.is_finite().then_some(hi);
        let scale = if hi.is_finite() && lo.is_finite() {
            hi - lo
        } else {
            init.abs().max(1e-12)
        };
        let rel = if *t == Tf::Identity {
            AT_BOUND_RTOL_INDEX
        } else {
            AT_BOUND_RTOL
        };
        p.at_bound = !p.fixed
            && ((lo.is_finite() && p.value - lo <= rel * scale)
                || (hi.is_finite() && hi - p.value <= rel * scale));
    }
    if let Some(c) = covariance {
        r.correlation = Some(specula_fit::correlation(&c));
        r.covariance = Some(c);
    }
    if let (Some(c), Some(s)) = (statistical, r.shared.as_mut()) {
        s.covariance_statistical = Some(c);
    }
    if let Some(ms) = &mut r.multistart {
        for st in &mut ms.starts {
            st.start = obj.p_of_u(&st.start);
            if let Some(p) = &mut st.params {
                *p = obj.p_of_u(p);
            }
        }
    }
    r
}

/// The weights of the concatenated segments (`None`: unweighted).
pub(crate) fn weights_of(segments: &[Prepared], scale: ResidualScale) -> Option<Vec<f64>> {
    segments
        .iter()
        .map(|s| s.weights(scale))
        .collect::<Option<Vec<Vec<f64>>>>()
        .map(|w| w.concat())
}

/// The curves' run-shared components for [`specula_fit::fit_shared`]: one per segment, its
/// points' relative standard uncertainties εᵢ = u_run,i / f_measured,i applied to the model
/// (see the module documentation, "The run-shared component") — additive in log space
/// (ln(f·e^(βε)) = ln f + βε), scaling the model in linear space (f·(1 + βε)). None (an empty
/// list: today's weighted or unweighted fit) unless every segment has σ and u_run.
pub(crate) fn shared_components(
    segments: &[Prepared],
    scale: ResidualScale,
) -> Vec<SharedComponent> {
    let mut off = 0;
    let mut out = Vec::with_capacity(segments.len());
    for s in segments {
        let Some(u) = &s.sigma_run else {
            return Vec::new();
        };
        let len = s.y.len();
        out.push(shared_component(off..off + len, u, &s.y, scale));
        off += len;
    }
    out
}

/// One curve's run-shared component over the residual rows `points`: its points' relative
/// uncertainties εᵢ = u_run,i / f_measured,i (`u`, `y`), additive in log space and scaling
/// the model in linear space ([`shared_components`]).
pub(crate) fn shared_component(
    points: core::ops::Range<usize>,
    u: &[f64],
    y: &[f64],
    scale: ResidualScale,
) -> SharedComponent {
    let kind = match scale {
        ResidualScale::Log => ShiftKind::Additive,
        ResidualScale::Linear => ShiftKind::Multiplicative,
    };
    SharedComponent {
        points,
        uncertainty: u.iter().zip(y).map(|(u, y)| u / y).collect(),
        kind,
    }
}

/// One local fit: Levenberg–Marquardt from one start, with every parameter that ends on its
/// bound held there and the others refitted (see [`polish`]).
#[derive(Debug, Clone)]
pub(crate) struct Local {
    /// The report in the parameters, counts totalled over the refits.
    pub report: FitReport,
    /// The fitted parameters.
    pub fitted: ModelParams,
    /// Rank and the parameters not separately determined, if the Jacobian at the point
    /// reached is singular even with the bounded ones held (`report` then has no covariance).
    pub singular: Option<(usize, Vec<String>)>,
    /// Parameters held at the value reached because the data do not determine them (the
    /// roughness of a lobe whose weight went to 0).
    pub undetermined: Vec<String>,
}

/// Is `p` on a bound of `(lo, hi)` within `tol`? The bound if so.
fn on_bound(p: f64, (lo, hi): (f64, f64), tol: f64) -> Option<f64> {
    if lo.is_finite() && p - lo <= tol {
        Some(lo)
    } else if hi.is_finite() && hi - p <= tol {
        Some(hi)
    } else {
        None
    }
}

/// A local fit from `start`, with the parameters `pins` (index, value) held on a bound from
/// the outset. The solver works on unbounded variables u (see [`Tf`]); the report is in
/// the parameters.
///
/// Bounds are handled as docs/cli.md states: a parameter that ends on its bound (`at_bound`:
/// within 10⁻⁶ of the box width for ρ and m, 10⁻⁴ for n and k, whose bounded transform
/// creeps) is held exactly there — `fixed`, no standard error, not counted in `n_free` — and
/// the others are refitted from the point reached. A singular Jacobian at the point reached
/// pins the parameters it involves that are near a bound (10⁻⁴), and holds at its value the
/// roughness of a lobe whose weight is held at 0 (the data cannot determine the shape of a
/// lobe that is not there); if nothing can be held, the point reached is returned with its
/// SSE, without a covariance, and `singular` says which parameters are not determined.
/// `n_iterations`, `n_evals` and `n_fd_evals` are totals over every refit.
pub(crate) fn polish(
    start: &ModelParams,
    pins: &[(usize, f64)],
    segments: &[Prepared],
    weights: Option<&[f64]>,
    cfg: &FitConfig,
    agree: Option<(f64, &[f64])>,
) -> Result<Local, AnalysisError> {
    let names = start.param_names();
    let objective = Objective::new(
        *start,
        segments,
        cfg.scale == ResidualScale::Log,
        cfg.differences,
        &cfg.limits,
    )?;
    let mut params = initial_params(start, pins, &objective);
    let shared = shared_components(segments, cfg.scale);
    // specula-analysis runs its own search (crate::search); each local fit is one start.
    let opts = FitOptions {
        multistart: None,
        ..cfg.options
    };
    let scales: Vec<f64> = start.params();
    let tol_of = |j: usize, rel: f64| {
        let (lo, hi) = objective.bounds[j];
        rel * if lo.is_finite() && hi.is_finite() {
            hi - lo
        } else {
            scales[j].abs().max(1e-12)
        }
    };
    let rho_of_m = |name: &str| {
        let (rho, _) = ModelParams::LOBE_PARAM_NAMES
            .iter()
            .find(|(_, m)| *m == name)?;
        names.iter().position(|n| n == rho)
    };
    let (mut iterations, mut evals, mut fd_evals) = (0, 0, 0);
    let mut undetermined: Vec<String> = Vec::new();
    let mut previous: Option<Previous> = None;
    // The index's bounded transform creeps onto a bound (hundreds of iterations towards
    // n = 20): a first run on a short budget, then the index held on the bound it creeps to.
    let mut creep_watch = cfg.options.max_evals.is_none()
        && params
            .iter()
            .zip(&objective.tf)
            .any(|(p, t)| !p.fixed && *t == Tf::Identity);
    // Off with run-shared components (its check is of the weighted SSE alone) and on a
    // caller's evaluation budget.
    let mut watch = BoundWatch::new(
        &params,
        &objective,
        shared.is_empty() && cfg.options.max_evals.is_none(),
        &tol_of,
    );
    if let Some((sse, best)) = agree.filter(|_| shared.is_empty()) {
        let mut t = AgreeTarget {
            sse,
            p: [0.0; MAX_PARAMS],
            tol: [0.0; MAX_PARAMS],
        };
        for (j, &b) in best.iter().enumerate().take(MAX_PARAMS) {
            t.p[j] = b;
            t.tol[j] = tol_of(j, AGREE_PTOL);
        }
        objective.agree.set(Some(t));
    }
    loop {
        watch.arm(&objective);
        let (r_u, singular) = run_local(&objective, &params, weights, &shared, &opts, creep_watch)?;
        iterations += r_u.n_iterations;
        evals += r_u.n_evals;
        fd_evals += r_u.n_fd_evals;
        let reached = r_u.values();
        let r_p = to_parameter_space(r_u, &objective);
        if r_p.termination == Termination::Stopped && objective.agreed.get() {
            // At the best start's minimum: this start agrees with it.
            return finish(
                start,
                r_p,
                singular,
                undetermined,
                (iterations, evals, fd_evals),
            );
        }
        if r_p.termination == Termination::Stopped {
            // The watch stopped the run: hold what is on its way onto a bound, go on.
            watch.hold(&mut params, &objective, &r_p, &reached);
            continue;
        }
        if let Some(prev) = previous.take() {
            match check_hold(prev, &r_p, &mut params, &objective) {
                Hold::Kept => {}
                Hold::Retry => continue,
                Hold::Undone(report, singular, und) => {
                    return finish(start, *report, singular, und, (iterations, evals, fd_evals));
                }
            }
        }
        if r_p.termination.is_converged()
            && watch.release(
                &mut params,
                &objective,
                &r_p.values(),
                &reached,
                weights,
                &tol_of,
            )
        {
            // Held too early: the rest from where it was held, without the watch.
            continue;
        }
        let involved = |name: &str| {
            singular
                .as_ref()
                .is_some_and(|(_, v)| v.iter().any(|n| n == name))
        };
        let mut pinned = 0;
        if creep_watch && !r_p.termination.is_converged() {
            creep_watch = false;
            hold_creeping(&mut params, &objective, &r_p, &reached, &tol_of);
            let held = Previous::after(&params, r_p, singular, &undetermined, reached);
            if !held.just_pinned.is_empty() {
                previous = Some(held);
            }
            // Nothing creeping onto a bound: go on from the point reached, full budget.
            continue;
        }
        if r_p.termination.is_converged() {
            // ρ and m first; the index only when nothing else is on a bound (holding n on 1
            // can cost SSE, and must not undo the others' holds).
            pinned += hold_on_bounds(
                &mut params,
                &objective,
                &r_p,
                &reached,
                &tol_of,
                &involved,
                &mut watch,
            );
            if pinned == 0 && singular.is_some() {
                // The roughness of a lobe whose weight is held at 0 is not determined.
                pinned += hold_undetermined(
                    &mut params,
                    &objective,
                    &r_p,
                    &rho_of_m,
                    &involved,
                    &mut undetermined,
                );
            }
        }
        if pinned == 0 {
            return finish(
                start,
                r_p,
                singular,
                undetermined,
                (iterations, evals, fd_evals),
            );
        }
        previous = Some(Previous::after(
            &params,
            r_p,
            singular,
            &undetermined,
            reached,
        ));
    }
}

/// What became of the last hold on a bound (see [`check_hold`]).
enum Hold {
    /// It cost no SSE: go on from the run after it.
    Kept,
    /// A creeping index held too early, let go: run again.
    Retry,
    /// It cost SSE: the fit before it (report, singular, undetermined) is the result.
    Undone(Box<FitReport>, Option<Singular>, Vec<String>),
}

/// Holding a parameter on its bound must not cost SSE: if it does, it was not on its
/// bound in the sense of the optimum (n → 1, where ρs grows as F → 0 and n = 1 exactly
/// removes the lobe), and the fit before the hold is the result.
fn check_hold(
    prev: Previous,
    r_p: &FitReport,
    params: &mut [Parameter],
    objective: &Objective<'_>,
) -> Hold {
    if r_p.sse > prev.report.sse * (1.0 + PIN_RTOL) {
        if !prev.report.termination.is_converged() {
            // A creeping index held too early: let it go on, on the full budget.
            for name in &prev.just_pinned {
                if let Some(j) = params.iter().position(|p| &p.name == name) {
                    objective.unpin(j);
                    params[j].fixed = false;
                }
            }
            for (par, &u) in params.iter_mut().zip(&prev.reached) {
                if !par.fixed {
                    par.value = u;
                }
            }
            return Hold::Retry;
        }
        let Previous {
            mut report,
            singular,
            just_pinned,
            undetermined: und,
            ..
        } = prev;
        for p in &mut report.params {
            if just_pinned.contains(&p.name) {
                p.at_bound = false;
            }
        }
        return Hold::Undone(Box::new(report), singular, und);
    }
    Hold::Kept
}

/// The solver's parameters of a local fit from `start`: in the variables u, the index's
/// bounds on the parameter itself; the limits' held parameters and the `pins` fixed.
fn initial_params(
    start: &ModelParams,
    pins: &[(usize, f64)],
    objective: &Objective<'_>,
) -> Vec<Parameter> {
    let names = start.param_names();
    let p0: Vec<f64> = start
        .params()
        .iter()
        .zip(&objective.bounds)
        .map(|(&v, &(lo, hi))| interior(v, lo, hi))
        .collect();
    let u0 = objective.u_of_p(&p0);
    let mut params: Vec<Parameter> = names
        .iter()
        .zip(u0)
        .zip(objective.tf.iter().zip(&objective.bounds))
        .map(|((name, u), (tf, &(lo, hi)))| {
            let p = Parameter::new(*name, u);
            if *tf == Tf::Identity {
                match (lo.is_finite(), hi.is_finite()) {
                    (true, true) => p.with_bounds(lo, hi),
                    (true, false) => p.with_min(lo),
                    (false, true) => p.with_max(hi),
                    (false, false) => p,
                }
            } else {
                p
            }
        })
        .collect();
    for (par, &held) in params.iter_mut().zip(&objective.held) {
        if held {
            par.fixed = true;
        }
    }
    for &(j, v) in pins {
        if let Some(par) = params.get_mut(j) {
            if !par.fixed {
                par.value = objective.pin(j, v);
                par.fixed = true;
            }
        }
    }
    params
}

/// The result of [`polish`] from the report `r` in the parameters, with the totals of
/// every refit.
fn finish(
    start: &ModelParams,
    mut r: FitReport,
    singular: Option<(usize, Vec<String>)>,
    undetermined: Vec<String>,
    (iterations, evals, fd_evals): (usize, usize, usize),
) -> Result<Local, AnalysisError> {
    r.n_iterations = iterations;
    r.n_evals = evals;
    r.n_fd_evals = fd_evals;
    for p in &mut r.params {
        if undetermined.contains(&p.name) {
            p.at_bound = false;
        }
    }
    let fitted = start.with_params(&r.values())?;
    Ok(Local {
        report: r,
        fitted,
        singular,
        undetermined,
    })
}

/// The rank of a singular Jacobian and the parameters it involves.
type Singular = (usize, Vec<String>);

/// One run of the solver from `params` (on the short budget of the creep watch if
/// `creep_watch`), with the curves' run-shared components `shared` if any: the report in
/// the variables and, if the Jacobian is singular, its rank and the parameters it involves.
fn run_local(
    objective: &Objective<'_>,
    params: &[Parameter],
    weights: Option<&[f64]>,
    shared: &[SharedComponent],
    opts: &FitOptions,
    creep_watch: bool,
) -> Result<(FitReport, Option<Singular>), AnalysisError> {
    let opts = *opts;
    let run_opts = if creep_watch {
        FitOptions {
            max_evals: Some(CREEP_EVALS_PER_PARAM * (params.len() + 1)),
            ..opts
        }
    } else {
        opts
    };
    let (r_u, singular) =
        match specula_fit::fit_shared(objective, params, weights, shared, &run_opts) {
            Ok(r) => (r, None),
            Err(FitError::SingularJacobian {
                rank,
                involved,
                report_so_far,
                ..
            }) => (*report_so_far, Some((rank, involved))),
            Err(FitError::IterationLimit { report_so_far }) => (*report_so_far, None),
            Err(e) => return Err(AnalysisError::Fit(fit_error_to_p(e, objective))),
        };
    Ok((r_u, singular))
}

/// The creep watch, after a first run that stopped on its short budget: each free index
/// within [`CREEP_RTOL`] of a bound held there, the others from the point `reached`.
fn hold_creeping(
    params: &mut [Parameter],
    objective: &Objective<'_>,
    r_p: &FitReport,
    reached: &[f64],
    tol_of: &impl Fn(usize, f64) -> f64,
) {
    for j in 0..params.len() {
        if params[j].fixed {
            continue;
        }
        let b = (objective.tf[j] == Tf::Identity)
            .then(|| {
                on_bound(
                    r_p.params[j].value,
                    objective.bounds[j],
                    tol_of(j, CREEP_RTOL),
                )
            })
            .flatten();
        if let Some(b) = b {
            params[j].value = objective.pin(j, b);
            params[j].fixed = true;
        } else {
            params[j].value = reached[j];
        }
    }
}

/// Which bounds (lower, upper) of a parameter the bound watch of [`polish`] holds a run
/// on: ρd's (a curve all lobe, or all floor), k's, and n's upper one. Not n = 1 nor the
/// lobes' weights and roughness: a weight → 0 or n → 1 removes a lobe, and m on its bound
/// reshapes one; the others then wander, and a run held there in passing loses the minimum
/// the free run goes on to (the fit-trust corpus's sub-sampled peaks) — those are held
/// only from a converged run ([`hold_on_bounds`]).
fn watched_bounds(name: &str) -> [bool; 2] {
    match name {
        "rho_d" | "k" => [true, true],
        "n" => [false, true],
        _ => [false, false],
    }
}

/// The bound watch of [`polish`]: a run stops once a free parameter is on its way onto a
/// bound it watches ([`watched_bounds`]; within [`WATCH_RTOL`] of it and closer at
/// [`WATCH_STEPS`] accepted points in a row: [`Objective::watch`]), the parameter is held
/// there and the others go on; once they have converged, the data check the hold
/// ([`BoundWatch::release`]). Levenberg–Marquardt in the unbounded variables otherwise
/// approaches such a bound one geometric step at a time ([`Tf`]; n's bounded transform
/// slower still) for tens of iterations before its ftol test stops it.
struct BoundWatch {
    /// Whether runs are watched (until a hold is released).
    on: bool,
    /// The watch's distances per parameter and bound.
    tol: Watch,
    /// Held by the watch, not yet checked: index, value when held.
    held: Vec<(usize, f64)>,
    /// n, k held by the watch and kept by the check: index, value when held.
    kept_index: Vec<(usize, f64)>,
}

impl BoundWatch {
    /// The watch of the free `params` (`on` if runs are to be watched at all).
    fn new(
        params: &[Parameter],
        objective: &Objective<'_>,
        on: bool,
        tol_of: &impl Fn(usize, f64) -> f64,
    ) -> Self {
        let mut tol = [[0.0; 2]; MAX_PARAMS];
        for (j, (t, par)) in tol.iter_mut().zip(params).enumerate() {
            let (lo, hi) = objective.bounds[j];
            let [lo_on, hi_on] = watched_bounds(&par.name);
            if !par.fixed {
                if lo_on && lo.is_finite() {
                    t[0] = tol_of(j, WATCH_RTOL);
                }
                if hi_on && hi.is_finite() {
                    t[1] = tol_of(j, WATCH_RTOL);
                }
            }
        }
        Self {
            on,
            tol,
            held: Vec::new(),
            kept_index: Vec::new(),
        }
    }

    /// Sets the objective's watch for the next run.
    fn arm(&self, objective: &Objective<'_>) {
        objective.set_watch(if self.on {
            self.tol
        } else {
            [[0.0; 2]; MAX_PARAMS]
        });
    }

    /// After a run the watch stopped (`r_p`, at the variables `reached`): each free
    /// parameter within its distance of a watched bound held there, the others from the
    /// point reached.
    fn hold(
        &mut self,
        params: &mut [Parameter],
        objective: &Objective<'_>,
        r_p: &FitReport,
        reached: &[f64],
    ) {
        let mut held = 0;
        for j in 0..params.len() {
            if params[j].fixed {
                continue;
            }
            let p = r_p.params[j].value;
            let (lo, hi) = objective.bounds[j];
            let [tol_lo, tol_hi] = self.tol[j];
            let bound = if tol_lo > 0.0 && p - lo <= tol_lo {
                Some(lo)
            } else if tol_hi > 0.0 && hi - p <= tol_hi {
                Some(hi)
            } else {
                None
            };
            if let Some(b) = bound {
                params[j].value = objective.pin(j, b);
                params[j].fixed = true;
                self.held.push((j, p));
                held += 1;
            } else {
                params[j].value = reached[j];
            }
        }
        // The watch stops only at such a point; if not, it must not stop the next run.
        self.on &= held > 0;
    }

    /// The check of the watch's holds once the others have converged (at the parameters
    /// `at`, the variables `reached`): a bound is where the optimum of the box lies only
    /// if the sum of squares rises into the box (the Karush–Kuhn–Tucker condition of a
    /// bound: the gradient points out of it; Nocedal & Wright, *Numerical Optimization*,
    /// 2nd ed., §12.1). Each hold is tested by a step of [`AT_BOUND_RTOL`] of the box (of
    /// the start for a one-sided bound) into it: those where the weighted SSE falls are
    /// released, from their value when held (inside the box, as a start), the others
    /// start from the point reached, and the watch is off from then on. Whether any was
    /// released.
    fn release(
        &mut self,
        params: &mut [Parameter],
        objective: &Objective<'_>,
        at: &[f64],
        reached: &[f64],
        weights: Option<&[f64]>,
        tol_of: &impl Fn(usize, f64) -> f64,
    ) -> bool {
        if self.held.is_empty() {
            return false;
        }
        let Some(sse) = objective.sse_at(at, weights) else {
            self.held.clear();
            return false;
        };
        let mut released = [false; MAX_PARAMS];
        for (j, held_at) in self.held.drain(..) {
            let (lo, hi) = objective.bounds[j];
            let h = tol_of(j, AT_BOUND_RTOL);
            let mut inside = at.to_vec();
            inside[j] += if at[j] == lo { h } else { -h };
            if objective.sse_at(&inside, weights).is_some_and(|s| s < sse) {
                objective.unpin(j);
                params[j].fixed = false;
                // Not a coupled weight (those are not watched): its variable is its own.
                params[j].value = objective.tf[j].to_u(interior(held_at, lo, hi));
                released[j] = true;
            } else if objective.tf[j] == Tf::Identity {
                self.kept_index.push((j, held_at));
            }
        }
        if !released.contains(&true) {
            return false;
        }
        for (j, par) in params.iter_mut().enumerate() {
            if !par.fixed && !released[j] {
                par.value = reached[j];
            }
        }
        self.on = false;
        true
    }

    /// Frees the n, k the watch held, from their values when held: [`hold_on_bounds`] has
    /// just held a weight or roughness, and the index is held only when nothing else is
    /// on a bound.
    fn free_index(&mut self, params: &mut [Parameter], objective: &Objective<'_>) {
        for (j, v) in self.kept_index.drain(..) {
            let (lo, hi) = objective.bounds[j];
            objective.unpin(j);
            params[j].fixed = false;
            params[j].value = interior(v, lo, hi);
        }
    }
}

/// After a converged run, each free parameter that ended on its bound held there, the
/// others from the point `reached`; the number held. ρ and m first: the index only when
/// nothing else is on a bound, and then an index the bound `watch` held goes free again.
fn hold_on_bounds(
    params: &mut [Parameter],
    objective: &Objective<'_>,
    r_p: &FitReport,
    reached: &[f64],
    tol_of: &impl Fn(usize, f64) -> f64,
    involved: &impl Fn(&str) -> bool,
    watch: &mut BoundWatch,
) -> usize {
    let mut pinned = 0;
    let any_weight_or_m = (0..params.len()).any(|j| {
        !params[j].fixed
            && objective.tf[j] != Tf::Identity
            && on_bound(
                r_p.params[j].value,
                objective.bounds[j],
                tol_of(
                    j,
                    if involved(&params[j].name) {
                        1e-4
                    } else {
                        AT_BOUND_RTOL
                    },
                ),
            )
            .is_some()
    });
    for j in 0..params.len() {
        if params[j].fixed {
            continue;
        }
        if any_weight_or_m && objective.tf[j] == Tf::Identity {
            params[j].value = reached[j];
            continue;
        }
        let p = r_p.params[j].value;
        let rel = if involved(&params[j].name) {
            1e-4
        } else if objective.tf[j] == Tf::Identity {
            AT_BOUND_RTOL_INDEX
        } else {
            AT_BOUND_RTOL
        };
        if let Some(b) = on_bound(p, objective.bounds[j], tol_of(j, rel)) {
            // The variable of a value exactly on the bound is ±∞; the parameter map
            // takes the fixed value through `pin`.
            params[j].value = objective.pin(j, b);
            params[j].fixed = true;
            pinned += 1;
        } else {
            params[j].value = reached[j];
        }
    }
    if any_weight_or_m {
        watch.free_index(params, objective);
    }
    pinned
}

/// After a singular run in which nothing could be held on a bound: the roughness of a lobe
/// whose weight is held at 0 held at its value, and named in `undetermined`; the number held.
fn hold_undetermined(
    params: &mut [Parameter],
    objective: &Objective<'_>,
    r_p: &FitReport,
    rho_of_m: &impl Fn(&str) -> Option<usize>,
    involved: &impl Fn(&str) -> bool,
    undetermined: &mut Vec<String>,
) -> usize {
    let mut pinned = 0;
    for j in 0..params.len() {
        let name = params[j].name.clone();
        let Some(rj) = rho_of_m(&name) else { continue };
        if !params[j].fixed && involved(&name) && params[rj].fixed && r_p.params[rj].value == 0.0 {
            params[j].value = objective.pin(j, r_p.params[j].value);
            params[j].fixed = true;
            undetermined.push(name);
            pinned += 1;
        }
    }
    pinned
}

/// The parameters held now that were free in the report `before`.
fn newly_fixed(now: &[Parameter], before: &FitReport) -> Vec<String> {
    now.iter()
        .zip(&before.params)
        .filter(|(now, before)| now.fixed && !before.fixed)
        .map(|(now, _)| now.name.clone())
        .collect()
}

/// The first run of a fit with a free index stops after this many evaluations per
/// parameter (plus one) to see whether the index creeps onto a bound.
const CREEP_EVALS_PER_PARAM: usize = 30;
/// An index within this (relative to its box) of a bound when the first run stops is
/// creeping onto it.
const CREEP_RTOL: f64 = 1e-2;

/// The bound watch of [`polish`] stops a run once a free parameter is within this of a
/// bound (relative to its box; to its start for a one-sided bound) and moving closer.
const WATCH_RTOL: f64 = 1e-3;
/// … at this many accepted points in a row (one step that lands near a bound is not an
/// approach: the first steps of a run can leap across the box).
const WATCH_STEPS: u8 = 2;

/// A start that agrees with the best one need only come within this of each of its
/// parameters (relative to the box; to the start for a one-sided bound), its SSE within
/// [`AGREE_RTOL`] above the best's ([`AgreeTarget`]).
const AGREE_PTOL: f64 = 1e-3;

/// Holding parameters on their bounds may raise the SSE by at most this (relative).
const PIN_RTOL: f64 = 1e-6;

/// A local fit before the last hold on a bound.
struct Previous {
    report: FitReport,
    singular: Option<(usize, Vec<String>)>,
    just_pinned: Vec<String>,
    undetermined: Vec<String>,
    /// The solver's variables at the point reached.
    reached: Vec<f64>,
}

impl Previous {
    /// The fit `report` (at the variables `reached`) before the holds that `params` now have.
    fn after(
        params: &[Parameter],
        report: FitReport,
        singular: Option<Singular>,
        undetermined: &[String],
        reached: Vec<f64>,
    ) -> Self {
        let just_pinned = newly_fixed(params, &report);
        Self {
            report,
            singular,
            just_pinned,
            undetermined: undetermined.to_vec(),
            reached,
        }
    }
}

/// `at_bound` tolerance of ρ, m (relative to the box width; to the start for a one-sided
/// bound): their transforms reach a bound geometrically.
pub(crate) const AT_BOUND_RTOL: f64 = 1e-6;
/// `at_bound` tolerance of n and k (relative to the box width): specula-fit's bounded
/// transform approaches a bound slowly, and an index 10⁻⁴ of its range from a bound is on it
/// for every purpose of a fit.
pub(crate) const AT_BOUND_RTOL_INDEX: f64 = 1e-4;

/// A fitter error with its parameters converted from the solver's variables.
fn fit_error_to_p(e: FitError, objective: &Objective<'_>) -> FitError {
    e.map_parameters(
        |u| objective.p_of_u(&u),
        |r| to_parameter_space(r, objective),
    )
}

/// Fits `spec` to `curve`: the search of [`FitConfig::search`] (by default the global stage
/// of [`crate::search`]) from values estimated from the data ([`crate::estimate_start_from`])
/// and the other starts it makes, the lowest SSE kept.
///
/// # Errors
/// [`AnalysisError::TooFewPoints`], [`AnalysisError::NoPeak`], [`AnalysisError::Model`] or
/// the fitter's [`AnalysisError::Fit`] when no start produced a result.
pub fn fit_curve(
    curve: &CurveData,
    spec: &ModelSpec,
    cfg: &FitConfig,
) -> Result<CurveFit, AnalysisError> {
    let template = spec.template();
    let prepared = prepare(curve, &template, cfg)?;
    check_points(std::slice::from_ref(&prepared), &template, cfg)?;
    let start = estimate_for(spec, std::slice::from_ref(&prepared));
    finish_curve(
        curve,
        spec,
        start.map(|s| (StartOrigin::Estimate, s)),
        prepared,
        cfg,
    )
}

/// [`fit_curve`] from given starting values (`start` also fixes the family: its
/// distributions, index model, shadowing and normalization); the search's other starts are
/// made as in [`fit_curve`] (`Search::single()` for this start only).
///
/// # Errors
/// As [`fit_curve`]; [`AnalysisError::Model`] if `start` is invalid.
pub fn fit_curve_from(
    curve: &CurveData,
    start: &ModelParams,
    cfg: &FitConfig,
) -> Result<CurveFit, AnalysisError> {
    let spec = spec_of(start);
    let prepared = prepare(curve, start, cfg)?;
    check_points(std::slice::from_ref(&prepared), start, cfg)?;
    finish_curve(
        curve,
        &spec,
        Ok((StartOrigin::Given, *start)),
        prepared,
        cfg,
    )
}

/// `TooFewPoints` unless the used points outnumber the free parameters.
fn check_points(
    segments: &[Prepared],
    template: &ModelParams,
    cfg: &FitConfig,
) -> Result<(), AnalysisError> {
    let n_free = template
        .param_names()
        .iter()
        .filter(|n| cfg.limits.get(n).fixed.is_none())
        .count();
    let used: usize = segments.iter().map(|s| s.theta_r.len()).sum();
    if used <= n_free {
        let mut excluded = Exclusions::default();
        for s in segments {
            excluded.add(&s.excluded);
        }
        return Err(AnalysisError::TooFewPoints {
            used,
            n_free,
            excluded,
        });
    }
    Ok(())
}

/// Starting values of `spec` from prepared curves: the estimate of the one curve, or the
/// geometric means of the per-curve estimates of several (a joint fit).
fn estimate_for(spec: &ModelSpec, segments: &[Prepared]) -> Result<ModelParams, AnalysisError> {
    if let [p] = segments {
        return estimate_start_from(spec, p.theta_i_deg, p.lambda_nm, p.pol, &p.theta_r, &p.y);
    }
    let template = spec.template();
    let mut log_sum: Vec<f64> = vec![0.0; template.param_names().len()];
    let mut count = 0usize;
    let mut first = None;
    for p in segments {
        if let Ok(s) =
            estimate_start_from(spec, p.theta_i_deg, p.lambda_nm, p.pol, &p.theta_r, &p.y)
        {
            for (acc, v) in log_sum.iter_mut().zip(s.params()) {
                *acc += v.max(1e-300).ln();
            }
            count += 1;
            first.get_or_insert(s);
        }
    }
    let first = first.ok_or(AnalysisError::NoPeak)?;
    let mean: Vec<f64> = log_sum.iter().map(|s| (s / count as f64).exp()).collect();
    Ok(first.with_params(&mean)?)
}

/// The search over `segments` from `start0`, and the diagnosis of its result.
fn run(
    spec: &ModelSpec,
    start0: Result<(StartOrigin, ModelParams), AnalysisError>,
    segments: &[Prepared],
    cfg: &FitConfig,
) -> Result<(Local, SearchSummary, Vec<FitWarning>), AnalysisError> {
    let estimate = |s: &ModelSpec| estimate_for(s, segments);
    let problem = Problem {
        segments,
        cfg,
        estimate: &estimate,
    };
    let (local, summary) = search(&problem, spec, start0)?;
    let warnings = diagnose(&local, segments, cfg);
    Ok((local, summary, warnings))
}

/// The [`ModelSpec`] a parameter set belongs to.
pub fn spec_of(p: &ModelParams) -> ModelSpec {
    use crate::{Family, FresnelSpec};
    use specula_brdf::Index;
    ModelSpec {
        family: match (p.lobe2, p.lobe3) {
            (None, _) => Family::Single(p.lobe.distribution),
            (Some(l2), None) => Family::Mix(p.lobe.distribution, l2.distribution),
            (Some(l2), Some(l3)) => {
                Family::Triple(p.lobe.distribution, l2.distribution, l3.distribution)
            }
        },
        normalization: p.normalization,
        fresnel: match p.index {
            Index::Real(_) => FresnelSpec::RealN,
            Index::Complex { .. } => FresnelSpec::ComplexNk,
            Index::AluminiumRakic | Index::AluminiumRakicLd => FresnelSpec::AluminiumRakic,
        },
        shadowing: p.shadowing,
    }
}

fn finish_curve(
    curve: &CurveData,
    spec: &ModelSpec,
    start0: Result<(StartOrigin, ModelParams), AnalysisError>,
    prepared: Prepared,
    cfg: &FitConfig,
) -> Result<CurveFit, AnalysisError> {
    let segments = [prepared];
    let (local, search, warnings) = run(spec, start0, &segments, cfg)?;
    let [prepared] = segments;
    let weighted = local.report.weighted;
    let derived = specular_f0_weights(&local.fitted, &local.report, curve.id.lambda_nm);
    let uncertainty = Uncertainty::of(&local.report);
    Ok(CurveFit {
        id: curve.id.clone(),
        model_name: spec.name(),
        spec: *spec,
        params: local.fitted,
        start: start_of(&search, &local.fitted),
        scale: cfg.scale,
        weighted,
        n_used: prepared.theta_r.len(),
        excluded: prepared.excluded,
        report: local.report,
        warnings,
        search,
        derived,
        uncertainty,
    })
}

/// The starting values of the kept start.
fn start_of(search: &SearchSummary, fitted: &ModelParams) -> ModelParams {
    search
        .starts
        .get(search.best)
        .and_then(|s| fitted.with_params(&s.start).ok())
        .unwrap_or(*fitted)
}

/// Fits one parameter set of `spec` to several curves at once — typically the s and p
/// curves of one sample, λ and θi, which share ρd, ρs, the roughness m and the index
/// (n + ik with [`crate::FresnelSpec::ComplexNk`]); only the analyzer differs (the
/// paper fits them separately). The estimated start is the geometric means of the
/// per-curve estimates; the search is [`fit_curve`]'s.
///
/// # Errors
/// [`AnalysisError::InvalidInput`] for no curves; otherwise as [`fit_curve`].
pub fn fit_joint(
    curves: &[CurveData],
    spec: &ModelSpec,
    cfg: &FitConfig,
) -> Result<JointFit, AnalysisError> {
    if curves.is_empty() {
        return Err(AnalysisError::InvalidInput(
            "a joint fit needs curves".into(),
        ));
    }
    let template = spec.template();
    let prepared: Vec<Prepared> = curves
        .iter()
        .map(|c| prepare(c, &template, cfg))
        .collect::<Result<_, _>>()?;
    check_points(&prepared, &template, cfg)?;
    let start = estimate_for(spec, &prepared);
    finish_joint(
        curves,
        spec,
        start.map(|s| (StartOrigin::Estimate, s)),
        prepared,
        cfg,
    )
}

/// [`fit_joint`] from given starting values (which also fix the family).
///
/// # Errors
/// As [`fit_joint`].
pub fn fit_joint_from(
    curves: &[CurveData],
    start: &ModelParams,
    cfg: &FitConfig,
) -> Result<JointFit, AnalysisError> {
    if curves.is_empty() {
        return Err(AnalysisError::InvalidInput(
            "a joint fit needs curves".into(),
        ));
    }
    let prepared: Vec<Prepared> = curves
        .iter()
        .map(|c| prepare(c, start, cfg))
        .collect::<Result<_, _>>()?;
    check_points(&prepared, start, cfg)?;
    finish_joint(
        curves,
        &spec_of(start),
        Ok((StartOrigin::Given, *start)),
        prepared,
        cfg,
    )
}

fn finish_joint(
    curves: &[CurveData],
    spec: &ModelSpec,
    start0: Result<(StartOrigin, ModelParams), AnalysisError>,
    prepared: Vec<Prepared>,
    cfg: &FitConfig,
) -> Result<JointFit, AnalysisError> {
    let (local, search, warnings) = run(spec, start0, &prepared, cfg)?;
    let lambda_nm = curves.first().map_or(f64::NAN, |c| c.id.lambda_nm);
    let derived = specular_f0_weights(&local.fitted, &local.report, lambda_nm);
    let uncertainty = Uncertainty::of(&local.report);
    Ok(JointFit {
        ids: curves.iter().map(|c| c.id.clone()).collect(),
        model_name: spec.name(),
        spec: *spec,
        params: local.fitted,
        start: start_of(&search, &local.fitted),
        scale: cfg.scale,
        weighted: local.report.weighted,
        n_used: prepared.iter().map(|p| p.theta_r.len()).collect(),
        excluded: prepared.iter().map(|p| p.excluded).collect(),
        report: local.report,
        warnings,
        search,
        derived,
        uncertainty,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{CurveData, CurveId};
    use specula_brdf::{Distribution, Polarization};

    /// A noise-free in-plane curve of `truth` at θi = 25°, 1550 nm.
    fn noise_free(truth: &ModelParams) -> CurveData {
        let theta_r: Vec<f64> = (-80..=80).map(f64::from).filter(|&t| t != -25.0).collect();
        let mut brdf = vec![0.0; theta_r.len()];
        Model::new(*truth)
            .unwrap()
            .eval_in_plane_scan(25.0, &theta_r, 1550.0, Polarization::S, &mut brdf)
            .unwrap();
        let id = CurveId {
            sample: "watch".into(),
            polarization: Polarization::S,
            lambda_nm: 1550.0,
            theta_i_deg: 25.0,
        };
        CurveData::new(id, theta_r, brdf, vec![]).unwrap()
    }

    #[test]
    fn the_watch_releases_a_hold_the_data_pull_off_its_bound() {
        // ρd held on 0 with the other parameters at the truth: a truth with a diffuse floor
        // (ρd = 0.05) pulls it into the box, a truth without one (ρd = 0) keeps it there.
        for (rho_d, released) in [(0.05, true), (0.0, false)] {
            let truth = ModelParams::paper(Distribution::Beckmann, rho_d, 0.5, 0.1, 1.7);
            let cfg = FitConfig {
                use_sigma: false,
                ..FitConfig::default()
            };
            let segments = [prepare(&noise_free(&truth), &truth, &cfg).unwrap()];
            let objective = Objective::new(
                truth,
                &segments,
                cfg.scale == ResidualScale::Log,
                cfg.differences,
                &cfg.limits,
            )
            .unwrap();
            let tol_of = |j: usize, rel: f64| {
                let (lo, hi) = objective.bounds[j];
                rel * if hi.is_finite() { hi - lo } else { 1.0 }
            };
            let mut params = initial_params(&truth, &[], &objective);
            let mut watch = BoundWatch::new(&params, &objective, true, &tol_of);
            assert!(
                watch.tol[0][0] > 0.0 && watch.tol[0][1] > 0.0,
                "ρd is watched"
            );
            params[0].value = objective.pin(0, 0.0);
            params[0].fixed = true;
            watch.held.push((0, 1e-4));
            let mut at = truth.params();
            at[0] = 0.0;
            let reached: Vec<f64> = params.iter().map(|p| p.value).collect();
            let got = watch.release(&mut params, &objective, &at, &reached, None, &tol_of);
            assert_eq!(got, released, "ρd = {rho_d}");
            assert_eq!(params[0].fixed, !released);
            assert_eq!(objective.pins[0].get().is_none(), released);
            assert_eq!(watch.on, !released, "a release ends the watch");
            if released {
                // Free again from where it was held.
                let p = objective.p_of_u(&params.iter().map(|p| p.value).collect::<Vec<_>>());
                assert!((p[0] - 1e-4).abs() < 1e-12, "{p:?}");
            }
        }
    }

    #[test]
    fn the_watch_stops_a_run_only_on_a_steady_approach() {
        let truth = ModelParams::paper(Distribution::Beckmann, 0.5, 0.5, 0.1, 1.7);
        let cfg = FitConfig::default();
        let segments = [prepare(&noise_free(&truth), &truth, &cfg).unwrap()];
        let objective =
            Objective::new(truth, &segments, true, cfg.differences, &cfg.limits).unwrap();
        let mut tol = [[0.0; 2]; MAX_PARAMS];
        tol[0] = [1e-3, 1e-3];
        let at = |rho_d: f64| {
            let mut p = truth.params();
            p[0] = rho_d;
            objective.u_of_p(&p)
        };
        use specula_fit::Model as _;
        // Two accepted points in a row within 1e-3 of ρd's bound 1 and closer each time.
        objective.set_watch(tol);
        assert!(!objective.stop_at(&at(0.5), 1.0));
        assert!(
            !objective.stop_at(&at(0.9995), 1.0),
            "one step near the bound"
        );
        assert!(objective.stop_at(&at(0.9998), 1.0));
        // A leap onto the bound that goes no closer, or back out, does not stop it.
        objective.set_watch(tol);
        assert!(!objective.stop_at(&at(0.3), 1.0));
        assert!(!objective.stop_at(&at(0.9995), 1.0));
        assert!(!objective.stop_at(&at(0.9), 1.0));
        assert!(!objective.stop_at(&at(0.9996), 1.0));
        // Unwatched: never.
        objective.set_watch([[0.0; 2]; MAX_PARAMS]);
        for r in [0.5, 0.9995, 0.9998, 0.99999] {
            assert!(!objective.stop_at(&at(r), 1.0));
        }
    }
}
