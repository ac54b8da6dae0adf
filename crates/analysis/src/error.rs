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
