#!/usr/bin/env python3
"""Per-gap minima of K - K_rigid for the runs of docs/reproduction_options.md.

For every run directory <config>_A<A>_W<W>_s<S> under the given root, reads summary.json
(delta_k_min, regime, avalanche_count, the steady window) and samples.csv, and repeats
engine/analysis/run_analysis.cc's excursion detection on e = K - K_rigid over the steady
window (peaks: e rises above e_min + 0.5 P, ends below e_min + 0.2 P, P = e_max - e_min,
none if P < 5 m g d). For every gap between consecutive peaks it takes min e over the
samples strictly between them, and reports the lowest and the median gap minimum.
Energies in m g d = m 9.81 d (1.284e-8 J for the paper's grain).

Usage: reproduction_options_analyze.py ROOT > table.md   (also writes ROOT/table.csv)
"""
import csv
import json
import math
import os
import re
import statistics
import sys

ROOT = sys.argv[1] if len(sys.argv) > 1 else "/work/exp-options"
PAT = re.compile(r"^(?P<cfg>[a-z0-9]+)_A(?P<A>[0-9.]+)_W(?P<W>[0-9.]+)_s(?P<S>[0-9]+)$")


def analyze(d):
    with open(os.path.join(d, "summary.json")) as f:
        sm = json.load(f)
    sc = sm["scene"]
    dia = sc["particles"]["diameter"]
    m = sc["particles"]["density"] * math.pi * dia ** 3 / 6
    mgd = m * 9.81 * dia
    t, e = [], []
    with open(os.path.join(d, "samples.csv")) as f:
        for row in csv.DictReader(f):
            t.append(float(row["time"]))
            e.append(float(row["kinetic_translational"]) - float(row["kinetic_rigid"]))
    T = t[-1]
    w0, w1 = sc["analysis"]["steady_window_start"] * T, sc["analysis"]["steady_window_end"] * T
    tol = 1e-12 * max(1.0, abs(T))
    ew = [x for x, ti in zip(e, t) if w0 - tol <= ti <= w1 + tol]
    e_min, e_max = min(ew), max(ew)
    P = e_max - e_min
    peaks = []
    if P >= 5 * mgd and P > 0:
        enter, leave = e_min + 0.5 * P, e_min + 0.2 * P
        inside = False
        for j, x in enumerate(ew):
            if not inside:
                if x > enter:
                    inside = True
                    peaks.append(j)
            else:
                if x > ew[peaks[-1]]:
                    peaks[-1] = j
                if x < leave:
                    inside = False
    gaps = [min(ew[peaks[p] + 1:peaks[p + 1]]) for p in range(len(peaks) - 1)
            if peaks[p + 1] > peaks[p] + 1]
    return {
        "delta_k_min": sm.get("delta_k_min"), "regime": sm.get("regime"),
        "avalanche_count": sm.get("avalanche_count"), "mgd": mgd,
        "gap_lowest": min(gaps) / mgd if gaps else float("nan"),
        "gap_median": statistics.median(gaps) / mgd if gaps else float("nan"),
        "gaps": len(gaps), "peak_max": max(ew[p] for p in peaks) / mgd if peaks else float("nan"),
        "status": sm.get("status"), "wall_seconds": sm.get("wall_seconds"),
        "period": sm.get("mean_avalanche_period"), "angle_before": sm.get("surface_angle_before"),
        "angle_after": sm.get("surface_angle_after"),
    }


def main():
    rows = []
    for name in sorted(os.listdir(ROOT)):
        mt = PAT.match(name)
        d = os.path.join(ROOT, name)
        if not mt or not os.path.isfile(os.path.join(d, "summary.json")):
            continue
        r = analyze(d)
        r.update(cfg=mt["cfg"], A=float(mt["A"]), W=float(mt["W"]), S=int(mt["S"]), dir=name)
        rows.append(r)
    order = {"default": 0, "unprojected": 1, "breathing": 2, "roll25": 3}
    rows.sort(key=lambda r: (r["A"], r["W"], order.get(r["cfg"], 9), r["S"]))
    with open(os.path.join(ROOT, "table.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["config", "A_um", "omega_rpm", "seed", "delta_k_min_mgd", "regime", "avalanche_count",
                    "gaps", "gap_min_lowest_mgd", "gap_min_median_mgd", "largest_peak_mgd", "mean_period_s",
                    "surface_angle_before_deg", "surface_angle_after_deg", "dir"])
        for r in rows:
            w.writerow([r["cfg"], r["A"], r["W"], r["S"], r["delta_k_min"] / r["mgd"], r["regime"],
                        r["avalanche_count"], r["gaps"], r["gap_lowest"], r["gap_median"], r["peak_max"], r["period"],
                        r["angle_before"], r["angle_after"], r["dir"]])
    print("| config | A (um) | Omega (rpm) | seed | delta_k_min (m g d) | regime | avalanches | gaps "
          "| lowest gap min (m g d) | median gap min (m g d) | largest peak (m g d) | period (s) | angle before/after (deg) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    f = lambda v: "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.2f}"
    for r in rows:
        print(f"| {r['cfg']} | {r['A']:g} | {r['W']:g} | {r['S']} | {f(r['delta_k_min'] / r['mgd'])} | "
              f"{r['regime']} | {r['avalanche_count']} | {r['gaps']} | {f(r['gap_lowest'])} | "
              f"{f(r['gap_median'])} | {f(r['peak_max'])} | {f(r['period'])} | "
              f"{f(r['angle_before'])} / {f(r['angle_after'])} |")


if __name__ == "__main__":
    main()
