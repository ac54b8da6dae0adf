//! The coherent-specular term: Debye–Waller factor by hand, the spike's integral, energy
//! bookkeeping, and the wavelength trend the paper reports.

mod common;
use common::{albedo, beta_breaks, rel};
use specula_brdf::coherent::{debye_waller, rms_height_from_ra, spike_kernel, spike_normalization};
use specula_brdf::{
    CoherentSpecular, Distribution, Geometry, Index, Lobe, Model, ModelParams, Normalization,
    Polarization, Shadowing,
};

const TWO_ARCMIN_DEG: f64 = 1.0 / 30.0;

fn model(rho_d: f64, m: f64, coherent: Option<CoherentSpecular>) -> Model {
    Model::new(ModelParams {
        rho_d,
        lobe: Lobe {
            rho_s: 0.9,
            distribution: Distribution::Beckmann,
            m,
        },
        lobe2: None,
        lobe3: None,
        index: Index::AluminiumRakic,
        shadowing: Shadowing::SmithBeckmann,
        normalization: Normalization::Microfacet,
        coherent,
    })
    .unwrap()
}

#[test]
fn debye_waller_for_sample_4() {
    // Sample 4#: Ra = 89 nm → σ = √(π/2)·89 = 111.5450 nm. θi = 30°, λ = 1550 nm:
    // 4πσ cos θi/λ = 4π·111.5450·0.8660254/1550 = 0.7831749 → DW = exp(−0.6133629) = 0.5415267.
    let sigma = rms_height_from_ra(89.0);
    assert!((sigma - 111.545_0).abs() < 1e-4);
    let dw = debye_waller(sigma, f64::to_radians(30.0).cos(), 1550.0);
    assert!((dw - 0.541_526_7).abs() < 1e-7, "{dw}");
    // Sample 1# (Ra = 465 nm) is fully incoherent at 1.2 µm.
    // 4π·582.8/1200 = 6.103 → DW = exp(−37.25) = 6.6e-17.
    assert!(debye_waller(rms_height_from_ra(465.0), 1.0, 1200.0) < 1e-16);
}

#[test]
fn spike_kernel_is_normalized_on_the_sphere() {
    // ∫ g dω = 2π ∫_0^π g(β) sin β dβ = 1, by quadrature, for the instrument's 2′ and for 5°.
    for w_deg in [TWO_ARCMIN_DEG, 1.0, 5.0] {
        let w = f64::to_radians(w_deg);
        let f = |b: f64| spike_kernel(b, w) * b.sin() * 2.0 * std::f64::consts::PI;
        let breaks: Vec<f64> = [0.0, 1.0, 2.0, 4.0, 8.0, 16.0]
            .iter()
            .map(|k| k * w)
            .collect();
        let i = common::simpson_pieces(&f, &breaks, 1e-12);
        assert!((i - 1.0).abs() < 1e-9, "w = {w_deg}°: {i}");
    }
    // Small-width limit N(w) → 2π w².
    let w = 1e-4;
    assert!(rel(spike_normalization(w), 2.0 * std::f64::consts::PI * w * w) < 1e-8);
}

#[test]
fn spike_integrates_to_f_times_dw() {
    let sigma = 120.0;
    for (ti, w_deg) in [(30.0, TWO_ARCMIN_DEG), (60.0, 0.5), (10.0, 2.0)] {
        let c = CoherentSpecular {
            rms_height_nm: sigma,
            resolution_deg: w_deg,
        };
        let m = model(0.0, 0.2, Some(c));
        for pol in [Polarization::S, Polarization::P, Polarization::Unpolarized] {
            let f = |g: &Geometry| m.eval_parts(g, 2000.0, pol).map(|p| p.coherent);
            let w = w_deg.to_radians();
            let breaks = [0.0, w, 2.0 * w, 4.0 * w, 8.0 * w, 16.0 * w];
            let integral = albedo(&f, ti, &breaks, 1e-10);
            let r = Index::AluminiumRakic.reflectance(ti, 2000.0).unwrap();
            let f_pol = match pol {
                Polarization::S => r.s,
                Polarization::P => r.p,
                Polarization::Unpolarized => r.unpolarized(),
            };
            let expected = 0.9 * f_pol * debye_waller(sigma, f64::to_radians(ti).cos(), 2000.0);
            assert!(
                rel(integral, expected) < 1e-3,
                "θi={ti} {pol:?}: {integral} vs {expected}"
            );
        }
    }
}

#[test]
fn energy_is_kept() {
    // With the coherent term the spike gains DW·ρs·F(θi) and the lobe keeps 1 − e^{−g} of
    // itself, g = (2πσ(cos θi + cos θr)/λ)² (equal to 1 − DW in the mirror direction):
    // A_with = ρd + ∫ (1 − e^{−g}) f_lobe cos θr dω + DW·ρs·F(θi). The factor is computed here
    // by hand from θr; A_with − A_without is small wherever the lobe albedo is close to ρs F
    // and its weight lies near the mirror direction (moderate θi, small m).
    let (ti, m_rough, sigma, w_deg, lambda) = (30.0, 0.1, 150.0, 0.2, 2000.0);
    let c = CoherentSpecular {
        rms_height_nm: sigma,
        resolution_deg: w_deg,
    };
    let with = model(0.05, m_rough, Some(c));
    let without = model(0.05, m_rough, None);
    let breaks = beta_breaks(m_rough, w_deg.to_radians(), ti);
    let a_with = albedo(
        &|g: &Geometry| with.eval(g, lambda, Polarization::Unpolarized),
        ti,
        &breaks,
        1e-8,
    );
    let a_without = albedo(
        &|g: &Geometry| without.eval(g, lambda, Polarization::Unpolarized),
        ti,
        &breaks,
        1e-8,
    );
    let cos_i = f64::to_radians(ti).cos();
    let k = 2.0 * std::f64::consts::PI * sigma / lambda;
    let a_lobe_kept = albedo(
        &|g: &Geometry| {
            let cos_r = g.theta_r_deg().to_radians().cos();
            let keep = 1.0 - (-(k * (cos_i + cos_r)).powi(2)).exp();
            without
                .eval_parts(g, lambda, Polarization::Unpolarized)
                .map(|p| keep * p.incoherent)
        },
        ti,
        &breaks,
        1e-8,
    );
    let dw = debye_waller(sigma, cos_i, lambda);
    assert!(
        dw > 0.3 && dw < 0.9,
        "DW = {dw}: the test should exercise both parts"
    );
    let f = Index::AluminiumRakic
        .reflectance(ti, lambda)
        .unwrap()
        .unpolarized();
    let predicted = 0.05 + a_lobe_kept + dw * 0.9 * f;
    assert!((a_with - predicted).abs() < 1e-4, "{a_with} vs {predicted}");
    // The lobe keeps about 1 − DW of its albedo (its weight is near the mirror direction).
    let a_lobe = a_without - 0.05;
    assert!(
        (a_lobe_kept / a_lobe - (1.0 - dw)).abs() < 0.05,
        "{a_lobe_kept} / {a_lobe} vs 1 − DW = {}",
        1.0 - dw
    );
    assert!((a_with - a_without).abs() < 0.01, "{a_with} vs {a_without}");
}

#[test]
fn near_specular_grows_with_wavelength_far_does_not() {
    // The paper's finding 4, from the DW factor alone (sample 4#, θi = 30°).
    let c = CoherentSpecular {
        rms_height_nm: rms_height_from_ra(89.0),
        resolution_deg: TWO_ARCMIN_DEG,
    };
    let m = model(0.01, 0.15, Some(c));
    let near = |l| m.eval_in_plane(30.0, 30.0, l, Polarization::S).unwrap();
    let far = |l| m.eval_in_plane(30.0, -40.0, l, Polarization::S).unwrap();
    assert!(near(2400.0) > 1.5 * near(1200.0));
    assert!((far(2400.0) / far(1200.0) - 1.0).abs() < 0.35);
    assert!(near(1200.0) < near(1600.0) && near(1600.0) < near(2000.0));
}

#[test]
fn coherent_term_needs_valid_parameters() {
    for c in [
        CoherentSpecular {
            rms_height_nm: -1.0,
            resolution_deg: 1.0,
        },
        CoherentSpecular {
            rms_height_nm: 10.0,
            resolution_deg: 0.0,
        },
        CoherentSpecular {
            rms_height_nm: 10.0,
            resolution_deg: 20.0,
        },
    ] {
        let p = ModelParams {
            coherent: Some(c),
            ..*model(0.0, 0.1, None).params()
        };
        assert!(Model::new(p).is_err());
    }
}

/// The case of issue #14: Beckmann m = 0.2, the standard normalization, aluminium (Rakić),
/// σ = 100 nm, the instrument's 2′ resolution.
fn issue_14_model(shadowing: Shadowing) -> Model {
    Model::new(ModelParams {
        rho_d: 0.0,
        lobe: Lobe {
            rho_s: 0.9,
            distribution: Distribution::Beckmann,
            m: 0.2,
        },
        lobe2: None,
        lobe3: None,
        index: Index::AluminiumRakic,
        shadowing,
        normalization: Normalization::Microfacet,
        coherent: Some(CoherentSpecular {
            rms_height_nm: 100.0,
            resolution_deg: TWO_ARCMIN_DEG,
        }),
    })
    .unwrap()
}

#[test]
fn incoherent_part_is_reciprocal_with_the_coherent_term() {
    // Exchanging source and detector leaves the incoherent lobe unchanged (Helmholtz
    // reciprocity; Beckmann & Spizzichino 1963 ch. 5: the Rayleigh parameter
    // g = (2πσ(cos θi + cos θr)/λ)² is symmetric). The issue's pair is (10°, 70°) at 1550 nm.
    for shadowing in [Shadowing::SmithBeckmann, Shadowing::VCavity] {
        let m = issue_14_model(shadowing);
        for pol in Polarization::ALL {
            for (ti, tr) in [(10.0, 70.0), (10.0, -70.0), (25.0, 40.0), (-30.0, 5.0)] {
                let a = m.eval_parts_in_plane(ti, tr, 1550.0, pol).unwrap();
                let b = m.eval_parts_in_plane(tr, ti, 1550.0, pol).unwrap();
                assert!(a.incoherent > 0.0);
                assert!(
                    rel(a.incoherent, b.incoherent) < 1e-12,
                    "{shadowing:?} {pol:?} f({ti}°, {tr}°) = {:e} vs f({tr}°, {ti}°) = {:e}",
                    a.incoherent,
                    b.incoherent
                );
            }
        }
        // Out of the plane of incidence (the unpolarized BRDF, M00).
        let g = Geometry::new(10.0, 20.0, 70.0, 250.0).unwrap();
        let a = m.eval_parts(&g, 1550.0, Polarization::Unpolarized).unwrap();
        let b = m
            .eval_parts(&g.swapped(), 1550.0, Polarization::Unpolarized)
            .unwrap();
        assert!(a.incoherent > 0.0);
        assert!(
            rel(a.incoherent, b.incoherent) < 1e-12,
            "{shadowing:?} out of plane: {:e} vs {:e}",
            a.incoherent,
            b.incoherent
        );
        let (ma, mb) = (
            m.mueller(&g, 1550.0).unwrap(),
            m.mueller(&g.swapped(), 1550.0).unwrap(),
        );
        assert!(rel(ma.0[0][0], mb.0[0][0]) < 1e-12);
    }
}

#[test]
fn incoherent_factor_hand_value() {
    // σ = 100 nm, λ = 1500 nm, in plane θi = 60°, θr = 0°: g = (2π·100·(0.5 + 1)/1500)²
    // = (0.2π)² = 0.3947842, so the lobe keeps 1 − e^{−g} = 1 − 0.6738255 = 0.3261745 of
    // itself. (θi alone, 1 − exp(−(4π·100·0.5/1500)²) = 0.1609287, is the non-reciprocal factor.)
    let c = CoherentSpecular {
        rms_height_nm: 100.0,
        resolution_deg: TWO_ARCMIN_DEG,
    };
    let with = model(0.0, 0.3, Some(c));
    let without = model(0.0, 0.3, None);
    let expected = 1.0 - (-0.04 * std::f64::consts::PI * std::f64::consts::PI).exp();
    assert!((expected - 0.326_174_5).abs() < 1e-7);
    for pol in Polarization::ALL {
        for (ti, tr) in [(60.0, 0.0), (0.0, 60.0), (60.0, -0.0)] {
            let a = with.eval_parts_in_plane(ti, tr, 1500.0, pol).unwrap();
            let b = without.eval_parts_in_plane(ti, tr, 1500.0, pol).unwrap();
            assert!(
                rel(a.incoherent / b.incoherent, expected) < 1e-12,
                "{pol:?} ({ti}°, {tr}°): {}",
                a.incoherent / b.incoherent
            );
        }
    }
}
