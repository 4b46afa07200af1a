"""Clocks for the control loop: a steady monotonic clock (hardware, benchmark) and a stepped
simulated clock (fast tests).

Watchdogs compare times of ONE clock: the streamer, its watchdogs and the simulated devices'
dead-man timers all read the same clock object, never wall time.
"""
from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from typing import Protocol

from .errors import ConfigError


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
    little CPU (spin_s per cycle) for a tighter wake-up. The poll calls ``os.sched_yield``, which
    releases the GIL (a bare busy loop would hold it and starve the bus threads that must deliver
    this cycle's F/T reply) and lets other threads of the CPU run. Not ``time.sleep(0)``: on the
    normal scheduler that is a real sleep of the timer slack (~50 us), and the wake-up it polls
    for is as late as the sleep's.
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
            os.sched_yield()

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


class BusyWaitClock(MonotonicClock):
    """A :class:`MonotonicClock` that never blocks: it spins through every sleep and polls every
    wait (the bus with a zero timeout, an event by checking it), so the control thread's core is
    never idle.

    For a bridge on a core of its own (``--pin-cpu``) on the normal scheduler. On a virtual
    machine the cycle after a blocking sleep runs slower (the idle core's wake-up, cold caches);
    spinning keeps the core awake, at the price of the whole core. Each turn of the spin gives
    the interpreter and the CPU away for a moment (``os.sched_yield``, which releases the GIL)
    so the bridge's other threads (a Net F/T receiver, the session log's writer) still run.

    Not under SCHED_FIFO / SCHED_RR: a real-time thread that never blocks keeps the kernel's own
    per-CPU work off its core for as long as it runs (this kernel has no real-time throttling),
    and :meth:`check_scheduler` refuses it.
    """

    def __init__(self) -> None:
        super().__init__(spin_s=float("inf"))  # the whole sleep is the tail that is polled

    @staticmethod
    def check_scheduler() -> None:
        """Raises ConfigError when the calling thread runs under a real-time policy."""
        policy = os.sched_getscheduler(0) if hasattr(os, "sched_getscheduler") else None
        if policy is not None and policy in (getattr(os, "SCHED_FIFO", -1), getattr(os, "SCHED_RR", -1)):
            raise ConfigError("a busy-waiting bridge cannot run under SCHED_FIFO/SCHED_RR: a real-time thread that "
                              "never blocks starves the kernel's per-CPU work on its core; use the busy wait on "
                              "the normal scheduler, or --rt-priority without it")

    def wait(self, event: threading.Event, timeout_s: float, pump: Callable[[float], None] | None = None) -> bool:
        deadline = time.monotonic() + max(timeout_s, 0.0)
        while not event.is_set():
            if time.monotonic() >= deadline:
                return event.is_set()
            if pump is not None:
                pump(0.0)
            else:
                os.sched_yield()  # the thread that sets the event may need this CPU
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
