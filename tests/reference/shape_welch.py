"""Reference for `shape` on a realistic PSD (tests/signal.rs, `shape_reaches_the_optimum_on_a_welch_psd`).

A known stable, minimum-phase H(s) of order 5 over 3 (poles 2 Hz / zeta 0.35, 15 Hz / zeta 0.08
and a real pole at 0.8 rad/s; zeros 9 Hz / zeta 0.3 and a real zero at 30 rad/s) defines the
acceleration PSD S_aa = (2 pi f)^4 |H|^2 (the paper's eq. 5 read backwards).  A 60 s record at
500 Hz of a Gaussian process with that PSD is synthesised in the frequency domain (seeded), and
its Welch estimate (scipy.signal.welch, Hann, 4096-sample segments, half overlap) is written to
tests/data/shape_welch_o5.csv: a PSD as a user would measure it, noisy and leaky.

On that data the least-squares objective `shape` documents (dB error, each point weighted by its
share of log frequency over the band, the gain optimal) is evaluated for the true H and
minimised independently by scipy least_squares (Levenberg-Marquardt on log natural frequencies
and log damping ratios) from 40 seeded random starts.  Both values go to
tests/data/shape_welch_o5.json.  Before the wider set of starts, roadsim's fit stopped at
3.66 dB r.m.s. (14.3 dB max) here; the true H scores about 1.52 dB and the optimum about 1.29 dB.

Run: python3 tests/reference/shape_welch.py
"""
import json
import os

import warnings

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import welch

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "..", "data")
FS, T, NSEG, SEED = 500.0, 60.0, 4096, 1
BAND = (0.2, 70.0)
ORDER, NUM_ORDER = 5, 3


def W(hz):
    return 2 * np.pi * hz


def poly(pairs, reals):
    p = np.array([1.0])
    for w, z in pairs:
        p = np.polymul(p, [1.0, 2 * z * w, w * w])
    for a in reals:
        p = np.polymul(p, [1.0, a])
    return p


DEN = poly([(W(2.0), 0.35), (W(15.0), 0.08)], [W(0.8)])
NUM = 1.0e4 * poly([(W(9.0), 0.3)], [W(30.0)])


def H(num, den, f):
    s = 2j * np.pi * np.asarray(f)
    return np.polyval(num, s) / np.polyval(den, s)


def synthesise():
    n = int(T * FS)
    rng = np.random.default_rng(SEED)
    f = np.fft.rfftfreq(n, 1 / FS)
    s_aa = (2 * np.pi * f) ** 4 * np.abs(H(NUM, DEN, f)) ** 2
    x = (rng.normal(size=f.size) + 1j * rng.normal(size=f.size)) * np.sqrt(s_aa * n * FS / 4)
    x[0] = 0.0
    x[-1] = x[-1].real * np.sqrt(2)
    a = np.fft.irfft(x, n=n)
    fw, pw = welch(a, fs=FS, window="hann", nperseg=NSEG, noverlap=NSEG // 2, detrend="constant")
    return fw[1:], pw[1:]


def objective(f, p):
    m = (f >= BAND[0]) & (f <= BAND[1])
    f, p = f[m], p[m]
    desired = 20 * np.log10(np.sqrt(p) / (2 * np.pi * f) ** 2)
    lf = np.log(f)
    edges = np.concatenate([[lf[0]], (lf[1:] + lf[:-1]) / 2, [lf[-1]]])
    w = np.diff(edges)
    w /= w.sum()

    def resid(num, den):
        r = 20 * np.log10(np.abs(H(num, den, f))) - desired
        r = r - np.sum(w * r)  # the optimal gain
        return np.sqrt(w) * r

    return resid


def factors(x, pairs, reals):
    i = 0
    qs, rs = [], []
    for _ in range(pairs):
        qs.append((np.exp(x[i]), np.exp(x[i + 1])))
        i += 2
    for _ in range(reals):
        rs.append(np.exp(x[i]))
        i += 1
    return poly(qs, rs), i


def best_fit(resid):
    dq, dr = ORDER // 2, ORDER % 2
    nq, nr = NUM_ORDER // 2, NUM_ORDER % 2

    def split(x):
        den, i = factors(x, dq, dr)
        num, _ = factors(x[i:], nq, nr)
        return num, den

    rng = np.random.default_rng(0)
    lo, hi = BAND
    best = None
    for _ in range(40):
        x0 = []
        for _ in range(dq):
            x0 += [np.log(W(np.exp(rng.uniform(np.log(lo), np.log(hi))))), np.log(rng.uniform(0.05, 1.0))]
        for _ in range(dr):
            x0 += [np.log(W(np.exp(rng.uniform(np.log(lo / 3), np.log(hi)))))]
        for _ in range(nq):
            x0 += [np.log(W(np.exp(rng.uniform(np.log(lo), np.log(hi))))), np.log(rng.uniform(0.05, 1.0))]
        for _ in range(nr):
            x0 += [np.log(W(np.exp(rng.uniform(np.log(lo / 3), np.log(hi * 3)))))]
        s = least_squares(lambda x: resid(*split(x)), np.array(x0), method="lm", max_nfev=4000)
        if best is None or s.cost < best.cost:
            best = s
    return resid(*split(best.x))


def main():
    warnings.simplefilter("ignore", RuntimeWarning)  # random starts that overflow are discarded
    f, p = synthesise()
    path = os.path.join(DATA, "shape_welch_o5.csv")
    with open(path, "w") as fh:
        fh.write("f,psd\n")
        for fi, pi in zip(f, p):
            fh.write(f"{float(fi)!r},{float(pi)!r}\n")
    resid = objective(f, p)
    true_rms = float(np.sqrt(np.sum(resid(NUM, DEN) ** 2)))
    best_rms = float(np.sqrt(np.sum(best_fit(resid) ** 2)))
    out = {
        "band_hz": list(BAND),
        "order": ORDER,
        "num_order": NUM_ORDER,
        "true_rms_db": true_rms,
        "scipy_best_rms_db": best_rms,
    }
    with open(os.path.join(DATA, "shape_welch_o5.json"), "w") as fh:
        json.dump(out, fh, indent=2)
        fh.write("\n")
    print(out)


if __name__ == "__main__":
    main()
