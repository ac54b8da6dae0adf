//! The project's CSV format (`specula-data CSV v1`), read with the `csv` crate.
//!
//! ```text
//! # specula-data CSV v1
//! #@sample {"id":"1#","material":"aluminium","ra_um":0.465}
//! sample,theta_i_deg,phi_i_deg,theta_r_deg,phi_r_deg,lambda_nm,polarization,brdf_sr,sigma_sr
//! 1#,30,0,29,180,1550,s,0.82,
//! ```
//!
//! Every column, unit and default is documented in `docs/formats.md`.

use crate::ReadOptions;
use crate::dataset::{Dataset, DatasetBuilder, Field, Point, Sample, SampleIdx};
use crate::error::{DataError, ReadReport, WarningKind};
use crate::polarization::Polarization;
use crate::rows::Rows;
use crate::text::{parse_num_bytes, shown};
use std::io::{BufRead, Read, Write};

/// The sample id used when the CSV has no `sample` column.
pub const DEFAULT_SAMPLE_ID: &str = "sample";

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Col {
    F(Field),
    Material,
    RaUm,
    Notes,
    Unknown,
}

fn column_of(name: &str) -> Col {
    let n = name.trim().to_ascii_lowercase();
    for f in Field::ALL {
        if n == f.csv_name() {
            return Col::F(f);
        }
    }
    match n.as_str() {
        "material" => Col::Material,
        "ra_um" => Col::RaUm,
        "notes" => Col::Notes,
        _ => Col::Unknown,
    }
}

struct NumCache {
    raw: Vec<u8>,
    val: f64,
    valid: bool,
}

impl NumCache {
    fn new() -> Self {
        NumCache {
            raw: Vec::new(),
            val: 0.0,
            valid: false,
        }
    }
    #[inline]
    fn get(&mut self, rec: &Fields<'_>, i: usize) -> Result<f64, String> {
        let b = &rec[i];
        if let Some(v) = parse_integer(b) {
            return Ok(v);
        }
        if self.valid && self.raw == b {
            return Ok(self.val);
        }
        let v = field_number(rec, i)?;
        self.raw.resize(b.len(), 0);
        self.raw.copy_from_slice(b);
        self.val = v;
        self.valid = true;
        Ok(v)
    }
}

/// Reads the project CSV from a buffered reader. `name` is used in messages.
pub fn read_csv<R: BufRead>(
    input: R,
    name: &str,
    opts: &ReadOptions,
) -> Result<ReadReport, DataError> {
    read_csv_sized(input, name, opts, 0)
}

/// [`read_csv`] with the input size in bytes when known (0 if not), to reserve room.
pub(crate) fn read_csv_sized<R: BufRead>(
    input: R,
    name: &str,
    opts: &ReadOptions,
    size: u64,
) -> Result<ReadReport, DataError> {
    match read_csv_impl(input, name, opts, true, size)? {
        Scanned::Read(r) => Ok(*r),
        Scanned::Scan(_) => Err(DataError::new("internal: scan result from a read").in_file(name)),
    }
}

/// What a streaming check of a file found: the rows are range-checked and
/// counted but not stored, so memory stays constant whatever the file size.
#[derive(Debug, Clone)]
pub struct ScanReport {
    /// Number of data rows (all valid).
    pub rows: u64,
    /// The samples (from `#@sample` lines and the sample column).
    pub samples: Vec<Sample>,
    /// Warnings kept (see [`ReadReport::warnings`]).
    pub warnings: Vec<crate::Warning>,
    /// Warnings counted per kind.
    pub counts: std::collections::BTreeMap<WarningKind, u64>,
}

/// Checks a project CSV without storing it (streaming; same errors and warnings
/// as [`read_csv`], except duplicate points, which need the stored table).
pub fn scan_csv<R: BufRead>(
    input: R,
    name: &str,
    opts: &ReadOptions,
) -> Result<ScanReport, DataError> {
    match read_csv_impl(input, name, opts, false, 0)? {
        Scanned::Scan(r) => Ok(r),
        Scanned::Read(_) => Err(DataError::new("internal: read result from a scan").in_file(name)),
    }
}

enum Scanned {
    Read(Box<ReadReport>),
    Scan(ScanReport),
}

fn read_csv_impl<R: BufRead>(
    input: R,
    name: &str,
    opts: &ReadOptions,
    store: bool,
    size: u64,
) -> Result<Scanned, DataError> {
    // About 30 bytes a row at the least: reserve for the rows the input can hold.
    let b = if store {
        DatasetBuilder::with_capacity((size / 30).min(1 << 27) as usize)
    } else {
        DatasetBuilder::new()
    };
    let mut rows = Rows::with_builder(name, opts, b);
    let mut recs = Records::new(input, name);
    let header_line = preamble(&mut recs, &mut rows)?;
    let layout = CsvLayout::from_header(&recs.rec.fields(), header_line, &mut rows)?;
    let mut reader = CsvRows::new(&layout, &mut rows, header_line)?;
    let mut n_rows = 0u64;
    loop {
        let line = match recs.next()? {
            None => break,
            Some(Item::Meta(ln, meta)) => {
                rows.sample_meta(ln, &meta)?;
                continue;
            }
            Some(Item::Record(ln)) => ln,
        };
        n_rows += 1;
        reader.row(&mut rows, line, &recs.rec.fields(), store)?;
    }
    if !store {
        let samples = rows.b.finish().samples().to_vec();
        return Ok(Scanned::Scan(ScanReport {
            rows: n_rows,
            samples,
            warnings: rows.warnings.list,
            counts: rows.warnings.counts,
        }));
    }
    Ok(Scanned::Read(Box::new(rows.finish())))
}

/// The leading comments (with `#@sample` metadata) up to the header line; the
/// header is then `recs.rec`, and its line is returned.
pub(crate) fn preamble<R: BufRead>(
    recs: &mut Records<'_, R>,
    rows: &mut Rows<'_>,
) -> Result<u64, DataError> {
    loop {
        match recs.next()? {
            None => {
                return Err(rows.err(
                    recs.line.max(1),
                    "empty file: no header line (expected a line naming the columns, e.g. \"sample,theta_i_deg,...\")",
                ));
            }
            Some(Item::Meta(ln, meta)) => rows.sample_meta(ln, &meta)?,
            Some(Item::Record(ln)) => return Ok(ln),
        }
    }
}

/// Which column holds what, from the header line.
pub(crate) struct CsvLayout {
    names: Vec<String>,
    pub(crate) ncols: usize,
    sample: Option<usize>,
    theta_i: usize,
    phi_i: Option<usize>,
    theta_r: usize,
    phi_r: Option<usize>,
    lambda: usize,
    pol: Option<usize>,
    brdf: usize,
    sigma: Option<usize>,
    sigma_run: Option<usize>,
    /// The per-row sample metadata columns: material, ra_um, notes.
    pub(crate) meta: [Option<usize>; 3],
}

impl CsvLayout {
    /// The header's columns: each known at most once (an unknown one is a
    /// warning), θi, θr, λ and BRDF present.
    pub(crate) fn from_header(
        rec: &Fields<'_>,
        header_line: u64,
        rows: &mut Rows<'_>,
    ) -> Result<Self, DataError> {
        let names: Vec<String> = (0..rec.len())
            .map(|i| String::from_utf8_lossy(&rec[i]).into_owned())
            .collect();
        let mut pos = [None::<usize>; Field::ALL.len()];
        let mut meta = [None::<usize>; 3];
        for (i, n) in names.iter().enumerate() {
            let slot = match column_of(n) {
                Col::F(f) => &mut pos[Field::ALL.iter().position(|g| *g == f).unwrap_or(0)],
                Col::Material => &mut meta[0],
                Col::RaUm => &mut meta[1],
                Col::Notes => &mut meta[2],
                Col::Unknown => {
                    rows.warnings
                        .push(Some(header_line), WarningKind::UnknownColumn, || {
                            format!("unknown column \"{}\" ignored", shown(n))
                        });
                    continue;
                }
            };
            if slot.is_some() {
                return Err(rows.loc.field_err(
                    header_line,
                    i,
                    n,
                    format!("column \"{n}\" appears twice"),
                ));
            }
            *slot = Some(i);
        }
        let p = |f: Field| pos[Field::ALL.iter().position(|g| *g == f).unwrap_or(0)];
        for f in [Field::ThetaI, Field::ThetaR, Field::Lambda, Field::Brdf] {
            if p(f).is_none() {
                let found = if names.iter().all(|n| n.parse::<f64>().is_ok()) {
                    " (the first line holds numbers: is the header missing?)".to_string()
                } else {
                    String::new()
                };
                return Err(rows.err(header_line, format!(
                    "bad header: required column \"{}\" is missing; the header must name at least theta_i_deg, theta_r_deg, lambda_nm, brdf_sr{found}",
                    f.csv_name()
                ))
                .with_field(f.csv_name()));
            }
        }
        Ok(CsvLayout {
            ncols: names.len(),
            names,
            sample: p(Field::Sample),
            theta_i: p(Field::ThetaI).unwrap_or(0),
            phi_i: p(Field::PhiI),
            theta_r: p(Field::ThetaR).unwrap_or(0),
            phi_r: p(Field::PhiR),
            lambda: p(Field::Lambda).unwrap_or(0),
            pol: p(Field::Polarization),
            brdf: p(Field::Brdf).unwrap_or(0),
            sigma: p(Field::Sigma),
            sigma_run: p(Field::SigmaRun),
            meta,
        })
    }

    /// The column of a field, if the file has one.
    fn column(&self, f: Field) -> Option<usize> {
        match f {
            Field::ThetaI => Some(self.theta_i),
            Field::PhiI => self.phi_i,
            Field::ThetaR => Some(self.theta_r),
            Field::PhiR => self.phi_r,
            Field::Lambda => Some(self.lambda),
            Field::Brdf => Some(self.brdf),
            Field::Sigma => self.sigma,
            Field::SigmaRun => self.sigma_run,
            Field::Sample => self.sample,
            Field::Polarization => self.pol,
        }
    }
}

/// The data rows' phase: fields to a point, with the last sample id,
/// polarization and each column's last number remembered (a curve repeats them).
pub(crate) struct CsvRows<'l> {
    l: &'l CsvLayout,
    caches: Vec<NumCache>,
    last_sample: Option<(Vec<u8>, SampleIdx)>,
    last_pol: Option<(Vec<u8>, Polarization)>,
    /// The sample of every row when there is no sample column.
    default_sample: Option<SampleIdx>,
}

impl<'l> CsvRows<'l> {
    pub(crate) fn new(
        l: &'l CsvLayout,
        rows: &mut Rows<'_>,
        header_line: u64,
    ) -> Result<Self, DataError> {
        let default_sample = if l.sample.is_none() {
            Some(match rows.b.find_sample(DEFAULT_SAMPLE_ID) {
                Some(i) => i,
                None => rows
                    .b
                    .sample_index(DEFAULT_SAMPLE_ID)
                    .map_err(|m| rows.err(header_line, m))?,
            })
        } else {
            None
        };
        Ok(CsvRows {
            l,
            caches: (0..l.ncols).map(|_| NumCache::new()).collect(),
            last_sample: None,
            last_pol: None,
            default_sample,
        })
    }

    /// One data record of `line`: stored (or only checked when `store` is false).
    #[inline]
    pub(crate) fn row(
        &mut self,
        rows: &mut Rows<'_>,
        line: u64,
        rec: &Fields<'_>,
        store: bool,
    ) -> Result<(), DataError> {
        let l = self.l;
        let (loc, ncols) = (rows.loc, l.ncols);
        if rec.len() != ncols {
            let e = loc.wrong_count(line, ncols, rec.len(), "as in the header");
            return Err(if rec.len() < ncols {
                e.with_field(&l.names[rec.len()])
            } else {
                e
            });
        }
        let fe = |i: usize, msg: String| loc.field_err(line, i, &l.names[i], msg);
        let sample = self.sample(rows, rec, &fe)?;
        if l.meta != [None; 3] {
            sample_columns(l, rows, rec, sample, &fe)?;
        }
        let polarization = self.polarization(rec, &fe)?;
        let caches = &mut self.caches;
        let mut num =
            |i: usize| -> Result<f64, DataError> { caches[i].get(rec, i).map_err(|m| fe(i, m)) };
        // BRDF and σ differ from row to row: parsed without the cache.
        let measured = |i: usize| -> Result<f64, DataError> {
            parse_integer(&rec[i])
                .map_or_else(|| field_number(rec, i), Ok)
                .map_err(|m| fe(i, m))
        };
        let sigma = match l.sigma {
            Some(i) if !rec[i].is_empty() => Some(measured(i)?),
            _ => None,
        };
        let sigma_run = match l.sigma_run {
            Some(i) if !rec[i].is_empty() => Some(measured(i)?),
            _ => None,
        };
        let theta_i_deg = num(l.theta_i)?;
        let phi_i_deg = match l.phi_i {
            Some(i) if !rec[i].is_empty() => num(i)?,
            _ => 0.0,
        };
        let theta_r_deg = num(l.theta_r)?;
        let phi_r_deg = match l.phi_r {
            Some(i) if !rec[i].is_empty() => num(i)?,
            _ => 180.0,
        };
        let pt = Point {
            sample,
            theta_i_deg,
            phi_i_deg,
            theta_r_deg,
            phi_r_deg,
            lambda_nm: num(l.lambda)?,
            polarization,
            brdf: measured(l.brdf)?,
            sigma,
            sigma_run,
        };
        rows.push(Some(line), pt, store, |e| match l.column(e.field) {
            Some(i) => fe(i, e.message),
            None => loc.err(line, e.message).with_field(e.field.csv_name()),
        })
    }

    /// The row's sample: the sample column's id (empty: the default), else the
    /// default sample.
    fn sample(
        &mut self,
        rows: &mut Rows<'_>,
        rec: &Fields<'_>,
        fe: &impl Fn(usize, String) -> DataError,
    ) -> Result<SampleIdx, DataError> {
        let Some(i) = self.l.sample else {
            return Ok(self.default_sample.unwrap_or(0));
        };
        let raw = &rec[i];
        match &self.last_sample {
            Some((r, s)) if r.as_slice() == raw => Ok(*s),
            _ => {
                let id = std::str::from_utf8(raw)
                    .map_err(|_| fe(i, "sample id is not valid UTF-8".into()))?;
                let id = if id.is_empty() { DEFAULT_SAMPLE_ID } else { id };
                let s = rows.b.sample_index(id).map_err(|m| fe(i, m))?;
                self.last_sample = Some((raw.to_vec(), s));
                Ok(s)
            }
        }
    }

    /// The row's polarization (no column or an empty field: unpolarized).
    fn polarization(
        &mut self,
        rec: &Fields<'_>,
        fe: &impl Fn(usize, String) -> DataError,
    ) -> Result<Polarization, DataError> {
        let Some(i) = self.l.pol else {
            return Ok(Polarization::Unpolarized);
        };
        let raw = &rec[i];
        match &self.last_pol {
            Some((r, p)) if r.as_slice() == raw => Ok(*p),
            _ => {
                let p = if raw.is_empty() {
                    Polarization::Unpolarized
                } else {
                    crate::polarization::parse_polarization(raw).ok_or_else(|| {
                        fe(
                            i,
                            format!(
                                "expected s, p or unpolarized, found \"{}\"",
                                shown(&String::from_utf8_lossy(raw))
                            ),
                        )
                    })?
                };
                self.last_pol = Some((raw.to_vec(), p));
                Ok(p)
            }
        }
    }
}

/// The per-row sample metadata columns (material, ra_um, notes): each sets the
/// sample's value once; a different value later is an error.
fn sample_columns(
    l: &CsvLayout,
    rows: &mut Rows<'_>,
    rec: &Fields<'_>,
    sample: SampleIdx,
    fe: &impl Fn(usize, String) -> DataError,
) -> Result<(), DataError> {
    for (k, mp) in l.meta.iter().enumerate() {
        let Some(i) = *mp else { continue };
        if rec[i].is_empty() {
            continue;
        }
        let v = String::from_utf8_lossy(&rec[i]).into_owned();
        let sm = rows
            .b
            .sample_mut(sample)
            .ok_or_else(|| fe(i, "no sample".into()))?;
        let id = sm.id.clone();
        let conflict = |old: &str| {
            fe(
                i,
                format!(
                    "sample \"{id}\" has {} \"{}\" here but \"{}\" earlier",
                    l.names[i],
                    shown(&v),
                    shown(old)
                ),
            )
        };
        match k {
            0 => match &sm.material {
                None => sm.material = Some(v.clone()),
                Some(o) if *o != v => return Err(conflict(o)),
                _ => {}
            },
            1 => {
                let r = parse_num_bytes(&rec[i]).map_err(|m| fe(i, m))?;
                if r < 0.0 {
                    return Err(fe(i, format!("Ra must be ≥ 0 µm, found {r}")));
                }
                match sm.ra_um {
                    None => sm.ra_um = Some(r),
                    Some(o) if o != r => return Err(conflict(&o.to_string())),
                    _ => {}
                }
            }
            _ => match &sm.notes {
                None => sm.notes = Some(v.clone()),
                Some(o) if *o != v => return Err(conflict(o)),
                _ => {}
            },
        }
    }
    Ok(())
}

/// The index of the next byte at or after `i` that is a comma, a quote or a
/// control byte (tab included), or `b.len()`. Eight bytes at a time: this runs
/// once per field and dominates unoptimized builds.
#[inline]
fn next_special(b: &[u8], mut i: usize) -> usize {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    let n = b.len();
    while i + 8 <= n {
        let mut w = [0u8; 8];
        w.copy_from_slice(&b[i..i + 8]);
        let x = u64::from_le_bytes(w);
        let comma = x ^ (LO * b',' as u64);
        let quote = x ^ (LO * b'"' as u64);
        let t = (comma.wrapping_sub(LO) & !comma)
            | (quote.wrapping_sub(LO) & !quote)
            | (x.wrapping_sub(LO * 0x20) & !x);
        if t & HI != 0 {
            break;
        }
        i += 8;
    }
    while i < n {
        let c = b[i];
        if c == b',' || c == b'"' || c < 0x20 {
            return i;
        }
        i += 1;
    }
    n
}

/// A field of at most 15 decimal digits with an optional sign, as the exact
/// `f64` it denotes (below 2⁵³, so the same value `str::parse` gives, `-0` as
/// −0.0); `None` for anything else. Most angle and λ fields are such integers.
#[inline]
fn parse_integer(b: &[u8]) -> Option<f64> {
    let (neg, digits) = match b {
        [b'-', rest @ ..] => (true, rest),
        [b'+', rest @ ..] => (false, rest),
        _ => (false, b),
    };
    if digits.is_empty() || digits.len() > 15 {
        return None;
    }
    let mut v = 0u64;
    for &c in digits {
        let d = c.wrapping_sub(b'0');
        if d > 9 {
            return None;
        }
        v = v * 10 + u64::from(d);
    }
    let f = v as f64;
    Some(if neg { -f } else { f })
}

/// Field `i` of a record (trimmed) as a finite number: as text without a second
/// UTF-8 check when the record's text is known to be UTF-8 ([`Fields::text`]).
#[inline]
fn field_number(rec: &Fields<'_>, i: usize) -> Result<f64, String> {
    let s = match rec.text {
        Some(t) => {
            let (a, z) = rec.spans[i];
            t.get(a..z)
        }
        None => std::str::from_utf8(&rec[i]).ok(),
    };
    match s {
        Some(s) => match s.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => crate::text::parse_num(s),
        },
        None => parse_num_bytes(&rec[i]),
    }
}

/// One record: the bytes and the spans of its fields.
#[derive(Default)]
pub(crate) struct Rec {
    buf: Vec<u8>,
    spans: Vec<(usize, usize)>,
}

impl Rec {
    /// The record's fields, borrowed.
    pub(crate) fn fields(&self) -> Fields<'_> {
        Fields {
            buf: &self.buf,
            text: None,
            spans: &self.spans,
        }
    }
}

/// The fields of one record: a line's bytes (or a record's, unquoted) and the
/// spans of its fields in them, so that a line read in place is not copied.
#[derive(Clone, Copy)]
pub(crate) struct Fields<'a> {
    pub(crate) buf: &'a [u8],
    /// The same bytes as text, when they are known to be UTF-8 (a chunk checked
    /// whole): its fields' numbers are parsed without another check.
    pub(crate) text: Option<&'a str>,
    pub(crate) spans: &'a [(usize, usize)],
}

impl Fields<'_> {
    fn len(&self) -> usize {
        self.spans.len()
    }
}

impl std::ops::Index<usize> for Fields<'_> {
    type Output = [u8];
    fn index(&self, i: usize) -> &[u8] {
        let (a, z) = self.spans[i];
        &self.buf[a..z]
    }
}

/// How a line split into fields.
pub(crate) enum Split {
    /// Unquoted: the spans are its fields (trimmed).
    Plain,
    /// It has a `"`: the `csv` crate must read the record (maybe over several lines).
    Quoted,
    /// A control byte (other than tab) at this 0-based position.
    Control(usize, u8),
}

/// Splits an unquoted line on commas into trimmed field spans (one pass: field
/// spans, quotes, control bytes; a plain loop: `memchr` per field costs more than
/// it saves on short lines).
#[inline]
pub(crate) fn split_line(raw: &[u8], spans: &mut Vec<(usize, usize)>) -> Split {
    spans.clear();
    let mut a = 0;
    let mut i = 0;
    let n = raw.len();
    while i < n {
        i = next_special(raw, i);
        if i >= n {
            break;
        }
        let c = raw[i];
        if c == b',' {
            spans.push(trim_span(raw, a, i));
            a = i + 1;
        } else if c == b'"' {
            return Split::Quoted;
        } else if c != b'\t' {
            return Split::Control(i, c);
        }
        i += 1;
    }
    spans.push(trim_span(raw, a, n));
    Split::Plain
}

enum Item {
    /// A `#@sample` line: its line and the JSON after the tag.
    Meta(u64, String),
    /// A record starting on this line, now in `Records::rec`.
    Record(u64),
}

/// Streams records line by line. Lines without a `"` are split on commas here
/// (the fast path); a record with quotes (possibly over several lines) is parsed
/// by the `csv` crate. Comment lines start with `#`; blank lines are skipped.
pub(crate) struct Records<'n, R> {
    r: R,
    name: &'n str,
    raw: Vec<u8>,
    pub(crate) rec: Rec,
    pub(crate) line: u64,
}

fn trim_span(b: &[u8], mut a: usize, mut z: usize) -> (usize, usize) {
    while a < z && (b[a] == b' ' || b[a] == b'\t') {
        a += 1;
    }
    while z > a && (b[z - 1] == b' ' || b[z - 1] == b'\t') {
        z -= 1;
    }
    (a, z)
}

impl<'n, R: BufRead> Records<'n, R> {
    pub(crate) fn new(r: R, name: &'n str) -> Self {
        Records {
            r,
            name,
            raw: Vec::with_capacity(256),
            rec: Rec::default(),
            line: 0,
        }
    }

    fn err(&self, line: u64, msg: String) -> DataError {
        DataError::new(msg).in_file(self.name).at_line(line)
    }

    /// Reads one physical line into `raw` (appending); false at the end.
    fn read_line(&mut self) -> Result<bool, DataError> {
        let start = self.raw.len();
        let n = (&mut self.r)
            .take(crate::text::MAX_LINE as u64 + 1)
            .read_until(b'\n', &mut self.raw)
            .map_err(|e| self.err(self.line + 1, format!("read error: {e}")))?;
        if n == 0 {
            return Ok(false);
        }
        self.line += 1;
        if n > crate::text::MAX_LINE {
            return Err(self.err(
                self.line,
                format!(
                    "line is longer than {} MiB; this is not a text data file",
                    crate::text::MAX_LINE >> 20
                ),
            ));
        }
        if self.raw.last() == Some(&b'\n') {
            self.raw.pop();
        }
        if self.raw.last() == Some(&b'\r') {
            self.raw.pop();
        }
        if self.line == 1 && self.raw.starts_with(b"\xEF\xBB\xBF") {
            self.raw.drain(..3);
        }
        let l = &self.raw[start..];
        if std::str::from_utf8(l).is_err()
            && let Err((col, msg)) = crate::text::check_text(l)
        {
            return Err(self.err(self.line, msg).at_column(col));
        }
        Ok(true)
    }

    fn next(&mut self) -> Result<Option<Item>, DataError> {
        loop {
            self.raw.clear();
            if !self.read_line()? {
                return Ok(None);
            }
            let first = self.line;
            let t = self.raw.trim_ascii_start();
            if t.is_empty() {
                continue;
            }
            if t[0] == b'#' {
                if let Some(m) = t.strip_prefix(b"#@sample") {
                    return Ok(Some(Item::Meta(
                        first,
                        String::from_utf8_lossy(m).into_owned(),
                    )));
                }
                continue;
            }
            match split_line(&self.raw, &mut self.rec.spans) {
                Split::Plain => {
                    self.rec.buf.clear();
                    std::mem::swap(&mut self.rec.buf, &mut self.raw);
                    return Ok(Some(Item::Record(first)));
                }
                Split::Quoted => {}
                Split::Control(i, c) => {
                    let col = crate::text::check_text(&self.raw)
                        .err()
                        .map(|e| e.0)
                        .unwrap_or(i as u64 + 1);
                    return Err(self
                        .err(
                            first,
                            format!(
                                "binary data: control byte 0x{c:02x}; this is not a text data file"
                            ),
                        )
                        .at_column(col));
                }
            }
            let rec = &mut self.rec;
            rec.buf.clear();
            rec.spans.clear();
            // Quoted fields: gather lines until the quotes balance.
            while self.raw.iter().filter(|&&c| c == b'"').count() % 2 == 1 {
                self.raw.push(b'\n');
                if !self.read_line()? {
                    return Err(self.err(
                        first,
                        "unterminated quoted field: a \" opened on this line is never closed"
                            .into(),
                    ));
                }
            }
            let mut rdr = csv::ReaderBuilder::new()
                .has_headers(false)
                .flexible(true)
                .trim(csv::Trim::All)
                .from_reader(self.raw.as_slice());
            let mut br = csv::ByteRecord::new();
            match rdr.read_byte_record(&mut br) {
                Ok(true) => {}
                Ok(false) => continue,
                Err(e) => return Err(self.err(first, format!("bad CSV: {e}"))),
            }
            let rec = &mut self.rec;
            for f in br.iter() {
                let a = rec.buf.len();
                rec.buf.extend_from_slice(f);
                rec.spans.push((a, rec.buf.len()));
            }
            return Ok(Some(Item::Record(first)));
        }
    }
}

/// Parses the JSON of a `#@sample {...}` line.
pub(crate) fn parse_sample_meta(meta: &str) -> Result<Sample, String> {
    let s: Sample = serde_json::from_str(meta.trim()).map_err(|e| {
        let m = e.to_string();
        let m = match m.rfind(" at line ") {
            Some(i) => m[..i].to_string(),
            None => m,
        };
        format!("bad #@sample line: {m} (expected #@sample {{\"id\":\"...\", \"material\":\"...\", \"ra_um\":0.1, \"notes\":\"...\"}})")
    })?;
    if s.id.is_empty() {
        return Err("bad #@sample line: empty id".into());
    }
    if let Some(r) = s.ra_um
        && !(r.is_finite() && r >= 0.0)
    {
        return Err(format!(
            "bad #@sample line: ra_um must be a finite number ≥ 0, found {r}"
        ));
    }
    Ok(s)
}

/// Formats a number so that it reads back to the same `f64` (shortest form;
/// exponent notation for very small or large magnitudes).
pub(crate) fn fmt_num(out: &mut String, v: f64) {
    use std::fmt::Write as _;
    let a = v.abs();
    if v == 0.0 || (1e-4..1e15).contains(&a) {
        let _ = write!(out, "{v}");
    } else {
        let _ = write!(out, "{v:e}");
    }
}

/// Writes the project CSV.
pub fn write_csv<W: Write>(ds: &Dataset, w: W) -> Result<(), DataError> {
    let io = |e: std::io::Error| DataError::new(format!("write error: {e}"));
    let mut w = std::io::BufWriter::new(w);
    let sigma_run = ds.has_sigma_run();
    write_csv_header(ds.samples(), sigma_run, &mut w)?;
    write_csv_rows(ds.samples(), ds.points(), sigma_run, &mut w)?;
    w.flush().map_err(io)
}

/// The CSV's comment lines (`#@sample` per sample) and column header; the `sigma_run_sr`
/// column only when `sigma_run` (a dataset without one is written as before it existed).
pub(crate) fn write_csv_header<W: Write>(
    samples: &[Sample],
    sigma_run: bool,
    mut w: W,
) -> Result<(), DataError> {
    let io = |e: std::io::Error| DataError::new(format!("write error: {e}"));
    writeln!(
        w,
        "# specula-data CSV v1 (columns and units: docs/formats.md)"
    )
    .map_err(io)?;
    for s in samples {
        let j =
            serde_json::to_string(s).map_err(|e| DataError::new(format!("write error: {e}")))?;
        writeln!(w, "#@sample {j}").map_err(io)?;
    }
    let mut cw = csv::WriterBuilder::new().from_writer(w);
    let columns = Field::ALL
        .iter()
        .filter(|f| sigma_run || **f != Field::SigmaRun);
    cw.write_record(columns.map(|f| f.csv_name()))
        .map_err(|e| DataError::new(format!("write error: {e}")))?;
    cw.flush().map_err(io)
}

/// One CSV row per point; `samples` are the table the points' sample indices refer to;
/// with `sigma_run`, the `sigma_run_sr` field last (see [`write_csv_header`]).
pub(crate) fn write_csv_rows<W: Write>(
    samples: &[Sample],
    points: impl IntoIterator<Item = Point>,
    sigma_run: bool,
    w: W,
) -> Result<(), DataError> {
    let io = |e: std::io::Error| DataError::new(format!("write error: {e}"));
    let mut cw = csv::WriterBuilder::new().from_writer(w);
    let cerr = |e: csv::Error| DataError::new(format!("write error: {e}"));
    let mut buf = String::new();
    let mut rec = csv::ByteRecord::new();
    for p in points {
        let sample = crate::stream::sample_of(samples, &p)?;
        rec.clear();
        rec.push_field(sample.id.as_bytes());
        for v in [
            p.theta_i_deg,
            p.phi_i_deg,
            p.theta_r_deg,
            p.phi_r_deg,
            p.lambda_nm,
        ] {
            buf.clear();
            fmt_num(&mut buf, v);
            rec.push_field(buf.as_bytes());
        }
        rec.push_field(p.polarization.name().as_bytes());
        buf.clear();
        fmt_num(&mut buf, p.brdf);
        rec.push_field(buf.as_bytes());
        buf.clear();
        if let Some(s) = p.sigma {
            fmt_num(&mut buf, s);
        }
        rec.push_field(buf.as_bytes());
        if sigma_run {
            buf.clear();
            if let Some(s) = p.sigma_run {
                fmt_num(&mut buf, s);
            }
            rec.push_field(buf.as_bytes());
        }
        cw.write_byte_record(&rec).map_err(cerr)?;
    }
    cw.flush().map_err(io)
}
