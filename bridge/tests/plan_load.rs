//! Issue #16, item 1: no request can freeze a scan. A plan is checked and
//! counted without expansion, off the async workers and never under the
//! instrument lock, and costly requests are rate-limited per connection.

mod common;

use common::*;
use futures_util::SinkExt;
use specula_protocol::*;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

/// One test at a time: they time things on 2 shared cores.
static SERIAL: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// The 428-byte frame: 2,000 θi and a 0.0009° θr grid over ±89.99°.
fn freezing_plan() -> ScanPlan {
    let mut plan = ScanPlan::quick_survey_1550("4#");
    plan.theta_i_deg = Steps::Range {
        start: 0.0,
        stop: 79.96,
        step: 0.04,
    };
    plan.theta_r = ThetaRGrid {
        min_deg: -90.0,
        max_deg: 90.0,
        fine_step_deg: 0.0009,
        coarse_step_deg: 0.0018,
        fine_half_width_deg: 89.99,
    };
    plan
}

/// Its point count by hand, in integer units of 0.0001° (every angle of the
/// plan is one, so nothing rounds): coarse angles −900000 + 18k, k ≤ 100000;
/// for θi = 400i, the fine window [θi − 899900, θi + 899900] with angles
/// θi − 899900 + 9j, j ≤ ⌊1799800/9⌋; the coarse angles outside the window
/// and the fine ones inside [−900000, 900000] are kept.
fn freezing_plan_count() -> u64 {
    let mut n = 0u64;
    for i in 0..2000i64 {
        let (lo, hi) = (400 * i - 899_900, 400 * i + 899_900);
        // Coarse below lo: −900000 + 18k < lo.
        let below = (lo + 900_000 + 17) / 18; // k < (lo + 900000)/18
        let above = (0..=100_000i64)
            .rev()
            .take_while(|k| -900_000 + 18 * k > hi)
            .count() as i64;
        // Fine: lo + 9j ≤ 900000 (and ≥ −900000 holds from j = 0, lo > −900000).
        let n_fine = 1_799_800 / 9; // j = 0..=n_fine
        let fine = ((900_000 - lo) / 9).min(n_fine) + 1;
        n += (below.max(0) + above + fine) as u64;
    }
    n * 2 // s and p
}

/// A bridge that lets anybody watch (and estimate), its simulator `fast`
/// times faster.
async fn anonymous_bridge(fast: f64) -> Bridge {
    start(Options {
        anonymous_viewers: true,
        fast,
        ..Options::default()
    })
    .await
}

fn estimate_frame(id: u64, plan: &ScanPlan) -> String {
    serde_json::to_string(&Request::new(
        id,
        Command::EstimateScan { plan: plan.clone() },
    ))
    .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_freezing_estimate_is_refused_at_once_with_its_count() {
    let _serial = SERIAL.lock().await;
    let b = anonymous_bridge(1000.0).await;
    let mut c = connect(b.addr).await;
    let frame = estimate_frame(1, &freezing_plan());
    assert!(frame.len() < 500, "{} bytes", frame.len());
    // The normal: a small plan's estimate, best of five.
    let mut normal = Duration::MAX;
    for _ in 0..5 {
        let t = Instant::now();
        let _ = c
            .ok(Command::EstimateScan {
                plan: ScanPlan::quick_survey_1550("4#"),
            })
            .await;
        normal = normal.min(t.elapsed());
    }
    let mut took = Duration::MAX;
    let mut error = None;
    for _ in 0..3 {
        let t = Instant::now();
        let (_, outcome) = c.reply_raw(Message::text(frame.clone())).await;
        took = took.min(t.elapsed());
        error = Some(outcome);
    }
    let Some(Outcome::Error(e)) = error else {
        panic!("refused, got {error:?}");
    };
    assert_eq!(e.code, ErrorCode::BadPlan, "{e}");
    let expected = freezing_plan_count();
    assert!(expected > MAX_PLAN_POINTS);
    assert!(
        e.message.contains(&format!("{expected} points")),
        "{e} (expected {expected} points)"
    );
    eprintln!("estimate of the freezing plan: {took:?} (a small plan: {normal:?})");
    assert!(
        took <= Duration::from_millis(10).max(normal * 3),
        "{took:?} (normal {normal:?})"
    );
}

/// A θr scan of `n` points in 0.2° steps with 400 ms reads at --sim-fast 10:
/// ~50 ms a point
/// in real time, most of it the simulated instrument's (not the disk's).
fn running_plan(n: usize) -> ScanPlan {
    let mut p = plan(n / 2, &[1550.0]);
    p.theta_r.coarse_step_deg = 0.2;
    p.theta_r.max_deg = 0.2 * (n as f64 / 2.0 - 1.0);
    p.integration_ms = 400.0;
    p
}

/// Times every point as the bridge broadcasts it, on an OS thread of its
/// own (the hub's receiver, in this process): what the scan does, not how
/// fast a client task gets to read it.
fn point_clock(b: &Bridge) -> tokio::sync::mpsc::UnboundedReceiver<Instant> {
    let mut rx = b.state.hub.subscribe();
    let (tx, out) = tokio::sync::mpsc::unbounded_channel();
    std::thread::spawn(move || {
        while let Ok(frame) = rx.blocking_recv() {
            if frame.point.is_some() && tx.send(Instant::now()).is_err() {
                return;
            }
        }
    });
    out
}

/// The gaps between the next `n + 1` points.
async fn gaps(
    clock: &mut tokio::sync::mpsc::UnboundedReceiver<Instant>,
    n: usize,
) -> Vec<Duration> {
    let mut times = Vec::new();
    for _ in 0..=n {
        times.push(
            tokio::time::timeout(WAIT, clock.recv())
                .await
                .unwrap()
                .unwrap(),
        );
    }
    times.windows(2).map(|w| w[1] - w[0]).collect()
}

/// Sends `frames` in turn on `c` until `stop`, at most 64 unanswered;
/// returns (sent, answered, refused with rate_limited).
async fn flood(
    c: Client,
    frames: [String; 3],
    k: usize,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> (u64, u64, u64) {
    use futures_util::StreamExt;
    let (mut tx, mut rx) = c.ws.split();
    let in_flight = std::sync::Arc::new(tokio::sync::Semaphore::new(64));
    let permits = in_flight.clone();
    let reader = tokio::spawn(async move {
        let (mut replies, mut refused) = (0u64, 0u64);
        while let Some(Ok(Message::Text(t))) = rx.next().await {
            if t.contains("\"type\":\"reply\"") {
                permits.add_permits(1);
                replies += 1;
                if t.contains("rate_limited") {
                    refused += 1;
                }
            }
        }
        (replies, refused)
    });
    let mut sent = 0u64;
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        let Ok(p) = in_flight.acquire().await else {
            break;
        };
        p.forget();
        let f = &frames[(sent as usize + k) % frames.len()];
        if tx.send(Message::text(f.clone())).await.is_err() {
            break;
        }
        sent += 1;
    }
    let _ = tx.close().await;
    let (replies, refused) = reader.await.unwrap();
    (sent, replies, refused)
}

fn percentile(v: &[Duration], p: f64) -> Duration {
    let mut s = v.to_vec();
    s.sort();
    s[((s.len() - 1) as f64 * p).round() as usize]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flood_of_costly_requests_does_not_slow_a_running_scan() {
    let _serial = SERIAL.lock().await;
    let b = anonymous_bridge(10.0).await;
    let mut op = operator(b.addr).await;
    let mut clock = point_clock(&b);
    let _ = start_scan(&mut op, running_plan(400)).await;
    // After the references and the first move: rounds of 15 points without
    // and 15 with a flood, alternating (the cores are shared with other
    // work: both conditions see the same background).
    let _ = gaps(&mut clock, 3).await;
    let mut big = ScanPlan::paper_full_grid("4#");
    big.repeats = 61;
    let frames = [
        estimate_frame(1, &freezing_plan()),
        estimate_frame(2, &big),
        serde_json::to_string(&Request::new(3, Command::GetStatus)).unwrap(),
    ];
    let (mut normal, mut flooded) = (Vec::new(), Vec::new());
    let mut total = (0, 0, 0);
    for _round in 0..4 {
        normal.extend(gaps(&mut clock, 15).await);
        // Two clients flood: the freezing plan, a valid 45 M-point plan and
        // get_status, pipelined (64 in flight).
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let mut flooders = Vec::new();
        for k in 0..2 {
            let c = connect(b.addr).await;
            flooders.push(tokio::spawn(flood(c, frames.clone(), k, stop.clone())));
        }
        flooded.extend(gaps(&mut clock, 15).await);
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        for f in flooders {
            let (s, r, x) = f.await.unwrap();
            total = (total.0 + s, total.1 + r, total.2 + x);
        }
    }
    let q = |v: &[Duration]| [0.5, 0.9, 1.0].map(|p| percentile(v, p));
    let ([n50, n90, n100], [f50, f90, f100]) = (q(&normal), q(&flooded));
    eprintln!(
        "gaps: normal median {n50:?} p90 {n90:?} max {n100:?}; flooded median {f50:?} p90 {f90:?} max {f100:?}; \
         flood: {} sent, {} answered, {} rate-limited",
        total.0, total.1, total.2
    );
    assert!(total.1 > 100, "the flood was answered: {total:?}");
    // Within 2× of the gaps without the flood: median and 90th percentile;
    // the longest within 2× of the longest or 4× the median (one gap is at
    // the mercy of the shared cores; today's main stalls for seconds).
    assert!(f50 <= n50 * 2, "median gap {f50:?} vs {n50:?}");
    assert!(f90 <= n90 * 2, "90th percentile gap {f90:?} vs {n90:?}");
    assert!(
        f100 <= (n100 * 2).max(n50 * 4),
        "longest gap {f100:?} vs {n100:?}"
    );
    let _ = op.ok(Command::AbortScan).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn costly_requests_are_rate_limited_per_connection() {
    let _serial = SERIAL.lock().await;
    let b = anonymous_bridge(1000.0).await;
    let mut c = connect(b.addr).await;
    let plan = ScanPlan::quick_survey_1550("4#");
    let frame = estimate_frame(7, &plan);
    for _ in 0..100 {
        c.ws.send(Message::text(frame.clone())).await.unwrap();
    }
    let mut limited = None;
    let mut ok = 0;
    for _ in 0..100 {
        match c.recv().await {
            ServerMessage::Reply {
                outcome: Outcome::Ok(_),
                ..
            } => ok += 1,
            ServerMessage::Reply {
                outcome: Outcome::Error(e),
                id,
                ..
            } => {
                assert_eq!(id, Some(7));
                assert_eq!(e.code, ErrorCode::RateLimited, "{e}");
                limited.get_or_insert(e);
            }
            ServerMessage::Event { .. } => {}
        }
    }
    let e = limited.expect("some were refused");
    assert!(e.message.starts_with("estimate_scan: "), "{e}");
    assert!(e.message.contains("per second"), "{e}");
    assert!((1..100).contains(&ok), "{ok} answered");
    // Another connection is not limited by this one's flood.
    let mut other = connect(b.addr).await;
    let _ = other.ok(Command::EstimateScan { plan: plan.clone() }).await;
    // And the bucket refills.
    tokio::time::sleep(Duration::from_millis(1100)).await;
    let _ = c.ok(Command::EstimateScan { plan }).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn what_the_instrument_cannot_do_is_refused_before_the_start() {
    let _serial = SERIAL.lock().await;
    let b = start(Options::default()).await;
    let mut op = operator(b.addr).await;
    // The default profile: λ 250–2500 nm, integration 0.1–10000 ms, at
    // most 1000 averages.
    let mut cases = Vec::new();
    for field in ["wavelengths_nm", "integration_ms", "averages"] {
        let mut p = plan(5, &[1550.0]);
        match field {
            "wavelengths_nm" => p.wavelengths_nm = Steps::List(vec![1550.0, 2600.0]),
            "integration_ms" => p.integration_ms = 20000.0,
            _ => p.averages = 5000,
        }
        cases.push((field, p));
    }
    for (field, plan) in cases {
        for command in [
            Command::EstimateScan { plan: plan.clone() },
            Command::StartScan { plan: plan.clone() },
        ] {
            let e = op.err(command).await;
            assert_eq!(e.code, ErrorCode::Limit, "{field}: {e}");
            assert!(e.message.contains(&format!("\"{field}\"")), "{e}");
        }
    }
    // Nothing was started.
    match op.ok(Command::ListScans).await {
        Reply::Scans { scans } => assert!(scans.is_empty(), "{scans:?}"),
        r => panic!("{r:?}"),
    }
}
