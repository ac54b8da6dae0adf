//! # specula-fit — generic nonlinear least squares
//!
//! A Levenberg–Marquardt solver that knows nothing about BRDFs: give it a
//! [`Model`] (residuals `r_i(p) = f_i(p) − y_i`, optionally an analytic
//! Jacobian), a list of [`Parameter`]s and optional weights `w_i = 1/σ_i`,
//! and [`fit`] returns a [`FitReport`] or a typed [`FitError`].
//!
//! ## Design
//!
//! * **Iteration.** The trust-region Levenberg–Marquardt of MINPACK `lmder`
//!   (J. J. Moré, "The Levenberg–Marquardt algorithm: implementation and
//!   theory", *Lecture Notes in Mathematics* 630, 1978), in the crate's own
//!   port of `lmder`, `lmpar`, `qrfac` and `qrsolv` on preallocated
//!   column-major slices (`src/lm.rs`; cross-checked against the
//!   `levenberg-marquardt` crate in `tests/cross_check.rs`). MINPACK's scaled
//!   trust region and pivoted-QR subproblem are what make the NIST StRD
//!   problems converge from both certified starting points.
//! * **Bounds** by the MINUIT/lmfit change of variables ([`Transform`]); the
//!   iteration is unconstrained in the internal variables.
//! * **Fixed parameters** are removed from the iteration altogether.
//! * **Jacobian**: the model's analytic one when it supplies it
//!   ([`JacobianMode::Auto`]), otherwise central differences
//!   (`h = ε^(1/3)|p|`), or forward differences on request; a difference
//!   column that comes out exactly zero or not finite (a model flat in
//!   floating point over `h`) is retried with steps `h·10^k` up to `0.9|p|`.
//!   Derivatives are always taken with respect to the external parameters
//!   and chained with `dp/dq` for the iteration.
//! * **Uncertainties** come from the Jacobian with respect to the
//!   *external* parameters at the solution (lmfit's approach), so they are
//!   correct even where `dp/dq` is ill-conditioned (near a bound), and from
//!   an SVD rather than forming `JᵀJ`, which keeps ill-conditioned problems
//!   (Lanczos, Hahn1, Kirby2) accurate; a rank-deficient Jacobian is an
//!   error ([`FitError::SingularJacobian`], which carries the statistics of
//!   the point reached without a covariance), never a covariance full of
//!   garbage. See [`FitReport`] for every statistic's formula.
//! * **Shared, fully correlated components** ([`fit_shared`]): generalized least
//!   squares with `V = diag(σ²) + Σ a aᵀ` as one nuisance variable per component,
//!   the parameters' uncertainties split into statistical and systematic parts.
//! * **Multi-start** ([`MultiStart`]): the given start plus a seeded Latin
//!   hypercube; the best SSE wins and the spread is reported.
//! * **Failures are typed.** Non-finite residuals, non-finite Jacobians,
//!   the evaluation limit and singular Jacobians are all `Err`s; an
//!   `Ok(FitReport)` is always a converged, full-rank fit.
//! * **No I/O**, no clocks, no threads: the same code runs natively and in
//!   `wasm32-unknown-unknown`. Every buffer of the iteration is sized once
//!   per start; inside it, only the record of a non-finite trial step (the
//!   parameters, for the typed error) allocates.
//!
//! ## Certification
//!
//! The test suite fits the 19 NIST StRD nonlinear regression datasets
//! shipped in `tests/data/nist-strd/` from both certified starting points,
//! each with a single start, and checks parameters (LRE ≥ 6), standard
//! errors (LRE ≥ 3) and residual sum of squares (LRE ≥ 6) against the
//! certified values: with the analytic Jacobian, central differences and
//! forward differences (except Lanczos3 with forward differences, whose
//! parameters reach LRE 5.5–5.9: an explicit exclusion in `tests/nist.rs`).
//!
//! ## Example
//!
//! ```
//! use specula_fit::{fit, CurveWithGradient, FitOptions, Parameter};
//! let x: Vec<f64> = (1..=30).map(|i| i as f64 * 0.1).collect();
//! let y: Vec<f64> = x.iter().map(|&x| 2.0 * x / (0.5 + x) + 0.01 * (7.0 * x).sin()).collect();
//! let model = CurveWithGradient::new(&x, &y, 2, |x, p, g| {
//!     let d = p[1] + x;
//!     g[0] = x / d;
//!     g[1] = -p[0] * x / (d * d);
//!     p[0] * x / d
//! })
//! .unwrap();
//! let params = [Parameter::new("vmax", 1.0).with_min(0.0), Parameter::new("km", 1.0).with_min(0.0)];
//! let report = fit(&model, &params, None, &FitOptions::default()).unwrap();
//! assert!((report.value("vmax").unwrap() - 2.0).abs() < 0.05);
//! println!("{report}");
//! ```

mod error;
mod lm;
mod model;
mod multistart;
mod options;
mod param;
mod reduce;
mod report;
mod shared;
mod solver;

pub use error::FitError;
pub use model::{Curve, CurveWithGradient, Model};
pub use multistart::{SplitMix64, latin_hypercube, search_range};
pub use options::{FitOptions, JacobianMode, MultiStart};
pub use param::{Parameter, Transform};
pub use report::{
    FitReport, FittedParameter, MultiStartSummary, ReportDisplay, SharedSummary, StartOutcome,
    Termination, format_g,
};
pub use shared::{SharedComponent, ShiftKind, fit_shared};
pub use solver::{correlation, fit, numerical_jacobian};
