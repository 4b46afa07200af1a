"""Monocular depth (DepthAnything in the paper), scaled to metres against the plate plane.

Model interface (what a loader returns)::

    model.infer(rgb (H, W, 3) uint8) -> (H, W) float relative depth or relative disparity

Monocular networks give depth up to an unknown scale and shift (DepthAnything: affine-invariant
inverse depth). The plate fixes both: the camera pose puts the plate plane at z = 0 of the plate
frame, so every pixel whose ray meets the plate disc has a known metric depth if it sees the
plate; a robust affine fit (in disparity or depth, as the model outputs) on those pixels, with
food pixels rejected as outliers, turns the prediction into metres.
"""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from skills import Plate

from ..errors import AdapterError
from ..observation import Observation
from ._local import require_module, require_path


def plate_plane_depth(obs: Observation, plate: Plate, rim_width_m: float = 0.008) -> tuple[np.ndarray, np.ndarray]:
    """Known depths: (depth (H, W) m, (H, W) bool) of pixels whose ray meets the plate disc
    (z = 0) or the rim's top (z = rim height, radius + 1 mm .. radius + rim width - 1 mm).

    Two levels are needed: a camera looking straight down sees the plate disc at one depth
    only, which fixes one of the two affine unknowns; the rim top fixes the other.
    """
    o = obs.camera_position_m
    rays = obs.rays_plate()
    depth = np.zeros(rays.shape[:2])
    known = np.zeros(rays.shape[:2], bool)
    for z, r_lo, r_hi in ((plate.rim_height_m, plate.radius_m + 1e-3, plate.radius_m + rim_width_m - 1e-3),
                          (0.0, 0.0, plate.radius_m)):
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (z - o[2]) / rays[..., 2]
        hit = o + s[..., None] * rays
        r = np.hypot(hit[..., 0], hit[..., 1])
        on = (s > 0) & (r >= r_lo) & (r <= r_hi) & ~known
        depth[on], known[on] = s[on], True
    return depth, known


def scale_to_plate(relative: np.ndarray, obs: Observation, plate: Plate | None = None, output: str = "disparity",
                   iterations: int = 5) -> np.ndarray:
    """Metric depth (H, W) float32 m from a relative prediction, fitted to the plate plane.

    Args:
        relative: (H, W) the model's output.
        obs: the observation (intrinsics and camera_pose; its depth is not used).
        plate: the plate (its radius picks the fitting pixels).
        output: "disparity" (inverse depth, DepthAnything) or "depth".
        iterations: trimmed refits; each drops pixels whose residual exceeds 2.5 x the median
            absolute residual (food, rim).
    Raises:
        AdapterError: wrong shape, unknown output kind, or too few plate pixels to fit.
    """
    rel = np.asarray(relative, dtype=np.float64)
    if rel.shape != (obs.height, obs.width):
        raise AdapterError(f"relative depth has shape {rel.shape}, expected {(obs.height, obs.width)}")
    if output not in ("disparity", "depth"):
        raise AdapterError(f"output = {output!r}; allowed: disparity, depth")
    plate = plate or Plate()
    z, known = plate_plane_depth(obs, plate)
    use = known & np.isfinite(rel)
    if use.sum() < 20:
        raise AdapterError(f"only {int(use.sum())} pixels see the plate disc; need >= 20 to scale the depth")
    target = np.where(known, 1.0 / np.maximum(z, 1e-9), 0.0) if output == "disparity" else z
    x, y = rel[use], target[use]
    # each level (disc, rim top) weighs the same in the fit, however many pixels it has
    rim_level = np.abs(z[use] - np.median(z[use])) > 0.5 * plate.rim_height_m
    w = np.where(rim_level, 1.0 / max(int(rim_level.sum()), 1), 1.0 / max(int((~rim_level).sum()), 1))
    floor = 1e-3 * float(np.median(np.abs(y)))  # a perfect fit must not trim everything
    keep = np.ones(len(x), bool)
    for _ in range(iterations):
        sw = np.sqrt(w[keep])
        A = np.stack([x[keep], np.ones(int(keep.sum()))], 1) * sw[:, None]
        (a, b), *_ = np.linalg.lstsq(A, y[keep] * sw, rcond=None)
        res = np.abs(a * x + b - y)
        keep = res <= 2.5 * (float(np.median(res[keep])) + floor)
    pred = a * rel + b
    if output == "disparity":
        with np.errstate(divide="ignore"):
            depth = np.where(pred > 0, 1.0 / pred, 0.0)
    else:
        depth = np.maximum(pred, 0.0)
    return np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)


class MonocularDepth:
    """Replace (or fill) an observation's depth with a monocular estimate in metres.

    Args:
        model: object with ``infer(rgb) -> (H, W)`` relative depth/disparity.
        output: what the model returns: "disparity" or "depth".
        plate: plate whose plane fixes the scale.
    """

    def __init__(self, model, output: str = "disparity", plate: Plate | None = None):
        if not hasattr(model, "infer"):
            raise AdapterError("the monocular depth model must have infer(rgb)")
        if output not in ("disparity", "depth"):
            raise AdapterError(f"output = {output!r}; allowed: disparity, depth")
        self.model, self.output, self.plate = model, output, plate or Plate()

    @classmethod
    def from_path(cls, path: str | Path, loader: Callable[[Path], object] | None = None, **kw) -> MonocularDepth:
        """Load the model from a local folder with ``loader(path)`` (default: DepthAnything via transformers)."""
        return cls((loader or load_depth_anything)(require_path(path, "DepthAnything")), **kw)

    def estimate(self, obs: Observation) -> np.ndarray:
        """(H, W) float32 metric depth, m."""
        return scale_to_plate(self.model.infer(obs.rgb), obs, self.plate, self.output)

    def apply(self, obs: Observation, fill_only: bool = False) -> Observation:
        """The observation with monocular depth (everywhere, or only where the sensor had none)."""
        d = self.estimate(obs)
        if fill_only:
            d = np.where(obs.valid, obs.depth, d)
        return obs.with_depth(d)


def load_depth_anything(path: Path):
    """DepthAnything from a local Hugging Face folder (``config.json`` + weights), offline only."""
    require_path(path / "config.json", "DepthAnything")
    tr = require_module("transformers", "DepthAnything")
    proc = tr.AutoImageProcessor.from_pretrained(str(path), local_files_only=True)
    net = tr.AutoModelForDepthEstimation.from_pretrained(str(path), local_files_only=True)

    class _DepthAnything:
        def infer(self, rgb):  # pragma: no cover - needs the real package and weights
            import torch

            with torch.no_grad():
                out = net(**proc(images=rgb, return_tensors="pt")).predicted_depth
            out = torch.nn.functional.interpolate(out[:, None], size=rgb.shape[:2], mode="bicubic")[0, 0]
            return out.numpy()

    return _DepthAnything()
