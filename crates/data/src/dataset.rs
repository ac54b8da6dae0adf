//! The dataset: a columnar table of measured points with an index by curve.

use crate::error::DataError;
use crate::polarization::Polarization;
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;
use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicU64, Ordering as AtomicOrdering};

/// A measured sample (a disc in the paper: 1#–4#).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Sample {
    /// Identifier, unique in a dataset (e.g. `1#`).
    pub id: String,
    /// Material (e.g. `aluminium`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub material: Option<String>,
    /// Arithmetic mean roughness Ra, µm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ra_um: Option<f64>,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub notes: Option<String>,
}

impl Sample {
    /// A sample with only an id.
    pub fn new(id: impl Into<String>) -> Self {
        Sample {
            id: id.into(),
            ..Sample::default()
        }
    }
}

/// Index of a sample in [`Dataset::samples`].
pub type SampleIdx = u16;

/// One measured point. Angles in degrees, λ in nm, BRDF and σ in sr⁻¹.
///
/// Geometry: θ are zenith angles from the surface normal, φ azimuths. θr is signed:
/// the in-plane convention of the paper's instrument stores a point of the plane of
/// incidence as (θr, φr = φi + 180°), with θr < 0 on the side of the source.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// Index of the sample in the dataset's sample table.
    pub sample: SampleIdx,
    /// Incident zenith θi, degrees, in [0, 90).
    pub theta_i_deg: f64,
    /// Incident azimuth φi, degrees, normalized to [0, 360).
    pub phi_i_deg: f64,
    /// Reflected zenith θr, degrees, in [−90, 90].
    pub theta_r_deg: f64,
    /// Reflected azimuth φr, degrees, normalized to [0, 360).
    pub phi_r_deg: f64,
    /// Wavelength λ, nm, > 0.
    pub lambda_nm: f64,
    /// Analysed polarization.
    pub polarization: Polarization,
    /// BRDF, sr⁻¹, finite (≤ 0 is accepted with a warning).
    pub brdf: f64,
    /// Standard uncertainty of the BRDF, sr⁻¹, > 0, if known: the components independent
    /// from one point to the next (a measured scan's readings, encoders, band).
    pub sigma: Option<f64>,
    /// Standard uncertainty of the components the point shares with the rest of its run,
    /// sr⁻¹, > 0, if known: the reference, dark and solid-angle errors that move every
    /// point of a curve together (fully correlated between them; docs/formats.md).
    pub sigma_run: Option<f64>,
}

/// Which value of a point a range check concerns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    /// The sample id.
    Sample,
    /// θi.
    ThetaI,
    /// φi.
    PhiI,
    /// θr.
    ThetaR,
    /// φr.
    PhiR,
    /// λ.
    Lambda,
    /// The polarization.
    Polarization,
    /// The BRDF value.
    Brdf,
    /// σ.
    Sigma,
    /// σ_run, the run-shared standard uncertainty.
    SigmaRun,
}

impl Field {
    /// Every field, in the order of the project CSV's columns.
    pub const ALL: [Field; 10] = [
        Field::Sample,
        Field::ThetaI,
        Field::PhiI,
        Field::ThetaR,
        Field::PhiR,
        Field::Lambda,
        Field::Polarization,
        Field::Brdf,
        Field::Sigma,
        Field::SigmaRun,
    ];
    /// The column name in the project CSV and key in JSON (`theta_r_deg`, …).
    pub fn csv_name(self) -> &'static str {
        match self {
            Field::Sample => "sample",
            Field::ThetaI => "theta_i_deg",
            Field::PhiI => "phi_i_deg",
            Field::ThetaR => "theta_r_deg",
            Field::PhiR => "phi_r_deg",
            Field::Lambda => "lambda_nm",
            Field::Polarization => "polarization",
            Field::Brdf => "brdf_sr",
            Field::Sigma => "sigma_sr",
            Field::SigmaRun => "sigma_run_sr",
        }
    }
    /// The short name used in column mappings (`theta_r`, `brdf`, …).
    pub fn short_name(self) -> &'static str {
        match self {
            Field::Sample => "sample",
            Field::ThetaI => "theta_i",
            Field::PhiI => "phi_i",
            Field::ThetaR => "theta_r",
            Field::PhiR => "phi_r",
            Field::Lambda => "lambda",
            Field::Polarization => "polarization",
            Field::Brdf => "brdf",
            Field::Sigma => "sigma",
            Field::SigmaRun => "sigma_run",
        }
    }
}

/// What a range check found wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeError {
    /// The field.
    pub field: Field,
    /// The message (e.g. `θi must be in [0, 90) degrees, found 95`).
    pub message: String,
}

/// Normalizes an azimuth in degrees to [0, 360).
pub fn normalize_azimuth_deg(phi: f64) -> f64 {
    // In (0, 360) `rem_euclid` returns φ unchanged (fmod is exact), and ±0 gives +0:
    // both without fmod's cost on every row a reader takes in.
    if phi > 0.0 && phi < 360.0 {
        return phi;
    }
    if phi == 0.0 {
        return 0.0;
    }
    let r = phi.rem_euclid(360.0);
    if r >= 360.0 || r == 0.0 { 0.0 } else { r }
}

impl Point {
    /// The point's signed θr in the plane of incidence, degrees (the in-plane convention
    /// above): θr at φr = φi + 180°, −θr at φr = φi (the source's side stored with θr ≥ 0);
    /// `None` out of the plane of incidence (any other azimuth, to 1e-6°).
    pub fn in_plane_theta_r_deg(&self) -> Option<f64> {
        let dphi = (self.phi_r_deg - self.phi_i_deg).rem_euclid(360.0);
        let near = |a: f64| (dphi - a).abs() < 1e-6;
        if near(180.0) {
            Some(self.theta_r_deg)
        } else if near(0.0) || near(360.0) {
            Some(-self.theta_r_deg)
        } else {
            None
        }
    }

    /// Checks the ranges of the issue (θi ∈ [0, 90), θr ∈ [−90, 90], φ finite,
    /// λ > 0, σ > 0 if present, BRDF finite) and normalizes φi, φr to [0, 360).
    /// BRDF ≤ 0 is not an error here (readers warn).
    pub fn check(&mut self) -> Result<(), RangeError> {
        fn err(field: Field, message: String) -> Result<(), RangeError> {
            Err(RangeError { field, message })
        }
        let t = self.theta_i_deg;
        if !t.is_finite() {
            return err(
                Field::ThetaI,
                format!("θi must be a finite number, found {t}"),
            );
        }
        if !(0.0..90.0).contains(&t) {
            return err(
                Field::ThetaI,
                format!("θi must be in [0, 90) degrees, found {t}"),
            );
        }
        let t = self.theta_r_deg;
        if !t.is_finite() {
            return err(
                Field::ThetaR,
                format!("θr must be a finite number, found {t}"),
            );
        }
        if !(-90.0..=90.0).contains(&t) {
            return err(
                Field::ThetaR,
                format!("θr must be in [-90, 90] degrees, found {t}"),
            );
        }
        if !self.phi_i_deg.is_finite() {
            return err(
                Field::PhiI,
                format!("φi must be a finite number, found {}", self.phi_i_deg),
            );
        }
        if !self.phi_r_deg.is_finite() {
            return err(
                Field::PhiR,
                format!("φr must be a finite number, found {}", self.phi_r_deg),
            );
        }
        let l = self.lambda_nm;
        if !(l.is_finite() && l > 0.0) {
            return err(
                Field::Lambda,
                format!("λ must be a finite number > 0 nm, found {l}"),
            );
        }
        if !self.brdf.is_finite() {
            return err(
                Field::Brdf,
                format!("BRDF must be a finite number, found {}", self.brdf),
            );
        }
        if let Some(s) = self.sigma
            && !(s.is_finite() && s > 0.0)
        {
            return err(
                Field::Sigma,
                format!("σ must be a finite number > 0, found {s}"),
            );
        }
        if let Some(s) = self.sigma_run
            && !(s.is_finite() && s > 0.0)
        {
            return err(
                Field::SigmaRun,
                format!("σ_run must be a finite number > 0, found {s}"),
            );
        }
        self.phi_i_deg = normalize_azimuth_deg(self.phi_i_deg);
        self.phi_r_deg = normalize_azimuth_deg(self.phi_r_deg);
        Ok(())
    }
}

/// Rounds a λ (nm) or θi (deg) to the integer key of the index (1e-6 units).
pub fn value_key(v: f64) -> i64 {
    (v * 1e6).round() as i64
}

/// The key of one curve: sample, polarization, λ key, θi key (see [`value_key`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CurveKey {
    /// Sample index.
    pub sample: SampleIdx,
    /// Polarization.
    pub polarization: Polarization,
    /// `value_key(λ)`.
    pub lambda_key: i64,
    /// `value_key(θi)`.
    pub theta_i_key: i64,
}

#[derive(Debug, Clone, Default)]
struct Curve {
    key: Option<CurveKey>,
    lambda_nm: f64,
    theta_i_deg: f64,
    rows: Vec<u32>,
    /// Whether `rows` arrived in order (θr, φr, φi), so far; the common case, which
    /// [`Dataset::finish_index`] then need not sort or scan again.
    in_order: bool,
}

#[derive(Debug, Clone, Default)]
struct Index {
    curves: Vec<Curve>,
    /// Fx-hashed: one lookup per row whose curve differs from the previous row's
    /// (every row of a file written λ by λ, as the demo is).
    by_key: rustc_hash::FxHashMap<CurveKey, u32>,
    by_sample: Vec<Vec<u32>>,
    by_pol: [Vec<u32>; 3],
    by_lambda: BTreeMap<i64, (f64, Vec<u32>)>,
    by_theta_i: BTreeMap<i64, (f64, Vec<u32>)>,
    /// Duplicate rows found as the rows arrived, with their curve: (curve, row).
    arrived_dups: Vec<(u32, u32)>,
}

/// A slice request; `None` means "any".
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Selection {
    /// Sample index.
    pub sample: Option<SampleIdx>,
    /// Polarization.
    pub polarization: Option<Polarization>,
    /// λ, nm (matched to 1e-6 nm).
    pub lambda_nm: Option<f64>,
    /// θi, degrees (matched to 1e-6°).
    pub theta_i_deg: Option<f64>,
}

/// A measured dataset: columnar storage plus an index by curve
/// (sample, polarization, λ, θi), built once when the dataset is made.
#[derive(Clone, Default)]
pub struct Dataset {
    samples: Vec<Sample>,
    sample: Vec<SampleIdx>,
    theta_i: Vec<f64>,
    phi_i: Vec<f64>,
    theta_r: Vec<f64>,
    phi_r: Vec<f64>,
    lambda: Vec<f64>,
    pol: Vec<Polarization>,
    brdf: Vec<f64>,
    /// NaN where σ is absent.
    sigma: Vec<f64>,
    /// NaN where σ_run is absent; empty while no row has one (most datasets have none),
    /// and non-empty only once one has.
    sigma_run: Vec<f64>,
    index: Index,
    duplicates: Vec<u32>,
}

impl std::fmt::Debug for Dataset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Dataset")
            .field("points", &self.len())
            .field("curves", &self.index.curves.len())
            .field("samples", &self.samples)
            .field("wavelengths_nm", &self.index.by_lambda.len())
            .field("theta_i", &self.index.by_theta_i.len())
            .finish()
    }
}

impl PartialEq for Dataset {
    fn eq(&self, o: &Self) -> bool {
        fn same(a: &[f64], b: &[f64]) -> bool {
            a.len() == b.len()
                && a.iter()
                    .zip(b)
                    .all(|(x, y)| x == y || (x.is_nan() && y.is_nan()))
        }
        self.samples == o.samples
            && self.sample == o.sample
            && same(&self.theta_i, &o.theta_i)
            && same(&self.phi_i, &o.phi_i)
            && same(&self.theta_r, &o.theta_r)
            && same(&self.phi_r, &o.phi_r)
            && same(&self.lambda, &o.lambda)
            && self.pol == o.pol
            && same(&self.brdf, &o.brdf)
            && same(&self.sigma, &o.sigma)
            && (0..self.len()).all(|r| self.sigma_run(r) == o.sigma_run(r))
    }
}

/// A dataset's columns, whole, one value per row in each (the binary format reads
/// them so; [`IndexedBuilder`] takes them with a stored curve index). Inside the
/// crate (the binary reader), every value is already range-checked and φ normalized
/// as [`Point::check`] does; [`IndexedBuilder`] checks them itself.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Columns {
    /// Sample index of each row (into the samples given with the columns).
    pub sample: Vec<SampleIdx>,
    /// θi, degrees.
    pub theta_i: Vec<f64>,
    /// φi, degrees.
    pub phi_i: Vec<f64>,
    /// θr, degrees.
    pub theta_r: Vec<f64>,
    /// φr, degrees.
    pub phi_r: Vec<f64>,
    /// λ, nm.
    pub lambda: Vec<f64>,
    /// Polarization.
    pub pol: Vec<Polarization>,
    /// BRDF, sr⁻¹.
    pub brdf: Vec<f64>,
    /// σ, sr⁻¹, NaN where a row has none.
    pub sigma: Vec<f64>,
    /// σ_run, sr⁻¹, NaN where a row has none; empty when no row has one.
    pub sigma_run: Vec<f64>,
}

/// Builds a [`Dataset`] row by row. Each row joins its curve as it is pushed (so the work
/// of indexing is spread over the pushes); [`DatasetBuilder::finish`] orders each curve and
/// builds the lookup tables.
#[derive(Debug, Clone, Default)]
pub struct DatasetBuilder {
    ds: Dataset,
    ids: HashMap<String, SampleIdx>,
    /// The curve of the last row pushed (consecutive rows are usually the same curve).
    last: Option<(CurveKey, u32)>,
}

impl DatasetBuilder {
    /// An empty builder.
    pub fn new() -> Self {
        Self::default()
    }
    /// An empty builder with room for `n` rows.
    pub fn with_capacity(n: usize) -> Self {
        let mut b = Self::default();
        b.reserve(n);
        b
    }
    /// Makes room for `n` more rows.
    pub(crate) fn reserve(&mut self, n: usize) {
        let d = &mut self.ds;
        d.sample.reserve(n);
        d.theta_i.reserve(n);
        d.phi_i.reserve(n);
        d.theta_r.reserve(n);
        d.phi_r.reserve(n);
        d.lambda.reserve(n);
        d.pol.reserve(n);
        d.brdf.reserve(n);
        d.sigma.reserve(n);
    }
    /// Adds a sample; an id already present is an error.
    pub fn add_sample(&mut self, sample: Sample) -> Result<SampleIdx, String> {
        if self.ids.contains_key(&sample.id) {
            return Err(format!("sample \"{}\" is defined twice", sample.id));
        }
        if self.ds.samples.len() > SampleIdx::MAX as usize {
            return Err(format!("more than {} samples", SampleIdx::MAX as usize + 1));
        }
        let i = self.ds.samples.len() as SampleIdx;
        self.ids.insert(sample.id.clone(), i);
        self.ds.samples.push(sample);
        Ok(i)
    }
    /// The index of a sample id, adding a bare sample if it is new.
    pub fn sample_index(&mut self, id: &str) -> Result<SampleIdx, String> {
        match self.ids.get(id) {
            Some(&i) => Ok(i),
            None => self.add_sample(Sample::new(id)),
        }
    }
    /// The index of a sample id, if present.
    pub fn find_sample(&self, id: &str) -> Option<SampleIdx> {
        self.ids.get(id).copied()
    }
    /// Mutable access to a sample's metadata.
    pub fn sample_mut(&mut self, i: SampleIdx) -> Option<&mut Sample> {
        self.ds.samples.get_mut(i as usize)
    }
    /// The number of samples so far.
    pub fn sample_count(&self) -> usize {
        self.ds.samples.len()
    }
    /// The number of rows so far.
    pub fn len(&self) -> usize {
        self.ds.brdf.len()
    }
    /// The rows so far, as a dataset whose curve index is not built yet (its columns
    /// and samples only).
    pub(crate) fn rows(&self) -> &Dataset {
        &self.ds
    }
    /// True if no rows yet.
    pub fn is_empty(&self) -> bool {
        self.ds.brdf.is_empty()
    }
    /// Range-checks (see [`Point::check`]) and appends a point.
    pub fn push(&mut self, mut p: Point) -> Result<(), RangeError> {
        p.check()?;
        if p.sample as usize >= self.ds.samples.len() {
            return Err(RangeError {
                field: Field::Sample,
                message: format!("no sample with index {}", p.sample),
            });
        }
        if self.ds.brdf.len() >= u32::MAX as usize {
            return Err(RangeError {
                field: Field::Brdf,
                message: "more than 2^32 - 1 points".into(),
            });
        }
        self.push_unchecked(p);
        Ok(())
    }
    pub(crate) fn push_unchecked(&mut self, p: Point) {
        let d = &mut self.ds;
        d.sample.push(p.sample);
        d.theta_i.push(p.theta_i_deg);
        d.phi_i.push(p.phi_i_deg);
        d.theta_r.push(p.theta_r_deg);
        d.phi_r.push(p.phi_r_deg);
        d.lambda.push(p.lambda_nm);
        d.pol.push(p.polarization);
        d.brdf.push(p.brdf);
        d.sigma.push(p.sigma.unwrap_or(f64::NAN));
        if let Some(u) = p.sigma_run {
            d.sigma_run.resize(d.brdf.len() - 1, f64::NAN);
            d.sigma_run.push(u);
        }
        let row = d.brdf.len() - 1;
        self.last = Some(d.index_row(row, self.last));
    }
    /// Appends the rows of another builder (a chunk of the same file read on its
    /// own): its samples are found or added here by id (bare samples: a chunk's
    /// have no metadata), its rows follow this builder's, and its curves join
    /// theirs (order and duplicates checked where they meet), so that the result
    /// is what pushing the same rows here one by one gives.
    pub(crate) fn append(&mut self, part: DatasetBuilder) -> Result<(), String> {
        let map = part
            .ds
            .samples
            .iter()
            .map(|s| self.sample_index(&s.id))
            .collect::<Result<Vec<SampleIdx>, String>>()?;
        let base = self.ds.len();
        if base + part.len() >= u32::MAX as usize {
            return Err("more than 2^32 - 1 points".into());
        }
        let p = part.ds;
        let d = &mut self.ds;
        d.sample.extend(p.sample.iter().map(|&s| map[s as usize]));
        d.theta_i.extend_from_slice(&p.theta_i);
        d.phi_i.extend_from_slice(&p.phi_i);
        d.theta_r.extend_from_slice(&p.theta_r);
        d.phi_r.extend_from_slice(&p.phi_r);
        d.lambda.extend_from_slice(&p.lambda);
        d.pol.extend_from_slice(&p.pol);
        d.brdf.extend_from_slice(&p.brdf);
        d.sigma.extend_from_slice(&p.sigma);
        if !p.sigma_run.is_empty() {
            d.sigma_run.resize(base, f64::NAN);
            d.sigma_run.extend_from_slice(&p.sigma_run);
        }
        let base = base as u32;
        let mut curve_of = Vec::with_capacity(p.index.curves.len());
        for c in p.index.curves {
            let mut key = c.key.expect("curve key set on creation");
            key.sample = map[key.sample as usize];
            curve_of.push(d.join_curve(key, c, base));
        }
        d.index.arrived_dups.extend(
            p.index
                .arrived_dups
                .iter()
                .map(|&(ci, row)| (curve_of[ci as usize], row + base)),
        );
        self.last = None;
        Ok(())
    }

    /// The curves so far as the rows arrived ([`ArrivedCurve`], in order of first row)
    /// and the duplicate rows found as they arrived: (curve, row).
    pub(crate) fn arrived_index(&self) -> (Vec<ArrivedCurve<'_>>, &[(u32, u32)]) {
        let curves = self
            .ds
            .index
            .curves
            .iter()
            .map(|c| ArrivedCurve {
                key: c.key.expect("curve key set on creation"),
                lambda_nm: c.lambda_nm,
                theta_i_deg: c.theta_i_deg,
                in_order: c.in_order,
                rows: &c.rows,
            })
            .collect();
        (curves, &self.ds.index.arrived_dups)
    }

    /// The builder that pushing a part's rows gives, from its columns (each as long
    /// as `brdf`; `sigma_run` empty or as long) and its [`DatasetBuilder::arrived_index`],
    /// read in another wasm instance: for [`DatasetBuilder::append`]. The values are
    /// not checked again (the reader that pushed them did); what the index and the
    /// join look up is: every row's and curve's sample within `samples`, every row in
    /// exactly one curve, each duplicate's curve and row within range.
    ///
    /// # Errors
    /// What does not hold, in words.
    pub(crate) fn from_arrived(
        samples: Vec<Sample>,
        cols: Columns,
        curves: Vec<(CurveKey, f64, f64, bool, Vec<u32>)>,
        dups: Vec<(u32, u32)>,
    ) -> Result<DatasetBuilder, String> {
        let n = cols.brdf.len();
        let lens = [
            cols.sample.len(),
            cols.theta_i.len(),
            cols.phi_i.len(),
            cols.theta_r.len(),
            cols.phi_r.len(),
            cols.lambda.len(),
            cols.pol.len(),
            cols.sigma.len(),
        ];
        if lens.iter().any(|&l| l != n) || !(cols.sigma_run.is_empty() || cols.sigma_run.len() == n)
        {
            return Err(format!("columns of unequal lengths ({lens:?}, brdf {n})"));
        }
        let ns = samples.len();
        if let Some(r) = cols.sample.iter().position(|&s| s as usize >= ns) {
            return Err(format!("row {r}: sample {} of {ns}", cols.sample[r]));
        }
        let mut b = DatasetBuilder::new();
        for s in samples {
            b.add_sample(s)?;
        }
        let mut seen = vec![false; n];
        let mut index = Index::default();
        for (c, (key, lambda_nm, theta_i_deg, in_order, rows)) in curves.into_iter().enumerate() {
            if key.sample as usize >= ns {
                return Err(format!("curve {c}: sample {} of {ns}", key.sample));
            }
            for &r in &rows {
                match seen.get_mut(r as usize) {
                    Some(s @ false) => *s = true,
                    _ => return Err(format!("curve {c}: row {r} of {n}, or listed twice")),
                }
            }
            if index.by_key.insert(key, c as u32).is_some() {
                return Err(format!("curve {c}: the key of an earlier curve"));
            }
            index.curves.push(Curve {
                key: Some(key),
                lambda_nm,
                theta_i_deg,
                rows,
                in_order,
            });
        }
        if let Some(r) = seen.iter().position(|&s| !s) {
            return Err(format!("row {r} is in no curve"));
        }
        let nc = index.curves.len();
        if let Some(&(c, r)) = dups
            .iter()
            .find(|&&(c, r)| c as usize >= nc || r as usize >= n)
        {
            return Err(format!("duplicate row {r} of curve {c}: out of range"));
        }
        index.arrived_dups = dups;
        let samples = std::mem::take(&mut b.ds.samples);
        b.ds = Dataset::with_columns(samples, cols);
        b.ds.index = index;
        Ok(b)
    }

    /// Orders each curve, builds the lookup tables and returns the dataset.
    pub fn finish(mut self) -> Dataset {
        self.ds.finish_index();
        self.ds
    }
}

/// A curve of a [`DatasetBuilder`] as its rows arrived: its key, the λ and θi of its
/// first row, its rows in arrival order, and whether they arrived in order (θr, φr, φi).
pub(crate) struct ArrivedCurve<'a> {
    pub(crate) key: CurveKey,
    pub(crate) lambda_nm: f64,
    pub(crate) theta_i_deg: f64,
    pub(crate) in_order: bool,
    pub(crate) rows: &'a [u32],
}

/// Builds a [`Dataset`] from whole [`Columns`] and their stored curve index (as the
/// binary format stores it: `curve_rows`, the rows of curve 0 in their order, then
/// curve 1's, …; `curve_len`, each curve's number of rows), checking both a step at
/// a time, so that a large dataset can be taken over without a long pause (the
/// explorer's page takes the worker's dataset so) and without indexing it again.
///
/// [`IndexedBuilder::step`] first checks the values, rows in order, as
/// [`DatasetBuilder::push`] does (the same message for the first bad row; φ
/// normalized to [0, 360)), then the index, whole curves in order: the index is
/// taken only if it is the one [`DatasetBuilder`] would build from the rows (every
/// row in exactly one curve, each curve's rows of one key and in order by θr, φr,
/// φi, equal rows in row order, the curves in order of first appearance, no two of
/// one key). The dataset is then equal to the one built by pushing the rows, with
/// the same curves and duplicate rows. Anything else is an error, never a panic.
#[derive(Debug)]
pub struct IndexedBuilder {
    ds: Dataset,
    rows: Vec<u32>,
    /// Where each curve starts in `rows`, and `rows.len()` last.
    starts: Vec<usize>,
    /// Which rows the curves checked so far list.
    seen: Vec<AtomicU64>,
    /// Rows whose values are checked.
    checked: usize,
    /// The curves checked, in order.
    curves: Vec<Curve>,
    /// Their duplicate rows: (curve, row).
    dups: Vec<(u32, u32)>,
    /// The checked curves by key, and the last one's first row (the curves must be in
    /// order of first appearance).
    by_key: rustc_hash::FxHashMap<CurveKey, u32>,
    prev_first: Option<u32>,
}

impl IndexedBuilder {
    /// Takes the columns (each as long as `brdf`; `sigma_run` empty or as long),
    /// the samples they refer to (distinct ids) and the stored curve index. Work:
    /// per curve (and one pass over σ_run), not per row.
    ///
    /// # Errors
    /// Columns of unequal lengths, a sample id twice, or an index whose lengths do
    /// not add up to the rows.
    pub fn new(
        samples: Vec<Sample>,
        cols: Columns,
        curve_rows: Vec<u32>,
        curve_len: &[u32],
    ) -> Result<IndexedBuilder, DataError> {
        let n = cols.brdf.len();
        let lens = [
            ("sample", cols.sample.len()),
            ("theta_i_deg", cols.theta_i.len()),
            ("phi_i_deg", cols.phi_i.len()),
            ("theta_r_deg", cols.theta_r.len()),
            ("phi_r_deg", cols.phi_r.len()),
            ("lambda_nm", cols.lambda.len()),
            ("polarization", cols.pol.len()),
            ("sigma_sr", cols.sigma.len()),
        ];
        let run = cols.sigma_run.len();
        if let Some((name, len)) = lens
            .into_iter()
            .chain((run != 0).then_some(("sigma_run_sr", run)))
            .find(|&(_, len)| len != n)
        {
            return Err(
                DataError::new(format!("column {name} has {len} rows, brdf_sr has {n}"))
                    .with_field(name),
            );
        }
        let mut ids = std::collections::HashSet::with_capacity(samples.len());
        if let Some(s) = samples.iter().find(|s| !ids.insert(s.id.as_str())) {
            return Err(DataError::new(format!(
                "sample \"{}\" is defined twice",
                s.id
            )));
        }
        IndexedBuilder::start(Dataset::with_columns(samples, cols), curve_rows, curve_len)
            .map_err(DataError::new)
    }

    /// The builder of `ds` (its columns, no index yet) with the stored index, its
    /// lengths checked.
    fn start(ds: Dataset, rows: Vec<u32>, lens: &[u32]) -> Result<IndexedBuilder, String> {
        let n = ds.len();
        if rows.len() != n {
            return Err(format!(
                "the curve index lists {} rows, the file has {n}",
                rows.len()
            ));
        }
        let mut starts = Vec::with_capacity(lens.len() + 1);
        let mut at = 0usize;
        for (c, &len) in lens.iter().enumerate() {
            if len == 0 || at + len as usize > n {
                return Err(format!(
                    "curve index: curve {c} has {len} rows after {at} listed, of {n} in all"
                ));
            }
            starts.push(at);
            at += len as usize;
        }
        if at != n {
            return Err(format!(
                "curve index: its {} curves list {at} rows, the file has {n}",
                lens.len()
            ));
        }
        starts.push(n);
        Ok(IndexedBuilder {
            // Which rows are listed (each once: n listed, so none missing means none twice).
            seen: (0..n.div_ceil(64)).map(|_| AtomicU64::new(0)).collect(),
            curves: Vec::with_capacity(lens.len()),
            ds,
            rows,
            starts,
            checked: 0,
            dups: Vec::new(),
            by_key: rustc_hash::FxHashMap::default(),
            prev_first: None,
        })
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.ds.len()
    }

    /// True if there are no rows.
    pub fn is_empty(&self) -> bool {
        self.ds.is_empty()
    }

    /// The work in all, in rows: each row's values checked, then each row of the
    /// index checked (twice the rows).
    pub fn work(&self) -> usize {
        2 * self.len()
    }

    /// The work done so far (see [`IndexedBuilder::work`]).
    pub fn done(&self) -> usize {
        self.checked + self.starts[self.curves.len()]
    }

    /// Does about `max_rows` rows more of the work (see [`IndexedBuilder::work`]):
    /// the values of that many rows, or else the index's next curves up to that
    /// many rows (at least one curve, whole); returns the work done so far.
    ///
    /// # Errors
    /// The first bad value (its row and field, as [`DatasetBuilder::push`] says), or
    /// the first curve of the index that is not the rows' (which curve or row: one
    /// of another key or out of order, out of order of first appearance, or of the
    /// key of an earlier one).
    pub fn step(&mut self, max_rows: usize) -> Result<usize, DataError> {
        let n = self.len();
        let max = max_rows.max(1);
        if self.checked < n {
            let end = self.checked.saturating_add(max).min(n);
            self.check_values(self.checked..end)?;
            self.checked = end;
        } else if self.curves.len() + 1 < self.starts.len() {
            let first = self.curves.len();
            let from = self.starts[first];
            let last = self.starts[first + 1..]
                .iter()
                .position(|&s| s - from > max)
                .map_or(self.starts.len() - 1, |k| (first + k).max(first + 1));
            self.verify_curves(last).map_err(DataError::new)?;
        }
        Ok(self.done())
    }

    /// The dataset, once all the work is done ([`IndexedBuilder::step`] returned
    /// [`IndexedBuilder::work`]).
    ///
    /// # Errors
    /// Work left, or a row listed in two curves.
    pub fn finish(self) -> Result<Dataset, DataError> {
        if self.done() < self.work() {
            return Err(DataError::new(format!(
                "the dataset is checked up to {} of {} (values, then the curve index)",
                self.done(),
                self.work()
            )));
        }
        self.finish_checked().map_err(DataError::new)
    }

    /// Checks the values of `rows` (quick checks over each column, the compiler
    /// vectorizes them; the first bad row then as [`Point::check`] says) and
    /// normalizes their φ.
    // `&` rather than `Range::contains`: no branch per element, so the checks vectorize.
    #[allow(clippy::manual_range_contains)]
    fn check_values(&mut self, rows: std::ops::Range<usize>) -> Result<(), DataError> {
        const MAX: f64 = f64::MAX;
        let d = &self.ds;
        let ns = d.samples.len();
        let finite = |x: f64| x.abs() <= MAX;
        let sigma = |s: f64| s.is_nan() | ((s > 0.0) & (s <= MAX));
        let r = rows.clone();
        let bad = [
            first_bad(&d.sample[r.clone()], |s| (s as usize) < ns),
            first_bad(&d.theta_i[r.clone()], |t| (t >= 0.0) & (t < 90.0)),
            first_bad(&d.phi_i[r.clone()], finite),
            first_bad(&d.theta_r[r.clone()], |t| (t >= -90.0) & (t <= 90.0)),
            first_bad(&d.phi_r[r.clone()], finite),
            first_bad(&d.lambda[r.clone()], |l| (l > 0.0) & (l <= MAX)),
            first_bad(&d.brdf[r.clone()], finite),
            first_bad(&d.sigma[r.clone()], sigma),
            first_bad(d.sigma_run.get(r.clone()).unwrap_or_default(), sigma),
        ];
        if let Some(k) = bad.into_iter().flatten().min() {
            let row = rows.start + k;
            let mut p = d.point(row);
            return Err(match p.check() {
                Err(e) => DataError::new(format!("row {}: {}", row + 1, e.message))
                    .with_field(e.field.csv_name()),
                Ok(()) => DataError::new(format!(
                    "row {}: no sample with index {} (the dataset has {ns})",
                    row + 1,
                    p.sample
                ))
                .with_field(Field::Sample.csv_name()),
            });
        }
        for v in [&mut self.ds.phi_i[rows.clone()], &mut self.ds.phi_r[rows]] {
            if first_bad(v, azimuth_as_stored).is_some() {
                v.iter_mut().for_each(|p| *p = normalize_azimuth_deg(*p));
            }
        }
        Ok(())
    }

    /// Checks the index's curves from the next one up to `last` (excluded), on
    /// every core with the `parallel` feature.
    fn verify_curves(&mut self, last: usize) -> Result<(), String> {
        let (ds, rows, starts, seen) = (&self.ds, &self.rows, &self.starts, &self.seen);
        let check =
            |c: usize| ds.check_stored_curve(c as u32, &rows[starts[c]..starts[c + 1]], seen);
        let first = self.curves.len();
        #[cfg(feature = "parallel")]
        let checked: Vec<_> = {
            use rayon::prelude::*;
            (first..last).into_par_iter().map(check).collect()
        };
        #[cfg(not(feature = "parallel"))]
        let checked: Vec<_> = (first..last).map(check).collect();
        for res in checked {
            let (curve, d, first) = res?;
            let ci = self.curves.len() as u32;
            if self.prev_first.is_some_and(|p| p >= first) {
                return Err(format!(
                    "curve index: curve {ci} (first row {}) is not in order of first appearance",
                    first + 1
                ));
            }
            self.prev_first = Some(first);
            let key = curve.key.expect("curve key set on creation");
            if let Some(old) = self.by_key.insert(key, ci) {
                return Err(format!(
                    "curve index: curves {old} and {ci} have the same sample, polarization, λ and θi"
                ));
            }
            self.dups.extend(d.into_iter().map(|r| (ci, r)));
            self.curves.push(curve);
        }
        Ok(())
    }

    /// The dataset, every curve checked (in order, each against the ones before it):
    /// what is left to check is that no row is listed twice.
    fn finish_checked(self) -> Result<Dataset, String> {
        let IndexedBuilder {
            mut ds,
            rows,
            starts,
            seen,
            curves,
            dups,
            by_key,
            ..
        } = self;
        let n = ds.len();
        let all = |k: usize, w: &AtomicU64| {
            let want = if (k + 1) * 64 <= n {
                u64::MAX
            } else {
                (1u64 << (n % 64)) - 1
            };
            w.load(AtomicOrdering::Relaxed) == want
        };
        if !seen.iter().enumerate().all(|(k, w)| all(k, w)) {
            // A row listed twice: the first one, in curve order, for the message.
            let mut curve_of = vec![u32::MAX; n];
            for (c, w) in starts.windows(2).enumerate() {
                for &r in &rows[w[0]..w[1]] {
                    if curve_of[r as usize] != u32::MAX {
                        return Err(format!(
                            "curve index: row {} is listed in curve {} and in curve {c}",
                            r + 1,
                            curve_of[r as usize]
                        ));
                    }
                    curve_of[r as usize] = c as u32;
                }
            }
        }
        ds.index = Index {
            curves,
            by_key,
            arrived_dups: dups,
            ..Index::default()
        };
        ds.finish_index();
        Ok(ds)
    }
}

/// A φ as the dataset keeps it: in [0, 360), +0 for zero.
pub(crate) fn azimuth_as_stored(p: f64) -> bool {
    ((p > 0.0) & (p < 360.0)) | (p.to_bits() == 0)
}

/// The index of the first element that fails `ok`: whole blocks checked without
/// a branch per element (vectorized), the failing block then searched.
pub(crate) fn first_bad<T: Copy>(v: &[T], ok: impl Fn(T) -> bool) -> Option<usize> {
    const BLOCK: usize = 4096;
    v.chunks(BLOCK).enumerate().find_map(|(k, c)| {
        if c.iter().fold(true, |all, &x| all & ok(x)) {
            None
        } else {
            c.iter().position(|&x| !ok(x)).map(|i| k * BLOCK + i)
        }
    })
}

impl Dataset {
    /// Builds a dataset from samples and points (each range-checked).
    pub fn from_points(
        samples: Vec<Sample>,
        points: impl IntoIterator<Item = Point>,
    ) -> Result<Dataset, DataError> {
        let mut b = DatasetBuilder::new();
        for s in samples {
            b.add_sample(s).map_err(DataError::new)?;
        }
        for (i, p) in points.into_iter().enumerate() {
            b.push(p).map_err(|e| {
                DataError::new(format!("point {i}: {}", e.message)).with_field(e.field.csv_name())
            })?;
        }
        Ok(b.finish())
    }

    /// Puts `row` into its curve (creating the curve on its first row); `last` is the
    /// previous row's curve, returned updated.
    fn index_row(&mut self, row: usize, last: Option<(CurveKey, u32)>) -> (CurveKey, u32) {
        // The previous row's curve, or the next one (a file written λ by λ visits the
        // curves in turn), when this row has its first row's very sample,
        // polarization, λ and θi: the same key without rounding or hashing.
        let (s, p, l, t) = (
            self.sample[row],
            self.pol[row],
            self.lambda[row].to_bits(),
            self.theta_i[row].to_bits(),
        );
        let curves = &self.index.curves;
        let exact = |c: u32| {
            curves.get(c as usize).is_some_and(|cv| {
                cv.lambda_nm.to_bits() == l
                    && cv.theta_i_deg.to_bits() == t
                    && cv.key.is_some_and(|k| k.sample == s && k.polarization == p)
            })
        };
        let hit = last.and_then(|(_, c)| [c, c + 1].into_iter().find(|&c| exact(c)));
        let key = match hit {
            Some(c) => curves[c as usize].key.expect("curve key set on creation"),
            None => CurveKey {
                sample: s,
                polarization: p,
                lambda_key: value_key(self.lambda[row]),
                theta_i_key: value_key(self.theta_i[row]),
            },
        };
        let idx = &mut self.index;
        let ci = match (hit, last) {
            (Some(c), _) => c,
            (None, Some((k, c))) if k == key => c,
            _ => {
                let next = idx.curves.len() as u32;
                let c = *idx.by_key.entry(key).or_insert(next);
                if c == next {
                    idx.curves.push(Curve {
                        key: Some(key),
                        lambda_nm: self.lambda[row],
                        theta_i_deg: self.theta_i[row],
                        rows: Vec::new(),
                        in_order: true,
                    });
                }
                c
            }
        };
        let curve = &idx.curves[ci as usize];
        let prev = curve.rows.last().copied().filter(|_| curve.in_order);
        let order = prev.map(|prev| self.row_order(prev, row as u32));
        let idx = &mut self.index;
        match order {
            Some(Ordering::Equal) => idx.arrived_dups.push((ci, row as u32)),
            Some(Ordering::Greater) => idx.curves[ci as usize].in_order = false,
            Some(Ordering::Less) | None => {}
        }
        idx.curves[ci as usize].rows.push(row as u32);
        (key, ci)
    }

    /// A curve of an appended part (rows numbered from `base` here) joins the curve
    /// of its key, or becomes a new one; returns the curve's index.
    fn join_curve(&mut self, key: CurveKey, mut c: Curve, base: u32) -> u32 {
        for r in &mut c.rows {
            *r += base;
        }
        c.key = Some(key);
        let next = self.index.curves.len() as u32;
        let ci = *self.index.by_key.entry(key).or_insert(next);
        if ci == next {
            self.index.curves.push(c);
            return ci;
        }
        let g = &self.index.curves[ci as usize];
        let (last, first) = (g.rows.last().copied(), c.rows.first().copied());
        let order = match (last, first) {
            (Some(a), Some(b)) if g.in_order => Some((self.row_order(a, b), b)),
            _ => None,
        };
        match order {
            Some((Ordering::Equal, b)) => self.index.arrived_dups.push((ci, b)),
            Some((Ordering::Greater, _)) => self.index.curves[ci as usize].in_order = false,
            _ => {}
        }
        let g = &mut self.index.curves[ci as usize];
        g.in_order &= c.in_order;
        g.rows.extend_from_slice(&c.rows);
        ci
    }

    /// The order of two rows within a curve: by θr, then φr, then φi (each looked
    /// at only when the ones before are equal).
    fn row_order(&self, a: u32, b: u32) -> Ordering {
        let (a, b) = (a as usize, b as usize);
        self.theta_r[a]
            .total_cmp(&self.theta_r[b])
            .then_with(|| self.phi_r[a].total_cmp(&self.phi_r[b]))
            .then_with(|| self.phi_i[a].total_cmp(&self.phi_i[b]))
    }

    /// A dataset of checked columns (see [`Columns`]), its curve index built row
    /// by row as [`DatasetBuilder::push`] builds it.
    pub(crate) fn from_columns(samples: Vec<Sample>, cols: Columns) -> Dataset {
        let mut ds = Dataset::with_columns(samples, cols);
        let mut last = None;
        for row in 0..ds.len() {
            last = Some(ds.index_row(row, last));
        }
        ds.finish_index();
        ds
    }

    /// A dataset of checked columns with a stored curve index: `lens[c]` rows of
    /// curve `c` after those of the curves before it in `rows`. The index is taken
    /// only if it is the one [`Dataset::from_columns`] would build — every row in
    /// exactly one curve, each curve's rows of one key and in order (θr, φr, φi;
    /// equal rows in row order), the curves in order of first appearance, no two
    /// of one key — and the duplicate rows are found on the way. Otherwise the
    /// error says which curve or row disagrees (the first in curve order). Work: one
    /// pass over the listed rows, the curves on every core (the `parallel`
    /// feature), no hashing per row. [`IndexedBuilder`] does the same in steps.
    pub(crate) fn from_columns_indexed(
        samples: Vec<Sample>,
        cols: Columns,
        rows: Vec<u32>,
        lens: &[u32],
    ) -> Result<Dataset, String> {
        let mut b = IndexedBuilder::start(Dataset::with_columns(samples, cols), rows, lens)?;
        b.checked = b.ds.len();
        b.verify_curves(b.starts.len() - 1)?;
        b.finish_checked()
    }

    /// One stored curve `ci` listing `list` (see [`IndexedBuilder`]):
    /// its rows in range, of one key, in order; marked in `seen`. The curve, its
    /// duplicate rows (each row equal to the one before it) and its first row.
    fn check_stored_curve(
        &self,
        ci: u32,
        list: &[u32],
        seen: &[AtomicU64],
    ) -> Result<(Curve, Vec<u32>, u32), String> {
        let n = self.len();
        let row = |r: u32| {
            (r as usize).lt(&n).then_some(r as usize).ok_or_else(|| {
                format!(
                    "curve index: curve {ci} lists row {}, past the file's {n} rows",
                    r as u64 + 1
                )
            })
        };
        let r0 = row(list[0])?;
        let (s0, p0, l0, t0) = (
            self.sample[r0],
            self.pol[r0],
            self.lambda[r0],
            self.theta_i[r0],
        );
        let (lk, tk) = (value_key(l0), value_key(t0));
        let same = |v: f64, v0: f64, k: i64| v.to_bits() == v0.to_bits() || value_key(v) == k;
        let mut dups = Vec::new();
        let (mut first, mut prev) = (list[0], None::<u32>);
        for &r in list {
            let i = row(r)?;
            seen[i / 64].fetch_or(1 << (i % 64), AtomicOrdering::Relaxed);
            if self.sample[i] != s0
                || self.pol[i] != p0
                || !same(self.lambda[i], l0, lk)
                || !same(self.theta_i[i], t0, tk)
            {
                return Err(format!(
                    "curve index: curve {ci} lists row {} and row {}, which have another \
                     sample, polarization, λ or θi",
                    r0 + 1,
                    i + 1
                ));
            }
            if let Some(p) = prev {
                match self.row_order(p, r) {
                    Ordering::Less => {}
                    Ordering::Equal if p < r => dups.push(r),
                    Ordering::Equal if p == r => {
                        return Err(format!(
                            "curve index: row {} is listed twice in curve {ci}",
                            r + 1
                        ));
                    }
                    _ => {
                        return Err(format!(
                            "curve index: curve {ci} lists row {} after row {}, which sorts after it",
                            r + 1,
                            p + 1
                        ));
                    }
                }
            }
            prev = Some(r);
            first = first.min(r);
        }
        let f = first as usize;
        let key = CurveKey {
            sample: s0,
            polarization: p0,
            lambda_key: lk,
            theta_i_key: tk,
        };
        let curve = Curve {
            key: Some(key),
            lambda_nm: self.lambda[f],
            theta_i_deg: self.theta_i[f],
            rows: list.to_vec(),
            in_order: true,
        };
        Ok((curve, dups, first))
    }

    fn with_columns(samples: Vec<Sample>, c: Columns) -> Dataset {
        let sigma_run = if c.sigma_run.iter().all(|s| s.is_nan()) {
            Vec::new()
        } else {
            c.sigma_run
        };
        Dataset {
            samples,
            sample: c.sample,
            theta_i: c.theta_i,
            phi_i: c.phi_i,
            theta_r: c.theta_r,
            phi_r: c.phi_r,
            lambda: c.lambda,
            pol: c.pol,
            brdf: c.brdf,
            sigma: c.sigma,
            sigma_run,
            index: Index::default(),
            duplicates: Vec::new(),
        }
    }

    /// After every row is in its curve ([`Dataset::index_row`]): sorts each curve whose
    /// rows did not arrive in order by θr, φr, φi, collects the duplicate rows and builds
    /// the lookups by sample, analyzer, λ, θi. Work per curve, not per row, when the rows
    /// arrived in order (as a scan writes them), so that the explorer can open a large
    /// dataset in steps of a bounded number of rows without a long last step.
    fn finish_index(&mut self) {
        let mut idx = std::mem::take(&mut self.index);
        idx.by_sample = vec![Vec::new(); self.samples.len()];
        idx.by_pol = Default::default();
        idx.by_lambda.clear();
        idx.by_theta_i.clear();
        // Curves whose rows arrived in order already know their duplicates (the later
        // row of each equal pair); the others are sorted (stably: equal rows keep their
        // order) and scanned here.
        let mut dups: Vec<u32> = std::mem::take(&mut idx.arrived_dups)
            .into_iter()
            .filter(|&(ci, _)| idx.curves[ci as usize].in_order)
            .map(|(_, row)| row)
            .collect();
        for (ci, c) in idx.curves.iter_mut().enumerate() {
            if !c.in_order {
                c.rows.sort_by(|&a, &b| self.row_order(a, b));
                for w in c.rows.windows(2) {
                    if self.row_order(w[0], w[1]).is_eq() {
                        dups.push(w[1]);
                    }
                }
                c.in_order = true;
            }
            let key = c.key.expect("curve key set on creation");
            let ci = ci as u32;
            idx.by_sample[key.sample as usize].push(ci);
            idx.by_pol[crate::polarization::polarization_index(key.polarization)].push(ci);
            idx.by_lambda
                .entry(key.lambda_key)
                .or_insert_with(|| (c.lambda_nm, Vec::new()))
                .1
                .push(ci);
            idx.by_theta_i
                .entry(key.theta_i_key)
                .or_insert_with(|| (c.theta_i_deg, Vec::new()))
                .1
                .push(ci);
        }
        dups.sort_unstable();
        self.duplicates = dups;
        self.index = idx;
    }

    /// Rows that repeat an earlier row's sample, polarization, λ, θi, θr, φr and φi.
    pub fn duplicate_rows(&self) -> &[u32] {
        &self.duplicates
    }
    /// Number of points.
    pub fn len(&self) -> usize {
        self.brdf.len()
    }
    /// True if there are no points.
    pub fn is_empty(&self) -> bool {
        self.brdf.is_empty()
    }
    /// The sample table.
    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }
    /// The index of the sample with this id.
    pub fn sample_by_id(&self, id: &str) -> Option<SampleIdx> {
        self.samples
            .iter()
            .position(|s| s.id == id)
            .map(|i| i as SampleIdx)
    }
    /// One point.
    ///
    /// # Panics
    /// If `row >= self.len()`.
    pub fn point(&self, row: usize) -> Point {
        Point {
            sample: self.sample[row],
            theta_i_deg: self.theta_i[row],
            phi_i_deg: self.phi_i[row],
            theta_r_deg: self.theta_r[row],
            phi_r_deg: self.phi_r[row],
            lambda_nm: self.lambda[row],
            polarization: self.pol[row],
            brdf: self.brdf[row],
            sigma: self.sigma(row),
            sigma_run: self.sigma_run(row),
        }
    }
    /// Every point, in row order.
    pub fn points(&self) -> impl Iterator<Item = Point> + '_ {
        (0..self.len()).map(|r| self.point(r))
    }
    /// Sample index column.
    pub fn sample_column(&self) -> &[SampleIdx] {
        &self.sample
    }
    /// θi column, degrees.
    pub fn theta_i_deg(&self) -> &[f64] {
        &self.theta_i
    }
    /// φi column, degrees in [0, 360).
    pub fn phi_i_deg(&self) -> &[f64] {
        &self.phi_i
    }
    /// θr column, degrees.
    pub fn theta_r_deg(&self) -> &[f64] {
        &self.theta_r
    }
    /// φr column, degrees in [0, 360).
    pub fn phi_r_deg(&self) -> &[f64] {
        &self.phi_r
    }
    /// λ column, nm.
    pub fn lambda_nm(&self) -> &[f64] {
        &self.lambda
    }
    /// Polarization column.
    pub fn polarization(&self) -> &[Polarization] {
        &self.pol
    }
    /// BRDF column, sr⁻¹.
    pub fn brdf(&self) -> &[f64] {
        &self.brdf
    }
    /// σ of one row, if known.
    pub fn sigma(&self, row: usize) -> Option<f64> {
        let s = self.sigma[row];
        if s.is_nan() { None } else { Some(s) }
    }
    /// σ column, sr⁻¹, NaN where a row has none.
    pub fn sigma_column(&self) -> &[f64] {
        &self.sigma
    }
    /// True if any row has a σ.
    pub fn has_sigma(&self) -> bool {
        self.sigma.iter().any(|s| !s.is_nan())
    }
    /// σ_run of one row, if known.
    pub fn sigma_run(&self, row: usize) -> Option<f64> {
        self.sigma_run.get(row).copied().filter(|s| !s.is_nan())
    }
    /// The σ_run column, sr⁻¹, NaN where a row has none; `None` when no row has one.
    pub fn sigma_run_column(&self) -> Option<Vec<f64>> {
        self.has_sigma_run().then(|| {
            let mut c = self.sigma_run.clone();
            c.resize(self.len(), f64::NAN);
            c
        })
    }
    /// True if any row has a σ_run.
    pub fn has_sigma_run(&self) -> bool {
        // The column grows from its first value (push and append never store one of NaN
        // alone), so it is non-empty exactly when a row has one: O(1).
        !self.sigma_run.is_empty()
    }

    /// Distinct wavelengths (nm), ascending.
    pub fn wavelengths_nm(&self) -> Vec<f64> {
        self.index.by_lambda.values().map(|v| v.0).collect()
    }
    /// Distinct θi (degrees), ascending.
    pub fn theta_i_values_deg(&self) -> Vec<f64> {
        self.index.by_theta_i.values().map(|v| v.0).collect()
    }
    /// Distinct polarizations present.
    pub fn polarizations_present(&self) -> Vec<Polarization> {
        Polarization::ALL
            .into_iter()
            .filter(|p| !self.index.by_pol[crate::polarization::polarization_index(*p)].is_empty())
            .collect()
    }
    /// Samples that have at least one point.
    pub fn samples_present(&self) -> Vec<SampleIdx> {
        (0..self.samples.len())
            .filter(|&i| !self.index.by_sample[i].is_empty())
            .map(|i| i as SampleIdx)
            .collect()
    }
    /// Number of curves (distinct (sample, polarization, λ, θi)).
    pub fn curve_count(&self) -> usize {
        self.index.curves.len()
    }

    /// The curve for one (sample, polarization, λ, θi): its rows sorted by θr.
    /// O(1) lookup.
    pub fn curve(
        &self,
        sample: SampleIdx,
        polarization: Polarization,
        lambda_nm: f64,
        theta_i_deg: f64,
    ) -> Option<CurveView<'_>> {
        let key = CurveKey {
            sample,
            polarization,
            lambda_key: value_key(lambda_nm),
            theta_i_key: value_key(theta_i_deg),
        };
        self.index.by_key.get(&key).map(|&c| self.curve_view(c))
    }

    fn curve_view(&self, c: u32) -> CurveView<'_> {
        let c = &self.index.curves[c as usize];
        let key = c.key.expect("curve key set on creation");
        CurveView {
            ds: self,
            key,
            lambda_nm: c.lambda_nm,
            theta_i_deg: c.theta_i_deg,
            rows: &c.rows,
        }
    }

    /// Every curve, in order of first appearance.
    pub fn curves(&self) -> impl Iterator<Item = CurveView<'_>> + '_ {
        (0..self.index.curves.len() as u32).map(|c| self.curve_view(c))
    }

    /// The curves matching a selection. Cost: the number of curves in the most
    /// selective given dimension, plus the result; never a scan of the rows.
    pub fn select_curves(&self, sel: &Selection) -> Vec<CurveView<'_>> {
        let idx = &self.index;
        let mut lists: Vec<&[u32]> = Vec::with_capacity(4);
        if let Some(s) = sel.sample {
            match idx.by_sample.get(s as usize) {
                Some(l) => lists.push(l),
                None => return Vec::new(),
            }
        }
        if let Some(p) = sel.polarization {
            lists.push(&idx.by_pol[crate::polarization::polarization_index(p)]);
        }
        if let Some(l) = sel.lambda_nm {
            match idx.by_lambda.get(&value_key(l)) {
                Some(v) => lists.push(&v.1),
                None => return Vec::new(),
            }
        }
        if let Some(t) = sel.theta_i_deg {
            match idx.by_theta_i.get(&value_key(t)) {
                Some(v) => lists.push(&v.1),
                None => return Vec::new(),
            }
        }
        let lk = sel.lambda_nm.map(value_key);
        let tk = sel.theta_i_deg.map(value_key);
        let matches = |c: u32| {
            let k = idx.curves[c as usize]
                .key
                .expect("curve key set on creation");
            sel.sample.is_none_or(|s| s == k.sample)
                && sel.polarization.is_none_or(|p| p == k.polarization)
                && lk.is_none_or(|l| l == k.lambda_key)
                && tk.is_none_or(|t| t == k.theta_i_key)
        };
        let all: Vec<u32>;
        let base: &[u32] = match lists.iter().min_by_key(|l| l.len()) {
            Some(l) => l,
            None => {
                all = (0..idx.curves.len() as u32).collect();
                &all
            }
        };
        base.iter()
            .copied()
            .filter(|&c| matches(c))
            .map(|c| self.curve_view(c))
            .collect()
    }

    /// The rows matching a selection, curve by curve, each curve sorted by θr.
    pub fn select(&self, sel: &Selection) -> Vec<u32> {
        let curves = self.select_curves(sel);
        let n = curves.iter().map(|c| c.len()).sum();
        let mut out = Vec::with_capacity(n);
        for c in curves {
            out.extend_from_slice(c.rows());
        }
        out
    }

    /// A new dataset with the given rows (in that order) and the samples they use.
    pub fn subset(&self, rows: &[u32]) -> Dataset {
        let mut used = vec![None::<SampleIdx>; self.samples.len()];
        let mut b = DatasetBuilder::with_capacity(rows.len());
        for &r in rows {
            let mut p = self.point(r as usize);
            let s = p.sample as usize;
            let ns = match used[s] {
                Some(ns) => ns,
                None => {
                    let ns = b.ds.samples.len() as SampleIdx;
                    b.ds.samples.push(self.samples[s].clone());
                    b.ids.insert(self.samples[s].id.clone(), ns);
                    used[s] = Some(ns);
                    ns
                }
            };
            p.sample = ns;
            b.push_unchecked(p);
        }
        b.finish()
    }
}

/// One curve: the rows of one (sample, polarization, λ, θi), sorted by θr
/// (then φr, φi).
#[derive(Debug, Clone, Copy)]
pub struct CurveView<'a> {
    ds: &'a Dataset,
    key: CurveKey,
    lambda_nm: f64,
    theta_i_deg: f64,
    rows: &'a [u32],
}

impl<'a> CurveView<'a> {
    /// The curve's key.
    pub fn key(&self) -> CurveKey {
        self.key
    }
    /// Sample index.
    pub fn sample(&self) -> SampleIdx {
        self.key.sample
    }
    /// Polarization.
    pub fn polarization(&self) -> Polarization {
        self.key.polarization
    }
    /// λ (nm) of the curve's first row.
    pub fn lambda_nm(&self) -> f64 {
        self.lambda_nm
    }
    /// θi (degrees) of the curve's first row.
    pub fn theta_i_deg(&self) -> f64 {
        self.theta_i_deg
    }
    /// Row ids, sorted by θr.
    pub fn rows(&self) -> &'a [u32] {
        self.rows
    }
    /// Number of points.
    pub fn len(&self) -> usize {
        self.rows.len()
    }
    /// True if empty (never, for a curve of a dataset).
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }
    /// θr values (degrees), ascending.
    pub fn theta_r_deg(&self) -> Vec<f64> {
        self.rows
            .iter()
            .map(|&r| self.ds.theta_r[r as usize])
            .collect()
    }
    /// BRDF values (sr⁻¹), in θr order.
    pub fn brdf(&self) -> Vec<f64> {
        self.rows
            .iter()
            .map(|&r| self.ds.brdf[r as usize])
            .collect()
    }
    /// σ values, in θr order.
    pub fn sigma(&self) -> Vec<Option<f64>> {
        self.rows
            .iter()
            .map(|&r| self.ds.sigma(r as usize))
            .collect()
    }
    /// σ_run values, in θr order.
    pub fn sigma_run(&self) -> Vec<Option<f64>> {
        self.rows
            .iter()
            .map(|&r| self.ds.sigma_run(r as usize))
            .collect()
    }
    /// The points, in θr order.
    pub fn points(&self) -> impl Iterator<Item = Point> + 'a {
        let ds = self.ds;
        self.rows.iter().map(move |&r| ds.point(r as usize))
    }
}

#[cfg(test)]
mod tests {
    use super::normalize_azimuth_deg;

    /// Azimuths to [0, 360), by hand: the fast path for values already inside, and
    /// the others (negative, 360 and beyond, both zeros, a value that rounds to 360).
    #[test]
    fn azimuths_normalize_to_0_360() {
        let cases: [(f64, f64); 11] = [
            (0.0, 0.0),
            (-0.0, 0.0),
            (180.0, 180.0),
            (359.999_999, 359.999_999),
            (1e-300, 1e-300),
            (360.0, 0.0),
            (720.0, 0.0),
            (370.5, 10.5),
            (-90.0, 270.0),
            (-360.0, 0.0),
            // 360 − 1e-300 rounds to 360: 0, not 360.
            (-1e-300, 0.0),
        ];
        for (phi, want) in cases {
            let got = normalize_azimuth_deg(phi);
            assert_eq!(got.to_bits(), want.to_bits(), "φ = {phi}: {got}");
        }
        assert!(normalize_azimuth_deg(f64::NAN).is_nan());
    }
}
