#!/usr/bin/env python3
"""The code-option runs side by side: one markdown row per configuration, forcing and speed.

Reads the points CSVs that `drumsim sweep refit ID --points-csv FILE` wrote, one per
configuration, given as LABEL=FILE (bench/run-reproduction.sh options writes
options_<label>_points.csv), and prints per (configuration, forcing, Omega) the seeds'
Delta K_min by the lowest sample and by the mean over gaps (m g d, seed by seed), the
vibration floor and how many seeds each regime test calls continuous. A last table
gives, per configuration and forcing, the mean over speeds and seeds of the gap-mean
Delta K_min and the runs called continuous by the strict test.

    bench/options_table.py default=OUT/options_default_points.csv \\
        unprojected=OUT/options_unprojected_points.csv ...
"""
import collections
import csv
import sys

MGD = 1.284e-8  # J, m g d of the paper's grains


def main(specs):
    rows = collections.defaultdict(list)
    order = []
    for spec in specs:
        label, path = spec.split("=", 1)
        order.append(label)
        for r in csv.DictReader(open(path)):
            if r["state"] != "SUCCEEDED":
                continue
            rows[(label, r["forcing"], float(r["omega_rpm"]))].append(r)
    print("| configuration | forcing | Omega (rpm) | lowest, per seed (m g d) | gap_mean, per seed "
          "| floor | continuous: operational / strict |")
    print("|---|---|---|---|---|---|---|")
    totals = collections.defaultdict(lambda: [0.0, 0, 0])
    for key in sorted(rows, key=lambda k: (order.index(k[0]), k[1], k[2])):
        rs = sorted(rows[key], key=lambda r: int(r["seed"]))
        low = " / ".join("%.2f" % (float(r["delta_k_min_lowest_J"]) / MGD) for r in rs)
        gap = " / ".join("%.2f" % (float(r["delta_k_min_gap_mean_J"]) / MGD) for r in rs)
        floor = sum(float(r["vibration_floor_J"]) for r in rs) / len(rs) / MGD
        oper = sum(r["regime"] == "continuous" for r in rs)
        strict = sum(r["regime_strict"] == "continuous" for r in rs)
        print(f"| {key[0]} | {key[1]} | {key[2]:g} | {low} | {gap} | {floor:.2f} | "
              f"{oper}/{len(rs)} / {strict}/{len(rs)} |")
        t = totals[(key[0], key[1])]
        t[0] += sum(float(r["delta_k_min_gap_mean_J"]) / MGD for r in rs)
        t[1] += len(rs)
        t[2] += strict
    print()
    print("| configuration | forcing | runs | mean gap_mean Delta K_min (m g d) "
          "| continuous (strict) |")
    print("|---|---|---|---|---|")
    for key in sorted(totals, key=lambda k: (order.index(k[0]), k[1])):
        s, n, c = totals[key]
        print(f"| {key[0]} | {key[1]} | {n} | {s / n:.2f} | {c}/{n} |")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
