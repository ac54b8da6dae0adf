//! Facet distributions: normalization by quadrature, hand values, and the paper's exponential
//! form (closed-form c(m) against quadrature; divergence of the slope-form reading).

mod common;
use common::{rel, simpson_pieces};
use specula_brdf::Distribution;
use specula_brdf::distribution::{paper_exponential, paper_exponential_c};
use std::f64::consts::{FRAC_PI_2, PI};

/// Breakpoints in α at atan(k·m) so adaptive Simpson resolves narrow peaks and long tails.
fn alpha_breaks(m: f64) -> Vec<f64> {
    let mut b = vec![0.0];
    for k in [
        0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0,
    ] {
        let a = f64::atan(k * m);
        if a < FRAC_PI_2 - 1e-3 && a > *b.last().unwrap() {
            b.push(a);
        }
    }
    b.push(FRAC_PI_2);
    b
}

/// ∫ D cos α dω = 2π ∫_0^{π/2} D(α) cos α sin α dα.
fn projected_area(d: Distribution, m: f64) -> f64 {
    let f = |a: f64| d.d(a, m) * a.cos() * a.sin() * 2.0 * PI;
    simpson_pieces(&f, &alpha_breaks(m), 1e-11)
}

#[test]
fn every_distribution_is_normalized() {
    for d in Distribution::ALL {
        for m in [0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0] {
            let i = projected_area(d, m);
            assert!(
                (i - 1.0).abs() <= 1e-4,
                "{} m = {m}: ∫ D cos α dω = {i}",
                d.name()
            );
            // The quadrature is far better than the requirement; so is the normalization.
            assert!((i - 1.0).abs() <= 1e-8, "{} m = {m}: {i}", d.name());
        }
    }
}

#[test]
fn beckmann_at_normal_equals_one_over_pi_m2() {
    // D(0) = 1/(π m²) = 1/(π · 0.01) = 31.830988618379067.
    let d = Distribution::Beckmann.d(0.0, 0.1);
    assert!((d - 31.830_988_618_379_067).abs() < 1e-12);
}

#[test]
fn beckmann_hand_value_off_normal() {
    // α = 5°, m = 0.3: tan²α = 0.0076542678, exp(−tan²α/m²) = exp(−0.0850474) = 0.9184693,
    // cos⁴α = 0.9848578, π m² = 0.2827433 → D = 3.2983375.
    let d = Distribution::Beckmann.d(f64::to_radians(5.0), 0.3);
    assert!((d - 3.298_337_5).abs() < 1e-6, "{d}");
}

#[test]
fn ggx_and_scatmech_hand_values() {
    // GGX at α = 0: 1/(π m²). At tan α = m: m²/(π cos⁴α (2m²)²) = 1/(4π m² cos⁴α).
    let m: f64 = 0.4;
    assert!(rel(Distribution::Ggx.d(0.0, m), 1.0 / (PI * m * m)) < 1e-14);
    let a = m.atan();
    let expected = 1.0 / (4.0 * PI * m * m * a.cos().powi(4));
    assert!(rel(Distribution::Ggx.d(a, m), expected) < 1e-14);
    // SCATMECH exponential at α = 0: 3/(π m²); at tan α = m/√6: (3/(π m²)) e^{−1} / cos⁴α.
    assert!(
        rel(
            Distribution::ScatmechExponential.d(0.0, m),
            3.0 / (PI * m * m)
        ) < 1e-14
    );
    let a = (m / 6f64.sqrt()).atan();
    let expected = 3.0 / (PI * m * m) * (-1.0f64).exp() / a.cos().powi(4);
    assert!(rel(Distribution::ScatmechExponential.d(a, m), expected) < 1e-13);
}

#[test]
fn paper_exponential_constant_closed_form() {
    // Hand values of c(m) = 1/I(m), I(m) = 1/(m²−4) − 4 ln(m²/4)/(m²−4)²:
    // m = 1:   I = −1/3 + 4 ln 4 / 9 = 0.2827967 → c = 3.5360992.
    // m = 2:   I = ∫_0^1 u/4 du = 1/8 → c = 8.
    // m = 0.1: I = 1/(−3.99) − 4 ln(0.0025)/3.99² = −0.2506266 + 1.5053840 = 1.2547574 → c = 0.7969670.
    let i1 = -1.0 / 3.0 + 4.0 * 4f64.ln() / 9.0;
    assert!(rel(paper_exponential_c(1.0), 1.0 / i1) < 1e-13);
    assert!((paper_exponential_c(1.0) - 3.536_099_2).abs() < 1e-7);
    assert!((paper_exponential_c(2.0) - 8.0).abs() < 1e-13);
    assert!((paper_exponential_c(0.1) - 0.796_967_0).abs() < 1e-7);
    // Against quadrature of the printed form with c = 1 (∫ = I(m)).
    for m in [0.02, 0.1, 0.5, 1.0, 1.9, 2.0, 2.1, 3.0] {
        let f = |a: f64| paper_exponential(a.tan().powi(2), m, 1.0) * a.cos() * a.sin() * 2.0 * PI;
        let i = simpson_pieces(&f, &alpha_breaks(m), 1e-12);
        assert!(rel(i, 1.0 / paper_exponential_c(m)) < 1e-8, "m = {m}: {i}");
    }
}

#[test]
fn paper_exponential_as_slope_density_diverges() {
    // Reading 1/(π(4t² + m²)) as a slope density P(t): ∫_0^T P(t) 2πt dt = ¼ ln((4T² + m²)/m²)
    // grows without bound, which is why the printed form is used directly as D(α).
    let m: f64 = 0.3;
    let partial = |t_max: f64| {
        let f = |t: f64| 2.0 * t / (4.0 * t * t + m * m);
        simpson_pieces(&f, &[0.0, m, 10.0 * m, t_max], 1e-10)
    };
    let a = partial(1e2);
    let b = partial(1e4);
    // Each factor 100 in T adds ¼ ln(10⁴) = 2.3026.
    assert!(((b - a) - 0.25 * 1e4f64.ln()).abs() < 1e-5, "{a} {b}");
}
