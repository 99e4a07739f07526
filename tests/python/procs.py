"""Stopping the processes a test started, so that none outlives it: a `tether-sim` left
running on vcan0/vcan1 would answer as duplicate nodes in every later test of the session."""

import signal
import subprocess


def stop(p, sig=signal.SIGTERM, timeout=30):
    """Send `sig` and wait up to `timeout` s; a process still running then is killed.
    Returns its exit status (negative: the signal that ended it, -9 when it was killed)."""
    if p.poll() is None:
        p.send_signal(sig)
    try:
        return p.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        return p.wait()
