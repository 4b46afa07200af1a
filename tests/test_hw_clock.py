"""The bridge clocks: the default monotonic clock blocks through most of a sleep, the busy-wait
clock never blocks (it spins and polls), and refuses a real-time scheduling policy."""
import os
import threading
import time

import pytest

from hw_bridge.clock import BusyWaitClock, MonotonicClock
from hw_bridge.errors import ConfigError


def _cpu_share_of_a_sleep(clock: MonotonicClock, seconds: float) -> tuple[float, float]:
    """(the thread's CPU time over the sleep's wall time, how far past the target it returned, s)"""
    t_cpu, t_wall = time.thread_time(), time.monotonic()
    target = t_wall + seconds
    clock.sleep_until(target)
    end = time.monotonic()
    return (time.thread_time() - t_cpu) / (end - t_wall), end - target


def test_the_busy_wait_clock_spins_through_a_sleep_where_the_default_one_blocks():
    busy, late_busy = _cpu_share_of_a_sleep(BusyWaitClock(), 0.1)
    default, late_default = _cpu_share_of_a_sleep(MonotonicClock(), 0.1)
    # both wake at or after the target; the busy one used the CPU all along (less what the
    # scheduler gave other tasks), the default one only for its last spin_s (0.2 ms of 100)
    assert late_busy >= 0 and late_default >= 0
    assert busy > 0.3 > 0.1 > default


def test_the_default_clock_polls_its_tail_on_the_cpu():
    # half of the sleep is the polled tail: on the CPU, not in time.sleep(0), which on the normal
    # scheduler is a sleep of the timer slack each (~12 % of the CPU for the tail)
    share, late = _cpu_share_of_a_sleep(MonotonicClock(spin_s=0.05), 0.1)
    assert late >= 0 and share > 0.2


def test_the_busy_wait_clock_polls_the_pump_without_blocking():
    clock, event, timeouts = BusyWaitClock(), threading.Event(), []

    def pump(timeout_s: float) -> None:
        timeouts.append(timeout_s)
        if len(timeouts) == 5:
            event.set()  # the fifth poll receives the reply

    assert clock.wait(event, 1.0, pump)
    assert timeouts == [0.0] * 5  # never a blocking receive
    timeouts.clear()
    event.clear()
    assert not clock.wait(event, 0.0, lambda t: timeouts.append(t))  # nothing came by the deadline
    assert not clock.wait(threading.Event(), 0.01)


def test_the_busy_wait_clock_sees_an_event_set_by_another_thread():
    clock, event = BusyWaitClock(), threading.Event()
    threading.Timer(0.02, event.set).start()
    assert clock.wait(event, 2.0)


def test_the_busy_wait_clock_refuses_a_real_time_policy(monkeypatch):
    BusyWaitClock.check_scheduler()  # pytest runs on the normal scheduler
    if not hasattr(os, "SCHED_FIFO"):
        pytest.skip("no real-time policies on this platform")
    for policy in (os.SCHED_FIFO, os.SCHED_RR):
        monkeypatch.setattr(os, "sched_getscheduler", lambda pid, p=policy: p)
        with pytest.raises(ConfigError, match="SCHED_FIFO/SCHED_RR"):
            BusyWaitClock.check_scheduler()


def test_the_streamer_refuses_a_busy_wait_clock_under_a_real_time_policy(monkeypatch):
    """Its own check, for a streamer built without run_once: before it touches a device."""
    from types import SimpleNamespace

    from hw_bridge.streamer import Streamer

    if not hasattr(os, "SCHED_FIFO"):
        pytest.skip("no real-time policies on this platform")
    monkeypatch.setattr(os, "sched_getscheduler", lambda pid: os.SCHED_FIFO)
    devices = None  # any use of a device would fail: the check comes first
    s = Streamer(devices, devices, devices, SimpleNamespace(n_joints=7), devices, devices, BusyWaitClock())
    with pytest.raises(ConfigError, match="SCHED_FIFO"):
        s.run()
