#!/usr/bin/env bash
# Run every fuzz target for N inputs (default 1000000) and print a count table.
#
#   fuzz/run-all.sh N [target ...]
#
# One process per target, one after the other (libFuzzer's default without -jobs: one
# job, one worker), no sanitizer (the crates deny unsafe code; debug assertions and
# overflow checks stay on). Builds into $CARGO_TARGET_DIR (default fuzz/target, git-ignored).
# Logs go to fuzz/logs/<target>.log, crashes to fuzz/artifacts/<target>/.
set -euo pipefail
cd "$(dirname "$0")"
N="${1:-1000000}"
shift || true
TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
ALL=(frame sdo_server drive_firmware pdo_mapping nmt emcy heartbeat_sync
     config_sim_rig config_plant config_rig_bus sdo_client trajectory_file)
TARGETS=("${@:-${ALL[@]}}")
mkdir -p logs
cargo +nightly fuzz build -s none --target-dir "$TARGET_DIR" >/dev/null 2>&1
printf '%-16s %12s %8s %10s %s\n' target inputs seconds execs/s result
total=0
status=0
for t in "${TARGETS[@]}"; do
    max_len=4096
    case "$t" in config_*) max_len=16384 ;; esac
    mkdir -p "corpus/$t" "artifacts/$t"
    extra=()
    case "$t" in config_*) extra=(-dict=dict/toml.dict) ;; esac
    # Every kept reproducer of this target must pass first.
    for r in regressions/"$t"-*; do
        [ -e "$r" ] || continue
        if ! "$TARGET_DIR/x86_64-unknown-linux-gnu/release/$t" -timeout=10 "$r" >"logs/$t.regression.log" 2>&1; then
            echo "$t: regression $r fails, see fuzz/logs/$t.regression.log"
            status=1
        fi
    done
    set +e
    cargo +nightly fuzz run -s none --target-dir "$TARGET_DIR" "$t" "corpus/$t" -- \
        -runs="$N" -max_len="$max_len" -timeout=10 -rss_limit_mb=2048 \
        -artifact_prefix="artifacts/$t/" -print_final_stats=1 "${extra[@]}" >"logs/$t.log" 2>&1
    rc=$?
    set -e
    runs=$(grep -oE '^stat::number_of_executed_units: *[0-9]+' "logs/$t.log" | grep -oE '[0-9]+$' | tail -1 || true)
    secs=$(grep -oE 'Done [0-9]+ runs in [0-9]+ second' "logs/$t.log" | grep -oE 'in [0-9]+' | grep -oE '[0-9]+' | tail -1 || true)
    rate=$(grep -oE '^stat::average_exec_per_sec: *[0-9]+' "logs/$t.log" | grep -oE '[0-9]+$' | tail -1 || true)
    result=ok
    if [ "$rc" -ne 0 ]; then result="FAILED (rc $rc, see fuzz/logs/$t.log)"; status=1; fi
    printf '%-16s %12s %8s %10s %s\n' "$t" "${runs:-?}" "${secs:-?}" "${rate:-?}" "$result"
    total=$((total + ${runs:-0}))
done
printf '%-16s %12s\n' total "$total"
exit "$status"
