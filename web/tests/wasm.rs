//! The explorer's in-browser suite (headless Chromium via
//! wasm-bindgen-test-runner, or `wasm-pack test --headless --chrome web`).
#![cfg(target_arch = "wasm32")]

mod common;

use specula_data::{Dataset, Format, Point, Polarization};
use specula_web::{Explorer, Figure1, transfer, work};
use wasm_bindgen::JsCast;
use wasm_bindgen_test::{wasm_bindgen_test, wasm_bindgen_test_configure};
use web_sys::{CanvasRenderingContext2d, HtmlCanvasElement};

wasm_bindgen_test_configure!(run_in_browser);

fn new_canvas(width: u32, height: u32) -> HtmlCanvasElement {
    let document = web_sys::window().unwrap().document().unwrap();
    let canvas: HtmlCanvasElement = document
        .create_element("canvas")
        .unwrap()
        .dyn_into()
        .unwrap();
    canvas.set_width(width);
    canvas.set_height(height);
    canvas
        .set_attribute("style", &format!("width:{width}px;height:{height}px"))
        .unwrap();
    document.body().unwrap().append_child(&canvas).unwrap();
    canvas
}

/// Pixels as RGBA bytes.
fn pixels(canvas: &HtmlCanvasElement) -> Vec<u8> {
    let ctx: CanvasRenderingContext2d = canvas
        .get_context("2d")
        .unwrap()
        .unwrap()
        .dyn_into()
        .unwrap();
    ctx.get_image_data(
        0.0,
        0.0,
        f64::from(canvas.width()),
        f64::from(canvas.height()),
    )
    .unwrap()
    .data()
    .to_vec()
}

/// Pixels whose colour is close to `rgb`.
fn count_near(px: &[u8], rgb: [u8; 3]) -> usize {
    px.chunks_exact(4)
        .filter(|p| p[3] > 0 && (0..3).all(|i| p[i].abs_diff(rgb[i]) < 40))
        .count()
}

/// Distinct colours drawn.
fn colours(px: &[u8]) -> usize {
    let mut set: Vec<u32> = px
        .chunks_exact(4)
        .map(|p| u32::from_be_bytes([0, p[0], p[1], p[2]]))
        .collect();
    set.sort_unstable();
    set.dedup();
    set.len()
}

#[wasm_bindgen_test]
fn demo_chart_draws_axes_and_every_samples_curves() {
    let canvas = new_canvas(640, 400);
    let before = pixels(&canvas);
    assert!(
        before.iter().all(|&b| b == 0),
        "a new canvas is transparent"
    );

    specula_web::draw_demo_chart(&canvas, false).unwrap();

    let after = pixels(&canvas);
    let w = canvas.width() as usize;
    let h = canvas.height() as usize;
    assert_eq!(after.len(), w * h * 4);
    let changed = after.chunks_exact(4).filter(|p| p[3] != 0).count();
    assert_eq!(changed, w * h, "the background covers the whole canvas");
    let white = count_near(&after, [255, 255, 255]);
    let dark = count_near(&after, [0, 0, 0]);
    assert!(white > w * h / 2, "mostly background: {white}");
    assert!(dark > 500, "axes, ticks and labels are drawn: {dark}");
    for (i, c) in specula_web::SAMPLE_COLORS.iter().take(4).enumerate() {
        let n = count_near(&after, [c.0, c.1, c.2]);
        assert!(n > 200, "sample {}#'s curves are drawn: {n} pixels", i + 1);
    }
}

fn small_dataset() -> Dataset {
    common::lobe_scan(&["A1"], Some(0.2), 0, 80, 5)
}

fn parse(name: &str, bytes: &[u8], options: &str) -> Dataset {
    let encoded = work::parse_file(name, bytes, options)
        .unwrap_or_else(|e| panic!("{name}: {:?}", wasm_bindgen::JsValue::from(e)));
    transfer::decode(&encoded).unwrap().0
}

#[wasm_bindgen_test]
fn every_format_parses_in_the_browser() {
    let ds = small_dataset();
    let points: Vec<Point> = ds.points().collect();
    for (name, format) in [
        ("a.csv", Format::Csv),
        ("a.json", Format::Json),
        ("a.txt", Format::Columns),
    ] {
        let mut bytes = Vec::new();
        specula_data::write(&ds, format, &mut bytes).unwrap();
        let back = parse(name, &bytes, "{}");
        assert_eq!(back.points().collect::<Vec<_>>(), points, "{name}");
    }
    // Zemax: one sample, one analyzer, gridded about the specular direction.
    let s_only = ds.subset(&ds.select(&specula_data::Selection {
        polarization: Some(Polarization::S),
        ..Default::default()
    }));
    let mut bsdf = Vec::new();
    specula_data::write(&s_only, Format::ZemaxBsdf, &mut bsdf).unwrap();
    let back = parse("a.bsdf", &bsdf, "{}");
    assert!(back.len() >= s_only.len(), "{} points", back.len());
    // ASTM E1392 (read only), and a column file with a user mapping in radians.
    let astm = "ANGLE_UNITS deg\nWAVELENGTH 1550\nPOLARIZATION s\nSAMPLE 2#\nVARS theta_i,phi_i,theta_s,phi_s,BRDF\n30,0,30,180,0.9\n30,0,40,180,0.3\n";
    let back = parse("a.astm", astm.as_bytes(), "{}");
    assert_eq!(back.len(), 2);
    assert_eq!(back.point(1).brdf, 0.3);
    let cols = "# my instrument\n0.5 0.2 1.0\n0.6 0.1 1.0\n";
    let back = parse(
        "m.dat",
        cols.as_bytes(),
        r#"{"columns":"theta_r=1,brdf=2","angle_unit":"rad","theta_i_deg":30,"lambda_nm":1310,"polarization":"p","sample":"X"}"#,
    );
    assert_eq!(back.len(), 2);
    let p = back.point(0);
    assert!((p.theta_r_deg - 0.5f64.to_degrees()).abs() < 1e-12);
    assert_eq!(
        (p.lambda_nm, p.polarization, p.theta_i_deg),
        (1310.0, Polarization::P, 30.0)
    );
    assert_eq!(back.samples()[0].id, "X");
}

#[wasm_bindgen_test]
fn a_malformed_file_is_refused_with_its_location() {
    let bad = "sample,theta_i_deg,phi_i_deg,theta_r_deg,phi_r_deg,lambda_nm,polarization,brdf_sr\nA,30,0,10,180,1550,s,0.5\nA,30,0,abc,180,1550,s,0.5\n";
    let err = work::parse_file("bad.csv", bad.as_bytes(), "{}").unwrap_err();
    let msg = js_sys::Error::from(wasm_bindgen::JsValue::from(err))
        .message()
        .as_string()
        .unwrap();
    // file:line:column, the field and what is wrong.
    assert!(msg.starts_with("bad.csv:3:4:"), "{msg}");
    assert!(msg.contains("theta_r_deg") && msg.contains("abc"), "{msg}");
}

/// The fitter's `exp` and `ln` in the browser are specula-brdf's table-driven ones (not
/// libm's fdlibm port), and agree with fdlibm's — an independent implementation, within
/// 1 ulp of the truth — to 2 ulp over the range the fits use and beyond.
#[wasm_bindgen_test]
fn the_browsers_exp_and_ln_are_the_tabled_ones_within_2_ulp_of_fdlibm() {
    use specula_brdf::elementary::{exp, exp_tabled, ln, ln_tabled};
    let ulps = |got: f64, want: f64| {
        if got == want {
            return 0.0;
        }
        (got - want).abs() / (f64::from_bits(want.abs().to_bits() + 1) - want.abs())
    };
    let mut worst = (0.0f64, 0.0f64);
    for i in 0..200_000 {
        let u = (i as f64 + 0.5) / 200_000.0;
        let x = (u - 0.5) * 1400.0;
        assert_eq!(exp(x).to_bits(), exp_tabled(x).to_bits());
        if x.exp().is_normal() {
            worst.0 = worst.0.max(ulps(exp(x), x.exp()));
        }
        let y = (u * 1400.0 - 700.0).exp();
        assert_eq!(ln(y).to_bits(), ln_tabled(y).to_bits());
        worst.1 = worst.1.max(ulps(ln(y), y.ln()));
        let near_one = 0.9 + 0.2 * u;
        worst.1 = worst.1.max(ulps(ln(near_one), near_one.ln()));
    }
    assert!(
        worst.0 <= 2.0 && worst.1 <= 2.0,
        "worst exp, ln: {worst:?} ulp"
    );
    assert_eq!(exp(1.0), std::f64::consts::E);
    assert_eq!(ln(10.0), std::f64::consts::LN_10);
}

#[wasm_bindgen_test]
fn the_demo_4s_fit_equals_the_native_one() {
    let reference: serde_json::Value =
        serde_json::from_str(include_str!("data/demo-4s-fit.json")).unwrap();
    let mut ex = Explorer::new();
    let h = ex.add("demo", Figure1::default().dataset().unwrap(), String::new());
    let curves = ex
        .curves_json(
            h,
            r#"{"samples":["4#"],"pols":["s"],"lambda_nm":1550,"theta_i_deg":30}"#,
        )
        .unwrap();
    let out = work::fit_batch(&curves, r#"{"models":["beckmann"]}"#).unwrap();
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let sse = v["fits"][0]["report"]["sse"].as_f64().unwrap();
    let want = reference["sse"].as_f64().unwrap();
    assert!(
        ((sse - want) / want).abs() <= 1e-9,
        "wasm SSE {sse}, native {want}"
    );
    // And the page's instance takes the worker's fits back.
    ex.set_fits(h, &serde_json::to_string(&v["fits"]).unwrap())
        .unwrap();
}

#[wasm_bindgen_test]
fn every_view_draws_into_a_canvas() {
    let mut ex = Explorer::new();
    let mut cfg = specula_demo::DemoConfig::default();
    cfg.plan.wavelengths_nm = specula_protocol::Steps::List(vec![1500.0, 1550.0, 1600.0]);
    cfg.plan.theta_i_deg = specula_protocol::Steps::List(vec![20.0, 30.0]);
    let h = ex.add("demo", specula_demo::generate(&cfg).unwrap(), String::new());
    let curves = ex
        .curves_json(h, r#"{"samples":["2#"],"pols":["s"],"theta_i_deg":30}"#)
        .unwrap();
    let out: serde_json::Value = serde_json::from_str(
        &work::fit_batch(&curves, r#"{"models":["beckmann","paper-exp"]}"#).unwrap(),
    )
    .unwrap();
    ex.set_fits(h, &out["fits"].to_string()).unwrap();
    for kind in ["curves", "map", "family", "fit", "spectra", "polar"] {
        let canvas = new_canvas(600, 380);
        let view = format!(
            r#"{{"kind":"{kind}","dataset":{h},"samples":["2#"],"pols":["s"],"lambda_nm":1550,"theta_i_deg":30,"param":"m"}}"#
        );
        let drawn: serde_json::Value =
            serde_json::from_str(&ex.draw(&canvas, &view).unwrap()).unwrap();
        assert!(drawn["points"].as_u64().unwrap() > 2, "{kind}: {drawn}");
        let px = pixels(&canvas);
        assert!(colours(&px) > 8, "{kind} is not blank");
        assert!(
            count_near(&px, [0x1b, 0x1b, 0x1b]) > 300,
            "{kind} has axes and labels"
        );
        let svg = ex.svg(&view, 600, 380).unwrap();
        assert!(svg.starts_with("<svg") && svg.len() > 2000, "{kind} SVG");
    }
    // A model drawn from slider values changes the curves view.
    let start = work::start_params(
        &serde_json::to_string(&serde_json::from_str::<serde_json::Value>(&curves).unwrap()[1])
            .unwrap(),
        r#"{"models":["beckmann"]}"#,
    )
    .unwrap();
    let canvas = new_canvas(600, 380);
    let base =
        format!(r#""dataset":{h},"samples":["2#"],"pols":["s"],"lambda_nm":1550,"theta_i_deg":30"#);
    ex.draw(&canvas, &format!("{{\"kind\":\"curves\",{base}}}"))
        .unwrap();
    let without = pixels(&canvas);
    ex.set_slider_model(h, "2#", "s", 1550.0, 30.0, &start, "the beckmann start")
        .unwrap();
    ex.draw(&canvas, &format!("{{\"kind\":\"curves\",{base}}}"))
        .unwrap();
    let with = pixels(&canvas);
    assert_ne!(without, with, "the slider model is drawn");
    // The hover read-out names a drawn point somewhere on the chart, and nothing far away.
    let hit = (0..150)
        .flat_map(|i| (0..95).map(move |j| (f64::from(i) * 4.0, f64::from(j) * 4.0)))
        .find_map(|(x, y)| ex.hover(x, y));
    let hit = hit.expect("some drawn point is under the pointer somewhere");
    assert!(hit.contains("θr = ") && hit.contains("BRDF = "), "{hit}");
    assert_eq!(ex.hover(-500.0, -500.0), None);
}
