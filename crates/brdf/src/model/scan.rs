//! The fast kernel of [`Model::eval_scan`] and [`Model::eval_scan_with_gradient`] for the
//! common one-lobe model of a fit: one lobe, no coherent term, V-cavity shadowing, either
//! normalization, any distribution, index and analyzer.
//!
//! It evaluates the same formulas as the general path, operation for operation, so its
//! values and gradients are bit for bit those of [`Model::eval_in_plane_scan`] and
//! [`Model::eval_in_plane_scan_with_gradient`] on the same angles (`tests/gradient.rs`).
//! What it saves is work that does not depend on the parameters: everything the angles
//! alone determine is computed once per scan into [`ScanColumns`] — the V-cavity G
//! ([`crate::shadowing::v_cavity`], Torrance & Sparrow 1967), 1/N of both normalizations
//! (the paper's Eq. (2), N = π cos θi cos θr sin(θi + θr); Walter et al. 2007 Eq. 20,
//! N = 4 cos θi cos θr), the Fresnel functions' c = cos θ0 and sin²θ0 — and the points are
//! evaluated in chunks, first D (and ∂ ln D/∂m) for the chunk (the `exp` calls), then the
//! rest in loops over the columns without data-dependent branches.
//!
//! For a real ε = n² above sin²θ0 at every point of the scan (any real n ≥ 1, every
//! dielectric below its critical angle) the Fresnel reflectance is real arithmetic:
//! w = √(ε − sin²θ0) is real, so (Born & Wolf §1.5.2)
//!
//! ```text
//! R_s = (c − w)² / (c + w)²,        R_p = (εc − w)² / (εc + w)²,
//! dR_s/dε = −2c (c − w) / (w (c + w)³),
//! dR_p/dε = 2c (εc − w)(ε − 2 sin²θ0) / (w (εc + w)³)
//! ```
//!
//! — [`crate::fresnel::reflectance_s_w`], [`crate::fresnel::reflectance_p_w`] and the real
//! branches of their ε-derivatives with the imaginary parts zero. (The complex square root
//! [`crate::fresnel::csqrt`] of a positive real x is √x to the last bit: √(x²) = |x| in
//! binary floating point, so u = √((|x| + x)/2) = √x.) Otherwise the general complex
//! Fresnel functions are called per point.

use super::{Model, Normalization, Polarization};
use crate::error::{self, BrdfError};
use crate::fresnel;
use crate::geometry::{InPlaneScan, LocalAngles};
use crate::shadowing::{self, Shadowing};
use core::f64::consts::FRAC_1_PI;
use num_complex::Complex64;

/// Points per chunk (the stack buffers of D and ∂ ln D/∂m).
const CHUNK: usize = 64;

/// Below this margin ε − sin²θ0 is not taken as safely positive for the real Fresnel path
/// (x² would underflow in the complex square root, which is then no longer √x exactly).
const REAL_MARGIN: f64 = 1e-150;

/// The parameter-independent factors of each point of an in-plane scan, in columns
/// (one `Vec` per quantity), for the fast kernel.
#[derive(Debug, Clone, PartialEq, Default)]
pub(crate) struct ScanColumns {
    /// c = cos θ0 clamped to [0, 1], as the Fresnel functions take it.
    c0: Vec<f64>,
    /// sin²θ0 = max(0, 1 − c²), as the Fresnel functions form it (w = √(ε − sin²θ0)).
    sin2: Vec<f64>,
    /// tan²α.
    t2: Vec<f64>,
    /// The V-cavity G ([`shadowing::v_cavity`]).
    g_vcavity: Vec<f64>,
    /// 1/N of the paper's Eq. (2) (NaN where N ≤ 0: retro-reflection).
    inv_n_paper: Vec<f64>,
    /// 1/N of the microfacet normalization, 1/(4 cos θi cos θr).
    inv_n_microfacet: Vec<f64>,
    /// Eq. (2)'s N > 0 at every point.
    paper_ok: bool,
    /// The largest sin²θ0 of the scan.
    sin2_max: f64,
}

impl ScanColumns {
    /// The columns of the points `points` (their [`LocalAngles`]).
    pub(crate) fn new<'a>(points: impl ExactSizeIterator<Item = &'a LocalAngles>) -> Self {
        let n = points.len();
        let column = || Vec::with_capacity(n);
        let mut s = Self {
            c0: column(),
            sin2: column(),
            t2: column(),
            g_vcavity: column(),
            inv_n_paper: column(),
            inv_n_microfacet: column(),
            paper_ok: true,
            sin2_max: 0.0,
        };
        for a in points {
            let c = a.cos_theta0.clamp(0.0, 1.0);
            let sin2 = (1.0 - c * c).max(0.0);
            s.c0.push(c);
            s.sin2.push(sin2);
            s.sin2_max = s.sin2_max.max(sin2);
            s.t2.push(a.tan2_alpha);
            s.g_vcavity.push(shadowing::v_cavity(
                a.cos_i,
                a.cos_r,
                a.cos_alpha,
                a.cos_theta0,
            ));
            // The reciprocals exactly as the general path forms them (`Model::denominator`).
            match Normalization::Paper.denominator(a) {
                Ok(n) => s.inv_n_paper.push(1.0 / n),
                Err(_) => {
                    s.paper_ok = false;
                    s.inv_n_paper.push(f64::NAN);
                }
            }
            let n = Normalization::Microfacet.denominator(a).unwrap_or(f64::NAN);
            s.inv_n_microfacet.push(1.0 / n);
        }
        s
    }
}

/// R_s = (c − w)²/(c + w)² for a real w ([`crate::fresnel::reflectance_s_w`] with v = 0).
#[inline(always)]
fn rs(c: f64, w: f64) -> f64 {
    ((c - w) * (c - w)) / ((c + w) * (c + w))
}

/// dR_s/dε = −2c (c − w)/(w (c + w)³) for a real w (the real branch of
/// [`crate::fresnel::fresnel_reflectance_s_deps`]).
#[inline(always)]
fn drs(c: f64, w: f64) -> f64 {
    let cpw = c + w;
    -2.0 * c * (c - w) / (w * cpw * cpw * cpw)
}

/// R_p = (εc − w)²/(εc + w)² for a real ε and w ([`crate::fresnel::reflectance_p_w`]).
#[inline(always)]
fn rp(c: f64, eps: f64, w: f64) -> f64 {
    let a = eps * c;
    ((a - w) * (a - w)) / ((a + w) * (a + w))
}

/// dR_p/dε = 2c (εc − w)(ε − 2 sin²θ0)/(w (εc + w)³) for a real ε and w (the real branch of
/// [`crate::fresnel::fresnel_reflectance_p_deps`]).
#[inline(always)]
fn drp(c: f64, eps: f64, w: f64, sin2: f64) -> f64 {
    let ec = eps * c;
    let epw = ec + w;
    2.0 * c * (ec - w) * (eps - 2.0 * sin2) / (w * epw * epw * epw)
}

/// How the kernel forms each point's Fresnel factor F0.
#[derive(Debug, Clone, Copy)]
pub(super) enum FacetFresnel<'a> {
    /// In the plane of incidence: R_s, R_p or their mean for one analyzer.
    Plane(Polarization),
    /// At any geometry: each point's analyzer coefficients ([`fresnel::facet_factor`]).
    Rotated(&'a [[f64; 2]]),
}

/// [`fresnel::facet_factor_deps`] for a real ε and w: F = a₀ R_s + a₁ R_p and
/// dF/dε = a₀ dR_s/dε + a₁ dR_p/dε, in the real arithmetic above.
#[inline(always)]
fn rotated_real<const GRAD: bool>(
    c: f64,
    e: f64,
    w: f64,
    sin2: f64,
    a: [f64; 2],
) -> (f64, Complex64) {
    let f = a[0] * rs(c, w) + a[1] * rp(c, e, w);
    if !GRAD {
        return (f, Complex64::ZERO);
    }
    (
        f,
        Complex64::new(a[0] * drs(c, w) + a[1] * drp(c, e, w, sin2), 0.0),
    )
}

/// F0 = F(θ0) of the points `r` of `cols` into `f0` (their length), and with `GRAD` the
/// g_F with ∂F/∂t = Re(g_F ∂ε/∂t) into `df`: the real-arithmetic reflectances above for a
/// real ε above every sin²θ0 of the scan (`REAL_MARGIN`), the complex Fresnel functions
/// otherwise.
fn facet_fresnel<const GRAD: bool>(
    cols: &ScanColumns,
    eps: Complex64,
    fresnel: FacetFresnel<'_>,
    r: core::ops::Range<usize>,
    f0: &mut [f64],
    df: &mut [Complex64],
) {
    let (c0, sin2) = (&cols.c0[r.clone()], &cols.sin2[r.clone()]);
    // A real ε above every sin²θ0: real w and the real-arithmetic Fresnel.
    let real = eps.im == 0.0 && eps.re - cols.sin2_max > REAL_MARGIN;
    if real {
        let e = eps.re;
        match fresnel {
            FacetFresnel::Plane(pol) => {
                for (((fi, dfi), &c), &s2) in f0.iter_mut().zip(df.iter_mut()).zip(c0).zip(sin2) {
                    let w = (e - s2).sqrt();
                    let (v, dv) = match pol {
                        Polarization::S => (rs(c, w), if GRAD { drs(c, w) } else { 0.0 }),
                        Polarization::P => (rp(c, e, w), if GRAD { drp(c, e, w, s2) } else { 0.0 }),
                        Polarization::Unpolarized => (
                            0.5 * (rs(c, w) + rp(c, e, w)),
                            if GRAD {
                                0.5 * (drs(c, w) + drp(c, e, w, s2))
                            } else {
                                0.0
                            },
                        ),
                    };
                    *fi = v;
                    *dfi = Complex64::new(dv, 0.0);
                }
            }
            FacetFresnel::Rotated(a) => {
                let a = &a[r.clone()];
                for ((((fi, dfi), &c), &s2), a) in
                    f0.iter_mut().zip(df.iter_mut()).zip(c0).zip(sin2).zip(a)
                {
                    let w = (e - s2).sqrt();
                    (*fi, *dfi) = rotated_real::<GRAD>(c, e, w, s2, *a);
                }
            }
        }
    } else {
        match fresnel {
            FacetFresnel::Plane(pol) => {
                for ((fi, dfi), &c) in f0.iter_mut().zip(df.iter_mut()).zip(c0) {
                    if GRAD {
                        (*fi, *dfi) = pol.fresnel_deps(c, eps);
                    } else {
                        *fi = pol.fresnel(c, eps);
                    }
                }
            }
            FacetFresnel::Rotated(a) => {
                let a = &a[r.clone()];
                for (((fi, dfi), &c), a) in f0.iter_mut().zip(df.iter_mut()).zip(c0).zip(a) {
                    if GRAD {
                        (*fi, *dfi) = fresnel::facet_factor_deps(c, eps, *a);
                    } else {
                        *fi = fresnel::facet_factor(c, eps, *a);
                    }
                }
            }
        }
    }
}

impl Model {
    /// The 1/N column of the model's normalization if the model is of the kernel's kind (one
    /// lobe, no coherent term, V-cavity shadowing; for Eq. (2)'s N, N > 0 at every point).
    fn kernel_inv_n<'c>(&self, cols: &'c ScanColumns) -> Option<&'c [f64]> {
        let p = &self.params;
        if self.n_lobes != 1 || p.coherent.is_some() || p.shadowing != Shadowing::VCavity {
            return None;
        }
        match p.normalization {
            Normalization::Paper if cols.paper_ok => Some(&cols.inv_n_paper),
            Normalization::Paper => None,
            Normalization::Microfacet => Some(&cols.inv_n_microfacet),
        }
    }

    /// The lobe factor S = ρs D G / N of a one-lobe model at every point of `scan` into
    /// `out` (same length): the factor of f = ρd/π + S F0 (the paper's Eq. (2); the model's
    /// docs) that depends on the lobe's weight, distribution and roughness but not on the
    /// index, the wavelength or the analyzer. With [`Model::eval_scan_fresnel`]'s F0 of any
    /// index, `ρd/π + S·F0` is bit for bit [`Model::eval_scan`] of the model with that index
    /// — so a grid of roughnesses × indices costs one scan per roughness and one per index
    /// (the fitter's screen). Returns `Ok(false)`, leaving `out` unspecified, for a model that
    /// does not factor this way on this scan: more than one lobe, a coherent term, a
    /// shadowing other than the V-cavity's, or Eq. (2)'s N ≤ 0 at a point (retro-reflection).
    ///
    /// # Errors
    /// [`BrdfError::LengthMismatch`] if `out` is not the scan's length.
    pub fn eval_scan_lobe(&self, scan: &InPlaneScan, out: &mut [f64]) -> Result<bool, BrdfError> {
        error::same_length(scan.len(), out.len())?;
        let cols = scan.columns();
        let Some(inv_n) = self.kernel_inv_n(cols) else {
            return Ok(false);
        };
        let lobe = &self.lobes[0];
        let rho_s = lobe.rho_s;
        for (((o, &t), &g), &inv_n) in out.iter_mut().zip(&cols.t2).zip(&cols.g_vcavity).zip(inv_n)
        {
            // The kernel's S, operation for operation.
            *o = rho_s * lobe.d.d_tan2(t) * g * inv_n;
        }
        Ok(true)
    }

    /// The facet Fresnel factor F0 = F(θ0) of the model's index at `lambda_nm`, seen through
    /// analyzer `pol` (R_s, R_p or their mean; Born & Wolf §1.5.2), at every point of `scan`
    /// into `out` (same length): the other factor of [`Model::eval_scan_lobe`]. Returns
    /// `Ok(false)` where that one does.
    ///
    /// # Errors
    /// [`BrdfError::LengthMismatch`]; the wavelength's and the index's errors of
    /// [`Model::eval_scan`].
    pub fn eval_scan_fresnel(
        &self,
        scan: &InPlaneScan,
        lambda_nm: f64,
        pol: Polarization,
        out: &mut [f64],
    ) -> Result<bool, BrdfError> {
        error::same_length(scan.len(), out.len())?;
        let lambda_nm = error::wavelength_nm(lambda_nm)?;
        let eps = self.eps(lambda_nm)?;
        let cols = scan.columns();
        if self.kernel_inv_n(cols).is_none() {
            return Ok(false);
        }
        let mut df = [Complex64::ZERO; CHUNK];
        let mut start = 0;
        while start < out.len() {
            let len = CHUNK.min(out.len() - start);
            let r = start..start + len;
            facet_fresnel::<false>(
                cols,
                eps,
                FacetFresnel::Plane(pol),
                r.clone(),
                &mut out[r],
                &mut df[..len],
            );
            start += len;
        }
        Ok(true)
    }

    /// The kernel's values into `out` (and with `GRAD` the gradient into `jac`, row-major, as
    /// [`Model::eval_scan_with_gradient`]), or `false` if the model is not of the kernel's
    /// kind or a value or derivative is not finite; then the caller takes the general path
    /// (which reports the point's error).
    pub(super) fn scan_kernel<const GRAD: bool>(
        &self,
        cols: &ScanColumns,
        eps: Complex64,
        fresnel: FacetFresnel<'_>,
        out: &mut [f64],
        jac: &mut [f64],
    ) -> bool {
        let p = &self.params;
        let Some(inv_n) = self.kernel_inv_n(cols) else {
            return false;
        };
        // ∂ε/∂n, ∂ε/∂k as the general gradient forms them.
        let (deps_n, deps_k) = p.index.deps();
        let n_params = p.n_params();
        let lobe = &self.lobes[0];
        let dm = lobe.d.dm(lobe.m);
        let (rho_s, diffuse) = (lobe.rho_s, p.rho_d * FRAC_1_PI);
        let mut bad = false;
        let (mut d, mut dlnd, mut f0, mut df) = (
            [0.0; CHUNK],
            [0.0; CHUNK],
            [0.0; CHUNK],
            [Complex64::ZERO; CHUNK],
        );
        let mut start = 0;
        while start < out.len() {
            let len = CHUNK.min(out.len() - start);
            let r = start..start + len;
            let t2 = &cols.t2[r.clone()];
            let (g, inv_n) = (&cols.g_vcavity[r.clone()], &inv_n[r.clone()]);
            let (d, dlnd, f0, df) = (
                &mut d[..len],
                &mut dlnd[..len],
                &mut f0[..len],
                &mut df[..len],
            );
            // D (the forms of `crate::distribution`, e.g. Beckmann, Walter et al. 2007
            // Eq. 25) and for the gradient ∂ ln D/∂m: the calls (exp) that do not vectorise.
            for (di, &t) in d.iter_mut().zip(t2) {
                *di = lobe.d.d_tan2(t);
            }
            if GRAD {
                for (li, &t) in dlnd.iter_mut().zip(t2) {
                    *li = dm.dln_d_dm(t);
                }
            }
            // F0 = F(θ0) and g_F with ∂F/∂t = Re(g_F ∂ε/∂t).
            facet_fresnel::<GRAD>(cols, eps, fresnel, r.clone(), f0, df);
            // f = ρd/π + S F0 with S = ρs D G / N (the model's docs).
            let o = &mut out[r.clone()];
            for i in 0..len {
                let scale = rho_s * d[i] * g[i] * inv_n[i];
                let f = diffuse + scale * f0[i];
                o[i] = f;
                bad |= !f.is_finite();
            }
            if GRAD {
                // ∂f/∂ρd = 1/π, ∂f/∂ρs = D G F0/N, ∂f/∂m = ρs D (∂ ln D/∂m) G F0/N and
                // ∂f/∂t = S Re(g_F ∂ε/∂t) (`gradient`'s docs; ∂G/∂m = 0 for the V-cavity).
                let rows = &mut jac[start * n_params..(start + len) * n_params];
                for (i, row) in rows.chunks_exact_mut(n_params).enumerate() {
                    let scale = rho_s * d[i] * g[i] * inv_n[i];
                    row[0] = FRAC_1_PI;
                    row[1] = d[i] * g[i] * inv_n[i] * f0[i];
                    row[2] = rho_s * (d[i] * dlnd[i] * g[i]) * inv_n[i] * f0[i];
                    if let Some(e) = deps_n {
                        row[3] = scale * (df[i] * e).re;
                    }
                    if let Some(e) = deps_k {
                        row[4] = scale * (df[i] * e).re;
                    }
                    for v in row.iter() {
                        bad |= !v.is_finite();
                    }
                }
            }
            start += len;
        }
        !bad
    }
}
