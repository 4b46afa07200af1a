"""Synthetic plates like the paper's: foods on a plate seen by the robot's D435, with ground truth.

    obs, truth = perception.synthetic.make_plate("hard", seed=3)
    obs, truth = perception.synthetic.load_plate("plate_07")   # one of the fifteen fixed plates

Levels (REPeat, "Food Selection"): simple = 2 items covering ~40 % of the plate, medium = 3 /
~60 %, hard = 5 / ~80 %, foods drawn without repetition from the ten classes.

How a plate is made:
1. Footprints on a 1 mm plate-plane grid grow from random seeds by a competitive growth
   (a weighted Voronoi whose weights are tuned until every item has its area), with a gap of
   3 mm between items; blocks (jello, tofu, cake) are rectangles, slices (banana) discs,
   avocado an ellipse, piles (mash, oatmeal, rice, pasta) irregular blobs.
2. Heights: blocks have flat tops with rounded edges, piles are domes with lumps.
3. Every footprint cell becomes a particle on the food's top surface, and the boundary cells
   get columns of particles down to the plate (the visible walls), coloured with the food's
   texture (:mod:`perception.palette`) and a soft top light.
4. The particles go into an ``mpm.Scene`` (never built: no Taichi) with the plate, and are
   drawn by ``mpm.render`` -- the particle renderer of the simulation -- so a synthetic image
   and a simulated one are made the same way. A second pass with item ids as colours gives
   the ground-truth masks.
5. What the renderer does not draw is composited: the rim top and the table. Then D435-like
   sensor effects: depth noise (sigma 0.8 mm), 1 mm quantisation, dropouts on specular jello
   and a few random holes, RGB noise.

Ground truth labels come from the footprints (centroid, minAreaRect axis and extent, mean
height, volume = sum of heights x cell area, environment, bite size). Plates are regenerated
from their seed at load time; nothing is stored on disk. Ambiguous plates are rejected while
generating: an item's clearance may not fall within +-40 % of the environment margin, and
volumes keep out of +-25 % of the bite-size minimum and footprint lengths out of +-15 % of its
maximum length, so ground-truth labels are not decided
by a millimetre either way (the benchmark measures perception, not threshold luck).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from skills import FOOD_CLASSES, FoodItem, Plate

from . import classifiers
from .errors import SyntheticPlateError
from .footprint import PlateGrid, clearances, min_area_rect
from .observation import D435_K, D435_SIZE, Observation, look_at_pose
from .palette import APPEARANCE, BLOCK_FOODS, texture

LEVELS: dict[str, tuple[int, float]] = {"simple": (2, 0.40), "medium": (3, 0.60), "hard": (5, 0.80)}
#: The fifteen fixed plates: plate_01..05 simple, 06..10 medium, 11..15 hard.
PLATE_NAMES: tuple[str, ...] = tuple(f"plate_{i:02d}" for i in range(1, 16))
PLATE = Plate(radius_m=0.11, rim_height_m=0.02)
RIM_WIDTH_M = 0.008
PLATE_THICKNESS_M = 0.004
GRID = PlateGrid(cell_m=1e-3, half_m=0.12)
GAP_M = 0.003
#: Camera of the observe pose: 0.43 m above the plate, 5 cm towards the robot (-x), looking at
#: the plate centre with the far side (+x) at the top of the image.
CAMERA_EYE_M = (-0.05, 0.0, 0.43)
DEPTH_NOISE_M = 0.0008
TABLE_RGB = (0.55, 0.42, 0.30)
_RANGES_H = {  # (min, max) peak height, m
    "jello": (0.015, 0.025), "tofu": (0.015, 0.025), "red_velvet_cake": (0.02, 0.03),
    "banana": (0.008, 0.014), "avocado": (0.012, 0.02), "mashed_potato": (0.015, 0.025),
    "oatmeal": (0.010, 0.018), "rice": (0.012, 0.022), "spaghetti": (0.010, 0.018),
    "mac_and_cheese": (0.012, 0.02),
}


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """What a synthetic plate really holds.

    Attributes:
        name: plate name ("plate_07") or "" for an unnamed plate.
        level: "simple", "medium" or "hard".
        seed: the generator seed.
        plate: the plate (radius, rim).
        items: one skills.FoodItem per item (plate frame), item_id = index.
        masks: (H, W) bool image mask of each item (the pixels where that item is nearest).
        footprints: (n, n) bool plate-grid footprint of each item (:data:`GRID`).
        heights_m: (n, n) float32 plate-grid height map of all items, m.
        coverage: fraction of the plate surface covered by food.
    """

    name: str
    level: str
    seed: int
    plate: Plate
    items: tuple[FoodItem, ...]
    masks: tuple[np.ndarray, ...]
    footprints: tuple[np.ndarray, ...]
    heights_m: np.ndarray
    coverage: float


def camera_pose() -> np.ndarray:
    """(4, 4) T_plate_camera of the synthetic plates' camera."""
    return look_at_pose(CAMERA_EYE_M, (0.0, 0.0, 0.0), up=(1.0, 0.0, 0.0))


# -- footprints --------------------------------------------------------------------------
def _metric(food: str, u: np.ndarray, v: np.ndarray, aspect: float) -> np.ndarray:
    if food in ("jello", "tofu", "red_velvet_cake"):
        return np.maximum(np.abs(u) / aspect, np.abs(v) * aspect)  # rectangle
    return np.hypot(u / aspect, v * aspect)  # ellipse / disc / blob


def _grow(rng: np.random.Generator, foods: list[str], areas_m2: list[float]) -> list[np.ndarray] | None:
    import cv2

    X, Y = GRID.centers()
    inside = np.hypot(X, Y) <= PLATE.radius_m - GRID.cell_m
    n = len(foods)
    seeds: list[np.ndarray] = []
    for _ in range(200):
        if len(seeds) == n:
            break
        r, a = PLATE.radius_m * 0.72 * math.sqrt(rng.random()), rng.uniform(0, 2 * math.pi)
        s = np.array([r * math.cos(a), r * math.sin(a)])
        if all(np.linalg.norm(s - t) > 0.16 / math.sqrt(n) for t in seeds):
            seeds.append(s)
    if len(seeds) < n:
        return None
    dists = []
    for food, s in zip(foods, seeds, strict=True):
        th = rng.uniform(0, math.pi)
        aspect = 1.0 if food == "banana" else rng.uniform(1.0, 1.5) if food in BLOCK_FOODS else rng.uniform(1.0, 1.3)
        if food == "avocado":
            aspect = rng.uniform(1.3, 1.6)
        dxy0, dxy1 = X - s[0], Y - s[1]
        u = dxy0 * math.cos(th) + dxy1 * math.sin(th)
        v = -dxy0 * math.sin(th) + dxy1 * math.cos(th)
        d = _metric(food, u, v, aspect)
        if food not in BLOCK_FOODS:  # piles: irregular outline
            warp = cv2.GaussianBlur(rng.standard_normal(GRID.shape).astype(np.float32), (0, 0), 12)
            d = d * (1 + 0.9 * warp / (np.abs(warp).max() + 1e-9) * 0.25)
        dists.append(d)
    radii = np.array([math.sqrt(a / math.pi) for a in areas_m2])
    half_gap_cells = GAP_M / 2 / GRID.cell_m
    fps: list[np.ndarray] = []
    for _ in range(30):
        score = np.stack([d / r for d, r in zip(dists, radii, strict=True)])
        owner = np.argmin(score, axis=0)
        claimed = inside & (np.min(score, axis=0) <= 1.0)
        fps = []
        for k in range(n):
            fp = claimed & (owner == k)
            others = claimed & (owner != k)
            if others.any():
                dt = cv2.distanceTransform((~others).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
                fp &= dt > half_gap_cells + 0.5
            num, lab, stats, _ = cv2.connectedComponentsWithStats(fp.astype(np.uint8), connectivity=4)
            if num > 2:  # keep the largest piece
                fp = lab == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
            fps.append(fp)
        got = np.array([f.sum() * GRID.cell_m**2 for f in fps])
        ratio = np.array(areas_m2) / np.maximum(got, GRID.cell_m**2)
        if np.all(np.abs(ratio - 1) < 0.03):
            break
        radii *= np.clip(np.sqrt(ratio), 0.8, 1.25) ** 0.8
    return fps


# -- heights and colours ----------------------------------------------------------------
def _heights(food: str, fp: np.ndarray, peak_m: float, rng: np.random.Generator) -> np.ndarray:
    import cv2

    dist_m = cv2.distanceTransform(np.pad(fp, 1).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1] * GRID.cell_m
    if food in BLOCK_FOODS:
        h = peak_m * np.sqrt(np.clip(dist_m / 0.002, 0, 1))  # flat top, 2 mm rounded edge
    else:
        reach = min(0.02, float(dist_m.max()))
        t = np.clip(dist_m / reach, 0, 1)
        lumps: np.ndarray = cv2.GaussianBlur(rng.standard_normal(fp.shape).astype(np.float32), (0, 0), 3)
        lumps /= np.abs(lumps).max() + 1e-9
        h = peak_m * (1 - (1 - t) ** 2) * (1 + 0.12 * lumps)
    return np.where(fp, np.maximum(h, 0.3e-3), 0.0).astype(np.float32)


def _shade(h: np.ndarray) -> np.ndarray:
    """Soft top-left light on the height field (the renderer has no lighting)."""
    gy, gx = np.gradient(h.astype(np.float64), GRID.cell_m)
    n = np.stack([-gx, -gy, np.ones_like(gx)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    light = np.array([-0.3, 0.3, 1.0]) / np.linalg.norm([-0.3, 0.3, 1.0])
    return (0.82 + 0.18 * np.clip(n @ light, 0, 1) / (light[2])).astype(np.float32)


def _target_areas(rng: np.random.Generator, n: int, coverage: float) -> tuple[list[float], list[bool]]:
    total = coverage * math.pi * PLATE.radius_m**2
    small = [bool(rng.random() < 0.3) for _ in range(n)]
    if all(small):
        small[0] = False
    areas = [rng.uniform(3.0e-4, 6.0e-4) if s else 0.0 for s in small]
    rest = total - sum(areas)
    w = rng.uniform(0.6, 1.4, size=n) * np.array([0.0 if s else 1.0 for s in small])
    for k in range(n):
        if not small[k]:
            areas[k] = float(rest * w[k] / w.sum())
    return areas, small


def _generate(level: str, seed: int):
    rng = np.random.default_rng(seed)
    n, cov = LEVELS[level]
    for _attempt in range(40):
        foods = [str(f) for f in rng.choice(FOOD_CLASSES, size=n, replace=False)]
        areas, small = _target_areas(rng, n, cov + rng.uniform(-0.02, 0.02))
        fps = _grow(rng, foods, areas)
        if fps is None or any(not f.any() for f in fps):
            continue
        heights = []
        ok = True
        for food, fp, s in zip(foods, fps, small, strict=True):
            lo, hi = _RANGES_H[food]
            h = _heights(food, fp, rng.uniform(lo, hi), rng)
            vol = float(h.sum()) * GRID.cell_m**2
            if s:  # a bite-sized piece: scale to a volume well inside the band
                want = rng.uniform(2.0e-6, 1.2e-5)
                h = (h * min(want / vol, 0.03 / max(float(h.max()), 1e-9))).astype(np.float32)
            vol = float(h.sum()) * GRID.cell_m**2
            rows, cols = np.nonzero(fp)
            length = min_area_rect(GRID.cell_xy(rows, cols), GRID.cell_m).length_m
            if (0.75 * classifiers.BITE_MIN_M3 <= vol <= 1.25 * classifiers.BITE_MIN_M3
                    or 0.85 * classifiers.BITE_MAX_LENGTH_M <= length <= 1.15 * classifiers.BITE_MAX_LENGTH_M):
                ok = False
            heights.append(h)
        cl = clearances(list(fps), GRID, PLATE.radius_m,
                        walls=[classifiers.can_be_a_wall(float(h.sum()) * GRID.cell_m**2) for h in heights])
        m = classifiers.ENVIRONMENT_MARGIN_M
        if any(0.6 * m <= min(c) <= 1.4 * m for c in cl):
            ok = False
        if ok:
            return foods, fps, heights, cl
    raise SyntheticPlateError(f"could not generate an unambiguous {level} plate from seed {seed}")  # pragma: no cover


def _particles(foods, fps, heights, rng):
    import cv2

    X, Y = GRID.centers()
    out = []
    for food, fp, h in zip(foods, fps, heights, strict=True):
        rows, cols = np.nonzero(fp)
        r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
        sub = (slice(r0, r1), slice(c0, c1))
        centre = ((rows.mean() - r0), (cols.mean() - c0))
        radius = math.sqrt(fp.sum() / math.pi)
        tex = texture(food, (r1 - r0, c1 - c0), rng, GRID.cell_m, center_cell=centre, radius_cells=radius)
        col = tex * _shade(h[sub])[..., None]
        f = fp[sub]
        top = np.stack([X[sub][f], Y[sub][f], h[sub][f]], -1)
        ctop = col[f]
        edge = f & ~cv2.erode(f.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        walls, cwalls = [], []
        for x, y, z, c in zip(X[sub][edge], Y[sub][edge], h[sub][edge], col[edge], strict=True):
            zs = np.arange(0.5e-3, z, 0.8e-3)
            walls.append(np.stack([np.full_like(zs, x), np.full_like(zs, y), zs], -1))
            cwalls.append(np.repeat(c[None] * 0.85, len(zs), 0))
        pts = np.concatenate([top] + walls) if walls else top
        cols_ = np.concatenate([ctop] + cwalls) if cwalls else ctop
        out.append((pts, np.clip(cols_, 0, 1)))
    return out


def _composite_rim_and_table(obs_rays: np.ndarray, eye: np.ndarray, rgb: np.ndarray, depth: np.ndarray,
                             rng: np.random.Generator) -> None:
    """Fill pixels the renderer left empty with the rim top (z = rim height) or the table."""
    empty = depth <= 0
    rz = obs_rays[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        s_rim = (PLATE.rim_height_m - eye[2]) / rz
        s_tab = (-PLATE_THICKNESS_M - eye[2]) / rz
    hit_rim = eye[None, None, :2] + s_rim[..., None] * obs_rays[..., :2]
    r_rim = np.hypot(hit_rim[..., 0], hit_rim[..., 1])
    rim = empty & (s_rim > 0) & (r_rim >= PLATE.radius_m) & (r_rim <= PLATE.radius_m + RIM_WIDTH_M)
    depth[rim] = s_rim[rim]
    rgb[rim] = 0.90
    # the rim's inner wall (cylinder r = radius, 0 <= z <= rim height), seen from inside
    d2 = obs_rays[..., :2]
    a = np.sum(d2 * d2, -1)
    b = 2 * np.sum(d2 * eye[None, None, :2], -1)
    c = float(eye[:2] @ eye[:2]) - PLATE.radius_m**2
    with np.errstate(invalid="ignore", divide="ignore"):
        s_wall = (-b + np.sqrt(np.maximum(b * b - 4 * a * c, 0))) / (2 * a)
    z_wall = eye[2] + s_wall * rz
    wall = empty & ~rim & (s_wall > 0) & (z_wall >= 0) & (z_wall <= PLATE.rim_height_m)
    depth[wall] = s_wall[wall]
    rgb[wall] = 0.80
    table = empty & ~rim & ~wall & (s_tab > 0)
    depth[table] = s_tab[table]
    grain = 1 + 0.06 * _smooth_rows(rgb.shape[:2], rng)
    rgb[table] = np.clip(np.array(TABLE_RGB)[None] * grain[table][:, None], 0, 1)


def _smooth_rows(shape, rng):
    import cv2

    n = rng.standard_normal(shape).astype(np.float32)
    n = cv2.GaussianBlur(n, (0, 0), sigmaX=9, sigmaY=1)  # wood grain along image x
    return n / (n.std() + 1e-9)


def make_plate(level: str, seed: int, width: int = D435_SIZE[0], height: int = D435_SIZE[1],
               name: str = "") -> tuple[Observation, GroundTruth]:
    """Render a synthetic plate and its ground truth.

    Args:
        level: "simple" (2 items, ~40 % of the plate), "medium" (3, ~60 %) or "hard" (5, ~80 %).
        seed: generator seed (same seed, same plate).
        width, height: image size, px; the D435 intrinsics (fx = fy = 615 px at 640 x 480) are
            scaled with it, so a 160 x 120 image is the same view at a quarter of the resolution.
    Returns:
        (observation, ground truth); the observation's camera_pose is in the plate frame.
    Raises:
        SyntheticPlateError: unknown level.
    """
    import mpm
    from skills.geometry import quat_from_matrix

    if level not in LEVELS:
        raise SyntheticPlateError(f"level {level!r} is not one of {', '.join(LEVELS)}")
    foods, fps, heights, cl = _generate(level, int(seed))
    rng = np.random.default_rng([int(seed), 1])
    parts = _particles(foods, fps, heights, rng)
    s = width / D435_SIZE[0]
    K = D435_K.copy()
    K[0, 0], K[1, 1] = K[0, 0] * s, K[1, 1] * height / D435_SIZE[1]
    K[0, 2], K[1, 2] = (K[0, 2] + 0.5) * s - 0.5, (K[1, 2] + 0.5) * height / D435_SIZE[1] - 0.5
    T = camera_pose()
    cam = mpm.Camera(width, height, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
                     tuple(T[:3, 3]), tuple(quat_from_matrix(T[:3, :3])))
    scene = mpm.Scene(lower=(-0.14, -0.14, -0.02), upper=(0.14, 0.14, 0.08), dx=0.004, seed=int(seed))
    scene.add_plate(PLATE, center=(0.0, 0.0, 0.0), rim_width_m=RIM_WIDTH_M, thickness_m=PLATE_THICKNESS_M)
    bodies = []
    for food, (pts, col), h in zip(foods, parts, heights, strict=True):
        vol = float(h.sum()) * GRID.cell_m**2 / len(pts)
        bodies.append(scene.add_particles(mpm.foods.get(food).material, pts, vol, col, name=food))
    # splat radius: 1.0 mm = 1.4 px at 0.43 m, so each splat covers its 3 x 3 pixel
    # neighbourhood and the 1 mm particle lattice (1.4 px apart) leaves no holes
    radius = 1.0e-3
    rgb, depth = scene.render(cam, radius_m=radius)
    ids = np.zeros((scene.n_particles, 3))
    for k, b in enumerate(bodies):
        ids[b.slice, 0] = (k + 1) / 255.0
    scene.set_colors(ids)
    id_rgb, _ = scene.render(cam, radius_m=radius)
    label = np.where((id_rgb[..., 1] == 0) & (id_rgb[..., 2] == 0), id_rgb[..., 0].astype(np.int32), 0)
    masks = tuple(label == k + 1 for k in range(len(foods)))

    rgbf = rgb.astype(np.float32) / 255.0
    depth = depth.astype(np.float64)
    obs0 = Observation(rgb, depth.astype(np.float32), K, T)
    _composite_rim_and_table(obs0.rays_plate(), T[:3, 3], rgbf, depth, rng)
    # sensor effects
    valid = depth > 0
    depth = depth + rng.normal(0.0, DEPTH_NOISE_M, depth.shape)
    depth = np.round(depth * 1000.0) / 1000.0  # D435 z16 depth unit: 1 mm
    depth[~valid] = 0.0
    for k, food in enumerate(foods):
        if food == "jello":  # specular highlights return no depth
            spec = masks[k] & (rgbf[..., 1] > 0.3)
            depth[spec] = 0.0
    food_px = np.argwhere(label > 0)
    for _ in range(int(rng.integers(1, 4))):
        if len(food_px) == 0:
            break
        cy, cx = food_px[rng.integers(len(food_px))]
        rr = rng.uniform(1.5, 4.0) * s
        yy, xx = np.ogrid[0:height, 0:width]
        depth[(yy - cy) ** 2 + (xx - cx) ** 2 <= rr * rr] = 0.0
    rgbf = rgbf + rng.normal(0.0, 2.0 / 255.0, rgbf.shape)
    rgb8 = (np.clip(rgbf, 0, 1) * 255 + 0.5).astype(np.uint8)
    obs = Observation(rgb8, depth.astype(np.float32), K, T)

    items = []
    m = classifiers.ENVIRONMENT_MARGIN_M
    for k, (food, fp, h, c) in enumerate(zip(foods, fps, heights, cl, strict=True)):
        rows, cols = np.nonzero(fp)
        xy = GRID.cell_xy(rows, cols)
        rect = min_area_rect(xy, GRID.cell_m)
        vol = float(h.sum()) * GRID.cell_m**2
        cen = xy.mean(axis=0)
        items.append(FoodItem(
            food_class=food, centroid_m=(float(cen[0]), float(cen[1]), 0.0), major_axis_rad=rect.angle_rad,
            extent_m=(rect.length_m, rect.width_m), height_m=float(h[fp].mean()), volume_m3=vol,
            environment=classifiers.environment(c[0], c[1], m), bite_sized=classifiers.bite_sized(vol, rect.length_m), item_id=k,
        ))
    hm = np.sum(heights, axis=0).astype(np.float32)
    for a in (hm, *masks, *fps):
        a.setflags(write=False)
    cover = float(sum(f.sum() for f in fps) * GRID.cell_m**2 / (math.pi * PLATE.radius_m**2))
    return obs, GroundTruth(name, level, int(seed), PLATE, tuple(items), masks, tuple(fps), hm, cover)


def plate_level(name: str) -> str:
    """Level of a fixed plate: plate_01..05 simple, 06..10 medium, 11..15 hard."""
    if name not in PLATE_NAMES:
        raise SyntheticPlateError(f"unknown plate {name!r}; the fixed plates are plate_01 .. plate_15")
    i = int(name.split("_")[1])
    return ("simple", "medium", "hard")[(i - 1) // 5]


@lru_cache(maxsize=16)
def load_plate(name: str, width: int = D435_SIZE[0], height: int = D435_SIZE[1]) -> tuple[Observation, GroundTruth]:
    """One of the fifteen fixed plates (regenerated from its seed; cached per process)."""
    level = plate_level(name)
    return make_plate(level, seed=1000 + int(name.split("_")[1]), width=width, height=height, name=name)


@dataclass(frozen=True)
class Box:
    """A box-shaped food for :func:`analytic_plate`: footprint centre (x, y) m, size (length,
    width) m along its yaw (rad), height m."""

    food: str
    center_m: tuple[float, float]
    size_m: tuple[float, float]
    height_m: float
    yaw_rad: float = 0.0


def analytic_plate(boxes: list[Box], width: int = 128, height: int = 96, eye_m=(0.0, 0.0, 0.40),
                   plate: Plate = PLATE, with_plate: bool = True) -> tuple[Observation, tuple[np.ndarray, ...]]:
    """Exact ray-cast of flat-coloured boxes on a plate (no particles, no noise): for unit tests.

    The camera looks straight down from ``eye_m`` with plate +x at the image top; the D435
    intrinsics are scaled to ``width`` x ``height``. Returns the observation and each box's
    image mask. ``with_plate=False`` leaves only the table (4 mm below the plate plane level).
    """
    eye = np.asarray(eye_m, dtype=float)
    T = look_at_pose(eye, eye - [0.0, 0.0, 1.0], up=(1.0, 0.0, 0.0))
    s = width / D435_SIZE[0]
    K = np.array([[615.0 * s, 0, (320.0 + 0.5) * s - 0.5], [0, 615.0 * height / 480, (240.0 + 0.5) * height / 480 - 0.5], [0, 0, 1]])
    obs0 = Observation(np.zeros((height, width, 3), np.uint8), np.zeros((height, width), np.float32), K, T)
    rays = obs0.rays_plate()
    with np.errstate(divide="ignore", invalid="ignore"):
        s_plate = -eye[2] / rays[..., 2]
        s_table = (-PLATE_THICKNESS_M - eye[2]) / rays[..., 2]
    hit = eye + s_plate[..., None] * rays
    on_plate = with_plate & (np.hypot(hit[..., 0], hit[..., 1]) <= plate.radius_m)
    depth = np.where(on_plate, s_plate, s_table)
    rgb = np.where(on_plate[..., None], np.array([0.92, 0.92, 0.90]), np.array(TABLE_RGB))
    if with_plate:  # the rim's top
        with np.errstate(divide="ignore", invalid="ignore"):
            s_rim = (plate.rim_height_m - eye[2]) / rays[..., 2]
        hr = eye + s_rim[..., None] * rays
        r_rim = np.hypot(hr[..., 0], hr[..., 1])
        rim = (r_rim >= plate.radius_m) & (r_rim <= plate.radius_m + RIM_WIDTH_M) & (s_rim > 0)
        depth = np.where(rim, s_rim, depth)
        rgb[rim] = 0.90
    ids = np.zeros((height, width), np.int32)
    for k, b in enumerate(boxes):
        c, sn = math.cos(b.yaw_rad), math.sin(b.yaw_rad)
        R = np.array([[c, -sn], [sn, c]])
        o = np.array([*(R.T @ (eye[:2] - np.asarray(b.center_m))), eye[2]])
        d = np.concatenate([rays[..., :2] @ R, rays[..., 2:]], -1)
        lo = np.array([-b.size_m[0] / 2, -b.size_m[1] / 2, 0.0])
        hi = np.array([b.size_m[0] / 2, b.size_m[1] / 2, b.height_m])
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (lo - o) / d, (hi - o) / d
        tmin = np.nanmax(np.minimum(t1, t2), -1)
        tmax = np.nanmin(np.maximum(t1, t2), -1)
        hitb = (tmax >= tmin) & (tmin > 0) & (tmin < depth)
        depth = np.where(hitb, tmin, depth)
        rgb[hitb] = APPEARANCE[b.food].base
        ids[hitb] = k + 1
    rgb8 = (np.clip(rgb, 0, 1) * 255 + 0.5).astype(np.uint8)
    obs = Observation(rgb8, depth.astype(np.float32), K, T)
    return obs, tuple(ids == k + 1 for k in range(len(boxes)))
