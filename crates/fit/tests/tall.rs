//! The reduced form of tall problems (`crate::reduce`: the Jacobian reduced to its
//! triangular factor a block of rows at a time) certified on the NIST StRD problems made
//! tall: every observation repeated `R` times, so that each fit has about 10,000
//! residuals and takes that path.
//!
//! Repeating every observation `R` times leaves the least-squares solution where it was,
//! so the certified parameters stand as published; the residual sum of squares becomes
//! `R·SSE`, and the standard errors `sd·√((n − p)/(R·n − p))` (the residual variance
//! `R·SSE/(R·n − p)` over `R·JᵀJ`, against `SSE/(n − p)` over `JᵀJ`). The fits are held
//! to the certification of `tests/nist.rs`: parameters to 6 significant digits, standard
//! errors to 3, the sum of squares to 6.

mod common;

use common::nist::{self, NistProblem};
use specula_fit::{FitOptions, JacobianMode};

/// Residuals per repeated problem (the reduced form starts at 8,192).
const ROWS: usize = 10_000;

fn repeated(p: &NistProblem) -> NistProblem {
    let n = p.y.len();
    let reps = ROWS.div_ceil(n);
    let k = p.certified.len() as f64;
    let mut q = p.clone();
    q.y = p.y.iter().copied().cycle().take(reps * n).collect();
    q.x = p.x.iter().cloned().cycle().take(reps * n).collect();
    q.text_rows = p.text_rows.iter().cloned().cycle().take(reps * n).collect();
    q.certified_sse = reps as f64 * p.certified_sse;
    let f = ((n as f64 - k) / ((reps * n) as f64 - k)).sqrt();
    q.certified_sd = p.certified_sd.iter().map(|sd| sd * f).collect();
    q
}

fn certify_all(mode: JacobianMode, names: &[&str]) {
    let opts = FitOptions {
        jacobian: mode,
        ..Default::default()
    };
    let mut failures = Vec::new();
    for name in names {
        let p = repeated(&nist::problem(name));
        for start in 0..2 {
            match nist::certify(&p, start, &opts) {
                Ok(c) => {
                    println!(
                        "{mode:?} {name:<10} {} rows, start {}: LRE {:.2} {:.2} {:.2}, {} iterations",
                        p.y.len(),
                        start + 1,
                        c.min_lre_params,
                        c.min_lre_sd,
                        c.lre_sse,
                        c.report.n_iterations
                    );
                    if !c.passes() {
                        failures.push(format!(
                            "{name} start {}: LRE params {:.2}, sd {:.2}, sse {:.2}",
                            start + 1,
                            c.min_lre_params,
                            c.min_lre_sd,
                            c.lre_sse
                        ));
                    }
                }
                Err(e) => failures.push(format!("{name} start {}: {e}", start + 1)),
            }
        }
    }
    assert!(
        failures.is_empty(),
        "not certified:\n{}",
        failures.join("\n")
    );
}

#[test]
fn the_reduced_form_certifies_every_nist_problem_made_tall() {
    let names: Vec<&str> = nist::FILES.iter().map(|(n, _)| *n).collect();
    certify_all(JacobianMode::Analytic, &names);
}

/// The differences' Jacobian reaches the reduction through the other layout
/// (column-major, weighted).
#[test]
fn the_reduced_form_certifies_with_central_differences() {
    certify_all(
        JacobianMode::Central,
        &["Misra1a", "MGH17", "Lanczos2", "Eckerle4", "BoxBOD"],
    );
}
