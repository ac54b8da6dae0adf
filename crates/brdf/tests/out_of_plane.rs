//! The out-of-plane point sets ([`GeometryScan`], [`Model::eval_points`],
//! [`Model::eval_points_with_gradient`]) against the general path [`Model::eval`] (itself
//! held to an independent Mueller formula in `tests/mueller.rs`) at random hemisphere
//! geometries and analyzers, for the one-lobe kernel's models and a mixture (the
//! point-by-point path). The gradient at any geometry is checked against differences in
//! `tests/gradient.rs`.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use specula_brdf::{
    BrdfError, Distribution, Geometry, GeometryScan, Index, Lobe, Model, ModelParams,
    Normalization, Polarization, Shadowing,
};

fn model_params(
    distribution: Distribution,
    m: f64,
    shadowing: Shadowing,
    index: Index,
) -> ModelParams {
    ModelParams {
        rho_d: 0.02,
        lobe: Lobe {
            rho_s: 0.8,
            distribution,
            m,
        },
        lobe2: None,
        lobe3: None,
        index,
        shadowing,
        normalization: Normalization::Microfacet,
        coherent: None,
    }
}

/// Random geometries over the hemisphere and random analyzers.
fn random_set(n: usize, seed: u64) -> (Vec<Geometry>, Vec<Polarization>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut geoms = Vec::with_capacity(n);
    let mut pols = Vec::with_capacity(n);
    while geoms.len() < n {
        let g = Geometry::new(
            rng.random_range(0.0..85.0),
            rng.random_range(0.0..360.0),
            rng.random_range(0.0..85.0),
            rng.random_range(0.0..360.0),
        )
        .unwrap();
        geoms.push(g);
        pols.push(Polarization::ALL[rng.random_range(0..3)]);
    }
    (geoms, pols)
}

#[test]
fn point_sets_equal_the_general_path_at_every_point() {
    let (geoms, pols) = random_set(3000, 7);
    // In-plane points too, on both sides of the normal.
    let (mut geoms, mut pols) = (geoms, pols);
    for tr in [-70.0, -20.0, 0.0, 15.0, 30.0, 60.0] {
        for pol in Polarization::ALL {
            geoms.push(Geometry::in_plane(30.0, tr).unwrap());
            pols.push(pol);
        }
    }
    let scan = GeometryScan::new(&geoms, &pols).unwrap();
    assert_eq!(scan.len(), geoms.len());
    let mut two = model_params(
        Distribution::Beckmann,
        0.1,
        Shadowing::SmithBeckmann,
        Index::Complex { n: 1.4, k: 9.0 },
    );
    two.lobe2 = Some(Lobe {
        rho_s: 0.2,
        distribution: Distribution::Beckmann,
        m: 0.4,
    });
    let models = [
        model_params(
            Distribution::Beckmann,
            0.15,
            Shadowing::VCavity,
            Index::Complex { n: 1.5, k: 12.0 },
        ),
        model_params(
            Distribution::PaperExponential,
            0.2,
            Shadowing::VCavity,
            Index::Real(1.6),
        ),
        model_params(
            Distribution::Ggx,
            0.3,
            Shadowing::VCavity,
            Index::AluminiumRakic,
        ),
        two,
    ];
    for params in models {
        let model = Model::new(params).unwrap();
        let mut out = vec![f64::NAN; scan.len()];
        model.eval_points(&scan, 1800.0, &mut out).unwrap();
        let np = params.n_params();
        let mut with = vec![f64::NAN; scan.len()];
        let mut jac = vec![f64::NAN; scan.len() * np];
        model
            .eval_points_with_gradient(&scan, 1800.0, &mut with, &mut jac)
            .unwrap();
        for (i, (g, &pol)) in geoms.iter().zip(&pols).enumerate() {
            let f = model.eval(g, 1800.0, pol).unwrap();
            for v in [out[i], with[i]] {
                assert!(
                    (v - f).abs() <= 1e-12 * f.abs(),
                    "point {i} {g:?} {pol:?}: {v} vs {f} for {params:?}"
                );
            }
            // ∂f/∂ρd = 1/π exactly, and every entry finite.
            assert_eq!(jac[i * np], core::f64::consts::FRAC_1_PI);
            assert!(jac[i * np..(i + 1) * np].iter().all(|v| v.is_finite()));
        }
    }
    // A sub-set keeps its points' values.
    let idx = [5usize, 0, 2999, 3001];
    let sub = scan.gather(&idx);
    let model = Model::new(models[0]).unwrap();
    let mut all = vec![0.0; scan.len()];
    model.eval_points(&scan, 1300.0, &mut all).unwrap();
    let mut some = vec![0.0; idx.len()];
    model.eval_points(&sub, 1300.0, &mut some).unwrap();
    for (k, &i) in idx.iter().enumerate() {
        assert!((some[k] - all[i]).abs() <= 1e-15 * all[i]);
    }
}

#[test]
fn lengths_are_checked_and_errors_name_the_problem() {
    let g = Geometry::new(20.0, 0.0, 30.0, 90.0).unwrap();
    assert!(matches!(
        GeometryScan::new(&[g, g], &[Polarization::S]),
        Err(BrdfError::LengthMismatch { .. })
    ));
    let scan = GeometryScan::new(&[g, g], &[Polarization::S, Polarization::P]).unwrap();
    let model = Model::beckmann(0.02, 0.8, 0.2, 1.5).unwrap();
    let mut out = [0.0; 3];
    assert!(matches!(
        model.eval_points(&scan, 1500.0, &mut out),
        Err(BrdfError::LengthMismatch { .. })
    ));
    let mut out = [0.0; 2];
    let mut jac = [0.0; 7];
    assert!(matches!(
        model.eval_points_with_gradient(&scan, 1500.0, &mut out, &mut jac),
        Err(BrdfError::LengthMismatch { .. })
    ));
    let mut grad = [0.0; 3];
    assert!(matches!(
        model.eval_with_gradient(&g, 1500.0, Polarization::S, &mut grad),
        Err(BrdfError::LengthMismatch { .. })
    ));
    // A wavelength outside the Rakić table: the error of `eval`.
    let mut p = *model.params();
    p.index = Index::AluminiumRakic;
    let model = Model::new(p).unwrap();
    let mut out = [0.0; 2];
    let a = model.eval_points(&scan, 50_000.0, &mut out).unwrap_err();
    let b = model.eval(&g, 50_000.0, Polarization::S).unwrap_err();
    assert_eq!(a.to_string(), b.to_string());
}
