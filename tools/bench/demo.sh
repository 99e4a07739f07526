#!/usr/bin/env bash
# The `tether demo` speed benchmark: N runs (default 8) alternating the follower's
# physics on a worker thread (`--physics-worker on`) with everything on one thread
# (`off`, the baseline), measured in the same session so that the ratio survives a noisy
# machine. Prints each side's wall times (sorted), medians, real-time factors and the
# ratio. Usage: tools/bench/demo.sh [N]   (from the repository root; builds release)
set -euo pipefail
n=${1:-8}
cargo build --release -q -p tether-cli
bin=target/release/tether
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
run() { # $1: on|off → wall seconds of one demo
  rm -rf "$out/run"
  "$bin" demo --quiet --physics-worker "$1" --out "$out/run" >/dev/null
  python3 -c 'import json,sys; s=json.load(open(sys.argv[1]))["speed"]; print(s["wall_s"], s["simulated_s"])' \
    "$out/run/summary.json"
}
on=(); off=(); sim=0
for i in $(seq "$n"); do
  read -r w sim < <(run on); on+=("$w")
  read -r w sim < <(run off); off+=("$w")
  [ -t 2 ] && printf '\r%d/%d runs' "$i" "$n" >&2
done
[ -t 2 ] && echo >&2
python3 - "$sim" "${on[*]}" "${off[*]}" <<'PY'
import statistics, sys
sim = float(sys.argv[1])
on = sorted(map(float, sys.argv[2].split()))
off = sorted(map(float, sys.argv[3].split()))
for name, xs in (("worker (on) ", on), ("one thread  ", off)):
    m = statistics.median(xs)
    print(f"{name} wall s: {' '.join(f'{x:.3f}' for x in xs)}  median {m:.3f} = {sim / m:.1f}x real time")
print(f"simulated {sim:.1f} s; one thread / worker median wall: {statistics.median(off) / statistics.median(on):.2f}x")
PY
