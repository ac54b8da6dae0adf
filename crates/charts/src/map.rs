//! A θr × λ map of log₁₀ BRDF with its colour bar (the paper's Fig. 2).

use plotters::coord::Shift;
use plotters::prelude::*;

use plotters::coord::types::RangedCoordf64;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::curves::{Ticked, x_ticks};
use crate::layout::{PxRect, frame, plot_rect, text_size};
use crate::marks::{self, XMark};
use crate::{Axis, Hover, Piece, Readout, Theme, err, fmt_tick, viridis};

/// One rectangle of the map: x from x0 to x1, y from y0 to y1, value v.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapCell {
    pub x0: f64,
    pub x1: f64,
    pub y0: f64,
    pub y1: f64,
    pub v: f64,
}

/// A map and the description of its colour bar.
#[derive(Clone, Debug, PartialEq)]
pub struct MapChart {
    pub title: String,
    pub x: Axis,
    pub y: Axis,
    /// What the colour means (e.g. log₁₀ BRDF).
    pub value: Axis,
    pub cells: Vec<MapCell>,
    /// The colour range; `None` spans the cells' values.
    pub v_range: Option<(f64, f64)>,
    /// Draw the colour bar to the right (figures of several maps share one instead:
    /// [`draw_colour_bar`]).
    pub colour_bar: bool,
    /// Marked x positions (e.g. [`XMark::specular_and_retro`]): dashed lines over the
    /// map, labelled above it.
    pub x_marks: Vec<XMark>,
}

impl MapChart {
    /// log₁₀ BRDF over θr (°) × λ (nm), with its colour bar, spanning the cells' values —
    /// the paper's Fig. 2 panel.
    pub fn log_brdf_over_theta_r_lambda(title: impl Into<String>, cells: Vec<MapCell>) -> Self {
        MapChart {
            title: title.into(),
            x: Axis::new("θr", "°"),
            y: Axis::new("λ", "nm"),
            value: Axis::new("log₁₀ BRDF", "log₁₀ sr⁻¹"),
            cells,
            v_range: None,
            colour_bar: true,
            x_marks: Vec::new(),
        }
    }

    /// The same chart with these x marks.
    #[must_use]
    pub fn with_x_marks(mut self, marks: Vec<XMark>) -> Self {
        self.x_marks = marks;
        self
    }

    /// The value range the colours span.
    pub fn value_range(&self) -> (f64, f64) {
        if let Some(r) = self.v_range {
            return r;
        }
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for c in self.cells.iter().filter(|c| c.v.is_finite()) {
            lo = lo.min(c.v);
            hi = hi.max(c.v);
        }
        if lo.is_finite() && hi > lo {
            (lo, hi)
        } else if lo.is_finite() {
            // One value: a unit range around it.
            (lo - 0.5, lo + 0.5)
        } else {
            (-3.0, 1.0)
        }
    }
}

/// The colour of a value in [0, 1] as one of 256 levels (what a screen shows apart).
fn colour_level(t: f64) -> u8 {
    if t.is_finite() {
        (t.clamp(0.0, 1.0) * 255.0).round() as u8
    } else {
        0
    }
}

/// Cells sharing a column (same x0, x1), adjoining in y and of the same colour level, drawn
/// as one rectangle: the same picture with far fewer fills (a smooth spectrum repeats its
/// colour down a column), which keeps a 241-wavelength map within a frame's budget.
pub fn merge_runs(cells: &[MapCell], level: impl Fn(f64) -> u8) -> Vec<(MapCell, u8)> {
    let mut sorted: Vec<(MapCell, u8)> = cells.iter().map(|c| (*c, level(c.v))).collect();
    sorted.sort_by(|a, b| {
        (a.0.x0, a.0.x1, a.0.y0)
            .partial_cmp(&(b.0.x0, b.0.x1, b.0.y0))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let mut out: Vec<(MapCell, u8)> = Vec::with_capacity(sorted.len() / 4 + 1);
    for (c, l) in sorted {
        if let Some((last, ll)) = out.last_mut() {
            if *ll == l
                && last.x0 == c.x0
                && last.x1 == c.x1
                && (last.y1 - c.y0).abs() <= 1e-9 * c.y0.abs().max(1.0)
            {
                last.y1 = c.y1;
                continue;
            }
        }
        out.push((c, l));
    }
    out
}

/// The cell edges of sorted centres `v`: midpoints, and half a step beyond each end.
pub fn cell_edges(v: &[f64], i: usize) -> (f64, f64) {
    let step = |a: usize, b: usize| v.get(b).zip(v.get(a)).map_or(1.0, |(b, a)| b - a);
    let lo = if i == 0 {
        v[0] - 0.5 * step(0, 1)
    } else {
        0.5 * (v[i - 1] + v[i])
    };
    let hi = if i + 1 >= v.len() {
        v[i] + 0.5 * if i > 0 { step(i - 1, i) } else { 1.0 }
    } else {
        0.5 * (v[i] + v[i + 1])
    };
    (lo, hi)
}

/// Draws `chart` and a colour bar to its right on `area`.
///
/// # Errors
/// The backend's drawing errors, as text.
pub fn draw_map<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    theme: &Theme,
    chart: &MapChart,
) -> Result<Vec<Hover>, String> {
    area.fill(&theme.background).map_err(err)?;
    let (vmin, vmax) = chart.value_range();
    let span = if vmax > vmin { vmax - vmin } else { 1.0 };
    let bounds = |f: fn(&MapCell) -> (f64, f64)| {
        chart
            .cells
            .iter()
            .map(f)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |a, (l, h)| {
                (a.0.min(l), a.1.max(h))
            })
    };
    let (mut x0, mut x1) = bounds(|c| (c.x0, c.x1));
    let (mut y0, mut y1) = bounds(|c| (c.y0, c.y1));
    if !(x0.is_finite() && x1 > x0) {
        (x0, x1) = (0.0, 90.0);
    }
    if !(y0.is_finite() && y1 > y0) {
        (y0, y1) = (0.0, 1.0);
    }
    let (maps, bar) = if chart.colour_bar {
        let bar_w = theme.px(110.0).min(area.dim_in_pixel().0 / 3);
        let (m, b) = area.split_horizontally(area.dim_in_pixel().0.saturating_sub(bar_w));
        (m, Some(b))
    } else {
        (area.clone(), None)
    };
    let marks = marks::visible(&chart.x_marks, (x0, x1));
    let plot_w = f64::from(maps.dim_in_pixel().0) - f64::from(theme.px(64.0) + 2 * theme.px(12.0));
    let (bold, light) = x_ticks(&chart.x, (x0, x1), plot_w, theme);
    let inner = frame(&maps, theme, Some(&chart.title), theme.px(12.0), 0)?;
    let mut cc = ChartBuilder::on(&inner)
        .margin_top(marks::strip_height(theme, !marks.is_empty()))
        .margin_bottom(theme.px(12.0))
        .x_label_area_size(theme.px(40.0))
        .y_label_area_size(theme.px(64.0))
        .build_cartesian_2d(Ticked::new((x0, x1), bold, light), y0..y1)
        .map_err(err)?;
    cc.configure_mesh()
        .disable_mesh()
        .x_desc(chart.x.desc())
        .y_desc(chart.y.desc())
        .label_style(theme.text(12.0))
        .axis_desc_style(theme.text(13.0))
        .axis_style(theme.foreground.stroke_width(theme.px(1.0)))
        .x_label_formatter(&|v| fmt_tick(*v))
        .y_label_formatter(&|v| fmt_tick(*v))
        .draw()
        .map_err(err)?;
    let runs = merge_runs(&chart.cells, |v| colour_level((v - vmin) / span));
    cc.draw_series(runs.iter().map(|&(c, level)| {
        Rectangle::new(
            [(c.x0, c.y0), (c.x1, c.y1)],
            viridis(f64::from(level) / 255.0).filled(),
        )
    }))
    .map_err(err)?;
    let plot = plot_rect(cc.plotting_area());
    let mark_px: Vec<i32> = marks
        .iter()
        .map(|m| cc.backend_coord(&(m.x, y0)).0)
        .collect();
    marks::draw_lines(area, theme, &mark_px, plot, true)?;
    marks::draw_labels(area, theme, &mark_px, &marks, plot)?;
    let template: std::sync::Arc<[Piece]> = vec![
        Piece::Text(format!("{} = ", chart.x.name)),
        Piece::Value(0),
        Piece::Text(format!("{}, {} = ", chart.x.unit, chart.y.name)),
        Piece::Value(1),
        Piece::Text(format!(" {}, {} = ", chart.y.unit, chart.value.name)),
        Piece::Value(2),
    ]
    .into();
    let hovers = chart
        .cells
        .iter()
        .map(|c| {
            let (x, y) = (0.5 * (c.x0 + c.x1), 0.5 * (c.y0 + c.y1));
            let (bx, by) = cc.backend_coord(&(x, y));
            Hover {
                x: bx,
                y: by,
                readout: Readout::new(template.clone(), [x, y, c.v]),
            }
        })
        .collect();
    if let Some(bar) = bar {
        // The bar spans the map's height, beside it.
        let left = bar.get_base_pixel().0 + theme.px(12.0) as i32;
        let rect = (left, plot.1, left + theme.px(18.0) as i32, plot.3);
        colour_bar_at(&bar, theme, &chart.value, (vmin, vmin + span), rect)?;
    }
    Ok(hovers)
}

/// A vertical colour bar for values in `range` (viridis, as the maps).
///
/// # Errors
/// The backend's drawing errors, as text.
pub fn draw_colour_bar<DB: DrawingBackend>(
    bar: &DrawingArea<DB, Shift>,
    theme: &Theme,
    value: &Axis,
    range: (f64, f64),
) -> Result<(), String> {
    let (bx, by) = bar.get_base_pixel();
    let (_, h) = bar.dim_in_pixel();
    let left = bx + theme.px(12.0) as i32;
    let rect = (
        left,
        by + theme.px(40.0) as i32,
        left + theme.px(18.0) as i32,
        by + h as i32 - theme.px(52.0) as i32,
    );
    colour_bar_at(bar, theme, value, range, rect)
}

/// The colour bar in backend pixel rectangle `rect` (top = high values), its ticks and
/// labels to the right of it, clear of the bar, and the value's name right of those.
fn colour_bar_at<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    theme: &Theme,
    value: &Axis,
    range: (f64, f64),
    rect: PxRect,
) -> Result<(), String> {
    colour_bar_with(area, theme, value, range, rect, &viridis)
}

/// [`colour_bar_at`] with the colour of each fraction `t` ∈ [0, 1] of the range given
/// (viridis for the maps, a diverging scale for residuals).
pub(crate) fn colour_bar_with<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    theme: &Theme,
    value: &Axis,
    range: (f64, f64),
    rect: PxRect,
    colour: &dyn Fn(f64) -> RGBColor,
) -> Result<(), String> {
    let base = area.get_base_pixel();
    let (x0, y0, x1, y1) = (
        rect.0 - base.0,
        rect.1 - base.1,
        rect.2 - base.0,
        rect.3 - base.1,
    );
    if y1 <= y0 || range.1.partial_cmp(&range.0) != Some(std::cmp::Ordering::Greater) {
        return Ok(());
    }
    let h = f64::from(y1 - y0);
    let y_of = |v: f64| y1 - ((v - range.0) / (range.1 - range.0) * h).round() as i32;
    let steps = 128;
    for i in 0..steps {
        let (a, b) = (
            f64::from(i) / f64::from(steps),
            f64::from(i + 1) / f64::from(steps),
        );
        let top = y1 - (b * h).round() as i32;
        let bottom = y1 - (a * h).round() as i32;
        area.draw(&Rectangle::new(
            [(x0, top), (x1, bottom)],
            colour((f64::from(i) + 0.5) / f64::from(steps)).filled(),
        ))
        .map_err(err)?;
    }
    let fg = theme.foreground.stroke_width(theme.px(1.0));
    area.draw(&Rectangle::new([(x0, y0), (x1, y1)], fg))
        .map_err(err)?;
    let tick = theme.px(4.0) as i32;
    let label = theme.text(12.0).pos(Pos::new(HPos::Left, VPos::Center));
    let n = ((h / (36.0 * theme.scale)) as usize).clamp(2, 10);
    let mut widest = 0;
    for v in RangedCoordf64::from(range.0..range.1).key_points(n) {
        let y = y_of(v);
        area.draw(&PathElement::new(vec![(x1, y), (x1 + tick, y)], fg))
            .map_err(err)?;
        let text = fmt_tick(v);
        widest = widest.max(text_size(area, &text, &label).0);
        area.draw(&Text::new(text, (x1 + 2 * tick, y), label.clone()))
            .map_err(err)?;
    }
    let desc = theme
        .text(13.0)
        .transform(FontTransform::Rotate270)
        .pos(Pos::new(HPos::Center, VPos::Top));
    let dx = x1 + 3 * tick + widest;
    area.draw(&Text::new(value.desc(), (dx, (y0 + y1) / 2), desc))
        .map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_merge_only_same_colour_neighbours_in_a_column() {
        let c = |x0: f64, y0: f64, v: f64| MapCell {
            x0,
            x1: x0 + 1.0,
            y0,
            y1: y0 + 1.0,
            v,
        };
        let cells = [
            c(0.0, 1.0, 0.5),
            c(0.0, 0.0, 0.5),
            c(0.0, 2.0, 0.9),
            c(1.0, 0.0, 0.5),
            c(0.0, 4.0, 0.9),
        ];
        let runs = merge_runs(&cells, colour_level);
        let got: Vec<(f64, f64, f64, u8)> =
            runs.iter().map(|(m, l)| (m.x0, m.y0, m.y1, *l)).collect();
        // (0, 0..2) merged; (0, 2..3) another colour; (0, 4..5) not adjoining; (1, 0..1) another column.
        assert_eq!(
            got,
            vec![
                (0.0, 0.0, 2.0, 128),
                (0.0, 2.0, 3.0, 230),
                (0.0, 4.0, 5.0, 230),
                (1.0, 0.0, 1.0, 128)
            ]
        );
    }

    #[test]
    fn edges_are_midpoints_and_half_steps() {
        let v = [0.0, 2.0, 3.0];
        assert_eq!(cell_edges(&v, 0), (-1.0, 1.0));
        assert_eq!(cell_edges(&v, 1), (1.0, 2.5));
        assert_eq!(cell_edges(&v, 2), (2.5, 3.5));
        assert_eq!(cell_edges(&[5.0], 0), (4.5, 5.5));
    }
}
