"""`tether-monitor`: the command line.

    tether-monitor --rig leader --interface socketcan --channel vcan0
    tether-monitor --rig follower -i udp_multicast --channel 239.74.163.2 --port 43114
    tether-monitor --dbc docs/dbc/leader.dbc --log out/demo/bus-leader.log --plot leader.png

On a terminal the table is redrawn in place every --refresh seconds; with --once, or when
standard output is not a terminal, it is printed once at the end (end of the log, the end
of --duration, or Ctrl-C). Exit status: 0, or 2 for bad arguments / unreadable inputs.
"""

import argparse
import json
import sys
import time

from . import __version__
from .monitor import Monitor
from .rig import find_dbc, load_rig
from .sources import Losses, from_bus, from_log
from .table import render, snapshot

CLEAR = "\x1b[H\x1b[2J"


def parser():
    p = argparse.ArgumentParser(
        prog="tether-monitor",
        description="Per-axis table of a Tether rig bus (CiA 402 state, position, velocity, "
                    "current, faults, last EMCY), bus load and error frames, decoded with "
                    "the rig's DBC.")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--dbc", help="the rig's DBC (docs/dbc/leader.dbc, ...)")
    which.add_argument("--rig", help="find docs/dbc/RIG.dbc in this folder or above")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--log", help="a candump-format log (candump -l, python -m can.logger "
                                   "-f x.log, tether demo's bus-*.log)")
    src.add_argument("--channel", help="a live bus channel (vcan0, can0)")
    p.add_argument("--interface", "-i", default="socketcan",
                   help="python-can interface for --channel (default socketcan; "
                        "udp_multicast with a multicast group as --channel)")
    p.add_argument("--port", type=int,
                   help="UDP port of -i udp_multicast (python-can's default 43113)")
    p.add_argument("--bitrate", type=float,
                   help="bit/s for the bus load (default: the DBC's Baudrate, else 1000000)")
    p.add_argument("--window", type=float, default=1.0, help="bus-load window, s (default 1)")
    p.add_argument("--realtime", action="store_true",
                   help="replay --log at the pace of its timestamps (default: as fast as possible)")
    p.add_argument("--speed", type=float, default=1.0, help="--realtime speed factor")
    p.add_argument("--duration", type=float, help="stop a live view after this many seconds")
    p.add_argument("--once", action="store_true", help="print the table once, at the end")
    p.add_argument("--refresh", type=float, default=0.5, help="terminal refresh period, s")
    p.add_argument("--plot", metavar="PNG", help="draw the axes and the bus load over time")
    p.add_argument("--json", metavar="FILE", help="write the final table as JSON")
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    try:
        dbc = args.dbc or find_dbc(args.rig)
        rig = load_rig(dbc)
    except (OSError, ValueError) as e:
        print(f"tether-monitor: {e}", file=sys.stderr)
        return 2
    mon = Monitor(rig, bitrate=args.bitrate, window_s=args.window, keep_series=bool(args.plot))
    losses = None
    if args.log:
        source = f"log {args.log}"
        frames = from_log(args.log, realtime=args.realtime, speed=args.speed)
    else:
        source = f"{args.interface} {args.channel}"
        if args.port is not None:
            source += f" port {args.port}"
        losses = Losses()
        mon.losses = losses
        frames = from_bus(args.interface, args.channel, args.duration, args.bitrate,
                          port=args.port, losses=losses,
                          announce=lambda: print(f"tether-monitor: listening on {source} "
                                                 "(Ctrl-C to stop)", file=sys.stderr, flush=True))
    live = sys.stdout.isatty() and not args.once
    next_draw = time.monotonic()
    try:
        for msg in frames:
            if msg is not None:
                mon.feed(msg)
            if live and time.monotonic() >= next_draw:
                sys.stdout.write(CLEAR + render(mon, source))
                sys.stdout.flush()
                next_draw = time.monotonic() + args.refresh
    except KeyboardInterrupt:
        if losses is not None:
            # A live bus: read what its socket already holds (neither lost nor read yet),
            # so that read + lost is all the bus carried while it listened.
            try:
                msg = frames.throw(KeyboardInterrupt)
                while True:
                    if msg is not None:
                        mon.feed(msg)
                    msg = next(frames)
            except (StopIteration, KeyboardInterrupt):
                pass
    except (OSError, ValueError) as e:  # an unreadable log line, a bus that will not open
        print(f"tether-monitor: {source}: {e}", file=sys.stderr)
        return 2
    finally:
        if hasattr(frames, "close"):
            frames.close()  # the bus closes, and the loss count is read a last time
    sys.stdout.write((CLEAR if live else "") + render(mon, source))
    if args.plot:
        from .plot import draw  # matplotlib only when asked for

        draw(mon, args.plot, f"{rig.name}: {source}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(snapshot(mon, source), f, indent=1)
    return 0
