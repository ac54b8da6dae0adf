//! `specula compare` over the demo cube at θi = 30°: 4 samples × 2 analyzers × 241 λ ×
//! 2 distributions (the paper's Beckmann and exponential) = 3856 curve fits, on all cores
//! (the `parallel` feature), with the analytic Jacobian (the default) and with the
//! semi-analytic finite-difference ones. Also one curve fit.
//!
//! Run: `cargo bench -p specula-analysis --bench compare`.

use criterion::{Criterion, criterion_group, criterion_main};
use specula_analysis::{
    BatchControl, CurveData, Differences, FitConfig, ModelSpec, compare, curves, fit_curve,
};
use specula_data::Selection;

fn demo_curves() -> Vec<CurveData> {
    let ds = specula_demo::generate(&specula_demo::DemoConfig::default()).expect("demo");
    curves(
        &ds,
        &Selection {
            theta_i_deg: Some(30.0),
            ..Selection::default()
        },
    )
}

fn bench(c: &mut Criterion) {
    let cs = demo_curves();
    assert_eq!(cs.len(), 4 * 2 * 241);
    let specs = ModelSpec::paper_pair();
    let cfg = FitConfig::default();
    let unweighted = FitConfig {
        use_sigma: false,
        ..FitConfig::default()
    };
    let central = FitConfig {
        differences: Differences::Central,
        ..FitConfig::default()
    };
    let forward = FitConfig {
        differences: Differences::Forward,
        ..FitConfig::default()
    };
    let mut g = c.benchmark_group("compare demo θi=30°");
    g.sample_size(10);
    g.bench_function("3856 fits, σ-weighted (default: analytic Jacobian)", |b| {
        b.iter(|| compare(&cs, &specs, &cfg, &BatchControl::none()))
    });
    g.bench_function("3856 fits, central differences", |b| {
        b.iter(|| compare(&cs, &specs, &central, &BatchControl::none()))
    });
    g.bench_function("3856 fits, unweighted", |b| {
        b.iter(|| compare(&cs, &specs, &unweighted, &BatchControl::none()))
    });
    g.bench_function("3856 fits, forward differences", |b| {
        b.iter(|| compare(&cs, &specs, &forward, &BatchControl::none()))
    });
    g.finish();
    let mut g = c.benchmark_group("one curve");
    let curve = &cs[cs.len() / 2];
    for spec in &specs {
        g.bench_function(format!("{} {}", spec.name(), curve.id), |b| {
            b.iter(|| fit_curve(curve, spec, &cfg))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
