#!/usr/bin/env bash
# The `tether demo` speed benchmark: N runs per side (default 6), quiet and with two
# busy-loop processes beside it, the sides interleaved so that the ratios survive a noisy
# machine: this tree's release binary on one thread (`off`: `--physics-thread off`), with
# the follower's physics on a thread of its own every period (`on`), with the default
# (`auto`: that thread while it pays), and a baseline binary if one is given (another
# build, e.g. the commit the work started from, run with its defaults). Prints each side's wall
# times (sorted), medians, real-time factors, and each side's loaded/quiet ratio.
# Usage: tools/bench/demo.sh [N] [BASELINE_BINARY]   (from the repository root; builds release)
#        TETHER_BENCH_BIN=path/to/tether tools/bench/demo.sh ...   (measure that binary, no build)
#        TETHER_BENCH_BASELINE_CONFIG=FILE: the baseline's run configuration (default
#        config/demo.toml; an older binary may need the rig files of its own tree)
set -euo pipefail
n=${1:-6}
baseline=${2:-}
# TETHER_BENCH_BIN: a binary to measure instead of building this tree's.
current=${TETHER_BENCH_BIN:-target/release/tether}
[ -n "${TETHER_BENCH_BIN:-}" ] || cargo build --release -q -p tether-cli
out=$(mktemp -d)
busy=()
stop_busy() {
  for p in "${busy[@]}"; do kill "$p" 2>/dev/null || true; done
  busy=()
}
trap 'stop_busy; rm -rf "$out"' EXIT
start_busy() { # two processes that keep a core each busy
  for _ in 1 2; do
    sh -c 'while :; do :; done' &
    busy+=($!)
  done
}
run() { # $1: binary, then its extra arguments → "wall_s simulated_s" of one demo
  rm -rf "$out/run"
  if ! "$1" demo --quiet "${@:2}" --out "$out/run" >"$out/log" 2>&1; then
    echo "demo.sh: $* failed:" >&2
    tail -5 "$out/log" >&2
    kill $$
  fi
  python3 -c 'import json,sys; s=json.load(open(sys.argv[1]))["speed"]; print(s["wall_s"], s["simulated_s"])' \
    "$out/run/summary.json"
}
sides=(off on auto)
[ -n "$baseline" ] && sides+=(baseline)
declare -A walls
sim=0
for load in quiet loaded; do
  [ "$load" = loaded ] && start_busy
  for i in $(seq "$n"); do
    for side in "${sides[@]}"; do
      case $side in
        off | on | auto) read -r w sim < <(run "$current" --physics-thread "$side") ;;
        baseline) read -r w sim < <(run "$baseline" --config "${TETHER_BENCH_BASELINE_CONFIG:-config/demo.toml}") ;;
      esac
      walls[$side.$load]+="$w "
    done
    [ -t 2 ] && printf '\r%s: %d/%d runs' "$load" "$i" "$n" >&2
  done
  stop_busy
  [ -t 2 ] && echo >&2
done
args=()
for side in "${sides[@]}"; do
  args+=("$side" "${walls[$side.quiet]}" "${walls[$side.loaded]}")
done
python3 - "$sim" "$(nproc)" "${args[@]}" <<'PY'
import statistics, sys
sim, cpus = float(sys.argv[1]), sys.argv[2]
rest = sys.argv[3:]
print(f"simulated {sim:.1f} s per run; {cpus} CPUs; loaded = two busy-loop processes beside it")
medians = {}
for k in range(0, len(rest), 3):
    side, quiet, loaded = rest[k], rest[k + 1], rest[k + 2]
    for load, text in (("quiet", quiet), ("loaded", loaded)):
        xs = sorted(map(float, text.split()))
        m = statistics.median(xs)
        medians[(side, load)] = m
        print(f"{side:>8} {load:>6}: wall s {' '.join(f'{x:.3f}' for x in xs)}  median {m:.3f} = {sim / m:.1f}x real time")
    print(f"{side:>8} loaded/quiet speed: {medians[(side, 'quiet')] / medians[(side, 'loaded')]:.2f}")
for other in ("off", "on", "baseline"):
    if (other, "quiet") in medians:
        for load in ("quiet", "loaded"):
            r = medians[(other, load)] / medians[("auto", load)]
            print(f"auto / {other} speed, {load}: {r:.2f}x")
PY
