//! kill -9 of the real `specula-bridge` binary mid-scan: a restarted bridge
//! on the same data directory lists the scan as interrupted, cuts a torn last
//! line, and resume completes it with points 0..N−1 exactly once.

mod common;

use common::*;
use specula_protocol::*;
use std::io::Write;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_mid_scan_then_restart_and_resume_loses_and_duplicates_nothing() {
    let data = tempfile::tempdir().unwrap();
    let (id, total, before) = kill_9_at_point(data.path(), 20).await;
    let seen = points_of(&before);

    let dir = data.path().join(&id);
    let stored = file_points(&dir);
    assert!(
        stored.len() as u64 >= 21 && (stored.len() as u64) < total,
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

    let bridge = spawn_bridge(data.path());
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
}
