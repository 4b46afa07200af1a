"""Fault injection for hardware-in-the-loop runs.

Bus faults act on the frames the bridge receives from the F/T board (a wrapper bus between the
virtual bus and the bridge's Notifier); device faults switch a simulated device's behaviour; all
start at ``t_fault_s`` on the bridge clock.

=========================  ===============================================  =========================
fault                      what happens                                     expected stop cause
=========================  ===============================================  =========================
drop                       every F/T reply is lost                          ft_stale
delay                      every frame arrives ``delay_s`` (30 ms) late     ft_stale
duplicate                  the next F/T reply 1 arrives twice               protocol
corrupt                    the next F/T reply 1 loses its last byte         protocol
reorder                    the next F/T reply pair arrives 2 before 1       protocol
ft_stuck                   the raw gauges freeze                            ft_stuck
ft_silence                 the F/T board stops answering                    ft_stale
utensil_heartbeat_loss     the pitch axis stops sending heartbeats          utensil_heartbeat
                           (a Dynamixel: stops answering its reads)
utensil_fault              the pitch axis reports an error (ODrive: motor   utensil_fault
                           failed; Dynamixel: overload hardware error)
notifier_death             the bus raises in recv: the Notifier thread dies bus_fault
force_spike                +40 N along the sensor z for 20 ms               force_limit
=========================  ===============================================  =========================
"""
from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass

import can
import numpy as np

from .ati import OP_READ_SG, OP_READ_SG_2, AtiIds
from .backends import FtBackend
from .clock import Clock
from .errors import ConfigError
from .protocol import StopCause

FAULTS = ("drop", "delay", "duplicate", "corrupt", "reorder", "ft_stuck", "ft_silence",
          "utensil_heartbeat_loss", "utensil_fault", "notifier_death", "force_spike")

#: Stop cause each fault must end in.
EXPECTED_CAUSE: dict[str, StopCause] = {
    "drop": StopCause.FT_STALE, "delay": StopCause.FT_STALE, "duplicate": StopCause.PROTOCOL,
    "corrupt": StopCause.PROTOCOL, "reorder": StopCause.PROTOCOL, "ft_stuck": StopCause.FT_STUCK,
    "ft_silence": StopCause.FT_STALE, "utensil_heartbeat_loss": StopCause.UTENSIL_HEARTBEAT,
    "utensil_fault": StopCause.UTENSIL_FAULT,
    "notifier_death": StopCause.BUS_FAULT, "force_spike": StopCause.FORCE_LIMIT}


#: Where the Net F/T backend ends differently: its records carry the box's sample counter, so a box
#: that repeats one sample (ft_stuck) is seen as old data, a stale F/T, before N equal readings.
NETFT_EXPECTED_CAUSE: dict[str, StopCause] = {"ft_stuck": StopCause.FT_STALE}


def expected_cause(fault: str, ft_backend: FtBackend | str = FtBackend.ATI_CAN) -> StopCause:
    """The stop cause a fault must end in on an F/T backend."""
    if FtBackend(ft_backend) is FtBackend.NETFT and fault in NETFT_EXPECTED_CAUSE:
        return NETFT_EXPECTED_CAUSE[fault]
    return EXPECTED_CAUSE[fault]


def stop_causes(fault: str, ft_backend: FtBackend | str = FtBackend.ATI_CAN) -> frozenset[StopCause]:
    """Every stop cause the fault may end in on an F/T backend: :func:`expected_cause`, and for a
    Net F/T that repeats one sample also FT_STUCK. Its two criteria complete together (the box's
    unchanging sample counter ages past ``ft_stale_s``, 20 ms, as the tenth equal reading comes
    at 2 ms a cycle), and its records arrive over UDP in real time, so either may come first."""
    causes = {expected_cause(fault, ft_backend)}
    if FtBackend(ft_backend) is FtBackend.NETFT and fault == "ft_stuck":
        causes.add(StopCause.FT_STUCK)
    return frozenset(causes)


def parse_faults(text: str | None) -> tuple[str, ...]:
    """Comma-separated fault names -> tuple. Raises ConfigError naming the allowed values."""
    if not text:
        return ()
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in FAULTS]
    if bad:
        raise ConfigError(f"unknown fault(s) {', '.join(bad)}; allowed: {', '.join(FAULTS)}")
    return names


def detection_window_s(fault: str, monitor_config, stuck_period_s: float,
                       ft_backend: FtBackend | str = FtBackend.ATI_CAN) -> float:
    """Time from fault start until its criterion can be met, s (0 for frame-level faults)."""
    if fault in ("drop", "delay", "ft_silence") or expected_cause(fault, ft_backend) is StopCause.FT_STALE:
        return monitor_config.ft_stale_s
    if fault == "utensil_heartbeat_loss":
        # The last heartbeat may have been sent up to one heartbeat period before the fault.
        return monitor_config.heartbeat_timeout_s
    if fault == "ft_stuck":
        return monitor_config.stuck_readings * stuck_period_s
    return 0.0


@dataclass
class BusFault:
    name: str
    t_fault_s: float
    delay_s: float = 0.03


class FaultyBus(can.BusABC):
    """Wraps the bridge's bus; applies one bus fault to received frames from ``t_fault_s`` on."""

    def __init__(self, inner: can.BusABC, clock: Clock, fault: BusFault | None = None, ids: AtiIds = AtiIds(),
                 **kwargs):
        self.inner, self.clock, self.fault, self.ids = inner, clock, fault, ids
        self._held: list = []  # (release time, seq, msg)
        self._seq = itertools.count()
        self._pending: list[can.Message] = []
        self._one_shot_done = False
        self._reorder_hold: can.Message | None = None
        self.channel_info = f"faulty({getattr(inner, 'channel_info', '')})"
        super().__init__(channel=self.channel_info, **kwargs)  # BusABC keeps no channel: a name only

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.inner.send(msg, timeout)

    @property
    def send_many(self):
        """The inner bus's ``send_many`` (faults act on received frames only); AttributeError
        where it has none, so callers fall back to :meth:`send`."""
        return self.inner.send_many

    def _active(self) -> bool:
        return self.fault is not None and self.clock.now() >= self.fault.t_fault_s

    def _is_ft_reply(self, msg: can.Message) -> int | None:
        op = self.ids.opcode_of(msg.arbitration_id)
        return op if op in (OP_READ_SG, OP_READ_SG_2) and len(msg.data) > 0 else None

    def _transform(self, msg: can.Message) -> list[can.Message]:
        fault = self.fault
        if fault is None or not self._active():
            return [msg]
        f = fault.name
        op = self._is_ft_reply(msg)
        if f == "drop":
            return [] if op is not None else [msg]
        if f == "delay":
            heapq.heappush(self._held, (self.clock.now() + fault.delay_s, next(self._seq), msg))
            return []
        if op is None or self._one_shot_done:
            return [msg]
        if f == "duplicate" and op == OP_READ_SG:
            self._one_shot_done = True
            return [msg, msg]
        if f == "corrupt" and op == OP_READ_SG:
            self._one_shot_done = True
            return [can.Message(arbitration_id=msg.arbitration_id, is_extended_id=False, data=bytes(msg.data)[:-1],
                                timestamp=msg.timestamp)]
        if f == "reorder":
            if op == OP_READ_SG:
                self._reorder_hold = msg
                return []
            if self._reorder_hold is not None:
                self._one_shot_done = True
                first, self._reorder_hold = self._reorder_hold, None
                return [msg, first]
        return [msg]

    def _recv_internal(self, timeout: float | None):
        if self.fault is not None and self.fault.name == "notifier_death" and self._active():
            raise can.CanOperationError("injected bus error (notifier_death)")
        if self._pending:
            return self._pending.pop(0), False
        if self._held and self._held[0][0] <= self.clock.now():
            return heapq.heappop(self._held)[2], False
        # Short inner polls so held frames and the fault start are served on time.
        msg = self.inner.recv(min(timeout if timeout is not None else 0.002, 0.002))
        if msg is None:
            return None, False
        out = self._transform(msg)
        if not out:
            return None, False
        self._pending.extend(out[1:])
        return out[0], False

    def shutdown(self) -> None:
        super().shutdown()
        self.inner.shutdown()


def apply_device_fault(name: str, world, t_s: float, spike_n: float = 40.0) -> None:
    """Switch a simulated device into the fault (called once at the fault time); ``spike_n``:
    the force_spike's size along the sensor z, N."""
    if name == "ft_stuck":
        world.ft_sim.stuck = True
    elif name == "ft_silence":
        world.ft_sim.silent = True
    elif name == "utensil_heartbeat_loss":
        world.axes[0].heartbeat_enabled = False
    elif name == "utensil_fault":
        world.axes[0].inject_fault()
    elif name == "force_spike":
        world.ft_sim.spike = (t_s, t_s + 0.02, np.array([0.0, 0.0, spike_n, 0.0, 0.0, 0.0]))


BUS_FAULTS = {"drop", "delay", "duplicate", "corrupt", "reorder", "notifier_death"}
DEVICE_FAULTS = set(FAULTS) - BUS_FAULTS
