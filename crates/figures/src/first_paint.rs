//! The explorer's first paint: the paper's Fig. 1 from a one-wavelength, one-angle slice
//! of the demo, generated on the spot (before the worker delivers the rest), on one axis.

use specula_charts::scenes::brdf_vs_theta_r;
use specula_charts::{Chart, CurvesChart, Series};
use specula_data::{Dataset, Polarization};
use specula_demo::{DemoConfig, generate};
use specula_protocol::Steps;

use crate::{DEFAULT_LAMBDA_NM, DEFAULT_THETA_I_DEG};

/// The paper's Fig. 1 geometry: θi = 30°, λ = 1550 nm.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure1 {
    pub theta_i_deg: f64,
    pub lambda_nm: f64,
}

impl Default for Figure1 {
    fn default() -> Self {
        Figure1 {
            theta_i_deg: DEFAULT_THETA_I_DEG,
            lambda_nm: DEFAULT_LAMBDA_NM,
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

/// The first paint: [`figure1_series`] of the demo slice, titled, on 0..90°.
///
/// # Errors
/// The demo generator's (none for the default configuration).
pub fn chart(fig: &Figure1) -> Result<Chart, String> {
    let ds = fig.dataset()?;
    Ok(Chart::Curves(CurvesChart::log_brdf_vs_theta_r(
        fig.title(),
        figure1_series(&ds, fig),
    )))
}

/// BRDF^s (solid) and BRDF^p (dashed) against θr > 0 for every sample of `ds` at
/// (λ, θi), as in the paper's Fig. 1.
pub fn figure1_series(ds: &Dataset, fig: &Figure1) -> Vec<Series> {
    let mut s = brdf_vs_theta_r(
        ds,
        &ds.samples_present(),
        &[Polarization::S, Polarization::P],
        fig.lambda_nm,
        fig.theta_i_deg,
        0.0,
    );
    for c in &mut s {
        c.points.retain(|p| p.0 > 0.0);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn peak(c: &Series) -> (f64, f64) {
        c.points
            .iter()
            .copied()
            .fold((0.0, f64::MIN), |a, p| if p.1 > a.1 { p } else { a })
    }

    #[test]
    fn figure1_has_s_and_p_for_every_sample_peaking_at_specular() {
        let fig = Figure1::default();
        let curves = figure1_series(&fig.dataset().unwrap(), &fig);
        let labels: Vec<&str> = curves.iter().map(|c| c.label.as_str()).collect();
        assert_eq!(
            labels,
            [
                "1# s", "1# p", "2# s", "2# p", "3# s", "3# p", "4# s", "4# p"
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
}
