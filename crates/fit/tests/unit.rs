//! Behavioural tests of the solver: bounds, fixed parameters, weights,
//! typed failures, finite differences, multi-start, report and JSON.

mod common;

use approx::assert_relative_eq;
use common::nist;
use specula_fit::{
    Curve, CurveWithGradient, FitError, FitOptions, FitReport, JacobianMode, Model, MultiStart,
    Parameter, Termination, Transform, fit, numerical_jacobian,
};

fn exp_data() -> (Vec<f64>, Vec<f64>) {
    let x: Vec<f64> = (0..40).map(|i| f64::from(i) * 0.1).collect();
    // Deterministic "noise".
    let y = x
        .iter()
        .enumerate()
        .map(|(i, &x)| 3.0 * (-0.5 * x).exp() + 0.01 * ((i * 7 % 11) as f64 - 5.0) / 5.0)
        .collect();
    (x, y)
}

fn exp_model<'a>(
    x: &'a [f64],
    y: &'a [f64],
) -> CurveWithGradient<'a, impl Fn(f64, &[f64], &mut [f64]) -> f64> {
    CurveWithGradient::new(x, y, 2, |x, p, g| {
        let e = (-p[1] * x).exp();
        g[0] = e;
        g[1] = -p[0] * x * e;
        p[0] * e
    })
    .unwrap()
}

#[test]
fn transform_round_trip_and_derivative() {
    let transforms = [
        Transform::Both { lo: -2.0, hi: 5.0 },
        Transform::Lower { lo: 1.5 },
        Transform::Upper { hi: -3.0 },
        Transform::Identity,
    ];
    for t in transforms {
        for &q in &[-2.5, -1.0, -0.3, 0.2, 0.7, 1.3, 4.0] {
            let p = t.to_external(q);
            assert!(p >= t.lower() && p <= t.upper(), "{t:?} q={q} p={p}");
            // Round trip p -> q -> p (q itself is only defined modulo the
            // branch of asin / the sign of q).
            let p2 = t.to_external(t.to_internal(p));
            assert_relative_eq!(p, p2, epsilon = 1e-12, max_relative = 1e-12);
            // Derivative against a central difference.
            let h = 1e-6;
            let fd = (t.to_external(q + h) - t.to_external(q - h)) / (2.0 * h);
            assert_relative_eq!(t.dp_dq(q), fd, epsilon = 1e-8, max_relative = 1e-7);
        }
        // Internal value of interior points maps back exactly.
        if let Transform::Both { lo, hi } = t {
            for &p in &[lo, lo + 0.1, 0.0, hi - 1e-3, hi] {
                assert_relative_eq!(t.to_external(t.to_internal(p)), p, epsilon = 1e-12);
            }
        }
    }
    assert_eq!(
        Transform::from_bounds(None, Some(f64::INFINITY)),
        Transform::Identity
    );
    assert_eq!(
        Transform::from_bounds(Some(0.0), None),
        Transform::Lower { lo: 0.0 }
    );
}

#[test]
fn optimum_at_a_bound() {
    let (x, y) = exp_data();
    let model = exp_model(&x, &y);
    // The unconstrained optimum has k ≈ 0.5; cap it at 0.3.
    let params = [
        Parameter::new("a", 1.0).with_min(0.0),
        Parameter::new("k", 0.1).with_bounds(0.0, 0.3),
    ];
    let r = fit(&model, &params, None, &FitOptions::default()).unwrap();
    let k = r.param("k").unwrap();
    assert!((k.value - 0.3).abs() < 1e-6, "k = {}", k.value);
    assert!(k.at_bound);
    assert!(k.stderr.unwrap().is_finite() && k.stderr.unwrap() > 0.0);
    // With k pinned at 0.3, a must be the 1-D least-squares amplitude.
    let (num, den) = x.iter().zip(&y).fold((0.0, 0.0), |(n, d), (&x, &y)| {
        let e = (-0.3 * x).exp();
        (n + e * y, d + e * e)
    });
    assert_relative_eq!(r.value("a").unwrap(), num / den, max_relative = 1e-5);
    assert!(format!("{r}").contains("at boundary"));
}

#[test]
fn bounds_do_not_change_an_interior_optimum_or_its_errors() {
    let (x, y) = exp_data();
    let model = exp_model(&x, &y);
    let free = [Parameter::new("a", 1.0), Parameter::new("k", 0.1)];
    let r0 = fit(&model, &free, None, &FitOptions::default()).unwrap();
    let k0 = r0.value("k").unwrap();
    // Two-sided on a, one-sided on k, with the optimum close to the bound:
    // standard errors must be those of the unconstrained fit (they are
    // computed in external parameters, not through dp/dq).
    for params in [
        [
            Parameter::new("a", 1.0).with_bounds(0.0, 10.0),
            Parameter::new("k", 0.6).with_min(k0 - 1e-3),
        ],
        [
            Parameter::new("a", 1.0).with_max(3.2),
            Parameter::new("k", 0.1).with_max(k0 + 1e-3),
        ],
    ] {
        let r = fit(&model, &params, None, &FitOptions::default()).unwrap();
        for name in ["a", "k"] {
            assert_relative_eq!(
                r.value(name).unwrap(),
                r0.value(name).unwrap(),
                max_relative = 1e-9
            );
            assert_relative_eq!(
                r.stderr(name).unwrap(),
                r0.stderr(name).unwrap(),
                max_relative = 1e-6
            );
        }
    }
}

#[test]
fn fixed_parameter_stays_fixed() {
    let (x, y) = exp_data();
    let model = exp_model(&x, &y);
    let params = [Parameter::new("a", 2.5).fixed(), Parameter::new("k", 0.1)];
    let r = fit(&model, &params, None, &FitOptions::default()).unwrap();
    let a = r.param("a").unwrap();
    assert_eq!(a.value, 2.5);
    assert!(a.fixed && a.stderr.is_none());
    assert_eq!(r.n_free, 1);
    assert_eq!(r.covariance.as_ref().unwrap().len(), 1);
    // Same as fitting the one-parameter model directly.
    let one = CurveWithGradient::new(&x, &y, 1, |x, p, g| {
        let e = (-p[0] * x).exp();
        g[0] = -2.5 * x * e;
        2.5 * e
    })
    .unwrap();
    let r1 = fit(
        &one,
        &[Parameter::new("k", 0.1)],
        None,
        &FitOptions::default(),
    )
    .unwrap();
    assert_relative_eq!(
        r.value("k").unwrap(),
        r1.value("k").unwrap(),
        max_relative = 1e-10
    );
    assert_relative_eq!(
        r.stderr("k").unwrap(),
        r1.stderr("k").unwrap(),
        max_relative = 1e-8
    );
    assert!(format!("{r}").contains("a:"));
    assert!(format!("{r}").contains("(fixed)"));
}

#[test]
fn weighted_linear_fit_matches_closed_form() {
    let x: Vec<f64> = (0..25).map(|i| f64::from(i) * 0.4).collect();
    let y: Vec<f64> = x
        .iter()
        .enumerate()
        .map(|(i, &x)| 1.5 + 0.8 * x + 0.3 * ((i * 5 % 7) as f64 - 3.0))
        .collect();
    let sigma: Vec<f64> = (0..25).map(|i| 0.1 + 0.05 * f64::from(i % 5)).collect();
    let w: Vec<f64> = sigma.iter().map(|s| 1.0 / s).collect();
    let model = Curve::new(&x, &y, 2, |x, p| p[0] + p[1] * x).unwrap();
    let params = [Parameter::new("a", 0.0), Parameter::new("b", 0.0)];
    let opts = FitOptions {
        scale_covar: false,
        ..Default::default()
    };
    let r = fit(&model, &params, Some(&w), &opts).unwrap();

    // Closed-form weighted least squares: normal equations with W = 1/σ².
    let (mut s, mut sx, mut sxx, mut sy, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..x.len() {
        let wi = 1.0 / (sigma[i] * sigma[i]);
        s += wi;
        sx += wi * x[i];
        sxx += wi * x[i] * x[i];
        sy += wi * y[i];
        sxy += wi * x[i] * y[i];
    }
    let det = s * sxx - sx * sx;
    let a = (sxx * sy - sx * sxy) / det;
    let b = (s * sxy - sx * sy) / det;
    assert_relative_eq!(r.value("a").unwrap(), a, max_relative = 1e-9);
    assert_relative_eq!(r.value("b").unwrap(), b, max_relative = 1e-9);
    // Unscaled covariance = (XᵀWX)⁻¹.
    let cov = r.covariance.as_ref().unwrap();
    assert_relative_eq!(cov[0][0], sxx / det, max_relative = 1e-8);
    assert_relative_eq!(cov[1][1], s / det, max_relative = 1e-8);
    assert_relative_eq!(cov[0][1], -sx / det, max_relative = 1e-8);
    let chi2: f64 = (0..x.len())
        .map(|i| ((y[i] - a - b * x[i]) / sigma[i]).powi(2))
        .sum();
    assert_relative_eq!(r.sse, chi2, max_relative = 1e-10);
    assert!(r.weighted && !r.scale_covar);

    // Scaled covariance differs by exactly χ²/(N − k).
    let rs = fit(&model, &params, Some(&w), &FitOptions::default()).unwrap();
    let s2 = chi2 / (x.len() - 2) as f64;
    assert_relative_eq!(
        rs.covariance.unwrap()[1][1],
        s2 * s / det,
        max_relative = 1e-8
    );

    // And the weights matter: the unweighted answer is different.
    let ru = fit(&model, &params, None, &FitOptions::default()).unwrap();
    assert!((ru.value("b").unwrap() - b).abs() > 1e-4);
}

struct Nasty {
    x: Vec<f64>,
    y: Vec<f64>,
    nan_above: f64,
}

impl Model for Nasty {
    fn n_params(&self) -> usize {
        1
    }
    fn n_points(&self) -> usize {
        self.x.len()
    }
    fn residuals(&self, p: &[f64], out: &mut [f64]) {
        for ((o, &x), &y) in out.iter_mut().zip(&self.x).zip(&self.y) {
            *o = if p[0] > self.nan_above {
                f64::NAN
            } else {
                p[0] * x - y
            };
        }
    }
    fn jacobian(&self, _p: &[f64], out: &mut [f64]) -> bool {
        out.copy_from_slice(&self.x);
        true
    }
}

#[test]
fn nan_residuals_are_typed_errors() {
    let x: Vec<f64> = (1..10).map(f64::from).collect();
    let y: Vec<f64> = x.iter().map(|x| 2.0 * x).collect();
    // NaN at the start point.
    let m = Nasty {
        x: x.clone(),
        y: y.clone(),
        nan_above: 0.0,
    };
    let e = fit(
        &m,
        &[Parameter::new("s", 1.0)],
        None,
        &FitOptions::default(),
    )
    .unwrap_err();
    assert!(
        matches!(e, FitError::NonFiniteResidual { at_eval: 1, point: 0, ref params } if params == &[1.0]),
        "{e:?}"
    );
    // The optimum (s = 2) lies in the NaN region: the iteration presses
    // against it and must not report a fit, whatever the policy.
    let m = Nasty {
        x,
        y,
        nan_above: 1.5,
    };
    for reject in [true, false] {
        let opts = FitOptions {
            reject_nonfinite_steps: reject,
            ..Default::default()
        };
        let e = fit(&m, &[Parameter::new("s", 1.0)], None, &opts).unwrap_err();
        match &e {
            FitError::NonFiniteResidual {
                at_eval, params, ..
            } => {
                assert!(*at_eval > 1 && params[0] > 1.5, "{e:?}");
            }
            other => panic!("expected NonFiniteResidual, got {other:?}"),
        }
        assert!(e.to_string().contains("not finite"));
    }
}

#[test]
fn iteration_limit_is_a_typed_error() {
    let p = nist::problem("MGH17");
    let model = nist::NistModel::new(&p, true);
    let opts = FitOptions {
        max_evals: Some(12),
        ..Default::default()
    };
    let e = fit(&model, &nist::params_from(&p, 0), None, &opts).unwrap_err();
    let FitError::IterationLimit { report_so_far } = &e else {
        panic!("expected IterationLimit, got {e:?}");
    };
    assert_eq!(report_so_far.termination, Termination::IterationLimit);
    assert!(!report_so_far.termination.is_converged());
    assert!(report_so_far.n_evals >= 12 && report_so_far.n_evals <= 12 + 6);
    assert!(report_so_far.sse.is_finite());
    assert!(e.to_string().contains("no convergence"));
}

/// MGH17 that asks to stop at its `stop_after`-th accepted point, recording each one.
struct Stopping {
    inner: nist::NistModel,
    stop_after: usize,
    seen: std::cell::RefCell<Vec<(Vec<f64>, f64)>>,
}

impl Model for Stopping {
    fn n_params(&self) -> usize {
        self.inner.n_params()
    }
    fn n_points(&self) -> usize {
        self.inner.n_points()
    }
    fn residuals(&self, p: &[f64], out: &mut [f64]) {
        self.inner.residuals(p, out);
    }
    fn jacobian(&self, p: &[f64], out: &mut [f64]) -> bool {
        self.inner.jacobian(p, out)
    }
    fn stop_at(&self, p: &[f64], sse: f64) -> bool {
        let mut seen = self.seen.borrow_mut();
        seen.push((p.to_vec(), sse));
        seen.len() >= self.stop_after
    }
}

#[test]
fn a_model_can_stop_the_fit_at_an_accepted_point() {
    let p = nist::problem("MGH17");
    let start = nist::params_from(&p, 0);
    let full = fit(
        &nist::NistModel::new(&p, true),
        &start,
        None,
        &FitOptions::default(),
    )
    .unwrap();
    assert!(full.termination.is_converged() && full.n_iterations > 5);
    let model = Stopping {
        inner: nist::NistModel::new(&p, true),
        stop_after: 4,
        seen: Default::default(),
    };
    let r = fit(&model, &start, None, &FitOptions::default()).unwrap();
    assert_eq!(r.termination, Termination::Stopped);
    assert!(!r.termination.is_converged());
    let seen = model.seen.borrow();
    // Asked at the start and after each of 3 accepted steps, then stopped at the 4th
    // point, where the report is: its values, and the Jacobians of the 3 iterations run.
    assert_eq!(seen.len(), 4);
    assert_eq!(seen[0].0, start.iter().map(|q| q.value).collect::<Vec<_>>());
    let (last, last_sse) = seen.last().unwrap();
    assert_eq!(&r.values(), last);
    assert_eq!(r.n_iterations, 3);
    // The sum of squares it is told is that of the point (recomputed here); each accepted
    // point lowers it, and the stopped one is above the optimum.
    let sse = |q: &[f64]| {
        let mut out = vec![0.0; model.n_points()];
        model.residuals(q, &mut out);
        out.iter().map(|v| v * v).sum::<f64>()
    };
    for (q, s) in seen.iter() {
        assert_relative_eq!(*s, sse(q), max_relative = 1e-12);
    }
    for w in seen.windows(2) {
        assert!(w[1].1 < w[0].1);
    }
    assert_relative_eq!(r.sse, *last_sse, max_relative = 1e-12);
    assert!(r.sse > full.sse * 1.01, "{} vs {}", r.sse, full.sse);
}

#[test]
fn rank_deficient_model_reports_singular_jacobian() {
    // a and b only appear as the product a·b.
    let x: Vec<f64> = (0..20).map(f64::from).collect();
    let y: Vec<f64> = x.iter().map(|x| 6.0 * x + 1.0).collect();
    let model = CurveWithGradient::new(&x, &y, 3, |x, p, g| {
        g[0] = p[1] * x;
        g[1] = p[0] * x;
        g[2] = 1.0;
        p[0] * p[1] * x + p[2]
    })
    .unwrap();
    let params = [
        Parameter::new("a", 1.0),
        Parameter::new("b", 1.0),
        Parameter::new("c", 0.0),
    ];
    let e = fit(&model, &params, None, &FitOptions::default()).unwrap_err();
    match &e {
        FitError::SingularJacobian {
            rank,
            n_free,
            involved,
            params,
            sse,
            report_so_far,
        } => {
            assert_eq!((*rank, *n_free), (2, 3));
            // The point reached is reported, without a covariance.
            assert_eq!(report_so_far.sse, *sse);
            assert!(report_so_far.covariance.is_none());
            assert!(report_so_far.params.iter().all(|p| p.stderr.is_none()));
            assert_eq!(involved, &["a".to_string(), "b".to_string()]);
            assert_relative_eq!(params[0] * params[1], 6.0, max_relative = 1e-9);
            assert!(*sse < 1e-20);
        }
        other => panic!("expected SingularJacobian, got {other:?}"),
    }
    assert!(e.to_string().contains("a, b"));
    // Fixing one of them makes the problem well posed.
    let params = [
        Parameter::new("a", 2.0).fixed(),
        Parameter::new("b", 1.0),
        Parameter::new("c", 0.0),
    ];
    let r = fit(&model, &params, None, &FitOptions::default()).unwrap();
    assert_relative_eq!(r.value("b").unwrap(), 3.0, max_relative = 1e-10);
}

/// BoxBOD's model `b1·(1 − exp(−b2·x))` at b2 ≈ 111 (where BoxBOD's start 1
/// takes the fit in one step): `exp(−b2·x)` is below the rounding of 1 for
/// every x, so the standard difference step leaves the residuals unchanged
/// and the b2 column is exactly zero. It is retried with larger steps.
#[test]
fn finite_difference_retries_a_zero_column_with_larger_steps() {
    // The data of NIST StRD BoxBOD (Box, Hunter & Hunter 1978).
    let x = [1.0, 2.0, 3.0, 5.0, 7.0, 10.0];
    let y = [109.0, 149.0, 149.0, 191.0, 213.0, 224.0];
    let model = Curve::new(&x, &y, 2, |x, b| b[0] * (1.0 - (-b[1] * x).exp())).unwrap();
    let at = [172.5, 110.949];
    for central in [false, true] {
        let jac = numerical_jacobian(&model, &at, central).unwrap();
        let (c1, c2): (Vec<f64>, Vec<f64>) = jac.chunks_exact(2).map(|r| (r[0], r[1])).unzip();
        // b1's column is the standard difference: 1 − exp(−b2·x) = 1.
        for v in &c1 {
            assert_relative_eq!(*v, 1.0, max_relative = 1e-7);
        }
        // b2's: finite, non-negative (the slope b1·x·exp(−b2·x) is), and
        // non-zero at the first point (x = 1), so not collinear with b1's.
        assert!(c2.iter().all(|v| v.is_finite() && *v >= 0.0), "{c2:?}");
        assert!(c2[0] > 0.0, "central={central}: {c2:?}");
        assert!(c2[0] > c2[5], "central={central}: {c2:?}");
    }
    // Where no column is zero the retry does nothing: the Jacobian is the
    // standard forward difference, bit for bit.
    let at = [2.1380940889e2, 5.4723748542e-1];
    let jac = numerical_jacobian(&model, &at, false).unwrap();
    let mut r0 = vec![0.0; x.len()];
    let mut r1 = vec![0.0; x.len()];
    model.residuals(&at, &mut r0);
    for j in 0..2 {
        let mut q = at;
        let h0 = f64::EPSILON.sqrt() * at[j].abs();
        q[j] += h0;
        model.residuals(&q, &mut r1);
        let h = q[j] - at[j];
        for i in 0..x.len() {
            assert_eq!(jac[i * 2 + j].to_bits(), ((r1[i] - r0[i]) / h).to_bits());
        }
    }
}

/// A displaced residual that is not finite is retried the same way: just
/// below the edge of a NaN region the forward step crosses it, and a larger
/// step downward gives the slope.
#[test]
fn finite_difference_retries_a_non_finite_column() {
    let x: Vec<f64> = (1..10).map(f64::from).collect();
    let y: Vec<f64> = x.iter().map(|x| 2.0 * x).collect();
    let m = Nasty {
        x: x.clone(),
        y,
        nan_above: 1.5,
    };
    let jac = numerical_jacobian(&m, &[1.5 - 1e-12], false).unwrap();
    for (j, x) in jac.iter().zip(&x) {
        assert_relative_eq!(*j, *x, max_relative = 1e-9);
    }
}

/// The zero-column retry does not hide a rank deficiency: with finite
/// differences, a product a·b is still singular (no column is zero), and a
/// parameter the model ignores has a zero column at every step tried.
#[test]
fn finite_differences_keep_the_singular_verdict() {
    let x: Vec<f64> = (0..20).map(f64::from).collect();
    let y: Vec<f64> = x.iter().map(|x| 6.0 * x + 1.0).collect();
    let product = Curve::new(&x, &y, 3, |x, p| p[0] * p[1] * x + p[2]).unwrap();
    let ignored = Curve::new(&x, &y, 2, |x, p| p[0] * x + 1.0).unwrap();
    for mode in [JacobianMode::Forward, JacobianMode::Central] {
        let opts = FitOptions {
            jacobian: mode,
            ..Default::default()
        };
        let params = [
            Parameter::new("a", 1.0),
            Parameter::new("b", 1.0),
            Parameter::new("c", 0.0),
        ];
        match fit(&product, &params, None, &opts).unwrap_err() {
            FitError::SingularJacobian {
                rank,
                n_free,
                involved,
                ..
            } => {
                assert_eq!((rank, n_free), (2, 3), "{mode:?}");
                assert_eq!(involved, ["a", "b"], "{mode:?}");
            }
            other => panic!("{mode:?}: expected SingularJacobian, got {other:?}"),
        }
        let params = [Parameter::new("s", 1.0), Parameter::new("unused", 1.0)];
        match fit(&ignored, &params, None, &opts).unwrap_err() {
            FitError::SingularJacobian {
                rank,
                n_free,
                involved,
                report_so_far,
                ..
            } => {
                assert_eq!((rank, n_free), (1, 2), "{mode:?}");
                assert_eq!(involved, ["unused"], "{mode:?}");
                assert_relative_eq!(report_so_far.params[0].value, 6.0, max_relative = 1e-7);
                // The retries are counted with the finite-difference
                // evaluations: each Jacobian (one per iteration, one at the
                // solution) takes the standard differences (1 evaluation per
                // parameter forward, 2 central), then, for the ignored
                // parameter, 8 larger steps on both sides (forward) or 6
                // central ones (2 evaluations each).
                let per_jacobian = match mode {
                    JacobianMode::Forward => 2 + 8 * 2,
                    _ => 4 + 6 * 2,
                };
                let n_jac = report_so_far.n_iterations + 1;
                assert_eq!(report_so_far.n_fd_evals, n_jac * per_jacobian, "{mode:?}");
            }
            other => panic!("{mode:?}: expected SingularJacobian, got {other:?}"),
        }
    }
}

#[test]
fn finite_difference_jacobian_matches_analytic() {
    for name in ["Gauss1", "Eckerle4", "Hahn1", "ENSO"] {
        let p = nist::problem(name);
        let model = nist::NistModel::new(&p, true);
        for b in [&p.starts[0], &p.certified] {
            let (m, n) = (model.n_points(), model.n_params());
            let mut exact = vec![0.0; m * n];
            assert!(model.jacobian(b, &mut exact));
            let scale: Vec<f64> = (0..n)
                .map(|j| (0..m).map(|i| exact[i * n + j].abs()).fold(0.0, f64::max))
                .collect();
            for (central, tol) in [(true, 1e-6), (false, 1e-5)] {
                let fd = numerical_jacobian(&model, b, central).unwrap();
                for i in 0..m {
                    for j in 0..n {
                        let err = (fd[i * n + j] - exact[i * n + j]).abs() / scale[j];
                        assert!(err < tol, "{name} ({i},{j}) central={central}: {err:e}");
                    }
                }
            }
        }
    }
    // And through the fit: Misra1a with central differences vs analytic.
    let p = nist::problem("Misra1a");
    let a = nist::certify(&p, 0, &FitOptions::default()).unwrap();
    let c = nist::certify(
        &p,
        0,
        &FitOptions {
            jacobian: JacobianMode::Central,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(a.report.jacobian, "analytic");
    assert_eq!(c.report.jacobian, "central differences");
    for (x, y) in a.report.params.iter().zip(&c.report.params) {
        assert_relative_eq!(x.value, y.value, max_relative = 1e-8);
        assert_relative_eq!(x.stderr.unwrap(), y.stderr.unwrap(), max_relative = 1e-6);
    }
}

#[test]
fn analytic_mode_requires_a_jacobian() {
    let (x, y) = exp_data();
    let model = Curve::new(&x, &y, 2, |x, p| p[0] * (-p[1] * x).exp()).unwrap();
    let params = [Parameter::new("a", 1.0), Parameter::new("k", 0.1)];
    let auto = fit(&model, &params, None, &FitOptions::default()).unwrap();
    assert_eq!(auto.jacobian, "central differences");
    let opts = FitOptions {
        jacobian: JacobianMode::Analytic,
        ..Default::default()
    };
    assert!(matches!(
        fit(&model, &params, None, &opts),
        Err(FitError::InvalidInput { .. })
    ));
}

#[test]
fn invalid_inputs_are_rejected_without_panicking() {
    let (x, y) = exp_data();
    let model = exp_model(&x, &y);
    let ok = [Parameter::new("a", 1.0), Parameter::new("k", 0.1)];
    let cases: Vec<(Vec<Parameter>, Option<Vec<f64>>, FitOptions)> = vec![
        (vec![Parameter::new("a", 1.0)], None, FitOptions::default()),
        (
            vec![
                Parameter::new("a", 1.0).with_bounds(2.0, 3.0),
                Parameter::new("k", 0.1),
            ],
            None,
            FitOptions::default(),
        ),
        (
            vec![Parameter::new("a", f64::NAN), Parameter::new("k", 0.1)],
            None,
            FitOptions::default(),
        ),
        (
            vec![
                Parameter::new("a", 1.0).with_bounds(1.0, 1.0),
                Parameter::new("k", 0.1),
            ],
            None,
            FitOptions::default(),
        ),
        (ok.to_vec(), Some(vec![1.0; 3]), FitOptions::default()),
        (
            ok.to_vec(),
            Some(vec![-1.0; x.len()]),
            FitOptions::default(),
        ),
        (
            ok.to_vec(),
            None,
            FitOptions {
                ftol: -1.0,
                ..Default::default()
            },
        ),
        (
            ok.to_vec(),
            None,
            FitOptions {
                xtol: f64::NAN,
                ..Default::default()
            },
        ),
        (
            ok.to_vec(),
            None,
            FitOptions {
                multistart: Some(MultiStart::new(0, 1)),
                ..Default::default()
            },
        ),
        (
            vec![
                Parameter::new("a", 1.0).fixed(),
                Parameter::new("k", 0.1).fixed(),
            ],
            None,
            FitOptions::default(),
        ),
    ];
    for (params, w, opts) in cases {
        let r = fit(&model, &params, w.as_deref(), &opts);
        assert!(matches!(r, Err(FitError::InvalidInput { .. })), "{r:?}");
    }
    // Too few points.
    let model = exp_model(&x[..2], &y[..2]);
    assert!(matches!(
        fit(&model, &ok, None, &FitOptions::default()),
        Err(FitError::InvalidInput { .. })
    ));
    assert!(Curve::new(&x, &y[..3], 1, |x, p| p[0] * x).is_err());
}

/// A sinusoid whose frequency has many local minima: from a poor start a
/// single fit lands in a local minimum, the multi-start finds the global one.
#[test]
fn multistart_escapes_a_local_minimum_deterministically() {
    let x: Vec<f64> = (0..80).map(|i| f64::from(i) * 0.1).collect();
    let y: Vec<f64> = x
        .iter()
        .enumerate()
        .map(|(i, &x)| 2.0 * (3.0 * x).sin() + 0.01 * ((i * 7 % 11) as f64 - 5.0) / 5.0)
        .collect();
    let model = CurveWithGradient::new(&x, &y, 2, |x, p, g| {
        let (s, c) = (p[1] * x).sin_cos();
        g[0] = s;
        g[1] = p[0] * x * c;
        p[0] * s
    })
    .unwrap();
    let params = [
        Parameter::new("amp", 1.0).with_bounds(0.0, 5.0),
        Parameter::new("omega", 0.7).with_bounds(0.1, 6.0),
    ];
    let single = fit(&model, &params, None, &FitOptions::default()).unwrap();
    assert!(
        single.sse > 1.0,
        "single start should be trapped: {}",
        single.sse
    );
    let opts = FitOptions {
        multistart: Some(MultiStart::new(24, 7)),
        ..Default::default()
    };
    let r = fit(&model, &params, None, &opts).unwrap();
    assert!(r.sse < 0.01, "sse {}", r.sse);
    assert_relative_eq!(r.value("omega").unwrap(), 3.0, max_relative = 1e-3);
    let ms = r.multistart.as_ref().unwrap();
    assert_eq!(ms.n_starts, 24);
    assert!(ms.n_at_best >= 1 && ms.n_at_best <= ms.n_converged);
    assert_ne!(ms.best_start, 0);
    assert!(ms.sse_max >= single.sse * 0.999);
    assert!(ms.param_spread.iter().all(|&s| s < 1e-6));
    assert_eq!(ms.starts.len(), 24);
    assert_eq!(ms.starts[0].start, vec![1.0, 0.7]);
    // All LHS starts lie within the bounds.
    for s in &ms.starts {
        assert!((0.0..=5.0).contains(&s.start[0]) && (0.1..=6.0).contains(&s.start[1]));
    }
    // The best start's initial values are reported as `init`.
    assert_eq!(
        r.param("omega").unwrap().init,
        ms.starts[ms.best_start].start[1]
    );
    // Deterministic.
    let again = fit(&model, &params, None, &opts).unwrap();
    assert_eq!(r, again);
    assert!(format!("{r}").contains("multi-start"));
}

#[test]
fn multistart_on_unbounded_parameters_uses_the_documented_range() {
    let p = nist::problem("MGH17");
    let model = nist::NistModel::new(&p, true);
    let opts = FitOptions {
        multistart: Some(MultiStart::new(8, 3)),
        ..Default::default()
    };
    let params = nist::params_from(&p, 1);
    let r = fit(&model, &params, None, &opts).unwrap();
    let ms = r.multistart.as_ref().unwrap();
    for s in &ms.starts[1..] {
        for (v, par) in s.start.iter().zip(&params) {
            let half = par.value.abs().max(1.0);
            assert!((par.value - half..=par.value + half).contains(v));
        }
    }
    assert!(nist::lre(r.sse, p.certified_sse) >= 6.0);
}

fn misra1a_report() -> FitReport {
    let p = nist::problem("Misra1a");
    nist::certify(&p, 0, &FitOptions::default()).unwrap().report
}

#[test]
fn report_display_has_lmfit_sections() {
    let r = misra1a_report();
    let text = r.to_string();
    for needle in [
        "[[Fit Statistics]]",
        "# function evals   =",
        "# data points      = 14",
        "# variables        = 2",
        "chi-square         = 0.1245514",
        "reduced chi-square =",
        "Akaike info crit   =",
        "Bayesian info crit =",
        "R-squared          =",
        "[[Variables]]",
        "b1:  238.9421 +/- 2.707008 (1.13%) (init = 500)",
        "b2:  0.0005501564 +/- 7.266869e-06 (1.32%) (init = 0.0001)",
        "[[Correlations]] (unreported correlations are < 0.100)",
        "C(b1, b2) = -0.99",
    ] {
        assert!(text.contains(needle), "missing {needle:?} in\n{text}");
    }
    // A high threshold suppresses the correlation section.
    assert!(
        !r.display_with(0.9999)
            .to_string()
            .contains("[[Correlations]]")
    );
    // AIC/BIC by their definitions.
    let n = 14.0f64;
    assert_relative_eq!(r.aic, n * (r.sse / n).ln() + 4.0, max_relative = 1e-12);
    assert_relative_eq!(
        r.bic,
        n * (r.sse / n).ln() + 2.0 * n.ln(),
        max_relative = 1e-12
    );
    assert_relative_eq!(r.rmse, (r.sse / n).sqrt(), max_relative = 1e-12);
    assert_relative_eq!(r.reduced_chi_square, r.sse / 12.0, max_relative = 1e-12);
    let corr = r.correlation.as_ref().unwrap();
    assert_eq!(corr[0][0], 1.0);
    assert!(corr[0][1] < -0.99 && corr[0][1] == corr[1][0]);
    println!("{r}");
}

#[test]
fn non_finite_report_values_round_trip_through_json_null() {
    let mut r = misra1a_report();
    r.reduced_chi_square = f64::INFINITY;
    r.covariance.as_mut().unwrap()[0][1] = f64::NAN;
    r.correlation.as_mut().unwrap()[1][0] = f64::NAN;
    let json = serde_json::to_string(&r).unwrap();
    assert!(
        json.contains("\"reduced_chi_square\":null"),
        "JSON has no infinity"
    );
    let back: FitReport = serde_json::from_str(&json).unwrap();
    // null reads back as NaN (JSON cannot tell NaN from ±∞).
    assert!(back.reduced_chi_square.is_nan());
    assert!(back.covariance.as_ref().unwrap()[0][1].is_nan());
    assert!(back.correlation.as_ref().unwrap()[1][0].is_nan());
    assert_eq!(
        back.covariance.as_ref().unwrap()[0][0],
        r.covariance.as_ref().unwrap()[0][0]
    );
    assert_eq!(back.sse, r.sse);
}

#[test]
fn report_json_round_trip() {
    let mut r = misra1a_report();
    let json = serde_json::to_string_pretty(&r).unwrap();
    assert!(json.contains("\"sse\""));
    let back: FitReport = serde_json::from_str(&json).unwrap();
    assert_eq!(r, back);
    // Also with a multi-start summary and bounds.
    let p = nist::problem("Misra1a");
    let model = nist::NistModel::new(&p, true);
    let params = [
        Parameter::new("b1", 500.0).with_min(0.0),
        Parameter::new("b2", 1e-4).with_bounds(0.0, 1.0),
    ];
    let opts = FitOptions {
        multistart: Some(MultiStart::new(4, 11)),
        ..Default::default()
    };
    r = fit(&model, &params, None, &opts).unwrap();
    let back: FitReport = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
    assert_eq!(r, back);
    let e = FitError::NonFiniteJacobian { params: vec![1.0] };
    let back: FitError = serde_json::from_str(&serde_json::to_string(&e).unwrap()).unwrap();
    assert_eq!(e, back);
}

#[test]
fn format_g_matches_c() {
    use specula_fit::format_g;
    assert_eq!(format_g(238.94212918, 7), "238.9421");
    assert_eq!(format_g(5.5015643181e-4, 7), "0.0005501564");
    assert_eq!(format_g(7.2668688436e-06, 7), "7.266869e-06");
    assert_eq!(format_g(500.0, 7), "500");
    assert_eq!(format_g(1e-4, 7), "0.0001");
    assert_eq!(format_g(1.5e12, 7), "1.5e+12");
    assert_eq!(format_g(0.0, 7), "0");
    assert_eq!(format_g(-2.5, 7), "-2.5");
}

/// A model that offers its residuals and Jacobian in one call, counting the calls of each
/// kind; `together = false` declines that call.
struct Counted<'a> {
    x: &'a [f64],
    y: &'a [f64],
    together: bool,
    calls: [std::cell::Cell<usize>; 3],
}

impl Counted<'_> {
    fn value_and_gradient(&self, x: f64, p: &[f64], g: &mut [f64]) -> f64 {
        let e = (-p[1] * x).exp();
        g[0] = e;
        g[1] = -p[0] * x * e;
        p[0] * e
    }
    fn count(&self, kind: usize) {
        self.calls[kind].set(self.calls[kind].get() + 1);
    }
}

impl Model for Counted<'_> {
    fn n_params(&self) -> usize {
        2
    }
    fn n_points(&self) -> usize {
        self.x.len()
    }
    fn residuals(&self, p: &[f64], out: &mut [f64]) {
        self.count(0);
        let mut g = [0.0; 2];
        for ((o, &x), &y) in out.iter_mut().zip(self.x).zip(self.y) {
            *o = self.value_and_gradient(x, p, &mut g) - y;
        }
    }
    fn jacobian(&self, p: &[f64], out: &mut [f64]) -> bool {
        self.count(1);
        for (row, &x) in out.chunks_exact_mut(2).zip(self.x) {
            self.value_and_gradient(x, p, row);
        }
        true
    }
    fn residuals_and_jacobian(&self, p: &[f64], out: &mut [f64], jac: &mut [f64]) -> bool {
        if !self.together {
            return false;
        }
        self.count(2);
        for (((o, row), &x), &y) in out
            .iter_mut()
            .zip(jac.chunks_exact_mut(2))
            .zip(self.x)
            .zip(self.y)
        {
            *o = self.value_and_gradient(x, p, row) - y;
        }
        true
    }
}

/// With `residuals_and_jacobian` the solver calls nothing else for the iteration (every
/// Jacobian it needs is at a point it has just evaluated) and at most one `jacobian` for the
/// covariance (when the last trial step was rejected), and the fit is the separate calls'
/// fit bit for bit.
#[test]
fn residuals_with_jacobian_are_reused_and_change_nothing() {
    let (x, y) = exp_data();
    let params = [
        Parameter::new("a", 1.0),
        Parameter::new("k", 0.1).with_min(0.0),
    ];
    let sigma: Vec<f64> = (0..x.len()).map(|i| 0.01 + 0.001 * i as f64).collect();
    let run = |together: bool| {
        let model = Counted {
            x: &x,
            y: &y,
            together,
            calls: Default::default(),
        };
        let report = fit(&model, &params, Some(&sigma), &FitOptions::default()).unwrap();
        (report, model.calls.map(|c| c.get()))
    };
    let (separate, calls_separate) = run(false);
    let (together, calls_together) = run(true);
    assert_eq!(calls_separate[2], 0);
    assert_eq!(calls_together[0], 0);
    assert!(calls_together[1] <= 1, "{calls_together:?}");
    assert_eq!(calls_together[2], together.n_evals);
    assert_eq!(calls_separate[0], separate.n_evals);
    assert_eq!(calls_separate[1], separate.n_iterations + 1);
    assert_eq!(separate.sse, together.sse);
    assert_eq!(separate.n_evals, together.n_evals);
    for (a, b) in separate.params.iter().zip(&together.params) {
        assert_eq!((a.value, a.stderr), (b.value, b.stderr));
    }
}

/// A parameter far out on a plateau — its Jacobian column subnormal, as ρd's through the
/// analysis crate's logistic transform at u ≈ −733 in a demo fit — is a rank-deficient
/// direction, not a numerical breakdown (MINPACK's Gauss–Newton step divides by the
/// subnormal diagonal of R and overflows).
#[test]
fn a_parameter_on_a_plateau_does_not_break_the_iteration() {
    let x: Vec<f64> = (0..10).map(f64::from).collect();
    // y = 2x + 1 + a small curvature the line cannot follow (a nonzero residual).
    let y: Vec<f64> = x
        .iter()
        .map(|&x| 2.0 * x + 1.0 + 0.3 * (x * 0.7).sin())
        .collect();
    let model = CurveWithGradient::new(&x, &y, 3, |x, p, g| {
        let e = p[2].exp(); // e^u: subnormal near u = −733
        g[0] = x;
        g[1] = 1.0;
        g[2] = e;
        p[0] * x + p[1] + e
    })
    .unwrap();
    for u0 in [-733.0, -740.0, -700.0] {
        let params = [
            Parameter::new("a", 1.0),
            Parameter::new("b", 0.0),
            Parameter::new("u", u0),
        ];
        let r = fit(&model, &params, None, &FitOptions::default());
        let r = match r {
            Ok(r) => r,
            Err(FitError::SingularJacobian { .. }) => continue, // reported as such: fine
            Err(e) => panic!("u0 = {u0}: {e}"),
        };
        // The line's least-squares fit (closed form, the plateau contributing nothing).
        let n = x.len() as f64;
        let (sx, sy) = (x.iter().sum::<f64>(), y.iter().sum::<f64>());
        let sxx = x.iter().map(|v| v * v).sum::<f64>();
        let sxy = x.iter().zip(&y).map(|(a, b)| a * b).sum::<f64>();
        let a = (n * sxy - sx * sy) / (n * sxx - sx * sx);
        let b = (sy - a * sx) / n;
        assert_relative_eq!(r.values()[0], a, max_relative = 1e-8);
        assert_relative_eq!(r.values()[1], b, max_relative = 1e-8);
    }
}
