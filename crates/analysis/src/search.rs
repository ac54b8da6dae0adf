//! The global stage of every fit: which starts Levenberg–Marquardt is run from, and which
//! result is kept ([`Search`]).
//!
//! A single start from the curve's shape ([`crate::estimate_start_from`]) is a local method:
//! on real curves it ends in a collapsed lobe (ρs → 0 with m on a bound: a pure Lambertian)
//! when the peak is narrower than the sampling, or with n stuck on its bound. The search is
//! cheap and deterministic:
//!
//! 1. **Start 0** is the estimate from the data (or the caller's start).
//! 2. **Nested models** (with [`Search::nested`]): the optimum of the simpler model the family
//!    contains is a start, and also a result held exactly on the simpler model — the real-n
//!    optimum for n + ik (as n + 0i: k held on its bound 0), the optimum of each single lobe
//!    for a two-lobe mixture and of each pair of lobes for a triple (the left-out lobe's
//!    weight held at 0). One table, `nested_models`, lists them; one rule, `embed`, places a
//!    nested optimum back in every slot of the larger model its distributions fit. So an
//!    n + ik fit is never worse than the real-n fit, nor a mixture worse than any model of
//!    its lobes that it contains.
//! 3. **Screen** (with [`Search::screen`]): the model is linear in its weights,
//!    f = ρd/π + ρs g₁(m, n) [+ ρs2 g₂(m2, n) [+ ρs3 g₃(m3, n)]], so for every point of a
//!    grid of the other parameters — m (m2, m3) log-spaced over their bounds, n (or n + ik)
//!    over a fixed set of values — the weights follow from one scan per lobe and a
//!    non-negative least squares solve (≤ 4 unknowns) of the linearised objective (variable projection: Golub & Pereyra,
//!    *SIAM J. Numer. Anal.* 10, 1973; in log space the residual (f − y)/y, the first-order
//!    term of ln f − ln y). Each candidate costs one model scan per lobe — for a one-lobe
//!    model less: its unit lobe factors as S(m)·F0(index) (specula-brdf's
//!    `Model::eval_scan_lobe` and `Model::eval_scan_fresnel`, the same bits), one scan per m
//!    and one per index value for the whole grid. The best by the true objective, at least
//!    two grid steps apart, are starts 1, 2, ….
//! 4. **Fill** (more starts than distinct candidates): points of a Halton sequence
//!    (bases 2, 3, 5, 7 for m, m2, n, k; J. H. Halton, *Numer. Math.* 2, 1960) over the same
//!    box, weights again from the linear solve.
//!
//! Every start is polished by Levenberg–Marquardt ([`crate::fitting::polish`]); the lowest
//! SSE is kept. With [`Search::agree`] the search stops early once that many of its own
//! starts from different index values of the screen (or different m, for a tabulated
//! index) have reached the best SSE within [`AGREE_RTOL`]; a local fit that ended singular
//! does not count. The start whose agreeing would end the search need only reach the best's
//! minimum — its SSE within [`AGREE_RTOL`] above the best's, each parameter within 10⁻³ of
//! the box of the best's (`fitting::AgreeTarget`) — and stops there instead of converging
//! again; a start that goes below the best goes on. The list of starts for N is a prefix of the list for N + 1, so more starts
//! are never worse, and the result is never worse than any start's. The report's
//! iteration counts are totals over every start; [`SearchSummary`] lists the starts, how
//! many reached the best SSE (within [`AT_BEST_RTOL`]) and how many candidates were screened.

use serde::{Deserialize, Serialize};
use specula_brdf::{Index, Model, ModelParams, elementary};

use crate::fitting::{FitConfig, LOG_FLOOR, Local, Prepared, ResidualScale, polish, weights_of};
use crate::spec::{K_MAX, Limit, M_BOUNDS, N_BOUNDS, ParamLimits};
use crate::{AnalysisError, FresnelSpec, ModelSpec};

/// How a fit looks for the global minimum (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(default)]
pub struct Search {
    /// Levenberg–Marquardt runs from the estimate, the screen and the fill (≥ 1; the
    /// nested models' starts come on top). Default 4.
    pub starts: usize,
    /// Screen a grid of the nonlinear parameters (default true).
    pub screen: bool,
    /// Start from, and compare with, the optima of the nested simpler models (default true).
    pub nested: bool,
    /// Stop once this many of the search's own starts (estimate, screen, fill) have reached
    /// the best SSE within [`AGREE_RTOL`] (default 2; 0 runs every start).
    pub agree: usize,
}

impl Default for Search {
    fn default() -> Self {
        Self {
            starts: 4,
            screen: true,
            nested: true,
            agree: 2,
        }
    }
}

impl Search {
    /// One Levenberg–Marquardt run from the estimated (or given) start: no screen, no
    /// nested models.
    pub fn single() -> Self {
        Self {
            starts: 1,
            screen: false,
            nested: false,
            agree: 0,
        }
    }

    /// The default search with `n` starts (`n` = 1: the estimate and the nested models),
    /// every one of them run (no early stop).
    pub fn with_starts(n: usize) -> Self {
        Self {
            starts: n.max(1),
            agree: 0,
            ..Self::default()
        }
    }
}

/// Starts within this relative SSE of the best count as having reached it.
pub const AT_BEST_RTOL: f64 = 1e-9;
/// Starts within this relative SSE of the best agree on it, for the early stop of
/// [`Search::agree`] (looser than [`AT_BEST_RTOL`]: two local fits of the same minimum stop
/// on `ftol` at slightly different points).
pub const AGREE_RTOL: f64 = 1e-6;

/// Where a start came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartOrigin {
    /// Estimated from the curve's shape.
    Estimate,
    /// Given by the caller.
    Given,
    /// The optimum of a nested model (its name), free to leave it.
    Nested(String),
    /// The optimum of a nested model held exactly on it (its name).
    NestedExact(String),
    /// A grid point of the screen.
    Screen,
    /// A point of the fill sequence.
    Fill,
}

/// One start of a search and where it ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SearchStart {
    /// Where it came from.
    pub origin: StartOrigin,
    /// The starting parameters (flat, in [`ModelParams::param_names`] order).
    pub start: Vec<f64>,
    /// SSE reached (`None` if the local fit failed).
    pub sse: Option<f64>,
    /// `"converged"`, `"singular: …"`, `"iteration limit"`, `"reached the best start's
    /// minimum"` (see [`Search::agree`]), or the error.
    pub outcome: String,
}

/// What the search did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SearchSummary {
    /// Grid candidates evaluated by the screen.
    pub screened: usize,
    /// Every local fit, in the order run.
    pub starts: Vec<SearchStart>,
    /// Index in `starts` of the result kept.
    pub best: usize,
    /// Starts whose SSE is within `sse_rtol` (relative) of the best.
    pub n_at_best: usize,
    /// [`AT_BEST_RTOL`].
    pub sse_rtol: f64,
}

impl SearchSummary {
    /// One line for a report: `search: 3 starts (2 at the best SSE within 1e-9), 60
    /// candidates screened; best from the screen` (`None` for an empty search).
    pub fn line(&self) -> Option<String> {
        let best = self.starts.get(self.best)?;
        let n = self.starts.len();
        Some(format!(
            "search: {n} start{} ({} at the best SSE within {:e}), {} candidates screened; best \
             from {}",
            if n == 1 { "" } else { "s" },
            self.n_at_best,
            self.sse_rtol,
            self.screened,
            best.origin.describe()
        ))
    }
}

impl StartOrigin {
    /// Where the start came from, in words.
    pub fn describe(&self) -> String {
        match self {
            Self::Estimate => "the estimate from the data".into(),
            Self::Given => "the given start".into(),
            Self::Nested(m) => format!("the {m} optimum"),
            Self::NestedExact(m) => format!("the {m} optimum, held on it"),
            Self::Screen => "the screen".into(),
            Self::Fill => "the fill".into(),
        }
    }
}

/// m grid points per lobe of one-lobe and two-lobe screens.
const M_GRID_SINGLE: usize = 10;
const M_GRID_MIX: usize = 7;
/// m grid points per lobe of three-lobe screens (5³ m combinations per index value).
const M_GRID_TRIPLE: usize = 5;
/// Real indices of the screen.
const N_GRID: [f64; 6] = [1.05, 1.3, 1.8, 3.0, 6.0, 16.0];
/// Complex indices of the screen (besides aluminium's at the curve's λ).
const NK_GRID: [(f64, f64); 4] = [(1.3, 0.5), (2.0, 3.0), (1.5, 10.0), (3.0, 30.0)];
/// Candidates kept from the screen, best first.
const KEEP: usize = 24;

/// A fit problem the search works on: the prepared curves and how to fit them.
pub(crate) struct Problem<'a> {
    pub segments: &'a [Prepared],
    pub cfg: &'a FitConfig,
    /// Starting values of a family from the data (the estimate of start 0).
    pub estimate: &'a dyn Fn(&ModelSpec) -> Result<ModelParams, AnalysisError>,
}

/// The search for `spec` from `start0` (estimated or given).
pub(crate) fn search(
    p: &Problem<'_>,
    spec: &ModelSpec,
    start0: Result<(StartOrigin, ModelParams), AnalysisError>,
) -> Result<(Local, SearchSummary), AnalysisError> {
    let cfg = p.cfg;
    let weights = weights_of(p.segments, cfg.scale);
    // Without a start of its own (no peak to estimate from), the screen's best is start 0.
    let (start0, no_start) = match start0 {
        Ok(s) => (s, None),
        Err(e) if cfg.search.screen && cfg.search.starts > 1 => {
            ((StartOrigin::Screen, spec.template()), Some(e))
        }
        Err(e) => return Err(e),
    };
    let template = start0.1;
    // Each start with its pins and its group for the early stop: starts of one group (one
    // index value of the screen) agreeing count once.
    let mut plan: Vec<Planned> = Vec::new();
    let mut nested_counts = (0, 0, 0);
    if no_start.is_none() {
        plan.push((start0.0, template, Vec::new(), -1));
    }
    if cfg.search.nested {
        plan_nested(p, spec, &template, &mut plan, &mut nested_counts);
    }
    let own = usize::from(no_start.is_none());
    let screened = plan_own(p, &template, weights.as_deref(), own, &mut plan);

    let Runs {
        starts,
        best,
        first_err,
        counts: (iterations, evals, fd_evals),
    } = run_plan(p, plan, weights.as_deref(), nested_counts);
    let Some((best_i, mut local)) = best else {
        return Err(first_err.or(no_start).unwrap_or(AnalysisError::NoPeak));
    };
    let best_sse = local.report.sse;
    let n_at_best = starts
        .iter()
        .filter(|s| {
            s.sse
                .is_some_and(|v| v - best_sse <= AT_BEST_RTOL * best_sse.abs())
        })
        .count();
    local.report.n_iterations = iterations;
    local.report.n_evals = evals;
    local.report.n_fd_evals = fd_evals;
    Ok((
        local,
        SearchSummary {
            screened,
            starts,
            best: best_i,
            n_at_best,
            sse_rtol: AT_BEST_RTOL,
        },
    ))
}

/// The starts from the optima of the nested models of `spec` (each found by its own search,
/// `nested` off inside a single lobe's, on inside a pair's: a triple's pairs are searched as
/// a pair fit is, from their own single lobes), embedded in `template`; their counts are
/// added to `nested_counts`.
fn plan_nested(
    p: &Problem<'_>,
    spec: &ModelSpec,
    template: &ModelParams,
    plan: &mut Vec<Planned>,
    nested_counts: &mut (usize, usize, usize),
) {
    let cfg = p.cfg;
    let names = template.param_names();
    let idx = |n: &str| names.iter().position(|x| *x == n);
    for (name, sub_spec, limits) in nested_models(spec, &cfg.limits) {
        let sub_cfg = FitConfig {
            limits,
            search: Search {
                nested: sub_spec.lobe_distributions().len() > 1,
                ..cfg.search
            },
            ..*cfg
        };
        let sub = Problem {
            segments: p.segments,
            cfg: &sub_cfg,
            estimate: p.estimate,
        };
        let est = (p.estimate)(&sub_spec).map(|e| (StartOrigin::Estimate, e));
        let Ok((local, _)) = search(&sub, &sub_spec, est) else {
            continue;
        };
        nested_counts.0 += local.report.n_iterations;
        nested_counts.1 += local.report.n_evals;
        nested_counts.2 += local.report.n_fd_evals;
        for (exact, start, pins) in embed(template, &local.fitted, &cfg.limits) {
            let origin = if exact {
                StartOrigin::NestedExact(name.clone())
            } else {
                StartOrigin::Nested(name.clone())
            };
            let pins = pins
                .iter()
                .filter_map(|(n, v)| idx(n).map(|j| (j, *v)))
                .collect();
            plan.push((origin, start, pins, -2));
        }
    }
}

/// The search's own starts after start 0, up to `cfg.search.starts` in all (`own` already
/// planned): the screen's candidates, then the fill. The number of candidates screened.
fn plan_own(
    p: &Problem<'_>,
    template: &ModelParams,
    weights: Option<&[f64]>,
    mut own: usize,
    plan: &mut Vec<Planned>,
) -> usize {
    let cfg = p.cfg;
    let mut screened = 0;
    let wanted = cfg.search.starts.max(1);
    if wanted > 1 {
        let grid = Grid::new(template, &cfg.limits, p.segments);
        let mut picked: Vec<Vec<i32>> = Vec::new();
        if cfg.search.screen {
            let cands = grid.screen(template, p.segments, weights, cfg);
            screened = cands.total;
            // Distinct grid points first (two grid steps apart in some parameter), then
            // the rest in order.
            let mut rest = Vec::new();
            for c in cands.ranked {
                if own >= wanted {
                    break;
                }
                if picked
                    .iter()
                    .all(|k| k.iter().zip(&c.key).any(|(a, b)| (a - b).abs() >= 2))
                {
                    picked.push(c.key.clone());
                    let g = grid.group(&c.key);
                    plan.push((StartOrigin::Screen, c.params, Vec::new(), g));
                    own += 1;
                } else {
                    rest.push(c);
                }
            }
            for c in rest {
                if own >= wanted {
                    break;
                }
                let g = grid.group(&c.key);
                plan.push((StartOrigin::Screen, c.params, Vec::new(), g));
                own += 1;
            }
        }
        let mut h = 0u64;
        let mut misses = 0;
        while own < wanted && misses < 4 * wanted {
            h += 1;
            match grid.fill_point(h, template, p.segments, weights, cfg) {
                Some(start) => {
                    plan.push((StartOrigin::Fill, start, Vec::new(), 1000 + h as i64));
                    own += 1;
                }
                None => misses += 1,
            }
        }
    }
    screened
}

/// What the local fits of a plan came to.
struct Runs {
    starts: Vec<SearchStart>,
    /// The index of the best start and its fit.
    best: Option<(usize, Local)>,
    first_err: Option<AnalysisError>,
    /// Iterations, evaluations and finite-difference evaluations in all.
    counts: (usize, usize, usize),
}

/// The local fits of the `plan` in order, until enough of the search's own starts agree on
/// the best SSE; the counts start from `nested_counts` (the nested searches').
fn run_plan(
    p: &Problem<'_>,
    plan: Vec<Planned>,
    weights: Option<&[f64]>,
    nested_counts: (usize, usize, usize),
) -> Runs {
    let cfg = p.cfg;
    let mut starts = Vec::with_capacity(plan.len());
    let mut best: Option<(usize, Local)> = None;
    let mut first_err = None;
    let (mut iterations, mut evals, mut fd_evals) = nested_counts;
    let mut own_sse: Vec<(f64, i64)> = Vec::new();
    for (origin, start, pins, group) in plan {
        let own_start = matches!(
            origin,
            StartOrigin::Estimate | StartOrigin::Given | StartOrigin::Screen | StartOrigin::Fill
        );
        // A start whose agreeing with the best would end the search need only reach the
        // best's minimum (`AgreeTarget`): it stops there instead of converging again.
        let mut target = None;
        if cfg.search.agree > 0 {
            if let Some((_, b)) = &best {
                let sse = b.report.sse;
                let mut groups: Vec<i64> = own_sse
                    .iter()
                    .filter(|(s, _)| s - sse <= AGREE_RTOL * sse.abs())
                    .map(|&(_, g)| g)
                    .collect();
                groups.sort_unstable();
                groups.dedup();
                if groups.len() >= cfg.search.agree {
                    break;
                }
                if own_start && !groups.contains(&group) && groups.len() + 1 >= cfg.search.agree {
                    target = Some((sse, b.report.values()));
                }
            }
        }
        let outcome = polish(
            &start,
            &pins,
            p.segments,
            weights,
            cfg,
            target.as_ref().map(|(s, v)| (*s, v.as_slice())),
        );
        // A local fit that ended singular (a collapsed lobe, an undetermined index) is no
        // evidence for the minimum: it does not count towards the early stop. One stopped
        // at the best's minimum does (its Jacobian there, short of a bound the best holds,
        // may well be singular).
        if let (true, Ok(l)) = (own_start, &outcome) {
            if l.singular.is_none() || l.report.termination == specula_fit::Termination::Stopped {
                own_sse.push((l.report.sse, group));
            }
        }
        let (sse, text) = match &outcome {
            Ok(l) => {
                iterations += l.report.n_iterations;
                evals += l.report.n_evals;
                fd_evals += l.report.n_fd_evals;
                let text = match (&l.singular, l.report.termination.is_converged()) {
                    _ if l.report.termination == specula_fit::Termination::Stopped => {
                        "reached the best start's minimum".to_string()
                    }
                    (_, false) => "iteration limit".to_string(),
                    (Some((rank, inv)), _) => {
                        format!("singular: rank {rank}, not determined: {}", inv.join(", "))
                    }
                    (None, true) => "converged".to_string(),
                };
                (Some(l.report.sse), text)
            }
            Err(e) => (None, e.to_string()),
        };
        starts.push(SearchStart {
            origin,
            start: start.params(),
            sse,
            outcome: text,
        });
        match outcome {
            Ok(l) => {
                let better = best
                    .as_ref()
                    .is_none_or(|(_, b)| l.report.sse < b.report.sse);
                if better && l.report.sse.is_finite() {
                    best = Some((starts.len() - 1, l));
                }
            }
            Err(e) => {
                first_err.get_or_insert(e);
            }
        }
    }
    Runs {
        starts,
        best,
        first_err,
        counts: (iterations, evals, fd_evals),
    }
}

/// The nested models of `spec` with the limits they inherit: real n inside n + ik, each
/// lobe alone inside a two-lobe mixture, each pair of lobes inside a triple. Each entry is
/// (name, spec, limits): the table from which [`embed`] places the nested optimum back.
fn nested_models(spec: &ModelSpec, limits: &ParamLimits) -> Vec<(String, ModelSpec, ParamLimits)> {
    let mut out: Vec<(String, ModelSpec, ParamLimits)> = Vec::new();
    let lobes = spec.lobe_distributions();
    if lobes.len() == 1 {
        if spec.fresnel == FresnelSpec::ComplexNk {
            let s = spec.with_fresnel(FresnelSpec::RealN);
            out.push((s.name(), s, *limits));
        }
        return out;
    }
    // Every way of leaving one lobe out, the later lobes dropped first (a pair: lobe 1
    // alone, then lobe 2 alone). A mixture n + ik nests its lobes with n + ik.
    for left_out in (0..lobes.len()).rev() {
        let kept: Vec<usize> = (0..lobes.len()).filter(|&j| j != left_out).collect();
        let dists: Vec<_> = kept.iter().map(|&j| lobes[j]).collect();
        let Some(family) = ModelSpec::family_of(&dists) else {
            continue;
        };
        let sub = ModelSpec { family, ..*spec };
        let sub_limits = lobe_limits(limits, &kept);
        // One optimum of each nested model (with its limits) serves every place it fits:
        // [`embed`] places it in each.
        if !out.iter().any(|(_, s, l)| *s == sub && *l == sub_limits) {
            out.push((sub.name(), sub, sub_limits));
        }
    }
    out
}

/// The limits of a model made of the lobes `kept` of a larger one (in order): lobe slot i
/// takes the limits of lobe `kept[i]`; slots not kept get the defaults.
fn lobe_limits(limits: &ParamLimits, kept: &[usize]) -> ParamLimits {
    let of = |j: usize| -> (Limit, Limit) {
        let (rho, m) = ModelParams::LOBE_PARAM_NAMES[j];
        (limits.get(rho), limits.get(m))
    };
    let slot = |i: usize| {
        kept.get(i)
            .map_or((Limit::default(), Limit::default()), |&j| of(j))
    };
    let ((rho_s, m), (rho_s2, m2), (rho_s3, m3)) = (slot(0), slot(1), slot(2));
    ParamLimits {
        rho_s,
        m,
        rho_s2,
        m2,
        rho_s3,
        m3,
        ..*limits
    }
}

/// (exact, start, pins by name) of [`embed`].
type Embedded = (bool, ModelParams, Vec<(&'static str, f64)>);

/// Starts of `template`'s family from the optimum `q` of a nested model: (exact, start,
/// pins by name). The exact one holds the extra parameters where the nested model is.
fn embed(template: &ModelParams, q: &ModelParams, limits: &ParamLimits) -> Vec<Embedded> {
    let mut out = Vec::new();
    let (k, j) = (template.n_lobes(), q.n_lobes());
    if k == 1 && j == 1 {
        // Real n inside n + ik: n + 0i is the nested model exactly.
        if let (Index::Complex { .. }, Index::Real(n)) = (template.index, q.index) {
            let k0 = limits.k.fixed;
            let mut s = *template;
            s.rho_d = q.rho_d;
            s.lobe = q.lobe;
            s.index = Index::Complex {
                n,
                k: k0.unwrap_or(0.0),
            };
            if k0.is_none() {
                out.push((true, s, vec![("k", 0.0)]));
                // Free from the same point, k a little inside its box.
                s.index = Index::Complex { n, k: 0.05 };
            }
            out.push((false, s, Vec::new()));
        }
        return out;
    }
    if j + 1 != k {
        return out;
    }
    // One lobe more: the nested lobes fill the other slots in order (where the
    // distributions match), the free slot starts next to its neighbour — broader after it,
    // narrower before it — first at weight 0 (exact), then small. The last slot is left
    // free first (a pair: lobe 1 is the single lobe, then lobe 2 is).
    for free in (0..k).rev() {
        let slots: Vec<usize> = (0..k).filter(|&s| s != free).collect();
        let fits = slots.iter().enumerate().all(|(i, &s)| {
            q.lobe_at(i).map(|l| l.distribution) == template.lobe_at(s).map(|l| l.distribution)
        });
        if !fits {
            continue;
        }
        let mut s = *template;
        s.rho_d = q.rho_d;
        s.index = q.index;
        for (i, &slot) in slots.iter().enumerate() {
            if let (Some(dst), Some(src)) = (s.lobe_at_mut(slot), q.lobe_at(i)) {
                *dst = src;
            }
        }
        let (next_to, factor) = if free > 0 { (free - 1, 2.0) } else { (1, 0.5) };
        let Some(near) = s.lobe_at(next_to) else {
            continue;
        };
        let rho_name = ModelParams::LOBE_PARAM_NAMES[free].0;
        if let Some(l) = s.lobe_at_mut(free) {
            l.m = (factor * near.m).clamp(M_BOUNDS.0 * 1.5, M_BOUNDS.1 * 0.9);
            l.rho_s = 0.0;
        }
        if limits.get(rho_name).fixed.is_none() {
            out.push((true, s, vec![(rho_name, 0.0)]));
        }
        if let Some(l) = s.lobe_at_mut(free) {
            l.rho_s = 0.05 * near.rho_s;
        }
        out.push((false, s, Vec::new()));
    }
    out
}

/// A start of the plan: where from, the parameters, the pins, the early-stop group.
type Planned = (StartOrigin, ModelParams, Vec<(usize, f64)>, i64);

/// A screened candidate.
struct Candidate {
    params: ModelParams,
    /// Grid indices (index, m, m2, m3).
    key: Vec<i32>,
}

struct Screened {
    total: usize,
    ranked: Vec<Candidate>,
}

/// The screen's grid over the nonlinear parameters.
struct Grid {
    indices: Vec<Index>,
    /// The m values of each lobe.
    m: Vec<Vec<f64>>,
    /// log m box of the fill, per lobe.
    m_box: Vec<(f64, f64)>,
    /// Box of n (and k) for the fill, if fitted.
    n_box: Option<(f64, f64)>,
    k_box: Option<(f64, f64)>,
    n_points: usize,
}

fn log_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let (a, b) = (lo.ln(), hi.ln());
    (0..n)
        .map(|i| (a + (b - a) * (i as f64 + 0.5) / n as f64).exp())
        .collect()
}

/// The box of a limit inside `default`, finite.
fn limit_box(l: &Limit, default: (f64, f64)) -> (f64, f64) {
    (l.min.unwrap_or(default.0), l.max.unwrap_or(default.1))
}

/// Halton bases of each lobe's m in the fill (n and k take 5 and 7).
const M_HALTON_BASES: [u64; 3] = [2, 3, 11];

impl Grid {
    /// The early-stop group of a screened candidate: its index value (its m with one index).
    fn group(&self, key: &[i32]) -> i64 {
        let k = if self.indices.len() > 1 {
            key[0]
        } else {
            key.get(1).copied().unwrap_or(0)
        };
        i64::from(k)
    }

    fn new(template: &ModelParams, limits: &ParamLimits, segments: &[Prepared]) -> Self {
        let n_lobes = template.n_lobes();
        let count = match n_lobes {
            1 => M_GRID_SINGLE,
            2 => M_GRID_MIX,
            _ => M_GRID_TRIPLE,
        };
        let m_axis = |l: &Limit| -> ((f64, f64), Vec<f64>) {
            let (lo, hi) = limit_box(l, M_BOUNDS);
            let bx = (lo.max(1e-6), hi.min(1e3));
            match l.fixed {
                Some(v) => (bx, vec![v]),
                None => (bx, log_grid(bx.0, bx.1, count)),
            }
        };
        let (m_box, m): (Vec<_>, Vec<_>) = ModelParams::LOBE_PARAM_NAMES[..n_lobes]
            .iter()
            .map(|(_, name)| m_axis(&limits.get(name)))
            .unzip();
        let (indices, n_box, k_box) = Self::index_axis(template, limits, segments);
        Self {
            indices,
            m,
            m_box,
            n_box,
            k_box,
            n_points: segments.iter().map(|s| s.theta_r.len()).sum(),
        }
    }

    /// The index values of the screen, and the boxes of n and k for the fill.
    #[allow(clippy::type_complexity)] // (values, n box, k box), named at the one call
    fn index_axis(
        template: &ModelParams,
        limits: &ParamLimits,
        segments: &[Prepared],
    ) -> (Vec<Index>, Option<(f64, f64)>, Option<(f64, f64)>) {
        let n_lim = limit_box(&limits.n, N_BOUNDS);
        let inside = |v: f64, (lo, hi): (f64, f64)| v > lo && v < hi;
        match template.index {
            Index::Real(_) => {
                let vals: Vec<Index> = match limits.n.fixed {
                    Some(v) => vec![Index::Real(v)],
                    None => {
                        let v: Vec<Index> = N_GRID
                            .iter()
                            .filter(|&&v| inside(v, n_lim))
                            .map(|&v| Index::Real(v))
                            .collect();
                        if v.is_empty() {
                            vec![Index::Real(0.5 * (n_lim.0 + n_lim.1.min(40.0)))]
                        } else {
                            v
                        }
                    }
                };
                (vals, limits.n.fixed.is_none().then_some(n_lim), None)
            }
            Index::Complex { .. } => {
                let k_lim = limit_box(&limits.k, (0.0, K_MAX));
                let lambda = segments.first().map_or(1550.0, |s| s.lambda_nm);
                let mut pairs: Vec<(f64, f64)> = Vec::new();
                if let Ok(z) = specula_brdf::aluminium_rakic_ld(lambda) {
                    pairs.push((z.re, z.im));
                }
                pairs.extend(NK_GRID);
                let vals = pairs
                    .into_iter()
                    .map(|(n, k)| {
                        let n = limits.n.fixed.unwrap_or(n.clamp(
                            n_lim.0 + 1e-3 * (n_lim.1 - n_lim.0),
                            n_lim.1 - 1e-3 * (n_lim.1 - n_lim.0),
                        ));
                        let k = limits.k.fixed.unwrap_or(k.clamp(
                            k_lim.0 + 1e-3 * (k_lim.1 - k_lim.0),
                            k_lim.1 - 1e-3 * (k_lim.1 - k_lim.0),
                        ));
                        Index::Complex { n, k }
                    })
                    .collect();
                (
                    vals,
                    limits.n.fixed.is_none().then_some(n_lim),
                    limits.k.fixed.is_none().then_some(k_lim),
                )
            }
            other => (vec![other], None, None),
        }
    }

    /// The unit-weight lobe `which` (0, 1 or 2) of `template` with roughness `m` and
    /// `index` (the other lobes at weight 0), over every point of the segments, into `out`;
    /// false where the model fails.
    fn lobe_values(
        template: &ModelParams,
        which: usize,
        m: f64,
        index: Index,
        segments: &[Prepared],
        out: &mut [f64],
    ) -> bool {
        let Ok(model) = Model::new(unit_lobe(template, which, m, index)) else {
            return false;
        };
        let mut off = 0;
        for seg in segments {
            let len = seg.theta_r.len();
            if model
                .eval_scan(&seg.scan, seg.lambda_nm, seg.pol, &mut out[off..off + len])
                .is_err()
            {
                return false;
            }
            off += len;
        }
        out.iter().all(|v| v.is_finite())
    }

    /// Every combination of one m per lobe (the first lobe's m outermost), without those
    /// where a later lobe of the same distribution is not broader than an earlier one (the
    /// same model with the lobes exchanged).
    fn m_combinations(&self, template: &ModelParams) -> Vec<Vec<usize>> {
        let dists: Vec<_> = template.lobes().map(|l| l.distribution).collect();
        let mut out = Vec::new();
        let mut idx = vec![0usize; self.m.len()];
        if self.m.iter().any(Vec::is_empty) {
            return out;
        }
        loop {
            let ordered = (0..idx.len()).all(|a| {
                (a + 1..idx.len())
                    .all(|b| dists[a] != dists[b] || self.m[b][idx[b]] > self.m[a][idx[a]])
            });
            if ordered {
                out.push(idx.clone());
            }
            // The odometer, last lobe fastest.
            let mut pos = idx.len();
            loop {
                if pos == 0 {
                    return out;
                }
                pos -= 1;
                idx[pos] += 1;
                if idx[pos] < self.m[pos].len() {
                    break;
                }
                idx[pos] = 0;
            }
        }
    }

    fn screen(
        &self,
        template: &ModelParams,
        segments: &[Prepared],
        weights: Option<&[f64]>,
        cfg: &FitConfig,
    ) -> Screened {
        let n = self.n_points;
        let lin = Linear::new(segments, weights, cfg);
        let mut g: Vec<Vec<Vec<f64>>> = self
            .m
            .iter()
            .map(|ms| vec![vec![0.0; n]; ms.len()])
            .collect();
        let combos = self.m_combinations(template);
        let mut factors = LobeFactors::new(template, &self.m, segments, n);
        let mut scored: Vec<(f64, ModelParams, Vec<i32>)> = Vec::new();
        let mut total = 0;
        for (ii, &index) in self.indices.iter().enumerate() {
            let factored = factors
                .as_mut()
                .and_then(|f| f.values(template, index, segments, &mut g[0]));
            let ok: Vec<Vec<bool>> = match factored {
                Some(ok) => vec![ok],
                None => self
                    .m
                    .iter()
                    .zip(g.iter_mut())
                    .enumerate()
                    .map(|(which, (ms, gs))| {
                        ms.iter()
                            .zip(gs.iter_mut())
                            .map(|(&m, gv)| {
                                Self::lobe_values(template, which, m, index, segments, gv)
                            })
                            .collect()
                    })
                    .collect(),
            };
            for combo in &combos {
                if combo.iter().enumerate().any(|(l, &j)| !ok[l][j]) {
                    continue;
                }
                total += 1;
                let mut cols_at: [&[f64]; 3] = [&[]; 3];
                for (l, &j) in combo.iter().enumerate() {
                    cols_at[l] = g[l][j].as_slice();
                }
                let cols = &cols_at[..combo.len()];
                if let Some((_, x)) = lin.solve(cols) {
                    let mut q = *template;
                    q.index = index;
                    for (l, &j) in combo.iter().enumerate() {
                        if let Some(lobe) = q.lobe_at_mut(l) {
                            lobe.m = self.m[l][j];
                        }
                    }
                    let x = lin.apply(&mut q, &x);
                    if let Some(sse) = lin.objective_from(&x, cols) {
                        let mut key = vec![ii as i32];
                        key.extend(combo.iter().map(|&j| j as i32));
                        scored.push((sse, q, key));
                    }
                }
            }
        }
        scored.sort_by(|a, b| a.0.total_cmp(&b.0));
        scored.truncate(KEEP);
        Screened {
            total,
            ranked: scored
                .into_iter()
                .map(|(_, params, key)| Candidate { params, key })
                .collect(),
        }
    }

    /// Point `h` of the fill: the nonlinear parameters from the Halton sequence over the
    /// box (log m of each lobe, n, k), the weights from the linear solve.
    fn fill_point(
        &self,
        h: u64,
        template: &ModelParams,
        segments: &[Prepared],
        weights: Option<&[f64]>,
        cfg: &FitConfig,
    ) -> Option<ModelParams> {
        let mut q = *template;
        let log_in = |(lo, hi): (f64, f64), u: f64| (lo.ln() + u * (hi.ln() - lo.ln())).exp();
        let lin_in = |(lo, hi): (f64, f64), u: f64| lo + u * (hi - lo);
        for (j, ((ms, bx), base)) in self
            .m
            .iter()
            .zip(&self.m_box)
            .zip(M_HALTON_BASES)
            .enumerate()
        {
            let fixed = cfg
                .limits
                .get(ModelParams::LOBE_PARAM_NAMES[j].1)
                .fixed
                .is_some();
            if let Some(l) = q.lobe_at_mut(j) {
                l.m = if fixed {
                    ms[0]
                } else {
                    log_in(*bx, halton(h, base))
                };
            }
        }
        q.index = match (self.indices.first().copied()?, self.n_box, self.k_box) {
            (Index::Real(v), nb, _) => Index::Real(nb.map_or(v, |b| {
                // n − 1 log-spaced: the Fresnel factor changes fastest near 1.
                let (lo, hi) = (b.0 - 1.0 + 1e-3, b.1.min(40.0) - 1.0);
                1.0 + log_in((lo, hi), halton(h, 5))
            })),
            (Index::Complex { n, k }, nb, kb) => Index::Complex {
                n: nb.map_or(n, |b| lin_in((b.0 + 1e-3, b.1.min(40.0)), halton(h, 5))),
                k: kb.map_or(k, |b| log_in((b.0.max(1e-2), b.1.max(1e-1)), halton(h, 7))),
            },
            (other, _, _) => other,
        };
        let n = self.n_points;
        let mut g = vec![vec![0.0; n]; self.m.len()];
        for (j, gv) in g.iter_mut().enumerate() {
            let m = q.lobe_at(j)?.m;
            if !Self::lobe_values(template, j, m, q.index, segments, gv) {
                return None;
            }
        }
        let cols: Vec<&[f64]> = g.iter().map(Vec::as_slice).collect();
        let lin = Linear::new(segments, weights, cfg);
        let x = lin.solve(&cols)?.1;
        lin.apply(&mut q, &x);
        Some(q)
    }
}

/// The screen's unit-weight lobe values of a one-lobe model from its two factors
/// ([`Model::eval_scan_lobe`], [`Model::eval_scan_fresnel`]): g(m, index) = S(m)·F0(index),
/// bit for bit [`Grid::lobe_values`], for one scan per m and one per index instead of one per
/// pair.
struct LobeFactors {
    /// S of each m of the grid over every point of the segments (`None`: the model fails).
    s: Vec<Option<Vec<f64>>>,
    /// F0 of the index being screened.
    f0: Vec<f64>,
}

/// One factor over every point of the segments: `Some(true)` formed, `Some(false)` the model
/// fails there, `None` the model does not factor.
fn factor_over(
    segments: &[Prepared],
    out: &mut [f64],
    mut one: impl FnMut(&Prepared, &mut [f64]) -> Result<bool, specula_brdf::BrdfError>,
) -> Option<bool> {
    let mut off = 0;
    for seg in segments {
        let len = seg.theta_r.len();
        match one(seg, &mut out[off..off + len]) {
            Ok(true) => {}
            Ok(false) => return None,
            Err(_) => return Some(false),
        }
        off += len;
    }
    Some(true)
}

impl LobeFactors {
    /// The factors of the grid's m values, or `None` if the template is not a one-lobe
    /// model that factors on these segments ([`Model::eval_scan_lobe`]).
    fn new(
        template: &ModelParams,
        m: &[Vec<f64>],
        segments: &[Prepared],
        n_points: usize,
    ) -> Option<Self> {
        let [ms] = m else {
            return None;
        };
        let mut s = Vec::with_capacity(ms.len());
        for &m in ms {
            let mut out = vec![0.0; n_points];
            // A roughness the model rejects: each pair is evaluated (and fails) as before.
            let model = Model::new(unit_lobe(template, 0, m, template.index)).ok()?;
            let formed = factor_over(segments, &mut out, |seg, o| {
                model.eval_scan_lobe(&seg.scan, o)
            })?;
            s.push(formed.then_some(out));
        }
        Some(Self {
            s,
            f0: vec![0.0; n_points],
        })
    }

    /// The unit lobe's values of every m at `index` into `g` (one per m), and which are
    /// usable; `None` if the index's factor cannot be formed this way (then the caller
    /// evaluates each pair).
    fn values(
        &mut self,
        template: &ModelParams,
        index: Index,
        segments: &[Prepared],
        g: &mut [Vec<f64>],
    ) -> Option<Vec<bool>> {
        let f0 = &mut self.f0;
        // A model the index makes invalid: each pair is evaluated (and fails) as before.
        let model = Model::new(unit_lobe(template, 0, template.lobe.m, index)).ok()?;
        let index_ok = factor_over(segments, f0, |seg, o| {
            model.eval_scan_fresnel(&seg.scan, seg.lambda_nm, seg.pol, o)
        })?;
        Some(
            self.s
                .iter()
                .zip(g.iter_mut())
                .map(|(s, gv)| {
                    let Some(s) = s.as_ref().filter(|_| index_ok) else {
                        return false;
                    };
                    for ((o, &s), &f) in gv.iter_mut().zip(s).zip(f0.iter()) {
                        // f = 0 + S·F0 of the kernel with ρd = 0 (the same bits).
                        *o = s * f;
                    }
                    gv.iter().all(|v| v.is_finite())
                })
                .collect(),
        )
    }
}

/// `template` with ρd = 0, no coherent term, `index`, and lobe `which` at unit weight and
/// roughness `m` (the other lobes at weight 0): one column of the screen's linear solve.
fn unit_lobe(template: &ModelParams, which: usize, m: f64, index: Index) -> ModelParams {
    let mut q = *template;
    q.rho_d = 0.0;
    q.index = index;
    q.coherent = None;
    for j in 0..3 {
        if let Some(l) = q.lobe_at_mut(j) {
            l.rho_s = if j == which { 1.0 } else { 0.0 };
            if j == which {
                l.m = m;
            }
        }
    }
    q
}

/// Element `i` (≥ 1) of the van der Corput sequence in `base` (one axis of Halton's).
fn halton(mut i: u64, base: u64) -> f64 {
    let mut f = 1.0;
    let mut r = 0.0;
    while i > 0 {
        f /= base as f64;
        r += f * (i % base) as f64;
        i /= base;
    }
    r
}

/// Unknowns of the linear solve: ρd and up to three lobe weights.
const N_LIN: usize = 4;

/// The linearised objective in the weights ρd, ρs, ρs2, ρs3: Σ cᵢ² (Σⱼ xⱼ Aⱼᵢ + offᵢ − yᵢ)²,
/// with cᵢ = wᵢ / yᵢ in log space (the first-order term of ln f − ln y, times the weight)
/// and cᵢ = wᵢ in linear space; parameters held by the user enter the offset.
struct Linear {
    y: Vec<f64>,
    /// ln y (log space) or y: the fit's targets.
    t: Vec<f64>,
    log: bool,
    c2: Vec<f64>,
    w: Option<Vec<f64>>,
    /// Limits of ρd, ρs, ρs2, ρs3 (the user's holds).
    limits: [Limit; N_LIN],
    /// Their bounds: the defaults ([`crate::default_bounds`]) with the user's in place.
    bounds: [(f64, f64); N_LIN],
    /// cᵢ²/π (ρd's column times cᵢ²).
    c2_pi: Vec<f64>,
    /// ρd's sums when nothing is held.
    rho_d: RhoDSums,
}

/// The sums of the normal equations that involve only ρd's column 1/π and the data, when no
/// weight is held: Σ cᵢ²/π², Σ cᵢ² yᵢ/π and Σ cᵢ² yᵢ².
struct RhoDSums {
    gram: f64,
    h: f64,
    bb: f64,
}

impl Linear {
    fn new(segments: &[Prepared], weights: Option<&[f64]>, cfg: &FitConfig) -> Self {
        let y: Vec<f64> = segments.iter().flat_map(|s| s.y.iter().copied()).collect();
        let log = cfg.scale == ResidualScale::Log;
        let c2: Vec<f64> = y
            .iter()
            .enumerate()
            .map(|(i, &yi)| {
                let w = weights.map_or(1.0, |w| w[i]);
                let c = if log { w / yi } else { w };
                c * c
            })
            .collect();
        let t = segments
            .iter()
            .flat_map(|s| s.target.iter().copied())
            .collect();
        let l = &cfg.limits;
        let inv_pi = core::f64::consts::FRAC_1_PI;
        let c2_pi: Vec<f64> = c2.iter().map(|&c| inv_pi * c).collect();
        let mut rho_d = RhoDSums {
            gram: 0.0,
            h: 0.0,
            bb: 0.0,
        };
        for ((&cp, &c), &yi) in c2_pi.iter().zip(&c2).zip(&y) {
            rho_d.gram += cp * inv_pi;
            rho_d.h += cp * yi;
            rho_d.bb += c * yi * yi;
        }
        Self {
            c2_pi,
            rho_d,
            y,
            t,
            log,
            c2,
            w: weights.map(<[f64]>::to_vec),
            limits: [l.rho_d, l.rho_s, l.rho_s2, l.rho_s3],
            bounds: ["rho_d", "rho_s", "rho_s2", "rho_s3"]
                .map(|n| l.bounds(n).unwrap_or((0.0, f64::INFINITY))),
        }
    }

    /// Non-negative least squares for (ρd, ρs[, ρs2[, ρs3]]) with the unit-weight lobes `g`
    /// (one to three): every subset of the free weights solved by its normal equations,
    /// the best whose solution is positive kept (with ≤ 4 unknowns this enumeration is the
    /// exact NNLS). The lobes must keep a positive weight (a start without its lobe is no
    /// start). Returns the linearised SSE and (ρd, ρs, ρs2, ρs3).
    #[allow(clippy::needless_range_loop)] // a 4 × 4 system: indices read best
    fn solve(&self, g: &[&[f64]]) -> Option<(f64, [f64; N_LIN])> {
        let inv_pi = core::f64::consts::FRAC_1_PI;
        let n = self.y.len();
        let present: [bool; N_LIN] = core::array::from_fn(|j| j == 0 || j <= g.len());
        let fixed: [Option<f64>; N_LIN] =
            core::array::from_fn(|j| self.limits[j].fixed.filter(|_| present[j]));
        let col = |j: usize, i: usize| match j {
            0 => inv_pi,
            _ => g.get(j - 1).map_or(0.0, |g| g[i]),
        };
        let (free_at, n_free) = indices_where(N_LIN, |j| present[j] && fixed[j].is_none());
        let free = &free_at[..n_free];
        let mut gram = [[0.0; N_LIN]; N_LIN];
        let mut h = [0.0; N_LIN];
        let mut bb = 0.0;
        if fixed.iter().all(Option::is_none) {
            // Nothing held: ρd's sums are the same for every candidate (`RhoDSums`), the
            // lobes' accumulated in the order of the general loop below (the same bits).
            (gram[0][0], h[0], bb) = (self.rho_d.gram, self.rho_d.h, self.rho_d.bb);
            if let [g1] = g {
                let (mut g01, mut g11, mut h1) = (0.0, 0.0, 0.0);
                for (((&gi, &c2), &cp), &y) in g1.iter().zip(&self.c2).zip(&self.c2_pi).zip(&self.y)
                {
                    g01 += cp * gi;
                    let ca = gi * c2;
                    h1 += ca * y;
                    g11 += ca * gi;
                }
                (gram[0][1], gram[1][1], h[1]) = (g01, g11, h1);
            } else {
                for i in 0..n {
                    let (c2, cp, y) = (self.c2[i], self.c2_pi[i], self.y[i]);
                    for (a, ga) in g.iter().enumerate() {
                        gram[0][a + 1] += cp * ga[i];
                        let ca = ga[i] * c2;
                        h[a + 1] += ca * y;
                        for (b, gb) in g.iter().enumerate().skip(a) {
                            gram[a + 1][b + 1] += ca * gb[i];
                        }
                    }
                }
            }
        } else {
            for i in 0..n {
                let mut b = self.y[i];
                for j in 0..N_LIN {
                    if let (true, Some(v)) = (present[j], fixed[j]) {
                        b -= v * col(j, i);
                    }
                }
                let c2 = self.c2[i];
                bb += c2 * b * b;
                for (a, &ja) in free.iter().enumerate() {
                    let ca = col(ja, i) * c2;
                    h[a] += ca * b;
                    for (bi, &jb) in free.iter().enumerate().skip(a) {
                        gram[a][bi] += ca * col(jb, i);
                    }
                }
            }
        }
        for a in 0..free.len() {
            for b in 0..a {
                gram[a][b] = gram[b][a];
            }
        }
        let k = free.len();
        let held = || -> [f64; N_LIN] { core::array::from_fn(|j| fixed[j].unwrap_or(0.0)) };
        let mut best: Option<(f64, [f64; N_LIN])> = None;
        for mask in 1u32..(1 << k) {
            let (sel_at, n_sel) = indices_where(k, |a| mask & (1 << a) != 0);
            let sel = &sel_at[..n_sel];
            // The lobes stay in.
            if free
                .iter()
                .enumerate()
                .any(|(a, &j)| j > 0 && mask & (1 << a) == 0)
            {
                continue;
            }
            let Some(x) = solve_small(&gram, &h, sel) else {
                continue;
            };
            let x = &x[..n_sel];
            if x.iter().any(|&v| v.is_nan() || v <= 0.0) {
                continue;
            }
            let sse = bb - sel.iter().zip(x).map(|(&a, v)| v * h[a]).sum::<f64>();
            if best.as_ref().is_none_or(|(s, _)| sse < *s) {
                let mut out = held();
                for (&a, v) in sel.iter().zip(x) {
                    out[free[a]] = *v;
                }
                best = Some((sse, out));
            }
        }
        if k == 0 {
            best = Some((bb, held()));
        }
        best
    }

    /// Writes the weights into `q`, kept inside their bounds; returns them.
    fn apply(&self, q: &mut ModelParams, x: &[f64; N_LIN]) -> [f64; N_LIN] {
        let clamp = |v: f64, (lo, hi): (f64, f64)| v.clamp(lo, hi.max(lo));
        q.rho_d = clamp(x[0], self.bounds[0]);
        let mut out = [q.rho_d, 0.0, 0.0, 0.0];
        for j in 0..3 {
            if let Some(l) = q.lobe_at_mut(j) {
                l.rho_s = clamp(x[j + 1], self.bounds[j + 1]);
                out[j + 1] = l.rho_s;
            }
        }
        out
    }

    /// The fit's objective Σ (wᵢ rᵢ)² of the weights `x` on the unit lobes `g`
    /// (f = ρd/π + Σⱼ ρsⱼ gⱼ: no model evaluation).
    fn objective_from(&self, x: &[f64; N_LIN], g: &[&[f64]]) -> Option<f64> {
        let d = x[0] * core::f64::consts::FRAC_1_PI;
        let mut sse = 0.0;
        // One lobe, log space (the screen's usual case): the loop below without its
        // per-point lookups, the same arithmetic (a weight of 1 squares r exactly).
        if let ([g0], true) = (g, self.log) {
            let x1 = x[1];
            let r_of = |gi: f64, ti: f64| elementary::ln((d + x1 * gi).max(LOG_FLOOR)) - ti;
            match &self.w {
                Some(w) => {
                    for ((&gi, &ti), &wi) in g0.iter().zip(&self.t).zip(w) {
                        let wr = wi * r_of(gi, ti);
                        sse += wr * wr;
                    }
                }
                None => {
                    for (&gi, &ti) in g0.iter().zip(&self.t) {
                        let r = r_of(gi, ti);
                        sse += r * r;
                    }
                }
            }
            return sse.is_finite().then_some(sse);
        }
        for i in 0..self.t.len() {
            let mut f = d + x[1] * g[0][i];
            for (j, gj) in g.iter().enumerate().skip(1) {
                f += x[j + 1] * gj[i];
            }
            let r = if self.log {
                elementary::ln(f.max(LOG_FLOOR)) - self.t[i]
            } else {
                f - self.t[i]
            };
            let w = self.w.as_ref().map_or(1.0, |w| w[i]);
            sse += (w * r) * (w * r);
        }
        sse.is_finite().then_some(sse)
    }
}

/// The indices of `0..n` (n ≤ [`N_LIN`]) that `keep` accepts, in order, in a fixed array
/// (no allocation per candidate of the screen), and how many there are.
fn indices_where(n: usize, keep: impl Fn(usize) -> bool) -> ([usize; N_LIN], usize) {
    let mut at = [0usize; N_LIN];
    let mut len = 0;
    for j in (0..n).filter(|&j| keep(j)) {
        at[len] = j;
        len += 1;
    }
    (at, len)
}

/// Solves the normal equations of the selected unknowns (Gaussian elimination with partial
/// pivoting on at most 4 × 4); `None` if singular. The solution is in the first
/// `sel.len()` entries.
#[allow(clippy::needless_range_loop)] // a 4 × 4 system: indices read best
fn solve_small(
    gram: &[[f64; N_LIN]; N_LIN],
    h: &[f64; N_LIN],
    sel: &[usize],
) -> Option<[f64; N_LIN]> {
    let k = sel.len();
    let mut a = [[0.0; N_LIN + 1]; N_LIN];
    for (r, &i) in sel.iter().enumerate() {
        for (c, &j) in sel.iter().enumerate() {
            a[r][c] = gram[i][j];
        }
        a[r][k] = h[i];
    }
    let scale = (0..k).map(|r| a[r][r].abs()).fold(0.0, f64::max);
    for col in 0..k {
        let piv = (col..k).max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))?;
        if a[piv][col].is_nan() || a[piv][col].abs() <= 1e-14 * scale {
            return None;
        }
        a.swap(col, piv);
        for r in 0..k {
            if r != col {
                let f = a[r][col] / a[col][col];
                for c in col..=k {
                    a[r][c] -= f * a[col][c];
                }
            }
        }
    }
    let mut x = [0.0; N_LIN];
    for r in 0..k {
        x[r] = a[r][k] / a[r][r];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lobe(distribution: specula_brdf::Distribution, rho_s: f64, m: f64) -> specula_brdf::Lobe {
        specula_brdf::Lobe {
            rho_s,
            distribution,
            m,
        }
    }

    /// The screen's values from the two factors (one scan per m, one per index) are those
    /// of one model scan per (m, index) pair, bit for bit, and which pairs are usable; over
    /// two segments (a joint fit's s and p curves at two wavelengths), a real, a complex and
    /// a tabulated index, both normalizations and both distributions of the paper. A model
    /// that does not factor is screened pair by pair.
    #[test]
    fn the_factored_screen_is_the_pairwise_screen() {
        use specula_brdf::{Distribution, Normalization, Polarization, Shadowing};
        let theta_r: Vec<f64> = (-16..=16)
            .map(|i| 5.0 * f64::from(i))
            .filter(|&t| t != -30.0)
            .collect();
        let curve = |pol, lambda_nm| {
            let id = crate::CurveId {
                sample: "3#".into(),
                polarization: pol,
                lambda_nm,
                theta_i_deg: 30.0,
            };
            let brdf = theta_r
                .iter()
                .map(|t| 0.1 + (-(t - 30.0) * (t - 30.0) / 50.0).exp())
                .collect();
            crate::CurveData::new(id, theta_r.clone(), brdf, vec![]).unwrap()
        };
        let curves = [
            curve(Polarization::S, 1550.0),
            curve(Polarization::P, 2100.0),
        ];
        let cfg = FitConfig::default();
        let mut checked = 0;
        for (d, norm, index) in [
            (
                Distribution::Beckmann,
                Normalization::Paper,
                Index::Real(1.6),
            ),
            (
                Distribution::PaperExponential,
                Normalization::Microfacet,
                Index::Complex { n: 1.5, k: 12.0 },
            ),
            (
                Distribution::Beckmann,
                Normalization::Microfacet,
                Index::AluminiumRakic,
            ),
        ] {
            let template = ModelParams {
                rho_d: 0.05,
                lobe: lobe(d, 0.5, 0.3),
                lobe2: None,
                lobe3: None,
                index,
                shadowing: Shadowing::VCavity,
                normalization: norm,
                coherent: None,
            };
            let segs: Vec<Prepared> = curves
                .iter()
                .map(|c| crate::fitting::prepare(c, &template, &cfg).unwrap())
                .collect();
            let grid = Grid::new(&template, &cfg.limits, &segs);
            let mut factors = LobeFactors::new(&template, &grid.m, &segs, grid.n_points).unwrap();
            let mut g = vec![vec![0.0; grid.n_points]; grid.m[0].len()];
            for &idx in &grid.indices {
                let ok = factors.values(&template, idx, &segs, &mut g).unwrap();
                for (j, &m) in grid.m[0].iter().enumerate() {
                    let mut pair = vec![0.0; grid.n_points];
                    let pair_ok = Grid::lobe_values(&template, 0, m, idx, &segs, &mut pair);
                    assert_eq!(ok[j], pair_ok, "{template:?} {idx:?} m {m}");
                    if pair_ok {
                        assert_eq!(g[j], pair, "{template:?} {idx:?} m {m}");
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked >= 100, "{checked}");
        // Two lobes: screened pair by pair.
        let mut two = ModelParams {
            rho_d: 0.05,
            lobe: lobe(Distribution::Beckmann, 0.5, 0.3),
            lobe2: Some(lobe(Distribution::Beckmann, 0.2, 0.6)),
            lobe3: None,
            index: Index::Real(1.6),
            shadowing: Shadowing::VCavity,
            normalization: Normalization::Paper,
            coherent: None,
        };
        let segs = [crate::fitting::prepare(&curves[0], &two, &cfg).unwrap()];
        let grid = Grid::new(&two, &cfg.limits, &segs);
        assert!(LobeFactors::new(&two, &grid.m, &segs, grid.n_points).is_none());
        two.lobe2 = None;
        let grid = Grid::new(&two, &cfg.limits, &segs);
        assert!(LobeFactors::new(&two, &grid.m, &segs, grid.n_points).is_some());
    }

    #[test]
    fn nested_optima_are_placed_in_every_slot_they_fit() {
        use specula_brdf::Distribution::{Beckmann, Ggx, PaperExponential};
        let limits = ParamLimits::default();
        // A single Beckmann lobe inside beckmann+beckmann: as lobe 1 (lobe 2 twice as broad,
        // at 0 and at 5 % of its weight), then as lobe 2 (lobe 1 half as broad).
        let pair = ModelSpec::named("beckmann+beckmann").unwrap().template();
        let mut single = ModelSpec::named("beckmann").unwrap().template();
        single.lobe = lobe(Beckmann, 0.4, 0.1);
        let e = embed(&pair, &single, &limits);
        let got: Vec<(bool, [f64; 4], &str)> = e
            .iter()
            .map(|(exact, s, pins)| {
                let l2 = s.lobe2.unwrap();
                (
                    *exact,
                    [s.lobe.rho_s, s.lobe.m, l2.rho_s, l2.m],
                    pins.first().map_or("", |p| p.0),
                )
            })
            .collect();
        assert_eq!(
            got,
            [
                (true, [0.4, 0.1, 0.0, 0.2], "rho_s2"),
                (false, [0.4, 0.1, 0.05 * 0.4, 0.2], ""),
                (true, [0.0, 0.05, 0.4, 0.1], "rho_s"),
                (false, [0.05 * 0.4, 0.05, 0.4, 0.1], ""),
            ]
        );
        // The pair beckmann+ggx inside beckmann+ggx+paper-exp fits one way only: lobes 1
        // and 2, the third twice as broad as the second.
        let triple = ModelSpec::named("beckmann+ggx+paper-exp")
            .unwrap()
            .template();
        let mut q = ModelSpec::named("beckmann+ggx").unwrap().template();
        q.lobe = lobe(Beckmann, 0.5, 0.04);
        q.lobe2 = Some(lobe(Ggx, 0.3, 0.3));
        let e = embed(&triple, &q, &limits);
        assert_eq!(e.len(), 2);
        assert_eq!(e[0].2, [("rho_s3", 0.0)]);
        assert_eq!(e[0].1.lobe3, Some(lobe(PaperExponential, 0.0, 0.6)));
        assert_eq!(e[1].1.lobe3.map(|l| l.rho_s), Some(0.3 * 0.05));
        assert_eq!((e[1].1.lobe, e[1].1.lobe2), (q.lobe, q.lobe2));
        // The triple's nested models: its three pairs, each once, with the limits of the
        // lobes they keep.
        let spec = ModelSpec::named("ggx+ggx+beckmann").unwrap();
        let limits = ParamLimits {
            m3: Limit {
                max: Some(0.5),
                ..Limit::default()
            },
            ..ParamLimits::default()
        };
        let nested = nested_models(&spec, &limits);
        let names: Vec<&str> = nested.iter().map(|(n, ..)| n.as_str()).collect();
        assert_eq!(names, ["mix(ggx+ggx)", "mix(ggx+beckmann)"]);
        assert_eq!(nested[1].2.m2.max, Some(0.5));
        assert_eq!(nested[0].2.m2.max, None);
    }

    #[test]
    fn halton_is_van_der_corput() {
        // Base 2: 1/2, 1/4, 3/4, 1/8; base 3: 1/3, 2/3, 1/9.
        let b2: Vec<f64> = (1..=4).map(|i| halton(i, 2)).collect();
        assert_eq!(b2, [0.5, 0.25, 0.75, 0.125]);
        let b3: Vec<f64> = (1..=3).map(|i| halton(i, 3)).collect();
        assert!((b3[0] - 1.0 / 3.0).abs() < 1e-15 && (b3[2] - 1.0 / 9.0).abs() < 1e-15);
    }

    #[test]
    fn small_normal_equations_by_hand() {
        // [[2, 1], [1, 3]] x = [3, 5] → x = (4/5, 7/5).
        let g = [
            [2.0, 1.0, 0.0, 0.0],
            [1.0, 3.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0; 4],
        ];
        let x = solve_small(&g, &[3.0, 5.0, 0.0, 0.0], &[0, 1]).unwrap();
        assert!((x[0] - 0.8).abs() < 1e-15 && (x[1] - 1.4).abs() < 1e-15);
        assert!(
            solve_small(
                &[
                    [1.0, 1.0, 0.0, 0.0],
                    [1.0, 1.0, 0.0, 0.0],
                    [0.0; 4],
                    [0.0; 4]
                ],
                &[1.0, 1.0, 0.0, 0.0],
                &[0, 1]
            )
            .is_none()
        );
    }
}
