#!/usr/bin/env python3
"""How well can a self-calibration pattern know the wind, and so the drag?

`python3 tools/wind_information.py` (numpy). A linearised model of the
spun pattern's fit (`core/src/selfcal.rs`), not the fit: each leg (and
each hover) gives the mean horizontal force over its averaged part, 2
components, of a drag D(V) = 1/2 rho C_D A V^2 + k V along the air's
motion, seen through a compass bias. The parameters are C_D A, k, the
wind (2) and the bias. The noise of a leg is the turbulence's: its mean
wind differs from the pattern's by a gust of sd SIGMA_G in each
component, which moves the force by dF/dw, plus the fit's tilt floor.
The Fisher information is summed over the legs; its inverse is the best
any unbiased fit of that pattern can do (Cramer-Rao), whatever solver.

Printed per design and wind: the wind speed's standard error with the
drag free, and the error a later point inherits from the calibration,
RMS over air speeds 2-12 m/s (the drag's error at V over the drag's slope
there, d(C_D A) and dk from the full covariance). A point with an
anemometer-calibrated airframe reads within about A (0.052 m/s for the
X500-PX4 on the bench); 1.3 x A allows sqrt(1.3^2 - 1) A = 0.83 A more
from the calibration, if the two add in quadrature.

To compare with the accuracy bench (`cargo bench --bench accuracy`):
a self-calibrated flight's share of its points' error is its speed RMSE
less its anemometer-calibrated airframe's, in quadrature, RMS over the
flights of one wind. With SIGMA_G = 0.15 the model gives the bench's
shares for the adapted legs (docs/src/validation.md, "A longer pattern"). The
bench's true gusts are larger (0.14-0.33 m/s a leg) but correlated from
leg to leg, which this model leaves out: 0.15 is fitted, so the bound
is this model's, not a law.

The airframe is the bench's X500-PX4 as its anemometer fit found it
(C_D A 0.0535 m^2, k 0.162 N/(m/s), 2.0 kg); designs keep the default
pattern's time (a 12 s hover at each end, 12 legs of 12 s, 7 s of each
averaged: 168 s) unless named otherwise.
"""
import math

import numpy as np

RHO, CDA, K, MASS = 1.2, 0.0535, 0.162, 2.0
WEIGHT = MASS * 9.80665
SIGMA_TILT = 0.0044  # the fit's floor, rad (SIGMA_FLOOR)
ANEMOMETER = 0.052


def drag(v, c=CDA, k=K):
    return 0.5 * RHO * c * v * v + k * v


def force(p, ground):
    c, k, wn, we, beta = p
    u = np.array([wn, we]) - ground
    v = math.hypot(*u)
    if v < 1e-9:
        return np.zeros(2)
    f = drag(v, c, k) * u / v
    cb, sb = math.cos(beta), math.sin(beta)
    return np.array([cb * f[0] + sb * f[1], -sb * f[0] + cb * f[1]])


def jac(fun, p, h):
    cols = []
    for j in range(len(p)):
        e = np.zeros(len(p))
        e[j] = h[j]
        cols.append((fun(p + e) - fun(p - e)) / (2 * h[j]))
    return np.stack(cols, 1)


def information(legs, wind, sigma_g):
    """legs: ground velocities (n, 2) of the averaged parts; wind (n, e)."""
    p = np.array([CDA, K, wind[0], wind[1], 0.0])
    h = np.array([1e-6, 1e-6, 1e-5, 1e-5, 1e-7])
    info = np.zeros((5, 5))
    for g in legs:
        jp = jac(lambda q: force(q, g), p, h)
        jg = jp[:, 2:4]
        cov = (WEIGHT * SIGMA_TILT) ** 2 * np.eye(2) + sigma_g**2 * jg @ jg.T
        info += jp.T @ np.linalg.solve(cov, jp)
    return info


def figures(legs, wind, sigma_g):
    cov = np.linalg.inv(information(legs, wind, sigma_g))
    w = math.hypot(*wind)
    if w > 1e-6:
        u = np.array(wind) / w
        se_w = math.sqrt(u @ cov[2:4, 2:4] @ u)
    else:
        se_w = math.sqrt(np.trace(cov[2:4, 2:4]) / 2)
    errs = []
    for v in np.linspace(2.0, 12.0, 21):
        g = np.array([0.5 * RHO * v * v, v])
        slope = RHO * CDA * v + K
        errs.append(g @ cov[:2, :2] @ g / slope**2)
    return se_w, math.sqrt(np.mean(errs))


def out_and_back(speeds, axes=3, first=0.0):
    legs = [[0.0, 0.0]]
    for s in speeds:
        for a in range(axes):
            d = math.radians(first + a * 360.0 / axes)
            legs += [[s * math.cos(d), s * math.sin(d)], [-s * math.cos(d), -s * math.sin(d)]]
    legs.append([0.0, 0.0])
    return np.array(legs)


def adapted(wind_speed, radius=200.0, top=13.0, vmax=10.0, tilt_deg=30.0, timed=True):
    """`pattern::adapted_speeds` with the drag known (the bench's guess reads lower).

    timed: held to a 176 s plan (`max_duration_s` 180 less 4 s): the
    default pattern's three fast reversals each settle 0.8 v - 4 s longer
    than 5 s, so the fast legs may go no faster than 8.33 m/s."""
    b = 12.0 + 0.5
    room = radius - 20.0
    by_radius = -b + math.sqrt(b * b + 2.0 * room)
    lean = math.tan(math.radians(tilt_deg - 8.0)) * WEIGHT
    va = (-K + math.sqrt(K * K + 2.0 * RHO * CDA * lean)) / (RHO * CDA)
    by_time = (4.0 + (176.0 - 168.0) / 3.0) / 0.8 if timed else math.inf
    want = min(top - wind_speed, vmax, by_radius, va - wind_speed, by_time)
    return [max(2.5, want / 2.0), max(5.0, want)]


def main():
    winds = [0.0, 3.0, 6.0, 9.0]
    directions = range(0, 360, 30)
    designs = [
        ("2.5 and 5 m/s (adapt_speeds = false)", lambda w: out_and_back([2.5, 5.0])),
        ("3 and 6 m/s", lambda w: out_and_back([3.0, 6.0])),
        ("adapted (adapt_speeds, 200 m, 10 m/s: the default)", lambda w: out_and_back(adapted(w))),
        ("5 and 10 m/s in every wind", lambda w: out_and_back([5.0, 10.0])),
        ("adapted, 6 axes (312 s; max_duration_s = 400)", lambda w: out_and_back(adapted(w, timed=False), axes=6)),
        ("adapted, 3 axes flown 4 times (720 s)", lambda w: np.vstack([out_and_back(adapted(w, timed=False))] * 4)),
    ]
    for sigma_g in (0.3, 0.15):
        print(f"gusts: {sigma_g} m/s a leg (sd of each component of a leg's mean wind)")
        print("wind speed se m/s, the drag free / a later point's RMS error from the calibration, m/s (2-12 m/s)")
        print("| design | " + " | ".join(f"{w:.0f} m/s" for w in winds) + " |")
        print("|---|" + "---|" * len(winds))
        for name, legs_of in designs:
            cells = []
            for w in winds:
                se_w = err = 0.0
                for d in directions:
                    wind = [w * math.cos(math.radians(d)), w * math.sin(math.radians(d))]
                    a, b = figures(legs_of(w), wind, sigma_g)
                    se_w += a * a
                    err += b * b
                n = len(directions)
                cells.append(f"{math.sqrt(se_w / n):.3f} / {math.sqrt(err / n):.3f}")
            print(f"| {name} | " + " | ".join(cells) + " |")
        print()
    print(f"1.3 x an anemometer airframe at {ANEMOMETER} m/s leaves {math.sqrt(1.3**2 - 1) * ANEMOMETER:.3f} m/s to the calibration")


if __name__ == "__main__":
    main()
