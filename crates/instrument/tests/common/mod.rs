//! Helpers shared by the integration tests: a simulator and an instrument opened on it.
#![allow(dead_code)]

use specula_instrument::{Instrument, Profile, SimConfig, SimHandle, spawn_simulator};

/// A simulator (fast) and the default profile opened on its pty.
pub async fn sim_and_instrument(config: SimConfig) -> (SimHandle, Instrument) {
    let sim = spawn_simulator(config).await.expect("simulator starts");
    let inst = Instrument::open(Profile::default_sim(), Some(sim.path()))
        .await
        .expect("instrument opens on the simulator's pty");
    (sim, inst)
}

/// Like [`sim_and_instrument`], with every device's timeout and retries set.
pub async fn with_timeouts(
    config: SimConfig,
    timeout_ms: u64,
    retries: u32,
) -> (SimHandle, Instrument) {
    let sim = spawn_simulator(config).await.expect("simulator starts");
    let mut profile = Profile::default_sim();
    profile.set_timeouts(timeout_ms, retries);
    let inst = Instrument::open(profile, Some(sim.path()))
        .await
        .expect("instrument opens on the simulator's pty");
    (sim, inst)
}

/// How many received lines on port 0 equal `text`.
pub fn count(sim: &SimHandle, text: &str) -> usize {
    sim.received_on(0).iter().filter(|l| *l == text).count()
}
