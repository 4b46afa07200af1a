"""ATI F/T OEM CAN board codec (ATI 9610-05-1030 layout) and the host-side calibration.

11-bit id = (base_id << 4) | opcode; replies are big-endian. Reading the strain gauges:

* request: id base|0x0, no data;
* reply 1: id base|0x0, 8 bytes = status (uint16), SG0, SG2, SG4 (int16);
* reply 2: id base|0x1, 6 bytes = SG1, SG3, SG5 (int16).

Counts-per-unit: request id base|0x7 (no data) -> reply base|0x7, 8 bytes = counts per force
unit (uint32), counts per torque unit (uint32).

Scaling and bias happen on the host: ``wrench = C (SG - bias) / cpu`` with the force counts for
rows 0-2 and the torque counts for rows 3-5 (:class:`Calibration`).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field

import can
import numpy as np

from .errors import ConfigError, FrameError
from .frames import check_frame

OP_READ_SG = 0x0
OP_READ_SG_2 = 0x1
OP_COUNTS_PER_UNIT = 0x7

#: Status word bits (ATI 9610-05-1030).
STATUS_WATCHDOG_RESET = 1 << 0
STATUS_TEMP_LOW = 1 << 11
STATUS_TEMP_HIGH = 1 << 12
STATUS_CAN_BUS_ERROR = 1 << 14
STATUS_ANY_ERROR = 1 << 15
#: Bits that make a reading unusable (any of them -> device fault).
STATUS_FAULT_MASK = STATUS_WATCHDOG_RESET | STATUS_TEMP_LOW | STATUS_TEMP_HIGH | STATUS_CAN_BUS_ERROR | STATUS_ANY_ERROR


def describe_status(status: int) -> str:
    """Human-readable list of the set status bits ("ok" when none)."""
    names = {STATUS_WATCHDOG_RESET: "watchdog reset", STATUS_TEMP_LOW: "temperature low",
             STATUS_TEMP_HIGH: "temperature high", STATUS_CAN_BUS_ERROR: "CAN bus error",
             STATUS_ANY_ERROR: "error"}
    set_bits = [n for b, n in names.items() if status & b]
    return ", ".join(set_bits) if set_bits else "ok"


@dataclass(frozen=True)
class AtiIds:
    """The ids of one board. ``base_id`` <= 0x7F."""

    base_id: int = 0x20

    def __post_init__(self) -> None:
        if not 0 <= self.base_id <= 0x7F:
            raise ConfigError(f"ATI base_id 0x{self.base_id:X} must be in 0x00..0x7F")

    def id(self, opcode: int) -> int:
        return (self.base_id << 4) | opcode

    def opcode_of(self, can_id: int) -> int | None:
        """The opcode of a frame of this board, or None for any other id."""
        return can_id & 0xF if (can_id >> 4) == self.base_id else None


@dataclass(frozen=True, eq=False)
class GaugeReply1:
    status: int
    sg024: tuple[int, int, int]


@dataclass(frozen=True, eq=False)
class GaugeReply2:
    sg135: tuple[int, int, int]


def encode_request(ids: AtiIds, opcode: int = OP_READ_SG) -> can.Message:
    return can.Message(arbitration_id=ids.id(opcode), is_extended_id=False, data=b"")


def encode_gauge_replies(ids: AtiIds, status: int, sg: np.ndarray) -> tuple[can.Message, can.Message]:
    """The two reply frames for raw gauges sg (6,) int16 counts (simulator side)."""
    g = [int(v) for v in np.clip(np.round(sg), -32768, 32767)]
    m1 = can.Message(arbitration_id=ids.id(OP_READ_SG), is_extended_id=False,
                     data=struct.pack(">Hhhh", status & 0xFFFF, g[0], g[2], g[4]))
    m2 = can.Message(arbitration_id=ids.id(OP_READ_SG_2), is_extended_id=False,
                     data=struct.pack(">hhh", g[1], g[3], g[5]))
    return m1, m2


def decode_reply1(ids: AtiIds, msg: can.Message) -> GaugeReply1:
    status, a, b, c = struct.unpack(">Hhhh", check_frame(msg, ids.id(OP_READ_SG), 8, "ATI", "gauge reply 1"))
    return GaugeReply1(status, (a, b, c))


def decode_reply2(ids: AtiIds, msg: can.Message) -> GaugeReply2:
    a, b, c = struct.unpack(">hhh", check_frame(msg, ids.id(OP_READ_SG_2), 6, "ATI", "gauge reply 2"))
    return GaugeReply2((a, b, c))


def merge_gauges(r1: GaugeReply1, r2: GaugeReply2) -> np.ndarray:
    """(6,) raw gauges SG0..SG5 from the two replies."""
    s0, s2, s4 = r1.sg024
    s1, s3, s5 = r2.sg135
    return np.array([s0, s1, s2, s3, s4, s5], dtype=float)


def encode_counts_reply(ids: AtiIds, counts_force: int, counts_torque: int) -> can.Message:
    return can.Message(arbitration_id=ids.id(OP_COUNTS_PER_UNIT), is_extended_id=False,
                       data=struct.pack(">II", counts_force, counts_torque))


def decode_counts_reply(ids: AtiIds, msg: can.Message) -> tuple[int, int]:
    cf, ct = struct.unpack(">II", check_frame(msg, ids.id(OP_COUNTS_PER_UNIT), 8, "ATI", "counts-per-unit reply"))
    if cf == 0 or ct == 0:
        raise FrameError(f"ATI counts-per-unit reply has a zero count (force {cf}, torque {ct})")
    return cf, ct


@dataclass(frozen=True, eq=False)
class Calibration:
    """Host-side scaling of raw gauges.

    Attributes:
        matrix: (6, 6) calibration matrix C (gauge counts -> unit counts).
        counts_per_force: counts per N (rows 0-2).
        counts_per_torque: counts per N m (rows 3-5).
    """

    matrix: np.ndarray
    counts_per_force: float
    counts_per_torque: float
    _inverse: np.ndarray = field(init=False, repr=False)  # C^-1, set in __post_init__

    def __post_init__(self) -> None:
        m = np.array(self.matrix, dtype=float)
        if m.shape != (6, 6) or not np.all(np.isfinite(m)):
            raise ConfigError(f"ATI calibration matrix must be a finite (6, 6) array, got shape {m.shape}")
        if not (self.counts_per_force > 0 and self.counts_per_torque > 0):
            raise ConfigError("ATI counts per unit must be > 0 "
                              f"(force {self.counts_per_force}, torque {self.counts_per_torque})")
        m.setflags(write=False)
        object.__setattr__(self, "matrix", m)
        inv = np.linalg.inv(m)
        inv.setflags(write=False)
        object.__setattr__(self, "_inverse", inv)

    @property
    def scale(self) -> np.ndarray:
        """(6,) 1 / counts-per-unit per row."""
        return np.array([1 / self.counts_per_force] * 3 + [1 / self.counts_per_torque] * 3)

    def wrench(self, gauges: np.ndarray, bias: np.ndarray) -> np.ndarray:
        """(6,) [Fx, Fy, Fz (N), Tx, Ty, Tz (N m)] from raw gauges (6,) and bias (6,)."""
        return (self.matrix @ (np.asarray(gauges, float) - bias)) * self.scale

    def gauges(self, wrench: np.ndarray) -> np.ndarray:
        """Inverse (simulator side): raw gauge counts (6,) that read as ``wrench`` at zero bias."""
        return self._inverse @ (np.asarray(wrench, float) / self.scale)


def nano25_like_calibration(seed: int = 25) -> Calibration:
    """A well-conditioned calibration in the shape of a Nano25's (about 0.01 N and 0.5 mN m per
    gauge count): identity plus seeded cross-coupling of up to 5 %. Not a real sensor's matrix."""
    rng = np.random.default_rng(seed)
    m = np.eye(6) + rng.uniform(-0.05, 0.05, (6, 6))
    return Calibration(m, counts_per_force=100.0, counts_per_torque=2000.0)
