//! Reading a dataset as it comes: the reading options, the selection (and what a miss
//! lists), the point filters and the parameter limits of `--bound` / `--fix`.

use std::path::Path;

use serde_json::{Value, json};
use specula_analysis::{CurveData, ModelSpec, PARAM_NAMES, ParamLimits, PointFilter, curves};
use specula_data::{
    AngleUnit, ColumnMapping, DataError, Dataset, Format, ReadOptions, Selection, value_key,
};

use crate::{AngleArg, CliError, FilterArgs, ReadArgs};

/// The wavelength a column file without any is read at when the fit does not depend on λ
/// (a real or complex index, no coherent term): the curve id needs one. Reported as
/// `assumed_lambda_nm` and on stderr.
pub const PLACEHOLDER_LAMBDA_NM: f64 = 1550.0;

/// Whether a command can do without the file's wavelength.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NeedLambda {
    /// λ must come from the file, `--lambda` or `--wavelength`.
    Required,
    /// The result does not depend on λ: a column file without one is read at
    /// [`PLACEHOLDER_LAMBDA_NM`].
    Placeholder,
}

/// A dataset read with the reading options.
pub struct Loaded {
    pub ds: Dataset,
    /// The placeholder λ if the file had none and none was given (the caller says so on
    /// stderr once the selection is known to be good: see [`assumed_lambda_note`]).
    pub assumed_lambda_nm: Option<f64>,
}

/// The stderr note for a placeholder λ.
pub fn assumed_lambda_note(path: &Path, lambda_nm: f64) -> String {
    format!(
        "{}: no wavelength in the file; the curves are labelled λ = {lambda_nm} nm \
         (this fit does not depend on λ; --lambda NM sets it)",
        path.display()
    )
}

impl ReadArgs {
    /// The reader's options; `default_lambda` is `--lambda` or else the selection's
    /// `--wavelength`.
    fn read_options(&self, default_lambda: Option<f64>) -> Result<ReadOptions, CliError> {
        let mut o = ReadOptions::default();
        if let Some(m) = &self.columns {
            let mapping: ColumnMapping = m.parse().map_err(|e: DataError| {
                CliError::Input(format!("--columns {m:?}: {}", e.message))
            })?;
            o.columns.mapping = Some(mapping);
        }
        if let Some(l) = default_lambda {
            if !(l.is_finite() && l > 0.0) {
                return Err(CliError::Input(format!(
                    "--lambda / --wavelength: {l} is not a wavelength (nm, > 0)"
                )));
            }
            o.columns.defaults.lambda_nm = Some(l);
        }
        if let Some(l) = self.lambda {
            o.astm.lambda_nm = Some(l);
            o.zemax.lambda_nm = Some(l);
        }
        if let Some(u) = self.angle_unit {
            let u = match u {
                AngleArg::Deg => AngleUnit::Degrees,
                AngleArg::Rad => AngleUnit::Radians,
            };
            o.columns.angle_unit = u;
            o.astm.angle_unit = Some(u);
        }
        if let Some(id) = &self.sample {
            o.columns.defaults.sample.clone_from(id);
        }
        if let Some(p) = self.pol {
            o.columns.defaults.polarization = p.polarization();
        }
        o.columns.defaults.theta_i_deg = self.theta_i;
        Ok(o)
    }
}

/// The stderr note for `--lambda L` on a file that gives its own wavelengths: `--lambda`
/// only labels rows without one, so it selects nothing (`--wavelength` does). `None` when
/// every row is at L (the file had no λ, or exactly L).
fn own_lambda_note(path: &Path, lambda_nm: f64, ds: &Dataset) -> Option<String> {
    let ws = ds.wavelengths_nm();
    if ws.iter().all(|&w| w == lambda_nm) {
        return None;
    }
    let range = match (ws.first(), ws.last()) {
        (Some(a), Some(b)) if ws.len() > 1 => format!("{} wavelengths, {a}–{b} nm", ws.len()),
        _ => format!("λ = {} nm", ws[0]),
    };
    Some(format!(
        "{}: the file gives its own wavelengths ({range}); --lambda {lambda_nm} only labels \
         rows without one and selects nothing (to use one wavelength: --wavelength NM)",
        path.display()
    ))
}

/// The reader's error with the command-line option that would settle it.
fn with_hint(e: DataError, read: &ReadArgs) -> CliError {
    let mut msg = e.to_string();
    let field = e.field.as_deref().unwrap_or("");
    if field == "lambda" && e.message.starts_with("no wavelength") {
        msg.push_str(" (command line: --lambda NM)");
    } else if field == "theta_i" && e.message.starts_with("no θi") {
        msg.push_str(" (command line: --theta-i DEG)");
    } else if read.columns.is_none() && e.message.contains("column mapping") {
        msg.push_str(" (command line: --columns theta_r=1,brdf=2)");
    }
    CliError::Input(msg)
}

/// Reads a dataset with the reading options; warnings go to stderr as one summary line.
/// `default_lambda`: `--lambda`, else the selection's `--wavelength`.
pub fn load_with(
    path: &Path,
    read: &ReadArgs,
    default_lambda: Option<f64>,
    need: NeedLambda,
) -> Result<Loaded, CliError> {
    if let Some(ds) = read_rgl(path, read)? {
        return Ok(Loaded {
            ds,
            assumed_lambda_nm: None,
        });
    }
    if let Some(ds) = read_merl(path, read)? {
        return Ok(Loaded {
            ds,
            assumed_lambda_nm: None,
        });
    }
    let opts = read.read_options(read.lambda.or(default_lambda))?;
    let hint = read.columns.as_ref().map(|_| Format::Columns);
    let (report, assumed) = match specula_data::read_path_with(path, hint, &opts) {
        Ok(r) => (r, None),
        Err(e)
            if need == NeedLambda::Placeholder
                && opts.columns.defaults.lambda_nm.is_none()
                && e.field.as_deref() == Some("lambda")
                && e.message.starts_with("no wavelength") =>
        {
            let mut o = opts.clone();
            o.columns.defaults.lambda_nm = Some(PLACEHOLDER_LAMBDA_NM);
            let r = specula_data::read_path_with(path, hint, &o).map_err(|e| with_hint(e, read))?;
            (r, Some(PLACEHOLDER_LAMBDA_NM))
        }
        Err(e) => return Err(with_hint(e, read)),
    };
    if report.total_warnings() > 0 {
        eprintln!("{}: {}", path.display(), report.summary());
    }
    if let Some(note) = read
        .lambda
        .and_then(|l| own_lambda_note(path, l, &report.dataset))
    {
        eprintln!("{note}");
    }
    Ok(Loaded {
        ds: report.dataset,
        assumed_lambda_nm: assumed,
    })
}

/// An RGL measured BSDF (a `.bsdf` tensor file, by its magic bytes: a Zemax `.bsdf` is
/// text) as dataset rows: f_r as Mitsuba's `measured` plugin evaluates it, divided by
/// cos θo, at the file's θi nodes on the default hemisphere grid and the `--rgl-wavelength`
/// wavelengths (default the file's; `specula_data::resample::rgl_to_dataset`), the sample
/// named after the file. `None` for any other file.
fn read_rgl(path: &Path, read: &ReadArgs) -> Result<Option<Dataset>, CliError> {
    use specula_data::resample::{RglSampling, rgl_to_dataset};
    use specula_data::rgl::{is_rgl, read_rgl as read_bsdf, rgl_sample};
    let name = path.display().to_string();
    let io = |e: std::io::Error| CliError::Input(format!("{name}: {e}"));
    let mut head = Vec::with_capacity(12);
    {
        use std::io::Read as _;
        let file = std::fs::File::open(path).map_err(io)?;
        file.take(12).read_to_end(&mut head).map_err(io)?;
    }
    if !is_rgl(&name, &head) {
        if !read.rgl_wavelength.is_empty() {
            return Err(CliError::Input(format!(
                "--rgl-wavelength: {name} is not an RGL measured BSDF (tensor file)"
            )));
        }
        return Ok(None);
    }
    let bytes = std::fs::read(path).map_err(io)?;
    let bsdf = read_bsdf(&bytes, &name).map_err(|e| CliError::Input(e.to_string()))?;
    let at = RglSampling::hemisphere(&bsdf, &read.rgl_wavelength);
    let file_name = path
        .file_name()
        .map_or(name.clone(), |f| f.to_string_lossy().into_owned());
    let ds = rgl_to_dataset(&bsdf, &at, rgl_sample(&file_name, &bsdf)).map_err(|e| {
        let hint = if e.field.as_deref() == Some("lambda") {
            " (command line: --rgl-wavelength NM)"
        } else {
            ""
        };
        CliError::Input(format!("{name}: {}{hint}", e.message))
    })?;
    Ok(Some(ds))
}

/// A MERL isotropic `.binary` file (by its extension or its header) as dataset rows: the
/// valid cells of the `--merl-channel` channels (default all three) at their node
/// directions (`specula_data::resample::merl_to_dataset`), the sample named after the
/// file. `None` for any other file.
fn read_merl(path: &Path, read: &ReadArgs) -> Result<Option<Dataset>, CliError> {
    let Some(m) = open_merl(path, read)? else {
        return Ok(None);
    };
    let ds = specula_data::resample::merl_to_dataset(&m.grid, &m.channels, m.sample.clone())
        .map_err(|e| CliError::Input(format!("{}: {e}", m.name)))?;
    if ds.is_empty() {
        return Err(m.no_valid_cell());
    }
    Ok(Some(ds))
}

/// A MERL file opened for its rows or its material points: the grid, the `--merl-channel`
/// channels (default all three, ascending), the sample named after the file.
pub struct MerlInput {
    pub name: String,
    pub grid: specula_data::merl::MerlGrid,
    pub channels: Vec<usize>,
    pub sample: specula_data::Sample,
}

impl MerlInput {
    /// The error for channels without a valid cell.
    pub fn no_valid_cell(&self) -> CliError {
        let names: Vec<&str> = self
            .channels
            .iter()
            .map(|&c| specula_data::merl::CHANNEL_NAMES[c])
            .collect();
        CliError::Input(format!(
            "{}: no valid cell (all negative: missing) in the MERL channel{} {}",
            self.name,
            if names.len() == 1 { "" } else { "s" },
            names.join(", ")
        ))
    }
}

/// `path` opened as a MERL file (by its extension or its header), `None` for any other file.
pub fn open_merl(path: &Path, read: &ReadArgs) -> Result<Option<MerlInput>, CliError> {
    use specula_data::merl::{is_merl, merl_sample, read_merl_from};
    use std::io::Read as _;
    let name = path.display().to_string();
    let io = |e: std::io::Error| CliError::Input(format!("{name}: {e}"));
    let mut file = std::fs::File::open(path).map_err(io)?;
    let mut head = Vec::with_capacity(12);
    (&mut file).take(12).read_to_end(&mut head).map_err(io)?;
    if !is_merl(&name, &head) {
        if !read.merl_channel.is_empty() {
            return Err(CliError::Input(format!(
                "--merl-channel: {name} is not a MERL .binary file"
            )));
        }
        return Ok(None);
    }
    let grid = read_merl_from(head.as_slice().chain(std::io::BufReader::new(file)), &name)
        .map_err(|e| CliError::Input(e.to_string()))?;
    let mut channels: Vec<usize> = if read.merl_channel.is_empty() {
        vec![0, 1, 2]
    } else {
        read.merl_channel.iter().map(|&c| c as usize).collect()
    };
    channels.sort_unstable();
    channels.dedup();
    let sample = merl_sample(
        &path
            .file_name()
            .map_or(name.clone(), |f| f.to_string_lossy().into_owned()),
    );
    Ok(Some(MerlInput {
        name,
        grid,
        channels,
        sample,
    }))
}

/// A list for a message: all values when there are few, else the first three, the last
/// two and the count.
pub fn abbreviate(items: &[String]) -> String {
    if items.len() <= 10 {
        return items.join(", ");
    }
    let n = items.len();
    format!(
        "{}, …, {} ({n} values)",
        items[..3].join(", "),
        items[n - 2..].join(", ")
    )
}

fn nums(v: &[f64]) -> Vec<String> {
    v.iter().map(|x| format!("{x}")).collect()
}

/// What the file holds, one dimension: the message part for a miss.
fn present(ds: &Dataset, dim: usize) -> String {
    match dim {
        0 => format!(
            "samples in the file: {}",
            abbreviate(
                &ds.samples_present()
                    .iter()
                    .map(|&i| ds.samples()[i as usize].id.clone())
                    .collect::<Vec<_>>()
            )
        ),
        1 => format!(
            "polarizations in the file: {}",
            ds.polarizations_present()
                .iter()
                .map(|p| p.name())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        2 => format!(
            "λ in the file, nm: {}",
            abbreviate(&nums(&ds.wavelengths_nm()))
        ),
        _ => format!(
            "θi in the file, °: {}",
            abbreviate(&nums(&ds.theta_i_values_deg()))
        ),
    }
}

/// The curves selected by `--sample`, `--pol`, `--wavelength`, `--theta-i`. A miss is bad
/// input and says which value is missing and which values the file has.
pub fn select(
    ds: &Dataset,
    file: &Path,
    read: &ReadArgs,
    wavelength: Option<f64>,
) -> Result<Vec<CurveData>, CliError> {
    let f = file.display();
    let sample = match &read.sample {
        None => None,
        Some(id) => Some(ds.sample_by_id(id).ok_or_else(|| {
            CliError::Input(format!("{f}: no sample {id:?} ({})", present(ds, 0)))
        })?),
    };
    let selection = Selection {
        sample,
        polarization: read.pol.map(|p| p.polarization()),
        lambda_nm: wavelength,
        theta_i_deg: read.theta_i,
    };
    let cs = curves(ds, &selection);
    if !cs.is_empty() {
        return Ok(cs);
    }
    let has = |values: Vec<f64>, x: f64| values.iter().any(|v| value_key(*v) == value_key(x));
    let mut misses = Vec::new();
    if let Some(p) = selection.polarization {
        if !ds.polarizations_present().contains(&p) {
            misses.push(format!("no {} curve ({})", p.name(), present(ds, 1)));
        }
    }
    if let Some(l) = wavelength {
        if !has(ds.wavelengths_nm(), l) {
            misses.push(format!("no curve at λ {l} nm ({})", present(ds, 2)));
        }
    }
    if let Some(t) = read.theta_i {
        if !has(ds.theta_i_values_deg(), t) {
            misses.push(format!("no curve at θi {t}° ({})", present(ds, 3)));
        }
    }
    if !misses.is_empty() {
        return Err(CliError::Input(format!("{f}: {}", misses.join("; "))));
    }
    // Each value is in the file, not together: list the curves there are.
    let ids: Vec<String> = curves(ds, &Selection::default())
        .iter()
        .map(|c| c.id.to_string())
        .collect();
    Err(CliError::Input(format!(
        "{f}: no curve matches the selection (sample {}, pol {}, λ {}, θi {}) although each value \
         is in the file; curves: {}",
        read.sample.as_deref().unwrap_or("any"),
        read.pol.map_or("any", |p| p.polarization().name()),
        wavelength.map_or("any".into(), |v| format!("{v} nm")),
        read.theta_i.map_or("any".into(), |v| format!("{v}°")),
        abbreviate(&ids)
    )))
}

/// What the point filters dropped, per curve (in the order of the curves).
#[derive(Debug, Clone, Default)]
pub struct Filtered {
    pub theta_r_max_deg: Option<f64>,
    pub min_brdf_sr: Option<f64>,
    /// Per curve: dropped by `--theta-r-max`, dropped by `--min-brdf`, kept.
    pub per_curve: Vec<(usize, usize, usize)>,
    /// Points kept that are exactly at `--min-brdf`.
    pub at_min_brdf: usize,
}

impl Filtered {
    pub fn active(&self) -> bool {
        self.theta_r_max_deg.is_some() || self.min_brdf_sr.is_some()
    }
    pub fn total(&self) -> (usize, usize) {
        self.per_curve
            .iter()
            .fold((0, 0), |(a, b), c| (a + c.0, b + c.1))
    }

    /// The dropped counts of curve `i` for a fit's header, e.g. `"2 at |θr| ≥ 88°, 3 with
    /// BRDF < 0.0001"`; `None` without filters.
    pub fn curve_text(&self, i: usize) -> Option<String> {
        if !self.active() {
            return None;
        }
        let (a, b, _) = self.per_curve.get(i).copied().unwrap_or_default();
        Some(self.parts(a, b))
    }

    fn parts(&self, a: usize, b: usize) -> String {
        let mut parts = Vec::new();
        if let Some(t) = self.theta_r_max_deg {
            parts.push(format!("{a} at |θr| ≥ {t}°"));
        }
        if let Some(v) = self.min_brdf_sr {
            parts.push(format!("{b} with BRDF < {v}"));
        }
        parts.join(", ")
    }

    /// One line for the text output, `None` without filters.
    pub fn summary(&self) -> Option<String> {
        if !self.active() {
            return None;
        }
        let (a, b) = self.total();
        let kept: usize = self.per_curve.iter().map(|c| c.2).sum();
        let mut s = String::from("filters dropped ");
        s.push_str(&self.parts(a, b));
        s.push_str(&format!(
            " ({} points in {} curve{}, {kept} kept)",
            a + b + kept,
            self.per_curve.len(),
            if self.per_curve.len() == 1 { "" } else { "s" }
        ));
        Some(s)
    }

    /// The `"filters"` object of the JSON outputs (`docs/cli.md`).
    pub fn json(&self, ids: &[&specula_analysis::CurveId]) -> Value {
        let (a, b) = self.total();
        json!({
            "theta_r_max_deg": self.theta_r_max_deg,
            "min_brdf_sr": self.min_brdf_sr,
            "dropped": { "theta_r_max": a, "min_brdf": b },
            "curves": self.per_curve.iter().zip(ids).map(|(c, id)| json!({
                "id": id,
                "dropped": { "theta_r_max": c.0, "min_brdf": c.1 },
                "kept": c.2,
            })).collect::<Vec<_>>(),
        })
    }
}

impl FilterArgs {
    /// The filter of `--theta-r-max` and `--min-brdf`, checked.
    ///
    /// # Errors
    /// A value [`PointFilter::validate`] refuses, under its option's name.
    pub fn point_filter(&self) -> Result<PointFilter, CliError> {
        let filter = PointFilter {
            theta_r_max_deg: self.theta_r_max,
            min_brdf_sr: self.min_brdf,
        };
        filter
            .validate()
            .map_err(|e| CliError::Input(format!("--{}", e.replacen('_', "-", 2))))?;
        Ok(filter)
    }
}

/// Drops the points of `--theta-r-max` (|θr| ≥ DEG) and then of `--min-brdf` (BRDF < V)
/// from every curve; a point both would drop is counted by the first.
pub fn apply_filters(cs: &mut [CurveData], f: &FilterArgs) -> Result<Filtered, CliError> {
    let filter = f.point_filter()?;
    let mut out = Filtered {
        theta_r_max_deg: f.theta_r_max,
        min_brdf_sr: f.min_brdf,
        ..Filtered::default()
    };
    for c in cs.iter_mut() {
        let n = filter.apply(c);
        out.at_min_brdf += n.at_min_brdf;
        out.per_curve.push((n.theta_r_max, n.min_brdf, n.kept));
    }
    if out.at_min_brdf > 0 {
        eprintln!(
            "note: {} points are exactly at --min-brdf {} and are kept (the filter drops BRDF < V; \
             give a value just above a floor to drop it)",
            out.at_min_brdf,
            f.min_brdf.unwrap_or(0.0)
        );
    }
    Ok(out)
}

fn number(opt: &str, arg: &str, t: &str) -> Result<f64, CliError> {
    t.trim()
        .parse::<f64>()
        .map_err(|_| CliError::Input(format!("{opt} {arg:?}: {:?} is not a number", t.trim())))
}

fn split_name<'a>(opt: &str, arg: &'a str, form: &str) -> Result<(&'a str, &'a str), CliError> {
    let (name, rest) = arg
        .split_once('=')
        .ok_or_else(|| CliError::Input(format!("{opt} {arg:?}: expected {form}")))?;
    let name = name.trim();
    if !PARAM_NAMES.contains(&name) {
        return Err(CliError::Input(format!(
            "{opt} {arg:?}: unknown parameter {name:?} (parameters: {})",
            PARAM_NAMES.join(", ")
        )));
    }
    Ok((name, rest))
}

/// The limits of `--bound NAME=LO:HI` and `--fix NAME=VALUE`, checked against every model
/// of `specs`: each name must belong to at least one of them (to each, for one model) and
/// the bounds must be valid ([`ParamLimits::bounds`]).
///
/// Returns the limits and the notes for stderr (a limit that some models of a comparison
/// lack), to be printed once the input is known to be good.
pub fn param_limits(
    bounds: &[String],
    fixes: &[String],
    specs: &[ModelSpec],
) -> Result<(ParamLimits, Vec<String>), CliError> {
    let mut notes = Vec::new();
    let mut limits = ParamLimits::default();
    let mut given: Vec<(&str, &str)> = Vec::new();
    for arg in bounds {
        let (name, rest) = split_name("--bound", arg, "NAME=LO:HI, e.g. m=0.01:0.3 or m=:0.3")?;
        let (lo, hi) = rest.split_once(':').ok_or_else(|| {
            CliError::Input(format!(
                "--bound {arg:?}: expected NAME=LO:HI, e.g. m=0.01:0.3 or m=:0.3"
            ))
        })?;
        let lo = (!lo.trim().is_empty())
            .then(|| number("--bound", arg, lo))
            .transpose()?;
        let hi = (!hi.trim().is_empty())
            .then(|| number("--bound", arg, hi))
            .transpose()?;
        if lo.is_none() && hi.is_none() {
            return Err(CliError::Input(format!(
                "--bound {arg:?}: neither bound given"
            )));
        }
        let l = limits.get_mut(name).expect("a checked name");
        if l.min.is_some() || l.max.is_some() {
            return Err(CliError::Input(format!(
                "--bound {arg:?}: {name} is bounded twice"
            )));
        }
        l.min = lo;
        l.max = hi;
        given.push(("--bound", name));
    }
    for arg in fixes {
        let (name, v) = split_name("--fix", arg, "NAME=VALUE, e.g. n=1.5")?;
        let v = number("--fix", arg, v)?;
        let l = limits.get_mut(name).expect("a checked name");
        if l.fixed.is_some() {
            return Err(CliError::Input(format!(
                "--fix {arg:?}: {name} is fixed twice"
            )));
        }
        l.fixed = Some(v);
        given.push(("--fix", name));
    }
    for &(opt, name) in &given {
        let lacking: Vec<String> = specs
            .iter()
            .filter(|s| !s.template().param_names().contains(&name))
            .map(ModelSpec::name)
            .collect();
        if lacking.len() == specs.len() {
            let params = specs
                .first()
                .map(|s| s.template().param_names().join(", "))
                .unwrap_or_default();
            return Err(CliError::Input(if specs.len() == 1 {
                format!(
                    "{opt} {name}: the model {} has no parameter {name} (its parameters: {params})",
                    lacking[0]
                )
            } else {
                format!(
                    "{opt} {name}: none of the models ({}) has a parameter {name}",
                    lacking.join(", ")
                )
            }));
        }
        if !lacking.is_empty() {
            notes.push(format!(
                "note: {opt} {name} applies to the models that have {name}, not to {}",
                lacking.join(", ")
            ));
        }
        limits
            .bounds(name)
            .map_err(|m| CliError::Input(format!("{opt}: {m}")))?;
    }
    Ok((limits, notes))
}

#[cfg(test)]
mod tests {
    use super::*;
    use specula_brdf::Distribution;

    #[test]
    fn lists_are_abbreviated() {
        let few: Vec<String> = (1..=3).map(|i| i.to_string()).collect();
        assert_eq!(abbreviate(&few), "1, 2, 3");
        let many: Vec<String> = (0..241).map(|i| (1200 + 5 * i).to_string()).collect();
        assert_eq!(
            abbreviate(&many),
            "1200, 1205, 1210, …, 2395, 2400 (241 values)"
        );
    }

    #[test]
    fn limits_parse_and_check() {
        let b = ModelSpec::paper(Distribution::Beckmann);
        let (l, _) = param_limits(
            &["m=:0.3".into(), "n=1.2:".into(), "rho_d=0:1".into()],
            &["rho_s=0.5".into()],
            &[b],
        )
        .unwrap();
        assert_eq!(
            l.m,
            specula_analysis::Limit {
                min: None,
                max: Some(0.3),
                fixed: None
            }
        );
        assert_eq!(l.n.min, Some(1.2));
        assert_eq!(l.rho_d.max, Some(1.0));
        assert_eq!(l.rho_s.fixed, Some(0.5));
        let err = |b: &[&str], f: &[&str], specs: &[ModelSpec]| {
            let b: Vec<String> = b.iter().map(|s| s.to_string()).collect();
            let f: Vec<String> = f.iter().map(|s| s.to_string()).collect();
            match param_limits(&b, &f, specs) {
                Err(CliError::Input(m)) => m,
                other => panic!("{other:?}"),
            }
        };
        assert!(
            err(&["q=1:2"], &[], &[b])
                .contains("rho_d, rho_s, m, rho_s2, m2, rho_s3, m3, n, k, rms_height_nm")
        );
        assert!(err(&[], &["m2=0.5"], &[b]).contains("the model beckmann has no parameter m2"));
        assert!(err(&["m=abc:0.3"], &[], &[b]).contains("\"abc\""));
        assert!(err(&["m0.3"], &[], &[b]).contains("\"m0.3\""));
        assert!(err(&["m=0.3"], &[], &[b]).contains("NAME=LO:HI"));
        assert!(err(&["m=0.3:0.1"], &[], &[b]).contains("empty"));
        assert!(err(&[], &["n=0.5"], &[b]).contains("outside"));
        // In a comparison, a name one of the models has is accepted.
        assert!(param_limits(&[], &["m2=0.5".into()], &[b, ModelSpec::paper_mix()]).is_ok());
    }
}
