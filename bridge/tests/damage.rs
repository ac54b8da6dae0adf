//! Damaged scan files, found by a restarted `specula-bridge` binary: a line
//! of `events.jsonl` that does not parse is quarantined (never deleted),
//! every later point is kept, the scan lists its missing points and a resume
//! measures exactly those again; a damaged `run.json` is rebuilt, and the
//! scan stays listed with its counts.

mod common;

use common::*;
use specula_protocol::*;
use std::path::Path;

/// `events.jsonl` as lines, each with its newline.
fn lines(dir: &Path) -> Vec<Vec<u8>> {
    let bytes = std::fs::read(dir.join("events.jsonl")).unwrap();
    bytes
        .split_inclusive(|b| *b == b'\n')
        .map(<[u8]>::to_vec)
        .collect()
}

/// Replaces byte `at` (from 0) of line `line` (from 1) of `events.jsonl`;
/// returns that line's byte offset in the file and its new bytes (without
/// the newline).
fn corrupt(dir: &Path, line: usize, at: usize, with: u8) -> (u64, Vec<u8>) {
    let mut all = lines(dir);
    let offset: usize = all[..line - 1].iter().map(Vec::len).sum();
    all[line - 1][at] = with;
    std::fs::write(dir.join("events.jsonl"), all.concat()).unwrap();
    let l = &all[line - 1];
    (offset as u64, l[..l.len() - 1].to_vec())
}

async fn scans(c: &mut Client) -> Vec<ScanSummary> {
    match c.ok(Command::ListScans).await {
        Reply::Scans { scans } => scans,
        r => panic!("{r:?}"),
    }
}

/// The quarantine file's records, as JSON values.
fn quarantine(dir: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("events.quarantine.jsonl")).unwrap();
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn seqs(points: &[ScanPoint]) -> Vec<u64> {
    points.iter().map(|p| p.seq).collect()
}

/// A finished 110-point scan on disk (the bridge killed afterwards).
async fn finished_scan(data: &Path) -> (String, Vec<ScanPoint>) {
    let mut bridge = spawn_bridge(data);
    let mut c = operator(bridge.addr).await;
    // 11 θr × 5 λ × 2 analyzers.
    let plan = plan(11, &[1300.0, 1400.0, 1500.0, 1550.0, 1600.0]);
    assert_eq!(plan.count(), 110);
    let id = start_scan(&mut c, plan).await;
    let (s, _) = c.until_state(ScanState::Finished).await;
    assert_eq!(s.done, 110);
    drop(c);
    bridge.kill_9();
    let points = file_points(&data.join(&id));
    assert_exact_seqs(&points, 110);
    (id, points)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_corrupt_byte_in_a_finished_scan_loses_one_point_and_resume_measures_it_again() {
    let data = tempfile::tempdir().unwrap();
    let (id, original) = finished_scan(data.path()).await;
    let dir = data.path().join(&id);
    let before = lines(&dir);
    // The reproduction: byte 10 of line 5 (point 4) becomes '#'.
    let (offset, bad) = corrupt(&dir, 5, 9, b'#');

    let bridge = spawn_bridge(data.path());
    let mut c = operator(bridge.addr).await;
    let listed = scans(&mut c).await;
    assert_eq!(listed.len(), 1);
    let s = &listed[0];
    assert_eq!(
        (s.scan_id.as_str(), s.done, s.total),
        (id.as_str(), 109, 110)
    );
    assert_eq!(s.state, ScanState::Interrupted, "resumable: {s:?}");
    assert_eq!(s.missing_seqs, vec![4]);
    let note = s.damage.as_deref().expect("a damage note");
    assert!(
        note.contains("line 5") && note.contains("Point 4 is missing"),
        "{note}"
    );

    // On disk: every other line kept byte for byte, the bad one set aside.
    let mut expected = before.clone();
    expected.remove(4);
    assert_eq!(lines(&dir), expected);
    let q = quarantine(&dir);
    assert_eq!(q.len(), 1, "{q:?}");
    assert_eq!(q[0]["file"], "events.jsonl");
    assert_eq!(q[0]["line"], 5);
    assert_eq!(q[0]["byte_offset"], offset);
    assert_eq!(q[0]["text"].as_str().unwrap().as_bytes(), &bad[..]);
    // The log says what was found where, and what was done.
    let logged = bridge.log_lines(&format!("byte {offset}"));
    assert!(
        logged
            .iter()
            .any(|l| l.contains(&id) && l.contains("line 5") && l.contains("quarantine")),
        "{logged:?}"
    );
    let mut kept = original.clone();
    kept.remove(4);
    assert_eq!(c.all_points(&id).await, kept);

    // Resume measures point 4, and only it.
    let _ = c
        .ok(Command::ResumeScan {
            scan_id: Some(id.clone()),
        })
        .await;
    let (s, events) = c.until_state(ScanState::Finished).await;
    assert_eq!((s.done, s.total), (110, 110));
    assert!(s.missing_seqs.is_empty(), "{s:?}");
    let again = points_of(&events);
    assert_eq!(seqs(&again), vec![4]);
    let p = &again[0];
    let o = &original[4];
    assert_eq!(
        (p.theta_i_deg, p.theta_r_deg, p.lambda_nm, p.polarization),
        (o.theta_i_deg, o.theta_r_deg, o.lambda_nm, o.polarization)
    );
    let mut all = file_points(&dir);
    assert_eq!(all.len(), 110);
    all.sort_by_key(|p| p.seq);
    assert_exact_seqs(&all, 110);
    assert_eq!(c.all_points(&id).await, all);
    drop(c);
    drop(bridge);

    // Another restart: nothing found twice, the history still told.
    let bridge = spawn_bridge(data.path());
    let mut c = operator(bridge.addr).await;
    let s = scans(&mut c).await.remove(0);
    assert_eq!((s.state, s.done, s.total), (ScanState::Finished, 110, 110));
    assert!(s.damage.as_deref().unwrap().contains("line 5"), "{s:?}");
    assert_eq!(quarantine(&dir).len(), 1);
    assert_eq!(file_points(&dir).len(), 110);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_corrupt_line_in_the_middle_of_an_unfinished_scan_is_measured_again_on_resume() {
    let data = tempfile::tempdir().unwrap();
    let (id, total, _) = kill_9_at_point(data.path(), 30).await;
    let dir = data.path().join(&id);
    let stored = file_points(&dir);
    let n = stored.len() as u64;
    assert!(n > 30 && n < total, "{n} stored");
    // Line 10 (point 9) loses its closing brace: valid JSON no more.
    let l10 = lines(&dir)[9].len();
    let (offset, _) = corrupt(&dir, 10, l10 - 2, b' ');

    let bridge = spawn_bridge(data.path());
    let mut c = operator(bridge.addr).await;
    let s = scans(&mut c).await.remove(0);
    assert_eq!(
        (s.state, s.done, s.total),
        (ScanState::Interrupted, n - 1, total)
    );
    assert_eq!(s.missing_seqs, vec![9]);
    let q = quarantine(&dir);
    assert_eq!(
        (q.len(), &q[0]["line"], &q[0]["byte_offset"]),
        (1, &10.into(), &offset.into())
    );
    assert_eq!(file_points(&dir).len() as u64, n - 1);

    let _ = c
        .ok(Command::ResumeScan {
            scan_id: Some(id.clone()),
        })
        .await;
    let (s, events) = c.until_state(ScanState::Finished).await;
    assert_eq!((s.done, s.total), (total, total));
    let again = seqs(&points_of(&events));
    assert_eq!(again[0], 9, "the missing point first");
    assert_eq!(again[1..], (n..total).collect::<Vec<_>>()[..]);
    let mut all = file_points(&dir);
    all.sort_by_key(|p| p.seq);
    assert_exact_seqs(&all, total);
    assert_eq!(
        &all[10..n as usize],
        &stored[10..],
        "later points unchanged"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_truncated_run_json_is_rebuilt_and_the_scan_stays_listed() {
    let data = tempfile::tempdir().unwrap();
    let (id, original) = finished_scan(data.path()).await;
    let dir = data.path().join(&id);
    let run = std::fs::read(dir.join("run.json")).unwrap();
    std::fs::write(dir.join("run.json"), &run[..run.len() / 2]).unwrap();

    let bridge = spawn_bridge(data.path());
    let mut c = operator(bridge.addr).await;
    let listed = scans(&mut c).await;
    assert_eq!(listed.len(), 1, "the scan is still listed");
    let s = &listed[0];
    assert_eq!(
        (s.scan_id.as_str(), s.name.as_str(), s.sample.as_str()),
        (id.as_str(), "test", "4#")
    );
    assert_eq!((s.state, s.done, s.total), (ScanState::Finished, 110, 110));
    assert!(s.missing_seqs.is_empty());
    assert!(s.damage.as_deref().unwrap().contains("run.json"), "{s:?}");
    assert_eq!(c.all_points(&id).await, original);
    // The damaged file is kept aside, byte for byte; the new one parses.
    let aside: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.starts_with("run.json.damaged"))
        .collect();
    assert_eq!(aside.len(), 1, "{aside:?}");
    assert_eq!(
        std::fs::read(dir.join(&aside[0])).unwrap(),
        &run[..run.len() / 2]
    );
    let rebuilt: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("run.json")).unwrap()).unwrap();
    assert_eq!(rebuilt["state"], "finished");
    assert_eq!(rebuilt["done"], 110);
    assert!(!bridge.log_lines("run.json").is_empty());
}

/// Issue #16: after a resume that measures lost points out of order, each
/// progress event's `done` is the number of points stored, not one past
/// the seq just measured.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn progress_after_a_damaged_resume_counts_the_points_stored() {
    let data = tempfile::tempdir().unwrap();
    let (id, total, _) = kill_9_at_point(data.path(), 30).await;
    let dir = data.path().join(&id);
    // Points 9 and 19 lose their closing brace.
    for line in [10, 20] {
        let len = lines(&dir)[line - 1].len();
        let _ = corrupt(&dir, line, len - 2, b' ');
    }

    let bridge = spawn_bridge(data.path());
    let mut c = operator(bridge.addr).await;
    let s = scans(&mut c).await.remove(0);
    assert_eq!(s.missing_seqs, vec![9, 19]);
    let _ = c
        .ok(Command::ResumeScan {
            scan_id: Some(id.clone()),
        })
        .await;
    let (f, events) = c.until_state(ScanState::Finished).await;
    assert_eq!(f.done, total);
    // Walk the events in order: each point adds one to what is stored.
    let mut stored = s.done;
    let mut progress = Vec::new();
    for e in &events {
        match e {
            Event::Point { .. } => stored += 1,
            Event::Progress { done, total: t, .. } => {
                assert_eq!(*t, total);
                progress.push((*done, stored));
            }
            _ => {}
        }
    }
    assert!(progress.len() >= 2, "{progress:?}");
    let wrong: Vec<_> = progress.iter().filter(|(d, s)| d != s).collect();
    assert!(wrong.is_empty(), "progress done ≠ stored count: {wrong:?}");
    assert_eq!(progress.last(), Some(&(total, total)));
    assert_eq!(file_points(&dir).len() as u64, total);
}
