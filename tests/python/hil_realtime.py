"""The real-time hardware-in-the-loop run over UDP multicast (issue 16), shared by its test
(test_udp_multicast.py) and the timing benchmark (tools/bench/hil-realtime.sh): `tether-sim
--mode real-time` with both rigs and `tether run` on wall-clock deadlines (2 ms SYNC, the
paper's run, config/hil-realtime-udp-multicast.toml), separate processes, with `python -m
can.logger` recording both buses, all inside a network namespace made here (netns.py:
loopback only).

Real time needs the CPU when the deadline comes: the simulator and the host run under
SCHED_FIFO (`chrt -f`, root) when they can, as a real-time HIL rig would; without it a
shared 2-core machine misses deadlines whenever another process wants a core (measured:
docs/design.md §5).

Every lost datagram is counted, by whoever lost it: the host's bus (its kernel drop count,
SO_RXQ_OVFL, logged as "datagrams lost"), and every other socket in the namespace (the
simulator's, the recorders'): the kernel's per-socket `drops` of /proc/net/udp, read while
the processes still hold their sockets. python-can itself cannot count its losses: its
udp_multicast bus asks the kernel for exactly one control message (the time stamp) and
raises on any other, so the drop count cannot come with its datagrams.
"""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import netns
from procs import stop

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config" / "hil-realtime-udp-multicast.toml"
GROUP = "239.74.163.2"
PORTS = {"leader": 43113, "follower": 43114}
# The host above the simulator (its deadlines are the run's; the simulator's lag is measured
# and tolerated), both above the recorders, the recorders above everything else. At one
# priority the host's thread waited up to 5 ms for a core the simulator's threads held
# (SCHED_FIFO does not preempt its equals); a python-can logger at normal priority lost
# ~2 % of the datagrams (its socket's buffer filled while it waited for a CPU).
HOST_PRIORITY = 30
FIFO_PRIORITY = 20
RECORDER_PRIORITY = 10


def chrt_prefix(priority=FIFO_PRIORITY):
    """`chrt -f N` when this process may use SCHED_FIFO (root and chrt), else nothing."""
    if os.geteuid() == 0 and shutil.which("chrt"):
        probe = subprocess.run(["chrt", "-f", str(priority), "true"], capture_output=True)
        if probe.returncode == 0:
            return ["chrt", "-f", str(priority)]
    return []


def socket_inodes(pid):
    """Inodes of the sockets process `pid` holds."""
    found = set()
    fd_dir = Path(f"/proc/{pid}/fd")
    try:
        for fd in fd_dir.iterdir():
            try:
                m = re.fullmatch(r"socket:\[(\d+)\]", os.readlink(fd))
            except OSError:
                continue
            if m:
                found.add(int(m.group(1)))
    except OSError:
        pass
    return found


def udp_sockets():
    """{inode: (local port, drops)} of this namespace's UDP sockets (/proc/net/udp)."""
    out = {}
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        f = line.split()
        if len(f) >= 13:
            port = int(f[1].split(":")[1], 16)
            out[int(f[9])] = (port, int(f[-1]))
    return out


class DropWatch:
    """The kernel's drop counts of every UDP socket of some processes, kept up to date by
    `poll()` (a socket's count disappears with it)."""

    def __init__(self):
        self.procs = {}
        self.drops = {}  # (name, inode) -> (port, drops)
        self.timeline = []  # (monotonic s, name, drops) when a count changed

    def add(self, name, proc):
        self.procs[name] = proc

    def poll(self):
        table = udp_sockets()
        for name, p in self.procs.items():
            for inode in socket_inodes(p.pid):
                if inode in table:
                    before = self.drops.get((name, inode), (0, 0))[1]
                    if table[inode][1] != before:
                        self.timeline.append((time.monotonic(), name, table[inode][1]))
                    self.drops[(name, inode)] = table[inode]

    def by_process(self):
        total = {}
        for (name, _), (_, d) in self.drops.items():
            total[name] = total.get(name, 0) + d
        return total


LOST = re.compile(r"receive buffer overflowed: datagrams lost.*?lost=(\d+)")


def host_counted_losses(stderr):
    """The datagrams the host's buses said they lost (the kernel's SO_RXQ_OVFL count)."""
    return sum(int(m.group(1)) for m in LOST.finditer(stderr))


def binary(name):
    d = Path(os.environ.get("TETHER_BIN_DIR") or ROOT / "target" / "release")
    return d / name


def start(cmd, path, **kw):
    with open(path, "w") as f:
        return subprocess.Popen([str(c) for c in cmd], stdout=f, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, **kw)


def wait_for(path, text, proc, n=1, limit_s=60):
    deadline = time.monotonic() + limit_s
    while path.read_text().count(text) < n:
        assert proc.poll() is None, path.read_text()
        assert time.monotonic() < deadline, f"no {text!r} in {path}: {path.read_text()}"
        time.sleep(0.05)


def realtime_run(tmp, record=True, fifo=True, extra_run_args=(), slice_ms=None,
                 host_priority=None, config=CONFIG):
    """The run, inside a namespace of its own. Returns a dict: out (the run's folder),
    recordings {rig: path}, run (CompletedProcess-like: returncode, stdout, stderr), sim_code,
    sim_log (text), drops {process: kernel-counted drops}, wall_s, chrt (the prefix used)."""
    tmp = Path(tmp)
    tmp.mkdir(parents=True, exist_ok=True)
    out = tmp / "out"
    prefix = chrt_prefix() if fifo else []
    host_prefix = chrt_prefix(host_priority or HOST_PRIORITY) if fifo else []
    rec_prefix = chrt_prefix(RECORDER_PRIORITY) if fifo else []
    recordings = {rig: tmp / f"rec-{rig}.log" for rig in PORTS}
    watch = DropWatch()
    procs = {}
    with netns.inside():
        try:
            if record:
                for rig, port in PORTS.items():
                    log = tmp / f"logger-{rig}.txt"
                    procs[f"logger-{rig}"] = start(
                        [*rec_prefix, sys.executable, Path(__file__).with_name("logger_rcvbuf.py"), "-i", "udp_multicast", "-c",
                         GROUP, "--bus-kwargs", f"port={port}", "-f", recordings[rig]], log)
                for rig in PORTS:
                    wait_for(tmp / f"logger-{rig}.txt", "Connected to", procs[f"logger-{rig}"])
            sim_log = tmp / "sim.txt"
            procs["sim"] = start([*prefix, binary("tether-sim"),
                                  "--leader-bus", f"udp-multicast:{GROUP}:{PORTS['leader']}",
                                  "--follower-bus", f"udp-multicast:{GROUP}:{PORTS['follower']}",
                                  "--mode", "real-time",
                                  *(["--slice-ms", str(slice_ms)] if slice_ms else [])], sim_log)
            wait_for(sim_log, "ready", procs["sim"], n=2)
            for name, p in procs.items():
                watch.add(name, p)
            run_out, run_err = tmp / "run.out", tmp / "run.err"
            t0 = time.monotonic()
            with open(run_out, "w") as o, open(run_err, "w") as e:
                host = subprocess.Popen([*host_prefix, binary("tether"), "run", "--config", config,
                                         "--out", out, "--quiet", *extra_run_args],
                                        stdout=o, stderr=e, stdin=subprocess.DEVNULL)
                watch.add("host", host)
                deadline = t0 + 600
                while host.poll() is None:
                    watch.poll()
                    if time.monotonic() > deadline:
                        stop(host)
                        raise AssertionError("tether run took over 600 s")
                    time.sleep(0.25)
            wall_s = time.monotonic() - t0
            time.sleep(0.5)  # the recorders write what their sockets still hold
            watch.poll()
        finally:
            sim_code = stop(procs["sim"]) if "sim" in procs else None
            for name, p in procs.items():
                if name.startswith("logger"):
                    stop(p, signal.SIGINT)  # can.logger writes its file on Ctrl-C
    run = subprocess.CompletedProcess(host.args, host.returncode, run_out.read_text(),
                                      run_err.read_text())
    return {"out": out, "recordings": recordings, "run": run, "sim_code": sim_code,
            "sim_log": (tmp / "sim.txt").read_text(), "drops": watch.by_process(),
            "wall_s": wall_s, "chrt": host_prefix,
            "drop_times": [(round(t - t0, 2), n, d) for t, n, d in watch.timeline]}


def timing(out):
    return dict(json.loads((Path(out) / "timing.json").read_text()))


def tracking(metrics_path):
    """{damping: [rms % of peak per axis]} of a metrics.json."""
    runs = json.loads(Path(metrics_path).read_text())["experiment"]["runs"]
    return {r["damping"]: [a["rms_error_percent_of_peak"] for a in r["tracking"]["axes"]]
            for r in runs}


SIM_LAG = re.compile(r"tether-sim: (\w+) summary: .*?lag max ([\d.]+) ms, mean ([\d.]+) ms")


def sim_lag(sim_log):
    """{rig: (max ms, mean ms)} from tether-sim's summary lines."""
    return {m.group(1): (float(m.group(2)), float(m.group(3)))
            for m in SIM_LAG.finditer(sim_log)}


# Ids the host sends (NMT, SYNC, RPDO1-4, SDO requests, its heartbeat); the rest is the
# drives'.
def host_sent(can_id):
    return (can_id in (0x000, 0x080, 0x77F)
            or any(lo <= can_id <= lo + 0x7F for lo in (0x200, 0x300, 0x400, 0x500, 0x600))
            and not (can_id & 0x7F == 0))


def frames_of(path):
    """(id, data) of each frame of a candump -L / -l log, in order."""
    import can
    return [(m.arbitration_id, bytes(m.data)) for m in can.LogReader(path)]


def subsequence_gaps(whole, part):
    """How many items of `whole` `part` lacks, if `part` is a subsequence of `whole` (greedy
    embedding; `part` only ever loses items), else None."""
    i = 0
    for x in part:
        while i < len(whole) and whole[i] != x:
            i += 1
        if i == len(whole):
            return None
        i += 1
    return len(whole) - len(part)


def reconcile(host_log, recording):
    """Compare the host's own log of a bus (every frame it sent and received) with a
    recorder's: (recorder lost of the host's frames, recorder lost of the drives' frames
    the host received, drives' frames the host lacks within its window)."""
    ours = frames_of(host_log)
    theirs = frames_of(recording)
    ours_tx = [f for f in ours if host_sent(f[0])]
    theirs_tx = [f for f in theirs if host_sent(f[0])]
    ours_rx = [f for f in ours if not host_sent(f[0])]
    theirs_rx = [f for f in theirs if not host_sent(f[0])]
    lost_tx = subsequence_gaps(ours_tx, theirs_tx)
    # The drives' frames: both sides may lose some, and the recorder also heard what went by
    # before the host opened the bus and after it closed it. Align on the first and last
    # 20 frames the host received, then walk both with resynchronisation.
    host_missed = rec_missed = 0
    i = j = 0
    head = ours_rx[:20]
    for s in range(len(theirs_rx) - 20):
        if theirs_rx[s:s + 20] == head:
            j = s
            break
    while i < len(ours_rx) and j < len(theirs_rx):
        if ours_rx[i] == theirs_rx[j]:
            i += 1
            j += 1
            continue
        # One side lost frames: the nearest resynchronisation of 3 equal frames.
        best = None
        for d in range(1, 400):
            if ours_rx[i:i + 3] == theirs_rx[j + d:j + d + 3]:
                best = ("host", d)
                break
            if theirs_rx[j:j + 3] == ours_rx[i + d:i + d + 3]:
                best = ("rec", d)
                break
        if best is None:
            break
        if best[0] == "host":
            host_missed += best[1]
            j += best[1]
        else:
            rec_missed += best[1]
            i += best[1]
    rec_missed += len(ours_rx) - i
    return lost_tx, rec_missed, host_missed
