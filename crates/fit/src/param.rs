//! Fit parameters and the MINUIT/lmfit box-constraint transforms.

use serde::{Deserialize, Serialize};

/// One parameter of a fit: a name, a starting value, optional box bounds,
/// and whether it is held fixed.
///
/// Bounds are *closed* (`min <= value <= max`) and are enforced by a smooth
/// change of variables (see [`Transform`]), never by clipping, so the
/// Levenberg–Marquardt iteration itself is unconstrained.
///
/// ```
/// use specula_fit::Parameter;
/// let p = Parameter::new("amplitude", 1.0).with_min(0.0);
/// let q = Parameter::new("width", 0.2).with_bounds(1e-3, 10.0);
/// let r = Parameter::new("offset", 0.0).fixed();
/// assert!(r.fixed && q.max == Some(10.0) && p.min == Some(0.0));
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Parameter {
    /// Name, used in reports.
    pub name: String,
    /// Starting value (the value itself when `fixed`).
    pub value: f64,
    /// Lower bound, if any.
    pub min: Option<f64>,
    /// Upper bound, if any.
    pub max: Option<f64>,
    /// Held at `value` (excluded from the fit, no standard error).
    pub fixed: bool,
    /// Range from which multi-start draws this parameter's starting values,
    /// overriding the default rule (see [`crate::MultiStart`]).
    pub search_range: Option<(f64, f64)>,
}

impl Parameter {
    /// A free, unbounded parameter starting at `value`.
    pub fn new(name: impl Into<String>, value: f64) -> Self {
        Self {
            name: name.into(),
            value,
            min: None,
            max: None,
            fixed: false,
            search_range: None,
        }
    }

    /// Sets a lower bound.
    #[must_use]
    pub fn with_min(mut self, min: f64) -> Self {
        self.min = Some(min);
        self
    }

    /// Sets an upper bound.
    #[must_use]
    pub fn with_max(mut self, max: f64) -> Self {
        self.max = Some(max);
        self
    }

    /// Sets both bounds.
    #[must_use]
    pub fn with_bounds(self, min: f64, max: f64) -> Self {
        self.with_min(min).with_max(max)
    }

    /// Holds the parameter fixed at its value.
    #[must_use]
    pub fn fixed(mut self) -> Self {
        self.fixed = true;
        self
    }

    /// Sets the multi-start sampling range for this parameter.
    #[must_use]
    pub fn with_search_range(mut self, lo: f64, hi: f64) -> Self {
        self.search_range = Some((lo, hi));
        self
    }

    /// The box-constraint transform for this parameter's bounds.
    pub fn transform(&self) -> Transform {
        Transform::from_bounds(self.min, self.max)
    }
}

/// Change of variables between the bounded *external* parameter `p` (what the
/// model sees) and the unbounded *internal* parameter `q` (what
/// Levenberg–Marquardt iterates on).
///
/// These are the transforms of the MINUIT manual (F. James, *MINUIT Function
/// Minimization and Error Analysis, Reference Manual*, CERN D506, §1.3
/// "Parameter limits"), as used by lmfit (*lmfit documentation*, "Bounds
/// Implementation"):
///
/// * two-sided, `lo <= p <= hi`: `p = lo + (sin q + 1)(hi − lo)/2`,
///   `q = asin(2(p − lo)/(hi − lo) − 1)`, `dp/dq = cos(q)(hi − lo)/2`;
/// * lower only, `p >= lo`: `p = lo − 1 + sqrt(q² + 1)`,
///   `q = sqrt((p − lo + 1)² − 1)`, `dp/dq = q / sqrt(q² + 1)`;
/// * upper only, `p <= hi`: `p = hi + 1 − sqrt(q² + 1)`,
///   `q = sqrt((hi − p + 1)² − 1)`, `dp/dq = −q / sqrt(q² + 1)`;
/// * unbounded: `p = q`.
///
/// Note that `dp/dq = 0` exactly at a bound: a parameter that *starts* on a
/// bound has a zero internal gradient. Standard errors are therefore never
/// computed through `dp/dq`; they come from the Jacobian with respect to
/// the external parameters at the solution (see [`crate::FitReport`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Transform {
    /// No bounds: `p = q`.
    Identity,
    /// `lo <= p <= hi`.
    Both {
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// `p >= lo`.
    Lower {
        /// Lower bound.
        lo: f64,
    },
    /// `p <= hi`.
    Upper {
        /// Upper bound.
        hi: f64,
    },
}

impl Transform {
    /// The transform for optional bounds (infinite bounds count as absent).
    pub fn from_bounds(min: Option<f64>, max: Option<f64>) -> Self {
        let lo = min.filter(|v| v.is_finite());
        let hi = max.filter(|v| v.is_finite());
        match (lo, hi) {
            (None, None) => Self::Identity,
            (Some(lo), None) => Self::Lower { lo },
            (None, Some(hi)) => Self::Upper { hi },
            (Some(lo), Some(hi)) => Self::Both { lo, hi },
        }
    }

    /// External value `p(q)`.
    pub fn to_external(self, q: f64) -> f64 {
        match self {
            Self::Identity => q,
            Self::Both { lo, hi } => {
                let p = lo + (q.sin() + 1.0) * (hi - lo) / 2.0;
                p.clamp(lo, hi)
            }
            Self::Lower { lo } => lo - 1.0 + (q * q + 1.0).sqrt(),
            Self::Upper { hi } => hi + 1.0 - (q * q + 1.0).sqrt(),
        }
    }

    /// Internal value `q(p)`; `p` is clamped into the bounds first.
    pub fn to_internal(self, p: f64) -> f64 {
        match self {
            Self::Identity => p,
            Self::Both { lo, hi } => {
                if hi == lo {
                    return 0.0;
                }
                (2.0 * (p - lo) / (hi - lo) - 1.0).clamp(-1.0, 1.0).asin()
            }
            Self::Lower { lo } => {
                let t = p.max(lo) - lo + 1.0;
                (t * t - 1.0).max(0.0).sqrt()
            }
            Self::Upper { hi } => {
                let t = hi - p.min(hi) + 1.0;
                (t * t - 1.0).max(0.0).sqrt()
            }
        }
    }

    /// Derivative `dp/dq` at internal value `q`.
    pub fn dp_dq(self, q: f64) -> f64 {
        match self {
            Self::Identity => 1.0,
            Self::Both { lo, hi } => q.cos() * (hi - lo) / 2.0,
            Self::Lower { .. } => q / (q * q + 1.0).sqrt(),
            Self::Upper { .. } => -q / (q * q + 1.0).sqrt(),
        }
    }

    /// Lower bound (`-inf` if none).
    pub fn lower(self) -> f64 {
        match self {
            Self::Both { lo, .. } | Self::Lower { lo } => lo,
            _ => f64::NEG_INFINITY,
        }
    }

    /// Upper bound (`+inf` if none).
    pub fn upper(self) -> f64 {
        match self {
            Self::Both { hi, .. } | Self::Upper { hi } => hi,
            _ => f64::INFINITY,
        }
    }
}
