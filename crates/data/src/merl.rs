//! The MERL isotropic BRDF database's `.binary` files, read and written, and the grid they hold.
//!
//! Sources:
//! - W. Matusik, H. Pfister, M. Brand, L. McMillan, "A Data-Driven Reflectance Model",
//!   ACM Transactions on Graphics 22(3), 759–769 (2003) — the MERL BRDF database;
//! - the database's reference reader `BRDFRead.cpp` (© 2005 Mitsubishi Electric Research
//!   Laboratories, distributed with the database; functions `read_brdf`,
//!   `std_coords_to_half_diff_coords`, `theta_half_index`, `theta_diff_index`,
//!   `phi_diff_index`, `lookup_brdf_val`), whose layout, index arithmetic and scale factors
//!   this module follows exactly;
//! - S. Rusinkiewicz, "A New Change of Variables for Efficient BRDF Representation",
//!   Eurographics Workshop on Rendering (1998) — the half/difference angles.
//!
//! # Layout (as `read_brdf` reads it)
//!
//! Three little-endian `int32` dimensions, (90, 90, 180) = (θh, θd, φd), then
//! 3 × 90 · 90 · 180 little-endian `float64`: the red channel's 1 458 000 cells, then green,
//! then blue. Cell (ih, id, ip) of a channel is at `ip + 180 · (id + 90 · ih)`.
//! A file is 12 + 34 992 000 = 34 992 012 bytes.
//!
//! # Index arithmetic (as the reference's `*_index` functions)
//!
//! - θh ∈ [0, π/2] is non-linear: `ih = trunc(sqrt(θh / (π/2) · 90 · 90))`, clamped to
//!   [0, 89], so cell ih starts at θh = (ih / 90)² · π/2 (dense near the specular peak);
//! - θd ∈ [0, π/2] is linear: `id = trunc(θd / (π/2) · 90)`, clamped to [0, 89];
//! - φd is folded to [0, π) by reciprocity (the BRDF is unchanged under φd → φd + π):
//!   `φd < 0 → φd + π`, then `ip = trunc(φd / π · 180)`, clamped to [0, 179].
//!
//! φh is ignored (isotropy). The stored value times the channel's scale
//! ([`MERL_SCALE`]: red 1/1500, green 1.15/1500, blue 1.66/1500) is the BRDF in sr⁻¹;
//! a negative stored value marks a cell that was not measured (below the horizon).
//!
//! # Node directions
//!
//! A cell's node is its lower edge: θh = (ih / 90)² · π/2, θd = id · π/180,
//! φd = ip · π/180 — the angles the reference's index functions map onto that cell's
//! index (the convention of the published MERL tools that enumerate the grid's angles).
//! [`MerlGrid::from_fn`] fills a grid from a function at the nodes, and
//! [`MerlGrid::eval_linear`] interpolates between nodes.

use crate::error::DataError;
use std::f64::consts::{FRAC_PI_2, PI};
use std::io::{Read, Write};

/// Number of θh cells.
pub const THETA_H_RES: usize = 90;
/// Number of θd cells.
pub const THETA_D_RES: usize = 90;
/// Number of stored φd cells (φd over [0, π) by reciprocity; the reference's
/// `BRDF_SAMPLING_RES_PHI_D / 2`).
pub const PHI_D_RES: usize = 180;
/// Cells of one channel: 90 · 90 · 180 = 1 458 000.
pub const CELLS: usize = THETA_H_RES * THETA_D_RES * PHI_D_RES;
/// Size of a MERL file: 12 header bytes plus 3 channels of `CELLS` doubles.
pub const FILE_BYTES: usize = 12 + 3 * CELLS * 8;
/// The reference's per-channel scale factors (`RED_SCALE`, `GREEN_SCALE`, `BLUE_SCALE`):
/// BRDF in sr⁻¹ = stored value × scale.
pub const MERL_SCALE: [f64; 3] = [1.0 / 1500.0, 1.15 / 1500.0, 1.66 / 1500.0];
/// Channel names.
pub const CHANNEL_NAMES: [&str; 3] = ["red", "green", "blue"];
/// The wavelength label each channel gets when it becomes dataset rows, nm: the CIE 1931
/// RGB primaries (700.0, 546.1, 435.8 nm). MERL's channels are camera RGB, not spectral
/// bands: these are labels that keep the channels apart and in their spectral order,
/// not measured wavelengths (docs/formats.md).
pub const CHANNEL_LABEL_NM: [f64; 3] = [700.0, 546.1, 435.8];

/// Rusinkiewicz's half/difference angles, radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfDiff {
    /// Zenith of the half vector.
    pub theta_h_rad: f64,
    /// Azimuth of the half vector (ignored by isotropic data).
    pub phi_h_rad: f64,
    /// Zenith of the incident direction in the half vector's frame.
    pub theta_d_rad: f64,
    /// Azimuth of the incident direction in the half vector's frame, (−π, π].
    pub phi_d_rad: f64,
}

type V3 = [f64; 3];

fn unit(theta_rad: f64, phi_rad: f64) -> V3 {
    let (st, ct) = theta_rad.sin_cos();
    let (sp, cp) = phi_rad.sin_cos();
    [st * cp, st * sp, ct]
}

fn normalized(v: V3) -> Option<V3> {
    let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (len > 1e-300).then(|| [v[0] / len, v[1] / len, v[2] / len])
}

/// Rotation of `v` by `angle` about the unit `axis` (Rodrigues' formula, as the
/// reference's `rotate_vector`): v cos a + k (k·v)(1 − cos a) + (k × v) sin a.
fn rotate(v: V3, axis: V3, angle_rad: f64) -> V3 {
    let (s, c) = angle_rad.sin_cos();
    let kv = (axis[0] * v[0] + axis[1] * v[1] + axis[2] * v[2]) * (1.0 - c);
    let cross = [
        axis[1] * v[2] - axis[2] * v[1],
        axis[2] * v[0] - axis[0] * v[2],
        axis[0] * v[1] - axis[1] * v[0],
    ];
    [0, 1, 2].map(|k| v[k] * c + axis[k] * kv + cross[k] * s)
}

const NORMAL: V3 = [0.0, 0.0, 1.0];
const BINORMAL: V3 = [0.0, 1.0, 0.0];

/// Standard angles (radians; "in" is the light's direction, "out" the viewer's, both
/// pointing away from the surface) to half/difference angles, as the reference's
/// `std_coords_to_half_diff_coords`: h = normalize(ωi + ωo), θh = acos hz,
/// φh = atan2(hy, hx), d = R_y(−θh) R_z(−φh) ωi, θd = acos dz, φd = atan2(dy, dx).
/// `None` when ωi + ωo vanishes (opposite directions: no half vector).
pub fn std_to_half_diff(
    theta_in_rad: f64,
    phi_in_rad: f64,
    theta_out_rad: f64,
    phi_out_rad: f64,
) -> Option<HalfDiff> {
    let wi = unit(theta_in_rad, phi_in_rad);
    let wo = unit(theta_out_rad, phi_out_rad);
    let h = normalized([0, 1, 2].map(|k| (wi[k] + wo[k]) / 2.0))?;
    let theta_h = h[2].clamp(-1.0, 1.0).acos();
    let phi_h = h[1].atan2(h[0]);
    let t = rotate(wi, NORMAL, -phi_h);
    let d = rotate(t, BINORMAL, -theta_h);
    Some(HalfDiff {
        theta_h_rad: theta_h,
        phi_h_rad: phi_h,
        theta_d_rad: d[2].clamp(-1.0, 1.0).acos(),
        phi_d_rad: d[1].atan2(d[0]),
    })
}

/// Half/difference angles to the two directions (unit vectors; "in", "out"): the inverse
/// of [`std_to_half_diff`], ωi = R_z(φh) R_y(θh) d with d = (sin θd cos φd, sin θd sin φd,
/// cos θd), ωo its mirror about h: R_z(φh) R_y(θh) (−dx, −dy, dz).
pub fn half_diff_to_vectors(hd: &HalfDiff) -> (V3, V3) {
    let d = unit(hd.theta_d_rad, hd.phi_d_rad);
    let back = |v: V3| rotate(rotate(v, BINORMAL, hd.theta_h_rad), NORMAL, hd.phi_h_rad);
    (back(d), back([-d[0], -d[1], d[2]]))
}

/// The reference's `theta_half_index`: θh (radians) → ih in [0, 89], non-linear.
pub fn theta_half_index(theta_h_rad: f64) -> usize {
    if theta_h_rad.is_nan() || theta_h_rad <= 0.0 {
        return 0;
    }
    let deg = theta_h_rad / FRAC_PI_2 * THETA_H_RES as f64;
    let i = (deg * THETA_H_RES as f64).sqrt() as usize;
    i.min(THETA_H_RES - 1)
}

/// The reference's `theta_diff_index`: θd (radians) → id in [0, 89].
pub fn theta_diff_index(theta_d_rad: f64) -> usize {
    let t = theta_d_rad / FRAC_PI_2 * THETA_D_RES as f64;
    if t.is_nan() || t <= 0.0 {
        return 0;
    }
    (t as usize).min(THETA_D_RES - 1)
}

/// The reference's `phi_diff_index`: φd (radians, (−π, π]) → ip in [0, 179], folded by
/// reciprocity (φd < 0 → φd + π).
pub fn phi_diff_index(phi_d_rad: f64) -> usize {
    let p = if phi_d_rad < 0.0 {
        phi_d_rad + PI
    } else {
        phi_d_rad
    };
    let t = p / PI * PHI_D_RES as f64;
    if t.is_nan() || t <= 0.0 {
        return 0;
    }
    (t as usize).min(PHI_D_RES - 1)
}

/// The flat index of cell (ih, id, ip) within a channel.
pub fn cell_index(ih: usize, id: usize, ip: usize) -> usize {
    ip + PHI_D_RES * (id + THETA_D_RES * ih)
}

/// The node (lower edge) angles of cell (ih, id, ip), with φh = 0.
pub fn node_half_diff(ih: usize, id: usize, ip: usize) -> HalfDiff {
    let u = ih as f64 / THETA_H_RES as f64;
    HalfDiff {
        theta_h_rad: u * u * FRAC_PI_2,
        phi_h_rad: 0.0,
        theta_d_rad: id as f64 / THETA_D_RES as f64 * FRAC_PI_2,
        phi_d_rad: ip as f64 / PHI_D_RES as f64 * PI,
    }
}

/// Directions as (θi, φi, θr, φr) in degrees; `None` if either is below the horizon.
pub(crate) fn vectors_to_angles_deg(wi: V3, wo: V3) -> Option<[f64; 4]> {
    if wi[2] < 0.0 || wo[2] < 0.0 {
        return None;
    }
    let ang = |v: V3| {
        let t = v[2].clamp(-1.0, 1.0).acos().to_degrees();
        let p = crate::dataset::normalize_azimuth_deg(v[1].atan2(v[0]).to_degrees());
        (t, p)
    };
    let (ti, pi) = ang(wi);
    let (to, po) = ang(wo);
    Some([ti, pi, to, po])
}

/// How [`MerlGrid::eval`] reads between cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MerlInterp {
    /// The reference's `lookup_brdf_val`: the value of the cell the index functions give.
    #[default]
    Nearest,
    /// Trilinear between the nodes in index space (uh = 90 √(θh / (π/2)), ud, up),
    /// periodic in φd with period π (reciprocity); θh and θd clamped to the last node.
    /// Missing if any node with a non-zero weight is missing.
    Linear,
}

/// A MERL grid: the file's stored values, unscaled, exactly as read (3 channels ×
/// [`CELLS`]), so that writing it back is bit-identical.
#[derive(Clone, PartialEq)]
pub struct MerlGrid {
    raw: Vec<f64>,
}

impl std::fmt::Debug for MerlGrid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MerlGrid")
            .field("valid_cells", &self.valid_cells())
            .finish()
    }
}

impl MerlGrid {
    /// A grid from stored (unscaled) values, red then green then blue; the length must be
    /// 3 · [`CELLS`].
    pub fn from_raw(raw: Vec<f64>) -> Result<MerlGrid, DataError> {
        if raw.len() != 3 * CELLS {
            return Err(DataError::new(format!(
                "a MERL grid has 3 × {CELLS} values, found {}",
                raw.len()
            )));
        }
        Ok(MerlGrid { raw })
    }

    /// The stored values (unscaled).
    pub fn raw(&self) -> &[f64] {
        &self.raw
    }

    /// A grid whose cells hold `f(channel, θi, φi, θr, φr)` (BRDF in sr⁻¹, angles in
    /// degrees) at each cell's node directions (φh = 0, so φi = 0 or 180°); cells whose
    /// node directions are below the horizon, or where `f` gives `None` or a value that is
    /// not a finite number ≥ 0, are stored as missing (−1).
    pub fn from_fn(mut f: impl FnMut(usize, [f64; 4]) -> Option<f64>) -> MerlGrid {
        let mut raw = vec![-1.0; 3 * CELLS];
        for ih in 0..THETA_H_RES {
            for id in 0..THETA_D_RES {
                for ip in 0..PHI_D_RES {
                    let (wi, wo) = half_diff_to_vectors(&node_half_diff(ih, id, ip));
                    let Some(ang) = vectors_to_angles_deg(wi, wo) else {
                        continue;
                    };
                    let c = cell_index(ih, id, ip);
                    for (ch, scale) in MERL_SCALE.iter().enumerate() {
                        if let Some(v) = f(ch, ang).filter(|v| v.is_finite() && *v >= 0.0) {
                            raw[ch * CELLS + c] = v / scale;
                        }
                    }
                }
            }
        }
        MerlGrid { raw }
    }

    /// The BRDF (sr⁻¹) of one cell of one channel; `None` if missing (stored value
    /// negative or not a number).
    pub fn cell(&self, channel: usize, ih: usize, id: usize, ip: usize) -> Option<f64> {
        let v = self.raw[channel * CELLS + cell_index(ih, id, ip)];
        (v >= 0.0).then(|| v * MERL_SCALE[channel])
    }

    /// Number of cells valid in all three channels.
    pub fn valid_cells(&self) -> usize {
        (0..CELLS)
            .filter(|&c| (0..3).all(|ch| self.raw[ch * CELLS + c] >= 0.0))
            .count()
    }

    /// The BRDF (sr⁻¹) of `channel` (0 red, 1 green, 2 blue) for light from (θi, φi) seen
    /// from (θr, φr), degrees; `None` where the data is missing, a direction is below the
    /// horizon, or the channel is not 0–2.
    pub fn eval(
        &self,
        channel: usize,
        interp: MerlInterp,
        theta_i_deg: f64,
        phi_i_deg: f64,
        theta_r_deg: f64,
        phi_r_deg: f64,
    ) -> Option<f64> {
        if channel > 2 || !(0.0..=90.0).contains(&theta_i_deg) {
            return None;
        }
        if !(0.0..=90.0).contains(&theta_r_deg) {
            return None;
        }
        let hd = std_to_half_diff(
            theta_i_deg.to_radians(),
            phi_i_deg.to_radians(),
            theta_r_deg.to_radians(),
            phi_r_deg.to_radians(),
        )?;
        match interp {
            MerlInterp::Nearest => self.cell(
                channel,
                theta_half_index(hd.theta_h_rad),
                theta_diff_index(hd.theta_d_rad),
                phi_diff_index(hd.phi_d_rad),
            ),
            MerlInterp::Linear => self.eval_linear(channel, &hd),
        }
    }

    /// Trilinear interpolation between nodes (see [`MerlInterp::Linear`]).
    pub fn eval_linear(&self, channel: usize, hd: &HalfDiff) -> Option<f64> {
        let last_h = (THETA_H_RES - 1) as f64;
        let last_d = (THETA_D_RES - 1) as f64;
        let uh = (THETA_H_RES as f64 * (hd.theta_h_rad.max(0.0) / FRAC_PI_2).sqrt()).min(last_h);
        let ud = (hd.theta_d_rad.max(0.0) / FRAC_PI_2 * THETA_D_RES as f64).min(last_d);
        let p = hd.phi_d_rad.rem_euclid(PI);
        let up = (p / PI * PHI_D_RES as f64).rem_euclid(PHI_D_RES as f64);
        let (h0, d0, p0) = (uh.floor(), ud.floor(), up.floor());
        let (wh, wd, wp) = (uh - h0, ud - d0, up - p0);
        let (h0, d0, p0) = (h0 as usize, d0 as usize, p0 as usize);
        let mut sum = 0.0;
        for (dh, fh) in [(0, 1.0 - wh), (1, wh)] {
            for (dd, fd) in [(0, 1.0 - wd), (1, wd)] {
                for (dp, fp) in [(0, 1.0 - wp), (1, wp)] {
                    let w = fh * fd * fp;
                    if w == 0.0 {
                        continue;
                    }
                    let ih = (h0 + dh).min(THETA_H_RES - 1);
                    let id = (d0 + dd).min(THETA_D_RES - 1);
                    let ip = (p0 + dp) % PHI_D_RES;
                    sum += w * self.cell(channel, ih, id, ip)?;
                }
            }
        }
        Some(sum)
    }
}

/// A file name's stem: without directories (`/` or `\\`) and without its extension.
pub(crate) fn file_stem(name: &str) -> &str {
    let stem = name.rsplit(['/', '\\']).next().unwrap_or(name);
    stem.rsplit_once('.').map_or(stem, |(s, _)| s)
}

/// The sample a MERL file's rows belong to: named after the file `name` (its stem without
/// directories or extension; `merl` when that is empty), with a note of what its channels are.
pub fn merl_sample(name: &str) -> crate::Sample {
    let stem = file_stem(name);
    let mut sample = crate::Sample::new(if stem.is_empty() { "merl" } else { stem });
    sample.notes = Some("MERL isotropic BRDF (RGB channels labelled 700, 546.1, 435.8 nm)".into());
    sample
}

/// A MERL isotropic `.binary` file, by the extension of `name` or by `head` (its first
/// bytes: [`looks_like_merl`]).
pub fn is_merl(name: &str, head: &[u8]) -> bool {
    let ext = name.rsplit_once('.').map(|(_, e)| e).unwrap_or("");
    ext.eq_ignore_ascii_case("binary") || looks_like_merl(head)
}

/// True if `head` (at least the first 12 bytes of a file) starts with the MERL header
/// (int32 90, 90, 180).
pub fn looks_like_merl(head: &[u8]) -> bool {
    head.len() >= 12 && head[..12] == merl_header()
}

fn merl_header() -> [u8; 12] {
    let mut h = [0u8; 12];
    for (k, d) in [THETA_H_RES, THETA_D_RES, PHI_D_RES].iter().enumerate() {
        h[4 * k..4 * k + 4].copy_from_slice(&(*d as i32).to_le_bytes());
    }
    h
}

/// Reads a MERL `.binary` file from memory. The header must be (90, 90, 180) and the
/// file exactly [`FILE_BYTES`] long; errors say which and what was found.
pub fn read_merl(bytes: &[u8], name: &str) -> Result<MerlGrid, DataError> {
    read_merl_with_progress(bytes, name, |_| {})
}

/// [`read_merl`], calling `progress(fraction)` after each channel (1/3, 2/3, 1).
pub fn read_merl_with_progress(
    bytes: &[u8],
    name: &str,
    mut progress: impl FnMut(f64),
) -> Result<MerlGrid, DataError> {
    let err = |m: String| DataError::new(m).in_file(name);
    if bytes.len() < 12 {
        return Err(err(format!(
            "a MERL file starts with three int32 dimensions (12 bytes); the file has {} bytes",
            bytes.len()
        )));
    }
    let dims: Vec<i32> = bytes[..12]
        .chunks_exact(4)
        .map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    if dims != [90, 90, 180] {
        return Err(err(format!(
            "MERL dimensions must be 90 90 180 (θh, θd, φd), found {} {} {}",
            dims[0], dims[1], dims[2]
        ))
        .with_field("dimensions"));
    }
    if bytes.len() != FILE_BYTES {
        let what = if bytes.len() < FILE_BYTES {
            "truncated"
        } else {
            "too long"
        };
        return Err(err(format!(
            "MERL file {what}: expected {FILE_BYTES} bytes (12 + 3 × {CELLS} doubles), found {}",
            bytes.len()
        )));
    }
    let mut raw = Vec::with_capacity(3 * CELLS);
    for ch in 0..3 {
        let data = &bytes[12 + ch * CELLS * 8..12 + (ch + 1) * CELLS * 8];
        raw.extend(
            data.chunks_exact(8)
                .map(|b| f64::from_le_bytes(b.try_into().expect("chunks_exact(8) gives 8 bytes"))),
        );
        progress((ch + 1) as f64 / 3.0);
    }
    Ok(MerlGrid { raw })
}

/// Reads a MERL file from a stream (see [`read_merl`]).
pub fn read_merl_from<R: Read>(mut input: R, name: &str) -> Result<MerlGrid, DataError> {
    let mut bytes = Vec::with_capacity(FILE_BYTES);
    input
        .by_ref()
        .take(FILE_BYTES as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| DataError::new(format!("read error: {e}")).in_file(name))?;
    read_merl(&bytes, name)
}

/// Writes a grid as a MERL `.binary` file (header, then the stored values as they are).
pub fn write_merl<W: Write>(grid: &MerlGrid, mut w: W) -> Result<(), DataError> {
    let io = |e: std::io::Error| DataError::new(format!("write error: {e}"));
    w.write_all(&merl_header()).map_err(io)?;
    let mut buf = Vec::with_capacity(1 << 16);
    for chunk in grid.raw.chunks(8192) {
        buf.clear();
        for v in chunk {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        w.write_all(&buf).map_err(io)?;
    }
    w.flush().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_and_size() {
        assert_eq!(FILE_BYTES, 34_992_012);
        assert!(looks_like_merl(&merl_header()));
        assert_eq!(&merl_header()[..4], &[90, 0, 0, 0]);
        assert_eq!(&merl_header()[8..], &[180, 0, 0, 0]);
    }

    #[test]
    fn index_functions_match_the_reference_formulas_by_hand() {
        // θh = 30.3°: sqrt(30.3 / 90 · 90 · 90) = sqrt(2727) = 52.22… → 52.
        assert_eq!(theta_half_index(30.3_f64.to_radians()), 52);
        // θh = 1°: sqrt(90) = 9.49 → 9; node 9 starts at (9/90)² · 90° = 0.9°.
        assert_eq!(theta_half_index(1f64.to_radians()), 9);
        assert_eq!(theta_half_index(0.0), 0);
        assert_eq!(theta_half_index(FRAC_PI_2), 89);
        // θd = 9.7° → 9; φd = −10.5° → 169.5° → 169; φd = π → 180 → clamped 179.
        assert_eq!(theta_diff_index(9.7_f64.to_radians()), 9);
        assert_eq!(theta_diff_index(FRAC_PI_2), 89);
        assert_eq!(phi_diff_index((-10.5_f64).to_radians()), 169);
        assert_eq!(phi_diff_index(PI), 179);
        assert_eq!(phi_diff_index(45.2_f64.to_radians()), 45);
        assert_eq!(cell_index(52, 9, 45), 45 + 180 * 9 + 180 * 90 * 52);
    }

    #[test]
    fn half_diff_of_a_coplanar_pair_by_hand() {
        // Light at θ 20.6°, viewer at θ 40°, both at φ 0: the half vector bisects them
        // (θh = 30.3°, φh = 0) and the light is 9.7° from it on the −x side
        // (θd = 9.7°, φd = π).
        let hd = std_to_half_diff(20.6_f64.to_radians(), 0.0, 40_f64.to_radians(), 0.0).unwrap();
        assert!((hd.theta_h_rad.to_degrees() - 30.3).abs() < 1e-12);
        assert!(hd.phi_h_rad.abs() < 1e-15);
        assert!((hd.theta_d_rad.to_degrees() - 9.7).abs() < 1e-12);
        assert!((hd.phi_d_rad.abs() - PI).abs() < 1e-12);
    }

    #[test]
    fn half_diff_of_an_off_plane_pair_against_an_explicit_frame() {
        // Independent formulas: cos θh = h·n, cos θd = ωi·h, and φd the azimuth of ωi in
        // the frame (x' = (cos θh cos φh, cos θh sin φh, −sin θh), y' = (−sin φh, cos φh, 0)).
        for &(ti, pi, to, po) in &[
            (35.0, 10.0, 60.0, 250.0),
            (70.0, 300.0, 15.0, 95.0),
            (5.0, 0.0, 80.0, 170.0),
        ] {
            let r = |d: f64| f64::to_radians(d);
            let hd = std_to_half_diff(r(ti), r(pi), r(to), r(po)).unwrap();
            let wi = unit(r(ti), r(pi));
            let wo = unit(r(to), r(po));
            let s: V3 = [0, 1, 2].map(|k| wi[k] + wo[k]);
            let n = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
            let h = s.map(|x| x / n);
            let th = h[2].acos();
            let ph = h[1].atan2(h[0]);
            let xp = [th.cos() * ph.cos(), th.cos() * ph.sin(), -th.sin()];
            let yp = [-ph.sin(), ph.cos(), 0.0];
            let dot = |a: V3, b: V3| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
            assert!((hd.theta_h_rad - th).abs() < 1e-12);
            assert!((hd.theta_d_rad - dot(wi, h).acos()).abs() < 1e-12);
            let pd = dot(wi, yp).atan2(dot(wi, xp));
            assert!((hd.phi_d_rad - pd).abs() < 1e-12, "{ti} {pi} {to} {po}");
            // And back.
            let (bi, bo) = half_diff_to_vectors(&hd);
            for k in 0..3 {
                assert!((bi[k] - wi[k]).abs() < 1e-12 && (bo[k] - wo[k]).abs() < 1e-12);
            }
        }
    }

    fn tiny_grid() -> MerlGrid {
        let mut raw = vec![-1.0; 3 * CELLS];
        for (c, v) in raw.iter_mut().enumerate() {
            if c % 7 != 3 {
                *v = (c % 1000) as f64 * 0.25 + (c / CELLS) as f64;
            }
        }
        raw[5] = f64::NAN;
        MerlGrid::from_raw(raw).unwrap()
    }

    #[test]
    fn round_trip_is_bit_identical() {
        let g = tiny_grid();
        let mut out = Vec::new();
        write_merl(&g, &mut out).unwrap();
        assert_eq!(out.len(), FILE_BYTES);
        let back = read_merl(&out, "t.binary").unwrap();
        assert!(
            g.raw()
                .iter()
                .zip(back.raw())
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
        let mut again = Vec::new();
        write_merl(&back, &mut again).unwrap();
        assert!(out == again);
        let streamed = read_merl_from(&out[..], "t.binary").unwrap();
        assert_eq!(streamed.raw().len(), 3 * CELLS);
    }

    #[test]
    fn lookup_reads_the_cell_the_reference_indexes_with_its_scale() {
        let g = tiny_grid();
        // Light (20.6°, 0), viewer (40°, 0): ih 52, id 9, φd = π → ip 179 (the clamp).
        let c = cell_index(52, 9, 179);
        for (ch, scale) in MERL_SCALE.iter().enumerate() {
            let want = g.raw()[ch * CELLS + c] * scale;
            let got = g
                .eval(ch, MerlInterp::Nearest, 20.6, 0.0, 40.0, 0.0)
                .unwrap();
            assert_eq!(got, want);
        }
        // Green's scale is 1.15/1500 of the stored value.
        assert_eq!(g.cell(1, 0, 0, 0), Some(g.raw()[CELLS] * 1.15 / 1500.0));
        // Negative and NaN stored values are missing.
        assert_eq!(g.cell(0, 0, 0, 3), None);
        assert_eq!(g.cell(0, 0, 0, 5), None);
        assert_eq!(g.eval(3, MerlInterp::Nearest, 20.6, 0.0, 40.0, 0.0), None);
        assert_eq!(g.eval(0, MerlInterp::Nearest, 20.0, 0.0, 95.0, 0.0), None);
    }

    #[test]
    fn wrong_dimensions_and_truncation_are_clear_errors() {
        let g = tiny_grid();
        let mut out = Vec::new();
        write_merl(&g, &mut out).unwrap();
        let e = read_merl(&out[..FILE_BYTES - 8], "m.binary").unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
        assert!(e.to_string().contains("m.binary"), "{e}");
        let mut long = out.clone();
        long.push(0);
        assert!(
            read_merl(&long, "m")
                .unwrap_err()
                .message
                .contains("too long")
        );
        let mut bad = out.clone();
        bad[8..12].copy_from_slice(&360i32.to_le_bytes());
        let e = read_merl(&bad, "m").unwrap_err();
        assert!(e.message.contains("found 90 90 360"), "{e}");
        let e = read_merl(&out[..5], "m").unwrap_err();
        assert!(e.message.contains("12 bytes"), "{e}");
        assert!(MerlGrid::from_raw(vec![0.0; 10]).is_err());
    }
}
