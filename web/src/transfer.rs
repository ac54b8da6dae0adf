//! Datasets between wasm instances: the explorer parses files and generates the demo in a
//! Web Worker, then hands the result to the page's instance as one `ArrayBuffer`
//! (transferred, not copied, by `postMessage`). The layout is private to the explorer —
//! both ends are this crate — and versioned by its magic:
//!
//! `SPECULA-DS2\n`, u32 LE header length, the header (JSON: samples, point count, whether
//! σ and σ_run are present, the read report's summary, the number of curves when the
//! curve index is carried), then the columns: sample (u16 LE), analyzer (u8: 0 s, 1 p,
//! 2 unpolarized), and θi, φi, θr, φr, λ, BRDF, σ, σ_run (f64 LE; σ and σ_run only when
//! the dataset has them, NaN where unknown); then, when the header gives the number of
//! curves K, the curve index as the `.sdb` format stores it: `curve_rows` (u32 LE, one
//! per row: curve 0's rows in order, then curve 1's, …) and `curve_len` (u32 LE, K). A
//! whole dataset carries its index; a piece of one ([`encode_rows`], an export's) does
//! not. Every piece of one dataset says the same of σ and σ_run (the dataset's, not the
//! piece's).
//!
//! The page opens a transfer in steps ([`Decoder::step`]): the columns and the index
//! are copied in bulk a range of rows at a time, then [`IndexedBuilder`] checks the
//! values and the index a step at a time (the index is taken, not built again). A
//! transfer without an index is built row by row ([`DatasetBuilder::push`]).
//!
//! A batch's curves go from the page to a fitting worker the same way ([`encode_curves`],
//! [`decode_curves`]), not as JSON: `SPECULA-CV1\n`, u32 LE count, then per curve the
//! sample (u32 LE byte length, UTF-8), the analyzer (u8, as above), λ and θi (f64 LE), the
//! points left out of the plane (u64 LE), the point count N (u32 LE), which of σ and σ_run
//! it has (u8: bit 0 σ, bit 1 σ_run), then θr and BRDF (N f64 LE each) and σ and σ_run when
//! present (N f64 LE each, NaN where unknown).

use std::ops::Range;

use serde::{Deserialize, Serialize};
use specula_analysis::{CurveData, CurveId};
use specula_data::{
    Columns, Dataset, DatasetBuilder, IndexedBuilder, Point, Polarization, Sample, le,
    polarization_index,
};

const MAGIC: &[u8] = b"SPECULA-DS2\n";

#[derive(Serialize, Deserialize)]
struct Header {
    samples: Vec<Sample>,
    n: usize,
    sigma: bool,
    #[serde(default)]
    sigma_run: bool,
    summary: String,
    /// The number of curves of the carried curve index; none without one.
    #[serde(default)]
    curves: Option<usize>,
}

/// Encodes `ds` (and the reader's warning summary, shown by the page), with its curve
/// index.
pub fn encode(ds: &Dataset, summary: &str) -> Vec<u8> {
    encode_rows(ds, summary, 0..ds.len())
}

/// Encodes the rows `rows` of `ds` (with all its samples): a piece of the dataset, as the
/// page hands an export to its worker. All the rows: with the curve index.
pub fn encode_rows(ds: &Dataset, summary: &str, rows: Range<usize>) -> Vec<u8> {
    let rows = rows.start.min(ds.len())..rows.end.min(ds.len());
    let n = rows.len();
    let whole = n == ds.len();
    let header = Header {
        samples: ds.samples().to_vec(),
        n,
        sigma: ds.has_sigma(),
        sigma_run: ds.has_sigma_run(),
        summary: summary.to_string(),
        curves: whole.then(|| ds.curve_count()),
    };
    let h = serde_json::to_vec(&header).unwrap_or_default();
    let cols = 6 + usize::from(header.sigma) + usize::from(header.sigma_run);
    let index = header.curves.map_or(0, |k| 4 * (n + k));
    let mut out = Vec::with_capacity(MAGIC.len() + 4 + h.len() + n * (3 + 8 * cols) + index);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&u32::try_from(h.len()).unwrap_or(u32::MAX).to_le_bytes());
    out.extend_from_slice(&h);
    le::put(&mut out, &ds.sample_column()[rows.clone()]);
    out.extend(
        ds.polarization()[rows.clone()]
            .iter()
            .map(|&p| polarization_index(p) as u8),
    );
    for col in [
        ds.theta_i_deg(),
        ds.phi_i_deg(),
        ds.theta_r_deg(),
        ds.phi_r_deg(),
        ds.lambda_nm(),
        ds.brdf(),
    ] {
        le::put(&mut out, &col[rows.clone()]);
    }
    if header.sigma {
        le::put(&mut out, &ds.sigma_column()[rows.clone()]);
    }
    if header.sigma_run {
        let run: Vec<f64> = rows
            .clone()
            .map(|r| ds.sigma_run(r).unwrap_or(f64::NAN))
            .collect();
        le::put(&mut out, &run);
    }
    if whole {
        for c in ds.curves() {
            le::put(&mut out, c.rows());
        }
        let lens: Vec<u32> = ds.curves().map(|c| c.len() as u32).collect();
        le::put(&mut out, &lens);
    }
    out
}

/// The checking stage of the copied columns and index (`lens`: the bytes of `curve_len`).
fn checking(
    samples: &[Sample],
    cols: Columns,
    curve_rows: Vec<u32>,
    lens: &[u8],
) -> Result<Stage, String> {
    let mut curve_len = Vec::with_capacity(lens.len() / 4);
    le::take(&mut curve_len, lens);
    IndexedBuilder::new(samples.to_vec(), cols, curve_rows, &curve_len)
        .map(Stage::Checking)
        .map_err(|e| bad(&e.message))
}

/// Where a decoding is.
#[derive(Debug)]
enum Stage {
    /// Copying the columns and the index (rows copied so far).
    Copying(Columns, Vec<u32>),
    /// Checking them (specula-data).
    Checking(IndexedBuilder),
    /// Without an index: rows pushed one by one.
    Pushing(DatasetBuilder),
}

/// A decoding in progress: [`Decoder::step`] does a chunk of rows at a time, so that the
/// page's thread can open a large dataset across several turns of its event loop.
#[derive(Debug)]
pub struct Decoder {
    bytes: Vec<u8>,
    n: usize,
    sigma: bool,
    sigma_run: bool,
    /// Offsets of the columns in `bytes`: samples, analyzers, then the f64 columns, then
    /// the curve index (with the number of curves) if carried.
    samples_at: usize,
    pols_at: usize,
    f64_at: usize,
    index: Option<(usize, usize)>,
    /// Rows copied (or pushed) so far.
    next: usize,
    stage: Stage,
    samples: Vec<Sample>,
    summary: String,
}

fn bad(what: &str) -> String {
    format!("not an explorer dataset transfer: {what}")
}

impl Decoder {
    /// Checks the header and lengths of what [`encode`] wrote and starts decoding.
    ///
    /// # Errors
    /// A message if the bytes are not such an encoding (wrong magic, truncated).
    pub fn new(bytes: Vec<u8>) -> Result<Decoder, String> {
        let rest = bytes.strip_prefix(MAGIC).ok_or_else(|| bad("magic"))?;
        let (len, rest) = rest
            .split_at_checked(4)
            .ok_or_else(|| bad("truncated header"))?;
        let len = u32::from_le_bytes([len[0], len[1], len[2], len[3]]) as usize;
        let (h, rest) = rest
            .split_at_checked(len)
            .ok_or_else(|| bad("truncated header"))?;
        let header: Header = serde_json::from_slice(h).map_err(|e| bad(&e.to_string()))?;
        let n = header.n;
        let cols = 6 + usize::from(header.sigma) + usize::from(header.sigma_run);
        let body = n.checked_mul(3 + 8 * cols);
        let index = match header.curves {
            Some(k) => n.checked_add(k).and_then(|x| x.checked_mul(4)),
            None => Some(0),
        };
        let want = body.zip(index).and_then(|(a, b)| a.checked_add(b));
        if want != Some(rest.len()) {
            return Err(bad("wrong length"));
        }
        let samples_at = MAGIC.len() + 4 + len;
        let f64_at = samples_at + 3 * n;
        let stage = match header.curves {
            Some(_) => Stage::Copying(
                Columns {
                    sample: Vec::with_capacity(n),
                    theta_i: Vec::with_capacity(n),
                    phi_i: Vec::with_capacity(n),
                    theta_r: Vec::with_capacity(n),
                    phi_r: Vec::with_capacity(n),
                    lambda: Vec::with_capacity(n),
                    pol: Vec::with_capacity(n),
                    brdf: Vec::with_capacity(n),
                    sigma: Vec::with_capacity(n),
                    sigma_run: Vec::with_capacity(if header.sigma_run { n } else { 0 }),
                },
                Vec::with_capacity(n),
            ),
            None => {
                let mut builder = DatasetBuilder::with_capacity(n);
                for s in &header.samples {
                    builder.add_sample(s.clone()).map_err(|e| bad(&e))?;
                }
                Stage::Pushing(builder)
            }
        };
        let index = header.curves.map(|k| (f64_at + 8 * cols * n, k));
        let stage = match (stage, index) {
            // No rows to copy: the (empty) index is checked now.
            (Stage::Copying(cols, rows), Some((at, _))) if n == 0 => {
                checking(&header.samples, cols, rows, &bytes[at..])?
            }
            (stage, _) => stage,
        };
        Ok(Decoder {
            bytes,
            n,
            sigma: header.sigma,
            sigma_run: header.sigma_run,
            samples_at,
            pols_at: samples_at + 2 * n,
            f64_at,
            index,
            next: 0,
            stage,
            samples: header.samples,
            summary: header.summary,
        })
    }

    /// Rows in the dataset.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the dataset has no rows.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The work of opening in all, in rows: a transfer with its index is copied, its
    /// values checked, then its index checked (that at twice the weight: it reads the
    /// columns in the curves' order, about twice the time a row of the others takes), so
    /// that steps of equal work take about equal time; one without an index is pushed a
    /// row at a time (the rows).
    pub fn work(&self) -> usize {
        match &self.stage {
            Stage::Copying(..) | Stage::Checking(_) => 4 * self.n,
            Stage::Pushing(_) => self.n,
        }
    }

    /// The work done so far (of [`Decoder::work`]).
    pub fn progress(&self) -> usize {
        match &self.stage {
            // Values checked (up to n), then rows of the index checked (twice each).
            Stage::Checking(b) => {
                self.n + b.done().min(self.n) + 2 * b.done().saturating_sub(self.n)
            }
            Stage::Copying(..) | Stage::Pushing(_) => self.next,
        }
    }

    /// How far the decoding is, in rows: [`Decoder::len`] once all the work is done.
    pub fn done(&self) -> usize {
        let (all, done) = (self.work(), self.progress());
        if all == 0 {
            return self.n;
        }
        (done as u128 * self.n as u128 / all as u128) as usize
    }

    fn f64_at(&self, col: usize, row: usize) -> f64 {
        let at = self.f64_at + 8 * (col * self.n + row);
        let b = &self.bytes[at..at + 8];
        f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]])
    }

    /// Whether the dataset has σ_run values (so that an export writes its column).
    pub fn has_sigma_run(&self) -> bool {
        self.sigma_run
    }

    /// The samples the rows refer to.
    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }
    /// Row `r` (< [`Decoder::len`]) as a point.
    fn point(&self, r: usize) -> Point {
        let polarization = match self.bytes[self.pols_at + r] {
            0 => Polarization::S,
            1 => Polarization::P,
            _ => Polarization::Unpolarized,
        };
        let sigma = if self.sigma {
            Some(self.f64_at(6, r)).filter(|s| !s.is_nan())
        } else {
            None
        };
        let sigma_run = if self.sigma_run {
            Some(self.f64_at(6 + usize::from(self.sigma), r)).filter(|s| !s.is_nan())
        } else {
            None
        };
        let sa = self.samples_at + 2 * r;
        Point {
            sample: u16::from_le_bytes([self.bytes[sa], self.bytes[sa + 1]]),
            theta_i_deg: self.f64_at(0, r),
            phi_i_deg: self.f64_at(1, r),
            theta_r_deg: self.f64_at(2, r),
            phi_r_deg: self.f64_at(3, r),
            lambda_nm: self.f64_at(4, r),
            polarization,
            brdf: self.f64_at(5, r),
            sigma,
            sigma_run,
        }
    }

    /// Every row as a point, in order, without building a dataset (an export's piece).
    ///
    /// # Errors
    /// A row of a sample the header does not have.
    pub fn points(&self) -> Result<Vec<Point>, String> {
        (0..self.n)
            .map(|r| {
                let p = self.point(r);
                if usize::from(p.sample) < self.samples.len() {
                    Ok(p)
                } else {
                    Err(format!(
                        "not an explorer dataset transfer: row {}: sample {} of {}",
                        r + 1,
                        p.sample,
                        self.samples.len()
                    ))
                }
            })
            .collect()
    }

    /// Does about `max_rows` rows more of the work ([`Decoder::work`]; at least one):
    /// copies rows of every column and of the index, then checks them (see
    /// [`IndexedBuilder::step`], whole curves), or pushes rows, going on from one to the
    /// next within the step; returns the work done so far ([`Decoder::progress`]).
    ///
    /// # Errors
    /// A bad value or index (the encoding was not made by [`encode`]).
    pub fn step(&mut self, max_rows: usize) -> Result<usize, String> {
        let mut left = max_rows.max(1);
        while left > 0 && self.progress() < self.work() {
            let before = self.progress();
            self.step_stage(left)?;
            left = left.saturating_sub(self.progress() - before);
        }
        Ok(self.progress())
    }

    /// Up to `max_rows` rows of the work of the current stage (some: `max_rows` > 0).
    fn step_stage(&mut self, max_rows: usize) -> Result<(), String> {
        let end = self.next.saturating_add(max_rows.max(1)).min(self.n);
        let rows = self.next..end;
        match &mut self.stage {
            Stage::Copying(cols, curve_rows) => {
                let b = &self.bytes;
                let f64s = |col: usize| {
                    let at = self.f64_at + 8 * (col * self.n + rows.start);
                    &b[at..at + 8 * rows.len()]
                };
                let s = self.samples_at;
                le::take(&mut cols.sample, &b[s + 2 * rows.start..s + 2 * end]);
                let codes = &b[self.pols_at + rows.start..self.pols_at + end];
                if let Some(k) = codes.iter().position(|&c| c > 2) {
                    return Err(bad(&format!(
                        "row {}: polarization code {}",
                        rows.start + k + 1,
                        codes[k]
                    )));
                }
                cols.pol.extend(codes.iter().map(|&c| match c {
                    0 => Polarization::S,
                    1 => Polarization::P,
                    _ => Polarization::Unpolarized,
                }));
                for (k, to) in [
                    &mut cols.theta_i,
                    &mut cols.phi_i,
                    &mut cols.theta_r,
                    &mut cols.phi_r,
                    &mut cols.lambda,
                    &mut cols.brdf,
                ]
                .into_iter()
                .enumerate()
                {
                    le::take(to, f64s(k));
                }
                if self.sigma {
                    le::take(&mut cols.sigma, f64s(6));
                } else {
                    cols.sigma.resize(end, f64::NAN);
                }
                if self.sigma_run {
                    le::take(&mut cols.sigma_run, f64s(6 + usize::from(self.sigma)));
                }
                let (at, _) = self.index.unwrap_or_default();
                le::take(curve_rows, &b[at + 4 * rows.start..at + 4 * end]);
                self.next = end;
                if end == self.n {
                    let (cols, rows) = (std::mem::take(cols), std::mem::take(curve_rows));
                    self.stage = checking(&self.samples, cols, rows, &b[at + 4 * end..])?;
                }
            }
            Stage::Checking(builder) => {
                // The index's rows count twice (see `work`).
                let rows = if builder.done() < self.n {
                    max_rows
                } else {
                    max_rows.div_ceil(2)
                };
                builder.step(rows).map_err(|e| bad(&e.message))?;
            }
            Stage::Pushing(builder) => {
                let mut builder = std::mem::take(builder);
                for r in rows {
                    builder
                        .push(self.point(r))
                        .map_err(|e| bad(&format!("row {}: {}", r + 1, e.message)))?;
                }
                self.stage = Stage::Pushing(builder);
                self.next = end;
            }
        }
        Ok(())
    }

    /// The dataset (every step must have been done) and the warning summary.
    ///
    /// # Errors
    /// When work is left, or the index does not hold across curves.
    pub fn finish(self) -> Result<(Dataset, String), String> {
        if self.done() < self.n {
            return Err(format!(
                "the transfer is decoded up to row {} of {}",
                self.done(),
                self.n
            ));
        }
        let ds = match self.stage {
            Stage::Copying(..) => return Err(bad("the columns are not copied")),
            Stage::Checking(b) => b.finish().map_err(|e| bad(&e.message))?,
            Stage::Pushing(b) => b.finish(),
        };
        Ok((ds, self.summary))
    }
}

/// Decodes what [`encode`] wrote: the dataset and the warning summary.
///
/// # Errors
/// A message if the bytes are not such an encoding (wrong magic, truncated, a point out
/// of range).
pub fn decode(bytes: &[u8]) -> Result<(Dataset, String), String> {
    let mut d = Decoder::new(bytes.to_vec())?;
    d.step(usize::MAX)?;
    d.finish()
}

const CURVES_MAGIC: &[u8] = b"SPECULA-CV1\n";

/// A batch's curves as the page hands them to a worker (the layout of the module docs).
pub fn encode_curves(curves: &[CurveData]) -> Vec<u8> {
    let points: usize = curves.iter().map(CurveData::len).sum();
    let mut out = Vec::with_capacity(CURVES_MAGIC.len() + 4 + 40 * curves.len() + 32 * points);
    out.extend_from_slice(CURVES_MAGIC);
    out.extend_from_slice(&(curves.len() as u32).to_le_bytes());
    let optional =
        |v: &[Option<f64>]| -> Vec<f64> { v.iter().map(|x| x.unwrap_or(f64::NAN)).collect() };
    for c in curves {
        let id = &c.id;
        out.extend_from_slice(&(id.sample.len() as u32).to_le_bytes());
        out.extend_from_slice(id.sample.as_bytes());
        out.push(polarization_index(id.polarization) as u8);
        out.extend_from_slice(&id.lambda_nm.to_le_bytes());
        out.extend_from_slice(&id.theta_i_deg.to_le_bytes());
        out.extend_from_slice(&(c.out_of_plane as u64).to_le_bytes());
        out.extend_from_slice(&(c.len() as u32).to_le_bytes());
        let (sigma, run) = (!c.sigma.is_empty(), !c.sigma_run.is_empty());
        out.push(u8::from(sigma) | (u8::from(run) << 1));
        le::put(&mut out, &c.theta_r_deg);
        le::put(&mut out, &c.brdf);
        if sigma {
            le::put(&mut out, &optional(&c.sigma));
        }
        if run {
            le::put(&mut out, &optional(&c.sigma_run));
        }
    }
    out
}

/// The curves of [`encode_curves`]; an error that says which curve and what is wrong for
/// anything else.
///
/// # Errors
/// Another magic, a truncated or overlong buffer, a sample that is not UTF-8, an analyzer
/// code above 2, or σ / σ_run of another length than the curve's points.
pub fn decode_curves(bytes: &[u8]) -> Result<Vec<CurveData>, String> {
    let mut r = Reader { bytes, at: 0 };
    if r.take(CURVES_MAGIC.len(), "the magic")? != CURVES_MAGIC {
        return Err("not a batch of curves (SPECULA-CV1)".to_string());
    }
    let count = r.u32("the curve count")?;
    let mut out = Vec::with_capacity(count.min(bytes.len() / 40));
    for k in 0..count {
        let at = |what: &str| format!("curve {k}: {what}");
        let len = r.u32(&at("the sample's length"))?;
        let sample = std::str::from_utf8(r.take(len, &at("the sample"))?)
            .map_err(|_| at("the sample is not UTF-8"))?
            .to_string();
        let code = r.take(1, &at("the analyzer"))?[0];
        let polarization = *Polarization::ALL
            .get(usize::from(code))
            .ok_or_else(|| at(&format!("analyzer code {code} (0 s, 1 p, 2 unpolarized)")))?;
        let lambda_nm = r.f64(&at("λ"))?;
        let theta_i_deg = r.f64(&at("θi"))?;
        let out_of_plane = usize::try_from(u64::from_le_bytes(
            r.take(8, &at("the out-of-plane count"))?
                .try_into()
                .unwrap_or([0; 8]),
        ))
        .map_err(|_| at("the out-of-plane count is too large"))?;
        let n = r.u32(&at("the point count"))?;
        let flags = r.take(1, &at("the σ flags"))?[0];
        let theta_r_deg = r.f64s(n, &at("θr"))?;
        let brdf = r.f64s(n, &at("BRDF"))?;
        let optional = |v: Vec<f64>| v.into_iter().map(|x| (!x.is_nan()).then_some(x)).collect();
        let sigma = if flags & 1 != 0 {
            optional(r.f64s(n, &at("σ"))?)
        } else {
            Vec::new()
        };
        let sigma_run = if flags & 2 != 0 {
            optional(r.f64s(n, &at("σ_run"))?)
        } else {
            Vec::new()
        };
        let id = CurveId {
            sample,
            polarization,
            lambda_nm,
            theta_i_deg,
        };
        let mut c = CurveData::new(id, theta_r_deg, brdf, sigma).map_err(|e| at(&e.to_string()))?;
        c.sigma_run = sigma_run;
        c.out_of_plane = out_of_plane;
        out.push(c);
    }
    if r.at != bytes.len() {
        return Err(format!("{} bytes after the last curve", bytes.len() - r.at));
    }
    Ok(out)
}

/// A cursor over a buffer whose every read names what it reads.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.bytes.len())
            .ok_or_else(|| format!("{what}: the buffer ends at byte {}", self.bytes.len()))?;
        let out = &self.bytes[self.at..end];
        self.at = end;
        Ok(out)
    }
    fn u32(&mut self, what: &str) -> Result<usize, String> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
    }
    fn f64(&mut self, what: &str) -> Result<f64, String> {
        Ok(self.f64s(1, what)?[0])
    }
    fn f64s(&mut self, n: usize, what: &str) -> Result<Vec<f64>, String> {
        let b = self.take(
            n.checked_mul(8)
                .ok_or_else(|| format!("{what}: too many"))?,
            what,
        )?;
        Ok(b.chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Curves with and without σ, with σ_run, unknown values among them, a sample name out
    /// of ASCII, points out of the plane and an empty curve.
    fn batch() -> Vec<CurveData> {
        let id = |sample: &str, polarization, lambda_nm| CurveId {
            sample: sample.to_string(),
            polarization,
            lambda_nm,
            theta_i_deg: 30.0,
        };
        let mut a = CurveData::new(
            id("3#", Polarization::S, 1550.0),
            vec![-60.0, 0.0, 29.5],
            vec![0.02, 0.5, 12.25],
            vec![Some(0.001), None, Some(0.3)],
        )
        .unwrap();
        a.sigma_run = vec![Some(1e-4), Some(2e-4), None];
        a.out_of_plane = 7;
        let b = CurveData::new(
            id("Probe α", Polarization::Unpolarized, 2400.0),
            vec![10.0, 20.0],
            vec![1.0, f64::MIN_POSITIVE],
            vec![],
        )
        .unwrap();
        let c = CurveData::new(id("", Polarization::P, 1200.0), vec![], vec![], vec![]).unwrap();
        vec![a, b, c]
    }

    #[test]
    fn a_batch_of_curves_comes_back_as_it_went() {
        let curves = batch();
        let bytes = encode_curves(&curves);
        assert_eq!(decode_curves(&bytes).unwrap(), curves);
        assert_eq!(decode_curves(&encode_curves(&[])).unwrap(), []);
        // 12 + 4 bytes, then per curve 4 + name + 1 + 8 + 8 + 8 + 4 + 1 and 8 per value
        // (`CurveData::new` keeps no σ as σ unknown at each point: the second curve's 2).
        let expected = 16 + (34 + 2 + 8 * 12) + (34 + "Probe α".len() + 8 * 6) + 34;
        assert_eq!(bytes.len(), expected);
    }

    #[test]
    fn a_broken_batch_of_curves_is_an_error_that_says_where() {
        let bytes = encode_curves(&batch());
        // Every cut short: an error, never a panic.
        for n in 0..bytes.len() {
            assert!(decode_curves(&bytes[..n]).is_err(), "cut at {n}");
        }
        let err = decode_curves(&bytes[..30]).unwrap_err();
        assert!(err.starts_with("curve 0: "), "{err}");
        let mut longer = bytes.clone();
        longer.push(0);
        assert_eq!(
            decode_curves(&longer).unwrap_err(),
            "1 bytes after the last curve"
        );
        let mut magic = bytes.clone();
        magic[8] = b'X';
        assert!(decode_curves(&magic).unwrap_err().contains("SPECULA-CV1"));
        // Curve 0's analyzer (after the count, the name's length and "3#").
        let mut analyzer = bytes.clone();
        analyzer[16 + 4 + 2] = 3;
        let err = decode_curves(&analyzer).unwrap_err();
        assert!(err.starts_with("curve 0: analyzer code 3"), "{err}");
        // Every flipped byte: an error or a batch of the same shape, never a panic.
        for i in 0..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 0x5a;
            if let Ok(c) = decode_curves(&b) {
                assert_eq!(c.len(), 3, "byte {i}");
            }
        }
    }

    #[test]
    fn a_dataset_survives_the_transfer_exactly() {
        let mut b = DatasetBuilder::new();
        let mut s = Sample::new("A");
        s.ra_um = Some(0.1);
        let a = b.add_sample(s).unwrap();
        let c = b.add_sample(Sample::new("B")).unwrap();
        for (i, pol) in [Polarization::S, Polarization::P, Polarization::Unpolarized]
            .into_iter()
            .enumerate()
        {
            b.push(Point {
                sample: if i == 1 { c } else { a },
                theta_i_deg: 30.0,
                phi_i_deg: 0.0,
                theta_r_deg: 10.0 + i as f64,
                phi_r_deg: 180.0,
                lambda_nm: 1550.0,
                polarization: pol,
                brdf: 0.1 / (i as f64 + 1.0),
                sigma: (i != 2).then_some(0.01),
                sigma_run: (i != 0).then_some(0.02),
            })
            .unwrap();
        }
        let ds = b.finish();
        let (back, summary) = decode(&encode(&ds, "2 warnings")).unwrap();
        assert_eq!(summary, "2 warnings");
        // The same, a row at a time.
        let mut d = Decoder::new(encode(&ds, "")).unwrap();
        assert_eq!(d.len(), 3);
        assert!(
            Decoder::new(encode(&ds, "")).unwrap().finish().is_err(),
            "unfinished"
        );
        while d.done() < d.len() {
            d.step(1).unwrap();
        }
        let (stepped, _) = d.finish().unwrap();
        assert_eq!(
            stepped.points().collect::<Vec<_>>(),
            ds.points().collect::<Vec<_>>()
        );
        assert_eq!(stepped.curve_count(), ds.curve_count());
        assert_eq!(back.samples(), ds.samples());
        assert_eq!(
            back.points().collect::<Vec<_>>(),
            ds.points().collect::<Vec<_>>()
        );
    }

    #[test]
    fn pieces_of_rows_carry_every_sample_and_their_rows() {
        let ds = crate::Figure1::default().dataset().unwrap();
        let all: Vec<Point> = ds.points().collect();
        let mut got = Vec::new();
        for start in (0..ds.len()).step_by(50) {
            let d = Decoder::new(encode_rows(&ds, "", start..start + 50)).unwrap();
            assert_eq!(d.samples(), ds.samples());
            got.extend(d.points().unwrap());
        }
        assert_eq!(got, all);
        // Beyond the end: an empty piece.
        let d = Decoder::new(encode_rows(&ds, "", ds.len() + 5..ds.len() + 9)).unwrap();
        assert!(d.is_empty() && d.points().unwrap().is_empty());
    }

    #[test]
    fn other_bytes_are_refused() {
        assert!(decode(b"id,theta\n").unwrap_err().contains("magic"));
        let mut b = DatasetBuilder::new();
        b.add_sample(Sample::new("A")).unwrap();
        let mut bytes = encode(&b.finish(), "");
        bytes.push(0);
        assert!(decode(&bytes).unwrap_err().contains("length"));
    }

    /// Two samples, both analyzers, two λ; rows out of θr order within their curves,
    /// duplicates, σ on some rows and σ_run on others, φ to normalize.
    fn several_curves() -> Dataset {
        let mut b = DatasetBuilder::new();
        let a = b.add_sample(Sample::new("A")).unwrap();
        let c = b.add_sample(Sample::new("B")).unwrap();
        let mut k = 0u32;
        for lambda_nm in [633.0, 1550.0] {
            for (sample, pol) in [
                (a, Polarization::S),
                (c, Polarization::P),
                (a, Polarization::P),
            ] {
                for theta_r_deg in [20.0, -40.0, 60.0, 20.0, 0.0, 20.0] {
                    k += 1;
                    b.push(Point {
                        sample,
                        theta_i_deg: 30.0,
                        phi_i_deg: if k % 4 == 0 { 360.0 } else { 0.0 },
                        theta_r_deg,
                        phi_r_deg: 180.0,
                        lambda_nm,
                        polarization: pol,
                        brdf: 0.1 * f64::from(k),
                        sigma: (k % 3 != 0).then_some(1e-3 * f64::from(k)),
                        sigma_run: (k % 5 == 0).then_some(2e-3),
                    })
                    .unwrap();
                }
            }
        }
        b.finish()
    }

    fn curves(ds: &Dataset) -> Vec<(u16, Polarization, f64, f64, Vec<u32>)> {
        ds.curves()
            .map(|c| {
                let rows = c.rows().to_vec();
                (
                    c.sample(),
                    c.polarization(),
                    c.lambda_nm(),
                    c.theta_i_deg(),
                    rows,
                )
            })
            .collect()
    }

    fn stepped(bytes: Vec<u8>, rows: usize) -> Result<(Dataset, String), String> {
        let mut d = Decoder::new(bytes)?;
        let mut steps = 0;
        while d.progress() < d.work() {
            let before = d.progress();
            let now = d.step(rows)?;
            assert!(now > before && now == d.progress(), "a step does work");
            steps += 1;
        }
        assert!(
            steps >= d.work() / rows.max(1) / 2,
            "{steps} steps of {rows}"
        );
        d.finish()
    }

    #[test]
    fn a_dataset_and_its_index_arrive_as_built_in_any_steps() {
        let ds = several_curves();
        assert_eq!(ds.curve_count(), 6);
        assert_eq!(ds.duplicate_rows().len(), 12, "θr 20° three times a curve");
        assert!(ds.has_sigma() && ds.has_sigma_run());
        let bytes = encode(&ds, "1 warning");
        // The index is carried: the number of curves in the header.
        let len = u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]) as usize;
        let header: Header = serde_json::from_slice(&bytes[16..16 + len]).unwrap();
        assert_eq!(header.curves, Some(6));
        assert_eq!(header.n, ds.len());
        for rows in [1, 5, 17, 1000] {
            let (back, summary) = stepped(bytes.clone(), rows).unwrap();
            assert_eq!(summary, "1 warning");
            assert_eq!(back, ds, "{rows} rows a step");
            assert_eq!(back.samples(), ds.samples());
            assert_eq!(
                back.points().collect::<Vec<_>>(),
                ds.points().collect::<Vec<_>>()
            );
            assert_eq!(back.curve_count(), ds.curve_count());
            assert_eq!(curves(&back), curves(&ds));
            assert_eq!(back.duplicate_rows(), ds.duplicate_rows());
            assert_eq!(back.sigma_run(4), Some(2e-3));
            assert_eq!(back.sigma(2), None, "σ unknown stays unknown");
        }
        // The same as a dataset built from the rows pushed one by one.
        let rebuilt = Dataset::from_points(ds.samples().to_vec(), ds.points()).unwrap();
        let (back, _) = decode(&bytes).unwrap();
        assert_eq!(curves(&back), curves(&rebuilt));
        // An empty dataset, with its samples.
        let mut b = DatasetBuilder::new();
        b.add_sample(Sample::new("A")).unwrap();
        let (empty, _) = decode(&encode(&b.finish(), "")).unwrap();
        assert!(empty.is_empty() && empty.curve_count() == 0);
        assert_eq!(empty.samples().len(), 1);
    }

    /// The offsets of `curve_rows` and `curve_len` in an encoding of `ds`.
    fn index_at(bytes: &[u8], ds: &Dataset) -> (usize, usize) {
        let lens = bytes.len() - 4 * ds.curve_count();
        (lens - 4 * ds.len(), lens)
    }

    fn set_u32(bytes: &mut [u8], at: usize, v: u32) {
        bytes[at..at + 4].copy_from_slice(&v.to_le_bytes());
    }

    #[test]
    fn a_wrong_or_truncated_transfer_is_refused() {
        let ds = several_curves();
        let good = encode(&ds, "");
        let (rows_at, lens_at) = index_at(&good, &ds);
        let refused = |bytes: Vec<u8>| stepped(bytes, 7).unwrap_err();
        // Two rows of a curve swapped.
        let mut b = good.clone();
        let (r0, r1) = (
            ds.curves().next().unwrap().rows()[0],
            ds.curves().next().unwrap().rows()[1],
        );
        set_u32(&mut b, rows_at, r1);
        set_u32(&mut b, rows_at + 4, r0);
        assert!(refused(b).contains("sorts after it"));
        // A row of the index past the end; a row listed twice.
        let mut b = good.clone();
        set_u32(&mut b, rows_at + 8, 500);
        assert!(refused(b).contains("past the file's 36 rows"));
        let mut b = good.clone();
        set_u32(&mut b, rows_at + 4 * 7, r0);
        assert!(refused(b).contains("curve index"));
        // Curve lengths that do not add up.
        let mut b = good.clone();
        set_u32(&mut b, lens_at, 5);
        assert!(refused(b).contains("curve index"));
        // Truncated, or with a byte more.
        for cut in [1, 4, 4 * ds.curve_count(), 100] {
            assert!(refused(good[..good.len() - cut].to_vec()).contains("wrong length"));
        }
        let mut b = good.clone();
        b.push(0);
        assert!(refused(b).contains("wrong length"));
        // A bad value in the columns, and a bad analyzer code.
        let f64_at = rows_at - 8 * (6 + 2) * ds.len();
        let mut b = good.clone();
        b[f64_at + 8 * 3..f64_at + 8 * 4].copy_from_slice(&f64::NAN.to_le_bytes());
        assert_eq!(
            refused(b),
            "not an explorer dataset transfer: row 4: θi must be a finite number, found NaN"
        );
        let pols_at = f64_at - ds.len();
        let mut b = good.clone();
        b[pols_at + 9] = 7;
        assert!(refused(b).contains("row 10: polarization code 7"));
    }

    /// Every byte of an encoding changed in turn: an error, or a dataset that is the one
    /// its rows make (pushed one by one); never a panic or another index.
    #[test]
    fn no_changed_byte_gives_a_wrong_dataset() {
        let ds = several_curves();
        let good = encode(&ds, "");
        for at in 0..good.len() {
            for flip in [0x01, 0x80, 0xff] {
                let mut b = good.clone();
                b[at] ^= flip;
                if let Ok((got, _)) = stepped(b, 5) {
                    let want = Dataset::from_points(got.samples().to_vec(), got.points()).unwrap();
                    assert_eq!(got, want, "byte {at}");
                    assert_eq!(curves(&got), curves(&want), "byte {at}");
                    assert_eq!(got.duplicate_rows(), want.duplicate_rows(), "byte {at}");
                }
            }
        }
    }
}
