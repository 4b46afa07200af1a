"""The one camera-file parser (perception.load_camera_file), directly and through
``repeat-feeding plan``: every error names the file, the key and what the key may be."""
import json

import numpy as np
import pytest

import perception
from perception import CameraFileError, ObservationError
from repeat_feeding.cli import main

INTRINSICS = {"fx": 600.0, "fy": 600.0, "cx": 32.0, "cy": 24.0}
POSE = perception.look_at_pose((0.0, 0.0, 0.4), (0.0, 0.0, 0.0))

# (what the file holds, the key the error must name, text of the error)
BAD = {
    "pose_3x3": (dict(INTRINSICS, camera_pose=np.eye(3).tolist()), "camera_pose", "camera_pose has 3 rows of 3, not 4 x 4"),
    "bad_fx": (dict(INTRINSICS, fx="wide", camera_pose=POSE.tolist()), "fx", "fx = 'wide'"),
}


def _files(tmp_path, camera: dict):
    import cv2

    cv2.imwrite(str(tmp_path / "c.png"), np.zeros((48, 64, 3), np.uint8))
    np.save(tmp_path / "d.npy", np.full((48, 64), 0.4, np.float32))
    (tmp_path / "cam.json").write_text(json.dumps(camera))
    return tmp_path / "c.png", tmp_path / "d.npy", tmp_path / "cam.json"


@pytest.mark.parametrize("case", sorted(BAD))
def test_perception_names_file_key_and_what_is_allowed(tmp_path, case):
    camera, key, text = BAD[case]
    rgb, depth, cam = _files(tmp_path, camera)
    with pytest.raises(CameraFileError) as e:
        perception.load_camera_file(cam, require_pose=True)
    assert e.value.key == key and e.value.path == str(cam)
    assert str(e.value).startswith(f"{cam}: ") and text in str(e.value) and "; allowed: " in str(e.value)
    with pytest.raises(CameraFileError, match=text):
        perception.load_observation(rgb, depth, cam)
    assert isinstance(e.value, ObservationError)  # callers catching ObservationError still do


@pytest.mark.parametrize("case", sorted(BAD))
def test_plan_turns_it_into_a_usage_error_with_the_same_information(tmp_path, capsys, case):
    camera, key, text = BAD[case]
    rgb, depth, cam = _files(tmp_path, camera)
    rc = main(["plan", "--rgb", str(rgb), "--depth", str(depth), "--camera", str(cam), "--out", str(tmp_path / "o"),
               "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    with pytest.raises(CameraFileError) as e:
        perception.load_camera_file(cam, require_pose=True)
    assert f"repeat-feeding plan: error: --camera {e.value}" in err
    assert str(cam) in err and key in err and text in err and "allowed: " in err


def test_the_pose_is_optional_unless_required(tmp_path):
    (tmp_path / "k.json").write_text(json.dumps(INTRINSICS))
    cam = perception.load_camera_file(tmp_path / "k.json")
    assert cam.camera_pose is None and cam.size is None and cam.K[0, 0] == 600.0
    with pytest.raises(CameraFileError, match="missing camera_pose") as e:
        perception.load_camera_file(tmp_path / "k.json", require_pose=True)
    assert e.value.key == "camera_pose" and "; allowed: " in str(e.value)
    robot = perception.load_camera_file("robots/configs/kinova_gen3_7dof.toml")  # a [camera] table, no pose
    assert robot.camera_pose is None and robot.size == (640, 480) and np.allclose(robot.K, perception.D435_K)


def test_a_toml_camera_table_with_its_pose(tmp_path):
    rows = "[" + ", ".join("[" + ", ".join(repr(float(x)) for x in r) + "]" for r in POSE) + "]"
    (tmp_path / "cam.toml").write_text(
        "[camera]\nfx = 600\nfy = 600\ncx = 32\ncy = 24\nwidth = 64\nheight = 48\ncamera_pose = " + rows + "\n")
    cam = perception.load_camera_file(tmp_path / "cam.toml", require_pose=True)
    assert np.allclose(cam.camera_pose, POSE) and cam.size == (64, 48)


@pytest.mark.parametrize("content, key, text", [
    ({"K": [[600, 0, 32], [0, 600]]}, "K", "K has 2 rows of 2 or 3, not 3 x 3"),
    ({"K": [[600, 0, 32], [0, -600, 24], [0, 0, 1]]}, "K", "is not a pinhole matrix"),
    (dict(INTRINSICS, fy=0), "fy", "fy = 0"),
    (dict(INTRINSICS, width=64), "height", "width without height"),
    (dict(INTRINSICS, width=64, height=48.5), "height", "height = 48.5"),
    (dict(INTRINSICS, camera_pose=(2 * np.eye(4)).tolist()), "camera_pose", "not a rigid transform"),
    (dict(INTRINSICS, camera_pose=[[1, 0, 0, 0]] * 3 + [["a", 0, 0, 1]]), "camera_pose", "not rows of numbers"),
    ({"camera": dict(INTRINSICS, camera_pose=POSE.tolist()), "camera_pose": POSE.tolist()}, "camera_pose",
     "both in [camera] and at the top level"),
])
def test_bad_keys(tmp_path, content, key, text):
    (tmp_path / "cam.json").write_text(json.dumps(content))
    with pytest.raises(CameraFileError) as e:
        perception.load_camera_file(tmp_path / "cam.json")
    assert e.value.key == key and text in str(e.value) and str(tmp_path / "cam.json") in str(e.value)


def test_bad_files(tmp_path):
    with pytest.raises(CameraFileError, match="no such camera file"):
        perception.load_camera_file(tmp_path / "none.json")
    (tmp_path / "cam.yaml").write_text("fx: 1")
    with pytest.raises(CameraFileError, match=r"allowed: \.json or \.toml"):
        perception.load_camera_file(tmp_path / "cam.yaml")
    (tmp_path / "cam.toml").write_text("fx = ")
    with pytest.raises(CameraFileError, match="cannot parse the file"):
        perception.load_camera_file(tmp_path / "cam.toml")
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(CameraFileError, match="holds a list, not a table"):
        perception.load_camera_file(tmp_path / "list.json")
