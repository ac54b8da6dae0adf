//! The fit-trust corpus: synthetic in-plane curves whose truth is known, made to be hard the
//! way measured curves are — every distribution and every lobe pair, multiplicative noise,
//! an instrument floor written into the data, peaks narrower than the sampling, grazing
//! incidence. Deterministic (SplitMix64 seeds per curve).
//!
//! Used by `tests/trust.rs` (a subset) and `benches/corpus.rs` (all of it).

#![allow(dead_code)]

use specula_analysis::{CurveData, CurveId, Family, ModelSpec};
use specula_brdf::{Distribution, Index, Lobe, Model, ModelParams, Normalization, Polarization};
use specula_fit::SplitMix64;

/// One curve of the corpus.
#[derive(Debug, Clone)]
pub struct CorpusCurve {
    /// A readable tag: family, θi, shape, spacing, noise, floor.
    pub name: String,
    /// The model the points were drawn from (`None`: the demo generator, none of the
    /// fitted families).
    pub truth: Option<ModelParams>,
    /// The family fitted to it (the truth's).
    pub spec: ModelSpec,
    /// The points.
    pub curve: CurveData,
}

const DISTRIBUTIONS: [Distribution; 4] = [
    Distribution::Beckmann,
    Distribution::PaperExponential,
    Distribution::ScatmechExponential,
    Distribution::Ggx,
];

/// Standard normal by Box–Muller.
fn normal(rng: &mut SplitMix64) -> f64 {
    let u = rng.next_f64().max(1e-300);
    let v = rng.next_f64();
    (-2.0 * u.ln()).sqrt() * (2.0 * core::f64::consts::PI * v).cos()
}

/// θr from −85° to 85° every `step` degrees.
fn theta_r(step: f64) -> Vec<f64> {
    let n = (170.0 / step).floor() as i64;
    (0..=n).map(|i| -85.0 + i as f64 * step).collect()
}

/// Points of `truth` at θi on the θr grid of `step`, with multiplicative log-normal noise of
/// `noise` (relative σ) and values below `floor` written as `floor`.
fn draw(
    truth: &ModelParams,
    theta_i: f64,
    step: f64,
    noise: f64,
    floor: Option<f64>,
    seed: u64,
    name: &str,
) -> Option<CurveData> {
    let model = Model::new(*truth).ok()?;
    let mut rng = SplitMix64::new(seed);
    let (mut tr, mut f) = (Vec::new(), Vec::new());
    for t in theta_r(step) {
        let Ok(v) = model.eval_in_plane(theta_i, t, 1550.0, Polarization::S) else {
            continue;
        };
        let mut y = v * (noise * normal(&mut rng)).exp();
        if let Some(fl) = floor {
            y = y.max(fl);
        }
        tr.push(t);
        f.push(y);
    }
    let id = CurveId {
        sample: name.to_string(),
        polarization: Polarization::S,
        lambda_nm: 1550.0,
        theta_i_deg: theta_i,
    };
    CurveData::new(id, tr, f, vec![]).ok()
}

fn single(d: Distribution, rho_d: f64, rho_s: f64, m: f64, n: f64) -> ModelParams {
    ModelParams {
        rho_d,
        lobe: Lobe {
            rho_s,
            distribution: d,
            m,
        },
        lobe2: None,
        lobe3: None,
        index: Index::Real(n),
        shadowing: specula_brdf::Shadowing::VCavity,
        normalization: Normalization::Paper,
        coherent: None,
    }
}

/// The demo dataset's curves at 1250, 1550 and 2250 nm and θi = 10°, 30°, 50°, 70°, both
/// analyzers, every sample (Student-t facet slopes with a coherent spike: a model mismatch
/// like a measured curve's), to be fitted with the paper's two distributions, unweighted.
pub fn demo_corpus() -> Vec<CorpusCurve> {
    let ds = specula_demo::generate(&specula_demo::DemoConfig::default()).expect("demo");
    let mut out = Vec::new();
    for lambda in [1250.0, 1550.0, 2250.0] {
        for ti in [10.0, 30.0, 50.0, 70.0] {
            let sel = specula_data::Selection {
                lambda_nm: Some(lambda),
                theta_i_deg: Some(ti),
                ..specula_data::Selection::default()
            };
            for curve in specula_analysis::curves(&ds, &sel) {
                for d in [Distribution::Beckmann, Distribution::PaperExponential] {
                    let spec = ModelSpec::paper(d);
                    out.push(CorpusCurve {
                        name: format!("demo {} {}", spec.family_name(), curve.id),
                        truth: None,
                        spec,
                        curve: curve.clone(),
                    });
                }
            }
        }
    }
    out
}

/// The synthetic corpus.
pub fn corpus() -> Vec<CorpusCurve> {
    let mut out = Vec::new();
    let mut seed = 0x0C0_2B05_u64;
    let mut push = |out: &mut Vec<CorpusCurve>,
                    truth: ModelParams,
                    ti: f64,
                    step: f64,
                    noise: f64,
                    floor: Option<f64>,
                    tag: String| {
        seed += 1;
        let family = match truth.lobe2 {
            None => Family::Single(truth.lobe.distribution),
            Some(l2) => Family::Mix(truth.lobe.distribution, l2.distribution),
        };
        let spec = ModelSpec {
            family,
            ..ModelSpec::paper(truth.lobe.distribution)
        };
        let name = format!("{} θi={ti} {tag}", spec.family_name());
        if let Some(curve) = draw(&truth, ti, step, noise, floor, seed, &name) {
            out.push(CorpusCurve {
                name,
                truth: Some(truth),
                spec,
                curve,
            });
        }
    };
    // Single lobes: narrow / medium / broad, clean-ish and with a floor, four incidences.
    for d in DISTRIBUTIONS {
        for &ti in &[10.0, 30.0, 60.0, 78.0] {
            for &(m, rho_d, rho_s, n) in &[
                (0.03, 0.02, 0.6, 1.6),
                (0.12, 0.08, 0.9, 2.5),
                (0.4, 0.2, 0.5, 1.3),
            ] {
                let truth = single(d, rho_d, rho_s, m, n);
                push(
                    &mut out,
                    truth,
                    ti,
                    1.0,
                    0.03,
                    None,
                    format!("m={m} step 1° 3% noise"),
                );
                push(
                    &mut out,
                    truth,
                    ti,
                    1.0,
                    0.05,
                    Some(1e-2 * rho_d),
                    format!("m={m} step 1° 5% noise floor"),
                );
            }
        }
        // Peaks narrower than the sampling.
        for &ti in &[11.25, 45.0] {
            let truth = single(d, 0.01, 0.8, 0.006, 1.5);
            push(
                &mut out,
                truth,
                ti,
                0.7,
                0.02,
                None,
                "sub-sample peak step 0.7°".into(),
            );
            push(
                &mut out,
                truth,
                ti,
                2.0,
                0.02,
                Some(1e-4),
                "sub-sample peak step 2° floor 1e-4".into(),
            );
        }
    }
    // Every pair (a ≤ b): a narrow lobe over a broad one.
    for (ia, a) in DISTRIBUTIONS.iter().enumerate() {
        for b in &DISTRIBUTIONS[ia..] {
            for &ti in &[20.0, 50.0, 75.0] {
                for &(m1, m2, r1, r2) in &[(0.03, 0.3, 0.6, 0.2), (0.08, 0.5, 0.4, 0.3)] {
                    let mut truth = single(*a, 0.03, r1, m1, 1.8);
                    truth.lobe2 = Some(Lobe {
                        rho_s: r2,
                        distribution: *b,
                        m: m2,
                    });
                    push(
                        &mut out,
                        truth,
                        ti,
                        1.0,
                        0.03,
                        None,
                        format!("m={m1}+{m2} 3% noise"),
                    );
                }
            }
        }
    }
    out
}
