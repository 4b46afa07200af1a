"""The bridge's bus endpoint: logged sends, one Notifier, and the frame dispatcher.

python-can's Notifier thread dies on an unhandled bus error and tells nobody (the exception is
only stored in ``notifier.exception``); listeners are not told about receive timeouts either.
:meth:`BusEndpoint.bus_error` is the missing watchdog: the streamer polls it every cycle.

While a stream runs the endpoint receives in the control loop instead (:meth:`take_over`): the
Notifier thread stops, the loop reads the bus itself while it waits for the F/T reading and
drains it once a cycle (:meth:`poll`), and the clients' waits pump the bus (their ``pump``). A
second Python thread woken by every frame took the interpreter from the loop at every frame, and
its hand-overs were most of the loop's decision time. :meth:`hand_back` restarts the Notifier.
"""
from __future__ import annotations

import threading
import time

import can

from . import protocol
from .protocol import STOP_ID, BridgeHeartbeat, BridgeState, StopCause, StopFrame

#: Node id the bridge puts in its STOP frames.
BRIDGE_NODE = 0x00


class BusEndpoint:
    """Args:
        bus: the bridge's python-can bus (own messages not received).
        listeners: objects with ``on_message(msg)`` (the device clients).
        log: an optional ``can.Listener`` that gets every frame sent and received.
        notifier_timeout_s: the Notifier's receive timeout, s.
    """

    def __init__(self, bus: can.BusABC, listeners: list, log: can.Listener | None = None,
                 notifier_timeout_s: float = 0.05):
        self.bus = bus
        self.clients = list(listeners)
        self.log = log
        self.stop_frame: StopFrame | None = None
        self.frame_errors: list[str] = []
        self.rx = 0
        self.tx = 0
        self._lock = threading.Lock()
        self._hb = 0
        self._notifier_timeout_s = notifier_timeout_s
        self.polling = False
        self._rx_error: BaseException | None = None
        self._closed = False
        self.notifier = self._new_notifier()

    def _new_notifier(self) -> can.Notifier:
        # The log goes in as a plain function: Notifier.stop() stops its Listener objects, and
        # the log must outlive the Notifiers of take_over / hand_back (its session closes it).
        rx_listeners = [self._dispatch] + ([self._log_rx] if self.log is not None else [])
        return can.Notifier(self.bus, rx_listeners, timeout=self._notifier_timeout_s)

    def _log_rx(self, msg: can.Message) -> None:
        assert self.log is not None
        self.log.on_message_received(msg)

    def take_over(self) -> None:
        """Receive in the caller's thread from now on: stop the Notifier and let the clients'
        waits pump the bus through :meth:`poll` (idempotent)."""
        if self.polling or self._closed:
            return
        self.notifier.stop(timeout=1.0)
        if self.notifier.exception is not None and self._rx_error is None:
            self._rx_error = self.notifier.exception
        self.polling = True
        for c in self.clients:
            if hasattr(c, "pump"):
                c.pump = self.poll

    def hand_back(self) -> None:
        """Receive in a Notifier thread again (idempotent)."""
        if not self.polling or self._closed:
            return
        for c in self.clients:
            if hasattr(c, "pump"):
                c.pump = None
        self.polling = False
        if self._rx_error is None:
            self.notifier = self._new_notifier()

    def poll(self, timeout_s: float = 0.0) -> None:
        """Receive and dispatch frames: wait up to ``timeout_s`` for the first, then take every
        frame already there. A receive error is kept (:meth:`bus_error` reports it) and ends
        receiving, as it ends a Notifier thread."""
        if self._rx_error is not None:
            return
        try:
            msg = self.bus.recv(max(timeout_s, 0.0))
            while msg is not None:
                self._dispatch(msg)
                if self.log is not None:
                    self.log.on_message_received(msg)
                msg = self.bus.recv(0.0)
        except Exception as e:  # noqa: BLE001 - any receive failure is a bus fault for the monitor
            self._rx_error = e

    def _dispatch(self, msg: can.Message) -> None:
        self.rx += 1
        if msg.arbitration_id == STOP_ID and not msg.is_extended_id:
            try:
                f = StopFrame.decode(msg)
            except protocol.FrameError as e:
                # A malformed frame at the STOP id is still somebody asking to stop.
                self.frame_errors.append(str(e))
                f = StopFrame(StopCause.PROTOCOL, 0xFF)
            if self.stop_frame is None:
                self.stop_frame = f
            return
        for c in self.clients:
            c.on_message(msg)

    def send(self, msg: can.Message) -> None:
        """Send and log a frame (the log sees it even if the receive thread is dead)."""
        msg.timestamp = time.time()  # the log's timestamp; the virtual bus stamps its own copies
        msg.is_rx = False
        with self._lock:
            # Logged before it goes out, so a reply can never precede its request in the log.
            if self.log is not None:
                self.log.on_message_received(msg)
            self.bus.send(msg)
            self.tx += 1

    def send_many(self, msgs: list[can.Message]) -> None:
        """Send and log frames that go out together (a cycle's utensil setpoints), in order: in
        one write where the bus can (:meth:`hw_bridge.sim.udp_bus.UdpBus.send_many`), one frame
        after the other where it cannot (a real CAN interface)."""
        many = getattr(self.bus, "send_many", None)
        if many is None:
            for m in msgs:
                self.send(m)
            return
        ts = time.time()
        with self._lock:
            for m in msgs:
                m.timestamp, m.is_rx = ts, False
                if self.log is not None:
                    self.log.on_message_received(m)
            many(msgs)
            self.tx += len(msgs)

    def bus_error(self) -> str | None:
        """Text of a receive failure (of the Notifier thread, or of :meth:`poll`), or None while
        receiving is healthy."""
        if self._rx_error is not None:
            return f"CAN receive failed: {self._rx_error!r}"
        if self.polling:
            return None
        n = self.notifier
        if n.exception is not None:
            return f"CAN receive thread died: {n.exception!r}"
        readers = [r for r in getattr(n, "_readers", []) if isinstance(r, threading.Thread)]
        if readers and not all(r.is_alive() for r in readers) and not n.stopped:
            return "CAN receive thread is not running"
        return None

    def broadcast_stop(self, cause: StopCause) -> None:
        self.send(StopFrame(cause, BRIDGE_NODE).encode())

    def heartbeat(self, state: BridgeState, cause: StopCause) -> None:
        self.send(BridgeHeartbeat(self._hb, state, cause).encode())
        self._hb += 1

    def close(self) -> None:
        """Stop the receive thread (idempotent)."""
        self._closed = True
        if not self.notifier.stopped:
            self.notifier.stop(timeout=1.0)
