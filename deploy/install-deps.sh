#!/usr/bin/env bash
# Installs every Debian bookworm package drumsim needs to build, test and plot.
# Idempotent: quiet and fast when everything is already installed.
set -euo pipefail
PKGS=(build-essential cmake pkg-config
      libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
      libeigen3-dev libspdlog-dev libsqlite3-dev libgtest-dev
      nlohmann-json3-dev libcli11-dev gnuplot-nox sqlite3 libssl-dev openssl
      libcpp-httplib-dev chromium chromium-driver prometheus
      systemd)  # systemd-analyze: tests/server/daemon/systemd_unit_test.sh
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
command -v npm >/dev/null 2>&1 || missing+=(nodejs npm)
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
if [ ${#missing[@]} -gt 0 ]; then
  echo "drumsim: installing ${missing[*]}" >&2
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq >/dev/null || true
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
# The monitor page's chart library (uPlot, built into drumsim) and the browser
# tests' driver (playwright-core), from npm at the versions deploy/web pins, into
# <build>/web-deps: nothing is fetched at build or run time.
here="$(cd "$(dirname "$0")" && pwd)"
build="${BUILD_DIR:-build}"; case "$build" in /*) ;; *) build="$here/../$build" ;; esac
web="${DRUMSIM_WEB_DEPS:-$build/web-deps}"
if ! cmp -s "$here/web/package-lock.json" "$web/package-lock.json" ||
   [ ! -f "$web/node_modules/uplot/dist/uPlot.iife.min.js" ]; then
  echo "drumsim: npm ci into $web" >&2
  mkdir -p "$web"
  cp "$here/web/package.json" "$here/web/package-lock.json" "$web/"
  (cd "$web" && npm ci --no-audit --no-fund --loglevel=error >/dev/null)
fi
