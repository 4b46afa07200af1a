"""`repeat-feeding demo` and `plan`: files written, atomic plan.json, clear errors."""
import json
from pathlib import Path

import numpy as np
import pytest

import perception
from repeat_feeding.cli import main


def test_demo_direct_writes_plan_picture_and_summary(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["demo", "--plate", "plate_02", "--threshold", "0.05", "--out", str(out), "--quiet", "--arch", "cpu"]) == 0
    plan = json.loads((out / "plan.json").read_text())
    assert plan["schema_version"] == 1 and plan["robot"] == "kinova_gen3_7dof" and plan["items"]
    assert (out / "plan.png").stat().st_size > 1000
    assert "REPeat plan" in (out / "summary.txt").read_text()
    assert not list(out.glob(".plan.json.*"))  # no temporary left behind
    assert "wrote" in capsys.readouterr().out


def test_demo_execute_writes_what_ran(tmp_path, capsys):
    """--execute on a plan of direct acquisitions: each item's acquisition is validated and
    recorded in execution.json (no physics for bite acquisition)."""
    out = tmp_path / "run"
    assert main(["demo", "--plate", "plate_02", "--threshold", "0.05", "--out", str(out), "--quiet", "--arch", "cpu",
                 "--execute"]) == 0
    ex = json.loads((out / "execution.json").read_text())
    assert ex["type"] == "REPeatExecution" and ex["items"]
    for it in ex["items"]:
        assert it["executed"] == [it["acquisition"]] and it["validation"]["feasible"] is True
    assert "executed item 0" in capsys.readouterr().out


@pytest.mark.slow
def test_demo_execute_carries_out_a_cut(tmp_path, capsys):
    """plate_05's jello serving (wider than the tines reach) gains from a corner cut in
    simulation; --execute cuts it in the simulated plate, re-observes a bite-sized piece and
    acquires it."""
    out = tmp_path / "o"
    assert main(["demo", "--plate", "plate_05", "--candidates", "cut", "--out", str(out), "--quiet", "--arch", "cpu",
                 "--execute"]) == 0
    runs = json.loads((out / "execution.json").read_text())["items"]
    jello = next(it for it in runs if it["food_class"] == "jello")
    assert jello["executed"][0] == "cut" and jello["acquisition"] in ("skewer", "scoop")
    assert jello["reobserved"] and jello["reobserved"][0] >= 0.7 > jello["success_before"]
    assert jello["validation"]["feasible"] is True


def test_demo_unknown_plate_exit_2(tmp_path, capsys):
    assert main(["demo", "--plate", "plate_99", "--out", str(tmp_path)]) == 2
    assert "plate_01" in capsys.readouterr().err


def test_plan_on_files(tmp_path):
    obs, _ = perception.synthetic.load_plate("plate_02", width=320, height=240)
    import cv2

    cv2.imwrite(str(tmp_path / "rgb.png"), cv2.cvtColor(obs.rgb, cv2.COLOR_RGB2BGR))
    perception.save_depth_png(tmp_path / "depth.png", obs.depth)
    (tmp_path / "camera.json").write_text(json.dumps({
        "fx": float(obs.K[0, 0]), "fy": float(obs.K[1, 1]), "cx": float(obs.K[0, 2]), "cy": float(obs.K[1, 2]),
        "width": 320, "height": 240, "camera_pose": obs.camera_pose.tolist()}))
    out = tmp_path / "o"
    rc = main(["plan", "--rgb", str(tmp_path / "rgb.png"), "--depth", str(tmp_path / "depth.png"),
               "--camera", str(tmp_path / "camera.json"), "--robot", "franka_panda", "--threshold", "0.05",
               "--out", str(out), "--quiet"])
    assert rc == 0
    assert json.loads((out / "plan.json").read_text())["robot"] == "franka_panda"


def test_plan_without_a_pose_and_without_a_plate_in_view_exit_2(tmp_path, capsys):
    # a flat depth map: a table (or a wall) and nothing on it; the camera file has no camera_pose
    (tmp_path / "cam.json").write_text(json.dumps({"fx": 600, "fy": 600, "cx": 320, "cy": 240}))
    np.save(tmp_path / "d.npy", np.full((480, 640), 0.4, np.float32))
    import cv2

    cv2.imwrite(str(tmp_path / "c.png"), np.zeros((480, 640, 3), np.uint8))
    assert main(["plan", "--rgb", str(tmp_path / "c.png"), "--depth", str(tmp_path / "d.npy"),
                 "--camera", str(tmp_path / "cam.json"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "no plate in view" in err and "d.npy" in err and "camera_pose" in err
    assert main(["plan", "--rgb", "nope.png", "--depth", "d", "--camera", "c", "--out", str(tmp_path)]) == 2


def test_plan_on_a_real_wrist_camera_frame_with_intrinsics_only(tmp_path, capsys):
    real = Path(__file__).parent / "data" / "real_plates"
    out = tmp_path / "o"
    rc = main(["plan", "--rgb", str(real / "teleoped_above_plate_5_rgb.jpg"), "--depth", str(real / "teleoped_above_plate_5_depth.png"),
               "--camera", str(real / "camera.json"), "--threshold", "0.01", "--out", str(out)])
    assert rc == 0
    assert "plate frame estimated from the depth" in capsys.readouterr().err
    cam = json.loads((out / "plan.json").read_text())["camera"]
    assert cam["pose_source"] == "estimated_from_depth" and cam["method"] == "outline_on_table"
    assert cam["confidence"] > 0.5 and np.array(cam["camera_pose"]).shape == (4, 4)


def test_ctrl_c_during_the_simulation_leaves_no_plan(tmp_path):
    """A real SIGINT while the candidates are being simulated: exit 130, no plan.json, no
    temporary file."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "repeat_feeding", "demo", "--plate", "plate_08", "--arch", "cpu",
                          "--out", str(out)], stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
    try:
        t0 = time.monotonic()
        for line in p.stderr:
            if "simulating" in line:
                break
            assert time.monotonic() - t0 < 120, "the demo never reached the simulation"
        time.sleep(2.0)  # inside the MPM run
        p.send_signal(signal.SIGINT)
        rc = p.wait(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert rc == 130
    assert not (out / "plan.json").exists()
    assert not out.exists() or not list(out.glob(".plan.json*"))


def test_arch_gpu_without_a_gpu_is_a_clear_error(tmp_path, capsys, monkeypatch):
    import mpm

    if mpm.runtime.cuda_available():
        pytest.skip("a CUDA GPU is present")
    from repeat_feeding import pipeline

    def no_run(*a, **k):
        raise AssertionError("the plate was perceived before the arch was checked")

    monkeypatch.setattr(pipeline, "run_plate", no_run)
    assert main(["demo", "--plate", "plate_08", "--arch", "gpu", "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "arch" in err and "--arch cpu" in err
    assert not (tmp_path / "plan.json").exists()
