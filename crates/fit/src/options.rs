//! Solver options.

use serde::{Deserialize, Serialize};

/// How the Jacobian is obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum JacobianMode {
    /// The model's analytic Jacobian if [`crate::Model::jacobian`] supplies
    /// one, otherwise central differences.
    #[default]
    Auto,
    /// Require the analytic Jacobian; [`crate::FitError::InvalidInput`] if
    /// the model does not supply one.
    Analytic,
    /// Forward differences, `∂r/∂p ≈ (r(p + h) − r(p))/h` with
    /// `h = sqrt(ε)·|p|` (`h = sqrt(ε)` at `p = 0`), as in MINPACK `fdjac2`
    /// (Moré, Garbow, Hillstrom, *User Guide for MINPACK-1*, ANL-80-74, 1980).
    /// Truncation error O(h): about 8 significant digits. A column that is
    /// exactly zero or not finite is retried with larger steps, as described
    /// under [`JacobianMode::Central`].
    Forward,
    /// Central differences, `∂r/∂p ≈ (r(p + h) − r(p − h))/(2h)` with
    /// `h = ε^(1/3)·|p|` (`h = ε^(1/3)` at `p = 0`), the step that balances
    /// O(h²) truncation against O(ε/h) rounding (Nocedal & Wright,
    /// *Numerical Optimization*, 2nd ed., §8.1). About 10–11 significant
    /// digits; costs 2 evaluations per parameter instead of 1. Near a bound
    /// the difference is taken one-sided, into the feasible region.
    ///
    /// With either scheme, a column that comes out exactly zero or not
    /// finite (the model is flat in floating point over `h`, e.g.
    /// `1 − exp(−b·x)` once `b·x > 37`, or a displaced residual is not
    /// finite) is retried with the steps `h·10^k`, k = 1, 2, …, up to
    /// `0.9·|p|` (0.9 at `p = 0`; the last step is the cap): central if both
    /// sides lie within the bounds and the scheme is central, otherwise
    /// one-sided into the box, upward first; the first finite, non-zero
    /// column is kept (Gill, Murray & Wright, *Practical Optimization*,
    /// §8.6). A column that is zero at every step stays zero, so a parameter
    /// the model does not depend on still makes the Jacobian singular; one
    /// that is never finite is [`crate::FitError::NonFiniteJacobian`]. Every
    /// other column is the standard difference, bit for bit. The retries'
    /// evaluations count in [`crate::FitReport::n_fd_evals`].
    Central,
}

/// Multi-start settings: `n_starts` starting points are fitted — the given
/// start plus `n_starts − 1` points of a Latin hypercube — and the fit with
/// the lowest SSE is kept.
///
/// The hypercube is drawn, per free parameter, from
/// * its [`crate::Parameter::search_range`] if set, intersected with its bounds;
/// * else `[lo, hi]` if both bounds are finite;
/// * else `[v − s, v + s]` intersected with the one bound present, where `v`
///   is the starting value and `s = spread · max(|v|, scale_floor)`.
///
/// With the defaults (`spread = 1`, `scale_floor = 1`) an unbounded
/// parameter starting at `v > 1` is sampled in `[0, 2v]`.
/// The generator is SplitMix64 seeded by `seed`, so results are reproducible.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MultiStart {
    /// Total number of starts, including the given one (≥ 1).
    pub n_starts: usize,
    /// Seed of the SplitMix64 generator.
    pub seed: u64,
    /// Half-width factor for parameters without two finite bounds.
    pub spread: f64,
    /// Floor on `|v|` in the half-width, so a start at zero still spreads.
    pub scale_floor: f64,
    /// Starts whose SSE is within `sse_rtol · SSE_best` of the best count as
    /// having reached the best minimum.
    pub sse_rtol: f64,
}

impl Default for MultiStart {
    fn default() -> Self {
        Self {
            n_starts: 16,
            seed: 0x5EED_5BEC_u64,
            spread: 1.0,
            scale_floor: 1.0,
            sse_rtol: 1e-6,
        }
    }
}

impl MultiStart {
    /// `n_starts` starts with the given seed and default other settings.
    pub fn new(n_starts: usize, seed: u64) -> Self {
        Self {
            n_starts,
            seed,
            ..Self::default()
        }
    }
}

/// Options of [`crate::fit`].
///
/// The tolerances have the MINPACK `lmder` meaning (Moré, "The
/// Levenberg–Marquardt algorithm: implementation and theory", *Lecture Notes
/// in Mathematics* 630, 1978): `ftol` on the relative reduction of the sum of
/// squares, `xtol` on the relative change of the scaled parameters, `gtol` on
/// the cosine between the residual vector and the Jacobian columns.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitOptions {
    /// Maximum number of residual evaluations by the iteration (excluding
    /// finite-difference evaluations). `None`: `1000·(k + 1)` for `k` free
    /// parameters. Rounded up to a multiple of `k + 1` (MINPACK `maxfev`).
    pub max_evals: Option<usize>,
    /// Relative SSE-reduction tolerance (default `30 ε ≈ 6.7e-15`).
    pub ftol: f64,
    /// Relative step tolerance (default `30 ε`).
    pub xtol: f64,
    /// Gradient-orthogonality tolerance (default `30 ε`).
    pub gtol: f64,
    /// MINPACK initial step bound factor (default 100).
    pub stepbound: f64,
    /// Jacobian source.
    pub jacobian: JacobianMode,
    /// Multi-start, if any.
    pub multistart: Option<MultiStart>,
    /// Scale the covariance by the residual variance `SSE/(N − k)`
    /// (lmfit's `scale_covar`, default `true`). Set to `false` when the
    /// weights are true `1/σ` and the σ are trusted.
    pub scale_covar: bool,
    /// If `true` (default; MINPACK's behaviour), a non-finite residual at a
    /// *trial* step is treated as a failed step: the step is rejected and
    /// the trust region shrinks. A non-finite residual at the start point,
    /// at the solution, or at the last trial before the iteration stopped
    /// (the trust region collapsed against a non-finite region) is always
    /// [`crate::FitError::NonFiniteResidual`]. If `false`, the first
    /// non-finite residual anywhere stops the fit with that error.
    pub reject_nonfinite_steps: bool,
    /// The Jacobian at the solution is declared rank-deficient when the
    /// ratio of the smallest to the largest singular value of the
    /// column-equilibrated Jacobian is below this (default: `max(N, k)·ε`,
    /// the `numpy.linalg.matrix_rank` rule).
    pub singular_rtol: Option<f64>,
}

impl Default for FitOptions {
    fn default() -> Self {
        let tol = 30.0 * f64::EPSILON;
        Self {
            max_evals: None,
            ftol: tol,
            xtol: tol,
            gtol: tol,
            stepbound: 100.0,
            jacobian: JacobianMode::Auto,
            multistart: None,
            scale_covar: true,
            reject_nonfinite_steps: true,
            singular_rtol: None,
        }
    }
}
