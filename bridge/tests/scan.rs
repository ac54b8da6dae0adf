//! Scans end to end: bridge + simulator over a pty + a WebSocket client.

mod common;

use common::*;
use specula_instrument::{Sample, sim::sample_model};
use specula_protocol::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_small_scan_lands_on_disk_exactly_as_clients_received_it() {
    let b = start(Options::default()).await;
    let mut c = operator(b.addr).await;
    let plan = plan(6, &[1300.0, 1550.0]);
    let total = plan.count();
    assert_eq!(total, 24);
    match c.ok(Command::EstimateScan { plan: plan.clone() }).await {
        Reply::Estimate {
            points,
            duration_s,
            calibration,
        } => {
            assert_eq!(points, 24);
            assert!(duration_s > 0.0);
            assert_eq!(calibration, None, "no run yet: the profile's timing alone");
        }
        r => panic!("{r:?}"),
    }
    let started = std::time::Instant::now();
    let id = start_scan(&mut c, plan.clone()).await;
    let (summary, events) = c.until_state(ScanState::Finished).await;
    let took = started.elapsed().as_secs_f64();
    // The next estimate is calibrated on this run: its 23 points after the
    // first, measured in no more time than the whole run took.
    match c.ok(Command::EstimateScan { plan: plan.clone() }).await {
        Reply::Estimate {
            calibration: Some(k),
            ..
        } => {
            assert_eq!((k.scan_id.as_str(), k.points), (id.as_str(), 23));
            assert!(
                k.s_per_point > 0.0 && k.s_per_point * 23.0 <= took,
                "{k:?}, run {took} s"
            );
        }
        r => panic!("{r:?}"),
    }
    assert_eq!((summary.done, summary.total), (total, total));
    let received = points_of(&events);
    assert_exact_seqs(&received, total);
    let dir = b.data.path().join("scans").join(&id);
    assert_eq!(
        file_points(&dir),
        received,
        "events.jsonl equals what the client received"
    );
    assert_eq!(
        c.all_points(&id).await,
        received,
        "get_points equals it too"
    );
    assert!(events.iter().any(
        |e| matches!(e, Event::Progress { done, total: t, .. } if *done == total && *t == total)
    ));

    // Eq. (1) with the references recovers the simulated sample's model BRDF
    // (exact simulator: no noise, no drift), an independent reference.
    let model = sample_model(Sample::S4);
    for p in &received {
        let want = model
            .eval_in_plane(p.theta_i_deg, p.theta_r_deg, p.lambda_nm, p.polarization)
            .unwrap();
        let tol = 1e-3 * want.abs() + 1e-5;
        assert!(
            (p.brdf - want).abs() <= tol,
            "seq {}: brdf {} vs model {want}",
            p.seq,
            p.brdf
        );
        assert!(p.reference > p.dark);
    }
    // The plan order: λ outermost, then polarization, then θr.
    assert_eq!(
        (received[0].lambda_nm, received[0].polarization),
        (1300.0, Polarization::S)
    );
    assert_eq!(received[6].polarization, Polarization::P);
    assert_eq!(received[12].lambda_nm, 1550.0);

    // run.json: plan, instrument, constants, references per (λ, analyzer), state.
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["state"], "finished");
    assert_eq!(run["done"], 24);
    assert_eq!(run["references"].as_array().unwrap().len(), 4);
    assert_eq!(run["omega_r_sr"], 2.0e-3);
    assert_eq!(
        serde_json::from_value::<ScanPlan>(run["plan"].clone()).unwrap(),
        plan
    );
    match c
        .ok(Command::GetScan {
            scan_id: id.clone(),
        })
        .await
    {
        Reply::Scan {
            scan, references, ..
        } => {
            assert_eq!(scan.state, ScanState::Finished);
            assert_eq!(references.len(), 4);
        }
        r => panic!("{r:?}"),
    }

    // The export, read back with the project's own CSV reader.
    let url = format!("http://{}/scans/{id}/export.csv?token={TOKEN}", b.addr);
    let (status, body) = http_get(&url, &b.addr.to_string()).await;
    assert_eq!(status, 200);
    let report = specula_data::csvfmt::read_csv(
        body.as_bytes(),
        "export.csv",
        &specula_data::ReadOptions::default(),
    )
    .unwrap();
    let ds = report.dataset;
    assert_eq!(ds.len(), 24);
    let header = body.lines().find(|l| !l.starts_with('#')).unwrap();
    assert_eq!(
        header,
        "sample,theta_i_deg,phi_i_deg,theta_r_deg,phi_r_deg,lambda_nm,polarization,brdf_sr,sigma_sr"
    );
    for (r, p) in received.iter().enumerate() {
        assert_eq!(ds.theta_r_deg()[r], p.theta_r_deg);
        assert!((ds.brdf()[r] - p.brdf).abs() <= 1e-12 * p.brdf.abs().max(1.0));
    }
    let (status, body) = http_get(
        &format!("http://{}/scans/{id}/export.json?token={TOKEN}", b.addr),
        &b.addr.to_string(),
    )
    .await;
    assert_eq!(status, 200);
    assert!(body.contains("\"points\""), "{body}");
    let (status, _) = http_get(
        &format!("http://{}/scans/{id}/export.csv", b.addr),
        &b.addr.to_string(),
    )
    .await;
    assert_eq!(status, 401, "export needs the token");
    let (status, _) = http_get(
        &format!("http://{}/scans/nope/export.csv?token={TOKEN}", b.addr),
        &b.addr.to_string(),
    )
    .await;
    assert_eq!(status, 404);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pause_then_resume_completes_with_every_point_once() {
    let b = start(Options::default()).await;
    let mut c = operator(b.addr).await;
    let plan = plan(40, &[1550.0]);
    let total = plan.count();
    let id = start_scan(&mut c, plan).await;
    let (third, mut before) = c
        .until(|e| matches!(e, Event::Point { point, .. } if point.seq == 3))
        .await;
    before.push(third);
    assert!(matches!(c.ok(Command::PauseScan).await, Reply::Done));
    let (paused, events) = c.until_state(ScanState::Paused).await;
    assert!(
        paused
            .reason
            .as_deref()
            .unwrap()
            .contains("paused by client"),
        "{paused:?}"
    );
    assert!(
        paused.stopped_by_client.is_some(),
        "a person paused it: {paused:?}"
    );
    assert!(paused.done >= 4 && paused.done < total, "{paused:?}");
    // Manual commands while a scan runs are refused; while paused they work.
    assert!(!b.state.engine.is_running());
    let _ = c.ok(Command::ReadDetector).await;
    let e = c.err(Command::PauseScan).await;
    assert_eq!(e.code, ErrorCode::ScanState);
    let e = c
        .err(Command::StartScan {
            plan: common::plan(2, &[1550.0]),
        })
        .await;
    assert_eq!(e.code, ErrorCode::ScanState, "one open scan at a time");
    match c.ok(Command::ResumeScan { scan_id: None }).await {
        Reply::ScanStarted { scan_id } => assert_eq!(scan_id, id),
        r => panic!("{r:?}"),
    }
    let e = c
        .err(Command::Move {
            axis: Axis::ThetaR,
            deg: 10.0,
        })
        .await;
    // (Either refused as running, or — if the scan already finished — fine.)
    assert!(
        e.code == ErrorCode::ScanState || b.state.engine.active().is_none(),
        "{e}"
    );
    let (done, after) = c.until_state(ScanState::Finished).await;
    assert_eq!(done.done, total);
    assert_eq!(done.stopped_by_client, None, "{done:?}");
    // Events carry every point once, in order, across the pause.
    let mut received = points_of(&before);
    received.extend(points_of(&events));
    received.extend(points_of(&after));
    assert_exact_seqs(&received, total);
    let file = file_points(&b.data.path().join("scans").join(&id));
    assert_exact_seqs(&file, total);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn abort_stops_the_scan_and_keeps_what_was_measured() {
    let b = start(Options::default()).await;
    let mut c = operator(b.addr).await;
    let plan = plan(45, &[1550.0]);
    let total = plan.count();
    let id = start_scan(&mut c, plan).await;
    let _ = c
        .until(|e| matches!(e, Event::Point { point, .. } if point.seq == 2))
        .await;
    let _ = c.ok(Command::AbortScan).await;
    let (aborted, _) = c.until_state(ScanState::Aborted).await;
    assert!(
        aborted
            .reason
            .as_deref()
            .unwrap()
            .contains("aborted by client")
    );
    assert!(aborted.stopped_by_client.is_some(), "{aborted:?}");
    assert!(aborted.done < total);
    let file = file_points(&b.data.path().join("scans").join(&id));
    assert_exact_seqs(&file, aborted.done);
    // (An aborted scan with points left resumes by id since issue #16:
    // tests/resume.rs.)
    // A paused scan aborts at once.
    let id2 = start_scan(&mut c, common::plan(45, &[1550.0])).await;
    let _ = c
        .until(|e| matches!(e, Event::Point { point, .. } if point.seq == 1))
        .await;
    let _ = c.ok(Command::PauseScan).await;
    let _ = c.until_state(ScanState::Paused).await;
    let _ = c.ok(Command::AbortScan).await;
    let (s, _) = c.until_state(ScanState::Aborted).await;
    assert_eq!(s.scan_id, id2);
    match c.ok(Command::ListScans).await {
        Reply::Scans { scans } => {
            assert_eq!(scans.len(), 2);
            assert!(scans.iter().all(|s| s.state == ScanState::Aborted));
        }
        r => panic!("{r:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn closing_every_client_does_not_stop_the_scan() {
    let b = start(Options::default()).await;
    let mut c = operator(b.addr).await;
    let plan = plan(30, &[1550.0]);
    let total = plan.count();
    let id = start_scan(&mut c, plan).await;
    let _ = c.until(|e| matches!(e, Event::Point { .. })).await;
    drop(c);
    let mut c2 = connect(b.addr).await;
    c2.hello(Some(TOKEN)).await;
    let finished = loop {
        match c2.ok(Command::ListScans).await {
            Reply::Scans { scans } if scans[0].state == ScanState::Finished => {
                break scans[0].clone();
            }
            Reply::Scans { .. } => tokio::time::sleep(std::time::Duration::from_millis(20)).await,
            r => panic!("{r:?}"),
        }
    };
    assert_eq!(
        (finished.scan_id.as_str(), finished.done),
        (id.as_str(), total)
    );
    assert_exact_seqs(&file_points(&b.data.path().join("scans").join(&id)), total);
}

/// A plain HTTP/1.1 GET with an explicit Host.
pub async fn http_get(url: &str, host: &str) -> (u16, String) {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let rest = url.strip_prefix("http://").unwrap();
    let (addr, path) = rest.split_at(rest.find('/').unwrap());
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    s.write_all(
        format!("GET {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n").as_bytes(),
    )
    .await
    .unwrap();
    let mut buf = Vec::new();
    s.read_to_end(&mut buf).await.unwrap();
    let text = String::from_utf8_lossy(&buf).into_owned();
    let status: u16 = text.split_whitespace().nth(1).unwrap().parse().unwrap();
    let body = text
        .split_once("\r\n\r\n")
        .map(|x| x.1.to_string())
        .unwrap_or_default();
    (status, dechunk(&text, body))
}

fn dechunk(head: &str, body: String) -> String {
    if !head
        .to_ascii_lowercase()
        .contains("transfer-encoding: chunked")
    {
        return body;
    }
    let mut out = String::new();
    let mut rest = body.as_str();
    while let Some((size, tail)) = rest.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
        if n == 0 {
            break;
        }
        out.push_str(&tail[..n]);
        rest = &tail[n + 2..];
    }
    out
}
