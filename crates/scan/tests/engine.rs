//! The scan library on its own, without the bridge: the engine drives the
//! real driver over the simulator's pty (never a mock of the serial layer),
//! publishes to a sink of its caller's, and stores every point before it
//! publishes it.

use specula_instrument::{Profile, Sample, SimConfig, spawn_simulator};
use specula_protocol::*;
use specula_scan::{DeviceSlot, Engine, EventSink, Opened, store};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Collects the events; on each point, checks that it is already on disk.
#[derive(Debug, Default)]
struct Sink {
    dir: Mutex<Option<PathBuf>>,
    events: Mutex<Vec<Event>>,
    on_disk_first: Mutex<Vec<bool>>,
}

impl EventSink for Sink {
    fn send(&self, event: Event) {
        if let Event::Point { scan_id, point } = &event {
            let dir = self.dir.lock().unwrap().clone().unwrap().join(scan_id);
            let stored = store::read_points(&dir, point.seq, point.seq + 1, 1).unwrap();
            self.on_disk_first
                .lock()
                .unwrap()
                .push(stored.first() == Some(point));
        }
        self.events.lock().unwrap().push(event);
    }
}

fn plan() -> ScanPlan {
    let mut p = ScanPlan::quick_survey_1550("4#");
    p.theta_i_deg = Steps::List(vec![30.0]);
    p.theta_r = ThetaRGrid {
        min_deg: 0.0,
        max_deg: 8.0,
        fine_step_deg: 1.0,
        coarse_step_deg: 2.0,
        fine_half_width_deg: 0.0,
    };
    p.polarizations = vec![Polarization::S];
    p.integration_ms = 1.0;
    p.averages = 1;
    p.repeats = 2;
    p
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_scan_runs_stores_each_point_before_publishing_it_and_the_driver_checks_limits() {
    let (engine, sim, sink, _data) =
        engine_on_sim(Profile::default_sim(), SimConfig::exact()).await;

    // A move outside the soft limits: the driver's refusal, as a `limit`
    // error, and nothing reaches the port.
    sim.clear_received();
    let e = engine
        .execute(
            Command::Move {
                axis: Axis::ThetaR,
                deg: 95.0,
            },
            1,
        )
        .await
        .unwrap_err();
    assert_eq!(e.code, ErrorCode::Limit, "{e}");
    assert!(e.message.contains("outside the soft limits"), "{e}");
    assert!(sim.received().iter().all(|r| !r.text.contains("MOVE")));

    let plan = plan();
    let total = plan.count();
    assert_eq!(total, 10, "5 θr × 2 repeats");
    let id = match engine
        .execute(Command::StartScan { plan: plan.clone() }, 1)
        .await
    {
        Ok(Reply::ScanStarted { scan_id }) => scan_id,
        r => panic!("{r:?}"),
    };
    let until = tokio::time::Instant::now() + Duration::from_secs(30);
    while engine.is_running() {
        assert!(tokio::time::Instant::now() < until, "the scan did not end");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let (summary, run) = engine.get(&id).unwrap();
    let references = run.references;
    assert_eq!(
        (summary.state, summary.done, summary.total),
        (ScanState::Finished, total, total)
    );
    assert_eq!(references.len(), 1, "one λ × one analyzer");
    let on_disk = sink.on_disk_first.lock().unwrap().clone();
    assert_eq!(on_disk, vec![true; total as usize]);
    let seqs: Vec<u64> = (sink.events.lock().unwrap().iter())
        .filter_map(|e| match e {
            Event::Point { point, .. } => Some(point.seq),
            _ => None,
        })
        .collect();
    assert_eq!(seqs, (0..total).collect::<Vec<_>>());
    // The export averages the repeats: 5 rows.
    let csv = engine
        .export(&id, specula_scan::export::ExportFormat::Csv)
        .await
        .unwrap();
    let rows = String::from_utf8(csv).unwrap();
    let data_rows = rows
        .lines()
        .filter(|l| l.starts_with(|c: char| c.is_ascii_digit()))
        .count();
    assert_eq!(data_rows, 5, "{rows}");
}

/// An engine on a simulator of sample 4# (`config`, 1000× faster) through `profile`, with
/// a sink that checks each point is on disk before it is published.
async fn engine_on_sim(
    profile: Profile,
    config: SimConfig,
) -> (
    Arc<Engine>,
    specula_instrument::SimHandle,
    Arc<Sink>,
    tempfile::TempDir,
) {
    let sim = spawn_simulator(
        SimConfig {
            sample: Sample::S4,
            ..config
        }
        .fast(1000.0),
    )
    .await
    .unwrap();
    let opened = Opened::open(profile, Some(sim.path()), "test".into(), None, 1000.0)
        .await
        .unwrap();
    let data = tempfile::tempdir().unwrap();
    let sink = Arc::new(Sink::default());
    *sink.dir.lock().unwrap() = Some(data.path().to_path_buf());
    let engine = Engine::open(
        data.path().to_path_buf(),
        sink.clone(),
        DeviceSlot::new(Some(opened)),
    )
    .unwrap();
    (engine, sim, sink, data)
}

/// Runs `plan` to its end against a noisy simulator with `profile`; returns the engine
/// (holding the scan), the scan's id and the data directory.
async fn finished_scan(
    profile: Profile,
    plan: ScanPlan,
) -> (Arc<Engine>, String, tempfile::TempDir) {
    let (engine, sim, _sink, data) = engine_on_sim(profile, SimConfig::default()).await;
    let id = run_to_end(&engine, plan).await;
    drop(sim);
    (engine, id, data)
}

/// Starts `plan` and waits (up to a minute) until the engine is idle again: the scan's id.
async fn run_to_end(engine: &Arc<Engine>, plan: ScanPlan) -> String {
    let id = match engine.execute(Command::StartScan { plan }, 1).await {
        Ok(Reply::ScanStarted { scan_id }) => scan_id,
        r => panic!("{r:?}"),
    };
    let until = tokio::time::Instant::now() + Duration::from_secs(60);
    while engine.is_running() {
        assert!(tokio::time::Instant::now() < until, "the scan did not end");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    id
}

/// A hemisphere at θi = 30°, φi = 0 (θr 20°, 30°, 50° × azimuth offsets whose φr = 180° + offset
/// come in mirror pairs about the plane of incidence), and the same directions with source
/// and detector swapped (θi 20°, 50° at φi 120°, 225° with the detector at θr = 30°, φr = 0 ≡
/// 360°), on the exact simulator over its pty: every stored BRDF is the sample model's at its
/// 4-D geometry, reciprocal (no analyzer: f(i, r) = f(r, i)) and, for an isotropic surface,
/// the same at φr and 2φi − φr for each analyzer, to 1e-12; the detector's φr axis was moved
/// there; the export carries the real φr.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_out_of_plane_scan_is_the_model_reciprocal_and_mirror_symmetric() {
    let (engine, sim, _sink, _data) =
        engine_on_sim(Profile::default_sim(), SimConfig::exact()).await;
    let mut forward = plan();
    forward.repeats = 1;
    forward.theta_r = ThetaRGrid::even(20.0, 50.0, 30.0);
    forward.polarizations = vec![Polarization::Unpolarized, Polarization::S, Polarization::P];
    forward.phi_r = Some(PhiRGrid {
        offsets_deg: Steps::List(vec![-135.0, -60.0, -45.0, 45.0, 60.0, 135.0]),
        arc: PhiRArc::Hemisphere,
    });
    // θr 20°, 50° and the specular 30° (always on the grid) × 6 offsets × 3 analyzers.
    assert_eq!(forward.count(), 3 * 6 * 3);
    // The profile's φr soft limits [0°, 360°]: φi 90° turns the detector to 270 + 135 = 405°.
    let mut turned = forward.clone();
    turned.phi_i_deg = Steps::List(vec![90.0]);
    let e = engine
        .execute(Command::StartScan { plan: turned }, 1)
        .await
        .unwrap_err();
    assert_eq!(e.code, ErrorCode::Limit, "{e}");
    assert!(
        e.message.contains("\"phi_r\"") && e.message.contains("405"),
        "{e}"
    );
    sim.clear_received();
    let a = run_to_end(&engine, forward.clone()).await;
    // The φr axis went to 180 − 135 = 45° (and the others): moved, not assumed.
    let moves: Vec<String> = sim
        .received()
        .into_iter()
        .map(|r| r.text)
        .filter(|t| t.starts_with("MOVE:PHIR"))
        .collect();
    for want in [
        "45.0000", "120.0000", "135.0000", "225.0000", "240.0000", "315.0000",
    ] {
        assert!(
            moves.iter().any(|m| m.ends_with(want)),
            "no MOVE:PHIR {want} in {moves:?}"
        );
    }
    // …and is there, read back through the driver: the last point's φr = 180 + 135°.
    let last = forward.points().last().copied().unwrap();
    assert_eq!(last.phi_r_deg, 315.0);
    assert_eq!(sim.true_positions()[3], 315.0);
    match engine.execute(Command::GetStatus, 1).await {
        Ok(Reply::Status { status }) => assert_eq!(status.phi_r_deg, 315.0, "{status:?}"),
        r => panic!("{r:?}"),
    }
    let mut swapped = forward.clone();
    swapped.theta_i_deg = Steps::List(vec![20.0, 50.0]);
    swapped.phi_i_deg = Steps::List(vec![120.0, 225.0]);
    swapped.theta_r = ThetaRGrid::even(30.0, 30.0, 1.0);
    swapped.polarizations = vec![Polarization::Unpolarized];
    // φi 120°: φr 300 + 60 = 360°; φi 225°: 45 − 45 = 0°.
    swapped.phi_r = Some(PhiRGrid {
        offsets_deg: Steps::List(vec![-45.0, 60.0]),
        arc: PhiRArc::Hemisphere,
    });
    let b = run_to_end(&engine, swapped).await;
    let stored =
        |id: &str| store::read_points(&data_dir(&engine, id), 0, u64::MAX, u64::MAX).unwrap();
    let (pa, pb) = (stored(&a), stored(&b));
    assert_eq!(pa.len(), 54);
    assert_eq!(pb.len(), 2 * 2 * 2);
    let model = specula_instrument::sim::sample_model(Sample::S4);
    for p in pa.iter().chain(&pb) {
        let g = specula_brdf::Geometry::new(p.theta_i_deg, p.phi_i_deg, p.theta_r_deg, p.phi_r_deg)
            .unwrap();
        let want = model.eval(&g, p.lambda_nm, p.polarization).unwrap();
        assert!(want > 0.0, "{p:?}");
        assert!(
            ((p.brdf - want) / want).abs() < 1e-12,
            "seq {}: {} vs the model's {want}",
            p.seq,
            p.brdf
        );
    }
    let same_phi = |x: f64, y: f64| (x - y).rem_euclid(360.0).min((y - x).rem_euclid(360.0)) < 1e-9;
    let find = |set: &[ScanPoint], g: [f64; 4], pol: Polarization| -> f64 {
        let hits: Vec<f64> = set
            .iter()
            .filter(|p| {
                p.theta_i_deg == g[0]
                    && same_phi(p.phi_i_deg, g[1])
                    && p.theta_r_deg == g[2]
                    && same_phi(p.phi_r_deg, g[3])
                    && p.polarization == pol
            })
            .map(|p| p.brdf)
            .collect();
        assert_eq!(hits.len(), 1, "{g:?} {pol:?}");
        hits[0]
    };
    let close = |x: f64, y: f64| ((x - y) / y).abs() < 1e-12;
    let mut reciprocal = 0;
    for tr in [20.0, 50.0] {
        for phi_r in [120.0, 225.0] {
            let f_ir = find(&pa, [30.0, 0.0, tr, phi_r], Polarization::Unpolarized);
            let f_ri = find(&pb, [tr, phi_r, 30.0, 0.0], Polarization::Unpolarized);
            assert!(close(f_ir, f_ri), "θr {tr} φr {phi_r}: {f_ir} vs {f_ri}");
            reciprocal += 1;
        }
    }
    assert_eq!(reciprocal, 4);
    // φr → 2φi − φr (φi = 0): 180 + o ↔ 180 − o.
    for p in &pa {
        let mirror = find(
            &pa,
            [30.0, 0.0, p.theta_r_deg, -p.phi_r_deg],
            p.polarization,
        );
        assert!(close(p.brdf, mirror), "{p:?} vs {mirror}");
    }
    // Out of plane the three analyzers differ (the test above is not vacuous).
    let s = find(&pa, [30.0, 0.0, 30.0, 225.0], Polarization::S);
    let pp = find(&pa, [30.0, 0.0, 30.0, 225.0], Polarization::P);
    assert!(((s - pp) / s).abs() > 1e-3, "{s} {pp}");
    // The export's φr column is the points' φr.
    let (_, ds) = exported(&engine, &a).await;
    let mut phis: Vec<f64> = ds.phi_r_deg().to_vec();
    phis.sort_by(f64::total_cmp);
    phis.dedup();
    assert_eq!(phis, vec![45.0, 120.0, 135.0, 225.0, 240.0, 315.0]);
}

/// The great circle through the specular direction perpendicular to the plane of incidence
/// (θi 30°, φi 0, arc angles α −45°, −20°, 0, 20°, 45°, three analyzers) on the exact
/// simulator over its pty: the goniometer is moved to each direction — at α = ±45° θr =
/// acos(cos 45° cos 30°) = acos(√6/4) = 52.2388° and φr = 180° ± atan2(1, 1/2) = 180° ±
/// 63.4349° (116.5651°, 243.4349°) — every stored BRDF is the sample model's there, the
/// arc is mirror-symmetric (α ↔ −α: φr ↔ 360° − φr, same θr) for each analyzer of an
/// isotropic surface, reciprocal (no analyzer: source and detector swapped, f(i, r) =
/// f(r, i)), and a scan paused mid-arc resumes at the next α without measuring a point twice.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_great_circle_scan_moves_to_each_arc_direction_and_is_the_model_there() {
    let (engine, sim, _sink, _data) =
        engine_on_sim(Profile::default_sim(), SimConfig::exact()).await;
    let mut arc = plan();
    arc.repeats = 1;
    arc.polarizations = vec![Polarization::Unpolarized, Polarization::S, Polarization::P];
    arc.phi_r = Some(PhiRGrid {
        offsets_deg: Steps::List(vec![-45.0, -20.0, 0.0, 20.0, 45.0]),
        arc: PhiRArc::GreatCircle,
    });
    assert_eq!(arc.count(), 5 * 3);
    sim.clear_received();
    let a = run_to_end(&engine, arc.clone()).await;
    let moves: Vec<String> = sim.received().into_iter().map(|r| r.text).collect();
    for want in [
        "MOVE:THETAR 52.2388",
        "MOVE:PHIR 116.5651",
        "MOVE:PHIR 243.4349",
        "MOVE:THETAR 30.0000",
    ] {
        assert!(moves.iter().any(|m| m == want), "no {want} in {moves:?}");
    }
    // The last point, α 45°, is where the goniometer is.
    let at = sim.true_positions();
    assert!(
        (at[2] - 52.238_756).abs() < 1e-4 && (at[3] - 243.434_949).abs() < 1e-4,
        "{at:?}"
    );
    let stored =
        |id: &str| store::read_points(&data_dir(&engine, id), 0, u64::MAX, u64::MAX).unwrap();
    let pa = stored(&a);
    assert_eq!(pa.len(), 15);
    // The model where the goniometer went: the moves carry 4 decimals.
    let model = specula_instrument::sim::sample_model(Sample::S4);
    let sent = |v: f64| (v * 1e4).round() / 1e4;
    for p in &pa {
        let g = specula_brdf::Geometry::new(
            p.theta_i_deg,
            p.phi_i_deg,
            sent(p.theta_r_deg),
            sent(p.phi_r_deg),
        )
        .unwrap();
        let want = model.eval(&g, p.lambda_nm, p.polarization).unwrap();
        assert!(
            want > 0.0 && ((p.brdf - want) / want).abs() < 1e-12,
            "{p:?} vs {want}"
        );
    }
    let find = |set: &[ScanPoint], theta_r: f64, phi_r: f64, pol: Polarization| -> f64 {
        let hits: Vec<f64> = set
            .iter()
            .filter(|p| {
                (p.theta_r_deg - theta_r).abs() < 1e-9
                    && (p.phi_r_deg - phi_r).abs() < 1e-9
                    && p.polarization == pol
            })
            .map(|p| p.brdf)
            .collect();
        assert_eq!(hits.len(), 1, "θr {theta_r} φr {phi_r} {pol:?}");
        hits[0]
    };
    // Mirror symmetry, every point (α 0 is its own mirror).
    for p in &pa {
        let mirror = find(&pa, p.theta_r_deg, 360.0 - p.phi_r_deg, p.polarization);
        assert!(
            ((p.brdf - mirror) / mirror).abs() < 1e-12,
            "{p:?} vs {mirror}"
        );
    }
    // Out of the plane the analyzers differ (the symmetry above is not vacuous).
    // (At α 20°, within the specular lobe; at 45° the diffuse term is all there is.)
    let (r20, f20) = great_circle_direction(30.0, 20.0);
    let s = find(&pa, r20, 180.0 + f20, Polarization::S);
    let pp = find(&pa, r20, 180.0 + f20, Polarization::P);
    assert!(((s - pp) / s).abs() > 1e-3, "{s} {pp}");
    let (r45, f45) = great_circle_direction(30.0, 45.0);
    // Reciprocity at α 45°: the source where the detector went, (52.2388°, 243.4349°) (the
    // moves' 4 decimals: Eq. (1) divides by the cos θi of the plan), the detector at θr 30°,
    // φr ((243.4349 + 180) mod 360) − 63.4349 = 0.
    let mut swapped = plan();
    swapped.repeats = 1;
    swapped.polarizations = vec![Polarization::Unpolarized];
    swapped.theta_i_deg = Steps::List(vec![sent(r45)]);
    swapped.phi_i_deg = Steps::List(vec![sent(180.0 + f45)]);
    swapped.theta_r = ThetaRGrid::even(30.0, 30.0, 1.0);
    swapped.phi_r = Some(PhiRGrid {
        offsets_deg: Steps::List(vec![-(sent(180.0 + f45) + 180.0).rem_euclid(360.0)]),
        arc: PhiRArc::Hemisphere,
    });
    let b = run_to_end(&engine, swapped).await;
    let pb = stored(&b);
    let back: Vec<&ScanPoint> = pb.iter().filter(|p| p.theta_r_deg == 30.0).collect();
    assert_eq!(back.len(), 1, "{pb:?}");
    assert_eq!(back[0].phi_r_deg, 0.0, "{:?}", back[0]);
    let forward = find(&pa, r45, 180.0 + f45, Polarization::Unpolarized);
    assert!(
        ((back[0].brdf - forward) / forward).abs() < 1e-9,
        "{back:?} vs {forward}"
    );
    // Paused after its 7th point (the analyzers of α −45°, −20° and the first of α 0),
    // the arc resumes at the 8th and stores each point once, at the same directions.
    // Reads of 2 × 10 s (20 ms on the simulator at 1000×) leave the pause time to land.
    arc.integration_ms = 10_000.0;
    arc.averages = 2;
    let c = match engine
        .execute(Command::StartScan { plan: arc.clone() }, 1)
        .await
    {
        Ok(Reply::ScanStarted { scan_id }) => scan_id,
        r => panic!("{r:?}"),
    };
    let until = tokio::time::Instant::now() + Duration::from_secs(60);
    while stored(&c).len() < 7 {
        assert!(tokio::time::Instant::now() < until, "no 7 points");
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    engine.execute(Command::PauseScan, 1).await.unwrap();
    while engine.is_running() {
        assert!(
            tokio::time::Instant::now() < until,
            "the pause did not land"
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let before = stored(&c).len();
    assert!(before < 15, "the scan ended before the pause");
    match engine
        .execute(
            Command::ResumeScan {
                scan_id: Some(c.clone()),
            },
            1,
        )
        .await
    {
        Ok(Reply::ScanStarted { .. }) => {}
        r => panic!("{r:?}"),
    }
    while engine.is_running() {
        assert!(
            tokio::time::Instant::now() < until,
            "the resumed scan did not end"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let mut pc = stored(&c);
    pc.sort_by_key(|p| p.seq);
    let seqs: Vec<u64> = pc.iter().map(|p| p.seq).collect();
    assert_eq!(seqs, (0..15).collect::<Vec<u64>>());
    for (p, q) in pc.iter().zip(arc.points()) {
        assert_eq!(
            (p.theta_r_deg, p.phi_r_deg),
            (q.theta_r_deg, q.phi_r_deg),
            "seq {}",
            p.seq
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_export_carries_each_points_budget_from_repeated_references_and_the_profile() {
    // The simulator's profile with an `[uncertainty]` table: Ω_r known to 1 %, the θr
    // encoder to 0.02°, a mirror of R = 0.95 at 1200 nm and 0.97 at 2400 nm (±0.005).
    let text = format!(
        "{}\n[uncertainty]\nomega_r_rel = 0.01\ntheta_r_deg = 0.02\n\
         mirror = [[1200.0, 0.95, 0.005], [2400.0, 0.97, 0.005]]\n",
        specula_instrument::profile::DEFAULT_PROFILE_TOML
    );
    let profile = Profile::from_toml_str(&text, "test.toml").unwrap();
    let mut plan = plan();
    plan.repeats = 3;
    let (engine, id, _data) = finished_scan(profile, plan).await;
    let (_, run) = engine.get(&id).unwrap();
    // The references are read `repeats` times each, with their spread.
    let [r] = run.references.as_slice() else {
        panic!("{:?}", run.references)
    };
    assert_eq!(r.reads, 3);
    assert!(r.l_o_u > 0.0 && r.l_dark_u > 0.0, "{r:?}");
    assert!(
        run.uncertainty.is_some(),
        "the run keeps the profile's constants"
    );
    // …and its response (the default profile's [response]: the 2e-3 sr aperture, a 0.1°
    // beam, 3 × 8 nodes), in run.json and plan.json, for a fit of the scan to model.
    let response = specula_brdf::ResponseSpec {
        omega_r_sr: 2e-3,
        beam_divergence_deg: 0.1,
        radial_nodes: 3,
        azimuthal_nodes: 8,
    };
    assert_eq!(run.response, Some(response));
    let plan_json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(data_dir(&engine, &id).join("plan.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(plan_json["response"]["beam_divergence_deg"], 0.1);
    // Each stored point is Eq. (1) times R_m(1550 nm) = 0.95 + 0.02 · 350/1200 (by hand).
    let r_m = 0.95 + 0.02 * 350.0 / 1200.0;
    let dir = data_dir(&engine, &id);
    let points = store::read_points(&dir, 0, u64::MAX, u64::MAX).unwrap();
    for p in &points {
        let cos_i = p.theta_i_deg.to_radians().cos();
        let f = (p.signal - r.l_dark) / ((r.l_o - r.l_dark) * run.omega_r_sr * cos_i) * r_m;
        assert!((p.brdf - f).abs() <= 1e-12 * f.abs(), "{} vs {f}", p.brdf);
    }
    // The export: σ and σ_run per geometry, read back through specula-data.
    let (text, ds) = exported(&engine, &id).await;
    assert!(text.contains(",sigma_sr,sigma_run_sr"), "{text}");
    assert_eq!(ds.len(), 5);
    for row in 0..ds.len() {
        let pt = ds.point(row);
        let group: Vec<&ScanPoint> = points
            .iter()
            .filter(|p| p.theta_r_deg == pt.theta_r_deg)
            .collect();
        assert_eq!(group.len(), 3);
        let f = pt.brdf;
        // The run-shared part by hand: L_o, L_dark, Ω_r and the mirror (JCGM 100 Eq. (10)
        // with ∂f/∂L_o = −f/M, ∂f/∂L_dark = R_m (N − M)/(M D), ∂f/∂Ω_r = −f/Ω_r,
        // ∂f/∂R_m = f/R_m).
        let cos_i = pt.theta_i_deg.to_radians().cos();
        let m = r.l_o - r.l_dark;
        let d = m * run.omega_r_sr * cos_i;
        let n = group.iter().map(|p| p.signal).sum::<f64>() / 3.0 - r.l_dark;
        let u_run = [
            f / m * r.l_o_u,
            r_m * (n - m) / (m * d) * r.l_dark_u,
            f * 0.01,
            f / r_m * 0.005,
        ]
        .iter()
        .map(|c| c * c)
        .sum::<f64>()
        .sqrt();
        let got = pt.sigma_run.unwrap();
        assert!(
            (got - u_run).abs() <= 1e-9 * u_run,
            "row {row}: {got} vs {u_run}"
        );
        // The per-point part: the repeats' s/√n through ∂f/∂L_r = R_m/D, and the θr
        // encoder through the curve's slope; σ is at least the repeats' part.
        let s = group.iter().map(|p| p.signal).collect::<Vec<_>>();
        let mean = s.iter().sum::<f64>() / 3.0;
        let sd_mean = (s.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 2.0 / 3.0).sqrt();
        let repeats_part = r_m / d * sd_mean;
        let sigma = pt.sigma.unwrap();
        assert!(sigma >= repeats_part * (1.0 - 1e-9), "row {row}");
        assert!(sigma > repeats_part, "row {row}: the θr encoder adds to it");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_an_uncertainty_table_sigma_is_the_repeats_and_sigma_run_the_references() {
    let mut plan = plan();
    plan.repeats = 3;
    let (engine, id, _data) = finished_scan(Profile::default_sim(), plan).await;
    let (_, run) = engine.get(&id).unwrap();
    let r = run.references[0];
    let (_, ds) = exported(&engine, &id).await;
    let dir = data_dir(&engine, &id);
    let points = store::read_points(&dir, 0, u64::MAX, u64::MAX).unwrap();
    for pt in ds.points() {
        let f: Vec<f64> = points
            .iter()
            .filter(|p| p.theta_r_deg == pt.theta_r_deg)
            .map(|p| p.brdf)
            .collect();
        // σ: the repeats' standard uncertainty of the mean, s/√n of the BRDF values (as
        // before the budget: nothing else per point is characterised).
        let mean = f.iter().sum::<f64>() / 3.0;
        let u = (f.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 2.0 / 3.0).sqrt();
        let got = pt.sigma.unwrap();
        assert!((got - u).abs() <= 1e-9 * u, "{got} vs {u}");
        // σ_run: the references' spread alone (Ω_r and the mirror not characterised).
        let m = r.l_o - r.l_dark;
        let d = m * run.omega_r_sr * pt.theta_i_deg.to_radians().cos();
        let n = pt.brdf * d;
        let u_run = (pt.brdf / m * r.l_o_u).hypot((n - m) / (m * d) * r.l_dark_u);
        let got = pt.sigma_run.unwrap();
        assert!((got - u_run).abs() <= 1e-9 * u_run, "{got} vs {u_run}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_scan_of_single_reads_exports_no_uncertainty_as_before() {
    let mut plan = plan();
    plan.repeats = 1;
    let (engine, id, _data) = finished_scan(Profile::default_sim(), plan).await;
    let (text, ds) = exported(&engine, &id).await;
    assert!(!text.contains("sigma_run_sr"), "{text}");
    assert!(!ds.has_sigma() && !ds.has_sigma_run());
}

/// The scan's CSV export, as text and as the dataset specula-data reads from it.
async fn exported(engine: &Engine, id: &str) -> (String, specula_data::Dataset) {
    let csv = engine
        .export(id, specula_scan::export::ExportFormat::Csv)
        .await
        .unwrap();
    let text = String::from_utf8(csv).unwrap();
    let ds = specula_data::read_bytes(
        text.as_bytes(),
        "export.csv",
        None,
        &specula_data::ReadOptions::default(),
    )
    .unwrap()
    .dataset;
    (text, ds)
}

fn data_dir(engine: &Engine, id: &str) -> PathBuf {
    engine.run_file(id).unwrap().0
}
