//! A plan's size, extent and duration in closed form, and its points as a
//! lazy iterator that starts at any `seq`.
//!
//! Nothing here expands the plan: the point count, each axis's range and the
//! duration estimate cost O(values of each axis) — never O(points) — and
//! [`PlanIter`] holds one θr list (at most [`crate::MAX_ANGLES`] × 2 angles)
//! whatever the plan's size. `tests/plan.rs` checks every function against a
//! plain nested-loop expansion of small plans, and against random ones.

use crate::Polarization;
use crate::plan::{
    Dim, PlanPoint, ScanPlan, Setting, Steps, ThetaRGrid, Timing, great_circle_direction,
};

/// The θr key the grid de-duplicates on (a micro-degree).
pub(crate) fn key(v: f64) -> i64 {
    (v * 1e6).round() as i64
}

/// The smallest `i` in `0..=n` with `pred(i)` (n when none), for a
/// predicate that is false then true along `i` (the grid values are
/// monotone in their index in floating point too: `a + s·i` with `s > 0`).
/// `guess` is where the answer should be; it is verified, so a wrong guess
/// costs a binary search, never a wrong answer.
fn first_true(n: u64, guess: f64, pred: impl Fn(u64) -> bool) -> u64 {
    let holds = |i: u64| i >= n || pred(i);
    let g = if guess.is_finite() {
        guess.clamp(0.0, n as f64) as u64
    } else {
        0
    };
    for i in g.saturating_sub(2)..=(g + 2).min(n) {
        if holds(i) && (i == 0 || !holds(i - 1)) {
            return i;
        }
    }
    let (mut lo, mut hi) = (0u64, n);
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if holds(mid) {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    lo
}

impl Steps {
    /// How many values, without listing them (what [`Steps::values`]
    /// returns the length of).
    pub fn len(&self) -> u64 {
        match self {
            Steps::List(v) => v.len() as u64,
            Steps::Range { start, stop, step } => {
                let n = ((stop - start) / step + 1e-9).floor();
                if !(n.is_finite() && n >= 0.0) {
                    return 0;
                }
                // Beyond 2^53 the index is not exact; validation refuses
                // such ranges long before.
                (n.min(9.0e15) as u64).saturating_add(1)
            }
        }
    }

    /// True when there are no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Value `i` (`i < len()`), as [`Steps::values`] computes it.
    pub fn value_at(&self, i: u64) -> f64 {
        match self {
            Steps::List(v) => v[i as usize],
            Steps::Range { start, step, .. } => start + step * i as f64,
        }
    }

    /// The values in order, one at a time.
    pub fn iter(&self) -> impl Iterator<Item = f64> + '_ {
        (0..self.len()).map(|i| self.value_at(i))
    }
}

/// A grid's value at an index.
type Value<'a> = &'a dyn Fn(u64) -> f64;

/// The θr angles for one θi, described without listing them: how many, the
/// first and the last (they ascend).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThetaRRun {
    pub len: u64,
    pub first: f64,
    pub last: f64,
}

impl ThetaRGrid {
    fn coarse(&self) -> Steps {
        Steps::Range {
            start: self.min_deg,
            stop: self.max_deg,
            step: self.coarse_step_deg,
        }
    }

    /// The number of fine steps, as [`ThetaRGrid::values`] counts them.
    pub(crate) fn n_fine(&self) -> u64 {
        let n = ((2.0 * self.fine_half_width_deg) / self.fine_step_deg + 1e-9).floor();
        if n.is_finite() && n >= 0.0 {
            n.min(9.0e15) as u64 + 1
        } else {
            0
        }
    }

    /// [`ThetaRGrid::values`]`(theta_i_deg)` without listing them: its
    /// length, first and last angle (`None` when it is empty). Exact for
    /// a valid grid (steps ≥ [`crate::MIN_STEP_DEG`]), in O(1): the coarse
    /// angles kept are a prefix and a suffix of the coarse grid, the fine
    /// ones a contiguous run, and the de-duplication can only join a
    /// coarse angle with a fine one where they meet.
    pub fn run(&self, theta_i_deg: f64) -> Option<ThetaRRun> {
        let lo = theta_i_deg - self.fine_half_width_deg;
        let hi = theta_i_deg + self.fine_half_width_deg;
        let coarse = self.coarse();
        let n_c = coarse.len();
        let cv = |i: u64| coarse.value_at(i);
        let cguess = |x: f64| (x - self.min_deg) / self.coarse_step_deg;
        // Coarse angles kept: [0, a) below the window and [b, n_c) above it.
        let a = first_true(n_c, cguess(lo), |i| cv(i) >= lo - 1e-9);
        let b = first_true(n_c, cguess(hi), |i| cv(i) > hi + 1e-9).max(a);
        // Fine angles kept: [c, d), those within [min, max].
        let n_f = self.n_fine();
        let fv = |i: u64| lo + self.fine_step_deg * i as f64;
        let fguess = |x: f64| (x - lo) / self.fine_step_deg;
        let c = first_true(n_f, fguess(self.min_deg), |i| fv(i) >= self.min_deg - 1e-9);
        let d = first_true(n_f, fguess(self.max_deg), |i| fv(i) > self.max_deg + 1e-9).max(c);
        // The angles next to the seams (where a coarse and a fine angle may
        // fall on one key): each run's first and last three.
        let mut seam = [0f64; 18];
        let mut n_seam = 0;
        for (from, to, v) in [(0, a, &cv as Value<'_>), (c, d, &fv), (b, n_c, &cv)] {
            let head_end = to.min(from + 3);
            for i in (from..head_end).chain(to.saturating_sub(3).max(head_end)..to) {
                seam[n_seam] = v(i);
                n_seam += 1;
            }
        }
        let total = a + (d - c) + (n_c - b);
        if total == 0 {
            return None;
        }
        let seam = &mut seam[..n_seam];
        seam.sort_unstable_by(f64::total_cmp);
        let mut joined = 0;
        let mut kept: Option<f64> = None;
        for s in seam.iter() {
            match kept {
                Some(k) if key(k) == key(*s) => joined += 1,
                _ => kept = Some(*s),
            }
        }
        // The first angle is the smallest (a de-duplication keeps the first
        // of equal keys); the last is the largest unless it was joined to a
        // smaller one, which the seam list shows (it holds every angle that
        // can be joined).
        let mut first = f64::INFINITY;
        let mut last = f64::NEG_INFINITY;
        let runs: [(u64, u64, Value<'_>); 3] = [(0, a, &cv), (c, d, &fv), (b, n_c, &cv)];
        for (from, to, v) in runs {
            if to > from {
                first = first.min(v(from));
                last = last.max(v(to - 1));
            }
        }
        if let Some(k) = kept {
            if key(k) == key(last) {
                last = k;
            }
        }
        Some(ThetaRRun {
            len: total - joined,
            first,
            last,
        })
    }
}

/// A plan's θi values that have θr angles (the others contribute no
/// point), each with its θr run.
pub(crate) fn theta_i_runs(plan: &ScanPlan) -> Vec<(f64, ThetaRRun)> {
    plan.theta_i_deg
        .iter()
        .filter_map(|t| plan.theta_r_run(t).map(|r| (t, r)))
        .collect()
}

/// The sizes of the loop levels, with the θi level counted over the θi
/// values that have points and θr's size per θi.
struct Shape {
    order: Vec<Dim>,
    /// Per level, its size (θr: 0, it varies).
    sizes: Vec<u64>,
    runs: Vec<(f64, ThetaRRun)>,
    /// Σ over θi of the θr count.
    sum_r: u64,
    repeats: u64,
}

impl Shape {
    fn new(plan: &ScanPlan) -> Shape {
        let runs = theta_i_runs(plan);
        let sum_r = runs.iter().fold(0u64, |s, r| s.saturating_add(r.1.len));
        let order = plan.loop_order();
        let offsets = plan.phi_r_offsets().len();
        let sizes = order
            .iter()
            .map(|d| match d {
                Dim::Wavelength => plan.wavelengths_nm.len(),
                Dim::ThetaI => runs.len() as u64,
                Dim::PhiI => plan.phi_i_deg.len(),
                Dim::Polarization => plan.polarizations.len() as u64,
                Dim::ThetaR => 0,
                Dim::PhiR => offsets,
            })
            .collect();
        Shape {
            order,
            sizes,
            runs,
            sum_r,
            repeats: u64::from(plan.repeats),
        }
    }

    fn level(&self, d: Dim) -> usize {
        self.order.iter().position(|x| *x == d).unwrap_or(0)
    }

    /// Points below one value of level `k` (levels after it and repeats),
    /// with θi's value `ti` when θi is at `k` or above. Saturates.
    fn block(&self, k: Option<usize>, ti: Option<usize>) -> u64 {
        let from = k.map_or(0, |k| k + 1);
        let li = self.level(Dim::ThetaI);
        let mut n = self.repeats;
        for j in from..self.order.len() {
            let f = match self.order[j] {
                Dim::ThetaI => self.sum_r,
                // Counted with θi when θi is below `k` too.
                Dim::ThetaR if li >= from => 1,
                Dim::ThetaR => ti.map_or(0, |t| self.runs[t].1.len),
                _ => self.sizes[j],
            };
            n = n.saturating_mul(f);
        }
        n
    }

    /// How many combinations of the levels before `k` there are (once θr
    /// is among them, each (θi, θr) pair counts). Saturates.
    fn outer(&self, k: usize) -> u64 {
        let lr = self.level(Dim::ThetaR);
        let mut n = 1u64;
        for j in 0..k {
            let f = match self.order[j] {
                Dim::ThetaI if lr < k => self.sum_r,
                Dim::ThetaI => self.runs.len() as u64,
                Dim::ThetaR => 1,
                _ => self.sizes[j],
            };
            n = n.saturating_mul(f);
        }
        n
    }
}

/// The number of points of a plan, in closed form (saturating at u64::MAX).
pub(crate) fn count(plan: &ScanPlan) -> u64 {
    let shape = Shape::new(plan);
    if shape.order.len() != LEVELS {
        return 0;
    }
    shape.block(None, None)
}

/// The loop levels of a valid plan ([`ScanPlan::loop_order`]).
const LEVELS: usize = 6;

/// The duration of every point (moves, changes, reads, per-point cost)
/// from the references' end on, in closed form: each axis, λ and the
/// analyzer move independently, so the run loop's time is, per quantity,
/// the changes along its own sequence of values, and that sequence is one
/// list repeated once per combination of the slower loops.
pub(crate) fn points_duration_s(plan: &ScanPlan, timing: &Timing, start: Setting) -> f64 {
    let shape = Shape::new(plan);
    let n = shape.block(None, None);
    if n == 0 || shape.order.len() != LEVELS {
        return 0.0;
    }
    // A move of axis `i` (θi, φi, θr, φr = 0..3) at its own speed.
    let axis_i = |i: usize, a: f64, b: f64| {
        if a == b {
            0.0
        } else {
            (b - a).abs() / timing.axis_speed(i) + timing.settle_s
        }
    };
    let move_theta_i = |a: f64, b: f64| axis_i(0, a, b);
    let move_phi_i = |a: f64, b: f64| axis_i(1, a, b);
    let move_theta_r = |a: f64, b: f64| axis_i(2, a, b);
    let move_phi_r = |a: f64, b: f64| axis_i(3, a, b);
    let lambda = |a: f64, b: f64| {
        if a == b {
            0.0
        } else {
            timing.wavelength_s(Some(a), b)
        }
    };
    let analyzer = |a: Polarization, b: Polarization| {
        if a == b {
            0.0
        } else {
            timing.analyzer_change_s
        }
    };
    let mut total = n as f64 * (timing.read_s(plan) + timing.point_overhead_s);
    // A list cycled `c` times (one pass per combination of the slower
    // loops, the last value back to the first in between).
    fn cycled<T: Copy>(values: &[T], c: u64, cost: &dyn Fn(T, T) -> f64) -> f64 {
        let (Some(&v0), Some(&vl)) = (values.first(), values.last()) else {
            return 0.0;
        };
        let inner: f64 = values.windows(2).map(|w| cost(w[0], w[1])).sum();
        let c = c as f64;
        c * inner + (c - 1.0).max(0.0) * cost(vl, v0)
    }
    let great_circle = plan.great_circle();
    for (k, d) in shape.order.iter().enumerate() {
        let c = shape.outer(k);
        match d {
            Dim::ThetaR | Dim::PhiR if great_circle => {
                total += great_circle_moves(plan, &shape, *d, start, &move_theta_r, &move_phi_r);
            }
            Dim::Wavelength => {
                let v: Vec<f64> = plan.wavelengths_nm.iter().collect();
                total += cycled(&v, c, &lambda)
                    + match start.lambda_nm {
                        Some(a) => lambda(a, v[0]),
                        None => timing.wavelength_s(None, v[0]),
                    };
            }
            Dim::Polarization => {
                let v = &plan.polarizations;
                total += cycled(v, c, &analyzer)
                    + start
                        .polarization
                        .map_or(timing.analyzer_change_s, |a| analyzer(a, v[0]));
            }
            Dim::PhiI => {
                let v: Vec<f64> = plan.phi_i_deg.iter().collect();
                total += cycled(&v, c, &move_phi_i) + move_phi_i(start.axes[1], v[0]);
            }
            Dim::PhiR => {
                // φr = phi_r(φi) + offset, two levels: along the inner one's
                // values, back to its first at each change of a level between
                // them, and across a step (or the wrap) of the outer one.
                // Level j's value changes outer(j + 1) − outer(j) times.
                let r: Vec<f64> = plan.phi_i_deg.iter().map(phi_r).collect();
                let d: Vec<f64> = plan.phi_r_offsets().iter().collect();
                let (lr, ld) = (shape.level(Dim::PhiI), k);
                let (lo, outer_v, li, inner_v) = if lr < ld {
                    (lr, &r, ld, &d)
                } else {
                    (ld, &d, lr, &r)
                };
                let (o0, ol) = (outer_v[0], outer_v[outer_v.len() - 1]);
                let (i0, il) = (inner_v[0], inner_v[inner_v.len() - 1]);
                let along: f64 = inner_v.windows(2).map(|w| move_phi_r(w[0], w[1])).sum();
                let across: f64 = outer_v
                    .windows(2)
                    .map(|w| move_phi_r(w[0] + il, w[1] + i0))
                    .sum();
                let n_at = |j: usize| shape.outer(j) as f64;
                total += move_phi_r(start.axes[3], o0 + i0)
                    + n_at(li) * along
                    + (n_at(li) - n_at(lo + 1)) * move_phi_r(il, i0)
                    + n_at(lo) * across
                    + (n_at(lo) - 1.0) * move_phi_r(ol + il, o0 + i0);
            }
            Dim::ThetaI => {
                let v: Vec<f64> = shape.runs.iter().map(|r| r.0).collect();
                total += cycled(&v, c, &move_theta_i) + move_theta_i(start.axes[0], v[0]);
            }
            Dim::ThetaR => {
                // Levels before θi: A combinations; between θi and θr: B.
                let li = shape.level(Dim::ThetaI);
                let a = shape.outer(li) as f64;
                let b = (li + 1..k).fold(1u64, |n, j| n.saturating_mul(shape.sizes[j])) as f64;
                let runs: Vec<ThetaRRun> = shape.runs.iter().map(|r| r.1).collect();
                let inner: f64 = runs
                    .iter()
                    .map(|r| {
                        (r.last - r.first) / timing.axis_speed(2)
                            + (r.len - 1) as f64 * timing.settle_s
                    })
                    .sum();
                let back: f64 = runs.iter().map(|r| move_theta_r(r.last, r.first)).sum();
                let next: f64 = runs
                    .windows(2)
                    .map(|w| move_theta_r(w[0].last, w[1].first))
                    .sum();
                let (r0, rl) = (runs[0], runs[runs.len() - 1]);
                total += move_theta_r(start.axes[2], r0.first)
                    + a * b * inner
                    + a * (b - 1.0) * back
                    + a * next
                    + (a - 1.0).max(0.0) * move_theta_r(rl.last, r0.first);
            }
        }
    }
    total
}

/// The great circle's θr (`d` = [`Dim::ThetaR`]) or φr (`d` = [`Dim::PhiR`])
/// moves over the run: θr depends on two levels (θi and the offset α), φr on
/// three (φi, θi, α), and θr is not monotone along α (least, θi, at α = 0),
/// so neither is a list cycled nor a sum of two levels' moves.
///
/// Every step of the run loop is one level j stepping (value i → i + 1) with
/// the levels after it going back from their last value to their first;
/// it happens once per combination of the levels before j. The quantity's
/// move at that step depends on j's value (if it depends on j), on the last
/// and first values of its levels after j, and on the values of its levels
/// before j, which are summed over; every other level before j only
/// multiplies. φi enters φr as an added term (φr = φr(φi) + the offset
/// [`great_circle_direction`] gives): a step that leaves φi where it is
/// cancels it, and a step that moves φi alone cancels θi and α, so neither
/// is summed over then. The directions are computed once per (θi, α) pair;
/// the sums cost O(θi values × offsets) and O((θi values + offsets) × φi
/// values), which [`crate::MAX_ARC_DIRECTIONS`] bounds — never the points (λ,
/// the analyzers and the repeats only multiply).
fn great_circle_moves(
    plan: &ScanPlan,
    shape: &Shape,
    d: Dim,
    start: Setting,
    move_theta_r: &dyn Fn(f64, f64) -> f64,
    move_phi_r: &dyn Fn(f64, f64) -> f64,
) -> f64 {
    let offsets: Vec<f64> = plan.phi_r_offsets().iter().collect();
    let phi: Vec<f64> = plan.phi_i_deg.iter().map(phi_r).collect();
    let (lt, la, lp) = (
        shape.level(Dim::ThetaI),
        shape.level(Dim::PhiR),
        shape.level(Dim::PhiI),
    );
    let n_a = offsets.len();
    // (θr, offset from φi + 180°) per (θi, α), θi-major.
    let table: Vec<(f64, f64)> = shape
        .runs
        .iter()
        .flat_map(|r| offsets.iter().map(|&a| great_circle_direction(r.0, a)))
        .collect();
    let at = |idx: &[u64; LEVELS]| table[idx[lt] as usize * n_a + idx[la] as usize];
    let theta_r = |idx: &[u64; LEVELS]| at(idx).0;
    let phi_r_at = |idx: &[u64; LEVELS]| phi[idx[lp] as usize] + at(idx).1;
    let value: &dyn Fn(&[u64; LEVELS]) -> f64;
    let (mut deps, additive, mv, from) = if d == Dim::ThetaR {
        value = &theta_r;
        (vec![lt, la], None, move_theta_r, start.axes[2])
    } else {
        value = &phi_r_at;
        (vec![lp, lt, la], Some(lp), move_phi_r, start.axes[3])
    };
    deps.sort_unstable();
    // Each level's number of values (θr: one per θi on the great circle).
    let n = |j: usize| match shape.order[j] {
        Dim::ThetaR => 1,
        _ => shape.sizes[j],
    };
    let mut total = mv(from, value(&[0; LEVELS]));
    for j in 0..LEVELS {
        let stepping = deps.contains(&j);
        let after: Vec<usize> = deps.iter().copied().filter(|&l| l > j).collect();
        if n(j) < 2 || (!stepping && after.is_empty()) {
            continue;
        }
        // The levels whose change moves the quantity at this step.
        let changing = |l: usize| l == j || after.contains(&l);
        let only_added = deps.iter().all(|&l| !changing(l) || Some(l) == additive);
        // Summed over: the quantity's levels before j, except an added term that stays
        // (it cancels) and, when only the added term moves, the others (they cancel).
        let free: Vec<usize> = deps
            .iter()
            .copied()
            .filter(|&l| l < j && Some(l) != additive && !only_added)
            .collect();
        let times = (0..j)
            .filter(|l| !free.contains(l))
            .fold(1.0, |m, l| m * n(l) as f64);
        let (mut a, mut b) = ([0u64; LEVELS], [0u64; LEVELS]);
        for &l in &after {
            a[l] = n(l) - 1;
        }
        let mut sum = 0.0;
        // Every combination of the free levels (an odometer over them).
        'combos: loop {
            for &l in &free {
                b[l] = a[l];
            }
            if stepping {
                for i in 0..n(j) - 1 {
                    (a[j], b[j]) = (i, i + 1);
                    sum += mv(value(&a), value(&b));
                }
            } else {
                sum += (n(j) - 1) as f64 * mv(value(&a), value(&b));
            }
            let mut k = free.len();
            loop {
                if k == 0 {
                    break 'combos;
                }
                k -= 1;
                let l = free[k];
                a[l] += 1;
                if a[l] < n(l) {
                    break;
                }
                a[l] = 0;
            }
        }
        total += times * sum;
    }
    total
}

/// φr for an incident azimuth: in plane, opposite.
pub(crate) fn phi_r(phi_i: f64) -> f64 {
    (phi_i + 180.0).rem_euclid(360.0)
}

/// Each axis's range over the plan's points, `[min, max]` for (θi, φi, θr,
/// φr), in O(values); `None` when the plan has no point.
pub(crate) fn extent(plan: &ScanPlan) -> Option<[(f64, f64); 4]> {
    let runs = theta_i_runs(plan);
    if runs.is_empty() || plan.phi_i_deg.is_empty() {
        return None;
    }
    let span = |it: &mut dyn Iterator<Item = f64>| {
        it.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        })
    };
    let (r_min, r_max) = span(&mut plan.phi_i_deg.iter().map(phi_r));
    if plan.great_circle() {
        return Some(great_circle_extent(plan, &runs, (r_min, r_max)));
    }
    let (d_min, d_max) = plan.phi_r_offsets().span();
    Some([
        span(&mut runs.iter().map(|r| r.0)),
        span(&mut plan.phi_i_deg.iter()),
        span(&mut runs.iter().flat_map(|r| [r.1.first, r.1.last])),
        (r_min + d_min, r_max + d_max),
    ])
}

/// [`extent`] on the great circle, in O(θi values + offsets): θr =
/// acos(cos α cos θi) grows with |α| and with θi, so its extremes over a θi
/// are at the offsets of least and most |α|; the offset from φi + 180°,
/// atan2(sin α, cos α sin θi), grows with α (|α| < 90°), so its extremes over
/// a θi are at the least and the most α.
fn great_circle_extent(
    plan: &ScanPlan,
    runs: &[(f64, crate::plan::ThetaRRun)],
    (r_min, r_max): (f64, f64),
) -> [(f64, f64); 4] {
    let offsets = plan.phi_r_offsets();
    let by_abs = |a: &f64, b: &f64| a.abs().total_cmp(&b.abs());
    let near = offsets.iter().min_by(by_abs).unwrap_or(0.0);
    let far = offsets.iter().max_by(by_abs).unwrap_or(0.0);
    let (d_min, d_max) = offsets.span();
    let (mut theta_r, mut along) = (
        (f64::INFINITY, f64::NEG_INFINITY),
        (f64::INFINITY, f64::NEG_INFINITY),
    );
    for &(t, _) in runs {
        theta_r.0 = theta_r.0.min(great_circle_direction(t, near).0);
        theta_r.1 = theta_r.1.max(great_circle_direction(t, far).0);
        along.0 = along.0.min(great_circle_direction(t, d_min).1);
        along.1 = along.1.max(great_circle_direction(t, d_max).1);
    }
    let (t_min, t_max) = runs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| {
            (a.min(r.0), b.max(r.0))
        });
    let (p_min, p_max) = plan.phi_i_deg.span();
    [
        (t_min, t_max),
        (p_min, p_max),
        theta_r,
        (r_min + along.0, r_max + along.1),
    ]
}

/// The points of a plan in measurement order from a given `seq` on, one at
/// a time. It holds the θr angles of the current θi and a few indices —
/// never the plan's points — and starts at any `seq` without walking the
/// points before it.
#[derive(Clone, Debug)]
pub struct PlanIter<'a> {
    plan: &'a ScanPlan,
    /// [`ScanPlan::loop_order`].
    order: Vec<Dim>,
    runs: Vec<(f64, ThetaRRun)>,
    /// The detector's azimuth offsets ([`ScanPlan::phi_r_offsets`]).
    offsets: Steps,
    /// On the great circle the offsets are arc angles ([`great_circle_direction`]).
    great_circle: bool,
    /// Per level of `order`, the index into its values (θi: into `runs`).
    idx: [u64; LEVELS],
    repeat: u32,
    /// θr angles of `runs[theta_r_for]`.
    theta_r: Vec<f64>,
    theta_r_for: Option<u64>,
    seq: u64,
    total: u64,
}

impl<'a> PlanIter<'a> {
    /// The iterator positioned at point `seq` (past the end: empty).
    pub(crate) fn new(plan: &'a ScanPlan, seq: u64) -> PlanIter<'a> {
        let shape = Shape::new(plan);
        let total = if shape.order.len() == LEVELS {
            shape.block(None, None)
        } else {
            0
        };
        let mut it = PlanIter {
            plan,
            order: shape.order.clone(),
            runs: Vec::new(),
            offsets: plan.phi_r_offsets(),
            great_circle: plan.great_circle(),
            idx: [0; LEVELS],
            repeat: 0,
            theta_r: Vec::new(),
            theta_r_for: None,
            seq,
            total,
        };
        if seq >= total {
            return it;
        }
        // Mixed-radix decomposition of seq, level by level; only θi's values
        // have blocks of different sizes (their θr counts differ).
        let mut rest = seq;
        let mut ti: Option<usize> = None;
        for k in 0..LEVELS {
            if shape.order[k] == Dim::ThetaI {
                for t in 0..shape.runs.len() {
                    let b = shape.block(Some(k), Some(t));
                    if rest < b {
                        ti = Some(t);
                        it.idx[k] = t as u64;
                        break;
                    }
                    rest -= b;
                }
            } else {
                let b = shape.block(Some(k), ti).max(1);
                it.idx[k] = rest / b;
                rest %= b;
            }
        }
        it.repeat = rest as u32;
        it.runs = shape.runs;
        it.load_theta_r();
        it
    }

    fn level(&self, d: Dim) -> usize {
        self.order.iter().position(|x| *x == d).unwrap_or(0)
    }

    fn load_theta_r(&mut self) {
        let t = self.idx[self.level(Dim::ThetaI)];
        if self.theta_r_for != Some(t) {
            if let Some(&(ti, _)) = self.runs.get(t as usize) {
                self.theta_r = self.plan.theta_r_values(ti);
            }
            self.theta_r_for = Some(t);
        }
    }

    fn len(&self, k: usize) -> u64 {
        match self.order[k] {
            Dim::Wavelength => self.plan.wavelengths_nm.len(),
            Dim::ThetaI => self.runs.len() as u64,
            Dim::PhiI => self.plan.phi_i_deg.len(),
            Dim::Polarization => self.plan.polarizations.len() as u64,
            Dim::ThetaR => self.theta_r.len() as u64,
            Dim::PhiR => self.offsets.len(),
        }
    }

    /// Moves to the next combination of the levels (odometer).
    fn advance(&mut self) {
        self.repeat += 1;
        if self.repeat < self.plan.repeats {
            return;
        }
        self.repeat = 0;
        let mut k = LEVELS - 1;
        loop {
            self.idx[k] += 1;
            if self.idx[k] < self.len(k) || k == 0 {
                break;
            }
            self.idx[k] = 0;
            k -= 1;
        }
        for j in k + 1..LEVELS {
            self.idx[j] = 0;
        }
        self.load_theta_r();
    }

    fn point(&self) -> PlanPoint {
        let mut p = PlanPoint {
            seq: self.seq,
            theta_i_deg: 0.0,
            phi_i_deg: 0.0,
            theta_r_deg: 0.0,
            phi_r_deg: 180.0,
            lambda_nm: 0.0,
            polarization: Polarization::Unpolarized,
            repeat: self.repeat,
        };
        let mut offset = 0.0;
        for (k, d) in self.order.iter().enumerate() {
            let i = self.idx[k];
            match d {
                Dim::Wavelength => p.lambda_nm = self.plan.wavelengths_nm.value_at(i),
                Dim::ThetaI => p.theta_i_deg = self.runs[i as usize].0,
                Dim::PhiI => p.phi_i_deg = self.plan.phi_i_deg.value_at(i),
                Dim::Polarization => p.polarization = self.plan.polarizations[i as usize],
                Dim::ThetaR => p.theta_r_deg = self.theta_r[i as usize],
                Dim::PhiR => offset = self.offsets.value_at(i),
            }
        }
        if self.great_circle {
            let (theta_r, along) = great_circle_direction(p.theta_i_deg, offset);
            (p.theta_r_deg, offset) = (theta_r, along);
        }
        p.phi_r_deg = phi_r(p.phi_i_deg) + offset;
        p
    }
}

impl Iterator for PlanIter<'_> {
    type Item = PlanPoint;

    fn next(&mut self) -> Option<PlanPoint> {
        if self.seq >= self.total {
            return None;
        }
        let p = self.point();
        self.seq += 1;
        if self.seq < self.total {
            self.advance();
        }
        Some(p)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = usize::try_from(self.total.saturating_sub(self.seq)).unwrap_or(usize::MAX);
        (n, Some(n))
    }
}
