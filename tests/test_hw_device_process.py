"""The simulated devices in their own process (real-time HIL), and the buses under them: the UDP
bus that crosses processes and the in-process loopback bus without python-can's deep copies."""
from __future__ import annotations

import can
import numpy as np
import pytest

from hw_bridge.arm.udp_arm import ArmLinkError, UdpArm
from hw_bridge.backends import FtBackend, UtensilBackend
from hw_bridge.clock import SimClock
from hw_bridge.errors import ConfigError
from hw_bridge.faults import EXPECTED_CAUSE, FaultyBus
from hw_bridge.hil import HilWorld, default_wall_at_m, run_once
from hw_bridge.protocol import StopCause
from hw_bridge.sim.bus import loopback_bus
from hw_bridge.sim.device_process import DeviceProcess, DeviceProcessError, DeviceSpec
from hw_bridge.sim.udp_bus import UdpBus, decode_frame, decode_frames, encode_frame


def _undisturbed(run_fn, tries: int = 5):
    """A real-time run that the machine did not stall: a run stopped before its fault for lost
    real time (overrun), a stale F/T, the arm's dead-man (20 ms stalls of a loaded test machine,
    in the bridge's process or the devices') or the utensil's heartbeat (150 ms without a servo
    read, the pty's servos starved in the device process) is run again, up to ``tries`` times;
    the behaviour is asserted on the run that was not disturbed."""
    timing = {StopCause.OVERRUN, StopCause.FT_STALE, StopCause.ARM_FAULT, StopCause.UTENSIL_HEARTBEAT}
    for _ in range(tries):
        run = run_fn()
        stops = run.result.safety_stops
        stalled = stops and stops[0]["cause"] in timing and (run.fault_cycle is None or stops[0]["cycle"] < run.fault_cycle)
        if not stalled:
            return run
    return run


def test_udp_bus_carries_every_field_to_every_peer_in_order():
    a, b, c = UdpBus(), UdpBus(), UdpBus()
    try:
        a.add_peer(b.port)
        a.add_peer(c.port)
        sent = [can.Message(arbitration_id=0x7FF, is_extended_id=False, data=b""),
                can.Message(arbitration_id=0x1ABCDEF0, is_extended_id=True, data=bytes(range(8))),
                can.Message(arbitration_id=0x123, is_extended_id=False, is_remote_frame=True, dlc=4),
                can.Message(arbitration_id=0x10, is_extended_id=False, is_fd=True, bitrate_switch=True,
                            data=bytes(range(64)))]
        for m in sent:
            a.send(m)
        for bus in (b, c):
            got = [bus.recv(1.0) for _ in sent]
            assert all(g is not None for g in got)
            for m, g in zip(sent, got, strict=True):
                assert m.equals(g, timestamp_delta=None, check_channel=False), (m, g)
                assert g.is_rx and g.timestamp > 0
        assert a.recv(0.0) is None  # a sender does not hear itself
        assert b.recv(0.01) is None  # nothing more than was sent
    finally:
        for bus in (a, b, c):
            bus.shutdown()
    with pytest.raises(can.CanOperationError):
        a.send(sent[0])


def test_udp_bus_refuses_what_is_no_frame():
    good = encode_frame(can.Message(arbitration_id=1, is_extended_id=False, data=b"\x01\x02"), 1.0)
    with pytest.raises(can.CanOperationError, match="shorter than a frame header"):
        decode_frame(good[:5])
    with pytest.raises(can.CanOperationError, match="payload bytes"):
        decode_frame(good[:-1])
    with pytest.raises(ConfigError, match="not a port"):
        UdpBus(peers=[70000])


def test_udp_bus_sends_a_cycles_frames_in_one_datagram_and_they_arrive_one_by_one_in_order():
    a, b = UdpBus(), UdpBus()
    try:
        a.add_peer(b.port)
        first = [can.Message(arbitration_id=0x20 + i, is_extended_id=False, data=bytes([i] * 8)) for i in range(3)]
        a.send_many(first)
        a.send(can.Message(arbitration_id=0x7, is_extended_id=False, data=b"\x09"))
        got = [b.recv(1.0) for _ in range(4)]
        assert [g.arbitration_id for g in got] == [0x20, 0x21, 0x22, 0x7]
        assert [bytes(g.data) for g in got[:3]] == [bytes([i] * 8) for i in range(3)]
        assert got[0].timestamp == got[2].timestamp  # one write, one stamp
        assert b.recv(0.01) is None
        with pytest.raises(can.CanOperationError, match="at most 16"):
            a.send_many(first * 6)
    finally:
        a.shutdown()
        b.shutdown()


def test_a_datagram_of_frames_cut_short_is_refused():
    one = encode_frame(can.Message(arbitration_id=1, is_extended_id=False, data=b"\x01\x02"), 1.0)
    assert [m.arbitration_id for m in decode_frames(one + one)] == [1, 1]
    with pytest.raises(can.CanOperationError, match="shorter than a frame header"):
        decode_frames(one + one[:5])
    with pytest.raises(can.CanOperationError, match="followed by"):
        decode_frame(one + one)


def test_the_endpoint_logs_every_frame_sent_together_and_falls_back_to_one_by_one():
    """send_many logs each frame (the session's .asc must show both setpoints) and counts them;
    on a bus without send_many (the in-process bus, a real CAN interface) it sends them one by one."""
    from hw_bridge.bridge import BusEndpoint

    class Log(can.Listener):
        def __init__(self):
            self.got = []

        def on_message_received(self, msg):
            self.got.append(msg.arbitration_id)

    msgs = [can.Message(arbitration_id=0x2C, is_extended_id=False, data=bytes(8)),
            can.Message(arbitration_id=0x4C, is_extended_id=False, data=bytes(8))]
    rx = UdpBus()
    tx = UdpBus(peers=[rx.port])
    faulty = FaultyBus(tx, SimClock())
    loop = loopback_bus("lb-many")
    for bus in (faulty, loop):
        log = Log()
        ep = BusEndpoint(bus, [], log=log)
        try:
            ep.send_many(msgs)
            assert log.got == [0x2C, 0x4C] and ep.tx == 2
        finally:
            ep.close()
    assert [rx.recv(1.0).arbitration_id for _ in range(2)] == [0x2C, 0x4C]
    for bus in (faulty, rx, loop):
        bus.shutdown()


def test_loopback_bus_gives_each_receiver_its_own_frame():
    tx, r1, r2 = loopback_bus("lb-test"), loopback_bus("lb-test"), loopback_bus("lb-test")
    try:
        tx.send(can.Message(arbitration_id=5, is_extended_id=False, data=b"\x01\x02\x03"))
        m1, m2 = r1.recv(1.0), r2.recv(1.0)
        assert m1 is not None and m2 is not None and m1 is not m2
        m1.data[0] = 0xFF  # a receiver that edits its frame (a corrupting fault) changes nobody else's
        assert bytes(m2.data) == b"\x01\x02\x03" and m1.is_rx and m2.channel == "lb-test"
        assert tx.recv(0.0) is None
    finally:
        for bus in (tx, r1, r2):
            bus.shutdown()


def test_a_udp_arm_with_nobody_listening_says_so():
    silent = UdpBus()  # a bound port that never answers
    try:
        with pytest.raises(ArmLinkError, match="no state from the arm"):
            UdpArm(7, silent.port, first_state_timeout_s=0.2)
    finally:
        silent.shutdown()


def test_a_device_process_that_cannot_start_says_why(push):
    robot, plan, traj = push
    spec = DeviceSpec("no_such_robot", plan, tuple(traj.q[0]), "mujoco", None, None, FtBackend.ATI_CAN, 0, ())
    with pytest.raises(DeviceProcessError, match="no_such_robot"):
        DeviceProcess(spec)


def test_device_process_is_refused_where_it_cannot_work(push):
    robot, plan, traj = push
    with pytest.raises(ConfigError, match="stepped"):
        HilWorld(robot, plan, traj, SimClock(), device_process=True)


def test_devices_in_their_own_process_stop_the_push_at_the_wall(push):
    """The real-time run with the devices in a child process: the push ends on its force at the
    wall (3 N into the 1000 N/m block), the retreat runs, nothing is stopped for safety."""
    robot, plan, traj = push
    wall = default_wall_at_m(robot, plan)
    run = _undisturbed(lambda: run_once(robot, plan, traj, realtime=True, rate_hz=250.0, wall_at_m=wall,
                                        max_duration_s=12.0))
    r = run.result
    assert r.completed and not r.safety_stops, [(x["cause"], x["detail"], x["t_run_s"]) for x in r.safety_stop_records()]
    assert [p["phase_name"] for p in r.phase_stops] == ["push"]
    tip = run.tip_at_phase_stop_m[0]
    assert wall + 0.001 < tip[0] < wall + 0.006  # real time: a cycle or two of travel more than stepped


@pytest.mark.parametrize("fault", ["force_spike", "utensil_fault", "ft_silence"])
def test_device_faults_reach_the_device_process_and_end_in_their_stop(push, fault):
    robot, plan, traj = push
    run = _undisturbed(lambda: run_once(robot, plan, traj, realtime=True, rate_hz=250.0, fault=fault, fault_at_s=0.2,
                                        max_duration_s=3.0))
    stops = run.result.safety_stops
    assert stops and stops[0]["cause"] is EXPECTED_CAUSE[fault], run.result.safety_stop_records()
    assert run.checks["after_fault"], run.checks


def test_a_bad_wrench_source_is_refused_before_a_device_process_starts(push):
    robot, plan, traj = push
    from hw_bridge.clock import MonotonicClock

    with pytest.raises(ConfigError, match="allowed 'mujoco'"):
        HilWorld(robot, plan, traj, MonotonicClock(), ft_source="nope", device_process=True)
    with pytest.raises(ConfigError, match="must be"):
        HilWorld(robot, plan, traj, MonotonicClock(), ft_source=np.zeros((3, 4)), device_process=True)


def test_the_dynamixel_servos_run_in_the_device_process_behind_a_pseudo_terminal(push):
    """FLAIR's devices (a Net F/T, two Dynamixel servos) in real time: the servos answer on a
    pty from the device process, as real ones behind their USB adapter; the push ends at the
    wall, and a servo's lost heartbeat ends in its stop."""
    robot, plan, traj = push
    wall = default_wall_at_m(robot, plan)
    kw = dict(realtime=True, rate_hz=250.0, ft_backend=FtBackend.NETFT, utensil_backend=UtensilBackend.DYNAMIXEL)
    run = _undisturbed(lambda: run_once(robot, plan, traj, wall_at_m=wall, max_duration_s=12.0, **kw))
    r = run.result
    assert r.completed and not r.safety_stops, [(x["cause"], x["detail"], x["t_run_s"]) for x in r.safety_stop_records()]
    assert [p["phase_name"] for p in r.phase_stops] == ["push"]
    run = _undisturbed(lambda: run_once(robot, plan, traj, fault="utensil_heartbeat_loss", fault_at_s=0.2,
                                        max_duration_s=3.0, **kw))
    stops = run.result.safety_stops
    assert stops and stops[0]["cause"] is StopCause.UTENSIL_HEARTBEAT and run.checks["after_fault"]


def test_a_vanished_serial_port_is_a_sticky_utensil_error_not_a_dead_thread():
    # a USB serial adapter pulled mid-run: pyserial raises in the worker; the error must reach
    # the stop monitor (utensil_error) instead of killing the worker's thread with a traceback
    import time

    from hw_bridge.clock import MonotonicClock
    from hw_bridge.dxl_utensil import DynamixelUtensil, open_port
    from hw_bridge.sim.dynamixel import PtyServos, servo_pair

    servos = PtyServos(servo_pair((0.0, 0.0)))
    u = DynamixelUtensil(open_port(servos.path), MonotonicClock())
    try:
        u.arm([0.0, 0.0])
        assert u.error is None
        servos.stop()  # the other side of the port is gone
        t_end = time.monotonic() + 2.0
        while u.error is None and time.monotonic() < t_end:
            u.set_position([0.0, 0.0], [0.0, 0.0])
            time.sleep(0.005)
        assert u.error is not None and "serial port" in u.error
    finally:
        u.close()


@pytest.fixture(scope="module")
def push():
    from hw_bridge.hil import prepare

    robot, plan, rep = prepare("franka_panda", "push_pos_x")
    assert rep.feasible
    return robot, plan, rep.trajectory


def test_udp_arm_follows_targets_and_reports_faults(push):
    """The arm over UDP: a target moves the simulated arm, and after the arm's dead-man has
    tripped (no targets for 20 ms) the next target is refused with the arm's fault."""
    from hw_bridge.arm.base import ArmFault

    robot, plan, traj = push
    spec = DeviceSpec(robot.name, plan, tuple(traj.q[0]), "mujoco", None, None, FtBackend.ATI_CAN, 0, ())
    dp = DeviceProcess(spec)
    try:
        arm = UdpArm(robot.n_arm, dp.arm_port)
        q = np.asarray(traj.q[0][: robot.n_arm]) + 0.01
        import time

        arm.send_target(q, np.zeros(robot.n_arm))
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline and not np.allclose(arm.read_state().q, q):
            time.sleep(0.002)
        assert np.allclose(arm.read_state().q, q)
        time.sleep(0.3)  # no targets: the arm brakes itself and reports it
        with pytest.raises(ArmFault, match="commander lost"):
            arm.send_target(q, np.zeros(robot.n_arm))
        arm.close()
    finally:
        info = dp.close()
    assert info is not None and info["runner_errors"] == [] and info["arm_targets"] == 1


@pytest.mark.parametrize("ft", [FtBackend.ATI_CAN, FtBackend.NETFT])
def test_a_stall_between_the_tare_and_the_stream_does_not_stop_its_first_cycle(push, monkeypatch, ft):
    """The machine stalls 30 ms after the tare (its last reading is then older than the 20 ms
    staleness limit, the ODrive's 50 ms setpoint watchdog not yet out): the stream asks for a
    fresh reading before its first cycle, so it does not stop there on FT_STALE."""
    import time

    robot, plan, traj = push
    start = HilWorld.start

    def start_then_stall(self):
        start(self)
        time.sleep(0.03)

    monkeypatch.setattr(HilWorld, "start", start_then_stall)
    run = _undisturbed(lambda: run_once(robot, plan, traj, realtime=True, rate_hz=250.0, max_duration_s=0.3,
                                        ft_backend=ft))
    first = run.result.safety_stops[:1]
    assert not (first and first[0]["cycle"] == 0), run.result.safety_stop_records()
    assert run.result.cycles > 10
