//! The Levenberg–Marquardt driver: bounds, fixed parameters, weights,
//! finite differences, covariance and statistics around the MINPACK `lmder`
//! core of [`crate::lm`].

use core::cell::Cell;

use nalgebra::DMatrix;

use crate::lm::{Lm, LmConfig, LmOutcome, LmProblem, LmStop};
use crate::reduce::{self, Rows};

use crate::multistart::{self, SplitMix64};
use crate::{
    FitError, FitOptions, FitReport, FittedParameter, JacobianMode, Model, MultiStartSummary,
    Parameter, StartOutcome, Termination, Transform,
};

/// Residual value substituted for a non-finite residual at a trial step when
/// [`FitOptions::reject_nonfinite_steps`] is set: large enough that the step
/// is always rejected, small enough that the norm does not overflow.
const REJECT_VALUE: f64 = 1e150;

/// The largest step of the zero-column retry of the finite differences
/// ([`retry_column`]), relative to `|p|` (to 1 at `p = 0`): the displaced
/// parameter stays within `[0.1 p, 1.9 p]`, on the side of zero where `p`
/// is, within a decade of it. (A step of `|p|` would put it at 0, where a
/// model such as `1 − exp(−b·x)` is constant in `x` and its difference
/// column is collinear with another.)
const RETRY_CAP: f64 = 0.9;

/// From this many residuals on (and at least [`TALL_RATIO`] per free parameter) a fit
/// is solved in reduced form ([`Lm::reduced`]): the Jacobian is reduced to its
/// triangular factor a block of rows at a time ([`crate::reduce`]) and never stored
/// column-major, nor factored whole. Below it, the `m × k` QR of MINPACK `lmder` as
/// written (every NIST problem and every curve fit is far below).
const TALL_ROWS: usize = 8192;
/// Residuals per free parameter for the reduced form.
const TALL_RATIO: usize = 16;

/// Finite-difference scheme actually used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Jac {
    Analytic,
    Forward,
    Central,
}

impl Jac {
    fn label(self) -> &'static str {
        match self {
            Self::Analytic => "analytic",
            Self::Forward => "forward differences",
            Self::Central => "central differences",
        }
    }
}

/// Validated, start-independent description of the problem.
struct Setup<'a> {
    n: usize,
    m: usize,
    /// External indices of the free parameters.
    free: Vec<usize>,
    /// Transform of each free parameter.
    transforms: Vec<Transform>,
    weights: Option<&'a [f64]>,
    /// Jacobian source; starts as `Analytic` in `Auto` mode and falls back
    /// to central differences the first time the model declines.
    jac: Cell<Jac>,
    /// `JacobianMode::Auto` (fallback allowed).
    auto: bool,
    params: &'a [Parameter],
    /// Solved in reduced form ([`TALL_ROWS`]).
    tall: bool,
}

impl Setup<'_> {
    fn k(&self) -> usize {
        self.free.len()
    }

    /// External parameters from internal `q` (fixed ones from `base`).
    fn fill_external(&self, q: &[f64], base: &[f64], p: &mut [f64]) {
        p.copy_from_slice(base);
        for ((&e, t), &qj) in self.free.iter().zip(&self.transforms).zip(q) {
            p[e] = t.to_external(qj);
        }
    }
}

/// Reusable buffers (no allocation inside the iteration).
struct Scratch {
    /// External parameters.
    p: Vec<f64>,
    /// Weighted residuals at `p_r`.
    r: Vec<f64>,
    /// The parameters at which `r` was computed (`None`: invalid).
    p_r: Option<Vec<f64>>,
    /// Displaced residuals for finite differences.
    r_plus: Vec<f64>,
    r_minus: Vec<f64>,
    /// Analytic Jacobian, row-major `m × n`.
    j_full: Vec<f64>,
    /// The parameters at which `j_full` holds the model's Jacobian from a
    /// [`Model::residuals_and_jacobian`] evaluation, valid if `j_kept`.
    p_j: Vec<f64>,
    j_kept: bool,
    /// Weighted Jacobian w.r.t. the free external parameters, column-major `m × k`
    /// (not filled from an analytic Jacobian in reduced form: [`JacobianRows`] reads
    /// `j_full` instead).
    j_ext: Vec<f64>,
}

/// Evaluates weighted residuals; `Err(i)` = index of the first non-finite one.
fn eval_weighted<M: Model + ?Sized>(
    model: &M,
    weights: Option<&[f64]>,
    p: &[f64],
    out: &mut [f64],
) -> Result<(), usize> {
    out.fill(f64::NAN);
    model.residuals(p, out);
    if let Some(w) = weights {
        for (o, &wi) in out.iter_mut().zip(w) {
            *o *= wi;
        }
    }
    if all_finite(out) {
        return Ok(());
    }
    Err(out.iter().position(|v| !v.is_finite()).unwrap_or(0))
}

/// [`eval_weighted`] through [`Model::residuals_and_jacobian`]: `Ok(false)`
/// if the model does not offer it (nothing evaluated), `Ok(true)` with the
/// residuals weighted and the (unweighted) Jacobian in `jac`.
fn eval_weighted_with_jacobian<M: Model + ?Sized>(
    model: &M,
    weights: Option<&[f64]>,
    p: &[f64],
    out: &mut [f64],
    jac: &mut [f64],
) -> Result<bool, usize> {
    out.fill(f64::NAN);
    jac.fill(f64::NAN);
    if !model.residuals_and_jacobian(p, out, jac) {
        return Ok(false);
    }
    if let Some(w) = weights {
        for (o, &wi) in out.iter_mut().zip(w) {
            *o *= wi;
        }
    }
    if all_finite(out) {
        return Ok(true);
    }
    Err(out.iter().position(|v| !v.is_finite()).unwrap_or(0))
}

/// `true` if no element is NaN or infinite (branch-free, so it vectorises).
fn all_finite(v: &[f64]) -> bool {
    let mut bad = false;
    for &x in v {
        bad |= !x.is_finite();
    }
    !bad
}

/// Why no Jacobian.
enum JacError {
    NonFinite,
    NotSupplied,
}

/// Fills `s.j_ext` (weighted, external, free columns) at `s.p`.
/// Returns the number of extra residual evaluations.
fn external_jacobian<M: Model + ?Sized>(
    model: &M,
    setup: &Setup<'_>,
    s: &mut Scratch,
) -> Result<usize, JacError> {
    let (m, n) = (setup.m, setup.n);
    let mut extra = 0;
    if setup.jac.get() == Jac::Analytic {
        if s.j_full.len() != m * n {
            s.j_full = vec![0.0; m * n];
        }
        // The Jacobian kept from the residual evaluation at this point, if any.
        let kept = s.j_kept && s.p_j == s.p;
        s.j_kept = false;
        if !kept {
            s.j_full.fill(f64::NAN);
        }
        if !kept && !model.jacobian(&s.p, &mut s.j_full) {
            if !setup.auto {
                return Err(JacError::NotSupplied);
            }
            setup.jac.set(Jac::Central);
            s.j_full = Vec::new();
        }
    }
    match setup.jac.get() {
        // In reduced form the rows are read from `j_full` as they are reduced (and
        // checked there).
        Jac::Analytic if setup.tall => return Ok(extra),
        Jac::Analytic => {
            // Row-major m × n → weighted column-major m × k, a block of rows at a time (the
            // block's rows stay in cache while every column is written: one pass over J
            // instead of one per column).
            const BLOCK: usize = 256;
            let src = &s.j_full[..m * n];
            for start in (0..m).step_by(BLOCK) {
                let end = (start + BLOCK).min(m);
                let rows = &src[start * n..end * n];
                for (j, &e) in setup.free.iter().enumerate() {
                    let col = &mut s.j_ext[j * m + start..j * m + end];
                    let col_rows = col.iter_mut().zip(rows.chunks_exact(n));
                    match setup.weights {
                        Some(w) => {
                            for ((c, row), &wi) in col_rows.zip(&w[start..end]) {
                                *c = row[e] * wi;
                            }
                        }
                        None => {
                            for (c, row) in col_rows {
                                *c = row[e];
                            }
                        }
                    }
                }
            }
        }
        Jac::Forward | Jac::Central => {
            let central = setup.jac.get() == Jac::Central;
            if s.j_ext.len() != m * setup.k() {
                s.j_ext = vec![0.0; m * setup.k()];
            }
            // Base residuals, reused if already computed at this point.
            if s.p_r.as_deref() != Some(&s.p[..]) {
                extra += 1;
                if eval_weighted(model, setup.weights, &s.p, &mut s.r).is_err() {
                    return Err(JacError::NonFinite);
                }
                match &mut s.p_r {
                    Some(v) => v.copy_from_slice(&s.p),
                    None => s.p_r = Some(s.p.clone()),
                }
            }
            let rel = if central {
                f64::EPSILON.cbrt()
            } else {
                f64::EPSILON.sqrt()
            };
            for (j, (&e, t)) in setup.free.iter().zip(&setup.transforms).enumerate() {
                let pe = s.p[e];
                let h0 = rel * if pe == 0.0 { 1.0 } else { pe.abs() };
                let (lo, hi) = (t.lower(), t.upper());
                let up_ok = pe + h0 <= hi;
                let down_ok = pe - h0 >= lo;
                let diff = if central && up_ok && down_ok {
                    Diff::Central
                } else if up_ok || !down_ok {
                    // One-sided, into the feasible region.
                    Diff::Up
                } else {
                    Diff::Down
                };
                let (n_eval, finite) = difference_column(model, setup.weights, s, j, e, h0, diff);
                extra += n_eval;
                let col = &s.j_ext[j * setup.m..(j + 1) * setup.m];
                if finite && col.iter().any(|&c| c != 0.0) {
                    continue;
                }
                // An all-zero or non-finite column: retried with larger steps.
                let (n_eval, rescued) = retry_column(
                    model,
                    setup.weights,
                    s,
                    j,
                    e,
                    h0,
                    RETRY_CAP * h0 / rel,
                    (lo, hi),
                    central,
                );
                extra += n_eval;
                if !rescued {
                    if !finite {
                        return Err(JacError::NonFinite);
                    }
                    // Zero at every step tried: the parameter does not enter
                    // the model here; the column stays zero (rank deficiency).
                    s.j_ext[j * setup.m..(j + 1) * setup.m].fill(0.0);
                }
            }
        }
    }
    if all_finite(&s.j_ext) {
        Ok(extra)
    } else {
        Err(JacError::NonFinite)
    }
}

/// The Jacobian [`external_jacobian`] made, as rows for [`crate::reduce`]: the weighted
/// columns of the free parameters, column `j` multiplied by `scale[j]` (`dp/dq` for the
/// core's internal parameters, 1 for the external ones), then the residuals `last` as
/// one more column if given.
struct JacobianRows<'a> {
    m: usize,
    n: usize,
    free: &'a [usize],
    weights: Option<&'a [f64]>,
    /// The analytic Jacobian (row-major `m × n`, unweighted), or else `None` and
    /// `j_ext` holds the differences (column-major `m × k`, weighted).
    j_full: Option<&'a [f64]>,
    j_ext: &'a [f64],
    scale: &'a [f64],
    last: Option<&'a [f64]>,
}

impl<'a> JacobianRows<'a> {
    fn new(
        setup: &'a Setup<'_>,
        s: &'a Scratch,
        scale: &'a [f64],
        last: Option<&'a [f64]>,
    ) -> Self {
        Self {
            m: setup.m,
            n: setup.n,
            free: &setup.free,
            weights: setup.weights,
            j_full: (setup.jac.get() == Jac::Analytic).then_some(&s.j_full[..]),
            j_ext: &s.j_ext,
            scale,
            last,
        }
    }

    /// Columns of the reduced matrix.
    fn columns(&self) -> usize {
        self.free.len() + usize::from(self.last.is_some())
    }

    /// Its triangular factor, or `None` if an entry is not finite.
    fn triangle(&self) -> Option<reduce::Triangle> {
        reduce::triangle(self, self.m, self.columns())
    }
}

impl Rows for JacobianRows<'_> {
    fn fill(&self, start: usize, len: usize, block: &mut [f64]) -> bool {
        let k = self.free.len();
        match self.j_full {
            Some(j) => {
                let rows = &j[start * self.n..(start + len) * self.n];
                for (c, (&e, &d)) in self.free.iter().zip(self.scale).enumerate() {
                    let col = &mut block[c * len..(c + 1) * len];
                    for (o, row) in col.iter_mut().zip(rows.chunks_exact(self.n)) {
                        *o = row[e] * d;
                    }
                    if let Some(w) = self.weights {
                        for (o, &wi) in col.iter_mut().zip(&w[start..start + len]) {
                            *o *= wi;
                        }
                    }
                }
            }
            None => {
                for (c, &d) in self.scale.iter().enumerate() {
                    let src = &self.j_ext[c * self.m + start..c * self.m + start + len];
                    for (o, &v) in block[c * len..(c + 1) * len].iter_mut().zip(src) {
                        *o = v * d;
                    }
                }
            }
        }
        if let Some(r) = self.last {
            block[k * len..(k + 1) * len].copy_from_slice(&r[start..start + len]);
        }
        all_finite(&block[..self.columns() * len])
    }
}

/// A finite-difference quotient.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Diff {
    /// `(r(p + h) − r(p − h)) / 2h`.
    Central,
    /// `(r(p + h) − r(p)) / h`.
    Up,
    /// `(r(p − h) − r(p)) / (−h)`.
    Down,
}

/// Writes column `j` of `s.j_ext`: the difference quotient of the weighted
/// residuals with respect to external parameter `e` with step `h`, from the
/// base residuals `s.r` at `s.p`. Returns the number of evaluations and
/// whether every displaced residual and every quotient is finite (if not,
/// the column's content is unspecified).
fn difference_column<M: Model + ?Sized>(
    model: &M,
    weights: Option<&[f64]>,
    s: &mut Scratch,
    j: usize,
    e: usize,
    h: f64,
    diff: Diff,
) -> (usize, bool) {
    let m = s.r.len();
    let pe = s.p[e];
    let col = &mut s.j_ext[j * m..(j + 1) * m];
    match diff {
        Diff::Central => {
            let (pp, pm) = (pe + h, pe - h);
            s.p[e] = pp;
            let a = eval_weighted(model, weights, &s.p, &mut s.r_plus);
            s.p[e] = pm;
            let b = eval_weighted(model, weights, &s.p, &mut s.r_minus);
            s.p[e] = pe;
            if a.is_err() || b.is_err() {
                return (2, false);
            }
            let h = pp - pm;
            for ((c, &rp), &rm) in col.iter_mut().zip(&s.r_plus).zip(&s.r_minus) {
                *c = (rp - rm) / h;
            }
            (2, all_finite(col))
        }
        Diff::Up | Diff::Down => {
            let pd = if diff == Diff::Up { pe + h } else { pe - h };
            s.p[e] = pd;
            let a = eval_weighted(model, weights, &s.p, &mut s.r_plus);
            s.p[e] = pe;
            if a.is_err() {
                return (1, false);
            }
            let h = pd - pe;
            for ((c, &rp), &r0) in col.iter_mut().zip(&s.r_plus).zip(&s.r) {
                *c = (rp - r0) / h;
            }
            (1, all_finite(col))
        }
    }
}

/// Retries finite-difference column `j` (external parameter `e`), which came
/// out all zero or not finite with the standard step `h0`, with the steps
/// `h0·10^k` (k = 1, 2, …) up to `cap` (the last step is `cap`; `cap` is
/// [`RETRY_CAP`]·|p|: 8 steps after a forward difference, 6 after a central
/// one). The standard step resolves the slope only where the model changes
/// by more than its rounding over `h0`; a model that saturates in floating
/// point (`1 − exp(−b·x)` is exactly 1 once `b·x > 37`) has a zero
/// difference there and a non-zero one over a larger step. Increasing the
/// interval by factors of 10 until the difference is well above the
/// rounding of the function is the step selection of Gill, Murray & Wright,
/// *Practical Optimization* (1981), §8.6 (see also Dennis & Schnabel,
/// *Numerical Methods for Unconstrained Optimization and Nonlinear
/// Equations*, 1983, §5.4); here it is taken only when the standard step
/// sees nothing, so every other column is the standard one, bit for bit.
/// At each step: a central difference if `central` and both sides lie in
/// `bounds`, otherwise one-sided into the box, upward first, then downward;
/// the retry stops where neither side fits. A displaced residual that is not
/// finite only skips that side. The first column that is finite and not all
/// zero is kept: `(evaluations, true)`; `(evaluations, false)` if none is
/// (the column's content is then unspecified).
#[allow(clippy::too_many_arguments)]
fn retry_column<M: Model + ?Sized>(
    model: &M,
    weights: Option<&[f64]>,
    s: &mut Scratch,
    j: usize,
    e: usize,
    h0: f64,
    cap: f64,
    (lo, hi): (f64, f64),
    central: bool,
) -> (usize, bool) {
    let m = s.r.len();
    let pe = s.p[e];
    let mut n_eval = 0;
    let mut h = h0;
    while h < cap {
        h = (h * 10.0).min(cap);
        let (up_ok, down_ok) = (pe + h <= hi, pe - h >= lo);
        let sides: &[Diff] = match (central && up_ok && down_ok, up_ok, down_ok) {
            (true, _, _) => &[Diff::Central],
            (false, true, true) => &[Diff::Up, Diff::Down],
            (false, true, false) => &[Diff::Up],
            (false, false, true) => &[Diff::Down],
            (false, false, false) => return (n_eval, false),
        };
        for &diff in sides {
            let (n, finite) = difference_column(model, weights, s, j, e, h, diff);
            n_eval += n;
            if finite && s.j_ext[j * m..(j + 1) * m].iter().any(|&c| c != 0.0) {
                return (n_eval, true);
            }
        }
    }
    (n_eval, false)
}

/// The problem as seen by the Levenberg–Marquardt core (internal
/// parameters `q`).
struct Problem<'a, M: ?Sized> {
    model: &'a M,
    setup: &'a Setup<'a>,
    base: &'a [f64],
    scratch: Scratch,
    n_evals: usize,
    n_jac: usize,
    n_fd: usize,
    failure: Option<FitError>,
    /// The model asked to stop at the point accepted last ([`Model::stop_at`]).
    stopped: bool,
    /// The most recent evaluation was non-finite (and rejected as a step).
    last_nonfinite: Option<FitError>,
    reject_nonfinite: bool,
    /// Evaluate residuals and Jacobian together ([`Model::residuals_and_jacobian`])
    /// while the Jacobian is analytic and the model has not declined.
    with_jacobian: bool,
}

impl<M: Model + ?Sized> Problem<'_, M> {
    /// [`external_jacobian`] at the internal parameters `q` (into the scratch), counted;
    /// `false` with the failure recorded.
    fn external_jacobian_at(&mut self, q: &[f64]) -> bool {
        let s = &mut self.scratch;
        self.setup.fill_external(q, self.base, &mut s.p);
        // The core asks for the Jacobian at each point it accepts, once, right after
        // evaluating the residuals there (into the scratch).
        let sse = sum_sq(&s.r);
        if self.model.stop_at(&s.p, sse) {
            self.stopped = true;
            return false;
        }
        self.n_jac += 1;
        match external_jacobian(self.model, self.setup, s) {
            Ok(extra) => {
                self.n_fd += extra;
                true
            }
            Err(e) => {
                self.failure = Some(jac_error(e, &s.p));
                false
            }
        }
    }
}

impl<M: Model + ?Sized> LmProblem for Problem<'_, M> {
    fn residuals(&mut self, q: &[f64], fvec: &mut [f64]) -> bool {
        self.n_evals += 1;
        let eval = self.n_evals;
        let s = &mut self.scratch;
        self.setup.fill_external(q, self.base, &mut s.p);
        s.j_kept = false;
        // With an analytic Jacobian, the residuals and the Jacobian together if the
        // model offers it (the Jacobian kept for `jacobian` at this point).
        let together = self.with_jacobian && self.setup.jac.get() == Jac::Analytic;
        if together && s.j_full.len() != self.setup.m * self.setup.n {
            s.j_full = vec![0.0; self.setup.m * self.setup.n];
        }
        let weights = self.setup.weights;
        let mut kept_jacobian = false;
        let result = match together.then(|| {
            eval_weighted_with_jacobian(self.model, weights, &s.p, &mut s.r, &mut s.j_full)
        }) {
            Some(Ok(true)) => {
                kept_jacobian = true;
                Ok(())
            }
            Some(Err(point)) => Err(point),
            declined => {
                if declined.is_some() {
                    self.with_jacobian = false;
                }
                eval_weighted(self.model, weights, &s.p, &mut s.r)
            }
        };
        match result {
            Ok(()) => {
                if kept_jacobian {
                    s.p_j.copy_from_slice(&s.p);
                    s.j_kept = true;
                }
                match &mut s.p_r {
                    Some(v) => v.copy_from_slice(&s.p),
                    None => s.p_r = Some(s.p.clone()),
                }
                self.last_nonfinite = None;
                fvec.copy_from_slice(&s.r);
                true
            }
            Err(point) => {
                s.p_r = None;
                let err = FitError::NonFiniteResidual {
                    at_eval: eval,
                    point,
                    params: s.p.clone(),
                };
                if self.reject_nonfinite && eval > 1 {
                    self.last_nonfinite = Some(err);
                    fvec.fill(REJECT_VALUE);
                    true
                } else {
                    self.failure = Some(err);
                    false
                }
            }
        }
    }

    fn jacobian(&mut self, q: &[f64], fjac: &mut [f64]) -> bool {
        if !self.external_jacobian_at(q) {
            return false;
        }
        let s = &self.scratch;
        let m = self.setup.m;
        for (j, (t, &qj)) in self.setup.transforms.iter().zip(q).enumerate() {
            let d = t.dp_dq(qj);
            let src = &s.j_ext[j * m..(j + 1) * m];
            for (o, &v) in fjac[j * m..(j + 1) * m].iter_mut().zip(src) {
                *o = v * d;
            }
        }
        true
    }

    fn reduced_jacobian(
        &mut self,
        q: &[f64],
        fvec: &[f64],
        r: &mut [f64],
        qtf: &mut [f64],
    ) -> bool {
        if !self.external_jacobian_at(q) {
            return false;
        }
        let s = &self.scratch;
        let k = self.setup.k();
        let scale: Vec<f64> = self
            .setup
            .transforms
            .iter()
            .zip(q)
            .map(|(t, &qj)| t.dp_dq(qj))
            .collect();
        // [J | r] → its (k + 1)-row triangle: R and Qᵀr.
        let Some(t) = JacobianRows::new(self.setup, s, &scale, Some(fvec)).triangle() else {
            self.failure = Some(jac_error(JacError::NonFinite, &s.p));
            return false;
        };
        for j in 0..k {
            for i in 0..k {
                r[i + j * k] = if i <= j { t.get(i, j) } else { 0.0 };
            }
            qtf[j] = t.get(j, k);
        }
        true
    }
}

fn jac_error(e: JacError, p: &[f64]) -> FitError {
    match e {
        JacError::NonFinite => FitError::NonFiniteJacobian { params: p.to_vec() },
        JacError::NotSupplied => {
            invalid("JacobianMode::Analytic requested but the model supplies no Jacobian")
        }
    }
}

fn invalid(message: impl Into<String>) -> FitError {
    FitError::InvalidInput {
        message: message.into(),
    }
}

/// Sum of squares with Neumaier compensation.
fn sum_sq(v: &[f64]) -> f64 {
    let (mut sum, mut c) = (0.0f64, 0.0f64);
    for &x in v {
        let t = x * x;
        let s = sum + t;
        c += if sum.abs() >= t {
            (sum - s) + t
        } else {
            (t - s) + sum
        };
        sum = s;
    }
    sum + c
}

/// Covariance-type result: `(JᵀJ)⁻¹` or the rank deficiency.
enum Inverse {
    Ok(Vec<Vec<f64>>),
    Singular { rank: usize, involved: Vec<usize> },
    Failed,
}

/// `(JᵀJ)⁻¹` for the column-major `m × k` Jacobian, via the SVD of the
/// column-equilibrated matrix `J D⁻¹ = U S Vᵀ`:
/// `(JᵀJ)⁻¹ = D⁻¹ V S⁻² Vᵀ D⁻¹` (Golub & Van Loan, *Matrix Computations*,
/// §5.5; the equilibration makes the rank test scale-invariant).
fn inverse_normal(j: &[f64], m: usize, k: usize, rtol: f64) -> Inverse {
    let mut d = vec![0.0; k];
    let mut a = DMatrix::from_column_slice(m, k, j);
    let mut zero_cols = Vec::new();
    for (c, dc) in d.iter_mut().enumerate() {
        let norm = a.column(c).norm();
        if norm == 0.0 || !norm.is_finite() {
            zero_cols.push(c);
            *dc = 1.0;
        } else {
            *dc = norm;
            a.column_mut(c).unscale_mut(norm);
        }
    }
    if !zero_cols.is_empty() {
        return Inverse::Singular {
            rank: k - zero_cols.len(),
            involved: zero_cols,
        };
    }
    let Some(svd) = a.try_svd(false, true, f64::EPSILON, 100_000) else {
        return Inverse::Failed;
    };
    let Some(vt) = svd.v_t else {
        return Inverse::Failed;
    };
    let s = &svd.singular_values;
    let smax = s.iter().copied().fold(0.0, f64::max);
    let tol = rtol * smax;
    let rank = s.iter().filter(|&&v| v > tol).count();
    if rank < k {
        let mut involved = Vec::new();
        for (r, &sv) in s.iter().enumerate() {
            if sv <= tol {
                for c in 0..k {
                    if vt[(r, c)].abs() > 0.1 && !involved.contains(&c) {
                        involved.push(c);
                    }
                }
            }
        }
        involved.sort_unstable();
        return Inverse::Singular { rank, involved };
    }
    let mut cov = vec![vec![0.0; k]; k];
    for (a_, row) in cov.iter_mut().enumerate() {
        for (b_, c) in row.iter_mut().enumerate() {
            let mut acc = 0.0;
            for (r, &sv) in s.iter().enumerate() {
                acc += vt[(r, a_)] * vt[(r, b_)] / (sv * sv);
            }
            *c = acc / (d[a_] * d[b_]);
        }
    }
    Inverse::Ok(cov)
}

/// Outcome of one start.
fn fit_from<M: Model + ?Sized>(
    model: &M,
    setup: &Setup<'_>,
    start: &[f64],
    opts: &FitOptions,
) -> Result<FitReport, FitError> {
    let (m, k) = (setup.m, setup.k());
    let q0: Vec<f64> = setup
        .free
        .iter()
        .zip(&setup.transforms)
        .map(|(&e, t)| t.to_internal(start[e]))
        .collect();
    let mut problem = new_problem(model, setup, start, opts);
    let cfg = lm_config(opts, k);
    let mut q = q0;
    let mut lm = if setup.tall {
        Lm::reduced(m, k)
    } else {
        Lm::new(m, k)
    };
    let outcome = lm.minimize(&mut problem, &mut q, &cfg);

    let termination = termination_of(outcome.stop, &mut problem)?;

    // Statistics at the solution, in external parameters.
    let n_iterations = problem.n_jac;
    let n_evals = problem.n_evals;
    let mut n_fd = problem.n_fd;
    let mut s = problem.scratch;
    setup.fill_external(&q, start, &mut s.p);
    solution_residuals(model, setup, &lm, &outcome, &mut s, n_evals)?;
    let sse = sum_sq(&s.r);
    match external_jacobian(model, setup, &mut s) {
        Ok(extra) => n_fd += extra,
        Err(e) => return Err(jac_error(e, &s.p)),
    }
    let rtol = opts.singular_rtol.unwrap_or(m.max(k) as f64 * f64::EPSILON);
    let inv = if setup.tall {
        // (JᵀJ)⁻¹ = (RᵀR)⁻¹ from the triangular factor of the weighted Jacobian: the same
        // singular values, k × k instead of m × k.
        let ones = vec![1.0; k];
        match JacobianRows::new(setup, &s, &ones, None).triangle() {
            Some(t) => {
                let r: Vec<f64> = (0..k * k).map(|e| t.get(e % k, e / k)).collect();
                inverse_normal(&r, k, k, rtol)
            }
            None => return Err(jac_error(JacError::NonFinite, &s.p)),
        }
    } else {
        inverse_normal(&s.j_ext, m, k, rtol)
    };

    let dof = (m - k) as f64;
    let reduced = sse / dof;
    let scale = if opts.scale_covar { reduced } else { 1.0 };
    let (covariance, correlation) = covariance_and_correlation(&inv, scale);

    let nf = m as f64;
    let (aic, bic) = information_criteria(sse, m, k);
    let r_squared = r_squared(model, setup, sse);

    let params = fitted_params(setup, &s, start, &covariance);

    let report = FitReport {
        params,
        n_points: m,
        n_free: k,
        sse,
        reduced_chi_square: reduced,
        rmse: (sse / nf).sqrt(),
        r_squared,
        aic,
        bic,
        covariance,
        correlation,
        scale_covar: opts.scale_covar,
        weighted: setup.weights.is_some(),
        n_iterations,
        n_evals,
        n_fd_evals: n_fd,
        jacobian: setup.jac.get().label().to_string(),
        termination,
        multistart: None,
        shared: None,
    };
    finish(report, inv, setup, &s, sse)
}

/// The problem of one start: its buffers, counters and options.
fn new_problem<'a, M: Model + ?Sized>(
    model: &'a M,
    setup: &'a Setup<'a>,
    start: &'a [f64],
    opts: &FitOptions,
) -> Problem<'a, M> {
    let (m, n, k) = (setup.m, setup.n, setup.k());
    let scratch = Scratch {
        p: start.to_vec(),
        r: vec![0.0; m],
        p_r: None,
        r_plus: vec![0.0; m],
        r_minus: vec![0.0; m],
        j_full: if setup.jac.get() == Jac::Analytic {
            vec![0.0; m * n]
        } else {
            Vec::new()
        },
        j_ext: if setup.tall && setup.jac.get() == Jac::Analytic {
            Vec::new()
        } else {
            vec![0.0; m * k]
        },
        p_j: vec![0.0; n],
        j_kept: false,
    };
    Problem {
        model,
        setup,
        base: start,
        scratch,
        n_evals: 0,
        n_jac: 0,
        n_fd: 0,
        failure: None,
        stopped: false,
        last_nonfinite: None,
        reject_nonfinite: opts.reject_nonfinite_steps,
        with_jacobian: true,
    }
}

/// The core's tolerances and evaluation budget for `k` free parameters.
fn lm_config(opts: &FitOptions, k: usize) -> LmConfig {
    let max_evals = opts.max_evals.unwrap_or(1000 * (k + 1)).max(1);
    let patience = max_evals.div_ceil(k + 1).max(1);
    LmConfig {
        ftol: opts.ftol,
        xtol: opts.xtol,
        gtol: opts.gtol,
        stepbound: opts.stepbound,
        max_fev: patience * (k + 1),
    }
}

/// The termination of the core as a [`Termination`], or the failure it stands for.
fn termination_of<M: Model + ?Sized>(
    stop: LmStop,
    problem: &mut Problem<'_, M>,
) -> Result<Termination, FitError> {
    let termination = match stop {
        LmStop::User if problem.stopped => Termination::Stopped,
        LmStop::User => {
            return Err(problem
                .failure
                .take()
                .unwrap_or_else(|| FitError::NumericalBreakdown {
                    message: "model evaluation failed".into(),
                }));
        }
        LmStop::Numerical(what) => {
            if let Some(f) = problem.failure.take() {
                return Err(f);
            }
            return Err(FitError::NumericalBreakdown {
                message: what.to_string(),
            });
        }
        LmStop::MaxEvals => Termination::IterationLimit,
        LmStop::ResidualsZero => Termination::ResidualsZero,
        LmStop::Orthogonal => Termination::Orthogonal,
        LmStop::Converged { ftol, xtol } => Termination::Converged { ftol, xtol },
        LmStop::MachinePrecision(c) => Termination::MachinePrecision {
            criterion: c.to_string(),
        },
    };

    // A trust region that collapsed against a non-finite region is not a
    // convergence.
    if let Some(e) = problem.last_nonfinite.take() {
        if termination != Termination::IterationLimit {
            return Err(e);
        }
    }
    Ok(termination)
}

/// The weighted residuals at the solution `s.p`, in `s.r`.
fn solution_residuals<M: Model + ?Sized>(
    model: &M,
    setup: &Setup<'_>,
    lm: &Lm,
    outcome: &LmOutcome,
    s: &mut Scratch,
    n_evals: usize,
) -> Result<(), FitError> {
    // The core keeps the residuals of the point it returns (finite: the start
    // is checked, and a step is accepted only if it reduced the norm); reuse
    // them instead of evaluating the model again.
    let fvec = lm.fvec();
    if outcome.fnorm.is_finite() && fvec.iter().all(|v| v.is_finite()) {
        s.r.copy_from_slice(fvec);
    } else if let Err(point) = eval_weighted(model, setup.weights, &s.p, &mut s.r) {
        return Err(FitError::NonFiniteResidual {
            at_eval: n_evals + 1,
            point,
            params: s.p.clone(),
        });
    }
    s.p_r = Some(s.p.clone());
    Ok(())
}

/// A `k × k` matrix, row by row.
type Matrix = Vec<Vec<f64>>;

/// The covariance (scaled by `scale`) and the correlation matrix, if the
/// Jacobian at the solution has full rank.
fn covariance_and_correlation(inv: &Inverse, scale: f64) -> (Option<Matrix>, Option<Matrix>) {
    let covariance = match inv {
        Inverse::Ok(c) => Some(
            c.iter()
                .map(|row| row.iter().map(|v| v * scale).collect::<Vec<_>>())
                .collect::<Vec<_>>(),
        ),
        _ => None,
    };
    let correlation = covariance.as_deref().map(correlation);
    (covariance, correlation)
}

/// The correlation matrix of a covariance matrix: C_ab / √(C_aa C_bb), clamped to
/// [−1, 1]; 1 on the diagonal, 0 where a variance is 0.
pub fn correlation(c: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let k = c.len();
    (0..k)
        .map(|a| {
            (0..k)
                .map(|b| {
                    let d = (c[a][a] * c[b][b]).sqrt();
                    if a == b {
                        1.0
                    } else if d > 0.0 {
                        (c[a][b] / d).clamp(-1.0, 1.0)
                    } else {
                        0.0
                    }
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// The (weighted) coefficient of determination, if the model has observations.
fn r_squared<M: Model + ?Sized>(model: &M, setup: &Setup<'_>, sse: f64) -> Option<f64> {
    model
        .observations()
        .and_then(|y| r_squared_of(y, setup.weights, setup.m, sse))
}

/// `R² = 1 − χ² / Σ w_i²(y_i − ȳ)²` of the first `m` observations `y` (see [`FitReport`]);
/// `None` if `y` does not have `m` entries or is constant.
pub(crate) fn r_squared_of(y: &[f64], weights: Option<&[f64]>, m: usize, sse: f64) -> Option<f64> {
    if y.len() != m {
        return None;
    }
    let w2 = |i: usize| weights.map_or(1.0, |w| w[i] * w[i]);
    let sw: f64 = (0..m).map(w2).sum();
    let ybar = (0..m).map(|i| w2(i) * y[i]).sum::<f64>() / sw;
    let sst: f64 = (0..m).map(|i| w2(i) * (y[i] - ybar).powi(2)).sum();
    (sst > 0.0 && sst.is_finite()).then(|| 1.0 - sse / sst)
}

/// lmfit's AIC and BIC of `χ² = sse` over `m` points and `k` free parameters (see
/// [`FitReport`]; `χ²` floored at `1e-250·m`).
pub(crate) fn information_criteria(sse: f64, m: usize, k: usize) -> (f64, f64) {
    let nf = m as f64;
    let chi = sse.max(1e-250 * nf);
    let neg2ll = nf * (chi / nf).ln();
    (neg2ll + 2.0 * k as f64, neg2ll + nf.ln() * k as f64)
}

/// The fitted parameters at `s.p`, with their standard errors.
fn fitted_params(
    setup: &Setup<'_>,
    s: &Scratch,
    start: &[f64],
    covariance: &Option<Matrix>,
) -> Vec<FittedParameter> {
    let mut free_pos = 0;
    setup
        .params
        .iter()
        .enumerate()
        .map(|(e, par)| {
            let value = s.p[e];
            let stderr = if par.fixed {
                None
            } else {
                let j = free_pos;
                free_pos += 1;
                covariance.as_ref().map(|c| c[j][j].sqrt())
            };
            let near = |b: Option<f64>| {
                b.is_some_and(|b| b.is_finite() && (value - b).abs() <= 1e-9 * b.abs().max(1.0))
            };
            FittedParameter {
                name: par.name.clone(),
                value,
                init: start[e],
                stderr,
                min: par.min,
                max: par.max,
                fixed: par.fixed,
                at_bound: !par.fixed && (near(par.min) || near(par.max)),
                stderr_statistical: None,
                stderr_systematic: None,
            }
        })
        .collect()
}

/// The report, or the error that carries it (iteration limit, singular Jacobian).
fn finish(
    report: FitReport,
    inv: Inverse,
    setup: &Setup<'_>,
    s: &Scratch,
    sse: f64,
) -> Result<FitReport, FitError> {
    let k = setup.k();
    if report.termination == Termination::IterationLimit {
        return Err(FitError::IterationLimit {
            report_so_far: Box::new(report),
        });
    }
    match inv {
        Inverse::Ok(_) => Ok(report),
        Inverse::Singular { rank, involved } => Err(FitError::SingularJacobian {
            rank,
            n_free: k,
            involved: involved
                .into_iter()
                .map(|j| setup.params[setup.free[j]].name.clone())
                .collect(),
            params: s.p.clone(),
            sse,
            report_so_far: Box::new(report),
        }),
        Inverse::Failed => Err(FitError::NumericalBreakdown {
            message: "the SVD of the Jacobian at the solution did not converge".into(),
        }),
    }
}

fn validate<'a, M: Model + ?Sized>(
    model: &M,
    params: &'a [Parameter],
    weights: Option<&'a [f64]>,
    opts: &FitOptions,
) -> Result<Setup<'a>, FitError> {
    let n = model.n_params();
    let m = model.n_points();
    if params.len() != n {
        return Err(invalid(format!(
            "the model has {n} parameters but {} were given",
            params.len()
        )));
    }
    if let Some(w) = weights {
        if w.len() != m {
            return Err(invalid(format!("{} weights for {m} points", w.len())));
        }
        if let Some(i) = w.iter().position(|&v| !(v.is_finite() && v > 0.0)) {
            return Err(invalid(format!(
                "weight {i} is {} (weights must be finite and > 0)",
                w[i]
            )));
        }
    }
    let mut free = Vec::new();
    let mut transforms = Vec::new();
    for (e, p) in params.iter().enumerate() {
        if !p.value.is_finite() {
            return Err(invalid(format!(
                "parameter {} has value {}",
                p.name, p.value
            )));
        }
        if p.min.is_some_and(f64::is_nan) || p.max.is_some_and(f64::is_nan) {
            return Err(invalid(format!("parameter {} has a NaN bound", p.name)));
        }
        let (lo, hi) = (
            p.min.unwrap_or(f64::NEG_INFINITY),
            p.max.unwrap_or(f64::INFINITY),
        );
        if lo >= hi && !p.fixed {
            return Err(invalid(format!(
                "parameter {}: min {lo} must be < max {hi} (use fixed for a constant)",
                p.name
            )));
        }
        if !(lo..=hi).contains(&p.value) && !p.fixed {
            return Err(invalid(format!(
                "parameter {} = {} lies outside its bounds [{lo}, {hi}]",
                p.name, p.value
            )));
        }
        if let Some((a, b)) = p.search_range {
            if !(a.is_finite() && b.is_finite() && a < b) {
                return Err(invalid(format!(
                    "parameter {}: search range ({a}, {b}) must be finite with lo < hi",
                    p.name
                )));
            }
        }
        if !p.fixed {
            free.push(e);
            transforms.push(p.transform());
        }
    }
    let k = free.len();
    if k == 0 {
        return Err(invalid("no free parameters"));
    }
    if m <= k {
        return Err(invalid(format!(
            "{m} points for {k} free parameters: need more points than parameters"
        )));
    }
    for (name, v) in [
        ("ftol", opts.ftol),
        ("xtol", opts.xtol),
        ("gtol", opts.gtol),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(invalid(format!("{name} = {v} must be finite and >= 0")));
        }
    }
    if !(opts.stepbound.is_finite() && opts.stepbound > 0.0) {
        return Err(invalid("stepbound must be finite and > 0"));
    }
    if let Some(r) = opts.singular_rtol {
        if !(r.is_finite() && r >= 0.0) {
            return Err(invalid("singular_rtol must be finite and >= 0"));
        }
    }
    if opts
        .max_evals
        .is_some_and(|v| v > usize::MAX / (2 * (k + 1)))
    {
        return Err(invalid("max_evals is too large"));
    }
    if let Some(ms) = &opts.multistart {
        if ms.n_starts == 0 {
            return Err(invalid("multistart.n_starts must be >= 1"));
        }
        let ok = |v: f64, positive: bool| v.is_finite() && (v > 0.0 || (!positive && v == 0.0));
        if !(ok(ms.spread, false) && ok(ms.scale_floor, true) && ok(ms.sse_rtol, false)) {
            return Err(invalid(
                "multistart: spread and sse_rtol must be finite >= 0, scale_floor finite > 0",
            ));
        }
    }
    let jac = match opts.jacobian {
        JacobianMode::Auto | JacobianMode::Analytic => Jac::Analytic,
        JacobianMode::Central => Jac::Central,
        JacobianMode::Forward => Jac::Forward,
    };
    Ok(Setup {
        n,
        m,
        free,
        transforms,
        weights,
        jac: Cell::new(jac),
        auto: opts.jacobian == JacobianMode::Auto,
        params,
        tall: m >= TALL_ROWS && m >= TALL_RATIO * k,
    })
}

/// Fits `model` to its data by Levenberg–Marquardt.
///
/// * `params`: one [`Parameter`] per model parameter (starting value, bounds,
///   fixed flag);
/// * `weights`: optional per-point weights `w_i = 1/σ_i`; the solver
///   minimises `χ² = Σ (w_i r_i)²`;
/// * `opts`: tolerances, Jacobian mode, multi-start, covariance scaling.
///
/// # Errors
/// Every failure is a typed [`FitError`]: invalid input, non-finite
/// residuals or Jacobian, evaluation limit, singular Jacobian at the
/// solution, numerical breakdown. With multi-start the best converged start
/// is returned, and the error of the given start if none converged.
pub fn fit<M: Model + ?Sized>(
    model: &M,
    params: &[Parameter],
    weights: Option<&[f64]>,
    opts: &FitOptions,
) -> Result<FitReport, FitError> {
    let setup = validate(model, params, weights, opts)?;
    let start: Vec<f64> = params.iter().map(|p| p.value).collect();
    let Some(ms) = opts.multistart.filter(|ms| ms.n_starts > 1) else {
        return fit_from(model, &setup, &start, opts);
    };

    let mut rng = SplitMix64::new(ms.seed);
    let ranges: Vec<(f64, f64)> = setup
        .free
        .iter()
        .map(|&e| multistart::search_range(&params[e], &ms))
        .collect();
    let design = multistart::latin_hypercube(&mut rng, ms.n_starts - 1, &ranges);
    let mut starts = vec![start.clone()];
    for row in design {
        let mut s = start.clone();
        for (&e, v) in setup.free.iter().zip(row) {
            s[e] = v;
        }
        starts.push(s);
    }

    let mut results = Vec::with_capacity(starts.len());
    for s in &starts {
        results.push(fit_from(model, &setup, s, opts));
    }
    let best = results
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.as_ref().ok().map(|r| (i, r.sse)))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    let Some((best_i, best_sse)) = best else {
        return Err(results
            .into_iter()
            .next()
            .and_then(Result::err)
            .unwrap_or_else(|| invalid("no start converged")));
    };
    let at_best: Vec<&FitReport> = results
        .iter()
        .filter_map(|r| r.as_ref().ok())
        .filter(|r| r.sse - best_sse <= ms.sse_rtol * best_sse.abs())
        .collect();
    let param_spread = setup
        .free
        .iter()
        .map(|&e| {
            let (lo, hi) = at_best
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |a, r| {
                    (a.0.min(r.params[e].value), a.1.max(r.params[e].value))
                });
            hi - lo
        })
        .collect();
    let n_at_best = at_best.len();
    let sse_max = results
        .iter()
        .filter_map(|r| r.as_ref().ok().map(|r| r.sse))
        .fold(best_sse, f64::max);
    let outcomes: Vec<StartOutcome> = starts
        .iter()
        .zip(&results)
        .map(|(s, r)| match r {
            Ok(r) => StartOutcome {
                start: s.clone(),
                sse: Some(r.sse),
                params: Some(r.values()),
                outcome: "converged".into(),
            },
            Err(e) => StartOutcome {
                start: s.clone(),
                sse: None,
                params: None,
                outcome: e.to_string(),
            },
        })
        .collect();
    let n_converged = results.iter().filter(|r| r.is_ok()).count();
    let mut report = match results.into_iter().nth(best_i) {
        Some(Ok(r)) => r,
        _ => return Err(invalid("internal: best start lost")),
    };
    report.multistart = Some(MultiStartSummary {
        n_starts: starts.len(),
        n_converged,
        n_at_best,
        sse_rtol: ms.sse_rtol,
        best_start: best_i,
        sse_max,
        param_spread,
        starts: outcomes,
    });
    Ok(report)
}

/// The finite-difference Jacobian `∂r_i/∂p_j` of `model` at `p`
/// (row-major `n_points × n_params`, unweighted, no bounds), with the same
/// steps the solver uses: central (`h = ε^(1/3)|p|`) if `central`, else
/// forward (`h = sqrt(ε)|p|`), and a column that comes out all zero or not
/// finite retried with larger steps (see [`JacobianMode::Forward`]). Use it
/// to check an analytic Jacobian.
///
/// # Errors
/// [`FitError::InvalidInput`] if `p` has the wrong length,
/// [`FitError::NonFiniteJacobian`] if a residual is not finite.
pub fn numerical_jacobian<M: Model + ?Sized>(
    model: &M,
    p: &[f64],
    central: bool,
) -> Result<Vec<f64>, FitError> {
    let (n, m) = (model.n_params(), model.n_points());
    if p.len() != n {
        return Err(invalid(format!("{} values for {n} parameters", p.len())));
    }
    let params: Vec<Parameter> = p
        .iter()
        .enumerate()
        .map(|(i, &v)| Parameter::new(format!("p{i}"), v))
        .collect();
    let setup = Setup {
        n,
        m,
        free: (0..n).collect(),
        transforms: vec![Transform::Identity; n],
        weights: None,
        jac: Cell::new(if central { Jac::Central } else { Jac::Forward }),
        auto: false,
        params: &params,
        tall: false,
    };
    let mut s = Scratch {
        p: p.to_vec(),
        r: vec![0.0; m],
        p_r: None,
        r_plus: vec![0.0; m],
        r_minus: vec![0.0; m],
        j_full: Vec::new(),
        j_ext: vec![0.0; m * n],
        p_j: Vec::new(),
        j_kept: false,
    };
    external_jacobian(model, &setup, &mut s).map_err(|e| jac_error(e, p))?;
    let mut out = vec![0.0; m * n];
    for i in 0..m {
        for j in 0..n {
            out[i * n + j] = s.j_ext[j * m + i];
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A model of `m` points that is never evaluated.
    struct Size(usize);

    impl Model for Size {
        fn n_params(&self) -> usize {
            2
        }
        fn n_points(&self) -> usize {
            self.0
        }
        fn residuals(&self, _: &[f64], out: &mut [f64]) {
            out.fill(0.0);
        }
    }

    /// `tests/tall.rs` certifies the reduced form on problems of 10,000 residuals: they
    /// must take it, and the NIST problems as published must not.
    #[test]
    fn tall_problems_and_only_they_take_the_reduced_form() {
        let params = [Parameter::new("a", 1.0), Parameter::new("b", 1.0)];
        let opts = FitOptions::default();
        let tall = |m| validate(&Size(m), &params, None, &opts).unwrap().tall;
        assert!(tall(10_000) && tall(TALL_ROWS));
        assert!(!tall(TALL_ROWS - 1) && !tall(250));
    }
}
