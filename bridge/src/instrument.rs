//! The real instrument behind [`Device`]: `specula_instrument::Instrument`
//! over tokio-serial, opened from a profile (`--profile FILE`) or on the
//! in-process simulator's pty (`--simulate`). Either way every command goes
//! through the serial driver.

use crate::device::{DevError, DevErrorKind, DevFuture, DevResult, Device};
use specula_instrument::{
    DeviceError, DeviceKind, Instrument, Profile, Sample, SimConfig, SimHandle, spawn_simulator,
};
use specula_protocol::{Axis, AxisLimits, InstrumentStatus, PlanLimits, Polarization, Timing};

/// Maps the driver's error to the bridge's.
pub fn dev_error(e: DeviceError) -> DevError {
    let kind = match &e {
        DeviceError::Limit { .. } => DevErrorKind::Limit,
        DeviceError::OutOfRange { .. } => DevErrorKind::OutOfRange,
        DeviceError::Timeout { .. } => DevErrorKind::Timeout,
        DeviceError::Garbled { .. } => DevErrorKind::Garbled,
        DeviceError::Device { .. } => DevErrorKind::Device,
        DeviceError::Disconnected { .. } => DevErrorKind::Disconnected,
        _ => DevErrorKind::Other,
    };
    DevError::new(kind, e.to_string())
}

/// The instrument and what the bridge records about it.
#[derive(Debug)]
pub struct InstrumentDevice {
    inst: Instrument,
    profile_source: String,
    profile_text: Option<String>,
    timing: Timing,
}

impl InstrumentDevice {
    /// Opens `profile` (at `port_override` if given). `profile_source` names
    /// it (the file, or `built-in`); `profile_text` is stored in each scan's
    /// `run.json`. The duration estimate's timing is the profile's
    /// ([`Profile::timing`]) plus [`STORE_S_PER_POINT`]; `time_scale` is the
    /// simulator's `--sim-fast` factor (1 for a real instrument), which
    /// speeds up its motions and integration but not the commands.
    pub async fn open(
        profile: Profile,
        port_override: Option<String>,
        profile_source: String,
        profile_text: Option<String>,
        time_scale: f64,
    ) -> anyhow::Result<InstrumentDevice> {
        let timing = scan_timing(&profile, time_scale);
        let inst = Instrument::open(profile, port_override.clone())
            .await
            .map_err(|e| {
                anyhow::anyhow!(
                    "cannot open the instrument ({profile_source}{}): {e}",
                    port_override
                        .map(|p| format!(" at {p}"))
                        .unwrap_or_default()
                )
            })?;
        tracing::info!(identity = %inst.identity().summary(), "instrument open");
        Ok(InstrumentDevice {
            inst,
            profile_source,
            profile_text,
            timing,
        })
    }

    /// The driver (for tests).
    pub fn instrument(&mut self) -> &mut Instrument {
        &mut self.inst
    }
}

/// What storing one point costs a scan besides the instrument's time: the
/// append and `fdatasync` of `events.jsonl` and the broadcast (measured on
/// the simulator: 1.5–30 ms, mostly the fsync). The last run's measured time
/// per point corrects it ([`crate::scan::Engine::estimate`]).
pub const STORE_S_PER_POINT: f64 = 0.005;

/// The duration estimate's timing for `profile` with the simulator's
/// `time_scale` (1: real time).
pub fn scan_timing(profile: &Profile, time_scale: f64) -> Timing {
    let t = profile.timing();
    Timing {
        axis_deg_per_s: t.axis_deg_per_s * time_scale,
        wavelength_nm_per_s: t.wavelength_nm_per_s * time_scale,
        integration_scale: t.integration_scale / time_scale,
        point_overhead_s: t.point_overhead_s + STORE_S_PER_POINT,
        ..t
    }
}

/// Parses a sample label: `4#`, `4`, `S4`.
pub fn parse_sample(text: &str) -> Option<Sample> {
    let t = text
        .trim()
        .trim_end_matches('#')
        .trim_start_matches(['s', 'S']);
    t.parse::<u8>().ok().and_then(Sample::from_id)
}

/// Starts the simulator in this process (on a pty) and opens the default
/// profile on it. `fast` divides every simulated duration (1 = real time).
pub async fn simulate(config: SimConfig) -> anyhow::Result<(SimHandle, InstrumentDevice)> {
    let fast = config.time_scale;
    let sim = spawn_simulator(config)
        .await
        .map_err(|e| anyhow::anyhow!("cannot start the simulator: {e}"))?;
    tracing::info!(path = %sim.path(), sample = sim.sample().id(), fast, "simulator running");
    let dev = InstrumentDevice::open(
        Profile::default_sim(),
        Some(sim.path()),
        "built-in default profile (simulator)".into(),
        None,
        fast,
    )
    .await?;
    Ok((sim, dev))
}

fn boxed<'a, T: Send + 'a>(
    f: impl std::future::Future<Output = Result<T, DeviceError>> + Send + 'a,
) -> DevFuture<'a, T> {
    Box::pin(async move { f.await.map_err(dev_error) })
}

impl Device for InstrumentDevice {
    fn move_axis(&mut self, axis: Axis, deg: f64) -> DevFuture<'_, ()> {
        boxed(self.inst.move_axis(axis, deg))
    }
    fn home(&mut self, axis: Axis) -> DevFuture<'_, ()> {
        boxed(self.inst.home(axis))
    }
    fn set_wavelength(&mut self, nm: f64) -> DevFuture<'_, ()> {
        boxed(self.inst.set_wavelength(nm))
    }
    fn set_analyzer(&mut self, analyzer: Polarization) -> DevFuture<'_, ()> {
        boxed(self.inst.set_analyzer(analyzer))
    }
    fn set_shutter(&mut self, open: bool) -> DevFuture<'_, ()> {
        boxed(self.inst.set_shutter(open))
    }
    fn configure_detector(&mut self, integration_ms: f64, averages: u32) -> DevFuture<'_, ()> {
        boxed(self.inst.configure_detector(integration_ms, averages))
    }
    fn read_detector(&mut self) -> DevFuture<'_, f64> {
        boxed(self.inst.read_detector())
    }
    fn status(&mut self) -> DevFuture<'_, InstrumentStatus> {
        Box::pin(async move {
            let s = self.inst.status().await.map_err(dev_error)?;
            let p = s.positions.unwrap_or_default();
            let limits = Axis::ALL
                .into_iter()
                .map(|axis| {
                    let l = self.inst.limits(axis);
                    AxisLimits {
                        axis,
                        min_deg: l.min_deg,
                        max_deg: l.max_deg,
                    }
                })
                .collect();
            DevResult::Ok(InstrumentStatus {
                identity: self.inst.identity().summary(),
                theta_i_deg: p.theta_i,
                phi_i_deg: p.phi_i,
                theta_r_deg: p.theta_r,
                phi_r_deg: p.phi_r,
                wavelength_nm: s.wavelength_nm.unwrap_or(f64::NAN),
                analyzer: s.analyzer,
                shutter_open: s.shutter_open.unwrap_or(false),
                last_reading: None,
                limits,
                error: None,
            })
        })
    }
    fn reconnect(&mut self) -> DevFuture<'_, ()> {
        boxed(self.inst.reconnect())
    }
    fn limits(&self, axis: Axis) -> (f64, f64) {
        let l = self.inst.limits(axis);
        (l.min_deg, l.max_deg)
    }
    fn omega_r_sr(&self) -> f64 {
        self.inst.constants().omega_r_sr
    }
    fn timing(&self) -> Timing {
        self.timing
    }
    fn plan_limits(&self) -> PlanLimits {
        let c = self.inst.constants();
        let mut l = PlanLimits {
            wavelength_nm: (c.wavelength_min_nm, c.wavelength_max_nm),
            ..PlanLimits::default()
        };
        for (i, axis) in Axis::ALL.into_iter().enumerate() {
            l.axes[i] = self.limits(axis);
        }
        if let Some(d) = self.inst.profile().device(DeviceKind::Detector) {
            l.integration_ms = (d.integration_min_ms, d.integration_max_ms);
            l.averages_max = d.averages_max;
        }
        l
    }
    fn describe(&self) -> serde_json::Value {
        let c = self.inst.constants();
        let p = self.inst.profile();
        serde_json::json!({
            "profile": p.name,
            "profile_source": self.profile_source,
            "profile_toml": self.profile_text,
            "identity": self.inst.identity().summary(),
            "constants": {
                "omega_r_sr": c.omega_r_sr,
                "angular_resolution_deg": c.angular_resolution_deg,
                "wavelength_min_nm": c.wavelength_min_nm,
                "wavelength_max_nm": c.wavelength_max_nm,
                "detector": c.detector,
                "source": c.source,
            },
            "limits": Axis::ALL.iter().map(|&a| {
                let l = self.inst.limits(a);
                serde_json::json!({"axis": a, "min_deg": l.min_deg, "max_deg": l.max_deg})
            }).collect::<Vec<_>>(),
        })
    }
}
