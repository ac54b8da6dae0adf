//! The instrument as the bridge sees it: the few operations a scan and the
//! manual commands need ([`Device`]), behind one tokio mutex shared by both
//! ([`DeviceSlot`]), plus the last known status for viewers.
//!
//! The implementation for the real driver (`specula_instrument::Instrument`,
//! over tokio-serial — a real serial port or the simulator's pty) is in
//! `instrument.rs`. The trait keeps the scan engine independent of the driver
//! crate's details, nothing more: tests always run the real driver against
//! the simulator over a pty.

use specula_protocol::{
    Axis, ErrorCode, InstrumentStatus, PlanLimits, Polarization, ProtocolError, Timing,
};
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;

/// What kind of failure a device operation had.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DevErrorKind {
    /// Outside an axis's soft limits; nothing was written to the port.
    Limit,
    /// A setting outside the instrument's range; nothing was written.
    OutOfRange,
    /// No reply after every retry.
    Timeout,
    /// A reply that did not parse, after every retry.
    Garbled,
    /// The device reported an error code.
    Device,
    /// The port went away.
    Disconnected,
    /// Anything else (I/O, profile, unsupported operation).
    Other,
}

/// A failed device operation, with the driver's one-line message.
#[derive(Clone, Debug, PartialEq)]
pub struct DevError {
    pub kind: DevErrorKind,
    pub message: String,
}

impl DevError {
    pub fn new(kind: DevErrorKind, message: impl Into<String>) -> DevError {
        DevError {
            kind,
            message: message.into(),
        }
    }

    /// The error a client gets.
    pub fn to_protocol(&self) -> ProtocolError {
        let code = match self.kind {
            DevErrorKind::Limit | DevErrorKind::OutOfRange => ErrorCode::Limit,
            _ => ErrorCode::Device,
        };
        ProtocolError::new(code, self.message.clone())
    }

    /// True for faults after which the port should be reopened before
    /// trusting it again.
    pub fn wants_reconnect(&self) -> bool {
        !matches!(self.kind, DevErrorKind::Limit | DevErrorKind::OutOfRange)
    }
}

impl std::fmt::Display for DevError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for DevError {}

pub type DevResult<T> = Result<T, DevError>;
/// A boxed future, so that [`Device`] can be a trait object.
pub type DevFuture<'a, T> = Pin<Box<dyn Future<Output = DevResult<T>> + Send + 'a>>;

/// The instrument operations the bridge uses.
pub trait Device: Send + 'static {
    /// Move one axis to an absolute angle. Must refuse (without writing to
    /// the port) an angle outside the soft limits.
    fn move_axis(&mut self, axis: Axis, deg: f64) -> DevFuture<'_, ()>;
    fn home(&mut self, axis: Axis) -> DevFuture<'_, ()>;
    fn set_wavelength(&mut self, nm: f64) -> DevFuture<'_, ()>;
    fn set_analyzer(&mut self, analyzer: Polarization) -> DevFuture<'_, ()>;
    fn set_shutter(&mut self, open: bool) -> DevFuture<'_, ()>;
    fn configure_detector(&mut self, integration_ms: f64, averages: u32) -> DevFuture<'_, ()>;
    fn read_detector(&mut self) -> DevFuture<'_, f64>;
    fn status(&mut self) -> DevFuture<'_, InstrumentStatus>;
    /// Reopen the ports after a fault.
    fn reconnect(&mut self) -> DevFuture<'_, ()>;
    /// Soft limits `(min, max)` in degrees.
    fn limits(&self, axis: Axis) -> (f64, f64);
    /// Ω_r, the detector solid angle in sr, for Eq. (1).
    fn omega_r_sr(&self) -> f64;
    /// Speeds for the duration estimate.
    fn timing(&self) -> Timing;
    /// What a plan must stay within: the soft limits, and (from the
    /// profile) the wavelength range, integration times and averages.
    fn plan_limits(&self) -> PlanLimits {
        let mut l = PlanLimits::default();
        for (i, axis) in Axis::ALL.into_iter().enumerate() {
            l.axes[i] = self.limits(axis);
        }
        l
    }
    /// What to record in a scan's `run.json`: profile name and text,
    /// instrument constants.
    fn describe(&self) -> serde_json::Value;
}

/// The instrument shared by the scan engine and the manual commands, and the
/// last status it reported (what viewers see while a scan holds the port).
#[derive(Debug)]
pub struct DeviceSlot {
    device: Option<tokio::sync::Mutex<Box<dyn Device>>>,
    /// The device's fixed facts, read once: checking or estimating a plan
    /// never waits for the instrument (a running scan holds it).
    fixed: Option<(PlanLimits, Timing)>,
    status: std::sync::Mutex<InstrumentStatus>,
}

impl std::fmt::Debug for dyn Device {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Device")
    }
}

impl DeviceSlot {
    /// A slot holding `device`, or none (the bridge then serves the page and
    /// stored scans, and device commands fail with a clear message).
    pub fn new(device: Option<Box<dyn Device>>) -> Arc<DeviceSlot> {
        Arc::new(DeviceSlot {
            fixed: device.as_ref().map(|d| (d.plan_limits(), d.timing())),
            device: device.map(tokio::sync::Mutex::new),
            status: std::sync::Mutex::new(InstrumentStatus {
                identity: "no instrument".into(),
                ..InstrumentStatus::default()
            }),
        })
    }

    pub fn present(&self) -> bool {
        self.device.is_some()
    }

    /// Exclusive use of the instrument.
    pub async fn lock(&self) -> DevResult<tokio::sync::MutexGuard<'_, Box<dyn Device>>> {
        match &self.device {
            Some(m) => Ok(m.lock().await),
            None => Err(DevError::new(
                DevErrorKind::Other,
                "no instrument: start the bridge with --profile FILE or --simulate",
            )),
        }
    }

    /// The plan limits and timing of the instrument, without its lock
    /// (`None`: no instrument).
    pub fn fixed(&self) -> Option<(PlanLimits, Timing)> {
        self.fixed
    }

    /// The last status (cheap; no serial traffic).
    pub fn cached_status(&self) -> InstrumentStatus {
        self.status.lock().map(|s| s.clone()).unwrap_or_default()
    }

    /// Applies `f` to the cached status.
    pub fn update_status(&self, f: impl FnOnce(&mut InstrumentStatus)) -> InstrumentStatus {
        match self.status.lock() {
            Ok(mut s) => {
                f(&mut s);
                s.clone()
            }
            Err(_) => InstrumentStatus::default(),
        }
    }
}
