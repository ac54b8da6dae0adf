//! Deterministic Latin-hypercube starting points.

use crate::{MultiStart, Parameter};

/// SplitMix64 (G. Steele, D. Lea, C. Flood, "Fast splittable pseudorandom
/// number generators", OOPSLA 2014; constants as in Vigna's reference
/// implementation). Tiny, seedable, and good enough for a space-filling
/// design.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator with the given seed.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform integer in `0..n` (`n > 0`), by Lemire's multiply-shift.
    pub fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next_u64()) * n as u128) >> 64) as usize
    }
}

/// The sampling range of a free parameter (see [`MultiStart`]).
pub fn search_range(p: &Parameter, ms: &MultiStart) -> (f64, f64) {
    let lo_b = p.min.filter(|v| v.is_finite());
    let hi_b = p.max.filter(|v| v.is_finite());
    let (lo, hi) = if let Some((a, b)) = p.search_range {
        (a, b)
    } else if let (Some(a), Some(b)) = (lo_b, hi_b) {
        (a, b)
    } else {
        let s = ms.spread * p.value.abs().max(ms.scale_floor);
        (p.value - s, p.value + s)
    };
    let lo = lo_b.map_or(lo, |b| lo.max(b));
    let hi = hi_b.map_or(hi, |b| hi.min(b));
    if lo <= hi {
        (lo, hi)
    } else {
        (p.value, p.value)
    }
}

/// `n` points of a Latin hypercube in the box `ranges`: in every dimension
/// each of the `n` equal strata holds exactly one point, placed uniformly at
/// random within it (McKay, Beckman, Conover, *Technometrics* 21, 1979).
pub fn latin_hypercube(rng: &mut SplitMix64, n: usize, ranges: &[(f64, f64)]) -> Vec<Vec<f64>> {
    let mut points = vec![vec![0.0; ranges.len()]; n];
    let mut perm: Vec<usize> = (0..n).collect();
    for (d, &(lo, hi)) in ranges.iter().enumerate() {
        // Fisher–Yates shuffle.
        for i in (1..n).rev() {
            let j = rng.below(i + 1);
            perm.swap(i, j);
        }
        for (point, &stratum) in points.iter_mut().zip(&perm) {
            let u = (stratum as f64 + rng.next_f64()) / n as f64;
            point[d] = (lo + u * (hi - lo)).clamp(lo, hi);
        }
    }
    points
}
