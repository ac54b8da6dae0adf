//! Stop now (issue #20 item 4): abort, pause and the emergency stop interrupt the
//! point in flight — mid-move and mid-read — through the real driver on the
//! simulator's pty (never a mock of the serial layer), send the stop at once,
//! close the shutter, and keep every stored point.
//!
//! The simulator runs in real time here (20°/s): a 20° move takes a second, so
//! "mid-move" is a wide window; each test waits for the event it needs (the
//! command on the simulator's port) rather than sleeping.

use specula_instrument::{Profile, Sample, SimConfig, SimHandle, spawn_simulator};
use specula_protocol::*;
use specula_scan::{DeviceSlot, Engine, EventSink, Opened, store};
use std::sync::Arc;
use std::time::Duration;
use tokio::time::Instant;

/// Generous: the machine is shared and loaded.
const WAIT: Duration = Duration::from_secs(60);

#[derive(Debug, Default)]
struct Sink;

impl EventSink for Sink {
    fn send(&self, _event: Event) {}
}

fn default_toml() -> String {
    std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../instrument/profiles/default.toml"),
    )
    .unwrap()
}

/// θi = 30°, θr = 0, 20, (the specular 30,) 40, 60° (20° moves: 1 s each at the simulator's 20°/s), one λ,
/// s only; `integration_ms` per read.
fn plan(integration_ms: f64) -> ScanPlan {
    let mut p = ScanPlan::quick_survey_1550("4#");
    p.theta_i_deg = Steps::List(vec![30.0]);
    p.theta_r = ThetaRGrid::even(0.0, 60.0, 20.0);
    p.polarizations = vec![Polarization::S];
    p.integration_ms = integration_ms;
    p.averages = 1;
    p.repeats = 1;
    p
}

/// An engine on a real-time exact simulator (`speed_deg_s`) through `profile`.
async fn engine_on_sim(
    profile: Profile,
    speed_deg_s: f64,
) -> (Arc<Engine>, SimHandle, tempfile::TempDir) {
    let sim = spawn_simulator(SimConfig {
        sample: Sample::S4,
        speed_deg_s,
        ..SimConfig::exact()
    })
    .await
    .unwrap();
    let opened = Opened::open(profile, Some(sim.path()), "test".into(), None, 1.0)
        .await
        .unwrap();
    let data = tempfile::tempdir().unwrap();
    let engine = Engine::open(
        data.path().to_path_buf(),
        Arc::new(Sink),
        DeviceSlot::new(Some(opened)),
    )
    .unwrap();
    (engine, sim, data)
}

async fn wait_stopped(engine: &Engine) {
    let until = Instant::now() + WAIT;
    while engine.is_running() {
        assert!(Instant::now() < until, "the scan did not stop");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

/// The lines the simulator received from entry `from` on.
fn since(sim: &SimHandle, from: usize) -> Vec<String> {
    sim.received()
        .get(from..)
        .unwrap_or_default()
        .iter()
        .map(|r| r.text.clone())
        .collect()
}

/// `lines` begin with the stop: a done poll written before the request may precede it,
/// nothing else.
fn stop_comes_first(lines: &[String], stop: &str, poll: &str) {
    let first = lines.iter().position(|l| l != poll);
    assert!(
        first.is_some_and(|i| i <= 1 && lines[i] == stop),
        "the stop was not the next command on the port: {lines:?}"
    );
}

async fn start(engine: &Arc<Engine>, plan: ScanPlan) -> String {
    match engine.execute(Command::StartScan { plan }, 1).await {
        Ok(Reply::ScanStarted { scan_id }) => scan_id,
        r => panic!("{r:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn abort_mid_move_stops_the_axis_short_of_its_target_and_keeps_the_stored_points() {
    let (engine, sim, data) = engine_on_sim(Profile::default_sim(), 20.0).await;
    let plan = plan(1.0);
    // The points before θr = 40° (0, 20 and the specular 30) are measured; the move to
    // θr 40 is under way when the driver polls for motion done after it.
    let before = plan
        .iter_from(0)
        .position(|p| p.theta_r_deg == 40.0)
        .unwrap() as u64;
    assert!(before >= 2);
    let id = start(&engine, plan).await;
    let at = sim
        .received_in_order(0, &["MOVE:THETAR 40", "MOVE:BUSY?"], WAIT)
        .await;
    engine.execute(Command::AbortScan, 7).await.unwrap();
    wait_stopped(&engine).await;

    let after = since(&sim, at);
    stop_comes_first(&after, "MOVE:STOP", "MOVE:BUSY?");
    assert!(
        after.iter().any(|l| l == "SHUT CLOSE"),
        "the shutter was not closed: {after:?}"
    );
    let (summary, _) = engine.get(&id).unwrap();
    assert_eq!(summary.state, ScanState::Aborted);
    assert_eq!(
        summary.done, before,
        "the points before θr 40 stored, not it"
    );
    let stored = store::read_points(&data.path().join(&id), 0, 100, 100).unwrap();
    assert_eq!(
        stored.iter().map(|p| p.seq).collect::<Vec<_>>(),
        (0..before).collect::<Vec<_>>()
    );

    // Through the driver (the port resynchronizes after the cancelled poll): θr stopped
    // between where it was and its target, and stays there; the shutter is closed.
    let mut d = engine.device().lock().await.unwrap();
    let p1 = d.position(Axis::ThetaR).await.unwrap();
    assert!(
        p1 > 20.0 && p1 < 40.0,
        "θr = {p1}: not stopped short of 40°"
    );
    let busy = d
        .query_raw("main", "MOVE:BUSY?", "^[01]$", Duration::from_secs(5))
        .await
        .unwrap();
    assert_eq!(busy.last().map(String::as_str), Some("0"), "still moving");
    assert!(!d.shutter().await.unwrap(), "the shutter is open");
    drop(d);

    // Aborted, resumable as before: the rest is measured, each point once.
    engine
        .execute(
            Command::ResumeScan {
                scan_id: Some(id.clone()),
            },
            7,
        )
        .await
        .unwrap();
    wait_stopped(&engine).await;
    let (summary, _) = engine.get(&id).unwrap();
    assert_eq!(
        (summary.state, summary.done),
        (ScanState::Finished, summary.total)
    );
    let stored = store::read_points(&data.path().join(&id), 0, 100, 100).unwrap();
    assert_eq!(
        stored.iter().map(|p| p.seq).collect::<Vec<_>>(),
        (0..summary.total).collect::<Vec<_>>()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pause_mid_move_and_mid_read_then_resume_measures_every_point_exactly_once() {
    // 400 ms reads: READ? is outstanding long enough to pause in the middle of it.
    let (engine, sim, data) = engine_on_sim(Profile::default_sim(), 20.0).await;
    let id = start(&engine, plan(400.0)).await;

    // 1. Mid-move (to θr 20, point 1).
    let at = sim
        .received_in_order(0, &["MOVE:THETAR 20", "MOVE:BUSY?"], WAIT)
        .await;
    engine.execute(Command::PauseScan, 7).await.unwrap();
    wait_stopped(&engine).await;
    stop_comes_first(&since(&sim, at), "MOVE:STOP", "MOVE:BUSY?");
    let (summary, _) = engine.get(&id).unwrap();
    assert_eq!((summary.state, summary.done), (ScanState::Paused, 1));
    let mut d = engine.device().lock().await.unwrap();
    let p = d.position(Axis::ThetaR).await.unwrap();
    assert!(p > 0.0 && p < 20.0, "θr = {p}");
    drop(d);

    // 2. Mid-read: the resumed run moves to θr 20 again and reads; pause while READ?
    // is outstanding. Its late reply must not be taken for the next command's.
    let from = sim.received().len();
    engine
        .execute(Command::ResumeScan { scan_id: None }, 7)
        .await
        .unwrap();
    sim.received_in_order(from, &["MOVE:THETAR 20", "READ?"], WAIT)
        .await;
    engine.execute(Command::PauseScan, 7).await.unwrap();
    wait_stopped(&engine).await;
    let (summary, _) = engine.get(&id).unwrap();
    assert_eq!((summary.state, summary.done), (ScanState::Paused, 1));
    let mut d = engine.device().lock().await.unwrap();
    assert!(!d.shutter().await.unwrap(), "the shutter is open");
    // The reading's late reply is not this position's.
    let p = d.position(Axis::ThetaR).await.unwrap();
    assert!((p - 20.0).abs() < 1e-6, "θr = {p}");
    drop(d);

    // 3. Resume to the end: every point exactly once, each a real reading.
    engine
        .execute(Command::ResumeScan { scan_id: None }, 7)
        .await
        .unwrap();
    wait_stopped(&engine).await;
    let (summary, _) = engine.get(&id).unwrap();
    assert_eq!(
        (summary.state, summary.done),
        (ScanState::Finished, summary.total)
    );
    let stored = store::read_points(&data.path().join(&id), 0, 100, 100).unwrap();
    assert_eq!(
        stored.iter().map(|p| p.seq).collect::<Vec<_>>(),
        (0..summary.total).collect::<Vec<_>>()
    );
    for p in &stored {
        assert!(p.signal.is_finite() && p.signal > 0.0, "{p:?}");
        assert!(p.brdf.is_finite(), "{p:?}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_emergency_stop_with_no_scan_stops_a_manual_move() {
    let (engine, sim, _data) = engine_on_sim(Profile::default_sim(), 20.0).await;
    engine
        .execute(Command::SetShutter { open: true }, 1)
        .await
        .unwrap();
    let from = sim.received().len();
    let e = engine.clone();
    let mv = tokio::spawn(async move {
        e.execute(
            Command::Move {
                axis: Axis::ThetaR,
                deg: 60.0,
            },
            1,
        )
        .await
    });
    let at = sim
        .received_in_order(from, &["MOVE:THETAR 60", "MOVE:BUSY?"], WAIT)
        .await;
    // Any operator may send it (client 2 does not control the instrument).
    engine.execute(Command::EmergencyStop, 2).await.unwrap();
    let moved = tokio::time::timeout(WAIT, mv).await.unwrap().unwrap();
    let err = moved.unwrap_err();
    assert!(err.message.contains("emergency stop"), "{err}");
    let after = since(&sim, at);
    stop_comes_first(&after, "MOVE:STOP", "MOVE:BUSY?");
    let mut d = engine.device().lock().await.unwrap();
    let p = d.position(Axis::ThetaR).await.unwrap();
    assert!(p > 0.0 && p < 60.0, "θr = {p}: not stopped short of 60°");
    assert!(!d.shutter().await.unwrap(), "the shutter is open");
    drop(d);
    // The instrument is usable afterwards.
    engine
        .execute(
            Command::Move {
                axis: Axis::ThetaR,
                deg: 0.0,
            },
            1,
        )
        .await
        .unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_profile_without_a_stop_still_aborts_at_once_and_closes_the_shutter() {
    let text = default_toml().replace("stop = { send = \"MOVE:STOP\" }\n", "");
    assert!(!text.contains("stop = "));
    let profile = Profile::from_toml_str(&text, "no-stop.toml").unwrap();
    // 10°/s: the 20° move takes 2 s.
    let (engine, sim, _data) = engine_on_sim(profile, 10.0).await;
    let id = start(&engine, plan(1.0)).await;
    let at = sim
        .received_in_order(0, &["MOVE:THETAR 20", "MOVE:BUSY?"], WAIT)
        .await;
    engine.execute(Command::AbortScan, 7).await.unwrap();
    wait_stopped(&engine).await;
    let stopped = std::time::Instant::now();
    let (summary, _) = engine.get(&id).unwrap();
    assert_eq!((summary.state, summary.done), (ScanState::Aborted, 1));
    let after = since(&sim, at);
    assert!(after.iter().all(|l| l != "MOVE:STOP"), "{after:?}");
    assert!(after.iter().any(|l| l == "SHUT CLOSE"), "{after:?}");
    // The run did not wait for the motion: with no stop command the scan is aborted
    // before the axis arrives (the simulator moves in real time: 2 s for the 20°).
    let moved = sim
        .received()
        .iter()
        .find(|r| r.text.starts_with("MOVE:THETAR 20"))
        .map(|r| r.at)
        .unwrap();
    let arrives = moved + Duration::from_secs(2);
    assert!(
        stopped < arrives,
        "aborted {:?} after the move began: it waited for the motion",
        stopped - moved
    );
    // And the axis is still on its way, when the question gets there in time (not
    // always so on a loaded machine: the question waits for the device's lock).
    let mut d = engine.device().lock().await.unwrap();
    let busy = d
        .query_raw("main", "MOVE:BUSY?", "^[01]$", Duration::from_secs(5))
        .await
        .unwrap();
    if std::time::Instant::now() + Duration::from_millis(200) < arrives {
        assert_eq!(busy.last().map(String::as_str), Some("1"), "{after:?}");
    }
}

#[test]
fn the_stop_operation_is_validated() {
    let toml = default_toml();
    let err = |text: &str| {
        Profile::from_toml_str(text, "p.toml")
            .unwrap_err()
            .to_string()
    };
    // A stop never waits.
    let e = err(&toml.replace(
        "stop = { send = \"MOVE:STOP\" }",
        "stop = { send = \"MOVE:STOP\", wait_done = true }",
    ));
    assert!(e.contains("devices.goniometer.stop.wait_done"), "{e}");
    // It has no value.
    let e = err(&toml.replace(
        "stop = { send = \"MOVE:STOP\" }",
        "stop = { send = \"MOVE:STOP {value}\" }",
    ));
    assert!(e.contains("devices.goniometer.stop.send"), "{e}");
    // Only the devices that move have one.
    let e = err(&toml.replace(
        "set = { send = \"SHUT {value}\" }",
        "set = { send = \"SHUT {value}\" }\nstop = { send = \"SHUT CLOSED\" }",
    ));
    assert!(
        e.contains("devices.shutter.stop") && e.contains("not an operation of the shutter"),
        "{e}"
    );
    // Per axis: `{axis}` is the goniometer's only.
    let p = Profile::from_toml_str(
        &toml.replace(
            "stop = { send = \"MOVE:STOP\" }",
            "stop = { send = \"MOVE:{axis}:STOP\" }",
        ),
        "p.toml",
    )
    .unwrap();
    let g = p
        .device(specula_instrument::DeviceKind::Goniometer)
        .unwrap();
    assert!(g.op("stop").unwrap().send.uses_axis());
    let e = err(&toml.replace(
        "get = { send = \"WAV?\"",
        "stop = { send = \"WAV:{axis}:STOP\" }\nget = { send = \"WAV?\"",
    ));
    assert!(e.contains("devices.wavelength.stop.send"), "{e}");
}
