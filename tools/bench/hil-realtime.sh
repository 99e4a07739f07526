#!/bin/sh
# The real-time HIL's timing over UDP multicast, quiet and with two busy-loop processes
# beside it (issue 16): host turnaround p50/p99/max, SYNC jitter, simulator lag, deadline
# misses, and the cross-process lock-step speed. A benchmark, not a test: it prints figures.
#
#   tools/bench/hil-realtime.sh            # one run per condition (about a minute)
#   BENCH_RUNS=3 tools/bench/hil-realtime.sh
#   BENCH_FIFO=0 tools/bench/hil-realtime.sh   # normal scheduling instead of SCHED_FIFO
#
# Needs root (a network namespace of its own per run, chrt) and the release binaries:
# cargo build --release -p tether-cli -p tether-firmware-sim (or TETHER_BIN_DIR).
set -eu
root=$(cd "$(dirname "$0")/../.." && pwd)
python=${PYTHON:-$root/.venv/bin/python}
[ -x "$python" ] || python=$("$root/tests/python/setup-venv.sh")
exec "$python" "$root/tools/bench/hil_realtime.py" "$@"
