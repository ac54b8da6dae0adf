//! NIST StRD nonlinear regression certification: all 19 datasets shipped in
//! `tests/data/nist-strd/`, from both certified starting points, with the
//! analytic Jacobian, central and forward differences.
//!
//! Every fit is certified on what the fitter returns for the options of its
//! test — a single start, default tolerances — by its own criteria: no retry,
//! no multi-start, nothing chosen after looking at the result. The one fit
//! that does not certify (Lanczos3 with forward differences, both starts) is
//! an explicit exclusion, [`FORWARD_EXCLUDED`], whose measured accuracy is
//! asserted.

mod common;

use common::nist;
use specula_fit::{FitOptions, JacobianMode};

/// Fits that converge by their own criteria but do not reach the
/// certification tolerances, with the reason and the minimum LREs they are
/// held to (parameters, standard errors, SSE). Each must still converge,
/// meet these floors, and stay below the parameter tolerance of 6 (an
/// exclusion that is no longer needed fails too).
///
/// Lanczos3 (a sum of three exponentials, data rounded to 5 digits) is the
/// most ill-conditioned of the Lanczos problems; forward differences carry
/// an O(h) = O(√ε) truncation error, about 8 significant digits in the
/// Jacobian, and the solution moves with it: parameter LRE 5.49 from start
/// 1 and 5.89 from start 2 (standard errors 4.35 / 4.19, SSE 10.90 /
/// 10.61). Central differences and the analytic Jacobian certify it.
const FORWARD_EXCLUDED: [(&str, usize, [f64; 3]); 2] = [
    ("Lanczos3", 0, [5.4, 4.3, 10.0]),
    ("Lanczos3", 1, [5.8, 4.1, 10.0]),
];

fn row(label: &str, start: usize, c: &nist::Cert) {
    println!(
        "{label:<22} {:>5} {:>9.2} {:>9.2} {:>9.2} {:>6} {:>6} {:>6}",
        start + 1,
        c.min_lre_params,
        c.min_lre_sd,
        c.lre_sse,
        c.report.n_iterations,
        c.report.n_evals,
        c.report.n_fd_evals
    );
}

/// Certifies `names` from both starts with `mode`, single start; returns the
/// failures. Fits listed in `excluded` are held to their floors instead.
fn certification(
    mode: JacobianMode,
    names: &[&str],
    excluded: &[(&str, usize, [f64; 3])],
) -> Vec<String> {
    let opts = FitOptions {
        jacobian: mode,
        ..Default::default()
    };
    println!(
        "{:<22} {:>5} {:>9} {:>9} {:>9} {:>6} {:>6} {:>6}",
        "dataset", "start", "LRE(b)", "LRE(sd)", "LRE(SSE)", "iter", "nfev", "fd"
    );
    let mut failures = Vec::new();
    for name in names {
        let p = nist::problem(name);
        for start in 0..2 {
            let label = format!("{mode:?} {name}");
            let c = match nist::certify(&p, start, &opts) {
                Ok(c) => c,
                Err(e) => {
                    println!("{label:<22} {:>5} FAILED: {e}", start + 1);
                    failures.push(format!("{label} start {}: {e}", start + 1));
                    continue;
                }
            };
            row(&label, start, &c);
            let fd = mode == JacobianMode::Central || mode == JacobianMode::Forward;
            if c.report.jacobian.contains("differences") != fd {
                failures.push(format!("{label}: Jacobian {}", c.report.jacobian));
            }
            match excluded.iter().find(|(n, s, _)| n == name && *s == start) {
                Some((_, _, [b, sd, sse])) => {
                    println!("{label:<22} {:>5} excluded (FORWARD_EXCLUDED)", start + 1);
                    let floors = c.min_lre_params >= *b && c.min_lre_sd >= *sd && c.lre_sse >= *sse;
                    if !floors || c.passes() {
                        failures.push(format!(
                            "{label} start {} (excluded): LRE params {:.2}, sd {:.2}, sse {:.2} \
                             (floors {b}, {sd}, {sse}; certifies: {})",
                            start + 1,
                            c.min_lre_params,
                            c.min_lre_sd,
                            c.lre_sse,
                            c.passes()
                        ));
                    }
                }
                None if !c.passes() => failures.push(format!(
                    "{label} start {}: LRE params {:.2}, sd {:.2}, sse {:.2}",
                    start + 1,
                    c.min_lre_params,
                    c.min_lre_sd,
                    c.lre_sse
                )),
                None => {}
            }
        }
    }
    failures
}

fn all_names() -> Vec<&'static str> {
    nist::FILES.iter().map(|(n, _)| *n).collect()
}

#[test]
fn nist_strd_certification_both_starts() {
    let failures = certification(JacobianMode::Auto, &all_names(), &[]);
    assert!(
        failures.is_empty(),
        "not certified:\n{}",
        failures.join("\n")
    );
}

#[test]
fn nist_strd_central_differences() {
    let failures = certification(JacobianMode::Central, &all_names(), &[]);
    assert!(
        failures.is_empty(),
        "central differences not certified:\n{}",
        failures.join("\n")
    );
}

#[test]
fn nist_strd_forward_differences() {
    let failures = certification(JacobianMode::Forward, &all_names(), &FORWARD_EXCLUDED);
    assert!(
        failures.is_empty(),
        "forward differences not certified:\n{}",
        failures.join("\n")
    );
}

/// BoxBOD from start 1 (b1 = 1, b2 = 1): the first step puts b2 near 111,
/// where `1 − exp(−b2·x)` is exactly 1 for every x, so the standard
/// difference step leaves the residuals unchanged and the b2 column is zero.
/// The finite-difference Jacobian retries that column with larger steps, and
/// the single start certifies by its own criteria.
fn boxbod_start_1(mode: JacobianMode) {
    let p = nist::problem("BoxBOD");
    let opts = FitOptions {
        jacobian: mode,
        ..Default::default()
    };
    let c = nist::certify(&p, 0, &opts).unwrap_or_else(|e| panic!("BoxBOD start 1 {mode:?}: {e}"));
    row(&format!("{mode:?} BoxBOD"), 0, &c);
    assert!(c.report.multistart.is_none());
    assert!(c.passes(), "BoxBOD start 1 {mode:?}: {c:?}");
}

#[test]
fn boxbod_start_1_forward_differences_single_start() {
    boxbod_start_1(JacobianMode::Forward);
}

#[test]
fn boxbod_start_1_central_differences_single_start() {
    boxbod_start_1(JacobianMode::Central);
}
