#!/usr/bin/env python3
"""How well the drag model's forms extrapolate the simulator's hover curves.

For each zoo airframe, runs the sitl's `drag_curve` example (m g tan(tilt)
against air speed, hovering in steady wind, no turbulence) and fits
F = 1/2 rho C_D A (1 + gamma tan^2 tilt) V^2 + k V with gamma held, on the
air speeds a calm-air self-calibration pattern flies (2.5 to 5 m/s) and on
the measurements' 2 to 12 m/s; then inverts every point of 2-12 m/s with
each fit (at its own tilt, as the estimator does) and prints the speed
error's RMS and its value at 12 m/s. Also the gamma a free fit on 2-12 m/s
gives. Needs numpy; run from the repository root:

    python3 tools/drag_curve_fit.py

docs/src/validation.md, "The drag model's form", quotes this table.
"""
import subprocess

import numpy as np

RHO = 1.2226  # ISA at the scenarios' 20 m
G = 9.80665
ZOO = {"quad-5inch": 0.9, "x500-ardupilot": 2.0, "x500-px4": 2.0, "hexa-6kg": 6.0}


def curve(name):
    out = subprocess.run(
        ["cargo", "run", "-q", "--release", "-p", "windhover-sitl", "--example", "drag_curve", "--",
         f"sitl/scenarios/zoo/{name}.toml"],
        check=True, capture_output=True, text=True).stdout
    d = np.array([[float(x) for x in line.split()] for line in out.splitlines() if line.strip()])
    return d[:, 0], d[:, 1]


def fit(v, f, t, gamma):
    """Least squares in force for C_D A and k, gamma held."""
    a = np.column_stack([0.5 * RHO * v * v * (1 + gamma * t * t), v])
    return np.linalg.lstsq(a, f, rcond=None)[0]


def invert(f, t, cda, k, gamma):
    lo, hi = 0.0, 60.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if 0.5 * RHO * cda * (1 + gamma * t * t) * mid * mid + k * mid < f:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def main():
    print("| airframe | gamma | fitted on | C_D A | k | RMS 2-12 m/s | error at 12 m/s |")
    print("|---|---:|---|---:|---:|---:|---:|")
    for name, mass in ZOO.items():
        v, f = curve(name)
        t = f / (mass * G)
        full = (v >= 2) & (v <= 12)
        pattern = (v >= 2.4) & (v <= 5.1)
        for gamma in (0.0, -1.0):
            for label, sel in (("2.5-5 m/s", pattern), ("2-12 m/s", full)):
                cda, k = fit(v[sel], f[sel], t[sel], gamma)
                err = np.array([invert(f[i], t[i], cda, k, gamma) - v[i] for i in np.where(full)[0]])
                print(f"| {name} | {gamma:+.0f} | {label} | {cda:.4f} | {k:.3f} | "
                      f"{np.sqrt(np.mean(err ** 2)):.3f} | {err[-1]:+.2f} |")
        # gamma free on 2-12 m/s: linear in (C_D A, C_D A gamma, k).
        a = np.column_stack([0.5 * RHO * v[full] ** 2, 0.5 * RHO * v[full] ** 2 * t[full] ** 2, v[full]])
        x = np.linalg.lstsq(a, f[full], rcond=None)[0]
        print(f"| {name} | free: {x[1] / x[0]:+.2f} | 2-12 m/s | {x[0]:.4f} | {x[2]:.3f} | | |")


if __name__ == "__main__":
    main()
