"""Rerun recordings (issue 20): the options, the missing extra, and a recording of simulated
candidates read back with Rerun's own reader (its dataframe API)."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

from repeat_feeding.recording import CandidateRecorder, RecordOptions


class _Clockless:
    options = RecordOptions(Path("x.rrd"), rate_hz=10.0)


def test_frames_are_due_at_the_record_rate_of_the_simulated_clock():
    c = CandidateRecorder(_Clockless(), "candidates/item0")  # type: ignore[arg-type]
    due = [t for t in np.arange(0.0, 0.5, 0.02) if c.wants_frame(float(t))]
    assert np.allclose(due, [0.0, 0.1, 0.2, 0.3, 0.4])


@pytest.mark.parametrize("rate, path, match", [(0.0, "a.rrd", "positive"), (float("nan"), "a.rrd", "positive"),
                                               (10.0, "a.json", r"end in \.rrd")])
def test_bad_record_options_say_what_is_allowed(rate, path, match):
    with pytest.raises(ValueError, match=match):
        RecordOptions(Path(path), rate)


def test_record_without_rerun_says_how_to_install_it_and_exits_2(monkeypatch, tmp_path, capsys):
    from repeat_feeding.cli import main

    monkeypatch.setitem(sys.modules, "rerun", None)  # `import rerun` raises ImportError
    rc = main(["demo", "--plate", "plate_09", "--out", str(tmp_path), "--record", str(tmp_path / "run.rrd")])
    err = capsys.readouterr().err
    assert rc == 2 and "pip install 'repeat-feeding[viz]'" in err
    assert not (tmp_path / "run.rrd").exists()


def test_a_bad_record_rate_is_a_usage_error(tmp_path, capsys):
    from repeat_feeding.cli import main

    rc = main(["demo", "--out", str(tmp_path), "--record", str(tmp_path / "run.rrd"), "--record-rate", "-1"])
    assert rc == 2 and "--record-rate" in capsys.readouterr().err


# -- a recording read back ----------------------------------------------------------------
class _Spy:
    """Passes everything on to the recorder and keeps what it was given."""

    def __init__(self, inner: CandidateRecorder) -> None:
        self.inner, self.frames, self.wrench_len = inner, {}, {}

    def wants_frame(self, t_s):
        return self.inner.wants_frame(t_s)

    def frame(self, t_s, action, positions_m, colors, pose):
        self.frames[action] = self.frames.get(action, 0) + 1
        self.inner.frame(t_s, action, positions_m, colors, pose)

    def done(self, action, wrench, phase_names):
        self.wrench_len[action] = len(wrench.t_s)
        self.inner.done(action, wrench, phase_names)


def _table(store, index, contents):
    return store.reader(index=index, contents=contents).to_arrow_table()


@pytest.mark.slow
def test_a_recording_of_simulated_candidates_reads_back_with_rerun(tmp_path):
    pytest.importorskip("rerun")
    pytest.importorskip("datafusion")
    from rerun.chunk import RrdReader

    import mpm
    import perception
    import skills
    from perception.sim2real import sim2real_camera
    from repeat_feeding.recording import SIM_TIME, Recorder
    from repeat_feeding.simulate import QUALITY, Quality, SimItem, simulate_candidates

    plate = skills.Plate(0.11, 0.02)
    food = skills.FoodItem("rice", (0.06, 0.0, 0.0), 0.0, (0.03, 0.03), 0.015, 1.35e-5, "isolated", True)
    helper = mpm.Scene(lower=(-0.2, -0.2, -0.1), upper=(0.2, 0.2, 0.2), dx=QUALITY[Quality.FAST].dx_m)
    pos, vol = helper.sample_box((0.045, -0.015, 0.0005), (0.075, 0.015, 0.015), 2.0)
    item = SimItem(food, pos, np.tile([0.95, 0.95, 0.9], (len(pos), 1)), "rice", vol)
    plans = {a: skills.get(a).for_food(food, plate).plan(food, plate) for a in ("push_pos_x", "cut")}
    obs, _ = perception.synthetic.load_plate("plate_09")
    camera = sim2real_camera(obs)

    path = tmp_path / "cand.rrd"
    rec = Recorder(RecordOptions(path, rate_hz=20.0))
    rec.observation(obs)
    spy = _Spy(rec.candidates_of(0))
    outcomes = simulate_candidates([item], plate, plans, camera, "fast", "cpu", 0, observer=spy)
    rec.close()
    assert all(o.error is None for o in outcomes)

    store = RrdReader(path).stream().collect()
    paths = {c.entity_path for c in store.schema().component_columns()}
    for a in plans:
        assert f"/candidates/item0/{a}/particles" in paths and f"/candidates/item0/{a}/fork" in paths
        assert f"/candidates/item0/{a}/wrench/magnitude" in paths
    assert {"/plate/camera", "/plate/camera/rgb", "/plate/camera/depth"} <= paths
    for a in plans:
        parts = _table(store, SIM_TIME, f"/candidates/item0/{a}/particles")
        # every frame the simulation handed over is in the file, at most 20 per s of simulated time
        assert parts.num_rows == spy.frames[a] >= 3
        t = np.array(parts.column(SIM_TIME).cast("int64").to_pylist()) * 1e-9
        # at most one frame per 1/20 s, and the copy's end state
        assert np.all(np.diff(np.floor(t[:-1] / 0.05 + 1e-6)) >= 1) and t[-1] > t[-2]
        cols = [c for c in parts.column_names if c.endswith(":positions")]
        first = parts.column(cols[0])[0].as_py()
        assert len(first) == len(pos)  # every particle of the simulated item
        wrench = _table(store, SIM_TIME, f"/candidates/item0/{a}/wrench/magnitude")
        assert wrench.num_rows == spy.wrench_len[a] > 10
        events = _table(store, SIM_TIME, f"/candidates/item0/{a}/phases")
        assert events.num_rows >= 2  # the phases the window plan goes through


def _store(path):
    from rerun.chunk import RrdReader

    return RrdReader(path).stream().collect()


@pytest.mark.slow
def test_a_hil_recording_holds_the_setpoints_force_heartbeats_and_every_stop(tmp_path, capsys):
    pytest.importorskip("rerun")
    pytest.importorskip("datafusion")
    import json

    from repeat_feeding.cli import main
    from repeat_feeding.recording import HIL_TIME

    path = tmp_path / "hil.rrd"
    rc = main(["hil", "--robot", "franka_panda", "--skill", "push_pos_x", "--clock", "sim", "--faults",
               "force_spike,utensil_heartbeat_loss", "--json", "--record", str(path)])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    store = _store(path)
    paths = {c.entity_path for c in store.schema().component_columns()}
    for run in out["runs"]:
        base = f"/hil/{run['fault']}"
        assert {f"{base}/ft/force", f"{base}/setpoint/q0", f"{base}/heartbeat/axis0_age_s", f"{base}/phase"} <= paths
        # at the default rate (the control rate) every cycle is there
        force = store.reader(index=HIL_TIME, contents=f"{base}/ft/force").to_arrow_table()
        assert force.num_rows == run["cycles"]
        stops = store.reader(index=HIL_TIME, contents=f"{base}/stops").to_arrow_table()
        text = " ".join(str(v) for c in stops.column_names if c.endswith(":text") for v in stops.column(c).to_pylist())
        assert stops.num_rows == len(run["safety_stops"]) + len(run["phase_stops"]) >= 1
        for s in run["safety_stops"]:
            assert f"cycle {s['cycle']}: safety_stop ({s['cause']})" in text


@pytest.mark.slow
def test_a_validate_recording_moves_every_link_along_the_trajectory(tmp_path, capsys):
    pytest.importorskip("rerun")
    pytest.importorskip("datafusion")
    import re

    from repeat_feeding.cli import main
    from repeat_feeding.recording import VALIDATE_TIME

    path = tmp_path / "v.rrd"
    rc = main(["validate", "--robot", "kinova_gen3_7dof", "--skill", "skewer", "--record", str(path),
               "--record-rate", "10"])
    n = int(re.search(r"recorded (\d+) frames", capsys.readouterr().err).group(1))
    assert rc == 0 and n >= 20
    store = _store(path)
    geoms = {c.entity_path for c in store.schema().component_columns() if re.fullmatch(r"/robot/geom\d+", c.entity_path)}
    assert len(geoms) >= 10  # the arm's links and the utensil's parts
    for g in sorted(geoms)[:3] + sorted(geoms)[-3:]:
        assert store.reader(index=VALIDATE_TIME, contents=g).to_arrow_table().num_rows == n


def test_evaluate_record_without_rerun_exits_2_before_any_plate(monkeypatch, tmp_path, capsys):
    from repeat_feeding.cli import main

    monkeypatch.setitem(sys.modules, "rerun", None)
    rc = main(["evaluate", "--plates", "plate_09", "--out", str(tmp_path), "--record"])
    assert rc == 2 and "repeat-feeding[viz]" in capsys.readouterr().err
    assert not (tmp_path / "evaluation_items.csv").exists()


@pytest.mark.slow
def test_rerun_web_viewer_in_headless_chromium_draws_a_recording(tmp_path):
    """The browser check: tools/rerun-screenshot serves a recording in Rerun's web viewer and
    screenshots it in headless Chromium until the viewer has drawn it (exit 0: not blank)."""
    import shutil
    import subprocess

    pytest.importorskip("rerun")
    pytest.importorskip("websockets")
    if not (shutil.which("chromium") or shutil.which("chromium-browser")):
        pytest.skip("no Chromium (apt-get install -y chromium)")
    from repeat_feeding.cli import main

    rrd = tmp_path / "v.rrd"
    assert main(["validate", "--robot", "franka_panda", "--skill", "scoop", "--record", str(rrd), "--record-rate", "5"]) == 0
    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}")
    r = subprocess.run([sys.executable, str(root / "tools" / "rerun-screenshot"), str(rrd), str(tmp_path / "shot.png"),
                        "--wait", "240", "--settle", "2"], capture_output=True, text=True, timeout=400, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    import cv2

    img = cv2.imread(str(tmp_path / "shot.png"))
    assert img is not None and img.shape[0] > 400 and img.std() > 12.0  # the viewer drew something


def test_a_run_s_recording_carries_a_layout_with_one_3d_tab_per_candidate(tmp_path):
    pytest.importorskip("rerun")
    from rerun.chunk import RrdReader

    import perception
    from repeat_feeding.recording import Recorder

    obs, _ = perception.synthetic.load_plate("plate_09")
    rec = Recorder(RecordOptions(tmp_path / "r.rrd", rate_hz=10.0))
    rec.observation(obs)
    rec.plate_outline(0.1, 0.02)
    cands = rec.candidates_of(1)
    for a in ("cut", "flip"):
        cands.frame(0.0, a, np.zeros((5, 3)), np.ones((5, 3)), None)
    bp = rec.blueprint()
    rec.close()
    tabs = bp.root_container.contents[1].contents[0]  # beside the camera: the candidates' tabs
    assert [v.name for v in tabs.contents] == ["item1/cut", "item1/flip"]
    assert all(v.origin == f"candidates/item1/{a}" for v, a in zip(tabs.contents, ("cut", "flip"), strict=True))
    reader = RrdReader(tmp_path / "r.rrd")
    assert reader.blueprints(), "the layout is in the file"
