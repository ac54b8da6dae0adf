//! Exact Fresnel reflection at a smooth interface from air (index 1) into a medium of complex
//! index N = n + ik (k = 0 for a dielectric), in complex arithmetic. No Schlick approximation.
//!
//! With c = cos θ (angle of incidence on the facet), ε = N² and w = N cos θt = √(ε − sin²θ)
//! (principal branch, Im w ≥ 0 for an absorbing medium), the amplitude coefficients are
//! (Born & Wolf, *Principles of Optics*, §1.5.2 and §14.2):
//!
//! ```text
//! r_s = (c − w) / (c + w)          r_p = (ε c − w) / (ε c + w)
//! R_s = |r_s|²,  R_p = |r_p|²,  R_unpolarized = (R_s + R_p)/2
//! ```
//!
//! Sign convention of r_p: the p unit vector of each beam is p = k × s (k the propagation
//! direction), so at normal incidence r_p = −r_s and a perfect conductor has r_s = −1,
//! r_p = +1. The polarimetric model ([`crate::mueller`]) uses the same frames.

use num_complex::Complex64;

/// Principal square root of a complex number (branch cut on the negative real axis,
/// Re √z ≥ 0), computed without the polar form (no atan2, sin, cos) for speed.
///
/// `√z = u + iv` with u = √((|z| + x)/2), v = y/(2u) for x ≥ 0, and the mirrored form for
/// x < 0, which avoids cancellation in both half planes.
pub fn csqrt(z: Complex64) -> Complex64 {
    let (x, y) = (z.re, z.im);
    if x == 0.0 && y == 0.0 {
        return Complex64::new(0.0, y);
    }
    let r = (x * x + y * y).sqrt();
    if x >= 0.0 {
        let u = (0.5 * (r + x)).sqrt();
        Complex64::new(u, 0.5 * y / u)
    } else {
        let v = (0.5 * (r - x)).sqrt().copysign(y);
        Complex64::new(0.5 * y / v, v)
    }
}

/// The complex amplitude reflection coefficients of one interface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FresnelAmplitudes {
    /// r_s = (c − w)/(c + w).
    pub r_s: Complex64,
    /// r_p = (ε c − w)/(ε c + w) (convention p = k × s, see the module docs).
    pub r_p: Complex64,
}

impl FresnelAmplitudes {
    /// The power reflectances |r_s|², |r_p|².
    pub fn reflectance(&self) -> Reflectance {
        Reflectance {
            s: self.r_s.norm_sqr(),
            p: self.r_p.norm_sqr(),
        }
    }
}

/// Power reflectances R_s, R_p of one interface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reflectance {
    /// R_s = |r_s|².
    pub s: f64,
    /// R_p = |r_p|².
    pub p: f64,
}

impl Reflectance {
    /// The reflectance for unpolarized light, (R_s + R_p)/2.
    pub fn unpolarized(&self) -> f64 {
        0.5 * (self.s + self.p)
    }
}

/// w = N cos θt = √(ε − sin²θ) = √(ε − 1 + cos²θ).
#[inline]
fn transmitted_w(cos_theta: f64, eps: Complex64) -> Complex64 {
    let sin2 = (1.0 - cos_theta * cos_theta).max(0.0);
    csqrt(eps - sin2)
}

/// Exact complex amplitude coefficients r_s, r_p for incidence at `cos_theta` (clamped to
/// [0, 1]) from air onto a medium of complex index `index` = n + ik.
pub fn fresnel_amplitudes(cos_theta: f64, index: Complex64) -> FresnelAmplitudes {
    fresnel_amplitudes_eps(cos_theta, index * index)
}

/// [`fresnel_amplitudes`] from the relative permittivity ε = N² directly.
pub fn fresnel_amplitudes_eps(cos_theta: f64, eps: Complex64) -> FresnelAmplitudes {
    let c = cos_theta.clamp(0.0, 1.0);
    let w = transmitted_w(c, eps);
    let ec = eps * c;
    FresnelAmplitudes {
        r_s: (c - w) / (c + w),
        r_p: (ec - w) / (ec + w),
    }
}

/// Exact reflectances R_s, R_p for a complex index N = n + ik.
pub fn fresnel_reflectance(cos_theta: f64, index: Complex64) -> Reflectance {
    fresnel_reflectance_eps(cos_theta, index * index)
}

/// Exact reflectances R_s, R_p for a real (dielectric) index n. Also valid for n < 1, where
/// total reflection occurs beyond the critical angle.
pub fn fresnel_reflectance_real(cos_theta: f64, n: f64) -> Reflectance {
    fresnel_reflectance_eps(cos_theta, Complex64::new(n * n, 0.0))
}

/// [`fresnel_reflectance`] from ε = N²: the squared moduli of r_s, r_p written out in real
/// arithmetic (no complex division), with w = u + iv ([`reflectance_s_w`], [`reflectance_p_w`]).
pub fn fresnel_reflectance_eps(cos_theta: f64, eps: Complex64) -> Reflectance {
    let c = cos_theta.clamp(0.0, 1.0);
    let w = transmitted_w(c, eps);
    Reflectance {
        s: reflectance_s_w(c, w),
        p: reflectance_p_w(c, eps, w),
    }
}

/// R_s alone (the s-analysed fast path): [`reflectance_s_w`] at w = √(ε − sin²θ).
pub fn fresnel_reflectance_s_eps(cos_theta: f64, eps: Complex64) -> f64 {
    let c = cos_theta.clamp(0.0, 1.0);
    reflectance_s_w(c, transmitted_w(c, eps))
}

/// R_p alone (the p-analysed fast path): [`reflectance_p_w`] at w = √(ε − sin²θ).
pub fn fresnel_reflectance_p_eps(cos_theta: f64, eps: Complex64) -> f64 {
    let c = cos_theta.clamp(0.0, 1.0);
    reflectance_p_w(c, eps, transmitted_w(c, eps))
}

/// R_s = |(c − w)/(c + w)|² = ((c − u)² + v²) / ((c + u)² + v²), w = u + iv.
#[inline]
pub fn reflectance_s_w(c: f64, w: Complex64) -> f64 {
    let (u, v) = (w.re, w.im);
    let v2 = v * v;
    ((c - u) * (c - u) + v2) / ((c + u) * (c + u) + v2)
}

/// R_p = |(εc − w)/(εc + w)|² = ((ε₁c − u)² + (ε₂c − v)²) / ((ε₁c + u)² + (ε₂c + v)²).
#[inline]
pub fn reflectance_p_w(c: f64, eps: Complex64, w: Complex64) -> f64 {
    let (u, v) = (w.re, w.im);
    let (a, b) = (eps.re * c, eps.im * c);
    ((a - u) * (a - u) + (b - v) * (b - v)) / ((a + u) * (a + u) + (b + v) * (b + v))
}

/// R_s and its derivative with respect to ε = N², for the analytic Jacobian of a fit.
///
/// r_s = (c − w)/(c + w) is holomorphic in ε (w = √(ε − sin²θ), dw/dε = 1/(2w)), with
///
/// ```text
/// dr_s/dε = −2c/(c + w)² · 1/(2w) = −c / (w (c + w)²),
/// ```
///
/// so for any real parameter t of ε (n or k of N = n + ik), dR_s/dt = 2 Re(r̄_s r_s′ ε′(t)).
/// Returned: (R_s, g) with g = 2 r̄_s dr_s/dε, i.e. dR_s/dt = Re(g · dε/dt). R_s is
/// bit-for-bit [`fresnel_reflectance_s_eps`]. Singular only where w = 0 (ε = sin²θ: the
/// critical angle of a real n < 1).
pub fn fresnel_reflectance_s_deps(cos_theta: f64, eps: Complex64) -> (f64, Complex64) {
    let c = cos_theta.clamp(0.0, 1.0);
    let w = transmitted_w(c, eps);
    (reflectance_s_w(c, w), reflectance_s_deps_w(c, w))
}

/// R_p and its derivative with respect to ε = N² (as [`fresnel_reflectance_s_deps`]):
///
/// ```text
/// dr_p/dε = [(c − w′)(εc + w) − (εc − w)(c + w′)] / (εc + w)²,   w′ = 1/(2w)
///         = 2c (w − ε w′) / (εc + w)² = c (ε − 2 sin²θ) / (w (εc + w)²)
/// ```
///
/// (using w² = ε − sin²θ). Returned: (R_p, 2 r̄_p dr_p/dε); R_p is bit-for-bit
/// [`fresnel_reflectance_p_eps`].
pub fn fresnel_reflectance_p_deps(cos_theta: f64, eps: Complex64) -> (f64, Complex64) {
    let c = cos_theta.clamp(0.0, 1.0);
    let w = transmitted_w(c, eps);
    (reflectance_p_w(c, eps, w), reflectance_p_deps_w(c, eps, w))
}

/// The unpolarized (R_s + R_p)/2 and its derivative with respect to ε (the mean of
/// [`fresnel_reflectance_s_deps`] and [`fresnel_reflectance_p_deps`]); the value is
/// bit-for-bit [`fresnel_reflectance_eps`]`.unpolarized()`.
pub fn fresnel_reflectance_unpolarized_deps(cos_theta: f64, eps: Complex64) -> (f64, Complex64) {
    let c = cos_theta.clamp(0.0, 1.0);
    let w = transmitted_w(c, eps);
    let r = Reflectance {
        s: reflectance_s_w(c, w),
        p: reflectance_p_w(c, eps, w),
    };
    let g = 0.5 * (reflectance_s_deps_w(c, w) + reflectance_p_deps_w(c, eps, w));
    (r.unpolarized(), g)
}

/// 2 r̄_s dr_s/dε at w = √(ε − sin²θ) ([`fresnel_reflectance_s_deps`]), without a
/// complex division: with z = w (c + w),
///
/// ```text
/// 2 r̄_s dr_s/dε = −2c (c − w)‾ / ((c + w)‾ w (c + w)²) = −2c (c − w)‾ z̄ / (|c + w|² |z|²).
/// ```
#[inline]
fn reflectance_s_deps_w(c: f64, w: Complex64) -> Complex64 {
    if w.im == 0.0 {
        // A real w (a dielectric below its critical angle): r_s and dr_s/dε are real.
        let (u, cpu) = (w.re, c + w.re);
        return Complex64::new(-2.0 * c * (c - u) / (u * cpu * cpu * cpu), 0.0);
    }
    let cpw = c + w;
    let z = w * cpw;
    let k = -2.0 * c / (cpw.norm_sqr() * z.norm_sqr());
    (c - w).conj() * z.conj() * k
}

/// 2 r̄_p dr_p/dε at w = √(ε − sin²θ) ([`fresnel_reflectance_p_deps`]), without a
/// complex division: with z = w (εc + w),
///
/// ```text
/// 2 r̄_p dr_p/dε = 2c (εc − w)‾ (ε − 2 sin²θ) z̄ / (|εc + w|² |z|²).
/// ```
#[inline]
fn reflectance_p_deps_w(c: f64, eps: Complex64, w: Complex64) -> Complex64 {
    if w.im == 0.0 && eps.im == 0.0 {
        // Real ε and w (a dielectric below its critical angle): everything is real.
        let (u, e) = (w.re, eps.re);
        let (ec, sin2) = (e * c, (1.0 - c * c).max(0.0));
        let epu = ec + u;
        return Complex64::new(
            2.0 * c * (ec - u) * (e - 2.0 * sin2) / (u * epu * epu * epu),
            0.0,
        );
    }
    let ec = eps * c;
    let epw = ec + w;
    let z = w * epw;
    let sin2 = (1.0 - c * c).max(0.0);
    let k = 2.0 * c / (epw.norm_sqr() * z.norm_sqr());
    (ec - w).conj() * (eps - 2.0 * sin2) * z.conj() * k
}

/// The Fresnel factor a facet contributes through a rotated analyzer, for unpolarized
/// illumination: with the facet's reflectances R_s, R_p at `cos_theta` (its local incidence
/// θ0) and the analyzer's weights `a` ([`crate::mueller::FacetColumn::analyzer`]),
///
/// ```text
/// F = a₀ R_s + a₁ R_p
/// ```
///
/// (Priest & Germer 2000: the analyzer sees the facet's s and p reflections projected onto
/// its own axis, a₀ + a₁ = 1 for the s and p analyzers). In the plane of incidence
/// a = (1, 0) for s, (0, 1) for p and (½, ½) unpolarized, so F is R_s, R_p or their mean —
/// bit for bit [`fresnel_reflectance_eps`]'s, with R_s and R_p from [`reflectance_s_w`] and
/// [`reflectance_p_w`].
pub fn facet_factor(cos_theta: f64, eps: Complex64, a: [f64; 2]) -> f64 {
    let c = cos_theta.clamp(0.0, 1.0);
    let w = transmitted_w(c, eps);
    a[0] * reflectance_s_w(c, w) + a[1] * reflectance_p_w(c, eps, w)
}

/// [`facet_factor`] and its derivative with respect to ε = N²: (F, g) with
/// dF/dt = Re(g · dε/dt) for a real parameter t of ε, g = a₀ g_s + a₁ g_p with the g of
/// [`fresnel_reflectance_s_deps`] and [`fresnel_reflectance_p_deps`] (F is linear in R_s
/// and R_p).
pub fn facet_factor_deps(cos_theta: f64, eps: Complex64, a: [f64; 2]) -> (f64, Complex64) {
    let c = cos_theta.clamp(0.0, 1.0);
    let w = transmitted_w(c, eps);
    (
        a[0] * reflectance_s_w(c, w) + a[1] * reflectance_p_w(c, eps, w),
        reflectance_s_deps_w(c, w) * a[0] + reflectance_p_deps_w(c, eps, w) * a[1],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csqrt_matches_num_complex() {
        for z in [
            Complex64::new(2.0, 3.0),
            Complex64::new(-2.0, 3.0),
            Complex64::new(-2.0, -3.0),
            Complex64::new(-4.0, 0.0),
            Complex64::new(4.0, 0.0),
            Complex64::new(-234.7, 47.3),
        ] {
            let a = csqrt(z);
            let b = z.sqrt();
            assert!((a - b).norm() < 1e-14 * b.norm(), "{z}: {a} vs {b}");
        }
    }

    #[test]
    fn real_and_amplitude_paths_agree() {
        let n = Complex64::new(1.5399, 15.368);
        for deg in [0.0, 10.0, 45.0, 60.0, 85.0, 89.9] {
            let c = f64::cos(f64::to_radians(deg));
            let a = fresnel_amplitudes(c, n).reflectance();
            let r = fresnel_reflectance(c, n);
            assert!((a.s - r.s).abs() < 1e-14 && (a.p - r.p).abs() < 1e-14);
        }
    }
}
