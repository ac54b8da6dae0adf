//! The vocabulary shared by the Specula page and the lab bridge.
//!
//! Architecture invariant: every message that crosses the WebSocket between the
//! page and `specula-bridge` is defined here and only here, and so are the
//! small domain types those messages carry (axes, analyzer states). The crate is
//! plain data with serde: it builds for wasm32 (the web crate) and native (the
//! bridge, the instrument drivers) alike, and does no I/O.

mod dataset;
mod expand;
mod messages;
mod plan;

pub use dataset::{
    Geometry, GeometryBudget, RunReduction, reference_for, scan_budgets, scan_dataset,
    scan_geometries,
};
pub use messages::{
    Access, AxisLimits, Calibration, Command, ErrorCode, Event, InstrumentStatus,
    MAX_MESSAGE_BYTES, MAX_POINTS_PER_REPLY, Outcome, ProtocolError, RATE_LIMIT_BURST,
    RATE_LIMIT_PER_S, ReferenceReading, Reply, Request, Role, ScanPoint, ScanState, ScanSummary,
    ServerMessage, decode_request, encode,
};
pub use plan::{
    Dim, MAX_ANGLES, MAX_ARC_DIRECTIONS, MAX_PLAN_POINTS, MAX_WAVELENGTHS, MIN_STEP_DEG, PhiRArc,
    PhiRGrid, PlanError, PlanIter, PlanLimits, PlanPoint, ScanPlan, Steps, ThetaRGrid, ThetaRRun,
    Timing, great_circle_direction,
};
/// The analyzer state and the polarization of a measured BRDF are one idea:
/// `s`, `p`, or `unpolarized` (no analyzer).
pub use specula_brdf::Polarization;

use serde::{Deserialize, Serialize};
use std::fmt;

/// The protocol version every message carries. A peer that receives another
/// version answers with an `unsupported_version` error instead of guessing.
pub const PROTOCOL_VERSION: u32 = 1;

/// The four goniometer axes of the paper's instrument: incident zenith θi,
/// incident azimuth φi, reflection zenith θr, reflection azimuth φr.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    ThetaI,
    PhiI,
    ThetaR,
    PhiR,
}

impl Axis {
    /// Every axis, in the order the instrument lists them.
    pub const ALL: [Axis; 4] = [Axis::ThetaI, Axis::PhiI, Axis::ThetaR, Axis::PhiR];

    /// The wire name (`theta_i`, `phi_i`, `theta_r`, `phi_r`).
    pub fn name(self) -> &'static str {
        match self {
            Axis::ThetaI => "theta_i",
            Axis::PhiI => "phi_i",
            Axis::ThetaR => "theta_r",
            Axis::PhiR => "phi_r",
        }
    }

    /// Parses a wire name.
    pub fn from_name(name: &str) -> Option<Axis> {
        Axis::ALL.into_iter().find(|a| a.name() == name)
    }

    /// True for the zenith axes (θi, θr), false for the azimuths.
    pub fn is_zenith(self) -> bool {
        matches!(self, Axis::ThetaI | Axis::ThetaR)
    }
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_names_round_trip_through_json_and_text() {
        for axis in Axis::ALL {
            let json = serde_json::to_string(&axis).unwrap();
            assert_eq!(json, format!("\"{}\"", axis.name()));
            assert_eq!(serde_json::from_str::<Axis>(&json).unwrap(), axis);
            assert_eq!(Axis::from_name(axis.name()), Some(axis));
        }
        assert_eq!(Axis::from_name("theta"), None);
        assert!(Axis::ThetaR.is_zenith() && !Axis::PhiR.is_zenith());
    }
}
