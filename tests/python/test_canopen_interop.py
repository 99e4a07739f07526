"""python canopen (an implementation nobody here wrote) as the CANopen master of our drive
firmware over vcan0, with the generated EDS.

Needs vcan0; run through the vcan runner (natively or in its qemu VM):

    tests/vcan/run.sh "$(tests/python/setup-venv.sh)" -m pytest -q tests/python/test_canopen_interop.py

Skips (saying so) when TETHER_VCAN is unset; fails on any error otherwise. The drive side
is ``tether-sim`` (TETHER_INTEROP_DRIVE, default target/debug/tether-sim, built on the host
with ``cargo build -p tether-firmware-sim --bin tether-sim``): the simulated leader rig,
nodes 2-6 silent, in lock-step. Python produces the SYNC (``network.sync``) and writes the
communication cycle period 0x1006 by SDO; each SYNC advances the simulation by that period
(tether-sim has no fallback period here), so the run does not depend on how fast the
(emulated) machine is.

What it does: boot-up; SDO reads of identity and statusword, abort codes, a segmented
download; the drive's PDO configuration read by SDO and compared with the EDS defaults;
PDO remapping with python's ``PdoMap.save``; NMT operational; ``BaseNode402`` through the
CiA 402 state machine to OPERATION ENABLED; cyclic synchronous velocity, a velocity step
over RPDO and TPDOs that follow it; NMT reset communication back to the EDS defaults.
"""

import math
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import canopen
import pytest

ROOT = Path(__file__).resolve().parents[2]
EDS = ROOT / "docs" / "eds" / "tether-drive.eds"
NODE = 1
BUS = os.environ.get("TETHER_INTEROP_BUS", "vcan0")
# Simulated time per SYNC (0x1006, µs) and wall-clock SYNC period (s).
CYCLE_US = 1000
SYNC_PERIOD_S = float(os.environ.get("TETHER_INTEROP_SYNC_S", "0.01"))
# Python and the sim run ~25x slower in the emulated VM: stretch wall-clock timeouts.
SLOW = 10 if os.environ.get("TETHER_VCAN_MODE") == "vm" else 1

pytestmark = pytest.mark.skipif(
    os.environ.get("TETHER_VCAN") != "1",
    reason="needs vcan0: TETHER_VCAN is unset; run through tests/vcan/run.sh "
    "(tests/vcan/suite.sh does)",
)


def drive_command():
    exe = os.environ.get("TETHER_INTEROP_DRIVE")
    if not exe:
        target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
        exe = str(target / "debug" / "tether-sim")
    if not os.access(exe, os.X_OK):
        pytest.fail(f"no drive executable at {exe}: build it on the host first with "
                    "`cargo build -p tether-firmware-sim --bin tether-sim` "
                    "(or set TETHER_INTEROP_DRIVE)")
    silent = [a for n in range(1, 7) if n != NODE for a in ("--silent-node", str(n))]
    return [exe, "--rig", "leader", "--bus", BUS, "--mode", "lock-step", *silent]


def log(msg):
    # Past pytest's capture: the phase timings are part of what the run reports.
    print(f"interop: {msg}", file=sys.__stderr__, flush=True)


@pytest.fixture
def drive():
    network = canopen.Network()
    network.connect(interface="socketcan", channel=BUS)
    node = canopen.BaseNode402(NODE, str(EDS))
    network.add_node(node)
    node.sdo.RESPONSE_TIMEOUT = 0.3 * SLOW
    for name in ("TIMEOUT_SWITCH_OP_MODE", "TIMEOUT_SWITCH_STATE_FINAL",
                 "TIMEOUT_SWITCH_STATE_SINGLE", "TIMEOUT_CHECK_TPDO"):
        setattr(node, name, getattr(canopen.BaseNode402, name) * SLOW)
    booted = threading.Event()
    # Subscribed before the drive starts, so its boot-up cannot be missed.
    network.subscribe(0x700 + NODE, lambda _id, data, _ts: data == b"\x00" and booted.set())
    t0 = time.monotonic()
    proc = subprocess.Popen(drive_command(), stdin=subprocess.DEVNULL)
    try:
        if not booted.wait(15 * SLOW):
            pytest.fail(f"no boot-up from node {NODE} on {BUS} "
                        f"(drive exit status {proc.poll()})")
        log(f"boot-up after {time.monotonic() - t0:.2f} s")
        yield node, network, proc, booted
    finally:
        try:
            network.sync.stop()
        except can.CanOperationError:
            pass  # already stopped by the test: python canopen's sync.stop is not idempotent
        node.rpdo.stop()
        if proc.poll() is None:
            proc.terminate()  # tether-sim: SIGTERM after a clean run exits 0
        try:
            exit_status = proc.wait(5 * SLOW)
        except subprocess.TimeoutExpired:
            proc.kill()
            exit_status = "hung on SIGTERM"
        network.disconnect()
        assert exit_status == 0, f"drive process: exit status {exit_status}"


def sdo_checks(node):
    od = node.object_dictionary
    identity = node.sdo[0x1018]
    for sub in (1, 2, 3):
        assert identity[sub].raw == od[0x1018][sub].default, f"0x1018:{sub}"
    assert identity[4].raw == 0  # serial number
    assert node.sdo[0x1000].raw == 0x00020192
    assert node.sdo["Statusword"].raw & 0x4F == 0x40, "SWITCH ON DISABLED after boot"
    assert node.sdo[0x6061].raw == 8, "boots in CSP"
    assert node.sdo[0x6502].raw & 0x380 == 0x380


def sdo_protocol(node):
    """SDO services and CiA 301 abort codes as an independent client sees them."""
    def abort_of(call):
        with pytest.raises(canopen.SdoAbortedError) as e:
            call()
        return e.value.code

    def block_upload():
        with node.sdo.open(0x1018, 1, "rb", block_transfer=True) as f:
            f.read()

    cases = [
        ("no such object", lambda: node.sdo.upload(0x2FFF, 0), 0x06020000),
        ("no such sub-index", lambda: node.sdo.upload(0x1018, 7), 0x06090011),
        ("read-only", lambda: node.sdo.download(0x6041, 0, b"\x00\x00"), 0x06010002),
        ("length too high", lambda: node.sdo.download(0x1017, 0, b"\x01\0\0\0"), 0x06070012),
        ("unsupported mode", lambda: node.sdo.download(0x6060, 0, b"\x03"), 0x06090030),
        ("above HighLimit", lambda: node.sdo.download(0x605A, 0, b"\x09\x00"), 0x06090031),
        ("block transfer", block_upload, 0x05040001),
    ]
    got = {what: abort_of(call) for what, call, _ in cases}
    want = {what: code for what, _, code in cases}
    assert got == want, {k: hex(v) for k, v in got.items()}
    node.sdo.download(0x1017, 0, (250).to_bytes(2, "little"), force_segment=True)
    assert node.sdo[0x1017].raw == 250, "segmented download"
    node.sdo[0x1017].raw = 100


def pdo_config_matches_eds(node):
    """The drive's PDO configuration after boot, read by SDO, is what the EDS says."""
    node.tpdo.read()
    node.rpdo.read()
    for maps in (node.tpdo, node.rpdo):
        for n, pdo in maps.items():
            layout = [(v.index, v.subindex, v.length) for v in pdo.map]
            state = (pdo.cob_id, pdo.enabled, pdo.trans_type, layout)
            pdo.read(from_od=True)  # EDS defaults
            from_eds = (pdo.cob_id, pdo.enabled, pdo.trans_type,
                        [(v.index, v.subindex, v.length) for v in pdo.map])
            assert state == from_eds, f"{pdo.name}: device {state} vs EDS {from_eds}"


def remap(node):
    """TPDO1: statusword, mode display, velocity actual; RPDO1: controlword, target
    velocity; RPDO2 off. Written with python's PdoMap.save (CiA 301 order)."""
    t1 = node.tpdo[1]
    t1.clear()
    for name in ("Statusword", "Modes of operation display", "Velocity actual value"):
        t1.add_variable(name)
    t1.trans_type = 1
    t1.enabled = True
    t1.save()
    r1 = node.rpdo[1]
    r1.clear()
    r1.add_variable("Controlword")
    r1.add_variable("Target velocity")
    r1.trans_type = 1
    r1.enabled = True
    r1.save()
    node.rpdo[2].enabled = False
    node.rpdo[2].save()
    # Read back: the drive stored what python wrote.
    got = [node.sdo[0x1A00][k].raw for k in range(0, 4)]
    assert got == [3, 0x60410010, 0x60610008, 0x606C0020], [hex(g) for g in got]
    assert node.sdo[0x1401][1].raw & (1 << 31), "RPDO2 disabled"


def test_python_canopen_runs_the_drive_in_csv(drive):
    node, network, proc, booted = drive
    t = time.monotonic()
    sdo_checks(node)
    sdo_protocol(node)
    pdo_config_matches_eds(node)
    remap(node)
    node.sdo[0x1006].raw = CYCLE_US  # lock-step: simulated time per SYNC
    node.setup_402_state_machine(read_pdos=False)
    log(f"SDO checks, PDO read/compare/remap: {time.monotonic() - t:.2f} s")

    t = time.monotonic()
    node.nmt.state = "OPERATIONAL"
    node.rpdo[1]["Controlword"].raw = 0
    node.rpdo[1]["Target velocity"].raw = 0
    node.rpdo[1].start(SYNC_PERIOD_S)
    network.sync.start(SYNC_PERIOD_S)
    # The heartbeat (100 ms of simulated time) says the drive really is operational.
    assert node.nmt.wait_for_heartbeat(timeout=5 * SLOW) == "OPERATIONAL"
    assert node.tpdo[1].wait_for_reception(timeout=2 * SLOW), "no TPDO1 on SYNC"

    node.op_mode = "CYCLIC SYNCHRONOUS VELOCITY"  # SDO 0x6060 = 9; confirmed by TPDO
    assert node.op_mode == "CYCLIC SYNCHRONOUS VELOCITY"
    assert node.sdo[0x6061].raw == 9
    node.state = "OPERATION ENABLED"  # controlword over RPDO1, statusword from TPDO1
    assert node.state == "OPERATION ENABLED"
    log(f"NMT, mode, CiA 402 walk: {time.monotonic() - t:.2f} s")

    t = time.monotonic()
    counts_per_rad = node.sdo[0x2005][1].raw / (2 * math.pi)  # encoder counts/rev
    target_rad_s = 200.0
    target = round(target_rad_s * counts_per_rad)
    node.rpdo[1]["Target velocity"].raw = target
    tpdo = node.tpdo[1]
    samples = []
    in_band = 0
    for _ in range(400):  # SYNCs = ms of simulated time
        assert tpdo.wait_for_reception(timeout=2 * SLOW), "TPDO1 stopped"
        sw = tpdo["Statusword"].raw
        v = tpdo["Velocity actual value"].raw
        samples.append((sw, v))
        assert sw & 0x6F == 0x27, f"left OPERATION ENABLED: statusword 0x{sw:04X}"
        assert tpdo["Modes of operation display"].raw == 9
        in_band = in_band + 1 if abs(v - target) < 0.02 * target else 0
        if in_band >= 20:
            break
    assert in_band >= 20, f"velocity did not settle within 2 %: last {samples[-5:]}"
    assert samples[0][1] < 0.5 * target, "the first TPDO after the step is still near 0"
    settle = len(samples) - 20
    # Approach without a large overshoot: a step through the speed PI, not a jump.
    peak = max(v for _, v in samples)
    assert peak < 1.3 * target, f"overshoot: peak {peak / counts_per_rad:.0f} rad/s"
    log("velocity actual per SYNC, rad/s: "
        + " ".join(f"{v / counts_per_rad:.0f}" for _, v in samples[:12]))
    log(f"CSV step to {target_rad_s} rad/s settled within 2 % after ~{settle} SYNCs "
        f"(ms simulated); statusword 0x{samples[-1][0]:04X}; "
        f"{len(samples)} TPDOs in {time.monotonic() - t:.2f} s")

    node.rpdo[1]["Target velocity"].raw = 0
    node.state = "SWITCH ON DISABLED"
    assert node.sdo["Statusword"].raw & 0x4F == 0x40

    # NMT reset communication: boot-up again, and 0x1000-0x1FFF back to the EDS defaults
    # (0x1006 = 0: no more SYNCs, lock-step would have no period).
    network.sync.stop()
    node.rpdo[1].stop()
    booted.clear()
    node.nmt.state = "RESET COMMUNICATION"
    assert booted.wait(5 * SLOW), "no boot-up after NMT reset communication"
    pdo_config_matches_eds(node)
    assert node.sdo[0x1006].raw == 0
    assert proc.poll() is None, "the drive process died"
