//! # specula-scan — the scans under the bridge
//!
//! What a lab PC does with a measurement, apart from serving it: the scan
//! state machine and run loop ([`engine`], [`Engine`]) over the instrument
//! driver of `specula-instrument` ([`device`]: the instrument behind one
//! lock, its fixed facts and last status), the scan files and their formats
//! ([`store`]: `plan.json`, `run.json`, `events.jsonl`), their start-up
//! recovery ([`recover`]), the export in the explorer's formats ([`export`]),
//! and the protocol's instrument and scan commands ([`commands`]).
//!
//! Events (points, progress, scan and status changes) go to an
//! [`EventSink`] the caller gives: the bridge's fan-out to its WebSocket
//! clients. A point is on disk (fsynced) before it is sent there.
//!
//! Architecture invariant: no HTTP, no WebSocket, no axum — this crate knows
//! the protocol's messages (`specula-protocol`), not how they travel; who may
//! send a command (tokens, roles, the controller) is the bridge's. It
//! computes no physics of its own (Eq. (1) is `specula-brdf`'s) and checks no
//! soft limit (the driver does, before writing to a port; a plan is checked
//! once, against the limits read at open, before it starts).

pub mod commands;
pub mod device;
pub mod engine;
pub mod export;
pub mod recover;
pub mod store;

pub use device::{DeviceSlot, Opened};
pub use engine::Engine;

/// Where the engine's events go (the bridge's hub broadcasts them). `send`
/// must not wait for any client: a scan calls it between points.
pub trait EventSink: Send + Sync + std::fmt::Debug + 'static {
    fn send(&self, event: specula_protocol::Event);
}
