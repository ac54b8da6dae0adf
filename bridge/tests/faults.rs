//! Each injected simulator fault mid-scan pauses the scan with the fault as
//! its reason; after the fault is cleared, resume (which reconnects the port)
//! completes the scan with every point exactly once.

mod common;

use common::*;
use specula_instrument::Fault;
use specula_protocol::*;

async fn fault_mid_scan(fault: Fault, expect_in_reason: &[&str]) {
    let b = start(Options::default()).await;
    let mut c = operator(b.addr).await;
    let plan = plan(45, &[1550.0]);
    let total = plan.count();
    let id = start_scan(&mut c, plan).await;
    let (p, mut events) = c
        .until(|e| matches!(e, Event::Point { point, .. } if point.seq == 4))
        .await;
    events.push(p);
    b.sim.set_fault(fault);
    let (paused, more) = c.until_state(ScanState::Paused).await;
    events.extend(more);
    let reason = paused.reason.clone().unwrap_or_default();
    assert!(reason.starts_with("device fault"), "{fault:?}: {reason}");
    assert_eq!(paused.stopped_by_client, None, "no person paused it");
    assert!(
        expect_in_reason.iter().any(|s| reason.contains(s)),
        "{fault:?}: reason {reason:?} should name the fault ({expect_in_reason:?})"
    );
    assert!(paused.done < total, "{paused:?}");
    assert_eq!(
        b.state.device.cached_status().error.as_deref(),
        Some(reason.as_str()),
        "the instrument's status carries the fault"
    );
    b.sim.clear_fault();
    // Resume reconnects; replies a stalled device still owes may make the
    // first attempt fail (a clear device error, the scan stays paused): the
    // operator tries again.
    let mut attempts = 0;
    loop {
        attempts += 1;
        match c.request(Command::ResumeScan { scan_id: None }).await {
            Outcome::Ok(Reply::ScanStarted { scan_id }) => {
                assert_eq!(scan_id, id);
                break;
            }
            Outcome::Error(e) if e.code == ErrorCode::Device && attempts < 20 => {
                assert!(e.message.contains("reconnect"), "{e}");
                assert_eq!(
                    b.state.engine.active().map(|s| s.state),
                    Some(ScanState::Paused)
                );
                tokio::time::sleep(std::time::Duration::from_millis(250)).await;
            }
            other => panic!("{other:?}"),
        }
    }
    let (finished, after) = c.until_state(ScanState::Finished).await;
    events.extend(after);
    assert_eq!(finished.done, total);
    assert!(
        events
            .iter()
            .any(|e| matches!(e, Event::Status { status } if status.error.is_none())),
        "a status without the fault once the instrument answers again"
    );
    assert_eq!(b.state.device.cached_status().error, None);
    let received = points_of(&events);
    assert_exact_seqs(&received, total);
    let file = file_points(&b.data.path().join("scans").join(&id));
    assert_eq!(
        file, received,
        "{fault:?}: disk equals what the client received"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbled_replies_pause_then_resume() {
    fault_mid_scan(Fault::Garble, &["unexpected reply"]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_device_times_out_pauses_then_resumes() {
    fault_mid_scan(Fault::Stall(1.0), &["no reply within"]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_device_error_code_pauses_then_resumes() {
    fault_mid_scan(Fault::Error(-222), &["device error -222"]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_disconnect_pauses_then_resume_reconnects() {
    fault_mid_scan(
        Fault::Disconnect {
            reconnect_after_s: None,
        },
        &["disconnected"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn resume_while_the_port_is_still_gone_fails_and_stays_paused() {
    let b = start(Options::default()).await;
    let mut c = operator(b.addr).await;
    let id = start_scan(&mut c, plan(45, &[1550.0])).await;
    let _ = c
        .until(|e| matches!(e, Event::Point { point, .. } if point.seq == 2))
        .await;
    b.sim.set_fault(Fault::Disconnect {
        reconnect_after_s: None,
    });
    let _ = c.until_state(ScanState::Paused).await;
    let e = c.err(Command::ResumeScan { scan_id: None }).await;
    assert_eq!(e.code, ErrorCode::Device, "{e}");
    assert!(e.message.contains("reconnect"), "{e}");
    assert_eq!(
        b.state.engine.active().map(|s| s.state),
        Some(ScanState::Paused)
    );
    b.sim.clear_fault();
    // The simulator comes back on a new pty and re-creates its link
    // asynchronously; resume once the port is there again.
    let deadline = tokio::time::Instant::now() + std::time::Duration::from_secs(10);
    while !std::path::Path::new(&b.sim.path()).exists() {
        assert!(
            tokio::time::Instant::now() < deadline,
            "the simulator's port did not come back"
        );
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    let mut attempts = 0;
    loop {
        attempts += 1;
        match c
            .request(Command::ResumeScan {
                scan_id: Some(id.clone()),
            })
            .await
        {
            Outcome::Ok(Reply::ScanStarted { .. }) => break,
            Outcome::Error(e) if e.code == ErrorCode::Device && attempts < 20 => {
                tokio::time::sleep(std::time::Duration::from_millis(250)).await;
            }
            other => panic!("{other:?}"),
        }
    }
    let (s, _) = c.until_state(ScanState::Finished).await;
    assert_exact_seqs(
        &file_points(&b.data.path().join("scans").join(&id)),
        s.total,
    );
}
