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
    slow.order = vec![
        Dim::PhiR,
        Dim::ThetaI,
        Dim::PhiI,
        Dim::ThetaR,
        Dim::Polarization,
        Dim::Wavelength,
    ];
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

#[test]
fn the_estimate_includes_the_detector_azimuth_moves() {
    // Only the moves cost time: θi, φi, θr at 10°/s, φr at 5°/s, 0.5 s of
    // settling per axis move; no read, change or per-point cost.
    let timing = Timing {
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
    };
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
    // `arc` defaults to the hemisphere.
    let hemi: PhiRGrid = serde_json::from_str(r#"{"offsets_deg":[0.0,90.0]}"#).unwrap();
    assert_eq!(hemi.arc, PhiRArc::Hemisphere);
    // A bad arc names itself.
    let e = serde_json::from_str::<PhiRGrid>(r#"{"offsets_deg":[0.0],"arc":"sideways"}"#)
        .unwrap_err()
        .to_string();
    assert!(e.contains("sideways"), "{e}");
}
