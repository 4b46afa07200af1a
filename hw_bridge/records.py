"""Records: the flight recorder (last 2 s of cycles, dumped on every safety stop) and the session
log (all CAN traffic through python-can's ASC writer + a JSONL of cycles).

Crash safety: a growing file is written as ``NAME.part`` with append + flush after every line
(a crash loses at most the cycle being written) and renamed to ``NAME`` when finished; finished
single files (flight records, the session header and summary) are written to a temporary name,
fsynced and renamed into place, so a reader never sees half a file.
"""
from __future__ import annotations

import json
import os
import threading
from collections import deque
from pathlib import Path

import can

from .protocol import StopCause

CYCLES_FILE = "cycles.jsonl"
CAN_FILE = "can.asc"
HEADER_FILE = "session.json"
SUMMARY_FILE = "summary.json"
TARE_FILE = "tare.json"
SCHEMA_VERSION = 1


from skills.files import write_atomic  # noqa: E402  (one crash-safe writer for the project)


class FlightRecorder:
    """Ring buffer of the last ``seconds`` of cycle records (dicts)."""

    def __init__(self, rate_hz: float, seconds: float = 2.0):
        self.buffer: deque = deque(maxlen=max(1, int(round(rate_hz * seconds))))
        self.dumps: list[Path] = []

    def add(self, record: dict) -> None:
        self.buffer.append(record)

    def dump(self, directory: Path, cycle: int, cause: StopCause) -> Path:
        """Write the buffer as ``flight-<cycle>-<cause label>.json`` (atomically); returns the path."""
        directory.mkdir(parents=True, exist_ok=True)
        path = directory / f"flight-{cycle:07d}-{cause.label}.json"
        write_atomic(path, json.dumps({"schema_version": SCHEMA_VERSION, "cycle": cycle, "cause": cause.label,
                                       "cycles": list(self.buffer)}))
        self.dumps.append(path)
        return path


class _FlushingWriter(can.Listener):
    """An ASC writer that flushes after every frame (frames come from the bus thread and the
    control thread, hence the lock)."""

    def __init__(self, path: Path):
        self._writer = can.ASCWriter(str(path))
        self._lock = threading.Lock()
        self.frames = 0
        self.closed = False

    def on_message_received(self, msg: can.Message) -> None:
        with self._lock:
            if self.closed:
                return
            self._writer.on_message_received(msg)
            self._writer.file.flush()
            self.frames += 1

    def stop(self) -> None:
        with self._lock:
            if not self.closed:
                self.closed = True
                self._writer.stop()


class SessionLog:
    """A session directory: ``session.json`` (header), ``can.asc`` (every frame the bridge sent
    or received), ``cycles.jsonl`` (one line per cycle) and ``flight-*.json``.

    Args:
        directory: created if missing; must not hold a previous session.
        header: JSON-able dict (plan, monitor config, limits, calibration, bias ...).
    """

    def __init__(self, directory: str | Path, header: dict):
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        if (self.dir / CYCLES_FILE).exists() or (self.dir / f"{CYCLES_FILE}.part").exists():
            raise FileExistsError(f"{self.dir} already holds a session log; give a new directory")
        write_atomic(self.dir / HEADER_FILE, json.dumps({"schema_version": SCHEMA_VERSION, **header}))
        self._cycles = open(self.dir / f"{CYCLES_FILE}.part", "a")
        self.can = _FlushingWriter(self.dir / f"part-{CAN_FILE}")
        self.lines = 0
        self.closed = False

    def write_file(self, name: str, obj: dict) -> None:
        """A finished JSON file in the session directory (atomic), e.g. the tare."""
        write_atomic(self.dir / name, json.dumps(obj))

    def write_cycle(self, record: dict) -> None:
        self._cycles.write(json.dumps(record, separators=(",", ":")) + "\n")
        self._cycles.flush()
        self.lines += 1

    def close(self, summary: dict) -> None:
        """Finish the files (rename the .part files) and write ``summary.json``."""
        if self.closed:
            return
        self.closed = True
        self._cycles.close()
        self.can.stop()
        os.replace(self.dir / f"{CYCLES_FILE}.part", self.dir / CYCLES_FILE)
        os.replace(self.dir / f"part-{CAN_FILE}", self.dir / CAN_FILE)
        write_atomic(self.dir / SUMMARY_FILE, json.dumps(summary, indent=1))
