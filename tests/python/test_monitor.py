"""tether-monitor (tools/tether-monitor) against a recorded `tether demo` run: the table of
a log cut right after some cycle's feedback shows what `tether` logged for that cycle, the
bus figures agree with the run's own count, EMCYs and error frames are decoded, --plot
draws a real PNG, --realtime paces a replay, a terminal gets the table redrawn in place,
and `pip install` gives the `tether-monitor` console script.

The monitor runs from the source tree (PYTHONPATH=tools/tether-monitor, `python -m
tether_monitor`), so the test does not depend on it being installed.
"""

import csv
import json
import os
import pty
import re
import select
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from test_dbc import (DBC, PRINTED, RIGS, TELEMETRY, first_row_sync, load, replay, run_demo,
                      signal_of)

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "tools" / "tether-monitor"
sys.path.insert(0, str(PACKAGE))
from tether_monitor import busload  # noqa: E402

# What the table prints: 6 decimals for positions, velocities and targets, 4 for amperes.
TABLE = {"position": 0.5e-6, "velocity": 0.5e-6, "current": 0.5e-4}


def monitor(*args, timeout=300, stdout=subprocess.PIPE):
    env = dict(os.environ, PYTHONPATH=str(PACKAGE))
    r = subprocess.run([sys.executable, "-m", "tether_monitor", *map(str, args)], env=env,
                       stdout=stdout, stderr=subprocess.PIPE, text=True, timeout=timeout,
                       check=False)
    assert r.returncode == 0, r.stderr
    return r.stdout


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    metrics = run_demo(out)
    rows = []
    for name in TELEMETRY:
        with open(out / name, newline="") as f:
            rows += list(csv.DictReader(f))
    return out, metrics, rows


def cut_after_feedback(log, sync_index, n_axes=6):
    """The log's lines up to the frame that completes the TPDO1s answering SYNC
    `sync_index` (0-based): what the host had seen when it read the next row."""
    lines = log.read_text().splitlines(keepends=True)
    syncs, waiting = 0, None
    for n, line in enumerate(lines):
        can_id = int(line.split()[2].split("#")[0], 16)
        if can_id == 0x080:
            syncs += 1
            waiting = set(range(0x181, 0x181 + n_axes)) if syncs == sync_index + 1 else None
        elif waiting is not None and can_id in waiting:
            waiting.discard(can_id)
            if not waiting:
                return lines[: n + 1]
    raise AssertionError(f"no complete feedback after SYNC {sync_index}")


def axis_line(table, axis):
    return next(x for x in table.splitlines() if x.startswith(axis + " "))


def number_before(text, unit):
    m = re.findall(r"([+-]\d+\.\d+) " + re.escape(unit) + r"(?:\s|$)", text)
    return [float(x) for x in m]


@pytest.mark.parametrize("rig", ["leader", "follower"])
def test_table_mid_run_shows_what_tether_logged(demo, rig, tmp_path):
    out, _, rows = demo
    col, axis, unit = RIGS[rig]
    db = load(rig)
    _, targets, _ = replay(db, out / f"bus-{rig}.log")
    s0 = first_row_sync(db, rig, targets, rows)
    j = 6000  # in phase 2, adaptive λ: everything moving
    cut = tmp_path / "cut.log"
    cut.write_text("".join(cut_after_feedback(out / f"bus-{rig}.log", s0 + j - 1)))
    snap = tmp_path / "snap.json"
    table = monitor("--dbc", DBC[rig], "--log", cut, "--once", "--json", snap)
    data = json.loads(snap.read_text())
    print(table)
    assert data["rig"] == rig and data["unknown_frames"] == 0 and data["error_frames"] == 0
    for i in range(1, 7):
        line = axis_line(table, f"{axis}{i}")
        assert "Operational" in line and "Operation enabled" in line, line
        pos, target = number_before(line, unit)
        vel, = number_before(line, f"{unit}/s")
        cur, = number_before(line, "A")
        row, prev = rows[j], rows[j - 1]
        for shown, c, q in ((pos, f"{col}{i}_{unit}", "position"),
                            (vel, f"{col}{i}_{unit}_s", "velocity"),
                            (cur, f"{col}{i}_a", "current")):
            assert abs(shown - float(row[c])) <= TABLE[q] + PRINTED[q], (line, c, row[c])
        a = data["axes"][i - 1]
        assert a["node"] == i and a["faults"] == "-" and a["emcy_count"] == 0
        assert a["statusword"] & 0x6F == 0x27
        assert abs(a["position"] - float(row[f"{col}{i}_{unit}"])) <= PRINTED["position"] * 1.001
        assert abs(a["velocity"] - float(row[f"{col}{i}_{unit}_s"])) <= PRINTED["velocity"] * 1.001
        assert abs(a["current_a"] - float(row[f"{col}{i}_a"])) <= PRINTED["current"] * 1.001
        # The last targets on the bus are the previous row's (this row's go out next).
        half = abs(signal_of(db, f"{axis}{i}_target_position_{unit}")[1].scale) / 2
        assert abs(a["target"] - float(prev[f"{col}{i}_cmd_{unit}"])) <= half + PRINTED["position"]
        assert abs(target - a["target"]) <= TABLE["position"]


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # pyparsing, via matplotlib
@pytest.mark.parametrize("rig", ["leader", "follower"])
def test_bus_figures_agree_with_the_run_and_the_plot_is_drawn(demo, rig, tmp_path):
    out, metrics, _ = demo
    png, snap = tmp_path / f"monitor-{rig}.png", tmp_path / "snap.json"
    table = monitor("--dbc", DBC[rig], "--log", out / f"bus-{rig}.log", "--plot", png,
                    "--json", snap)
    data = json.loads(snap.read_text())
    bus = next(b for b in metrics["buses"] if b["rig"] == rig)
    budget = next(b for b in metrics["bus_budget"] if b["rig"] == rig)
    # Independent counts of the same frames: tether's worst-case bits (Rust) and ours.
    assert data["frames"] == bus["frames"]
    assert data["bits"]["worst_case"] == bus["nominal_bits"]
    assert 47 * data["frames"] < data["bits"]["exact"] < data["bits"]["worst_case"]
    # Steady state at the end of the run vs the configuration's budget (event-driven
    # frames at their expected rate): within 1.5 percentage points.
    assert abs(data["load"]["worst_case"] - budget["steady"]["load"]) < 0.015, (data["load"], budget)
    assert f"bus load at 1000 kbit/s over the last 1 s: " in table
    # A real figure: the size we draw, and mostly not blank.
    import matplotlib.image
    img = matplotlib.image.imread(png)
    assert img.shape[:2] == (1100, 1200)
    assert png.stat().st_size > 50_000
    assert (img[..., :3].mean(axis=2) < 0.9).mean() > 0.02, "ink on the page"


def test_emcy_faults_error_frames_and_unknown_ids_are_reported(demo, tmp_path):
    out, _, _ = demo
    lines = cut_after_feedback(out / "bus-leader.log", 3000)
    t = lines[-1].split()[0]
    extra = [
        f"{t} vcan0 083#118621464F4C4C57\n",  # EMCY node 3: 0x8611, register 0x21, FOLLW
        f"{t} vcan0 283#080200001186\n",  # TPDO2 node 3: statusword 0x0208 (Fault), 0x8611
        f"{t} vcan0 20000080#0000000000000000\n",  # a bus error frame (CAN_ERR_FLAG)
        f"{t} vcan0 123#00\n",  # nothing the DBC knows
    ]
    log = tmp_path / "faulty.log"
    log.write_text("".join(lines + extra))
    snap = tmp_path / "snap.json"
    table = monitor("--dbc", DBC["leader"], "--log", log, "--once", "--json", snap)
    print(table)
    data = json.loads(snap.read_text())
    assert (data["error_frames"], data["unknown_frames"]) == (1, 1)
    leg3 = data["axes"][2]
    assert leg3["state"] == "Fault" and leg3["emcy_count"] == 1
    assert leg3["faults"] == "FAULT Following error (0x8611)"
    assert leg3["last_emcy"]["text"] == "Following error (0x8611)"
    assert (leg3["last_emcy"]["register"], leg3["last_emcy"]["tag"]) == (0x21, "FOLLW")
    line = axis_line(table, "leg3")
    assert "Following error (0x8611) reg 0x21 FOLLW at" in line
    assert "error frames 1" in table
    assert all(a["faults"] == "-" for k, a in enumerate(data["axes"]) if k != 2)


def test_stuffing_and_crc_are_the_can_ones():
    import can
    # CRC-15/CAN check value over "123456789".
    bits = [(b >> (7 - k)) & 1 for b in b"123456789" for k in range(8)]
    assert busload._crc15(bits) == 0x059E
    # Five equal bits, then a complement that starts the next run.
    assert busload.stuff_count([0] * 5) == 1
    assert busload.stuff_count([0] * 9) == 1 and busload.stuff_count([0] * 10) == 2
    assert busload.stuff_count([0, 0, 0, 0, 0, 1, 1, 1, 1]) == 2  # the stuff bit joins the 1s
    sync = can.Message(arbitration_id=0x080, data=b"", is_extended_id=False)
    assert busload.worst_bits(sync) == 55  # docs/design.md §4
    full = can.Message(arbitration_id=0x181, data=bytes(8), is_extended_id=False)
    assert busload.worst_bits(full) == 135
    for m in (sync, full, can.Message(arbitration_id=0x7FF, data=b"\xff" * 8, is_extended_id=False),
              can.Message(arbitration_id=0x1ABCDEF, data=b"\x55" * 3, is_extended_id=True)):
        assert 47 + 8 * len(m.data) + (20 if m.is_extended_id else 0) <= busload.exact_bits(m) \
            <= busload.worst_bits(m), m


def test_realtime_paces_the_replay_and_a_terminal_gets_redraws(tmp_path):
    # 3 s of log time stamps: a paced replay takes at least that; one as fast as it can
    # takes start-up time only. The 1 s between the bounds absorbs start-up jitter on a
    # loaded machine (with 0.8 s and 0.1 s of slack this failed 2 runs in 10 at load 8).
    log = tmp_path / "short.log"
    log.write_text("".join(f"({0.1 * k:.6f}) vcan0 701#05\n" for k in range(31)))
    t0 = time.monotonic()
    monitor("--dbc", DBC["leader"], "--log", log, "--once")
    fast = time.monotonic() - t0
    t0 = time.monotonic()
    monitor("--dbc", DBC["leader"], "--log", log, "--once", "--realtime")
    paced = time.monotonic() - t0
    assert paced >= 3.0, (fast, paced)
    assert paced >= fast + 2.0, (fast, paced)

    master, slave = pty.openpty()
    env = dict(os.environ, PYTHONPATH=str(PACKAGE))
    p = subprocess.Popen([sys.executable, "-m", "tether_monitor", "--dbc", DBC["leader"],
                          "--log", log, "--realtime", "--refresh", "0.2"],
                         stdout=slave, stderr=subprocess.PIPE, env=env)
    os.close(slave)
    got = b""
    while True:
        ready, _, _ = select.select([master], [], [], 10)
        if not ready:
            break
        try:
            chunk = os.read(master, 65536)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        got += chunk
    assert p.wait(10) == 0, p.stderr.read()
    os.close(master)
    text = got.decode()
    assert text.count("\x1b[H\x1b[2J") >= 3, text  # redrawn in place, not appended
    assert text.rstrip().splitlines()[-7].startswith("axis")


def test_pip_installs_the_package_with_its_console_script(tmp_path):
    """`pip install ./tools/tether-monitor`, into a scratch folder (a copy of the source, so
    the build leaves nothing in the tree; pip fetches setuptools for the isolated build)."""
    src = tmp_path / "src"
    shutil.copytree(PACKAGE, src, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    target = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--quiet",
                        "--disable-pip-version-check", "--target", target, src],
                       capture_output=True, text=True, check=False, timeout=600)
    assert r.returncode == 0, r.stderr
    meta = next(target.glob("tether_monitor-*.dist-info"))
    assert "tether-monitor = tether_monitor.cli:main" in (meta / "entry_points.txt").read_text()
    requires = (meta / "METADATA").read_text()
    for dep in ("python-can", "cantools", "matplotlib"):
        assert f"Requires-Dist: {dep}" in requires
    log = tmp_path / "one.log"
    log.write_text("(0.000000) vcan0 701#05\n")
    env = dict(os.environ, PYTHONPATH=str(target))
    run = subprocess.run([target / "bin" / "tether-monitor", "--dbc", DBC["leader"], "--log", log,
                          "--once"], env=env, capture_output=True, text=True, check=False,
                         timeout=120)
    assert run.returncode == 0, run.stderr
    assert axis_line(run.stdout, "leg1").split()[2] == "Operational"
