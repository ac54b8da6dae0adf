//! The model comparison on the demo dataset (a Student-t-slope generator with a coherent
//! spike, none of the fitted families). The test asserts that the comparison runs and
//! names a winner per sample; it does not assert which (the answer is the data's, and is
//! printed for the report).

use specula_analysis::{
    BatchControl, FitConfig, ModelSpec, compare, curves, fit_curve, fit_joint, pair_sp,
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
