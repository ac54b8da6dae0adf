//! `specula compare` over the demo cube at θi = 30°: 4 samples × 2 analyzers × 241 λ ×
//! 2 distributions (the paper's Beckmann and exponential) = 3856 curve fits, on all cores
//! (the `parallel` feature), with the analytic Jacobian (the default) and with the
//! semi-analytic finite-difference ones. Also one curve fit, and first the work of the
//! default fits (one pass over the 3856 on one thread): starts, iterations and model
//! evaluations per fit for each distribution — counts that do not depend on the load — and
//! the mean time per fit, with `/proc/loadavg`.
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

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

/// Starts, iterations and evaluations per default fit of each distribution, one thread.
fn work(cs: &[CurveData], specs: &[ModelSpec], cfg: &FitConfig) {
    println!("work of the default fits, one thread (load {}):", loadavg());
    for spec in specs {
        let t = std::time::Instant::now();
        let (mut starts, mut iterations, mut evals) = (0, 0, 0);
        for c in cs {
            let f = fit_curve(c, spec, cfg).expect("a fit");
            starts += f.search.starts.len();
            iterations += f.report.n_iterations;
            evals += f.report.n_evals + f.report.n_fd_evals;
        }
        let n = cs.len() as f64;
        println!(
            "  {}: {:.3} ms per fit; per fit {:.2} starts, {:.1} iterations, {:.1} evaluations",
            spec.name(),
            t.elapsed().as_secs_f64() * 1e3 / n,
            starts as f64 / n,
            iterations as f64 / n,
            evals as f64 / n
        );
    }
}

fn bench(c: &mut Criterion) {
    let cs = demo_curves();
    assert_eq!(cs.len(), 4 * 2 * 241);
    let specs = ModelSpec::paper_pair();
    let cfg = FitConfig::default();
    work(&cs, &specs, &cfg);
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
