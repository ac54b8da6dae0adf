//! The project CSV read from memory in chunks cut at line boundaries: each chunk
//! on its own core (the `parallel` feature; in turn without it), its lines split
//! in place (no copy, no allocation per row), its points range-checked into its
//! own columns and curve index as the rows arrive; then the chunks are joined in
//! file order ([`DatasetBuilder::append`]), their line numbers shifted, so that
//! the dataset, the warnings and the first error (file, line, column, field) are
//! exactly those of the streaming reader ([`crate::csvfmt::read_csv`]).
//!
//! A file this path cannot cut safely goes to the streaming reader instead: a
//! quoted field (a record may span lines), a `#@sample` line after the header
//! (it changes the sample table mid-file), the per-row sample columns (material,
//! ra_um, notes: one sample's metadata across chunks), a line over the length
//! limit, a control byte or invalid UTF-8 (the streaming reader says where).

use crate::ReadOptions;
use crate::csvfmt::{CsvLayout, CsvRows, Fields, Records, Split, preamble, split_line};
use crate::dataset::DatasetBuilder;
use crate::error::{DataError, ReadReport, Warnings};
use crate::rows::Rows;

/// The smallest chunk worth a core, bytes.
const MIN_CHUNK_BYTES: usize = 1 << 20;
/// The most rows a chunk reserves room for before it reads (its bytes / 50, at most
/// this: 2²⁷ rows), so that a huge input does not ask for all its memory up front.
pub(crate) const MAX_RESERVE_ROWS: usize = 1 << 27;

/// What one chunk gave.
#[derive(Debug)]
pub(crate) enum Chunk {
    /// Its rows, its warnings and its number of lines.
    Read(Box<DatasetBuilder>, Warnings, u64),
    /// Its first error (line counted from the chunk's start).
    Failed(DataError),
    /// Something only the streaming reader handles (see the module's text).
    Streaming,
}

/// How many chunks to cut `len` bytes into: one per core (the first chunk's
/// columns become the dataset's, the others are copied after them), none under
/// a MiB.
pub(crate) fn chunk_count(len: usize) -> usize {
    #[cfg(feature = "parallel")]
    let cores = rayon::current_num_threads();
    #[cfg(not(feature = "parallel"))]
    let cores = 1;
    (len / MIN_CHUNK_BYTES).clamp(1, cores)
}

/// Where a chunk's bytes are: in memory, or (native, Unix) a range of a file, read
/// a piece at a time into a buffer that stays in cache.
#[derive(Clone, Copy)]
pub(crate) enum Part<'a> {
    Bytes(&'a [u8]),
    #[cfg(all(unix, not(target_arch = "wasm32")))]
    File(&'a std::fs::File, u64, u64),
}

impl Part<'_> {
    fn len(&self) -> usize {
        match self {
            Part::Bytes(b) => b.len(),
            #[cfg(all(unix, not(target_arch = "wasm32")))]
            Part::File(_, a, z) => (z - a) as usize,
        }
    }
}

/// What the lines before the rows gave: the rows so far (samples, warnings), the
/// layout, the header's line, the lines read and the bytes they took.
pub(crate) struct Head<'n> {
    pub(crate) rows: Rows<'n>,
    pub(crate) layout: CsvLayout,
    pub(crate) header_line: u64,
    pub(crate) header_end: u64,
    pub(crate) consumed: usize,
}

/// Reads the comments, `#@sample` lines and header at the start of `bytes`;
/// `None` if the file has the per-row sample columns (streaming reader).
pub(crate) fn head<'n>(
    bytes: &[u8],
    name: &'n str,
    opts: &ReadOptions,
) -> Result<Option<Head<'n>>, DataError> {
    let mut rest = bytes;
    let mut rows = Rows::new(name, opts);
    let mut recs = Records::new(&mut rest, name);
    let header_line = preamble(&mut recs, &mut rows)?;
    let layout = CsvLayout::from_header(&recs.rec.fields(), header_line, &mut rows)?;
    let header_end = recs.line;
    drop(recs);
    if layout.meta.iter().any(Option::is_some) {
        return Ok(None);
    }
    // As the streaming reader does: the default sample joins right after the header.
    CsvRows::new(&layout, &mut rows, header_line)?;
    Ok(Some(Head {
        rows,
        layout,
        header_line,
        header_end,
        consumed: bytes.len() - rest.len(),
    }))
}

/// Reads the project CSV `bytes` in `chunks` chunks; `None` if the file needs the
/// streaming reader (see the module's text).
pub(crate) fn read_csv_in_chunks(
    bytes: &[u8],
    name: &str,
    opts: &ReadOptions,
    chunks: usize,
) -> Result<Option<ReadReport>, DataError> {
    let Some(h) = head(bytes, name, opts)? else {
        return Ok(None);
    };
    let parts = cut(&bytes[h.consumed..], chunks.max(1));
    read_parts(h, parts.into_iter().map(Part::Bytes).collect(), name, opts)
}

/// [`read_csv_in_chunks`] of a file of `size` bytes: the start read for the header,
/// the rest cut at line feeds into `chunks` ranges, each read a piece at a time (no
/// copy of the whole file). `None` if the file needs the streaming reader, or if
/// its header is not within its first MiB.
#[cfg(all(unix, not(target_arch = "wasm32")))]
pub(crate) fn read_csv_file_in_chunks(
    f: &std::fs::File,
    size: u64,
    name: &str,
    opts: &ReadOptions,
    chunks: usize,
) -> Result<Option<ReadReport>, DataError> {
    use std::os::unix::fs::FileExt;
    let io = |e: std::io::Error| DataError::new(format!("read error: {e}")).in_file(name);
    let mut start = vec![0u8; size.min(1 << 20) as usize];
    f.read_exact_at(&mut start, 0).map_err(io)?;
    let Some(h) = head(&start, name, opts)? else {
        return Ok(None);
    };
    let whole = start.len() as u64 == size;
    if !whole && (h.consumed == 0 || start[h.consumed - 1] != b'\n') {
        return Ok(None);
    }
    // The cuts: the first line feed at or after each target, found in windows.
    let (a, z) = (h.consumed as u64, size);
    let n = chunks.max(1) as u64;
    let mut parts = Vec::with_capacity(n as usize);
    let mut window = vec![0u8; 1 << 16];
    let mut from = a;
    'cuts: for k in 1..n {
        let mut at = (a + (z - a) / n * k).max(from);
        loop {
            if at >= z {
                break 'cuts;
            }
            let m = window.len().min((z - at) as usize);
            f.read_exact_at(&mut window[..m], at).map_err(io)?;
            if let Some(i) = memchr::memchr(b'\n', &window[..m]) {
                let end = at + i as u64 + 1;
                parts.push(Part::File(f, from, end));
                from = end;
                break;
            }
            at += m as u64;
        }
    }
    if from < z {
        parts.push(Part::File(f, from, z));
    }
    read_parts(h, parts, name, opts)
}

/// Reads the parts after the head, each on its own core, and joins them in order.
fn read_parts(
    h: Head<'_>,
    parts: Vec<Part<'_>>,
    name: &str,
    opts: &ReadOptions,
) -> Result<Option<ReadReport>, DataError> {
    let Head {
        rows,
        layout,
        header_line,
        header_end,
        ..
    } = h;
    let total: usize = parts.iter().map(Part::len).sum();
    // The first chunk goes on from the header (its builder and warnings, its line
    // numbers); the others start empty, their lines counted from their start.
    let start = |k: usize| {
        if k == 0 {
            let cap = (total / parts.len().max(1) / 50).min(MAX_RESERVE_ROWS);
            let mut b = rows.b.clone();
            b.reserve(cap);
            (b, rows.warnings.clone(), header_end)
        } else {
            (
                DatasetBuilder::with_capacity(parts[k].len() / 50),
                Warnings::new(opts.max_warnings_per_kind),
                0,
            )
        }
    };
    let read = |k: usize| read_chunk(parts[k], &layout, name, opts, header_line, start(k), None);
    #[cfg(feature = "parallel")]
    let outs: Vec<Chunk> = {
        use rayon::prelude::*;
        (0..parts.len()).into_par_iter().map(read).collect()
    };
    #[cfg(not(feature = "parallel"))]
    let outs: Vec<Chunk> = (0..parts.len()).map(read).collect();
    join(rows, outs)
}

/// Joins the chunks of one file in order, the first going on from the header (its
/// builder and warnings, its lines counted from the file's start), the others' lines
/// counted from their start: the first error in file order at its line, or the
/// dataset and warnings as the streaming reader gives them. `None` if a chunk needs
/// the streaming reader, or the rows together pass a sample or row limit.
pub(crate) fn join(mut rows: Rows<'_>, outs: Vec<Chunk>) -> Result<Option<ReadReport>, DataError> {
    let mut offset = 0;
    let mut read_parts = Vec::with_capacity(outs.len());
    for (k, out) in outs.into_iter().enumerate() {
        match out {
            Chunk::Streaming => return Ok(None),
            Chunk::Failed(mut e) => {
                if k > 0 {
                    e.line = e.line.map(|l| l + offset);
                }
                return Err(e);
            }
            Chunk::Read(b, w, lines) => {
                read_parts.push((b, w, offset));
                offset += lines;
            }
        }
    }
    let mut read_parts = read_parts.into_iter();
    let Some((b, w, _)) = read_parts.next() else {
        return Ok(Some(rows.finish()));
    };
    let (b0, w0) = (&mut rows.b, &mut rows.warnings);
    (*b0, *w0) = (*b, w);
    rows.b
        .reserve(read_parts.as_slice().iter().map(|p| p.0.len()).sum());
    for (b, w, offset) in read_parts {
        if rows.b.append(*b).is_err() {
            // Past the sample or row limit: the streaming reader says at which line.
            return Ok(None);
        }
        rows.warnings.absorb(w, offset);
    }
    Ok(Some(rows.finish()))
}

/// The whole of a file of `size` bytes (as its metadata says; read on to the end
/// if it has grown since): with the `parallel` feature on Unix, one piece per core
/// read at its offset, so that the copy from the page cache runs on every core.
#[cfg(not(target_arch = "wasm32"))]
pub(crate) fn read_file(mut f: std::fs::File, size: u64) -> std::io::Result<Vec<u8>> {
    use std::io::{Read, Seek, SeekFrom};
    let mut bytes = vec![0u8; size as usize];
    #[cfg(all(unix, feature = "parallel"))]
    {
        use rayon::prelude::*;
        use std::os::unix::fs::FileExt;
        let piece = (bytes.len() / rayon::current_num_threads()).max(MIN_CHUNK_BYTES);
        bytes
            .par_chunks_mut(piece)
            .enumerate()
            .try_for_each(|(k, buf)| f.read_exact_at(buf, (k * piece) as u64))?;
    }
    #[cfg(not(all(unix, feature = "parallel")))]
    {
        f.seek(SeekFrom::Start(0))?;
        f.read_exact(&mut bytes)?;
    }
    f.seek(SeekFrom::Start(size))?;
    f.read_to_end(&mut bytes)?;
    Ok(bytes)
}

/// Cuts `data` into about `n` pieces, each ending just after a line feed (the
/// last at the end of the data).
fn cut(data: &[u8], n: usize) -> Vec<&[u8]> {
    let mut parts = Vec::with_capacity(n);
    let mut start = 0;
    for k in 1..n {
        let target = (data.len() / n * k).max(start);
        let Some(i) = memchr::memchr(b'\n', &data[target..]) else {
            break;
        };
        let end = target + i + 1;
        parts.push(&data[start..end]);
        start = end;
    }
    if start < data.len() {
        parts.push(&data[start..]);
    }
    parts
}

/// What a block of lines holds that decides how its fields are cut.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Block {
    /// No quote and no control byte but tab and line feed: its lines split on commas
    /// alone; `blanks` if it has a space or a tab (fields are then trimmed).
    Plain { blanks: bool },
    /// A quote or another control byte: line by line.
    Other,
}

/// [`Block`] of `data` (checked in blocks without a branch per byte).
fn block_kind(data: &[u8]) -> Block {
    let mut blanks = false;
    for c in data.chunks(4096) {
        let (odd, blank) = c.iter().fold((false, false), |(odd, blank), &b| {
            (
                odd | (b == b'"') | ((b < 0x20) & (b != b'\t') & (b != b'\n')),
                blank | (b == b' ') | (b == b'\t'),
            )
        });
        if odd {
            return Block::Other;
        }
        blanks |= blank;
    }
    Block::Plain { blanks }
}

/// The offsets of every comma and line feed of `data`, in order.
///
/// Eight bytes at a time (SWAR): the word's bytes equal to `,` or `\n` become a
/// bit mask, whose set bits are the separators. The fields of a measurement file
/// are short (≈ 7 bytes between separators), and one `memchr2` call per separator
/// cost more per row than this word loop (BENCHMARKS.md, the parser section).
struct Separators<'a> {
    data: &'a [u8],
    /// The offset of the word `mask` came from.
    base: usize,
    /// The separators of that word not yet returned: bit 8k + 7 for byte k.
    mask: u64,
}

impl<'a> Separators<'a> {
    fn new(data: &'a [u8]) -> Self {
        let mut s = Separators {
            data,
            base: 0,
            mask: 0,
        };
        s.mask = s.word_mask(0);
        s
    }

    /// The separator bits of the 8 bytes at `at` (fewer at the end of the data).
    #[inline]
    fn word_mask(&self, at: usize) -> u64 {
        const ONES: u64 = 0x0101_0101_0101_0101;
        const LOW7: u64 = 0x7f7f_7f7f_7f7f_7f7f;
        // A byte's high bit set where it equals `c`, exactly (no carry between bytes:
        // (t & 0x7f) + 0x7f ≤ 0xfe).
        let eq = |w: u64, c: u8| {
            let t = w ^ (u64::from(c) * ONES);
            !(((t & LOW7) + LOW7) | t | LOW7)
        };
        let w = match self.data.get(at..at + 8) {
            Some(b) => u64::from_le_bytes(b.try_into().unwrap_or_default()),
            None => {
                // The last bytes, padded with a byte that is no separator.
                let mut b = [0u8; 8];
                let tail = self.data.get(at..).unwrap_or_default();
                b[..tail.len()].copy_from_slice(tail);
                u64::from_le_bytes(b)
            }
        };
        eq(w, b',') | eq(w, b'\n')
    }
}

impl Iterator for Separators<'_> {
    type Item = usize;

    #[inline]
    fn next(&mut self) -> Option<usize> {
        while self.mask == 0 {
            self.base += 8;
            if self.base >= self.data.len() {
                return None;
            }
            self.mask = self.word_mask(self.base);
        }
        let at = self.base + (self.mask.trailing_zeros() / 8) as usize;
        self.mask &= self.mask - 1;
        Some(at)
    }
}

/// The span of the field `a..z` of `data` trimmed of spaces and tabs, relative to
/// its line's start `line`.
fn trim_span(data: &[u8], mut a: usize, mut z: usize, line: usize) -> (usize, usize) {
    while a < z && (data[a] == b' ' || data[a] == b'\t') {
        a += 1;
    }
    while z > a && (data[z - 1] == b' ' || data[z - 1] == b'\t') {
        z -= 1;
    }
    (a - line, z - line)
}

/// Reads one chunk's lines (numbered on from `first_line`) into the builder and
/// warnings given.
pub(crate) fn read_chunk(
    part: Part<'_>,
    layout: &CsvLayout,
    name: &str,
    opts: &ReadOptions,
    header_line: u64,
    (b, warnings, first_line): (DatasetBuilder, Warnings, u64),
    progress: Option<&mut dyn FnMut(usize)>,
) -> Chunk {
    let mut rows = Rows::with_builder(name, opts, b);
    rows.warnings = warnings;
    let reader = match CsvRows::new(layout, &mut rows, header_line) {
        Ok(r) => r,
        Err(e) => return Chunk::Failed(e),
    };
    let mut c = ChunkReader {
        rows,
        reader,
        spans: Vec::with_capacity(layout.ncols + 1),
        line: first_line,
    };
    // Bytes and file ranges alike are read in pieces of 4 MiB (progress after each),
    // each cut after its last line feed (4 KiB in this module's tests, so that they
    // cross pieces).
    const PIECE: usize = if cfg!(test) { 4 << 10 } else { 4 << 20 };
    match (part, progress) {
        (Part::Bytes(data), mut progress) => {
            let mut done = 0;
            while done < data.len() {
                let end = match data.get(done + PIECE..) {
                    None => data.len(),
                    Some(rest) => {
                        memchr::memchr(b'\n', rest).map_or(data.len(), |i| done + PIECE + i + 1)
                    }
                };
                if let Some(out) = c.block(&data[done..end]) {
                    return out;
                }
                done = end;
                if let Some(p) = progress.as_mut() {
                    p(done);
                }
            }
        }
        #[cfg(all(unix, not(target_arch = "wasm32")))]
        (Part::File(f, a, z), _) => {
            use std::os::unix::fs::FileExt;
            // The rest of a piece's last line goes before the next piece.
            let mut buf = vec![0u8; PIECE];
            let (mut pos, mut carry) = (a, 0usize);
            while pos < z {
                let n = ((z - pos) as usize).min(PIECE);
                if buf.len() < carry + n {
                    buf.resize(carry + n, 0);
                }
                if f.read_exact_at(&mut buf[carry..carry + n], pos).is_err() {
                    // The streaming reader reads the file again and says what failed.
                    return Chunk::Streaming;
                }
                pos += n as u64;
                let filled = carry + n;
                let end = if pos == z {
                    filled
                } else {
                    match memchr::memrchr(b'\n', &buf[..filled]) {
                        Some(i) => i + 1,
                        // A line longer than a piece: the streaming reader's.
                        None => return Chunk::Streaming,
                    }
                };
                if let Some(out) = c.block(&buf[..end]) {
                    return out;
                }
                buf.copy_within(end..filled, 0);
                carry = filled - end;
            }
        }
    }
    Chunk::Read(Box::new(c.rows.b), c.rows.warnings, c.line)
}

/// A chunk's reader between its blocks of whole lines.
struct ChunkReader<'n, 'l> {
    rows: Rows<'n>,
    reader: CsvRows<'l>,
    spans: Vec<(usize, usize)>,
    /// The last line read.
    line: u64,
}

impl ChunkReader<'_, '_> {
    /// Reads a block of whole lines (the last one may lack its line feed); `Some`
    /// if the chunk ends here (an error, or a line for the streaming reader).
    fn block(&mut self, data: &[u8]) -> Option<Chunk> {
        let Ok(text) = std::str::from_utf8(data) else {
            return Some(Chunk::Streaming);
        };
        let (rows, reader, spans) = (&mut self.rows, &mut self.reader, &mut self.spans);
        let mut line = self.line;
        // One line: skipped (blank, comment), for the streaming reader (a `#@sample`
        // line), or a row; `start` is its offset in the chunk.
        let mut one = |raw: &[u8], start: usize, line: u64, spans: &[(usize, usize)]| {
            match raw.trim_ascii_start() {
                [] => return None,
                t @ [b'#', ..] if t.starts_with(b"#@sample") => return Some(Chunk::Streaming),
                [b'#', ..] => return None,
                _ => {}
            }
            let fields = Fields {
                buf: raw,
                // The line's text: it starts after a line feed and ends before one (or a
                // carriage return), so at character boundaries of the checked chunk.
                text: text.get(start..start + raw.len()),
                spans,
            };
            reader
                .row(rows, line, &fields, true)
                .err()
                .map(Chunk::Failed)
        };
        if let Block::Plain { blanks } = block_kind(data) {
            // A field's span relative to its line, trimmed only if the block has blanks.
            let span = |a: usize, z: usize, line_start: usize| {
                if blanks {
                    trim_span(data, a, z, line_start)
                } else {
                    (a - line_start, z - line_start)
                }
            };
            spans.clear();
            // No quote, no control byte but tab and line feed (so no CR): every comma and
            // line feed of the chunk found word by word, fields cut between them.
            let (mut line_start, mut field_start) = (0usize, 0usize);
            let mut seps = Separators::new(data);
            loop {
                let next = seps.next();
                let at = next.unwrap_or(data.len());
                if next.is_some() && data[at] == b',' {
                    spans.push(span(field_start, at, line_start));
                    field_start = at + 1;
                    continue;
                }
                if next.is_none() && line_start == data.len() {
                    break;
                }
                line += 1;
                if at - line_start > crate::text::MAX_LINE {
                    return Some(Chunk::Streaming);
                }
                spans.push(span(field_start, at, line_start));
                if let Some(out) = one(&data[line_start..at], line_start, line, &spans[..]) {
                    return Some(out);
                }
                spans.clear();
                (line_start, field_start) = (at + 1, at + 1);
                if next.is_none() {
                    break;
                }
            }
        } else {
            let mut pos = 0usize;
            while pos < data.len() {
                let end = memchr::memchr(b'\n', &data[pos..]).map_or(data.len(), |i| pos + i);
                let start = pos;
                let mut raw = &data[pos..end];
                pos = end + 1;
                line += 1;
                if raw.len() > crate::text::MAX_LINE {
                    return Some(Chunk::Streaming);
                }
                if let [head @ .., b'\r'] = raw {
                    raw = head;
                }
                if !matches!(raw.trim_ascii_start(), [] | [b'#', ..]) {
                    match split_line(raw, spans) {
                        Split::Plain => {}
                        Split::Quoted | Split::Control(..) => return Some(Chunk::Streaming),
                    }
                }
                if let Some(out) = one(raw, start, line, &spans[..]) {
                    return Some(out);
                }
            }
        }
        self.line = line;
        None
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::csvfmt::read_csv;
    use crate::{Dataset, Format, read_bytes};
    use std::fmt::Write as _;

    /// Every comma and line feed, and nothing else, at every offset of a word and
    /// every length of a tail: checked against a byte-by-byte scan, with the bytes
    /// that differ from a separator in the high bit only (0xac, 0x8a) and its
    /// neighbours, and separators side by side.
    #[test]
    fn the_word_scan_finds_every_separator() {
        let alphabet = [
            b',', b'\n', 0xac, 0x8a, b'+', b'-', b'\t', b'\r', b'0', 0xff, 0,
        ];
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for len in 0..80 {
            for _ in 0..200 {
                let data: Vec<u8> = (0..len)
                    .map(|_| {
                        x ^= x << 13;
                        x ^= x >> 7;
                        x ^= x << 17;
                        alphabet[(x % alphabet.len() as u64) as usize]
                    })
                    .collect();
                let want: Vec<usize> = data
                    .iter()
                    .enumerate()
                    .filter(|(_, b)| **b == b',' || **b == b'\n')
                    .map(|(i, _)| i)
                    .collect();
                let got: Vec<usize> = Separators::new(&data).collect();
                assert_eq!(got, want, "{data:?}");
            }
        }
    }

    /// A file with what the chunks must agree on: samples from `#@sample` lines,
    /// from the column and the empty field (the default sample); curves split
    /// across chunks, some rows out of θr order, duplicates (one pair across
    /// chunks), comments, blank and CRLF lines, BRDF ≤ 0 and at the floor (more
    /// warnings than are kept), σ present and absent.
    pub(crate) fn mixed_file(rows: usize) -> String {
        let mut s = String::from("# specula-data CSV v1\n#@sample {\"id\":\"B\",\"ra_um\":0.2}\n");
        s.push_str("#@sample {\"id\":\"A\",\"material\":\"Al\"}\n");
        s.push_str("sample,theta_i_deg,phi_i_deg,theta_r_deg,phi_r_deg,lambda_nm,polarization,brdf_sr,sigma_sr\n");
        let mut x = 12345u64;
        let mut next = |m: u64| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 33) % m
        };
        for r in 0..rows {
            let sample = ["A", "B", "C", "", "A"][next(5) as usize];
            let pol = ["s", "p", ""][next(3) as usize];
            let ti = 10 * next(4);
            let lambda = 1500.0 + 2.5 * next(3) as f64;
            // Mostly rising θr within a curve, sometimes back (out of order) or repeated.
            let tr = (r as f64 * 0.37) % 140.0 - 59.5 - if next(50) == 0 { 30.0 } else { 0.0 };
            let brdf = match next(40) {
                0 => "-0.002".to_string(),
                1 => "0.0005".to_string(),
                _ => format!("{:.6e}", 0.01 + next(1000) as f64 * 1e-3),
            };
            let sigma = if next(4) == 0 {
                String::new()
            } else {
                "1.5e-4".into()
            };
            let _ = write!(
                s,
                "{sample},{ti},0,{tr:.2},180,{lambda},{pol},{brdf},{sigma}"
            );
            s.push_str(if next(9) == 0 { "\r\n" } else { "\n" });
            match next(60) {
                0 => s.push_str("# a comment\n"),
                1 => s.push('\n'),
                2 => {
                    // The same point again: a duplicate (kept and warned about).
                    let _ = writeln!(
                        s,
                        "{sample},{ti},0,{tr:.2},180,{lambda},{pol},{brdf},{sigma}"
                    );
                }
                _ => {}
            }
        }
        s
    }

    pub(crate) fn opts() -> ReadOptions {
        ReadOptions {
            brdf_floor: Some(0.001),
            max_warnings_per_kind: 7,
            ..ReadOptions::default()
        }
    }

    fn curves(ds: &Dataset) -> Vec<(crate::CurveKey, Vec<u32>)> {
        ds.curves().map(|c| (c.key(), c.rows().to_vec())).collect()
    }

    pub(crate) fn assert_same(a: &ReadReport, b: &ReadReport, what: &str) {
        assert_eq!(a.dataset, b.dataset, "{what}: rows");
        assert_eq!(a.dataset.samples(), b.dataset.samples(), "{what}: samples");
        assert_eq!(curves(&a.dataset), curves(&b.dataset), "{what}: curves");
        assert_eq!(
            a.dataset.duplicate_rows(),
            b.dataset.duplicate_rows(),
            "{what}: duplicates"
        );
        assert_eq!(a.warnings, b.warnings, "{what}: warnings kept");
        assert_eq!(a.counts, b.counts, "{what}: warnings counted");
    }

    #[test]
    fn chunks_give_the_streaming_readers_dataset_and_warnings() {
        let text = mixed_file(4000);
        let serial = read_csv(text.as_bytes(), "m.csv", &opts()).unwrap();
        assert!(
            serial.dataset.duplicate_rows().len() > 10,
            "the file has duplicates"
        );
        assert!(
            serial.counts.values().any(|&n| n > 7),
            "more warnings than kept"
        );
        assert_eq!(serial.dataset.samples().len(), 4, "B, A, C and the default");
        // With CRLF lines (split line by line) and without (commas and line feeds
        // found by one scan over the chunk, `Block::Plain`), and with spaces and tabs
        // around fields in the first rows only (trimmed in the chunks that have them).
        let lf = text.replace("\r\n", "\n");
        // The comments without their space: no blank in the file.
        let bare = lf.replace("# a comment", "#comment");
        let padded = bare
            .replacen(",180,", ", 180\t,", 300)
            .replacen("\nA,", "\n A ,", 200);
        let rows_of = |t: &str| t.as_bytes()[t.find("sigma_sr").unwrap()..].to_vec();
        assert!(block_kind(&rows_of(&text)) == Block::Other);
        assert!(block_kind(&rows_of(&lf)) == Block::Plain { blanks: true });
        assert!(block_kind(&rows_of(&bare)) == Block::Plain { blanks: false });
        assert!(block_kind(&rows_of(&padded)) == Block::Plain { blanks: true });
        let serial_lf = read_csv(lf.as_bytes(), "m.csv", &opts()).unwrap();
        assert_same(&serial_lf, &serial, "the same rows without CR");
        for t in [&bare, &padded] {
            let other = read_csv(t.as_bytes(), "m.csv", &opts()).unwrap();
            assert_same(&other, &serial, "the same rows with other blanks");
        }
        for t in [&text, &lf, &bare, &padded] {
            for n in [1, 2, 3, 5, 8, 13] {
                let chunked = read_csv_in_chunks(t.as_bytes(), "m.csv", &opts(), n)
                    .unwrap()
                    .expect("no quotes, no #@sample after the header: chunks");
                assert_same(&chunked, &serial, &format!("{n} chunks"));
            }
        }
        // No line feed after the last row; no rows at all (the default sample only).
        let header_end = text.find("sigma_sr\n").unwrap() + 9;
        for t in [
            text.trim_end(),
            &text[..header_end],
            "theta_i_deg,theta_r_deg,lambda_nm,brdf_sr",
        ] {
            let serial = read_csv(t.as_bytes(), "m.csv", &opts()).unwrap();
            for n in [1, 3] {
                let chunked = read_csv_in_chunks(t.as_bytes(), "m.csv", &opts(), n)
                    .unwrap()
                    .unwrap();
                assert_same(
                    &chunked,
                    &serial,
                    &format!("{n} chunks of {} bytes", t.len()),
                );
            }
        }
    }

    /// Read in pieces with a progress bar: the streaming reader's dataset and warnings,
    /// the bytes read told after every piece (rising, ending at the file's length), the
    /// same first error, and the files only the streaming reader reads left to it.
    #[test]
    fn a_read_in_pieces_says_how_far_it_has_got_and_gives_the_same() {
        let text = mixed_file(4000);
        let bare = text
            .replace("\r\n", "\n")
            .replace("# a comment", "#comment");
        for t in [&text, &bare] {
            let serial = read_csv(t.as_bytes(), "m.csv", &opts()).unwrap();
            let mut seen = Vec::new();
            let read = crate::read_csv_with_progress(t.as_bytes(), "m.csv", &opts(), &mut |n| {
                seen.push(n);
            })
            .unwrap()
            .expect("no quotes: the chunked reader");
            assert_same(&read, &serial, "in pieces");
            assert!(
                seen.len() > 20,
                "{} pieces of a {} byte file",
                seen.len(),
                t.len()
            );
            assert!(seen.windows(2).all(|w| w[0] < w[1]), "{seen:?}");
            assert_eq!(seen.last(), Some(&t.len()));
        }
        let mut lines: Vec<String> = bare.lines().map(String::from).collect();
        lines[2800] = "A,10,0,1x0,180,1500,s,0.5,".into();
        let broken = lines.join("\n");
        let serial = read_csv(broken.as_bytes(), "m.csv", &opts()).unwrap_err();
        let e = crate::read_csv_with_progress(broken.as_bytes(), "m.csv", &opts(), &mut |_| {})
            .unwrap_err();
        assert_eq!(e.to_string(), serial.to_string());
        let quoted = bare.replacen(",s,", ",\"s\",", 1);
        assert!(
            crate::read_csv_with_progress(quoted.as_bytes(), "m.csv", &opts(), &mut |_| {})
                .unwrap()
                .is_none()
        );
    }

    #[test]
    fn an_error_in_a_later_chunk_is_reported_at_its_line() {
        let mut lines: Vec<String> = mixed_file(3000).lines().map(String::from).collect();
        // θi out of range on line 2500 (1-based), and a bad number further on.
        let at = 2499;
        lines[at] = "A,95,0,10,180,1500,s,0.5,".into();
        lines[2800] = "A,10,0,1x0,180,1500,s,0.5,".into();
        let text = lines.join("\n");
        assert!(matches!(
            block_kind(&text.as_bytes()[text.find("sigma_sr").unwrap()..]),
            Block::Plain { .. }
        ));
        let serial = read_csv(text.as_bytes(), "m.csv", &opts()).unwrap_err();
        assert_eq!((serial.line, serial.column), (Some(2500), Some(2)));
        for n in [1, 2, 4, 7] {
            let e = read_csv_in_chunks(text.as_bytes(), "m.csv", &opts(), n).unwrap_err();
            assert_eq!(e.to_string(), serial.to_string(), "{n} chunks");
            assert_eq!(e.field.as_deref(), Some("theta_i_deg"));
        }
    }

    #[test]
    fn a_file_read_a_piece_at_a_time_gives_the_same() {
        let text = mixed_file(3000);
        let lf = text.replace("\r\n", "\n");
        let mut lines: Vec<String> = lf.lines().map(String::from).collect();
        lines[2499] = "A,95,0,10,180,1500,s,0.5,".into();
        let bad = lines.join("\n");
        // A line longer than a piece (a long comment): the streaming reader's.
        let long = lf.replacen("# a comment", &format!("# {}", "x".repeat(9000)), 1);
        let quoted = lf.replacen("\nA,", "\n\"A\",", 1);
        for (k, t) in [&text, &lf, &bad, &long, &quoted].into_iter().enumerate() {
            let path = std::env::temp_dir().join(format!(
                "specula-chunks-test-{}-{k}.csv",
                std::process::id()
            ));
            std::fs::write(&path, t).unwrap();
            let f = std::fs::File::open(&path).unwrap();
            let serial = read_csv(t.as_bytes(), "m.csv", &opts());
            for n in [1, 2, 3, 7] {
                let got = read_csv_file_in_chunks(&f, t.len() as u64, "m.csv", &opts(), n);
                match (&serial, got) {
                    (Ok(s), Ok(Some(g))) => assert_same(&g, s, &format!("file {k}, {n} chunks")),
                    (Ok(_), Ok(None)) => {
                        assert!(k >= 3, "file {k}: only the long line and the quotes")
                    }
                    (Err(e), Err(g)) => assert_eq!(g.to_string(), e.to_string(), "file {k}"),
                    (s, g) => panic!(
                        "file {k}, {n} chunks: {:?} against {:?}",
                        s.as_ref().err(),
                        g.err()
                    ),
                }
            }
            // Through read_path: the same, whichever reader it took.
            let via_path = crate::read_path_with(&path, Some(Format::Csv), &opts());
            match (&serial, via_path) {
                (Ok(s), Ok(r)) => assert_same(&r, s, &format!("read_path of file {k}")),
                (Err(e), Err(g)) => assert_eq!((g.line, g.column), (e.line, e.column)),
                _ => panic!("read_path of file {k}"),
            }
            std::fs::remove_file(&path).unwrap();
        }
    }

    #[test]
    fn quotes_and_late_sample_lines_go_to_the_streaming_reader() {
        let base = mixed_file(500);
        let quoted = base.replacen("\nA,", "\n\"A\",", 1);
        let late = format!("{base}#@sample {{\"id\":\"D\"}}\nD,10,0,5,180,1500,s,0.5,\n");
        for text in [quoted, late] {
            assert!(
                read_csv_in_chunks(text.as_bytes(), "m.csv", &opts(), 3)
                    .unwrap()
                    .is_none()
            );
            let serial = read_csv(text.as_bytes(), "m.csv", &opts()).unwrap();
            let via_bytes =
                read_bytes(text.as_bytes(), "m.csv", Some(Format::Csv), &opts()).unwrap();
            assert_same(&via_bytes, &serial, "fallback");
        }
    }

    #[test]
    fn appended_parts_meet_as_pushed_rows_do() {
        use crate::{Point, Polarization};
        let pt = |tr: f64, s: u16| Point {
            sample: s,
            theta_i_deg: 30.0,
            phi_i_deg: 0.0,
            theta_r_deg: tr,
            phi_r_deg: 180.0,
            lambda_nm: 1550.0,
            polarization: Polarization::S,
            brdf: 1.0,
            sigma: None,
            sigma_run: None,
        };
        // One curve over the cut: in order with a duplicate where the parts meet
        // (row 2 repeats row 1); another whose second part goes back (sorted at the end).
        let first = [(1.0, "a"), (2.0, "a"), (5.0, "b")];
        let second = [(2.0, "a"), (3.0, "a"), (4.0, "b")];
        let mut whole = DatasetBuilder::new();
        let mut parts = [DatasetBuilder::new(), DatasetBuilder::new()];
        for (k, half) in [&first, &second].into_iter().enumerate() {
            for &(tr, id) in half {
                let s = whole.sample_index(id).unwrap();
                whole.push(pt(tr, s)).unwrap();
                let s = parts[k].sample_index(id).unwrap();
                parts[k].push(pt(tr, s)).unwrap();
            }
        }
        let [mut joined, second] = parts;
        joined.append(second).unwrap();
        let (whole, joined) = (whole.finish(), joined.finish());
        assert_eq!(joined, whole);
        assert_eq!(
            joined.duplicate_rows(),
            &[3],
            "row 3 repeats row 1 across the cut"
        );
        assert_eq!(whole.duplicate_rows(), &[3]);
        assert_eq!(curves(&joined), curves(&whole));
        assert_eq!(curves(&joined)[1].1, vec![5, 2], "curve b sorted by θr");
    }
}
