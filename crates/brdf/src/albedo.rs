//! Energy: the directional albedo of a model.
//!
//! The directional-hemispherical reflectance (Nicodemus, Richmond, Hsia, Ginsberg &
//! Limperis, *Geometrical Considerations and Nomenclature for Reflectance*, NBS Monograph
//! 160, 1977, Eq. (14) with the BRDF of Eq. (3)):
//!
//! ```text
//! ρ(θi; 2π) = ∫_{Ω+} f(θi, φi; θr, φr) cos θr dΩr
//! ```
//!
//! the fraction of a collimated beam's flux the surface reflects into the hemisphere. A
//! model that conserves energy has ρ ≤ 1 at every incidence. The standard microfacet
//! normalization ([`Normalization::Microfacet`]) with ρd + ρs ≤ 1 does; the paper's printed
//! Eq. (2) ([`Normalization::Paper`]) does not — at normal incidence its lobe reflects
//! ≈ 2ρs/(√π m) for a narrow Beckmann lobe (`tests/albedo.rs` derives the closed form).
//!
//! **Quadrature.** Polar coordinates (β, ψ) about the specular direction ωs:
//! ωr = cos β ωs + sin β (cos ψ e1 + sin ψ e2), e1 in the plane of incidence towards the
//! normal, dΩr = sin β dβ dψ. The lobes and the coherent spike peak at β = 0, so the β
//! panels are geometric in the narrowest width of the model (its m and the spike's angular
//! resolution); the horizon cuts the circle of radius β at |ψ| = arccos(−cot β cot θi), the
//! exact limit of the ψ integral, so no integrand is cut inside a panel. Eq. (2)'s
//! integrable 1/|ωr − ωi| singularity at retro-reflection (β = 2θi, ψ = 0) lies on panel
//! ends, where no node falls. Both integrals are adaptive Gauss–Kronrod (7–15 points,
//! bisecting the panel of largest error, as QUADPACK's QAG; Piessens et al. 1983), and the
//! reported error is the sum of |K15 − G7| over the β panels plus the inner integrals'
//! estimates propagated through the outer rule — a conservative estimate for smooth
//! integrands, checked against the closed forms of `tests/albedo.rs`. The model is
//! symmetric about the plane of incidence (isotropic surface; the s/p analyzer frames
//! mirror into themselves), so ψ runs over [0, ψmax] and the integral is doubled.

use core::f64::consts::{FRAC_PI_2, PI};

use crate::error::{self, BrdfError};
use crate::model::{Model, Normalization, Polarization};

/// A directional albedo and the quadrature's error estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Albedo {
    /// ρ(θi), dimensionless (1 = all of the incident light).
    pub value: f64,
    /// Estimated absolute error of `value`.
    pub error_estimate: f64,
    /// Model evaluations the quadrature made.
    pub evaluations: usize,
}

/// Gauss–Kronrod 7–15 nodes on [−1, 1] (the non-negative half) and weights (QUADPACK
/// `qk15`).
const XGK: [f64; 8] = [
    0.991_455_371_120_812_6,
    0.949_107_912_342_758_5,
    0.864_864_423_359_769_1,
    0.741_531_185_599_394_4,
    0.586_087_235_467_691_1,
    0.405_845_151_377_397_2,
    0.207_784_955_007_898_5,
    0.0,
];
const WGK: [f64; 8] = [
    0.022_935_322_010_529_22,
    0.063_092_092_629_978_55,
    0.104_790_010_322_250_2,
    0.140_653_259_715_525_9,
    0.169_004_726_639_267_9,
    0.190_350_578_064_785_4,
    0.204_432_940_075_298_9,
    0.209_482_141_084_727_8,
];
/// Gauss 7-point weights of the nodes XGK[1], XGK[3], XGK[5], XGK[7].
const WG: [f64; 4] = [
    0.129_484_966_168_869_7,
    0.279_705_391_489_276_7,
    0.381_830_050_505_118_9,
    0.417_959_183_673_469_4,
];

/// Largest number of panels of one adaptive integral.
const MAX_PANELS: usize = 400;

#[derive(Debug, Clone, Copy)]
struct Panel {
    a: f64,
    b: f64,
    value: f64,
    error: f64,
    /// The integrand's own error (inner integrals), propagated through this panel's rule.
    carried: f64,
}

/// One 15-point Kronrod panel of `f`, which returns (value, its own error estimate).
fn gk15(
    f: &mut dyn FnMut(f64) -> Result<(f64, f64), BrdfError>,
    a: f64,
    b: f64,
) -> Result<Panel, BrdfError> {
    let c = 0.5 * (a + b);
    let h = 0.5 * (b - a);
    let (mut k, mut g, mut carried) = (0.0, 0.0, 0.0);
    for (j, (&x, &w)) in XGK.iter().zip(&WGK).enumerate() {
        let nodes: &[f64] = if x == 0.0 {
            &[c]
        } else {
            &[c - h * x, c + h * x]
        };
        for &t in nodes {
            let (v, e) = f(t)?;
            k += w * v;
            carried += w * e;
            if j % 2 == 1 {
                g += WG[j / 2] * v;
            }
        }
    }
    Ok(Panel {
        a,
        b,
        value: k * h,
        error: ((k - g) * h).abs(),
        carried: carried * h.abs(),
    })
}

/// ∫ f over the panels between consecutive `breaks`, refined until the error estimate is
/// at most `rel_tol`·|value| + `abs_tol` (or [`MAX_PANELS`]); (value, error estimate).
fn adaptive(
    f: &mut dyn FnMut(f64) -> Result<(f64, f64), BrdfError>,
    breaks: &[f64],
    rel_tol: f64,
    abs_tol: f64,
) -> Result<(f64, f64), BrdfError> {
    let mut panels = Vec::with_capacity(2 * breaks.len() + 16);
    for w in breaks.windows(2) {
        if w[1] > w[0] {
            panels.push(gk15(f, w[0], w[1])?);
        }
    }
    let total = |p: &[Panel]| -> (f64, f64) {
        p.iter()
            .fold((0.0, 0.0), |(v, e), q| (v + q.value, e + q.error))
    };
    loop {
        let (value, err) = total(&panels);
        if err <= rel_tol * value.abs() + abs_tol || panels.len() >= MAX_PANELS {
            let carried: f64 = panels.iter().map(|p| p.carried).sum();
            return Ok((value, err + carried));
        }
        let Some((i, _)) = panels
            .iter()
            .enumerate()
            .max_by(|x, y| x.1.error.total_cmp(&y.1.error))
        else {
            return Ok((0.0, 0.0));
        };
        let p = panels.swap_remove(i);
        let mid = 0.5 * (p.a + p.b);
        if !(mid > p.a && mid < p.b) {
            // The panel cannot be split further in floating point.
            let carried: f64 = panels.iter().map(|p| p.carried).sum::<f64>() + p.carried;
            return Ok((value, err + carried));
        }
        panels.push(gk15(f, p.a, mid)?);
        panels.push(gk15(f, mid, p.b)?);
    }
}

impl Model {
    /// The directional albedo ρ(θi) = ∫_{Ω+} f cos θr dΩr (Nicodemus et al. 1977, NBS
    /// Monograph 160, Eq. 14) of this model at incidence `theta_i_deg` (φi = 0; the model is
    /// isotropic), wavelength `lambda_nm` and analyzer `pol` — the fraction of the incident
    /// light reflected (> 1: the model creates energy). Computed by the adaptive quadrature
    /// of the [module docs](crate::albedo), to a relative error estimate of about 1e-7.
    ///
    /// # Errors
    /// θi not in (−90°, 90°), a bad wavelength, or an evaluation error of the model.
    pub fn directional_albedo(
        &self,
        theta_i_deg: f64,
        lambda_nm: f64,
        pol: Polarization,
    ) -> Result<Albedo, BrdfError> {
        let ti = error::zenith_deg("theta_i_deg", theta_i_deg)?.abs();
        error::wavelength_nm(lambda_nm)?;
        // Evaluated once, so a bad λ (outside a tabulated index) is its own error.
        self.params().index.at(lambda_nm)?;
        let ti_rad = ti.to_radians();
        let (sin_i, cos_i) = ti_rad.sin_cos();
        // ωs, e1 (towards the normal), e2 = ωs × e1 = +y, for φi = 0.
        let ws = [-sin_i, 0.0, cos_i];
        let e1 = [cos_i, 0.0, sin_i];
        let beta_max = FRAC_PI_2 + ti_rad;
        let mut evaluations = 0usize;

        // f cos θr at (β, ψ), 0 at and below the horizon.
        let mut integrand = |beta: f64, psi: f64| -> Result<f64, BrdfError> {
            let (sb, cb) = beta.sin_cos();
            let (sp, cp) = psi.sin_cos();
            let wr = [
                cb * ws[0] + sb * cp * e1[0],
                sb * sp,
                cb * ws[2] + sb * cp * e1[2],
            ];
            let cos_r = wr[2];
            if cos_r <= 1e-12 {
                return Ok(0.0);
            }
            let theta_r_deg = cos_r.min(1.0).acos().to_degrees();
            let phi_r_deg = wr[1].atan2(wr[0]).to_degrees();
            if theta_r_deg >= 90.0 {
                return Ok(0.0);
            }
            evaluations += 1;
            let g = crate::Geometry::new(ti, 0.0, theta_r_deg, phi_r_deg)?;
            Ok(self.eval(&g, lambda_nm, pol)? * cos_r)
        };

        // The widths the β panels must resolve.
        let p = self.params();
        let mut width = p.lobe.m;
        for l in [&p.lobe2, &p.lobe3].into_iter().flatten() {
            width = width.min(l.m);
        }
        if let Some(c) = &p.coherent {
            width = width.min(c.resolution_deg.to_radians());
        }
        let width = width.clamp(1e-6, 1.0);
        let mut breaks = vec![0.0];
        let mut b = width / 8.0;
        while b < beta_max {
            breaks.push(b);
            b *= 2.0;
        }
        for extra in [2.0 * ti_rad, FRAC_PI_2 - ti_rad, beta_max] {
            if extra > 0.0 && extra <= beta_max {
                breaks.push(extra);
            }
        }
        breaks.sort_by(f64::total_cmp);
        breaks.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
        // The retro-reflection singularity of Eq. (2) at ψ = 0 on the circle β = 2θi: the
        // ψ integral there is refined towards 0; elsewhere [0, ψmax] is one panel.
        let paper = p.normalization == Normalization::Paper;

        let mut outer = |beta: f64| -> Result<(f64, f64), BrdfError> {
            let psi_max = if sin_i == 0.0 {
                if beta < FRAC_PI_2 { PI } else { 0.0 }
            } else {
                let c = -(beta.cos() * cos_i) / (beta.sin() * sin_i);
                if c <= -1.0 {
                    PI
                } else if c >= 1.0 {
                    0.0
                } else {
                    c.acos()
                }
            };
            if psi_max <= 0.0 {
                return Ok((0.0, 0.0));
            }
            let psi_breaks: Vec<f64> = if paper && psi_max > 0.1 {
                vec![0.0, 0.1 * psi_max, psi_max]
            } else {
                vec![0.0, psi_max]
            };
            let mut inner = |psi: f64| integrand(beta, psi).map(|v| (v, 0.0));
            let (v, e) = adaptive(&mut inner, &psi_breaks, 1e-8, 1e-14)?;
            let s = 2.0 * beta.sin();
            Ok((s * v, s * e))
        };
        let (value, error_estimate) = adaptive(&mut outer, &breaks, 1e-6, 1e-12)?;
        Ok(Albedo {
            value,
            error_estimate,
            evaluations,
        })
    }
}
