//! Quadrature written for the tests (independent of the library): adaptive Simpson,
//! Gauss–Legendre, and a hemispherical albedo integrator in polar coordinates about the
//! specular direction.
#![allow(dead_code)]

use specula_brdf::{BrdfError, Geometry};

/// Adaptive Simpson on [a, b] to absolute tolerance `tol`.
pub fn simpson<F: Fn(f64) -> f64>(f: &F, a: f64, b: f64, tol: f64) -> f64 {
    #[allow(clippy::too_many_arguments)] // the textbook recursive form
    fn rec<F: Fn(f64) -> f64>(
        f: &F,
        a: f64,
        b: f64,
        fa: f64,
        fm: f64,
        fb: f64,
        whole: f64,
        tol: f64,
        depth: u32,
    ) -> f64 {
        let m = 0.5 * (a + b);
        let (lm, rm) = (0.5 * (a + m), 0.5 * (m + b));
        let (flm, frm) = (f(lm), f(rm));
        let left = (m - a) / 6.0 * (fa + 4.0 * flm + fm);
        let right = (b - m) / 6.0 * (fm + 4.0 * frm + fb);
        let delta = left + right - whole;
        if depth == 0 || delta.abs() <= 15.0 * tol {
            left + right + delta / 15.0
        } else {
            rec(f, a, m, fa, flm, fm, left, tol / 2.0, depth - 1)
                + rec(f, m, b, fm, frm, fb, right, tol / 2.0, depth - 1)
        }
    }
    let (fa, fb, fm) = (f(a), f(b), f(0.5 * (a + b)));
    let whole = (b - a) / 6.0 * (fa + 4.0 * fm + fb);
    rec(f, a, b, fa, fm, fb, whole, tol, 40)
}

/// Adaptive Simpson over consecutive breakpoints.
pub fn simpson_pieces<F: Fn(f64) -> f64>(f: &F, breaks: &[f64], tol: f64) -> f64 {
    breaks
        .windows(2)
        .map(|w| simpson(f, w[0], w[1], tol / breaks.len() as f64))
        .sum()
}

/// Gauss–Legendre nodes and weights on [−1, 1] (Newton on P_n).
pub fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / dp;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        out.push((x, 2.0 / ((1.0 - x * x) * dp * dp)));
    }
    out
}

/// ∫_a^b f by the Gauss–Legendre rule `gl`.
pub fn gl_integrate<F: Fn(f64) -> f64>(f: &F, a: f64, b: f64, gl: &[(f64, f64)]) -> f64 {
    let (h, c) = (0.5 * (b - a), 0.5 * (b + a));
    gl.iter().map(|(x, w)| w * f(c + h * x)).sum::<f64>() * h
}

/// The directional albedo ∫ f(ωi, ωr) cos θr dωr for incidence θi (φi = 0), integrating in
/// polar coordinates (β, ψ) about the specular direction: β by adaptive Simpson over
/// `beta_breaks` (radians, should include 0 and end at or beyond π/2 + θi), ψ by
/// Gauss–Legendre over the part of the circle above the horizon (the BRDF is symmetric in y).
pub fn albedo<F: Fn(&Geometry) -> Result<f64, BrdfError>>(
    f: &F,
    theta_i_deg: f64,
    beta_breaks: &[f64],
    tol: f64,
) -> f64 {
    let ti = theta_i_deg.to_radians();
    let (si, ci) = ti.sin_cos();
    let ws = [-si, 0.0, ci];
    let e1 = [ci, 0.0, si];
    let gl = gauss_legendre(64);
    let inner = |beta: f64| {
        if beta <= 0.0 {
            return 0.0;
        }
        let (sb, cb) = beta.sin_cos();
        let denom = sb * si;
        let q = if denom > 0.0 {
            -cb * ci / denom
        } else if cb * ci > 0.0 {
            -2.0
        } else {
            2.0
        };
        let psi_max = if q <= -1.0 {
            std::f64::consts::PI
        } else if q >= 1.0 {
            return 0.0;
        } else {
            q.acos()
        };
        let g = |psi: f64| {
            let (sp, cp) = psi.sin_cos();
            let w = [
                cb * ws[0] + sb * cp * e1[0],
                sb * sp,
                cb * ws[2] + sb * cp * e1[2],
            ];
            if w[2] <= 0.0 {
                return 0.0;
            }
            let theta_r = w[0].hypot(w[1]).atan2(w[2]).to_degrees();
            let phi_r = w[1].atan2(w[0]).to_degrees();
            if theta_r >= 90.0 {
                return 0.0;
            }
            let geom = Geometry::new(theta_i_deg, 0.0, theta_r, phi_r).expect("valid geometry");
            f(&geom).expect("valid evaluation") * w[2]
        };
        2.0 * gl_integrate(&g, 0.0, psi_max, &gl) * sb
    };
    simpson_pieces(&inner, beta_breaks, tol)
}

/// β breakpoints for a lobe of width ~`m` (and a spike of width `w`, if > 0) at incidence θi.
pub fn beta_breaks(m: f64, w: f64, theta_i_deg: f64) -> Vec<f64> {
    let end = std::f64::consts::FRAC_PI_2 + theta_i_deg.to_radians();
    let mut b = vec![0.0];
    if w > 0.0 {
        for k in [1.0, 2.0, 4.0, 8.0, 16.0] {
            b.push(k * w);
        }
    }
    for k in [0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0] {
        let x = k * m;
        if x > *b.last().unwrap() && x < end {
            b.push(x);
        }
    }
    let mut x = *b.last().unwrap();
    while x + 0.2 < end {
        x += 0.2;
        b.push(x);
    }
    b.push(end);
    b
}

/// Relative difference.
pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}
