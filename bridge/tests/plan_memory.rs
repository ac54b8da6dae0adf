//! Issue #16, item 4: a scan's memory does not grow with its plan. A
//! 47 M-point plan starts, and measures its first points, with ≤ 50 MB more
//! resident memory than before (it took ~56 bytes per point up front: 2.6 GB).
//! Alone in its test binary, so that nothing else moves this process's RSS.

mod common;

use common::*;
use specula_protocol::*;

/// Resident memory of this process (the bridge runs in it), bytes.
fn rss_bytes() -> u64 {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap();
    let pages: u64 = statm.split_whitespace().nth(1).unwrap().parse().unwrap();
    pages * 4096
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fifty_million_point_plan_starts_in_constant_memory() {
    let b = start(Options::default()).await;
    let mut op = operator(b.addr).await;
    // One λ and one analyzer (one reference), 90 θi × 91 θr × 360 φi × 16
    // repeats.
    let plan = ScanPlan {
        name: "huge".into(),
        sample: "4#".into(),
        wavelengths_nm: Steps::List(vec![1550.0]),
        theta_i_deg: Steps::Range {
            start: 0.0,
            stop: 89.0,
            step: 1.0,
        },
        theta_r: ThetaRGrid {
            min_deg: -90.0,
            max_deg: 90.0,
            fine_step_deg: 1.0,
            coarse_step_deg: 2.0,
            fine_half_width_deg: 0.0,
        },
        phi_i_deg: Steps::Range {
            start: 0.0,
            stop: 359.0,
            step: 1.0,
        },
        phi_r: None,
        polarizations: vec![Polarization::S],
        order: vec![
            Dim::Wavelength,
            Dim::Polarization,
            Dim::PhiI,
            Dim::ThetaI,
            Dim::ThetaR,
        ],
        integration_ms: 1.0,
        averages: 1,
        repeats: 16,
    };
    // θr per θi: 91 coarse angles, the fine window is θi alone: an even θi
    // is a coarse angle (replaced by itself), an odd one adds one: 45 × 91
    // + 45 × 92.
    let n = (45 * 91 + 45 * 92) * 360 * 16;
    assert!(n > 47_000_000 && n <= MAX_PLAN_POINTS, "{n}");
    // Warm up the paths a start takes (a small scan), then measure.
    let small = start_scan(&mut op, plan_small()).await;
    let _ = op.until_state(ScanState::Finished).await;
    let _ = small;
    let before = rss_bytes();
    match op.ok(Command::EstimateScan { plan: plan.clone() }).await {
        Reply::Estimate { points, .. } => assert_eq!(points, n),
        r => panic!("{r:?}"),
    }
    let id = start_scan(&mut op, plan).await;
    let mut seen = 0;
    while seen < 20 {
        if let Event::Point { scan_id, .. } = op.event().await {
            assert_eq!(scan_id, id);
            seen += 1;
        }
    }
    let after = rss_bytes();
    let _ = op.ok(Command::AbortScan).await;
    let extra_mb = after.saturating_sub(before) as f64 / 1e6;
    eprintln!(
        "RSS before {:.1} MB, after the start of {n} points {:.1} MB: {extra_mb:.1} MB more",
        before as f64 / 1e6,
        after as f64 / 1e6
    );
    assert!(extra_mb <= 50.0, "{extra_mb:.1} MB more for {n} points");
}

fn plan_small() -> ScanPlan {
    plan(4, &[1550.0])
}
