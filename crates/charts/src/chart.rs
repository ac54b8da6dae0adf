//! Any chart of this crate as one value ([`Chart`]), and the one function that draws it
//! ([`draw_chart`]): what a figure layer builds and a caller's backend draws.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::{
    Axis, CurvesChart, Hover, MapChart, PolarChart, Theme, draw_colour_bar, draw_curves, draw_map,
    draw_polar, err,
};

/// A chart description: one of the chart kinds, or panels of them under one title.
#[derive(Clone, Debug, PartialEq)]
pub enum Chart {
    Curves(CurvesChart),
    Map(MapChart),
    Polar(PolarChart),
    Panels(Panels),
}

/// Charts in a grid of `rows` × `cols` under one title (filled row by row; a `None` cell
/// is left blank), with an optional colour bar shared by every panel on the right.
#[derive(Clone, Debug, PartialEq)]
pub struct Panels {
    pub title: String,
    /// The title's size in CSS pixels ([`Theme::text`]).
    pub title_size: f64,
    pub rows: usize,
    pub cols: usize,
    pub panels: Vec<Option<Chart>>,
    pub colour_bar: Option<ColourBar>,
}

/// A colour bar beside a figure's maps: what the colour means, the range it spans and
/// its strip's width in backend pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct ColourBar {
    pub value: Axis,
    pub range: (f64, f64),
    pub width_px: u32,
}

impl Panels {
    /// Panels for `n` charts: 1×1, 1×2, 2×2, 2×3, … (three columns from five charts on).
    pub fn grid_for(n: usize) -> (usize, usize) {
        let cols = match n {
            0 | 1 => 1,
            2..=4 => 2,
            _ => 3,
        };
        (n.div_ceil(cols).max(1), cols)
    }
}

impl Chart {
    /// The title of the chart (of the whole figure for panels).
    pub fn title(&self) -> &str {
        match self {
            Chart::Curves(c) => &c.title,
            Chart::Map(c) => &c.title,
            Chart::Polar(c) => &c.title,
            Chart::Panels(p) => &p.title,
        }
    }
}

/// Draws `chart` on `area`; the hover targets of every part.
///
/// # Errors
/// The backend's drawing errors, as text.
pub fn draw_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    theme: &Theme,
    chart: &Chart,
) -> Result<Vec<Hover>, String> {
    match chart {
        Chart::Curves(c) => draw_curves(area, theme, c),
        Chart::Map(c) => draw_map(area, theme, c),
        Chart::Polar(c) => draw_polar(area, theme, c),
        Chart::Panels(p) => draw_panels(area, theme, p),
    }
}

fn draw_panels<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    theme: &Theme,
    p: &Panels,
) -> Result<Vec<Hover>, String> {
    area.fill(&theme.background).map_err(err)?;
    let root = area
        .titled(&p.title, theme.text(p.title_size))
        .map_err(err)?;
    let (charts, bar) = match &p.colour_bar {
        Some(b) => {
            let (a, bar) =
                root.split_horizontally(root.dim_in_pixel().0.saturating_sub(b.width_px));
            (a, Some((bar, b)))
        }
        None => (root, None),
    };
    let mut hovers = Vec::new();
    let cells = charts.split_evenly((p.rows.max(1), p.cols.max(1)));
    for (cell, chart) in cells.iter().zip(&p.panels) {
        if let Some(chart) = chart {
            hovers.extend(draw_chart(cell, theme, chart)?);
        }
    }
    if let Some((bar, b)) = bar {
        draw_colour_bar(&bar, theme, &b.value, b.range)?;
    }
    Ok(hovers)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn panel_grids_grow_by_columns_then_rows() {
        let grids: Vec<_> = [0, 1, 2, 4, 5, 7].map(Panels::grid_for).into();
        assert_eq!(grids, [(1, 1), (1, 1), (1, 2), (2, 2), (2, 3), (3, 3)]);
    }
}
