"""Independent reference for the rig plant with non-linear corners (src/rig/plant.rs).

The M151 fixture on four servo-hydraulic actuators (default ActuatorParams) with every
non-linear corner key of CONTRACT.md's vehicle file active (tests/data/rig_plant_nonlinear.toml):
progressive springs (cubic term), bump stops with clearance and rate that engage, and
asymmetric dampers (rebound rate above the bump rate). The corner force on the body (up +) is
F = -k d - c d' - k3 d^3 + kb max(0, -d - db) - (cr - c) max(d', 0), with the extension
d = z_body - x_piston (src/vehicle/nonlinear.rs); the piston carries -F.
Each actuator is driven by an analytic drive d_i(t) = sum_j A_j sin(w_j t + phi_ij) *
(1 - exp(-(t/0.3)^2)), integrated by SciPy solve_ivp (DOP853, rtol 1e-10, atol 1e-13, max_step
0.2 ms so that the kinks of the bump stop and damper are resolved) and sampled at 500 Hz and at 1 kHz for 4 s.
Writes tests/data/rig_plant_nonlinear.csv (500 Hz) and rig_plant_nonlinear_1k.csv (1 kHz): t, d_fl..d_rr, a_fl..a_rr, bounce, pitch, roll,
seat_az, and the peak bump-stop penetration per corner on stdout.
"""
import os
import numpy as np
from scipy.integrate import solve_ivp

mass, ixx, iyy, cgx, cgy = 1050.0, 420.0, 1650.0, -1.02, 0.0
corners = [  # x, y, k, c, mu, k3, kb, db, cr
    (0.0, 0.668, 30000.0, 2400.0, 55.0, 4.0e7, 3.0e5, 0.004, 4000.0),
    (0.0, -0.668, 30000.0, 2400.0, 55.0, 4.0e7, 3.0e5, 0.004, 4000.0),
    (-2.159, 0.668, 33000.0, 2600.0, 60.0, 0.0, 3.0e5, 0.005, 4200.0),
    (-2.159, -0.668, 33000.0, 2600.0, 60.0, 0.0, 3.0e5, 0.005, 4200.0),
]
seat = (-0.95, 0.35)
A, M0, beta, V, Cl, bf, fv = 2.0e-3, 40.0, 1.0e9, 1.0e-3, 1.0e-10, 500.0, 100.0
Kv = 2 * np.pi * 18.0
tau = 1 / (2 * np.pi * fv)
cp = 4 * beta / V

amps = [0.008, 0.004, 0.001]
freqs = [1.3, 4.7, 11.0]
phases = [[0.0, 1.0, 2.0], [0.5, 1.7, 0.2], [1.1, 0.3, 2.5], [2.2, 2.9, 1.4]]


def drive(i, t):
    env = 1 - np.exp(-(t / 0.3) ** 2)
    return env * sum(a * np.sin(2 * np.pi * f * t + p) for a, f, p in zip(amps, freqs, phases[i]))


peak_pen = np.zeros(4)


def rhs(t, y, record=False):
    q, x, v, p = y[0:4], y[4:8], y[8:12], y[12:16]
    b, th, ph, vb, vth, vph = y[16:22]
    dy = np.zeros(22)
    fz = my = mx = 0.0
    for i, (cx, cy, k, c, mu, k3, kb, db, cr) in enumerate(corners):
        lx, ly = cx - cgx, cy - cgy
        d = (b - lx * th + ly * ph) - x[i]
        dd = (vb - lx * vth + ly * vph) - v[i]
        pen = max(0.0, -d - db)
        F = -k * d - c * dd - k3 * d**3 + kb * pen - (cr - c) * max(dd, 0.0)
        if record:
            peak_pen[i] = max(peak_pen[i], pen)
        dy[i] = (Kv * A * (drive(i, t) - x[i]) - q[i]) / tau
        dy[4 + i] = v[i]
        dy[8 + i] = (A * p[i] - F - bf * v[i]) / (M0 + mu)
        dy[12 + i] = cp * (q[i] - A * v[i] - Cl * p[i])
        fz += F
        my -= lx * F
        mx += ly * F
    dy[16:19] = [vb, vth, vph]
    dy[19] = fz / mass
    dy[20] = my / iyy
    dy[21] = mx / ixx
    return dy


here = os.path.dirname(__file__)
for rate, name in [(500.0, "rig_plant_nonlinear.csv"), (1000.0, "rig_plant_nonlinear_1k.csv")]:
    t = np.arange(0, int(4 * rate) + 1) / rate
    sol = solve_ivp(
        rhs, (0, t[-1]), np.zeros(22), method="DOP853", t_eval=t, rtol=1e-10, atol=1e-13,
        max_step=2e-4,
    )
    assert sol.success
    acc = np.array([rhs(tk, sol.y[:, k], True) for k, tk in enumerate(t)]).T
    with open(os.path.join(here, "..", "data", name), "w") as fh:
        fh.write("t,d_fl,d_fr,d_rl,d_rr,a_fl,a_fr,a_rl,a_rr,bounce,pitch,roll,seat_az\n")
        for k, tk in enumerate(t):
            d = [drive(i, tk) for i in range(4)]
            a = acc[8:12, k]
            b, th, ph = sol.y[16:19, k]
            ab, ath, aph = acc[19:22, k]
            saz = ab - (seat[0] - cgx) * ath + (seat[1] - cgy) * aph
            vals = [tk] + d + list(a) + [b, th, ph, saz]
            fh.write(",".join(f"{v:.12e}" for v in vals) + "\n")
print("peak bump-stop penetration per corner, m:", peak_pen)
