"""How the ten foods look: base colours and textures on a plate-frame grid.

One table for two users: :mod:`perception.synthetic` paints particles with it, and the
classical segmenter (:mod:`perception.foodclass`) derives its colour/texture prototypes from
the same textures. That is a calibration, not a law of nature: on real plates calibrate the
prototypes from labelled crops (``foodclass.Prototypes.from_samples``) or use the
open-vocabulary adapter.

Colours are sRGB in [0, 1], picked as plausible appearances of each food (the mpm presets'
display colours are close to one another for the pale foods, which a colour classifier cannot
use): red gel, off-white curd, pale-yellow mash, green flesh, beige porridge with flakes, white
grains, dark red crumb with cream crumbs, pale yellow slices with a seed ring, golden strands,
orange sauce with macaroni.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Foods that keep a block/slice shape (flat top) vs. foods that pile into a mound.
BLOCK_FOODS = ("jello", "tofu", "red_velvet_cake", "banana", "avocado")
PILE_FOODS = ("mashed_potato", "oatmeal", "rice", "spaghetti", "mac_and_cheese")


@dataclass(frozen=True)
class Appearance:
    """A food's look.

    Attributes:
        base: main colour, RGB in [0, 1].
        second: second colour (grain gaps, crumbs, seeds, strands' shadow, macaroni), RGB.
        texture: one of "smooth", "glossy", "speckle", "grains", "lumps", "flakes",
            "seeds", "strands", "tubes".
        amount: fraction or strength of the second colour, [0, 1].
    """

    base: tuple[float, float, float]
    second: tuple[float, float, float]
    texture: str
    amount: float


APPEARANCE: dict[str, Appearance] = {
    "jello": Appearance((0.80, 0.06, 0.14), (1.00, 0.55, 0.60), "glossy", 0.08),
    "tofu": Appearance((0.95, 0.93, 0.84), (0.88, 0.86, 0.76), "smooth", 0.3),
    "mashed_potato": Appearance((0.96, 0.90, 0.70), (0.86, 0.78, 0.55), "lumps", 0.5),
    "avocado": Appearance((0.62, 0.75, 0.28), (0.80, 0.85, 0.40), "smooth", 0.6),
    "oatmeal": Appearance((0.78, 0.66, 0.47), (0.58, 0.46, 0.30), "flakes", 0.35),
    "rice": Appearance((0.99, 0.99, 0.96), (0.70, 0.69, 0.64), "grains", 0.35),
    "red_velvet_cake": Appearance((0.50, 0.09, 0.11), (0.93, 0.90, 0.86), "speckle", 0.15),
    "banana": Appearance((0.98, 0.90, 0.55), (0.66, 0.52, 0.28), "seeds", 1.0),
    "spaghetti": Appearance((0.93, 0.78, 0.40), (0.60, 0.46, 0.20), "strands", 1.0),
    "mac_and_cheese": Appearance((0.98, 0.62, 0.12), (0.98, 0.84, 0.40), "tubes", 0.5),
}


def _smooth_noise(shape: tuple[int, int], rng: np.random.Generator, scale_cells: float) -> np.ndarray:
    """Zero-mean, unit-std smooth noise with correlation length ~scale_cells."""
    import cv2

    n: np.ndarray = rng.standard_normal(shape).astype(np.float32)
    if scale_cells > 0.5:
        k = int(2 * round(2 * scale_cells) + 1)
        n = cv2.GaussianBlur(n, (k, k), scale_cells)
    s = float(n.std())
    return n / s if s > 0 else n


def texture(food: str, shape: tuple[int, int], rng: np.random.Generator, cell_m: float,
            center_cell: tuple[float, float] | None = None, radius_cells: float | None = None) -> np.ndarray:
    """Paint a food's texture on a grid of square cells.

    Args:
        food: a food class.
        shape: (rows, cols) of the grid.
        rng: random generator (the texture is seeded through it).
        cell_m: cell size, m (textures have physical scales: a rice grain is ~5 mm long).
        center_cell, radius_cells: for "seeds" (banana slices): where the slice centre is and its radius.
    Returns:
        (rows, cols, 3) float32 RGB in [0, 1].
    """
    import cv2

    a = APPEARANCE[food]
    base, sec = np.array(a.base, np.float32), np.array(a.second, np.float32)
    mm = 1e-3 / cell_m  # cells per millimetre
    h, w = shape
    t: np.ndarray = np.zeros((h, w), np.float32)  # weight of the second colour
    shade = 1.0 + 0.03 * _smooth_noise(shape, rng, 3 * mm)
    if a.texture == "smooth":
        t = np.clip(0.5 + 0.5 * _smooth_noise(shape, rng, 4 * mm), 0, 1) * a.amount
    elif a.texture == "glossy":
        hl = _smooth_noise(shape, rng, 2.5 * mm)
        t = np.clip(hl - 1.6, 0, 1)  # sparse highlights
    elif a.texture == "speckle":
        t = (rng.random(shape) < a.amount).astype(np.float32)
        t = cv2.GaussianBlur(t, (3, 3), 0.6)
    elif a.texture == "lumps":
        t = np.clip(0.5 + 0.35 * _smooth_noise(shape, rng, 2.5 * mm), 0, 1) * a.amount
        shade = shade + 0.05 * _smooth_noise(shape, rng, 2 * mm)
    elif a.texture == "flakes":
        t = (_smooth_noise(shape, rng, 1.0 * mm) > 0.9).astype(np.float32)
    elif a.texture in ("grains", "tubes"):
        # grains: 5 x 2 mm ellipses; macaroni: 8 x 4 mm tubes with a dark bore
        length, width = (2.5, 1.0) if a.texture == "grains" else (4.0, 2.0)
        grains = np.zeros((h, w), np.float32)
        n = int(h * w / ((2 * length * mm) * (2 * width * mm)) * (1.6 if a.texture == "grains" else 0.5))
        for _ in range(n):
            c = (int(rng.integers(0, w)), int(rng.integers(0, h)))
            ang = float(rng.uniform(0, 180))
            axes = (max(1, int(round(length * mm))), max(1, int(round(width * mm))))
            cv2.ellipse(grains, c, axes, ang, 0, 360, 1.0, -1)
        if a.texture == "grains":
            t = (1.0 - grains) * 1.0  # gaps between grains show the shadow colour
        else:
            t = grains
    elif a.texture == "seeds":
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        cy, cx = center_cell if center_cell is not None else ((h - 1) / 2, (w - 1) / 2)
        r = np.hypot(yy - cy, xx - cx) / (radius_cells or (min(h, w) / 2))
        ring = np.exp(-((r - 0.35) / 0.08) ** 2) * (rng.random(shape) < 0.5)
        t = np.clip(ring + 0.15 * (r > 0.9), 0, 1) * a.amount
    elif a.texture == "strands":
        strands = np.zeros((h, w), np.float32)
        # strands are 60 mm long: seed them over the patch grown by 30 mm on every side so a
        # small patch is crossed by as many strands per area as a large one
        m30 = 30 * mm
        n = max(4, int((h + 2 * m30) * (w + 2 * m30) / (6 * mm * 6 * mm) * 0.8))
        for _ in range(n):
            x0, y0 = rng.uniform(-m30, w + m30), rng.uniform(-m30, h + m30)
            ang = rng.uniform(0, np.pi)
            s = np.linspace(-30 * mm, 30 * mm, 40)
            wob = 4 * mm * np.sin(s / (6 * mm) + rng.uniform(0, 6.3))
            px = x0 + s * np.cos(ang) - wob * np.sin(ang)
            py = y0 + s * np.sin(ang) + wob * np.cos(ang)
            pts = np.stack([px, py], -1).round().astype(np.int32)
            cv2.polylines(strands, [pts], False, 1.0, max(1, int(round(1.8 * mm))))
        t = 1.0 - strands
    else:  # pragma: no cover - the table above is closed
        raise ValueError(f"unknown texture {a.texture!r}")
    rgb = base[None, None] * (1 - t[..., None]) + sec[None, None] * t[..., None]
    return np.clip(rgb * shade[..., None], 0, 1).astype(np.float32)
