//! The GRBL example profile over real ptys: the goniometer on the simulator's GRBL port,
//! the optics on its SCPI port — one instrument on two serial ports.

mod common;

use specula_brdf::{Geometry, reduce_eq1};
use specula_instrument::sim::sample_model;
use specula_instrument::{
    Axis, DeviceError, Dialect, Fault, Instrument, Profile, SimConfig, SimHandle, spawn_simulator,
};
use std::time::Duration;

async fn open(profile: Profile) -> (SimHandle, Instrument) {
    let sim = spawn_simulator(SimConfig {
        ports: vec![Dialect::Scpi, Dialect::Grbl],
        ..SimConfig::exact().fast(100.0)
    })
    .await
    .unwrap();
    let mut profile = profile;
    profile
        .set_port_path("optics", &sim.port_path(0).unwrap())
        .unwrap();
    profile
        .set_port_path("motion", &sim.port_path(1).unwrap())
        .unwrap();
    let inst = Instrument::open(profile, None).await.unwrap();
    (sim, inst)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_grbl_profile_drives_the_goniometer() {
    let (sim, mut inst) = open(Profile::example_grbl()).await;
    assert_eq!(inst.identity().ports["motion"], "1.1h.20190825:specula-sim");
    assert!(inst.identity().ports["optics"].starts_with("Specula"));
    for (axis, deg) in [
        (Axis::ThetaI, 30.0),
        (Axis::PhiI, 5.5),
        (Axis::ThetaR, -12.25),
        (Axis::PhiR, 180.0),
    ] {
        inst.move_axis(axis, deg).await.unwrap();
        assert_eq!(inst.position(axis).await.unwrap(), deg, "{axis}");
    }
    let motion = sim.received_on(1);
    for cmd in [
        "$I",
        "G90 G0 X30.000",
        "G90 G0 Y5.500",
        "G90 G0 Z-12.250",
        "G90 G0 A180.000",
    ] {
        assert!(motion.iter().any(|l| l == cmd), "{cmd} not in {motion:?}");
    }
    // Settling is polled with the real-time `?`.
    assert!(motion.iter().filter(|l| *l == "?").count() >= 8);
    // Nothing but GRBL went to the motion port, nothing of GRBL to the optics port.
    let optics = sim.received_on(0);
    assert!(optics.iter().all(|l| !l.starts_with("G90")), "{optics:?}");
    assert!(motion.iter().all(|l| !l.starts_with("SYST")), "{motion:?}");

    inst.home(Axis::ThetaR).await.unwrap();
    assert_eq!(inst.position(Axis::ThetaR).await.unwrap(), 0.0);
    assert!(sim.received_on(1).iter().any(|l| l == "$HZ"));

    // Out of the soft limits: refused before anything is written.
    let before = sim.received_on(1).len();
    let e = inst.move_axis(Axis::PhiR, 400.0).await.unwrap_err();
    assert!(
        matches!(
            e,
            DeviceError::Limit {
                axis: Axis::PhiR,
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(sim.received_on(1).len(), before);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn grbl_errors_and_alarms_are_device_errors() {
    // Soft limits wider than the machine's travel: the controller raises ALARM:2.
    let mut profile = Profile::example_grbl();
    let g = profile
        .devices
        .get_mut(&specula_instrument::DeviceKind::Goniometer)
        .unwrap();
    g.axes.get_mut(&Axis::ThetaR).unwrap().max_deg = 120.0;
    let (sim, mut inst) = open(profile).await;
    match inst.move_axis(Axis::ThetaR, 100.0).await {
        Err(DeviceError::Device {
            device,
            code,
            message,
            ..
        }) => {
            assert_eq!((device.as_str(), code), ("goniometer", 2));
            assert!(
                message.contains("ALARM:2") && message.contains("Soft limit"),
                "{message}"
            );
        }
        other => panic!("expected ALARM:2, got {other:?}"),
    }
    // Locked in alarm: error:9 until unlocked with $X.
    let e = inst.move_axis(Axis::ThetaR, 10.0).await.unwrap_err();
    assert!(matches!(e, DeviceError::Device { code: 9, .. }), "{e}");
    let lines = inst
        .query_raw("motion", "$X", "^(ok|error:\\d+)$", Duration::from_secs(2))
        .await
        .unwrap();
    assert_eq!(lines.last().map(String::as_str), Some("ok"));
    inst.move_axis(Axis::ThetaR, 10.0).await.unwrap();
    assert_eq!(inst.position(Axis::ThetaR).await.unwrap(), 10.0);

    // An injected controller error.
    sim.set_fault_times(Fault::Error(20), 1);
    let e = inst.move_axis(Axis::ThetaI, 5.0).await.unwrap_err();
    assert!(matches!(e, DeviceError::Device { code: 20, .. }), "{e}");
    assert!(
        e.to_string().contains("Unsupported or invalid g-code"),
        "{e}"
    );
    // Garbled status replies are retried.
    sim.set_fault_times(Fault::Garble, 1);
    assert_eq!(inst.position(Axis::ThetaR).await.unwrap(), 10.0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn eq1_reduction_through_two_ports() {
    let (sim, mut inst) = open(Profile::example_grbl()).await;
    let omega = inst.constants().omega_r_sr;
    inst.configure_detector(5.0, 1).await.unwrap();
    inst.set_wavelength(1550.0).await.unwrap();
    inst.set_shutter(true).await.unwrap();
    let l_o = inst.read_detector().await.unwrap();
    inst.set_shutter(false).await.unwrap();
    let l_dark = inst.read_detector().await.unwrap();
    inst.move_to(&[
        (Axis::ThetaI, 45.0),
        (Axis::PhiR, 180.0),
        (Axis::ThetaR, 45.0),
    ])
    .await
    .unwrap();
    inst.set_analyzer(specula_instrument::Polarization::S)
        .await
        .unwrap();
    inst.set_shutter(true).await.unwrap();
    let l_r = inst.read_detector().await.unwrap();
    let f = reduce_eq1(l_r, l_o, l_dark, omega, 45.0).unwrap();
    let want = sample_model(sim.sample())
        .eval(
            &Geometry::new(45.0, 0.0, 45.0, 180.0).unwrap(),
            1550.0,
            specula_instrument::Polarization::S,
        )
        .unwrap();
    assert!(((f - want) / want).abs() < 1e-9, "{f} vs {want}");
    let status = inst.status().await.unwrap();
    assert_eq!(status.positions.unwrap().theta_i, 45.0);
}
