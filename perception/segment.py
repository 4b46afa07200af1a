"""Food instances in an RGB-D observation, by classical vision (OpenCV, no weights).

Pipeline:
1. Plate: RANSAC plane fit to the depth points near the plate (the camera pose puts the plate
   frame's z = 0 plane close to the true one), least-squares refit on the inliers; the plate's
   radius is the 99.5th percentile of the inliers' distance from the plate axis. When the pose
   was estimated from the depth (a real camera, :mod:`perception.plate_frame`), the plate's own
   outline bounds the region, and heights are taken above the plate's surface (a surface of
   revolution fitted to it, :func:`_surface`: real plates are dished and their slopes rise;
   per ring it is taken from the pixels of the plate's own colour where the ring has enough of
   them, since food may cover most of a ring).
2. Food pixels: inside the plate, height above its surface > 3 mm (4 sigma of D435 noise at
   0.4 m) and > 2.5 times the plate's own measured height noise, more on a steep rim; or > 1 mm
   where the colour differs clearly from the plate's on its flat part (flat, coloured food).
   Nothing above :data:`FOOD_MAX_HEIGHT_M` (the fork, cables near the lens), and nothing thinner
   than :data:`CORE_WIDTH_M` unless it joins something wider (tines, a cable, glaze specks).
3. Depth holes (no return) inside the plate join the food instance that surrounds them
   (:func:`_attach_holes`), so an item with a specular patch keeps its full mask; holes shared
   with the plate or between two items are left out (they would join them).
4. Instances: connected components of food pixels. Those of the known foods' colours
   (:func:`_palette_like`) are cut along occlusion edges first: where the depth jumps by more
   than 8 mm between neighbouring pixels, a nearer item hides the gap in front of a farther one
   (a gap of 3 mm seen 15 degrees off the optical axis is a 12 mm jump along the ray, while a
   steep wall seen that way steps < 6 mm per pixel); components holding several colours are
   then split by colour (:func:`_split_by_colour`). Foods of no known colour (toys, foods of
   no class, on real frames) are split along colour edges and height valleys instead
   (:func:`_split_by_edges`); pieces of one item are joined again unless a valley or a step
   of height lies between them (one item lying on another). Instances smaller than
   ``min_area_m2``, thin arcs of a real plate's relief (its rim, the step of its floor:
   :func:`_rim_arc`) and thin strands (a cable: :func:`_strand`) are dropped.
5. Class: nearest colour/texture prototype (:mod:`perception.foodclass`).

Touching items of the same colour merge into one instance (the paper's failure case 3:
white rice against the cream of a red velvet cake); items separated by a sliver of plate, or
of different colours, are separated.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from skills import Plate

from .errors import InstanceError, PlateNotFoundError
from .foodclass import Prototypes, features, highpass, palette_prototypes, to_lab
from .observation import Observation

FOOD_HEIGHT_M = 0.003
COLOUR_FOOD_HEIGHT_M = 0.001
COLOUR_DELTA_E = 25.0
PLANE_INLIER_M = 0.0025


@dataclass(frozen=True, eq=False)
class Instance:
    """One food instance.

    Attributes:
        mask: (H, W) bool, the item's pixels (depth holes inside it included).
        label: food class (skills.FOOD_CLASSES) or an open-vocabulary label.
        confidence: in [0, 1].
        source: which segmenter produced it ("classical", "grounded_sam", ...).
    """

    mask: np.ndarray
    label: str
    confidence: float = 1.0
    source: str = "classical"

    def __post_init__(self) -> None:
        m = np.asarray(self.mask)
        if m.ndim != 2 or m.dtype != bool:
            raise InstanceError(f"Instance.mask must be a (H, W) bool array, got {m.dtype} {m.shape}")
        if not 0.0 <= float(self.confidence) <= 1.0:
            raise InstanceError(f"Instance.confidence = {self.confidence} must be in [0, 1]")

    @property
    def area_px(self) -> int:
        return int(self.mask.sum())

    @property
    def touches_border(self) -> bool:
        m = self.mask
        return bool(m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any())


@dataclass(frozen=True, eq=False)
class PlateEstimate:
    """The plate as found in an observation (plate frame).

    Attributes:
        normal: (3,) unit normal of the fitted plate plane (z up).
        offset_m: plane offset: a point p is on the plane when normal . p + offset_m = 0.
        radius_m: radius of the flat surface, m.
        inliers: (H, W) bool, pixels on the plane.
        region: (H, W) bool, pixels whose surface point lies over the plate disc.
        height_m: (H, W) float32, height of each pixel's point above the plate's surface, m (0
            where invalid): above the plane, less ``surface_m``.
        surface_m: (H, W) float32, height of the plate's own surface above the plane under each
            pixel, m (0 on a flat plate; a dished plate's slope rises towards its rim).
        noise_m: robust standard deviation of the plate's heights about its surface, m.
        depth_m: median camera depth of the plate's inlier pixels, m (the scale of a pixel there).
    """

    normal: np.ndarray
    offset_m: float
    radius_m: float
    inliers: np.ndarray
    region: np.ndarray
    height_m: np.ndarray
    surface_m: np.ndarray | None = None
    noise_m: float = 0.0
    depth_m: float = 0.43

    def metres_per_px(self, obs: Observation) -> float:
        """Side of one pixel's footprint at the plate, m."""
        return self.depth_m / obs.fx

    def heights(self, points_m: np.ndarray) -> np.ndarray:
        """Heights (...,) of plate-frame points (..., 3) above the plane, m."""
        return np.asarray(points_m) @ self.normal + self.offset_m


def _fit_plane(p: np.ndarray) -> tuple[np.ndarray, float]:
    c = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - c, full_matrices=False)
    n = vt[2]
    if n[2] < 0:
        n = -n
    return n, -float(n @ c)


def _ransac_level_plane(pts: np.ndarray, seed: int) -> tuple[np.ndarray, float]:
    """The plane (unit normal n, offset d: n . p + d = 0) with the most of ``pts`` (N, 3) within
    0.6 PLANE_INLIER_M, among 80 drawn through three points and within 10 deg of level."""
    rng = np.random.default_rng(seed)
    sub = pts[rng.choice(len(pts), size=min(len(pts), 4000), replace=False)]
    hyps: list[tuple[np.ndarray, float, int]] = []
    for _ in range(80):
        a, b, c = sub[rng.choice(len(sub), 3, replace=False)]
        n = np.cross(b - a, c - a)
        if np.linalg.norm(n) < 1e-12:
            continue
        n = n / np.linalg.norm(n)
        if abs(n[2]) < math.cos(math.radians(10)):  # the camera pose puts the plate level within a few degrees
            continue
        if n[2] < 0:
            n = -n
        hyps.append((n, -float(n @ a), int(np.sum(np.abs((sub - a) @ n) < 0.6 * PLANE_INLIER_M))))
    if not hyps:
        raise PlateNotFoundError("no plate: no level plane among the depth points")
    n, d, _ = max(hyps, key=lambda h: h[2])
    return n, d


def detect_plate(obs: Observation, plate: Plate | None = None, seed: int = 0) -> PlateEstimate:
    """Find the plate plane and disc.

    Args:
        obs: the observation (camera_pose in the plate frame).
        plate: nominal plate (radius used to pick candidate points when the pose was given);
            default skills.Plate(). When the pose was estimated from the depth
            (``obs.plate_frame``), the plate's own outline radius is used instead.
        seed: RANSAC seed of the plane with a given pose (an estimated frame's plane is refined
            from the frame's own level, with no draw).
    Raises:
        PlateNotFoundError: no plane with enough support near the nominal plate.
    """
    plate = plate or Plate()
    frame = obs.plate_frame
    outer_m = float(frame.radius_m) if frame is not None else plate.radius_m
    H, W = obs.height, obs.width
    valid = obs.valid
    P = obs.points_plate()
    r = np.hypot(P[..., 0], P[..., 1])
    # candidates: inside the flat surface, 5 mm off the rim (the rim's inner wall rises there)
    cand = valid & (np.abs(P[..., 2]) < 0.03) & (r < outer_m - 0.005)
    need = max(30, int(0.01 * H * W))
    if int(cand.sum()) < need:
        raise PlateNotFoundError(f"no plate: {int(cand.sum())} depth points near the plate plane, need >= {need}")
    pts = P[cand]
    # Flat food tops (a tofu block) are planes too: the plate is the LOWEST well-supported
    # level, since food lies on it. Find it in a 1 mm histogram of heights, then fit near it.
    hist, edges = np.histogram(pts[:, 2], bins=np.arange(-0.03, 0.0305, 0.001))
    sm = np.convolve(hist, np.ones(3), mode="same")
    lowest = int(np.argmax(sm >= 0.25 * sm.max()))
    lo_k = lowest + int(np.argmax(sm[lowest:lowest + 4]))
    z0 = 0.5 * (edges[lo_k] + edges[lo_k + 1])
    pts = pts[np.abs(pts[:, 2] - z0) < 0.005]
    if len(pts) < need:
        raise PlateNotFoundError(f"no plate: {len(pts)} depth points at the plate level, need >= {need}")
    if frame is not None:
        # the estimated frame is level with the plate's floor: start from its level and refine.
        # A RANSAC draw here picked a different near-plane of a dished floor for each seed (or
        # each 180 deg turn of the image), a degree apart, and the rim's surface with it
        n, d = np.array([0.0, 0.0, 1.0]), -float(z0)
    else:
        n, d = _ransac_level_plane(pts, seed)
    for _ in range(2):  # least squares on the inliers, twice (the second with the refined plane)
        inl = np.abs(pts @ n + d) < 0.6 * PLANE_INLIER_M
        n, d = _fit_plane(pts[inl])
    # The bottoms of food walls and the skirts of piles are within millimetres of the plate
    # too, and all on the camera's side of each item: they tilt the fit. Refit away from
    # everything that rises above the plate (food dilated by 7 px).
    import cv2

    for _ in range(2):
        h = np.where(valid, P @ n + d, 0.0)
        high = (valid & (h > FOOD_HEIGHT_M)).astype(np.uint8)
        near_food = cv2.dilate(high, np.ones((15, 15), np.uint8)).astype(bool)
        sel = cand & ~near_food & (np.abs(h) < 0.6 * PLANE_INLIER_M)
        if sel.sum() < max(30, need // 4):
            break
        n, d = _fit_plane(P[sel])
    h = np.where(valid, P @ n + d, 0.0).astype(np.float32)
    inliers = valid & (np.abs(h) < PLANE_INLIER_M) & (r < outer_m + 0.005)
    if int(inliers.sum()) < need:
        raise PlateNotFoundError(f"no plate: the best plane has {int(inliers.sum())} inlier pixels, need >= {need}")
    radius = float(np.percentile(r[inliers], 99.5))
    if radius < 0.25 * plate.radius_m:
        raise PlateNotFoundError(f"no plate: the plane found is only {radius * 1000:.0f} mm across")
    # pixels without depth: where their ray meets the plane
    o = obs.camera_position_m
    rays = obs.rays_plate()
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -(o @ n + d) / (rays @ n)
    hit = o + s[..., None] * rays
    xy = np.where(valid[..., None], P[..., :2], hit[..., :2])
    rxy = np.hypot(xy[..., 0], xy[..., 1])
    if frame is None:
        # food must lie inside the flat surface: the rim's inner wall (at r = radius, up to the
        # rim height) is "above the plane" too, so keep 1.5 mm off it
        region = rxy <= radius - 0.0015
    else:
        # a real plate's floor is dished and its slope rises to the outline found: food may lie
        # on the slope, so the region reaches the outline, and heights are taken above the
        # plate's own surface (:func:`_surface`), not above the floor's plane
        region = rxy <= outer_m - RIM_MARGIN_M
    region &= np.where(valid, True, s > 0)
    if frame is None:  # a given pose: the nominal plate, flat inside its rim
        surface = np.zeros(h.shape, np.float32)
    else:
        # what stands higher than any plate's rim (the fork, cables and the camera's housing
        # near the lens) is no part of the plate's surface
        # where food covers most of a ring, a low percentile of all its heights is the food's:
        # the ring's pixels of the plate's own colour say where its surface is
        lab = to_lab(obs.rgb)
        ref = np.median(lab[inliers & ~near_food] if (inliers & ~near_food).sum() >= need // 4 else lab[inliers], axis=0)
        like = (np.hypot(lab[..., 1] - ref[1], lab[..., 2] - ref[2]) < PLATE_AB_TOL) & (np.abs(lab[..., 0] - ref[0]) < PLATE_L_TOL)
        surface = _surface(xy, h, valid & region & (h < SURFACE_MAX_M), outer_m, like)
    above = (h - surface).astype(np.float32)
    # the plate's own height noise: the residual of its surface away from anything above it
    # (a RealSense at 0.3-0.4 m over glazed plates: 0.8-2.1 mm; a simulated D435: ~0.75 mm)
    high = (valid & region & (above > FOOD_HEIGHT_M)).astype(np.uint8)
    plain = valid & region & ~cv2.dilate(high, np.ones((15, 15), np.uint8)).astype(bool) & (np.abs(above) < 0.01)
    noise = 0.0
    if int(plain.sum()) >= 100:
        a = above[plain]
        noise = float(1.4826 * np.median(np.abs(a - np.median(a))))
    return PlateEstimate(n, d, radius, inliers, region, above, surface.astype(np.float32), noise,
                         float(np.median(obs.depth[inliers])))


#: The region of an estimated plate frame stops this far inside the plate's outline, m (the top of
#: its rim; what lies on the rim is not on the plate).
RIM_MARGIN_M = 0.008
#: A plate's (or a bowl's) surface rises at most this far above its floor, m.
SURFACE_MAX_M = 0.05
#: Radial bin of the plate's surface profile, m, and the percentile of a ring's heights taken
#: for the surface (food covers much of some rings, but a plate's surface shows in each).
PROFILE_BIN_M = 0.0025
PROFILE_QUANTILE = 25.0
#: A pixel is of the plate's own colour within these CIELAB distances of the floor's median:
#: chroma (a*, b*) and lightness (the rim's slope is shaded, its glaze shines).
PLATE_AB_TOL = 15.0
PLATE_L_TOL = 40.0
#: A point within this distance of the surface is the plate's, when the axis is refitted, m.
SURFACE_FIT_M = 0.003


def _profile(rr: np.ndarray, zz: np.ndarray, nb: int, like: np.ndarray) -> np.ndarray:
    """(nb,) surface height per ring: a low percentile (of the ring's plate-coloured points,
    ``like``, where it has enough of them), never falling outwards up to the rim's crest (a
    dish, not a dome; food in the middle cannot raise the rings outside it)."""
    idx = np.minimum((rr / PROFILE_BIN_M).astype(np.int64), nb - 1)
    order = np.argsort(idx, kind="stable")
    idx, zs, ls = idx[order], zz[order], like[order]
    starts = np.searchsorted(idx, np.arange(nb + 1))
    q = np.full(nb, np.nan)
    for k in range(nb):
        lo, hi = starts[k], starts[k + 1]
        if hi - lo >= 20:
            own = zs[lo:hi][ls[lo:hi]]
            q[k] = np.percentile(own if own.size >= 20 else zs[lo:hi], PROFILE_QUANTILE)
    fin = np.isfinite(q)
    if not fin.any():
        return np.zeros(nb)
    q = np.interp(np.arange(nb), np.nonzero(fin)[0], q[fin])
    # outside its crest (the highest ring of the outer half) a rim falls away to the table
    crest = nb // 2 + int(np.argmax(q[nb // 2:]))
    prof = q.copy()
    prof[:crest + 1] = np.minimum.accumulate(q[:crest + 1][::-1])[::-1]
    return np.maximum(prof, 0.0)


def _surface(xy: np.ndarray, h: np.ndarray, sel: np.ndarray, outer_m: float, like: np.ndarray) -> np.ndarray:
    """(H, W) height of the plate's own surface under each pixel, m, above the fitted plane.

    A real plate's floor is dished and its slope rises to the rim: heights above the floor's
    plane count the slope as food. The surface is one of revolution, z = g(|xy - c|) + a x + b y
    + d: a profile g per ring (:func:`_profile`) about an axis c, tilted by (a, b) (the plate
    frame's centre and level are estimates, a few mm and a degree off, and on a rim's slope
    that is millimetres of height). The profile and the axis are refitted in turn on the points
    near the surface. It is never below the plane (the floor).
    """
    if int(sel.sum()) < 200:
        return np.zeros(h.shape, np.float32)
    step = max(1, int(np.sqrt(sel.sum() / 20000)))
    sub = np.zeros_like(sel)
    sub[::step, ::step] = True
    pts = sel & sub
    x, y, z, lk = xy[..., 0][pts], xy[..., 1][pts], h[pts], like[pts]
    nb = int(outer_m / PROFILE_BIN_M) + 2
    c = np.zeros(2)
    tilt = np.zeros(3)
    for _ in range(4):
        dx, dy = x - c[0], y - c[1]
        rr = np.hypot(dx, dy)
        zz = z - (tilt[0] * x + tilt[1] * y + tilt[2])
        prof = _profile(rr, zz, nb, lk)
        g = np.interp(rr / PROFILE_BIN_M, np.arange(nb), prof)
        dg = np.gradient(prof)[np.minimum((rr / PROFILE_BIN_M).astype(np.int64), nb - 1)] / PROFILE_BIN_M
        res = zz - g
        near = np.abs(res) < SURFACE_FIT_M
        if near.sum() < 100:
            break
        rs = np.maximum(rr, 1e-6)
        # res ~ a x + b y + d - g'(r) (dx/r) dcx - g'(r) (dy/r) dcy   (linearised in the axis)
        A = np.stack([x, y, np.ones_like(x), -dg * dx / rs, -dg * dy / rs], 1)[near]
        sol = np.linalg.lstsq(A, res[near], rcond=None)[0]
        tilt += sol[:3]
        c += np.clip(sol[3:], -0.005, 0.005)
    dx, dy = xy[..., 0] - c[0], xy[..., 1] - c[1]
    rr = np.hypot(dx, dy)
    zz = z - (tilt[0] * x + tilt[1] * y + tilt[2])
    prof = _profile(np.hypot(x - c[0], y - c[1]), zz, nb, lk)
    surf = np.interp(rr / PROFILE_BIN_M, np.arange(nb), prof) + tilt[0] * xy[..., 0] + tilt[1] * xy[..., 1] + tilt[2]
    return np.maximum(surf, 0.0).astype(np.float32)


#: Food is at most this tall above the plate, m: what is higher (the fork and its collar, the
#: camera's own housing, a hand) is not on the plate.
FOOD_MAX_HEIGHT_M = 0.08
#: Food rises at least this many times the plate's height noise above it (and FOOD_HEIGHT_M).
NOISE_SIGMAS = 2.5
#: On a sloping surface (a rim) food must rise this much more per unit of slope, m.
SLOPE_ALLOWANCE_M = 0.006
#: Below this slope the plate is flat (colour alone can mark a flat food there).
FLAT_SLOPE = 0.2
#: A pixel brighter than the plate by GLARE_DL (L*) and less saturated by GLARE_DCHROMA (C*ab)
#: may be a highlight on it.
GLARE_DL = 10.0
GLARE_DCHROMA = 10.0
#: The smallest food is at least this wide, m: thinner things above the plate (tines, a cable,
#: specks of the plate's glaze, glare rims) are kept only where they join something this wide.
CORE_WIDTH_M = 0.004


def _wide_part(mask: np.ndarray, width_m: float, m_per_px: float) -> np.ndarray:
    """(H, W) bool: the pixels of ``mask`` inside a disc ``width_m`` across that fits in it
    (``mask`` itself when that disc is under 2 px)."""
    import cv2

    k = max(1, int(round(width_m / m_per_px)))
    if k < 2:
        return mask
    return cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN,
                            cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))).astype(bool)


def _holes(obs: Observation, est: PlateEstimate) -> np.ndarray:
    """(H, W) bool: the plate's pixels without depth that may belong to food (not the utensil's)."""
    holes = est.region & ~obs.valid
    return holes if obs.utensil_mask is None else holes & ~obs.utensil_mask


def food_mask(obs: Observation, est: PlateEstimate, min_width_m: float = CORE_WIDTH_M) -> np.ndarray:
    """(H, W) bool: valid pixels that are food (above the plate or coloured unlike it).

    Food is as wide as :data:`CORE_WIDTH_M` somewhere: thinner parts are kept where they join
    such a core (a noodle's strand on its pile), alone they are not food. Pixels of the
    observation's ``utensil_mask`` are never food.
    """
    import cv2

    h = est.height_m
    on = est.region & obs.valid & (h + (0.0 if est.surface_m is None else est.surface_m) < FOOD_MAX_HEIGHT_M)
    if obs.utensil_mask is not None:  # the robot's own fork, where the camera mount says it is
        on &= ~obs.utensil_mask
    thr = np.full(h.shape, max(FOOD_HEIGHT_M, NOISE_SIGMAS * est.noise_m), np.float32)
    flat = np.ones(h.shape, bool)
    if est.surface_m is not None and est.surface_m.any():
        # on a steep rim depth is noisier and a small error of the surface's axis is millimetres
        # of height: food there must rise further (toy foods and mounds pushed against a rim do)
        m_per_px = est.metres_per_px(obs)
        gx = cv2.Sobel(est.surface_m, cv2.CV_32F, 1, 0, ksize=3) / (8 * m_per_px)
        gy = cv2.Sobel(est.surface_m, cv2.CV_32F, 0, 1, ksize=3) / (8 * m_per_px)
        slope = np.hypot(gx, gy)
        thr = thr + SLOPE_ALLOWANCE_M * slope
        flat = slope < FLAT_SLOPE
    mask = on & (h > thr)
    if est.inliers.any():
        lab = to_lab(obs.rgb)
        ref = np.median(lab[est.inliers], axis=0)
        de = np.linalg.norm(lab - ref, axis=-1)
        # a highlight adds the light's colour to the plate's: brighter and less saturated than
        # the plate, at its height; colour alone does not make it food (white food on a coloured
        # plate rises above it and is found by its height)
        chroma, ref_chroma = np.hypot(lab[..., 1], lab[..., 2]), math.hypot(float(ref[1]), float(ref[2]))
        glare = (lab[..., 0] > ref[0] + GLARE_DL) & (chroma < ref_chroma - GLARE_DCHROMA)
        mask |= on & flat & ~glare & (h > COLOUR_FOOD_HEIGHT_M) & (de > COLOUR_DELTA_E)
    core = _wide_part(mask, min_width_m, est.metres_per_px(obs))
    if core is not mask:
        num, cc = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
        keep = np.zeros(num, bool)
        keep[np.unique(cc[core.astype(bool)])] = True
        keep[0] = False
        mask = keep[cc]
    return mask


@dataclass(frozen=True)
class SegmentConfig:
    """Knobs of the classical segmenter.

    Attributes:
        min_area_px: smallest instance kept, valid pixels (1 keeps single pixels, with the two
            limits below at 0).
        min_area_m2: smallest instance kept, m^2 of the plate seen (a bite's footprint is
            larger; what is smaller is a fragment, a speck or a tine).
        min_width_m: food is this wide somewhere (:data:`CORE_WIDTH_M`).
        plate: nominal plate.
        prototypes: colour/texture prototypes; None -> painted from the palette at the
            observation's pixel footprint (for a Sim2Real render, drawn from particles at its
            ``particle_spacing_m``: :func:`perception.sim2real.rendered_prototypes`).
    """

    min_area_px: int = 30
    min_area_m2: float = 1.0e-4
    min_width_m: float = 0.004
    plate: Plate = field(default_factory=Plate)
    prototypes: Prototypes | None = None


def segment(obs: Observation, config: SegmentConfig | None = None) -> list[Instance]:
    """Food instances of an observation, largest first.

    Returns an empty list when there is no plate or no food on it (never raises for those).
    """
    import cv2

    cfg = config or SegmentConfig()
    try:
        est = detect_plate(obs, cfg.plate)
    except PlateNotFoundError:
        return []
    food = food_mask(obs, est, cfg.min_width_m)
    cut = _occlusion_cut(obs.depth, food)
    num, lab = cv2.connectedComponents((food & ~cut).astype(np.uint8), connectivity=4)
    lab = _reattach(lab, cut & food, obs.depth)
    lab = _attach_holes(lab, _holes(obs, est))
    if num <= 1:
        return []
    counts = np.bincount(lab[food], minlength=num)
    keep = [k for k in range(1, num) if counts[k] >= max(1, cfg.min_area_px)]
    if not keep:
        return []
    protos = cfg.prototypes
    if protos is None:
        zc = est.depth_m
        if obs.particle_spacing_m is None:
            protos = palette_prototypes(round(zc / obs.fx, 5))
        else:  # a Sim2Real render: compare with foods drawn from particles the same way
            from .sim2real import rendered_prototypes

            protos = rendered_prototypes(round(zc / obs.fx, 5), round(obs.particle_spacing_m, 5))
    labimg = to_lab(obs.rgb)
    hp = highpass(labimg[..., 0])
    m_per_px = est.metres_per_px(obs)
    pix_d = _pixel_distances(labimg, hp, protos)
    # Foods of the known colours are cut at occlusion edges first, then split by the palette.
    # Other foods (toys, foods of no class) are split by their edges (colour, valleys) as a
    # whole: the sides of a tall round item step more than OCCLUSION_STEP_M between pixels all
    # round, and the cut would band it into rings.
    whole_n, whole = cv2.connectedComponents(food.astype(np.uint8), connectivity=4)
    whole = _attach_holes(whole, _holes(obs, est))
    other = np.zeros(whole_n, bool)
    for w in range(1, whole_n):
        wm = whole == w
        other[w] = int((wm & food).sum()) >= max(1, cfg.min_area_px) and not _palette_like(wm & food, pix_d)
    jobs: list[tuple[np.ndarray, bool]] = [(whole == w, False) for w in range(1, whole_n) if other[w]]
    jobs += [(lab == k, True) for k in keep if not other[np.bincount(whole[lab == k]).argmax()]]
    out = []
    for comp, palette in jobs:
        def union_distance(m: np.ndarray) -> tuple[str, float]:
            label, _, d = protos.classify(features(obs.rgb, m & obs.valid if (m & obs.valid).any() else m, labimg, hp))
            return label, float(d.min())

        if palette:
            pieces = _split_by_colour(comp, pix_d, max(1, cfg.min_area_px), union_distance, labimg)
        else:
            pieces = _split_by_edges(comp, obs.rgb, est.height_m, obs.valid, m_per_px)
        for m in pieces:
            f = features(obs.rgb, m & obs.valid if (m & obs.valid).any() else m, labimg, hp)
            label, conf = protos.label(f)
            out.append(Instance(m, label, conf))
    out = _absorb_patches(out)
    min_px = cfg.min_area_m2 / (m_per_px * m_per_px)
    out = [i for i in out if i.area_px >= min_px]
    if obs.plate_frame is not None:
        # judged on the whole and on its wide part: a thin cable or tine joined to an arc of the
        # plate's relief is carried by it, not food either
        wide = _wide_part(food, cfg.min_width_m, m_per_px) & obs.valid
        R, h = obs.plate_frame.radius_m, est.height_m
        out = [i for i in out if not (_rim_arc(i.mask & obs.valid, obs, R, h) or _rim_arc(i.mask & wide, obs, R, h)
                                      or _strand(i.mask, m_per_px))]
    out.sort(key=lambda i: -i.area_px)
    return out


#: An instance along the plate's outer part (beyond RIM_ARC_RADIUS of its radius) that is at
#: most RIM_ARC_WIDTH_M across radially and RIM_ARC_ASPECT times longer along the rim is the
#: rim itself (its inner wall seen at a tilt, a bowl's wall, glare along it), not food: food
#: against the rim is about as long as it is wide. A band up to twice as wide is the rim too
#: when it runs RIM_BAND_ASPECT times its width along it (a shaded slope a third of the way
#: round the plate).
RIM_ARC_RADIUS = 0.6
RIM_ARC_WIDTH_M = 0.012
RIM_ARC_ASPECT = 3.0
RIM_BAND_ASPECT = 8.0
#: Nearer the centre, a thin arc concentric with the plate is the step of its floor or a ring in
#: its glaze (with the glare along it) when it barely rises: its median height is below this, m.
FLOOR_ARC_HEIGHT_M = 0.006


def _rim_arc(m: np.ndarray, obs: Observation, radius_m: float, height: np.ndarray) -> bool:
    """Whether instance pixels ``m`` (valid depth) are an arc of the plate's own relief."""
    if int(m.sum()) < 10:
        return False
    P = obs.points_plate()[m]
    r = np.hypot(P[:, 0], P[:, 1])
    r5, r50, r95 = np.percentile(r, [5, 50, 95])
    th = np.arctan2(P[:, 1], P[:, 0])
    c = math.atan2(float(np.sin(th).mean()), float(np.cos(th).mean()))
    dth = np.angle(np.exp(1j * (th - c)))
    t5, t95 = np.percentile(dth, [5, 95])
    width, length = r95 - r5, r50 * (t95 - t5)
    arc = width <= RIM_ARC_WIDTH_M and length >= RIM_ARC_ASPECT * max(width, 1e-4)
    if r50 < RIM_ARC_RADIUS * radius_m:
        return bool(arc and float(np.median(height[m])) < FLOOR_ARC_HEIGHT_M)
    band = width <= 2 * RIM_ARC_WIDTH_M and length >= RIM_BAND_ASPECT * max(width, 1e-4)
    return bool(arc or band)


#: An instance nowhere wider than STRAND_WIDTH_M and STRAND_ASPECT times longer than that is a
#: cable, a straw or a utensil's handle lying over the plate (with what it touches), not a bite.
STRAND_WIDTH_M = 0.006
STRAND_ASPECT = 8.0


def _strand(m: np.ndarray, m_per_px: float) -> bool:
    """Whether mask ``m`` is a thin strand: its widest point (twice the largest inscribed
    radius) under STRAND_WIDTH_M and its longest outline's minimum-area box STRAND_ASPECT times
    longer."""
    import cv2

    dist = cv2.distanceTransform(np.pad(m, 1).astype(np.uint8), cv2.DIST_L2, 5)
    width = 2.0 * float(dist.max()) * m_per_px
    if width > STRAND_WIDTH_M:
        return False
    cs, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    length = max(max(cv2.minAreaRect(c)[1]) for c in cs) * m_per_px
    return length >= STRAND_ASPECT * max(width, 1e-4)


#: A same-food instance is a patch of its neighbour, not an item, when that neighbour holds at
#: least this share of the ring of pixels around it (it is set into the neighbour's surface).
PATCH_RING_SHARE = 0.5


def _absorb_patches(instances: list[Instance]) -> list[Instance]:
    """Join each instance to a larger one of the same food when it is a patch of it.

    A depth step inside one item (a block tilted by a flip, a ledge on a mound) splits off a
    component at the occlusion cut. Such a patch is small, set into the larger instance, and as
    tall as the block: 7 x 7 mm x 36 mm reads as 1.5 cm^3, "a bite", and a rendered outcome was
    judged by it (a flip that left a jello block whole scored 0.40 -> 0.78). It is a patch when
    it is smaller than the colour split's smallest piece (SPLIT_MIN_PX) and touches the larger
    instance, or when the larger instance holds PATCH_RING_SHARE of the ring around it; a piece
    cut off and still touching its item shares one side, a quarter of its ring.
    """
    import cv2

    if len(instances) < 2:
        return instances
    # a 4 px ring: the occlusion cut leaves a line of unassigned pixels around such a patch
    kernel = np.ones((9, 9), np.uint8)
    items = sorted(instances, key=lambda i: -i.area_px)
    masks = [i.mask.copy() for i in items]
    alive = [True] * len(items)
    for k in range(len(items) - 1, 0, -1):  # smallest first
        ring = cv2.dilate(masks[k].astype(np.uint8), kernel).astype(bool) & ~masks[k]
        n_ring = max(1, int(ring.sum()))
        best, share = None, 0.0
        for j in range(k):
            if alive[j] and items[j].label == items[k].label:
                sh = int((ring & masks[j]).sum()) / n_ring
                if sh > share:
                    best, share = j, sh
        if best is not None and (share >= PATCH_RING_SHARE or (share > 0 and int(masks[k].sum()) < SPLIT_MIN_PX)):
            masks[best] |= masks[k]
            alive[k] = False
    return [Instance(m, i.label, i.confidence, i.source) for m, i, a in zip(masks, items, alive, strict=True) if a]


#: A component is one of the known foods' colours (its pieces are split by the palette) when at
#: least this share of its pixels lies within PALETTE_PIXEL_D2 (scaled squared distance, per
#: pixel neighbourhood) of a prototype. Rendered plates have 0.32-0.93 of them; toy and other
#: foods of no class have 0-0.16, and are split by their edges instead (:func:`_split_by_edges`).
PALETTE_SHARE = 0.25
PALETTE_PIXEL_D2 = 4.0


def _palette_like(comp: np.ndarray, pix_d: np.ndarray) -> bool:
    return bool((pix_d[comp].min(-1) < PALETTE_PIXEL_D2).mean() >= PALETTE_SHARE)


#: An edge between two items: a colour step of this much per pixel (the norm of the log-RGB
#: gradient, after a 5 px median; 0.1 is a 10 % change of each channel), or a valley this deep
#: between two bumps of height, m.
EDGE_LOG_RGB = 0.12
#: Added to RGB (0-255) before the logarithm: below it, camera noise dominates the ratios.
LOG_OFFSET = 12.0
VALLEY_M = 0.004
#: Width of the valley detector (a closing of the height), m.
VALLEY_WIDTH_M = 0.015
#: Smallest item core, m^2 (a 1 x 1.5 cm piece): cores are the pixels away from every edge.
CORE_AREA_M2 = 1.5e-4
#: Two adjacent pieces are one item when their mean log-RGB colours differ by less than this
#: and no valley or depth step lies along their boundary; a piece smaller than SMALL_PIECE_M2
#: joins the neighbour it borders most (a strawberry's leaves, a highlight).
MERGE_LOG_RGB = 0.3
#: ... or by less than this many times the colour spread within them (one textured item: its
#: pieces' colours overlap; two smooth items of different colours do not).
MERGE_SEPARATION = 1.5
SMALL_PIECE_M2 = 4e-4
#: Two pieces whose union fills at least this share of its convex hull are one item.
MERGE_SOLIDITY = 0.95
#: Heights are compared across a boundary after each side's slope is taken out: an item lying
#: on another (a pancake on a pancake) steps up by its thickness, smeared over a few pixels by
#: the depth camera, while a tilted or domed item's surface runs on across a boundary of its
#: texture. A step of more than this keeps two pieces apart, m.
DISCONTINUITY_M = 0.0015
#: A step of the side medians alone (:func:`_step`, STEP_BAND_M each side) keeps pieces apart
#: only where the step with the slopes taken out is at least this, m: across a texture boundary
#: of one tilted item the medians differ by its slope times the band and nothing is left once the
#: slope is out; a tall item's steep wall, whose line fit is poor, still leaves more.
SLOPE_STEP_M = 0.0005


def _solidity(m: np.ndarray) -> float:
    """Area over convex-hull area of a mask's largest outline."""
    import cv2

    cs, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not cs:
        return 0.0
    c = max(cs, key=cv2.contourArea)
    hull = cv2.contourArea(cv2.convexHull(c))
    return float(m.sum()) / hull if hull > 0 else 0.0


#: A piece with at least this share of its ring in one neighbour is set into it (a highlight,
#: a seed, a sauce spot), part of that item.
ENCLOSED_SHARE = 0.75


def _split_by_edges(comp: np.ndarray, rgb: np.ndarray, height: np.ndarray, valid: np.ndarray,
                    m_per_px: float) -> list[np.ndarray]:
    """Split a component of foods of no known colour along colour edges and height valleys.

    Touching items (two pancakes, a slice of bread against an orange) show a boundary: a
    colour change or a crease of height between two bumps (a closing of the height, deeper
    than :data:`VALLEY_M`). Cores are the component's pixels away from both; the cores grow
    back over the component by watershed on the colour image, and neighbours that are one item
    (colours alike, no valley between them; a small piece; a piece set into another) are
    joined again, so an item is not split along its own texture or its highlights.
    """
    import cv2

    rows, cols = np.nonzero(comp)
    r0, r1 = max(rows.min() - 3, 0), min(rows.max() + 4, comp.shape[0])
    c0, c1 = max(cols.min() - 3, 0), min(cols.max() + 4, comp.shape[1])
    sub = (slice(r0, r1), slice(c0, c1))
    m = comp[sub]
    area_px = CORE_AREA_M2 / (m_per_px * m_per_px)
    if m.sum() < 2 * area_px:
        return [comp]
    # colour in log RGB: an exposure or a shadow scales RGB, which moves log RGB by a constant,
    # so edges and colour differences do not depend on the lighting
    L = np.log(cv2.medianBlur(np.ascontiguousarray(rgb[sub]), 5).astype(np.float32) + LOG_OFFSET)
    gx = cv2.Sobel(L, cv2.CV_32F, 1, 0, ksize=3) / 8
    gy = cv2.Sobel(L, cv2.CV_32F, 0, 1, ksize=3) / 8
    grad = np.sqrt((gx * gx + gy * gy).sum(-1))
    # a 5 px median first: the closing's upper envelope of raw depth noise is a "valley" of
    # two sigma everywhere
    hv = cv2.medianBlur(np.where(valid[sub] & m, height[sub], 0.0).astype(np.float32), 5)
    kv = max(3, int(round(VALLEY_WIDTH_M / m_per_px)) | 1)
    valley = cv2.morphologyEx(hv, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (kv, kv))) - hv
    valley = np.where(valid[sub] & m, valley, 0.0)
    edge = (grad > EDGE_LOG_RGB) | (valley > VALLEY_M)
    core = m & ~cv2.dilate(edge.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    core = cv2.erode(core.astype(np.uint8), np.ones((3, 3), np.uint8))
    num, cc, stats, _ = cv2.connectedComponentsWithStats(core, connectivity=4)
    big = [k for k in range(1, num) if stats[k, cv2.CC_STAT_AREA] >= area_px]
    if len(big) < 2:
        return [comp]
    markers = np.zeros(m.shape, np.int32)
    markers[~m] = len(big) + 1
    for j, k in enumerate(big):
        markers[cc == k] = j + 1
    img = np.clip((L - math.log(LOG_OFFSET)) * (255 / math.log(255 + LOG_OFFSET) * 1.6), 0, 255).astype(np.uint8)
    cv2.watershed(img, markers)
    # the background marker floods into the component along a strong edge (a tomato's seam)
    # as readily as the watershed's own lines: both go back to the nearest piece, or two halves
    # of one item would not even touch when their merge is judged
    markers[m & ((markers == -1) | (markers > len(big)))] = 0
    lost = m & (markers == 0)
    while lost.any():
        own = np.where((markers > 0) & (markers <= len(big)), markers, 0).astype(np.uint16)
        dil = cv2.dilate(own, np.ones((3, 3), np.uint8)).astype(np.int32)
        fill = lost & (dil > 0)
        if not fill.any():
            break
        markers[fill] = dil[fill]
        lost &= ~fill
    grown = [((markers == j + 1) & m, cc == k) for j, k in enumerate(big)]
    pieces = _merge_pieces([p for p, _ in grown if p.any()], [c for p, c in grown if p.any()], L, hv, valley,
                           m_per_px)
    out = []
    for p in pieces:
        full = np.zeros(comp.shape, bool)
        full[sub] = p
        out.append(full)
    return out


#: Heights are compared this far to either side of a boundary, m: one item lying on another
#: (a slice of bread on a slice) steps up at the boundary, the halves of one item do not.
STEP_BAND_M = 0.004


def _step(a: np.ndarray, b: np.ndarray, border: np.ndarray, height: np.ndarray, band: int) -> float:
    """Height step between pieces ``a`` and ``b`` across their ``border``, m: the difference of
    their median heights within ``band`` px of it (0 where a side has no height)."""
    import cv2

    near = cv2.dilate(border.astype(np.uint8), np.ones((2 * band + 1, 2 * band + 1), np.uint8)).astype(bool)
    ha, hb = height[near & a], height[near & b]
    ha, hb = ha[ha > 0], hb[hb > 0]
    if ha.size < 3 or hb.size < 3:
        return 0.0
    return abs(float(np.median(ha)) - float(np.median(hb)))


def _discontinuity(a: np.ndarray, b: np.ndarray, height: np.ndarray, band: int) -> float:
    """Height step between adjacent pieces ``a`` and ``b`` with each side's slope taken out, m.

    On each side, the median height of the pixels 1 .. 2 ``band`` px from the other piece, per
    pixel of distance; a line through the outer half (the camera smears a step over the inner
    pixels) is carried to the boundary, and the two lines' heights there are compared. 0 where
    a side has too few heights to fit."""
    import cv2

    ends = []
    for side, other in ((a, b), (b, a)):
        dist = cv2.distanceTransform((~other).astype(np.uint8), cv2.DIST_L2, 3)
        near = side & (height > 0) & (dist < 2 * band + 0.5)
        d = np.rint(dist[near]).astype(int)
        z = height[near]
        xs, ys = [], []
        for k in range(max(2, band // 2), 2 * band + 1):
            zk = z[d == k]
            if zk.size >= 3:
                xs.append(k)
                ys.append(float(np.median(zk)))
        if len(xs) < 3:
            return 0.0
        _slope, at0 = np.polyfit(np.asarray(xs, float), np.asarray(ys), 1)
        ends.append(float(at0))
    return abs(ends[0] - ends[1])


def _merge_pieces(pieces: list[np.ndarray], cores: list[np.ndarray], L: np.ndarray, height: np.ndarray,
                  valley: np.ndarray, m_per_px: float) -> list[np.ndarray]:
    """Join adjacent pieces that are one item (see MERGE_LOG_RGB, SMALL_PIECE_M2, ENCLOSED_SHARE),
    most alike first. A piece's colour is its core's (``cores[i]``, inside ``pieces[i]``): the
    pixels along an edge mix both sides' colours."""
    import cv2

    small_px = SMALL_PIECE_M2 / (m_per_px * m_per_px)
    kernel = np.ones((3, 3), np.uint8)
    band = max(2, int(round(STEP_BAND_M / m_per_px)))
    pieces, cores = list(pieces), list(cores)
    while len(pieces) > 1:
        best = None
        means = [L[c].mean(0) for c in cores]
        spread = [float(L[c].var(0).sum()) for c in cores]
        for a in range(len(pieces)):
            ga = cv2.dilate(pieces[a].astype(np.uint8), kernel).astype(bool)
            for b in range(len(pieces)):
                if b == a:
                    continue
                border = ga & pieces[b]
                if border.sum() < 3:
                    continue
                de = float(np.linalg.norm(means[a] - means[b]))
                # a textured item's pieces differ in mean colour by less than its texture spreads
                alike = de < MERGE_LOG_RGB or de < MERGE_SEPARATION * math.sqrt(0.5 * (spread[a] + spread[b]))
                small = min(pieces[a].sum(), pieces[b].sum()) < small_px
                # both sides of the boundary: the same evidence whichever piece is a
                ring = cv2.dilate(pieces[b].astype(np.uint8), kernel).astype(bool) & ~pieces[b]
                both = border | (ring & pieces[a])
                disc = _discontinuity(pieces[a], pieces[b], height, band)
                ridge = (float(np.median(valley[both])) > 0.5 * VALLEY_M or disc > DISCONTINUITY_M
                         or (_step(pieces[a], pieces[b], both, height, band) > 0.5 * VALLEY_M and disc > SLOPE_STEP_M))
                # a highlight or a patch of another colour set into an item is surrounded by it
                inside = (ring & pieces[a]).sum() >= ENCLOSED_SHARE * max(1, int(ring.sum()))
                # one item of two colours (a tomato, a hot dog) is one convex outline; two
                # items that touch have a waist where they meet
                convex = not ridge and _solidity(pieces[a] | pieces[b]) >= MERGE_SOLIDITY
                if small or inside or (alike and not ridge) or convex:
                    key = -1e9 + de if small else de
                    if best is None or key < best[0]:
                        best = (key, a, b)
        if best is None:
            break
        _, a, b = best
        pieces[a] = pieces[a] | pieces[b]
        cores[a] = cores[a] | cores[b]
        del pieces[b], cores[b]
    return pieces


#: A colour class must hold this share of a component (and SPLIT_MIN_PX pixels) to split it.
SPLIT_MIN_FRACTION = 0.005
SPLIT_MIN_PX = 150
#: Per-pixel lightness scale relative to FEATURE_SCALE (shading changes L*, not hue).
PIXEL_L_WEIGHT = 1.0


def _pixel_distances(lab: np.ndarray, hp: np.ndarray, protos: Prototypes) -> np.ndarray:
    """(H, W, K) scaled squared distance of each pixel's 11 x 11 neighbourhood to each prototype."""
    import cv2

    from .foodclass import FEATURE_SCALE

    mean = cv2.blur(lab, (11, 11))
    tex = np.sqrt(np.maximum(cv2.blur(hp * hp, (11, 11)), 0.0))
    f = np.concatenate([mean, tex[..., None]], -1)
    # walls and slopes are shaded darker than tops: per pixel, lightness counts less than hue
    scale = FEATURE_SCALE * np.array([PIXEL_L_WEIGHT, 1.0, 1.0, 1.0])
    return np.sum(((f[..., None, :] - protos.means[None, None]) / scale) ** 2, -1)


def _split_by_colour(comp: np.ndarray, pix_d: np.ndarray, min_px: int, feats, lab_img: np.ndarray) -> list[np.ndarray]:
    """Split a connected component where it holds two or more foods of different colour.

    ``feats(mask) -> (label, distance)`` classifies a candidate piece (merge test).

    Items closer than the camera can resolve (a tall item hides the gap behind it) fuse into
    one component; their colours still differ. Each pixel takes the nearest of the colours
    present, a 9 x 9 majority vote removes texture speckle, and pieces smaller than the split
    threshold rejoin their largest neighbour.
    """
    import cv2

    n = int(comp.sum())
    if n < 2 * SPLIT_MIN_PX:
        return [comp]
    d = pix_d[comp]
    cls = np.argmin(d, axis=1)
    counts = np.bincount(cls, minlength=pix_d.shape[-1])
    present = [c for c in range(len(counts)) if counts[c] >= max(SPLIT_MIN_PX, SPLIT_MIN_FRACTION * n)]
    if len(present) < 2:
        return [comp]
    if len(present) < 2:
        return [comp]
    votes = []
    near = np.argmin(d[:, present], axis=1)
    for j in range(len(present)):
        onehot = np.zeros(comp.shape, np.float32)
        onehot[comp] = near == j
        votes.append(cv2.blur(onehot, (9, 9)))
    lbl = np.argmax(np.stack(votes, -1), -1)
    pieces: list[np.ndarray] = []
    for j in range(len(present)):
        num, cc = cv2.connectedComponents((comp & (lbl == j)).astype(np.uint8), connectivity=8)
        pieces += [cc == q for q in range(1, num)]
    pieces.sort(key=lambda p: -int(p.sum()))
    big = [p for p in pieces if p.sum() >= SPLIT_MIN_PX]
    if len(big) < 2:
        return [comp]
    small = [p for p in pieces if p.sum() < SPLIT_MIN_PX]
    kernel = np.ones((3, 3), np.uint8)
    for p in small:  # rejoin the big piece it borders most
        ring = cv2.dilate(p.astype(np.uint8), kernel).astype(bool) & ~p
        k = int(np.argmax([int((ring & b).sum()) for b in big]))
        big[k] = big[k] | p
    pieces = _merge_same_food(big, feats)
    if len(pieces) > 1:
        pieces = _watershed(comp, pieces, lab_img)
    return [b for b in pieces if b.sum() >= min_px]


def _watershed(comp: np.ndarray, pieces: list[np.ndarray], lab: np.ndarray) -> list[np.ndarray]:
    """Move the boundaries between pieces onto the strongest colour edge between their cores.

    The per-pixel class vote blurs boundaries and takes an item's shaded walls for a darker
    neighbour; flooding from each piece's core over the colour image puts the cut where the
    colour changes.
    """
    import cv2

    rows, cols = np.nonzero(comp)
    r0, r1 = max(rows.min() - 2, 0), min(rows.max() + 3, comp.shape[0])
    c0, c1 = max(cols.min() - 2, 0), min(cols.max() + 3, comp.shape[1])
    sub = (slice(r0, r1), slice(c0, c1))
    img = np.stack([lab[sub][..., 0] * 1.5, 2 * lab[sub][..., 1] + 128, 2 * lab[sub][..., 2] + 128], -1)  # hue over shading
    img = cv2.medianBlur(np.clip(img, 0, 255).astype(np.uint8), 5)
    markers = np.zeros(img.shape[:2], np.int32)
    markers[~comp[sub]] = len(pieces) + 1
    kernel = np.ones((9, 9), np.uint8)
    for k, p in enumerate(pieces):
        core = cv2.erode(p[sub].astype(np.uint8), kernel).astype(bool)
        if not core.any():
            return pieces
        markers[core] = k + 1
    cv2.watershed(img, markers)
    # watershed lines (-1) join the piece they border most
    lines = markers == -1
    grown = markers.copy()
    for _ in range(3):
        if not lines.any():
            break
        dil = cv2.dilate(np.where(grown > 0, grown, 0).astype(np.uint8), np.ones((3, 3), np.uint8)).astype(np.int32)
        fill = lines & (dil > 0)
        grown[fill] = dil[fill]
        lines = grown == -1
    out = []
    for k in range(len(pieces)):
        m = np.zeros(comp.shape, bool)
        m[sub] = (grown == k + 1) & comp[sub]
        out.append(m)
    return [m for m in out if m.any()]


#: The smaller of two adjacent pieces is a fragment of the other (a patch of macaroni in its
#: sauce, the shaded flank of a small mound) when it matches no prototype well by itself
#: (scaled squared distance above FRAGMENT_DISTANCE; whole items score < 1.5 on the fixed
#: plates) and the union matches better than it does.
FRAGMENT_DISTANCE = 1.6
#: Two pieces that each match a prototype are joined for matching better together only when the
#: union is better by this much (scaled squared distance). A small item fused with a large one
#: (splats bridge the gap in a Sim2Real render) barely moves the large one's features, and that
#: small change could go either way: plate_02's oatmeal joined its avocado on a gain of 0.01.
UNION_GAIN = 0.5


def _merge_same_food(pieces: list[np.ndarray], feats) -> list[np.ndarray]:
    """Re-join adjacent pieces of the same class, fragments (see FRAGMENT_DISTANCE), or pieces
    whose union matches a prototype clearly better than either piece does (UNION_GAIN).

    A two-colour food (macaroni in sauce, crumb with cream) splits into pieces that each match
    no prototype well, while their union matches its food; two different foods side by side
    each match their own prototype better than the mixture does.
    """
    import cv2

    kernel = np.ones((3, 3), np.uint8)
    pieces = list(pieces)
    merged = True
    while merged and len(pieces) > 1:
        merged = False
        best = None
        for a in range(len(pieces)):
            grown = cv2.dilate(pieces[a].astype(np.uint8), kernel).astype(bool)
            for b in range(a + 1, len(pieces)):
                if not (grown & pieces[b]).any():
                    continue
                (la, da), (lb, db) = feats(pieces[a]), feats(pieces[b])
                _, d = feats(pieces[a] | pieces[b])
                na, nb = int(pieces[a].sum()), int(pieces[b].sum())
                (_, ds, _), _ = sorted([(la, da, na), (lb, db, nb)], key=lambda t: t[2])
                fragment = ds > FRAGMENT_DISTANCE and d < ds
                union = d < min(da, db) - UNION_GAIN
                if (la == lb or union or fragment) and (best is None or d < best[0]):
                    best = (d, a, b)
        if best is not None:
            _, a, b = best
            pieces[a] = pieces[a] | pieces[b]
            del pieces[b]
            merged = True
    return pieces


#: A depth hole (no return) belongs to the food instance that holds at least this share of the
#: ring of pixels around it (a specular patch on an item is surrounded by the item).
HOLE_RING_SHARE = 0.5


def _attach_holes(lab: np.ndarray, holes: np.ndarray) -> np.ndarray:
    """Give each hole component the label of the instance around it (see HOLE_RING_SHARE).

    A hole that the plate, the table or two items share is left out: glare on the plate
    between two items would join them, and the fork's tines (too near for the camera, no
    depth) would join what they pass over.
    """
    import cv2

    if not holes.any() or lab.max() == 0:
        return lab
    num, hc, stats, _ = cv2.connectedComponentsWithStats(holes.astype(np.uint8), connectivity=8)
    out = lab.copy()
    H, W = lab.shape
    kernel = np.ones((3, 3), np.uint8)
    for k in range(1, num):
        x, y, w, h = stats[k, :4]
        y0, y1, x0, x1 = max(y - 1, 0), min(y + h + 1, H), max(x - 1, 0), min(x + w + 1, W)
        m = hc[y0:y1, x0:x1] == k
        ring = cv2.dilate(m.astype(np.uint8), kernel).astype(bool) & ~m
        around = lab[y0:y1, x0:x1][ring]
        if around.size == 0:
            continue
        counts = np.bincount(around)
        counts[0] = 0
        best = int(np.argmax(counts))
        if best > 0 and counts[best] >= HOLE_RING_SHARE * around.size:
            out[y0:y1, x0:x1][m] = best
    return out


#: Depth step between neighbouring pixels that marks an occlusion edge, m.
OCCLUSION_STEP_M = 0.008


def _occlusion_cut(depth: np.ndarray, food: np.ndarray) -> np.ndarray:
    """(H, W) bool: food pixels on the far side of a depth jump to a neighbouring food pixel."""
    d = depth
    cut = np.zeros(d.shape, bool)
    for dy, dx in ((0, 1), (1, 0)):
        a = (slice(0, d.shape[0] - dy), slice(0, d.shape[1] - dx))
        b = (slice(dy, None), slice(dx, None))
        both = food[a] & food[b] & (d[a] > 0) & (d[b] > 0)
        step = d[b] - d[a]
        cut[b] |= both & (step > OCCLUSION_STEP_M)   # b is farther
        cut[a] |= both & (-step > OCCLUSION_STEP_M)  # a is farther
    return cut


def _reattach(lab: np.ndarray, cut: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Give each cut pixel the label of its 8-neighbour with the closest depth."""
    if not cut.any():
        return lab
    H, W = lab.shape
    ys, xs = np.nonzero(cut)
    best_l = np.zeros(len(ys), lab.dtype)
    best_d = np.full(len(ys), np.inf)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy == 0 and dx == 0:
                continue
            y, x = np.clip(ys + dy, 0, H - 1), np.clip(xs + dx, 0, W - 1)
            l = lab[y, x]
            dd = np.abs(depth[y, x] - depth[ys, xs])
            ok = (l > 0) & ~cut[y, x] & (dd < best_d)
            best_l[ok], best_d[ok] = l[ok], dd[ok]
    out = lab.copy()
    out[ys, xs] = best_l
    return out
