"""The one strict check every CAN decoder of the bridge (ATI, ODrive, bridge frames) runs
before it unpacks a payload.

One rule set for every device, so a frame the F/T decoder refuses is refused by the utensil's
too; the device clients keep the first FrameError as their sticky error (a PROTOCOL stop).
"""
from __future__ import annotations

import can

from .errors import FrameError


def check_frame(msg: can.Message, can_id: int, dlc: int, device: str, what: str) -> bytes:
    """The payload of ``msg`` if it is a standard (11-bit) data frame with id ``can_id`` and
    exactly ``dlc`` data bytes.

    Args:
        msg: the received frame.
        can_id: the id the decoder expects.
        dlc: the payload length the decoder expects, bytes.
        device: who speaks the protocol, for the message ("ATI", "ODrive", "bridge").
        what: the frame's name in that protocol, for the message ("gauge reply 1").

    Raises:
        FrameError: naming ``device`` and ``what``, for an extended id, an error frame, a
            remote frame, another id or another length (checked in that order).
    """
    name = f"{device} {what}"
    if msg.is_extended_id:
        raise FrameError(f"{name}: extended (29-bit) id 0x{msg.arbitration_id:X}, expected a standard data frame")
    if msg.is_error_frame:
        raise FrameError(f"{name}: error frame, expected a standard data frame")
    # A remote frame carries a dlc but no data: checked before the length so it is not
    # reported as "0 data bytes".
    if msg.is_remote_frame:
        raise FrameError(f"{name} (0x{msg.arbitration_id:03X}): remote frame, expected a standard data frame")
    if msg.arbitration_id != can_id:
        raise FrameError(f"{name}: id 0x{msg.arbitration_id:03X}, expected 0x{can_id:03X}")
    if len(msg.data) != dlc:
        raise FrameError(f"{name} (0x{can_id:03X}): {len(msg.data)} data bytes, expected {dlc}")
    return bytes(msg.data)
