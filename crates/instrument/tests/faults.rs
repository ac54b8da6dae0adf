//! Every simulated fault produces the right typed error after the profile's retries, and
//! transient faults are cured by the retries.

mod common;

use common::{count, with_timeouts};
use specula_instrument::{Axis, DeviceError, Fault, SimConfig, SimHandle};
use std::time::Duration;
use tokio::time::Instant;

fn cfg() -> SimConfig {
    SimConfig::exact().fast(100.0)
}

/// Wait until the simulator has logged `n` lines equal to `text` (it logs asynchronously).
async fn wait_count(sim: &SimHandle, text: &str, n: usize) {
    let t = Instant::now();
    while count(sim, text) < n && t.elapsed() < Duration::from_secs(5) {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbled_replies_are_retried_then_reported() {
    let (sim, mut inst) = with_timeouts(cfg(), 1000, 2).await;
    sim.set_fault(Fault::Garble);
    match inst.position(Axis::ThetaR).await {
        Err(DeviceError::Garbled { device, op, reply }) => {
            assert_eq!((device.as_str(), op.as_str()), ("goniometer", "position"));
            assert!(reply.contains("\\x"), "{reply}");
        }
        other => panic!("expected Garbled, got {other:?}"),
    }
    assert_eq!(count(&sim, "POS:THETAR?"), 3, "1 try + 2 retries");
    sim.clear_fault();
    assert_eq!(inst.position(Axis::ThetaR).await.unwrap(), 0.0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_transient_garble_is_cured_by_a_retry() {
    let (sim, mut inst) = with_timeouts(cfg(), 1000, 2).await;
    inst.move_axis(Axis::PhiR, 180.0).await.unwrap();
    sim.set_fault_times(Fault::Garble, 1);
    assert_eq!(inst.position(Axis::PhiR).await.unwrap(), 180.0);
    assert_eq!(count(&sim, "POS:PHIR?"), 2);
    assert_eq!(sim.fault(), Fault::None);

    // The same through the runtime command on the serial line.
    inst.send_raw("main", "SIM:FAULT GARBLE COUNT 1")
        .await
        .unwrap();
    wait_count(&sim, "SIM:FAULT GARBLE COUNT 1", 1).await;
    assert_eq!(inst.wavelength().await.unwrap(), 1550.0);
    assert_eq!(count(&sim, "WAV?"), 2);
    let f = inst
        .query_raw("main", "SIM:FAULT?", ".", Duration::from_secs(2))
        .await
        .unwrap();
    assert_eq!(f, ["NONE"]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stall_times_out_and_the_port_recovers() {
    let (sim, mut inst) = with_timeouts(cfg(), 250, 1).await;
    // Longer than both attempts with their error-queue checks (4 × 250 ms + resyncs), so
    // no late reply can rescue the retry.
    sim.set_fault(Fault::Stall(2.0));
    let t = Instant::now();
    match inst.position(Axis::ThetaI).await {
        Err(DeviceError::Timeout {
            device,
            op,
            after_ms,
        }) => assert_eq!(
            (device.as_str(), op.as_str(), after_ms),
            ("goniometer", "position", 250)
        ),
        other => panic!("expected Timeout, got {other:?}"),
    }
    assert!(
        t.elapsed() >= Duration::from_millis(500),
        "two attempts of 250 ms"
    );
    sim.clear_fault();
    // Let the stalled reply drain (the rest are no longer held), then all works again.
    tokio::time::sleep(
        Duration::from_millis(2000).saturating_sub(t.elapsed()) + Duration::from_millis(500),
    )
    .await;
    // (The simulator logs a line when it gets to it, i.e. after the stall.)
    assert_eq!(count(&sim, "POS:THETAI?"), 2, "1 try + 1 retry");
    inst.move_axis(Axis::ThetaI, 20.0).await.unwrap();
    assert_eq!(inst.position(Axis::ThetaI).await.unwrap(), 20.0);
    assert_eq!(inst.wavelength().await.unwrap(), 1550.0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_transient_stall_is_cured_by_a_retry() {
    let (sim, mut inst) = with_timeouts(cfg(), 300, 2).await;
    sim.set_fault_times(Fault::Stall(0.5), 1);
    // First try times out (and so does its error-queue check, behind the stalled reply);
    // the retry resynchronizes and succeeds.
    let v = inst.position(Axis::ThetaR).await.unwrap();
    assert_eq!(v, 0.0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scpi_error_codes_become_device_errors() {
    let (sim, mut inst) = with_timeouts(cfg(), 300, 2).await;
    sim.set_fault(Fault::Error(-222));
    match inst.set_wavelength(1300.0).await {
        Err(DeviceError::Device {
            device,
            op,
            code,
            message,
        }) => {
            assert_eq!(
                (device.as_str(), op.as_str(), code),
                ("wavelength", "set", -222)
            );
            assert_eq!(message, "Data out of range");
        }
        other => panic!("expected a device error, got {other:?}"),
    }
    // Device errors are not retried.
    assert_eq!(count(&sim, "WAV 1300.000"), 1);
    let e = inst.move_axis(Axis::ThetaR, 10.0).await.unwrap_err();
    assert!(matches!(e, DeviceError::Device { code: -222, .. }), "{e}");
    assert_eq!(
        e.to_string(),
        "goniometer: move: device error -222: Data out of range"
    );
    sim.clear_fault();
    assert_eq!(
        inst.wavelength().await.unwrap(),
        1550.0,
        "the failed set did nothing"
    );
    assert_eq!(inst.position(Axis::ThetaR).await.unwrap(), 0.0);

    // A failing query gets no reply; the driver asks the error queue why.
    sim.set_fault_times(Fault::Error(-241), 1);
    match inst.read_detector().await {
        Err(DeviceError::Device {
            op, code, message, ..
        }) => {
            assert_eq!((op.as_str(), code), ("read", -241));
            assert_eq!(message, "Hardware missing");
        }
        other => panic!("expected a device error, got {other:?}"),
    }
    assert_eq!(count(&sim, "READ?"), 1);
    inst.read_detector().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_replies_arrive_or_time_out() {
    let (sim, mut inst) = with_timeouts(cfg(), 600, 0).await;
    sim.set_fault(Fault::Slow(0.2));
    let t = Instant::now();
    assert_eq!(inst.position(Axis::ThetaR).await.unwrap(), 0.0);
    assert!(
        t.elapsed() >= Duration::from_millis(180),
        "{:?}",
        t.elapsed()
    );
    sim.set_fault(Fault::Slow(1.5));
    let e = inst.position(Axis::ThetaR).await.unwrap_err();
    assert!(
        matches!(e, DeviceError::Timeout { after_ms: 600, .. }),
        "{e}"
    );
    sim.clear_fault();
    tokio::time::sleep(Duration::from_millis(2500)).await;
    assert_eq!(inst.position(Axis::ThetaR).await.unwrap(), 0.0);
}

async fn reconnect_within(inst: &mut specula_instrument::Instrument, limit: Duration) {
    let t = Instant::now();
    loop {
        match inst.reconnect().await {
            Ok(()) => return,
            Err(e) if t.elapsed() < limit => {
                let _ = e;
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            Err(e) => panic!("reconnect failed: {e}"),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_disconnect_is_reported_and_reconnect_works() {
    let (sim, mut inst) = with_timeouts(cfg(), 1000, 2).await;
    inst.move_axis(Axis::ThetaR, 12.0).await.unwrap();
    let first_device = sim.device_path(0).unwrap();
    sim.set_fault(Fault::Disconnect {
        reconnect_after_s: None,
    });
    tokio::time::sleep(Duration::from_millis(200)).await;
    match inst.position(Axis::ThetaR).await {
        Err(DeviceError::Disconnected { device }) => assert_eq!(device, "goniometer"),
        other => panic!("expected Disconnected, got {other:?}"),
    }
    assert!(!inst.is_connected());
    // Stays disconnected, and fails fast.
    let t = Instant::now();
    assert!(matches!(
        inst.read_detector().await,
        Err(DeviceError::Disconnected { .. })
    ));
    assert!(t.elapsed() < Duration::from_millis(500));
    // The device is gone: reconnecting fails until the fault is cleared.
    assert!(inst.reconnect().await.is_err());
    sim.clear_fault();
    reconnect_within(&mut inst, Duration::from_secs(5)).await;
    assert!(inst.is_connected());
    assert!(inst.identity().ports["main"].starts_with("Specula"));
    assert_eq!(
        inst.position(Axis::ThetaR).await.unwrap(),
        12.0,
        "state survives"
    );
    let _ = first_device; // the pty device may or may not be reused by the kernel
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_disconnect_by_runtime_command_comes_back_by_itself() {
    let (sim, mut inst) = with_timeouts(cfg(), 1000, 2).await;
    inst.send_raw("main", "SIM:FAULT DISCONNECT 0.3")
        .await
        .unwrap();
    wait_count(&sim, "SIM:FAULT DISCONNECT 0.3", 1).await;
    tokio::time::sleep(Duration::from_millis(100)).await;
    let e = inst.position(Axis::PhiI).await.unwrap_err();
    assert!(matches!(e, DeviceError::Disconnected { .. }), "{e}");
    assert_eq!(e.to_string(), "goniometer: disconnected");
    reconnect_within(&mut inst, Duration::from_secs(5)).await;
    assert_eq!(inst.position(Axis::PhiI).await.unwrap(), 0.0);
    assert_eq!(sim.fault(), Fault::None);
}
