//! Fits with shared, fully correlated components ([`fit_shared`]): generalized least squares
//! with `V = diag(σ²) + Σ_g a_g a_gᵀ`, as one nuisance variable per component.
//!
//! ## The nuisance formulation and its equivalence to GLS
//!
//! A shared component g (a normalization common to a run of points, say) moves the residual
//! of each of its points by `β_g a_i`, with `a_i` its standard uncertainty in the residual's
//! units and `β_g ~ N(0, 1)`. The fit minimises over the parameters `p` **and** the shifts β
//!
//! ```text
//! χ²(p, β) = Σ_i w_i² (r_i(p) + Σ_g β_g a_gi)² + Σ_g β_g²,        w_i = 1/σ_i,
//! ```
//!
//! one extra variable and one extra residual row (`β_g`, weight 1: the unit normal prior)
//! per component. For fixed `p`, with `A = [a_1 … a_G]` (m × G) and `W = diag(w)`, the
//! minimum over β is at `β̂ = −(I + AᵀW²A)⁻¹ AᵀW² r`, where
//!
//! ```text
//! χ²(p, β̂) = rᵀ [W² − W²A (I + AᵀW²A)⁻¹ AᵀW²] r = rᵀ (W⁻² + A Aᵀ)⁻¹ r = rᵀ V⁻¹ r
//! ```
//!
//! by the Woodbury identity (M. A. Woodbury, "Inverting modified matrices", Memorandum
//! Report 42, Statistical Research Group, Princeton, 1950; Golub & Van Loan, *Matrix
//! Computations*, 4th ed., §2.1.4): the generalized least-squares χ² with the covariance
//! `V = diag(σ²) + A Aᵀ` (Aitken 1935). The covariance of `p` is the p-block of the inverse of
//! the Gauss–Newton information of (p, β), `[[JᵀW²J, JᵀW²A], [AᵀW²J, I + AᵀW²A]]`; its Schur
//! complement is `JᵀW²J − JᵀW²A (I + AᵀW²A)⁻¹ AᵀW²J = Jᵀ V⁻¹ J` (the same identity), so the
//! marginal covariance of p is the GLS covariance `(Jᵀ V⁻¹ J)⁻¹`. This is the standard
//! treatment of correlated systematic errors by "shifts" (J. Pumplin et al., "New generation
//! of parton distributions with uncertainties from global QCD analysis", JHEP 07 (2002) 012,
//! Appendix B; J. Pumplin, D. Stump, W.-K. Tung, Phys. Rev. D 65, 014011 (2001)).
//! It costs G columns and rows where GLS would factor an m × m matrix, and the model's
//! Jacobian is used as it is.
//!
//! ## Statistical and systematic parts
//!
//! With `C` the covariance of (p, β) (scaled as [`crate::FitOptions::scale_covar`] says), the
//! **combined** covariance of p is `C_pp` (the report's covariance), and the **statistical**
//! one — what the per-point σ alone give, the shifts held at their fitted values — is the
//! inverse of the precision's p-block, `((C⁻¹)_pp)⁻¹ = C_pp − C_pβ C_ββ⁻¹ C_βp`
//! (block inversion: it is `s² (JᵀW²J)⁻¹`). The **systematic** variance is the
//! difference, `(C_pβ C_ββ⁻¹ C_βp)_jj ≥ 0`, computed as that product, not as a difference of
//! squares. Only the G × G block `C_ββ` is inverted (Cholesky; it is well conditioned: the
//! prior bounds it).
//!
//! ## How a component moves the residuals
//!
//! [`ShiftKind::Additive`]: `r_i + β a_i` (exactly the GLS above). [`ShiftKind::Multiplicative`]:
//! the *model* is scaled, `f_i (1 + β ε_i)` with `ε_i` a relative standard uncertainty and
//! `f_i = r_i + y_i` ([`crate::Model::observations`]), so `a_i = ε_i f_i(p)` follows the
//! model, not the data; for fixed p it is the GLS with `V = diag(σ²) + (ε∘f)(ε∘f)ᵀ`. Scaling
//! the data instead (a covariance built from `ε_i y_i`) biases a fitted normalization low —
//! Peelle's Pertinent Puzzle (G. D'Agostini, "On the use of the covariance matrix to fit
//! correlated data", Nucl. Instrum. Meth. A 346, 306 (1994)).

use core::cell::RefCell;
use core::ops::Range;

use nalgebra::DMatrix;

use crate::solver::{information_criteria, r_squared_of};
use crate::{FitError, FitOptions, FitReport, Model, Parameter, SharedSummary, fit};

/// How a shared component moves the residuals of its points (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShiftKind {
    /// `r_i + β a_i`, `a_i` in the residual's units.
    Additive,
    /// The model scaled: `f_i (1 + β ε_i) − y_i`, `ε_i` relative. Needs the model's
    /// [`crate::Model::observations`].
    Multiplicative,
}

/// One shared, fully correlated component of a contiguous run of points.
#[derive(Clone, Debug, PartialEq)]
pub struct SharedComponent {
    /// The points it applies to (indices into the residuals).
    pub points: Range<usize>,
    /// Its standard uncertainty at each of those points: `a_i` (additive, in the residual's
    /// units) or `ε_i` (multiplicative, relative). Finite.
    pub uncertainty: Vec<f64>,
    /// How it moves the residuals.
    pub kind: ShiftKind,
}

/// The solver iterates on 1 + β, not β: finite differences take steps relative to the
/// variable (h = ε^(1/3)|p|), and at a fitted β of 10⁻¹² a step of 10⁻¹⁷ would leave the
/// shift's column to rounding; around 1 the step is of the order of the prior's width.
const SHIFT_OFFSET: f64 = 1.0;

/// The name of the nuisance variable of component `g` (not a parameter of the model; it is
/// reported in [`FitReport::shared`]).
fn shift_name(g: usize) -> String {
    format!("shared_shift_{g}")
}

/// The model with one nuisance variable and one prior row per shared component.
struct WithShared<'a, M: ?Sized> {
    inner: &'a M,
    shared: &'a [SharedComponent],
    /// The observations, for multiplicative components.
    y: Option<&'a [f64]>,
    n: usize,
    m: usize,
    /// The inner model's Jacobian (m × n) and residuals.
    jac: RefCell<(Vec<f64>, Vec<f64>)>,
}

impl<M: Model + ?Sized> WithShared<'_, M> {
    /// Adds the shifts to the inner residuals `out[..m]` (unshifted on entry) and writes the
    /// prior rows `out[m..]`.
    fn shift(&self, p: &[f64], out: &mut [f64]) {
        for (g, c) in self.shared.iter().enumerate() {
            let b = p[self.n + g] - SHIFT_OFFSET;
            for (i, &a) in c.points.clone().zip(&c.uncertainty) {
                out[i] += b * self.a(c.kind, a, i, out[i]);
            }
            out[self.m + g] = b;
        }
    }
    /// The shift column's entry at point `i` of inner residual `r`.
    fn a(&self, kind: ShiftKind, a: f64, i: usize, r: f64) -> f64 {
        match kind {
            ShiftKind::Additive => a,
            ShiftKind::Multiplicative => a * (r + self.y.map_or(0.0, |y| y[i])),
        }
    }
    /// The augmented Jacobian from the inner one `j` and inner residuals `r`.
    fn fill(&self, p: &[f64], j: &[f64], r: &[f64], out: &mut [f64]) {
        let (n, na) = (self.n, self.n + self.shared.len());
        out.fill(0.0);
        for i in 0..self.m {
            out[i * na..i * na + n].copy_from_slice(&j[i * n..(i + 1) * n]);
        }
        for (g, c) in self.shared.iter().enumerate() {
            let b = p[n + g] - SHIFT_OFFSET;
            for (i, &a) in c.points.clone().zip(&c.uncertainty) {
                let row = &mut out[i * na..(i + 1) * na];
                if c.kind == ShiftKind::Multiplicative {
                    let scale = 1.0 + b * a;
                    row[..n].iter_mut().for_each(|v| *v *= scale);
                }
                row[n + g] = self.a(c.kind, a, i, r[i]);
            }
            out[(self.m + g) * na + n + g] = 1.0;
        }
    }
}

impl<M: Model + ?Sized> Model for WithShared<'_, M> {
    fn n_params(&self) -> usize {
        self.n + self.shared.len()
    }
    fn n_points(&self) -> usize {
        self.m + self.shared.len()
    }
    fn residuals(&self, p: &[f64], out: &mut [f64]) {
        self.inner.residuals(&p[..self.n], &mut out[..self.m]);
        self.shift(p, out);
    }
    fn jacobian(&self, p: &[f64], out: &mut [f64]) -> bool {
        let mut guard = self.jac.borrow_mut();
        let (j, r) = &mut *guard;
        if !self.inner.jacobian(&p[..self.n], j) {
            return false;
        }
        if self.y.is_some() {
            self.inner.residuals(&p[..self.n], r);
        }
        self.fill(p, j, r, out);
        true
    }
    fn residuals_and_jacobian(&self, p: &[f64], out: &mut [f64], jac: &mut [f64]) -> bool {
        let mut guard = self.jac.borrow_mut();
        let (j, _) = &mut *guard;
        if !self
            .inner
            .residuals_and_jacobian(&p[..self.n], &mut out[..self.m], j)
        {
            return false;
        }
        self.fill(p, j, &out[..self.m], jac);
        self.shift(p, out);
        true
    }
    fn stop_at(&self, p: &[f64], sse: f64) -> bool {
        self.inner.stop_at(&p[..self.n], sse)
    }
}

/// Fits `model` as [`fit`] does, with the shared, fully correlated components `shared`
/// (one nuisance variable each; see the module documentation): the χ² minimised is the
/// generalized least-squares `rᵀ V⁻¹ r` with `V = diag(1/w²) + Σ_g a_g a_gᵀ`.
///
/// The report is in the model's parameters: `covariance` and `stderr` are the combined ones
/// (the marginal of the parameters, the shifts integrated out), each free parameter has
/// [`crate::FittedParameter::stderr_statistical`] and `stderr_systematic`, and
/// [`FitReport::shared`] holds the fitted shifts and the statistical covariance.
/// `sse` is the GLS χ² (the prior rows included), `n_points` and `n_free` count the data
/// and the model's parameters (χ²/(N − k) and the information criteria are over them).
/// Without components it is [`fit`], bit for bit.
///
/// # Errors
/// As [`fit`]; [`FitError::InvalidInput`] if a component's points are out of range,
/// overlap another's, its uncertainties are not one finite value per point, or it is
/// multiplicative and the model has no observations.
pub fn fit_shared<M: Model + ?Sized>(
    model: &M,
    params: &[Parameter],
    weights: Option<&[f64]>,
    shared: &[SharedComponent],
    opts: &FitOptions,
) -> Result<FitReport, FitError> {
    if shared.is_empty() {
        return fit(model, params, weights, opts);
    }
    let (n, m, n_shared) = (model.n_params(), model.n_points(), shared.len());
    check(shared, m)?;
    let y = model.observations();
    if shared.iter().any(|c| c.kind == ShiftKind::Multiplicative) && y.is_none_or(|y| y.len() != m)
    {
        return Err(FitError::InvalidInput {
            message: "a multiplicative shared component needs the model's observations".into(),
        });
    }
    if params.len() != n {
        return Err(FitError::InvalidInput {
            message: format!(
                "the model has {n} parameters but {} were given",
                params.len()
            ),
        });
    }
    let aug = WithShared {
        inner: model,
        shared,
        y,
        n,
        m,
        jac: RefCell::new((vec![0.0; m * n], vec![0.0; m])),
    };
    let mut aug_params = params.to_vec();
    aug_params.extend((0..n_shared).map(|g| Parameter::new(shift_name(g), SHIFT_OFFSET)));
    let aug_weights: Option<Vec<f64>> = weights.map(|w| {
        w.iter()
            .copied()
            .chain(core::iter::repeat_n(1.0, n_shared))
            .collect()
    });
    let strip = |r: FitReport| strip(r, n, m, y, weights);
    let truncate = |mut p: Vec<f64>| {
        p.truncate(n);
        p
    };
    fit(&aug, &aug_params, aug_weights.as_deref(), opts)
        .map(strip)
        .map_err(|e| e.map_parameters(truncate, strip))
}

/// Checks the components against `m` points.
fn check(shared: &[SharedComponent], m: usize) -> Result<(), FitError> {
    let bad = |message: String| Err(FitError::InvalidInput { message });
    let mut taken = vec![false; m];
    for (g, c) in shared.iter().enumerate() {
        if c.points.start > c.points.end || c.points.end > m {
            return bad(format!(
                "shared component {g}: points {:?} outside 0..{m}",
                c.points
            ));
        }
        if c.uncertainty.len() != c.points.len() {
            return bad(format!(
                "shared component {g}: {} uncertainties for {} points",
                c.uncertainty.len(),
                c.points.len()
            ));
        }
        if let Some(i) = c.uncertainty.iter().position(|v| !v.is_finite()) {
            return bad(format!(
                "shared component {g}: the uncertainty of point {} is {}",
                c.points.start + i,
                c.uncertainty[i]
            ));
        }
        for i in c.points.clone() {
            if core::mem::replace(&mut taken[i], true) {
                return bad(format!(
                    "shared component {g}: point {i} is in another component too"
                ));
            }
        }
    }
    Ok(())
}

/// The report of the augmented fit in the model's `n` parameters over `m` points.
fn strip(
    mut r: FitReport,
    n: usize,
    m: usize,
    y: Option<&[f64]>,
    weights: Option<&[f64]>,
) -> FitReport {
    let shifts: Vec<f64> = r.params[n..]
        .iter()
        .map(|p| p.value - SHIFT_OFFSET)
        .collect();
    let shift_stderr: Vec<Option<f64>> = r.params[n..].iter().map(|p| p.stderr).collect();
    let n_shared = shifts.len();
    r.params.truncate(n);
    // The shifts are free and last: the covariance's last rows and columns.
    let k = r.n_free - n_shared;
    let split = r.covariance.as_ref().and_then(|c| split(c, k));
    if let Some((stat, sys)) = &split {
        for (j, p) in r.params.iter_mut().filter(|p| !p.fixed).enumerate() {
            p.stderr_statistical = Some(stat[j][j].max(0.0).sqrt());
            p.stderr_systematic = Some(sys[j].max(0.0).sqrt());
        }
    }
    let block = |c: Vec<Vec<f64>>| -> Vec<Vec<f64>> {
        c.into_iter()
            .take(k)
            .map(|mut row| {
                row.truncate(k);
                row
            })
            .collect()
    };
    r.covariance = r.covariance.take().map(block);
    r.correlation = r.correlation.take().map(block);
    r.n_points = m;
    r.n_free = k;
    r.rmse = (r.sse / m as f64).sqrt();
    (r.aic, r.bic) = information_criteria(r.sse, m, k);
    r.r_squared = y.and_then(|y| r_squared_of(y, weights, m, r.sse));
    if let Some(ms) = &mut r.multistart {
        ms.param_spread.truncate(k);
        for s in &mut ms.starts {
            s.start.truncate(n);
            if let Some(p) = &mut s.params {
                p.truncate(n);
            }
        }
    }
    r.shared = Some(SharedSummary {
        shifts,
        shift_stderr,
        covariance_statistical: split.map(|(stat, _)| stat),
    });
    r
}

/// From the covariance `c` of (p, β), p the first `k`: the statistical covariance
/// `C_pp − C_pβ C_ββ⁻¹ C_βp` and the diagonal of the systematic part `C_pβ C_ββ⁻¹ C_βp`;
/// `None` if `C_ββ` is not positive definite.
fn split(c: &[Vec<f64>], k: usize) -> Option<(Vec<Vec<f64>>, Vec<f64>)> {
    let t = c.len();
    let g = t - k;
    let c_bb = DMatrix::from_fn(g, g, |a, b| c[k + a][k + b]);
    let c_pb = DMatrix::from_fn(k, g, |a, b| c[a][k + b]);
    let chol = c_bb.cholesky()?;
    // S = C_pβ C_ββ⁻¹ C_βp = (L⁻¹ C_βp)ᵀ (L⁻¹ C_βp).
    let x = chol.l().solve_lower_triangular(&c_pb.transpose())?;
    let sys = x.transpose() * &x;
    let stat = (0..k)
        .map(|a| (0..k).map(|b| c[a][b] - sys[(a, b)]).collect())
        .collect();
    Some((stat, (0..k).map(|a| sys[(a, a)]).collect()))
}
