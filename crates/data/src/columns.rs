//! Column files as instruments and other tools export them.
//!
//! Whitespace-, comma- or semicolon-separated numbers, `#` comments, an optional
//! header line naming the columns, or a user mapping (`theta_r=1,brdf=2` by
//! position, `theta_r=tr,brdf=f` by header name, `:rad`/`:deg` suffixes for
//! units). θi (and λ, polarization, sample, φi, φr) can come from a column, from a
//! directive comment such as `# theta_i = 30` that starts a block, or from
//! [`ColumnDefaults`]. See `docs/formats.md`.

use crate::ReadOptions;
use crate::dataset::{Dataset, DatasetBuilder, Field, Point, SampleIdx};
use crate::error::{DataError, ReadReport, WarningKind, Warnings};
use crate::polarization::Polarization;
use crate::text::{LineReader, normalize_name, parse_num, shown, split_fields, warn_brdf};
use std::io::{BufRead, Write};
use std::str::FromStr;

/// The unit of angles in a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AngleUnit {
    /// Degrees (the default).
    #[default]
    Degrees,
    /// Radians.
    Radians,
}

impl AngleUnit {
    fn parse(s: &str) -> Option<AngleUnit> {
        match s.trim().to_ascii_lowercase().as_str() {
            "deg" | "degree" | "degrees" | "°" => Some(AngleUnit::Degrees),
            "rad" | "radian" | "radians" => Some(AngleUnit::Radians),
            _ => None,
        }
    }
    fn to_deg(self, v: f64) -> f64 {
        match self {
            AngleUnit::Degrees => v,
            AngleUnit::Radians => v.to_degrees(),
        }
    }
}

/// Which column of the file holds a field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ColumnRef {
    /// 1-based position.
    Index(u64),
    /// Header name (compared case-insensitively, also after normalization).
    Name(String),
}

/// One entry of a column mapping.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MappingEntry {
    /// The field.
    pub field: Field,
    /// Where it is.
    pub column: ColumnRef,
    /// The angle unit of this column, overriding the file's.
    pub unit: Option<AngleUnit>,
}

/// A user mapping from fields to columns, e.g. parsed from `"theta_r=1,brdf=2"` or
/// `"theta_r=tr:rad,brdf=f"` (the CLI's `--columns`).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ColumnMapping {
    /// The entries.
    pub entries: Vec<MappingEntry>,
}

impl FromStr for ColumnMapping {
    type Err = DataError;
    fn from_str(s: &str) -> Result<Self, DataError> {
        let e = |m: String| DataError::new(m).with_field("--columns");
        let mut entries: Vec<MappingEntry> = Vec::new();
        for (i, part) in s.split(',').enumerate() {
            let part = part.trim();
            if part.is_empty() {
                continue;
            }
            let Some((k, v)) = part.split_once('=') else {
                return Err(e(format!(
                    "entry {} \"{}\": expected field=column, e.g. theta_r=1 or theta_r=tr",
                    i + 1,
                    shown(part)
                )));
            };
            let Some((field, _, _)) = classify(k) else {
                return Err(e(format!(
                    "entry {} \"{}\": unknown field \"{}\"; known: sample, theta_i, phi_i, theta_r, phi_r, lambda, polarization, brdf, sigma",
                    i + 1,
                    shown(part),
                    shown(k.trim())
                )));
            };
            let (v, unit) = match v.rsplit_once(':') {
                Some((a, u)) => match AngleUnit::parse(u) {
                    Some(u) => (a, Some(u)),
                    None => {
                        return Err(e(format!(
                            "entry {} \"{}\": unknown unit \"{}\" (use :deg or :rad)",
                            i + 1,
                            shown(part),
                            shown(u)
                        )));
                    }
                },
                None => (v, None),
            };
            let v = v.trim();
            if v.is_empty() {
                return Err(e(format!(
                    "entry {} \"{}\": empty column",
                    i + 1,
                    shown(part)
                )));
            }
            let column = match v.parse::<u64>() {
                Ok(0) => {
                    return Err(e(format!(
                        "entry {} \"{}\": column numbers start at 1",
                        i + 1,
                        shown(part)
                    )));
                }
                Ok(n) => ColumnRef::Index(n),
                Err(_) => ColumnRef::Name(v.to_string()),
            };
            if entries.iter().any(|m| m.field == field) {
                return Err(e(format!(
                    "field \"{}\" is mapped twice",
                    field.short_name()
                )));
            }
            entries.push(MappingEntry {
                field,
                column,
                unit,
            });
        }
        if entries.is_empty() {
            return Err(e("empty column mapping".to_string()));
        }
        Ok(ColumnMapping { entries })
    }
}

/// Values for fields that are neither a column nor set by a directive.
#[derive(Debug, Clone, PartialEq)]
pub struct ColumnDefaults {
    /// Sample id (default `sample`).
    pub sample: String,
    /// θi in degrees (default: none; then θi must come from a column or `# theta_i =`).
    pub theta_i_deg: Option<f64>,
    /// φi in degrees (default 0).
    pub phi_i_deg: f64,
    /// φr in degrees (default 180: the plane of incidence, specular side).
    pub phi_r_deg: f64,
    /// λ in nm (default: none; then λ must come from a column or `# lambda =`).
    pub lambda_nm: Option<f64>,
    /// Polarization (default unpolarized).
    pub polarization: Polarization,
}

impl Default for ColumnDefaults {
    fn default() -> Self {
        ColumnDefaults {
            sample: crate::csvfmt::DEFAULT_SAMPLE_ID.to_string(),
            theta_i_deg: None,
            phi_i_deg: 0.0,
            phi_r_deg: 180.0,
            lambda_nm: None,
            polarization: Polarization::Unpolarized,
        }
    }
}

/// Options of the column-file reader.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ColumnOptions {
    /// User mapping; without it, the header names (or, with no header, the
    /// number of columns: 2 → θr, BRDF; 3 → θr, BRDF, σ) decide.
    pub mapping: Option<ColumnMapping>,
    /// Unit of angle columns and directives (default degrees). A header unit
    /// (`theta_r_rad`, `theta_r (rad)`) or a mapping suffix overrides it per column;
    /// a `# angles = rad` directive overrides it for the rest of the file.
    pub angle_unit: AngleUnit,
    /// Field separator; `None` detects it from the first non-comment line
    /// (comma, else semicolon, else whitespace).
    pub delimiter: Option<char>,
    /// Defaults for fields with no column.
    pub defaults: ColumnDefaults,
}

/// Classifies a header name or mapping key: field, unit from the name, λ scale.
pub(crate) fn classify(raw: &str) -> Option<(Field, Option<AngleUnit>, f64)> {
    let (n, unit) = normalize_name(raw);
    let mut base = n.as_str();
    let mut unit_s = unit.unwrap_or_default();
    for suf in ["_deg", "_rad", "_nm", "_um", "_sr", "_per_sr", "_1_sr"] {
        if let Some(b) = base.strip_suffix(suf) {
            base = b;
            unit_s = suf[1..].to_string();
            break;
        }
    }
    let field = match base {
        "theta_i" | "thetai" | "ti" | "aoi" | "theta_inc" | "incidence" | "incidence_angle"
        | "inc" | "theta_in" => Field::ThetaI,
        "phi_i" | "phii" | "phi_inc" | "phi_in" => Field::PhiI,
        "theta_r" | "thetar" | "tr" | "theta_s" | "thetas" | "theta_o" | "theta_v"
        | "theta_out" | "theta" | "scatter_angle" | "angle" => Field::ThetaR,
        "phi_r" | "phir" | "phi_s" | "phis" | "phi_o" | "phi_v" | "phi_out" | "phi" => Field::PhiR,
        "lambda" | "wavelength" | "wl" | "lam" => Field::Lambda,
        "polarization" | "polarisation" | "pol" => Field::Polarization,
        "brdf" | "f" | "fr" | "f_r" | "bsdf" | "value" | "brdf_value" => Field::Brdf,
        "sigma" | "std" | "stddev" | "std_dev" | "uncertainty" | "u" | "err" | "error"
        | "stderr" => Field::Sigma,
        "sample" | "sample_id" | "id" => Field::Sample,
        _ => return None,
    };
    let unit = AngleUnit::parse(&unit_s);
    let scale = match unit_s.as_str() {
        "um" | "µm" | "μm" | "micron" | "microns" if field == Field::Lambda => 1000.0,
        _ => 1.0,
    };
    Some((field, unit, scale))
}

#[derive(Clone, Copy)]
struct Slot {
    pos: usize,
    unit: Option<AngleUnit>,
    scale: f64,
}

const NF: usize = 9;
fn fi(f: Field) -> usize {
    Field::ALL.iter().position(|g| *g == f).unwrap_or(0)
}

fn is_missing(t: &str) -> bool {
    t.is_empty() || t == "-" || t.eq_ignore_ascii_case("na") || t.eq_ignore_ascii_case("n/a")
}

/// Reads a column file from a buffered reader.
pub fn read_columns<R: BufRead>(
    input: R,
    name: &str,
    opts: &ReadOptions,
) -> Result<ReadReport, DataError> {
    let co = &opts.columns;
    let mut warnings = Warnings::new(opts.max_warnings_per_kind);
    let mut b = DatasetBuilder::new();
    let err = |line: u64, msg: String| DataError::new(msg).in_file(name).at_line(line);
    let mut lines = LineReader::new(input, name);

    // Current directive state.
    let mut unit = co.angle_unit;
    let mut cur_theta_i: Option<f64> = co.defaults.theta_i_deg;
    let mut cur_phi_i = co.defaults.phi_i_deg;
    let mut cur_phi_r = co.defaults.phi_r_deg;
    let mut cur_lambda: Option<f64> = co.defaults.lambda_nm;
    let mut cur_pol = co.defaults.polarization;
    let mut cur_sample_id = co.defaults.sample.clone();
    let mut cur_sample: Option<SampleIdx> = None;

    let mut slots: Option<[Option<Slot>; NF]> = None;
    let mut names: Vec<String> = Vec::new();
    let mut ncols = 0usize;
    let mut delim: Option<Option<char>> = co.delimiter.map(Some);
    let mut fields = Vec::new();
    let mut data_rows = 0u64;

    while let Some((ln, raw)) = lines.next_line()? {
        let t = raw.trim();
        if t.is_empty() {
            continue;
        }
        if let Some(c) = t.strip_prefix('#') {
            if let Some(meta) = c.strip_prefix("@sample") {
                let s = crate::csvfmt::parse_sample_meta(meta).map_err(|m| err(ln, m))?;
                b.add_sample(s).map_err(|m| err(ln, m))?;
                continue;
            }
            // Directive `# key = value` / `# key: value`.
            let c = c.trim();
            let kv = c.split_once('=').or_else(|| c.split_once(':'));
            let Some((k, v)) = kv else { continue };
            let (k, v) = (k.trim(), v.trim());
            let kn = normalize_name(k).0;
            if matches!(
                kn.as_str(),
                "angles" | "angle_unit" | "angle_units" | "units"
            ) {
                match AngleUnit::parse(v) {
                    Some(u) => unit = u,
                    None => {
                        return Err(err(
                            ln,
                            format!("unknown angle unit \"{}\" (use deg or rad)", shown(v)),
                        )
                        .with_field(k));
                    }
                }
                continue;
            }
            let Some((field, nunit, scale)) = classify(k) else {
                continue;
            };
            let num = |v: &str| -> Result<(f64, Option<AngleUnit>), DataError> {
                let mut it = v.split_whitespace();
                let n = it.next().unwrap_or("");
                let u = it.next().and_then(AngleUnit::parse);
                parse_num(n)
                    .map(|x| (x, u))
                    .map_err(|m| err(ln, m).with_field(k))
            };
            match field {
                Field::ThetaI => {
                    let (x, u) = num(v)?;
                    cur_theta_i = Some(u.or(nunit).unwrap_or(unit).to_deg(x));
                }
                Field::PhiI => {
                    let (x, u) = num(v)?;
                    cur_phi_i = u.or(nunit).unwrap_or(unit).to_deg(x);
                }
                Field::PhiR => {
                    let (x, u) = num(v)?;
                    cur_phi_r = u.or(nunit).unwrap_or(unit).to_deg(x);
                }
                Field::Lambda => cur_lambda = Some(num(v)?.0 * scale),
                Field::Polarization => {
                    cur_pol =
                        crate::polarization::parse_polarization(v.as_bytes()).ok_or_else(|| {
                            err(
                                ln,
                                format!("expected s, p or unpolarized, found \"{}\"", shown(v)),
                            )
                            .with_field(k)
                        })?;
                }
                Field::Sample => {
                    cur_sample_id = v.to_string();
                    cur_sample = None;
                }
                // `# theta_r = …`, `# brdf = …` are not directives: plain comments.
                _ => {}
            }
            continue;
        }
        let d = *delim.get_or_insert_with(|| {
            if t.contains(',') {
                Some(',')
            } else if t.contains(';') {
                Some(';')
            } else {
                None
            }
        });
        split_fields(raw, d, &mut fields);
        let tok = |i: usize| -> &str {
            let (a, z) = fields[i].1;
            &raw[a..z]
        };
        if slots.is_none() {
            // First content line: header or data?
            let is_header =
                (0..fields.len()).any(|i| tok(i).parse::<f64>().is_err() && !is_missing(tok(i)));
            ncols = fields.len();
            let mut s: [Option<Slot>; NF] = [None; NF];
            if is_header {
                names = (0..fields.len()).map(|i| tok(i).to_string()).collect();
            }
            if let Some(m) = &co.mapping {
                for e in &m.entries {
                    let pos = match &e.column {
                        ColumnRef::Index(i) => {
                            if *i as usize > ncols {
                                return Err(err(ln, format!(
                                    "column mapping puts {} in column {i}, but the file has {ncols} columns",
                                    e.field.short_name()
                                ))
                                .with_field("--columns"));
                            }
                            *i as usize - 1
                        }
                        ColumnRef::Name(n) => {
                            if !is_header {
                                return Err(err(ln, format!(
                                    "column mapping names column \"{}\", but the file has no header line",
                                    shown(n)
                                ))
                                .with_field("--columns"));
                            }
                            let nn = normalize_name(n).0;
                            match names.iter().position(|h| {
                                h.eq_ignore_ascii_case(n) || normalize_name(h).0 == nn
                            }) {
                                Some(p) => p,
                                None => {
                                    return Err(err(ln, format!(
                                        "column mapping names column \"{}\", but the header has: {}",
                                        shown(n),
                                        names.join(", ")
                                    ))
                                    .with_field("--columns"));
                                }
                            }
                        }
                    };
                    let (hu, hs) = if is_header {
                        classify(&names[pos])
                            .map(|(_, u, sc)| (u, sc))
                            .unwrap_or((None, 1.0))
                    } else {
                        (None, 1.0)
                    };
                    s[fi(e.field)] = Some(Slot {
                        pos,
                        unit: e.unit.or(hu),
                        scale: hs,
                    });
                }
            } else if is_header {
                for (i, h) in names.iter().enumerate() {
                    match classify(h) {
                        Some((f, u, sc)) => {
                            if let Some(prev) = s[fi(f)] {
                                return Err(err(ln, format!(
                                    "columns \"{}\" and \"{}\" both look like {}; give a column mapping",
                                    names[prev.pos],
                                    h,
                                    f.short_name()
                                ))
                                .at_column(i as u64 + 1)
                                .with_field(h));
                            }
                            s[fi(f)] = Some(Slot {
                                pos: i,
                                unit: u,
                                scale: sc,
                            });
                        }
                        None => {
                            let h = h.clone();
                            warnings.push(Some(ln), WarningKind::UnknownColumn, || {
                                format!("unknown column \"{}\" ignored", shown(&h))
                            });
                        }
                    }
                }
            } else {
                let order: &[Field] = match ncols {
                    2 => &[Field::ThetaR, Field::Brdf],
                    3 => &[Field::ThetaR, Field::Brdf, Field::Sigma],
                    _ => {
                        return Err(err(
                            ln,
                            format!(
                                "cannot tell which of the {ncols} columns is which: add a header line naming them or give a column mapping such as \"theta_r=1,brdf=2\""
                            ),
                        ));
                    }
                };
                for (i, f) in order.iter().enumerate() {
                    s[fi(*f)] = Some(Slot {
                        pos: i,
                        unit: None,
                        scale: 1.0,
                    });
                }
            }
            for f in [Field::ThetaR, Field::Brdf] {
                if s[fi(f)].is_none() {
                    return Err(err(ln, format!(
                        "bad header: no column for {}; name it in the header (e.g. {}) or give a column mapping",
                        f.short_name(),
                        f.csv_name()
                    ))
                    .with_field(f.short_name()));
                }
            }
            slots = Some(s);
            if is_header {
                continue;
            }
        }
        let s = slots.as_ref().copied().unwrap_or([None; NF]);
        if fields.len() != ncols {
            let what = if names.is_empty() {
                "as in the first data line"
            } else {
                "as in the header"
            };
            let col = fields.len().min(ncols) as u64 + 1;
            return Err(err(
                ln,
                format!(
                    "wrong number of fields: expected {ncols} ({what}), found {}",
                    fields.len()
                ),
            )
            .at_column(col));
        }
        data_rows += 1;
        let fname = |f: Field, pos: usize| -> String {
            if names.is_empty() {
                f.short_name().to_string()
            } else {
                names[pos].clone()
            }
        };
        let get = |f: Field| -> Result<Option<f64>, DataError> {
            let Some(sl) = s[fi(f)] else { return Ok(None) };
            let t = tok(sl.pos);
            if is_missing(t)
                && !matches!(
                    f,
                    Field::ThetaR | Field::Brdf | Field::ThetaI | Field::Lambda
                )
            {
                return Ok(None);
            }
            let v = parse_num(t).map_err(|m| {
                err(ln, m)
                    .at_column(sl.pos as u64 + 1)
                    .with_field(&fname(f, sl.pos))
            })?;
            Ok(Some(match f {
                Field::ThetaI | Field::ThetaR | Field::PhiI | Field::PhiR => {
                    sl.unit.unwrap_or(unit).to_deg(v)
                }
                _ => v * sl.scale,
            }))
        };
        let theta_i = match get(Field::ThetaI)?.or(cur_theta_i) {
            Some(v) => v,
            None => {
                return Err(err(ln, "no θi for this row: add a theta_i column, a \"# theta_i = <deg>\" line before the block, or a default".into())
                    .with_field("theta_i"));
            }
        };
        let lambda = match get(Field::Lambda)?.or(cur_lambda) {
            Some(v) => v,
            None => {
                return Err(err(ln, "no wavelength for this row: add a lambda column, a \"# lambda = <nm>\" line, or a default".into())
                    .with_field("lambda"));
            }
        };
        let pol = match s[fi(Field::Polarization)] {
            Some(sl) if !is_missing(tok(sl.pos)) => crate::polarization::parse_polarization(
                tok(sl.pos).as_bytes(),
            )
            .ok_or_else(|| {
                err(
                    ln,
                    format!(
                        "expected s, p or unpolarized, found \"{}\"",
                        shown(tok(sl.pos))
                    ),
                )
                .at_column(sl.pos as u64 + 1)
                .with_field(&fname(Field::Polarization, sl.pos))
            })?,
            _ => cur_pol,
        };
        let sample = match s[fi(Field::Sample)] {
            Some(sl) if !is_missing(tok(sl.pos)) => {
                b.sample_index(tok(sl.pos)).map_err(|m| err(ln, m))?
            }
            _ => match cur_sample {
                Some(i) => i,
                None => {
                    let i = b.sample_index(&cur_sample_id).map_err(|m| err(ln, m))?;
                    cur_sample = Some(i);
                    i
                }
            },
        };
        let pt = Point {
            sample,
            theta_i_deg: theta_i,
            phi_i_deg: get(Field::PhiI)?.unwrap_or(cur_phi_i),
            theta_r_deg: get(Field::ThetaR)?.unwrap_or(f64::NAN),
            phi_r_deg: get(Field::PhiR)?.unwrap_or(cur_phi_r),
            lambda_nm: lambda,
            polarization: pol,
            brdf: get(Field::Brdf)?.unwrap_or(f64::NAN),
            sigma: get(Field::Sigma)?,
        };
        let brdf = pt.brdf;
        b.push(pt).map_err(|e| {
            let mut de = err(ln, e.message);
            match s[fi(e.field)] {
                Some(sl) => {
                    de = de
                        .at_column(sl.pos as u64 + 1)
                        .with_field(&fname(e.field, sl.pos))
                }
                None => de = de.with_field(e.field.short_name()),
            }
            de
        })?;
        warn_brdf(&mut warnings, Some(ln), brdf, opts.brdf_floor);
    }
    if data_rows == 0 {
        let l = lines.line().max(1);
        return Err(if slots.is_some() {
            err(l, "no data rows after the header".into())
        } else {
            err(l, "empty file: no data rows".into())
        });
    }
    let ds = b.finish();
    crate::warn_duplicates(&ds, &mut warnings);
    Ok(warnings.into_report(ds))
}

/// Options of the column-file writer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ColumnWriteOptions {
    /// Write one block per (sample, polarization, λ, θi), each introduced by
    /// `# sample =`, `# polarization =`, `# lambda =`, `# theta_i =` directive lines,
    /// with only the θr, φi, φr, BRDF and σ columns; otherwise one row per point with
    /// every column.
    pub blocks: bool,
    /// Field separator (default `\t`).
    pub delimiter: char,
}

impl Default for ColumnWriteOptions {
    fn default() -> Self {
        ColumnWriteOptions {
            blocks: false,
            delimiter: '\t',
        }
    }
}

/// Writes a column file that [`read_columns`] reads back.
pub fn write_columns<W: Write>(
    ds: &Dataset,
    w: W,
    o: &ColumnWriteOptions,
) -> Result<(), DataError> {
    let io = |e: std::io::Error| DataError::new(format!("write error: {e}"));
    let d = o.delimiter;
    for s in ds.samples() {
        if s.id.contains(d)
            || s.id.contains(char::is_whitespace)
            || s.id.contains(',')
            || s.id.starts_with('#')
            || s.id.is_empty()
        {
            return Err(DataError::new(format!(
                "sample id \"{}\" cannot be written to a column file (it is empty, starts with #, or holds a separator or a space); use the CSV or JSON format",
                shown(&s.id)
            )));
        }
    }
    let mut w = std::io::BufWriter::new(w);
    writeln!(w, "# specula-data column file (docs/formats.md)").map_err(io)?;
    for s in ds.samples() {
        let j =
            serde_json::to_string(s).map_err(|e| DataError::new(format!("write error: {e}")))?;
        writeln!(w, "#@sample {j}").map_err(io)?;
    }
    let mut line = String::new();
    let sig = |line: &mut String, p: &Point| match p.sigma {
        Some(s) => crate::csvfmt::fmt_num(line, s),
        None => line.push('-'),
    };
    if o.blocks {
        let names = [
            "theta_r_deg",
            "phi_i_deg",
            "phi_r_deg",
            "brdf_sr",
            "sigma_sr",
        ];
        writeln!(w, "{}", names.join(&d.to_string())).map_err(io)?;
        for c in ds.curves() {
            line.clear();
            line.push_str(&format!(
                "# sample = {}\n# polarization = {}\n# lambda = ",
                ds.samples()[c.sample() as usize].id,
                c.polarization().name()
            ));
            crate::csvfmt::fmt_num(&mut line, c.lambda_nm());
            line.push_str("\n# theta_i = ");
            crate::csvfmt::fmt_num(&mut line, c.theta_i_deg());
            line.push('\n');
            w.write_all(line.as_bytes()).map_err(io)?;
            for &r in c.rows() {
                let p = ds.point(r as usize);
                line.clear();
                for v in [p.theta_r_deg, p.phi_i_deg, p.phi_r_deg, p.brdf] {
                    crate::csvfmt::fmt_num(&mut line, v);
                    line.push(d);
                }
                sig(&mut line, &p);
                line.push('\n');
                w.write_all(line.as_bytes()).map_err(io)?;
            }
        }
    } else {
        let names: Vec<&str> = Field::ALL.iter().map(|f| f.csv_name()).collect();
        writeln!(w, "{}", names.join(&d.to_string())).map_err(io)?;
        for p in ds.points() {
            line.clear();
            line.push_str(&ds.samples()[p.sample as usize].id);
            line.push(d);
            for v in [
                p.theta_i_deg,
                p.phi_i_deg,
                p.theta_r_deg,
                p.phi_r_deg,
                p.lambda_nm,
            ] {
                crate::csvfmt::fmt_num(&mut line, v);
                line.push(d);
            }
            line.push_str(p.polarization.name());
            line.push(d);
            crate::csvfmt::fmt_num(&mut line, p.brdf);
            line.push(d);
            sig(&mut line, &p);
            line.push('\n');
            w.write_all(line.as_bytes()).map_err(io)?;
        }
    }
    w.flush().map_err(io)?;
    Ok(())
}
