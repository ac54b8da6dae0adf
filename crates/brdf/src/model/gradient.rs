//! The analytic gradient of the in-plane BRDF with respect to the flat parameter vector
//! ([`ModelParams::param_names`]), for the Jacobian of a fit.
//!
//! With S_j = ρs_j D_j G_j / N (lobe j without F), S = Σ_j S_j, F0 = F(θ0), Fi = F(θi),
//! DW = exp(−(4πσ cos θi/λ)²) the Debye–Waller factor, E = 1 − exp(−g) with the two-angle
//! Rayleigh parameter g = (2πσ(cos θi + cos θr)/λ)² (Beckmann & Spizzichino 1963 ch. 5) and
//! K = g(β)/cos θr the spike's angular factor ([`crate::coherent`]), the model of
//! [`crate::model`] is
//!
//! ```text
//! f = ρd/π + E S F0 + DW (Σ_j ρs_j) K Fi
//! ```
//!
//! (E = 1, DW = 0 without a coherent term). N does not depend on any parameter — the paper's
//! Eq. (2), N = π cos θi cos θr sin(θi + θr), and the microfacet (Walter et al. 2007 Eq. 20)
//! N = 4 cos θi cos θr alike — so
//!
//! ```text
//! ∂f/∂ρd   = 1/π
//! ∂f/∂ρs_j = E D_j G_j F0 / N + DW K Fi
//! ∂f/∂m_j  = E ρs_j (∂D_j/∂m_j G_j + D_j ∂G_j/∂m_j) F0 / N
//! ∂f/∂t    = E S ∂F0/∂t + DW (Σ ρs) K ∂Fi/∂t,     t = n or k,
//! ∂f/∂σ    = ∂E/∂σ · S F0 + ∂DW/∂σ · (Σ ρs) K Fi,
//!            ∂E/∂σ = 2 k² σ e^{−g}, k = 2π (cos θi + cos θr)/λ
//!            ([`crate::coherent::incoherent_fraction_dsigma`]),
//!            ∂DW/∂σ = −2 DW q · 4π cos θi/λ, q = 4π σ cos θi/λ,
//! ```
//!
//! with ∂D/∂m of each distribution from [`crate::distribution::PreparedDm::dln_d_dm`]
//! (Beckmann, the paper's exponential, SCATMECH exponential, GGX), ∂G/∂m from
//! [`crate::shadowing::Shadowing::g_and_dm`], and ∂F/∂t = Re(g_F · ∂ε/∂t) with
//! ε = N², ∂ε/∂n = 2N, ∂ε/∂k = 2iN and g_F the ε-derivative of R_s, R_p or their mean
//! ([`crate::fresnel::fresnel_reflectance_s_deps`], Fresnel with w = √(ε − sin²θ0)).

use super::{FacetFresnel, Index, Model, ModelParams, Polarization};
use crate::coherent;
use crate::distribution::PreparedDm;
use crate::error::{self, BrdfError};
use crate::fresnel;
use crate::geometry::{self, Geometry, GeometryScan, InPlaneScan, LocalAngles};
use core::f64::consts::{FRAC_1_PI, PI};
use num_complex::Complex64;

impl ModelParams {
    /// The length of the flat parameter vector ([`ModelParams::param_names`]), without
    /// allocating.
    pub fn n_params(&self) -> usize {
        3 + if self.lobe2.is_some() { 2 } else { 0 }
            + if self.lobe3.is_some() { 2 } else { 0 }
            + match self.index {
                Index::Real(_) => 1,
                Index::Complex { .. } => 2,
                Index::AluminiumRakic | Index::AluminiumRakicLd => 0,
            }
            + usize::from(self.coherent.is_some())
    }
}

impl Index {
    /// ∂ε/∂n and ∂ε/∂k of ε = N² (None for a tabulated index; ∂ε/∂k None for a real n).
    pub(crate) fn deps(&self) -> (Option<Complex64>, Option<Complex64>) {
        match *self {
            // ε = n²: ∂ε/∂n = 2n.
            Index::Real(n) => (Some(Complex64::new(2.0 * n, 0.0)), None),
            // ε = (n + ik)²: ∂ε/∂n = 2(n + ik), ∂ε/∂k = 2i(n + ik).
            Index::Complex { n, k } => (
                Some(Complex64::new(2.0 * n, 2.0 * k)),
                Some(Complex64::new(-2.0 * k, 2.0 * n)),
            ),
            Index::AluminiumRakic | Index::AluminiumRakicLd => (None, None),
        }
    }
}

impl Polarization {
    /// The reflectance this analyzer sees at `cos_theta` for ε = N² (bit-for-bit
    /// [`Polarization::fresnel`]) and its ε-derivative g, such that ∂F/∂t = Re(g · ∂ε/∂t)
    /// ([`fresnel::fresnel_reflectance_s_deps`]).
    #[inline]
    pub fn fresnel_deps(&self, cos_theta: f64, eps: Complex64) -> (f64, Complex64) {
        match self {
            Self::S => fresnel::fresnel_reflectance_s_deps(cos_theta, eps),
            Self::P => fresnel::fresnel_reflectance_p_deps(cos_theta, eps),
            Self::Unpolarized => fresnel::fresnel_reflectance_unpolarized_deps(cos_theta, eps),
        }
    }
}

/// What a gradient evaluation needs that does not change along a scan.
struct Setup {
    eps: Complex64,
    /// ∂ε/∂n and ∂ε/∂k (None for a tabulated index; ∂ε/∂k None for a real n).
    deps_dn: Option<Complex64>,
    deps_dk: Option<Complex64>,
    /// ∂ ln D/∂m constants of each lobe.
    dm: [PreparedDm; 3],
    /// Column of n (k follows it) and of the rms height, if any.
    col_n: usize,
    col_sigma: usize,
    n_params: usize,
}

impl Model {
    fn gradient_setup(&self, lambda_nm: f64) -> Result<Setup, BrdfError> {
        let p = &self.params;
        let eps = self.eps(lambda_nm)?;
        let (deps_dn, deps_dk) = p.index.deps();
        let [l1, l2, l3] = &self.lobes;
        // rho_d, then (rho_s_j, m_j) per lobe.
        let col_n = 1 + 2 * self.n_lobes;
        let n_index = usize::from(deps_dn.is_some()) + usize::from(deps_dk.is_some());
        Ok(Setup {
            eps,
            deps_dn,
            deps_dk,
            dm: [l1.d.dm(l1.m), l2.d.dm(l2.m), l3.d.dm(l3.m)],
            col_n,
            col_sigma: col_n + n_index,
            n_params: p.n_params(),
        })
    }

    /// The in-plane BRDF (sr⁻¹) and its gradient with respect to the flat parameter vector
    /// ([`ModelParams::param_names`]: `rho_d, rho_s, m, [rho_s2, m2], [rho_s3, m3],
    /// [n | n, k], [rms_height_nm]`) into `grad` (of length [`ModelParams::n_params`]). Angles as
    /// [`Model::eval_in_plane`], whose value this returns bit for bit. The derivatives are
    /// analytic for every distribution, shadowing function, normalization, index model and
    /// the coherent term (the formulas are in the source module's docs).
    pub fn eval_in_plane_with_gradient(
        &self,
        theta_i_deg: f64,
        theta_r_deg: f64,
        lambda_nm: f64,
        pol: Polarization,
        grad: &mut [f64],
    ) -> Result<f64, BrdfError> {
        let mut f = [0.0];
        self.eval_in_plane_scan_with_gradient(
            theta_i_deg,
            &[theta_r_deg],
            lambda_nm,
            pol,
            &mut f,
            grad,
        )?;
        Ok(f[0])
    }

    /// [`Model::eval_in_plane_scan`] with the analytic gradient
    /// ([`Model::eval_in_plane_with_gradient`]): the values into `out` (bit for bit those of
    /// [`Model::eval_in_plane_scan`]) and the Jacobian ∂f_i/∂p_j into `jac`, row-major, one
    /// row of [`ModelParams::n_params`] per θr. Stops at the first invalid point.
    pub fn eval_in_plane_scan_with_gradient(
        &self,
        theta_i_deg: f64,
        theta_r_deg: &[f64],
        lambda_nm: f64,
        pol: Polarization,
        out: &mut [f64],
        jac: &mut [f64],
    ) -> Result<(), BrdfError> {
        let n_params = self.params.n_params();
        gradient_lengths(theta_r_deg.len(), n_params, out, jac)?;
        let ti = error::zenith_deg("theta_i_deg", theta_i_deg)?;
        let lambda_nm = error::wavelength_nm(lambda_nm)?;
        let setup = self.gradient_setup(lambda_nm)?;
        let ti_rad = ti.to_radians();
        for ((tr, o), row) in theta_r_deg
            .iter()
            .zip(out.iter_mut())
            .zip(jac.chunks_exact_mut(n_params))
        {
            let tr = error::zenith_deg("theta_r_deg", *tr)?;
            let (a, beta) = geometry::in_plane_point(ti, ti_rad, tr);
            let f0 = pol.fresnel_deps(a.cos_theta0, setup.eps);
            *o = self.point_with_gradient(
                (&a, beta),
                lambda_nm,
                |c, e| pol.fresnel_deps(c, e),
                f0,
                &setup,
                row,
            )?;
        }
        Ok(())
    }

    /// [`Model::eval_scan`] with the analytic gradient: the values into `out` (bit for bit
    /// those of [`Model::eval_scan`]) and ∂f_i/∂p_j into `jac`, row-major, one row of
    /// [`ModelParams::n_params`] per point, as [`Model::eval_in_plane_scan_with_gradient`].
    pub fn eval_scan_with_gradient(
        &self,
        scan: &InPlaneScan,
        lambda_nm: f64,
        pol: Polarization,
        out: &mut [f64],
        jac: &mut [f64],
    ) -> Result<(), BrdfError> {
        let n_params = self.params.n_params();
        gradient_lengths(scan.len(), n_params, out, jac)?;
        let lambda_nm = error::wavelength_nm(lambda_nm)?;
        let setup = self.gradient_setup(lambda_nm)?;
        // The one-lobe model of a fit: the kernel of `scan` (the same values and gradient).
        if self.scan_kernel::<true>(
            scan.columns(),
            setup.eps,
            FacetFresnel::Plane(pol),
            out,
            jac,
        ) {
            return Ok(());
        }
        for (((a, beta), o), row) in scan
            .points()
            .iter()
            .zip(out.iter_mut())
            .zip(jac.chunks_exact_mut(n_params))
        {
            let f0 = pol.fresnel_deps(a.cos_theta0, setup.eps);
            *o = self.point_with_gradient(
                (a, *beta),
                lambda_nm,
                |c, e| pol.fresnel_deps(c, e),
                f0,
                &setup,
                row,
            )?;
        }
        Ok(())
    }

    /// The BRDF (sr⁻¹) at a general geometry, as [`Model::eval`] (to rounding), and its
    /// gradient with respect to the flat parameter vector into `grad` (of length
    /// [`ModelParams::n_params`], the order of [`Model::eval_in_plane_with_gradient`]). Out of
    /// the plane of incidence the lobes' F0 is the rotated analyzer's
    /// [`fresnel::facet_factor`], whose ε-derivative is [`fresnel::facet_factor_deps`]; the
    /// other formulas are the module docs'.
    pub fn eval_with_gradient(
        &self,
        geom: &Geometry,
        lambda_nm: f64,
        pol: Polarization,
        grad: &mut [f64],
    ) -> Result<f64, BrdfError> {
        let n_params = self.params.n_params();
        error::same_length(n_params, grad.len())?;
        let scan = GeometryScan::new(core::slice::from_ref(geom), &[pol])?;
        let mut f = [0.0];
        self.eval_points_with_gradient(&scan, lambda_nm, &mut f, grad)?;
        Ok(f[0])
    }

    /// [`Model::eval_points`] with the analytic gradient ([`Model::eval_with_gradient`]): the
    /// values into `out` and ∂f_i/∂p_j into `jac`, row-major, one row of
    /// [`ModelParams::n_params`] per point. Stops at the first invalid point.
    pub fn eval_points_with_gradient(
        &self,
        scan: &GeometryScan,
        lambda_nm: f64,
        out: &mut [f64],
        jac: &mut [f64],
    ) -> Result<(), BrdfError> {
        let n_params = self.params.n_params();
        gradient_lengths(scan.len(), n_params, out, jac)?;
        let lambda_nm = error::wavelength_nm(lambda_nm)?;
        let setup = self.gradient_setup(lambda_nm)?;
        let (points, facet, spike) = (scan.points(), scan.weights(), scan.spike_weights());
        let fresnel = FacetFresnel::Rotated(facet);
        if self.scan_kernel::<true>(scan.columns(), setup.eps, fresnel, out, jac) {
            return Ok(());
        }
        for (((((a, beta), fw), sw), o), row) in points
            .iter()
            .zip(facet)
            .zip(spike)
            .zip(out.iter_mut())
            .zip(jac.chunks_exact_mut(n_params))
        {
            let f0 = fresnel::facet_factor_deps(a.cos_theta0, setup.eps, *fw);
            let spike = |c: f64, eps: Complex64| fresnel::facet_factor_deps(c, eps, *sw);
            *o = self.point_with_gradient((a, *beta), lambda_nm, spike, f0, &setup, row)?;
        }
        Ok(())
    }

    /// f and ∂f/∂p at one geometry (the formulas of the module docs), given the lobes'
    /// Fresnel factor F0 and its ε-derivative g (∂F0/∂t = Re(g ∂ε/∂t)) and the spike's
    /// Fresnel factor at (cos θi, ε) with its ε-derivative.
    #[inline]
    fn point_with_gradient(
        &self,
        (a, beta_rad): (&LocalAngles, f64),
        lambda_nm: f64,
        spike_fresnel: impl FnOnce(f64, Complex64) -> (f64, Complex64),
        (f0, g_f0): (f64, Complex64),
        s: &Setup,
        grad: &mut [f64],
    ) -> Result<f64, BrdfError> {
        let p = &self.params;
        let inv_denom = 1.0 / self.denominator(a)?;
        // S = Σ ρs D G / N, accumulated exactly as `lobe_scale` does.
        let shadowing = p.shadowing;
        let mut sum = 0.0;
        // ∂S/∂ρs_j and ∂S/∂m_j.
        let mut ds = [(0.0, 0.0); 3];
        for ((l, dm), d_out) in self.lobes().iter().zip(&s.dm).zip(&mut ds) {
            let d = l.d(a);
            let (g, dg) = shadowing.g_and_dm(a, l.m);
            sum += l.rho_s * d * g;
            let dd = d * dm.dln_d_dm(a.tan2_alpha);
            *d_out = (d * g * inv_denom, l.rho_s * (dd * g + d * dg) * inv_denom);
        }
        let scale = sum * inv_denom;
        let diffuse = p.rho_d * FRAC_1_PI;
        // E = 1 − e^{−g}, the incoherent and coherent terms, and for a coherent term
        // (DW, K Fi, ρ K with ρ = Σ ρs, ∂Fi/∂ε, ∂DW/∂σ, Fi, ∂E/∂σ).
        let (keep, incoherent, coherent_part, coh) = match &p.coherent {
            None => (1.0, scale * f0, 0.0, None),
            Some(c) => {
                let keep = c.incoherent_fraction(a.cos_i, a.cos_r, lambda_nm);
                let dkeep = coherent::incoherent_fraction_dsigma(
                    c.rms_height_nm,
                    a.cos_i,
                    a.cos_r,
                    lambda_nm,
                );
                let dw = c.debye_waller(a.cos_i, lambda_nm);
                let rho: f64 = self.lobes().iter().map(|l| l.rho_s).sum();
                let kernel = coherent::spike_kernel(beta_rad, c.resolution_deg.to_radians());
                let spike = rho * kernel / a.cos_r;
                let (fi, g_fi) = spike_fresnel(a.cos_i, s.eps);
                // q = 4π σ cos θi / λ, DW = exp(−q²): ∂DW/∂σ = −2 q DW · 4π cos θi / λ.
                let dq = 4.0 * PI * a.cos_i / lambda_nm;
                let ddw = -2.0 * (c.rms_height_nm * dq) * dw * dq;
                let k_fi = kernel / a.cos_r * fi;
                (
                    keep,
                    keep * scale * f0,
                    dw * spike * fi,
                    Some((dw, k_fi, spike, g_fi, ddw, fi, dkeep)),
                )
            }
        };
        let f = diffuse + incoherent + coherent_part;
        grad[0] = FRAC_1_PI;
        let dw_k_fi = coh.map_or(0.0, |(dw, k_fi, ..)| dw * k_fi);
        for (j, &(ds_rho, ds_m)) in ds.iter().take(self.n_lobes).enumerate() {
            let c = 1 + 2 * j;
            grad[c] = keep * ds_rho * f0 + dw_k_fi;
            grad[c + 1] = keep * ds_m * f0;
        }
        let dt = |deps: Complex64| {
            let d0 = keep * scale * (g_f0 * deps).re;
            match coh {
                None => d0,
                Some((dw, _, spike, g_fi, ..)) => d0 + dw * spike * (g_fi * deps).re,
            }
        };
        if let Some(e) = s.deps_dn {
            grad[s.col_n] = dt(e);
        }
        if let Some(e) = s.deps_dk {
            grad[s.col_n + 1] = dt(e);
        }
        if let Some((_, _, spike, _, ddw, fi, dkeep)) = coh {
            grad[s.col_sigma] = dkeep * scale * f0 + ddw * spike * fi;
        }
        if f.is_finite() && grad[..s.n_params].iter().all(|g| g.is_finite()) {
            Ok(f)
        } else {
            Err(BrdfError::SingularGeometry {
                reason: "the BRDF or its gradient overflows at this geometry",
            })
        }
    }
}

/// `out` has one value per point and `jac` one row of `n_params` per point (the error names
/// the first that does not).
fn gradient_lengths(
    points: usize,
    n_params: usize,
    out: &[f64],
    jac: &[f64],
) -> Result<(), BrdfError> {
    error::same_length(points, out.len())?;
    if jac.len() != points * n_params {
        return Err(BrdfError::LengthMismatch {
            inputs: points,
            outputs: jac.len(),
        });
    }
    Ok(())
}
