//! The reported standard errors and correlations are those of the least-squares problem in
//! the parameters themselves, whatever variables the solver iterated on (the bounds'
//! transforms, the lobe weights measured against F(0°) when n is free): checked against
//! C = s²(JᵀJ)⁻¹ with J = ∂ ln f/∂p by central differences of specula-brdf's model at the
//! fitted parameters, s² = SSE/(N − k) (an unweighted fit in log space).

use rand::SeedableRng;
use rand_distr::{Distribution as _, StandardNormal};
use rand_pcg::Pcg64Mcg;

use specula_analysis::{
    CurveData, CurveFit, CurveId, FitConfig, FresnelSpec, ModelSpec, Search, fit_curve,
};
use specula_brdf::{Distribution, Index, Model, ModelParams, Polarization};

const THETA_I_DEG: f64 = 30.0;
const LAMBDA_NM: f64 = 1550.0;

fn theta_r_grid() -> Vec<f64> {
    let mut v: Vec<f64> = (-43..=43).map(|i| 2.0 * i as f64).collect();
    v.extend((-10..=10).map(|i| THETA_I_DEG + i as f64 + 0.5));
    // Not the retro-reflection direction, where the paper's normalization is undefined.
    v.retain(|t| (t + THETA_I_DEG).abs() > 0.5);
    v.sort_by(f64::total_cmp);
    v
}

fn ln_model(p: &ModelParams, theta_r: &[f64]) -> Vec<f64> {
    let model = Model::new(*p).unwrap();
    theta_r
        .iter()
        .map(|&t| {
            model
                .eval_in_plane(THETA_I_DEG, t, LAMBDA_NM, Polarization::S)
                .unwrap()
                .ln()
        })
        .collect()
}

/// A curve of `truth` with 5 % multiplicative noise (fixed seed).
fn noisy_curve(truth: &ModelParams, seed: u64) -> CurveData {
    let tr = theta_r_grid();
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let f: Vec<f64> = ln_model(truth, &tr)
        .iter()
        .map(|l| {
            let z: f64 = StandardNormal.sample(&mut rng);
            l.exp() * (1.0 + 0.05 * z)
        })
        .collect();
    let id = CurveId {
        sample: "covariance".into(),
        polarization: Polarization::S,
        lambda_nm: LAMBDA_NM,
        theta_i_deg: THETA_I_DEG,
    };
    CurveData::new(id, tr, f, vec![]).unwrap()
}

/// Inverse of a small symmetric positive-definite matrix (Gauss–Jordan, partial pivoting).
fn inverse(a: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let k = a.len();
    let mut m: Vec<Vec<f64>> = a
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let mut r = r.clone();
            r.extend((0..k).map(|j| f64::from(u8::from(i == j))));
            r
        })
        .collect();
    for c in 0..k {
        let piv = (c..k)
            .max_by(|&x, &y| m[x][c].abs().total_cmp(&m[y][c].abs()))
            .unwrap();
        m.swap(c, piv);
        let d = m[c][c];
        m[c].iter_mut().for_each(|v| *v /= d);
        for r in 0..k {
            if r != c {
                let f = m[r][c];
                let row_c = m[c].clone();
                m[r].iter_mut().zip(&row_c).for_each(|(v, x)| *v -= f * x);
            }
        }
    }
    m.into_iter().map(|r| r[k..].to_vec()).collect()
}

/// The independent covariance of the fit's free parameters at its optimum.
fn reference_covariance(fit: &CurveFit, curve: &CurveData) -> (Vec<String>, Vec<Vec<f64>>) {
    let names = fit.params.param_names();
    let p = fit.params.params();
    let free: Vec<usize> = (0..p.len())
        .filter(|&j| !fit.report.param(names[j]).unwrap().fixed)
        .collect();
    let tr = &curve.theta_r_deg;
    let ln_y: Vec<f64> = curve.brdf.iter().map(|y| y.ln()).collect();
    let cols: Vec<Vec<f64>> = free
        .iter()
        .map(|&j| {
            let h = 1e-6 * p[j].abs().max(1e-3);
            let at = |x: f64| {
                let mut q = p.clone();
                q[j] = x;
                ln_model(&fit.params.with_params(&q).unwrap(), tr)
            };
            let (a, b) = (at(p[j] + h), at(p[j] - h));
            a.iter().zip(&b).map(|(a, b)| (a - b) / (2.0 * h)).collect()
        })
        .collect();
    let sse: f64 = ln_model(&fit.params, tr)
        .iter()
        .zip(&ln_y)
        .map(|(f, y)| (f - y) * (f - y))
        .sum();
    let s2 = sse / (tr.len() - free.len()) as f64;
    let jtj: Vec<Vec<f64>> = cols
        .iter()
        .map(|a| {
            cols.iter()
                .map(|b| a.iter().zip(b).map(|(x, y)| x * y).sum())
                .collect()
        })
        .collect();
    let cov = inverse(&jtj)
        .into_iter()
        .map(|r| r.into_iter().map(|v| v * s2).collect())
        .collect();
    (free.iter().map(|&j| names[j].to_string()).collect(), cov)
}

fn check(truth: ModelParams, spec: ModelSpec, seed: u64) {
    let curve = noisy_curve(&truth, seed);
    let cfg = FitConfig {
        use_sigma: false,
        search: Search::default(),
        ..FitConfig::default()
    };
    let fit = fit_curve(&curve, &spec, &cfg).unwrap();
    assert_eq!(fit.n_used, curve.theta_r_deg.len());
    let (names, cov) = reference_covariance(&fit, &curve);
    assert!(names.iter().any(|n| n == "n"), "n is free: {names:?}");
    let got = fit.report.covariance.as_ref().expect("a covariance");
    let corr = fit.report.correlation.as_ref().expect("a correlation");
    assert_eq!(got.len(), names.len());
    for (a, na) in names.iter().enumerate() {
        let se = fit.report.stderr(na).unwrap();
        let want = cov[a][a].sqrt();
        assert!(
            (se / want - 1.0).abs() < 1e-4,
            "{spec:?} {na}: stderr {se}, independent {want}"
        );
        for (b, nb) in names.iter().enumerate() {
            let want_c = cov[a][b] / (cov[a][a] * cov[b][b]).sqrt();
            assert!(
                (corr[a][b] - want_c).abs() < 1e-4,
                "{na}–{nb}: correlation {}, independent {want_c}",
                corr[a][b]
            );
            let want_v = cov[a][b];
            assert!(
                (got[a][b] - want_v).abs() <= 1e-4 * (cov[a][a] * cov[b][b]).sqrt(),
                "{na}–{nb}: covariance {}, independent {want_v}",
                got[a][b]
            );
        }
    }
}

#[test]
fn standard_errors_of_a_real_index_fit_are_those_of_the_parameters() {
    let truth = ModelParams::paper(Distribution::Beckmann, 0.05, 0.8, 0.15, 1.6);
    check(truth, ModelSpec::paper(Distribution::Beckmann), 7);
}

#[test]
fn standard_errors_of_a_complex_index_fit_are_those_of_the_parameters() {
    let mut truth = ModelParams::paper(Distribution::PaperExponential, 0.05, 0.6, 0.25, 1.6);
    truth.index = Index::Complex { n: 1.4, k: 3.0 };
    check(
        truth,
        ModelSpec::paper(Distribution::PaperExponential).with_fresnel(FresnelSpec::ComplexNk),
        11,
    );
}

#[test]
fn standard_errors_of_a_two_lobe_fit_sharing_the_index_are_those_of_the_parameters() {
    let mut truth = ModelParams::paper(Distribution::Beckmann, 0.05, 0.8, 0.1, 1.6);
    truth.lobe2 = Some(specula_brdf::Lobe {
        distribution: Distribution::PaperExponential,
        rho_s: 0.4,
        m: 0.35,
    });
    check(truth, ModelSpec::paper_mix(), 13);
}
