"""`python -m hw_bridge.bench` runs and reports its figures (the timing targets themselves are
checked by the benchmark, not here: this machine is shared)."""
import json

import pytest

from hw_bridge.bench import main


def test_bench_short_run_reports_jitter_misses_and_stop_latency(capsys):
    assert main(["--seconds", "0.3", "--trials", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    # 1 kHz, 500 Hz, 500 Hz again writing a session log (side by side with the run without),
    # 500 Hz with the F/T on a Net F/T over UDP, and with FLAIR's devices (Net F/T, Dynamixel)
    assert [(r["rate_hz"], r["session_log"], r["ft"], r["utensil"]) for r in out["streaming"]] == [
        (1000.0, False, "ati_can", "odrive"), (500.0, False, "ati_can", "odrive"), (500.0, True, "ati_can", "odrive"),
        (500.0, False, "netft", "odrive"), (500.0, False, "netft", "dynamixel")]
    for r in out["streaming"]:
        assert r["cycles"] > 0
        for k in ("jitter_p50_us", "jitter_p99_us", "jitter_max_us", "deadline_misses"):
            assert r[k] >= 0
        stages = ["ft_request", "ft_wait", "decide", "send", "record", "heartbeat"]
        assert list(r["stage_p50_us"]) == stages and list(r["stage_p99_us"]) == stages
        assert all(r["stage_p99_us"][s] >= r["stage_p50_us"][s] >= 0 for s in stages)
    # the trials are real time at 1 kHz: a loaded machine may end both of two in an overrun before
    # the spike; the figures are the bench's, the test checks each trial is a figure or a reason
    for key, ft, ut in (("stop_latency", "ati_can", "odrive"), ("stop_latency_netft", "netft", "odrive"),
                        ("stop_latency_flair", "netft", "dynamixel")):
        lat = out[key]
        assert lat["ft"] == ft and lat["utensil"] == ut and lat["trials"] == 2 and lat["measured"] + len(lat["unmeasured"]) == 2
        assert set(lat["unmeasured"]) <= {"overrun", "ft_stale", "arm_fault"}, lat["unmeasured"]
        assert lat["measured"] == 0 or lat["stop_latency_p50_ms"] > 0
    assert "cores" in out["machine"] and isinstance(out["meets_targets"], bool)
    assert out["devices"] == "process" and out["pinned"] == "unpinned" and not out["busy_core"]
    assert [r["devices"] for r in out["streaming"]] == ["process"] * 5  # the Dynamixel servos too, behind a pty
    # and the Dynamixel utensil's worker in a process of its own
    assert out["dynamixel_worker"] == "process" and [r["dynamixel_worker"] for r in out["streaming"]] == [None] * 4 + ["process"]


def test_bench_repeats_report_every_run_and_the_spread(capsys):
    assert main(["--seconds", "0.2", "--trials", "1", "--repeats", "2", "--json", "--dynamixel-worker", "thread"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["streaming"][-1]["dynamixel_worker"] == "thread" and out["stop_latency_flair"]["utensil"] == "dynamixel"
    assert len(out["repeats"]) == 2 and [r["repeat"] for r in out["repeats"][1]] == [1] * 5
    assert all(len(sp["jitter_p99_us"]) == 2 and sp["jitter_p99_us"] == sorted(sp["jitter_p99_us"]) for sp in out["spread"])
    with pytest.raises(SystemExit):
        main(["--repeats", "0"])


def test_bench_table(capsys):
    assert main(["--seconds", "0.2", "--trials", "1"]) == 0
    text = capsys.readouterr().out
    assert "jitter p50" in text and "stop latency" in text and "targets (issue 17):" in text
    assert " yes " in text and " no " in text  # the log column
    assert " netft " in text and "stop latency, Net F/T" in text and "stop latency, Net F/T and Dynamixel utensil (process worker)" in text
    assert " process " in text and " dynamixel " in text  # the devices column: every row in the device process


def test_bench_in_threads_with_a_busy_core_and_pinned(capsys):
    import os

    cpus = os.sched_getaffinity(0)
    try:  # the bench pins the process it runs in: here that is pytest's, given back below
        assert main(["--seconds", "0.2", "--trials", "1", "--devices", "thread", "--busy-core", "--pin-cpu", "0",
                     "--json"]) == 0
    finally:
        os.sched_setaffinity(0, cpus)
    out = json.loads(capsys.readouterr().out)
    assert out["devices"] == "thread" and out["busy_core"] and out["pinned"] == "CPU 0"
    assert {r["devices"] for r in out["streaming"]} == {"thread"}
    assert "jitter_500hz_most_runs" not in out["targets"]
    with pytest.raises(SystemExit):
        main(["--pin-cpu", "999"])


def test_bench_places_the_child_processes(capsys):
    assert main(["--seconds", "0.2", "--trials", "1", "--device-cpus", "0", "--device-nice", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["device_cpus"] == [0] and out["device_nice"] == 2
    assert all(r["cycles"] > 0 for r in out["streaming"])
    for bad in (["--device-cpus", "999"], ["--device-cpus", "zero"], ["--device-nice", "-3"]):
        with pytest.raises(SystemExit):
            main(bad)
    assert "--device-cpus" in capsys.readouterr().err


def test_targets_are_judged_over_the_repeats():
    from hw_bridge.bench import judge

    def rows(j500, work=200.0, misses=0, stop=None):
        return [{"jitter_p99_us": 100.0, "deadline_misses": misses, "cycles": 10000, "work_p99_us": 100.0,
                 "safety_stops": []},
                {"jitter_p99_us": j500, "deadline_misses": 0, "cycles": 5000, "work_p99_us": work,
                 "safety_stops": [stop] if stop else []}]

    good = [rows(150.0)] * 4 + [rows(400.0)]  # one run of five above 200 us, none above 500 us
    assert all(judge(good, 0.5, busy_core=False).values())
    assert not judge([rows(150.0)] * 3 + [rows(400.0)] * 2, 0.5, False)["jitter_500hz_most_runs"]
    assert not judge([rows(150.0)] * 4 + [rows(600.0)], 0.5, False)["jitter_500hz_all_runs"]
    assert "jitter_500hz_most_runs" not in judge(good, 0.5, busy_core=True)  # loaded: only the 500 us bound
    assert not judge([rows(150.0, misses=11)] * 2 + [rows(150.0)] * 3, 0.5, False)["misses_1khz"]
    assert not judge([rows(150.0, work=301.0)] + [rows(150.0)] * 4, 0.5, False)["work_500hz"]
    assert not judge([rows(150.0, stop={"cause": "overrun"})] + [rows(150.0)] * 4, 0.5, False)["no_safety_stop_500hz"]
    assert not judge(good, 2.5, False)["stop_latency"]


def test_steal_time_is_the_share_of_the_eighth_counter():
    from hw_bridge.bench import cpu_times, steal_pct

    assert steal_pct([0] * 10, [10, 0, 5, 60, 0, 0, 5, 20, 0, 0]) == pytest.approx(20.0)
    assert steal_pct(None, [1] * 10) is None and steal_pct([0] * 10, [0] * 10) is None
    now = cpu_times()
    assert now is None or (len(now) >= 8 and all(v >= 0 for v in now))


def test_the_busy_core_process_is_a_normal_one_whatever_the_bench_runs_as():
    """A bench pinned to one CPU (and under SCHED_FIFO where allowed) starts its busy-core loop on
    the normal scheduler and every CPU: inherited, a FIFO loop on the bridge's CPU never lets the
    bench run again."""
    import subprocess
    import sys

    script = """
import os, json
os.sched_setaffinity(0, {0})
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    fifo = True
except OSError:
    fifo = False
from hw_bridge.bench import _start_busy_core
hog = _start_busy_core()
try:
    print(json.dumps({"fifo": fifo, "cpus": sorted(os.sched_getaffinity(hog.pid)),
                      "policy": os.sched_getscheduler(hog.pid), "other": os.SCHED_OTHER}))
finally:
    hog.kill()
    hog.wait()
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60, check=True)
    got = json.loads(out.stdout)
    import os

    assert got["cpus"] == list(range(os.cpu_count() or 1))
    assert got["policy"] == got["other"]


def test_bench_busy_waiting_bridge(capsys):
    import os

    cpus = os.sched_getaffinity(0)
    try:
        assert main(["--seconds", "0.2", "--trials", "1", "--busy-wait", "--pin-cpu", str(max(cpus)),
                     "--device-cpus", str(min(cpus)), "--json"]) == 0
    finally:
        os.sched_setaffinity(0, cpus)
    out = json.loads(capsys.readouterr().out)
    assert out["busy_wait"] and out["scheduler"] == "SCHED_OTHER"
    assert all(r["cycles"] > 0 for r in out["streaming"])
    with pytest.raises(SystemExit):
        main(["--busy-wait", "--rt-priority", "5"])
    assert "--busy-wait with --rt-priority" in capsys.readouterr().err
