//! The Lab view's decisions (web/src/lab.rs), natively: the plan form ↔
//! plan, the presets' counts against hand counts, the follower's points by
//! seq and the live chart's rows against hand-computed means.
#![cfg(not(target_arch = "wasm32"))]

use plotters::prelude::{IntoDrawingArea, SVGBackend};
use specula_brdf::UncertaintyConstants;
use specula_protocol::{
    Event, Polarization, Reply, ScanPlan, ScanPoint, ServerMessage, Steps, ThetaRGrid, encode,
};
use specula_web::lab::{PlanForm, ScanFollower, error_text};

#[test]
fn the_presets_count_what_a_hand_count_gives_and_survive_the_form() {
    // Quick survey: θr 0..88° by 2°, by 1° within ±10° of the specular 30°.
    // Coarse 0, 2, …, 88 is 45 angles, 11 of them (20 … 40) inside the fine
    // window; fine 20 … 40 by 1° is 21: 34 + 21 = 55, times s and p = 110.
    let quick = ScanPlan::quick_survey_1550("4#");
    assert_eq!(quick.count(), 110);
    // Through the form and back: the same plan, so the same count.
    let form = PlanForm::from_plan(&quick);
    assert_eq!(form.lambda, "1550");
    assert_eq!(form.polarizations, ["s", "p"]);
    assert_eq!(form.to_plan().unwrap(), quick);
    let paper = ScanPlan::paper_full_grid("2#");
    assert_eq!(PlanForm::from_plan(&paper).lambda, "1200:2400:5");
    assert_eq!(PlanForm::from_plan(&paper).to_plan().unwrap(), paper);
}

#[test]
fn the_out_of_plane_presets_count_by_hand_and_survive_the_form() {
    // Hemisphere: θr 0..80° by 10° (9; the specular 30° is on that grid) × offsets
    // −180..150° by 30° (12) × s, p = 216. Cross-plane arc: −60..60° by 5° (25) × 2 = 50.
    let hemi = ScanPlan::hemisphere_1550("4#");
    assert_eq!(hemi.count(), 216);
    let form = PlanForm::from_plan(&hemi);
    assert_eq!(
        (form.phi_r_arc.as_str(), form.phi_r.as_str()),
        ("hemisphere", "-180:150:30")
    );
    assert_eq!(form.to_plan().unwrap(), hemi);
    let arc = ScanPlan::cross_plane_1550("4#");
    assert_eq!(arc.count(), 50);
    let form = PlanForm::from_plan(&arc);
    assert_eq!(
        (form.phi_r_arc.as_str(), form.phi_r.as_str()),
        ("cross_plane", "-60:60:5")
    );
    assert_eq!(form.to_plan().unwrap(), arc);
    // The quick survey's form with a typed cross-plane arc of three offsets: 3 × 2.
    let mut f = PlanForm::from_plan(&ScanPlan::quick_survey_1550("4#"));
    assert_eq!(f.phi_r_arc, "in_plane");
    f.phi_r_arc = "cross_plane".into();
    f.phi_r = "-20, 0, 20".into();
    let plan = f.to_plan().unwrap();
    assert_eq!(plan.count(), 6);
    assert_eq!(
        plan.points()
            .iter()
            .map(|p| (p.theta_r_deg, p.phi_r_deg))
            .collect::<Vec<_>>(),
        [
            (30.0, 160.0),
            (30.0, 160.0),
            (30.0, 180.0),
            (30.0, 180.0),
            (30.0, 200.0),
            (30.0, 200.0)
        ]
    );
    // Errors name the form's field, or the plan's.
    f.phi_r = "-20, x".into();
    assert!(
        f.to_plan()
            .unwrap_err()
            .starts_with("φr offsets: not a list")
    );
    f.phi_r = "200".into();
    let e = f.to_plan().unwrap_err();
    assert!(e.contains("phi_r.offsets_deg"), "{e}");
    f.phi_r_arc = "sideways".into();
    assert!(f.to_plan().unwrap_err().starts_with("φr: “sideways”"));
}

#[test]
fn the_great_circle_preset_counts_by_hand_and_the_form_types_it() {
    // Arc angles −60..60° by 5° (25) × s, p = 50.
    let gc = ScanPlan::great_circle_1550("4#");
    assert_eq!(gc.count(), 50);
    let form = PlanForm::from_plan(&gc);
    assert_eq!(
        (form.phi_r_arc.as_str(), form.phi_r.as_str()),
        ("great_circle", "-60:60:5")
    );
    assert_eq!(form.to_plan().unwrap(), gc);
    // Typed on the quick survey's form: α −45, 0, 45 at θi 30°: θr = acos(cos 45° cos 30°)
    // = acos(√6/4) = 52.238756°, φr = 180 ± atan2(1, 1/2) = 180 ± 63.434949°.
    let mut f = PlanForm::from_plan(&ScanPlan::quick_survey_1550("4#"));
    f.phi_r_arc = "great_circle".into();
    f.phi_r = "-45, 0, 45".into();
    let plan = f.to_plan().unwrap();
    let got: Vec<(f64, f64)> = plan
        .points()
        .iter()
        .map(|p| (p.theta_r_deg, p.phi_r_deg))
        .collect();
    let want = [
        (52.238_756, 116.565_051),
        (52.238_756, 116.565_051),
        (30.0, 180.0),
        (30.0, 180.0),
        (52.238_756, 243.434_949),
        (52.238_756, 243.434_949),
    ];
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(want) {
        assert!(
            (g.0 - w.0).abs() < 1e-6 && (g.1 - w.1).abs() < 1e-6,
            "{g:?} vs {w:?}"
        );
    }
    // |α| = 90° is the horizon: refused by the plan's field.
    f.phi_r = "-90, 0".into();
    let e = f.to_plan().unwrap_err();
    assert!(
        e.contains("phi_r.offsets_deg") && e.contains("horizon"),
        "{e}"
    );
}

#[test]
fn random_plans_survive_the_form_with_their_count() {
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = |n: u64| {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng % n
    };
    for _ in 0..200 {
        let lambdas = if next(2) == 0 {
            Steps::List(
                (0..1 + next(4))
                    .map(|i| 1200.0 + 100.0 * i as f64)
                    .collect(),
            )
        } else {
            Steps::Range {
                start: 1200.0,
                stop: 1200.0 + 50.0 * next(20) as f64,
                step: 5.0 * (1 + next(4)) as f64,
            }
        };
        let plan = ScanPlan {
            name: format!("random {}", next(1000)),
            sample: "3#".into(),
            wavelengths_nm: lambdas,
            theta_i_deg: Steps::List((0..1 + next(3)).map(|i| 10.0 + 15.0 * i as f64).collect()),
            phi_i_deg: Steps::List(vec![0.0]),
            phi_r: None,
            theta_r: ThetaRGrid {
                min_deg: -(next(90) as f64),
                max_deg: 1.0 + next(89) as f64,
                fine_step_deg: 0.25 * (1 + next(4)) as f64,
                coarse_step_deg: 0.5 * (1 + next(8)) as f64,
                fine_half_width_deg: next(15) as f64,
            },
            polarizations: [
                vec![Polarization::S],
                vec![Polarization::P, Polarization::S],
                vec![Polarization::Unpolarized],
            ][next(3) as usize]
                .clone(),
            repeats: 1 + next(3) as u32,
            ..ScanPlan::quick_survey_1550("3#")
        };
        if plan.validate().is_err() {
            continue;
        }
        let back = PlanForm::from_plan(&plan).to_plan().unwrap();
        assert_eq!(back, plan);
        assert_eq!(back.count(), plan.count());
    }
}

#[test]
fn a_wrong_field_is_named_as_the_form_labels_it() {
    let good = PlanForm::from_plan(&ScanPlan::quick_survey_1550("4#"));
    type Spoil = fn(&mut PlanForm);
    let cases: [(Spoil, &str); 9] = [
        (|f| f.lambda = String::new(), "λ: enter a value"),
        (
            |f| f.lambda = "1200:2400".into(),
            "λ: a range is start:stop:step",
        ),
        (|f| f.theta_i = "10:20:0".into(), "θi: the step must be > 0"),
        (|f| f.theta_i = "10, x".into(), "θi: not a list of numbers"),
        (|f| f.sample = " ".into(), "Sample: enter the sample’s id"),
        (
            |f| f.polarizations.clear(),
            "Analyzers: choose at least one",
        ),
        (
            |f| f.order = "theta_i, lambda".into(),
            "Order: “lambda” is not one of",
        ),
        (|f| f.tr_min = "x".into(), "θr min: enter a number"),
        (|f| f.repeats = "-2".into(), "Repeats: enter a whole number"),
    ];
    for (spoil, want) in cases {
        let mut f = good.clone();
        spoil(&mut f);
        let e = f.to_plan().unwrap_err();
        assert!(e.contains(want), "{e:?} should say {want:?}");
    }
}

#[test]
fn error_replies_get_their_headline() {
    assert_eq!(
        error_text("limit", "θr 95° is outside [-90°, 90°]"),
        "Refused (outside the limits): θr 95° is outside [-90°, 90°]"
    );
    assert_eq!(error_text("disconnected", "x"), "Not sent: x");
    assert_eq!(error_text("teapot", "x"), "Error (teapot): x");
}

/// A point at θi = 30°, 1550 nm, s, in the plane of incidence.
fn point(seq: u64, theta_r_deg: f64, repeat: u32, brdf: f64) -> ScanPoint {
    let mut p: ScanPoint = serde_json::from_str(
        r#"{"seq":0,"theta_i_deg":30,"phi_i_deg":0,"theta_r_deg":0,"phi_r_deg":180,
            "lambda_nm":1550,"polarization":"s","repeat":0,"signal":0,"dark":0,
            "reference":1,"brdf":0}"#,
    )
    .unwrap();
    (p.seq, p.theta_r_deg, p.repeat, p.brdf) = (seq, theta_r_deg, repeat, brdf);
    p
}

fn event(scan_id: &str, p: ScanPoint) -> String {
    encode(&ServerMessage::event(Event::Point {
        scan_id: scan_id.into(),
        point: p,
    }))
}

fn points_reply(scan_id: &str, points: Vec<ScanPoint>) -> String {
    encode(&ServerMessage::ok(
        7,
        Reply::Points {
            scan_id: scan_id.into(),
            points,
            next_seq: 0,
            more: false,
        },
    ))
}

#[test]
fn the_follower_keeps_each_seq_once_and_says_where_a_fill_starts() {
    let mut f = ScanFollower::new("a");
    assert_eq!(f.take_frame(&event("a", point(0, 10.0, 0, 1.0))), 1);
    // Seq 2 before 1: a hole (a lost event) — fill from 1.
    assert_eq!(f.take_frame(&event("a", point(2, 12.0, 0, 1.0))), 1);
    assert!(f.has_gap());
    assert_eq!(f.contig(), 1.0);
    // Another scan's frames, other frames and garbage are not its points.
    assert_eq!(f.take_frame(&event("b", point(1, 11.0, 0, 1.0))), 0);
    assert_eq!(
        f.take_frame(&points_reply("b", vec![point(1, 11.0, 0, 1.0)])),
        0
    );
    assert_eq!(
        f.take_frame(r#"{"type":"event","v":1,"event":"control","controller":null}"#),
        0
    );
    assert_eq!(f.take_frame("{"), 0);
    // The fill's reply brings 1 and 2 again: only 1 is new.
    let fill = points_reply("a", vec![point(1, 11.0, 0, 1.0), point(2, 12.0, 0, 1.0)]);
    assert_eq!(f.take_frame(&fill), 1);
    assert!(!f.has_gap());
    assert_eq!(f.contig(), 3.0);
    assert_eq!(f.seqs(), [0.0, 1.0, 2.0]);
    assert_eq!(f.have(), 3.0);
}

#[test]
fn the_live_chart_has_the_exports_rows_repeats_averaged() {
    let mut f = ScanFollower::new("a");
    f.set_sample("4#");
    // θr 10°: three repeats 1, 2, 3 → mean 2, σ = s/√n = 1/√3 (hand computed).
    // θr 12°: BRDF 0 (not drawable on a log axis). θr 14°: one reading 0.5.
    let pts = [
        point(0, 10.0, 0, 1.0),
        point(1, 10.0, 1, 2.0),
        point(2, 10.0, 2, 3.0),
        point(3, 12.0, 0, 0.0),
        point(4, 14.0, 0, 0.5),
    ];
    // Out of order, as a resume measuring a lost seq would deliver them.
    for i in [4usize, 0, 2, 1, 3] {
        f.take_frame(&event("a", pts[i].clone()));
    }
    let ds = f.chart_dataset(30.0, Some(1550.0)).unwrap();
    let rows: Vec<_> = ds.points().collect();
    assert_eq!(rows.len(), 2, "{rows:?}");
    assert_eq!((rows[0].theta_r_deg, rows[1].theta_r_deg), (10.0, 14.0));
    assert!((rows[0].brdf - 2.0).abs() < 1e-15);
    assert!((rows[0].sigma.unwrap() - 1.0 / 3f64.sqrt()).abs() < 1e-15);
    assert_eq!((rows[1].brdf, rows[1].sigma), (0.5, None));
    assert_eq!(ds.samples()[0].id, "4#");
    // Nothing at another θi.
    assert!(f.chart_dataset(45.0, None).unwrap().is_empty());
}

#[test]
fn out_of_plane_points_reach_the_live_chart_with_their_azimuths_and_draw() {
    use plotters::prelude::*;
    // A hemisphere's first points: θr 10°, 20° at φr 150°, 180° (in plane), 210°.
    let mut f = ScanFollower::new("a");
    f.set_sample("4#");
    let mut seq = 0;
    for tr in [10.0, 20.0] {
        for phi_r in [150.0, 180.0, 210.0] {
            let mut p = point(seq, tr, 0, (seq + 1) as f64);
            p.phi_r_deg = phi_r;
            f.take_frame(&event("a", p));
            seq += 1;
        }
    }
    let ds = f.chart_dataset(30.0, Some(1550.0)).unwrap();
    let rows: Vec<_> = ds.points().collect();
    assert_eq!(rows.len(), 6, "one row per geometry: {rows:?}");
    let got: Vec<(f64, f64, f64)> = rows
        .iter()
        .map(|r| (r.theta_r_deg, r.phi_r_deg, r.brdf))
        .collect();
    assert_eq!(
        got,
        [
            (10.0, 150.0, 1.0),
            (10.0, 180.0, 2.0),
            (10.0, 210.0, 3.0),
            (20.0, 150.0, 4.0),
            (20.0, 180.0, 5.0),
            (20.0, 210.0, 6.0),
        ]
    );
    // The curve view draws them without an error (its in-plane curves are its business).
    let mut ex = specula_web::Explorer::new();
    let h = ex.add("scan a", ds, String::new());
    let mut view = specula_web::PageView::of_kind("curves", h).unwrap();
    if let specula_web::View::Curves(at) = &mut view.view {
        at.lambda_nm = 1550.0;
        at.theta_i_deg = 30.0;
    }
    specula_charts::register_embedded_font();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 560)).into_drawing_area();
        ex.draw_kept(&root, &view, 1.0).unwrap();
    }
    assert!(svg.contains("<svg"));
}

/// The page's scripts, by name.
fn script(name: &str) -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/").to_string() + name).unwrap()
}

#[test]
fn the_scripts_keep_no_protocol_of_their_own_and_parse_files_only_in_workers() {
    let lab = script("lab.js");
    // Protocol constants and tables come from Rust (lab.rs).
    assert!(
        !lab.contains("PROTOCOL"),
        "lab.js defines the protocol version"
    );
    assert!(!lab.contains("v: 1"), "lab.js writes the protocol version");
    for code in specula_protocol::ErrorCode::ALL {
        assert!(
            !lab.contains(code.headline()),
            "lab.js words error {:?} itself",
            code.as_str()
        );
    }
    // No CSV writer, no plan arithmetic, no preset values of its own.
    assert!(!lab.contains("brdf_sr"), "lab.js writes CSV");
    assert!(
        !lab.contains("fine_half_width_deg"),
        "lab.js does plan arithmetic"
    );
    assert!(!lab.contains("1550]"), "lab.js has a preset of its own");
    // "The page's main thread never parses a file": only the worker does.
    for page in ["app.js", "lab.js", "offline.js"] {
        assert!(!script(page).contains("parse_file"), "{page} parses a file");
    }
    assert!(script("worker.js").contains("parse_file"));
}

/// A scan for the run's reduction: θi = 0° and 10°, θr = 10°, 12°, 14° at 1550 nm (s),
/// three repeats each, L_o = 1000, L_dark = 0, Ω_r = 1e-3 sr, so that D = (L_o − L_dark)
/// Ω_r cos θi = cos θi and each signal is f · cos θi.
fn reduced_scan() -> Vec<ScanPoint> {
    let mut out = Vec::new();
    let mut seq = 0;
    for (theta_i, scale) in [(0.0, 1.0), (10.0, 1.5)] {
        for (theta_r, reads) in [
            (10.0, [0.9, 1.0, 1.1]),
            (12.0, [2.0, 2.0, 2.0]),
            (14.0, [4.0, 3.9, 4.1]),
        ] {
            for (j, f) in reads.into_iter().enumerate() {
                let mut p = point(seq, theta_r, j as u32, f * scale);
                p.theta_i_deg = theta_i;
                p.signal = f * scale * f64::cos(f64::to_radians(theta_i));
                p.reference = 1000.0;
                out.push(p);
                seq += 1;
            }
        }
    }
    out
}

/// The profile's constants: u(Ω_r)/Ω_r = 1 %, and u(θi) when given.
fn constants(theta_i_deg: Option<f64>) -> UncertaintyConstants {
    UncertaintyConstants {
        omega_r_rel: Some(0.01),
        theta_i_deg,
        ..UncertaintyConstants::default()
    }
}

fn reduced_reply(scan_id: &str, uncertainty: Option<UncertaintyConstants>) -> String {
    let scan = serde_json::from_value(serde_json::json!({
        "scan_id": scan_id, "name": "t", "sample": "4#", "state": "running",
        "reason": null, "done": 18, "total": 18
    }))
    .unwrap();
    encode(&ServerMessage::ok(
        3,
        Reply::Scan {
            scan,
            plan: ScanPlan::quick_survey_1550("4#"),
            references: vec![specula_protocol::ReferenceReading {
                lambda_nm: 1550.0,
                polarization: Polarization::S,
                l_o: 1000.0,
                l_dark: 0.0,
                l_o_u: 2.0,
                l_dark_u: 0.0,
                reads: 3,
            }],
            omega_r_sr: Some(1e-3),
            uncertainty,
            response: None,
        },
    ))
}

#[test]
fn the_live_chart_with_the_runs_reduction_is_the_export() {
    let pts = reduced_scan();
    let mut f = ScanFollower::new("a");
    f.set_sample("4#");
    for p in &pts {
        f.take_frame(&event("a", p.clone()));
    }
    assert!(!f.has_reduction());
    let reply = reduced_reply("a", Some(constants(Some(0.1))));
    // Another scan's reply is not this one's reduction.
    assert_eq!(f.take_frame(&reduced_reply("b", None)), 0);
    assert!(!f.has_reduction());
    assert_eq!(f.take_frame(&reply), 0);
    assert!(f.has_reduction());
    // The export's conversion of the same points with the same reduction.
    let constants = constants(Some(0.1));
    let refs = [specula_protocol::ReferenceReading {
        lambda_nm: 1550.0,
        polarization: Polarization::S,
        l_o: 1000.0,
        l_dark: 0.0,
        l_o_u: 2.0,
        l_dark_u: 0.0,
        reads: 3,
    }];
    let run = specula_protocol::RunReduction {
        omega_r_sr: 1e-3,
        references: &refs,
        uncertainty: Some(&constants),
    };
    let export = specula_protocol::scan_dataset("4#", &pts, Some(&run)).unwrap();
    let chart = f.chart_dataset(0.0, Some(1550.0)).unwrap();
    let want: Vec<_> = export.points().filter(|p| p.theta_i_deg == 0.0).collect();
    let got: Vec<_> = chart.points().collect();
    assert_eq!(got.len(), 3);
    assert_eq!(got, want, "the live chart's rows are the export's");
    for (row, f) in got.iter().zip([1.0, 2.0, 4.0]) {
        assert!((row.brdf - f).abs() < 1e-12);
        // By hand, shared: Ω_r (0.01 f) and L_o (f/1000 · 2), quadrature.
        let u_run = (0.01 * f).hypot(f * 2.0 / 1000.0);
        assert!((row.sigma_run.unwrap() - u_run).abs() < 1e-12, "{row:?}");
        // Per point: the repeats' s/√n and θi's slope toward θi = 10° (f · 0.5 / 10° ·
        // 0.1°), with Eq. (1)'s own cos θi term, sin 0° = 0.
        let s = if f == 2.0 { 0.0 } else { 0.1 / 3f64.sqrt() };
        let u_point = s.hypot(0.5 * f / 10.0 * 0.1);
        assert!(
            (row.sigma.unwrap() - u_point).abs() < 1e-12,
            "{row:?} vs {u_point}"
        );
    }
    // The CSV the page's console shows has the σ_run column filled.
    let csv = f.chart_rows_csv(0.0, Some(1550.0)).unwrap();
    assert!(csv.contains("sigma_run_sr"), "{csv}");
}

#[test]
fn a_points_budget_lists_its_components_and_their_shares() {
    let pts = reduced_scan();
    let mut f = ScanFollower::new("a");
    f.set_sample("4#");
    for p in &pts {
        f.take_frame(&event("a", p.clone()));
    }
    // Before the get_scan reply: σ = s/√n of the repeats only, σ_run not characterised.
    let b = f.budget_at_seq(1.0).unwrap().unwrap();
    assert!((b.brdf() - 1.0).abs() < 1e-12);
    assert!((b.u_combined() - 0.1 / 3f64.sqrt()).abs() < 1e-12);
    assert_eq!(b.not_characterised(), ["σ_run (shared by the run)"]);
    f.take_frame(&reduced_reply("a", Some(constants(None))));
    // Seq 1 is the second repeat of θi = 0°, θr = 10° (f = 1).
    let b = f.budget_at_seq(1.0).unwrap().unwrap();
    assert!(b.what().contains("θr = 10°"), "{}", b.what());
    assert!(b.what().contains("3 repeats"), "{}", b.what());
    // By hand: u(L_r) = 0.1/√3 (D = 1), u(L_o) = f/1000 · 2, u(Ω_r) = 0.01 f.
    let (a, o, w) = (0.1 / 3f64.sqrt(), 2.0 / 1000.0, 0.01);
    let uc2 = a * a + o * o + w * w;
    assert!((b.u_combined() - uc2.sqrt()).abs() < 1e-12);
    assert!((b.expanded() - 2.0 * uc2.sqrt()).abs() < 1e-12);
    assert!((b.u_run() - o.hypot(w)).abs() < 1e-12);
    let lines: Vec<_> = (0..b.len()).map(|i| b.line(i).unwrap()).collect();
    let share = |name: &str| lines.iter().find(|l| l.name() == name).unwrap().share();
    assert!((share("l_r") - a * a / uc2).abs() < 1e-12);
    assert!((share("omega_r") - w * w / uc2).abs() < 1e-12);
    assert!((share("l_o") - o * o / uc2).abs() < 1e-12);
    let total: f64 = lines.iter().map(|l| l.share()).sum();
    assert!((total - 1.0).abs() < 1e-12);
    // What the profile gives no value for is listed as such.
    let omega = lines.iter().find(|l| l.name() == "omega_r").unwrap();
    assert_eq!(
        (omega.evaluation(), omega.scope()),
        ("B".into(), "run".into())
    );
    let theta_r = lines.iter().find(|l| l.name() == "theta_r").unwrap();
    assert!(!theta_r.characterised());
    assert_eq!(theta_r.text(), "θr encoder: not characterised");
    assert!(b.not_characterised().contains(&"θr encoder".to_string()));
    assert!(b.summary().starts_with("f = 1"), "{}", b.summary());
    assert!(b.summary().contains(" ± "), "{}", b.summary());
    // The latest point (seq 17: θi = 10°, θr = 14°, f = 4 × 1.5 = 6).
    let latest = f.latest_budget().unwrap().unwrap();
    assert!((latest.brdf() - 6.0).abs() < 1e-12);
    assert!(latest.what().contains("θi = 10°"));
    // Its σ and σ_run are the export's.
    let export = f.chart_dataset(10.0, Some(1550.0)).unwrap();
    let row = export.points().find(|p| p.theta_r_deg == 14.0).unwrap();
    assert!((latest.u_point() - row.sigma.unwrap()).abs() < 1e-15);
    assert!((latest.u_run() - row.sigma_run.unwrap()).abs() < 1e-15);
    // No point there: none.
    assert!(f.budget_at_seq(99.0).unwrap().is_none());
}

#[test]
fn the_budget_under_the_pointer_is_the_drawn_points() {
    use plotters::prelude::*;
    let pts = reduced_scan();
    let mut f = ScanFollower::new("a");
    f.set_sample("4#");
    for p in &pts {
        f.take_frame(&event("a", p.clone()));
    }
    f.take_frame(&reduced_reply("a", Some(constants(None))));
    let mut ex = specula_web::Explorer::new();
    let h = ex.add(
        "scan a",
        f.chart_dataset(0.0, Some(1550.0)).unwrap(),
        String::new(),
    );
    let mut view = specula_web::PageView::of_kind("curves", h).unwrap();
    if let specula_web::View::Curves(at) = &mut view.view {
        at.lambda_nm = 1550.0;
        at.theta_i_deg = 0.0;
    }
    specula_charts::register_embedded_font();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 560)).into_drawing_area();
        ex.draw_kept(&root, &view, 1.0).unwrap();
    }
    let targets: Vec<serde_json::Value> =
        serde_json::from_str(&ex.hover_targets().unwrap()).unwrap();
    let at12 = targets
        .iter()
        .find(|t| t["text"].as_str().unwrap().contains("θr = 12.0"))
        .unwrap_or_else(|| panic!("{targets:?}"));
    let (x, y) = (at12["x"].as_f64().unwrap(), at12["y"].as_f64().unwrap());
    let b = f.budget_under(&ex, x + 2.0, y - 1.0).unwrap().unwrap();
    assert!(b.what().contains("θr = 12°"), "{}", b.what());
    assert!((b.brdf() - 2.0).abs() < 1e-12);
    // The plain dataset's budget of the same point: its σ and σ_run.
    let d = ex.budget_under(x, y).unwrap();
    assert!((d.u_point() - b.u_point()).abs() < 1e-15);
    assert!((d.u_run() - b.u_run()).abs() < 1e-15);
    let shares: Vec<f64> = (0..d.len()).map(|i| d.line(i).unwrap().share()).collect();
    let uc2 = b.u_point().powi(2) + b.u_run().powi(2);
    assert!((shares[0] - b.u_point().powi(2) / uc2).abs() < 1e-12);
    assert!((shares[1] - b.u_run().powi(2) / uc2).abs() < 1e-12);
    // Far from every point: none.
    assert!(f.budget_under(&ex, -500.0, -500.0).unwrap().is_none());
    assert!(ex.budget_under(-500.0, -500.0).is_none());
}

#[test]
fn a_reply_from_before_the_references_asks_for_another() {
    let mut f = ScanFollower::new("a");
    assert!(f.wants_reduction(), "no reply yet");
    // The reply at the scan's start: no references measured yet, no points held.
    let mut early: ServerMessage = serde_json::from_str(&reduced_reply("a", None)).unwrap();
    if let ServerMessage::Reply {
        outcome: specula_protocol::Outcome::Ok(Reply::Scan { references, .. }),
        ..
    } = &mut early
    {
        references.clear();
    }
    f.take_frame(&encode(&early));
    assert!(f.has_reduction());
    assert!(!f.wants_reduction(), "no point yet");
    // A point of 1550 nm, s, whose reference that reply did not have: ask again.
    f.take_frame(&event("a", point(0, 10.0, 0, 1.0)));
    assert!(f.wants_reduction());
    // The reply with it.
    f.take_frame(&reduced_reply("a", None));
    assert!(!f.wants_reduction());
    // A point of another λ after it: that reply could not have its reference.
    let mut p = point(1, 10.0, 0, 1.0);
    p.lambda_nm = 1600.0;
    f.take_frame(&event("a", p));
    assert!(f.wants_reduction());
    // A reply that still has none for it (the bridge has none): no more asking.
    f.take_frame(&reduced_reply("a", None));
    assert!(!f.wants_reduction());
}

/// The follower converts the scan once per change (a redraw asks two or three times), and
/// every new point, reply or sample is a change: what it answers after one is what a fresh
/// follower with the same frames answers.
#[test]
fn the_followers_conversions_follow_every_new_point_and_reply() {
    let pts = reduced_scan();
    let mut f = ScanFollower::new("a");
    f.set_sample("4#");
    for p in &pts[..9] {
        f.take_frame(&event("a", p.clone()));
    }
    f.take_frame(&reduced_reply("a", Some(constants(Some(0.1)))));
    assert_eq!(f.chart_dataset(10.0, Some(1550.0)).unwrap().len(), 0);
    assert!(f.budget_at_seq(12.0).unwrap().is_none());
    let before = f.budget_at_seq(4.0).unwrap().unwrap().u_point();
    // θi = 10° arrives: its rows appear, and θi = 0°'s θi slope now has a neighbour.
    for p in &pts[9..] {
        f.take_frame(&event("a", p.clone()));
    }
    assert_eq!(f.chart_dataset(10.0, Some(1550.0)).unwrap().len(), 3);
    assert!((f.budget_at_seq(12.0).unwrap().unwrap().brdf() - 3.0).abs() < 1e-12);
    let after = f.budget_at_seq(4.0).unwrap().unwrap().u_point();
    assert!(
        after > before,
        "θi's encoder acts once θi has a slope: {before} → {after}"
    );
    let mut fresh = ScanFollower::new("a");
    fresh.set_sample("4#");
    for p in &pts {
        fresh.take_frame(&event("a", p.clone()));
    }
    fresh.take_frame(&reduced_reply("a", Some(constants(Some(0.1)))));
    assert_eq!(
        f.chart_dataset(0.0, None)
            .unwrap()
            .points()
            .collect::<Vec<_>>(),
        fresh
            .chart_dataset(0.0, None)
            .unwrap()
            .points()
            .collect::<Vec<_>>()
    );
    // A reply without the θi encoder: the budgets change with it.
    f.take_frame(&reduced_reply("a", Some(constants(None))));
    let without = f.budget_at_seq(4.0).unwrap().unwrap().u_point();
    assert!(without < after, "{without} vs {after}");
    // The sample names the chart's dataset.
    f.set_sample("3#");
    assert_eq!(f.chart_dataset(0.0, None).unwrap().samples()[0].id, "3#");
}

/// An out-of-plane scan's live view: its points over the hemisphere at one θi and λ, drawn
/// through the explorer's hemisphere view of the scan's dataset. A cell at a measured
/// direction holds the measured BRDF; the source side, never measured, is empty.
#[test]
fn an_out_of_plane_scans_live_hemisphere_shows_its_points_where_they_were_measured() {
    let mut f = ScanFollower::new("h");
    f.set_sample("4#");
    let (theta_r, phi_r) = ([21.0, 41.0, 61.0], [140.0, 160.0, 180.0, 200.0, 220.0]);
    let brdf = |tr: f64, pr: f64| 0.5 + tr / 40.0 + (pr - 180.0).abs() / 100.0;
    let mut seq = 0;
    for tr in theta_r {
        for pr in phi_r {
            let mut p = point(seq, tr, 0, brdf(tr, pr));
            p.phi_r_deg = pr;
            f.take_frame(&event("h", p));
            seq += 1;
        }
    }
    let mut ex = specula_web::Explorer::new();
    let ds = f.chart_dataset(30.0, Some(1550.0)).unwrap();
    let h = ex.add("scan h", ds, String::new());
    let v = ex.scan_hemisphere_view(h, "", 1550.0, 30.0, false).unwrap();
    let (chart, drawn) = ex.hemisphere_chart(&v).unwrap();
    assert_eq!((drawn.theta_i_deg, drawn.lambda_nm), (30.0, 1550.0));
    let cell = |tr: f64, pr: f64| {
        let i = chart.theta_r_deg.iter().position(|&t| t == tr).unwrap();
        let j = chart.phi_r_deg.iter().position(|&p| p == pr).unwrap();
        chart.values[i * chart.phi_r_deg.len() + j]
    };
    for tr in theta_r {
        for pr in phi_r {
            let (got, want) = (cell(tr, pr), brdf(tr, pr));
            assert!(
                (got - want).abs() <= 1e-9 * want,
                "θr {tr} φr {pr}: {got} vs {want}"
            );
        }
    }
    // The source side (φr = 0) and beyond the measured θr were never measured.
    assert!(cell(41.0, 0.0).is_nan(), "{}", cell(41.0, 0.0));
    assert!(cell(85.0, 180.0).is_nan(), "{}", cell(85.0, 180.0));
    assert!(drawn.missing > 0 && drawn.missing < drawn.cells);
    // A bad analyzer is named.
    let e = ex
        .scan_hemisphere_view(h, "q", 1550.0, 30.0, false)
        .and_then(|v| ex.hemisphere_chart(&v).map(|_| ()))
        .unwrap_err();
    assert!(e.contains("q"), "{e}");
}

/// The cross-plane arc at θr = 30° (φr 160°, 180°, 200°, two repeats each) fills no cell of
/// the live hemisphere's 1° … 89° by 2° grid, so each measured direction is marked over
/// the disc: one mark per direction, its repeats' mean, where the disc's layout puts it.
#[test]
fn the_cross_plane_arcs_live_hemisphere_marks_each_measured_direction() {
    let mut f = ScanFollower::new("x");
    f.set_sample("4#");
    let brdf = |pr: f64, repeat: u32| 2.0 - (pr - 180.0).abs() / 20.0 + f64::from(repeat) * 0.2;
    let mut seq = 0;
    for pr in [160.0, 180.0, 200.0] {
        for repeat in 0..2 {
            let mut p = point(seq, 30.0, repeat, brdf(pr, repeat));
            p.phi_r_deg = pr;
            f.take_frame(&event("x", p));
            seq += 1;
        }
    }
    let mut ex = specula_web::Explorer::new();
    let h = ex.add(
        "scan x",
        f.chart_dataset(30.0, Some(1550.0)).unwrap(),
        String::new(),
    );
    let v = ex.scan_hemisphere_view(h, "", 1550.0, 30.0, false).unwrap();
    let (chart, drawn) = ex.hemisphere_chart_marked(&v).unwrap();
    // 45 θr × 90 φr cells, none with a value; three marks, each the mean of its two
    // repeats: 1.0 + 0.1 at 160° and 200°, 2.0 + 0.1 at 180°.
    assert_eq!((drawn.cells, drawn.missing, drawn.marks), (4050, 4050, 3));
    let mut marks: Vec<(f64, f64, f64)> = chart
        .marks
        .iter()
        .map(|m| (m.theta_r_deg, m.phi_r_deg, m.value))
        .collect();
    marks.sort_by(|a, b| a.1.total_cmp(&b.1));
    let want = [(30.0, 160.0, 1.1), (30.0, 180.0, 2.1), (30.0, 200.0, 1.1)];
    for (m, w) in marks.iter().zip(want) {
        assert!(
            m.0 == w.0 && m.1 == w.1 && (m.2 - w.2).abs() < 1e-12,
            "{m:?} vs {w:?}"
        );
    }
    // Drawn at 600 × 400 (scale 1): the disc's centre (250, 203), radius 139; θr 30° is
    // r = 46.333 px. φr 160°: x = 250 − r cos 160° = 293.54, y = 203 − r sin 160° = 187.15
    // → (294, 187); 180°: (296.33, 203) → (296, 203); 200°: (294, 219).
    let mut svg = String::new();
    let root = SVGBackend::with_string(&mut svg, (600, 400)).into_drawing_area();
    let (hovers, drawn, disc) =
        specula_web::Explorer::draw_hemisphere_chart_on(&root, &v, chart, drawn, 1.0).unwrap();
    drop(root);
    assert_eq!(drawn.marks, 3);
    assert_eq!(disc.unwrap().radius_px, 139.0);
    let mut at: Vec<(i32, i32)> = hovers
        .iter()
        .filter(|h| h.text().starts_with("measured"))
        .map(|h| (h.x, h.y))
        .collect();
    at.sort();
    assert_eq!(at, [(294, 187), (294, 219), (296, 203)]);
    // Each a dot with an outline in the SVG: two circles per mark, at those centres (and at
    // (296, 203), the specular direction θr = θi = 30°, φr = 180°, the disc's ring too).
    for (x, y, n) in [(294, 187, 2), (296, 203, 3), (294, 219, 2)] {
        let got = svg
            .matches(&format!("<circle cx=\"{x}\" cy=\"{y}\""))
            .count();
        assert_eq!(got, n, "circles at ({x}, {y})");
    }
}
