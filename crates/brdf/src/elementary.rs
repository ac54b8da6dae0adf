//! `exp` and `ln` for the fitter's hot loops, table-driven where the platform's are slow.
//!
//! On `wasm32`, Rust's `f64::exp` and `f64::ln` are compiler-builtins' libm, a port of
//! fdlibm: a rational approximation with a division, and `scalbn` through branches. In
//! Chromium they were 9.0 % and 4.6 % of a fit's time (more, inlined, in the search's
//! screen; BENCHMARKS.md, the explorer section), so the wasm build uses the two
//! table-driven functions below instead. Natively [`exp`] is the table-driven one too:
//! inlined into its loop it takes 5.5 ns against 8.5 ns for a call to glibc's on this
//! project's x86-64 machines (the Beckmann fits −5 %); [`ln`] stays glibc's there (7.8
//! against 9.8 ns). Neither needs a division or FMA:
//!
//! - [`exp_tabled`]: Tang's method (P. T. P. Tang, "Table-driven implementation of the
//!   exponential function in IEEE floating-point arithmetic", ACM TOMS 15(2), 144–157,
//!   1989) with 2⁷ table entries. x = (128 m + j) ln2/128 + r, |r| ≤ ln2/256, and
//!   eˣ = 2^m · 2^(j/128) · eʳ, eʳ − 1 by its Taylor polynomial of degree 5 (the remainder
//!   r⁶/720 < 2⁻⁶⁰). 2^(j/128) is kept as a double and its relative tail.
//! - [`ln_tabled`]: Tang's method for the logarithm (ACM TOMS 16(4), 378–400, 1990), in
//!   the form without FMA: x = 2ᵏ z, z ∈ [0.690, 1.380) in 2⁷ intervals; for each a
//!   reciprocal 1/c with 8 significant bits, so that r = z/c − 1 = (z − c)(1/c) is exact
//!   up to the one rounding of c's tail; ln x = k ln2 + ln c + ln(1 + r), the last by
//!   its Taylor polynomial of degree 8 (|r| < 0.005: the remainder < 2⁻⁶⁹). The interval
//!   around 1 has c = 1 exactly, so ln x near 1 has no cancellation.
//!
//! The tables are computed at compile time in double-double arithmetic (Dekker's exact
//! product and Knuth's two-sum; ≈ 2⁻¹⁰⁴ relative): 2^(j/128) by its Taylor series of
//! e^(j ln2/128), ln c by 2 atanh((c − 1)/(c + 1)). Errors: the tests compare both with
//! glibc's (within 0.52 ulp of the true value) over 4 M arguments each, and the browser
//! suite with fdlibm's; neither is ever more than 1 ulp from glibc's (`exp_tabled`'s
//! own bound is ≈ 0.51 ulp: the table's tail and one rounding). No crate offers these for
//! wasm: the `libm` crate is the fdlibm port itself. In V8 they take 6.5 and 10 ns
//! against fdlibm's 17.7 and 14.5 (BENCHMARKS.md, the explorer section).

/// eˣ: [`exp_tabled`] on every target (inlined, it is faster than a call to glibc's).
#[inline]
pub fn exp(x: f64) -> f64 {
    exp_tabled(x)
}

/// ln x: [`ln_tabled`] on wasm32, the platform's `f64::ln` elsewhere.
#[inline]
pub fn ln(x: f64) -> f64 {
    #[cfg(target_arch = "wasm32")]
    {
        ln_tabled(x)
    }
    #[cfg(not(target_arch = "wasm32"))]
    {
        x.ln()
    }
}

// ---- double-double arithmetic, for the tables (compile time) ----

/// A value hi + lo with |lo| ≤ ulp(hi)/2.
#[derive(Clone, Copy)]
struct Dd(f64, f64);

/// ln 2 = 0x1.62e42fefa39efp-1 + 0x1.abc9e3b39803fp-56 (the second term is
/// ln 2 − `LN_2` to 53 bits).
const LN2_DD: Dd = Dd(std::f64::consts::LN_2, 2.319_046_813_846_299_6e-17);

/// Knuth's two-sum: a + b = s + e exactly.
const fn two_sum(a: f64, b: f64) -> Dd {
    let s = a + b;
    let bb = s - a;
    Dd(s, (a - (s - bb)) + (b - bb))
}

/// Dekker's split of a into two halves of 26 bits.
const fn split(a: f64) -> (f64, f64) {
    let c = 134_217_729.0 * a; // 2²⁷ + 1
    let hi = c - (c - a);
    (hi, a - hi)
}

/// Dekker's exact product: a b = p + e exactly.
const fn two_prod(a: f64, b: f64) -> Dd {
    let p = a * b;
    let (ah, al) = split(a);
    let (bh, bl) = split(b);
    Dd(p, ((ah * bh - p) + ah * bl + al * bh) + al * bl)
}

const fn dd_add(a: Dd, b: Dd) -> Dd {
    let s = two_sum(a.0, b.0);
    let t = two_sum(a.1, b.1);
    let u = two_sum(s.0, s.1 + t.0);
    two_sum(u.0, u.1 + t.1)
}

const fn dd_mul(a: Dd, b: Dd) -> Dd {
    let p = two_prod(a.0, b.0);
    two_sum(p.0, p.1 + (a.0 * b.1 + a.1 * b.0))
}

const fn dd_div(a: Dd, b: Dd) -> Dd {
    let q1 = a.0 / b.0;
    let r = dd_add(a, dd_mul(Dd(-q1, 0.0), b));
    let q2 = r.0 / b.0;
    let r = dd_add(r, dd_mul(Dd(-q2, 0.0), b));
    let q3 = r.0 / b.0;
    let q = two_sum(q1, q2);
    two_sum(q.0, q.1 + q3)
}

/// eᵃ for 0 ≤ a < 1 by its Taylor series (40 terms: 1/40! < 2⁻¹⁵⁹).
const fn dd_exp(a: Dd) -> Dd {
    let mut sum = Dd(1.0, 0.0);
    let mut term = Dd(1.0, 0.0);
    let mut n = 1;
    while n <= 40 {
        term = dd_div(dd_mul(term, a), Dd(n as f64, 0.0));
        sum = dd_add(sum, term);
        n += 1;
    }
    sum
}

/// ln c for c within a factor 1.5 of 1: 2 atanh(t), t = (c − 1)/(c + 1), |t| < 0.2
/// (30 odd terms: 0.2⁶⁰ < 2⁻¹³⁹).
const fn dd_ln(c: Dd) -> Dd {
    let t = dd_div(dd_add(c, Dd(-1.0, 0.0)), dd_add(c, Dd(1.0, 0.0)));
    let t2 = dd_mul(t, t);
    let mut power = t;
    let mut sum = Dd(0.0, 0.0);
    let mut n = 0;
    while n < 30 {
        sum = dd_add(sum, dd_div(power, Dd((2 * n + 1) as f64, 0.0)));
        power = dd_mul(power, t2);
        n += 1;
    }
    dd_mul(sum, Dd(2.0, 0.0))
}

// ---- exp ----

const EXP_BITS: u32 = 7;
const EXP_N: usize = 1 << EXP_BITS;
/// 128/ln 2 (only chooses k: its rounding does not enter the result).
const INV_LN2_N: f64 = EXP_N as f64 / std::f64::consts::LN_2;
/// ln2/128 to 35 significant bits, so that k · `LN2_N_HI` is exact for |k| < 2¹⁸
/// (|x| < 746 gives |k| < 137 763).
const LN2_N_HI: f64 = f64::from_bits((std::f64::consts::LN_2 / EXP_N as f64).to_bits() & !0x3ffff);
/// ln2/128 − `LN2_N_HI`.
const LN2_N_LO: f64 = (std::f64::consts::LN_2 / EXP_N as f64 - LN2_N_HI) + LN2_DD.1 / EXP_N as f64;
/// 1.5 · 2⁵²: adding it rounds a double of magnitude < 2⁵¹ to an integer (ties to even),
/// the integer then in the low bits of the sum.
const SHIFT: f64 = 6_755_399_441_055_744.0;

/// 2^(j/128) as (the double nearest, its relative tail (2^(j/128) − hi)/hi).
const EXP_TABLE: [(f64, f64); EXP_N] = {
    let mut t = [(0.0, 0.0); EXP_N];
    let mut j = 0;
    while j < EXP_N {
        let a = dd_mul(LN2_DD, Dd(j as f64 / EXP_N as f64, 0.0));
        let v = dd_exp(a);
        t[j] = (v.0, v.1 / v.0);
        j += 1;
    }
    t
};

/// eˣ by Tang's table-driven method (see the module's text): ≈ 0.51 ulp, no division.
/// Subnormal results are correct to 1 ulp; eˣ overflows to ∞ above 709.782712893384 and
/// is 0 below −745.1332191019412.
#[inline]
pub fn exp_tabled(x: f64) -> f64 {
    // |x| < 708 keeps 2^m normal; the rest (and NaN) goes the slow way, except the
    // underflow to 0 (a narrow facet distribution's far tail), which is common.
    // (|x|'s bits against 708's: NaN's are above ∞'s, which are above every finite's.)
    if x.abs().to_bits() >= 708.0f64.to_bits() {
        if x < -745.133_219_101_941_2 {
            return 0.0;
        }
        return exp_edge(x);
    }
    let (k, s, p) = exp_reduced(x);
    // 2^m with m = ⌊k/128⌋, added into the table value's exponent.
    let s = f64::from_bits(s.to_bits().wrapping_add(((k >> EXP_BITS) as u64) << 52));
    s + s * p
}

/// x = k ln2/128 + r: (k, 2^(j/128) with j = k mod 128, e^r (1 + tail) − 1).
#[inline(always)]
fn exp_reduced(x: f64) -> (i64, f64, f64) {
    let kd = x * INV_LN2_N + SHIFT;
    let k = kd.to_bits() as i64 - SHIFT.to_bits() as i64;
    let kd = kd - SHIFT;
    // x − k ln2/128: the first difference is exact (Sterbenz), the second rounds once.
    let r = (x - kd * LN2_N_HI) - kd * LN2_N_LO;
    let (hi, tail) = EXP_TABLE[(k as usize) & (EXP_N - 1)];
    let r2 = r * r;
    // eʳ − 1 = r + r²/2 + r³/6 + r⁴/24 + r⁵/120 (+ r⁶/720, < 2⁻⁶⁰).
    let p = tail + r + r2 * (0.5 + r * (1.0 / 6.0)) + r2 * r2 * (1.0 / 24.0 + r * (1.0 / 120.0));
    (k, hi, p)
}

/// exp for |x| ≥ 708, ±∞ and NaN: 2^m applied in two steps where it is not normal.
#[cold]
fn exp_edge(x: f64) -> f64 {
    if x.is_nan() {
        return x;
    }
    if x > 709.782_712_893_384 {
        return f64::INFINITY;
    }
    let (k, s, p) = exp_reduced(x);
    let m = k >> EXP_BITS;
    // 2^m = 2^(m − d) · 2^d, the first normal; the last product rounds once.
    let d: i64 = if m > 0 { 1 } else { -1000 };
    let s = f64::from_bits(s.to_bits().wrapping_add(((m - d) as u64) << 52));
    (s + s * p) * f64::from_bits(((1023 + d) as u64) << 52)
}

// ---- ln ----

const LN_BITS: u32 = 7;
const LN_N: usize = 1 << LN_BITS;
/// z's range starts here: 0x3fe6100000000000 ≈ 0.6895, half an interval (2⁴⁴ in the
/// bits) above 0x3fe6000000000000, so that 1.0 is the middle of an interval.
const LN_OFF: u64 = 0x3fe6_1000_0000_0000;
/// The interval that holds 1.0 (its c is exactly 1).
const LN_ONE: usize = ((1.0f64.to_bits() - LN_OFF) >> (52 - LN_BITS)) as usize;
/// ln2 to 42 significant bits, so that k · `LN2_HI` is exact for |k| ≤ 2¹¹.
const LN2_HI: f64 = f64::from_bits(std::f64::consts::LN_2.to_bits() & !0x7ff);
const LN2_LO: f64 = (std::f64::consts::LN_2 - LN2_HI) + LN2_DD.1;

/// One interval of z: 1/c (8 significant bits), c = 1/(1/c) as chi + clo, clo/c, and
/// ln c as hi + lo.
#[derive(Clone, Copy)]
struct LnEntry {
    invc: f64,
    chi: f64,
    clo_invc: f64,
    logc_hi: f64,
    logc_lo: f64,
}

const LN_TABLE: [LnEntry; LN_N] = {
    let zero = LnEntry {
        invc: 1.0,
        chi: 1.0,
        clo_invc: 0.0,
        logc_hi: 0.0,
        logc_lo: 0.0,
    };
    let mut t = [zero; LN_N];
    let mut i = 0;
    while i < LN_N {
        if i != LN_ONE {
            let lo = f64::from_bits(LN_OFF + ((i as u64) << (52 - LN_BITS)));
            let hi = f64::from_bits(LN_OFF + ((i as u64 + 1) << (52 - LN_BITS)));
            let center = 0.5 * (lo + hi);
            // 1/center rounded to 8 significant bits: (z − chi) has at most 45 (|z −
            // chi| < 2⁻⁷ on z's grid of 2⁻⁵³), so (z − chi) · invc is exact.
            let inv = (1.0 / center).to_bits();
            let invc = f64::from_bits((inv + (1 << 44)) & !((1 << 45) - 1));
            let chi = 1.0 / invc;
            // clo = (1 − chi · invc)/invc, with chi · invc exact (two_prod).
            let p = two_prod(chi, invc);
            let clo = ((1.0 - p.0) - p.1) / invc;
            let logc = dd_ln(two_sum(chi, clo));
            t[i] = LnEntry {
                invc,
                chi,
                clo_invc: clo * invc,
                logc_hi: logc.0,
                logc_lo: logc.1,
            };
        }
        i += 1;
    }
    t
};

/// ln x by Tang's table-driven method (see the module's text): ≈ 1 ulp, no division.
/// ln 0 = −∞, ln of a negative number or NaN is NaN, ln ∞ = ∞; subnormal x are exact
/// in their scaling.
#[inline]
pub fn ln_tabled(x: f64) -> f64 {
    let mut ix = x.to_bits();
    let mut k_adjust = 0i64;
    // x not in [2⁻¹⁰²², ∞): zero, subnormal, negative, ∞, NaN.
    if ix.wrapping_sub(0x0010_0000_0000_0000) >= 0x7ff0_0000_0000_0000 - 0x0010_0000_0000_0000 {
        match ln_edge(x) {
            Ok(y) => return y,
            Err(scaled) => {
                ix = scaled.to_bits();
                k_adjust = -52;
            }
        }
    }
    let tmp = ix.wrapping_sub(LN_OFF);
    let i = ((tmp >> (52 - LN_BITS)) as usize) & (LN_N - 1);
    let k = ((tmp as i64) >> 52) + k_adjust;
    let z = f64::from_bits(ix.wrapping_sub(tmp & (0xfff << 52)));
    let e = LN_TABLE[i];
    // r = z/c − 1 = (z − chi) invc − clo invc: the first product is exact.
    let r = (z - e.chi) * e.invc - e.clo_invc;
    let kd = k as f64;
    // k ln2 + ln c as w + w_err (exact: |k ln2_hi| ≥ |ln c| unless k = 0).
    let a = kd * LN2_HI;
    let w = a + e.logc_hi;
    let w_err = (a - w) + e.logc_hi;
    // hi + hi_err = w + r exactly (two-sum: r may exceed w).
    let hi = w + r;
    let rr = hi - w;
    let hi_err = (w - (hi - rr)) + (r - rr);
    let r2 = r * r;
    let r4 = r2 * r2;
    // ln(1 + r) − r = −r²/2 + r³/3 − … − r⁸/8, in Estrin's order (a shorter chain).
    let p = r2
        * ((-0.5 + r * (1.0 / 3.0))
            + r2 * (-0.25 + r * 0.2)
            + r4 * ((-1.0 / 6.0 + r * (1.0 / 7.0)) - r2 * 0.125));
    let lo = w_err + hi_err + (kd * LN2_LO + e.logc_lo) + p;
    hi + lo
}

/// ln for x outside [2⁻¹⁰²², ∞): its value, or x scaled by 2⁵² (a subnormal x) to go on.
#[cold]
fn ln_edge(x: f64) -> Result<f64, f64> {
    if x.is_nan() || x < 0.0 {
        Ok(f64::NAN)
    } else if x == 0.0 {
        Ok(f64::NEG_INFINITY)
    } else if x == f64::INFINITY {
        Ok(x)
    } else {
        Err(x * f64::from_bits((1023 + 52) << 52))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place of `want` (glibc's value, itself within
    /// 0.52 ulp of the true one).
    fn ulps(got: f64, want: f64) -> f64 {
        if got == want {
            return 0.0;
        }
        let ulp = f64::from_bits(want.abs().to_bits() + 1) - want.abs();
        (got - want).abs() / ulp
    }

    /// A reproducible stream of doubles (xorshift64*).
    fn stream(seed: u64) -> impl FnMut() -> f64 {
        let mut s = seed;
        move || {
            s ^= s >> 12;
            s ^= s << 25;
            s ^= s >> 27;
            (s.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn the_tables_hold_their_exact_values() {
        // 2^(j/128) against glibc's exp2 (< 1 ulp), and exactly where it is a power of two.
        for (j, &(hi, tail)) in EXP_TABLE.iter().enumerate() {
            let want = (j as f64 / 128.0).exp2();
            assert!(ulps(hi, want) <= 1.0, "2^({j}/128): {hi:e} vs {want:e}");
            assert!(tail.abs() <= f64::EPSILON / 2.0, "tail {j}: {tail:e}");
        }
        assert_eq!(EXP_TABLE[0], (1.0, 0.0));
        // 2^(64/128) = √2 = 1.41421356237309504880168872420969807…: hi is the double
        // nearest, 0x1.6a09e667f3bcdp0 = 1.41421356237309514547462185873883…, and the tail
        // (√2 − hi)/hi = −9.66729331345291e-17/1.41421356237309 = −6.8358086576619e-17.
        assert_eq!(EXP_TABLE[64].0, std::f64::consts::SQRT_2);
        let tail = EXP_TABLE[64].1;
        assert!(
            (tail - (-6.835_808_657_661_9e-17)).abs() < 1e-29,
            "{tail:e}"
        );
        // The log table: (chi + clo) invc = 1 to double-double precision; ln c against
        // glibc's ln chi + clo/chi.
        for (i, e) in LN_TABLE.iter().enumerate() {
            let p = two_prod(e.chi, e.invc);
            let off = (p.0 - 1.0) + p.1 + e.clo_invc;
            assert!(off.abs() < 1e-30, "{i}: (chi + clo) invc − 1 = {off:e}");
            let want = e.chi.ln() + e.clo_invc / e.invc / e.chi;
            assert!(
                ulps(e.logc_hi, want) <= 1.0,
                "ln c {i}: {:e} vs {want:e}",
                e.logc_hi
            );
            assert!(e.logc_lo.abs() <= e.logc_hi.abs() * f64::EPSILON, "{i}");
            let bits = e.invc.to_bits() & ((1 << 45) - 1);
            assert_eq!(bits, 0, "invc {i} has more than 8 significant bits");
        }
        assert_eq!(LN_TABLE[LN_ONE].invc, 1.0);
        assert_eq!(
            f64::from_bits(LN_OFF + ((LN_ONE as u64) << 45) + (1 << 44)),
            1.0
        );
    }

    #[test]
    fn exp_is_within_its_error_bound_of_glibc() {
        let mut next = stream(0x5eed);
        let mut worst: f64 = 0.0;
        for n in 0..4_000_000 {
            // The fitter's range (|x| ≲ 50) densely, and the whole domain.
            let u = next();
            let x = if n % 4 == 0 {
                (u - 0.5) * 1490.0
            } else {
                (u - 0.5) * 100.0
            };
            let got = exp_tabled(x);
            let want = x.exp();
            if want.is_normal() {
                worst = worst.max(ulps(got, want));
            } else if got != want {
                assert!((got - want).abs() <= f64::from_bits(1) * 2.0, "exp({x:e})");
            }
        }
        // glibc is within 0.52 ulp of the truth, this function within 0.51.
        assert!(worst <= 1.0, "exp: worst {worst} ulp");
        eprintln!("exp_tabled: worst {worst:.3} ulp from glibc");
    }

    #[test]
    fn ln_is_within_its_error_bound_of_glibc() {
        let mut next = stream(0x10_9e);
        let mut worst: f64 = 0.0;
        for n in 0..4_000_000 {
            let u = next();
            let x = match n % 4 {
                // near 1, where the cancellation would be
                0 => 1.0 + (u - 0.5) * 0.1,
                1 => (u * 1400.0 - 700.0).exp(),
                _ => u * 100.0,
            };
            let got = ln_tabled(x);
            let want = x.ln();
            worst = worst.max(ulps(got, want));
        }
        assert!(worst <= 1.5, "ln: worst {worst} ulp");
        eprintln!("ln_tabled: worst {worst:.3} ulp from glibc");
    }

    #[test]
    fn exact_values_and_the_edges() {
        assert_eq!(exp_tabled(0.0), 1.0);
        assert_eq!(exp_tabled(-0.0), 1.0);
        assert_eq!(exp_tabled(1.0), std::f64::consts::E);
        assert_eq!(exp_tabled(std::f64::consts::LN_2), 2.0);
        assert_eq!(exp_tabled(f64::INFINITY), f64::INFINITY);
        assert_eq!(exp_tabled(f64::NEG_INFINITY), 0.0);
        assert!(exp_tabled(f64::NAN).is_nan());
        assert_eq!(exp_tabled(709.79), f64::INFINITY);
        assert_eq!(exp_tabled(-746.0), 0.0);
        // e^709.78 = 1.7928227943945155e308 (glibc); the smallest subnormal 2⁻¹⁰⁷⁴ at
        // −744.44.
        assert!(ulps(exp_tabled(709.78), 709.78f64.exp()) <= 1.0);
        assert_eq!(exp_tabled(-744.44), f64::from_bits(1));
        assert!((exp_tabled(-720.0) - (-720.0f64).exp()).abs() <= f64::from_bits(1));
        assert_eq!(ln_tabled(1.0), 0.0);
        assert_eq!(ln_tabled(2.0), std::f64::consts::LN_2);
        assert_eq!(ln_tabled(0.5), -std::f64::consts::LN_2);
        assert_eq!(ln_tabled(std::f64::consts::E), 1.0);
        assert_eq!(ln_tabled(10.0), std::f64::consts::LN_10);
        assert_eq!(ln_tabled(0.0), f64::NEG_INFINITY);
        assert_eq!(ln_tabled(-0.0), f64::NEG_INFINITY);
        assert!(ln_tabled(-1.0).is_nan());
        assert!(ln_tabled(f64::NAN).is_nan());
        assert_eq!(ln_tabled(f64::INFINITY), f64::INFINITY);
        // The smallest subnormal: ln 2⁻¹⁰⁷⁴ = −1074 ln 2 = −744.4400719213812.
        assert_eq!(ln_tabled(f64::from_bits(1)), -744.440_071_921_381_2);
        assert_eq!(ln_tabled(f64::MAX), 709.782_712_893_384);
        // Near 1: ln(1 + 2⁻³⁰) = 2⁻³⁰ − 2⁻⁶¹ + …
        let x = 1.0 + 2f64.powi(-30);
        assert_eq!(ln_tabled(x), 2f64.powi(-30) - 2f64.powi(-61));
    }
}
