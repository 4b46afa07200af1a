"""Jerk-limited braking (ruckig stop recipe) and the plan executor's phase stops."""
import numpy as np
import pytest

from hw_bridge.executor import DONE, PHASE_BRAKE, SAFETY_BRAKE, STREAM, PhaseSpec, PlanExecutor
from hw_bridge.motion import Brake, JointSetpoint
from robots.timing import JointTrajectory

ACC = np.array([10.0, 10.0])
JERK = np.array([500.0, 500.0])


def test_brake_reaches_rest_within_acceleration_and_jerk_limits():
    dt = 0.001
    b = Brake(JointSetpoint(np.zeros(2), np.array([1.0, -0.3]), np.array([2.0, 0.0])), ACC, JERK, dt)
    qd, qdd = [np.array([1.0, -0.3])], [np.array([2.0, 0.0])]
    for _ in range(2000):
        sp = b.step()
        qd.append(sp.qd)
        qdd.append(sp.qdd)
        if b.finished:
            break
    assert b.finished
    qd, qdd = np.array(qd), np.array(qdd)
    np.testing.assert_array_equal(qd[-1], 0.0)
    assert np.all(np.abs(qdd) <= ACC * 1.001)
    assert np.all(np.abs(np.diff(qdd, axis=0)) / dt <= JERK * 1.01)
    # No synchronization: the slow joint is at rest well before the fast one.
    first_rest = [int(np.argmax(np.abs(qd[:, j]) < 1e-9)) for j in range(2)]
    assert first_rest[1] < first_rest[0]
    assert b.step().q is not None and b.finished  # stays at rest


def test_brake_from_rest_is_finished_at_once():
    b = Brake(JointSetpoint(np.ones(2), np.zeros(2), np.zeros(2)), ACC, JERK, 0.002)
    assert b.finished
    np.testing.assert_array_equal(b.step().q, np.ones(2))


def _traj(T=1.0, dt=0.005):
    """Two joints moving at constant speed 0.1 and 0.2 rad/s: phase 0 [0, 0.5], phase 1 [0.5, 1]."""
    t = np.arange(0, T + 1e-9, dt)
    v = np.array([0.1, 0.2])
    q = t[:, None] * v
    qd = np.tile(v, (len(t), 1))
    return JointTrajectory(t, q, qd, np.zeros_like(q), np.array([0.0, 0.5, 1.0]), q[[0, 100, 200]], np.ones(2), dt)


PHASES = (PhaseSpec("push", 0.0, 0.5, 3.0, 15.0), PhaseSpec("retreat", 0.5, 1.0, None, 20.0))


def test_executor_streams_resampled_at_its_own_rate():
    ex = PlanExecutor(_traj(), PHASES, ACC, JERK, 0.002)
    steps = [ex.step() for _ in range(300)]
    assert steps[0].tau_s == pytest.approx(0.002)
    np.testing.assert_allclose(steps[99].setpoint.q, [0.02, 0.04])  # tau = 0.2
    assert steps[260].phase == 1 and steps[240].phase == 0
    while ex.mode != DONE:
        ex.step()
    np.testing.assert_allclose(ex.last.q, [0.1, 0.2])


def _curved_traj(dt=0.005, T=1.0):
    t = np.arange(0, T + 1e-9, dt)
    q = np.stack([np.sin(3 * t), t ** 3, np.cos(t) - 1], axis=1)
    qd = np.stack([3 * np.cos(3 * t), 3 * t ** 2, -np.sin(t)], axis=1)
    qdd = np.stack([-9 * np.sin(3 * t), 6 * t, -np.cos(t)], axis=1)
    return JointTrajectory(t, q, qd, qdd, np.array([0.0, 0.5, 1.0]), q[[0, 100, 200]], np.ones(3), dt)


@pytest.mark.parametrize("dt", [0.002, 0.001, 0.003])
def test_the_precomputed_setpoints_are_the_interpolation_bit_for_bit(dt):
    """What a cycle looks up is what it would have interpolated, at every time step() reaches;
    and after a phase stop (times off the precomputed ones) it interpolates."""
    phases = (PhaseSpec("a", 0.0, 0.5, None, 15.0), PhaseSpec("b", 0.5, 1.0, None, 20.0))
    ex = PlanExecutor(_curved_traj(), phases, np.full(3, 50.0), np.full(3, 500.0), dt)
    n, before, after = 0, [], []
    while ex.mode == STREAM:
        peek = ex.peek()
        s = ex.step()
        q, qd, qdd = ex._interp(s.tau_s)
        assert np.array_equal(s.setpoint.q, q + ex._offset) and np.array_equal(s.setpoint.qd, qd)
        assert np.array_equal(s.setpoint.qdd, qdd) and np.array_equal(peek.q, s.setpoint.q)
        # looked up (a shared row nobody may change) until the phase stop, interpolated after
        (after if n >= 100 else before).append(s.setpoint.qd.flags.writeable)
        n += 1
        if n == 100:
            ex.phase_stop()
            while ex.mode == PHASE_BRAKE:
                ex.step()
    assert n > 100 and ex.mode == DONE
    assert not any(before) and any(after)


def test_phase_stop_brakes_then_continues_the_next_phase_from_where_it_stopped():
    ex = PlanExecutor(_traj(), PHASES, ACC, JERK, 0.002)
    for _ in range(100):
        ex.step()  # tau = 0.2 in the push
    peek = ex.peek()
    ex.phase_stop()
    assert ex.mode == PHASE_BRAKE and not ex.streaming
    modes = []
    while ex.mode == PHASE_BRAKE:
        modes.append(ex.step().mode)
    rest = ex.last.q.copy()
    assert rest[0] == pytest.approx(0.02, abs=2e-3) and peek.q[0] > 0.02
    assert ex.mode == STREAM and ex.phase == 1 and ex.tau == pytest.approx(0.5)
    s = ex.step()
    # The retreat runs with the offset between the rest point and its planned start.
    np.testing.assert_allclose(s.setpoint.q, rest + np.array([0.1, 0.2]) * 0.002, atol=1e-9)
    while ex.mode != DONE:
        ex.step()
    np.testing.assert_allclose(ex.last.q, rest + np.array([0.05, 0.1]), atol=1e-9)


def test_safety_brake_ends_the_plan():
    ex = PlanExecutor(_traj(), PHASES, ACC, JERK, 0.002)
    for _ in range(50):
        ex.step()
    ex.safety_brake()
    assert ex.mode == SAFETY_BRAKE
    ex.phase_stop()  # ignored while braking for safety
    assert ex.mode == SAFETY_BRAKE
    n = 0
    while ex.mode != DONE:
        ex.step()
        n += 1
    assert 0 < n < 100
    np.testing.assert_array_equal(ex.last.qd, 0.0)
