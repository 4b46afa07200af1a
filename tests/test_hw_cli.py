"""The `repeat-feeding hil` and `replay` commands: JSON fields, exit codes, errors."""
import json
import re

import pytest

from repeat_feeding.cli import main


def test_hil_with_faults_prints_the_contract_fields(tmp_path, capsys):
    rc = main(["hil", "--robot", "franka_panda", "--skill", "push_pos_x", "--faults", "corrupt,force_spike",
               "--fault-at", "0.1", "--clock", "sim", "--log-dir", str(tmp_path), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["ok"]
    for key in ("cycles", "rate_hz", "jitter_p50_us", "jitter_p99_us", "deadline_misses", "phase_stops",
                "safety_stops", "stop_latency_ms"):
        assert key in out
    assert [(s["fault"], s["cause"], s["run"]) for s in out["safety_stops"]] == [("corrupt", "protocol", 0), ("force_spike", "force_limit", 1)]
    assert out["stop_latency_ms"] is not None and out["rate_hz"] == 500.0
    assert (tmp_path / "corrupt" / "summary.json").is_file()
    for r in out["runs"]:  # a log dir was given: each fault's flight record was written and is listed
        assert r["checks"]["flight_record"] is True and len(r["flight_records"]) == 1
        assert all(0.0 <= s["t_run_s"] < 1.0 for s in r["safety_stops"])  # seconds since the run began
    assert main(["replay", str(tmp_path / "force_spike")]) == 0
    text = capsys.readouterr().out
    assert "safety_stop (force_limit)" in text and "same decisions at the same cycles" in text
    assert main(["replay", str(tmp_path / "corrupt"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["same_decisions"] is True
    # the --log-dir itself: every run in it is replayed (one per fault)
    assert main(["replay", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert all(f"of {tmp_path / r}" in text for r in ("corrupt", "force_spike"))
    assert "2/2 runs replayed with the same decisions" in text
    assert main(["replay", str(tmp_path), "--json"]) == 0
    runs = json.loads(capsys.readouterr().out)
    assert sorted(r["log"].rsplit("/", 1)[1] for r in runs) == ["corrupt", "force_spike"]


def test_without_a_log_dir_no_flight_record_is_claimed(capsys):
    rc = main(["hil", "--robot", "franka_panda", "--skill", "push_pos_x", "--faults", "force_spike",
               "--fault-at", "0.1", "--clock", "sim", "--json"])
    out = json.loads(capsys.readouterr().out)
    (run,) = out["runs"]
    assert rc == 0 and out["ok"]
    assert run["flight_records"] == [] and run["checks"]["flight_record"] is None and run["log_dir"] is None
    main(["hil", "--robot", "franka_panda", "--skill", "push_pos_x", "--faults", "force_spike",
          "--fault-at", "0.1", "--clock", "sim"])
    text = capsys.readouterr().out
    # the text says it too (its own run's count: a second real-time run may miss other deadlines)
    misses = re.search(r"deadline misses +(\d+)", text)
    assert misses is not None
    if int(misses.group(1)):
        assert "overran their 2.0 ms period" in text


@pytest.mark.parametrize("argv, msg", [
    (["--skill", "nope"], "unknown skill 'nope'"),
    (["--faults", "drop,bogus"], "unknown fault(s) bogus; allowed: drop, delay"),
    (["--rate", "5000"], "allowed 100..1000 Hz"),
    (["--device-cpus", "999"], "--device-cpus: child placement: CPU(s) [999] do not exist"),
    (["--device-cpus", "x"], "--device-cpus: CPU list 'x'"),
    (["--pin-cpu", "999"], "--pin-cpu 999: cannot pin to it"),
    (["--clock", "sim", "--device-cpus", "0"], "--pin-cpu and --device-cpus are for --clock real"),
    (["--clock", "sim", "--busy-wait"], "--busy-wait is for --clock real"),
    (["--busy-wait", "--rt-priority", "10"], "--busy-wait with --rt-priority"),
])
def test_hil_bad_input_exit_2(argv, msg, capsys):
    base = {"--robot": "franka_panda", "--skill": "push_pos_x"}
    args = ["hil"]
    for k, v in base.items():
        if k not in argv:
            args += [k, v]
    assert main(args + argv) == 2
    assert msg in capsys.readouterr().err


def test_hil_with_a_bad_wrench_record_exit_2(tmp_path, capsys):
    (tmp_path / "w.npz").write_text("not a zip")
    assert main(["hil", "--robot", "franka_panda", "--skill", "push_pos_x", "--wrench", str(tmp_path / "w.npz")]) == 2
    assert "--wrench: " in capsys.readouterr().err


def test_replay_of_a_non_session_exit_2(tmp_path, capsys):
    assert main(["replay", str(tmp_path)]) == 2
    assert "no session.json" in capsys.readouterr().err


def test_hil_with_the_bridge_and_its_devices_on_separate_cpus(capsys):
    import os

    cpus = os.sched_getaffinity(0)
    other = max(cpus)
    try:  # the command pins the process it runs in: here that is pytest's, given back below
        rc = main(["hil", "--robot", "franka_panda", "--skill", "push_pos_x", "--faults", "force_spike",
                   "--fault-at", "0.1", "--pin-cpu", str(other), "--device-cpus", str(min(cpus)), "--json"])
        assert os.sched_getaffinity(0) == {other}
    finally:
        os.sched_setaffinity(0, cpus)
    out = json.loads(capsys.readouterr().out)
    # a real-time run: on a loaded machine it may stop on an overrun before the spike, and its
    # timing checks may fail (rc 1); either way the run streamed and ended in a safety stop
    assert rc in (0, 1) and out["cycles"] > 0 and out["safety_stops"]


def test_hil_busy_waiting_on_a_core_of_its_own(capsys):
    import os

    cpus = os.sched_getaffinity(0)
    other = max(cpus)
    try:
        rc = main(["hil", "--robot", "franka_panda", "--skill", "push_pos_x", "--faults", "force_spike",
                   "--fault-at", "0.1", "--pin-cpu", str(other), "--device-cpus", str(min(cpus)), "--busy-wait",
                   "--json"])
    finally:
        os.sched_setaffinity(0, cpus)
    out = json.loads(capsys.readouterr().out)
    # as above, a real-time run; the spike still ends in a safety stop while the bridge spins
    assert rc in (0, 1) and out["busy_wait"] and out["cycles"] > 0 and out["safety_stops"]
    assert {s["fault"] for s in out["safety_stops"]} == {"force_spike"}
