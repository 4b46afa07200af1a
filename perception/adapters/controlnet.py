"""Depth-conditioned image generation (ControlNet in the paper) for Sim2Real.

Model interface (what a loader returns)::

    model.generate(rgb (H, W, 3) uint8, depth (H, W) float32 m, prompt: str) -> (H, W, 3) uint8

The adapter builds the prompt from the food classes in view (the paper trains one ControlNet
per food category with food-property prompts) and checks what comes back. Use it as the
``generator`` of :func:`perception.sim2real`.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from ..errors import AdapterError
from ._local import require_module, require_path

#: Food-property phrases for the prompt (users replace them with their own).
DEFAULT_DESCRIPTIONS: dict[str, str] = {
    "jello": "glossy red jello cubes", "tofu": "soft white tofu", "mashed_potato": "creamy mashed potato",
    "avocado": "ripe green avocado", "oatmeal": "thick oatmeal porridge", "rice": "sticky white rice",
    "red_velvet_cake": "red velvet cake with white cream", "banana": "banana slices", "spaghetti": "cooked spaghetti",
    "mac_and_cheese": "macaroni and cheese",
}


class ControlNetRenderer:
    """Repaint a rendered plate with a depth-conditioned generative model.

    Args:
        model: object with ``generate(rgb, depth, prompt)``.
        descriptions: food class -> prompt phrase.
        template: prompt template; ``{foods}`` becomes the phrases joined by ", ".
    """

    def __init__(self, model, descriptions: Mapping[str, str] | None = None,
                 template: str = "a photo of {foods} on a white plate, top view"):
        if not hasattr(model, "generate"):
            raise AdapterError("the ControlNet model must have generate(rgb, depth, prompt)")
        self.model = model
        self.descriptions = dict(descriptions or DEFAULT_DESCRIPTIONS)
        self.template = template

    @classmethod
    def from_path(cls, path: str | Path, loader: Callable[[Path], object] | None = None, **kw) -> ControlNetRenderer:
        """Load from a local folder with ``loader(path)`` (default: diffusers ControlNet, offline)."""
        return cls((loader or load_controlnet)(require_path(path, "ControlNet")), **kw)

    def prompt(self, labels: Sequence[str]) -> str:
        foods = [self.descriptions.get(k, k.replace("_", " ")) for k in dict.fromkeys(labels)]
        return self.template.format(foods=", ".join(foods) if foods else "food")

    def __call__(self, rgb: np.ndarray, depth: np.ndarray, labels: Sequence[str] = ()) -> np.ndarray:
        out = np.asarray(self.model.generate(rgb, depth, self.prompt(labels)))
        if out.shape != rgb.shape or out.dtype != np.uint8:
            raise AdapterError(f"ControlNet returned {out.dtype} {out.shape}, expected uint8 {rgb.shape}")
        return out


def load_controlnet(path: Path):
    """diffusers ControlNet (depth) + Stable Diffusion from one local folder: ``controlnet/`` and ``base/``."""
    for sub in ("controlnet", "base"):
        require_path(path / sub, "ControlNet")
    dif = require_module("diffusers", "ControlNet")
    cn = dif.ControlNetModel.from_pretrained(str(path / "controlnet"), local_files_only=True)
    pipe = dif.StableDiffusionControlNetPipeline.from_pretrained(str(path / "base"), controlnet=cn, local_files_only=True)

    class _ControlNet:
        def generate(self, rgb, depth, prompt):  # pragma: no cover - needs the real package and weights
            from PIL import Image

            d = depth.astype(np.float64)
            v = d > 0
            near = np.where(v, (d.max() - d) / max(float(np.ptp(d[v])) if v.any() else 1.0, 1e-9), 0.0)
            cond = Image.fromarray((np.repeat(near[..., None], 3, -1) * 255).astype(np.uint8))
            img = pipe(prompt, image=cond, height=rgb.shape[0], width=rgb.shape[1], num_inference_steps=20).images[0]
            return np.asarray(img.convert("RGB"), dtype=np.uint8)

    return _ControlNet()
