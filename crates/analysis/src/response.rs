//! The instrument's response in the fit ([`crate::FitConfig::response`]): with a
//! [`ResponseSpec`], each curve's model value is what the instrument measures — the model
//! averaged over the incident beam's cone and the detector's aperture
//! ([`specula_brdf::response`]: projected-solid-angle average, Nicodemus et al. 1977; polar
//! product rule, Stroud 1971; the analyzer fixed on the detector) — instead of the point value.
//!
//! The nodes of every point are computed once, when the curve is prepared, and read
//! through the curve's analyzer as a point set ([`ResponsePoints`]: each node's facet term
//! and spike with the analyzer's weights of R_s and R_p at its angle to the ray); an
//! evaluation is then (nodes per point) × (one evaluation of specula-brdf's point kernel)
//! per point.
//!
//! **The Jacobian** is analytic: the average is linear in the model, so ∂f̄/∂p = Σ_k w_k
//! ∂f_k/∂p with the nodes' gradients at any geometry
//! ([`specula_brdf::Model::eval_points_with_gradient`]).

use specula_brdf::{
    BrdfError, Geometry, Model, Polarization, Response, ResponsePoints, ResponseSpec,
};

use crate::fitting::Prepared;

/// Whether every ray of the response's beam and aperture at the in-plane point
/// (`theta_i_deg`, `theta_r_deg`) is above the horizon; a point where one is not is excluded
/// as undefined geometry, like a point the model is not defined at.
pub(crate) fn usable(response: &Response, theta_i_deg: f64, theta_r_deg: f64) -> bool {
    Geometry::in_plane(theta_i_deg, theta_r_deg)
        .and_then(|g| response.nodes(&g))
        .is_ok()
}

/// The response's nodes of a prepared curve's points, read through its analyzer `pol`.
pub(crate) fn scan(
    response: &Response,
    theta_i_deg: f64,
    theta_r_deg: &[f64],
    pol: Polarization,
) -> Result<ResponsePoints, BrdfError> {
    response
        .in_plane_scan(theta_i_deg, theta_r_deg)?
        .points(pol)
}

/// The built response of `spec`, if any.
pub(crate) fn build(spec: Option<ResponseSpec>) -> Result<Option<Response>, BrdfError> {
    spec.map(Response::new).transpose()
}

/// The model values of `model` over every segment into `out` (convolved where the segment
/// has a response, the point values where not); false where the model fails.
pub(crate) fn values(model: &Model, segments: &[Prepared], out: &mut [f64]) -> bool {
    let mut off = 0;
    for seg in segments {
        let len = seg.theta_r.len();
        let o = &mut out[off..off + len];
        let ok = match &seg.response {
            Some(r) => r.eval(model, seg.lambda_nm, o).is_ok(),
            None => model
                .eval_scan(&seg.scan, seg.lambda_nm, seg.pol, o)
                .is_ok(),
        };
        if !ok {
            return false;
        }
        off += len;
    }
    true
}

/// The convolved values `f` and Jacobian ∂f/∂p (row-major, the model's
/// [`specula_brdf::ModelParams::n_params`] columns) of `model` over every segment (module
/// docs; the point values and their gradient where a segment has no response); false where
/// the model fails at a point.
pub(crate) fn jacobian(
    model: &Model,
    segments: &[Prepared],
    f: &mut [f64],
    out: &mut [f64],
) -> bool {
    let n = model.params().n_params();
    let mut off = 0;
    for seg in segments {
        let len = seg.theta_r.len();
        let (fs, js) = (&mut f[off..off + len], &mut out[off * n..(off + len) * n]);
        let ok = match &seg.response {
            Some(r) => r.eval_with_gradient(model, seg.lambda_nm, fs, js).is_ok(),
            None => model
                .eval_scan_with_gradient(&seg.scan, seg.lambda_nm, seg.pol, fs, js)
                .is_ok(),
        };
        if !ok {
            return false;
        }
        off += len;
    }
    true
}
