#!/bin/sh
# cmake --install BUILD --prefix PREFIX, then check what deploy/drumsimd.service
# and docs/service.md promise is there. Usage: install_layout_test.sh BUILD PREFIX
set -eu
build=$1 prefix=$2
rm -rf "$prefix"
cmake --install "$build" --prefix "$prefix" >/dev/null
fail() { echo "install layout: $*" >&2; exit 1; }
for b in drumsim drumsimd; do
  [ -x "$prefix/bin/$b" ] || fail "bin/$b missing"
  "$prefix/bin/$b" --version | grep -q "^$b " || fail "$b --version"
done
# Every doc the unit's Documentation= line names.
for url in $(sed -n 's/^Documentation=//p' "$prefix/share/doc/drumsim/examples/drumsimd.service"); do
  doc=${url#file:///usr/local/}
  [ -f "$prefix/$doc" ] || fail "$doc (named by drumsimd.service) missing"
done
[ -f "$prefix/share/doc/drumsim/examples/drumsimd.example.toml" ] || fail "example config missing"
"$prefix/bin/drumsimd" --config "$prefix/share/doc/drumsim/examples/drumsimd.example.toml" \
  --listen 127.0.0.1:0 --tls-cert "" --tls-key "" --tokens "" --print-config >/dev/null ||
  fail "the installed example config does not read"
echo "install layout: ok ($prefix)"
