//! A scan's points as an explorer dataset: the one conversion the bridge's
//! export and the page's live chart share, so the two always agree.

use crate::{Polarization, ScanPoint};
use specula_data::{DataError, Dataset, DatasetBuilder, Point};

fn data_polarization(p: Polarization) -> specula_data::Polarization {
    match p {
        Polarization::S => specula_data::Polarization::S,
        Polarization::P => specula_data::Polarization::P,
        Polarization::Unpolarized => specula_data::Polarization::Unpolarized,
    }
}

/// A scan's points (in seq order) as a dataset of one sample: one point per
/// geometry, the mean BRDF of its repeats and, with more than one repeat,
/// σ = the standard uncertainty of that mean, s/√n (JCGM 100, 4.2.3). With
/// one repeat σ is empty (no per-reading uncertainty is known).
pub fn scan_dataset(sample: &str, points: &[ScanPoint]) -> Result<Dataset, DataError> {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn point(seq: u64, theta_r_deg: f64, repeat: u32, brdf: f64) -> ScanPoint {
        ScanPoint {
            seq,
            theta_i_deg: 30.0,
            phi_i_deg: 0.0,
            theta_r_deg,
            phi_r_deg: 180.0,
            lambda_nm: 1550.0,
            polarization: Polarization::S,
            repeat,
            signal: 0.0,
            dark: 0.0,
            reference: 1.0,
            brdf,
        }
    }

    #[test]
    fn repeats_become_their_mean_with_the_standard_uncertainty_of_the_mean() {
        // θr = 10°: readings 1, 2, 3 → mean 2, s = 1, σ = 1/√3 (hand computed);
        // θr = 12°: one reading → no σ.
        let points = [
            point(0, 10.0, 0, 1.0),
            point(1, 10.0, 1, 2.0),
            point(2, 10.0, 2, 3.0),
            point(3, 12.0, 0, 0.5),
        ];
        let ds = scan_dataset("4#", &points).unwrap();
        let rows: Vec<Point> = ds.points().collect();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].theta_r_deg, 10.0);
        assert!((rows[0].brdf - 2.0).abs() < 1e-15);
        assert!((rows[0].sigma.unwrap() - 1.0 / 3f64.sqrt()).abs() < 1e-15);
        assert_eq!(rows[1].brdf, 0.5);
        assert_eq!(rows[1].sigma, None);
    }
}
