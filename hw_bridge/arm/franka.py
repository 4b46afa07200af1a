"""Franka backend through franky (``pip install franky-control``; an optional extra).

NOT RUN ON HARDWARE by this project: tested against a fake franky module only.

Each cycle's target becomes an asynchronous ``JointWaypointMotion`` to a ``JointState`` with the
velocity feed-forward; franky replaces the running motion and its ruckig (in C++, at 1 kHz) blends
into it, so the Python side only has to deliver targets, not hit libfranka's 1 ms deadline.
Set the Franka's firmware collision thresholds above the skills' force limits (the reflex must
not fire before the bridge's own stop, see reference/safety.md).
"""
from __future__ import annotations

import numpy as np

from ..errors import BackendUnavailable
from .base import ArmFault, ArmState


def _import_franky():
    try:
        import franky
    except ImportError:
        raise BackendUnavailable("the Franka backend needs franky: pip install franky-control") from None
    return franky


class FrankyArm:
    """Args:
        host: the robot's FCI address (ignored when ``robot`` is given).
        clock: the bridge clock (stamps the states).
        robot: an existing ``franky.Robot`` (tests pass a fake); franky: the module (tests pass a fake).
        relative_dynamics_factor: franky's velocity/acceleration/jerk scaling in (0, 1].
    """

    n_joints = 7

    def __init__(self, host: str | None, clock, robot=None, franky=None, relative_dynamics_factor: float = 0.2):
        self.fr = franky or _import_franky()
        self.clock = clock
        self.robot = robot if robot is not None else self.fr.Robot(host)
        self.robot.recover_from_errors()
        self.robot.relative_dynamics_factor = relative_dynamics_factor
        self.fault: str | None = None

    def send_target(self, q: np.ndarray, qd: np.ndarray) -> None:
        if self.fault is not None:
            raise ArmFault(f"Franka is faulted ({self.fault})")
        fr = self.fr
        motion = fr.JointWaypointMotion([fr.JointWaypoint(fr.JointState(position=[float(v) for v in q],
                                                                          velocity=[float(v) for v in qd]))])
        try:
            self.robot.move(motion, asynchronous=True)
        except Exception as e:  # franky raises its own ControlException / CommandException types
            self.fault = f"{type(e).__name__}: {e}"
            raise ArmFault(f"Franka refused the target: {self.fault}") from None

    def read_state(self) -> ArmState:
        js = self.robot.current_joint_state
        return ArmState(self.clock.now(), np.asarray(js.position, float), np.asarray(js.velocity, float), self.fault)

    def stop(self) -> None:
        self.robot.stop()
