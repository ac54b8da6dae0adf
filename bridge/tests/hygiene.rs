//! Issue #16, item 3: what a stranger's connections may cost. Silent TCP
//! connections, half-sent headers and WebSockets that never say hello are
//! closed after their timeouts; oversized frames from strangers close with
//! 1009 before they are buffered; past the connection cap new connections
//! are refused with a log line — and the page stays usable throughout. The
//! bridge is the real binary, its memory read from /proc.

mod common;

use common::*;
use futures_util::{SinkExt, StreamExt};
use specula_protocol::*;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_tungstenite::tungstenite::Message;

const MB: u64 = 1024 * 1024;

/// Lets this test process hold thousands of sockets (the OS default soft
/// limit is often 1,024).
fn many_files() {
    specula_serve::conn::raise_open_files(10_000);
}

/// True when the server closed `s` (EOF or reset) before `deadline`.
fn closed_by(s: &mut TcpStream, deadline: Instant) -> bool {
    let mut buf = [0u8; 4096];
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return false;
        }
        s.set_read_timeout(Some(left)).unwrap();
        match s.read(&mut buf) {
            Ok(0) => return true,
            Ok(_) => continue, // e.g. a 408 before the close
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => return true,
            Err(_) => return false,
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn silent_connections_and_half_sent_headers_time_out_and_the_page_stays_usable() {
    many_files();
    let data = tempfile::tempdir().unwrap();
    let bridge = spawn_bridge_with(
        data.path(),
        &["--request-timeout", "3", "--hello-timeout", "3"],
        "warn",
    );
    let addr = bridge.addr;
    let rss_before = bridge.rss_bytes();
    let opened = Instant::now();
    let mut silent: Vec<TcpStream> = (0..2000)
        .map(|_| TcpStream::connect(addr).unwrap())
        .collect();
    let mut half: Vec<TcpStream> = (0..50)
        .map(|_| {
            let mut s = TcpStream::connect(addr).unwrap();
            write!(s, "GET / HTTP/1.1\r\nHost: {addr}\r\nX-Slow: 1").unwrap();
            s
        })
        .collect();
    // The page, beside 2,050 strangers: served, and an operator gets in.
    assert_eq!(page_status(addr).await, 200);
    let mut op = operator(addr).await;
    let rss_during = bridge.rss_bytes();
    eprintln!(
        "RSS {:.1} MB before, {:.1} MB with 2,050 idle connections open",
        rss_before as f64 / MB as f64,
        rss_during as f64 / MB as f64
    );
    assert!(
        rss_during <= 100 * MB,
        "RSS {} MB with 2,050 idle connections (before: {} MB)",
        rss_during / MB,
        rss_before / MB
    );
    // Past the request timeout every stranger is gone.
    let deadline = opened + Duration::from_secs(3 + 7);
    let still_open = silent
        .iter_mut()
        .chain(half.iter_mut())
        .filter_map(|s| (!closed_by(s, deadline)).then_some(()))
        .count();
    assert_eq!(still_open, 0, "connections left open past the 3 s timeout");
    // The operator's WebSocket (it said hello) is not a stranger: it stays.
    match op.ok(Command::GetStatus).await {
        Reply::Status { .. } => {}
        r => panic!("{r:?}"),
    }
    assert_eq!(page_status(addr).await, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_websocket_that_never_says_hello_is_closed_with_1008() {
    let data = tempfile::tempdir().unwrap();
    let bridge = spawn_bridge_with(data.path(), &["--hello-timeout", "1"], "warn");
    let started = Instant::now();
    let mut quiet = connect(bridge.addr).await;
    // A hello without the token does not count: no role, same deadline.
    let mut wrong = connect(bridge.addr).await;
    let _ = wrong
        .err(Command::Hello {
            token: Some("not-the-token-0123456789".into()),
        })
        .await;
    for c in [&mut quiet, &mut wrong] {
        let close = tokio::time::timeout(Duration::from_secs(10), async {
            while let Some(m) = c.ws.next().await {
                if let Ok(Message::Close(f)) = m {
                    return f;
                }
            }
            None
        })
        .await
        .expect("not closed within 10 s")
        .expect("a close frame");
        assert_eq!(u16::from(close.code), 1008, "{close:?}");
        assert!(close.reason.contains("no hello"), "{close:?}");
    }
    let took = started.elapsed();
    assert!(took >= Duration::from_millis(900), "closed early: {took:?}");
    // A connection that said hello with the token stays past the deadline.
    let mut op = operator(bridge.addr).await;
    tokio::time::sleep(Duration::from_millis(1500)).await;
    match op.ok(Command::GetStatus).await {
        Reply::Status { .. } => {}
        r => panic!("{r:?}"),
    }
}

/// A raw WebSocket upgrade of `/ws{query}` (no Origin: not a browser).
async fn raw_upgrade(addr: SocketAddr, query: &str) -> tokio::net::TcpStream {
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    let req = format!(
        "GET /ws{query} HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
    );
    s.write_all(req.as_bytes()).await.unwrap();
    let mut head = Vec::new();
    while !head.ends_with(b"\r\n\r\n") {
        let mut b = [0u8; 1];
        s.read_exact(&mut b).await.unwrap();
        head.push(b[0]);
    }
    assert!(
        head.starts_with(b"HTTP/1.1 101"),
        "{}",
        String::from_utf8_lossy(&head)
    );
    s
}

/// Sends one masked binary frame of `len` bytes (RFC 6455 §5.2) and returns
/// the close code the server answers with (`None`: no close frame).
async fn send_frame_get_close(mut s: tokio::net::TcpStream, len: u64) -> Option<u16> {
    let mut header = vec![0x82u8, 0x80 | 127];
    header.extend_from_slice(&len.to_be_bytes());
    header.extend_from_slice(&[1, 2, 3, 4]); // the mask
    let (mut r, mut w) = s.split();
    let write = async {
        w.write_all(&header).await?;
        let chunk = vec![0x5au8; 256 * 1024];
        let mut sent = 0u64;
        while sent < len {
            let n = chunk.len().min((len - sent) as usize);
            w.write_all(&chunk[..n]).await?;
            sent += n as u64;
        }
        std::io::Result::Ok(())
    };
    let read = async {
        // The server's close frame: 0x88, length, code (2 bytes), reason.
        let mut b = [0u8; 4];
        r.read_exact(&mut b).await.ok()?;
        (b[0] == 0x88).then(|| u16::from_be_bytes([b[2], b[3]]))
    };
    tokio::pin!(read);
    tokio::select! {
        code = &mut read => code,
        _ = write => tokio::time::timeout(Duration::from_secs(10), read).await.ok().flatten(),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversized_frames_from_strangers_close_with_1009_and_memory_stays_bounded() {
    let data = tempfile::tempdir().unwrap();
    let bridge = spawn_bridge_with(data.path(), &[], "warn");
    let addr = bridge.addr;
    // 100 strangers at once, each sending one 16 MiB frame.
    let mut tasks = Vec::new();
    for _ in 0..100 {
        let s = raw_upgrade(addr, "").await;
        tasks.push(tokio::spawn(send_frame_get_close(s, 16 * MB)));
    }
    let mut peak = 0;
    let sampling = async {
        loop {
            peak = peak.max(bridge.rss_bytes());
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    };
    let codes = tokio::select! {
        codes = futures_util::future::join_all(tasks) => codes,
        () = sampling => unreachable!(),
    };
    for code in codes {
        assert_eq!(code.unwrap(), Some(1009));
    }
    peak = peak.max(bridge.rss_bytes());
    eprintln!(
        "RSS peak {:.1} MB while 100 strangers sent 16 MiB frames",
        peak as f64 / MB as f64
    );
    assert!(peak <= 100 * MB, "RSS peaked at {} MB", peak / MB);
    // A stranger's 100 KB frame is over its 64 KiB limit too.
    let s = raw_upgrade(addr, "").await;
    assert_eq!(send_frame_get_close(s, 100_000).await, Some(1009));
    // With the token in the upgrade request (as the page sends it): a
    // 300 KB frame is answered `too_large` and the connection stays …
    let mut c = connect_url(&format!("ws://{addr}/ws?token={TOKEN}"), &[])
        .await
        .unwrap();
    let (_, out) = c.reply_raw(Message::text(" ".repeat(300_000))).await;
    match out {
        Outcome::Error(e) => assert_eq!(e.code, ErrorCode::TooLarge, "{e:?}"),
        o => panic!("{o:?}"),
    }
    let _ = c.hello(Some(TOKEN)).await;
    // … and past 1 MiB it closes with 1009.
    let _ = c.ws.send(Message::text("x".repeat(2 * 1024 * 1024))).await;
    let close = tokio::time::timeout(WAIT, async {
        while let Some(m) = c.ws.next().await {
            if let Ok(Message::Close(f)) = m {
                return f;
            }
        }
        None
    })
    .await
    .unwrap()
    .expect("a close frame");
    assert_eq!(u16::from(close.code), 1009, "{close:?}");
    assert!(page_status(addr).await == 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn past_the_connection_cap_new_connections_are_refused_with_a_log_line() {
    let data = tempfile::tempdir().unwrap();
    let bridge = spawn_bridge_with(
        data.path(),
        &["--max-connections", "40", "--request-timeout", "60"],
        "warn",
    );
    let addr = bridge.addr;
    let mut held: Vec<TcpStream> = (0..40).map(|_| TcpStream::connect(addr).unwrap()).collect();
    std::thread::sleep(Duration::from_millis(300));
    // The 41st is closed at once.
    let mut extra = TcpStream::connect(addr).unwrap();
    assert!(
        closed_by(&mut extra, Instant::now() + Duration::from_secs(3)),
        "the 41st connection was not refused"
    );
    let deadline = Instant::now() + Duration::from_secs(5);
    while bridge.log_lines("connection cap reached").is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let lines = bridge.log_lines("connection cap reached");
    assert_eq!(
        lines.len(),
        1,
        "one line, not one per connection: {lines:?}"
    );
    assert!(lines[0].contains("40 connections"), "{lines:?}");
    // Closing some frees their places: the page is served again.
    held.truncate(30);
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(page_status(addr).await, 200);
}
