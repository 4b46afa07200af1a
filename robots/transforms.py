"""Rigid transforms (numpy): the one small type robots use for frames."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skills.geometry import matrix_from_quat, quat_from_matrix, rot_x, rot_z  # noqa: F401 (re-exported)


def rot_rpy(rpy: np.ndarray) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw -> (3, 3): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = np.asarray(rpy, dtype=float)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


@dataclass(frozen=True, eq=False)
class Transform:
    """A rigid transform: rotation R (3, 3) and translation p (3,), metres."""

    R: np.ndarray
    p: np.ndarray

    @staticmethod
    def identity() -> Transform:
        return Transform(np.eye(3), np.zeros(3))

    @staticmethod
    def from_xyz_rpy(xyz, rpy) -> Transform:
        return Transform(rot_rpy(rpy), np.asarray(xyz, dtype=float))

    @staticmethod
    def from_pos_quat(pos, quat) -> Transform:
        return Transform(matrix_from_quat(quat), np.asarray(pos, dtype=float))

    @staticmethod
    def from_matrix(T: np.ndarray) -> Transform:
        return Transform(np.asarray(T)[:3, :3].copy(), np.asarray(T)[:3, 3].copy())

    def __matmul__(self, other: Transform) -> Transform:
        return Transform(self.R @ other.R, self.R @ other.p + self.p)

    def inverse(self) -> Transform:
        return Transform(self.R.T, -self.R.T @ self.p)

    def apply(self, pts: np.ndarray) -> np.ndarray:
        return np.asarray(pts) @ self.R.T + self.p

    @property
    def quat(self) -> np.ndarray:
        """(4,) (w, x, y, z)."""
        return quat_from_matrix(self.R)

    def matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.R, self.p
        return T
