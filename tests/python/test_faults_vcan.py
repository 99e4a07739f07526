"""Fault-matrix rows across processes (docs/fault-matrix.md): faults injected by `tether-sim`
on the far side of SocketCAN, the host a separate process.

- a drive goes silent mid-run: `tether run` (lock-step, vcan0/vcan1) stops with exit 1
  within a bounded number of cycles, and the error names the bus and the node;
- 1 % of frames dropped each way from boot on: bring-up retries what was lost (SDO
  transfers, boot-ups, NMT start) and passes, counting its retries; then the run completes,
  or stops with exit 1 naming the bus (and the node when one is at fault); it never hangs
  and never reports success with missing feedback;
- the host dies: one rig in real time (`tether-sim --mode real-time`, vcan0), `tether drive
  3 jog` as the host (it sends the host heartbeat), SIGKILLed once the drive is enabled;
  python-can on the bus sees every drive whose heartbeat consumer watches the host send
  EMCY 0x8130 within its consumer time (0x1016, read back) plus a stated slack, and the
  enabled one leave Operation enabled.

Runs inside a vcan session (tests/vcan/run.sh sets TETHER_VCAN=1); skipped elsewhere.
"""

import json
import os
import re
import subprocess
import time
from pathlib import Path

import can
import pytest

from procs import stop

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(
    os.environ.get("TETHER_VCAN") != "1",
    reason="no vcan: run through tests/vcan/run.sh (the suite does)",
)

PERIOD_S = 0.002  # config/vcan.toml
# The host calls a drive lost after 10 cycles without its TPDOs, then quick-stops both rigs
# to rest (in-process: 32 cycles, tests/tests/fault_drive_lost.rs) and disables them, still
# sending SYNC: lock-step time runs on through the safe stop. Bound: 13 + 50 cycles.
DETECT_AND_STOP_CYCLES = 63


def run_with_sim(tmp, *sim_args):
    bins = Path(os.environ["TETHER_BIN_DIR"])
    log = tmp / "sim.txt"
    with open(log, "w") as f:
        sim = subprocess.Popen([bins / "tether-sim", "--leader-bus", "vcan0", "--follower-bus",
                                "vcan1", "--mode", "lock-step", *sim_args],
                               stdout=f, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 30
    while log.read_text().count("ready") < 2:
        assert sim.poll() is None and time.monotonic() < deadline, log.read_text()
        time.sleep(0.1)
    try:
        run = subprocess.run([bins / "tether", "run", "--config", ROOT / "config/vcan.toml",
                              "--out", tmp / "out", "--quiet"],
                             capture_output=True, text=True, timeout=1200)
    finally:
        stop(sim)
    return run, log.read_text()


def simulated_s(sim_log, rig):
    m = re.search(rf"{rig} summary: \d+ steps \(([\d.]+) s simulated\)", sim_log)
    assert m, sim_log
    return float(m.group(1))


def test_a_silent_drive_stops_the_run_within_bounded_cycles_naming_bus_and_node(tmp_path):
    fault_s = 3.0
    run, sim_log = run_with_sim(tmp_path, "--silent-node", f"leader:3@{fault_s}")
    assert run.returncode == 1, run.stderr
    assert "leader" in run.stderr and re.search(r"node:? 3\b", run.stderr), run.stderr
    # Lock-step time stops when the host stops sending SYNC: the simulated time the rig
    # reached is when the host had detected the loss and brought both rigs to rest.
    waited = simulated_s(sim_log, "leader") - fault_s
    print(f"silent node 3 at {fault_s} s: host detected it and stopped both rigs within "
          f"{waited * 1e3:.0f} ms ({waited / PERIOD_S:.0f} cycles): {run.stderr.strip()}")
    assert 0 < waited <= DETECT_AND_STOP_CYCLES * PERIOD_S + 1e-9


def test_one_percent_frame_loss_brings_up_with_retries_and_never_hides_a_loss(tmp_path):
    t0 = time.monotonic()
    run, sim_log = run_with_sim(tmp_path, "--drop-rate", "0.01")
    took = time.monotonic() - t0
    dropped = re.findall(r"dropped (\d+) / (\d+)", sim_log)
    assert dropped and all(int(a) + int(b) > 0 for a, b in dropped), sim_log
    summary = json.loads((tmp_path / "out/summary.json").read_text())
    # Bring-up passed on both rigs (a failed one has no host figures): what it lost, it
    # asked again.
    hosts = {h["rig"]: h for h in summary["host"]}
    assert set(hosts) == {"leader", "follower"}, (run.stderr, summary)
    retries = {r: (h["sdo_retries"], h["nmt_retries"]) for r, h in hosts.items()}
    missing = {r: h["missing_feedback"] for r, h in hosts.items()}
    print(f"1 % loss: frames dropped by tether-sim (in / out) {dropped}; bring-up retries "
          f"(SDO, NMT) {retries}; axis-cycles without feedback {missing}; {took:.0f} s")
    # Lock-step bring-up sends no SYNC, so its frames, and the seeded drops among them,
    # are the same every run: some of them were lost and asked again.
    assert sum(a + b for a, b in retries.values()) > 0, retries
    # Every loss the host saw is counted (seeded drops: the same frames are lost each run).
    assert sum(missing.values()) > 0, summary
    if run.returncode == 0:
        assert summary["outcome"] == "completed"
        metrics = json.loads((tmp_path / "out/metrics.json").read_text())["experiment"]
        cycles = [r["missing_feedback_cycles"] for r in metrics["runs"]]
        print("1 % loss: the run completed; cycles with missing feedback", cycles)
    else:
        # Measured: a lost SYNC stops lock-step time for a whole rig, and the watchdog ends
        # the run naming the bus; a drive marked lost would be named with its node. Either
        # way both rigs are brought to rest.
        assert run.returncode == 1, run.stderr
        assert summary["outcome"] == "stopped", summary
        err = summary["error"]
        assert re.search(r"rig bus `(leader|follower)`", err), err
        assert "lock-step watchdog" in err or re.search(r"node:? \d+", err), err
        assert summary["safe_stop"]["at_rest_after"] is not None, summary["safe_stop"]
        print(f"1 % loss: stopped safely: {err}; safe stop {summary['safe_stop']}")


# --- the host dies ---------------------------------------------------------------------

HOST_NODE = 0x7F  # the host's heartbeat id (drivers HeartbeatConfig::host_node_id)
CONSUMER_MS = 200  # its consumer time in the drives (HeartbeatConfig::host_timeout_ms)
NODES = range(1, 7)  # rigs/leader-sim.toml
JOGGED = 3
SIM_PERIOD_MS = 10  # tether-sim --period-ms: simulated time per SYNC while 0x1006 is 0
SYNC = 0x080


class Watch(can.Listener):
    """Every frame on the bus, in bus order, with its kernel timestamp."""

    def __init__(self):
        self.frames = []

    def on_message_received(self, msg):
        if not msg.is_error_frame:
            self.frames.append((msg.timestamp, msg.arbitration_id, bytes(msg.data)))

    def wait(self, pred, timeout_s, start=0):
        """The first frame from index `start` on that satisfies `pred`, and its index."""
        deadline = time.monotonic() + timeout_s
        while True:
            for k in range(start, len(self.frames)):
                if pred(self.frames[k]):
                    return k, self.frames[k]
            if time.monotonic() > deadline:
                return None, None
            time.sleep(0.005)

    def trace(self):
        t0 = self.frames[0][0] if self.frames else 0
        return "\n".join(f"{t - t0:9.4f} {i:03X} {d.hex()}" for t, i, d in self.frames)


def send(bus, cob, data):
    bus.send(can.Message(arbitration_id=cob, data=bytes(data), is_extended_id=False))


def sdo(bus, watch, node, request, timeout_s=5.0):
    """One expedited SDO exchange by hand: the answer's 8 bytes (an abort fails)."""
    k = len(watch.frames)
    send(bus, 0x600 + node, request)
    _, f = watch.wait(lambda f: f[1] == 0x580 + node and f[2][1:4] == bytes(request[1:4]),
                      timeout_s, k)
    assert f, f"node {node}: no SDO answer to {bytes(request).hex()}\n{watch.trace()}"
    assert f[2][0] != 0x80, f"node {node}: abort {f[2][4:8][::-1].hex()}"
    return f[2]


def sdo_write_u32(bus, watch, node, index, sub, value):
    sdo(bus, watch, node, [0x23, index & 0xFF, index >> 8, sub, *value.to_bytes(4, "little")])


def sdo_read(bus, watch, node, index, sub):
    d = sdo(bus, watch, node, [0x40, index & 0xFF, index >> 8, sub, 0, 0, 0, 0])
    return int.from_bytes(d[4:8], "little")


def test_host_dies_every_consumer_sends_emcy_8130_and_the_drive_leaves_operation_enabled(
        tmp_path):
    # Lock-step, and after the host's death python's SYNCs stand for the drives' own clock:
    # one step of 10 ms simulated time per SYNC, each followed by an SDO read whose answer
    # says the step is done, so the EMCY's step is known exactly. Real time does not fit
    # the emulated VM: with one drive enabled tether-sim fell behind the wall clock
    # (answers came 2.2 s late) and a time bound on the wall clock would measure the VM.
    bins = Path(os.environ["TETHER_BIN_DIR"])
    log = tmp_path / "sim.txt"
    with open(log, "w") as f:
        sim = subprocess.Popen([bins / "tether-sim", "--rig", "leader=vcan0", "--mode",
                                "lock-step", "--period-ms", str(SIM_PERIOD_MS)],
                               stdout=f, stderr=subprocess.STDOUT)
    # Own frames too: the SYNCs sent here count, in bus order.
    bus = can.Bus(interface="socketcan", channel="vcan0", receive_own_messages=True)
    watch = Watch()
    notifier = can.Notifier(bus, [watch], timeout=0.05)
    jog = None
    try:
        deadline = time.monotonic() + 30
        while "ready" not in log.read_text():
            assert sim.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.1)
        # What bring-up writes to every drive: consume the host's heartbeat, 200 ms.
        for n in NODES:
            sdo_write_u32(bus, watch, n, 0x1016, 1, (HOST_NODE << 16) | CONSUMER_MS)
        consumer_ms = {n: sdo_read(bus, watch, n, 0x1016, 1) & 0xFFFF for n in NODES}
        assert set(consumer_ms.values()) == {CONSUMER_MS}, consumer_ms
        # The host: the jog enables the drive, then sends SYNC every 10 ms or slower and
        # the host heartbeat every 50 ms (at most 5 SYNCs, 50 ms simulated, apart).
        jog = subprocess.Popen([bins / "tether", "drive", "--bus", "vcan0", str(JOGGED), "jog",
                                "--rpm", "30", "--counts-per-rev", "4096", "--seconds", "30",
                                "--allow-motion", "--sdo-timeout-ms", "2000"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        hb = 0x700 + HOST_NODE
        k, _ = watch.wait(lambda f: f[1] == hb, 30)
        for _ in range(3):
            if k is not None:
                k, _ = watch.wait(lambda f: f[1] == hb, 30, k + 1)
        if k is None:
            jog.kill()
            out, err = jog.communicate(timeout=10)
            pytest.fail(f"no host heartbeats: the jog did not run: {out} {err}")
        # The drive is enabled (the jog beats only from then on): kill the host.
        jog.kill()
        t_kill = time.time()
        jog.wait(timeout=10)
        time.sleep(0.3)  # the answer to the jog's last request, if any, goes by
        emcy, words = {}, []
        for _ in range(150):
            send(bus, SYNC, [])
            words.append(sdo_read(bus, watch, JOGGED, 0x6041, 0) & 0xFFFF)
            for k, (t, i, d) in enumerate(watch.frames):
                if 0x81 <= i <= 0x86 and d[:2] == b"\x30\x81":
                    emcy.setdefault(i - 0x80, (k, t))
            if len(emcy) == 6 and words[-1] & 0x4F == 0x40:
                break
        (tmp_path / "bus.txt").write_text(watch.trace())
        assert set(emcy) == set(NODES), f"EMCY 0x8130 only from {sorted(emcy)}\n{watch.trace()}"
        last_hb = max(k for k, f in enumerate(watch.frames) if f[1] == hb)
        syncs = {n: sum(1 for f in watch.frames[last_hb:k] if f[1] == SYNC)
                 for n, (k, _) in emcy.items()}
        sim_ms = {n: c * SIM_PERIOD_MS for n, c in syncs.items()}
        wall_ms = {n: round((t - t_kill) * 1e3) for n, (_, t) in emcy.items()}
        print(f"host killed: EMCY 0x8130 after the last host heartbeat, simulated ms {sim_ms} "
              f"(wall ms after the kill {wall_ms}); node {JOGGED} statusword "
              f"{sorted(set(hex(w) for w in words))}")
        # The consumer time, to one step of lock-step time.
        for n, ms in sim_ms.items():
            assert CONSUMER_MS <= ms <= CONSUMER_MS + SIM_PERIOD_MS, (n, sim_ms)
        # The drive left Operation enabled once its consumer fired (quick stop active,
        # then Switch on disabled) and stays out.
        assert words[0] & 0x6F == 0x27, "the drive was Operation enabled when the host died"
        first = next(j for j, w in enumerate(words) if w & 0x6F != 0x27)
        assert all(w & 0x6F != 0x27 for w in words[first:]), [hex(w) for w in words]
        assert words[-1] & 0x4F == 0x40, [hex(w) for w in words]
    finally:
        if jog is not None and jog.poll() is None:
            jog.kill()
        notifier.stop()
        bus.shutdown()
        stop(sim)
