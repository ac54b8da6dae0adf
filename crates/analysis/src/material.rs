//! Material fits: one model fitted to a whole point set of one sample — any θi, φi, θr, φr,
//! λ and analyzer at once, in or out of the plane of incidence — with the parameters shared
//! where physics says they are shared ([`fit_material`]), and the side-by-side comparison
//! with the paper's per-curve fits ([`compare_material`]).
//!
//! ## What is shared
//!
//! A point set is cut into **bands** (one per distinct λ, matched to 10⁻⁶ nm as the
//! dataset's curve index does) and, inside a band, into the dataset's curves
//! (analyzer × θi). By default ([`MaterialSharing::physical`]):
//!
//! * the roughness — m, and m2 (m3) of a second (third) lobe — is **shared** by every angle
//!   and wavelength: it describes the surface's facet slopes, which do not depend on how the
//!   surface is looked at (Cook & Torrance 1982, §2; the paper's Eq. (2) has one m per
//!   sample);
//! * the index n(λ) (and k(λ) with [`crate::FresnelSpec::ComplexNk`]) is **per band**: the
//!   optical constants are a function of λ (Born & Wolf, *Principles of Optics*, §14.1);
//!   with [`crate::FresnelSpec::AluminiumRakic`] it is the Rakić (1998) table at each point's
//!   λ and nothing is fitted;
//! * ρd and ρs (ρs2, ρs3) are **per band**: the diffuse and specular albedos follow the
//!   spectrum of the material (and ρs absorbs what F does not model).
//!
//! Any parameter can be moved between the two with [`MaterialSharing::parse`]
//! (`"rho_s=shared,m=band"`); an unknown name or value is an error listing the valid ones.
//!
//! ## The objective
//!
//! The curve fits' (`fitting.rs`, "The objective"): log residuals r = ln f_model − ln f by
//! default with weights f/σ (σ(ln f) ≈ σ_f/f, JCGM 100:2008 §5.1.2), linear ones with 1/σ;
//! weights only when [`FitConfig::use_sigma`] and every used point has a σ; the run-shared
//! component u_run as one nuisance variable per curve through [`specula_fit::fit_shared`]
//! (generalized least squares with V = diag(σ²) + s sᵀ, the same components as
//! `fitting::shared_components`); the bounds of [`crate::default_bounds`] or
//! [`FitConfig::limits`] (which also hold parameters fixed — in every band). Model values
//! are [`Model::eval`] at each point's [`Geometry`]: the s/p analyzer in the scattered beam's
//! frame, the facet reflection rotated into it out of plane (specula-brdf's Mueller path).
//! The points are prepared once, in pieces of [`PIECE`] spread over the cores: each a
//! [`GeometryScan`] (angles, the angle to the specular direction and the analyzer's weights
//! of R_s and R_p computed once), evaluated with [`Model::eval_points`] — `eval`'s values to
//! rounding, through specula-brdf's one-lobe kernel where the model is of its kind.
//!
//! The Jacobian is analytic: specula-brdf's gradient at any geometry
//! ([`Model::eval_points_with_gradient`]: ∂f/∂ρd, ∂f/∂ρs, ∂f/∂m from D's and G's derivatives,
//! ∂f/∂n, ∂f/∂k through the rotated analyzer's Fresnel factor), each template column placed
//! in its material column — a shared parameter's for every band, a per-band one's for its
//! band's points only — and divided by f for log residuals. One Jacobian costs one scan of
//! the points with the gradient, whatever the number of bands or parameters.
//!
//! ## The start
//!
//! A variable-projection screen, as in the search's ([`crate::search`]): the model is linear
//! in ρd and ρs, so for each m of a log grid over its bounds (the index at the family's
//! template value) each band's (ρd, ρs) ≥ 0 solve the relative-error linear least squares
//! Σ ((ρd/π + ρs Sᵢ − fᵢ)/fᵢ)² (Sᵢ: the lobe with ρs = 1), the true objective ranks the
//! grid, and Levenberg–Marquardt runs from the best [`MATERIAL_STARTS`] local minima of the
//! grid; the lowest SSE is kept.
//!
//! On more than [`START_POINTS`] points the screen and the starts run on every k-th point of
//! each band: they only find the basins, which a uniform subset of tens of thousands of
//! points shows as well as the whole set. The best of their optima — and any other optimum
//! apart from it, so that a ranking by the subset's SSE decides nothing — is then polished
//! by Levenberg–Marquardt on every point, with the fit's tolerances: the result is the
//! whole set's optimum, reached in a few full-size iterations instead of a few dozen
//! ([`MaterialFit::start_points`] says how many points the starts used).
//!
//! ## What is reported
//!
//! [`MaterialFit`]: the shared parameters and each band's, with standard errors and the
//! statistical / systematic split ([`Uncertainty`]); the residuals per θi and per λ
//! ([`ResidualStats`]: count, mean, rms, largest, and χ²/point when weighted).
//! [`MaterialComparison`]: for each θi the per-curve m (mean, spread, range) against the
//! material m, and the drift of the per-curve m with θi (a straight line and its standard
//! error) — which the paper, fitting curves one by one, could not see.
//!
//! The dense Jacobian has (points × parameters) entries; a fit that needs more than
//! [`MAX_JACOBIAN_ENTRIES`] is refused (select fewer bands) rather than exhausting memory.

use core::f64::consts::FRAC_1_PI;
use std::collections::BTreeMap;
use std::ops::Range;

use serde::{Deserialize, Serialize};
use specula_brdf::{BrdfError, Geometry, GeometryScan, Model, ModelParams, Polarization};
use specula_data::{Dataset, SampleIdx, Selection, value_key};
use specula_fit::{FitError, FitOptions, FitReport, Parameter, SharedComponent};

use crate::fitting::{point_weights, shared_component};
use crate::uncertainty::Uncertainty;
use crate::{
    AnalysisError, BatchControl, Choice, CurveId, Exclusions, FitConfig, LOG_FLOOR, ModelSpec,
    PointFilter, ResidualScale, apply_params, fit_curves,
};

/// Largest dense Jacobian (points × parameters) a material fit builds: 2.5·10⁸ entries, 2 GB.
pub const MAX_JACOBIAN_ENTRIES: usize = 250_000_000;

/// Levenberg–Marquardt runs from this many of the screen's best grid points.
pub const MATERIAL_STARTS: usize = 2;

/// Grid points of the start's screen over m.
const SCREEN_M: usize = 24;

/// Most rows of [`MaterialFit::per_theta_i`] with one row per distinct θi (beyond: 1° bins).
pub const THETA_I_ROWS: usize = 90;

/// The screen and the starts run on at most about this many points (every k-th of each
/// band); their optima are then polished on every point.
const START_POINTS: usize = 65_536;

/// A sample's points, any geometry: columns of equal length.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MaterialPoints {
    /// The sample's id.
    pub sample: String,
    /// Incident zenith θi, degrees.
    pub theta_i_deg: Vec<f64>,
    /// Incident azimuth φi, degrees.
    pub phi_i_deg: Vec<f64>,
    /// Reflected zenith θr, degrees (≥ 0 out of plane; signed in plane as the dataset has it).
    pub theta_r_deg: Vec<f64>,
    /// Reflected azimuth φr, degrees.
    pub phi_r_deg: Vec<f64>,
    /// Wavelength, nm.
    pub lambda_nm: Vec<f64>,
    /// Analyzer.
    pub polarization: Vec<Polarization>,
    /// Measured BRDF, sr⁻¹.
    pub brdf: Vec<f64>,
    /// σ of each point, sr⁻¹ (empty: none).
    pub sigma: Vec<Option<f64>>,
    /// The run-shared u_run of each point, sr⁻¹ (empty: none).
    pub sigma_run: Vec<Option<f64>>,
}

impl MaterialPoints {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.brdf.len()
    }

    /// No points.
    pub fn is_empty(&self) -> bool {
        self.brdf.is_empty()
    }

    /// The points of sample `sample` in `ds` that match `sel` (its `sample` field is
    /// replaced by `sample`), every geometry, after `filter` (|θr| ≥ `theta_r_max_deg` and
    /// BRDF < `min_brdf_sr` dropped, as [`PointFilter::apply`] does for a curve); the
    /// number the filter dropped.
    ///
    /// # Errors
    /// [`AnalysisError::InvalidInput`] if `sample` is not in `ds`.
    pub fn from_dataset(
        ds: &Dataset,
        sample: SampleIdx,
        sel: &Selection,
        filter: &PointFilter,
    ) -> Result<(Self, usize), AnalysisError> {
        let id = ds
            .samples()
            .get(sample as usize)
            .ok_or_else(|| {
                AnalysisError::InvalidInput(format!(
                    "material fit: no sample #{sample} (the dataset has {})",
                    ds.samples().len()
                ))
            })?
            .id
            .clone();
        let sel = Selection {
            sample: Some(sample),
            ..*sel
        };
        let rows = ds.select(&sel);
        let with_run = ds.has_sigma_run();
        let mut out = Self {
            sample: id,
            ..Self::default()
        };
        let mut dropped = 0;
        for r in rows {
            let p = ds.point(r as usize);
            if !filter.keeps(p.theta_r_deg, p.brdf) {
                dropped += 1;
                continue;
            }
            out.theta_i_deg.push(p.theta_i_deg);
            out.phi_i_deg.push(p.phi_i_deg);
            out.theta_r_deg.push(p.theta_r_deg);
            out.phi_r_deg.push(p.phi_r_deg);
            out.lambda_nm.push(p.lambda_nm);
            out.polarization.push(p.polarization);
            out.brdf.push(p.brdf);
            out.sigma.push(p.sigma);
            if with_run {
                out.sigma_run.push(p.sigma_run);
            }
        }
        Ok((out, dropped))
    }

    /// The valid cells of the MERL grid's `channels` at their node directions
    /// (`specula_data::resample::merl_cells`), each channel a band at its label λ,
    /// unpolarized, the sample `sample`, the points `filter` keeps; straight from the grid,
    /// without dataset rows (whose curve index would hold a curve per cell: every node
    /// direction has a θi of its own). The same points as
    /// [`MaterialPoints::from_dataset`] of `specula_data::resample::merl_to_dataset`, in the
    /// grid's order. Returns the points and how many `filter` dropped.
    ///
    /// # Errors
    /// A channel beyond 2.
    pub fn from_merl(
        grid: &specula_data::merl::MerlGrid,
        channels: &[usize],
        sample: &str,
        filter: &PointFilter,
    ) -> Result<(Self, usize), AnalysisError> {
        use specula_data::merl::CHANNEL_LABEL_NM;
        let mut out = Self {
            sample: sample.to_string(),
            ..Self::default()
        };
        let mut dropped = 0;
        for &ch in channels {
            let Some(&lambda) = CHANNEL_LABEL_NM.get(ch) else {
                return Err(AnalysisError::InvalidInput(format!(
                    "MERL channel must be 0 (red), 1 (green) or 2 (blue), found {ch}"
                )));
            };
            specula_data::resample::merl_cells(grid, ch, |[ti, pi, tr, pr], f| {
                if !filter.keeps(tr, f) {
                    dropped += 1;
                    return;
                }
                out.theta_i_deg.push(ti);
                out.phi_i_deg.push(pi);
                out.theta_r_deg.push(tr);
                out.phi_r_deg.push(pr);
                out.lambda_nm.push(lambda);
                out.polarization.push(Polarization::Unpolarized);
                out.brdf.push(f);
                out.sigma.push(None);
            });
        }
        Ok((out, dropped))
    }

    fn check(&self) -> Result<(), AnalysisError> {
        let n = self.len();
        let cols = [
            ("theta_i_deg", self.theta_i_deg.len()),
            ("phi_i_deg", self.phi_i_deg.len()),
            ("theta_r_deg", self.theta_r_deg.len()),
            ("phi_r_deg", self.phi_r_deg.len()),
            ("lambda_nm", self.lambda_nm.len()),
            ("polarization", self.polarization.len()),
        ];
        for (name, len) in cols {
            if len != n {
                return Err(AnalysisError::InvalidInput(format!(
                    "material fit: column {name} has {len} values for {n} BRDF values"
                )));
            }
        }
        for (name, len) in [
            ("sigma", self.sigma.len()),
            ("sigma_run", self.sigma_run.len()),
        ] {
            if len != 0 && len != n {
                return Err(AnalysisError::InvalidInput(format!(
                    "material fit: column {name} has {len} values for {n} BRDF values"
                )));
            }
        }
        if n == 0 {
            return Err(AnalysisError::InvalidInput(format!(
                "material fit of sample {:?}: no points",
                self.sample
            )));
        }
        Ok(())
    }
}

/// Whether a parameter is one value for the whole material or one per band.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sharing {
    /// One value for every point.
    Shared,
    /// One value per band (λ).
    Band,
}

/// Which parameters of a model are shared and which are per band.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MaterialSharing {
    /// The per-band parameters, by [`ModelParams::param_names`] name; the others are shared.
    pub per_band: Vec<String>,
}

impl MaterialSharing {
    /// What physics says (the module documentation): the roughness m, m2, m3 shared; the
    /// weights ρd, ρs, ρs2, ρs3 and the index n, k per band.
    pub fn physical(spec: &ModelSpec) -> Self {
        Self {
            per_band: spec
                .template()
                .param_names()
                .iter()
                .filter(|n| !n.starts_with('m'))
                .map(|n| n.to_string())
                .collect(),
        }
    }

    /// [`MaterialSharing::physical`] changed by `text`: comma-separated `NAME=shared` or
    /// `NAME=band` (empty: no change).
    ///
    /// # Errors
    /// A message naming the bad entry and the valid names and values.
    pub fn parse(spec: &ModelSpec, text: &str) -> Result<Self, String> {
        let names = spec.template().param_names();
        let mut s = Self::physical(spec);
        for item in text.split(',').map(str::trim).filter(|t| !t.is_empty()) {
            let Some((name, value)) = item.split_once('=') else {
                return Err(format!(
                    "sharing {item:?}: expected NAME=shared or NAME=band"
                ));
            };
            let (name, value) = (name.trim(), value.trim());
            if !names.contains(&name) {
                return Err(format!(
                    "sharing {item:?}: {} has no parameter {name:?} (its parameters: {})",
                    spec.name(),
                    names.join(", ")
                ));
            }
            let sharing = match value {
                "shared" => Sharing::Shared,
                "band" => Sharing::Band,
                _ => {
                    return Err(format!(
                        "sharing {item:?}: {value:?} is not a sharing (valid: shared, band)"
                    ));
                }
            };
            s.per_band.retain(|n| n != name);
            if sharing == Sharing::Band {
                s.per_band.push(name.to_string());
            }
        }
        s.per_band
            .sort_by_key(|n| names.iter().position(|m| m == n).unwrap_or(usize::MAX));
        Ok(s)
    }

    /// The sharing of `name`.
    pub fn of(&self, name: &str) -> Sharing {
        if self.per_band.iter().any(|n| n == name) {
            Sharing::Band
        } else {
            Sharing::Shared
        }
    }
}

/// One band's model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaterialBand {
    /// λ, nm.
    pub lambda_nm: f64,
    /// Points used.
    pub n_used: usize,
    /// The fitted model at this band (shared and per-band values together).
    pub params: ModelParams,
}

/// Residual statistics of the points of one θi (or one λ), in the fit's residual scale
/// (ln f_model − ln f for log residuals).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResidualStats {
    /// θi, degrees (per-θi statistics) or λ, nm (per-λ statistics).
    pub at: f64,
    /// Points.
    pub n: usize,
    /// Mean residual (a bias of the model at this θi or λ).
    pub mean: f64,
    /// Root-mean-square residual.
    pub rms: f64,
    /// Largest |residual|.
    pub max_abs: f64,
    /// Σ (w r)² / n when the fit is σ-weighted: ≈ 1 where the model fits within σ.
    pub chi2_per_point: Option<f64>,
}

/// The result of a material fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaterialFit {
    /// The sample's id.
    pub sample: String,
    /// [`ModelSpec::name`].
    pub model_name: String,
    /// The model family.
    pub spec: ModelSpec,
    /// Which parameters are per band (the others shared).
    pub sharing: MaterialSharing,
    /// The bands, by increasing λ.
    pub bands: Vec<MaterialBand>,
    /// Residual scale.
    pub scale: ResidualScale,
    /// Whether σ weights were used.
    pub weighted: bool,
    /// Points used.
    pub n_used: usize,
    /// Points left out, by reason ([`Exclusions::out_of_plane`] is always 0: every geometry
    /// is fitted).
    pub excluded: Exclusions,
    /// specula-fit's report: the shared parameters by name (`m`), the per-band ones as
    /// `NAME@λnm` (`rho_d@1550nm`); iterations and evaluations totalled over the starts.
    pub report: FitReport,
    /// Statistical / systematic / combined / expanded uncertainties of the free parameters.
    pub uncertainty: Uncertainty,
    /// Residuals per θi, by increasing θi; in 1° bins (`at` the bin's centre) when the
    /// points have more than [`THETA_I_ROWS`] distinct θi, as a MERL file's node directions.
    pub per_theta_i: Vec<ResidualStats>,
    /// Residuals per λ, by increasing λ.
    pub per_lambda: Vec<ResidualStats>,
    /// Local fits run (the screen's starts).
    pub n_starts: usize,
    /// Points the starts ran on ([`START_POINTS`]; `n_used` when the starts ran on every
    /// point, as below that size).
    #[serde(default)]
    pub start_points: usize,
}

impl MaterialFit {
    /// The fitted value and standard error of the report's parameter `name` (`m`,
    /// `rho_d@1550nm`, …).
    pub fn param(&self, name: &str) -> Option<(f64, Option<f64>)> {
        self.report
            .params
            .iter()
            .find(|p| p.name == name)
            .map(|p| (p.value, p.stderr))
    }

    /// The report's name of parameter `name` of the band at `lambda_nm` (or of the shared
    /// one).
    pub fn param_name(&self, name: &str, lambda_nm: f64) -> String {
        match self.sharing.of(name) {
            Sharing::Shared => name.to_string(),
            Sharing::Band => band_name(name, lambda_nm),
        }
    }
}

fn band_name(name: &str, lambda_nm: f64) -> String {
    format!("{name}@{lambda_nm}nm")
}

/// The prepared problem: points in band order, curve by curve.
struct Problem {
    template: ModelParams,
    /// Template indices of the shared and the per-band parameters.
    shared_idx: Vec<usize>,
    band_idx: Vec<usize>,
    bands: Vec<BandPoints>,
    /// The points in pieces of at most [`PIECE`], in order, none across a band's end: each
    /// a [`GeometryScan`] (angles and analyzer weights computed once).
    pieces: Vec<Piece>,
    theta_i_deg: Vec<f64>,
    y: Vec<f64>,
    target: Vec<f64>,
    sigma: Option<Vec<f64>>,
    /// Per curve: its points and their u_run (all curves have one, or the list is empty).
    shared: Vec<SharedComponent>,
    log: bool,
    excluded: Exclusions,
}

struct BandPoints {
    lambda_nm: f64,
    points: Range<usize>,
    /// Its pieces, indices into [`Problem::pieces`].
    pieces: Range<usize>,
}

/// Points per [`Piece`]: the unit of work spread over the cores.
const PIECE: usize = 1024;

/// Consecutive points of one band, prepared for [`Model::eval_points`].
struct Piece {
    points: Range<usize>,
    set: GeometryScan,
}

impl Problem {
    /// Every `stride`-th point of each band (at least one per band), without the run-shared
    /// components: for the start's screen.
    fn thinned(&self, stride: usize) -> Problem {
        let mut keep: Vec<usize> = Vec::new();
        let mut bands = Vec::with_capacity(self.bands.len());
        let mut pieces = Vec::new();
        for b in &self.bands {
            let (start, first_piece) = (keep.len(), pieces.len());
            for piece in &self.pieces[b.pieces.clone()] {
                let local: Vec<usize> = piece
                    .points
                    .clone()
                    .enumerate()
                    .filter(|&(_, i)| (i - b.points.start) % stride == 0)
                    .map(|(l, _)| l)
                    .collect();
                if local.is_empty() {
                    continue;
                }
                let at = keep.len();
                keep.extend(local.iter().map(|&l| piece.points.start + l));
                pieces.push(Piece {
                    points: at..keep.len(),
                    set: piece.set.gather(&local),
                });
            }
            bands.push(BandPoints {
                lambda_nm: b.lambda_nm,
                points: start..keep.len(),
                pieces: first_piece..pieces.len(),
            });
        }
        let pick = |v: &[f64]| keep.iter().map(|&i| v[i]).collect::<Vec<f64>>();
        Problem {
            template: self.template,
            shared_idx: self.shared_idx.clone(),
            band_idx: self.band_idx.clone(),
            bands,
            pieces,
            theta_i_deg: pick(&self.theta_i_deg),
            y: pick(&self.y),
            target: pick(&self.target),
            sigma: self.sigma.as_deref().map(pick),
            shared: Vec::new(),
            log: self.log,
            excluded: self.excluded,
        }
    }

    fn n_params(&self) -> usize {
        self.shared_idx.len() + self.bands.len() * self.band_idx.len()
    }

    /// The template's flat parameters of band `b` from the material's `p`.
    fn band_params(&self, p: &[f64], b: usize) -> [f64; 8] {
        let mut q = [0.0; 8];
        let t = self.template.params();
        q[..t.len()].copy_from_slice(&t);
        let ns = self.shared_idx.len();
        for (j, &ti) in self.shared_idx.iter().enumerate() {
            q[ti] = p[j];
        }
        let nb = self.band_idx.len();
        for (j, &ti) in self.band_idx.iter().enumerate() {
            q[ti] = p[ns + b * nb + j];
        }
        q
    }

    fn band_model(&self, p: &[f64], b: usize) -> Result<Model, BrdfError> {
        let q = self.band_params(p, b);
        let n = self.template.param_names().len();
        Model::new(apply_params(&self.template, &q[..n]))
    }

    /// Band `b`'s pieces, each with its slice of `out` (`width` entries per point; `out`
    /// covers the band's points).
    fn band_jobs<'a>(
        &'a self,
        b: usize,
        out: &'a mut [f64],
        width: usize,
    ) -> Vec<(&'a Piece, &'a mut [f64])> {
        let band = &self.bands[b];
        let mut rest = out;
        let mut jobs = Vec::with_capacity(band.pieces.len());
        for piece in &self.pieces[band.pieces.clone()] {
            let (mine, tail) = core::mem::take(&mut rest).split_at_mut(piece.points.len() * width);
            jobs.push((piece, mine));
            rest = tail;
        }
        jobs
    }

    /// Model values of band `b` at `p` into `out` (the band's points); NaN for a piece with
    /// an invalid point.
    fn eval_band(&self, p: &[f64], b: usize, out: &mut [f64]) {
        let lambda = self.bands[b].lambda_nm;
        let Ok(model) = self.band_model(p, b) else {
            out.fill(f64::NAN);
            return;
        };
        let run = |(piece, o): &mut (&Piece, &mut [f64])| {
            if model.eval_points(&piece.set, lambda, o).is_err() {
                o.fill(f64::NAN);
            }
        };
        let mut jobs = self.band_jobs(b, out, 1);
        #[cfg(feature = "parallel")]
        {
            use rayon::prelude::*;
            jobs.par_iter_mut().for_each(run);
        }
        #[cfg(not(feature = "parallel"))]
        jobs.iter_mut().for_each(run);
    }

    fn values(&self, p: &[f64], out: &mut [f64]) {
        for (b, band) in self.bands.iter().enumerate() {
            self.eval_band(p, b, &mut out[band.points.clone()]);
        }
    }

    /// The model values into `f` and the Jacobian of the residuals with respect to the
    /// material's parameters into `jac` (row-major, [`Problem::n_params`] per point): the
    /// template's analytic gradient ([`Model::eval_points_with_gradient`]) with each template
    /// column put in its material column — a shared parameter's in one column for every
    /// band, a per-band one's in its band's column only — and, for log residuals, each row
    /// divided by f (∂ ln f/∂p = (∂f/∂p)/f). `false` if a point's value or gradient is not
    /// finite.
    fn values_and_jacobian(&self, p: &[f64], f: &mut [f64], jac: &mut [f64]) -> bool {
        let n = self.n_params();
        let nt = self.template.n_params();
        let ns = self.shared_idx.len();
        let nb = self.band_idx.len();
        // Material column of each template column, per band.
        let mut ok = true;
        let mut jac_rest = jac;
        for (b, band) in self.bands.iter().enumerate() {
            let (jac_band, tail) =
                core::mem::take(&mut jac_rest).split_at_mut(band.points.len() * n);
            jac_rest = tail;
            let Ok(model) = self.band_model(p, b) else {
                return false;
            };
            let mut column = vec![usize::MAX; nt];
            for (k, &ti) in self.shared_idx.iter().enumerate() {
                column[ti] = k;
            }
            for (k, &ti) in self.band_idx.iter().enumerate() {
                column[ti] = ns + b * nb + k;
            }
            let lambda = band.lambda_nm;
            let fb = &mut f[band.points.clone()];
            let mut f_jobs = self.band_jobs(b, fb, 1);
            let mut rows = Vec::with_capacity(f_jobs.len());
            let mut rest = jac_band;
            for (piece, _) in &f_jobs {
                let (mine, tail) = core::mem::take(&mut rest).split_at_mut(piece.points.len() * n);
                rows.push(mine);
                rest = tail;
            }
            let log = self.log;
            let run = |((piece, fo), jo): (&mut (&Piece, &mut [f64]), &mut &mut [f64])| -> bool {
                let mut g = vec![0.0; piece.points.len() * nt];
                if model
                    .eval_points_with_gradient(&piece.set, lambda, fo, &mut g)
                    .is_err()
                {
                    return false;
                }
                jo.fill(0.0);
                for ((row, gi), &fi) in jo
                    .chunks_exact_mut(n)
                    .zip(g.chunks_exact(nt))
                    .zip(fo.iter())
                {
                    let inv = if !log {
                        1.0
                    } else if fi > LOG_FLOOR {
                        1.0 / fi
                    } else {
                        0.0
                    };
                    for (t, &c) in column.iter().enumerate() {
                        row[c] = gi[t] * inv;
                    }
                }
                true
            };
            #[cfg(feature = "parallel")]
            {
                use rayon::prelude::*;
                ok &= f_jobs
                    .par_iter_mut()
                    .zip(rows.par_iter_mut())
                    .map(run)
                    .reduce(|| true, |a, b| a && b);
            }
            #[cfg(not(feature = "parallel"))]
            {
                ok &= f_jobs.iter_mut().zip(rows.iter_mut()).all(run);
            }
        }
        ok
    }

    fn residuals_from(&self, f: &mut [f64]) {
        for (v, t) in f.iter_mut().zip(&self.target) {
            *v = if self.log { v.max(LOG_FLOOR).ln() } else { *v } - t;
        }
    }
}

/// The solver's view of a [`Problem`], with its bounds for the difference steps.
struct Objective<'a> {
    problem: &'a Problem,
    names: Vec<&'static str>,
    bounds: Vec<(f64, f64)>,
}

impl Objective<'_> {
    /// Template name of material parameter `j`, and its band (None: shared).
    fn role(&self, j: usize) -> (&'static str, Option<usize>) {
        let pr = self.problem;
        let ns = pr.shared_idx.len();
        if j < ns {
            (self.names[pr.shared_idx[j]], None)
        } else {
            let nb = pr.band_idx.len();
            (self.names[pr.band_idx[(j - ns) % nb]], Some((j - ns) / nb))
        }
    }
}

impl specula_fit::Model for Objective<'_> {
    fn n_params(&self) -> usize {
        self.problem.n_params()
    }
    fn n_points(&self) -> usize {
        self.problem.y.len()
    }
    fn residuals(&self, p: &[f64], out: &mut [f64]) {
        self.problem.values(p, out);
        self.problem.residuals_from(out);
    }
    fn jacobian(&self, p: &[f64], out: &mut [f64]) -> bool {
        let mut f = vec![0.0; self.problem.y.len()];
        self.problem.values_and_jacobian(p, &mut f, out)
    }
    fn observations(&self) -> Option<&[f64]> {
        Some(&self.problem.target)
    }
}

/// Is the model undefined at this geometry (a zenith at 90°, retro-reflection under the
/// paper's normalization)?
fn undefined(e: &BrdfError) -> bool {
    matches!(
        e,
        BrdfError::ZenithOutOfRange { .. } | BrdfError::SingularGeometry { .. }
    )
}

/// Classifies the points (excluded ones counted), orders them band by band and curve by
/// curve, and checks the bands.
fn prepare(
    pts: &MaterialPoints,
    spec: &ModelSpec,
    sharing: &MaterialSharing,
    cfg: &FitConfig,
) -> Result<Problem, AnalysisError> {
    pts.check()?;
    let template = spec.template();
    let names = template.param_names();
    for n in &sharing.per_band {
        if !names.contains(&n.as_str()) {
            return Err(AnalysisError::InvalidInput(format!(
                "material fit: sharing names {n:?}, which {} does not have (its parameters: {})",
                spec.name(),
                names.join(", ")
            )));
        }
    }
    let model = Model::new(template)?;
    let log = cfg.scale == ResidualScale::Log;
    let mut ex = Exclusions::default();
    // Each usable point's curve (λ key, polarization, θi key), then band by band, curve by
    // curve, each curve in the input's order ((key, index) pairs are unique).
    let mut keyed: Vec<((i64, u8, i64), usize)> = Vec::with_capacity(pts.len());
    for i in 0..pts.len() {
        let f = pts.brdf[i];
        let angles = [
            pts.theta_i_deg[i],
            pts.phi_i_deg[i],
            pts.theta_r_deg[i],
            pts.phi_r_deg[i],
            pts.lambda_nm[i],
        ];
        if !(f.is_finite() && angles.iter().all(|v| v.is_finite())) {
            ex.non_finite += 1;
            continue;
        }
        if log && f <= 0.0 {
            ex.non_positive += 1;
            continue;
        }
        let pol = specula_data::polarization_index(pts.polarization[i]) as u8;
        keyed.push((
            (
                value_key(pts.lambda_nm[i]),
                pol,
                value_key(pts.theta_i_deg[i]),
            ),
            i,
        ));
    }
    keyed.sort_unstable();
    // Whether each point's geometry is usable (one model value per point, on every core).
    let geometry_of = |i: usize| -> Result<Geometry, BrdfError> {
        Geometry::new(
            pts.theta_i_deg[i],
            pts.phi_i_deg[i],
            pts.theta_r_deg[i],
            pts.phi_r_deg[i],
        )
    };
    let usable = |&(_, i): &((i64, u8, i64), usize)| -> Result<bool, BrdfError> {
        let geom = match geometry_of(i) {
            Ok(g) => g,
            Err(e) if undefined(&e) => return Ok(false),
            Err(e) => return Err(e),
        };
        match model.eval(&geom, pts.lambda_nm[i], pts.polarization[i]) {
            Ok(_) => Ok(true),
            Err(e) if undefined(&e) => Ok(false),
            Err(e) => Err(e),
        }
    };
    #[cfg(feature = "parallel")]
    let checked: Vec<Result<bool, BrdfError>> = {
        use rayon::prelude::*;
        keyed.par_iter().map(usable).collect()
    };
    #[cfg(not(feature = "parallel"))]
    let checked: Vec<Result<bool, BrdfError>> = keyed.iter().map(usable).collect();
    let mut kept: Vec<usize> = Vec::with_capacity(keyed.len());
    for (k, ok) in checked.into_iter().enumerate() {
        match ok {
            Ok(true) => kept.push(k),
            Ok(false) => ex.undefined_geometry += 1,
            Err(e) => return Err(AnalysisError::Model(e)),
        }
    }
    let shared_idx: Vec<usize> = (0..names.len())
        .filter(|&j| sharing.of(names[j]) == Sharing::Shared)
        .collect();
    let band_idx: Vec<usize> = (0..names.len())
        .filter(|&j| sharing.of(names[j]) == Sharing::Band)
        .collect();
    let n_band_free = band_idx
        .iter()
        .filter(|&&j| cfg.limits.get(names[j]).fixed.is_none())
        .count();
    let n = kept.len();
    let (mut src, mut theta_i, mut y, mut sigma, mut run) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    let mut bands: Vec<BandPoints> = Vec::new();
    let mut curve_ranges: Vec<Range<usize>> = Vec::new();
    let mut last: Option<(i64, u8, i64)> = None;
    for &k in &kept {
        let (key, i) = keyed[k];
        if last.is_none_or(|l| l.0 != key.0) {
            bands.push(BandPoints {
                lambda_nm: pts.lambda_nm[i],
                points: y.len()..y.len(),
                pieces: 0..0,
            });
        }
        if last != Some(key) {
            curve_ranges.push(y.len()..y.len());
            last = Some(key);
        }
        src.push(i);
        theta_i.push(pts.theta_i_deg[i]);
        y.push(pts.brdf[i]);
        sigma.push(pts.sigma.get(i).copied().flatten());
        run.push(pts.sigma_run.get(i).copied().flatten());
        if let Some(c) = curve_ranges.last_mut() {
            c.end = y.len();
        }
        if let Some(b) = bands.last_mut() {
            b.points.end = y.len();
        }
    }
    // Each band's points in pieces of at most PIECE, prepared on every core.
    let mut cuts: Vec<Range<usize>> = Vec::new();
    for b in &mut bands {
        let first = cuts.len();
        cuts.extend(
            b.points
                .clone()
                .step_by(PIECE)
                .map(|s| s..(s + PIECE).min(b.points.end)),
        );
        b.pieces = first..cuts.len();
    }
    let piece = |r: &Range<usize>| -> Result<Piece, BrdfError> {
        let idx = &src[r.clone()];
        let geoms = idx
            .iter()
            .map(|&i| geometry_of(i))
            .collect::<Result<Vec<_>, _>>()?;
        let pols: Vec<Polarization> = idx.iter().map(|&i| pts.polarization[i]).collect();
        Ok(Piece {
            points: r.clone(),
            set: GeometryScan::new(&geoms, &pols)?,
        })
    };
    #[cfg(feature = "parallel")]
    let pieces: Vec<Piece> = {
        use rayon::prelude::*;
        cuts.par_iter().map(piece).collect::<Result<_, _>>()?
    };
    #[cfg(not(feature = "parallel"))]
    let pieces: Vec<Piece> = cuts.iter().map(piece).collect::<Result<_, _>>()?;
    if y.is_empty() {
        return Err(AnalysisError::TooFewPoints {
            used: 0,
            n_free: shared_idx.len() + band_idx.len(),
            excluded: ex,
        });
    }
    for b in &bands {
        let used = b.points.len();
        if n_band_free > 0 && used <= n_band_free {
            return Err(AnalysisError::InvalidInput(format!(
                "material fit of sample {:?}: the band at {} nm has {used} usable point{} for its \
                 {n_band_free} per-band parameters ({}); it needs more",
                pts.sample,
                b.lambda_nm,
                if used == 1 { "" } else { "s" },
                band_idx
                    .iter()
                    .map(|&j| names[j])
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
    }
    let n_free_total = shared_idx
        .iter()
        .filter(|&&j| cfg.limits.get(names[j]).fixed.is_none())
        .count()
        + bands.len() * n_band_free;
    if y.len() <= n_free_total {
        return Err(AnalysisError::TooFewPoints {
            used: y.len(),
            n_free: n_free_total,
            excluded: ex,
        });
    }
    let n_params = shared_idx.len() + bands.len() * band_idx.len();
    if y.len().saturating_mul(n_params) > MAX_JACOBIAN_ENTRIES {
        return Err(AnalysisError::InvalidInput(format!(
            "material fit of sample {:?}: {} points × {n_params} parameters ({} bands) is a \
             Jacobian beyond {MAX_JACOBIAN_ENTRIES} entries; select fewer wavelengths",
            pts.sample,
            y.len(),
            bands.len()
        )));
    }
    let sigma: Option<Vec<f64>> = (cfg.use_sigma
        && sigma
            .iter()
            .all(|s| s.is_some_and(|s| s.is_finite() && s > 0.0)))
    .then(|| sigma.iter().map(|s| s.unwrap_or(1.0)).collect());
    let run_ok = sigma.is_some()
        && run
            .iter()
            .all(|s| s.is_some_and(|s: f64| s.is_finite() && s >= 0.0));
    let shared = if run_ok {
        let u: Vec<f64> = run.iter().map(|s| s.unwrap_or(0.0)).collect();
        curve_ranges
            .iter()
            .map(|r| shared_component(r.clone(), &u[r.clone()], &y[r.clone()], cfg.scale))
            .collect()
    } else {
        Vec::new()
    };
    let target = if log {
        y.iter().map(|v| v.ln()).collect()
    } else {
        y.clone()
    };
    Ok(Problem {
        template,
        shared_idx,
        band_idx,
        bands,
        pieces,
        theta_i_deg: theta_i,
        y,
        target,
        sigma,
        shared,
        log,
        excluded: ex,
    })
}

/// The screen's starting points, best first: material parameter vectors.
fn screen(pr: &Problem, obj: &Objective<'_>, weights: Option<&[f64]>) -> Vec<Vec<f64>> {
    let names = pr.template.param_names();
    let tp = pr.template.params();
    let n = pr.n_params();
    // The template's values inside the bounds.
    let mut base = vec![0.0; n];
    for (j, b) in base.iter_mut().enumerate() {
        let (name, _) = obj.role(j);
        let ti = names.iter().position(|m| *m == name).unwrap_or(0);
        let (lo, hi) = obj.bounds[j];
        *b = tp[ti].clamp(lo, hi);
    }
    let m_j = (0..n).find(|&j| obj.role(j).0 == "m");
    let (lo, hi) = m_j.map_or((0.005, 2.0), |j| obj.bounds[j]);
    let grid: Vec<f64> = if m_j.is_some_and(|j| obj.bounds[j].0 == obj.bounds[j].1) {
        vec![lo]
    } else {
        let (a, b) = (lo.max(1e-4).ln(), hi.ln());
        (0..SCREEN_M)
            .map(|i| (a + (b - a) * (i as f64 + 0.5) / SCREEN_M as f64).exp())
            .collect()
    };
    let mut scored: Vec<(f64, Vec<f64>)> = Vec::new();
    let mut s = vec![0.0; pr.y.len()];
    let mut r = vec![0.0; pr.y.len()];
    for &m in &grid {
        let mut p = base.clone();
        // A second (third) lobe three (nine) times broader, inside its box.
        for (j, v) in p.iter_mut().enumerate() {
            let (lo, hi) = obj.bounds[j];
            match obj.role(j).0 {
                "m" => *v = m,
                "m2" => *v = (3.0 * m).clamp(lo, hi),
                "m3" => *v = (9.0 * m).clamp(lo, hi),
                _ => {}
            }
        }
        // The lobe alone: ρd = 0, ρs = 1 (a second lobe at a tenth).
        let mut unit = p.clone();
        for (j, v) in unit.iter_mut().enumerate() {
            match obj.role(j).0 {
                "rho_d" => *v = 0.0,
                "rho_s" => *v = 1.0,
                name if name.starts_with("rho_s") => *v = 0.1,
                _ => {}
            }
        }
        pr.values(&unit, &mut s);
        for (b, band) in pr.bands.iter().enumerate() {
            // min Σ ((ρd/π + ρs S − f)/f)²: 2 × 2 normal equations, then the box.
            let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for i in band.points.clone() {
                let (x1, x2) = (FRAC_1_PI / pr.y[i], s[i] / pr.y[i]);
                if !x2.is_finite() {
                    continue;
                }
                a11 += x1 * x1;
                a12 += x1 * x2;
                a22 += x2 * x2;
                b1 += x1;
                b2 += x2;
            }
            let det = a11 * a22 - a12 * a12;
            let (mut rd, mut rs) = if det > 0.0 {
                ((a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det)
            } else {
                (0.0, 0.0)
            };
            if rd < 0.0 || !rd.is_finite() {
                rd = 0.0;
                rs = if a22 > 0.0 { b2 / a22 } else { 1.0 };
            }
            if rs <= 0.0 || !rs.is_finite() {
                rs = 1e-6;
                rd = if a11 > 0.0 { (b1 / a11).max(0.0) } else { 0.0 };
            }
            for (j, v) in p.iter_mut().enumerate() {
                let (name, jb) = obj.role(j);
                if jb.is_some_and(|x| x != b) {
                    continue;
                }
                let (lo, hi) = obj.bounds[j];
                let inside = |v: f64| v.clamp(lo + 1e-6 * (hi - lo), hi - 1e-6 * (hi - lo));
                match name {
                    "rho_d" if jb.is_some() => *v = inside(rd.max(1e-6)),
                    "rho_s" if jb.is_some() => *v = inside(rs),
                    _ => {}
                }
            }
        }
        pr.values(&p, &mut r);
        pr.residuals_from(&mut r);
        let sse: f64 = match weights {
            Some(w) => r.iter().zip(w).map(|(r, w)| (r * w) * (r * w)).sum(),
            None => r.iter().map(|r| r * r).sum(),
        };
        scored.push((if sse.is_finite() { sse } else { f64::INFINITY }, p));
    }
    // Local minima of the grid, best first.
    let k = scored.len();
    let mut minima: Vec<usize> = (0..k)
        .filter(|&i| {
            (i == 0 || scored[i].0 <= scored[i - 1].0)
                && (i + 1 == k || scored[i].0 <= scored[i + 1].0)
        })
        .collect();
    minima.sort_by(|&a, &b| scored[a].0.total_cmp(&scored[b].0));
    minima
        .into_iter()
        .take(MATERIAL_STARTS)
        .map(|i| scored[i].1.clone())
        .collect()
}

/// Fits one model of `spec` to every point of `pts` with the parameters shared as `sharing`
/// says (module documentation), with the objective conventions, bounds and limits of `cfg`
/// (`cfg.search` is not used: the start is the screen above).
///
/// # Errors
/// [`AnalysisError::InvalidInput`] for no points, mismatched columns, a band with no more
/// usable points than its per-band parameters, a sharing naming a parameter the model lacks,
/// or a Jacobian too large; [`AnalysisError::TooFewPoints`] if nothing is usable;
/// [`AnalysisError::Model`] for a λ outside the index table; [`AnalysisError::Fit`] when no
/// start converged.
pub fn fit_material(
    pts: &MaterialPoints,
    spec: &ModelSpec,
    sharing: &MaterialSharing,
    cfg: &FitConfig,
) -> Result<MaterialFit, AnalysisError> {
    let pr = prepare(pts, spec, sharing, cfg)?;
    let names = pr.template.param_names();
    let n = pr.n_params();
    let mut bounds = Vec::with_capacity(n);
    let mut pnames = Vec::with_capacity(n);
    let mut fixed = Vec::with_capacity(n);
    let ns = pr.shared_idx.len();
    for j in 0..n {
        let (ti, band) = if j < ns {
            (pr.shared_idx[j], None)
        } else {
            let nb = pr.band_idx.len();
            (pr.band_idx[(j - ns) % nb], Some((j - ns) / nb))
        };
        let name = names[ti];
        bounds.push(
            cfg.limits
                .bounds(name)
                .map_err(AnalysisError::InvalidInput)?,
        );
        fixed.push(cfg.limits.get(name).fixed);
        pnames.push(match band {
            None => name.to_string(),
            Some(b) => band_name(name, pr.bands[b].lambda_nm),
        });
    }
    let obj = Objective {
        problem: &pr,
        names: names.clone(),
        bounds: bounds.clone(),
    };
    let weights: Option<Vec<f64>> = pr
        .sigma
        .as_ref()
        .map(|s| point_weights(&pr.y, s, cfg.scale));
    // On a large set the screen and the starts run on every k-th point of each band.
    let stride = pr.y.len().div_ceil(START_POINTS).max(1);
    let thin = (stride > 1).then(|| pr.thinned(stride));
    let thin_weights: Option<Vec<f64>> = thin
        .as_ref()
        .and_then(|t| t.sigma.as_ref().map(|s| point_weights(&t.y, s, cfg.scale)));
    let thin_obj = thin.as_ref().map(|t| Objective {
        problem: t,
        names: names.clone(),
        bounds: bounds.clone(),
    });
    let (start_obj, start_weights) = match &thin_obj {
        Some(o) => (o, thin_weights.as_deref()),
        None => (&obj, weights.as_deref()),
    };
    let mut starts = screen(start_obj.problem, start_obj, start_weights);
    for s in &mut starts {
        for (v, f) in s.iter_mut().zip(&fixed) {
            if let Some(f) = f {
                *v = *f;
            }
        }
    }
    let opts = FitOptions {
        multistart: None,
        ..cfg.options
    };
    let mut last_err = None;
    let (mut iterations, mut evals) = (0, 0);
    let n_starts = starts.len();
    let run = |o: &Objective<'_>, w: Option<&[f64]>, s: &Vec<f64>| {
        let params: Vec<Parameter> = (0..n)
            .map(|j| {
                let (lo, hi) = bounds[j];
                let v = s[j].clamp(lo, hi);
                let p = Parameter::new(pnames[j].clone(), v);
                let p = match (lo.is_finite(), hi.is_finite()) {
                    (true, true) => p.with_bounds(lo, hi),
                    (true, false) => p.with_min(lo),
                    (false, true) => p.with_max(hi),
                    (false, false) => p,
                };
                if fixed[j].is_some() { p.fixed() } else { p }
            })
            .collect();
        match specula_fit::fit_shared(o, &params, w, &o.problem.shared, &opts) {
            Err(FitError::IterationLimit { report_so_far }) => Ok(*report_so_far),
            other => other,
        }
    };
    // The starts side by side (each fit's model evaluations spread over the cores too), so
    // that one fit's serial steps overlap the other's.
    let run_all = |o: &Objective<'_>, w: Option<&[f64]>, from: &[Vec<f64>]| {
        #[cfg(feature = "parallel")]
        let results: Vec<Result<FitReport, FitError>> = {
            use rayon::prelude::*;
            from.par_iter().map(|s| run(o, w, s)).collect()
        };
        #[cfg(not(feature = "parallel"))]
        let results: Vec<Result<FitReport, FitError>> = from.iter().map(|s| run(o, w, s)).collect();
        results
    };
    // Each start's optimum (finite SSE), best first; the iterations counted.
    let mut optima = |results: Vec<Result<FitReport, FitError>>| {
        let mut ok = Vec::new();
        for result in results {
            match result {
                Ok(r) if r.sse.is_finite() => {
                    iterations += r.n_iterations;
                    evals += r.n_evals;
                    ok.push(r);
                }
                Ok(r) => {
                    last_err = Some(AnalysisError::InvalidInput(format!(
                        "material fit: non-finite SSE {} from a start",
                        r.sse
                    )));
                }
                Err(e) => last_err = Some(AnalysisError::Fit(e)),
            }
        }
        ok.sort_by(|a, b| a.sse.total_cmp(&b.sse));
        ok
    };
    let mut found = optima(run_all(start_obj, start_weights, &starts));
    if thin.is_some() {
        // Polish the distinct optima on every point.
        let mut polish: Vec<Vec<f64>> = Vec::new();
        for r in &found {
            let v = r.values();
            if polish.iter().all(|p| distinct_optima(p, &v)) {
                polish.push(v);
            }
        }
        found = optima(run_all(&obj, weights.as_deref(), &polish));
    }
    let best = found.into_iter().next();
    let Some(mut report) = best else {
        return Err(last_err.unwrap_or(AnalysisError::NoPeak));
    };
    report.n_iterations = iterations;
    report.n_evals = evals;
    let p = report.values();
    let bands_out = pr
        .bands
        .iter()
        .enumerate()
        .map(|(b, band)| {
            let q = pr.band_params(&p, b);
            Ok(MaterialBand {
                lambda_nm: band.lambda_nm,
                n_used: band.points.len(),
                params: apply_params(&pr.template, &q[..names.len()]),
            })
        })
        .collect::<Result<Vec<_>, AnalysisError>>()?;
    // Residuals at the optimum, per θi and per λ.
    let mut r = vec![0.0; pr.y.len()];
    pr.values(&p, &mut r);
    pr.residuals_from(&mut r);
    let w = weights.as_deref();
    let mut by_ti: BTreeMap<i64, (f64, Vec<usize>)> = BTreeMap::new();
    for (i, &t) in pr.theta_i_deg.iter().enumerate() {
        by_ti
            .entry(value_key(t))
            .or_insert((t, Vec::new()))
            .1
            .push(i);
    }
    if by_ti.len() > THETA_I_ROWS {
        // Not a measured θi grid (a MERL file's node directions: a θi per point): 1° bins.
        let mut bins: BTreeMap<i64, (f64, Vec<usize>)> = BTreeMap::new();
        for (t, idx) in by_ti.into_values() {
            let c = t.round();
            bins.entry(value_key(c))
                .or_insert((c, Vec::new()))
                .1
                .extend(idx);
        }
        by_ti = bins;
    }
    let per_theta_i = by_ti
        .values()
        .map(|(t, idx)| stats(*t, idx.iter().copied(), &r, w))
        .collect();
    let per_lambda = pr
        .bands
        .iter()
        .map(|b| stats(b.lambda_nm, b.points.clone(), &r, w))
        .collect();
    let uncertainty = Uncertainty::of(&report);
    Ok(MaterialFit {
        sample: pts.sample.clone(),
        model_name: spec.name(),
        spec: *spec,
        sharing: sharing.clone(),
        bands: bands_out,
        scale: cfg.scale,
        weighted: report.weighted,
        n_used: pr.y.len(),
        excluded: pr.excluded,
        report,
        uncertainty,
        per_theta_i,
        per_lambda,
        n_starts,
        start_points: start_obj.problem.y.len(),
    })
}

/// Whether two optima of the starts are apart: a parameter differs by more than 10⁻⁶ of
/// its size (two starts that reached one optimum agree to the fit's tolerances, 10⁻⁸).
fn distinct_optima(a: &[f64], b: &[f64]) -> bool {
    a.iter()
        .zip(b)
        .any(|(&x, &y)| (x - y).abs() > 1e-6 * x.abs().max(y.abs()).max(1e-300))
}

fn stats(at: f64, idx: impl Iterator<Item = usize>, r: &[f64], w: Option<&[f64]>) -> ResidualStats {
    let (mut n, mut sum, mut sq, mut max, mut chi) = (0usize, 0.0, 0.0, 0.0f64, 0.0);
    for i in idx {
        n += 1;
        sum += r[i];
        sq += r[i] * r[i];
        max = max.max(r[i].abs());
        if let Some(w) = w {
            chi += (w[i] * r[i]).powi(2);
        }
    }
    let nf = n.max(1) as f64;
    ResidualStats {
        at,
        n,
        mean: sum / nf,
        rms: (sq / nf).sqrt(),
        max_abs: max,
        chi2_per_point: w.map(|_| chi / nf),
    }
}

/// One per-curve fit's roughness, for the comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurveRoughness {
    /// The curve.
    pub id: CurveId,
    /// Fitted m (`None`: the fit failed, see `error`).
    pub m: Option<f64>,
    /// Its standard error.
    pub m_stderr: Option<f64>,
    /// The curve fit's SSE.
    pub sse: Option<f64>,
    /// Why the fit failed.
    pub error: Option<String>,
}

/// One θi of the comparison: the per-curve m against the material m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThetaIComparison {
    /// θi, degrees.
    pub theta_i_deg: f64,
    /// Per-curve fits that converged at this θi (over λ and analyzer).
    pub n_curves: usize,
    /// Per-curve fits that failed.
    pub n_failed: usize,
    /// Mean of the per-curve m.
    pub curve_m_mean: Option<f64>,
    /// Their standard deviation (n − 1).
    pub curve_m_sd: Option<f64>,
    /// Smallest and largest per-curve m.
    pub curve_m_min: Option<f64>,
    /// Largest per-curve m.
    pub curve_m_max: Option<f64>,
    /// The material m (the same on every row).
    pub material_m: f64,
    /// Its standard error.
    pub material_m_stderr: Option<f64>,
    /// The material fit's residuals at this θi.
    pub material_residuals: Option<ResidualStats>,
}

/// The straight line m = a + b·θi through the per-curve m (ordinary least squares).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RoughnessDrift {
    /// Slope b, per degree of θi.
    pub slope_per_deg: f64,
    /// Its standard error (from the scatter about the line).
    pub slope_stderr: f64,
    /// m of the line at the smallest and the largest θi.
    pub m_at_min_theta_i: f64,
    /// m of the line at the largest θi.
    pub m_at_max_theta_i: f64,
    /// |slope| > 3 standard errors: the per-curve m drifts with θi.
    pub significant: bool,
}

/// A material fit beside the per-curve fits of the same model on the same sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaterialComparison {
    /// The material fit.
    pub material: MaterialFit,
    /// Every per-curve fit's m, in the dataset's curve order.
    pub curves: Vec<CurveRoughness>,
    /// Per θi, by increasing θi.
    pub rows: Vec<ThetaIComparison>,
    /// The drift of the per-curve m with θi (`None` with fewer than three converged fits or
    /// one θi).
    pub drift: Option<RoughnessDrift>,
}

/// Fits the material (every point of `sample` matching `sel`, any geometry, after
/// `filter`) and each of its in-plane curves alone (the paper's way; the out-of-plane points
/// are not in any curve; on all cores with the `parallel` feature), with `spec` and `cfg`
/// for both, and compares the roughness per θi.
///
/// # Errors
/// As [`fit_material`].
pub fn compare_material(
    ds: &Dataset,
    sample: SampleIdx,
    sel: &Selection,
    filter: &PointFilter,
    spec: &ModelSpec,
    sharing: &MaterialSharing,
    cfg: &FitConfig,
) -> Result<MaterialComparison, AnalysisError> {
    let (pts, _) = MaterialPoints::from_dataset(ds, sample, sel, filter)?;
    let material = fit_material(&pts, spec, sharing, cfg)?;
    let sel = Selection {
        sample: Some(sample),
        ..*sel
    };
    let mut cs = crate::curves(ds, &sel);
    for c in &mut cs {
        filter.apply(c);
    }
    cs.retain(|c| !c.is_empty());
    let out = fit_curves(&cs, spec, cfg, &BatchControl::none());
    let curves: Vec<CurveRoughness> = cs
        .iter()
        .zip(&out.results)
        .map(|(c, r)| match r {
            Some(Ok(f)) => {
                let p = f.report.params.iter().find(|p| p.name == "m");
                CurveRoughness {
                    id: c.id.clone(),
                    m: Some(f.params.lobe.m),
                    m_stderr: p.and_then(|p| p.stderr),
                    sse: Some(f.report.sse),
                    error: None,
                }
            }
            Some(Err(e)) => CurveRoughness {
                id: c.id.clone(),
                m: None,
                m_stderr: None,
                sse: None,
                error: Some(e.to_string()),
            },
            None => CurveRoughness {
                id: c.id.clone(),
                m: None,
                m_stderr: None,
                sse: None,
                error: Some("cancelled".into()),
            },
        })
        .collect();
    let (material_m, material_m_stderr) = material.param("m").unwrap_or((f64::NAN, None));
    let mut by_ti: BTreeMap<i64, (f64, Vec<&CurveRoughness>)> = BTreeMap::new();
    for c in &curves {
        by_ti
            .entry(value_key(c.id.theta_i_deg))
            .or_insert((c.id.theta_i_deg, Vec::new()))
            .1
            .push(c);
    }
    let rows = by_ti
        .values()
        .map(|(t, list)| {
            let ms: Vec<f64> = list.iter().filter_map(|c| c.m).collect();
            let k = ms.len();
            let mean = (k > 0).then(|| ms.iter().sum::<f64>() / k as f64);
            let sd = mean.filter(|_| k > 1).map(|mu| {
                (ms.iter().map(|m| (m - mu).powi(2)).sum::<f64>() / (k - 1) as f64).sqrt()
            });
            ThetaIComparison {
                theta_i_deg: *t,
                n_curves: k,
                n_failed: list.len() - k,
                curve_m_mean: mean,
                curve_m_sd: sd,
                curve_m_min: ms.iter().copied().reduce(f64::min),
                curve_m_max: ms.iter().copied().reduce(f64::max),
                material_m,
                material_m_stderr,
                material_residuals: material
                    .per_theta_i
                    .iter()
                    .find(|s| value_key(s.at) == value_key(*t))
                    .cloned(),
            }
        })
        .collect();
    let xy: Vec<(f64, f64)> = curves
        .iter()
        .filter_map(|c| c.m.map(|m| (c.id.theta_i_deg, m)))
        .collect();
    Ok(MaterialComparison {
        material,
        curves,
        rows,
        drift: drift(&xy),
    })
}

/// Ordinary least squares m = a + b θi and the standard error of b,
/// s_b = √(Σ e² / (n − 2) / Σ (θ − θ̄)²) (e.g. Draper & Smith, *Applied Regression
/// Analysis*, §1.4).
fn drift(xy: &[(f64, f64)]) -> Option<RoughnessDrift> {
    let n = xy.len();
    if n < 3 {
        return None;
    }
    let nf = n as f64;
    let mx = xy.iter().map(|p| p.0).sum::<f64>() / nf;
    let my = xy.iter().map(|p| p.1).sum::<f64>() / nf;
    let sxx: f64 = xy.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let sxy: f64 = xy.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let b = sxy / sxx;
    let a = my - b * mx;
    let see: f64 = xy.iter().map(|p| (p.1 - a - b * p.0).powi(2)).sum();
    let sb = (see / (nf - 2.0) / sxx).sqrt();
    let (lo, hi) = xy
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
            (l.min(p.0), h.max(p.0))
        });
    Some(RoughnessDrift {
        slope_per_deg: b,
        slope_stderr: sb,
        m_at_min_theta_i: a + b * lo,
        m_at_max_theta_i: a + b * hi,
        significant: b.abs() > 3.0 * sb,
    })
}

impl MaterialFit {
    /// The fit as text: the shared parameters, each band's, and the residuals per θi.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut o = String::new();
        let _ = writeln!(
            o,
            "material fit of sample {} — {} ({} residuals, {}; {} points in {} bands, excluded: {}; SSE {:.6e})",
            self.sample,
            self.model_name,
            self.scale.name(),
            if self.weighted {
                "σ-weighted"
            } else {
                "unweighted"
            },
            self.n_used,
            self.bands.len(),
            self.excluded,
            self.report.sse
        );
        let _ = writeln!(o, "{:<22} {:>14} {:>12}", "parameter", "value", "stderr");
        for p in &self.report.params {
            let _ = writeln!(
                o,
                "{:<22} {:>14.7} {:>12}{}",
                p.name,
                p.value,
                p.stderr.map_or("-".into(), |s| format!("{s:.3e}")),
                if p.fixed {
                    " (fixed)"
                } else if p.at_bound {
                    " (at bound)"
                } else {
                    ""
                }
            );
        }
        let _ = writeln!(o, "residuals per θi:");
        let _ = writeln!(
            o,
            "{:>8} {:>7} {:>11} {:>11} {:>11} {:>10}",
            "θi/°", "points", "mean", "rms", "max |r|", "χ²/point"
        );
        for s in &self.per_theta_i {
            let _ = writeln!(
                o,
                "{:>8.2} {:>7} {:>11.3e} {:>11.3e} {:>11.3e} {:>10}",
                s.at,
                s.n,
                s.mean,
                s.rms,
                s.max_abs,
                s.chi2_per_point.map_or("-".into(), |c| format!("{c:.3}"))
            );
        }
        o
    }
}

impl MaterialComparison {
    /// Per θi: per-curve m (mean ± sd, range, fits) against the material m, and the drift.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut o = self.material.table();
        let _ = writeln!(
            o,
            "per-curve m against the material m ({} per-curve fits):",
            self.curves.len()
        );
        let _ = writeln!(
            o,
            "{:>8} {:>6} {:>11} {:>10} {:>11} {:>11} {:>11} {:>10}",
            "θi/°", "fits", "curve m", "sd", "min", "max", "material m", "stderr"
        );
        let f = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.5}"));
        for r in &self.rows {
            let _ = writeln!(
                o,
                "{:>8.2} {:>6} {:>11} {:>10} {:>11} {:>11} {:>11.5} {:>10}",
                r.theta_i_deg,
                if r.n_failed > 0 {
                    format!("{}+{}✗", r.n_curves, r.n_failed)
                } else {
                    r.n_curves.to_string()
                },
                f(r.curve_m_mean),
                f(r.curve_m_sd),
                f(r.curve_m_min),
                f(r.curve_m_max),
                r.material_m,
                r.material_m_stderr
                    .map_or("-".into(), |s| format!("{s:.2e}"))
            );
        }
        match &self.drift {
            Some(d) => {
                let _ = writeln!(
                    o,
                    "per-curve m drift: {:+.3e} ± {:.1e} per degree of θi (m {:.5} → {:.5}){}",
                    d.slope_per_deg,
                    d.slope_stderr,
                    d.m_at_min_theta_i,
                    d.m_at_max_theta_i,
                    if d.significant {
                        " — significant (> 3σ)"
                    } else {
                        " — not significant"
                    }
                );
            }
            None => {
                let _ = writeln!(o, "per-curve m drift: not determined (too few fits or θi)");
            }
        }
        o
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use specula_brdf::Distribution;

    /// Points in and out of plane, both analyzers, two bands and two θi, with the BRDF of
    /// `truth` at 1300 nm and 1600 nm.
    fn two_band_points(truth: &Model) -> MaterialPoints {
        let mut pts = MaterialPoints {
            sample: "x".into(),
            ..MaterialPoints::default()
        };
        for lambda in [1300.0, 1600.0] {
            for (ti, tr, pr) in [
                (30.0, 10.0, 180.0),
                (30.0, 30.0, 180.0),
                (30.0, 50.0, 0.0),
                (30.0, 40.0, 90.0),
                (30.0, -20.0, 180.0),
                (60.0, 60.0, 180.0),
                (60.0, 30.0, 45.0),
                (60.0, 70.0, 200.0),
            ] {
                for pol in [Polarization::S, Polarization::P] {
                    let g = Geometry::new(ti, 0.0, tr, pr).unwrap();
                    pts.theta_i_deg.push(ti);
                    pts.phi_i_deg.push(0.0);
                    pts.theta_r_deg.push(tr);
                    pts.phi_r_deg.push(pr);
                    pts.lambda_nm.push(lambda);
                    pts.polarization.push(pol);
                    pts.brdf.push(truth.eval(&g, lambda, pol).unwrap());
                }
            }
        }
        pts
    }

    /// The pieces' values are the general path's ([`Model::eval`]) at every point, in and
    /// out of plane.
    #[test]
    fn the_pieces_give_the_general_paths_values() {
        let spec = ModelSpec::paper(Distribution::Beckmann);
        let truth = Model::new(ModelParams::paper(
            Distribution::Beckmann,
            0.02,
            0.8,
            0.2,
            1.7,
        ))
        .unwrap();
        let pts = two_band_points(&truth);
        let sharing = MaterialSharing::parse(&spec, "rho_d=shared,rho_s=shared,n=shared").unwrap();
        let pr = prepare(&pts, &spec, &sharing, &FitConfig::default()).unwrap();
        assert_eq!(pr.y.len(), pts.len());
        assert_eq!(pr.bands.len(), 2);
        // Shared: m, ρd, ρs, n in template order (ρd, ρs, m, n).
        let p = [0.02, 0.8, 0.2, 1.7];
        let mut f = vec![0.0; pr.y.len()];
        pr.values(&p, &mut f);
        for (i, (v, y)) in f.iter().zip(&pr.y).enumerate() {
            assert!((v - y).abs() <= 1e-12 * y, "point {i}: {v} vs {y}");
        }
    }

    /// The material Jacobian (the template's analytic gradient placed in shared and per-band
    /// columns, divided by f for log residuals) against central differences of the residuals,
    /// computed here.
    #[test]
    fn the_material_jacobian_equals_differences_of_the_residuals() {
        let spec = ModelSpec::paper(Distribution::Beckmann);
        let truth = Model::new(ModelParams::paper(
            Distribution::Beckmann,
            0.02,
            0.8,
            0.2,
            1.7,
        ))
        .unwrap();
        let pts = two_band_points(&truth);
        for scale in [ResidualScale::Log, ResidualScale::Linear] {
            let cfg = FitConfig {
                scale,
                ..FitConfig::default()
            };
            let pr = prepare(&pts, &spec, &MaterialSharing::physical(&spec), &cfg).unwrap();
            // m shared; (ρd, ρs, n) per band: 1 + 2 × 3.
            let n = pr.n_params();
            assert_eq!(n, 7);
            let p = [0.25, 0.03, 0.7, 1.6, 0.01, 0.9, 1.8];
            let m = pr.y.len();
            let (mut f, mut jac) = (vec![0.0; m], vec![0.0; m * n]);
            assert!(pr.values_and_jacobian(&p, &mut f, &mut jac));
            let residuals = |q: &[f64]| {
                let mut r = vec![0.0; m];
                pr.values(q, &mut r);
                pr.residuals_from(&mut r);
                r
            };
            for j in 0..n {
                let h = 1e-6 * p[j];
                let (mut up, mut down) = (p.to_vec(), p.to_vec());
                up[j] += h;
                down[j] -= h;
                let (ru, rd) = (residuals(&up), residuals(&down));
                for i in 0..m {
                    let fd = (ru[i] - rd[i]) / (2.0 * h);
                    let scale_i = if scale == ResidualScale::Log {
                        1.0
                    } else {
                        f[i] / p[j]
                    };
                    assert!(
                        (jac[i * n + j] - fd).abs() <= 1e-6 * (fd.abs() + scale_i.abs() * 1e-3),
                        "{scale:?} ∂r{i}/∂p{j}: {} vs {fd}",
                        jac[i * n + j]
                    );
                }
            }
            // A per-band column is zero outside its band.
            let b0 = pr.bands[0].points.clone();
            for i in b0 {
                for j in [4, 5, 6] {
                    assert_eq!(jac[i * n + j], 0.0);
                }
            }
        }
    }

    /// The screen's thinned problem keeps every `stride`-th point of each band, with its values.
    #[test]
    fn the_thinned_problem_keeps_every_kth_point_of_each_band() {
        let spec = ModelSpec::paper(Distribution::Beckmann);
        let truth = Model::beckmann(0.02, 0.8, 0.2, 1.7).unwrap();
        let pts = two_band_points(&truth);
        let pr = prepare(
            &pts,
            &spec,
            &MaterialSharing::physical(&spec),
            &FitConfig::default(),
        )
        .unwrap();
        let thin = pr.thinned(3);
        // 16 points per band → indices 0, 3, …, 15 of each: 6 per band.
        assert_eq!(thin.bands.len(), 2);
        assert_eq!(thin.bands[0].points, 0..6);
        assert_eq!(thin.bands[1].points, 6..12);
        let keep: Vec<usize> = (0..16).step_by(3).chain((16..32).step_by(3)).collect();
        let p = [0.02, 0.8, 1.7, 0.02, 0.8, 1.7, 0.2];
        let p = {
            // Template order per band: shared m first, then (ρd, ρs, n) per band.
            let mut q = vec![p[6]];
            q.extend_from_slice(&p[..6]);
            q
        };
        let (mut all, mut some) = (vec![0.0; pr.y.len()], vec![0.0; thin.y.len()]);
        pr.values(&p, &mut all);
        thin.values(&p, &mut some);
        for (k, &i) in keep.iter().enumerate() {
            assert_eq!(thin.y[k], pr.y[i]);
            assert!((some[k] - all[i]).abs() <= 1e-15 * all[i]);
        }
    }
}
