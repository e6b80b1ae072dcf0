#!/usr/bin/env bash
# The controller's realtime step figures (report.json: step p50 / p99 / max, deadline misses) of
# one scenario run without and with `--foxglove` and one client subscribed to every channel
# (truck-sim's examples/foxglove_client.rs), as pairs, alternating: off, on, off, on, ...
# Prints one Markdown table row per run. Needs the release build and the example:
#   cargo build --release --workspace && cargo build --release -p truck-sim --examples
# Usage: scripts/foxglove_step_pairs.sh [PAIRS (3)] [SCENARIO (scenarios/two_obstacles.toml)] [PORT (8765)]
set -euo pipefail
pairs=${1:-3}
scenario=${2:-scenarios/two_obstacles.toml}
port=${3:-8765}
bin=${CARGO_TARGET_DIR:-target}/release
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT

row() { # pair, foxglove, run dir, stdout file
    python3 - "$@" <<'EOF'
import json, re, sys
pair, fox, d, log = sys.argv[1:5]
r = json.load(open(f"{d}/report.json"))
c = r["controller"]
s = c["step_us"]
m = re.search(r"foxglove: (\d+) clients?, (\d+) messages sent, (\d+) dropped", open(log).read())
sent = f"{m.group(1)} client, {m.group(2)} sent, {m.group(3)} dropped" if m else ""
print(f"| {pair} | {fox} | {s['p50']:.0f} | {s['p99']:.0f} | {s['max']:.0f} | "
      f"{c['deadline_misses']} / {c['ticks']} | {r['outcome']} | {sent} |")
EOF
}

echo "| pair | --foxglove | step p50 [µs] | p99 [µs] | max [µs] | deadline misses / ticks | outcome | served |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- |"
for i in $(seq 1 "$pairs"); do
    "$bin/truck-sim" run "$scenario" --realtime --out "$out/$i-off" >"$out/$i-off.txt" 2>/dev/null
    row "$i" no "$out/$i-off" "$out/$i-off.txt"
    "$bin/examples/foxglove_client" "127.0.0.1:$port" >"$out/$i-client.txt" 2>&1 &
    client=$!
    "$bin/truck-sim" run "$scenario" --realtime --out "$out/$i-on" --foxglove="127.0.0.1:$port" \
        >"$out/$i-on.txt" 2>/dev/null
    wait "$client"
    row "$i" "yes, 1 client" "$out/$i-on" "$out/$i-on.txt"
done
