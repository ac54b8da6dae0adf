//! `specula plot`: the paper's figures (PNG or SVG), drawn by specula-charts with text in
//! its embedded DejaVu Sans, so no system font is needed.
//!
//! * Fig. 1 — log BRDF^s and BRDF^p vs θr for every sample at θi = 30°, 1550 nm.
//! * Fig. 2 — θr × λ maps of log₁₀ BRDF at θi = 30°, s (top row) and p (bottom row), one
//!   column per sample, one colour scale and its colour bar.
//! * Figs. 3, 4 — BRDF^s (3) / BRDF^p (4) vs θr for the θi of 10°, 20°, …, 80° present in
//!   the data (all θi if none of those is), at 1500 nm, one panel per sample.
//! * Fig. 5 — measured BRDF^s and the fitted Beckmann and paper-exponential models with
//!   their SSE (unweighted log-space fits, like the paper's SSE), one panel per sample,
//!   θi = 30°, 1550 nm.
//!
//! Wavelengths and angles not in the data are replaced by the nearest present (the titles
//! say which are drawn). Only θr ≥ 0 is drawn, as in the paper.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use specula_analysis::{CurveData, FitConfig, ModelSpec, fit_curve};
use specula_brdf::{Distribution, Polarization};
use specula_charts::scenes::{
    brdf_vs_theta_r, curve_points, family_over_theta_i, nearest, paper_family_theta_i,
    sample_label, theta_r_lambda_cells,
};
use specula_charts::{
    Axis, CurvesChart, MapChart, Mark, Series, Theme, color, draw_colour_bar, draw_curves, draw_map,
};
use specula_data::{Dataset, SampleIdx};

use crate::commands::load;
use crate::{CliError, PlotArgs};

type PlotResult = Result<(), String>;

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("drawing failed: {e:?}")
}

/// The figures' theme: white, at 1.4× the screen sizes (the figures are large).
fn theme() -> Theme {
    Theme::light(1.4)
}

/// The samples to draw.
fn samples(ds: &Dataset, only: Option<&str>, file: &Path) -> Result<Vec<SampleIdx>, CliError> {
    match only {
        None => Ok(ds.samples_present()),
        Some(id) => ds.sample_by_id(id).map(|i| vec![i]).ok_or_else(|| {
            let ids: Vec<String> = ds
                .samples_present()
                .iter()
                .map(|&i| ds.samples()[i as usize].id.clone())
                .collect();
            CliError::Input(format!(
                "{}: no sample {id:?} (samples in the file: {})",
                file.display(),
                crate::input::abbreviate(&ids)
            ))
        }),
    }
}

fn log_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    series: Vec<Series>,
) -> PlotResult {
    draw_curves(
        area,
        &theme(),
        &CurvesChart::log_brdf_vs_theta_r(caption, series),
    )
    .map(drop)
}

/// What the figure needs from the data, resolved once.
struct Ctx<'a> {
    ds: &'a Dataset,
    samples: Vec<SampleIdx>,
    wavelength: Option<f64>,
    theta_i: Option<f64>,
}

impl Ctx<'_> {
    fn lambda(&self, default: f64) -> Option<f64> {
        nearest(
            &self.ds.wavelengths_nm(),
            self.wavelength.unwrap_or(default),
        )
    }
    fn theta_i(&self, default: f64) -> Option<f64> {
        nearest(
            &self.ds.theta_i_values_deg(),
            self.theta_i.unwrap_or(default),
        )
    }
}

fn fig1<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, cx: &Ctx<'_>) -> PlotResult {
    let l = cx.lambda(1550.0).ok_or("no wavelengths in the data")?;
    let ti = cx.theta_i(30.0).ok_or("no incidence angles in the data")?;
    let root = root
        .titled(
            &format!("Fig. 1 — BRDF vs θr at θi = {ti}°, λ = {l} nm"),
            theme().text(20.0),
        )
        .map_err(err)?;
    let panels = root.split_evenly((1, 2));
    for (k, (pol, name)) in [
        (Polarization::S, "(a) BRDF^s"),
        (Polarization::P, "(b) BRDF^p"),
    ]
    .into_iter()
    .enumerate()
    {
        let mut series = brdf_vs_theta_r(cx.ds, &cx.samples, &[pol], l, ti, 0.0);
        for s in &mut series {
            s.mark = Mark::Line;
        }
        for (s, &idx) in series.iter_mut().zip(&cx.samples) {
            s.label = sample_label(cx.ds, idx);
        }
        log_panel(&panels[k], name, series)?;
    }
    Ok(())
}

fn fig34<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    cx: &Ctx<'_>,
    pol: Polarization,
    number: u8,
) -> PlotResult {
    let l = cx.lambda(1500.0).ok_or("no wavelengths in the data")?;
    let tis = match cx.theta_i {
        Some(t) => nearest(&cx.ds.theta_i_values_deg(), t)
            .into_iter()
            .collect(),
        None => paper_family_theta_i(cx.ds),
    };
    let root = root
        .titled(
            &format!(
                "Fig. {number} — BRDF^{} vs θr for θi = {}°, λ = {l} nm",
                pol.name(),
                tis.iter()
                    .map(|t| t.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            theme().text(19.0),
        )
        .map_err(err)?;
    let panels = grid(&root, cx.samples.len());
    for (panel, &s) in panels.iter().zip(&cx.samples) {
        let mut series = family_over_theta_i(cx.ds, s, pol, l, &tis, 0.0);
        for s in &mut series {
            s.mark = Mark::Line;
        }
        log_panel(panel, &sample_label(cx.ds, s), series)?;
    }
    Ok(())
}

/// Panels for `n` samples: 1×1, 1×2, 2×2, 2×3, …
fn grid<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    n: usize,
) -> Vec<DrawingArea<DB, Shift>> {
    let cols = match n {
        0 | 1 => 1,
        2..=4 => 2,
        _ => 3,
    };
    let rows = n.div_ceil(cols).max(1);
    root.split_evenly((rows, cols))
}

fn fig5<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, cx: &Ctx<'_>) -> PlotResult {
    let l = cx.lambda(1550.0).ok_or("no wavelengths in the data")?;
    let ti = cx.theta_i(30.0).ok_or("no incidence angles in the data")?;
    let root = root
        .titled(
            &format!("Fig. 5 — measured BRDF^s and fits, θi = {ti}°, λ = {l} nm (SSE of the unweighted log residuals)"),
            theme().text(18.0),
        )
        .map_err(err)?;
    let panels = grid(&root, cx.samples.len());
    let specs = [
        ModelSpec::paper(Distribution::Beckmann),
        ModelSpec::paper(Distribution::PaperExponential),
    ];
    let names = ["Beckmann", "exponential"];
    for (panel, &s) in panels.iter().zip(&cx.samples) {
        let (Some(c), Some(measured)) = (
            cx.ds.curve(s, Polarization::S, l, ti),
            curve_points(cx.ds, s, Polarization::S, l, ti, 0.0),
        ) else {
            continue;
        };
        let c = CurveData::from_view(cx.ds, &c);
        let mut series = vec![Series {
            label: "measured".into(),
            color: theme().foreground,
            mark: Mark::Markers,
            points: measured,
        }];
        for (k, spec) in specs.iter().enumerate() {
            // Unweighted, as the paper's SSE: with σ weights the few brightest points
            // (smallest relative σ) dominate a misspecified fit.
            let cfg = FitConfig {
                use_sigma: false,
                ..FitConfig::default()
            };
            match fit_curve(&c, spec, &cfg) {
                Ok(fit) => {
                    let Ok(model) = fit.model() else { continue };
                    let pts: Vec<(f64, f64)> = (0..=352)
                        .map(|i| f64::from(i) * 0.25)
                        .filter_map(|tr| {
                            model
                                .eval_in_plane(ti, tr, l, Polarization::S)
                                .ok()
                                .filter(|f| *f > 0.0 && f.is_finite())
                                .map(|f| (tr, f))
                        })
                        .collect();
                    series.push(Series {
                        label: format!("{} (SSE {:.3e})", names[k], fit.sse()),
                        color: color(k),
                        mark: Mark::Line,
                        points: pts,
                    });
                }
                Err(e) => eprintln!("{}: {} fit failed: {e}", sample_label(cx.ds, s), names[k]),
            }
        }
        log_panel(panel, &sample_label(cx.ds, s), series)?;
    }
    Ok(())
}

fn fig2<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, cx: &Ctx<'_>) -> PlotResult {
    let ti = cx.theta_i(30.0).ok_or("no incidence angles in the data")?;
    if cx.ds.wavelengths_nm().is_empty() {
        return Err("no wavelengths in the data".into());
    }
    let pols = [Polarization::S, Polarization::P];
    let mut maps: Vec<MapChart> = Vec::new();
    for (pi, pol) in pols.iter().enumerate() {
        for (si, &s) in cx.samples.iter().enumerate() {
            let letter = char::from(b'a' + u8::try_from(pi * cx.samples.len() + si).unwrap_or(25));
            maps.push(MapChart {
                title: format!("({letter}) {} {}", sample_label(cx.ds, s), pol.name()),
                x: Axis::new("θr", "°"),
                y: Axis::new("λ", "nm"),
                value: Axis::new("log₁₀ BRDF", "log₁₀ sr⁻¹"),
                cells: theta_r_lambda_cells(cx.ds, s, *pol, ti, 0.0),
                v_range: None,
                colour_bar: false,
                x_marks: Vec::new(),
            });
        }
    }
    // One colour scale for every panel.
    let (mut vmin, mut vmax) = (f64::INFINITY, f64::NEG_INFINITY);
    for m in &maps {
        let (a, b) = m.value_range();
        vmin = vmin.min(a);
        vmax = vmax.max(b);
    }
    if !(vmin.is_finite() && vmax > vmin) {
        (vmin, vmax) = (-3.0, 1.0);
    }
    let root = root
        .titled(
            &format!("Fig. 2 — log₁₀ BRDF over θr × λ at θi = {ti}° (top: s, bottom: p)"),
            theme().text(19.0),
        )
        .map_err(err)?;
    let (maps_area, bar_area) = root.split_horizontally(root.dim_in_pixel().0.saturating_sub(150));
    let panels = maps_area.split_evenly((2, cx.samples.len().max(1)));
    for (panel, mut m) in panels.iter().zip(maps) {
        m.v_range = Some((vmin, vmax));
        draw_map(panel, &theme(), &m)?;
    }
    draw_colour_bar(
        &bar_area,
        &theme(),
        &Axis::new("log₁₀ BRDF", "log₁₀ sr⁻¹"),
        (vmin, vmax),
    )
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, figure: u8, cx: &Ctx<'_>) -> PlotResult {
    root.fill(&theme().background).map_err(err)?;
    match figure {
        1 => fig1(root, cx),
        2 => fig2(root, cx),
        3 => fig34(root, cx, Polarization::S, 3),
        4 => fig34(root, cx, Polarization::P, 4),
        5 => fig5(root, cx),
        _ => Err(format!("no figure {figure} (1–5)")),
    }?;
    root.present().map_err(err)
}

pub fn plot(a: &PlotArgs) -> Result<(), CliError> {
    specula_charts::register_embedded_font();
    let ext = a
        .out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    if ext != "png" && ext != "svg" {
        return Err(CliError::Input(format!(
            "{}: the output must be .png or .svg",
            a.out.display()
        )));
    }
    let ds = load(&a.file, &a.read, a.wavelength)?;
    let cx = Ctx {
        ds: &ds,
        samples: samples(&ds, a.read.sample.as_deref(), &a.file)?,
        wavelength: a.wavelength,
        theta_i: a.read.theta_i,
    };
    let size = match a.figure {
        2 => (1800, 900),
        1 => (1600, 700),
        _ => (1400, 1050),
    };
    let res = if ext == "png" {
        let root = BitMapBackend::new(&a.out, size).into_drawing_area();
        draw(&root, a.figure, &cx)
    } else {
        let root = SVGBackend::new(&a.out, size).into_drawing_area();
        draw(&root, a.figure, &cx)
    };
    res.map_err(|e| CliError::Internal(format!("{}: {e}", a.out.display())))?;
    eprintln!("{}: figure {} written", a.out.display(), a.figure);
    Ok(())
}
