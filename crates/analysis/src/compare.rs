//! Model comparison per curve, per sample × analyzer and per sample, by SSE (the paper's
//! Fig. 5 criterion), AIC and BIC.
//!
//! Per curve the best model is the one with the smallest criterion. Over a group of curves
//! the criteria are summed over the curves on which **every** model converged (the
//! "common" curves; sums over different sets of curves would not be comparable, and how
//! many curves were left out for a failed fit is reported). For independent curves the sum
//! of AICs (BICs) is the AIC (BIC) of the group: AIC = N ln(SSE/N) + 2k is −2 ln L + 2k up
//! to a constant for Gaussian residuals, and log-likelihoods of independent data add
//! (Burnham & Anderson, *Model Selection and Multimodel Inference*, 2nd ed., 2002, §2.2).

use serde::{Deserialize, Serialize};
use specula_brdf::Polarization;

use crate::batch::{BatchControl, BatchOutcome, fit_curves_models};
use crate::{AnalysisError, CurveData, CurveFit, CurveId, FitConfig, ModelSpec};

/// How many failed fits of a group the text table names.
const FAILURES_LISTED: usize = 6;

/// One model's result on one curve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelOutcome {
    /// [`ModelSpec::name`].
    pub model: String,
    /// SSE of the objective, if the fit converged.
    pub sse: Option<f64>,
    /// AIC, if converged.
    pub aic: Option<f64>,
    /// BIC, if converged.
    pub bic: Option<f64>,
    /// Points used.
    pub n_used: usize,
    /// Fitted parameters (name, value, standard error).
    pub params: Vec<(String, f64, Option<f64>)>,
    /// Why the fit failed (or was not run), if it did.
    pub error: Option<String>,
    /// The failure's kind ([`AnalysisError::kind`]), if it failed.
    #[serde(default)]
    pub kind: Option<String>,
    /// The failure in words ([`AnalysisError::plain`]), if it failed.
    #[serde(default)]
    pub reason: Option<String>,
}

/// The failed fits of a batch that failed the same way: what went wrong in words, and
/// every fit it hit ("model on curve").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailureGroup {
    /// [`AnalysisError::kind`].
    pub kind: String,
    /// [`AnalysisError::plain`] of the group's first failure.
    pub reason: String,
    /// "model on curve" for each failed fit, in batch order.
    pub fits: Vec<String>,
}

/// All models on one curve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurveComparison {
    /// Which curve.
    pub id: CurveId,
    /// One outcome per model, in the order of [`Comparison::models`].
    pub outcomes: Vec<ModelOutcome>,
    /// Index of the best model by SSE (among converged fits).
    pub best_sse: Option<usize>,
    /// Index of the best model by AIC.
    pub best_aic: Option<usize>,
    /// Index of the best model by BIC.
    pub best_bic: Option<usize>,
}

/// One model's totals over a group of curves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelTotals {
    /// [`ModelSpec::name`].
    pub model: String,
    /// Σ SSE over the common curves.
    pub sse: f64,
    /// Σ AIC over the common curves.
    pub aic: f64,
    /// Σ BIC over the common curves.
    pub bic: f64,
    /// Common curves on which this model has the smallest SSE.
    pub wins_sse: usize,
    /// … the smallest AIC.
    pub wins_aic: usize,
    /// … the smallest BIC.
    pub wins_bic: usize,
    /// Curves of the group on which this model's fit failed.
    pub n_failed: usize,
}

/// Totals of a group of curves: a sample × analyzer, or a sample (`polarization` None).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupSummary {
    /// Sample id.
    pub sample: String,
    /// The analyzer, or `None` for all of the sample's curves.
    pub polarization: Option<Polarization>,
    /// Curves in the group.
    pub n_curves: usize,
    /// Curves on which every model converged (the sums are over these).
    pub n_common: usize,
    /// One entry per model, in the order of [`Comparison::models`].
    pub totals: Vec<ModelTotals>,
    /// Best model by Σ SSE.
    pub best_sse: Option<String>,
    /// Best model by Σ AIC.
    pub best_aic: Option<String>,
    /// Best model by Σ BIC.
    pub best_bic: Option<String>,
}

/// The comparison of several models over a set of curves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// The models, by [`ModelSpec::name`].
    pub models: Vec<String>,
    /// Per curve.
    pub curves: Vec<CurveComparison>,
    /// Per sample × analyzer, in order of first appearance.
    pub groups: Vec<GroupSummary>,
    /// Per sample (both analyzers together): the best model per sample.
    pub samples: Vec<GroupSummary>,
    /// Fits run.
    pub n_done: usize,
    /// Fits in the batch.
    pub n_total: usize,
    /// The batch was cancelled.
    pub cancelled: bool,
}

fn argmin(v: impl Iterator<Item = Option<f64>>) -> Option<usize> {
    v.enumerate()
        .filter_map(|(i, x)| x.filter(|x| x.is_finite()).map(|x| (i, x)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

fn outcome(model: &str, r: Option<&Result<CurveFit, AnalysisError>>) -> ModelOutcome {
    match r {
        Some(Ok(f)) => ModelOutcome {
            model: model.to_string(),
            sse: Some(f.sse()),
            aic: Some(f.aic()),
            bic: Some(f.bic()),
            n_used: f.n_used,
            params: f
                .report
                .params
                .iter()
                .map(|p| (p.name.clone(), p.value, p.stderr))
                .collect(),
            error: None,
            kind: None,
            reason: None,
        },
        Some(Err(e)) => ModelOutcome {
            model: model.to_string(),
            sse: None,
            aic: None,
            bic: None,
            n_used: 0,
            params: Vec::new(),
            error: Some(e.to_string()),
            kind: Some(e.kind().into()),
            reason: Some(e.plain()),
        },
        None => ModelOutcome {
            model: model.to_string(),
            sse: None,
            aic: None,
            bic: None,
            n_used: 0,
            params: Vec::new(),
            error: Some(AnalysisError::Cancelled.to_string()),
            kind: Some(AnalysisError::Cancelled.kind().into()),
            reason: Some(AnalysisError::Cancelled.plain()),
        },
    }
}

fn summarize(
    models: &[String],
    sample: &str,
    pol: Option<Polarization>,
    curves: &[&CurveComparison],
) -> GroupSummary {
    let k = models.len();
    let mut totals: Vec<ModelTotals> = models
        .iter()
        .map(|m| ModelTotals {
            model: m.clone(),
            sse: 0.0,
            aic: 0.0,
            bic: 0.0,
            wins_sse: 0,
            wins_aic: 0,
            wins_bic: 0,
            n_failed: 0,
        })
        .collect();
    let mut n_common = 0;
    for c in curves {
        for (t, o) in totals.iter_mut().zip(&c.outcomes) {
            if o.sse.is_none() {
                t.n_failed += 1;
            }
        }
        if c.outcomes.iter().any(|o| o.sse.is_none()) {
            continue;
        }
        n_common += 1;
        for (t, o) in totals.iter_mut().zip(&c.outcomes) {
            t.sse += o.sse.unwrap_or(0.0);
            t.aic += o.aic.unwrap_or(0.0);
            t.bic += o.bic.unwrap_or(0.0);
        }
        if let Some(i) = c.best_sse {
            totals[i].wins_sse += 1;
        }
        if let Some(i) = c.best_aic {
            totals[i].wins_aic += 1;
        }
        if let Some(i) = c.best_bic {
            totals[i].wins_bic += 1;
        }
    }
    let best = |f: fn(&ModelTotals) -> f64| {
        if n_common == 0 || k == 0 {
            return None;
        }
        argmin(totals.iter().map(|t| Some(f(t)))).map(|i| models[i].clone())
    };
    GroupSummary {
        sample: sample.to_string(),
        polarization: pol,
        n_curves: curves.len(),
        n_common,
        best_sse: best(|t| t.sse),
        best_aic: best(|t| t.aic),
        best_bic: best(|t| t.bic),
        totals,
    }
}

/// Builds the comparison from the fits of [`fit_curves_models`] (job `i` = curve
/// `i / specs.len()`, spec `i % specs.len()`).
pub fn comparison_from_fits(
    curves: &[CurveData],
    specs: &[ModelSpec],
    fits: &BatchOutcome<Result<CurveFit, AnalysisError>>,
) -> Comparison {
    let models: Vec<String> = specs.iter().map(ModelSpec::name).collect();
    let k = specs.len();
    let per_curve: Vec<CurveComparison> = curves
        .iter()
        .enumerate()
        .map(|(ci, c)| {
            let outcomes: Vec<ModelOutcome> = (0..k)
                .map(|j| {
                    outcome(
                        &models[j],
                        fits.results.get(ci * k + j).and_then(Option::as_ref),
                    )
                })
                .collect();
            CurveComparison {
                id: c.id.clone(),
                best_sse: argmin(outcomes.iter().map(|o| o.sse)),
                best_aic: argmin(outcomes.iter().map(|o| o.aic)),
                best_bic: argmin(outcomes.iter().map(|o| o.bic)),
                outcomes,
            }
        })
        .collect();
    Comparison::from_curves(models, per_curve, fits.n_done, fits.n_total, fits.cancelled)
}

impl Comparison {
    /// The comparison of per-curve outcomes, with the per sample × analyzer and per
    /// sample summaries recomputed — how batches fitted in parts (the explorer's worker
    /// pool) are joined: concatenate the parts' [`Comparison::curves`] and call this.
    pub fn from_curves(
        models: Vec<String>,
        per_curve: Vec<CurveComparison>,
        n_done: usize,
        n_total: usize,
        cancelled: bool,
    ) -> Comparison {
        // Groups in order of first appearance.
        let mut group_keys: Vec<(String, Polarization)> = Vec::new();
        let mut sample_keys: Vec<String> = Vec::new();
        for c in &per_curve {
            let key = (c.id.sample.clone(), c.id.polarization);
            if !group_keys.contains(&key) {
                group_keys.push(key);
            }
            if !sample_keys.contains(&c.id.sample) {
                sample_keys.push(c.id.sample.clone());
            }
        }
        let groups = group_keys
            .iter()
            .map(|(s, p)| {
                let members: Vec<&CurveComparison> = per_curve
                    .iter()
                    .filter(|c| &c.id.sample == s && c.id.polarization == *p)
                    .collect();
                summarize(&models, s, Some(*p), &members)
            })
            .collect();
        let samples = sample_keys
            .iter()
            .map(|s| {
                let members: Vec<&CurveComparison> =
                    per_curve.iter().filter(|c| &c.id.sample == s).collect();
                summarize(&models, s, None, &members)
            })
            .collect();
        Comparison {
            models,
            curves: per_curve,
            groups,
            samples,
            n_done,
            n_total,
            cancelled,
        }
    }
}

/// Fits every model to every curve (a batch of `curves.len() × specs.len()` fits on all
/// cores) and compares them.
pub fn compare(
    curves: &[CurveData],
    specs: &[ModelSpec],
    cfg: &FitConfig,
    control: &BatchControl<'_>,
) -> Comparison {
    let fits = fit_curves_models(curves, specs, cfg, control);
    comparison_from_fits(curves, specs, &fits)
}

impl Comparison {
    /// The paper's comparison table as text: per sample × analyzer, Σ SSE of each model over
    /// the common curves, the best marked `*`; then the best model per sample by SSE, AIC
    /// and BIC.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let w = self
            .models
            .iter()
            .map(String::len)
            .max()
            .unwrap_or(0)
            .max(12);
        let _ = write!(s, "{:<8} {:<4} {:>7}", "sample", "pol", "curves");
        for m in &self.models {
            let _ = write!(s, "  {m:>w$} ");
        }
        let _ = writeln!(s, "  best (SSE)");
        for g in &self.groups {
            let pol = g.polarization.map_or("all", |p| p.name());
            let _ = write!(s, "{:<8} {:<4} {:>7}", g.sample, pol, g.n_common);
            for t in &g.totals {
                let mark = if g.best_sse.as_deref() == Some(t.model.as_str()) {
                    '*'
                } else {
                    ' '
                };
                let _ = write!(s, "  {:>w$.6e}{mark}", t.sse);
            }
            let _ = writeln!(s, "  {}", g.best_sse.as_deref().unwrap_or("-"));
        }
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "{:<8} {:>7}  {:<w$}  {:<w$}  {:<w$}",
            "sample", "curves", "best by ΣSSE", "best by ΣAIC", "best by ΣBIC"
        );
        for g in &self.samples {
            let _ = writeln!(
                s,
                "{:<8} {:>7}  {:<w$}  {:<w$}  {:<w$}",
                g.sample,
                g.n_common,
                g.best_sse.as_deref().unwrap_or("-"),
                g.best_aic.as_deref().unwrap_or("-"),
                g.best_bic.as_deref().unwrap_or("-"),
            );
        }
        let failed: usize = self
            .curves
            .iter()
            .map(|c| c.outcomes.iter().filter(|o| o.sse.is_none()).count())
            .sum();
        if failed > 0 || self.cancelled {
            let _ = writeln!(
                s,
                "\n{failed} of {} fits failed or did not run{}:",
                self.n_total,
                if self.cancelled { " (cancelled)" } else { "" }
            );
            for g in self.failure_groups() {
                let shown = g.fits.len().min(FAILURES_LISTED);
                let more = g.fits.len() - shown;
                let _ = writeln!(
                    s,
                    "  {} × {}\n    {}{}",
                    g.fits.len(),
                    g.reason,
                    g.fits[..shown].join("; "),
                    if more > 0 {
                        format!("; and {more} more")
                    } else {
                        String::new()
                    }
                );
            }
        }
        s
    }

    /// The failed (or not run) fits grouped by kind, the largest group first.
    pub fn failure_groups(&self) -> Vec<FailureGroup> {
        let mut groups: Vec<FailureGroup> = Vec::new();
        for c in &self.curves {
            for o in c.outcomes.iter().filter(|o| o.sse.is_none()) {
                let kind = o.kind.clone().unwrap_or_else(|| "failed".into());
                let fit = format!("{} on {}", o.model, c.id);
                match groups.iter_mut().find(|g| g.kind == kind) {
                    Some(g) => g.fits.push(fit),
                    None => groups.push(FailureGroup {
                        kind,
                        reason: o
                            .reason
                            .clone()
                            .or_else(|| o.error.clone())
                            .unwrap_or_default(),
                        fits: vec![fit],
                    }),
                }
            }
        }
        groups.sort_by_key(|g| std::cmp::Reverse(g.fits.len()));
        groups
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(sample: &str, n: usize) -> CurveData {
        let id = CurveId {
            sample: sample.into(),
            polarization: Polarization::S,
            lambda_nm: 1550.0,
            theta_i_deg: 30.0,
        };
        let theta_r_deg: Vec<f64> = (0..n).map(|i| 10.0 + 5.0 * i as f64).collect();
        let brdf = theta_r_deg
            .iter()
            .map(|t| 0.05 + 3.0 * (-((t - 30.0) / 8.0).powi(2)).exp())
            .collect();
        CurveData::new(id, theta_r_deg, brdf, Vec::new()).unwrap()
    }

    #[test]
    fn the_table_says_which_fits_failed_and_why() {
        // Two curves of three points: too few for the four free parameters of either model;
        // one curve of 13 points that both fit.
        let curves = [curve("A", 3), curve("B", 13), curve("C", 3)];
        let specs = ModelSpec::paper_pair();
        let cmp = compare(
            &curves,
            &specs,
            &FitConfig::default(),
            &BatchControl::none(),
        );
        let groups = cmp.failure_groups();
        assert_eq!(groups.len(), 1, "{groups:?}");
        assert_eq!(groups[0].kind, "too_few_points");
        assert_eq!(
            groups[0].fits,
            [
                "beckmann on A s λ=1550 nm θi=30°",
                "paper-exp on A s λ=1550 nm θi=30°",
                "beckmann on C s λ=1550 nm θi=30°",
                "paper-exp on C s λ=1550 nm θi=30°",
            ]
        );
        let table = cmp.table();
        assert!(
            table.contains(
                "4 of 6 fits failed or did not run:\n  4 × too few points: 3 left for 4 free \
                 parameters — relax the point filter, or fix some parameters\n    beckmann on A \
                 s λ=1550 nm θi=30°; paper-exp on A s λ=1550 nm θi=30°; beckmann on C s \
                 λ=1550 nm θi=30°; paper-exp on C s λ=1550 nm θi=30°\n"
            ),
            "{table}"
        );
    }
}
