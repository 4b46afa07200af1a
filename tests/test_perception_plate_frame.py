"""The plate frame from the depth alone (perception.estimate_plate_frame): exact on ray-cast plates
seen by a camera tilted up to 40 deg with a third of the depth missing, and on the real frames of
tests/data/real_plates against their hand-drawn plate outlines."""
import json
import math
import pickle
from pathlib import Path

import numpy as np
import pytest

import perception
from perception import PlateNotFoundError, PoseSource
from perception.bench_real import PlateOutline, plate_centre_error_m
from perception.observation import depth_from_millimetres, look_at_pose
from perception.plate_frame import Method, PlateFrame

REAL = Path(__file__).parent / "data" / "real_plates"
#: The real frames' colour intrinsics (tests/data/real_plates/README.md).
REAL_K = perception.intrinsics_matrix(614.5933, 614.6915, 312.1359, 223.7083)


def _ray_cast(eye, target, radius=0.11, rim=0.02, rim_width=0.02, foot=0.012, boxes=(), size=(320, 240),
              hole_share=0.0, seed=0):
    """Depth of a plate (floor disc at z = 0, inner rim wall, flat rim top at ``rim``) standing
    ``foot`` above a table, with food boxes (cx, cy, sx, sy, h) on it; the camera at ``eye``
    looks at ``target`` (plate frame, m). ``hole_share`` of the pixels lose their depth in
    blobs, as a RealSense's do at glare and dark food. Returns (depth (H, W) m, K, T_plate_camera)."""
    w, h = size
    K = perception.intrinsics_matrix(615.0 * w / 640, 615.0 * w / 640, (w - 1) / 2, (h - 1) / 2)
    T = look_at_pose(eye, target, up=(1.0, 0.0, 0.0))
    v, u = np.mgrid[0:h, 0:w].astype(float)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1) @ T[:3, :3].T
    o = T[:3, 3]
    best = np.full((h, w), np.inf)

    def plane(z, keep):
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (z - o[2]) / rays[..., 2]
        p = o + s[..., None] * rays
        ok = (s > 0) & keep(p)
        np.minimum(best, np.where(ok, s, np.inf), out=best)

    plane(0.0, lambda p: np.hypot(p[..., 0], p[..., 1]) <= radius)
    plane(rim, lambda p: (np.hypot(p[..., 0], p[..., 1]) >= radius) & (np.hypot(p[..., 0], p[..., 1]) <= radius + rim_width))
    plane(-foot, lambda p: np.hypot(p[..., 0], p[..., 1]) > radius + rim_width)
    # the rim's inner wall, seen from inside
    a = np.sum(rays[..., :2] ** 2, -1)
    b = 2 * np.sum(rays[..., :2] * o[:2], -1)
    c = float(o[:2] @ o[:2]) - radius**2
    with np.errstate(invalid="ignore"):
        for sgn in (-1.0, 1.0):
            s = (-b + sgn * np.sqrt(np.maximum(b * b - 4 * a * c, 0))) / (2 * a)
            z = o[2] + s * rays[..., 2]
            np.minimum(best, np.where((s > 0) & (z >= 0) & (z <= rim), s, np.inf), out=best)
    for cx, cy, sx, sy, hb in boxes:
        plane(hb, lambda p, cx=cx, cy=cy, sx=sx, sy=sy: (np.abs(p[..., 0] - cx) <= sx / 2) & (np.abs(p[..., 1] - cy) <= sy / 2))
    depth = np.where(np.isfinite(best), best, 0.0)  # along the ray with unit optical-axis component: z
    rng = np.random.default_rng(seed)
    if hole_share > 0:
        import cv2

        holes = np.zeros((h, w), np.uint8)
        while holes.mean() < hole_share:
            cv2.circle(holes, (int(rng.integers(0, w)), int(rng.integers(0, h))), int(rng.integers(3, 18)), 1, -1)
        depth[holes.astype(bool)] = 0.0
    depth = depth + rng.normal(0.0, 0.0007, depth.shape) * (depth > 0)
    return depth.astype(np.float32), K, T


def _tilted_eye(tilt_deg, dist=0.42, azimuth_deg=30.0):
    t, a = math.radians(tilt_deg), math.radians(azimuth_deg)
    return (dist * math.sin(t) * math.cos(a), dist * math.sin(t) * math.sin(a), dist * math.cos(t))


FOOD = ((0.03, 0.02, 0.05, 0.04, 0.025), (-0.04, -0.03, 0.04, 0.04, 0.015), (0.0, -0.06, 0.03, 0.05, 0.03))


@pytest.mark.parametrize("tilt", [0.0, 20.0, 40.0])
def test_the_frame_of_a_plate_seen_tilted_with_a_third_of_its_depth_missing(tilt):
    eye = _tilted_eye(tilt)
    target = (0.03, -0.02, 0.0)  # the plate off the image centre
    depth, K, T_true = _ray_cast(eye, target, boxes=FOOD, hole_share=0.33, seed=int(tilt))
    T = perception.plate_frame.plate_frame_from_depth(depth, K)
    # the true plate centre and up axis in the camera frame, against the estimate's
    centre_true = np.linalg.inv(T_true)[:3, 3]
    centre = np.linalg.inv(T)[:3, 3]
    assert np.linalg.norm(centre - centre_true) < 0.003
    up_true, up = np.linalg.inv(T_true)[:3, 2], np.linalg.inv(T)[:3, 2]
    assert math.degrees(math.acos(np.clip(up @ up_true, -1, 1))) < 1.5
    assert T.method is Method.OUTLINE_ON_TABLE and T.confidence > 0.5
    assert T.radius_m == pytest.approx(0.13, abs=0.006)  # the rim's outer edge
    assert T.level_m == pytest.approx(0.012, abs=0.002)  # the plate's foot


def test_an_observation_without_a_pose_gets_one_from_its_depth_and_says_so():
    depth, K, T_true = _ray_cast(_tilted_eye(25.0), (0.0, 0.0, 0.0), boxes=FOOD, hole_share=0.25)
    rgb = np.full(depth.shape + (3,), 200, np.uint8)
    obs = perception.Observation(rgb, depth, K, camera_pose=None)
    assert obs.pose_source is PoseSource.ESTIMATED and isinstance(obs.plate_frame, PlateFrame)
    # in the frame found, each food box's top stands at its height above the plate's floor
    P = obs.points_plate()
    to_est = np.asarray(obs.camera_pose) @ np.linalg.inv(T_true)  # true plate frame -> estimated one
    checked = 0
    for cx, cy, _, _, hb in FOOD:
        c = to_est @ np.array([cx, cy, hb, 1.0])
        near = obs.valid & (np.hypot(P[..., 0] - c[0], P[..., 1] - c[1]) < 0.008)
        # (the ray-cast boxes have no walls: the floor under one shows beside its top; and a
        # depth hole may take a whole top)
        top = P[..., 2][near & (P[..., 2] > 0.005)]
        if len(top) > 5:
            assert np.median(top) == pytest.approx(hb, abs=0.002)
            checked += 1
    assert checked >= 2
    assert np.hypot(*to_est[:2, 3]) < 0.003 and abs(to_est[2, 3]) < 0.002
    given = perception.Observation(rgb, depth, K, T_true)
    assert given.pose_source is PoseSource.GIVEN and given.plate_frame is None
    again = given.with_depth(depth)
    assert again.pose_source is PoseSource.GIVEN


def test_the_estimate_is_a_4x4_array_that_keeps_its_confidence():
    depth, K, _ = _ray_cast(_tilted_eye(10.0), (0.0, 0.0, 0.0))
    T = perception.plate_frame.plate_frame_from_depth(depth, K)
    assert T.shape == (4, 4) and np.allclose(T[3], (0, 0, 0, 1)) and np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3))
    back = pickle.loads(pickle.dumps(T))
    assert isinstance(back, PlateFrame) and back.confidence == T.confidence and np.array_equal(back, T)
    assert np.linalg.inv(T).shape == (4, 4)


@pytest.mark.parametrize("case", ["table_only", "too_little_depth", "wall"])
def test_a_frame_with_no_plate_in_view_is_a_clear_error(case):
    if case == "table_only":  # a table with a box on it, no plate
        depth, K, _ = _ray_cast(_tilted_eye(15.0), (0.0, 0.0, 0.0), radius=0.005, rim=0.0, rim_width=0.0, foot=0.0,
                                boxes=((0.05, 0.0, 0.05, 0.04, 0.03),), hole_share=0.2)
    elif case == "too_little_depth":
        depth, K, _ = _ray_cast(_tilted_eye(15.0), (0.0, 0.0, 0.0))
        depth[np.random.default_rng(1).random(depth.shape) < 0.97] = 0.0
    else:  # the camera faces a wall: no plane within the tilt the estimator accepts
        _, K, _ = _ray_cast(_tilted_eye(0.0), (0.0, 0.0, 0.0))
        u = np.mgrid[0:240, 0:320][1]
        depth = (0.3 + 0.001 * u).astype(np.float32)
    with pytest.raises(PlateNotFoundError, match="no plate in view"):
        perception.plate_frame.plate_frame_from_depth(depth, K)
    rgb = np.zeros(depth.shape + (3,), np.uint8)
    with pytest.raises(PlateNotFoundError):
        perception.Observation(rgb, depth, K, camera_pose=None)


def _real_frames():
    ann = json.loads((REAL / "annotations.json").read_text())
    return sorted(ann.items())


def _real(name):
    import cv2

    rgb = cv2.imread(str(REAL / f"{name}_rgb.jpg"))[..., ::-1].copy()
    depth = depth_from_millimetres(cv2.imread(str(REAL / f"{name}_depth.png"), cv2.IMREAD_UNCHANGED))
    return rgb, depth


@pytest.mark.parametrize("name, ann", _real_frames(), ids=[n for n, _ in _real_frames()])
def test_the_plate_centre_of_a_real_frame_is_within_10_mm_of_its_drawn_outline(name, ann):
    rgb, depth = _real(name)
    obs = perception.Observation(rgb, depth, REAL_K)
    T = obs.plate_frame
    outline = PlateOutline(tuple(ann["plates"][0]["center"]), tuple(ann["plates"][0]["semi_axes"]), True)
    # the drawn outline is the plate's edge, seen at a tilt: its centre as a circle in the plate frame
    assert plate_centre_error_m(outline, T, REAL_K, T.outline_height_m) < 0.010
    assert T.confidence > 0.5
    assert T[2, 3] > 0.25  # the camera 25-55 cm above the plate


def test_the_centre_of_a_tilted_outline_is_not_the_centre_of_its_ellipse():
    # A 13 cm plate edge seen from a camera tilted 40 deg (along the image's axes, so that the
    # drawn ellipse is axis-aligned, as the annotations are): the image centre of its ellipse lies
    # off the image of the plate's centre; plate_centre_error_m recovers the centre.
    depth, K, T = _ray_cast(_tilted_eye(40.0, azimuth_deg=0.0), (0.0, 0.0, 0.0))
    th = np.linspace(0, 2 * np.pi, 360)
    edge = np.stack([0.13 * np.cos(th), 0.13 * np.sin(th), np.full_like(th, 0.02), np.ones_like(th)])
    C = (np.linalg.inv(T) @ edge)[:3]
    uv = (K @ C)[:2] / C[2]
    ellipse = PlateOutline(tuple((uv.min(1) + uv.max(1)) / 2), tuple((uv.max(1) - uv.min(1)) / 2), True)
    centre = np.linalg.inv(T) @ np.array([0, 0, 0.02, 1.0])
    cu, cv = (K @ centre[:3])[:2] / centre[2]
    assert math.hypot(cu - ellipse.center_px[0], cv - ellipse.center_px[1]) > 3  # px: they differ
    assert plate_centre_error_m(ellipse, T, K, 0.02) < 0.001


def test_a_bowl_that_fills_the_view_is_found_by_its_floor():
    # a deep bowl seen from close: its wide rim fills the image edges, no table is in view, so
    # there is no outline against a table; the floor's own round outline gives the frame
    eye = _tilted_eye(10.0, dist=0.25)
    depth, K, T_true = _ray_cast(eye, (0.0, 0.0, 0.0), radius=0.06, rim=0.04, rim_width=0.3, foot=0.01,
                                 hole_share=0.1)
    T = perception.plate_frame.plate_frame_from_depth(depth, K)
    assert T.method is Method.SURFACE_OUTLINE and T.radius_m == pytest.approx(0.06, abs=0.004)
    assert np.linalg.norm(np.linalg.inv(T)[:3, 3] - np.linalg.inv(T_true)[:3, 3]) < 0.003
    assert T.confidence < 0.5  # less sure without a table around it


@pytest.mark.parametrize("name", ["plate_01", "plate_08", "plate_14"])
def test_the_synthetic_plates_frame_from_their_depth_matches_their_known_pose(name):
    obs, _ = perception.synthetic.load_plate(name)
    T = perception.plate_frame.plate_frame_from_depth(obs.depth, obs.K)
    true_cam = np.linalg.inv(obs.camera_pose)  # plate frame in the camera frame
    est_cam = np.linalg.inv(T)
    assert np.linalg.norm(est_cam[:3, 3] - true_cam[:3, 3]) < 0.002
    assert math.degrees(math.acos(np.clip(est_cam[:3, 2] @ true_cam[:3, 2], -1, 1))) < 1.0
