//! The instrument's response: what a goniometer with a finite detector aperture and a
//! divergent incident beam measures at a nominal geometry.
//!
//! # The measured value
//!
//! A real instrument does not sample f at one pair of directions. Its source illuminates the
//! sample from a cone C_i of directions around the nominal ωi (the beam's divergence, half-angle
//! β, uniform radiance across it), and its detector collects the flux leaving into the cone C_r
//! of its aperture around the nominal ωr (a circular aperture of solid angle Ω_r, half-angle
//! α = arccos(1 − Ω_r/2π), uniform responsivity across it). The flux reaching the detector is
//! ∫∫ f L_i cos θi cos θr dωi dωr, and dividing by what a perfect diffuser of unit BRDF would
//! give, the measured BRDF is the average of f over the *projected* solid angles of both cones
//! (Nicodemus, Richmond, Hsia, Ginsberg & Limperis 1977, "Geometrical considerations and
//! nomenclature for reflectance", NBS Monograph 160, §4: the biconical reflectance and the
//! average BRDF f̄ = ρ(C_i; C_r)/Ω′_r with Ω′ = ∫ cos θ dω):
//!
//! ```text
//!            ∫_{C_i} ∫_{C_r} f(ωi, ωr; analyzer) cos θi cos θr dωi dωr
//! f_meas = ───────────────────────────────────────────────────────────────
//!              ∫_{C_i} cos θi dωi  ·  ∫_{C_r} cos θr dωr
//! ```
//!
//! so that a Lambertian surface measures exactly ρd/π whatever the cones. (The paper's
//! Eq. (1) divides by the nominal Ω_r cos θi; the difference from ∫ cos θ dω is a relative
//! O(α²) ≈ 1.5·10⁻⁴ for α = 1°, a calibration constant and not modelled here.)
//!
//! # The analyzer
//!
//! The analyzer is fixed on the detector: its s axis is the nominal beam's s vector
//! s₀ = (−sin φr, cos φr, 0) (the frame of [`crate::mueller`]) and it does not turn with the
//! ray. A ray of the aperture arriving along ωr ≠ ωr₀ sees the axis projected onto its
//! transverse plane, a = (s₀ − (s₀·ωr)ωr)/|…|, at the angle ψ from the ray's own s vector
//! (cos ψ = a·s_r, sin ψ = a·p_r, p_r = ωr × s_r). With unpolarized illumination the ray's
//! Stokes vector is the first column (M00, M10, M20, M30) of the Mueller BRDF in the ray's
//! frame, and an ideal linear analyzer at ψ passes (S0 + S1 cos 2ψ + S2 sin 2ψ)/2 (Born &
//! Wolf §10.8.3; Chipman, Lam & Young 2018, *Polarized Light and Optical Systems* §6.2, for the
//! projection of a polarizer's axis onto an oblique ray). In this crate's normalization
//! (BRDF^s = M00 + M10, [`crate::mueller`]):
//!
//! ```text
//! BRDF^s = M00 + M10 cos 2ψ + M20 sin 2ψ,   BRDF^p = M00 − M10 cos 2ψ − M20 sin 2ψ.
//! ```
//!
//! At the nominal ray ψ = 0 and this is [`crate::Model::eval`]; in plane M20 = 0.
//!
//! # The quadrature
//!
//! Each cone (a spherical cap of half-angle γ_max about its axis c) is mapped onto a disc by
//! Lambert's azimuthal equal-area projection (Snyder 1987, *Map Projections — A Working
//! Manual*, USGS Professional Paper 1395, §24: ρ = 2 sin(γ/2), so ρ dρ = sin γ dγ and the
//! map preserves solid angle exactly), onto the disc of radius R = 2 sin(γ_max/2) (area
//! πR² = 2π(1 − cos γ_max), the cap's solid angle). On the disc the polar product rule
//! (Stroud 1971, *Approximate Calculation of Multiple Integrals*, §2.6, product formulas for
//! the circle; Peirce 1957, Math. Tables Aids Comput. 11, 244): Gauss–Legendre in t = ρ²/R²
//! (dA = R²/2 dt dχ, so t is uniform) with `radial` nodes, times `azimuthal` equally spaced
//! χ_k = 2π(k + ½)/M. It integrates every polynomial in the disc coordinates (x, y) of total
//! degree ≤ min(4·radial − 1, azimuthal − 1) exactly: a monomial of degree d is ρ^d times a
//! trigonometric polynomial of degree d, which the equally spaced χ integrate exactly for
//! d < M; its azimuthal mean vanishes unless d is even, and then ρ^d = (R²t)^{d/2} is a
//! polynomial of degree d/2 in t, exact for d/2 ≤ 2·radial − 1 ([`CapRule::disc_nodes`],
//! tested in `tests/response.rs`). A zero half-angle is one node, the nominal direction.
//!
//! The weights of the average are the rule's weights times cos θ at each node, normalized by
//! their sum (the denominators above, by the same rule).
//!
//! No I/O; angles in degrees at the edge, radians inside.

use crate::error::BrdfError;
use crate::geometry::{Geometry, GeometryScan, Vec3};
use crate::model::{Model, Polarization};
use crate::mueller::{FacetColumn, s_vector};
use core::f64::consts::PI;

/// Largest accepted node count of a rule, per variable.
pub const MAX_NODES: usize = 64;

/// The Gauss–Legendre rule of `n` nodes on [−1, 1]: (nodes ascending, weights).
///
/// Newton's iteration on P_n from Tricomi's initial guess x ≈ cos(π(i − ¼)/(n + ½)), P_n and
/// P_{n−1} from the three-term recurrence (k + 1)P_{k+1} = (2k + 1)x P_k − k P_{k−1}
/// (Abramowitz & Stegun 22.7.10), P′_n = n(x P_n − P_{n−1})/(x² − 1) (A&S 22.8.5), and the
/// weights w = 2/((1 − x²) P′_n(x)²) (A&S 25.4.29). Tested against A&S Table 25.4.
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    let nf = n as f64;
    for i in 0..n.div_ceil(2) {
        let mut z = (PI * (i as f64 + 0.75) / (nf + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, z);
            for k in 1..n {
                let kf = k as f64;
                let p2 = ((2.0 * kf + 1.0) * z * p1 - kf * p0) / (kf + 1.0);
                p0 = p1;
                p1 = p2;
            }
            // p1 = P_n(z), p0 = P_{n−1}(z) (for n = 1: P_1 = z, P_0 = 1).
            dp = nf * (z * p1 - p0) / (z * z - 1.0);
            let dz = p1 / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        let wi = 2.0 / ((1.0 - z * z) * dp * dp);
        x[i] = -z;
        x[n - 1 - i] = z;
        w[i] = wi;
        w[n - 1 - i] = wi;
    }
    if n % 2 == 1 {
        x[n / 2] = 0.0;
    }
    (x, w)
}

/// A polar product rule over a cone of directions (a spherical cap), uniform in solid angle
/// (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct CapRule {
    half_angle_rad: f64,
    /// (ρ/R, cos χ, sin χ, weight) on the unit disc, weights summing to 1.
    disc: Vec<(f64, f64, f64, f64)>,
}

impl CapRule {
    /// The rule over a cap of half-angle `half_angle_rad` ∈ [0, π/2) with `radial`
    /// Gauss–Legendre nodes in ρ² and `azimuthal` equally spaced azimuths (each 1..=64).
    /// A zero half-angle gives the single node at the axis.
    pub fn new(half_angle_rad: f64, radial: usize, azimuthal: usize) -> Result<Self, BrdfError> {
        if !(half_angle_rad.is_finite() && (0.0..PI / 2.0).contains(&half_angle_rad)) {
            return Err(BrdfError::InvalidParameter {
                name: "half_angle_rad",
                requirement: "in [0, π/2)",
                value: half_angle_rad,
            });
        }
        for (name, n) in [("radial", radial), ("azimuthal", azimuthal)] {
            if !(1..=MAX_NODES).contains(&n) {
                return Err(BrdfError::InvalidParameter {
                    name,
                    requirement: "a node count in 1..=64",
                    value: n as f64,
                });
            }
        }
        if half_angle_rad == 0.0 {
            return Ok(Self {
                half_angle_rad,
                disc: vec![(0.0, 1.0, 0.0, 1.0)],
            });
        }
        Ok(Self {
            half_angle_rad,
            disc: Self::disc_nodes(radial, azimuthal),
        })
    }

    /// The polar product rule on the unit disc, normalized to its area: (r, cos χ, sin χ, w)
    /// with Σ w = 1, exact for polynomials in (x, y) = r(cos χ, sin χ) of total degree
    /// ≤ min(4·radial − 1, azimuthal − 1) (module docs).
    pub fn disc_nodes(radial: usize, azimuthal: usize) -> Vec<(f64, f64, f64, f64)> {
        let (x, w) = gauss_legendre(radial);
        let mut out = Vec::with_capacity(radial * azimuthal);
        for (xj, wj) in x.iter().zip(&w) {
            // t = (x + 1)/2 ∈ (0, 1), weight w/2 (sums to 1); r = √t.
            let r = (0.5 * (xj + 1.0)).sqrt();
            for k in 0..azimuthal {
                let chi = 2.0 * PI * (k as f64 + 0.5) / azimuthal as f64;
                let (s, c) = chi.sin_cos();
                out.push((r, c, s, 0.5 * wj / azimuthal as f64));
            }
        }
        out
    }

    /// The half-angle (rad).
    pub fn half_angle_rad(&self) -> f64 {
        self.half_angle_rad
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.disc.len()
    }

    /// Never: a rule has at least one node.
    pub fn is_empty(&self) -> bool {
        self.disc.is_empty()
    }

    /// The directions and weights (summing to 1: the mean over the cap's solid angle) of the
    /// rule on the cap about the unit `axis`. The disc point (ρ, χ) maps to the polar angle
    /// γ = 2 arcsin(ρ/2) from the axis (Lambert equal-area), at azimuth χ about it measured
    /// from e1 = the unit vector of axis × ẑ (or x̂ at the pole), e2 = axis × e1.
    pub fn directions(&self, axis: Vec3) -> Vec<(Vec3, f64)> {
        let (e1, e2) = transverse_basis(axis);
        let big_r = 2.0 * (0.5 * self.half_angle_rad).sin();
        self.disc
            .iter()
            .map(|&(r, c, s, w)| {
                let rho = big_r * r;
                // cos γ = 1 − ρ²/2, sin γ = ρ √(1 − ρ²/4).
                let cos_g = 1.0 - 0.5 * rho * rho;
                let sin_g = rho * (1.0 - 0.25 * rho * rho).sqrt();
                let d = axis.scale(cos_g) + e1.scale(sin_g * c) + e2.scale(sin_g * s);
                (d, w)
            })
            .collect()
    }
}

/// Two unit vectors completing `axis` to a right-handed orthonormal basis.
fn transverse_basis(axis: Vec3) -> (Vec3, Vec3) {
    let z = Vec3::new(0.0, 0.0, 1.0);
    let c = axis.cross(z);
    let n = c.norm();
    let e1 = if n > 1e-12 {
        c.scale(1.0 / n)
    } else {
        Vec3::new(1.0, 0.0, 0.0)
    };
    (e1, axis.cross(e1))
}

/// The instrument's response constants: the detector's circular aperture and the incident
/// beam's divergence, and the node counts of their rules.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ResponseSpec {
    /// The detector's solid angle Ω_r (sr), a circular aperture uniform over it.
    pub omega_r_sr: f64,
    /// The incident beam's divergence: half-angle of its cone (degrees, uniform radiance
    /// across it); 0 for a collimated beam.
    pub beam_divergence_deg: f64,
    /// Gauss–Legendre nodes in ρ² over each cone.
    pub radial_nodes: usize,
    /// Equally spaced azimuths over each cone.
    pub azimuthal_nodes: usize,
}

impl ResponseSpec {
    /// The aperture's half-angle α = arccos(1 − Ω_r/2π), degrees (a cap of solid angle
    /// Ω_r = 2π(1 − cos α)).
    pub fn aperture_half_angle_deg(&self) -> f64 {
        (1.0 - self.omega_r_sr / (2.0 * PI)).acos().to_degrees()
    }
}

/// The instrument's response, its two rules built ([`ResponseSpec`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Response {
    spec: ResponseSpec,
    aperture: CapRule,
    beam: CapRule,
}

/// One quadrature node of a measured point: the pair of directions, its weight in the
/// average (cos θi cos θr times the rules' weights, normalized), and the analyzer's angle ψ
/// from the ray's s vector (as cos 2ψ, sin 2ψ).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResponseNode {
    /// The node's geometry (ωi in the beam, ωr in the aperture).
    pub geometry: Geometry,
    /// Its weight; a point's weights sum to 1.
    pub weight: f64,
    /// cos 2ψ.
    pub cos_2psi: f64,
    /// sin 2ψ.
    pub sin_2psi: f64,
}

impl ResponseNode {
    /// What the analyzer `pol`, fixed on the detector, reads of the ray's Stokes column
    /// (M00, M10, M20): M00 ± (M10 cos 2ψ + M20 sin 2ψ), or M00 without an analyzer.
    pub fn analyzed(&self, m00: f64, m10: f64, m20: f64, pol: Polarization) -> f64 {
        let lin = m10 * self.cos_2psi + m20 * self.sin_2psi;
        match pol {
            Polarization::S => m00 + lin,
            Polarization::P => m00 - lin,
            Polarization::Unpolarized => m00,
        }
    }
}

/// (θ, φ) in degrees of a unit direction in the upper hemisphere (θ ∈ [0, 90°)).
fn angles_deg(d: Vec3) -> (f64, f64) {
    let t = (d.x * d.x + d.y * d.y).sqrt();
    (t.atan2(d.z).to_degrees(), d.y.atan2(d.x).to_degrees())
}

impl Response {
    /// The response of `spec`: Ω_r ∈ (0, 2π) sr, divergence ∈ [0, 90°), node counts 1..=64.
    pub fn new(spec: ResponseSpec) -> Result<Self, BrdfError> {
        let o = spec.omega_r_sr;
        if !(o.is_finite() && o > 0.0 && o < 2.0 * PI) {
            return Err(BrdfError::InvalidParameter {
                name: "omega_r_sr",
                requirement: "a solid angle in (0, 2π) sr",
                value: o,
            });
        }
        let b = spec.beam_divergence_deg;
        if !(b.is_finite() && (0.0..90.0).contains(&b)) {
            return Err(BrdfError::InvalidParameter {
                name: "beam_divergence_deg",
                requirement: "a half-angle in [0, 90) degrees",
                value: b,
            });
        }
        let aperture = CapRule::new(
            spec.aperture_half_angle_deg().to_radians(),
            spec.radial_nodes,
            spec.azimuthal_nodes,
        )?;
        let beam = CapRule::new(b.to_radians(), spec.radial_nodes, spec.azimuthal_nodes)?;
        Ok(Self {
            spec,
            aperture,
            beam,
        })
    }

    /// The constants.
    pub fn spec(&self) -> &ResponseSpec {
        &self.spec
    }

    /// Nodes per measured point (beam nodes × aperture nodes).
    pub fn nodes_per_point(&self) -> usize {
        self.aperture.len() * self.beam.len()
    }

    /// The nodes of the measurement at the nominal geometry `nominal` (module docs).
    ///
    /// # Errors
    /// [`BrdfError::ZenithOutOfRange`] when a node of either cone reaches the horizon
    /// (θ ≥ 90°): the instrument there sees past the sample's plane.
    pub fn nodes(&self, nominal: &Geometry) -> Result<Vec<ResponseNode>, BrdfError> {
        let (sp0, cp0) = crate::geometry::sin_cos_deg(nominal.phi_r_deg());
        let s0 = s_vector(sp0, cp0);
        let beam = self.beam.directions(nominal.wi());
        let aperture = self.aperture.directions(nominal.wr());
        let mut out = Vec::with_capacity(beam.len() * aperture.len());
        let mut total = 0.0;
        for &(wi, wb) in &beam {
            for &(wr, wa) in &aperture {
                if wi.z <= 0.0 || wr.z <= 0.0 {
                    return Err(BrdfError::ZenithOutOfRange {
                        name: "response node (a ray of the beam or aperture)",
                        value_deg: angles_deg(if wi.z <= 0.0 { wi } else { wr }).0,
                    });
                }
                let (ti, pi) = angles_deg(wi);
                let (tr, pr) = angles_deg(wr);
                let geometry = Geometry::new(ti, pi, tr, pr)?;
                // The analyzer's axis projected on the ray's transverse plane, against the
                // ray's own s / p.
                let (sp, cp) = crate::geometry::sin_cos_deg(pr);
                let s_r = s_vector(sp, cp);
                let p_r = wr.cross(s_r);
                let a = s0 - wr.scale(s0.dot(wr));
                let (c, s) = (a.dot(s_r), a.dot(p_r));
                let n2 = c * c + s * s;
                let (cos_2psi, sin_2psi) = if n2 > 0.0 {
                    ((c * c - s * s) / n2, 2.0 * c * s / n2)
                } else {
                    (1.0, 0.0)
                };
                let weight = wb * wa * wi.z * wr.z;
                total += weight;
                out.push(ResponseNode {
                    geometry,
                    weight,
                    cos_2psi,
                    sin_2psi,
                });
            }
        }
        for n in &mut out {
            n.weight /= total;
        }
        Ok(out)
    }

    /// The nodes of every point of an in-plane scan at `theta_i_deg` (the convention of
    /// [`Geometry::in_plane`]), computed once for the fit's evaluations.
    pub fn in_plane_scan(
        &self,
        theta_i_deg: f64,
        theta_r_deg: &[f64],
    ) -> Result<ResponseScan, BrdfError> {
        let per = self.nodes_per_point();
        let mut nodes = Vec::with_capacity(per * theta_r_deg.len());
        for &tr in theta_r_deg {
            nodes.extend(self.nodes(&Geometry::in_plane(theta_i_deg, tr)?)?);
        }
        Ok(ResponseScan { per, nodes })
    }
}

/// The response's nodes of every point of a curve, computed once ([`Response::in_plane_scan`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ResponseScan {
    per: usize,
    nodes: Vec<ResponseNode>,
}

impl ResponseScan {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.nodes.len().checked_div(self.per).unwrap_or(0)
    }

    /// No point.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The nodes of point `i`.
    pub fn point(&self, i: usize) -> &[ResponseNode] {
        &self.nodes[i * self.per..(i + 1) * self.per]
    }

    /// The measured values of `model` (sr⁻¹) for analyzer `pol` at `lambda_nm` into `out`
    /// (one per point): [`measure`] at every point.
    pub fn eval(
        &self,
        model: &Model,
        lambda_nm: f64,
        pol: Polarization,
        out: &mut [f64],
    ) -> Result<(), BrdfError> {
        if out.len() != self.len() {
            return Err(BrdfError::LengthMismatch {
                inputs: self.len(),
                outputs: out.len(),
            });
        }
        for (i, o) in out.iter_mut().enumerate() {
            *o = measure(self.point(i), model, lambda_nm, pol)?;
        }
        Ok(())
    }
}

impl ResponseScan {
    /// The nodes as a point set for analyzer `pol` ([`ResponsePoints`]): each node's facet
    /// term read through the analyzer at its angle ψ ([`FacetColumn::analyzer_at`]) and its
    /// coherent spike through the mirror's column ((R_s + R_p)/2, (R_s − R_p)/2, 0) — the
    /// weights under which [`Model::eval_points`] gives [`ResponseNode::analyzed`] of
    /// [`Model::mueller`] (and M00 without an analyzer), with the one-lobe kernel and its
    /// analytic gradient.
    ///
    /// # Errors
    /// None in practice (the node slices have equal lengths).
    pub fn points(&self, pol: Polarization) -> Result<ResponsePoints, BrdfError> {
        let geoms: Vec<Geometry> = self.nodes.iter().map(|n| n.geometry).collect();
        let facet: Vec<[f64; 2]> = self
            .nodes
            .iter()
            .map(|n| match pol {
                Polarization::Unpolarized => [0.5, 0.5],
                _ => FacetColumn::new(&n.geometry).analyzer_at(pol, n.cos_2psi, n.sin_2psi),
            })
            .collect();
        let spike: Vec<[f64; 2]> = self
            .nodes
            .iter()
            .map(|n| {
                let c = 0.5 * n.cos_2psi;
                match pol {
                    Polarization::S => [0.5 + c, 0.5 - c],
                    Polarization::P => [0.5 - c, 0.5 + c],
                    Polarization::Unpolarized => [0.5, 0.5],
                }
            })
            .collect();
        Ok(ResponsePoints {
            per: self.per,
            weight: self.nodes.iter().map(|n| n.weight).collect(),
            set: GeometryScan::weighted(&geoms, &facet, &spike)?,
        })
    }
}

/// A response scan's nodes for one analyzer, prepared for repeated evaluation
/// ([`ResponseScan::points`]): the measured value of a point is Σ_k w_k f_k over its nodes,
/// and its gradient Σ_k w_k ∇f_k (the average is linear in the model).
#[derive(Debug, Clone, PartialEq)]
pub struct ResponsePoints {
    per: usize,
    weight: Vec<f64>,
    set: GeometryScan,
}

impl ResponsePoints {
    /// Number of measured points.
    pub fn len(&self) -> usize {
        self.weight.len().checked_div(self.per).unwrap_or(0)
    }

    /// No point.
    pub fn is_empty(&self) -> bool {
        self.weight.is_empty()
    }

    /// The measured values of `model` at `lambda_nm` into `out` (one per point):
    /// [`ResponseScan::eval`] to rounding.
    pub fn eval(&self, model: &Model, lambda_nm: f64, out: &mut [f64]) -> Result<(), BrdfError> {
        crate::error::same_length(self.len(), out.len())?;
        let mut nodes = vec![0.0; self.set.len()];
        model.eval_points(&self.set, lambda_nm, &mut nodes)?;
        for ((o, f), w) in out
            .iter_mut()
            .zip(nodes.chunks_exact(self.per))
            .zip(self.weight.chunks_exact(self.per))
        {
            *o = f.iter().zip(w).map(|(f, w)| w * f).sum();
        }
        Ok(())
    }

    /// [`ResponsePoints::eval`] with the gradient with respect to the flat parameter
    /// vector ([`crate::ModelParams::n_params`] per point, row-major into `jac`): the
    /// weighted sum of the nodes' analytic gradients ([`Model::eval_points_with_gradient`]).
    pub fn eval_with_gradient(
        &self,
        model: &Model,
        lambda_nm: f64,
        out: &mut [f64],
        jac: &mut [f64],
    ) -> Result<(), BrdfError> {
        let np = model.params().n_params();
        crate::error::same_length(self.len(), out.len())?;
        crate::error::same_length(self.len() * np, jac.len())?;
        let mut nodes = vec![0.0; self.set.len()];
        let mut grads = vec![0.0; self.set.len() * np];
        model.eval_points_with_gradient(&self.set, lambda_nm, &mut nodes, &mut grads)?;
        for (i, (o, row)) in out.iter_mut().zip(jac.chunks_exact_mut(np)).enumerate() {
            let r = i * self.per..(i + 1) * self.per;
            let w = &self.weight[r.clone()];
            *o = nodes[r.clone()].iter().zip(w).map(|(f, w)| w * f).sum();
            row.fill(0.0);
            for (g, w) in grads[r.start * np..r.end * np].chunks_exact(np).zip(w) {
                for (a, b) in row.iter_mut().zip(g) {
                    *a += w * b;
                }
            }
        }
        Ok(())
    }
}

/// The measured value Σ_k w_k f_k of `model` over `nodes` (module docs): for an analyzer,
/// f_k from the node's Mueller BRDF through the fixed analyzer ([`ResponseNode::analyzed`]);
/// without one, M00 ([`Model::eval`], frame-independent).
pub fn measure(
    nodes: &[ResponseNode],
    model: &Model,
    lambda_nm: f64,
    pol: Polarization,
) -> Result<f64, BrdfError> {
    let mut sum = 0.0;
    for n in nodes {
        let f = match pol {
            Polarization::Unpolarized => model.eval(&n.geometry, lambda_nm, pol)?,
            Polarization::S | Polarization::P => {
                let m = model.mueller(&n.geometry, lambda_nm)?;
                n.analyzed(m.0[0][0], m.0[1][0], m.0[2][0], pol)
            }
        };
        sum += n.weight * f;
    }
    Ok(sum)
}

/// The measured value Σ_k w_k f(node_k) of any BRDF `f` (a generator of its own, such as the
/// demo's) over `nodes`; `f` returns the node's value for the analyzer (e.g. through
/// [`ResponseNode::analyzed`]).
pub fn measure_with<E>(
    nodes: &[ResponseNode],
    mut f: impl FnMut(&ResponseNode) -> Result<f64, E>,
) -> Result<f64, E> {
    let mut sum = 0.0;
    for n in nodes {
        sum += n.weight * f(n)?;
    }
    Ok(sum)
}
