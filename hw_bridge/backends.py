"""Which device link the bridge talks to: the F/T sensor's and the utensil's backends."""
from __future__ import annotations

from enum import Enum


class FtBackend(Enum):
    """The F/T sensor's link."""

    #: an ATI F/T OEM board on the CAN bus (:mod:`hw_bridge.ati`, :class:`hw_bridge.ft_client.FtClient`)
    ATI_CAN = "ati_can"
    #: an ATI Net F/T box, RDT over UDP (:mod:`hw_bridge.netft`, :class:`hw_bridge.netft_client.NetFtClient`)
    NETFT = "netft"


class UtensilBackend(Enum):
    """The utensil drives' link."""

    #: two ODrive axes, CAN Simple (:mod:`hw_bridge.odrive`, :class:`hw_bridge.utensil.UtensilClient`)
    ODRIVE = "odrive"
    #: two Dynamixel servos, Protocol 2.0 on a serial port (:mod:`hw_bridge.dynamixel`,
    #: :class:`hw_bridge.dxl_utensil.DynamixelUtensil`)
    DYNAMIXEL = "dynamixel"


class DynamixelWorker(Enum):
    """Where the Dynamixel utensil's write-and-read cycle runs in real time."""

    #: a child process that owns the serial port (:class:`hw_bridge.dxl_process.DynamixelUtensilProcess`)
    PROCESS = "process"
    #: a thread of the bridge's process (:class:`hw_bridge.dxl_utensil.DynamixelUtensil`), which
    #: competes with the control loop for the interpreter
    THREAD = "thread"
