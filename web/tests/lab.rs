//! The Lab view's decisions (web/src/lab.rs), natively: the plan form ↔
//! plan, the presets' counts against hand counts, the follower's points by
//! seq and the live chart's rows against hand-computed means.
#![cfg(not(target_arch = "wasm32"))]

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
