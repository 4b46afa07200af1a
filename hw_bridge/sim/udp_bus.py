"""A CAN bus that crosses processes: every node is a UDP socket on 127.0.0.1 and a frame sent by
one node is a datagram to each of its peers.

The simulated devices of a real-time HIL run live in their own process
(:mod:`hw_bridge.sim.device_process`); this is the bus between them and the bridge, in place of
the cable. It keeps CAN's broadcast (every peer gets every frame) and its per-sender order (one
UDP socket to another on the loopback interface neither reorders nor drops while the receiver
keeps up). A frame carries its sender's ``time.time()`` stamp, as python-can's virtual bus does,
so a passive node measures latencies on one clock.
"""
from __future__ import annotations

import select
import socket
import struct
import time
from collections.abc import Sequence

import can

from ..errors import ConfigError

# timestamp, arbitration id, flags, dlc, payload length; then the payload (<= 64 bytes)
_HEAD = struct.Struct("<dIBBB")
_EXT, _RTR, _ERR, _FD, _BRS, _ESI = 1, 2, 4, 8, 16, 32
#: Receive buffer per node: at 1 kHz and six frames a cycle a second of traffic fits.
RCVBUF_BYTES = 1 << 20


def encode_frame(msg: can.Message, timestamp: float) -> bytes:
    flags = ((_EXT if msg.is_extended_id else 0) | (_RTR if msg.is_remote_frame else 0)
             | (_ERR if msg.is_error_frame else 0) | (_FD if msg.is_fd else 0)
             | (_BRS if msg.bitrate_switch else 0) | (_ESI if msg.error_state_indicator else 0))
    data = bytes(msg.data)
    return _HEAD.pack(timestamp, msg.arbitration_id, flags, msg.dlc, len(data)) + data


def decode_frame(datagram: bytes, channel: str | None = None) -> can.Message:
    """Raises:
        can.CanOperationError: a datagram that is no frame of this bus."""
    if len(datagram) < _HEAD.size:
        raise can.CanOperationError(f"UDP bus: a {len(datagram)}-byte datagram is shorter than a frame header")
    ts, arb, flags, dlc, n = _HEAD.unpack_from(datagram)
    data = datagram[_HEAD.size:]
    if len(data) != n:
        raise can.CanOperationError(f"UDP bus: frame 0x{arb:X} says {n} payload bytes, carries {len(data)}")
    return can.Message(timestamp=ts, arbitration_id=arb, is_extended_id=bool(flags & _EXT),
                       is_remote_frame=bool(flags & _RTR), is_error_frame=bool(flags & _ERR),
                       is_fd=bool(flags & _FD), bitrate_switch=bool(flags & _BRS),
                       error_state_indicator=bool(flags & _ESI), dlc=dlc, data=bytearray(data),
                       channel=channel, is_rx=True)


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
        self.port: int = self._sock.getsockname()[1]
        self.peers: list[tuple[str, int]] = []
        for p in peers:
            self.add_peer(p)
        self.channel_info = f"udp:127.0.0.1:{self.port}"
        self._open = True
        super().__init__(channel=self.channel_info, **kwargs)

    def add_peer(self, port: int) -> None:
        if not 0 < int(port) < 65536:
            raise ConfigError(f"UDP bus peer port {port} is not a port (1..65535)")
        self.peers.append(("127.0.0.1", int(port)))

    def fileno(self) -> int:
        return self._sock.fileno()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")
        datagram = encode_frame(msg, time.time())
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
        try:
            data = self._sock.recv(256)
        except BlockingIOError:
            if timeout == 0:
                return None, False
            ready, _, _ = select.select([self._sock], [], [], timeout)
            if not ready:
                return None, False
            try:
                data = self._sock.recv(256)
            except BlockingIOError:
                return None, False
        except ConnectionRefusedError:  # an ICMP "port unreachable" of an earlier send
            return None, False
        return decode_frame(data, self.channel_info), False

    def shutdown(self) -> None:
        if self._open:
            self._open = False
            super().shutdown()
            self._sock.close()
