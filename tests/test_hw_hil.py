"""Hardware in the loop on the virtual bus: a push that meets the wall ends its phase and retreats;
the same wall in the MuJoCo-contact and the recorded-wrench source; every fault ends in a safety
stop within its detection window with the flight record written and nothing lost from the logs;
limit and STOP-frame stops through the whole streamer. Stepped clock (faster than real time)."""
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from hw_bridge.errors import FaultActive
from hw_bridge.faults import EXPECTED_CAUSE, FAULTS
from hw_bridge.hil import HilWorld, default_wall_at_m, prepare, run_once, tip_in_plate
from hw_bridge.protocol import StopCause, StopFrame
from hw_bridge.replay import replay
from hw_bridge.sim.wrench import synthesize_wall_push_series
from hw_bridge.stop_logic import StopKind
from hw_bridge.streamer import Stage


@pytest.fixture(scope="module")
def push():
    robot, plan, rep = prepare("franka_panda", "push_pos_x")
    assert rep.feasible
    return robot, plan, rep.trajectory


@pytest.fixture(scope="module")
def nominal(push, tmp_path_factory):
    robot, plan, traj = push
    wall = default_wall_at_m(robot, plan)
    return wall, run_once(robot, plan, traj, wall_at_m=wall, log_dir=tmp_path_factory.mktemp("hil") / "nominal")


def test_push_meets_the_wall_ends_the_phase_and_retreats(push, nominal):
    robot, plan, traj = push
    wall, run = nominal
    r = run.result
    assert r.completed and not r.safety_stops
    assert [p["phase_name"] for p in r.phase_stops] == ["push"]
    assert r.phase_stops[0]["force_n"] >= plan.phases[1].end_force_n
    tip = run.tip_at_phase_stop_m[0]
    # Stopped at the wall: 3 N into a 1000 N/m food block is 3 mm, less the millimetre by which
    # the tines touch it before the tip point does; well short of where the push was planned to end.
    assert wall + 0.001 < tip[0] < wall + 0.004
    assert tip[0] < plan.phases[1].tip_pos_m[-1, 0] - 0.03
    # The retreat ran from where the push stopped: it ends lifted about 5 cm and 1 cm back from
    # there (the planned retreat's displacement, approximately: the offset is in joint space),
    # not at the retreat's planned end beyond the wall.
    last = json.loads((Path(run.log_dir) / "cycles.jsonl").read_text().splitlines()[-1])
    end = tip_in_plate(robot, last["sp_q"])
    assert end[0] == pytest.approx(tip[0] - 0.01, abs=0.005)
    assert end[2] - tip[2] > 0.04
    assert all(v for k, v in run.checks.items())
    # every cycle's time is split into its stages (the bench's "where the time goes")
    assert r.stage_us.shape == (r.cycles, len(Stage)) and np.all(r.stage_us >= 0)
    assert np.allclose(r.stage_us.sum(axis=1), r.busy_us, rtol=1e-9, atol=1e-3)
    assert np.all(r.work_us() <= r.busy_us) and np.allclose(r.work_us(), r.busy_us - r.stage_us[:, Stage.FT_WAIT])


def test_same_wall_with_a_recorded_wrench_series(push, nominal):
    """The recorded source gets a SYNTHESIZED series (a spring at the wall along the nominal
    push), standing in for the mpm engine's fork wrench; both stop the push at the same wall."""
    robot, plan, traj = push
    wall, mj = nominal
    series = synthesize_wall_push_series(robot, traj, plan, wall)
    rec = run_once(robot, plan, traj, ft_source=series, max_duration_s=12.0)
    assert [p["phase_name"] for p in rec.result.phase_stops] == ["push"]
    assert not rec.result.safety_stops
    x_mj, x_rec = mj.tip_at_phase_stop_m[0][0], rec.tip_at_phase_stop_m[0][0]
    # MuJoCo's contact is with the tines' geometry, the synthetic spring with the tip point.
    assert abs(x_mj - x_rec) < 0.003
    assert x_rec - wall == pytest.approx(plan.phases[1].end_force_n / 1000.0, abs=0.001)


# notifier_death kills python-can's Notifier thread on purpose: pytest reports that thread's exception.
@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
@pytest.mark.parametrize("fault", FAULTS)
def test_every_fault_ends_in_a_safe_stop(push, fault, tmp_path):
    robot, plan, traj = push
    run = run_once(robot, plan, traj, fault=fault, fault_at_s=0.1, log_dir=tmp_path / fault)
    r = run.result
    assert r.safety_stops and r.safety_stops[0]["cause"] == EXPECTED_CAUSE[fault]
    assert run.checks["within_window"], run.checks  # the same or the next cycle after the criterion
    assert run.checks["cycles_logged"] and run.checks["frames_logged"]
    assert r.flight_records and (tmp_path / fault / "summary.json").is_file()
    rep = replay(tmp_path / fault)
    assert rep.same and rep.can_log_complete
    assert rep.stops[0] == (r.safety_stops[0]["cycle"], StopKind.SAFETY_STOP, EXPECTED_CAUSE[fault])
    assert rep.decisions[0] == (r.safety_stops[0]["cycle"], "safety_stop", EXPECTED_CAUSE[fault].label)
    # The session summary keeps the log's labels.
    summary = json.loads((tmp_path / fault / "summary.json").read_text())
    assert summary["safety_stops"][0]["cause"] == EXPECTED_CAUSE[fault].label
    if fault == "force_spike":
        assert run.stop_latency_ms is not None and run.stop_latency_ms < 50.0


def _limit_run(push, joint_offset=None, speed=False):
    robot, plan, traj = push
    q, qd = traj.q.copy(), traj.qd.copy()
    k0 = 100
    if speed:
        qd[k0:, 0] = robot.limits.velocity[0] * 1.2
    else:
        # Drive joint 4 (upper limit -0.0698 rad) past its limit at 1 rad/s after 0.5 s.
        j = 3
        ramp = np.clip((traj.t - traj.t[k0]), 0, None) * 1.0
        q[:, j] = np.minimum(q[:, j] + ramp, robot.limits.position_max[j] + 0.05)
    return run_once(robot, plan, dataclasses.replace(traj, q=q, qd=qd), max_duration_s=3.0)


def test_joint_limit_about_to_be_violated_stops_before_it_is(push):
    robot, _, _ = push
    run = _limit_run(push)
    s = run.result.safety_stops[0]
    assert s["cause"] is StopCause.JOINT_LIMIT
    assert "joint 3" in s["detail"]


def test_speed_limit_stops(push):
    run = _limit_run(push, speed=True)
    assert run.result.safety_stops[0]["cause"] is StopCause.SPEED_LIMIT


def test_stop_frame_from_another_node_stops_everything(push):
    robot, plan, traj = push
    from hw_bridge.clock import SimClock
    from hw_bridge.executor import PlanExecutor, phase_specs
    from hw_bridge.stop_logic import MonitorConfig, StopMonitor
    from hw_bridge.streamer import StreamConfig, Streamer

    clock = SimClock()
    world = HilWorld(robot, plan, traj, clock)
    try:
        world.start()
        lim = robot.limits
        ex = PlanExecutor(traj, phase_specs(plan, traj), lim.acceleration, lim.jerk, 0.002)
        mon = StopMonitor(MonitorConfig(), lim.position_min, lim.position_max, lim.velocity)

        def on_cycle(k, t):
            if k == 50:  # an operator's e-stop node on the same bus
                world.dev_bus.send(StopFrame(StopCause.OPERATOR, 0x33).encode())

        ep, sent = world.endpoint, []
        broadcast_stop, heartbeat = ep.broadcast_stop, ep.heartbeat
        ep.broadcast_stop = lambda cause: (sent.append(("stop", cause)), broadcast_stop(cause))
        ep.heartbeat = lambda state, cause: (sent.append(("hb", cause)), heartbeat(state, cause))
        res = Streamer(ex, world.ft, world.utensil, world.arm, ep, mon, clock, StreamConfig(),
                       on_cycle=on_cycle).run()
        s = res.safety_stops[0]
        assert s["cause"] is StopCause.STOP_FRAME and 50 <= s["cycle"] <= 52
        assert "cause operator, code 13" in s["detail"]
        assert res.decisions[s["cycle"]] == (s["cycle"], StopKind.SAFETY_STOP, StopCause.STOP_FRAME)
        assert mon.fault.kind is StopKind.SAFETY_STOP and mon.fault.cause is StopCause.STOP_FRAME
        # The STOP broadcast and every heartbeat after it carry the enum, not its name.
        assert [c for what, c in sent if what == "stop"] == [StopCause.STOP_FRAME]
        after = sent[[what for what, _ in sent].index("stop"):]
        assert {c for what, c in after if what == "hb"} == {StopCause.STOP_FRAME}
        assert all(type(c) is StopCause for _, c in sent)
        assert all(a.state == 1 for a in world.axes)  # the STOP frame disarmed the axes too
        assert mon.fault is not None  # sticky: a new stream is refused until it is cleared
        with pytest.raises(FaultActive, match="'stop_frame' .* is not cleared"):
            Streamer(PlanExecutor(traj, phase_specs(plan, traj), lim.acceleration, lim.jerk, 0.002), world.ft,
                     world.utensil, world.arm, world.endpoint, mon, clock, StreamConfig()).run()
    finally:
        world.close()


@pytest.mark.parametrize("robot_name", ["kinova_gen3_6dof", "kinova_gen3_7dof", "ur5"])
def test_push_phase_stop_on_the_other_robots(robot_name):
    """Slower jerk limits (40-50 rad/s^3) brake over ~2.5 mm of tip travel after the phase stop:
    the food block's compliance keeps that under the push's 15 N limit."""
    robot, plan, rep = prepare(robot_name, "push_neg_y")
    assert rep.feasible
    wall = default_wall_at_m(robot, plan)
    run = run_once(robot, plan, rep.trajectory, wall_at_m=wall)
    assert run.result.completed and not run.result.safety_stops
    assert [p["phase_name"] for p in run.result.phase_stops] == ["push"]
    assert -run.tip_at_phase_stop_m[0][1] == pytest.approx(wall + 0.002, abs=0.0015)


def test_an_arm_that_faults_is_stopped_on_its_own_side(push):
    robot, plan, traj = push
    from hw_bridge.arm.base import ArmFault, ArmState
    from hw_bridge.clock import SimClock
    from hw_bridge.executor import PlanExecutor, phase_specs
    from hw_bridge.stop_logic import MonitorConfig, StopMonitor
    from hw_bridge.streamer import StreamConfig, Streamer

    class ReflexArm:
        """The MuJoCo arm until a (Franka-like) reflex at target 50; then it refuses targets."""

        def __init__(self, inner):
            self.inner, self.n_joints, self.sent, self.stops = inner, inner.n_joints, 0, 0

        def send_target(self, q, qd):
            self.sent += 1
            if self.sent > 50:
                raise ArmFault("cartesian_reflex")
            self.inner.send_target(q, qd)

        def read_state(self):
            s = self.inner.read_state()
            return ArmState(s.t_s, s.q, s.qd, "cartesian_reflex" if self.sent > 50 else None)

        def stop(self):
            self.stops += 1

    clock = SimClock()
    world = HilWorld(robot, plan, traj, clock)
    try:
        world.start()
        lim = robot.limits
        arm = ReflexArm(world.arm)
        res = Streamer(PlanExecutor(traj, phase_specs(plan, traj), lim.acceleration, lim.jerk, 0.002), world.ft,
                       world.utensil, arm, world.endpoint,
                       StopMonitor(MonitorConfig(), lim.position_min, lim.position_max, lim.velocity), clock,
                       StreamConfig()).run()
        assert res.safety_stops[0]["cause"] is StopCause.ARM_FAULT and res.safety_stops[0]["cycle"] == 51
        assert arm.stops == 1  # once, however many brake setpoints it refused
        assert all(a.state == 1 for a in world.axes)  # utensil Estopped
    finally:
        world.close()


def test_a_wrist_setpoint_beyond_the_utensil_speed_in_force_stops(push):
    # the utensil's roll streamed at 1.2 rad/s: beyond FLAIR's 1.0 rad/s cap (the default limits)
    # it is refused with a safety stop; with the drives' limit in force (8.4 rad/s) it streams
    import robots

    robot, plan, traj = push
    qd = traj.qd.copy()
    qd[100:, -1] = 1.2
    fast = dataclasses.replace(traj, qd=qd)
    run = run_once(robot, plan, fast, max_duration_s=3.0)
    s = run.result.safety_stops[0]
    assert s["cause"] is StopCause.SPEED_LIMIT and f"joint {robot.limits.velocity.size - 1} " in s["detail"]
    assert "beyond 1.000 rad/s" in s["detail"]
    drive = robots.load("franka_panda", utensil_speed="drive")
    run = run_once(drive, plan, fast, max_duration_s=3.0)
    assert not run.result.safety_stops


def test_a_busy_waiting_bridge_is_refused_where_it_cannot_run(push, monkeypatch):
    import os

    from hw_bridge.errors import ConfigError

    robot, plan, traj = push
    with pytest.raises(ConfigError, match="real-time run"):
        run_once(robot, plan, traj, busy_wait=True)  # a stepped clock never waits
    if hasattr(os, "SCHED_FIFO"):
        # refused before any device process starts: a real-time thread that never blocks
        monkeypatch.setattr(os, "sched_getscheduler", lambda pid: os.SCHED_FIFO)
        monkeypatch.setattr("hw_bridge.hil.HilWorld", None)  # would fail if it got that far
        with pytest.raises(ConfigError, match="SCHED_FIFO"):
            run_once(robot, plan, traj, realtime=True, busy_wait=True)
