//! Issue #16: which scans `resume_scan{scan_id}` continues. An aborted or
//! failed scan with points still to measure resumes and measures exactly
//! those; a finished, complete scan does not (a clear `scan_state` error).

mod common;

use common::*;
use specula_protocol::*;

fn seqs(points: &[ScanPoint]) -> Vec<u64> {
    points.iter().map(|p| p.seq).collect()
}

async fn resume(c: &mut Client, id: &str) -> Outcome {
    c.request(Command::ResumeScan {
        scan_id: Some(id.into()),
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_aborted_scan_resumes_by_id_and_measures_the_remaining_points() {
    let b = start(Options::default()).await;
    let mut c = operator(b.addr).await;
    let plan = plan(45, &[1550.0]);
    let total = plan.count();
    let id = start_scan(&mut c, plan).await;
    let _ = c
        .until(|e| matches!(e, Event::Point { point, .. } if point.seq == 10))
        .await;
    let _ = c.ok(Command::AbortScan).await;
    let (s, _) = c.until_state(ScanState::Aborted).await;
    let stored = s.done;
    assert!(stored > 10 && stored < total, "{s:?}");

    match resume(&mut c, &id).await {
        Outcome::Ok(Reply::ScanStarted { scan_id }) => assert_eq!(scan_id, id),
        other => panic!("an aborted scan with points left resumes: {other:?}"),
    }
    let (s, events) = c.until_state(ScanState::Finished).await;
    assert_eq!(
        (s.done, s.total, s.reason, s.stopped_by_client),
        (total, total, None, None)
    );
    assert_eq!(
        seqs(&points_of(&events)),
        (stored..total).collect::<Vec<_>>()
    );
    let dir = b.data.path().join("scans").join(&id);
    assert_exact_seqs(&file_points(&dir), total);

    // Finished and complete: nothing to resume, and the error says so.
    match resume(&mut c, &id).await {
        Outcome::Error(e) => {
            assert_eq!(e.code, ErrorCode::ScanState);
            assert!(
                e.message.contains("finished")
                    && e.message.contains(&format!("all {total} points"))
                    && e.message.contains("nothing to resume"),
                "{e}"
            );
        }
        other => panic!("a complete scan does not resume: {other:?}"),
    }
    assert_eq!(
        file_points(&dir).len() as u64,
        total,
        "nothing measured twice"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_aborted_paused_scan_resumes_too() {
    let b = start(Options::default()).await;
    let mut c = operator(b.addr).await;
    let plan = plan(20, &[1550.0]);
    let total = plan.count();
    let id = start_scan(&mut c, plan).await;
    let _ = c
        .until(|e| matches!(e, Event::Point { point, .. } if point.seq == 3))
        .await;
    let _ = c.ok(Command::PauseScan).await;
    let (s, _) = c.until_state(ScanState::Paused).await;
    let _ = c.ok(Command::AbortScan).await;
    let (a, _) = c.until_state(ScanState::Aborted).await;
    assert_eq!(a.done, s.done);
    assert!(matches!(resume(&mut c, &id).await, Outcome::Ok(_)));
    let (f, events) = c.until_state(ScanState::Finished).await;
    assert_eq!(f.done, total);
    assert_eq!(
        seqs(&points_of(&events)),
        (s.done..total).collect::<Vec<_>>()
    );
}

/// A scan that failed in an earlier bridge process, with a damaged line:
/// the restarted bridge resumes it by id, measuring the lost point first and
/// then the points never measured.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_scan_with_missing_points_resumes_by_id() {
    let data = tempfile::tempdir().unwrap();
    let (id, total, _) = kill_9_at_point(data.path(), 30).await;
    let dir = data.path().join(&id);
    // As the bridge records a failure (state, reason), on the scan as killed.
    let run_path = dir.join("run.json");
    let mut run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&run_path).unwrap()).unwrap();
    run["state"] = "failed".into();
    run["reason"] = "unusable reference at 1550 nm, analyzer s: L_o = 0, L_dark = 0".into();
    std::fs::write(&run_path, serde_json::to_vec_pretty(&run).unwrap()).unwrap();
    // Point 7's line damaged as well: a missing seq below the last stored.
    let text = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
    let mut lines: Vec<String> = text.split_inclusive('\n').map(str::to_string).collect();
    lines[7] = lines[7].replacen("\"seq\":7,", "\"seq\":7,#", 1);
    std::fs::write(dir.join("events.jsonl"), lines.concat()).unwrap();

    let bridge = spawn_bridge(data.path());
    let mut c = operator(bridge.addr).await;
    let s = match c.ok(Command::ListScans).await {
        Reply::Scans { mut scans } => scans.remove(0),
        r => panic!("{r:?}"),
    };
    assert_eq!(s.state, ScanState::Failed, "{s:?}");
    assert!(s.missing_seqs.contains(&7), "{s:?}");
    let stored = s.done;
    let next = stored + s.missing_seqs.len() as u64;
    assert!(next < total);

    match resume(&mut c, &id).await {
        Outcome::Ok(Reply::ScanStarted { .. }) => {}
        other => panic!("a failed scan with points missing resumes: {other:?}"),
    }
    let (f, events) = c.until_state(ScanState::Finished).await;
    assert_eq!((f.done, f.total), (total, total));
    assert!(f.missing_seqs.is_empty());
    let mut want = s.missing_seqs.clone();
    want.extend(next..total);
    assert_eq!(
        seqs(&points_of(&events)),
        want,
        "the missing first, then the rest"
    );
    let mut all = file_points(&dir);
    all.sort_by_key(|p| p.seq);
    assert_exact_seqs(&all, total);
}
