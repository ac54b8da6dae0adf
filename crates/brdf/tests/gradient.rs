//! The analytic gradient of the in-plane BRDF against Richardson-extrapolated central
//! differences of the values alone (computed here, not by the library): every distribution,
//! shadowing function, normalization, index model and analyzer, mixtures and the coherent
//! term, over a grid of angles and roughnesses; in the plane of incidence and out of it
//! (the rotated analyzer's Fresnel factor).

use specula_brdf::distribution::{paper_exponential_c, paper_exponential_dln_c_dm};
use specula_brdf::{
    BrdfError, CoherentSpecular, Distribution, Geometry, InPlaneScan, Index, Lobe, Model,
    ModelParams, Normalization, Polarization, Shadowing,
};

/// ∂f/∂p_j by central differences on a Richardson tableau (steps h, h/2, h/4, h/8 with
/// h = 0.004|p_j|), extrapolated to O(h⁸); with the last correction as an error estimate.
fn richardson<F: Fn(f64) -> f64>(f: &F, x: f64, h0: f64) -> (f64, f64) {
    const LEVELS: usize = 4;
    let mut t = [[0.0; LEVELS]; LEVELS];
    let mut h = h0;
    for i in 0..LEVELS {
        t[i][0] = (f(x + h) - f(x - h)) / (2.0 * h);
        let mut p4 = 1.0;
        for k in 1..=i {
            p4 *= 4.0;
            t[i][k] = t[i][k - 1] + (t[i][k - 1] - t[i - 1][k - 1]) / (p4 - 1.0);
        }
        h /= 2.0;
    }
    let best = t[LEVELS - 1][LEVELS - 1];
    (best, (best - t[LEVELS - 2][LEVELS - 2]).abs())
}

/// Where a gradient is checked: an in-plane pair (θi, θr) through
/// [`Model::eval_in_plane_with_gradient`], or any geometry through
/// [`Model::eval_with_gradient`].
#[derive(Clone, Copy, Debug)]
enum At {
    InPlane(f64, f64),
    Geometry(Geometry),
}

impl At {
    fn value(&self, m: &Model, lambda: f64, pol: Polarization) -> Result<f64, BrdfError> {
        match self {
            At::InPlane(ti, tr) => m.eval_in_plane(*ti, *tr, lambda, pol),
            At::Geometry(g) => m.eval(g, lambda, pol),
        }
    }

    fn with_gradient(
        &self,
        m: &Model,
        lambda: f64,
        pol: Polarization,
        grad: &mut [f64],
    ) -> Result<f64, BrdfError> {
        match self {
            At::InPlane(ti, tr) => m.eval_in_plane_with_gradient(*ti, *tr, lambda, pol, grad),
            At::Geometry(g) => m.eval_with_gradient(g, lambda, pol, grad),
        }
    }
}

/// Checks every gradient component of `params` at (θi, θr) against [`richardson`].
fn check(params: &ModelParams, ti: f64, tr: f64, lambda: f64, pol: Polarization) -> usize {
    check_at(params, At::InPlane(ti, tr), lambda, pol)
}

/// Checks every gradient component of `params` at `at` against [`richardson`] on the
/// values alone. The tolerance is 1e-7 relative, or 1e-10 · f/|p_j| for a component much
/// smaller than f/|p_j| (where the derivative crosses zero). In plane the value is the fast
/// path's bit for bit; at a general geometry `eval`'s to 1e-13 (the analyzer's rotation
/// applied as two weights instead of a Jones product).
fn check_at(params: &ModelParams, at: At, lambda: f64, pol: Polarization) -> usize {
    let model = Model::new(*params).unwrap();
    let names = params.param_names();
    let mut grad = vec![f64::NAN; params.n_params()];
    assert_eq!(grad.len(), names.len());
    let f = match at.with_gradient(&model, lambda, pol, &mut grad) {
        Ok(f) => f,
        Err(BrdfError::SingularGeometry { .. }) => return 0,
        Err(e) => panic!("{e}"),
    };
    let reference = at.value(&model, lambda, pol).unwrap();
    match at {
        At::InPlane(..) => assert_eq!(f, reference),
        At::Geometry(_) => assert!(
            (f - reference).abs() <= 1e-13 * reference.abs(),
            "value {f} vs eval {reference} at {at:?} {pol:?} for {params:?}"
        ),
    }
    let p0 = params.params();
    for (j, name) in names.iter().enumerate() {
        let value_at = |x: f64| {
            let mut p = p0.clone();
            p[j] = x;
            model
                .with_params(&p)
                .and_then(|m| at.value(&m, lambda, pol))
                .unwrap()
        };
        let (fd, est) = richardson(&value_at, p0[j], 0.004 * p0[j].abs());
        let tol = 1e-7 * fd.abs() + 1e-10 * f / p0[j].abs();
        assert!(
            est < 0.1 * tol.max(1e-300) || est < 1e-13 * f / p0[j].abs(),
            "reference not converged: {name} {params:?} {at:?} {pol:?}: {fd} ± {est}"
        );
        assert!(
            (grad[j] - fd).abs() <= tol,
            "∂f/∂{name} = {} vs {fd} (rel {:.1e}) for {params:?} at {at:?} {pol:?}",
            grad[j],
            (grad[j] - fd).abs() / fd.abs()
        );
    }
    names.len()
}

fn one_lobe(
    distribution: Distribution,
    m: f64,
    shadowing: Shadowing,
    normalization: Normalization,
    index: Index,
) -> ModelParams {
    ModelParams {
        rho_d: 0.02,
        lobe: Lobe {
            rho_s: 0.8,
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

const THETA_I: [f64; 4] = [-35.0, 10.0, 30.0, 65.0];

fn theta_r() -> impl Iterator<Item = f64> {
    (0..=24).map(|i| -84.0 + 7.0 * f64::from(i))
}

const INDICES: [Index; 3] = [
    Index::Real(1.6),
    Index::Complex {
        n: 1.5399,
        k: 15.368,
    },
    Index::AluminiumRakic,
];

#[test]
fn every_distribution_normalization_index_and_analyzer() {
    let mut checked = 0;
    for d in Distribution::ALL {
        // 1.95 and 2.1 are either side of the paper exponential's series switch (m² = 4 ± 0.4).
        for m in [0.03, 0.2, 0.7, 1.95, 2.1] {
            for norm in [Normalization::Paper, Normalization::Microfacet] {
                for index in INDICES {
                    for pol in Polarization::ALL {
                        let p = one_lobe(d, m, Shadowing::VCavity, norm, index);
                        for ti in THETA_I {
                            for tr in theta_r() {
                                checked += check(&p, ti, tr, 1550.0, pol);
                            }
                        }
                    }
                }
            }
        }
    }
    assert!(checked > 50_000, "{checked}");
}

#[test]
fn every_shadowing_function() {
    for g in Shadowing::ALL {
        for d in [Distribution::Beckmann, Distribution::Ggx] {
            if !g.compatible_with(d) {
                continue;
            }
            for m in [0.05, 0.3, 1.2] {
                let p = one_lobe(
                    d,
                    m,
                    g,
                    Normalization::Microfacet,
                    Index::Complex { n: 1.3, k: 11.6 },
                );
                for pol in [Polarization::S, Polarization::P] {
                    for ti in THETA_I {
                        for tr in theta_r() {
                            check(&p, ti, tr, 1200.0, pol);
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn two_lobes_and_the_coherent_term() {
    // Beckmann + the paper's exponential with the V-cavity, and two Beckmann lobes with
    // Smith-Beckmann (∂G/∂m per lobe).
    for (d2, shadowing) in [
        (Distribution::PaperExponential, Shadowing::VCavity),
        (Distribution::Beckmann, Shadowing::SmithBeckmann),
    ] {
        two_lobes_and_the_coherent_term_with(d2, shadowing);
    }
}

fn two_lobes_and_the_coherent_term_with(d2: Distribution, shadowing: Shadowing) {
    let mut p = one_lobe(
        Distribution::Beckmann,
        0.08,
        shadowing,
        Normalization::Paper,
        Index::Complex { n: 2.2, k: 20.0 },
    );
    p.lobe2 = Some(Lobe {
        rho_s: 0.15,
        distribution: d2,
        m: 0.5,
    });
    p.coherent = Some(CoherentSpecular {
        rms_height_nm: 120.0,
        // A wide spike, so that the angle grid samples it.
        resolution_deg: 3.0,
    });
    assert_eq!(
        p.param_names(),
        [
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
    let mut real = p;
    real.index = Index::Real(1.8);
    for params in [p, real] {
        for pol in Polarization::ALL {
            for ti in THETA_I {
                for tr in theta_r().chain([ti - 1.0, ti + 0.5, ti]) {
                    check(&params, ti, tr, 2000.0, pol);
                }
            }
        }
    }
}

#[test]
fn three_lobes_with_and_without_the_coherent_term() {
    // Beckmann + GGX + the paper's exponential: ∂f/∂ρs3 and ∂f/∂m3 in columns 5 and 6, the
    // index after them.
    let mut p = one_lobe(
        Distribution::Beckmann,
        0.06,
        Shadowing::VCavity,
        Normalization::Microfacet,
        Index::Real(1.7),
    );
    p.lobe2 = Some(Lobe {
        rho_s: 0.15,
        distribution: Distribution::Ggx,
        m: 0.3,
    });
    p.lobe3 = Some(Lobe {
        rho_s: 0.05,
        distribution: Distribution::PaperExponential,
        m: 0.9,
    });
    assert_eq!(
        p.param_names(),
        ["rho_d", "rho_s", "m", "rho_s2", "m2", "rho_s3", "m3", "n"]
    );
    let mut coherent = p;
    coherent.index = Index::Complex { n: 2.2, k: 20.0 };
    coherent.coherent = Some(CoherentSpecular {
        rms_height_nm: 120.0,
        resolution_deg: 3.0,
    });
    let mut checked = 0;
    for params in [p, coherent] {
        for pol in Polarization::ALL {
            for ti in THETA_I {
                for tr in theta_r().chain([ti - 1.0, ti + 0.5, ti]) {
                    checked += check(&params, ti, tr, 2000.0, pol);
                }
            }
        }
    }
    assert!(checked > 2_000, "{checked}");
}

#[test]
fn scans_match_points_and_check_lengths() {
    let model = Model::new(one_lobe(
        Distribution::ScatmechExponential,
        0.25,
        Shadowing::Unity,
        Normalization::Microfacet,
        Index::Complex { n: 1.5, k: 15.0 },
    ))
    .unwrap();
    let tr: Vec<f64> = theta_r().collect();
    let n = model.params().n_params();
    let (mut f, mut jac) = (vec![0.0; tr.len()], vec![0.0; tr.len() * n]);
    model
        .eval_in_plane_scan_with_gradient(40.0, &tr, 1550.0, Polarization::P, &mut f, &mut jac)
        .unwrap();
    let mut plain = vec![0.0; tr.len()];
    model
        .eval_in_plane_scan(40.0, &tr, 1550.0, Polarization::P, &mut plain)
        .unwrap();
    assert_eq!(f, plain);
    // The prepared scan gives the same values and gradient, bit for bit.
    let scan = InPlaneScan::new(40.0, &tr).unwrap();
    assert_eq!((scan.len(), scan.theta_i_deg()), (tr.len(), 40.0));
    let (mut f2, mut jac2) = (vec![0.0; tr.len()], vec![0.0; tr.len() * n]);
    model
        .eval_scan(&scan, 1550.0, Polarization::P, &mut f2)
        .unwrap();
    assert_eq!(f2, plain);
    model
        .eval_scan_with_gradient(&scan, 1550.0, Polarization::P, &mut f2, &mut jac2)
        .unwrap();
    assert_eq!((&f2, &jac2), (&f, &jac));
    assert!(matches!(
        InPlaneScan::new(40.0, &[10.0, 90.0]),
        Err(BrdfError::ZenithOutOfRange { .. })
    ));
    assert!(matches!(
        model.eval_scan(&scan, 1550.0, Polarization::P, &mut f2[1..]),
        Err(BrdfError::LengthMismatch { .. })
    ));
    let mut g = vec![0.0; n];
    for (i, &t) in tr.iter().enumerate() {
        model
            .eval_in_plane_with_gradient(40.0, t, 1550.0, Polarization::P, &mut g)
            .unwrap();
        assert_eq!(g, jac[i * n..(i + 1) * n]);
    }
    let err = model.eval_in_plane_scan_with_gradient(
        40.0,
        &tr,
        1550.0,
        Polarization::P,
        &mut f,
        &mut jac[1..],
    );
    assert!(matches!(err, Err(BrdfError::LengthMismatch { .. })));
    // The retro-reflection point of the printed Eq. (2) is an error, as for the values.
    let paper = Model::beckmann(0.02, 0.8, 0.2, 1.6).unwrap();
    let mut g = [0.0; 4];
    assert!(matches!(
        paper.eval_in_plane_with_gradient(30.0, -30.0, 1550.0, Polarization::S, &mut g),
        Err(BrdfError::SingularGeometry { .. })
    ));
}

#[test]
fn paper_exponential_dln_c_against_differences() {
    for m in [
        0.005, 0.05, 0.5, 1.0, 1.8974, 1.9, 2.0, 2.0976, 2.1, 3.0, 10.0,
    ] {
        let lnc = |x: f64| paper_exponential_c(x).ln();
        let (fd, _) = richardson(&lnc, m, 0.01 * m);
        let got = paper_exponential_dln_c_dm(m);
        assert!(
            (got - fd).abs() <= 1e-9 * fd.abs().max(1.0),
            "m {m}: {got} vs {fd}"
        );
    }
}

/// The prepared scan's kernel for the one-lobe V-cavity model (real-arithmetic Fresnel for a
/// real n ≥ 1, the complex one otherwise) gives the values and gradients of the general
/// point-by-point path, bit for bit: every distribution, normalization, index and analyzer,
/// with and without retro-reflection in the scan (Eq. (2) is singular there), a real n < 1
/// (total reflection at some points) and a scan longer than the kernel's chunk.
#[test]
fn scan_kernel_matches_the_general_path_bit_for_bit() {
    let long: Vec<f64> = (0..=178).map(|i| -89.0 + f64::from(i)).collect();
    let scans: [(f64, Vec<f64>); 3] = [
        (30.0, theta_r().collect()),
        (30.0, long.iter().copied().filter(|&t| t != -30.0).collect()),
        (-20.0, long),
    ];
    let indices = [
        Index::Real(1.6),
        Index::Real(0.7),
        Index::Real(1.0),
        Index::Complex { n: 1.4, k: 0.0 },
        Index::Complex {
            n: 1.5399,
            k: 15.368,
        },
        Index::AluminiumRakic,
    ];
    let mut checked = 0;
    for (ti, tr) in &scans {
        let scan = InPlaneScan::new(*ti, tr).unwrap();
        for d in Distribution::ALL {
            for norm in [Normalization::Paper, Normalization::Microfacet] {
                for index in indices {
                    for pol in Polarization::ALL {
                        let params = one_lobe(d, 0.23, Shadowing::VCavity, norm, index);
                        let model = Model::new(params).unwrap();
                        let n = params.n_params();
                        let len = tr.len();
                        let (mut f, mut jac) = (vec![0.0; len], vec![0.0; len * n]);
                        let general = model
                            .eval_in_plane_scan_with_gradient(
                                *ti, tr, 1550.0, pol, &mut f, &mut jac,
                            )
                            .map(|()| (f.clone(), jac.clone()));
                        let (mut f2, mut jac2) = (vec![0.0; len], vec![0.0; len * n]);
                        let kernel = model
                            .eval_scan_with_gradient(&scan, 1550.0, pol, &mut f2, &mut jac2)
                            .map(|()| (f2.clone(), jac2.clone()));
                        let mut v = vec![0.0; len];
                        let values = model.eval_scan(&scan, 1550.0, pol, &mut v).map(|()| v);
                        match (general, kernel, values) {
                            (Ok(g), Ok(k), Ok(v)) => {
                                assert_eq!(g, k, "{params:?} {pol:?} θi {ti}");
                                assert_eq!(g.0, v, "{params:?} {pol:?} θi {ti}");
                                checked += 1;
                            }
                            (Err(a), Err(b), Err(c)) => {
                                assert_eq!(a, b);
                                assert_eq!(a, c);
                            }
                            other => panic!("{params:?} {pol:?} θi {ti}: {other:?}"),
                        }
                    }
                }
            }
        }
    }
    assert!(checked > 200, "{checked}");
}

/// The one-lobe model factors as f = ρd/π + S·F0 with S = ρs D G / N of the lobe alone and
/// F0 = F(θ0) of the index alone (Eq. (2)): the factors of any roughness and any index,
/// multiplied, give the general point-by-point path's value of the model with both, bit for
/// bit — every distribution, normalization, index and analyzer, a scan longer than the
/// kernel's chunk. Where the model does not factor (retro-reflection in a scan under Eq. (2),
/// two lobes, a coherent term, another shadowing) both say so and write nothing that is used.
#[test]
fn the_lobe_and_fresnel_factors_multiply_to_the_model() {
    let long: Vec<f64> = (0..=178).map(|i| -89.0 + f64::from(i)).collect();
    let tr: Vec<f64> = long.iter().copied().filter(|&t| t != -30.0).collect();
    let scan = InPlaneScan::new(30.0, &tr).unwrap();
    let len = tr.len();
    let indices = [
        Index::Real(1.6),
        Index::Real(0.7),
        Index::Complex {
            n: 1.5399,
            k: 15.368,
        },
        Index::AluminiumRakic,
    ];
    let mut checked = 0;
    for d in Distribution::ALL {
        for norm in [Normalization::Paper, Normalization::Microfacet] {
            // The lobe factor of one roughness, from a model whose index is any other.
            let mut lobe = vec![0.0; len];
            let lobe_model = Model::new(one_lobe(
                d,
                0.31,
                Shadowing::VCavity,
                norm,
                Index::Real(3.0),
            ));
            assert!(
                lobe_model
                    .unwrap()
                    .eval_scan_lobe(&scan, &mut lobe)
                    .unwrap()
            );
            for index in indices {
                for pol in Polarization::ALL {
                    let mut fresnel = vec![0.0; len];
                    let fresnel_model =
                        Model::new(one_lobe(d, 0.05, Shadowing::VCavity, norm, index));
                    let Ok(factored) =
                        fresnel_model
                            .unwrap()
                            .eval_scan_fresnel(&scan, 1550.0, pol, &mut fresnel)
                    else {
                        continue;
                    };
                    assert!(factored);
                    let params = one_lobe(d, 0.31, Shadowing::VCavity, norm, index);
                    let mut f = vec![0.0; len];
                    let Ok(()) = Model::new(params)
                        .unwrap()
                        .eval_in_plane_scan(30.0, &tr, 1550.0, pol, &mut f)
                    else {
                        continue;
                    };
                    let product: Vec<f64> = lobe
                        .iter()
                        .zip(&fresnel)
                        .map(|(s, f0)| params.rho_d * core::f64::consts::FRAC_1_PI + s * f0)
                        .collect();
                    assert_eq!(product, f, "{params:?} {pol:?}");
                    checked += 1;
                }
            }
        }
    }
    assert!(checked >= 40, "{checked}");

    // Models that do not factor.
    let base = one_lobe(
        Distribution::Beckmann,
        0.3,
        Shadowing::VCavity,
        Normalization::Paper,
        Index::Real(1.6),
    );
    let retro = InPlaneScan::new(30.0, &[-30.0, 0.0, 20.0]).unwrap();
    let mut two = base;
    two.lobe2 = Some(Lobe {
        rho_s: 0.1,
        distribution: Distribution::Beckmann,
        m: 0.6,
    });
    let mut smith = base;
    smith.shadowing = Shadowing::SmithBeckmann;
    let mut coherent = base;
    coherent.coherent = Some(CoherentSpecular {
        rms_height_nm: 100.0,
        resolution_deg: 0.5,
    });
    let mut out = vec![0.0; 3];
    let paper = Model::new(base).unwrap();
    assert!(!paper.eval_scan_lobe(&retro, &mut out).unwrap());
    assert!(
        !paper
            .eval_scan_fresnel(&retro, 1550.0, Polarization::S, &mut out)
            .unwrap()
    );
    let plain = InPlaneScan::new(30.0, &[0.0, 20.0, 45.0]).unwrap();
    for params in [two, smith, coherent] {
        let model = Model::new(params).unwrap();
        assert!(
            !model.eval_scan_lobe(&plain, &mut out).unwrap(),
            "{params:?}"
        );
        assert!(
            !model
                .eval_scan_fresnel(&plain, 1550.0, Polarization::P, &mut out)
                .unwrap(),
            "{params:?}"
        );
    }
    assert!(matches!(
        paper.eval_scan_lobe(&plain, &mut [0.0; 2]),
        Err(BrdfError::LengthMismatch { .. })
    ));
}

/// Out-of-plane geometries: θi × θr × φr (φi = 0, and one at φi = 40°), none in plane.
fn geometries() -> Vec<Geometry> {
    let mut out = Vec::new();
    for ti in [10.0, 35.0, 65.0] {
        for tr in [5.0, 28.0, 55.0, 80.0] {
            for pr in [30.0, 95.0, 150.0, 170.0, 215.0, 300.0] {
                out.push(Geometry::new(ti, 0.0, tr, pr).unwrap());
            }
        }
    }
    out.push(Geometry::new(40.0, 40.0, 33.0, 250.0).unwrap());
    out
}

const INDICES_OUT_OF_PLANE: [Index; 4] = [
    // A dielectric: ε real above every sin²θ0, the kernel's real Fresnel arithmetic.
    Index::Real(1.6),
    Index::Complex {
        n: 1.5399,
        k: 15.368,
    },
    Index::AluminiumRakic,
    // Below 1: total reflection at some facets, the complex arithmetic with a real ε.
    Index::Real(0.8),
];

#[test]
fn the_one_lobe_kernel_out_of_plane_every_distribution_normalization_index_and_analyzer() {
    let mut checked = 0;
    for d in Distribution::ALL {
        for m in [0.05, 0.3, 1.1] {
            for norm in [Normalization::Paper, Normalization::Microfacet] {
                for index in INDICES_OUT_OF_PLANE {
                    let p = one_lobe(d, m, Shadowing::VCavity, norm, index);
                    for pol in Polarization::ALL {
                        for g in &geometries() {
                            checked += check_at(&p, At::Geometry(*g), 1550.0, pol);
                        }
                    }
                }
            }
        }
    }
    assert!(checked > 40_000, "{checked}");
}

#[test]
fn the_point_by_point_path_out_of_plane_mixtures_shadowing_and_the_coherent_term() {
    let mut checked = 0;
    for shadowing in [Shadowing::VCavity, Shadowing::SmithBeckmann] {
        let mut p = one_lobe(
            Distribution::Beckmann,
            0.08,
            shadowing,
            Normalization::Microfacet,
            Index::Complex { n: 2.2, k: 20.0 },
        );
        p.lobe2 = Some(Lobe {
            rho_s: 0.15,
            distribution: Distribution::Beckmann,
            m: 0.5,
        });
        p.coherent = Some(CoherentSpecular {
            rms_height_nm: 120.0,
            resolution_deg: 3.0,
        });
        let mut real = p;
        real.index = Index::Real(1.8);
        let mut smith_one = one_lobe(
            Distribution::Ggx,
            0.2,
            Shadowing::SmithGgx,
            Normalization::Microfacet,
            Index::Real(1.5),
        );
        smith_one.rho_d = 0.05;
        for params in [p, real, smith_one] {
            for pol in Polarization::ALL {
                for g in geometries()
                    .iter()
                    // Near the specular direction, where the spike is.
                    .chain(&[Geometry::new(30.0, 0.0, 31.0, 181.0).unwrap()])
                {
                    checked += check_at(&params, At::Geometry(*g), 2000.0, pol);
                }
            }
        }
    }
    assert!(checked > 3_000, "{checked}");
}
