//! Resampling 4-D reflectance data: a MERL grid, an RGL measured BSDF or a dataset's
//! hemisphere curves, to an in-plane slice (a dataset curve the fitter takes), a hemisphere
//! image (θr × φr), dataset rows on a hemisphere grid ([`rgl_to_dataset`]) or a MERL grid.
//!
//! Every source answers one question, [`Reflectance4d::brdf_sr`]: the BRDF for light from
//! (θi, φi) seen from (θr, φr), or `None` where the data does not say. Nothing is
//! extrapolated: outside the data, across a gap wider than
//! [`ResampleOptions::max_gap_deg`], or next to a missing value, the answer is `None`,
//! and the resampled products mark those cells missing.
//!
//! Interpolation (documented in docs/formats.md):
//! - MERL grid: [`MerlInterp`] — the reference's cell lookup, or trilinear between nodes;
//! - RGL measured BSDF: Mitsuba 3's `measured` evaluation ([`crate::rgl`]), f_r without
//!   the cosine, one band at a time ([`RglBand`]);
//! - dataset: each curve (one θi) is a polar table — radius × azimuth, either about the
//!   surface normal (|θr|, φr − φi) or about the specular direction (the Zemax radial and
//!   azimuth, [`zemax::to_specular_coords`]), whichever makes the curve's points the smaller
//!   grid — interpolated bilinearly in (radius, azimuth), azimuth periodic, the pole
//!   (radius 0) one value; between curves, linear in θi at a fixed viewing direction.
//!   Datasets are taken as isotropic: only φr − φi matters, as MERL assumes.

use crate::dataset::{Dataset, DatasetBuilder, Point, Sample, SampleIdx, Selection, value_key};
use crate::error::DataError;
use crate::merl::{MerlGrid, MerlInterp};
use crate::polarization::Polarization;
use crate::rgl::{RglBands, RglBsdf};
use crate::zemax::{self, RadialConvention};
use std::collections::BTreeMap;

/// A 4-D reflectance source (one channel or wavelength, one analyzer).
pub trait Reflectance4d {
    /// BRDF, sr⁻¹, for light from (θi, φi) seen from (θr, φr); zeniths in [0, 90],
    /// degrees. `None` where the source has no value.
    fn brdf_sr(
        &self,
        theta_i_deg: f64,
        phi_i_deg: f64,
        theta_r_deg: f64,
        phi_r_deg: f64,
    ) -> Option<f64>;
}

/// One channel of a MERL grid as a source.
#[derive(Debug, Clone, Copy)]
pub struct MerlChannel<'a> {
    /// The grid.
    pub grid: &'a MerlGrid,
    /// 0 red, 1 green, 2 blue.
    pub channel: usize,
    /// Cell lookup or trilinear.
    pub interp: MerlInterp,
}

impl Reflectance4d for MerlChannel<'_> {
    fn brdf_sr(&self, ti: f64, pi: f64, tr: f64, pr: f64) -> Option<f64> {
        self.grid.eval(self.channel, self.interp, ti, pi, tr, pr)
    }
}

/// One band of an RGL measured BSDF as a source: λ (nm) of a spectral file, or for an RGB
/// file a channel's label ([`crate::merl::CHANNEL_LABEL_NM`]: 700 red, 546.1 green,
/// 435.8 blue). `None` outside the file's wavelengths, for another label, or below the
/// horizon ([`RglBsdf::eval`]).
#[derive(Debug, Clone, Copy)]
pub struct RglBand<'a> {
    /// The BSDF.
    pub bsdf: &'a RglBsdf,
    /// λ, nm (or an RGB channel's label).
    pub lambda_nm: f64,
}

impl Reflectance4d for RglBand<'_> {
    fn brdf_sr(&self, ti: f64, pi: f64, tr: f64, pr: f64) -> Option<f64> {
        let dir = |t: f64, p: f64| {
            let (st, ct) = t.to_radians().sin_cos();
            let (sp, cp) = p.to_radians().sin_cos();
            [st * cp, st * sp, ct]
        };
        match self.bsdf.bands {
            RglBands::Spectral { .. } => self.bsdf.eval(dir(ti, pi), dir(tr, pr), self.lambda_nm),
            RglBands::Rgb => {
                let ch = crate::merl::CHANNEL_LABEL_NM
                    .iter()
                    .position(|&l| l == self.lambda_nm)?;
                self.bsdf.eval_rgb(dir(ti, pi), dir(tr, pr), ch)
            }
        }
    }
}

/// Where [`rgl_to_dataset`] samples an RGL BSDF: every (θi, θr, φr, λ) of these lists, with
/// φi = 0 (degrees, nm).
#[derive(Debug, Clone, PartialEq)]
pub struct RglSampling {
    /// θi, degrees.
    pub theta_i_deg: Vec<f64>,
    /// θr, degrees, in [0, 90].
    pub theta_r_deg: Vec<f64>,
    /// φr, degrees (180° is the specular side).
    pub phi_r_deg: Vec<f64>,
    /// λ, nm (RGB files: the channel labels).
    pub lambda_nm: Vec<f64>,
}

impl RglSampling {
    /// The default hemisphere: the file's θi nodes below 90°, θr 1.5°–88.5° by 3°, φr
    /// 0°–354° by 6° (30 × 60 = 1800 directions per θi and λ, the grid of the explorer's
    /// material fit), at `lambda_nm` — or, if empty, every wavelength of the file (the three
    /// channel labels of an RGB file).
    pub fn hemisphere(bsdf: &RglBsdf, lambda_nm: &[f64]) -> RglSampling {
        let lambda_nm = if lambda_nm.is_empty() {
            bsdf.wavelengths_nm()
                .unwrap_or_else(|| crate::merl::CHANNEL_LABEL_NM.to_vec())
        } else {
            lambda_nm.to_vec()
        };
        RglSampling {
            theta_i_deg: bsdf
                .theta_i_deg()
                .into_iter()
                .filter(|&t| t < 90.0)
                .collect(),
            theta_r_deg: (0..30).map(|k| 1.5 + 3.0 * k as f64).collect(),
            phi_r_deg: (0..60).map(|k| 6.0 * k as f64).collect(),
            lambda_nm,
        }
    }
}

/// An RGL BSDF's f_r at every point of `at` (φi = 0) as dataset rows, unpolarized (the
/// database's BSDFs are unpolarized); directions without a value are left out. An error
/// if a λ is outside the file's wavelengths (or not a channel label of an RGB file), an
/// angle out of range, or no point has a value.
pub fn rgl_to_dataset(
    bsdf: &RglBsdf,
    at: &RglSampling,
    sample: Sample,
) -> Result<Dataset, DataError> {
    let n = at.theta_i_deg.len() * at.theta_r_deg.len() * at.phi_r_deg.len();
    let mut b = DatasetBuilder::with_capacity(n * at.lambda_nm.len());
    let s = b.add_sample(sample).map_err(DataError::new)?;
    if let Some(t) = at
        .theta_i_deg
        .iter()
        .chain(&at.theta_r_deg)
        .find(|t| !(0.0..=90.0).contains(*t))
    {
        return Err(DataError::new(format!(
            "RGL sampling: θi and θr must be in [0, 90] degrees, found {t}"
        )));
    }
    for &lambda_nm in &at.lambda_nm {
        let ok = match (&bsdf.bands, bsdf.wavelengths_nm()) {
            (RglBands::Spectral { .. }, Some(w)) => (w[0]..=w[w.len() - 1]).contains(&lambda_nm),
            _ => crate::merl::CHANNEL_LABEL_NM.contains(&lambda_nm),
        };
        if !ok {
            return Err(DataError::new(match bsdf.wavelengths_nm() {
                Some(w) => format!(
                    "λ {lambda_nm} nm is outside the RGL file's wavelengths, {} to {} nm",
                    w[0],
                    w[w.len() - 1]
                ),
                None => format!(
                    "λ {lambda_nm} is not a channel label of an RGB RGL file (700 red,                      546.1 green, 435.8 blue)"
                ),
            })
            .with_field("lambda"));
        }
        let src = RglBand { bsdf, lambda_nm };
        for &ti in &at.theta_i_deg {
            for &tr in &at.theta_r_deg {
                for &pr in &at.phi_r_deg {
                    let Some(f) = src.brdf_sr(ti, 0.0, tr, pr) else {
                        continue;
                    };
                    b.push(Point {
                        sample: s,
                        theta_i_deg: ti,
                        phi_i_deg: 0.0,
                        theta_r_deg: tr,
                        phi_r_deg: pr,
                        lambda_nm,
                        polarization: Polarization::Unpolarized,
                        brdf: f,
                        sigma: None,
                        sigma_run: None,
                    })
                    .map_err(|e| DataError::new(e.message).with_field(e.field.csv_name()))?;
                }
            }
        }
    }
    if b.is_empty() {
        return Err(DataError::new(
            "the RGL file has no value at the directions asked",
        ));
    }
    Ok(b.finish())
}

/// Options of the dataset source.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResampleOptions {
    /// Widest gap between two data nodes (radius, azimuth or θi, degrees) that is
    /// interpolated across; a query in a wider gap is missing. Default 30°.
    pub max_gap_deg: f64,
}

impl Default for ResampleOptions {
    fn default() -> Self {
        ResampleOptions { max_gap_deg: 30.0 }
    }
}

const EXACT_DEG: f64 = 1e-6;

/// Which polar coordinates a curve's table uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PolarFrame {
    /// About the surface normal: (|θr|, φr − φi).
    Normal,
    /// About the specular direction: Zemax radial (degrees) and azimuth.
    Specular,
}

/// A radius × azimuth table (degrees), NaN where absent; radius 0 is the pole.
#[derive(Debug, Clone)]
struct PolarTable {
    radius: Vec<f64>,
    azimuth: Vec<f64>,
    values: Vec<f64>,
}

/// The bracket of `x` among sorted `nodes`: one node (exact) or two with weights.
fn bracket(nodes: &[f64], x: f64, max_gap: f64) -> Option<[(usize, f64); 2]> {
    let i = nodes.partition_point(|&n| n < x - EXACT_DEG);
    if i < nodes.len() && (nodes[i] - x).abs() <= EXACT_DEG {
        return Some([(i, 1.0), (i, 0.0)]);
    }
    if i == 0 || i == nodes.len() || nodes[i] - nodes[i - 1] > max_gap + EXACT_DEG {
        return None;
    }
    let w = (x - nodes[i - 1]) / (nodes[i] - nodes[i - 1]);
    Some([(i - 1, 1.0 - w), (i, w)])
}

/// The bracket of an azimuth among sorted nodes in [0, 360), periodic.
fn bracket_periodic(nodes: &[f64], a: f64, max_gap: f64) -> Option<[(usize, f64); 2]> {
    let a = a.rem_euclid(360.0);
    let n = nodes.len();
    for (k, &v) in nodes.iter().enumerate() {
        let d = (a - v).rem_euclid(360.0);
        if d <= EXACT_DEG || 360.0 - d <= EXACT_DEG {
            return Some([(k, 1.0), (k, 0.0)]);
        }
    }
    if n < 2 {
        return None;
    }
    if let Some(b) = bracket(nodes, a, max_gap) {
        return Some(b);
    }
    // Across 360° → 0°.
    let (lo, hi) = (nodes[n - 1], nodes[0] + 360.0);
    if hi - lo > max_gap + EXACT_DEG {
        return None;
    }
    let x = if a < nodes[0] { a + 360.0 } else { a };
    if !(lo..=hi).contains(&x) {
        return None;
    }
    let w = (x - lo) / (hi - lo);
    Some([(n - 1, 1.0 - w), (0, w)])
}

impl PolarTable {
    /// A table from (radius, azimuth, value) triples; repeated nodes are averaged, the
    /// pole's values averaged into one.
    fn new(points: &[(f64, f64, f64)]) -> PolarTable {
        let mut cells: BTreeMap<(i64, i64), (f64, f64, f64, u32)> = BTreeMap::new();
        let mut radius = BTreeMap::new();
        let mut azimuth = BTreeMap::new();
        let mut pole = (0.0, 0u32);
        for &(r, a, v) in points {
            if r <= EXACT_DEG {
                pole.0 += v;
                pole.1 += 1;
                continue;
            }
            // 359.999999…° (rounding of a direction at 0°) is 0°.
            let a = crate::dataset::normalize_azimuth_deg(a);
            let a = if 360.0 - a <= EXACT_DEG { 0.0 } else { a };
            let key = (value_key(r), value_key(a));
            radius.entry(key.0).or_insert(r);
            azimuth.entry(key.1).or_insert(a);
            let c = cells.entry(key).or_insert((r, a, 0.0, 0));
            c.2 += v;
            c.3 += 1;
        }
        let mut radius: Vec<f64> = radius.into_values().collect();
        let mut azimuth: Vec<f64> = azimuth.into_values().collect();
        if azimuth.is_empty() {
            azimuth.push(0.0);
        }
        let has_pole = pole.1 > 0;
        if has_pole {
            radius.insert(0, 0.0);
        }
        let na = azimuth.len();
        let mut values = vec![f64::NAN; radius.len() * na];
        if has_pole {
            values[..na].fill(pole.0 / pole.1 as f64);
        }
        for ((_, _), (r, a, s, n)) in cells {
            let i = radius.partition_point(|&x| x < r - EXACT_DEG);
            let j = azimuth.partition_point(|&x| x < a - EXACT_DEG);
            values[i * na + j] = s / n as f64;
        }
        PolarTable {
            radius,
            azimuth,
            values,
        }
    }

    /// The grid's size, without the pole.
    fn nodes(&self) -> usize {
        self.radius.iter().filter(|&&r| r > 0.0).count() * self.azimuth.len()
    }

    fn eval(&self, r: f64, a: f64, max_gap: f64) -> Option<f64> {
        let na = self.azimuth.len();
        if r <= EXACT_DEG && self.radius.first() == Some(&0.0) {
            return Some(self.values[0]).filter(|v| !v.is_nan());
        }
        let rb = bracket(&self.radius, r, max_gap)?;
        let ab = bracket_periodic(&self.azimuth, a, max_gap)?;
        let mut sum = 0.0;
        for &(i, wr) in &rb {
            for &(j, wa) in &ab {
                let w = wr * wa;
                if w == 0.0 {
                    continue;
                }
                let v = self.values[i * na + j];
                if v.is_nan() {
                    return None;
                }
                sum += w * v;
            }
        }
        Some(sum)
    }
}

#[derive(Debug, Clone)]
struct CurveTable {
    theta_i_deg: f64,
    frame: PolarFrame,
    table: PolarTable,
}

impl CurveTable {
    fn eval(&self, theta_r_deg: f64, dphi_deg: f64, max_gap: f64) -> Option<f64> {
        let (r, a) = match self.frame {
            PolarFrame::Normal => (theta_r_deg, dphi_deg),
            PolarFrame::Specular => zemax::to_specular_coords(
                self.theta_i_deg,
                0.0,
                theta_r_deg,
                dphi_deg,
                RadialConvention::AngleDeg,
            ),
        };
        self.table.eval(r, a, max_gap)
    }
}

/// The curves of one (sample, polarization, λ) of a dataset as a 4-D source.
#[derive(Debug, Clone)]
pub struct DatasetSource {
    curves: Vec<CurveTable>,
    /// The curves' θi, ascending.
    thetas: Vec<f64>,
    opts: ResampleOptions,
}

impl DatasetSource {
    /// The curves of `sample`, `polarization`, `lambda_nm` (to 1e-6 nm); an error if there
    /// are none.
    pub fn new(
        ds: &Dataset,
        sample: SampleIdx,
        polarization: Polarization,
        lambda_nm: f64,
        opts: ResampleOptions,
    ) -> Result<DatasetSource, DataError> {
        let sel = Selection {
            sample: Some(sample),
            polarization: Some(polarization),
            lambda_nm: Some(lambda_nm),
            theta_i_deg: None,
        };
        let mut curves: Vec<CurveTable> = ds
            .select_curves(&sel)
            .iter()
            .map(|c| {
                let ti = c.theta_i_deg();
                let mut normal = Vec::with_capacity(c.len());
                let mut specular = Vec::with_capacity(c.len());
                for p in c.points() {
                    let (t, dphi) = if p.theta_r_deg < 0.0 {
                        (-p.theta_r_deg, p.phi_r_deg - p.phi_i_deg + 180.0)
                    } else {
                        (p.theta_r_deg, p.phi_r_deg - p.phi_i_deg)
                    };
                    normal.push((t, dphi, p.brdf));
                    let (r, a) =
                        zemax::to_specular_coords(ti, 0.0, t, dphi, RadialConvention::AngleDeg);
                    specular.push((r, a, p.brdf));
                }
                let n = PolarTable::new(&normal);
                let s = PolarTable::new(&specular);
                let (frame, table) = if s.nodes() < n.nodes() {
                    (PolarFrame::Specular, s)
                } else {
                    (PolarFrame::Normal, n)
                };
                CurveTable {
                    theta_i_deg: ti,
                    frame,
                    table,
                }
            })
            .collect();
        if curves.is_empty() {
            let id = ds.samples().get(sample as usize).map(|s| s.id.as_str());
            return Err(DataError::new(format!(
                "no curve of sample {} with {} polarization at λ {lambda_nm} nm",
                id.unwrap_or("?"),
                polarization.name()
            )));
        }
        curves.sort_by(|a, b| a.theta_i_deg.total_cmp(&b.theta_i_deg));
        let thetas = curves.iter().map(|c| c.theta_i_deg).collect();
        Ok(DatasetSource {
            curves,
            thetas,
            opts,
        })
    }

    /// The frame each curve's table uses, by θi.
    pub fn frames(&self) -> Vec<(f64, PolarFrame)> {
        self.curves
            .iter()
            .map(|c| (c.theta_i_deg, c.frame))
            .collect()
    }
}

impl Reflectance4d for DatasetSource {
    fn brdf_sr(&self, ti: f64, pi: f64, tr: f64, pr: f64) -> Option<f64> {
        if !(0.0..=90.0).contains(&tr) {
            return None;
        }
        let gap = self.opts.max_gap_deg;
        let dphi = pr - pi;
        let b = bracket(&self.thetas, ti, gap)?;
        let mut sum = 0.0;
        for (k, w) in b {
            if w != 0.0 {
                sum += w * self.curves[k].eval(tr, dphi, gap)?;
            }
        }
        Some(sum)
    }
}

/// What an in-plane slice is labelled with.
#[derive(Debug, Clone, PartialEq)]
pub struct SliceLabel {
    /// The sample.
    pub sample: Sample,
    /// λ (or a channel's label, [`crate::merl::CHANNEL_LABEL_NM`]), nm.
    pub lambda_nm: f64,
    /// The analyzer.
    pub polarization: Polarization,
}

/// An in-plane slice: one dataset curve, and the θr where the source had no value.
#[derive(Debug, Clone)]
pub struct Slice {
    /// One curve: θi, φi = 0, signed θr with φr = 180° (the in-plane convention).
    pub dataset: Dataset,
    /// The requested θr (degrees) left out because the source had no value there.
    pub missing_theta_r_deg: Vec<f64>,
}

/// The in-plane slice of `src` at θi (φi = 0) over signed θr (negative on the source's
/// side), as a one-curve dataset. An error if θi is out of [0, 90), a θr out of [−90, 90],
/// or no θr has a value.
pub fn in_plane_slice(
    src: &dyn Reflectance4d,
    theta_i_deg: f64,
    theta_r_deg: &[f64],
    label: &SliceLabel,
) -> Result<Slice, DataError> {
    let mut b = DatasetBuilder::with_capacity(theta_r_deg.len());
    let s = b.add_sample(label.sample.clone()).map_err(DataError::new)?;
    let mut missing = Vec::new();
    let at = (label.lambda_nm, label.polarization);
    push_slice(&mut b, src, s, at, theta_i_deg, theta_r_deg, &mut missing)?;
    if b.is_empty() {
        return Err(DataError::new(format!(
            "the source has no value in the plane of incidence at θi {theta_i_deg}° \
             (of {} θr asked)",
            theta_r_deg.len()
        )));
    }
    Ok(Slice {
        dataset: b.finish(),
        missing_theta_r_deg: missing,
    })
}

/// Appends the in-plane points of `src` at θi (φi = 0, signed θr at φr = 180°) labelled
/// (λ, polarization); the θr without a value go to `missing`.
fn push_slice(
    b: &mut DatasetBuilder,
    src: &dyn Reflectance4d,
    sample: SampleIdx,
    (lambda_nm, polarization): (f64, Polarization),
    theta_i_deg: f64,
    theta_r_deg: &[f64],
    missing: &mut Vec<f64>,
) -> Result<(), DataError> {
    for &tr in theta_r_deg {
        let (t, pr) = if tr < 0.0 { (-tr, 0.0) } else { (tr, 180.0) };
        let Some(f) = src.brdf_sr(theta_i_deg, 0.0, t, pr) else {
            missing.push(tr);
            continue;
        };
        b.push(Point {
            sample,
            theta_i_deg,
            phi_i_deg: 0.0,
            theta_r_deg: tr,
            phi_r_deg: 180.0,
            lambda_nm,
            polarization,
            brdf: f,
            sigma: None,
            sigma_run: None,
        })
        .map_err(|e| {
            DataError::new(format!(
                "in-plane slice at θi {theta_i_deg}°, θr {tr}°: {}",
                e.message
            ))
            .with_field(e.field.csv_name())
        })?;
    }
    Ok(())
}

/// The in-plane slices of all three channels of a MERL grid at each θi over signed θr,
/// as one dataset — the curves the explorer's charts show for a MERL file: λ the channel
/// labels ([`crate::merl::CHANNEL_LABEL_NM`]), unpolarized. Also the number of (channel,
/// θi, θr) without a value (left out). An error if no slice has a value.
pub fn merl_in_plane_dataset(
    grid: &MerlGrid,
    interp: MerlInterp,
    sample: Sample,
    theta_i_deg: &[f64],
    theta_r_deg: &[f64],
) -> Result<(Dataset, usize), DataError> {
    let mut b = DatasetBuilder::with_capacity(3 * theta_i_deg.len() * theta_r_deg.len());
    let s = b.add_sample(sample).map_err(DataError::new)?;
    let mut missing = Vec::new();
    for (channel, &lambda_nm) in crate::merl::CHANNEL_LABEL_NM.iter().enumerate() {
        let src = MerlChannel {
            grid,
            channel,
            interp,
        };
        let at = (lambda_nm, Polarization::Unpolarized);
        for &ti in theta_i_deg {
            push_slice(&mut b, &src, s, at, ti, theta_r_deg, &mut missing)?;
        }
    }
    if b.is_empty() {
        return Err(DataError::new(
            "the MERL grid has no value in the plane of incidence at the θi asked",
        ));
    }
    Ok((b.finish(), missing.len()))
}

/// A hemisphere image at one θi (φi = 0): BRDF over a θr × φr grid.
#[derive(Debug, Clone, PartialEq)]
pub struct HemisphereImage {
    /// θi, degrees.
    pub theta_i_deg: f64,
    /// Row coordinates, θr in degrees.
    pub theta_r_deg: Vec<f64>,
    /// Column coordinates, φr in degrees (φr = 180° is the specular side).
    pub phi_r_deg: Vec<f64>,
    /// BRDF, sr⁻¹, row-major (θr, then φr); NaN where missing.
    pub values: Vec<f64>,
}

impl HemisphereImage {
    /// The value at row `i` (θr) and column `j` (φr); `None` if missing.
    pub fn value(&self, i: usize, j: usize) -> Option<f64> {
        let v = self.values[i * self.phi_r_deg.len() + j];
        (!v.is_nan()).then_some(v)
    }
    /// Number of missing cells.
    pub fn missing(&self) -> usize {
        self.values.iter().filter(|v| v.is_nan()).count()
    }
}

/// The hemisphere image of `src` at θi over the given θr (in [0, 90]) × φr grid. An error
/// if θi is not in [0, 90] or a θr is out of [0, 90].
pub fn hemisphere_image(
    src: &dyn Reflectance4d,
    theta_i_deg: f64,
    theta_r_deg: &[f64],
    phi_r_deg: &[f64],
) -> Result<HemisphereImage, DataError> {
    if !(0.0..=90.0).contains(&theta_i_deg) {
        return Err(DataError::new(format!(
            "hemisphere image: θi must be in [0, 90] degrees, found {theta_i_deg}"
        )));
    }
    if let Some(t) = theta_r_deg.iter().find(|t| !(0.0..=90.0).contains(*t)) {
        return Err(DataError::new(format!(
            "hemisphere image: θr must be in [0, 90] degrees, found {t}"
        )));
    }
    let mut values = Vec::with_capacity(theta_r_deg.len() * phi_r_deg.len());
    for &tr in theta_r_deg {
        for &pr in phi_r_deg {
            values.push(src.brdf_sr(theta_i_deg, 0.0, tr, pr).unwrap_or(f64::NAN));
        }
    }
    Ok(HemisphereImage {
        theta_i_deg,
        theta_r_deg: theta_r_deg.to_vec(),
        phi_r_deg: phi_r_deg.to_vec(),
        values,
    })
}

/// A MERL grid from three sources (red, green, blue), each evaluated at every cell's
/// node directions ([`MerlGrid::from_fn`]); cells a source has no value for are missing.
pub fn to_merl_grid(channels: [&dyn Reflectance4d; 3]) -> MerlGrid {
    MerlGrid::from_fn(|ch, a| channels[ch].brdf_sr(a[0], a[1], a[2], a[3]))
}

/// The valid cells of channel `ch` of a MERL grid, each at its node directions, in the
/// grid's order: `visit([θi, φi, θr, φr] in degrees, f_r)` for every cell with a value whose
/// directions are above the horizon (θi < 90°). What [`merl_to_dataset`] makes rows of.
pub fn merl_cells(grid: &MerlGrid, ch: usize, mut visit: impl FnMut([f64; 4], f64)) {
    use crate::merl::{
        PHI_D_RES, THETA_D_RES, THETA_H_RES, half_diff_to_vectors, node_half_diff,
        vectors_to_angles_deg,
    };
    for ih in 0..THETA_H_RES {
        for id in 0..THETA_D_RES {
            for ip in 0..PHI_D_RES {
                let Some(f) = grid.cell(ch, ih, id, ip) else {
                    continue;
                };
                let (wi, wo) = half_diff_to_vectors(&node_half_diff(ih, id, ip));
                let Some(a) = vectors_to_angles_deg(wi, wo) else {
                    continue;
                };
                if a[0] < 90.0 {
                    visit(a, f);
                }
            }
        }
    }
}

/// A MERL grid's valid cells as dataset rows, one per cell and channel, at the cell's node
/// directions ([`merl_cells`]); each channel's λ is its label
/// ([`crate::merl::CHANNEL_LABEL_NM`]), the polarization unpolarized (MERL measured
/// unpolarized light). About 1.4 M rows per channel: see ARCHITECTURE.md for why the grid
/// stays a grid.
pub fn merl_to_dataset(
    grid: &MerlGrid,
    channels: &[usize],
    sample: Sample,
) -> Result<Dataset, DataError> {
    use crate::merl::CHANNEL_LABEL_NM;
    if let Some(c) = channels.iter().find(|&&c| c > 2) {
        return Err(DataError::new(format!(
            "MERL channel must be 0 (red), 1 (green) or 2 (blue), found {c}"
        )));
    }
    let mut b = DatasetBuilder::with_capacity(channels.len() * crate::merl::CELLS);
    let s = b.add_sample(sample).map_err(DataError::new)?;
    let mut err = None;
    for &ch in channels {
        merl_cells(grid, ch, |[ti, pi, tr, pr], f| {
            if err.is_some() {
                return;
            }
            if let Err(e) = b.push(Point {
                sample: s,
                theta_i_deg: ti,
                phi_i_deg: pi,
                theta_r_deg: tr,
                phi_r_deg: pr,
                lambda_nm: CHANNEL_LABEL_NM[ch],
                polarization: Polarization::Unpolarized,
                brdf: f,
                sigma: None,
                sigma_run: None,
            }) {
                err = Some(DataError::new(e.message).with_field(e.field.csv_name()));
            }
        });
        if let Some(e) = err {
            return Err(e);
        }
    }
    Ok(b.finish())
}
