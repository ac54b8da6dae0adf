//! ns per in-plane BRDF evaluation, for each facet distribution (standard normalization,
//! V-cavity, complex Fresnel index of Al at 1.55 µm), plus a few other configurations.

use criterion::{Criterion, criterion_group, criterion_main};
use specula_brdf::{
    Distribution, Geometry, GeometryScan, InPlaneScan, Index, Lobe, Model, ModelParams,
    Normalization, Polarization, Shadowing,
};
use std::hint::black_box;

fn model(distribution: Distribution, shadowing: Shadowing, index: Index) -> Model {
    Model::new(ModelParams {
        rho_d: 0.01,
        lobe: Lobe {
            rho_s: 0.9,
            distribution,
            m: 0.2,
        },
        lobe2: None,
        lobe3: None,
        index,
        shadowing,
        normalization: Normalization::Microfacet,
        coherent: None,
    })
    .expect("valid benchmark model")
}

/// 64 θr values spread over the scan so that branch prediction sees a realistic mix.
fn theta_r_scan() -> Vec<f64> {
    (0..64).map(|i| -80.0 + 2.5 * f64::from(i)).collect()
}

fn bench_in_plane(c: &mut Criterion) {
    let al = Index::Complex {
        n: 1.5399,
        k: 15.368,
    };
    let scan = theta_r_scan();
    let mut group = c.benchmark_group("eval_in_plane");
    for d in Distribution::ALL {
        let m = model(d, Shadowing::VCavity, al);
        group.bench_function(format!("{}/v-cavity/complex", d.name()), |b| {
            let mut i = 0usize;
            b.iter(|| {
                i = (i + 1) & 63;
                m.eval_in_plane(
                    black_box(30.0),
                    black_box(scan[i]),
                    black_box(1550.0),
                    black_box(Polarization::S),
                )
            })
        });
    }
    let m = model(Distribution::Beckmann, Shadowing::SmithBeckmann, al);
    group.bench_function("beckmann/smith-beckmann/complex", |b| {
        let mut i = 0usize;
        b.iter(|| {
            i = (i + 1) & 63;
            m.eval_in_plane(black_box(30.0), black_box(scan[i]), 1550.0, Polarization::S)
        })
    });
    let m = model(
        Distribution::Beckmann,
        Shadowing::VCavity,
        Index::AluminiumRakic,
    );
    group.bench_function("beckmann/v-cavity/al-rakic-table", |b| {
        let mut i = 0usize;
        b.iter(|| {
            i = (i + 1) & 63;
            m.eval_in_plane(black_box(30.0), black_box(scan[i]), 1550.0, Polarization::S)
        })
    });
    let m = Model::beckmann(0.01, 0.9, 0.2, 1.6).expect("valid");
    group.bench_function("paper-beckmann (Eq. 2, real n)", |b| {
        let mut i = 0usize;
        b.iter(|| {
            i = (i + 1) & 63;
            m.eval_in_plane(black_box(30.0), black_box(scan[i]), 1550.0, Polarization::S)
        })
    });
    group.finish();

    // A whole 64-point θr scan (the fitter's access pattern); time per point = time / 64.
    let mut group = c.benchmark_group("eval_in_plane_scan_64_points");
    group.throughput(criterion::Throughput::Elements(64));
    for (name, index) in [("complex", al), ("al-rakic-table", Index::AluminiumRakic)] {
        let m = model(Distribution::Beckmann, Shadowing::VCavity, index);
        let mut out = vec![0.0; scan.len()];
        group.bench_function(format!("beckmann/v-cavity/{name}"), |b| {
            b.iter(|| {
                m.eval_in_plane_scan(black_box(30.0), &scan, 1550.0, Polarization::S, &mut out)
            })
        });
    }
    group.finish();

    // A scan with the angles computed once (`InPlaneScan`, as a fit uses it), values alone
    // and with the analytic gradient (ρd, ρs, m, n, k), against the gradient with the angles
    // computed per call. Shifted by 1.25° to miss θr = −30°, where Eq. (2) is singular.
    let mut group = c.benchmark_group("eval_scan_64_points");
    group.throughput(criterion::Throughput::Elements(64));
    let scan: Vec<f64> = scan.iter().map(|t| t + 1.25).collect();
    let prepared = InPlaneScan::new(30.0, &scan).expect("valid angles");
    for (name, m) in [
        (
            "complex",
            model(Distribution::Beckmann, Shadowing::VCavity, al),
        ),
        (
            "paper-real-n",
            Model::beckmann(0.01, 0.9, 0.2, 1.6).expect("valid"),
        ),
    ] {
        let n = m.params().n_params();
        let (mut out, mut jac) = (vec![0.0; scan.len()], vec![0.0; scan.len() * n]);
        assert!(
            m.eval_scan(&prepared, 1550.0, Polarization::S, &mut out)
                .is_ok()
        );
        group.bench_function(format!("beckmann/{name}/values, angles once"), |b| {
            b.iter(|| m.eval_scan(black_box(&prepared), 1550.0, Polarization::S, &mut out))
        });
        group.bench_function(format!("beckmann/{name}/gradient, angles once"), |b| {
            b.iter(|| {
                m.eval_scan_with_gradient(
                    black_box(&prepared),
                    1550.0,
                    Polarization::S,
                    &mut out,
                    &mut jac,
                )
            })
        });
        group.bench_function(format!("beckmann/{name}/gradient, angles per call"), |b| {
            b.iter(|| {
                m.eval_in_plane_scan_with_gradient(
                    black_box(30.0),
                    &scan,
                    1550.0,
                    Polarization::S,
                    &mut out,
                    &mut jac,
                )
            })
        });
    }
    group.finish();

    let m = model(Distribution::Beckmann, Shadowing::VCavity, al);
    let geoms: Vec<Geometry> = (0..64)
        .map(|i| Geometry::new(30.0, 0.0, 40.0, 100.0 + 2.0 * f64::from(i)).expect("valid"))
        .collect();
    let mut group = c.benchmark_group("out_of_plane");
    group.bench_function("eval S (rotated Jones)", |b| {
        let mut i = 0usize;
        b.iter(|| {
            i = (i + 1) & 63;
            m.eval(black_box(&geoms[i]), 1550.0, Polarization::S)
        })
    });
    group.bench_function("mueller", |b| {
        let mut i = 0usize;
        b.iter(|| {
            i = (i + 1) & 63;
            m.mueller(black_box(&geoms[i]), 1550.0)
        })
    });
    group.finish();

    // A material fit's point set: 4096 hemisphere points (θi, θr, φr spread, each analyzer)
    // prepared once ([`GeometryScan`]), values and values with the gradient (ρd, ρs, m, n,
    // k), against `eval` point by point. Per point: the time / 4096.
    let geoms: Vec<Geometry> = (0..4096)
        .map(|i| {
            let f = f64::from(i);
            Geometry::new(
                1.0 + (f * 0.37) % 80.0,
                0.0,
                1.0 + (f * 1.13) % 84.0,
                (f * 7.31) % 360.0,
            )
            .expect("valid")
        })
        .collect();
    let pols: Vec<Polarization> = (0..4096).map(|i| Polarization::ALL[i % 3]).collect();
    let set = GeometryScan::new(&geoms, &pols).expect("valid");
    let mut group = c.benchmark_group("eval_points_4096");
    group.throughput(criterion::Throughput::Elements(4096));
    for (name, m) in [
        (
            "complex",
            model(
                Distribution::Beckmann,
                Shadowing::VCavity,
                Index::Complex { n: 1.5, k: 12.0 },
            ),
        ),
        (
            "real-n",
            model(Distribution::Beckmann, Shadowing::VCavity, Index::Real(1.6)),
        ),
    ] {
        let n = m.params().n_params();
        let (mut out, mut jac) = (vec![0.0; geoms.len()], vec![0.0; geoms.len() * n]);
        group.bench_function(format!("beckmann/{name}/eval per point"), |b| {
            b.iter(|| {
                for ((g, p), o) in geoms.iter().zip(&pols).zip(out.iter_mut()) {
                    *o = m.eval(black_box(g), 1550.0, *p).unwrap_or(f64::NAN);
                }
            })
        });
        group.bench_function(format!("beckmann/{name}/values"), |b| {
            b.iter(|| m.eval_points(black_box(&set), 1550.0, &mut out))
        });
        group.bench_function(format!("beckmann/{name}/gradient"), |b| {
            b.iter(|| m.eval_points_with_gradient(black_box(&set), 1550.0, &mut out, &mut jac))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_in_plane);
criterion_main!(benches);
