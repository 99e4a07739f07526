"""The real-time HIL's timing as a benchmark (issue 16), not a test: what tools/bench/
hil-realtime.sh prints. Per condition (quiet, then two busy-loop processes beside it):

- the real-time run (tests/python/hil_realtime.py: tether-sim --mode real-time and tether
  run on 2 ms deadlines, both under SCHED_FIFO unless BENCH_FIFO=0, in a network namespace
  of its own): host turnaround (last TPDO in -> RPDOs out, less the wait for the deadline)
  p50/p99/max, SYNC jitter p99, feedback latency p99 (SYNC out -> last TPDO in: the
  simulator's answer), tether-sim's own lag (max, mean: it keeps no percentiles), deadline
  misses and skipped periods, and the worst axis' tracking gap to the lock-step demo;
- the lock-step run across processes (config/udp-multicast.toml): wall time of `tether run`
  and the speed, simulated over wall time.

BENCH_RUNS (default 1) runs of each. Needs root (namespaces, chrt) and the release binaries
(TETHER_BIN_DIR or target/release).
"""

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "python"))

import hil_realtime as h  # noqa: E402
import netns  # noqa: E402
from procs import stop  # noqa: E402


def lockstep_run(tmp):
    tmp.mkdir(parents=True, exist_ok=True)
    out = tmp / "lockstep"
    with netns.inside():
        sim_log = tmp / "sim-lockstep.txt"
        sim = h.start([h.binary("tether-sim"),
                       "--leader-bus", f"udp-multicast:{h.GROUP}:{h.PORTS['leader']}",
                       "--follower-bus", f"udp-multicast:{h.GROUP}:{h.PORTS['follower']}",
                       "--mode", "lock-step"], sim_log)
        try:
            h.wait_for(sim_log, "ready", sim, n=2)
            t0 = time.monotonic()
            r = subprocess.run([h.binary("tether"), "run", "--config",
                                ROOT / "config" / "udp-multicast.toml", "--out", out,
                                "--quiet"], capture_output=True, text=True, timeout=1800)
            wall = time.monotonic() - t0
        finally:
            stop(sim)
    if r.returncode != 0:
        raise SystemExit(f"lock-step run failed: {r.stderr[-2000:]}")
    cycles = h.timing(out)["leader"]["cycles"]
    simulated = cycles * 0.002
    own = [line for line in r.stdout.splitlines() if line.startswith("timing")]
    return wall, simulated, own


def fig(t, key, q):
    return t[key][q]


def realtime_once(tmp, ref):
    rt = h.realtime_run(tmp, record=False, fifo=os.environ.get("BENCH_FIFO", "1") != "0",
                        slice_ms=0.1)
    if rt["run"].returncode != 0:
        return {"failed": rt["run"].stderr[-1500:]}
    t = h.timing(rt["out"])
    got, want = h.tracking(rt["out"] / "metrics.json"), h.tracking(ref)
    gap = max(abs(g - w) for d in got for g, w in zip(got[d], want[d]))
    res = {"wall_s": rt["wall_s"], "lag": h.sim_lag(rt["sim_log"]), "gap_pp": gap,
           "worst": max(max(v) for v in got.values()), "chrt": " ".join(rt["chrt"])}
    for rig in ("leader", "follower"):
        x = t[rig]
        res[rig] = {
            "cycles": x["cycles"], "misses": x["deadline_misses"],
            "skipped": x["skipped_cycles"],
            "turnaround": (fig(x, "turnaround", "p50_us"), fig(x, "turnaround", "p99_us"),
                           fig(x, "turnaround", "max_us")),
            "jitter_p99": fig(x, "period_jitter", "p99_us"),
            "jitter_p50": fig(x, "period_jitter", "p50_us"),
            "latency_p99": fig(x, "feedback_latency", "p99_us"),
        }
    return res


def show(label, res):
    if "failed" in res:
        print(f"{label}: real-time run FAILED: {res['failed']}")
        return
    print(f"{label}: real time, {res['chrt'] or 'normal scheduling'}, {res['wall_s']:.1f} s "
          f"wall; worst axis {res['worst']:.2f} % of peak, {res['gap_pp']:.2f} pp off lock-step")
    for rig in ("leader", "follower"):
        r = res[rig]
        ta = r["turnaround"]
        lag = res["lag"].get(rig, (float("nan"), float("nan")))
        print(f"  {rig:>8}: turnaround p50 {ta[0]:.0f} µs, p99 {ta[1]:.0f} µs, max {ta[2]:.0f} µs; "
              f"SYNC jitter p50 {r['jitter_p50']:.0f} µs, p99 {r['jitter_p99']:.0f} µs; "
              f"feedback latency p99 {r['latency_p99']:.0f} µs; simulator lag max "
              f"{lag[0]:.2f} ms, mean {lag[1]:.3f} ms; deadline misses {r['misses']} of "
              f"{r['cycles']} ({100 * r['misses'] / max(1, r['cycles']):.2f} %), skipped "
              f"periods {r['skipped']}")


def condition(label, runs, tmp, ref):
    for k in range(runs):
        show(f"{label} #{k + 1}", realtime_once(tmp / f"{label}-{k}", ref))
    for k in range(runs):
        wall, simulated, own = lockstep_run(tmp / f"{label}-ls-{k}")
        print(f"{label} #{k + 1}: lock-step across processes: {simulated:.1f} s simulated in "
              f"{wall:.2f} s wall = {simulated / wall:.1f}x real time (tether run's own: "
              + "; ".join(line.split(";")[-1].strip() for line in own) + ")")


def main():
    # SIGTERM too ends in the `finally` that stops the busy loops.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    runs = int(os.environ.get("BENCH_RUNS", "1"))
    tmp = Path(tempfile.mkdtemp(prefix="hil-realtime-bench-"))
    ref = tmp / "demo"
    r = subprocess.run([h.binary("tether"), "demo", "--quiet", "--out", ref],
                       capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(r.stderr)
    ref = ref / "metrics.json"
    print(f"hil-realtime bench: {runs} run(s) per condition, load {os.getloadavg()[0]:.2f}, "
          f"outputs in {tmp}")
    condition("quiet", runs, tmp, ref)
    busy = [subprocess.Popen(["sh", "-c", "while :; do :; done"]) for _ in range(2)]
    try:
        time.sleep(0.5)
        condition("two busy loops", runs, tmp, ref)
    finally:
        for p in busy:
            p.kill()
            p.wait()


if __name__ == "__main__":
    main()
