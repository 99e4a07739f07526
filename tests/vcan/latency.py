#!/usr/bin/env python3
"""Round-trip latency of a CAN frame on a (v)can interface, via raw AF_CAN sockets.

A responder process answers every frame with id REQ_ID by sending RSP_ID with the same
payload; the prober sends REQ_ID, waits for RSP_ID, and times the round trip. Two
separate sockets (and processes), so each leg goes through the kernel's CAN loopback.

Run it where vcan0 is up, e.g.:  tests/vcan/run.sh python3 tests/vcan/latency.py
Prints one summary line and exits non-zero when a reply is lost or wrong.
"""

import argparse
import os
import socket
import statistics
import struct
import sys
import time

REQ_ID = 0x7A0
RSP_ID = 0x7A1
CAN_FMT = "=IB3x8s"  # struct can_frame
CANFD_FMT = "=IBB2x64s"  # struct canfd_frame
CAN_RAW_FILTER = 1
CAN_RAW_FD_FRAMES = 5


def open_socket(iface: str, want_id: int, fd: bool) -> socket.socket:
    """A raw CAN socket on `iface` that receives only standard frames with id `want_id`."""
    sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    # can_filter {id, mask}: exact 11-bit id, not RTR, not extended.
    mask = socket.CAN_EFF_FLAG | socket.CAN_RTR_FLAG | socket.CAN_SFF_MASK
    sock.setsockopt(socket.SOL_CAN_RAW, CAN_RAW_FILTER, struct.pack("=II", want_id, mask))
    if fd:
        sock.setsockopt(socket.SOL_CAN_RAW, CAN_RAW_FD_FRAMES, 1)
    sock.bind((iface,))
    return sock


def pack(can_id: int, data: bytes, fd: bool) -> bytes:
    if fd:
        return struct.pack(CANFD_FMT, can_id, len(data), 0, data.ljust(64, b"\0"))
    return struct.pack(CAN_FMT, can_id, len(data), data.ljust(8, b"\0"))


def unpack(raw: bytes) -> tuple[int, bytes]:
    if len(raw) == struct.calcsize(CANFD_FMT):
        can_id, length, _flags, data = struct.unpack(CANFD_FMT, raw)
    else:
        can_id, length, data = struct.unpack(CAN_FMT, raw)
    return can_id, data[:length]


def responder(iface: str, fd: bool, count: int, ready_w: int) -> None:
    sock = open_socket(iface, REQ_ID, fd)
    sock.settimeout(30.0)
    os.write(ready_w, b"r")
    os.close(ready_w)
    frame_len = struct.calcsize(CANFD_FMT if fd else CAN_FMT)
    for _ in range(count):
        _id, data = unpack(sock.recv(frame_len))
        sock.send(pack(RSP_ID, data, fd))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iface", default="vcan0")
    ap.add_argument("--count", type=int, default=1000)
    ap.add_argument("--fd", action="store_true", help="64-byte CAN FD frames instead of 8-byte classic")
    ap.add_argument("--timeout-s", type=float, default=5.0, help="per round trip")
    args = ap.parse_args()
    if args.count < 1:
        ap.error("--count must be at least 1")

    ready_r, ready_w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(ready_r)
        try:
            responder(args.iface, args.fd, args.count + 1, ready_w)
            os._exit(0)
        except Exception as exc:  # report and let the parent see a failure
            print(f"latency.py responder: {exc}", file=sys.stderr)
            os._exit(1)
    os.close(ready_w)
    os.read(ready_r, 1)  # responder's socket is bound: no frame is lost to a race
    os.close(ready_r)

    sock = open_socket(args.iface, RSP_ID, args.fd)
    sock.settimeout(args.timeout_s)
    frame_len = struct.calcsize(CANFD_FMT if args.fd else CAN_FMT)
    size = 64 if args.fd else 8
    rtts_us = []
    bad = 0
    for i in range(args.count + 1):  # round 0 warms up and is not counted
        payload = struct.pack("=Q", i).ljust(size, b"\xa5")
        t0 = time.perf_counter_ns()
        sock.send(pack(REQ_ID, payload, args.fd))
        try:
            can_id, data = unpack(sock.recv(frame_len))
        except socket.timeout:
            print(f"latency.py: no reply to round trip {i} within {args.timeout_s}s", file=sys.stderr)
            os.kill(pid, 9)
            os.waitpid(pid, 0)
            return 1
        t1 = time.perf_counter_ns()
        if can_id != RSP_ID or data != payload:
            bad += 1
        elif i > 0:
            rtts_us.append((t1 - t0) / 1000.0)
    _, status = os.waitpid(pid, 0)

    rtts_us.sort()
    p99 = rtts_us[min(len(rtts_us) - 1, int(len(rtts_us) * 0.99))]
    kind = "fd64" if args.fd else "classic8"
    mode = os.environ.get("TETHER_VCAN_MODE", "?")
    print(
        f"latency.py: {args.iface} {kind} mode={mode} n={len(rtts_us)} "
        f"rtt_us median={statistics.median(rtts_us):.1f} p99={p99:.1f} "
        f"min={rtts_us[0]:.1f} max={rtts_us[-1]:.1f} bad={bad}"
    )
    return 0 if bad == 0 and status == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
