"""Records: the flight recorder's ring, the session log's crash safety, and replay."""
import json

import can
import pytest

from hw_bridge.errors import LogFormatError
from hw_bridge.hil import prepare, run_once
from hw_bridge.protocol import StopCause
from hw_bridge.records import FlightRecorder, SessionLog
from hw_bridge.replay import replay
from hw_bridge.stop_logic import StopKind


def test_flight_recorder_keeps_the_last_two_seconds(tmp_path):
    fr = FlightRecorder(rate_hz=500.0)
    for k in range(3000):
        fr.add({"k": k})
    p = fr.dump(tmp_path, 2999, StopCause.FORCE_LIMIT)
    d = json.loads(p.read_text())
    assert p.name == "flight-0002999-force_limit.json" and d["cause"] == "force_limit"
    assert [c["k"] for c in d["cycles"]] == list(range(2000, 3000))
    assert not list(tmp_path.glob(".*.tmp"))


def test_session_log_refuses_an_old_session(tmp_path):
    s = SessionLog(tmp_path, {"x": 1})
    with pytest.raises(FileExistsError, match="already holds a session log"):
        SessionLog(tmp_path, {"x": 1})
    s.close({})


def test_a_crashed_session_keeps_every_flushed_cycle_and_frame(tmp_path):
    s = SessionLog(tmp_path, {"robot": "r"})
    for k in range(5):
        s.write_cycle({"k": k})
        s.can.on_message_received(can.Message(arbitration_id=0x200, is_extended_id=False, data=bytes([k]), timestamp=1.0 + k))
    # No close(): the process died. Everything the writer thread has written is on disk, under
    # .part names (the control loop only queues its lines; the writer catches up within a cycle).
    assert s.flush()
    lines = (tmp_path / "cycles.jsonl.part").read_text().splitlines()
    assert [json.loads(x)["k"] for x in lines] == list(range(5))
    frames = list(can.ASCReader(str(tmp_path / "part-can.asc")))
    assert [f.data[0] for f in frames] == list(range(5))
    s.close({"ok": True})
    assert (tmp_path / "cycles.jsonl").is_file() and (tmp_path / "can.asc").is_file()
    assert json.loads((tmp_path / "summary.json").read_text()) == {"ok": True}


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    robot, plan, rep = prepare("franka_panda", "push_pos_x")
    d = tmp_path_factory.mktemp("rec") / "s"
    run = run_once(robot, plan, rep.trajectory, fault="force_spike", fault_at_s=0.1, log_dir=d)
    return d, run


def test_replay_shows_the_same_decisions_at_the_same_cycles(session):
    d, run = session
    rep = replay(d)
    assert rep.same and rep.cycles == run.result.cycles
    assert rep.stops == [(s["cycle"], StopKind.SAFETY_STOP, s["cause"]) for s in run.result.safety_stops]
    assert rep.stops[0][2] is StopCause.FORCE_LIMIT
    # The report's JSON form keeps the labels the log writes.
    assert rep.to_dict()["decisions"] == [(s["cycle"], "safety_stop", "force_limit") for s in run.result.safety_stops]
    assert rep.can_frames > 0 and rep.can_log_complete
    # Every recorded force was rebuilt from the frames on the bus (calibration + tare).
    assert rep.ft_readings_in_can >= rep.ft_seq_max > 20 and not rep.ft_mismatches


def test_replay_detects_a_force_that_is_not_the_one_on_the_bus(session, tmp_path):
    d, run = session
    for f in d.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    lines = (tmp_path / "cycles.jsonl").read_text().splitlines()
    rec = json.loads(lines[10])
    rec["inputs"]["force_n"] += 0.5  # below every threshold: the decisions stay the same
    lines[10] = json.dumps(rec)
    (tmp_path / "cycles.jsonl").write_text("\n".join(lines) + "\n")
    rep = replay(tmp_path)
    assert rep.same and not rep.can_log_complete
    assert rep.ft_mismatches[0]["ft_seq"] == rec["inputs"]["ft_seq"]


def test_replay_detects_a_changed_record(session, tmp_path):
    d, run = session
    for f in d.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    lines = (tmp_path / "cycles.jsonl").read_text().splitlines()
    k = run.result.safety_stops[0]["cycle"]
    rec = json.loads(lines[k])
    rec["inputs"]["force_n"] = 0.0  # as if the spike had not been seen
    lines[k] = json.dumps(rec)
    (tmp_path / "cycles.jsonl").write_text("\n".join(lines) + "\n")
    rep = replay(tmp_path)
    assert not rep.same and rep.mismatches[0]["cycle"] == k


def _copy_with_decision(d, tmp_path, k, **decision):
    for f in d.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    lines = (tmp_path / "cycles.jsonl").read_text().splitlines()
    rec = json.loads(lines[k])
    rec["decision"].update(decision)
    lines[k] = json.dumps(rec)
    (tmp_path / "cycles.jsonl").write_text("\n".join(lines) + "\n")


def test_replay_compares_the_recorded_cause_as_a_stop_cause(session, tmp_path):
    d, run = session
    k = run.result.safety_stops[0]["cycle"]
    _copy_with_decision(d, tmp_path, k, cause="ft_stale")  # a known cause, but not the one replayed
    rep = replay(tmp_path)
    assert not rep.same and rep.mismatches[0]["cycle"] == k
    assert rep.mismatches[0]["replayed"]["cause"] == "force_limit"


@pytest.mark.parametrize("decision, match", [
    (dict(cause="force_limt"), r"cycles.jsonl:\d+: decision: unknown stop cause 'force_limt'; known: none, force_limit"),
    (dict(kind="safety"), r"unknown kind 'safety'; known: none, phase_stop, safety_stop"),
    (dict(cause="none"), r"a safety_stop decision with cause none"),
])
def test_replay_rejects_unknown_kinds_and_causes(session, tmp_path, decision, match):
    d, run = session
    _copy_with_decision(d, tmp_path, run.result.safety_stops[0]["cycle"], **decision)
    with pytest.raises(LogFormatError, match=match):
        replay(tmp_path)


def test_replay_of_a_crashed_session_with_a_half_written_line(session, tmp_path):
    d, run = session
    (tmp_path / "session.json").write_bytes((d / "session.json").read_bytes())
    (tmp_path / "tare.json").write_bytes((d / "tare.json").read_bytes())
    (tmp_path / "part-can.asc").write_bytes((d / "can.asc").read_bytes())
    text = (d / "cycles.jsonl").read_text()
    (tmp_path / "cycles.jsonl.part").write_text(text[: len(text) - 40])  # died mid-line
    rep = replay(tmp_path)
    assert rep.crashed and rep.same and rep.cycles == run.result.cycles - 1
    assert rep.can_log_complete


def test_replay_rejects_what_is_not_a_session(tmp_path):
    with pytest.raises(LogFormatError, match="not a directory"):
        replay(tmp_path / "missing")
    with pytest.raises(LogFormatError, match="no session.json"):
        replay(tmp_path)
    (tmp_path / "session.json").write_text(json.dumps({"schema_version": 99}))
    with pytest.raises(LogFormatError, match="schema_version 99"):
        replay(tmp_path)


def test_the_session_log_writes_off_the_control_thread(tmp_path, monkeypatch):
    # A stalled disk: the writer cannot write until released. The caller only queues its lines,
    # so all 20 are handed over while none is written; close() then writes them all, in order.
    import threading

    s = SessionLog(tmp_path, {"robot": "r"})
    real = s._write_line
    disk = threading.Event()
    writers = set()

    def stalled_write(record):
        writers.add(threading.current_thread().name)
        disk.wait(10.0)
        real(record)

    monkeypatch.setattr(s, "_write_line", stalled_write)
    for k in range(20):
        s.write_cycle({"k": k})  # returns although the disk is stalled
    assert (tmp_path / "cycles.jsonl.part").read_text() == ""
    disk.set()
    s.close({"ok": True})
    assert writers == {"session-log-writer"}
    lines = (tmp_path / "cycles.jsonl").read_text().splitlines()
    assert [json.loads(x)["k"] for x in lines] == list(range(20))


def test_a_failed_write_is_raised_when_the_session_closes(tmp_path, monkeypatch):
    s = SessionLog(tmp_path, {"robot": "r"})

    def broken(record):
        raise OSError("disk full")

    monkeypatch.setattr(s, "_write_line", broken)
    s.write_cycle({"k": 0})
    with pytest.raises(OSError, match="disk full"):
        s.close({"ok": False})


def test_the_writer_runs_jobs_in_order_without_being_woken_for_each():
    """put() only appends (no wake-up of the writer thread per job, which cost the control cycle a
    thread switch per logged frame): the thread finds the jobs within its poll period, in order,
    and drain() and close() wake it at once."""
    import threading

    from hw_bridge.records import BackgroundWriter

    w = BackgroundWriter(name="test-writer", poll_s=0.002)
    ran, last = [], threading.Event()
    for k in range(50):
        w.put(lambda k=k: ran.append(k))
    w.put(last.set)
    assert last.wait(2.0)  # no drain, no close: the thread looked for work on its own
    assert ran == list(range(50))
    slow = BackgroundWriter(name="test-writer-slow", poll_s=30.0)  # would sleep 30 s between looks
    slow.put(lambda: ran.append("after"))
    assert slow.drain(2.0) and ran[-1] == "after"
    slow.put(lambda: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        slow.close()  # ran the job at once, and raises its error
    w.close()
