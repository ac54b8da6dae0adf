//! A scan's points in the explorer's formats, through `specula-data`'s
//! writers (`GET /scans/<id>/export.csv` and `.json`; columns in
//! docs/formats.md).
//!
//! A plan with `repeats > 1` measures each geometry several times; the
//! export gives one row per geometry with the mean BRDF and, as σ, the
//! standard uncertainty of that mean (sample standard deviation / √n). With
//! one repeat σ is empty (the bridge has no per-reading uncertainty).

use specula_data::{DataError, Dataset, DatasetBuilder, Point};
use specula_protocol::{Polarization, ScanPoint};

/// Which writer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExportFormat {
    Csv,
    Json,
}

fn data_polarization(p: Polarization) -> specula_data::Polarization {
    match p {
        Polarization::S => specula_data::Polarization::S,
        Polarization::P => specula_data::Polarization::P,
        Polarization::Unpolarized => specula_data::Polarization::Unpolarized,
    }
}

/// The points as a dataset of one sample, repeats averaged.
pub fn dataset(sample: &str, points: &[ScanPoint]) -> Result<Dataset, DataError> {
    let mut b = DatasetBuilder::with_capacity(points.len());
    let s = b.sample_index(sample).map_err(DataError::new)?;
    // Points of one geometry are consecutive (repeats are the innermost loop).
    let mut i = 0;
    while i < points.len() {
        let p = &points[i];
        let mut j = i + 1;
        while j < points.len() && points[j].repeat > 0 && same_geometry(p, &points[j]) {
            j += 1;
        }
        let group = &points[i..j];
        let n = group.len() as f64;
        let mean = group.iter().map(|q| q.brdf).sum::<f64>() / n;
        let sigma = (group.len() > 1).then(|| {
            let var = group.iter().map(|q| (q.brdf - mean).powi(2)).sum::<f64>() / (n - 1.0);
            (var / n).sqrt()
        });
        b.push(Point {
            sample: s,
            theta_i_deg: p.theta_i_deg,
            phi_i_deg: p.phi_i_deg,
            theta_r_deg: p.theta_r_deg,
            phi_r_deg: p.phi_r_deg,
            lambda_nm: p.lambda_nm,
            polarization: data_polarization(p.polarization),
            brdf: mean,
            sigma: sigma.filter(|v| *v > 0.0),
        })
        .map_err(|e| DataError::new(format!("point {}: {}", p.seq, e.message)))?;
        i = j;
    }
    Ok(b.finish())
}

fn same_geometry(a: &ScanPoint, b: &ScanPoint) -> bool {
    a.theta_i_deg == b.theta_i_deg
        && a.phi_i_deg == b.phi_i_deg
        && a.theta_r_deg == b.theta_r_deg
        && a.phi_r_deg == b.phi_r_deg
        && a.lambda_nm == b.lambda_nm
        && a.polarization == b.polarization
}

/// The export file's bytes.
pub fn export(
    sample: &str,
    points: &[ScanPoint],
    format: ExportFormat,
) -> Result<Vec<u8>, DataError> {
    let ds = dataset(sample, points)?;
    let mut out = Vec::new();
    match format {
        ExportFormat::Csv => specula_data::csvfmt::write_csv(&ds, &mut out)?,
        ExportFormat::Json => specula_data::json::write_json(&ds, &mut out)?,
    }
    Ok(out)
}
