"""Forward kinematics from a manufacturer's DH table (the reference the models are checked against)."""
from __future__ import annotations

import numpy as np

from .config import DHTable
from .transforms import Transform


def _standard(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1.0]])


def _modified(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa], [st * sa, ct * sa, ca, d * ca], [0, 0, 0, 1.0]])


def dh_fk(table: DHTable, q: np.ndarray) -> Transform:
    """Flange pose in the base frame for arm joints q (n,), rad, from the DH table.

    Standard: T_i = Rz(theta) Tz(d) Tx(a) Rx(alpha); modified (Craig): Rx(alpha) Tx(a) Rz(theta) Tz(d);
    theta = sign_i * q_i + theta_offset_i (``table.signs``, default +1).
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (len(table.rows),):
        raise ValueError(f"q must have {len(table.rows)} values, got {q.shape}")
    f = _standard if table.convention == "standard" else _modified
    signs = np.ones(len(q)) if table.signs is None else table.signs
    T = table.base.matrix()
    for (off, d, a, alpha), qi, sg in zip(table.rows, q, signs, strict=True):
        T = T @ f(sg * qi + off, d, a, alpha)
    return Transform.from_matrix(T @ table.tool.matrix())
