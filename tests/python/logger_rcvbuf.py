"""`python -m can.logger` with a larger socket receive buffer on udp_multicast: python-can's
bus takes the kernel's default (net.core.rmem_default, ~200 kB: some 600 of our datagrams),
which a burst fills while python waits for a CPU; the vcan suite gives candump 32 MiB for
the same reason (test_hil.py). Same arguments as can.logger; the buffer is set through the
bus's public fileno() right after python-can opened it (SO_RCVBUFFORCE as root, else
SO_RCVBUF up to net.core.rmem_max)."""

import os
import socket
import sys

import can.logger
from can.interfaces.udp_multicast import UdpMulticastBus

RCVBUF_BYTES = 32 << 20
SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)

_init = UdpMulticastBus.__init__


def _init_with_buffer(self, *args, **kwargs):
    _init(self, *args, **kwargs)
    s = socket.socket(fileno=os.dup(self.fileno()))
    try:
        try:
            s.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, RCVBUF_BYTES)
        except OSError:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
    finally:
        s.close()


UdpMulticastBus.__init__ = _init_with_buffer

if __name__ == "__main__":
    sys.argv[0] = "can.logger"
    can.logger.main()
