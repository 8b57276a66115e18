"""Reference profile-likelihood intervals for roadsim's `ident::profile` (unit tests).

A deliberately non-linear problem with few, noisy points, so that profile intervals differ
visibly from the Student-t (Wald) ones: y = a exp(-b t) + c at 15 times in [0, 3] s, truth
(a, b, c) = (2, 1.3, 0.3), seeded Gaussian noise of 0.15.  scipy's least_squares (tolerances
1e-15) fits all three; the profile t statistic of parameter j (Venables & Ripley, MASS 8.4;
R's confint.nls) is tau(v) = sign(v - theta_j) sqrt(S(v) - S_hat) / s, with S(v) the sum of
squares minimised over the other parameters at theta_j = v and s^2 = S_hat / (n - 3); the 95 %
interval ends are the roots of |tau| = t_0.975(n - 3) (brentq, xtol 1e-13).

Run: python3 tests/reference/ident_profile.py   (writes tests/data/ident_profile.json)
"""
import json
import os

import numpy as np
from scipy.optimize import brentq, least_squares
from scipy.stats import t as student_t

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "..", "data", "ident_profile.json")

rng = np.random.default_rng(42)
T = np.linspace(0.0, 3.0, 15)
TRUTH = np.array([2.0, 1.3, 0.3])
Y = TRUTH[0] * np.exp(-TRUTH[1] * T) + TRUTH[2] + rng.normal(0.0, 0.15, T.size)
TOL = dict(xtol=1e-15, ftol=1e-15, gtol=1e-15, method="lm", max_nfev=100000)


def res(p):
    return p[0] * np.exp(-p[1] * T) + p[2] - Y


def jac(p):
    e = np.exp(-p[1] * T)
    return np.column_stack([e, -p[0] * T * e, np.ones_like(T)])


fit = least_squares(res, [1.0, 1.0, 0.0], jac=jac, **TOL)
p_hat = fit.x
s_hat = float(np.sum(fit.fun ** 2))
n, k = T.size, 3
s2 = s_hat / (n - k)
tq = student_t.ppf(0.975, n - k)
J = jac(p_hat)
cov = s2 * np.linalg.inv(J.T @ J)
se = np.sqrt(np.diag(cov))


def profile_s(j, v, start):
    others = [i for i in range(k) if i != j]

    def r(q):
        p = np.empty(k)
        p[j] = v
        p[others] = q
        return res(p)

    def jq(q):
        p = np.empty(k)
        p[j] = v
        p[others] = q
        return jac(p)[:, others]

    out = least_squares(r, start[others], jac=jq, **TOL)
    return float(np.sum(out.fun ** 2))


def tau(j, v):
    d = max(profile_s(j, v, p_hat) - s_hat, 0.0)
    return np.sign(v - p_hat[j]) * np.sqrt(d / s2)


params = []
for j, name in enumerate(["a", "b", "c"]):
    lo = brentq(lambda v: tau(j, v) + tq, p_hat[j] - 8 * se[j], p_hat[j], xtol=1e-13)
    hi = brentq(lambda v: tau(j, v) - tq, p_hat[j], p_hat[j] + 8 * se[j], xtol=1e-13)
    params.append(dict(name=name, value=p_hat[j], std_error=se[j],
                       ci95=[p_hat[j] - tq * se[j], p_hat[j] + tq * se[j]],
                       profile_ci95=[lo, hi]))
    print("%s: %.6f  wald [%.6f, %.6f]  profile [%.6f, %.6f]"
          % (name, p_hat[j], p_hat[j] - tq * se[j], p_hat[j] + tq * se[j], lo, hi))

with open(OUT, "w") as fh:
    json.dump(dict(t=T.tolist(), y=Y.tolist(), truth=TRUTH.tolist(), sum_sq=s_hat, t95=tq,
                   parameters=params), fh, indent=1)
