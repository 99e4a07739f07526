"""Where frames come from: a candump log (as fast as possible, or at the pace of its
timestamps) or a live python-can bus."""

import time

import can


def from_log(path, realtime=False, speed=1.0):
    """Messages of a candump-format log (python-can's log reader picks it by extension)."""
    start_wall, start_log = None, None
    for msg in can.LogReader(str(path)):
        if realtime:
            if start_wall is None:
                start_wall, start_log = time.monotonic(), msg.timestamp
            wait = (msg.timestamp - start_log) / speed - (time.monotonic() - start_wall)
            if wait > 0:
                time.sleep(wait)
        yield msg


def from_bus(interface, channel, duration_s=None, bitrate=None, announce=None, port=None):
    """Messages from a live bus until `duration_s` of wall clock (forever if None);
    yields None every 0.1 s of silence so the caller can refresh its display. `announce` is
    called once the bus is open. `port`: the UDP port of a udp_multicast bus."""
    kwargs = {"interface": interface, "channel": channel}
    if bitrate and interface not in ("socketcan", "virtual", "udp_multicast"):
        kwargs["bitrate"] = int(bitrate)  # SocketCAN's bitrate is set with `ip link`
    if port is not None:
        kwargs["port"] = port
    end = None if duration_s is None else time.monotonic() + duration_s
    with can.Bus(**kwargs) as bus:
        if announce:
            announce()
        while end is None or time.monotonic() < end:
            yield bus.recv(timeout=0.1)
