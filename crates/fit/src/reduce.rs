//! Tall problems: the triangular factor of an `m × c` matrix (`m ≫ c`), read a block of
//! rows at a time and never stored whole.
//!
//! A least-squares step needs the Jacobian only through its QR factors: for `J = Q R`
//! (`R` upper triangular, `c × c`), `JᵀJ = RᵀR`, the column norms of `J` are those of
//! `R`, and `Qᵀ r` restricted to the first `c` rows is all the Levenberg–Marquardt
//! subproblem sees of the residuals. So `[J | r]` (`m × (n + 1)`) can be reduced to its
//! `(n + 1) × (n + 1)` triangle first, and MINPACK's pivoted QR ([`crate::lm`]) run on the
//! `n × n` part: `J P = Q₁ R P = Q₁ Q₂ R₂`, the pivots chosen from the same column norms.
//! This is how MINPACK's `lmstr` treats problems too large to store (it accumulates `R`
//! row by row with Givens rotations: Moré, Garbow & Hillstrom, *User Guide for MINPACK-1*,
//! ANL-80-74, 1980, §2 "lmstr"); here the rows come in blocks and each block is absorbed
//! by Householder reflections, which is the tall-skinny QR of Demmel, Grigori, Hoemmen &
//! Langou, "Communication-optimal parallel and sequential QR and LU factorizations",
//! SIAM J. Sci. Comput. 34 (2012) A206–A239: independent chunks of rows reduced to
//! triangles (on all cores with the `parallel` feature), the triangles then stacked and
//! reduced in chunk order. The chunks are fixed by row ranges, not by the number of
//! threads, so the factor is the same bit for bit however many cores there are.
//!
//! Householder QR is backward stable without pivoting (Higham, *Accuracy and Stability of
//! Numerical Algorithms*, 2nd ed., 2002, Thm. 19.4): `R` is the exact factor of `J + δJ`
//! with `‖δJ‖ ≤ γ·‖J‖` column by column, as for the full `m × n` QR it replaces.

use crate::lm::enorm;

/// Rows absorbed per Householder sweep: a block of `BLOCK_ROWS × c` stays in the first
/// level cache for the `c` reflections that absorb it.
const BLOCK_ROWS: usize = 64;

/// Rows per independent triangle (the unit of parallel work).
const CHUNK_ROWS: usize = 1 << 15;

/// Fills rows `start..start + len` of the matrix into `block`, column-major with leading
/// dimension `len` (`block[i + j·len]` is entry `(start + i, j)`); `false` if one of
/// them is not finite.
pub(crate) trait Rows: Sync {
    fn fill(&self, start: usize, len: usize, block: &mut [f64]) -> bool;
}

/// An upper-triangular `c × c` factor, column-major (`t[i + j·c]`, zero below the
/// diagonal).
#[derive(Clone, Debug)]
pub(crate) struct Triangle {
    c: usize,
    t: Vec<f64>,
}

impl Triangle {
    /// The factor of an empty matrix (all zeros).
    pub(crate) fn zero(c: usize) -> Self {
        Self {
            c,
            t: vec![0.0; c * c],
        }
    }

    /// Entry `(i, j)`.
    pub(crate) fn get(&self, i: usize, j: usize) -> f64 {
        self.t[i + j * self.c]
    }

    /// Replaces `T` by the triangular factor of `[T; B]`, `B` the `len × c` block
    /// (column-major, leading dimension `len`; overwritten). Column `j` is reduced by the
    /// reflection `H = I − τ v vᵀ` with `v = (1, B[·, j]/(α − β))` acting on `T`'s row `j`
    /// and `B`: LAPACK's `dlarfg`/`dlarf` (Golub & Van Loan, *Matrix Computations*, 4th ed.,
    /// §5.1.2–5.1.3), restricted to the non-zero rows — the rows of `T` below row `j` are
    /// zero in column `j` and are not touched.
    pub(crate) fn absorb(&mut self, block: &mut [f64], len: usize) {
        let c = self.c;
        for j in 0..c {
            let (head, tail) = block.split_at_mut((j + 1) * len);
            let vj = &mut head[j * len..];
            let xnorm = enorm(vj);
            if xnorm == 0.0 {
                continue;
            }
            let alpha = self.t[j + j * c];
            let beta = -alpha.signum() * alpha.hypot(xnorm);
            if !beta.is_finite() {
                // A non-finite row: the factor is not finite either.
                self.t[j + j * c] = f64::NAN;
                continue;
            }
            let tau = (beta - alpha) / beta;
            let scale = 1.0 / (alpha - beta);
            for v in vj.iter_mut() {
                *v *= scale;
            }
            self.t[j + j * c] = beta;
            let vj: &[f64] = vj;
            for k in j + 1..c {
                let bk = &mut tail[(k - j - 1) * len..(k - j) * len];
                let mut w = self.t[j + k * c];
                for (&v, &b) in vj.iter().zip(bk.iter()) {
                    w += v * b;
                }
                let tw = tau * w;
                self.t[j + k * c] -= tw;
                for (b, &v) in bk.iter_mut().zip(vj) {
                    *b -= tw * v;
                }
            }
        }
    }

    /// Absorbs the rows of another factor.
    fn merge(&mut self, other: &Triangle) {
        let mut block = other.t.clone();
        self.absorb(&mut block, other.c);
    }

    /// Whether every entry is finite.
    pub(crate) fn is_finite(&self) -> bool {
        self.t.iter().all(|v| v.is_finite())
    }
}

/// The triangle of rows `start..end`.
fn chunk<R: Rows + ?Sized>(rows: &R, c: usize, start: usize, end: usize) -> Option<Triangle> {
    let mut t = Triangle::zero(c);
    let mut block = vec![0.0; BLOCK_ROWS * c];
    let mut i = start;
    while i < end {
        let len = BLOCK_ROWS.min(end - i);
        let b = &mut block[..len * c];
        if !rows.fill(i, len, b) {
            return None;
        }
        t.absorb(b, len);
        i += len;
    }
    Some(t)
}

/// The triangular factor `R` of the `m × c` matrix `A` given by `rows`, `A = Q R`, or
/// `None` if a row is not finite.
pub(crate) fn triangle<R: Rows + ?Sized>(rows: &R, m: usize, c: usize) -> Option<Triangle> {
    let n_chunks = m.div_ceil(CHUNK_ROWS).max(1);
    let one = |k: usize| chunk(rows, c, k * CHUNK_ROWS, ((k + 1) * CHUNK_ROWS).min(m));
    #[cfg(feature = "parallel")]
    let parts: Vec<Option<Triangle>> = {
        use rayon::prelude::*;
        (0..n_chunks).into_par_iter().map(one).collect()
    };
    #[cfg(not(feature = "parallel"))]
    let parts: Vec<Option<Triangle>> = (0..n_chunks).map(one).collect();
    let mut parts = parts.into_iter();
    let mut t = parts.next()??;
    for p in parts {
        t.merge(&p?);
    }
    t.is_finite().then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dense column-major `m × c` matrix as [`Rows`].
    struct Dense<'a> {
        a: &'a [f64],
        m: usize,
        c: usize,
    }

    impl Rows for Dense<'_> {
        fn fill(&self, start: usize, len: usize, block: &mut [f64]) -> bool {
            for j in 0..self.c {
                block[j * len..(j + 1) * len]
                    .copy_from_slice(&self.a[j * self.m + start..j * self.m + start + len]);
            }
            block.iter().all(|v| v.is_finite())
        }
    }

    fn matrix(m: usize, c: usize, seed: u64) -> Vec<f64> {
        let mut rng = crate::SplitMix64::new(seed);
        // Columns of very different scales, and two nearly collinear ones.
        let mut a: Vec<f64> = (0..m * c)
            .map(|k| (rng.next_f64() - 0.5) * 10f64.powi((k / m) as i32 * 2 - 3))
            .collect();
        for i in 0..m {
            a[i + m] = a[i] * 1e-1 + a[i + m] * 1e-6;
        }
        a
    }

    /// RᵀR = AᵀA (the Gram matrix summed directly, to its own rounding) and |R| against
    /// nalgebra's Householder QR of the whole matrix, row by row up to sign.
    #[test]
    fn the_factor_is_that_of_the_whole_matrix() {
        for &(m, c) in &[(7usize, 3usize), (64, 4), (65, 4), (1000, 6), (70_000, 5)] {
            let a = matrix(m, c, m as u64);
            let t = triangle(&Dense { a: &a, m, c }, m, c).unwrap();
            let full = nalgebra::DMatrix::from_column_slice(m, c, &a).qr().r();
            for i in 0..c {
                let sign = (t.get(i, i) * full[(i, i)]).signum();
                for j in 0..c {
                    let (x, y) = (t.get(i, j), sign * full[(i, j)]);
                    let scale = (0..=j).map(|r| full[(r, j)].abs()).fold(0.0, f64::max);
                    assert!(
                        (x - y).abs() <= 1e-12 * scale,
                        "m {m}: R[{i},{j}] = {x} against {y}"
                    );
                }
                for j in 0..i {
                    assert_eq!(t.get(i, j), 0.0);
                }
            }
            for p in 0..c {
                for q in 0..c {
                    let gram: f64 = (0..m).map(|i| a[i + p * m] * a[i + q * m]).sum();
                    let rtr: f64 = (0..c).map(|i| t.get(i, p) * t.get(i, q)).sum();
                    let scale = (0..m).map(|i| a[i + p * m].powi(2)).sum::<f64>().sqrt()
                        * (0..m).map(|i| a[i + q * m].powi(2)).sum::<f64>().sqrt();
                    assert!((gram - rtr).abs() <= 1e-12 * scale, "m {m}: gram {p},{q}");
                }
            }
        }
    }

    #[test]
    fn a_non_finite_row_is_no_factor() {
        let (m, c) = (40_000, 3);
        let mut a = matrix(m, c, 3);
        a[39_000 + m] = f64::INFINITY;
        assert!(triangle(&Dense { a: &a, m, c }, m, c).is_none());
        a[39_000 + m] = f64::NAN;
        assert!(triangle(&Dense { a: &a, m, c }, m, c).is_none());
    }

    /// A zero column stays zero, and the others are reduced as if it were absent.
    #[test]
    fn a_zero_column_has_a_zero_diagonal() {
        let (m, c) = (500, 3);
        let mut a = matrix(m, c, 9);
        a[m..2 * m].fill(0.0);
        let t = triangle(&Dense { a: &a, m, c }, m, c).unwrap();
        assert_eq!(t.get(1, 1), 0.0);
        let n0 = a[..m].iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((t.get(0, 0).abs() - n0).abs() <= 1e-13 * n0);
    }
}
