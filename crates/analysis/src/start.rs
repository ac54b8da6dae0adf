//! Starting values from the data: the curve's floor, peak height and peak width.
//!
//! * **Floor** — the 10th percentile of the positive BRDF values; away from the specular
//!   lobe the model is ρd/π plus the lobe's tails, so ρd₀ = π · floor.
//! * **Peak** — the largest value and its θr.
//! * **Width** — the half width at half maximum (above the floor) of the peak in θr,
//!   interpolated linearly, averaged over both sides (one side if the other runs off the
//!   scan). In plane α = |θi − θr|/2 (specula-brdf's geometry), so the facet-angle half width
//!   is t = tan(HWHM/2), and m follows from inverting each distribution's shape at level L
//!   (D(t)/D(0) = L):
//!
//!   | distribution | D(t)/D(0) | m at level L |
//!   |---|---|---|
//!   | Beckmann | exp(−t²/m²) (sec⁴α ≈ 1) | t / √ln(1/L) |
//!   | paper exponential | m² / (4t² + m²) | 2t / √(1/L − 1) |
//!   | SCATMECH exponential | exp(−√6 t/m) | √6 t / ln(1/L) |
//!   | GGX | m⁴ / (m² + t²)² | t / √(1/√L − 1) |
//!
//! * **ρs** — from the peak height: ρs₀ = (peak − floor) / f₁, where f₁ is the model with
//!   ρd = 0, ρs = 1, m = m₀ evaluated at the peak's θr.
//! * **Two lobes** — the first from the half width (L = ½), the second from the width of
//!   the skirt at L = 1/50, with 80 % / 20 % of the peak.
//! * **Index** — not identifiable from a peak's height or width: a real n starts at
//!   [`N0_REAL`]; a complex n + ik starts at aluminium's Rakić (1998) Lorentz–Drude value at
//!   the curve's wavelength (clamped into the bounds), or 1.5 + 15i outside its range.

use specula_brdf::{Distribution, Index, Model, ModelParams, Polarization};

use crate::spec::{K_MAX, M_BOUNDS, N_BOUNDS};
use crate::{AnalysisError, ModelSpec};

/// Starting value of a real index n.
pub const N0_REAL: f64 = 3.0;

/// The features of a curve that the starting values come from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveShape {
    /// 10th percentile of the positive values, sr⁻¹.
    pub floor: f64,
    /// Largest value, sr⁻¹.
    pub peak: f64,
    /// θr of the largest value, degrees.
    pub peak_theta_r_deg: f64,
    /// Half width at half maximum above the floor, in θr degrees.
    pub half_width_deg: f64,
    /// Half width at 1/50 of the maximum above the floor, in θr degrees.
    pub skirt_half_width_deg: f64,
}

/// Floor, peak and widths of a curve from its finite, positive points (any order).
/// `None` if fewer than three such points or no peak above the floor.
pub fn curve_shape(theta_r_deg: &[f64], brdf: &[f64]) -> Option<CurveShape> {
    let mut pts: Vec<(f64, f64)> = theta_r_deg
        .iter()
        .zip(brdf)
        .filter(|(t, f)| t.is_finite() && f.is_finite() && **f > 0.0)
        .map(|(&t, &f)| (t, f))
        .collect();
    if pts.len() < 3 {
        return None;
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut ys: Vec<f64> = pts.iter().map(|p| p.1).collect();
    ys.sort_by(f64::total_cmp);
    let floor = ys[(ys.len() - 1) / 10];
    let (ip, &(peak_t, peak)) = pts
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.1.total_cmp(&b.1.1))?;
    let amp = peak - floor;
    if amp.is_nan() || amp <= 0.0 {
        return None;
    }
    let half = |level: f64| -> f64 {
        let target = floor + level * amp;
        let cross = |range: &mut dyn Iterator<Item = usize>| -> Option<f64> {
            let mut prev = ip;
            for j in range {
                let (tj, yj) = pts[j];
                if yj < target {
                    let (tp, yp) = pts[prev];
                    let w = (yp - target) / (yp - yj);
                    return Some((tp + w * (tj - tp) - peak_t).abs());
                }
                prev = j;
            }
            None
        };
        let left = cross(&mut (0..ip).rev());
        let right = cross(&mut (ip + 1..pts.len()));
        match (left, right) {
            (Some(a), Some(b)) => 0.5 * (a + b),
            (Some(a), None) | (None, Some(a)) => a,
            (None, None) => 0.5 * (pts[pts.len() - 1].0 - pts[0].0),
        }
    };
    Some(CurveShape {
        floor,
        peak,
        peak_theta_r_deg: peak_t,
        half_width_deg: half(0.5),
        skirt_half_width_deg: half(0.02),
    })
}

/// m of `distribution` whose D falls to `level` of its maximum at the facet-angle
/// half width `t` = tan α (see the module table), clamped into the bounds of m.
pub fn m_from_width(distribution: Distribution, t: f64, level: f64) -> f64 {
    let l = level.clamp(1e-6, 0.999);
    let m = match distribution {
        Distribution::Beckmann => t / (1.0 / l).ln().sqrt(),
        Distribution::PaperExponential => 2.0 * t / (1.0 / l - 1.0).sqrt(),
        Distribution::ScatmechExponential => 6.0_f64.sqrt() * t / (1.0 / l).ln(),
        Distribution::Ggx => t / (1.0 / l.sqrt() - 1.0).sqrt(),
        _ => t,
    };
    let (lo, hi) = M_BOUNDS;
    if m.is_finite() {
        m.clamp(lo * 1.5, hi * 0.9)
    } else {
        0.1
    }
}

/// The starting index of a spec at `lambda_nm`.
fn start_index(template: &ModelParams, lambda_nm: f64) -> Index {
    match template.index {
        Index::Real(_) => Index::Real(N0_REAL),
        Index::Complex { .. } => match specula_brdf::aluminium_rakic_ld(lambda_nm) {
            Ok(z) => Index::Complex {
                n: z.re.clamp(N_BOUNDS.0 + 0.05, N_BOUNDS.1 - 0.5),
                k: z.im.clamp(0.05, K_MAX * 0.9),
            },
            Err(_) => Index::Complex { n: 1.5, k: 15.0 },
        },
        other => other,
    }
}

/// The model with ρd = 0 and the lobe(s) of `p` at unit weight (lobe `which` only),
/// evaluated at the peak.
fn unit_lobe(
    p: &ModelParams,
    which: usize,
    theta_i_deg: f64,
    theta_r_deg: f64,
    lambda_nm: f64,
    pol: Polarization,
) -> Result<f64, AnalysisError> {
    let mut q = *p;
    q.rho_d = 0.0;
    if let Some(l) = p.lobe_at(which) {
        q.lobe = l;
    }
    q.lobe.rho_s = 1.0;
    q.lobe2 = None;
    q.lobe3 = None;
    let f = Model::new(q)?.eval_in_plane(theta_i_deg, theta_r_deg, lambda_nm, pol)?;
    if f > 0.0 && f.is_finite() {
        Ok(f)
    } else {
        Err(AnalysisError::NoPeak)
    }
}

/// Starting values for `spec` from the shape of a curve at (`theta_i_deg`, `lambda_nm`,
/// `pol`) with points (`theta_r_deg`, `brdf`) (see the module documentation).
///
/// # Errors
/// [`AnalysisError::NoPeak`] if the curve has no usable peak; [`AnalysisError::Model`] if
/// the model cannot be evaluated at the peak.
pub fn estimate_start_from(
    spec: &ModelSpec,
    theta_i_deg: f64,
    lambda_nm: f64,
    pol: Polarization,
    theta_r_deg: &[f64],
    brdf: &[f64],
) -> Result<ModelParams, AnalysisError> {
    let shape = curve_shape(theta_r_deg, brdf).ok_or(AnalysisError::NoPeak)?;
    let mut p = spec.template();
    p.index = start_index(&p, lambda_nm);
    p.rho_d = std::f64::consts::PI * shape.floor;
    let amp = shape.peak - shape.floor;
    let tan_half = |hw_deg: f64| (0.5 * hw_deg.max(0.05)).to_radians().tan();
    p.lobe.m = m_from_width(p.lobe.distribution, tan_half(shape.half_width_deg), 0.5);
    let tr = shape.peak_theta_r_deg;
    match &mut p.lobe2 {
        None => {
            p.lobe.rho_s = amp / unit_lobe(&p, 0, theta_i_deg, tr, lambda_nm, pol)?;
        }
        Some(l2) => {
            let mut m2 = m_from_width(l2.distribution, tan_half(shape.skirt_half_width_deg), 0.02);
            if m2 < 1.5 * p.lobe.m {
                m2 = (2.0 * p.lobe.m).min(M_BOUNDS.1 * 0.9);
            }
            l2.m = m2;
            // A third lobe starts twice as broad as the second (at most 0.9 of the bound).
            let m3 = (2.0 * m2).min(M_BOUNDS.1 * 0.9);
            if let Some(l3) = &mut p.lobe3 {
                l3.m = m3;
            }
            // Shares of the peak: 80/20 for a pair, 70/20/10 for a triple.
            let shares: &[f64] = if p.lobe3.is_some() {
                &[0.7, 0.2, 0.1]
            } else {
                &[0.8, 0.2]
            };
            for (j, share) in shares.iter().enumerate() {
                let f = unit_lobe(&p, j, theta_i_deg, tr, lambda_nm, pol)?;
                if let Some(l) = p.lobe_at_mut(j) {
                    l.rho_s = share * amp / f;
                }
            }
        }
    }
    Ok(p)
}
