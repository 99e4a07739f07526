"""The generated DBCs (docs/dbc/*.dbc) against tools nobody here wrote (docs/design.md §6
rung 5): cantools decodes every frame of a `tether demo` run's candump logs, read with
python-can's log reader, and every decoded PDO signal equals what `tether` logged for the
same cycle.

How frames map to telemetry rows (the telemetry has no cycle index, so the test derives it):

- one CSV row per cycle, the three files in run order (phase 1, then phase 2 per λ policy),
  no rows dropped (metrics.json says so);
- row j's targets go out in the RPDOs just before SYNC s0 + j; s0 is found as the only SYNC
  index from which on the targets match the first 200 rows, then must hold for every row;
- row j's feedback (position, velocity, current) is the host's view when it read the row:
  in lock-step the rig handles frames in bus order and stops right after the frame that
  completes the synchronous TPDOs of the cycle (drivers/src/cia402/rig.rs, wait_lockstep),
  so the test replays the log the same way and snapshots the latest decoded value of each
  signal there (event-driven status TPDOs that come later count for the next row).

Tolerances: feedback is compared to the telemetry's printed precision (9 decimals for m, rad,
m/s, rad/s; 5 for A), far below one raw unit; targets to half a raw unit (the host rounds
the SI command to the nearest count) plus the printed precision.

The `tether` binary: $TETHER_BIN_DIR/tether if set, else `cargo build -p tether-cli --bin
tether` (debug; a no-op after `cargo test --workspace`).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import can
import pytest

import dbc_check
# Re-exported: test_monitor.py takes them from here.
from dbc_check import (PRINTED, RIGS, SYNC, TELEMETRY, check_against_telemetry,  # noqa: F401
                       first_row_sync, matcher, replay, signal_of, telemetry_rows)

ROOT = Path(__file__).resolve().parents[2]
DBC = {"leader": ROOT / "docs/dbc/leader.dbc", "follower": ROOT / "docs/dbc/follower.dbc"}


def tether_exe():
    """The `tether` executable to run (see the module doc)."""
    bins = os.environ.get("TETHER_BIN_DIR")
    if bins:
        exe = Path(bins) / "tether"
        if not os.access(exe, os.X_OK):
            pytest.fail(f"TETHER_BIN_DIR={bins} has no tether executable")
        return exe
    out = subprocess.run(
        ["cargo", "build", "-p", "tether-cli", "--bin", "tether", "--message-format=json"],
        cwd=ROOT, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        pytest.fail(f"cargo build -p tether-cli --bin tether failed:\n{out.stderr[-3000:]}")
    for line in out.stdout.splitlines():
        m = json.loads(line)
        if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "tether" \
                and m.get("executable"):
            return Path(m["executable"])
    pytest.fail("cargo build gave no tether executable")


def run_demo(out):
    """`tether demo --quiet --out out`; returns metrics.json."""
    run = subprocess.run([tether_exe(), "demo", "--quiet", "--out", out], cwd=ROOT,
                         capture_output=True, text=True, timeout=1200, check=False)
    assert run.returncode == 0, run.stderr
    return json.loads((out / "metrics.json").read_text())


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    metrics = run_demo(out)
    exp = metrics["experiment"]
    assert exp["record_telemetry"]["dropped"] == 0
    assert all(r["telemetry"]["dropped"] == 0 for r in exp["runs"])
    assert [r["files"][0] for r in exp["runs"]] == list(TELEMETRY[1:]), "phase-2 file names"
    return out, metrics, telemetry_rows(out)


def load(rig):
    return dbc_check.load(DBC[rig])


@pytest.mark.parametrize("rig", ["leader", "follower"])
def test_every_frame_of_the_run_decodes(demo, rig):
    out, _, _ = demo
    db = load(rig)
    n = 0
    for msg in can.LogReader(out / f"bus-{rig}.log"):
        m = db.get_message_by_frame_id(msg.arbitration_id)  # KeyError: a frame the DBC lacks
        assert m.length == len(msg.data), (m.name, msg)
        db.decode_message(msg.arbitration_id, msg.data)
        n += 1
    assert n > 50_000, "a whole run's frames"


@pytest.mark.parametrize("rig", ["leader", "follower"])
def test_decoded_pdos_equal_the_telemetry_of_the_same_cycle(demo, rig):
    out, metrics, rows = demo
    frames, s0, checked, worst = check_against_telemetry(load(rig), rig, out / f"bus-{rig}.log",
                                                         rows)
    print(f"{rig}: {frames} frames, row 0 = SYNC {s0} (enable cycles "
          f"{metrics['experiment']['enable_cycles']}), {len(rows)} rows")
    print(f"{rig}: {checked} feedback values equal, worst |DBC - telemetry| {worst}")


@pytest.mark.parametrize("rig", ["leader", "follower"])
def test_cantools_decode_command_reads_the_log(demo, rig):
    out, _, _ = demo
    log = out / f"bus-{rig}.log"
    with open(log) as stdin:
        r = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line", DBC[rig]],
                           stdin=stdin, capture_output=True, text=True, timeout=600, check=False)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == sum(1 for _ in open(log))
    assert not [x for x in lines if "Unknown frame id" in x or "::" not in x][:3]
    _, axis, unit = RIGS[rig]
    assert any(f"{axis}1_TPDO1({axis}1_position_{unit}: " in x for x in lines)
    assert any(f"{axis}1_state: Operation enabled" in x for x in lines)
    assert any(f"{axis}1_nmt_state: Operational" in x for x in lines)
