"""The plain-text table: a header with the bus figures, then one line per axis."""

COLUMNS = (
    ("axis", 7), ("node", 4), ("NMT", 15), ("CiA 402 state", 22), ("statusword", 10),
    ("position", 15), ("velocity", 17), ("current", 10), ("target", 15), ("faults", 24),
    ("EMCY", 4), ("last EMCY", 0),
)


def _value(v, unit, decimals):
    return "-" if v is None else f"{v:+.{decimals}f} {unit}".rstrip()


def _emcy(e):
    if e is None:
        return "-"
    return f"{e.text} reg 0x{e.register:02X} {e.tag} at {e.t:.3f} s"


def rows(mon):
    """The axis lines as lists of cells."""
    out = []
    for ax, st in zip(mon.rig.axes, mon.axes):
        u = ax.units
        target_unit = u.get("target", u.get("position", ""))
        out.append([
            ax.name, str(ax.node), st.nmt, st.state,
            "-" if st.statusword is None else f"0x{st.statusword:04X}",
            _value(st.position, u.get("position", ""), 6),
            _value(st.velocity, u.get("velocity", ""), 6),
            _value(st.current, "A", 4),
            _value(st.target, target_unit, 6),
            st.faults(), str(st.emcy_count), _emcy(st.last_emcy),
        ])
    return out


def _lost(mon):
    losses = getattr(mon, "losses", None)
    if losses is None:
        return ""
    if losses.count is None:
        return "; lost frames unknown (" + losses.why + ")"
    return f"; lost {losses.count} datagrams before they were read (kernel count)"


def render(mon, source):
    """The whole table as text."""
    exact, worst, fps = mon.load()
    mean = mon.mean_load()
    lines = [
        f"tether-monitor: rig {mon.rig.name}, {source}, t = {mon.elapsed():.3f} s",
        f"frames {mon.frames} ({mon.unknown} not in the DBC, {mon.decode_errors} undecodable"
        + (f", {mon.fd_frames} CAN FD counted as classic" if mon.fd_frames else "")
        + f"), error frames {mon.error_frames}" + _lost(mon),
        f"bus load at {mon.bitrate / 1000:g} kbit/s over the last {mon.window.window_s:g} s: "
        f"{100 * exact:.1f} % ({100 * worst:.1f} % with worst-case stuffing), {fps:.0f} frames/s; "
        f"peak {100 * mon.peak[0]:.1f} % ({100 * mon.peak[1]:.1f} %), "
        f"mean {100 * mean[0]:.1f} % ({100 * mean[1]:.1f} %)",
        "",
    ]
    cells = [[c for c, _ in COLUMNS]] + rows(mon)
    widths = [max(w, *(len(r[k]) for r in cells)) for k, (_, w) in enumerate(COLUMNS)]
    for r in cells:
        lines.append("  ".join(c.ljust(widths[k]) for k, c in enumerate(r)).rstrip())
    return "\n".join(lines) + "\n"


def snapshot(mon, source):
    """The table's content as plain data (for --json)."""
    exact, worst, fps = mon.load()
    mean = mon.mean_load()
    return {
        "rig": mon.rig.name,
        "source": source,
        "t_s": mon.elapsed(),
        "frames": mon.frames,
        "unknown_frames": mon.unknown,
        "undecodable_frames": mon.decode_errors,
        "error_frames": mon.error_frames,
        # None: a log, or a live bus whose losses cannot be known (`lost_frames_why`).
        "lost_frames": getattr(getattr(mon, "losses", None), "count", None),
        "lost_frames_why": getattr(getattr(mon, "losses", None), "why", "read from a log"),
        "bitrate_bit_s": mon.bitrate,
        "bits": {"exact": mon.bits_exact, "worst_case": mon.bits_worst},
        "load": {"window_s": mon.window.window_s, "exact": exact, "worst_case": worst,
                 "frames_per_s": fps, "peak_exact": mon.peak[0], "peak_worst_case": mon.peak[1],
                 "mean_exact": mean[0], "mean_worst_case": mean[1]},
        "axes": [
            {"axis": ax.name, "node": ax.node, "nmt": st.nmt, "state": st.state,
             "statusword": st.statusword, "position": st.position, "velocity": st.velocity,
             "current_a": st.current, "effort": st.effort, "target": st.target,
             "units": ax.units, "error_code": st.error_code, "faults": st.faults(),
             "emcy_count": st.emcy_count, "heartbeats": st.heartbeats, "pdos": st.pdos,
             "states_seen": st.states_seen,
             "last_emcy": None if st.last_emcy is None else vars(st.last_emcy)}
            for ax, st in zip(mon.rig.axes, mon.axes)
        ],
    }
