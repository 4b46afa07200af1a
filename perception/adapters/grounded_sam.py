"""Open-vocabulary food segmentation (Grounded-SAM in the paper) behind a small interface.

Model interface (what a loader returns)::

    model.predict(rgb (H, W, 3) uint8, prompts: list[str]) -> list of (mask (H, W) bool, prompt str, score float)

The adapter owns the mapping from text prompts to food classes: every class has a list of
prompts (the paper's red-velvet prompt list is the kind of thing users configure), detections
are mapped back to their class, filtered by score and de-duplicated by mask overlap.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from ..errors import AdapterError
from ..observation import Observation
from ..segment import Instance
from ._local import require_module, require_path

#: Text prompts per food class; users extend or replace them (``OpenVocabSegmenter(prompts=...)``).
DEFAULT_PROMPTS: dict[str, tuple[str, ...]] = {
    "jello": ("red jello", "jelly cube", "gelatin dessert"),
    "tofu": ("tofu", "white tofu cube", "bean curd"),
    "mashed_potato": ("mashed potato", "potato puree"),
    "avocado": ("avocado", "avocado slice", "green avocado"),
    "oatmeal": ("oatmeal", "porridge"),
    "rice": ("white rice", "cooked rice"),
    "red_velvet_cake": ("red velvet cake", "red cake with white cream", "cake slice", "red sponge cake"),
    "banana": ("banana", "banana slice"),
    "spaghetti": ("spaghetti", "noodles", "pasta"),
    "mac_and_cheese": ("mac and cheese", "macaroni and cheese", "macaroni"),
}


class OpenVocabSegmenter:
    """Food instances from an open-vocabulary detector/segmenter.

    Args:
        model: object with ``predict(rgb, prompts)`` (see the module docstring).
        prompts: food class -> text prompts.
        min_score: detections below this score are dropped.
        max_overlap: a mask overlapping an already kept one by more than this IoU is dropped
            (several prompts of one class often fire on the same item).
    """

    def __init__(self, model, prompts: Mapping[str, Sequence[str]] | None = None, min_score: float = 0.3,
                 max_overlap: float = 0.5):
        if not hasattr(model, "predict"):
            raise AdapterError("the open-vocabulary model must have predict(rgb, prompts)")
        self.model = model
        self.prompts = {k: tuple(v) for k, v in (prompts or DEFAULT_PROMPTS).items()}
        self._class_of = {p: food for food, ps in self.prompts.items() for p in ps}
        self.min_score = float(min_score)
        self.max_overlap = float(max_overlap)

    @classmethod
    def from_path(cls, path: str | Path, prompts=None, loader: Callable[[Path], object] | None = None, **kw) -> OpenVocabSegmenter:
        """Load the model from a local path with ``loader(path)`` (default: Grounded-SAM)."""
        p = require_path(path, "Grounded-SAM")
        return cls((loader or load_grounded_sam)(p), prompts, **kw)

    def segment(self, obs: Observation) -> list[Instance]:
        """Instances (highest score first), labels mapped to food classes; [] when nothing is found."""
        dets = self.model.predict(obs.rgb, list(self._class_of))
        kept: list[Instance] = []
        for mask, prompt, score in sorted(dets, key=lambda d: -float(d[2])):
            m = np.asarray(mask)
            if m.shape != (obs.height, obs.width):
                raise AdapterError(f"model returned a mask of shape {m.shape}, expected {(obs.height, obs.width)}")
            m = m.astype(bool)
            if float(score) < self.min_score or not m.any():
                continue
            if prompt not in self._class_of:
                raise AdapterError(f"model returned prompt {prompt!r} that was not asked for")
            if any((m & k.mask).sum() / (m | k.mask).sum() > self.max_overlap for k in kept):
                continue
            kept.append(Instance(m, self._class_of[prompt], float(np.clip(score, 0, 1)), source="grounded_sam"))
        return kept

    __call__ = segment


def load_grounded_sam(path: Path):
    """Grounded-SAM from a local folder: ``groundingdino.cfg.py``, ``groundingdino.pth``, ``sam.pth``.

    Needs the ``groundingdino`` and ``segment_anything`` packages; raises
    AdapterUnavailableError when they or the files are missing. No file is downloaded.
    """
    files = {k: path / f for k, f in (("cfg", "groundingdino.cfg.py"), ("dino", "groundingdino.pth"), ("sam", "sam.pth"))}
    for f in files.values():
        require_path(f, "Grounded-SAM")
    gd = require_module("groundingdino.util.inference", "Grounded-SAM")
    sa = require_module("segment_anything", "Grounded-SAM")
    dino = gd.load_model(str(files["cfg"]), str(files["dino"]))
    sam = sa.SamPredictor(sa.sam_model_registry["default"](checkpoint=str(files["sam"])))

    class _GroundedSAM:
        def predict(self, rgb, prompts):  # pragma: no cover - needs the real packages and weights
            import torch

            h, w = rgb.shape[:2]
            image = gd.load_image_from_array(rgb) if hasattr(gd, "load_image_from_array") else None
            boxes, logits, phrases = gd.predict(model=dino, image=image, caption=" . ".join(prompts),
                                                box_threshold=0.3, text_threshold=0.25)
            sam.set_image(rgb)
            out = []
            for box, score, phrase in zip(boxes, logits, phrases, strict=True):
                cx, cy, bw, bh = (box * torch.tensor([w, h, w, h])).tolist()
                xyxy = np.array([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2])
                masks, _, _ = sam.predict(box=xyxy, multimask_output=False)
                match = next((p for p in prompts if p in phrase), None)
                if match is not None:
                    out.append((masks[0].astype(bool), match, float(score)))
            return out

    return _GroundedSAM()
