#!/usr/bin/env python3
"""scipy side of `cargo bench -p specula-fit --bench vs_scipy`.

Usage: python3 scipy_lm.py   (a server on stdin/stdout, driven by vs_scipy.rs)

The first line on stdin is the JSON of the cases written by benches/vs_scipy.rs
(same data, same starts, same tolerances) and the settings; it answers with
one line {"scipy": version}. Then each line on stdin asks for one round of
one fit, {"case": i, "start": j, "call": "like" | "default", "batches": k},
and it answers with one line: an untimed fit first (which sets the batch
size so that a batch lasts at least min_batch_seconds, and counts the
model's calls), then k batches timed with time.perf_counter; the answer
holds the k times per fit, the SSE, SciPy's own nfev and status, and the
calls: fun_calls (every call of the residual function, finite differences
included), jac_calls, and model_evals = fun_calls + the jac calls that
evaluated the model (not those that returned the Jacobian kept at the same
point). vs_scipy.rs sends the requests interleaved with its own timings of
the same fit, so both sides see the same load.

"call": "like" fits with scipy.optimize.least_squares(method='lm') --
MINPACK lmder with x_scale='jac', the same algorithm and scaling as
specula-fit -- using the analytic Jacobians below.

Adding a problem: add a function to MODELS with the same name as the
`model` field of the Rust case; it maps (b, X) to (f, J) where X is the
(m, n_predictors) array of predictors, f the model values (m,) and J the
(m, n_params) Jacobian of f. A model that prepares its predictors once (the
BRDF curves) goes in CURVES instead: X -> (values(b), jac(b), both(b)), where
both(b) = (values(b), jac(b)) from one pass.

For the CURVES the Jacobian is reused as specula-fit reuses it
(`Model::residuals_and_jacobian`): each residual evaluation computes the
values and the Jacobian together and keeps the Jacobian, and the jac call at
the same point returns it (MINPACK asks for the Jacobian only where it has
just evaluated the residuals); settings "reuse_jacobian": false (the bench's
VS_SCIPY_SEPARATE_JAC=1) calls values and jac separately instead.

"call": "default" fits the CURVES only (the others answer {"skipped": true})
the way the function is called when nothing but the method is given --
least_squares(fun, x0, method='lm'), where fun computes the values alone --
so with SciPy's defaults (as of SciPy 1.16 and in 1.17.1, read from its
least_squares): jac='2-point' (forward differences, computed by SciPy's
own VectorFunction in Python, one call of fun per column, and handed to
MINPACK lmder; SciPy no longer calls lmdif), x_scale=None, which for 'lm'
means x_scale='jac' (MINPACK's scaling by the Jacobian's column norms; it
was x_scale=1 before 1.16), ftol = xtol = gtol = 1e-8, max_nfev = 100 n.

Exit status 3 (with a message on stderr) if numpy/scipy are missing.
"""

import json
import math
import sys
import time
import warnings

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


def _paper_geometry(tr_deg):
    """What the paper's model needs of the curve's angles (theta_i = 30 deg): cos(theta0),
    tan^2(alpha), the V-cavity G over Eq. (2)'s denominator pi cos(ti) cos(tr) sin(ti + tr),
    cos^2(theta0) - 1 and a column of 1/pi."""
    ti = np.radians(30.0)
    tr = np.radians(tr_deg)
    theta0 = np.abs(ti + tr) / 2
    alpha = np.abs(ti - tr) / 2
    ci, cr, c0, ca = np.cos(ti), np.cos(tr), np.cos(theta0), np.cos(alpha)
    t2 = np.tan(alpha) ** 2
    g = np.clip(np.minimum(1.0, np.minimum(2 * ca * ci / c0, 2 * ca * cr / c0)), 0.0, None)
    g_norm = g / (np.pi * ci * cr * 2 * np.sin(theta0) * c0)
    return c0, t2, g_norm, c0 * c0 - 1, np.full_like(t2, 1 / np.pi)


def _paper_curve(X, exponential, once):
    """(values, jac) of ln f of the paper's Eq. (2) model over the curve X at theta_i = 30 deg,
    1550 nm, s analyzer: specula-brdf's formula (V-cavity G, the printed normalization
    pi cos(ti) cos(tr) sin(ti + tr), real n); `jac` is the analytic Jacobian
    d ln f / d(rho_d, rho_s, m, n), the same derivatives as specula-brdf's
    `eval_scan_with_gradient`. With `once` the angles (`_paper_geometry`) are computed once
    per curve, as the Rust side does with an `InPlaneScan`; without, in every call, as the
    Rust side does with `eval_in_plane_scan`."""
    geometry = _paper_geometry(X[:, 0]) if once else None

    def terms(b, want_jac, want_values=False):
        c0, t2, g_norm, c02m1, inv_pi = geometry if once else _paper_geometry(X[:, 0])
        rho_d, rho_s, m, n = b
        if exponential:
            x = (m * m - 4) / 4
            lg = 2 * np.log(m / 2)
            q = 4 * t2 + m * m
            d = (4 * x * x / (x - lg)) / np.pi / q
        else:
            d = np.exp(-t2 / (m * m)) * (1 + t2) ** 2 / (np.pi * m * m)
        w = np.sqrt(n * n + c02m1)
        r = (c0 - w) / (c0 + w)
        rs = r * r
        dg_norm = d * g_norm
        with np.errstate(all="ignore"):
            f = rho_d / np.pi + rho_s * rs * dg_norm
            if not want_jac:
                return np.log(f)
            if exponential:
                # d ln D/dm = d ln c/dm - 2m/(4 t2 + m^2), d ln c/dm = -(m/2) I'(x)/I(x).
                dlnd = -0.5 * m * (x * x / (m * m / 4) - 2 * (x - lg)) / (x * (x - lg)) - 2 * m / q
            else:
                dlnd = 2 * (t2 / (m * m) - 1) / m
            # dR_s/dn = 2 r dr/dw dw/dn, dr/dw = -2 c0/(c0 + w)^2, dw/dn = n/w.
            drs = -4 * n * r * c0 / ((c0 + w) ** 2 * w)
            sd = rho_s * dg_norm
            J = np.column_stack([inv_pi, rs * dg_norm, sd * rs * dlnd, sd * drs]) / f[:, None]
            return (np.log(f), J) if want_values else J

    return (lambda b: terms(b, False)), (lambda b: terms(b, True)), (lambda b: terms(b, True, True))


MODELS = {
    "Misra1a": _misra1a, "Misra1b": _misra1b, "Misra1d": _misra1d,
    "Chwirut1": _chwirut1, "DanWood": _danwood, "ENSO": _enso,
    "Eckerle4": _eckerle4, "Gauss1": _gauss, "Gauss2": _gauss,
    "Hahn1": _hahn1, "Kirby2": _kirby2,
    "Lanczos1": _lanczos, "Lanczos2": _lanczos, "Lanczos3": _lanczos,
    "MGH17": _mgh17, "Nelson": _nelson, "Rat42": _rat42, "Roszman1": _roszman1,
}


# Models that prepare a curve once: X -> (values(b), jac(b)). The BRDF curves (log space, see
# vs_scipy.rs): one demo curve, two distributions.
CURVES = {
    "paper_beckmann": lambda X: _paper_curve(X, False, False),
    "paper_exp": lambda X: _paper_curve(X, True, False),
    "paper_beckmann_once": lambda X: _paper_curve(X, False, True),
    "paper_exp_once": lambda X: _paper_curve(X, True, True),
}


def prepare(case, settings, call):
    """fit(b0) -> result of one fit of `case` from b0, and the counters of the model's
    calls it makes: [calls of fun, calls of jac, calls of jac that evaluated the model]
    (a jac call that returns the Jacobian kept by fun at the same point evaluates
    nothing). Every call of fun counts, the finite-difference calls of SciPy's
    jac='2-point' included. None if the case is not fitted that way."""
    X = np.asarray(case["x"], dtype=float)
    y = np.asarray(case["y"], dtype=float)
    calls = [0, 0, 0]
    if call == "default":
        if case["model"] not in CURVES:
            return None
        values, _, _ = CURVES[case["model"]](X)

        def fun(b):
            calls[0] += 1
            return values(b) - y

        def fit(b0):
            return least_squares(fun, b0, method="lm")

        return fit, calls
    if case["model"] in CURVES:
        values, jac_alone, both = CURVES[case["model"]](X)
        if settings.get("reuse_jacobian", True):
            kept = {}

            def fun(b):
                calls[0] += 1
                v, J = both(b)
                kept["x"], kept["J"] = b.copy(), J
                return v - y

            def jac(b):
                calls[1] += 1
                if "x" in kept and np.array_equal(kept["x"], b):
                    return kept["J"]
                calls[2] += 1
                return jac_alone(b)
        else:
            def fun(b):
                calls[0] += 1
                return values(b) - y

            def jac(b):
                calls[1] += 1
                calls[2] += 1
                return jac_alone(b)
    else:
        model = MODELS[case["model"]]

        def fun(b):
            calls[0] += 1
            return model(b, X)[0] - y

        def jac(b):
            calls[1] += 1
            calls[2] += 1
            return model(b, X)[1]

    def fit(b0):
        return least_squares(
            fun, b0, jac=jac, method="lm", x_scale="jac",
            ftol=settings["ftol"], xtol=settings["xtol"], gtol=settings["gtol"],
            max_nfev=settings["max_evals_per_param"] * (len(b0) + 1),
        )

    return fit, calls


def run_fit(prepared, start, settings, batches):
    """One round of one fit: an untimed fit (which sets the batch size and counts the
    model's calls), then `batches` timed batches of fits."""
    fit, calls = prepared
    b0 = np.asarray(start, dtype=float)
    calls[:] = [0, 0, 0]
    t0 = time.perf_counter()
    res = fit(b0)
    t1 = time.perf_counter() - t0
    fun_calls, jac_calls, jac_evals = calls
    inner = max(1, int(settings["min_batch_seconds"] / max(t1, 1e-9)))
    samples = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(inner):
            res = fit(b0)
        samples.append((time.perf_counter() - t0) / inner)
    sse = float(np.sum(res.fun**2))
    return {
        "samples": samples,
        "sse": sse if math.isfinite(sse) else None,
        "nfev": int(res.nfev), "status": int(res.status),
        "fun_calls": fun_calls, "jac_calls": jac_calls,
        "model_evals": fun_calls + jac_evals,
        "params": [float(v) for v in res.x],
    }


def main():
    if len(sys.argv) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    # Trial steps with invalid parameters (log of a negative number) are rejected by the
    # solver; their RuntimeWarnings would only clutter the bench's output.
    warnings.simplefilter("ignore", RuntimeWarning)
    spec = json.loads(sys.stdin.readline())
    settings, cases = spec["settings"], spec["cases"]
    print(json.dumps({"scipy": __import__("scipy").__version__}), flush=True)
    prepared = {}
    for line in sys.stdin:
        if not line.strip():
            continue
        req = json.loads(line)
        key = (req["case"], req["call"])
        if key not in prepared:
            prepared[key] = prepare(cases[req["case"]], settings, req["call"])
        if prepared[key] is None:
            out = {"skipped": True}
        else:
            start = cases[req["case"]]["starts"][req["start"]][1]
            out = run_fit(prepared[key], start, settings, req["batches"])
        print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
