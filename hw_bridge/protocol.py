"""Bus-wide CAN ids and the bridge's own frames (heartbeat, STOP).

Id map of the 11-bit bus (lower id = higher arbitration priority):

=============  ==============================================================
0x000          STOP: any node may send it; every node stops (highest priority)
0x001          bridge heartbeat (counter, state, fault cause)
0x020-0x05F    ODrive CAN Simple nodes 1 (pitch) and 2 (roll): node << 5 | cmd
0x200-0x20F    ATI F/T OEM CAN board, base id 0x20: base << 4 | opcode
=============  ==============================================================

Payloads of the bridge frames are little-endian, like ODrive's.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

import can

from .errors import FrameError
from .frames import check_frame

STOP_ID = 0x000
BRIDGE_HEARTBEAT_ID = 0x001


class StopCause(IntEnum):
    """Why a safety stop happened: the code carried by the STOP frame and the heartbeat."""

    NONE = 0
    FORCE_LIMIT = 1
    FT_STALE = 2
    FT_STUCK = 3
    FT_FAULT = 4
    UTENSIL_HEARTBEAT = 5
    UTENSIL_FAULT = 6
    JOINT_LIMIT = 7
    SPEED_LIMIT = 8
    STOP_FRAME = 9
    ARM_FAULT = 10
    BUS_FAULT = 11
    PROTOCOL = 12
    OPERATOR = 13
    OVERRUN = 14

    @property
    def label(self) -> str:
        """The cause's name in logs, reports and flight-record file names ("force_limit")."""
        return self.name.lower()

    @classmethod
    def from_label(cls, label: str) -> StopCause:
        """The cause whose :attr:`label` is ``label`` (the inverse, for reading logs back).

        Raises:
            ValueError: no cause has that label (the message lists the known ones).
        """
        for c in cls:
            if c.label == label:
                return c
        raise ValueError(f"unknown stop cause {label!r}; known: {', '.join(c.label for c in cls)}")


class BridgeState(IntEnum):
    IDLE = 0
    STREAMING = 1
    STOPPING = 2
    FAULT = 3
    DONE = 4


@dataclass(frozen=True)
class StopFrame:
    """STOP (id 0x000, 2 bytes): cause code (uint8), sender node id (uint8)."""

    cause: StopCause
    sender: int

    def encode(self) -> can.Message:
        return can.Message(arbitration_id=STOP_ID, is_extended_id=False,
                           data=struct.pack("<BB", int(self.cause), self.sender & 0xFF))

    @classmethod
    def decode(cls, msg: can.Message) -> StopFrame:
        cause, sender = struct.unpack("<BB", check_frame(msg, STOP_ID, 2, "bridge", "STOP"))
        try:
            return cls(StopCause(cause), sender)
        except ValueError:
            raise FrameError(f"STOP frame cause code {cause} is not a StopCause (0..{max(StopCause)})") from None


@dataclass(frozen=True)
class BridgeHeartbeat:
    """Bridge heartbeat (id 0x001, 4 bytes): counter (uint16, wraps), state (uint8), cause (uint8)."""

    counter: int
    state: BridgeState
    cause: StopCause

    def encode(self) -> can.Message:
        return can.Message(arbitration_id=BRIDGE_HEARTBEAT_ID, is_extended_id=False,
                           data=struct.pack("<HBB", self.counter & 0xFFFF, int(self.state), int(self.cause)))

    @classmethod
    def decode(cls, msg: can.Message) -> BridgeHeartbeat:
        c, s, k = struct.unpack("<HBB", check_frame(msg, BRIDGE_HEARTBEAT_ID, 4, "bridge", "heartbeat"))
        try:
            return cls(c, BridgeState(s), StopCause(k))
        except ValueError:
            raise FrameError(f"bridge heartbeat has an unknown state {s} or cause {k}") from None

