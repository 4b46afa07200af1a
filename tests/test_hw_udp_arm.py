"""The arm link between processes (hw_bridge.arm.udp_arm): its datagram codec, and the client's
answer to a datagram it cannot read (a fault, not a crash of the control loop)."""
import math
import socket
import struct

import numpy as np
import pytest

from hw_bridge.arm import udp_arm as ua
from hw_bridge.arm.base import ArmFault


def test_state_and_target_round_trip_bit_for_bit():
    q, qd = (0.1, -2.5, math.pi, 1e-300, -0.0, 7.0, 3.25), (0.0, 1.0, -1.0, 0.5, 2.0, -3.0, 1e9)
    assert ua.decode(ua.encode_state(12.5, q, qd, None)) == (ua.STATE, 12.5, q, qd, None)
    assert ua.decode(ua.encode_state(0.0, q, qd, "reflex: joint 3 torque")) == (ua.STATE, 0.0, q, qd, "reflex: joint 3 torque")
    assert ua.decode(ua.encode_state(0.0, q, qd, ""))[4] == ""  # an empty fault text is still a fault
    assert ua.decode(ua.encode_target(q, qd)) == (ua.TARGET, q, qd)
    for kind in (ua.STOP, ua.CLOSE, ua.STATE):
        assert ua.decode(ua.encode(kind)) == (kind,)


@pytest.mark.parametrize("datagram, words", [
    (b"", "empty"),
    (bytes([9]), "unknown datagram kind 9"),
    (ua.encode_target((1.0, 2.0), (0.0, 0.0))[:-1], "malformed TARGET"),
    (ua.encode_target((1.0, 2.0), (0.0, 0.0)) + b"x", "malformed TARGET"),
    (ua.encode_state(0.0, (1.0,), (0.0,), "abc")[:-1], "malformed STATE"),
    (ua.encode(ua.STOP) + b"\0", "STOP datagram of 2 bytes"),
    # what a pickle of the same fields looks like: refused, never unpickled
    (b"\x80\x05\x95", "unknown datagram kind 128"),
])
def test_a_datagram_of_another_shape_is_refused(datagram, words):
    with pytest.raises(ua.ArmLinkError, match=words):
        ua.decode(datagram)


def test_an_unreadable_state_is_a_sticky_arm_fault():
    """A fake arm answers the first request, then sends a datagram that is no state: the client
    reports an arm fault from then on (the stop monitor's ARM_FAULT), also after a good state."""
    srv = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    srv.bind(("127.0.0.1", 0))
    srv.settimeout(2.0)
    q = (0.0, 0.1, 0.2)
    import threading

    def answer_first():
        data, peer = srv.recvfrom(64)
        assert ua.decode(data) == (ua.STATE,)
        srv.sendto(ua.encode_state(1.0, q, (0.0,) * 3, None), peer)
        addr.append(peer)

    addr: list = []
    t = threading.Thread(target=answer_first)
    t.start()
    arm = ua.UdpArm(3, srv.getsockname()[1])
    t.join()
    try:
        assert arm.read_state().fault is None and arm.read_state().q.tolist() == list(q)
        srv.sendto(struct.pack("<Bd", ua.STATE, 2.0), addr[0])  # a state cut short
        srv.sendto(ua.encode_state(3.0, q, (0.0,) * 3, None), addr[0])
        import time

        deadline = time.monotonic() + 1.0
        while arm.read_state().t_s < 3.0 and time.monotonic() < deadline:
            time.sleep(0.001)
        st = arm.read_state()
        assert st.t_s == 3.0 and st.fault is not None and "malformed STATE" in st.fault
        with pytest.raises(ArmFault, match="malformed STATE"):
            arm.send_target(np.array(q), np.zeros(3))
    finally:
        arm.close()
        srv.close()


def test_the_state_is_read_without_raising_after_the_arm_process_went_away():
    """The arm server's port closed: each target comes back as an ICMP "port unreachable" on the
    client's connected socket; reading the state takes that error and keeps the last state (the
    arm's dead-man and the monitor's checks stop the stream, not an exception in the loop)."""
    import threading
    import time

    srv = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    srv.bind(("127.0.0.1", 0))
    srv.settimeout(2.0)

    def answer_first():
        data, peer = srv.recvfrom(64)
        srv.sendto(ua.encode_state(1.0, (0.5, -0.5), (0.0, 0.0), None), peer)

    t = threading.Thread(target=answer_first)
    t.start()
    arm = ua.UdpArm(2, srv.getsockname()[1])
    t.join()
    srv.close()  # the arm's process is gone
    try:
        for _ in range(3):
            arm.send_target(np.array([0.5, -0.5]), np.zeros(2))
            time.sleep(0.01)  # the ICMP error arrives
            st = arm.read_state()
            assert st.t_s == 1.0 and st.q.tolist() == [0.5, -0.5] and st.qd.tolist() == [0.0, 0.0]
    finally:
        arm.close()
