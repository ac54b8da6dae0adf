//! Scan plans expand to the paper's grid, count without expanding, and
//! refuse what cannot be measured.

use specula_protocol::*;

#[test]
fn theta_r_grid_is_fine_near_specular_and_coarse_elsewhere() {
    let plan = ScanPlan::paper_full_grid("1#");
    let v = plan.theta_r.values(30.0);
    // Independent count: coarse −90..90 step 2 is 91 angles, of which the 11
    // even angles 20..40 fall in the fine window; the fine window 20..40 step 1
    // is 21 angles. 91 − 11 + 21 = 101.
    assert_eq!(v.len(), 101);
    assert_eq!(v.first(), Some(&-90.0));
    assert_eq!(v.last(), Some(&90.0));
    assert!(
        v.windows(2).all(|w| w[0] < w[1]),
        "ascending, no duplicates"
    );
    let steps: Vec<f64> = v.windows(2).map(|w| w[1] - w[0]).collect();
    let near = |x: f64| (x - 30.0).abs() <= 10.0;
    for (w, step) in v.windows(2).zip(&steps) {
        let expected = if near(w[0]) && near(w[1]) { 1.0 } else { 2.0 };
        assert!((step - expected).abs() < 1e-9, "{} -> {}", w[0], w[1]);
    }
}

#[test]
fn the_paper_grid_has_the_expected_size() {
    let plan = ScanPlan::paper_full_grid("1#");
    plan.validate().unwrap();
    assert_eq!(plan.wavelengths_nm.values().len(), 241);
    assert_eq!(
        plan.theta_i_deg.values(),
        (1..=15).map(|k| 5.0 * k as f64).collect::<Vec<_>>()
    );
    // θi = 5..75: the fine window ±10° around θi sits on the odd/even grid the
    // same way for every multiple of 5: odd θi keeps 10 coarse evens inside
    // (e.g. 5: −4..14), even θi 11 (e.g. 10: 0..20). 8 odd, 7 even θi:
    // 8·(91−10+21) + 7·(91−11+21) = 816 + 707 = 1523 θr per (λ, pol).
    let per_lambda_pol = 1523u64;
    assert_eq!(plan.count(), per_lambda_pol * 241 * 2);
}

#[test]
fn points_follow_the_loop_order_and_count_matches() {
    let mut plan = ScanPlan::quick_survey_1550("4#");
    plan.wavelengths_nm = Steps::List(vec![1500.0, 1600.0]);
    plan.repeats = 2;
    let points = plan.points();
    assert_eq!(points.len() as u64, plan.count());
    assert!(points.iter().enumerate().all(|(i, p)| p.seq == i as u64));
    // Default order: θi, φi, θr, polarization, wavelength, then repeats.
    assert_eq!((points[0].lambda_nm, points[0].repeat), (1500.0, 0));
    assert_eq!((points[1].lambda_nm, points[1].repeat), (1500.0, 1));
    assert_eq!(points[2].lambda_nm, 1600.0);
    assert_eq!(points[4].polarization, Polarization::P);
    assert_eq!(points[8].theta_r_deg, points[0].theta_r_deg + 2.0);
    assert!(
        points
            .iter()
            .all(|p| p.phi_r_deg == 180.0 && p.phi_i_deg == 0.0)
    );
}

#[test]
fn the_estimate_adds_integration_moves_and_changes() {
    let plan = ScanPlan {
        name: String::new(),
        sample: "x".into(),
        wavelengths_nm: Steps::List(vec![1550.0]),
        theta_i_deg: Steps::List(vec![30.0]),
        theta_r: ThetaRGrid {
            min_deg: 10.0,
            max_deg: 14.0,
            fine_step_deg: 1.0,
            coarse_step_deg: 2.0,
            fine_half_width_deg: 0.0,
        },
        phi_i_deg: Steps::List(vec![0.0]),
        phi_r: None,
        polarizations: vec![Polarization::S, Polarization::P],
        order: vec![
            Dim::Polarization,
            Dim::ThetaI,
            Dim::PhiI,
            Dim::ThetaR,
            Dim::Wavelength,
        ],
        integration_ms: 10.0,
        averages: 2,
        repeats: 1,
    };
    // θr = 10, 12, 14 with s, then again with p.
    assert_eq!(plan.theta_r.values(30.0), vec![10.0, 12.0, 14.0]);
    let t = Timing {
        axis_deg_per_s: 20.0,
        axis_speeds_deg_per_s: [0.0; 4],
        settle_s: 0.01,
        wavelength_change_s: 0.003,
        analyzer_change_s: 0.002,
        read_overhead_s: 0.001,
        wavelength_nm_per_s: 1000.0,
        shutter_s: 0.001,
        point_overhead_s: 0.004,
        integration_scale: 1.0,
    };
    // By hand. A read: 10 ms × 2 averages + 1 ms; a point adds 4 ms.
    let read = 0.021;
    let point = read + 0.004;
    // References: (1550, s): λ set (no slew from an unknown λ) 3 ms, analyzer
    // 2 ms, shutter + read twice; (1550, p): analyzer, shutter + read twice;
    // then the shutter opened: 1 ms.
    let refs = (0.003 + 0.002 + 2.0 * (0.001 + read)) + (0.002 + 2.0 * (0.001 + read)) + 0.001;
    // Point 0 from the reference position (0, 0, 0, 0) at p: θi 30° (1.5 s),
    // θr 10° (0.5 s), φr 180° (9 s), each + 10 ms; the analyzer to s.
    let p0 = 1.5 + 0.5 + 9.0 + 3.0 * 0.01 + 0.002 + point;
    // Points 1, 2, 4, 5: a 2° step (0.1 s + 10 ms); point 3: θr back 4° and
    // the analyzer to p.
    let step = 0.1 + 0.01 + point;
    let p3 = 0.2 + 0.01 + 0.002 + point;
    let expected = refs + p0 + 4.0 * step + p3;
    assert!(
        (plan.estimate_s(&t, 0) - expected).abs() < 1e-12,
        "{} vs {expected}",
        plan.estimate_s(&t, 0)
    );
    // From seq 3 on (a resume): at point 2, no references.
    assert!((plan.estimate_s(&t, 3) - (p3 + 2.0 * step)).abs() < 1e-12);
    // The move to the reference position from where the last scan ended
    // (θi 30°, θr 50°, φr 180°): one axis after another.
    let back = t.moves_s([30.0, 0.0, 50.0, 180.0], [0.0; 4]);
    assert!((back - (1.5 + 2.5 + 9.0 + 3.0 * 0.01)).abs() < 1e-12);
    assert_eq!(t.moves_s([0.0; 4], [0.0; 4]), 0.0);
    // Points 1..3 alone.
    assert!((plan.points_s(&t, 1, 3) - 2.0 * step).abs() < 1e-12);
    // Two wavelengths 500 nm apart: one slew of 0.5 s + 3 ms more per change.
    let mut two = plan.clone();
    two.wavelengths_nm = Steps::List(vec![1550.0, 2050.0]);
    two.polarizations = vec![Polarization::S];
    two.order = vec![
        Dim::Wavelength,
        Dim::ThetaI,
        Dim::PhiI,
        Dim::ThetaR,
        Dim::Polarization,
    ];
    // refs: λ 1550 (3 ms), s (2 ms), 2 reads; λ 2050 (0.5 s + 3 ms), 2 reads; shutter.
    let refs2 = 0.003 + 0.002 + 2.0 * (0.001 + read) + (0.5 + 0.003) + 2.0 * (0.001 + read) + 0.001;
    // The references end at 2050 nm; λ is the slowest loop, so point 0 is at
    // 1550 nm: a slew back.
    let first = 1.5 + 0.5 + 9.0 + 3.0 * 0.01 + (0.5 + 0.003) + point;
    // Point 3: to 2050 nm and θr back 4°.
    let change = 0.2 + 0.01 + 0.5 + 0.003 + point;
    let expected2 = refs2 + first + 4.0 * step + change;
    assert!((two.estimate_s(&t, 0) - expected2).abs() < 1e-12);
}

#[test]
fn invalid_plans_name_their_field() {
    let base = ScanPlan::quick_survey_1550("4#");
    let field = |f: &dyn Fn(&mut ScanPlan)| {
        let mut p = base.clone();
        f(&mut p);
        p.validate().unwrap_err().field
    };
    assert_eq!(field(&|p| p.sample = " ".into()), "sample");
    assert_eq!(
        field(&|p| p.wavelengths_nm = Steps::List(vec![-5.0])),
        "wavelengths_nm"
    );
    assert_eq!(
        field(&|p| p.wavelengths_nm = Steps::Range {
            start: 1.0,
            stop: 2.0,
            step: 0.0
        }),
        "wavelengths_nm"
    );
    assert_eq!(
        field(&|p| p.theta_i_deg = Steps::List(vec![90.0])),
        "theta_i_deg"
    );
    assert_eq!(field(&|p| p.theta_r.max_deg = 95.0), "theta_r");
    assert_eq!(field(&|p| p.polarizations.clear()), "polarizations");
    assert_eq!(
        field(&|p| p.order = vec![
            Dim::ThetaR,
            Dim::ThetaI,
            Dim::PhiI,
            Dim::Polarization,
            Dim::Wavelength
        ]),
        "order"
    );
    assert_eq!(field(&|p| p.order.pop().map(drop).unwrap_or(())), "order");
    assert_eq!(field(&|p| p.integration_ms = f64::NAN), "integration_ms");
    assert_eq!(field(&|p| p.repeats = 0), "repeats");
    assert_eq!(
        field(&|p| p.wavelengths_nm = Steps::Range {
            start: 1.0,
            stop: 1e12,
            step: 1e-3
        }),
        "wavelengths_nm"
    );
}

#[test]
fn plans_round_trip_through_json_and_read_ranges_and_lists() {
    let plan = ScanPlan::paper_full_grid("2#");
    let json = serde_json::to_string(&plan).unwrap();
    assert_eq!(serde_json::from_str::<ScanPlan>(&json).unwrap(), plan);
    let minimal: ScanPlan = serde_json::from_str(
        r#"{"sample":"3#","wavelengths_nm":{"start":1200,"stop":1210,"step":5},"theta_i_deg":[30],
            "theta_r":{"min_deg":0,"max_deg":10,"fine_step_deg":1,"coarse_step_deg":2,"fine_half_width_deg":0},
            "polarizations":["s"],"integration_ms":10}"#,
    )
    .unwrap();
    assert_eq!(
        minimal.wavelengths_nm.values(),
        vec![1200.0, 1205.0, 1210.0]
    );
    assert_eq!((minimal.averages, minimal.repeats), (1, 1));
    assert_eq!(minimal.count(), 3 * 6);
}

/// A one-λ, one-analyzer plan at θi = 30° with the given out-of-plane grid.
fn out_of_plane(theta_r: ThetaRGrid, offsets: Vec<f64>, arc: PhiRArc) -> ScanPlan {
    let mut plan = ScanPlan::quick_survey_1550("4#");
    plan.polarizations = vec![Polarization::S];
    plan.theta_r = theta_r;
    plan.phi_r = Some(PhiRGrid {
        offsets_deg: Steps::List(offsets),
        arc,
    });
    plan
}

/// The default loop order with the φr offsets named first (the slowest loop).
fn phi_r_first() -> Vec<Dim> {
    vec![
        Dim::PhiR,
        Dim::ThetaI,
        Dim::PhiI,
        Dim::ThetaR,
        Dim::Polarization,
        Dim::Wavelength,
    ]
}

/// (θi, φi, θr, φr) of each point.
fn geometries(plan: &ScanPlan) -> Vec<[f64; 4]> {
    plan.points()
        .iter()
        .map(|p| [p.theta_i_deg, p.phi_i_deg, p.theta_r_deg, p.phi_r_deg])
        .collect()
}

#[test]
fn a_hemisphere_is_every_theta_r_at_every_azimuth_offset() {
    // θr 0, 10, 20 (the specular 30° is outside the grid's 0..20) × offsets
    // −90, 0, 90 from φi + 180° = 180°: φr 90, 180, 270; φr inside θr.
    let plan = out_of_plane(
        ThetaRGrid::even(0.0, 20.0, 10.0),
        vec![-90.0, 0.0, 90.0],
        PhiRArc::Hemisphere,
    );
    plan.validate().unwrap();
    assert_eq!(plan.count(), 9);
    let want: Vec<[f64; 4]> = [0.0, 10.0, 20.0]
        .iter()
        .flat_map(|&tr| [90.0, 180.0, 270.0].map(|pr| [30.0, 0.0, tr, pr]))
        .collect();
    assert_eq!(geometries(&plan), want);
    assert_eq!(
        plan.extent(),
        Some([(30.0, 30.0), (0.0, 0.0), (0.0, 20.0), (90.0, 270.0)])
    );
    // φr named first: the azimuth is the slow loop.
    let mut slow = plan.clone();
    slow.order = phi_r_first();
    slow.validate().unwrap();
    let want: Vec<[f64; 4]> = [90.0, 180.0, 270.0]
        .iter()
        .flat_map(|&pr| [0.0, 10.0, 20.0].map(|tr| [30.0, 0.0, tr, pr]))
        .collect();
    assert_eq!(geometries(&slow), want);
    // Seeking into the middle gives the same points.
    assert_eq!(slow.iter_from(4).next().unwrap().phi_r_deg, 180.0);
    assert_eq!(slow.iter_from(4).next().unwrap().theta_r_deg, 10.0);
    // An incident azimuth of 90° turns the detector's with it: 270 + offset.
    let mut turned = plan.clone();
    turned.phi_i_deg = Steps::List(vec![90.0]);
    assert_eq!(
        geometries(&turned)[..3],
        [
            [30.0, 90.0, 0.0, 180.0],
            [30.0, 90.0, 0.0, 270.0],
            [30.0, 90.0, 0.0, 360.0]
        ]
    );
}

#[test]
fn the_cross_plane_arc_sweeps_the_azimuth_at_the_specular_zenith() {
    let mut plan = out_of_plane(
        ThetaRGrid::even(0.0, 80.0, 10.0),
        vec![-10.0, 0.0, 10.0],
        PhiRArc::CrossPlane,
    );
    plan.theta_i_deg = Steps::List(vec![20.0, 40.0]);
    plan.validate().unwrap();
    assert_eq!(plan.count(), 6);
    assert_eq!(
        geometries(&plan),
        vec![
            [20.0, 0.0, 20.0, 170.0],
            [20.0, 0.0, 20.0, 180.0],
            [20.0, 0.0, 20.0, 190.0],
            [40.0, 0.0, 40.0, 170.0],
            [40.0, 0.0, 40.0, 180.0],
            [40.0, 0.0, 40.0, 190.0],
        ]
    );
    // The presets: 9 θr × 12 offsets × 2 analyzers; 25 offsets × 2.
    assert_eq!(ScanPlan::hemisphere_1550("1#").count(), 216);
    assert_eq!(ScanPlan::cross_plane_1550("1#").count(), 50);
    ScanPlan::hemisphere_1550("1#").validate().unwrap();
    ScanPlan::cross_plane_1550("1#").validate().unwrap();
}

/// The quick survey (θi 30°, φi 0, s) on the great circle at arc angles `alpha_deg`.
fn great_circle(alpha_deg: Vec<f64>) -> ScanPlan {
    out_of_plane(
        ThetaRGrid::even(0.0, 80.0, 10.0),
        alpha_deg,
        PhiRArc::GreatCircle,
    )
}

/// Only the moves cost time: θi, φi, θr at 10°/s, φr at 5°/s, 0.5 s of settling per axis
/// move; no read, change or per-point cost.
fn moves_only() -> Timing {
    Timing {
        axis_deg_per_s: 10.0,
        axis_speeds_deg_per_s: [10.0, 10.0, 10.0, 5.0],
        settle_s: 0.5,
        wavelength_change_s: 0.0,
        analyzer_change_s: 0.0,
        read_overhead_s: 0.0,
        wavelength_nm_per_s: 0.0,
        shutter_s: 0.0,
        point_overhead_s: 0.0,
        integration_scale: 0.0,
    }
}

#[test]
fn the_great_circle_crosses_the_plane_of_incidence_through_the_specular_direction() {
    // θi 30°, arc angles α = −45°, 0, 45° from the specular direction.
    // cos θr = cos α cos θi = (√2/2)(√3/2) = √6/4 = 0.612372…, θr = 52.238756°;
    // the offset from φi + 180° is atan2(sin α, cos α sin θi) = atan2(±1, 1/2) =
    // ±atan 2 = ±63.434949°: φr 116.565051°, 180°, 243.434949°.
    let mut plan = great_circle(vec![-45.0, 0.0, 45.0]);
    plan.validate().unwrap();
    assert_eq!(plan.count(), 3);
    let want = [
        [30.0, 0.0, 52.238756, 116.565051],
        [30.0, 0.0, 30.0, 180.0],
        [30.0, 0.0, 52.238756, 243.434949],
    ];
    let got = geometries(&plan);
    assert_eq!(got.len(), 3);
    for (g, w) in got.iter().zip(want) {
        for k in 0..4 {
            assert!((g[k] - w[k]).abs() < 1e-6, "{g:?} vs {w:?}");
        }
    }
    // θi 0: the circle through the normal perpendicular to the plane, θr = |α|
    // at φr = 180 ± 90°.
    plan.theta_i_deg = Steps::List(vec![0.0]);
    plan.phi_r.as_mut().unwrap().offsets_deg = Steps::List(vec![-20.0, 20.0]);
    let got = geometries(&plan);
    assert!(
        (got[0][2] - 20.0).abs() < 1e-12 && (got[0][3] - 90.0).abs() < 1e-12,
        "{got:?}"
    );
    assert!(
        (got[1][2] - 20.0).abs() < 1e-12 && (got[1][3] - 270.0).abs() < 1e-12,
        "{got:?}"
    );
    // Every point, at any θi and φi: its direction is |α| from the specular one and on the
    // plane through it perpendicular to the plane of incidence (normal (−cos θi, 0, sin θi)
    // in the incidence frame, x̂ along φi + 180°), to 1e-12.
    let mut wide = plan.clone();
    wide.theta_i_deg = Steps::List(vec![0.0, 5.0, 30.0, 60.0, 85.0]);
    wide.phi_i_deg = Steps::List(vec![0.0, 37.0, 200.0]);
    wide.phi_r.as_mut().unwrap().offsets_deg = Steps::Range {
        start: -89.5,
        stop: 89.5,
        step: 0.5,
    };
    wide.validate().unwrap();
    let alphas = wide.phi_r_offsets().values();
    assert_eq!(wide.count(), 5 * 3 * 359);
    for (p, &alpha) in wide.points().iter().zip(alphas.iter().cycle()) {
        let (t, r) = (p.theta_i_deg.to_radians(), p.theta_r_deg.to_radians());
        let az = (p.phi_r_deg - (p.phi_i_deg + 180.0).rem_euclid(360.0)).to_radians();
        let d = [r.sin() * az.cos(), r.sin() * az.sin(), r.cos()];
        let s = [t.sin(), 0.0, t.cos()];
        let n = [-t.cos(), 0.0, t.sin()];
        let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        assert!(
            (dot(d, s) - alpha.to_radians().cos()).abs() < 1e-12,
            "{p:?} α {alpha}"
        );
        assert!(dot(d, n).abs() < 1e-12, "{p:?} α {alpha}");
        // The sign of α is the side of the plane of incidence (ŷ).
        assert!(d[1] * alpha >= 0.0, "{p:?} α {alpha}");
        assert!(
            p.theta_r_deg < 90.0 && p.theta_r_deg >= p.theta_i_deg - 1e-12,
            "{p:?}"
        );
    }
    // The extent: θr 0 (θi 0, α 0) … acos(cos 89.5° cos 85°); φr from φi 200's
    // (200 + 180) mod 360 − 90 = −70 (θi 0, α < 0) to φi 37's 217 + 90 = 307.
    let e = wide.extent().unwrap();
    assert!(e[2].0.abs() < 1e-9, "{e:?}");
    let far = (89.5f64.to_radians().cos() * 85f64.to_radians().cos())
        .acos()
        .to_degrees();
    assert!((e[2].1 - far).abs() < 1e-9, "{e:?}");
    assert!(
        (e[3].0 + 70.0).abs() < 1e-9 && (e[3].1 - 307.0).abs() < 1e-9,
        "{e:?}"
    );
    // The preset: 25 arc angles × 2 analyzers; θr up to acos(cos 60° cos 30°) = 64.341094°.
    let preset = ScanPlan::great_circle_1550("1#");
    preset.validate().unwrap();
    assert_eq!(preset.count(), 50);
    let e = preset.extent().unwrap();
    assert!(
        (e[2].0 - 30.0).abs() < 1e-9 && (e[2].1 - 64.341_094).abs() < 1e-6,
        "{e:?}"
    );
    // atan2(sin 60°, cos 60° sin 30°) = atan(2√3) = 73.897886°: φr 106.102114 … 253.897886.
    assert!(
        (e[3].0 - 106.102_114).abs() < 1e-6 && (e[3].1 - 253.897_886).abs() < 1e-6,
        "{e:?}"
    );
}

#[test]
fn the_great_circle_estimate_sums_the_theta_r_moves_down_to_specular_and_back_up() {
    // Only the moves cost time: θi, θr at 10°/s, φr at 5°/s, 0.5 s per move.
    let timing = moves_only();
    // θi 30°, α −45, 0, 45 (θr 52.238756, 30, 52.238756; φr 116.565051, 180, 243.434949).
    // From (0,0,0,0): θi 3 + 0.5; θr 5.2238756 + 0.5; φr 23.3130102 + 0.5. Then twice
    // θr 2.2238756 + 0.5 (down to specular, back up: not 0, the net change) and φr
    // 12.6869898 + 0.5. Total 3.5 + 5.7238756 + 23.8130102 + 2 × 2.7238756
    // + 2 × 13.1869898 = 64.8586166 s.
    let arc = great_circle(vec![-45.0, 0.0, 45.0]);
    let got = arc.estimate_s(&timing, 0);
    assert!((got - 64.858_616_6).abs() < 1e-6, "{got}");
    // A resume from point 2 (at α 0): 2.7238756 + 13.1869898.
    let got = arc.estimate_s(&timing, 2);
    assert!((got - 15.910_865_4).abs() < 1e-6, "{got}");
    // Two θi with the arc outside them (order: φr, then θi): α −45 at θi 20, 40, α 45 at
    // θi 20, 40. cos θr = cos 45° cos 20° → θr 48.367…; at 40°: 57.213…; offsets ±atan2(1,
    // sin θi) = ±71.120…° (20°), ±57.265…° (40°). Counted by hand from those values below.
    let mut two = arc.clone();
    two.theta_i_deg = Steps::List(vec![20.0, 40.0]);
    two.phi_r.as_mut().unwrap().offsets_deg = Steps::List(vec![-45.0, 45.0]);
    two.order = phi_r_first();
    let dir = |t: f64, a: f64| {
        let (t, a) = (f64::to_radians(t), f64::to_radians(a));
        (
            (a.cos() * t.cos()).acos().to_degrees(),
            180.0 + a.sin().atan2(a.cos() * t.sin()).to_degrees(),
        )
    };
    let visits = [(20.0, -45.0), (40.0, -45.0), (20.0, 45.0), (40.0, 45.0)];
    let mut at = [0.0, 0.0, 0.0, 0.0];
    let mut want = 0.0;
    for (t, a) in visits {
        let (r, f) = dir(t, a);
        let to = [t, 0.0, r, f];
        want += timing.moves_s(at, to);
        at = to;
    }
    let got = two.estimate_s(&timing, 0);
    assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    assert_eq!(two.points().len(), 4);
}

#[test]
fn the_estimate_includes_the_detector_azimuth_moves() {
    let timing = moves_only();
    // Cross-plane, θi 30°, offsets −10, 0, 10: from the reference (0,0,0,0)
    // to (30, 0, 30, 170): θi 3 + 0.5, θr 3 + 0.5, φr 34 + 0.5; then φr
    // 170 → 180 → 190, 2 + 0.5 each: 46.5 s.
    let arc = out_of_plane(
        ThetaRGrid::even(0.0, 80.0, 10.0),
        vec![-10.0, 0.0, 10.0],
        PhiRArc::CrossPlane,
    );
    assert!(
        (arc.estimate_s(&timing, 0) - 46.5).abs() < 1e-9,
        "{}",
        arc.estimate_s(&timing, 0)
    );
    // In plane the same θi and θr: 3.5 + 3.5 + φr 0 → 180 (36.5) = 43.5 s.
    let mut in_plane = arc.clone();
    in_plane.phi_r = None;
    in_plane.theta_r = ThetaRGrid::even(30.0, 30.0, 1.0);
    assert!((in_plane.estimate_s(&timing, 0) - 43.5).abs() < 1e-9);
    // Hemisphere θr 0, 10 × offsets 0, 90: (30,0,0,180): θi 3.5, φr 36.5;
    // → (…,0,270): 18.5; → (…,10,180): θr 1.5 + φr 18.5; → (…,10,270):
    // 18.5. 97 s.
    let hemi = out_of_plane(
        ThetaRGrid::even(0.0, 10.0, 10.0),
        vec![0.0, 90.0],
        PhiRArc::Hemisphere,
    );
    assert_eq!(hemi.count(), 4);
    assert!(
        (hemi.estimate_s(&timing, 0) - 97.0).abs() < 1e-9,
        "{}",
        hemi.estimate_s(&timing, 0)
    );
    // From point 2 on (a resume): at (…,0,270), → (…,10,180) and (…,10,270).
    assert!((hemi.estimate_s(&timing, 2) - 38.5).abs() < 1e-9);
}

#[test]
fn out_of_plane_plans_refuse_what_cannot_be_measured_by_field() {
    let arc = |offsets: Vec<f64>| {
        out_of_plane(
            ThetaRGrid::even(0.0, 80.0, 10.0),
            offsets,
            PhiRArc::Hemisphere,
        )
    };
    let e = arc(vec![0.0, 190.0]).validate().unwrap_err();
    assert_eq!(e.field, "phi_r.offsets_deg", "{e}");
    assert!(e.message.contains("190"), "{e}");
    let e = arc(vec![f64::NAN]).validate().unwrap_err();
    assert_eq!(e.field, "phi_r.offsets_deg", "{e}");
    let e = arc(vec![]).validate().unwrap_err();
    assert_eq!(e.field, "phi_r.offsets_deg", "{e}");
    // A hemisphere over signed θr would measure every direction twice.
    let mut p = arc(vec![0.0]);
    p.theta_r = ThetaRGrid::even(-10.0, 80.0, 10.0);
    assert_eq!(p.validate().unwrap_err().field, "theta_r");
    // The cross-plane arc at normal incidence is one direction.
    let mut p = arc(vec![0.0, 10.0]);
    p.phi_r.as_mut().unwrap().arc = PhiRArc::CrossPlane;
    p.theta_i_deg = Steps::List(vec![0.0, 30.0]);
    assert_eq!(p.validate().unwrap_err().field, "theta_i_deg");
    // The great circle: |α| < 90° (θr reaches 90° at the horizon), at any θi (0 too).
    let mut p = arc(vec![-10.0, 90.0]);
    p.phi_r.as_mut().unwrap().arc = PhiRArc::GreatCircle;
    let e = p.validate().unwrap_err();
    assert_eq!(e.field, "phi_r.offsets_deg", "{e}");
    assert!(
        e.message.contains("90") && e.message.contains("horizon"),
        "{e}"
    );
    p.phi_r.as_mut().unwrap().offsets_deg = Steps::List(vec![-90.0, 10.0]);
    assert_eq!(p.validate().unwrap_err().field, "phi_r.offsets_deg");
    p.phi_r.as_mut().unwrap().offsets_deg = Steps::List(vec![-89.9, 89.9]);
    p.theta_i_deg = Steps::List(vec![0.0, 30.0]);
    p.validate().unwrap();
    // Its soft limits: θr up to acos(cos 80° cos 30°) = 81.35° against θr ≤ 80°; φr at
    // φi 120°: 300 + atan2(sin 80°, cos 80° sin 30°) = 300 + 84.96° past 360°.
    p.phi_r.as_mut().unwrap().offsets_deg = Steps::List(vec![-80.0, 80.0]);
    p.theta_i_deg = Steps::List(vec![30.0]);
    // θr's soft limit ±`theta_r`, the others θi ±90°, φi and φr 0..360°.
    let limits = |theta_r: f64| PlanLimits {
        axes: [
            (-90.0, 90.0),
            (0.0, 360.0),
            (-theta_r, theta_r),
            (0.0, 360.0),
        ],
        ..PlanLimits::default()
    };
    let (tight, loose) = (limits(80.0), limits(90.0));
    for (p_i, lim, field, at) in [
        (0.0, &tight, "theta_r", "81.35"),
        (120.0, &loose, "phi_r", "384.96"),
    ] {
        p.phi_i_deg = Steps::List(vec![p_i]);
        let e = p.check_limits(lim).unwrap_err();
        assert_eq!(e.field, field, "{e}");
        assert!(e.message.contains(at), "{e}");
    }
    p.phi_i_deg = Steps::List(vec![0.0]);
    p.check_limits(&loose).unwrap();
    // φr named twice in the order.
    let mut p = arc(vec![0.0]);
    p.order.push(Dim::PhiR);
    p.order.push(Dim::PhiR);
    assert_eq!(p.validate().unwrap_err().field, "order");
    // Soft limits: φi 90° puts φr at 270 + 120 = 390°, past [0, 360].
    let mut p = arc(vec![0.0, 120.0]);
    p.phi_i_deg = Steps::List(vec![90.0]);
    p.validate().unwrap();
    let limits = PlanLimits {
        axes: [(-90.0, 90.0), (0.0, 360.0), (-90.0, 90.0), (0.0, 360.0)],
        ..PlanLimits::default()
    };
    let e = p.check_limits(&limits).unwrap_err();
    assert_eq!(e.field, "phi_r", "{e}");
    assert!(e.message.contains("390"), "{e}");
    p.phi_i_deg = Steps::List(vec![0.0]);
    p.check_limits(&limits).unwrap();
}

#[test]
fn a_plan_without_phi_r_reads_as_before_and_out_of_plane_plans_round_trip() {
    // A plan file as written before φr existed.
    let old = r#"{"name":"quick","sample":"4#","wavelengths_nm":[1550.0],
        "theta_i_deg":[30.0],
        "theta_r":{"min_deg":28.0,"max_deg":32.0,"fine_step_deg":1.0,"coarse_step_deg":2.0,"fine_half_width_deg":0.0},
        "phi_i_deg":[0.0],"polarizations":["s"],
        "order":["theta_i","phi_i","theta_r","polarization","wavelength"],
        "integration_ms":50.0,"averages":1,"repeats":1}"#;
    let plan: ScanPlan = serde_json::from_str(old).unwrap();
    assert_eq!(plan.phi_r, None);
    plan.validate().unwrap();
    assert_eq!(
        geometries(&plan),
        vec![
            [30.0, 0.0, 28.0, 180.0],
            [30.0, 0.0, 30.0, 180.0],
            [30.0, 0.0, 32.0, 180.0]
        ]
    );
    // Written again, it has no φr field (older readers still read it).
    let again = serde_json::to_string(&plan).unwrap();
    assert!(!again.contains("phi_r"), "{again}");
    // Out of plane, the JSON form and back.
    let json = r#"{"sample":"4#","wavelengths_nm":[1550.0],"theta_i_deg":[30.0],
        "theta_r":{"min_deg":0.0,"max_deg":80.0,"fine_step_deg":10.0,"coarse_step_deg":10.0,"fine_half_width_deg":0.0},
        "phi_r":{"offsets_deg":{"start":-60.0,"stop":60.0,"step":30.0},"arc":"cross_plane"},
        "polarizations":["s","p"],"integration_ms":50.0}"#;
    let plan: ScanPlan = serde_json::from_str(json).unwrap();
    assert_eq!(
        plan.phi_r,
        Some(PhiRGrid {
            offsets_deg: Steps::Range {
                start: -60.0,
                stop: 60.0,
                step: 30.0
            },
            arc: PhiRArc::CrossPlane
        })
    );
    assert_eq!(plan.count(), 10);
    let back: ScanPlan = serde_json::from_str(&serde_json::to_string(&plan).unwrap()).unwrap();
    assert_eq!(back, plan);
    // The great circle's name on the wire.
    let gc: PhiRGrid =
        serde_json::from_str(r#"{"offsets_deg":[-30.0,30.0],"arc":"great_circle"}"#).unwrap();
    assert_eq!(gc.arc, PhiRArc::GreatCircle);
    assert!(
        serde_json::to_string(&gc)
            .unwrap()
            .contains(r#""arc":"great_circle""#)
    );
    // `arc` defaults to the hemisphere.
    let hemi: PhiRGrid = serde_json::from_str(r#"{"offsets_deg":[0.0,90.0]}"#).unwrap();
    assert_eq!(hemi.arc, PhiRArc::Hemisphere);
    // A bad arc names itself.
    let e = serde_json::from_str::<PhiRGrid>(r#"{"offsets_deg":[0.0],"arc":"sideways"}"#)
        .unwrap_err()
        .to_string();
    assert!(e.contains("sideways"), "{e}");
}
