//! The hemisphere as a 3-D lobe (plotters' 3-D coordinates): each viewing direction
//! (θr, φr) is drawn at a distance from the origin that is its BRDF in decades above the
//! chart's floor ([`crate::polar_radius`]; at most four decades), the surface normal up, φr
//! = 0° (the source's side) towards −x as on the disc. The surface is the quads between
//! neighbouring grid nodes, coloured as the disc colours them (viridis of log₁₀ BRDF),
//! drawn from the farthest to the nearest; a quad with a corner without a value is left
//! out. `yaw_deg` turns the view about the normal, `pitch_deg` tilts it.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::hemisphere::{HemiScale, HemisphereChart, cell_colour, colour_range};
use crate::{Hover, Piece, Readout, Theme, err, polar_radius};

/// A lobe chart: a hemisphere image and the view's angles.
#[derive(Clone, Debug, PartialEq)]
pub struct LobeChart {
    /// The image (its title, θi, grid and values; [`HemiScale::LogBrdf`]).
    pub image: HemisphereChart,
    /// Rotation about the normal, degrees.
    pub yaw_deg: f64,
    /// Tilt towards the viewer, degrees.
    pub pitch_deg: f64,
}

/// The decades the lobe spans below its top.
pub const LOBE_DECADES: f64 = 4.0;

/// The 3-D point of direction (θr, φr) at radius `r`: x = −r sin θr cos φr, y = r cos θr
/// (the normal), z = r sin θr sin φr.
pub fn lobe_point(theta_r_deg: f64, phi_r_deg: f64, r: f64) -> (f64, f64, f64) {
    let (st, ct) = theta_r_deg.to_radians().sin_cos();
    let (sp, cp) = phi_r_deg.to_radians().sin_cos();
    (-r * st * cp, r * ct, r * st * sp)
}

/// Draws `chart` on `area`; a hover target at each node drawn.
///
/// # Errors
/// The backend's drawing errors, as text; values that are not rows × columns.
pub fn draw_lobe<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    theme: &Theme,
    chart: &LobeChart,
) -> Result<Vec<Hover>, String> {
    let im = &chart.image;
    let (nt, np) = (im.theta_r_deg.len(), im.phi_r_deg.len());
    if im.values.len() != nt * np {
        return Err(format!(
            "lobe chart: {} values for {nt} θr × {np} φr",
            im.values.len()
        ));
    }
    area.fill(&theme.background).map_err(err)?;
    let log = HemisphereChart {
        scale: HemiScale::LogBrdf,
        ..im.clone()
    };
    let range = colour_range(&log);
    let (hi, lo) = (10f64.powf(range.1), 10f64.powf(range.1 - LOBE_DECADES));
    let (yaw, pitch) = (chart.yaw_deg.to_radians(), chart.pitch_deg.to_radians());
    let mut cc = ChartBuilder::on(area)
        .caption(&im.title, theme.text(16.0))
        .margin(theme.px(10.0))
        .build_cartesian_3d(-1.0..1.0, 0.0..1.0, -1.0..1.0)
        .map_err(err)?;
    cc.with_projection(|mut pb| {
        pb.yaw = yaw;
        pb.pitch = pitch;
        pb.scale = 0.9;
        pb.into_matrix()
    });
    let grid = theme.foreground.mix(0.35).stroke_width(theme.px(1.0));
    // The surface's rim (θr = 90°) and the normal.
    let rim: Vec<_> = (0..=72)
        .map(|k| lobe_point(90.0, f64::from(k) * 5.0, 1.0))
        .collect();
    cc.draw_series([PathElement::new(rim, grid)]).map_err(err)?;
    cc.draw_series([PathElement::new(
        vec![(0.0, 0.0, 0.0), (0.0, 1.0, 0.0)],
        grid,
    )])
    .map_err(err)?;
    let node = |i: usize, j: usize| {
        let v = im.values[i * np + j];
        (v > 0.0 && v.is_finite())
            .then(|| lobe_point(im.theta_r_deg[i], im.phi_r_deg[j], polar_radius(v, lo, hi)))
    };
    let spec = cc.as_coord_spec();
    let mut quads = Vec::new();
    for i in 0..nt.saturating_sub(1) {
        for j in 0..np {
            let j1 = (j + 1) % np;
            if np < 2 {
                break;
            }
            let (Some(a), Some(b), Some(c), Some(d)) =
                (node(i, j), node(i, j1), node(i + 1, j1), node(i + 1, j))
            else {
                continue;
            };
            let mean = (im.values[i * np + j]
                * im.values[i * np + j1]
                * im.values[(i + 1) * np + j1]
                * im.values[(i + 1) * np + j])
                .powf(0.25);
            let Some(colour) = cell_colour(HemiScale::LogBrdf, range, mean) else {
                continue;
            };
            let cx = (a.0 + b.0 + c.0 + d.0) / 4.0;
            let cy = (a.1 + b.1 + c.1 + d.1) / 4.0;
            let cz = (a.2 + b.2 + c.2 + d.2) / 4.0;
            let depth = spec.projected_depth(&cx, &cy, &cz);
            quads.push((depth, [a, b, c, d], colour));
        }
    }
    // Farthest first: plotters' larger projected depth is farther from the viewer.
    quads.sort_by_key(|q| std::cmp::Reverse(q.0));
    // Filled quads only: outlining each as well doubled the drawing time in the page.
    cc.draw_series(
        quads
            .iter()
            .map(|(_, q, c)| Polygon::new(q.to_vec(), c.filled())),
    )
    .map_err(err)?;
    // The incident direction (θi, φi = 0) as a line to the rim.
    let fg = theme.foreground.stroke_width(theme.px(2.0));
    cc.draw_series([PathElement::new(
        vec![(0.0, 0.0, 0.0), lobe_point(im.theta_i_deg, 0.0, 1.0)],
        fg,
    )])
    .map_err(err)?;
    let template: std::sync::Arc<[Piece]> = vec![
        Piece::Text("θr = ".into()),
        Piece::Value(0),
        Piece::Text("°, φr = ".into()),
        Piece::Value(1),
        Piece::Text("°, BRDF = ".into()),
        Piece::Value(2),
        Piece::Text(" sr⁻¹".into()),
    ]
    .into();
    let spec = cc.as_coord_spec();
    let mut hovers = Vec::new();
    for i in 0..nt {
        for j in 0..np {
            if let Some(p) = node(i, j) {
                let (x, y) = spec.translate(&p);
                hovers.push(Hover {
                    x,
                    y,
                    readout: Readout::new(
                        template.clone(),
                        [im.theta_r_deg[i], im.phi_r_deg[j], im.values[i * np + j]],
                    ),
                });
            }
        }
    }
    Ok(hovers)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_normal_is_up_and_the_source_side_is_minus_x() {
        let (x, y, z) = lobe_point(0.0, 0.0, 1.0);
        assert!(x.abs() < 1e-15 && (y - 1.0).abs() < 1e-15 && z.abs() < 1e-15);
        let (x, y, z) = lobe_point(90.0, 0.0, 0.5);
        assert!((x + 0.5).abs() < 1e-15 && y.abs() < 1e-15 && z.abs() < 1e-15);
        let (x, _, z) = lobe_point(90.0, 90.0, 1.0);
        assert!(x.abs() < 1e-15 && (z - 1.0).abs() < 1e-15);
    }
}
