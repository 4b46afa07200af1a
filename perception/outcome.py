"""Food instances of a simulated outcome, from which item's particles each pixel of its render shows.

    inst, items = perception.outcome.outcome_instances(item_map, labels, on_plate)

The REPeat loop re-observes every simulated candidate; a simulation knows which food each of its
particles is, so its render (:func:`perception.sim2real.sim2real_indexed`) is segmented by that
instead of by colour (:func:`perception.segment` stays the segmenter of camera frames).
"""
from __future__ import annotations

import numpy as np

from .segment import Instance

#: Smallest instance :func:`outcome_instances` keeps, px (as ``SegmentConfig.min_area_px``).
OUTCOME_MIN_AREA_PX = 30


def outcome_instances(item_map: np.ndarray, labels: tuple[str, ...] | list[str], where: np.ndarray | None = None,
                      min_area_px: int = OUTCOME_MIN_AREA_PX) -> tuple[list[Instance], np.ndarray]:
    """Food instances of a simulated outcome, from which item's particles each pixel shows.

    A simulation knows which food every particle is, so its render is segmented by that instead
    of by colour: at fast quality a 3-5 cm^3 cut piece is only 25-45 splats, and a few highlight
    or wall-coloured splats move its mean colour to another food's (a jello piece read as cake),
    or it touches a neighbour of similar colour and merges with it.

    Args:
        item_map: (H, W) int, the item index of the particle each pixel shows, -1 for none.
        labels: food class of each item index.
        where: (H, W) bool, the pixels that may hold food (e.g. over the plate's flat surface:
            food flung off the plate is no item); None -> all.
        min_area_px: smallest instance kept, px.
    Returns:
        (instances, items): :class:`perception.segment.Instance` list, largest first, one per
        4-connected patch of one item's pixels (source "sim_item_map", confidence 1), and the
        (len(instances),) int array of the item each came from.
    """
    import cv2

    m = np.asarray(item_map)
    if where is not None:
        m = np.where(np.asarray(where, bool), m, -1)
    inst, owner = [], []
    for k in np.unique(m[m >= 0]):
        num, lab = cv2.connectedComponents((m == k).astype(np.uint8), connectivity=4)
        counts = np.bincount(lab.ravel(), minlength=num)
        for c in range(1, num):
            if counts[c] >= max(1, int(min_area_px)):
                inst.append(Instance(lab == c, labels[int(k)], 1.0, "sim_item_map"))
                owner.append(int(k))
    order = sorted(range(len(inst)), key=lambda i: -inst[i].area_px)
    return [inst[i] for i in order], np.array([owner[i] for i in order], dtype=np.int64)


def instance_volumes(instances: list[Instance], points_m: np.ndarray, particle_volume_m3: float, camera) -> np.ndarray:
    """The simulated volume under each instance: the particles of ``points_m`` (N, 3), in the
    camera's scene frame, m, whose image through ``camera`` (the ``mpm.Camera`` the outcome was
    rendered from) falls inside the instance's mask, times ``particle_volume_m3``.

    A render's splats make a crumb of a few particles look larger than it is (perception's
    volume of a 7-particle, 0.75 cm^3 crumb: 2.5 cm^3); the simulation knows how much food is there.

    Returns:
        (len(instances),) m^3.
    """
    if not instances:
        return np.zeros(0)
    h, w = instances[0].mask.shape
    u, v, z = camera.project(np.asarray(points_m, dtype=float))
    front = z > 1e-6
    u = np.round(u[front]).astype(np.int64)
    v = np.round(v[front]).astype(np.int64)
    inb = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    u, v = u[inb], v[inb]
    return np.array([float(np.count_nonzero(i.mask[v, u])) * particle_volume_m3 for i in instances])
