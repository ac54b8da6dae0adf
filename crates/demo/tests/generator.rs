//! The generator's physics against independent references.

use specula_data::Polarization;
use specula_demo::{DemoConfig, InstrumentModel, SAMPLES, generate, student_t_d, true_brdf};
use std::f64::consts::PI;

/// ∫ D cos α dω over the hemisphere, by the substitution t = tan α
/// (dω = 2π sin α dα, so D cos α dω = 2π P(t) t dt with P = D cos⁴α), on a
/// graded grid that resolves both the core (t ~ m) and the t^−(2ν+2) tail.
fn normalization(m: f64, nu: f64) -> f64 {
    // u = ln t from ln(1e-8) to ln(1e8): 2π ∫ P(t) t² du.
    let (a, b, n) = (
        -8.0 * std::f64::consts::LN_10,
        8.0 * std::f64::consts::LN_10,
        200_000,
    );
    let h = (b - a) / n as f64;
    (0..=n)
        .map(|i| {
            let t = (a + h * i as f64).exp();
            let cos_alpha = 1.0 / (1.0 + t * t).sqrt();
            let p = student_t_d(t * t, cos_alpha, m, nu) * cos_alpha.powi(4);
            let w = if i == 0 || i == n { 0.5 } else { 1.0 };
            w * 2.0 * PI * p * t * t * h
        })
        .sum()
}

#[test]
fn student_t_density_is_normalized() {
    for (m, nu) in [
        (0.02, 1.6),
        (0.07, 15.0),
        (0.3, 1.6),
        (0.16, 2.5),
        (1.0, 5.0),
    ] {
        let total = normalization(m, nu);
        assert!((total - 1.0).abs() < 1e-4, "m {m} ν {nu}: {total}");
    }
}

#[test]
fn student_t_reaches_its_limits_ggx_and_beckmann() {
    let m = 0.2_f64;
    for alpha_deg in [0.0_f64, 5.0, 15.0, 30.0] {
        let a = alpha_deg.to_radians();
        let (t2, c) = (a.tan().powi(2), a.cos());
        // ν = 1: GGX, m² / (π cos⁴α (m² + tan²α)²) (Walter et al. 2007 Eq. 33).
        let ggx = m * m / (PI * c.powi(4) * (m * m + t2).powi(2));
        assert!((student_t_d(t2, c, m, 1.0) / ggx - 1.0).abs() < 1e-12);
        // ν → ∞: Beckmann, exp(−tan²α/m²) / (π m² cos⁴α).
        let beckmann = (-t2 / (m * m)).exp() / (PI * m * m * c.powi(4));
        assert!((student_t_d(t2, c, m, 1e7) / beckmann - 1.0).abs() < 1e-5);
    }
}

#[test]
fn without_noise_the_stored_brdf_is_the_generators_exact_value() {
    let mut config = DemoConfig {
        noise: false,
        ..DemoConfig::default()
    };
    config.plan.wavelengths_nm = specula_protocol::Steps::List(vec![1300.0, 2200.0]);
    config.instrument.drift = 0.0;
    let ds = generate(&config).unwrap();
    let inst = InstrumentModel::default();
    for p in ds.points().step_by(97) {
        let s = &SAMPLES[p.sample as usize];
        let exact = true_brdf(
            s,
            &inst,
            p.theta_i_deg,
            p.theta_r_deg,
            p.lambda_nm,
            p.polarization,
        )
        .unwrap();
        assert!((p.brdf / exact - 1.0).abs() < 1e-9, "{p:?} vs {exact}");
    }
}

#[test]
fn the_exact_value_at_one_point_matches_a_hand_computation() {
    // 4#, θi = θr = 30°: specular, so α = 0 and θ0 = 30°. There the Student-t
    // density is 1/(π m²), V-cavity G = 1 and the spike is 1/N(w); with the
    // same Rakić index, the sum of the three terms written out by hand.
    let s = SAMPLES[3];
    let inst = InstrumentModel::default();
    let lambda = 1550.0;
    let n = specula_brdf::optical_constants::aluminium_rakic_table(lambda).unwrap();
    let c30 = 30f64.to_radians().cos();
    let r = specula_brdf::fresnel::fresnel_reflectance(c30, n);
    let sigma = (PI / 2.0).sqrt() * s.ra_um * 1000.0;
    let dw = (-(4.0 * PI * sigma * c30 / lambda).powi(2)).exp();
    let w = inst.angular_resolution_deg.to_radians();
    let spike0 = 1.0 / specula_brdf::coherent::spike_normalization(w);
    let lobe = 1.0 / (PI * s.slope_m.powi(2)) / (4.0 * c30 * c30);
    let expected = s.rho_d / PI + (1.0 - dw) * r.s * lobe + dw * r.s * spike0 / c30;
    let got = true_brdf(&s, &inst, 30.0, 30.0, lambda, Polarization::S).unwrap();
    assert!((got / expected - 1.0).abs() < 1e-12, "{got} vs {expected}");
}

#[test]
fn noise_is_what_sigma_says() {
    // Over many far-from-specular points, (measured − exact)/σ has unit
    // variance (drift off so that only reading noise remains).
    let mut config = DemoConfig::default();
    config.plan.wavelengths_nm = specula_protocol::Steps::List(vec![1550.0]);
    config.instrument.drift = 0.0;
    config.instrument.angle_jitter_deg = 0.0;
    let ds = generate(&config).unwrap();
    let inst = config.instrument;
    let z: Vec<f64> = ds
        .points()
        .filter(|p| (p.theta_r_deg - p.theta_i_deg).abs() > 20.0)
        .map(|p| {
            let s = &SAMPLES[p.sample as usize];
            let exact = true_brdf(
                s,
                &inst,
                p.theta_i_deg,
                p.theta_r_deg,
                p.lambda_nm,
                p.polarization,
            )
            .unwrap();
            (p.brdf - exact) / p.sigma.unwrap()
        })
        .collect();
    let n = z.len() as f64;
    let mean = z.iter().sum::<f64>() / n;
    let var = z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    assert!(z.len() > 5000);
    // The reference and dark readings add a small common error per curve.
    assert!(mean.abs() < 0.1, "mean {mean}");
    assert!((var - 1.0).abs() < 0.15, "variance {var}");
}
