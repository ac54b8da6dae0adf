//! A model drawn against θr: its curve on the one θr grid, and its log residuals.

use specula_brdf::{Model, Polarization};

/// The θr step of every model curve, in degrees: 0.25°, in the explorer and in
/// `specula plot` alike (before, the page drew 0.5° and the CLI 0.25°). The finer of the
/// two: a smooth sample's specular lobe is a few degrees wide, and at 0.5° its peak is a
/// corner in a 1400-pixel figure, while 720 evaluations of a model across ±90° cost far
/// less than drawing them.
pub const MODEL_STEP_DEG: f64 = 0.25;

/// How far from grazing a model curve reaches: |θr| ≤ 89.5°.
pub const MODEL_LIMIT_DEG: f64 = 89.5;

/// `m` at θi over the θr axis `x` (within ±[`MODEL_LIMIT_DEG`]) in [`MODEL_STEP_DEG`]
/// steps from its low end; points where the model is undefined (such as retro-reflection
/// under the paper's normalization) or not > 0 are skipped (log axes).
pub fn model_curve(
    m: &Model,
    ti: f64,
    l: f64,
    pol: Polarization,
    x: (f64, f64),
) -> Vec<(f64, f64)> {
    let (lo, hi) = (x.0.max(-MODEL_LIMIT_DEG), x.1.min(MODEL_LIMIT_DEG));
    let n = ((hi - lo) / MODEL_STEP_DEG).floor().max(0.0) as usize;
    (0..=n)
        .map(|i| lo + MODEL_STEP_DEG * i as f64)
        .filter_map(|tr| {
            m.eval_in_plane(ti, tr, l, pol)
                .ok()
                .filter(|f| *f > 0.0 && f.is_finite())
                .map(|f| (tr, f))
        })
        .collect()
}

/// ln f_model − ln f at each measured (θr, f) where the model is > 0.
pub fn log_residuals(
    m: &Model,
    ti: f64,
    l: f64,
    pol: Polarization,
    measured: &[(f64, f64)],
) -> Vec<(f64, f64)> {
    measured
        .iter()
        .filter_map(|&(tr, f)| {
            let fm = m.eval_in_plane(ti, tr, l, pol).ok().filter(|v| *v > 0.0)?;
            Some((tr, fm.ln() - f.ln()))
        })
        .collect()
}
