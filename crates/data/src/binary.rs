//! The project's binary dataset format (`specula-data binary`, `.sdb`): the
//! dataset's columns as little-endian arrays behind a small self-describing
//! header, for opening a large dataset fast (no text to parse) in the page and
//! the CLI. CSV stays the interchange format. Version 2 (written) also stores
//! the curve index; version 1 (read) has the columns only.
//!
//! ```text
//! offset  size  what
//! 0       8     magic 89 53 44 42 0D 0A 1A 0A ("\x89SDB\r\n\x1a\n")
//! 8       2     version, u16 LE (2; 1 is read too)
//! 10      2     reserved, 0
//! 12      4     number of table entries C, u32 LE
//! 16      8     number of rows N, u64 LE
//! 24      8     byte length S of the sample table, u64 LE
//! 32      8     (v2 only) number of curves K, u64 LE
//! H       S     the sample table: a UTF-8 JSON array of the `#@sample` objects
//!               (H = 40 in v2, 32 in v1)
//! H+S     32·C  the table, per entry: name (16 bytes ASCII, NUL padded),
//!               element type u32 LE (1 = u8, 2 = u16, 4 = u32, 8 = f64),
//!               (v2) length u32 LE (0: N elements, 1: K elements; v1: reserved 0),
//!               payload offset from the file's start u64 LE (a multiple of 8)
//! …             the payloads, little-endian, zero padding between
//! end−4   4     CRC-32 (IEEE) of every byte before it, u32 LE
//! ```
//!
//! The row columns are those of the project CSV (`docs/formats.md`): `sample`
//! (u16, index into the sample table), `theta_i_deg`, `phi_i_deg`, `theta_r_deg`,
//! `phi_r_deg`, `lambda_nm` (f64), `polarization` (u8: 0 s, 1 p, 2 unpolarized),
//! `brdf_sr`, `sigma_sr` (f64, NaN where σ is absent), and, only when a row has
//! one, `sigma_run_sr` (f64, NaN where σ_run is absent). The curve index (v2,
//! optional: without it the reader builds it from the rows): `curve_rows` (u32,
//! N: the rows of curve 0 in their order, then curve 1's, …) and `curve_len`
//! (u32, K: each curve's number of rows), the curves in order of first appearance.
//! A reader ignores entries it does not know; a file whose version is newer than
//! the reader's is refused with a message saying so.
//!
//! Reading takes each column whole (one read or copy into its own array, no
//! per-row decoding), checks the ranges column by column (a pass the compiler
//! vectorizes; the first bad row is then located and reported as the CSV reader
//! reports it) and takes the stored curve index after checking it against the
//! rows ([`Dataset`]'s `from_columns_indexed`). A file on disk
//! ([`read_path`](crate::read_path)) is read straight into the dataset's columns,
//! one column per core at a time, its CRC-32 computed piece by piece and combined.

use crate::ReadOptions;
use crate::dataset::{Columns, Dataset, Field, Point, Sample, azimuth_as_stored, first_bad};
use crate::error::{DataError, ReadReport, Warnings};
use crate::polarization::Polarization;
use crate::text::warn_brdf;
use std::io::Write;

/// The first eight bytes of every file.
pub const MAGIC: [u8; 8] = *b"\x89SDB\r\n\x1a\n";
/// The version this module writes and the newest it reads.
pub const VERSION: u16 = 2;

const ENTRY_BYTES: usize = 32;

fn header_bytes(version: u16) -> usize {
    if version >= 2 { 40 } else { 32 }
}

/// The element types of the table.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kind {
    U8 = 1,
    U16 = 2,
    U32 = 4,
    F64 = 8,
}

/// How many elements an entry has: one per row, or one per curve.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Len {
    Rows = 0,
    Curves = 1,
}

/// The entries this module knows, in the order written, with their types and
/// lengths; the index in this table is the entry's slot.
const ENTRIES: [(&str, Kind, Len); 12] = [
    ("sample", Kind::U16, Len::Rows),
    ("theta_i_deg", Kind::F64, Len::Rows),
    ("phi_i_deg", Kind::F64, Len::Rows),
    ("theta_r_deg", Kind::F64, Len::Rows),
    ("phi_r_deg", Kind::F64, Len::Rows),
    ("lambda_nm", Kind::F64, Len::Rows),
    ("polarization", Kind::U8, Len::Rows),
    ("brdf_sr", Kind::F64, Len::Rows),
    ("sigma_sr", Kind::F64, Len::Rows),
    ("sigma_run_sr", Kind::F64, Len::Rows),
    ("curve_rows", Kind::U32, Len::Rows),
    ("curve_len", Kind::U32, Len::Curves),
];
/// Slots of [`ENTRIES`].
const SAMPLE: usize = 0;
const POLARIZATION: usize = 6;
const SIGMA_RUN: usize = 9;
const CURVE_ROWS: usize = 10;
const CURVE_LEN: usize = 11;
/// The required row columns are the slots before this one.
const REQUIRED: usize = 9;

fn pol_code(p: Polarization) -> u8 {
    match p {
        Polarization::S => 0,
        Polarization::P => 1,
        Polarization::Unpolarized => 2,
    }
}

/// Counts the bytes written and their CRC-32.
struct Crc<W> {
    w: W,
    crc: crc32fast::Hasher,
    at: u64,
}

impl<W: Write> Crc<W> {
    fn put(&mut self, b: &[u8]) -> std::io::Result<()> {
        self.crc.update(b);
        self.at += b.len() as u64;
        self.w.write_all(b)
    }
    fn pad_to_8(&mut self) -> std::io::Result<()> {
        let pad = (8 - (self.at % 8) as usize) % 8;
        self.put(&[0u8; 8][..pad])
    }
}

/// One entry's payload as little-endian bytes.
fn le_bytes<T: bytemuck::Pod>(v: &[T], out: &mut Vec<u8>) {
    out.clear();
    crate::le::put(out, v);
}

/// Writes the binary format, version 2 (see the module's text): the columns and
/// the curve index.
pub fn write_binary<W: Write>(ds: &Dataset, w: W) -> Result<(), DataError> {
    let io = |e: std::io::Error| DataError::new(format!("write error: {e}"));
    let samples = serde_json::to_vec(ds.samples())
        .map_err(|e| DataError::new(format!("write error: {e}")))?;
    let (n, k) = (ds.len(), ds.curve_count());
    let sigma_run = ds.sigma_run_column();
    let slots: Vec<usize> = (0..ENTRIES.len())
        .filter(|&s| s != SIGMA_RUN || sigma_run.is_some())
        .collect();
    let count = |s: usize| match ENTRIES[s].2 {
        Len::Rows => n,
        Len::Curves => k,
    };
    // Offsets: after the header, the sample table and the table, each payload at a
    // multiple of 8.
    let mut at = (header_bytes(VERSION) + samples.len() + ENTRY_BYTES * slots.len()) as u64;
    let offsets: Vec<u64> = slots
        .iter()
        .map(|&s| {
            at = at.div_ceil(8) * 8;
            let o = at;
            at += (count(s) * ENTRIES[s].1 as usize) as u64;
            o
        })
        .collect();
    let mut out = Crc {
        w: std::io::BufWriter::with_capacity(1 << 20, w),
        crc: crc32fast::Hasher::new(),
        at: 0,
    };
    let mut head = Vec::with_capacity(header_bytes(VERSION));
    head.extend_from_slice(&MAGIC);
    head.extend_from_slice(&VERSION.to_le_bytes());
    head.extend_from_slice(&0u16.to_le_bytes());
    head.extend_from_slice(&(slots.len() as u32).to_le_bytes());
    head.extend_from_slice(&(n as u64).to_le_bytes());
    head.extend_from_slice(&(samples.len() as u64).to_le_bytes());
    head.extend_from_slice(&(k as u64).to_le_bytes());
    out.put(&head).map_err(io)?;
    out.put(&samples).map_err(io)?;
    for (&s, off) in slots.iter().zip(&offsets) {
        let (name, kind, len) = ENTRIES[s];
        let mut e = [0u8; ENTRY_BYTES];
        e[..name.len()].copy_from_slice(name.as_bytes());
        e[16..20].copy_from_slice(&(kind as u32).to_le_bytes());
        e[20..24].copy_from_slice(&(len as u32).to_le_bytes());
        e[24..32].copy_from_slice(&off.to_le_bytes());
        out.put(&e).map_err(io)?;
    }
    let f64s = |v: &[f64], buf: &mut Vec<u8>| le_bytes(v, buf);
    let mut buf = Vec::new();
    for &s in &slots {
        out.pad_to_8().map_err(io)?;
        match s {
            SAMPLE => le_bytes(ds.sample_column(), &mut buf),
            1 => f64s(ds.theta_i_deg(), &mut buf),
            2 => f64s(ds.phi_i_deg(), &mut buf),
            3 => f64s(ds.theta_r_deg(), &mut buf),
            4 => f64s(ds.phi_r_deg(), &mut buf),
            5 => f64s(ds.lambda_nm(), &mut buf),
            POLARIZATION => {
                buf.clear();
                buf.extend(ds.polarization().iter().map(|&p| pol_code(p)));
            }
            7 => f64s(ds.brdf(), &mut buf),
            8 => f64s(ds.sigma_column(), &mut buf),
            SIGMA_RUN => f64s(sigma_run.as_deref().unwrap_or_default(), &mut buf),
            CURVE_ROWS => {
                buf.clear();
                buf.reserve(n * 4);
                for c in ds.curves() {
                    for &r in c.rows() {
                        buf.extend_from_slice(&r.to_le_bytes());
                    }
                }
            }
            _ => {
                buf.clear();
                for c in ds.curves() {
                    buf.extend_from_slice(&(c.len() as u32).to_le_bytes());
                }
            }
        }
        out.put(&buf).map_err(io)?;
    }
    let crc = out.crc.clone().finalize();
    out.w.write_all(&crc.to_le_bytes()).map_err(io)?;
    out.w.flush().map_err(io)
}

/// True if `head` starts with the binary format's magic.
pub fn is_binary(head: &[u8]) -> bool {
    head.starts_with(&MAGIC)
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}
fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut a = [0u8; 4];
    a.copy_from_slice(&b[at..at + 4]);
    u32::from_le_bytes(a)
}
fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

/// Where a file's bytes come from: memory, or (native, Unix) a file read at offsets
/// straight into the arrays that keep them.
pub(crate) enum Source<'a> {
    Bytes(&'a [u8]),
    #[cfg(all(unix, not(target_arch = "wasm32")))]
    File(&'a std::fs::File, u64),
}

impl Source<'_> {
    fn len(&self) -> u64 {
        match self {
            Source::Bytes(b) => b.len() as u64,
            #[cfg(all(unix, not(target_arch = "wasm32")))]
            Source::File(_, len) => *len,
        }
    }
    /// Fills `dst` from `off` (in bounds: the caller checked against [`Source::len`]).
    fn read_at(&self, off: u64, dst: &mut [u8]) -> std::io::Result<()> {
        match self {
            Source::Bytes(b) => {
                let a = off as usize;
                dst.copy_from_slice(&b[a..a + dst.len()]);
                Ok(())
            }
            #[cfg(all(unix, not(target_arch = "wasm32")))]
            Source::File(f, _) => std::os::unix::fs::FileExt::read_exact_at(*f, dst, off),
        }
    }
}

/// One entry's elements, read whole.
enum Buf {
    U8(Vec<u8>),
    U16(Vec<u16>),
    U32(Vec<u32>),
    F64(Vec<f64>),
}

impl Buf {
    fn new(kind: Kind, count: usize) -> Buf {
        match kind {
            Kind::U8 => Buf::U8(vec![0; count]),
            Kind::U16 => Buf::U16(vec![0; count]),
            Kind::U32 => Buf::U32(vec![0; count]),
            Kind::F64 => Buf::F64(vec![0.0; count]),
        }
    }
    /// Reads the entry of `slot` (or bytes between entries) from `off`, in pieces
    /// of 256 KiB each checksummed and checked while in cache: the CRC-32 of its
    /// bytes, and the first element that fails the slot's quick check ([`Quick`]).
    // `&` rather than `Range::contains`: no branch per element, so the checks vectorize.
    #[allow(clippy::manual_range_contains)]
    fn read(
        &mut self,
        src: &Source<'_>,
        off: u64,
        slot: Option<usize>,
        q: &Quick,
    ) -> std::io::Result<(crc32fast::Hasher, Option<usize>)> {
        let sigma = |s: f64| s.is_nan() | ((s > 0.0) & (s <= MAX));
        let (ns, floor, rows) = (q.samples, q.floor, q.rows);
        match (self, slot) {
            (Buf::U8(v), Some(POLARIZATION)) => read_piece(src, off, v, |c| c <= 2),
            (Buf::U8(v), _) => read_piece(src, off, v, |_| true),
            (Buf::U16(v), _) => read_piece(src, off, v, |s| (s as usize) < ns),
            (Buf::U32(v), Some(CURVE_ROWS)) => read_piece(src, off, v, |r| (r as u64) < rows),
            (Buf::U32(v), _) => read_piece(src, off, v, |_| true),
            (Buf::F64(v), Some(1)) => read_piece(src, off, v, |t| (t >= 0.0) & (t < 90.0)),
            (Buf::F64(v), Some(2 | 4)) => read_piece(src, off, v, azimuth_as_stored),
            (Buf::F64(v), Some(3)) => read_piece(src, off, v, |t| (t >= -90.0) & (t <= 90.0)),
            (Buf::F64(v), Some(5)) => read_piece(src, off, v, |l| (l > 0.0) & (l <= MAX)),
            (Buf::F64(v), Some(7)) => read_piece(src, off, v, |x| (x > floor) & (x <= MAX)),
            (Buf::F64(v), _) => read_piece(src, off, v, sigma),
        }
    }
    fn take_u8(self) -> Vec<u8> {
        match self {
            Buf::U8(v) => v,
            _ => Vec::new(),
        }
    }
    fn take_u16(self) -> Vec<u16> {
        match self {
            Buf::U16(v) => v,
            _ => Vec::new(),
        }
    }
    fn take_u32(self) -> Vec<u32> {
        match self {
            Buf::U32(v) => v,
            _ => Vec::new(),
        }
    }
    fn take_f64(self) -> Vec<f64> {
        match self {
            Buf::F64(v) => v,
            _ => Vec::new(),
        }
    }
}

/// What the quick checks of the columns need: the number of samples, the BRDF
/// floor (0 without one: a BRDF at or below it is warned about) and of rows.
struct Quick {
    samples: usize,
    floor: f64,
    rows: u64,
}

/// Reads `v` from `off` in pieces (see [`Buf::read`]).
fn read_piece<T: bytemuck::Pod>(
    src: &Source<'_>,
    off: u64,
    v: &mut [T],
    ok: impl Fn(T) -> bool,
) -> std::io::Result<(crc32fast::Hasher, Option<usize>)> {
    let per = (256 << 10) / std::mem::size_of::<T>();
    let mut h = crc32fast::Hasher::new();
    let mut bad = None;
    let mut at = off;
    for (k, piece) in v.chunks_mut(per).enumerate() {
        let bytes: &mut [u8] = bytemuck::cast_slice_mut(piece);
        src.read_at(at, bytes)?;
        h.update(bytes);
        at += bytes.len() as u64;
        #[cfg(target_endian = "big")]
        for e in bytes.chunks_exact_mut(std::mem::size_of::<T>()) {
            e.reverse();
        }
        if bad.is_none() {
            bad = first_bad(piece, &ok).map(|i| k * per + i);
        }
    }
    Ok((h, bad))
}

/// The parts of a file, read and checked for structure and checksum: the samples,
/// and each known entry's elements (by slot).
struct Parts {
    rows: usize,
    samples: Vec<Sample>,
    entries: Vec<Option<Buf>>,
    /// Per slot, the first element that failed its quick check ([`Buf::read`]).
    flagged: Vec<Option<usize>>,
}

/// Reads the header, the sample table and the table, then every payload (one
/// entry per core at a time), the CRC-32 computed piece by piece; says what is
/// wrong, and at which byte offset where that helps.
fn read_parts(src: &Source<'_>, name: &str, floor: f64) -> Result<Parts, DataError> {
    let err = |m: String| DataError::new(m).in_file(name);
    let io = |e: std::io::Error| err(format!("read error: {e}"));
    let len = src.len();
    let mut head = [0u8; 40];
    let first = head.len().min(len as usize);
    src.read_at(0, &mut head[..first]).map_err(io)?;
    if !is_binary(&head[..first]) {
        return Err(err(
            "not a specula-data binary file (its first 8 bytes are not the format's magic)".into(),
        ));
    }
    if first < 12 {
        return Err(err(format!(
            "truncated: {len} bytes, shorter than the header and checksum"
        )));
    }
    let version = u16_at(&head, 8);
    if version == 0 || version > VERSION {
        return Err(err(format!(
            "specula-data binary version {version}: this reader knows versions 1 to {VERSION} \
             (a newer Specula wrote it; convert it to CSV there)"
        )));
    }
    let hb = header_bytes(version);
    if len < (hb + 4) as u64 {
        return Err(err(format!(
            "truncated: {len} bytes, shorter than the {hb}-byte header and checksum of version \
             {version}"
        )));
    }
    let (ncols, rows, slen) = (
        u32_at(&head, 12) as u64,
        u64_at(&head, 16),
        u64_at(&head, 24),
    );
    let curves = if version >= 2 { u64_at(&head, 32) } else { 0 };
    let body = len - 4;
    let table_end = (hb as u64)
        .checked_add(slen)
        .and_then(|t| t.checked_add(ncols.checked_mul(ENTRY_BYTES as u64)?))
        .filter(|&t| t <= body)
        .ok_or_else(|| {
            err(format!(
                "truncated or corrupt: the header announces a {slen}-byte sample table and \
                 {ncols} table entries, more than the file's {len} bytes"
            ))
        })?;
    if rows >= u32::MAX as u64 || curves > rows {
        return Err(err(format!(
            "corrupt header: {rows} rows and {curves} curves (at most 2^32 - 2 rows, and no \
             more curves than rows)"
        )));
    }
    let mut pre = vec![0u8; table_end as usize];
    src.read_at(0, &mut pre).map_err(io)?;
    let s_end = hb + slen as usize;
    // Each known entry: its slot, offset and element count.
    let mut found: Vec<(usize, u64, usize)> = Vec::new();
    for c in 0..ncols as usize {
        let e = &pre[s_end + c * ENTRY_BYTES..s_end + (c + 1) * ENTRY_BYTES];
        let cname = String::from_utf8_lossy(&e[..16])
            .trim_end_matches('\0')
            .to_string();
        let Some(slot) = ENTRIES.iter().position(|(n, ..)| *n == cname) else {
            continue;
        };
        let (_, want, want_len) = ENTRIES[slot];
        let (kind, class, off) = (u32_at(e, 16), u32_at(e, 20), u64_at(e, 24));
        if kind != want as u32 {
            return Err(err(format!(
                "column \"{cname}\" has element type {kind}, expected {}",
                want as u32
            )));
        }
        // Version 1 has row columns only, and the field reserved.
        let class_ok = if version >= 2 {
            class == want_len as u32
        } else {
            want_len == Len::Rows && slot < CURVE_ROWS
        };
        if !class_ok {
            return Err(err(format!(
                "entry \"{cname}\" has length {class}, expected {} (version {version})",
                want_len as u32
            )));
        }
        if found.iter().any(|f| f.0 == slot) {
            return Err(err(format!("entry \"{cname}\" appears twice in the table")));
        }
        let count = match want_len {
            Len::Rows => rows,
            Len::Curves => curves,
        };
        let end = off.checked_add(count * kind as u64);
        match end {
            Some(end) if off >= table_end && end <= body => {
                found.push((slot, off, count as usize));
            }
            _ => {
                return Err(err(format!(
                    "truncated or corrupt: column \"{cname}\" ({count} elements from offset \
                     {off}) runs past the data's end at byte {body}"
                )));
            }
        }
    }
    found.sort_by_key(|f| f.1);
    // The pieces to read from the end of the table to the checksum, in file order:
    // each known entry into its own array, the bytes between them into scratch.
    let mut pieces: Vec<(Option<usize>, u64, Buf)> = Vec::with_capacity(2 * found.len() + 1);
    let mut at = table_end;
    for &(slot, off, count) in &found {
        if off < at {
            return Err(err(format!(
                "corrupt: column \"{}\" at offset {off} overlaps the entry before it (which \
                 ends at {at})",
                ENTRIES[slot].0
            )));
        }
        if off > at {
            pieces.push((None, at, Buf::U8(vec![0; (off - at) as usize])));
        }
        let kind = ENTRIES[slot].1;
        pieces.push((Some(slot), off, Buf::new(kind, count)));
        at = off + (count * kind as usize) as u64;
    }
    if body > at {
        pieces.push((None, at, Buf::U8(vec![0; (body - at) as usize])));
    }
    // The sample table is read now for its size (the quick check of the sample
    // column), and said to be corrupt only after the checksum.
    let samples: Result<Vec<Sample>, _> = serde_json::from_slice(&pre[hb..s_end]);
    let quick = Quick {
        samples: samples.as_ref().map_or(0, Vec::len),
        floor,
        rows,
    };
    let read = |p: &mut (Option<usize>, u64, Buf)| p.2.read(src, p.1, p.0, &quick);
    #[cfg(feature = "parallel")]
    let hashes: Vec<_> = {
        use rayon::prelude::*;
        // One task per piece, so that the cores share the large columns.
        pieces.par_iter_mut().with_max_len(1).map(read).collect()
    };
    #[cfg(not(feature = "parallel"))]
    let hashes: Vec<_> = pieces.iter_mut().map(read).collect();
    let mut crc = crc32fast::Hasher::new();
    crc.update(&pre);
    let mut flagged = vec![None; ENTRIES.len()];
    for (h, p) in hashes.into_iter().zip(&pieces) {
        let (h, bad) = h.map_err(io)?;
        crc.combine(&h);
        if let Some(s) = p.0 {
            flagged[s] = bad;
        }
    }
    let mut tail = [0u8; 4];
    src.read_at(body, &mut tail).map_err(io)?;
    let (stored, actual) = (u32::from_le_bytes(tail), crc.finalize());
    if stored != actual {
        return Err(err(format!(
            "corrupt or truncated: CRC-32 {actual:08x} of the first {body} bytes, the file says {stored:08x}"
        )));
    }
    let samples = samples.map_err(|e| err(format!("corrupt sample table (offset {hb}): {e}")))?;
    let mut entries: Vec<Option<Buf>> = (0..ENTRIES.len()).map(|_| None).collect();
    for (slot, _, buf) in pieces {
        if let Some(s) = slot {
            entries[s] = Some(buf);
        }
    }
    if let Some(missing) = (0..REQUIRED).find(|&s| entries[s].is_none()) {
        return Err(err(format!(
            "column \"{}\" is missing from the column table",
            ENTRIES[missing].0
        )));
    }
    Ok(Parts {
        rows: rows as usize,
        samples,
        entries,
        flagged,
    })
}

/// Reads the binary format from bytes: the dataset, range-checked and indexed as
/// from CSV, with the same BRDF and duplicate warnings.
pub fn read_binary(b: &[u8], name: &str, opts: &ReadOptions) -> Result<ReadReport, DataError> {
    read_source(&Source::Bytes(b), name, opts)
}

/// [`read_binary`] of a file of `len` bytes, read at offsets straight into the
/// dataset's columns.
#[cfg(all(unix, not(target_arch = "wasm32")))]
pub(crate) fn read_binary_file(
    f: &std::fs::File,
    len: u64,
    name: &str,
    opts: &ReadOptions,
) -> Result<ReadReport, DataError> {
    read_source(&Source::File(f, len), name, opts)
}

const MAX: f64 = f64::MAX;

fn read_source(src: &Source<'_>, name: &str, opts: &ReadOptions) -> Result<ReadReport, DataError> {
    // A BRDF at or below this is warned about.
    let floor = opts.brdf_floor.unwrap_or(0.0).max(0.0);
    let Parts {
        rows: n,
        samples,
        mut entries,
        flagged,
    } = read_parts(src, name, floor)?;
    let mut take = |s: usize| entries[s].take();
    let sample = take(SAMPLE).map(Buf::take_u16).unwrap_or_default();
    let mut f64s = |s: usize| take(s).map(Buf::take_f64).unwrap_or_default();
    let (theta_i, mut phi_i, theta_r, mut phi_r, lambda) =
        (f64s(1), f64s(2), f64s(3), f64s(4), f64s(5));
    let (brdf, sigma) = (f64s(7), f64s(8));
    let sigma_run = f64s(SIGMA_RUN);
    let codes = take(POLARIZATION).map(Buf::take_u8).unwrap_or_default();
    let curve_rows = take(CURVE_ROWS).map(Buf::take_u32);
    let curve_len = take(CURVE_LEN).map(Buf::take_u32);
    // The quick checks as they were read: exact for most columns; a φ not as the
    // dataset keeps it, or a BRDF at the floor or not finite, is looked at again.
    let finite = |v: &[f64], s: usize| flagged[s].and_then(|_| first_bad(v, |x| x.abs() <= MAX));
    let bad = [
        flagged[SAMPLE],
        flagged[1],
        finite(&phi_i, 2),
        flagged[3],
        finite(&phi_r, 4),
        flagged[5],
        flagged[POLARIZATION],
        finite(&brdf, 7),
        flagged[8],
        flagged[SIGMA_RUN],
    ];
    // The first row with a bad value in any column: then that row is checked as
    // the CSV reader checks a row, for the same message.
    if let Some(r) = bad.iter().flatten().min().copied() {
        return Err(row_error(r, &codes, &sample, samples.len(), |k: usize| {
            let at = |v: &[f64]| v.get(k).copied().unwrap_or(f64::NAN);
            let sigma = at(&sigma);
            let sigma_run = at(&sigma_run);
            Point {
                sample: sample[k],
                theta_i_deg: theta_i[k],
                phi_i_deg: phi_i[k],
                theta_r_deg: theta_r[k],
                phi_r_deg: phi_r[k],
                lambda_nm: lambda[k],
                polarization: Polarization::Unpolarized,
                brdf: brdf[k],
                sigma: (!sigma.is_nan()).then_some(sigma),
                sigma_run: (!sigma_run.is_nan()).then_some(sigma_run),
            }
        })
        .in_file(name));
    }
    // φ to [0, 360) as a pushed point's are (most files hold them so already).
    for (v, s) in [(&mut phi_i, 2), (&mut phi_r, 4)] {
        if flagged[s].is_some() {
            v.iter_mut()
                .for_each(|p| *p = crate::dataset::normalize_azimuth_deg(*p));
        }
    }
    let pol = codes
        .iter()
        .map(|&c| match c {
            0 => Polarization::S,
            1 => Polarization::P,
            _ => Polarization::Unpolarized,
        })
        .collect();
    let mut warnings = Warnings::new(opts.max_warnings_per_kind);
    if flagged[7].is_some() {
        for &x in &brdf {
            warn_brdf(&mut warnings, None, x, opts.brdf_floor);
        }
    }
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
    let ds = match (curve_rows, curve_len) {
        (Some(rows), Some(lens)) => Dataset::from_columns_indexed(samples, cols, rows, &lens)
            .map_err(|m| DataError::new(m).in_file(name))?,
        (None, None) => Dataset::from_columns(samples, cols),
        _ => {
            return Err(DataError::new(
                "corrupt: the curve index is incomplete (curve_rows and curve_len go together)",
            )
            .in_file(name));
        }
    };
    debug_assert_eq!(ds.len(), n);
    crate::warn_duplicates(&ds, &mut warnings);
    Ok(warnings.into_report(ds))
}

/// The error of row `k` (0-based), the first with a bad value: its polarization
/// code, else [`Point::check`]'s message, else its sample index (the order in
/// which the checks of a pushed row run).
fn row_error(
    k: usize,
    codes: &[u8],
    sample: &[u16],
    samples: usize,
    point: impl Fn(usize) -> Point,
) -> DataError {
    let row = k + 1;
    if codes[k] > 2 {
        return DataError::new(format!(
            "row {row}: polarization code {} (expected 0 s, 1 p, 2 unpolarized)",
            codes[k]
        ))
        .with_field("polarization");
    }
    let mut p = point(k);
    match p.check() {
        Err(e) => {
            DataError::new(format!("row {row}: {}", e.message)).with_field(e.field.csv_name())
        }
        Ok(()) => DataError::new(format!(
            "row {row}: no sample with index {} (the sample table has {samples})",
            sample[k]
        ))
        .with_field(Field::Sample.csv_name()),
    }
}
