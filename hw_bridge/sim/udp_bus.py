"""A CAN bus that crosses processes: every node is a UDP socket on 127.0.0.1 and a frame sent by
one node is a datagram to each of its peers.

The simulated devices of a real-time HIL run live in their own process
(:mod:`hw_bridge.sim.device_process`); this is the bus between them and the bridge, in place of
the cable. It keeps CAN's broadcast (every peer gets every frame) and its per-sender order (one
UDP socket to another on the loopback interface neither reorders nor drops while the receiver
keeps up). A frame carries its sender's ``time.time()`` stamp, as python-can's virtual bus does,
so a passive node measures latencies on one clock. :meth:`UdpBus.send_many` puts the frames a
node sends at once (the utensil's two setpoints of a cycle) in one datagram: one system call and
one wake-up of each peer instead of one per frame; they come out of the receiver one by one, in
order, as frames sent one after the other would.
"""
from __future__ import annotations

import select
import socket
import struct
import time
from collections import deque
from collections.abc import Sequence

import can

from ..errors import ConfigError

# timestamp, arbitration id, flags, dlc, payload length; then the payload (<= 64 bytes)
_HEAD = struct.Struct("<dIBBB")
_EXT, _RTR, _ERR, _FD, _BRS, _ESI = 1, 2, 4, 8, 16, 32
#: Receive buffer per node: at 1 kHz and six frames a cycle a second of traffic fits.
RCVBUF_BYTES = 1 << 20
#: Most frames in one datagram of :meth:`UdpBus.send_many` (each at most 79 bytes).
MAX_FRAMES_PER_DATAGRAM = 16
_DATAGRAM_BYTES = MAX_FRAMES_PER_DATAGRAM * (_HEAD.size + 64)


def encode_frame(msg: can.Message, timestamp: float) -> bytes:
    flags = ((_EXT if msg.is_extended_id else 0) | (_RTR if msg.is_remote_frame else 0)
             | (_ERR if msg.is_error_frame else 0) | (_FD if msg.is_fd else 0)
             | (_BRS if msg.bitrate_switch else 0) | (_ESI if msg.error_state_indicator else 0))
    data = bytes(msg.data)
    return _HEAD.pack(timestamp, msg.arbitration_id, flags, msg.dlc, len(data)) + data


def decode_frame(datagram: bytes, channel: str | None = None) -> can.Message:
    """The one frame of a datagram.

    Raises:
        can.CanOperationError: a datagram that is not exactly one frame of this bus."""
    msg, end = _decode_at(datagram, 0, channel)
    if end != len(datagram):
        raise can.CanOperationError(f"UDP bus: frame 0x{msg.arbitration_id:X} is followed by {len(datagram) - end} "
                                    "more bytes")
    return msg


def decode_frames(datagram: bytes, channel: str | None = None) -> list[can.Message]:
    """The frames of a datagram (one, or several from :meth:`UdpBus.send_many`), in order.

    Raises:
        can.CanOperationError: a datagram that is not a whole number of frames of this bus."""
    out, off = [], 0
    while True:
        msg, off = _decode_at(datagram, off, channel)
        out.append(msg)
        if off == len(datagram):
            return out


def _decode_at(datagram: bytes, off: int, channel: str | None) -> tuple[can.Message, int]:
    if len(datagram) - off < _HEAD.size:
        raise can.CanOperationError(f"UDP bus: a {len(datagram) - off}-byte datagram is shorter than a frame header"
                                    if off == 0 else f"UDP bus: {len(datagram) - off} bytes after a frame are "
                                    "shorter than a frame header")
    ts, arb, flags, dlc, n = _HEAD.unpack_from(datagram, off)
    start = off + _HEAD.size
    data = datagram[start:start + n]
    if len(data) != n:
        raise can.CanOperationError(f"UDP bus: frame 0x{arb:X} says {n} payload bytes, carries {len(data)}")
    return can.Message(timestamp=ts, arbitration_id=arb, is_extended_id=bool(flags & _EXT),
                       is_remote_frame=bool(flags & _RTR), is_error_frame=bool(flags & _ERR),
                       is_fd=bool(flags & _FD), bitrate_switch=bool(flags & _BRS),
                       error_state_indicator=bool(flags & _ESI), dlc=dlc, data=bytearray(data),
                       channel=channel, is_rx=True), start + n


class UdpBus(can.BusABC):
    """One node. Args:
        peers: the other nodes' ports on 127.0.0.1 (more can be added with :meth:`add_peer`).
        port: this node's port (0: any free one; see :attr:`port`).
    """

    def __init__(self, peers: Sequence[int] = (), port: int = 0, **kwargs):
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        self._sock.bind(("127.0.0.1", port))
        self._sock.setblocking(False)
        self._poller = select.poll()
        self._poller.register(self._sock, select.POLLIN)
        self.port: int = self._sock.getsockname()[1]
        self.peers: list[tuple[str, int]] = []
        for p in peers:
            self.add_peer(p)
        self.channel_info = f"udp:127.0.0.1:{self.port}"
        self._open = True
        self._pending: deque[can.Message] = deque()  # the rest of a datagram of several frames
        super().__init__(channel=self.channel_info, **kwargs)

    def add_peer(self, port: int) -> None:
        if not 0 < int(port) < 65536:
            raise ConfigError(f"UDP bus peer port {port} is not a port (1..65535)")
        self.peers.append(("127.0.0.1", int(port)))

    def fileno(self) -> int:
        return self._sock.fileno()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._send_datagram(encode_frame(msg, time.time()))

    def send_many(self, msgs: Sequence[can.Message]) -> None:
        """Send frames as one datagram to each peer (in order; all stamped with one time).

        Raises:
            can.CanOperationError: a closed bus, a failed send, or more than
                :data:`MAX_FRAMES_PER_DATAGRAM` frames.
        """
        if not msgs:
            return
        if len(msgs) > MAX_FRAMES_PER_DATAGRAM:
            raise can.CanOperationError(f"UDP bus: {len(msgs)} frames in one datagram, at most {MAX_FRAMES_PER_DATAGRAM}")
        ts = time.time()
        self._send_datagram(b"".join([encode_frame(m, ts) for m in msgs]))

    def _send_datagram(self, datagram: bytes) -> None:
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")
        for peer in self.peers:
            try:
                self._sock.sendto(datagram, peer)
            except ConnectionRefusedError:
                pass  # a peer that has gone away (a cable pulled): the others still get the frame
            except OSError as e:
                raise can.CanOperationError(f"UDP bus: send to {peer[1]} failed: {e}") from e

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")
        if self._pending:
            return self._pending.popleft(), False
        # Ask first, then receive: a receive on an empty non-blocking socket raises, and the
        # exception costs more than the question (a control loop asks several times a cycle).
        # poll() for "is there one now", select() for a wait: it keeps microseconds where
        # poll() would round the timeout up to a whole millisecond.
        if timeout == 0:
            if not self._poller.poll(0):
                return None, False
        elif not select.select([self._sock], [], [], timeout)[0]:
            return None, False
        try:
            data = self._sock.recv(_DATAGRAM_BYTES)
        except (BlockingIOError, ConnectionRefusedError):  # gone meanwhile; an ICMP "port unreachable" of an earlier send
            return None, False
        frames = decode_frames(data, self.channel_info)
        if len(frames) > 1:
            self._pending.extend(frames[1:])
        return frames[0], False

    def shutdown(self) -> None:
        if self._open:
            self._open = False
            super().shutdown()
            self._sock.close()
