#!/usr/bin/env bash
# Tether's one test command: installs what the tests need, then runs every tier of the
# testing ladder (docs/design.md §6). CI (.ci/run) calls exactly this.
#
#   tests/run-all.sh
#
# Each tier's whole output goes to target/test-logs/TIER.log; the terminal gets one line per
# tier as it ends (with the tail of its log when it failed), then a table of every tier's
# passed / failed / skipped counts and time, and a closing `N passed, N failed, N skipped`.
# Exit status 0 only when every tier passed.
#
# Order, for time on a 2-core machine: formatting; clippy, with the python environment and
# the vcan harness's self-test (a one-vCPU qemu VM) beside it; the test build and a release
# build of `tether` and `tether-sim` without fat LTO; then two lanes at once: the host tests
# (cargo test, python, udev) and the vcan tier. Nothing is built twice: the python tier,
# the docs' commands and the vcan tier run those release binaries; the docs' `cargo …
# --release` lines are checked, not built.
set -uo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"

logs="$root/${CARGO_TARGET_DIR:-target}/test-logs"
case "${CARGO_TARGET_DIR:-}" in /*) logs="$CARGO_TARGET_DIR/test-logs" ;; esac
rm -rf "$logs"
mkdir -p "$logs"
started=$SECONDS

# tier NAME DESCRIPTION CMD...: run CMD with its output in NAME.log; record its counts.
tier() {
	local name=$1 what=$2
	shift 2
	local t0=$SECONDS rc=0
	printf '%(%H:%M:%S)T  start  %-14s %s\n' -1 "$name" "$what"
	"$@" >"$logs/$name.log" 2>&1 || rc=$?
	local secs=$((SECONDS - t0))
	read -r passed failed skipped < <(python3 tests/tier_counts.py "$logs/$name.log")
	# A tier that failed without a failing count (a build error, a crash) still fails.
	if [ "$rc" != 0 ] && [ "$failed" = 0 ]; then failed=1; fi
	printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$name" "$rc" "$secs" "$passed" "$failed" \
		"$skipped" "$what" >"$logs/$name.result"
	if [ "$rc" = 0 ]; then
		printf '%(%H:%M:%S)T  ok     %-14s %d passed, %d skipped, %d s\n' -1 "$name" \
			"$passed" "$skipped" "$secs"
	else
		printf '%(%H:%M:%S)T  FAILED %-14s exit %d, %d failed, %d s; the last lines of %s:\n' \
			-1 "$name" "$rc" "$failed" "$secs" "$logs/$name.log"
		tail -n 300 "$logs/$name.log" | sed 's/^/  | /'
	fi
	return "$rc"
}

# Release code without the release profile's fat LTO and single codegen unit (one long
# single-threaded link; the demo gains 1.18x from it, the tests nothing), into
# target/release where the docs' PATH lines look. `cargo build --release` as a user types
# it rebuilds with LTO.
release_build() {
	CARGO_PROFILE_RELEASE_LTO=false CARGO_PROFILE_RELEASE_CODEGEN_UNITS=16 \
		CARGO_PROFILE_RELEASE_DEBUG=false \
		cargo build --release -p tether-cli -p tether-firmware-sim --bins
}

# The test build; its JSON (which executables it made) goes to a file the vcan tier reads:
# cargo holds the build directory's lock while `cargo test` runs, so the vcan lane must not
# ask cargo again while the host lane's tests run.
test_build() {
	cargo test --workspace --no-run --message-format=json-render-diagnostics \
		>"$TETHER_TEST_ARTIFACTS"
}

host_lane() {
	tier unit "tiers 1-3: unit and in-process integration tests (cargo test --workspace)" \
		cargo test --workspace
	local python
	python=$(tests/python/setup-venv.sh 2>>"$logs/venv-again.log") || {
		echo "the python environment could not be made: $logs/venv.log"
		return 1
	}
	tier python "tier 5, host side: python canopen, cantools, python-can, tether-monitor, python-can's udp_multicast (in network namespaces), python canopen's regression tests of the drive's defects; the docs' commands as written" \
		env TETHER_BIN_DIR="$bin_dir" TETHER_DOCS_REQUIRE_BINS=1 \
		"$python" -m pytest -q -rs tests/python/test_eds.py tests/python/test_dbc.py \
		tests/python/test_monitor.py tests/python/test_docs_commands.py \
		tests/python/test_tier_counts.py tests/python/test_udp_multicast.py \
		tests/python/test_canopen_defects.py
	tier udev "udev rules and networkd files (udevadm verify where available, else the grammar checker)" \
		tests/udev/check.sh
}

vcan_lane() {
	tier vcan "tier 4-5: SocketCAN across processes: bring-up tools, fault rows, python canopen, the HIL suite" \
		tests/vcan/suite.sh
}

export TETHER_TEST_ARTIFACTS="$logs/test-artifacts.json"
bin_dir="$root/${CARGO_TARGET_DIR:-target}/release"
case "${CARGO_TARGET_DIR:-}" in /*) bin_dir="$CARGO_TARGET_DIR/release" ;; esac
export TETHER_BIN_DIR="$bin_dir"

echo "tether tests: logs in $logs"
if tier fmt "style: cargo fmt --check" cargo fmt --all -- --check; then
	# The python environment, made once here: both lanes use it, and two at once would
	# race to create it.
	tier venv "python environment: the pinned test tools and tether-monitor in .venv" \
		tests/python/setup-venv.sh &
	venv_pid=$!
	# The harness's self-test needs no build: its VM (one core) runs beside the builds.
	tier vcan-selftest "tier 4 harness: tests/vcan/run.sh gives a command vcan0/vcan1 (natively, or in a qemu VM)" \
		tests/vcan/selftest.sh &
	selftest_pid=$!
	tier clippy "style: cargo clippy --workspace --all-targets -D warnings" \
		cargo clippy --workspace --all-targets -- -D warnings
	tier no-std "the drive firmware alone: cargo check -p tether-firmware-sim --no-default-features (no std, no simulator)" \
		cargo check -p tether-firmware-sim --no-default-features --lib
	tier build "test build: cargo test --workspace --no-run" test_build
	tier release "release build of tether and tether-sim (no LTO) for the python, docs and vcan tiers" \
		release_build
	wait "$selftest_pid"
	venv_ok=0
	wait "$venv_pid" || venv_ok=$?
	built() { [ -f "$logs/$1.result" ] && [ "$(cut -f2 "$logs/$1.result")" = 0 ]; }
	if built build && built release && [ "$venv_ok" = 0 ]; then
		host_lane &
		host_pid=$!
		vcan_lane
		wait "$host_pid"
	else
		echo "tether tests: a build or the python environment failed; no test ran"
	fi
fi

# The table, and the closing line.
total_p=0 total_f=0 total_s=0 any_failed=0
echo
printf '%-14s %8s %8s %8s %8s  %s\n' tier passed failed skipped seconds result
for name in fmt venv vcan-selftest clippy no-std build release unit python udev vcan; do
	f="$logs/$name.result"
	if [ ! -f "$f" ]; then
		printf '%-14s %8s %8s %8s %8s  %s\n' "$name" - - - - "not run"
		any_failed=1
		continue
	fi
	IFS=$'\t' read -r _ rc secs p fl s _ <"$f"
	total_p=$((total_p + p)) total_f=$((total_f + fl)) total_s=$((total_s + s))
	result=ok
	[ "$rc" = 0 ] || { result="FAILED (exit $rc)"; any_failed=1; }
	printf '%-14s %8d %8d %8d %8d  %s\n' "$name" "$p" "$fl" "$s" "$secs" "$result"
done
printf '%-14s %8d %8d %8d %8d\n' total "$total_p" "$total_f" "$total_s" $((SECONDS - started))
echo "logs: $logs"
echo
echo "$total_p passed, $total_f failed, $total_s skipped"
[ "$any_failed" = 0 ] && [ "$total_f" = 0 ]
