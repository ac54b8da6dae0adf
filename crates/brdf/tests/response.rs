//! The instrument's response (`specula_brdf::response`): the Gauss–Legendre nodes against
//! Abramowitz & Stegun's table, the disc rule's exactness on polynomials against the closed
//! forms, and the whole convolution against independent brute-force integrals over the cones
//! in their own (γ, χ) parametrization, with the analyzer computed from the 3-D fields.

use core::f64::consts::PI;
use specula_brdf::fresnel::fresnel_amplitudes_eps;
use specula_brdf::geometry::Vec3;
use specula_brdf::mueller::{facet_jones_global, s_vector};
use specula_brdf::response::{CapRule, gauss_legendre};
use specula_brdf::{
    Distribution, Geometry, Model, ModelParams, Normalization, Polarization, Response, ResponseSpec,
};

#[test]
fn gauss_legendre_matches_abramowitz_stegun_table_25_4() {
    // n = 3: ±√(3/5), 0; weights 5/9, 8/9 (exact).
    let (x, w) = gauss_legendre(3);
    let r = (0.6f64).sqrt();
    for (a, b) in x.iter().zip([-r, 0.0, r]) {
        assert!((a - b).abs() < 1e-15, "{x:?}");
    }
    for (a, b) in w.iter().zip([5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0]) {
        assert!((a - b).abs() < 1e-15, "{w:?}");
    }
    // n = 5, A&S Table 25.4 (15 digits).
    let (x, w) = gauss_legendre(5);
    let xt = [0.906_179_845_938_664, 0.538_469_310_105_683, 0.0];
    let wt = [
        0.236_926_885_056_189,
        0.478_628_670_499_366,
        0.568_888_888_888_889,
    ];
    for i in 0..3 {
        assert!((x[4 - i] - xt[i]).abs() < 1e-14 && (x[i] + xt[i]).abs() < 1e-14);
        assert!((w[4 - i] - wt[i]).abs() < 1e-14 && (w[i] - wt[i]).abs() < 1e-14);
    }
    // n = 1: the midpoint, weight 2.
    assert_eq!(gauss_legendre(1), (vec![0.0], vec![2.0]));
}

/// Γ(k + ½) for k ≥ 0 (= (2k)! √π / (4^k k!)).
fn gamma_half(k: u32) -> f64 {
    let mut g = PI.sqrt();
    for j in 0..k {
        g *= f64::from(j) + 0.5;
    }
    g
}

/// The mean of x^a y^b over the unit disc: Γ(a/2 + ½)Γ(b/2 + ½)/(π Γ((a + b)/2 + 2)) for
/// even a, b (integrate in polar coordinates: the Beta function), else 0.
fn disc_mean(a: u32, b: u32) -> f64 {
    if a % 2 == 1 || b % 2 == 1 {
        return 0.0;
    }
    let k = (a + b) / 2 + 1; // Γ(k + 1) = k!
    let fact: f64 = (1..=k).map(f64::from).product();
    gamma_half(a / 2) * gamma_half(b / 2) / (PI * fact)
}

fn rule_mean(rule: &[(f64, f64, f64, f64)], a: u32, b: u32) -> f64 {
    rule.iter()
        .map(|&(r, c, s, w)| w * (r * c).powi(a as i32) * (r * s).powi(b as i32))
        .sum()
}

#[test]
fn disc_rule_is_exact_to_its_degree_and_not_beyond() {
    assert!((disc_mean(0, 0) - 1.0).abs() < 1e-15);
    assert!((disc_mean(2, 0) - 0.25).abs() < 1e-15); // ∫ r² cos² r dr dθ / π = 1/4
    for radial in 1..=5usize {
        for azimuthal in [3usize, 4, 8, 13, 20] {
            let rule = CapRule::disc_nodes(radial, azimuthal);
            let degree = (4 * radial - 1).min(azimuthal - 1) as u32;
            for d in 0..=degree {
                for a in 0..=d {
                    let (got, want) = (rule_mean(&rule, a, d - a), disc_mean(a, d - a));
                    assert!(
                        (got - want).abs() < 1e-14,
                        "radial {radial}, azimuthal {azimuthal}: x^{a} y^{} {got} vs {want}",
                        d - a
                    );
                }
            }
        }
        // One past the radial degree: (x² + y²)^{2n}, mean 1/(2n + 1), is not exact.
        let rule = CapRule::disc_nodes(radial, 64);
        let n = 2 * radial as i32;
        let got: f64 = rule.iter().map(|&(r, _, _, w)| w * r.powi(2 * n)).sum();
        assert!(
            (got - 1.0 / f64::from(n + 1)).abs() > 1e-6,
            "radial {radial}"
        );
    }
    // One past the azimuthal degree: Re (x + iy)^M = r^M cos Mχ, mean 0, is not.
    let rule = CapRule::disc_nodes(8, 6);
    let got: f64 = rule
        .iter()
        .map(|&(r, c, s, w)| w * r.powi(6) * (6.0 * s.atan2(c)).cos())
        .sum();
    assert!(got.abs() > 1e-3, "{got}");
}

#[test]
fn cap_rule_spans_the_cap_and_integrates_cos_gamma_exactly() {
    let axis = Vec3::new(0.5f64.sin(), 0.0, 0.5f64.cos());
    let alpha = 3f64.to_radians();
    let rule = CapRule::new(alpha, 3, 8).unwrap();
    let dirs = rule.directions(axis);
    assert_eq!(dirs.len(), 24);
    let wsum: f64 = dirs.iter().map(|d| d.1).sum();
    assert!((wsum - 1.0).abs() < 1e-15);
    for (d, _) in &dirs {
        assert!((d.norm() - 1.0).abs() < 1e-15);
        assert!(d.dot(axis) >= alpha.cos() - 1e-15);
    }
    // Mean of cos^k γ over the cap (γ from the axis): ∫ cos^k γ sin γ dγ / (1 − cos α) =
    // (1 − cos^{k+1} α)/((k + 1)(1 − cos α)) = Σ_{j ≤ k} cos^j α / (k + 1) (no cancellation);
    // cos γ = 1 − ρ²/2 is of degree 2 in the disc, so k ≤ 5 is within the rule's degree 11.
    let ca = alpha.cos();
    for k in 0..=5 {
        let got: f64 = dirs.iter().map(|(d, w)| w * d.dot(axis).powi(k)).sum();
        let want = (0..=k).map(|j| ca.powi(j)).sum::<f64>() / f64::from(k + 1);
        assert!((got - want).abs() < 1e-14, "k {k}: {got} vs {want}");
    }
    // Zero half-angle: the axis itself.
    let one = CapRule::new(0.0, 3, 8).unwrap().directions(axis);
    assert_eq!(one.len(), 1);
    assert!((one[0].0 - axis).norm() < 1e-15);
    // Bad input is an error, not a panic.
    assert!(CapRule::new(f64::NAN, 3, 8).is_err());
    assert!(CapRule::new(2.0, 3, 8).is_err());
    assert!(CapRule::new(0.1, 0, 8).is_err());
    assert!(CapRule::new(0.1, 3, 65).is_err());
}

#[test]
fn aperture_half_angle_from_omega_r() {
    let spec = ResponseSpec {
        omega_r_sr: 1e-3,
        beam_divergence_deg: 0.0,
        radial_nodes: 3,
        azimuthal_nodes: 8,
    };
    // 2π(1 − cos α) = Ω_r; small-angle check α ≈ √(Ω/π).
    let a = spec.aperture_half_angle_deg().to_radians();
    assert!((2.0 * PI * (1.0 - a.cos()) - 1e-3).abs() < 1e-15);
    assert!((a - (1e-3 / PI).sqrt()).abs() < 1e-6);
    for bad in [
        ResponseSpec {
            omega_r_sr: 0.0,
            ..spec
        },
        ResponseSpec {
            omega_r_sr: 7.0,
            ..spec
        },
        ResponseSpec {
            beam_divergence_deg: -1.0,
            ..spec
        },
        ResponseSpec {
            radial_nodes: 0,
            ..spec
        },
    ] {
        assert!(Response::new(bad).is_err(), "{bad:?}");
    }
}

/// An orthonormal pair transverse to `axis` (the test's own construction).
fn frame(axis: Vec3) -> (Vec3, Vec3) {
    let helper = if axis.z.abs() < 0.9 {
        Vec3::new(0.0, 0.0, 1.0)
    } else {
        Vec3::new(1.0, 0.0, 0.0)
    };
    let e1 = helper.cross(axis);
    let e1 = e1.scale(1.0 / e1.norm());
    (e1, axis.cross(e1))
}

/// ∫_cap g(ω) cos θ dω / ∫_cap cos θ dω by Gauss–Legendre in γ (weight sin γ) × the midpoint
/// rule in χ: the cap in its own polar coordinates, not the equal-area disc.
fn brute_cap(axis: Vec3, half: f64, ng: usize, nc: usize) -> Vec<(Vec3, f64)> {
    if half == 0.0 {
        return vec![(axis, 1.0)];
    }
    let (e1, e2) = frame(axis);
    let (x, w) = gauss_legendre(ng);
    let mut out = Vec::new();
    let mut total = 0.0;
    for (xj, wj) in x.iter().zip(&w) {
        let g = 0.5 * half * (xj + 1.0);
        let wg = 0.5 * half * wj * g.sin();
        for k in 0..nc {
            let chi = 2.0 * PI * (k as f64 + 0.5) / nc as f64;
            let d =
                axis.scale(g.cos()) + e1.scale(g.sin() * chi.cos()) + e2.scale(g.sin() * chi.sin());
            let wt = wg * d.z;
            total += wt;
            out.push((d, wt));
        }
    }
    out.iter_mut().for_each(|p| p.1 /= total);
    out
}

fn geometry_of(wi: Vec3, wr: Vec3) -> Geometry {
    let ang = |d: Vec3| {
        (
            (d.x.hypot(d.y)).atan2(d.z).to_degrees(),
            d.y.atan2(d.x).to_degrees(),
        )
    };
    let (ti, pi) = ang(wi);
    let (tr, pr) = ang(wr);
    Geometry::new(ti, pi, tr, pr).unwrap()
}

/// The BRDF seen through a linear analyzer whose axis is `axis` (a fixed 3-D vector),
/// from the facet's Jones matrix as 3-D fields: for each input (s or p) the output field
/// E = J0c s_r + J1c p_r, its component along the axis projected on the ray's transverse
/// plane; the two inputs averaged and scaled as the model's BRDF^s (whose value at ψ = 0 is
/// |J00|² + |J01|² times the lobe's scale).
fn through_analyzer(model: &Model, g: &Geometry, lambda_nm: f64, axis: Vec3) -> f64 {
    let p = model.params();
    let diffuse = p.rho_d / PI;
    let unpol = model.eval(g, lambda_nm, Polarization::Unpolarized).unwrap();
    let specula_brdf::Index::Real(n) = p.index else {
        panic!("real index")
    };
    let c0 = g.local().cos_theta0;
    let amps = fresnel_amplitudes_eps(c0, num_complex::Complex64::new(n * n, 0.0));
    let j = facet_jones_global(g, &amps);
    let half_sum: f64 = j.iter().flatten().map(|z| z.norm_sqr()).sum::<f64>() / 2.0;
    let scale = (unpol - diffuse) / half_sum;
    let wr = g.wr();
    let phi = g.phi_r_deg().to_radians();
    let s_r = s_vector(phi.sin(), phi.cos());
    let p_r = wr.cross(s_r);
    let a = axis - wr.scale(axis.dot(wr));
    let a = a.scale(1.0 / a.norm());
    let (as_, ap) = (a.dot(s_r), a.dot(p_r));
    let t: f64 = (0..2)
        .map(|c| (j[0][c] * as_ + j[1][c] * ap).norm_sqr())
        .sum();
    diffuse + scale * t
}

fn sharp_model(m: f64) -> Model {
    Model::new(ModelParams {
        normalization: Normalization::Microfacet,
        ..ModelParams::paper(Distribution::Beckmann, 0.01, 0.9, m, 1.5)
    })
    .unwrap()
}

#[test]
fn aperture_average_matches_brute_force_on_a_sharp_peak_for_each_analyzer() {
    // A specular peak narrower than the aperture: Beckmann m = 0.01 (the lobe's width in θr
    // is ~2m = 1.15°), Ω_r = 1e-3 sr (α = 1.03°). Nominal θr across the peak, and near the
    // normal (θi = 3°), where the rays' own s/p frames turn fastest against the analyzer's.
    let model = sharp_model(0.01);
    let lambda = 1550.0;
    // Each rule against the same brute force, to the tolerance its measured error allows.
    for (radial, azimuthal, tol) in [(2usize, 8usize, 2e-3), (3, 8, 2e-3), (8, 32, 5e-6)] {
        let spec = ResponseSpec {
            omega_r_sr: 1e-3,
            beam_divergence_deg: 0.0,
            radial_nodes: radial,
            azimuthal_nodes: azimuthal,
        };
        let resp = Response::new(spec).unwrap();
        let alpha = spec.aperture_half_angle_deg().to_radians();
        let mut worst: f64 = 0.0;
        for (ti, tr) in [
            (30.0, 30.0),
            (30.0, 30.6),
            (30.0, 31.5),
            (30.0, 28.0),
            (3.0, 3.0),
            (3.0, 4.0),
        ] {
            let nominal = Geometry::in_plane(ti, tr).unwrap();
            let nodes = resp.nodes(&nominal).unwrap();
            let s0 = {
                let phi = nominal.phi_r_deg().to_radians();
                s_vector(phi.sin(), phi.cos())
            };
            let p0 = nominal.wr().cross(s0);
            let brute = brute_cap(nominal.wr(), alpha, 48, 96);
            for (pol, axis) in [
                (Polarization::S, Some(s0)),
                (Polarization::P, Some(p0)),
                (Polarization::Unpolarized, None),
            ] {
                let got = specula_brdf::response::measure(&nodes, &model, lambda, pol).unwrap();
                let want: f64 = brute
                    .iter()
                    .map(|&(wr, w)| {
                        let g = geometry_of(nominal.wi(), wr);
                        w * match axis {
                            Some(a) => through_analyzer(&model, &g, lambda, a),
                            None => model.eval(&g, lambda, pol).unwrap(),
                        }
                    })
                    .sum();
                let rel = (got - want).abs() / want;
                worst = worst.max(rel);
                assert!(
                    rel < tol,
                    "{radial}×{azimuthal}: θi {ti} θr {tr} {pol:?}: {got} vs brute {want} ({rel:e})"
                );
            }
        }
        eprintln!(
            "aperture, {radial} × {azimuthal} nodes, worst relative error against brute force: {worst:.2e}"
        );
    }
    // The average differs from the point value by much more than that at the peak: the
    // response matters there.
    let resp = Response::new(ResponseSpec {
        omega_r_sr: 1e-3,
        beam_divergence_deg: 0.0,
        radial_nodes: 8,
        azimuthal_nodes: 32,
    })
    .unwrap();
    let point = model
        .eval_in_plane(30.0, 30.0, lambda, Polarization::S)
        .unwrap();
    let nodes = resp
        .nodes(&Geometry::in_plane(30.0, 30.0).unwrap())
        .unwrap();
    let avg = specula_brdf::response::measure(&nodes, &model, lambda, Polarization::S).unwrap();
    assert!(avg < 0.7 * point, "{avg} vs point {point}");
}

#[test]
fn beam_and_aperture_average_matches_brute_force() {
    // Both cones: a 0.5° beam divergence and Ω_r = 1e-3 sr, on m = 0.02; the brute force is a
    // 4-D product of the cap rules in (γ, χ) (16 × 32 per cone).
    let model = sharp_model(0.02);
    let lambda = 1550.0;
    let half_b = 0.5f64.to_radians();
    for (radial, azimuthal, tol) in [(3usize, 8usize, 2e-2), (6, 16, 5e-4)] {
        let spec = ResponseSpec {
            omega_r_sr: 1e-3,
            beam_divergence_deg: 0.5,
            radial_nodes: radial,
            azimuthal_nodes: azimuthal,
        };
        let resp = Response::new(spec).unwrap();
        let alpha = spec.aperture_half_angle_deg().to_radians();
        for tr in [40.0, 41.0, 42.5] {
            let nominal = Geometry::in_plane(40.0, tr).unwrap();
            let nodes = resp.nodes(&nominal).unwrap();
            assert_eq!(nodes.len(), (radial * azimuthal).pow(2));
            let got =
                specula_brdf::response::measure(&nodes, &model, lambda, Polarization::Unpolarized)
                    .unwrap();
            let bi = brute_cap(nominal.wi(), half_b, 16, 32);
            let br = brute_cap(nominal.wr(), alpha, 16, 32);
            let mut want = 0.0;
            for &(wi, a) in &bi {
                for &(wr, b) in &br {
                    let g = geometry_of(wi, wr);
                    want += a * b * model.eval(&g, lambda, Polarization::Unpolarized).unwrap();
                }
            }
            let rel = (got - want).abs() / want;
            eprintln!("beam + aperture, {radial} × {azimuthal} per cone, θr {tr}: rel {rel:.2e}");
            assert!(
                rel < tol,
                "{radial}×{azimuthal} θr {tr}: {got} vs {want} ({rel:e})"
            );
        }
    }
}

#[test]
fn lambertian_and_point_limits() {
    // A Lambertian surface measures ρd/π whatever the cones (the cos-weighted normalization).
    let flat = Model::new(ModelParams {
        normalization: Normalization::Microfacet,
        ..ModelParams::paper(Distribution::Beckmann, 0.3, 0.0, 0.2, 1.5)
    })
    .unwrap();
    let resp = Response::new(ResponseSpec {
        omega_r_sr: 0.05,
        beam_divergence_deg: 3.0,
        radial_nodes: 2,
        azimuthal_nodes: 5,
    })
    .unwrap();
    let scan = resp.in_plane_scan(50.0, &[-20.0, 0.0, 50.0, 70.0]).unwrap();
    let mut out = [0.0; 4];
    for pol in Polarization::ALL {
        scan.eval(&flat, 1550.0, pol, &mut out).unwrap();
        for v in out {
            assert!((v - 0.3 / PI).abs() < 1e-15, "{v}");
        }
    }
    // A tiny aperture and no divergence: the point value (the model's own eval) to O(α²).
    let model = sharp_model(0.1);
    let tiny = Response::new(ResponseSpec {
        omega_r_sr: 1e-10,
        beam_divergence_deg: 0.0,
        radial_nodes: 2,
        azimuthal_nodes: 6,
    })
    .unwrap();
    for pol in Polarization::ALL {
        let nodes = tiny
            .nodes(&Geometry::in_plane(20.0, 35.0).unwrap())
            .unwrap();
        let v = specula_brdf::response::measure(&nodes, &model, 1550.0, pol).unwrap();
        let p = model.eval_in_plane(20.0, 35.0, 1550.0, pol).unwrap();
        assert!((v - p).abs() < 1e-8 * p, "{pol:?}: {v} vs {p}");
    }
    // Near the horizon a ray of the aperture leaves the hemisphere: an error, not a panic.
    let wide = Response::new(ResponseSpec {
        omega_r_sr: 0.05,
        beam_divergence_deg: 0.0,
        radial_nodes: 2,
        azimuthal_nodes: 5,
    })
    .unwrap();
    assert!(wide.in_plane_scan(30.0, &[89.0]).is_err());
}

/// The response's nodes as a point set ([`ResponseScan::points`]: the analyzer's angle to
/// each ray folded into the weights of R_s and R_p) give [`ResponseScan::eval`]'s measured
/// values — the Mueller matrix of every node through the fixed analyzer — to 1e-12, for the
/// one-lobe kernel's models and a two-lobe model with a coherent spike (the point-by-point
/// path); and their gradient is the central difference of [`ResponseScan::eval`] in every
/// parameter.
#[test]
fn response_point_sets_equal_the_mueller_average_and_their_gradient_its_differences() {
    use specula_brdf::{CoherentSpecular, Index, Lobe, ModelParams, Normalization, Shadowing};
    let response = Response::new(ResponseSpec {
        omega_r_sr: 2e-3,
        beam_divergence_deg: 0.3,
        radial_nodes: 3,
        azimuthal_nodes: 8,
    })
    .unwrap();
    let theta_r: Vec<f64> = (0..12).map(|k| -60.0 + 11.0 * f64::from(k)).collect();
    let scan = response.in_plane_scan(35.0, &theta_r).unwrap();
    let one = ModelParams {
        rho_d: 0.02,
        lobe: Lobe {
            rho_s: 0.8,
            distribution: Distribution::Beckmann,
            m: 0.05,
        },
        lobe2: None,
        lobe3: None,
        index: Index::Complex { n: 1.5, k: 12.0 },
        shadowing: Shadowing::VCavity,
        normalization: Normalization::Microfacet,
        coherent: None,
    };
    let mut real = one;
    real.index = Index::Real(1.6);
    let mut mixture = one;
    mixture.lobe2 = Some(Lobe {
        rho_s: 0.1,
        distribution: Distribution::Ggx,
        m: 0.4,
    });
    mixture.coherent = Some(CoherentSpecular {
        rms_height_nm: 40.0,
        resolution_deg: 0.5,
    });
    for params in [one, real, mixture] {
        let model = Model::new(params).unwrap();
        for pol in Polarization::ALL {
            let set = scan.points(pol).unwrap();
            assert_eq!(set.len(), theta_r.len());
            let mut want = vec![0.0; theta_r.len()];
            scan.eval(&model, 1550.0, pol, &mut want).unwrap();
            let mut got = vec![0.0; theta_r.len()];
            set.eval(&model, 1550.0, &mut got).unwrap();
            let np = params.n_params();
            let (mut with, mut jac) = (vec![0.0; theta_r.len()], vec![0.0; theta_r.len() * np]);
            set.eval_with_gradient(&model, 1550.0, &mut with, &mut jac)
                .unwrap();
            for i in 0..theta_r.len() {
                for v in [got[i], with[i]] {
                    assert!(
                        (v - want[i]).abs() <= 1e-12 * want[i],
                        "{pol:?} θr {}: {v} vs {}",
                        theta_r[i],
                        want[i]
                    );
                }
            }
            let p0 = params.params();
            for j in 0..np {
                let h = 1e-4 * p0[j].abs();
                let at = |x: f64| {
                    let mut p = p0.clone();
                    p[j] = x;
                    let m = model.with_params(&p).unwrap();
                    let mut o = vec![0.0; theta_r.len()];
                    scan.eval(&m, 1550.0, pol, &mut o).unwrap();
                    o
                };
                let (up, down) = (at(p0[j] + h), at(p0[j] - h));
                for i in 0..theta_r.len() {
                    let fd = (up[i] - down[i]) / (2.0 * h);
                    let g = jac[i * np + j];
                    assert!(
                        (g - fd).abs() <= 1e-6 * fd.abs() + 1e-8 * want[i] / p0[j].abs(),
                        "{pol:?} θr {} ∂/∂p{j}: {g} vs {fd}",
                        theta_r[i]
                    );
                }
            }
        }
    }
}
