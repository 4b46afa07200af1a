"""The Dynamixel utensil with its worker in a process of its own (hw_bridge.dxl_process): the child
opens the servos' port (here the simulator's pseudo-terminal, as a USB adapter's tty), follows the
bridge's setpoints, and hands back readings, the Estop, sticky errors and its own death."""
import math
import os
import signal
import time

import numpy as np
import pytest

from hw_bridge import dynamixel as dx
from hw_bridge.clock import MonotonicClock, SimClock
from hw_bridge.dxl_process import DynamixelUtensilProcess
from hw_bridge.errors import BackendUnavailable, ConfigError, ReplyTimeout
from hw_bridge.odrive import AxisState
from hw_bridge.sim.dynamixel import PtyServos, servo_pair


def _until(cond, timeout_s: float = 2.0) -> bool:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(0.005)
    return cond()


@pytest.fixture
def armed():
    servos = PtyServos(servo_pair((0.1, -0.2)))
    u = DynamixelUtensilProcess(servos.path, MonotonicClock())
    try:
        u.arm([0.1, -0.2])
        yield u, servos
    finally:
        u.close()
        servos.stop()


def test_the_child_follows_the_setpoints_and_reports_the_servos(armed):
    u, servos = armed
    s = u.status()
    assert s.axis_state == (AxisState.CLOSED_LOOP_CONTROL, AxisState.CLOSED_LOOP_CONTROL)
    assert s.pos_rad == pytest.approx((0.1, -0.2), abs=2 * dx.PULSE_TO_RAD)
    target = (0.4, -0.5)

    def there():
        u.set_position(np.array(target), np.zeros(2))
        return np.allclose(u.status().pos_rad, target, atol=0.01)

    assert _until(there, 3.0), u.status()
    # what the bridge reads is what the servos in the other process hold
    assert [sv.pos_rad for sv in servos.servos] == pytest.approx(target, abs=0.01)
    r = u.readings()
    assert r.torque_on == (True, True) and r.hardware_error == (0, 0) and r.failed_reads == 0
    assert max(u.status().hb_age_s) < 0.5 and u.error is None


def test_the_estop_turns_both_servos_torque_off(armed):
    u, servos = armed
    u.set_position(np.array([0.6, 0.6]), np.zeros(2))  # moving when the Estop comes
    time.sleep(0.05)
    u.estop()
    assert _until(lambda: not any(sv.torque_on for sv in servos.servos))
    assert _until(lambda: u.status().axis_state == (AxisState.IDLE, AxisState.IDLE))
    held = [sv.pos_rad for sv in servos.servos]
    u.set_position(np.array([0.0, 0.0]), np.zeros(2))  # no setpoint drives a servo after its Estop
    time.sleep(0.1)
    assert [sv.pos_rad for sv in servos.servos] == pytest.approx(held, abs=1e-6)


def test_a_hardware_error_reaches_the_bridge_as_an_axis_error(armed):
    u, servos = armed
    servos.servos[1].inject_fault()  # an overload on the roll servo (it turns its torque off)
    assert _until(lambda: u.status().axis_error[1] & dx.HW_OVERLOAD)
    assert u.status().axis_error[0] == 0


def test_a_corrupt_status_packet_is_a_sticky_error_across_the_processes(armed):
    u, servos = armed
    servos.servos[0].corrupt_next = True
    assert _until(lambda: u.error is not None)
    assert "corrupt" in u.error


def test_a_servo_that_stops_answering_ages_in_the_bridge(armed):
    u, servos = armed
    servos.servos[0].silent = True
    assert _until(lambda: min(u.status().hb_age_s) > 0.1)
    assert u.readings().failed_reads > 0


def test_a_vanished_port_is_a_sticky_error(armed):
    u, servos = armed
    servos.stop()  # the adapter pulled
    assert _until(lambda: u.error is not None)
    assert "serial port" in u.error


def test_a_dead_worker_is_an_error_and_its_servos_go_stale(armed):
    u, _ = armed
    os.kill(u.process.pid, signal.SIGKILL)
    assert _until(lambda: u.error is not None)
    assert "worker process exited" in u.error
    assert min(u.status().hb_age_s) > 0.04


def test_a_servo_that_does_not_answer_fails_the_arming():
    servos = PtyServos(servo_pair())
    servos.servos[1].silent = True
    u = DynamixelUtensilProcess(servos.path, MonotonicClock())
    try:
        with pytest.raises(ReplyTimeout, match="Dynamixel 100"):
            u.arm([0.0, 0.0])
        assert math.isinf(max(u.status().hb_age_s))
    finally:
        u.close()
        servos.stop()
    assert not u.process.is_alive()


def test_bad_settings_are_refused_with_what_is_allowed():
    with pytest.raises(ConfigError, match="MonotonicClock"):
        DynamixelUtensilProcess("/dev/null", SimClock())
    with pytest.raises(BackendUnavailable, match="/dev/no-such-adapter"):
        DynamixelUtensilProcess("/dev/no-such-adapter", MonotonicClock())
    servos = PtyServos(servo_pair())
    try:
        with pytest.raises(ValueError, match="allowed"):
            DynamixelUtensilProcess(servos.path, MonotonicClock(), mode=dx.OperatingMode.POSITION)
    finally:
        servos.stop()
