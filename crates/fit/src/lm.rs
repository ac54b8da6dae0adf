//! The project's own Levenberg–Marquardt core: MINPACK `lmder` on plain
//! column-major slices.
//!
//! A line-by-line port of the MINPACK-1 routines `lmder`, `lmpar`, `qrfac`,
//! `qrsolv` and `enorm` (J. J. Moré, B. S. Garbow, K. E. Hillstrom, *User
//! Guide for MINPACK-1*, Argonne National Laboratory report ANL-80-74, 1980),
//! which implement the algorithm of J. J. Moré, "The Levenberg–Marquardt
//! algorithm: implementation and theory", in G. A. Watson (ed.), *Numerical
//! Analysis*, Lecture Notes in Mathematics 630, Springer, 1978, pp. 105–116.
//!
//! Scaling is MINPACK's `mode = 1` (the diagonal `D` from the Jacobian's column
//! norms, never decreasing); the tolerances, the step-bound updates and the
//! termination tests (`info` 1–8) are MINPACK's. The arithmetic follows the
//! MINPACK code operation for operation (and the `levenberg-marquardt` crate
//! 0.14, itself a MINPACK port, including its extra checks for non-finite
//! quantities) with one exception: the long sums — the dot products and
//! norms over the `m` residuals — are taken in eight interleaved partial sums
//! ([`dot`]) instead of left to right, which shortens their dependent chains
//! eightfold and tightens their error bound. The iterates therefore differ
//! from the crate's in the last digits: `tests/cross_check.rs` compares the
//! two on all 36 NIST fits (sums of squares to 1e-10, parameters to 1e-6),
//! and `tests/nist.rs` certifies them. [`enorm`]'s fast path can round
//! differently from MINPACK's `enorm` beyond that only for vectors with
//! components beyond `√dwarf` or `√giant / n`.
//!
//! Storage is column-major (`a[i + j·m]`, as in Fortran); every buffer is
//! allocated once, in [`Lm::new`], for an `m × n` problem, and nothing is
//! allocated inside the iteration. This is what the project's own core buys
//! over the crate: the crate's nalgebra matrices are reallocated and copied
//! for every Jacobian, QR and trust-region subproblem (see BENCHMARKS.md).

/// The problem seen by the core: residuals and Jacobian at `x`.
pub(crate) trait LmProblem {
    /// Writes the `m` residuals at `x` into `fvec`; `false` stops the
    /// iteration ([`LmStop::User`]).
    fn residuals(&mut self, x: &[f64], fvec: &mut [f64]) -> bool;
    /// Writes the `m × n` Jacobian `∂r_i/∂x_j` at `x` into `fjac`,
    /// column-major (`fjac[i + j·m]`); `false` stops the iteration.
    fn jacobian(&mut self, x: &[f64], fjac: &mut [f64]) -> bool;
    /// For a core built by [`Lm::reduced`]: the Jacobian `J` at `x` as the factors of
    /// a QR factorization `J = Q R` — the upper-triangular `n × n` `R` into `r`
    /// (column-major, `r[i + j·n]`) and `(Qᵀ fvec)₁..ₙ` into `qtf`, `fvec` being the
    /// residuals at `x` ([`crate::reduce`]); `false` stops the iteration.
    fn reduced_jacobian(&mut self, x: &[f64], fvec: &[f64], r: &mut [f64], qtf: &mut [f64])
    -> bool;
}

/// Tolerances and limits, with the meaning of `lmder`'s arguments.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LmConfig {
    /// `ftol`: relative reduction of the sum of squares.
    pub ftol: f64,
    /// `xtol`: relative change of the scaled parameters.
    pub xtol: f64,
    /// `gtol`: cosine of the angle between `r` and the Jacobian columns.
    pub gtol: f64,
    /// `factor`: initial step bound `Δ₀ = factor·‖D x₀‖`.
    pub stepbound: f64,
    /// `maxfev`: residual evaluations (the initial one included).
    pub max_fev: usize,
}

/// Why `lmder` stopped (MINPACK's `info`, plus the non-finite checks).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum LmStop {
    /// The problem returned `false` (`info` < 0 in MINPACK: `iflag` < 0).
    User,
    /// A non-finite norm, step or reduction; where.
    Numerical(&'static str),
    /// The residuals are (numerically) zero.
    ResidualsZero,
    /// `info` = 4: `gnorm ≤ gtol`.
    Orthogonal,
    /// `info` = 1, 2, 3.
    Converged {
        /// The `ftol` test passed.
        ftol: bool,
        /// The `xtol` test passed.
        xtol: bool,
    },
    /// `info` = 6, 7, 8: the named test passes with machine epsilon.
    MachinePrecision(&'static str),
    /// `info` = 5: `nfev ≥ maxfev`.
    MaxEvals,
}

/// Outcome of [`Lm::minimize`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct LmOutcome {
    pub stop: LmStop,
    /// Residual evaluations, the initial one included.
    pub nfev: usize,
    /// Jacobian evaluations (= outer iterations).
    pub njev: usize,
    /// `‖r‖` at the returned `x` (NaN if never finite).
    pub fnorm: f64,
}

/// MINPACK's machine constants (`dpmpar`): ε, the smallest positive normal
/// number and the largest finite one.
const EPSMCH: f64 = f64::EPSILON;
const DWARF: f64 = f64::MIN_POSITIVE;

/// The Euclidean norm with MINPACK `enorm`'s three sums (small,
/// intermediate, large components), so it neither overflows nor underflows;
/// NaN if any component is NaN. Constants `rdwarf = √dwarf`,
/// `rgiant = √giant / n` (MINPACK `enorm`).
///
/// Fast path: the plain sum of squares `s` ([`sum_sq`]). If
/// `1e-280 ≤ s < ∞`, no square overflowed and the components MINPACK would
/// sum separately as small (each square below `dwarf`) change the result by
/// less than `n·1e-28` relative, so `sqrt(s)` is MINPACK's result up to the
/// order of summation. Otherwise (overflow, NaN, or only tiny components)
/// MINPACK's algorithm as written ([`enorm_scaled`]).
pub(crate) fn enorm(v: &[f64]) -> f64 {
    let s = sum_sq(v);
    if s.is_finite() && s >= 1e-280 {
        return s.sqrt();
    }
    let agiant = f64::MAX.sqrt() / v.len() as f64;
    enorm_scaled(v, agiant, DWARF.sqrt())
}

/// MINPACK `enorm`'s general case (large or small components present).
fn enorm_scaled(v: &[f64], agiant: f64, rdwarf: f64) -> f64 {
    let (mut s1, mut s2, mut s3) = (0.0f64, 0.0f64, 0.0f64);
    let (mut x1max, mut x3max) = (0.0f64, 0.0f64);
    for &xi in v {
        let xabs = xi.abs();
        if xabs.is_nan() {
            return xabs;
        }
        if xabs >= agiant || xabs <= rdwarf {
            if xabs > rdwarf {
                // Sum for large components.
                if xabs > x1max {
                    let r = x1max / xabs;
                    s1 = 1.0 + s1 * (r * r);
                    x1max = xabs;
                } else {
                    let r = xabs / x1max;
                    s1 += r * r;
                }
            } else if xabs > x3max {
                // Sum for small components.
                let r = x3max / xabs;
                s3 = 1.0 + s3 * (r * r);
                x3max = xabs;
            } else if xabs != 0.0 {
                let r = xabs / x3max;
                s3 += r * r;
            }
        } else {
            // Sum for intermediate components.
            s2 += xabs * xabs;
        }
    }
    if s1 != 0.0 {
        x1max * (s1 + (s2 / x1max) / x1max).sqrt()
    } else if s2 != 0.0 {
        if s2 >= x3max {
            (s2 * (1.0 + (x3max / s2) * (x3max * s3))).sqrt()
        } else {
            (x3max * ((s2 / x3max) + (x3max * s3))).sqrt()
        }
    } else {
        x3max * s3.sqrt()
    }
}

/// Number of partial sums in [`dot`] and [`sum_sq`].
const LANES: usize = 8;

/// The dot product `a·b` summed in [`LANES`] interleaved partial sums
/// (element `i` into sum `i mod 8`), combined pairwise, then the tail left to
/// right. A sum of `m` terms then has a dependent chain of about `m/8`
/// additions instead of `m` (the chain, not the arithmetic, bounds a
/// left-to-right sum of 100 terms), and its rounding error bound is about
/// `(m/8 + 3)·ε` instead of `m·ε` (Higham, *Accuracy and Stability of
/// Numerical Algorithms*, 2nd ed., 2002, §4.2). This is the one place where
/// the core departs from MINPACK's arithmetic, which sums left to right. The
/// core's short sums (`lmpar`, `qrsolv`: at most `n` terms) go through it too;
/// below eight terms they are all tail, i.e. MINPACK's order.
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    let mut s = [0.0f64; LANES];
    for (x, y) in ca.zip(cb) {
        for k in 0..LANES {
            s[k] += x[k] * y[k];
        }
    }
    let mut t = combine(s);
    for (x, y) in ra.iter().zip(rb) {
        t += x * y;
    }
    t
}

/// `Σ vᵢ²` summed as [`dot`] sums.
#[inline]
fn sum_sq(v: &[f64]) -> f64 {
    dot(v, v)
}

/// The [`LANES`] partial sums added pairwise.
#[inline]
fn combine(s: [f64; LANES]) -> f64 {
    ((s[0] + s[4]) + (s[2] + s[6])) + ((s[1] + s[5]) + (s[3] + s[7]))
}

/// MINPACK `qrfac` with pivoting: Householder QR with column pivoting of the
/// column-major `m × n` matrix `a` (`m ≥ n`), `A P = Q R`; and, as MINPACK
/// `lmder` does right after `qrfac`, `b ← Qᵀ b` (here inside the same loop,
/// with the same operations: the reflection `j` is applied to `b` as to a
/// column of `a`).
///
/// On return the strict upper triangle of `a` holds R's off-diagonal part,
/// the lower trapezoid the Householder vectors `v_j` (scaled so that
/// `v_j[j]` is the `j`-th diagonal of the returned `a`; `Q_j = I − v vᵀ/v_j`),
/// `rdiag` the diagonal of R, `acnorm` the norms of the columns of the input
/// `a`, and `ipvt[j]` the column of `A` in column `j` of `A P`. Column norms
/// are downdated after each reflection and recomputed when cancellation has
/// cost them half their digits (the test of MINPACK `qrfac`; LAPACK Working
/// Note 176 analyses it). Norms and dot products are summed as [`dot`] sums.
/// `wa`: scratch of length `n`; `temp`: of length `n + 1`.
/// (Moré 1978, §3; MINPACK `qrfac`, `lmder`.)
#[allow(clippy::too_many_arguments)]
fn qrfac(
    m: usize,
    n: usize,
    a: &mut [f64],
    b: &mut [f64],
    ipvt: &mut [usize],
    rdiag: &mut [f64],
    acnorm: &mut [f64],
    wa: &mut [f64],
    temp: &mut [f64],
) {
    for j in 0..n {
        acnorm[j] = enorm(&a[j * m..(j + 1) * m]);
        rdiag[j] = acnorm[j];
        wa[j] = rdiag[j];
        ipvt[j] = j;
    }
    for j in 0..m.min(n) {
        // Bring the column of largest remaining norm into the pivot position.
        let mut kmax = j;
        for k in j + 1..n {
            if rdiag[k] > rdiag[kmax] {
                kmax = k;
            }
        }
        if kmax != j {
            let (left, right) = a.split_at_mut(kmax * m);
            left[j * m..(j + 1) * m].swap_with_slice(&mut right[..m]);
            ipvt.swap(j, kmax);
            rdiag[kmax] = rdiag[j];
            wa[kmax] = wa[j];
        }
        // The Householder transformation that reduces column j of R to a
        // multiple of the j-th unit vector.
        let (head, tail) = a.split_at_mut((j + 1) * m);
        let vj = &mut head[j * m + j..];
        let mut ajnorm = enorm(vj);
        if ajnorm == 0.0 {
            rdiag[j] = 0.0;
            continue;
        }
        if vj[0] < 0.0 {
            ajnorm = -ajnorm;
        }
        for v in vj.iter_mut() {
            *v /= ajnorm;
        }
        vj[0] += 1.0;
        let vj: &[f64] = vj;
        let vjj = vj[0];
        // Its dot products with the remaining columns and with b (index
        // `nk`).
        let nk = n - j - 1;
        for k in 0..nk {
            temp[k] = -(dot(vj, &tail[k * m + j..(k + 1) * m]) / vjj);
        }
        temp[nk] = -(dot(vj, &b[j..]) / vjj);
        // Apply it to the remaining columns and update their norms.
        for k in j + 1..n {
            let ak = &mut tail[(k - j - 1) * m + j..(k - j) * m];
            let t = temp[k - j - 1];
            for (c, &w) in ak.iter_mut().zip(vj.iter()) {
                *c += t * w;
            }
            if rdiag[k] == 0.0 {
                continue;
            }
            let t = ak[0] / rdiag[k];
            rdiag[k] *= (1.0 - t * t).max(0.0).sqrt();
            let r = rdiag[k] / wa[k];
            if 0.05 * (r * r) <= EPSMCH {
                rdiag[k] = enorm(&ak[1..]);
                wa[k] = rdiag[k];
            }
        }
        // And to b.
        let t = temp[nk];
        for (c, &w) in b[j..].iter_mut().zip(vj.iter()) {
            *c += t * w;
        }
        rdiag[j] = -ajnorm;
    }
}

/// MINPACK `qrsolv`: given the pivoted QR factors `A P = Q R` (R in the upper
/// triangle of the `n × n` leading block of `r`, leading dimension `ldr`),
/// a diagonal `D` (`diag`, in the original column order) and `qtb = (Qᵀ b)₁..ₙ`,
/// solves the least-squares problem `min ‖(A; D) x − (b; 0)‖` by eliminating
/// `D` with Givens rotations: `Pᵀ(AᵀA + DD)P = SᵀS` with S lower triangular,
/// stored in the strict lower triangle of `r` and in `sdiag`. R's upper
/// triangle and diagonal are left intact. A singular S gets a least-squares
/// solution (components past the first zero of `sdiag` set to zero).
/// `wa`, `rsave`: scratch of length `n`. (Moré 1978, §3, eq. (3.4)–(3.5);
/// MINPACK `qrsolv`.)
#[allow(clippy::too_many_arguments)]
fn qrsolv(
    n: usize,
    r: &mut [f64],
    ldr: usize,
    ipvt: &[usize],
    diag: &[f64],
    qtb: &[f64],
    x: &mut [f64],
    sdiag: &mut [f64],
    wa: &mut [f64],
    rsave: &mut [f64],
) {
    // Copy R into the lower triangle (Rᵀ), save R's diagonal and Qᵀb.
    for j in 0..n {
        for i in j + 1..n {
            r[i + j * ldr] = r[j + i * ldr];
        }
        rsave[j] = r[j + j * ldr];
        wa[j] = qtb[j];
    }
    // Eliminate the diagonal matrix D with Givens rotations.
    for j in 0..n {
        let dj = diag[ipvt[j]];
        if dj != 0.0 {
            sdiag[j] = dj;
            for s in &mut sdiag[j + 1..n] {
                *s = 0.0;
            }
            // The rotations modify only one element of Qᵀb beyond the first n,
            // which is initially zero.
            let mut qtbpj = 0.0;
            for k in j..n {
                if sdiag[k] == 0.0 {
                    continue;
                }
                let rkk = r[k + k * ldr];
                let (sin, cos) = if rkk.abs() < sdiag[k].abs() {
                    let cotan = rkk / sdiag[k];
                    let sin = 0.5 / (0.25 + 0.25 * (cotan * cotan)).sqrt();
                    (sin, sin * cotan)
                } else {
                    let tan = sdiag[k] / rkk;
                    let cos = 0.5 / (0.25 + 0.25 * (tan * tan)).sqrt();
                    (cos * tan, cos)
                };
                r[k + k * ldr] = cos * rkk + sin * sdiag[k];
                let temp = cos * wa[k] + sin * qtbpj;
                qtbpj = -sin * wa[k] + cos * qtbpj;
                wa[k] = temp;
                for i in k + 1..n {
                    let rik = r[i + k * ldr];
                    let temp = cos * rik + sin * sdiag[i];
                    sdiag[i] = -sin * rik + cos * sdiag[i];
                    r[i + k * ldr] = temp;
                }
            }
        }
        // Store the diagonal of S and restore that of R.
        sdiag[j] = r[j + j * ldr];
        r[j + j * ldr] = rsave[j];
    }
    // Solve S z = Qᵀb (least squares if S is singular), then x = P z.
    let nsing = sdiag[..n].iter().position(|&s| s == 0.0).unwrap_or(n);
    for w in &mut wa[nsing..n] {
        *w = 0.0;
    }
    for j in (0..nsing).rev() {
        let sum = dot(&r[j * ldr + j + 1..j * ldr + nsing], &wa[j + 1..nsing]);
        wa[j] = (wa[j] - sum) / sdiag[j];
    }
    for j in 0..n {
        x[ipvt[j]] = wa[j];
    }
}

/// Scratch of [`lmpar`].
struct LmparWork {
    wa1: Vec<f64>,
    wa2: Vec<f64>,
    sdiag: Vec<f64>,
    rsave: Vec<f64>,
}

/// MINPACK `lmpar`: the Levenberg–Marquardt parameter λ ≥ 0 and the step
/// `x = (JᵀJ + λDD)⁻¹ Jᵀr` with `‖D x‖` within 10 % of `Δ` (or λ = 0 and
/// `‖D x‖ ≤ 1.1 Δ`), by Moré's safeguarded Newton iteration on
/// `φ(λ) = ‖D x(λ)‖ − Δ` with bounds `[parl, paru]` (Moré 1978, §5 and
/// Algorithm 5.5; at most 10 iterations, as in MINPACK). `r`, `ipvt`, `qtb`:
/// the pivoted QR of `J` and `(Qᵀr)₁..ₙ`; `par`: the previous λ (start value).
/// Returns `(λ, ‖D x‖)`; the step is in `x` (the new point is `x₀ − x`).
#[allow(clippy::too_many_arguments)]
fn lmpar(
    n: usize,
    r: &mut [f64],
    ldr: usize,
    ipvt: &[usize],
    diag: &[f64],
    qtb: &[f64],
    delta: f64,
    par: f64,
    x: &mut [f64],
    w: &mut LmparWork,
) -> (f64, f64) {
    let LmparWork {
        wa1,
        wa2,
        sdiag,
        rsave,
    } = w;
    // The Gauss–Newton direction (least squares if J is rank-deficient): MINPACK takes
    // the rank at the first exact zero on R's diagonal. A diagonal element so small that
    // the step overflows — in the back-substitution, or its scaled norm ‖D x‖ — (a column
    // gone subnormal: a parameter on a plateau of its transform) is as singular: MINPACK's
    // step there is not a number and the iteration broke down. The rank is then lowered to
    // before it (the pivoted QR orders the columns by decreasing norm: the last is the
    // smallest) and the direction solved again; where MINPACK's step is finite nothing
    // changes.
    let mut nsing = (0..n).position(|j| r[j + j * ldr] == 0.0).unwrap_or(n);
    let mut dxnorm;
    loop {
        wa1[..n].copy_from_slice(&qtb[..n]);
        for v in &mut wa1[nsing..n] {
            *v = 0.0;
        }
        let mut overflow = None;
        for j in (0..nsing).rev() {
            wa1[j] /= r[j + j * ldr];
            let temp = wa1[j];
            // Only an overflow (±∞) lowers the rank: a NaN (from NaN input) must still
            // surface as the breakdown it is.
            if temp.is_infinite() {
                overflow = Some(j);
                break;
            }
            for i in 0..j {
                wa1[i] -= r[i + j * ldr] * temp;
            }
        }
        if let Some(j) = overflow {
            nsing = j;
            continue;
        }
        for j in 0..n {
            x[ipvt[j]] = wa1[j];
        }
        // Accept it if ‖D x‖ is within 10 % of Δ or below.
        for j in 0..n {
            wa2[j] = diag[j] * x[j];
        }
        dxnorm = enorm(&wa2[..n]);
        if dxnorm.is_infinite() && nsing > 0 {
            nsing -= 1;
            continue;
        }
        break;
    }
    let mut fp = dxnorm - delta;
    if fp <= 0.1 * delta {
        return (0.0, dxnorm);
    }
    // Lower bound parl on λ from the Newton step at λ = 0 (if J has full
    // rank), else zero.
    let mut parl = 0.0;
    if nsing == n {
        for j in 0..n {
            let l = ipvt[j];
            wa1[j] = diag[l] * (wa2[l] / dxnorm);
        }
        for j in 0..n {
            let sum = dot(&r[j * ldr..j * ldr + j], &wa1[..j]);
            wa1[j] = (wa1[j] - sum) / r[j + j * ldr];
        }
        let temp = enorm(&wa1[..n]);
        parl = ((fp / delta) / temp) / temp;
        // 0 is always a lower bound; an overflowed one (a near-singular R) says nothing.
        if !parl.is_finite() {
            parl = 0.0;
        }
    }
    // Upper bound paru = ‖(J D⁻¹)ᵀ r‖ / Δ.
    for j in 0..n {
        let sum = dot(&r[j * ldr..j * ldr + j + 1], &qtb[..=j]);
        wa1[j] = sum / diag[ipvt[j]];
    }
    let gnorm = enorm(&wa1[..n]);
    let mut paru = gnorm / delta;
    if paru == 0.0 {
        paru = DWARF / delta.min(0.1);
    }
    // Start inside [parl, paru]; closest to the previous λ.
    let mut par = par.max(parl).min(paru);
    if par == 0.0 {
        par = gnorm / dxnorm;
    }
    for iter in 1.. {
        if par == 0.0 {
            par = DWARF.max(0.001 * paru);
        }
        let sq = par.sqrt();
        for j in 0..n {
            wa1[j] = sq * diag[j];
        }
        qrsolv(n, r, ldr, ipvt, wa1, qtb, x, sdiag, wa2, rsave);
        for j in 0..n {
            wa2[j] = diag[j] * x[j];
        }
        dxnorm = enorm(&wa2[..n]);
        if iter == 10 {
            break;
        }
        let temp = fp;
        fp = dxnorm - delta;
        // Done if ‖D x‖ is within 10 % of Δ, or if parl = 0 and φ is
        // negative and did not increase.
        if fp.abs() <= 0.1 * delta || (parl == 0.0 && fp <= temp && temp < 0.0) {
            break;
        }
        // The Newton correction, with S from qrsolv.
        for j in 0..n {
            let l = ipvt[j];
            wa1[j] = diag[l] * (wa2[l] / dxnorm);
        }
        for j in 0..n {
            wa1[j] /= sdiag[j];
            let temp = wa1[j];
            for i in j + 1..n {
                wa1[i] -= r[i + j * ldr] * temp;
            }
        }
        let temp = enorm(&wa1[..n]);
        let parc = ((fp / delta) / temp) / temp;
        // Tighten the bounds, then the next estimate.
        if fp > 0.0 {
            parl = parl.max(par);
        } else {
            paru = paru.min(par);
        }
        par = parl.max(par + parc);
    }
    (par, dxnorm)
}

/// The Levenberg–Marquardt iteration of MINPACK `lmder` with its buffers,
/// sized once for an `m × n` problem (`m ≥ n ≥ 1`).
pub(crate) struct Lm {
    m: usize,
    n: usize,
    /// Rows of the matrix the pivoted QR is taken of: `m` (the Jacobian), or `n` for
    /// a core built by [`Lm::reduced`] (the Jacobian's triangular factor).
    ldr: usize,
    /// Residuals at the current point.
    fvec: Vec<f64>,
    /// Residuals at the trial point; also `Qᵀr` in the making.
    ftrial: Vec<f64>,
    /// The Jacobian (or its triangular factor), then its pivoted QR factors
    /// (column-major `ldr × n`).
    fjac: Vec<f64>,
    /// The trial point.
    xtrial: Vec<f64>,
    /// The scaling `D`.
    diag: Vec<f64>,
    /// `(Qᵀr)₁..ₙ`.
    qtf: Vec<f64>,
    ipvt: Vec<usize>,
    rdiag: Vec<f64>,
    acnorm: Vec<f64>,
    /// The step from lmpar.
    step: Vec<f64>,
    wa3: Vec<f64>,
    /// qrfac's reflection coefficients (`n + 1`).
    temp: Vec<f64>,
    par_work: LmparWork,
}

impl Lm {
    /// Buffers for `m` residuals and `n` parameters.
    pub(crate) fn new(m: usize, n: usize) -> Self {
        Self::with_rows(m, n, m)
    }

    /// As [`Lm::new`], for a problem that hands over its Jacobian as a QR factor
    /// ([`LmProblem::reduced_jacobian`]): the pivoted QR is then that of the `n × n`
    /// triangle, and no `m × n` matrix is stored. Same iteration, same tests; the
    /// factors and so the iterates agree with [`Lm::new`]'s up to rounding
    /// ([`crate::reduce`]).
    pub(crate) fn reduced(m: usize, n: usize) -> Self {
        Self::with_rows(m, n, n)
    }

    fn with_rows(m: usize, n: usize, ldr: usize) -> Self {
        let v = |k: usize| vec![0.0; k];
        Self {
            m,
            n,
            ldr,
            fvec: v(m),
            ftrial: v(m),
            fjac: v(ldr * n),
            xtrial: v(n),
            diag: v(n),
            qtf: v(n),
            ipvt: vec![0; n],
            rdiag: v(n),
            acnorm: v(n),
            step: v(n),
            wa3: v(n),
            temp: v(n + 1),
            par_work: LmparWork {
                wa1: v(n),
                wa2: v(n),
                sdiag: v(n),
                rsave: v(n),
            },
        }
    }

    /// The residuals at the point [`Lm::minimize`] returned (valid when its
    /// outcome's `fnorm` is finite).
    pub(crate) fn fvec(&self) -> &[f64] {
        &self.fvec
    }

    /// `‖D_scaled(x)‖` with the current `diag`.
    fn scaled_norm(&mut self, x: &[f64]) -> f64 {
        for ((w, &d), &xj) in self.wa3.iter_mut().zip(&self.diag).zip(x) {
            *w = d * xj;
        }
        enorm(&self.wa3)
    }

    /// `‖R Pᵀ p‖` = `‖J p‖` from the factors (MINPACK `lmder`'s `wa3`).
    fn jac_step_norm(&mut self) -> f64 {
        let (ldr, n) = (self.ldr, self.n);
        self.wa3.fill(0.0);
        for j in 0..n {
            let temp = self.step[self.ipvt[j]];
            for i in 0..=j {
                self.wa3[i] += self.fjac[i + j * ldr] * temp;
            }
        }
        enorm(&self.wa3)
    }

    /// MINPACK `lmder`: minimises `‖r(x)‖²` from `x` (overwritten with the
    /// best point found). Moré 1978, Algorithm 7.1, with `mode = 1` scaling
    /// (§6) and MINPACK's convergence tests (§8): `ftol` on the actual and
    /// predicted relative reductions, `xtol` on `Δ ≤ xtol·‖D x‖`, `gtol` on
    /// the largest cosine between `r` and a column of `J`, and the same three
    /// at machine precision.
    pub(crate) fn minimize<P: LmProblem + ?Sized>(
        &mut self,
        prob: &mut P,
        x: &mut [f64],
        cfg: &LmConfig,
    ) -> LmOutcome {
        let (m, n) = (self.m, self.n);
        assert!(x.len() == n && m >= n && n > 0, "lm: bad dimensions");
        let mut out = LmOutcome {
            stop: LmStop::ResidualsZero,
            nfev: 1,
            njev: 0,
            fnorm: f64::NAN,
        };
        if !prob.residuals(x, &mut self.fvec) {
            out.stop = LmStop::User;
            return out;
        }
        let mut fnorm = enorm(&self.fvec);
        out.fnorm = fnorm;
        if !fnorm.is_finite() {
            out.stop = LmStop::Numerical("residuals norm");
            return out;
        }
        if fnorm <= DWARF {
            return out;
        }
        self.diag.fill(1.0);
        let mut first = true;
        let mut first_step = true;
        let (mut delta, mut par, mut xnorm) = (0.0f64, 0.0f64, 0.0f64);
        loop {
            // The Jacobian (or its triangular factor and Qᵀr) and its pivoted QR.
            out.njev += 1;
            let ldr = self.ldr;
            if ldr == m {
                if !prob.jacobian(x, &mut self.fjac) {
                    out.stop = LmStop::User;
                    return out;
                }
                self.ftrial.copy_from_slice(&self.fvec);
            } else if !prob.reduced_jacobian(x, &self.fvec, &mut self.fjac, &mut self.ftrial[..n]) {
                out.stop = LmStop::User;
                return out;
            }
            // The pivoted QR of J (or of its factor) and Qᵀr (first n components
            // into qtf); R's diagonal into fjac.
            qrfac(
                ldr,
                n,
                &mut self.fjac,
                &mut self.ftrial[..ldr],
                &mut self.ipvt,
                &mut self.rdiag,
                &mut self.acnorm,
                &mut self.par_work.wa1,
                &mut self.temp,
            );
            self.qtf.copy_from_slice(&self.ftrial[..n]);
            for j in 0..n {
                self.fjac[j + j * ldr] = self.rdiag[j];
            }
            // The norm of the scaled gradient (cosine test).
            let mut gnorm = 0.0f64;
            for j in 0..n {
                let scale = self.acnorm[self.ipvt[j]];
                if scale == 0.0 {
                    continue;
                }
                let mut sum = 0.0;
                for i in 0..=j {
                    sum += self.fjac[i + j * ldr] * (self.qtf[i] / fnorm);
                }
                let temp = (sum / scale).abs();
                if temp.is_nan() {
                    out.stop = LmStop::Numerical("jacobian");
                    return out;
                }
                gnorm = gnorm.max(temp);
            }
            if gnorm <= cfg.gtol {
                out.stop = LmStop::Orthogonal;
                return out;
            }
            // Scaling (mode 1) and, on the first iteration, Δ₀.
            if first {
                for (d, &c) in self.diag.iter_mut().zip(&self.acnorm) {
                    *d = if c == 0.0 { 1.0 } else { c };
                }
                xnorm = self.scaled_norm(x);
                if !xnorm.is_finite() {
                    out.stop = LmStop::Numerical("subproblem x");
                    return out;
                }
                delta = if xnorm == 0.0 {
                    cfg.stepbound
                } else {
                    cfg.stepbound * xnorm
                };
                first = false;
            } else {
                for (d, &c) in self.diag.iter_mut().zip(&self.acnorm) {
                    *d = d.max(c);
                }
            }
            // The inner loop: trial steps until one is accepted.
            loop {
                let (lambda, pnorm) = lmpar(
                    n,
                    &mut self.fjac,
                    ldr,
                    &self.ipvt,
                    &self.diag,
                    &self.qtf,
                    delta,
                    par,
                    &mut self.step,
                    &mut self.par_work,
                );
                par = lambda;
                if !pnorm.is_finite() {
                    out.stop = LmStop::Numerical("subproblem ||Dp||");
                    return out;
                }
                // Predicted reduction and directional derivative.
                let t1 = self.jac_step_norm() / fnorm;
                let temp1 = t1 * t1;
                if !temp1.is_finite() {
                    out.stop = LmStop::Numerical("trust-region reduction");
                    return out;
                }
                let t2 = (par.sqrt() * pnorm) / fnorm;
                let temp2 = t2 * t2;
                if !temp2.is_finite() {
                    out.stop = LmStop::Numerical("trust-region reduction");
                    return out;
                }
                let prered = temp1 + temp2 / 0.5;
                let dirder = -(temp1 + temp2);
                if first_step && pnorm < delta {
                    delta = pnorm;
                }
                first_step = false;
                // The trial point x − p and its residuals.
                for ((t, &xj), &pj) in self.xtrial.iter_mut().zip(x.iter()).zip(&self.step) {
                    *t = xj - pj;
                }
                out.nfev += 1;
                if !prob.residuals(&self.xtrial, &mut self.ftrial) {
                    out.stop = LmStop::User;
                    return out;
                }
                let fnorm1 = enorm(&self.ftrial);
                // Actual reduction and its ratio to the predicted one.
                let actred = if 0.1 * fnorm1 < fnorm {
                    let t = fnorm1 / fnorm;
                    1.0 - t * t
                } else {
                    -1.0
                };
                let ratio = if prered == 0.0 { 0.0 } else { actred / prered };
                // Update the step bound.
                if ratio <= 0.25 {
                    let mut temp = if actred >= 0.0 || actred.is_nan() {
                        0.5
                    } else {
                        0.5 * dirder / (dirder + 0.5 * actred)
                    };
                    if 0.1 * fnorm1 >= fnorm || temp < 0.1 {
                        temp = 0.1;
                    }
                    delta = temp * delta.min(pnorm * 10.0);
                    par /= temp;
                } else if par == 0.0 || ratio >= 0.75 {
                    delta = pnorm / 0.5;
                    par *= 0.5;
                }
                // Accept a step that reduced the sum of squares enough.
                let good = ratio >= 1e-4;
                if good {
                    x.copy_from_slice(&self.xtrial);
                    core::mem::swap(&mut self.fvec, &mut self.ftrial);
                    xnorm = self.scaled_norm(x);
                    if !xnorm.is_finite() {
                        out.stop = LmStop::Numerical("new x");
                        return out;
                    }
                    fnorm = fnorm1;
                    out.fnorm = fnorm;
                }
                // Convergence tests.
                if fnorm <= DWARF {
                    out.stop = LmStop::ResidualsZero;
                    return out;
                }
                let ftol_ok = actred.abs() <= cfg.ftol && prered <= cfg.ftol && 0.5 * ratio <= 1.0;
                let xtol_ok = delta <= cfg.xtol * xnorm;
                if ftol_ok || xtol_ok {
                    out.stop = LmStop::Converged {
                        ftol: ftol_ok,
                        xtol: xtol_ok,
                    };
                    return out;
                }
                // Termination tests.
                if out.nfev >= cfg.max_fev {
                    out.stop = LmStop::MaxEvals;
                    return out;
                }
                if actred.abs() <= EPSMCH && prered <= EPSMCH && 0.5 * ratio <= 1.0 {
                    out.stop = LmStop::MachinePrecision("ftol");
                    return out;
                }
                if delta <= EPSMCH * xnorm {
                    out.stop = LmStop::MachinePrecision("xtol");
                    return out;
                }
                if gnorm <= EPSMCH {
                    out.stop = LmStop::MachinePrecision("gtol");
                    return out;
                }
                if good {
                    break;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `lmpar` cases of the `levenberg-marquardt` crate's
    /// `trust_region.rs` tests (values from MINPACK).
    fn lmpar_case(j: [f64; 12], r: [f64; 4], diag: [f64; 3]) -> (f64, Vec<f64>) {
        let (m, n) = (4, 3);
        let mut a = j.to_vec();
        let (mut ipvt, mut rdiag, mut acnorm, mut wa) =
            (vec![0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let mut b = r.to_vec();
        let mut temp = vec![0.0; n + 1];
        qrfac(
            m,
            n,
            &mut a,
            &mut b,
            &mut ipvt,
            &mut rdiag,
            &mut acnorm,
            &mut wa,
            &mut temp,
        );
        let qtb = b[..n].to_vec();
        for jj in 0..n {
            a[jj + jj * m] = rdiag[jj];
        }
        let mut w = LmparWork {
            wa1: vec![0.0; n],
            wa2: vec![0.0; n],
            sdiag: vec![0.0; n],
            rsave: vec![0.0; n],
        };
        let mut x = vec![0.0; n];
        let (par, _) = lmpar(n, &mut a, m, &ipvt, &diag, &qtb, 0.5, 0.2, &mut x, &mut w);
        (par, x)
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * a.abs().max(b.abs()).max(1e-300) || (a - b).abs() <= 1e-14
    }

    /// Jacobian (column-major 4 × 3), residuals, diag, λ and step.
    type LmparCase = ([f64; 12], [f64; 4], [f64; 3], f64, [f64; 3]);

    #[test]
    #[allow(clippy::excessive_precision)]
    fn lmpar_matches_minpack_cases() {
        let cases: [LmparCase; 4] = [
            (
                [
                    33., -40., 44., -43., -37., -1., -40., 48., 43., -11., -40., 43.,
                ],
                [7., -1., 0., -1.],
                [18.2, 18.2, 3.2],
                34.628643558156341,
                [0.017591648698939, -0.020395135814051, 0.059285196018896],
            ),
            (
                [
                    -7., 28., -40., 29., 7., -49., -39., 43., -25., -47., -11., 34.,
                ],
                [-7., -8., -8., -10.],
                [10.2, 13.2, 1.2],
                0.0,
                [-0.048474221517806, -0.007207732068190, 0.083138659283539],
            ),
            (
                [
                    8., -42., -34., -31., -30., -15., -36., -1., 27., 22., 44., 6.,
                ],
                [1., -5., 2., 7.],
                [4.2, 8.2, 11.2],
                0.017646940861467262,
                [-0.008462374169585, 0.033658082419054, 0.037230479167632],
            ),
            (
                [
                    14., -12., 20., -11., 19., 38., -4., -11., -14., 12., -20., 11.,
                ],
                [-5., 3., -2., 7.],
                [6.2, 1.2, 0.2],
                0.0,
                [-0.000277548738904, -0.046232379576219, 0.266724338086713],
            ),
        ];
        for (j, r, d, par_ref, x_ref) in cases {
            let (par, x) = lmpar_case(j, r, d);
            assert!(close(par, par_ref, 1e-12), "par {par} vs {par_ref}");
            for (a, b) in x.iter().zip(x_ref) {
                assert!((a - b).abs() <= 1e-14, "x {x:?} vs {x_ref:?}");
            }
        }
    }

    #[test]
    fn qrfac_matches_minpack_case() {
        // Column-major 4 × 3 from the crate's `test_pivoted_qr`.
        let mut a = vec![2.0, 0.0, 0.0, 1.0, 1.0, 10.0, 4.0, 0.0, 4.0, -1.0, 0.5, 0.0];
        let (mut ipvt, mut rdiag, mut acnorm, mut wa) =
            (vec![0; 3], vec![0.0; 3], vec![0.0; 3], vec![0.0; 3]);
        let (mut b, mut temp) = (vec![0.0; 4], vec![0.0; 4]);
        qrfac(
            4,
            3,
            &mut a,
            &mut b,
            &mut ipvt,
            &mut rdiag,
            &mut acnorm,
            &mut wa,
            &mut temp,
        );
        assert_eq!(ipvt, [1, 2, 0]);
        let acn = [2.23606797749979, 10.816653826391969, 4.153311931459037];
        let rd = [-10.816653826391967, 4.1368161505254095, 1.0778765953488594];
        for k in 0..3 {
            assert!(close(acnorm[k], acn[k], 1e-14));
            assert!(close(rdiag[k], rd[k], 1e-14));
        }
    }

    #[test]
    fn enorm_handles_extremes() {
        assert_eq!(enorm(&[3.0, 4.0]), 5.0);
        let big = enorm(&[1e200, 1e200]);
        assert!(close(big, 1e200 * 2f64.sqrt(), 1e-15));
        let small = enorm(&[1e-200, 1e-200]);
        assert!(close(small, 1e-200 * 2f64.sqrt(), 1e-15));
        assert!(enorm(&[1.0, f64::NAN]).is_nan());
        assert_eq!(enorm(&[0.0, 0.0]), 0.0);
    }
}
