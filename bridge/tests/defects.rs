//! Issue #16, item 5: the smaller defects, each as found.

mod common;

use common::*;
use futures_util::{SinkExt, StreamExt};
use specula_instrument::Fault;
use specula_protocol::*;
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

/// The status code of a raw HTTP/1.1 request with these header lines.
async fn status_of(addr: std::net::SocketAddr, path: &str, headers: &[String]) -> u16 {
    http_status(
        tokio::net::TcpStream::connect(addr).await.unwrap(),
        path,
        headers,
    )
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_host_and_origin_header_is_checked() {
    let b = start(Options::default()).await;
    let good = format!("Host: {}", b.addr);
    assert_eq!(
        status_of(b.addr, "/", std::slice::from_ref(&good)).await,
        200
    );
    for second in ["Host: evil.example", "Host: evil.example:80"] {
        let code = status_of(b.addr, "/", &[good.clone(), second.into()]).await;
        assert!(code == 403 || code == 400, "{second}: {code}");
    }
    let upgrade = |origins: &[&str]| {
        let mut h = vec![
            good.clone(),
            "Upgrade: websocket".to_string(),
            "Connection: Upgrade".into(),
            "Sec-WebSocket-Version: 13".into(),
            "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==".into(),
        ];
        h.extend(origins.iter().map(|o| format!("Origin: {o}")));
        h
    };
    let own = format!("http://{}", b.addr);
    // (Connection: close is added after Upgrade, so a good upgrade gets 101.)
    let ok = status_of(b.addr, "/ws", &upgrade(&[&own])).await;
    assert_eq!(ok, 101);
    let bad = status_of(b.addr, "/ws", &upgrade(&[&own, "http://evil.example"])).await;
    assert_eq!(bad, 403);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_authorization_scheme_is_case_insensitive() {
    let b = start(Options::default()).await;
    let host = format!("Host: {}", b.addr);
    // No such scan: 404 once the token is accepted, 401 when it is not.
    for scheme in ["Bearer", "bearer", "BEARER", "bEaReR"] {
        let auth = format!("Authorization: {scheme} {TOKEN}");
        let code = status_of(b.addr, "/scans/nope/export.csv", &[host.clone(), auth]).await;
        assert_eq!(code, 404, "{scheme}");
    }
    for wrong in [format!("Basic {TOKEN}"), format!("Bearer x{TOKEN}")] {
        let auth = format!("Authorization: {wrong}");
        let code = status_of(b.addr, "/scans/nope/export.csv", &[host.clone(), auth]).await;
        assert_eq!(code, 401, "{wrong}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_frame_over_16_mib_closes_with_1009() {
    let b = start(Options::default()).await;
    let mut c = connect(b.addr).await;
    let big = "x".repeat(17 * 1024 * 1024);
    let _ = c.ws.send(Message::text(big)).await;
    let close = tokio::time::timeout(WAIT, async {
        while let Some(m) = c.ws.next().await {
            match m {
                Ok(Message::Close(f)) => return f,
                Ok(_) => continue,
                Err(e) => panic!("no close frame: {e}"),
            }
        }
        None
    })
    .await
    .unwrap();
    let f = close.expect("a close frame with a code");
    assert_eq!(u16::from(f.code), 1009, "{f:?}");
    assert!(f.reason.contains("too big"), "{f:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stall_pauses_the_scan_as_a_timeout() {
    let b = start(Options::default()).await;
    let mut c = operator(b.addr).await;
    let _ = start_scan(&mut c, plan(45, &[1550.0])).await;
    let _ = c
        .until(|e| matches!(e, Event::Point { point, .. } if point.seq == 4))
        .await;
    // Replies 0.3 s late: past the test profile's 150 ms timeouts, so the
    // late reply arrives while a retry or the error query waits.
    b.sim.set_fault(Fault::Stall(0.3));
    let (paused, _) = c.until_state(ScanState::Paused).await;
    let reason = paused.reason.unwrap_or_default();
    assert!(reason.contains("no reply within"), "{reason}");
    assert!(!reason.contains("unexpected reply"), "{reason}");
}

#[cfg(unix)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_pauses_the_scan_cleanly_files_are_private_and_the_log_plain() {
    use std::os::unix::fs::PermissionsExt;
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("scans");
    let mut bridge = spawn_bridge_with(&data, &["--sim-fast", "20"], "info");
    let mut c = operator(bridge.addr).await;
    let id = start_scan(&mut c, plan(45, &[1550.0, 1600.0])).await;
    let _ = c
        .until(|e| matches!(e, Event::Point { point, .. } if point.seq == 3))
        .await;
    let pid = bridge.child.id().to_string();
    let st = std::process::Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap();
    assert!(st.success());
    let exit = tokio::task::spawn_blocking(move || {
        let status = bridge.child.wait().unwrap();
        (status, bridge)
    });
    let (status, bridge) = tokio::time::timeout(Duration::from_secs(30), exit)
        .await
        .unwrap()
        .unwrap();
    // The log is read by a thread until the pipe closes.
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    while bridge.log_lines("shutting down").is_empty() && std::time::Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let log = bridge.log.lock().unwrap().join("\n");
    assert!(status.success(), "{status:?}\n{log}");
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join(&id).join("run.json")).unwrap())
            .unwrap();
    assert_eq!(run["state"], "paused", "{run}");
    assert_eq!(run["reason"], "bridge stopped", "{run}");
    assert!(!log.contains("device fault"), "{log}");
    // A log that is not a terminal has no colour codes.
    assert!(log.contains("scan started"), "{log}");
    assert!(!log.contains('\u{1b}'), "ANSI escapes in the log:\n{log}");
    // Private by default: the data directory 0700, scan directories 0700,
    // files 0600.
    let mode = |p: &std::path::Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode(&data), 0o700);
    assert_eq!(mode(&data.join(&id)), 0o700);
    for f in ["run.json", "events.jsonl"] {
        assert_eq!(mode(&data.join(&id).join(f)), 0o600, "{f}");
    }
    // --group-readable: the lab's group may read.
    let shared = tmp.path().join("shared");
    let mut bridge = spawn_bridge_with(&shared, &["--sim-fast", "20", "--group-readable"], "warn");
    let mut c = operator(bridge.addr).await;
    let id = start_scan(&mut c, plan(3, &[1550.0])).await;
    let _ = c.until_state(ScanState::Finished).await;
    bridge.kill_9();
    assert_eq!(mode(&shared), 0o750);
    assert_eq!(mode(&shared.join(&id).join("events.jsonl")), 0o640);
}
