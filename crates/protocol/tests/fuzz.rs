//! A fuzz target over the request decoder and the plan validator, as
//! proptest generators (so it runs in `cargo test`, bounded: 2,000 cases
//! each by default). A longer run: `PROPTEST_CASES=1000000 cargo test
//! --release -p specula-protocol --test fuzz` (docs/protocol.md records one).
//!
//! What must hold for every input: `decode_request` returns (never panics);
//! a decoded plan's `validate` returns quickly; a valid plan has at most
//! `MAX_PLAN_POINTS` points, a finite non-negative duration, a last point
//! numbered `count − 1` and an extent within the grid.

use proptest::prelude::*;
use serde_json::{Value, json};
use specula_protocol::*;

/// Valid requests of every kind, as JSON values: what mutations start from.
fn seeds() -> Vec<Value> {
    let plan = serde_json::to_value(ScanPlan::quick_survey_1550("4#")).unwrap();
    let mut ranged = ScanPlan::paper_full_grid("1#");
    ranged.phi_i_deg = Steps::Range {
        start: 0.0,
        stop: 90.0,
        step: 45.0,
    };
    let ranged = serde_json::to_value(ranged).unwrap();
    vec![
        json!({"v":1,"id":1,"cmd":"hello","token":"abc"}),
        json!({"v":1,"id":2,"cmd":"get_status"}),
        json!({"v":1,"id":3,"cmd":"move","axis":"theta_r","deg":30.0}),
        json!({"v":1,"id":4,"cmd":"set_analyzer","analyzer":"s"}),
        json!({"v":1,"id":5,"cmd":"get_points","scan_id":"x","from_seq":3,"limit":10}),
        json!({"v":1,"id":6,"cmd":"estimate_scan","plan":plan}),
        json!({"v":1,"id":7,"cmd":"start_scan","plan":ranged}),
        json!({"v":1,"id":8,"cmd":"resume_scan","scan_id":"20261214-231502-9f3a"}),
    ]
}

/// A JSON value to put where another was: the edges of every type.
fn wild_value() -> impl Strategy<Value = Value> {
    let leaf = prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        any::<i64>().prop_map(Value::from),
        any::<u64>().prop_map(Value::from),
        prop_oneof![
            any::<f64>(),
            Just(0.0),
            Just(-0.0),
            Just(1e-300),
            Just(1e300),
            Just(f64::MAX),
            Just(1e-4),
            Just(89.99),
            Just(-90.0),
            Just(90.0),
            Just(0.0009),
        ]
        .prop_map(|f| serde_json::Number::from_f64(f).map_or(Value::Null, Value::Number)),
        "[a-z_#]{0,12}".prop_map(Value::String),
        Just(Value::String("move".into())),
        Just(Value::String("theta_r".into())),
    ];
    leaf.prop_recursive(3, 24, 6, |inner| {
        prop_oneof![
            proptest::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
            proptest::collection::btree_map("[a-z_]{1,10}", inner, 0..4)
                .prop_map(|m| Value::Object(m.into_iter().collect())),
            // A range in Steps' form, with any numbers.
            (any::<f64>(), any::<f64>(), any::<f64>()).prop_map(|(a, b, c)| {
                let n = |f: f64| serde_json::Number::from_f64(f).map_or(Value::Null, Value::Number);
                json!({"start": n(a), "stop": n(b), "step": n(c)})
            }),
        ]
    })
}

/// Every path (object keys and array indices) in a value.
fn paths(v: &Value, prefix: &mut Vec<Value>, out: &mut Vec<Vec<Value>>) {
    out.push(prefix.clone());
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                prefix.push(Value::String(k.clone()));
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                prefix.push(Value::from(i));
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

fn at<'a>(v: &'a mut Value, path: &[Value]) -> Option<&'a mut Value> {
    let mut cur = v;
    for p in path {
        cur = match p {
            Value::String(k) => cur.get_mut(k.as_str())?,
            Value::Number(i) => cur.get_mut(i.as_u64()? as usize)?,
            _ => return None,
        };
    }
    Some(cur)
}

#[derive(Clone, Debug)]
enum Mutation {
    Replace(usize, Value),
    Remove(usize),
    Truncate(usize),
    FlipByte(usize, u8),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (any::<usize>(), wild_value()).prop_map(|(i, v)| Mutation::Replace(i, v)),
        2 => any::<usize>().prop_map(Mutation::Remove),
        1 => any::<usize>().prop_map(Mutation::Truncate),
        1 => (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::FlipByte(i, b)),
    ]
}

/// A seed with the mutations applied, as bytes.
fn mutated(seed: usize, mutations: &[Mutation]) -> Vec<u8> {
    let seeds = seeds();
    let mut v = seeds[seed % seeds.len()].clone();
    let mut bytes_edits = Vec::new();
    for m in mutations {
        let mut all = Vec::new();
        paths(&v, &mut Vec::new(), &mut all);
        match m {
            Mutation::Replace(i, x) => {
                if let Some(slot) = at(&mut v, &all[i % all.len()]) {
                    *slot = x.clone();
                }
            }
            Mutation::Remove(i) => {
                let p = &all[i % all.len()];
                if let Some((last, parent)) = p.split_last() {
                    if let (Some(Value::Object(m)), Value::String(k)) = (at(&mut v, parent), last) {
                        m.remove(k);
                    }
                }
            }
            other => bytes_edits.push(other.clone()),
        }
    }
    let mut bytes = serde_json::to_vec(&v).unwrap();
    for m in bytes_edits {
        match m {
            Mutation::Truncate(i) => bytes.truncate(i % (bytes.len() + 1)),
            Mutation::FlipByte(i, b) if !bytes.is_empty() => {
                let n = bytes.len();
                bytes[i % n] = b;
            }
            _ => {}
        }
    }
    bytes
}

/// What must hold for any plan that got past the decoder.
fn check_plan(plan: &ScanPlan) {
    let started = std::time::Instant::now();
    let result = plan.validate();
    assert!(
        started.elapsed().as_millis() < 2000,
        "validate took {:?}",
        started.elapsed()
    );
    let Ok(()) = result else { return };
    let n = plan.count();
    assert!((1..=MAX_PLAN_POINTS).contains(&n), "{n}");
    let last = plan.iter_from(n - 1).next().expect("a last point");
    assert_eq!(last.seq, n - 1);
    assert!(plan.iter_from(n).next().is_none());
    let e = plan.extent().expect("an extent");
    let g = &plan.theta_r;
    match plan.phi_r.as_ref().map(|p| p.arc) {
        None | Some(PhiRArc::Hemisphere) => assert!(
            e[2].0 >= g.min_deg - 1e-9 && e[2].1 <= g.max_deg + 1e-9,
            "{e:?}"
        ),
        // θr = θi.
        Some(PhiRArc::CrossPlane) => {
            assert!(e[2].0 >= e[0].0 - 1e-9 && e[2].1 <= e[0].1 + 1e-9, "{e:?}")
        }
        // θr = acos(cos α cos θi), above the horizon.
        Some(PhiRArc::GreatCircle) => assert!(e[2].0 >= 0.0 && e[2].1 < 90.0, "{e:?}"),
    }
    // The first points are finite, inside the extent, and numbered in order.
    for (k, p) in plan.iter_from(0).take(2000).enumerate() {
        assert_eq!(p.seq, k as u64);
        let v = [p.theta_i_deg, p.phi_i_deg, p.theta_r_deg, p.phi_r_deg];
        for (x, (lo, hi)) in v.iter().zip(e) {
            assert!(
                x.is_finite() && *x >= lo - 1e-9 && *x <= hi + 1e-9,
                "{p:?} {e:?}"
            );
        }
    }
    let d = plan.estimate_s(&Timing::default(), 0);
    assert!(d.is_finite() && d >= 0.0, "{d}");
    let _ = plan.check_limits(&PlanLimits::default());
}

fn check_frame(bytes: &[u8]) {
    match decode_request(bytes) {
        Ok(Request {
            command: Command::EstimateScan { plan } | Command::StartScan { plan },
            ..
        }) => check_plan(&plan),
        Ok(r) => assert_eq!(r.v, PROTOCOL_VERSION),
        Err((_, e)) => assert!(!e.message.is_empty()),
    }
}

/// The detector arcs, by the index the strategies draw.
const ARCS: [PhiRArc; 3] = [
    PhiRArc::Hemisphere,
    PhiRArc::CrossPlane,
    PhiRArc::GreatCircle,
];

fn config() -> ProptestConfig {
    // PROPTEST_CASES overrides (the long run).
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or(2000);
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn decode_request_on_mutated_requests(
        seed in 0usize..8,
        mutations in proptest::collection::vec(mutation(), 1..5),
    ) {
        check_frame(&mutated(seed, &mutations));
    }

    #[test]
    fn the_plan_validator_on_wild_plans(
        l in (any::<f64>(), 0.0f64..3000.0, prop_oneof![any::<f64>(), 1e-3f64..100.0]),
        ti in (any::<f64>(), -10.0f64..100.0, prop_oneof![any::<f64>(), 1e-3f64..10.0]),
        grid in (
            prop_oneof![any::<f64>(), -100.0f64..100.0],
            prop_oneof![any::<f64>(), -100.0f64..100.0],
            prop_oneof![any::<f64>(), 1e-5f64..10.0],
            prop_oneof![any::<f64>(), 1e-5f64..10.0],
            prop_oneof![any::<f64>(), 0.0f64..100.0],
        ),
        repeats in prop_oneof![0u32..4, any::<u32>()],
        lists in any::<bool>(),
        phi_r in prop_oneof![
            Just(None),
            (
                prop_oneof![any::<f64>(), -200.0f64..200.0],
                prop_oneof![any::<f64>(), -200.0f64..200.0],
                prop_oneof![any::<f64>(), 1e-3f64..50.0],
                0usize..3,
            )
                .prop_map(Some),
        ],
    ) {
        let steps = |(a, b, c): (f64, f64, f64)| if lists {
            Steps::List(vec![a, b])
        } else {
            Steps::Range { start: a, stop: b, step: c }
        };
        let mut plan = ScanPlan::quick_survey_1550("4#");
        plan.wavelengths_nm = steps(l);
        plan.theta_i_deg = steps(ti);
        plan.theta_r = ThetaRGrid {
            min_deg: grid.0,
            max_deg: grid.1,
            fine_step_deg: grid.2,
            coarse_step_deg: grid.3,
            fine_half_width_deg: grid.4,
        };
        plan.repeats = repeats;
        plan.phi_r = phi_r.map(|(a, b, c, arc)| PhiRGrid {
            offsets_deg: steps((a, b, c)),
            arc: ARCS[arc],
        });
        check_plan(&plan);
    }

    // Out-of-plane plans a technician could type (the wild ones above are nearly all
    // refused): every one is valid, and its expansion keeps the invariants.
    #[test]
    fn valid_out_of_plane_plans_expand_consistently(
        theta_i in proptest::collection::vec(0.5f64..80.0, 1..3),
        phi_i in -180.0f64..180.0,
        range in (-180.0f64..0.0, 0.0f64..180.0, 5.0f64..60.0),
        arc in 0usize..3,
        repeats in 1u32..3,
    ) {
        let mut plan = ScanPlan::quick_survey_1550("4#");
        plan.theta_i_deg = Steps::List(theta_i);
        plan.phi_i_deg = Steps::List(vec![phi_i]);
        plan.theta_r = ThetaRGrid::even(0.0, 80.0, 10.0);
        plan.repeats = repeats;
        let arc = ARCS[arc];
        // Great-circle offsets are arc angles in (−90, 90).
        let (start, stop) = if arc == PhiRArc::GreatCircle {
            (range.0 / 2.01, range.1 / 2.01)
        } else {
            (range.0, range.1)
        };
        plan.phi_r = Some(PhiRGrid {
            offsets_deg: Steps::Range { start, stop, step: range.2 },
            arc,
        });
        prop_assert!(plan.validate().is_ok(), "{:?}", plan.validate());
        check_plan(&plan);
    }
}
