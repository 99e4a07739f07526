#!/usr/bin/env bash
# The vcan tier (DESIGN §6, rung 4-5): build the test binaries that need real SocketCAN on
# the host, then run them all in one vcan session (native, or one VM boot) through
# run.sh. Nothing is compiled inside the VM.
#
#   tests/vcan/suite.sh            # every vcan test binary
#
# Test binaries are the integration tests of tether-tests whose names start with one of
# the prefixes below; each skips itself (saying so) unless TETHER_VCAN=1, which run.sh sets.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
cd "$root"

prefixes=(transport_socketcan)

echo "vcan suite: building test binaries on the host" >&2
mapfile -t bins < <(
  cargo test -p tether-tests --tests --no-run --message-format=json 2>/dev/null |
    python3 -c '
import json, sys
prefixes = sys.argv[1:]
for line in sys.stdin:
    try:
        m = json.loads(line)
    except ValueError:
        continue
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["kind"] == ["test"]:
        if any(m["target"]["name"].startswith(p) for p in prefixes):
            print(m["executable"])
' "${prefixes[@]}"
)
if [ "${#bins[@]}" -eq 0 ]; then
  echo "vcan suite: no test binaries found for: ${prefixes[*]}" >&2
  exit 1
fi

inside=$(mktemp "${TMPDIR:-/tmp}/tether-vcan-inside.XXXXXX.sh")
trap 'rm -f "$inside"' EXIT
cat > "$inside" <<'INSIDE'
#!/usr/bin/env bash
# Runs inside the vcan session: every binary, all of them even if one fails.
status=0
for bin in "$@"; do
  echo "=== vcan: $(basename "$bin") (mode ${TETHER_VCAN_MODE:-?})"
  "$bin" --test-threads=1 || status=1
done
exit $status
INSIDE
chmod +x "$inside"
exec "$here/run.sh" bash "$inside" "${bins[@]}"
