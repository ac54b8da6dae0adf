//! The polarimetric (Mueller-matrix) microfacet BRDF at any geometry, after Priest & Germer,
//! "Polarimetric BRDF in the microfacet model: theory and measurements", Proc. 2000 Meeting
//! of the Military Sensing Symposia Specialty Group on Passive Sensors (2000), and NIST
//! SCATMECH's `Microfacet_BRDF_Model`.
//!
//! # Frames and Stokes convention
//!
//! Each beam has a transverse basis (s, p) with p = k × s, k its propagation direction
//! (the same convention as the Fresnel coefficients in [`crate::fresnel`]):
//!
//! * incident beam, k_in = −ωi: s_i = (−sin φi, cos φi, 0), perpendicular to the plane
//!   containing the normal and ωi;
//! * scattered beam, k_out = ωr: s_r = (−sin φr, cos φr, 0), perpendicular to the plane
//!   containing the normal and ωr (the detector's analyzer is s or p in this frame);
//! * facet: s_f = (k_in × k_out)/|k_in × k_out|, perpendicular to the facet's plane of
//!   incidence (the plane of ωi, ωr and h). At exact retro-reflection (k_in × k_out = 0,
//!   normal incidence on the facet) s_f = s_i, which is immaterial there because r_p = −r_s.
//!
//! Stokes vectors in a beam's (s, p) basis: S = (|E_s|² + |E_p|², |E_s|² − |E_p|²,
//! 2 Re(E_s E_p*), −2 Im(E_s E_p*)). Flipping the sign of both s and p of a beam (s(φ) versus
//! s(φ + 180°) for the same plane) changes the Jones matrix by −1 and leaves M unchanged.
//!
//! # The model
//!
//! The facet reflects with the Jones matrix diag(r_s, r_p)(θ0) in its own frames. In the
//! global frames J = R_out · diag(r_s, r_p) · R_in, where R_in and R_out are the 2×2 real
//! rotations (projections) between the global and facet bases of each beam
//! ([`facet_jones_global`]). J is converted to a Mueller matrix ([`mueller_from_jones`]) and
//! multiplied by the same scalar factor ρs D G / normalization as the scalar model; the
//! Lambertian term ρd/π is added to M00 only (fully depolarizing).
//!
//! # What BRDF^s and BRDF^p mean
//!
//! For unpolarized illumination the scattered Stokes vector is the first column of M, so the
//! s-analysed and p-analysed radiances are (M00 ± M10)/2. This crate reports per-analyzer BRDFs
//! normalized so that unpolarized = (BRDF^s + BRDF^p)/2:
//!
//! ```text
//! BRDF^s = M00 + M10,   BRDF^p = M00 − M10,   BRDF (unpolarized) = M00.
//! ```
//!
//! In plane, R_in and R_out are ±identity, so M10 = spec·(R_s − R_p)/2, M00 = ρd/π +
//! spec·(R_s + R_p)/2, and BRDF^s = ρd/π + spec·R_s — exactly the paper's Eq. (2) with F = R_s.
//! Each analyzer sees the full ρd/π: the diffuse term is the same in both, as in the paper.

use crate::fresnel::FresnelAmplitudes;
use crate::geometry::{Geometry, Vec3};
use crate::model::Polarization;
use num_complex::Complex64;

/// A 2×2 Jones matrix, rows = output (s, p), columns = input (s, p).
pub type Jones = [[Complex64; 2]; 2];

/// A 4×4 Mueller matrix (row-major), in the Stokes convention of the module docs, in units
/// of sr⁻¹ when it is a BRDF.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Mueller(pub [[f64; 4]; 4]);

impl Mueller {
    /// The zero matrix.
    pub const ZERO: Mueller = Mueller([[0.0; 4]; 4]);

    /// Element M_ij.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.0[i][j]
    }

    /// The BRDF for unpolarized incidence and no analyzer, M00.
    pub fn brdf_unpolarized(&self) -> f64 {
        self.0[0][0]
    }

    /// BRDF^s = M00 + M10: unpolarized incidence, s analyzer (see the module docs).
    pub fn brdf_s(&self) -> f64 {
        self.0[0][0] + self.0[1][0]
    }

    /// BRDF^p = M00 − M10: unpolarized incidence, p analyzer.
    pub fn brdf_p(&self) -> f64 {
        self.0[0][0] - self.0[1][0]
    }

    /// Degree of polarization of the scattered light for unpolarized incidence,
    /// √(M10² + M20² + M30²) / M00 (0 if M00 = 0).
    pub fn degree_of_polarization(&self) -> f64 {
        let m = &self.0;
        if m[0][0] <= 0.0 {
            return 0.0;
        }
        (m[1][0] * m[1][0] + m[2][0] * m[2][0] + m[3][0] * m[3][0]).sqrt() / m[0][0]
    }

    /// M · S for a Stokes vector S.
    pub fn apply(&self, s: [f64; 4]) -> [f64; 4] {
        let mut out = [0.0; 4];
        for (o, row) in out.iter_mut().zip(&self.0) {
            *o = row.iter().zip(&s).map(|(a, b)| a * b).sum();
        }
        out
    }

    /// k · M.
    pub fn scaled(&self, k: f64) -> Mueller {
        let mut m = self.0;
        m.iter_mut().flatten().for_each(|x| *x *= k);
        Mueller(m)
    }

    /// self + other.
    pub fn plus(&self, other: &Mueller) -> Mueller {
        let mut m = self.0;
        for (row, orow) in m.iter_mut().zip(&other.0) {
            for (x, y) in row.iter_mut().zip(orow) {
                *x += y;
            }
        }
        Mueller(m)
    }
}

/// The Stokes vector of a field (E_s, E_p) in the module's convention.
pub fn stokes_of_field(e_s: Complex64, e_p: Complex64) -> [f64; 4] {
    let x = e_s * e_p.conj();
    [
        e_s.norm_sqr() + e_p.norm_sqr(),
        e_s.norm_sqr() - e_p.norm_sqr(),
        2.0 * x.re,
        -2.0 * x.im,
    ]
}

/// The Mueller matrix of a Jones matrix J = [[a, b], [c, d]], derived from S' = S(J E) with the
/// module's Stokes convention (e.g. Chipman, Lam & Young, *Polarized Light and Optical
/// Systems*, §6.9, up to the sign convention of S3):
///
/// ```text
/// M00 = (|a|²+|b|²+|c|²+|d|²)/2   M01 = (|a|²−|b|²+|c|²−|d|²)/2   M02 = Re(ab*+cd*)   M03 = Im(ab*+cd*)
/// M10 = (|a|²+|b|²−|c|²−|d|²)/2   M11 = (|a|²−|b|²−|c|²+|d|²)/2   M12 = Re(ab*−cd*)   M13 = Im(ab*−cd*)
/// M20 = Re(ac*+bd*)   M21 = Re(ac*−bd*)   M22 = Re(ad*+bc*)   M23 = Im(ad*−bc*)
/// M30 = −Im(ac*+bd*)  M31 = −Im(ac*−bd*)  M32 = −Im(ad*+bc*)  M33 = Re(ad*−bc*)
/// ```
pub fn mueller_from_jones(j: &Jones) -> Mueller {
    let [[a, b], [c, d]] = *j;
    let (aa, bb, cc, dd) = (a.norm_sqr(), b.norm_sqr(), c.norm_sqr(), d.norm_sqr());
    let ab = a * b.conj();
    let cd = c * d.conj();
    let ac = a * c.conj();
    let bd = b * d.conj();
    let ad = a * d.conj();
    let bc = b * c.conj();
    Mueller([
        [
            0.5 * (aa + bb + cc + dd),
            0.5 * (aa - bb + cc - dd),
            (ab + cd).re,
            (ab + cd).im,
        ],
        [
            0.5 * (aa + bb - cc - dd),
            0.5 * (aa - bb - cc + dd),
            (ab - cd).re,
            (ab - cd).im,
        ],
        [(ac + bd).re, (ac - bd).re, (ad + bc).re, (ad - bc).im],
        [-(ac + bd).im, -(ac - bd).im, -(ad + bc).im, (ad - bc).re],
    ])
}

/// The s unit vector of a beam in the plane of azimuth φ: (−sin φ, cos φ, 0).
pub fn s_vector(sin_phi: f64, cos_phi: f64) -> Vec3 {
    Vec3::new(-sin_phi, cos_phi, 0.0)
}

/// The Jones matrix of facet reflection in the global frames:
/// J = R_out · diag(r_s, r_p) · R_in, with
///
/// ```text
/// R_in  = [[s_i·s_f, p_i·s_f], [s_i·p_fi, p_i·p_fi]]     (global incident → facet incident)
/// R_out = [[s_f·s_r, p_fo·s_r], [s_f·p_r, p_fo·p_r]]     (facet scattered → global scattered)
/// ```
///
/// where p = k × s for every basis (Priest & Germer 2000; SCATMECH `Microfacet_BRDF_Model`).
pub fn facet_jones_global(geom: &Geometry, amps: &FresnelAmplitudes) -> Jones {
    let (r_in, r_out) = facet_rotations(geom);
    let diag = [amps.r_s, amps.r_p];
    let mut j = [[Complex64::new(0.0, 0.0); 2]; 2];
    for (row, r_out_row) in j.iter_mut().zip(&r_out) {
        for (col, out) in row.iter_mut().enumerate() {
            *out = r_out_row[0] * diag[0] * r_in[0][col] + r_out_row[1] * diag[1] * r_in[1][col];
        }
    }
    j
}

/// R_in and R_out of [`facet_jones_global`]: the real basis changes between the global
/// s/p frames and the facet's (they depend on the directions only, not on λ).
fn facet_rotations(geom: &Geometry) -> ([[f64; 2]; 2], [[f64; 2]; 2]) {
    let k_in = -geom.wi();
    let k_out = geom.wr();
    let (sp_i, cp_i) = geom.sin_cos_phi_i();
    let (sp_r, cp_r) = geom.sin_cos_phi_r();
    let s_i = s_vector(sp_i, cp_i);
    let p_i = k_in.cross(s_i);
    let s_r = s_vector(sp_r, cp_r);
    let p_r = k_out.cross(s_r);

    let c = k_in.cross(k_out);
    let len = c.norm();
    let s_f = if len > 1e-150 {
        c.scale(1.0 / len)
    } else {
        s_i
    };
    let p_fi = k_in.cross(s_f);
    let p_fo = k_out.cross(s_f);

    let r_in = [[s_i.dot(s_f), p_i.dot(s_f)], [s_i.dot(p_fi), p_i.dot(p_fi)]];
    let r_out = [[s_f.dot(s_r), p_fo.dot(s_r)], [s_f.dot(p_r), p_fo.dot(p_r)]];
    (r_in, r_out)
}

/// The facet term's Stokes column (M00, M10, M20) for unpolarized illumination, as a
/// function of the Fresnel amplitudes at one pair of directions.
///
/// With J = R_out · diag(r_s, r_p) · R_in ([`facet_jones_global`]) and real R's, every
/// entry of the column is bilinear in (r_s, r_p): with S = |r_s|², P = |r_p|²,
/// X = Re(r_s r_p*), q0 = Σ_j R_in,0j², q1 = Σ_j R_in,1j², q01 = Σ_j R_in,0j R_in,1j,
///
/// ```text
/// Σ_j |J_ij|²     = o_i0² q0 S + o_i1² q1 P + 2 o_i0 o_i1 q01 X        (o = R_out)
/// Σ_j Re(J_0j J_1j*) = o_00 o_10 q0 S + o_01 o_11 q1 P + (o_00 o_11 + o_01 o_10) q01 X
/// M00 = (Σ_j |J_0j|² + Σ_j |J_1j|²)/2,  M10 = (Σ_j |J_0j|² − Σ_j |J_1j|²)/2,
/// M20 = Σ_j Re(J_0j J_1j*)
/// ```
///
/// (the first two rows of [`mueller_from_jones`]'s first column). The coefficients depend
/// on the directions only, so a spectrum at fixed directions costs one Fresnel pair per λ
/// and no vector algebra.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FacetColumn {
    /// Coefficients of (S, P, X) in M00, M10 and M20.
    rows: [[f64; 3]; 3],
}

impl FacetColumn {
    /// The coefficients at the directions of `geom`.
    pub fn new(geom: &Geometry) -> Self {
        let (r_in, o) = facet_rotations(geom);
        let q0 = r_in[0][0] * r_in[0][0] + r_in[0][1] * r_in[0][1];
        let q1 = r_in[1][0] * r_in[1][0] + r_in[1][1] * r_in[1][1];
        let q01 = r_in[0][0] * r_in[1][0] + r_in[0][1] * r_in[1][1];
        let row = |i: usize| {
            [
                o[i][0] * o[i][0] * q0,
                o[i][1] * o[i][1] * q1,
                2.0 * o[i][0] * o[i][1] * q01,
            ]
        };
        let (a, b) = (row(0), row(1));
        let m20 = [
            o[0][0] * o[1][0] * q0,
            o[0][1] * o[1][1] * q1,
            (o[0][0] * o[1][1] + o[0][1] * o[1][0]) * q01,
        ];
        let half = |f: fn(f64, f64) -> f64| {
            [
                0.5 * f(a[0], b[0]),
                0.5 * f(a[1], b[1]),
                0.5 * f(a[2], b[2]),
            ]
        };
        FacetColumn {
            rows: [half(|x, y| x + y), half(|x, y| x - y), m20],
        }
    }

    /// The weights a of (R_s, R_p) = (|r_s|², |r_p|²) in the Fresnel factor the analyzer
    /// `pol` sees ([`crate::fresnel::facet_factor`]): BRDF^s = M00 + M10, BRDF^p = M00 − M10
    /// (the module docs), and with no analyzer M00. R_in's rows are orthonormal (it maps one
    /// orthonormal basis of the plane ⊥ k_in onto another), so q0 = q1 = 1 and q01 = 0: the
    /// X = Re(r_s r̄_p) coefficient of every row is zero for unpolarized illumination, and
    /// a = (o_00², o_01²) for s, (o_10², o_11²) for p. With no analyzer the weights are
    /// exactly (½, ½), since R_out is orthogonal too: M00 = (R_s + R_p)/2 at every geometry.
    pub fn analyzer(&self, pol: Polarization) -> [f64; 2] {
        self.analyzer_at(pol, 1.0, 0.0)
    }

    /// [`FacetColumn::analyzer`] for an analyzer at angle ψ to the ray's s vector (given as
    /// cos 2ψ, sin 2ψ): it reads M00 ± (M10 cos 2ψ + M20 sin 2ψ)
    /// ([`crate::response::ResponseNode::analyzed`]), so its weights are the rows' sums with
    /// those factors (ψ = 0 is [`FacetColumn::analyzer`]).
    pub fn analyzer_at(&self, pol: Polarization, cos_2psi: f64, sin_2psi: f64) -> [f64; 2] {
        let [m00, m10, m20] = self.rows;
        let lin = |k: usize| m10[k] * cos_2psi + m20[k] * sin_2psi;
        match pol {
            Polarization::S => [m00[0] + lin(0), m00[1] + lin(1)],
            Polarization::P => [m00[0] - lin(0), m00[1] - lin(1)],
            Polarization::Unpolarized => [0.5, 0.5],
        }
    }

    /// (M00, M10, M20) of the facet's Jones matrix with amplitudes `amps`.
    pub fn column(&self, amps: &FresnelAmplitudes) -> [f64; 3] {
        let v = [
            amps.r_s.norm_sqr(),
            amps.r_p.norm_sqr(),
            (amps.r_s * amps.r_p.conj()).re,
        ];
        self.rows.map(|r| r[0] * v[0] + r[1] * v[1] + r[2] * v[2])
    }
}

/// The Jones matrix diag(r_s, r_p) of mirror reflection in the incident and specular beams'
/// own frames (used for the coherent spike).
pub fn specular_jones(amps: &FresnelAmplitudes) -> Jones {
    let zero = Complex64::new(0.0, 0.0);
    [[amps.r_s, zero], [zero, amps.r_p]]
}

/// |J00|² + |J01|² and |J10|² + |J11|²: the s- and p-analysed transmittances of J for
/// unpolarized light, normalized so that their mean is M00. These are BRDF^s and BRDF^p of
/// the facet reflection without forming the whole Mueller matrix.
pub fn analyzer_weights(j: &Jones) -> (f64, f64) {
    (
        j[0][0].norm_sqr() + j[0][1].norm_sqr(),
        j[1][0].norm_sqr() + j[1][1].norm_sqr(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mueller_of_identity_and_mirror() {
        let one = Complex64::new(1.0, 0.0);
        let zero = Complex64::new(0.0, 0.0);
        let m = mueller_from_jones(&[[one, zero], [zero, one]]);
        for i in 0..4 {
            for k in 0..4 {
                assert_eq!(m.get(i, k), if i == k { 1.0 } else { 0.0 });
            }
        }
        // A perfect mirror, r_s = −1, r_p = +1: diag(1, 1, −1, −1) (handedness flips).
        let m = mueller_from_jones(&[[-one, zero], [zero, one]]);
        assert_eq!(m.0[2][2], -1.0);
        assert_eq!(m.0[3][3], -1.0);
        assert_eq!(m.0[1][1], 1.0);
    }
}
