//! The cost of the instrument's response per measured point (issue #19 item 3): one curve of
//! 100 θr at θi = 30°, the model's point values (`Model::eval_scan`) against its average over
//! the aperture (3 × 8 = 24 nodes) and over beam × aperture (24 × 24 = 576 nodes), for an
//! analyzer (the Mueller column per node) and without one.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use specula_brdf::{
    Distribution, InPlaneScan, Model, ModelParams, Normalization, Polarization, Response,
    ResponseSpec,
};

fn bench(c: &mut Criterion) {
    let model = Model::new(ModelParams {
        normalization: Normalization::Microfacet,
        ..ModelParams::paper(Distribution::Beckmann, 0.01, 0.9, 0.05, 1.5)
    })
    .unwrap();
    let theta_r: Vec<f64> = (0..100).map(|i| -60.0 + 1.4 * f64::from(i)).collect();
    let n = theta_r.len() as u64;
    let point = InPlaneScan::new(30.0, &theta_r).unwrap();
    let spec = ResponseSpec {
        omega_r_sr: 1e-3,
        beam_divergence_deg: 0.0,
        radial_nodes: 3,
        azimuthal_nodes: 8,
    };
    let aperture = Response::new(spec)
        .unwrap()
        .in_plane_scan(30.0, &theta_r)
        .unwrap();
    let both = Response::new(ResponseSpec {
        beam_divergence_deg: 0.3,
        ..spec
    })
    .unwrap()
    .in_plane_scan(30.0, &theta_r)
    .unwrap();
    let mut out = vec![0.0; theta_r.len()];
    let mut group = c.benchmark_group("response");
    group.throughput(Throughput::Elements(n));
    group.sample_size(20);
    for pol in [Polarization::S, Polarization::Unpolarized] {
        let name = pol.name();
        group.bench_function(format!("point_{name}"), |b| {
            b.iter(|| model.eval_scan(&point, 1550.0, pol, &mut out).unwrap())
        });
        group.bench_function(format!("aperture_24_{name}"), |b| {
            b.iter(|| aperture.eval(&model, 1550.0, pol, &mut out).unwrap())
        });
        group.bench_function(format!("beam_aperture_576_{name}"), |b| {
            b.iter(|| both.eval(&model, 1550.0, pol, &mut out).unwrap())
        });
        // The nodes as a point set read through the analyzer (what a fit evaluates).
        let set = both.points(pol).unwrap();
        group.bench_function(format!("beam_aperture_576_{name}_point_set"), |b| {
            b.iter(|| set.eval(&model, 1550.0, &mut out).unwrap())
        });
        let mut jac = vec![0.0; theta_r.len() * model.params().n_params()];
        group.bench_function(
            format!("beam_aperture_576_{name}_point_set_gradient"),
            |b| {
                b.iter(|| {
                    set.eval_with_gradient(&model, 1550.0, &mut out, &mut jac)
                        .unwrap()
                })
            },
        );
    }
    group.bench_function("nodes_once_per_curve_24", |b| {
        b.iter(|| {
            Response::new(spec)
                .unwrap()
                .in_plane_scan(30.0, &theta_r)
                .unwrap()
                .len()
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
