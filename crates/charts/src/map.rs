//! A θr × λ map of log₁₀ BRDF with its colour bar (the paper's Fig. 2).

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::{Axis, Hover, Theme, err, fmt_value, viridis};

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
}

impl MapChart {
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
        } else {
            (lo.min(0.0).max(-3.0), lo.max(0.0) + 1.0)
        }
    }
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
    let mut cc = ChartBuilder::on(&maps)
        .caption(&chart.title, theme.text(16.0))
        .margin(theme.px(12.0))
        .x_label_area_size(theme.px(40.0))
        .y_label_area_size(theme.px(64.0))
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    cc.configure_mesh()
        .disable_mesh()
        .x_desc(chart.x.desc())
        .y_desc(chart.y.desc())
        .label_style(theme.text(12.0))
        .axis_desc_style(theme.text(13.0))
        .axis_style(theme.foreground.stroke_width(theme.px(1.0)))
        .x_label_formatter(&|v| fmt_value(*v))
        .y_label_formatter(&|v| fmt_value(*v))
        .draw()
        .map_err(err)?;
    cc.draw_series(chart.cells.iter().map(|c| {
        Rectangle::new(
            [(c.x0, c.y0), (c.x1, c.y1)],
            viridis((c.v - vmin) / span).filled(),
        )
    }))
    .map_err(err)?;
    let hovers = chart
        .cells
        .iter()
        .map(|c| {
            let (x, y) = (0.5 * (c.x0 + c.x1), 0.5 * (c.y0 + c.y1));
            let (bx, by) = cc.backend_coord(&(x, y));
            Hover {
                x: bx,
                y: by,
                text: format!(
                    "{} = {}{}, {} = {} {}, {} = {}",
                    chart.x.name,
                    fmt_value(x),
                    chart.x.unit,
                    chart.y.name,
                    fmt_value(y),
                    chart.y.unit,
                    chart.value.name,
                    fmt_value(c.v)
                ),
            }
        })
        .collect();
    if let Some(bar) = bar {
        draw_colour_bar(&bar, theme, &chart.value, (vmin, vmin + span))?;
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
    let span = range.1 - range.0;
    let mut cb = ChartBuilder::on(bar)
        .margin_top(theme.px(40.0))
        .margin_bottom(theme.px(52.0))
        .margin_left(theme.px(8.0))
        .margin_right(theme.px(8.0))
        .y_label_area_size(theme.px(64.0))
        .build_cartesian_2d(0f64..1f64, range.0..range.1)
        .map_err(err)?;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(value.desc())
        .label_style(theme.text(12.0))
        .axis_desc_style(theme.text(13.0))
        .axis_style(theme.foreground.stroke_width(theme.px(1.0)))
        .y_label_formatter(&|v| fmt_value(*v))
        .draw()
        .map_err(err)?;
    let steps = 128;
    cb.draw_series((0..steps).map(|i| {
        let a = range.0 + span * f64::from(i) / f64::from(steps);
        let b = range.0 + span * f64::from(i + 1) / f64::from(steps);
        Rectangle::new(
            [(0.0, a), (1.0, b)],
            viridis((f64::from(i) + 0.5) / f64::from(steps)).filled(),
        )
    }))
    .map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edges_are_midpoints_and_half_steps() {
        let v = [0.0, 2.0, 3.0];
        assert_eq!(cell_edges(&v, 0), (-1.0, 1.0));
        assert_eq!(cell_edges(&v, 1), (1.0, 2.5));
        assert_eq!(cell_edges(&v, 2), (2.5, 3.5));
        assert_eq!(cell_edges(&[5.0], 0), (4.5, 5.5));
    }
}
