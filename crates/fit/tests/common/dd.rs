//! Minimal double-double arithmetic (Dekker 1971; Hida, Li & Bailey,
//! "Library for double-double and quad-double arithmetic", 2007), used only
//! to evaluate the Lanczos1 residuals: its certified residual sum of squares
//! (1.43e-25, residuals ~1e-13) is below the f64 rounding of the data and
//! of `exp`, so plain f64 residuals cannot reproduce it to 6 digits.
#![allow(dead_code)]

/// `hi + lo` with `|lo| <= ulp(hi)/2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dd(pub f64, pub f64);

fn quick_two_sum(a: f64, b: f64) -> Dd {
    let s = a + b;
    Dd(s, b - (s - a))
}

fn two_sum(a: f64, b: f64) -> Dd {
    let s = a + b;
    let bb = s - a;
    Dd(s, (a - (s - bb)) + (b - bb))
}

fn two_prod(a: f64, b: f64) -> Dd {
    let p = a * b;
    Dd(p, a.mul_add(b, -p))
}

impl Dd {
    pub fn from_f64(a: f64) -> Self {
        Dd(a, 0.0)
    }
    pub fn to_f64(self) -> f64 {
        self.0 + self.1
    }
    pub fn add(self, o: Dd) -> Dd {
        let s = two_sum(self.0, o.0);
        let t = two_sum(self.1, o.1);
        let s = quick_two_sum(s.0, s.1 + t.0);
        quick_two_sum(s.0, s.1 + t.1)
    }
    pub fn neg(self) -> Dd {
        Dd(-self.0, -self.1)
    }
    pub fn sub(self, o: Dd) -> Dd {
        self.add(o.neg())
    }
    pub fn mul(self, o: Dd) -> Dd {
        let p = two_prod(self.0, o.0);
        quick_two_sum(p.0, p.1 + (self.0 * o.1 + self.1 * o.0))
    }
    pub fn mul_f(self, b: f64) -> Dd {
        let p = two_prod(self.0, b);
        quick_two_sum(p.0, p.1 + self.1 * b)
    }
    pub fn div_f(self, b: f64) -> Dd {
        let q1 = self.0 / b;
        let p = two_prod(q1, b);
        let rem = ((self.0 - p.0) - p.1 + self.1) / b;
        quick_two_sum(q1, rem)
    }
    pub fn div(self, o: Dd) -> Dd {
        let q1 = self.0 / o.0;
        let r = self.sub(o.mul_f(q1));
        let q2 = r.0 / o.0;
        let r = r.sub(o.mul_f(q2));
        let q3 = r.0 / o.0;
        quick_two_sum(q1, q2).add(Dd(q3, 0.0))
    }

    /// Exact-to-dd decimal parsing of `[-]d.ddddE[+-]xx` (≤ 19 digits).
    pub fn parse(s: &str) -> Option<Dd> {
        let s = s.trim();
        let (neg, s) = match s.strip_prefix('-') {
            Some(r) => (true, r),
            None => (false, s.strip_prefix('+').unwrap_or(s)),
        };
        let (mant, exp) = match s.find(['e', 'E']) {
            Some(i) => (&s[..i], s[i + 1..].parse::<i32>().ok()?),
            None => (s, 0),
        };
        let (int, frac) = mant.split_once('.').unwrap_or((mant, ""));
        let digits = format!("{int}{frac}");
        let m: u64 = digits.parse().ok()?;
        let m_hi = m as f64;
        let m_lo = (i128::from(m) - m_hi as i128) as f64;
        let v = quick_two_sum(m_hi, m_lo);
        let p = exp - frac.len() as i32;
        if p.abs() > 22 {
            return None;
        }
        let ten = 10f64.powi(p.abs());
        let v = if p >= 0 { v.mul_f(ten) } else { v.div_f(ten) };
        Some(if neg { v.neg() } else { v })
    }

    /// `exp` in double-double: `exp(a) = 2^k · (exp(r/512))^512`,
    /// `r = a − k ln 2`, Taylor series for the reduced argument.
    pub fn exp(self) -> Dd {
        const LN2: Dd = Dd(core::f64::consts::LN_2, 2.319_046_813_846_299_6e-17);
        let k = (self.0 / LN2.0).round();
        let r = self.sub(LN2.mul_f(k));
        let s = Dd(r.0 / 512.0, r.1 / 512.0);
        let mut sum = Dd(1.0, 0.0);
        let mut term = Dd(1.0, 0.0);
        for i in 1..=14 {
            term = term.mul(s).div_f(f64::from(i));
            sum = sum.add(term);
        }
        for _ in 0..9 {
            sum = sum.mul(sum);
        }
        let scale = 2f64.powi(k as i32);
        Dd(sum.0 * scale, sum.1 * scale)
    }
}
