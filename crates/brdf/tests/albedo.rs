//! The directional albedo ρ(θi) = ∫ f cos θr dΩr against independent references: a
//! Lambertian (ρ = ρd exactly), the standard microfacet normalization with F = 1 and G = 1
//! (the facet distribution's normalization ∫ D cos θh dωh = 1 gives ρ = 1 for a narrow lobe
//! at any incidence, and the closed form 1 − exp(−1/m²) for Beckmann at normal incidence),
//! the paper's Eq. (2) at normal incidence in closed form, and a coherent spike whose share
//! the lobe gives up.

use specula_brdf::{
    Albedo, CoherentSpecular, Distribution, Index, Lobe, Model, ModelParams, Normalization,
    Polarization, Shadowing,
};

const POLS: [Polarization; 3] = [Polarization::S, Polarization::P, Polarization::Unpolarized];

/// A perfect conductor to 4/k²: R = ((n−1)² + k²) / ((n+1)² + k²) at normal incidence.
const MIRROR: Index = Index::Complex { n: 1.0, k: 1e6 };

fn lobe_model(
    distribution: Distribution,
    rho_s: f64,
    m: f64,
    normalization: Normalization,
) -> Model {
    Model::new(ModelParams {
        rho_d: 0.0,
        lobe: Lobe {
            rho_s,
            distribution,
            m,
        },
        lobe2: None,
        lobe3: None,
        index: MIRROR,
        shadowing: Shadowing::Unity,
        normalization,
        coherent: None,
    })
    .unwrap()
}

/// The quadrature's error estimate bounds its error against the reference `want` (known to
/// `slack`), and is small: at most 1e-6 of the albedo.
fn check(a: Albedo, want: f64, slack: f64, what: &str) {
    assert!(
        (a.value - want).abs() <= a.error_estimate + slack,
        "{what}: ρ = {} ± {:.1e}, want {want} (off by {:.1e})",
        a.value,
        a.error_estimate,
        (a.value - want).abs()
    );
    assert!(
        a.error_estimate <= 1e-6 * want.max(1e-3),
        "{what}: error estimate {:.1e} of ρ = {}",
        a.error_estimate,
        a.value
    );
}

#[test]
fn a_lambertian_reflects_rho_d_at_every_incidence() {
    let mut p = ModelParams::paper(Distribution::Beckmann, 0.37, 0.0, 0.2, 1.5);
    p.normalization = Normalization::Microfacet;
    let model = Model::new(p).unwrap();
    for theta_i in [0.0, 10.0, 30.0, 60.0, 80.0, 89.0] {
        for pol in POLS {
            let a = model.directional_albedo(theta_i, 1550.0, pol).unwrap();
            check(a, 0.37, 0.0, &format!("θi {theta_i}°, {pol:?}"));
        }
    }
}

#[test]
fn a_narrow_microfacet_lobe_with_f_and_g_one_reflects_everything() {
    // ρ(θi) = (1/cos θi) ∫ D(h) (ωi·h) dωh over the h whose ωr is above the horizon; for an
    // isotropic D normalized as ∫ D cos θh dωh = 1 the unrestricted integral is cos θi, so
    // ρ = 1 up to the mass of D beyond θh = (90° − θi)/2: exp(−tan²θh/m²) for Beckmann.
    for (m, theta_i) in [
        (0.02, 0.0),
        (0.05, 30.0),
        (0.05, 60.0),
        (0.1, 0.0),
        (0.1, 40.0),
    ] {
        let model = lobe_model(Distribution::Beckmann, 1.0, m, Normalization::Microfacet);
        let tail = (-(((90.0f64 - theta_i) / 2.0).to_radians().tan() / m).powi(2)).exp();
        assert!(tail < 1e-9, "the reference holds: tail {tail}");
        for pol in POLS {
            let a = model.directional_albedo(theta_i, 1550.0, pol).unwrap();
            // F = 1 − O(1/k²) for the k = 1e6 mirror.
            check(
                a,
                1.0,
                tail + 1e-10,
                &format!("m {m}, θi {theta_i}°, {pol:?}"),
            );
        }
    }
    // GGX has heavy tails: at normal incidence ∫_{θh<45°} D cos θh dωh = 1/(1 + m²) exactly
    // (D = m² / (π cos⁴θh (m² + tan²θh)²), t = tan²θh: ∫_0^1 m² dt / (m² + t)²).
    for m in [0.05, 0.2, 0.5] {
        let model = lobe_model(Distribution::Ggx, 1.0, m, Normalization::Microfacet);
        let a = model
            .directional_albedo(0.0, 1550.0, Polarization::Unpolarized)
            .unwrap();
        check(a, 1.0 / (1.0 + m * m), 1e-11, &format!("GGX m {m}"));
    }
}

#[test]
fn a_wide_beckmann_lobe_at_normal_incidence_loses_what_falls_below_the_horizon() {
    // θi = 0: ωr is above the horizon for θh < 45°, and ∫_0^{45°} D cos θh dωh for Beckmann
    // is 1 − exp(−tan²45°/m²) = 1 − exp(−1/m²) (t = tan²θh: ∫ exp(−t/m²) dt/m²).
    for m in [0.3, 0.5, 0.8, 1.2] {
        let model = lobe_model(Distribution::Beckmann, 0.9, m, Normalization::Microfacet);
        let a = model
            .directional_albedo(0.0, 1550.0, Polarization::Unpolarized)
            .unwrap();
        let want = 0.9 * (1.0 - (-1.0 / (m * m)).exp());
        check(a, want, 1e-11, &format!("m {m}"));
    }
}

#[test]
fn the_paper_s_eq_2_at_normal_incidence_matches_its_closed_form() {
    // f = (ρs/π) F D G / (cos θi cos θr sin(θi + θr)); at θi = 0, θr = 2θh and
    // dωr = 4 cos θh dωh, so with F = G = 1: ρ = 4 ρs ∫_0^{π/4} D(θh) dθh, and for Beckmann
    // (t = tan θh) ∫_0^1 e^{−t²/m²}(1 + t²) dt / (π m²) =
    // [(m√π/2) erf(1/m)(1 + m²/2) − (m²/2) e^{−1/m²}] / (π m²).
    // Not energy conserving: ρ ≈ 2ρs/(√π m) for a narrow lobe.
    for m in [0.05, 0.15, 0.4, 1.0] {
        let rho_s = 0.5;
        let model = lobe_model(Distribution::Beckmann, rho_s, m, Normalization::Paper);
        let sqrt_pi = std::f64::consts::PI.sqrt();
        let want = 4.0
            * rho_s
            * ((m * sqrt_pi / 2.0) * libm::erf(1.0 / m) * (1.0 + m * m / 2.0)
                - (m * m / 2.0) * (-1.0 / (m * m)).exp())
            / (std::f64::consts::PI * m * m);
        let a = model
            .directional_albedo(0.0, 1550.0, Polarization::S)
            .unwrap();
        check(a, want, 1e-11 * want, &format!("m {m}"));
        if m <= 0.15 {
            assert!(a.value > 1.0, "m {m}: ρ = {}", a.value);
        }
    }
    // Oblique incidence: the retro-reflection singularity of Eq. (2) (sin(θi + θr) = 0) is
    // integrable, and the quadrature converges: finite, with a small error estimate.
    let mut p = ModelParams::paper(Distribution::Beckmann, 0.05, 0.5, 0.2, 1.6);
    p.shadowing = Shadowing::VCavity;
    let model = Model::new(p).unwrap();
    for theta_i in [20.0, 45.0, 70.0] {
        let a = model
            .directional_albedo(theta_i, 1550.0, Polarization::P)
            .unwrap();
        assert!(a.value.is_finite() && a.value > 0.05, "{a:?}");
        assert!(a.error_estimate < 1e-6 * a.value, "θi {theta_i}°: {a:?}");
    }
}

#[test]
fn a_coherent_spike_takes_the_share_the_lobe_gives_up() {
    // A narrow lobe with F = G = 1 under the standard normalization and a coherent term:
    // the spike reflects DW·ρs·F (its normalization), the lobe (1 − e^{−g}) of its own, and
    // near the mirror direction, where the narrow lobe lives, 1 − e^{−g} ≈ 1 − DW: ρ ≈ 1.
    let lambda_nm = 1550.0;
    // DW = exp(−(4πσ/λ)²) = 1/2 at normal incidence.
    let sigma = lambda_nm * std::f64::consts::LN_2.sqrt() / (4.0 * std::f64::consts::PI);
    let mut p = *lobe_model(Distribution::Beckmann, 1.0, 0.01, Normalization::Microfacet).params();
    p.coherent = Some(CoherentSpecular {
        rms_height_nm: sigma,
        resolution_deg: 0.05,
    });
    let model = Model::new(p).unwrap();
    let a = model
        .directional_albedo(0.0, lambda_nm, Polarization::Unpolarized)
        .unwrap();
    assert!((a.value - 1.0).abs() < 1e-3, "{a:?}");
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let model = lobe_model(Distribution::Beckmann, 1.0, 0.2, Normalization::Microfacet);
    assert!(
        model
            .directional_albedo(90.0, 1550.0, Polarization::S)
            .is_err()
    );
    assert!(
        model
            .directional_albedo(f64::NAN, 1550.0, Polarization::S)
            .is_err()
    );
    assert!(
        model
            .directional_albedo(30.0, -1.0, Polarization::S)
            .is_err()
    );
    // θi < 0 is the same incidence seen from the other side.
    let a = model
        .directional_albedo(-30.0, 1550.0, Polarization::S)
        .unwrap();
    let b = model
        .directional_albedo(30.0, 1550.0, Polarization::S)
        .unwrap();
    assert!((a.value - b.value).abs() < 1e-12);
}
