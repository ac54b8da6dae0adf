//! A θr × λ map of log₁₀ BRDF with its colour bar (the paper's Fig. 2).

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::{Axis, Hover, Theme, err, fmt_tick, fmt_value, viridis};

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
        .y_label_formatter(&|v| fmt_tick(*v))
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
