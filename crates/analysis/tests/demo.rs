//! The model comparison on the demo dataset (a Student-t-slope generator with a coherent
//! spike, none of the fitted families). The test asserts that the comparison runs and
//! names a winner per sample; it does not assert which (the answer is the data's, and is
//! printed for the report).

use specula_analysis::{
    BatchControl, Differences, FitConfig, FresnelSpec, ModelSpec, compare, curves, fit_curve,
    fit_joint, pair_sp,
};
use specula_brdf::Polarization;
use specula_data::Selection;
use specula_demo::{DemoConfig, generate};

fn demo_curves(lambdas: &[f64]) -> Vec<specula_analysis::CurveData> {
    let ds = generate(&DemoConfig::default()).expect("demo dataset");
    lambdas
        .iter()
        .flat_map(|&l| {
            curves(
                &ds,
                &Selection {
                    theta_i_deg: Some(30.0),
                    lambda_nm: Some(l),
                    ..Selection::default()
                },
            )
        })
        .collect()
}

#[test]
fn compare_on_the_demo_data_reports_a_best_model_per_sample() {
    let curves = demo_curves(&[1300.0, 1550.0, 2000.0, 2350.0]);
    assert_eq!(curves.len(), 4 * 2 * 4);
    let mut specs = ModelSpec::paper_pair().to_vec();
    specs.push(ModelSpec::paper_mix());
    let cmp = compare(
        &curves,
        &specs,
        &FitConfig::default(),
        &BatchControl::none(),
    );
    println!(
        "demo data, θi = 30°, λ = 1300, 1550, 2000, 2350 nm:\n{}",
        cmp.table()
    );
    for c in cmp.curves.iter().take(8) {
        for o in &c.outcomes {
            println!(
                "{} {:<26} SSE {:>10.4e} AIC {:>9.2} n={} {}",
                c.id,
                o.model,
                o.sse.unwrap_or(f64::NAN),
                o.aic.unwrap_or(f64::NAN),
                o.n_used,
                o.error.as_deref().unwrap_or("")
            );
        }
    }
    assert_eq!(cmp.samples.len(), 4);
    for s in &cmp.samples {
        assert!(s.best_sse.is_some(), "{}: no winner", s.sample);
        assert!(s.best_aic.is_some() && s.best_bic.is_some());
    }
    assert_eq!(cmp.groups.len(), 8);
    assert_eq!(cmp.n_done, cmp.n_total);
    // Every demo curve has the retro-reflection point θr = −30° on its grid: excluded and
    // counted for the paper's normalization.
    let fit = fit_curve(&curves[0], &specs[0], &FitConfig::default()).unwrap();
    assert_eq!(fit.excluded.undefined_geometry, 1);
    assert_eq!(fit.n_used + 1, curves[0].len());
    assert!(fit.weighted);
}

#[test]
fn joint_sp_fit_runs_on_the_demo_data() {
    let curves = demo_curves(&[1550.0]);
    let groups = pair_sp(&curves);
    assert_eq!(groups.len(), 4);
    let spec = ModelSpec::paper(specula_brdf::Distribution::Beckmann)
        .with_normalization(specula_brdf::Normalization::Microfacet)
        .with_fresnel(specula_analysis::FresnelSpec::ComplexNk);
    for g in &groups {
        assert_eq!(g[0].id.polarization, Polarization::S);
        match fit_joint(g, &spec, &FitConfig::default()) {
            Ok(f) => println!(
                "{}: joint s+p m = {:.4}, index {:?}, SSE {:.4e}",
                g[0].id.sample, f.params.lobe.m, f.params.index, f.report.sse
            ),
            Err(e) => println!("{}: joint s+p fit failed: {e}", g[0].id.sample),
        }
    }
}

/// The analytic Jacobian (the default) and the finite-difference one reach the same fits:
/// two independent derivatives of one objective, so the same SSE to the solver's tolerance
/// (ftol = 1e-8) and the same winner per sample — for the paper's models, the two-lobe mix
/// and a complex index with the standard normalization (every parameter kind but the rms
/// height, which the brdf crate's gradient tests cover).
#[test]
fn analytic_and_finite_difference_jacobians_reach_the_same_fits() {
    let curves = demo_curves(&[1250.0, 1800.0]);
    let mut specs = ModelSpec::paper_pair().to_vec();
    specs.push(ModelSpec::paper_mix());
    specs.push(
        ModelSpec::paper(specula_brdf::Distribution::Ggx)
            .with_normalization(specula_brdf::Normalization::Microfacet)
            .with_fresnel(FresnelSpec::ComplexNk),
    );
    let analytic = compare(
        &curves,
        &specs,
        &FitConfig::default(),
        &BatchControl::none(),
    );
    let central = FitConfig {
        differences: Differences::Central,
        ..FitConfig::default()
    };
    let fd = compare(&curves, &specs, &central, &BatchControl::none());
    let mut compared = 0;
    for (a, c) in analytic.curves.iter().zip(&fd.curves) {
        for (x, y) in a.outcomes.iter().zip(&c.outcomes) {
            match (x.sse, y.sse) {
                (Some(s1), Some(s2)) => {
                    // n + ik of a metal is weakly determined by one curve (a long flat valley
                    // of the SSE), where ftol = 1e-8 stops the two a little apart.
                    let tol = if x.model.contains("/nk") { 1e-5 } else { 1e-6 };
                    assert!(
                        (s1 - s2).abs() <= tol * s2,
                        "{} {}: SSE {s1} (analytic) vs {s2} (central)",
                        a.id,
                        x.model
                    );
                    compared += 1;
                }
                (s1, s2) => assert_eq!(
                    s1.is_some(),
                    s2.is_some(),
                    "{} {}: {:?} vs {:?}",
                    a.id,
                    x.model,
                    x.error,
                    y.error
                ),
            }
        }
    }
    assert!(compared >= 14 * specs.len(), "{compared}");
    for (a, c) in analytic.samples.iter().zip(&fd.samples) {
        assert_eq!(
            (&a.best_sse, &a.best_aic),
            (&c.best_sse, &c.best_aic),
            "{}",
            a.sample
        );
    }
}
