//! The project CSV read by workers that share no memory (the explorer's page: one
//! wasm instance per Web Worker, each given its own copy of its bytes). The file is
//! cut just after line feeds into parts; the first part is read with the header
//! ([`CsvFirstPart::read`]); each later one is read on its own, with a copy of the
//! file's first bytes for the header ([`CsvPart::read`]), and sent back as bytes
//! ([`CsvPart::to_bytes`], [`CsvPart::from_bytes`]); the first part's reader then
//! joins them in file order ([`CsvFirstPart::join`]) as [`crate::read_bytes`] joins
//! its chunks on several cores: the dataset, the warnings and the first error (file,
//! line, column, field) are exactly the streaming reader's ([`crate::csvfmt::read_csv`]).
//! What only the streaming reader reads (quotes, a `#@sample` line after the header,
//! the per-row sample columns, …) makes a part say so, and the caller reads the
//! whole file with [`crate::read_bytes`] instead.
//!
//! A part's bytes, little-endian (a message between the workers of one page, not a
//! file format): `SPCSVPT1` (8 bytes); then numbers as u64 and strings as their byte
//! length (u64) and UTF-8, an absent number or string as 2⁶⁴ − 1:
//! - what the part gave: 0 read, 1 failed, 2 streaming;
//! - failed: the error's file, line, column, field and message (the end);
//! - read: its lines, rows, whether it has σ_run (0, 1), its sample ids (their number,
//!   then each, in the part's order), the warnings kept (their number, then each one's
//!   line, kind — [`WarningKind::ALL`]'s index — and message), the warnings counted
//!   (the number of kinds, then each one's kind and count); then zero bytes to a
//!   multiple of 8 and the columns, `rows` values each, each padded with zero bytes to
//!   a multiple of 8: sample (u16, into the ids), θi, φi, θr, φr, λ (f64), polarization
//!   (u8: 0 s, 1 p, 2 unpolarized), BRDF, σ (f64, NaN for none), and, if it has σ_run,
//!   σ_run (f64, NaN for none); then the curve index as the rows arrived: the number of
//!   curves, eight u64 per curve (its sample, polarization, λ key, θi key, first row's λ
//!   and θi as f64 bits, whether its rows arrived in order, its number of rows), every
//!   curve's rows in turn (u32), the number of duplicate rows found as they arrived and
//!   each one's curve and row (u32 pairs).
//!
//! The join takes a part's columns and curve index as they are (the reader that read the
//! part checked its values): a part's bytes are checked for what the join looks up (the
//! samples of rows and curves, every row in exactly one curve), never for the values
//! again.

use crate::ReadOptions;
use crate::csvchunks::{Chunk, MAX_RESERVE_ROWS, Part, head, join, read_chunk};
use crate::dataset::{Columns, CurveKey, DatasetBuilder, Sample};
use crate::error::{DataError, ReadReport, Warning, WarningKind, Warnings};
use crate::polarization::Polarization;
use crate::rows::Rows;
use std::collections::BTreeMap;

/// The first bytes of a part's encoding.
const MAGIC: &[u8; 8] = b"SPCSVPT1";

/// Whether the header that [`head`] read from `bytes` in `consumed` bytes is whole: it
/// ended with a line feed (else `bytes` may stop inside the preamble or the header).
fn header_whole(bytes: &[u8], consumed: usize) -> bool {
    consumed > 0 && bytes[consumed - 1] == b'\n'
}

/// The first part of a project CSV, read with its header: it joins the later parts.
#[derive(Debug)]
pub struct CsvFirstPart(Chunk);

impl CsvFirstPart {
    /// Reads `bytes`, the start of a project CSV (the whole file if `last`), cut just
    /// after a line feed, in pieces of 4 MiB, `progress` told after each how many bytes
    /// of `bytes` are read. `Ok(None)` if the file needs the streaming reader (see the
    /// module's text), or if the header does not end within `bytes`.
    ///
    /// # Errors
    /// The file's first error when it lies in `bytes` (as the streaming reader says it).
    pub fn read(
        bytes: &[u8],
        last: bool,
        name: &str,
        opts: &ReadOptions,
        progress: &mut dyn FnMut(usize),
    ) -> Result<Option<CsvFirstPart>, DataError> {
        let h = match head(bytes, name, opts) {
            Ok(Some(h)) => h,
            Ok(None) => return Ok(None),
            Err(e) if last => return Err(e.or_file(name)),
            // Perhaps the header goes on past this part: the streaming reader says.
            Err(_) => return Ok(None),
        };
        if !last && (!header_whole(bytes, h.consumed) || bytes.last() != Some(&b'\n')) {
            return Ok(None);
        }
        let mut b = h.rows.b;
        b.reserve(((bytes.len() - h.consumed) / 50).min(MAX_RESERVE_ROWS));
        let start = (b, h.rows.warnings, h.header_end);
        let consumed = h.consumed;
        let mut at = |n: usize| progress(consumed + n);
        let chunk = read_chunk(
            Part::Bytes(&bytes[consumed..]),
            &h.layout,
            name,
            opts,
            h.header_line,
            start,
            Some(&mut at),
        );
        match chunk {
            Chunk::Failed(e) => Err(e.or_file(name)),
            Chunk::Streaming => Ok(None),
            read => Ok(Some(CsvFirstPart(read))),
        }
    }

    /// Joins the later parts, in file order, after this one: the file's dataset and
    /// warnings, as [`crate::read_bytes`] reads them. `Ok(None)` if one of them needs
    /// the streaming reader, or together they pass the sample or row limit.
    ///
    /// # Errors
    /// The first error in the later parts, at its line in the file.
    pub fn join(
        self,
        later: Vec<CsvPart>,
        name: &str,
        opts: &ReadOptions,
    ) -> Result<Option<ReadReport>, DataError> {
        let outs = std::iter::once(self.0)
            .chain(later.into_iter().map(|p| p.0))
            .collect();
        join(Rows::new(name, opts), outs).map_err(|e| e.or_file(name))
    }
}

/// A later part of a project CSV, read on its own.
#[derive(Debug)]
pub struct CsvPart(Chunk);

impl CsvPart {
    /// Reads `part`, a part of a project CSV after its first, cut just after a line
    /// feed and ending just after one unless it is the file's `last`; `head` is the
    /// file's start, at least through its header line (the first MiB, say). A part
    /// that needs the streaming reader, or whose `head` stops before the header's end,
    /// says so ([`CsvFirstPart::join`] then gives `None`); an error is kept, its line
    /// counted from the part's start, for the join to place.
    pub fn read(
        head_bytes: &[u8],
        part: &[u8],
        last: bool,
        name: &str,
        opts: &ReadOptions,
    ) -> Self {
        let h = match head(head_bytes, name, opts) {
            Ok(Some(h)) if header_whole(head_bytes, h.consumed) => h,
            // A head error is the first part's to report (or the streaming reader's).
            _ => return CsvPart(Chunk::Streaming),
        };
        if !last && !part.is_empty() && part.last() != Some(&b'\n') {
            return CsvPart(Chunk::Streaming);
        }
        let start = (
            DatasetBuilder::with_capacity(part.len() / 50),
            Warnings::new(opts.max_warnings_per_kind),
            0,
        );
        CsvPart(read_chunk(
            Part::Bytes(part),
            &h.layout,
            name,
            opts,
            h.header_line,
            start,
            None,
        ))
    }

    /// The number of rows read (0 for a part that failed or needs the streaming reader).
    pub fn len(&self) -> usize {
        match &self.0 {
            Chunk::Read(b, ..) => b.len(),
            _ => 0,
        }
    }

    /// True if no rows were read.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The part as bytes (see the module's text), for [`CsvPart::from_bytes`] in another
    /// worker.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        out.extend_from_slice(MAGIC);
        let (b, w, lines) = match &self.0 {
            Chunk::Streaming => {
                num(&mut out, Some(2));
                return out;
            }
            Chunk::Failed(e) => {
                num(&mut out, Some(1));
                text(&mut out, e.file.as_deref());
                num(&mut out, e.line);
                num(&mut out, e.column);
                text(&mut out, e.field.as_deref());
                text(&mut out, Some(&e.message));
                return out;
            }
            Chunk::Read(b, w, lines) => (b, w, *lines),
        };
        let ds = b.rows();
        let n = ds.len();
        out.reserve(n * 70 + 4096);
        num(&mut out, Some(0));
        num(&mut out, Some(lines));
        num(&mut out, Some(n as u64));
        num(&mut out, Some(u64::from(ds.has_sigma_run())));
        num(&mut out, Some(ds.samples().len() as u64));
        for s in ds.samples() {
            text(&mut out, Some(&s.id));
        }
        num(&mut out, Some(w.list.len() as u64));
        for x in &w.list {
            num(&mut out, x.line);
            num(&mut out, Some(kind_code(x.kind)));
            text(&mut out, Some(&x.message));
        }
        num(&mut out, Some(w.counts.len() as u64));
        for (&k, &c) in &w.counts {
            num(&mut out, Some(kind_code(k)));
            num(&mut out, Some(c));
        }
        pad_to_8(&mut out);
        put(&mut out, ds.sample_column());
        for c in [
            ds.theta_i_deg(),
            ds.phi_i_deg(),
            ds.theta_r_deg(),
            ds.phi_r_deg(),
            ds.lambda_nm(),
        ] {
            put(&mut out, c);
        }
        let pol: Vec<u8> = ds.polarization().iter().map(|&p| pol_code(p)).collect();
        put(&mut out, &pol);
        put(&mut out, ds.brdf());
        put(&mut out, ds.sigma_column());
        if let Some(run) = ds.sigma_run_column() {
            put(&mut out, &run);
        }
        let (curves, dups) = b.arrived_index();
        num(&mut out, Some(curves.len() as u64));
        let table: Vec<u64> = curves
            .iter()
            .flat_map(|c| {
                [
                    u64::from(c.key.sample),
                    u64::from(pol_code(c.key.polarization)),
                    c.key.lambda_key as u64,
                    c.key.theta_i_key as u64,
                    c.lambda_nm.to_bits(),
                    c.theta_i_deg.to_bits(),
                    u64::from(c.in_order),
                    c.rows.len() as u64,
                ]
            })
            .collect();
        put(&mut out, &table);
        let rows: Vec<u32> = curves.iter().flat_map(|c| c.rows.iter().copied()).collect();
        put(&mut out, &rows);
        num(&mut out, Some(dups.len() as u64));
        let dups: Vec<u32> = dups.iter().flat_map(|&(c, r)| [c, r]).collect();
        put(&mut out, &dups);
        out
    }

    /// A part from [`CsvPart::to_bytes`]. Its rows are checked again as they join a
    /// builder (as [`DatasetBuilder::push`] checks them) and indexed in their order.
    ///
    /// # Errors
    /// Bytes that are not a part: what is wrong, and where.
    pub fn from_bytes(bytes: &[u8]) -> Result<CsvPart, DataError> {
        let mut r = Reader { bytes, at: 0 };
        let meta = match read_meta(&mut r)? {
            Ok(meta) => meta,
            Err(chunk) => return Ok(CsvPart(chunk)),
        };
        let (rows, sigma_run) = (meta.rows, meta.sigma_run);
        let n = usize::try_from(rows).map_err(|_| bad(format!("{rows} rows")))?;
        // Every column is there before any is read (no allocation for rows that are not).
        let need =
            n.div_ceil(4) * 8 + 7 * n * 8 + n.div_ceil(8) * 8 + usize::from(sigma_run) * n * 8;
        if bytes.len() - r.at < need {
            return Err(bad(format!(
                "{n} rows need {need} bytes of columns, {} follow",
                bytes.len() - r.at
            )));
        }
        let sample: Vec<u16> = r.column(n).map_err(bad)?;
        let mut f64s = || r.column::<f64>(n).map_err(bad);
        let (theta_i, phi_i, theta_r, phi_r, lambda) =
            (f64s()?, f64s()?, f64s()?, f64s()?, f64s()?);
        let pol = r
            .column::<u8>(n)
            .map_err(bad)?
            .into_iter()
            .enumerate()
            .map(|(i, c)| pol_of(c).ok_or_else(|| bad(format!("row {i}: polarization code {c}"))))
            .collect::<Result<Vec<_>, _>>()?;
        let mut f64s = || r.column::<f64>(n).map_err(bad);
        let (brdf, sigma) = (f64s()?, f64s()?);
        let sigma_run = if sigma_run { f64s()? } else { Vec::new() };
        let cols = Columns {
            sample,
            theta_i,
            phi_i,
            theta_r,
            phi_r,
            lambda,
            pol,
            brdf,
            sigma,
            sigma_run,
        };
        let nc = r.num().map_err(bad)?.unwrap_or(u64::MAX);
        let nc = usize::try_from(nc)
            .ok()
            .filter(|&c| c <= n)
            .ok_or_else(|| bad(format!("{nc} curves for {n} rows")))?;
        let table: Vec<u64> = r.column(nc * 8).map_err(bad)?;
        let listed: u64 = table.chunks_exact(8).map(|t| t[7]).sum();
        if listed != n as u64 {
            return Err(bad(format!(
                "the curves list {listed} rows, the part has {n}"
            )));
        }
        let mut rows = r.column::<u32>(n).map_err(bad)?.into_iter();
        let mut curves = Vec::with_capacity(nc);
        for (c, t) in table.chunks_exact(8).enumerate() {
            let (sample, polarization) = (
                u16::try_from(t[0]).ok(),
                u8::try_from(t[1]).ok().and_then(pol_of),
            );
            let (Some(sample), Some(polarization)) = (sample, polarization) else {
                return Err(bad(format!(
                    "curve {c}: sample {} and polarization {}",
                    t[0], t[1]
                )));
            };
            let key = CurveKey {
                sample,
                polarization,
                lambda_key: t[2] as i64,
                theta_i_key: t[3] as i64,
            };
            let len = t[7] as usize;
            curves.push((
                key,
                f64::from_bits(t[4]),
                f64::from_bits(t[5]),
                t[6] == 1,
                rows.by_ref().take(len).collect(),
            ));
        }
        let nd = r.num().map_err(bad)?.unwrap_or(u64::MAX);
        let nd = usize::try_from(nd)
            .ok()
            .filter(|&d| d <= n)
            .ok_or_else(|| bad(format!("{nd} duplicates of {n} rows")))?;
        let dups = r
            .column::<u32>(2 * nd)
            .map_err(bad)?
            .chunks_exact(2)
            .map(|d| (d[0], d[1]))
            .collect();
        let samples = meta.samples.into_iter().map(Sample::new).collect();
        let b = DatasetBuilder::from_arrived(samples, cols, curves, dups).map_err(bad)?;
        Ok(CsvPart(Chunk::Read(
            Box::new(b),
            Warnings::kept(meta.warnings, meta.counts),
            meta.lines,
        )))
    }
}

/// What precedes a part's columns.
struct Meta {
    lines: u64,
    rows: u64,
    sigma_run: bool,
    samples: Vec<String>,
    warnings: Vec<Warning>,
    counts: BTreeMap<WarningKind, u64>,
}

/// The message's error: what is wrong with a part's bytes.
fn bad(what: String) -> DataError {
    DataError::new(format!("a CSV part from a worker: {what}"))
}

/// Reads a part's bytes up to its columns (`r` then at their start): the metadata of
/// a part that was read, or the whole of one that failed or needs the streaming reader.
fn read_meta(r: &mut Reader<'_>) -> Result<Result<Meta, Chunk>, DataError> {
    if r.take(8).map_err(bad)? != MAGIC {
        return Err(bad("it does not start with SPCSVPT1".into()));
    }
    match r.num().map_err(bad)? {
        Some(0) => {}
        Some(1) => {
            let mut e = DataError::new(String::new());
            e.file = r.text().map_err(bad)?;
            e.line = r.num().map_err(bad)?;
            e.column = r.num().map_err(bad)?;
            e.field = r.text().map_err(bad)?;
            e.message = r.text().map_err(bad)?.unwrap_or_default();
            return Ok(Err(Chunk::Failed(e)));
        }
        Some(2) => return Ok(Err(Chunk::Streaming)),
        other => return Err(bad(format!("what the part gave: {other:?}"))),
    }
    let count = |r: &mut Reader<'_>, what: &str| -> Result<u64, DataError> {
        r.num()
            .map_err(bad)?
            .ok_or_else(|| bad(format!("no {what}")))
    };
    let lines = count(r, "line count")?;
    let rows = count(r, "row count")?;
    let sigma_run = count(r, "σ_run flag")? == 1;
    let mut samples = Vec::new();
    for _ in 0..count(r, "sample count")? {
        samples.push(
            r.text()
                .map_err(bad)?
                .ok_or_else(|| bad("a sample without an id".into()))?,
        );
    }
    let kind = |c: u64| {
        usize::try_from(c)
            .ok()
            .and_then(|c| WarningKind::ALL.get(c).copied())
            .ok_or_else(|| bad(format!("warning kind {c}")))
    };
    let mut warnings = Vec::new();
    for _ in 0..count(r, "warning count")? {
        let line = r.num().map_err(bad)?;
        let kind = kind(count(r, "warning kind")?)?;
        let message = r.text().map_err(bad)?.unwrap_or_default();
        warnings.push(Warning {
            line,
            kind,
            message,
        });
    }
    let mut counts = BTreeMap::new();
    for _ in 0..count(r, "count of kinds")? {
        let k = kind(count(r, "warning kind")?)?;
        counts.insert(k, count(r, "warnings of a kind")?);
    }
    r.align();
    Ok(Ok(Meta {
        lines,
        rows,
        sigma_run,
        samples,
        warnings,
        counts,
    }))
}

/// The index of `k` in [`WarningKind::ALL`].
fn kind_code(k: WarningKind) -> u64 {
    WarningKind::ALL
        .iter()
        .position(|&x| x == k)
        .expect("every kind is in ALL") as u64
}

/// A number, or 2⁶⁴ − 1 for none.
fn num(out: &mut Vec<u8>, v: Option<u64>) {
    out.extend_from_slice(&v.unwrap_or(u64::MAX).to_le_bytes());
}

/// A string as its length and bytes, or 2⁶⁴ − 1 for none.
fn text(out: &mut Vec<u8>, v: Option<&str>) {
    num(out, v.map(|s| s.len() as u64));
    out.extend_from_slice(v.unwrap_or("").as_bytes());
}

fn pol_of(c: u8) -> Option<Polarization> {
    match c {
        0 => Some(Polarization::S),
        1 => Some(Polarization::P),
        2 => Some(Polarization::Unpolarized),
        _ => None,
    }
}

fn pol_code(p: Polarization) -> u8 {
    match p {
        Polarization::S => 0,
        Polarization::P => 1,
        Polarization::Unpolarized => 2,
    }
}

fn pad_to_8(out: &mut Vec<u8>) {
    out.resize(out.len().div_ceil(8) * 8, 0);
}

/// Appends `v` as little-endian bytes, then pads to 8.
fn put<T: bytemuck::Pod>(out: &mut Vec<u8>, v: &[T]) {
    crate::le::put(out, v);
    pad_to_8(out);
}

/// Reads a part's bytes in order.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(format!(
                "{n} bytes at {} of {}: past the end",
                self.at,
                self.bytes.len()
            ));
        };
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn num(&mut self) -> Result<Option<u64>, String> {
        let v = u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes"));
        Ok((v != u64::MAX).then_some(v))
    }
    fn text(&mut self) -> Result<Option<String>, String> {
        let Some(len) = self.num()? else {
            return Ok(None);
        };
        let at = self.at;
        let b = self.take(usize::try_from(len).unwrap_or(usize::MAX))?;
        String::from_utf8(b.to_vec())
            .map(Some)
            .map_err(|_| format!("the string at {at} is not UTF-8"))
    }
    fn align(&mut self) {
        self.at = self.at.div_ceil(8) * 8;
    }
    /// `n` values, little-endian, then the padding to 8.
    fn column<T: bytemuck::Pod>(&mut self, n: usize) -> Result<Vec<T>, String> {
        let bytes = self.take(n.saturating_mul(std::mem::size_of::<T>()))?;
        let mut v = Vec::with_capacity(n);
        crate::le::take(&mut v, bytes);
        self.align();
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::csvchunks::tests::{assert_same, mixed_file, opts};
    use crate::csvfmt::read_csv;

    /// The file cut into `n` parts just after line feeds at about equal sizes, as the
    /// page cuts it: the byte ranges.
    fn cuts(t: &[u8], n: usize) -> Vec<std::ops::Range<usize>> {
        let mut at = vec![0];
        for k in 1..n {
            let target = (t.len() * k / n).max(*at.last().unwrap());
            match t[target..].iter().position(|&b| b == b'\n') {
                Some(i) if target + i + 1 < t.len() => at.push(target + i + 1),
                _ => break,
            }
        }
        at.push(t.len());
        at.windows(2).map(|w| w[0]..w[1]).collect()
    }

    /// The parts read as the page's workers read them, each later one through its
    /// bytes, then joined.
    fn by_parts(t: &[u8], n: usize) -> Result<Option<ReadReport>, DataError> {
        let parts = cuts(t, n);
        let last = parts.len() - 1;
        let head = &t[..parts[0].end.min(1 << 20)];
        let mut seen = Vec::new();
        let Some(first) = CsvFirstPart::read(
            &t[parts[0].clone()],
            last == 0,
            "m.csv",
            &opts(),
            &mut |b| seen.push(b),
        )?
        else {
            return Ok(None);
        };
        assert!(seen.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(
            seen.last(),
            Some(&parts[0].len()),
            "progress to the part's end"
        );
        let later = parts[1..]
            .iter()
            .enumerate()
            .map(|(k, r)| {
                let p = CsvPart::read(head, &t[r.clone()], k + 1 == last, "m.csv", &opts());
                CsvPart::from_bytes(&p.to_bytes()).expect("the part's bytes read back")
            })
            .collect();
        first.join(later, "m.csv", &opts())
    }

    /// The streaming reader's dataset, samples, curves, duplicates and warnings from the
    /// parts of a file with samples from `#@sample` lines and from rows, curves and
    /// duplicates across the cuts, CRLF and LF lines, σ present and absent, σ_run in some
    /// rows, more warnings than are kept.
    #[test]
    fn parts_read_apart_and_joined_give_the_streaming_readers_dataset() {
        let text = mixed_file(4000);
        let lf = text.replace("\r\n", "\n");
        // σ_run in the rows of sample C only (its first after the first cut).
        let mut run = String::new();
        for l in lf.lines() {
            run.push_str(l);
            if l.starts_with("sample,") {
                run.push_str(",sigma_run_sr");
            } else if l.starts_with("C,") {
                run.push_str(",2.5e-4");
            } else if !l.starts_with('#') && !l.is_empty() {
                run.push(',');
            }
            run.push('\n');
        }
        for t in [&text, &lf, &run] {
            let serial = read_csv(t.as_bytes(), "m.csv", &opts()).unwrap();
            for n in [1, 2, 3, 7] {
                let joined = by_parts(t.as_bytes(), n)
                    .unwrap()
                    .expect("no quotes, no #@sample after the header: parts");
                assert_same(&joined, &serial, &format!("{n} parts"));
            }
        }
        let serial = read_csv(run.as_bytes(), "m.csv", &opts()).unwrap();
        assert!(serial.dataset.has_sigma_run(), "the file has σ_run");
        assert!(serial.dataset.sigma_run(0).is_none(), "not in every row");
    }

    /// The file's first error, wherever it lies: in the first part (from its read), in
    /// a later one (from the join, at its line in the file), before a later error.
    #[test]
    fn the_first_error_is_the_streaming_readers_from_any_part() {
        let lines: Vec<String> = mixed_file(3000)
            .replace("\r\n", "\n")
            .lines()
            .map(String::from)
            .collect();
        for (first, then) in [(200, 2800), (1700, 2800), (2500, 2900)] {
            let mut l = lines.clone();
            l[first] = "A,95,0,10,180,1500,s,0.5,".into();
            l[then] = "A,10,0,1x0,180,1500,s,0.5,".into();
            let t = l.join("\n");
            let serial = read_csv(t.as_bytes(), "m.csv", &opts()).unwrap_err();
            assert_eq!(serial.line, Some(first as u64 + 1));
            for n in [2, 3, 5] {
                let Err(e) = by_parts(t.as_bytes(), n) else {
                    panic!("line {first}, {n} parts: no error");
                };
                assert_eq!(e.to_string(), serial.to_string(), "line {first}, {n} parts");
                assert_eq!(e.field.as_deref(), Some("theta_i_deg"));
            }
        }
    }

    /// Quotes (in the first part or a later one), a `#@sample` line after the header, a
    /// head that stops before the header's end: the parts say so, and the join gives
    /// `None` (the page then reads the file in one worker).
    #[test]
    fn what_only_the_streaming_reader_reads_is_left_to_it() {
        let base = mixed_file(3000).replace("\r\n", "\n");
        let at = base.len() * 3 / 4 + base[base.len() * 3 / 4..].find("\nA,").unwrap();
        let quoted_late = format!("{}\n\"A\",{}", &base[..at], &base[at + 3..]);
        let quoted_early = base.replacen("\nA,", "\n\"A\",", 1);
        let late_sample = format!("{base}#@sample {{\"id\":\"D\"}}\nD,10,0,5,180,1500,s,0.5,\n");
        for t in [&quoted_late, &quoted_early, &late_sample] {
            assert!(read_csv(t.as_bytes(), "m.csv", &opts()).is_ok());
            for n in [2, 3] {
                assert!(by_parts(t.as_bytes(), n).unwrap().is_none(), "{n} parts");
            }
        }
        // The head given to a later part stops inside the header line.
        let b = base.as_bytes();
        let header_end = base.find("sigma_sr\n").unwrap() + 9;
        let p = CsvPart::read(
            &b[..header_end - 4],
            &b[header_end..],
            true,
            "m.csv",
            &opts(),
        );
        let first = CsvFirstPart::read(&b[..header_end], false, "m.csv", &opts(), &mut |_| {})
            .unwrap()
            .unwrap();
        assert!(first.join(vec![p], "m.csv", &opts()).unwrap().is_none());
        // A later part that does not end after a line feed (and is not the last).
        let cut = header_end + base[header_end + 100..].find('\n').unwrap() + 101;
        let p = CsvPart::read(
            &b[..header_end],
            &b[header_end..cut - 3],
            false,
            "m.csv",
            &opts(),
        );
        assert!(matches!(p.0, Chunk::Streaming));
    }

    /// A part's bytes read back: every kind, and anything else refused with what is
    /// wrong (never a panic).
    #[test]
    fn a_parts_bytes_read_back_and_bad_bytes_are_refused() {
        let t = mixed_file(500).replace("\r\n", "\n");
        let b = t.as_bytes();
        let header_end = t.find("sigma_sr\n").unwrap() + 9;
        let read = CsvPart::read(&b[..header_end], &b[header_end..], true, "m.csv", &opts());
        let n = read.len();
        assert!(n > 400, "{n} rows");
        let bytes = read.to_bytes();
        let back = CsvPart::from_bytes(&bytes).unwrap();
        assert_eq!(back.len(), n);
        assert_eq!(back.to_bytes(), bytes, "the same bytes again");
        let failed = CsvPart(Chunk::Failed(
            DataError::new("expected a number")
                .at_line(7)
                .with_field("brdf_sr"),
        ));
        match CsvPart::from_bytes(&failed.to_bytes()).unwrap().0 {
            Chunk::Failed(e) => {
                assert_eq!((e.line, e.field.as_deref()), (Some(7), Some("brdf_sr")))
            }
            _ => panic!("not the error"),
        }
        let streaming = CsvPart(Chunk::Streaming).to_bytes();
        assert!(matches!(
            CsvPart::from_bytes(&streaming).unwrap().0,
            Chunk::Streaming
        ));
        // Cut short anywhere, a wrong start, a bad polarization code, a bad value.
        for end in [0, 5, 12, 40, bytes.len() / 2, bytes.len() - 1] {
            let e = CsvPart::from_bytes(&bytes[..end]).expect_err("refused");
            assert!(e.message.starts_with("a CSV part from a worker: "), "{e}");
        }
        let mut wrong = bytes.clone();
        wrong[0] = b'X';
        assert!(
            CsvPart::from_bytes(&wrong)
                .unwrap_err()
                .message
                .contains("SPCSVPT1")
        );
        // Where the columns start, and the curve index after them.
        let mut r = Reader {
            bytes: &bytes,
            at: 0,
        };
        assert!(matches!(read_meta(&mut r), Ok(Ok(Meta { rows, .. })) if rows == n as u64));
        let cols = r.at;
        let index = cols + n.div_ceil(4) * 8 + 7 * n * 8 + n.div_ceil(8) * 8;
        let pol_at = cols + n.div_ceil(4) * 8 + 5 * n * 8;
        let mut pol = bytes.clone();
        pol[pol_at + 3] = 9;
        let e = CsvPart::from_bytes(&pol).unwrap_err();
        assert!(e.message.ends_with("row 3: polarization code 9"), "{e}");
        // The curve index: a row listed twice (so another in no curve), a sample past the
        // part's, more rows listed than the part has.
        let nc = u64::from_le_bytes(bytes[index..index + 8].try_into().unwrap()) as usize;
        assert!(nc > 10, "{nc} curves");
        let rows_at = index + 8 + nc * 64;
        let mut twice = bytes.clone();
        twice.copy_within(rows_at + 4..rows_at + 8, rows_at);
        let e = CsvPart::from_bytes(&twice).unwrap_err();
        assert!(e.message.contains("or listed twice"), "{e}");
        let mut sample = bytes.clone();
        sample[index + 8] = 77;
        let e = CsvPart::from_bytes(&sample).unwrap_err();
        assert!(e.message.contains("curve 0: sample 77 of"), "{e}");
        let mut more = bytes.clone();
        more[index + 8 + 56] += 1;
        let e = CsvPart::from_bytes(&more).unwrap_err();
        assert!(
            e.message
                .contains(&format!("list {} rows, the part has {n}", n + 1)),
            "{e}"
        );
    }
}
