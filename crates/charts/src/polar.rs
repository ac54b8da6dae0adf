//! The in-plane BRDF as a polar plot: the direction is θr from the surface normal (up),
//! signed (positive on the specular side), and the radius is log₁₀ BRDF in decades above
//! the chart's floor.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::layout::{Legend, Occupancy, dash_pattern, plot_rect, text_size};
use crate::{Hover, Mark, Piece, Readout, Series, Theme, err, fmt_tick, log_range};

/// A polar chart of curves whose points are (θr in degrees, BRDF in sr⁻¹).
#[derive(Clone, Debug, PartialEq)]
pub struct PolarChart {
    pub title: String,
    pub series: Vec<Series>,
    /// The incidence direction, drawn as an arrow on the incident side (−θi).
    pub theta_i_deg: Option<f64>,
}

/// Radius in [0, 1] of value `f` on a log axis from `lo` to `hi` (0 below `lo`).
pub fn polar_radius(f: f64, lo: f64, hi: f64) -> f64 {
    if !(f > 0.0 && f.is_finite()) {
        return 0.0;
    }
    ((f.log10() - lo.log10()) / (hi.log10() - lo.log10())).clamp(0.0, 1.0)
}

/// The chart coordinates of (θr, f): x = r sin θr, y = r cos θr.
fn to_xy(theta_r_deg: f64, f: f64, lo: f64, hi: f64) -> (f64, f64) {
    let r = polar_radius(f, lo, hi);
    let t = theta_r_deg.to_radians();
    (r * t.sin(), r * t.cos())
}

/// Draws `chart` on `area`.
///
/// # Errors
/// The backend's drawing errors, as text.
pub fn draw_polar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    theme: &Theme,
    chart: &PolarChart,
) -> Result<Vec<Hover>, String> {
    area.fill(&theme.background).map_err(err)?;
    let (lo, hi) = log_range(
        chart
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1)),
    );
    // At most five decades: the floor of a measured curve is noise.
    let lo = lo.max(hi / 1e5);
    let (w, h) = area.dim_in_pixel();
    let (w, h) = (
        f64::from(w.max(1)),
        f64::from(h.max(1)) - 40.0 * theme.scale,
    );
    let (mut xs, mut ys) = (2.5, 1.3);
    if xs / ys > w / h.max(1.0) {
        ys = xs * h / w;
    } else {
        xs = ys * w / h.max(1.0);
    }
    let mut cc = ChartBuilder::on(area)
        .caption(&chart.title, theme.text(16.0))
        .margin(theme.px(10.0))
        .build_cartesian_2d(-xs / 2.0..xs / 2.0, -0.12..ys - 0.12)
        .map_err(err)?;
    let grid = theme.grid.stroke_width(theme.px(1.0));
    let plot = plot_rect(cc.plotting_area());
    // What the legend must not cover: the labels, then the curves.
    let mut occ = Occupancy::new(plot, theme.px(4.0) as i32);
    let mut label = |cc: &mut ChartContext<'_, DB, _>, text: String, at: (f64, f64), size: f64| {
        let style = theme.text_centered(size);
        let (w, h) = text_size(area, &text, &style);
        let (x, y) = cc.backend_coord(&at);
        occ.rect((x - w / 2, y - h / 2, x + w / 2, y + h / 2));
        cc.draw_series([Text::new(text, at, style)])
            .map(|_| ())
            .map_err(err)
    };
    let decades = (hi.log10() - lo.log10()).round().max(1.0) as i32;
    for k in 1..=decades {
        let r = f64::from(k) / f64::from(decades);
        let ring = (0..=180).map(|i| {
            let t = (f64::from(i) - 90.0).to_radians();
            (r * t.sin(), r * t.cos())
        });
        cc.draw_series(LineSeries::new(ring, grid)).map_err(err)?;
        let v = lo * 10f64.powi(k);
        label(&mut cc, format!("{v:.0e}"), (r, -0.06), 11.0)?;
    }
    for deg in (-90..=90).step_by(30) {
        let t = f64::from(deg).to_radians();
        cc.draw_series(LineSeries::new([(0.0, 0.0), (t.sin(), t.cos())], grid))
            .map_err(err)?;
        label(
            &mut cc,
            format!("{deg}°"),
            (1.08 * t.sin(), 1.06 * t.cos()),
            11.0,
        )?;
    }
    label(
        &mut cc,
        format!("θr; radius log₁₀ BRDF (sr⁻¹) from {lo:.0e}"),
        (0.0, -0.1),
        12.0,
    )?;
    let mut extra = Vec::new();
    if let Some(ti) = chart.theta_i_deg {
        // The arrow along −θi, named in the legend (a label beside it would meet the
        // angle labels at the rim).
        let t = (-ti).to_radians();
        let fg = theme.foreground.stroke_width(theme.px(2.0));
        let tip = (0.15 * t.sin(), 0.15 * t.cos());
        cc.draw_series(LineSeries::new([(t.sin(), t.cos()), tip], fg))
            .map_err(err)?;
        cc.draw_series([Circle::new(tip, theme.px(3.0), theme.foreground.filled())])
            .map_err(err)?;
        let ends = [
            cc.backend_coord(&(t.sin(), t.cos())),
            cc.backend_coord(&tip),
        ];
        occ.polyline(&ends);
        extra.push((
            format!("incident, θi = {}°", fmt_tick(ti)),
            theme.foreground,
            Mark::Line,
        ));
    }
    let mut hovers = Vec::new();
    let (dash, gap) = dash_pattern(theme);
    for s in &chart.series {
        let style = s.color.stroke_width(theme.px(2.0));
        let pts = s.points.iter().map(|&(t, f)| to_xy(t, f, lo, hi));
        match s.mark {
            Mark::Line => cc.draw_series(LineSeries::new(pts, style)).map_err(err)?,
            Mark::Dashed => cc
                .draw_series(DashedLineSeries::new(pts, dash, gap, style))
                .map_err(err)?,
            Mark::Markers => cc
                .draw_series(pts.map(|p| Circle::new(p, theme.px(2.5), s.color.filled())))
                .map_err(err)?,
        };
        let px: Vec<(i32, i32)> = s
            .points
            .iter()
            .map(|&(t, f)| cc.backend_coord(&to_xy(t, f, lo, hi)))
            .collect();
        occ.series(s.mark, &px);
        let template: std::sync::Arc<[Piece]> = vec![
            Piece::Text(format!("{}: θr = ", s.label)),
            Piece::Value(0),
            Piece::Text("°, BRDF = ".into()),
            Piece::Value(1),
            Piece::Text(" sr⁻¹".into()),
        ]
        .into();
        for (&(t, f), &(bx, by)) in s.points.iter().zip(&px) {
            hovers.push(Hover {
                x: bx,
                y: by,
                readout: Readout::new(template.clone(), [t, f, 0.0]),
            });
        }
    }
    if let Some(legend) = Legend::new(area, theme, &chart.series, extra) {
        let gap = theme.px(4.0) as i32;
        // Nowhere free (a crowded chart): the upper right corner, as before.
        let at = occ
            .place(legend.size(), gap, gap)
            .unwrap_or((plot.2 - legend.size().0 - gap, plot.1 + gap));
        legend.draw(area, theme, at)?;
    }
    Ok(hovers)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radius_is_decades_above_the_floor() {
        assert_eq!(polar_radius(1e-3, 1e-3, 10.0), 0.0);
        assert!((polar_radius(1e-1, 1e-3, 10.0) - 0.5).abs() < 1e-12);
        assert_eq!(polar_radius(100.0, 1e-3, 10.0), 1.0);
        assert_eq!(polar_radius(-1.0, 1e-3, 10.0), 0.0);
    }
}
