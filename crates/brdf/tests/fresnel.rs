//! Exact Fresnel reflectance against textbook limits and hand-computed values.

use num_complex::Complex64;
use specula_brdf::fresnel::{fresnel_amplitudes, fresnel_reflectance, fresnel_reflectance_real};

fn cos_deg(d: f64) -> f64 {
    d.to_radians().cos()
}

#[test]
fn normal_incidence() {
    // R = ((n−1)² + k²)/((n+1)² + k²) for both s and p.
    for (n, k) in [(1.5, 0.0), (1.2695, 11.577), (2.9888, 23.732), (0.2, 3.0)] {
        let r = fresnel_reflectance(1.0, Complex64::new(n, k));
        let expected = ((n - 1.0) * (n - 1.0) + k * k) / ((n + 1.0) * (n + 1.0) + k * k);
        assert!(
            (r.s - expected).abs() < 1e-14 && (r.p - expected).abs() < 1e-14,
            "{r:?} vs {expected}"
        );
    }
    // The paper: R ≈ 0.963 at 1.2 µm and 0.979 at 2.4 µm for Al (hand: 0.96351, 0.97936).
    let r = fresnel_reflectance(1.0, Complex64::new(1.2695, 11.577));
    assert!((r.s - 0.9635).abs() < 1e-4); // 0.96351
    let r = fresnel_reflectance(1.0, Complex64::new(2.9888, 23.732));
    assert!((r.s - 0.9794).abs() < 1e-4); // 0.97936
}

#[test]
fn brewster_angle_zeroes_rp() {
    for n in [1.33, 1.5, 2.4, 4.0] {
        let theta_b = f64::atan(n);
        let r = fresnel_reflectance_real(theta_b.cos(), n);
        assert!(r.p < 1e-28, "n = {n}: Rp = {}", r.p);
        assert!(r.s > 0.01);
    }
}

#[test]
fn grazing_incidence_reflects_everything() {
    for n in [Complex64::new(1.5, 0.0), Complex64::new(1.5399, 15.368)] {
        let r = fresnel_reflectance(0.0, n);
        assert!((r.s - 1.0).abs() < 1e-15 && (r.p - 1.0).abs() < 1e-15);
        let r = fresnel_reflectance(cos_deg(89.999), n);
        assert!(r.s > 0.999 && r.p > 0.99, "{r:?}");
    }
}

#[test]
fn aluminium_at_60_degrees() {
    // n = 1.5399, k = 15.368 (Rakić Al at 1.5536 µm), θ = 60°: Rs = 0.98724, Rp = 0.95024.
    let r = fresnel_reflectance(cos_deg(60.0), Complex64::new(1.5399, 15.368));
    assert!((r.s - 0.98724).abs() < 1e-5, "Rs = {}", r.s);
    assert!((r.p - 0.95024).abs() < 1e-5, "Rp = {}", r.p);
}

#[test]
fn glass_at_45_degrees_by_hand() {
    // n = 1.5, θ = 45°: cos θt = √(1 − 0.5/2.25) = √(7/9) = 0.8819171;
    // r_s = (0.7071068 − 1.3228757)/(0.7071068 + 1.3228757) = −0.3033370 → Rs = 0.0920134;
    // r_p = (1.5·0.7071068 − 0.8819171)/(1.0606602 + 0.8819171) = 0.0920134 → Rp = 0.0084665
    // (at 45°, Rp = Rs² exactly).
    let r = fresnel_reflectance_real(cos_deg(45.0), 1.5);
    let ct = (7.0f64 / 9.0).sqrt();
    let c = std::f64::consts::FRAC_1_SQRT_2;
    let rs = (c - 1.5 * ct) / (c + 1.5 * ct);
    assert!((r.s - rs * rs).abs() < 1e-15);
    assert!((r.s - 0.092_013_4).abs() < 1e-7, "Rs = {}", r.s);
    assert!((r.p - 0.008_466_5).abs() < 1e-7, "Rp = {}", r.p);
    assert!((r.p - r.s * r.s).abs() < 1e-15);
}

#[test]
fn amplitude_signs_follow_the_p_equals_k_cross_s_convention() {
    // At normal incidence r_p = −r_s; a near-perfect conductor has r_s → −1, r_p → +1.
    let a = fresnel_amplitudes(1.0, Complex64::new(1.5, 0.0));
    assert!((a.r_s + 0.2).norm() < 1e-15 && (a.r_p - 0.2).norm() < 1e-15);
    let a = fresnel_amplitudes(cos_deg(30.0), Complex64::new(1e-3, 1e5));
    assert!((a.r_s + 1.0).norm() < 1e-4 && (a.r_p - 1.0).norm() < 1e-4);
}

#[test]
fn total_internal_reflection_for_n_below_one() {
    // n = 0.5: critical angle 30°; beyond it |r| = 1.
    let r = fresnel_reflectance_real(cos_deg(45.0), 0.5);
    assert!((r.s - 1.0).abs() < 1e-14 && (r.p - 1.0).abs() < 1e-14);
}
