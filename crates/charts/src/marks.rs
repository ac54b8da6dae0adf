//! Marked directions on a θr axis: the specular and retro-reflection directions as thin
//! dashed vertical lines, labelled in a strip above the plot (never under the legend,
//! never over the data).

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::layout::{PxRect, dashes, text_size};
use crate::{Theme, err};

/// A marked x position with a short label.
#[derive(Clone, Debug, PartialEq)]
pub struct XMark {
    pub x: f64,
    pub label: String,
}

impl XMark {
    pub fn new(x: f64, label: impl Into<String>) -> Self {
        XMark {
            x,
            label: label.into(),
        }
    }

    /// The in-plane specular direction θr = θi and the retro-reflection direction
    /// θr = −θi (the source's side; specula-brdf's signed θr, θr > 0 opposite the source),
    /// those inside `x_range_deg`; one mark when they coincide (θi = 0).
    pub fn specular_and_retro(theta_i_deg: f64, x_range_deg: (f64, f64)) -> Vec<XMark> {
        if !theta_i_deg.is_finite() {
            return Vec::new();
        }
        let marks = if theta_i_deg == 0.0 {
            vec![XMark::new(0.0, "specular = retro")]
        } else {
            vec![
                XMark::new(-theta_i_deg, "retro"),
                XMark::new(theta_i_deg, "specular"),
            ]
        };
        marks
            .into_iter()
            .filter(|m| in_range(m.x, x_range_deg))
            .collect()
    }
}

fn in_range(x: f64, r: (f64, f64)) -> bool {
    x.is_finite() && x >= r.0.min(r.1) && x <= r.0.max(r.1)
}

/// The marks inside the x range.
pub(crate) fn visible(marks: &[XMark], r: (f64, f64)) -> Vec<&XMark> {
    marks.iter().filter(|m| in_range(m.x, r)).collect()
}

/// The height of the label strip above a plot with marks (0 without).
pub(crate) fn strip_height(theme: &Theme, any: bool) -> u32 {
    if any { theme.px(16.0) } else { 0 }
}

/// Draws a dashed vertical line at each backend pixel column of `xs` across the plot
/// rectangle `plot`; `halo` puts a dark band under a light line (readable over a map).
pub(crate) fn draw_lines<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    theme: &Theme,
    xs: &[i32],
    plot: PxRect,
    halo: bool,
) -> Result<(), String> {
    let base = area.get_base_pixel();
    let line = if halo {
        WHITE.stroke_width(theme.px(1.0))
    } else {
        theme.foreground.mix(0.6).stroke_width(theme.px(1.0))
    };
    for &x in xs {
        let x = x - base.0;
        if halo {
            area.draw(&PathElement::new(
                vec![(x, plot.1 - base.1), (x, plot.3 - base.1)],
                BLACK.mix(0.45).stroke_width(theme.px(3.0)),
            ))
            .map_err(err)?;
        }
        for (a, b) in dashes(theme, plot.1, plot.3) {
            area.draw(&PathElement::new(
                vec![(x, a - base.1), (x, b - base.1)],
                line,
            ))
            .map_err(err)?;
        }
    }
    Ok(())
}

/// Draws each mark's label centred over its pixel column `xs`, in the strip above `plot`,
/// pushed right of the one before where they would touch and kept inside `area`.
pub(crate) fn draw_labels<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    theme: &Theme,
    xs: &[i32],
    marks: &[&XMark],
    plot: PxRect,
) -> Result<(), String> {
    let labels: Vec<(i32, &str)> = xs
        .iter()
        .zip(marks)
        .map(|(&x, m)| (x, m.label.as_str()))
        .collect();
    let base = area.get_base_pixel();
    let (aw, _) = area.dim_in_pixel();
    let style = theme.text(11.0).pos(Pos::new(HPos::Left, VPos::Bottom));
    let gap = theme.px(6.0) as i32;
    let mut sorted = labels;
    sorted.sort_by_key(|l| l.0);
    let mut right_of_last = i32::MIN;
    for (x, text) in sorted {
        let (w, _) = text_size(area, text, &style);
        let left = (x - base.0 - w / 2)
            .max(right_of_last.saturating_add(gap))
            .min(aw as i32 - w)
            .max(0);
        right_of_last = left + w;
        area.draw(&Text::new(
            text.to_string(),
            (left, plot.1 - base.1 - theme.px(3.0) as i32),
            style.clone(),
        ))
        .map_err(err)?;
    }
    Ok(())
}
