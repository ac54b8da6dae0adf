//! The crate's error type.

use crate::Exclusions;
use specula_brdf::BrdfError;
use specula_fit::FitError;

/// Why a fit produced no result.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum AnalysisError {
    /// Inconsistent input (lengths, an empty selection, curves that cannot be fitted jointly).
    InvalidInput(String),
    /// After the exclusions too few points are left for the free parameters.
    TooFewPoints {
        /// Points left.
        used: usize,
        /// Free parameters (a fit needs more points than this).
        n_free: usize,
        /// What was left out.
        excluded: Exclusions,
    },
    /// The curve shows no peak above its floor, so no starting values can be estimated.
    NoPeak,
    /// The model cannot be built or evaluated (e.g. a wavelength outside the Rakić table).
    Model(BrdfError),
    /// The fitter failed (typed, from specula-fit).
    Fit(FitError),
    /// The batch was cancelled before this fit started.
    Cancelled,
}

impl std::fmt::Display for AnalysisError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::InvalidInput(m) => write!(f, "invalid input: {m}"),
            Self::TooFewPoints {
                used,
                n_free,
                excluded,
            } => write!(
                f,
                "{used} usable points for {n_free} free parameters (excluded: {excluded})"
            ),
            Self::NoPeak => f.write_str("the curve has no peak above its floor"),
            Self::Model(e) => write!(f, "model: {e}"),
            Self::Fit(e) => write!(f, "fit: {e}"),
            Self::Cancelled => f.write_str("cancelled"),
        }
    }
}

impl std::error::Error for AnalysisError {}

impl AnalysisError {
    /// A short name for the kind of failure (`too_few_points`, `no_peak`, `model`,
    /// `not_determined`, `not_converged`, `not_finite`, `breakdown`, `invalid_input`,
    /// `cancelled`), for grouping many failures.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::InvalidInput(_) | Self::Fit(FitError::InvalidInput { .. }) => "invalid_input",
            Self::TooFewPoints { .. } => "too_few_points",
            Self::NoPeak => "no_peak",
            Self::Model(_) => "model",
            Self::Fit(FitError::SingularJacobian { .. }) => "not_determined",
            Self::Fit(FitError::IterationLimit { .. }) => "not_converged",
            Self::Fit(FitError::NonFiniteResidual { .. } | FitError::NonFiniteJacobian { .. }) => {
                "not_finite"
            }
            Self::Fit(FitError::NumericalBreakdown { .. }) => "breakdown",
            Self::Cancelled => "cancelled",
        }
    }

    /// What went wrong in a scientist's words, and what to try; the technical detail
    /// ([`Display`](std::fmt::Display)) stays available for a report.
    pub fn plain(&self) -> String {
        match self {
            Self::InvalidInput(m) => format!("the input cannot be fitted: {m}"),
            Self::TooFewPoints { used, n_free, .. } => format!(
                "too few points: {used} left for {n_free} free parameters — relax the point \
                 filter, or fix some parameters"
            ),
            Self::NoPeak => "no specular peak above the curve's floor, so no starting values \
                             could be estimated — check the curve, or fix ρs and m"
                .into(),
            Self::Model(e) => format!("the model cannot be evaluated here: {e}"),
            Self::Fit(FitError::SingularJacobian { involved, .. }) => format!(
                "the data do not determine {} separately — fix one of them, or choose a \
                 simpler model",
                involved.join(", ")
            ),
            Self::Fit(FitError::IterationLimit { report_so_far }) => format!(
                "no convergence within {} model evaluations — narrow the bounds, or fix a \
                 parameter",
                report_so_far.n_evals
            ),
            Self::Fit(FitError::NonFiniteResidual { .. } | FitError::NonFiniteJacobian { .. }) => {
                "the model gave no finite value at the parameters the fit reached — narrow \
                 the bounds"
                    .into()
            }
            Self::Fit(FitError::NumericalBreakdown { .. }) => {
                "the fitter's step could not be computed (a parameter ran to an extreme \
                 value) — narrow the bounds, or fix a parameter"
                    .into()
            }
            Self::Fit(FitError::InvalidInput { message }) => {
                format!("the fit's settings are inconsistent: {message}")
            }
            Self::Cancelled => "cancelled before it started".into(),
        }
    }
}

impl From<BrdfError> for AnalysisError {
    fn from(e: BrdfError) -> Self {
        Self::Model(e)
    }
}

impl From<FitError> for AnalysisError {
    fn from(e: FitError) -> Self {
        Self::Fit(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_failure_has_a_kind_and_words_without_the_solver_jargon() {
        let cases = [
            (
                AnalysisError::TooFewPoints {
                    used: 3,
                    n_free: 4,
                    excluded: Exclusions::default(),
                },
                "too_few_points",
                "too few points: 3 left for 4 free parameters",
            ),
            (AnalysisError::NoPeak, "no_peak", "no specular peak"),
            (
                AnalysisError::Fit(FitError::NumericalBreakdown {
                    message: "overflow in lmpar: ‖Dp‖ not finite".into(),
                }),
                "breakdown",
                "narrow the bounds, or fix a parameter",
            ),
            (
                AnalysisError::Fit(FitError::NonFiniteJacobian { params: vec![1.0] }),
                "not_finite",
                "no finite value",
            ),
            (
                AnalysisError::InvalidInput("empty curve".into()),
                "invalid_input",
                "empty curve",
            ),
            (AnalysisError::Cancelled, "cancelled", "cancelled"),
        ];
        for (e, kind, words) in cases {
            assert_eq!(e.kind(), kind, "{e}");
            let plain = e.plain();
            assert!(plain.contains(words), "{kind}: {plain}");
            for jargon in ["Jacobian", "‖Dp‖", "lmpar", "rank"] {
                assert!(!plain.contains(jargon), "{kind}: {plain}");
            }
        }
    }
}
