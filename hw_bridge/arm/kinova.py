"""Kinova Gen3 backend through the Kortex Python API (an optional extra: the kortex_api wheel from
Kinova's releases).

NOT RUN ON HARDWARE by this project: tested against fake Kortex clients only.

Kortex's 1 kHz low-level servoing "is not meant to be run under Python", so this backend uses the
high-level joint speed command: qd_cmd = qd_ff + gain (q_target - q), in degrees per second as
Kortex wants, with the feedback from BaseCyclic. Kortex reports joint angles in [0, 360) deg;
they are wrapped to (-180, 180] before comparing with the plan's radians.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from ..errors import BackendUnavailable
from .base import ArmFault, ArmState


def _import_base_pb2():
    try:
        from kortex_api.autogen.messages import Base_pb2
    except ImportError:
        raise BackendUnavailable("the Kinova backend needs the kortex_api wheel (Kinova's Kortex releases)") from None
    return Base_pb2


def _wrap_deg(a: ArrayLike) -> np.ndarray:
    return (np.asarray(a, float) + 180.0) % 360.0 - 180.0


class KortexArm:
    """Args:
        base: a connected ``BaseClient``; base_cyclic: a ``BaseCyclicClient``.
        clock: the bridge clock.
        n_joints: 6 or 7.
        gain_per_s: position-error gain of the speed command, 1/s.
        base_pb2: the ``Base_pb2`` module (tests pass a fake).
    """

    def __init__(self, base, base_cyclic, clock, n_joints: int = 7, gain_per_s: float = 10.0, base_pb2=None):
        self.base, self.cyclic, self.clock = base, base_cyclic, clock
        self.n_joints = n_joints
        self.gain = gain_per_s
        self.pb = base_pb2 or _import_base_pb2()
        self.fault: str | None = None

    def _feedback(self) -> tuple[np.ndarray, np.ndarray]:
        fb = self.cyclic.RefreshFeedback()
        act = list(fb.actuators)[: self.n_joints]
        q = np.radians(_wrap_deg([a.position for a in act]))
        qd = np.radians([a.velocity for a in act])
        return q, qd

    def send_target(self, q: np.ndarray, qd: np.ndarray) -> None:
        if self.fault is not None:
            raise ArmFault(f"Kinova is faulted ({self.fault})")
        q_now, _ = self._feedback()
        err = (np.asarray(q, float) - q_now + math.pi) % (2 * math.pi) - math.pi
        cmd_deg_s = np.degrees(np.asarray(qd, float) + self.gain * err)
        speeds = self.pb.JointSpeeds()
        for i, v in enumerate(cmd_deg_s):
            js = speeds.joint_speeds.add()
            js.joint_identifier = i
            js.value = float(v)
            js.duration = 0
        try:
            self.base.SendJointSpeedsCommand(speeds)
        except Exception as e:  # Kortex raises KServerException
            self.fault = f"{type(e).__name__}: {e}"
            raise ArmFault(f"Kinova refused the speed command: {self.fault}") from None

    def read_state(self) -> ArmState:
        q, qd = self._feedback()
        return ArmState(self.clock.now(), q, qd, self.fault)

    def stop(self) -> None:
        self.base.Stop()
