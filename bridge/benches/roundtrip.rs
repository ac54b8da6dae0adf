//! The page → bridge → serial → bridge → page round trip, and event fan-out.
//!
//! A real bridge and the simulator on a pty (as in the tests), a
//! tokio-tungstenite client on loopback:
//!
//! - `read_detector` and `get_status` round trips over the WebSocket, each
//!   going through the serial driver to the simulator and back (p50, p99);
//! - a fast scan watched by 20 viewers: events delivered per second to all
//!   of them together, and the scan's own points per second.
//!
//! `cargo bench -p specula-bridge --bench roundtrip`

#[path = "../tests/common/mod.rs"]
mod common;

use common::*;
use specula_protocol::*;
use std::time::{Duration, Instant};

fn pct(sorted: &[Duration], p: f64) -> Duration {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

async fn round_trips(c: &mut Client, name: &str, command: Command, n: usize) {
    for _ in 0..20 {
        let _ = c.ok(command.clone()).await;
    }
    let mut t = Vec::with_capacity(n);
    for _ in 0..n {
        let start = Instant::now();
        let _ = c.ok(command.clone()).await;
        t.push(start.elapsed());
    }
    t.sort();
    let mean = t.iter().sum::<Duration>() / n as u32;
    println!(
        "{name:<14} n={n}  p50 {:>8.1} µs  p99 {:>8.1} µs  mean {:>8.1} µs",
        pct(&t, 0.5).as_secs_f64() * 1e6,
        pct(&t, 0.99).as_secs_f64() * 1e6,
        mean.as_secs_f64() * 1e6
    );
}

async fn fan_out(viewers: usize) {
    let b = start(Options {
        anonymous_viewers: true,
        ..Options::default()
    })
    .await;
    let mut handles = Vec::new();
    let (ready_tx, mut ready_rx) = tokio::sync::mpsc::channel::<()>(viewers);
    for _ in 0..viewers {
        let addr = b.addr;
        let ready = ready_tx.clone();
        handles.push(tokio::spawn(async move {
            let mut v = connect(addr).await;
            v.hello(None).await;
            ready.send(()).await.unwrap();
            let mut events = 0u64;
            loop {
                events += 1;
                if let Event::Scan { scan } = v.event().await {
                    if scan.state == ScanState::Finished {
                        return (events, Instant::now());
                    }
                }
            }
        }));
    }
    drop(ready_tx);
    for _ in 0..viewers {
        ready_rx.recv().await.unwrap();
    }
    let mut op = operator(b.addr).await;
    let plan = plan(45, &[1300.0, 1400.0, 1500.0, 1550.0]);
    let points = plan.count();
    let t0 = Instant::now();
    let _ = start_scan(&mut op, plan).await;
    let _ = op.until_state(ScanState::Finished).await;
    let scan_s = t0.elapsed().as_secs_f64();
    let mut total = 0;
    let mut last = t0;
    for h in handles {
        let (n, at) = h.await.unwrap();
        total += n;
        last = last.max(at);
    }
    let s = (last - t0).as_secs_f64();
    println!(
        "fan-out        {viewers} viewers: {total} events in {s:.2} s = {:.0} events/s delivered; scan {points} points in {scan_s:.2} s = {:.0} points/s (each fsynced)",
        total as f64 / s,
        points as f64 / scan_s
    );
}

/// The hub alone: synthetic point events broadcast as fast as possible to
/// 20 WebSocket viewers (no serial, no disk), to show the fan-out headroom.
async fn hub_fan_out(viewers: usize, n: u64) {
    let b = start(Options {
        anonymous_viewers: true,
        ..Options::default()
    })
    .await;
    let mut handles = Vec::new();
    let (ready_tx, mut ready_rx) = tokio::sync::mpsc::channel::<()>(viewers);
    for _ in 0..viewers {
        let addr = b.addr;
        let ready = ready_tx.clone();
        handles.push(tokio::spawn(async move {
            let mut v = connect(addr).await;
            v.hello(None).await;
            ready.send(()).await.unwrap();
            let (mut points, mut resyncs) = (0u64, 0u64);
            loop {
                match v.event().await {
                    Event::Point { .. } => points += 1,
                    Event::Resync { .. } => resyncs += 1,
                    Event::Control {
                        controller: Some(0),
                    } => return (points, resyncs, Instant::now()),
                    _ => {}
                }
            }
        }));
    }
    drop(ready_tx);
    for _ in 0..viewers {
        ready_rx.recv().await.unwrap();
    }
    let t0 = Instant::now();
    for seq in 0..n {
        b.state.hub.send(Event::Point {
            scan_id: "bench".into(),
            point: ScanPoint {
                seq,
                theta_i_deg: 30.0,
                phi_i_deg: 0.0,
                theta_r_deg: 31.0,
                phi_r_deg: 180.0,
                lambda_nm: 1550.0,
                polarization: Polarization::S,
                repeat: 0,
                signal: 0.4121,
                dark: 0.0012,
                reference: 2.4981,
                brdf: 82.6,
            },
        });
        if seq % 256 == 0 {
            tokio::task::yield_now().await;
        }
    }
    // A marker event ends each viewer's count.
    b.state.hub.send(Event::Control {
        controller: Some(0),
    });
    let (mut delivered, mut resyncs, mut last) = (0, 0, t0);
    for h in handles {
        let (p, r, at) = h.await.unwrap();
        delivered += p;
        resyncs += r;
        last = last.max(at);
    }
    let s = (last - t0).as_secs_f64();
    println!(
        "hub fan-out    {viewers} viewers, {n} synthetic points each: {delivered} delivered in {s:.2} s = {:.0} events/s ({resyncs} resyncs)",
        delivered as f64 / s
    );
}

fn main() {
    // `cargo test --benches` runs bench binaries with no `--bench`: stay quick.
    let quick = !std::env::args().any(|a| a == "--bench");
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let b = start(Options::default()).await;
        let mut c = operator(b.addr).await;
        let n = if quick { 20 } else { 2000 };
        round_trips(&mut c, "read_detector", Command::ReadDetector, n).await;
        round_trips(&mut c, "get_status", Command::GetStatus, n).await;
        round_trips(&mut c, "list_scans", Command::ListScans, n).await;
        fan_out(20).await;
        hub_fan_out(20, if quick { 200 } else { 20_000 }).await;
    });
}
