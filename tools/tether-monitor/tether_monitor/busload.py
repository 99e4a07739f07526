"""Bits a frame occupies on the wire, and bus load over a sliding window.

Classic CAN: SOF, identifier, RTR/IDE/r0 (extended: SRR, IDE, 18 more id bits, RTR, r1,
r0), DLC, data and CRC-15 are bit-stuffed (a complementary bit after five equal ones);
then CRC delimiter, ACK slot and delimiter, 7 bits of end of frame and 3 of intermission:
47 + 8n bits unstuffed for a standard frame (docs/design.md §4). `exact_bits` builds the
real bit stream (CRC included) and counts the stuff bits it needs; `worst_bits` is the bound
⌊(34 + 8n − 1)/4⌋ the Rust side budgets with. CAN FD frames are counted with the classic
formulas at the nominal bitrate — an approximation, flagged in the table.
"""

from collections import deque

CRC15_POLY = 0x4599
TAIL_BITS = 13  # CRC delimiter 1, ACK 2, EOF 7, intermission 3: never stuffed


def _crc15(bits):
    crc = 0
    for b in bits:
        top = ((crc >> 14) & 1) ^ b
        crc = (crc << 1) & 0x7FFF
        if top:
            crc ^= CRC15_POLY
    return crc


def _bits(value, n):
    return [(value >> (n - 1 - k)) & 1 for k in range(n)]


def frame_stream(arbitration_id, extended, remote, data):
    """The stuffable part of a classic frame, SOF to the end of the CRC, unstuffed."""
    dlc = len(data)
    if extended:
        head = ([0] + _bits(arbitration_id >> 18, 11) + [1, 1] + _bits(arbitration_id & 0x3FFFF, 18)
                + [int(remote), 0, 0])
    else:
        head = [0] + _bits(arbitration_id, 11) + [int(remote), 0, 0]
    head += _bits(min(dlc, 15), 4)
    if not remote:
        for byte in data:
            head += _bits(byte, 8)
    return head + _bits(_crc15(head), 15)


def stuff_count(stream):
    """Stuff bits the transmitter inserts: one after every run of five equal bits (the
    stuff bit itself starts the next run)."""
    count, run, last = 0, 0, None
    for b in stream:
        if b == last:
            run += 1
        else:
            run, last = 1, b
        if run == 5:
            count += 1
            last, run = 1 - b, 1  # the inserted complement
    return count


def exact_bits(msg):
    """Bits `msg` takes on the wire, stuffing counted from its actual content."""
    data = b"" if msg.is_remote_frame else bytes(msg.data or b"")
    s = frame_stream(msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame, data)
    return len(s) + stuff_count(s) + TAIL_BITS


def worst_bits(msg):
    """The worst-case bound (every possible stuff bit), as tether budgets it."""
    n = 0 if msg.is_remote_frame else len(msg.data or b"")
    stuffable = (54 if msg.is_extended_id else 34) + 8 * n
    return stuffable + TAIL_BITS + (stuffable - 1) // 4


class LoadWindow:
    """Bits per second over the last `window_s` of frame timestamps."""

    def __init__(self, window_s):
        self.window_s = window_s
        self._frames = deque()  # (t, exact, worst)
        self._exact = 0
        self._worst = 0

    def add(self, t, exact, worst):
        self._frames.append((t, exact, worst))
        self._exact += exact
        self._worst += worst
        self._trim(t)

    def _trim(self, now):
        while self._frames and self._frames[0][0] <= now - self.window_s:
            _, e, w = self._frames.popleft()
            self._exact -= e
            self._worst -= w

    def rates(self, now):
        """(exact bit/s, worst-case bit/s, frames/s) over the window ending at `now`."""
        self._trim(now)
        return (self._exact / self.window_s, self._worst / self.window_s,
                len(self._frames) / self.window_s)
