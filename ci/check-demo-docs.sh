#!/usr/bin/env bash
# Checks that docs/reproduction.md ("The sweep demo") shows what
# deploy/run-sweep-demo.sh prints: the block between "== sweep demo result =="
# and "== end ==" of the demo's output against the fenced block between the
# doc's markers <!-- begin: run-sweep-demo result --> and
# <!-- end: run-sweep-demo result -->.
#
#   ci/check-demo-docs.sh [--output FILE] [DOC]
#   ci/check-demo-docs.sh --self-test [DOC]
#
# Without --output it runs the demo (SKIP_BUILD=1 BUILD_DIR=... to use an
# existing build; 16 runs, tens of CPU minutes: not part of the default test
# suite) and keeps its output in ./drumsim-out/sweep-demo.log. With --output it
# checks a saved output instead.
# - Same build (the blocks' "build:" lines are equal): the blocks must be equal,
#   line for line (the demo is deterministic for one build).
# - Another build: its bits may differ, so the values may too, but the demo's
#   protocol, forcings and stated interval must be the doc's, and every
#   forcing's combined onset must lie inside the stated interval ("inside" on
#   its line, and its bracket within the interval), in the doc as in the output.
# --self-test (seconds; CTest DemoDocsCheckerSelfTest) checks the checker on
# outputs made from the doc's own block: itself holds; a changed value under the
# same build does not; a changed value under another build holds; an onset
# outside the stated interval, or another protocol, under another build does not.
# Exit 0: the doc holds; 1: it does not (the difference printed).
set -euo pipefail
self=$(realpath "$0")
output=
self_test=0
doc=
while [ $# -gt 0 ]; do
  case $1 in
    --output) output=$(realpath "$2"); shift 2 ;;
    --self-test) self_test=1; shift ;;
    -h|--help) sed -n 2,25p "$0"; exit 0 ;;
    *) doc=$(realpath "$1"); shift ;;
  esac
done
cd "$(dirname "$self")/.."
doc=${doc:-$PWD/docs/reproduction.md}
if [ "$self_test" = 1 ]; then
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
  # The doc's block as the demo prints it.
  sed -n '/^<!-- begin: run-sweep-demo result -->$/,/^<!-- end: run-sweep-demo result -->$/p' "$doc" |
    grep -v '^<!--' | grep -v '^```' >"$work/same.txt"
  grep -q '^== sweep demo result ==$' "$work/same.txt" || { echo "self-test: no block in $doc"; exit 1; }
  # A digit changed in the first onset line (after "stated interval").
  awk 'f && !d && /seed/ { sub(/[0-9]/, "9"); d = 1 } /^stated interval/ { f = 1 } { print }' \
    "$work/same.txt" >"$work/changed.txt"
  sed 's/^build: .*/build: drumsim 0.0.0+other.x86-64-v3/' "$work/changed.txt" >"$work/other.txt"
  sed 's/: inside$/: OUTSIDE the stated interval/' "$work/other.txt" >"$work/outside.txt"
  sed 's/^protocol: /protocol: --set time.duration=3 /' "$work/other.txt" >"$work/protocol.txt"
  cmp -s "$work/same.txt" "$work/changed.txt" && { echo "self-test: no digit to change"; exit 1; }
  failed=0
  for case in same:0 changed:1 other:0 outside:1 protocol:1; do
    name=${case%%:*} want=${case##*:} got=0
    "$self" --output "$work/$name.txt" "$doc" >"$work/$name.log" 2>&1 || got=$?
    if [ "$got" != "$want" ]; then
      echo "self-test: $name: exit $got, expected $want"; cat "$work/$name.log"; failed=1
    fi
  done
  [ $failed = 0 ] && echo "self-test: the checker passes and fails as it should on $doc"
  exit $failed
fi
if [ -z "$output" ]; then
  mkdir -p drumsim-out
  output=drumsim-out/sweep-demo.log
  DRUMSIM_DATA=${DRUMSIM_DATA:-$(mktemp -d)} ./deploy/run-sweep-demo.sh 2>&1 | tee "$output" || true
fi
python3 - "$output" "$doc" <<'PY'
import re
import sys

out_path, doc_path = sys.argv[1], sys.argv[2]


def block(lines, begin, end, what):
    try:
        i = next(k for k, l in enumerate(lines) if l.strip() == begin)
        j = next(k for k in range(i + 1, len(lines)) if lines[k].strip() == end)
    except StopIteration:
        sys.exit("check-demo-docs: no '%s' ... '%s' block in %s" % (begin, end, what))
    return lines[i + 1:j]


out = block(open(out_path).read().splitlines(), "== sweep demo result ==", "== end ==", out_path)
doc = block(open(doc_path).read().splitlines(), "<!-- begin: run-sweep-demo result -->",
            "<!-- end: run-sweep-demo result -->", doc_path)
doc = [l for l in doc if not l.startswith("```")]
if doc and doc[0].strip() == "== sweep demo result ==":
    doc = doc[1:]
if doc and doc[-1].strip() == "== end ==":
    doc = doc[:-1]


def field(lines, prefix):
    return next((l for l in lines if l.startswith(prefix)), None)


def onset_lines(lines):
    # The lines after the "stated interval" line up to "not resolved".
    i = next((k for k, l in enumerate(lines) if l.startswith("stated interval")), None)
    j = next((k for k, l in enumerate(lines) if l.startswith("not resolved")), len(lines))
    return [] if i is None else lines[i + 1:j]


failures = []
build_out, build_doc = field(out, "build:"), field(doc, "build:")
if build_out is None or build_doc is None:
    failures.append("a block has no build line (output %r, doc %r)" % (build_out, build_doc))
elif build_out == build_doc:
    if out != doc:
        failures.append("same build (%s), different text:" % build_out[7:])
        for k in range(max(len(out), len(doc))):
            o = out[k] if k < len(out) else "(none)"
            d = doc[k] if k < len(doc) else "(none)"
            if o != d:
                failures.append("  doc:    %s\n  prints: %s" % (d, o))
    mode = "exact (same build)"
else:
    mode = "within the stated interval (doc %s, output %s)" % (build_doc[7:], build_out[7:])
    for prefix in ("protocol:", "stated interval"):
        if field(out, prefix) != field(doc, prefix):
            failures.append("%s differs:\n  doc:    %s\n  prints: %s" %
                            (prefix, field(doc, prefix), field(out, prefix)))
    # The stated interval, "(lo, hi]", and each forcing's combined bracket inside it
    # (the demo's own "inside" word is checked too, not trusted alone).
    stated = re.search(r"\(([-+.\deE]+), ([-+.\deE]+)\]", field(doc, "stated interval") or "")
    if stated is None:
        failures.append("doc: no (lo, hi] in its stated interval line")
    for name, lines in (("doc", doc), ("output", out)):
        onsets = onset_lines(lines)
        if not onsets:
            failures.append("%s: no onset lines" % name)
        for l in onsets:
            combined = l[l.find("combined "):] if "combined " in l else ""
            brackets = re.findall(r"\(([-+.\deE]+), ([-+.\deE]+)\]", combined)
            inside = (l.rstrip().endswith(": inside") and stated is not None and len(brackets) == 1
                      and float(stated.group(1)) <= float(brackets[0][0])
                      and float(brackets[0][1]) <= float(stated.group(2)))
            if not inside:
                failures.append("%s: outside the stated interval: %s" % (name, l))
    forcing_names = lambda lines: [l.split()[0] for l in onset_lines(lines) if l.split()]
    if forcing_names(out) != forcing_names(doc):
        failures.append("forcings differ: doc %s, output %s" % (forcing_names(doc), forcing_names(out)))
if failures:
    print("check-demo-docs: %s does not show what the demo prints (%s):" % (doc_path, mode))
    print("\n".join(failures))
    sys.exit(1)
print("check-demo-docs: %s holds, %s" % (doc_path, mode))
PY
