"""Independent reference for the terrain-path comfort index and its sensitivities
(src/sensitivity/vehicle.rs, `TerrainDesign`; tests/comfort.rs,
`terrain_path_index_and_elasticities_match_the_scipy_reference`).

The full model of the M151 fixture (rigid body bounce/pitch/roll about the CG, four unsprung
masses on point-follower tires with linear springs and damping, as in terrain_bump.py) drives
over a smooth two-track multisine road, tapered to zero at both ends, at 10 m/s. The seat's
vertical acceleration is weighted by the ISO 2631-1 Wk filter (the analog sections of
comfort_multisine.py, integrated as extra ODE states), all by SciPy solve_ivp (DOP853,
rtol 1e-10), sampled at 1 kHz on roadsim's traverse grid. J = r.m.s. of the weighted
acceleration over the samples; elasticities (dJ/dp)(p/J) by central differences of J with
roadsim's relative steps, 1e-2 (its gradient) and 5e-3 (its check column), the model
re-integrated for every value.

The reference integrates the analytic road; roadsim reads its samples every 5 mm
(tests/data/terrain_comfort_profile.csv) and interpolates them by PCHIP. The tire deflection never reaches zero
(no lift-off), so the static loads do not enter the dynamics.

Run: python3 tests/reference/terrain_comfort.py
Writes tests/data/terrain_comfort_profile.csv and tests/data/terrain_comfort.json.
"""
import copy
import json
import math
import os
import sys

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, os.path.dirname(__file__))
from comfort_multisine import cascade_rhs, sections  # noqa: E402

HERE = os.path.dirname(__file__)
DATA = os.path.join(HERE, "..", "data")

NOMINAL = {
    "mass": 1050.0,
    "ixx": 420.0,
    "iyy": 1650.0,
    "cgx": -1.02,
    "cgy": 0.0,
    # name, x, y, spring, damper, unsprung, kt, ct
    "corners": [
        ["fl", 0.0, 0.668, 30000.0, 2400.0, 55.0, 200000.0, 100.0],
        ["fr", 0.0, -0.668, 30000.0, 2400.0, 55.0, 200000.0, 100.0],
        ["rl", -2.159, 0.668, 33000.0, 2600.0, 60.0, 200000.0, 100.0],
        ["rr", -2.159, -0.668, 33000.0, 2600.0, 60.0, 200000.0, 100.0],
    ],
}
SEAT = (-0.95, 0.35)
SPEED = 10.0
RATE = 1000.0
STEPS = {"elasticity": 1e-2, "elasticity_fd": 5e-3}  # roadsim's gradient and check steps
# (roadsim name, setter)
PARAMS = [
    ("body.mass", lambda v, x: v.__setitem__("mass", x), lambda v: v["mass"]),
    ("corner.fl.spring", lambda v, x: v["corners"][0].__setitem__(3, x), lambda v: v["corners"][0][3]),
    ("corner.fl.unsprung_mass", lambda v, x: v["corners"][0].__setitem__(5, x),
     lambda v: v["corners"][0][5]),
    ("corner.fl.tire_stiffness", lambda v, x: v["corners"][0].__setitem__(6, x),
     lambda v: v["corners"][0][6]),
    ("corner.rl.tire_stiffness", lambda v, x: v["corners"][2].__setitem__(6, x),
     lambda v: v["corners"][2][6]),
]

# The road: 60 m, two independent multisine tracks (amplitude roughly proportional to
# wavelength, as on a real road), with a 3 m raised-cosine taper at each end. The reference
# integrates the analytic road (value and slope); roadsim reads its 5 mm samples and
# interpolates them by PCHIP (an O(h^3) difference, about 1e-5 of the road here).
LENGTH, RAMP = 60.0, 3.0
X = np.arange(0, 12001) * 0.005
WAVES = [(8.0, 6e-3), (4.0, 3e-3), (2.5, 2e-3), (1.5, 1.2e-3), (0.9, 0.7e-3)]
PHASES = {"left": [0.3, 1.7, 4.1, 2.2, 5.5], "right": [2.9, 0.4, 1.2, 3.8, 0.9]}


def track(side, x):
    """(z, dz/dx) of a track at x (m)."""
    if x <= 0.0 or x >= LENGTH:
        return 0.0, 0.0
    z = dz = 0.0
    for (lam, a), p in zip(WAVES, PHASES[side]):
        k = 2 * math.pi / lam
        z += a * (math.sin(k * x + p) - math.sin(p))
        dz += a * k * math.cos(k * x + p)
    if x < RAMP:
        w, dw = 0.5 * (1 - math.cos(math.pi * x / RAMP)), 0.5 * math.pi / RAMP * math.sin(math.pi * x / RAMP)
    elif x > LENGTH - RAMP:
        r = LENGTH - x
        w, dw = 0.5 * (1 - math.cos(math.pi * r / RAMP)), -0.5 * math.pi / RAMP * math.sin(math.pi * r / RAMP)
    else:
        w, dw = 1.0, 0.0
    return w * z, dw * z + w * dz


WK = sections("wk")


def index(v):
    corners = v["corners"]
    mass, ixx, iyy, cgx, cgy = v["mass"], v["ixx"], v["iyy"], v["cgx"], v["cgy"]
    xfront = max(c[1] for c in corners)
    behind = [xfront - c[1] for c in corners]
    duration = (LENGTH + max(behind)) / SPEED
    n = int(np.floor(duration * RATE * (1 + 1e-12))) + 1
    t_eval = np.arange(n) / RATE
    lxs, lys = SEAT[0] - cgx, SEAT[1] - cgy

    def road(i, t):
        z, dz = track("left" if corners[i][2] > 0 else "right", SPEED * t - behind[i])
        return z, SPEED * dz

    def body(t, y):
        b, th, ph = y[0:3]
        zu = y[3:7]
        vb, vth, vph = y[7:10]
        vu = y[10:14]
        dy = np.zeros(14)
        fz = my = mx = 0.0
        for i, (_, cx, cy, k, c, mu, kt, ct) in enumerate(corners):
            lx, ly = cx - cgx, cy - cgy
            zr_, vr_ = road(i, t)
            d = zu[i] - (b - lx * th + ly * ph)
            dd = vu[i] - (vb - lx * vth + ly * vph)
            fs = k * d + c * dd
            # tire force minus its static value (linear spring, never lifting off here)
            ft = kt * (zr_ - zu[i]) + ct * (vr_ - vu[i])
            dy[3 + i] = vu[i]
            dy[10 + i] = (ft - fs) / mu
            fz += fs
            my -= lx * fs
            mx += ly * fs
        dy[0:3] = [vb, vth, vph]
        dy[7] = fz / mass
        dy[8] = my / iyy
        dy[9] = mx / ixx
        seat = dy[7] - lxs * dy[8] + lys * dy[9]
        return dy, seat

    state = {}

    def seat_input(t):
        return state["seat"]

    wk, nw = cascade_rhs(WK, seat_input)

    def rhs(t, y):
        dy, seat = body(t, y[:14])
        state["seat"] = seat
        dw, _ = wk(t, y[14:])
        return np.concatenate([dy, dw])

    sol = solve_ivp(rhs, (0, t_eval[-1]), np.zeros(14 + nw), method="DOP853", t_eval=t_eval,
                    rtol=1e-10, atol=1e-13, max_step=1e-3)
    assert sol.success, sol.message
    aw = np.empty(n)
    for k, t in enumerate(t_eval):
        _, seat = body(t, sol.y[:14, k])
        state["seat"] = seat
        aw[k] = wk(t, sol.y[14:, k])[1]
    # The tires never lift off: the dynamic tire load stays well below the static one
    # (about 3.0 kN rear, 3.3 kN front by the lever rule).
    for i, c in enumerate(corners):
        zr = np.array([road(i, t)[0] for t in t_eval])
        dyn = np.abs(c[6] * (zr - sol.y[3 + i]))
        assert dyn.max() < 2500.0, (c[0], dyn.max())
    return float(np.sqrt(np.mean(aw**2))), n


def main():
    with open(os.path.join(DATA, "terrain_comfort_profile.csv"), "w") as fh:
        fh.write("x,z_left,z_right\n")
        for x in X:
            fh.write(f"{x:.3f},{track('left', x)[0]:.15e},{track('right', x)[0]:.15e}\n")

    j0, n = index(NOMINAL)
    out = {"speed": SPEED, "rate": RATE, "samples": n, "steps": STEPS, "index": j0,
           "parameters": []}
    for name, setter, getter in PARAMS:
        p0 = getter(NOMINAL)
        row = {"name": name, "nominal": p0}
        for key, step in STEPS.items():
            h = step * p0
            vals = []
            for x in (p0 + h, p0 - h):
                v = copy.deepcopy(NOMINAL)
                setter(v, x)
                vals.append(index(v)[0])
            row[key] = (vals[0] - vals[1]) / (2 * h) * p0 / j0
        out["parameters"].append(row)
        print(row, flush=True)
    print("J0", j0, "samples", n)
    with open(os.path.join(DATA, "terrain_comfort.json"), "w") as fh:
        json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
