#!/bin/sh
# Checks that every C++ file is formatted by the repository's .clang-format
# (clang-format from Debian: apt-get install clang-format); .ci/run calls it.
# Lines stay within the 100-column limit; long raw-string fixtures in tests are
# split into adjacent literals (R"(...)" R"(...)"), which leaves their text as is.
#
#   ci/check-format.sh            list the files clang-format would change; exit 1 if any
#   ci/check-format.sh --fix      format them in place
set -eu
cd "$(dirname "$0")/.."
CF=${CLANG_FORMAT:-clang-format}
command -v "$CF" >/dev/null 2>&1 || { echo "check-format: $CF not found (apt-get install clang-format)" >&2; exit 1; }
files=$(git ls-files '*.cc' '*.h' '*.proto')
if [ "${1:-}" = "--fix" ]; then
  echo "$files" | xargs "$CF" -i --style=file
  exit 0
fi
bad=0
for f in $files; do
  if ! "$CF" --style=file --dry-run -Werror "$f" >/dev/null 2>&1; then
    echo "$f"
    bad=1
  fi
done
for f in $files; do
  if awk 'length > 100 { exit 1 }' "$f"; then :; else
    echo "$f: a line over 100 columns"
    bad=1
  fi
done
[ $bad -eq 0 ] && echo "check-format: every file formatted, every line within 100 columns"
exit $bad
