"""perception.segment on real camera frames and on frames varied from them: a dished plate seen
tilted with holes in its depth, the nine development frames (tests/data/real_plates), the same
frames under other lighting and with the plates' colours changed, and clutter on the plate.

The issue-15 targets are scored by ``python -m perception.bench --real``; these tests hold the
behaviour those figures rest on."""
import math
from pathlib import Path

import numpy as np
import pytest

import perception
from perception import Observation, segment
from perception.bench_real import load_frames, score_frame, summarize
from perception.observation import load_depth, load_rgb, look_at_pose
from perception.segment import detect_plate, food_mask

REAL = Path(__file__).parent / "data" / "real_plates"
K = perception.intrinsics_matrix(614.5933, 614.6915, 312.1359, 223.7083)


def _dished_plate(eye, boxes, floor_r=0.07, rim_r=0.115, rim_h=0.02, foot=0.008, size=(320, 240),
                  hole_share=0.0, seed=0, plate_rgb=(235, 235, 230), colours=None, discs=False, paint=(), domes=False):
    """Depth and colour of a dished plate: a floor disc at z = 0 out to ``floor_r``, a slope rising
    to ``rim_h`` at ``rim_r``, a table ``foot`` below the floor beyond; food boxes
    (cx, cy, sx, sy, h) on it (ellipses inscribed in them with ``discs``; with ``domes`` too, each
    an elliptic dome of height h, the higher one where two overlap), coloured ``colours``.
    ``paint``: (x0, x1, rgb) paints the plate-frame band x0 <= x < x1 of every item's top.
    Ray-marched height field, 1 mm steps, refined by interpolation. Returns (rgb, depth m, K, T)."""
    w, h = size
    Kc = perception.intrinsics_matrix(615.0 * w / 640, 615.0 * w / 640, (w - 1) / 2, (h - 1) / 2)
    T = look_at_pose(eye, (0.0, 0.0, 0.0), up=(1.0, 0.0, 0.0))
    v, u = np.mgrid[0:h, 0:w].astype(float)
    rays = np.stack([(u - Kc[0, 2]) / Kc[0, 0], (v - Kc[1, 2]) / Kc[1, 1], np.ones_like(u)], -1) @ T[:3, :3].T
    o = T[:3, 3]

    def surface(x, y):
        r = np.hypot(x, y)
        z = np.where(r <= floor_r, 0.0, np.where(r <= rim_r, rim_h * (r - floor_r) / (rim_r - floor_r), -foot))
        for cx, cy, sx, sy, hb in boxes:
            z = np.where(_inside(x, y, cx, cy, sx, sy), np.maximum(z, _top(x, y, cx, cy, sx, sy, hb)) if domes else hb, z)
        return z

    def _top(x, y, cx, cy, sx, sy, hb):
        q = ((x - cx) / (sx / 2)) ** 2 + ((y - cy) / (sy / 2)) ** 2
        return hb * np.sqrt(np.clip(1.0 - q, 0.0, 1.0))

    def _inside(x, y, cx, cy, sx, sy):
        if discs:
            return ((x - cx) / (sx / 2)) ** 2 + ((y - cy) / (sy / 2)) ** 2 <= 1.0
        return (np.abs(x - cx) <= sx / 2) & (np.abs(y - cy) <= sy / 2)

    s_prev = np.full((h, w), 0.2)
    f_prev = (o[2] + s_prev * rays[..., 2]) - surface(*(o[:2, None, None] + s_prev * rays[..., :2].transpose(2, 0, 1)))
    depth = np.zeros((h, w))
    for s in np.arange(0.201, 0.8, 0.001):
        p = o[:, None, None] + s * rays.transpose(2, 0, 1)
        f = p[2] - surface(p[0], p[1])
        hit = (depth == 0) & (f <= 0) & (f_prev > 0)
        depth[hit] = (s_prev + (s - s_prev) * f_prev / (f_prev - f))[hit]
        s_prev, f_prev = np.full((h, w), s), f
        if (depth > 0).all():
            break
    p = o[:, None, None] + depth * rays.transpose(2, 0, 1)
    rgb = np.zeros((h, w, 3), np.uint8)
    r = np.hypot(p[0], p[1])
    rgb[...] = (150, 110, 70)  # table
    rgb[r <= rim_r] = plate_rgb
    colours = colours or [(200, 120, 40), (90, 160, 60), (170, 60, 80)]
    for k, (cx, cy, sx, sy, hb) in enumerate(boxes):
        top = _top(p[0], p[1], cx, cy, sx, sy, hb) if domes else hb
        on = _inside(p[0], p[1], cx, cy, sx, sy) & (np.abs(p[2] - top) < 1e-3)
        rgb[on] = colours[k % len(colours)]
        for x0, x1, c in paint:
            rgb[on & (p[0] >= x0) & (p[0] < x1)] = c
    rng = np.random.default_rng(seed)
    if hole_share > 0:
        import cv2

        holes = np.zeros((h, w), np.uint8)
        while holes.mean() < hole_share:
            cv2.circle(holes, (int(rng.integers(0, w)), int(rng.integers(0, h))), int(rng.integers(2, 8)), 1, -1)
        depth[holes.astype(bool)] = 0.0
    depth = depth + rng.normal(0.0, 0.001, depth.shape) * (depth > 0)
    return rgb, depth.astype(np.float32), Kc, T


BOXES = ((0.02, 0.015, 0.04, 0.035, 0.02), (-0.035, -0.02, 0.03, 0.03, 0.015), (0.005, -0.05, 0.025, 0.03, 0.025))


@pytest.mark.parametrize("tilt", [0.0, 30.0])
def test_a_dished_plate_seen_tilted_gives_its_food_and_not_its_slope(tilt):
    t = math.radians(tilt)
    rgb, depth, Kc, T = _dished_plate((0.38 * math.sin(t), 0.0, 0.38 * math.cos(t)), BOXES, hole_share=0.25)
    obs = Observation(rgb, depth, Kc)  # no pose: the plate frame comes from the depth
    inst = segment(obs)
    Ti = np.linalg.inv(T)
    found = []
    for cx, cy, *_ in BOXES:
        c = Ti @ np.array([cx, cy, 0.0, 1.0])
        uv = (Kc @ c[:3])[:2] / c[2]
        v, u = int(round(uv[1])), int(round(uv[0]))
        found.append([i for i in inst if i.mask[v - 2:v + 3, u - 2:u + 3].any()])  # its centre may be a hole
    assert all(len(f) == 1 for f in found), [len(f) for f in found]
    # the slope rises 20 mm: above the floor's plane it is "high", above the plate's surface it is not
    assert len(inst) == len(BOXES)


def _items_at(inst, Kc, T, points):
    """For each plate-frame point (x, y), the instances covering a 5 x 5 px window at its image."""
    Ti = np.linalg.inv(T)
    out = []
    for cx, cy in points:
        c = Ti @ np.array([cx, cy, 0.0, 1.0])
        uv = (Kc @ c[:3])[:2] / c[2]
        v, u = int(round(uv[1])), int(round(uv[0]))
        out.append([i for i in inst if i.mask[v - 2:v + 3, u - 2:u + 3].any()])
    return out


def test_one_item_of_two_colours_stays_one_and_two_touching_items_stay_two():
    # a block whose top is half magenta, half blue (colours of no food class, as toy foods'
    # are; one item: one convex outline)
    a, b = (190, 40, 150), (40, 90, 200)
    block = ((0.0, 0.0, 0.05, 0.035, 0.02),)
    rgb, depth, Kc, T = _dished_plate((0.0, 0.0, 0.38), block, colours=[a], paint=((0.0, 1.0, b),))
    inst = segment(Observation(rgb, depth, Kc))
    assert len(inst) == 1
    # two round items of those colours touching side by side: a waist where they meet
    pair = ((-0.0195, 0.0, 0.04, 0.04, 0.02), (0.0195, 0.0, 0.04, 0.04, 0.02))
    rgb, depth, Kc, T = _dished_plate((0.0, 0.0, 0.38), pair, colours=[a, b], discs=True)
    inst = segment(Observation(rgb, depth, Kc))
    found = _items_at(inst, Kc, T, [(-0.0195, 0.0), (0.0195, 0.0)])
    assert len(inst) == 2 and all(len(f) == 1 for f in found) and found[0][0] is not found[1][0]


def test_a_highlight_on_a_coloured_plate_is_not_food_but_a_flat_coloured_food_is():
    red = (170, 20, 40)
    # a flat green slice 2 mm thick, and a glare patch (bright, pale) where the plate's depth
    # reads 1.5 mm high (a RealSense's depth is biased and noisy at glare)
    items = ((0.03, 0.0, 0.03, 0.03, 0.002), (-0.03, 0.0, 0.03, 0.03, 0.0015))
    rgb, depth, Kc, T = _dished_plate((0.0, 0.0, 0.38), items, plate_rgb=red,
                                      colours=[(60, 170, 60), (250, 215, 220)])
    inst = segment(Observation(rgb, depth, Kc))
    found = _items_at(inst, Kc, T, [(0.03, 0.0), (-0.03, 0.0)])
    assert len(found[0]) == 1 and not found[1] and len(inst) == 1


def test_food_covering_most_of_a_ring_does_not_lift_the_plates_surface_under_it():
    # six items round the centre cover ~80 % of the rings they lie on, right where the floor
    # meets the slope: a low percentile of those rings' heights is the items' own, and the
    # surface fitted through it used to rise under them, cutting each into arcs (9 fragments,
    # the surface 21 mm off). The plate's own colour says which pixels of a ring are plate.
    n, rc, d = 6, 0.05, 0.042
    boxes = tuple((rc * math.cos(2 * math.pi * k / n), rc * math.sin(2 * math.pi * k / n), d, d, 0.022) for k in range(n))
    colours = [(200, 120, 40), (90, 160, 60), (170, 60, 80), (60, 60, 160), (200, 200, 60), (120, 60, 40)]
    rgb, depth, Kc, T = _dished_plate((0.0, 0.0, 0.38), boxes, floor_r=0.055, rim_r=0.095, rim_h=0.025, discs=True,
                                      hole_share=0.25, colours=colours, plate_rgb=(60, 170, 210))
    obs = Observation(rgb, depth, Kc)
    est = detect_plate(obs)
    r = np.hypot(*obs.points_plate()[..., :2].transpose(2, 0, 1))
    true = np.where(r <= 0.055, 0.0, np.clip(0.025 * (r - 0.055) / 0.04, 0.0, 0.025))
    under = obs.valid & food_mask(obs, est)
    assert float(np.percentile(np.abs(est.surface_m - true)[under], 95)) < 0.003
    inst = segment(obs)
    found = _items_at(inst, Kc, T, [(x, y) for x, y, *_ in boxes])
    assert len(inst) == n and all(len(f) == 1 for f in found)


def test_a_glare_ring_along_the_floors_step_is_not_food():
    # the floor's edge is a step in a real plate's glaze: its depth reads a few mm high along a
    # thin bright ring; an arc concentric with the plate that barely rises is its relief
    red = (170, 20, 40)
    rgb, depth, Kc, T = _dished_plate((0.0, 0.0, 0.38), ((0.0, 0.0, 0.03, 0.03, 0.02),), floor_r=0.06,
                                      plate_rgb=red)
    obs0 = Observation(rgb, depth, Kc)
    r = np.hypot(*obs0.points_plate()[..., :2].transpose(2, 0, 1))
    ring = (np.abs(r - 0.06) < 0.003) & (depth > 0)
    arc = ring & (np.arctan2(*(obs0.points_plate()[..., 1::-1].transpose(2, 0, 1))) > 0.5)  # a third of the way round
    rgb, depth = rgb.copy(), depth.copy()
    rgb[arc] = (235, 200, 205)
    depth[arc] -= 0.0045
    inst = segment(Observation(rgb, depth, Kc))
    found = _items_at(inst, Kc, T, [(0.0, 0.0)])
    assert len(found[0]) == 1 and len(inst) == 1, [i.area_px for i in inst]


def _frames():
    return {f.name: f for f in load_frames(REAL)}


def _score(fr, rgb=None, depth=None):
    rgb = load_rgb(fr.rgb_path) if rgb is None else rgb
    depth = load_depth(fr.depth_path) if depth is None else depth
    return score_frame(fr, K, segmenter=lambda obs: segment(Observation(rgb, depth, K)))


@pytest.fixture(scope="module")
def dev_scores():
    return {n: score_frame(fr, K) for n, fr in _frames().items()}


def _summary(scores):
    return summarize([{k: v for k, v in f.items() if not k.startswith("_")} for f in scores])


def test_the_development_frames_find_their_items_and_nothing_on_the_fork_or_the_empty_plate(dev_scores):
    s = _summary(dev_scores.values())
    # the targets (the bench reports the figures)
    assert s["recall"] >= 0.85
    assert s["on_fork"] == 0
    assert s["spurious_per_frame"] <= 1.0
    assert s["on_empty_plate"] == 0
    assert s["off_plate"] <= 2


def _hue_rotated(rgb, deg):
    import cv2

    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    hsv[..., 0] = ((hsv[..., 0].astype(int) + int(deg / 2)) % 180).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


VARIATIONS = {
    "darker": lambda rgb: (rgb.astype(np.float32) * 0.6).astype(np.uint8),
    "brighter": lambda rgb: (255 * (rgb / 255.0) ** 0.7).astype(np.uint8),
    "plates_recoloured": lambda rgb: _hue_rotated(rgb, 120),
}


@pytest.mark.parametrize("variation", sorted(VARIATIONS))
def test_other_lighting_and_plate_colours_meet_the_targets_too(variation):
    # all nine frames varied, scored against the targets: one frame may lose an item
    # or gain a fragment, the set as a whole may not fall under them
    s = _summary(_score(fr, rgb=VARIATIONS[variation](load_rgb(fr.rgb_path))) for fr in _frames().values())
    assert s["recall"] >= 0.85
    assert s["on_fork"] == 0
    assert s["spurious_per_frame"] <= 1.0
    assert s["on_empty_plate"] == 0


def test_a_thin_cable_lying_across_the_plate_is_not_food(dev_scores):
    import cv2

    fr = _frames()["teleoped_above_plate_1"]
    rgb, depth = load_rgb(fr.rgb_path).copy(), load_depth(fr.depth_path).copy()
    line = np.zeros(depth.shape, np.uint8)
    cv2.line(line, (200, 120), (470, 260), 1, 4)  # ~2.5 mm wide at 0.35 m
    on = line.astype(bool) & (depth > 0)
    depth[on] -= 0.005  # lying on the plate: 5 mm nearer the camera
    rgb[on] = (20, 20, 20)
    f = _score(fr, rgb=rgb, depth=depth)
    assert f["on_empty_plate"] <= dev_scores[fr.name]["on_empty_plate"]


def test_missing_depth_in_blobs_does_not_join_or_lose_items(dev_scores):
    import cv2

    fr = _frames()["teleoped_above_plate_9"]
    depth = load_depth(fr.depth_path).copy()
    rng = np.random.default_rng(3)
    holes = np.zeros(depth.shape, np.uint8)
    while (holes.astype(bool) | (depth == 0)).mean() < 0.40:  # 40 % of the frame without depth
        cv2.circle(holes, (int(rng.integers(0, 640)), int(rng.integers(0, 480))), int(rng.integers(2, 6)), 1, -1)
    depth[holes.astype(bool)] = 0.0
    f = _score(fr, depth=depth)
    assert f["found"] >= dev_scores[fr.name]["found"] - 1
    assert f["on_fork"] == 0


def _pieces_of_a_height_field(height, split_col, mm_per_px=0.8, seed=0):
    """Two pieces of a round region (radius 32 px) cut along a wavy line near column
    ``split_col``, on a uniform colour with camera-like noise, for ``_merge_pieces``."""
    rng = np.random.default_rng(seed)
    h, w = height.shape
    v, u = np.mgrid[0:h, 0:w]
    region = np.hypot(u - w / 2, v - h / 2) <= 32
    line = split_col + 3 * np.sin(v / 5.0)
    a, b = region & (u < line), region & (u >= line)
    L = np.log(np.full((h, w, 3), (180.0, 150.0, 110.0)) + rng.normal(0, 3, (h, w, 3)).clip(-170, 70) + 12.0)
    L = L.astype(np.float32)
    valley = np.zeros((h, w), np.float32)
    return [a, b], L, np.where(region, height, 0.0).astype(np.float32), valley, mm_per_px / 1000


def test_one_tilted_item_split_along_its_texture_is_joined_again():
    from perception.segment import _merge_pieces

    # an item tilted by 30 deg (0.46 mm of height per 0.8 mm pixel): across a boundary of its
    # texture the two sides' median heights differ by the slope times the band, ~2.3 mm, though
    # its surface runs on without a step
    h, w = 80, 80
    v, u = np.mgrid[0:h, 0:w]
    height = 0.012 + 0.00046 * (u - w / 2)
    pieces, L, hv, valley, mpp = _pieces_of_a_height_field(height, 40)
    out = _merge_pieces(pieces, [p.copy() for p in pieces], L, hv, valley, mpp)
    assert len(out) == 1


def test_one_item_lying_on_another_of_its_colour_stays_two():
    import cv2

    from perception.segment import _merge_pieces, _solidity

    # a pancake lying on the edge of another of the same colour, so tilted away from it: its edge
    # steps up by 3 mm, smeared over several pixels by the depth camera (sigma 2 px), and its top
    # falls away from there, so the two sides' median heights by the boundary hardly differ
    h, w = 80, 80
    v, u = np.mgrid[0:h, 0:w]
    line = 44 + 3 * np.sin(v / 5.0)
    height = 0.010 - 0.00025 * (u - w / 2) + np.where(u >= line, 0.003, 0.0)
    height = cv2.GaussianBlur(height.astype(np.float32), (0, 0), 2.0)
    pieces, L, hv, valley, mpp = _pieces_of_a_height_field(height, 44)
    # one convex outline and the same colour: only the step says they are two
    assert _solidity(pieces[0] | pieces[1]) >= 0.95
    out = _merge_pieces(pieces, [p.copy() for p in pieces], L, hv, valley, mpp)
    assert len(out) == 2


def test_two_stacked_pancakes_are_two_and_a_potato_is_one_on_the_real_frames(dev_scores):
    # plate_2: a toy pancake lying on another (same colour, one step of height between them);
    # plate_5: a baked potato with its butter, one item though its colour changes
    f = dev_scores["teleoped_above_plate_2"]
    back, front = (i for i in _frames()["teleoped_above_plate_2"].items if i.name.startswith("pancake"))
    at = [[k for k, i in enumerate(f["_inst"]) if i.mask[int(it.center_px[1]), int(it.center_px[0])]] for it in (back, front)]
    assert len(at[0]) == 1 and len(at[1]) == 1 and at[0] != at[1]
    f = dev_scores["teleoped_above_plate_5"]
    potato = next(i for i in _frames()["teleoped_above_plate_5"].items if "potato" in i.name)
    u0, v0, u1, v1 = (int(x) for x in potato.bbox_px)
    inside = [i for i in f["_inst"] if i.mask[v0:v1, u0:u1].sum() > 0.5 * i.area_px]
    assert len(inside) == 1


def test_two_touching_pieces_of_one_food_stay_two_and_one_striped_piece_stays_one():
    # two rounded pieces of one food (chicken, dumplings) side by side, the same colour: the
    # crease of height between their domes is the boundary; one such piece with a dark stripe
    # across it (a grill mark) is one item, split along neither its texture nor its colour
    col = (185, 140, 90)
    for overlap in (0.0, 0.008):
        pair = ((-0.0205 + overlap / 2, 0.0, 0.04, 0.04, 0.02), (0.0205 - overlap / 2, 0.0, 0.04, 0.04, 0.02))
        rgb, depth, Kc, T = _dished_plate((0.0, 0.0, 0.38), pair, colours=[col], discs=True, domes=True, size=(640, 480))
        inst = segment(Observation(rgb, depth, Kc))
        found = _items_at(inst, Kc, T, [(pair[0][0], 0.0), (pair[1][0], 0.0)])
        assert len(inst) == 2 and all(len(f) == 1 for f in found) and found[0][0] is not found[1][0], overlap
    one = ((0.0, 0.0, 0.05, 0.04, 0.02),)
    rgb, depth, Kc, T = _dished_plate((0.0, 0.0, 0.38), one, colours=[col], discs=True, domes=True, size=(640, 480),
                                      paint=((0.0, 0.006, (90, 60, 30)),))
    assert len(segment(Observation(rgb, depth, Kc))) == 1


def test_the_instances_do_not_depend_on_the_plate_frames_random_draw(monkeypatch):
    # the plate frame is estimated by RANSAC; its draws differ by a fraction of a degree. The
    # plate's surface under the food used to be refitted from a RANSAC plane of its own, a degree
    # apart between draws on a dished floor: on this frame one draw in four gave six spurious
    # instances along the rim
    import perception.observation as observation

    orig = observation.plate_frame_from_depth
    fr = _frames()["teleoped_above_plate_2"]
    results = []
    for seed in range(4):
        monkeypatch.setattr(observation, "plate_frame_from_depth", lambda depth, K, s=seed: orig(depth, K, s))
        f = score_frame(fr, K)
        results.append((f["found"], f["spurious"], len(f["_inst"])))
    assert len(set(results)) == 1, results
    assert results[0][1] <= 1


def _turned(fr, tmp, flip_v):
    """The frame mirrored left-right (``flip_v`` False) or turned by 180 deg (True): images,
    annotations and intrinsics, written under ``tmp``."""
    import dataclasses

    import cv2

    from perception.bench_real import AnnotatedItem, PlateOutline

    w, h = 640, 480
    fu = lambda u: w - 1 - u  # noqa: E731
    fv = (lambda v: h - 1 - v) if flip_v else (lambda v: v)  # noqa: E731

    def box(b):
        return (fu(b[2]), min(fv(b[1]), fv(b[3])), fu(b[0]), max(fv(b[1]), fv(b[3])))

    rgb, depth = load_rgb(fr.rgb_path)[:, ::-1], cv2.imread(str(fr.depth_path), cv2.IMREAD_UNCHANGED)[:, ::-1]
    if flip_v:
        rgb, depth = rgb[::-1], depth[::-1]
    cv2.imwrite(str(tmp / f"{fr.name}_rgb.png"), np.ascontiguousarray(rgb[..., ::-1]))
    cv2.imwrite(str(tmp / f"{fr.name}_depth.png"), np.ascontiguousarray(depth))
    Kt = K.copy()
    Kt[0, 2] = w - 1 - K[0, 2]
    if flip_v:
        Kt[1, 2] = h - 1 - K[1, 2]
    return dataclasses.replace(
        fr, rgb_path=tmp / f"{fr.name}_rgb.png", depth_path=tmp / f"{fr.name}_depth.png",
        items=tuple(AnnotatedItem(i.name, box(i.bbox_px), (fu(i.center_px[0]), fv(i.center_px[1]))) for i in fr.items),
        plates=tuple(PlateOutline((fu(p.center_px[0]), fv(p.center_px[1])), p.semi_axes_px, p.has_food) for p in fr.plates),
        not_food=tuple((n, box(b)) for n, b in fr.not_food)), Kt


@pytest.mark.parametrize("turn", ["mirrored", "turned_180"])
def test_the_frames_mirrored_or_turned_meet_the_targets_too(turn, tmp_path):
    # nothing in the segmenter may lean on where in the image the plate, the fork or the light
    # is: all nine frames mirrored, or turned by 180 deg (the fork at the top), scored against
    # the targets
    scores = []
    for fr in _frames().values():
        f2, Kt = _turned(fr, tmp_path, turn == "turned_180")
        scores.append(score_frame(f2, Kt))
    s = _summary(scores)
    assert s["recall"] >= 0.85
    assert s["on_fork"] == 0
    assert s["spurious_per_frame"] <= 1.0
    assert s["on_empty_plate"] == 0
    assert s["centre_mm"] <= 10.0
