#!/usr/bin/env python3
"""Independent reference for the parameter gradient of an RMS response of the non-linear
rig-mode vehicle (tests/data/vehicle_rk_nonlinear.toml, inputs as in
tests/data/vehicle_rk_nonlinear.csv: tests/reference/vehicle_rk.py with scale 2.0).

Computes J = sqrt(mean(seat_az^2)) over the 2001 samples t = k/500, k = 0..2000, where
seat_az = bounce_acc - a*pitch_acc + b*roll_acc is the sensor's vertical acceleration as
vehicle_rk.run computes it, and for twelve parameters (names as the Rust code spells them,
corner.<name>.<key> and body.<key>) the derivative dJ/dp and the elasticity (p/J) dJ/dp.
A perturbed parameter changes only that key of the loaded TOML; the start is the zero state
(the inputs ramp up from zero, so the zero state is the equilibrium for every parameter).

The model is vehicle_rk's (imported, not copied: vehicle_rk.make_rhs and the corner force
vehicle_rk.corner_force; vehicle_rk.inputs is replaced by a bit-identical faster version,
checked at start-up). The corner force has kinks (bump-stop engagement, the damper's
rebound/compression switch at zero rate), where a single adaptive DOP853 run steps across a
jump in the derivative of the right-hand side and loses order (such runs are 1e-9 off J at
vehicle_rk.run's settings, 1e-11 at rtol 1e-13 and 1.5e-13 at the tightest, 2.3e-14). Here
the integration is split at every kink: each corner's two switching functions (bump-stop
penetration -d - clearance, damper rate) are solve_ivp terminal events; between events the
right-hand side uses the *fixed* branch of the current mode (the smooth extension of that
branch, through a wrapper around vehicle_rk.corner_force checked against it at start-up),
and at each event the mode flips and the integration restarts from the event state (see
solve_split for crossings a step could hide). The input ramp's end (t = 0.5 s, where the
smootherstep's third derivative jumps) is a segment boundary too. DOP853 with rtol 1e-13,
atol 1e-16, max step 0.5 ms (the step limit, not the tolerance, sets the steps; halving it
changes J by 9e-15 relative); samples from the dense output; accelerations from
vehicle_rk's own (unmodified) corner force.

Derivatives: central differences with relative steps h = 1e-3, 3e-4, 1e-4 (absolute step
h*|p|); reported is the Richardson value of the 3e-4 and 1e-4 differences, with the error
estimate |that - Richardson value of 1e-3 and 3e-4|. J(p) itself is only piecewise smooth
near the nominal, for two reasons, and the differenced function holds both on the nominal's
side (it equals J on a neighbourhood of the nominal, so it has J's derivative there):
- at the nominal the fl bump stop's penetration peaks 0.39 um short of the stop
  (t = 1.4047 s); relative changes of 3e-5 (body.mass) to 7e-3 in the parameters make it
  touch, and a touch of depth d changes J by O(d^1.5). The perturbed runs keep that peak off
  the stop (solve_split's `suppress`);
- the time of a kink moving across a sample time puts a kink (in p) into that sample's
  acceleration (the nearest of the 416 kinks is 0.65 us from a sample). The perturbed runs'
  samples use the nominal's branches of the corner force (`pin`).
The script prints both effects (differences of J itself, with and without the touch), and J
from plain (unsplit) DOP853 runs, at vehicle_rk.run's settings and tighter, and the RMS of
the committed CSV's seat_az column (which differs by 1.8e-9: vehicle_rk.run's rtol 1e-11
run across the kinks is that far off, and rerunning it here gives 1.2e-9).

Run from the repository root:  python3 tests/reference/vehicle_nonlinear_gradient.py
(about 10 minutes on two cores; uses one worker process besides the main one).
Writes tests/data/vehicle_nonlinear_gradient.json.
"""
import copy
import json
import multiprocessing as mp
import os
import sys
import time
import tomllib

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vehicle_rk  # noqa: E402

TOML = "tests/data/vehicle_rk_nonlinear.toml"
CSV = "tests/data/vehicle_rk_nonlinear.csv"
OUT = "tests/data/vehicle_nonlinear_gradient.json"
SCALE = 2.0
FS = vehicle_rk.FS
DURATION = vehicle_rk.DURATION
T = np.arange(int(round(DURATION * FS)) + 1) / FS  # 2001 samples
RTOL, ATOL, MAX_STEP = 1e-13, 1e-16, 5e-4
STEPS = (1e-3, 3e-4, 1e-4)
PARAMS = [
    "corner.fl.spring", "corner.fl.damper", "corner.fl.spring_cubic",
    "corner.fl.bumpstop_rate", "corner.fl.bumpstop_clearance", "corner.fl.damper_rebound",
    "corner.rr.spring", "corner.rr.damper_rebound",
    "body.mass", "body.iyy", "body.ixx", "body.cg_x",
]

ORIG_CORNER_FORCE = vehicle_rk.corner_force
SMOOTH_KEYS = ("bumpstop_rate", "bumpstop_clearance", "damper_rebound")


class ModeForce:
    """Stand-in for vehicle_rk.corner_force during a split integration.

    Records the (delta, rate) each corner was last called with (for the event functions).
    With `mode` set, returns the force of the fixed branch mode[name] = [bump_on, rebound_on]
    extended smoothly across the kink: vehicle_rk.corner_force of the corner without its
    bump stop and rebound keys, plus the linear bump-stop term and the rebound increment."""

    def __init__(self):
        self.mode = None
        self.rec = {}
        self.smooth = {}

    def __call__(self, c, delta, rate):
        name = c["name"]
        self.rec[name] = (delta, rate)
        if self.mode is None:
            return ORIG_CORNER_FORCE(c, delta, rate)
        s = self.smooth.get(id(c))
        if s is None:
            s = self.smooth[id(c)] = {k: v for k, v in c.items() if k not in SMOOTH_KEYS}
        bump_on, reb_on = self.mode[name]
        f = ORIG_CORNER_FORCE(s, delta, rate)
        if bump_on:
            f += c["bumpstop_rate"] * (-delta - c["bumpstop_clearance"])
        if reb_on:
            f -= (c["damper_rebound"] - c["damper"]) * rate
        return f


FORCE = ModeForce()
vehicle_rk.corner_force = FORCE  # make_rhs's accel looks corner_force up at call time

ORIG_INPUTS = vehicle_rk.inputs
_W = 2 * np.pi * vehicle_rk.FREQS
_AW = vehicle_rk.AMPS * _W


def fast_inputs(t, ncorner, scale):
    """vehicle_rk.inputs, bit for bit (checked in check_fast_inputs), ~10x faster at a scalar
    t: the same element-wise operations for all corners at once and the same left-to-right
    summation (cumsum) of the nine sines; array t goes to vehicle_rk.inputs itself."""
    if np.ndim(t):
        return ORIG_INPUTS(t, ncorner, scale)
    t = float(t)
    if t >= vehicle_rk.RAMP:
        s, ds = 1.0, 0.0  # what vehicle_rk.ramp returns there, exactly
    else:
        s, ds = vehicle_rk.ramp(np.array(t))
    arg = _W * t + _PH[:ncorner]
    base = np.cumsum(vehicle_rk.AMPS * np.sin(arg), axis=1)[:, -1] * scale
    dbase = np.cumsum(_AW * np.cos(arg), axis=1)[:, -1] * scale
    return s * base, ds * base + s * dbase


_PH = np.array([vehicle_rk.phases(j) for j in range(4)])
vehicle_rk.inputs = fast_inputs  # make_rhs's rhs looks inputs up at call time


def check_fast_inputs():
    rng = np.random.default_rng(0)
    ramp = vehicle_rk.RAMP
    ts = np.concatenate([rng.uniform(0, DURATION, 3000), rng.uniform(0, ramp, 1000),
                         [0.0, 1e-9, ramp, np.nextafter(ramp, 0), DURATION]])
    for t in ts:
        a, b = ORIG_INPUTS(np.array(t), 4, SCALE)
        c, d = fast_inputs(t, 4, SCALE)
        assert np.array_equal(a, c) and np.array_equal(b, d), t


def check_mode_force(veh):
    """The branch wrapper equals vehicle_rk.corner_force wherever the mode matches."""
    rng = np.random.default_rng(1)
    for c in veh["corner"]:
        for _ in range(200):
            d, r = rng.normal(0, 0.02), rng.normal(0, 0.3)
            FORCE.mode = {c["name"]: [-d - c["bumpstop_clearance"] > 0, r > 0]}
            f = FORCE(c, d, r)
            FORCE.mode = None
            g = ORIG_CORNER_FORCE(c, d, r)
            assert abs(f - g) <= 1e-12 * max(1.0, abs(g)), (c["name"], d, r, f, g)
    FORCE.smooth = {}


def load():
    with open(TOML, "rb") as f:
        return tomllib.load(f)


def perturbed(veh, name, value):
    v = copy.deepcopy(veh)
    parts = name.split(".")
    if parts[0] == "corner":
        c = next(c for c in v["corner"] if c["name"] == parts[1])
        c[parts[2]] = value
    else:
        v["body"][parts[1]] = value
    return v


def get(veh, name):
    parts = name.split(".")
    if parts[0] == "corner":
        return next(c for c in veh["corner"] if c["name"] == parts[1])[parts[2]]
    return veh["body"][parts[1]]


def seat_az(veh, x, modes=None):
    """Sensor vertical acceleration at the samples, as vehicle_rk.run computes it; with
    `modes` (samples x corners x [bump, rebound]) each sample's corner forces use those
    branches (smoothly extended) instead of the branches the state is on."""
    n = len(veh["corner"])
    names = [c["name"] for c in veh["corner"]]
    _, accel = vehicle_rk.make_rhs(veh, SCALE)
    u, ud = vehicle_rk.inputs(T, n, SCALE)
    FORCE.mode = None
    FORCE.smooth = {}
    acc = []
    for k in range(len(T)):
        if modes is not None:
            FORCE.mode = {nm: [bool(modes[k, j, 0]), bool(modes[k, j, 1])]
                          for j, nm in enumerate(names)}
        acc.append(accel(T[k], x[:, k], u[:, k], ud[:, k]))
    FORCE.mode = None
    acc = np.array(acc).T
    s = veh["sensor"][0]
    a = s["x"] - veh["body"]["cg_x"]
    b = s["y"] - veh["body"]["cg_y"]
    return acc[0] - a * acc[1] + b * acc[2]


def solve_plain(veh, rtol=1e-11, atol=1e-14, max_step=2e-3):
    """One unsplit DOP853 run (vehicle_rk.run's settings by default)."""
    rhs, _ = vehicle_rk.make_rhs(veh, SCALE)
    FORCE.mode = None
    sol = solve_ivp(rhs, (0.0, T[-1]), np.zeros(6), method="DOP853", t_eval=T,
                    rtol=rtol, atol=atol, max_step=max_step)
    assert sol.success, sol.message
    return sol.y, {"nfev": sol.nfev}


def solve_split(veh, rtol=RTOL, atol=ATOL, max_step=MAX_STEP, suppress=()):
    """DOP853 split at every kink of the corner forces; returns states at T and stats.

    Each corner has two switching functions, g = (-delta - clearance, rate); a mode holds
    which side of each the right-hand side's branch is on. solve_ivp stops at the first
    crossing away from the current side (terminal events) and the integration restarts there
    with that branch flipped. A crossing pair inside one step is invisible to the endpoint
    sign test; one that straddles the end of a segment (e.g. a bump-stop touch shorter than a
    step, whose peak is a rate event) is caught by re-checking every sign at the restart
    state, locating the first crossing of the last step on the dense output (brentq) and
    restarting from there; if the next segment then ends at once (the excursion to the new
    side fits inside its first step), it is redone with steps 8, 64, ... times shorter.
    (Between two rate zeros of a corner its penetration is monotonic, so that covers the
    bump stops.) `suppress` = [(corner, t_lo, t_hi)] keeps that corner's
    bump stop disengaged for t in [t_lo, t_hi] (the smooth branch continued through a touch;
    used only to differentiate through a near-grazing touch, see main)."""
    corners = veh["corner"]
    names = [c["name"] for c in corners]
    clr = {c["name"]: c["bumpstop_clearance"] for c in corners}
    rhs, _ = vehicle_rk.make_rhs(veh, SCALE)
    FORCE.smooth = {}
    cache = {"key": None}

    def switching(t, x):
        key = (t, x.tobytes())
        if cache["key"] != key:
            rhs(t, x)
            cache["key"] = key
            cache["g"] = {n: (-FORCE.rec[n][0] - clr[n], FORCE.rec[n][1]) for n in names}
        return cache["g"]

    def suppressed(n, t):
        return any(n == m and lo <= t <= hi for m, lo, hi in suppress)

    def gval(n, i, t, x):
        if i == 0 and suppressed(n, t):
            return -1.0
        return switching(t, x)[n][i]

    # initial mode: zero state, pen = -clearance < 0; rate ~ -u'(t) for small t > 0
    FORCE.mode = {n: [False, False] for n in names}
    g0 = switching(1e-4, np.zeros(6))
    FORCE.mode = {n: [False, g0[n][1] > 0] for n in names}
    cache["key"] = None

    def make_event(n, i):
        def ev(t, x):
            return gval(n, i, t, x)
        ev.terminal = True
        ev.direction = -1.0 if FORCE.mode[n][i] else 1.0  # only leaving the current side
        return ev

    keys = [(n, i) for n in names for i in (0, 1)]
    xs = np.full((6, len(T)), np.nan)
    smode = np.zeros((len(T), len(names), 2), dtype=bool)  # branches at each sample
    t0, x0 = 0.0, np.zeros(6)
    nfev = nseg = nmissed = nretry = 0
    ms = max_step
    nev = {"bump": 0, "rate": 0}
    log = []  # (t, corner, 'bump'|'rate', new side, pen, rate) at every switch
    for tb in (vehicle_rk.RAMP, T[-1]):
        while t0 < tb:
            events = [make_event(n, i) for n, i in keys]
            sol = solve_ivp(rhs, (t0, tb), x0, method="DOP853", rtol=rtol, atol=atol,
                            max_step=ms, events=events, dense_output=True)
            assert sol.success, sol.message
            nfev += sol.nfev
            nseg += 1
            if nseg > 5000:
                raise RuntimeError(f"no progress at t = {t0!r}: {log[-6:]}")
            t1 = sol.t[-1]
            x1 = sol.y[:, -1].copy()
            fired = [k for k, te in zip(keys, sol.t_events) if len(te)]
            if sol.status == 1 and t1 <= t0 + 1e-12 and ms > 1e-7:
                # the event is at the restart point itself: the whole excursion to the new
                # side (e.g. a sub-microsecond-deep touch) fits in the first step; retry
                # with steps short enough for the endpoint test to resolve it
                ms /= 8
                nretry += 1
                cache["key"] = None
                continue
            ms = max_step
            # re-check every other switching function at the end state
            cache["key"] = None
            wrong = [(n, i) for n, i in keys if (n, i) not in fired
                     and (gval(n, i, t1, x1) > 0) != FORCE.mode[n][i]]
            if wrong:
                nmissed += 1
                ta = sol.t[-2] if len(sol.t) > 1 else t0
                grid = np.linspace(ta, t1, 201)
                first = None
                for n, i in wrong:
                    side = FORCE.mode[n][i]
                    vals = [gval(n, i, tt, sol.sol(tt)) for tt in grid]
                    kk = next(k for k, v in enumerate(vals) if (v > 0) != side)
                    tc = brentq(lambda tt: gval(n, i, tt, sol.sol(tt)), grid[kk - 1], grid[kk],
                                xtol=1e-15, rtol=4 * np.finfo(float).eps)
                    if first is None or tc < first[0]:
                        first = (tc, n, i)
                t1, n, i = first
                x1 = sol.sol(t1)
                fired = [(n, i)]
            sel = (T >= t0) & (T <= t1)
            if sel.any():
                xs[:, sel] = sol.sol(T[sel])
                smode[sel] = [FORCE.mode[n] for n in names]
            x0 = x1
            if sol.status == 1 or wrong:
                cache["key"] = None
                g = switching(t1, x1)
                for n, i in fired:
                    FORCE.mode[n][i] = not FORCE.mode[n][i]
                    nev["bump" if i == 0 else "rate"] += 1
                    log.append((t1, n, "bump" if i == 0 else "rate", FORCE.mode[n][i],
                                g[n][0], g[n][1]))
                cache["key"] = None
                t0 = t1
            else:
                t0 = tb
    FORCE.mode = None
    assert not np.isnan(xs).any()
    return xs, {"nfev": nfev, "segments": nseg, "events": nev, "missed": nmissed,
                "retries": nretry, "log": log, "sample_modes": smode}


def j_of(veh, solver=solve_split, **kw):
    if solver is solve_plain:
        kw.pop("suppress", None)
    x, stats = solver(veh, **kw)
    az = seat_az(veh, x)
    return float(np.sqrt(np.mean(az**2))), stats, x


def j_pinned(veh, x, modes):
    """J with every sample's corner-force branches pinned to `modes` (see main)."""
    return float(np.sqrt(np.mean(seat_az(veh, x, modes) ** 2)))


GRAZE_TOL = 1e-5  # m: a bump-stop peak closer than this to the stop counts as near-grazing
GRAZE_WIN = 5e-3  # s: half width of the suppression window around such a peak


def peak_margin(log, corner, t_lo, t_hi):
    """Penetration -delta - clearance at the corner's penetration maximum in [t_lo, t_hi]
    (a rate event into rebound: d(pen)/dt = -rate changes from + to -)."""
    m = [p for t, n, k, side, p, _ in log if n == corner and k == "rate" and side
         and t_lo <= t <= t_hi]
    assert len(m) == 1, m
    return float(m[0])


def job(args):
    """J (as computed), J with the samples' branches pinned to `pin`, event counts, missed
    crossings, the suppressed peaks' margins and the number of sample branches that differ
    from `pin`."""
    name, value, suppress, pin = args
    veh = load()
    v = veh if name is None else perturbed(veh, name, value)
    j, stats, x = j_of(v, suppress=suppress)
    margins = [peak_margin(stats["log"], n, lo, hi) for n, lo, hi in suppress]
    jpin = j_pinned(v, x, pin)
    ncross = int(np.sum(np.any(stats["sample_modes"] != pin, axis=(1, 2))))
    return j, jpin, stats["events"], stats["missed"], margins, ncross


def run_jobs(jobs):
    """Half of the jobs in one worker process, the other half here."""
    with mp.get_context("fork").Pool(1) as pool:
        far = pool.map_async(job, jobs[1::2], chunksize=1)
        near = [job(a) for a in jobs[0::2]]
        farr = far.get()
    out = [None] * len(jobs)
    out[0::2] = near
    out[1::2] = farr
    return out


def central(jp, jm, p, h):
    return (jp - jm) / (2 * h * abs(p))


def richardson(d_big, d_small, r):
    """Eliminate the h^2 term of central differences at steps r*h and h."""
    return (r**2 * d_small - d_big) / (r**2 - 1)


def main():
    t_start = time.time()
    veh = load()
    check_fast_inputs()
    check_mode_force(veh)

    # nominal: split run (the reference), checks of its accuracy, plain runs, committed CSV
    j0, st0, x0 = j_of(veh)
    print(f"J split  rtol {RTOL:g} max_step {MAX_STEP * 1e3:g} ms: {j0!r}  "
          f"nfev {st0['nfev']} segments {st0['segments']} events {st0['events']} "
          f"missed {st0['missed']}  ({time.time() - t_start:.0f} s)")
    j2, st2, _ = j_of(veh, rtol=2.3e-14, atol=1e-17, max_step=MAX_STEP / 2)
    print(f"J split  rtol 2.3e-14 max_step {MAX_STEP * 5e2:g} ms: {j2!r}  "
          f"rel diff {(j2 - j0) / j0:.2e}  events {st2['events']}")
    jp, stp, xp = j_of(veh, solver=solve_plain)
    print(f"J plain  rtol 1e-11 max_step 2 ms (vehicle_rk.run's settings): {jp!r}  "
          f"rel diff {(jp - j0) / j0:.2e}  (max |x - x_split| / max|x| "
          f"{np.max(np.abs(x0 - xp)) / np.max(np.abs(x0)):.2e})")
    for ms in (MAX_STEP, 1e-4):
        jq, _, _ = j_of(veh, solver=solve_plain, rtol=1e-13, atol=1e-16, max_step=ms)
        print(f"J plain  rtol 1e-13 max_step {ms * 1e3:g} ms: {jq!r}  "
              f"rel diff {(jq - j0) / j0:.2e}")
    csv = np.genfromtxt(CSV, delimiter=",", names=True)
    assert len(csv) == len(T) and np.allclose(csv["t"], T, rtol=0, atol=1e-12)
    jc = float(np.sqrt(np.mean(csv["seat_az"] ** 2)))
    print(f"J CSV    rms of committed seat_az: {jc!r}  rel diff vs split {(jc - j0) / j0:.2e},"
          f" vs plain here {(jc - jp) / jp:.2e}")

    # bump-stop peaks that (nearly) graze the stop at the nominal parameters
    peaks = [(t, n, pen) for t, n, k, side, pen, _ in st0["log"] if k == "rate" and side]
    near = sorted(peaks, key=lambda z: abs(z[2]))[:3]
    print("penetration maxima nearest the stop (t, corner, -delta - clearance):",
          [(round(float(t), 5), n, float(pen)) for t, n, pen in near])
    assert all(pen < 0 for _, _, pen in peaks if abs(pen) < GRAZE_TOL), "touching near-graze"
    suppress = tuple((n, float(t) - GRAZE_WIN, float(t) + GRAZE_WIN)
                     for t, n, pen in peaks if abs(pen) < GRAZE_TOL)
    for n, lo, hi in suppress:
        assert not [e for e in st0["log"] if e[1] == n and e[2] == "bump" and lo <= e[0] <= hi]
    print("suppressed (smooth branch continued through a would-be touch):", suppress)

    # perturbed runs. Two things make J(p) only piecewise smooth near the nominal, and both
    # are held on the nominal's side here so that the differences see one smooth function
    # that equals J on a neighbourhood of the nominal (hence has J's derivative there):
    # - the near-grazing bump-stop peak is kept off the stop (suppress), and
    # - each sample's corner forces use the nominal's branches (pin): a kink's time moving
    #   across a sample time puts a kink into that sample's acceleration as a function of p
    #   (the nearest of the 416 kinks is 0.65 us from a sample).
    pin = st0["sample_modes"]
    jobs = []
    for name in PARAMS:
        p = get(veh, name)
        for h in STEPS:
            jobs.extend([(name, p + h * abs(p), suppress, pin),
                         (name, p - h * abs(p), suppress, pin)])
        h = STEPS[-1]  # the same without suppression, to show what a touch does
        jobs.extend([(name, p + h * abs(p), (), pin), (name, p - h * abs(p), (), pin)])
    res = run_jobs(jobs)
    print(f"{len(jobs)} perturbed runs done ({time.time() - t_start:.0f} s); missed crossings "
          f"caught at restarts: {sum(r[3] for r in res)}")

    params = []
    it = iter(res)
    m0 = [peak_margin(st0["log"], n, lo, hi) for n, lo, hi in suppress]
    print(f"{'parameter':28s} {'value':>7s} {'dJ/dp':>23s} {'elasticity':>17s} "
          f"{'c(1e-3)':>8s} {'c(3e-4)':>8s} {'c(1e-4)':>8s} {'R(1e-3)':>8s} {'err':>7s} "
          f"{'raw3':>8s} {'raw4':>8s} {'touch4':>8s} {'cross':>8s} {'graze':>8s}")
    for name in PARAMS:
        p = get(veh, name)
        cd, craw, marg, ncr = {}, {}, {}, {}
        for h in STEPS:
            (jpl, qpl, epl, _, mpl, xpl), (jmi, qmi, emi, _, mmi, xmi) = next(it), next(it)
            cd[h] = central(qpl, qmi, p, h)
            craw[h] = central(jpl, jmi, p, h)
            marg[h] = (mpl, mmi)
            ncr[h] = xpl + xmi
            if not epl == emi == st0["events"]:
                print(f"  note: {name} step {h:g}: event counts {epl} / {emi}")
        (jpl, _, _, _, _, _), (jmi, _, _, _, _, _) = next(it), next(it)
        cd_touch = central(jpl, jmi, p, STEPS[-1])
        rich = richardson(cd[STEPS[1]], cd[STEPS[2]], STEPS[1] / STEPS[2])
        rich_big = richardson(cd[STEPS[0]], cd[STEPS[1]], STEPS[0] / STEPS[1])
        err = abs(rich - rich_big)
        el = rich * p / j0
        s_el = p / j0
        # relative parameter change that makes the suppressed peak touch
        h = STEPS[-1]
        graze = [abs(m0[i] / ((marg[h][0][i] - marg[h][1][i]) / (2 * h * abs(p)) * p))
                 for i in range(len(suppress))]
        print(f"{name:28s} {p:7.3g} {rich:23.15e} {el:17.13f} "
              + " ".join(f"{(cd[h] - rich) * s_el:8.1e}" for h in STEPS)
              + f" {(rich_big - rich) * s_el:8.1e} {err * abs(s_el):7.1e}"
              + f" {(craw[STEPS[1]] - rich) * s_el:8.1e} {(craw[STEPS[2]] - rich) * s_el:8.1e}"
              + f" {(cd_touch - rich) * s_el:8.1e} "
              + "/".join(str(ncr[h]) for h in STEPS) + " "
              + " ".join(f"{gz:8.1e}" for gz in graze))
        params.append({"name": name, "value": p, "dj_dp": rich, "elasticity": el,
                       "error_estimate": err,
                       "central_dj_dp": {repr(h): cd[h] for h in STEPS},
                       "central_dj_dp_unpinned": {repr(h): craw[h] for h in STEPS},
                       "central_dj_dp_with_touch_1e-4": cd_touch,
                       "relative_distance_to_grazing": graze})
    print("c(h): elasticity of the central difference at relative step h minus the reported "
          "one; R(1e-3): the same for the Richardson value of steps 1e-3 and 3e-4; err: "
          "|that| = error_estimate as elasticity; raw3/raw4: c(3e-4)/c(1e-4) with the samples' "
          "branches not pinned; touch4: c(1e-4) without suppression (a real touch on one "
          "side); cross: samples whose branch differs from the nominal's, summed over +-h for "
          "the three steps; graze: |dp/p| that makes the suppressed peak touch.")
    (tg, cg, pg), = [(t, n, pen) for t, n, pen in near[:1]]
    out = {
        "description": "RMS J of seat_az (the sensor's vertical acceleration) of the "
                       "non-linear rig-mode vehicle tests/data/vehicle_rk_nonlinear.toml "
                       "under vehicle_rk.py's inputs at scale 2.0, over the 2001 samples "
                       "t = k/500, k = 0..2000, and its derivatives dj_dp and elasticities "
                       "(p/J) dJ/dp for single parameters (corner.<name>.<key>, body.<key>; "
                       "only that key changed, start from the zero state); error_estimate is "
                       "an absolute error estimate of dj_dp. Caution: at these parameters the "
                       f"{cg} bump stop's penetration peaks at {float(pg)!r} m (t = {tg:.5f} s), just "
                       "short of a touch, so J is differentiable but only a relative change "
                       "of relative_distance_to_grazing (3e-5 to 7e-3) in a parameter makes "
                       "it touch; a touch of depth d changes J by O(d^1.5), so differences "
                       "with larger steps, or a solver whose state there is off by ~0.4 um, "
                       "see a different slope (central_dj_dp_with_touch_1e-4). Written by "
                       "tests/reference/vehicle_nonlinear_gradient.py.",
        "record": CSV,
        "channel": "seat_az",
        "j": j0,
        "params": params,
        "method": f"scipy DOP853 (rtol {RTOL:g}, atol {ATOL:g}, max step {MAX_STEP * 1e3:g} ms) "
                  "split at every kink of the corner force (bump-stop engagement and damper "
                  "rate sign change as terminal events, fixed smooth branch between events) "
                  "and at the ramp end t = 0.5 s; J changes by 9e-15 relative on halving the "
                  "step. Central differences with relative steps 1e-3, 3e-4, 1e-4 (absolute "
                  "h*|p|) of J computed with the near-grazing peak kept off the stop and each "
                  "sample's corner forces on the nominal's branches (so the differenced "
                  "function is smooth and equals J near the nominal); dj_dp is the Richardson "
                  "value (h^2 term eliminated) of steps 3e-4 and 1e-4, error_estimate its "
                  "difference from the Richardson value of steps 1e-3 and 3e-4. "
                  "central_dj_dp lists the central differences, central_dj_dp_unpinned the "
                  "same of J itself (kinks crossing samples), central_dj_dp_with_touch_1e-4 "
                  "the step-1e-4 one of J itself without the suppression.",
    }
    with open(OUT, "w") as f:
        json.dump(out, f, indent=2)
        f.write("\n")
    print(OUT, f"({time.time() - t_start:.0f} s)")


if __name__ == "__main__":
    main()
