"""The streamer: a validated plan to fixed-rate setpoints, with phase stops and safety stops.

Each cycle, on the bridge clock at t0 + k / rate:

1. ask the F/T board for gauges and wait up to ``ft_wait_fraction`` of the period for them;
2. gather the cycle's inputs (F/T, utensil heartbeats, arm, bus health, STOP frames, and the
   setpoint the plan would send next) and let :class:`~hw_bridge.stop_logic.StopMonitor` decide;
3. a safety stop broadcasts STOP first (the fastest way to stop every node), then Estops the
   utensil and brakes the arm jerk-limited; a phase stop ends the phase where it is;
4. send the setpoints, log the cycle (JSONL + flight recorder), send the bridge heartbeat.
"""
from __future__ import annotations

import gc
import math
import sys
import time
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from .arm.base import ArmFault, ArmInterface
from .bridge import BusEndpoint
from .clock import BusyWaitClock, Clock
from .errors import ConfigError, FaultActive
from .executor import DONE, SAFETY_BRAKE, PlanExecutor
from .ft_client import FtLink
from .protocol import BridgeState, StopCause
from .records import FlightRecorder, SessionLog
from .stop_logic import CycleInputs, Decision, StopKind, StopMonitor
from .utensil import UtensilLink


@dataclass(frozen=True)
class StreamConfig:
    """rate_hz: control rate (100..1000 Hz); ft_wait_fraction: share of the period to wait for
    the F/T reply; heartbeat_period_s: bridge heartbeat period; max_duration_s: hard end;
    hold_after_s: keep streaming the final setpoint this long after the plan ends (benchmarks);
    pause_gc: no cyclic garbage collection while streaming (a full collection over the flight
    recorder's records stalls a cycle by tens of ms; the loop's garbage is freed by reference
    counting, and the collector runs again when the stream ends)."""

    rate_hz: float = 500.0
    ft_wait_fraction: float = 0.4
    heartbeat_period_s: float = 0.05
    max_duration_s: float = 120.0
    hold_after_s: float = 0.0
    pause_gc: bool = True

    def __post_init__(self) -> None:
        if not 100.0 <= self.rate_hz <= 1000.0:
            raise ConfigError(f"rate_hz = {self.rate_hz} must be within 100..1000 Hz")
        if not 0.0 < self.ft_wait_fraction < 1.0:
            raise ConfigError(f"ft_wait_fraction = {self.ft_wait_fraction} must be in (0, 1)")

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


class Stage(IntEnum):
    """The parts of a cycle, in order; a column of :attr:`StreamResult.stage_us`."""

    FT_REQUEST = 0  # send the F/T request (and run the fault injection hook)
    FT_WAIT = 1  # wait for the F/T reading: the device's reply time, the bridge is blocked
    DECIDE = 2  # gather the inputs and let the stop monitor decide (and act on a stop)
    SEND = 3  # the executor's setpoint to the arm and the utensil
    RECORD = 4  # the cycle's record to the flight recorder and the session log's queue
    HEARTBEAT = 5  # the bridge heartbeat (every heartbeat_period_s) and the loop's bookkeeping


@dataclass
class StreamResult:
    """What a run did. lateness_us: (K,) cycle start minus its scheduled time, us; busy_us: (K,)
    cycle work time, us; phase_stops / safety_stops: dicts with the cycle, the time (``t_s`` on
    the bridge's monotonic clock, ``t_run_s`` since the run's first cycle), the phase (and a
    safety stop's ``cause``, a :class:`StopCause`, and ``detail``); decisions: per cycle None or
    (cycle, StopKind, StopCause); stage_us: (K, len(Stage)) time of each part of each cycle, us
    (the row sums to busy_us); the bridge's own work is busy_us less the F/T wait
    (:meth:`work_us`)."""

    cycles: int = 0
    rate_hz: float = 0.0
    lateness_us: np.ndarray = field(default_factory=lambda: np.zeros(0))
    busy_us: np.ndarray = field(default_factory=lambda: np.zeros(0))
    stage_us: np.ndarray = field(default_factory=lambda: np.zeros((0, len(Stage))))
    deadline_misses: int = 0
    phase_stops: list = field(default_factory=list)
    safety_stops: list = field(default_factory=list)
    flight_records: list = field(default_factory=list)
    decisions: list = field(default_factory=list)
    completed: bool = False

    def work_us(self) -> np.ndarray:
        """(K,) the bridge's own work per cycle, us: the cycle's time less its wait for the F/T
        reading (the device's time, during which the bridge is blocked)."""
        return self.busy_us - self.stage_us[:, Stage.FT_WAIT] if len(self.busy_us) else self.busy_us

    def jitter_us(self, q: float) -> float:
        return float(np.percentile(self.lateness_us, q)) if len(self.lateness_us) else 0.0

    def safety_stop_records(self) -> list[dict]:
        """``safety_stops`` as JSON values: each cause as its label ("force_limit"), the form the
        session summary and the JSON reports have always carried (an IntEnum would be written as
        its code)."""
        return [dict(s, cause=s["cause"].label) for s in self.safety_stops]


@dataclass(frozen=True, slots=True, eq=False)
class CycleRecord:
    """One cycle as the flight recorder and the session log keep it. The loop only builds this;
    :meth:`to_dict` (the JSON line of ``cycles.jsonl``) runs in the session log's writer thread
    or when a flight record is written, not in the cycle. The arrays are the cycle's own (not
    changed later)."""

    k: int
    t_s: float
    t_sched_s: float
    tau_s: float
    mode: object  # executor Mode (a str enum)
    inputs: CycleInputs
    decision: Decision
    sp_q: np.ndarray
    sp_qd: np.ndarray
    wrench: np.ndarray | None
    arm_error: str | None

    def to_dict(self) -> dict:
        return {"k": self.k, "t_s": self.t_s, "t_sched_s": self.t_sched_s, "tau_s": self.tau_s, "mode": self.mode,
                "inputs": self.inputs.to_dict(), "decision": self.decision.to_dict(),
                "sp_q": self.sp_q.tolist(), "sp_qd": self.sp_qd.tolist(),
                "wrench": self.wrench.tolist() if self.wrench is not None else None, "arm_error": self.arm_error}


class Streamer:
    """Args:
        executor: the plan's :class:`PlanExecutor` (arm joints then pitch, roll).
        ft, utensil, arm: the device clients (``ft`` on any link: :class:`FtLink`); endpoint: the
            bridge's bus endpoint.
        monitor: the stop monitor (its limits over the same joints as the executor).
        clock: the bridge clock; config: rate etc.
        session: optional session log; recorder: flight recorder (dumped into the session dir
            or ``flight_dir``) on every safety stop.
        on_cycle: optional callable(k, t_s) run at the start of every cycle (fault injection).
    """

    def __init__(self, executor: PlanExecutor, ft: FtLink, utensil: UtensilLink, arm: ArmInterface,
                 endpoint: BusEndpoint, monitor: StopMonitor, clock: Clock, config: StreamConfig = StreamConfig(),
                 session: SessionLog | None = None, recorder: FlightRecorder | None = None,
                 flight_dir=None, on_cycle=None):
        self.ex, self.ft, self.ut, self.arm, self.ep = executor, ft, utensil, arm, endpoint
        self.monitor, self.clock, self.cfg = monitor, clock, config
        self.session = session
        self.recorder = recorder or FlightRecorder(config.rate_hz)
        self.flight_dir = flight_dir if flight_dir is not None else (session.dir if session else None)
        self.on_cycle = on_cycle
        self.n_arm = arm.n_joints

    def _inputs(self, k: int, t: float, sp_next, lateness_s: float = 0.0) -> CycleInputs:
        r = self.ft.latest
        u = self.ut.status()
        ph = self.ex.phase_spec
        st = self.arm.read_state()
        stop = self.ep.stop_frame
        return CycleInputs(
            k=k, t_s=t, lateness_s=lateness_s, phase=self.ex.phase, phase_conditions=self.ex.streaming,
            end_force_n=ph.end_force_n, limit_force_n=ph.limit_force_n,
            ft_seq=r.seq if r else 0, ft_raw=r.raw_counts if r else (0,) * 6,
            force_n=r.force_n if r else 0.0, ft_age_s=(t - r.t_s) if r else math.inf,
            ft_status=r.status if r else 0, ft_error=self.ft.error,
            hb_age_s=u.hb_age_s, axis_error=u.axis_error, axis_state=u.axis_state, utensil_error=self.ut.error,
            q_next=tuple(sp_next.q.tolist()), qd_next=tuple(sp_next.qd.tolist()),
            stop_frame=stop.cause if stop is not None else None,
            bus_error=self.ep.bus_error(), arm_fault=st.fault,
        )

    def _safety_stop(self, d: Decision) -> None:
        self.ep.broadcast_stop(d.cause)  # first: every node on the bus stops on it
        self.ut.estop()
        self.ex.safety_brake()

    def run(self) -> StreamResult:
        """Stream until the plan is done, or a safety stop has brought the arm to rest.

        Raises:
            FaultActive: the monitor holds a sticky fault from an earlier stream (clear it first).
            ConfigError: a :class:`BusyWaitClock` under a real-time scheduling policy.
        """
        if isinstance(self.clock, BusyWaitClock):
            self.clock.check_scheduler()
        if self.monitor.fault is not None:
            raise FaultActive(f"safety fault '{self.monitor.fault.cause.label}' ({self.monitor.fault.detail}) is not "
                              "cleared: call StopMonitor.clear() after fixing its cause")
        gc_on = gc.isenabled()
        if self.cfg.pause_gc:
            gc.disable()
        # Other threads (the session log's writer, the device simulators) hold the GIL for up to
        # the switch interval (5 ms by default) before the loop gets it back: a tenth of the period.
        switch = sys.getswitchinterval()
        sys.setswitchinterval(min(switch, 0.1 * self.cfg.period_s))
        # The loop receives the bus itself while it streams (no Notifier thread to hand every
        # frame over to it): see BusEndpoint.take_over.
        self.ep.take_over()
        try:
            return self._run()
        finally:
            self.ep.hand_back()
            sys.setswitchinterval(switch)
            if gc_on:
                gc.enable()

    def _run(self) -> StreamResult:
        cfg, clock = self.cfg, self.clock
        T = cfg.period_s
        res = StreamResult(rate_hz=cfg.rate_hz)
        late, busy, stages = [], [], []
        perf = time.perf_counter
        # The stream starts on a fresh F/T reading: the tare's last one may be a stall of the
        # machine old by now, and the first cycle would stop on it (FT_STALE) before it has sent
        # anything. No reply within the staleness limit: the first cycle judges what there is.
        # The utensil is held where the stream starts meanwhile (its drives' setpoint watchdog).
        self.ut.set_position(self.ex.last.q[self.n_arm:], np.zeros(len(self.ex.last.q) - self.n_arm))
        self.ft.request()
        self.ft.wait(self.monitor.config.ft_stale_s)
        t0 = clock.now() + T
        next_hb = t0
        t_done = None
        arm_stopped = False
        k = 0
        while True:
            t_sched = t0 + k * T
            clock.sleep_until(t_sched)
            t = clock.now()
            wall0 = perf()
            late.append((t - t_sched) * 1e6)
            if self.on_cycle is not None:
                self.on_cycle(k, t)
            # 1. F/T.
            self.ft.request()
            w_req = perf()
            self.ft.wait(cfg.ft_wait_fraction * T)
            if self.ep.polling:
                self.ep.poll(0.0)  # the other frames of the cycle: heartbeats, encoders, STOP
            t_in = clock.now()
            w_ft = perf()
            # 2. Decide.
            x = self._inputs(k, t_in, self.ex.peek(), t - t_sched)
            d = self.monitor.evaluate(x)
            if d.new and d.kind is StopKind.SAFETY_STOP:
                self._safety_stop(d)
                res.safety_stops.append({"cycle": k, "t_s": t_in, "t_run_s": t_in - t0, "phase": x.phase, "cause": d.cause,
                                         "detail": d.detail})
            elif d.new and d.kind is StopKind.PHASE_STOP:
                res.phase_stops.append({"cycle": k, "t_s": t_in, "t_run_s": t_in - t0, "phase": x.phase,
                                        "phase_name": self.ex.phase_spec.name, "force_n": x.force_n,
                                        "q": self.ex.last.q.tolist()})
                self.ex.phase_stop()
            # 3. Setpoints.
            w_decide = perf()
            step = self.ex.step()
            sp = step.setpoint
            arm_error = None
            try:
                self.arm.send_target(sp.q[: self.n_arm], sp.qd[: self.n_arm])
            except ArmFault as e:
                arm_error = str(e)
                if self.monitor.fault is not None and not arm_stopped:
                    # The arm will not take the bridge's brake setpoints: let it stop itself.
                    self.arm.stop()
                    arm_stopped = True
            if step.mode is not SAFETY_BRAKE and d.kind is not StopKind.SAFETY_STOP:
                self.ut.set_position(sp.q[self.n_arm:], sp.qd[self.n_arm:])
            # 4. Records.
            w_send = perf()
            state = BridgeState.FAULT if self.monitor.fault else BridgeState.STREAMING
            latest = self.ft.latest
            rec = CycleRecord(k, t, t_sched, step.tau_s, step.mode, x, d, sp.q.copy(), sp.qd.copy(),
                              latest.wrench if latest is not None else None, arm_error)
            self.recorder.add(rec)
            if self.session is not None:
                self.session.write_cycle(rec)
            if d.new and d.kind is StopKind.SAFETY_STOP and self.flight_dir is not None:
                writer = self.session.writer if self.session is not None else None
                res.flight_records.append(str(self.recorder.dump(self.flight_dir, k, d.cause, writer)))
            res.decisions.append((k, d.kind, d.cause) if d.kind is not StopKind.NONE else None)
            if self.session is not None:
                self.session.writer.kick()  # the cycle's lines and frames are queued: write them while the loop sleeps
            w_record = perf()
            if t >= next_hb:
                cause = self.monitor.fault.cause if self.monitor.fault else StopCause.NONE
                self.ep.heartbeat(state, cause)
                next_hb = t + cfg.heartbeat_period_s
            w_end = perf()
            busy.append((w_end - wall0) * 1e6)
            stages.append((w_req - wall0, w_ft - w_req, w_decide - w_ft, w_send - w_decide, w_record - w_send, w_end - w_record))
            k += 1
            if step.mode is DONE and t_done is None:
                t_done = t
            holding = t_done is not None and self.monitor.fault is None and t - t_done < cfg.hold_after_s
            if (step.mode is DONE and not holding) or (k * T) > cfg.max_duration_s:
                res.completed = step.mode is DONE and self.monitor.fault is None
                break
        res.cycles = k
        res.lateness_us = np.array(late)
        res.busy_us = np.array(busy)
        res.stage_us = np.array(stages).reshape(-1, len(Stage)) * 1e6
        res.deadline_misses = int(np.sum(res.lateness_us + res.busy_us > T * 1e6))
        return res
