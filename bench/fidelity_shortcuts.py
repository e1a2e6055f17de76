#!/usr/bin/env python3
"""The cost of the shortcuts, from the sweeps bench/run-fidelity-shortcuts.sh submitted
(docs/reproduction.md, "The shortcuts measured on a 300-grain drum").

    DRUMSIM_SERVER=HOST:PORT bench/fidelity_shortcuts.py --drumsim build/client/drumsim \
        --ids ids.txt --csv docs/img/shortcuts_points.csv

ids.txt: the lines "NAME SWEEP_ID" the script printed (a line starting with # is skipped).
For every SUCCEEDED point of a full-length sweep it asks `drumsim analyze RUN --stop
decided -o json` where the same run under time.stop = decided would have stopped (the
run driver's rule replayed over the run's samples) and prints:
  1. full two turns against decided stops on the main points (sweeps full-seed*):
     strict and operational regime agreement, Delta K_min difference (m g d), particle-steps;
  2. the strict onset per (forcing, seed): the full runs' grid bracket, the decided
     replay's grid bracket, and the refinement's (sweep refine-seed1, decided runs);
  3. the subsets against the full seed-1 runs at the same (forcing, speed): the bed
     pre-rotated by 34 deg, dt = t_c/20, single-stiffness walls.
Writes every run as one CSV row. Prints figures; never passes or fails on them.
"""
import argparse
import csv
import json
import math
import statistics
import subprocess
import sys


def drumsim(exe, *args):
    out = subprocess.run([exe, *args], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def mgd_of(scene):
    d = scene["particles"]["diameter"]
    rho = scene["particles"]["density"]
    g = math.sqrt(sum(x * x for x in scene["gravity"]))
    return rho * math.pi / 6 * d ** 3 * g * d


def onset_bracket(by_speed):
    """Top-most change of the strict regime: {speed: regime} -> (outcome, low, high)."""
    speeds = sorted(by_speed)
    discrete = [w for w in speeds if by_speed[w] != "continuous"]
    if not speeds:
        return ("no_data", None, None)
    if not discrete:
        return ("always", None, speeds[0])
    top = max(discrete)
    if top == speeds[-1]:
        return ("never", top, None)
    return ("between", top, min(w for w in speeds if w > top))


def bracket_text(b):
    outcome, lo, hi = b
    if outcome == "between":
        return f"{(lo + hi) / 2:g} [{lo:g}, {hi:g}]"
    if outcome == "always":
        return f"<= {hi:g}"
    if outcome == "never":
        return f"> {lo:g}"
    return "-"


def mid(b):
    return (b[1] + b[2]) / 2 if b[0] == "between" else None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--drumsim", default="build/client/drumsim")
    ap.add_argument("--ids", required=True)
    ap.add_argument("--csv")
    args = ap.parse_args()
    sweeps = []
    for line in open(args.ids):
        line = line.strip()
        if line and not line.startswith("#"):
            name, sid = line.split()[:2]
            sweeps.append((name, sid))

    rows = []
    refine_fits = {}
    for name, sid in sweeps:
        s = drumsim(args.drumsim, "sweep", "get", sid, "-o", "json")
        labels = [f.get("label", "") for f in s["forcings"]]
        if name.startswith("refine"):
            for f in s.get("onset_fits", []):
                refine_fits[labels[f["forcing_index"]]] = f
        for p in s["points"]:
            if p["run_state"] != "SUCCEEDED":
                continue
            run = drumsim(args.drumsim, "get", p["run_id"], "-o", "json")
            summ = run["summary"]
            scene = run["scene"]
            mgd = mgd_of(scene)
            particles = int(summ.get("particles") or scene["particles"]["count"])
            steps = int(summ.get("steps", 0))
            dk = summ.get("delta_k_min")
            row = {
                "variant": name.rsplit("-seed", 1)[0],
                "sweep": name,
                "run_id": p["run_id"],
                "forcing": labels[p["forcing_index"]],
                "amplitude_um": s["forcings"][p["forcing_index"]]["amplitude"] * 1e6,
                "omega_rpm": p["omega_rpm"],
                "seed": int(scene["particles"]["seed"]),
                "refinement": p.get("refinement", False),
                "dt_s": scene["time"]["dt"],
                "pre_rotation_deg": scene["filling"]["pre_rotation_deg"],
                "wall_calibration": scene["contact"]["wall_calibration"],
                "stop_reason": summ.get("stop_reason", ""),
                "stop_time_s": summ.get("stop_time", 0),
                "regime": summ.get("regime", ""),
                "regime_strict": summ.get("regime_strict", ""),
                "gaps": summ.get("gaps", 0),
                "delta_k_min_mgd": dk / mgd if isinstance(dk, (int, float)) else "",
                "particle_steps": particles * steps,
                "settle_steps": summ.get("settle_steps", 0),
                "vibration_probe_steps": summ.get("vibration_probe_steps", 0),
                "wall_seconds": summ.get("wall_seconds", 0),
                "build_version": summ.get("build_version", ""),
            }
            if summ.get("stop_reason", "length") == "length":
                a = drumsim(args.drumsim, "analyze", p["run_id"], "--stop", "decided",
                            "-o", "json")
                d = a["decided"]
                row.update({
                    "decided_stop": d["stop"],
                    "decided_verdict": d["verdict"],
                    "decided_time_s": d["time_s"],
                    "decided_regime": d["regime"],
                    "decided_regime_strict": d["regime_strict"],
                    "decided_gaps": d["gaps"],
                    "decided_delta_k_min_mgd":
                        d["delta_k_min_mgd"] if d["delta_k_min_mgd"] is not None else "",
                    "decided_particle_steps": d["particle_steps"],
                })
            rows.append(row)

    if args.csv:
        keys = []
        for r in rows:
            keys += [k for k in r if k not in keys]
        with open(args.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(rows)
        print(f"wrote {args.csv} ({len(rows)} runs)")

    builds = sorted({r["build_version"] for r in rows if r["build_version"]})
    print("builds:", ", ".join(builds) or "-")

    # 1. Full two turns against decided stops.
    main_rows = [r for r in rows if r["variant"] == "full"]
    print("\n1. full two turns against decided stops (replayed), main points")
    print(f"{'forcing':7} {'rpm':>5} {'seed':>4}  {'full strict':11} {'decided':11} "
          f"{'verdict':10} {'t_stop/T':>8} {'dK full':>9} {'dK dec':>9}")
    agree_strict = agree_op = 0
    diffs = []
    ps_full = ps_dec = 0
    for r in sorted(main_rows, key=lambda r: (r["forcing"], r["omega_rpm"], r["seed"])):
        full_t = r["stop_time_s"] or 1
        print(f"{r['forcing']:7} {r['omega_rpm']:5g} {r['seed']:4d}  {r['regime_strict']:11} "
              f"{r['decided_regime_strict']:11} {r['decided_verdict']:10} "
              f"{r['decided_time_s'] / full_t:8.3f} "
              f"{r['delta_k_min_mgd'] if r['delta_k_min_mgd'] == '' else format(r['delta_k_min_mgd'], '9.3f'):>9} "
              f"{r['decided_delta_k_min_mgd'] if r['decided_delta_k_min_mgd'] == '' else format(r['decided_delta_k_min_mgd'], '9.3f'):>9}")
        agree_strict += r["regime_strict"] == r["decided_regime_strict"]
        agree_op += r["regime"] == r["decided_regime"]
        if r["delta_k_min_mgd"] != "" and r["decided_delta_k_min_mgd"] != "":
            diffs.append(r["decided_delta_k_min_mgd"] - r["delta_k_min_mgd"])
        ps_full += r["particle_steps"]
        ps_dec += r["decided_particle_steps"]
    n = len(main_rows)
    if n:
        print(f"points {n}; strict regime agrees {agree_strict}/{n}, operational {agree_op}/{n}")
        if diffs:
            ad = [abs(x) for x in diffs]
            print(f"Delta K_min decided - full (m g d): median |d| {statistics.median(ad):.3f}, "
                  f"max |d| {max(ad):.3f}, mean d {statistics.mean(diffs):+.3f} over {len(diffs)}")
        print(f"particle-steps: full {ps_full:.3g}, decided {ps_dec:.3g}, saved "
              f"{100 * (1 - ps_dec / ps_full):.1f}%")
        by_verdict = {}
        for r in main_rows:
            v = r["decided_verdict"]
            by_verdict.setdefault(v, []).append(r["decided_particle_steps"] / r["particle_steps"])
        for v, fr in sorted(by_verdict.items()):
            print(f"  verdict {v}: {len(fr)} runs, mean share of the full run simulated "
                  f"{statistics.mean(fr):.3f}")

    # 2. The onset per (forcing, seed).
    print("\n2. strict onset per (forcing, seed), rpm")
    print(f"{'forcing':7} {'seed':>4}  {'full grid':18} {'decided grid':18} {'refined (decided)':22}"
          f" {'refine - full':>13}")
    keys = sorted({(r["forcing"], r["seed"]) for r in main_rows})
    for forcing, seed in keys:
        pts = [r for r in main_rows if r["forcing"] == forcing and r["seed"] == seed]
        full_b = onset_bracket({r["omega_rpm"]: r["regime_strict"] for r in pts})
        dec_b = onset_bracket({r["omega_rpm"]: r["decided_regime_strict"] for r in pts})
        refined = "-"
        diff = ""
        f = refine_fits.get(forcing)
        if f:
            for so in f.get("seeds", []):
                if int(so.get("seed", 0)) == seed:
                    o = so["onset"]
                    lo, hi = o.get("low_rpm"), o.get("high_rpm")
                    refined = f"{o.get('outcome')} {o.get('omega_rpm', 0):g} [{lo}, {hi}]"
                    if o.get("outcome") == "between" and mid(full_b) is not None:
                        diff = f"{o['omega_rpm'] - mid(full_b):+.3f}"
        print(f"{forcing:7} {seed:4d}  {bracket_text(full_b):18} {bracket_text(dec_b):18} "
              f"{refined:22} {diff:>13}")
    ref_rows = [r for r in rows if r["variant"] == "refine"]
    if ref_rows:
        ps_ref = sum(r["particle_steps"] for r in ref_rows)
        ps_full1 = sum(r["particle_steps"] for r in main_rows if r["seed"] == 1)
        print(f"refinement sweep (seed 1, decided, tolerance 1 rpm): {len(ref_rows)} runs, "
              f"{ps_ref:.3g} particle-steps; the full grid of seed 1: {ps_full1:.3g}")

    # 3. Subsets against the full seed-1 runs.
    base = {(r["forcing"], r["omega_rpm"]): r for r in main_rows if r["seed"] == 1}
    for variant, what in (("prerotated", "bed pre-rotated by 34 deg"),
                          ("dt-tc20", "dt = t_c/20 = 2.5e-5 s"),
                          ("single-stiffness", "contact.wall_calibration = single_stiffness")):
        sub = [r for r in rows if r["variant"] == variant]
        if not sub:
            continue
        print(f"\n3. {what} against the study's protocol (seed 1)")
        print(f"{'forcing':7} {'rpm':>5}  {'study strict':12} {'variant':12} {'dK study':>9} "
              f"{'dK variant':>10} {'decided':12}")
        agree = 0
        for r in sorted(sub, key=lambda r: (r["forcing"], r["omega_rpm"])):
            b = base.get((r["forcing"], r["omega_rpm"]))
            if not b:
                continue
            agree += b["regime_strict"] == r["regime_strict"]
            fmt = lambda v: v if v == "" else f"{v:.3f}"
            print(f"{r['forcing']:7} {r['omega_rpm']:5g}  {b['regime_strict']:12} "
                  f"{r['regime_strict']:12} {fmt(b['delta_k_min_mgd']):>9} "
                  f"{fmt(r['delta_k_min_mgd']):>10} {r.get('decided_regime_strict', ''):12}")
        print(f"strict regime agrees {agree}/{len(sub)}")

    total = sum(r["particle_steps"] for r in rows)
    settle = sum(int(r["settle_steps"]) * 300 for r in rows)
    wall = sum(r["wall_seconds"] for r in rows)
    print(f"\nall {len(rows)} runs: {total:.3g} rotating particle-steps, "
          f"{wall:.0f} worker wall seconds (rotating phases)")


if __name__ == "__main__":
    sys.exit(main())
