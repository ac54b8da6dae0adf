//! The view description: a serde enum tagged by `kind`, as the page sends it.

use serde::{Deserialize, Serialize};

use crate::{DEFAULT_LAMBDA_NM, DEFAULT_THETA_I_DEG};

/// One figure to draw. As JSON, `kind` names the variant and the fields of its
/// description sit beside it: `{"kind": "curves", "samples": ["1#"], "lambda_nm": 1550}`;
/// a missing field takes its default (every sample and analyzer, [`DEFAULT_LAMBDA_NM`],
/// [`DEFAULT_THETA_I_DEG`]), an unknown `kind` is an error naming the valid ones.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum View {
    /// BRDF vs θr for the samples × analyzers at (λ, θi) — the paper's Fig. 1 on one axis.
    Curves(At),
    /// A θr × λ map of log₁₀ BRDF of the first sample and analyzer at θi — Fig. 2's panel.
    Map(At),
    /// BRDF vs θr of the first sample and analyzer for every θi — Figs. 3–4's panel.
    Family(At),
    /// Measured points, the fits of that curve and their log residuals — Fig. 5 / S4.
    Fit(At),
    /// A fitted parameter against λ from per-λ fits.
    Spectra(SpectraView),
    /// The in-plane BRDF as a polar plot.
    Polar(At),
    /// One of the paper's Figs. 1–5, as `specula plot` draws it.
    Paper(PaperView),
}

/// Which curves a view draws: sample ids and analyzers (empty: all), the grid point
/// (the nearest present is drawn), and the θr axis when a figure fixes one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct At {
    pub samples: Vec<String>,
    /// `s`, `p`, `unpolarized` (or any spelling the data readers accept).
    pub pols: Vec<String>,
    pub lambda_nm: f64,
    pub theta_i_deg: f64,
    /// The θr axis, when a figure asks for a fixed one (the paper draws 0..90°); `None`
    /// draws the data's whole θr range, both sides of the normal.
    pub theta_r_range_deg: Option<(f64, f64)>,
}

impl Default for At {
    fn default() -> Self {
        At {
            samples: Vec::new(),
            pols: Vec::new(),
            lambda_nm: DEFAULT_LAMBDA_NM,
            theta_i_deg: DEFAULT_THETA_I_DEG,
            theta_r_range_deg: None,
        }
    }
}

/// The spectra view: its curves and the parameter drawn (`rho_d`, `rho_s`, `m`, `n`, …).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SpectraView {
    #[serde(flatten)]
    pub at: At,
    pub param: String,
}

impl Default for SpectraView {
    fn default() -> Self {
        SpectraView {
            at: At::default(),
            param: "m".into(),
        }
    }
}

/// One of the paper's figures: its number (1–5), the samples (empty: all), and the λ and
/// θi when not the figure's own (the nearest present is drawn).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PaperView {
    pub figure: u8,
    pub samples: Vec<String>,
    pub lambda_nm: Option<f64>,
    pub theta_i_deg: Option<f64>,
}

impl View {
    /// The view's curves ([`PaperView`] has none of this form).
    pub fn at(&self) -> Option<&At> {
        match self {
            View::Curves(a) | View::Map(a) | View::Family(a) | View::Fit(a) | View::Polar(a) => {
                Some(a)
            }
            View::Spectra(s) => Some(&s.at),
            View::Paper(_) => None,
        }
    }

    /// The view's curves, to change.
    pub fn at_mut(&mut self) -> Option<&mut At> {
        match self {
            View::Curves(a) | View::Map(a) | View::Family(a) | View::Fit(a) | View::Polar(a) => {
                Some(a)
            }
            View::Spectra(s) => Some(&mut s.at),
            View::Paper(_) => None,
        }
    }

    /// The view of `kind` (`curves`, `map`, …) with every default.
    ///
    /// # Errors
    /// An unknown kind, naming the valid ones.
    pub fn of_kind(kind: &str) -> Result<View, String> {
        Ok(match kind {
            "curves" => View::Curves(At::default()),
            "map" => View::Map(At::default()),
            "family" => View::Family(At::default()),
            "fit" => View::Fit(At::default()),
            "spectra" => View::Spectra(SpectraView::default()),
            "polar" => View::Polar(At::default()),
            "paper" => View::Paper(PaperView {
                figure: 1,
                ..PaperView::default()
            }),
            other => {
                return Err(format!(
                    "no view {other:?} (curves, map, family, fit, spectra, polar, paper)"
                ));
            }
        })
    }
}
