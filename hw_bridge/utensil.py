"""Host-side client of the two utensil axes (ODrive CAN Simple nodes): setpoints, Estop, and the
heartbeat / encoder state that the stop monitor supervises."""
from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import can
import numpy as np

from . import odrive as od
from .clock import Clock
from .errors import FrameError, ReplyTimeout
from .odrive import AxisState, NodeIds


@dataclass(frozen=True, eq=False)
class UtensilStatus:
    """hb_age_s (2,) s since each axis' last heartbeat (inf before the first); axis_error (2,);
    axis_state (2,); pos_rad (2,) last encoder estimates."""

    hb_age_s: tuple[float, float]
    axis_error: tuple[int, int]
    axis_state: tuple[int, int]
    pos_rad: tuple[float, float]


class UtensilLink(Protocol):
    """What the streamer and the stop monitor use of a utensil driver, whatever its link
    (:class:`UtensilClient` on CAN, :class:`hw_bridge.dxl_utensil.DynamixelUtensil` on serial,
    :class:`hw_bridge.dxl_process.DynamixelUtensilProcess` on serial from a process of its own)."""

    @property
    def error(self) -> str | None:
        """A sticky link error (a bad frame, a corrupt packet, a vanished port), or None."""

    def status(self) -> UtensilStatus: ...

    def set_position(self, q_rad: np.ndarray, qd_rad_s: np.ndarray) -> None: ...

    def estop(self) -> None: ...


class UtensilClient:
    """Args:
        send: callable(msg) sending on the bridge bus (logged).
        clock: the bridge clock.
        node_ids: (pitch node, roll node).
        rad_per_turn: joint radians per motor turn (2 pi for a direct drive).
        send_many: optional callable(list of msgs) sending frames that go out together (a
            cycle's two setpoints; :meth:`hw_bridge.bridge.BusEndpoint.send_many`); default:
            ``send`` for each.
    """

    def __init__(self, send, clock: Clock, node_ids: tuple[int, int] = (1, 2), rad_per_turn: float = 2 * math.pi,
                 send_many=None):
        self._send = send
        self._send_many = send_many
        self.clock = clock
        self.nodes = tuple(NodeIds(n) for n in node_ids)
        self.k = rad_per_turn
        self._lock = threading.Lock()
        self._hb_t: list[float | None] = [None, None]  # clock time of each axis' last heartbeat
        self._hb = [od.Heartbeat(0, AxisState.UNDEFINED), od.Heartbeat(0, AxisState.UNDEFINED)]
        self._pos = [0.0, 0.0]
        self.error: str | None = None
        self._heard = threading.Event()  # set by every heartbeat (arming waits on it)
        self.pump: Callable[[float], None] | None = None  # see FtClient.pump

    def on_message(self, msg: can.Message) -> None:
        for i, n in enumerate(self.nodes):
            cmd = n.cmd_of(msg.arbitration_id)
            if cmd is None:
                continue
            try:
                if cmd == od.CMD_HEARTBEAT:
                    hb = od.decode_heartbeat(n, msg)
                    with self._lock:
                        self._hb[i], self._hb_t[i] = hb, self.clock.now()
                    self._heard.set()
                elif cmd == od.CMD_ENCODER_ESTIMATES:
                    e = od.decode_encoder_estimates(n, msg)
                    with self._lock:
                        self._pos[i] = e.pos_turns * self.k
            except FrameError as e:
                if self.error is None:
                    self.error = str(e)

    def status(self) -> UtensilStatus:
        now = self.clock.now()
        with self._lock:
            (t0, t1), (h0, h1), (p0, p1) = self._hb_t, self._hb, self._pos
            return UtensilStatus((math.inf if t0 is None else now - t0, math.inf if t1 is None else now - t1),
                                 (h0.axis_error, h1.axis_error), (int(h0.axis_state), int(h1.axis_state)), (p0, p1))

    def arm(self, hold_rad: np.ndarray, timeout_s: float = 0.5) -> None:
        """Clear errors, enter closed-loop control holding ``hold_rad`` (2,) rad, and wait for both
        heartbeats to report it (the hold setpoints keep the axes' watchdogs fed meanwhile).

        Raises:
            ReplyTimeout: an axis did not report CLOSED_LOOP_CONTROL within timeout_s.
        """
        for n in self.nodes:
            self._send(od.encode_clear_errors(n))
            self._send(od.encode_set_axis_state(n, AxisState.CLOSED_LOOP_CONTROL))
        with self._lock:
            self._hb_t = [None, None]
        t_end = self.clock.now() + timeout_s
        while self.clock.now() < t_end:
            s = self.status()
            if all(st == AxisState.CLOSED_LOOP_CONTROL and a < math.inf for st, a in zip(s.axis_state, s.hb_age_s, strict=True)):
                return
            self._heard.clear()
            self.set_position(hold_rad, np.zeros(2))
            # Heartbeats reach us through the bus's receive thread: give it (real) time to hand
            # them over before the clock moves on (a stepped clock would otherwise run out its
            # timeout before the thread has run once).
            self.clock.wait(self._heard, 0.005, self.pump)
            self.clock.sleep_until(self.clock.now() + 0.005)
        raise ReplyTimeout(f"utensil axes did not enter closed loop within {timeout_s} s: {self.status()}")

    def set_position(self, q_rad: np.ndarray, qd_rad_s: np.ndarray) -> None:
        """Position setpoints (2,) rad with velocity feed-forward (2,) rad/s for pitch and roll."""
        msgs = [od.encode_input_pos(n, od.InputPos(float(q_rad[i]) / self.k, float(qd_rad_s[i]) / self.k))
                for i, n in enumerate(self.nodes)]
        if self._send_many is not None:
            self._send_many(msgs)
        else:
            for m in msgs:
                self._send(m)

    def estop(self) -> None:
        for n in self.nodes:
            self._send(od.encode_estop(n))
