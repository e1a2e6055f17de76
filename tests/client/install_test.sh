#!/bin/sh
# InstallTest: `cmake --install BUILD --prefix TMP` installs both binaries, the
# docs the systemd unit names and the example config; the installed binaries run
# (--version) and the installed drumsimd serves the installed drumsim.
#   tests/client/install_test.sh BUILD_DIR
set -eu
build=$1
prefix=$(mktemp -d "${TMPDIR:-/tmp}/drumsim-install.XXXXXX")
trap 'kill "$daemon" 2>/dev/null || true; rm -rf "$prefix"' EXIT
daemon=
cmake --install "$build" --prefix "$prefix" >/dev/null
fail() { echo "InstallTest: $*" >&2; exit 1; }
for f in bin/drumsim bin/drumsimd; do [ -x "$prefix/$f" ] || fail "missing $f"; done
for f in share/doc/drumsim/service.md share/doc/drumsim/security.md share/doc/drumsim/cli.md \
         share/doc/drumsim/README.md share/doc/drumsim/examples/drumsimd.example.toml \
         share/doc/drumsim/examples/drumsimd.service; do
  [ -s "$prefix/$f" ] || fail "missing $f"
done
# The unit's Documentation= files are installed where it says (below the prefix).
for doc in $(sed -n 's|^Documentation=||p' "$prefix/share/doc/drumsim/examples/drumsimd.service"); do
  path=${doc#file:///usr/local/}
  [ -s "$prefix/$path" ] || fail "the unit names $doc, not installed"
done
"$prefix/bin/drumsim" --version | grep -q '^drumsim 0.1.0+' || fail "drumsim --version"
"$prefix/bin/drumsimd" --version | grep -q '^drumsimd 0.1.0+' || fail "drumsimd --version"
# The installed example config reads (its TLS and token files taken away: flags win).
"$prefix/bin/drumsimd" --config "$prefix/share/doc/drumsim/examples/drumsimd.example.toml" \
  --listen 127.0.0.1:0 --tls-cert "" --tls-key "" --tokens "" --print-config >/dev/null ||
  fail "the installed example config does not read"
# The installed daemon and client talk.
"$prefix/bin/drumsimd" --listen 127.0.0.1:0 --port-file "$prefix/port" --store "$prefix/s/drumsim.db" \
  --workers 1 2>"$prefix/d.log" &
daemon=$!
i=0
while [ ! -s "$prefix/port" ] && [ $i -lt 100 ]; do sleep 0.1; i=$((i + 1)); done
[ -s "$prefix/port" ] || fail "the installed drumsimd did not listen: $(cat "$prefix/d.log")"
i=0
until "$prefix/bin/drumsim" list --server "127.0.0.1:$(cat "$prefix/port")" --timeout 2 >/dev/null 2>&1; do
  i=$((i + 1)); [ $i -lt 50 ] || fail "the installed drumsim cannot list: $(cat "$prefix/d.log")"; sleep 0.2
done
echo "InstallTest: ok"
