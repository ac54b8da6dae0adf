//! The crate's one error type, [`BrdfError`], and the small validators that produce it.

use core::fmt;

/// Everything that can go wrong when building or evaluating a model.
///
/// Every variant names the offending parameter and says what is wrong with it, e.g.
/// `m must be > 0, got -0.1`.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum BrdfError {
    /// A scalar parameter is outside its domain (or not finite).
    InvalidParameter {
        /// The parameter's name as it appears in the API (`m`, `rho_d`, `lambda_nm`, …).
        name: &'static str,
        /// What the parameter must satisfy, e.g. `"> 0"`.
        requirement: &'static str,
        /// The value that was given.
        value: f64,
    },
    /// A zenith angle is not finite or not in the open interval (−90°, 90°).
    ZenithOutOfRange {
        /// The angle's name, e.g. `theta_i_deg`.
        name: &'static str,
        /// The value that was given, in degrees.
        value_deg: f64,
    },
    /// The wavelength lies outside the range covered by an optical-constant source.
    WavelengthOutOfRange {
        /// The source, e.g. `"AL_RAKIC_1998 table"`.
        source: &'static str,
        /// The wavelength that was asked for, in nm.
        lambda_nm: f64,
        /// Smallest wavelength covered, in nm.
        min_nm: f64,
        /// Largest wavelength covered, in nm.
        max_nm: f64,
    },
    /// A flat parameter vector has the wrong length for the model.
    ParamCount {
        /// Number of parameters the model has.
        expected: usize,
        /// Number of values that were given.
        got: usize,
    },
    /// An output slice does not have the same length as the input slice.
    LengthMismatch {
        /// Number of inputs.
        inputs: usize,
        /// Number of output slots.
        outputs: usize,
    },
    /// A Smith shadowing function combined with a distribution it is not derived for
    /// ([`crate::Shadowing::compatible_with`]).
    IncompatibleShadowing {
        /// The shadowing function's name, e.g. `smith-ggx`.
        shadowing: &'static str,
        /// The distribution it is derived for, e.g. `ggx`.
        derived_for: &'static str,
        /// The lobe's distribution, e.g. `paper-exponential`.
        distribution: &'static str,
    },
    /// The model is singular (infinite or undefined) at this geometry.
    SingularGeometry {
        /// Why, in words.
        reason: &'static str,
    },
}

impl fmt::Display for BrdfError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidParameter {
                name,
                requirement,
                value,
            } => write!(f, "{name} must be {requirement}, got {value}"),
            Self::ZenithOutOfRange { name, value_deg } => write!(
                f,
                "{name} must be a finite zenith angle in (-90, 90) degrees, got {value_deg}"
            ),
            Self::WavelengthOutOfRange {
                source,
                lambda_nm,
                min_nm,
                max_nm,
            } => write!(
                f,
                "lambda_nm must be in [{min_nm}, {max_nm}] nm for {source}, got {lambda_nm}"
            ),
            Self::ParamCount { expected, got } => write!(
                f,
                "parameter vector must have {expected} values for this model, got {got}"
            ),
            Self::LengthMismatch { inputs, outputs } => write!(
                f,
                "output slice must have one slot per input ({inputs}), got {outputs}"
            ),
            Self::IncompatibleShadowing {
                shadowing,
                derived_for,
                distribution,
            } => write!(
                f,
                "{shadowing} shadowing is derived for the {derived_for} distribution and is \
                 inconsistent with {distribution}: use v-cavity (or unity) shadowing with \
                 {distribution}, or {shadowing} with the {derived_for} distribution"
            ),
            Self::SingularGeometry { reason } => write!(f, "model is singular here: {reason}"),
        }
    }
}

impl std::error::Error for BrdfError {}

/// [`BrdfError::LengthMismatch`] unless a batch's `outputs` slots match its `inputs`.
pub(crate) fn same_length(inputs: usize, outputs: usize) -> Result<(), BrdfError> {
    if inputs == outputs {
        Ok(())
    } else {
        Err(BrdfError::LengthMismatch { inputs, outputs })
    }
}

/// `value` if it is finite and > 0.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64, BrdfError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(BrdfError::InvalidParameter {
            name,
            requirement: "finite and > 0",
            value,
        })
    }
}

/// `value` if it is finite and ≥ 0.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<f64, BrdfError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(BrdfError::InvalidParameter {
            name,
            requirement: "finite and >= 0",
            value,
        })
    }
}

/// `value` if it is finite.
pub(crate) fn finite(name: &'static str, value: f64) -> Result<f64, BrdfError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(BrdfError::InvalidParameter {
            name,
            requirement: "finite",
            value,
        })
    }
}

/// `value_deg` if it is a finite zenith angle in the open interval (−90°, 90°).
pub(crate) fn zenith_deg(name: &'static str, value_deg: f64) -> Result<f64, BrdfError> {
    if value_deg.is_finite() && value_deg.abs() < 90.0 {
        Ok(value_deg)
    } else {
        Err(BrdfError::ZenithOutOfRange { name, value_deg })
    }
}

/// `lambda_nm` if it is a finite, positive wavelength.
pub(crate) fn wavelength_nm(lambda_nm: f64) -> Result<f64, BrdfError> {
    positive("lambda_nm", lambda_nm)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_parameter() {
        let e = positive("m", -0.1).unwrap_err();
        assert_eq!(e.to_string(), "m must be finite and > 0, got -0.1");
        let e = zenith_deg("theta_i_deg", 95.0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "theta_i_deg must be a finite zenith angle in (-90, 90) degrees, got 95"
        );
        assert!(non_negative("rho_d", f64::NAN).is_err());
        assert!(finite("phi_i_deg", f64::INFINITY).is_err());
        assert_eq!(wavelength_nm(1550.0), Ok(1550.0));
    }
}
