"""Host-side ATI F/T driver: one gauge request at a time, strict reply matching, tare, timeouts.

Replies are matched strictly: reply 1 (status + SG0/2/4, 8 bytes) then reply 2 (SG1/3/5,
6 bytes) for the one outstanding request; a reply with no request outstanding (a duplicate), a
reply 2 before reply 1 (reordered) or a frame of the wrong length (corrupted) is recorded as a
sticky error that the stop monitor turns into a safety stop. Frames are fed in from the bus
thread through :meth:`on_message`; readers take :attr:`latest`.
"""
from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import can
import numpy as np

from . import ati
from .ati import AtiIds, Calibration
from .clock import Clock
from .errors import ConfigError, FrameError, ReplyTimeout


@dataclass(frozen=True, eq=False)
class FtReading:
    """One complete gauge reading.

    Attributes:
        seq: reading counter (1, 2, ...).
        t_s: time the reading completed (reply 2 received), bridge clock, s.
        raw: (6,) raw gauges SG0..SG5, counts.
        status: the status word of reply 1.
        wrench: (6,) [F (N), T (N m)] after calibration and bias.
    """

    seq: int
    t_s: float
    raw: np.ndarray
    status: int
    wrench: np.ndarray

    @property
    def force_n(self) -> float:
        """|F|, N. Scalar arithmetic: ``np.linalg.norm`` costs the control loop ~10x more for
        three numbers."""
        fx, fy, fz = self.wrench[:3].tolist()
        return math.sqrt(fx * fx + fy * fy + fz * fz)

    @property
    def raw_counts(self) -> tuple[int, ...]:
        """The raw gauges (6,) as integer counts, the form the cycle's record keeps."""
        return tuple(map(int, self.raw.tolist()))


class FtLink(Protocol):
    """What the streamer and the stop monitor read from an F/T driver, whatever its link
    (:class:`FtClient` on CAN, :class:`hw_bridge.netft_client.NetFtClient` on UDP)."""

    latest: FtReading | None
    error: str | None

    def request(self) -> bool: ...

    def wait(self, timeout_s: float) -> bool: ...


class FtClient:
    """Args:
        bus: the bridge's bus (for requests); may be None when ``send`` is given.
        calibration: the sensor's calibration.
        clock: the bridge clock.
        ids: the board's ids.
        response_timeout_s: a request with no complete answer by then is abandoned, s. The
            default equals the monitor's staleness limit: by the time a request is given up, the
            stream has stopped on a stale F/T anyway, so a reply delayed by a stalled thread is
            not misread as the answer to the next request.
        send: callable(msg) that sends a request (default: ``bus.send``).
    """

    def __init__(self, bus: can.BusABC | None, calibration: Calibration, clock: Clock, ids: AtiIds = AtiIds(),
                 response_timeout_s: float = 0.02, send: Callable[[can.Message], object] | None = None):
        if send is None:
            if bus is None:
                raise ConfigError("FtClient needs a bus or a send callable for its requests")
            send = bus.send
        self.bus, self.cal, self.clock, self.ids = bus, calibration, clock, ids
        self._send = send
        self.response_timeout_s = response_timeout_s
        self.bias = np.zeros(6)
        self._lock = threading.Lock()
        self._event = threading.Event()
        #: callable(timeout_s) that receives from the bus in the waiting thread (set by the
        #: endpoint while a stream runs), or None: a Notifier thread receives.
        self.pump: Callable[[float], None] | None = None
        self._pending_since: float | None = None
        self._r1: ati.GaugeReply1 | None = None
        self._seq = 0
        self.latest: FtReading | None = None
        self.error: str | None = None
        self.timeouts = 0
        self._counts: tuple[int, int] | None = None
        self._counts_event = threading.Event()

    # -- bus thread -------------------------------------------------------------------
    def on_message(self, msg: can.Message) -> None:
        op = self.ids.opcode_of(msg.arbitration_id)
        if op is None or msg.is_extended_id:
            return
        with self._lock:
            try:
                if op == ati.OP_READ_SG:
                    r1 = ati.decode_reply1(self.ids, msg)
                    if self._pending_since is None or self._r1 is not None:
                        self._fail("unsolicited gauge reply 1 (duplicate or late frame)")
                        return
                    self._r1 = r1
                elif op == ati.OP_READ_SG_2:
                    r2 = ati.decode_reply2(self.ids, msg)
                    if self._pending_since is None:
                        self._fail("unsolicited gauge reply 2 (duplicate or late frame)")
                        return
                    if self._r1 is None:
                        self._fail("gauge reply 2 before reply 1 (frames out of order)")
                        return
                    raw = ati.merge_gauges(self._r1, r2)
                    self._seq += 1
                    self.latest = FtReading(self._seq, self.clock.now(), raw, self._r1.status,
                                            self.cal.wrench(raw, self.bias))
                    self._pending_since, self._r1 = None, None
                    self._event.set()
                elif op == ati.OP_COUNTS_PER_UNIT:
                    self._counts = ati.decode_counts_reply(self.ids, msg)
                    self._counts_event.set()
                else:
                    self._fail(f"unexpected frame with opcode 0x{op:X} from the F/T board")
            except FrameError as e:
                self._fail(str(e))

    def _fail(self, why: str) -> None:
        if self.error is None:  # sticky: the first error is the cause
            self.error = why

    def clear_error(self) -> None:
        with self._lock:
            self.error, self._pending_since, self._r1 = None, None, None

    def note_request(self, t_s: float) -> None:
        """A gauge request went out at t_s: expect its two replies (replay feeds logged requests here)."""
        with self._lock:
            self._pending_since, self._r1 = t_s, None
            self._event.clear()

    # -- control thread -----------------------------------------------------------------
    def request(self) -> bool:
        """Send a gauge request unless one is still outstanding and younger than the response
        timeout. Returns True when a request was sent."""
        now = self.clock.now()
        with self._lock:
            if self._pending_since is not None and now - self._pending_since < self.response_timeout_s:
                return False
            if self._pending_since is not None:
                self.timeouts += 1
        self.note_request(now)
        self._send(ati.encode_request(self.ids, ati.OP_READ_SG))
        return True

    def wait(self, timeout_s: float) -> bool:
        """Wait for the outstanding request's reading; True if it completed. With ``pump`` set
        (the bus endpoint's poll while a stream runs) this thread receives the reply itself."""
        return self.clock.wait(self._event, timeout_s, self.pump)

    def read_blocking(self, timeout_s: float = 0.1) -> FtReading:
        """Request and wait for one reading.

        Raises:
            ReplyTimeout: no complete reply within timeout_s.
        """
        with self._lock:
            self._pending_since = None
        self.request()
        if not self.wait(timeout_s):
            raise ReplyTimeout(f"F/T board 0x{self.ids.base_id:02X} sent no gauge reading within {timeout_s * 1e3:.0f} ms")
        assert self.latest is not None
        return self.latest

    def check_counts(self, timeout_s: float = 0.1) -> tuple[int, int]:
        """Ask the board for its counts per unit and check them against the calibration.

        Raises:
            ReplyTimeout: no reply; ConfigError: the board's counts differ from the calibration's.
        """
        self._counts_event.clear()
        self._send(ati.encode_request(self.ids, ati.OP_COUNTS_PER_UNIT))
        if not self.clock.wait(self._counts_event, timeout_s, self.pump) or self._counts is None:
            raise ReplyTimeout(f"F/T board 0x{self.ids.base_id:02X} did not answer the counts-per-unit request")
        cf, ct = self._counts
        if (cf, ct) != (int(self.cal.counts_per_force), int(self.cal.counts_per_torque)):
            raise ConfigError(f"F/T board counts per unit ({cf}, {ct}) differ from the calibration's "
                              f"({self.cal.counts_per_force}, {self.cal.counts_per_torque})")
        return cf, ct

    def tare(self, n: int = 50, timeout_s: float = 0.1, between: Callable[[], None] | None = None) -> np.ndarray:
        """Bias = mean raw gauges of n readings; call with the sensor at rest and unloaded.
        Returns the bias (6,) counts. ``between``: called after each reading (the HIL keeps the
        utensil's setpoint watchdogs fed with it)."""
        raws = []
        for _ in range(n):
            r = self.read_blocking(timeout_s)
            if r.status & ati.STATUS_FAULT_MASK:
                raise ReplyTimeout(f"F/T status '{ati.describe_status(r.status)}' during tare")
            raws.append(r.raw)
            if between is not None:
                between()
        self.bias = np.mean(raws, axis=0)
        with self._lock:
            last = self.latest  # re-expressed with the bias: the first cycle may still read it
            if last is not None:
                self.latest = FtReading(last.seq, last.t_s, last.raw, last.status, self.cal.wrench(last.raw, self.bias))
        return self.bias
