#!/bin/sh
# Checks that the docs name every drumsimd flag: each option `drumsimd --help`
# lists (the daemon's option table, server/daemon/daemon_config.cc) must appear as
# `--flag` in docs/service.md's "The daemon" section (its flag table, "Limits"
# and "Running on a Slurm cluster"). --help and --version are documented in
# docs/cli.md ("Conventions").
#
#   ci/check-docs-cli.sh [DRUMSIMD]    (default: build/server/drumsimd)
#
# Run by CTest as DocsListEveryDaemonFlag. Exit 1 naming each missing flag.
set -eu
cd "$(dirname "$0")/.."
DRUMSIMD=${1:-build/server/drumsimd}
DOC=docs/service.md
section=$(awk '/^## The daemon/{on=1; next} /^## /{on=0} on' "$DOC")
if [ -z "$section" ]; then
  echo "check-docs-cli: no \"## The daemon\" section in $DOC" >&2
  exit 1
fi
flags=$("$DRUMSIMD" --help | sed -n 's/^ *\(-[a-zA-Z], *\)\{0,1\}\(--[a-z][a-z0-9-]*\).*/\2/p' | sort -u)
if [ -z "$flags" ]; then
  echo "check-docs-cli: $DRUMSIMD --help listed no flags" >&2
  exit 1
fi
missing=0
count=0
for flag in $flags; do
  case "$flag" in --help | --version) continue ;; esac
  count=$((count + 1))
  # `--flag` followed by anything but another name character (so --tls-cert
  # does not stand for --tls-cert-chain).
  if ! printf '%s\n' "$section" | grep -q -- "\`$flag\([^a-z0-9-]\|$\)"; then
    echo "check-docs-cli: $flag (drumsimd --help) is missing from $DOC, \"The daemon\"" >&2
    missing=1
  fi
done
[ $missing -eq 0 ] && echo "check-docs-cli: all $count drumsimd flags are in $DOC"
exit $missing
