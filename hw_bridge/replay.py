"""Replay a recorded session: re-run the stop monitor on every recorded cycle's inputs and
compare its decisions with the recorded ones; rebuild every F/T reading from the F/T's own log
(the frames in the CAN log for an ATI board, the datagrams in ``netft.jsonl`` for a Net F/T)
through the bridge's own F/T client (recorded calibration or counts, and tare) and check that
each cycle's recorded force is the one the link carried, and the first F/T error the same."""
from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

from . import ati
from .ati import AtiIds, Calibration
from .errors import LogFormatError
from .ft_client import FtClient
from .protocol import StopCause
from .records import CAN_FILE, CYCLES_FILE, HEADER_FILE, NETFT_FILE, SCHEMA_VERSION, TARE_FILE
from .stop_logic import CycleInputs, Decision, MonitorConfig, StopKind, StopMonitor


@dataclass
class ReplayReport:
    """cycles: replayed cycles; stops: (cycle, StopKind, StopCause) of every new non-none
    decision as replayed (:attr:`decisions`: the same as labels); mismatches: cycles where the
    replay differs from the record; can_frames: frames in the CAN log; netft_datagrams:
    datagrams in the Net F/T log; ft_readings_in_log: F/T readings rebuilt from the F/T's log
    (complete gauge readings in the CAN log, or records from the Net F/T's datagrams)."""

    cycles: int = 0
    stops: list[tuple[int, StopKind, StopCause]] = field(default_factory=list)
    mismatches: list = field(default_factory=list)
    can_frames: int = 0
    netft_datagrams: int = 0
    ft_readings_in_log: int = 0
    ft_seq_max: int = 0
    ft_mismatches: list = field(default_factory=list)
    ft_error_from_log: str | None = None
    crashed: bool = False
    #: the F/T's link in the session ("ati_can": its frames are in the CAN log; "netft": UDP,
    #: its datagrams in netft.jsonl)
    ft_link: str = "ati_can"
    #: whether the session has the F/T's log (a Net F/T session written before netft.jsonl
    #: existed has none)
    ft_logged: bool = True

    @property
    def decisions(self) -> list[tuple[int, str, str]]:
        """:attr:`stops` as (cycle, kind, cause) labels, the strings the session log writes
        ("safety_stop", "force_limit"): the form of the JSON report and the replay command."""
        return [(k, kind.value, cause.label) for k, kind, cause in self.stops]

    @property
    def same(self) -> bool:
        return not self.mismatches

    @property
    def ft_log_complete(self) -> bool | None:
        """Every F/T reading the bridge used is in the F/T's log (CAN frames, or Net F/T
        datagrams), with the force it recorded; None for a session without that log."""
        if not self.ft_logged:
            return None
        return self.ft_readings_in_log >= self.ft_seq_max and not self.ft_mismatches

    @property
    def can_log_complete(self) -> bool | None:
        """:attr:`ft_log_complete` for an F/T on the CAN bus; None for one on another link."""
        return self.ft_log_complete if self.ft_link == "ati_can" else None

    @property
    def ft_readings_in_can(self) -> int:
        """F/T readings rebuilt from the CAN log (0 when the F/T is on another link)."""
        return self.ft_readings_in_log if self.ft_link == "ati_can" else 0

    def to_dict(self) -> dict:
        return {"cycles": self.cycles, "same_decisions": self.same, "decisions": self.decisions,
                "mismatches": self.mismatches[:20], "ft_link": self.ft_link, "can_frames": self.can_frames,
                "netft_datagrams": self.netft_datagrams, "ft_readings_in_log": self.ft_readings_in_log,
                "ft_readings_in_can": self.ft_readings_in_can, "ft_seq_max": self.ft_seq_max,
                "ft_mismatches": self.ft_mismatches[:20], "ft_error_from_log": self.ft_error_from_log,
                "ft_log_complete": self.ft_log_complete, "can_log_complete": self.can_log_complete,
                "unfinished_session": self.crashed}


def _find(d: Path, name: str) -> tuple[Path, bool]:
    """The finished file, or the ``.part`` file of a session that did not close (crash)."""
    for p, crashed in ((d / name, False), (d / f"{name}.part", True), (d / f"part-{name}", True)):
        if p.is_file():
            return p, crashed
    raise LogFormatError(f"{d}: no {name} (nor its .part file): not a session log directory")


def _limits(header: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lim = header["limits"]
    arr = lambda v, inf: np.array([inf if x is None else x for x in v], float)  # noqa: E731
    return arr(lim["position_min"], -math.inf), arr(lim["position_max"], math.inf), arr(lim["velocity"], math.inf)


class _FrameClock:
    """The clock of a replayed frame: its log timestamp."""

    t = 0.0

    def now(self) -> float:
        return self.t

    def sleep_until(self, t_s: float) -> None:
        raise RuntimeError("a replay only decodes logged frames: it does not wait")

    def wait(self, event: threading.Event, timeout_s: float, pump=None) -> bool:
        raise RuntimeError("a replay only decodes logged frames: it does not wait")


def _note_reading(client, readings: dict[int, float]) -> None:
    """Keep the client's newest reading's |F| under its sequence number (a seq seen again is the
    same reading)."""
    r = client.latest
    if r is not None:
        readings[r.seq] = r.force_n


def _reconstruct_ft(can_path: Path, header: dict, tare_path: Path, rep: ReplayReport):
    """Feed the logged F/T frames (requests sent, replies received) through the bridge's own F/T
    client with the recorded calibration and tare. Returns ({seq: |F| N}, first error) or None
    for a log without calibration or tare."""
    if "ft" not in header or not tare_path.is_file() or header["ft"].get("backend", "ati_can") != "ati_can":
        return None
    ft = header["ft"]
    ids = AtiIds(ft["base_id"])
    clock = _FrameClock()
    client = FtClient(None, Calibration(np.array(ft["matrix"]), ft["counts_per_force"], ft["counts_per_torque"]),
                      clock, ids, send=lambda m: None)
    client.bias = np.array(json.loads(tare_path.read_text())["bias_counts"], float)
    readings: dict[int, float] = {}
    for msg in can.ASCReader(str(can_path)):
        rep.can_frames += 1
        clock.t = msg.timestamp
        op = ids.opcode_of(msg.arbitration_id)
        if op is None:
            continue
        if not msg.is_rx:
            if op == ati.OP_READ_SG and len(msg.data) == 0:
                client.note_request(msg.timestamp)
            continue
        client.on_message(msg)
        _note_reading(client, readings)
    rep.ft_readings_in_log = len(readings)
    return readings, client.error


def _reconstruct_netft(path: Path, header: dict, tare_path: Path, rep: ReplayReport):
    """Feed the logged Net F/T datagrams the decoder saw through the bridge's own Net F/T client
    (the recorded counts per unit and tare, its clock at each datagram's logged time). Returns
    ({seq: |F| N}, first error) or None for a log without the counts or the tare.

    Raises:
        LogFormatError: a line that is not a logged datagram."""
    from .netft_client import NetFtClient

    ft = header.get("ft", {})
    if not tare_path.is_file() or "counts_per_force" not in ft or "counts_per_torque" not in ft:
        return None
    clock = _FrameClock()
    client = NetFtClient(("127.0.0.1", 0), clock, counts_per_force=int(ft["counts_per_force"]),
                         counts_per_torque=int(ft["counts_per_torque"]), connect=False)
    client.bias = np.array(json.loads(tare_path.read_text())["bias_counts"], float)
    readings: dict[int, float] = {}
    with open(path) as f:
        for i, line in enumerate(f, 1):
            if not line.endswith("\n"):
                break  # a half-written last line of a crashed session
            try:
                rec = json.loads(line)
                t, direction, data = float(rec["t"]), rec["dir"], bytes.fromhex(rec["hex"])
            except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
                raise LogFormatError(f"{path}:{i}: not a logged datagram ({e})") from None
            rep.netft_datagrams += 1
            if direction != "rx":
                continue
            clock.t = t
            client.on_datagram(data)
            _note_reading(client, readings)
    rep.ft_readings_in_log = len(readings)
    return readings, client.error


def replay(directory: str | Path, config: MonitorConfig | None = None) -> ReplayReport:
    """Re-run the stop logic on a session directory written by :class:`~hw_bridge.records.SessionLog`.

    Raises:
        LogFormatError: not a session directory, a bad header or a malformed cycle line.
    """
    d = Path(directory)
    if not d.is_dir():
        raise LogFormatError(f"{d}: not a directory (give the session log directory)")
    hp = d / HEADER_FILE
    if not hp.is_file():
        raise LogFormatError(f"{d}: no {HEADER_FILE}: not a session log directory")
    header = json.loads(hp.read_text())
    if header.get("schema_version") != SCHEMA_VERSION:
        raise LogFormatError(f"{hp}: schema_version {header.get('schema_version')!r}, this bridge reads {SCHEMA_VERSION}")
    cfg = config or MonitorConfig(**header.get("monitor", {}))
    monitor = StopMonitor(cfg, *_limits(header))
    rep = ReplayReport(ft_link=str(header.get("ft", {}).get("backend", "ati_can")))
    path, crashed = _find(d, CYCLES_FILE)
    rep.crashed = crashed
    recorded_force: dict[int, float] = {}
    first_ft_error = None
    with open(path) as f:
        lines = f.readlines()
    for i, line in enumerate(lines, 1):
        if not line.endswith("\n"):
            rep.crashed = True  # a half-written last line: the crash the log format allows for
            break
        try:
            rec = json.loads(line)
            x = CycleInputs.from_dict(rec["inputs"])
            want = Decision.from_dict(rec["decision"])
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise LogFormatError(f"{path}:{i}: not a cycle record ({e})") from None
        except LogFormatError as e:
            raise LogFormatError(f"{path}:{i}: {e}") from None
        got = monitor.evaluate(x)
        rep.cycles += 1
        rep.ft_seq_max = max(rep.ft_seq_max, x.ft_seq)
        if x.ft_seq > 0:
            recorded_force[x.ft_seq] = x.force_n
        if first_ft_error is None and x.ft_error is not None:
            first_ft_error = x.ft_error
        if got.kind is not StopKind.NONE and got.new:
            rep.stops.append((x.k, got.kind, got.cause))
        # The detail is not compared: it is text for people.
        if (got.kind, got.cause, got.new) != (want.kind, want.cause, want.new):
            rep.mismatches.append({"cycle": x.k, "recorded": rec["decision"], "replayed": got.to_dict()})
    cpath, _ = _find(d, CAN_FILE)
    recon = None
    if rep.ft_link == "netft":
        rep.can_frames = sum(1 for _ in can.ASCReader(str(cpath)))
        try:
            npath, _ = _find(d, NETFT_FILE)
        except LogFormatError:
            rep.ft_logged = False  # written before the bridge logged the Net F/T's datagrams
        else:
            recon = _reconstruct_netft(npath, header, d / TARE_FILE, rep)
    else:
        recon = _reconstruct_ft(cpath, header, d / TARE_FILE, rep)
        if recon is None:
            rep.can_frames = sum(1 for _ in can.ASCReader(str(cpath)))
    if recon is None:
        if rep.ft_link == "netft":
            rep.ft_logged = False  # no log, or one without the counts or the tare to decode it
        return rep
    readings, error = recon
    for seq, force in recorded_force.items():
        if seq not in readings or abs(readings[seq] - force) > 1e-6:
            rep.ft_mismatches.append({"ft_seq": seq, "recorded_force_n": force, "from_log_n": readings.get(seq)})
    rep.ft_error_from_log = error
    if first_ft_error is not None and error != first_ft_error:
        rep.ft_mismatches.append({"ft_error": first_ft_error, "from_log": error})
    return rep
