"""Food class of a segmented instance from colour and texture (no learned weights).

Features of an instance: mean CIELAB colour (L*, a*, b*) and texture strength (RMS of L* after
removing a 2 px Gaussian blur), over the mask eroded by 2 px so that walls and edges (shaded,
mixed with the plate) do not bias the colour. The class is the nearest prototype in feature
space scaled by :data:`FEATURE_SCALE`.

Prototypes come from :mod:`perception.palette`: each food's texture painted at the image's pixel
footprint. For real foods, build prototypes from labelled examples with
:meth:`Prototypes.from_samples` (a few crops per food are enough for this nearest-mean rule).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from skills import FOOD_CLASSES

#: A feature vector whose scaled squared distance to every prototype exceeds this is no food of
#: the ten classes ("unknown"): the chi-square 99.9 % point for 4 degrees of freedom, i.e. a
#: food that far from every class is one in a thousand under the spread FEATURE_SCALE models.
#: (Items of the synthetic plates lie within 1.1 of their class; of the real development
#: frames' toy foods three quarters lie beyond it.)
UNKNOWN_D2 = 18.5
#: Feature scales (L*, a*, b*, texture RMS in L* units): differences of this size count as one
#: standard deviation. Lab channels ~5 units: the spread of one food's mean colour under the
#: renderer's shading and sensor noise; texture ~1.5 L* units.
FEATURE_SCALE = np.array([8.0, 5.0, 5.0, 1.5])


def to_lab(rgb_u8: np.ndarray) -> np.ndarray:
    """CIE L*a*b* of an (H, W, 3) uint8 RGB image: (H, W, 3) float32, L* in [0, 100]."""
    import cv2

    return cv2.cvtColor(rgb_u8.astype(np.float32) / 255.0, cv2.COLOR_RGB2LAB)


def highpass(L: np.ndarray) -> np.ndarray:
    """Texture: L* minus its Gaussian blur (sigma 2 px), (H, W) float32, same units as L*."""
    import cv2

    return L - cv2.GaussianBlur(L, (0, 0), 2.0)


def features(rgb: np.ndarray, mask: np.ndarray, lab: np.ndarray | None = None, hp: np.ndarray | None = None) -> np.ndarray:
    """(4,) features (L*, a*, b*, texture) of the pixels of ``mask`` in ``rgb`` (H, W, 3) uint8."""
    import cv2

    m = np.asarray(mask, bool)
    if not m.any():
        raise ValueError("features of an empty mask")
    lab = to_lab(rgb) if lab is None else lab
    rows, cols = np.nonzero(m)
    r0, r1 = max(rows.min() - 6, 0), rows.max() + 7
    c0, c1 = max(cols.min() - 6, 0), cols.max() + 7
    sm, L = m[r0:r1, c0:c1], lab[r0:r1, c0:c1, 0]
    # texture: L* minus its blur taken over the mask only, so the contrast with the plate at the
    # item's outline does not count as texture (it would dominate small items)
    w = cv2.GaussianBlur(sm.astype(np.float32), (0, 0), 2.0)
    blur = cv2.GaussianBlur(np.where(sm, L, 0).astype(np.float32), (0, 0), 2.0) / np.maximum(w, 1e-6)
    hp_local = L - blur
    if sm.sum() > 200:
        e = cv2.erode(sm.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        if e.sum() >= 50:
            sm = e
    v = lab[r0:r1, c0:c1][sm]
    return np.array([*v.mean(axis=0), float(np.sqrt(np.mean(hp_local[sm] ** 2)))])


@dataclass(frozen=True, eq=False)
class Prototypes:
    """Per-class mean features: ``labels`` (K,) and ``means`` (K, 4)."""

    labels: tuple[str, ...]
    means: np.ndarray

    def classify(self, f: np.ndarray) -> tuple[str, float, np.ndarray]:
        """Nearest prototype -> (label, confidence in (0, 1], (K,) scaled squared distances)."""
        d = np.sum(((self.means - f[None]) / FEATURE_SCALE) ** 2, axis=1)
        w = np.exp(-0.5 * (d - d.min()))
        k = int(np.argmin(d))
        return self.labels[k], float(w[k] / w.sum()), d

    def label(self, f: np.ndarray) -> tuple[str, float]:
        """:meth:`classify`, but a feature vector farther than :data:`UNKNOWN_D2` from every
        prototype is ``skills.UNKNOWN_FOOD``, with a low confidence (at most 0.5, falling with
        the distance) -> (label, confidence)."""
        from skills import UNKNOWN_FOOD

        label, conf, d = self.classify(f)
        dmin = float(d.min())
        if dmin > UNKNOWN_D2:
            return UNKNOWN_FOOD, 0.5 * UNKNOWN_D2 / dmin
        return label, conf

    @classmethod
    def from_samples(cls, samples) -> Prototypes:
        """Prototypes from labelled examples: an iterable of (rgb (H, W, 3) uint8, mask (H, W) bool, label)."""
        acc: dict[str, list[np.ndarray]] = {}
        for rgb, mask, label in samples:
            acc.setdefault(label, []).append(features(rgb, mask))
        labels = tuple(sorted(acc))
        return cls(labels, np.array([np.mean(acc[k], axis=0) for k in labels]))


@lru_cache(maxsize=8)
def palette_prototypes(pixel_m: float = 7.0e-4) -> Prototypes:
    """Prototypes painted from :mod:`perception.palette` at ``pixel_m`` metres per pixel.

    Each food's texture is painted on a 96 x 96 patch with the image pipeline's sensor noise
    (sigma 2/255) so that the texture feature sees what a camera would.
    """
    rng = np.random.default_rng(12345)
    pix = round(float(pixel_m), 5)
    means = []
    for food in FOOD_CLASSES:
        rgb = (painted_patch(food, 96, rng, pix) * 255 + 0.5).astype(np.uint8)
        means.append(features(rgb, np.ones((96, 96), bool)))
    return Prototypes(FOOD_CLASSES, np.array(means))


def painted_patch(food: str, n: int, rng: np.random.Generator, pixel_m: float) -> np.ndarray:
    """(n, n, 3) float RGB in [0, 1]: a food's palette texture at ``pixel_m`` m/px with the
    camera's sensor noise (sigma 2/255), as a camera would see a patch of it."""
    from .palette import texture

    t = texture(food, (n, n), rng, pixel_m, center_cell=((n - 1) / 2, (n - 1) / 2), radius_cells=n / 2)
    return np.clip(t * 0.98 + rng.normal(0.0, 2.0 / 255.0, t.shape), 0, 1)
