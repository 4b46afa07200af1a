"""An arm in another process, over UDP on 127.0.0.1: the bridge's client of the simulated arm
when the simulated devices run in their own process (:mod:`hw_bridge.sim.device_process`).

Like a real arm's network interface (Franka's FCI, Kinova's Kortex), a target is one datagram
and the arm answers with its state; :meth:`UdpArm.read_state` returns the newest state received
without waiting, and a fault the arm reports refuses the next target.
"""
from __future__ import annotations

import select
import socket
import struct
from enum import IntEnum

import numpy as np

from ..errors import HwBridgeError
from .base import ArmFault, ArmState


class Kind(IntEnum):
    """A datagram's first byte. Client to arm: TARGET, STOP, CLOSE, and STATE ("tell me where you
    are"); arm to client: STATE with the state."""

    TARGET = 1
    STOP = 2
    CLOSE = 3
    STATE = 4


TARGET, STOP, CLOSE, STATE = Kind.TARGET, Kind.STOP, Kind.CLOSE, Kind.STATE
_KIND_OF = {k.value: k for k in Kind}  # a dict lookup: Kind(value) is ten times slower

# Little-endian, fixed layout: a datagram from any local process is parsed, never executed (no
# pickle on a port any user of the machine can reach).
_KIND = struct.Struct("<B")
_TARGET_HEAD = struct.Struct("<BH")  # kind, n; then q (n doubles), qd (n doubles)
_STATE_HEAD = struct.Struct("<BdHH")  # kind, t_s, n, fault text length; then q, qd, the fault (UTF-8)
_VECTORS: dict[int, struct.Struct] = {}


class ArmLinkError(HwBridgeError):
    """The arm's process did not answer (it is not running, or the port is wrong), or sent a
    datagram that is none of this link's."""


def _vectors(n: int) -> struct.Struct:
    s = _VECTORS.get(n)
    if s is None:
        s = _VECTORS[n] = struct.Struct(f"<{2 * n}d")
    return s


def encode(kind: Kind) -> bytes:
    """A datagram without fields (STOP, CLOSE, a STATE request)."""
    return _KIND.pack(kind)


def encode_target(q, qd) -> bytes:
    """A target: positions q (n,) rad and velocities qd (n,) rad/s (sequences of floats)."""
    n = len(q)
    return _TARGET_HEAD.pack(TARGET, n) + _vectors(n).pack(*q, *qd)


def encode_state(t_s: float, q, qd, fault: str | None) -> bytes:
    """The arm's state: time t_s (s), q (n,) rad, qd (n,) rad/s, and its fault text or None."""
    n = len(q)
    text = b"" if fault is None else fault.encode()
    # A fault with an empty text is still a fault: mark it by one byte's length.
    flag = 0 if fault is None else len(text) + 1
    return _STATE_HEAD.pack(STATE, t_s, n, flag) + _vectors(n).pack(*q, *qd) + text


def decode(datagram: bytes) -> tuple:
    """(kind,), (TARGET, q, qd) or (STATE, t_s, q, qd, fault) with q, qd tuples of floats.

    Raises:
        ArmLinkError: a datagram of another length, or of a kind this link does not have.
    """
    if not datagram:
        raise ArmLinkError("arm link: an empty datagram")
    kind = _KIND_OF.get(datagram[0])
    if kind is None:
        raise ArmLinkError(f"arm link: unknown datagram kind {datagram[0]} (known: "
                           f"{', '.join(f'{k.value} {k.name}' for k in Kind)})")
    try:
        if kind is TARGET:
            _, n = _TARGET_HEAD.unpack_from(datagram)
            v = _vectors(n).unpack_from(datagram, _TARGET_HEAD.size)
            if len(datagram) != _TARGET_HEAD.size + _vectors(n).size:
                raise struct.error("trailing bytes")
            return TARGET, v[:n], v[n:]
        if kind is STATE and len(datagram) > 1:
            _, t, n, flag = _STATE_HEAD.unpack_from(datagram)
            vec = _vectors(n)
            v = vec.unpack_from(datagram, _STATE_HEAD.size)
            text = datagram[_STATE_HEAD.size + vec.size:]
            if len(text) != max(flag - 1, 0):
                raise struct.error(f"fault text of {len(text)} bytes, header says {max(flag - 1, 0)}")
            return STATE, t, v[:n], v[n:], (text.decode(errors="replace") if flag else None)
    except struct.error as e:
        raise ArmLinkError(f"arm link: a malformed {kind.name} datagram of {len(datagram)} bytes ({e})") from None
    if len(datagram) != 1:
        raise ArmLinkError(f"arm link: a {kind.name} datagram of {len(datagram)} bytes, expected 1")
    return (kind,)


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
        self._link_error: str | None = None
        self.targets = 0
        self._sock.settimeout(first_state_timeout_s)
        self._sock.send(encode(STATE))  # "tell me where you are"
        try:
            self._take(self._sock.recv(65536))
        except (TimeoutError, ConnectionRefusedError) as e:
            raise ArmLinkError(f"no state from the arm on UDP port {arm_port} within {first_state_timeout_s} s "
                               f"({e!r})") from None
        self._sock.setblocking(False)
        self._poller = select.poll()
        self._poller.register(self._sock, select.POLLIN)

    def _take(self, datagram: bytes) -> None:
        d = decode(datagram)
        if d[0] is STATE:
            _, t, q, qd, fault = d
            v = np.array(q + qd)  # one allocation; q and qd are views of it
            n = len(q)
            self._state = ArmState(t, v[:n], v[n:], fault if self._link_error is None else self._link_error)

    def _drain(self) -> None:
        # poll before each receive: an empty socket answers it without raising an exception
        while self._poller.poll(0):
            try:
                datagram = self._sock.recv(65536)
            except (BlockingIOError, ConnectionRefusedError):
                return
            try:
                self._take(datagram)
            except ArmLinkError as e:
                # An arm whose state cannot be read cannot be supervised: a fault from here on
                # (sticky, as a bad frame from a CAN device is).
                if self._link_error is None:
                    self._link_error = str(e)
                st = self._state
                assert st is not None  # the constructor waited for the first one
                self._state = ArmState(st.t_s, st.q, st.qd, self._link_error)

    def send_target(self, q: np.ndarray, qd: np.ndarray) -> None:
        self._drain()
        st = self._state
        if st is not None and st.fault is not None:
            raise ArmFault(f"arm is faulted ({st.fault}); clear the fault first")
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        if q.shape != (self.n_joints,) or qd.shape != (self.n_joints,):
            raise ArmFault(f"arm target must be ({self.n_joints},) positions and velocities, got {q.shape}, {qd.shape}")
        self._sock.send(encode_target(q.tolist(), qd.tolist()))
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
