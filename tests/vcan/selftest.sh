#!/usr/bin/env bash
# tests/vcan/selftest.sh — proves that tests/vcan/run.sh gives CMD a working CAN bus and
# passes CMD's output, exit status, arguments, working directory and environment through.
#
#   tests/vcan/selftest.sh            # 3 runs of run.sh (VM mode: ~1 min on 2 cores)
#   SELFTEST_SKIP_TIMEOUT=1 ...       # skip the run that checks TETHER_VCAN_TIMEOUT
#
# Ends with "PASS: ..." or "FAIL: ..." and a line "vcan-selftest: N passed, N failed";
# exits non-zero when anything failed.
set -uo pipefail

HERE=$(cd -- "$(dirname -- "${BASH_SOURCE[0]}")" && pwd)
RUN="$HERE/run.sh"
# A value that needs quoting on its way into the VM.
ENV_VALUE='sp ace '\''sq'\'' "dq" $HOME `x` \ back; end'

# --- inside: run by run.sh where vcan0/vcan1 should be up --------------------
if [ "${1:-}" = --inside ]; then
	ok() { echo "ok - $1"; }
	notok() { echo "not ok - $1${2:+: $2}"; }
	check() { # name, then a command that must succeed
		local name=$1
		shift
		if "$@"; then ok "$name"; else notok "$name"; fi
	}

	check "TETHER_VCAN=1" test "${TETHER_VCAN:-}" = 1
	case "${TETHER_VCAN_MODE:-}" in
	native | vm) ok "TETHER_VCAN_MODE=${TETHER_VCAN_MODE}" ;;
	*) notok "TETHER_VCAN_MODE is native or vm" "got '${TETHER_VCAN_MODE:-}'" ;;
	esac
	check "env passes through with quoting" test "${TETHER_SELFTEST_ENV:-}" = "$ENV_VALUE"
	check "working directory passes through" test "$(pwd -P)" = "${TETHER_SELFTEST_CWD:-}"
	if [ "${TETHER_VCAN_MODE:-}" = vm ]; then
		check "unrelated env is not carried into the VM" test -z "${SELFTEST_NOT_PASSED:-}"
		check "sockets get an 8 MiB receive queue in the VM" \
			test "$(cat /proc/sys/net/core/rmem_default)" = 8388608
	fi

	for ifc in vcan0 vcan1; do
		line=$(ip -details -o link show dev "$ifc" 2>&1)
		if [[ $line == *" vcan"* && $line == *"<"*UP*">"* && $line == *"mtu 72 "* ]]; then
			ok "$ifc is a vcan, up, mtu 72"
		else
			notok "$ifc is a vcan, up, mtu 72" "$line"
		fi
	done

	if ! command -v candump >/dev/null || ! command -v cansend >/dev/null; then
		notok "can-utils present" "apt-get install can-utils"
	else
		tmp=$(mktemp -d)
		timeout 30 candump -L -n 2 vcan0 >"$tmp/d0" 2>&1 &
		p0=$!
		timeout 30 candump -L -n 1 vcan1 >"$tmp/d1" 2>&1 &
		p1=$!
		# Send only once both candumps have bound (their raw receivers show in procfs).
		for _ in $(seq 100); do
			n=$(grep -cE '^ +vcan[01] .* raw$' /proc/net/can/rcvlist_all 2>/dev/null)
			[ "${n:-0}" -ge 2 ] && break
			sleep 0.2
		done
		cansend vcan1 321#CAFE
		cansend vcan0 123#DEADBEEF
		cansend vcan0 '123##1.11223344556677889900AABBCCDDEEFF'
		wait "$p0"
		r0=$?
		wait "$p1"
		r1=$?
		d0=$(cut -d' ' -f2- "$tmp/d0")
		d1=$(cut -d' ' -f2- "$tmp/d1")
		check "candump sees a classic frame on vcan0" grep -qxF 'vcan0 123#DEADBEEF' <<<"$d0"
		# The flags nibble has BRS (1); newer kernels add FDF (4), so 1 or 5.
		check "candump sees an FD frame (BRS, 16 bytes) on vcan0" \
			grep -qxE 'vcan0 123##[15]11223344556677889900AABBCCDDEEFF' <<<"$d0"
		check "candump sees a classic frame on vcan1" grep -qxF 'vcan1 321#CAFE' <<<"$d1"
		# vcan0's dump stopped after its 2 frames; vcan1's frame, sent first, must not be one.
		check "vcan0 and vcan1 are separate buses" \
			test "$(grep -c '^vcan0 123#' <<<"$d0")/$(grep -c 321 <<<"$d0")" = 2/0
		if [ "$r0" != 0 ] || [ "$r1" != 0 ]; then
			notok "candump finished" "exit $r0/$r1; vcan0: $d0; vcan1: $d1"
		fi
		rm -rf "$tmp"
	fi

	PY=${TETHER_SELFTEST_PYTHON:-}
	if [ -n "$PY" ] && [ -x "$PY" ]; then
		if out=$("$PY" "$HERE/latency.py" --count 200 2>&1); then
			ok "python AF_CAN round trips on vcan0 ($out)"
		else
			notok "python AF_CAN round trips on vcan0" "$out"
		fi
		if out=$("$PY" "$HERE/latency.py" --iface vcan1 --fd --count 50 2>&1); then
			ok "python AF_CAN FD round trips on vcan1 ($out)"
		else
			notok "python AF_CAN FD round trips on vcan1" "$out"
		fi
	else
		echo "# python3 not found on the host: AF_CAN socket check skipped"
	fi
	exit 0
fi

# --- outside: drive run.sh and judge ------------------------------------------
PASSED=0
FAILED=0
pass() {
	PASSED=$((PASSED + 1))
	echo "ok - $1"
}
fail() {
	FAILED=$((FAILED + 1))
	echo "not ok - $1${2:+: $2}"
}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$HERE/.." || exit 125

echo "# run 1: bus, environment and working directory checks inside run.sh"
# The real interpreter, resolved here: a pyenv shim costs ~20 s of bash inside the VM.
PY=$(python3 -c 'import sys; print(sys.executable)' 2>/dev/null || true)
t0=$(date +%s.%N)
TETHER_SELFTEST_ENV=$ENV_VALUE TETHER_SELFTEST_CWD=$(pwd -P) TETHER_SELFTEST_PYTHON=$PY SELFTEST_NOT_PASSED=1 \
	"$RUN" "$HERE/selftest.sh" --inside >"$tmp/out1" 2>"$tmp/err1"
rc=$?
t1=$(date +%s.%N)
while IFS= read -r line; do
	case "$line" in
	"ok - "*) pass "${line#ok - }" ;;
	"not ok - "*) fail "${line#not ok - }" ;;
	*) echo "$line" ;;
	esac
done <"$tmp/out1"
if [ "$rc" = 0 ] && grep -q '^ok - ' "$tmp/out1"; then
	pass "run 1 exits 0 ($(awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.1f", b-a}') s)"
else
	fail "run 1 exits 0 with results" "exit $rc; stderr: $(tail -n 20 "$tmp/err1")"
fi
MODE=$(sed -n 's/^ok - TETHER_VCAN_MODE=//p' "$tmp/out1")
sed 's/^/# run.sh: /' "$tmp/err1"

echo "# run 2: exit status, arguments, stdout and stderr pass through"
"$RUN" bash -c 'printf "%s|" "$@"; echo to-stderr >&2; exit 3' argv0 'a b' "c'd" '$HOME' '' \
	>"$tmp/out2" 2>"$tmp/err2"
rc=$?
if [ "$rc" = 3 ]; then pass "exit status 3 passes through"; else fail "exit status 3 passes through" "got $rc; stderr: $(tail -n 20 "$tmp/err2")"; fi
expected="a b|c'd|\$HOME||"
got=$(cat "$tmp/out2")
if [ "$got" = "$expected" ]; then pass "stdout and quoted arguments pass through exactly"; else fail "stdout and quoted arguments pass through exactly" "got '$got', want '$expected'"; fi
if grep -qx to-stderr "$tmp/err2"; then pass "stderr passes through"; else fail "stderr passes through" "$(cat "$tmp/err2")"; fi

if [ "${SELFTEST_SKIP_TIMEOUT:-0}" = 1 ]; then
	echo "# run 3 skipped (SELFTEST_SKIP_TIMEOUT=1)"
else
	limit=3
	[ "$MODE" = vm ] && limit=40
	echo "# run 3: TETHER_VCAN_TIMEOUT=$limit stops a command that hangs"
	t0=$(date +%s)
	TETHER_VCAN_TIMEOUT=$limit "$RUN" sleep 3600 >"$tmp/out3" 2>"$tmp/err3"
	rc=$?
	t1=$(date +%s)
	if [ "$rc" = 124 ] && grep -q TETHER_VCAN_TIMEOUT "$tmp/err3" && [ $((t1 - t0)) -lt $((limit + 30)) ]; then
		pass "timeout kills the run and exits 124 ($((t1 - t0)) s)"
	else
		fail "timeout kills the run and exits 124" "exit $rc after $((t1 - t0)) s; $(tail -n 5 "$tmp/err3")"
	fi
fi

if [ "$FAILED" = 0 ] && [ "$PASSED" -gt 0 ]; then
	echo "PASS: tests/vcan selftest (mode ${MODE:-?})"
else
	echo "FAIL: tests/vcan selftest (mode ${MODE:-?})"
fi
echo "vcan-selftest: $PASSED passed, $FAILED failed"
[ "$FAILED" = 0 ] && [ "$PASSED" -gt 0 ]
