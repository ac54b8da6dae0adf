//! The RGL material database's measured BSDFs (`.bsdf`), in Mitsuba's tensor-file
//! container: read, written and evaluated.
//!
//! Sources:
//! - J. Dupuy, W. Jakob, "An Adaptive Parameterization for Efficient Material Acquisition
//!   and Rendering", ACM Transactions on Graphics 37(6), 274 (2018) — the parameterization
//!   (the measured visible-normal distribution warps the unit square onto the half vectors,
//!   and the spectra are tabulated over that warped square) and the RGL database
//!   (<https://rgl.epfl.ch/materials>);
//! - Mitsuba 3 (3.9.1), `src/core/tensor.cpp` and `python/mitsuba/tensor_io.py` — the
//!   container; `src/bsdfs/measured.cpp` — the evaluation this module follows step for step
//!   (`Measured::eval`: `elevation`, `theta2u`, `phi2u`, the isotropic reduction, the
//!   `jacobian` flag); `include/mitsuba/core/distr_2d.h` — `Marginal2D<Float, D, true>`
//!   (continuous marginal/conditional CDFs: the constructor, `invert_continuous`,
//!   `invert_segment`, `eval`, `interpolate_weights`, `lookup`) and `math::find_interval`.
//!
//! # The tensor file
//!
//! All little-endian: the 12 bytes `tensor_file\0`, the version as two bytes (1, 0), a
//! `u32` field count; per field a `u16` name length, the UTF-8 name, a `u16` rank, a `u8`
//! type ([`Dtype`]: Mitsuba's `Struct::Type`, 1 `uint8` … 10 `float32`, 11 `float64`), a
//! `u64` byte offset of the data from the start of the file and `rank` × `u64` sizes; the
//! data of each field is a C-order (last index fastest) array at its offset. Mitsuba's
//! writer pads each field's data to a multiple of 8 bytes; [`write_tensor_file`] does too.
//!
//! # The measured BSDF (fields as `measured.cpp` requires them)
//!
//! | field | type, shape | meaning |
//! |---|---|---|
//! | `description` | u8 \[n\] | text |
//! | `phi_i`, `theta_i` | f32 \[Nφ\], \[Nθ\] | the incidence nodes, radians, increasing |
//! | `ndf` | f32 \[a, b\] | D over (u_φ rows, u_θ columns) of the half vector |
//! | `sigma` | f32 \[c, d\] | projected area σ over (u_φ, u_θ) of ωi |
//! | `vndf` | f32 \[Nφ, Nθ, e, f\] | visible-normal density per incidence, over (u_φ, u_θ) |
//! | `luminance` | f32 \[Nφ, Nθ, s, s\] | luminance over the warped square (sampling only) |
//! | `spectra` + `wavelengths` | f32 \[Nφ, Nθ, Nλ, s, s\], \[Nλ\] nm | values over the warped square |
//! | or `rgb` | f32 \[Nφ, Nθ, 3, s, s\] | the same for three colour channels |
//! | `jacobian` | u8 \[1\] | non-zero: multiply by D / (4σ) |
//!
//! u_θ = √(θ / (π/2)) and u_φ = (φ + π) / (2π) (`theta2u`, `phi2u`). With Nφ ≤ 2 the file is
//! isotropic: the half vector's azimuth is taken relative to ωi's. Otherwise the φi nodes
//! span 2π / r with r = rint(2π / (φ_last − φ_first)) ∈ {1, 2, 4} (Mitsuba's
//! `m_reduction`): for r ≥ 2 both directions are mirrored so that ωi has y ≤ 0 (and for
//! r = 4 also x ≤ 0) before the lookup.
//!
//! # Evaluation ([`RglBsdf::eval`])
//!
//! For ωi, ωo (unit, local frame, z the normal, both pointing away from the surface):
//! m = (ωi + ωo)/|ωi + ωo|, θ = 2 asin(|ω − ẑ| / 2) for ωi and m, φ = atan2(y, x);
//! u_m = (u_θ(θm), u_φ(φm − φi) or u_φ(φm), wrapped to [0, 1)); the VNDF's 2-D warp of the
//! incidence (φi, θi) is inverted at u_m, which gives the point s of the unit square where
//! the spectra are tabulated; then
//!
//! f_r cos θo = S(s; φi, θi, λ) · [D(u_m) / (4 σ(u_θ(θi), u_φ(φi)))]
//!
//! with S the `spectra` (or `rgb`) table interpolated bilinearly in s and linearly in φi, θi
//! and λ, and the bracket only if `jacobian` is non-zero. That product is what Mitsuba's
//! `BSDF::eval` returns, and Mitsuba's convention is that `eval` includes the cosine
//! foreshortening: **this module returns f_r itself, the product divided by cos θo**
//! (sr⁻¹). Parameters between nodes (φi, θi, λ) are interpolated linearly and clamped to the
//! end nodes, as `interpolate_weights` does — except λ: outside the file's wavelengths the
//! answer is `None` (Mitsuba would clamp to the end band). Below the horizon (cos θ ≤ 0 for
//! ωi or ωo) the answer is `None` too (Mitsuba: 0).
//!
//! Arithmetic: Mitsuba's scalar variants compute in `f32` (its CDFs are summed in `f64`
//! and stored as `f32`); this module computes everything in `f64` from the file's `f32`
//! values, so the two agree to `f32` rounding (tests/rgl.rs states the tolerance).
//!
//! What is validated (errors name the file and field): the container's bounds (every
//! header and every field's data inside the file, no size overflow), the type and rank of
//! every field and the shapes against each other as `measured.cpp` checks them, every
//! 2-D table at least 2 × 2 (Mitsuba's `Distribution2D` refuses less), the nodes finite and
//! strictly increasing (θi in [0, π/2], φi in [−π, π], λ > 0), r ∈ {1, 2, 4}, every value
//! finite, `ndf` and `vndf` ≥ 0, `sigma` > 0 and every VNDF slice with a positive integral
//! (what the evaluation divides by or inverts). `spectra` and `luminance` may be negative
//! (measurement noise; `luminance` only steers Mitsuba's sampling, which this module does
//! not do, so a file is not refused for it); other fields are kept as they are.

use crate::error::DataError;
use std::f64::consts::PI;
use std::io::Write;

/// The first 12 bytes of a tensor file.
pub const MAGIC: &[u8; 12] = b"tensor_file\0";
/// The version this module reads and writes (major, minor).
pub const VERSION: (u8, u8) = (1, 0);
/// Bytes before the first field header: magic, version, field count.
const PREAMBLE_BYTES: usize = 12 + 2 + 4;

/// A tensor field's element type (Mitsuba's `Struct::Type` codes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Dtype {
    /// 1
    U8,
    /// 2
    I8,
    /// 3
    U16,
    /// 4
    I16,
    /// 5
    U32,
    /// 6
    I32,
    /// 7
    U64,
    /// 8
    I64,
    /// 9
    F16,
    /// 10
    F32,
    /// 11
    F64,
}

impl Dtype {
    const ALL: [Dtype; 11] = [
        Dtype::U8,
        Dtype::I8,
        Dtype::U16,
        Dtype::I16,
        Dtype::U32,
        Dtype::I32,
        Dtype::U64,
        Dtype::I64,
        Dtype::F16,
        Dtype::F32,
        Dtype::F64,
    ];

    /// The type of a file's code (1–11).
    pub fn from_code(code: u8) -> Option<Dtype> {
        Dtype::ALL.get(usize::from(code).wrapping_sub(1)).copied()
    }
    /// The file's code.
    pub fn code(self) -> u8 {
        Dtype::ALL
            .iter()
            .position(|&d| d == self)
            .map_or(0, |i| i as u8 + 1)
    }
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            Dtype::U8 | Dtype::I8 => 1,
            Dtype::U16 | Dtype::I16 | Dtype::F16 => 2,
            Dtype::U32 | Dtype::I32 | Dtype::F32 => 4,
            Dtype::U64 | Dtype::I64 | Dtype::F64 => 8,
        }
    }
    /// NumPy's name of the type.
    pub fn name(self) -> &'static str {
        match self {
            Dtype::U8 => "uint8",
            Dtype::I8 => "int8",
            Dtype::U16 => "uint16",
            Dtype::I16 => "int16",
            Dtype::U32 => "uint32",
            Dtype::I32 => "int32",
            Dtype::U64 => "uint64",
            Dtype::I64 => "int64",
            Dtype::F16 => "float16",
            Dtype::F32 => "float32",
            Dtype::F64 => "float64",
        }
    }
}

/// One field of a tensor file: its name, type, shape and data (little-endian bytes, C order).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorField {
    /// The field's name.
    pub name: String,
    /// The element type.
    pub dtype: Dtype,
    /// The size along each dimension.
    pub shape: Vec<u64>,
    /// The elements as stored (little-endian), `shape` product × `dtype` size bytes.
    pub data: Vec<u8>,
}

impl TensorField {
    /// A `float32` field from values.
    pub fn f32(name: &str, shape: &[usize], values: &[f32]) -> TensorField {
        TensorField {
            name: name.to_string(),
            dtype: Dtype::F32,
            shape: shape.iter().map(|&s| s as u64).collect(),
            data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }
    /// A `uint8` field of rank 1.
    pub fn u8(name: &str, values: &[u8]) -> TensorField {
        TensorField {
            name: name.to_string(),
            dtype: Dtype::U8,
            shape: vec![values.len() as u64],
            data: values.to_vec(),
        }
    }
    /// The number of elements.
    pub fn len(&self) -> usize {
        self.data.len() / self.dtype.size()
    }
    /// True if the field has no element.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    /// The elements of a `float32` field.
    pub fn f32_values(&self) -> Option<Vec<f32>> {
        (self.dtype == Dtype::F32).then(|| {
            self.data
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect()
        })
    }
    fn shape_text(&self) -> String {
        let s: Vec<String> = self.shape.iter().map(u64::to_string).collect();
        format!("[{}]", s.join(", "))
    }
}

/// A tensor file: its fields in file order.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct TensorFile {
    /// The fields, in the order of the file's header.
    pub fields: Vec<TensorField>,
}

impl TensorFile {
    /// The field called `name`.
    pub fn field(&self, name: &str) -> Option<&TensorField> {
        self.fields.iter().find(|f| f.name == name)
    }
}

/// True if `head` (a file's first bytes) starts with the tensor file's magic.
pub fn looks_like_tensor_file(head: &[u8]) -> bool {
    head.starts_with(MAGIC)
}

/// An RGL measured BSDF: a tensor file by its magic bytes. The `.bsdf` extension alone does
/// not settle it (Zemax tabular BSDF files use it too: [`crate::zemax`]), so `name` only
/// serves to say which — an RGL file must start with `tensor_file\0`.
pub fn is_rgl(name: &str, head: &[u8]) -> bool {
    let _ = name;
    looks_like_tensor_file(head)
}

/// The sample an RGL file's rows belong to: named after the file `name` (its stem; `rgl`
/// when that is empty), its description in the notes.
pub fn rgl_sample(name: &str, bsdf: &RglBsdf) -> crate::Sample {
    let stem = crate::merl::file_stem(name);
    let mut sample = crate::Sample::new(if stem.is_empty() { "rgl" } else { stem });
    let kind = match bsdf.bands {
        RglBands::Spectral { .. } => "spectral",
        RglBands::Rgb => "RGB channels labelled 700, 546.1, 435.8 nm",
    };
    sample.notes = Some(format!(
        "RGL measured BSDF ({kind}): {}",
        bsdf.description_text()
    ));
    sample
}

fn le_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}
fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}
fn le_u64(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

/// Reads a tensor file from memory. Errors say which field and what: a wrong magic or
/// version, a header or a field's data past the end of the file (truncated), an unknown
/// type, a size that overflows, a repeated field name.
pub fn read_tensor_file(bytes: &[u8], name: &str) -> Result<TensorFile, DataError> {
    let err = |m: String| DataError::new(m).in_file(name);
    let len = bytes.len();
    if len < PREAMBLE_BYTES {
        if !bytes.is_empty() && !MAGIC.starts_with(&bytes[..len.min(12)]) {
            return Err(err(
                "not a tensor file: it does not start with \"tensor_file\\0\"".into(),
            ));
        }
        return Err(err(format!(
            "tensor file truncated: the magic, version and field count take {PREAMBLE_BYTES} \
             bytes, the file has {len}"
        )));
    }
    if &bytes[..12] != MAGIC {
        return Err(err(
            "not a tensor file: it does not start with \"tensor_file\\0\"".into(),
        ));
    }
    if (bytes[12], bytes[13]) != VERSION {
        return Err(err(format!(
            "tensor file version {}.{} is not supported (only {}.{})",
            bytes[12], bytes[13], VERSION.0, VERSION.1
        ))
        .with_field("version"));
    }
    let n_fields = le_u32(bytes, 14) as usize;
    // The smallest field header: u16 name length, u16 rank, u8 type, u64 offset.
    const MIN_HEADER: usize = 2 + 2 + 1 + 8;
    if n_fields > (len - PREAMBLE_BYTES) / MIN_HEADER {
        return Err(err(format!(
            "tensor file truncated: the header announces {n_fields} fields, the file's {len} \
             bytes hold at most {}",
            (len - PREAMBLE_BYTES) / MIN_HEADER
        )));
    }
    let mut at = PREAMBLE_BYTES;
    let need = |at: usize, n: usize, what: &str, k: usize| -> Result<(), DataError> {
        if at.checked_add(n).is_none_or(|e| e > len) {
            Err(err(format!(
                "tensor file truncated in the header of field {} of {n_fields} ({what} at byte \
                 {at}; the file has {len} bytes)",
                k + 1
            )))
        } else {
            Ok(())
        }
    };
    struct Header {
        name: String,
        dtype: Dtype,
        shape: Vec<u64>,
        offset: u64,
        bytes: usize,
    }
    let mut headers: Vec<Header> = Vec::with_capacity(n_fields);
    for k in 0..n_fields {
        need(at, 2, "name length", k)?;
        let name_len = usize::from(le_u16(bytes, at));
        at += 2;
        need(at, name_len, "name", k)?;
        let fname = std::str::from_utf8(&bytes[at..at + name_len])
            .map_err(|_| {
                err(format!(
                    "field {} of {n_fields}: the name is not UTF-8",
                    k + 1
                ))
            })?
            .to_string();
        at += name_len;
        let ferr = |m: String| err(m).with_field(&fname);
        need(at, 2 + 1 + 8, "rank, type and offset", k)?;
        let ndim = usize::from(le_u16(bytes, at));
        let code = bytes[at + 2];
        let offset = le_u64(bytes, at + 3);
        at += 2 + 1 + 8;
        let dtype = Dtype::from_code(code)
            .ok_or_else(|| ferr(format!("unknown type code {code} (1–11: uint8 … float64)")))?;
        need(at, 8 * ndim, "shape", k)?;
        let shape: Vec<u64> = (0..ndim).map(|j| le_u64(bytes, at + 8 * j)).collect();
        at += 8 * ndim;
        let n_bytes = shape
            .iter()
            .try_fold(dtype.size() as u64, |acc, &s| acc.checked_mul(s))
            .and_then(|b| usize::try_from(b).ok())
            .ok_or_else(|| {
                ferr(format!(
                    "the shape {shape:?} overflows the addressable size"
                ))
            })?;
        if headers.iter().any(|h| h.name == fname) {
            return Err(ferr("the field name appears twice in the header".into()));
        }
        headers.push(Header {
            name: fname,
            dtype,
            shape,
            offset,
            bytes: n_bytes,
        });
    }
    let header_end = at;
    let mut fields = Vec::with_capacity(headers.len());
    for h in headers {
        let ferr = |m: String| err(m).with_field(&h.name);
        let start = usize::try_from(h.offset).map_err(|_| {
            ferr(format!(
                "data offset {} is past the end of the file ({len} bytes)",
                h.offset
            ))
        })?;
        if h.bytes > 0 && start < header_end {
            return Err(ferr(format!(
                "data offset {start} lies inside the header (which ends at byte {header_end})"
            )));
        }
        let end = start.checked_add(h.bytes).filter(|&e| e <= len).ok_or_else(|| {
            ferr(format!(
                "tensor file truncated: the data ({} × {} × {} bytes) runs from byte {start} to \
                 {}, past the file's end at {len}",
                h.shape.iter().map(u64::to_string).collect::<Vec<_>>().join(" × "),
                h.dtype.name(),
                h.dtype.size(),
                start as u128 + h.bytes as u128
            ))
        })?;
        fields.push(TensorField {
            name: h.name,
            dtype: h.dtype,
            shape: h.shape,
            data: bytes[start..end].to_vec(),
        });
    }
    Ok(TensorFile { fields })
}

/// Writes a tensor file: the header, then each field's data at the next multiple of 8
/// bytes (zero padding), in the order of `tf.fields`. An error if a field's data does not
/// match its shape, or a name or rank does not fit its `u16`.
pub fn write_tensor_file<W: Write>(tf: &TensorFile, mut w: W) -> Result<(), DataError> {
    let io = |e: std::io::Error| DataError::new(format!("write error: {e}"));
    let mut header_len = PREAMBLE_BYTES;
    for f in &tf.fields {
        let ferr = |m: String| DataError::new(m).with_field(&f.name);
        let n = f
            .shape
            .iter()
            .try_fold(f.dtype.size() as u64, |acc, &s| acc.checked_mul(s));
        if n != Some(f.data.len() as u64) {
            return Err(ferr(format!(
                "{} bytes of data for shape {} of {}",
                f.data.len(),
                f.shape_text(),
                f.dtype.name()
            )));
        }
        if f.name.len() > usize::from(u16::MAX) || f.shape.len() > usize::from(u16::MAX) {
            return Err(ferr("name or rank too long for the header".into()));
        }
        header_len += 2 + f.name.len() + 2 + 1 + 8 + 8 * f.shape.len();
    }
    let n_fields = u32::try_from(tf.fields.len())
        .map_err(|_| DataError::new("too many fields for a tensor file"))?;
    let align = |x: usize| x.div_ceil(8) * 8;
    let mut offsets = Vec::with_capacity(tf.fields.len());
    let mut pos = header_len;
    for f in &tf.fields {
        pos = align(pos);
        offsets.push(pos);
        pos += f.data.len();
    }
    let mut head = Vec::with_capacity(header_len);
    head.extend_from_slice(MAGIC);
    head.extend_from_slice(&[VERSION.0, VERSION.1]);
    head.extend_from_slice(&n_fields.to_le_bytes());
    for (f, &off) in tf.fields.iter().zip(&offsets) {
        head.extend_from_slice(&(f.name.len() as u16).to_le_bytes());
        head.extend_from_slice(f.name.as_bytes());
        head.extend_from_slice(&(f.shape.len() as u16).to_le_bytes());
        head.push(f.dtype.code());
        head.extend_from_slice(&(off as u64).to_le_bytes());
        for &s in &f.shape {
            head.extend_from_slice(&s.to_le_bytes());
        }
    }
    w.write_all(&head).map_err(io)?;
    let mut at = header_len;
    for (f, &off) in tf.fields.iter().zip(&offsets) {
        w.write_all(&vec![0u8; off - at]).map_err(io)?;
        w.write_all(&f.data).map_err(io)?;
        at = off + f.data.len();
    }
    w.flush().map_err(io)
}

/// What the tabulated values are per band.
#[derive(Debug, Clone, PartialEq)]
pub enum RglBands {
    /// A spectral file: `spectra` at `wavelengths`, nm (strictly increasing).
    Spectral {
        /// The wavelengths, nm.
        wavelengths_nm: Vec<f32>,
    },
    /// An RGB file: the `rgb` field, bands 0 (red), 1 (green), 2 (blue).
    Rgb,
}

/// A C-order `float32` array with its shape, as a field holds it.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// The sizes.
    pub shape: Vec<usize>,
    /// The values, last index fastest.
    pub values: Vec<f32>,
}

/// An RGL measured BSDF: the file's fields (validated) and the interpolants built from them.
#[derive(Debug, Clone, PartialEq)]
pub struct RglBsdf {
    /// `description`, as stored (usually UTF-8 text).
    pub description: Vec<u8>,
    /// `theta_i`, radians.
    pub theta_i_rad: Vec<f32>,
    /// `phi_i`, radians.
    pub phi_i_rad: Vec<f32>,
    /// `ndf` \[a, b\].
    pub ndf: Table,
    /// `sigma` \[c, d\].
    pub sigma: Table,
    /// `vndf` \[Nφ, Nθ, e, f\].
    pub vndf: Table,
    /// `luminance` \[Nφ, Nθ, s, s\] (used by Mitsuba's sampling only; kept, not evaluated).
    pub luminance: Table,
    /// `spectra` or `rgb` \[Nφ, Nθ, Nλ, s, s\].
    pub values: Table,
    /// Spectral or RGB.
    pub bands: RglBands,
    /// `jacobian[0]` (non-zero: the D / (4σ) factor applies).
    pub jacobian: u8,
    /// Any other field of the file, kept as it is (written back after the known ones).
    pub extra: Vec<TensorField>,
    eval: Interpolants,
}

#[derive(Debug, Clone, PartialEq)]
struct Interpolants {
    isotropic: bool,
    reduction: i32,
    ndf: Marginal,
    sigma: Marginal,
    vndf: Marginal,
    values: Marginal,
}

/// The fields `measured.cpp` reads, in the order [`RglBsdf::to_tensor_file`] writes them.
pub const RGL_FIELDS: [&str; 10] = [
    "description",
    "phi_i",
    "theta_i",
    "sigma",
    "ndf",
    "vndf",
    "luminance",
    "spectra",
    "wavelengths",
    "jacobian",
];

/// Reads an RGL measured BSDF from memory (see the module documentation for what is checked).
pub fn read_rgl(bytes: &[u8], name: &str) -> Result<RglBsdf, DataError> {
    let tf = read_tensor_file(bytes, name)?;
    RglBsdf::from_tensor_file(tf).map_err(|e| e.or_file(name))
}

/// Writes an RGL measured BSDF ([`RglBsdf::to_tensor_file`], [`write_tensor_file`]).
pub fn write_rgl<W: Write>(bsdf: &RglBsdf, w: W) -> Result<(), DataError> {
    write_tensor_file(&bsdf.to_tensor_file(), w)
}

fn take<'a>(tf: &'a TensorFile, name: &str) -> Result<&'a TensorField, DataError> {
    tf.field(name).ok_or_else(|| {
        let have: Vec<&str> = tf.fields.iter().map(|f| f.name.as_str()).collect();
        DataError::new(format!(
            "an RGL measured BSDF needs the field \"{name}\"; the file has: {}",
            if have.is_empty() {
                "no field".to_string()
            } else {
                have.join(", ")
            }
        ))
        .with_field(name)
    })
}

/// A `uint8` field of rank 1 (of length `len` if given).
fn take_u8<'a>(
    tf: &'a TensorFile,
    name: &str,
    len: Option<u64>,
) -> Result<&'a TensorField, DataError> {
    let f = take(tf, name)?;
    let ok = f.dtype == Dtype::U8 && f.shape.len() == 1 && len.is_none_or(|n| f.shape[0] == n);
    if !ok {
        let want = len.map_or("rank 1".to_string(), |n| format!("shape [{n}]"));
        return Err(DataError::new(format!(
            "expected uint8 of {want}, found {} of shape {}",
            f.dtype.name(),
            f.shape_text()
        ))
        .with_field(name));
    }
    Ok(f)
}

fn table(f: &TensorField, rank: usize) -> Result<Table, DataError> {
    let ferr = |m: String| DataError::new(m).with_field(&f.name);
    if f.dtype != Dtype::F32 || f.shape.len() != rank {
        return Err(ferr(format!(
            "expected float32 of rank {rank}, found {} of shape {}",
            f.dtype.name(),
            f.shape_text()
        )));
    }
    let values = f.f32_values().unwrap_or_default();
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(ferr(format!(
            "element {} is {} (every value must be finite)",
            index_text(&f.shape, i),
            values[i]
        )));
    }
    Ok(Table {
        shape: f.shape.iter().map(|&s| s as usize).collect(),
        values,
    })
}

fn index_text(shape: &[u64], mut i: usize) -> String {
    let mut idx = vec![0u64; shape.len()];
    for (k, &s) in shape.iter().enumerate().rev() {
        if s > 0 {
            idx[k] = i as u64 % s;
            i /= s as usize;
        }
    }
    let parts: Vec<String> = idx.iter().map(u64::to_string).collect();
    format!("[{}]", parts.join(", "))
}

fn check_min(f: &TensorField, t: &Table, strict: bool) -> Result<(), DataError> {
    let bad = t
        .values
        .iter()
        .position(|&v| if strict { v <= 0.0 } else { v < 0.0 });
    match bad {
        Some(i) => Err(DataError::new(format!(
            "element {} is {}; it must be {}",
            index_text(&f.shape, i),
            t.values[i],
            if strict { "> 0" } else { "≥ 0" }
        ))
        .with_field(&f.name)),
        None => Ok(()),
    }
}

fn nodes(f: &TensorField, t: &Table, range: (f64, f64), unit: &str) -> Result<Vec<f32>, DataError> {
    let ferr = |m: String| DataError::new(m).with_field(&f.name);
    if t.values.is_empty() {
        return Err(ferr("needs at least one node".into()));
    }
    for (k, &v) in t.values.iter().enumerate() {
        let x = f64::from(v);
        if !(range.0..=range.1).contains(&x) {
            return Err(ferr(format!(
                "node {k} is {v} {unit}, outside [{}, {}]",
                range.0, range.1
            )));
        }
        if k > 0 && v <= t.values[k - 1] {
            return Err(ferr(format!(
                "nodes must increase strictly; node {k} ({v}) follows {}",
                t.values[k - 1]
            )));
        }
    }
    Ok(t.values.clone())
}

impl RglBsdf {
    /// Checks the fields of a tensor file as an RGL measured BSDF and builds its
    /// interpolants. Errors name the field.
    pub fn from_tensor_file(tf: TensorFile) -> Result<RglBsdf, DataError> {
        let description = take_u8(&tf, "description", None)?;
        let jacobian = take_u8(&tf, "jacobian", Some(1))?;
        let f_theta = take(&tf, "theta_i")?;
        let f_phi = take(&tf, "phi_i")?;
        // π and π/2 as the file's f32 round them (both a little above the f64 values).
        let pi32 = f64::from(std::f32::consts::PI);
        let half_pi32 = f64::from(std::f32::consts::FRAC_PI_2);
        let theta_i = nodes(f_theta, &table(f_theta, 1)?, (0.0, half_pi32), "rad")?;
        let phi_i = nodes(f_phi, &table(f_phi, 1)?, (-pi32, pi32), "rad")?;
        let (n_phi, n_theta) = (phi_i.len(), theta_i.len());
        let (bands, f_values) = match tf.field("wavelengths") {
            Some(w) => {
                let wl = nodes(w, &table(w, 1)?, (f64::MIN_POSITIVE, f64::MAX), "nm")?;
                (
                    RglBands::Spectral { wavelengths_nm: wl },
                    take(&tf, "spectra")?,
                )
            }
            None => {
                let rgb = tf.field("rgb").ok_or_else(|| {
                    DataError::new(
                        "an RGL measured BSDF needs \"spectra\" with \"wavelengths\" (spectral) \
                         or \"rgb\"; the file has neither \"wavelengths\" nor \"rgb\"",
                    )
                    .with_field("wavelengths")
                })?;
                (RglBands::Rgb, rgb)
            }
        };
        let n_bands = match &bands {
            RglBands::Spectral { wavelengths_nm } => wavelengths_nm.len(),
            RglBands::Rgb => 3,
        };
        let f_ndf = take(&tf, "ndf")?;
        let f_sigma = take(&tf, "sigma")?;
        let f_vndf = take(&tf, "vndf")?;
        let f_lum = take(&tf, "luminance")?;
        let ndf = table(f_ndf, 2)?;
        let sigma = table(f_sigma, 2)?;
        let vndf = table(f_vndf, 4)?;
        let luminance = table(f_lum, 4)?;
        let values = table(f_values, 5)?;
        let shape_err = |f: &TensorField, want: String| {
            DataError::new(format!("shape {} does not fit: {want}", f.shape_text()))
                .with_field(&f.name)
        };
        let inc = format!("Nφ = {n_phi} (phi_i), Nθ = {n_theta} (theta_i)");
        if vndf.shape[..2] != [n_phi, n_theta] {
            return Err(shape_err(
                f_vndf,
                format!("expected [Nφ, Nθ, ·, ·] with {inc}"),
            ));
        }
        let s = values.shape[3];
        if values.shape[..3] != [n_phi, n_theta, n_bands] || values.shape[4] != s {
            return Err(shape_err(
                f_values,
                format!("expected [Nφ, Nθ, {n_bands}, s, s] with {inc}"),
            ));
        }
        if luminance.shape != [n_phi, n_theta, s, s] {
            return Err(shape_err(
                f_lum,
                format!(
                    "expected [Nφ, Nθ, s, s] = [{n_phi}, {n_theta}, {s}, {s}] ({inc}, s from {})",
                    f_values.name
                ),
            ));
        }
        for (f, t) in [
            (f_ndf, &ndf.shape[..]),
            (f_sigma, &sigma.shape[..]),
            (f_vndf, &vndf.shape[2..]),
            (f_values, &values.shape[3..]),
        ] {
            if t.iter().any(|&n| n < 2) {
                return Err(shape_err(
                    f,
                    "a 2-D table needs at least 2 × 2 nodes (Mitsuba's Distribution2D)".into(),
                ));
            }
        }
        check_min(f_ndf, &ndf, false)?;
        check_min(f_sigma, &sigma, true)?;
        check_min(f_vndf, &vndf, false)?;
        let isotropic = n_phi <= 2;
        let reduction = if isotropic {
            0
        } else {
            // In f32, as Mitsuba: rint(2π / (φ_last − φ_first)).
            let span = phi_i[n_phi - 1] - phi_i[0];
            let r = f64::from((2.0 * std::f32::consts::PI / span).round_ties_even());
            if ![1.0, 2.0, 4.0].contains(&r) {
                return Err(DataError::new(format!(
                    "the φi nodes span {span} rad: 2π / span rounds to {r}, not 1, 2 or 4 \
                     (the symmetries Mitsuba's measured BSDF knows)"
                ))
                .with_field("phi_i"));
            }
            r as i32
        };
        let wide = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
        let inc_params = vec![wide(&phi_i), wide(&theta_i)];
        let vndf_m = Marginal::new(&vndf.values, &vndf.shape[2..], inc_params.clone(), true);
        if let Some(k) = vndf_m.empty_slice() {
            return Err(DataError::new(format!(
                "the slice at φi node {}, θi node {} integrates to 0 (a VNDF must have mass)",
                k / n_theta,
                k % n_theta
            ))
            .with_field("vndf"));
        }
        let band_nodes = match &bands {
            RglBands::Spectral { wavelengths_nm } => wide(wavelengths_nm),
            RglBands::Rgb => vec![0.0, 1.0, 2.0],
        };
        let mut value_params = inc_params;
        value_params.push(band_nodes);
        let eval = Interpolants {
            isotropic,
            reduction,
            ndf: Marginal::new(&ndf.values, &ndf.shape, Vec::new(), false),
            sigma: Marginal::new(&sigma.values, &sigma.shape, Vec::new(), false),
            vndf: vndf_m,
            values: Marginal::new(&values.values, &values.shape[3..], value_params, false),
        };
        let known = |n: &str| RGL_FIELDS.contains(&n) || n == "rgb";
        let extra = tf
            .fields
            .iter()
            .filter(|f| !known(&f.name) || (f.name == "rgb" && bands != RglBands::Rgb))
            .filter(|f| !(f.name == "spectra" && bands == RglBands::Rgb))
            .cloned()
            .collect();
        Ok(RglBsdf {
            description: description.data.clone(),
            theta_i_rad: theta_i,
            phi_i_rad: phi_i,
            ndf,
            sigma,
            vndf,
            luminance,
            values,
            bands,
            jacobian: jacobian.data[0],
            extra,
            eval,
        })
    }

    /// The tensor file of this BSDF: the known fields in the order of [`RGL_FIELDS`]
    /// (`rgb` in the place of `spectra` and no `wavelengths` for an RGB file), then
    /// [`RglBsdf::extra`].
    pub fn to_tensor_file(&self) -> TensorFile {
        let t = |name: &str, t: &Table| TensorField::f32(name, &t.shape, &t.values);
        let mut fields = vec![
            TensorField::u8("description", &self.description),
            TensorField::f32("phi_i", &[self.phi_i_rad.len()], &self.phi_i_rad),
            TensorField::f32("theta_i", &[self.theta_i_rad.len()], &self.theta_i_rad),
            t("sigma", &self.sigma),
            t("ndf", &self.ndf),
            t("vndf", &self.vndf),
            t("luminance", &self.luminance),
        ];
        match &self.bands {
            RglBands::Spectral { wavelengths_nm } => {
                fields.push(t("spectra", &self.values));
                fields.push(TensorField::f32(
                    "wavelengths",
                    &[wavelengths_nm.len()],
                    wavelengths_nm,
                ));
            }
            RglBands::Rgb => fields.push(t("rgb", &self.values)),
        }
        fields.push(TensorField::u8("jacobian", &[self.jacobian]));
        fields.extend(self.extra.iter().cloned());
        TensorFile { fields }
    }

    /// The description as text (invalid UTF-8 replaced).
    pub fn description_text(&self) -> String {
        String::from_utf8_lossy(&self.description).into_owned()
    }

    /// True if the file is isotropic (Nφ ≤ 2: the half vector's azimuth relative to ωi's).
    pub fn is_isotropic(&self) -> bool {
        self.eval.isotropic
    }

    /// The file's wavelengths, nm (`None` for an RGB file).
    pub fn wavelengths_nm(&self) -> Option<Vec<f64>> {
        match &self.bands {
            RglBands::Spectral { wavelengths_nm } => {
                Some(wavelengths_nm.iter().map(|&x| f64::from(x)).collect())
            }
            RglBands::Rgb => None,
        }
    }

    /// The file's θi nodes, degrees.
    pub fn theta_i_deg(&self) -> Vec<f64> {
        self.theta_i_rad
            .iter()
            .map(|&t| f64::from(t).to_degrees())
            .collect()
    }

    /// f_r (sr⁻¹, without the cosine) of a spectral file for light from `wi` seen from `wo`
    /// (unit vectors in the local frame, z the normal, both pointing away from the surface)
    /// at `lambda_nm`, as Mitsuba's `measured` BSDF evaluates it, divided by cos θo (module
    /// documentation). `None` for an RGB file, λ outside the file's wavelengths, a direction
    /// at or below the horizon, or a vector that is not finite or is zero.
    pub fn eval(&self, wi: [f64; 3], wo: [f64; 3], lambda_nm: f64) -> Option<f64> {
        let RglBands::Spectral { wavelengths_nm } = &self.bands else {
            return None;
        };
        let (lo, hi) = (wavelengths_nm[0], wavelengths_nm[wavelengths_nm.len() - 1]);
        if !(f64::from(lo)..=f64::from(hi)).contains(&lambda_nm) {
            return None;
        }
        self.eval_band(wi, wo, lambda_nm)
    }

    /// f_r (sr⁻¹) of an RGB file's `channel` (0 red, 1 green, 2 blue), as [`RglBsdf::eval`];
    /// `None` for a spectral file or another channel.
    pub fn eval_rgb(&self, wi: [f64; 3], wo: [f64; 3], channel: usize) -> Option<f64> {
        if self.bands != RglBands::Rgb || channel > 2 {
            return None;
        }
        self.eval_band(wi, wo, channel as f64)
    }

    /// f_r (sr⁻¹) for light from (θi, φi) seen from (θr, φr), degrees, at λ (nm) of a
    /// spectral file ([`RglBsdf::eval`] of the directions (sin θ cos φ, sin θ sin φ, cos θ)).
    pub fn eval_deg(
        &self,
        theta_i_deg: f64,
        phi_i_deg: f64,
        theta_r_deg: f64,
        phi_r_deg: f64,
        lambda_nm: f64,
    ) -> Option<f64> {
        self.eval(
            unit_deg(theta_i_deg, phi_i_deg),
            unit_deg(theta_r_deg, phi_r_deg),
            lambda_nm,
        )
    }

    /// `Measured::eval` (measured.cpp) divided by cos θo, at the band parameter `band`
    /// (λ in nm, or the RGB channel index).
    fn eval_band(&self, wi: [f64; 3], wo: [f64; 3], band: f64) -> Option<f64> {
        let mut wi = normalize(wi)?;
        let mut wo = normalize(wo)?;
        if wi[2] <= 0.0 || wo[2] <= 0.0 {
            return None;
        }
        let cos_o = wo[2];
        let ev = &self.eval;
        if ev.reduction >= 2 {
            // mulsign_neg(x, s): x with its sign flipped unless s's sign bit is set, i.e.
            // the pair is mirrored so that ωi lands on y ≤ 0 (and x ≤ 0 for r = 4).
            let sy = wi[1];
            let sx = if ev.reduction == 4 { wi[0] } else { sy };
            let flip = |x: f64, s: f64| if s.is_sign_negative() { x } else { -x };
            wi[0] = flip(wi[0], sx);
            wi[1] = flip(wi[1], sy);
            wo[0] = flip(wo[0], sx);
            wo[1] = flip(wo[1], sy);
        }
        let m = normalize([wi[0] + wo[0], wi[1] + wo[1], wi[2] + wo[2]])?;
        let theta_i = elevation(wi);
        let phi_i = wi[1].atan2(wi[0]);
        let theta_m = elevation(m);
        let phi_m = m[1].atan2(m[0]);
        let u_wi = [theta_to_u(theta_i), phi_to_u(phi_i)];
        let mut u_m = [
            theta_to_u(theta_m),
            phi_to_u(if ev.isotropic { phi_m - phi_i } else { phi_m }),
        ];
        u_m[1] -= u_m[1].floor();
        let params = [phi_i, theta_i];
        let sample = ev.vndf.invert(u_m, &params);
        let mut value = ev.values.eval(sample, &[phi_i, theta_i, band]);
        if self.jacobian != 0 {
            value *= ev.ndf.eval(u_m, &[]) / (4.0 * ev.sigma.eval(u_wi, &[]));
        }
        Some(value / cos_o)
    }
}

fn unit_deg(theta_deg: f64, phi_deg: f64) -> [f64; 3] {
    let (st, ct) = theta_deg.to_radians().sin_cos();
    let (sp, cp) = phi_deg.to_radians().sin_cos();
    [st * cp, st * sp, ct]
}

fn normalize(v: [f64; 3]) -> Option<[f64; 3]> {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (n.is_finite() && n > 0.0).then(|| [v[0] / n, v[1] / n, v[2] / n])
}

/// measured.cpp's `elevation`: θ = 2 asin(|ω − ẑ| / 2), acos(ωz) without its loss of
/// precision near the pole.
fn elevation(d: [f64; 3]) -> f64 {
    let dist = (d[0] * d[0] + d[1] * d[1] + (d[2] - 1.0) * (d[2] - 1.0)).sqrt();
    2.0 * (0.5 * dist).clamp(-1.0, 1.0).asin()
}

/// measured.cpp's `theta2u`: u = √(θ / (π/2)) (dense near the pole; Dupuy & Jakob 2018).
fn theta_to_u(theta_rad: f64) -> f64 {
    (theta_rad * (2.0 / PI)).sqrt()
}

/// measured.cpp's `phi2u`: u = (φ + π) / (2π).
fn phi_to_u(phi_rad: f64) -> f64 {
    (phi_rad + PI) / (2.0 * PI)
}

fn lerp(a: f64, b: f64, t: f64) -> f64 {
    a + (b - a) * t
}

/// distr_2d.h's `Marginal2D<Float, D, true>` (continuous), in `f64`: a w × h bilinear
/// interpolant on the unit square (x along the w columns, the last index of the array), one
/// slice per combination of D parameter nodes (the first parameter varies slowest),
/// interpolated linearly between slices; with `warp`, also the normalized density and its
/// marginal (rows) and conditional (columns) CDFs that `invert` uses.
#[derive(Debug, Clone, PartialEq)]
struct Marginal {
    w: usize,
    h: usize,
    params: Vec<Vec<f64>>,
    /// Slice stride of each parameter (0 for a parameter with one node).
    strides: Vec<usize>,
    data: Vec<f64>,
    /// Per slice h − 1 values.
    marg: Vec<f64>,
    /// Per slice h × (w − 1) values.
    cond: Vec<f64>,
    /// Per slice, the integral before normalization (0 flags an empty slice).
    mass: Vec<f64>,
}

/// The slice offset of a parameter query and the 2^D corners (slice delta, weight).
struct Weights {
    offset: usize,
    corners: Vec<(usize, f64)>,
}

impl Marginal {
    /// `shape` is (h, w): rows then columns.
    fn new(values: &[f32], shape: &[usize], params: Vec<Vec<f64>>, warp: bool) -> Marginal {
        let (h, w) = (shape[0], shape[1]);
        let mut strides = vec![0; params.len()];
        let mut slices = 1;
        for d in (0..params.len()).rev() {
            strides[d] = if params[d].len() > 1 { slices } else { 0 };
            slices *= params[d].len();
        }
        let n = w * h;
        let mut data: Vec<f64> = values.iter().map(|&v| f64::from(v)).collect();
        let (mut marg, mut cond, mut mass) = (Vec::new(), Vec::new(), Vec::new());
        if warp {
            // The constructor's Continuous branch: trapezoids along each row (scale_x =
            // 1/(2(w−1))), then along the column of row integrals (scale_y = 1/(2(h−1))).
            let sx = 0.5 / (w - 1) as f64;
            let sy = 0.5 / (h - 1) as f64;
            marg.reserve(slices * (h - 1));
            cond.reserve(slices * h * (w - 1));
            for s in 0..slices {
                let d = &mut data[s * n..(s + 1) * n];
                let c0 = cond.len();
                let m0 = marg.len();
                let mut row_sum = vec![0.0; h];
                for (y, sum) in row_sum.iter_mut().enumerate() {
                    let mut acc = 0.0;
                    for x in 0..w - 1 {
                        acc += sx * (d[y * w + x] + d[y * w + x + 1]);
                        cond.push(acc);
                    }
                    *sum = acc;
                }
                let mut acc = 0.0;
                for y in 0..h - 1 {
                    acc += sy * (row_sum[y] + row_sum[y + 1]);
                    marg.push(acc);
                }
                mass.push(acc);
                let norm = if acc > 0.0 { 1.0 / acc } else { 0.0 };
                cond[c0..].iter_mut().for_each(|v| *v *= norm);
                marg[m0..].iter_mut().for_each(|v| *v *= norm);
                d.iter_mut().for_each(|v| *v *= norm);
            }
        }
        Marginal {
            w,
            h,
            params,
            strides,
            data,
            marg,
            cond,
            mass,
        }
    }

    fn empty_slice(&self) -> Option<usize> {
        self.mass.iter().position(|&m| m.is_nan() || m <= 0.0)
    }

    /// `interpolate_weights`: per parameter the interval `math::find_interval` gives (the
    /// last node below the query, within [0, N − 2]) and the weight clamped to [0, 1].
    fn weights(&self, param: &[f64]) -> Weights {
        let mut offset = 0;
        let mut per_dim = Vec::with_capacity(self.params.len());
        for (d, nodes) in self.params.iter().enumerate() {
            if nodes.len() == 1 {
                per_dim.push((1.0, 0.0));
                continue;
            }
            let x = param[d];
            let first_not_below = (1..nodes.len() - 1)
                .find(|&k| nodes[k] >= x)
                .unwrap_or(nodes.len() - 1);
            let i = first_not_below - 1;
            let w1 = ((x - nodes[i]) / (nodes[i + 1] - nodes[i])).clamp(0.0, 1.0);
            per_dim.push((1.0 - w1, w1));
            offset += self.strides[d] * i;
        }
        let dims = self.params.len();
        let corners = (0..1usize << dims)
            .map(|mask| {
                (0..dims).fold((0, 1.0), |(delta, w), d| {
                    if mask >> d & 1 == 1 {
                        (delta + self.strides[d], w * per_dim[d].1)
                    } else {
                        (delta, w * per_dim[d].0)
                    }
                })
            })
            .collect();
        Weights { offset, corners }
    }

    /// `lookup`: entry `i` of a per-slice table (`per_slice` entries a slice), interpolated
    /// between the parameter slices.
    fn lookup(table: &[f64], per_slice: usize, w: &Weights, i: usize) -> f64 {
        w.corners
            .iter()
            .map(|&(delta, c)| c * table[(w.offset + delta) * per_slice + i])
            .sum()
    }

    /// The patch of a point of the unit square: column, row and the position inside it.
    fn patch(&self, pos: [f64; 2]) -> (usize, usize, f64, f64) {
        let x = pos[0].clamp(0.0, 1.0) * (self.w - 1) as f64;
        let y = pos[1].clamp(0.0, 1.0) * (self.h - 1) as f64;
        let cx = (x as usize).min(self.w - 2);
        let cy = (y as usize).min(self.h - 2);
        (cx, cy, x - cx as f64, y - cy as f64)
    }

    /// `eval`: the bilinear interpolant at `pos` (`square_to_bilinear_pdf`).
    fn eval(&self, pos: [f64; 2], param: &[f64]) -> f64 {
        let wt = self.weights(param);
        let (cx, cy, fx, fy) = self.patch(pos);
        let n = self.w * self.h;
        let i = cy * self.w + cx;
        let v = |k: usize| Self::lookup(&self.data, n, &wt, i + k);
        let (v00, v10, v01, v11) = (v(0), v(1), v(self.w), v(self.w + 1));
        lerp(lerp(v00, v10, fx), lerp(v01, v11, fx), fy)
    }

    /// `invert_continuous` of a normalized warp: the point of the unit square that the
    /// sampling maps onto `pos`.
    fn invert(&self, pos: [f64; 2], param: &[f64]) -> [f64; 2] {
        let wt = self.weights(param);
        let (w, h) = (self.w, self.h);
        let n_data = w * h;
        let n_cond = h * (w - 1);
        let n_marg = h - 1;
        let (cx, cy, mut sx, mut sy) = self.patch(pos);
        let i = cy * w + cx;
        let v = |k: usize| Self::lookup(&self.data, n_data, &wt, i + k);
        let (v00, v10, v01, v11) = (v(0), v(1), v(w), v(w + 1));
        let c0 = lerp(v00, v01, sy);
        let c1 = lerp(v10, v11, sy);
        // invert_segment: the integral of the linear density c0 → c1 over [0, x] of a patch.
        let patch_w = 1.0 / (w - 1) as f64;
        let patch_h = 1.0 / (h - 1) as f64;
        sx = sx * lerp(c0, c1, 0.5 * sx) * patch_w;
        let oc = cy * (w - 1);
        let cond = |k: usize| Self::lookup(&self.cond, n_cond, &wt, oc + k);
        if cx > 0 {
            sx += lerp(cond(cx - 1), cond(w - 1 + cx - 1), sy);
        }
        let r0 = cond(w - 2);
        let r1 = cond(2 * (w - 1) - 1);
        sx /= lerp(r0, r1, sy);
        sy = sy * lerp(r0, r1, 0.5 * sy) * patch_h;
        if cy > 0 {
            sy += Self::lookup(&self.marg, n_marg, &wt, cy - 1);
        }
        [sx, sy]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn dtype_codes_are_mitsubas() {
        assert_eq!(Dtype::from_code(1), Some(Dtype::U8));
        assert_eq!(Dtype::from_code(10), Some(Dtype::F32));
        assert_eq!(Dtype::from_code(11), Some(Dtype::F64));
        assert_eq!(Dtype::from_code(0), None);
        assert_eq!(Dtype::from_code(12), None);
        for d in Dtype::ALL {
            assert_eq!(Dtype::from_code(d.code()), Some(d));
        }
    }

    #[test]
    fn the_u_mappings_by_hand() {
        // θ = π/8: u = √(1/4) = 1/2; θ = π/2: u = 1. φ = 0: u = 1/2; φ = −π: 0.
        assert!((theta_to_u(PI / 8.0) - 0.5).abs() < 1e-15);
        assert!((theta_to_u(FRAC_PI_2) - 1.0).abs() < 1e-15);
        assert_eq!(phi_to_u(0.0), 0.5);
        assert_eq!(phi_to_u(-PI), 0.0);
        // The elevation of (sin 0.3, 0, cos 0.3) is 0.3.
        assert!((elevation([0.3f64.sin(), 0.0, 0.3f64.cos()]) - 0.3).abs() < 1e-15);
    }

    #[test]
    fn a_constant_warp_inverts_to_the_identity() {
        // A uniform density: its CDFs are linear, so inverting gives the point itself.
        let m = Marginal::new(&[2.0; 12], &[3, 4], Vec::new(), true);
        for p in [[0.1, 0.7], [0.5, 0.5], [0.9, 0.05], [0.0, 1.0]] {
            let q = m.invert(p, &[]);
            assert!(
                (q[0] - p[0]).abs() < 1e-14 && (q[1] - p[1]).abs() < 1e-14,
                "{p:?} {q:?}"
            );
        }
        // The density normalized to integrate to 1 on the unit square.
        assert!((m.eval([0.3, 0.3], &[]) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn a_linear_density_inverts_to_its_cdf() {
        // Density ∝ 1 + x on [0, 1] (two columns: 1 and 2), constant in y: the marginal in
        // x is (x + x²/2) / 1.5.
        let m = Marginal::new(&[1.0, 2.0, 1.0, 2.0], &[2, 2], Vec::new(), true);
        for x in [0.0, 0.25, 0.6, 1.0] {
            let q = m.invert([x, 0.4], &[]);
            assert!((q[0] - (x + x * x / 2.0) / 1.5).abs() < 1e-14, "{x} {q:?}");
            assert!((q[1] - 0.4).abs() < 1e-14);
        }
    }

    #[test]
    fn parameter_weights_follow_find_interval_and_clamp() {
        let m = Marginal::new(&[0.0; 12], &[2, 2], vec![vec![0.0, 1.0, 3.0]], false);
        let w = m.weights(&[2.0]);
        assert_eq!(w.offset, 1);
        assert_eq!(w.corners, vec![(0, 0.5), (1, 0.5)]);
        // Below the first node: the first slice; above the last: the last.
        assert_eq!(m.weights(&[-5.0]).corners, vec![(0, 1.0), (1, 0.0)]);
        let hi = m.weights(&[9.0]);
        assert_eq!((hi.offset, hi.corners[1]), (1, (1, 1.0)));
    }
}
