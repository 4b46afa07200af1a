"""The stop monitor: each stop cause, its order, stickiness, the phase stop, and the JSON record."""
import json
import math
from dataclasses import replace

import numpy as np
import pytest

from hw_bridge.errors import ConfigError, LogFormatError
from hw_bridge.protocol import StopCause
from hw_bridge.stop_logic import CycleInputs, Decision, MonitorConfig, StopKind, StopMonitor

N = 3


def monitor(**cfg):
    return StopMonitor(MonitorConfig(**cfg), np.array([-1.0, -1.0, -math.inf]), np.array([1.0, 1.0, math.inf]),
                       np.array([2.0, 2.0, 4.0]))


def ok(k=1, **kw) -> CycleInputs:
    base = dict(k=k, t_s=0.002 * k, lateness_s=0.0001, phase=1, phase_conditions=True, end_force_n=3.0, limit_force_n=15.0,
                ft_seq=k, ft_raw=(k, 2, 3, 4, 5, 6), force_n=0.5, ft_age_s=0.001, ft_status=0, ft_error=None,
                hb_age_s=(0.05, 0.05), axis_error=(0, 0), axis_state=(8, 8), utensil_error=None,
                q_next=(0.0,) * N, qd_next=(0.0,) * N, stop_frame=None, bus_error=None, arm_fault=None)
    base.update(kw)
    return CycleInputs(**base)


CASES = [
    (dict(stop_frame=StopCause.OPERATOR), StopCause.STOP_FRAME),
    (dict(bus_error="CAN receive thread died"), StopCause.BUS_FAULT),
    (dict(lateness_s=0.021), StopCause.OVERRUN),
    (dict(ft_error="gauge reply 2 before reply 1"), StopCause.PROTOCOL),
    (dict(utensil_error="ODrive heartbeat: 7 data bytes"), StopCause.PROTOCOL),
    (dict(ft_status=0x8001), StopCause.FT_FAULT),
    (dict(ft_age_s=0.021), StopCause.FT_STALE),
    (dict(ft_seq=0), StopCause.FT_STALE),
    (dict(force_n=15.5), StopCause.FORCE_LIMIT),
    (dict(hb_age_s=(0.05, 0.151)), StopCause.UTENSIL_HEARTBEAT),
    (dict(hb_age_s=(math.inf, 0.01)), StopCause.UTENSIL_HEARTBEAT),
    (dict(axis_error=(0x800, 0)), StopCause.UTENSIL_FAULT),
    (dict(axis_state=(1, 8)), StopCause.UTENSIL_FAULT),
    (dict(arm_fault="reflex"), StopCause.ARM_FAULT),
    (dict(qd_next=(0.0, 2.01, 0.0)), StopCause.SPEED_LIMIT),
    (dict(q_next=(1.001, 0.0, 0.0)), StopCause.JOINT_LIMIT),
    (dict(q_next=(0.995, 0.0, 0.0), qd_next=(1.5, 0.0, 0.0)), StopCause.JOINT_LIMIT),  # 4 ms ahead: 1.001
    (dict(q_next=(-0.995, 0.0, 0.0), qd_next=(-1.5, 0.0, 0.0)), StopCause.JOINT_LIMIT),  # at the lower limit
    # a NaN setpoint is no setpoint to send, even on a continuous joint
    (dict(qd_next=(0.0, 0.0, math.nan)), StopCause.SPEED_LIMIT),
    (dict(q_next=(0.0, 0.0, math.nan)), StopCause.JOINT_LIMIT),
]


@pytest.mark.parametrize("kw, cause", CASES, ids=[c.label for _, c in CASES])
def test_each_cause_is_a_safety_stop(kw, cause):
    m = monitor()
    assert m.evaluate(ok(1)).kind is StopKind.NONE
    d = m.evaluate(ok(2, **kw))
    assert d.kind is StopKind.SAFETY_STOP and d.cause is cause and d.new
    assert d.detail


def test_limits_not_reached_pass():
    m = monitor()
    d = m.evaluate(ok(1, q_next=(0.99, -0.99, 100.0), qd_next=(1.99, -1.99, 3.99), force_n=14.9, ft_age_s=0.02,
                      hb_age_s=(0.15, 0.0), end_force_n=None))
    assert d.kind is StopKind.NONE


def test_phase_stop_only_while_a_phase_streams():
    m = monitor()
    d = m.evaluate(ok(1, force_n=3.0))
    assert d.kind is StopKind.PHASE_STOP and d.cause is StopCause.NONE and d.new and "end force 3.00 N" in d.detail
    assert m.evaluate(ok(2, force_n=3.5, phase_conditions=False)).kind is StopKind.NONE
    assert m.evaluate(ok(3, force_n=3.5, end_force_n=None)).kind is StopKind.NONE


def test_safety_wins_over_phase_stop_and_is_sticky_until_cleared():
    m = monitor()
    d = m.evaluate(ok(1, force_n=16.0))
    assert d.cause is StopCause.FORCE_LIMIT
    again = m.evaluate(ok(2))  # inputs are fine again: the fault stays
    assert (again.kind, again.cause, again.new) == (StopKind.SAFETY_STOP, StopCause.FORCE_LIMIT, False)
    assert m.fault.cause is StopCause.FORCE_LIMIT
    m.clear()
    assert m.evaluate(ok(3)).kind is StopKind.NONE


def test_stuck_gauges_after_n_identical_new_readings():
    m = monitor(stuck_readings=4)
    raw = (7, 7, 7, 7, 7, 7)
    causes = [m.evaluate(ok(k, ft_raw=raw)).cause for k in range(1, 7)]
    assert causes == [StopCause.NONE] * 4 + [StopCause.FT_STUCK] * 2
    m2 = monitor(stuck_readings=4)
    # The same reading seen in several cycles (no new sequence number) is not "stuck".
    assert all(m2.evaluate(ok(k, ft_seq=1, ft_raw=raw)).kind is StopKind.NONE for k in range(1, 10))


def test_record_round_trips_through_json():
    x = ok(5, hb_age_s=(math.inf, 0.1), ft_age_s=math.inf, ft_seq=0)
    y = CycleInputs.from_dict(json.loads(json.dumps(x.to_dict())))
    assert y == x
    x = ok(5, stop_frame=StopCause.OPERATOR)
    d = x.to_dict()
    assert d["stop_frame"] == 13 and type(d["stop_frame"]) is int  # the STOP frame's code, as before
    y = CycleInputs.from_dict(json.loads(json.dumps(d)))
    assert y == x and y.stop_frame is StopCause.OPERATOR


def test_a_recorded_stop_frame_code_that_is_no_cause_is_a_log_error():
    d = ok(5).to_dict()
    d["stop_frame"] = 200
    with pytest.raises(LogFormatError, match="STOP frame cause code 200 is not a StopCause"):
        CycleInputs.from_dict(d)
    with pytest.raises(TypeError, match="stop_frame must be a StopCause"):
        ok(5, stop_frame=13)


def test_decision_is_logged_with_the_labels_and_read_back_as_enums():
    m = monitor()
    d = m.evaluate(ok(1, force_n=16.0))
    rec = json.loads(json.dumps(d.to_dict()))
    assert rec == {"kind": "safety_stop", "cause": "force_limit", "detail": d.detail, "new": True}
    back = Decision.from_dict(rec)
    assert back == d and back.kind is StopKind.SAFETY_STOP and back.cause is StopCause.FORCE_LIMIT
    assert Decision.from_dict({"kind": "none", "cause": "none", "detail": "", "new": False}).kind is StopKind.NONE
    phase = monitor().evaluate(ok(1, force_n=3.0)).to_dict()
    assert (phase["kind"], phase["cause"]) == ("phase_stop", "none")


@pytest.mark.parametrize("rec, match", [
    ({"kind": "safety", "cause": "force_limit", "new": True}, "unknown kind 'safety'; known: none, phase_stop, safety_stop"),
    ({"kind": "safety_stop", "cause": "FORCE_LIMIT", "new": True}, "unknown stop cause 'FORCE_LIMIT'; known: none, "),
    ({"kind": "safety_stop", "cause": 1, "new": True}, "unknown stop cause 1"),
    ({"kind": "phase_stop", "cause": "force_limit", "new": True}, "a phase_stop decision with cause force_limit"),
    ({"kind": "safety_stop", "cause": "force_limit", "new": "yes"}, "'new' is 'yes'"),
    ({"kind": "safety_stop", "new": True}, "decision record without 'cause'"),
])
def test_decision_from_an_unknown_record_names_the_value(rec, match):
    with pytest.raises(LogFormatError, match=match):
        Decision.from_dict(rec)


def test_decision_refuses_strings_for_its_kind_and_cause():
    with pytest.raises(TypeError, match="StopKind and a StopCause"):
        Decision("safety_stop", StopCause.FORCE_LIMIT)
    with pytest.raises(TypeError, match="StopKind and a StopCause"):
        Decision(StopKind.SAFETY_STOP, "force_limit")
    with pytest.raises(ValueError, match="only a safety stop has a cause"):
        Decision(StopKind.SAFETY_STOP)


def test_stop_cause_labels_round_trip():
    assert all(StopCause.from_label(c.label) is c for c in StopCause)
    with pytest.raises(ValueError, match="unknown stop cause 'Force_Limit'"):
        StopCause.from_label("Force_Limit")


def test_config_validation():
    with pytest.raises(ConfigError, match="ft_stale_s = 0 must be a finite time > 0 s"):
        MonitorConfig(ft_stale_s=0)
    with pytest.raises(ConfigError, match="stuck_readings = 1"):
        MonitorConfig(stuck_readings=1)
    assert replace(MonitorConfig(), heartbeat_timeout_s=0.2).heartbeat_timeout_s == 0.2
