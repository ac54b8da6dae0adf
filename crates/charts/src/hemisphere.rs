//! The hemisphere of viewing directions at one incidence as a disc: θr is the radius
//! (linear, the rim is θr = 90°), φr the angle — φr = 0° (the source's side, φi = 0) to the
//! left, φr = 180° (the specular side) to the right, φr = 90° up. Each cell of a θr × φr
//! grid is an annular sector filled by its value's colour: log₁₀ BRDF on viridis with a
//! colour bar of whole decades, or a residual log₁₀(model / data) on a diverging scale
//! symmetric about 0. Cells without a value are grey ("no data" in the legend below the
//! disc), never a colour of the scale.
//!
//! A chart may also carry [`HemiMark`]s, measured directions drawn over the disc as dots
//! in their value's colour on the same scale, each with a thin outline, so that a sparse
//! scan (one ring of an arc, which fills no cell of the grid) shows where it measured.
//!
//! [`DiscLayout`] is the geometry in pixels — what the drawing uses, and what a page uses
//! to turn a click into a direction ([`DiscLayout::direction`]).

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::map::{cell_edges, colour_bar_with};
use crate::{Axis, Hover, Piece, Readout, Theme, err, fmt_tick, log_range, viridis};

/// What a hemisphere chart's values are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HemiScale {
    /// BRDF, sr⁻¹, coloured by log₁₀ (values ≤ 0 are shown as no data).
    LogBrdf,
    /// A log residual log₁₀(model / data), coloured on a diverging scale about 0.
    Residual,
}

/// A hemisphere image at one θi as a disc heatmap.
#[derive(Clone, Debug, PartialEq)]
pub struct HemisphereChart {
    pub title: String,
    /// θi, degrees (its specular and source directions are marked).
    pub theta_i_deg: f64,
    /// Row centres, θr in degrees, ascending in [0, 90].
    pub theta_r_deg: Vec<f64>,
    /// Column centres, φr in degrees, ascending in [0, 360).
    pub phi_r_deg: Vec<f64>,
    /// Row-major (θr, then φr); NaN where there is no value.
    pub values: Vec<f64>,
    pub scale: HemiScale,
    /// Measured directions drawn over the cells (none: the cells alone).
    pub marks: Vec<HemiMark>,
}

/// A measured direction over the disc: a dot of [`MARK_RADIUS_PX`] at
/// [`DiscLayout::pixel`]`(θr, φr)`, filled with its value's colour on the chart's scale
/// (at the cells' 256 levels; [`NO_DATA`] grey without one) and outlined in the theme's
/// foreground, 1 px, so that it shows on a cell of any colour and on the grey of no data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HemiMark {
    pub theta_r_deg: f64,
    /// Any angle (a plan's φr is not wrapped to [0, 360)).
    pub phi_r_deg: f64,
    /// In the chart's units (BRDF, sr⁻¹, or a log residual).
    pub value: f64,
}

/// A mark's radius, CSS pixels (× the theme's scale).
pub const MARK_RADIUS_PX: f64 = 4.0;

/// The grey of a cell without a value (no colour of viridis or of the diverging scale).
pub const NO_DATA: RGBColor = RGBColor(150, 150, 150);

/// The most decades the log colour scale spans below its top.
pub const MAX_DECADES: f64 = 6.0;

/// The disc in backend pixels: centre and radius (θr = 90°).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiscLayout {
    pub cx: f64,
    pub cy: f64,
    pub radius_px: f64,
}

impl DiscLayout {
    /// The disc on an area of `size` pixels whose top left corner is backend pixel `base`:
    /// a margin of 10 px, a title strip of 30 px above, the colour bar's 100 px on the
    /// right and the legend's 24 px below (CSS pixels × the theme's scale); the disc is
    /// centred in what is left, 24 px inside it for the rim's labels.
    pub fn of(size: (u32, u32), base: (i32, i32), theme: &Theme) -> DiscLayout {
        let px = |v: f64| f64::from(theme.px(v));
        let (w, h) = (f64::from(size.0), f64::from(size.1));
        let (x0, x1) = (px(10.0), w - px(10.0) - px(100.0));
        let (y0, y1) = (px(10.0) + px(30.0), h - px(10.0) - px(24.0));
        let r = ((x1 - x0).min(y1 - y0) / 2.0 - px(24.0)).max(1.0);
        DiscLayout {
            cx: f64::from(base.0) + (x0 + x1) / 2.0,
            cy: f64::from(base.1) + (y0 + y1) / 2.0,
            radius_px: r,
        }
    }

    /// The backend pixel of direction (θr, φr), degrees.
    pub fn pixel(&self, theta_r_deg: f64, phi_r_deg: f64) -> (f64, f64) {
        let r = self.radius_px * theta_r_deg / 90.0;
        let a = phi_r_deg.to_radians();
        (self.cx - r * a.cos(), self.cy - r * a.sin())
    }

    /// The direction (θr, φr in [0, 360)) at backend pixel (x, y); `None` outside the disc.
    pub fn direction(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let (dx, dy) = (self.cx - x, self.cy - y);
        let r = dx.hypot(dy);
        if r > self.radius_px {
            return None;
        }
        let phi = dy.atan2(dx).to_degrees().rem_euclid(360.0);
        Some((90.0 * r / self.radius_px, phi))
    }
}

/// The colour scale's range in its own units — (log₁₀ lo, log₁₀ hi) of whole decades
/// around the positive values, at most [`MAX_DECADES`], for [`HemiScale::LogBrdf`];
/// (−a, a) for [`HemiScale::Residual`], a the largest |value| rounded up to 1, 2 or 5 × 10ᵏ
/// (0.1 when every value is 0).
pub fn colour_range(chart: &HemisphereChart) -> (f64, f64) {
    let all = || {
        chart
            .values
            .iter()
            .copied()
            .chain(chart.marks.iter().map(|m| m.value))
    };
    match chart.scale {
        HemiScale::LogBrdf => {
            let (lo, hi) = log_range(all());
            let (lo, hi) = (lo.log10().round(), hi.log10().round());
            (lo.max(hi - MAX_DECADES), hi)
        }
        HemiScale::Residual => {
            let a = all()
                .filter(|v| v.is_finite())
                .fold(0.0f64, |a, v| a.max(v.abs()));
            let a = nice_up(a);
            (-a, a)
        }
    }
}

/// The least of 1, 2, 5 × 10ᵏ at or above `a` (0.1 for 0).
fn nice_up(a: f64) -> f64 {
    if !(a > 0.0 && a.is_finite()) {
        return 0.1;
    }
    let k = a.log10().floor();
    let base = 10f64.powf(k);
    for m in [1.0, 2.0, 5.0, 10.0] {
        if m * base >= a * (1.0 - 1e-12) {
            return m * base;
        }
    }
    10.0 * base
}

/// A diverging colour scale for `t` ∈ [0, 1]: blue (0), near-white (0.5), red (1) — the
/// ends and middle of ColorBrewer's RdBu, interpolated linearly; clamped, NaN → middle.
pub fn diverging(t: f64) -> RGBColor {
    const LO: (f64, f64, f64) = (33.0, 102.0, 172.0);
    const MID: (f64, f64, f64) = (247.0, 247.0, 247.0);
    const HI: (f64, f64, f64) = (178.0, 24.0, 43.0);
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.5
    };
    let (a, b, f) = if t < 0.5 {
        (LO, MID, t * 2.0)
    } else {
        (MID, HI, (t - 0.5) * 2.0)
    };
    let mix = |u: f64, v: f64| (u + (v - u) * f).round().clamp(0.0, 255.0) as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Where `value` falls on the chart's scale spanning `range`, in [0, 1] (clamped);
/// `None`: no data.
pub fn scale_position(scale: HemiScale, range: (f64, f64), value: f64) -> Option<f64> {
    let u = match scale {
        HemiScale::LogBrdf if value > 0.0 && value.is_finite() => value.log10(),
        HemiScale::Residual if value.is_finite() => value,
        _ => return None,
    };
    Some(((u - range.0) / (range.1 - range.0)).clamp(0.0, 1.0))
}

/// The scale's colour at position `t` ∈ [0, 1].
pub fn scale_colour(scale: HemiScale, t: f64) -> RGBColor {
    match scale {
        HemiScale::LogBrdf => viridis(t),
        HemiScale::Residual => diverging(t),
    }
}

/// The colour of `value` on the chart's scale spanning `range`; `None`: no data.
pub fn cell_colour(scale: HemiScale, range: (f64, f64), value: f64) -> Option<RGBColor> {
    scale_position(scale, range, value).map(|t| scale_colour(scale, t))
}

/// The disc's fill level of `value`: its scale position as one of 256 levels (what a
/// screen shows apart); `None`: no data.
pub fn cell_level(scale: HemiScale, range: (f64, f64), value: f64) -> Option<u8> {
    scale_position(scale, range, value).map(|t| (t * 255.0).round() as u8)
}

/// The φr edges of column `j` of periodic centres `phi` (midpoints to the neighbours,
/// across 360° → 0°); one column is the whole circle.
fn phi_edges(phi: &[f64], j: usize) -> (f64, f64) {
    let n = phi.len();
    if n < 2 {
        return (phi[0] - 180.0, phi[0] + 180.0);
    }
    let prev = phi[(j + n - 1) % n];
    let next = phi[(j + 1) % n];
    let back = (phi[j] - prev).rem_euclid(360.0);
    let fwd = (next - phi[j]).rem_euclid(360.0);
    (phi[j] - back / 2.0, phi[j] + fwd / 2.0)
}

/// The polygon of the cell θr ∈ [t0, t1], φr ∈ [a0, a1] (degrees), in pixels relative to
/// the area: the outer arc, then the inner one back (the centre alone when t0 = 0), one
/// vertex every 3° or less.
fn sector(
    d: &DiscLayout,
    base: (i32, i32),
    (t0, t1): (f64, f64),
    (a0, a1): (f64, f64),
) -> Vec<(i32, i32)> {
    let k = ((a1 - a0) / 3.0).ceil().max(1.0) as usize;
    let rel = |t: f64, a: f64| {
        let (x, y) = d.pixel(t, a);
        (
            (x - f64::from(base.0)).round() as i32,
            (y - f64::from(base.1)).round() as i32,
        )
    };
    let mut pts = Vec::with_capacity(2 * k + 2);
    for i in 0..=k {
        pts.push(rel(t1, a0 + (a1 - a0) * i as f64 / k as f64));
    }
    if t0 <= 0.0 {
        pts.push(rel(0.0, 0.0));
    } else {
        for i in (0..=k).rev() {
            pts.push(rel(t0, a0 + (a1 - a0) * i as f64 / k as f64));
        }
    }
    pts
}

/// Draws `chart` on `area`; a hover target at each cell's centre. Neighbouring cells of a
/// ring at the same colour level ([`cell_level`]) are filled as one sector, coloured at
/// that level: the same picture with far fewer fills where the data are smooth.
///
/// # Errors
/// The backend's drawing errors, as text; a chart whose values are not rows × columns.
pub fn draw_hemisphere<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    theme: &Theme,
    chart: &HemisphereChart,
) -> Result<Vec<Hover>, String> {
    let (nt, np) = (chart.theta_r_deg.len(), chart.phi_r_deg.len());
    if chart.values.len() != nt * np {
        return Err(format!(
            "hemisphere chart: {} values for {nt} θr × {np} φr",
            chart.values.len()
        ));
    }
    area.fill(&theme.background).map_err(err)?;
    let base = area.get_base_pixel();
    let d = DiscLayout::of(area.dim_in_pixel(), base, theme);
    let rel = |(x, y): (f64, f64)| {
        (
            (x - f64::from(base.0)).round() as i32,
            (y - f64::from(base.1)).round() as i32,
        )
    };
    let (w, _) = area.dim_in_pixel();
    let title = theme.text(16.0).pos(Pos::new(HPos::Center, VPos::Center));
    area.draw(&Text::new(
        chart.title.clone(),
        (
            (w / 2) as i32,
            theme.px(10.0) as i32 + theme.px(15.0) as i32,
        ),
        title,
    ))
    .map_err(err)?;
    let range = colour_range(chart);
    let what = match chart.scale {
        HemiScale::LogBrdf => "BRDF = ",
        HemiScale::Residual => "log₁₀(model / data) = ",
    };
    let unit = match chart.scale {
        HemiScale::LogBrdf => " sr⁻¹",
        HemiScale::Residual => "",
    };
    // A read-out "<lead>θr = …°, φr = …°, <what>…<unit>" of (θr, φr, value).
    let valued = |lead: &str| -> std::sync::Arc<[Piece]> {
        vec![
            Piece::Text(format!("{lead}θr = ")),
            Piece::Value(0),
            Piece::Text("°, φr = ".into()),
            Piece::Value(1),
            Piece::Text(format!("°, {what}")),
            Piece::Value(2),
            Piece::Text(unit.into()),
        ]
        .into()
    };
    let template = valued("");
    let none: std::sync::Arc<[Piece]> = vec![
        Piece::Text("θr = ".into()),
        Piece::Value(0),
        Piece::Text("°, φr = ".into()),
        Piece::Value(1),
        Piece::Text("°: no data".into()),
    ]
    .into();
    let mut hovers = Vec::with_capacity(nt * np);
    for i in 0..nt {
        let (t0, t1) = cell_edges(&chart.theta_r_deg, i);
        let (t0, t1) = (t0.clamp(0.0, 90.0), t1.clamp(0.0, 90.0));
        let row = &chart.values[i * np..(i + 1) * np];
        let levels: Vec<Option<u8>> = row
            .iter()
            .map(|&v| cell_level(chart.scale, range, v))
            .collect();
        let mut j = 0;
        while j < np {
            let mut k = j;
            while k + 1 < np && levels[k + 1] == levels[j] {
                k += 1;
            }
            let (a0, _) = phi_edges(&chart.phi_r_deg, j);
            let (_, a1) = phi_edges(&chart.phi_r_deg, k);
            let colour =
                levels[j].map_or(NO_DATA, |l| scale_colour(chart.scale, f64::from(l) / 255.0));
            let pts = sector(&d, base, (t0, t1), (a0, a1));
            area.draw(&Polygon::new(pts, colour.filled()))
                .map_err(err)?;
            j = k + 1;
        }
        for j in 0..np {
            let v = row[j];
            let (x, y) = d.pixel(chart.theta_r_deg[i], chart.phi_r_deg[j]);
            let readout = match levels[j] {
                Some(_) => Readout::new(
                    template.clone(),
                    [chart.theta_r_deg[i], chart.phi_r_deg[j], v],
                ),
                None => Readout::new(
                    none.clone(),
                    [chart.theta_r_deg[i], chart.phi_r_deg[j], 0.0],
                ),
            };
            hovers.push(Hover {
                x: x.round() as i32,
                y: y.round() as i32,
                readout,
            });
        }
    }
    // Rings every 30° of θr, spokes every 45° of φr, labelled.
    let grid = theme.foreground.mix(0.35).stroke_width(theme.px(1.0));
    let small = theme.text(11.0).pos(Pos::new(HPos::Center, VPos::Center));
    for t in [30.0, 60.0, 90.0] {
        let ring: Vec<(i32, i32)> = (0..=120)
            .map(|k| rel(d.pixel(t, f64::from(k) * 3.0)))
            .collect();
        area.draw(&PathElement::new(ring, grid)).map_err(err)?;
        let at = rel(d.pixel(t, 100.0));
        area.draw(&Text::new(format!("{t}°"), at, small.clone()))
            .map_err(err)?;
    }
    let lab = f64::from(theme.px(13.0));
    for k in 0..8 {
        let a = f64::from(k) * 45.0;
        area.draw(&PathElement::new(
            vec![rel(d.pixel(0.0, a)), rel(d.pixel(90.0, a))],
            grid,
        ))
        .map_err(err)?;
        let (x, y) = d.pixel(90.0, a);
        let (ux, uy) = (x - d.cx, y - d.cy);
        let at = rel((x + ux / d.radius_px * lab, y + uy / d.radius_px * lab));
        area.draw(&Text::new(format!("{}°", fmt_tick(a)), at, small.clone()))
            .map_err(err)?;
    }
    // The measured directions, over the cells and the grid.
    let mark_r = theme.px(MARK_RADIUS_PX);
    let outline = theme.foreground.stroke_width(theme.px(1.0));
    let measured = valued("measured ");
    for m in &chart.marks {
        let (x, y) = d.pixel(m.theta_r_deg, m.phi_r_deg);
        let at = rel((x, y));
        let colour = cell_level(chart.scale, range, m.value)
            .map_or(NO_DATA, |l| scale_colour(chart.scale, f64::from(l) / 255.0));
        area.draw(&Circle::new(at, mark_r, colour.filled()))
            .map_err(err)?;
        area.draw(&Circle::new(at, mark_r, outline)).map_err(err)?;
        hovers.push(Hover {
            x: x.round() as i32,
            y: y.round() as i32,
            readout: Readout::new(measured.clone(), [m.theta_r_deg, m.phi_r_deg, m.value]),
        });
    }
    // The specular direction (ring) and the source's (cross).
    let fg = theme.foreground.stroke_width(theme.px(2.0));
    let spec = rel(d.pixel(chart.theta_i_deg, 180.0));
    area.draw(&Circle::new(spec, theme.px(5.0), fg))
        .map_err(err)?;
    let src = rel(d.pixel(chart.theta_i_deg, 0.0));
    let c = theme.px(5.0) as i32;
    for (a, b) in [((-c, -c), (c, c)), ((-c, c), (c, -c))] {
        area.draw(&PathElement::new(
            vec![(src.0 + a.0, src.1 + a.1), (src.0 + b.0, src.1 + b.1)],
            fg,
        ))
        .map_err(err)?;
    }
    // The legend below the disc.
    let (_, h) = area.dim_in_pixel();
    let ly = h as i32 - theme.px(10.0) as i32 - theme.px(10.0) as i32;
    let left = theme.text(12.0).pos(Pos::new(HPos::Left, VPos::Center));
    let mut x = theme.px(12.0) as i32;
    area.draw(&Circle::new((x, ly), theme.px(5.0), fg))
        .map_err(err)?;
    let t = format!(
        "specular (θi = {}°, φr = 180°)",
        fmt_tick(chart.theta_i_deg)
    );
    area.draw(&Text::new(
        t,
        (x + c + theme.px(4.0) as i32, ly),
        left.clone(),
    ))
    .map_err(err)?;
    x += theme.px(230.0) as i32;
    for (a, b) in [((-c, -c), (c, c)), ((-c, c), (c, -c))] {
        area.draw(&PathElement::new(
            vec![(x + a.0, ly + a.1), (x + b.0, ly + b.1)],
            fg,
        ))
        .map_err(err)?;
    }
    area.draw(&Text::new(
        "source (φr = 0°)",
        (x + c + theme.px(4.0) as i32, ly),
        left.clone(),
    ))
    .map_err(err)?;
    x += theme.px(140.0) as i32;
    area.draw(&Rectangle::new(
        [(x - c, ly - c), (x + c, ly + c)],
        NO_DATA.filled(),
    ))
    .map_err(err)?;
    area.draw(&Text::new(
        "no data",
        (x + c + theme.px(4.0) as i32, ly),
        left,
    ))
    .map_err(err)?;
    // The colour bar beside the disc.
    let bx = (d.cx + d.radius_px) as i32 + theme.px(40.0) as i32;
    let rect = (
        bx,
        (d.cy - d.radius_px) as i32,
        bx + theme.px(18.0) as i32,
        (d.cy + d.radius_px) as i32,
    );
    let axis = match chart.scale {
        HemiScale::LogBrdf => Axis::new("log₁₀ BRDF", "sr⁻¹"),
        HemiScale::Residual => Axis::new("log₁₀(model / data)", ""),
    };
    let colour = |t: f64| scale_colour(chart.scale, t);
    colour_bar_with(area, theme, &axis, range, rect, &colour)?;
    Ok(hovers)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_steps_round_up() {
        assert_eq!(nice_up(0.13), 0.2);
        assert_eq!(nice_up(0.2), 0.2);
        assert_eq!(nice_up(3.1), 5.0);
        assert_eq!(nice_up(7.0), 10.0);
        assert_eq!(nice_up(0.0), 0.1);
    }

    #[test]
    fn azimuth_edges_wrap() {
        let phi = [0.0, 90.0, 180.0, 270.0];
        assert_eq!(phi_edges(&phi, 0), (-45.0, 45.0));
        assert_eq!(phi_edges(&phi, 3), (225.0, 315.0));
    }

    #[test]
    fn diverging_ends_and_middle() {
        assert_eq!(diverging(0.0), RGBColor(33, 102, 172));
        assert_eq!(diverging(0.5), RGBColor(247, 247, 247));
        assert_eq!(diverging(1.0), RGBColor(178, 24, 43));
    }
}
