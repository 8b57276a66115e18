#!/usr/bin/env python3
"""Independent reference for `simulate` with stiff bump stops (tests/vehicle.rs).

A half car on the centre line (tests/data/vehicle_stiff_stop.toml: 600 kg, pitch inertia
900 kg m^2, corners 2.5 m apart, springs 25 and 28 kN/m, dampers 1500 and 1700 N s/m with
rebound 2500 and 3000, a cubic front spring, bump stops 10 and 12 mm from equilibrium at
3e6 N/m: 120 times the springs) driven by analytic spindle inputs hard enough to push 11 mm
into the stops. The model is written here from the corner law in the README (force on the
body, up +, at extension d = z - a*pitch - u and rate dd: -k d - k3 d^3 + kb max(0, -d - db)
- c dd, with c the rebound rate when dd > 0), summed over the corners; integrated with
scipy's DOP853 (rtol 1e-11, atol 1e-13, max step 1 ms) from the inputs' analytic values and
velocities. Written after an independent check (helper h32) found the 500 Hz fixed step 15 %
off on this vehicle.

Run from the repository root:  python3 tests/reference/vehicle_stiff_stop.py
Writes tests/data/vehicle_stiff_stop.csv: t, u_front, u_rear (the inputs at 500 Hz), then
bounce, pitch, bounce_acc, pitch_acc, seat_z, seat_az of the reference.
"""
import tomllib

import numpy as np
from scipy.integrate import solve_ivp


def generate(vehicle, out, fs, duration, freqs, shape, amp, seed, ramp=0.4):
    """DOP853 reference of `vehicle` (TOML path) driven by sines `freqs` (Hz) of amplitudes
    uniform in [0.5, 1] x `amp` x `shape` and random phases (numpy seed `seed`) under a
    sin^2 ramp of `ramp` s, sampled at `fs` Hz for `duration` s; writes the CSV `out`."""
    with open(vehicle, "rb") as f:
        v = tomllib.load(f)
    body = v["body"]
    mass = np.array([body["mass"], body["iyy"]])
    corners = v["corner"]
    a = np.array([c["x"] - body["cg_x"] for c in corners])
    k = np.array([c["spring"] for c in corners])
    c_bump = np.array([c["damper"] for c in corners])
    c_reb = np.array([c.get("damper_rebound", c["damper"]) for c in corners])
    k3 = np.array([c.get("spring_cubic", 0.0) for c in corners])
    kb = np.array([c.get("bumpstop_rate", 0.0) for c in corners])
    db = np.array([c.get("bumpstop_clearance", np.inf) for c in corners])
    seat = v["sensor"][0]
    a_seat = seat["x"] - body["cg_x"]

    rng = np.random.default_rng(seed)
    amps = rng.uniform(0.5, 1.0, (len(corners), len(freqs))) * amp * shape
    phs = rng.uniform(0.0, 2.0 * np.pi, (len(corners), len(freqs)))
    w = 2.0 * np.pi * freqs

    def inputs(t):
        """u and du/dt per corner: the sines under a sin^2 ramp (C1, from rest)."""
        s = min(t / ramp, 1.0)
        r, dr = np.sin(0.5 * np.pi * s) ** 2, (0.5 * np.pi / ramp * np.sin(np.pi * s) if t < ramp else 0.0)
        x = (amps * np.sin(w * t + phs)).sum(axis=1)
        dx = (amps * w * np.cos(w * t + phs)).sum(axis=1)
        return r * x, dr * x + r * dx

    def accel(q, qd, t):
        u, ud = inputs(t)
        d = q[0] - a * q[1] - u
        dd = qd[0] - a * qd[1] - ud
        force = -k * d - k3 * d**3 + kb * np.maximum(0.0, -d - db) - np.where(dd > 0, c_reb, c_bump) * dd
        # Vertical sum; pitch moment -sum(a F) (an upward force ahead of the CG lifts the nose).
        return np.array([force.sum(), -(a * force).sum()]) / mass

    def rhs(t, x):
        return np.concatenate([x[2:], accel(x[:2], x[2:], t)])

    t = np.arange(int(round(duration * fs)) + 1) / fs
    sol = solve_ivp(rhs, (0.0, t[-1]), np.zeros(4), method="DOP853", t_eval=t, rtol=1e-11, atol=1e-13, max_step=1e-3)
    assert sol.success, sol.message
    q, qd = sol.y[:2], sol.y[2:]
    acc = np.array([accel(q[:, i], qd[:, i], ti) for i, ti in enumerate(t)]).T
    u = np.array([inputs(ti)[0] for ti in t]).T
    travel = -(q[0] - a[:, None] * q[1] - u) - db[:, None]
    print("deepest travel into the stops (mm):", np.round(1e3 * np.max(travel, axis=1), 2))
    print("fraction of samples in the stops:", np.round((travel > 0).mean(axis=1), 3))
    cols = {
        "t": t,
        "u_front": u[0],
        "u_rear": u[1],
        "bounce": q[0],
        "pitch": q[1],
        "bounce_acc": acc[0],
        "pitch_acc": acc[1],
        "seat_z": q[0] - a_seat * q[1],
        "seat_az": acc[0] - a_seat * acc[1],
    }
    with open(out, "w") as f:
        f.write(",".join(cols) + "\n")
        for i in range(len(t)):
            f.write(",".join(repr(float(cols[c][i])) for c in cols) + "\n")


if __name__ == "__main__":
    generate(
        "tests/data/vehicle_stiff_stop.toml",
        "tests/data/vehicle_stiff_stop.csv",
        fs=500.0,
        duration=3.0,
        freqs=np.array([0.9, 1.7, 2.9, 4.3, 7.1, 11.3, 14.9]),
        shape=np.array([1.3, 1.1, 1.0, 1.0, 0.8, 0.6, 0.45]),
        amp=0.008,
        seed=3232,
    )
