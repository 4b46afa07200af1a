"""The in-process CAN bus of the simulated devices: python-can's virtual bus without its
per-receiver ``deepcopy`` and with lock-free receive queues.

python-can's :class:`~can.interfaces.virtual.VirtualBus` deep-copies every frame once for every
other node on the channel; for a 6-frame cycle on three nodes that was a third of the bridge's
time per cycle. A frame's fields are plain values and its payload is copied into a new
``bytearray``, so each receiver still gets its own frame (a receiver that edits it, such as a
fault that corrupts a payload, changes nobody else's).
"""
from __future__ import annotations

import queue
import time

import can
from can.interfaces import virtual
from can.interfaces.virtual import VirtualBus


class LoopbackBus(VirtualBus):
    """A :class:`VirtualBus` whose :meth:`send` copies a frame by its fields. Nodes of one channel
    must all be LoopbackBus or all VirtualBus (they share the channel's queues either way)."""

    def __init__(self, channel: str, **kwargs) -> None:
        super().__init__(channel=channel, **kwargs)
        # queue.Queue takes a condition variable per put and get; a SimpleQueue (unbounded, like
        # a socket's receive buffer that never fills in a test) does neither.
        with virtual.channels_lock:
            i = next(i for i, q in enumerate(self.channel) if q is self.queue)
            self.queue = self.channel[i] = queue.SimpleQueue()  # type: ignore[assignment,call-overload]

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        all_sent = True
        for bus_queue in self.channel:
            own = bus_queue is self.queue
            if own and not self.receive_own_messages:
                continue
            copy = can.Message(timestamp=timestamp, arbitration_id=msg.arbitration_id,
                               is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                               is_error_frame=msg.is_error_frame, channel=self.channel_id, dlc=msg.dlc,
                               data=bytearray(msg.data), is_fd=msg.is_fd, is_rx=not own,
                               bitrate_switch=msg.bitrate_switch, error_state_indicator=msg.error_state_indicator,
                               check=False)
            try:
                bus_queue.put(copy, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")


def loopback_bus(channel: str) -> LoopbackBus:
    """A node on the in-process channel ``channel`` (created on first use)."""
    return LoopbackBus(channel=channel)
