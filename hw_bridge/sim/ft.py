"""Simulated ATI F/T OEM CAN board: answers gauge and counts-per-unit requests with raw gauges
computed from a wrench source through the inverse calibration, plus a gauge offset (so the host
must tare) and seeded noise (so a frozen sensor is detectable).

Dead-man: a board whose host stops requesting for ``watchdog_s`` flags STATUS_WATCHDOG_RESET and
STATUS_ANY_ERROR in every later reply until re-armed (:meth:`rearm`), so a host that comes back
never silently reads a sensor it lost track of.
"""
from __future__ import annotations

from collections.abc import Callable

import can
import numpy as np

from .. import ati
from ..ati import AtiIds, Calibration


class SimFtSensor:
    """Attributes settable by fault injection: ``stuck`` (raw gauges frozen), ``silent`` (no
    replies), ``spike`` ((t_start_s, t_end_s, wrench (6,)) added to the source)."""

    def __init__(self, wrench_source: Callable[[float], np.ndarray], calibration: Calibration,
                 ids: AtiIds = AtiIds(), bias_counts: np.ndarray | None = None, noise_counts: float = 1.5,
                 watchdog_s: float = 0.1, seed: int = 0):
        self.source = wrench_source
        self.cal = calibration
        self.ids = ids
        rng = np.random.default_rng(seed)
        self._rng = rng
        self.bias_counts = rng.uniform(-400, 400, 6) if bias_counts is None else np.asarray(bias_counts, float)
        self.noise_counts = noise_counts
        self.watchdog_s = watchdog_s
        self.watchdog_tripped = False
        self._last_request_s: float | None = None
        self.stuck = False
        self.silent = False
        self.spike: tuple[float, float, np.ndarray] | None = None
        self._frozen: np.ndarray | None = None
        self.requests = 0
        self.last_wrench = np.zeros(6)

    def rearm(self) -> None:
        """Clear the watchdog flag (what a tare/reset does on the board)."""
        self.watchdog_tripped = False
        self._last_request_s = None

    def _gauges(self, now_s: float) -> np.ndarray:
        w = np.asarray(self.source(now_s), float)
        if self.spike is not None and self.spike[0] <= now_s < self.spike[1]:
            w = w + self.spike[2]
        self.last_wrench = w
        g = self.cal.gauges(w) + self.bias_counts + self._rng.normal(0, self.noise_counts, 6)
        if self.stuck:
            if self._frozen is None:
                self._frozen = np.round(g)
            return self._frozen
        self._frozen = None
        return g

    def handle(self, msg: can.Message, now_s: float) -> list[can.Message]:
        op = self.ids.opcode_of(msg.arbitration_id)
        if op is None or len(msg.data) != 0 or msg.is_extended_id:
            return []  # not a request to this board (replies have data)
        self.requests += 1
        self._last_request_s = now_s
        if self.silent:
            return []
        if op == ati.OP_READ_SG:
            status = (ati.STATUS_WATCHDOG_RESET | ati.STATUS_ANY_ERROR) if self.watchdog_tripped else 0
            return list(ati.encode_gauge_replies(self.ids, status, self._gauges(now_s)))
        if op == ati.OP_COUNTS_PER_UNIT:
            return [ati.encode_counts_reply(self.ids, int(self.cal.counts_per_force), int(self.cal.counts_per_torque))]
        return []

    def tick(self, now_s: float) -> list[can.Message]:
        if self._last_request_s is not None and now_s - self._last_request_s > self.watchdog_s:
            self.watchdog_tripped = True
        return []
