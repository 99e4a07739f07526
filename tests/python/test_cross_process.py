"""The paper's experiment across processes over vcan (DESIGN §6 rung 4): `tether-sim`
simulates both rigs on vcan0/vcan1 in lock-step, `tether run` drives them over SocketCAN.
The figures must equal those of the in-process `tether demo` (same firmware, same plants,
same lock-step protocol; only the transport differs).

Runs inside a vcan session (tests/vcan/run.sh sets TETHER_VCAN=1); skipped, saying so,
elsewhere. The binaries and the in-process metrics are prepared on the host by
tests/vcan/suite.sh: TETHER_BIN_DIR, TETHER_INPROCESS_METRICS.
"""

import json
import os
import subprocess
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.skipif(
    os.environ.get("TETHER_VCAN") != "1",
    reason="no vcan: run through tests/vcan/run.sh (the suite does)",
)

# Lock-step over SocketCAN is the same protocol as in-process: every figure matches to
# rounding. The tolerance only absorbs float formatting, in percentage points.
TOLERANCE_PP = 1e-6


def test_vcan_run_matches_the_in_process_demo(tmp_path):
    bins = Path(os.environ["TETHER_BIN_DIR"])
    expected = json.loads(Path(os.environ["TETHER_INPROCESS_METRICS"]).read_text())["experiment"]
    sim_log = tmp_path / "sim.txt"
    with open(sim_log, "w") as log:
        sim = subprocess.Popen(
            [bins / "tether-sim", "--leader-bus", "vcan0", "--follower-bus", "vcan1", "--mode", "lock-step"],
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    try:
        deadline = time.monotonic() + 30
        while sim_log.read_text().count("ready") < 2:
            assert sim.poll() is None, sim_log.read_text()
            assert time.monotonic() < deadline, "tether-sim did not get ready"
            time.sleep(0.1)
        out = tmp_path / "out"
        run = subprocess.run(
            [bins / "tether", "run", "--config", ROOT / "config/vcan.toml", "--out", out, "--quiet"],
            capture_output=True,
            text=True,
            timeout=1200,
        )
        assert run.returncode == 0, run.stderr
    finally:
        sim.terminate()
        sim.wait(timeout=30)
    assert sim.returncode == 0, sim_log.read_text()
    got = json.loads((out / "metrics.json").read_text())
    assert len(got["runs"]) == len(expected["runs"]) == 2
    for g, e in zip(got["runs"], expected["runs"]):
        assert g["damping"] == e["damping"]
        assert g["missing_feedback_cycles"] == [0, 0]
        for ga, ea in zip(g["tracking"]["axes"], e["tracking"]["axes"]):
            assert abs(ga["rms_error_percent_of_peak"] - ea["rms_error_percent_of_peak"]) <= TOLERANCE_PP, (
                g["damping"], ga, ea)
