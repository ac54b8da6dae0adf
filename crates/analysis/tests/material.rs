//! Material fits against independent references: synthetic isotropic models (in-plane and
//! out-of-plane grids, exact and noisy) whose true shared m and per-band n, ρd, ρs are known,
//! the demo generator's m, and bad input.

use rand::SeedableRng;
use rand_distr::{Distribution as _, Normal};
use specula_analysis::{
    AnalysisError, FitConfig, MaterialPoints, MaterialSharing, ModelSpec, PointFilter,
    compare_material, fit_material,
};
use specula_brdf::{Distribution, Geometry, Index, Model, ModelParams, Polarization};
use specula_data::Selection;

const M_TRUE: f64 = 0.2;
/// (λ nm, n, ρd, ρs) of each band.
const BANDS: [(f64, f64, f64, f64); 3] = [
    (1200.0, 1.5, 0.02, 0.8),
    (1550.0, 1.8, 0.03, 0.9),
    (2000.0, 2.2, 0.04, 1.0),
];

fn truth(band: usize) -> Model {
    let (_, n, rd, rs) = BANDS[band];
    let mut p = ModelParams::paper(Distribution::Beckmann, rd, rs, M_TRUE, n);
    p.index = Index::Real(n);
    Model::new(p).unwrap()
}

/// The true model's points at `geoms` (θi, φi, θr, φr) for every band and analyzer, with
/// relative noise `rel` (σ = rel·f) from `seed` (no noise for rel = 0).
fn synthetic(geoms: &[(f64, f64, f64, f64)], rel: f64, seed: u64) -> MaterialPoints {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let normal = Normal::new(0.0, 1.0).unwrap();
    let mut pts = MaterialPoints {
        sample: "synthetic".into(),
        ..MaterialPoints::default()
    };
    for (b, &(lambda, ..)) in BANDS.iter().enumerate() {
        let model = truth(b);
        for pol in [Polarization::S, Polarization::P] {
            for &(ti, pi, tr, pr) in geoms {
                let g = Geometry::new(ti, pi, tr, pr).unwrap();
                let f = model.eval(&g, lambda, pol).unwrap();
                let y = if rel > 0.0 {
                    f * (1.0 + rel * normal.sample(&mut rng))
                } else {
                    f
                };
                pts.theta_i_deg.push(ti);
                pts.phi_i_deg.push(pi);
                pts.theta_r_deg.push(tr);
                pts.phi_r_deg.push(pr);
                pts.lambda_nm.push(lambda);
                pts.polarization.push(pol);
                pts.brdf.push(y);
                pts.sigma.push((rel > 0.0).then_some(rel * f));
            }
        }
    }
    if rel == 0.0 {
        pts.sigma.clear();
    }
    pts
}

fn in_plane_grid() -> Vec<(f64, f64, f64, f64)> {
    let mut g = Vec::new();
    for ti in [10.0, 30.0, 50.0, 70.0] {
        for k in 0..=40 {
            let tr = -80.0 + 4.0 * k as f64;
            if (tr + ti).abs() > 1e-9 {
                g.push((ti, 0.0, tr, 180.0));
            }
        }
    }
    g
}

fn out_of_plane_grid() -> Vec<(f64, f64, f64, f64)> {
    let mut g = Vec::new();
    for ti in [10.0f64, 35.0, 60.0] {
        for tr in [5.0f64, 20.0, 35.0, 50.0, 65.0, 80.0] {
            for k in 0..12 {
                let pr = 30.0 * k as f64;
                if !(pr == 0.0 && (tr - ti).abs() < 1e-9) {
                    g.push((ti, 0.0, tr, pr));
                }
            }
        }
    }
    g
}

fn spec() -> ModelSpec {
    ModelSpec::paper(Distribution::Beckmann)
}

/// The material fit of `pts` with the physical sharing and the default configuration.
fn fit_physical(pts: &MaterialPoints) -> specula_analysis::MaterialFit {
    let s = spec();
    fit_material(
        pts,
        &s,
        &MaterialSharing::physical(&s),
        &FitConfig::default(),
    )
    .unwrap()
}

/// Every shared and per-band parameter against the truth: |fit − true| ≤ tol(fit's σ).
fn check(pts: &MaterialPoints, tol: impl Fn(f64, Option<f64>) -> f64) {
    let fit = fit_physical(pts);
    assert_eq!(fit.bands.len(), 3);
    let (m, m_se) = fit.param("m").unwrap();
    assert!(
        (m - M_TRUE).abs() <= tol(M_TRUE, m_se),
        "m {m} ± {m_se:?} vs {M_TRUE}"
    );
    for &(lambda, n, rd, rs) in &BANDS {
        for (name, v) in [("n", n), ("rho_d", rd), ("rho_s", rs)] {
            let (got, se) = fit.param(&fit.param_name(name, lambda)).unwrap();
            assert!(
                (got - v).abs() <= tol(v, se),
                "{name} at {lambda} nm: {got} ± {se:?} vs {v}"
            );
        }
    }
    // The residual tables cover every θi and λ and count every point.
    assert_eq!(fit.per_lambda.len(), 3);
    assert_eq!(
        fit.per_theta_i.iter().map(|s| s.n).sum::<usize>(),
        fit.n_used
    );
}

#[test]
fn exact_in_plane_recovers_shared_m_and_band_parameters() {
    check(&synthetic(&in_plane_grid(), 0.0, 0), |v, _| 1e-6 * v);
}

#[test]
fn exact_out_of_plane_recovers_shared_m_and_band_parameters() {
    let pts = synthetic(&out_of_plane_grid(), 0.0, 0);
    // Most of these points are out of the plane of incidence: a curve fit excludes them.
    let oop = pts
        .phi_r_deg
        .iter()
        .filter(|p| (**p - 180.0).abs() > 1e-9 && **p != 0.0)
        .count();
    assert!(oop * 10 > pts.len() * 8);
    check(&pts, |v, _| 1e-6 * v);
}

/// A hemisphere grid of 13,915 geometries: 83,490 points over the bands and analyzers, more
/// than the starts run on (65,536), so the starts run on every second point and their
/// optimum is polished on all of them.
fn dense_grid() -> Vec<(f64, f64, f64, f64)> {
    let mut g = Vec::new();
    for a in 0..10 {
        let ti = 5.0 + 7.5 * a as f64;
        for b in 0..29 {
            let tr = 2.0 + 3.0 * b as f64;
            for k in 0..48 {
                let pr = 7.5 * k as f64;
                if !(pr == 0.0 && (tr - ti).abs() < 1e-9) {
                    g.push((ti, 0.0, tr, pr));
                }
            }
        }
    }
    g
}

#[test]
fn a_large_set_polished_on_every_point_recovers_the_truth() {
    let pts = synthetic(&dense_grid(), 0.0, 0);
    assert_eq!(pts.len(), 83_490);
    let fit = fit_physical(&pts);
    assert_eq!(fit.n_used, pts.len());
    assert_eq!(fit.start_points, pts.len().div_ceil(2));
    // The reported fit is the polish, on every point.
    assert_eq!(fit.report.n_points, pts.len());
    check(&pts, |v, _| 1e-6 * v);
    // Noisy, y = f·exp(0.02 z) with σ = 0.02·y: Gaussian in the log residuals with weights
    // that do not depend on z, so the whole set's optimum is unbiased and within 3 of its
    // standard errors, which are those of 83,490 points. (Noise f·(1 + 0.02 z) would bias
    // ln y by −σ²/2 = −2·10⁻⁴, and σ = 0.02·f weights by e^{0.04 z}: each a bias of a few
    // of these standard errors.)
    let mut rng = rand_pcg::Pcg64::seed_from_u64(13);
    let normal = Normal::new(0.0, 1.0).unwrap();
    let mut noisy = pts.clone();
    for (y, s) in noisy.brdf.iter_mut().zip(pts.brdf.iter()) {
        *y = s * (0.02f64 * normal.sample(&mut rng)).exp();
    }
    noisy.sigma = noisy.brdf.iter().map(|y| Some(0.02 * y)).collect();
    check(&noisy, |_, se| 3.0 * se.expect("a standard error"));
}

#[test]
fn noisy_fits_cover_the_truth_within_their_uncertainties() {
    for (grid, seed) in [(in_plane_grid(), 7), (out_of_plane_grid(), 11)] {
        let pts = synthetic(&grid, 0.02, seed);
        // Within 3 of the reported standard errors (the errors exist: a weighted fit).
        check(&pts, |_, se| 3.0 * se.expect("a standard error"));
    }
}

#[test]
fn noisy_residuals_per_theta_i_match_the_noise() {
    let pts = synthetic(&in_plane_grid(), 0.02, 3);
    let fit = fit_physical(&pts);
    assert!(fit.weighted);
    assert_eq!(fit.per_theta_i.len(), 4);
    for st in &fit.per_theta_i {
        // ln(1 + 0.02 z) has rms ≈ 0.02; χ²/point ≈ 1 for n ≈ 240.
        assert!((st.rms - 0.02).abs() < 0.004, "{st:?}");
        let chi = st.chi2_per_point.unwrap();
        assert!((chi - 1.0).abs() < 0.3, "{st:?}");
    }
}

/// With a run-shared component (each curve scaled by its own e^(ε z), ε = 1 %), the fit is the
/// generalized least squares: a systematic part is reported, and the truth is within 3
/// combined standard uncertainties.
#[test]
fn run_shared_component_enters_the_material_fit() {
    let mut pts = synthetic(&in_plane_grid(), 0.01, 21);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let normal = Normal::new(0.0, 1.0).unwrap();
    // One shift per curve (λ, analyzer, θi): the points are in that order, 40 or 41 a curve.
    let mut key = None;
    let mut shift = 1.0f64;
    for i in 0..pts.len() {
        let k = (pts.lambda_nm[i], pts.polarization[i], pts.theta_i_deg[i]);
        if key != Some(k) {
            key = Some(k);
            shift = (0.01f64 * normal.sample(&mut rng)).exp();
        }
        pts.brdf[i] *= shift;
        pts.sigma_run.push(Some(0.01 * pts.brdf[i]));
    }
    let fit = fit_physical(&pts);
    assert!(fit.uncertainty.shared_component);
    assert_eq!(fit.uncertainty.shared_shift.len(), 3 * 2 * 4);
    let u = fit.uncertainty.param("m").unwrap();
    let (m, _) = fit.param("m").unwrap();
    assert!(u.systematic.is_some_and(|v| v > 0.0), "{u:?}");
    assert!((m - M_TRUE).abs() < 3.0 * u.combined.unwrap(), "{m} {u:?}");
    let name = fit.param_name("rho_s", 1550.0);
    let u = fit.uncertainty.param(&name).unwrap();
    let (rs, _) = fit.param(&name).unwrap();
    assert!((rs - 0.9).abs() < 3.0 * u.combined.unwrap(), "{rs} {u:?}");
}

#[test]
fn bad_input_is_a_clear_error() {
    let s = spec();
    let sharing = MaterialSharing::physical(&s);
    let cfg = FitConfig::default();
    // No points.
    let empty = MaterialPoints {
        sample: "x".into(),
        ..MaterialPoints::default()
    };
    let e = fit_material(&empty, &s, &sharing, &cfg).unwrap_err();
    assert!(
        matches!(&e, AnalysisError::InvalidInput(m) if m.contains("no points")),
        "{e}"
    );
    // A band with one point.
    let mut pts = synthetic(&in_plane_grid(), 0.0, 0);
    pts.theta_i_deg.push(30.0);
    pts.phi_i_deg.push(0.0);
    pts.theta_r_deg.push(30.0);
    pts.phi_r_deg.push(180.0);
    pts.lambda_nm.push(2400.0);
    pts.polarization.push(Polarization::S);
    pts.brdf.push(1.0);
    let e = fit_material(&pts, &s, &sharing, &cfg).unwrap_err();
    assert!(
        matches!(&e, AnalysisError::InvalidInput(m) if m.contains("2400 nm has 1 usable point ")),
        "{e}"
    );
    // Columns of different lengths.
    pts.phi_r_deg.pop();
    let e = fit_material(&pts, &s, &sharing, &cfg).unwrap_err();
    assert!(e.to_string().contains("column phi_r_deg"), "{e}");
    // Unknown sharings.
    let e = MaterialSharing::parse(&s, "k=band").unwrap_err();
    assert!(
        e.contains("no parameter \"k\"") && e.contains("rho_d, rho_s, m, n"),
        "{e}"
    );
    let e = MaterialSharing::parse(&s, "m=global").unwrap_err();
    assert!(e.contains("valid: shared, band"), "{e}");
    let e = MaterialSharing::parse(&s, "m").unwrap_err();
    assert!(e.contains("NAME=shared"), "{e}");
    let bad = MaterialSharing {
        per_band: vec!["k".into()],
    };
    let e = fit_material(&synthetic(&in_plane_grid(), 0.0, 0), &s, &bad, &cfg).unwrap_err();
    assert!(e.to_string().contains("\"k\""), "{e}");
}

#[test]
fn sharing_parse_moves_parameters() {
    let s = spec();
    assert_eq!(
        MaterialSharing::physical(&s).per_band,
        ["rho_d", "rho_s", "n"]
    );
    let t = MaterialSharing::parse(&s, "rho_s=shared, m=band").unwrap();
    assert_eq!(t.per_band, ["rho_d", "m", "n"]);
}

/// A shared ρs: the truth has one ρs per band, so a fit that must share it is worse than
/// the physical sharing — the sharing is really applied.
#[test]
fn a_wrong_sharing_fits_worse() {
    let pts = synthetic(&in_plane_grid(), 0.0, 0);
    let s = spec();
    let cfg = FitConfig::default();
    let good = fit_material(&pts, &s, &MaterialSharing::physical(&s), &cfg).unwrap();
    let shared = MaterialSharing::parse(&s, "rho_s=shared").unwrap();
    let bad = fit_material(&pts, &s, &shared, &cfg).unwrap();
    assert!(good.report.sse < 1e-20, "{}", good.report.sse);
    assert!(bad.report.sse > 1e-4, "{}", bad.report.sse);
    assert!(bad.param("rho_s").is_some());
}

/// The demo (Student-t slopes of scale m, Rakić aluminium, a Debye–Waller coherent spike): a
/// microfacet Beckmann material with the Rakić index, on sample 4# (ν = 15, the nearest to
/// Beckmann) at three wavelengths, unweighted log residuals (as the paper's Fig. 5; σ weights
/// let the coherent spike's tightly measured points, which no microfacet lobe has, pull the
/// fit), against the generator's m; and the per-curve comparison reports every θi and a
/// drift of the per-curve m: the smooth sample's spike grows with θi (DW = exp(−(4πσ cos θi/λ)²)
/// falls), and a curve fitted alone narrows its lobe to follow it.
#[test]
fn demo_material_against_the_generator_and_the_curves() {
    use specula_analysis::FresnelSpec;
    use specula_brdf::Normalization;
    let mut cfg = specula_demo::DemoConfig {
        samples: vec![specula_demo::SAMPLES[3]],
        ..Default::default()
    };
    cfg.plan.wavelengths_nm = serde_json::from_str("[1300, 1800, 2300]").unwrap();
    let ds = specula_demo::generate(&cfg).unwrap();
    let spec = ModelSpec::paper(Distribution::Beckmann)
        .with_normalization(Normalization::Microfacet)
        .with_fresnel(FresnelSpec::AluminiumRakic);
    let sharing = MaterialSharing::physical(&spec);
    let cmp = compare_material(
        &ds,
        0,
        &Selection::default(),
        &PointFilter::default(),
        &spec,
        &sharing,
        &FitConfig {
            use_sigma: false,
            ..FitConfig::default()
        },
    )
    .unwrap();
    let m_gen = specula_demo::SAMPLES[3].slope_m;
    let (m, se) = cmp.material.param("m").unwrap();
    eprintln!("{}", cmp.table());
    assert!(se.is_some());
    // Beckmann is not the generator's Student-t (ν = 15): within 15 % of its m.
    assert!(
        (m - m_gen).abs() < 0.15 * m_gen,
        "material m {m} vs {m_gen}"
    );
    assert_eq!(cmp.rows.len(), 15);
    assert!(cmp.rows.iter().all(|r| r.n_curves + r.n_failed == 6));
    // The per-curve m falls with θi (the spike), significantly; the material m sits above
    // every per-curve mean at grazing incidence.
    let d = cmp.drift.unwrap();
    assert!(d.significant && d.slope_per_deg < 0.0, "{d:?}");
    let last = cmp.rows.last().unwrap();
    assert!(last.curve_m_mean.unwrap() < m, "{last:?}");
}

/// A two-lobe mixture (Beckmann + the paper's exponential): both roughnesses shared, the
/// weights and the index per band, recovered exactly.
#[test]
fn exact_two_lobe_material_recovers_both_roughnesses() {
    let s = ModelSpec::paper_mix();
    let mut p = s.template();
    p.rho_d = 0.02;
    p.lobe.rho_s = 0.6;
    p.lobe.m = 0.1;
    let l2 = p.lobe2.as_mut().unwrap();
    l2.rho_s = 0.2;
    l2.m = 0.4;
    p.index = Index::Real(1.8);
    let model = Model::new(p).unwrap();
    let mut pts = MaterialPoints {
        sample: "mix".into(),
        ..MaterialPoints::default()
    };
    for &(ti, pi, tr, pr) in &in_plane_grid() {
        for pol in [Polarization::S, Polarization::P] {
            let g = Geometry::new(ti, pi, tr, pr).unwrap();
            pts.theta_i_deg.push(ti);
            pts.phi_i_deg.push(pi);
            pts.theta_r_deg.push(tr);
            pts.phi_r_deg.push(pr);
            pts.lambda_nm.push(1550.0);
            pts.polarization.push(pol);
            pts.brdf.push(model.eval(&g, 1550.0, pol).unwrap());
        }
    }
    let sharing = MaterialSharing::physical(&s);
    assert_eq!(sharing.per_band, ["rho_d", "rho_s", "rho_s2", "n"]);
    let f = fit_material(&pts, &s, &sharing, &FitConfig::default()).unwrap();
    for (name, v) in [
        ("m", 0.1),
        ("m2", 0.4),
        ("rho_d@1550nm", 0.02),
        ("rho_s@1550nm", 0.6),
        ("rho_s2@1550nm", 0.2),
        ("n@1550nm", 1.8),
    ] {
        let (got, _) = f.param(name).unwrap();
        assert!((got - v).abs() < 1e-6 * v, "{name}: {got} vs {v}");
    }
}

/// A synthetic isotropic model tabulated as a full-hemisphere Zemax table (the way a user
/// brings one from optical design software or a scatterometer), written as text, read back
/// into a dataset and material-fitted: the four parameters (shared m; ρd, ρs, n of the one
/// band) come back to 1e-6 relative. The table's cells are in the specular frame (radial
/// angle × azimuth about the specular direction), so the fitted points are the reader's
/// conversion back to (θr, φr), none of them on a grid the fitter knows.
/// Band 1's truth tabulated as a full-hemisphere Zemax table (θi 10°, 30°, 50°, 70°; 24
/// azimuths × 17 radial angles about the specular direction), each value times `noise()`,
/// written as text and read back: the points and how many the reader's rows lost.
fn zemax_points(mut noise: impl FnMut() -> f64) -> (MaterialPoints, usize) {
    use specula_data::zemax::{BsdfTable, RadialConvention, Symmetry, read_bsdf};
    let lambda = BANDS[1].0;
    let model = truth(1);
    let azimuth: Vec<f64> = (0..24).map(|k| 15.0 * f64::from(k)).collect();
    let radial: Vec<f64> = (0..=16).map(|k| 1.0 + 5.0 * f64::from(k)).collect();
    let table = BsdfTable::from_model(
        lambda,
        &[10.0, 30.0, 50.0, 70.0],
        &azimuth,
        &radial,
        RadialConvention::AngleDeg,
        Symmetry::Asymmetrical,
        |ti, pi, tr, pr| {
            Geometry::new(ti, pi, tr, pr)
                .and_then(|g| model.eval(&g, lambda, Polarization::Unpolarized))
                .map_or(0.0, |f| f * noise())
        },
    );
    let mut text = Vec::new();
    table.write(&mut text).unwrap();
    let ds = read_bsdf(&text[..], "hemisphere", &Default::default())
        .unwrap()
        .dataset;
    MaterialPoints::from_dataset(&ds, 0, &Selection::default(), &PointFilter::default()).unwrap()
}

#[test]
fn a_zemax_hemisphere_of_a_known_model_is_fitted_back_to_its_parameters() {
    let (lambda, n, rd, rs) = BANDS[1];
    let (pts, dropped) = zemax_points(|| 1.0);
    assert_eq!(dropped, 0);
    // Off the plane of incidence for most cells.
    let out_of_plane = (0..pts.len())
        .filter(|&i| {
            let d = (pts.phi_r_deg[i] - pts.phi_i_deg[i]).rem_euclid(180.0);
            d > 1e-6 && d < 180.0 - 1e-6
        })
        .count();
    assert!(
        out_of_plane > pts.len() / 2,
        "{out_of_plane} of {}",
        pts.len()
    );
    let fit = fit_physical(&pts);
    assert_eq!(fit.bands.len(), 1);
    // Every point the reader made is used (the table's cells below the horizon are not
    // points: the reader sets them aside).
    assert_eq!(fit.n_used, pts.len());
    let rel = |got: f64, want: f64| (got - want).abs() / want;
    let (m, _) = fit.param("m").unwrap();
    assert!(rel(m, M_TRUE) <= 1e-6, "m {m}");
    for (name, want) in [("n", n), ("rho_d", rd), ("rho_s", rs)] {
        let (got, _) = fit.param(&fit.param_name(name, lambda)).unwrap();
        assert!(rel(got, want) <= 1e-6, "{name} {got} vs {want}");
    }
}

/// Noise y = f·exp(0.02 z) (Gaussian in the log residuals), one draw per call.
fn log_noise(seed: u64) -> impl FnMut() -> f64 {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let normal = Normal::new(0.0, 1.0).unwrap();
    move || (0.02f64 * normal.sample(&mut rng)).exp()
}

/// The fit's m and band parameters against the truth of band `b`: |fit − true| ≤ tol(true,
/// the fit's standard error).
fn against_band(
    fit: &specula_analysis::MaterialFit,
    b: usize,
    lambda: f64,
    tol: impl Fn(f64, Option<f64>) -> f64,
) {
    let (_, n, rd, rs) = BANDS[b];
    for (name, want) in [
        (String::from("m"), M_TRUE),
        (fit.param_name("n", lambda), n),
        (fit.param_name("rho_d", lambda), rd),
        (fit.param_name("rho_s", lambda), rs),
    ] {
        let (got, se) = fit.param(&name).unwrap();
        assert!(
            (got - want).abs() <= tol(want, se),
            "{name} {got} ± {se:?} vs {want}"
        );
    }
}

/// Within 3 of the reported standard errors (unweighted: the residuals' scatter's).
fn three_se(_: f64, se: Option<f64>) -> f64 {
    3.0 * se.expect("a standard error")
}

/// A known model with 2 % noise tabulated as a full-hemisphere Zemax table, written, read
/// back and material-fitted: the truth within 3 of the reported standard errors.
#[test]
fn a_noisy_zemax_hemisphere_is_fitted_within_its_uncertainties() {
    let lambda = BANDS[1].0;
    let (pts, _) = zemax_points(log_noise(17));
    let fit = fit_physical(&pts);
    assert!(!fit.weighted);
    against_band(&fit, 1, lambda, three_se);
}

/// A known model written as a MERL file (one cell in 40 of the red channel kept: 27,389
/// points above the horizon; 2 % noise;
/// the rest missing), read back and material-fitted from its grid: noise-free, the truth to
/// 1e-6; noisy, within 3 of the reported standard errors.
#[test]
fn a_merl_file_of_a_known_model_is_fitted_back_noise_free_and_noisy() {
    use specula_data::merl::{CHANNEL_LABEL_NM, MerlGrid, read_merl, write_merl};
    let lambda = CHANNEL_LABEL_NM[0];
    let model = truth(0);
    for rel in [0.0, 0.02] {
        let mut noise = log_noise(23);
        let mut k = 0usize;
        let grid = MerlGrid::from_fn(|ch, [ti, pi, tr, pr]| {
            if ch != 0 {
                return None;
            }
            k += 1;
            if k % 40 != 0 {
                return None;
            }
            let f = model
                .eval(
                    &Geometry::new(ti, pi, tr, pr).ok()?,
                    lambda,
                    Polarization::Unpolarized,
                )
                .ok()?;
            Some(if rel > 0.0 { f * noise() } else { f })
        });
        let mut bytes = Vec::new();
        write_merl(&grid, &mut bytes).unwrap();
        let back = read_merl(&bytes, "known.binary").unwrap();
        let (pts, _) =
            MaterialPoints::from_merl(&back, &[0], "known", &PointFilter::default()).unwrap();
        assert!(pts.len() > 25_000, "{} points", pts.len());
        let fit = fit_physical(&pts);
        if rel == 0.0 {
            against_band(&fit, 0, lambda, |v, _| 1e-6 * v);
        } else {
            against_band(&fit, 0, lambda, three_se);
        }
    }
}
