"""hw_bridge: stream a validated plan to the arm and the utensil, F/T over CAN with phase stops
and safety stops, dead-man timeouts, flight recorder, session logs and replay, and
hardware-in-the-loop runs against simulated devices on a python-can virtual bus.

>>> from hw_bridge.hil import prepare, run_once
>>> robot, plan, report = prepare("franka_panda", "push_pos_x")
>>> run = run_once(robot, plan, report.trajectory, wall_at_m=0.015)   # stepped clock
>>> run.result.phase_stops, run.result.safety_stops

See README.md in this folder.
"""
from .errors import BackendUnavailable, ConfigError, FaultActive, FrameError, HwBridgeError, LogFormatError, ReplyTimeout
from .protocol import StopCause
from .stop_logic import CycleInputs, Decision, MonitorConfig, StopKind, StopMonitor
from .streamer import StreamConfig, Streamer, StreamResult

__all__ = ["BackendUnavailable", "ConfigError", "CycleInputs", "Decision", "FaultActive", "FrameError", "HwBridgeError",
           "LogFormatError", "MonitorConfig", "ReplyTimeout", "StopCause", "StopKind", "StopMonitor", "StreamConfig",
           "StreamResult", "Streamer"]
