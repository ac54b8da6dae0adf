//! specula-fit vs `scipy.optimize.least_squares(method='lm')`.
//!
//! Fits a fixed set of curves (the 18 NIST StRD problems from both starts)
//! with specula-fit, timing each (median and fastest of 15 batches), writes the
//! identical data, starts and tolerances as JSON to a temp dir, runs
//! `python3 benches/scipy_lm.py <json>` (same MINPACK algorithm, same
//! Jacobian scaling, same analytic Jacobians), and prints per problem:
//! specula time, scipy time, ratio scipy/specula, relative SSE difference,
//! and the geometric-mean ratio. If python3/scipy is missing it prints the
//! specula side only and says how to install scipy; it never fails for that.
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
//! specula fits of the BRDF curves with SciPy called as nothing but the method is given,
//! `least_squares(fun, x0, method='lm')` with `fun` computing the values alone (SciPy's
//! defaults: forward-difference Jacobian, `x_scale=1`, `ftol = xtol = gtol = 1e-8`) — what
//! a user who does not write out the model's derivatives gets.
//!
//! Run: `cargo bench -p specula-fit --bench vs_scipy` (append `-- BRDF` to run only the
//! problems whose name contains `BRDF`). Environment: `VS_SCIPY_SAMPLES=n` times `n`
//! batches instead of 15 (on a loaded machine the fastest of many batches is the
//! steadier figure); `VS_SCIPY_RUST_ONLY=1` skips the SciPy side;
//! `VS_SCIPY_SEPARATE_JAC=1` has the SciPy side compute values and Jacobian in
//! separate calls (no reuse), as the bench did before specula-fit reused them.

#[path = "../tests/common/mod.rs"]
mod common;

use std::cell::Cell;
use std::process::Command;
use std::time::Instant;

use common::nist;
use serde_json::{Value, json};
use specula_fit::{FitOptions, Model, Parameter, fit};

/// Default number of timed batches per fit (`VS_SCIPY_SAMPLES` overrides it).
const DEFAULT_SAMPLES: usize = 15;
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

/// Timed batches per fit: `VS_SCIPY_SAMPLES`, else [`DEFAULT_SAMPLES`].
fn samples_n() -> usize {
    std::env::var("VS_SCIPY_SAMPLES")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|&n| n > 0)
        .unwrap_or(DEFAULT_SAMPLES)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[derive(Clone)]
struct RustResult {
    name: String,
    start: String,
    seconds: f64,
    /// The fastest batch (less sensitive to other processes' load).
    best_seconds: f64,
    sse: Option<f64>,
    nfev: usize,
    /// BRDF curves: (fastest batch of the model's evaluations alone, the fit's calls of
    /// `residuals`, `jacobian` and `residuals_and_jacobian`).
    model_seconds: Option<(f64, [usize; 3])>,
}

fn run_rust(case: &Case, opts: &FitOptions) -> Vec<RustResult> {
    let model = CaseModel::new(case);
    case.starts
        .iter()
        .map(|(label, start)| {
            let params: Vec<Parameter> = start
                .iter()
                .enumerate()
                .map(|(i, &v)| Parameter::new(format!("b{}", i + 1), v))
                .collect();
            let once = || fit(&model, &params, None, opts);
            model.take_calls();
            let t0 = Instant::now();
            let mut res = once();
            let t1 = t0.elapsed().as_secs_f64();
            let calls = model.take_calls();
            let inner = ((MIN_BATCH_SECONDS / t1.max(1e-9)) as usize).max(1);
            // The BRDF curves: also the model's share of the fit, i.e. the same calls of
            // the model as the fit made (residuals, Jacobians, residuals with Jacobian:
            // the iteration's, plus the final Jacobian for the covariance unless the
            // solver kept it) at the start point, timed in a batch right after each batch
            // of fits (so both see the same load).
            let counts = match (&res, case.curve) {
                (Ok(_), Some(_)) => Some(calls),
                _ => None,
            };
            let (m, n) = (model.n_points(), model.n_params());
            let (mut out, mut jac) = (vec![0.0; m], vec![0.0; m * n]);
            let mut samples = Vec::with_capacity(samples_n());
            let mut model_best = f64::INFINITY;
            for _ in 0..samples_n() {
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
                            model.residuals_and_jacobian(
                                std::hint::black_box(start),
                                &mut out,
                                &mut jac,
                            );
                        }
                    }
                    model_best = model_best.min(t0.elapsed().as_secs_f64() / inner as f64);
                }
            }
            let best_seconds = samples.iter().copied().fold(f64::INFINITY, f64::min);
            let model_seconds = counts.map(|c| (model_best, c));
            RustResult {
                name: case.name.clone(),
                start: label.clone(),
                seconds: median(samples),
                best_seconds,
                sse: res.as_ref().ok().map(|r| r.sse),
                nfev: res.as_ref().map_or(0, |r| r.n_evals),
                model_seconds,
            }
        })
        .collect()
}

fn run_scipy(spec: &Value) -> Result<Value, String> {
    let dir = std::env::temp_dir().join(format!("specula-fit-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let path = dir.join("cases.json");
    std::fs::write(&path, spec.to_string()).map_err(|e| e.to_string())?;
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/scipy_lm.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(&path)
        .output()
        .map_err(|e| {
            format!("cannot run python3 ({e}); install Python 3 and `pip install scipy`")
        })?;
    let _ = std::fs::remove_dir_all(&dir);
    if !out.status.success() {
        let msg = String::from_utf8_lossy(&out.stderr);
        if out.status.code() == Some(3) {
            return Err(format!("{}  -> run `pip install scipy numpy`", msg.trim()));
        }
        return Err(format!("scipy_lm.py failed: {}", msg.trim()));
    }
    serde_json::from_slice(&out.stdout).map_err(|e| format!("bad output from scipy_lm.py: {e}"))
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
    let rust: Vec<RustResult> = cases.iter().flat_map(|c| run_rust(c, &opts)).collect();

    let spec = json!({
        "settings": {
            "ftol": opts.ftol, "xtol": opts.xtol, "gtol": opts.gtol,
            "max_evals_per_param": MAX_EVALS_PER_PARAM,
            "samples": samples_n(), "min_batch_seconds": MIN_BATCH_SECONDS,
            "reuse_jacobian": std::env::var_os("VS_SCIPY_SEPARATE_JAC").is_none(),
        },
        "cases": cases.iter().map(|c| json!({
            "name": c.name, "model": c.model, "x": c.x, "y": c.y,
            "starts": c.starts,
        })).collect::<Vec<_>>(),
    });
    let rust_only = std::env::var_os("VS_SCIPY_RUST_ONLY").is_some();
    let scipy = if rust_only {
        Err("VS_SCIPY_RUST_ONLY is set".to_string())
    } else {
        run_scipy(&spec)
    };
    let py_results: Vec<Value> = match &scipy {
        Ok(v) => v["results"].as_array().cloned().unwrap_or_default(),
        Err(e) => {
            println!("scipy comparison skipped: {e}");
            if !rust_only {
                println!("(install scipy with `pip install scipy numpy` to compare)");
            }
            println!();
            Vec::new()
        }
    };
    if let Ok(v) = &scipy {
        println!(
            "specula-fit (own MINPACK lmder core) vs scipy {} least_squares(method='lm')",
            v["scipy"].as_str().unwrap_or("?")
        );
        println!(
            "like with like: same data, starts, analytic Jacobians, x_scale='jac', ftol=xtol=gtol={:.2e}; median (and fastest) of {} batches\n",
            opts.ftol,
            samples_n()
        );
    }
    print_table(&rust, &py_results);

    let split: Vec<&RustResult> = rust.iter().filter(|r| r.model_seconds.is_some()).collect();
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
                fmt_time(r.best_seconds),
                fmt_time(t),
                fmt_time(r.best_seconds - t)
            );
        }
    }

    // The BRDF curves against SciPy as called with nothing but the method: what a user
    // who does not write out the model's derivatives gets.
    if scipy.is_ok() && !split.is_empty() {
        let mut spec = spec;
        spec["settings"]["call"] = json!("default");
        match run_scipy(&spec) {
            Ok(v) => {
                let py: Vec<Value> = v["results"].as_array().cloned().unwrap_or_default();
                println!(
                    "\nthe BRDF curves against SciPy as called by default: least_squares(fun, x0, method='lm'),"
                );
                println!(
                    "fun computing the values only (jac='2-point': forward differences, x_scale=1, ftol=xtol=gtol=1e-8);"
                );
                println!(
                    "specula as above (its defaults: the model's analytic gradient, ftol=xtol=gtol={:.2e})\n",
                    opts.ftol
                );
                let curves: Vec<RustResult> = split.into_iter().cloned().collect();
                print_table(&curves, &py);
            }
            Err(e) => println!("\nscipy default-call comparison failed: {e}"),
        }
    }
}

/// Prints one row per Rust result with the SciPy result of the same name and start (if
/// any), then the geometric-mean ratio.
fn print_table(rust: &[RustResult], py_results: &[Value]) {
    println!(
        "{:<14} {:<7} {:>11} {:>5} {:>11} {:>5} {:>8} {:>10} {:>11} {:>11} {:>8}",
        "problem",
        "start",
        "specula",
        "nfev",
        "scipy",
        "nfev",
        "ratio",
        "rel dSSE",
        "specula min",
        "scipy min",
        "ratio min"
    );
    let mut log_sum = 0.0;
    let mut log_sum_best = 0.0;
    let mut count = 0usize;
    for r in rust {
        let py = py_results
            .iter()
            .find(|p| p["name"] == r.name.as_str() && p["start"] == r.start.as_str());
        let (py_t, py_best, py_n, py_sse) = match py {
            Some(p) => (
                p["seconds"].as_f64(),
                p["best_seconds"].as_f64(),
                p["nfev"].as_u64(),
                p["sse"].as_f64(),
            ),
            None => (None, None, None, None),
        };
        let ratio = py_t.map(|t| t / r.seconds);
        let ratio_best = py_best.map(|t| t / r.best_seconds);
        if let (Some(q), Some(qb)) = (ratio, ratio_best) {
            log_sum += q.ln();
            log_sum_best += qb.ln();
            count += 1;
        }
        let dsse = match (r.sse, py_sse) {
            (Some(a), Some(b)) if b != 0.0 => format!("{:10.1e}", ((a - b) / b).abs()),
            _ => format!("{:>10}", "-"),
        };
        println!(
            "{:<14} {:<7} {} {:>5} {} {:>5} {:>8} {} {} {} {:>8}",
            r.name,
            r.start,
            fmt_time(r.seconds),
            r.nfev,
            py_t.map_or(format!("{:>11}", "-"), fmt_time),
            py_n.map_or("-".to_string(), |n| n.to_string()),
            ratio.map_or("-".to_string(), |q| format!("{q:.1}x")),
            dsse,
            fmt_time(r.best_seconds),
            py_best.map_or(format!("{:>11}", "-"), fmt_time),
            ratio_best.map_or("-".to_string(), |q| format!("{q:.1}x")),
        );
        if r.sse.is_none() {
            println!("          (specula-fit did not converge)");
        }
    }
    if count > 0 {
        println!(
            "\ngeometric-mean speed ratio scipy/specula over {count} fits: {:.1}x (fastest batches: {:.1}x)",
            (log_sum / count as f64).exp(),
            (log_sum_best / count as f64).exp()
        );
    }
}
