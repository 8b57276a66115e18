"""Reference optimum of a quarter-car design problem (tests/comfort.rs,
`sqp_matches_the_quarter_car_reference_optimum`).

2-DOF quarter car (sprung mass ms on spring ks and damper cs, unsprung mass mu on a tire of
stiffness kt) driven by white-noise road *velocity* — an ISO 8608 road (waviness w = 2, class C,
G_d(n0) = 256e-6 m^3, n0 = 0.1 cycle/m) at speed V has the constant one-sided velocity PSD
G_v = (2 pi n0)^2 G_d(n0) V, i.e. noise intensity q = G_v / 2.

Closed forms (e.g. Crolla & Sharp; Hrovat 1997), with q the two-sided intensity:
    E[(zs - zu)^2] = (q/2) (ms + mu) / cs
    E[zs''^2]      = (q/2) (kt cs + ks^2 (ms + mu) / cs) / ms^2
checked here against scipy's Lyapunov solution. Design problem:
    minimise J = rms(zs'') over ks in [KS_LO, KS_HI], cs in [CS_LO, CS_HI]
    s.t. rms(zs - zu) <= T,  rms(kt (zu - zr)) / ((ms + mu) g) <= TIRE
J decreases with ks, so ks sits on its lower bound; in cs J is minimal at
cs0 = ks sqrt((ms + mu)/kt), and the travel limit needs cs >= (q/2)(ms + mu)/T^2, which is
active for the chosen T. The optimiser works on f = J/J(p0), g = rms_def/T - 1, so the
multiplier of the travel constraint is lambda = -(dJ/dcs / J0) / (dg/dcs) with
dg/dcs = -1/(2 cs) at the optimum. scipy SLSQP on the Lyapunov model confirms the optimum.
Writes tests/data/design_quarter_car.json.
"""
import json
import os

import numpy as np
from scipy.linalg import solve_continuous_lyapunov
from scipy.optimize import minimize

MS, MU, KT = 250.0, 35.0, 180000.0
G = 9.80665
GD0, N0, V = 256e-6, 0.1, 20.0
GV = (2 * np.pi * N0) ** 2 * GD0 * V
Q = GV / 2
KS_LO, KS_HI = 10000.0, 60000.0
CS_LO, CS_HI = 300.0, 6000.0
T = 0.0098
TIRE = 0.5
P0 = [30000.0, 2500.0]


def lyap(ks, cs):
    """(rms acc, rms deflection, rms tire load / static) from the Lyapunov equation."""
    # x = [zs - zu, zu - zr, vs, vu], input w = zr'
    a = np.array(
        [
            [0, 0, 1, -1],
            [0, 0, 0, 1],
            [-ks / MS, 0, -cs / MS, cs / MS],
            [ks / MU, -KT / MU, cs / MU, -cs / MU],
        ],
        dtype=float,
    )
    b = np.array([[0.0], [-1.0], [0.0], [0.0]])
    p = solve_continuous_lyapunov(a, -Q * b @ b.T)
    c = a[2:3, :]
    acc = float(np.sqrt((c @ p @ c.T)[0, 0]))
    dfl = float(np.sqrt(p[0, 0]))
    tire = float(KT * np.sqrt(p[1, 1]) / ((MS + MU) * G))
    return acc, dfl, tire


def closed(ks, cs):
    acc2 = (Q / 2) * (KT * cs + ks**2 * (MS + MU) / cs) / MS**2
    dfl2 = (Q / 2) * (MS + MU) / cs
    return np.sqrt(acc2), np.sqrt(dfl2)


for ks, cs in [(10000, 400), (30000, 2500), (60000, 6000), (15000, 1234)]:
    a1, d1, _ = lyap(ks, cs)
    a2, d2 = closed(ks, cs)
    assert abs(a1 / a2 - 1) < 1e-10 and abs(d1 / d2 - 1) < 1e-10, (a1, a2, d1, d2)

ks_opt = KS_LO
cs_opt = (Q / 2) * (MS + MU) / T**2
cs_free = ks_opt * np.sqrt((MS + MU) / KT)
assert CS_LO < cs_free < cs_opt < CS_HI  # the travel limit is what sets cs
j_opt, d_opt = closed(ks_opt, cs_opt)
tire_opt = lyap(ks_opt, cs_opt)[2]
assert tire_opt < TIRE
j0 = lyap(*P0)[0]
dj_dcs = (Q / 2) * (KT - ks_opt**2 * (MS + MU) / cs_opt**2) / (2 * MS**2 * j_opt)
dg_dcs = -1.0 / (2 * cs_opt)
lam = -(dj_dcs / j0) / dg_dcs
# dJ/dks at the optimum (> 0: the lower bound is active).
dj_dks = (Q / 2) * (2 * ks_opt * (MS + MU) / cs_opt) / (2 * MS**2 * j_opt)
assert dj_dks > 0

# Independent numerical check: SLSQP on the Lyapunov model in scaled variables.
lo = np.array([KS_LO, CS_LO])
hi = np.array([KS_HI, CS_HI])


def phys(z):
    return lo + z * (hi - lo)


res = minimize(
    lambda z: lyap(*phys(z))[0] / j0,
    (np.array(P0) - lo) / (hi - lo),
    method="SLSQP",
    bounds=[(0, 1), (0, 1)],
    constraints=[
        {"type": "ineq", "fun": lambda z: 1 - lyap(*phys(z))[1] / T},
        {"type": "ineq", "fun": lambda z: 1 - lyap(*phys(z))[2] / TIRE},
    ],
    options={"ftol": 1e-14, "maxiter": 500},
)
assert res.success, res
p_slsqp = phys(res.x)
assert abs(p_slsqp[0] - ks_opt) < 1e-6 * (KS_HI - KS_LO), p_slsqp
assert abs(p_slsqp[1] / cs_opt - 1) < 1e-6, (p_slsqp, cs_opt)

out = {
    "ms": MS,
    "mu": MU,
    "kt": KT,
    "g": G,
    "q": Q,
    "bounds": {"ks": [KS_LO, KS_HI], "cs": [CS_LO, CS_HI]},
    "travel_limit": T,
    "tire_load_fraction": TIRE,
    "p0": P0,
    "index_initial": j0,
    "optimum": {"ks": ks_opt, "cs": cs_opt},
    "index": float(j_opt),
    "travel_rms": float(d_opt),
    "tire_load": tire_opt,
    "travel_multiplier": float(lam),
    "slsqp": {"ks": float(p_slsqp[0]), "cs": float(p_slsqp[1])},
    "checks": [
        {"ks": ks, "cs": cs, "acc": lyap(ks, cs)[0], "travel": lyap(ks, cs)[1], "tire": lyap(ks, cs)[2]}
        for ks, cs in [(10000.0, 400.0), (30000.0, 2500.0), (60000.0, 6000.0)]
    ],
}
path = os.path.join(os.path.dirname(__file__), "..", "data", "design_quarter_car.json")
with open(path, "w") as f:
    json.dump(out, f, indent=1)
print(json.dumps(out, indent=1))
