//! The page's state: the open datasets, the fits shown, and what was last drawn (for the
//! hover read-out). Views are described by JSON from the page ([`PageView`]: a
//! specula-figures [`View`], the dataset and the theme), assembled by specula-figures and
//! drawn by specula-charts.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters_canvas::CanvasBackend;
use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use specula_analysis::{CurveData, CurveFit};
use specula_brdf::{Model, ModelParams, Polarization};
use specula_charts::scenes::nearest;
use specula_charts::{Hover, Theme, draw_chart, nearest_hover};
use specula_data::{Dataset, Selection};
use specula_figures::{Data, ExtraModel, Overlay, resolve_pols, resolve_samples};
pub use specula_figures::{Drawn, View};
use wasm_bindgen::prelude::*;
use web_sys::HtmlCanvasElement;

use crate::{fit_backing_store, js_error};

/// One drawing the page asks for, as JSON: the figure (a [`View`], tagged by `kind`, its
/// fields beside the tag), the dataset it is drawn from, the theme, and another open
/// dataset whose curves of the same samples, analyzers, λ and θi are drawn as markers over
/// these (curves and polar views: comparing datasets).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PageView {
    /// Dataset handle.
    #[serde(default)]
    pub dataset: u32,
    /// Dark theme.
    #[serde(default)]
    pub dark: bool,
    #[serde(default)]
    pub overlay: Option<u32>,
    #[serde(flatten)]
    pub view: View,
}

impl PageView {
    /// The view `kind` (`curves`, `map`, …) of dataset `dataset` with every default.
    ///
    /// # Errors
    /// An unknown kind.
    pub fn of_kind(kind: &str, dataset: u32) -> Result<Self, String> {
        Ok(PageView {
            dataset,
            dark: false,
            overlay: None,
            view: View::of_kind(kind)?,
        })
    }
}

/// The model of the parameter sliders, and the one curve it belongs to (in dataset
/// `handle`): it is drawn over that curve only, labelled as the sliders' model.
#[derive(Debug, Clone)]
struct SliderModel {
    handle: u32,
    model: ExtraModel,
}

/// A dataset's summary for the page's controls.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub handle: u32,
    pub name: String,
    pub points: usize,
    pub curves: usize,
    pub samples: Vec<specula_data::Sample>,
    pub polarizations: Vec<&'static str>,
    pub wavelengths_nm: Vec<f64>,
    pub theta_i_deg: Vec<f64>,
    pub has_sigma: bool,
    /// The reader's warnings, summarized ("" when none).
    pub warnings: String,
}

#[derive(Debug)]
struct Entry {
    handle: u32,
    name: String,
    ds: Dataset,
    warnings: String,
    /// Fits of this dataset's curves (the last batch the page ran).
    fits: Vec<CurveFit>,
    /// A MERL file's grid (the 4-D source of its hemisphere view and material fit).
    grid: Option<specula_data::merl::MerlGrid>,
    /// The last material fit of this dataset.
    material: Option<MaterialKept>,
    /// The points of the last material fit asked for, as a dataset (their export).
    material_points: Option<Dataset>,
}

/// A batch of fits being gathered from the workers, part by part, so that no step on the
/// page's thread handles the whole batch as JSON at once.
#[derive(Debug, Default)]
struct Batch {
    handle: u32,
    /// The selected curves, handed out in chunks.
    curves: Vec<CurveData>,
    fits: Vec<CurveFit>,
    failures: Vec<crate::work::FitFailure>,
    comparison: Vec<specula_analysis::CurveComparison>,
    models: Vec<String>,
    filter: specula_analysis::PointFilter,
    filtered: Vec<specula_analysis::FilterCounts>,
}

/// One part of a batch as a worker returns it (`work::fit_batch`).
#[derive(Deserialize)]
struct BatchPart {
    fits: Vec<CurveFit>,
    failures: Vec<crate::work::FitFailure>,
    comparison: Vec<specula_analysis::CurveComparison>,
    models: Vec<String>,
    #[serde(default)]
    filter: specula_analysis::PointFilter,
    #[serde(default)]
    filtered: Vec<specula_analysis::FilterCounts>,
}

/// A fit's statistics in one line, each named for what it is: the weighted χ² and
/// χ²/(N − k) of a weighted fit; the SSE and RMSE of the log (ln f) or linear (sr⁻¹)
/// residuals of an unweighted one.
pub fn stats_line(f: &CurveFit) -> String {
    use specula_analysis::ResidualScale;
    use specula_charts::fmt_value as v;
    let r = &f.report;
    let what = match f.scale {
        ResidualScale::Log => "ln f_model − ln f",
        ResidualScale::Linear => "f_model − f",
    };
    let head = if f.weighted {
        format!(
            "χ² = Σ(r/σ)² {} · χ²/(N − k) {} · RMS r/σ {}",
            v(r.sse),
            v(r.reduced_chi_square),
            v(r.rmse)
        )
    } else {
        let unit = match f.scale {
            ResidualScale::Log => "",
            ResidualScale::Linear => " sr⁻¹",
        };
        format!("SSE {} · RMSE {}{unit}", v(r.sse), v(r.rmse))
    };
    format!(
        "{head} (residuals r = {what}) · AIC {} · BIC {} · {} points",
        v(r.aic),
        v(r.bic),
        f.n_used
    )
}

/// A fit as the page shows it: the fit's JSON with `search_text` (the line on how its
/// search went), `stats_text` ([`stats_line`]) and `flags` (parameter name → the kinds of
/// the warnings that name it, such as `at_bound`).
fn fit_shown(f: &CurveFit) -> FitShown<'_> {
    let mut flags: BTreeMap<&str, Vec<specula_analysis::WarningKind>> = BTreeMap::new();
    for w in &f.warnings {
        for p in &w.params {
            let list = flags.entry(p.as_str()).or_default();
            if !list.contains(&w.kind) {
                list.push(w.kind);
            }
        }
    }
    FitShown {
        fit: f,
        search_text: crate::work::search_line(&f.search),
        stats_text: stats_line(f),
        flags,
    }
}

/// A fit as the fit panel shows it: the fit's own fields and the lines worded here.
#[derive(Debug, Serialize)]
struct FitShown<'a> {
    #[serde(flatten)]
    fit: &'a CurveFit,
    /// The line on its search ([`crate::work::search_line`]).
    search_text: Option<String>,
    /// Its statistics, named ([`stats_line`]).
    stats_text: String,
    /// The warnings' kinds per parameter.
    flags: BTreeMap<&'a str, Vec<specula_analysis::WarningKind>>,
}

/// The fits and failures of a batch gathered so far ([`Explorer::batch_add`]).
#[derive(Debug, Serialize)]
struct BatchCounts {
    fits: usize,
    failures: usize,
}

/// A batch's summaries without the per-curve rows ([`Explorer::batch_end`]).
#[derive(Debug, Serialize)]
struct ComparisonShown<'a> {
    models: &'a [String],
    groups: &'a [specula_analysis::GroupSummary],
    samples: &'a [specula_analysis::GroupSummary],
    n_curves: usize,
    n_done: usize,
    n_total: usize,
    cancelled: bool,
    /// [`specula_analysis::Comparison::table`].
    table: String,
}

/// What [`Explorer::batch_end`] answers.
#[derive(Debug, Serialize)]
struct BatchEnd<'a> {
    /// Every fit, when there are at most `detail_up_to`.
    fits: Option<Vec<FitShown<'a>>>,
    first: Option<FitShown<'a>>,
    /// What the point filter dropped, a line.
    filtered: Option<String>,
    /// How many fits carry warnings, a line.
    warned: Option<String>,
    n_fits: usize,
    failure_groups: Vec<specula_analysis::FailureGroup>,
    n_failures: usize,
    /// `None` for a one-curve batch.
    comparison: Option<ComparisonShown<'a>>,
}

/// How many of `fits` carry warnings, by kind, in one line (`None` when none does).
fn warned_line(fits: &[CurveFit]) -> Option<String> {
    let warned = fits.iter().filter(|f| !f.warnings.is_empty()).count();
    if warned == 0 {
        return None;
    }
    let mut kinds: Vec<(String, usize)> = Vec::new();
    for w in fits.iter().flat_map(|f| &f.warnings) {
        let k = serde_json::to_value(w.kind)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        match kinds.iter_mut().find(|(n, _)| *n == k) {
            Some(e) => e.1 += 1,
            None => kinds.push((k, 1)),
        }
    }
    let kinds: Vec<String> = kinds.iter().map(|(k, n)| format!("{k} {n}")).collect();
    Some(format!(
        "{warned} of {} fits have warnings ({}); export the fits for every message",
        fits.len(),
        kinds.join(", ")
    ))
}

/// The explorer's state in the page's wasm instance.
#[wasm_bindgen]
#[derive(Debug)]
pub struct Explorer {
    sets: Vec<Entry>,
    next: u32,
    batch: Batch,
    /// A dataset being opened a chunk at a time (`open_begin` … `open_finish`).
    opening: Option<(String, crate::transfer::Decoder)>,
    hovers: Vec<Hover>,
    /// What the last drawing's hover targets are in data: the dataset, λ and θi drawn and,
    /// per target of a curves chart's series, its (θr, f) (empty for other charts).
    drawn_points: DrawnPoints,
    /// Backend pixels per CSS pixel of the last drawing.
    scale: f64,
    slider: Option<SliderModel>,
    /// The hover target the keyboard is on (an index into `hovers` ordered by x).
    focus: Option<usize>,
    /// The disc of the last hemisphere drawing (a click's direction), if it was one.
    disc: Option<specula_charts::DiscLayout>,
}

impl Default for Explorer {
    fn default() -> Self {
        Self::new()
    }
}

fn pol_named(s: &str) -> Option<Polarization> {
    specula_data::parse_polarization(s.as_bytes())
}

impl Explorer {
    /// Adds a dataset; its handle.
    pub fn add(&mut self, name: &str, ds: Dataset, warnings: String) -> u32 {
        let handle = self.next;
        self.next += 1;
        self.sets.push(Entry {
            handle,
            name: name.to_string(),
            ds,
            warnings,
            fits: Vec::new(),
            grid: None,
            material: None,
            material_points: None,
        });
        handle
    }

    fn entry(&self, handle: u32) -> Result<&Entry, String> {
        self.sets
            .iter()
            .find(|e| e.handle == handle)
            .ok_or_else(|| format!("no dataset {handle} is open"))
    }

    /// The dataset of `handle`.
    ///
    /// # Errors
    /// When no such dataset is open.
    pub fn dataset(&self, handle: u32) -> Result<&Dataset, String> {
        self.entry(handle).map(|e| &e.ds)
    }

    /// The summary of `handle`.
    ///
    /// # Errors
    /// When no such dataset is open.
    pub fn summary_of(&self, handle: u32) -> Result<Summary, String> {
        let e = self.entry(handle)?;
        Ok(Summary {
            handle,
            name: e.name.clone(),
            points: e.ds.len(),
            curves: e.ds.curve_count(),
            samples: e.ds.samples().to_vec(),
            polarizations: e
                .ds
                .polarizations_present()
                .iter()
                .map(|p| p.name())
                .collect(),
            wavelengths_nm: e.ds.wavelengths_nm(),
            theta_i_deg: e.ds.theta_i_values_deg(),
            has_sigma: e.ds.has_sigma(),
            warnings: e.warnings.clone(),
        })
    }

    /// The fits shown for `handle`.
    ///
    /// # Errors
    /// When no such dataset is open.
    pub fn fits_of(&self, handle: u32) -> Result<&[CurveFit], String> {
        Ok(&self.entry(handle)?.fits)
    }

    /// Replaces the fits shown for `handle`.
    ///
    /// # Errors
    /// When no such dataset is open.
    pub fn set_fits_of(&mut self, handle: u32, fits: Vec<CurveFit>) -> Result<(), String> {
        let e = self
            .sets
            .iter_mut()
            .find(|e| e.handle == handle)
            .ok_or_else(|| format!("no dataset {handle} is open"))?;
        e.fits = fits;
        Ok(())
    }

    /// The curves of `handle` matching `sel` (sample ids, analyzers, λ, θi; empty or
    /// absent = all).
    ///
    /// # Errors
    /// When no such dataset is open or a sample id or analyzer is unknown.
    pub fn curves_of(&self, handle: u32, sel: &CurveSelection) -> Result<Vec<CurveData>, String> {
        let ds = self.dataset(handle)?;
        let samples = resolve_samples(ds, &sel.samples)?;
        let pols = resolve_pols(ds, &sel.pols)?;
        let mut out = Vec::new();
        for &s in &samples {
            for &p in &pols {
                let selection = Selection {
                    sample: Some(s),
                    polarization: Some(p),
                    lambda_nm: sel.lambda_nm,
                    theta_i_deg: sel.theta_i_deg,
                };
                out.extend(specula_analysis::curves(ds, &selection));
            }
        }
        Ok(out)
    }

    /// Draws `view` on `root`; the hover targets and what was drawn.
    ///
    /// # Errors
    /// An unknown dataset, sample or analyzer, or a drawing failure.
    pub fn draw_on<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        view: &PageView,
        scale: f64,
    ) -> Result<(Vec<Hover>, Drawn), String> {
        self.draw_scene(root, view, scale).map(|(h, d, _)| (h, d))
    }

    /// Draws `view` as the page's canvas: keeps its hover targets and the points behind
    /// them (the read-out and [`Explorer::point_under`] answer from this drawing).
    ///
    /// # Errors
    /// As [`Explorer::draw_on`].
    pub fn draw_kept<DB: DrawingBackend>(
        &mut self,
        root: &DrawingArea<DB, Shift>,
        view: &PageView,
        scale: f64,
    ) -> Result<Drawn, String> {
        let (hovers, drawn, points) = self.draw_scene(root, view, scale)?;
        self.hovers = hovers;
        self.drawn_points = points;
        self.scale = scale;
        self.focus = self
            .focus
            .map(|i| i.min(self.hovers.len().saturating_sub(1)));
        Ok(drawn)
    }

    fn draw_scene<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        view: &PageView,
        scale: f64,
    ) -> Result<(Vec<Hover>, Drawn, DrawnPoints), String> {
        let e = self.entry(view.dataset)?;
        let theme = if view.dark {
            Theme::dark(scale)
        } else {
            Theme::light(scale)
        };
        let compares = matches!(view.view, View::Curves(_) | View::Polar(_));
        let overlay = match view.overlay.filter(|o| *o != view.dataset && compares) {
            Some(o) => {
                let o = self.entry(o)?;
                Some(Overlay {
                    name: &o.name,
                    dataset: &o.ds,
                })
            }
            None => None,
        };
        let data = Data {
            dataset: &e.ds,
            fits: &e.fits,
            overlay,
            extra: self
                .slider
                .as_ref()
                .filter(|m| m.handle == e.handle)
                .map(|m| &m.model),
        };
        let scene = specula_figures::scene(&view.view, &data, &theme)?;
        let hovers = draw_chart(root, &theme, &scene.chart)?;
        let points = DrawnPoints::of(view.dataset, &scene, hovers.len());
        Ok((hovers, scene.drawn, points))
    }

    /// The drawn point under the pointer at CSS pixel (x, y) of the last drawn canvas (a
    /// curves chart's point within 12 px), in data: where to look it up.
    pub fn point_under(&self, css_x: f64, css_y: f64) -> Option<PointAt> {
        let s = self.scale;
        let (x, y, r) = (css_x * s, css_y * s, 12.0 * s);
        let (k, _) = self
            .hovers
            .iter()
            .enumerate()
            .map(|(k, h)| (k, (f64::from(h.x) - x).hypot(f64::from(h.y) - y)))
            .filter(|(_, d)| *d <= r)
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        let d = &self.drawn_points;
        let (theta_r_deg, brdf) = (*d.xy.get(k)?)?;
        Some(PointAt {
            dataset: d.dataset,
            lambda_nm: d.lambda_nm?,
            theta_i_deg: d.theta_i_deg?,
            theta_r_deg,
            brdf,
        })
    }

    fn ordered_hovers(&self) -> Vec<&Hover> {
        let mut v: Vec<&Hover> = self.hovers.iter().collect();
        v.sort_by_key(|h| (h.x, h.y));
        v
    }

    fn hover_json(&self, h: &Hover) -> serde_json::Value {
        let s = self.scale;
        serde_json::json!({"x": f64::from(h.x) / s, "y": f64::from(h.y) / s, "text": h.text()})
    }
}

/// The data behind the last drawing's hover targets.
#[derive(Debug, Clone, Default)]
struct DrawnPoints {
    dataset: u32,
    lambda_nm: Option<f64>,
    theta_i_deg: Option<f64>,
    /// Per hover target: (x, y) in data of a curves chart's series point.
    xy: Vec<Option<(f64, f64)>>,
}

impl DrawnPoints {
    /// A curves chart's hover targets are its series' finite points, in order (then its
    /// residual panel's): those of the series are these points in data. Any other chart,
    /// or a count that does not match, maps none.
    fn of(dataset: u32, scene: &specula_figures::Scene, targets: usize) -> DrawnPoints {
        let mut xy = Vec::new();
        if let specula_charts::Chart::Curves(c) = &scene.chart {
            xy = c
                .series
                .iter()
                .flat_map(|s| s.points.iter())
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .map(|&p| Some(p))
                .collect();
        }
        if xy.len() > targets {
            xy.clear();
        }
        DrawnPoints {
            dataset,
            lambda_nm: scene.drawn.lambda_nm,
            theta_i_deg: scene.drawn.theta_i_deg,
            xy,
        }
    }
}

/// A drawn measured point, in data: the dataset, the λ and θi of the chart, and the
/// point's θr and f as drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointAt {
    pub dataset: u32,
    pub lambda_nm: f64,
    pub theta_i_deg: f64,
    pub theta_r_deg: f64,
    pub brdf: f64,
}

impl PointAt {
    /// Whether a point at (θi, λ, θr) of BRDF `brdf` is this one (the same numbers the
    /// chart drew).
    pub fn matches(&self, theta_i_deg: f64, lambda_nm: f64, theta_r_deg: f64, brdf: f64) -> bool {
        theta_i_deg == self.theta_i_deg
            && lambda_nm == self.lambda_nm
            && theta_r_deg == self.theta_r_deg
            && brdf == self.brdf
    }
}

/// A selection of curves as the page sends it.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default)]
pub struct CurveSelection {
    pub samples: Vec<String>,
    pub pols: Vec<String>,
    pub lambda_nm: Option<f64>,
    pub theta_i_deg: Option<f64>,
}

#[wasm_bindgen]
impl Explorer {
    /// The view the page starts from, as JSON (`kind`, `samples`, `pols`, `lambda_nm`,
    /// `theta_i_deg`, …): specula-figures' defaults, the paper's Fig. 1 geometry.
    pub fn default_view() -> String {
        let view = View::Curves(specula_figures::At::default());
        serde_json::to_string(&view).unwrap_or_default()
    }

    #[wasm_bindgen(constructor)]
    pub fn new() -> Explorer {
        Explorer {
            sets: Vec::new(),
            next: 0,
            batch: Batch::default(),
            opening: None,
            hovers: Vec::new(),
            drawn_points: DrawnPoints::default(),
            scale: 1.0,
            slider: None,
            focus: None,
            disc: None,
        }
    }

    /// Sets the sliders' model (JSON model parameters) and the curve it belongs to: the
    /// curve of `sample` and analyzer `pol` nearest (`lambda_nm`, `theta_i_deg`) of dataset
    /// `handle`. It is drawn over that curve only, labelled "sliders (from `origin`)".
    ///
    /// # Errors
    /// Bad JSON, an invalid model, no such dataset, sample or analyzer.
    #[allow(clippy::too_many_arguments)]
    pub fn set_slider_model(
        &mut self,
        handle: u32,
        sample: &str,
        pol: &str,
        lambda_nm: f64,
        theta_i_deg: f64,
        params: &str,
        origin: &str,
    ) -> Result<(), JsError> {
        let p: ModelParams = serde_json::from_str(params).map_err(js_error)?;
        let model = Model::new(p).map_err(js_error)?;
        let ds = self.dataset(handle).map_err(|e| JsError::new(&e))?;
        if ds.sample_by_id(sample).is_none() {
            return Err(JsError::new(&format!(
                "no sample {sample:?} in the dataset"
            )));
        }
        let pol = pol_named(pol)
            .ok_or_else(|| JsError::new(&format!("no analyzer {pol:?} (s, p, unpolarized)")))?;
        let (Some(l), Some(ti)) = (
            nearest(&ds.wavelengths_nm(), lambda_nm),
            nearest(&ds.theta_i_values_deg(), theta_i_deg),
        ) else {
            return Err(JsError::new("the dataset is empty"));
        };
        self.slider = Some(SliderModel {
            handle,
            model: ExtraModel {
                label: format!("sliders (from {origin})"),
                sample: sample.to_string(),
                pol,
                lambda_nm: l,
                theta_i_deg: ti,
                model,
            },
        });
        Ok(())
    }

    /// Stops drawing the sliders' model (its fits were replaced, or it was reset).
    pub fn clear_slider_model(&mut self) {
        self.slider = None;
    }

    /// The hover targets of the last drawing, ordered by x then y, as JSON
    /// `[{x, y, text}]` in CSS pixels of the canvas.
    ///
    /// # Errors
    /// Never in practice (serializing into memory).
    pub fn hover_targets(&self) -> Result<String, JsError> {
        let out: Vec<serde_json::Value> = self
            .ordered_hovers()
            .iter()
            .map(|h| self.hover_json(h))
            .collect();
        serde_json::to_string(&out).map_err(js_error)
    }

    /// Moves the keyboard's point `step` hover targets along x (−1 left, +1 right, a large
    /// step to either end; 0 the first), and returns it as JSON `{x, y, text}` in CSS pixels, or `None` when the
    /// drawing has no targets.
    pub fn focus_move(&mut self, step: i32) -> Option<String> {
        let n = self.hovers.len();
        if n == 0 {
            self.focus = None;
            return None;
        }
        // With no point yet, stepping right starts before the first, left after the last.
        let from = match (self.focus, step) {
            (_, 0) => 0,
            (None, s) if s > 0 => -1,
            (None, _) => n as i64,
            (Some(i), _) => i as i64,
        };
        let i = (from + i64::from(step)).clamp(0, n as i64 - 1) as usize;
        self.focus = Some(i);
        let ordered = self.ordered_hovers();
        Some(self.hover_json(ordered[i]).to_string())
    }

    /// Opens a dataset encoded by the worker (`transfer`); returns its handle.
    ///
    /// # Errors
    /// Bytes that are not such an encoding.
    pub fn open_encoded(&mut self, name: &str, bytes: &[u8]) -> Result<u32, JsError> {
        let (ds, warnings) = crate::transfer::decode(bytes).map_err(|e| JsError::new(&e))?;
        Ok(self.add(name, ds, warnings))
    }

    /// Starts opening a dataset encoded by the worker a chunk at a time (a large one would
    /// hold the page's thread for a long while at once): returns the work in all, in rows
    /// (the rows copied, then checked with the carried curve index: four times the rows;
    /// `transfer::Decoder::work`). Then call [`Explorer::open_step`] until it returns that
    /// number, and [`Explorer::open_finish`].
    ///
    /// # Errors
    /// Bytes that are not such an encoding.
    pub fn open_begin(&mut self, name: &str, bytes: Vec<u8>) -> Result<usize, JsError> {
        let d = crate::transfer::Decoder::new(bytes).map_err(|e| JsError::new(&e))?;
        let work = d.work();
        self.opening = Some((name.to_string(), d));
        Ok(work)
    }

    /// Does about `max_rows` rows more of the work of opening; the work done so far.
    ///
    /// # Errors
    /// Nothing is being opened, or a row is out of range.
    pub fn open_step(&mut self, max_rows: usize) -> Result<usize, JsError> {
        let (_, d) = self
            .opening
            .as_mut()
            .ok_or_else(|| JsError::new("no dataset is being opened"))?;
        d.step(max_rows).map_err(|e| JsError::new(&e))
    }

    /// Finishes opening (no row listed twice, the lookups by sample, analyzer, λ,
    /// θi); the new dataset's handle.
    ///
    /// # Errors
    /// Nothing is being opened, or rows are left.
    pub fn open_finish(&mut self) -> Result<u32, JsError> {
        let (name, d) = self
            .opening
            .take()
            .ok_or_else(|| JsError::new("no dataset is being opened"))?;
        let (ds, warnings) = d.finish().map_err(|e| JsError::new(&e))?;
        Ok(self.add(&name, ds, warnings))
    }

    /// Closes a dataset.
    pub fn close(&mut self, handle: u32) {
        self.sets.retain(|e| e.handle != handle);
    }

    /// The summary of a dataset (JSON).
    ///
    /// # Errors
    /// When no such dataset is open.
    pub fn summary(&self, handle: u32) -> Result<String, JsError> {
        let s = self.summary_of(handle).map_err(|e| JsError::new(&e))?;
        serde_json::to_string(&s).map_err(js_error)
    }

    /// The curves matching a selection (JSON `{samples, pols, lambda_nm, theta_i_deg}`),
    /// as the JSON array of curves the fitting worker takes.
    ///
    /// # Errors
    /// Bad JSON, no such dataset, an unknown sample or analyzer.
    pub fn curves_json(&self, handle: u32, selection: &str) -> Result<String, JsError> {
        let sel: CurveSelection = serde_json::from_str(selection).map_err(js_error)?;
        let cs = self.curves_of(handle, &sel).map_err(|e| JsError::new(&e))?;
        serde_json::to_string(&cs).map_err(js_error)
    }

    /// Shows these fits (a JSON array of fits, as the worker returns them) in the fit
    /// and spectra views of `handle`.
    ///
    /// # Errors
    /// Bad JSON or no such dataset.
    pub fn set_fits(&mut self, handle: u32, fits: &str) -> Result<(), JsError> {
        let fits: Vec<CurveFit> = serde_json::from_str(fits).map_err(js_error)?;
        self.set_fits_of(handle, fits).map_err(|e| JsError::new(&e))
    }

    /// Draws a view (JSON, see [`View`]) into `canvas`, sized to its CSS box × the
    /// device-pixel ratio; returns what was drawn (JSON: the λ and θi of the grid, the
    /// numbers of series and points).
    ///
    /// # Errors
    /// Bad JSON, an unknown view, dataset, sample or analyzer, or a drawing failure.
    pub fn draw(&mut self, canvas: &HtmlCanvasElement, view: &str) -> Result<String, JsError> {
        let view: PageView = serde_json::from_str(view).map_err(js_error)?;
        let scale = fit_backing_store(canvas);
        let backend = CanvasBackend::with_canvas_object(canvas.clone())
            .ok_or_else(|| JsError::new("the canvas has no 2D context"))?;
        let root = backend.into_drawing_area();
        let drawn = self
            .draw_kept(&root, &view, scale)
            .map_err(|e| JsError::new(&e))?;
        self.disc = None;
        root.present().map_err(js_error)?;
        serde_json::to_string(&drawn).map_err(js_error)
    }

    /// Draws a view into `canvas` at `width_px` × `height_px` pixels, with text and lines
    /// `scale` times their size on a 96 dpi screen (300 dpi: 3.125) — an image of a chosen
    /// size for a paper. The page's hover targets stay those of its own canvas.
    ///
    /// # Errors
    /// As [`Explorer::draw`], and a size or scale that is not positive.
    pub fn draw_image(
        &self,
        canvas: &HtmlCanvasElement,
        view: &str,
        width_px: u32,
        height_px: u32,
        scale: f64,
    ) -> Result<(), JsError> {
        if width_px == 0 || height_px == 0 || !(scale.is_finite() && scale > 0.0) {
            return Err(JsError::new(&format!(
                "an image needs a positive size and scale, not {width_px} × {height_px} px at ×{scale}"
            )));
        }
        let view: PageView = serde_json::from_str(view).map_err(js_error)?;
        canvas.set_width(width_px);
        canvas.set_height(height_px);
        let backend = CanvasBackend::with_canvas_object(canvas.clone())
            .ok_or_else(|| JsError::new("the canvas has no 2D context"))?;
        let root = backend.into_drawing_area();
        self.draw_on(&root, &view, scale)
            .map_err(|e| JsError::new(&e))?;
        root.present().map_err(js_error)
    }

    /// The view as an SVG document of `width` × `height` px.
    ///
    /// # Errors
    /// As [`Explorer::draw`].
    pub fn svg(&self, view: &str, width: u32, height: u32) -> Result<String, JsError> {
        let view: PageView = serde_json::from_str(view).map_err(js_error)?;
        let mut out = String::new();
        {
            let root = SVGBackend::with_string(&mut out, (width, height)).into_drawing_area();
            self.draw_on(&root, &view, 1.0)
                .map_err(|e| JsError::new(&e))?;
            root.present().map_err(js_error)?;
        }
        Ok(out)
    }

    /// The budget of the measured point under the pointer at CSS pixel (x, y) of the last
    /// drawn canvas (a curves chart's point within 12 px): the σ (per point) and σ_run
    /// (shared by the run) the dataset carries and their shares of u_c², each "not
    /// characterised" when it has none. `None` off a measured point.
    pub fn budget_under(&self, css_x: f64, css_y: f64) -> Option<crate::budget::PointBudget> {
        let at = self.point_under(css_x, css_y)?;
        let ds = &self.entry(at.dataset).ok()?.ds;
        let p = ds
            .points()
            .find(|p| at.matches(p.theta_i_deg, p.lambda_nm, p.theta_r_deg, p.brdf))?;
        let sample = ds
            .samples()
            .get(usize::from(p.sample))
            .map(|s| s.id.as_str())
            .unwrap_or("");
        let what = format!(
            "{sample}: θi = {}°, θr = {}°, λ = {} nm, {}",
            p.theta_i_deg,
            p.theta_r_deg,
            p.lambda_nm,
            p.polarization.name()
        );
        Some(crate::budget::PointBudget::from_sigmas(
            what,
            p.brdf,
            p.sigma,
            p.sigma_run,
        ))
    }

    /// The parameter uncertainties of fit `index` of those shown for `handle` (the
    /// order of [`Explorer::batch_end`]'s `fits`), for the fit panel's table.
    pub fn fit_uncertainty(
        &self,
        handle: u32,
        index: usize,
    ) -> Option<crate::budget::FitUncertainty> {
        let f = self.entry(handle).ok()?.fits.get(index)?;
        Some(crate::budget::FitUncertainty::of(&f.uncertainty))
    }

    /// The value under the pointer at CSS pixel (x, y) of the last drawn canvas, if a
    /// drawn point is within 12 px.
    pub fn hover(&self, css_x: f64, css_y: f64) -> Option<String> {
        let s = self.scale;
        nearest_hover(&self.hovers, css_x * s, css_y * s, 12.0 * s).map(Hover::text)
    }

    /// Starts a batch over the curves matching `selection` (as [`Explorer::curves_json`]);
    /// returns how many curves there are. Fetch them in chunks with
    /// [`Explorer::batch_curves_encoded`], add each worker's result with [`Explorer::batch_add`],
    /// and close with [`Explorer::batch_end`].
    ///
    /// # Errors
    /// Bad JSON, no such dataset, an unknown sample or analyzer.
    pub fn batch_begin(&mut self, handle: u32, selection: &str) -> Result<usize, JsError> {
        let sel: CurveSelection = serde_json::from_str(selection).map_err(js_error)?;
        let curves = self.curves_of(handle, &sel).map_err(|e| JsError::new(&e))?;
        let n = curves.len();
        self.batch = Batch {
            handle,
            curves,
            ..Batch::default()
        };
        Ok(n)
    }

    /// Curves `start .. start + count` of the batch (clipped to it) as a worker fits them
    /// with `work::fit_batch_encoded`: columns ([`crate::transfer::encode_curves`]), which
    /// the page transfers to the worker instead of a JSON string.
    pub fn batch_curves_encoded(&self, start: usize, count: usize) -> Vec<u8> {
        let c = &self.batch.curves;
        let a = start.min(c.len());
        let b = start.saturating_add(count).min(c.len());
        crate::transfer::encode_curves(&c[a..b])
    }

    /// Adds one worker's result (`work::fit_batch`'s JSON); returns the fits and failures
    /// gathered so far (JSON `{fits, failures}` counts).
    ///
    /// # Errors
    /// Bad JSON.
    pub fn batch_add(&mut self, part: &str) -> Result<String, JsError> {
        let p: BatchPart = serde_json::from_str(part).map_err(js_error)?;
        let b = &mut self.batch;
        b.fits.extend(p.fits);
        b.failures.extend(p.failures);
        b.comparison.extend(p.comparison);
        b.models = p.models;
        b.filter = p.filter;
        b.filtered.extend(p.filtered);
        let counts = BatchCounts {
            fits: b.fits.len(),
            failures: b.failures.len(),
        };
        serde_json::to_string(&counts).map_err(js_error)
    }

    /// Ends the batch: its fits become those the fit and spectra views show, and the result
    /// is returned as JSON — `fits` (only when there are at most `detail_up_to`; each with
    /// `search_text`, the line on its search, `stats_text` and `flags`) and `first`, `n_fits`,
    /// `failure_groups` (the failed fits by kind, in words, each with every fit it hit:
    /// [`specula_analysis::Comparison::failure_groups`]), `n_failures`, `filtered` (what the point filter dropped, a line, or `null`),
    /// `warned` (how many fits carry warnings, a line, or `null`) and `comparison` (the per
    /// sample × analyzer and per sample summaries, without the per-curve rows; `null` for a
    /// one-curve batch).
    ///
    /// # Errors
    /// When the batch's dataset was closed.
    pub fn batch_end(&mut self, detail_up_to: usize, cancelled: bool) -> Result<String, JsError> {
        let b = std::mem::take(&mut self.batch);
        let n_total = b.curves.len() * b.models.len().max(1);
        let n_curves = b.curves.len();
        let n_done = b.comparison.len() * b.models.len();
        let c = specula_analysis::Comparison::from_curves(
            b.models.clone(),
            b.comparison,
            n_done,
            n_total,
            cancelled,
        );
        let out = BatchEnd {
            fits: (b.fits.len() <= detail_up_to).then(|| b.fits.iter().map(fit_shown).collect()),
            first: b.fits.first().map(fit_shown),
            filtered: crate::work::filter_line(&b.filter, &b.filtered),
            warned: warned_line(&b.fits),
            n_fits: b.fits.len(),
            failure_groups: c.failure_groups(),
            n_failures: b.failures.len(),
            comparison: (n_curves > 1).then(|| ComparisonShown {
                models: &c.models,
                groups: &c.groups,
                samples: &c.samples,
                n_curves: c.curves.len(),
                n_done: c.n_done,
                n_total: c.n_total,
                cancelled: c.cancelled,
                table: c.table(),
            }),
        };
        let out = serde_json::to_string(&out).map_err(js_error)?;
        self.set_fits_of(b.handle, b.fits)
            .map_err(|e| JsError::new(&e))?;
        Ok(out)
    }

    /// The fits shown for `handle` as a file — JSON (`specula-fit`, what `specula eval`
    /// reads) or CSV (`format` `json` | `csv`) — in pieces, so that no step on the page's
    /// thread writes them all: the piece of fits `start .. start + count`
    /// ([`crate::export::fits_piece`]); concatenated, the pieces up to the one that is
    /// `done` are the file.
    ///
    /// # Errors
    /// No such dataset or an unknown format.
    pub fn export_fits(
        &self,
        handle: u32,
        format: &str,
        start: usize,
        count: usize,
    ) -> Result<crate::export::ExportPiece, JsError> {
        let e = self.entry(handle).map_err(|e| JsError::new(&e))?;
        crate::export::fits_piece(&e.name, &e.fits, format, start, count)
            .map_err(|e| JsError::new(&e))
    }
}

// ---- the hemisphere view and the material fit ---------------------------------------------

/// The θr centres of the hemisphere view's grid: 1° … 89° by 2°.
pub fn hemisphere_theta_r_deg() -> Vec<f64> {
    (0..45).map(|i| 1.0 + 2.0 * f64::from(i)).collect()
}

/// The φr centres of the hemisphere view's grid: 0° … 356° by 4°.
pub fn hemisphere_phi_r_deg() -> Vec<f64> {
    (0..90).map(|j| 4.0 * f64::from(j)).collect()
}

/// The centre of the view's grid cell holding direction (θr, φr): θr to the odd degree
/// of its 2° ring (89° at the rim), φr to the nearest multiple of 4° (mod 360°).
pub fn hemisphere_cell(theta_r_deg: f64, phi_r_deg: f64) -> (f64, f64) {
    let t = ((theta_r_deg / 2.0).floor() * 2.0 + 1.0).clamp(1.0, 89.0);
    let p = ((phi_r_deg / 4.0).round() * 4.0).rem_euclid(360.0);
    (t, p)
}

/// What a hemisphere view shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HemiShow {
    /// The data (a MERL grid, or the dataset's curves as polar tables).
    Data,
    /// The material fit's model.
    Model,
    /// log₁₀(model / data).
    Residual,
}

impl HemiShow {
    fn parse(s: &str) -> Result<HemiShow, String> {
        match s {
            "data" => Ok(HemiShow::Data),
            "model" => Ok(HemiShow::Model),
            "residual" => Ok(HemiShow::Residual),
            _ => Err(format!(
                "hemisphere view: show {s:?} is not one of data, model, residual"
            )),
        }
    }

    fn name(self) -> &'static str {
        match self {
            HemiShow::Data => "data",
            HemiShow::Model => "model",
            HemiShow::Residual => "residual",
        }
    }
}

/// One hemisphere drawing the page asks for: which dataset, sample, analyzer, λ (a MERL
/// file's channel label) and θi, what to show (`data`, `model`, `residual`), as a disc or
/// a 3-D lobe (`disc`, `lobe`) turned by yaw and pitch, and the theme.
#[wasm_bindgen]
#[derive(Debug, Clone, PartialEq)]
pub struct HemisphereView {
    pub dataset: u32,
    sample: String,
    pol: String,
    pub lambda_nm: f64,
    pub theta_i_deg: f64,
    show: HemiShow,
    lobe: bool,
    pub yaw_deg: f64,
    pub pitch_deg: f64,
    pub dark: bool,
}

#[wasm_bindgen]
impl HemisphereView {
    /// A view; an error names a `show` or `kind` that is not one of the choices, or a θi,
    /// λ, yaw or pitch that is not a finite number (θi in [0, 90)).
    ///
    /// # Errors
    /// As said.
    #[wasm_bindgen(constructor)]
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        dataset: u32,
        sample: &str,
        pol: &str,
        lambda_nm: f64,
        theta_i_deg: f64,
        show: &str,
        kind: &str,
        yaw_deg: f64,
        pitch_deg: f64,
        dark: bool,
    ) -> Result<HemisphereView, JsError> {
        Self::build(
            dataset,
            sample,
            pol,
            (lambda_nm, theta_i_deg),
            show,
            kind,
            (yaw_deg, pitch_deg),
            dark,
        )
        .map_err(|e| JsError::new(&e))
    }

    /// What it shows: `data`, `model` or `residual`.
    #[wasm_bindgen(getter)]
    pub fn show(&self) -> String {
        self.show.name().into()
    }

    /// `disc` or `lobe`.
    #[wasm_bindgen(getter)]
    pub fn kind(&self) -> String {
        if self.lobe { "lobe" } else { "disc" }.into()
    }
}

impl HemisphereView {
    /// [`HemisphereView::new`] with its errors as text.
    ///
    /// # Errors
    /// As [`HemisphereView::new`].
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        dataset: u32,
        sample: &str,
        pol: &str,
        (lambda_nm, theta_i_deg): (f64, f64),
        show: &str,
        kind: &str,
        (yaw_deg, pitch_deg): (f64, f64),
        dark: bool,
    ) -> Result<HemisphereView, String> {
        let show = HemiShow::parse(show)?;
        let lobe = match kind {
            "disc" => false,
            "lobe" => true,
            _ => {
                return Err(format!(
                    "hemisphere view: kind {kind:?} is not one of disc, lobe"
                ));
            }
        };
        if !(0.0..90.0).contains(&theta_i_deg) {
            return Err(format!(
                "hemisphere view: θi must be in [0, 90) degrees, not {theta_i_deg}"
            ));
        }
        for (name, v) in [("λ", lambda_nm), ("yaw", yaw_deg), ("pitch", pitch_deg)] {
            if !v.is_finite() {
                return Err(format!("hemisphere view: {name} must be a number, not {v}"));
            }
        }
        Ok(HemisphereView {
            dataset,
            sample: sample.to_string(),
            pol: pol.to_string(),
            lambda_nm,
            theta_i_deg,
            show,
            lobe,
            yaw_deg,
            pitch_deg,
            dark,
        })
    }
}

/// A hemisphere drawing's hover targets, what it resolved and its disc (none for the lobe).
pub type HemisphereDrawing = (
    Vec<Hover>,
    HemisphereDrawn,
    Option<specula_charts::DiscLayout>,
);

/// What a hemisphere drawing resolved: the θi and λ drawn, the cells with and without a
/// value, the measured directions marked over them (the lab's live view), where the data
/// came from and the model's origin, in words.
#[wasm_bindgen]
#[derive(Debug, Clone, PartialEq)]
pub struct HemisphereDrawn {
    pub theta_i_deg: f64,
    pub lambda_nm: f64,
    pub cells: usize,
    pub missing: usize,
    pub marks: usize,
    source: String,
}

#[wasm_bindgen]
impl HemisphereDrawn {
    /// Where the values came from (the MERL channel, the dataset's curves, the material
    /// fit), a sentence.
    #[wasm_bindgen(getter)]
    pub fn source(&self) -> String {
        self.source.clone()
    }
}

/// The MERL channel of a channel label λ (700, 546.1, 435.8 nm).
fn merl_channel(lambda_nm: f64) -> Result<usize, String> {
    specula_data::merl::CHANNEL_LABEL_NM
        .iter()
        .position(|l| (l - lambda_nm).abs() < 1e-6)
        .ok_or_else(|| {
            format!("λ {lambda_nm} nm is not a MERL channel (red 700, green 546.1, blue 435.8 nm)")
        })
}

/// The θi of the points a MERL file's material fit takes: 5° … 75° by 10°.
pub const MATERIAL_THETA_I_DEG: [f64; 8] = [5.0, 15.0, 25.0, 35.0, 45.0, 55.0, 65.0, 75.0];

/// The θr of those points: 1.5° … 88.5° by 3°.
pub fn material_theta_r_deg() -> Vec<f64> {
    (0..30).map(|i| 1.5 + 3.0 * f64::from(i)).collect()
}

/// The φr of those points: 0° … 354° by 6°.
pub fn material_phi_r_deg() -> Vec<f64> {
    (0..60).map(|j| 6.0 * f64::from(j)).collect()
}

/// A MERL file's grid as the page hands it to a worker for a material fit of every valid
/// cell of one channel (`work::material_fit_merl`), and what the points are.
#[wasm_bindgen]
#[derive(Debug, Clone)]
pub struct MaterialGridInput {
    values: Vec<f64>,
    channel: usize,
    name: String,
    note: String,
}

#[wasm_bindgen]
impl MaterialGridInput {
    /// The grid's values (a copy the page transfers to the worker).
    pub fn take_values(&mut self) -> Vec<f64> {
        core::mem::take(&mut self.values)
    }

    /// The channel (0 red, 1 green, 2 blue).
    #[wasm_bindgen(getter)]
    pub fn channel(&self) -> usize {
        self.channel
    }

    /// The file's name (the sample is named after it).
    #[wasm_bindgen(getter)]
    pub fn name(&self) -> String {
        self.name.clone()
    }

    /// Which points, in words.
    #[wasm_bindgen(getter)]
    pub fn note(&self) -> String {
        self.note.clone()
    }
}

/// A material fit's points as the page hands them to a worker, and what they are.
#[wasm_bindgen]
#[derive(Debug, Clone)]
pub struct MaterialInput {
    points: specula_analysis::MaterialPoints,
    note: String,
}

/// The points of a material fit as a dataset of one sample (what the page's export of
/// them writes and `specula fit --material` reads back), and those points as the CLI
/// takes them from it (`MaterialPoints::from_dataset`: the same order, the same values).
fn points_dataset(
    pts: &specula_analysis::MaterialPoints,
    sample: specula_data::Sample,
) -> Result<(Dataset, specula_analysis::MaterialPoints), String> {
    let mut b = specula_data::DatasetBuilder::with_capacity(pts.len());
    let s = b.add_sample(sample)?;
    for i in 0..pts.len() {
        b.push(specula_data::Point {
            sample: s,
            theta_i_deg: pts.theta_i_deg[i],
            phi_i_deg: pts.phi_i_deg[i],
            theta_r_deg: pts.theta_r_deg[i],
            phi_r_deg: pts.phi_r_deg[i],
            lambda_nm: pts.lambda_nm[i],
            polarization: pts.polarization[i],
            brdf: pts.brdf[i],
            sigma: pts.sigma.get(i).copied().flatten(),
            sigma_run: pts.sigma_run.get(i).copied().flatten(),
        })
        .map_err(|e| format!("material points: {}", e.message))?;
    }
    let ds = b.finish();
    let (back, _) = specula_analysis::MaterialPoints::from_dataset(
        &ds,
        s,
        &Selection::default(),
        &specula_analysis::PointFilter::default(),
    )
    .map_err(|e| e.to_string())?;
    Ok((ds, back))
}

#[wasm_bindgen]
impl MaterialInput {
    /// The points as JSON (`specula_analysis::MaterialPoints`), what the worker fits.
    ///
    /// # Errors
    /// Never in practice (serializing into memory).
    pub fn json(&self) -> Result<String, JsError> {
        serde_json::to_string(&self.points).map_err(js_error)
    }

    /// Which points, in words.
    #[wasm_bindgen(getter)]
    pub fn note(&self) -> String {
        self.note.clone()
    }

    /// Number of points.
    #[wasm_bindgen(getter)]
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// No points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

impl MaterialInput {
    /// The points.
    pub fn points(&self) -> &specula_analysis::MaterialPoints {
        &self.points
    }
}

/// A material fit as the fit panel shows it: its parameters with their uncertainties, the
/// residuals per θi, and its lines of text.
#[wasm_bindgen]
#[derive(Debug, Clone)]
pub struct MaterialShown {
    names: Vec<String>,
    values: Vec<f64>,
    stderrs: Vec<f64>,
    expanded: Vec<f64>,
    theta_i_deg: Vec<f64>,
    residual_n: Vec<usize>,
    residual_mean: Vec<f64>,
    residual_rms: Vec<f64>,
    title: String,
    stats: String,
    points: String,
}

#[wasm_bindgen]
impl MaterialShown {
    /// The report's parameter names (`m`, `rho_d@546.1nm`, …).
    #[wasm_bindgen(getter)]
    pub fn names(&self) -> Vec<String> {
        self.names.clone()
    }
    /// Their fitted values.
    #[wasm_bindgen(getter)]
    pub fn values(&self) -> Vec<f64> {
        self.values.clone()
    }
    /// Their standard errors (NaN where the fit has none: fixed, or no covariance).
    #[wasm_bindgen(getter)]
    pub fn stderrs(&self) -> Vec<f64> {
        self.stderrs.clone()
    }
    /// Their expanded uncertainties U (k = 2) of the combined standard uncertainty (NaN
    /// where none).
    #[wasm_bindgen(getter)]
    pub fn expanded(&self) -> Vec<f64> {
        self.expanded.clone()
    }
    /// The θi of the residual rows.
    #[wasm_bindgen(getter)]
    pub fn theta_i_deg(&self) -> Vec<f64> {
        self.theta_i_deg.clone()
    }
    /// Points per θi.
    #[wasm_bindgen(getter)]
    pub fn residual_n(&self) -> Vec<usize> {
        self.residual_n.clone()
    }
    /// Mean residual per θi (the fit's scale: ln f_model − ln f for log residuals).
    #[wasm_bindgen(getter)]
    pub fn residual_mean(&self) -> Vec<f64> {
        self.residual_mean.clone()
    }
    /// RMS residual per θi.
    #[wasm_bindgen(getter)]
    pub fn residual_rms(&self) -> Vec<f64> {
        self.residual_rms.clone()
    }
    /// The caption: sample and model.
    #[wasm_bindgen(getter)]
    pub fn title(&self) -> String {
        self.title.clone()
    }
    /// The statistics line (SSE or χ², points, starts).
    #[wasm_bindgen(getter)]
    pub fn stats(&self) -> String {
        self.stats.clone()
    }
    /// Which points were fitted, in words.
    #[wasm_bindgen(getter)]
    pub fn points(&self) -> String {
        self.points.clone()
    }
}

/// A material fit kept with the points it was made from.
#[derive(Debug, Clone)]
pub struct MaterialKept {
    pub fit: specula_analysis::MaterialFit,
    /// Which points, in words.
    pub note: String,
    /// The residual scale and filter of the request (for the export).
    pub request: specula_analysis::FitRequest,
}

/// The isotropic plane through φr = `phi_deg` as a source in the in-plane convention:
/// a query at (θi, 0, θr, 180°) is the source's value at (θi, 0, θr, φr); at (θi, 0, θr, 0°)
/// its value at (θi, 0, θr, φr + 180°).
struct Plane<'a> {
    src: &'a dyn specula_data::resample::Reflectance4d,
    phi_deg: f64,
}

impl specula_data::resample::Reflectance4d for Plane<'_> {
    fn brdf_sr(&self, ti: f64, pi: f64, tr: f64, pr: f64) -> Option<f64> {
        self.src.brdf_sr(ti, pi, tr, pr - 180.0 + self.phi_deg)
    }
}

impl Explorer {
    /// Keeps a MERL file's grid with its dataset (the hemisphere view and the material
    /// fit read it).
    ///
    /// # Errors
    /// No such dataset, or not 3 × 1 458 000 values.
    pub fn attach_grid(
        &mut self,
        handle: u32,
        grid: specula_data::merl::MerlGrid,
    ) -> Result<(), String> {
        let e = self
            .sets
            .iter_mut()
            .find(|e| e.handle == handle)
            .ok_or_else(|| format!("no dataset {handle} is open"))?;
        e.grid = Some(grid);
        Ok(())
    }

    /// The data source of a hemisphere view, and where it comes from in words.
    fn hemi_source<'a>(
        &'a self,
        e: &'a Entry,
        v: &HemisphereView,
    ) -> Result<(Box<dyn specula_data::resample::Reflectance4d + 'a>, String), String> {
        if let Some(grid) = &e.grid {
            let channel = merl_channel(v.lambda_nm)?;
            let src = specula_data::resample::MerlChannel {
                grid,
                channel,
                interp: specula_data::merl::MerlInterp::Linear,
            };
            let what = format!(
                "MERL channel {} ({} nm), trilinear in the grid",
                specula_data::merl::CHANNEL_NAMES[channel],
                v.lambda_nm
            );
            return Ok((Box::new(src), what));
        }
        let sample =
            e.ds.sample_by_id(&v.sample)
                .ok_or_else(|| format!("no sample {:?} in {}", v.sample, e.name))?;
        let pol = pol_named(&v.pol)
            .ok_or_else(|| format!("no analyzer {:?} (s, p, unpolarized)", v.pol))?;
        let src = specula_data::resample::DatasetSource::new(
            &e.ds,
            sample,
            pol,
            v.lambda_nm,
            specula_data::resample::ResampleOptions::default(),
        )
        .map_err(|e| e.to_string())?;
        let what = format!(
            "{} {}, λ {} nm: its curves as polar tables, bilinear, no gap over 30° bridged",
            v.sample, v.pol, v.lambda_nm
        );
        Ok((Box::new(src), what))
    }

    /// The material fit's model at (θi, θr, φr) of view `v`, per cell of the grid.
    fn model_image(
        e: &Entry,
        v: &HemisphereView,
        theta_r: &[f64],
        phi_r: &[f64],
    ) -> Result<(Vec<f64>, String), String> {
        let kept = e.material.as_ref().ok_or_else(|| {
            format!(
                "{}: no material fit yet — run “Material fit” to see the model",
                e.name
            )
        })?;
        let band = kept
            .fit
            .bands
            .iter()
            .min_by(|a, b| {
                (a.lambda_nm - v.lambda_nm)
                    .abs()
                    .total_cmp(&(b.lambda_nm - v.lambda_nm).abs())
            })
            .ok_or("the material fit has no band")?;
        let model = Model::new(band.params).map_err(|e| e.to_string())?;
        let pol = if e.grid.is_some() {
            Polarization::Unpolarized
        } else {
            pol_named(&v.pol).unwrap_or(Polarization::Unpolarized)
        };
        let mut out = Vec::with_capacity(theta_r.len() * phi_r.len());
        for &tr in theta_r {
            for &pr in phi_r {
                let f = specula_brdf::Geometry::new(v.theta_i_deg, 0.0, tr, pr)
                    .ok()
                    .and_then(|g| model.eval(&g, band.lambda_nm, pol).ok())
                    .unwrap_or(f64::NAN);
                out.push(f);
            }
        }
        let what = format!(
            "the material fit of {} ({}, band {} nm)",
            kept.fit.sample, kept.fit.model_name, band.lambda_nm
        );
        Ok((out, what))
    }

    /// The chart of hemisphere view `v` (data, model or residual on the view's grid).
    ///
    /// # Errors
    /// No such dataset, sample, analyzer or channel; no material fit for a model view.
    pub fn hemisphere_chart(
        &self,
        v: &HemisphereView,
    ) -> Result<(specula_charts::HemisphereChart, HemisphereDrawn), String> {
        use specula_charts::{HemiScale, HemisphereChart};
        let e = self.entry(v.dataset)?;
        let (tr, pr) = (hemisphere_theta_r_deg(), hemisphere_phi_r_deg());
        let data = || -> Result<(Vec<f64>, String), String> {
            let (src, what) = self.hemi_source(e, v)?;
            let im =
                specula_data::resample::hemisphere_image(src.as_ref(), v.theta_i_deg, &tr, &pr)
                    .map_err(|e| e.to_string())?;
            Ok((im.values, what))
        };
        let (values, source, scale) = match v.show {
            HemiShow::Data => {
                let (d, w) = data()?;
                (d, w, HemiScale::LogBrdf)
            }
            HemiShow::Model => {
                let (m, w) = Self::model_image(e, v, &tr, &pr)?;
                (m, w, HemiScale::LogBrdf)
            }
            HemiShow::Residual => {
                let (d, wd) = data()?;
                let (m, wm) = Self::model_image(e, v, &tr, &pr)?;
                let r = d
                    .iter()
                    .zip(&m)
                    .map(|(&d, &m)| {
                        if d > 0.0 && m > 0.0 {
                            (m / d).log10()
                        } else {
                            f64::NAN
                        }
                    })
                    .collect();
                (r, format!("{wm} against {wd}"), HemiScale::Residual)
            }
        };
        let what = match v.show {
            HemiShow::Data => "BRDF",
            HemiShow::Model => "model BRDF",
            HemiShow::Residual => "log₁₀(model / data)",
        };
        let missing = values
            .iter()
            .filter(|x| match scale {
                HemiScale::LogBrdf => !(**x > 0.0 && x.is_finite()),
                HemiScale::Residual => !x.is_finite(),
            })
            .count();
        let title = format!(
            "{}: {what} over the hemisphere, θi = {}°, λ = {} nm",
            e.name, v.theta_i_deg, v.lambda_nm
        );
        let chart = HemisphereChart {
            title,
            theta_i_deg: v.theta_i_deg,
            theta_r_deg: tr,
            phi_r_deg: pr,
            values,
            scale,
            marks: Vec::new(),
        };
        let drawn = HemisphereDrawn {
            theta_i_deg: v.theta_i_deg,
            lambda_nm: v.lambda_nm,
            cells: chart.values.len(),
            missing,
            marks: 0,
            source,
        };
        Ok((chart, drawn))
    }
}

impl Explorer {
    /// [`Explorer::hemisphere_chart`] with every point of view `v`'s dataset at its θi, λ
    /// and analyzer marked over the cells ([`specula_charts::HemiMark`], its BRDF; the
    /// lab's live view of a scan, whose dataset holds each measured direction once, its
    /// repeats averaged): a direction as the cells read it, (θr, φr − φi), or (−θr, φr −
    /// φi + 180°) for a negative θr of an in-plane curve. `drawn.marks` counts them.
    ///
    /// # Errors
    /// As [`Explorer::hemisphere_chart`].
    pub fn hemisphere_chart_marked(
        &self,
        v: &HemisphereView,
    ) -> Result<(specula_charts::HemisphereChart, HemisphereDrawn), String> {
        let (mut chart, mut drawn) = self.hemisphere_chart(v)?;
        let pol = pol_named(&v.pol)
            .ok_or_else(|| format!("no analyzer {:?} (s, p, unpolarized)", v.pol))?;
        let near = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
        chart.marks = self
            .dataset(v.dataset)?
            .points()
            .filter(|p| {
                p.polarization == pol
                    && near(p.theta_i_deg, v.theta_i_deg)
                    && near(p.lambda_nm, v.lambda_nm)
            })
            .map(|p| {
                let (theta_r_deg, phi_r_deg) = if p.theta_r_deg < 0.0 {
                    (-p.theta_r_deg, p.phi_r_deg - p.phi_i_deg + 180.0)
                } else {
                    (p.theta_r_deg, p.phi_r_deg - p.phi_i_deg)
                };
                specula_charts::HemiMark {
                    theta_r_deg,
                    phi_r_deg,
                    value: p.brdf,
                }
            })
            .collect();
        drawn.marks = chart.marks.len();
        Ok((chart, drawn))
    }

    /// Draws hemisphere view `v` on `root`: its hover targets, what it resolved, and the
    /// disc's layout (none for the lobe).
    ///
    /// # Errors
    /// As [`Explorer::hemisphere_chart`]; a residual asked as a lobe; a drawing failure.
    pub fn draw_hemisphere_on<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        v: &HemisphereView,
        scale: f64,
    ) -> Result<HemisphereDrawing, String> {
        let (chart, drawn) = self.hemisphere_chart(v)?;
        Self::draw_hemisphere_chart_on(root, v, chart, drawn, scale)
    }

    /// Draws `chart` (of view `v`, which resolved `drawn`) on `root`, as
    /// [`Explorer::draw_hemisphere_on`] does.
    ///
    /// # Errors
    /// A residual asked as a lobe; a drawing failure.
    pub fn draw_hemisphere_chart_on<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        v: &HemisphereView,
        chart: specula_charts::HemisphereChart,
        drawn: HemisphereDrawn,
        scale: f64,
    ) -> Result<HemisphereDrawing, String> {
        let theme = if v.dark {
            Theme::dark(scale)
        } else {
            Theme::light(scale)
        };
        if v.lobe {
            if v.show == HemiShow::Residual {
                return Err(
                    "the 3-D lobe shows the data or the model; see the residual on the disc".into(),
                );
            }
            let lobe = specula_charts::LobeChart {
                image: chart,
                yaw_deg: v.yaw_deg,
                pitch_deg: v.pitch_deg,
            };
            let hovers = specula_charts::draw_lobe(root, &theme, &lobe)?;
            return Ok((hovers, drawn, None));
        }
        let hovers = specula_charts::draw_hemisphere(root, &theme, &chart)?;
        let disc =
            specula_charts::DiscLayout::of(root.dim_in_pixel(), root.get_base_pixel(), &theme);
        Ok((hovers, drawn, Some(disc)))
    }

    /// Draws `v` as the page's canvas does: keeps its hover targets and its disc.
    ///
    /// # Errors
    /// As [`Explorer::draw_hemisphere_on`].
    pub fn draw_hemisphere_kept<DB: DrawingBackend>(
        &mut self,
        root: &DrawingArea<DB, Shift>,
        v: &HemisphereView,
        scale: f64,
    ) -> Result<HemisphereDrawn, String> {
        let drawing = self.draw_hemisphere_on(root, v, scale)?;
        Ok(self.keep_hemisphere(drawing, scale))
    }

    /// Keeps a hemisphere drawing's hover targets and disc, as the page's canvas does.
    pub(crate) fn keep_hemisphere(
        &mut self,
        (hovers, drawn, disc): HemisphereDrawing,
        scale: f64,
    ) -> HemisphereDrawn {
        self.hovers = hovers;
        self.drawn_points = DrawnPoints::default();
        self.scale = scale;
        self.focus = None;
        self.disc = disc;
        drawn
    }

    /// The direction (θr, φr) under CSS pixel (x, y) of the last drawn disc.
    pub fn direction_under(&self, css_x: f64, css_y: f64) -> Option<(f64, f64)> {
        let d = self.disc?;
        d.direction(css_x * self.scale, css_y * self.scale)
    }

    /// The plane through φr = `phi_r_deg` of view `v`'s data as a new one-curve dataset
    /// (θr −89° … 89° by 1°; negative on the φr + 180° side), for the curve view: written
    /// in the in-plane convention of an isotropic surface, φi = 180° − φr so that φr − φi
    /// is the plane's azimuth. Its handle.
    ///
    /// # Errors
    /// As [`Explorer::hemisphere_chart`]'s data; no value in that plane.
    pub fn add_plane_slice(&mut self, v: &HemisphereView, phi_r_deg: f64) -> Result<u32, String> {
        let (name, ds, note) = self.plane_slice_of(v, phi_r_deg)?;
        Ok(self.add(&name, ds, note))
    }

    fn plane_slice_of(
        &self,
        v: &HemisphereView,
        phi_r_deg: f64,
    ) -> Result<(String, Dataset, String), String> {
        let phi = phi_r_deg.rem_euclid(180.0);
        let e = self.entry(v.dataset)?;
        let (src, _) = self.hemi_source(e, v)?;
        let plane = Plane {
            src: src.as_ref(),
            phi_deg: phi,
        };
        let base =
            e.ds.sample_by_id(&v.sample)
                .and_then(|s| e.ds.samples().get(s as usize).cloned())
                .unwrap_or_else(|| specula_data::Sample::new(&v.sample));
        let mut sample = base.clone();
        sample.id = format!("{} φr {}°|{}°", base.id, phi, phi + 180.0);
        let pol = if e.grid.is_some() {
            Polarization::Unpolarized
        } else {
            pol_named(&v.pol).unwrap_or(Polarization::Unpolarized)
        };
        let label = specula_data::resample::SliceLabel {
            sample: sample.clone(),
            lambda_nm: v.lambda_nm,
            polarization: pol,
        };
        let trs: Vec<f64> = (-89..=89).map(f64::from).collect();
        let slice = specula_data::resample::in_plane_slice(&plane, v.theta_i_deg, &trs, &label)
            .map_err(|e| e.to_string())?;
        let mut b = specula_data::DatasetBuilder::with_capacity(slice.dataset.len());
        let s = b.add_sample(sample).map_err(|e| e.to_string())?;
        for mut p in slice.dataset.points() {
            p.sample = s;
            p.phi_i_deg = 180.0 - phi;
            b.push(p).map_err(|e| e.message)?;
        }
        let name = format!(
            "{} — plane φr {}°|{}° at θi {}°",
            e.name,
            phi,
            phi + 180.0,
            v.theta_i_deg
        );
        let missing = slice.missing_theta_r_deg.len();
        let note = if missing > 0 {
            format!("{missing} θr without data left out")
        } else {
            String::new()
        };
        Ok((name, b.finish(), note))
    }

    /// The points a material fit of `sample`'s `pol` at λ takes: for a MERL file, its
    /// channel at λ resampled (trilinear) over [`MATERIAL_THETA_I_DEG`] ×
    /// [`material_theta_r_deg`] × [`material_phi_r_deg`]; otherwise every point of the
    /// sample at that λ and analyzer, any geometry.
    ///
    /// # Errors
    /// No such dataset, sample, analyzer or channel; no points.
    pub fn material_input_of(
        &self,
        handle: u32,
        sample: &str,
        pol: &str,
        lambda_nm: f64,
    ) -> Result<MaterialInput, String> {
        let e = self.entry(handle)?;
        if let Some(grid) = &e.grid {
            let channel = merl_channel(lambda_nm)?;
            let src = specula_data::resample::MerlChannel {
                grid,
                channel,
                interp: specula_data::merl::MerlInterp::Linear,
            };
            use specula_data::resample::Reflectance4d;
            let (trs, prs) = (material_theta_r_deg(), material_phi_r_deg());
            let mut pts = specula_analysis::MaterialPoints {
                sample: e
                    .ds
                    .samples()
                    .first()
                    .map_or_else(|| "merl".into(), |s| s.id.clone()),
                ..Default::default()
            };
            for &ti in &MATERIAL_THETA_I_DEG {
                for &tr in &trs {
                    for &pr in &prs {
                        let Some(f) = src.brdf_sr(ti, 0.0, tr, pr).filter(|f| *f > 0.0) else {
                            continue;
                        };
                        pts.theta_i_deg.push(ti);
                        pts.phi_i_deg.push(0.0);
                        pts.theta_r_deg.push(tr);
                        pts.phi_r_deg.push(pr);
                        pts.lambda_nm.push(lambda_nm);
                        pts.polarization.push(Polarization::Unpolarized);
                        pts.brdf.push(f);
                    }
                }
            }
            let asked = MATERIAL_THETA_I_DEG.len() * trs.len() * prs.len();
            let note = format!(
                "MERL channel {} ({lambda_nm} nm) resampled (trilinear) at θi 5°, 15° … 75°, \
                 θr 1.5° … 88.5° by 3°, φr 0° … 354° by 6°: {} points ({} without data left out)",
                specula_data::merl::CHANNEL_NAMES[channel],
                pts.len(),
                asked - pts.len()
            );
            if pts.is_empty() {
                return Err(format!("{}: {note}", e.name));
            }
            let sample =
                e.ds.samples()
                    .first()
                    .cloned()
                    .unwrap_or_else(|| specula_data::Sample::new("merl"));
            let (_, points) = points_dataset(&pts, sample)?;
            return Ok(MaterialInput { points, note });
        }
        let s =
            e.ds.sample_by_id(sample)
                .ok_or_else(|| format!("no sample {sample:?} in {}", e.name))?;
        let p = pol_named(pol).ok_or_else(|| format!("no analyzer {pol:?} (s, p, unpolarized)"))?;
        let sel = Selection {
            sample: None,
            polarization: Some(p),
            lambda_nm: Some(lambda_nm),
            theta_i_deg: None,
        };
        let (pts, _) = specula_analysis::MaterialPoints::from_dataset(
            &e.ds,
            s,
            &sel,
            &specula_analysis::PointFilter::default(),
        )
        .map_err(|e| e.to_string())?;
        if pts.is_empty() {
            return Err(format!(
                "{}: no point of {sample} {pol} at λ {lambda_nm} nm",
                e.name
            ));
        }
        let note = format!(
            "every point of {sample} {pol} at λ {lambda_nm} nm, any θi and geometry: {} points",
            pts.len()
        );
        let (_, points) = points_dataset(&pts, e.ds.samples()[s as usize].clone())?;
        Ok(MaterialInput { points, note })
    }

    /// [`Explorer::material_input_of`], keeping the points as a dataset of `handle` for
    /// their export ([`Explorer::material_points_of`]).
    ///
    /// # Errors
    /// As [`Explorer::material_input_of`].
    pub fn take_material_input(
        &mut self,
        handle: u32,
        sample: &str,
        pol: &str,
        lambda_nm: f64,
    ) -> Result<MaterialInput, String> {
        let input = self.material_input_of(handle, sample, pol, lambda_nm)?;
        let sample = specula_data::Sample::new(&input.points.sample);
        let (ds, _) = points_dataset(&input.points, sample)?;
        if let Some(e) = self.sets.iter_mut().find(|e| e.handle == handle) {
            e.material_points = Some(ds);
        }
        Ok(input)
    }

    /// The grid of `handle` (a MERL file) for a material fit of every valid cell of the
    /// channel at `lambda_nm` ([`MaterialGridInput`]). The points are the file's own: no
    /// point set is kept for the points export.
    ///
    /// # Errors
    /// No such dataset, not a MERL file, λ not a channel.
    pub fn material_grid_input_of(
        &mut self,
        handle: u32,
        lambda_nm: f64,
    ) -> Result<MaterialGridInput, String> {
        let e = self
            .sets
            .iter_mut()
            .find(|e| e.handle == handle)
            .ok_or_else(|| format!("no dataset {handle} is open"))?;
        let Some(grid) = &e.grid else {
            return Err(format!(
                "{}: a material fit of every cell needs a MERL file",
                e.name
            ));
        };
        let channel = merl_channel(lambda_nm)?;
        let cells = specula_data::merl::CELLS;
        let valid = grid.raw()[channel * cells..(channel + 1) * cells]
            .iter()
            .filter(|v| **v >= 0.0)
            .count();
        let note = format!(
            "MERL channel {} ({lambda_nm} nm): every valid cell at its node directions, {valid} \
             cells (as specula fit --material {} --merl-channel {})",
            specula_data::merl::CHANNEL_NAMES[channel],
            e.name,
            specula_data::merl::CHANNEL_NAMES[channel]
        );
        let input = MaterialGridInput {
            values: grid.raw().to_vec(),
            channel,
            name: e.name.clone(),
            note,
        };
        e.material_points = None;
        Ok(input)
    }

    /// The points of `handle`'s last material fit asked for, as a dataset.
    ///
    /// # Errors
    /// No such dataset, or no material fit asked for.
    pub fn material_points_of(&self, handle: u32) -> Result<&Dataset, String> {
        let e = self.entry(handle)?;
        e.material_points.as_ref().ok_or_else(|| {
            if e.grid.is_some() && e.material.is_some() {
                format!(
                    "{}: the material fit took every valid cell of the file: the file itself is \
                     its points (specula fit --material reads it)",
                    e.name
                )
            } else {
                format!("{}: no material fit's points yet", e.name)
            }
        })
    }

    /// Keeps a material fit of `handle` (its model is then drawn in the hemisphere view).
    ///
    /// # Errors
    /// No such dataset.
    pub fn set_material(&mut self, handle: u32, kept: MaterialKept) -> Result<(), String> {
        let e = self
            .sets
            .iter_mut()
            .find(|e| e.handle == handle)
            .ok_or_else(|| format!("no dataset {handle} is open"))?;
        e.material = Some(kept);
        Ok(())
    }

    /// The material fit of `handle` as `specula fit --material --json` writes it (one
    /// material, no per-curve comparison: as with `--no-curves`).
    ///
    /// # Errors
    /// No such dataset or no material fit; a request that does not resolve.
    pub fn material_document(&self, handle: u32) -> Result<serde_json::Value, String> {
        let e = self.entry(handle)?;
        let kept = e
            .material
            .as_ref()
            .ok_or_else(|| format!("{}: no material fit to export", e.name))?;
        let (_, cfg) = kept.request.resolve()?;
        let m = &kept.fit;
        let comparison = specula_analysis::MaterialComparison {
            material: m.clone(),
            curves: Vec::new(),
            rows: Vec::new(),
            drift: None,
        };
        Ok(serde_json::json!({
            "schema": "specula-fit-material",
            "version": crate::export::FIT_SCHEMA_VERSION,
            "input": e.name,
            "model": m.spec.name(),
            "spec": m.spec,
            "residuals": cfg.scale,
            "sharing": m.sharing,
            "assumed_lambda_nm": null,
            "filter": kept.request.filter,
            "materials": [comparison],
            "failures": [],
        }))
    }
}

/// The panel's view of a material fit.
pub fn material_shown(kept: &MaterialKept) -> MaterialShown {
    let f = &kept.fit;
    let nan = |v: Option<f64>| v.unwrap_or(f64::NAN);
    let expanded = f
        .report
        .params
        .iter()
        .map(|p| {
            f.uncertainty
                .params
                .iter()
                .find(|u| u.name == p.name)
                .and_then(|u| u.expanded)
                .unwrap_or(f64::NAN)
        })
        .collect();
    let what = if f.weighted { "χ²" } else { "SSE" };
    MaterialShown {
        names: f.report.params.iter().map(|p| p.name.clone()).collect(),
        values: f.report.params.iter().map(|p| p.value).collect(),
        stderrs: f.report.params.iter().map(|p| nan(p.stderr)).collect(),
        expanded,
        theta_i_deg: f.per_theta_i.iter().map(|r| r.at).collect(),
        residual_n: f.per_theta_i.iter().map(|r| r.n).collect(),
        residual_mean: f.per_theta_i.iter().map(|r| r.mean).collect(),
        residual_rms: f.per_theta_i.iter().map(|r| r.rms).collect(),
        title: format!("Material fit of {} — {}", f.sample, f.model_name),
        stats: format!(
            "{what} {} (residuals {}), {} points used, {} start{}",
            specula_charts::fmt_value(f.report.sse),
            specula_analysis::Choice::name(f.scale),
            f.n_used,
            f.n_starts,
            if f.n_starts == 1 { "" } else { "s" }
        ),
        points: kept.note.clone(),
    }
}

#[wasm_bindgen]
impl Explorer {
    /// Keeps a MERL file's grid (its 3 × 1 458 000 stored values, as the worker's parse
    /// returns them) with dataset `handle`.
    ///
    /// # Errors
    /// No such dataset, or not 3 × 1 458 000 values.
    pub fn attach_merl(&mut self, handle: u32, raw: Vec<f64>) -> Result<(), JsError> {
        let grid = specula_data::merl::MerlGrid::from_raw(raw).map_err(js_error)?;
        self.attach_grid(handle, grid).map_err(|e| JsError::new(&e))
    }

    /// Whether dataset `handle` has a MERL grid (a full hemisphere at any θi).
    pub fn has_grid(&self, handle: u32) -> bool {
        self.entry(handle).is_ok_and(|e| e.grid.is_some())
    }

    /// Whether dataset `handle` has a material fit (the hemisphere view can show its model).
    pub fn has_material(&self, handle: u32) -> bool {
        self.entry(handle).is_ok_and(|e| e.material.is_some())
    }

    /// Draws hemisphere view `v` into `canvas` (sized to its CSS box × the device-pixel
    /// ratio); what was drawn.
    ///
    /// # Errors
    /// No such dataset, sample, analyzer or channel; a model or residual without a
    /// material fit; a drawing failure.
    pub fn draw_hemisphere(
        &mut self,
        canvas: &HtmlCanvasElement,
        v: &HemisphereView,
    ) -> Result<HemisphereDrawn, JsError> {
        let (chart, drawn) = self.hemisphere_chart(v).map_err(|e| JsError::new(&e))?;
        self.draw_hemisphere_chart(canvas, v, chart, drawn)
    }

    /// Draws `chart` of view `v` (which resolved `drawn`) on `canvas` and keeps its hover
    /// targets and disc, as [`Explorer::draw_hemisphere`] does.
    ///
    /// # Errors
    /// As [`Explorer::draw_hemisphere_chart_on`]; no 2D context.
    pub(crate) fn draw_hemisphere_chart(
        &mut self,
        canvas: &HtmlCanvasElement,
        v: &HemisphereView,
        chart: specula_charts::HemisphereChart,
        drawn: HemisphereDrawn,
    ) -> Result<HemisphereDrawn, JsError> {
        let scale = fit_backing_store(canvas);
        let backend = CanvasBackend::with_canvas_object(canvas.clone())
            .ok_or_else(|| JsError::new("the canvas has no 2D context"))?;
        let root = backend.into_drawing_area();
        let drawing = Self::draw_hemisphere_chart_on(&root, v, chart, drawn, scale)
            .map_err(|e| JsError::new(&e))?;
        let drawn = self.keep_hemisphere(drawing, scale);
        root.present().map_err(js_error)?;
        Ok(drawn)
    }

    /// Hemisphere view `v` into `canvas` at `width_px` × `height_px`, text and lines
    /// `scale` times their screen size (the PNG export).
    ///
    /// # Errors
    /// As [`Explorer::draw_hemisphere`], and a size or scale that is not positive.
    pub fn draw_hemisphere_image(
        &self,
        canvas: &HtmlCanvasElement,
        v: &HemisphereView,
        width_px: u32,
        height_px: u32,
        scale: f64,
    ) -> Result<(), JsError> {
        if width_px == 0 || height_px == 0 || !(scale.is_finite() && scale > 0.0) {
            return Err(JsError::new(&format!(
                "an image needs a positive size and scale, not {width_px} × {height_px} px at ×{scale}"
            )));
        }
        canvas.set_width(width_px);
        canvas.set_height(height_px);
        let backend = CanvasBackend::with_canvas_object(canvas.clone())
            .ok_or_else(|| JsError::new("the canvas has no 2D context"))?;
        let root = backend.into_drawing_area();
        self.draw_hemisphere_on(&root, v, scale)
            .map_err(|e| JsError::new(&e))?;
        root.present().map_err(js_error)
    }

    /// Hemisphere view `v` as an SVG document of `width` × `height` px.
    ///
    /// # Errors
    /// As [`Explorer::draw_hemisphere`].
    pub fn hemisphere_svg(
        &self,
        v: &HemisphereView,
        width: u32,
        height: u32,
    ) -> Result<String, JsError> {
        let mut out = String::new();
        {
            let root = SVGBackend::with_string(&mut out, (width, height)).into_drawing_area();
            self.draw_hemisphere_on(&root, v, 1.0)
                .map_err(|e| JsError::new(&e))?;
            root.present().map_err(js_error)?;
        }
        Ok(out)
    }

    /// The cell under CSS pixel (x, y) of the last drawn disc, as its centre `[θr, φr]`
    /// in degrees ([`hemisphere_cell`]); `None` off the disc or when the last drawing was
    /// not a disc.
    pub fn hemisphere_direction(&self, css_x: f64, css_y: f64) -> Option<Vec<f64>> {
        self.direction_under(css_x, css_y).map(|(t, p)| {
            let (t, p) = hemisphere_cell(t, p);
            vec![t, p]
        })
    }

    /// Adds the plane through φr of view `v`'s data as a one-curve dataset
    /// ([`Explorer::add_plane_slice`]); its handle.
    ///
    /// # Errors
    /// As [`Explorer::add_plane_slice`].
    pub fn plane_slice(&mut self, v: &HemisphereView, phi_r_deg: f64) -> Result<u32, JsError> {
        self.add_plane_slice(v, phi_r_deg)
            .map_err(|e| JsError::new(&e))
    }

    /// The points of a material fit ([`Explorer::material_input_of`]).
    ///
    /// # Errors
    /// As [`Explorer::material_input_of`].
    pub fn material_input(
        &mut self,
        handle: u32,
        sample: &str,
        pol: &str,
        lambda_nm: f64,
    ) -> Result<MaterialInput, JsError> {
        self.take_material_input(handle, sample, pol, lambda_nm)
            .map_err(|e| JsError::new(&e))
    }

    /// The grid of a MERL file for a material fit of every valid cell
    /// ([`Explorer::material_grid_input_of`]).
    ///
    /// # Errors
    /// As [`Explorer::material_grid_input_of`].
    pub fn material_grid_input(
        &mut self,
        handle: u32,
        lambda_nm: f64,
    ) -> Result<MaterialGridInput, JsError> {
        self.material_grid_input_of(handle, lambda_nm)
            .map_err(|e| JsError::new(&e))
    }

    /// The points of the last material fit of `handle` as the project's CSV (what
    /// `specula fit --material` reads: the same points in the same order).
    ///
    /// # Errors
    /// No such dataset or points; a write failure.
    pub fn material_points_csv(&self, handle: u32) -> Result<String, JsError> {
        let ds = self
            .material_points_of(handle)
            .map_err(|e| JsError::new(&e))?;
        let mut out = Vec::new();
        specula_data::write(ds, specula_data::Format::Csv, &mut out).map_err(js_error)?;
        String::from_utf8(out).map_err(js_error)
    }

    /// Keeps the material fit a worker returned (`work::material_fit`'s JSON) for
    /// `handle`, made from points described by `note` with the fit request `request`
    /// (JSON); the panel's view of it.
    ///
    /// # Errors
    /// Bad JSON, no such dataset.
    pub fn set_material_fit(
        &mut self,
        handle: u32,
        fit: &str,
        note: &str,
        request: &str,
    ) -> Result<MaterialShown, JsError> {
        let fit: specula_analysis::MaterialFit = serde_json::from_str(fit).map_err(js_error)?;
        let request = crate::work::fit_request(request).map_err(|e| JsError::new(&e))?;
        let kept = MaterialKept {
            fit,
            note: note.to_string(),
            request,
        };
        let shown = material_shown(&kept);
        self.set_material(handle, kept)
            .map_err(|e| JsError::new(&e))?;
        Ok(shown)
    }

    /// The material fit of `handle` as the JSON file `specula fit --material --json`
    /// writes ([`Explorer::material_document`]).
    ///
    /// # Errors
    /// As [`Explorer::material_document`].
    pub fn material_fit_json(&self, handle: u32) -> Result<String, JsError> {
        let doc = self
            .material_document(handle)
            .map_err(|e| JsError::new(&e))?;
        serde_json::to_string_pretty(&doc).map_err(js_error)
    }
}
