//! The native side of the explorer's speed targets (issue #7), measured through the very
//! entry point the page's workers call in wasm (`work::fit_batch_encoded_native`, the code
//! of `fit_batch_encoded`, with the curves as the page encodes them): one in-plane fit of
//! the demo 4# s curve (θi = 30°, 1550 nm, Beckmann,
//! paper model, log residuals, σ-weighted), and "Compare all" — every curve of the demo at
//! θi = 30° (4 samples × 2 analyzers × 241 λ) with Beckmann and the paper's exponential —
//! on one core (each of the page's workers is one core). The browser side is
//! `tests/bench/explorer.mjs`; `cargo xtask bench` runs both.

use std::time::{Duration, Instant};

use specula_web::explorer::CurveSelection;
use specula_web::{Explorer, work};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let mut cfg = specula_demo::DemoConfig::default();
    cfg.plan.theta_i_deg = specula_protocol::Steps::List(vec![30.0]);
    let mut ex = Explorer::new();
    let h = ex.add(
        "demo",
        specula_demo::generate(&cfg).expect("demo"),
        String::new(),
    );
    let one = |samples: Vec<String>, pols: Vec<String>, lambda_nm| CurveSelection {
        samples,
        pols,
        lambda_nm,
        theta_i_deg: Some(30.0),
    };
    let curve = ex
        .curves_of(h, &one(vec!["4#".into()], vec!["s".into()], Some(1550.0)))
        .expect("curve");
    // As the page hands the Fit button's curve to a worker: encoded, not JSON.
    let curve = specula_web::transfer::encode_curves(&curve);
    let beckmann = r#"{"models":["beckmann"]}"#;
    // Warm up as the browser side does (there, for V8 to finish optimising the hot
    // functions; here, caches and branch predictors), then time fits for 3 s in six
    // windows of 0.5 s: the median of all, and the quietest window's median, as
    // tests/bench/explorer.mjs reports the wasm side.
    let fit_ms = || {
        let t = Instant::now();
        work::fit_batch_encoded_native(&curve, beckmann).expect("fit");
        t.elapsed().as_secs_f64() * 1e3
    };
    let until = Instant::now() + Duration::from_secs(1);
    while Instant::now() < until {
        fit_ms();
    }
    let mut all = Vec::new();
    let mut windows = Vec::new();
    for _ in 0..6 {
        let end = Instant::now() + Duration::from_millis(500);
        let mut w = Vec::new();
        while Instant::now() < end {
            w.push(fit_ms());
        }
        all.extend_from_slice(&w);
        windows.push(median(w));
    }
    println!(
        "explorer/one in-plane fit (demo 4# s, Beckmann): median {:.3} ms, quietest 0.5 s window {:.3} ms",
        median(all),
        windows.iter().copied().fold(f64::INFINITY, f64::min)
    );

    let all = ex.curves_of(h, &one(vec![], vec![], None)).expect("curves");
    let n = all.len();
    // As the page hands a batch to a worker: the curves as columns.
    let all = specula_web::transfer::encode_curves(&all);
    let pair = r#"{"models":["beckmann","paper-exp"]}"#;
    let times: Vec<f64> = (0..3)
        .map(|_| {
            let t = Instant::now();
            work::fit_batch_encoded_native(&all, pair).expect("fit");
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    println!(
        "explorer/compare all at θi = 30° ({n} curves × 2 models, one core): median {:.0} ms",
        median(times)
    );

    // Opening a dropped MERL file (issue #18: ≤ 1.5 s in the page): the worker's
    // `parse_file_with_progress` path, natively — read the 34 992 012-byte grid and slice
    // it into the in-plane curves the charts show. The file is synthetic (a constant
    // 0.1 sr⁻¹ grid; no real MERL file is on this machine).
    let grid = specula_data::merl::MerlGrid::from_fn(|_, _| Some(0.1));
    let mut merl = Vec::new();
    specula_data::merl::write_merl(&grid, &mut merl).expect("write");
    let times: Vec<f64> = (0..5)
        .map(|_| {
            let t = Instant::now();
            work::parse_with("synthetic.binary", &merl, "", &mut |_| {}).expect("merl");
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    println!(
        "explorer/open a MERL file (35 MB, 45 in-plane curves): median {:.0} ms",
        median(times)
    );
}
