"""The plate frame from the depth alone: T_plate_camera for a camera whose pose nobody gave.

    T = perception.estimate_plate_frame(obs)     # (4, 4) PlateFrame; T.confidence, T.radius_m

A wrist camera sees the plate wherever it stands on the table. The frame is found in the depth,
in metres, so a tilted camera (up to :data:`MAX_TILT_DEG`) sees the same circle as one looking
straight down:

1. Support planes: RANSAC planes of the valid depth points, one after another (each takes its
   inliers out). The first, with most support, is the surface the plate stands on (the table).
2. The plate's outline: what stands on the table (:data:`OUTLINE_MIN_HEIGHT_M` to
   :data:`OBJECT_MAX_HEIGHT_M` above it; cables over the rim opened away) is split into
   connected regions; each region's outline pixels, as 3-D points dropped onto the table plane,
   are fitted with a circle (RANSAC) that the region does not spill out of. The plate is the
   circle its outline follows round the largest share of the circumference
   (:attr:`PlateFrame.coverage`), at least :data:`MIN_OUTLINE_RADIUS_M` in radius: food on the
   plate dents the outline only where it hangs over the edge, a mat below the plate is too low
   to count, and a cup or a food on the table is smaller.
3. The floor: the origin is moved down onto the lowest well-supported level inside the circle
   (the plate's eating surface; its rim and its slope are higher).
4. No outline against a table (the plate fills the view): each plane's own regions are fitted
   the same way and the eating surface is the round one at a plate's height above the largest
   plane (confidence halved).

The plate frame: z is the floor's normal towards the camera, the origin the circle's centre on
the floor, x the camera's x axis projected onto the plane (a round plate has no x of its own;
when the robot knows the plate's yaw, it rotates the frame about z).

Missing depth (25-40 % on a RealSense at a plate: glare, dark or thin things) only removes
points; outline pixels at the image border or without depth are not fitted.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from .errors import PlateNotFoundError

#: Largest angle between the camera's optical axis and the plate's normal, deg.
MAX_TILT_DEG = 55.0
#: Point-to-plane distance of a plane's inliers, m (RealSense noise at 0.3-0.6 m is 1-3 mm).
PLANE_INLIER_M = 0.003
#: Radius of a plate's (or a bowl's, or a box compartment's) eating surface, m.
MIN_PLATE_RADIUS_M = 0.04
MAX_PLATE_RADIUS_M = 0.20
#: Height band of a plate's eating surface above the plane it stands on, m (its base and foot),
#: used when no outline against the table is found. Provisional: chosen to hold the floors of the
#: plates and bowls of ``tests/data/real_plates`` (3-11 mm above the table) and of deep plates.
PLATE_LEVEL_M = (0.002, 0.045)
#: What rises at least this far above the table is looked at for a plate's outline, m (a plate's
#: edge stands 10-35 mm above the table on the development frames; a mat or a cloth does not).
OUTLINE_MIN_HEIGHT_M = 0.006
#: An outline point is on the circle within this distance, m.
CIRCLE_INLIER_M = 0.004
#: The region may spill this far out of its circle (depth noise at the rim), m, for at most
#: :data:`MAX_SPILL` of its points.
SPILL_M = 0.006
MAX_SPILL = 0.03
#: Below this coverage the estimate is not a plate.
MIN_COVERAGE = 0.2
#: Smallest plane region looked at, share of the image.
MIN_REGION_SHARE = 0.01
#: What stands on the table up to this height is looked at for a plate's outline, m.
OBJECT_MAX_HEIGHT_M = 0.12
#: Share of a plate's region (food, bowls, cables over the rim included) that may lie outside
#: its outline's circle.
OUTLINE_MAX_SPILL = 0.05
#: A plate's outline against the table follows at least this share of its circle, and its
#: circle is at least this large, m (a cup or a piece of food on the table is smaller).
MIN_OUTLINE_COVERAGE = 0.5
MIN_OUTLINE_RADIUS_M = 0.05


class Method(Enum):
    """How the plate frame was found."""

    #: the plate's outer edge, where it rises from the table, and its floor inside it
    OUTLINE_ON_TABLE = "outline_on_table"
    #: no table around the plate: the outline of a plane region (the eating surface itself)
    SURFACE_OUTLINE = "surface_outline"


class PlateFrame(np.ndarray):
    """A (4, 4) float64 T_plate_camera (camera frame -> plate frame, m) with how it was found.

    It is an ``np.ndarray`` (use it wherever a 4 x 4 pose is taken) with these attributes:

    Attributes:
        confidence: in [0, 1]: the share of the circle's circumference the outline follows, cut
            by half when the surface is not at a plate's height above the table.
        radius_m: radius of the eating surface found, m.
        coverage: the share of the circumference (36 bins) with outline points on the circle.
        level_m: height of the plate's floor (the frame's origin) above the largest plane in
            view (the table), m.
        method: :class:`Method`, how it was found.
        outline_height_m: height of the outline found above the frame's origin, m (the plate's
            edge for ``OUTLINE_ON_TABLE``: its centre is the origin raised by this much).
    """

    confidence: float
    radius_m: float
    coverage: float
    level_m: float
    method: Method
    outline_height_m: float

    def __new__(cls, T: np.ndarray, confidence: float, radius_m: float, coverage: float, level_m: float,
                method: Method, outline_height_m: float) -> PlateFrame:
        obj = np.asarray(T, dtype=np.float64).reshape(4, 4).copy().view(cls)
        obj.confidence, obj.radius_m, obj.coverage = float(confidence), float(radius_m), float(coverage)
        obj.level_m, obj.method, obj.outline_height_m = float(level_m), Method(method), float(outline_height_m)
        return obj

    def __array_finalize__(self, obj) -> None:
        if obj is None:
            return
        self.confidence = getattr(obj, "confidence", 0.0)
        self.radius_m = getattr(obj, "radius_m", 0.0)
        self.coverage = getattr(obj, "coverage", 0.0)
        self.level_m = getattr(obj, "level_m", 0.0)
        self.method = getattr(obj, "method", Method.OUTLINE_ON_TABLE)
        self.outline_height_m = getattr(obj, "outline_height_m", 0.0)

    def __reduce__(self):
        # pickled (process pools) as a plain array plus the attributes
        return (PlateFrame, (np.asarray(self), self.confidence, self.radius_m, self.coverage, self.level_m,
                             self.method, self.outline_height_m))


@dataclass(frozen=True)
class _Plane:
    normal: np.ndarray  # (3,) unit, towards the camera (camera frame)
    offset: float  # normal . p + offset = height of p above the plane, m


@dataclass(frozen=True)
class _Circle:
    plane: _Plane
    center: np.ndarray  # (3,) camera frame, on the plane
    radius_m: float
    coverage: float
    rim_m: float = 0.0  # height of the outline above the plane, m


def pixel_rays(K: np.ndarray, h: int, w: int) -> np.ndarray:
    """(h, w, 3) camera-frame ray of every pixel of a pinhole camera K (3, 3), scaled to a unit
    optical-axis component (so a ray times the pixel's depth is its point)."""
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    x = (u - K[0, 2] - K[0, 1] * (v - K[1, 2]) / K[1, 1]) / K[0, 0]
    return np.stack([x, (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)


def _planes(P: np.ndarray, rng: np.random.Generator, count: int = 6, hyps: int = 256) -> list[_Plane]:
    """Up to ``count`` planes of the (N, 3) points, most supported first."""
    out: list[_Plane] = []
    rest = P
    cos_max = math.cos(math.radians(MAX_TILT_DEG))
    for _ in range(count):
        if len(rest) < 300:
            break
        i = rng.integers(0, len(rest), (hyps, 3))
        a, b, c = rest[i[:, 0]], rest[i[:, 1]], rest[i[:, 2]]
        n = np.cross(b - a, c - a)
        nn = np.linalg.norm(n, axis=1)
        ok = nn > 1e-12
        n, a = n[ok] / nn[ok, None], a[ok]
        n = np.where(n[:, 2:3] > 0, -n, n)  # towards the camera: -z in the camera frame
        ok = -n[:, 2] >= cos_max
        n, a = n[ok], a[ok]
        if not len(n):
            break
        d = -np.sum(n * a, axis=1)
        support = (np.abs(rest @ n.T + d) < PLANE_INLIER_M).sum(axis=0)
        k = int(np.argmax(support))
        if support[k] < 0.02 * len(P):
            break
        q = rest[np.abs(rest @ n[k] + d[k]) < PLANE_INLIER_M]
        centre = q.mean(axis=0)
        nk = np.linalg.svd(q - centre, full_matrices=False)[2][2]
        if nk[2] > 0:
            nk = -nk
        out.append(_Plane(nk, -float(nk @ centre)))
        rest = rest[np.abs(rest @ nk - nk @ centre) >= 2 * PLANE_INLIER_M]
    return out


def _circle(xy: np.ndarray, inside: np.ndarray, rng: np.random.Generator, hyps: int = 600,
            max_spill: float = MAX_SPILL) -> tuple[np.ndarray, float, float] | None:
    """RANSAC circle through outline points ``xy`` (N, 2) that the region's points ``inside``
    (M, 2) do not spill out of -> (centre (2,), radius, coverage) or None."""
    if len(xy) < 20:
        return None
    i = rng.integers(0, len(xy), (hyps, 3))
    A, B, C = xy[i[:, 0]], xy[i[:, 1]], xy[i[:, 2]]
    den = 2 * (A[:, 0] * (B[:, 1] - C[:, 1]) + B[:, 0] * (C[:, 1] - A[:, 1]) + C[:, 0] * (A[:, 1] - B[:, 1]))
    ok = np.abs(den) > 1e-12
    A, B, C, den = A[ok], B[ok], C[ok], den[ok]
    a2, b2, c2 = (A**2).sum(1), (B**2).sum(1), (C**2).sum(1)
    cx = (a2 * (B[:, 1] - C[:, 1]) + b2 * (C[:, 1] - A[:, 1]) + c2 * (A[:, 1] - B[:, 1])) / den
    cy = (a2 * (C[:, 0] - B[:, 0]) + b2 * (A[:, 0] - C[:, 0]) + c2 * (B[:, 0] - A[:, 0])) / den
    cen = np.stack([cx, cy], 1)
    r = np.linalg.norm(A - cen, axis=1)
    ok = (r > MIN_PLATE_RADIUS_M) & (r < MAX_PLATE_RADIUS_M)
    cen, r = cen[ok], r[ok]
    if not len(r):
        return None
    on = (np.abs(np.linalg.norm(xy[:, None] - cen[None], axis=2) - r) < CIRCLE_INLIER_M).sum(axis=0)
    spill = ((np.linalg.norm(inside[:, None] - cen[None], axis=2) - r) > SPILL_M).mean(axis=0)
    on = np.where(spill < max_spill, on, 0)
    k = int(np.argmax(on))
    if on[k] == 0:
        return None
    c, rad = cen[k], float(r[k])
    for _ in range(2):  # least squares on the points on the circle
        m = np.abs(np.linalg.norm(xy - c, axis=1) - rad) < CIRCLE_INLIER_M
        if m.sum() < 3:
            break
        s = np.linalg.lstsq(np.c_[2 * xy[m], np.ones(int(m.sum()))], (xy[m] ** 2).sum(1), rcond=None)[0]
        c, rad = s[:2], math.sqrt(max(float(s[2] + s[:2] @ s[:2]), 1e-12))
    m = np.abs(np.linalg.norm(xy - c, axis=1) - rad) < CIRCLE_INLIER_M
    ang = np.arctan2(xy[m, 1] - c[1], xy[m, 0] - c[0])
    coverage = len(np.unique(np.floor((ang + np.pi) / (2 * np.pi) * 36).astype(int) % 36)) / 36.0
    return c, rad, coverage


def _plane_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane of normal n (3,): the 2-D coordinates circles are fitted in."""
    e1 = np.cross(n, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def _outline_pixels(region: np.ndarray, rng: np.random.Generator,
                    valid: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """A region's outline pixels (off the image border; with depth, where ``valid`` is given) and
    a sample of its inside pixels, each at most 1500, as (N, 2) [u, v]; None when the outline
    has fewer than 20 pixels."""
    import cv2

    h, w = region.shape
    contours, _ = cv2.findContours(region, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    edge = np.concatenate([c[:, 0] for c in contours])[::2]
    edge = edge[(edge[:, 0] > 2) & (edge[:, 0] < w - 3) & (edge[:, 1] > 2) & (edge[:, 1] < h - 3)]
    if valid is not None:
        edge = edge[valid[edge[:, 1], edge[:, 0]]]
    if len(edge) < 20:
        return None
    coarse = region[::4, ::4] if valid is None else region[::4, ::4] & valid[::4, ::4]
    vv, uu = np.nonzero(coarse)
    inside = np.stack([uu * 4, vv * 4], 1)
    if len(inside) > 1500:
        inside = inside[rng.choice(len(inside), 1500, replace=False)]
    if len(edge) > 1500:
        edge = edge[rng.choice(len(edge), 1500, replace=False)]
    return edge, inside


def _circles_on(plane: _Plane, rays: np.ndarray, points: np.ndarray, valid: np.ndarray,
                rng: np.random.Generator) -> list[_Circle]:
    import cv2

    h, w = valid.shape
    n, d = plane.normal, plane.offset
    inl = valid & (np.abs(points @ n + d) < 1.3 * PLANE_INLIER_M)
    closed = cv2.morphologyEx(inl.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    num, lab, stats, _ = cv2.connectedComponentsWithStats(closed, connectivity=8)
    e1, e2 = _plane_basis(n)

    def on_plane(px: np.ndarray) -> np.ndarray:  # (N, 2) [u, v] -> (N, 2) plane coordinates
        r = rays[px[:, 1], px[:, 0]]
        X = r * (-d / (r @ n))[:, None]
        return np.stack([X @ e1, X @ e2], 1)

    out = []
    for k in range(1, num):
        if stats[k, cv2.CC_STAT_AREA] < MIN_REGION_SHARE * h * w:
            continue
        px = _outline_pixels((lab == k).astype(np.uint8), rng)
        if px is None:
            continue
        fit = _circle(on_plane(px[0]), on_plane(px[1]), rng)
        if fit is None:
            continue
        c, rad, coverage = fit
        centre = -d * n + c[0] * e1 + c[1] * e2
        out.append(_Circle(plane, centre - (centre @ n + d) * n, rad, coverage))
    return out


def _outline_circles(table: _Plane, points: np.ndarray, valid: np.ndarray,
                     rng: np.random.Generator) -> list[_Circle]:
    """Circles of the outlines of what stands on the table: a plate's outer edge is its outline
    against the table (cables over the rim are opened away, a mat below the plate is too low)."""
    import cv2

    h, w = valid.shape
    n, d = table.normal, table.offset
    above = points @ n + d
    region = valid & (above > OUTLINE_MIN_HEIGHT_M) & (above < OBJECT_MAX_HEIGHT_M)
    region = cv2.morphologyEx(region.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((9, 9), np.uint8))
    region = cv2.morphologyEx(region, cv2.MORPH_OPEN, np.ones((7, 7), np.uint8))
    num, lab, stats, _ = cv2.connectedComponentsWithStats(region, connectivity=8)
    e1, e2 = _plane_basis(n)
    out = []
    for k in range(1, num):
        if stats[k, cv2.CC_STAT_AREA] < 2 * MIN_REGION_SHARE * h * w:
            continue
        px = _outline_pixels((lab == k).astype(np.uint8), rng, valid)
        if px is None:
            continue
        # each outline pixel's own point, dropped onto the table plane along its normal
        E, I = points[px[0][:, 1], px[0][:, 0]], points[px[1][:, 1], px[1][:, 0]]
        fit = _circle(np.stack([E @ e1, E @ e2], 1), np.stack([I @ e1, I @ e2], 1), rng, max_spill=OUTLINE_MAX_SPILL)
        if fit is None:
            continue
        c, rad, coverage = fit
        centre = -d * n + c[0] * e1 + c[1] * e2
        rim = float(np.median(E @ n + d))  # the outline's height above the table
        out.append(_Circle(table, centre - (centre @ n + d) * n, rad, coverage, rim))
    return out


def plate_frame_from_depth(depth_m: np.ndarray, K: np.ndarray, seed: int = 0) -> PlateFrame:
    """:func:`estimate_plate_frame` on arrays: depth (H, W) float m (0 = missing), K (3, 3) px.

    Raises:
        PlateNotFoundError: no plane, or no round plate outline on any.
    """
    depth = np.asarray(depth_m, dtype=np.float64)
    K = np.asarray(K, dtype=np.float64)
    h, w = depth.shape
    valid = depth > 0
    if valid.mean() < 0.05:
        raise PlateNotFoundError(f"no plate in view: only {valid.mean():.0%} of the pixels have depth")
    rays = pixel_rays(K, h, w)
    points = rays * depth[..., None]
    rng = np.random.default_rng(seed)
    s = 4
    planes = _planes(points[::s, ::s][valid[::s, ::s]], rng)
    if not planes:
        raise PlateNotFoundError("no plate in view: no plane faces the camera within "
                                 f"{MAX_TILT_DEG:.0f} deg in the depth")
    table = planes[0]
    outlines = [c for c in _outline_circles(table, points, valid, rng)
                if c.coverage >= MIN_OUTLINE_COVERAGE and c.radius_m >= MIN_OUTLINE_RADIUS_M]
    if outlines:
        best = max(outlines, key=lambda c: (round(c.coverage, 1), c.radius_m))
        floor = _floor(best, points, valid, below=0.003, above=PLATE_LEVEL_M[1])
        return PlateFrame(_frame(floor), best.coverage, best.radius_m, best.coverage,
                          float(floor.center @ table.normal + table.offset), Method.OUTLINE_ON_TABLE,
                          best.rim_m - float(floor.center @ table.normal + table.offset))
    # no outline against a table: the plate fills the view, or stands on something uneven; its
    # eating surface is then a plane region whose own outline is round
    circles = [c for p in planes for c in _circles_on(p, rays, points, valid, rng)]
    circles = [c for c in circles if c.coverage >= MIN_COVERAGE]
    if not circles:
        raise PlateNotFoundError("no plate in view: no round outline "
                                 f"{MIN_PLATE_RADIUS_M * 100:.0f}-{MAX_PLATE_RADIUS_M * 100:.0f} cm in radius in the depth")

    def level(c: _Circle) -> float:
        return float(c.center @ table.normal + table.offset)

    lo, hi = PLATE_LEVEL_M
    at_plate_height = [c for c in circles if lo <= level(c) <= hi]
    pool = at_plate_height or circles
    best = max(pool, key=lambda c: (round(c.coverage, 2), c.radius_m))
    floor = _floor(best, points, valid)
    conf = 0.5 * best.coverage * (1.0 if at_plate_height else 0.5)
    return PlateFrame(_frame(floor), conf, best.radius_m, best.coverage, level(floor), Method.SURFACE_OUTLINE, 0.0)


#: Depth below the outline's plane searched for the plate's floor, m.
FLOOR_SEARCH_M = 0.035


def _floor(c: _Circle, points: np.ndarray, valid: np.ndarray, below: float = FLOOR_SEARCH_M,
           above: float = 0.005) -> _Circle:
    """The circle moved onto the lowest well-supported level inside it, from ``below`` under its
    plane to ``above`` over it, m: the outline found may be the plate's outer edge, the top of a
    flat rim or a shelf of its slope, and food lies on its floor."""
    n, d = c.plane.normal, c.plane.offset
    rel = points - c.center
    h = points @ n + d
    radial = np.linalg.norm(rel - (rel @ n)[..., None] * n, axis=-1)
    sel = valid & (radial < 0.9 * c.radius_m) & (h > -below) & (h < above)
    hs = h[sel]
    if len(hs) < 200:
        return c
    hist, edges = np.histogram(hs, bins=np.arange(-below, above + 1e-4, 0.001))
    sm = np.convolve(hist, np.ones(3), mode="same")
    lowest = int(np.argmax(sm >= 0.25 * sm.max()))
    k = lowest + int(np.argmax(sm[lowest:lowest + 4]))
    z0 = 0.5 * (edges[k] + edges[k + 1])
    q = points[sel][np.abs(hs - z0) < PLANE_INLIER_M]
    if len(q) < 100:
        return c
    centre = q.mean(axis=0)
    nk = np.linalg.svd(q - centre, full_matrices=False)[2][2]
    if nk @ n < 0:
        nk = -nk
    if nk @ n < math.cos(math.radians(10.0)):  # not the same plate's floor
        return c
    plane = _Plane(nk, -float(nk @ centre))
    on = c.center - (c.center @ nk + plane.offset) * nk
    return _Circle(plane, on, c.radius_m, c.coverage, c.rim_m)


def _frame(c: _Circle) -> np.ndarray:
    """T_plate_camera of a circle: z = its plane's normal, origin = its centre, x = camera x on the plane."""
    z = c.plane.normal
    x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R_cp = np.stack([x, y, z])  # rows: plate axes in the camera frame -> camera-to-plate rotation
    T = np.eye(4)
    T[:3, :3] = R_cp
    T[:3, 3] = -R_cp @ c.center
    return T


def estimate_plate_frame(obs, seed: int = 0) -> PlateFrame:
    """The plate frame of an observation, from its depth (any given ``camera_pose`` is ignored).

    Args:
        obs: a :class:`perception.Observation` (only its depth and K are read).
        seed: RANSAC seed.
    Returns:
        :class:`PlateFrame`: the (4, 4) T_plate_camera, m, with ``confidence`` and ``radius_m``.
    Raises:
        PlateNotFoundError: no plate in view (the message says what was missing).
    """
    return plate_frame_from_depth(obs.depth, obs.K, seed)
