#!/usr/bin/env python3
"""How well a self-calibration pattern's leg headings pin down the drag.

`python3 tools/pattern_design.py` (numpy) compares two heading plans for
the pattern of `core/src/pattern.rs` (3 axes out and back at 2.5 and
5 m/s, a hover at each end): a 135 deg turn from leg to leg, and
`leg_heading` (twice the leg's direction plus 270 deg, 135
deg on at the second speed). It is a linearised model of the fit, not the
fit: each leg gives the horizontal force (2 components) of a drag
D = (a v^2 + b v)(1 + harmonics of the heading relative to the air), plus
a body-fixed tilt offset, all seen through a compass bias; the parameters
are a, b, the wind (2), the offset (2), the bias, and (first table) the
harmonics of orders 1, 2 and 4. Nominal drag is the quad zoo airframe's
(a = 0.0046, b = 0.06). Winds: calm, and 3, 6, 9 m/s from 8 directions.

1. Variance: g' (J'J)^-1 g for the drag at 10 m/s (g = dF10/dp), relative
   to the drag there squared, per unit force noise, averaged over winds.
2. Bias with the harmonics left out of the fit (as the fit leaves them
   when it finds the drag nearly linear): a 2nd harmonic of 10 % and a
   4th of 6 % of drag in the truth, RMS over their phases, in the drag at
   10 m/s (relative) and in the wind found (m/s).
"""
import math

import numpy as np

SPEEDS = [2.5, 5.0]
AXES = 3
A0, B0 = 0.0046, 0.06
WINDS = [(0.0, 0.0)] + [(w, d) for w in (3.0, 6.0, 9.0) for d in range(0, 360, 45)]


def legs():
    out = []
    for s in SPEEDS:
        for a in range(AXES):
            ax = a * 360.0 / AXES
            out += [(s, ax), (s, ax + 180.0)]
    return np.array(out)


LEGS = legs()


def old_plan():
    h, out = 0.0, []
    for _ in range(len(LEGS)):
        h += 135.0
        out.append(h % 360.0)
    return np.array(out)


def new_plan():
    return np.array(
        [(270.0 + 135.0 * (i // (2 * AXES)) + 2.0 * d) % 360.0 for i, (_, d) in enumerate(LEGS)]
    )


def force(p, vg, head, orders):
    a, b, wn, we, ox, oy, beta = p[:7]
    hs = p[7:]
    va = vg - np.array([wn, we])
    v = np.hypot(va[:, 0], va[:, 1]) + 1e-9
    phi = np.radians(head) - np.arctan2(va[:, 1], va[:, 0])
    mod = 1.0 + sum(
        hs[2 * k] * np.cos(n * phi) + hs[2 * k + 1] * np.sin(n * phi) for k, n in enumerate(orders)
    )
    d = (a * v * v + b * v) * mod
    fx, fy = -d * va[:, 0] / v, -d * va[:, 1] / v
    h = np.radians(head)
    fx, fy = fx + np.cos(h) * ox - np.sin(h) * oy, fy + np.sin(h) * ox + np.cos(h) * oy
    cb, sb = math.cos(beta), math.sin(beta)
    return np.concatenate([cb * fx - sb * fy, sb * fx + cb * fy]), phi


def jacobian(p, vg, head, orders):
    cols = []
    for j in range(len(p)):
        e = np.zeros_like(p)
        st = 1e-7 if j < 2 else 1e-6
        e[j] = st
        cols.append((force(p + e, vg, head, orders)[0] - force(p - e, vg, head, orders)[0]) / (2 * st))
    return np.stack(cols, 1)


def setup(plan, wind):
    head = np.concatenate([[0.0], plan, [90.0]])
    vg = np.vstack(
        [
            [0.0, 0.0],
            np.stack(
                [LEGS[:, 0] * np.cos(np.radians(LEGS[:, 1])), LEGS[:, 0] * np.sin(np.radians(LEGS[:, 1]))], 1
            ),
            [0.0, 0.0],
        ]
    )
    w, wd = wind
    return head, vg, [w * math.cos(math.radians(wd)), w * math.sin(math.radians(wd))]


F10 = A0 * 100.0 + B0 * 10.0


def variance(plan, winds):
    orders = (1, 2, 4)
    tot = 0.0
    for wind in winds:
        head, vg, wv = setup(plan, wind)
        p = np.array([A0, B0, wv[0], wv[1], 0.0, 0.0, 0.0] + [0.0] * (2 * len(orders)))
        j = jacobian(p, vg, head, orders)
        g = np.zeros(len(p))
        g[:2] = [100.0, 10.0]
        tot += g @ np.linalg.solve(j.T @ j, g) / F10**2
    return tot / len(winds)


def bias(plan, winds, amps=((2, 0.10), (4, 0.06))):
    td = tw = 0.0
    for wind in winds:
        head, vg, wv = setup(plan, wind)
        p = np.array([A0, B0, wv[0], wv[1], 0.0, 0.0, 0.0])
        j = jacobian(p, vg, head, ())
        m = np.linalg.solve(j.T @ j, j.T)
        f0, phi = force(p, vg, head, ())
        d2 = dw2 = 0.0
        for n, a in amps:
            for ph in (0.0, math.pi / 2):
                mod = a * np.cos(n * phi + ph)
                dp = m @ (f0 * np.concatenate([mod, mod]))
                d2 += ((dp[0] * 100.0 + dp[1] * 10.0) / F10) ** 2
                dw2 += dp[2] ** 2 + dp[3] ** 2
        # a sum over orders of the mean over the two phases
        td += d2 / 2.0
        tw += dw2 / 2.0
    return math.sqrt(td / len(winds)), math.sqrt(tw / len(winds))


def main():
    plans = [("135 deg from leg to leg", old_plan()), ("leg_heading", new_plan())]
    groups = [("calm", [WINDS[0]])] + [
        (f"{w:.0f} m/s", [x for x in WINDS if x[0] == w]) for w in (3.0, 6.0, 9.0)
    ]
    print("variance of the drag at 10 m/s (relative, per unit noise), harmonics 1, 2, 4 fitted")
    print("| plan | " + " | ".join(g for g, _ in groups) + " | all |")
    print("|---|" + "---:|" * (len(groups) + 1))
    for name, plan in plans:
        cells = [f"{variance(plan, w):.2f}" for _, w in groups]
        print(f"| {name} | " + " | ".join(cells) + f" | {variance(plan, WINDS):.2f} |")
    print()
    print("bias with the harmonics left out of the fit (2nd 10 %, 4th 6 % of drag): drag at 10 m/s, wind m/s")
    print("| plan | " + " | ".join(g for g, _ in groups) + " |")
    print("|---|" + "---|" * len(groups))
    for name, plan in plans:
        cells = []
        for _, w in groups:
            d, wb = bias(plan, w)
            cells.append(f"{100 * d:.1f} %, {wb:.2f}")
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
