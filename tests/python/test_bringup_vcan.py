"""The bring-up tools (`tether scan`, `tether drive`, `tether sdo`) against `tether-sim`'s
leader rig on vcan0 in real time, across processes, as a user runs them on a new rig.

Runs inside a vcan session (tests/vcan/run.sh sets TETHER_VCAN=1); skipped, saying so,
elsewhere. TETHER_BIN_DIR comes from tests/vcan/suite.sh.

`tether-sim` runs in lock-step with a 10 ms fallback period: each SYNC advances its time by
10 ms, and between SYNCs it answers at once. That is how any master drives it (the python
canopen interop test does the same). Real time does not fit the software-emulated VM:
measured, one rig with one enabled drive fell 5 s behind the wall clock, so its SDO answers
came seconds late. The jog sends SYNC every 10 ms or slower, so the simulated time of a 3 s
jog is at most 3 s and the distance moved at most speed x time.
"""

import json
import os
import subprocess
import time
from pathlib import Path

import pytest

from procs import stop

pytestmark = pytest.mark.skipif(
    os.environ.get("TETHER_VCAN") != "1",
    reason="no vcan: run through tests/vcan/run.sh (the suite does)",
)

CPR = 4096  # rigs/leader-sim.toml encoder counts per motor revolution


def tether(*args, timeout=120):
    if args[0] in ("drive", "sdo"):
        args = (*args, "--sdo-timeout-ms", "1000")
    return subprocess.run([Path(os.environ["TETHER_BIN_DIR"]) / "tether", *args],
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def leader(tmp_path_factory):
    log = tmp_path_factory.mktemp("bringup") / "sim.txt"
    with open(log, "w") as f:
        sim = subprocess.Popen([Path(os.environ["TETHER_BIN_DIR"]) / "tether-sim", "--rig",
                                "leader=vcan0", "--mode", "lock-step", "--period-ms", "10"],
                               stdout=f, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 30
    while "ready" not in log.read_text():
        assert sim.poll() is None and time.monotonic() < deadline, log.read_text()
        time.sleep(0.1)
    yield
    assert stop(sim) == 0, log.read_text()


def test_scan_finds_every_node_with_identity_and_state(leader):
    # A SYNC producer on the bus (as a PLC would be) moves lock-step time, so the drives'
    # heartbeats flow and the scan learns their NMT state.
    sync = subprocess.Popen(["cangen", "vcan0", "-I", "080", "-L", "0", "-g", "10"])
    try:
        # 1 s: SDO answers queue behind the SYNCs in the emulated VM (200 ms is tight there).
        r = tether("scan", "--bus", "vcan0", "--nodes", "1-12", "--json", "--sdo-timeout-ms", "1000")
    finally:
        sync.terminate()
        sync.wait(timeout=10)
    assert r.returncode == 0, r.stderr
    nodes = json.loads(r.stdout)
    assert [n["node"] for n in nodes] == [1, 2, 3, 4, 5, 6]
    for n in nodes:
        assert n["device_type"] == 0x00020192
        assert n["state"] == "Switch on disabled"
        assert n["nmt"] == "pre-operational"


def test_jog_refuses_without_allow_motion_then_moves_one_axis_and_stops(leader):
    r = tether("drive", "--bus", "vcan0", "3", "jog", "--rpm", "120", "--counts-per-rev", str(CPR))
    assert r.returncode == 2 and "--allow-motion" in r.stderr, r
    r = tether("drive", "--bus", "vcan0", "3", "jog", "--rpm", "900", "--counts-per-rev", str(CPR),
               "--allow-motion")
    assert r.returncode == 2 and "--max-rpm" in r.stderr, r
    before = json.loads(tether("drive", "--bus", "vcan0", "2", "status", "--json").stdout)
    r = tether("drive", "--bus", "vcan0", "3", "jog", "--rpm", "120", "--counts-per-rev", str(CPR),
               "--seconds", "3", "--allow-motion")
    assert r.returncode == 0, r.stderr
    moved = int(r.stdout.split("jogged ")[1].split(" counts")[0])
    # 120 rpm = 8192 counts/s for at most 3 s of simulated time (plus the stop ramp). The
    # VM gets through only a few SYNCs a second, so the distance is small, but the drive
    # must have reached the commanded speed (the in-process test checks speed x time): the
    # speed settles within about 3 SYNCs, which 3 s leave room for on a loaded VM.
    # The peak includes the speed loop's overshoot on the step (measured up to 11 %).
    peak = int(r.stdout.split("peak ")[1].split(" counts/s")[0])
    assert 0.9 * 8192 < peak < 1.25 * 8192, r.stdout
    assert 0 < moved < 1.2 * 8192 * 3, r.stdout
    s = json.loads(tether("drive", "--bus", "vcan0", "3", "status", "--json").stdout)
    assert s["state"] == "Switch on disabled"
    after = json.loads(tether("drive", "--bus", "vcan0", "2", "status", "--json").stdout)
    assert abs(after["position_counts"] - before["position_counts"]) < 5, "axis 2 moved"


def test_sdo_reads_and_names_aborts(leader):
    r = tether("sdo", "--bus", "vcan0", "2", "read", "0x1000")
    assert r.returncode == 0 and r.stdout.strip().endswith("(0x00020192)"), r
    r = tether("sdo", "--bus", "vcan0", "2", "write", "0x6041", "0")
    assert r.returncode == 1 and "0x6041:0" in r.stderr, r
    r = tether("sdo", "--bus", "vcan0", "2", "write", "0x5000", "1")
    assert r.returncode == 2 and "--type" in r.stderr, r
    r = tether("scan", "--bus", "vcan9")
    assert r.returncode == 2 and "vcan9" in r.stderr, r

