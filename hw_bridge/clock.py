"""Clocks for the control loop: a steady monotonic clock (hardware, benchmark) and a stepped
simulated clock (fast tests).

Watchdogs compare times of ONE clock: the streamer, its watchdogs and the simulated devices'
dead-man timers all read the same clock object, never wall time.
"""
from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Current time, s (monotonic)."""

    def sleep_until(self, t_s: float) -> None:
        """Block until now() >= t_s."""

    def wait(self, event: threading.Event, timeout_s: float, pump: Callable[[float], None] | None = None) -> bool:
        """Wait for an event for at most timeout_s of this clock; True if it was set. With
        ``pump`` (callable(timeout_s) that receives what sets the event, e.g. the bus endpoint's
        poll) the waiting thread does the receiving itself."""


class MonotonicClock:
    """``time.monotonic`` with a sleep that polls the last ``spin_s`` for a precise wake-up.

    ``time.sleep`` alone wakes 50-100 us late on a loaded Linux box; polling the tail trades a
    little CPU (spin_s per cycle) for a tighter wake-up. The poll calls ``time.sleep(0)``, which
    releases the GIL: a bare busy loop would hold it and starve the bus threads that must deliver
    this cycle's F/T reply.
    """

    def __init__(self, spin_s: float = 2e-4):
        self.spin_s = spin_s

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t_s: float) -> None:
        rest = t_s - time.monotonic()
        if rest > self.spin_s:
            time.sleep(rest - self.spin_s)
        while time.monotonic() < t_s:
            time.sleep(0)

    def wait(self, event: threading.Event, timeout_s: float, pump: Callable[[float], None] | None = None) -> bool:
        if pump is None:
            return event.wait(max(timeout_s, 0.0))
        deadline = time.monotonic() + max(timeout_s, 0.0)
        while not event.is_set():
            rest = deadline - time.monotonic()
            if rest <= 0:
                return event.is_set()
            pump(rest)
        return True


class SimClock:
    """A clock that jumps: ``sleep_until`` sets the time and runs the registered tickers (the
    simulated devices) at it, so a test runs faster than real time with the same logic.

    ``wait`` runs the tickers at the current time (the devices answer what was sent), then
    waits a little real time for the reply to travel through the bus threads; simulated time
    does not move during a wait (an ideal, zero-latency bus).
    """

    def __init__(self, t0_s: float = 0.0, real_wait_s: float = 0.02):
        self._t = t0_s
        self.real_wait_s = real_wait_s
        self._tickers: list[Callable[[float], None]] = []

    def add_ticker(self, fn: Callable[[float], None]) -> None:
        self._tickers.append(fn)

    def now(self) -> float:
        return self._t

    def _tick(self) -> None:
        for fn in self._tickers:
            fn(self._t)

    def sleep_until(self, t_s: float) -> None:
        if t_s > self._t:
            self._t = t_s
        self._tick()

    def wait(self, event: threading.Event, timeout_s: float, pump: Callable[[float], None] | None = None) -> bool:
        if event.is_set():
            return True
        self._tick()
        # Replies cross the bus (and without a pump a python-can Notifier thread): give them
        # real time to arrive.
        deadline = time.monotonic() + self.real_wait_s
        while time.monotonic() < deadline:
            if pump is not None:
                pump(0.0005)
                if event.is_set():
                    return True
            elif event.wait(0.0005):
                return True
            self._tick()
        return event.is_set()
