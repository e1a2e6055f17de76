#!/usr/bin/env bash
# The sweep demo: installs the Debian packages, builds drumsim, starts drumsimd on
# its store (./drumsim-data/drumsim.db, a free port), submits a small sweep that
# searches the onset of continuous flow, watches it, prints what the sweep
# resolves, and stops the daemon (SIGTERM drain). The store stays, so
# `drumsim sweep get ID` against a daemon on it shows everything else.
#
# The sweep (docs/reproduction.md, "The sweep demo"): a reduced drum
# (docs/examples/sweep_medium_drum.json: 1500 grains of 1 mm in a 34.7 x 6.9 mm
# drum, the paper's drum scaled to a third of its grains, from the settled bed
# turned by 34 deg, dt = t_c/20) under two of the study's forcings (a and j:
# A = 0 and 1.416 um at 120 Hz) at 3, 5 and 7 rpm with 2 seeds (independently
# filled beds), each point stopping once its regime is decided (time.stop =
# decided) and after at most 6 s of rotation, and the onset refined by
# bisection to 1 rpm per (forcing, seed) (--refine onset): 16 runs.
#
# What it prints at the end, between "== sweep demo result ==" and "== end ==",
# is only what this protocol resolves: each point's strict regime, and per
# forcing and seed the onset bracket (highest stick-slip speed, lowest speed
# from which every higher one flows]. Its stated interval: every forcing's
# combined onset (with two seeds the lower seed's bracket) lies inside the grid
# (3, 7] rpm; a single seed may still be stick-slip at 7 rpm ("> 7 (never)"),
# which is printed and not part of the claim. The bracket values are chaotic: a
# build that changes the engine's bits moves them within that interval, as
# another seed would. The demo does not print Delta K_min, the hinge fit or the
# model fit: 6 s per point at two seeds resolve no effect of the amplitude.
# ci/check-demo-docs.sh runs this and checks the doc.
#
# Environment: SKIP_BUILD=1 uses BUILD_DIR (default build) as it is, without
# installing packages or building. SWEEP_FORCINGS ("A_um:f_Hz:label ..."),
# SWEEP_OMEGAS ("3 5 7"), SWEEP_SEEDS (2), SWEEP_TOLERANCE (1 rpm) and
# SWEEP_SCENE_ARGS (the base scene and its --set overrides) replace the
# defaults; the stated interval is then the new grid's. EXECUTOR=slurm runs every
# point as a Slurm job instead (drumsimd --executor slurm, docs/service.md
# "Running on a Slurm cluster"; the Slurm tools must be on PATH, e.g.
# `bash ci/slurm-single-node.sh up`): the shared directory is DATA/shared and the
# jobs call back on the daemon's loopback port, so this is for a one-node
# cluster; SLURM_ARGS adds --slurm-* flags.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
if [ "${SKIP_BUILD:-0}" != 1 ]; then
  ./deploy/install-deps.sh
  # The project defaults to a Release build; an existing build dir keeps its type.
  cmake -S . -B "$BUILD_DIR" >/dev/null
  cmake --build "$BUILD_DIR" -j2 --target drumsimd drumsim
fi
DATA=${DRUMSIM_DATA:-$PWD/drumsim-data}
if [ "${EXECUTOR:-local}" = slurm ]; then
  command -v sbatch >/dev/null || { echo "EXECUTOR=slurm: sbatch is not on PATH (bash ci/slurm-single-node.sh up)" >&2; exit 2; }
  DRUMSIMD_ARGS="${DRUMSIMD_ARGS:-} --executor slurm --shared-dir $DATA/shared ${SLURM_ARGS:-}"
  export DRUMSIMD_ARGS
elif [ "${EXECUTOR:-local}" != local ]; then
  echo "EXECUTOR=${EXECUTOR}: expected local or slurm" >&2
  exit 2
fi
. ./deploy/daemon-lib.sh
start_drumsimd "$BUILD_DIR" "$DATA"
DRUMSIM="$BUILD_DIR/client/drumsim"

scene_args=${SWEEP_SCENE_ARGS:---scene docs/examples/sweep_medium_drum.json --set time.stop=decided --set time.duration=6}
forcings=${SWEEP_FORCINGS:-0:120:a 1.416:120:j}
omegas=${SWEEP_OMEGAS:-3 5 7}
seeds=${SWEEP_SEEDS:-2}
tolerance=${SWEEP_TOLERANCE:-1}
read -r -a args <<<"$scene_args"
for f in $forcings; do args+=(--forcing "$f"); done
for w in $omegas; do args+=(--omega "$w"); done
args+=(--seeds "$seeds" --refine onset --refine-tolerance "$tolerance")
start=$(date +%s)
id=$("$DRUMSIM" sweep submit "${args[@]}" | head -n 1)
echo "submitted sweep $id: drumsim sweep submit ${args[*]}"
status=0
"$DRUMSIM" sweep watch "$id" || status=$?
echo "sweep wall time: $(( $(date +%s) - start )) s"
if [ "${EXECUTOR:-local}" = slurm ]; then
  echo "Slurm jobs of the points (one job array; a point requeued after a TIMEOUT etc. runs in a job of its own):"
  "$DRUMSIM" list --limit 500 -o json | python3 -c '
import json, sys
runs = [r for r in json.load(sys.stdin) if r.get("sweep_id") == sys.argv[1]]
for r in sorted(runs, key=lambda r: int(r.get("sweep_point", 0))):
    print("  point %s: %s %s, slurm job %s" % (r.get("sweep_point", 0), r["id"], r["state"], r.get("slurm_job_id", "")))
' "$id"
fi
"$DRUMSIM" sweep get "$id" -o json >"$DATA/$id.json"
echo "the whole sweep: drumsim sweep get $id (the store stays in $DATA)"
python3 - "$DATA/$id.json" "$DRUMSIM" "$("$DRUMSIM" --version)" "$scene_args" "$omegas" <<'PY' || status=$?
import json, subprocess, sys

sweep = json.load(open(sys.argv[1]))
drumsim, build, scene_args = sys.argv[2], sys.argv[3], sys.argv[4]
grid = [float(w) for w in sys.argv[5].split()]
lo_grid, hi_grid = min(grid), max(grid)
# What the points cost, by the runs' own clocks (CPU time does not depend on the
# machine's load; wall time does).
cpu = steps = 0
for p in sweep["points"]:
    got = subprocess.run([drumsim, "get", p["run_id"], "-o", "json"], capture_output=True, text=True)
    if got.returncode == 0:
        summary = json.loads(got.stdout).get("summary", {})
        cpu += float(summary.get("cpu_seconds", 0) or 0)
        steps += int(summary.get("steps", 0) or 0)
print("points: %d runs, %.0f CPU s and %d steps in their rotating phases" %
      (len(sweep["points"]), cpu, steps))


def g(x):
    return "%g" % x


def onset_text(b):
    o = b.get("outcome", "")
    if o == "between":
        return "%s (%s, %s]" % (g(b["omega_rpm"]), g(b["low_rpm"]), g(b["high_rpm"]))
    if o == "always":
        return "<= %s (always)" % g(b["high_rpm"])
    if o == "never":
        return "> %s (never)" % g(b["low_rpm"])
    return "no data"


def inside(b):
    return b.get("outcome") == "between" and b["low_rpm"] >= lo_grid and b["high_rpm"] <= hi_grid


forcings = sweep["forcings"]
names = [f.get("label") or "#%d" % i for i, f in enumerate(forcings)]
speeds = sorted({p["omega_rpm"] for p in sweep["points"]})
seeds = sorted({int(p["seed"]) for p in sweep["points"]})
print("== sweep demo result ==")
print("build: %s" % build)
print("protocol: drumsim sweep submit %s, seeds %s, --refine onset to %s rpm" %
      (scene_args, " ".join(map(str, seeds)), g(sweep["refine_tolerance_rpm"])))
print("strict regime per point (d = stick-slip, c = continuous, s = slipping, ? = none;")
print("one letter per seed %s, - = not run, ! = did not succeed):" % " ".join(map(str, seeds)))
print("%-8s %7s %5s  %s rpm" % ("forcing", "A_um", "f_Hz", " ".join("%5s" % g(w) for w in speeds)))
letter = {"discrete": "d", "continuous": "c", "slipping": "s"}
for i, f in enumerate(forcings):
    cells = []
    for w in speeds:
        cell = ""
        for s in seeds:
            p = [p for p in sweep["points"]
                 if p["forcing_index"] == i and p["omega_rpm"] == w and int(p["seed"]) == s]
            if not p:
                cell += "-"
            elif p[0]["run_state"] != "SUCCEEDED":
                cell += "!"
            else:
                cell += letter.get(p[0].get("regime_strict", ""), "?")
        cells.append("%5s" % cell)
    print("%-8s %7s %5s  %s" % (names[i], g(f["amplitude"] * 1e6), g(f["frequency"]), " ".join(cells)))
print("onset of continuous flow (rpm; bracket (highest stick-slip, lowest from which all flow]);")
print("stated interval: the combined onset inside the grid (%s, %s]:" % (g(lo_grid), g(hi_grid)))
ok = True
for i in range(len(forcings)):
    fit = [o for o in sweep.get("onset_fits", []) if o.get("forcing_index", 0) == i]
    if not fit:
        print("%-8s no onset stored" % names[i])
        ok = False
        continue
    fit = fit[0]
    per_seed = "; ".join("seed %s: %s" % (o["seed"], onset_text(o["onset"])) for o in fit["seeds"])
    within = inside(fit["combined"])
    ok = ok and within
    print("%-8s %s; combined %s: %s" % (names[i], per_seed, onset_text(fit["combined"]),
                                        "inside" if within else "OUTSIDE the stated interval"))
print("not resolved here: an effect of the amplitude on the onset, Delta K_min, the hinge and")
print("the model fit (drumsim sweep get shows them; docs/reproduction.md section 0)")
print("== end ==")
sys.exit(0 if ok else 3)
PY
exit $status
