//! Generating the full demo dataset (4 samples × 2 polarizations × 241 λ ×
//! 1493 θr/θi pairs ≈ 2.9 M points). Target: under 1 s natively.

use criterion::{Criterion, criterion_group, criterion_main};
use specula_demo::{DemoConfig, generate};

fn bench(c: &mut Criterion) {
    let config = DemoConfig::default();
    let mut group = c.benchmark_group("demo");
    group.sample_size(10);
    group.bench_function("generate_full", |b| {
        b.iter(|| generate(&config).unwrap().len())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
