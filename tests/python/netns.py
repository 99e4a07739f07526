"""Network namespaces for the tests that use the UDP multicast bus: its traffic must stay
on this machine, so every such test makes a namespace of its own, whose only interface is
its own loopback with multicast on and a route for 224.0.0.0/4, and never touches the
machine's interfaces.

Two ways in:

- ``wrap(cmd)`` / ``run(cmd)``: one command in a fresh namespace (``unshare --net``);
- ``inside()``: a context manager that makes a namespace and moves the calling thread into
  it (``setns``); sockets opened and processes started in it (python-can buses, tether-sim,
  tether) all share that one namespace, which disappears when the block ends.

Needs root (``unshare``, ``setns``) and iproute2; ``reason_unavailable()`` says why not
otherwise, and ``require()`` skips the test with that reason.
"""

import contextlib
import ctypes
import os
import shutil
import signal
import subprocess
import time

import pytest

CLONE_NEWNET = 0x40000000

# Inside the namespace: loopback up, multicast on it, IPv4 multicast routed over it.
SETUP = [
    ["ip", "link", "set", "lo", "up"],
    ["ip", "link", "set", "lo", "multicast", "on"],
    ["ip", "route", "add", "224.0.0.0/4", "dev", "lo"],
]
# Linux loopback does not deliver IPv6 multicast; a veth pair whose both ends are inside
# the namespace does (its ff00::/8 routes come with the links). No duplicate address
# detection: its link-local addresses are usable at once.
SETUP_IPV6 = [
    ["sh", "-c", "echo 0 > /proc/sys/net/ipv6/conf/default/accept_dad"],
    ["ip", "link", "add", "mc0", "type", "veth", "peer", "name", "mc1"],
    ["ip", "link", "set", "mc0", "up"],
    ["ip", "link", "set", "mc1", "up"],
]


def reason_unavailable():
    """Why a namespace cannot be made here, or None."""
    if os.geteuid() != 0:
        return "needs root to create a network namespace (unshare --net, setns); run as root, as CI does"
    for tool in ("unshare", "ip"):
        if shutil.which(tool) is None:
            return f"needs `{tool}` (util-linux / iproute2) to create a network namespace"
    return None


def require():
    """Skip the calling test, saying why, unless namespaces can be made."""
    reason = reason_unavailable()
    if reason:
        pytest.skip(reason)


def _script(ipv6, setup):
    steps = (SETUP if setup is None else setup) + (SETUP_IPV6 if ipv6 else [])
    return " && ".join(" ".join(s) for s in steps) or "true"


def wrap(cmd, ipv6=False, setup=None):
    """`cmd` (a list) as a command line that runs it in a fresh namespace, set up by
    `setup` (a list of commands; default SETUP: multicast on loopback)."""
    return ["unshare", "--net", "--", "sh", "-c", _script(ipv6, setup) + ' && exec "$@"',
            "netns", *[str(c) for c in cmd]]


def run(cmd, ipv6=False, setup=None, **kw):
    """subprocess.run of `cmd` in a fresh namespace (see `wrap`)."""
    return subprocess.run(wrap(cmd, ipv6, setup), **kw)


_libc = ctypes.CDLL(None, use_errno=True)


def _setns(fd):
    if _libc.setns(fd, CLONE_NEWNET) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"setns: {os.strerror(err)}")


@contextlib.contextmanager
def inside(ipv6=False):
    """Moves this thread into a fresh namespace for the block (see the module doc). Yields
    the namespace's path under /proc. Processes started in the block must be stopped in it:
    they would keep the namespace alive."""
    require()
    # A process that only holds the namespace: it ends with the block.
    holder = subprocess.Popen(["unshare", "--net", "--", "sleep", "infinity"],
                              stdin=subprocess.DEVNULL)
    home = os.open("/proc/self/ns/net", os.O_RDONLY)
    ns_fd = None
    try:
        # unshare execs sleep once the namespace is made: wait for that.
        ns = f"/proc/{holder.pid}/ns/net"
        deadline = time.monotonic() + 10
        while os.readlink(ns) == os.readlink("/proc/self/ns/net"):
            assert holder.poll() is None, "unshare --net failed"
            assert time.monotonic() < deadline, "unshare --net did not make a namespace"
            time.sleep(0.01)
        ns_fd = os.open(ns, os.O_RDONLY)
        _setns(ns_fd)
        try:
            for step in SETUP + (SETUP_IPV6 if ipv6 else []):
                subprocess.run(step, check=True, capture_output=True, text=True)
            if ipv6:
                _wait_ipv6_routes()
            yield ns
        finally:
            _setns(home)
    finally:
        if ns_fd is not None:
            os.close(ns_fd)
        os.close(home)
        holder.send_signal(signal.SIGKILL)
        holder.wait()


def _wait_ipv6_routes(limit_s=10):
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        routes = subprocess.run(["ip", "-6", "route", "show", "table", "local"],
                                capture_output=True, text=True).stdout
        addrs = subprocess.run(["ip", "-6", "addr", "show", "dev", "mc0"],
                               capture_output=True, text=True).stdout
        if "ff00::/8 dev mc0" in routes and "inet6" in addrs and "tentative" not in addrs:
            return
        time.sleep(0.05)
    raise AssertionError("the veth pair got no usable IPv6 address and multicast route")
