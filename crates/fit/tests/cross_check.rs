//! Cross-check of specula-fit's own MINPACK `lmder` core (`src/lm.rs`) against
//! the `levenberg-marquardt` crate, an independent Rust port of the same
//! MINPACK routines on nalgebra (the solver specula-fit used before): every
//! NIST StRD problem from both starts, analytic Jacobians, the same
//! tolerances, scaling and evaluation budget. The sums of squares must agree
//! to 1e-10 relative and the parameters to 1e-6 relative (both also certify
//! against NIST, `tests/nist.rs`); the output says how many fits took
//! exactly the same iterates (same evaluation count and bit-identical
//! parameters).
#![cfg(not(target_arch = "wasm32"))]

mod common;

use common::nist::{self, NistModel};
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, storage::Owned};
use specula_fit::{FitOptions, Model};

/// A NIST model as the crate's problem (no bounds: internal = external
/// parameters). A non-finite residual becomes a huge one, so the step is
/// rejected, as specula-fit does.
struct CrateProblem<'a> {
    model: &'a NistModel,
    p: DVector<f64>,
    n_evals: core::cell::Cell<usize>,
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for CrateProblem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.p.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.p.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        self.n_evals.set(self.n_evals.get() + 1);
        let mut r = vec![0.0; self.model.n_points()];
        self.model.residuals(self.p.as_slice(), &mut r);
        if r.iter().all(|v| v.is_finite()) {
            Some(DVector::from_vec(r))
        } else {
            Some(DVector::from_element(r.len(), 1e150))
        }
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let (m, n) = (self.model.n_points(), self.model.n_params());
        let mut j = vec![0.0; m * n];
        self.model
            .jacobian(self.p.as_slice(), &mut j)
            .then(|| DMatrix::from_row_slice(m, n, &j))
    }
}

fn rel(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

#[test]
fn own_core_matches_the_levenberg_marquardt_crate_on_nist() {
    let opts = FitOptions::default();
    let mut failures = Vec::new();
    let mut identical = 0;
    let mut total = 0;
    println!(
        "{:<9} {:>5} {:>10} {:>10} {:>10} {:>10}",
        "dataset", "start", "nfev own", "nfev crate", "rel dSSE", "max rel dp"
    );
    for p in nist::all() {
        let model = NistModel::precise(&p, true);
        let k = model.n_params();
        for start in 0..2 {
            total += 1;
            let ours = specula_fit::fit(&model, &nist::params_from(&p, start), None, &opts);
            let problem = CrateProblem {
                model: &model,
                p: DVector::from_vec(p.starts[start].clone()),
                n_evals: core::cell::Cell::new(0),
            };
            let max_evals = 1000 * (k + 1);
            let lm = LevenbergMarquardt::new()
                .with_ftol(opts.ftol)
                .with_xtol(opts.xtol)
                .with_gtol(opts.gtol)
                .with_stepbound(opts.stepbound)
                .with_patience(max_evals.div_ceil(k + 1))
                .with_scale_diag(true);
            let (problem, report) = lm.minimize(problem);
            let theirs = problem.p.as_slice().to_vec();
            let mut r = vec![0.0; model.n_points()];
            model.residuals(&theirs, &mut r);
            let sse_theirs: f64 = r.iter().map(|v| v * v).sum();
            let label = format!("{} start {}", p.name, start + 1);
            let ours = match ours {
                Ok(o) => o,
                Err(e) => {
                    failures.push(format!("{label}: specula-fit failed: {e}"));
                    continue;
                }
            };
            if !report.termination.was_successful()
                && !matches!(
                    report.termination,
                    levenberg_marquardt::TerminationReason::NoImprovementPossible(_)
                )
            {
                failures.push(format!(
                    "{label}: crate stopped with {:?}",
                    report.termination
                ));
                continue;
            }
            let dsse = rel(ours.sse, sse_theirs);
            let dp = ours
                .values()
                .iter()
                .zip(&theirs)
                .map(|(&a, &b)| rel(a, b))
                .fold(0.0, f64::max);
            let nfev_theirs = problem.n_evals.get();
            println!(
                "{:<9} {:>5} {:>10} {:>10} {:>10.1e} {:>10.1e}",
                p.name,
                start + 1,
                ours.n_evals,
                nfev_theirs,
                dsse,
                dp
            );
            if ours.n_evals == nfev_theirs && dp == 0.0 {
                identical += 1;
            }
            if dsse > 1e-10 || dp > 1e-6 {
                failures.push(format!("{label}: rel dSSE {dsse:e}, max rel dp {dp:e}"));
            }
        }
    }
    println!("identical iterates (same nfev, bit-identical parameters): {identical} of {total}");
    assert!(
        failures.is_empty(),
        "disagreements:\n{}",
        failures.join("\n")
    );
}
