//! ASTM E1392-style BRDF tables (`.astm`), read only.
//!
//! The common form, as exported by the Cornell Program of Computer Graphics
//! reflectance data and read by libbsdf's `AstmReader`: header lines
//! `KEYWORD value` (`NUM_POINTS n`, `SOURCE …`, …) up to a
//! `VARS theta_i,phi_i,theta_s,phi_s,<value columns>` line, then one comma-separated
//! row per geometry. Angles are radians unless `ANGLE_UNITS deg` is given
//! (a Specula extension) or [`AstmOptions::angle_unit`] says otherwise. Value
//! columns named `<λ>nm` (e.g. `550nm`) give one point per wavelength; a single
//! `BRDF` column takes λ from a `WAVELENGTH <nm>` header line (extension) or the
//! options. The exact standard (ASTM E1392-96) was not available; what is accepted
//! is listed in `docs/formats.md`.

use crate::ReadOptions;
use crate::columns::{AngleUnit, classify};
use crate::dataset::{DatasetBuilder, Field, Point, Sample};
use crate::error::{DataError, ReadReport, WarningKind, Warnings};
use crate::polarization::Polarization;
use crate::text::{LineReader, parse_num, shown, split_fields, warn_brdf};
use std::io::BufRead;

/// Options of the ASTM reader; header keywords fill what is `None`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AstmOptions {
    /// Angle unit (default: the `ANGLE_UNITS` keyword, else radians).
    pub angle_unit: Option<AngleUnit>,
    /// λ for a single value column (default: the `WAVELENGTH` keyword).
    pub lambda_nm: Option<f64>,
    /// Polarization (default: the `POLARIZATION` keyword, else unpolarized).
    pub polarization: Option<Polarization>,
    /// Sample id (default: the `SAMPLE` keyword, else `sample`).
    pub sample: Option<String>,
}

enum Var {
    Angle(Field),
    Value(Option<f64>),
    Sigma,
    Skip,
}

/// Reads an ASTM E1392-style file.
pub fn read_astm<R: BufRead>(
    input: R,
    name: &str,
    opts: &ReadOptions,
) -> Result<ReadReport, DataError> {
    let ao = &opts.astm;
    let mut warnings = Warnings::new(opts.max_warnings_per_kind);
    let err = |line: u64, msg: String| DataError::new(msg).in_file(name).at_line(line);
    let mut lines = LineReader::new(input, name);
    let mut num_points: Option<(u64, u64)> = None;
    let mut unit = ao.angle_unit;
    let mut lambda = ao.lambda_nm;
    let mut pol = ao.polarization;
    let mut sample_id = ao.sample.clone();
    let mut notes: Vec<String> = Vec::new();
    let mut vars: Option<(u64, Vec<(String, Var)>)> = None;
    let mut fields = Vec::new();
    let mut b = DatasetBuilder::new();
    let mut sidx = None;
    let mut rows = 0u64;
    let mut last_line = 0;

    while let Some((ln, raw)) = lines.next_line()? {
        last_line = ln;
        let t = raw.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        if vars.is_none() {
            let (kw, rest) = match t.find(|c: char| c.is_whitespace()) {
                Some(i) => (&t[..i], t[i..].trim()),
                None => (t, ""),
            };
            let k = kw.to_ascii_uppercase();
            match k.as_str() {
                "NUM_POINTS" => {
                    let n = rest.parse::<u64>().map_err(|_| {
                        err(
                            ln,
                            format!(
                                "NUM_POINTS must be a whole number, found \"{}\"",
                                shown(rest)
                            ),
                        )
                        .at_column(2)
                        .with_field("NUM_POINTS")
                    })?;
                    num_points = Some((ln, n));
                }
                "VARS" => {
                    let d = if rest.contains(',') { Some(',') } else { None };
                    split_fields(rest, d, &mut fields);
                    let mut v = Vec::new();
                    for (_, (a, z)) in &fields {
                        let n = rest[*a..*z].to_string();
                        let lower = n.to_ascii_lowercase();
                        let var = if let Some(l) = lower
                            .strip_suffix("nm")
                            .and_then(|x| x.trim().parse::<f64>().ok())
                        {
                            Var::Value(Some(l))
                        } else {
                            match classify(&n) {
                                Some((
                                    f @ (Field::ThetaI | Field::PhiI | Field::ThetaR | Field::PhiR),
                                    _,
                                    _,
                                )) => Var::Angle(f),
                                Some((Field::Brdf, _, _)) => Var::Value(None),
                                Some((Field::Sigma, _, _)) => Var::Sigma,
                                _ if matches!(
                                    lower.as_str(),
                                    "r" | "g" | "b" | "x" | "y" | "z"
                                ) =>
                                {
                                    return Err(err(ln, format!(
                                        "VARS column \"{n}\" is a colour channel; colour (RGB/XYZ) data has no wavelength and is not supported"
                                    ))
                                    .with_field("VARS"));
                                }
                                _ => {
                                    let n2 = n.clone();
                                    warnings.push(Some(ln), WarningKind::UnknownColumn, || {
                                        format!("unknown VARS column \"{}\" ignored", shown(&n2))
                                    });
                                    Var::Skip
                                }
                            }
                        };
                        v.push((n, var));
                    }
                    for f in [Field::ThetaI, Field::ThetaR] {
                        if !v.iter().any(|(_, x)| matches!(x, Var::Angle(g) if *g == f)) {
                            return Err(err(ln, format!(
                                "VARS has no {} column (expected e.g. VARS theta_i,phi_i,theta_s,phi_s,BRDF)",
                                if f == Field::ThetaI { "theta_i" } else { "theta_s" }
                            ))
                            .with_field("VARS"));
                        }
                    }
                    let nvals = v.iter().filter(|(_, x)| matches!(x, Var::Value(_))).count();
                    if nvals == 0 {
                        return Err(err(
                            ln,
                            "VARS has no value column (e.g. BRDF or 550nm)".into(),
                        )
                        .with_field("VARS"));
                    }
                    if v.iter().any(|(_, x)| matches!(x, Var::Value(None))) && lambda.is_none() {
                        return Err(err(ln, "the value column has no wavelength: add a WAVELENGTH <nm> line before VARS, name the column like 550nm, or set the wavelength in the options".into()).with_field("VARS"));
                    }
                    vars = Some((ln, v));
                    let id = sample_id
                        .clone()
                        .unwrap_or_else(|| crate::csvfmt::DEFAULT_SAMPLE_ID.to_string());
                    let mut s = Sample::new(id);
                    if !notes.is_empty() {
                        s.notes = Some(notes.join("; "));
                    }
                    sidx = Some(b.add_sample(s).map_err(|m| err(ln, m))?);
                }
                "WAVELENGTH" if ao.lambda_nm.is_none() => {
                    let v = rest.split_whitespace().next().unwrap_or("");
                    lambda = Some(parse_num(v).map_err(|m| err(ln, m).with_field("WAVELENGTH"))?);
                }
                "POLARIZATION" if ao.polarization.is_none() => {
                    pol = Some(
                        crate::polarization::parse_polarization(rest.as_bytes()).ok_or_else(
                            || {
                                err(
                                    ln,
                                    format!(
                                        "expected s, p or unpolarized, found \"{}\"",
                                        shown(rest)
                                    ),
                                )
                                .with_field("POLARIZATION")
                            },
                        )?,
                    );
                }
                "ANGLE_UNITS" if ao.angle_unit.is_none() => {
                    unit = Some(match rest.to_ascii_lowercase().as_str() {
                        "deg" | "degree" | "degrees" => AngleUnit::Degrees,
                        "rad" | "radian" | "radians" => AngleUnit::Radians,
                        _ => {
                            return Err(err(
                                ln,
                                format!(
                                    "ANGLE_UNITS must be deg or rad, found \"{}\"",
                                    shown(rest)
                                ),
                            )
                            .with_field("ANGLE_UNITS"));
                        }
                    });
                }
                "SAMPLE" | "SAMPLE_ID" if ao.sample.is_none() => sample_id = Some(rest.to_string()),
                _ if kw.parse::<f64>().is_ok()
                    || kw
                        .split(',')
                        .next()
                        .is_some_and(|x| x.trim().parse::<f64>().is_ok()) =>
                {
                    return Err(err(ln, "data row before the VARS line: the header must end with VARS theta_i,phi_i,theta_s,phi_s,...".into()).at_column(1));
                }
                _ => {
                    if !kw
                        .chars()
                        .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
                    {
                        return Err(err(ln, format!("bad header line: expected KEYWORD value (e.g. NUM_POINTS 100 or VARS ...), found \"{}\"", shown(t))).at_column(1));
                    }
                    notes.push(format!("{kw} {rest}").trim().to_string());
                }
            }
            continue;
        }
        let Some((_, v)) = &vars else { continue };
        let d = if t.contains(',') { Some(',') } else { None };
        split_fields(raw, d, &mut fields);
        if fields.len() != v.len() {
            return Err(err(
                ln,
                format!(
                    "wrong number of fields: expected {} (as in VARS), found {}",
                    v.len(),
                    fields.len()
                ),
            )
            .at_column(fields.len().min(v.len()) as u64 + 1));
        }
        rows += 1;
        let u = unit.unwrap_or(AngleUnit::Radians);
        let mut ang = [0.0f64; 4];
        let mut sigma = None;
        let mut col_of = [0u64; 4];
        for (i, (n, var)) in v.iter().enumerate() {
            let (a, z) = fields[i].1;
            let tok = &raw[a..z];
            match var {
                Var::Angle(f) => {
                    let x = parse_num(tok)
                        .map_err(|m| err(ln, m).at_column(i as u64 + 1).with_field(n))?;
                    let deg = match u {
                        AngleUnit::Radians => x.to_degrees(),
                        AngleUnit::Degrees => x,
                    };
                    let k = match f {
                        Field::ThetaI => 0,
                        Field::PhiI => 1,
                        Field::ThetaR => 2,
                        _ => 3,
                    };
                    ang[k] = deg;
                    col_of[k] = i as u64 + 1;
                }
                Var::Sigma => {
                    sigma = Some(
                        parse_num(tok)
                            .map_err(|m| err(ln, m).at_column(i as u64 + 1).with_field(n))?,
                    )
                }
                _ => {}
            }
        }
        for (i, (n, var)) in v.iter().enumerate() {
            let Var::Value(l) = var else { continue };
            let (a, z) = fields[i].1;
            let f = parse_num(&raw[a..z])
                .map_err(|m| err(ln, m).at_column(i as u64 + 1).with_field(n))?;
            let p = Point {
                sample: sidx.unwrap_or(0),
                theta_i_deg: ang[0],
                phi_i_deg: ang[1],
                theta_r_deg: ang[2],
                phi_r_deg: ang[3],
                lambda_nm: l.or(lambda).unwrap_or(f64::NAN),
                polarization: pol.unwrap_or(Polarization::Unpolarized),
                brdf: f,
                sigma,
            };
            b.push(p).map_err(|e| {
                let (col, fname) = match e.field {
                    Field::ThetaI => (col_of[0], v[col_of[0].saturating_sub(1) as usize].0.clone()),
                    Field::PhiI => (col_of[1], v[col_of[1].saturating_sub(1) as usize].0.clone()),
                    Field::ThetaR => (col_of[2], v[col_of[2].saturating_sub(1) as usize].0.clone()),
                    Field::PhiR => (col_of[3], v[col_of[3].saturating_sub(1) as usize].0.clone()),
                    _ => (i as u64 + 1, n.clone()),
                };
                let hint = if u == AngleUnit::Radians
                    && matches!(e.field, Field::ThetaI | Field::ThetaR)
                {
                    " (angles are read as radians; add ANGLE_UNITS deg if the file is in degrees)"
                } else {
                    ""
                };
                let mut de = err(ln, format!("{}{hint}", e.message)).with_field(&fname);
                if col > 0 {
                    de = de.at_column(col);
                }
                de
            })?;
            warn_brdf(&mut warnings, Some(ln), f, opts.brdf_floor);
        }
    }
    if vars.is_none() {
        if last_line == 0 {
            return Err(err(
                1,
                "empty file: expected an ASTM E1392 header (NUM_POINTS, VARS) and data rows".into(),
            ));
        }
        return Err(err(
            last_line,
            "no VARS line: the header must end with VARS theta_i,phi_i,theta_s,phi_s,...".into(),
        )
        .with_field("VARS"));
    }
    if let Some((nl, n)) = num_points
        && n != rows
    {
        return Err(err(
            last_line.max(nl),
            format!(
                "NUM_POINTS (line {nl}) is {n}, but the file has {rows} data rows{}",
                if rows < n { " (truncated file?)" } else { "" }
            ),
        )
        .with_field("NUM_POINTS"));
    }
    if rows == 0 {
        return Err(err(last_line, "no data rows after VARS".into()));
    }
    let ds = b.finish();
    crate::warn_duplicates(&ds, &mut warnings);
    Ok(warnings.into_report(ds))
}
