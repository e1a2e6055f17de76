#!/usr/bin/env bash
# Installs every Debian bookworm package drumsim needs to build, test and plot.
# Idempotent: quiet and fast when everything is already installed.
set -euo pipefail
PKGS=(build-essential cmake pkg-config
      libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
      libeigen3-dev libspdlog-dev libsqlite3-dev libgtest-dev
      nlohmann-json3-dev libcli11-dev gnuplot-nox sqlite3 libssl-dev openssl
      systemd)  # systemd-analyze: tests/server/systemd_unit_test.sh
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then exit 0; fi
echo "drumsim: installing ${missing[*]}" >&2
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq >/dev/null || true
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
