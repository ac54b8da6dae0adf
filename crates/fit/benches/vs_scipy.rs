//! specula-fit vs `scipy.optimize.least_squares(method='lm')`.
//!
//! Fits a fixed set of curves (the 18 NIST StRD problems from both starts, and the BRDF
//! curves) with specula-fit and with `benches/scipy_lm.py` (same MINPACK algorithm, same
//! Jacobian scaling, same analytic Jacobians, same data, starts and tolerances), which runs
//! as a server beside the bench: the two sides are timed **interleaved**, fit by fit, in
//! several rounds (the order of the two sides swapped every other round), so both see the
//! same load. Per round and fit each side times a few batches (each ≥ 10 ms) after one
//! untimed fit; the bench prints per fit the median over the rounds of each side's median
//! batch, every evaluation of the model in one fit on each side (specula: the calls of
//! `residuals`, `jacobian` and `residuals_and_jacobian`; SciPy: the calls of `fun`, its own
//! finite differences included, and of `jac` where it evaluated the model), the median and
//! the range of the per-round ratios scipy/specula, the relative SSE difference, the fastest
//! batches, the geometric-mean ratio and its value per round, and `/proc/loadavg` before and
//! after. If python3/scipy is missing it prints the specula side only and says how to install
//! scipy; it never fails for that.
//!
//! Adding a problem (e.g. a BRDF curve) = one more [`Case`] in [`cases`]
//! (name, predictors, data, starts, and a Rust model fn with its gradient)
//! plus a function of the same `model` name in `MODELS` of `scipy_lm.py`.
//!
//! The BRDF curves use specula-brdf's analytic gradient
//! (`Model::eval_scan_with_gradient`, the curve's angles computed once) on the
//! Rust side and the same derivatives written in NumPy, with the angle arrays
//! computed once, on the SciPy side. Both sides evaluate the values with the
//! Jacobian in one pass and reuse that Jacobian when the solver asks for it at
//! the same point (`Model::residuals_and_jacobian`; in `scipy_lm.py`, a `fun`
//! that keeps its Jacobian for `jac`).
//!
//! For the BRDF curves it also times the model alone (the same calls of the model as the
//! fit made) and prints the difference, the fitter's own share; and then compares the same
//! specula fits of the BRDF curves (timed in the same rounds) with SciPy called as nothing
//! but the method is given, `least_squares(fun, x0, method='lm')` with `fun` computing the
//! values alone — with SciPy 1.17.1's defaults: `jac='2-point'` (forward differences in
//! Python, SciPy's `VectorFunction`, then MINPACK `lmder`), `x_scale=None`, which for `lm`
//! is `'jac'` since SciPy 1.16 (it was `1` before), `ftol = xtol = gtol = 1e-8` — what a
//! user who does not write out the model's derivatives gets. (SciPy's own `nfev` leaves the
//! difference calls out since 1.16; the bench counts the calls of `fun` itself.)
//!
//! Run: `cargo bench -p specula-fit --bench vs_scipy` (append `-- BRDF` to run only the
//! problems whose name contains `BRDF`). Environment: `VS_SCIPY_ROUNDS=n` runs `n` rounds
//! instead of 5, `VS_SCIPY_SAMPLES=n` times `n` batches per fit and round instead of 3;
//! `VS_SCIPY_RUST_ONLY=1` skips the SciPy side;
//! `VS_SCIPY_SEPARATE_JAC=1` has the SciPy side compute values and Jacobian in
//! separate calls (no reuse), as the bench did before specula-fit reused them.

#[path = "../tests/common/mod.rs"]
mod common;

use std::cell::Cell;
use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::Instant;

use common::nist;
use serde_json::{Value, json};
use specula_fit::{FitOptions, Model, Parameter, fit};

/// Default number of timed batches per fit and round (`VS_SCIPY_SAMPLES` overrides it).
const DEFAULT_SAMPLES: usize = 3;
/// Default number of rounds (`VS_SCIPY_ROUNDS` overrides it).
const DEFAULT_ROUNDS: usize = 5;
const MIN_BATCH_SECONDS: f64 = 0.01;
const MAX_EVALS_PER_PARAM: usize = 1000;

/// `f(x_row, params, grad) -> value`, writing `∂f/∂p` into `grad`.
type ModelFn = fn(&[f64], &[f64], &mut [f64]) -> f64;

/// `f(params, out)`: the model's values at every point of the case at once,
/// for models that evaluate a whole curve faster than point by point (the
/// BRDF models: one validated model and one `eval_scan`).
type CurveFn = fn(&[f64], &mut [f64]);

/// `jac(params, out)`: the whole curve's Jacobian, row-major (the BRDF models:
/// one `eval_scan_with_gradient`).
type CurveJacFn = fn(&[f64], &mut [f64]);

/// `both(params, values, jac)`: [`CurveFn`] and [`CurveJacFn`] in one pass (the BRDF
/// models: the values of the same `eval_scan_with_gradient`), for
/// `Model::residuals_and_jacobian`.
type CurveBothFn = fn(&[f64], &mut [f64], &mut [f64]);

/// The whole-curve functions of a case.
#[derive(Clone, Copy)]
struct CurveFns {
    values: CurveFn,
    jac: CurveJacFn,
    both: CurveBothFn,
}

/// One benchmark problem.
struct Case {
    /// Display name.
    name: String,
    /// Key of the model in `scipy_lm.py`'s `MODELS`.
    model: String,
    /// Rust model (value + analytic gradient).
    f: ModelFn,
    /// Whole-curve values and Jacobian, when the case has them (see [`CurveFn`]).
    curve: Option<CurveFns>,
    /// Predictors, one row per point.
    x: Vec<Vec<f64>>,
    /// Response (already transformed if the model is for a transform).
    y: Vec<f64>,
    /// Labelled starting points.
    starts: Vec<(String, Vec<f64>)>,
}

/// The benchmark set. BRDF curves go here (one `Case` each).
fn cases() -> Vec<Case> {
    // The 18 problems of the benchmark tables; BoxBOD, shipped later for
    // the certification (6 points, the model of Misra1a), is not timed.
    let mut cases: Vec<Case> = nist::all()
        .into_iter()
        .filter(|p| p.name != "BoxBOD")
        .map(|p| Case {
            model: p.name.clone(),
            f: nist::model_fn(&p.name),
            curve: None,
            y: p.y.iter().map(|&y| nist::response(&p.name, y)).collect(),
            x: p.x.clone(),
            starts: vec![
                ("start 1".to_string(), p.starts[0].clone()),
                ("start 2".to_string(), p.starts[1].clone()),
            ],
            name: p.name,
        })
        .collect();
    cases.extend(brdf_cases());
    cases
}

// ---- BRDF curves -------------------------------------------------------------------------
//
// One demo curve (sample 2#, BRDF^s, θi = 30°, λ = 1550 nm; `specula demo --samples 2#
// --wavelengths 1550 --theta-i 30`, default seed; the retro-reflection point θr = −30°, where
// the paper's Eq. (2) is undefined, left out) fitted with the paper's four-parameter model
// (ρd, ρs, m, real n; V-cavity shadowing, the printed Eq. (2) normalization) with the
// Beckmann and with the paper's exponential distribution, in log space: the response is
// ln f and the model ln f_model, as specula-analysis fits. Both sides use the same start and
// analytic Jacobians: specula-brdf's `eval_scan_with_gradient` here, the same derivatives of
// the same formula, numpy-vectorized, in scipy_lm.py (`_paper_curve`). Each side evaluates
// the whole curve per call, and computes the curve's angles (everything that does not depend
// on the parameters, here cos θi, cos θr, θ0, tan²α, the V-cavity G and Eq. (2)'s
// denominator on the SciPy side) once per curve: the Rust side with an `InPlaneScan`.

/// (θr in degrees, BRDF^s in sr⁻¹).
#[rustfmt::skip]
const DEMO_CURVE: [(f64, f64); 98] = [
    (-88.0, 0.004803855671964442),
    (-86.0, 0.004651332173595976),
    (-84.0, 0.004667126429900425),
    (-82.0, 0.0048194162708950885),
    (-80.0, 0.004867174101507602),
    (-78.0, 0.004821274048734817),
    (-76.0, 0.004711411922428291),
    (-74.0, 0.004981582786068049),
    (-72.0, 0.004824126616595016),
    (-70.0, 0.004703777293257717),
    (-68.0, 0.00473196614168007),
    (-66.0, 0.004892504909477547),
    (-64.0, 0.004746521180469163),
    (-62.0, 0.004917335107694364),
    (-60.0, 0.0048116432900780735),
    (-58.0, 0.004942727840214949),
    (-56.0, 0.004968618737792021),
    (-54.0, 0.004880361183179164),
    (-52.0, 0.004825035202568462),
    (-50.0, 0.004862996639057033),
    (-48.0, 0.004907448751642359),
    (-46.0, 0.004881488906779433),
    (-44.0, 0.005017018785049196),
    (-42.0, 0.005049988853296375),
    (-40.0, 0.005081208569399729),
    (-38.0, 0.005120313280285792),
    (-36.0, 0.005110866326238432),
    (-34.0, 0.005341369879050545),
    (-32.0, 0.0053794968622039255),
    (-28.0, 0.005831013842039824),
    (-26.0, 0.006162910644572604),
    (-24.0, 0.0063286195341433595),
    (-22.0, 0.006848254280683304),
    (-20.0, 0.0074592433359653605),
    (-18.0, 0.008238180972008697),
    (-16.0, 0.009652638782661316),
    (-14.0, 0.01130866038833599),
    (-12.0, 0.013641470316418595),
    (-10.0, 0.016800761444387274),
    (-8.0, 0.021382925690799633),
    (-6.0, 0.027854735017156722),
    (-4.0, 0.03793636657984438),
    (-2.0, 0.051717189280042854),
    (0.0, 0.07287822146014236),
    (2.0, 0.10517811329483301),
    (4.0, 0.1525150336513745),
    (6.0, 0.2244491420654103),
    (8.0, 0.333778824703452),
    (10.0, 0.5011393017686361),
    (12.0, 0.75098946069947),
    (14.0, 1.1238264069433785),
    (16.0, 1.658311302908343),
    (18.0, 2.4222685961455013),
    (20.0, 3.4440606565559606),
    (21.0, 4.025979142232135),
    (22.0, 4.70054503485009),
    (23.0, 5.401503442898489),
    (24.0, 6.113960968709342),
    (25.0, 6.833483150505761),
    (26.0, 7.526747176025823),
    (27.0, 8.91717160714108),
    (28.0, 17.785112639148316),
    (29.0, 51.8120926863023),
    (30.0, 80.64858631031332),
    (31.0, 52.67761280657701),
    (32.0, 18.825053324585507),
    (33.0, 9.378349474971422),
    (34.0, 8.156925880392526),
    (35.0, 7.555928767363831),
    (36.0, 6.917273449252701),
    (37.0, 6.21607475272947),
    (38.0, 5.536837030560768),
    (39.0, 4.847774116767688),
    (40.0, 4.228425644549313),
    (42.0, 3.1024030298405414),
    (44.0, 2.223118785145294),
    (46.0, 1.5682495773575242),
    (48.0, 1.0960166050374147),
    (50.0, 0.7644222371221072),
    (52.0, 0.5341408264010632),
    (54.0, 0.37858767676979455),
    (56.0, 0.2690609027098454),
    (58.0, 0.1943048585800699),
    (60.0, 0.14249080950155055),
    (62.0, 0.10573896721102183),
    (64.0, 0.07997055831418612),
    (66.0, 0.06183267533230068),
    (68.0, 0.04857393875944431),
    (70.0, 0.03913159308888612),
    (72.0, 0.0303258700281504),
    (74.0, 0.02356717763044255),
    (76.0, 0.01893850588071155),
    (78.0, 0.015818050720415696),
    (80.0, 0.012827113191037846),
    (82.0, 0.011128734915771153),
    (84.0, 0.009727885941638882),
    (86.0, 0.008622445520171591),
    (88.0, 0.007582185920302545),
];

/// The demo curve's θr.
const DEMO_THETA_R: [f64; DEMO_CURVE.len()] = {
    let mut t = [0.0; DEMO_CURVE.len()];
    let mut i = 0;
    while i < t.len() {
        t[i] = DEMO_CURVE[i].0;
        i += 1;
    }
    t
};

/// The demo curve's geometry, computed once ([`specula_brdf::InPlaneScan`]); the SciPy side
/// likewise computes its angle arrays once per curve.
fn demo_scan() -> &'static specula_brdf::InPlaneScan {
    static SCAN: std::sync::OnceLock<specula_brdf::InPlaneScan> = std::sync::OnceLock::new();
    SCAN.get_or_init(|| specula_brdf::InPlaneScan::new(30.0, &DEMO_THETA_R).expect("valid angles"))
}

fn paper_model(d: specula_brdf::Distribution, p: &[f64]) -> Option<specula_brdf::Model> {
    use specula_brdf::{Model, ModelParams};
    Model::new(ModelParams::paper(d, p[0], p[1], p[2], p[3])).ok()
}

/// ln f of the paper's model with `d` at θi = 30°, λ = 1550 nm, s analyzer, and its
/// analytic gradient ∂ ln f/∂p = (∂f/∂p)/f (NaN where the parameters are invalid, which the
/// solver rejects as a step).
fn paper_ln_grad(d: specula_brdf::Distribution, x: &[f64], p: &[f64], g: &mut [f64]) -> f64 {
    let f = paper_model(d, p).and_then(|m| {
        m.eval_in_plane_with_gradient(30.0, x[0], 1550.0, specula_brdf::Polarization::S, g)
            .ok()
    });
    match f {
        Some(f) if f > 0.0 => {
            g.iter_mut().for_each(|v| *v /= f);
            f.ln()
        }
        _ => {
            g.fill(f64::NAN);
            f64::NAN
        }
    }
}

fn paper_beckmann(x: &[f64], p: &[f64], g: &mut [f64]) -> f64 {
    paper_ln_grad(specula_brdf::Distribution::Beckmann, x, p, g)
}

fn paper_exp(x: &[f64], p: &[f64], g: &mut [f64]) -> f64 {
    paper_ln_grad(specula_brdf::Distribution::PaperExponential, x, p, g)
}

/// ln f of the paper's model with `d` over the whole demo curve: one model and one scan
/// (NaN everywhere when the parameters are invalid). With `ONCE`, the curve's angles come
/// from the [`demo_scan`] computed once (`eval_scan`); without, every call computes them
/// (`eval_in_plane_scan`).
fn paper_ln_curve<const ONCE: bool>(d: specula_brdf::Distribution, p: &[f64], out: &mut [f64]) {
    use specula_brdf::Polarization::S;
    let ok = paper_model(d, p).is_some_and(|m| {
        if ONCE {
            m.eval_scan(demo_scan(), 1550.0, S, out).is_ok()
        } else {
            m.eval_in_plane_scan(30.0, &DEMO_THETA_R, 1550.0, S, out)
                .is_ok()
        }
    });
    for v in out.iter_mut() {
        *v = if ok && *v > 0.0 { v.ln() } else { f64::NAN };
    }
}

/// The Jacobian of [`paper_ln_curve`]: one analytic-gradient scan (`eval_scan_with_gradient`
/// or `eval_in_plane_scan_with_gradient`), ∂ ln f/∂p = (∂f/∂p)/f.
fn paper_ln_curve_jac<const ONCE: bool>(d: specula_brdf::Distribution, p: &[f64], jac: &mut [f64]) {
    let mut values = [0.0; DEMO_CURVE.len()];
    paper_ln_curve_both::<ONCE>(d, p, &mut values, jac);
}

/// [`paper_ln_curve`] and [`paper_ln_curve_jac`] from the one analytic-gradient scan (its
/// values are those of `eval_scan`, bit for bit).
fn paper_ln_curve_both<const ONCE: bool>(
    d: specula_brdf::Distribution,
    p: &[f64],
    out: &mut [f64],
    jac: &mut [f64],
) {
    use specula_brdf::Polarization::S;
    let ok = paper_model(d, p).is_some_and(|m| {
        if ONCE {
            m.eval_scan_with_gradient(demo_scan(), 1550.0, S, out, jac)
                .is_ok()
        } else {
            m.eval_in_plane_scan_with_gradient(30.0, &DEMO_THETA_R, 1550.0, S, out, jac)
                .is_ok()
        }
    });
    for (row, f) in jac.chunks_exact_mut(p.len()).zip(out.iter_mut()) {
        let good = ok && *f > 0.0;
        let inv = if good { 1.0 / *f } else { f64::NAN };
        row.iter_mut().for_each(|v| *v *= inv);
        *f = if good { f.ln() } else { f64::NAN };
    }
}

fn paper_beckmann_curve<const ONCE: bool>(p: &[f64], out: &mut [f64]) {
    paper_ln_curve::<ONCE>(specula_brdf::Distribution::Beckmann, p, out);
}

fn paper_beckmann_curve_jac<const ONCE: bool>(p: &[f64], jac: &mut [f64]) {
    paper_ln_curve_jac::<ONCE>(specula_brdf::Distribution::Beckmann, p, jac);
}

fn paper_exp_curve<const ONCE: bool>(p: &[f64], out: &mut [f64]) {
    paper_ln_curve::<ONCE>(specula_brdf::Distribution::PaperExponential, p, out);
}

fn paper_exp_curve_jac<const ONCE: bool>(p: &[f64], jac: &mut [f64]) {
    paper_ln_curve_jac::<ONCE>(specula_brdf::Distribution::PaperExponential, p, jac);
}

fn paper_beckmann_curve_both<const ONCE: bool>(p: &[f64], out: &mut [f64], jac: &mut [f64]) {
    paper_ln_curve_both::<ONCE>(specula_brdf::Distribution::Beckmann, p, out, jac);
}

fn paper_exp_curve_both<const ONCE: bool>(p: &[f64], out: &mut [f64], jac: &mut [f64]) {
    paper_ln_curve_both::<ONCE>(specula_brdf::Distribution::PaperExponential, p, out, jac);
}

/// The demo curve with both distributions, each twice: `BRDF-Beck`, `BRDF-Exp` compute the
/// curve's angles in every call (on both sides), `BRDF-Beck-once`, `BRDF-Exp-once` once per
/// curve (on both sides).
fn brdf_cases() -> Vec<Case> {
    let x: Vec<Vec<f64>> = DEMO_CURVE.iter().map(|&(t, _)| vec![t]).collect();
    let y: Vec<f64> = DEMO_CURVE.iter().map(|&(_, f)| f.ln()).collect();
    // ρd, ρs, m, n.
    let beck_start = vec![("start 1".to_string(), vec![0.015, 10.0, 0.1, 2.0])];
    let exp_start = vec![("start 1".to_string(), vec![0.005, 2.0, 0.02, 2.0])];
    let case =
        |name: &str, model: &str, f: ModelFn, curve, starts: &Vec<(String, Vec<f64>)>| Case {
            name: name.into(),
            model: model.into(),
            f,
            curve: Some(curve),
            x: x.clone(),
            y: y.clone(),
            starts: starts.clone(),
        };
    vec![
        case(
            "BRDF-Beck",
            "paper_beckmann",
            paper_beckmann,
            CurveFns {
                values: paper_beckmann_curve::<false>,
                jac: paper_beckmann_curve_jac::<false>,
                both: paper_beckmann_curve_both::<false>,
            },
            &beck_start,
        ),
        case(
            "BRDF-Exp",
            "paper_exp",
            paper_exp,
            CurveFns {
                values: paper_exp_curve::<false>,
                jac: paper_exp_curve_jac::<false>,
                both: paper_exp_curve_both::<false>,
            },
            &exp_start,
        ),
        case(
            "BRDF-Beck-once",
            "paper_beckmann_once",
            paper_beckmann,
            CurveFns {
                values: paper_beckmann_curve::<true>,
                jac: paper_beckmann_curve_jac::<true>,
                both: paper_beckmann_curve_both::<true>,
            },
            &beck_start,
        ),
        case(
            "BRDF-Exp-once",
            "paper_exp_once",
            paper_exp,
            CurveFns {
                values: paper_exp_curve::<true>,
                jac: paper_exp_curve_jac::<true>,
                both: paper_exp_curve_both::<true>,
            },
            &exp_start,
        ),
    ]
}

/// A case as a [`Model`], counting the calls of each kind (for timing the model alone).
struct CaseModel<'a> {
    case: &'a Case,
    /// Calls of `residuals`, `jacobian`, `residuals_and_jacobian`.
    calls: [Cell<usize>; 3],
}

impl<'a> CaseModel<'a> {
    fn new(case: &'a Case) -> Self {
        Self {
            case,
            calls: Default::default(),
        }
    }

    fn count(&self, kind: usize) {
        self.calls[kind].set(self.calls[kind].get() + 1);
    }

    /// The calls so far (and resets the counts).
    fn take_calls(&self) -> [usize; 3] {
        self.calls.each_ref().map(Cell::take)
    }
}

impl Model for CaseModel<'_> {
    fn n_params(&self) -> usize {
        self.case.starts[0].1.len()
    }
    fn n_points(&self) -> usize {
        self.case.y.len()
    }
    fn residuals(&self, p: &[f64], out: &mut [f64]) {
        self.count(0);
        if let Some(c) = self.case.curve {
            (c.values)(p, out);
            for (o, &y) in out.iter_mut().zip(&self.case.y) {
                *o -= y;
            }
            return;
        }
        let mut g = [0.0; 32];
        let n = self.n_params();
        for ((o, x), &y) in out.iter_mut().zip(&self.case.x).zip(&self.case.y) {
            *o = (self.case.f)(x, p, &mut g[..n]) - y;
        }
    }
    fn jacobian(&self, p: &[f64], out: &mut [f64]) -> bool {
        self.count(1);
        if let Some(c) = self.case.curve {
            (c.jac)(p, out);
            return true;
        }
        let n = self.n_params();
        for (row, x) in out.chunks_exact_mut(n).zip(&self.case.x) {
            (self.case.f)(x, p, row);
        }
        true
    }
    fn residuals_and_jacobian(&self, p: &[f64], out: &mut [f64], jac: &mut [f64]) -> bool {
        let Some(c) = self.case.curve else {
            return false;
        };
        self.count(2);
        (c.both)(p, out, jac);
        for (o, &y) in out.iter_mut().zip(&self.case.y) {
            *o -= y;
        }
        true
    }
}

/// A positive integer from the environment variable `var`, else `default`.
fn env_count(var: &str, default: usize) -> usize {
    std::env::var(var)
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|&n| n > 0)
        .unwrap_or(default)
}

/// Timed batches per fit and round: `VS_SCIPY_SAMPLES`, else [`DEFAULT_SAMPLES`].
fn samples_n() -> usize {
    env_count("VS_SCIPY_SAMPLES", DEFAULT_SAMPLES)
}

/// Rounds: `VS_SCIPY_ROUNDS`, else [`DEFAULT_ROUNDS`].
fn rounds_n() -> usize {
    env_count("VS_SCIPY_ROUNDS", DEFAULT_ROUNDS)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// `/proc/loadavg`'s three load averages (empty where there is none).
fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

/// One side's round of one fit: the times of its batches and what the fit gave.
struct Round {
    samples: Vec<f64>,
    sse: Option<f64>,
    /// Every evaluation of the model the fit made (values, Jacobians, or both in one
    /// call; finite-difference calls included).
    evals: Option<usize>,
}

/// One round of one specula fit: an untimed fit (which sets the batch size and counts
/// the model's calls), then the timed batches; for the BRDF curves also the model alone
/// (the same calls of the model as the fit made, at the start point, timed in a batch
/// right after each batch of fits so both see the same load): the fastest such batch and
/// the calls of `residuals`, `jacobian`, `residuals_and_jacobian`.
fn rust_round(
    case: &Case,
    start: &[f64],
    opts: &FitOptions,
    batches: usize,
) -> (Round, Option<(f64, [usize; 3])>) {
    let model = CaseModel::new(case);
    let params: Vec<Parameter> = start
        .iter()
        .enumerate()
        .map(|(i, &v)| Parameter::new(format!("b{}", i + 1), v))
        .collect();
    let once = || fit(&model, &params, None, opts);
    let t0 = Instant::now();
    let mut res = once();
    let t1 = t0.elapsed().as_secs_f64();
    let calls = model.take_calls();
    let inner = ((MIN_BATCH_SECONDS / t1.max(1e-9)) as usize).max(1);
    let counts = match (&res, case.curve) {
        (Ok(_), Some(_)) => Some(calls),
        _ => None,
    };
    let (m, n) = (model.n_points(), model.n_params());
    let (mut out, mut jac) = (vec![0.0; m], vec![0.0; m * n]);
    let mut samples = Vec::with_capacity(batches);
    let mut model_best = f64::INFINITY;
    for _ in 0..batches {
        let t0 = Instant::now();
        for _ in 0..inner {
            res = std::hint::black_box(once());
        }
        samples.push(t0.elapsed().as_secs_f64() / inner as f64);
        if let Some([nr, nj, nb]) = counts {
            let t0 = Instant::now();
            for _ in 0..inner {
                for _ in 0..nr {
                    model.residuals(std::hint::black_box(start), &mut out);
                }
                for _ in 0..nj {
                    model.jacobian(std::hint::black_box(start), &mut jac);
                }
                for _ in 0..nb {
                    model.residuals_and_jacobian(std::hint::black_box(start), &mut out, &mut jac);
                }
            }
            model_best = model_best.min(t0.elapsed().as_secs_f64() / inner as f64);
        }
    }
    let round = Round {
        samples,
        sse: res.as_ref().ok().map(|r| r.sse),
        evals: Some(calls.iter().sum()),
    };
    (round, counts.map(|c| (model_best, c)))
}

/// `scipy_lm.py` running as a server: one request per round of one fit.
struct Scipy {
    child: Child,
    /// `None` once closed (which ends the server's loop).
    stdin: Option<ChildStdin>,
    stdout: BufReader<ChildStdout>,
    version: String,
}

impl Scipy {
    /// Starts `python3 benches/scipy_lm.py` and hands it the cases and settings.
    fn start(spec: &Value) -> Result<Self, String> {
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/scipy_lm.py");
        let mut child = Command::new("python3")
            .arg(script)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(|e| {
                format!("cannot run python3 ({e}); install Python 3 and `pip install scipy`")
            })?;
        let stdin = child.stdin.take().ok_or("no stdin")?;
        let stdout = BufReader::new(child.stdout.take().ok_or("no stdout")?);
        let mut s = Self {
            child,
            stdin: Some(stdin),
            stdout,
            version: String::new(),
        };
        let hello = s.ask(spec)?;
        s.version = hello["scipy"].as_str().unwrap_or("?").to_string();
        Ok(s)
    }

    fn ask(&mut self, request: &Value) -> Result<Value, String> {
        let stdin = self.stdin.as_mut().ok_or("scipy_lm.py closed")?;
        let sent = writeln!(stdin, "{request}").and_then(|()| stdin.flush());
        let mut line = String::new();
        let read = sent.and_then(|()| self.stdout.read_line(&mut line));
        if matches!(read, Ok(n) if n > 0) {
            return serde_json::from_str(&line)
                .map_err(|e| format!("bad output from scipy_lm.py: {e}"));
        }
        match self.child.wait() {
            Ok(status) if status.code() == Some(3) => {
                Err("scipy_lm.py: numpy/scipy missing -> run `pip install scipy numpy`".into())
            }
            Ok(status) => Err(format!(
                "scipy_lm.py stopped ({status}); see its stderr above"
            )),
            Err(e) => Err(format!("scipy_lm.py: {e}")),
        }
    }

    /// One round of fit `start` of case `case`, called `call` ("like" or "default").
    fn round(
        &mut self,
        case: usize,
        start: usize,
        call: &str,
        batches: usize,
    ) -> Result<Option<Round>, String> {
        let v =
            self.ask(&json!({"case": case, "start": start, "call": call, "batches": batches}))?;
        if v["skipped"].as_bool() == Some(true) {
            return Ok(None);
        }
        let samples = v["samples"]
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default();
        Ok(Some(Round {
            samples,
            sse: v["sse"].as_f64(),
            evals: v["model_evals"].as_u64().map(|n| n as usize),
        }))
    }
}

impl Drop for Scipy {
    fn drop(&mut self) {
        // Closing stdin ends the server's loop.
        drop(self.stdin.take());
        let _ = self.child.wait();
    }
}

/// One side of one fit over all rounds.
#[derive(Clone, Default)]
struct Side {
    /// The median batch of each round.
    medians: Vec<f64>,
    /// The fastest batch of all rounds.
    best: f64,
    sse: Option<f64>,
    evals: Option<usize>,
}

impl Side {
    fn add(&mut self, r: Round) {
        if self.medians.is_empty() {
            self.best = f64::INFINITY;
        }
        self.best = r.samples.iter().copied().fold(self.best, f64::min);
        self.medians.push(median(r.samples));
        self.sse = r.sse;
        self.evals = r.evals;
    }
}

/// One fit (problem and start) over all rounds.
#[derive(Clone)]
struct Row {
    name: String,
    start: String,
    rust: Side,
    /// SciPy like with like.
    like: Option<Side>,
    /// SciPy called by default (the BRDF curves).
    default: Option<Side>,
    /// BRDF curves: (fastest batch of the model alone, the fit's calls of `residuals`,
    /// `jacobian`, `residuals_and_jacobian`).
    model_seconds: Option<(f64, [usize; 3])>,
}

fn fmt_time(s: f64) -> String {
    if s < 1e-3 {
        format!("{:8.1} µs", s * 1e6)
    } else {
        format!("{:8.2} ms", s * 1e3)
    }
}

fn main() {
    // `cargo bench` passes `--bench`; any other argument is a filter on the problem name
    // (`cargo bench -p specula-fit --bench vs_scipy -- BRDF`).
    let filters: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let opts = FitOptions::default();
    let mut cases = cases();
    if !filters.is_empty() {
        cases.retain(|c| filters.iter().any(|f| c.name.contains(f.as_str())));
    }
    let (rounds, batches) = (rounds_n(), samples_n());

    let spec = json!({
        "settings": {
            "ftol": opts.ftol, "xtol": opts.xtol, "gtol": opts.gtol,
            "max_evals_per_param": MAX_EVALS_PER_PARAM,
            "min_batch_seconds": MIN_BATCH_SECONDS,
            "reuse_jacobian": std::env::var_os("VS_SCIPY_SEPARATE_JAC").is_none(),
        },
        "cases": cases.iter().map(|c| json!({
            "name": c.name, "model": c.model, "x": c.x, "y": c.y,
            "starts": c.starts,
        })).collect::<Vec<_>>(),
    });
    let rust_only = std::env::var_os("VS_SCIPY_RUST_ONLY").is_some();
    let mut scipy = if rust_only {
        Err("VS_SCIPY_RUST_ONLY is set".to_string())
    } else {
        Scipy::start(&spec)
    };
    if let Err(e) = &scipy {
        println!("scipy comparison skipped: {e}");
        if !rust_only {
            println!("(install scipy with `pip install scipy numpy` to compare)");
        }
        println!();
    }

    let mut rows: Vec<Row> = cases
        .iter()
        .flat_map(|c| {
            c.starts.iter().map(|(label, _)| Row {
                name: c.name.clone(),
                start: label.clone(),
                rust: Side::default(),
                like: None,
                default: None,
                model_seconds: None,
            })
        })
        .collect();
    let load_before = loadavg();
    // Round by round, fit by fit: specula's batches, then SciPy's of the same fit (like
    // with like, then for the BRDF curves the default call), the order of the two sides
    // swapped every other round, so both see the same load.
    for round in 0..rounds {
        let mut row = 0;
        for (ci, case) in cases.iter().enumerate() {
            for (si, (_, start)) in case.starts.iter().enumerate() {
                let r = &mut rows[row];
                row += 1;
                let mut run_scipy = |r: &mut Row| {
                    let Ok(py) = &mut scipy else { return };
                    let like = py.round(ci, si, "like", batches);
                    let default = like
                        .and_then(|l| {
                            if let Some(l) = l {
                                r.like.get_or_insert_with(Side::default).add(l);
                            }
                            if case.curve.is_some() {
                                py.round(ci, si, "default", batches)
                            } else {
                                Ok(None)
                            }
                        })
                        .map(|d| {
                            if let Some(d) = d {
                                r.default.get_or_insert_with(Side::default).add(d);
                            }
                        });
                    if let Err(e) = default {
                        println!("scipy comparison stopped: {e}");
                        scipy = Err(e);
                    }
                };
                if round % 2 == 1 {
                    run_scipy(r);
                }
                let (rr, split) = rust_round(case, start, &opts, batches);
                r.rust.add(rr);
                if let Some((t, calls)) = split {
                    let best = r.model_seconds.map_or(t, |(b, _)| b.min(t));
                    r.model_seconds = Some((best, calls));
                }
                if round % 2 == 0 {
                    run_scipy(r);
                }
            }
        }
    }
    let load_after = loadavg();

    let version = scipy.as_ref().map(|s| s.version.clone()).ok();
    drop(scipy);
    if let Some(v) = &version {
        println!("specula-fit (own MINPACK lmder core) vs scipy {v} least_squares(method='lm')");
        println!(
            "like with like: same data, starts, analytic Jacobians, x_scale='jac', ftol=xtol=gtol={:.2e}",
            opts.ftol
        );
    }
    println!(
        "{rounds} rounds, the two sides interleaved fit by fit (their order swapped every other round); \
         per round {batches} batches of each fit, times = median over the rounds of each round's median batch"
    );
    println!("load (/proc/loadavg) before: {load_before}; after: {load_after}\n");
    print_table(&rows, |r| r.like.as_ref());

    let split: Vec<&Row> = rows.iter().filter(|r| r.model_seconds.is_some()).collect();
    if !split.is_empty() {
        println!(
            "\nwhere specula's time goes (fastest batches; the model alone = the same evaluations at the start):"
        );
        for r in &split {
            let Some((t, [nr, nj, nb])) = r.model_seconds else {
                continue;
            };
            println!(
                "{:<14} {:<7} fit {}  model alone {} ({nb} residual+Jacobian, {nr} residual, {nj} Jacobian evaluations)  fitter {}",
                r.name,
                r.start,
                fmt_time(r.rust.best),
                fmt_time(t),
                fmt_time(r.rust.best - t)
            );
        }
    }

    // The BRDF curves against SciPy as called with nothing but the method: what a user
    // who does not write out the model's derivatives gets.
    if version.is_some() && split.iter().any(|r| r.default.is_some()) {
        println!(
            "\nthe BRDF curves against SciPy as called by default: least_squares(fun, x0, method='lm'),"
        );
        println!(
            "fun computing the values only (SciPy {}'s defaults: jac='2-point', forward differences in Python,",
            version.as_deref().unwrap_or("?")
        );
        println!(
            "x_scale='jac' for 'lm', ftol=xtol=gtol=1e-8); specula as above (its defaults: the model's analytic"
        );
        println!(
            "gradient, ftol=xtol=gtol={:.2e}); interleaved with the rounds above\n",
            opts.ftol
        );
        let curves: Vec<Row> = split.into_iter().cloned().collect();
        print_table(&curves, |r| r.default.as_ref());
    }
}

/// Prints one row per fit with the SciPy side that `scipy` picks (if any): the medians
/// over the rounds, every evaluation of the model on each side, the median and range of the
/// per-round ratios, the fastest batches; then the geometric-mean ratio of each round.
fn print_table(rows: &[Row], scipy: impl Fn(&Row) -> Option<&Side>) {
    println!(
        "evals = every evaluation of the model in one fit: specula's calls of residuals, jacobian and residuals_and_jacobian;"
    );
    println!(
        "SciPy's calls of fun (its finite differences included) and of jac where it evaluated (not the kept Jacobian)"
    );
    println!(
        "{:<14} {:<7} {:>11} {:>5} {:>11} {:>5} {:>7} {:>15} {:>9} {:>11} {:>11} {:>8}",
        "problem",
        "start",
        "specula",
        "evals",
        "scipy",
        "evals",
        "ratio",
        "ratio range",
        "rel dSSE",
        "specula min",
        "scipy min",
        "ratio min"
    );
    let rounds = rows.iter().map(|r| r.rust.medians.len()).max().unwrap_or(0);
    let mut log_round = vec![(0.0, 0usize); rounds];
    let (mut log_med, mut log_best, mut count) = (0.0, 0.0, 0usize);
    for r in rows {
        let py = scipy(r);
        let ratios: Vec<f64> = py.map_or_else(Vec::new, |p| {
            p.medians
                .iter()
                .zip(&r.rust.medians)
                .map(|(a, b)| a / b)
                .collect()
        });
        for (acc, q) in log_round.iter_mut().zip(&ratios) {
            acc.0 += q.ln();
            acc.1 += 1;
        }
        let ratio = (!ratios.is_empty()).then(|| median(ratios.clone()));
        let range = (!ratios.is_empty()).then(|| {
            let lo = ratios.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = ratios.iter().copied().fold(0.0, f64::max);
            format!("{lo:.1}–{hi:.1}x")
        });
        let ratio_best = py.map(|p| p.best / r.rust.best);
        if let (Some(q), Some(qb)) = (ratio, ratio_best) {
            log_med += q.ln();
            log_best += qb.ln();
            count += 1;
        }
        let dsse = match (r.rust.sse, py.and_then(|p| p.sse)) {
            (Some(a), Some(b)) if b != 0.0 => format!("{:9.1e}", ((a - b) / b).abs()),
            _ => format!("{:>9}", "-"),
        };
        let evals = |n: Option<usize>| n.map_or("-".to_string(), |n| n.to_string());
        println!(
            "{:<14} {:<7} {} {:>5} {} {:>5} {:>7} {:>15} {} {} {} {:>8}",
            r.name,
            r.start,
            fmt_time(median(r.rust.medians.clone())),
            evals(r.rust.evals),
            py.map_or(format!("{:>11}", "-"), |p| fmt_time(median(
                p.medians.clone()
            ))),
            evals(py.and_then(|p| p.evals)),
            ratio.map_or("-".to_string(), |q| format!("{q:.1}x")),
            range.unwrap_or_else(|| "-".to_string()),
            dsse,
            fmt_time(r.rust.best),
            py.map_or(format!("{:>11}", "-"), |p| fmt_time(p.best)),
            ratio_best.map_or("-".to_string(), |q| format!("{q:.1}x")),
        );
        if r.rust.sse.is_none() {
            println!("          (specula-fit did not converge)");
        }
    }
    if count > 0 {
        println!(
            "\ngeometric-mean speed ratio scipy/specula over {count} fits: {:.1}x of the per-fit median ratios (fastest batches: {:.1}x)",
            (log_med / count as f64).exp(),
            (log_best / count as f64).exp()
        );
        let per_round: Vec<String> = log_round
            .iter()
            .filter(|(_, n)| *n > 0)
            .map(|(s, n)| format!("{:.1}x", (s / *n as f64).exp()))
            .collect();
        println!(
            "per round (geometric mean over the fits): {}",
            per_round.join(", ")
        );
    }
}
