"""The MuJoCo arm backend: a kinematic simulated arm on the robot's MuJoCo model.

It tracks the commanded joint state ideally (a stiff position servo) and keeps the model's
``qpos`` up to date for the F/T contact simulation. Dead-man (device side): when no target has
arrived for ``deadman_s`` it brakes itself jerk-limited (ruckig's stop recipe) and reports the
fault "commander lost" until :meth:`clear_fault`.
"""
from __future__ import annotations

import threading

import mujoco
import numpy as np

from ..clock import Clock
from ..motion import Brake, JointSetpoint
from .base import ArmFault, ArmState


class MujocoArm:
    """Args:
        robot: a ``robots.Robot``; the arm joints are ``robot.arm_joints``.
        clock: the bridge's clock (the dead-man compares times of this clock).
        q0: (n_arm,) start configuration, rad (default: the robot's home).
        deadman_s: command timeout, s.
        dt_s: the integration / braking period, s.
    """

    def __init__(self, robot, clock: Clock, q0: np.ndarray | None = None, deadman_s: float = 0.02,
                 dt_s: float = 0.002):
        self.robot = robot
        self.n_joints = robot.n_arm
        self.clock = clock
        self.deadman_s = deadman_s
        self.dt_s = dt_s
        q0 = np.asarray(robot.home[: self.n_joints] if q0 is None else q0, float)
        self._q, self._qd, self._qdd = q0.copy(), np.zeros(self.n_joints), np.zeros(self.n_joints)
        self._t_cmd: float | None = None
        self._brake: Brake | None = None
        self._t_brake = 0.0
        self.fault: str | None = None
        self._lock = threading.Lock()
        self.data = mujoco.MjData(robot.model)
        self.targets = 0
        lim = robot.limits
        self._acc, self._jerk = lim.acceleration[: self.n_joints], lim.jerk[: self.n_joints]

    def send_target(self, q: np.ndarray, qd: np.ndarray) -> None:
        with self._lock:
            if self.fault is not None:
                raise ArmFault(f"arm is faulted ({self.fault}); clear the fault first")
            q, qd = np.asarray(q, float), np.asarray(qd, float)
            if q.shape != (self.n_joints,) or qd.shape != (self.n_joints,):
                raise ArmFault(f"arm target must be ({self.n_joints},) positions and velocities, got {q.shape}, {qd.shape}")
            t = self.clock.now()
            if self._t_cmd is not None and t > self._t_cmd:
                self._qdd = (qd - self._qd) / (t - self._t_cmd)
            self._q, self._qd, self._t_cmd = q.copy(), qd.copy(), t
            self.targets += 1

    def read_state(self) -> ArmState:
        with self._lock:
            return ArmState(self.clock.now(), self._q.copy(), self._qd.copy(), self.fault)

    def stop(self) -> None:
        with self._lock:
            self._start_brake("stop requested", self.clock.now())

    def _start_brake(self, why: str, now_s: float) -> None:
        if self._brake is None:
            self._brake = Brake(JointSetpoint(self._q, self._qd, self._qdd), self._acc, self._jerk, self.dt_s)
            self._t_brake = now_s
            self.fault = why

    def clear_fault(self) -> None:
        with self._lock:
            if self._brake is not None and not self._brake.finished:
                raise ArmFault("the arm is still braking; clear the fault once it is at rest")
            self.fault, self._brake, self._t_cmd = None, None, None

    @property
    def braking(self) -> bool:
        return self._brake is not None and not self._brake.finished

    def handle(self, msg, now_s: float) -> list:
        """The arm is not a CAN node: frames are ignored (it still gets ticks from the runner)."""
        return []

    def tick(self, now_s: float) -> list:
        with self._lock:
            if self._brake is None and self._t_cmd is not None and now_s - self._t_cmd > self.deadman_s:
                self._start_brake("commander lost (dead-man timeout)", self._t_cmd + self.deadman_s)
            if self._brake is not None:
                while not self._brake.finished and self._t_brake + self.dt_s <= now_s:
                    sp = self._brake.step()
                    self._q, self._qd, self._qdd = sp.q, sp.qd, sp.qdd
                    self._t_brake += self.dt_s
                if self._brake.finished:
                    self._qd[:] = 0.0
        return []

    def tip_position(self, q_utensil: np.ndarray | None = None, site: str = "fork_tip") -> np.ndarray:
        """(3,) position of a site in the base frame for the current arm state and utensil joints
        (default: both utensil joints at 0)."""
        if q_utensil is None:
            q_utensil = np.zeros(2)
        with self._lock:
            q = np.concatenate([self._q, q_utensil])
        self.data.qpos[:] = self.robot.qpos(q)
        mujoco.mj_kinematics(self.robot.model, self.data)
        return self.data.site_xpos[self.robot.model.site(site).id].copy()
