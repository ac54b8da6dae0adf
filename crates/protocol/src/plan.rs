//! Scan plans: what to measure, in which order, and how long it takes.
//!
//! A plan is plain data the page builds in a form and the bridge runs. Both
//! sides expand it with [`ScanPlan::points`], so the page shows the same point
//! count and duration estimate that the bridge will use, and `seq` numbers
//! mean the same thing everywhere.

use crate::Polarization;
pub use crate::expand::{PlanIter, ThetaRRun};
use serde::{Deserialize, Serialize};

/// A list of values, given either explicitly or as an inclusive range.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Steps {
    List(Vec<f64>),
    Range { start: f64, stop: f64, step: f64 },
}

/// `[…]` is a list, `{"start","stop","step"}` a range — chosen by the JSON
/// type, then typed in place, so that an error names the element or field
/// (`wavelengths_nm[1]: … expected f64`) where serde's untagged enum would
/// only say that no variant matched (docs/protocol.md, "Security").
impl<'de> Deserialize<'de> for Steps {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Steps, D::Error> {
        use serde::de::value::{MapAccessDeserializer, SeqAccessDeserializer};
        use serde::de::{MapAccess, SeqAccess, Visitor};

        #[derive(Deserialize)]
        struct Range {
            start: f64,
            stop: f64,
            step: f64,
        }
        struct StepsVisitor;
        impl<'de> Visitor<'de> for StepsVisitor {
            type Value = Steps;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(r#"a list of numbers or a range {"start", "stop", "step"}"#)
            }
            fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<Steps, A::Error> {
                Vec::deserialize(SeqAccessDeserializer::new(seq)).map(Steps::List)
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Steps, A::Error> {
                let r = Range::deserialize(MapAccessDeserializer::new(map))?;
                Ok(Steps::Range {
                    start: r.start,
                    stop: r.stop,
                    step: r.step,
                })
            }
        }
        deserializer.deserialize_any(StepsVisitor)
    }
}

impl Steps {
    /// The values, in order. A range includes `stop` when it falls on the
    /// grid (to 1e-9 of a step), as in `1200..=2400 step 5`.
    pub fn values(&self) -> Vec<f64> {
        match self {
            Steps::List(v) => v.clone(),
            Steps::Range { start, stop, step } => {
                let n = ((stop - start) / step + 1e-9).floor();
                if !(n.is_finite() && n >= 0.0) {
                    return Vec::new();
                }
                (0..=n as u64).map(|i| start + step * i as f64).collect()
            }
        }
    }

    /// Checks the list or range without listing a range's values: a range's
    /// values ascend, so its first and last are its extremes.
    fn validate(&self, field: &str, max_len: usize) -> Result<(), PlanError> {
        match self {
            Steps::Range { start, stop, step } => {
                if !(start.is_finite() && stop.is_finite() && step.is_finite() && *step > 0.0) {
                    return Err(PlanError::new(
                        field,
                        format!(
                            "a range needs finite start/stop and step > 0, got {start}..{stop} step {step}"
                        ),
                    ));
                }
                if (stop - start) / step > max_len as f64 {
                    return Err(PlanError::new(field, format!("more than {max_len} values")));
                }
            }
            Steps::List(v) => {
                if v.len() > max_len {
                    return Err(PlanError::new(field, format!("more than {max_len} values")));
                }
                if let Some(v) = v.iter().find(|v| !v.is_finite()) {
                    return Err(PlanError::new(field, format!("not a finite number: {v}")));
                }
            }
        }
        if self.is_empty() {
            return Err(PlanError::new(field, "no values"));
        }
        Ok(())
    }

    /// The smallest and largest value (of a non-empty list).
    pub fn span(&self) -> (f64, f64) {
        match self {
            Steps::Range { start, .. } => (*start, self.value_at(self.len().saturating_sub(1))),
            Steps::List(v) => v
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                    (a.min(*x), b.max(*x))
                }),
        }
    }
}

/// The reflection zenith grid: fine steps within `fine_half_width_deg` of the
/// specular direction (θr = θi), coarse steps elsewhere, as in the paper
/// (1° near specular, 2° elsewhere, −90°..90°).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThetaRGrid {
    pub min_deg: f64,
    pub max_deg: f64,
    pub fine_step_deg: f64,
    pub coarse_step_deg: f64,
    pub fine_half_width_deg: f64,
}

impl ThetaRGrid {
    /// Even steps of `step_deg` from `min_deg` to `max_deg`, no finer region (the specular
    /// angle is still a point of the grid).
    pub fn even(min_deg: f64, max_deg: f64, step_deg: f64) -> ThetaRGrid {
        ThetaRGrid {
            min_deg,
            max_deg,
            fine_step_deg: step_deg,
            coarse_step_deg: step_deg,
            fine_half_width_deg: 0.0,
        }
    }

    /// The θr values for incidence `theta_i_deg`, ascending. The coarse grid
    /// is anchored at `min_deg`, the fine one at the specular angle.
    pub fn values(&self, theta_i_deg: f64) -> Vec<f64> {
        let key = crate::expand::key;
        let lo = theta_i_deg - self.fine_half_width_deg;
        let hi = theta_i_deg + self.fine_half_width_deg;
        let in_range = |v: f64| v >= self.min_deg - 1e-9 && v <= self.max_deg + 1e-9;
        let mut out: Vec<f64> = Steps::Range {
            start: self.min_deg,
            stop: self.max_deg,
            step: self.coarse_step_deg,
        }
        .values()
        .into_iter()
        .filter(|&v| v < lo - 1e-9 || v > hi + 1e-9)
        .collect();
        let n_fine = ((2.0 * self.fine_half_width_deg) / self.fine_step_deg + 1e-9).floor() as i64;
        out.extend(
            (0..=n_fine)
                .map(|i| lo + self.fine_step_deg * i as f64)
                .filter(|&v| in_range(v)),
        );
        out.sort_by(f64::total_cmp);
        out.dedup_by(|a, b| key(*a) == key(*b));
        out
    }

    fn validate(&self) -> Result<(), PlanError> {
        let f = [
            self.min_deg,
            self.max_deg,
            self.fine_step_deg,
            self.coarse_step_deg,
            self.fine_half_width_deg,
        ];
        if f.iter().any(|v| !v.is_finite()) {
            return Err(PlanError::new(
                "theta_r",
                "every field must be a finite number",
            ));
        }
        if !(-90.0..=90.0).contains(&self.min_deg)
            || !(-90.0..=90.0).contains(&self.max_deg)
            || self.min_deg > self.max_deg
        {
            return Err(PlanError::new(
                "theta_r",
                format!(
                    "need −90 ≤ min ≤ max ≤ 90, got {}..{}",
                    self.min_deg, self.max_deg
                ),
            ));
        }
        if self.fine_step_deg < MIN_STEP_DEG
            || self.coarse_step_deg < MIN_STEP_DEG
            || self.fine_half_width_deg < 0.0
        {
            return Err(PlanError::new(
                "theta_r",
                format!(
                    "steps must be ≥ {MIN_STEP_DEG}° and the fine half-width ≥ 0, got fine {}°, coarse {}°, half-width {}°",
                    self.fine_step_deg, self.coarse_step_deg, self.fine_half_width_deg
                ),
            ));
        }
        if (self.max_deg - self.min_deg) / self.coarse_step_deg > MAX_ANGLES as f64
            || self.fine_half_width_deg / self.fine_step_deg > MAX_ANGLES as f64
        {
            return Err(PlanError::new(
                "theta_r",
                format!("more than {MAX_ANGLES} angles"),
            ));
        }
        Ok(())
    }
}

/// The loop dimensions of a scan, named slowest first in [`ScanPlan::order`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Dim {
    Wavelength,
    ThetaI,
    PhiI,
    Polarization,
    ThetaR,
    /// The detector's azimuth offsets ([`PhiRGrid::offsets_deg`]); optional in
    /// [`ScanPlan::order`]: left out, it is the loop right inside θr.
    PhiR,
}

/// Out of the plane of incidence: the detector's azimuths, as offsets from
/// the forward half of the plane of incidence, and which θr go with them.
///
/// Each point's detector azimuth is φr = ((φi + 180°) mod 360°) + offset:
/// offset 0 is in plane (the only offset of a plan without `phi_r`), ±90°
/// perpendicular to it, ±180° the back-scatter half of the plane.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhiRGrid {
    /// φr − (φi + 180°) in degrees, each in [−180, 180].
    pub offsets_deg: Steps,
    /// Which θr go with each offset.
    #[serde(default)]
    pub arc: PhiRArc,
}

/// The θr that go with the azimuth offsets of a [`PhiRGrid`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PhiRArc {
    /// A θr × φr hemisphere at each θi: every θr of [`ScanPlan::theta_r`]
    /// (which must then be ≥ 0: the offsets give the other side) at every
    /// offset.
    #[default]
    Hemisphere,
    /// The cross-plane arc: the detector at the specular zenith θr = θi,
    /// swept in azimuth through the specular direction (offset 0);
    /// [`ScanPlan::theta_r`] is not used (still checked). Needs θi > 0.
    CrossPlane,
    /// The great circle through the specular direction perpendicular to the
    /// plane of incidence: the cross-plane scan of the scattering literature
    /// (Stover, *Optical Scattering*, 3rd ed., SPIE 2012, its out-of-plane
    /// scans; ASTM E2387), where [`CrossPlane`](PhiRArc::CrossPlane) is the
    /// cone of constant zenith. Each offset is then the arc angle α along that
    /// circle from the specular direction (α = 0 specular, ±90° the horizon
    /// perpendicular to the plane), not an azimuth; the detector's direction
    /// is [`great_circle_direction`]. Each |α| must be < 90° (θr < 90°);
    /// [`ScanPlan::theta_r`] is not used (still checked).
    GreatCircle,
}

/// The detector's direction at arc angle `alpha_deg` along the great circle
/// through the specular direction perpendicular to the plane of incidence
/// ([`PhiRArc::GreatCircle`]), at incidence `theta_i_deg`: `(θr, offset)` in
/// degrees, the offset from φi + 180° as [`PhiRGrid::offsets_deg`] means it
/// elsewhere (φr = ((φi + 180°) mod 360°) + offset).
///
/// In the incidence frame — x̂ the forward azimuth φi + 180°, ẑ the surface
/// normal, ŷ = ẑ × x̂ perpendicular to the plane of incidence — the specular
/// direction is s = (sin θi, 0, cos θi) and the great circle through s
/// perpendicular to the plane is s rotated about its normal n = s × ŷ =
/// (−cos θi, 0, sin θi) (Rodrigues' formula with n ⟂ s, ŷ = n × s):
///
/// d(α) = cos α · s + sin α · ŷ = (cos α sin θi, sin α, cos α cos θi),
///
/// so d · s = cos α (the arc angle from specular is |α|), d · n = 0 (on the
/// circle), and
///
/// θr = acos(d_z) = acos(cos α cos θi),
/// φr − (φi + 180°) = atan2(d_y, d_x) = atan2(sin α, cos α sin θi).
///
/// θr is not monotone along α: it is θi at α = 0 and grows with |α| on both
/// sides, reaching 90° at |α| = 90° (why |α| < 90° is required). At θi = 0
/// the circle is the plane perpendicular to the plane of incidence through
/// the normal: θr = |α|, offset ±90° (0 at α = 0).
pub fn great_circle_direction(theta_i_deg: f64, alpha_deg: f64) -> (f64, f64) {
    let (t, a) = (theta_i_deg.to_radians(), alpha_deg.to_radians());
    let theta_r = (a.cos() * t.cos()).clamp(-1.0, 1.0).acos().to_degrees();
    let offset = a.sin().atan2(a.cos() * t.sin()).to_degrees();
    (theta_r, offset)
}

/// What to measure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScanPlan {
    #[serde(default)]
    pub name: String,
    /// The sample's id, e.g. `4#`.
    pub sample: String,
    pub wavelengths_nm: Steps,
    pub theta_i_deg: Steps,
    pub theta_r: ThetaRGrid,
    /// Incident azimuths; without [`ScanPlan::phi_r`] the detector sits in
    /// plane at φr = φi + 180°.
    #[serde(default = "default_phi")]
    pub phi_i_deg: Steps,
    /// Out of plane: the detector's azimuth grid. Absent (every plan written
    /// before it): in plane.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phi_r: Option<PhiRGrid>,
    pub polarizations: Vec<Polarization>,
    /// Loop order, slowest first; every [`Dim`] exactly once, θr after θi
    /// (its fine region follows the specular angle), [`Dim::PhiR`] optional
    /// (see [`ScanPlan::loop_order`]).
    #[serde(default = "default_order")]
    pub order: Vec<Dim>,
    pub integration_ms: f64,
    #[serde(default = "one")]
    pub averages: u32,
    #[serde(default = "one")]
    pub repeats: u32,
}

fn default_phi() -> Steps {
    Steps::List(vec![0.0])
}
fn default_order() -> Vec<Dim> {
    vec![
        Dim::ThetaI,
        Dim::PhiI,
        Dim::ThetaR,
        Dim::Polarization,
        Dim::Wavelength,
    ]
}
fn one() -> u32 {
    1
}

/// An f64 ordered by `total_cmp`, for ordered sets of wavelengths.
#[derive(Clone, Copy, Debug)]
struct OrdF64(f64);

impl PartialEq for OrdF64 {
    fn eq(&self, o: &Self) -> bool {
        self.0.total_cmp(&o.0).is_eq()
    }
}
impl Eq for OrdF64 {}
impl PartialOrd for OrdF64 {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for OrdF64 {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&o.0)
    }
}

/// What an instrument can do, as far as a plan is concerned (from its
/// profile): soft limits `(min, max)` of θi, φi, θr, φr in degrees, the
/// wavelength range, the detector's integration times and most averages.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanLimits {
    pub axes: [(f64, f64); 4],
    pub wavelength_nm: (f64, f64),
    pub integration_ms: (f64, f64),
    pub averages_max: u32,
}

impl Default for PlanLimits {
    /// No limits.
    fn default() -> Self {
        let all = (f64::NEG_INFINITY, f64::INFINITY);
        PlanLimits {
            axes: [all; 4],
            wavelength_nm: all,
            integration_ms: all,
            averages_max: u32::MAX,
        }
    }
}

/// One point of an expanded plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanPoint {
    pub seq: u64,
    pub theta_i_deg: f64,
    pub phi_i_deg: f64,
    pub theta_r_deg: f64,
    pub phi_r_deg: f64,
    pub lambda_nm: f64,
    pub polarization: Polarization,
    pub repeat: u32,
}

/// An invalid plan: which field and what is wrong.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlanError {
    pub field: String,
    pub message: String,
}

impl PlanError {
    fn new(field: &str, message: impl Into<String>) -> PlanError {
        PlanError {
            field: field.to_string(),
            message: message.into(),
        }
    }
}

impl std::fmt::Display for PlanError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "plan field \"{}\": {}", self.field, self.message)
    }
}

impl std::error::Error for PlanError {}

/// The instrument's speeds and fixed costs, for the duration estimate
/// ([`ScanPlan::estimate_s`]). The bridge builds it from the instrument
/// profile's `[timing]` table and its devices' `settle_ms`
/// (`specula_instrument::Profile::timing`); the last run's measured time per
/// point corrects `point_overhead_s`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Goniometer speed; axes move one after another.
    pub axis_deg_per_s: f64,
    /// Each axis's own speed (θi, φi, θr, φr), degrees per second: the profile's
    /// `speed_deg_per_s`; 0 (and the default): `axis_deg_per_s`.
    #[serde(default)]
    pub axis_speeds_deg_per_s: [f64; 4],
    /// Fixed cost of each axis move besides the motion: the commands'
    /// round trips and the wait after it (`settle_ms`).
    pub settle_s: f64,
    /// Fixed cost of a wavelength change besides the slew.
    pub wavelength_change_s: f64,
    /// Time to change the analyzer.
    pub analyzer_change_s: f64,
    /// Fixed cost of one detector read besides integration.
    pub read_overhead_s: f64,
    /// Wavelength selector slew speed; 0: a change costs
    /// `wavelength_change_s` whatever its size.
    #[serde(default)]
    pub wavelength_nm_per_s: f64,
    /// Time to open or close the shutter (around each reference).
    #[serde(default)]
    pub shutter_s: f64,
    /// Fixed cost of every point besides its moves, changes and read:
    /// storing it (fsync) and whatever the model misses.
    #[serde(default)]
    pub point_overhead_s: f64,
    /// A reading takes integration time × averages × this: 1 for a real
    /// detector, 1/N for the simulator at `--sim-fast N`.
    #[serde(default = "unit")]
    pub integration_scale: f64,
}

fn unit() -> f64 {
    1.0
}

impl Default for Timing {
    /// The built-in profile's: the simulator in real time (20°/s,
    /// 1000 nm/s, instant analyzer and shutter, about 1 ms per command).
    fn default() -> Self {
        Timing {
            axis_deg_per_s: 20.0,
            axis_speeds_deg_per_s: [0.0; 4],
            settle_s: 0.003,
            wavelength_change_s: 0.003,
            analyzer_change_s: 0.002,
            read_overhead_s: 0.001,
            wavelength_nm_per_s: 1000.0,
            shutter_s: 0.002,
            point_overhead_s: 0.005,
            integration_scale: 1.0,
        }
    }
}

impl Timing {
    pub(crate) fn read_s(&self, plan: &ScanPlan) -> f64 {
        plan.integration_ms / 1000.0 * f64::from(plan.averages) * self.integration_scale
            + self.read_overhead_s
    }

    /// Axis `i`'s speed (0–3: θi, φi, θr, φr), degrees per second: its own, or
    /// `axis_deg_per_s`.
    pub fn axis_speed(&self, i: usize) -> f64 {
        match self.axis_speeds_deg_per_s.get(i) {
            Some(&v) if v > 0.0 && v.is_finite() => v,
            _ => self.axis_deg_per_s,
        }
    }

    /// Seconds to move the axes (θi, φi, θr, φr) from `from` to `to`, one
    /// after another, each that moves at its speed with its settling.
    pub fn moves_s(&self, from: [f64; 4], to: [f64; 4]) -> f64 {
        from.iter()
            .zip(to)
            .enumerate()
            .filter(|(_, (a, b))| **a != *b)
            .map(|(i, (a, b))| (b - a).abs() / self.axis_speed(i) + self.settle_s)
            .sum()
    }

    pub(crate) fn wavelength_s(&self, from_nm: Option<f64>, to_nm: f64) -> f64 {
        let slew = match from_nm {
            Some(f) if self.wavelength_nm_per_s > 0.0 => {
                (to_nm - f).abs() / self.wavelength_nm_per_s
            }
            _ => 0.0,
        };
        slew + self.wavelength_change_s
    }
}

/// Where the instrument is between two points: axes (θi, φi, θr, φr), λ
/// and analyzer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Setting {
    pub(crate) axes: [f64; 4],
    pub(crate) lambda_nm: Option<f64>,
    pub(crate) polarization: Option<Polarization>,
}

impl Setting {
    fn of(p: &PlanPoint) -> Setting {
        Setting {
            axes: [p.theta_i_deg, p.phi_i_deg, p.theta_r_deg, p.phi_r_deg],
            lambda_nm: Some(p.lambda_nm),
            polarization: Some(p.polarization),
        }
    }

    /// Seconds to go from `self` to point `p` and measure it, as the
    /// bridge's run loop does: each axis that differs moves on its own, then
    /// λ, then the analyzer, then one read.
    fn step_s(&self, plan: &ScanPlan, timing: &Timing, p: &PlanPoint) -> f64 {
        let to = Setting::of(p);
        let mut t = timing.moves_s(self.axes, to.axes);
        if self.lambda_nm != to.lambda_nm {
            t += timing.wavelength_s(self.lambda_nm, p.lambda_nm);
        }
        if self.polarization != to.polarization {
            t += timing.analyzer_change_s;
        }
        t + timing.read_s(plan) + timing.point_overhead_s
    }
}

/// The finest θr step accepted, in degrees: finer than any goniometer
/// resolves, and coarse enough that two grid angles never share the grid's
/// micro-degree key (what keeps the closed-form count exact).
pub const MIN_STEP_DEG: f64 = 1e-4;

/// The most θr angles of the coarse grid, and of the fine one per half
/// width; the most θi and φi values.
pub const MAX_ANGLES: usize = 100_000;

/// The most wavelengths.
pub const MAX_WAVELENGTHS: usize = 1_000_000;

/// The most detector directions of a great circle ([`PhiRArc::GreatCircle`]):
/// θi values × φi values × offsets, the positions its estimate sums the θr and
/// φr moves over (a great circle at 0.1° over ±89.9° is 1 799 per incidence).
pub const MAX_ARC_DIRECTIONS: u64 = 1_000_000;

/// Plans with more points than this are refused (a typo guard: the paper's
/// full grid has about 0.7 million per sample).
pub const MAX_PLAN_POINTS: u64 = 50_000_000;

impl ScanPlan {
    /// The paper's full grid for one sample: λ 1200–2400 nm step 5, θi 5–75°
    /// step 5, θr −90..90° with 1° steps within ±10° of specular and 2°
    /// elsewhere, s and p.
    pub fn paper_full_grid(sample: &str) -> ScanPlan {
        ScanPlan {
            name: format!("paper full grid, {sample}"),
            sample: sample.to_string(),
            wavelengths_nm: Steps::Range {
                start: 1200.0,
                stop: 2400.0,
                step: 5.0,
            },
            theta_i_deg: Steps::Range {
                start: 5.0,
                stop: 75.0,
                step: 5.0,
            },
            theta_r: ThetaRGrid {
                min_deg: -90.0,
                max_deg: 90.0,
                fine_step_deg: 1.0,
                coarse_step_deg: 2.0,
                fine_half_width_deg: 10.0,
            },
            phi_i_deg: default_phi(),
            phi_r: None,
            polarizations: vec![Polarization::S, Polarization::P],
            order: default_order(),
            integration_ms: 100.0,
            averages: 1,
            repeats: 1,
        }
    }

    /// A quick in-plane survey at 1550 nm, θi = 30°, θr 0..88°.
    pub fn quick_survey_1550(sample: &str) -> ScanPlan {
        ScanPlan {
            name: format!("quick 1550 nm survey, {sample}"),
            sample: sample.to_string(),
            wavelengths_nm: Steps::List(vec![1550.0]),
            theta_i_deg: Steps::List(vec![30.0]),
            theta_r: ThetaRGrid {
                min_deg: 0.0,
                max_deg: 88.0,
                fine_step_deg: 1.0,
                coarse_step_deg: 2.0,
                fine_half_width_deg: 10.0,
            },
            phi_i_deg: default_phi(),
            phi_r: None,
            polarizations: vec![Polarization::S, Polarization::P],
            order: default_order(),
            integration_ms: 50.0,
            averages: 1,
            repeats: 1,
        }
    }

    /// A quick hemisphere at 1550 nm, θi = 30°: θr 0..80° step 10° at every
    /// azimuth offset −180..150° step 30°, s and p (216 points).
    pub fn hemisphere_1550(sample: &str) -> ScanPlan {
        ScanPlan {
            name: format!("hemisphere 1550 nm, {sample}"),
            theta_r: ThetaRGrid::even(0.0, 80.0, 10.0),
            phi_r: Some(PhiRGrid {
                offsets_deg: Steps::Range {
                    start: -180.0,
                    stop: 150.0,
                    step: 30.0,
                },
                arc: PhiRArc::Hemisphere,
            }),
            ..ScanPlan::quick_survey_1550(sample)
        }
    }

    /// The cross-plane arc at 1550 nm, θi = 30°: the detector at θr = 30°,
    /// azimuth offsets −60..60° step 5° through the specular direction, s and
    /// p (50 points).
    pub fn cross_plane_1550(sample: &str) -> ScanPlan {
        ScanPlan {
            name: format!("cross-plane arc 1550 nm, {sample}"),
            phi_r: Some(PhiRGrid {
                offsets_deg: Steps::Range {
                    start: -60.0,
                    stop: 60.0,
                    step: 5.0,
                },
                arc: PhiRArc::CrossPlane,
            }),
            ..ScanPlan::quick_survey_1550(sample)
        }
    }

    /// The great circle through the specular direction perpendicular to the
    /// plane of incidence at 1550 nm, θi = 30° ([`PhiRArc::GreatCircle`]): arc
    /// angles α −60..60° step 5° from the specular direction (θr 30°…64.3°,
    /// φr 106.1°…253.9°), s and p (50 points).
    pub fn great_circle_1550(sample: &str) -> ScanPlan {
        ScanPlan {
            name: format!("great circle 1550 nm, {sample}"),
            phi_r: Some(PhiRGrid {
                offsets_deg: Steps::Range {
                    start: -60.0,
                    stop: 60.0,
                    step: 5.0,
                },
                arc: PhiRArc::GreatCircle,
            }),
            ..ScanPlan::quick_survey_1550(sample)
        }
    }

    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<(), PlanError> {
        if self.sample.trim().is_empty() {
            return Err(PlanError::new("sample", "empty"));
        }
        self.wavelengths_nm
            .validate("wavelengths_nm", MAX_WAVELENGTHS)?;
        let (l_min, _) = self.wavelengths_nm.span();
        if l_min <= 0.0 {
            return Err(PlanError::new(
                "wavelengths_nm",
                format!("must be > 0 nm, got {l_min}"),
            ));
        }
        self.theta_i_deg.validate("theta_i_deg", MAX_ANGLES)?;
        let (t_min, t_max) = self.theta_i_deg.span();
        if let Some(v) = [t_min, t_max]
            .into_iter()
            .find(|v| !(0.0..90.0).contains(v))
        {
            return Err(PlanError::new(
                "theta_i_deg",
                format!("must be in [0, 90), got {v}"),
            ));
        }
        self.phi_i_deg.validate("phi_i_deg", MAX_ANGLES)?;
        self.theta_r.validate()?;
        if let Some(g) = &self.phi_r {
            g.offsets_deg.validate("phi_r.offsets_deg", MAX_ANGLES)?;
            let (o_min, o_max) = g.offsets_deg.span();
            if let Some(v) = [o_min, o_max]
                .into_iter()
                .find(|v| !(-180.0..=180.0).contains(v))
            {
                return Err(PlanError::new(
                    "phi_r.offsets_deg",
                    format!("each offset from φi + 180° must be in [−180, 180], got {v}"),
                ));
            }
            match g.arc {
                PhiRArc::Hemisphere if self.theta_r.min_deg < 0.0 => {
                    return Err(PlanError::new(
                        "theta_r",
                        format!(
                            "a hemisphere (phi_r) needs θr ≥ 0, got min {}: the azimuth offsets reach the other side",
                            self.theta_r.min_deg
                        ),
                    ));
                }
                PhiRArc::CrossPlane if t_min <= 0.0 => {
                    return Err(PlanError::new(
                        "theta_i_deg",
                        format!(
                            "the cross-plane arc (θr = θi) needs θi > 0, got {t_min}: at normal incidence it is one direction"
                        ),
                    ));
                }
                PhiRArc::GreatCircle => {
                    if let Some(v) = [o_min, o_max].into_iter().find(|v| v.abs() >= 90.0) {
                        return Err(PlanError::new(
                            "phi_r.offsets_deg",
                            format!(
                                "on the great circle each offset is the arc angle α from the specular direction and must be in (−90°, 90°): at |α| = 90° the detector reaches the horizon (θr = acos(cos α cos θi) = 90°), got {v}"
                            ),
                        ));
                    }
                    let n = self
                        .theta_i_deg
                        .len()
                        .saturating_mul(self.phi_i_deg.len())
                        .saturating_mul(g.offsets_deg.len());
                    if n > MAX_ARC_DIRECTIONS {
                        return Err(PlanError::new(
                            "phi_r.offsets_deg",
                            format!(
                                "θi values × φi values × offsets is {n} detector directions on the great circle; the limit is {MAX_ARC_DIRECTIONS}"
                            ),
                        ));
                    }
                }
                _ => {}
            }
        }
        if self.polarizations.is_empty() {
            return Err(PlanError::new("polarizations", "no values"));
        }
        let mut seen = Vec::new();
        for d in &self.order {
            if seen.contains(d) {
                return Err(PlanError::new("order", format!("{d:?} twice")));
            }
            seen.push(*d);
        }
        if seen.len() != 5 + usize::from(seen.contains(&Dim::PhiR)) {
            return Err(PlanError::new(
                "order",
                "must name wavelength, theta_i, phi_i, polarization and theta_r once each (and phi_r at most once)",
            ));
        }
        let pos = |d| seen.iter().position(|x| *x == d);
        if pos(Dim::ThetaR) < pos(Dim::ThetaI) {
            return Err(PlanError::new("order", "theta_r must come after theta_i"));
        }
        if !(self.integration_ms.is_finite() && self.integration_ms > 0.0) {
            return Err(PlanError::new(
                "integration_ms",
                format!("must be > 0, got {}", self.integration_ms),
            ));
        }
        if self.averages == 0 {
            return Err(PlanError::new("averages", "must be ≥ 1"));
        }
        if self.repeats == 0 {
            return Err(PlanError::new("repeats", "must be ≥ 1"));
        }
        if self.polarizations.len() > 3 {
            return Err(PlanError::new(
                "polarizations",
                "more than 3 values (s, p, unpolarized)",
            ));
        }
        let n = self.count();
        if n > MAX_PLAN_POINTS {
            let shown = if n == u64::MAX {
                format!("more than {}", u64::MAX - 1)
            } else {
                n.to_string()
            };
            return Err(PlanError::new(
                "plan",
                format!("{shown} points; the limit is {MAX_PLAN_POINTS}"),
            ));
        }
        if n == 0 {
            return Err(PlanError::new(
                "theta_r",
                "no θr angle for any θi: the fine window and the range [min, max] leave nothing",
            ));
        }
        Ok(())
    }

    /// Checks a valid plan against what the instrument can do (its soft
    /// limits, including 0° on every axis for the reference, its wavelength
    /// range, integration times and averages), without expanding it; the
    /// error names the field.
    pub fn check_limits(&self, limits: &PlanLimits) -> Result<(), PlanError> {
        let Some(extent) = crate::expand::extent(self) else {
            return Ok(());
        };
        // In plane φr follows φi; out of plane it is the azimuth grid's.
        let phi_r = if self.phi_r.is_some() {
            "phi_r"
        } else {
            "phi_i_deg"
        };
        let names = ["theta_i_deg", "phi_i_deg", "theta_r", phi_r];
        for (i, axis) in crate::Axis::ALL.into_iter().enumerate() {
            let (lo, hi) = (extent[i].0.min(0.0), extent[i].1.max(0.0));
            let (min, max) = limits.axes[i];
            if lo < min - 1e-9 || hi > max + 1e-9 {
                return Err(PlanError::new(
                    names[i],
                    format!(
                        "the plan moves {axis} over [{lo}°, {hi}°] (including 0° for the reference), outside its soft limits [{min}°, {max}°]"
                    ),
                ));
            }
        }
        let (l_min, l_max) = self.wavelengths_nm.span();
        let (w_min, w_max) = limits.wavelength_nm;
        if l_min < w_min || l_max > w_max {
            let v = if l_min < w_min { l_min } else { l_max };
            return Err(PlanError::new(
                "wavelengths_nm",
                format!("{v} nm is outside the instrument's range [{w_min}, {w_max}] nm"),
            ));
        }
        let (i_min, i_max) = limits.integration_ms;
        if !(i_min..=i_max).contains(&self.integration_ms) {
            return Err(PlanError::new(
                "integration_ms",
                format!(
                    "{} ms is outside the detector's range [{i_min}, {i_max}] ms",
                    self.integration_ms
                ),
            ));
        }
        if self.averages > limits.averages_max {
            return Err(PlanError::new(
                "averages",
                format!(
                    "{} is more than the detector's {}",
                    self.averages, limits.averages_max
                ),
            ));
        }
        Ok(())
    }

    /// The loop order as the plan is run, slowest first, all six [`Dim`]s:
    /// [`ScanPlan::order`], with [`Dim::PhiR`] right after [`Dim::ThetaR`]
    /// when it does not name it (in plane it has one value and changes
    /// nothing).
    pub fn loop_order(&self) -> Vec<Dim> {
        let mut order = self.order.clone();
        if !order.contains(&Dim::PhiR) {
            let at = order
                .iter()
                .position(|d| *d == Dim::ThetaR)
                .map_or(order.len(), |k| k + 1);
            order.insert(at, Dim::PhiR);
        }
        order
    }

    /// The detector's azimuth offsets from φi + 180° (in plane: `[0]`).
    pub fn phi_r_offsets(&self) -> Steps {
        match &self.phi_r {
            Some(g) => g.offsets_deg.clone(),
            None => Steps::List(vec![0.0]),
        }
    }

    /// Whether the plan's θr level is one angle per θi instead of the θr
    /// grid: the cross-plane arc (θr = θi at every offset) and the great
    /// circle (θr from θi and the offset, [`great_circle_direction`]).
    pub(crate) fn cross_plane(&self) -> bool {
        self.phi_r
            .as_ref()
            .is_some_and(|g| matches!(g.arc, PhiRArc::CrossPlane | PhiRArc::GreatCircle))
    }

    /// Whether the plan is the great circle ([`PhiRArc::GreatCircle`]).
    pub(crate) fn great_circle(&self) -> bool {
        self.phi_r
            .as_ref()
            .is_some_and(|g| g.arc == PhiRArc::GreatCircle)
    }

    /// The θr angles measured at incidence `theta_i_deg`, ascending: the θr
    /// grid's ([`ThetaRGrid::values`]), or θi alone on the cross-plane arc
    /// (and on the great circle, where it stands for the one θr level whose
    /// angle each offset sets: [`great_circle_direction`]).
    pub fn theta_r_values(&self, theta_i_deg: f64) -> Vec<f64> {
        if self.cross_plane() {
            vec![theta_i_deg]
        } else {
            self.theta_r.values(theta_i_deg)
        }
    }

    /// [`ScanPlan::theta_r_values`] without listing them ([`ThetaRGrid::run`]).
    pub fn theta_r_run(&self, theta_i_deg: f64) -> Option<ThetaRRun> {
        if self.cross_plane() {
            Some(ThetaRRun {
                len: 1,
                first: theta_i_deg,
                last: theta_i_deg,
            })
        } else {
            self.theta_r.run(theta_i_deg)
        }
    }

    /// The points from `seq` on, one at a time, in measurement order (see
    /// [`PlanIter`]): memory independent of the plan's size, and no walk
    /// over the points before `seq`.
    pub fn iter_from(&self, seq: u64) -> PlanIter<'_> {
        PlanIter::new(self, seq)
    }

    /// Each axis's range over the plan's points, `[min, max]` for (θi, φi,
    /// θr, φr), without expanding it; `None` for a plan without points. For
    /// a plan that validates ([`ScanPlan::validate`]): on the great circle
    /// the θr extremes are taken where θr grows with θi, i.e. θi < 90°.
    pub fn extent(&self) -> Option<[(f64, f64); 4]> {
        crate::expand::extent(self)
    }

    /// The number of points, without expanding the plan (in O(values of
    /// each axis); saturates at `u64::MAX`).
    pub fn count(&self) -> u64 {
        crate::expand::count(self)
    }

    /// Every point in measurement order, numbered by `seq` from 0. Repeats
    /// are the innermost loop. (A list: for small plans and tests; a scan
    /// walks [`ScanPlan::iter_from`].)
    pub fn points(&self) -> Vec<PlanPoint> {
        self.iter_from(0).collect()
    }

    /// Calls `f` with every point in measurement order, without building the
    /// list.
    pub fn for_each_point(&self, f: impl FnMut(PlanPoint)) {
        self.iter_from(0).for_each(f);
    }

    /// Estimated duration in seconds of the points from `from_seq` on; from
    /// 0, with the reference and dark readings per wavelength and analyzer
    /// first (at the reference position, all axes at 0°: the move there from
    /// where the instrument is is [`Timing::moves_s`]), and the move from
    /// there to the first point. From a later point (a resume), the
    /// instrument is taken to be at the point before it.
    ///
    /// From 0 it is computed in closed form (O(values of each axis)); from a
    /// later point it walks the points from there.
    pub fn estimate_s(&self, timing: &Timing, from_seq: u64) -> f64 {
        if from_seq == 0 {
            return self.references_s(timing)
                + crate::expand::points_duration_s(self, timing, self.reference_end());
        }
        self.points_s(timing, from_seq, u64::MAX)
    }

    /// Estimated seconds of the points with `from_seq <= seq < to_seq`, each
    /// with the move into it from the point before (point 0: from the
    /// reference position, after the references); no references. Walks
    /// those points (O(to_seq − from_seq)).
    pub fn points_s(&self, timing: &Timing, from_seq: u64, to_seq: u64) -> f64 {
        let mut at = match from_seq.checked_sub(1) {
            None => self.reference_end(),
            Some(prev) => match self.iter_from(prev).next() {
                Some(p) => Setting::of(&p),
                None => return 0.0,
            },
        };
        let mut total = 0.0;
        for p in self.iter_from(from_seq) {
            if p.seq >= to_seq {
                break;
            }
            total += at.step_s(self, timing, &p);
            at = Setting::of(&p);
        }
        total
    }

    /// The (λ, analyzer) pairs the references are measured at, λ-major, as
    /// the bridge measures them.
    pub fn reference_pairs(&self) -> Vec<(f64, Polarization)> {
        // Per analyzer, the wavelengths taken so far, ordered, so that a
        // wavelength is compared with its neighbours only (O(n log n), not
        // O(n²) for a million wavelengths).
        let mut taken: Vec<std::collections::BTreeSet<OrdF64>> =
            vec![Default::default(); self.polarizations.len()];
        let mut out: Vec<(f64, Polarization)> = Vec::new();
        for l in self.wavelengths_nm.iter() {
            let same = |l2: &OrdF64| (l2.0 - l).abs() <= 1e-9 * l.abs().max(1.0);
            for (k, &p) in self.polarizations.iter().enumerate() {
                let first = self.polarizations.iter().position(|q| *q == p).unwrap_or(k);
                let set = &mut taken[first];
                let below = set.range(..=OrdF64(l)).next_back().is_some_and(same);
                let above = set.range(OrdF64(l)..).next().is_some_and(same);
                if !below && !above {
                    set.insert(OrdF64(l));
                    out.push((l, p));
                }
            }
        }
        out
    }

    /// Seconds of the references: per (λ, analyzer) pair, the changes, the
    /// shutter opened, L_o read `repeats` times, shutter closed, L_dark read
    /// `repeats` times; then the shutter opened for the points.
    fn references_s(&self, timing: &Timing) -> f64 {
        let mut lambda = None;
        let mut pol = None;
        let mut total = timing.shutter_s;
        for (l, p) in self.reference_pairs() {
            if lambda != Some(l) {
                total += timing.wavelength_s(lambda, l);
                lambda = Some(l);
            }
            if pol != Some(p) {
                total += timing.analyzer_change_s;
                pol = Some(p);
            }
            // L_o and L_dark are each read `repeats` times (their Type A uncertainty).
            let reads = f64::from(self.repeats.max(1));
            total += 2.0 * (timing.shutter_s + reads * timing.read_s(self));
        }
        total
    }

    /// Where the references leave the instrument: every axis at 0°, the last
    /// pair's λ and analyzer.
    fn reference_end(&self) -> Setting {
        let last = self.reference_pairs().last().copied();
        Setting {
            axes: [0.0; 4],
            lambda_nm: last.map(|(l, _)| l),
            polarization: last.map(|(_, p)| p),
        }
    }
}
