//! `specula plot`: the paper's figures with plotters (PNG or SVG), text in the embedded
//! DejaVu Sans (assets/, Bitstream Vera license), so no system font is needed.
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
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;
use specula_analysis::{CurveData, FitConfig, ModelSpec, fit_curve};
use specula_brdf::{Distribution, Polarization};
use specula_data::{Dataset, SampleIdx};

use crate::commands::load;
use crate::{CliError, PlotArgs};

const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

static FONT_ONCE: Once = Once::new();

fn register_font() {
    FONT_ONCE.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            // The bytes are the font file compiled in; registering cannot fail for them.
            let _ = plotters::style::register_font(FAMILY, style, FONT);
        }
    });
}

/// Ten distinguishable colours (the "tab10" palette).
const COLORS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn color(i: usize) -> RGBColor {
    COLORS[i % COLORS.len()]
}

/// Viridis, interpolated between five anchors; t in [0, 1].
fn viridis(t: f64) -> RGBColor {
    const A: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let (a, b) = (A[i], A[i + 1]);
    let mix = |u: f64, v: f64| (u + (v - u) * f).round().clamp(0.0, 255.0) as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

type PlotResult = Result<(), String>;

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("drawing failed: {e:?}")
}

fn nearest(values: &[f64], target: f64) -> Option<f64> {
    values
        .iter()
        .copied()
        .min_by(|a, b| (a - target).abs().total_cmp(&(b - target).abs()))
}

/// The samples to draw.
fn samples(ds: &Dataset, only: Option<&str>, file: &Path) -> Result<Vec<SampleIdx>, CliError> {
    match only {
        None => Ok(ds.samples_present()),
        Some(id) => ds
            .sample_by_id(id)
            .map(|i| vec![i])
            .ok_or_else(|| CliError::Input(format!("{}: no sample {id:?}", file.display()))),
    }
}

fn sample_label(ds: &Dataset, s: SampleIdx) -> String {
    let sm = &ds.samples()[s as usize];
    match sm.ra_um {
        Some(ra) => format!("{} (Ra {ra} µm)", sm.id),
        None => sm.id.clone(),
    }
}

fn curve(ds: &Dataset, s: SampleIdx, pol: Polarization, l: f64, ti: f64) -> Option<CurveData> {
    ds.curve(s, pol, l, ti)
        .map(|v| CurveData::from_view(ds, &v))
}

/// (θr, f) with θr ≥ 0 and f > 0 (log axes).
fn positive_points(c: &CurveData) -> Vec<(f64, f64)> {
    c.theta_r_deg
        .iter()
        .zip(&c.brdf)
        .filter(|(t, f)| **t >= 0.0 && **f > 0.0 && f.is_finite())
        .map(|(&t, &f)| (t, f))
        .collect()
}

fn log_range(points: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in points.filter(|v| *v > 0.0 && v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return (1e-3, 1.0);
    }
    let lo = 10f64.powf(lo.log10().floor());
    let hi = 10f64.powf(hi.log10().ceil());
    if hi > lo {
        (lo, hi)
    } else {
        (lo / 10.0, hi * 10.0)
    }
}

/// One log-BRDF vs θr panel with labelled series.
struct Series {
    label: String,
    color: RGBColor,
    points: Vec<(f64, f64)>,
    /// Draw as markers (measured) instead of a line (model).
    markers: bool,
}

fn log_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    series: &[Series],
) -> PlotResult {
    let (lo, hi) = log_range(series.iter().flat_map(|s| s.points.iter().map(|p| p.1)));
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FAMILY, 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..90f64, (lo..hi).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("θr (°)")
        .y_desc("BRDF (sr⁻¹)")
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 17))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .x_labels(10)
        .draw()
        .map_err(err)?;
    for s in series {
        let c = s.color;
        if s.markers {
            chart
                .draw_series(
                    s.points
                        .iter()
                        .map(|&(x, y)| Circle::new((x, y), 3, c.filled())),
                )
                .map_err(err)?
                .label(s.label.clone())
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
        } else {
            chart
                .draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(2)))
                .map_err(err)?
                .label(s.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FAMILY, 14))
        .draw()
        .map_err(err)?;
    Ok(())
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
            (FAMILY, 28),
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
        let series: Vec<Series> = cx
            .samples
            .iter()
            .enumerate()
            .filter_map(|(i, &s)| {
                let c = curve(cx.ds, s, pol, l, ti)?;
                Some(Series {
                    label: sample_label(cx.ds, s),
                    color: color(i),
                    points: positive_points(&c),
                    markers: false,
                })
            })
            .collect();
        log_panel(&panels[k], name, &series)?;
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
    let all = cx.ds.theta_i_values_deg();
    let mut tis: Vec<f64> = all
        .iter()
        .copied()
        .filter(|t| (t / 10.0 - (t / 10.0).round()).abs() < 1e-9 && (10.0..=80.0).contains(t))
        .collect();
    if let Some(t) = cx.theta_i {
        tis = nearest(&all, t).into_iter().collect();
    } else if tis.is_empty() {
        tis = all;
    }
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
            (FAMILY, 26),
        )
        .map_err(err)?;
    let panels = grid(&root, cx.samples.len());
    for (panel, &s) in panels.iter().zip(&cx.samples) {
        let series: Vec<Series> = tis
            .iter()
            .enumerate()
            .filter_map(|(i, &ti)| {
                let c = curve(cx.ds, s, pol, l, ti)?;
                Some(Series {
                    label: format!("θi = {ti}°"),
                    color: color(i),
                    points: positive_points(&c),
                    markers: false,
                })
            })
            .collect();
        log_panel(panel, &sample_label(cx.ds, s), &series)?;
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
        2 => 2,
        3 | 4 => 2,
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
            (FAMILY, 24),
        )
        .map_err(err)?;
    let panels = grid(&root, cx.samples.len());
    let specs = [
        ModelSpec::paper(Distribution::Beckmann),
        ModelSpec::paper(Distribution::PaperExponential),
    ];
    let names = ["Beckmann", "exponential"];
    for (panel, &s) in panels.iter().zip(&cx.samples) {
        let Some(c) = curve(cx.ds, s, Polarization::S, l, ti) else {
            continue;
        };
        let mut series = vec![Series {
            label: "measured".into(),
            color: RGBColor(0, 0, 0),
            points: positive_points(&c),
            markers: true,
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
                        .map(|i| i as f64 * 0.25)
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
                        points: pts,
                        markers: false,
                    });
                }
                Err(e) => eprintln!("{}: {} fit failed: {e}", sample_label(cx.ds, s), names[k]),
            }
        }
        log_panel(panel, &sample_label(cx.ds, s), &series)?;
    }
    Ok(())
}

/// One map cell: θr from, θr to, λ from, λ to, log₁₀ BRDF.
type Cell = (f64, f64, f64, f64, f64);

fn fig2<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, cx: &Ctx<'_>) -> PlotResult {
    let ti = cx.theta_i(30.0).ok_or("no incidence angles in the data")?;
    let lambdas = cx.ds.wavelengths_nm();
    if lambdas.is_empty() {
        return Err("no wavelengths in the data".into());
    }
    let pols = [Polarization::S, Polarization::P];
    // Cells: (sample column, pol row) -> (θr0, θr1, λ0, λ1, log10 f).
    let mut maps: Vec<Vec<Cell>> = Vec::new();
    let (mut vmin, mut vmax) = (f64::INFINITY, f64::NEG_INFINITY);
    let edges = |v: &[f64], i: usize| -> (f64, f64) {
        let lo = if i == 0 {
            v[0] - 0.5 * (v.get(1).map_or(1.0, |x| x - v[0]))
        } else {
            0.5 * (v[i - 1] + v[i])
        };
        let hi = if i + 1 == v.len() {
            v[i] + 0.5 * (if i > 0 { v[i] - v[i - 1] } else { 1.0 })
        } else {
            0.5 * (v[i] + v[i + 1])
        };
        (lo, hi)
    };
    for pol in pols {
        for &s in &cx.samples {
            let mut cells = Vec::new();
            for (li, &l) in lambdas.iter().enumerate() {
                let Some(c) = curve(cx.ds, s, pol, l, ti) else {
                    continue;
                };
                let pts = positive_points(&c);
                let trs: Vec<f64> = pts.iter().map(|p| p.0).collect();
                let (l0, l1) = edges(&lambdas, li);
                for (k, &(_, f)) in pts.iter().enumerate() {
                    let (t0, t1) = edges(&trs, k);
                    let v = f.log10();
                    vmin = vmin.min(v);
                    vmax = vmax.max(v);
                    cells.push((t0.max(0.0), t1.min(90.0), l0, l1, v));
                }
            }
            maps.push(cells);
        }
    }
    if !(vmin.is_finite() && vmax > vmin) {
        vmin = -3.0;
        vmax = 1.0;
    }
    let root = root
        .titled(
            &format!("Fig. 2 — log₁₀ BRDF over θr × λ at θi = {ti}° (top: s, bottom: p)"),
            (FAMILY, 26),
        )
        .map_err(err)?;
    let (maps_area, bar_area) = root.split_horizontally(root.dim_in_pixel().0.saturating_sub(130));
    let n = cx.samples.len().max(1);
    let panels = maps_area.split_evenly((2, n));
    let (lmin, lmax) = (
        lambdas[0] - 0.5 * (lambdas.get(1).map_or(1.0, |x| x - lambdas[0])),
        lambdas[lambdas.len() - 1] + 2.5,
    );
    for (pi, pol) in pols.iter().enumerate() {
        for (si, &s) in cx.samples.iter().enumerate() {
            let idx = pi * cx.samples.len() + si;
            let letter = (b'a' + idx as u8) as char;
            let mut chart = ChartBuilder::on(&panels[idx])
                .caption(
                    format!("({letter}) {} {}", sample_label(cx.ds, s), pol.name()),
                    (FAMILY, 18),
                )
                .margin(8)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(0f64..90f64, lmin..lmax)
                .map_err(err)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc("θr (°)")
                .y_desc("λ (nm)")
                .label_style((FAMILY, 13))
                .axis_desc_style((FAMILY, 15))
                .x_labels(6)
                .draw()
                .map_err(err)?;
            chart
                .draw_series(maps[idx].iter().map(|&(t0, t1, l0, l1, v)| {
                    Rectangle::new(
                        [(t0, l0), (t1, l1)],
                        viridis((v - vmin) / (vmax - vmin)).filled(),
                    )
                }))
                .map_err(err)?;
        }
    }
    // The colour bar.
    let mut bar = ChartBuilder::on(&bar_area)
        .caption("log₁₀ BRDF", (FAMILY, 16))
        .margin_top(40)
        .margin_bottom(50)
        .margin_left(10)
        .margin_right(10)
        .y_label_area_size(55)
        .build_cartesian_2d(0f64..1f64, vmin..vmax)
        .map_err(err)?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc("log₁₀ (BRDF / sr⁻¹)")
        .label_style((FAMILY, 13))
        .axis_desc_style((FAMILY, 14))
        .draw()
        .map_err(err)?;
    let steps = 100;
    bar.draw_series((0..steps).map(|i| {
        let a = vmin + (vmax - vmin) * i as f64 / steps as f64;
        let b = vmin + (vmax - vmin) * (i + 1) as f64 / steps as f64;
        Rectangle::new(
            [(0.0, a), (1.0, b)],
            viridis((i as f64 + 0.5) / steps as f64).filled(),
        )
    }))
    .map_err(err)?;
    Ok(())
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, figure: u8, cx: &Ctx<'_>) -> PlotResult {
    root.fill(&WHITE).map_err(err)?;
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
    register_font();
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
    let ds = load(&a.file)?;
    let cx = Ctx {
        ds: &ds,
        samples: samples(&ds, a.sample.as_deref(), &a.file)?,
        wavelength: a.wavelength,
        theta_i: a.theta_i,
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
