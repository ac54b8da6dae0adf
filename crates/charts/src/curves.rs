//! Curves against one variable: log BRDF vs θr (the paper's Figs. 1, 3–5), a residual
//! panel under fitted curves, and linear charts such as parameter spectra.

use plotters::coord::Shift;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::prelude::*;

use crate::{Hover, Mark, Series, Theme, err, fmt_tick, fmt_value, linear_range, log_range};

/// A named axis with its unit: labelled "name (unit)", read out as "name = v unit".
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    pub name: String,
    pub unit: String,
}

impl Axis {
    pub fn new(name: &str, unit: &str) -> Self {
        Axis {
            name: name.into(),
            unit: unit.into(),
        }
    }

    /// The axis label.
    pub fn desc(&self) -> String {
        if self.unit.is_empty() {
            self.name.clone()
        } else {
            format!("{} ({})", self.name, self.unit)
        }
    }

    fn read(&self, v: f64) -> String {
        let sep = if self.unit == "°" || self.unit.is_empty() {
            ""
        } else {
            " "
        };
        format!("{} = {}{sep}{}", self.name, fmt_value(v), self.unit)
    }
}

/// A chart of curves, optionally with a residual panel sharing its x axis.
#[derive(Clone, Debug, PartialEq)]
pub struct CurvesChart {
    pub title: String,
    pub x: Axis,
    pub y: Axis,
    /// Log y axis (whole decades) or linear.
    pub log_y: bool,
    /// The x range; `None` fits the data.
    pub x_range: Option<(f64, f64)>,
    pub series: Vec<Series>,
    /// Residual series (same x), drawn in a panel below when present.
    pub residuals: Option<(Axis, Vec<Series>)>,
}

impl CurvesChart {
    /// log BRDF (sr⁻¹) against θr (°) over 0..90°, as the paper draws it.
    pub fn log_brdf_vs_theta_r(title: impl Into<String>, series: Vec<Series>) -> Self {
        CurvesChart {
            title: title.into(),
            x: Axis::new("θr", "°"),
            y: Axis::new("BRDF", "sr⁻¹"),
            log_y: true,
            x_range: Some((0.0, 90.0)),
            series,
            residuals: None,
        }
    }
}

/// Draws `chart` on `area` (filled with the theme's background first).
///
/// # Errors
/// The backend's drawing errors, as text.
pub fn draw_curves<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    theme: &Theme,
    chart: &CurvesChart,
) -> Result<Vec<Hover>, String> {
    area.fill(&theme.background).map_err(err)?;
    let all_x = || {
        chart
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0))
    };
    let x_range = chart.x_range.unwrap_or_else(|| {
        let (lo, hi) = linear_range(all_x());
        (lo, hi)
    });
    let (main, resid) = match &chart.residuals {
        Some(r) if !r.1.is_empty() => {
            let h = area.dim_in_pixel().1;
            let (a, b) = area.split_vertically((f64::from(h) * 0.72).round() as u32);
            (a, Some((b, r)))
        }
        _ => (area.clone(), None),
    };
    let ys = chart
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1));
    let mut hovers = Vec::new();
    if chart.log_y {
        let (lo, hi) = log_range(ys);
        let mut cc = builder(&main, theme, &chart.title, resid.is_some())
            .build_cartesian_2d(x_range.0..x_range.1, (lo..hi).log_scale())
            .map_err(err)?;
        mesh(&mut cc, theme, &chart.x, &chart.y, resid.is_some(), |v| {
            format!("{v:.0e}")
        })?;
        draw_series(
            &mut cc,
            theme,
            &chart.series,
            &chart.x,
            &chart.y,
            &mut hovers,
        )?;
    } else {
        let (lo, hi) = linear_range(ys);
        let mut cc = builder(&main, theme, &chart.title, resid.is_some())
            .build_cartesian_2d(x_range.0..x_range.1, lo..hi)
            .map_err(err)?;
        mesh(&mut cc, theme, &chart.x, &chart.y, resid.is_some(), |v| {
            fmt_value(*v)
        })?;
        draw_series(
            &mut cc,
            theme,
            &chart.series,
            &chart.x,
            &chart.y,
            &mut hovers,
        )?;
    }
    if let Some((area, (axis, series))) = resid {
        let (lo, hi) = linear_range(
            series
                .iter()
                .flat_map(|s| s.points.iter().map(|p| p.1))
                .chain([0.0]),
        );
        let mut cc = ChartBuilder::on(&area)
            .margin_left(theme.px(12.0))
            .margin_right(theme.px(12.0))
            .margin_bottom(theme.px(8.0))
            .x_label_area_size(theme.px(40.0))
            .y_label_area_size(theme.px(64.0))
            .build_cartesian_2d(x_range.0..x_range.1, lo..hi)
            .map_err(err)?;
        mesh(&mut cc, theme, &chart.x, axis, false, |v| fmt_tick(*v))?;
        cc.draw_series(LineSeries::new(
            [(x_range.0, 0.0), (x_range.1, 0.0)],
            theme.foreground.mix(0.6).stroke_width(theme.px(1.0)),
        ))
        .map_err(err)?;
        let mut ignored = Vec::new();
        draw_series(&mut cc, theme, series, &chart.x, axis, &mut ignored)?;
        hovers.extend(ignored);
    }
    Ok(hovers)
}

fn builder<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    theme: &Theme,
    title: &str,
    above_residuals: bool,
) -> ChartBuilder<'a, 'b, DB> {
    let mut b = ChartBuilder::on(area);
    b.caption(title, theme.text(16.0))
        .margin(theme.px(12.0))
        .x_label_area_size(theme.px(if above_residuals { 20.0 } else { 40.0 }))
        .y_label_area_size(theme.px(64.0));
    b
}

fn mesh<DB: DrawingBackend, X, Y>(
    cc: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    theme: &Theme,
    x: &Axis,
    y: &Axis,
    hide_x_desc: bool,
    y_fmt: impl Fn(&Y::ValueType) -> String,
) -> Result<(), String>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let x_desc = if hide_x_desc { String::new() } else { x.desc() };
    cc.configure_mesh()
        .x_desc(x_desc)
        .y_desc(y.desc())
        .label_style(theme.text(12.0))
        .axis_desc_style(theme.text(13.0))
        .axis_style(theme.foreground.stroke_width(theme.px(1.0)))
        .bold_line_style(theme.grid.stroke_width(theme.px(1.0)))
        .light_line_style(theme.grid.mix(0.35).stroke_width(theme.px(1.0)))
        .x_label_formatter(&|v| fmt_tick(*v))
        .y_label_formatter(&y_fmt)
        .draw()
        .map_err(err)
}

/// The legend sample of a mark: a dot, a short dash, or a line segment.
fn legend_path(mark: Mark, x: i32, y: i32, w: i32) -> Vec<(i32, i32)> {
    match mark {
        Mark::Markers => vec![(x + w / 2 - 1, y), (x + w / 2 + 1, y)],
        Mark::Dashed => vec![(x, y), (x + w / 2, y)],
        Mark::Line => vec![(x, y), (x + w, y)],
    }
}

fn draw_series<'a, DB: DrawingBackend + 'a, X, Y>(
    cc: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    theme: &Theme,
    series: &[Series],
    x: &Axis,
    y: &Axis,
    hovers: &mut Vec<Hover>,
) -> Result<(), String>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let width = theme.px(2.0);
    let mut labelled = false;
    for s in series {
        let c = s.color;
        let style = c.stroke_width(width);
        let pts = s
            .points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite());
        let anno = match s.mark {
            Mark::Line => cc.draw_series(LineSeries::new(pts, style)).map_err(err)?,
            Mark::Dashed => cc
                .draw_series(DashedLineSeries::new(
                    pts,
                    theme.px(6.0),
                    theme.px(4.0),
                    style,
                ))
                .map_err(err)?,
            Mark::Markers => cc
                .draw_series(pts.map(|p| Circle::new(p, theme.px(2.5), c.filled())))
                .map_err(err)?,
        };
        if !s.label.is_empty() {
            labelled = true;
            let w = theme.px(20.0) as i32;
            // Markers: a short thick stroke, reading as a dot.
            let (mark, legend_style) = match s.mark {
                Mark::Markers => (Mark::Markers, c.stroke_width(theme.px(5.0))),
                m => (m, style),
            };
            anno.label(s.label.clone())
                .legend(move |(x, y)| PathElement::new(legend_path(mark, x, y, w), legend_style));
        }
        for &(px, py) in &s.points {
            if px.is_finite() && py.is_finite() {
                let (bx, by) = cc.backend_coord(&(px, py));
                hovers.push(Hover {
                    x: bx,
                    y: by,
                    text: format!("{}: {}, {}", s.label, x.read(px), y.read(py)),
                });
            }
        }
    }
    if labelled {
        cc.configure_series_labels()
            .label_font(theme.text(12.0))
            .background_style(theme.background.mix(0.85))
            .border_style(theme.foreground)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}
