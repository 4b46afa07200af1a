"""Host-side ATI Net F/T driver over RDT (UDP): the same interface as the CAN board's
:class:`hw_bridge.ft_client.FtClient`, so the stop logic, the streamer and HIL use either.

Two modes (:class:`NetFtMode`): ``REQUEST`` asks for one record per control cycle (what the CAN
board does), ``STREAM`` starts the box's continuous stream once and takes the newest record each
cycle. Records are checked strictly, as the CAN replies are: one that is not 36 bytes
(truncated), or whose rdt_sequence does not advance (a duplicate, a record overtaken by a later
one, a box stuck resending) is a sticky error that the stop monitor turns into a safety stop; a
non-zero status word is a device fault; gaps in the sequence (lost datagrams) are counted, and a
record that does not come, or comes late, is a stale F/T by the monitor's age limit (a record's
time is when the box sampled it, from its ft_sequence: :meth:`NetFtClient._sample_time`; a box
that repeats one sample, ft_sequence frozen, ages too). The scaling comes from the
box's calibration query (:meth:`NetFtClient.check_counts`); the bias is the host's
(:meth:`NetFtClient.tare`).

A receiver thread reads the socket (1 ms timeouts, ends on :meth:`NetFtClient.close`). An
optional :class:`DatagramFault` acts on the datagrams it receives, as :class:`hw_bridge.faults.FaultyBus`
does on CAN frames.
"""
from __future__ import annotations

import collections
import heapq
import itertools
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

import numpy as np

from . import ati, netft
from .clock import Clock
from .errors import ConfigError, FrameError, ReplyTimeout
from .ft_client import FtReading


class NetFtMode(Enum):
    REQUEST = "request"
    STREAM = "stream"


#: The Net F/T's internal sample rate (its ft_sequence advances once per sample), Hz.
NETFT_SAMPLE_RATE_HZ = 7000.0
#: The transport delay is the smallest seen over this window, s (box and host clocks drift
#: apart by ~100 ppm: 0.2 ms over the window).
OFFSET_WINDOW_S = 2.0
#: Datagram faults (names as the CAN bus faults of :mod:`hw_bridge.faults`).
DATAGRAM_FAULTS = ("drop", "delay", "duplicate", "corrupt", "reorder")


@dataclass
class DatagramFault:
    """One fault on the datagrams the client receives, from ``t_fault_s`` (client clock) on:
    drop (every record lost), delay (each ``delay_s`` late), duplicate (the next record twice),
    corrupt (the next record loses its last byte), reorder (the next record arrives after the one
    after it)."""

    name: str
    t_fault_s: float
    delay_s: float = 0.03

    def __post_init__(self) -> None:
        if self.name not in DATAGRAM_FAULTS:
            raise ConfigError(f"datagram fault {self.name!r}; allowed: {', '.join(DATAGRAM_FAULTS)}")


class NetFtClient:
    """Args:
        address: (host, port) of the box's RDT service (port 49152 on a real box).
        clock: the bridge clock.
        calinfo_port: the box's calibration-query TCP port (49151 on a real box).
        mode: :class:`NetFtMode`.
        counts_per_force, counts_per_torque: expected scaling; None -> taken from the box by
            :meth:`check_counts` (which then only checks that they are sane).
        response_timeout_s: a REQUEST-mode request with no record by then counts as timed out, s.
        fault: an optional :class:`DatagramFault` (HIL).
        sample_rate_hz: the box's internal sample rate, at which ft_sequence advances, Hz.
        connect: False: no socket and no receiver thread, a decoder only (a replay feeds it the
            logged datagrams through :meth:`on_datagram`).

    Attributes:
        log: callable(t_s, wall_s, direction, data) given every datagram the decoder sees
            ("rx", after a HIL link fault) and every request sent ("tx"), or None: the session
            log's :class:`~hw_bridge.records.DatagramLog`.
    """

    def __init__(self, address: tuple[str, int], clock: Clock, calinfo_port: int = netft.CALINFO_PORT,
                 mode: NetFtMode = NetFtMode.REQUEST, counts_per_force: int | None = None,
                 counts_per_torque: int | None = None, response_timeout_s: float = 0.02,
                 fault: DatagramFault | None = None, sample_rate_hz: float = NETFT_SAMPLE_RATE_HZ,
                 connect: bool = True):
        self.address, self.clock, self.mode = (str(address[0]), int(address[1])), clock, NetFtMode(mode)
        self.calinfo_port = int(calinfo_port)
        self.expected_counts = (counts_per_force, counts_per_torque)
        self.cpf = float(counts_per_force or 1.0)
        self.cpt = float(counts_per_torque or 1.0)
        self._counts_known = counts_per_force is not None and counts_per_torque is not None
        self.response_timeout_s = response_timeout_s
        self.fault = fault
        self.bias = np.zeros(6)
        self.latest: FtReading | None = None
        self.error: str | None = None
        self.timeouts = 0
        self.lost = 0
        self.device_status = 0
        #: (time.time(), |F| N) of recent readings: HIL's stop latency is measured from them
        self.history: collections.deque[tuple[float, float]] = collections.deque(maxlen=20000)
        self._lock = threading.Lock()
        self._event = threading.Event()
        self._seq = 0
        self._last_rdt: int | None = None
        self._pending_since: float | None = None
        self._streaming = False
        self._held: list[tuple[float, int, bytes]] = []
        self.sample_rate_hz = float(sample_rate_hz)
        self._offsets: collections.deque[tuple[float, float]] = collections.deque()
        self._order = itertools.count()
        self._one_shot_done = False
        self._reorder_hold: bytes | None = None
        self.log: Callable[[float, float, str, bytes], None] | None = None
        self._stop = threading.Event()
        self.sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        if connect:
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.connect(self.address)
            self.sock.settimeout(0.001)
            self._thread = threading.Thread(target=self._rx_loop, name="netft-rx", daemon=True)
            self._thread.start()

    # -- receiver thread ------------------------------------------------------------------
    def _rx_loop(self) -> None:
        assert self.sock is not None
        while not self._stop.is_set():
            if self._held and self._held[0][0] <= self.clock.now():
                self.on_datagram(heapq.heappop(self._held)[2])
                continue
            try:
                data = self.sock.recv(128)
            except TimeoutError:
                continue
            except OSError:  # closed, or ICMP port unreachable: no box there (the age limit stops the stream)
                if self._stop.is_set():
                    return
                time.sleep(0.001)
                continue
            for d in self._transform(data):
                self.on_datagram(d)

    def _transform(self, data: bytes) -> list[bytes]:
        f = self.fault
        if f is None or self.clock.now() < f.t_fault_s:
            return [data]
        if f.name == "drop":
            return []
        if f.name == "delay":
            heapq.heappush(self._held, (self.clock.now() + f.delay_s, next(self._order), data))
            return []
        if self._one_shot_done:
            return [data]
        if f.name == "duplicate":
            self._one_shot_done = True
            return [data, data]
        if f.name == "corrupt":
            self._one_shot_done = True
            return [data[:-1]]
        if f.name == "reorder":
            if self._reorder_hold is None:
                self._reorder_hold = data
                return []
            self._one_shot_done = True
            first, self._reorder_hold = self._reorder_hold, None
            return [data, first]
        return [data]

    def on_datagram(self, data: bytes) -> None:
        t_wall = time.time()  # before the reading is visible: the control loop may stop on it at once
        log = self.log
        if log is not None:
            log(self.clock.now(), t_wall, "rx", data)
        with self._lock:
            try:
                rec = netft.decode_record(data)
            except FrameError as e:
                self._fail(str(e))
                return
            if self._last_rdt is not None:
                step = (rec.rdt_sequence - self._last_rdt) & 0xFFFFFFFF
                if step == 0 or step >= 0x80000000:
                    self._fail(f"RDT sequence went from {self._last_rdt} to {rec.rdt_sequence}: a duplicate, "
                               "a record overtaken by a later one, or a box resending")
                    return
                self.lost += step - 1
            self._last_rdt = rec.rdt_sequence
            self.device_status = rec.status
            raw = rec.counts.astype(float)
            self._seq += 1
            # the stop monitor reads the CAN board's status bits: any Net F/T status is a fault
            status = ati.STATUS_ANY_ERROR if rec.status else 0
            w = netft.wrench_from_counts(raw, self.bias, self.cpf, self.cpt)
            self.latest = FtReading(self._seq, self._sample_time(rec.ft_sequence), raw, status, w)
            self.history.append((t_wall, self.latest.force_n))
            self._pending_since = None
            self._event.set()

    def _sample_time(self, ft_sequence: int) -> float:
        """When the box took the sample, on the host clock, s.

        A record that arrives late must not look fresh: its age is what the staleness check
        reads. The box's ft_sequence counts its internal samples; the host clock minus the
        sequence's time, at its smallest over the last OFFSET_WINDOW_S, is the transport delay
        of the quickest record, and each sample's time is its sequence's time plus that. A delay
        that grows (a stalled link, a box resending old samples) shows as age; a constant one is
        the link's and cannot be told apart from it.
        """
        now = self.clock.now()
        ts = ft_sequence / self.sample_rate_hz
        off = now - ts
        q = self._offsets  # a sliding-window minimum: offsets increase from left to right
        while q and q[-1][1] >= off:
            q.pop()
        q.append((now, off))
        while q[0][0] < now - OFFSET_WINDOW_S:
            q.popleft()
        return min(ts + q[0][1], now)

    def _fail(self, why: str) -> None:
        if self.error is None:  # sticky: the first error is the cause
            self.error = why

    def clear_error(self) -> None:
        with self._lock:
            self.error, self._pending_since, self._last_rdt = None, None, None

    # -- control thread -------------------------------------------------------------------
    def _send(self, cmd: netft.RdtCommand, count: int) -> None:
        data = netft.encode_request(cmd, count)
        log = self.log
        if log is not None:
            log(self.clock.now(), time.time(), "tx", data)
        if self.sock is None:
            return
        try:
            self.sock.send(data)
        except OSError as e:  # no route, port unreachable: stale by the monitor's age limit
            with self._lock:
                self._fail(f"cannot send to the Net F/T at {self.address[0]}:{self.address[1]}: {e}")

    def request(self) -> bool:
        """REQUEST mode: ask for one record (True). STREAM mode: start the stream if needed and
        wait for the next record (False: nothing sent per cycle)."""
        now = self.clock.now()
        with self._lock:
            if self._pending_since is not None and now - self._pending_since >= self.response_timeout_s:
                self.timeouts += 1
                self._pending_since = None
            self._event.clear()
            if self.mode is NetFtMode.STREAM:
                start = not self._streaming
                self._streaming = True
            else:
                if self._pending_since is None:
                    self._pending_since = now
                start = False
        if self.mode is NetFtMode.STREAM:
            if start:
                self._send(netft.RdtCommand.START_REALTIME, 0)
            return False
        self._send(netft.RdtCommand.START_REALTIME, 1)
        return True

    def wait(self, timeout_s: float) -> bool:
        """Wait for the next record; True if it came."""
        return self.clock.wait(self._event, timeout_s)

    def read_blocking(self, timeout_s: float = 0.1) -> FtReading:
        """Request and wait for one record. Raises ReplyTimeout."""
        self.request()
        if not self.wait(timeout_s):
            raise ReplyTimeout(f"Net F/T at {self.address[0]}:{self.address[1]} sent no record within "
                               f"{timeout_s * 1e3:.0f} ms")
        assert self.latest is not None
        return self.latest

    def check_counts(self, timeout_s: float = 0.5) -> tuple[int, int]:
        """Read the box's counts per unit (TCP calibration query) and check them against the
        expected ones when given.

        Raises:
            ReplyTimeout: no answer; ConfigError: counts differ from the expected, or the box
            reports units other than N and N m.
        """
        host = self.address[0]
        try:
            with socket.create_connection((host, self.calinfo_port), timeout=timeout_s) as c:
                c.sendall(netft.encode_calinfo_request())
                data = b""
                deadline = time.monotonic() + timeout_s
                while len(data) < netft.CALINFO_REPLY_SIZE and time.monotonic() < deadline:
                    chunk = c.recv(netft.CALINFO_REPLY_SIZE - len(data))
                    if not chunk:
                        break
                    data += chunk
        except OSError as e:
            raise ReplyTimeout(f"Net F/T calibration query to {host}:{self.calinfo_port} failed: {e}") from None
        try:
            cpf, cpt = netft.decode_calinfo_reply(data)
        except FrameError as e:
            raise ConfigError(f"Net F/T at {host}:{self.calinfo_port}: {e}") from None
        want = self.expected_counts
        if want[0] is not None and want[1] is not None and (cpf, cpt) != (int(want[0]), int(want[1])):
            raise ConfigError(f"Net F/T counts per unit ({cpf}, {cpt}) differ from the configured ({want[0]}, {want[1]})")
        self.cpf, self.cpt, self._counts_known = float(cpf), float(cpt), True
        return cpf, cpt

    def tare(self, n: int = 50, timeout_s: float = 0.1, between: Callable[[], None] | None = None) -> np.ndarray:
        """Bias = mean counts of n records, sensor at rest and unloaded. Returns the bias (6,).
        ``between``: called after each record (the HIL keeps the utensil's watchdogs fed with it)."""
        if not self._counts_known:
            raise ConfigError("Net F/T: counts per unit unknown; call check_counts() or pass them")
        raws = []
        for _ in range(n):
            r = self.read_blocking(timeout_s)
            if self.device_status:
                raise ReplyTimeout(f"Net F/T status word 0x{self.device_status:08X} during tare")
            raws.append(r.raw)
            if between is not None:
                between()
        self.bias = np.mean(raws, axis=0)
        with self._lock:
            last = self.latest
            if last is not None:
                self.latest = FtReading(last.seq, last.t_s, last.raw, last.status,
                                        netft.wrench_from_counts(last.raw, self.bias, self.cpf, self.cpt))
        return self.bias

    def close(self) -> None:
        """Stop the box's stream (if any) and the receiver thread; close the socket."""
        if self._streaming:
            self._send(netft.RdtCommand.STOP, 0)
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)
        if self.sock is not None:
            self.sock.close()
