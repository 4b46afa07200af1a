"""Plan execution state: which setpoint each cycle sends, phase by phase.

Modes: ``stream`` (the validated trajectory, re-sampled at the bridge's rate), ``phase_brake``
(after a phase stop: a jerk-limited stop, then the next phase re-anchored where the arm came to
rest, see :class:`~hw_bridge.motion.Reanchor`), ``safety_brake`` (a jerk-limited stop, then
done) and ``done``.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from .motion import Brake, JointSetpoint


class Mode(StrEnum):
    """What the executor sends this cycle. Its value is what the cycle log writes ("safety_brake")."""

    STREAM = "stream"
    PHASE_BRAKE = "phase_brake"
    SAFETY_BRAKE = "safety_brake"
    DONE = "done"


STREAM, PHASE_BRAKE, SAFETY_BRAKE, DONE = Mode.STREAM, Mode.PHASE_BRAKE, Mode.SAFETY_BRAKE, Mode.DONE

#: Most setpoints :class:`PlanExecutor` computes ahead (60 s at 1 kHz; ~10 MB for 9 joints).
MAX_PRECOMPUTED_STEPS = 60_000


@dataclass(frozen=True)
class PhaseSpec:
    """A phase's name, its span in trajectory time (s) and stop conditions (N)."""

    name: str
    t_start_s: float
    t_end_s: float
    end_force_n: float | None
    limit_force_n: float


def phase_specs(plan, trajectory) -> tuple[PhaseSpec, ...]:
    """Phase spans in the trajectory's time: phase p runs from the last waypoint of phase p-1
    (where its reference spline starts, see robots.timing) to its own last waypoint."""
    idx = plan.stacked()["phase_index"]
    out, t_prev = [], 0.0
    for p, ph in enumerate(plan.phases):
        last = int(np.flatnonzero(idx == p)[-1])
        t_end = float(trajectory.t_knots[last])
        out.append(PhaseSpec(ph.name, t_prev, t_end, ph.end_force_n, ph.limit_force_n))
        t_prev = t_end
    return tuple(out)


@dataclass(frozen=True, eq=False)
class Step:
    setpoint: JointSetpoint
    phase: int
    tau_s: float
    mode: Mode


class PlanExecutor:
    """Args:
        trajectory: a ``robots.JointTrajectory`` over all streamed joints (arm then utensil).
        phases: :func:`phase_specs` of the plan on that trajectory.
        max_acceleration, max_jerk: (n,) braking limits.
        dt_s: the bridge's control period, s.
    """

    def __init__(self, trajectory, phases: tuple[PhaseSpec, ...], max_acceleration: np.ndarray,
                 max_jerk: np.ndarray, dt_s: float):
        self.traj = trajectory
        self.phases = phases
        self.acc, self.jerk = np.asarray(max_acceleration, float), np.asarray(max_jerk, float)
        self.dt_s = dt_s
        self.mode = STREAM
        self.tau = 0.0
        self.phase = 0
        self._next_phase: int | None = None
        self._brake: Brake | None = None
        self._offset = np.zeros(trajectory.q.shape[1])
        self._offset_version = 0
        self._t0, self._K = float(trajectory.t[0]), len(trajectory.t)
        # (K, 3, n): position, velocity, acceleration of each control sample side by side, so a
        # setpoint is one interpolation of one row pair rather than three.
        self._qqq = np.stack([trajectory.q, trajectory.qd, trajectory.qdd], axis=1)
        self._cache: tuple[tuple[float, int], JointSetpoint] | None = None  # ((tau, offset version), setpoint)
        q0 = trajectory.q[0]
        self.last = JointSetpoint(q0.copy(), np.zeros_like(q0), np.zeros_like(q0))
        self.t_end = phases[-1].t_end_s
        self._pre_index, pre = self._precompute()
        # one (steps, n) array each: a setpoint is three row lookups
        self._pre_q, self._pre_qd, self._pre_qdd = (pre[:, 0], pre[:, 1], pre[:, 2])

    def _precompute(self) -> tuple[dict[float, int], np.ndarray]:
        """The interpolated samples at the times :meth:`step` reaches streaming from the start (the
        same float sums), computed once and read-only, so that a cycle looks its setpoint up.
        Bit for bit what :meth:`_interp` gives at those times (the same operations, vectorized);
        any other time (after a phase stop re-anchors the plan, past
        :data:`MAX_PRECOMPUTED_STEPS`) is interpolated in the cycle."""
        taus: list[float] = []
        tau = 0.0
        while len(taus) < MAX_PRECOMPUTED_STEPS:
            tau = min(tau + self.dt_s, self.t_end)
            taus.append(tau)
            if tau >= self.t_end:
                break
        t = np.array(taus)
        u = np.minimum(np.maximum((t - self._t0) / self.traj.dt_s, 0.0), self._K - 1)
        i = np.minimum(u.astype(np.int64), max(self._K - 2, 0))
        f = (u - i)[:, None, None]
        j = np.minimum(i + 1, self._K - 1)
        rows = self._qqq[i] * (1 - f) + self._qqq[j] * f
        rows.flags.writeable = False  # shared by every setpoint made from it
        return {tau: k for k, tau in enumerate(taus)}, rows

    @property
    def phase_spec(self) -> PhaseSpec:
        return self.phases[self.phase]

    @property
    def streaming(self) -> bool:
        """True while a phase is streamed (its end force applies)."""
        return self.mode == STREAM

    def _sample(self, tau: float) -> JointSetpoint:
        # peek() and step() of one cycle ask for the same time: keep the last answer.
        key = (tau, self._offset_version)
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        k = self._pre_index.get(tau)
        if k is not None:
            q, qd, qdd = self._pre_q[k], self._pre_qd[k], self._pre_qdd[k]
        else:
            q, qd, qdd = self._interp(tau)
        # Until a phase stop re-anchors the plan the offset is exactly zero: no addition.
        sp = JointSetpoint(q + self._offset if self._offset_version else q, qd, qdd)
        self._cache = (key, sp)
        return sp

    def _interp(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Linear interpolation between the trajectory's control samples (what
        JointTrajectory.sample does, without its vectorized overhead for one time)."""
        u = min(max((tau - self._t0) / self.traj.dt_s, 0.0), self._K - 1)
        i = min(int(u), max(self._K - 2, 0))
        f = u - i
        j = min(i + 1, self._K - 1)
        a = self._qqq
        row = a[i] * (1 - f) + a[j] * f  # a fresh (3, n): its rows are the caller's to keep
        return row[0], row[1], row[2]

    def _phase_at(self, tau: float) -> int:
        for p, ph in enumerate(self.phases):
            if tau <= ph.t_end_s + 1e-12:
                return p
        return len(self.phases) - 1

    def peek(self) -> JointSetpoint:
        """The setpoint the next :meth:`step` sends if no stop is decided."""
        if self.mode == STREAM:
            return self._sample(min(self.tau + self.dt_s, self.t_end))
        return self.last

    def phase_stop(self) -> None:
        """End the current phase where it is: brake, then continue with the next phase."""
        if self.mode != STREAM:
            return
        self._brake = Brake(self.last, self.acc, self.jerk, self.dt_s)
        self.mode = PHASE_BRAKE
        self._next_phase = self.phase + 1 if self.phase + 1 < len(self.phases) else None

    def safety_brake(self) -> None:
        """Jerk-limited stop from the last setpoint; the plan does not resume."""
        if self.mode in (SAFETY_BRAKE, DONE):
            return
        self._brake = Brake(self.last, self.acc, self.jerk, self.dt_s)
        self.mode = SAFETY_BRAKE

    def step(self) -> Step:
        """Advance one cycle and return the setpoint to send."""
        if self.mode == STREAM:
            self.tau = min(self.tau + self.dt_s, self.t_end)
            self.phase = self._phase_at(self.tau)
            self.last = self._sample(self.tau)
            if self.tau >= self.t_end:
                self.mode = DONE
        elif self.mode in (PHASE_BRAKE, SAFETY_BRAKE):
            assert self._brake is not None
            self.last = self._brake.step()
            if self._brake.finished:
                if self.mode == SAFETY_BRAKE or self._next_phase is None:
                    self.mode = DONE
                else:
                    self.phase = self._next_phase
                    self.tau = self.phases[self.phase].t_start_s
                    # The rest of the plan runs relative to where the arm stopped.
                    self._offset = self.last.q - self._interp(self.tau)[0]
                    self._offset_version += 1
                    self.mode = STREAM
        return Step(self.last, self.phase, self.tau, self.mode)
