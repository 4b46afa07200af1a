"""An arm in another process, over UDP on 127.0.0.1: the bridge's client of the simulated arm
when the simulated devices run in their own process (:mod:`hw_bridge.sim.device_process`).

Like a real arm's network interface (Franka's FCI, Kinova's Kortex), a target is one datagram
and the arm answers with its state; :meth:`UdpArm.read_state` returns the newest state received
without waiting, and a fault the arm reports refuses the next target.
"""
from __future__ import annotations

import pickle
import socket

import numpy as np

from ..errors import HwBridgeError
from .base import ArmFault, ArmState

#: Datagram kinds, client to arm.
TARGET, STOP, CLOSE = "target", "stop", "close"
#: Datagram kind, arm to client.
STATE = "state"


class ArmLinkError(HwBridgeError):
    """The arm's process did not answer (it is not running, or the port is wrong)."""


def encode(kind: str, *fields) -> bytes:
    return pickle.dumps((kind, *fields), protocol=pickle.HIGHEST_PROTOCOL)


def decode(datagram: bytes) -> tuple:
    # Both ends are this library's, on the loopback interface (trusted, like the pipe to the
    # device process).
    return pickle.loads(datagram)


class UdpArm:
    """Args:
        n_joints: the arm's joints.
        arm_port: the arm server's UDP port on 127.0.0.1.
        first_state_timeout_s: how long the constructor waits for the arm's first state.

    Raises:
        ArmLinkError: no state from the arm within ``first_state_timeout_s``.
    """

    def __init__(self, n_joints: int, arm_port: int, first_state_timeout_s: float = 2.0):
        self.n_joints = n_joints
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", 0))
        self._sock.connect(("127.0.0.1", arm_port))
        self._state: ArmState | None = None
        self.targets = 0
        self._sock.settimeout(first_state_timeout_s)
        self._sock.send(encode(STATE))  # "tell me where you are"
        try:
            self._take(self._sock.recv(65536))
        except (TimeoutError, ConnectionRefusedError) as e:
            raise ArmLinkError(f"no state from the arm on UDP port {arm_port} within {first_state_timeout_s} s "
                               f"({e!r})") from None
        self._sock.setblocking(False)

    def _take(self, datagram: bytes) -> None:
        kind, t, q, qd, fault = decode(datagram)
        if kind == STATE:
            self._state = ArmState(t, np.asarray(q, float), np.asarray(qd, float), fault)

    def _drain(self) -> None:
        while True:
            try:
                self._take(self._sock.recv(65536))
            except (BlockingIOError, ConnectionRefusedError):
                return

    def send_target(self, q: np.ndarray, qd: np.ndarray) -> None:
        self._drain()
        st = self._state
        if st is not None and st.fault is not None:
            raise ArmFault(f"arm is faulted ({st.fault}); clear the fault first")
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        if q.shape != (self.n_joints,) or qd.shape != (self.n_joints,):
            raise ArmFault(f"arm target must be ({self.n_joints},) positions and velocities, got {q.shape}, {qd.shape}")
        self._sock.send(encode(TARGET, q.tolist(), qd.tolist()))
        self.targets += 1

    def read_state(self) -> ArmState:
        self._drain()
        assert self._state is not None  # the constructor waited for the first one
        return self._state

    def stop(self) -> None:
        self._sock.send(encode(STOP))

    def close(self) -> None:
        try:
            self._sock.send(encode(CLOSE))
        except OSError:
            pass
        self._sock.close()
