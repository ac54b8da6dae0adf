//! Charts, generic over the plotters backend so that the same drawing code
//! serves the canvas in the page and any other backend.

use plotters::coord::Shift;
use plotters::prelude::*;
use specula_brdf::{Model, Polarization};

/// One drawn line: a label for the legend and (θr in degrees, BRDF in sr⁻¹).
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    pub label: String,
    pub color: RGBColor,
    pub points: Vec<(f64, f64)>,
}

/// What the demo chart shows: the paper's model (Beckmann facets, V-cavity
/// shadowing, Eq. (2) normalization, real index n) for a smooth sample.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoSettings {
    pub theta_i_deg: f64,
    pub lambda_nm: f64,
    pub rho_d: f64,
    pub rho_s: f64,
    pub m: f64,
    pub n: f64,
}

impl Default for DemoSettings {
    fn default() -> Self {
        DemoSettings {
            theta_i_deg: 30.0,
            lambda_nm: 1550.0,
            rho_d: 0.002,
            rho_s: 0.8,
            m: 0.15,
            n: 4.0,
        }
    }
}

impl DemoSettings {
    pub fn title(&self) -> String {
        format!(
            "Beckmann model, θi = {}°, λ = {} nm",
            self.theta_i_deg, self.lambda_nm
        )
    }
}

/// θr from 0° to 88° in 1° steps: the paper's figures show θr > 0, and the
/// model is undefined at grazing θr = 90°.
fn theta_r_grid_deg() -> impl Iterator<Item = f64> {
    (0..=88).map(f64::from)
}

/// BRDF^s and BRDF^p against θr for the demo settings.
pub fn demo_curves(s: &DemoSettings) -> Result<Vec<Curve>, String> {
    let model = Model::beckmann(s.rho_d, s.rho_s, s.m, s.n).map_err(|e| e.to_string())?;
    [
        ("BRDF^s", Polarization::S, RGBColor(0x1f, 0x77, 0xb4)),
        ("BRDF^p", Polarization::P, RGBColor(0xd6, 0x27, 0x28)),
    ]
    .into_iter()
    .map(|(label, pol, color)| {
        let points = theta_r_grid_deg()
            .map(|theta_r_deg| {
                model
                    .eval_in_plane(s.theta_i_deg, theta_r_deg, s.lambda_nm, pol)
                    .map(|f| (theta_r_deg, f))
                    .map_err(|e| e.to_string())
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Curve {
            label: label.to_string(),
            color,
            points,
        })
    })
    .collect()
}

/// The y range of a log axis: whole decades around the positive values.
fn log_range(curves: &[Curve]) -> (f64, f64) {
    let positive = curves
        .iter()
        .flat_map(|c| &c.points)
        .map(|p| p.1)
        .filter(|&y| y > 0.0);
    let (lo, hi) = positive.fold((f64::INFINITY, 0.0_f64), |(lo, hi), y| {
        (lo.min(y), hi.max(y))
    });
    if hi > 0.0 {
        (
            10f64.powf(lo.log10().floor()),
            10f64.powf(hi.log10().ceil()),
        )
    } else {
        (1e-3, 1.0)
    }
}

/// log BRDF against θr (paper Fig. 1 style). `scale` is the device pixel
/// ratio: fonts and line widths grow with it so that the chart reads the
/// same on every screen.
pub fn draw_log_brdf_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    curves: &[Curve],
    scale: f64,
) -> Result<(), String> {
    let px = |v: f64| (v * scale).round() as u32;
    let font = |v: f64| ("sans-serif", v * scale);
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let (y_lo, y_hi) = log_range(curves);
    let mut chart = ChartBuilder::on(root)
        .caption(title, font(16.0))
        .margin(px(12.0))
        .x_label_area_size(px(40.0))
        .y_label_area_size(px(64.0))
        .build_cartesian_2d(0f64..90f64, (y_lo..y_hi).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("θr (°)")
        .y_desc("BRDF (sr⁻¹)")
        .label_style(font(12.0))
        .axis_desc_style(font(13.0))
        .y_label_formatter(&|y| format!("{y:.0e}"))
        .draw()
        .map_err(err)?;
    for curve in curves {
        let style = ShapeStyle::from(curve.color).stroke_width(px(2.0).max(1));
        let color = curve.color;
        chart
            .draw_series(LineSeries::new(curve.points.iter().copied(), style))
            .map_err(err)?
            .label(curve.label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .label_font(font(12.0))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_curves_peak_near_the_specular_angle_and_s_exceeds_p() {
        let settings = DemoSettings::default();
        let curves = demo_curves(&settings).unwrap();
        assert_eq!(curves.len(), 2);
        for curve in &curves {
            assert_eq!(curve.points.len(), 89);
            assert!(curve.points.iter().all(|p| p.1.is_finite() && p.1 > 0.0));
            let peak = curve
                .points
                .iter()
                .copied()
                .fold((0.0, 0.0), |a, p| if p.1 > a.1 { p } else { a });
            // The printed Eq. (2) divides by cos θr sin(θi + θr), which leans
            // the lobe slightly past specular; the peak stays within 2°.
            assert!(
                (peak.0 - settings.theta_i_deg).abs() <= 2.0,
                "{} peaks near θr = θi, not at {}",
                curve.label,
                peak.0
            );
        }
        // Paper finding 6: BRDF^s > BRDF^p at the specular peak.
        let at = |c: &Curve| c.points[30].1;
        assert!(at(&curves[0]) > at(&curves[1]));
    }

    #[test]
    fn log_range_spans_whole_decades() {
        let c = Curve {
            label: String::new(),
            color: BLACK,
            points: vec![(0.0, 0.004), (1.0, 23.0), (2.0, -1.0)],
        };
        assert_eq!(log_range(&[c]), (1e-3, 100.0));
    }
}
