"""Oracle analysis of the committed identification records (tests/data/ident_*.csv).

Independent of roadsim: for each of the three records written by ident_data.py this script

1. re-integrates the continuous-time rig-mode model with solve_ivp (DOP853, rtol 1e-10) at the
   true parameters and at +-h for every free parameter (central differences, h = 1e-4 |p|),
   giving the exact sensitivity matrix J (samples x channels x parameters) of the clean
   responses that the records were made from;
2. regenerates the exact Gaussian noise that ident_data.py added (same seed, same draw order:
   the excitation first, then one normal vector per channel of sigma_c = 1 % of the clean
   channel's r.m.s.);
3. applies the ideal estimator for that noise -- generalized least squares with the TRUE
   per-channel noise levels, linearized at the truth (exact to O(sigma^2) for 1 % noise):
   delta = (J_w^T J_w)^-1 J_w^T e_w,  cov = (J_w^T J_w)^-1,  J_w = J / sigma_c, e_w = e / sigma_c
   and writes, per parameter, the normalised error z = delta_j / sqrt(cov_jj) and the record's
   chi-square delta^T cov^-1 delta (chi-square with k degrees of freedom for a typical draw).

|z| > 1.96 means that even an estimator that knows the noise level exactly puts the truth
outside its 95 % interval for that parameter, for this noise realization: the committed
draw's coverage is a property of the draw, not of roadsim's weighting or error bars.

Run: python3 tests/reference/ident_oracle.py   (writes tests/data/ident_oracle.csv; ~2 min)
"""
import os
import sys

import numpy as np
from scipy.integrate import solve_ivp
from scipy.stats import chi2

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import ident_data as gen  # noqa: E402

FREE_BODY = ["iyy", "cg_x"]


def responses(body, corners, sensors, exc, channels, t):
    M, g, k, c, K, C = gen.assemble(body, corners)
    Minv = np.linalg.inv(M)

    def rhs(tt, y):
        u, du = gen.u_and_du(exc, np.array([tt]))
        f = g.T @ (k * u[:, 0] + c * du[:, 0])
        q, dq = y[:3], y[3:]
        return np.concatenate([dq, Minv @ (f - K @ q - C @ dq)])

    sol = solve_ivp(rhs, (0.0, t[-1]), np.zeros(6), method="DOP853", t_eval=t,
                    rtol=1e-10, atol=1e-13)
    assert sol.success
    q, dq = sol.y[:3], sol.y[3:]
    u, du = gen.u_and_du(exc, t)
    f = g.T @ (k[:, None] * u + c[:, None] * du)
    qdd = Minv @ (f - K @ q - C @ dq)
    resp = {"bounce": q[0], "pitch": q[1], "roll": q[2],
            "bounce_acc": qdd[0], "pitch_acc": qdd[1], "roll_acc": qdd[2]}
    for s in sensors:
        gs = np.array([1.0, -(s["x"] - body["cg_x"]), s["y"] - body["cg_y"]])
        resp[s["name"] + "_z"] = gs @ q
        resp[s["name"] + "_az"] = gs @ qdd
    return np.array([resp[ch] for ch in channels])


def free_params(body, corners):
    """(name, getter/setter) in roadsim's canonical order: body fields, then corners."""
    out = [("body." + key, ("body", key)) for key in FREE_BODY]
    for i, c in enumerate(corners):
        out.append(("corner.%s.spring" % c["name"], ("corner", i, "spring")))
        out.append(("corner.%s.damper" % c["name"], ("corner", i, "damper")))
    return out


def perturbed(body, corners, where, h):
    body = dict(body)
    corners = [dict(c) for c in corners]
    if where[0] == "body":
        body[where[1]] += h
    else:
        corners[where[1]][where[2]] += h
    return body, corners


def value(body, corners, where):
    return body[where[1]] if where[0] == "body" else corners[where[1]][where[2]]


def oracle(case, truth, channels, seed):
    _, body, corners, sensors = truth
    rng = np.random.default_rng(seed)
    exc = gen.excitation(len(corners), rng)
    n = int(round(gen.DURATION * gen.FS)) + 1
    t = np.arange(n) / gen.FS
    y0 = responses(body, corners, sensors, exc, channels, t)
    sig = np.sqrt(np.mean(y0 * y0, axis=1)) * 0.01
    noise = np.array([rng.normal(0.0, s, n) for s in sig])
    params = free_params(body, corners)
    cols = []
    for _, where in params:
        h = 1e-4 * abs(value(body, corners, where))
        bp, cp = perturbed(body, corners, where, h)
        bm, cm = perturbed(body, corners, where, -h)
        yp = responses(bp, cp, sensors, exc, channels, t)
        ym = responses(bm, cm, sensors, exc, channels, t)
        cols.append(((yp - ym) / (2.0 * h) / sig[:, None]).ravel())
    J = np.array(cols).T
    e = (noise / sig[:, None]).ravel()
    Q, R = np.linalg.qr(J)
    delta = np.linalg.solve(R, Q.T @ e)
    Rinv = np.linalg.inv(R)
    cov = Rinv @ Rinv.T
    z = delta / np.sqrt(np.diag(cov))
    x2 = float(delta @ np.linalg.solve(cov, delta))
    rows = [(case, name, z[j], x2, len(params), chi2.sf(x2, len(params)))
            for j, (name, _) in enumerate(params)]
    # J in physical units (samples of channel c stacked), clean responses, names
    J_phys = (J.reshape(len(channels), n, -1) * sig[:, None, None])
    return rows, J_phys, y0, [name for name, _ in params]


def standard_errors(J_phys, y0, levels):
    """Standard errors of the weighted least-squares estimates when channel c carries white
    noise of sigma_c = levels[c] * rms(clean_c):

    - gls: weights 1/sigma_c (the noise weighting with exact noise levels):
      sqrt(diag((A^T A)^-1)), A = J / sigma_c;
    - rms_true: weights 1/w_c with w_c the expected r.m.s. of the noisy channel about its mean
      (the default r.m.s. weighting), true spread by the sandwich
      (A^T A)^-1 A^T S A (A^T A)^-1, S = diag(sigma_c^2 / w_c^2);
    - rms_reported: what that weighting reports, s^2 (A^T A)^-1 with the expected residual
      variance E[s^2] = (sum_c N sigma_c^2/w_c^2 - tr(H S)) / (m - k)."""
    nc, n, k = J_phys.shape
    rms = np.sqrt(np.mean(y0 * y0, axis=1))
    sig = np.asarray(levels) * rms
    A = (J_phys / sig[:, None, None]).reshape(nc * n, k)
    _, R = np.linalg.qr(A)
    Ri = np.linalg.inv(R)
    gls = np.sqrt(np.diag(Ri @ Ri.T))
    w = np.sqrt(np.var(y0, axis=1) + sig ** 2)
    A = (J_phys / w[:, None, None]).reshape(nc * n, k)
    Q, R = np.linalg.qr(A)
    Ri = np.linalg.inv(R)
    cov0 = Ri @ Ri.T
    s2c = np.repeat((sig / w) ** 2, n)
    meat = A.T @ (A * s2c[:, None])
    true = np.sqrt(np.diag(cov0 @ meat @ cov0))
    trhs = np.sum(np.sum(Q * Q, axis=1) * s2c)
    es2 = (np.sum(s2c) - trhs) / (nc * n - k)
    reported = np.sqrt(es2 * np.diag(cov0))
    return gls, true, reported


if __name__ == "__main__":
    rows, J, y0, names = oracle("m151_acc", gen.m151_truth(),
                                ["bounce_acc", "pitch_acc", "roll_acc", "seat_az"], 151)
    rows += oracle("m656_acc", gen.m656_truth(), ["bounce_acc", "pitch_acc", "roll_acc"], 656)[0]
    rows += oracle("m151_disp", gen.m151_truth(),
                   ["bounce", "pitch", "roll", "seat_z", "seat_az"], 1510)[0]
    # Standard errors for the M151 acceleration record: equal 1 % noise on every channel, and
    # pitch_acc with 10 % (ten times the others' noise-to-signal ratio).
    path = os.path.join(gen.DATA, "ident_oracle_se.csv")
    with open(path, "w") as fh:
        fh.write("scenario,name,gls,rms_true,rms_reported\n")
        for label, levels in [("equal", [0.01] * 4), ("pitch10", [0.01, 0.10, 0.01, 0.01])]:
            gls, true, rep = standard_errors(J, y0, levels)
            for j, name in enumerate(names):
                fh.write("%s,%s,%.8g,%.8g,%.8g\n" % (label, name, gls[j], true[j], rep[j]))
            print(label, "rms weighting: true sd / reported se =",
                  np.round(true / rep, 3))
    path = os.path.join(gen.DATA, "ident_oracle.csv")
    with open(path, "w") as fh:
        fh.write("case,name,z,chi2,k,chi2_p\n")
        for r in rows:
            fh.write("%s,%s,%.6f,%.6f,%d,%.6g\n" % r)
    inside = sum(abs(r[2]) <= 1.96 for r in rows)
    print("truth inside +-1.96 sd (exact-sigma GLS): %d of %d" % (inside, len(rows)))
    for case in ["m151_acc", "m656_acc", "m151_disp"]:
        r = [x for x in rows if x[0] == case][0]
        print("%s: chi2 = %.2f on %d dof, p = %.4f" % (case, r[3], r[4], r[5]))
