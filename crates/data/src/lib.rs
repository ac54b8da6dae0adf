//! # specula-data
//!
//! The measured-dataset model of Specula and its file formats.
//!
//! A [`Dataset`] is a table of points — sample, θi, φi, θr, φr (degrees), λ (nm),
//! polarization (s, p, unpolarized), BRDF (sr⁻¹) and an optional σ — stored by
//! column, with a [`Sample`] table (id, material, Ra in µm, notes) and an index by
//! curve (sample, polarization, λ, θi), so that [`Dataset::curve`] is a hash
//! lookup and [`Dataset::select`] costs the size of its answer, not a scan.
//! The geometry and the grid follow the founding paper (Liu, Liu & Zhou 2024,
//! `shared/PAPER.md`): in-plane scans store θr signed with φr = φi + 180°.
//!
//! Formats ([`Format`]), each read from `&[u8]` or any [`std::io::Read`] plus a
//! name for messages (no paths, so the wasm page can parse an upload):
//!
//! - [`Format::Csv`] — the project's CSV (`csv` crate; [`csvfmt`]);
//! - [`Format::Columns`] — instrument column files ([`columns`]);
//! - [`Format::Json`] — the same table as JSON ([`json`]);
//! - [`Format::ZemaxBsdf`] — Zemax/Ansys tabular BSDF, read and write ([`zemax`]);
//! - [`Format::Astm`] — ASTM E1392-style tables, read ([`astm`]);
//! - [`Format::Binary`] — the project's binary columns (`.sdb`), read and write ([`binary`]).
//!
//! 4-D data: MERL isotropic `.binary` files are read and written as a grid
//! ([`merl::MerlGrid`], not a `Format`: 1.46 M cells per channel are a lookup table,
//! not rows), and [`resample`] turns a MERL grid or a dataset's hemisphere curves into
//! an in-plane slice, a hemisphere image or a MERL grid. RGL measured BSDFs (Dupuy & Jakob
//! 2018; Mitsuba's tensor-file `.bsdf`) are read, written and evaluated as Mitsuba 3 does
//! ([`rgl::RglBsdf`]), and [`resample`] samples them too.
//!
//! Every column, unit, default, the error format and the warning kinds are in
//! `docs/formats.md`. Errors are one type, [`DataError`], located by file, line,
//! column and field; readers never panic and never drop a row silently: suspicious
//! rows are kept and counted as [`Warning`]s in the [`ReadReport`].

pub mod astm;
pub mod binary;
pub mod columns;
mod csvchunks;
pub mod csvfmt;
mod csvparts;
mod dataset;
mod error;
pub mod json;
pub mod le;
pub mod merl;
mod polarization;
pub mod resample;
pub mod rgl;
mod rows;
pub mod stream;
mod text;
pub mod zemax;

pub use astm::AstmOptions;
pub use columns::{
    AngleUnit, ColumnDefaults, ColumnMapping, ColumnOptions, ColumnRef, ColumnWriteOptions,
    MappingEntry,
};
pub use csvparts::{CsvFirstPart, CsvPart};
pub use dataset::{
    Columns, CurveKey, CurveView, Dataset, DatasetBuilder, Field, IndexedBuilder, Point,
    RangeError, Sample, SampleIdx, Selection, normalize_azimuth_deg, value_key,
};
pub use error::{DataError, ReadReport, Warning, WarningKind};
pub use polarization::{Polarization, parse_polarization, polarization_index};
pub use stream::PointWriter;
pub use zemax::{BsdfTable, RadialConvention, ZemaxReadOptions, ZemaxWriteOptions};

use std::io::{BufRead, BufReader, Read, Write};

/// A file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// The project's CSV (`.csv` with the project's header).
    Csv,
    /// Whitespace/comma-separated column files (`.txt`, `.dat`, `.tsv`, other `.csv`).
    Columns,
    /// JSON (`.json`).
    Json,
    /// Zemax/Ansys tabular BSDF (`.bsdf`).
    ZemaxBsdf,
    /// ASTM E1392-style (`.astm`).
    Astm,
    /// The project's binary dataset (`.sdb`, [`binary`]).
    Binary,
}

impl Format {
    /// The format for a file extension (without the dot, any case), if it settles it.
    /// `.csv` gives [`Format::Csv`]; content sniffing in [`detect`] tells a
    /// column file saved as `.csv` from the project's CSV.
    pub fn from_extension(ext: &str) -> Option<Format> {
        match ext.to_ascii_lowercase().as_str() {
            "csv" => Some(Format::Csv),
            "json" => Some(Format::Json),
            "bsdf" => Some(Format::ZemaxBsdf),
            "astm" => Some(Format::Astm),
            "sdb" => Some(Format::Binary),
            "txt" | "dat" | "tsv" | "asc" | "tab" => Some(Format::Columns),
            _ => None,
        }
    }

    /// Guesses the format from the first bytes of a file.
    pub fn sniff(head: &[u8]) -> Option<Format> {
        if binary::is_binary(head) {
            return Some(Format::Binary);
        }
        let text = String::from_utf8_lossy(&head[..head.len().min(8192)]);
        let t = text.trim_start_matches('\u{feff}').trim_start();
        if t.starts_with('{') {
            return Some(Format::Json);
        }
        let mut content_lines = t.lines().map(str::trim).filter(|l| !l.is_empty());
        let words: Vec<&str> = t.split_whitespace().take(400).collect();
        if words.iter().any(|w| {
            matches!(
                *w,
                "ScatterRadial"
                    | "ScatterAzimuth"
                    | "AngleOfIncidence"
                    | "SpectralContent"
                    | "ScatterType"
            )
        }) {
            return Some(Format::ZemaxBsdf);
        }
        if t.lines().any(|l| {
            let l = l.trim_start();
            l.starts_with("NUM_POINTS") || l.starts_with("VARS")
        }) {
            return Some(Format::Astm);
        }
        if t.starts_with("# specula-data CSV") {
            return Some(Format::Csv);
        }
        let first = content_lines.find(|l| !l.starts_with('#'))?;
        let lower = first.to_ascii_lowercase();
        if lower.contains(',') && lower.contains("theta_r_deg") && lower.contains("brdf_sr") {
            return Some(Format::Csv);
        }
        Some(Format::Columns)
    }

    /// The usual extension.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Columns => "txt",
            Format::Json => "json",
            Format::ZemaxBsdf => "bsdf",
            Format::Astm => "astm",
            Format::Binary => "sdb",
        }
    }
}

/// Picks the format: the hint if given; else `.json`, `.bsdf`, `.astm` by
/// extension; else the content (which also tells a project CSV from a column file).
pub fn detect(name: &str, head: &[u8], hint: Option<Format>) -> Format {
    if let Some(h) = hint {
        return h;
    }
    if binary::is_binary(head) {
        return Format::Binary;
    }
    let ext = name.rsplit_once('.').map(|(_, e)| e).unwrap_or("");
    match Format::from_extension(ext) {
        Some(f @ (Format::Json | Format::ZemaxBsdf | Format::Astm)) => f,
        by_ext => match Format::sniff(head) {
            Some(Format::Columns) if by_ext == Some(Format::Csv) => {
                // A .csv whose header is not the project's: a column file.
                Format::Columns
            }
            Some(f) => f,
            None => by_ext.unwrap_or(Format::Columns),
        },
    }
}

/// Options for every reader.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadOptions {
    /// Instrument floor, sr⁻¹: rows with 0 < BRDF ≤ floor are warned about
    /// ([`WarningKind::AtInstrumentFloor`]). Default none.
    pub brdf_floor: Option<f64>,
    /// How many warnings of each kind to keep (all are counted). Default 100.
    pub max_warnings_per_kind: usize,
    /// Column-file options.
    pub columns: ColumnOptions,
    /// ASTM options.
    pub astm: AstmOptions,
    /// Zemax options.
    pub zemax: ZemaxReadOptions,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            brdf_floor: None,
            max_warnings_per_kind: 100,
            columns: ColumnOptions::default(),
            astm: AstmOptions::default(),
            zemax: ZemaxReadOptions::default(),
        }
    }
}

pub(crate) fn warn_duplicates(ds: &Dataset, w: &mut error::Warnings) {
    for &r in ds.duplicate_rows() {
        let p = ds.point(r as usize);
        w.push(None, WarningKind::DuplicatePoint, || {
            format!(
                "row {} repeats sample {}, {} polarization, λ {} nm, θi {}°, θr {}°, φr {}°",
                r + 1,
                ds.samples()[p.sample as usize].id,
                p.polarization.name(),
                p.lambda_nm,
                p.theta_i_deg,
                p.theta_r_deg,
                p.phi_r_deg
            )
        });
    }
}

/// Reads a dataset from a stream. With `format` `None`, the first 8 KiB are
/// sniffed (see [`detect`]). The CSV, column, ASTM and Zemax readers stream;
/// JSON reads the whole input first.
pub fn read<R: Read>(
    input: R,
    name: &str,
    format: Option<Format>,
    opts: &ReadOptions,
) -> Result<ReadReport, DataError> {
    let mut br = BufReader::with_capacity(1 << 16, input);
    let fmt = match format {
        Some(f) => f,
        None => {
            let mut head = Vec::with_capacity(8192);
            loop {
                let buf = br
                    .fill_buf()
                    .map_err(|e| DataError::new(format!("read error: {e}")).in_file(name))?;
                if buf.is_empty() || head.len() >= 8192 {
                    break;
                }
                let take = buf.len().min(8192 - head.len());
                head.extend_from_slice(&buf[..take]);
                br.consume(take);
            }
            let f = detect(name, &head, None);
            return read_format(std::io::Cursor::new(head).chain(br), name, f, opts, 0);
        }
    };
    read_format(br, name, fmt, opts, 0)
}

fn read_format<R: BufRead>(
    mut r: R,
    name: &str,
    fmt: Format,
    opts: &ReadOptions,
    size: u64,
) -> Result<ReadReport, DataError> {
    if fmt == Format::ZemaxBsdf {
        // Both use `.bsdf`: an RGL tensor file is tables, not Zemax rows.
        let head = r
            .fill_buf()
            .map_err(|e| DataError::new(format!("read error: {e}")).in_file(name))?;
        if rgl::looks_like_tensor_file(head) {
            return Err(DataError::new(
                "this .bsdf is an RGL measured BSDF (Mitsuba tensor file), not a Zemax table: \
                 it is read with specula_data::rgl::read_rgl and sampled with \
                 resample::rgl_to_dataset",
            )
            .in_file(name));
        }
    }
    let res = match fmt {
        Format::Csv => csvfmt::read_csv_sized(r, name, opts, size),
        Format::Columns => columns::read_columns(r, name, opts),
        Format::Astm => astm::read_astm(r, name, opts),
        Format::ZemaxBsdf => zemax::read_bsdf(r, name, opts),
        Format::Json | Format::Binary => {
            let mut v = Vec::new();
            let mut r = r;
            r.read_to_end(&mut v)
                .map_err(|e| DataError::new(format!("read error: {e}")))?;
            if fmt == Format::Json {
                json::read_json(&v, name, opts)
            } else {
                binary::read_binary(&v, name, opts)
            }
        }
    };
    res.map_err(|e| e.or_file(name))
}

/// The project CSV from bytes as [`read_bytes`] reads it, in pieces of 4 MiB cut after a
/// line feed, `progress` told after each how many bytes of `bytes` are read (for a
/// progress bar on one core: the explorer's worker). `Ok(None)` if the file needs the
/// streaming reader ([`read`]: quotes, a `#@sample` line after the header, the per-row
/// sample columns, an overlong line, a control byte or invalid UTF-8); an error is the
/// streaming reader's, at the same line and field.
///
/// # Errors
/// As [`read_bytes`].
pub fn read_csv_with_progress(
    bytes: &[u8],
    name: &str,
    opts: &ReadOptions,
    progress: &mut dyn FnMut(usize),
) -> Result<Option<ReadReport>, DataError> {
    match CsvFirstPart::read(bytes, true, name, opts, progress)? {
        Some(whole) => whole.join(Vec::new(), name, opts),
        None => Ok(None),
    }
}

/// Reads a dataset from bytes (see [`read`]).
pub fn read_bytes(
    bytes: &[u8],
    name: &str,
    format: Option<Format>,
    opts: &ReadOptions,
) -> Result<ReadReport, DataError> {
    let fmt = format.unwrap_or_else(|| detect(name, bytes, None));
    if fmt == Format::Csv {
        let chunks = csvchunks::chunk_count(bytes.len());
        if let Some(r) =
            csvchunks::read_csv_in_chunks(bytes, name, opts, chunks).map_err(|e| e.or_file(name))?
        {
            return Ok(r);
        }
    }
    if fmt == Format::Json {
        return json::read_json(bytes, name, opts).map_err(|e| e.or_file(name));
    }
    if fmt == Format::Binary {
        return binary::read_binary(bytes, name, opts);
    }
    read_format(bytes, name, fmt, opts, bytes.len() as u64)
}

/// Writes a dataset. Zemax needs one sample and one polarization (see
/// [`zemax::write_bsdf`] for the grid options; this uses the defaults); ASTM is
/// read-only.
pub fn write<W: Write>(ds: &Dataset, format: Format, w: W) -> Result<(), DataError> {
    match format {
        Format::Csv => csvfmt::write_csv(ds, w),
        Format::Columns => columns::write_columns(ds, w, &ColumnWriteOptions::default()),
        Format::Json => json::write_json(ds, w),
        Format::ZemaxBsdf => zemax::write_bsdf(ds, w, &ZemaxWriteOptions::default()).map(|_| ()),
        Format::Binary => binary::write_binary(ds, w),
        Format::Astm => Err(DataError::new(
            "writing ASTM E1392 files is not supported (read only)",
        )),
    }
}

/// Reads a file (native only). The format comes from `hint`, else the
/// extension and the content.
#[cfg(not(target_arch = "wasm32"))]
pub fn read_path(
    path: impl AsRef<std::path::Path>,
    hint: Option<Format>,
) -> Result<ReadReport, DataError> {
    read_path_with(path, hint, &ReadOptions::default())
}

/// [`read_path`] with options.
#[cfg(not(target_arch = "wasm32"))]
pub fn read_path_with(
    path: impl AsRef<std::path::Path>,
    hint: Option<Format>,
    opts: &ReadOptions,
) -> Result<ReadReport, DataError> {
    let path = path.as_ref();
    let name = path.display().to_string();
    let f = std::fs::File::open(path)
        .map_err(|e| DataError::new(format!("cannot open: {e}")).in_file(&name))?;
    let size = f.metadata().map(|m| m.len()).unwrap_or(0);
    let mut br = BufReader::with_capacity(1 << 16, f);
    let head = br
        .fill_buf()
        .map_err(|e| DataError::new(format!("read error: {e}")).in_file(&name))?;
    let fmt = detect(&name, head, hint);
    #[cfg(unix)]
    if fmt == Format::Binary {
        // Each column read at its offset straight into the dataset's array.
        return binary::read_binary_file(br.get_ref(), size, &name, opts);
    }
    #[cfg(unix)]
    if fmt == Format::Csv {
        // In chunks on every core, each read from the file a piece at a time;
        // else (quotes, a late `#@sample` line, …) the streaming reader.
        let chunks = csvchunks::chunk_count(size as usize);
        let f = br.get_ref();
        if let Some(r) = csvchunks::read_csv_file_in_chunks(f, size, &name, opts, chunks)
            .map_err(|e| e.or_file(&name))?
        {
            return Ok(r);
        }
        let mut f = br.into_inner();
        std::io::Seek::seek(&mut f, std::io::SeekFrom::Start(0))
            .map_err(|e| DataError::new(format!("read error: {e}")).in_file(&name))?;
        return read_format(BufReader::with_capacity(1 << 16, f), &name, fmt, opts, size);
    }
    if matches!(fmt, Format::Csv | Format::Binary) {
        // Whole into memory (in pieces on every core), then in chunks on every
        // core (see `read_bytes`).
        let bytes = csvchunks::read_file(br.into_inner(), size)
            .map_err(|e| DataError::new(format!("read error: {e}")).in_file(&name))?;
        return read_bytes(&bytes, &name, Some(fmt), opts);
    }
    read_format(br, &name, fmt, opts, size)
}

/// Writes a file (native only), the format from `format` or the extension.
#[cfg(not(target_arch = "wasm32"))]
pub fn write_path(
    ds: &Dataset,
    path: impl AsRef<std::path::Path>,
    format: Option<Format>,
) -> Result<(), DataError> {
    let path = path.as_ref();
    let name = path.display().to_string();
    let fmt = match format {
        Some(f) => f,
        None => path
            .extension()
            .and_then(|e| e.to_str())
            .and_then(Format::from_extension)
            .ok_or_else(|| {
                DataError::new("cannot tell the format from the extension; give one").in_file(&name)
            })?,
    };
    let f = std::fs::File::create(path)
        .map_err(|e| DataError::new(format!("cannot create: {e}")).in_file(&name))?;
    write(ds, fmt, f).map_err(|e| e.or_file(&name))
}
