//! The driver against the simulator over a real pty: every operation, the Eq. (1)
//! reduction, move timing, soft limits, cancellation.

mod common;

use common::{count, sim_and_instrument};
use specula_brdf::{Geometry, reduce_eq1};
use specula_instrument::sim::sample_model;
use specula_instrument::{
    Axis, DeviceError, Instrument, Polarization, Profile, Sample, SimConfig, spawn_simulator,
};
use std::time::Duration;
use tokio::time::Instant;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn identify_move_every_axis_and_read_back() {
    let (sim, mut inst) = sim_and_instrument(SimConfig::exact().fast(100.0)).await;
    let id = &inst.identity().ports["main"];
    assert!(id.starts_with("Specula,specula-sim,"), "{id}");
    assert!(count(&sim, "*IDN?") == 1 && count(&sim, "*CLS") == 1);
    for (axis, deg) in [
        (Axis::ThetaI, 35.5),
        (Axis::PhiI, 12.25),
        (Axis::ThetaR, -42.0),
        (Axis::PhiR, 181.125),
    ] {
        inst.move_axis(axis, deg).await.unwrap();
        let back = inst.position(axis).await.unwrap();
        assert!((back - deg).abs() < 1e-6, "{axis}: {back} != {deg}");
    }
    let truth = sim.true_positions();
    assert_eq!(truth, [35.5, 12.25, -42.0, 181.125]);
    assert_eq!(count(&sim, "MOVE:THETAI 35.5000"), 1);
    assert_eq!(count(&sim, "MOVE:PHIR 181.1250"), 1);

    inst.home(Axis::ThetaR).await.unwrap();
    assert_eq!(inst.position(Axis::ThetaR).await.unwrap(), 0.0);

    inst.set_wavelength(2100.0).await.unwrap();
    inst.set_analyzer(Polarization::P).await.unwrap();
    inst.set_shutter(true).await.unwrap();
    inst.configure_detector(20.0, 4).await.unwrap();
    assert_eq!(count(&sim, "WAV 2100.000"), 1);
    assert_eq!(count(&sim, "ANA P"), 1);
    assert_eq!(count(&sim, "SHUT OPEN"), 1);
    assert_eq!(count(&sim, "DET:INT 20.000"), 1);
    assert_eq!(count(&sim, "DET:AVER 4"), 1);
    // Every set command is followed by an error-queue check.
    assert!(count(&sim, "SYST:ERR?") >= 8);

    let status = inst.status().await.unwrap();
    assert_eq!(status.wavelength_nm, Some(2100.0));
    assert_eq!(status.analyzer, Some(Polarization::P));
    assert_eq!(status.shutter_open, Some(true));
    assert_eq!(status.integration_ms, Some(20.0));
    assert_eq!(status.averages, Some(4));
    let p = status.positions.unwrap();
    assert_eq!((p.theta_i, p.theta_r, p.phi_r), (35.5, 0.0, 181.125));

    for a in [Polarization::S, Polarization::Unpolarized] {
        inst.set_analyzer(a).await.unwrap();
        assert_eq!(inst.analyzer().await.unwrap(), a);
    }
    inst.set_shutter(false).await.unwrap();
    assert!(!inst.shutter().await.unwrap());
    let dark = inst.read_detector().await.unwrap();
    assert_eq!(dark, sim.config().dark_signal);
    assert!(inst.is_connected());
    assert_eq!(inst.limits(Axis::ThetaI).max_deg, 90.0);
    assert_eq!(inst.constants().omega_r_sr, 2.0e-3);
}

/// Measure L_o (mirror at 0,0,0,0) and L_dark (shutter closed) at `lambda`.
async fn reference(inst: &mut Instrument, lambda: f64) -> (f64, f64) {
    inst.set_wavelength(lambda).await.unwrap();
    inst.move_to(&[
        (Axis::ThetaI, 0.0),
        (Axis::PhiI, 0.0),
        (Axis::ThetaR, 0.0),
        (Axis::PhiR, 0.0),
    ])
    .await
    .unwrap();
    inst.set_shutter(true).await.unwrap();
    let l_o = inst.read_detector().await.unwrap();
    inst.set_shutter(false).await.unwrap();
    let l_dark = inst.read_detector().await.unwrap();
    (l_o, l_dark)
}

const GEOMETRIES: [(f64, f64, f64, f64, Polarization); 6] = [
    (30.0, 0.0, 30.0, 180.0, Polarization::S),
    (30.0, 0.0, 10.0, 180.0, Polarization::P),
    (45.0, 0.0, 60.0, 180.0, Polarization::S),
    (10.0, 0.0, -20.0, 180.0, Polarization::Unpolarized),
    (60.0, 0.0, 58.0, 180.0, Polarization::P),
    (30.0, 20.0, 40.0, 150.0, Polarization::S), // out of plane
];

async fn measure(inst: &mut Instrument, g: (f64, f64, f64, f64, Polarization)) -> f64 {
    let (ti, pi, tr, pr, pol) = g;
    inst.move_to(&[
        (Axis::ThetaI, ti),
        (Axis::PhiI, pi),
        (Axis::ThetaR, tr),
        (Axis::PhiR, pr),
    ])
    .await
    .unwrap();
    inst.set_analyzer(pol).await.unwrap();
    inst.set_shutter(true).await.unwrap();
    inst.read_detector().await.unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn eq1_reduction_recovers_the_model_exactly_without_noise() {
    let (sim, mut inst) = sim_and_instrument(SimConfig::exact().fast(200.0)).await;
    inst.configure_detector(10.0, 1).await.unwrap();
    let omega = inst.constants().omega_r_sr;
    for lambda in [1200.0, 1550.0, 2400.0] {
        let (l_o, l_dark) = reference(&mut inst, lambda).await;
        assert!(l_o > l_dark && l_dark > 0.0);
        for sample in Sample::ALL {
            sim.set_sample(sample);
            let model = sample_model(sample);
            for g in GEOMETRIES {
                let l_r = measure(&mut inst, g).await;
                let f = reduce_eq1(l_r, l_o, l_dark, omega, g.0).unwrap();
                let want = model
                    .eval(&Geometry::new(g.0, g.1, g.2, g.3).unwrap(), lambda, g.4)
                    .unwrap();
                let rel = ((f - want) / want).abs();
                assert!(
                    rel < 1e-9,
                    "{sample:?} {g:?} {lambda} nm: f = {f}, model = {want}, rel {rel:e}"
                );
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn eq1_reduction_recovers_the_model_within_the_noise() {
    let config = SimConfig {
        sample: Sample::S2,
        seed: 7,
        ..SimConfig::default().fast(200.0)
    };
    assert!(config.noise && config.drift);
    let (sim, mut inst) = sim_and_instrument(config).await;
    inst.configure_detector(10.0, 16).await.unwrap();
    let omega = inst.constants().omega_r_sr;
    let (l_o, l_dark) = reference(&mut inst, 1550.0).await;
    let model = sample_model(sim.sample());
    let mut exact = 0;
    for g in GEOMETRIES {
        let l_r = measure(&mut inst, g).await;
        let f = reduce_eq1(l_r, l_o, l_dark, omega, g.0).unwrap();
        let want = model
            .eval(&Geometry::new(g.0, g.1, g.2, g.3).unwrap(), 1550.0, g.4)
            .unwrap();
        // Noise 0.1 %/√16 per reading plus ≤ 0.4 % lamp drift between L_o and L_r, plus the
        // dark noise near zero signal: 5 % is generous.
        let rel = ((f - want) / want).abs();
        assert!(rel < 0.05, "{g:?}: f = {f}, model = {want}, rel {rel:e}");
        if rel < 1e-12 {
            exact += 1;
        }
    }
    assert_eq!(exact, 0, "noise was on: no reading can be exact");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn moves_take_time_proportional_to_distance() {
    let config = SimConfig {
        speed_deg_s: 600.0,
        ..SimConfig::exact()
    };
    let (_sim, mut inst) = sim_and_instrument(config).await;
    let t = Instant::now();
    inst.move_axis(Axis::ThetaR, 60.0).await.unwrap();
    let t60 = t.elapsed();
    // 60° at 600°/s is 0.1 s; *OPC? cannot answer before the motion has ended.
    assert!(t60 >= Duration::from_millis(95), "{t60:?}");
    let mut t6 = Duration::MAX;
    for target in [54.0, 60.0, 54.0] {
        let t = Instant::now();
        inst.move_axis(Axis::ThetaR, target).await.unwrap();
        t6 = t6.min(t.elapsed());
    }
    assert!(t6 >= Duration::from_millis(9), "{t6:?}");
    assert!(t6 < t60, "6°: {t6:?}, 60°: {t60:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn out_of_limit_moves_write_nothing() {
    let (sim, mut inst) = sim_and_instrument(SimConfig::exact().fast(100.0)).await;
    let before = sim.received().len();
    match inst.move_axis(Axis::ThetaR, 95.0).await {
        Err(DeviceError::Limit {
            axis,
            requested,
            min,
            max,
        }) => assert_eq!(
            (axis, requested, min, max),
            (Axis::ThetaR, 95.0, -90.0, 90.0)
        ),
        other => panic!("expected a Limit error, got {other:?}"),
    }
    for (axis, deg) in [
        (Axis::PhiR, -1.0),
        (Axis::PhiI, 360.5),
        (Axis::ThetaI, f64::NAN),
    ] {
        let e = inst.move_axis(axis, deg).await.unwrap_err();
        assert!(matches!(e, DeviceError::Limit { .. }), "{e}");
    }
    // A multi-axis move with one bad target sends none of them.
    let e = inst
        .move_to(&[(Axis::ThetaI, 10.0), (Axis::ThetaR, -91.0)])
        .await
        .unwrap_err();
    assert!(e.to_string().contains("outside the soft limits"), "{e}");
    // Wavelength and detector settings out of range: nothing sent either.
    assert!(matches!(
        inst.set_wavelength(3000.0).await,
        Err(DeviceError::OutOfRange { .. })
    ));
    assert!(matches!(
        inst.configure_detector(0.0, 1).await,
        Err(DeviceError::OutOfRange { .. })
    ));
    assert!(matches!(
        inst.configure_detector(10.0, 0).await,
        Err(DeviceError::OutOfRange { .. })
    ));
    // The next command is the first thing the simulator sees after the refusals.
    inst.position(Axis::ThetaR).await.unwrap();
    let log = sim.received();
    let after: Vec<&str> = log[before..].iter().map(|r| r.text.as_str()).collect();
    assert_eq!(after, ["POS:THETAR?"]);
    assert_eq!(sim.true_positions(), [0.0; 4]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancelled_read_leaves_no_stale_reply() {
    let (sim, mut inst) = sim_and_instrument(SimConfig::exact()).await;
    inst.move_axis(Axis::ThetaR, 5.0).await.unwrap();
    inst.set_shutter(true).await.unwrap();
    inst.configure_detector(300.0, 1).await.unwrap();
    // Drop the read half way through its 300 ms integration.
    let r = tokio::time::timeout(Duration::from_millis(60), inst.read_detector()).await;
    assert!(r.is_err(), "the read should have been cancelled");
    // The reading arrives later; the next query must not take it for its own reply.
    let p = inst.position(Axis::ThetaR).await.unwrap();
    assert_eq!(p, 5.0);
    assert_eq!(count(&sim, "READ?"), 1);
    inst.configure_detector(1.0, 1).await.unwrap();
    let v = inst.read_detector().await.unwrap();
    assert!(v > sim.config().dark_signal);
}

/// An exchange dropped after its reply had come back, but before the driver read it (an
/// abort while the driver polls an axis): the reply waits in the port's input queue. The
/// next command takes it for the late reply it waits for, and does not wait out the
/// dropped exchange's deadline (the resynchronization used to flush the queue first, and
/// then waited the whole deadline for a reply it had just thrown away).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_reply_that_came_before_its_exchange_was_dropped_is_not_waited_for() {
    use std::future::Future;
    let (sim, mut inst) = sim_and_instrument(SimConfig::exact()).await;
    let before = sim.received().len();
    {
        let query = inst.query_raw(
            "main",
            "POS:THETAR?",
            "^[-+0-9.]+$",
            Duration::from_secs(60),
        );
        let mut query = std::pin::pin!(query);
        let mut cx = std::task::Context::from_waker(std::task::Waker::noop());
        // One poll writes the question (a clean port: a flush, then the write) and
        // waits for the answer; it is not polled again, so the answer stays unread.
        assert!(query.as_mut().poll(&mut cx).is_pending());
        sim.received_in_order(before, &["POS:THETAR?"], Duration::from_secs(10))
            .await;
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let p = tokio::time::timeout(Duration::from_secs(20), inst.position(Axis::ThetaR))
        .await
        .expect("the next command waited for the dropped exchange's 60 s deadline")
        .unwrap();
    assert_eq!(p, 0.0);
    assert_eq!(count(&sim, "POS:THETAR?"), 2);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_device_error_from_the_real_error_queue() {
    // A lab profile that allows more than the simulated monochromator can do: the
    // simulator refuses with -222 and the driver reports it.
    let sim = spawn_simulator(SimConfig::exact().fast(100.0))
        .await
        .unwrap();
    let mut profile = Profile::default_sim();
    profile.constants.wavelength_max_nm = 3000.0;
    let mut inst = Instrument::open(profile, Some(sim.path())).await.unwrap();
    match inst.set_wavelength(2800.0).await {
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
    // The queue was drained: the next command is clean.
    inst.set_wavelength(2000.0).await.unwrap();
    assert_eq!(inst.wavelength().await.unwrap(), 2000.0);
    let e = inst
        .query_raw("main", "BOGUS:CMD", ".*", Duration::from_millis(100))
        .await
        .unwrap_err();
    assert!(matches!(e, DeviceError::Timeout { .. }), "{e}");
    let lines = inst
        .query_raw("main", "SYST:ERR?", ".*", Duration::from_secs(2))
        .await
        .unwrap();
    assert_eq!(lines, ["-113,\"Undefined header\""]);
}
