//! Batch fits: all cores (with the `parallel` feature, rayon), cancellable, with progress.
//!
//! A batch is a list of independent jobs. [`BatchControl::cancel`] is polled before each
//! job starts: once it is set no new job starts, the jobs already running finish, and the
//! outcome says how many were done. [`BatchControl::progress`] is called after every job
//! with (done, total); the calls are serialized and `done` is strictly increasing, so a
//! progress bar can be driven directly.

use core::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::{AnalysisError, CurveData, CurveFit, FitConfig, JointFit, ModelSpec};

/// A progress callback: (jobs done, jobs in the batch).
pub type ProgressFn<'a> = &'a (dyn Fn(usize, usize) + Sync);

/// Cancellation flag and progress callback of a batch; both optional.
#[derive(Clone, Copy, Default)]
pub struct BatchControl<'a> {
    /// Set it (from any thread) to stop the batch: no job starts after it is seen.
    pub cancel: Option<&'a AtomicBool>,
    /// Called after each job with (done, total), serialized, `done` strictly increasing.
    pub progress: Option<ProgressFn<'a>>,
}

impl core::fmt::Debug for BatchControl<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("BatchControl")
            .field("cancel", &self.cancel)
            .field("progress", &self.progress.is_some())
            .finish()
    }
}

impl<'a> BatchControl<'a> {
    /// No cancellation, no progress.
    pub fn none() -> Self {
        Self::default()
    }
    /// With a cancellation flag.
    #[must_use]
    pub fn with_cancel(mut self, flag: &'a AtomicBool) -> Self {
        self.cancel = Some(flag);
        self
    }
    /// With a progress callback.
    #[must_use]
    pub fn with_progress(mut self, f: ProgressFn<'a>) -> Self {
        self.progress = Some(f);
        self
    }
    fn cancelled(&self) -> bool {
        self.cancel.is_some_and(|c| c.load(Ordering::Relaxed))
    }
}

/// What a batch did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatchOutcome<T> {
    /// One entry per job, in job order: `None` for a job that never started (cancelled).
    pub results: Vec<Option<T>>,
    /// Jobs that ran.
    pub n_done: usize,
    /// Jobs in the batch.
    pub n_total: usize,
    /// The cancellation flag stopped the batch before every job ran.
    pub cancelled: bool,
}

impl<T> BatchOutcome<T> {
    /// The results of the jobs that ran, in job order.
    pub fn done(&self) -> impl Iterator<Item = &T> {
        self.results.iter().flatten()
    }
}

/// Runs `job(i)` for i in 0..n (in parallel with the `parallel` feature).
pub fn run_batch<T, F>(n: usize, control: &BatchControl<'_>, job: F) -> BatchOutcome<T>
where
    T: Send,
    F: Fn(usize) -> T + Sync,
{
    let done = Mutex::new(0usize);
    let one = |i: usize| -> Option<T> {
        if control.cancelled() {
            return None;
        }
        let r = job(i);
        // A poisoned lock only means a progress callback panicked; keep counting.
        let mut d = done
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        *d += 1;
        if let Some(p) = control.progress {
            p(*d, n);
        }
        Some(r)
    };
    #[cfg(feature = "parallel")]
    let results: Vec<Option<T>> = {
        use rayon::prelude::*;
        (0..n).into_par_iter().with_max_len(1).map(one).collect()
    };
    #[cfg(not(feature = "parallel"))]
    let results: Vec<Option<T>> = (0..n).map(one).collect();
    let n_done = results.iter().filter(|r| r.is_some()).count();
    BatchOutcome {
        results,
        n_done,
        n_total: n,
        cancelled: n_done < n,
    }
}

/// Fits `spec` to every curve.
pub fn fit_curves(
    curves: &[CurveData],
    spec: &ModelSpec,
    cfg: &FitConfig,
    control: &BatchControl<'_>,
) -> BatchOutcome<Result<CurveFit, AnalysisError>> {
    run_batch(curves.len(), control, |i| {
        crate::fit_curve(&curves[i], spec, cfg)
    })
}

/// Fits every spec to every curve; job `i` is curve `i / specs.len()`, spec
/// `i % specs.len()`.
pub fn fit_curves_models(
    curves: &[CurveData],
    specs: &[ModelSpec],
    cfg: &FitConfig,
    control: &BatchControl<'_>,
) -> BatchOutcome<Result<CurveFit, AnalysisError>> {
    let k = specs.len().max(1);
    run_batch(curves.len() * specs.len(), control, |i| {
        crate::fit_curve(&curves[i / k], &specs[i % k], cfg)
    })
}

/// Joint fits of groups of curves (e.g. the s + p pairs of [`crate::pair_sp`]).
pub fn fit_joint_groups(
    groups: &[Vec<CurveData>],
    spec: &ModelSpec,
    cfg: &FitConfig,
    control: &BatchControl<'_>,
) -> BatchOutcome<Result<JointFit, AnalysisError>> {
    run_batch(groups.len(), control, |i| {
        crate::fit_joint(&groups[i], spec, cfg)
    })
}
