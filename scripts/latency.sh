#!/bin/sh
# Wake-up latency of the realtime loops beside cyclictest, in the same minutes.
#
#   scripts/latency.sh [SCENARIO.toml] [--out DIR]     # default: scenarios/one_obstacle.toml
#   scripts/latency.sh --soak [--out DIR]              # the 10-minute soak (scripts/soak_10min.toml)
#   scripts/latency.sh --by-hand [SCENARIO.toml]       # the three processes without truck-sim
#   scripts/latency.sh --cpu N [SCENARIO.toml]         # controller and cyclictest both on CPU N
#   scripts/latency.sh --cpu N --isolate [...]         # and every other movable thread off CPU N
#
# Installs rt-tests (cyclictest) with apt-get when it is missing, starts cyclictest at the
# controller's SCHED_FIFO priority ([controller.realtime] fifo_priority of config/defaults/controller.toml)
# and period (the controller's rate, 50 Hz: 20 000 µs), runs `truck-sim run SCENARIO --realtime`
# beside it, stops cyclictest when the run ends (so both cover the same minutes), and prints
# p50 / p99 / max of the controller's and the plant's wake-up latency (report.json) next to
# cyclictest's (its histogram). Needs a release build (cargo build --release) and, for
# SCHED_FIFO and mlockall, root or CAP_SYS_NICE / CAP_IPC_LOCK; without them both run
# SCHED_OTHER and the comparison still holds, at other figures. --by-hand starts planner,
# controller and plant-sim directly (as in README "Each binary can be started by hand"), so no
# recorder runs beside them, and reads the figures from their summaries.
# --cpu N pins the controller (a copy of the scenario with [controller.realtime] cpu = N, in the
# output folder) and cyclictest (-a N) to the same CPU: on this 2-vCPU VM a bare loop with the
# controller's own sleep and measurement gave cyclictest's figures on the same CPU and up to
# 2.4x them on the other one (session 15), so an unpinned comparison mostly compares CPUs.
# With --cpu N the rest of the run stays off CPU N: truck-sim does that itself for a pinned
# controller (plant-sim, the planner and the recorder on the other CPUs), and --by-hand starts
# plant-sim and the planner under taskset. Sharing CPU N with them added 5-15 µs to the
# controller's median (session 16).
# --isolate (with --cpu N; root) also moves every other thread of the machine that the kernel
# lets move (user processes, and kernel threads without a fixed CPU, such as kdamond) off CPU N
# for the run, and gives each its affinity back at the end, as `tuna --isolate` does. This
# kernel runs preempt=none (/proc/cmdline), so a kernel thread on CPU N holds off a SCHED_FIFO
# wake-up until it reaches a preemption point: kdamond runs for 1-12 ms stretches about four
# times a second, and traced wake-ups of the controller and of cyclictest waited up to 690 µs
# behind it (session 18). Per-CPU kernel threads (ksoftirqd/N, kworker/N) cannot move and stay.
# Exit code: 0 when both ran, 1 when the run did not complete, 2 when something is missing.
set -eu
cd "$(dirname "$0")/.."

scenario=scenarios/one_obstacle.toml
out=""
by_hand=0
cpu=""
isolate=0
while [ $# -gt 0 ]; do
    case "$1" in
        --soak) scenario=scripts/soak_10min.toml ;;
        --by-hand) by_hand=1 ;;
        --out) out="$2"; shift ;;
        --cpu) cpu="$2"; shift ;;
        --isolate) isolate=1 ;;
        -h|--help) sed -n '2,35p' "$0"; exit 0 ;;
        *) scenario="$1" ;;
    esac
    shift
done
name=$(basename "$scenario" .toml)
[ -n "$out" ] || out="runs/latency_$name"
bin=${CARGO_TARGET_DIR:-target}/release
[ -x "$bin/truck-sim" ] || { echo "latency.sh: $bin/truck-sim missing: cargo build --release" >&2; exit 2; }

if ! command -v cyclictest >/dev/null 2>&1; then
    echo "latency.sh: installing rt-tests (cyclictest)" >&2
    apt-get install -y rt-tests >/dev/null || { echo "latency.sh: apt-get install -y rt-tests failed" >&2; exit 2; }
fi

prio=$(sed -n '/^\[realtime\]/,/^\[/s/^fifo_priority *= *\([0-9]*\).*/\1/p' config/defaults/controller.toml)
rate=$(sed -n 's/^rate_hz *= *\([0-9.]*\).*/\1/p' config/defaults/controller.toml | head -n 1)
interval_us=$(awk -v r="$rate" 'BEGIN { printf "%d", 1e6 / r }')
mkdir -p "$out"
hist="$out/cyclictest.hist"
aff=""
rest=""
if [ -n "$cpu" ]; then
    case "$cpu" in *[!0-9]*|"") echo "latency.sh: --cpu wants a CPU number, got '$cpu'" >&2; exit 2 ;; esac
    if grep -q '^\[controller\.realtime\]' "$scenario"; then
        echo "latency.sh: $scenario has its own [controller.realtime]; set cpu there instead" >&2
        exit 2
    fi
    copy="$out/${name}_cpu$cpu.toml"
    { cat "$scenario"; printf '\n[controller.realtime]\ncpu = %s\n' "$cpu"; } >"$copy"
    scenario="$copy"
    aff="-a $cpu"
    others=$(seq 0 $(($(nproc --all) - 1)) | grep -vx "$cpu" | paste -sd, -)
    if [ -n "$others" ]; then rest="taskset -c $others"; fi
fi
if [ "$isolate" -eq 1 ]; then
    [ -n "$cpu" ] || { echo "latency.sh: --isolate needs --cpu N" >&2; exit 2; }
    [ -n "$others" ] || { echo "latency.sh: --isolate needs a second CPU" >&2; exit 2; }
    saved="$out/affinity.saved"
    : >"$saved"
    # This shell first, so that everything it starts (truck-sim, which pins the controller to
    # CPU N itself, and the Python at the end) starts off CPU N.
    taskset -pc "$others" $$ >/dev/null
    moved=0
    for t in /proc/[0-9]*/task/[0-9]*; do
        tid=${t##*/}
        [ "$tid" = "$$" ] && continue
        mask=$(taskset -pc "$tid" 2>/dev/null | sed 's/.*: //') || continue
        [ -n "$mask" ] || continue
        # Only threads that may run on CPU N now (its list holds N).
        in=$(echo "$mask" | awk -v n="$cpu" -F, '{for(i=1;i<=NF;i++){split($i,r,"-"); if(r[2]=="")r[2]=r[1]; if(n>=r[1]&&n<=r[2]){print 1; exit}}}')
        [ "$in" = 1 ] || continue
        if taskset -pc "$others" "$tid" >/dev/null 2>&1; then
            echo "$tid $mask" >>"$saved"
            moved=$((moved + 1))
        fi
    done
    restore() {
        while read -r tid mask; do taskset -pc "$mask" "$tid" >/dev/null 2>&1 || true; done <"$saved"
    }
    trap restore EXIT
    trap 'restore; exit 1' INT TERM
    echo "latency.sh: --isolate moved $moved threads off CPU $cpu for the run (given back at the end; per-CPU kernel threads stay)" >&2
fi

# -m mlockall, -p priority, -i period, -h histogram up to 20 ms in 1 µs buckets, -q summary only.
# shellcheck disable=SC2086 # $aff is empty or "-a N"
cyclictest -m -p "$prio" -i "$interval_us" $aff -h 20000 -q >"$hist" 2>"$out/cyclictest.err" &
cyc=$!
status=0
if [ "$by_hand" -eq 1 ]; then
    id="latency$$"
    # shellcheck disable=SC2086 # $rest is empty or "taskset -c LIST"
    $rest "$bin/planner" "$scenario" --run-id "$id" --realtime >"$out/planner.out" 2>"$out/planner.err" &
    pl=$!
    "$bin/controller" "$scenario" --run-id "$id" --realtime >"$out/controller.out" 2>"$out/controller.err" &
    ct=$!
    # shellcheck disable=SC2086
    $rest "$bin/plant-sim" "$scenario" --run-id "$id" --realtime >"$out/plant-sim.out" 2>"$out/plant-sim.err" || status=$?
    wait "$ct" || status=$?
    wait "$pl" || status=$?
    tail -n 1 "$out/plant-sim.out" "$out/controller.out" "$out/planner.out" | tee "$out/summary.txt"
else
    "$bin/truck-sim" run "$scenario" --realtime --out "$out" >"$out/summary.txt" 2>"$out/progress.log" || status=$?
    cat "$out/summary.txt"
fi
kill -INT "$cyc" 2>/dev/null || true
wait "$cyc" || true

python3 - "$out" "$hist" "$prio" "$interval_us" "$by_hand" <<'EOF'
import json, os, re, sys
out, hist, prio, interval, by_hand = sys.argv[1:6]
if by_hand == "1":
    # The summaries of the processes started by hand.
    def line(name):
        return open(os.path.join(out, f"{name}.out")).read().strip().splitlines()[-1]
    def wake(text):
        m = re.search(r"wake-up p50 (\d+) µs, p99 (\d+) µs, max (\d+) µs", text)
        return dict(zip(("p50", "p99", "max"), map(float, m.groups()))) if m else None
    c, p = line("controller"), line("plant-sim")
    num = lambda pat, text: int(re.search(pat, text).group(1))
    r = {"scenario": os.path.basename(out) + " (by hand)",
         "sim_time_s": float(re.search(r"\(([0-9.]+) s sim\)", c).group(1)),
         "controller": {"wakeup_latency_us": wake(c), "ticks": num(r"after (\d+) ticks", c),
                        "deadline_misses": num(r"deadline misses (\d+)", c),
                        "allocations_after_init": num(r"allocations after init (\d+)", c)},
         "plant": {"wakeup_latency_us": wake(p),
                   "allocations_after_init": num(r"allocations after init (\d+)", p)}}
else:
    r = json.load(open(os.path.join(out, "report.json")))
counts, overflow, cmax = [], 0, None
for line in open(hist):
    if line.startswith("# Max Latencies:"):
        cmax = max(int(v) for v in line.split(":")[1].split())
    elif line.startswith("# Histogram Overflows:"):
        overflow = sum(int(v) for v in line.split(":")[1].split())
    elif line[:1].isdigit():
        us, *cs = line.split()
        counts.append((int(us), sum(int(c) for c in cs)))
n = sum(c for _, c in counts) + overflow
def q(p):
    rank, seen = max(1, -(-int(p * n * 1000) // 1000)), 0
    for us, c in counts:
        seen += c
        if seen >= rank:
            return us
    return cmax
rows = []
for who, key in (("controller", r["controller"]), ("plant-sim", r["plant"])):
    w = key.get("wakeup_latency_us")
    if w:
        rows.append((who, w["p50"], w["p99"], w["max"]))
if n:
    rows.append((f"cyclictest (-p {prio} -i {interval})", q(0.5), q(0.99), cmax))
print(f"\nwake-up latency [µs], {r['scenario']}, {r['sim_time_s']:.1f} s sim, "
      f"{r['controller']['ticks']} controller ticks, {n} cyclictest samples")
print(f"{'':34} {'p50':>8} {'p99':>8} {'max':>8}")
for who, p50, p99, mx in rows:
    print(f"{who:34} {p50:8.0f} {p99:8.0f} {mx:8.0f}")
c = r["controller"].get("wakeup_latency_us")
if c and n and q(0.99):
    print(f"controller p99 / cyclictest p99 = {c['p99'] / q(0.99):.2f} (target <= 1.2)")
    if q(0.5) > 2 * c["p50"] + 20:
        # Same priority, same CPU, same period: the phases stay put for the whole run.
        print(f"note: cyclictest's median ({q(0.5)} µs) is far above the controller's: its period "
              "probably fell inside the controller's ticks (same SCHED_FIFO priority, same CPU, "
              "same period), so it waited for them; this run gives no ratio, run it again")
print(f"deadline misses {r['controller']['deadline_misses']}, controller allocations after init "
      f"{r['controller']['allocations_after_init']}, plant-sim {r['plant']['allocations_after_init']}")
EOF
[ "$status" -eq 0 ] || exit 1
