"""Where frames come from: a candump log (as fast as possible, or at the pace of its
timestamps) or a live python-can bus, and what the bus lost on the way ([`Losses`])."""

import os
import signal
import socket
import time
from pathlib import Path

import can

SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)  # <asm-generic/socket.h>
RCVBUF_BYTES = 8 << 20


class Losses:
    """Frames lost before this process read them, where that can be known.

    python-can counts nothing a socket drops. On udp_multicast the kernel does: a full
    receive buffer drops datagrams and adds them to the socket's `drops` in
    /proc/self/net/udp (and udp6), which is read here by the socket's inode
    (`bus.fileno()`). What a LAN loses on the way is counted nowhere. Other interfaces:
    `count` stays None, with `why`.
    """

    def __init__(self):
        self.count = None
        self.why = "python-can does not count the frames its socket drops on this interface"
        self._inode = None

    def attach(self, bus, interface):
        if interface != "udp_multicast":
            return
        try:
            fd = bus.fileno()
            self._inode = os.fstat(fd).st_ino
            _raise_rcvbuf(fd)
        except (OSError, AttributeError, NotImplementedError) as e:
            self.why = f"the bus's socket cannot be found ({e})"
            return
        self.count = 0
        self.why = "datagrams the kernel dropped (receive buffer full), /proc/self/net/udp"
        self.update()

    def update(self):
        if self._inode is None:
            return
        for table in ("/proc/self/net/udp", "/proc/self/net/udp6"):
            try:
                lines = Path(table).read_text().splitlines()[1:]
            except OSError:
                continue
            for line in lines:
                f = line.split()
                if len(f) >= 13 and f[9] == str(self._inode):
                    self.count = int(f[-1])
                    return


def _raise_rcvbuf(fd):
    """A larger receive buffer, so that fewer datagrams are lost while python waits for a
    CPU: as root past net.core.rmem_max (SO_RCVBUFFORCE), else up to it."""
    s = socket.socket(fileno=os.dup(fd))
    try:
        try:
            s.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, RCVBUF_BYTES)
        except OSError:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
    finally:
        s.close()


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


def from_bus(interface, channel, duration_s=None, bitrate=None, announce=None, port=None,
             losses=None):
    """Messages from a live bus until `duration_s` of wall clock (forever if None);
    yields None every 0.1 s of silence so the caller can refresh its display. `announce` is
    called once the bus is open. `port`: the UDP port of a udp_multicast bus. `losses`, a
    [`Losses`], is attached to the bus and kept up to date."""
    kwargs = {"interface": interface, "channel": channel}
    if bitrate and interface not in ("socketcan", "virtual", "udp_multicast"):
        kwargs["bitrate"] = int(bitrate)  # SocketCAN's bitrate is set with `ip link`
    if port is not None:
        kwargs["port"] = port
    end = None if duration_s is None else time.monotonic() + duration_s
    with can.Bus(**kwargs) as bus:
        if losses is not None:
            losses.attach(bus, interface)
        if announce:
            announce()
        seen = 0
        # Ctrl-C as a flag, looked at between receives: a KeyboardInterrupt inside recv
        # could come after the datagram left the socket and lose it uncounted.
        interrupted = []
        try:
            previous = signal.signal(signal.SIGINT, lambda *_: interrupted.append(True))
        except ValueError:  # not the main thread: Ctrl-C stays an exception
            previous = None
        try:
            while (end is None or time.monotonic() < end) and not interrupted:
                try:
                    msg = bus.recv(timeout=0.1)
                except KeyboardInterrupt:
                    break
                seen += 1
                if losses is not None and (msg is None or seen % 1000 == 0):
                    losses.update()
                try:
                    yield msg
                except KeyboardInterrupt:  # thrown in by the caller: Ctrl-C while it worked
                    break
            # Ctrl-C or the end of --duration: what the socket already holds was on the
            # bus, neither lost nor read yet; read it.
            while (msg := bus.recv(timeout=0)) is not None:
                yield msg
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)
            if losses is not None:
                losses.update()
