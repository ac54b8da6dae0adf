//! The demo dataset reproduces the paper's six findings (PAPER.md,
//! "Findings"), each checked on the generated data itself — noise, drift,
//! jitter and Eq. (1) reduction included.

use specula_data::{Dataset, Polarization};
use specula_demo::{DemoConfig, SAMPLES, generate};
use std::sync::OnceLock;

fn demo() -> &'static Dataset {
    static DEMO: OnceLock<Dataset> = OnceLock::new();
    DEMO.get_or_init(|| generate(&DemoConfig::default()).unwrap())
}

fn sample(id: &str) -> u16 {
    demo().sample_by_id(id).unwrap()
}

/// (θr, BRDF) of one curve, θr > 0 only (the side the paper shows).
fn curve(id: &str, pol: Polarization, lambda_nm: f64, theta_i_deg: f64) -> Vec<(f64, f64)> {
    let c = demo()
        .curve(sample(id), pol, lambda_nm, theta_i_deg)
        .unwrap();
    c.theta_r_deg()
        .into_iter()
        .zip(c.brdf())
        .filter(|p| p.0 > 0.0)
        .collect()
}

fn at(curve: &[(f64, f64)], theta_r_deg: f64) -> f64 {
    curve.iter().find(|p| p.0 == theta_r_deg).unwrap().1
}

const IDS: [&str; 4] = ["1#", "2#", "3#", "4#"];
const POLS: [Polarization; 2] = [Polarization::S, Polarization::P];
const LAMBDAS: [f64; 5] = [1200.0, 1550.0, 1800.0, 2100.0, 2400.0];

#[test]
fn the_grid_is_the_papers() {
    let ds = demo();
    assert_eq!(ds.samples().len(), 4);
    for (s, expected) in ds.samples().iter().zip(SAMPLES) {
        assert_eq!(s.id, expected.id);
        assert_eq!(s.ra_um, Some(expected.ra_um));
    }
    let lambdas = ds.wavelengths_nm();
    assert_eq!(lambdas.len(), 241);
    assert_eq!((lambdas[0], lambdas[240]), (1200.0, 2400.0));
    assert_eq!(
        ds.theta_i_values_deg(),
        (1..=15).map(|k| 5.0 * f64::from(k)).collect::<Vec<_>>()
    );
    // θi = 30°: −88..88 coarse (89 angles) minus the 11 evens of 20..40,
    // plus the 21 fine angles 20..40: 99.
    let c = ds
        .curve(sample("4#"), Polarization::S, 1550.0, 30.0)
        .unwrap();
    let tr = c.theta_r_deg();
    assert_eq!(tr.len(), 99);
    assert!(tr.contains(&31.0) && !tr.contains(&51.0) && tr.contains(&52.0));
    // 1523 θr per (λ, pol) on the paper's grid, less the 2 × 15 grazing ±90°.
    assert_eq!(ds.len(), 4 * 2 * 241 * (1523 - 30));
    assert!(ds.brdf().iter().all(|f| f.is_finite()));
}

#[test]
fn generation_is_deterministic_for_a_seed() {
    let small = |seed| {
        let mut config = DemoConfig {
            seed,
            ..DemoConfig::default()
        };
        config.plan.wavelengths_nm = specula_protocol::Steps::List(vec![1550.0]);
        generate(&config).unwrap()
    };
    assert_eq!(small(7), small(7));
    assert_ne!(small(7).brdf(), small(8).brdf());
}

/// Finding 1: BRDF rises then falls with θr; the peak is at θr = θi.
///
/// Exactly so for 2#–4#. The roughest sample, 1#, has no coherent spike at the
/// short wavelengths and shows the Torrance–Sparrow off-specular peak at large
/// θi (the 1/cos θr of the BRDF outgrows the facet density's fall), so its peak
/// is within 1° of θr = θi up to θi = 30° and within 3° beyond (see
/// docs/demo-data.md).
#[test]
fn finding_1_the_peak_is_specular() {
    for id in IDS {
        for pol in POLS {
            for lambda in LAMBDAS {
                for theta_i in [10.0, 20.0, 30.0, 45.0, 60.0, 75.0] {
                    let c = curve(id, pol, lambda, theta_i);
                    let peak = c
                        .iter()
                        .copied()
                        .fold((0.0, f64::MIN), |a, p| if p.1 > a.1 { p } else { a });
                    let allowed = match (id, theta_i > 30.0) {
                        ("1#", false) => 1.0,
                        ("1#", true) => 3.0,
                        _ => 0.0,
                    };
                    assert!(
                        (peak.0 - theta_i).abs() <= allowed,
                        "{id} {pol:?} {lambda} nm θi {theta_i}: peak at {}",
                        peak.0
                    );
                    // Rises before, falls after.
                    assert!(at(&c, theta_i - 8.0) < at(&c, theta_i - 1.0));
                    assert!(at(&c, theta_i + 8.0) < at(&c, theta_i + 1.0));
                }
            }
        }
    }
}

/// Finding 2: the peak rises as roughness falls (4# highest).
#[test]
fn finding_2_smoother_samples_peak_higher() {
    for pol in POLS {
        for lambda in LAMBDAS {
            for theta_i in [10.0, 30.0, 50.0, 70.0] {
                let peaks: Vec<f64> = IDS
                    .iter()
                    .map(|id| at(&curve(id, pol, lambda, theta_i), theta_i))
                    .collect();
                assert!(
                    peaks.windows(2).all(|w| w[0] < w[1]),
                    "{pol:?} {lambda} θi {theta_i}: {peaks:?}"
                );
            }
        }
    }
}

/// Finding 3: away from the peak, BRDF rises with roughness.
#[test]
fn finding_3_rougher_samples_scatter_more_off_specular() {
    for pol in POLS {
        for lambda in LAMBDAS {
            for (theta_i, theta_r) in [
                (30.0, 70.0),
                (30.0, 2.0),
                (45.0, 10.0),
                (45.0, 80.0),
                (10.0, 50.0),
            ] {
                let v: Vec<f64> = IDS
                    .iter()
                    .map(|id| at(&curve(id, pol, lambda, theta_i), theta_r))
                    .collect();
                assert!(
                    v.windows(2).all(|w| w[0] > w[1]),
                    "{pol:?} {lambda} θi {theta_i} θr {theta_r}: {v:?}"
                );
            }
        }
    }
}

/// Finding 4: for a fixed θi, as λ grows the BRDF near specular grows; away
/// from specular it barely changes. Measured in decades, as the paper's log
/// plots show it: the specular value rises steadily with λ (rank correlation),
/// while 50° and 28° off specular the change over 1200–2400 nm stays under
/// 0.3 decade and under half the specular rise.
#[test]
fn finding_4_near_specular_grows_with_wavelength_far_from_it_barely_changes() {
    let ds = demo();
    let lambdas = ds.wavelengths_nm();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let decades = |v: &[f64]| (mean(&v[v.len() - 20..]) / mean(&v[..20])).log10();
    for id in IDS {
        for pol in POLS {
            let theta_i = 30.0;
            let series = |theta_r: f64| -> Vec<f64> {
                lambdas
                    .iter()
                    .map(|&l| at(&curve(id, pol, l, theta_i), theta_r))
                    .collect()
            };
            let peak = series(theta_i);
            assert!(spearman(&lambdas, &peak) > 0.9, "{id} {pol:?} peak vs λ");
            let rise = decades(&peak);
            assert!(
                rise > 0.02,
                "{id} {pol:?}: the specular value rises {rise} decades"
            );
            for far_deg in [80.0, 2.0] {
                let change = decades(&series(far_deg)).abs();
                assert!(
                    change < 0.3 && change < rise / 2.0,
                    "{id} {pol:?} θr {far_deg}: changes {change} decades, the peak {rise}"
                );
            }
        }
    }
}

/// Finding 5: the peak rises with θi.
#[test]
fn finding_5_the_peak_rises_with_incidence() {
    let theta_is: Vec<f64> = (1..=15).map(|k| 5.0 * f64::from(k)).collect();
    for id in IDS {
        for pol in POLS {
            for lambda in LAMBDAS {
                let peaks: Vec<f64> = theta_is
                    .iter()
                    .map(|&t| at(&curve(id, pol, lambda, t), t))
                    .collect();
                assert!(
                    peaks.windows(2).all(|w| w[0] < w[1]),
                    "{id} {pol:?} {lambda}: {peaks:?}"
                );
            }
        }
    }
}

/// Finding 6: BRDF^s is clearly larger than BRDF^p at the same roughness.
#[test]
fn finding_6_s_exceeds_p() {
    for id in IDS {
        for lambda in LAMBDAS {
            for theta_i in [15.0, 30.0, 45.0, 60.0, 75.0] {
                let s = curve(id, Polarization::S, lambda, theta_i);
                let p = curve(id, Polarization::P, lambda, theta_i);
                // At the peak from θi = 30° on (the paper's Fig. 1 geometry), by
                // more than 1% from 45° on: R_s − R_p of aluminium grows with the
                // angle of incidence; at 15° it is ~0.05%, below the noise.
                if theta_i >= 30.0 {
                    let margin = if theta_i >= 45.0 { 1.01 } else { 1.0 };
                    assert!(
                        at(&s, theta_i) > margin * at(&p, theta_i),
                        "{id} {lambda} θi {theta_i}"
                    );
                }
                // Over the lobe (within 10° of specular) s wins at every angle
                // where the facets are tilted enough for R_s − R_p to stand
                // clear of the noise (θ0 ≥ 30°; at θ0 → 0, R_s = R_p). Far off
                // the lobe the unpolarized diffuse floor makes s ≈ p.
                for (a, b) in s.iter().zip(&p) {
                    if (a.0 - theta_i).abs() <= 10.0 && (a.0 + theta_i) / 2.0 >= 30.0 {
                        assert!(a.1 > b.1, "{id} {lambda} θi {theta_i} θr {}", a.0);
                    }
                }
            }
        }
    }
}

/// Spearman's rank correlation (no ties in these data).
fn spearman(x: &[f64], y: &[f64]) -> f64 {
    let ranks = |v: &[f64]| {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
        let mut r = vec![0.0; v.len()];
        for (rank, i) in idx.into_iter().enumerate() {
            r[i] = rank as f64;
        }
        r
    };
    let (rx, ry) = (ranks(x), ranks(y));
    let n = x.len() as f64;
    let d2: f64 = rx.iter().zip(&ry).map(|(a, b)| (a - b).powi(2)).sum();
    1.0 - 6.0 * d2 / (n * (n * n - 1.0))
}
