"""Stock python-can tools and tether-monitor on a live vcan bus (docs/design.md §6 rung 5).

While `tether-sim` (both rigs, lock-step) and a short `tether run` put the real traffic on
vcan0/vcan1: `python -m can.logger` records vcan0, and `tether-monitor` watches vcan0 live
and must see every drive's heartbeats and TPDOs, Operational and Operation enabled. Then
the recording decodes through the DBC, and `python -m can.player` replays part of it onto
vcan1, where a python-can receiver gets exactly those frames back.

Needs vcan0 and vcan1: runs through tests/vcan/run.sh (natively, or in its qemu VM), which
sets TETHER_VCAN=1; skipped, saying so, otherwise. Binaries from TETHER_BIN_DIR (the vcan
suite sets it), else $CARGO_TARGET_DIR/debug or target/debug (build `tether` and
`tether-sim` on the host first).
"""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import cantools
import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "tools" / "tether-monitor"
DBC = ROOT / "docs" / "dbc" / "leader.dbc"
# Python and the sim run ~25x slower in the emulated VM: stretch wall-clock timeouts.
SLOW = 10 if os.environ.get("TETHER_VCAN_MODE") == "vm" else 1
REPLAYED = 1000

pytestmark = pytest.mark.skipif(
    os.environ.get("TETHER_VCAN") != "1",
    reason="needs vcan0 and vcan1: TETHER_VCAN is unset; run through tests/vcan/run.sh "
    "(tests/vcan/suite.sh does)",
)


def binary(name):
    d = os.environ.get("TETHER_BIN_DIR") or Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "debug"
    exe = Path(d) / name
    if not os.access(exe, os.X_OK):
        pytest.fail(f"no {exe}: build it on the host first (cargo build -p tether-cli "
                    "-p tether-firmware-sim --bins) or set TETHER_BIN_DIR")
    return exe


def short_config(tmp):
    """config/vcan.toml with one λ policy (phase 1 and one phase 2), rig paths made
    absolute. The phases stay one period of trajectory (80) long: phase 2 starts where the
    recording starts, which is where phase 1 ended only after a whole period."""
    text = (ROOT / "config" / "vcan.toml").read_text()
    text = re.sub(r"dampings = \[.*?\n\]", 'dampings = [{ kind = "fixed", lambda = 0.05 }]', text,
                  flags=re.S)
    text = text.replace('"../rigs/', f'"{ROOT}/rigs/')
    path = tmp / "vcan-short.toml"
    path.write_text(text)
    return path


def wait_for(path, text, proc, what, timeout):
    deadline = time.monotonic() + timeout
    while text not in path.read_text():
        assert proc.poll() is None, f"{what} exited: {path.read_text()}"
        assert time.monotonic() < deadline, f"{what} not ready: {path.read_text()}"
        time.sleep(0.1)


def start(args, log_path, **kw):
    log = open(log_path, "w")
    return subprocess.Popen([str(a) for a in args], stdout=log, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, **kw)


def stop(proc, sig=signal.SIGINT, timeout=30):
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(timeout * SLOW)
    except subprocess.TimeoutExpired:
        proc.kill()
        return "hung"


def test_logger_monitor_and_player_on_a_live_run(tmp_path):
    py = sys.executable
    env = dict(os.environ, PYTHONPATH=str(PACKAGE), PYTHONUNBUFFERED="1")
    rec, snap = tmp_path / "rec.log", tmp_path / "monitor.json"
    logger = start([py, "-m", "can.logger", "-i", "socketcan", "-c", "vcan0", "-f", rec],
                   tmp_path / "logger.txt", env=env)
    monitor = start([py, "-m", "tether_monitor", "--dbc", DBC, "--channel", "vcan0", "--once",
                     "--json", snap], tmp_path / "monitor.txt", env=env)
    sim = None
    try:
        wait_for(tmp_path / "logger.txt", "Connected to", logger, "can.logger", 60 * SLOW)
        wait_for(tmp_path / "monitor.txt", "listening on", monitor, "tether-monitor", 60 * SLOW)
        sim = start([binary("tether-sim"), "--leader-bus", "vcan0", "--follower-bus", "vcan1",
                     "--mode", "lock-step"], tmp_path / "sim.txt")
        deadline = time.monotonic() + 30 * SLOW
        while (tmp_path / "sim.txt").read_text().count("ready") < 2:
            assert sim.poll() is None, (tmp_path / "sim.txt").read_text()
            assert time.monotonic() < deadline, "tether-sim did not get ready"
            time.sleep(0.1)
        run = subprocess.run([binary("tether"), "run", "--config", short_config(tmp_path),
                              "--out", tmp_path / "out", "--quiet"],
                             capture_output=True, text=True, timeout=600 * SLOW, check=False)
        assert run.returncode == 0, run.stderr
    finally:
        if sim is not None:
            assert stop(sim, signal.SIGTERM) == 0, (tmp_path / "sim.txt").read_text()
        monitor_status = stop(monitor)
        logger_status = stop(logger)
    table = (tmp_path / "monitor.txt").read_text()
    print(table)
    assert monitor_status == 0, table
    assert logger_status in (0, -signal.SIGINT), (tmp_path / "logger.txt").read_text()

    # The monitor saw the drives live: heartbeats, TPDOs, the states of the run.
    data = json.loads(snap.read_text())
    assert data["unknown_frames"] == 0 and data["undecodable_frames"] == 0, data
    assert data["error_frames"] == 0
    for a in data["axes"]:
        assert a["heartbeats"] > 0 and a["nmt"] == "Operational", a
        assert a["pdos"] > 100, a
        assert "Operation enabled" in a["states_seen"], a
        assert a["position"] is not None and a["target"] is not None
    for k in range(1, 7):
        assert re.search(rf"^leg{k}\s+{k}\s+Operational", table, re.M), table

    # can.logger's recording is a candump log that the DBC decodes entirely.
    db = cantools.database.load_file(str(DBC))
    frames = list(can.LogReader(str(rec)))
    ids = {m.arbitration_id for m in frames}
    assert {0x080, *range(0x181, 0x187), *range(0x701, 0x707), 0x77F} <= ids, sorted(ids)
    for m in frames:
        db.decode_message(m.arbitration_id, m.data)
    assert len(frames) > REPLAYED

    # can.player replays part of it onto vcan1 (idle now); a receiver gets the same frames.
    part = tmp_path / "part.log"
    part.write_text("".join(rec.read_text().splitlines(keepends=True)[:REPLAYED]))
    with can.Bus(interface="socketcan", channel="vcan1") as rx:
        reader = can.BufferedReader()
        notifier = can.Notifier(rx, [reader])  # drains the socket while the player sends
        try:
            # A small gap between frames: a receive buffer holds only a few hundred frames.
            player = subprocess.run([py, "-m", "can.player", "-i", "socketcan", "-c", "vcan1",
                                     "--ignore-timestamps", "-g", "0.0005", part],
                                    capture_output=True, text=True, timeout=300 * SLOW,
                                    check=False)
            assert player.returncode == 0, player.stderr
            got = []
            while len(got) < REPLAYED:
                m = reader.get_message(timeout=5 * SLOW)
                if m is None:
                    break
                got.append((m.arbitration_id, bytes(m.data)))
        finally:
            notifier.stop()
    sent = [(m.arbitration_id, bytes(m.data)) for m in frames[:REPLAYED]]
    assert got == sent, f"received {len(got)} of {REPLAYED} replayed frames"
