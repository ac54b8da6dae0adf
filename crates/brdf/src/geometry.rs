//! Directions, the half vector and the angles θ0 and α of the microfacet model.
//!
//! # Conventions
//!
//! * The surface normal is +z. A direction with zenith θ and azimuth φ is
//!   ω(θ, φ) = (sin θ cos φ, sin θ sin φ, cos θ) ([`direction`]). Zenith angles may be signed
//!   (the goniometer's −90°..90°): ω(−θ, φ) = ω(θ, φ + 180°).
//! * Both ωi (towards the source) and ωr (towards the detector) point *away* from the surface.
//! * **In plane** ([`Geometry::in_plane`]): φi = 0°, φr = 180°, so with a signed θr the
//!   reflected direction is ωr = (−sin θr, 0, cos θr). θr > 0 lies on the opposite side of the
//!   normal from the source (θr = θi is the specular direction, as in the paper's figures);
//!   θr < 0 is the back-scatter side (the source's side, φr = φi).
//! * The half vector is h = (ωi + ωr)/|ωi + ωr| ([`half_vector`]); θ0 is the angle between ωi
//!   and h (the local angle of incidence on the facet, θ0 ∈ [0°, 90°)), α the angle between h and
//!   the normal. We use |ωi + ωr| = 2 cos θ0 and |ωi − ωr| = 2 sin θ0, which are accurate even
//!   where the arc-cosine of a dot product is not.
//! * Degrees at the API edge (`_deg`), radians inside (`_rad`).

use crate::error::{self, BrdfError};
use crate::model::Polarization;
use crate::mueller::FacetColumn;

/// A 3-vector in the surface frame (normal = +z).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Vec3 {
    /// x component (in the plane of incidence for the in-plane geometry).
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component (along the surface normal).
    pub z: f64,
}

impl Vec3 {
    /// The vector (x, y, z).
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x, y, z }
    }

    /// Dot product.
    pub fn dot(self, o: Self) -> f64 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// Cross product self × o.
    pub fn cross(self, o: Self) -> Self {
        Self::new(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }

    /// Euclidean length.
    pub fn norm(self) -> f64 {
        self.dot(self).sqrt()
    }

    /// self · s.
    pub fn scale(self, s: f64) -> Self {
        Self::new(self.x * s, self.y * s, self.z * s)
    }
}

impl core::ops::Add for Vec3 {
    type Output = Vec3;
    fn add(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}

impl core::ops::Sub for Vec3 {
    type Output = Vec3;
    fn sub(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}

impl core::ops::Neg for Vec3 {
    type Output = Vec3;
    fn neg(self) -> Vec3 {
        Vec3::new(-self.x, -self.y, -self.z)
    }
}

/// (sin, cos) of an angle in degrees, exact at multiples of 90° so that the in-plane azimuths
/// 0° and 180° give exactly in-plane directions (sin(π) in floating point is 1.2e-16, not 0).
pub fn sin_cos_deg(angle_deg: f64) -> (f64, f64) {
    let a = angle_deg.rem_euclid(360.0);
    if a == 0.0 {
        (0.0, 1.0)
    } else if a == 90.0 {
        (1.0, 0.0)
    } else if a == 180.0 {
        (0.0, -1.0)
    } else if a == 270.0 {
        (-1.0, 0.0)
    } else {
        a.to_radians().sin_cos()
    }
}

/// The unit direction ω(θ, φ) = (sin θ cos φ, sin θ sin φ, cos θ), angles in radians.
pub fn direction(theta_rad: f64, phi_rad: f64) -> Vec3 {
    let (st, ct) = theta_rad.sin_cos();
    let (sp, cp) = phi_rad.sin_cos();
    Vec3::new(st * cp, st * sp, ct)
}

/// The half vector h = (ωi + ωr)/|ωi + ωr| of two upper-hemisphere directions.
pub fn half_vector(wi: Vec3, wr: Vec3) -> Vec3 {
    let s = wi + wr;
    s.scale(1.0 / s.norm())
}

/// The mirror direction of ωi about the surface normal, (−ωi,x, −ωi,y, ωi,z).
pub fn specular_direction(wi: Vec3) -> Vec3 {
    Vec3::new(-wi.x, -wi.y, wi.z)
}

/// The cosines, sines and tan²α every formula of the model needs.
///
/// Sines are carried alongside cosines (and tan²α is formed from the components of ωi + ωr) so
/// that tangents stay accurate at both ends of the range, where 1 − cos² would not.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalAngles {
    /// cos θi.
    pub cos_i: f64,
    /// |sin θi|.
    pub sin_i: f64,
    /// cos θr.
    pub cos_r: f64,
    /// |sin θr|.
    pub sin_r: f64,
    /// cos θ0 = ωi·h = ωr·h = |ωi + ωr|/2.
    pub cos_theta0: f64,
    /// sin²θ0 = |ωi − ωr|²/4 (the square root is taken only where it is needed).
    pub sin2_theta0: f64,
    /// cos α = h·z.
    pub cos_alpha: f64,
    /// tan²α = (h_x² + h_y²)/h_z², computed from ωi + ωr without a square root.
    pub tan2_alpha: f64,
}

impl LocalAngles {
    /// The angles of the pair (ωi, ωr), both in the upper hemisphere. `sin_i`, `sin_r` are
    /// |sin θ| of the two zeniths (passed in because the caller has them exactly).
    pub(crate) fn from_directions(wi: Vec3, wr: Vec3, sin_i: f64, sin_r: f64) -> Self {
        let sum = wi + wr;
        let diff = wi - wr;
        let transverse2 = sum.x * sum.x + sum.y * sum.y;
        Self::assemble(wi.z, sin_i, wr.z, sin_r, transverse2, sum.z, diff.dot(diff))
    }

    /// The common tail of both constructors, from |(ωi + ωr)_xy|², (ωi + ωr)_z and |ωi − ωr|².
    #[inline]
    fn assemble(
        cos_i: f64,
        sin_i: f64,
        cos_r: f64,
        sin_r: f64,
        transverse2: f64,
        sum_z: f64,
        diff2: f64,
    ) -> Self {
        let len_sum = (transverse2 + sum_z * sum_z).sqrt();
        Self {
            cos_i,
            sin_i,
            cos_r,
            sin_r,
            cos_theta0: 0.5 * len_sum,
            sin2_theta0: 0.25 * diff2,
            cos_alpha: sum_z / len_sum,
            tan2_alpha: transverse2 / (sum_z * sum_z),
        }
    }

    /// The in-plane angles for signed zeniths θi, θr in radians (φi = 0, φr = 180°):
    /// ωi = (sin θi, 0, cos θi), ωr = (−sin θr, 0, cos θr). This is [`Self::from_directions`]
    /// with y = 0 written out, so it agrees with the general path to the last bit.
    pub(crate) fn in_plane(theta_i_rad: f64, theta_r_rad: f64) -> Self {
        let (si, ci) = libm::sincos(theta_i_rad);
        let (sr, cr) = libm::sincos(theta_r_rad);
        // ωi + ωr = (si − sr, 0, ci + cr); ωi − ωr = (si + sr, 0, ci − cr).
        let sx = si - sr;
        let dx = si + sr;
        let dz = ci - cr;
        Self::assemble(
            ci,
            si.abs(),
            cr,
            sr.abs(),
            sx * sx,
            ci + cr,
            dx * dx + dz * dz,
        )
    }

    /// sin θ0 = |ωi − ωr|/2.
    pub fn sin_theta0(&self) -> f64 {
        self.sin2_theta0.sqrt()
    }

    /// sin 2θ0 = 2 sin θ0 cos θ0: the angle between ωi and ωr is 2θ0, so this is the
    /// generalization of the paper's sin(θi + θr) (equal to it in plane wherever θi + θr ≥ 0).
    pub fn sin_two_theta0(&self) -> f64 {
        2.0 * self.sin_theta0() * self.cos_theta0
    }
}

/// An in-plane θr scan at fixed θi with its angles computed once: the geometry of a measured
/// curve, for evaluating many models on it (a fit evaluates the same curve hundreds of times;
/// [`crate::Model::eval_scan`], [`crate::Model::eval_scan_with_gradient`]). The values are
/// bit for bit those of [`crate::Model::eval_in_plane_scan`] on the same angles.
#[derive(Debug, Clone, PartialEq)]
pub struct InPlaneScan {
    theta_i_deg: f64,
    /// Per θr: the [`LocalAngles`] and the angle β = |θr − θi| to the specular direction (rad).
    points: Vec<(LocalAngles, f64)>,
    /// The parameter-independent factors of each point, in columns, for the fast kernel of
    /// the one-lobe model ([`crate::model::ScanColumns`]).
    columns: crate::model::ScanColumns,
}

impl InPlaneScan {
    /// The scan at incidence `theta_i_deg` over `theta_r_deg` (signed, degrees, each in
    /// (−90°, 90°); the in-plane convention of [`Geometry::in_plane`]).
    ///
    /// # Errors
    /// [`BrdfError::ZenithOutOfRange`] for the first zenith out of range.
    pub fn new(theta_i_deg: f64, theta_r_deg: &[f64]) -> Result<Self, BrdfError> {
        let ti = error::zenith_deg("theta_i_deg", theta_i_deg)?;
        let ti_rad = ti.to_radians();
        let points = theta_r_deg
            .iter()
            .map(|&tr| {
                let tr = error::zenith_deg("theta_r_deg", tr)?;
                Ok(in_plane_point(ti, ti_rad, tr))
            })
            .collect::<Result<Vec<_>, BrdfError>>()?;
        let columns = crate::model::ScanColumns::new(points.iter().map(|(a, _)| a));
        Ok(Self {
            theta_i_deg: ti,
            points,
            columns,
        })
    }

    /// θi in degrees.
    pub fn theta_i_deg(&self) -> f64 {
        self.theta_i_deg
    }

    /// Number of θr.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// No θr at all.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The angles and β of each point.
    pub(crate) fn points(&self) -> &[(LocalAngles, f64)] {
        &self.points
    }

    /// The points' parameter-independent factors, in columns.
    pub(crate) fn columns(&self) -> &crate::model::ScanColumns {
        &self.columns
    }
}

/// Points at any geometries, each with its analyzer, with everything the directions alone
/// determine computed once: the point set of a material fit, or the nodes of an
/// instrument's response, for evaluating many models on it ([`crate::Model::eval_points`],
/// [`crate::Model::eval_points_with_gradient`]).
///
/// Per point it keeps the [`LocalAngles`], the angle β to the specular direction
/// ([`crate::coherent::angle_to_specular`]), the analyzer's weights of R_s and R_p in the
/// facet term ([`crate::mueller::FacetColumn::analyzer`]: out of plane the facet's s/p frame
/// is rotated against the detector's) and in the coherent spike, and the one-lobe kernel's
/// columns. Its values are those of [`crate::Model::eval`] at each point's [`Geometry`] (to
/// rounding: the analyzer's rotation is applied as two weights instead of a Jones product).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GeometryScan {
    points: Vec<(LocalAngles, f64)>,
    facet: Vec<[f64; 2]>,
    spike: Vec<[f64; 2]>,
    columns: crate::model::ScanColumns,
}

impl GeometryScan {
    /// The points `geoms`, point `i` seen through analyzer `pols[i]`.
    ///
    /// # Errors
    /// [`BrdfError::LengthMismatch`] if the two slices differ in length.
    pub fn new(geoms: &[Geometry], pols: &[Polarization]) -> Result<Self, BrdfError> {
        error::same_length(geoms.len(), pols.len())?;
        let facet: Vec<[f64; 2]> = geoms
            .iter()
            .zip(pols)
            .map(|(g, &pol)| match pol {
                // (½, ½) at every geometry: no rotation to compute.
                Polarization::Unpolarized => [0.5, 0.5],
                _ => FacetColumn::new(g).analyzer(pol),
            })
            .collect();
        let spike: Vec<[f64; 2]> = pols.iter().map(|&p| plane_weights(p)).collect();
        Self::weighted(geoms, &facet, &spike)
    }

    /// The points `geoms` read with explicit weights: point `i`'s facet term sees
    /// `facet[i][0]` R_s + `facet[i][1]` R_p (at the facet's θ0), its coherent spike
    /// `spike[i][0]` R_s + `spike[i][1]` R_p (at θi) — an analyzer at any angle to the ray's
    /// s/p frame (as the nodes of an instrument's response see it).
    ///
    /// # Errors
    /// [`BrdfError::LengthMismatch`] if the slices differ in length.
    pub fn weighted(
        geoms: &[Geometry],
        facet: &[[f64; 2]],
        spike: &[[f64; 2]],
    ) -> Result<Self, BrdfError> {
        error::same_length(geoms.len(), facet.len())?;
        error::same_length(geoms.len(), spike.len())?;
        let points: Vec<(LocalAngles, f64)> = geoms
            .iter()
            .map(|g| (g.local, crate::coherent::angle_to_specular(g.wi, g.wr)))
            .collect();
        let columns = crate::model::ScanColumns::new(points.iter().map(|(a, _)| a));
        Ok(Self {
            points,
            facet: facet.to_vec(),
            spike: spike.to_vec(),
            columns,
        })
    }

    /// The points at indices `idx` (in that order), as a scan of their own.
    ///
    /// # Panics
    /// If an index is out of range.
    pub fn gather(&self, idx: &[usize]) -> Self {
        let points: Vec<(LocalAngles, f64)> = idx.iter().map(|&i| self.points[i]).collect();
        let columns = crate::model::ScanColumns::new(points.iter().map(|(a, _)| a));
        Self {
            facet: idx.iter().map(|&i| self.facet[i]).collect(),
            spike: idx.iter().map(|&i| self.spike[i]).collect(),
            points,
            columns,
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// No points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Per point: the angles and β.
    pub(crate) fn points(&self) -> &[(LocalAngles, f64)] {
        &self.points
    }

    /// Per point: the facet term's weights of R_s and R_p.
    pub(crate) fn weights(&self) -> &[[f64; 2]] {
        &self.facet
    }

    /// Per point: the coherent spike's weights of R_s and R_p.
    pub(crate) fn spike_weights(&self) -> &[[f64; 2]] {
        &self.spike
    }

    /// The points' parameter-independent factors, in columns.
    pub(crate) fn columns(&self) -> &crate::model::ScanColumns {
        &self.columns
    }
}

/// The weights of R_s and R_p an analyzer sees of a reflection in its own plane of
/// incidence: (1, 0) for s, (0, 1) for p, (½, ½) for none.
pub fn plane_weights(pol: Polarization) -> [f64; 2] {
    match pol {
        Polarization::S => [1.0, 0.0],
        Polarization::P => [0.0, 1.0],
        Polarization::Unpolarized => [0.5, 0.5],
    }
}

/// The [`LocalAngles`] and β (rad) of the in-plane pair (θi, θr), θi also in radians.
#[inline]
pub(crate) fn in_plane_point(ti_deg: f64, ti_rad: f64, tr_deg: f64) -> (LocalAngles, f64) {
    let a = LocalAngles::in_plane(ti_rad, tr_deg.to_radians());
    // In plane the angle between ωr and the specular direction is |θr − θi|.
    (a, (tr_deg - ti_deg).abs().to_radians())
}

/// A measurement geometry (θi, φi, θr, φr), validated, with its derived vectors and angles.
///
/// Build it from degrees with [`Geometry::new`] (out of plane) or [`Geometry::in_plane`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    theta_i_deg: f64,
    phi_i_deg: f64,
    theta_r_deg: f64,
    phi_r_deg: f64,
    wi: Vec3,
    wr: Vec3,
    /// (sin φ, cos φ) of the two azimuths, for the s/p frames of the polarimetric model.
    sc_phi_i: (f64, f64),
    sc_phi_r: (f64, f64),
    local: LocalAngles,
}

impl Geometry {
    /// A general (out-of-plane) geometry from zeniths θi, θr ∈ (−90°, 90°) and any finite
    /// azimuths φi, φr, all in degrees.
    pub fn new(
        theta_i_deg: f64,
        phi_i_deg: f64,
        theta_r_deg: f64,
        phi_r_deg: f64,
    ) -> Result<Self, BrdfError> {
        error::zenith_deg("theta_i_deg", theta_i_deg)?;
        error::zenith_deg("theta_r_deg", theta_r_deg)?;
        error::finite("phi_i_deg", phi_i_deg)?;
        error::finite("phi_r_deg", phi_r_deg)?;
        let (sti, cti) = libm::sincos(theta_i_deg.to_radians());
        let (str_, ctr) = libm::sincos(theta_r_deg.to_radians());
        let sc_phi_i = sin_cos_deg(phi_i_deg);
        let sc_phi_r = sin_cos_deg(phi_r_deg);
        let wi = Vec3::new(sti * sc_phi_i.1, sti * sc_phi_i.0, cti);
        let wr = Vec3::new(str_ * sc_phi_r.1, str_ * sc_phi_r.0, ctr);
        Ok(Self {
            theta_i_deg,
            phi_i_deg,
            theta_r_deg,
            phi_r_deg,
            wi,
            wr,
            sc_phi_i,
            sc_phi_r,
            local: LocalAngles::from_directions(wi, wr, sti.abs(), str_.abs()),
        })
    }

    /// The paper's in-plane geometry: φi = 0°, φr = 180°, signed θr (θr = θi is specular,
    /// θr < 0 the back-scatter side).
    pub fn in_plane(theta_i_deg: f64, theta_r_deg: f64) -> Result<Self, BrdfError> {
        Self::new(theta_i_deg, 0.0, theta_r_deg, 180.0)
    }

    /// The reciprocal geometry (source and detector exchanged).
    pub fn swapped(&self) -> Self {
        Self {
            theta_i_deg: self.theta_r_deg,
            phi_i_deg: self.phi_r_deg,
            theta_r_deg: self.theta_i_deg,
            phi_r_deg: self.phi_i_deg,
            wi: self.wr,
            wr: self.wi,
            sc_phi_i: self.sc_phi_r,
            sc_phi_r: self.sc_phi_i,
            local: LocalAngles::from_directions(
                self.wr,
                self.wi,
                self.local.sin_r,
                self.local.sin_i,
            ),
        }
    }

    /// θi in degrees, as given.
    pub fn theta_i_deg(&self) -> f64 {
        self.theta_i_deg
    }
    /// φi in degrees, as given.
    pub fn phi_i_deg(&self) -> f64 {
        self.phi_i_deg
    }
    /// θr in degrees, as given.
    pub fn theta_r_deg(&self) -> f64 {
        self.theta_r_deg
    }
    /// φr in degrees, as given.
    pub fn phi_r_deg(&self) -> f64 {
        self.phi_r_deg
    }
    /// Unit vector towards the source, ωi.
    pub fn wi(&self) -> Vec3 {
        self.wi
    }
    /// Unit vector towards the detector, ωr.
    pub fn wr(&self) -> Vec3 {
        self.wr
    }
    /// The half vector h.
    pub fn half_vector(&self) -> Vec3 {
        half_vector(self.wi, self.wr)
    }
    /// The cosines and sines of θi, θr, θ0 and α.
    pub fn local(&self) -> &LocalAngles {
        &self.local
    }
    /// θ0, the angle between ωi and h (the facet's angle of incidence), in radians.
    pub fn theta0_rad(&self) -> f64 {
        self.local.sin_theta0().atan2(self.local.cos_theta0)
    }
    /// θ0 in degrees.
    pub fn theta0_deg(&self) -> f64 {
        self.theta0_rad().to_degrees()
    }
    /// α, the angle between h and the surface normal, in radians.
    pub fn alpha_rad(&self) -> f64 {
        self.local.tan2_alpha.sqrt().atan()
    }
    /// α in degrees.
    pub fn alpha_deg(&self) -> f64 {
        self.alpha_rad().to_degrees()
    }
    /// (sin φi, cos φi).
    pub(crate) fn sin_cos_phi_i(&self) -> (f64, f64) {
        self.sc_phi_i
    }
    /// (sin φr, cos φr).
    pub(crate) fn sin_cos_phi_r(&self) -> (f64, f64) {
        self.sc_phi_r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn in_plane_specular_has_alpha_zero_and_theta0_theta_i() {
        let g = Geometry::in_plane(30.0, 30.0).unwrap();
        assert!(g.alpha_deg().abs() < 1e-12);
        assert!((g.theta0_deg() - 30.0).abs() < 1e-12);
        // The specular direction of ωi.
        let s = specular_direction(g.wi());
        assert!((s - g.wr()).norm() < 1e-15);
    }

    #[test]
    fn in_plane_half_angles() {
        // θ0 = |θi + θr|/2, α = |θi − θr|/2 in plane.
        for (ti, tr) in [(30.0, 50.0), (10.0, -40.0), (60.0, -20.0), (45.0, 89.0)] {
            let g = Geometry::in_plane(ti, tr).unwrap();
            let l = LocalAngles::in_plane(f64::to_radians(ti), f64::to_radians(tr));
            assert!((g.theta0_deg() - f64::abs(ti + tr) / 2.0).abs() < 1e-12);
            assert!((g.alpha_deg() - f64::abs(ti - tr) / 2.0).abs() < 1e-12);
            assert_eq!(
                *g.local(),
                l,
                "general and in-plane paths agree bit for bit"
            );
        }
    }

    #[test]
    fn back_scatter_side_is_source_side() {
        let g = Geometry::in_plane(30.0, -30.0).unwrap();
        assert!(
            (g.wr() - g.wi()).norm() < 1e-15,
            "θr = −θi is retro-reflection"
        );
        let g = Geometry::new(30.0, 0.0, 30.0, 0.0).unwrap();
        assert!((g.wr() - g.wi()).norm() < 1e-15);
    }

    #[test]
    fn signed_zenith_equals_flipped_azimuth() {
        let a = direction(f64::to_radians(-25.0), f64::to_radians(40.0));
        let b = direction(f64::to_radians(25.0), f64::to_radians(220.0));
        assert!((a - b).norm() < 1e-15);
    }

    #[test]
    fn rejects_bad_angles() {
        assert!(Geometry::in_plane(90.0, 0.0).is_err());
        assert!(Geometry::in_plane(0.0, -90.0).is_err());
        assert!(Geometry::new(10.0, f64::NAN, 10.0, 0.0).is_err());
        assert!(Geometry::new(f64::NAN, 0.0, 10.0, 0.0).is_err());
    }

    #[test]
    fn swapped_is_reciprocal_pair() {
        let g = Geometry::new(20.0, 10.0, 50.0, 250.0).unwrap();
        let s = g.swapped();
        assert_eq!(s.wi(), g.wr());
        assert_eq!(s.wr(), g.wi());
        assert!((s.local().cos_theta0 - g.local().cos_theta0).abs() < 1e-15);
    }
}
