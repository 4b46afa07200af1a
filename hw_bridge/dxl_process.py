"""FLAIR's Dynamixel utensil driven from a process of its own.

:class:`~hw_bridge.dxl_utensil.DynamixelUtensil` runs ``dynamixel_sdk``'s packet handling, which
is Python, in a worker thread every 8 ms: in the bridge's process that worker competes with the
control loop for the interpreter, and the loop's cycles wait for it. A USB serial adapter does not
need to be opened by the bridge's process, so here a child process opens the port and runs the
same client there (its write-and-read cycle unchanged), and the bridge and the child share only
two small blocks of memory:

- the setpoint (pitch, roll position rad and velocity feed-forward rad/s), written by the bridge
  each cycle and read by the child at the start of each of its cycles;
- the servos' readings (:class:`~hw_bridge.dxl_utensil.ServoReadings`), written by the child after
  each read and read by the bridge's stop monitor each cycle.

Each block is a sequence lock (an odd sequence number while it is being written, a reader retries
until it reads the same even number before and after), so neither side ever waits for the other.
The Estop is an event the child sleeps on between its cycles: it turns the torque off as soon as it
is set, not at the next cycle. A child that dies stops publishing: its servos' readings age (the
monitor's heartbeat limit stops the stream) and :attr:`~DynamixelUtensilProcess.error` says the
worker is gone (a protocol stop at the next cycle).

Times cross the process boundary as ``time.monotonic`` readings, the same clock in both processes:
the bridge must run on a :class:`~hw_bridge.clock.MonotonicClock` (a stepped clock's devices are
stepped in its own process; use :class:`~hw_bridge.dxl_utensil.DynamixelUtensil` there).

The child comes from a fork server (:mod:`hw_bridge.child_process`). As with any multiprocessing
child it imports the main module: a script that uses this class must guard its entry point with
``if __name__ == "__main__":``.
"""
from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from .child_process import ChildPlacement, forkserver_context
from .clock import Clock, MonotonicClock
from .errors import BackendUnavailable, ConfigError, HwBridgeError, ReplyTimeout
from .utensil import UtensilStatus

#: Layout of the readings block (doubles): the sequence number, then these fields.
_SEQ = 0
_OK_T = (1, 2)  # NaN before the first good read
_HW = (3, 4)
_TORQUE = (5, 6)
_POS = (7, 8)
_VEL = (9, 10)
_CUR = (11, 12)
_FAILED, _STALE = 13, 14
_LOOP_T = 15  # the child's last cycle, monotonic s
_ERR_LEN = 16  # bytes of the sticky error text in the error block (0: none)
_N_READINGS = 17
#: Setpoint block: the sequence number, q pitch, q roll, qd pitch, qd roll.
_N_SETPOINT = 5
_ERR_BYTES = 512

#: How long the child may fall silent before the bridge asks whether it still lives, s.
_SILENT_CHECK_S = 0.05


class WorkerProcessError(HwBridgeError):
    """The utensil's worker process did not start, or did not answer a command in time."""


def _write_locked(block: Any, values: list[float]) -> None:
    seq = block[_SEQ]
    block[_SEQ] = seq + 1
    block[1:1 + len(values)] = values
    block[_SEQ] = seq + 2


def _read_locked(block: Any, n: int, tries: int = 1000) -> list[float] | None:
    """The block's n fields after its sequence number, or None if it was being written for all
    ``tries`` looks (a writer that died mid-write)."""
    for _ in range(tries):
        s0 = block[_SEQ]
        if s0 % 2 == 0:
            vals = block[1:1 + n]
            if block[_SEQ] == s0:
                return vals
        time.sleep(0)
    return None


def _serve(port_name: str, options: dict, readings, setpoint, err_text, estop, stop, conn,
           placement: ChildPlacement) -> None:
    """The child: open the port, arm on command, then write-and-read every period until told to stop."""
    from .dxl_utensil import PORT_ERRORS, DynamixelUtensil, open_port

    try:
        placement.apply()
        u = DynamixelUtensil(open_port(port_name), MonotonicClock(), worker=False, **options)
    except BaseException as e:  # the parent raises it
        conn.send(("error", type(e).__name__, str(e)))
        return
    conn.send(("ready",))
    err_len = 0

    def publish() -> None:
        nonlocal err_len
        if u.error is not None and not err_len:  # sticky: written once, before the readings that say so
            text = u.error.encode("utf-8", "replace")[:_ERR_BYTES]
            err_text[:len(text)] = text
            err_len = len(text)
        r = u.readings()
        ok = [math.nan if t is None else t for t in r.ok_t_s]
        _write_locked(readings, [*ok, *r.hardware_error, float(r.torque_on[0]), float(r.torque_on[1]), *r.pos_rad,
                                 *r.vel_rad_s, *r.current_a, r.failed_reads, r.stale_replies, time.monotonic(),
                                 float(err_len)])

    try:
        while True:  # commands until armed
            cmd = conn.recv()
            if cmd[0] == "close":
                return
            _, hold, timeout_s = cmd
            try:
                u.arm(np.asarray(hold, float), timeout_s)
            except ReplyTimeout as e:
                publish()
                conn.send(("error", "ReplyTimeout", str(e)))
                continue
            publish()
            conn.send(("armed",))
            break
        seen = setpoint[_SEQ]
        next_t = time.monotonic()
        while not stop.is_set():
            if estop.is_set():
                u.estop()
                estop.clear()
            if setpoint[_SEQ] != seen:
                vals = _read_locked(setpoint, _N_SETPOINT - 1)
                if vals is not None:
                    seen = setpoint[_SEQ]
                    u.set_position(np.asarray(vals[:2]), np.asarray(vals[2:]))
            try:
                u.step()
            except PORT_ERRORS as e:  # the adapter unplugged, the port gone
                if u.error is None:
                    u.error = f"Dynamixel: serial port {port_name} failed: {e}"
                publish()
                return  # the readings age and the error stops the stream
            publish()
            next_t += u.period_s
            rest = next_t - time.monotonic()
            if rest > 0:
                estop.wait(rest)  # an Estop wakes the child at once
            else:
                next_t = time.monotonic()  # late: the next cycle now, not a burst of catch-up cycles
    finally:
        u.close()


class DynamixelUtensilProcess:
    """The Dynamixel utensil (:class:`~hw_bridge.dxl_utensil.DynamixelUtensil`: same modes,
    gains, limits, faults) with its worker in a child process. Same interface as the ODrive
    :class:`~hw_bridge.utensil.UtensilClient` (``status``, ``arm``, ``set_position``, ``estop``,
    ``error``, ``close``).

    Args:
        port_name: the servos' serial device (e.g. /dev/ttyUSB0, or a simulator's pseudo-terminal).
        clock: the bridge clock; a :class:`~hw_bridge.clock.MonotonicClock`.
        start_timeout_s: how long to wait for the child to open the port, s.
        placement: the child's CPUs and niceness (default: every CPU, nice 0).
        **options: :class:`~hw_bridge.dxl_utensil.DynamixelUtensil` keyword arguments (ids, gain,
            period_s, mode, position_limits_rad).

    Raises:
        ConfigError: a clock other than a MonotonicClock.
        ValueError: a bad option (another operating mode, a limit whose minimum is not below its maximum).
        BackendUnavailable: the port cannot be opened, or dynamixel-sdk is missing.
        WorkerProcessError: the child did not start within ``start_timeout_s``.
    """

    def __init__(self, port_name: str, clock: Clock, start_timeout_s: float = 10.0,
                 placement: ChildPlacement = ChildPlacement(), **options):
        if not isinstance(clock, MonotonicClock):
            raise ConfigError(f"DynamixelUtensilProcess needs a MonotonicClock (its child reads time.monotonic), "
                              f"not {type(clock).__name__}; on a stepped clock use DynamixelUtensil")
        self.clock = clock
        self.port_name = str(port_name)
        ctx = forkserver_context()
        self._readings = ctx.RawArray("d", _N_READINGS)
        self._readings[_OK_T[0]] = self._readings[_OK_T[1]] = math.nan
        self._setpoint = ctx.RawArray("d", _N_SETPOINT)
        self._err_text = ctx.RawArray("c", _ERR_BYTES)
        self._estop, self._stop = ctx.Event(), ctx.Event()
        self._conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_serve, name="dynamixel-utensil",
                                   args=(self.port_name, options, self._readings, self._setpoint, self._err_text,
                                         self._estop, self._stop, child, placement), daemon=True)
        self.process.start()
        child.close()
        self._error: str | None = None
        self._last: list[float] = [math.nan] * (_N_READINGS - 1)
        reply = self._reply(start_timeout_s, "open the port")
        if reply[0] == "error":
            self.process.join(2.0)
            exc = {"BackendUnavailable": BackendUnavailable, "ValueError": ValueError}.get(reply[1], WorkerProcessError)
            raise exc(reply[2])

    def _reply(self, timeout_s: float, what: str) -> tuple:
        if not self._conn.poll(timeout_s):
            self.process.kill()
            raise WorkerProcessError(f"the Dynamixel worker process did not {what} within {timeout_s} s")
        try:
            return self._conn.recv()
        except EOFError:
            self.process.join(2.0)
            raise WorkerProcessError(
                f"the Dynamixel worker process exited (code {self.process.exitcode}) before it could {what}; a "
                "script that runs it must guard its entry point with `if __name__ == \"__main__\":`") from None

    def arm(self, hold_rad: np.ndarray, timeout_s: float = 0.5) -> None:
        """Arm both servos holding ``hold_rad`` (2,) rad (see :meth:`DynamixelUtensil.arm`) and start
        the child's cycle.

        Raises:
            ReplyTimeout: a servo did not answer, refused a write, or reports a hardware error.
        """
        self.set_position(np.asarray(hold_rad, float), np.zeros(2))
        self._conn.send(("arm", [float(v) for v in np.asarray(hold_rad, float)], float(timeout_s)))
        reply = self._reply(timeout_s + 5.0, "arm the servos")
        if reply[0] == "error":
            raise ReplyTimeout(reply[2])

    def _fields(self) -> list[float]:
        vals = _read_locked(self._readings, _N_READINGS - 1)
        if vals is not None:
            self._last = vals
        return self._last

    def readings(self):
        """The child's last published :class:`~hw_bridge.dxl_utensil.ServoReadings`."""
        from .dxl_utensil import ServoReadings

        f = self._fields()
        ok = tuple(None if math.isnan(f[i - 1]) else f[i - 1] for i in _OK_T)
        g = lambda idx, conv: (conv(f[idx[0] - 1]), conv(f[idx[1] - 1]))  # noqa: E731
        return ServoReadings(ok, g(_HW, int), g(_TORQUE, bool), g(_POS, float), g(_VEL, float), g(_CUR, float),
                             int(f[_FAILED - 1]), int(f[_STALE - 1]))

    def status(self) -> UtensilStatus:
        return self.readings().status(self.clock.now())

    @property
    def error(self) -> str | None:
        """A sticky error: the child's (a corrupt status packet, the serial port gone), or the
        child's own end."""
        if self._error is not None:
            return self._error
        f = self._fields()
        n = int(f[_ERR_LEN - 1]) if not math.isnan(f[_ERR_LEN - 1]) else 0
        if n:
            self._error = bytes(self._err_text[:n]).decode("utf-8", "replace")
        elif not math.isnan(f[_LOOP_T - 1]) and time.monotonic() - f[_LOOP_T - 1] > _SILENT_CHECK_S \
                and not self._stop.is_set() and not self.process.is_alive():
            self._error = f"Dynamixel: the utensil's worker process exited (code {self.process.exitcode})"
        return self._error

    def set_position(self, q_rad: np.ndarray, qd_rad_s: np.ndarray) -> None:
        """Pitch and roll setpoints (2,) rad with velocity feed-forward (2,) rad/s."""
        _write_locked(self._setpoint, [float(q_rad[0]), float(q_rad[1]), float(qd_rad_s[0]), float(qd_rad_s[1])])

    def estop(self) -> None:
        """Zero velocity (velocity mode) and torque off on both servos, by the child as soon as it wakes."""
        self._estop.set()

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop the child (it closes the port); idempotent."""
        self._stop.set()
        if self.process.is_alive():
            try:
                self._conn.send(("close",))  # a child still waiting for "arm"
            except (BrokenPipeError, OSError):
                pass
        self.process.join(timeout_s)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(timeout_s)
        self._conn.close()
