//! The NIST StRD certification in the browser (wasm32, headless Chromium):
//! same parser, models and tolerances as the native test.
#![cfg(target_arch = "wasm32")]

mod common;

use common::nist;
use wasm_bindgen_test::{console_log, wasm_bindgen_test, wasm_bindgen_test_configure};

wasm_bindgen_test_configure!(run_in_browser);

fn certify_both_starts(name: &str) {
    let p = nist::problem(name);
    let opts = specula_fit::FitOptions::default();
    for start in 0..2 {
        let c = nist::certify(&p, start, &opts).unwrap_or_else(|e| panic!("{name}: {e}"));
        console_log!(
            "wasm {name} start {}: LRE(b) {:.2} LRE(sd) {:.2} LRE(SSE) {:.2} (single start)",
            start + 1,
            c.min_lre_params,
            c.min_lre_sd,
            c.lre_sse
        );
        assert!(
            c.min_lre_params >= 6.0,
            "{name} start {}: params",
            start + 1
        );
        assert!(c.min_lre_sd >= 3.0, "{name} start {}: stderr", start + 1);
        assert!(c.lre_sse >= 6.0, "{name} start {}: SSE", start + 1);
    }
}

macro_rules! certify {
    ($($test:ident => $name:literal),* $(,)?) => {
        $(
            #[wasm_bindgen_test]
            fn $test() {
                certify_both_starts($name);
            }
        )*
    };
}

certify! {
    misra1a => "Misra1a",
    chwirut1 => "Chwirut1",
    lanczos3 => "Lanczos3",
    gauss1 => "Gauss1",
    gauss2 => "Gauss2",
    danwood => "DanWood",
    misra1b => "Misra1b",
    kirby2 => "Kirby2",
    hahn1 => "Hahn1",
    nelson => "Nelson",
    mgh17 => "MGH17",
    lanczos1 => "Lanczos1",
    lanczos2 => "Lanczos2",
    misra1d => "Misra1d",
    roszman1 => "Roszman1",
    enso => "ENSO",
    eckerle4 => "Eckerle4",
    rat42 => "Rat42",
    boxbod => "BoxBOD",
}

#[wasm_bindgen_test]
fn central_differences_in_the_browser() {
    let opts = specula_fit::FitOptions {
        jacobian: specula_fit::JacobianMode::Central,
        ..Default::default()
    };
    for name in ["Misra1a", "Eckerle4", "MGH17", "Rat42", "BoxBOD"] {
        let p = nist::problem(name);
        for start in 0..2 {
            let c = nist::certify(&p, start, &opts).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(c.passes(), "{name} start {}", start + 1);
        }
    }
}
