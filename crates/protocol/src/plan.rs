//! Scan plans: what to measure, in which order, and how long it takes.
//!
//! A plan is plain data the page builds in a form and the bridge runs. Both
//! sides expand it with [`ScanPlan::points`], so the page shows the same point
//! count and duration estimate that the bridge will use, and `seq` numbers
//! mean the same thing everywhere.

use crate::Polarization;
use serde::{Deserialize, Serialize};

/// A list of values, given either explicitly or as an inclusive range.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Steps {
    List(Vec<f64>),
    Range { start: f64, stop: f64, step: f64 },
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

    fn validate(&self, field: &str, max_len: usize) -> Result<(), PlanError> {
        if let Steps::Range { start, stop, step } = self {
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
        let values = self.values();
        if values.is_empty() {
            return Err(PlanError::new(field, "no values"));
        }
        if let Some(v) = values.iter().find(|v| !v.is_finite()) {
            return Err(PlanError::new(field, format!("not a finite number: {v}")));
        }
        Ok(())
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
    /// The θr values for incidence `theta_i_deg`, ascending. The coarse grid
    /// is anchored at `min_deg`, the fine one at the specular angle.
    pub fn values(&self, theta_i_deg: f64) -> Vec<f64> {
        let key = |v: f64| (v * 1e6).round() as i64;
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
        if self.fine_step_deg <= 0.0
            || self.coarse_step_deg <= 0.0
            || self.fine_half_width_deg < 0.0
        {
            return Err(PlanError::new(
                "theta_r",
                "steps must be > 0 and the fine half-width ≥ 0",
            ));
        }
        if (self.max_deg - self.min_deg) / self.coarse_step_deg > 100_000.0
            || self.fine_half_width_deg / self.fine_step_deg > 100_000.0
        {
            return Err(PlanError::new("theta_r", "more than 100000 angles"));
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
    /// Incident azimuths; the detector sits in plane at φr = φi + 180°.
    #[serde(default = "default_phi")]
    pub phi_i_deg: Steps,
    pub polarizations: Vec<Polarization>,
    /// Loop order, slowest first; every [`Dim`] exactly once, θr after θi
    /// (its fine region follows the specular angle).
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

/// The value lists of a plan, computed once per expansion.
struct Axes {
    lambdas: Vec<f64>,
    theta_is: Vec<f64>,
    phis: Vec<f64>,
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
    fn read_s(&self, plan: &ScanPlan) -> f64 {
        plan.integration_ms / 1000.0 * f64::from(plan.averages) * self.integration_scale
            + self.read_overhead_s
    }

    /// Seconds to move the axes (θi, φi, θr, φr) from `from` to `to`, one
    /// after another, each that moves with its settling.
    pub fn moves_s(&self, from: [f64; 4], to: [f64; 4]) -> f64 {
        from.iter()
            .zip(to)
            .filter(|(a, b)| **a != *b)
            .map(|(a, b)| (b - a).abs() / self.axis_deg_per_s + self.settle_s)
            .sum()
    }

    fn wavelength_s(&self, from_nm: Option<f64>, to_nm: f64) -> f64 {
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
struct Setting {
    axes: [f64; 4],
    lambda_nm: Option<f64>,
    polarization: Option<Polarization>,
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
            polarizations: vec![Polarization::S, Polarization::P],
            order: default_order(),
            integration_ms: 50.0,
            averages: 1,
            repeats: 1,
        }
    }

    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<(), PlanError> {
        if self.sample.trim().is_empty() {
            return Err(PlanError::new("sample", "empty"));
        }
        self.wavelengths_nm.validate("wavelengths_nm", 1_000_000)?;
        if let Some(v) = self.wavelengths_nm.values().into_iter().find(|v| *v <= 0.0) {
            return Err(PlanError::new(
                "wavelengths_nm",
                format!("must be > 0 nm, got {v}"),
            ));
        }
        self.theta_i_deg.validate("theta_i_deg", 100_000)?;
        if let Some(v) = self
            .theta_i_deg
            .values()
            .into_iter()
            .find(|v| !(0.0..90.0).contains(v))
        {
            return Err(PlanError::new(
                "theta_i_deg",
                format!("must be in [0, 90), got {v}"),
            ));
        }
        self.phi_i_deg.validate("phi_i_deg", 100_000)?;
        self.theta_r.validate()?;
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
        if seen.len() != 5 {
            return Err(PlanError::new(
                "order",
                "must name wavelength, theta_i, phi_i, polarization and theta_r once each",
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
        let n = self.count();
        if n > MAX_PLAN_POINTS {
            return Err(PlanError::new(
                "plan",
                format!("{n} points; the limit is {MAX_PLAN_POINTS}"),
            ));
        }
        Ok(())
    }

    /// The number of points, without expanding the plan.
    pub fn count(&self) -> u64 {
        let n_theta_r: u64 = self
            .theta_i_deg
            .values()
            .iter()
            .map(|&ti| self.theta_r.values(ti).len() as u64)
            .sum();
        n_theta_r
            * self.wavelengths_nm.values().len() as u64
            * self.phi_i_deg.values().len() as u64
            * self.polarizations.len() as u64
            * u64::from(self.repeats)
    }

    /// Every point in measurement order, numbered by `seq` from 0. Repeats
    /// are the innermost loop.
    pub fn points(&self) -> Vec<PlanPoint> {
        let mut out = Vec::new();
        self.for_each_point(|p| out.push(p));
        out
    }

    /// Calls `f` with every point in measurement order, without building the
    /// list (the paper's grid has ~10⁶ points; the page estimates it live).
    pub fn for_each_point(&self, mut f: impl FnMut(PlanPoint)) {
        let axes = Axes {
            lambdas: self.wavelengths_nm.values(),
            theta_is: self.theta_i_deg.values(),
            phis: self.phi_i_deg.values(),
        };
        let mut current = PlanPoint {
            seq: 0,
            theta_i_deg: 0.0,
            phi_i_deg: 0.0,
            theta_r_deg: 0.0,
            phi_r_deg: 180.0,
            lambda_nm: 0.0,
            polarization: Polarization::Unpolarized,
            repeat: 0,
        };
        let mut seq = 0;
        self.expand(0, &axes, &mut current, &mut seq, &mut f);
    }

    fn expand(
        &self,
        level: usize,
        axes: &Axes,
        p: &mut PlanPoint,
        seq: &mut u64,
        f: &mut dyn FnMut(PlanPoint),
    ) {
        let Some(dim) = self.order.get(level) else {
            for repeat in 0..self.repeats {
                f(PlanPoint {
                    seq: *seq,
                    repeat,
                    ..*p
                });
                *seq += 1;
            }
            return;
        };
        match dim {
            Dim::Wavelength => {
                for &l in &axes.lambdas {
                    p.lambda_nm = l;
                    self.expand(level + 1, axes, p, seq, f);
                }
            }
            Dim::ThetaI => {
                for &t in &axes.theta_is {
                    p.theta_i_deg = t;
                    self.expand(level + 1, axes, p, seq, f);
                }
            }
            Dim::PhiI => {
                for &phi in &axes.phis {
                    p.phi_i_deg = phi;
                    p.phi_r_deg = (phi + 180.0).rem_euclid(360.0);
                    self.expand(level + 1, axes, p, seq, f);
                }
            }
            Dim::Polarization => {
                for &pol in &self.polarizations {
                    p.polarization = pol;
                    self.expand(level + 1, axes, p, seq, f);
                }
            }
            Dim::ThetaR => {
                for t in self.theta_r.values(p.theta_i_deg) {
                    p.theta_r_deg = t;
                    self.expand(level + 1, axes, p, seq, f);
                }
            }
        }
    }

    /// Estimated duration in seconds of the points from `from_seq` on; from
    /// 0, with the reference and dark readings per wavelength and analyzer
    /// first (at the reference position, all axes at 0°: the move there from
    /// where the instrument is is [`Timing::moves_s`]), and the move from
    /// there to the first point. From a later point (a resume), the
    /// instrument is taken to be at the point before it.
    pub fn estimate_s(&self, timing: &Timing, from_seq: u64) -> f64 {
        let refs = if from_seq == 0 {
            self.references_s(timing)
        } else {
            0.0
        };
        refs + self.points_s(timing, from_seq, u64::MAX)
    }

    /// Estimated seconds of the points with `from_seq <= seq < to_seq`, each
    /// with the move into it from the point before (point 0: from the
    /// reference position, after the references); no references.
    pub fn points_s(&self, timing: &Timing, from_seq: u64, to_seq: u64) -> f64 {
        let mut at = self.reference_end();
        let mut total = 0.0;
        self.for_each_point(|p| {
            if p.seq >= from_seq && p.seq < to_seq {
                total += at.step_s(self, timing, &p);
            }
            at = Setting::of(&p);
        });
        total
    }

    /// The (λ, analyzer) pairs the references are measured at, λ-major, as
    /// the bridge measures them.
    pub fn reference_pairs(&self) -> Vec<(f64, Polarization)> {
        let mut out: Vec<(f64, Polarization)> = Vec::new();
        for l in self.wavelengths_nm.values() {
            for &p in &self.polarizations {
                let same = |(l2, p2): &(f64, Polarization)| {
                    (l2 - l).abs() <= 1e-9 * l.abs().max(1.0) && *p2 == p
                };
                if !out.iter().any(same) {
                    out.push((l, p));
                }
            }
        }
        out
    }

    /// Seconds of the references: per (λ, analyzer) pair, the changes, the
    /// shutter opened, L_o read, shutter closed, L_dark read; then the
    /// shutter opened for the points.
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
            total += 2.0 * (timing.shutter_s + timing.read_s(self));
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
