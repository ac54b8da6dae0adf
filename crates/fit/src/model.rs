//! The [`Model`] trait and closure-based curve models.

use crate::FitError;

/// A least-squares problem: `n_points` residuals depending on `n_params`
/// parameters.
///
/// Residuals are **unweighted** and defined as *model − data*:
/// `r_i(p) = f_i(p) − y_i`. Per-point weights `w_i = 1/σ_i` are applied by
/// [`crate::fit`], which minimises `Σ (w_i r_i)²`.
///
/// Implementations must not allocate if they want to be fast; the solver
/// calls them with slices it owns and reuses.
pub trait Model {
    /// Number of parameters (including any that will be held fixed).
    fn n_params(&self) -> usize;

    /// Number of residuals (data points).
    fn n_points(&self) -> usize;

    /// Writes the residuals `r_i = f_i(p) − y_i` into `out`
    /// (`p.len() == n_params()`, `out.len() == n_points()`).
    ///
    /// Non-finite values are allowed here; the solver reports them as
    /// [`FitError::NonFiniteResidual`] (or rejects the step, see
    /// [`crate::FitOptions::reject_nonfinite_steps`]).
    fn residuals(&self, p: &[f64], out: &mut [f64]);

    /// Optionally writes the analytic Jacobian `∂r_i/∂p_j` into `out`,
    /// row-major, `n_points × n_params` (entry `(i, j)` at `i * n_params + j`).
    /// Returns `false` (the default) if no analytic Jacobian is available,
    /// in which case finite differences are used.
    fn jacobian(&self, p: &[f64], out: &mut [f64]) -> bool {
        let _ = (p, out);
        false
    }

    /// Optionally writes the residuals into `out` **and** the analytic Jacobian
    /// into `jac` (as [`Model::residuals`] and [`Model::jacobian`] would, and
    /// with the same values) in one call, for models that compute both in one
    /// pass for little more than the residuals alone. Returns `false` (the
    /// default) if the model does not offer it; then it must write nothing, and
    /// the solver calls [`Model::residuals`] and [`Model::jacobian`] separately
    /// from then on.
    ///
    /// With an analytic Jacobian the solver then evaluates every trial point
    /// this way and keeps the Jacobian: the Levenberg–Marquardt iteration asks
    /// for the Jacobian only at a point whose residuals it has just evaluated
    /// (an accepted step), and there the kept one is used instead of calling
    /// [`Model::jacobian`] again. A rejected step wastes the Jacobian part of
    /// its evaluation, so this pays when the Jacobian costs less than the
    /// residuals alone (one shared pass) — not, say, for a Jacobian by
    /// finite differences inside the model.
    fn residuals_and_jacobian(&self, p: &[f64], out: &mut [f64], jac: &mut [f64]) -> bool {
        let _ = (p, out, jac);
        false
    }

    /// The observations `y_i`, if the model knows them. Only used for the
    /// coefficient of determination R² in the report.
    fn observations(&self) -> Option<&[f64]> {
        None
    }

    /// Asked at every point the iteration accepts — the start, then after each
    /// successful step, before the Jacobian there is evaluated — with the
    /// parameters `p` (fixed ones at their values) and the sum of squares the
    /// fit minimises there (weighted; with shared components, the prior rows
    /// included); `true` ends the fit at `p` with [`crate::Termination::Stopped`]:
    /// a report of the point reached, not a convergence. The default never
    /// stops. A caller that knows more about its problem than the iteration does
    /// uses it to cut a run short, e.g. once a parameter is on its way onto a
    /// bound it will be held on, or once a start has reached another's minimum.
    fn stop_at(&self, p: &[f64], sse: f64) -> bool {
        let _ = (p, sse);
        false
    }
}

impl<M: Model + ?Sized> Model for &M {
    fn n_params(&self) -> usize {
        (**self).n_params()
    }
    fn n_points(&self) -> usize {
        (**self).n_points()
    }
    fn residuals(&self, p: &[f64], out: &mut [f64]) {
        (**self).residuals(p, out);
    }
    fn jacobian(&self, p: &[f64], out: &mut [f64]) -> bool {
        (**self).jacobian(p, out)
    }
    fn residuals_and_jacobian(&self, p: &[f64], out: &mut [f64], jac: &mut [f64]) -> bool {
        (**self).residuals_and_jacobian(p, out, jac)
    }
    fn observations(&self) -> Option<&[f64]> {
        (**self).observations()
    }
    fn stop_at(&self, p: &[f64], sse: f64) -> bool {
        (**self).stop_at(p, sse)
    }
}

fn check_xy(x: &[f64], y: &[f64]) -> Result<(), FitError> {
    if x.len() != y.len() {
        return Err(FitError::InvalidInput {
            message: format!("x has {} points but y has {}", x.len(), y.len()),
        });
    }
    Ok(())
}

/// A one-dimensional curve `y ≈ f(x; p)` given by a closure, with
/// finite-difference derivatives.
///
/// ```
/// use specula_fit::{fit, Curve, FitOptions, Parameter};
/// let x: Vec<f64> = (0..20).map(|i| i as f64 / 4.0).collect();
/// let y: Vec<f64> = x.iter().map(|&x| 3.0 * (-0.7 * x).exp()).collect();
/// let curve = Curve::new(&x, &y, 2, |x, p| p[0] * (-p[1] * x).exp()).unwrap();
/// let params = [Parameter::new("a", 1.0), Parameter::new("k", 0.1)];
/// let report = fit(&curve, &params, None, &FitOptions::default()).unwrap();
/// assert!((report.value("k").unwrap() - 0.7).abs() < 1e-9);
/// ```
pub struct Curve<'a, F> {
    x: &'a [f64],
    y: &'a [f64],
    n_params: usize,
    f: F,
}

impl<F> core::fmt::Debug for Curve<'_, F> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Curve")
            .field("n_points", &self.x.len())
            .field("n_params", &self.n_params)
            .finish_non_exhaustive()
    }
}

impl<'a, F: Fn(f64, &[f64]) -> f64> Curve<'a, F> {
    /// A curve with `n_params` parameters through the points `(x_i, y_i)`.
    ///
    /// # Errors
    /// [`FitError::InvalidInput`] if `x` and `y` differ in length.
    pub fn new(x: &'a [f64], y: &'a [f64], n_params: usize, f: F) -> Result<Self, FitError> {
        check_xy(x, y)?;
        Ok(Self { x, y, n_params, f })
    }
}

impl<F: Fn(f64, &[f64]) -> f64> Model for Curve<'_, F> {
    fn n_params(&self) -> usize {
        self.n_params
    }
    fn n_points(&self) -> usize {
        self.x.len()
    }
    fn residuals(&self, p: &[f64], out: &mut [f64]) {
        for ((o, &x), &y) in out.iter_mut().zip(self.x).zip(self.y) {
            *o = (self.f)(x, p) - y;
        }
    }
    fn observations(&self) -> Option<&[f64]> {
        Some(self.y)
    }
}

/// A one-dimensional curve with an analytic gradient: the closure
/// `f(x, p, grad)` returns `f(x; p)` and writes `∂f/∂p_j` into `grad`.
pub struct CurveWithGradient<'a, F> {
    x: &'a [f64],
    y: &'a [f64],
    n_params: usize,
    f: F,
}

impl<F> core::fmt::Debug for CurveWithGradient<'_, F> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("CurveWithGradient")
            .field("n_points", &self.x.len())
            .field("n_params", &self.n_params)
            .finish_non_exhaustive()
    }
}

impl<'a, F: Fn(f64, &[f64], &mut [f64]) -> f64> CurveWithGradient<'a, F> {
    /// A curve with `n_params` parameters and an analytic gradient.
    ///
    /// # Errors
    /// [`FitError::InvalidInput`] if `x` and `y` differ in length.
    pub fn new(x: &'a [f64], y: &'a [f64], n_params: usize, f: F) -> Result<Self, FitError> {
        check_xy(x, y)?;
        Ok(Self { x, y, n_params, f })
    }
}

impl<F: Fn(f64, &[f64], &mut [f64]) -> f64> Model for CurveWithGradient<'_, F> {
    fn n_params(&self) -> usize {
        self.n_params
    }
    fn n_points(&self) -> usize {
        self.x.len()
    }
    fn residuals(&self, p: &[f64], out: &mut [f64]) {
        // The gradient is computed and discarded; use a small stack buffer
        // when possible to stay allocation-free.
        let mut stack = [0.0; 16];
        let mut heap = Vec::new();
        let g: &mut [f64] = if self.n_params <= stack.len() {
            &mut stack[..self.n_params]
        } else {
            heap.resize(self.n_params, 0.0);
            &mut heap
        };
        for ((o, &x), &y) in out.iter_mut().zip(self.x).zip(self.y) {
            *o = (self.f)(x, p, g) - y;
        }
    }
    fn jacobian(&self, p: &[f64], out: &mut [f64]) -> bool {
        let n = self.n_params;
        if n == 0 {
            return true;
        }
        for (row, &x) in out.chunks_exact_mut(n).zip(self.x) {
            (self.f)(x, p, row);
        }
        true
    }
    /// The closure computes the gradient with every value anyway: keep it.
    fn residuals_and_jacobian(&self, p: &[f64], out: &mut [f64], jac: &mut [f64]) -> bool {
        let n = self.n_params;
        if n == 0 {
            return false;
        }
        for (((o, row), &x), &y) in out
            .iter_mut()
            .zip(jac.chunks_exact_mut(n))
            .zip(self.x)
            .zip(self.y)
        {
            *o = (self.f)(x, p, row) - y;
        }
        true
    }
    fn observations(&self) -> Option<&[f64]> {
        Some(self.y)
    }
}
