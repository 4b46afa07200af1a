"""Records: the flight recorder (last 2 s of cycles, dumped on every safety stop) and the session
log (all CAN traffic through python-can's ASC writer, every Net F/T datagram as a JSONL line of
its bytes, and a JSONL of cycles).

Off the control loop: the session log's writes (cycle lines, CAN frames, flight records) go
through a queue to one writer thread, so a cycle only hands its record over; writing and
flushing (and serializing a 2 s flight record) never stall the loop.

Crash safety: a growing file is written as ``NAME.part`` with append + flush after every line
(a crash loses the lines still queued, a few cycles at most, and the one being written) and
renamed to ``NAME`` when finished; finished single files (flight records, the session header and
summary) are written to a temporary name, fsynced and renamed into place, so a reader never
sees half a file.
"""
from __future__ import annotations

import json
import os
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

import can

from .protocol import StopCause

CYCLES_FILE = "cycles.jsonl"
CAN_FILE = "can.asc"
#: Every RDT datagram to and from a Net F/T box, one JSON line each: ``{"t": bridge clock s,
#: "wall": time.time(), "dir": "rx" | "tx", "hex": the datagram's bytes}`` (only in sessions
#: whose F/T is a Net F/T).
NETFT_FILE = "netft.jsonl"
HEADER_FILE = "session.json"
SUMMARY_FILE = "summary.json"
TARE_FILE = "tare.json"
SCHEMA_VERSION = 1


from skills.files import write_atomic  # noqa: E402  (one crash-safe writer for the project)


def as_record(record) -> dict:
    """A cycle record as its JSON dict: a dict as it is, a record object (the streamer's
    ``CycleRecord``) through its ``to_dict``."""
    return record if isinstance(record, dict) else record.to_dict()


class BackgroundWriter:
    """One thread that runs queued write jobs in order (the control loop only enqueues).

    Enqueuing does not wake the thread: waking it for every job (a CAN frame of the session log is
    one) put a switch to the writer thread into every send of the control cycle. The control loop
    wakes it once a cycle, when the cycle's work is done (:meth:`kick`), so that it writes while
    the loop sleeps; it also looks for jobs every ``poll_s`` and at once on :meth:`drain` and
    :meth:`close`.
    """

    def __init__(self, name: str = "session-log-writer", poll_s: float = 0.005):
        self._jobs: deque[Callable[[], None] | None] = deque()  # append and popleft are atomic
        self._wake = threading.Event()
        self.poll_s = poll_s
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        jobs, wake = self._jobs, self._wake
        while True:
            if not jobs:
                # a wake-up cleared here after a job came is no lost job: the deque is looked at first
                wake.wait(self.poll_s)
                wake.clear()
                continue
            job = jobs.popleft()
            if job is None:
                return
            try:
                job()
            except BaseException as e:  # kept, and raised by close(): a log that failed must say so
                if self.error is None:
                    self.error = e
            # Between two jobs the control loop gets the GIL back at once: otherwise a batch holds
            # it until the interpreter's switch interval makes this thread let go, and a cycle that
            # is due waits for it.
            os.sched_yield()

    def put(self, job: Callable[[], None]) -> None:
        self._jobs.append(job)

    def kick(self) -> None:
        """Wake the thread now (the control loop, once its cycle's jobs are queued)."""
        self._wake.set()

    def drain(self, timeout_s: float = 5.0) -> bool:
        """Wait until every job queued so far has run; False on timeout."""
        done = threading.Event()
        self._jobs.append(done.set)
        self._wake.set()
        return done.wait(timeout_s)

    def close(self) -> None:
        """Run every queued job, stop the thread; raise the first job's error, if any."""
        if self._thread.is_alive():
            self._jobs.append(None)
            self._wake.set()
            self._thread.join()
        if self.error is not None:
            raise self.error


class FlightRecorder:
    """Ring buffer of the last ``seconds`` of cycle records (dicts)."""

    def __init__(self, rate_hz: float, seconds: float = 2.0):
        self.buffer: deque = deque(maxlen=max(1, int(round(rate_hz * seconds))))
        self.dumps: list[Path] = []

    def add(self, record) -> None:
        """Keep a cycle record: a dict, or a record with ``to_dict`` (converted when dumped)."""
        self.buffer.append(record)

    def dump(self, directory: Path, cycle: int, cause: StopCause, writer: BackgroundWriter | None = None) -> Path:
        """Write the buffer as ``flight-<cycle>-<cause label>.json`` (atomically); returns the path.

        With a ``writer`` the buffer is copied now (the records themselves are not changed after
        they are added) and written by the writer's thread; the file exists once it has run."""
        path = directory / f"flight-{cycle:07d}-{cause.label}.json"
        cycles = list(self.buffer)

        def write() -> None:
            directory.mkdir(parents=True, exist_ok=True)
            # record by record: one json.dumps over the whole buffer is a single C call that holds
            # the GIL for milliseconds, and the control loop would wait for it
            head = json.dumps({"schema_version": SCHEMA_VERSION, "cycle": cycle, "cause": cause.label})
            parts = []
            for i, c in enumerate(cycles):
                parts.append(json.dumps(as_record(c)))
                if i % 8 == 7:
                    time.sleep(0)  # hand the GIL back to the control loop
            write_atomic(path, head[:-1] + ', "cycles": [' + ",".join(parts) + "]}")

        if writer is None:
            write()
        else:
            writer.put(write)
        self.dumps.append(path)
        return path


class _FlushingWriter(can.Listener):
    """An ASC writer that flushes after every frame. Frames come from the bus thread and the
    control thread: both only queue them, and the session's writer thread writes them in order."""

    def __init__(self, path: Path, writer: BackgroundWriter):
        self._writer = can.ASCWriter(str(path))
        self._bg = writer
        self._lock = threading.Lock()
        self.frames = 0
        self.closed = False

    def _write(self, msg: can.Message) -> None:
        self._writer.on_message_received(msg)
        self._writer.file.flush()

    def on_message_received(self, msg: can.Message) -> None:
        with self._lock:
            if self.closed:
                return
            self.frames += 1
            self._bg.put(lambda: self._write(msg))

    def stop(self) -> None:
        with self._lock:
            if not self.closed:
                self.closed = True
                self._bg.put(self._writer.stop)


class DatagramLog:
    """The Net F/T's datagrams as they reached the bridge's decoder (after a HIL link fault) and
    the requests it sent, written by the session's writer thread (:data:`NETFT_FILE`)."""

    def __init__(self, path: Path, writer: BackgroundWriter):
        self._file = open(path, "a")
        self._bg = writer
        self._lock = threading.Lock()
        self.datagrams = 0
        self.closed = False

    def _write(self, line: str) -> None:
        self._file.write(line)
        self._file.flush()

    def __call__(self, t_s: float, wall_s: float, direction: str, data: bytes) -> None:
        """Queue one datagram (``direction`` "rx" or "tx") seen at bridge-clock time ``t_s``."""
        with self._lock:
            if self.closed:
                return
            self.datagrams += 1
            line = json.dumps({"t": t_s, "wall": wall_s, "dir": direction, "hex": bytes(data).hex()},
                              separators=(",", ":")) + "\n"
            self._bg.put(lambda: self._write(line))

    def stop(self) -> None:
        with self._lock:
            if not self.closed:
                self.closed = True
                self._bg.put(self._file.close)


class SessionLog:
    """A session directory: ``session.json`` (header), ``can.asc`` (every frame the bridge sent
    or received), ``netft.jsonl`` (every Net F/T datagram, when the F/T is one: see
    :meth:`datagram_log`), ``cycles.jsonl`` (one line per cycle) and ``flight-*.json``.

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
        self.writer = BackgroundWriter()
        self.can = _FlushingWriter(self.dir / f"part-{CAN_FILE}", self.writer)
        self.datagrams: DatagramLog | None = None
        self.lines = 0
        self.closed = False

    def datagram_log(self) -> DatagramLog:
        """The session's Net F/T datagram log (``netft.jsonl``), opened on first use."""
        if self.datagrams is None:
            self.datagrams = DatagramLog(self.dir / f"part-{NETFT_FILE}", self.writer)
        return self.datagrams

    def flush(self, timeout_s: float = 5.0) -> bool:
        """Wait until the writer thread has written (and flushed) everything queued so far."""
        return self.writer.drain(timeout_s)

    def write_file(self, name: str, obj: dict) -> None:
        """A finished JSON file in the session directory (atomic), e.g. the tare."""
        write_atomic(self.dir / name, json.dumps(obj))

    def write_cycle(self, record) -> None:
        """Queue one cycle's line: a dict or a record with ``to_dict`` (converted by the writer
        thread); the record must not change after this call."""
        self.lines += 1
        self.writer.put(lambda: self._write_line(record))

    def _write_line(self, record: dict) -> None:
        self._cycles.write(json.dumps(as_record(record), separators=(",", ":")) + "\n")
        self._cycles.flush()

    def close(self, summary: dict) -> None:
        """Finish the files (rename the .part files) and write ``summary.json``."""
        if self.closed:
            return
        self.closed = True
        self.can.stop()
        if self.datagrams is not None:
            self.datagrams.stop()
        self.writer.close()  # every queued line and frame is written before the files are finished
        self._cycles.close()
        os.replace(self.dir / f"{CYCLES_FILE}.part", self.dir / CYCLES_FILE)
        os.replace(self.dir / f"part-{CAN_FILE}", self.dir / CAN_FILE)
        if self.datagrams is not None:
            os.replace(self.dir / f"part-{NETFT_FILE}", self.dir / NETFT_FILE)
        write_atomic(self.dir / SUMMARY_FILE, json.dumps(summary, indent=1))
