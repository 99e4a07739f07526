"""A drive-profile mismatch across processes (issue 8): `tether run` against `tether-sim` on
vcan0/vcan1 with a leader profile whose vendor id is not the drives' own. Bring-up must stop
before enabling anything (no SYNC ever reaches the leader's drives) and say which key
differed, on which bus and node, and what was expected and found.

Runs inside a vcan session (tests/vcan/run.sh sets TETHER_VCAN=1); skipped elsewhere.
"""

import os
import re
import subprocess
import time
from pathlib import Path

import pytest

from procs import stop

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(
    os.environ.get("TETHER_VCAN") != "1",
    reason="no vcan: run through tests/vcan/run.sh (the suite does)",
)


def test_a_profile_mismatch_is_refused_naming_what_differed(tmp_path):
    bins = Path(os.environ["TETHER_BIN_DIR"])
    profile = (ROOT / "profiles/tether-sim.toml").read_text().replace(
        "vendor_id = 0x54455448", "vendor_id = 0x000000FB")
    assert "0x000000FB" in profile
    (tmp_path / "other-vendor.toml").write_text(profile)
    config = (ROOT / "config/vcan.toml").read_text().replace('"../', f'"{ROOT}/')
    # Only the leader's drives are checked against the other vendor's profile.
    config = config.replace('profile = "tether-sim"', 'profile = "other-vendor.toml"', 1)
    (tmp_path / "run.toml").write_text(config)
    log = tmp_path / "sim.txt"
    with open(log, "w") as f:
        sim = subprocess.Popen([bins / "tether-sim", "--leader-bus", "vcan0", "--follower-bus",
                                "vcan1", "--mode", "lock-step"], stdout=f, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 30
        while log.read_text().count("ready") < 2:
            assert sim.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.1)
        r = subprocess.run([bins / "tether", "run", "--config", tmp_path / "run.toml",
                            "--out", tmp_path / "out", "--quiet"],
                           capture_output=True, text=True, timeout=300)
    finally:
        stop(sim)
    print(r.stderr.strip())
    assert r.returncode == 1, r
    msg = r.stderr
    assert "leader" in msg and "identity.vendor_id" in msg, msg
    assert "0x000000FB" in msg and "0x54455448" in msg, msg
    assert re.search(r"node \d+", msg), msg
    # Nothing was enabled: the leader's drives never saw a SYNC.
    m = re.search(r"leader summary: .*?(\d+) SYNCs", log.read_text())
    assert m and m.group(1) == "0", log.read_text()
