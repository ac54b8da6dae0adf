//! # specula-figures — every figure of Specula, assembled once
//!
//! A figure is a [`View`] (what to draw: a serde tagged enum, the page's JSON and the
//! CLI's options alike) and the data it is drawn from ([`Data`]: a dataset, its fits, a
//! compared dataset, the sliders' model). [`scene`] turns the two into a
//! [`specula_charts::Chart`] — which curves, cells and panels, titled, labelled and
//! coloured — and says what it resolved ([`Drawn`]: the λ and θi of the grid drawn, the θr
//! axis, the sentences on what was drawn in place of what was asked). The callers bring
//! the backend: the explorer draws the chart into a canvas or SVG, `specula plot` into a
//! PNG or SVG file, both with [`specula_charts::draw_chart`].
//!
//! Here, once: the explorer's six views ([`View::Curves`], [`View::Map`],
//! [`View::Family`], [`View::Fit`], [`View::Spectra`], [`View::Polar`]), the paper's
//! Figs. 1–5 ([`View::Paper`]), the page's first paint ([`first_paint`]), the model curve
//! and its one θr grid ([`model_curve`], [`MODEL_STEP_DEG`]), the log residuals, the
//! parameter spectra, the map set-up and the defaults ([`DEFAULT_LAMBDA_NM`],
//! [`DEFAULT_THETA_I_DEG`], [`FAMILY_LAMBDA_NM`]).
//!
//! Architecture invariant: no I/O and no backend — descriptions in, chart descriptions
//! out; builds for wasm32 (the explorer calls it in the page). Fig. 5 fits the two models
//! it draws (specula-analysis), as the paper's figure does.

mod explore;
mod model;
mod paper;
mod view;

pub mod first_paint;

pub use explore::{resolve_pols, resolve_samples};
pub use model::{MODEL_LIMIT_DEG, MODEL_STEP_DEG, log_residuals, model_curve};
pub use paper::{paper_size_px, paper_theme};
pub use view::{At, PaperView, SpectraView, View};

use serde::Serialize;
use specula_analysis::CurveFit;
use specula_brdf::{Model, Polarization};
use specula_charts::{Chart, Theme};
use specula_data::Dataset;

/// The paper's wavelength for Figs. 1, 2 and 5 and the explorer's starting λ, nm.
pub const DEFAULT_LAMBDA_NM: f64 = 1550.0;
/// The paper's incidence for Figs. 1, 2 and 5 and the explorer's starting θi, degrees.
pub const DEFAULT_THETA_I_DEG: f64 = 30.0;
/// The paper's wavelength for the θi families of Figs. 3 and 4, nm.
pub const FAMILY_LAMBDA_NM: f64 = 1500.0;

/// What a view is drawn from.
#[derive(Clone, Copy, Debug)]
pub struct Data<'a> {
    pub dataset: &'a Dataset,
    /// Fits of the dataset's curves (the fit and spectra views draw those of their curve).
    pub fits: &'a [CurveFit],
    /// Another dataset whose curves of the same samples, analyzers, λ and θi are drawn as
    /// markers over these (curves and polar views).
    pub overlay: Option<Overlay<'a>>,
    /// A model drawn over one curve only (the explorer's sliders).
    pub extra: Option<&'a ExtraModel>,
}

impl<'a> Data<'a> {
    /// A dataset alone: no fits, nothing compared, no extra model.
    pub fn of(dataset: &'a Dataset) -> Self {
        Data {
            dataset,
            fits: &[],
            overlay: None,
            extra: None,
        }
    }
}

/// A compared dataset and the name its series are labelled with.
#[derive(Clone, Copy, Debug)]
pub struct Overlay<'a> {
    pub name: &'a str,
    pub dataset: &'a Dataset,
}

/// A model and the one curve it belongs to (sample id, analyzer, λ, θi of the grid): drawn
/// over that curve only, dashed in the foreground colour, labelled `label`.
#[derive(Clone, Debug)]
pub struct ExtraModel {
    pub label: String,
    pub sample: String,
    pub pol: Polarization,
    pub lambda_nm: f64,
    pub theta_i_deg: f64,
    pub model: Model,
}

impl ExtraModel {
    fn belongs_to(&self, sample: &str, pol: Polarization, lambda_nm: f64, ti: f64) -> bool {
        self.sample == sample
            && self.pol == pol
            && self.lambda_nm == lambda_nm
            && self.theta_i_deg == ti
    }
}

/// What a drawing resolved: the grid point drawn, how many series and points, the θr
/// axis, and what the page should tell the user about the drawing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Drawn {
    /// The λ of the grid drawn (`None` for a figure over every λ, Fig. 2).
    pub lambda_nm: Option<f64>,
    /// The θi of the grid drawn (`None` for a figure over several, Figs. 3–4).
    pub theta_i_deg: Option<f64>,
    pub series: usize,
    pub points: usize,
    /// The θr axis drawn (`None` for views over λ).
    pub theta_r_range_deg: Option<(f64, f64)>,
    /// Sentences on what was drawn in place of what was asked for (a compared dataset
    /// without these samples, a view with nothing to draw yet, a fit that failed).
    pub notes: Vec<String>,
}

/// A chart to draw and what it resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub chart: Chart,
    pub drawn: Drawn,
}

/// The chart of `view` drawn from `data`; measured points and the extra model take
/// `theme`'s foreground colour.
///
/// # Errors
/// An unknown sample or analyzer, an empty dataset, a paper figure other than 1–5.
pub fn scene(view: &View, data: &Data<'_>, theme: &Theme) -> Result<Scene, String> {
    match view {
        View::Paper(p) => paper::scene(p, data.dataset),
        _ => explore::scene(view, data, theme),
    }
}
