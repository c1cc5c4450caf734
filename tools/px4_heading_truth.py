#!/usr/bin/env python3
"""PX4 SIH's heading during a self-calibration pattern, against its truth.

`python3 tools/px4_heading_truth.py [RUN_DIR ...]` (numpy, pyulog) reads the
folders `cargo test --release --test firmware px4_sih_sixteen_steps` leaves
(`/tmp/windhover-test-fw-px4-*` by default: PX4's ULog under `log/`, the
daemon's `p1/daemon.log` and `p1/selfcal-*.csv`). SIH logs its ground
truth (`vehicle_attitude_groundtruth`) beside the EKF's attitude and the
bias-corrected body rates (`vehicle_angular_velocity`, what ATTITUDE
reports), so for each run it prints:

- the compass correction the daemon fitted, and PX4's true heading error
  (truth minus estimate) over the last 3 s of OFFBOARD: the firmware
  test's comparison;
- "gyro miss": the true turn minus the body rates integrated (as
  `yaw_track` integrates them), over the pattern, deg: what referring the
  legs to the end through the gyros cannot know;
- "gyro over 60 s": the RMS change of that integration error over 60 s
  windows of the whole flight (after its first minute): the floor under
  what `yaw_track` can leave of PX4's heading wander over a minute, the
  firmware test's premise;
- what a fit would miss if it were the mean over the legs' times of the
  legs' heading errors: referred through the gyros to the end with one
  bias ("ref"), the same with a bias drifting linearly in time taken at
  the last leg ("ref+drift"), and not referred ("raw").
It is an idealised model of the fit (equal weights, no noise), meant to
say which way of referring the legs lands nearer PX4's error at the end.
"""
import csv
import glob
import os
import re
import sys

import numpy as np
from pyulog import ULog


def yaw(q):
    return np.arctan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))


def roll_pitch(q):
    roll = np.arctan2(2 * (q[0] * q[1] + q[2] * q[3]), 1 - 2 * (q[1] ** 2 + q[2] ** 2))
    pitch = np.arcsin(np.clip(2 * (q[0] * q[2] - q[3] * q[1]), -1, 1))
    return roll, pitch


def quat(d, t):
    return [np.interp(t, d["timestamp_sample"] / 1e6, d["q[%d]" % i]) for i in range(4)]


def integration_error(est, truth, rates, t):
    """True turn minus the body rates integrated, deg, at times t."""
    yt = np.unwrap(yaw(quat(truth, t)))
    roll, pitch = roll_pitch(quat(est, t))
    # Euler yaw rate from the body rates, as yaw_track does.
    ts = rates["timestamp_sample"] / 1e6
    q, r = np.interp(t, ts, rates["xyz[1]"]), np.interp(t, ts, rates["xyz[2]"])
    psi_dot = (q * np.sin(roll) + r * np.cos(roll)) / np.cos(pitch)
    turn = np.concatenate([[0], np.cumsum(0.5 * (psi_dot[1:] + psi_dot[:-1]) * np.diff(t))])
    return np.degrees((yt - yt[0]) - turn), turn


def gyro_over_60_s(est, truth, rates, t):
    t = t[t > t[0] + 60]
    miss, _ = integration_error(est, truth, rates, t)
    j = np.searchsorted(t, t + 60)
    ok = j < len(t)
    return float(np.sqrt(np.mean(np.square(miss[j[ok]] - miss[ok]))))


def run(folder):
    ulgs = glob.glob(folder + "/log/*/*.ulg")
    legs = glob.glob(folder + "/p1/selfcal-*.csv")
    if not ulgs or not legs:
        return None
    log = open(folder + "/p1/daemon.log").read()
    m = re.search(r"heading correction ([-+0-9.]+) \+- ([0-9.]+)", log)
    topics = {x.name: x.data for x in ULog(ulgs[0]).data_list}
    est, truth = topics["vehicle_attitude"], topics["vehicle_attitude_groundtruth"]
    rates = topics["vehicle_angular_velocity"]
    off = topics["offboard_control_mode"]["timestamp"] / 1e6
    t_end = off[-1]
    t = rates["timestamp_sample"] / 1e6
    minute = gyro_over_60_s(est, truth, rates, t[::4])
    keep = (t > off[0] - 20) & (t < t_end + 10)
    t = t[keep]
    ye = np.unwrap(yaw(quat(est, t)))
    yt = np.unwrap(yaw(quat(truth, t)))
    gyro_miss, turn = integration_error(est, truth, rates, t)
    err = np.degrees(yt - ye)
    err = (err + 180) % 360 - 180
    drift = np.degrees((ye - ye[0]) - turn)
    referred = err + drift
    rows = list(csv.DictReader(open(legs[0])))
    tl = np.array([float(x["t_s"]) for x in rows])
    end = np.abs(t - (t_end - 1.5)) <= 1.5
    e_end, r_end = err[end].mean(), referred[end].mean()
    at = lambda a: np.interp(tl, t, a)
    lin = np.vstack([np.ones_like(tl), tl - tl.max()]).T
    ref_drift = np.linalg.lstsq(lin, at(referred), rcond=None)[0][0] - r_end
    fitted = (float(m.group(1)), float(m.group(2))) if m else (float("nan"), float("nan"))
    return {
        "run": os.path.basename(folder),
        "fitted": fitted,
        "at_end": e_end,
        "gyro_miss": gyro_miss[(t >= off[0]) & (t <= t_end)],
        "minute": minute,
        "ref": at(referred).mean() - r_end,
        "ref_drift": ref_drift,
        "raw": at(err).mean() - e_end,
    }


def main():
    folders = sys.argv[1:] or sorted(glob.glob("/tmp/windhover-test-fw-px4-*"), key=os.path.getmtime)
    out = [r for r in map(run, folders) if r]
    print("| run | fitted (se) | PX4 error at end | fit missed by | gyro miss over the pattern, range | gyro over 60 s, RMS | idealised miss: ref / ref+drift / raw |")
    print("|---|---:|---:|---:|---|---:|---|")
    for r in out:
        f, se = r["fitted"]
        g = r["gyro_miss"]
        print(
            f"| {r['run']} | {f:+.2f} ({se:.2f}) | {r['at_end']:+.2f} | {f - r['at_end']:+.2f} | "
            f"{g.min():+.1f} to {g.max():+.1f} | {r['minute']:.2f} | {r['ref']:+.2f} / {r['ref_drift']:+.2f} / {r['raw']:+.2f} |"
        )
    if out:
        rms = lambda xs: float(np.sqrt(np.mean(np.square(xs))))
        print(
            f"RMS over {len(out)} runs: fit missed by {rms([r['fitted'][0] - r['at_end'] for r in out]):.2f}; "
            f"idealised ref {rms([r['ref'] for r in out]):.2f}, ref+drift {rms([r['ref_drift'] for r in out]):.2f}, "
            f"raw {rms([r['raw'] for r in out]):.2f} deg; gyro over 60 s {min(r['minute'] for r in out):.2f} "
            f"to {max(r['minute'] for r in out):.2f} deg RMS"
        )


if __name__ == "__main__":
    main()
