"""The fork driven by a SkillPlan, and the simulated F/T sensor with the plan's stop logic.

Semantics are those of :class:`skills.Phase` (the same plan, the same stop logic, in
simulation and on hardware):

* ``end_force_n``: when the sampled force magnitude reaches it, the phase ends early and
  the fork continues with the next phase *now*: the plan clock is re-based to the next
  phase's first sample time, and the rest of the plan is translated by the offset between
  where the fork stopped and where that phase starts, so the fork does not jump.
* ``limit_force_n``: reaching it is a safety fault; the fork stops where it is (holds its
  pose) for the rest of the run, as a robot would after a protective stop.

The wrench is the one the food exerts on the fork (the fork's own weight is tared), about the
sensor origin, expressed in the sensor frame (``forkbase``, see :mod:`mpm.geometry`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skills import SkillPlan
from skills.geometry import matrix_from_quat

from .geometry import rotation_log, sensor_pose


@dataclass(frozen=True)
class PhaseEvent:
    """Something the stop logic did.

    Attributes:
        t_s: scene time, s.
        phase_index: index of the phase concerned.
        phase: its name.
        kind: "end_force" (ended early by its threshold) or "limit_force" (safety fault).
        force_n: the sampled force magnitude that triggered it, N.
    """

    t_s: float
    phase_index: int
    phase: str
    kind: str
    force_n: float


@dataclass(frozen=True)
class Wrench:
    """Time series of the simulated F/T sensor.

    Attributes:
        t_s: (M,) sample times (scene time), s.
        force_n: (M, 3) force on the fork in the sensor frame, N (mean over the sample interval).
        torque_nm: (M, 3) moment about the sensor origin in the sensor frame, N m.
        force_world_n: (M, 3) the same force in the scene frame, N.
        phase_index: (M,) phase active at each sample (-1 when no plan drives the fork).
        events: phase ends and faults, in time order.
    """

    t_s: np.ndarray
    force_n: np.ndarray
    torque_nm: np.ndarray
    force_world_n: np.ndarray
    phase_index: np.ndarray
    events: tuple[PhaseEvent, ...] = field(default=())

    @property
    def magnitude_n(self) -> np.ndarray:
        """(M,) |force|, N."""
        return np.linalg.norm(self.force_n, axis=1)


@dataclass(frozen=True)
class ForkPose:
    """The fork at one instant: tip pose, utensil joints and the sensor pose (scene frame)."""

    tip_pos_m: np.ndarray  # (3,)
    tip_R: np.ndarray  # (3, 3) tip frame -> scene frame
    pitch_rad: float
    roll_rad: float
    sensor_T: np.ndarray  # (4, 4)


class ForkDriver:
    """Plays one SkillPlan on the scene clock and applies the phase stop conditions.

    Args:
        plan: the plan (tip poses in the plate frame).
        start_s: scene time at which the plan's first sample is played, s.
        offset_m: (3,) plate-frame origin in the scene frame, m.
    """

    def __init__(self, plan: SkillPlan, start_s: float, offset_m: np.ndarray):
        self.plan = plan
        self._shift = float(plan.phases[0].t_s[0]) - start_s  # plan time = scene time + shift
        self._delta = np.asarray(offset_m, dtype=float).copy()  # added to every tip position
        self._frozen: ForkPose | None = None
        self._cache: dict[tuple[float, float], ForkPose] = {}
        self.events: list[PhaseEvent] = []

    @property
    def faulted(self) -> bool:
        return self._frozen is not None

    def plan_time(self, t_s: float) -> float:
        return t_s + self._shift

    def phase_index(self, t_s: float) -> int:
        return self.plan.phase_index_at(self.plan_time(t_s))

    def pose(self, t_s: float) -> ForkPose:
        """The fork pose at scene time t_s."""
        if self._frozen is not None:
            return self._frozen
        key = (round(t_s, 12), self._shift)
        if key in self._cache:  # each substep asks for t and t + dt; the next asks for t + dt again
            return self._cache[key]
        pose = self._pose(t_s)
        self._cache = {key: pose}
        return pose

    def _pose(self, t_s: float) -> ForkPose:
        s = self.plan.sample(self.plan_time(t_s))
        pos = s.tip_pos_m + self._delta
        R = matrix_from_quat(s.tip_quat)
        return ForkPose(pos, R, s.pitch_rad, s.roll_rad, sensor_pose(pos, R, s.pitch_rad, s.roll_rad))

    def motion(self, t_s: float, dt_s: float) -> tuple[ForkPose, np.ndarray, np.ndarray]:
        """Pose at t_s and the tip's linear (3,) m/s and angular (3,) rad/s velocity over dt."""
        a = self.pose(t_s)
        if self._frozen is not None:
            return a, np.zeros(3), np.zeros(3)
        b = self._pose(t_s + dt_s)
        self._cache[(round(t_s + dt_s, 12), self._shift)] = b
        v = (b.tip_pos_m - a.tip_pos_m) / dt_s
        w = rotation_log(b.tip_R @ a.tip_R.T) / dt_s
        return a, v, w

    def check(self, t_s: float, force_n: float) -> None:
        """Apply the stop conditions of the phase active at t_s to a sampled |force|."""
        if self._frozen is not None:
            return
        k = self.phase_index(t_s)
        ph = self.plan.phases[k]
        if force_n >= ph.limit_force_n:
            self.events.append(PhaseEvent(t_s, k, ph.name, "limit_force", force_n))
            self._frozen = self.pose(t_s)
            return
        if ph.end_force_n is not None and force_n >= ph.end_force_n and self.plan_time(t_s) < ph.t_s[-1]:
            self.events.append(PhaseEvent(t_s, k, ph.name, "end_force", force_n))
            here = self.pose(t_s).tip_pos_m
            if k + 1 < len(self.plan.phases):
                t_next = float(self.plan.phases[k + 1].t_s[0])
            else:  # the last phase ended early: hold its final pose from here on
                t_next = float(ph.t_s[-1])
            self._shift = t_next - t_s
            self._delta = self._delta + here - self._pose(t_s).tip_pos_m
            self._cache = {}


def fork_state_row(pose: ForkPose, v: np.ndarray, w: np.ndarray, friction: float, active: bool,
                   cutting: bool = False) -> np.ndarray:
    """The engine's FS_* layout for one copy (see :mod:`mpm.engine`)."""
    row = np.zeros(24, dtype=np.float32)
    row[0:3] = pose.tip_pos_m
    row[3:12] = pose.tip_R.reshape(-1)
    row[12:15] = v
    row[15:18] = w
    row[18:21] = pose.sensor_T[:3, 3]
    row[21] = 1.0 if active else 0.0
    row[22] = friction
    row[23] = 1.0 if cutting else 0.0
    return row
