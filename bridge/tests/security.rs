//! The bridge's locks, against a real bridge + simulator: cross-site
//! WebSocket hijacking, DNS rebinding, the token, soft limits before the
//! port, and garbage on the wire.

mod common;

use common::*;
use specula_protocol::*;
use tokio_tungstenite::tungstenite::Message;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_foreign_origin_cannot_open_the_websocket() {
    let b = start(Options::default()).await;
    for origin in [
        "http://evil.example",
        "null",
        "http://127.0.0.1:1",
        "https://localhost",
    ] {
        let r = connect_with(b.addr, &[("origin", origin)]).await;
        assert_eq!(r.err(), Some(403), "{origin}");
    }
    let own = format!("http://{}", b.addr);
    assert!(connect_with(b.addr, &[("origin", &own)]).await.is_ok());
    let own_name = format!("http://localhost:{}", b.addr.port());
    assert!(connect_with(b.addr, &[("origin", &own_name)]).await.is_ok());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_foreign_host_is_refused_dns_rebinding() {
    let b = start(Options::default()).await;
    for host in [
        "evil.example",
        &format!("evil.example:{}", b.addr.port()),
        "127.0.0.1:1",
    ] {
        let r = connect_with(b.addr, &[("host", host)]).await;
        assert_eq!(r.err(), Some(403), "{host}");
    }
    assert!(
        connect_with(b.addr, &[("host", &format!("localhost:{}", b.addr.port()))])
            .await
            .is_ok()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn control_needs_the_token() {
    let b = start(Options::default()).await;
    let mut anon = connect(b.addr).await;
    // Nothing before hello; hello without a token is refused (no anonymous viewers).
    let e = anon
        .err(Command::Move {
            axis: Axis::ThetaR,
            deg: 10.0,
        })
        .await;
    assert_eq!(e.code, ErrorCode::Unauthorized);
    let e = anon.err(Command::ListScans).await;
    assert_eq!(e.code, ErrorCode::Unauthorized);
    let e = anon.err(Command::Hello { token: None }).await;
    assert_eq!(e.code, ErrorCode::Unauthorized);
    let e = anon
        .err(Command::Hello {
            token: Some("guess".into()),
        })
        .await;
    assert_eq!(e.code, ErrorCode::Unauthorized);
    let e = anon
        .err(Command::StartScan {
            plan: plan(3, &[1550.0]),
        })
        .await;
    assert_eq!(e.code, ErrorCode::Unauthorized);
    assert!(
        b.sim.received().iter().all(|r| !r.text.starts_with("MOVE")),
        "nothing was moved"
    );

    // With the token: operator and controller; a second operator must take over.
    let mut op1 = connect(b.addr).await;
    match op1.hello(Some(TOKEN)).await {
        Reply::Welcome {
            role,
            controller,
            client_id,
            ..
        } => {
            assert_eq!(role, Role::Operator);
            assert_eq!(controller, Some(client_id));
        }
        r => panic!("{r:?}"),
    }
    let _ = op1
        .ok(Command::Move {
            axis: Axis::ThetaR,
            deg: 10.0,
        })
        .await;
    let mut op2 = connect(b.addr).await;
    op2.hello(Some(TOKEN)).await;
    let e = op2
        .err(Command::Move {
            axis: Axis::ThetaR,
            deg: 12.0,
        })
        .await;
    assert_eq!(e.code, ErrorCode::NotController);
    let _ = op2.ok(Command::TakeControl).await;
    let _ = op2
        .ok(Command::Move {
            axis: Axis::ThetaR,
            deg: 12.0,
        })
        .await;
    let e = op1
        .err(Command::Move {
            axis: Axis::ThetaR,
            deg: 14.0,
        })
        .await;
    assert_eq!(e.code, ErrorCode::NotController);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn anonymous_viewers_only_view_and_only_with_the_flag() {
    let b = start(Options {
        anonymous_viewers: true,
        ..Options::default()
    })
    .await;
    let mut v = connect(b.addr).await;
    match v.hello(None).await {
        Reply::Welcome { role, .. } => assert_eq!(role, Role::Viewer),
        r => panic!("{r:?}"),
    }
    assert!(matches!(
        v.ok(Command::ListScans).await,
        Reply::Scans { .. }
    ));
    assert!(matches!(
        v.ok(Command::GetStatus).await,
        Reply::Status { .. }
    ));
    for cmd in [
        Command::TakeControl,
        Command::Move {
            axis: Axis::ThetaR,
            deg: 10.0,
        },
        Command::ReadDetector,
        Command::StartScan {
            plan: plan(3, &[1550.0]),
        },
    ] {
        assert_eq!(v.err(cmd).await.code, ErrorCode::Unauthorized);
    }
    // A viewer sees the scan an operator runs.
    let mut op = operator(b.addr).await;
    let id = start_scan(&mut op, plan(4, &[1550.0])).await;
    let (s, events) = v.until_state(ScanState::Finished).await;
    assert_eq!(s.scan_id, id);
    assert_exact_seqs(&points_of(&events), 8);
    // Exports are open to viewers too with the flag.
    let status = reqwest_status(b.addr, &format!("/scans/{id}/export.csv")).await;
    assert_eq!(status, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_viewer_token_views_and_never_controls() {
    let b = start(Options::default()).await;
    let mut op = operator(b.addr).await;
    // The operator learns the read-only token (for the page's viewer link).
    let viewer_token = match op.hello(Some(TOKEN)).await {
        Reply::Welcome {
            viewer_token: Some(t),
            ..
        } => t,
        r => panic!("{r:?}"),
    };
    assert_ne!(viewer_token, TOKEN);
    assert!(viewer_token.len() >= 32, "{viewer_token}");
    let mut v = connect(b.addr).await;
    match v.hello(Some(&viewer_token)).await {
        Reply::Welcome {
            role, controller, ..
        } => {
            assert_eq!(role, Role::Viewer);
            assert_ne!(controller, None, "the operator still controls");
        }
        r => panic!("{r:?}"),
    }
    assert!(matches!(
        v.ok(Command::ListScans).await,
        Reply::Scans { .. }
    ));
    for cmd in [
        Command::TakeControl,
        Command::Move {
            axis: Axis::ThetaR,
            deg: 10.0,
        },
        Command::StartScan {
            plan: plan(3, &[1550.0]),
        },
    ] {
        let e = v.err(cmd).await;
        assert_eq!(e.code, ErrorCode::Unauthorized, "{e}");
        assert!(e.message.contains("read-only viewer"), "{e}");
    }
    // It reads the exports.
    let id = start_scan(&mut op, plan(3, &[1550.0])).await;
    op.until_state(ScanState::Finished).await;
    let export = format!("/scans/{id}/export.csv");
    assert_eq!(reqwest_status(b.addr, &export).await, 401);
    assert_eq!(
        reqwest_status(b.addr, &format!("{export}?token={viewer_token}")).await,
        200
    );
    // A made-up token is refused.
    let mut x = connect(b.addr).await;
    assert!(matches!(
        x.request(Command::Hello {
            token: Some("not-the-viewer-token-0000".into())
        })
        .await,
        Outcome::Error(e) if e.code == ErrorCode::Unauthorized
    ));
}

async fn reqwest_status(addr: std::net::SocketAddr, path: &str) -> u16 {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    s.write_all(
        format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").as_bytes(),
    )
    .await
    .unwrap();
    let mut buf = Vec::new();
    s.read_to_end(&mut buf).await.unwrap();
    String::from_utf8_lossy(&buf)
        .split_whitespace()
        .nth(1)
        .unwrap()
        .parse()
        .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_out_of_limit_move_is_refused_and_never_written_to_the_port() {
    let b = start(Options::default()).await;
    let mut c = operator(b.addr).await;
    b.sim.clear_received();
    for (axis, deg) in [
        (Axis::ThetaR, 95.0),
        (Axis::ThetaI, -90.5),
        (Axis::PhiR, 361.0),
        (Axis::PhiI, -0.001),
    ] {
        let e = c.err(Command::Move { axis, deg }).await;
        assert_eq!(e.code, ErrorCode::Limit, "{axis} {deg}: {e}");
        assert!(e.message.contains(axis.name()), "{e}");
    }
    // NaN cannot travel as JSON; a raw frame with an absurd number neither.
    let (_, out) = c
        .reply_raw(Message::text(
            r#"{"v":1,"id":99,"cmd":"move","axis":"theta_r","deg":1e999}"#,
        ))
        .await;
    assert!(matches!(out, Outcome::Error(_)), "{out:?}");
    let log = b.sim.received();
    assert!(
        log.iter().all(|r| !r.text.contains("MOVE")),
        "no move reached the port: {log:?}"
    );
    // A plan outside the limits is refused before it starts.
    let mut p = plan(3, &[1550.0]);
    p.theta_r.min_deg = -90.0;
    p.theta_r.max_deg = 90.0;
    let e = c
        .err(Command::StartScan {
            plan: ScanPlan {
                phi_i_deg: Steps::List(vec![-10.0]),
                phi_r: None,
                ..p
            },
        })
        .await;
    assert_eq!(e.code, ErrorCode::Limit, "{e}");
    // Within limits it is written.
    let _ = c
        .ok(Command::Move {
            axis: Axis::ThetaR,
            deg: 45.0,
        })
        .await;
    assert!(
        b.sim
            .received()
            .iter()
            .any(|r| r.text.starts_with("MOVE:THETAR 45")),
        "{:?}",
        b.sim.received()
    );
    match c.ok(Command::GetStatus).await {
        Reply::Status { status } => assert!((status.theta_r_deg - 45.0).abs() < 0.01, "{status:?}"),
        r => panic!("{r:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_frames_get_error_replies_and_the_connection_stays_usable() {
    let b = start(Options::default()).await;
    // With the token in the upgrade request: frames up to 1 MiB are read.
    let mut c = connect_authed(b.addr).await;
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut frames: Vec<Message> = vec![
        Message::text(""),
        Message::text("{"),
        Message::text("null"),
        Message::text("[1,2,3]"),
        Message::text(r#"{"v":1}"#),
        Message::text(r#"{"v":1,"id":-1,"cmd":"get_status"}"#),
        Message::text(r#"{"v":1,"id":5,"cmd":"start_scan","plan":{"sample":"x"}}"#),
        Message::text(r#"{"v":2,"id":6,"cmd":"get_status"}"#),
        Message::text(
            r#"{"v":1,"id":7,"cmd":"get_points","scan_id":"../../etc","from_seq":18446744073709551615}"#,
        ),
        Message::text("\u{0}\u{ffff}"),
        Message::binary(vec![0xff, 0xfe, 0x00, 0x80]),
        Message::text(" ".repeat(MAX_MESSAGE_BYTES + 10)),
        Message::text(format!(
            "{{\"v\":1,\"id\":8,\"cmd\":\"hello\",\"token\":\"{}\"}}",
            "x".repeat(100_000)
        )),
        Message::text("[".repeat(10_000)),
    ];
    for _ in 0..200 {
        let n = (next() % 300) as usize;
        let bytes: Vec<u8> = (0..n).map(|_| next() as u8).collect();
        frames.push(Message::binary(bytes));
        let text: String = (0..n)
            .map(|_| char::from(b" {}[]\":,1vidcmd"[(next() % 15) as usize]))
            .collect();
        frames.push(Message::text(text));
    }
    for f in frames {
        let (_, out) = c.reply_raw(f).await;
        assert!(
            matches!(out, Outcome::Error(_)),
            "garbage must get an error reply: {out:?}"
        );
    }
    // The same connection still works.
    match c.hello(Some(TOKEN)).await {
        Reply::Welcome { role, .. } => assert_eq!(role, Role::Operator),
        r => panic!("{r:?}"),
    }
    assert!(matches!(
        c.ok(Command::GetStatus).await,
        Reply::Status { .. }
    ));
    let e = c
        .err(Command::GetPoints {
            scan_id: "../../etc".into(),
            from_seq: 0,
            limit: None,
        })
        .await;
    assert_eq!(e.code, ErrorCode::NotFound);
}
