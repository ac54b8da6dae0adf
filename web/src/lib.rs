//! The Specula explorer's wasm module: a thin shell that computes with the
//! workspace crates (`specula-demo` for the embedded demo data, on
//! `specula-brdf`) and draws with plotters on an HTML canvas.
//!
//! Architecture invariant: no physics here. Every number drawn comes from
//! `specula-brdf` (and, with the fitting views, `specula-fit`); this crate only
//! turns them into pixels and JS values.

mod chart;

pub use chart::{Curve, Figure1, SAMPLE_COLORS, draw_log_brdf_chart, figure1_curves};

use plotters::prelude::*;
use plotters_canvas::CanvasBackend;
use wasm_bindgen::prelude::*;
use web_sys::HtmlCanvasElement;

/// Runs once when the module is instantiated: panics become console errors
/// with a message instead of `unreachable`.
#[wasm_bindgen(start)]
pub fn start() {
    console_error_panic_hook::set_once();
}

/// Sizes the canvas backing store to its CSS size × devicePixelRatio, so the
/// chart is crisp on high-DPI screens, and returns that ratio.
fn fit_backing_store(canvas: &HtmlCanvasElement) -> f64 {
    let dpr = web_sys::window()
        .map(|w| w.device_pixel_ratio())
        .filter(|r| r.is_finite() && *r > 0.0)
        .unwrap_or(1.0);
    let css_w = f64::from(canvas.client_width().max(0));
    let css_h = f64::from(canvas.client_height().max(0));
    // A canvas not yet laid out (or detached) keeps its attribute size.
    if css_w > 0.0 && css_h > 0.0 {
        canvas.set_width((css_w * dpr).round() as u32);
        canvas.set_height((css_h * dpr).round() as u32);
        dpr
    } else {
        1.0
    }
}

/// Draws the demo chart — log BRDF^s and BRDF^p against θr for the four
/// demo samples at θi = 30°, 1550 nm, the paper's Fig. 1 — into `canvas`.
/// The data are generated here, in wasm, by the demo generator.
#[wasm_bindgen]
pub fn draw_demo_chart(canvas: &HtmlCanvasElement) -> Result<(), JsError> {
    let scale = fit_backing_store(canvas);
    let fig = Figure1::default();
    let ds = fig.dataset().map_err(|e| JsError::new(&e))?;
    let curves = figure1_curves(&ds, &fig);
    let backend = CanvasBackend::with_canvas_object(canvas.clone())
        .ok_or_else(|| JsError::new("the canvas has no 2D context"))?;
    let root = backend.into_drawing_area();
    draw_log_brdf_chart(&root, &fig.title(), &curves, scale).map_err(|e| JsError::new(&e))?;
    root.present().map_err(|e| JsError::new(&e.to_string()))
}
