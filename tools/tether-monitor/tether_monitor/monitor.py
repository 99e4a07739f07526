"""What the monitor knows after the frames it was fed: per axis the last decoded values,
CiA 402 state, NMT state, faults and the last EMCY; for the bus the frame counts, error
frames and load; optionally the time series `--plot` draws."""

from dataclasses import dataclass, field

from . import busload

FAULT_STATES = ("Fault", "Fault reaction active")


@dataclass
class Emcy:
    """One emergency message."""

    t: float
    code: int
    text: str
    register: int
    tag: str


@dataclass
class AxisState:
    """The latest of everything one drive said (and the host told it)."""

    nmt: str = "-"
    state: str = "-"
    statusword: int = None
    position: float = None
    velocity: float = None
    current: float = None
    effort: float = None
    target: float = None
    error_code: int = 0
    error_text: str = ""
    emcy_count: int = 0
    last_emcy: Emcy = None
    heartbeats: int = 0
    pdos: int = 0
    last_heard: float = None
    states_seen: list = field(default_factory=list)  # CiA 402 states, in order of first sight

    def faults(self):
        """What is wrong now, or '-'."""
        if self.state in FAULT_STATES:
            return f"FAULT {self.error_text or hex(self.error_code)}"
        if self.error_code:
            return self.error_text or f"0x{self.error_code:04X}"
        return "-"


def _text(v):
    return v.name if hasattr(v, "name") else str(v)


def _num(v):
    return float(v.value if hasattr(v, "value") else v)


def _tag(raw):
    b = int(raw).to_bytes(5, "little")
    return b.decode("ascii") if all(32 <= c < 127 for c in b) else b.hex()


@dataclass
class Series:
    """Time series for the plot: per axis [(t, value)] per quantity, and bus load bins."""

    values: dict = field(default_factory=dict)  # (axis, role) -> ([t], [v])
    load: list = field(default_factory=list)  # (t, exact %, worst %)

    def add(self, axis, role, t, v):
        ts, vs = self.values.setdefault((axis, role), ([], []))
        ts.append(t)
        vs.append(v)


class Monitor:
    """Feed it python-can messages in time order (`feed`); read `axes` and the bus figures."""

    def __init__(self, rig, bitrate=None, window_s=1.0, keep_series=False, load_bin_s=0.1):
        self.rig = rig
        self.bitrate = bitrate or rig.bitrate
        self.window = busload.LoadWindow(window_s)
        self.axes = [AxisState() for _ in rig.axes]
        self.frames = 0
        self.unknown = 0
        self.decode_errors = 0
        self.error_frames = 0
        self.fd_frames = 0
        # A sources.Losses for a live bus (what it lost before it was read), else None.
        self.losses = None
        self.bits_exact = 0
        self.bits_worst = 0
        self.peak = (0.0, 0.0)  # peak window load, exact and worst-case, fraction
        self.t0 = None
        self.t = None
        self.series = Series() if keep_series else None
        self._load_bin_s = load_bin_s
        self._next_bin = None
        self._decode = rig.db.decode_message
        self._known = {m.frame_id for m in rig.db.messages}

    def elapsed(self):
        """Seconds of traffic seen (from the first frame's timestamp)."""
        return 0.0 if self.t0 is None else self.t - self.t0

    def load(self):
        """(exact, worst-case) load over the window ending now, and frames/s."""
        if self.t is None:
            return 0.0, 0.0, 0.0
        exact, worst, fps = self.window.rates(self.t)
        return exact / self.bitrate, worst / self.bitrate, fps

    def mean_load(self):
        """(exact, worst-case) load over everything seen."""
        span = self.elapsed()
        if span <= 0:
            return 0.0, 0.0
        return self.bits_exact / span / self.bitrate, self.bits_worst / span / self.bitrate

    def feed(self, msg):
        t = msg.timestamp
        if self.t0 is None:
            self.t0 = t
        self.t = t if self.t is None else max(self.t, t)
        if msg.is_error_frame:
            self.error_frames += 1
            return
        self.frames += 1
        self.fd_frames += int(bool(msg.is_fd))
        e, w = busload.exact_bits(msg), busload.worst_bits(msg)
        self.bits_exact += e
        self.bits_worst += w
        self.window.add(self.t, e, w)
        if self.elapsed() >= self.window.window_s:  # a full window: a meaningful peak
            exact, worst, _ = self.load()
            self.peak = (max(self.peak[0], exact), max(self.peak[1], worst))
        if self.series is not None:
            self._bin()
        if msg.is_extended_id or msg.arbitration_id not in self._known:
            self.unknown += 1
            return
        roles = self.rig.roles.get(msg.arbitration_id)
        if roles is None:  # in the DBC, nothing the table shows (SYNC, SDO, NMT, ...)
            return
        try:
            values = self._decode(msg.arbitration_id, msg.data)
        except Exception:  # noqa: BLE001 - a frame that does not fit its DBC entry
            self.decode_errors += 1
            return
        self._apply(msg.arbitration_id, bytes(msg.data), roles, values, t)

    def _bin(self):
        rel = self.elapsed()
        if self._next_bin is None:
            self._next_bin = self._load_bin_s
        while rel >= self._next_bin:
            if self._next_bin >= self.window.window_s:  # only full windows
                exact, worst, _ = self.load()
                self.series.load.append((self._next_bin, 100 * exact, 100 * worst))
            self._next_bin += self._load_bin_s

    def _apply(self, frame_id, data, roles, values, t):
        rel = t - self.t0
        for i, role, name in roles:
            a, v = self.axes[i], values[name]
            if role == "nmt_state":
                a.nmt = _text(v)
                a.heartbeats += 1
                a.last_heard = rel
            elif role == "state":
                a.state = _text(v)
                if a.state not in a.states_seen:
                    a.states_seen.append(a.state)
            elif role == "error_code":
                a.error_code = int(_num(v))
                a.error_text = _text(v) if hasattr(v, "name") else ""
            elif role in ("position", "velocity", "current", "effort", "target"):
                setattr(a, role, _num(v))
                if self.series is not None:
                    self.series.add(i, role, rel, _num(v))
        sw = self.rig.statusword.get(frame_id)
        if sw is not None:
            i, _, parts = sw
            raw = self._decode(frame_id, data, decode_choices=False, scaling=False)
            self.axes[i].statusword = sum(int(raw[n]) << shift for n, shift in parts)
        if any(r == "emcy_code" for _, r, _ in roles):
            i = roles[0][0]
            a = self.axes[i]
            by_role = {r: values[n] for _, r, n in roles}
            code = int(_num(by_role["emcy_code"]))
            a.emcy_count += int(code != 0)
            a.last_emcy = Emcy(t=rel, code=code, text=_text(by_role["emcy_code"]),
                               register=int(_num(by_role.get("emcy_register", 0))),
                               tag=_tag(_num(by_role.get("emcy_manufacturer", 0))))
        if any(r in ("position", "state", "current") for _, r, _ in roles):
            a = self.axes[roles[0][0]]
            a.pdos += 1
            a.last_heard = rel
