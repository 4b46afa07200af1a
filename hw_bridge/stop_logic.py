"""The stop monitor: one pure decision per cycle from that cycle's recorded inputs.

Everything the decision depends on is in :class:`CycleInputs` (written to the session log), so
``repeat-feeding replay`` re-runs this exact code on a recorded session and must reach the same
decisions at the same cycles. Safety causes are checked before the phase stop, in a fixed order;
a safety fault is sticky until :meth:`StopMonitor.clear`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from .ati import STATUS_FAULT_MASK, describe_status
from .errors import ConfigError, LogFormatError
from .odrive import AxisState
from .protocol import StopCause


@dataclass(frozen=True)
class MonitorConfig:
    """Thresholds of the safety checks.

    Attributes:
        ft_stale_s: newest complete F/T reading older than this -> FT_STALE, s.
        heartbeat_timeout_s: a utensil heartbeat older than this -> UTENSIL_HEARTBEAT, s.
        stuck_readings: this many consecutive new readings with bit-identical raw gauges -> FT_STUCK
            (real gauges always carry a few counts of noise).
        limit_lookahead_s: a setpoint whose position extrapolated this far with its velocity
            leaves the joint range -> JOINT_LIMIT, s.
        max_lateness_s: a cycle starting this much after its scheduled time -> OVERRUN: the
            stream has lost real time (libfranka gives up after 20 missed 1 ms packets), s.
    """

    ft_stale_s: float = 0.02
    heartbeat_timeout_s: float = 0.15
    stuck_readings: int = 10
    limit_lookahead_s: float = 0.004
    max_lateness_s: float = 0.02

    def __post_init__(self) -> None:
        for k in ("ft_stale_s", "heartbeat_timeout_s", "limit_lookahead_s", "max_lateness_s"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"MonitorConfig.{k} = {v!r} must be a finite time > 0 s")
        if self.stuck_readings < 2:
            raise ConfigError(f"MonitorConfig.stuck_readings = {self.stuck_readings} must be >= 2")


@dataclass(frozen=True)
class CycleInputs:
    """What the monitor sees in cycle k (tuples so the record is a plain JSON value).

    Attributes:
        k: cycle index; t_s: cycle start, bridge clock, s; lateness_s: how late the cycle
            started against its schedule, s.
        phase: active phase index; phase_conditions: True while a phase is streamed (its end
            force applies); end_force_n / limit_force_n: that phase's thresholds, N.
        ft_seq: newest reading's counter (0 = none yet); ft_raw: its raw gauges (6,);
        force_n: its force magnitude, N; ft_age_s: its age, s; ft_status: its status word;
        ft_error: sticky F/T protocol/frame error text or None.
        hb_age_s, axis_error, axis_state: utensil supervision (2,) each; utensil_error: frame error.
        q_next, qd_next: the setpoint about to be sent (n,) rad, rad/s.
        stop_frame: cause of a STOP frame from another node (its code in the record), or None.
        bus_error: receive-thread error text or None; arm_fault: arm fault text or None.
    """

    k: int
    t_s: float
    lateness_s: float
    phase: int
    phase_conditions: bool
    end_force_n: float | None
    limit_force_n: float
    ft_seq: int
    ft_raw: tuple
    force_n: float
    ft_age_s: float
    ft_status: int
    ft_error: str | None
    hb_age_s: tuple
    axis_error: tuple
    axis_state: tuple
    utensil_error: str | None
    q_next: tuple
    qd_next: tuple
    stop_frame: StopCause | None
    bus_error: str | None
    arm_fault: str | None

    def __post_init__(self) -> None:
        # The monitor formats the cause's label: a bare code here would crash the control loop
        # in the cycle a STOP frame arrives.
        if self.stop_frame is not None and not isinstance(self.stop_frame, StopCause):
            raise TypeError(f"CycleInputs.stop_frame must be a StopCause or None, got {self.stop_frame!r}")

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}  # asdict's deep copy is slow per cycle
        d["stop_frame"] = None if self.stop_frame is None else int(self.stop_frame)  # the frame's code
        # JSON has no inf: an axis never heard from is written as null.
        d["hb_age_s"] = [None if math.isinf(a) else a for a in self.hb_age_s]
        d["ft_age_s"] = None if math.isinf(self.ft_age_s) else self.ft_age_s
        return d

    @classmethod
    def from_dict(cls, d: dict) -> CycleInputs:
        """The inputs of a :meth:`to_dict` record.

        Raises:
            LogFormatError: a STOP frame cause code that is no StopCause.
        """
        d = dict(d)
        d["hb_age_s"] = tuple(math.inf if a is None else a for a in d["hb_age_s"])
        d["ft_age_s"] = math.inf if d["ft_age_s"] is None else d["ft_age_s"]
        for k in ("ft_raw", "axis_error", "axis_state", "q_next", "qd_next"):
            d[k] = tuple(d[k])
        if d["stop_frame"] is not None:
            try:
                d["stop_frame"] = StopCause(d["stop_frame"])
            except ValueError:
                raise LogFormatError(f"cycle inputs: STOP frame cause code {d['stop_frame']!r} is not a StopCause "
                                     f"(0..{max(StopCause)})") from None
        return cls(**{k: d[k] for k in cls.__dataclass_fields__})


class StopKind(StrEnum):
    """What a cycle's decision does. Its value is what the session log writes ("safety_stop")."""

    NONE = "none"
    PHASE_STOP = "phase_stop"
    SAFETY_STOP = "safety_stop"


@dataclass(frozen=True)
class Decision:
    """One cycle's decision.

    Attributes:
        kind: nothing, end the phase, or stop everything.
        cause: why, for a safety stop; ``StopCause.NONE`` for the other kinds.
        detail: the reason in words (measured value and limit).
        new: True in the cycle the stop was decided (False while a sticky fault holds).
    """

    kind: StopKind
    cause: StopCause = StopCause.NONE
    detail: str = ""
    new: bool = False

    def __post_init__(self) -> None:
        # A plain string would still compare equal to a StopKind (StrEnum) and slip through
        # every check that uses ``is``: refuse it here.
        if not isinstance(self.kind, StopKind) or not isinstance(self.cause, StopCause):
            raise TypeError(f"Decision needs a StopKind and a StopCause, got {self.kind!r} and {self.cause!r}")
        if (self.kind is StopKind.SAFETY_STOP) != (self.cause is not StopCause.NONE):
            raise ValueError(f"a {self.kind.value} decision with cause {self.cause.label}: only a safety stop has "
                             "a cause, and it always has one")

    def to_dict(self) -> dict:
        """The session log's form: kind and cause as their labels ("safety_stop", "force_limit")."""
        return {"kind": self.kind.value, "cause": self.cause.label, "detail": self.detail, "new": self.new}

    @classmethod
    def from_dict(cls, d: dict) -> Decision:
        """The decision of a :meth:`to_dict` record.

        Raises:
            LogFormatError: a missing key, an unknown kind or cause label, or a cause that does
                not go with the kind.
        """
        try:
            kind, cause, new = d["kind"], d["cause"], d["new"]
        except KeyError as e:
            raise LogFormatError(f"decision record without {e}") from None
        try:
            kind = StopKind(kind)
        except ValueError:
            raise LogFormatError(f"decision: unknown kind {kind!r}; known: {', '.join(k.value for k in StopKind)}") from None
        if not isinstance(new, bool):
            raise LogFormatError(f"decision: 'new' is {new!r}, expected true or false")
        try:
            return cls(kind, StopCause.from_label(cause), d.get("detail", ""), new)
        except ValueError as e:
            raise LogFormatError(f"decision: {e}") from None


NONE = Decision(StopKind.NONE)


class StopMonitor:
    """Args:
        config: thresholds.
        position_min, position_max, velocity: (n,) joint limits over the streamed joints
            (rad, rad/s; +-inf for continuous joints).
    """

    def __init__(self, config: MonitorConfig, position_min: np.ndarray, position_max: np.ndarray, velocity: np.ndarray):
        self.config = config
        self.pmin, self.pmax = np.asarray(position_min, float), np.asarray(position_max, float)
        self.vmax = np.asarray(velocity, float)
        # The per-joint checks run on Python floats: for a handful of joints numpy's per-call
        # overhead is most of the control loop's decision time.
        self._vlim = (self.vmax * (1 + 1e-9)).tolist()
        self._pmin_l, self._pmax_l = self.pmin.tolist(), self.pmax.tolist()
        self.fault: Decision | None = None
        self._last_raw: tuple | None = None
        self._last_seq = 0
        self._same = 0

    def clear(self) -> None:
        """Explicitly clear a sticky fault (the only way out of one)."""
        self.fault = None
        self._same = 0

    def _safety(self, x: CycleInputs) -> tuple[StopCause, str] | None:
        c = self.config
        if x.stop_frame is not None:
            return StopCause.STOP_FRAME, (f"STOP frame from another node (cause {x.stop_frame.label}, "
                                          f"code {int(x.stop_frame)})")
        if x.bus_error is not None:
            return StopCause.BUS_FAULT, x.bus_error
        if x.lateness_s > c.max_lateness_s:
            return StopCause.OVERRUN, (f"cycle started {x.lateness_s * 1e3:.1f} ms late "
                                       f"(limit {c.max_lateness_s * 1e3:.0f} ms): the stream lost real time")
        if x.ft_error is not None:
            return StopCause.PROTOCOL, f"F/T: {x.ft_error}"
        if x.utensil_error is not None:
            return StopCause.PROTOCOL, f"utensil: {x.utensil_error}"
        if x.ft_seq > 0 and x.ft_status & STATUS_FAULT_MASK:
            return StopCause.FT_FAULT, f"F/T status word 0x{x.ft_status:04X} ({describe_status(x.ft_status)})"
        if x.ft_seq == 0 or x.ft_age_s > c.ft_stale_s:
            return StopCause.FT_STALE, f"newest F/T reading is {x.ft_age_s * 1e3:.1f} ms old (limit {c.ft_stale_s * 1e3:.0f} ms)"
        if self._same >= c.stuck_readings:
            return StopCause.FT_STUCK, f"{self._same} consecutive F/T readings with identical raw gauges"
        if x.force_n > x.limit_force_n:
            return StopCause.FORCE_LIMIT, f"|F| = {x.force_n:.2f} N above the phase limit {x.limit_force_n:.2f} N"
        for i, (age, err, st) in enumerate(zip(x.hb_age_s, x.axis_error, x.axis_state, strict=True)):
            if age > c.heartbeat_timeout_s:
                return StopCause.UTENSIL_HEARTBEAT, (f"utensil axis {i} heartbeat {'never seen' if math.isinf(age) else f'{age * 1e3:.0f} ms old'} "
                                                     f"(limit {c.heartbeat_timeout_s * 1e3:.0f} ms)")
            if err or st != AxisState.CLOSED_LOOP_CONTROL:
                return StopCause.UTENSIL_FAULT, f"utensil axis {i}: error 0x{err:X}, state {st}"
        if x.arm_fault is not None:
            return StopCause.ARM_FAULT, x.arm_fault
        # Written so that a NaN fails each check (a NaN setpoint is no setpoint to send).
        for j, (v, lim) in enumerate(zip(x.qd_next, self._vlim, strict=True)):
            if not abs(v) <= lim:
                return StopCause.SPEED_LIMIT, f"joint {j} setpoint velocity {v:.3f} rad/s beyond {self.vmax[j]:.3f} rad/s"
        la = c.limit_lookahead_s
        for j, (qj, v, lo, hi) in enumerate(zip(x.q_next, x.qd_next, self._pmin_l, self._pmax_l, strict=True)):
            ahead = qj + v * la
            if not (lo <= qj <= hi and lo <= ahead <= hi):
                return StopCause.JOINT_LIMIT, (f"joint {j} setpoint {qj:.4f} rad (in {la * 1e3:.0f} ms: "
                                               f"{ahead:.4f}) leaves [{lo:.4f}, {hi:.4f}]")
        return None

    def evaluate(self, x: CycleInputs) -> Decision:
        """The decision for one cycle (updates the stuck-gauge counter and the sticky fault)."""
        if x.ft_seq != self._last_seq and x.ft_seq > 0:
            raw = tuple(x.ft_raw)
            self._same = self._same + 1 if raw == self._last_raw else 0
            self._last_raw, self._last_seq = raw, x.ft_seq
        if self.fault is not None:
            return Decision(StopKind.SAFETY_STOP, self.fault.cause, self.fault.detail, new=False)
        s = self._safety(x)
        if s is not None:
            self.fault = Decision(StopKind.SAFETY_STOP, s[0], s[1], new=True)
            return self.fault
        if x.phase_conditions and x.end_force_n is not None and x.force_n >= x.end_force_n:
            return Decision(StopKind.PHASE_STOP, StopCause.NONE, f"|F| = {x.force_n:.2f} N reached the phase's end "
                                                                f"force {x.end_force_n:.2f} N", new=True)
        return NONE
