//! The explorer's in-browser suite (headless Chromium via
//! wasm-bindgen-test-runner, or `wasm-pack test --headless --chrome web`).
#![cfg(target_arch = "wasm32")]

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

#[wasm_bindgen_test]
fn demo_chart_draws_axes_and_every_samples_curves() {
    let canvas = new_canvas(640, 400);
    let before = pixels(&canvas);
    assert!(
        before.iter().all(|&b| b == 0),
        "a new canvas is transparent"
    );

    specula_web::draw_demo_chart(&canvas).unwrap();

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
    for (i, c) in specula_web::SAMPLE_COLORS.iter().enumerate() {
        let n = count_near(&after, [c.0, c.1, c.2]);
        assert!(n > 200, "sample {}#'s curves are drawn: {n} pixels", i + 1);
    }
}
