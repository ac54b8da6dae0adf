//! Charts, generic over the plotters backend so that the same drawing code
//! serves the canvas in the page and any other backend.

use plotters::coord::Shift;
use plotters::prelude::*;
use specula_data::{Dataset, Polarization};
use specula_demo::{DemoConfig, generate};
use specula_protocol::Steps;

/// One drawn line: a label for the legend and (θr in degrees, BRDF in sr⁻¹).
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    pub label: String,
    pub color: RGBColor,
    /// Drawn dashed (the p analyzer, as in the paper's figures).
    pub dashed: bool,
    pub points: Vec<(f64, f64)>,
}

/// The paper's Fig. 1 geometry: θi = 30°, λ = 1550 nm.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure1 {
    pub theta_i_deg: f64,
    pub lambda_nm: f64,
}

impl Default for Figure1 {
    fn default() -> Self {
        Figure1 {
            theta_i_deg: 30.0,
            lambda_nm: 1550.0,
        }
    }
}

impl Figure1 {
    pub fn title(&self) -> String {
        format!(
            "Demo samples 1#–4#, θi = {}°, λ = {} nm",
            self.theta_i_deg, self.lambda_nm
        )
    }

    /// The demo dataset at this geometry only: the same generator and seed
    /// as the full dataset, restricted to one λ and one θi.
    pub fn dataset(&self) -> Result<Dataset, String> {
        let mut config = DemoConfig::default();
        config.plan.wavelengths_nm = Steps::List(vec![self.lambda_nm]);
        config.plan.theta_i_deg = Steps::List(vec![self.theta_i_deg]);
        generate(&config).map_err(|e| e.to_string())
    }
}

/// One colour per sample (a colour-blind-safe palette, Okabe & Ito 2008).
pub const SAMPLE_COLORS: [RGBColor; 4] = [
    RGBColor(0xd5, 0x5e, 0x00),
    RGBColor(0x00, 0x72, 0xb2),
    RGBColor(0x00, 0x9e, 0x73),
    RGBColor(0xcc, 0x79, 0xa7),
];

/// BRDF^s and BRDF^p against θr > 0 for every sample of `ds` at (λ, θi),
/// as in the paper's Fig. 1.
pub fn figure1_curves(ds: &Dataset, fig: &Figure1) -> Vec<Curve> {
    let mut curves = Vec::new();
    for (i, sample) in ds.samples().iter().enumerate() {
        let Ok(idx) = u16::try_from(i) else { break };
        for (pol, name, dashed) in [(Polarization::S, "s", false), (Polarization::P, "p", true)] {
            let Some(c) = ds.curve(idx, pol, fig.lambda_nm, fig.theta_i_deg) else {
                continue;
            };
            let points = c
                .theta_r_deg()
                .into_iter()
                .zip(c.brdf())
                .filter(|&(t, f)| t > 0.0 && f > 0.0)
                .collect();
            curves.push(Curve {
                label: format!("{} BRDF^{name}", sample.id),
                color: SAMPLE_COLORS[i % SAMPLE_COLORS.len()],
                dashed,
                points,
            });
        }
    }
    curves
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
        let points = curve.points.iter().copied();
        let series = if curve.dashed {
            let (dash, gap) = (px(6.0).max(1), px(4.0).max(1));
            chart.draw_series(DashedLineSeries::new(points, dash, gap, style))
        } else {
            chart.draw_series(LineSeries::new(points, style))
        };
        let dashed = curve.dashed;
        series
            .map_err(err)?
            .label(curve.label.clone())
            .legend(move |(x, y)| {
                let w = if dashed { 8 } else { 20 };
                PathElement::new(vec![(x, y), (x + w, y)], color.stroke_width(2))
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

    fn peak(c: &Curve) -> (f64, f64) {
        c.points
            .iter()
            .copied()
            .fold((0.0, f64::MIN), |a, p| if p.1 > a.1 { p } else { a })
    }

    #[test]
    fn figure1_has_s_and_p_for_every_sample_peaking_at_specular() {
        let fig = Figure1::default();
        let curves = figure1_curves(&fig.dataset().unwrap(), &fig);
        let labels: Vec<&str> = curves.iter().map(|c| c.label.as_str()).collect();
        assert_eq!(
            labels,
            [
                "1# BRDF^s",
                "1# BRDF^p",
                "2# BRDF^s",
                "2# BRDF^p",
                "3# BRDF^s",
                "3# BRDF^p",
                "4# BRDF^s",
                "4# BRDF^p"
            ]
        );
        for c in &curves {
            assert!(
                c.points
                    .iter()
                    .all(|p| p.0 > 0.0 && p.1 > 0.0 && p.1.is_finite())
            );
            // θr > 0 of the −88..88 grid at θi = 30°: 2..18 and 42..88 coarse
            // (9 + 24), 20..40 fine (21).
            assert_eq!(c.points.len(), 54, "{}", c.label);
            // The 1# peak may lean up to 1° past specular (docs/demo-data.md).
            assert!(
                (peak(c).0 - fig.theta_i_deg).abs() <= 1.0,
                "{} peaks at {}",
                c.label,
                peak(c).0
            );
        }
        // The paper's findings 2 and 6 at this geometry: smoother peaks
        // higher, and s above p.
        let peaks: Vec<f64> = curves.iter().map(|c| peak(c).1).collect();
        for pair in peaks.chunks(2) {
            assert!(pair[0] > pair[1], "s above p: {pair:?}");
        }
        assert!(
            peaks
                .chunks(2)
                .map(|p| p[0])
                .collect::<Vec<_>>()
                .windows(2)
                .all(|w| w[0] < w[1])
        );
    }

    #[test]
    fn log_range_spans_whole_decades() {
        let c = Curve {
            label: String::new(),
            color: BLACK,
            dashed: false,
            points: vec![(0.0, 0.004), (1.0, 23.0), (2.0, -1.0)],
        };
        assert_eq!(log_range(&[c]), (1e-3, 100.0));
    }
}
