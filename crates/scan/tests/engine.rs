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
    let sim = spawn_simulator(
        SimConfig {
            sample: Sample::S4,
            ..SimConfig::exact()
        }
        .fast(1000.0),
    )
    .await
    .unwrap();
    let opened = Opened::open(
        Profile::default_sim(),
        Some(sim.path()),
        "test".into(),
        None,
        1000.0,
    )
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
    let (summary, _, references) = engine.get(&id).unwrap();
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
