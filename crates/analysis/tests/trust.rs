//! Fits a scientist can trust by default: each failure mode a new user met on real curves
//! (issue #14), on a curve that reproduces it — the demo dataset (Student-t facet slopes and a
//! coherent spike: none of the fitted families, as with measured data) or the fit-trust
//! corpus (`common/corpus.rs`) — asserted against what is known independently of the fit:
//! the generator's parameters, the curve's construction, the documented report rules.

mod common;

use common::corpus::{CorpusCurve, corpus};
use specula_analysis::{
    AGREE_RTOL, CurveData, CurveId, FitConfig, FresnelSpec, ModelSpec, Search, StartOrigin,
    WarningKind, curves, f0_of, fit_curve,
};
use specula_brdf::{Distribution, Index, Lobe, Model, ModelParams, Polarization};
use specula_data::Selection;

fn unweighted() -> FitConfig {
    FitConfig {
        use_sigma: false,
        ..FitConfig::default()
    }
}

/// One curve of the demo dataset (generated once for all tests).
fn demo_curve(sample: &str, pol: Polarization, lambda: f64, theta_i: f64) -> CurveData {
    static DEMO: std::sync::OnceLock<specula_data::Dataset> = std::sync::OnceLock::new();
    let ds = DEMO.get_or_init(|| {
        specula_demo::generate(&specula_demo::DemoConfig::default()).expect("demo dataset")
    });
    let cs: Vec<CurveData> = curves(
        ds,
        &Selection {
            polarization: Some(pol),
            lambda_nm: Some(lambda),
            theta_i_deg: Some(theta_i),
            ..Selection::default()
        },
    )
    .into_iter()
    .filter(|c| c.id.sample == sample)
    .collect();
    assert_eq!(cs.len(), 1);
    cs.into_iter().next().unwrap()
}

fn corpus_curve(name: &str) -> CorpusCurve {
    corpus()
        .into_iter()
        .find(|c| c.name == name)
        .unwrap_or_else(|| panic!("no corpus curve {name}"))
}

/// The demo's sample 2# has ρd = 0.015 (specula-demo's SAMPLES).
fn demo_rho_d(sample: &str) -> f64 {
    specula_demo::SAMPLES
        .iter()
        .find(|s| s.id == sample)
        .unwrap()
        .rho_d
}

#[test]
fn a_default_fit_does_not_collapse_onto_a_lambertian() {
    // From the estimate alone this curve ended at ρd ≈ 1e-19 and m = 0.005 (both on their
    // bounds): a lobe pinned to the narrowest roughness, the diffuse floor lost.
    let c = demo_curve("2#", Polarization::P, 1550.0, 70.0);
    let fit = fit_curve(
        &c,
        &ModelSpec::paper(Distribution::PaperExponential),
        &unweighted(),
    )
    .unwrap();
    // The sample has ρd = 0.015; the model is not the generator's, so the fit need not find
    // it, but it must not lose it: ρd stays a diffuse floor, m comes off its bound.
    let rho_d = fit.params.rho_d;
    assert!(rho_d > 0.1 * demo_rho_d("2#"), "ρd = {rho_d}");
    let m = fit.report.param("m").unwrap();
    assert!(!m.at_bound && m.value > 0.0055, "{m:?}");
    // And it is the global minimum: a 256-start search finds nothing lower.
    let wide = FitConfig {
        search: Search::with_starts(256),
        ..unweighted()
    };
    let best = fit_curve(&c, &ModelSpec::paper(Distribution::PaperExponential), &wide).unwrap();
    assert!(
        fit.sse() <= best.sse() * 1.005,
        "{} vs {}",
        fit.sse(),
        best.sse()
    );
    // Counts are totals over the search, not the last refit's.
    assert!(fit.report.n_iterations >= fit.search.starts.len());
}

#[test]
fn a_collapsed_lobe_is_reported_with_the_point_reached() {
    // A Lambertian surface measured with 2 % noise: a lobe has nothing to describe. Before,
    // the refit after ρs → 0 ended with a singular Jacobian (m undetermined) and no result.
    let rho_d = 0.05;
    let theta_r: Vec<f64> = (-80..=80).map(f64::from).collect();
    let mut s = 0x1234_5678_u64;
    let brdf: Vec<f64> = theta_r
        .iter()
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (s >> 11) as f64 / (1u64 << 53) as f64;
            rho_d / std::f64::consts::PI * (1.0 + 0.02 * (2.0 * u - 1.0))
        })
        .collect();
    let id = CurveId {
        sample: "lambertian".into(),
        polarization: Polarization::S,
        lambda_nm: 1550.0,
        theta_i_deg: 30.0,
    };
    let c = CurveData::new(id, theta_r, brdf, vec![]).unwrap();
    let fit = fit_curve(&c, &ModelSpec::paper(Distribution::Beckmann), &unweighted()).unwrap();
    assert!(
        (fit.params.rho_d - rho_d).abs() < 0.01 * rho_d,
        "ρd = {}",
        fit.params.rho_d
    );
    let w = fit
        .warnings
        .iter()
        .find(|w| w.kind == WarningKind::LobeCollapsed)
        .unwrap_or_else(|| {
            panic!(
                "a collapsed lobe is reported: {:?} {:?}",
                fit.params, fit.warnings
            )
        });
    assert!(w.params.contains(&"m".to_string()), "{w:?}");
    // Uniform noise of ±2 %: the SSE of the logs is about N·(0.02²/3).
    assert!(fit.sse() < 161.0 * 0.02 * 0.02, "SSE {}", fit.sse());
}

#[test]
fn parameters_on_their_bounds_are_held_as_the_docs_say() {
    // Weighted, this curve drives n onto its upper bound 20. docs/cli.md: a parameter on its
    // bound is `fixed` with `at_bound`, has no standard error and is not counted free.
    let c = demo_curve("2#", Polarization::P, 1550.0, 30.0);
    let fit = fit_curve(
        &c,
        &ModelSpec::paper(Distribution::PaperExponential),
        &FitConfig::default(),
    )
    .unwrap();
    let r = &fit.report;
    assert!(r.params.iter().any(|p| p.at_bound), "{:?}", r.params);
    for p in &r.params {
        if p.at_bound {
            assert!(p.fixed && p.stderr.is_none(), "{p:?}");
        }
    }
    assert_eq!(r.n_free, r.params.iter().filter(|p| !p.fixed).count());
    assert_eq!(
        r.covariance.as_ref().map(Vec::len),
        Some(r.n_free),
        "the covariance is of the free parameters"
    );
    assert!(r.n_iterations > 1, "iterations {}", r.n_iterations);
    assert!(
        fit.warnings.iter().any(|w| w.kind == WarningKind::AtBound),
        "{:?}",
        fit.warnings
    );
}

#[test]
fn more_starts_are_never_worse() {
    // Before, a start whose optimum had a parameter on its bound was dropped as failed, so
    // 2 starts could end worse than 1.
    let c = corpus_curve("mix(paper-exp+ggx) θi=20 m=0.03+0.3 3% noise");
    let single = FitConfig {
        search: Search::single(),
        ..unweighted()
    };
    let first = fit_curve(&c.curve, &c.spec, &single).unwrap().sse();
    let mut last = f64::INFINITY;
    for n in [1, 2, 3, 4, 8, 16] {
        let cfg = FitConfig {
            search: Search::with_starts(n),
            ..unweighted()
        };
        let fit = fit_curve(&c.curve, &c.spec, &cfg).unwrap();
        let sse = fit.sse();
        assert!(
            sse <= first * (1.0 + 1e-12),
            "{n} starts: {sse} > the estimate's {first}"
        );
        assert!(sse <= last * (1.0 + 1e-12), "{n} starts: {sse} > {last}");
        // Never worse than any of its own starts.
        for s in &fit.search.starts {
            if let Some(v) = s.sse {
                assert!(sse <= v, "{n} starts: kept {sse}, a start reached {v}");
            }
        }
        last = sse;
    }
}

#[test]
fn n_plus_ik_is_never_worse_than_real_n() {
    // n + ik contains real n (k = 0); before, this curve fitted 27× worse with it.
    for name in [
        "beckmann θi=10 m=0.4 step 1° 5% noise floor",
        "beckmann θi=78 m=0.12 step 1° 5% noise floor",
        "scatmech-exp θi=78 m=0.03 step 1° 5% noise floor",
    ] {
        let c = corpus_curve(name);
        let n = fit_curve(&c.curve, &c.spec, &unweighted()).unwrap();
        let nk = fit_curve(
            &c.curve,
            &c.spec.with_fresnel(FresnelSpec::ComplexNk),
            &unweighted(),
        )
        .unwrap();
        assert!(
            nk.sse() <= n.sse() * (1.0 + 1e-9),
            "{name}: n + ik {} > n {}",
            nk.sse(),
            n.sse()
        );
        assert!(
            nk.search
                .starts
                .iter()
                .any(|s| matches!(&s.origin, StartOrigin::NestedExact(m) if m == "beckmann" || m == "scatmech-exp")),
            "{name}: the real-n optimum is among the starts"
        );
    }
}

#[test]
fn an_index_near_one_says_only_the_product_is_determined() {
    // A peak narrower than the 0.7° sampling: the fit prefers n → 1 with ρs → 10⁷, where
    // only ρs·F is determined. The warning quotes ρs·F(0°), which matches the truth's.
    let c = corpus_curve("scatmech-exp θi=11.25 sub-sample peak step 0.7°");
    let fit = fit_curve(&c.curve, &c.spec, &unweighted()).unwrap();
    let Index::Real(n) = fit.params.index else {
        panic!("real n")
    };
    assert!(n < 1.05, "n = {n}");
    let w = fit
        .warnings
        .iter()
        .find(|w| w.kind == WarningKind::Index)
        .expect("the index warning");
    assert!(w.params.contains(&"n".to_string()));
    let t = c.truth.unwrap();
    let Index::Real(n0) = t.index else { panic!() };
    let truth = t.lobe.rho_s * f0_of(n0, 0.0);
    let fitted = fit.params.lobe.rho_s * f0_of(n, 0.0);
    assert!(
        (fitted / truth - 1.0).abs() < 0.1,
        "ρs·F0 {fitted} vs {truth}"
    );
}

#[test]
fn a_weighted_fit_far_outside_its_sigma_says_so() {
    // The page's first fit: demo 2#, s, 1550 nm, θi = 30°, Beckmann, weighted by σ. The
    // model cannot describe the coherent spike within the demo's σ: ρd = 13.9, reduced χ² of
    // ~10⁵, and before, not a word.
    let c = demo_curve("2#", Polarization::S, 1550.0, 30.0);
    let spec = ModelSpec::paper(Distribution::Beckmann);
    let fit = fit_curve(&c, &spec, &FitConfig::default()).unwrap();
    assert!(fit.weighted);
    let poor = fit
        .warnings
        .iter()
        .find(|w| w.kind == WarningKind::PoorFit)
        .expect("a poor-fit warning");
    assert!(poor.message.contains("unweighted"), "{}", poor.message);
    // Unweighted, the same curve fits its wings (ρd near the sample's 0.015) and has no σ to
    // be judged against.
    let fit = fit_curve(&c, &spec, &unweighted()).unwrap();
    assert!(!fit.warnings.iter().any(|w| w.kind == WarningKind::PoorFit));
    assert!((fit.params.rho_d / demo_rho_d("2#") - 1.0).abs() < 0.5);
}

/// The noise-free s curve of `truth` at θi = 25°, 1550 nm, θr from −80° to 80° every
/// `step_deg` (θr = −25° left out: the retro-reflection point, where the paper's Eq. (2) is
/// undefined).
fn noise_free_curve(truth: &ModelParams, sample: &str, step_deg: f64) -> CurveData {
    let model = Model::new(*truth).unwrap();
    let steps = (80.0 / step_deg).round() as i32;
    let theta_r: Vec<f64> = (-steps..=steps)
        .map(|t| step_deg * f64::from(t))
        .filter(|&t| t != -25.0)
        .collect();
    let mut brdf = vec![0.0; theta_r.len()];
    model
        .eval_in_plane_scan(25.0, &theta_r, 1550.0, Polarization::S, &mut brdf)
        .unwrap();
    let id = CurveId {
        sample: sample.into(),
        polarization: Polarization::S,
        lambda_nm: 1550.0,
        theta_i_deg: 25.0,
    };
    CurveData::new(id, theta_r, brdf, vec![]).unwrap()
}

#[test]
fn any_two_distributions_make_a_mixture() {
    // Beckmann + GGX, which the CLI could not ask for: a noise-free curve of known
    // parameters is fitted back to them.
    let truth = ModelParams {
        rho_d: 0.02,
        lobe: Lobe {
            rho_s: 0.5,
            distribution: Distribution::Beckmann,
            m: 0.05,
        },
        lobe2: Some(Lobe {
            rho_s: 0.3,
            distribution: Distribution::Ggx,
            m: 0.35,
        }),
        ..ModelParams::paper(Distribution::Beckmann, 0.02, 0.5, 0.05, 1.7)
    };
    let c = noise_free_curve(&truth, "pair", 1.0);
    let spec = ModelSpec::named("beckmann+ggx").unwrap();
    assert_eq!(spec.family_name(), "mix(beckmann+ggx)");
    let fit = fit_curve(&c, &spec, &unweighted()).unwrap();
    let got = fit.params.params();
    for (g, t) in got.iter().zip(truth.params()) {
        assert!(
            (g / t - 1.0).abs() < 1e-5,
            "{got:?} vs {:?}",
            truth.params()
        );
    }
}

#[test]
fn three_distributions_make_a_triple() {
    // Beckmann + GGX + the paper's exponential, narrow to broad: a noise-free curve built
    // from three known lobes is fitted back to them by the default fit.
    let truth = ModelParams {
        rho_d: 0.02,
        lobe: Lobe {
            rho_s: 0.5,
            distribution: Distribution::Beckmann,
            m: 0.04,
        },
        lobe2: Some(Lobe {
            rho_s: 0.25,
            distribution: Distribution::Ggx,
            m: 0.2,
        }),
        lobe3: Some(Lobe {
            rho_s: 0.15,
            distribution: Distribution::PaperExponential,
            m: 0.8,
        }),
        ..ModelParams::paper(Distribution::Beckmann, 0.02, 0.5, 0.04, 1.7)
    };
    let c = noise_free_curve(&truth, "triple", 0.5);
    let spec = ModelSpec::named("beckmann+ggx+paper-exp").unwrap();
    assert_eq!(spec.family_name(), "mix(beckmann+ggx+paper-exp)");
    let fit = fit_curve(&c, &spec, &unweighted()).unwrap();
    assert_eq!(fit.params.param_names(), truth.param_names());
    let got = fit.params.params();
    for (g, t) in got.iter().zip(truth.params()) {
        assert!(
            (g / t - 1.0).abs() < 1e-5,
            "{got:?} vs {:?}\n{:?}",
            truth.params(),
            fit.search
        );
    }
}

#[test]
fn the_default_bounds_keep_the_diffuse_albedo_physical() {
    // The page's first fit (demo 2#, s, 1550 nm, θi = 30°, Beckmann, weighted by σ) returned
    // ρd = 13.9: a Lambertian albedo of 13.9 (∫ ρd/π cos θ dω = ρd ≤ 1, Nicodemus 1977).
    let c = demo_curve("2#", Polarization::S, 1550.0, 30.0);
    let spec = ModelSpec::paper(Distribution::Beckmann);
    let fit = fit_curve(&c, &spec, &FitConfig::default()).unwrap();
    assert!(fit.params.rho_d <= 1.0, "ρd = {}", fit.params.rho_d);
    assert!(
        fit.params.lobe.rho_s <= 1000.0,
        "ρs = {}",
        fit.params.lobe.rho_s
    );
    let rho_d = fit
        .report
        .params
        .iter()
        .find(|p| p.name == "rho_d")
        .unwrap();
    assert_eq!(rho_d.max, Some(1.0));
    // On the bound it says so (held there, as docs/cli.md says).
    if rho_d.at_bound {
        assert!(rho_d.fixed && rho_d.stderr.is_none());
        assert!(
            fit.warnings
                .iter()
                .any(|w| w.kind == WarningKind::AtBound && w.params.contains(&"rho_d".into()))
        );
    }
    // Still the poor-fit warning: the bound does not make the model describe the spike.
    assert!(fit.warnings.iter().any(|w| w.kind == WarningKind::PoorFit));
}

#[test]
fn the_f0_scaled_specular_weight_is_reported_with_its_error() {
    // A corpus curve whose n ends near 1 (only ρs·F is determined): the report carries
    // ρs·F(0°) close to the truth's, with a standard error from the covariance that agrees
    // with a first-order propagation by central differences of ρs·F0(n) computed here.
    let c = corpus_curve("scatmech-exp θi=11.25 sub-sample peak step 0.7°");
    let fit = fit_curve(&c.curve, &c.spec, &unweighted()).unwrap();
    let Index::Real(n) = fit.params.index else {
        panic!()
    };
    let d = fit
        .derived
        .iter()
        .find(|d| d.name == "rho_s_f0")
        .expect("rho_s_f0");
    let t = c.truth.unwrap();
    let Index::Real(n0) = t.index else { panic!() };
    let truth = t.lobe.rho_s * f0_of(n0, 0.0);
    assert!(
        (d.value / truth - 1.0).abs() < 0.1,
        "{} vs {truth}",
        d.value
    );
    assert!((d.value - fit.params.lobe.rho_s * f0_of(n, 0.0)).abs() <= 1e-15 * d.value);
    let free: Vec<&str> = fit
        .report
        .params
        .iter()
        .filter(|p| !p.fixed)
        .map(|p| p.name.as_str())
        .collect();
    if let (Some(cov), Some(se)) = (&fit.report.covariance, d.stderr) {
        let rho = fit.params.lobe.rho_s;
        let h = 1e-6 * n;
        let df0_dn = (f0_of(n + h, 0.0) - f0_of(n - h, 0.0)) / (2.0 * h);
        let g: Vec<f64> = free
            .iter()
            .map(|&p| match p {
                "rho_s" => f0_of(n, 0.0),
                "n" => rho * df0_dn,
                _ => 0.0,
            })
            .collect();
        let var: f64 = (0..g.len())
            .flat_map(|i| (0..g.len()).map(move |j| (i, j)))
            .map(|(i, j)| g[i] * g[j] * cov[i][j])
            .sum();
        assert!(
            (se / var.max(0.0).sqrt() - 1.0).abs() < 1e-4,
            "{se} vs {}",
            var.sqrt()
        );
        // Far better determined than ρs itself.
        if let Some(se_rho) = fit
            .report
            .params
            .iter()
            .find(|p| p.name == "rho_s")
            .and_then(|p| p.stderr)
        {
            assert!(
                se / d.value < se_rho / rho,
                "{se} / {} vs {se_rho} / {rho}",
                d.value
            );
        }
    } else {
        panic!("no covariance: {:?}", fit.warnings);
    }
}

#[test]
fn a_bound_the_fit_is_on_its_way_to_is_held_early_and_exactly() {
    // A curve all lobe (ρd = 0) and one all floor but a faint lobe (ρd = 1): the default fit
    // holds ρd on the bound as soon as it approaches it steadily, recovers the truth, and
    // needs fewer iterations than Levenberg–Marquardt run to its own convergence (an
    // evaluation budget of the caller's turns the watch off).
    for (rho_d, rho_s) in [(0.0, 0.5), (1.0, 0.05)] {
        let truth = ModelParams::paper(Distribution::Beckmann, rho_d, rho_s, 0.1, 1.7);
        let c = noise_free_curve(&truth, "bound", 1.0);
        let spec = ModelSpec::paper(Distribution::Beckmann);
        let fit = fit_curve(&c, &spec, &unweighted()).unwrap();
        let d = &fit.report.params[0];
        assert!(d.fixed && d.at_bound && d.value == rho_d, "{d:?}");
        for (got, want) in fit.params.params().iter().zip(truth.params()) {
            assert!(
                (got - want).abs() <= 1e-6 * want.abs().max(1e-3),
                "{got} vs {want}"
            );
        }
        let unwatched = FitConfig {
            options: specula_fit::FitOptions {
                max_evals: Some(100_000),
                ..unweighted().options
            },
            ..unweighted()
        };
        let slow = fit_curve(&c, &spec, &unwatched).unwrap();
        assert!(
            fit.report.n_iterations < slow.report.n_iterations,
            "{} vs {}",
            fit.report.n_iterations,
            slow.report.n_iterations
        );
    }
}

#[test]
fn a_start_that_reaches_the_best_minimum_stops_there() {
    // The default search stops once two starts agree; the second need only reach the
    // first's minimum (SSE within AGREE_RTOL above it, every parameter within 1e-3 of
    // the box), not converge again. Both starts run to convergence end at the same fit.
    for spec in ModelSpec::paper_pair() {
        let c = demo_curve("3#", Polarization::S, 1200.0, 30.0);
        let fit = fit_curve(&c, &spec, &FitConfig::default()).unwrap();
        let s = &fit.search.starts;
        assert_eq!(s.len(), 2, "{s:?}");
        assert_eq!(s[1].outcome, "reached the best start's minimum", "{s:?}");
        let (best, second) = (s[0].sse.unwrap(), s[1].sse.unwrap());
        assert_eq!(fit.search.best, 0);
        assert!(
            second >= best && second <= best * (1.0 + AGREE_RTOL),
            "{s:?}"
        );
        let both = FitConfig {
            search: Search::with_starts(2),
            ..FitConfig::default()
        };
        let full = fit_curve(&c, &spec, &both).unwrap();
        assert!(full.search.starts.iter().all(|s| s.outcome == "converged"));
        assert!((fit.sse() - full.sse()).abs() <= 1e-6 * full.sse());
        assert!(
            fit.report.n_iterations < full.report.n_iterations,
            "{} vs {}",
            fit.report.n_iterations,
            full.report.n_iterations
        );
    }
}
