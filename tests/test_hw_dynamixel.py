"""The Dynamixel utensil backend: the Protocol 2.0 codec (CRC against ROBOTIS's SDK, byte stuffing,
bad CRC), the simulated servos behind a fake serial port driven by the SDK itself, the host driver
(arming, tracking, a hardware error, a servo that stops answering, the Estop), and hardware in the
loop (stepped clock) with the Dynamixel pair (and with the Net F/T: FLAIR's devices together)."""
import json
import math
import time

import numpy as np
import pytest

from hw_bridge import dynamixel as dx
from hw_bridge.backends import FtBackend, UtensilBackend
from hw_bridge.clock import MonotonicClock, SimClock
from hw_bridge.dxl_utensil import DynamixelUtensil, dynamixel_options
from hw_bridge.errors import FrameError, ReplyTimeout
from hw_bridge.faults import expected_cause
from hw_bridge.hil import default_wall_at_m, run_once
from hw_bridge.odrive import AxisState
from hw_bridge.sim.dynamixel import fake_port_handler, servo_pair
from repeat_feeding.cli import main


def test_the_crc_is_the_sdks():
    from dynamixel_sdk import PacketHandler

    ph = PacketHandler(2.0)
    rng = np.random.default_rng(0)
    for n in (1, 7, 40):
        data = bytes(rng.integers(0, 256, n, dtype=np.uint8))
        assert dx.crc16(data) == ph.updateCRC(0, list(data), n)


def test_a_packet_round_trips_with_its_header_pattern_stuffed():
    params = bytes([0x74, 0x00, 0xFF, 0xFF, 0xFD, 0x01])  # FF FF FD inside the parameters
    pkt = dx.encode_packet(50, dx.Instruction.WRITE, params)
    assert pkt[:4] == bytes([0xFF, 0xFF, 0xFD, 0x00]) and bytes([0xFF, 0xFF, 0xFD, 0xFD]) in pkt[7:]
    got, used = dx.split_packet(b"\x00\x13" + pkt + b"\xff")  # garbage before, a byte of the next after
    assert got == dx.Packet(50, dx.Instruction.WRITE, params) and used == 2 + len(pkt)
    assert dx.split_packet(pkt[:-3]) == (None, 0)  # not whole yet


def test_a_packet_with_a_bad_crc_is_a_frame_error():
    pkt = bytearray(dx.encode_status(100, 0, b"\x01\x02"))
    pkt[-1] ^= 0x01
    with pytest.raises(FrameError, match="CRC"):
        dx.split_packet(bytes(pkt))


def test_the_sdk_reads_and_writes_the_simulated_servos():
    from dynamixel_sdk import COMM_SUCCESS, PacketHandler

    servos = servo_pair((0.5, -1.0))
    port, ph = fake_port_handler(servos), PacketHandler(2.0)
    model, res, err = ph.ping(port, dx.PITCH_ID)
    assert res == COMM_SUCCESS and err == 0 and model == 1200
    pos, res, _ = ph.read4ByteTxRx(port, dx.ROLL_ID, dx.ADDR_PRESENT_POSITION)
    assert res == COMM_SUCCESS and dx.from_le(dx.le(pos, 4)) * dx.PULSE_TO_RAD == pytest.approx(-1.0, abs=dx.PULSE_TO_RAD)
    res, err = ph.write1ByteTxRx(port, dx.PITCH_ID, dx.ADDR_PRESENT_POSITION, 1)
    assert res == COMM_SUCCESS and err == 7  # read-only: an access error in the status packet
    _, res, _ = ph.ping(port, 7)  # no servo 7 on the bus
    assert res != COMM_SUCCESS


@pytest.fixture
def utensil():
    servos = servo_pair((0.1, -0.2))
    u = DynamixelUtensil(fake_port_handler(servos), MonotonicClock())
    yield u, servos
    u.close()


def test_armed_utensil_tracks_its_setpoints_in_velocity_mode(utensil):
    u, servos = utensil
    u.arm(np.array([0.1, -0.2]))
    s = u.status()
    assert s.axis_state == (int(AxisState.CLOSED_LOOP_CONTROL),) * 2 and s.axis_error == (0, 0)
    assert all(s.table[dx.ADDR_OPERATING_MODE] == dx.OperatingMode.VELOCITY for s in servos)
    t0 = time.monotonic()
    while (t := time.monotonic() - t0) < 0.4:
        u.set_position(np.array([0.1 + 0.5 * t, -0.2]), np.array([0.5, 0.0]))
        time.sleep(0.002)
    time.sleep(0.02)
    s = u.status()
    assert s.pos_rad[0] == pytest.approx(0.3, abs=0.03) and s.pos_rad[1] == pytest.approx(-0.2, abs=0.01)
    assert max(s.hb_age_s) < 0.05


def test_a_hardware_error_is_an_axis_error_and_a_silent_servo_ages(utensil):
    u, servos = utensil
    u.arm(np.array([0.1, -0.2]))
    servos[0].inject_fault()
    time.sleep(0.05)
    assert u.status().axis_error[0] & dx.HW_OVERLOAD and not servos[0].torque_on
    servos[1].heartbeat_enabled = False
    time.sleep(0.2)
    assert min(u.status().hb_age_s) > 0.1 and u.failed_reads > 0


def test_a_corrupt_status_packet_is_a_sticky_protocol_error(utensil):
    u, servos = utensil
    u.arm(np.array([0.1, -0.2]))
    assert u.error is None
    servos[1].corrupt_next = True
    time.sleep(0.05)
    assert u.error is not None and "corrupt" in u.error


@pytest.mark.parametrize("before", ["state", "hardware_error"])
def test_a_late_answer_to_an_earlier_read_is_not_taken_for_this_ones(before):
    """Under load a servo's answer to a read that timed out can arrive just before the next read's:
    a one-byte hardware-error answer before the state read's, or a state answer (its current's low
    byte 0x33) before the hardware-error read's (made when servo 0 raises its Alert bit for an
    overload). Each is skipped: the state is this read's, the hardware error the servo's own."""
    servos = servo_pair((0.1, -0.2))
    u = DynamixelUtensil(fake_port_handler(servos), MonotonicClock(), worker=False)
    try:
        u.arm(np.array([0.1, -0.2]))
        servos[0].pos_rad = 0.5
        stale_state = dx.le(0x33, 2) + bytes(8)
        if before == "state":
            u.port.ser.late[dx.PRESENT_BLOCK[0]] = dx.encode_status(servos[0].id, 0, b"\x00")
        else:
            servos[0].inject_fault()
            u.port.ser.late[dx.ADDR_HARDWARE_ERROR] = dx.encode_status(servos[0].id, 0, stale_state)
        u.step()
        s = u.status()
        assert u.stale_replies == 1 and u.error is None
        assert s.axis_error == ((dx.HW_OVERLOAD if before == "hardware_error" else 0), 0)
        assert s.pos_rad[0] == pytest.approx(0.5, abs=1e-3) and max(s.hb_age_s) < 0.05
    finally:
        u.close()


def test_the_hardware_error_status_is_read_only_when_a_servo_raises_its_alert():
    """Protocol 2.0's Alert bit: with none raised a cycle is one sync read (the state); an overload
    raises it, and the next cycle reads the hardware error status too."""
    servos = servo_pair((0.1, -0.2))
    u = DynamixelUtensil(fake_port_handler(servos), MonotonicClock(), worker=False)
    try:
        u.arm(np.array([0.1, -0.2]))
        before = [sv.reads for sv in servos]
        u.step()
        assert [sv.reads - b for sv, b in zip(servos, before, strict=True)] == [1, 1] and u.status().axis_error == (0, 0)
        servos[1].inject_fault()
        before = [sv.reads for sv in servos]
        u.step()
        assert [sv.reads - b for sv, b in zip(servos, before, strict=True)] == [2, 2]
        assert u.status().axis_error == (0, dx.HW_OVERLOAD)
    finally:
        u.close()


def test_the_estop_turns_both_torques_off(utensil):
    u, servos = utensil
    u.arm(np.array([0.1, -0.2]))
    u.estop()
    time.sleep(0.05)
    assert not any(s.torque_on for s in servos)
    assert u.status().axis_state == (int(AxisState.IDLE),) * 2


def _stepped(mode, limits=None, pos=(0.1, -0.2)):
    """A utensil on the stepped clock: the servos move in its time, read at its ticks."""
    clock = SimClock(real_wait_s=0.0)
    servos = servo_pair(pos, t0_s=0.0)
    u = DynamixelUtensil(fake_port_handler(servos, clock.now), clock, worker=False, mode=mode,
                         position_limits_rad=limits)
    clock.add_ticker(u.step)
    return u, servos, clock


def _follow(u, clock, q_of_t, qd_of_t, seconds, dt=0.004):
    t = clock.now()
    while t < seconds:
        u.set_position(np.asarray(q_of_t(t)), np.asarray(qd_of_t(t)))
        t += dt
        clock.sleep_until(t)


def test_position_mode_moves_to_its_goals_within_the_velocity_limit():
    u, servos, clock = _stepped(dx.OperatingMode.EXTENDED_POSITION)
    u.arm(np.array([0.1, -0.2]))
    assert all(s.table[dx.ADDR_OPERATING_MODE] == dx.OperatingMode.EXTENDED_POSITION for s in servos)
    assert u.status().pos_rad == pytest.approx((0.1, -0.2), abs=dx.PULSE_TO_RAD)  # armed without a jump
    # a ramp it can follow, then a step it must take at the servos' limit (8 rad/s)
    _follow(u, clock, lambda t: (0.1 + 0.5 * t, -0.2), lambda t: (0.5, 0.0), 0.4)
    assert u.status().pos_rad[0] == pytest.approx(0.3, abs=0.01)
    start = clock.now()
    _follow(u, clock, lambda t: (0.3, -2.2), lambda t: (0.0, 0.0), start + 0.1)
    assert u.status().pos_rad[1] == pytest.approx(-0.2 - 8.0 * 0.1, abs=0.05)  # still on its way, at 8 rad/s
    _follow(u, clock, lambda t: (0.3, -2.2), lambda t: (0.0, 0.0), start + 0.5)
    assert u.status().pos_rad == pytest.approx((0.3, -2.2), abs=0.01)  # signed, past a turn's start


@pytest.mark.parametrize("mode", [dx.OperatingMode.VELOCITY, dx.OperatingMode.EXTENDED_POSITION])
def test_a_setpoint_beyond_a_position_limit_is_held_at_it(mode):
    u, servos, clock = _stepped(mode, limits=((-0.5, 0.5), (-math.inf, math.inf)))
    u.arm(np.array([0.1, -0.2]))
    _follow(u, clock, lambda t: (0.9, -0.2), lambda t: (2.0, 0.0), 0.6)
    pitch = u.status().pos_rad[0]
    assert 0.45 <= pitch <= 0.5 + 0.02, pitch


def test_other_modes_and_empty_limits_are_refused():
    with pytest.raises(ValueError, match="allowed: VELOCITY, EXTENDED_POSITION"):
        DynamixelUtensil(fake_port_handler(servo_pair()), MonotonicClock(), mode=dx.OperatingMode.POSITION)
    with pytest.raises(ValueError, match="min < max"):
        DynamixelUtensil(fake_port_handler(servo_pair()), MonotonicClock(), position_limits_rad=((1.0, 0.0), (0.0, 1.0)))


def test_arming_refuses_a_servo_with_a_hardware_error():
    servos = servo_pair()
    servos[1].hardware_error = dx.HW_OVERHEATING
    u = DynamixelUtensil(fake_port_handler(servos), MonotonicClock())
    with pytest.raises(ReplyTimeout, match="overheating"):
        u.arm(np.zeros(2))
    u.close()


def test_hil_push_with_flairs_devices_ends_at_the_wall(kinova_push):
    # stepped clock: the servos move in its time and are read at its ticks (the real-time
    # figures are python -m hw_bridge.bench's)
    robot, plan, traj = kinova_push
    run = run_once(robot, plan, traj, wall_at_m=default_wall_at_m(robot, plan),
                   ft_backend=FtBackend.NETFT, utensil_backend=UtensilBackend.DYNAMIXEL)
    r = run.result
    assert not r.safety_stops, r.safety_stop_records()
    assert [p["phase_name"] for p in r.phase_stops] == ["push"]


@pytest.mark.parametrize("fault", ["utensil_heartbeat_loss", "utensil_fault", "force_spike"])
def test_hil_utensil_faults_on_the_dynamixel_pair_end_in_their_safety_stop(kinova_push, fault):
    robot, plan, traj = kinova_push
    run = run_once(robot, plan, traj, fault=fault, fault_at_s=0.1, max_duration_s=3.0,
                   wall_at_m=default_wall_at_m(robot, plan), utensil_backend=UtensilBackend.DYNAMIXEL)
    r = run.result
    assert r.safety_stops and r.safety_stops[0]["cause"] == expected_cause(fault), r.safety_stop_records()
    assert run.checks["after_fault"]


def test_hil_push_with_the_dynamixels_in_position_mode_ends_at_the_wall(kinova_push):
    import dataclasses

    import robots

    robot, plan, traj = kinova_push
    cfg = dataclasses.replace(robot.config, devices=dataclasses.replace(robot.config.devices, utensil_mode="position"))
    posed = robots.Robot(cfg, robot.model)
    run = run_once(posed, plan, traj, wall_at_m=default_wall_at_m(posed, plan), utensil_backend=UtensilBackend.DYNAMIXEL)
    r = run.result
    assert not r.safety_stops, r.safety_stop_records()
    assert [p["phase_name"] for p in r.phase_stops] == ["push"]
    opts = dynamixel_options(posed)
    assert opts["mode"] is dx.OperatingMode.EXTENDED_POSITION
    assert opts["position_limits_rad"][0] == pytest.approx((-math.pi / 2, math.pi / 2))


def test_hil_cli_with_flairs_devices_reports_them(capsys):
    rc = main(["hil", "--robot", "kinova_gen3_7dof", "--skill", "push_pos_x", "--ft", "netft", "--utensil", "dynamixel",
               "--faults", "utensil_fault", "--fault-at", "0.1", "--clock", "sim", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert (out["ft"], out["utensil"]) == ("netft", "dynamixel")
    assert [(s["fault"], s["cause"]) for s in out["safety_stops"]][:1] == [("utensil_fault", "utensil_fault")]
    assert rc == 0 and out["ok"]
