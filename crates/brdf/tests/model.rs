//! The model family: hand-computed values of Eq. (2) as printed and of the standard
//! normalization, reciprocity, energy, the fast in-plane path, mixtures, the flat parameter
//! vector and serialization.

mod common;
use common::{albedo, beta_breaks, rel};
use specula_brdf::{
    BrdfError, Distribution, Geometry, InPlanePoint, Index, Lobe, Model, ModelParams,
    Normalization, Polarization, Shadowing,
};

fn params(
    distribution: Distribution,
    shadowing: Shadowing,
    normalization: Normalization,
    index: Index,
    m: f64,
) -> ModelParams {
    ModelParams {
        rho_d: 0.05,
        lobe: Lobe {
            rho_s: 0.9,
            distribution,
            m,
        },
        lobe2: None,
        lobe3: None,
        index,
        shadowing,
        normalization,
        coherent: None,
    }
}

const AL: Index = Index::Complex {
    n: 1.5399,
    k: 15.368,
};

#[test]
fn eq2_as_printed_hand_value() {
    // ρd = 0.1, ρs = 0.5, m = 0.3, n = 1.5, Beckmann, V-cavity, θi = 30°, θr = 40° (in plane):
    //   θ0 = 35°, α = 5°.
    //   F: cos θt = √(1 − sin²35°/2.25) = 0.9240034; Rs = 0.0660788, Rp = 0.0200371.
    //   D = exp(−tan²5°/0.09)/(π·0.09·cos⁴5°) = 3.2983375.
    //   G = min(1, 2 cos5° cos30°/cos35° = 2.106, 2 cos5° cos40°/cos35° = 1.863) = 1.
    //   cos30° cos40° sin70° = 0.6234040.
    //   f_s = 0.1/π + (0.5/π)·0.0660788·3.2983375/0.6234040 = 0.0318310 + 0.0556425 = 0.0874735.
    let m = Model::beckmann(0.1, 0.5, 0.3, 1.5).unwrap();
    let s = m
        .eval_in_plane(30.0, 40.0, 1550.0, Polarization::S)
        .unwrap();
    let p = m
        .eval_in_plane(30.0, 40.0, 1550.0, Polarization::P)
        .unwrap();
    let u = m
        .eval_in_plane(30.0, 40.0, 1550.0, Polarization::Unpolarized)
        .unwrap();
    assert!((s - 0.087_473_494_8).abs() < 1e-9, "{s}");
    assert!((p - 0.048_703_524_8).abs() < 1e-9, "{p}");
    assert!((u - 0.068_088_509_8).abs() < 1e-9, "{u}");
    assert!((u - 0.5 * (s + p)).abs() < 1e-15);
}

#[test]
fn standard_normalization_hand_values() {
    // Same point with ρs F D G / (4 cos θi cos θr): f_s = 0.1/π + 0.5·0.0660788·3.2983375/
    // (4·0.6634139) = 0.0728970.
    let mut p = ModelParams::paper(Distribution::Beckmann, 0.1, 0.5, 0.3, 1.5);
    p.normalization = Normalization::Microfacet;
    let m = Model::new(p).unwrap();
    let s = m
        .eval_in_plane(30.0, 40.0, 1550.0, Polarization::S)
        .unwrap();
    assert!((s - 0.072_896_986_5).abs() < 1e-9, "{s}");

    // Grazing, where Smith matters: θi = 70°, θr = 75°, m = 0.5, ρd = 0, ρs = 1, Al index.
    //   θ0 = 72.5°, α = 2.5°; F_unpol = 0.9565337; D_Beckmann = 1.2683899;
    //   Λ(70°) = 0.0764913, Λ(75°) = 0.1707295 (a = 1/(m tan θ), erf form) → G2 = 0.8017826;
    //   f = F D G2 / (4 cos70° cos75°) = 2.7472730.
    let mk = |d, g| {
        let mut p = params(d, g, Normalization::Microfacet, AL, 0.5);
        p.rho_d = 0.0;
        p.lobe.rho_s = 1.0;
        Model::new(p).unwrap()
    };
    let f = mk(Distribution::Beckmann, Shadowing::SmithBeckmann)
        .eval_in_plane(70.0, 75.0, 1550.0, Polarization::Unpolarized)
        .unwrap();
    assert!((f - 2.747_272_98).abs() < 1e-7, "{f}");
    //   GGX: D = 1.2588279, Λ_GGX → G2 = 0.5240748, f = 1.7821817.
    let f = mk(Distribution::Ggx, Shadowing::SmithGgx)
        .eval_in_plane(70.0, 75.0, 1550.0, Polarization::Unpolarized)
        .unwrap();
    assert!((f - 1.782_181_74).abs() < 1e-7, "{f}");
}

#[test]
fn printed_eq2_on_the_back_scatter_side() {
    // θi = 30°, θr = −50°: the printed sin(θi + θr) = sin(−20°) < 0 would make f negative; the
    // crate uses |sin(θi + θr)| = sin 2θ0 (documented), so f equals the value with the
    // denominator's sign flipped.
    let m = Model::beckmann(0.0, 0.5, 0.3, 1.5).unwrap();
    let f = m
        .eval_in_plane(30.0, -50.0, 1550.0, Polarization::S)
        .unwrap();
    assert!(f > 0.0);
    let mut std = ModelParams::paper(Distribution::Beckmann, 0.0, 0.5, 0.3, 1.5);
    std.normalization = Normalization::Microfacet;
    let g = Model::new(std)
        .unwrap()
        .eval_in_plane(30.0, -50.0, 1550.0, Polarization::S)
        .unwrap();
    // paper / standard = 4 / (π |sin(−20°)|).
    let ratio = 4.0 / (std::f64::consts::PI * f64::to_radians(20.0).sin());
    assert!(rel(f / g, ratio) < 1e-13);
    // Exact retro-reflection is singular for the printed form: a typed error, not inf.
    let e = m
        .eval_in_plane(30.0, -30.0, 1550.0, Polarization::S)
        .unwrap_err();
    assert!(matches!(e, BrdfError::SingularGeometry { .. }), "{e}");
}

/// Deterministic pseudo-random numbers in [0, 1) (xorshift), so the test is reproducible.
fn rng(state: &mut u64) -> f64 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    (*state >> 11) as f64 / (1u64 << 53) as f64
}

#[test]
fn reciprocity() {
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    for d in Distribution::ALL {
        for g in shadowing_for(d) {
            for norm in [Normalization::Microfacet, Normalization::Paper] {
                let m = Model::new(params(d, g, norm, AL, 0.3)).unwrap();
                for _ in 0..25 {
                    let geom = Geometry::new(
                        85.0 * rng(&mut s),
                        360.0 * rng(&mut s),
                        85.0 * rng(&mut s),
                        360.0 * rng(&mut s),
                    )
                    .unwrap();
                    let a = m.eval(&geom, 1550.0, Polarization::Unpolarized).unwrap();
                    let b = m
                        .eval(&geom.swapped(), 1550.0, Polarization::Unpolarized)
                        .unwrap();
                    assert!(
                        rel(a, b) < 1e-12,
                        "{} {} {norm:?}: {a} vs {b}",
                        d.name(),
                        g.name()
                    );
                }
            }
        }
    }
}

#[test]
fn albedo_at_most_one_for_standard_normalization() {
    for d in Distribution::ALL {
        for (g, ti, m) in [
            (Shadowing::VCavity, 10.0, 0.1),
            (Shadowing::VCavity, 45.0, 0.3),
            (Shadowing::SmithBeckmann, 60.0, 0.3),
            (Shadowing::SmithGgx, 75.0, 0.6),
        ] {
            if !g.compatible_with(d) {
                continue;
            }
            let mut p = params(
                d,
                g,
                Normalization::Microfacet,
                Index::Complex { n: 1e3, k: 1e3 },
                m,
            );
            p.rho_d = 0.1;
            p.lobe.rho_s = 0.9;
            let model = Model::new(p).unwrap();
            let f = |geom: &Geometry| model.eval(geom, 1550.0, Polarization::Unpolarized);
            let a = albedo(&f, ti, &beta_breaks(m, 0.0, ti), 1e-7);
            // The diffuse term alone gives exactly ρd = 0.1; the lobe adds at most ρs·F ≤ 0.9.
            assert!(
                a <= 1.0 + 1e-6,
                "{} {} θi={ti} m={m}: albedo {a}",
                d.name(),
                g.name()
            );
            assert!(
                a > 0.5,
                "{} {}: albedo {a} implausibly small",
                d.name(),
                g.name()
            );
        }
    }
}

#[test]
fn diffuse_albedo_is_rho_d() {
    // Independent check of the quadrature itself: a Lambertian BRDF ρd/π integrates to ρd.
    let mut p = params(
        Distribution::Beckmann,
        Shadowing::VCavity,
        Normalization::Microfacet,
        AL,
        0.3,
    );
    p.lobe.rho_s = 0.0;
    p.rho_d = 0.37;
    let model = Model::new(p).unwrap();
    let f = |geom: &Geometry| model.eval(geom, 1550.0, Polarization::Unpolarized);
    let a = albedo(&f, 40.0, &beta_breaks(0.3, 0.0, 40.0), 1e-9);
    assert!((a - 0.37).abs() < 1e-7, "{a}");
}

#[test]
fn fast_in_plane_path_equals_general_path() {
    for d in Distribution::ALL {
        for g in shadowing_for(d) {
            for norm in [Normalization::Microfacet, Normalization::Paper] {
                let m = Model::new(params(d, g, norm, Index::AluminiumRakic, 0.25)).unwrap();
                for (ti, tr) in [
                    (30.0, 30.0),
                    (10.0, 70.0),
                    (60.0, -20.0),
                    (-40.0, 10.0),
                    (80.0, 85.0),
                ] {
                    for pol in [Polarization::S, Polarization::P, Polarization::Unpolarized] {
                        let a = m.eval_in_plane(ti, tr, 1800.0, pol).unwrap();
                        let geom = Geometry::in_plane(ti, tr).unwrap();
                        let b = m.eval(&geom, 1800.0, pol).unwrap();
                        assert!(rel(a, b) < 1e-12, "{ti} {tr} {pol:?}: {a} vs {b}");
                    }
                }
            }
        }
    }
}

#[test]
fn s_exceeds_p_and_peak_is_specular() {
    // The paper's findings 1 and 6 for a metal-like model.
    let mut p = params(
        Distribution::Beckmann,
        Shadowing::VCavity,
        Normalization::Paper,
        Index::AluminiumRakic,
        0.15,
    );
    p.rho_d = 0.01;
    let m = Model::new(p).unwrap();
    let s = m
        .eval_in_plane(30.0, 30.0, 1550.0, Polarization::S)
        .unwrap();
    let pp = m
        .eval_in_plane(30.0, 30.0, 1550.0, Polarization::P)
        .unwrap();
    assert!(s > pp);
    for tr in [0.0, 10.0, 20.0, 25.0, 35.0, 40.0, 60.0] {
        assert!(m.eval_in_plane(30.0, tr, 1550.0, Polarization::S).unwrap() < s);
    }
}

#[test]
fn two_lobes_add() {
    // Two distributions with the V-cavity, and two Beckmann lobes with Smith-Beckmann (each
    // lobe's G with its own m).
    for (d1, shadowing) in [
        (Distribution::PaperExponential, Shadowing::VCavity),
        (Distribution::Beckmann, Shadowing::SmithBeckmann),
    ] {
        two_lobes_add_with(d1, shadowing);
    }
}

fn two_lobes_add_with(d1: Distribution, shadowing: Shadowing) {
    let lobe1 = Lobe {
        rho_s: 0.4,
        distribution: d1,
        m: 0.4,
    };
    let lobe2 = Lobe {
        rho_s: 0.3,
        distribution: Distribution::Beckmann,
        m: 0.1,
    };
    let base = ModelParams {
        rho_d: 0.02,
        lobe: lobe1,
        lobe2: Some(lobe2),
        lobe3: None,
        index: AL,
        shadowing,
        normalization: Normalization::Paper,
        coherent: None,
    };
    let both = Model::new(base).unwrap();
    let one = Model::new(ModelParams {
        lobe2: None,
        ..base
    })
    .unwrap();
    let two = Model::new(ModelParams {
        lobe: lobe2,
        lobe2: None,
        rho_d: 0.0,
        ..base
    })
    .unwrap();
    for tr in [-60.0, -10.0, 5.0, 30.0, 33.0, 70.0] {
        let a = both
            .eval_in_plane(30.0, tr, 1550.0, Polarization::S)
            .unwrap();
        let b = one
            .eval_in_plane(30.0, tr, 1550.0, Polarization::S)
            .unwrap()
            + two
                .eval_in_plane(30.0, tr, 1550.0, Polarization::S)
                .unwrap();
        assert!(rel(a, b) < 1e-14);
    }
}

#[test]
fn flat_parameter_vector_round_trip() {
    let m = Model::beckmann(0.02, 0.8, 0.15, 1.6).unwrap();
    assert_eq!(m.param_names(), vec!["rho_d", "rho_s", "m", "n"]);
    assert_eq!(m.param_values(), vec![0.02, 0.8, 0.15, 1.6]);
    let m2 = m.with_params(&[0.03, 0.7, 0.2, 1.7]).unwrap();
    assert_eq!(m2.params().lobe.m, 0.2);
    assert_eq!(m2.params().index, Index::Real(1.7));
    assert_eq!(m2.with_params(&m.param_values()).unwrap(), m);

    let full = ModelParams {
        rho_d: 0.01,
        lobe: Lobe {
            rho_s: 0.5,
            distribution: Distribution::Ggx,
            m: 0.2,
        },
        lobe2: Some(Lobe {
            rho_s: 0.2,
            distribution: Distribution::Beckmann,
            m: 0.05,
        }),
        lobe3: None,
        index: Index::Complex { n: 1.5, k: 15.0 },
        shadowing: Shadowing::VCavity,
        normalization: Normalization::Microfacet,
        coherent: Some(specula_brdf::CoherentSpecular {
            rms_height_nm: 100.0,
            resolution_deg: 0.1,
        }),
    };
    assert_eq!(
        full.param_names(),
        vec![
            "rho_d",
            "rho_s",
            "m",
            "rho_s2",
            "m2",
            "n",
            "k",
            "rms_height_nm"
        ]
    );
    let v = full.params();
    assert_eq!(full.with_params(&v).unwrap(), full);
    // Wrong length and out-of-domain values are typed errors.
    assert_eq!(
        full.with_params(&v[..3]).unwrap_err(),
        BrdfError::ParamCount {
            expected: 8,
            got: 3
        }
    );
    let mut bad = v.clone();
    bad[4] = -0.1;
    assert_eq!(
        full.with_params(&bad).unwrap_err().to_string(),
        "m2 must be finite and > 0, got -0.1"
    );
    let aluminium = ModelParams {
        index: Index::AluminiumRakic,
        ..full
    };
    assert_eq!(aluminium.param_names().len(), 6);
}

#[test]
fn batch_and_scan_match_single_evaluations() {
    let m = Model::paper_exponential(0.02, 0.8, 0.3, 1.6).unwrap();
    let points: Vec<InPlanePoint> = (0..20)
        .map(|i| InPlanePoint {
            theta_i_deg: 30.0,
            theta_r_deg: -80.0 + 8.0 * f64::from(i),
            lambda_nm: 1200.0 + 50.0 * f64::from(i),
            pol: if i % 2 == 0 {
                Polarization::S
            } else {
                Polarization::P
            },
        })
        .collect();
    let mut out = vec![0.0; points.len()];
    m.eval_in_plane_batch(&points, &mut out).unwrap();
    for (p, o) in points.iter().zip(&out) {
        assert_eq!(
            *o,
            m.eval_in_plane(p.theta_i_deg, p.theta_r_deg, p.lambda_nm, p.pol)
                .unwrap()
        );
    }
    let trs: Vec<f64> = points.iter().map(|p| p.theta_r_deg).collect();
    let mut scan = vec![0.0; trs.len()];
    m.eval_in_plane_scan(30.0, &trs, 1550.0, Polarization::S, &mut scan)
        .unwrap();
    assert_eq!(
        scan[3],
        m.eval_in_plane(30.0, trs[3], 1550.0, Polarization::S)
            .unwrap()
    );
    assert!(m.eval_in_plane_batch(&points, &mut out[..3]).is_err());
}

#[test]
fn invalid_models_and_inputs_are_typed_errors() {
    assert!(matches!(
        Model::beckmann(0.1, 0.5, -0.1, 1.5).unwrap_err(),
        BrdfError::InvalidParameter { name: "m", .. }
    ));
    assert_eq!(
        Model::beckmann(0.1, 0.5, -0.1, 1.5)
            .unwrap_err()
            .to_string(),
        "m must be finite and > 0, got -0.1"
    );
    assert!(Model::beckmann(-0.1, 0.5, 0.1, 1.5).is_err());
    assert!(Model::beckmann(0.1, f64::NAN, 0.1, 1.5).is_err());
    assert!(Model::beckmann(0.1, 0.5, 0.1, 0.0).is_err());
    let m = Model::beckmann(0.1, 0.5, 0.2, 1.5).unwrap();
    assert!(matches!(
        m.eval_in_plane(90.0, 10.0, 1550.0, Polarization::S)
            .unwrap_err(),
        BrdfError::ZenithOutOfRange {
            name: "theta_i_deg",
            ..
        }
    ));
    assert!(
        m.eval_in_plane(10.0, -91.0, 1550.0, Polarization::S)
            .is_err()
    );
    assert!(m.eval_in_plane(10.0, 10.0, 0.0, Polarization::S).is_err());
    assert!(
        m.eval_in_plane(10.0, 10.0, f64::NAN, Polarization::S)
            .is_err()
    );
    let al = Model::new(ModelParams {
        index: Index::AluminiumRakic,
        ..*m.params()
    })
    .unwrap();
    assert!(matches!(
        al.eval_in_plane(10.0, 10.0, 800.0, Polarization::S)
            .unwrap_err(),
        BrdfError::WavelengthOutOfRange { .. }
    ));
}

#[cfg(feature = "serde")]
#[test]
fn serde_round_trip_and_validation() {
    let m = Model::beckmann(0.02, 0.8, 0.15, 1.6).unwrap();
    let json = serde_json::to_string(&m).unwrap();
    let back: Model = serde_json::from_str(&json).unwrap();
    assert_eq!(back, m);
    let p: ModelParams = serde_json::from_str(&json).unwrap();
    assert_eq!(&p, m.params());
    // Optional fields may be omitted; invalid values are refused on deserialization.
    let minimal = r#"{"rho_d":0.1,"lobe":{"rho_s":0.5,"distribution":"Ggx","m":0.2},
        "index":{"Complex":{"n":1.5,"k":15.0}},"shadowing":"SmithGgx","normalization":"Microfacet"}"#;
    let p: ModelParams = serde_json::from_str(minimal).unwrap();
    assert!(p.lobe2.is_none() && p.coherent.is_none());
    let bad = minimal.replace("\"m\":0.2", "\"m\":-0.2");
    assert!(serde_json::from_str::<Model>(&bad).is_err());
    assert!(serde_json::from_str::<ModelParams>(&bad).is_ok());
}

#[test]
fn names_round_trip() {
    for d in Distribution::ALL {
        assert_eq!(Distribution::from_name(d.name()), Some(d));
    }
    for g in Shadowing::ALL {
        assert_eq!(Shadowing::from_name(g.name()), Some(g));
    }
    for p in Polarization::ALL {
        assert_eq!(Polarization::from_name(p.name()), Some(p));
    }
    assert_eq!(Distribution::from_name("nope"), None);
}

/// Textbook Fresnel reflectance of a real index n at incidence cos θ (Born & Wolf §1.5.2),
/// written here independently of the library: (R_s, R_p).
fn fresnel_real(n: f64, cos_t: f64) -> (f64, f64) {
    let w = (n * n - (1.0 - cos_t * cos_t)).sqrt();
    let rs = ((cos_t - w) / (cos_t + w)).powi(2);
    let rp = ((n * n * cos_t - w) / (n * n * cos_t + w)).powi(2);
    (rs, rp)
}

/// The Smith shadowing functions derived for `d`'s slope distribution, plus the two that
/// go with any distribution.
fn shadowing_for(d: Distribution) -> Vec<Shadowing> {
    let mut g = vec![Shadowing::VCavity, Shadowing::Unity];
    match d {
        Distribution::Beckmann => g.push(Shadowing::SmithBeckmann),
        Distribution::Ggx => g.push(Shadowing::SmithGgx),
        _ => {}
    }
    g
}

#[test]
fn vanishing_roughness_leaves_the_diffuse_term_off_specular() {
    // m → 0: Beckmann exp(−t²/m²)/(πm²), SCATMECH (3/(πm²)) exp(−√6 t/m) and GGX
    // m²/(π cos⁴α (m² + t²)²) all → 0 for tan α = t > 0, so f → ρd/π, and every derivative
    // but ∂f/∂ρd = 1/π → 0. At the exact specular direction D = 1/(πm²) (·3) overflows: the
    // lobe is a delta function there, which no f64 holds — an error, not a value.
    let m = 1e-300;
    for d in [
        Distribution::Beckmann,
        Distribution::ScatmechExponential,
        Distribution::Ggx,
    ] {
        for g in shadowing_for(d) {
            for norm in [Normalization::Microfacet, Normalization::Paper] {
                let mut p = params(d, g, norm, Index::Real(1.5), m);
                p.rho_d = 0.05;
                let model = Model::new(p).unwrap();
                let what = format!("{} {} {norm:?}", d.name(), g.name());
                for tr in [-60.0, 0.0, 29.0, 31.0, 60.0] {
                    let mut grad = [f64::NAN; 4];
                    let f = model
                        .eval_in_plane_with_gradient(30.0, tr, 1550.0, Polarization::S, &mut grad)
                        .unwrap_or_else(|e| panic!("{what} θr {tr}: {e}"));
                    assert_eq!(f, 0.05 / std::f64::consts::PI, "{what} θr {tr}");
                    assert_eq!(grad, [1.0 / std::f64::consts::PI, 0.0, 0.0, 0.0], "{what}");
                }
                let geom = Geometry::new(30.0, 0.0, 30.0, 170.0).unwrap();
                let f = model
                    .eval(&geom, 1550.0, Polarization::Unpolarized)
                    .unwrap();
                assert_eq!(f, 0.05 / std::f64::consts::PI, "{what} out of plane");
                assert!(matches!(
                    model.eval_in_plane(30.0, 30.0, 1550.0, Polarization::S),
                    Err(BrdfError::SingularGeometry { .. })
                ));
            }
        }
    }
}

#[test]
fn paper_exponential_at_vanishing_roughness() {
    // The paper's exponential c(m)/(π(4t² + m²)) vanishes only logarithmically as m → 0:
    // x = (m² − 4)/4 → −1, I = (x − ln(1 + x))/(4x²) → (−1 − 2 ln(m/2))/4, so at m = 1e-300
    // c = 4/(2 ln(2/m) − 1) = 4/1381.937 = 2.894487e-3, and d ln c/dm = 2/(m (2 ln(2/m) − 1)).
    // In plane θi = 30°, θr = 50°: α = 10°, θ0 = 40°, V-cavity G = 1 (2 cos α cos θ/cos θ0 =
    // 2.227, 1.653), N = 4 cos 30° cos 50°.
    let m = 1e-300_f64;
    let big_l = 2.0 * (2.0 / m).ln() - 1.0;
    let c = 4.0 / big_l;
    assert!((c - 2.894_487e-3).abs() < 1e-9, "{c}");
    let t2 = 10f64.to_radians().tan().powi(2);
    let d = c / (std::f64::consts::PI * 4.0 * t2);
    let (rs, _) = fresnel_real(1.5, 40f64.to_radians().cos());
    let n = 4.0 * 30f64.to_radians().cos() * 50f64.to_radians().cos();
    let mut p = params(
        Distribution::PaperExponential,
        Shadowing::VCavity,
        Normalization::Microfacet,
        Index::Real(1.5),
        m,
    );
    p.rho_d = 0.0;
    let model = Model::new(p).unwrap();
    let mut grad = [f64::NAN; 4];
    let f = model
        .eval_in_plane_with_gradient(30.0, 50.0, 1550.0, Polarization::S, &mut grad)
        .unwrap();
    let expected = 0.9 * rs * d / n;
    assert!(rel(f, expected) < 1e-12, "{f} vs {expected}");
    assert!(rel(grad[1], rs * d / n) < 1e-12);
    // ∂f/∂m = ρs (∂ ln D/∂m) D G F/N, ∂ ln D/∂m = d ln c/dm − 2m/(4t² + m²).
    let dln_d = 2.0 / (m * big_l);
    assert!(
        rel(grad[2] / grad[1], 0.9 * dln_d) < 1e-12,
        "{} vs {}",
        grad[2] / grad[1],
        0.9 * dln_d
    );
}

#[test]
fn huge_roughness_limits() {
    // m → ∞: Beckmann sec⁴α exp(−t²/m²)/(πm²), SCATMECH 3 sec⁴α exp(−√6 t/m)/(πm²) and
    // GGX sec⁴α m²/(π(m² + t²)²) → sec⁴α/(πm²)·{1, 3, 1} → 0 at every α < 90° (the facet
    // normals spread towards the horizon), so f → ρd/π with ∂f/∂ρs = ∂f/∂m = ∂f/∂n = 0.
    let m = 1e300;
    let diffuse = 0.05 / std::f64::consts::PI;
    for d in [
        Distribution::Beckmann,
        Distribution::ScatmechExponential,
        Distribution::Ggx,
    ] {
        for g in shadowing_for(d) {
            let model =
                Model::new(params(d, g, Normalization::Microfacet, Index::Real(1.5), m)).unwrap();
            let what = format!("{} {}", d.name(), g.name());
            for (ti, tr) in [(0.0, 0.0), (30.0, 30.0), (30.0, 50.0), (60.0, -20.0)] {
                let mut grad = [f64::NAN; 4];
                let f = model
                    .eval_in_plane_with_gradient(ti, tr, 1550.0, Polarization::P, &mut grad)
                    .unwrap_or_else(|e| panic!("{what} ({ti}, {tr}): {e}"));
                assert_eq!(f, diffuse, "{what} ({ti}, {tr})");
                assert_eq!(grad, [1.0 / std::f64::consts::PI, 0.0, 0.0, 0.0], "{what}");
            }
            let geom = Geometry::new(40.0, 10.0, 20.0, 120.0).unwrap();
            let f = model.eval(&geom, 1550.0, Polarization::S).unwrap();
            assert_eq!(f, diffuse, "{what} out of plane");
        }
    }
    // The paper's exponential is the exception: c(m) → m² (I(m) → 1/m²), so
    // D = c/(π(4t² + m²)) → 1/π, the uniform distribution of facet normals
    // (2π ∫ cos α sin α dα/π = 1), and f → ρd/π + ρs F(θ0) G/(π N). By hand, n = 1.5:
    // normal incidence and exit, θ0 = α = 0, G = 1, N = 4: f = ρd/π + ρs 0.04/(4π);
    // θi = 30°, θr = 50°: θ0 = 40°, G = 1, N = 4 cos 30° cos 50°.
    let model = Model::new(params(
        Distribution::PaperExponential,
        Shadowing::VCavity,
        Normalization::Microfacet,
        Index::Real(1.5),
        m,
    ))
    .unwrap();
    let pi = std::f64::consts::PI;
    let (rs, rp) = fresnel_real(1.5, 40f64.to_radians().cos());
    let n_30_50 = 4.0 * 30f64.to_radians().cos() * 50f64.to_radians().cos();
    for (ti, tr, pol, fresnel, n) in [
        (0.0, 0.0, Polarization::S, 0.04, 4.0),
        (0.0, 0.0, Polarization::P, 0.04, 4.0),
        (30.0, 50.0, Polarization::S, rs, n_30_50),
        (30.0, 50.0, Polarization::P, rp, n_30_50),
    ] {
        let mut grad = [f64::NAN; 4];
        let f = model
            .eval_in_plane_with_gradient(ti, tr, 1550.0, pol, &mut grad)
            .unwrap();
        let lobe = fresnel / (pi * n);
        assert!(
            rel(f, diffuse + 0.9 * lobe) < 1e-12,
            "({ti}, {tr}) {pol:?}: {f}"
        );
        assert!(rel(grad[1], lobe) < 1e-12, "{}", grad[1]);
        assert!(grad[2].abs() < 1e-290, "∂f/∂m = {}", grad[2]);
        assert!(grad[3].is_finite());
    }
}

#[test]
fn smith_shadowing_needs_its_own_distribution() {
    // Smith's G is derived from one slope distribution (its Λ: Walter et al. 2007 Eqs. 27,
    // 34; Heitz 2014 §5): the Beckmann Λ for Beckmann slopes, the GGX Λ for GGX. With any
    // other D it violates the projected-area constraint it is built on, so such a model is
    // refused; the V-cavity and G = 1 go with any distribution.
    for d in Distribution::ALL {
        for g in Shadowing::ALL {
            let r = Model::new(params(d, g, Normalization::Microfacet, AL, 0.2));
            let ok = shadowing_for(d).contains(&g);
            assert_eq!(r.is_ok(), ok, "{} with {}", d.name(), g.name());
            if let Err(e) = r {
                let msg = e.to_string();
                for part in [g.name(), d.name(), "v-cavity"] {
                    assert!(msg.contains(part), "{msg:?} should name {part}");
                }
            }
        }
    }
    // Each lobe of a mixture: the second lobe's GGX refuses Smith-Beckmann.
    let mut p = params(
        Distribution::Beckmann,
        Shadowing::SmithBeckmann,
        Normalization::Microfacet,
        AL,
        0.2,
    );
    p.lobe2 = Some(Lobe {
        rho_s: 0.1,
        distribution: Distribution::Ggx,
        m: 0.5,
    });
    let msg = Model::new(p).unwrap_err().to_string();
    assert!(
        msg.contains("ggx") && msg.contains("smith-beckmann"),
        "{msg}"
    );
}

/// Three lobes are the sum of the three one-lobe models (each evaluated alone), their flat
/// vector is `rho_s3, m3` after `rho_s2, m2`, a third lobe without a second is refused, and
/// a model file of one or two lobes has no `lobe3` key (it reads and writes as before).
#[test]
fn three_lobes_add_and_round_trip() {
    let lobes = [
        (Distribution::Beckmann, 0.5, 0.05),
        (Distribution::Ggx, 0.2, 0.25),
        (Distribution::PaperExponential, 0.08, 0.8),
    ]
    .map(|(distribution, rho_s, m)| Lobe {
        rho_s,
        distribution,
        m,
    });
    let three = ModelParams {
        rho_d: 0.03,
        lobe: lobes[0],
        lobe2: Some(lobes[1]),
        lobe3: Some(lobes[2]),
        index: Index::Real(1.6),
        shadowing: Shadowing::VCavity,
        normalization: Normalization::Microfacet,
        coherent: None,
    };
    let model = Model::new(three).unwrap();
    let alone = |l: Lobe, rho_d: f64| {
        Model::new(ModelParams {
            rho_d,
            lobe: l,
            lobe2: None,
            lobe3: None,
            ..three
        })
        .unwrap()
    };
    let singles = [
        alone(lobes[0], 0.03),
        alone(lobes[1], 0.0),
        alone(lobes[2], 0.0),
    ];
    for ti in [10.0, 45.0] {
        for tr in [-70.0, -20.0, 0.0, 9.0, 10.0, 44.0, 45.0, 80.0] {
            for pol in Polarization::ALL {
                let f = model.eval_in_plane(ti, tr, 1550.0, pol).unwrap();
                let sum: f64 = singles
                    .iter()
                    .map(|m| m.eval_in_plane(ti, tr, 1550.0, pol).unwrap())
                    .sum();
                assert!(rel(f, sum) < 1e-14, "{ti} {tr} {pol:?}: {f} vs {sum}");
            }
        }
    }
    assert_eq!(
        model.param_names(),
        ["rho_d", "rho_s", "m", "rho_s2", "m2", "rho_s3", "m3", "n"]
    );
    assert_eq!(
        model.param_values(),
        [0.03, 0.5, 0.05, 0.2, 0.25, 0.08, 0.8, 1.6]
    );
    let moved = model
        .with_params(&[0.01, 0.4, 0.06, 0.3, 0.2, 0.1, 0.7, 1.5])
        .unwrap();
    assert_eq!(
        moved.params().lobe3.map(|l| (l.rho_s, l.m)),
        Some((0.1, 0.7))
    );
    let e = Model::new(ModelParams {
        lobe2: None,
        ..three
    })
    .unwrap_err();
    assert!(e.to_string().contains("lobe3"), "{e}");
    let e = Model::new(ModelParams {
        lobe3: Some(Lobe { m: 0.0, ..lobes[2] }),
        ..three
    })
    .unwrap_err();
    assert!(e.to_string().contains("m3"), "{e}");
    // JSON: a three-lobe model reads back; a two-lobe one has no lobe3 key.
    let text = serde_json::to_string(&model).unwrap();
    assert_eq!(serde_json::from_str::<Model>(&text).unwrap(), model);
    let two = serde_json::to_value(ModelParams {
        lobe3: None,
        ..three
    })
    .unwrap();
    assert!(
        two.get("lobe3").is_none() && two.get("lobe2").is_some(),
        "{two}"
    );
}
