#!/bin/sh
# Digest of every message log of every scenario under a folder, for "behaviour unchanged" checks
# (issue 17): run it with the binaries of two commits and diff the two files.
#
#   scripts/log_digest.sh BINDIR SCENARIO_ROOT OUTFILE
#   e.g. scripts/log_digest.sh target/release scenarios /tmp/after.txt
#
# Each scenario runs once in lockstep (`truck-sim run`, default controller); one line per log
# file: scenario, sha256, file (log/*.bin and can.log). Lockstep runs are deterministic, so two
# builds with the same behaviour give identical files.
set -eu
B=$1; R=$2; O=$3; T=$(mktemp -d)
: > "$O"
for f in $(cd "$R" && find . -name '*.toml' | sort); do
  n=$(echo "$f" | sed 's|^\./||; s|/|__|g; s|\.toml$||')
  "$B/truck-sim" run "$R/$f" --out "$T/$n" > /dev/null 2>&1 || true
  (cd "$T/$n" && sha256sum log/*.bin can.log | sed "s|^|$f |") >> "$O"
  printf '.' >&2
done
echo " $(wc -l < "$O") logs of $(cd "$R" && find . -name '*.toml' | wc -l) scenarios -> $O" >&2
rm -rf "$T"
