//! kill -9 of the real `specula-bridge` binary mid-scan: a restarted bridge
//! on the same data directory lists the scan as interrupted, cuts a torn last
//! line, and resume completes it with points 0..N−1 exactly once.

mod common;

use common::*;
use specula_instrument::{Sample, sim::sample_model};
use specula_protocol::*;
use std::io::Write;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_mid_scan_then_restart_and_resume_loses_and_duplicates_nothing() {
    let data = tempfile::tempdir().unwrap();
    let crashed = kill_9_at_point(data.path(), 20).await;
    crash_restart_resume(data.path(), crashed).await;
}

/// An out-of-plane hemisphere (θi 30°, θr 0..80° step 20° and the specular 30°, azimuth
/// offsets −150..150° step 60°, s and p, two λ: 144 points) killed -9 mid-scan resumes like
/// an in-plane one, and every point's BRDF is the simulated sample's model at its 4-D
/// geometry (as the instrument's response measures it).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_out_of_plane_scan_killed_9_resumes_with_each_point_once_and_the_model() {
    let mut plan = plan(1, &[1300.0, 1550.0]);
    plan.theta_r = ThetaRGrid::even(0.0, 80.0, 20.0);
    plan.phi_r = Some(PhiRGrid {
        offsets_deg: Steps::Range {
            start: -150.0,
            stop: 150.0,
            step: 60.0,
        },
        arc: PhiRArc::Hemisphere,
    });
    assert_eq!(plan.count(), 2 * 2 * 6 * 6);
    let data = tempfile::tempdir().unwrap();
    let crashed = kill_9_at_point_of(data.path(), plan, 30).await;
    let all = crash_restart_resume(data.path(), crashed).await;
    // The simulator measures as its profile's `[response]` says: the model averaged over
    // the detector's aperture and the beam's divergence around the nominal 4-D geometry.
    let model = sample_model(Sample::S4);
    let spec = specula_instrument::Profile::default_sim().response.unwrap();
    let response = specula_brdf::Response::new(spec).unwrap();
    let mut azimuths: Vec<f64> = all.iter().map(|p| p.phi_r_deg).collect();
    azimuths.sort_by(f64::total_cmp);
    azimuths.dedup();
    assert_eq!(azimuths, vec![30.0, 90.0, 150.0, 210.0, 270.0, 330.0]);
    for p in &all {
        let g = specula_brdf::Geometry::new(p.theta_i_deg, p.phi_i_deg, p.theta_r_deg, p.phi_r_deg)
            .unwrap();
        let want = specula_brdf::response::measure(
            &response.nodes(&g).unwrap(),
            &model,
            p.lambda_nm,
            p.polarization,
        )
        .unwrap();
        assert!(
            (p.brdf - want).abs() <= 1e-9 * want.abs(),
            "seq {} at {g:?}: brdf {} vs the model's {want}",
            p.seq,
            p.brdf
        );
    }
}

/// After a kill -9 (`crashed`: the scan's id, its total and the events a client had), a
/// torn last line added; then a bridge restarted on `data` lists the scan interrupted with
/// its stored points, and resume completes it with points 0..N−1 exactly once, the stored
/// ones unchanged: all of them, by seq.
async fn crash_restart_resume(
    data: &std::path::Path,
    (id, total, before): (String, u64, Vec<Event>),
) -> Vec<ScanPoint> {
    let seen = points_of(&before);

    let dir = data.join(&id);
    let stored = file_points(&dir);
    assert!(
        stored.len() >= seen.len() && (stored.len() as u64) < total,
        "{} stored",
        stored.len()
    );
    // Everything a client was told of is on disk.
    assert_eq!(&stored[..seen.len()], &seen[..]);
    // A crash mid-write leaves a torn line; it must be cut on restart.
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(dir.join("events.jsonl"))
        .unwrap();
    f.write_all(br#"{"seq":999999,"theta_i_deg":30.0,"ph"#)
        .unwrap();
    drop(f);

    let bridge = spawn_bridge(data);
    let mut c = operator(bridge.addr).await;
    let listed = match c.ok(Command::ListScans).await {
        Reply::Scans { scans } => scans,
        r => panic!("{r:?}"),
    };
    assert_eq!(listed.len(), 1);
    assert_eq!(listed[0].scan_id, id);
    assert_eq!(listed[0].state, ScanState::Interrupted);
    assert_eq!(listed[0].done, stored.len() as u64);
    assert_eq!(c.all_points(&id).await, stored);
    let e = c.err(Command::ResumeScan { scan_id: None }).await;
    assert_eq!(
        e.code,
        ErrorCode::ScanState,
        "an interrupted scan resumes by id"
    );
    let _ = c
        .ok(Command::ResumeScan {
            scan_id: Some(id.clone()),
        })
        .await;
    let (s, events) = c.until_state(ScanState::Finished).await;
    assert_eq!(s.done, total);
    let resumed = points_of(&events);
    assert_eq!(
        resumed.first().map(|p| p.seq),
        Some(stored.len() as u64),
        "resume starts at the first missing point"
    );
    let all = file_points(&dir);
    assert_exact_seqs(&all, total);
    assert_eq!(
        &all[..stored.len()],
        &stored[..],
        "nothing stored before the crash changed"
    );
    assert_eq!(&all[stored.len()..], &resumed[..]);
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["state"], "finished");
    all
}
