"""perception.observation: the Observation type, its checks and the loaders."""
import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

import perception
from perception import DepthUnitError, Observation, ObservationError
from perception.observation import D435_K, depth_from_millimetres, look_at_pose

H, W = 48, 64


def make(rgb=None, depth=None, K=None, pose=None):
    rgb = np.zeros((H, W, 3), np.uint8) if rgb is None else rgb
    depth = np.full((H, W), 0.4, np.float32) if depth is None else depth
    K = np.array([[60.0, 0, 31.5], [0, 60.0, 23.5], [0, 0, 1]]) if K is None else K
    pose = look_at_pose((0, 0, 0.4), (0, 0, 0)) if pose is None else pose
    return Observation(rgb, depth, K, pose)


def test_valid_observation_is_read_only_and_nan_becomes_invalid():
    d = np.full((H, W), 0.4, np.float32)
    d[3, 4] = np.nan
    obs = make(depth=d)
    assert obs.depth[3, 4] == 0 and not obs.valid[3, 4] and obs.valid.sum() == H * W - 1
    with pytest.raises(ValueError):
        obs.depth[0, 0] = 1.0
    assert (obs.height, obs.width, obs.fx, obs.cx) == (H, W, 60.0, 31.5)


@pytest.mark.parametrize("rgb, msg", [
    (np.zeros((H, W), np.uint8), r"rgb must have shape \(H, W, 3\)"),
    (np.zeros((H, W, 3), np.float32), "rgb must be uint8"),
])
def test_bad_rgb(rgb, msg):
    with pytest.raises(ObservationError, match=msg):
        make(rgb=rgb)


def test_depth_shape_and_negative_values():
    with pytest.raises(ObservationError, match=r"depth must have shape \(48, 64\) like rgb"):
        make(depth=np.ones((10, 10), np.float32))
    with pytest.raises(ObservationError, match="negative"):
        make(depth=np.full((H, W), -0.1, np.float32))


def test_millimetre_depth_is_refused_with_a_message_that_says_so():
    with pytest.raises(DepthUnitError, match="integer dtype uint16"):
        make(depth=np.full((H, W), 400, np.uint16))
    with pytest.raises(DepthUnitError, match="looks like millimetres, but metres are expected"):
        make(depth=np.full((H, W), 400.0, np.float32))
    m = depth_from_millimetres(np.array([[400, 20, 1500]], np.uint16))
    assert m.tolist() == [[pytest.approx(0.4), 0.0, 0.0]]  # outside D435's 50-1000 mm: invalid


def test_bad_intrinsics_and_pose():
    with pytest.raises(ObservationError, match="K must be"):
        make(K=np.eye(3) * -1)
    with pytest.raises(ObservationError, match=r"camera_pose must be a \(4, 4\)"):
        make(pose=np.eye(3))
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(ObservationError, match="rigid transform"):
        make(pose=bad)


def test_points_in_the_plate_frame_and_look_at_puts_up_at_the_image_top():
    pose = look_at_pose((0, 0, 0.4), (0, 0, 0), up=(1, 0, 0))
    obs = make(pose=pose)
    P = obs.points_plate()
    assert np.allclose(P[..., 2], 0.0, atol=1e-6)  # depth 0.4 (float32) straight down hits z = 0
    assert P[0, W // 2, 0] > P[-1, W // 2, 0]  # image top is plate +x
    assert np.allclose(obs.camera_position_m, (0, 0, 0.4))


def test_colour_and_depth_loaders_round_trip(tmp_path):
    rgb = np.random.default_rng(0).integers(0, 255, (H, W, 3), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "c.png"), rgb[..., ::-1])
    assert np.array_equal(perception.load_rgb(tmp_path / "c.png"), rgb)
    cv2.imwrite(str(tmp_path / "c.jpg"), rgb[..., ::-1])
    assert perception.load_rgb(tmp_path / "c.jpg").shape == (H, W, 3)
    d = np.full((H, W), 0.4321, np.float32)
    perception.save_depth_png(tmp_path / "d.png", d)
    assert np.allclose(perception.load_depth(tmp_path / "d.png"), 0.432, atol=1e-6)  # mm resolution
    np.save(tmp_path / "d.npy", d)
    assert np.allclose(perception.load_depth(tmp_path / "d.npy"), d)


def test_loader_errors(tmp_path):
    with pytest.raises(ObservationError, match="no such colour image"):
        perception.load_rgb(tmp_path / "missing.png")
    cv2.imwrite(str(tmp_path / "grey8.png"), np.zeros((H, W), np.uint8))
    with pytest.raises(ObservationError, match="must be 16-bit"):
        perception.load_depth(tmp_path / "grey8.png")
    with pytest.raises(ObservationError, match="colour image has one channel"):
        perception.load_rgb(tmp_path / "grey8.png")
    np.save(tmp_path / "mm.npy", np.full((H, W), 400.0))
    with pytest.raises(DepthUnitError, match="millimetres"):
        perception.load_depth(tmp_path / "mm.npy")
    np.save(tmp_path / "int.npy", np.full((H, W), 400, np.int32))
    with pytest.raises(DepthUnitError, match="integer .npy depth"):
        perception.load_depth(tmp_path / "int.npy")
    (tmp_path / "d.txt").write_text("1")
    with pytest.raises(ObservationError, match=r"must be .png \(16-bit mm\) or .npy"):
        perception.load_depth(tmp_path / "d.txt")


def test_intrinsics_from_json_and_the_robot_config_toml(tmp_path):
    (tmp_path / "k.json").write_text(json.dumps({"fx": 615, "fy": 615, "cx": 320, "cy": 240, "width": 640, "height": 480}))
    K, size = perception.load_intrinsics(tmp_path / "k.json")
    assert np.allclose(K, D435_K) and size == (640, 480)
    K2, size2 = perception.load_intrinsics("robots/configs/kinova_gen3_7dof.toml")
    assert np.allclose(K2, D435_K) and size2 == (640, 480)
    (tmp_path / "bad.json").write_text(json.dumps({"fx": 615}))
    with pytest.raises(ObservationError, match="missing fy, cx, cy"):
        perception.load_intrinsics(tmp_path / "bad.json")


def test_load_observation_checks_the_image_size_against_the_intrinsics(tmp_path):
    cv2.imwrite(str(tmp_path / "c.png"), np.zeros((H, W, 3), np.uint8))
    perception.save_depth_png(tmp_path / "d.png", np.full((H, W), 0.4))
    (tmp_path / "k.json").write_text(json.dumps({"fx": 60, "fy": 60, "cx": 32, "cy": 24, "width": 640, "height": 480}))
    with pytest.raises(ObservationError, match="image is 64x48 but the intrinsics are for 640x480"):
        perception.load_observation(tmp_path / "c.png", tmp_path / "d.png", tmp_path / "k.json", np.eye(4))
    (tmp_path / "k.json").write_text(json.dumps({"fx": 60, "fy": 60, "cx": 32, "cy": 24}))
    obs = perception.load_observation(tmp_path / "c.png", tmp_path / "d.png", tmp_path / "k.json", np.eye(4))
    assert obs.depth.shape == (H, W)


def test_import_perception_loads_neither_torch_nor_taichi():
    code = "import sys, perception; print('torch' in sys.modules, 'taichi' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


def test_a_truncated_image_is_refused_not_read_as_another_plate(tmp_path):
    rgb = np.random.default_rng(1).integers(0, 255, (H, W, 3), dtype=np.uint8)
    for ext in ("jpg", "png"):
        full = tmp_path / f"c.{ext}"
        cv2.imwrite(str(full), rgb[..., ::-1])
        cut = tmp_path / f"cut.{ext}"
        data = full.read_bytes()
        cut.write_bytes(data[: len(data) * 2 // 3])
        perception.load_rgb(full)  # the whole file reads
        with pytest.raises(ObservationError, match=f"truncated {'JPEG' if ext == 'jpg' else 'PNG'}"):
            perception.load_rgb(cut)
    d = tmp_path / "d.png"
    perception.save_depth_png(d, np.full((H, W), 0.4, np.float32))
    (tmp_path / "dcut.png").write_bytes(d.read_bytes()[:-20])
    with pytest.raises(ObservationError, match="truncated PNG"):
        perception.load_depth(tmp_path / "dcut.png")


def test_a_depth_file_with_almost_no_valid_depth_is_an_input_error(tmp_path):
    from perception.observation import MIN_VALID_DEPTH_FRACTION

    # Metres written straight into a 16-bit PNG: 0.4 m rounds to 0 (and 1 m to 1 "mm").
    metres = np.full((H, W), 0.4)
    metres[:5] = 1.0
    cv2.imwrite(str(tmp_path / "m.png"), metres.astype(np.uint16))
    with pytest.raises(ObservationError, match=r"only 0.0 % of the pixels have a valid depth.*metres written as a 16-bit PNG"):
        perception.load_depth(tmp_path / "m.png")
    # A frame with the holes a real wrist camera leaves (30 % missing) still loads.
    d = np.full((H, W), 0.4, np.float32)
    d[: int(0.3 * H)] = 0.0
    perception.save_depth_png(tmp_path / "holes.png", d)
    assert np.mean(perception.load_depth(tmp_path / "holes.png") > 0) > MIN_VALID_DEPTH_FRACTION
    # ... and a .npy with almost nothing in it does not.
    e = np.zeros((H, W), np.float32)
    e[0, :5] = 0.4
    np.save(tmp_path / "e.npy", e)
    with pytest.raises(ObservationError, match="valid depth"):
        perception.load_depth(tmp_path / "e.npy")
