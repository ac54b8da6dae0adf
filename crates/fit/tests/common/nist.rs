//! NIST StRD nonlinear-regression support shared by the native test, the
//! wasm test and the benchmark: a parser for the original `.dat` files and
//! hand-coded models (with analytic Jacobians) by dataset name. All numbers
//! (data, starts, certified values) come from the files.
#![allow(dead_code)]

use super::dd::Dd;
use specula_fit::{FitError, FitOptions, FitReport, JacobianMode, Model, Parameter};

macro_rules! dat {
    ($name:literal) => {
        (
            $name,
            include_str!(concat!("../data/nist-strd/", $name, ".dat")),
        )
    };
}

/// The 19 datasets, by name, with their file contents.
pub const FILES: [(&str, &str); 19] = [
    dat!("Misra1a"),
    dat!("Chwirut1"),
    dat!("Lanczos3"),
    dat!("Gauss1"),
    dat!("Gauss2"),
    dat!("DanWood"),
    dat!("Misra1b"),
    dat!("Kirby2"),
    dat!("Hahn1"),
    dat!("Nelson"),
    dat!("MGH17"),
    dat!("Lanczos1"),
    dat!("Lanczos2"),
    dat!("Misra1d"),
    dat!("Roszman1"),
    dat!("ENSO"),
    dat!("Eckerle4"),
    dat!("Rat42"),
    dat!("BoxBOD"),
];

/// A parsed NIST StRD dataset.
#[derive(Clone, Debug)]
pub struct NistProblem {
    pub name: String,
    /// Response, as in the file.
    pub y: Vec<f64>,
    /// Predictors, one row per observation.
    pub x: Vec<Vec<f64>>,
    pub starts: [Vec<f64>; 2],
    pub certified: Vec<f64>,
    pub certified_sd: Vec<f64>,
    pub certified_sse: f64,
    /// The data as printed in the file (`y`, then the predictors), for
    /// exact decimal parsing into double-double.
    pub text_rows: Vec<Vec<String>>,
}

fn num(s: &str) -> Result<f64, String> {
    s.parse::<f64>()
        .map_err(|e| format!("bad number {s:?}: {e}"))
}

/// Parses the NIST StRD format: the `bK = start1 start2 certified sd` block,
/// `Residual Sum of Squares:`, and the `Data: y x…` block.
pub fn parse(name: &str, text: &str) -> Result<NistProblem, String> {
    let mut starts = [Vec::new(), Vec::new()];
    let mut certified = Vec::new();
    let mut certified_sd = Vec::new();
    let mut sse = None;
    let mut y = Vec::new();
    let mut x = Vec::new();
    let mut in_data = false;
    let mut text_rows = Vec::new();
    for line in text.lines() {
        let t = line.trim();
        if in_data {
            if t.is_empty() {
                continue;
            }
            let v: Vec<f64> = t.split_whitespace().map(num).collect::<Result<_, _>>()?;
            if v.len() < 2 {
                return Err(format!("{name}: short data line {t:?}"));
            }
            y.push(v[0]);
            x.push(v[1..].to_vec());
            text_rows.push(t.split_whitespace().map(str::to_string).collect());
            continue;
        }
        if let Some(rest) = t.strip_prefix("Data:") {
            if rest.trim_start().starts_with('y') {
                in_data = true;
            }
            continue;
        }
        if let Some(rest) = t.strip_prefix("Residual Sum of Squares:") {
            sse = Some(num(rest.trim())?);
            continue;
        }
        // "b1 =   500   250   2.3894212918E+02  2.7070075241E+00"
        if let Some((lhs, rhs)) = t.split_once('=') {
            let lhs = lhs.trim();
            if lhs.len() >= 2
                && lhs.starts_with('b')
                && lhs[1..].chars().all(|c| c.is_ascii_digit())
            {
                let v: Vec<f64> = rhs.split_whitespace().map(num).collect::<Result<_, _>>()?;
                if v.len() != 4 {
                    return Err(format!("{name}: parameter line {t:?}"));
                }
                starts[0].push(v[0]);
                starts[1].push(v[1]);
                certified.push(v[2]);
                certified_sd.push(v[3]);
            }
        }
    }
    let certified_sse = sse.ok_or_else(|| format!("{name}: no residual sum of squares"))?;
    if y.is_empty() || certified.is_empty() {
        return Err(format!("{name}: no data or no parameters"));
    }
    Ok(NistProblem {
        name: name.to_string(),
        y,
        x,
        starts,
        certified,
        certified_sd,
        certified_sse,
        text_rows,
    })
}

/// All 19 datasets, parsed.
pub fn all() -> Vec<NistProblem> {
    FILES
        .iter()
        .map(|(n, t)| parse(n, t).unwrap_or_else(|e| panic!("{e}")))
        .collect()
}

/// Dataset `name`, parsed.
pub fn problem(name: &str) -> NistProblem {
    let (n, t) = FILES
        .iter()
        .find(|(n, _)| *n == name)
        .unwrap_or_else(|| panic!("no dataset {name}"));
    parse(n, t).unwrap_or_else(|e| panic!("{e}"))
}

/// Model function: returns `f(x; b)` and writes `∂f/∂b` into `g`.
pub type ModelFn = fn(&[f64], &[f64], &mut [f64]) -> f64;

const PI: f64 = core::f64::consts::PI;

/// The model expression of each dataset (from the file headers), with its
/// analytic gradient.
pub fn model_fn(name: &str) -> ModelFn {
    match name {
        // y = b1*(1-exp[-b2*x])
        "Misra1a" | "BoxBOD" => |x, b, g| {
            let e = (-b[1] * x[0]).exp();
            g[0] = 1.0 - e;
            g[1] = b[0] * x[0] * e;
            b[0] * (1.0 - e)
        },
        // y = b1 * (1-(1+b2*x/2)**(-2))
        "Misra1b" => |x, b, g| {
            let u = 1.0 + b[1] * x[0] / 2.0;
            g[0] = 1.0 - u.powi(-2);
            g[1] = b[0] * x[0] * u.powi(-3);
            b[0] * (1.0 - u.powi(-2))
        },
        // y = b1*b2*x*((1+b2*x)**(-1))
        "Misra1d" => |x, b, g| {
            let d = 1.0 + b[1] * x[0];
            g[0] = b[1] * x[0] / d;
            g[1] = b[0] * x[0] / (d * d);
            b[0] * b[1] * x[0] / d
        },
        // y = exp[-b1*x]/(b2+b3*x)
        "Chwirut1" => |x, b, g| {
            let x = x[0];
            let d = b[1] + b[2] * x;
            let f = (-b[0] * x).exp() / d;
            g[0] = -x * f;
            g[1] = -f / d;
            g[2] = -x * f / d;
            f
        },
        // y = b1*x**b2
        "DanWood" => |x, b, g| {
            let p = x[0].powf(b[1]);
            g[0] = p;
            g[1] = b[0] * p * x[0].ln();
            b[0] * p
        },
        // y = b1 + b2*cos(2 pi x/12) + b3*sin(2 pi x/12) + b5*cos(2 pi x/b4)
        //   + b6*sin(2 pi x/b4) + b8*cos(2 pi x/b7) + b9*sin(2 pi x/b7)
        "ENSO" => |x, b, g| {
            let x = x[0];
            let a0 = 2.0 * PI * x / 12.0;
            let a4 = 2.0 * PI * x / b[3];
            let a7 = 2.0 * PI * x / b[6];
            let (s0, c0) = a0.sin_cos();
            let (s4, c4) = a4.sin_cos();
            let (s7, c7) = a7.sin_cos();
            g[0] = 1.0;
            g[1] = c0;
            g[2] = s0;
            g[3] = (-b[4] * s4 + b[5] * c4) * (-a4 / b[3]);
            g[4] = c4;
            g[5] = s4;
            g[6] = (-b[7] * s7 + b[8] * c7) * (-a7 / b[6]);
            g[7] = c7;
            g[8] = s7;
            b[0] + b[1] * c0 + b[2] * s0 + b[4] * c4 + b[5] * s4 + b[7] * c7 + b[8] * s7
        },
        // y = (b1/b2) * exp[-0.5*((x-b3)/b2)**2]
        "Eckerle4" => |x, b, g| {
            let z = (x[0] - b[2]) / b[1];
            let e = (-0.5 * z * z).exp();
            g[0] = e / b[1];
            g[1] = b[0] * e / (b[1] * b[1]) * (z * z - 1.0);
            g[2] = b[0] * e / (b[1] * b[1]) * z;
            b[0] / b[1] * e
        },
        // y = b1*exp(-b2*x) + b3*exp(-(x-b4)**2/b5**2) + b6*exp(-(x-b7)**2/b8**2)
        "Gauss1" | "Gauss2" => |x, b, g| {
            let x = x[0];
            let e1 = (-b[1] * x).exp();
            let (u2, u3) = (x - b[3], x - b[6]);
            let e2 = (-(u2 * u2) / (b[4] * b[4])).exp();
            let e3 = (-(u3 * u3) / (b[7] * b[7])).exp();
            g[0] = e1;
            g[1] = -b[0] * x * e1;
            g[2] = e2;
            g[3] = b[2] * e2 * 2.0 * u2 / (b[4] * b[4]);
            g[4] = b[2] * e2 * 2.0 * u2 * u2 / b[4].powi(3);
            g[5] = e3;
            g[6] = b[5] * e3 * 2.0 * u3 / (b[7] * b[7]);
            g[7] = b[5] * e3 * 2.0 * u3 * u3 / b[7].powi(3);
            b[0] * e1 + b[2] * e2 + b[5] * e3
        },
        // y = (b1+b2*x+b3*x**2+b4*x**3) / (1+b5*x+b6*x**2+b7*x**3)
        "Hahn1" => |x, b, g| {
            let x = x[0];
            let (x2, x3) = (x * x, x * x * x);
            let num = b[0] + b[1] * x + b[2] * x2 + b[3] * x3;
            let den = 1.0 + b[4] * x + b[5] * x2 + b[6] * x3;
            let f = num / den;
            g[0] = 1.0 / den;
            g[1] = x / den;
            g[2] = x2 / den;
            g[3] = x3 / den;
            g[4] = -f * x / den;
            g[5] = -f * x2 / den;
            g[6] = -f * x3 / den;
            f
        },
        // y = (b1 + b2*x + b3*x**2) / (1 + b4*x + b5*x**2)
        "Kirby2" => |x, b, g| {
            let x = x[0];
            let x2 = x * x;
            let num = b[0] + b[1] * x + b[2] * x2;
            let den = 1.0 + b[3] * x + b[4] * x2;
            let f = num / den;
            g[0] = 1.0 / den;
            g[1] = x / den;
            g[2] = x2 / den;
            g[3] = -f * x / den;
            g[4] = -f * x2 / den;
            f
        },
        // y = b1*exp(-b2*x) + b3*exp(-b4*x) + b5*exp(-b6*x)
        "Lanczos1" | "Lanczos2" | "Lanczos3" => |x, b, g| {
            let x = x[0];
            let mut f = 0.0;
            for t in 0..3 {
                let e = (-b[2 * t + 1] * x).exp();
                g[2 * t] = e;
                g[2 * t + 1] = -b[2 * t] * x * e;
                f += b[2 * t] * e;
            }
            f
        },
        // y = b1 + b2*exp[-x*b4] + b3*exp[-x*b5]
        "MGH17" => |x, b, g| {
            let x = x[0];
            let e4 = (-x * b[3]).exp();
            let e5 = (-x * b[4]).exp();
            g[0] = 1.0;
            g[1] = e4;
            g[2] = e5;
            g[3] = -b[1] * x * e4;
            g[4] = -b[2] * x * e5;
            b[0] + b[1] * e4 + b[2] * e5
        },
        // log[y] = b1 - b2*x1 * exp[-b3*x2]
        "Nelson" => |x, b, g| {
            let e = (-b[2] * x[1]).exp();
            g[0] = 1.0;
            g[1] = -x[0] * e;
            g[2] = b[1] * x[0] * x[1] * e;
            b[0] - b[1] * x[0] * e
        },
        // y = b1 / (1+exp[b2-b3*x])
        "Rat42" => |x, b, g| {
            let e = (b[1] - b[2] * x[0]).exp();
            let d = 1.0 + e;
            g[0] = 1.0 / d;
            g[1] = -b[0] * e / (d * d);
            g[2] = b[0] * x[0] * e / (d * d);
            b[0] / d
        },
        // y = b1 - b2*x - arctan[b3/(x-b4)]/pi
        "Roszman1" => |x, b, g| {
            let x = x[0];
            let d = x - b[3];
            let u = b[2] / d;
            let k = 1.0 / (PI * (1.0 + u * u));
            g[0] = 1.0;
            g[1] = -x;
            g[2] = -k / d;
            g[3] = -k * b[2] / (d * d);
            b[0] - b[1] * x - u.atan() / PI
        },
        other => panic!("no model for {other}"),
    }
}

/// The response the model predicts (Nelson models `log y`).
pub fn response(name: &str, y: f64) -> f64 {
    if name == "Nelson" { y.ln() } else { y }
}

/// A NIST problem as a [`Model`].
#[derive(Debug)]
pub struct NistModel {
    pub f: ModelFn,
    pub x: Vec<Vec<f64>>,
    pub y: Vec<f64>,
    pub n: usize,
    /// Supply the analytic Jacobian.
    pub analytic: bool,
    /// `(x, y)` in double-double, when the residuals of a Lanczos model are
    /// evaluated in double-double (see [`NistModel::precise`]).
    pub dd_data: Option<Vec<(Dd, Dd)>>,
}

impl NistModel {
    pub fn new(p: &NistProblem, analytic: bool) -> Self {
        Self {
            f: model_fn(&p.name),
            x: p.x.clone(),
            y: p.y.iter().map(|&y| response(&p.name, y)).collect(),
            n: p.certified.len(),
            analytic,
            dd_data: None,
        }
    }

    /// The model of the certification test: as [`NistModel::new`], except
    /// that Lanczos1 — whose certified SSE (1.4e-25) lies below the f64
    /// rounding of its data and of `exp` — evaluates its residuals in
    /// double-double from the decimal text of the data file.
    pub fn precise(p: &NistProblem, analytic: bool) -> Self {
        let mut m = Self::new(p, analytic);
        if p.name == "Lanczos1" {
            m.dd_data = p
                .text_rows
                .iter()
                .map(|r| Some((Dd::parse(&r[1])?, Dd::parse(&r[0])?)))
                .collect();
        }
        m
    }
}

impl Model for NistModel {
    fn n_params(&self) -> usize {
        self.n
    }
    fn n_points(&self) -> usize {
        self.y.len()
    }
    fn residuals(&self, p: &[f64], out: &mut [f64]) {
        if let Some(data) = &self.dd_data {
            // y = b1*exp(-b2*x) + b3*exp(-b4*x) + b5*exp(-b6*x), in double-double.
            for (o, &(x, y)) in out.iter_mut().zip(data) {
                let mut f = y.neg();
                for t in 0..3 {
                    f = f.add(x.mul_f(-p[2 * t + 1]).exp().mul_f(p[2 * t]));
                }
                *o = f.to_f64();
            }
            return;
        }
        let mut g = [0.0; 16];
        for ((o, x), &y) in out.iter_mut().zip(&self.x).zip(&self.y) {
            *o = (self.f)(x, p, &mut g[..self.n]) - y;
        }
    }
    fn jacobian(&self, p: &[f64], out: &mut [f64]) -> bool {
        if !self.analytic {
            return false;
        }
        for (row, x) in out.chunks_exact_mut(self.n).zip(&self.x) {
            (self.f)(x, p, row);
        }
        true
    }
    fn observations(&self) -> Option<&[f64]> {
        Some(&self.y)
    }
}

/// Log relative error (NIST: `LRE = −log10(|est − cert|/|cert|)`), capped
/// at 11 (the certified values carry 11 significant digits).
pub fn lre(est: f64, cert: f64) -> f64 {
    if !est.is_finite() {
        return 0.0;
    }
    if est == cert {
        return 11.0;
    }
    let rel = if cert == 0.0 {
        est.abs()
    } else {
        ((est - cert) / cert).abs()
    };
    (-rel.log10()).clamp(0.0, 11.0)
}

/// Certification outcome of one fit.
#[derive(Debug)]
pub struct Cert {
    pub min_lre_params: f64,
    pub min_lre_sd: f64,
    pub lre_sse: f64,
    pub report: FitReport,
}

impl Cert {
    pub fn passes(&self) -> bool {
        self.min_lre_params >= 6.0 && self.min_lre_sd >= 3.0 && self.lre_sse >= 6.0
    }
}

pub fn params_from(p: &NistProblem, start: usize) -> Vec<Parameter> {
    p.starts[start]
        .iter()
        .enumerate()
        .map(|(i, &v)| Parameter::new(format!("b{}", i + 1), v))
        .collect()
}

/// Fits `p` from start `start` (0 or 1) with `opts` and compares the result
/// with the certified values. The fit is whatever the fitter returns for
/// those options, by its own criteria: there is no retry, and nothing here
/// looks at the certified values before the comparison.
pub fn certify(p: &NistProblem, start: usize, opts: &FitOptions) -> Result<Cert, FitError> {
    let model = NistModel::precise(
        p,
        opts.jacobian != JacobianMode::Central && opts.jacobian != JacobianMode::Forward,
    );
    let report = specula_fit::fit(&model, &params_from(p, start), None, opts)?;
    let values = report.values();
    let min_lre_params = values
        .iter()
        .zip(&p.certified)
        .map(|(&e, &c)| lre(e, c))
        .fold(f64::INFINITY, f64::min);
    let min_lre_sd = report
        .params
        .iter()
        .zip(&p.certified_sd)
        .map(|(fp, &c)| lre(fp.stderr.unwrap_or(f64::NAN), c))
        .fold(f64::INFINITY, f64::min);
    let lre_sse = lre(report.sse, p.certified_sse);
    Ok(Cert {
        min_lre_params,
        min_lre_sd,
        lre_sse,
        report,
    })
}
