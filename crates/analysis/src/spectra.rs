//! Parameter spectra m(λ), n(λ), ρd(λ), ρs(λ), … from per-wavelength fits, and the s + p
//! pairing for joint fits.

use serde::{Deserialize, Serialize};
use specula_brdf::Polarization;

use crate::{CurveData, CurveFit, JointFit};

/// One fitted parameter as a function of λ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParameterSeries {
    /// Parameter name (`rho_d`, `rho_s`, `m`, `n`, `k`, …).
    pub name: String,
    /// Value at each wavelength of the spectrum.
    pub value: Vec<f64>,
    /// Standard error at each wavelength.
    pub stderr: Vec<Option<f64>>,
}

/// The parameters of one model, sample, analyzer and θi against λ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParameterSpectrum {
    /// Sample id.
    pub sample: String,
    /// Analyzer (`None` for joint s + p fits).
    pub polarization: Option<Polarization>,
    /// Incidence zenith, degrees.
    pub theta_i_deg: f64,
    /// Model name.
    pub model: String,
    /// Wavelengths, nm, ascending.
    pub lambda_nm: Vec<f64>,
    /// One series per parameter.
    pub params: Vec<ParameterSeries>,
}

struct Row<'a> {
    sample: &'a str,
    pol: Option<Polarization>,
    theta_i: f64,
    model: &'a str,
    lambda: f64,
    report: &'a specula_fit::FitReport,
}

fn build(mut rows: Vec<Row<'_>>) -> Vec<ParameterSpectrum> {
    rows.sort_by(|a, b| {
        (a.sample, a.model)
            .cmp(&(b.sample, b.model))
            .then(pol_rank(a.pol).cmp(&pol_rank(b.pol)))
            .then(a.theta_i.total_cmp(&b.theta_i))
            .then(a.lambda.total_cmp(&b.lambda))
    });
    let mut out: Vec<ParameterSpectrum> = Vec::new();
    for r in rows {
        let same = out.last().is_some_and(|s| {
            s.sample == r.sample
                && s.model == r.model
                && s.polarization == r.pol
                && s.theta_i_deg == r.theta_i
        });
        if !same {
            out.push(ParameterSpectrum {
                sample: r.sample.to_string(),
                polarization: r.pol,
                theta_i_deg: r.theta_i,
                model: r.model.to_string(),
                lambda_nm: Vec::new(),
                params: r
                    .report
                    .params
                    .iter()
                    .map(|p| ParameterSeries {
                        name: p.name.clone(),
                        value: Vec::new(),
                        stderr: Vec::new(),
                    })
                    .collect(),
            });
        }
        if let Some(s) = out.last_mut() {
            s.lambda_nm.push(r.lambda);
            for (series, p) in s.params.iter_mut().zip(&r.report.params) {
                series.value.push(p.value);
                series.stderr.push(p.stderr);
            }
        }
    }
    out
}

fn pol_rank(p: Option<Polarization>) -> u8 {
    match p {
        Some(Polarization::S) => 0,
        Some(Polarization::P) => 1,
        Some(Polarization::Unpolarized) => 2,
        None => 3,
    }
}

/// Groups per-curve fits by (sample, model, analyzer, θi) and orders each group by λ.
pub fn parameter_spectra<'a>(
    fits: impl IntoIterator<Item = &'a CurveFit>,
) -> Vec<ParameterSpectrum> {
    build(
        fits.into_iter()
            .map(|f| Row {
                sample: &f.id.sample,
                pol: Some(f.id.polarization),
                theta_i: f.id.theta_i_deg,
                model: &f.model_name,
                lambda: f.id.lambda_nm,
                report: &f.report,
            })
            .collect(),
    )
}

/// [`parameter_spectra`] for joint fits (keyed by their first curve; analyzer `None`).
pub fn joint_parameter_spectra<'a>(
    fits: impl IntoIterator<Item = &'a JointFit>,
) -> Vec<ParameterSpectrum> {
    build(
        fits.into_iter()
            .filter_map(|f| {
                let id = f.ids.first()?;
                Some(Row {
                    sample: &id.sample,
                    pol: None,
                    theta_i: id.theta_i_deg,
                    model: &f.model_name,
                    lambda: id.lambda_nm,
                    report: &f.report,
                })
            })
            .collect(),
    )
}

/// Pairs the s and p curves of the same sample, λ and θi, as `[s, p]` groups for
/// [`crate::fit_joint`] (curves without a partner are left out).
pub fn pair_sp(curves: &[CurveData]) -> Vec<Vec<CurveData>> {
    use specula_data::value_key;
    use std::collections::HashMap;
    let key = |c: &CurveData| {
        (
            c.id.sample.clone(),
            value_key(c.id.lambda_nm),
            value_key(c.id.theta_i_deg),
        )
    };
    let p_curves: HashMap<_, &CurveData> = curves
        .iter()
        .filter(|c| c.id.polarization == Polarization::P)
        .map(|c| (key(c), c))
        .collect();
    curves
        .iter()
        .filter(|c| c.id.polarization == Polarization::S)
        .filter_map(|s| p_curves.get(&key(s)).map(|p| vec![s.clone(), (*p).clone()]))
        .collect()
}
