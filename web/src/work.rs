//! The worker's entry points: parse a file or generate the demo (returning the
//! [`crate::transfer`] encoding), and fit batches of curves. Each worker runs its own wasm
//! instance; everything here takes and returns JSON or bytes, stateless but for the first
//! part of a CSV read on several workers ([`CsvFirst`]), kept until the others join it.

use serde::{Deserialize, Serialize};
use specula_analysis::{
    BatchControl, CurveComparison, CurveData, CurveFit, CurveId, FilterCounts, PointFilter,
    SearchSummary, comparison_from_fits, estimate_start, fit_curves_models,
};
use specula_brdf::{Model, ModelParams};
use specula_data::{AngleUnit, ColumnMapping, Format, ReadOptions};
use wasm_bindgen::prelude::*;

use crate::js_error;

/// How to read a file, as the page's "Open" form gives it (every field optional).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default)]
pub struct ParseOptions {
    /// `csv`, `columns`, `json`, `bsdf`, `astm`; absent = by extension and content.
    pub format: Option<String>,
    /// Column mapping for column files, as the CLI's `--columns` (e.g. `theta_r=1,brdf=2`).
    pub columns: Option<String>,
    /// Angle unit of column files: `deg` (default) or `rad`.
    pub angle_unit: Option<String>,
    /// Defaults for fields a column file lacks.
    pub sample: Option<String>,
    pub theta_i_deg: Option<f64>,
    pub lambda_nm: Option<f64>,
    pub polarization: Option<String>,
}

impl ParseOptions {
    fn read_options(&self) -> Result<(Option<Format>, ReadOptions), String> {
        let format = match self.format.as_deref() {
            None | Some("" | "auto") => None,
            Some("csv") => Some(Format::Csv),
            Some("columns") => Some(Format::Columns),
            Some("json") => Some(Format::Json),
            Some("bsdf") => Some(Format::ZemaxBsdf),
            Some("astm") => Some(Format::Astm),
            Some("sdb") => Some(Format::Binary),
            Some(other) => {
                return Err(format!(
                    "unknown format {other:?} (csv, columns, json, bsdf, astm, sdb)"
                ));
            }
        };
        let mut opts = ReadOptions::default();
        let c = &mut opts.columns;
        if let Some(m) = self.columns.as_deref().filter(|m| !m.trim().is_empty()) {
            c.mapping = Some(
                m.parse::<ColumnMapping>()
                    .map_err(|e| format!("column mapping: {e}"))?,
            );
        }
        c.angle_unit = match self.angle_unit.as_deref() {
            None | Some("" | "deg") => AngleUnit::Degrees,
            Some("rad") => AngleUnit::Radians,
            Some(other) => return Err(format!("unknown angle unit {other:?} (deg, rad)")),
        };
        if let Some(s) = self.sample.as_deref().filter(|s| !s.is_empty()) {
            c.defaults.sample = s.to_string();
        }
        c.defaults.theta_i_deg = self.theta_i_deg.or(c.defaults.theta_i_deg);
        c.defaults.lambda_nm = self.lambda_nm.or(c.defaults.lambda_nm);
        // As the CLI's --lambda: the wavelength of a Monochrome .bsdf or of an ASTM file's
        // single value column, replacing the file's own.
        opts.zemax.lambda_nm = self.lambda_nm;
        opts.astm.lambda_nm = self.lambda_nm;
        if let Some(p) = self.polarization.as_deref().filter(|p| !p.is_empty()) {
            c.defaults.polarization = specula_data::parse_polarization(p.as_bytes())
                .ok_or_else(|| format!("unknown analyzer {p:?} (s, p, unpolarized)"))?;
        }
        Ok((format, opts))
    }
}

/// Parses a file of any supported format; the dataset in the transfer encoding.
///
/// # Errors
/// The reader's located error (file, line, column, field, what is wrong) or bad options.
#[wasm_bindgen]
pub fn parse_file(name: &str, bytes: &[u8], options: &str) -> Result<Vec<u8>, JsError> {
    parse_with(name, bytes, options, &mut |_| {}).map_err(|e| JsError::new(&e))
}

/// Counts the bytes the reader has consumed and reports every `step` of them.
struct Progress<'a, R> {
    inner: R,
    done: usize,
    next: usize,
    last: usize,
    step: usize,
    report: &'a mut dyn FnMut(usize),
}

impl<R: std::io::Read> std::io::Read for Progress<'_, R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.done += n;
        // Every step, and once at the end of the input.
        if (self.done >= self.next && n > 0) || (n == 0 && self.next != usize::MAX) {
            if self.done != self.last {
                (self.report)(self.done);
                self.last = self.done;
            }
            self.next = if n == 0 {
                usize::MAX
            } else {
                self.done + self.step
            };
        }
        Ok(n)
    }
}

/// A reader's progress as `on_progress(bytes_read, total)` calls (a failing callback is
/// ignored: progress is informative).
fn progress(on_progress: &js_sys::Function, total: usize) -> impl FnMut(usize) + '_ {
    let total = total as f64;
    move |done: usize| {
        let _ = on_progress.call2(
            &wasm_bindgen::JsValue::NULL,
            &(done as f64).into(),
            &total.into(),
        );
    }
}

/// [`parse_file`], calling `on_progress(bytes_read, total)` as the reader goes (every
/// 4 MiB) — the worker's progress bar for large files.
///
/// # Errors
/// As [`parse_file`].
#[wasm_bindgen]
pub fn parse_file_with_progress(
    name: &str,
    bytes: &[u8],
    options: &str,
    on_progress: &js_sys::Function,
) -> Result<Vec<u8>, JsError> {
    let mut report = progress(on_progress, bytes.len());
    parse_with(name, bytes, options, &mut report).map_err(|e| JsError::new(&e))
}

/// The page's reading options (JSON, [`ParseOptions`]) as the format asked for and the
/// readers' options.
fn options_of(name: &str, options: &str) -> Result<(Option<Format>, ReadOptions), String> {
    let o: ParseOptions = if options.trim().is_empty() {
        ParseOptions::default()
    } else {
        serde_json::from_str(options).map_err(|e| format!("{name}: reading options: {e}"))?
    };
    o.read_options().map_err(|e| format!("{name}: {e}"))
}

/// Parses `bytes` as [`parse_file`] does, reporting the bytes read to `report`.
///
/// # Errors
/// As [`parse_file`], as text.
pub fn parse_with(
    name: &str,
    bytes: &[u8],
    options: &str,
    report: &mut dyn FnMut(usize),
) -> Result<Vec<u8>, String> {
    let (format, opts) = options_of(name, options)?;
    if format.is_none() && specula_data::merl::is_merl(name, bytes) {
        return merl_in_plane(name, bytes, report).map(|(d, _)| d);
    }
    let detected = format.unwrap_or_else(|| specula_data::detect(name, bytes, None));
    if detected == Format::Binary {
        // The binary format from the page's bytes as they are: each column copied
        // whole into the dataset, the stored curve index checked and taken.
        let read = specula_data::read_bytes(bytes, name, Some(Format::Binary), &opts)
            .map_err(with_hint)?;
        report(bytes.len());
        return Ok(transfer_of(&read));
    }
    if detected == Format::Csv {
        // Cut into fields a block of lines at a time (the chunked reader, on this one
        // core), the progress bar told after each 4 MiB; the streaming reader below
        // for what it alone reads (quotes, `#@sample` lines after the header, …).
        if let Some(read) =
            specula_data::read_csv_with_progress(bytes, name, &opts, report).map_err(with_hint)?
        {
            return Ok(transfer_of(&read));
        }
    }
    let input = Progress {
        inner: bytes,
        done: 0,
        next: 0,
        last: 0,
        step: 4 << 20,
        report,
    };
    let report = specula_data::read(input, name, format, &opts).map_err(with_hint)?;
    Ok(transfer_of(&report))
}

/// The first part of a project CSV that the page's workers read in parallel, read by
/// one worker with the file's header (`specula_data::CsvFirstPart`): the other workers'
/// parts ([`csv_part`]) join it in file order ([`CsvFirst::add`]), and
/// [`CsvFirst::finish`] gives the file's dataset as [`parse_file`] gives it.
#[wasm_bindgen]
#[derive(Debug)]
pub struct CsvFirst {
    first: Option<specula_data::CsvFirstPart>,
    later: Vec<specula_data::CsvPart>,
    name: String,
    opts: ReadOptions,
}

/// Whether a file read with the page's `options` (JSON, as [`parse_file`] takes them)
/// is the project CSV, by the format asked for or else by its name and `head` (its first
/// bytes: 64 KiB say) as [`parse_file`] tells: the page reads only such a file in parts.
/// Bad options: false (the parse in one worker then says what is wrong).
#[wasm_bindgen]
pub fn reads_as_csv(name: &str, head: &[u8], options: &str) -> bool {
    options_of(name, options).is_ok_and(|(format, _)| is_csv(name, head, format))
}

/// Whether `bytes` (the file's start) of `name` read as `format` is the project CSV.
fn is_csv(name: &str, bytes: &[u8], format: Option<Format>) -> bool {
    match format {
        Some(f) => f == Format::Csv,
        None => {
            !specula_data::merl::is_merl(name, bytes)
                && specula_data::detect(name, bytes, None) == Format::Csv
        }
    }
}

/// Reads `bytes`, the first part of a file (the whole file if `last`) cut just after a
/// line feed, calling `on_progress(bytes_read, bytes.len())` every 4 MiB. `None` if the
/// file is not to be read in parts: a format other than the project CSV (asked for, or
/// by extension and content), or a CSV only the streaming reader reads (quotes, …): the
/// page then parses the whole file in one worker ([`parse_file_parts`]).
///
/// # Errors
/// The file's first error, when it lies in this part, or bad options.
#[wasm_bindgen]
pub fn csv_first_part(
    name: &str,
    bytes: &[u8],
    options: &str,
    last: bool,
    on_progress: &js_sys::Function,
) -> Result<Option<CsvFirst>, JsError> {
    let mut report = progress(on_progress, bytes.len());
    csv_first(name, bytes, options, last, &mut report).map_err(|e| JsError::new(&e))
}

/// [`csv_first_part`], reporting the bytes read to `report`.
///
/// # Errors
/// As [`csv_first_part`], as text.
pub fn csv_first(
    name: &str,
    bytes: &[u8],
    options: &str,
    last: bool,
    report: &mut dyn FnMut(usize),
) -> Result<Option<CsvFirst>, String> {
    let (format, opts) = options_of(name, options)?;
    if !is_csv(name, bytes, format) {
        return Ok(None);
    }
    let first =
        specula_data::CsvFirstPart::read(bytes, last, name, &opts, report).map_err(with_hint)?;
    Ok(first.map(|f| CsvFirst {
        first: Some(f),
        later: Vec::new(),
        name: name.to_string(),
        opts,
    }))
}

/// A later part of a file (`bytes`, cut just after a line feed, ending after one unless
/// it is the `last`) read on its own, `head` being the file's first bytes through its
/// header line: the part as bytes for [`CsvFirst::add`] (its rows, warnings and lines,
/// or its first error, or that only the streaming reader reads it).
///
/// # Errors
/// Bad options.
#[wasm_bindgen]
pub fn csv_part(
    name: &str,
    head: &[u8],
    bytes: &[u8],
    options: &str,
    last: bool,
) -> Result<Vec<u8>, JsError> {
    csv_part_bytes(name, head, bytes, options, last).map_err(|e| JsError::new(&e))
}

/// [`csv_part`].
///
/// # Errors
/// As [`csv_part`], as text.
pub fn csv_part_bytes(
    name: &str,
    head: &[u8],
    bytes: &[u8],
    options: &str,
    last: bool,
) -> Result<Vec<u8>, String> {
    let (_, opts) = options_of(name, options)?;
    Ok(specula_data::CsvPart::read(head, bytes, last, name, &opts).to_bytes())
}

#[wasm_bindgen]
impl CsvFirst {
    /// Takes in the next part's bytes from [`csv_part`], in file order.
    ///
    /// # Errors
    /// Bytes that are not a part (what is wrong), or after [`CsvFirst::finish`].
    pub fn add(&mut self, part: &[u8]) -> Result<(), JsError> {
        self.add_part(part).map_err(|e| JsError::new(&e))
    }

    /// The file's dataset in the transfer encoding, the parts joined; `None` if a part
    /// needs the streaming reader (the page then parses the whole file in one worker).
    ///
    /// # Errors
    /// The file's first error in a later part (at its line in the file), or a second call.
    pub fn finish(&mut self) -> Result<Option<Vec<u8>>, JsError> {
        self.finish_parts().map_err(|e| JsError::new(&e))
    }
}

impl CsvFirst {
    /// [`CsvFirst::add`].
    ///
    /// # Errors
    /// As [`CsvFirst::add`], as text.
    pub fn add_part(&mut self, part: &[u8]) -> Result<(), String> {
        if self.first.is_none() {
            return Err(format!("{}: the parts are joined already", self.name));
        }
        let p =
            specula_data::CsvPart::from_bytes(part).map_err(|e| format!("{}: {e}", self.name))?;
        self.later.push(p);
        Ok(())
    }

    /// [`CsvFirst::finish`].
    ///
    /// # Errors
    /// As [`CsvFirst::finish`], as text.
    pub fn finish_parts(&mut self) -> Result<Option<Vec<u8>>, String> {
        let first = self
            .first
            .take()
            .ok_or_else(|| format!("{}: the parts are joined already", self.name))?;
        let later = std::mem::take(&mut self.later);
        let read = first
            .join(later, &self.name, &self.opts)
            .map_err(with_hint)?;
        Ok(read.map(|r| transfer_of(&r)))
    }
}

/// The dataset of a read in the transfer encoding, with its warnings' summary.
fn transfer_of(report: &specula_data::ReadReport) -> Vec<u8> {
    let summary = if report.total_warnings() > 0 {
        report.summary()
    } else {
        String::new()
    };
    crate::transfer::encode(&report.dataset, &summary)
}

/// The θi of the in-plane curves a MERL file opens as: the paper's grid, 5°–75° by 5°.
const MERL_THETA_I_DEG: [f64; 15] = [
    5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0, 65.0, 70.0, 75.0,
];

/// Reads a MERL file (its grid, `specula_data::merl`) and opens it as the in-plane curves
/// of its three channels at [`MERL_THETA_I_DEG`], θr −89°..89° by 1°, trilinear
/// (`specula_data::resample::merl_in_plane_dataset`), in the transfer encoding. The
/// summary says what the curves are. Progress: the bytes of each channel as it is read.
fn merl_in_plane(
    name: &str,
    bytes: &[u8],
    report: &mut dyn FnMut(usize),
) -> Result<(Vec<u8>, specula_data::merl::MerlGrid), String> {
    use specula_data::merl::{MerlInterp, read_merl_with_progress};
    let total = bytes.len() as f64;
    let grid = read_merl_with_progress(bytes, name, |f| report((f * total) as usize))
        .map_err(|e| e.to_string())?;
    let sample = specula_data::merl::merl_sample(name);
    let trs: Vec<f64> = (-89..=89).map(f64::from).collect();
    let (ds, missing) = specula_data::resample::merl_in_plane_dataset(
        &grid,
        MerlInterp::Linear,
        sample,
        &MERL_THETA_I_DEG,
        &trs,
    )
    .map_err(|e| e.to_string().replace("the MERL grid", name))?;
    let summary = format!(
        "MERL file: in-plane curves at θi 5°–75° (trilinear in the MERL grid); channels red, \
         green, blue labelled 700, 546.1, 435.8 nm (not spectral bands); {missing} points \
         without data left out"
    );
    Ok((crate::transfer::encode(&ds, &summary), grid))
}

/// A parsed file as the worker hands it to the page: the dataset in the transfer
/// encoding and, for a MERL file, its grid's stored values (the page keeps the 4-D source
/// for the hemisphere view and the material fit: `Explorer::attach_merl`).
#[wasm_bindgen]
#[derive(Debug, Default)]
pub struct Parsed {
    dataset: Vec<u8>,
    grid: Option<Vec<f64>>,
}

#[wasm_bindgen]
impl Parsed {
    /// The dataset's bytes (taken: a second call gives none).
    pub fn take_dataset(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.dataset)
    }

    /// A MERL file's 3 × 1 458 000 stored values (taken), or `None`.
    pub fn take_grid(&mut self) -> Option<Vec<f64>> {
        self.grid.take()
    }
}

/// [`parse_file_with_progress`], keeping a MERL file's grid beside its curves.
///
/// # Errors
/// As [`parse_file`].
#[wasm_bindgen]
pub fn parse_file_parts(
    name: &str,
    bytes: &[u8],
    options: &str,
    on_progress: &js_sys::Function,
) -> Result<Parsed, JsError> {
    let mut report = progress(on_progress, bytes.len());
    parse_parts(name, bytes, options, &mut report).map_err(|e| JsError::new(&e))
}

/// [`parse_with`], keeping a MERL file's grid.
///
/// # Errors
/// As [`parse_file`], as text.
pub fn parse_parts(
    name: &str,
    bytes: &[u8],
    options: &str,
    report: &mut dyn FnMut(usize),
) -> Result<Parsed, String> {
    let (format, _) = options_of(name, options)?;
    if format.is_none() && specula_data::merl::is_merl(name, bytes) {
        let (dataset, grid) = merl_in_plane(name, bytes, report)?;
        return Ok(Parsed {
            dataset,
            grid: Some(grid.raw().to_vec()),
        });
    }
    Ok(Parsed {
        dataset: parse_with(name, bytes, options, report)?,
        grid: None,
    })
}

/// Fits one material (`specula_analysis::fit_material`) to `points` (JSON
/// `MaterialPoints`) with the first model of `request` (the page's fit request, JSON),
/// the request's point filter applied first and the physical sharing (one roughness, the
/// rest per band) — what `specula fit --material` does with the same points and options;
/// the fit as JSON (`MaterialFit`, the CLI's `materials[].material`).
///
/// # Errors
/// Bad JSON, a request that does not resolve, a fit that fails (the analysis crate's
/// message).
#[wasm_bindgen]
pub fn material_fit(points: &str, request: &str) -> Result<String, JsError> {
    let pts: specula_analysis::MaterialPoints =
        serde_json::from_str(points).map_err(|e| JsError::new(&format!("material points: {e}")))?;
    let req = fit_request(request).map_err(|e| JsError::new(&e))?;
    let fit = material_fit_of(&pts, &req).map_err(|e| JsError::new(&e))?;
    serde_json::to_string(&fit).map_err(js_error)
}

/// Fits one material to every valid cell of channel `channel` (0 red, 1 green, 2 blue) of
/// a MERL grid — `values`, the grid as the page keeps it (`Explorer::material_grid_input`,
/// handed over as a typed array, not as JSON) — at the cells' node directions
/// (`MaterialPoints::from_merl`), the sample named after the file `name`: the points, model
/// and options of `specula fit --material NAME --merl-channel C --no-curves`. The fit as
/// JSON, as [`material_fit`].
///
/// # Errors
/// A grid of the wrong size, a channel beyond 2, a request that does not resolve, a fit
/// that fails.
#[wasm_bindgen]
pub fn material_fit_merl(
    values: Vec<f64>,
    channel: usize,
    name: &str,
    request: &str,
) -> Result<String, JsError> {
    let req = fit_request(request).map_err(|e| JsError::new(&e))?;
    let fit = material_fit_of_merl(values, channel, name, &req).map_err(|e| JsError::new(&e))?;
    serde_json::to_string(&fit).map_err(js_error)
}

/// [`material_fit_merl`] on typed values.
///
/// # Errors
/// As [`material_fit_merl`], as text.
pub fn material_fit_of_merl(
    values: Vec<f64>,
    channel: usize,
    name: &str,
    req: &FitRequest,
) -> Result<specula_analysis::MaterialFit, String> {
    use specula_data::merl::{MerlGrid, merl_sample};
    // A channel outside 0..3 is refused by the points' builder, naming it.
    let grid = MerlGrid::from_raw(values).map_err(|e| format!("{name}: {e}"))?;
    let (pts, _) = specula_analysis::MaterialPoints::from_merl(
        &grid,
        &[channel],
        &merl_sample(name).id,
        &specula_analysis::PointFilter::default(),
    )
    .map_err(|e| format!("{name}: {e}"))?;
    drop(grid);
    material_fit_of(&pts, req)
}

/// [`material_fit`] on typed values.
///
/// # Errors
/// As [`material_fit`], as text.
pub fn material_fit_of(
    pts: &specula_analysis::MaterialPoints,
    req: &FitRequest,
) -> Result<specula_analysis::MaterialFit, String> {
    let (specs, cfg) = req.resolve()?;
    let spec = specs
        .first()
        .ok_or("material fit: the request names no model")?;
    let sharing = specula_analysis::MaterialSharing::physical(spec);
    let filter = req.filter;
    let kept: Vec<usize> = (0..pts.len())
        .filter(|&i| filter.keeps(pts.theta_r_deg[i], pts.brdf[i]))
        .collect();
    let filtered;
    let pts = if kept.len() == pts.len() {
        pts
    } else {
        let pick = |v: &[f64]| kept.iter().map(|&i| v[i]).collect::<Vec<f64>>();
        let pick_opt = |v: &[Option<f64>]| {
            if v.is_empty() {
                Vec::new()
            } else {
                kept.iter().map(|&i| v[i]).collect()
            }
        };
        filtered = specula_analysis::MaterialPoints {
            sample: pts.sample.clone(),
            theta_i_deg: pick(&pts.theta_i_deg),
            phi_i_deg: pick(&pts.phi_i_deg),
            theta_r_deg: pick(&pts.theta_r_deg),
            phi_r_deg: pick(&pts.phi_r_deg),
            lambda_nm: pick(&pts.lambda_nm),
            polarization: kept.iter().map(|&i| pts.polarization[i]).collect(),
            brdf: pick(&pts.brdf),
            sigma: pick_opt(&pts.sigma),
            sigma_run: pick_opt(&pts.sigma_run),
        };
        &filtered
    };
    specula_analysis::fit_material(pts, spec, &sharing, &cfg).map_err(|e| e.to_string())
}

/// The reader's error with the control of the page that would settle it.
fn with_hint(e: specula_data::DataError) -> String {
    let mut msg = e.to_string();
    if e.field.as_deref() == Some("lambda") && e.message.starts_with("no wavelength") {
        msg.push_str(" (on this page: Reading options → λ (nm))");
    } else if e.field.as_deref() == Some("theta_i") && e.message.starts_with("no θi") {
        msg.push_str(" (on this page: Reading options → θi (°))");
    }
    msg
}

/// The full demo dataset (docs/demo-data.md), in the transfer encoding.
///
/// # Errors
/// Never for the built-in configuration.
#[wasm_bindgen]
pub fn generate_demo() -> Result<Vec<u8>, JsError> {
    let ds = specula_demo::generate(&specula_demo::DemoConfig::default()).map_err(js_error)?;
    Ok(crate::transfer::encode(&ds, ""))
}

/// Which models to fit and how, as the page's fit controls give it (JSON): the request of
/// `specula fit` / `specula compare`, resolved by specula-analysis, so the page's SSE
/// equals the CLI's for the same choices.
pub use specula_analysis::FitRequest;

/// Reads a [`FitRequest`] from the page's JSON.
///
/// # Errors
/// Bad JSON, an unknown field or an unknown name (the message lists the valid ones).
pub fn fit_request(json: &str) -> Result<FitRequest, String> {
    serde_json::from_str(json).map_err(|e| format!("fit request: {e}"))
}

/// A fit that failed, as the page lists it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitFailure {
    /// The curve.
    pub curve: CurveId,
    /// The model's name ([`specula_analysis::ModelSpec::name`]).
    pub model: String,
    /// The kind of failure, to group many by ([`specula_analysis::AnalysisError::kind`]).
    pub kind: String,
    /// The failure in words, with what to try ([`specula_analysis::AnalysisError::plain`]).
    pub reason: String,
    /// The technical error.
    pub error: String,
}

/// The result of one [`fit_batch`] call.
#[derive(Debug, Serialize)]
struct BatchResult {
    fits: Vec<CurveFit>,
    failures: Vec<FitFailure>,
    /// Per-curve comparison of the models (join the parts with [`join_comparison`]).
    comparison: Vec<CurveComparison>,
    models: Vec<String>,
    /// The request's point filter and, when it is active, what it did to each curve (in
    /// the order of the curves).
    filter: PointFilter,
    filtered: Vec<FilterCounts>,
}

/// Fits every requested model to every curve (a JSON array of curves, as
/// `Explorer::curves_json` gives them), after the request's point filter; the fits,
/// failures, per-curve comparison and the filter's counts (JSON).
///
/// # Errors
/// Bad JSON or a bad request.
#[wasm_bindgen]
pub fn fit_batch(curves: &str, request: &str) -> Result<String, JsError> {
    fit_batch_native(curves, request).map_err(|e| JsError::new(&e))
}

/// [`fit_batch`] with a plain error (native tests and benches call it).
///
/// # Errors
/// Bad JSON or a bad request.
pub fn fit_batch_native(curves: &str, request: &str) -> Result<String, String> {
    let curves: Vec<CurveData> = serde_json::from_str(curves).map_err(|e| e.to_string())?;
    fit_curves_batch(curves, request)
}

/// [`fit_batch`] of a batch's curves as the page hands them to its workers
/// ([`crate::transfer::encode_curves`]: columns, not JSON).
///
/// # Errors
/// A buffer that is not such a batch, or a bad request.
#[wasm_bindgen]
pub fn fit_batch_encoded(curves: &[u8], request: &str) -> Result<String, JsError> {
    fit_batch_encoded_native(curves, request).map_err(|e| JsError::new(&e))
}

/// [`fit_batch_encoded`] with a plain error (native tests and benches call it).
///
/// # Errors
/// As [`fit_batch_encoded`].
pub fn fit_batch_encoded_native(curves: &[u8], request: &str) -> Result<String, String> {
    fit_curves_batch(crate::transfer::decode_curves(curves)?, request)
}

/// The fits of [`fit_batch`] and [`fit_batch_encoded`], as JSON.
fn fit_curves_batch(mut curves: Vec<CurveData>, request: &str) -> Result<String, String> {
    let js_error = |e: serde_json::Error| e.to_string();
    let request = fit_request(request)?;
    let (specs, cfg) = request.resolve()?;
    let filtered = if request.filter.is_active() {
        curves.iter_mut().map(|c| request.filter.apply(c)).collect()
    } else {
        Vec::new()
    };
    let out = fit_curves_models(&curves, &specs, &cfg, &BatchControl::none());
    let comparison = comparison_from_fits(&curves, &specs, &out);
    let k = specs.len();
    let mut fits = Vec::new();
    let mut failures = Vec::new();
    for (i, r) in out.results.into_iter().enumerate() {
        match r {
            Some(Ok(f)) => fits.push(f),
            Some(Err(e)) => failures.push(FitFailure {
                curve: curves[i / k].id.clone(),
                model: specs[i % k].name(),
                kind: e.kind().to_string(),
                reason: e.plain(),
                error: e.to_string(),
            }),
            None => {}
        }
    }
    serde_json::to_string(&BatchResult {
        fits,
        failures,
        comparison: comparison.curves,
        models: comparison.models,
        filter: request.filter,
        filtered,
    })
    .map_err(js_error)
}

/// One line on how a fit's search went, as `specula fit` prints it: the starts, how many
/// reached the best SSE, the candidates screened and where the best came from.
pub fn search_line(search: &SearchSummary) -> Option<String> {
    search.line()
}

/// What a point filter dropped over a batch's curves, in one line (`None` when no filter
/// is set): `filters dropped 12 at |θr| ≥ 80°, 3 with BRDF < 0.0001 (… points in 2 curves,
/// 160 kept)`.
pub fn filter_line(filter: &PointFilter, counts: &[FilterCounts]) -> Option<String> {
    if !filter.is_active() {
        return None;
    }
    let sum = |f: fn(&FilterCounts) -> usize| counts.iter().map(f).sum::<usize>();
    let (a, b, kept, at) = (
        sum(|c| c.theta_r_max),
        sum(|c| c.min_brdf),
        sum(|c| c.kept),
        sum(|c| c.at_min_brdf),
    );
    let mut parts = Vec::new();
    if let Some(t) = filter.theta_r_max_deg {
        parts.push(format!("{a} at |θr| ≥ {t}°"));
    }
    if let Some(v) = filter.min_brdf_sr {
        parts.push(format!("{b} with BRDF < {v} sr⁻¹"));
    }
    let n = counts.len();
    let mut s = format!(
        "filters dropped {} ({} points in {n} curve{}, {kept} kept)",
        parts.join(", "),
        a + b + kept,
        if n == 1 { "" } else { "s" }
    );
    if at > 0 {
        s.push_str(&format!(
            "; {at} points exactly at the floor are kept (give a value just above it to drop them)"
        ));
    }
    Some(s)
}

/// Starting parameters for `model` on a curve (JSON), estimated from its shape — where the
/// sliders start.
///
/// # Errors
/// Bad JSON, a bad request, or a curve too poor to estimate from.
#[wasm_bindgen]
pub fn start_params(curve: &str, request: &str) -> Result<String, JsError> {
    let curve: CurveData = serde_json::from_str(curve).map_err(js_error)?;
    let specs = fit_request(request)
        .and_then(|r| r.specs())
        .map_err(|e| JsError::new(&e))?;
    let p = estimate_start(&curve, &specs[0]).map_err(js_error)?;
    serde_json::to_string(&p).map_err(js_error)
}

/// The free parameters of a model, by name, in the order of [`ModelParams::param_names`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelParameters {
    /// The names (`rho_d`, `rho_s`, `m`, …).
    pub names: Vec<&'static str>,
    /// Their values.
    pub values: Vec<f64>,
}

/// The free parameters of a model (JSON): [`ModelParameters`], `{"names": [...],
/// "values": [...]}`.
///
/// # Errors
/// Bad JSON or an invalid model.
#[wasm_bindgen]
pub fn model_parameters(params: &str) -> Result<String, JsError> {
    let p: ModelParams = serde_json::from_str(params).map_err(js_error)?;
    let out = ModelParameters {
        names: p.param_names(),
        values: p.params(),
    };
    serde_json::to_string(&out).map_err(js_error)
}

/// The model with its free parameters replaced by `values` (validated), as JSON.
///
/// # Errors
/// Bad JSON, the wrong number of values or a value out of its domain.
#[wasm_bindgen]
pub fn model_with(params: &str, values: &[f64]) -> Result<String, JsError> {
    let p: ModelParams = serde_json::from_str(params).map_err(js_error)?;
    let p = p.with_params(values).map_err(js_error)?;
    Model::new(p).map_err(js_error)?;
    serde_json::to_string(&p).map_err(js_error)
}

/// Fits as CSV, one row per fit: the curve, the model, each parameter and its standard
/// error, and the statistics.
///
/// # Errors
/// Never in practice (writing into memory).
pub fn fits_csv_of(fits: &[CurveFit]) -> Result<String, String> {
    let js_error = |e: csv::Error| e.to_string();
    let mut names: Vec<String> = Vec::new();
    for f in fits {
        for p in &f.report.params {
            if !names.contains(&p.name) {
                names.push(p.name.clone());
            }
        }
    }
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header = vec![
        "sample",
        "polarization",
        "lambda_nm",
        "theta_i_deg",
        "model",
    ]
    .into_iter()
    .map(String::from)
    .collect::<Vec<_>>();
    for n in &names {
        header.push(n.clone());
        header.push(format!("{n}_stderr"));
    }
    header.extend(["sse", "rmse", "aic", "bic", "n_used"].map(String::from));
    // The uncertainty split (docs/formats.md): statistical, systematic (empty when not
    // characterised: the fit had no σ_run), combined, U (k = 2); the curve's shared shift.
    for n in &names {
        for part in ["u_stat", "u_sys", "u_c", "U"] {
            header.push(format!("{n}_{part}"));
        }
    }
    header.extend(["systematic", "shared_shift"].map(String::from));
    w.write_record(&header).map_err(js_error)?;
    for f in fits {
        let mut row = vec![
            f.id.sample.clone(),
            f.id.polarization.name().to_string(),
            f.id.lambda_nm.to_string(),
            f.id.theta_i_deg.to_string(),
            f.model_name.clone(),
        ];
        for n in &names {
            let p = f.report.params.iter().find(|p| &p.name == n);
            row.push(p.map_or(String::new(), |p| p.value.to_string()));
            row.push(
                p.and_then(|p| p.stderr)
                    .map_or(String::new(), |e| e.to_string()),
            );
        }
        row.extend([
            f.report.sse.to_string(),
            f.report.rmse.to_string(),
            f.report.aic.to_string(),
            f.report.bic.to_string(),
            f.n_used.to_string(),
        ]);
        let u = &f.uncertainty;
        let text = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
        for n in &names {
            match u.param(n) {
                Some(p) => {
                    row.extend([p.statistical, p.systematic, p.combined, p.expanded].map(text))
                }
                None => row.extend(std::iter::repeat_n(String::new(), 4)),
            }
        }
        row.push(
            if u.shared_component {
                "characterised"
            } else {
                "not characterised"
            }
            .to_string(),
        );
        row.push(
            u.shared_shift
                .iter()
                .map(f64::to_string)
                .collect::<Vec<_>>()
                .join(" "),
        );
        w.write_record(&row).map_err(js_error)?;
    }
    let bytes = w.into_inner().map_err(|e| e.to_string())?;
    String::from_utf8(bytes).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The worker's parse of the binary export (detected by its magic, or named)
    /// gives the page the very dataset, bytes for bytes, that the CSV gives.
    #[test]
    fn the_binary_file_opens_as_the_csv_does() {
        let mut cfg = specula_demo::DemoConfig::default();
        cfg.plan.wavelengths_nm = specula_protocol::Steps::List(vec![1200.0, 1550.0]);
        let ds = specula_demo::generate(&cfg).unwrap();
        let (mut csv, mut sdb) = (Vec::new(), Vec::new());
        specula_data::write(&ds, Format::Csv, &mut csv).unwrap();
        specula_data::write(&ds, Format::Binary, &mut sdb).unwrap();
        let from_csv = parse_with("demo.csv", &csv, "", &mut |_| {}).unwrap();
        let rows = crate::transfer::Decoder::new(from_csv.clone())
            .unwrap()
            .len();
        assert_eq!(
            rows,
            4 * 2 * 2 * 1493,
            "4 samples × 2 analyzers × 2 λ × 1493 angle pairs"
        );
        for (name, options) in [
            ("demo.sdb", ""),
            ("upload", ""),
            ("x", r#"{"format":"sdb"}"#),
        ] {
            let got = parse_with(name, &sdb, options, &mut |_| {}).unwrap();
            assert!(got == from_csv, "{name} {options}: not the CSV's dataset");
        }
    }

    /// The page's parallel parse: the first part with the header in one worker, the others
    /// in theirs, their bytes joined in the first: the dataset and summary (warnings) that
    /// one worker's parse gives, the same first error, and `None` where the page must
    /// parse in one worker.
    #[test]
    fn a_csv_read_in_parts_by_workers_opens_as_one_worker_reads_it() {
        let mut cfg = specula_demo::DemoConfig::default();
        cfg.plan.wavelengths_nm = specula_protocol::Steps::List(vec![1200.0, 1550.0]);
        let ds = specula_demo::generate(&cfg).unwrap();
        let mut csv = Vec::new();
        specula_data::write(&ds, Format::Csv, &mut csv).unwrap();
        // Warnings for the summary: two BRDF ≤ 0, one in each of two later parts.
        let text = String::from_utf8(csv).unwrap();
        let mut lines: Vec<String> = text.lines().map(String::from).collect();
        let n = lines.len();
        for at in [n / 2, n - 3] {
            let mut f: Vec<String> = lines[at].split(',').map(String::from).collect();
            let b = f.len() - 2;
            f[b] = "-0.01".into();
            lines[at] = f.join(",");
        }
        let csv = (lines.join("\n") + "\n").into_bytes();
        // As the page cuts (app.js `csvCuts`): just after the first line feed at or past
        // each k/n of the file.
        let cut = |bytes: &[u8], parts: usize| -> Vec<usize> {
            let mut at = vec![0];
            for k in 1..parts {
                let t = (bytes.len() * k / parts).max(*at.last().unwrap());
                if let Some(i) = bytes[t..].iter().position(|&b| b == b'\n') {
                    at.push(t + i + 1);
                }
            }
            at.push(bytes.len());
            at
        };
        let by_parts = |bytes: &[u8], parts: usize| -> Result<Option<Vec<u8>>, String> {
            let at = cut(bytes, parts);
            let last = at.len() - 2;
            let mut seen = 0;
            let Some(mut first) =
                csv_first("m.csv", &bytes[..at[1]], "", last == 0, &mut |d| seen = d)?
            else {
                return Ok(None);
            };
            assert_eq!(seen, at[1], "progress to the first part's end");
            let head = &bytes[..at[1].min(1 << 20)];
            for k in 1..=last {
                let p = csv_part_bytes("m.csv", head, &bytes[at[k]..at[k + 1]], "", k == last)?;
                first.add_part(&p)?;
            }
            first.finish_parts()
        };
        let one = parse_with("m.csv", &csv, "", &mut |_| {}).unwrap();
        let (_, summary) = crate::transfer::decode(&one).unwrap();
        assert!(summary.contains("non_positive_brdf"), "{summary}");
        for parts in [1, 2, 3, 4] {
            let got = by_parts(&csv, parts)
                .unwrap()
                .expect("the demo CSV reads in parts");
            assert!(got == one, "{parts} parts: not one worker's dataset");
        }
        // A bad number in the third of four parts: one worker's message.
        let mut bad = lines.clone();
        bad[n * 3 / 4 + 5] = bad[n * 3 / 4 + 5].replacen(",1", ",1x", 1);
        let bad = (bad.join("\n") + "\n").into_bytes();
        let want = parse_with("m.csv", &bad, "", &mut |_| {}).unwrap_err();
        assert!(
            want.starts_with(&format!("m.csv:{}:", n * 3 / 4 + 6)),
            "{want}"
        );
        assert_eq!(by_parts(&bad, 4).unwrap_err(), want);
        // A quoted field in a later part; not a CSV (the binary format, asked for as
        // columns): the page parses in one worker.
        let quoted = String::from_utf8(csv.clone()).unwrap();
        let q = quoted.len() * 2 / 3;
        let q = q + quoted[q..].find(",s,").unwrap();
        let quoted = format!("{},\"s\",{}", &quoted[..q], &quoted[q + 3..]);
        assert!(by_parts(quoted.as_bytes(), 2).unwrap().is_none());
        let mut sdb = Vec::new();
        specula_data::write(&ds, Format::Binary, &mut sdb).unwrap();
        assert!(
            csv_first("m.sdb", &sdb, "", true, &mut |_| {})
                .unwrap()
                .is_none()
        );
        assert!(reads_as_csv("m.csv", &csv[..1 << 16], ""));
        assert!(
            reads_as_csv("upload", &csv[..1 << 16], ""),
            "by its content"
        );
        assert!(!reads_as_csv("m.sdb", &sdb[..1 << 16], ""));
        assert!(!reads_as_csv(
            "m.csv",
            &csv[..1 << 16],
            r#"{"format":"columns"}"#
        ));
        assert!(!reads_as_csv(
            "m.csv",
            &csv[..1 << 16],
            r#"{"format":"nope"}"#
        ));
        let cols = r#"{"format":"columns"}"#;
        assert!(
            csv_first("m.csv", &csv, cols, true, &mut |_| {})
                .unwrap()
                .is_none()
        );
    }

    #[test]
    fn a_dropped_merl_file_opens_as_in_plane_curves_with_progress() {
        use specula_data::merl::{FILE_BYTES, MerlGrid, write_merl};
        // A full-size synthetic MERL file (no real one is on this machine): a constant
        // 0.1 sr⁻¹ wherever the cell's directions are above the horizon.
        let grid = MerlGrid::from_fn(|_, _| Some(0.1));
        let mut bytes = Vec::new();
        write_merl(&grid, &mut bytes).unwrap();
        let mut seen = Vec::new();
        let out = parse_with("gold-paint.binary", &bytes, "", &mut |d| seen.push(d)).unwrap();
        assert_eq!(seen.last(), Some(&FILE_BYTES));
        assert_eq!(seen.len(), 3);
        let (ds, summary) = crate::transfer::decode(&out).unwrap();
        assert_eq!(ds.samples()[0].id, "gold-paint");
        assert_eq!(ds.wavelengths_nm(), vec![435.8, 546.1, 700.0]);
        assert_eq!(ds.theta_i_values_deg().len(), 15);
        assert!(summary.contains("MERL"), "{summary}");
        assert!(ds.brdf().iter().all(|&f| (f - 0.1).abs() < 1e-12));
        // Detected by its header under another name; a .binary that is not MERL is a
        // located error.
        assert!(parse_with("upload", &bytes, "", &mut |_| {}).is_ok());
        let e = parse_with("x.binary", &bytes[..100], "", &mut |_| {}).unwrap_err();
        assert!(e.contains("x.binary") && e.contains("truncated"), "{e}");
    }

    #[test]
    fn the_page_s_request_is_the_library_s() {
        // The fields app.js's `request()` sends, as it sends them.
        let r = fit_request(
            r#"{"models":["beckmann","mix"],"normalization":"standard","fresnel":"nk","shadowing":"smith-ggx","scale":"linear","weighted":false,"starts":4,"limits":{"m":{"max":0.3}},"filter":{}}"#,
        )
        .unwrap();
        let (specs, cfg) = r.resolve().unwrap();
        assert_eq!(specs.len(), 2);
        assert_eq!(
            specs[1].name(),
            "mix(beckmann+paper-exp)/standard/nk/smith-ggx"
        );
        assert_eq!(cfg.search, specula_analysis::Search::with_starts(4));
        assert_eq!(cfg.limits.m.max, Some(0.3));
        // The defaults are `specula fit`'s.
        assert_eq!(fit_request("{}").unwrap(), FitRequest::default());
    }

    #[test]
    fn any_pair_and_all_resolve_to_two_lobe_specs() {
        use specula_analysis::Family;
        use specula_brdf::Distribution::{
            Beckmann, Ggx, PaperExponential as PaperExp, ScatmechExponential as ScatmechExp,
        };
        let r: FitRequest = serde_json::from_str(
            r#"{"models":["beckmann+ggx","ggx+scatmech-exp","mix"],"normalization":"standard","fresnel":"nk"}"#,
        )
        .unwrap();
        let (specs, _) = r.resolve().unwrap();
        let families: Vec<Family> = specs.iter().map(|s| s.family).collect();
        assert_eq!(
            families,
            vec![
                Family::Mix(Beckmann, Ggx),
                Family::Mix(Ggx, ScatmechExp),
                Family::Mix(Beckmann, PaperExp)
            ]
        );
        for s in &specs {
            assert_eq!(s.normalization, specula_brdf::Normalization::Microfacet);
            assert_eq!(s.fresnel, specula_analysis::FresnelSpec::ComplexNk);
            // Two lobes: the second lobe's ρs2 and m2 are parameters like the others.
            let names = s.template().param_names();
            for p in ["rho_d", "rho_s", "m", "rho_s2", "m2", "n", "k"] {
                assert!(names.contains(&p), "{}: {names:?}", s.name());
            }
        }
        // `all` and `pairs` (the page's "all single lobes and pairs"): the 4 single lobes
        // and the C(4,2) + 4 = 10 pairs, each once (a model also named on its own, and mix,
        // the pair beckmann+paper-exp, are not repeated).
        let r = fit_request(r#"{"models":["ggx","all","pairs"]}"#).unwrap();
        let (specs, _) = r.resolve().unwrap();
        assert_eq!(specs.len(), 14);
        assert_eq!(specs[0].family, Family::Single(Ggx));
        let singles = specs
            .iter()
            .filter(|s| matches!(s.family, Family::Single(_)))
            .count();
        assert_eq!(singles, 4);
        assert!(
            specs
                .iter()
                .any(|s| s.family == Family::Mix(PaperExp, PaperExp))
        );
        for bad in [r#"["beckmann+voigt"]"#, r#"["beckmann+ggx+ggx+ggx"]"#] {
            let e = fit_request(&format!(r#"{{"models":{bad}}}"#)).unwrap_err();
            assert!(e.contains("two or three of them joined by +"), "{bad}: {e}");
        }
        // A triple, as the page's three-lobe picker sends it: ρs3 and m3 after m2.
        let r = fit_request(r#"{"models":["beckmann+ggx+paper-exp"],"limits":{"m3":{"min":0.3}}}"#)
            .unwrap();
        let (specs, cfg) = r.resolve().unwrap();
        assert_eq!(specs[0].family, Family::Triple(Beckmann, Ggx, PaperExp));
        assert_eq!(
            specs[0].template().param_names(),
            ["rho_d", "rho_s", "m", "rho_s2", "m2", "rho_s3", "m3", "n"]
        );
        assert_eq!(cfg.limits.m3.min, Some(0.3));
    }

    #[test]
    fn the_point_filter_is_read_checked_and_applied_before_fitting() {
        let r = fit_request(r#"{"filter":{"theta_r_max_deg":80,"min_brdf_sr":1e-4}}"#).unwrap();
        assert_eq!(r.filter.theta_r_max_deg, Some(80.0));
        assert_eq!(r.filter.min_brdf_sr, Some(1e-4));
        r.resolve().unwrap();
        assert!(!FitRequest::default().filter.is_active());
        let r = fit_request(r#"{"filter":{"theta_r_max_deg":0}}"#).unwrap();
        assert!(r.resolve().unwrap_err().contains("theta_r_max"));

        // Five points, by hand: ±85° go (|θr| ≥ 80°), 1e-5 sr⁻¹ at -60° goes (< 1e-4), and
        // 0° and 60° stay, 60° exactly at the floor.
        let curve = serde_json::json!([{
            "id": {"sample": "A", "polarization": "s", "lambda_nm": 1550.0, "theta_i_deg": 30.0},
            "theta_r_deg": [-85.0, -60.0, 0.0, 60.0, 85.0],
            "brdf": [1.0, 1e-5, 1.0, 1e-4, 1.0],
            "sigma": [null, null, null, null, null],
            "out_of_plane": 0
        }]);
        let out = fit_batch_native(
            &curve.to_string(),
            r#"{"models":["beckmann"],"filter":{"theta_r_max_deg":80,"min_brdf_sr":1e-4}}"#,
        )
        .unwrap();
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(
            v["filtered"],
            serde_json::json!([{"theta_r_max": 2, "min_brdf": 1, "at_min_brdf": 1, "kept": 2}])
        );
        // Two points are too few for the four free parameters (ρd, ρs, m, n): a failure, not a panic.
        assert_eq!(v["fits"].as_array().unwrap().len(), 0);
        assert_eq!(v["failures"].as_array().unwrap().len(), 1);
        // Said in a scientist's words, with the kind to group many failures by.
        assert_eq!(v["failures"][0]["kind"], "too_few_points");
        assert!(
            v["failures"][0]["reason"]
                .as_str()
                .unwrap()
                .starts_with("too few points: 2 left for 4 free parameters — relax"),
            "{}",
            v["failures"][0]["reason"]
        );
        let counts: Vec<FilterCounts> = serde_json::from_value(v["filtered"].clone()).unwrap();
        let filter: PointFilter = serde_json::from_value(v["filter"].clone()).unwrap();
        assert_eq!(
            filter_line(&filter, &counts).unwrap(),
            "filters dropped 2 at |θr| ≥ 80°, 1 with BRDF < 0.0001 sr⁻¹ (5 points in 1 curve, \
             2 kept); 1 points exactly at the floor are kept (give a value just above it to \
             drop them)"
        );
        assert_eq!(filter_line(&PointFilter::default(), &[]), None);
    }

    #[test]
    fn a_filtered_fit_uses_only_the_points_kept() {
        let ds = crate::Figure1::default().dataset().unwrap();
        let mut ex = crate::Explorer::new();
        let h = ex.add("demo", ds, String::new());
        let sel = crate::explorer::CurveSelection {
            samples: vec!["4#".into()],
            pols: vec!["s".into()],
            lambda_nm: Some(1550.0),
            theta_i_deg: Some(30.0),
        };
        let curves = ex.curves_of(h, &sel).unwrap();
        let grazing = curves[0]
            .theta_r_deg
            .iter()
            .filter(|t| t.abs() >= 70.0)
            .count();
        assert!(grazing > 0);
        let n = curves[0].len();
        let out = fit_batch_native(
            &serde_json::to_string(&curves).unwrap(),
            r#"{"models":["beckmann"],"starts":1,"filter":{"theta_r_max_deg":70}}"#,
        )
        .unwrap();
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["filtered"][0]["theta_r_max"], grazing);
        assert_eq!(v["filtered"][0]["kept"], n - grazing);
        let used = v["fits"][0]["n_used"].as_u64().unwrap() as usize;
        assert!(used <= n - grazing, "{used} used of {} kept", n - grazing);
        let fit: CurveFit = serde_json::from_value(v["fits"][0].clone()).unwrap();
        let line = search_line(&fit.search).unwrap();
        assert!(
            line.starts_with("search: 1 start (1 at the best SSE"),
            "{line}"
        );
    }

    #[test]
    fn parsing_reports_its_progress_to_the_end() {
        let mut text = String::from(
            "sample,theta_i_deg,phi_i_deg,theta_r_deg,phi_r_deg,lambda_nm,polarization,brdf_sr\n",
        );
        for i in 0..200_000 {
            text.push_str(&format!(
                "A,30,0,{},180,1550,s,0.5\n",
                f64::from(i % 170) * 0.5 - 42.0 + f64::from(i / 170) * 1e-6
            ));
        }
        let mut seen = Vec::new();
        let out = parse_with("big.csv", text.as_bytes(), "", &mut |n| seen.push(n)).unwrap();
        let (ds, _) = crate::transfer::decode(&out).unwrap();
        assert_eq!(ds.len(), 200_000);
        assert!(seen.len() >= 2, "{seen:?}");
        assert!(seen.windows(2).all(|w| w[0] < w[1]), "increasing");
        assert_eq!(
            *seen.last().unwrap(),
            text.len(),
            "the last report is the whole file"
        );
    }

    #[test]
    fn the_reading_options_wavelength_applies_to_a_bsdf_and_its_absence_says_where_to_give_it() {
        // A Monochrome table without a `#specula lambda_nm` line.
        let bsdf = "Source Measured\nSymmetry PlaneSymmetrical\nSpectralContent Monochrome\n\
                    ScatterType BRDF\nSampleRotation 1\n0\nAngleOfIncidence 1\n30\n\
                    ScatterAzimuth 2\n0 180\nScatterRadial 2\n0 5\n\nMonochrome\nDataBegin\n\
                    1 0.5\n1 0.5\nDataEnd\n";
        let e = parse_with("scan.bsdf", bsdf.as_bytes(), "", &mut |_| {}).unwrap_err();
        assert!(
            e.contains("no wavelength") && e.contains("Reading options → λ (nm)"),
            "{e}"
        );
        assert!(e.contains("#specula lambda_nm 1550"), "{e}");
        assert!(!e.contains("ZemaxReadOptions"), "{e}");
        let out = parse_with(
            "scan.bsdf",
            bsdf.as_bytes(),
            r#"{"lambda_nm": 633}"#,
            &mut |_| {},
        )
        .unwrap();
        let (ds, _) = crate::transfer::decode(&out).unwrap();
        assert_eq!(ds.wavelengths_nm(), vec![633.0]);
        assert_eq!(ds.len(), 3);
    }

    #[test]
    fn unknown_choices_are_named_in_the_error() {
        let curve = r#"[{"id": {"sample": "A", "polarization": "s", "lambda_nm": 1550.0, "theta_i_deg": 30.0},
            "theta_r_deg": [0.0], "brdf": [1.0], "sigma": [null], "out_of_plane": 0}]"#;
        for (field, bad, valid) in [
            (
                "models",
                r#"["voigt"]"#,
                "beckmann, paper-exp, scatmech-exp, ggx, mix",
            ),
            ("normalization", r#""odd""#, "`paper` or `standard`"),
            ("fresnel", r#""x""#, "`n`, `nk`, `al-rakic`"),
            ("shadowing", r#""y""#, "`v-cavity`, `smith-beckmann`"),
            ("scale", r#""z""#, "`log` or `linear`"),
        ] {
            let e = fit_batch_native(curve, &format!("{{\"{field}\":{bad}}}")).unwrap_err();
            assert!(e.starts_with("fit request: unknown"), "{field}: {e}");
            assert!(e.contains(valid), "{field}: {e}");
        }
        let e = fit_batch_native(curve, r#"{"models":[]}"#).unwrap_err();
        assert_eq!(e, "models: choose at least one model");
    }

    #[test]
    fn a_failure_and_the_model_parameters_are_typed_answers() {
        // Two points for four free parameters: one failure, with the shape explorer.rs reads.
        let curve = r#"[{"id": {"sample": "A", "polarization": "s", "lambda_nm": 1550.0, "theta_i_deg": 30.0},
            "theta_r_deg": [0.0, 10.0], "brdf": [1.0, 0.5], "sigma": [null, null], "out_of_plane": 0}]"#;
        let out = fit_batch_native(curve, r#"{"models":["paper-exponential"]}"#).unwrap();
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let f: FitFailure = serde_json::from_value(v["failures"][0].clone()).unwrap();
        assert_eq!(
            f.model, "paper-exp",
            "the canonical name, not the alias asked for"
        );
        assert_eq!(f.kind, "too_few_points");
        assert_eq!(f.curve.sample, "A");
        assert_eq!(v["models"], serde_json::json!(["paper-exp"]));
        let p = ModelParams::paper(specula_brdf::Distribution::Beckmann, 0.01, 0.3, 0.1, 2.0);
        let out = model_parameters(&serde_json::to_string(&p).unwrap()).unwrap();
        assert_eq!(
            serde_json::from_str::<serde_json::Value>(&out).unwrap(),
            serde_json::json!({"names": ["rho_d", "rho_s", "m", "n"], "values": [0.01, 0.3, 0.1, 2.0]})
        );
    }

    /// The batch answers keep the shape app.js reads (`batch_add`'s counts, `batch_end`'s
    /// fits with their worded lines and the comparison without per-curve rows).
    #[test]
    fn a_batch_s_answers_keep_the_page_s_shape() {
        let ds = crate::Figure1::default().dataset().unwrap();
        let mut ex = crate::Explorer::new();
        let h = ex.add("demo", ds, String::new());
        let sel = r#"{"samples":["4#"],"pols":["s","p"],"lambda_nm":1550,"theta_i_deg":30}"#;
        let n = ex.batch_begin(h, sel).unwrap();
        assert_eq!(n, 2);
        let curves = ex.batch_curves_encoded(0, n);
        let request = r#"{"models":["beckmann","paper-exp"],"starts":1}"#;
        let part = fit_batch_encoded_native(&curves, request).unwrap();
        // The same fits as from the curves' JSON.
        let json = ex.curves_json(h, sel).unwrap();
        assert_eq!(part, fit_batch_native(&json, request).unwrap());
        let counts: serde_json::Value =
            serde_json::from_str(&ex.batch_add(&part).unwrap()).unwrap();
        assert_eq!(counts, serde_json::json!({"fits": 4, "failures": 0}));
        let end: serde_json::Value =
            serde_json::from_str(&ex.batch_end(10, false).unwrap()).unwrap();
        let keys = |v: &serde_json::Value| -> Vec<String> {
            v.as_object().unwrap().keys().cloned().collect()
        };
        assert_eq!(
            keys(&end),
            [
                "comparison",
                "failure_groups",
                "filtered",
                "first",
                "fits",
                "n_failures",
                "n_fits",
                "warned"
            ]
        );
        assert_eq!(end["n_fits"], 4);
        assert_eq!(end["fits"].as_array().unwrap().len(), 4);
        let fit = &end["first"];
        assert!(
            fit["search_text"]
                .as_str()
                .unwrap()
                .starts_with("search: 1 start")
        );
        assert!(fit["stats_text"].is_string() && fit["flags"].is_object());
        assert_eq!(fit["model_name"], "beckmann");
        // The fit's own fields, flattened beside the worded ones.
        let _: CurveFit = serde_json::from_value(fit.clone()).unwrap();
        let c = &end["comparison"];
        assert_eq!(
            keys(c),
            [
                "cancelled",
                "groups",
                "models",
                "n_curves",
                "n_done",
                "n_total",
                "samples",
                "table"
            ]
        );
        assert_eq!(c["models"], serde_json::json!(["beckmann", "paper-exp"]));
        assert_eq!(
            (c["n_curves"].as_u64(), c["n_done"].as_u64()),
            (Some(2), Some(4))
        );
    }
}
