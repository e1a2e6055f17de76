#!/usr/bin/env python3
"""Fig. 3b from one or more sweeps: Omega_c(A) per measure against the study's model.

Reads what `drumsim sweep refit ID --points-csv P --fits-csv F` wrote for each sweep
(several sweeps of one drum and protocol combine: a sweep that ran forcings a, h+, e and
one that ran f, h give the four 120 Hz amplitudes) and, for the forcings at one frequency
(default 120 Hz), writes

  PREFIX_hinge.csv   amplitude,omega_c,omega_c_low,omega_c_high: the hinge Omega_c of one
                     Delta K_min definition (--definition, default gap_mean) with its 95%
                     interval, from the fits CSV's operational-veto rows
  PREFIX_onset.csv   the same columns for the strict onset of continuous flow (the lowest
                     speed from which at least half of the seeds flow at every higher speed,
                     bench/regime_fraction.py), the bracket as the interval

and draws each with `drumsim plot critical` (the model's Hopf curve with the study's
parameters over the points: PREFIX_hinge.{svg,png}, PREFIX_onset.{svg,png}). It prints a
table of both measures against the model's Omega_c(A) and the rms difference in rpm.
Forcings without a transition (or never/always flowing) are listed and left out of the
plot and the rms.

    bench/fig3b.py --out PREFIX [--drumsim BIN] [--definition D] [--frequency HZ] \\
        --points P.csv [--points P2.csv ...] --fits F.csv [--fits F2.csv ...]
"""
import argparse
import csv
import math
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import regime_fraction  # noqa: E402


def model_omega_c(drumsim, amplitude_um):
    out = subprocess.run([drumsim, "model", "critical", "--amplitude", repr(amplitude_um), "--csv"],
                         check=True, capture_output=True, text=True).stdout
    return float(list(csv.DictReader(out.splitlines()))[0]["omega_c_upper"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--drumsim", default="build/client/drumsim")
    ap.add_argument("--definition", default="gap_mean")
    ap.add_argument("--frequency", type=float, default=120)
    ap.add_argument("--points", action="append", required=True)
    ap.add_argument("--fits", action="append", required=True)
    a = ap.parse_args()

    hinge = {}  # forcing -> (A, w, lo, hi)
    for path in a.fits:
        for r in csv.DictReader(open(path)):
            if (r["definition"] != a.definition or r["regime_test"] != "operational"
                    or abs(float(r["frequency_hz"]) - a.frequency) > 1e-9):
                continue
            if r["outcome"] == "transition":
                hinge[r["forcing"]] = (float(r["amplitude_um"]), float(r["omega_c_rpm"]),
                                       float(r["interval_low_rpm"]),
                                       float(r["interval_high_rpm"]))
            elif r["outcome"] != "insufficient_data" or r["forcing"] not in hinge:
                hinge.setdefault(r["forcing"], (float(r["amplitude_um"]), r["outcome"]))
    onset = {f: v for f, v in regime_fraction.onsets(a.points).items()
             if abs(v[1] - a.frequency) < 1e-9}

    rows_h, rows_o = [], []
    sq_h, sq_o = [], []
    print(f"forcing  A (um)  model  hinge {a.definition} [95%]        strict onset [bracket]")
    forcings = sorted(set(hinge) | set(onset),
                      key=lambda f: (hinge.get(f) or onset.get(f))[0])
    for f in forcings:
        amp = (hinge.get(f) or onset.get(f))[0]
        model = model_omega_c(a.drumsim, amp)
        h = hinge.get(f)
        if h and len(h) == 4:
            rows_h.append(h)
            sq_h.append((h[1] - model) ** 2)
            htext = f"{h[1]:.2f} [{h[2]:.2f}, {h[3]:.2f}]"
        else:
            htext = h[1] if h else "-"
        o = onset.get(f)
        if o and o[2] is not None and o[3] is not None and o[4] is not None:
            rows_o.append((amp, o[2], o[3], o[4]))
            sq_o.append((o[2] - model) ** 2)
            otext = f"{o[2]:.2f} [{o[3]:g}, {o[4]:g}]"
        else:
            otext = "never" if o and o[4] is None else ("always" if o else "-")
        print(f"{f:7s} {amp:6.3f}  {model:5.2f}  {htext:28s}  {otext}")
    for name, sq in (("hinge", sq_h), ("strict onset", sq_o)):
        if sq:
            print(f"rms difference from the model ({name}, {len(sq)} amplitudes): "
                  f"{math.sqrt(sum(sq) / len(sq)):.2f} rpm")
    for suffix, rows in (("hinge", rows_h), ("onset", rows_o)):
        path = f"{a.out}_{suffix}.csv"
        with open(path, "w") as out:
            out.write("amplitude,omega_c,omega_c_low,omega_c_high\n")
            for r in rows:
                out.write("%g,%.6g,%.6g,%.6g\n" % r)
        if rows:
            subprocess.run([a.drumsim, "plot", "critical", "--csv", path,
                            "--out", f"{a.out}_{suffix}_plot"], check=True,
                           stdout=subprocess.DEVNULL)


if __name__ == "__main__":
    main()
