"""Simulated Dynamixel servos behind a fake serial port that speaks Protocol 2.0
(:mod:`hw_bridge.dynamixel`): PING, READ, WRITE, SYNC_READ, SYNC_WRITE, with CRC checks and status
packets, so that ROBOTIS's ``dynamixel_sdk`` runs against it unchanged (:func:`fake_port_handler`).

A servo follows its goal ideally within its velocity limit (velocity mode: at the goal velocity;
position mode: towards the goal position), integrated on the wall clock whenever the bus is used.
Settable by fault injection: ``hardware_error`` (bits of the Hardware Error Status; like a real
servo, an overload or an overheating turns its torque off, and every status packet carries the
alert bit), ``silent`` (it stops answering: the SDK's reads time out), ``corrupt_next`` (its next
status packet has a wrong CRC).
"""
from __future__ import annotations

import threading
import time

from .. import dynamixel as dx
from ..errors import FrameError


class SimServo:
    """One XC330-like servo: a control table of CONTROL_TABLE_SIZE bytes and an ideal motor."""

    def __init__(self, dxl_id: int, pos_rad: float = 0.0, velocity_limit_rad_s: float = 8.0, t0_s: float | None = None):
        self.id = dxl_id
        self.table = bytearray(dx.CONTROL_TABLE_SIZE)
        self._write(dx.ADDR_OPERATING_MODE, int(dx.OperatingMode.VELOCITY), 1)
        self._write(dx.ADDR_VELOCITY_LIMIT, int(round(velocity_limit_rad_s / dx.VELOCITY_UNIT_RAD_S)), 4)
        self._write(dx.ADDR_MAX_POSITION_LIMIT, 4095, 4)
        self.pos_rad = float(pos_rad)
        self.vel_rad_s = 0.0
        self.hardware_error = 0
        self.silent = False
        self.corrupt_next = False
        self.reads = 0
        self._t = time.monotonic() if t0_s is None else t0_s
        self._sync()

    def _write(self, addr: int, value: int, size: int) -> None:
        self.table[addr:addr + size] = dx.le(value, size)

    def _read(self, addr: int, size: int, signed: bool = True) -> int:
        return dx.from_le(bytes(self.table[addr:addr + size]), signed)

    #: How late a lost answer is noticed: the SDK's read timeout (2 x 16 ms latency timer + 2 ms).
    heartbeat_period_s = 0.04

    @property
    def heartbeat_enabled(self) -> bool:
        """False: the servo stops answering (a pulled cable), as an ODrive's heartbeats stop."""
        return not self.silent

    @heartbeat_enabled.setter
    def heartbeat_enabled(self, on: bool) -> None:
        self.silent = not on

    def inject_fault(self) -> None:
        """An overload: the hardware error bit is set and the servo turns its torque off."""
        self.hardware_error |= dx.HW_OVERLOAD

    @property
    def torque_on(self) -> bool:
        return bool(self.table[dx.ADDR_TORQUE_ENABLE])

    def step(self, now: float) -> None:
        dt = max(0.0, now - self._t)
        self._t = now
        vmax = self._read(dx.ADDR_VELOCITY_LIMIT, 4) * dx.VELOCITY_UNIT_RAD_S
        if self.hardware_error & (dx.HW_OVERLOAD | dx.HW_OVERHEATING):
            self.table[dx.ADDR_TORQUE_ENABLE] = 0
        v = 0.0
        if self.torque_on:
            mode = self.table[dx.ADDR_OPERATING_MODE]
            if mode == dx.OperatingMode.VELOCITY:
                v = self._read(dx.ADDR_GOAL_VELOCITY, 4) * dx.VELOCITY_UNIT_RAD_S
            else:
                goal = self._read(dx.ADDR_GOAL_POSITION, 4) * dx.PULSE_TO_RAD
                v = (goal - self.pos_rad) / dt if dt > 0 else 0.0
            v = max(-vmax, min(vmax, v))
        self.pos_rad += v * dt
        self.vel_rad_s = v
        self._sync()

    def _sync(self) -> None:
        self._write(dx.ADDR_PRESENT_POSITION, int(round(self.pos_rad / dx.PULSE_TO_RAD)), 4)
        self._write(dx.ADDR_PRESENT_VELOCITY, int(round(self.vel_rad_s / dx.VELOCITY_UNIT_RAD_S)), 4)
        self._write(dx.ADDR_PRESENT_CURRENT, int(round(abs(self.vel_rad_s) * 20)), 2)
        self.table[dx.ADDR_HARDWARE_ERROR] = self.hardware_error & 0xFF

    def error_byte(self, result: int = 0) -> int:
        return (dx.STATUS_ALERT if self.hardware_error else 0) | result

    def write(self, addr: int, data: bytes) -> int:
        """Returns the status result code (0, or 7 access error for a read-only address)."""
        if addr < 0 or addr + len(data) > len(self.table):
            return 4
        if addr >= dx.ADDR_PRESENT_CURRENT or addr == dx.ADDR_HARDWARE_ERROR:
            return 7
        if addr in (dx.ADDR_OPERATING_MODE, dx.ADDR_VELOCITY_LIMIT) and self.torque_on:
            return 7  # EEPROM area: writable only with the torque off
        self.table[addr:addr + len(data)] = data
        return 0

    def read(self, addr: int, size: int) -> bytes | None:
        if addr < 0 or addr + size > len(self.table):
            return None
        self.reads += 1
        return bytes(self.table[addr:addr + size])


class FakeSerial:
    """The pyserial object ``dynamixel_sdk.PortHandler`` reads and writes: instruction packets in,
    status packets out, answered at once by the servos on it."""

    def __init__(self, servos: list[SimServo], now=time.monotonic):
        self.servos = {s.id: s for s in servos}
        self.now = now
        self._rx = bytearray()  # host -> servos, not yet a whole packet
        self._tx = bytearray()  # servos -> host
        self._lock = threading.Lock()
        self.errors: list[str] = []
        self.is_open = True
        #: status packets that arrive late, keyed by the address of the sync read they arrive just
        #: before the answer to (a servo's answer to an earlier read that timed out, under load)
        self.late: dict[int, bytes] = {}

    # -- the pyserial surface the SDK uses --------------------------------------------------
    @property
    def in_waiting(self) -> int:
        return len(self._tx)

    def reset_input_buffer(self) -> None:
        with self._lock:
            self._tx.clear()

    def close(self) -> None:
        self.is_open = False

    def write(self, data) -> int:
        with self._lock:
            self._rx += bytes(data)
            while True:
                try:
                    pkt, used = dx.split_packet(bytes(self._rx))
                except FrameError as e:
                    self.errors.append(str(e))
                    self._rx.clear()  # a real servo answers a bad CRC with a CRC-error status: not modelled
                    break
                del self._rx[:used]
                if pkt is None:
                    break
                self._handle(pkt)
        return len(data)

    def read(self, n: int) -> bytes:
        with self._lock:
            out = bytes(self._tx[:n])
            del self._tx[:n]
        if not out:
            time.sleep(0.0002)  # a serial read that found nothing waits a little, as a port does
        return out

    # -- the servos -------------------------------------------------------------------------
    def _reply(self, s: SimServo, result: int, params: bytes = b"") -> None:
        if s.silent:
            return
        pkt = bytearray(dx.encode_status(s.id, s.error_byte(result), params))
        if s.corrupt_next:
            s.corrupt_next = False
            pkt[-1] ^= 0xFF
        self._tx += pkt

    def _handle(self, pkt: dx.Packet) -> None:
        now = self.now()
        for s in self.servos.values():
            s.step(now)
        p, inst = pkt.params, pkt.instruction
        if inst == dx.Instruction.SYNC_WRITE and pkt.dxl_id == dx.BROADCAST_ID:
            addr, size = dx.from_le(p[0:2], False), dx.from_le(p[2:4], False)
            i = 4
            while i + 1 + size <= len(p):
                target = self.servos.get(p[i])
                if target is not None and not target.silent:
                    target.write(addr, p[i + 1:i + 1 + size])
                i += 1 + size
            return
        if inst == dx.Instruction.SYNC_READ and pkt.dxl_id == dx.BROADCAST_ID:
            addr, size = dx.from_le(p[0:2], False), dx.from_le(p[2:4], False)
            self._tx += self.late.pop(addr, b"")
            for dxl_id in p[4:]:
                target = self.servos.get(dxl_id)
                if target is not None:
                    data = target.read(addr, size)
                    self._reply(target, 4 if data is None else 0, data or b"")
            return
        found = self.servos.get(pkt.dxl_id)
        if found is None:
            return  # nobody with that ID on the bus: the host's read times out
        s = found
        if inst == dx.Instruction.PING:
            self._reply(s, 0, dx.le(1200, 2) + bytes([52]))  # model number, firmware
        elif inst == dx.Instruction.READ:
            data = s.read(dx.from_le(p[0:2], False), dx.from_le(p[2:4], False))
            self._reply(s, 4 if data is None else 0, data or b"")
        elif inst == dx.Instruction.WRITE:
            self._reply(s, s.write(dx.from_le(p[0:2], False), p[2:]))
        else:
            self._reply(s, 2)


def fake_port_handler(servos: list[SimServo], now=time.monotonic):
    """A ``dynamixel_sdk.PortHandler`` whose serial port is a :class:`FakeSerial` with ``servos``,
    which move on the clock ``now`` (the bridge's, for a stepped HIL run)."""
    from dynamixel_sdk import PortHandler

    class FakePortHandler(PortHandler):
        def setupPort(self, cflag_baud):  # noqa: N802 (the SDK's name)
            self.ser = FakeSerial(servos, now)
            self.is_open = True
            self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
            return True

    port = FakePortHandler("fake-dynamixel")
    port.openPort()
    return port


def servo_pair(pos_rad: tuple[float, float] = (0.0, 0.0), t0_s: float | None = None) -> list[SimServo]:
    """FLAIR's pitch (ID 50) and roll (ID 100) servos (their clock starts at ``t0_s``; default now)."""
    return [SimServo(dx.PITCH_ID, pos_rad[0], t0_s=t0_s), SimServo(dx.ROLL_ID, pos_rad[1], t0_s=t0_s)]


class PtyServos:
    """Servos behind a pseudo-terminal, as a USB serial adapter puts real ones behind a tty: the
    bridge opens :attr:`path` with ``dynamixel_sdk`` (:func:`~hw_bridge.dxl_utensil.open_port`),
    in another process if need be, and a thread here answers on the pty's other side through a
    :class:`FakeSerial`. For a device process: the servos then share no interpreter with the
    bridge, as real ones do not.

    Raises:
        OSError: no pseudo-terminal could be opened.
    """

    def __init__(self, servos: list[SimServo], now=time.monotonic):
        import os
        import tty

        self.servos = servos
        self._fake = FakeSerial(servos, now)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # binary packets: no line discipline, no echo
        self.path: str = os.ttyname(self._slave)
        self._stop = threading.Event()
        self.errors: list[str] = []
        self._thread = threading.Thread(target=self._loop, name="sim-dynamixel-pty", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        import os
        import select

        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.05)
            if not ready:
                continue
            try:
                data = os.read(self._master, 4096)
            except OSError as e:  # the pty was closed
                if not self._stop.is_set():
                    self.errors.append(repr(e))
                return
            self._fake.write(data)
            out = self._fake.read(len(self._fake._tx)) if self._fake.in_waiting else b""
            if out:
                os.write(self._master, out)

    def stop(self) -> None:
        import os

        self._stop.set()
        self._thread.join(1.0)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
