//! The reference the browser suite compares against: the native fit of the demo 4# s curve
//! (θi = 30°, 1550 nm, the paper's Beckmann model, log residuals, σ-weighted), through the
//! same entry points the page uses. `tests/data/demo-4s-fit.json` holds the native SSE and
//! parameters; this test recomputes them natively and checks the file, the browser suite
//! checks wasm against the file — so wasm equals native to 1e-9 relative.
//!
//! After a change to the solver or the model, regenerate the file with
//! `SPECULA_BLESS=1 cargo test -p specula-web --test reference`.
#![cfg(not(target_arch = "wasm32"))]

use specula_web::{Explorer, Figure1, work};

fn native_fit() -> serde_json::Value {
    let ds = Figure1::default().dataset().unwrap();
    let mut ex = Explorer::new();
    let h = ex.add("demo", ds, String::new());
    let sel = specula_web::explorer::CurveSelection {
        samples: vec!["4#".into()],
        pols: vec!["s".into()],
        lambda_nm: Some(1550.0),
        theta_i_deg: Some(30.0),
    };
    let curves = ex.curves_of(h, &sel).unwrap();
    assert_eq!(curves.len(), 1);
    let out = work::fit_batch_native(
        &serde_json::to_string(&curves).unwrap(),
        r#"{"models":["beckmann"]}"#,
    )
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let fit = &v["fits"][0];
    serde_json::json!({
        "curve": "demo 4# s, θi 30°, 1550 nm; beckmann, paper normalization, real n, log residuals, σ-weighted",
        "sse": fit["report"]["sse"],
        "values": fit["report"]["params"].as_array().unwrap().iter().map(|p| p["value"].clone()).collect::<Vec<_>>(),
    })
}

#[test]
fn the_browser_reference_is_the_native_fit() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/demo-4s-fit.json");
    let now = native_fit();
    if std::env::var_os("SPECULA_BLESS").is_some() {
        std::fs::write(path, serde_json::to_string_pretty(&now).unwrap() + "\n").unwrap();
    }
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let rel = |a: f64, b: f64| ((a - b) / b).abs();
    let (a, b) = (now["sse"].as_f64().unwrap(), file["sse"].as_f64().unwrap());
    assert!(
        rel(a, b) <= 1e-9,
        "native SSE {a} vs reference {b}: regenerate with SPECULA_BLESS=1"
    );
    for (x, y) in now["values"]
        .as_array()
        .unwrap()
        .iter()
        .zip(file["values"].as_array().unwrap())
    {
        let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
        assert!(rel(x, y) <= 1e-6, "native parameter {x} vs reference {y}");
    }
}
