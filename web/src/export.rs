//! Exports, computed off the page's thread: a fitted model tabulated as a Zemax `.bsdf`
//! (with its λ, analyzer and directional albedo, and a warning when the model reflects
//! more light than it receives), and the dataset CSV / JSON written by a worker piece by
//! piece as the page hands it the rows ([`Explorer::export_rows`] on the page,
//! [`DatasetWriter`] in the worker), so that no step on the page's thread handles the
//! whole dataset.

use specula_brdf::{Model, ModelParams, Normalization, Polarization};
use specula_data::{DatasetBuilder, Format, PointWriter, Sample};
use wasm_bindgen::prelude::*;

use crate::explorer::Explorer;

/// The version of the fit documents the page writes (`specula-fit`,
/// `specula-fit-material`): the CLI's `SCHEMA_VERSION`.
pub const FIT_SCHEMA_VERSION: u32 = 1;

/// The incidences of a model `.bsdf`, degrees: 0–80 step 5.
fn bsdf_incidences_deg() -> Vec<f64> {
    (0..=16).map(|i| f64::from(i) * 5.0).collect()
}

fn parse_model(params: &str) -> Result<Model, String> {
    let p: ModelParams = serde_json::from_str(params).map_err(|e| format!("model: {e}"))?;
    Model::new(p).map_err(|e| format!("model: {e}"))
}

fn parse_pol(pol: &str) -> Result<Polarization, String> {
    specula_data::parse_polarization(pol.as_bytes())
        .ok_or_else(|| format!("unknown analyzer {pol:?} (s, p, unpolarized)"))
}

/// Why a model's albedo exceeds 1, in words: each cause that applies.
fn why_not_conserved(p: &ModelParams) -> String {
    let rho_s: f64 = p.lobes().map(|l| l.rho_s).sum();
    let mut why = Vec::new();
    if p.rho_d > 1.0 {
        why.push(format!(
            "its diffuse reflectance ρd = {:.3} alone exceeds 1",
            p.rho_d
        ));
    }
    if p.normalization == Normalization::Paper {
        why.push(
            "the paper's Eq. (2) normalization does not conserve energy (the standard \
             microfacet normalization does)"
                .into(),
        );
    } else if p.rho_d <= 1.0 && p.rho_d + rho_s > 1.0 {
        why.push(format!("ρd + ρs = {:.3} exceeds 1", p.rho_d + rho_s));
    }
    if why.is_empty() {
        why.push("the model does not conserve energy".into());
    }
    why.join("; ")
}

/// A percentage as the page shows it: `349 %`, `100.4 %`.
fn percent(albedo: f64) -> String {
    let p = 100.0 * albedo;
    if p >= 110.0 {
        format!("{p:.0} %")
    } else {
        format!("{p:.1} %")
    }
}

/// The largest albedo of `albedos` (θi, ρ) and, when it exceeds 1, the warning the page
/// shows: "this model reflects 349 % of the incident light at θi = 40° (s, 1550 nm): …".
fn energy_warning(
    params: &ModelParams,
    albedos: &[(f64, f64)],
    lambda_nm: f64,
    pol: Polarization,
) -> Option<String> {
    let &(ti, rho) = albedos.iter().max_by(|a, b| a.1.total_cmp(&b.1))?;
    (rho > 1.0).then(|| {
        format!(
            "this model reflects {} of the incident light at θi = {ti}° ({}, {lambda_nm} nm; \
             directional albedo {rho:.3}): {}",
            percent(rho),
            pol.name(),
            why_not_conserved(params)
        )
    })
}

/// A model `.bsdf` and what the page says about it.
#[derive(Debug, Clone)]
pub struct ModelBsdf {
    /// The file.
    pub text: String,
    /// The directional albedo at each tabulated incidence: (θi in degrees, ρ).
    pub albedo: Vec<(f64, f64)>,
    /// The energy warning (also a comment line of the file), when an albedo exceeds 1.
    pub warning: Option<String>,
}

/// A fitted model tabulated as a Zemax/Ansys `.bsdf` (θi 0–80° step 5, azimuth 0–180°
/// step 5 about the specular direction, radial angle 0–89° step 1) at `lambda_nm` for one
/// analyzer, with `#specula lambda_nm` and `#specula polarization` lines (the page and
/// `specula` read it back as it was fitted) and the directional albedo of every incidence
/// ([`Model::directional_albedo`]) in comments, with a warning line when one exceeds 1.
///
/// # Errors
/// Bad JSON, an invalid model, analyzer or wavelength.
pub fn model_bsdf_native(params: &str, lambda_nm: f64, pol: &str) -> Result<ModelBsdf, String> {
    let model = parse_model(params)?;
    let pol = parse_pol(pol)?;
    let aoi = bsdf_incidences_deg();
    let mut albedo = Vec::with_capacity(aoi.len());
    for &ti in &aoi {
        let a = model
            .directional_albedo(ti, lambda_nm, pol)
            .map_err(|e| format!("the model's albedo at θi = {ti}°: {e}"))?;
        albedo.push((ti, a.value));
    }
    let az: Vec<f64> = (0..=36).map(|i| f64::from(i) * 5.0).collect();
    let radial: Vec<f64> = (0..=89).map(f64::from).collect();
    let mut table = specula_data::BsdfTable::from_model(
        lambda_nm,
        &aoi,
        &az,
        &radial,
        specula_data::RadialConvention::AngleDeg,
        specula_data::zemax::Symmetry::PlaneSymmetrical,
        |ti, pi, tr, pr| {
            specula_brdf::Geometry::new(ti, pi, tr, pr)
                .and_then(|g| model.eval(&g, lambda_nm, pol))
                .unwrap_or(0.0)
        },
    );
    let warning = energy_warning(model.params(), &albedo, lambda_nm, pol);
    let c = &mut table.comments;
    c.insert(
        0,
        " A fitted model tabulated by Specula (docs/formats.md)".into(),
    );
    c.push(format!("specula polarization {}", pol.name()));
    c.push(
        " Directional albedo (Nicodemus 1977), the fraction of the incident light reflected, \
         at each AngleOfIncidence:"
            .into(),
    );
    c.push(format!(
        " albedo {}",
        albedo
            .iter()
            .map(|(ti, r)| format!("{ti}:{r:.4}"))
            .collect::<Vec<_>>()
            .join(" ")
    ));
    if let Some(w) = &warning {
        // ASCII, for optical design software.
        c.push(format!(
            " WARNING: {}",
            w.replace("θi", "AOI")
                .replace('°', " deg")
                .replace("ρd", "rho_d")
                .replace("ρs", "rho_s")
        ));
    }
    let mut out = Vec::new();
    table.write(&mut out).map_err(|e| e.to_string())?;
    let text = String::from_utf8(out).map_err(|e| e.to_string())?;
    Ok(ModelBsdf {
        text,
        albedo,
        warning,
    })
}

/// [`model_bsdf_native`] for the worker: the file, its albedos and its warning.
///
/// # Errors
/// As [`model_bsdf_native`].
#[wasm_bindgen]
pub fn model_bsdf(params: &str, lambda_nm: f64, pol: &str) -> Result<ModelBsdfFile, JsError> {
    model_bsdf_native(params, lambda_nm, pol)
        .map(ModelBsdfFile)
        .map_err(|e| JsError::new(&e))
}

/// What [`model_bsdf`] made.
#[wasm_bindgen]
#[derive(Debug)]
pub struct ModelBsdfFile(ModelBsdf);

#[wasm_bindgen]
impl ModelBsdfFile {
    /// The `.bsdf` file.
    pub fn text(&self) -> String {
        self.0.text.clone()
    }

    /// The energy warning, when the albedo of an incidence exceeds 1.
    pub fn warning(&self) -> Option<String> {
        self.0.warning.clone()
    }

    /// The tabulated incidences, degrees.
    pub fn incidences_deg(&self) -> Vec<f64> {
        self.0.albedo.iter().map(|a| a.0).collect()
    }

    /// The directional albedo at each of them.
    pub fn albedo(&self) -> Vec<f64> {
        self.0.albedo.iter().map(|a| a.1).collect()
    }
}

/// The directional albedo ρ(θi) = ∫ f cos θr dΩr of a model (JSON, as the fits give
/// `params`) at `lambda_nm`, incidence `theta_i_deg` and analyzer `pol` (`s`, `p`,
/// `unpolarized`): the fraction of the incident light it reflects.
///
/// # Errors
/// Bad JSON, an invalid model, analyzer, wavelength or incidence.
#[wasm_bindgen]
pub fn model_albedo(
    params: &str,
    lambda_nm: f64,
    theta_i_deg: f64,
    pol: &str,
) -> Result<f64, JsError> {
    model_albedo_native(params, lambda_nm, theta_i_deg, pol).map_err(|e| JsError::new(&e))
}

/// [`model_albedo`] with a plain error.
///
/// # Errors
/// As [`model_albedo`].
pub fn model_albedo_native(
    params: &str,
    lambda_nm: f64,
    theta_i_deg: f64,
    pol: &str,
) -> Result<f64, String> {
    let model = parse_model(params)?;
    let pol = parse_pol(pol)?;
    model
        .directional_albedo(theta_i_deg, lambda_nm, pol)
        .map(|a| a.value)
        .map_err(|e| format!("the model's albedo at θi = {theta_i_deg}°: {e}"))
}

/// The albedo as the fit panel words it: `directional albedo 0.912 at θi = 30°` or, above
/// 1, the energy warning.
///
/// # Errors
/// As [`model_albedo`].
#[wasm_bindgen]
pub fn model_albedo_text(
    params: &str,
    lambda_nm: f64,
    theta_i_deg: f64,
    pol: &str,
) -> Result<String, JsError> {
    let rho =
        model_albedo_native(params, lambda_nm, theta_i_deg, pol).map_err(|e| JsError::new(&e))?;
    let p = parse_model(params).map_err(|e| JsError::new(&e))?;
    let pol = parse_pol(pol).map_err(|e| JsError::new(&e))?;
    Ok(
        energy_warning(p.params(), &[(theta_i_deg, rho)], lambda_nm, pol)
            .unwrap_or_else(|| format!("directional albedo {rho:.3} at θi = {theta_i_deg}°")),
    )
}

/// A piece of an export written on the page's thread: its text, and whether it is the last.
#[wasm_bindgen]
#[derive(Debug, Clone, PartialEq)]
pub struct ExportPiece {
    text: String,
    done: bool,
}

#[wasm_bindgen]
impl ExportPiece {
    /// The piece's text.
    pub fn text(&self) -> String {
        self.text.clone()
    }

    /// Whether this piece ends the file.
    pub fn done(&self) -> bool {
        self.done
    }
}

/// Fits `start .. start + count` of `fits` (of the dataset `input`) as a piece of their
/// file: `json` — the document `{"fits": [...], "input", "schema": "specula-fit",
/// "version": 1}`, pretty-printed as `serde_json::to_string_pretty` does, the first piece
/// opening it and the last closing it — or `csv` ([`crate::work::fits_csv_of`], whole in
/// the first piece: a row per fit is small).
///
/// # Errors
/// An unknown format.
pub fn fits_piece(
    input: &str,
    fits: &[specula_analysis::CurveFit],
    format: &str,
    start: usize,
    count: usize,
) -> Result<ExportPiece, String> {
    match format {
        "json" => {
            let end = start.saturating_add(count).min(fits.len());
            let start = start.min(end);
            let mut text = String::new();
            if start == 0 {
                text.push_str(if fits.is_empty() {
                    "{\n  \"fits\": []"
                } else {
                    "{\n  \"fits\": ["
                });
            }
            for (i, f) in fits[start..end].iter().enumerate() {
                text.push_str(if start + i == 0 { "\n    " } else { ",\n    " });
                let one = serde_json::to_string_pretty(f).map_err(|e| e.to_string())?;
                // JSON strings hold no raw newline: each line is indented two levels.
                text.push_str(&one.replace('\n', "\n    "));
            }
            let done = end == fits.len();
            if done {
                if !fits.is_empty() {
                    text.push_str("\n  ]");
                }
                let input = serde_json::to_string(input).map_err(|e| e.to_string())?;
                text.push_str(&format!(
                    ",\n  \"input\": {input},\n  \"schema\": \"specula-fit\",\n  \"version\": 1\n}}"
                ));
            }
            Ok(ExportPiece { text, done })
        }
        "csv" => Ok(ExportPiece {
            text: if start == 0 {
                crate::work::fits_csv_of(fits)?
            } else {
                String::new()
            },
            done: true,
        }),
        other => Err(format!("no fits format {other:?} (json, csv)")),
    }
}

#[wasm_bindgen]
impl Explorer {
    /// Rows `start .. start + count` of a dataset (clamped to its length) in the
    /// [`crate::transfer`] encoding, for [`DatasetWriter::add`] in the export worker.
    ///
    /// # Errors
    /// No such dataset.
    pub fn export_rows(&self, handle: u32, start: usize, count: usize) -> Result<Vec<u8>, JsError> {
        let ds = self.dataset(handle).map_err(|e| JsError::new(&e))?;
        let end = start.saturating_add(count).min(ds.len());
        Ok(crate::transfer::encode_rows(ds, "", start.min(end)..end))
    }
}

/// The worker's side of a dataset export: the file (`csv`, `json` or `sdb`), a piece per
/// call. The binary `.sdb` is columnar: its rows gather until [`PieceWriter::finish`].
#[derive(Debug, Default)]
pub struct PieceWriter {
    format: Option<Format>,
    writer: Option<(Vec<Sample>, PointWriter)>,
    columns: Option<(Vec<Sample>, DatasetBuilder)>,
}

impl PieceWriter {
    /// A writer of `format` (`csv`, `json` or `sdb`).
    ///
    /// # Errors
    /// Another format.
    pub fn new(format: &str) -> Result<Self, String> {
        let format = match format {
            "csv" => Format::Csv,
            "json" => Format::Json,
            "sdb" => Format::Binary,
            other => return Err(format!("no dataset format {other:?} (csv, json, sdb)")),
        };
        Ok(PieceWriter {
            format: Some(format),
            ..PieceWriter::default()
        })
    }

    /// A piece of the binary export: its rows join the columns (nothing to write yet).
    fn gather(&mut self, d: &crate::transfer::Decoder) -> Result<Vec<u8>, String> {
        let (samples, b) = self.columns.get_or_insert_with(|| {
            let mut b = DatasetBuilder::new();
            for s in d.samples() {
                let _ = b.add_sample(s.clone());
            }
            (d.samples().to_vec(), b)
        });
        if samples.as_slice() != d.samples() {
            return Err("a piece of the export has other samples than the first".into());
        }
        for p in d.points()? {
            b.push(p).map_err(|e| e.message)?;
        }
        Ok(Vec::new())
    }

    /// The file's bytes for the rows of `piece` (what [`Explorer::export_rows`] gave); the
    /// first piece's bytes begin with the file's header.
    ///
    /// # Errors
    /// A piece that is not such an encoding, or of other samples than the first.
    pub fn add(&mut self, piece: Vec<u8>) -> Result<Vec<u8>, String> {
        let d = crate::transfer::Decoder::new(piece)?;
        if self.format == Some(Format::Binary) {
            return self.gather(&d);
        }
        let points = d.points()?;
        let mut out = Vec::new();
        if self.writer.is_none() {
            let format = self.format.ok_or("the export is finished")?;
            let w = PointWriter::new(format, d.samples().to_vec())
                .map_err(|e| e.to_string())?
                .with_sigma_run(d.has_sigma_run());
            w.header(&mut out).map_err(|e| e.to_string())?;
            self.writer = Some((d.samples().to_vec(), w));
        }
        let Some((samples, w)) = self.writer.as_mut() else {
            return Err("the export is finished".into());
        };
        if samples.as_slice() != d.samples() {
            return Err("a piece of the export has other samples than the first".into());
        }
        w.points(&points, &mut out).map_err(|e| e.to_string())?;
        Ok(out)
    }

    /// Points written so far.
    pub fn written(&self) -> usize {
        match &self.columns {
            Some((_, b)) => b.len(),
            None => self.writer.as_ref().map_or(0, |(_, w)| w.written()),
        }
    }

    /// The file's end (and its header, when no piece came).
    ///
    /// # Errors
    /// Called twice.
    pub fn finish(&mut self) -> Result<Vec<u8>, String> {
        let format = self.format.take().ok_or("the export is finished")?;
        let mut out = Vec::new();
        if format == Format::Binary {
            let (_, b) = self.columns.take().unwrap_or_default();
            specula_data::write(&b.finish(), format, &mut out).map_err(|e| e.to_string())?;
            return Ok(out);
        }
        let w = match self.writer.take() {
            Some((_, w)) => w,
            None => {
                let w = PointWriter::new(format, Vec::new()).map_err(|e| e.to_string())?;
                w.header(&mut out).map_err(|e| e.to_string())?;
                w
            }
        };
        w.end(&mut out).map_err(|e| e.to_string())?;
        Ok(out)
    }
}

/// [`PieceWriter`] for the export worker: `new DatasetWriter('csv')`, then `add(piece)`
/// for each piece the page sends (the file's bytes for it), then `finish()` (the end).
#[wasm_bindgen]
#[derive(Debug)]
pub struct DatasetWriter(PieceWriter);

#[wasm_bindgen]
impl DatasetWriter {
    /// A writer of `format`: `csv` (the project's CSV), `json` or `sdb` (binary columns).
    ///
    /// # Errors
    /// Another format.
    #[wasm_bindgen(constructor)]
    pub fn new(format: &str) -> Result<DatasetWriter, JsError> {
        PieceWriter::new(format)
            .map(DatasetWriter)
            .map_err(|e| JsError::new(&e))
    }

    /// The file's bytes for the rows of `piece`.
    ///
    /// # Errors
    /// As [`PieceWriter::add`].
    pub fn add(&mut self, piece: Vec<u8>) -> Result<Vec<u8>, JsError> {
        self.0.add(piece).map_err(|e| JsError::new(&e))
    }

    /// Rows written so far.
    pub fn written(&self) -> usize {
        self.0.written()
    }

    /// The file's last bytes.
    ///
    /// # Errors
    /// As [`PieceWriter::finish`].
    pub fn finish(&mut self) -> Result<Vec<u8>, JsError> {
        self.0.finish().map_err(|e| JsError::new(&e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn demo_slice() -> specula_data::Dataset {
        crate::Figure1::default().dataset().unwrap()
    }

    #[test]
    fn the_dataset_written_in_pieces_is_the_file_written_at_once_and_reads_back() {
        let ds = demo_slice();
        let mut ex = Explorer::new();
        let h = ex.add("demo", ds.clone(), String::new());
        for format in ["csv", "json", "sdb"] {
            let f = match format {
                "csv" => Format::Csv,
                "json" => Format::Json,
                _ => Format::Binary,
            };
            let mut whole = Vec::new();
            specula_data::write(&ds, f, &mut whole).unwrap();
            let mut w = PieceWriter::new(format).unwrap();
            let mut file = Vec::new();
            let step = 97;
            let mut start = 0;
            while start < ds.len() {
                let piece = crate::transfer::encode_rows(ex.dataset(h).unwrap(), "", {
                    let end = (start + step).min(ds.len());
                    start..end
                });
                file.extend(w.add(piece).unwrap());
                start += step;
            }
            file.extend(w.finish().unwrap());
            assert_eq!(w.written(), 0, "finished");
            assert!(file == whole, "{format}: the pieces make the file");
            assert!(w.finish().is_err(), "finished twice");
            // Read back by the page's own parser: the same points.
            let name = format!("demo.{format}");
            let back = crate::work::parse_with(&name, &file, "", &mut |_| {}).unwrap();
            let (back, _) = crate::transfer::decode(&back).unwrap();
            assert_eq!(back.len(), ds.len());
            assert_eq!(
                back.points().collect::<Vec<_>>(),
                ds.points().collect::<Vec<_>>()
            );
        }
        assert!(PieceWriter::new("bsdf").is_err());
        assert!(PieceWriter::new("csv").unwrap().add(vec![1, 2, 3]).is_err());
    }

    #[test]
    fn the_fits_json_in_pieces_is_the_pretty_document() {
        let ds = demo_slice();
        let mut ex = Explorer::new();
        let h = ex.add("demo \"4#\"", ds, String::new());
        let sel = crate::explorer::CurveSelection {
            samples: vec!["4#".into()],
            pols: vec![],
            lambda_nm: Some(1550.0),
            theta_i_deg: Some(30.0),
        };
        let curves = ex.curves_of(h, &sel).unwrap();
        let out = crate::work::fit_batch_native(
            &serde_json::to_string(&curves).unwrap(),
            r#"{"models":["beckmann","ggx"],"starts":1}"#,
        )
        .unwrap();
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let fits: Vec<specula_analysis::CurveFit> =
            serde_json::from_value(v["fits"].clone()).unwrap();
        assert_eq!(fits.len(), 4);
        for n in 0..=fits.len() {
            let whole = serde_json::json!({
                "schema": "specula-fit",
                "version": 1,
                "input": "demo \"4#\"",
                "fits": &fits[..n],
            });
            for step in [1, 3, 10] {
                let mut file = String::new();
                let mut start = 0;
                loop {
                    let p = fits_piece("demo \"4#\"", &fits[..n], "json", start, step).unwrap();
                    file.push_str(&p.text());
                    if p.done() {
                        break;
                    }
                    start += step;
                }
                // The same document (the pieces keep the fits' field order).
                let file: serde_json::Value = serde_json::from_str(&file).unwrap();
                assert_eq!(file, whole, "{n} fits in pieces of {step}");
            }
        }
        let csv = fits_piece("demo", &fits, "csv", 0, 1).unwrap();
        assert!(csv.done() && csv.text().starts_with("sample,polarization,lambda_nm"));
        assert!(fits_piece("demo", &fits, "xml", 0, 1).is_err());
    }

    /// The paper's Beckmann model with a narrow lobe and an aluminium-like index.
    fn paper_model(normalization: &str) -> String {
        let mut p = ModelParams::paper(specula_brdf::Distribution::Beckmann, 0.01, 0.3, 0.1, 20.0);
        if normalization == "standard" {
            p.normalization = Normalization::Microfacet;
        }
        serde_json::to_string(&p).unwrap()
    }

    #[test]
    fn a_model_bsdf_reopens_with_its_wavelength_analyzer_and_values() {
        let params = paper_model("paper");
        let out = model_bsdf_native(&params, 1550.0, "s").unwrap();
        // The page's parser, no reading options.
        let bytes =
            crate::work::parse_with("model.bsdf", out.text.as_bytes(), "", &mut |_| {}).unwrap();
        let (ds, _) = crate::transfer::decode(&bytes).unwrap();
        assert_eq!(ds.wavelengths_nm(), vec![1550.0]);
        assert!(ds.polarization().iter().all(|&p| p == Polarization::S));
        // In plane at θi = 30°: the file's values are the model's.
        let model = parse_model(&params).unwrap();
        let mut n = 0;
        for p in ds.points() {
            if p.theta_i_deg == 30.0 && p.phi_r_deg == 180.0 && p.theta_r_deg.abs() < 85.0 {
                // Retro-reflection, where Eq. (2) is undefined, is tabulated as 0.
                let want = model
                    .eval_in_plane(30.0, p.theta_r_deg, 1550.0, Polarization::S)
                    .unwrap_or(0.0);
                assert!(
                    (p.brdf - want).abs() <= 1e-12 * want,
                    "θr {}: {} vs {want}",
                    p.theta_r_deg,
                    p.brdf
                );
                n += 1;
            }
        }
        assert!(n > 100, "{n} in-plane points");
    }

    #[test]
    fn a_model_that_creates_energy_is_warned_about_in_the_file_and_on_the_page() {
        // The paper's Eq. (2) with a narrow lobe: at normal incidence its lobe reflects
        // ≈ 2ρs F/(√π m) ≈ 3.4 × F (tests/albedo.rs of specula-brdf); F ≈ 0.8 for n = 20.
        let out = model_bsdf_native(&paper_model("paper"), 1550.0, "s").unwrap();
        let (ti, rho) = out
            .albedo
            .iter()
            .copied()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        assert!(rho > 2.0, "{rho} at {ti}°");
        let w = out.warning.as_deref().unwrap();
        assert!(
            w.starts_with(&format!(
                "this model reflects {} of the incident light at θi = {ti}° (s, 1550 nm",
                percent(rho)
            )),
            "{w}"
        );
        assert!(w.contains("the paper's Eq. (2) normalization does not conserve energy"));
        let comment = out
            .text
            .lines()
            .find(|l| l.starts_with("# WARNING: this model reflects"))
            .unwrap();
        assert!(comment.is_ascii(), "{comment}");
        assert!(out.text.lines().any(|l| l.starts_with("# albedo 0:")));
        // The standard normalization conserves energy: no warning.
        let out = model_bsdf_native(&paper_model("standard"), 1550.0, "s").unwrap();
        assert!(out.warning.is_none(), "{:?}", out.albedo);
        assert!(out.albedo.iter().all(|&(_, r)| r > 0.0 && r < 1.0));
        assert!(!out.text.contains("WARNING"));
        // The page's number is the file's.
        let rho0 = model_albedo_native(&paper_model("paper"), 1550.0, 0.0, "s").unwrap();
        assert_eq!(
            rho0,
            model_bsdf_native(&paper_model("paper"), 1550.0, "s")
                .unwrap()
                .albedo[0]
                .1
        );
        assert!(model_albedo_native("{}", 1550.0, 0.0, "s").is_err());
        assert!(model_albedo_native(&paper_model("paper"), 1550.0, 0.0, "q").is_err());
        assert!(model_albedo_native(&paper_model("paper"), 1550.0, 90.0, "s").is_err());
    }
}
