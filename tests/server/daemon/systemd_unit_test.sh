#!/usr/bin/env bash
# The systemd unit's confinement (docs/security.md, "The systemd unit"):
# `systemd-analyze security --offline=yes` must score deploy/drumsimd.service at
# most 2.5 (OK). systemd-analyze comes with Debian's systemd package
# (deploy/install-deps.sh); the test skips (exit 77) only on a system that has
# no systemd at all, and fails where it could be installed but is missing.
set -uo pipefail
unit="${1:?usage: systemd_unit_test.sh UNIT_FILE [MAX_EXPOSURE]}"
max="${2:-2.5}"
if ! command -v systemd-analyze >/dev/null 2>&1; then
  if command -v dpkg-query >/dev/null 2>&1 || [ -d /run/systemd ] || [ -d /lib/systemd ]; then
    echo "FAIL: systemd-analyze is missing; install Debian's systemd package (deploy/install-deps.sh)"
    exit 1
  fi
  echo "SKIP: this system has no systemd, so systemd-analyze cannot exist here"
  exit 77
fi
out="$(systemd-analyze security --offline=yes "$unit" 2>&1)"
score="$(printf '%s\n' "$out" | sed -n 's/.*Overall exposure level for [^:]*: \([0-9.]*\).*/\1/p' | tail -1)"
if [ -z "$score" ]; then
  printf '%s\n' "$out"
  echo "FAIL: no overall exposure level in the output of systemd-analyze security"
  exit 1
fi
echo "systemd-analyze security --offline=yes $unit: exposure $score (allowed at most $max)"
if awk -v s="$score" -v m="$max" 'BEGIN { exit !(s <= m) }'; then
  exit 0
fi
printf '%s\n' "$out" | grep '✗'
echo "FAIL: exposure $score is above $max"
exit 1
