//! Material-fit timings (BENCHMARKS.md, "Material fits"): `cargo bench -p specula-analysis
//! --bench material` (plain timing, no criterion: one fit of a million points is seconds).
//!
//! * `synthetic-1.4M`: a MERL-sized point set of one channel — an exact microfacet Beckmann
//!   model with a complex index (5 parameters: ρd, ρs, m, n, k) on 1.4 M hemisphere points
//!   (θi 1°–80°, θr 1°–85°, φr 0°–358°) — fitted from the screen.
//! * `demo-cube-4#`: the demo's whole cube of sample 4# (241 λ × 15 θi × s, p), Rakić index,
//!   ρd and ρs shared as well (3 parameters; the per-band default would be 483).
//! * `demo-3-bands`: sample 4# at three wavelengths with the default sharing (7 parameters).
//!
//! * `merl`, with `MATERIAL_MERL=FILE.binary`: every valid cell of the file's green channel at
//!   its node directions (the points of `specula fit --material FILE --merl-channel green`),
//!   the paper's Beckmann with a real index, unweighted; the file's reading and its rows are
//!   timed apart from the fit.
//!
//! `MATERIAL_BENCH=synthetic` (or `demo`, `merl`) runs one of them; `MATERIAL_POINTS=N` sizes
//! the synthetic set.

use std::time::Instant;

use specula_analysis::{
    FitConfig, FresnelSpec, MaterialPoints, MaterialSharing, ModelSpec, PointFilter, fit_material,
};
use specula_brdf::{
    Distribution, Geometry, Index, Model, ModelParams, Normalization, Polarization,
};
use specula_data::Selection;

fn synthetic(n_target: usize) -> MaterialPoints {
    let mut p = ModelParams::paper(Distribution::Beckmann, 0.03, 0.8, 0.15, 1.5);
    p.normalization = Normalization::Microfacet;
    p.index = Index::Complex { n: 1.5, k: 12.0 };
    let model = Model::new(p).unwrap();
    // θi × θr × φr, sized to ~n_target points.
    let (nti, ntr) = (80, 85);
    let nphi = n_target.div_ceil(nti * ntr);
    let mut pts = MaterialPoints {
        sample: "synthetic".into(),
        ..MaterialPoints::default()
    };
    for a in 0..nti {
        let ti = 1.0 + a as f64;
        for b in 0..ntr {
            let tr = 1.0 + b as f64;
            for c in 0..nphi {
                let pr = 360.0 * c as f64 / nphi as f64;
                let g = Geometry::new(ti, 0.0, tr, pr).unwrap();
                let Ok(f) = model.eval(&g, 1550.0, Polarization::Unpolarized) else {
                    continue;
                };
                pts.theta_i_deg.push(ti);
                pts.phi_i_deg.push(0.0);
                pts.theta_r_deg.push(tr);
                pts.phi_r_deg.push(pr);
                pts.lambda_nm.push(1550.0);
                pts.polarization.push(Polarization::Unpolarized);
                pts.brdf.push(f);
            }
        }
    }
    pts
}

fn time(label: &str, pts: &MaterialPoints, spec: &ModelSpec, sharing: &MaterialSharing) {
    let cfg = FitConfig {
        use_sigma: false,
        ..FitConfig::default()
    };
    let t = Instant::now();
    let fit = fit_material(pts, spec, sharing, &cfg).expect("material fit");
    let s = t.elapsed().as_secs_f64();
    let (m, _) = fit.param("m").unwrap();
    println!(
        "{label}: {} points, {} parameters, {} starts, {} iterations, {} evaluations: {s:.2} s (m = {m:.6}; {:?})",
        fit.n_used,
        fit.report.params.len(),
        fit.n_starts,
        fit.report.n_iterations,
        fit.report.n_evals,
        fit.report.termination,
    );
}

fn main() {
    let which = std::env::var("MATERIAL_BENCH").unwrap_or_default();
    println!(
        "threads: {}",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    if which.is_empty() || which == "synthetic" {
        let t = Instant::now();
        let n = std::env::var("MATERIAL_POINTS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(1_400_000);
        let pts = synthetic(n);
        println!("synthetic set built in {:.2} s", t.elapsed().as_secs_f64());
        let spec = ModelSpec::paper(Distribution::Beckmann)
            .with_normalization(Normalization::Microfacet)
            .with_fresnel(FresnelSpec::ComplexNk);
        time(
            "synthetic-1.4M",
            &pts,
            &spec,
            &MaterialSharing::physical(&spec),
        );
    }
    if let Ok(path) = std::env::var("MATERIAL_MERL") {
        if which.is_empty() || which == "merl" {
            let t = Instant::now();
            let bytes = std::fs::read(&path).expect("MATERIAL_MERL: a readable file");
            let grid = specula_data::merl::read_merl(&bytes, &path).expect("a MERL file");
            let ds = specula_data::resample::merl_to_dataset(
                &grid,
                &[1],
                specula_data::merl::merl_sample(&path),
            )
            .unwrap();
            let (pts, _) = MaterialPoints::from_dataset(
                &ds,
                0,
                &Selection::default(),
                &PointFilter::default(),
            )
            .unwrap();
            println!(
                "{path}: read, rows and points in {:.2} s",
                t.elapsed().as_secs_f64()
            );
            let spec = ModelSpec::paper(Distribution::Beckmann);
            time("merl-green", &pts, &spec, &MaterialSharing::physical(&spec));
        }
    }
    if which.is_empty() || which == "demo" {
        let cfg = specula_demo::DemoConfig {
            samples: vec![specula_demo::SAMPLES[3]],
            ..Default::default()
        };
        let ds = specula_demo::generate(&cfg).unwrap();
        let (pts, _) =
            MaterialPoints::from_dataset(&ds, 0, &Selection::default(), &PointFilter::default())
                .unwrap();
        let spec = ModelSpec::paper(Distribution::Beckmann)
            .with_normalization(Normalization::Microfacet)
            .with_fresnel(FresnelSpec::AluminiumRakic);
        let shared = MaterialSharing::parse(&spec, "rho_d=shared,rho_s=shared").unwrap();
        time("demo-cube-4#", &pts, &spec, &shared);
        let mut three = MaterialPoints {
            sample: pts.sample.clone(),
            ..MaterialPoints::default()
        };
        for i in 0..pts.len() {
            if [1300.0, 1800.0, 2300.0].contains(&pts.lambda_nm[i]) {
                three.theta_i_deg.push(pts.theta_i_deg[i]);
                three.phi_i_deg.push(pts.phi_i_deg[i]);
                three.theta_r_deg.push(pts.theta_r_deg[i]);
                three.phi_r_deg.push(pts.phi_r_deg[i]);
                three.lambda_nm.push(pts.lambda_nm[i]);
                three.polarization.push(pts.polarization[i]);
                three.brdf.push(pts.brdf[i]);
            }
        }
        time(
            "demo-3-bands",
            &three,
            &spec,
            &MaterialSharing::physical(&spec),
        );
    }
}
