//! The fit report: statistics, uncertainties, and an lmfit-style printout.

use serde::{Deserialize, Serialize};

/// How a successful iteration ended (MINPACK `info` codes, Moré 1978).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Termination {
    /// The `ftol` and/or `xtol` criterion was met (`info` 1–3).
    Converged {
        /// Relative reduction of the SSE ≤ `ftol`.
        ftol: bool,
        /// Relative step ≤ `xtol`.
        xtol: bool,
    },
    /// The residual vector is orthogonal to the Jacobian columns within
    /// `gtol` (`info` 4): the gradient vanishes.
    Orthogonal,
    /// The residuals are exactly zero.
    ResidualsZero,
    /// No further reduction is possible in floating point (`info` 6–8: the
    /// `ftol`, `xtol` or `gtol` test passes with machine epsilon). With the
    /// default tolerances this is convergence to machine precision.
    MachinePrecision {
        /// Which test (`"ftol"`, `"xtol"` or `"gtol"`).
        criterion: String,
    },
    /// The evaluation budget ran out (only inside
    /// [`crate::FitError::IterationLimit`]).
    IterationLimit,
    /// The model asked to stop at the point reached ([`crate::Model::stop_at`]).
    Stopped,
}

impl Termination {
    /// `true` for every variant except [`Termination::IterationLimit`] and
    /// [`Termination::Stopped`].
    pub fn is_converged(&self) -> bool {
        !matches!(self, Self::IterationLimit | Self::Stopped)
    }

    /// A human-readable message.
    pub fn message(&self) -> String {
        match self {
            Self::Converged { ftol, xtol } => match (ftol, xtol) {
                (true, true) => "both actual and predicted relative reductions in the sum of \
                                 squares and the relative step are at most the tolerances"
                    .into(),
                (true, false) => "both actual and predicted relative reductions in the sum of \
                                  squares are at most ftol"
                    .into(),
                _ => "the relative error between two consecutive iterates is at most xtol".into(),
            },
            Self::Orthogonal => "the residuals are orthogonal to the Jacobian columns to \
                                 within gtol"
                .into(),
            Self::ResidualsZero => "the residuals are zero".into(),
            Self::MachinePrecision { criterion } => format!(
                "{criterion} test satisfied at machine precision: no further reduction possible"
            ),
            Self::IterationLimit => "evaluation limit reached before convergence".into(),
            Self::Stopped => "stopped by the model before convergence".into(),
        }
    }
}

/// One parameter in a [`FitReport`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FittedParameter {
    /// Name.
    pub name: String,
    /// Best-fit value.
    pub value: f64,
    /// Starting value of the start that produced the best fit.
    pub init: f64,
    /// Standard error `sqrt(C_jj)`; `None` for fixed parameters (or when no
    /// covariance could be computed, inside an error).
    pub stderr: Option<f64>,
    /// Lower bound.
    pub min: Option<f64>,
    /// Upper bound.
    pub max: Option<f64>,
    /// Held fixed.
    pub fixed: bool,
    /// The value lies on a bound (within `1e-9` relative): its standard error
    /// is that of the unconstrained problem at that point and should be read
    /// with care (lmfit prints the same warning).
    pub at_bound: bool,
    /// With shared components ([`crate::fit_shared`]): the statistical part of `stderr`,
    /// from the per-point weights alone (`None` otherwise, and for fixed parameters).
    #[serde(default)]
    pub stderr_statistical: Option<f64>,
    /// With shared components: the part of `stderr` they contribute,
    /// `√(stderr² − stderr_statistical²)` (`None` otherwise: not characterised).
    #[serde(default)]
    pub stderr_systematic: Option<f64>,
}

/// One start of a multi-start fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StartOutcome {
    /// External starting values (all parameters).
    pub start: Vec<f64>,
    /// SSE reached, if the start converged.
    pub sse: Option<f64>,
    /// Parameters reached, if the start converged.
    pub params: Option<Vec<f64>>,
    /// `"converged"` or the error message.
    pub outcome: String,
}

/// Summary of a multi-start fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MultiStartSummary {
    /// Number of starts tried (start 0 is the given start).
    pub n_starts: usize,
    /// Number that converged.
    pub n_converged: usize,
    /// Number whose SSE is within `sse_rtol` (relative) of the best.
    pub n_at_best: usize,
    /// The relative tolerance used for `n_at_best`.
    pub sse_rtol: f64,
    /// Index of the start that gave the best fit.
    pub best_start: usize,
    /// Largest SSE among converged starts (the smallest is the report's).
    pub sse_max: f64,
    /// Per free parameter, `max − min` of the values reached by the starts
    /// counted in `n_at_best` (how well the best minimum is pinned down).
    pub param_spread: Vec<f64>,
    /// Every start.
    pub starts: Vec<StartOutcome>,
}

/// Result of a successful fit.
///
/// With `N` points, `k` free parameters, weighted residuals
/// `e_i = w_i (f_i(p) − y_i)` (`w_i = 1` if no weights):
///
/// * `sse = χ² = Σ e_i²`;
/// * `reduced_chi_square = χ²/(N − k)`;
/// * `rmse = sqrt(χ²/N)`;
/// * `r_squared = 1 − χ² / Σ w_i²(y_i − ȳ)²`, `ȳ = Σ w_i² y_i / Σ w_i²`
///   (needs [`crate::Model::observations`]);
/// * `aic = N ln(χ²/N) + 2k`, `bic = N ln(χ²/N) + k ln N` — the lmfit
///   definitions (*lmfit documentation*, "Akaike and Bayesian Information
///   Criteria"), with `χ²` floored at `1e-250·N` as lmfit does;
/// * `covariance = s² (JᵀJ)⁻¹` over the free parameters, `J` the weighted
///   Jacobian with respect to the **external** parameters at the solution,
///   `s² = χ²/(N − k)` if `scale_covar`, else `s² = 1` (lmfit `scale_covar`;
///   with `scale_covar` this is the NIST StRD "standard deviation of the
///   estimate" convention). `(JᵀJ)⁻¹` is computed from the SVD of the
///   column-equilibrated `J`, never by forming `JᵀJ`;
/// * `stderr_j = sqrt(C_jj)`, `correlation_ij = C_ij / sqrt(C_ii C_jj)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// All parameters, in input order.
    pub params: Vec<FittedParameter>,
    /// Number of data points `N`.
    pub n_points: usize,
    /// Number of free parameters `k`.
    pub n_free: usize,
    /// Sum of squared (weighted) residuals `χ²`.
    pub sse: f64,
    /// `χ²/(N − k)`.
    #[serde(deserialize_with = "null_as_nan")]
    pub reduced_chi_square: f64,
    /// `sqrt(χ²/N)`.
    pub rmse: f64,
    /// Coefficient of determination, if the model exposes its observations
    /// and they are not constant.
    pub r_squared: Option<f64>,
    /// Akaike information criterion.
    #[serde(deserialize_with = "null_as_nan")]
    pub aic: f64,
    /// Bayesian information criterion.
    #[serde(deserialize_with = "null_as_nan")]
    pub bic: f64,
    /// Covariance of the free parameters (`k × k`, rows in the order of the
    /// free parameters in `params`). Always `Some` in an `Ok` report.
    #[serde(deserialize_with = "matrix_null_as_nan")]
    pub covariance: Option<Vec<Vec<f64>>>,
    /// Correlation matrix, same layout. Always `Some` in an `Ok` report.
    #[serde(deserialize_with = "matrix_null_as_nan")]
    pub correlation: Option<Vec<Vec<f64>>>,
    /// Whether the covariance was scaled by `χ²/(N − k)`.
    pub scale_covar: bool,
    /// Whether per-point weights were given.
    pub weighted: bool,
    /// Outer Levenberg–Marquardt iterations (Jacobian evaluations).
    pub n_iterations: usize,
    /// Residual evaluations by the iteration (for the best start).
    pub n_evals: usize,
    /// Extra residual evaluations spent on finite differences.
    pub n_fd_evals: usize,
    /// `"analytic"`, `"central differences"` or `"forward differences"`.
    pub jacobian: String,
    /// How the iteration ended.
    pub termination: Termination,
    /// Multi-start summary, if multi-start was used.
    pub multistart: Option<MultiStartSummary>,
    /// The shared components' nuisance variables, if the fit had any
    /// ([`crate::fit_shared`]).
    #[serde(default)]
    pub shared: Option<SharedSummary>,
}

/// What a fit with shared components ([`crate::fit_shared`]) found for them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SharedSummary {
    /// The fitted shift β_g of each component, in units of its standard uncertainty (its
    /// prior is a unit normal: |β| ≫ 2 says the data disagree with the stated systematic).
    pub shifts: Vec<f64>,
    /// Standard error of each shift (`None` without a covariance).
    pub shift_stderr: Vec<Option<f64>>,
    /// The statistical covariance of the free parameters (as [`FitReport::covariance`],
    /// which is then the combined one): the covariance with the shifts held at their
    /// fitted values, `C_pp − C_pβ C_ββ⁻¹ C_βp` (`None` without a covariance).
    #[serde(deserialize_with = "matrix_null_as_nan")]
    pub covariance_statistical: Option<Vec<Vec<f64>>>,
}

/// JSON has no NaN or infinity: serde_json writes them as `null`. Reading a report back
/// (the explorer's workers hand reports to the page as JSON) turns `null` into NaN again,
/// so a report with a singular covariance entry or an infinite χ²/(N − k) round-trips.
fn null_as_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// [`null_as_nan`] for every entry of a matrix.
fn matrix_null_as_nan<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Option<Vec<Vec<f64>>>, D::Error> {
    let m = Option::<Vec<Vec<Option<f64>>>>::deserialize(d)?;
    Ok(m.map(|rows| {
        rows.into_iter()
            .map(|r| r.into_iter().map(|v| v.unwrap_or(f64::NAN)).collect())
            .collect()
    }))
}

impl FitReport {
    /// The parameter called `name`.
    pub fn param(&self, name: &str) -> Option<&FittedParameter> {
        self.params.iter().find(|p| p.name == name)
    }

    /// Best-fit value of the parameter called `name`.
    pub fn value(&self, name: &str) -> Option<f64> {
        self.param(name).map(|p| p.value)
    }

    /// Standard error of the parameter called `name` (`None` if fixed).
    pub fn stderr(&self, name: &str) -> Option<f64> {
        self.param(name).and_then(|p| p.stderr)
    }

    /// All best-fit values, in input order.
    pub fn values(&self) -> Vec<f64> {
        self.params.iter().map(|p| p.value).collect()
    }

    /// Names of the free parameters (the order of the covariance rows).
    pub fn free_names(&self) -> Vec<&str> {
        self.params
            .iter()
            .filter(|p| !p.fixed)
            .map(|p| p.name.as_str())
            .collect()
    }

    /// A printable lmfit-style report listing correlations with
    /// `|C| >= min_correl`. `Display` for `FitReport` uses `0.1`.
    pub fn display_with(&self, min_correl: f64) -> ReportDisplay<'_> {
        ReportDisplay {
            report: self,
            min_correl,
        }
    }
}

/// Formats like C's `%.{sig}g` (as Python/lmfit print numbers).
pub fn format_g(x: f64, sig: usize) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    if x == 0.0 {
        return "0".into();
    }
    let sig = sig.max(1);
    let sci = format!("{:.*e}", sig - 1, x);
    let (mant, exp) = sci.split_once('e').unwrap_or((&sci, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    let strip = |s: &str| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s.to_string()
        }
    };
    if exp < -4 || exp >= sig as i32 {
        let sign = if exp < 0 { '-' } else { '+' };
        format!("{}e{}{:02}", strip(mant), sign, exp.abs())
    } else {
        let decimals = (sig as i32 - 1 - exp).max(0) as usize;
        strip(&format!("{x:.decimals$}"))
    }
}

/// Display adaptor returned by [`FitReport::display_with`].
#[derive(Debug)]
pub struct ReportDisplay<'a> {
    report: &'a FitReport,
    min_correl: f64,
}

impl core::fmt::Display for ReportDisplay<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let r = self.report;
        let g = |x: f64| format_g(x, 7);
        writeln!(f, "[[Fit Statistics]]")?;
        writeln!(f, "    # fitting method   = leastsq (Levenberg-Marquardt)")?;
        writeln!(f, "    # jacobian         = {}", r.jacobian)?;
        writeln!(f, "    # function evals   = {}", r.n_evals)?;
        writeln!(f, "    # iterations       = {}", r.n_iterations)?;
        writeln!(f, "    # data points      = {}", r.n_points)?;
        writeln!(f, "    # variables        = {}", r.n_free)?;
        writeln!(f, "    chi-square         = {}", g(r.sse))?;
        writeln!(f, "    reduced chi-square = {}", g(r.reduced_chi_square))?;
        writeln!(f, "    RMSE               = {}", g(r.rmse))?;
        writeln!(f, "    Akaike info crit   = {}", g(r.aic))?;
        writeln!(f, "    Bayesian info crit = {}", g(r.bic))?;
        if let Some(r2) = r.r_squared {
            writeln!(f, "    R-squared          = {}", g(r2))?;
        }
        writeln!(f, "    termination        = {}", r.termination.message())?;
        if let Some(ms) = &r.multistart {
            writeln!(
                f,
                "    multi-start        = {} starts, {} converged, {} at best SSE (rtol {}), best = start {}",
                ms.n_starts,
                ms.n_converged,
                ms.n_at_best,
                g(ms.sse_rtol),
                ms.best_start
            )?;
        }
        writeln!(f, "[[Variables]]")?;
        let width = r.params.iter().map(|p| p.name.len()).max().unwrap_or(0) + 1;
        for p in &r.params {
            let label = format!("{}:", p.name);
            write!(f, "    {label:<width$}  {}", g(p.value))?;
            if p.fixed {
                write!(f, " (fixed)")?;
            } else if let Some(se) = p.stderr {
                write!(f, " +/- {}", g(se))?;
                if p.value != 0.0 {
                    write!(f, " ({:.2}%)", (se / p.value).abs() * 100.0)?;
                }
                if let (Some(a), Some(b)) = (p.stderr_statistical, p.stderr_systematic) {
                    write!(f, " (stat {}, sys {})", g(a), g(b))?;
                }
                write!(f, " (init = {})", g(p.init))?;
            } else {
                write!(f, " +/- (no uncertainty) (init = {})", g(p.init))?;
            }
            if p.at_bound {
                write!(f, " at boundary")?;
            }
            writeln!(f)?;
        }
        if let Some(sh) = &r.shared {
            writeln!(f, "[[Shared components]]")?;
            for (g_, (b, se)) in sh.shifts.iter().zip(&sh.shift_stderr).enumerate() {
                match se {
                    Some(se) => writeln!(f, "    shift {g_}: {} +/- {}", g(*b), g(*se))?,
                    None => writeln!(f, "    shift {g_}: {}", g(*b))?,
                }
            }
        }
        if let Some(corr) = &r.correlation {
            let names = r.free_names();
            let mut pairs = Vec::new();
            for i in 0..names.len() {
                for j in (i + 1)..names.len() {
                    let c = corr
                        .get(i)
                        .and_then(|row| row.get(j))
                        .copied()
                        .unwrap_or(0.0);
                    if c.abs() >= self.min_correl {
                        pairs.push((c, i, j));
                    }
                }
            }
            if !pairs.is_empty() {
                pairs.sort_by(|a, b| b.0.abs().total_cmp(&a.0.abs()));
                writeln!(
                    f,
                    "[[Correlations]] (unreported correlations are < {:.3})",
                    self.min_correl
                )?;
                for (c, i, j) in pairs {
                    writeln!(f, "    C({}, {}) = {:+.4}", names[i], names[j], c)?;
                }
            }
        }
        Ok(())
    }
}

impl core::fmt::Display for FitReport {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        self.display_with(0.1).fmt(f)
    }
}
