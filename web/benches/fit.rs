//! The native side of the explorer's speed targets (issue #7), measured through the very
//! entry points the page's workers call (`work::fit_batch_native`, the code `fit_batch`
//! runs in wasm): one in-plane fit of the demo 4# s curve (θi = 30°, 1550 nm, Beckmann,
//! paper model, log residuals, σ-weighted), and "Compare all" — every curve of the demo at
//! θi = 30° (4 samples × 2 analyzers × 241 λ) with Beckmann and the paper's exponential —
//! on one core (each of the page's workers is one core). The browser side is
//! `tests/bench/explorer.mjs`; `cargo xtask bench` runs both.

use std::time::Instant;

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
    let curve = serde_json::to_string(&curve).expect("json");
    let beckmann = r#"{"models":["beckmann"]}"#;
    // Warm up as the browser side does (there, for V8 to finish optimising the hot
    // functions; here, caches and branch predictors), then time 200 fits.
    let until = Instant::now() + std::time::Duration::from_secs(1);
    while Instant::now() < until {
        work::fit_batch_native(&curve, beckmann).expect("fit");
    }
    let times: Vec<f64> = (0..200)
        .map(|_| {
            let t = Instant::now();
            work::fit_batch_native(&curve, beckmann).expect("fit");
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    println!(
        "explorer/one in-plane fit (demo 4# s, Beckmann): median {:.3} ms",
        median(times)
    );

    let all = ex.curves_of(h, &one(vec![], vec![], None)).expect("curves");
    let n = all.len();
    let all = serde_json::to_string(&all).expect("json");
    let pair = r#"{"models":["beckmann","paper-exp"]}"#;
    let times: Vec<f64> = (0..3)
        .map(|_| {
            let t = Instant::now();
            work::fit_batch_native(&all, pair).expect("fit");
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    println!(
        "explorer/compare all at θi = 30° ({n} curves × 2 models, one core): median {:.0} ms",
        median(times)
    );
}
