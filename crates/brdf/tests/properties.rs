//! Property tests over random geometry and parameters: valid inputs give finite, non-negative
//! values (never NaN); invalid inputs give a typed error.

use proptest::prelude::*;
use specula_brdf::{
    BrdfError, CoherentSpecular, Distribution, Geometry, Index, Lobe, Model, ModelParams,
    Normalization, Polarization, Shadowing,
};

fn distribution() -> impl Strategy<Value = Distribution> {
    prop::sample::select(Distribution::ALL.to_vec())
}
fn shadowing() -> impl Strategy<Value = Shadowing> {
    prop::sample::select(Shadowing::ALL.to_vec())
}
fn polarization() -> impl Strategy<Value = Polarization> {
    prop::sample::select(vec![
        Polarization::S,
        Polarization::P,
        Polarization::Unpolarized,
    ])
}
fn index() -> impl Strategy<Value = Index> {
    prop_oneof![
        (0.05f64..10.0).prop_map(Index::Real),
        (0.05f64..10.0, 0.0f64..50.0).prop_map(|(n, k)| Index::Complex { n, k }),
        Just(Index::AluminiumRakic),
        Just(Index::AluminiumRakicLd),
    ]
}
fn lobe() -> impl Strategy<Value = Lobe> {
    (0.0f64..2.0, distribution(), 0.005f64..3.0).prop_map(|(rho_s, distribution, m)| Lobe {
        rho_s,
        distribution,
        m,
    })
}
fn params() -> impl Strategy<Value = ModelParams> {
    (
        0.0f64..1.0,
        lobe(),
        prop::option::of(lobe()),
        prop::option::of(lobe()),
        index(),
        shadowing(),
        prop::sample::select(vec![Normalization::Paper, Normalization::Microfacet]),
        prop::option::of((0.0f64..2000.0, 0.01f64..10.0)),
    )
        .prop_map(
            |(rho_d, lobe, lobe2, lobe3, index, shadowing, normalization, c)| ModelParams {
                rho_d,
                lobe,
                lobe2,
                // A third lobe only with a second one (refused otherwise, tested in model.rs).
                lobe3: lobe2.and(lobe3),
                index,
                // A Smith G only with its own distribution (refused otherwise, tested below).
                shadowing: if compatible(shadowing, &[Some(lobe), lobe2, lobe2.and(lobe3)]) {
                    shadowing
                } else {
                    Shadowing::VCavity
                },
                normalization,
                coherent: c.map(|(rms_height_nm, resolution_deg)| CoherentSpecular {
                    rms_height_nm,
                    resolution_deg,
                }),
            },
        )
}
fn compatible(g: Shadowing, lobes: &[Option<Lobe>]) -> bool {
    lobes
        .iter()
        .flatten()
        .all(|l| g.compatible_with(l.distribution))
}
fn zenith() -> impl Strategy<Value = f64> {
    prop_oneof![
        -89.999f64..89.999,
        Just(0.0),
        Just(89.999_999),
        Just(-89.999_999)
    ]
}

/// An evaluation result is acceptable if it is a finite value ≥ 0, or the documented
/// singularity of the printed Eq. (2) at retro-reflection.
fn acceptable(r: Result<f64, BrdfError>) -> Result<(), TestCaseError> {
    match r {
        Ok(v) => {
            prop_assert!(v.is_finite() && v >= 0.0, "value {v}");
            Ok(())
        }
        Err(BrdfError::SingularGeometry { .. }) => Ok(()),
        Err(e) => Err(TestCaseError::fail(format!("unexpected error {e}"))),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn in_plane_values_are_finite_and_non_negative(
        p in params(), ti in zenith(), tr in zenith(), lambda in 1000.0f64..2600.0, pol in polarization()
    ) {
        let m = Model::new(p).unwrap();
        acceptable(m.eval_in_plane(ti, tr, lambda, pol))?;
    }

    #[test]
    fn out_of_plane_values_are_finite_and_non_negative(
        p in params(), ti in zenith(), tr in zenith(), phi_i in -720.0f64..720.0,
        phi_r in -720.0f64..720.0, lambda in 1000.0f64..2600.0, pol in polarization()
    ) {
        let m = Model::new(p).unwrap();
        let g = Geometry::new(ti, phi_i, tr, phi_r).unwrap();
        acceptable(m.eval(&g, lambda, pol))?;
        match m.mueller(&g, lambda) {
            Ok(mm) => {
                prop_assert!(mm.0.iter().flatten().all(|x| x.is_finite()));
                prop_assert!(mm.brdf_s() >= -1e-12 * mm.get(0, 0) && mm.brdf_p() >= -1e-12 * mm.get(0, 0));
                let dop = mm.degree_of_polarization();
                prop_assert!((0.0..=1.0 + 1e-9).contains(&dop), "DoP {dop}");
            }
            Err(BrdfError::SingularGeometry { .. }) => {}
            Err(e) => return Err(TestCaseError::fail(format!("unexpected error {e}"))),
        }
    }

    #[test]
    fn smith_with_another_distribution_is_a_typed_error(p in params(), g in shadowing()) {
        let q = ModelParams { shadowing: g, ..p };
        match Model::new(q) {
            Ok(_) => prop_assert!(compatible(g, &[Some(q.lobe), q.lobe2, q.lobe3])),
            Err(BrdfError::IncompatibleShadowing { shadowing, .. }) => {
                prop_assert!(!compatible(g, &[Some(q.lobe), q.lobe2, q.lobe3]));
                prop_assert_eq!(shadowing, g.name());
            }
            Err(e) => return Err(TestCaseError::fail(format!("unexpected error {e}"))),
        }
    }

    #[test]
    fn extreme_roughness_gives_finite_values_and_gradients(
        p in params(),
        m in prop::sample::select(vec![1e-300, 1e-160, 1e-120, 1e-90, 1e90, 1e160, 1e300, f64::MAX]),
        ti in zenith(), tr in zenith(), phi_r in -720.0f64..720.0,
        lambda in 1000.0f64..2600.0, pol in polarization()
    ) {
        let mut q = p;
        q.lobe.m = m;
        for l in [&mut q.lobe2, &mut q.lobe3].into_iter().flatten() {
            l.m = m;
        }
        let model = Model::new(q).unwrap();
        acceptable(model.eval_in_plane(ti, tr, lambda, pol))?;
        let geom = Geometry::new(ti, 0.0, tr, phi_r).unwrap();
        acceptable(model.eval(&geom, lambda, pol))?;
        let mut grad = vec![f64::NAN; q.n_params()];
        match model.eval_in_plane_with_gradient(ti, tr, lambda, pol, &mut grad) {
            Ok(v) => {
                prop_assert!(v.is_finite() && v >= 0.0, "value {v}");
                prop_assert!(grad.iter().all(|g| g.is_finite()), "gradient {grad:?}");
            }
            Err(BrdfError::SingularGeometry { .. }) => {}
            Err(e) => return Err(TestCaseError::fail(format!("unexpected error {e}"))),
        }
    }

    #[test]
    fn bad_roughness_is_a_typed_error(p in params(), m in prop_oneof![-10.0f64..=0.0, Just(f64::NAN), Just(f64::INFINITY)]) {
        let mut p = p;
        p.lobe.m = m;
        let e = Model::new(p).unwrap_err();
        prop_assert!(matches!(e, BrdfError::InvalidParameter { name: "m", .. }), "{e}");
    }

    #[test]
    fn bad_angles_are_typed_errors(
        p in params(),
        bad in prop_oneof![90.0f64..1e6, -1e6f64..=-90.0, Just(f64::NAN), Just(f64::INFINITY)],
        ok in zenith(), lambda in 1000.0f64..2600.0, pol in polarization()
    ) {
        let m = Model::new(p).unwrap();
        let is_zenith_error = |r: Result<f64, BrdfError>| matches!(r, Err(BrdfError::ZenithOutOfRange { .. }));
        prop_assert!(is_zenith_error(m.eval_in_plane(bad, ok, lambda, pol)));
        prop_assert!(is_zenith_error(m.eval_in_plane(ok, bad, lambda, pol)));
        prop_assert!(Geometry::new(bad, 0.0, ok, 0.0).is_err());
        prop_assert!(Geometry::new(ok, 0.0, ok, f64::NAN).is_err());
    }

    #[test]
    fn bad_wavelengths_are_typed_errors(
        p in params(), lambda in prop_oneof![-1e4f64..=0.0, Just(f64::NAN), Just(f64::NEG_INFINITY)],
        ti in zenith(), tr in zenith(), pol in polarization()
    ) {
        let m = Model::new(p).unwrap();
        let r = m.eval_in_plane(ti, tr, lambda, pol);
        prop_assert!(matches!(r, Err(BrdfError::InvalidParameter { name: "lambda_nm", .. })), "{r:?}");
        let g = Geometry::new(ti, 0.0, tr, 180.0).unwrap();
        prop_assert!(m.mueller(&g, lambda).is_err());
    }

    #[test]
    fn nan_parameters_are_typed_errors(p in params(), which in 0usize..4) {
        let mut p = p;
        match which {
            0 => p.rho_d = f64::NAN,
            1 => p.lobe.rho_s = f64::NAN,
            2 => p.index = Index::Complex { n: f64::NAN, k: 1.0 },
            _ => p.index = Index::Real(-1.0),
        }
        prop_assert!(Model::new(p).is_err());
    }

    #[test]
    fn with_params_round_trips(p in params()) {
        let v = p.params();
        prop_assert_eq!(v.len(), p.param_names().len());
        prop_assert_eq!(p.with_params(&v).unwrap(), p);
    }
}
