//! User bounds and fixed parameters ([`ParamLimits`]) on exact synthetic curves: the
//! truth is known, so what a limit does to the fit is too.

use specula_analysis::{
    AnalysisError, CurveData, CurveId, FitConfig, Limit, ModelSpec, ParamLimits, fit_curve,
};
use specula_brdf::{Distribution, Model, Polarization};

fn exact_curve() -> CurveData {
    let truth = Model::beckmann(0.02, 0.8, 0.15, 1.6).unwrap();
    let theta_r: Vec<f64> = (0..=80).map(f64::from).collect();
    let mut f = vec![0.0; theta_r.len()];
    truth
        .eval_in_plane_scan(30.0, &theta_r, 1550.0, Polarization::S, &mut f)
        .unwrap();
    let id = CurveId {
        sample: "x".into(),
        polarization: Polarization::S,
        lambda_nm: 1550.0,
        theta_i_deg: 30.0,
    };
    CurveData::new(id, theta_r, f, vec![]).unwrap()
}

fn with(limits: ParamLimits) -> FitConfig {
    FitConfig {
        limits,
        ..FitConfig::default()
    }
}

#[test]
fn a_parameter_held_at_its_true_value_leaves_the_others_exact() {
    let limits = ParamLimits {
        n: Limit {
            fixed: Some(1.6),
            ..Limit::default()
        },
        ..ParamLimits::default()
    };
    let fit = fit_curve(
        &exact_curve(),
        &ModelSpec::paper(Distribution::Beckmann),
        &with(limits),
    )
    .unwrap();
    let r = &fit.report;
    assert_eq!(r.n_free, 3);
    let n = r.param("n").unwrap();
    assert!(n.fixed && n.stderr.is_none() && !n.at_bound, "{n:?}");
    assert_eq!(n.value, 1.6);
    for (name, want) in [("rho_d", 0.02), ("rho_s", 0.8), ("m", 0.15)] {
        let got = r.value(name).unwrap();
        assert!((got - want).abs() <= 1e-6 * want, "{name}: {got}");
        assert!(r.stderr(name).is_some(), "{name} is free");
    }
    assert!(r.sse < 1e-16, "{}", r.sse);
}

#[test]
fn a_parameter_held_at_a_wrong_value_stays_there_and_costs_sse() {
    let limits = ParamLimits {
        n: Limit {
            fixed: Some(3.0),
            ..Limit::default()
        },
        ..ParamLimits::default()
    };
    let fit = fit_curve(
        &exact_curve(),
        &ModelSpec::paper(Distribution::Beckmann),
        &with(limits),
    )
    .unwrap();
    assert_eq!(fit.report.value("n"), Some(3.0));
    assert_eq!(fit.params.index, specula_brdf::Index::Real(3.0));
    assert!(
        fit.sse() > 1e-6,
        "a wrong n cannot fit exactly: {}",
        fit.sse()
    );
}

#[test]
fn a_bound_below_the_truth_holds_the_parameter_on_it() {
    let limits = ParamLimits {
        m: Limit {
            max: Some(0.1),
            ..Limit::default()
        },
        ..ParamLimits::default()
    };
    let fit = fit_curve(
        &exact_curve(),
        &ModelSpec::paper(Distribution::Beckmann),
        &with(limits),
    )
    .unwrap();
    let m = fit.report.param("m").unwrap();
    assert!(m.value <= 0.1 && m.value > 0.1 - 1e-6, "{m:?}");
    assert!(m.at_bound, "{m:?}");
    assert_eq!(m.max, Some(0.1));
}

#[test]
fn impossible_limits_are_refused_by_name() {
    for (limits, want) in [
        (
            ParamLimits {
                m: Limit {
                    min: Some(0.5),
                    max: Some(0.2),
                    fixed: None,
                },
                ..ParamLimits::default()
            },
            "m: the bounds [0.5, 0.2] are empty",
        ),
        (
            ParamLimits {
                rho_d: Limit {
                    min: Some(-1.0),
                    ..Limit::default()
                },
                ..ParamLimits::default()
            },
            "rho_d: the lower bound -1 is below 0",
        ),
        (
            ParamLimits {
                n: Limit {
                    fixed: Some(50.0),
                    ..Limit::default()
                },
                ..ParamLimits::default()
            },
            "n: the fixed value 50 is outside [1, 20]",
        ),
    ] {
        let err = fit_curve(
            &exact_curve(),
            &ModelSpec::paper(Distribution::Beckmann),
            &with(limits),
        )
        .unwrap_err();
        match err {
            AnalysisError::InvalidInput(msg) => assert_eq!(msg, want),
            other => panic!("{other:?}"),
        }
    }
}
