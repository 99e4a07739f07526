#!/usr/bin/env bash
# Create (or reuse) the project's Python environment with the pinned test tools, and print
# its python path, with `tether-monitor` (tools/tether-monitor) installed editable, so the
# docs' `tether-monitor` commands work in it. Idempotent: reinstalls only when
# requirements.txt or the tool's pyproject.toml changed. The tool installs with the venv's
# own setuptools (no build isolation: nothing more is fetched for it).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
venv=${TETHER_VENV:-$root/.venv}
stamp="$venv/.requirements.sha256"
monitor="$root/tools/tether-monitor"
want=$(cat "$here/requirements.txt" "$monitor/pyproject.toml" | sha256sum | cut -d' ' -f1)
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv" >&2
fi
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "setup-venv: installing $(grep -cv '^#' "$here/requirements.txt") pinned packages into $venv" >&2
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$here/requirements.txt" >&2
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
    --no-build-isolation -e "$monitor" >&2
  echo "$want" > "$stamp"
fi
echo "$venv/bin/python"
