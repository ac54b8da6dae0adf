#!/usr/bin/env python3
"""scipy side of `cargo bench -p specula-fit --bench vs_scipy`.

Usage: python3 scipy_lm.py CASES.json

Reads the cases written by benches/vs_scipy.rs (same data, same starts,
same tolerances), fits each with scipy.optimize.least_squares(method='lm')
-- MINPACK lmder with x_scale='jac', the same algorithm and scaling as
specula-fit -- using the analytic Jacobians below, times each fit with
time.perf_counter (median of `samples` batches), and prints a JSON list of
results on stdout.

Adding a problem: add a function to MODELS with the same name as the
`model` field of the Rust case; it maps (b, X) to (f, J) where X is the
(m, n_predictors) array of predictors, f the model values (m,) and J the
(m, n_params) Jacobian of f.

Exit status 3 (with a message on stderr) if numpy/scipy are missing.
"""

import json
import math
import statistics
import sys
import time

try:
    import numpy as np
    from scipy.optimize import least_squares
except ImportError as exc:  # pragma: no cover
    print(f"scipy_lm.py: {exc}. Install with: pip install scipy numpy", file=sys.stderr)
    sys.exit(3)


def _misra1a(b, X):
    x = X[:, 0]
    e = np.exp(-b[1] * x)
    return b[0] * (1 - e), np.column_stack([1 - e, b[0] * x * e])


def _misra1b(b, X):
    x = X[:, 0]
    u = 1 + b[1] * x / 2
    return b[0] * (1 - u**-2), np.column_stack([1 - u**-2, b[0] * x * u**-3])


def _misra1d(b, X):
    x = X[:, 0]
    d = 1 + b[1] * x
    return b[0] * b[1] * x / d, np.column_stack([b[1] * x / d, b[0] * x / d**2])


def _chwirut1(b, X):
    x = X[:, 0]
    d = b[1] + b[2] * x
    f = np.exp(-b[0] * x) / d
    return f, np.column_stack([-x * f, -f / d, -x * f / d])


def _danwood(b, X):
    x = X[:, 0]
    p = x ** b[1]
    return b[0] * p, np.column_stack([p, b[0] * p * np.log(x)])


def _enso(b, X):
    x = X[:, 0]
    a0 = 2 * np.pi * x / 12
    a4 = 2 * np.pi * x / b[3]
    a7 = 2 * np.pi * x / b[6]
    s0, c0, s4, c4, s7, c7 = np.sin(a0), np.cos(a0), np.sin(a4), np.cos(a4), np.sin(a7), np.cos(a7)
    f = b[0] + b[1] * c0 + b[2] * s0 + b[4] * c4 + b[5] * s4 + b[7] * c7 + b[8] * s7
    J = np.column_stack([
        np.ones_like(x), c0, s0,
        (-b[4] * s4 + b[5] * c4) * (-a4 / b[3]), c4, s4,
        (-b[7] * s7 + b[8] * c7) * (-a7 / b[6]), c7, s7,
    ])
    return f, J


def _eckerle4(b, X):
    x = X[:, 0]
    z = (x - b[2]) / b[1]
    e = np.exp(-0.5 * z * z)
    J = np.column_stack([e / b[1], b[0] * e / b[1]**2 * (z * z - 1), b[0] * e / b[1]**2 * z])
    return b[0] / b[1] * e, J


def _gauss(b, X):
    x = X[:, 0]
    e1 = np.exp(-b[1] * x)
    u2, u3 = x - b[3], x - b[6]
    e2 = np.exp(-u2**2 / b[4]**2)
    e3 = np.exp(-u3**2 / b[7]**2)
    J = np.column_stack([
        e1, -b[0] * x * e1,
        e2, b[2] * e2 * 2 * u2 / b[4]**2, b[2] * e2 * 2 * u2**2 / b[4]**3,
        e3, b[5] * e3 * 2 * u3 / b[7]**2, b[5] * e3 * 2 * u3**2 / b[7]**3,
    ])
    return b[0] * e1 + b[2] * e2 + b[5] * e3, J


def _hahn1(b, X):
    x = X[:, 0]
    x2, x3 = x * x, x * x * x
    num = b[0] + b[1] * x + b[2] * x2 + b[3] * x3
    den = 1 + b[4] * x + b[5] * x2 + b[6] * x3
    f = num / den
    J = np.column_stack([1 / den, x / den, x2 / den, x3 / den, -f * x / den, -f * x2 / den, -f * x3 / den])
    return f, J


def _kirby2(b, X):
    x = X[:, 0]
    x2 = x * x
    num = b[0] + b[1] * x + b[2] * x2
    den = 1 + b[3] * x + b[4] * x2
    f = num / den
    return f, np.column_stack([1 / den, x / den, x2 / den, -f * x / den, -f * x2 / den])


def _lanczos(b, X):
    x = X[:, 0]
    cols, f = [], 0.0
    for t in range(3):
        e = np.exp(-b[2 * t + 1] * x)
        cols += [e, -b[2 * t] * x * e]
        f = f + b[2 * t] * e
    return f, np.column_stack(cols)


def _mgh17(b, X):
    x = X[:, 0]
    e4, e5 = np.exp(-x * b[3]), np.exp(-x * b[4])
    J = np.column_stack([np.ones_like(x), e4, e5, -b[1] * x * e4, -b[2] * x * e5])
    return b[0] + b[1] * e4 + b[2] * e5, J


def _nelson(b, X):
    # The response is log(y) (already transformed on the Rust side).
    x1, x2 = X[:, 0], X[:, 1]
    e = np.exp(-b[2] * x2)
    return b[0] - b[1] * x1 * e, np.column_stack([np.ones_like(x1), -x1 * e, b[1] * x1 * x2 * e])


def _rat42(b, X):
    x = X[:, 0]
    e = np.exp(b[1] - b[2] * x)
    d = 1 + e
    return b[0] / d, np.column_stack([1 / d, -b[0] * e / d**2, b[0] * x * e / d**2])


def _roszman1(b, X):
    x = X[:, 0]
    d = x - b[3]
    u = b[2] / d
    k = 1 / (np.pi * (1 + u * u))
    J = np.column_stack([np.ones_like(x), -x, -k / d, -k * b[2] / d**2])
    return b[0] - b[1] * x - np.arctan(u) / np.pi, J


def _paper_ln(b, tr_deg, exponential):
    """ln f of the paper's Eq. (2) model at theta_i = 30 deg, 1550 nm, s analyzer: specula-brdf's
    formula (V-cavity G, the printed normalization pi cos(ti) cos(tr) sin(ti + tr), real n)."""
    rho_d, rho_s, m, n = b
    ti = np.radians(30.0)
    tr = np.radians(tr_deg)
    theta0 = np.abs(ti + tr) / 2
    alpha = np.abs(ti - tr) / 2
    ci, cr, c0, ca = np.cos(ti), np.cos(tr), np.cos(theta0), np.cos(alpha)
    t2 = np.tan(alpha) ** 2
    if exponential:
        x = (m * m - 4) / 4
        integral = (x - 2 * np.log(m / 2)) / (4 * x * x)
        d = (1 / integral) / np.pi / (4 * t2 + m * m)
    else:
        d = np.exp(-t2 / (m * m)) * (1 + t2) ** 2 / (np.pi * m * m)
    g = np.clip(np.minimum(1.0, np.minimum(2 * ca * ci / c0, 2 * ca * cr / c0)), 0.0, None)
    w = np.sqrt(n * n - 1 + c0 * c0)
    rs = ((c0 - w) / (c0 + w)) ** 2
    norm = np.pi * ci * cr * 2 * np.sin(theta0) * c0
    with np.errstate(all="ignore"):
        return np.log(rho_d / np.pi + rho_s * rs * d * g / norm)


def _paper_ln_grad(b, X, exponential):
    """Value and central-difference Jacobian with specula-fit's step h = eps^(1/3)|p|."""
    tr = X[:, 0]
    f = _paper_ln(b, tr, exponential)
    cols = []
    for j in range(4):
        h = np.finfo(float).eps ** (1 / 3) * (abs(b[j]) if b[j] != 0 else 1.0)
        bp, bm = np.array(b, dtype=float), np.array(b, dtype=float)
        bp[j] += h
        bm[j] -= h
        cols.append((_paper_ln(bp, tr, exponential) - _paper_ln(bm, tr, exponential)) / (bp[j] - bm[j]))
    return f, np.column_stack(cols)


def _paper_beckmann(b, X):
    return _paper_ln_grad(b, X, False)


def _paper_exp(b, X):
    return _paper_ln_grad(b, X, True)


MODELS = {
    "Misra1a": _misra1a, "Misra1b": _misra1b, "Misra1d": _misra1d,
    "Chwirut1": _chwirut1, "DanWood": _danwood, "ENSO": _enso,
    "Eckerle4": _eckerle4, "Gauss1": _gauss, "Gauss2": _gauss,
    "Hahn1": _hahn1, "Kirby2": _kirby2,
    "Lanczos1": _lanczos, "Lanczos2": _lanczos, "Lanczos3": _lanczos,
    "MGH17": _mgh17, "Nelson": _nelson, "Rat42": _rat42, "Roszman1": _roszman1,
    # BRDF curves (log space, see vs_scipy.rs): one demo curve, two distributions.
    "paper_beckmann": _paper_beckmann, "paper_exp": _paper_exp,
}


# Values without the Jacobian, for models where computing both costs more than
# the values alone (the BRDF curves; the Rust side uses whole-curve values too).
VALUES = {
    "paper_beckmann": lambda b, X: _paper_ln(b, X[:, 0], False),
    "paper_exp": lambda b, X: _paper_ln(b, X[:, 0], True),
}


def run_case(case, settings):
    model = MODELS[case["model"]]
    values = VALUES.get(case["model"])
    X = np.asarray(case["x"], dtype=float)
    y = np.asarray(case["y"], dtype=float)

    def fun(b):
        return (values(b, X) if values else model(b, X)[0]) - y

    def jac(b):
        return model(b, X)[1]

    out = []
    for label, start in case["starts"]:
        b0 = np.asarray(start, dtype=float)
        n = len(b0)

        def fit():
            return least_squares(
                fun, b0, jac=jac, method="lm", x_scale="jac",
                ftol=settings["ftol"], xtol=settings["xtol"], gtol=settings["gtol"],
                max_nfev=settings["max_evals_per_param"] * (n + 1),
            )

        t0 = time.perf_counter()
        res = fit()
        t1 = time.perf_counter() - t0
        inner = max(1, int(settings["min_batch_seconds"] / max(t1, 1e-9)))
        samples = []
        for _ in range(settings["samples"]):
            t0 = time.perf_counter()
            for _ in range(inner):
                res = fit()
            samples.append((time.perf_counter() - t0) / inner)
        sse = float(np.sum(res.fun**2))
        out.append({
            "name": case["name"], "start": label,
            "seconds": statistics.median(samples),
            "sse": sse if math.isfinite(sse) else None,
            "nfev": int(res.nfev), "status": int(res.status),
            "params": [float(v) for v in res.x],
        })
    return out


def main():
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    with open(sys.argv[1], encoding="utf-8") as fh:
        spec = json.load(fh)
    results = []
    for case in spec["cases"]:
        results.extend(run_case(case, spec["settings"]))
    json.dump({"scipy": __import__("scipy").__version__, "results": results}, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
