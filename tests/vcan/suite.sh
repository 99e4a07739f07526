#!/usr/bin/env bash
# The vcan tier (docs/design.md §6, rung 4-5): build the test binaries that need real SocketCAN on
# the host, then run them all in one vcan session (native, or one VM boot) through
# run.sh. Nothing is compiled inside the VM.
#
#   tests/vcan/suite.sh            # every vcan test binary, then the python interop test
#
# Test binaries are the integration tests of tether-tests whose names start with one of
# the prefixes below; each skips itself (saying so) unless TETHER_VCAN=1, which run.sh sets.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
cd "$root"

prefixes=(transport_socketcan sim_vcan)

# The workspace's test build, as tests/run-all.sh made it: the same package selection, so
# the same features, so nothing is compiled again here (a smaller -p selection would unify
# other features and rebuild half the tree). Its JSON names the test binaries and the dev
# build of tether-sim.
# tests/run-all.sh hands over its build's JSON in TETHER_TEST_ARTIFACTS (its other lane is
# running `cargo test`, which holds cargo's lock); alone, this asks cargo.
echo "vcan suite: finding the test binaries of the workspace's test build" >&2
if [ -n "${TETHER_TEST_ARTIFACTS:-}" ] && [ -s "$TETHER_TEST_ARTIFACTS" ]; then
  artifacts=$TETHER_TEST_ARTIFACTS
else
  artifacts=$(mktemp "${TMPDIR:-/tmp}/tether-vcan-artifacts.XXXXXX")
  trap 'rm -f "$artifacts"' EXIT
  cargo test --workspace --no-run --message-format=json 2>/dev/null >"$artifacts"
fi
mapfile -t bins < <(
  python3 - "$artifacts" "${prefixes[@]}" <<'PY'
import json, sys
path, prefixes = sys.argv[1], sys.argv[2:]
for line in open(path):
    try:
        m = json.loads(line)
    except ValueError:
        continue
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["kind"] == ["test"]:
        if any(m["target"]["name"].startswith(p) for p in prefixes):
            print(m["executable"])
PY
)
if [ "${#bins[@]}" -eq 0 ]; then
  echo "vcan suite: no test binaries found for: ${prefixes[*]}" >&2
  exit 1
fi

# Rung 5 in the same session: python canopen as the master of tether-sim's drive firmware
# over vcan0 (tests/python/test_canopen_interop.py). tether-sim and the venv are prepared
# on the host; TETHER_* variables reach the VM.
TETHER_INTEROP_DRIVE=$(
  python3 - "$artifacts" <<'PY'
import json, sys
for line in open(sys.argv[1]):
    try:
        m = json.loads(line)
    except ValueError:
        continue
    # The binary itself, not its unit-test harness (also a "bin" target, profile.test true).
    if (m.get("reason") == "compiler-artifact" and m["target"]["name"] == "tether-sim"
            and m["target"]["kind"] == ["bin"] and not m["profile"]["test"]
            and m.get("executable")):
        print(m["executable"])
        break
PY
)
if [ ! -x "$TETHER_INTEROP_DRIVE" ]; then
  echo "vcan suite: the test build gave no tether-sim executable" >&2
  exit 1
fi
TETHER_INTEROP_PYTHON=$("$root/tests/python/setup-venv.sh")
export TETHER_INTEROP_DRIVE TETHER_INTEROP_PYTHON

# Rung 4 across processes (tests/python/test_hil.py): tether-sim and tether run over vcan must
# reproduce the in-process demo's figures, and can-utils' view of the bus must agree.
# Release builds: the VM emulates floating point ~25x slower. tests/run-all.sh built them
# already (without LTO) and says where.
if [ -z "${TETHER_BIN_DIR:-}" ] || [ ! -x "$TETHER_BIN_DIR/tether" ]; then
  echo "vcan suite: release build of tether and tether-sim" >&2
  cargo build --release -p tether-cli -p tether-firmware-sim --bins >&2
  TETHER_BIN_DIR="$root/${CARGO_TARGET_DIR:-target}/release"
  case "${CARGO_TARGET_DIR:-}" in /*) TETHER_BIN_DIR="$CARGO_TARGET_DIR/release" ;; esac
fi
echo "vcan suite: binaries from $TETHER_BIN_DIR; the in-process demo for reference" >&2
reference=$(mktemp -d "${TMPDIR:-/tmp}/tether-demo-reference.XXXXXX")
"$TETHER_BIN_DIR/tether" demo --quiet --out "$reference" >&2
TETHER_INPROCESS_METRICS="$reference/metrics.json"
export TETHER_BIN_DIR TETHER_INPROCESS_METRICS

inside=$(mktemp "${TMPDIR:-/tmp}/tether-vcan-inside.XXXXXX.sh")
trap 'rm -f "$inside"; [ "$artifacts" = "${TETHER_TEST_ARTIFACTS:-}" ] || rm -f "$artifacts"; rm -rf "$reference"' EXIT
cat > "$inside" <<'INSIDE'
#!/usr/bin/env bash
# Runs inside the vcan session: every binary, all of them even if one fails.
status=0
for bin in "$@"; do
  echo "=== vcan: $(basename "$bin") (mode ${TETHER_VCAN_MODE:-?})"
  "$bin" --test-threads=1 || status=1
done
echo "=== vcan: python canopen interop (mode ${TETHER_VCAN_MODE:-?})"
"$TETHER_INTEROP_PYTHON" -m pytest -q tests/python/test_canopen_interop.py || status=1
echo "=== vcan: bring-up tools (tether scan / drive / sdo) against tether-sim across processes (mode ${TETHER_VCAN_MODE:-?})"
"$TETHER_INTEROP_PYTHON" -m pytest -v -rs tests/python/test_bringup_vcan.py tests/python/test_profile_vcan.py || status=1
echo "=== vcan: tether-monitor, can.logger, can.player live (mode ${TETHER_VCAN_MODE:-?})"
"$TETHER_INTEROP_PYTHON" -m pytest -q -rs tests/python/test_monitor_vcan.py || status=1
echo "=== vcan: fault-matrix rows across processes (mode ${TETHER_VCAN_MODE:-?})"
"$TETHER_INTEROP_PYTHON" -m pytest -v -rs -s tests/python/test_faults_vcan.py || status=1
echo "=== vcan: HIL suite: tether-sim + tether run across processes, candump, canbusload, DBC (mode ${TETHER_VCAN_MODE:-?}, ${TETHER_VCAN_ACCEL:-?})"
"$TETHER_INTEROP_PYTHON" -m pytest -v -rs -s tests/python/test_hil.py || status=1
exit $status
INSIDE
chmod +x "$inside"
exec "$here/run.sh" bash "$inside" "${bins[@]}"
