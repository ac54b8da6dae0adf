//! specula-fit vs `scipy.optimize.least_squares(method='lm')`.
//!
//! Fits a fixed set of curves (the 18 NIST StRD problems from both starts)
//! with specula-fit, timing each (median of `SAMPLES` batches), writes the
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
//! Run: `cargo bench -p specula-fit --bench vs_scipy`.

#[path = "../tests/common/mod.rs"]
mod common;

use std::process::Command;
use std::time::Instant;

use common::nist;
use serde_json::{Value, json};
use specula_fit::{FitOptions, Model, Parameter, fit};

const SAMPLES: usize = 15;
const MIN_BATCH_SECONDS: f64 = 0.01;
const MAX_EVALS_PER_PARAM: usize = 1000;

/// `f(x_row, params, grad) -> value`, writing `∂f/∂p` into `grad`.
type ModelFn = fn(&[f64], &[f64], &mut [f64]) -> f64;

/// One benchmark problem.
struct Case {
    /// Display name.
    name: String,
    /// Key of the model in `scipy_lm.py`'s `MODELS`.
    model: String,
    /// Rust model (value + analytic gradient).
    f: ModelFn,
    /// Predictors, one row per point.
    x: Vec<Vec<f64>>,
    /// Response (already transformed if the model is for a transform).
    y: Vec<f64>,
    /// Labelled starting points.
    starts: Vec<(String, Vec<f64>)>,
}

/// The benchmark set. BRDF curves go here (one `Case` each).
fn cases() -> Vec<Case> {
    nist::all()
        .into_iter()
        .map(|p| Case {
            model: p.name.clone(),
            f: nist::model_fn(&p.name),
            y: p.y.iter().map(|&y| nist::response(&p.name, y)).collect(),
            x: p.x.clone(),
            starts: vec![
                ("start 1".to_string(), p.starts[0].clone()),
                ("start 2".to_string(), p.starts[1].clone()),
            ],
            name: p.name,
        })
        .collect()
}

struct CaseModel<'a>(&'a Case);

impl Model for CaseModel<'_> {
    fn n_params(&self) -> usize {
        self.0.starts[0].1.len()
    }
    fn n_points(&self) -> usize {
        self.0.y.len()
    }
    fn residuals(&self, p: &[f64], out: &mut [f64]) {
        let mut g = [0.0; 32];
        let n = self.n_params();
        for ((o, x), &y) in out.iter_mut().zip(&self.0.x).zip(&self.0.y) {
            *o = (self.0.f)(x, p, &mut g[..n]) - y;
        }
    }
    fn jacobian(&self, p: &[f64], out: &mut [f64]) -> bool {
        let n = self.n_params();
        for (row, x) in out.chunks_exact_mut(n).zip(&self.0.x) {
            (self.0.f)(x, p, row);
        }
        true
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

struct RustResult {
    name: String,
    start: String,
    seconds: f64,
    sse: Option<f64>,
    nfev: usize,
}

fn run_rust(case: &Case, opts: &FitOptions) -> Vec<RustResult> {
    let model = CaseModel(case);
    case.starts
        .iter()
        .map(|(label, start)| {
            let params: Vec<Parameter> = start
                .iter()
                .enumerate()
                .map(|(i, &v)| Parameter::new(format!("b{}", i + 1), v))
                .collect();
            let once = || fit(&model, &params, None, opts);
            let t0 = Instant::now();
            let mut res = once();
            let t1 = t0.elapsed().as_secs_f64();
            let inner = ((MIN_BATCH_SECONDS / t1.max(1e-9)) as usize).max(1);
            let mut samples = Vec::with_capacity(SAMPLES);
            for _ in 0..SAMPLES {
                let t0 = Instant::now();
                for _ in 0..inner {
                    res = std::hint::black_box(once());
                }
                samples.push(t0.elapsed().as_secs_f64() / inner as f64);
            }
            RustResult {
                name: case.name.clone(),
                start: label.clone(),
                seconds: median(samples),
                sse: res.as_ref().ok().map(|r| r.sse),
                nfev: res.as_ref().map_or(0, |r| r.n_evals),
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
    // `cargo bench` passes `--bench`; ignore arguments.
    let opts = FitOptions::default();
    let cases = cases();
    let rust: Vec<RustResult> = cases.iter().flat_map(|c| run_rust(c, &opts)).collect();

    let spec = json!({
        "settings": {
            "ftol": opts.ftol, "xtol": opts.xtol, "gtol": opts.gtol,
            "max_evals_per_param": MAX_EVALS_PER_PARAM,
            "samples": SAMPLES, "min_batch_seconds": MIN_BATCH_SECONDS,
        },
        "cases": cases.iter().map(|c| json!({
            "name": c.name, "model": c.model, "x": c.x, "y": c.y,
            "starts": c.starts,
        })).collect::<Vec<_>>(),
    });
    let scipy = run_scipy(&spec);
    let py_results: Vec<Value> = match &scipy {
        Ok(v) => v["results"].as_array().cloned().unwrap_or_default(),
        Err(e) => {
            println!("scipy comparison skipped: {e}");
            println!("(install scipy with `pip install scipy numpy` to compare)\n");
            Vec::new()
        }
    };
    if let Ok(v) = &scipy {
        println!(
            "specula-fit (levenberg-marquardt crate, MINPACK lmder port) vs scipy {} least_squares(method='lm')",
            v["scipy"].as_str().unwrap_or("?")
        );
        println!(
            "same data, starts, analytic Jacobians, x_scale='jac', ftol=xtol=gtol={:.2e}; median of {SAMPLES} batches\n",
            opts.ftol
        );
    }
    println!(
        "{:<9} {:<7} {:>11} {:>5} {:>11} {:>5} {:>8} {:>10}",
        "problem", "start", "specula", "nfev", "scipy", "nfev", "ratio", "rel dSSE"
    );
    let mut log_sum = 0.0;
    let mut count = 0usize;
    for r in &rust {
        let py = py_results
            .iter()
            .find(|p| p["name"] == r.name.as_str() && p["start"] == r.start.as_str());
        let (py_t, py_n, py_sse) = match py {
            Some(p) => (p["seconds"].as_f64(), p["nfev"].as_u64(), p["sse"].as_f64()),
            None => (None, None, None),
        };
        let ratio = py_t.map(|t| t / r.seconds);
        if let Some(q) = ratio {
            log_sum += q.ln();
            count += 1;
        }
        let dsse = match (r.sse, py_sse) {
            (Some(a), Some(b)) if b != 0.0 => format!("{:10.1e}", ((a - b) / b).abs()),
            _ => format!("{:>10}", "-"),
        };
        println!(
            "{:<9} {:<7} {} {:>5} {} {:>5} {:>8} {}",
            r.name,
            r.start,
            fmt_time(r.seconds),
            r.nfev,
            py_t.map_or(format!("{:>11}", "-"), fmt_time),
            py_n.map_or("-".to_string(), |n| n.to_string()),
            ratio.map_or("-".to_string(), |q| format!("{q:.1}x")),
            dsse
        );
        if r.sse.is_none() {
            println!("          (specula-fit did not converge)");
        }
    }
    if count > 0 {
        println!(
            "\ngeometric-mean speed ratio scipy/specula over {count} fits: {:.1}x",
            (log_sum / count as f64).exp()
        );
    }
}
