"""`repeat-feeding evaluate`: per-food table, CSV and chart (simulator stubbed: physics is tested
in test_simulate_candidates.py)."""
import csv

import pytest

from repeat_feeding import pipeline
from repeat_feeding.cli import main
from repeat_feeding.evaluate import parse_plates


def test_parse_plates():
    assert len(parse_plates("all")) == 15
    assert [(p.name, p.level, p.seed) for p in parse_plates("plate_01,plate_13")] == [
        ("plate_01", "simple", 1001), ("plate_13", "hard", 1013)]
    with pytest.raises(ValueError, match="plate_99"):
        parse_plates("plate_99")
    with pytest.raises(ValueError, match="generated:N needs a whole number"):
        parse_plates("generated:many")
    with pytest.raises(ValueError, match="unknown levels \\['tiny'\\]; allowed: simple, medium, hard"):
        parse_plates("generated:3", levels="simple,tiny")


def test_generated_plates_take_the_levels_in_turn_and_are_never_the_fixed_ones():
    gen = parse_plates("generated:6", seed=1000, levels="simple,hard")
    assert [p.level for p in gen] == ["simple", "hard"] * 3
    fixed = {(p.level, p.seed) for p in parse_plates("all")}
    assert not fixed & {(p.level, p.seed) for p in gen}
    # seeds 1001-1005 are the fixed simple plates: skipped for "simple", used for "hard"
    assert [p.seed for p in gen] == [1000, 1001, 1006, 1007, 1008, 1009]
    assert gen[0].name == "gen_simple_1000" and len({p.name for p in gen}) == 6
    obs = gen[1].observation()  # rendered from its level and seed
    assert obs.rgb.shape == (480, 640, 3)


def test_evaluate_writes_table_csv_and_chart(tmp_path, monkeypatch, capsys):
    def no_candidates(items, plate, plans, camera, quality, arch, seed):
        return []  # nothing simulated: REPeat falls back to direct acquisition

    monkeypatch.setattr(pipeline, "simulate_candidates", no_candidates)
    assert main(["evaluate", "--plates", "plate_01,plate_02", "--out", str(tmp_path), "--arch", "cpu"]) == 0
    rows = list(csv.DictReader(open(tmp_path / "evaluation.csv")))
    assert rows[-1]["food_class"] == "overall" and int(rows[-1]["items"]) >= 3
    # With no candidate outcomes REPeat equals the baseline.
    assert all(abs(float(r["baseline_predicted_success"]) - float(r["repeat_predicted_success"])) < 1e-9 for r in rows)
    assert (tmp_path / "evaluation.png").stat().st_size > 1000
    assert "overall" in capsys.readouterr().out
    items = list(csv.DictReader(open(tmp_path / "evaluation_items.csv")))
    assert [r["plate"] for r in items[:1]] == ["plate_01"] and {r["plate"] for r in items} == {"plate_01", "plate_02"}
    assert len(items) == int(rows[-1]["items"])
    assert all(r["steps"] and r["environment"] in ("isolated", "wall") for r in items)
    assert {(r["plate"], r["level"], r["seed"]) for r in items} == {("plate_01", "simple", "1001"), ("plate_02", "simple", "1002")}
    # per level too, with intervals over plates (two plates: their spread)
    simple = next(r for r in rows if r["food_class"] == "level:simple")
    assert int(simple["plates"]) == 2 and float(simple["gain_ci95_low"]) <= float(simple["gain"]) <= float(simple["gain_ci95_high"])


def test_a_rerun_resumes_and_a_failing_plate_is_recorded_not_fatal(tmp_path, monkeypatch, capsys):
    from repeat_feeding import evaluate as ev

    monkeypatch.setattr(pipeline, "simulate_candidates", lambda *a, **k: [])
    real = ev.run_plate if hasattr(ev, "run_plate") else pipeline.run_plate
    ran = []

    def failing_plate_02(obs, config, **k):
        ran.append(obs)
        if len(ran) == 2:
            raise RuntimeError("a simulated crash on this plate")
        return real(obs, config, **k)

    monkeypatch.setattr(pipeline, "run_plate", failing_plate_02)
    args = ["evaluate", "--plates", "plate_01,plate_02,plate_03", "--out", str(tmp_path), "--arch", "cpu"]
    assert main(args) == 1  # a plate failed: the others are scored, the exit code says so
    err = capsys.readouterr().err
    assert "FAILED plate_02" in err and "a simulated crash" in err
    plates = list(csv.DictReader(open(tmp_path / "evaluation_plates.csv")))
    assert [(r["plate"], r["status"]) for r in plates] == [("plate_01", "ok"), ("plate_02", "failed"), ("plate_03", "ok")]
    assert "RuntimeError: a simulated crash" in plates[1]["error"]
    # the rerun skips the two done plates and tries the failed one again
    ran.clear()
    monkeypatch.setattr(pipeline, "run_plate", real)
    assert main(args) == 0
    assert "2 plate(s) already done" in capsys.readouterr().err
    items = list(csv.DictReader(open(tmp_path / "evaluation_items.csv")))
    assert {r["plate"] for r in items} == {"plate_01", "plate_02", "plate_03"}
    scores = list(csv.DictReader(open(tmp_path / "evaluation.csv")))
    assert int(scores[-1]["items"]) == len(items) and int(scores[-1]["plates"]) == 3


def test_an_interrupted_evaluation_keeps_the_plates_it_finished(tmp_path, monkeypatch):
    calls = []

    def stop_on_the_second_plate(*a, **k):
        calls.append(1)
        if len(calls) > 1:
            raise KeyboardInterrupt
        return real_run_plate(*a, **k)

    from repeat_feeding import evaluate as ev

    real_run_plate = ev.run_plate
    monkeypatch.setattr(pipeline, "simulate_candidates", lambda *a, **k: [])
    monkeypatch.setattr(ev, "run_plate", stop_on_the_second_plate)
    with pytest.raises(KeyboardInterrupt):
        ev.evaluate(["plate_01", "plate_02"], pipeline.LoopConfig(arch="cpu"), items_csv=tmp_path / "items.csv")
    rows = list(csv.DictReader(open(tmp_path / "items.csv")))
    assert rows and {r["plate"] for r in rows} == {"plate_01"}


def test_evaluate_bad_plates_exit_2(tmp_path):
    assert main(["evaluate", "--plates", "dinner", "--out", str(tmp_path)]) == 2


_STOPPABLE_RUN = """
import signal, sys, time
signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal (a test runner may ignore it)
from repeat_feeding import pipeline
from repeat_feeding.cli import main
real_run_plate = pipeline.run_plate
calls = []

def run_plate(*a, **k):
    calls.append(1)
    if len(calls) > 1:  # the second plate "simulates" until the signal comes
        print("SIMULATING", flush=True)
        time.sleep(120)
    return real_run_plate(*a, **k)

pipeline.simulate_candidates = lambda *a, **k: []
pipeline.run_plate = run_plate
sys.exit(main(["evaluate", "--plates", "plate_01,plate_02,plate_03", "--arch", "cpu", "--out", sys.argv[1]]))
"""


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_mid_plate_stops_the_run_and_keeps_the_finished_plates(tmp_path, sig):
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", _STOPPABLE_RUN, str(tmp_path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        lines = []  # Taichi's banner may come first
        while "SIMULATING" not in lines and len(lines) < 20:
            lines.append(proc.stdout.readline().strip())
        assert "SIMULATING" in lines, lines
        proc.send_signal(getattr(signal, sig))
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted: the plates finished so far are in" in err
    rows = list(csv.DictReader(open(tmp_path / "evaluation_items.csv")))
    assert rows and {r["plate"] for r in rows} == {"plate_01"}
    plates = list(csv.DictReader(open(tmp_path / "evaluation_plates.csv")))
    assert [p["plate"] for p in plates] == ["plate_01"]
