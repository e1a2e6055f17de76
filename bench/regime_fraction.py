#!/usr/bin/env python3
"""Onset of continuous flow from the regimes of a seeded sweep.

Reads the points CSV that `drumsim sweep refit ID --points-csv FILE` writes (one
row per run: forcing, omega_rpm, seed, regime, regime_strict, ...) and prints,
per forcing and speed, how many seeds the operational and the strict regime
test call continuous, and the onset speed Omega_flow: the lowest speed from
which at least half of the seeds flow continuously at every higher speed
(strict test), linearly interpolated in the fraction between the speed before
and that speed; the bracket is the interval. A regime-based alternative to the
hinge fit of Delta K_min, which reports where Delta K_min starts to rise
steeply and not where the bed stops re-sticking.

    bench/regime_fraction.py [--plot PREFIX] POINTS.csv [POINTS.csv ...]

With --plot, PREFIX.csv (forcing, omega_rpm, seeds, continuous_strict,
continuous_operational, fraction_strict) and PREFIX.svg / PREFIX.png (gnuplot:
the fraction of seeds flowing continuously against Omega, one line per forcing,
colour-blind-safe colours and distinct markers) are written as well.
"""
import collections
import csv
import subprocess
import sys

# Okabe-Ito, colour-blind safe.
COLOURS = ["#000000", "#E69F00", "#56B4E9", "#009E73", "#D55E00", "#0072B2", "#CC79A7",
           "#F0E442"]


def read_points(paths):
    """{forcing: {omega: [rows]}} of the SUCCEEDED runs, and {forcing: (A um, f Hz)}."""
    by = collections.defaultdict(lambda: collections.defaultdict(list))
    meta = {}
    for path in paths:
        for r in csv.DictReader(open(path)):
            if r["state"] != "SUCCEEDED":
                continue
            by[r["forcing"]][float(r["omega_rpm"])].append(r)
            meta[r["forcing"]] = (r["amplitude_um"], r["frequency_hz"])
    return by, meta


def onset(speeds, frac):
    """Omega_flow and its bracket from the strict fractions per speed: (w, w0, w1), with
    w0 = None when every speed flows (always) and w1 = None when the last does not (never)."""
    # lowest index k with frac[j] >= 1/2 for every j >= k
    k = len(speeds)
    while k > 0 and frac[k - 1] >= 0.5:
        k -= 1
    if k == len(speeds):
        return None, speeds[-1], None
    if k == 0:
        return speeds[0], None, speeds[0]
    w0, w1, f0, f1 = speeds[k - 1], speeds[k], frac[k - 1], frac[k]
    w = w0 + (0.5 - f0) / (f1 - f0) * (w1 - w0) if f1 > f0 else w1
    return w, w0, w1


def onsets(paths):
    """{forcing: (A um, f Hz, w, w0, w1)} over the points CSVs (see onset)."""
    by, meta = read_points(paths)
    out = {}
    for forcing, per_speed in by.items():
        speeds = sorted(per_speed)
        frac = [sum(r["regime_strict"] == "continuous" for r in per_speed[w]) / len(per_speed[w])
                for w in speeds]
        a, f = meta[forcing]
        out[forcing] = (float(a), float(f)) + onset(speeds, frac)
    return out


def main(paths, plot=None):
    by, meta = read_points(paths)
    table = []
    print("forcing  A_um   f_Hz  | per speed: rpm continuous(strict)/seeds [operational]"
          " | Omega_flow rpm [bracket]")
    for forcing in sorted(by, key=lambda f: (float(meta[f][0]), float(meta[f][1]))):
        speeds = sorted(by[forcing])
        frac = []
        cells = []
        for w in speeds:
            rs = by[forcing][w]
            strict = sum(r["regime_strict"] == "continuous" for r in rs)
            oper = sum(r["regime"] == "continuous" for r in rs)
            frac.append(strict / len(rs))
            table.append((forcing, w, len(rs), strict, oper, strict / len(rs)))
            cells.append(f"{w:g}:{strict}/{len(rs)}[{oper}]")
        w, w0, w1 = onset(speeds, frac)
        if w1 is None:
            text = f"> {w0:g} (never)"
        elif w0 is None:
            text = f"<= {w1:g} (always)"
        else:
            text = f"{w:.2f} [{w0:g}, {w1:g}]"
        a, f = meta[forcing]
        print(f"{forcing:7s} {float(a):5.3f} {float(f):6g}  | {' '.join(cells)} | {text}")
    if plot:
        write_plot(plot, table, meta)


def write_plot(prefix, table, meta):
    with open(prefix + ".csv", "w") as f:
        f.write("forcing,omega_rpm,seeds,continuous_strict,continuous_operational,"
                "fraction_strict\n")
        for row in table:
            f.write("%s,%g,%d,%d,%d,%.4f\n" % row)
    forcings = list(dict.fromkeys(r[0] for r in table))
    lines = []
    for k, forcing in enumerate(forcings):
        a, hz = meta[forcing]
        lines.append(
            f"'{prefix}.csv' using 2:(strcol(1) eq '{forcing}' ? $6 : NaN) with linespoints "
            f"lw 2 pt {k + 4} ps 1.3 lc rgb '{COLOURS[k % len(COLOURS)]}' "
            f"title '{forcing}: A = {float(a):.3g} um, f = {float(hz):g} Hz'")
    gp = (f"set datafile separator ','\nset key top left\nset grid\n"
          f"set xlabel 'drum speed {chr(0x3a9)} (rpm)'\n"
          f"set ylabel 'fraction of seeds flowing continuously (strict test)'\n"
          f"set yrange [-0.05:1.05]\nset arrow from graph 0, first 0.5 to graph 1, first 0.5 "
          f"nohead dt 2 lc rgb '#888888'\nplot " + ", \\\n     ".join(lines) + "\n")
    for term, ext in (("svg size 800,500 dynamic", "svg"), ("pngcairo size 800,500", "png")):
        subprocess.run(["gnuplot"], input=f"set terminal {term}\nset output '{prefix}.{ext}'\n"
                       + gp, text=True, check=True)


if __name__ == "__main__":
    args = sys.argv[1:]
    prefix = None
    if args[:1] == ["--plot"]:
        prefix, args = args[1], args[2:]
    if not args:
        sys.exit(__doc__)
    main(args, prefix)
