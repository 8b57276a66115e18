#!/usr/bin/env python3
"""Independent reference for `fit` with non-linear corners (tests/ident.rs).

The half car of tests/data/ident_nonlinear_truth.toml (650 kg, pitch inertia 950 kg m^2,
corners 2.5 m apart; springs 26 and 29 kN/m with cubic terms 3e7 and 2e7 N/m^3; dampers
1400 and 1600 N s/m in bump, 2600 and 2900 in rebound; bump stops 12 mm from equilibrium at
3e5 and 3.5e5 N/m, about twelve times the springs) driven by analytic spindle inputs that
push into the stops a good part of the time, recorded at 200 Hz for 12 s: a record whose
own step is too coarse for the stops (the fit integrated at the record's rate was 0.5-3 %
off on such data, helper h27). The model is written here from the corner law in the README
(force on the body, up +, at extension d = z - a*pitch - u and rate dd: -k d - k3 d^3
+ kb max(0, -d - db) - c dd, with c the rebound rate when dd > 0), summed over the
corners; integrated with scipy's DOP853 (rtol 1e-11, atol 1e-13, max step 1 ms) from the
inputs' analytic values and velocities.

Run from the repository root:  python3 tests/reference/ident_nonlinear.py
Writes tests/data/ident_nonlinear.csv: t, u_front, u_rear (the inputs at 200 Hz), then
bounce, pitch, bounce_acc, pitch_acc, seat_z, seat_az of the reference.
"""
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from vehicle_stiff_stop import generate  # noqa: E402  (the same model and integration)

generate(
    "tests/data/ident_nonlinear_truth.toml",
    "tests/data/ident_nonlinear.csv",
    fs=200.0,
    duration=12.0,
    freqs=np.array([0.7, 1.1, 1.7, 2.3, 2.9, 3.7, 4.3, 5.9, 7.1]),
    shape=np.array([1.3, 1.2, 1.1, 1.0, 1.0, 0.9, 0.8, 0.6, 0.5]),
    amp=0.009,
    seed=2727,
)
