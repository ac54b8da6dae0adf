//! The Lab view's decisions, in Rust (docs/protocol.md): the protocol
//! version and the error headlines, the plan form ↔ [`ScanPlan`] with its
//! errors, the presets and the point count (all `specula-protocol`'s), and a
//! [`ScanFollower`] that keeps a scan's points by seq, says where a fill
//! must start after a gap or a resync, and gives the live chart its dataset
//! through [`specula_protocol::scan_dataset`] — the conversion the bridge's
//! export uses, so the live chart and the export agree (repeats averaged,
//! σ of the mean). lab.js keeps the DOM, the events and the socket.

use crate::Explorer;
use crate::budget::PointBudget;
use specula_brdf::UncertaintyConstants;
use specula_data::Dataset;
use specula_protocol::{
    Dim, ErrorCode, Event, Geometry, GeometryBudget, Outcome, PROTOCOL_VERSION, PhiRArc, PhiRGrid,
    Polarization, ReferenceReading, Reply, RunReduction, ScanPlan, ScanPoint, ServerMessage, Steps,
    ThetaRGrid, reference_for, scan_budgets, scan_dataset, scan_geometries,
};
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::rc::Rc;
use wasm_bindgen::prelude::*;

/// The protocol version this page speaks (`v` of every request).
#[wasm_bindgen]
pub fn protocol_version() -> u32 {
    PROTOCOL_VERSION
}

/// An error reply as the page shows it: the code's headline, then the
/// bridge's message. `disconnected` is the page's own code (the request
/// could not be sent or its answer was lost).
#[wasm_bindgen]
pub fn error_text(code: &str, message: &str) -> String {
    let lead = match ErrorCode::from_wire(code) {
        Some(c) => c.headline().to_string(),
        None if code == "disconnected" => "Not sent".to_string(),
        None => format!("Error ({code})"),
    };
    format!("{lead}: {message}")
}

/// The plan form's fields as the user typed them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlanForm {
    pub name: String,
    pub sample: String,
    /// λ in nm: a value, a list `a, b` or a range `start:stop:step`.
    pub lambda: String,
    pub theta_i: String,
    pub phi_i: String,
    pub tr_min: String,
    pub tr_max: String,
    pub tr_fine: String,
    pub tr_coarse: String,
    pub tr_half: String,
    /// The detector's azimuths: `in_plane` (or empty), `hemisphere` (every
    /// θr at every offset), `cross_plane` (θr = θi at every offset) or
    /// `great_circle` (the great circle through the specular direction
    /// perpendicular to the plane of incidence).
    pub phi_r_arc: String,
    /// The azimuth offsets from φi + 180° in degrees (out of plane); on the
    /// great circle the arc angles α from the specular direction.
    pub phi_r: String,
    /// The analyzers ticked: `s`, `p`, `unpolarized`.
    pub polarizations: Vec<String>,
    /// The loop order, outermost first, e.g. `theta_i, phi_i, theta_r, …`.
    pub order: String,
    pub integration: String,
    pub averages: String,
    pub repeats: String,
}

/// The form's text fields, by the key lab.js uses.
const TEXT_FIELDS: [&str; 16] = [
    "name",
    "sample",
    "lambda",
    "theta_i",
    "phi_i",
    "tr_min",
    "tr_max",
    "tr_fine",
    "tr_coarse",
    "tr_half",
    "phi_r_arc",
    "phi_r",
    "order",
    "integration",
    "averages",
    "repeats",
];

impl PlanForm {
    fn field_mut(&mut self, key: &str) -> Option<&mut String> {
        Some(match key {
            "name" => &mut self.name,
            "sample" => &mut self.sample,
            "lambda" => &mut self.lambda,
            "theta_i" => &mut self.theta_i,
            "phi_i" => &mut self.phi_i,
            "tr_min" => &mut self.tr_min,
            "tr_max" => &mut self.tr_max,
            "tr_fine" => &mut self.tr_fine,
            "tr_coarse" => &mut self.tr_coarse,
            "tr_half" => &mut self.tr_half,
            "phi_r_arc" => &mut self.phi_r_arc,
            "phi_r" => &mut self.phi_r,
            "order" => &mut self.order,
            "integration" => &mut self.integration,
            "averages" => &mut self.averages,
            "repeats" => &mut self.repeats,
            _ => return None,
        })
    }

    /// The plan the form describes; the error names the field as the form
    /// labels it. The plan is also checked ([`ScanPlan::validate`]).
    pub fn to_plan(&self) -> Result<ScanPlan, String> {
        let sample = self.sample.trim();
        if sample.is_empty() {
            return Err("Sample: enter the sample’s id, e.g. 4#".into());
        }
        let polarizations = self
            .polarizations
            .iter()
            .map(|p| {
                serde_json::from_value::<Polarization>(serde_json::Value::String(p.clone()))
                    .map_err(|_| format!("Analyzers: “{p}” is not s, p or unpolarized"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        if polarizations.is_empty() {
            return Err("Analyzers: choose at least one".into());
        }
        let phi_i = if self.phi_i.trim().is_empty() {
            "0"
        } else {
            &self.phi_i
        };
        let plan = ScanPlan {
            name: self.name.trim().to_string(),
            sample: sample.to_string(),
            wavelengths_nm: parse_steps(&self.lambda, "λ")?,
            theta_i_deg: parse_steps(&self.theta_i, "θi")?,
            phi_i_deg: parse_steps(phi_i, "φi")?,
            theta_r: ThetaRGrid {
                min_deg: number(&self.tr_min, "θr min")?,
                max_deg: number(&self.tr_max, "θr max")?,
                fine_step_deg: number(&self.tr_fine, "θr fine step")?,
                coarse_step_deg: number(&self.tr_coarse, "θr coarse step")?,
                fine_half_width_deg: number(&self.tr_half, "θr fine half-width")?,
            },
            phi_r: self.phi_r_grid()?,
            polarizations,
            order: parse_order(&self.order)?,
            integration_ms: number(&self.integration, "Integration")?,
            averages: whole(&self.averages, "Averages")?,
            repeats: whole(&self.repeats, "Repeats")?,
        };
        plan.validate().map_err(|e| e.to_string())?;
        Ok(plan)
    }

    /// The out-of-plane grid the two φr fields describe (`None`: in plane).
    fn phi_r_grid(&self) -> Result<Option<PhiRGrid>, String> {
        let arc = match self.phi_r_arc.trim() {
            "" | "in_plane" => return Ok(None),
            "hemisphere" => PhiRArc::Hemisphere,
            "cross_plane" => PhiRArc::CrossPlane,
            "great_circle" => PhiRArc::GreatCircle,
            other => {
                return Err(format!(
                    "φr: “{other}” is not in_plane, hemisphere, cross_plane or great_circle"
                ));
            }
        };
        Ok(Some(PhiRGrid {
            offsets_deg: parse_steps(&self.phi_r, "φr offsets")?,
            arc,
        }))
    }

    /// The form showing `plan`.
    pub fn from_plan(plan: &ScanPlan) -> PlanForm {
        let g = &plan.theta_r;
        let (phi_r_arc, phi_r) = match &plan.phi_r {
            None => ("in_plane".to_string(), String::new()),
            Some(p) => (wire_name(&p.arc), steps_text(&p.offsets_deg)),
        };
        PlanForm {
            name: plan.name.clone(),
            sample: plan.sample.clone(),
            lambda: steps_text(&plan.wavelengths_nm),
            theta_i: steps_text(&plan.theta_i_deg),
            phi_i: steps_text(&plan.phi_i_deg),
            tr_min: g.min_deg.to_string(),
            tr_max: g.max_deg.to_string(),
            tr_fine: g.fine_step_deg.to_string(),
            tr_coarse: g.coarse_step_deg.to_string(),
            tr_half: g.fine_half_width_deg.to_string(),
            phi_r_arc,
            phi_r,
            polarizations: plan.polarizations.iter().map(wire_name).collect(),
            order: plan
                .order
                .iter()
                .map(wire_name)
                .collect::<Vec<_>>()
                .join(", "),
            integration: plan.integration_ms.to_string(),
            averages: plan.averages.to_string(),
            repeats: plan.repeats.to_string(),
        }
    }
}

/// A serde unit variant's wire name.
fn wire_name<T: serde::Serialize>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        _ => String::new(),
    }
}

/// A value, a list `a, b` (commas, semicolons or spaces) or a range
/// `start:stop:step`.
fn parse_steps(text: &str, name: &str) -> Result<Steps, String> {
    let t = text.trim();
    if t.is_empty() {
        return Err(format!(
            "{name}: enter a value, a list “a, b” or a range “start:stop:step”"
        ));
    }
    if t.contains(':') {
        let parts: Vec<Option<f64>> = t.split(':').map(|x| finite(x.trim())).collect();
        let [Some(start), Some(stop), Some(step)] = parts[..] else {
            return Err(format!("{name}: a range is start:stop:step, got “{t}”"));
        };
        if step <= 0.0 {
            return Err(format!("{name}: the step must be > 0"));
        }
        return Ok(Steps::Range { start, stop, step });
    }
    t.split([',', ';', ' ', '\t', '\n'])
        .filter(|x| !x.is_empty())
        .map(|x| finite(x).ok_or_else(|| format!("{name}: not a list of numbers: “{t}”")))
        .collect::<Result<Vec<_>, _>>()
        .map(Steps::List)
}

fn finite(text: &str) -> Option<f64> {
    text.parse::<f64>().ok().filter(|v| v.is_finite())
}

fn number(text: &str, name: &str) -> Result<f64, String> {
    finite(text.trim()).ok_or_else(|| format!("{name}: enter a number"))
}

fn whole(text: &str, name: &str) -> Result<u32, String> {
    let v = number(text, name)?.round();
    if !(0.0..=f64::from(u32::MAX)).contains(&v) {
        return Err(format!("{name}: enter a whole number ≥ 0"));
    }
    Ok(v as u32)
}

fn parse_order(text: &str) -> Result<Vec<Dim>, String> {
    text.split([',', ' ', '\t'])
        .filter(|x| !x.is_empty())
        .map(|x| {
            serde_json::from_value::<Dim>(serde_json::Value::String(x.to_string())).map_err(|_| {
                format!(
                    "Order: “{x}” is not one of theta_i, phi_i, theta_r, phi_r, polarization, wavelength"
                )
            })
        })
        .collect()
}

fn steps_text(s: &Steps) -> String {
    match s {
        Steps::List(v) => v.iter().map(f64::to_string).collect::<Vec<_>>().join(", "),
        Steps::Range { start, stop, step } => format!("{start}:{stop}:{step}"),
    }
}

/// A scan plan for the Lab view's form: read from it, from a preset or from
/// a saved plan file; counted; sent in its wire form.
#[wasm_bindgen]
#[derive(Clone, Debug)]
pub struct LabPlan {
    plan: ScanPlan,
}

#[wasm_bindgen]
impl LabPlan {
    /// The plan the form's fields describe (`{name, sample, lambda, theta_i,
    /// phi_i, tr_min, tr_max, tr_fine, tr_coarse, tr_half, phi_r_arc, phi_r, order,
    /// integration, averages, repeats}` as strings, `polarizations` an array
    /// of the ticked analyzers).
    ///
    /// # Errors
    /// The field that is wrong and what it needs.
    pub fn from_form(form: &js_sys::Object) -> Result<LabPlan, JsError> {
        let mut f = PlanForm::default();
        for key in TEXT_FIELDS {
            let v = js_sys::Reflect::get(form, &JsValue::from_str(key))
                .ok()
                .and_then(|v| v.as_string())
                .unwrap_or_default();
            if let Some(slot) = f.field_mut(key) {
                *slot = v;
            }
        }
        if let Ok(pols) = js_sys::Reflect::get(form, &JsValue::from_str("polarizations")) {
            f.polarizations = js_sys::Array::from(&pols)
                .iter()
                .filter_map(|v| v.as_string())
                .collect();
        }
        f.to_plan()
            .map(|plan| LabPlan { plan })
            .map_err(|e| JsError::new(&e))
    }

    /// A preset for `sample`: `quick` (the 1550 nm survey), `paper` (the
    /// paper's full grid), `hemisphere` (θr × φr at θi = 30°, 1550 nm) or
    /// `cross_plane` (the azimuth arc through the specular direction) or
    /// `great_circle` (the great circle through it perpendicular to the plane
    /// of incidence).
    ///
    /// # Errors
    /// Another name.
    pub fn preset(name: &str, sample: &str) -> Result<LabPlan, JsError> {
        let plan = match name {
            "quick" => ScanPlan::quick_survey_1550(sample),
            "paper" => ScanPlan::paper_full_grid(sample),
            "hemisphere" => ScanPlan::hemisphere_1550(sample),
            "cross_plane" => ScanPlan::cross_plane_1550(sample),
            "great_circle" => ScanPlan::great_circle_1550(sample),
            _ => {
                return Err(JsError::new(&format!(
                    "no preset {name:?}: quick, paper, hemisphere, cross_plane or great_circle"
                )));
            }
        };
        Ok(LabPlan { plan })
    }

    /// A plan saved as JSON (by *Save plan…*, or written by hand).
    ///
    /// # Errors
    /// Not a plan: what is wrong and where.
    pub fn from_json(text: &str) -> Result<LabPlan, JsError> {
        let mut de = serde_json::Deserializer::from_str(text);
        let plan: ScanPlan = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner();
            JsError::new(&if path == "." {
                format!("not a scan plan: {inner}")
            } else {
                format!("not a scan plan: {path}: {inner}")
            })
        })?;
        plan.validate().map_err(|e| JsError::new(&e.to_string()))?;
        Ok(LabPlan { plan })
    }

    /// The number of points ([`ScanPlan::count`]).
    pub fn count(&self) -> f64 {
        self.plan.count() as f64
    }

    /// The plan's wire form: what `estimate_scan` and `start_scan` send,
    /// and what *Save plan…* writes (pretty-printed).
    pub fn to_json(&self, pretty: bool) -> String {
        if pretty {
            serde_json::to_string_pretty(&self.plan)
        } else {
            serde_json::to_string(&self.plan)
        }
        .unwrap_or_default()
    }

    /// The form's fields showing this plan (the keys of [`LabPlan::from_form`]).
    pub fn form(&self) -> js_sys::Object {
        let mut f = PlanForm::from_plan(&self.plan);
        let o = js_sys::Object::new();
        for key in TEXT_FIELDS {
            if let Some(v) = f.field_mut(key) {
                let _ = js_sys::Reflect::set(&o, &JsValue::from_str(key), &JsValue::from_str(v));
            }
        }
        let pols: js_sys::Array = f
            .polarizations
            .iter()
            .map(|p| JsValue::from_str(p))
            .collect();
        let _ = js_sys::Reflect::set(&o, &JsValue::from_str("polarizations"), &pols);
        o
    }

    /// The plan's name.
    #[wasm_bindgen(getter)]
    pub fn name(&self) -> String {
        self.plan.name.clone()
    }
}

impl LabPlan {
    pub fn plan(&self) -> &ScanPlan {
        &self.plan
    }
}

/// The points of the scan the Lab view shows, kept by seq from every frame
/// that carries them (a `point` event, a `get_points` reply), each once, and
/// the run's reduction from its `get_scan` reply (references, Ω_r and the
/// instrument's uncertainty constants), so that the live chart's σ and σ_run
/// are the export's.
#[wasm_bindgen]
#[derive(Clone, Debug)]
pub struct ScanFollower {
    scan_id: String,
    sample: String,
    points: BTreeMap<u64, ScanPoint>,
    /// The first seq not held: where a fill starts.
    contig: u64,
    /// The run's reduction, once its `get_scan` reply came.
    run: Option<RunInfo>,
    /// The newest seq held when that reply was taken: the points the bridge had measured
    /// when it answered (their references were stored before them).
    seq_at_reply: Option<u64>,
    /// The whole scan converted as the export converts it, and each geometry's budget:
    /// computed at most once between two changes of the points, the sample or the
    /// reduction (a redraw, the read-out and the pointer's budget all ask for them).
    converted: RefCell<Converted>,
}

/// [`ScanFollower`]'s conversions, each `None` until asked for after a change.
#[derive(Clone, Debug, Default)]
struct Converted {
    dataset: Option<Rc<Result<Dataset, String>>>,
    budgets: Option<Rc<Result<Vec<GeometryBudget>, String>>>,
}

/// What [`RunReduction`] borrows, owned.
#[derive(Clone, Debug)]
struct RunInfo {
    omega_r_sr: f64,
    references: Vec<ReferenceReading>,
    uncertainty: Option<UncertaintyConstants>,
}

impl RunInfo {
    fn reduction(&self) -> RunReduction<'_> {
        RunReduction {
            omega_r_sr: self.omega_r_sr,
            references: &self.references,
            uncertainty: self.uncertainty.as_ref(),
        }
    }
}

#[wasm_bindgen]
impl ScanFollower {
    #[wasm_bindgen(constructor)]
    pub fn new(scan_id: &str) -> ScanFollower {
        ScanFollower {
            scan_id: scan_id.to_string(),
            sample: "sample".into(),
            points: BTreeMap::new(),
            contig: 0,
            run: None,
            seq_at_reply: None,
            converted: RefCell::default(),
        }
    }

    /// The scan's id.
    #[wasm_bindgen(getter)]
    pub fn scan_id(&self) -> String {
        self.scan_id.clone()
    }

    /// The sample's id, for the chart's dataset.
    pub fn set_sample(&mut self, sample: &str) {
        if !sample.is_empty() && sample != self.sample {
            self.sample = sample.to_string();
            self.changed();
        }
    }

    /// Takes one frame from the bridge, as received: keeps the points of a
    /// `point` event or a `get_points` reply of this scan (each seq once)
    /// and returns how many were new; keeps the run's reduction from a
    /// `get_scan` reply of this scan (its references, Ω_r and uncertainty
    /// constants: the live chart's σ and σ_run are then the export's); any
    /// other frame is 0.
    pub fn take_frame(&mut self, text: &str) -> u32 {
        let Ok(message) = serde_json::from_str::<ServerMessage>(text) else {
            return 0;
        };
        match message {
            ServerMessage::Event {
                event: Event::Point { scan_id, point },
                ..
            } if scan_id == self.scan_id => u32::from(self.add(point)),
            ServerMessage::Reply {
                outcome:
                    Outcome::Ok(Reply::Points {
                        scan_id, points, ..
                    }),
                ..
            } if scan_id == self.scan_id => {
                points.into_iter().map(|p| u32::from(self.add(p))).sum()
            }
            ServerMessage::Reply {
                outcome:
                    Outcome::Ok(Reply::Scan {
                        scan,
                        references,
                        omega_r_sr,
                        uncertainty,
                        ..
                    }),
                ..
            } if scan.scan_id == self.scan_id => {
                // A run without Ω_r (stored before it was recorded) has no budget: the
                // chart keeps σ = s/√n of the repeats.
                self.run = omega_r_sr.map(|omega_r_sr| RunInfo {
                    omega_r_sr,
                    references,
                    uncertainty,
                });
                self.seq_at_reply = self.points.last_key_value().map(|(seq, _)| *seq);
                self.changed();
                0
            }
            _ => 0,
        }
    }

    /// Points held.
    pub fn have(&self) -> f64 {
        self.points.len() as f64
    }

    /// The first seq not held: a fill asks `get_points` from here.
    pub fn contig(&self) -> f64 {
        self.contig as f64
    }

    /// True when a point past a missing one is held (an event was lost, or
    /// a resumed scan measures its lost seqs): fill from [`Self::contig`].
    pub fn has_gap(&self) -> bool {
        self.points
            .last_key_value()
            .is_some_and(|(seq, _)| *seq >= self.contig)
    }

    /// The seqs held, in order (for tests and the console).
    pub fn seqs(&self) -> Vec<f64> {
        self.points.keys().map(|s| *s as f64).collect()
    }

    /// The BRDF of each point held, in seq order.
    pub fn brdf_values(&self) -> Vec<f64> {
        self.points.values().map(|p| p.brdf).collect()
    }

    /// The wavelengths measured so far, ascending.
    pub fn lambdas_nm(&self) -> Vec<f64> {
        distinct(self.points.values().map(|p| p.lambda_nm))
    }

    /// The incidence angles measured so far, ascending.
    pub fn theta_is_deg(&self) -> Vec<f64> {
        distinct(self.points.values().map(|p| p.theta_i_deg))
    }

    /// [`Self::chart_dataset`] as the export's CSV writes it (for tests and
    /// the console: the live chart's rows beside the export's).
    ///
    /// # Errors
    /// A point out of range.
    pub fn chart_rows_csv(
        &self,
        theta_i_deg: f64,
        lambda_nm: Option<f64>,
    ) -> Result<String, JsError> {
        let ds = self
            .chart_dataset(theta_i_deg, lambda_nm)
            .map_err(|e| JsError::new(&e))?;
        let mut out = Vec::new();
        specula_data::csvfmt::write_csv(&ds, &mut out).map_err(|e| JsError::new(&e.to_string()))?;
        Ok(String::from_utf8_lossy(&out).into_owned())
    }

    /// λ of the newest measured point (the highest seq), if any.
    pub fn last_lambda_nm(&self) -> Option<f64> {
        self.points.last_key_value().map(|(_, p)| p.lambda_nm)
    }

    /// θi of the newest measured point, if any.
    pub fn last_theta_i_deg(&self) -> Option<f64> {
        self.points.last_key_value().map(|(_, p)| p.theta_i_deg)
    }

    /// Whether the run's reduction is known (its `get_scan` reply came): the
    /// points' σ and σ_run are then their GUM budgets', as in the export.
    pub fn has_reduction(&self) -> bool {
        self.run.is_some()
    }

    /// Whether the page should ask `get_scan` again for the run's reduction: none yet,
    /// or a point measured after the last reply has a λ and analyzer whose reference that
    /// reply did not have (a scan measures each reference just before its points, so a
    /// reply at the scan's start has none of the later ones).
    pub fn wants_reduction(&self) -> bool {
        let Some(run) = &self.run else {
            return true;
        };
        let after = self.seq_at_reply.map_or(0, |s| s + 1);
        self.points
            .range(after..)
            .any(|(_, p)| reference_for(&run.references, p).is_none())
    }

    /// The budget of the geometry the point `seq` is a repeat of ([`Self::budget_of`]).
    ///
    /// # Errors
    /// A point whose budget cannot be computed.
    pub fn budget_at_seq(&self, seq: f64) -> Result<Option<PointBudget>, JsError> {
        let seq = seq as u64;
        self.budget_of(|g| g.has_seq(seq))
            .map_err(|e| JsError::new(&e))
    }

    /// The budget of the newest point's geometry (the live read-out's f ± U).
    ///
    /// # Errors
    /// A point whose budget cannot be computed.
    pub fn latest_budget(&self) -> Result<Option<PointBudget>, JsError> {
        match self.points.last_key_value() {
            Some((seq, _)) => self.budget_at_seq(*seq as f64),
            None => Ok(None),
        }
    }

    /// The budget of the live chart's point under the pointer at CSS pixel
    /// (x, y) of `explorer`'s last drawing (the chart of this scan), if a
    /// measured point is within 12 px.
    ///
    /// # Errors
    /// A point whose budget cannot be computed.
    pub fn budget_under(
        &self,
        explorer: &Explorer,
        css_x: f64,
        css_y: f64,
    ) -> Result<Option<PointBudget>, JsError> {
        let Some(at) = explorer.point_under(css_x, css_y) else {
            return Ok(None);
        };
        self.budget_of(|g| {
            let p = &g.first;
            at.matches(
                p.theta_i_deg,
                p.lambda_nm,
                p.theta_r_deg,
                g.mean_brdf_per_sr,
            )
        })
        .map_err(|e| JsError::new(&e))
    }
}

impl ScanFollower {
    /// The run's reduction, when its `get_scan` reply came.
    pub fn reduction(&self) -> Option<RunReduction<'_>> {
        self.run.as_ref().map(RunInfo::reduction)
    }

    /// The budget of the first geometry `pick` chooses: the export's GUM budget of
    /// Eq. (1) ([`scan_budgets`]) with the run's reduction; without it (no `get_scan`
    /// reply yet), the repeats' s/√n as its σ, what the chart then shows.
    ///
    /// # Errors
    /// A point whose budget cannot be computed.
    pub fn budget_of(
        &self,
        pick: impl Fn(&Geometry) -> bool,
    ) -> Result<Option<PointBudget>, String> {
        let what = |g: &Geometry| {
            let p = &g.first;
            format!(
                "θi = {}°, θr = {}°, λ = {} nm, {}, {} repeat{}",
                p.theta_i_deg,
                p.theta_r_deg,
                p.lambda_nm,
                wire_name(&p.polarization),
                g.repeats,
                if g.repeats == 1 { "" } else { "s" }
            )
        };
        Ok(match self.reduction() {
            Some(_) => self
                .budgets()
                .as_ref()
                .as_ref()
                .map_err(Clone::clone)?
                .iter()
                .find(|b| pick(&b.geometry))
                .map(|b| {
                    PointBudget::from_eq1(what(&b.geometry), b.geometry.mean_brdf_per_sr, &b.budget)
                }),
            None => scan_geometries(&self.point_list())
                .iter()
                .find(|g| pick(g))
                .map(|g| {
                    PointBudget::from_sigmas(
                        what(g),
                        g.mean_brdf_per_sr,
                        g.sigma_of_mean_per_sr,
                        None,
                    )
                }),
        })
    }

    fn add(&mut self, p: ScanPoint) -> bool {
        if self.points.contains_key(&p.seq) {
            return false;
        }
        self.points.insert(p.seq, p);
        while self.points.contains_key(&self.contig) {
            self.contig += 1;
        }
        self.changed();
        true
    }

    /// Forgets the conversions: the points, the sample or the reduction changed.
    fn changed(&mut self) {
        *self.converted.get_mut() = Converted::default();
    }

    fn point_list(&self) -> Vec<ScanPoint> {
        self.points.values().cloned().collect()
    }

    /// Each geometry's budget with the run's reduction ([`scan_budgets`]), once per change.
    fn budgets(&self) -> Rc<Result<Vec<GeometryBudget>, String>> {
        if let Some(b) = &self.converted.borrow().budgets {
            return Rc::clone(b);
        }
        let b = Rc::new(match self.reduction() {
            Some(run) => scan_budgets(&self.point_list(), &run).map_err(|e| e.to_string()),
            None => Ok(Vec::new()),
        });
        self.converted.borrow_mut().budgets = Some(Rc::clone(&b));
        b
    }

    /// The whole scan as the export converts it ([`scan_dataset`]), once per change.
    fn whole_dataset(&self) -> Rc<Result<Dataset, String>> {
        if let Some(d) = &self.converted.borrow().dataset {
            return Rc::clone(d);
        }
        let run = self.reduction();
        let d = Rc::new(
            scan_dataset(&self.sample, &self.point_list(), run.as_ref()).map_err(|e| e.to_string()),
        );
        self.converted.borrow_mut().dataset = Some(Rc::clone(&d));
        d
    }

    /// What the live chart draws: the points at `theta_i_deg` (and at
    /// `lambda_nm` when given) as the export has them — one row per
    /// geometry, repeats averaged, σ and σ_run from each point's GUM budget
    /// with the run's reduction (before its `get_scan` reply: σ of the mean
    /// of the repeats) ([`scan_dataset`] of the whole scan) — less the rows
    /// whose BRDF is not positive (a log axis cannot show them).
    pub fn chart_dataset(
        &self,
        theta_i_deg: f64,
        lambda_nm: Option<f64>,
    ) -> Result<Dataset, String> {
        // The whole scan, as the export converts it (each point's budget uses its
        // neighbours along θi and λ too), then the rows drawn here.
        let whole = self.whole_dataset();
        let all = whole.as_ref().as_ref().map_err(Clone::clone)?;
        let drawable: Vec<specula_data::Point> = all
            .points()
            .filter(|p| {
                p.theta_i_deg == theta_i_deg
                    && lambda_nm.is_none_or(|l| p.lambda_nm == l)
                    && p.brdf.is_finite()
                    && p.brdf > 0.0
            })
            .collect();
        Dataset::from_points(all.samples().to_vec(), drawable).map_err(|e| e.to_string())
    }
}

fn distinct(values: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = values.collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

#[wasm_bindgen]
impl Explorer {
    /// Opens (as a dataset) what the live chart of `follower`'s scan draws
    /// at `theta_i_deg` and, for the curves, `lambda_nm`
    /// ([`ScanFollower::chart_dataset`]); returns its handle.
    ///
    /// # Errors
    /// No point to draw there.
    pub fn open_scan(
        &mut self,
        follower: &ScanFollower,
        theta_i_deg: f64,
        lambda_nm: Option<f64>,
    ) -> Result<u32, JsError> {
        let ds = follower
            .chart_dataset(theta_i_deg, lambda_nm)
            .map_err(|e| JsError::new(&e))?;
        if ds.is_empty() {
            return Err(JsError::new("none positive to draw at this λ and θi yet"));
        }
        Ok(self.add(&format!("scan {}", follower.scan_id), ds, String::new()))
    }

    /// Draws the live hemisphere of a scan's dataset `handle` (opened by
    /// [`Explorer::open_scan`] at one θi and λ) on `canvas`: the measured BRDF over
    /// (θr, φr) as a disc ([`Explorer::scan_hemisphere_view`]) with every measured
    /// direction marked over its cells ([`Explorer::hemisphere_chart_marked`]; `marks` in
    /// the answer counts them), so that a sparse scan shows where it measured.
    ///
    /// # Errors
    /// As [`Explorer::scan_hemisphere_view`] and [`Explorer::draw_hemisphere`].
    pub fn draw_scan_hemisphere(
        &mut self,
        canvas: &web_sys::HtmlCanvasElement,
        handle: u32,
        pol: &str,
        lambda_nm: f64,
        theta_i_deg: f64,
        dark: bool,
    ) -> Result<crate::explorer::HemisphereDrawn, JsError> {
        let v = self
            .scan_hemisphere_view(handle, pol, lambda_nm, theta_i_deg, dark)
            .map_err(|e| JsError::new(&e))?;
        let (chart, drawn) = self
            .hemisphere_chart_marked(&v)
            .map_err(|e| JsError::new(&e))?;
        self.draw_hemisphere_chart(canvas, &v, chart, drawn)
    }
}

impl Explorer {
    /// The hemisphere view of a scan's dataset `handle` at (`theta_i_deg`, `lambda_nm`):
    /// its sample's data as a disc, for analyzer `pol` (`s`, `p`, `unpolarized`; empty:
    /// the first the dataset has) — an out-of-plane plan's live view.
    ///
    /// # Errors
    /// No such dataset, an empty one, or a bad analyzer name or angle.
    pub fn scan_hemisphere_view(
        &self,
        handle: u32,
        pol: &str,
        lambda_nm: f64,
        theta_i_deg: f64,
        dark: bool,
    ) -> Result<crate::explorer::HemisphereView, String> {
        let ds = self.dataset(handle)?;
        let sample = ds
            .samples()
            .first()
            .map(|s| s.id.clone())
            .ok_or("the scan has no sample yet")?;
        let pol = if pol.is_empty() {
            ds.points()
                .next()
                .map(|p| p.polarization.name().to_string())
                .ok_or("the scan has no points to draw yet")?
        } else {
            pol.to_string()
        };
        crate::explorer::HemisphereView::build(
            handle,
            &sample,
            &pol,
            (lambda_nm, theta_i_deg),
            "data",
            "disc",
            (0.0, 30.0),
            dark,
        )
    }
}
