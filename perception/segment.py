"""Food instances in an RGB-D observation, by classical vision (OpenCV, no weights).

Pipeline:
1. Plate: RANSAC plane fit to the depth points near the nominal plate (the camera pose puts the
   plate frame's z = 0 plane close to the true one), least-squares refit on the inliers; the
   plate's radius is the 99.5th percentile of the inliers' distance from the plate axis.
2. Food pixels: inside the plate, height above the fitted plane > 3 mm (4 sigma of D435 noise at
   0.4 m), or > 1 mm where the colour differs clearly from the plate's (flat, coloured food).
3. Depth holes (no return) inside the plate join the food component they touch, so an item
   with a specular patch keeps its full mask; holes that touch no food are plate.
4. Instances: connected components of food pixels with at least ``min_area_px`` valid pixels,
   cut along occlusion edges first: where the depth jumps by more than 8 mm between
   neighbouring pixels, a nearer item hides the gap in front of a farther one (a gap of 3 mm
   seen 15 degrees off the optical axis is a 12 mm jump along the ray, while a steep wall
   seen that way steps < 6 mm per pixel). Components holding several colours are then split
   by colour (:func:`_split_by_colour`).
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
        height_m: (H, W) float32, height of each pixel's point above the plane, m (0 where invalid).
    """

    normal: np.ndarray
    offset_m: float
    radius_m: float
    inliers: np.ndarray
    region: np.ndarray
    height_m: np.ndarray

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


def detect_plate(obs: Observation, plate: Plate | None = None, seed: int = 0) -> PlateEstimate:
    """Find the plate plane and disc.

    Args:
        obs: the observation (camera_pose in the plate frame).
        plate: nominal plate (radius used to pick candidate points); default skills.Plate().
        seed: RANSAC seed.
    Raises:
        PlateNotFoundError: no plane with enough support near the nominal plate.
    """
    plate = plate or Plate()
    H, W = obs.height, obs.width
    valid = obs.valid
    P = obs.points_plate()
    r = np.hypot(P[..., 0], P[..., 1])
    # candidates: inside the flat surface, 5 mm off the rim (the rim's inner wall rises there)
    cand = valid & (np.abs(P[..., 2]) < 0.03) & (r < plate.radius_m - 0.005)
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
    inliers = valid & (np.abs(h) < PLANE_INLIER_M) & (r < plate.radius_m + 0.005)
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
    # food must lie inside the flat surface: the rim's inner wall (at r = radius, up to the rim
    # height) is "above the plane" too, so keep 1.5 mm off it
    region = np.hypot(xy[..., 0], xy[..., 1]) <= radius - 0.0015
    region &= np.where(valid, True, s > 0)
    return PlateEstimate(n, d, radius, inliers, region, h)


def food_mask(obs: Observation, est: PlateEstimate) -> np.ndarray:
    """(H, W) bool: valid pixels that are food (above the plate or coloured unlike it)."""
    h = est.height_m
    mask = est.region & obs.valid & (h > FOOD_HEIGHT_M) & (h < 0.15)
    if est.inliers.any():
        lab = to_lab(obs.rgb)
        ref = np.median(lab[est.inliers], axis=0)
        de = np.linalg.norm(lab - ref, axis=-1)
        mask |= est.region & obs.valid & (h > COLOUR_FOOD_HEIGHT_M) & (de > COLOUR_DELTA_E)
    return mask


@dataclass(frozen=True)
class SegmentConfig:
    """Knobs of the classical segmenter.

    Attributes:
        min_area_px: smallest instance kept, valid pixels (1 keeps single pixels).
        plate: nominal plate.
        prototypes: colour/texture prototypes; None -> painted from the palette at the
            observation's pixel footprint (for a Sim2Real render, drawn from particles at its
            ``particle_spacing_m``: :func:`perception.sim2real.rendered_prototypes`).
    """

    min_area_px: int = 30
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
    food = food_mask(obs, est)
    holes = est.region & ~obs.valid
    cut = _occlusion_cut(obs.depth, food)
    num, lab = cv2.connectedComponents(((food & ~cut) | holes).astype(np.uint8), connectivity=4)
    lab = _reattach(lab, cut & food, obs.depth)
    if num <= 1:
        return []
    counts = np.bincount(lab[food], minlength=num)
    keep = [k for k in range(1, num) if counts[k] >= max(1, cfg.min_area_px)]
    if not keep:
        return []
    protos = cfg.prototypes
    if protos is None:
        zc = float(np.median(obs.depth[est.inliers])) if est.inliers.any() else 0.43
        if obs.particle_spacing_m is None:
            protos = palette_prototypes(round(zc / obs.fx, 5))
        else:  # a Sim2Real render: compare with foods drawn from particles the same way
            from .sim2real import rendered_prototypes

            protos = rendered_prototypes(round(zc / obs.fx, 5), round(obs.particle_spacing_m, 5))
    labimg = to_lab(obs.rgb)
    hp = highpass(labimg[..., 0])
    pix_d = _pixel_distances(labimg, hp, protos)
    out = []
    for k in keep:
        comp = lab == k
        def union_distance(m: np.ndarray) -> tuple[str, float]:
            label, _, d = protos.classify(features(obs.rgb, m & obs.valid if (m & obs.valid).any() else m, labimg, hp))
            return label, float(d.min())

        for m in _split_by_colour(comp, pix_d, max(1, cfg.min_area_px), union_distance, labimg):
            f = features(obs.rgb, m & obs.valid if (m & obs.valid).any() else m, labimg, hp)
            label, conf = protos.label(f)
            out.append(Instance(m, label, conf))
    out = _absorb_patches(out)
    out.sort(key=lambda i: -i.area_px)
    return out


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
