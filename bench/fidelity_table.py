#!/usr/bin/env python3
"""One line per run of a fidelity sweep (bench/run-fidelity.sh): forcing, Omega, seed,
state, regime (lax and strict), Delta K_min (lowest, in m g d), stop reason and time,
the share of the two turns simulated, and the particle-steps; then the totals.

    bench/fidelity_table.py RUNS.jsonl [...]
"""
import json
import sys

MGD = 1.308997e-6 * 9.81 * 1e-3  # J


def scene_value(scene, section, key, default=None):
    return (scene or {}).get(section, {}).get(key, default)


def main(paths):
    rows = []
    for path in paths:
        with open(path) as f:
            for line in f:
                if line.strip():
                    rows.append(json.loads(line))
    print(f"{'run':<18} {'A um':>6} {'f Hz':>5} {'rpm':>5} {'seed':>4} {'state':<9} "
          f"{'regime':<10} {'strict':<10} {'dKmin mgd':>9} {'stop':<8} {'t_stop s':>8} "
          f"{'of 2 turns':>10} {'p-steps':>9} build")
    total_steps = 0.0
    full_steps = 0.0
    for r in rows:
        run = r.get("run", r)
        sc = run.get("scene", {})
        sm = run.get("summary", {})
        rpm = scene_value(sc, "drum", "omega_rpm", 0)
        amp = scene_value(sc, "vibration", "amplitude", 0) * 1e6
        freq = scene_value(sc, "vibration", "frequency", 0)
        seed = scene_value(sc, "particles", "seed", 0)
        n = sm.get("particles") or scene_value(sc, "particles", "count", 0)
        steps = float(sm.get("steps", 0))
        dt = scene_value(sc, "time", "dt", 1e-5)
        length = 2 * 60.0 / rpm if rpm else 0
        t_stop = sm.get("stop_time", 0)
        dk = sm.get("delta_k_min_lowest")
        total_steps += steps * n
        full_steps += (length / dt) * n if dt else 0
        print(f"{run.get('id', '?'):<18} {amp:6.3f} {freq:5.0f} {rpm:5.2f} {seed:4} "
              f"{run.get('state', '?'):<9} {sm.get('regime', ''):<10} "
              f"{sm.get('regime_strict', ''):<10} "
              f"{(dk / MGD) if dk is not None else float('nan'):9.3f} "
              f"{sm.get('stop_reason', ''):<8} {t_stop:8.2f} "
              f"{(t_stop / length) if length else 0:10.3f} {steps * n:9.3g} "
              f"{sm.get('build_version', '')}")
    if full_steps:
        print(f"particle-steps: {total_steps:.4g} simulated, {full_steps:.4g} for two whole turns "
              f"({100 * (1 - total_steps / full_steps):.1f}% saved by the decided stops)")


if __name__ == "__main__":
    main(sys.argv[1:])
