"""Host-side client of FLAIR's 2-DoF utensil on two Dynamixel servos (Protocol 2.0, through
ROBOTIS's ``dynamixel_sdk``): the same interface as the ODrive :class:`hw_bridge.utensil.UtensilClient`
(``status``, ``arm``, ``set_position``, ``estop``, ``error``), so the streamer and the stop monitor
use either.

Velocity mode, as FLAIR drives them: each setpoint (position, velocity feed-forward) becomes a goal
velocity ``qd + gain (q - present)``, capped at the servo's velocity limit, written to both servos
in one sync write. Position mode (the servos' extended position mode: the roll turns without end,
and angles are signed) writes the setpoint as the goal position, the servos moving to it at most at
their velocity limit (the profile velocity). Joint position limits, when given, hold on the host in
both modes (the servos apply their own only in single-turn position mode): a setpoint beyond one is
held at it, and in velocity mode a servo at a limit is not driven further out. A worker thread owns the serial port (the SDK's port is not shared between
threads): every ``period_s`` it writes the newest setpoint and sync-reads present current,
velocity and position (and the hardware error status when a servo raises its Alert bit). A servo's "heartbeat" is its last read that
succeeded: one that stops answering (a serial timeout, a pulled cable) ages like an ODrive whose
heartbeats stopped, and the stop monitor ends the stream on it; a status packet whose CRC fails
is a sticky protocol error (``error``); a hardware error bit is an axis error (a utensil fault). The Estop turns both servos' torque off (and zeroes their goal velocity
first, so that re-enabling the torque does not jump).
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np

from . import dynamixel as dx
from .clock import Clock
from .errors import BackendUnavailable, ReplyTimeout
from .odrive import AxisState
from .utensil import UtensilStatus


def _sdk():
    try:
        import dynamixel_sdk
    except ImportError as e:  # pragma: no cover - it is a dependency; a broken install says so
        raise BackendUnavailable(f"the Dynamixel utensil needs dynamixel-sdk ({e})") from None
    return dynamixel_sdk


@dataclass(frozen=True)
class ServoReadings:
    """Pitch and roll's last good reads. ok_t_s: clock time of each servo's last complete read
    (state and error status), s, None before the first; hardware_error: Hardware Error Status bits;
    torque_on; pos_rad, vel_rad_s, current_a: present position rad, velocity rad/s, current A;
    failed_reads: reads that failed (a timeout, a corrupt packet); stale_replies: late status
    packets skipped."""

    ok_t_s: tuple[float | None, float | None]
    hardware_error: tuple[int, int]
    torque_on: tuple[bool, bool]
    pos_rad: tuple[float, float]
    vel_rad_s: tuple[float, float]
    current_a: tuple[float, float]
    failed_reads: int
    stale_replies: int

    def status(self, now_s: float) -> UtensilStatus:
        """What the stop monitor reads of these at clock time ``now_s``: each servo's age since its
        last good read (inf before the first), hardware error, torque as an axis state, position."""
        ages = tuple(math.inf if t is None else now_s - t for t in self.ok_t_s)
        states = tuple(int(AxisState.CLOSED_LOOP_CONTROL if on else AxisState.IDLE) for on in self.torque_on)
        return UtensilStatus((ages[0], ages[1]), self.hardware_error, (states[0], states[1]), self.pos_rad)


#: The worker's write-and-read period, s: the control cycle of ROBOTIS's own Dynamixel framework
#: (``control_cycle = 8`` ms in its Protocol 2.0 managers' robot files). Each cycle is a sync write
#: and a sync read in Python; the host's position loop (gain 4 1/s, a 250 ms time constant) does
#: not need it faster, and the velocity feed-forward carries the motion between cycles.
WORKER_PERIOD_S = 0.008


class DynamixelUtensil:
    """Args:
        port: a ``dynamixel_sdk.PortHandler`` already open at 1 Mbps (``open_port(name)``), or a
            fake one (:func:`hw_bridge.sim.dynamixel.fake_port_handler`).
        clock: the bridge clock.
        ids: (pitch id, roll id) (FLAIR: 50, 100).
        gain: position gain of the velocity command, 1/s (FLAIR's wrist controller: 4).
        period_s: the worker's write-and-read period, s.
        worker: run the worker thread (real time); False: the owner calls :meth:`step` (a
            stepped HIL clock runs it as a ticker).
        mode: ``OperatingMode.VELOCITY`` (FLAIR's) or ``OperatingMode.EXTENDED_POSITION``.
        position_limits_rad: ((pitch min, max), (roll min, max)) rad (infinite for none), or None.

    Raises:
        ValueError: another operating mode, or a limit whose minimum is not below its maximum.
    """

    MODES = (dx.OperatingMode.VELOCITY, dx.OperatingMode.EXTENDED_POSITION)

    def __init__(self, port, clock: Clock, ids: tuple[int, int] = (dx.PITCH_ID, dx.ROLL_ID), gain: float = 4.0,
                 period_s: float = WORKER_PERIOD_S, worker: bool = True, mode: dx.OperatingMode = dx.OperatingMode.VELOCITY,
                 position_limits_rad: tuple[tuple[float, float], tuple[float, float]] | None = None):
        sdk = _sdk()
        self.sdk, self.port, self.clock = sdk, port, clock
        self.ids = (int(ids[0]), int(ids[1]))
        self.gain, self.period_s = float(gain), float(period_s)
        if mode not in self.MODES:
            raise ValueError(f"Dynamixel utensil mode {mode!r}; allowed: {', '.join(m.name for m in self.MODES)}")
        self.mode = dx.OperatingMode(mode)
        lim = ((-math.inf, math.inf), (-math.inf, math.inf)) if position_limits_rad is None else position_limits_rad
        self.limits = tuple((float(lo), float(hi)) for lo, hi in lim)
        if len(self.limits) != 2 or any(not lo < hi for lo, hi in self.limits):
            raise ValueError(f"position_limits_rad {position_limits_rad!r}: two (min, max) pairs with min < max")
        self.ph = sdk.PacketHandler(2.0)
        goal = dx.ADDR_GOAL_VELOCITY if self.mode is dx.OperatingMode.VELOCITY else dx.ADDR_GOAL_POSITION
        self._write = sdk.GroupSyncWrite(port, self.ph, goal, 4)
        self._lock = threading.Lock()
        self._setpoint: tuple[np.ndarray, np.ndarray] | None = None
        self._ok_t: list[float | None] = [None, None]
        self._pos = [0.0, 0.0]
        self._vel = [0.0, 0.0]
        self._current = [0.0, 0.0]
        self._hw = [0, 0]
        self._torque = [False, False]
        self._vmax = [math.inf, math.inf]
        self.error: str | None = None
        self.failed_reads = 0
        self.stale_replies = 0
        self._stop = threading.Event()
        self._estop = threading.Event()
        self._thread: threading.Thread | None = None
        self.worker = worker
        self._armed = False

    # -- configuration (before the worker runs) ----------------------------------------------
    def _check(self, what: str, result: int, err: int, dxl_id: int) -> None:
        if result != self.sdk.COMM_SUCCESS:
            raise ReplyTimeout(f"Dynamixel {dxl_id}: {what}: {self.ph.getTxRxResult(result)}")
        if err & 0x7F:
            raise ReplyTimeout(f"Dynamixel {dxl_id}: {what}: {dx.RESULT_NAMES.get(err & 0x7F, err)}")

    def arm(self, hold_rad: np.ndarray, timeout_s: float = 0.5) -> None:
        """Ping both servos, set the operating mode and read their velocity limits (torque off; in
        position mode the profile velocity is set to that limit), enable the torque holding
        ``hold_rad`` (2,), and start the worker; wait until both answer.

        Raises:
            ReplyTimeout: a servo did not answer, refused a write, or reports a hardware error.
        """
        for k, i in enumerate(self.ids):
            _, result, err = self.ph.ping(self.port, i)
            self._check("ping", result, err, i)
            hw, result, err = self.ph.read1ByteTxRx(self.port, i, dx.ADDR_HARDWARE_ERROR)
            self._check("read hardware error", result, err, i)
            if hw:
                raise ReplyTimeout(f"Dynamixel {i}: hardware error {dx.describe_hardware_error(hw)}; "
                                   "clear it (reboot the servo) before arming")
            result, err = self.ph.write1ByteTxRx(self.port, i, dx.ADDR_TORQUE_ENABLE, 0)
            self._check("torque off", result, err, i)
            result, err = self.ph.write1ByteTxRx(self.port, i, dx.ADDR_OPERATING_MODE, int(self.mode))
            self._check(f"{self.mode.name.lower()} mode", result, err, i)
            vl, result, err = self.ph.read4ByteTxRx(self.port, i, dx.ADDR_VELOCITY_LIMIT)
            self._check("read velocity limit", result, err, i)
            self._vmax[k] = vl * dx.VELOCITY_UNIT_RAD_S
            if self.mode is dx.OperatingMode.VELOCITY:
                result, err = self.ph.write4ByteTxRx(self.port, i, dx.ADDR_GOAL_VELOCITY, 0)
                self._check("zero goal velocity", result, err, i)
            else:
                result, err = self.ph.write4ByteTxRx(self.port, i, dx.ADDR_PROFILE_VELOCITY, vl)
                self._check("profile velocity", result, err, i)
                pos, result, err = self.ph.read4ByteTxRx(self.port, i, dx.ADDR_PRESENT_POSITION)
                self._check("read present position", result, err, i)
                # the goal is where it stands: enabling the torque does not jump
                result, err = self.ph.write4ByteTxRx(self.port, i, dx.ADDR_GOAL_POSITION, pos)
                self._check("goal at present position", result, err, i)
            result, err = self.ph.write1ByteTxRx(self.port, i, dx.ADDR_TORQUE_ENABLE, 1)
            self._check("torque on", result, err, i)
            self._torque[k] = True
        self.set_position(np.asarray(hold_rad, float), np.zeros(2))
        self._armed = True
        if self.worker:
            self._thread = threading.Thread(target=self._loop, name="dynamixel-utensil", daemon=True)
            self._thread.start()
        else:
            self.step()
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            if all(t is not None for t in self._ok_t):
                return
            time.sleep(0.002)
        raise ReplyTimeout(f"Dynamixel utensil: no state read from both servos within {timeout_s} s: {self.status()}")

    # -- worker -------------------------------------------------------------------------------
    def step(self, t_s: float | None = None) -> None:
        """One write of the newest setpoint and one read of both servos (the worker's cycle)."""
        if not self._armed:
            return
        if self._estop.is_set():
            self._do_estop()
            self._estop.clear()
        with self._lock:
            sp = self._setpoint
        if sp is not None and any(self._torque):
            self._send(sp)
        self._poll()

    def _loop(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                self.step()
            except PORT_ERRORS as e:  # the adapter unplugged, the port gone
                with self._lock:
                    if self.error is None:
                        self.error = f"Dynamixel: serial port {self.port.getPortName()} failed: {e}"
                return  # the servos' state ages and the error stops the stream
            next_t += self.period_s
            time.sleep(max(0.0, next_t - time.monotonic()))

    def _send(self, sp: tuple[np.ndarray, np.ndarray]) -> None:
        q, qd = sp
        self._write.clearParam()
        for k, i in enumerate(self.ids):
            lo, hi = self.limits[k]
            qk = min(hi, max(lo, float(q[k])))
            if self.mode is not dx.OperatingMode.VELOCITY:
                self._write.addParam(i, list(dx.le(int(round(qk / dx.PULSE_TO_RAD)), 4)))
                continue
            v = float(qd[k]) + self.gain * (qk - self._pos[k])
            if (self._pos[k] >= hi and v > 0) or (self._pos[k] <= lo and v < 0):
                v = 0.0  # at a limit: not further out
            v = max(-self._vmax[k], min(self._vmax[k], v))
            self._write.addParam(i, list(dx.le(int(round(v / dx.VELOCITY_UNIT_RAD_S)), 4)))
        self._write.txPacket()

    def _sync_read(self, address: int, length: int) -> tuple[int, dict[int, tuple[int, bytes]]]:
        """One sync read of ``length`` bytes at ``address`` from both servos: the SDK's result code
        and each servo's (status packet error byte, bytes). A status packet that is not this read's
        answer (another length: the late answer to an earlier read that timed out) is skipped, not
        taken for this one's, which the SDK's ``GroupSyncRead`` would do (a state read short of its
        bytes, or a hardware-error read given the first byte of a current)."""
        sdk = self.sdk
        result = self.ph.syncReadTx(self.port, address, length, list(self.ids), len(self.ids), False)
        if result != sdk.COMM_SUCCESS:
            return result, {}
        want = set(self.ids)
        got: dict[int, tuple[int, bytes]] = {}
        while want:
            pkt, result = self.ph.rxPacket(self.port, False)
            if result != sdk.COMM_SUCCESS:
                return result, got
            n_params = sdk.DXL_MAKEWORD(pkt[sdk.PKT_LENGTH_L], pkt[sdk.PKT_LENGTH_H]) - 4  # less inst, error, CRC
            if pkt[sdk.PKT_ID] not in want or n_params != length:
                self.stale_replies += 1
                continue
            want.discard(pkt[sdk.PKT_ID])
            got[pkt[sdk.PKT_ID]] = (int(pkt[sdk.PKT_ERROR]), bytes(pkt[sdk.PKT_PARAMETER0 + 1:sdk.PKT_PARAMETER0 + 1 + length]))
        return result, got

    def _poll(self) -> None:
        """One sync read of both servos' state, and of their hardware error status when a status
        packet raises its Alert bit (Protocol 2.0 sets it while a hardware error is latched: a
        servo whose Alert is clear has none). A read that fails leaves both servos' last good state
        to age (a sync read counts whole)."""
        result, state = self._sync_read(*dx.PRESENT_BLOCK)
        if result != self.sdk.COMM_SUCCESS:
            self._failed(result)
            return
        now = self.clock.now()
        hw_ok, hw = True, {i: 0 for i in self.ids}
        if any(err & dx.STATUS_ALERT for err, _ in state.values()):
            hw_result, hw_read = self._sync_read(dx.ADDR_HARDWARE_ERROR, 1)
            hw_ok = hw_result == self.sdk.COMM_SUCCESS
            if hw_ok:
                hw = {i: data[0] for i, (_, data) in hw_read.items()}
            else:
                self._failed(hw_result)
        start = dx.PRESENT_BLOCK[0]

        def field(data: bytes, addr: int, size: int) -> int:
            return dx.from_le(data[addr - start:addr - start + size])

        with self._lock:
            for k, i in enumerate(self.ids):
                data = state[i][1]
                self._current[k] = field(data, dx.ADDR_PRESENT_CURRENT, 2) * dx.CURRENT_UNIT_A
                self._vel[k] = field(data, dx.ADDR_PRESENT_VELOCITY, 4) * dx.VELOCITY_UNIT_RAD_S
                self._pos[k] = field(data, dx.ADDR_PRESENT_POSITION, 4) * dx.PULSE_TO_RAD
                if hw_ok:  # a servo is fresh only with both its state and its error status known
                    self._hw[k] = hw[i]
                    self._ok_t[k] = now

    def _failed(self, result: int) -> None:
        """A read that failed: a timeout ages the servos (the monitor's heartbeat limit stops the
        stream); a corrupt status packet (its CRC) is a sticky protocol error, as a bad CAN frame is."""
        self.failed_reads += 1
        if result == self.sdk.COMM_RX_CORRUPT and self.error is None:
            self.error = f"Dynamixel: corrupt status packet ({self.ph.getTxRxResult(result)})"

    def _do_estop(self) -> None:
        if self.mode is dx.OperatingMode.VELOCITY:  # the goal written each cycle is the velocity
            self._write.clearParam()
            for i in self.ids:
                self._write.addParam(i, list(dx.le(0, 4)))
            self._write.txPacket()
        for k, i in enumerate(self.ids):
            self.ph.write1ByteTxOnly(self.port, i, dx.ADDR_TORQUE_ENABLE, 0)
            self._torque[k] = False

    # -- control thread -----------------------------------------------------------------------
    def readings(self) -> ServoReadings:
        """Both servos' last good reads, as :class:`ServoReadings` (what
        :class:`hw_bridge.dxl_process.DynamixelUtensilProcess` hands from its process to the bridge's)."""
        with self._lock:
            return ServoReadings((self._ok_t[0], self._ok_t[1]), (self._hw[0], self._hw[1]),
                                 (self._torque[0], self._torque[1]), (self._pos[0], self._pos[1]),
                                 (self._vel[0], self._vel[1]), (self._current[0], self._current[1]),
                                 self.failed_reads, self.stale_replies)

    def status(self) -> UtensilStatus:
        return self.readings().status(self.clock.now())

    def set_position(self, q_rad: np.ndarray, qd_rad_s: np.ndarray) -> None:
        """Pitch and roll setpoints (2,) rad with velocity feed-forward (2,) rad/s."""
        with self._lock:
            self._setpoint = (np.array(q_rad, float), np.array(qd_rad_s, float))

    def estop(self) -> None:
        """Zero velocity (velocity mode) and torque off on both servos (done by the worker at its
        next wake-up, or here when it is not running)."""
        if self._thread is not None and self._thread.is_alive():
            self._estop.set()
        else:
            self._do_estop()

    def close(self) -> None:
        """Stop the worker and close the port."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)
        try:
            self.port.closePort()
        except OSError:
            pass  # already gone


#: What a serial port that has gone away raises under the SDK: pyserial's SerialException (an
#: OSError) from a read or write, or termios.error (not an OSError) from flushing its buffers.
try:
    import termios as _termios

    PORT_ERRORS: tuple[type[BaseException], ...] = (OSError, _termios.error)
except ImportError:  # pragma: no cover - not POSIX
    PORT_ERRORS = (OSError,)

#: How long one read of the servos' port waits for the bytes it asks for, s (pyserial's timeout;
#: the SDK's own packet timeout still decides when a reply is late).
SERIAL_READ_TIMEOUT_S = 0.0005

#: ``[devices] utensil_mode`` -> the servos' operating mode.
MODE_OF_CONFIG = {"velocity": dx.OperatingMode.VELOCITY, "position": dx.OperatingMode.EXTENDED_POSITION}


def dynamixel_options(robot) -> dict:
    """:class:`DynamixelUtensil` keyword arguments from a robot's config: the operating mode of its
    ``[devices] utensil_mode`` and the utensil joints' position limits (``[utensil.limits]``)."""
    lo, hi = robot.limits.position_min[-2:], robot.limits.position_max[-2:]
    return {"mode": MODE_OF_CONFIG[robot.config.devices.utensil_mode],
            "position_limits_rad": ((float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1])))}


def open_port(name: str, baud_rate: int = dx.BAUD_RATE):
    """A ``dynamixel_sdk.PortHandler`` on a serial device (e.g. /dev/ttyUSB0), opened at ``baud_rate``.

    Raises:
        BackendUnavailable: the port cannot be opened.
    """
    sdk = _sdk()
    port = sdk.PortHandler(name)
    try:
        ok = port.openPort() and port.setBaudRate(baud_rate)
    except Exception as e:  # pyserial raises SerialException for a missing device
        raise BackendUnavailable(f"cannot open the Dynamixel port {name}: {e}") from None
    if not ok:
        raise BackendUnavailable(f"cannot open the Dynamixel port {name} at {baud_rate} baud")
    # The SDK reads with a zero timeout and spins until a status packet is whole: a read that
    # waits a little on the port instead hands the interpreter to the control loop meanwhile.
    port.ser.timeout = SERIAL_READ_TIMEOUT_S
    return port
