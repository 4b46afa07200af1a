"""CAN codecs of the hardware bridge: round trips and strict rejection of malformed frames."""
import can
import numpy as np
import pytest

from hw_bridge import ati
from hw_bridge import odrive as od
from hw_bridge.ati import AtiIds, Calibration, nano25_like_calibration
from hw_bridge.errors import ConfigError, FrameError
from hw_bridge.frames import check_frame
from hw_bridge.odrive import AxisState, NodeIds
from hw_bridge.protocol import BridgeHeartbeat, BridgeState, StopCause, StopFrame

IDS = AtiIds(0x20)
NODE = NodeIds(1)


def test_ati_ids_follow_the_oem_layout():
    assert IDS.id(ati.OP_READ_SG) == 0x200 and IDS.id(ati.OP_COUNTS_PER_UNIT) == 0x207
    assert IDS.opcode_of(0x201) == 1 and IDS.opcode_of(0x211) is None
    with pytest.raises(ConfigError, match="0x00..0x7F"):
        AtiIds(0x80)


def test_ati_gauge_replies_round_trip_big_endian():
    sg = np.array([-32768, 1, 2, -3, 32767, 5])
    m1, m2 = ati.encode_gauge_replies(IDS, 0x8001, sg)
    assert bytes(m1.data)[:2] == b"\x80\x01"  # big-endian status word
    r1, r2 = ati.decode_reply1(IDS, m1), ati.decode_reply2(IDS, m2)
    assert r1.status == 0x8001
    np.testing.assert_array_equal(ati.merge_gauges(r1, r2), sg)


@pytest.mark.parametrize("data, can_id, match", [
    (b"\x00" * 7, 0x200, "7 data bytes, expected 8"),
    (b"\x00" * 6, 0x200, "6 data bytes, expected 8"),
    (b"\x00" * 8, 0x201, "id 0x201, expected 0x200"),
])
def test_ati_reply1_rejects_wrong_length_and_id(data, can_id, match):
    with pytest.raises(FrameError, match=match):
        ati.decode_reply1(IDS, can.Message(arbitration_id=can_id, is_extended_id=False, data=data))


def test_ati_rejects_extended_and_remote_frames():
    with pytest.raises(FrameError, match="standard data frame"):
        ati.decode_reply2(IDS, can.Message(arbitration_id=0x201, is_extended_id=True, data=b"\x00" * 6))
    with pytest.raises(FrameError, match="standard data frame"):
        ati.decode_reply2(IDS, can.Message(arbitration_id=0x201, is_extended_id=False, is_remote_frame=True, dlc=6))


def test_ati_counts_reply_round_trip_and_zero_count():
    assert ati.decode_counts_reply(IDS, ati.encode_counts_reply(IDS, 100, 2000)) == (100, 2000)
    with pytest.raises(FrameError, match="zero count"):
        ati.decode_counts_reply(IDS, ati.encode_counts_reply(IDS, 0, 2000))


def test_calibration_inverse_and_bias():
    cal = nano25_like_calibration()
    w = np.array([1.5, -2.0, 10.0, 0.05, -0.02, 0.01])
    bias = np.arange(6) * 10.0
    np.testing.assert_allclose(cal.wrench(cal.gauges(w) + bias, bias), w, atol=1e-9)
    with pytest.raises(ConfigError, match=r"\(6, 6\)"):
        Calibration(np.eye(5), 1, 1)
    with pytest.raises(ConfigError, match="must be > 0"):
        Calibration(np.eye(6), 0, 1)


def test_status_description():
    assert ati.describe_status(0) == "ok"
    assert ati.describe_status(ati.STATUS_WATCHDOG_RESET | ati.STATUS_ANY_ERROR) == "watchdog reset, error"


def test_odrive_ids_and_round_trips():
    assert NODE.id(od.CMD_HEARTBEAT) == 0x21 and NodeIds(2).id(od.CMD_SET_INPUT_POS) == 0x4C
    assert NODE.cmd_of(0x4C) is None
    hb = od.Heartbeat(od.AXIS_ERROR_WATCHDOG_TIMER_EXPIRED, AxisState.IDLE, 0, True)
    assert od.decode_heartbeat(NODE, od.encode_heartbeat(NODE, hb)) == hb
    e = od.decode_encoder_estimates(NODE, od.encode_encoder_estimates(NODE, od.EncoderEstimates(1.25, -0.5)))
    assert (e.pos_turns, e.vel_turns_s) == (1.25, -0.5)
    c = od.decode_input_pos(NODE, od.encode_input_pos(NODE, od.InputPos(0.125, 1.234, -0.5)))
    assert c.pos_turns == 0.125 and c.vel_ff_turns_s == pytest.approx(1.234) and c.torque_ff_nm == pytest.approx(-0.5)
    assert od.decode_set_axis_state(NODE, od.encode_set_axis_state(NODE, AxisState.CLOSED_LOOP_CONTROL)) == 8
    od.decode_estop(NODE, od.encode_estop(NODE))
    assert od.encode_input_pos(NODE, od.InputPos(0.0, 0.0)).data[4:] == b"\x00\x00\x00\x00"  # little-endian int16s


def test_odrive_strict_rejection():
    with pytest.raises(FrameError, match="7 data bytes, expected 8"):
        od.decode_heartbeat(NODE, can.Message(arbitration_id=0x21, is_extended_id=False, data=b"\x00" * 7))
    with pytest.raises(FrameError, match="unknown axis state 99"):
        od.decode_heartbeat(NODE, can.Message(arbitration_id=0x21, is_extended_id=False, data=bytes([0, 0, 0, 0, 99, 0, 0, 0])))
    with pytest.raises(FrameError, match="remote frame"):
        od.decode_encoder_estimates(NODE, can.Message(arbitration_id=0x29, is_extended_id=False, is_remote_frame=True, dlc=8))
    with pytest.raises(FrameError, match="does not fit int16"):
        od.encode_input_pos(NODE, od.InputPos(0.0, 40.0))


def test_bridge_frames_round_trip_and_rejection():
    s = StopFrame(StopCause.FORCE_LIMIT, 3)
    m = s.encode()
    assert m.arbitration_id == 0x000 and StopFrame.decode(m) == s
    hb = BridgeHeartbeat(65537, BridgeState.FAULT, StopCause.FT_STALE)
    assert BridgeHeartbeat.decode(hb.encode()) == BridgeHeartbeat(1, BridgeState.FAULT, StopCause.FT_STALE)
    with pytest.raises(FrameError, match="not a StopCause"):
        StopFrame.decode(can.Message(arbitration_id=0, is_extended_id=False, data=b"\xff\x00"))
    with pytest.raises(FrameError, match="3 data bytes, expected 2"):
        StopFrame.decode(can.Message(arbitration_id=0, is_extended_id=False, data=b"\x01\x00\x00"))


# One frame check for every decoder: the same rules, the device named in the message.
ATI_DECODERS = [
    ("ATI gauge reply 1", lambda m: ati.decode_reply1(IDS, m), 0x200, 8),
    ("ATI gauge reply 2", lambda m: ati.decode_reply2(IDS, m), 0x201, 6),
    ("ATI counts-per-unit reply", lambda m: ati.decode_counts_reply(IDS, m), 0x207, 8),
]
ODRIVE_DECODERS = [
    ("ODrive heartbeat", lambda m: od.decode_heartbeat(NODE, m), 0x21, 8),
    ("ODrive Estop", lambda m: od.decode_estop(NODE, m), 0x22, 0),
    ("ODrive Set_Axis_State", lambda m: od.decode_set_axis_state(NODE, m), 0x27, 4),
    ("ODrive Get_Encoder_Estimates", lambda m: od.decode_encoder_estimates(NODE, m), 0x29, 8),
    ("ODrive Set_Input_Pos", lambda m: od.decode_input_pos(NODE, m), 0x2C, 8),
]
BRIDGE_DECODERS = [
    ("bridge STOP", StopFrame.decode, 0x000, 2),
    ("bridge heartbeat", BridgeHeartbeat.decode, 0x001, 4),
]
DECODERS = ATI_DECODERS + ODRIVE_DECODERS + BRIDGE_DECODERS


@pytest.mark.parametrize("name, decode, can_id, dlc", DECODERS, ids=[d[0] for d in DECODERS])
def test_a_remote_frame_is_refused_by_every_decoder_naming_the_device(name, decode, can_id, dlc):
    msg = can.Message(arbitration_id=can_id, is_extended_id=False, is_remote_frame=True, dlc=dlc)
    with pytest.raises(FrameError, match=rf"^{name} \(0x{can_id:03X}\): remote frame, expected a standard data frame$"):
        decode(msg)


@pytest.mark.parametrize("name, decode, can_id, dlc", DECODERS, ids=[d[0] for d in DECODERS])
def test_every_decoder_applies_the_same_rules(name, decode, can_id, dlc):
    data = b"\x00" * dlc
    with pytest.raises(FrameError, match=rf"^{name}: extended \(29-bit\) id"):
        decode(can.Message(arbitration_id=can_id, is_extended_id=True, data=data))
    with pytest.raises(FrameError, match=rf"^{name}: error frame"):
        decode(can.Message(arbitration_id=can_id, is_extended_id=False, is_error_frame=True, data=data))
    with pytest.raises(FrameError, match=rf"^{name}: id 0x{can_id + 0x100:03X}, expected 0x{can_id:03X}$"):
        decode(can.Message(arbitration_id=can_id + 0x100, is_extended_id=False, data=data))
    with pytest.raises(FrameError, match=rf"^{name} \(0x{can_id:03X}\): {dlc + 1} data bytes, expected {dlc}$"):
        decode(can.Message(arbitration_id=can_id, is_extended_id=False, data=data + b"\x00"))


def test_check_frame_order_and_payload():
    # An extended remote frame at another id: the first rule broken is the one reported.
    msg = can.Message(arbitration_id=0x1234, is_extended_id=True, is_remote_frame=True, dlc=2)
    with pytest.raises(FrameError, match="extended"):
        check_frame(msg, 0x200, 2, "ATI", "x")
    # A remote frame at the wrong id is reported as remote, not as the wrong id.
    msg = can.Message(arbitration_id=0x201, is_extended_id=False, is_remote_frame=True, dlc=8)
    with pytest.raises(FrameError, match="ODrive x \\(0x201\\): remote frame"):
        check_frame(msg, 0x200, 8, "ODrive", "x")
    ok = can.Message(arbitration_id=0x200, is_extended_id=False, data=b"\x01\x02")
    assert check_frame(ok, 0x200, 2, "ATI", "x") == b"\x01\x02"
