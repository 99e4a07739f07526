"""Hardware-in-the-loop suite over SocketCAN (docs/design.md §6 rung 4-5): `tether-sim`
processes (or real drives) on two buses, `tether run` as the host, and tools nobody here wrote
watching the wire: can-utils' `candump` records both buses, `canbusload` measures them, and
python-can + cantools decode the recording through our DBC.

1. Lock-step (always, in the vcan session): the paper's run across processes must give the
   in-process demo's metrics; the candump recording, read by python-can and decoded through
   docs/dbc/*.dbc, must equal the run's telemetry cycle by cycle (dbc_check.py); canbusload's
   bits per SYNC cycle must agree with `tether bus-load`'s steady figure.
2. Real time (wall-clock deadlines, `tether-sim --mode real-time`): tracking within the host
   issue's target, deadline misses within budget, canbusload's load within tolerance of
   ours. Needs a machine that can simulate 12 drives at 10 kHz in real time: native vcan,
   a KVM guest, or real buses. Under the software-emulated (TCG) VM the simulator reaches
   about 1.8 rig-seconds per second with idle drives (two rigs need 2 plus the host), so
   there the test is skipped and says so.
3. Real interfaces: TETHER_HIL_BUSES=can0,can1 runs part 2 against those interfaces (the
   leader's, then the follower's); with TETHER_HIL_SIM=1 `tether-sim` serves them, else
   real drives must be there.

Runs inside a vcan session (tests/vcan/run.sh sets TETHER_VCAN=1) or with TETHER_HIL_BUSES;
skipped, saying so, elsewhere. TETHER_BIN_DIR and TETHER_INPROCESS_METRICS come from
tests/vcan/suite.sh.
"""

import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import cantools
import can
import pytest

import dbc_check
from procs import stop

ROOT = Path(__file__).resolve().parents[2]
HIL_BUSES = [b for b in os.environ.get("TETHER_HIL_BUSES", "").split(",") if b]

pytestmark = pytest.mark.skipif(
    os.environ.get("TETHER_VCAN") != "1" and not HIL_BUSES,
    reason="no vcan and no TETHER_HIL_BUSES: run through tests/vcan/run.sh (the suite does)",
)

BITRATE = 1_000_000
# Lock-step over SocketCAN is the in-process protocol: figures match to float formatting.
TOLERANCE_PP = 1e-6
# canbusload vs `tether bus-load`: both count worst-case stuffing; ours is the steady
# per-cycle estimate (event-driven status TPDOs and heartbeats at their average rates), the
# recording also holds bring-up and enabling. Measured here: within 1 %.
BUSLOAD_TOLERANCE = 0.03
# candump's socket queue holds what arrives while candump waits for a CPU: in the TCG VM
# the host, tether-sim, two candumps and canbusload share one vCPU, and the default queue
# (~200 kB, a few hundred frames) overflowed in CI and lost frames. As root (the VM)
# candump's SO_RCVBUFFORCE passes net.core.rmem_max; elsewhere the kernel clamps to it and
# candump says so on stderr. The drop count (candump -d) is checked, so a clamp that still
# loses frames fails and says why.
CANDUMP_RCVBUF_BYTES = 32 << 20
# Real time: deadline misses allowed, as a fraction of cycles (a shared CI core).
MISS_BUDGET = 0.005
TRACKING_TARGET_PERCENT = 5.0


def bins():
    return Path(os.environ["TETHER_BIN_DIR"])


def wait_ready(log, sim, n):
    deadline = time.monotonic() + 30
    while log.read_text().count("ready") < n:
        assert sim.poll() is None, log.read_text()
        assert time.monotonic() < deadline, "tether-sim did not get ready"
        time.sleep(0.1)


def start(cmd, path, err_path=None):
    """cmd with its stdout in path; stderr there too unless err_path is given."""
    with open(path, "w") as f:
        if err_path is None:
            return subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT)
        with open(err_path, "w") as e:
            return subprocess.Popen(cmd, stdout=f, stderr=e)


RCVLIST = Path("/proc/net/can/rcvlist_all")


def raw_receivers():
    """CAN_RAW sockets bound now, on any interface (lines of procfs ending in "raw")."""
    return sum(1 for line in RCVLIST.read_text().splitlines() if line.rstrip().endswith(" raw"))


def wait_for_receivers(n, procs, limit_s=30):
    deadline = time.monotonic() + limit_s
    while raw_receivers() < n:
        for name, p in procs.items():
            assert p.poll() is None, f"{name} exited with {p.returncode} before it listened"
        assert time.monotonic() < deadline, \
            f"{raw_receivers()} raw CAN receivers after {limit_s} s, expected {n}"
        time.sleep(0.05)


def wait_until_quiet(paths, quiet_s=1.0, limit_s=300):
    """Wait until none of the files has grown for quiet_s: the recorders have written what
    their sockets queued (SIGINT ends candump's loop with whatever is still queued unread)."""
    deadline = time.monotonic() + limit_s
    sizes = None
    while time.monotonic() < deadline:
        now = [p.stat().st_size if p.exists() else 0 for p in paths]
        if now == sizes:
            return
        sizes = now
        time.sleep(quiet_s)
    raise AssertionError(f"the recorders were still writing {limit_s} s after the run: {paths}")


DROPCOUNT = re.compile(r"DROPCOUNT: dropped (\d+) CAN frames? on '(\S+)' socket")


def split_capture(raw, frames_path):
    """candump -d writes DROPCOUNT lines among the frames: the frames go to frames_path (the
    candump -L log python-can reads), and the frames candump's socket dropped are counted."""
    dropped, kept = 0, []
    for line in raw.read_text().splitlines(keepends=True):
        m = DROPCOUNT.match(line)
        if m:
            dropped += int(m.group(1))
        else:
            kept.append(line)
    frames_path.write_text("".join(kept))
    return dropped


def recorded_run(tmp, config, buses, sim_mode):
    """tether-sim (sim_mode, unless real drives) + candump + canbusload + tether run.
    Returns the run's output folder and how many frames each bus's candump dropped."""
    procs = {}
    raw = [tmp / f"candump-{i}.raw" for i in range(len(buses))]
    out = tmp / "out"
    # Whatever fails on the way, every process started here is stopped (a stray tether-sim
    # would answer as duplicate nodes in the next test).
    try:
        if sim_mode:
            sim_log = tmp / "sim.txt"
            procs["sim"] = start([bins() / "tether-sim", "--leader-bus", buses[0],
                                  "--follower-bus", buses[1], "--mode", sim_mode], sim_log)
            wait_ready(sim_log, procs["sim"], 2)
        receivers_before = raw_receivers()
        for i, b in enumerate(buses):
            procs[f"candump{i}"] = start(
                ["candump", "-L", "-d", "-r", str(CANDUMP_RCVBUF_BYTES), b],
                raw[i], tmp / f"candump-{i}.err")
        procs["canbusload"] = start(["canbusload"] + [f"{b}@{BITRATE}" for b in buses],
                                    tmp / "canbusload.txt")
        # The recorders listen before the first frame: a candump per bus and canbusload's
        # socket(s) show as raw receivers in procfs once bound.
        wait_for_receivers(receivers_before + len(buses) + 1, procs)
        run = subprocess.run([bins() / "tether", "run", "--config", config, "--out", out,
                              "--quiet"], capture_output=True, text=True, timeout=1800)
        if sim_mode == "lock-step":
            # Lock-step time stands still once the host sends no more SYNCs, so the bus
            # goes quiet and the recorders can drain. In real time (and on real drives)
            # heartbeats go on; only the lock-step test compares the recording frame by frame.
            wait_until_quiet(raw)
        time.sleep(1.5)  # canbusload reports once a second: let it print the last interval
    finally:
        for name, p in procs.items():
            stop(p, signal.SIGTERM if name == "sim" else signal.SIGINT)
    assert run.returncode == 0, run.stderr
    if sim_mode:
        assert procs["sim"].returncode == 0, (tmp / "sim.txt").read_text()
    dropped = [split_capture(r, tmp / f"capture-{i}.log") for i, r in enumerate(raw)]
    return out, dropped


def config_for(buses, template):
    """`template` with its socketcan interfaces replaced by `buses`."""
    text = (ROOT / template).read_text()
    for old, new in zip(("vcan0", "vcan1"), buses):
        text = text.replace(f'interface = "{old}"', f'interface = "{new}"')
    return text


def canbusload_intervals(path, buses):
    """'Used bits' per interface in each (one-second) interval canbusload printed."""
    per = {b: [] for b in buses}
    for line in path.read_text().splitlines():
        m = re.match(r"\s*(\S+)@(\d+)\s+(\d+)\s+(\d+)\s+(\d+)\s+(\d+)%", line)
        if m and m.group(1) in per:
            per[m.group(1)].append(int(m.group(4)))
    return per


def canbusload_bits(path, buses):
    """Total 'used bits' per interface, and how many intervals were printed."""
    per = canbusload_intervals(path, buses)
    return {b: sum(v) for b, v in per.items()}, min(len(v) for v in per.values())


def our_steady_bits(config):
    out = subprocess.run([bins() / "tether", "bus-load", "--config", config, "--json"],
                         capture_output=True, text=True, check=True)
    return {b["rig"]: b["steady"] for b in json.loads(out.stdout)}


@pytest.fixture(scope="module")
def lockstep(tmp_path_factory):
    if os.environ.get("TETHER_VCAN") != "1":
        pytest.skip("the lock-step HIL run uses tether-sim on vcan0/vcan1")
    tmp = tmp_path_factory.mktemp("hil-lockstep")
    out, dropped = recorded_run(tmp, ROOT / "config/vcan.toml", ["vcan0", "vcan1"], "lock-step")
    return tmp, out, dropped


def test_lockstep_run_matches_the_in_process_demo(lockstep):
    _, out, _ = lockstep
    expected = json.loads(Path(os.environ["TETHER_INPROCESS_METRICS"]).read_text())["experiment"]
    got = json.loads((out / "metrics.json").read_text())["experiment"]
    assert len(got["runs"]) == len(expected["runs"]) == 2
    for g, e in zip(got["runs"], expected["runs"]):
        assert g["damping"] == e["damping"]
        assert g["missing_feedback_cycles"] == [0, 0]
        for ga, ea in zip(g["tracking"]["axes"], e["tracking"]["axes"]):
            assert abs(ga["rms_error_percent_of_peak"] - ea["rms_error_percent_of_peak"]) \
                <= TOLERANCE_PP, (g["damping"], ga, ea)


@pytest.mark.parametrize("i,rig", [(0, "leader"), (1, "follower")])
def test_the_recorded_bus_decodes_to_the_telemetry(lockstep, i, rig):
    tmp, out, dropped = lockstep
    db = dbc_check.load(ROOT / f"docs/dbc/{rig}.dbc")
    capture = tmp / f"capture-{i}.log"
    # A frame candump's socket dropped is missing from the recording, not from the bus.
    assert dropped[i] == 0, (f"candump dropped {dropped[i]} frames of the {rig}'s bus (its "
                             f"socket queue overflowed; {tmp}/candump-{i}.err): the "
                             "recording cannot be compared cycle by cycle")
    # Every frame candump saw is one the DBC knows, with the DBC's length.
    n = 0
    for msg in can.LogReader(capture):
        assert db.get_message_by_frame_id(msg.arbitration_id).length == len(msg.data), msg
        n += 1
    rows = dbc_check.telemetry_rows(out)
    frames, s0, checked, worst = dbc_check.check_against_telemetry(db, rig, capture, rows)
    assert frames == n > 50_000
    # `tether run`'s own log of the bus (what the host sent and received) is candump -l too,
    # as long as summary.json says, and holds nearly every frame candump saw: all but what
    # went by before the host opened the bus or after it closed it.
    summary = json.loads((out / "summary.json").read_text())
    lines = {l["file"]: l["lines"] for l in summary["bus_logs"]}[f"bus-{rig}.log"]
    # Counted as lines, and the format checked on the first thousand only: python-can reads
    # ~88 000 lines slowly in the TCG VM, and candump's recording is already read in full.
    with open(out / f"bus-{rig}.log") as f:
        host_frames = sum(1 for _ in f)
    for k, msg in enumerate(can.LogReader(out / f"bus-{rig}.log")):
        assert db.get_message_by_frame_id(msg.arbitration_id).length == len(msg.data), msg
        if k == 1000:
            break
    assert lines["dropped"] == 0 and lines["written"] == host_frames, lines
    assert 0 <= n - host_frames <= max(50, n // 100), (n, host_frames)
    print(f"{rig}: candump recorded {frames} frames, tether run's log {host_frames}; row 0 = "
          f"SYNC {s0}; {checked} feedback values equal the telemetry; worst {worst}")


def test_canbusload_agrees_with_our_bus_load(lockstep):
    tmp, out, _ = lockstep
    buses = ["vcan0", "vcan1"]
    bits, intervals = canbusload_bits(tmp / "canbusload.txt", buses)
    assert intervals >= 2, (tmp / "canbusload.txt").read_text()[-2000:]
    ours = our_steady_bits(ROOT / "config/vcan.toml")
    timing = dict(json.loads((out / "timing.json").read_text()))
    for bus, rig in zip(buses, ("leader", "follower")):
        cycles = timing[rig]["cycles"]
        per_cycle = bits[bus] / cycles
        rel = per_cycle / ours[rig]["nominal_bits"] - 1
        print(f"{rig}: canbusload {bits[bus]} bits over {cycles} cycles = {per_cycle:.1f} "
              f"bits/cycle; tether bus-load {ours[rig]['nominal_bits']:.1f} ({rel:+.2%})")
        assert abs(rel) <= BUSLOAD_TOLERANCE


def realtime_possible():
    if HIL_BUSES:
        return True, ""
    mode = os.environ.get("TETHER_VCAN_MODE")
    accel = os.environ.get("TETHER_VCAN_ACCEL", "")
    if mode == "native" or accel == "kvm":
        return True, ""
    return False, (f"real time needs native vcan, a KVM guest or real buses (here: mode {mode}, "
                   f"accelerator {accel or '?'}): the TCG VM runs both rigs at ~1.1x real "
                   "time on its one vCPU, which the host, candump and canbusload would share")


def test_realtime_run_tracks_within_target_and_budget(tmp_path):
    ok, why = realtime_possible()
    if not ok:
        pytest.skip(why)
    buses = HIL_BUSES[:2] if HIL_BUSES else ["vcan0", "vcan1"]
    assert len(buses) == 2, "TETHER_HIL_BUSES names the leader's bus, then the follower's"
    config = tmp_path / "hil.toml"
    config.write_text(config_for(buses, "config/hil-realtime.toml")
                      .replace('"../', f'"{ROOT}/'))
    sim = "real-time" if (not HIL_BUSES or os.environ.get("TETHER_HIL_SIM") == "1") else None
    out, _ = recorded_run(tmp_path, config, buses, sim)
    got = json.loads((out / "metrics.json").read_text())["experiment"]
    timing = dict(json.loads((out / "timing.json").read_text()))
    for rig in ("leader", "follower"):
        t = timing[rig]
        assert t["pacing"] == "real_time"
        assert t["deadline_misses"] <= MISS_BUDGET * t["cycles"], t
    for r in got["runs"]:
        for a in r["tracking"]["axes"]:
            assert a["rms_error_percent_of_peak"] <= TRACKING_TARGET_PERCENT, (r["damping"], a)
    per = canbusload_intervals(tmp_path / "canbusload.txt", buses)
    ours = our_steady_bits(config)
    for bus, rig in zip(buses, ("leader", "follower")):
        # The run's seconds, not bring-up's or the idle ones around it: the median of the
        # intervals at least half as busy as the busiest.
        busy = sorted(b for b in per[bus] if b >= 0.5 * max(per[bus]))
        assert len(busy) >= 5, per[bus]
        load = busy[len(busy) // 2] / BITRATE
        print(f"{rig}: canbusload {load:.1%}, tether bus-load {ours[rig]['load']:.1%}")
        assert abs(load - ours[rig]["load"]) <= 0.05 + BUSLOAD_TOLERANCE * ours[rig]["load"]
