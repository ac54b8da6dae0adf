//! The plan's closed forms (count, θr runs, extent, duration) and its lazy
//! iterator against an independent reference: the nested loops of the
//! plan's definition, written out here, and the run loop's timing model
//! point by point.

use proptest::prelude::*;
use proptest::strategy::ValueTree;
use specula_protocol::*;

/// The plan's points by its definition: nested loops in `order` (φr's
/// offsets right inside θr when it does not name them), θr's list per θi
/// from `ThetaRGrid::values` (on the cross-plane arc θi itself), φr =
/// φi + 180° (mod 360°) + the offset, repeats innermost. On the great circle
/// the offset is the arc angle α and the direction is the specular one
/// s = (sin θi, 0, cos θi) turned by α towards ŷ, d = cos α·s + sin α·ŷ, in
/// the incidence frame (x̂ along φi + 180°): θr = acos d_z, the azimuth
/// from x̂ atan2(d_y, d_x).
fn reference_points(plan: &ScanPlan) -> Vec<PlanPoint> {
    let mut order = plan.order.clone();
    if !order.contains(&Dim::PhiR) {
        let r = order.iter().position(|d| *d == Dim::ThetaR).unwrap();
        order.insert(r + 1, Dim::PhiR);
    }
    let arc = plan.phi_r.as_ref().map(|g| g.arc);
    let cross = matches!(arc, Some(PhiRArc::CrossPlane | PhiRArc::GreatCircle));
    let great = arc == Some(PhiRArc::GreatCircle);
    let offsets = match &plan.phi_r {
        Some(g) => g.offsets_deg.values(),
        None => vec![0.0],
    };
    struct Ctx<'a> {
        plan: &'a ScanPlan,
        order: Vec<Dim>,
        cross: bool,
        great: bool,
        offsets: Vec<f64>,
    }
    fn rec(c: &Ctx<'_>, level: usize, p: &mut PlanPoint, offset: f64, out: &mut Vec<PlanPoint>) {
        let plan = c.plan;
        let Some(dim) = c.order.get(level) else {
            let (mut theta_r, mut azimuth) = (p.theta_r_deg, offset);
            if c.great {
                let (t, a) = (p.theta_i_deg.to_radians(), offset.to_radians());
                let s = [t.sin(), 0.0, t.cos()];
                let d = [a.cos() * s[0], a.sin(), a.cos() * s[2]];
                theta_r = d[2].acos().to_degrees();
                azimuth = d[1].atan2(d[0]).to_degrees();
            }
            for repeat in 0..plan.repeats {
                out.push(PlanPoint {
                    seq: out.len() as u64,
                    repeat,
                    theta_r_deg: theta_r,
                    phi_r_deg: (p.phi_i_deg + 180.0).rem_euclid(360.0) + azimuth,
                    ..*p
                });
            }
            return;
        };
        match dim {
            Dim::Wavelength => {
                for l in plan.wavelengths_nm.values() {
                    p.lambda_nm = l;
                    rec(c, level + 1, p, offset, out);
                }
            }
            Dim::ThetaI => {
                for t in plan.theta_i_deg.values() {
                    p.theta_i_deg = t;
                    rec(c, level + 1, p, offset, out);
                }
            }
            Dim::PhiI => {
                for phi in plan.phi_i_deg.values() {
                    p.phi_i_deg = phi;
                    rec(c, level + 1, p, offset, out);
                }
            }
            Dim::Polarization => {
                for &pol in &plan.polarizations {
                    p.polarization = pol;
                    rec(c, level + 1, p, offset, out);
                }
            }
            Dim::ThetaR => {
                let list = if c.cross {
                    vec![p.theta_i_deg]
                } else {
                    plan.theta_r.values(p.theta_i_deg)
                };
                for t in list {
                    p.theta_r_deg = t;
                    rec(c, level + 1, p, offset, out);
                }
            }
            Dim::PhiR => {
                for &o in &c.offsets {
                    rec(c, level + 1, p, o, out);
                }
            }
        }
    }
    let ctx = Ctx {
        plan,
        order,
        cross,
        great,
        offsets,
    };
    let mut out = Vec::new();
    let mut p = PlanPoint {
        seq: 0,
        theta_i_deg: 0.0,
        phi_i_deg: 0.0,
        theta_r_deg: 0.0,
        phi_r_deg: 180.0,
        lambda_nm: 0.0,
        polarization: Polarization::Unpolarized,
        repeat: 0,
    };
    rec(&ctx, 0, &mut p, 0.0, &mut out);
    out
}

/// The run loop's time, point by point (docs/protocol.md, "The estimate"):
/// references per (λ, analyzer) pair, then per point each axis that
/// changes, λ, the analyzer, one read and the per-point cost.
fn reference_duration(plan: &ScanPlan, t: &Timing) -> f64 {
    let read = plan.integration_ms / 1000.0 * f64::from(plan.averages) * t.integration_scale
        + t.read_overhead_s;
    let lambda_s = |from: Option<f64>, to: f64| {
        let slew = match from {
            Some(f) if t.wavelength_nm_per_s > 0.0 => (to - f).abs() / t.wavelength_nm_per_s,
            _ => 0.0,
        };
        slew + t.wavelength_change_s
    };
    let mut total = t.shutter_s;
    let (mut lambda, mut pol) = (None, None);
    for (l, p) in plan.reference_pairs() {
        if lambda != Some(l) {
            total += lambda_s(lambda, l);
            lambda = Some(l);
        }
        if pol != Some(p) {
            total += t.analyzer_change_s;
            pol = Some(p);
        }
        // L_o and L_dark, each read `repeats` times.
        total += 2.0 * (t.shutter_s + f64::from(plan.repeats.max(1)) * read);
    }
    let mut axes = [0.0; 4];
    for p in reference_points(plan) {
        let to = [p.theta_i_deg, p.phi_i_deg, p.theta_r_deg, p.phi_r_deg];
        total += t.moves_s(axes, to);
        axes = to;
        if lambda != Some(p.lambda_nm) {
            total += lambda_s(lambda, p.lambda_nm);
            lambda = Some(p.lambda_nm);
        }
        if pol != Some(p.polarization) {
            total += t.analyzer_change_s;
            pol = Some(p.polarization);
        }
        total += read + t.point_overhead_s;
    }
    total
}

fn timing() -> Timing {
    Timing {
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
    }
}

fn check_against_reference(plan: &ScanPlan) {
    let points = reference_points(plan);
    assert_eq!(plan.count(), points.len() as u64, "count");
    assert_eq!(plan.points(), points, "iterator from 0");
    for seq in [
        1,
        points.len() / 3,
        points.len() / 2,
        points.len().saturating_sub(1),
    ] {
        let from: Vec<PlanPoint> = plan.iter_from(seq as u64).collect();
        assert_eq!(from, points[seq.min(points.len())..], "iterator from {seq}");
    }
    assert_eq!(plan.iter_from(points.len() as u64).next(), None);
    for t in plan.theta_i_deg.values() {
        let v = plan.theta_r.values(t);
        let run = plan.theta_r.run(t);
        match (v.first(), v.last()) {
            (Some(&first), Some(&last)) => assert_eq!(
                run,
                Some(ThetaRRun {
                    len: v.len() as u64,
                    first,
                    last
                }),
                "θr run at θi {t}"
            ),
            _ => assert_eq!(run, None, "θr run at θi {t}"),
        }
    }
    let span = |f: &dyn Fn(&PlanPoint) -> f64| {
        points
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(f(p)), b.max(f(p)))
            })
    };
    if points.is_empty() {
        assert_eq!(plan.extent(), None);
    } else {
        assert_eq!(
            plan.extent(),
            Some([
                span(&|p| p.theta_i_deg),
                span(&|p| p.phi_i_deg),
                span(&|p| p.theta_r_deg),
                span(&|p| p.phi_r_deg),
            ]),
            "extent"
        );
        // The same speed on every axis, and each axis at its own (issue #20 item 3).
        let own = Timing {
            axis_speeds_deg_per_s: [10.0, 15.0, 25.0, 40.0],
            ..timing()
        };
        for t in [timing(), own] {
            let want = reference_duration(plan, &t);
            let got = plan.estimate_s(&t, 0);
            assert!(
                (got - want).abs() <= 1e-9 * want.max(1.0),
                "duration {got} vs {want} ({:?})",
                t.axis_speeds_deg_per_s
            );
        }
    }
}

/// Every loop level, φr's offsets included.
const SIX_DIMS: [Dim; 6] = [
    Dim::Wavelength,
    Dim::ThetaI,
    Dim::PhiI,
    Dim::Polarization,
    Dim::ThetaR,
    Dim::PhiR,
];

fn base() -> ScanPlan {
    ScanPlan::quick_survey_1550("4#")
}

#[test]
fn closed_forms_match_the_expansion_on_hand_picked_plans() {
    let mut plans = vec![base(), ScanPlan::paper_full_grid("1#")];
    plans[1].wavelengths_nm = Steps::List(vec![1200.0, 1800.0]);
    // Every loop order with θr after θi.
    let dims = [
        Dim::Wavelength,
        Dim::ThetaI,
        Dim::PhiI,
        Dim::Polarization,
        Dim::ThetaR,
    ];
    let mut order_plan = base();
    order_plan.theta_i_deg = Steps::List(vec![10.0, 30.0, 60.0]);
    order_plan.wavelengths_nm = Steps::List(vec![1300.0, 1550.0]);
    order_plan.phi_i_deg = Steps::List(vec![0.0, 90.0, 180.0]);
    order_plan.theta_r.max_deg = 40.0;
    order_plan.repeats = 2;
    for a in 0..5 {
        for b in 0..5 {
            for c in 0..5 {
                for d in 0..5 {
                    let Some(e) = 10usize.checked_sub(a + b + c + d) else {
                        continue;
                    };
                    let idx = [a, b, c, d, e];
                    let mut seen = [false; 5];
                    if !idx
                        .iter()
                        .all(|&i| i < 5 && !std::mem::replace(&mut seen[i], true))
                    {
                        continue;
                    }
                    let order: Vec<Dim> = idx.iter().map(|&i| dims[i]).collect();
                    let pi = order.iter().position(|d| *d == Dim::ThetaI);
                    let pr = order.iter().position(|d| *d == Dim::ThetaR);
                    if pr < pi {
                        continue;
                    }
                    let mut p = order_plan.clone();
                    p.order = order;
                    plans.push(p);
                }
            }
        }
    }
    // Out of plane, every loop order of the six levels with θr after θi,
    // φi and the φr offsets nested either way.
    let mut out_plan = order_plan.clone();
    out_plan.theta_r = ThetaRGrid {
        min_deg: 0.0,
        max_deg: 20.0,
        fine_step_deg: 1.0,
        coarse_step_deg: 5.0,
        fine_half_width_deg: 2.0,
    };
    out_plan.repeats = 1;
    let six = SIX_DIMS;
    let mut perm: Vec<usize> = (0..6).collect();
    let mut orders = Vec::new();
    // Heap's algorithm, all 720 orders.
    fn heap(k: usize, a: &mut Vec<usize>, out: &mut Vec<Vec<usize>>) {
        if k == 1 {
            out.push(a.clone());
            return;
        }
        for i in 0..k {
            heap(k - 1, a, out);
            let j = if k % 2 == 0 { i } else { 0 };
            a.swap(j, k - 1);
        }
    }
    heap(6, &mut perm, &mut orders);
    assert_eq!(orders.len(), 720);
    for (n, idx) in orders.iter().enumerate() {
        let order: Vec<Dim> = idx.iter().map(|&i| six[i]).collect();
        let pi = order.iter().position(|d| *d == Dim::ThetaI);
        let pr = order.iter().position(|d| *d == Dim::ThetaR);
        if pr < pi || n % 3 != 0 {
            continue;
        }
        let mut p = out_plan.clone();
        p.order = order;
        p.phi_r = Some(PhiRGrid {
            offsets_deg: Steps::List(vec![-30.0, 0.0, 45.0]),
            arc: if n % 2 == 0 {
                PhiRArc::Hemisphere
            } else {
                PhiRArc::CrossPlane
            },
        });
        plans.push(p.clone());
        // The great circle in the same order, over θi 0 (θr = |α|, φr ± 90°) too.
        p.theta_i_deg = Steps::List(vec![0.0, 30.0, 60.0]);
        p.phi_r = Some(PhiRGrid {
            offsets_deg: Steps::List(vec![-30.0, 0.0, 45.0, -60.0]),
            arc: PhiRArc::GreatCircle,
        });
        plans.push(p);
    }
    plans.push(ScanPlan::great_circle_1550("1#"));
    plans.push(ScanPlan::hemisphere_1550("1#"));
    plans.push(ScanPlan::cross_plane_1550("1#"));
    // θi where the fine window leaves no θr angle at all (θi 80: the window
    // 79.5..80.5 is past max; the coarse angle 0 is kept), windows that
    // clip the range, a coarse angle a hair below the window (joined with
    // the window's first angle by the key), repeated values.
    let mut p = base();
    p.theta_r = ThetaRGrid {
        min_deg: 0.0,
        max_deg: 0.0,
        fine_step_deg: 10.0,
        coarse_step_deg: 1.0,
        fine_half_width_deg: 1.0,
    };
    p.theta_i_deg = Steps::List(vec![0.5, 30.0, 0.5]);
    plans.push(p);
    let mut p = base();
    p.theta_r = ThetaRGrid {
        min_deg: -90.0,
        max_deg: 90.0,
        fine_step_deg: 0.3,
        coarse_step_deg: 2.0,
        fine_half_width_deg: 10.0000000004,
    };
    p.theta_i_deg = Steps::Range {
        start: 0.0,
        stop: 89.0,
        step: 7.0,
    };
    plans.push(p);
    let mut p = base();
    p.theta_r = ThetaRGrid {
        min_deg: -10.0,
        max_deg: 10.0,
        fine_step_deg: 0.5,
        coarse_step_deg: 2.0000004,
        fine_half_width_deg: 3.0,
    };
    p.theta_i_deg = Steps::List(vec![1.0, 2.0, 2.0000003, 5.0]);
    p.wavelengths_nm = Steps::List(vec![1550.0, 1550.0, 1300.0]);
    p.polarizations = vec![Polarization::S, Polarization::S, Polarization::P];
    plans.push(p);
    for plan in &plans {
        check_against_reference(plan);
    }
}

#[test]
fn the_freezing_estimate_is_counted_without_expansion() {
    // Issue #16: 2,000 θi and a 0.0009° θr grid over ±89.99° — 40 s of
    // expansion before it was refused.
    let mut plan = base();
    plan.theta_i_deg = Steps::List((0..2000).map(|i| f64::from(i) * 0.04).collect());
    plan.theta_r = ThetaRGrid {
        min_deg: -90.0,
        max_deg: 90.0,
        fine_step_deg: 0.0009,
        coarse_step_deg: 0.0018,
        fine_half_width_deg: 89.99,
    };
    let started = std::time::Instant::now();
    let err = plan.validate().unwrap_err();
    let took = started.elapsed();
    assert_eq!(err.field, "plan");
    // Per θi: the fine window covers all but the coarse angles below
    // θi − 89.99 (and above, none: θi ≥ 0). Count one θi by its list.
    let one = plan.theta_r.values(plan.theta_i_deg.value_at(1000)).len() as u64;
    assert_eq!(
        plan.theta_r
            .run(plan.theta_i_deg.value_at(1000))
            .unwrap()
            .len,
        one
    );
    assert!(plan.count() > MAX_PLAN_POINTS);
    assert!(took.as_millis() < 100, "{took:?}");
}

#[test]
fn a_fifty_million_point_plan_costs_nothing_to_count_or_seek() {
    let mut plan = ScanPlan::paper_full_grid("1#");
    plan.wavelengths_nm = Steps::Range {
        start: 1000.0,
        stop: 2600.0,
        step: 0.05,
    };
    plan.theta_i_deg = Steps::List(vec![30.0]);
    // 32001 λ × 101 θr × 2 pol = 6.46 M; × 7 repeats ≈ 45 M.
    plan.repeats = 7;
    plan.validate().unwrap();
    let n = plan.count();
    assert_eq!(n, 32_001 * 101 * 2 * 7);
    let last = plan.iter_from(n - 1).next().unwrap();
    assert_eq!((last.seq, last.repeat, last.lambda_nm), (n - 1, 6, 2600.0));
    assert_eq!(plan.iter_from(n - 1).count(), 1);
}

fn steps(values: impl Strategy<Value = f64> + Clone, max: usize) -> impl Strategy<Value = Steps> {
    prop_oneof![
        proptest::collection::vec(values.clone(), 1..max).prop_map(Steps::List),
        (values, 0.1f64..20.0, 0usize..max).prop_map(|(start, step, n)| Steps::Range {
            start,
            stop: start + step * n as f64 + step * 0.5,
            step
        }),
    ]
}

/// θi lists and ranges inside [0, 90), as [`ScanPlan::validate`] requires: a range from
/// below 60° by up to two steps of 20° could pass 90°, where the great circle's closed
/// forms (θr = acos(cos α cos θi) growing with θi) no longer hold, and no plan the bridge
/// runs goes.
fn theta_i_steps() -> impl Strategy<Value = Steps> {
    steps(prop_oneof![0.0f64..60.0, Just(30.0)], 3)
        .prop_filter("θi in [0, 90)", |s| s.span().1 < 90.0)
}

fn plan_strategy() -> impl Strategy<Value = ScanPlan> {
    let grid = (
        -90.0f64..90.0,
        0.0f64..180.0,
        prop_oneof![0.1f64..5.0, Just(1.0), Just(0.5)],
        prop_oneof![0.1f64..10.0, Just(2.0)],
        prop_oneof![0.0f64..30.0, Just(10.0), Just(0.0)],
    )
        .prop_map(|(min, width, fine, coarse, half)| ThetaRGrid {
            min_deg: min,
            max_deg: (min + width).min(90.0),
            fine_step_deg: fine,
            coarse_step_deg: coarse,
            fine_half_width_deg: half,
        });
    let dims = (Just(SIX_DIMS.to_vec()).prop_shuffle(), proptest::bool::ANY)
        .prop_map(|(mut o, named)| {
            if !named {
                o.retain(|d| *d != Dim::PhiR);
            }
            o
        })
        .prop_filter("θr after θi", |o| {
            o.iter().position(|d| *d == Dim::ThetaR) > o.iter().position(|d| *d == Dim::ThetaI)
        });
    let phi_r = proptest::option::of(prop_oneof![
        (
            steps(prop_oneof![-180.0f64..0.0, Just(-90.0), Just(0.0)], 4),
            prop_oneof![Just(PhiRArc::Hemisphere), Just(PhiRArc::CrossPlane)],
        )
            .prop_map(|(offsets_deg, arc)| PhiRGrid { offsets_deg, arc }),
        // The great circle's arc angles, |α| < 90° (ranges from −89° up by at most
        // 20° × 4 + 10: < 90°).
        steps(prop_oneof![-89.0f64..0.0, Just(0.0), Just(-45.0)], 4).prop_map(|offsets_deg| {
            PhiRGrid {
                offsets_deg,
                arc: PhiRArc::GreatCircle,
            }
        }),
    ]);
    let pols = proptest::collection::vec(
        prop_oneof![
            Just(Polarization::S),
            Just(Polarization::P),
            Just(Polarization::Unpolarized)
        ],
        1..3,
    );
    (
        steps(prop_oneof![1000.0f64..2000.0, Just(1550.0)], 3),
        theta_i_steps(),
        steps(prop_oneof![0.0f64..360.0, Just(0.0), Just(180.0)], 3),
        grid,
        pols,
        dims,
        1u32..3,
        phi_r,
    )
        .prop_map(
            |(l, ti, phi, theta_r, polarizations, order, repeats, phi_r)| ScanPlan {
                name: String::new(),
                sample: "x".into(),
                wavelengths_nm: l,
                theta_i_deg: ti,
                theta_r,
                phi_i_deg: phi,
                phi_r,
                polarizations,
                order,
                integration_ms: 10.0,
                averages: 1,
                repeats,
            },
        )
}

/// The random plans' θi stays where a plan validates (see [`theta_i_steps`]): without
/// the filter about one θi draw in 575 passes 90° (a range from above 50° by two steps of
/// over 15°; CI once drew θi = 51.1° to 91.05° by
/// 19.97° on the great circle, and the closed-form θr extent missed 91.046° by 2e-6°).
#[test]
fn the_random_plans_keep_theta_i_below_90() {
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strategy = theta_i_steps();
    for _ in 0..2000 {
        let steps = strategy.new_tree(&mut runner).unwrap().current();
        let (lo, hi) = steps.span();
        assert!((0.0..90.0).contains(&lo) && hi < 90.0, "{steps:?}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn closed_forms_match_the_expansion_on_random_plans(plan in plan_strategy()) {
        check_against_reference(&plan);
    }
}

#[test]
fn a_great_circle_of_a_million_directions_is_estimated_without_its_points() {
    // θi 0..89.9 step 0.1 (900) × 1111 arc angles −88.8..88.8 step 0.16 = 999 900
    // directions at one φi (the limit, MAX_ARC_DIRECTIONS, is 10⁶) × 2 analyzers.
    let mut plan = ScanPlan::great_circle_1550("1#");
    plan.theta_i_deg = Steps::Range {
        start: 0.0,
        stop: 89.9,
        step: 0.1,
    };
    plan.phi_r.as_mut().unwrap().offsets_deg = Steps::Range {
        start: -88.8,
        stop: 88.8,
        step: 0.16,
    };
    plan.validate().unwrap();
    assert_eq!(plan.count(), 900 * 1111 * 2);
    let started = std::time::Instant::now();
    let d = plan.estimate_s(&timing(), 0);
    let took = started.elapsed();
    assert!(d.is_finite() && d > 0.0, "{d}");
    assert!(took.as_millis() < 1000, "{took:?}");
    // One more φi is past the limit, refused by field before anything is summed.
    plan.phi_i_deg = Steps::List(vec![0.0, 90.0]);
    let e = plan.validate().unwrap_err();
    assert_eq!(e.field, "phi_r.offsets_deg", "{e}");
    assert!(e.message.contains("1999800"), "{e}");
}
