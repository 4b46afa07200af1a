"""Success predictors with one interface: ``predict(items, crops) -> (N, 3)``.

:class:`SpanetPredictor` wraps a trained network; :class:`FeaturePrior` reads the table.
:func:`make_predictor` is what the REPeat loop calls: the network when a checkpoint is given,
the prior otherwise; ``description`` says which one produced the numbers, for its output.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
import torch

from skills import FoodItem

from .checkpoint import load_checkpoint
from .crop import validate_crops
from .encoding import encode_items
from .errors import SpanetInputError
from .network import SpanetSoft
from .prior import FeaturePrior

__all__ = ["Predictor", "SpanetPredictor", "make_predictor"]


class Predictor(Protocol):
    """Anything that predicts success rates of (skewer, scoop, twirl) per item."""

    description: str

    def predict(self, items: Sequence[FoodItem], crops: np.ndarray | None) -> np.ndarray: ...


class SpanetPredictor:
    """A :class:`SpanetSoft` network behind the predictor interface."""

    def __init__(self, model: SpanetSoft, metadata: dict | None = None, source: str = "in-memory network") -> None:
        self.model = model.eval()
        self.metadata = dict(metadata or {})
        self.source = source

    @classmethod
    def from_checkpoint(cls, path: str | Path, **load_kwargs) -> SpanetPredictor:
        """Load with :func:`load_checkpoint` (which refuses mismatching metadata)."""
        model, meta = load_checkpoint(path, **load_kwargs)
        return cls(model, meta, source=str(path))

    @property
    def description(self) -> str:
        h = self.metadata.get("data_hash", "unknown data")
        return f"SPANet-soft network ({self.source}, trained on {h})"

    def predict(self, items: Sequence[FoodItem], crops) -> np.ndarray:
        """Success rates of each item.

        Args:
            items: N :class:`skills.FoodItem` (environment and bite size are read from them).
            crops: (N, 3, 288, 288) float crops in [0, 1] (numpy or torch), e.g. stacked
                :func:`crop_item` outputs.

        Returns:
            (N, 3) float64 rates in [0, 1] for (skewer, scoop, twirl).
        """
        items = list(items)
        if crops is None:
            raise SpanetInputError("the network needs crops: (N, 3, 288, 288) float in [0, 1]")
        validate_crops(crops, n=len(items))
        env, size = encode_items(items)
        x = crops if isinstance(crops, torch.Tensor) else torch.from_numpy(np.ascontiguousarray(crops))
        with torch.inference_mode():
            out = self.model(x.float(), torch.from_numpy(env), torch.from_numpy(size))
        return out.double().numpy()


def make_predictor(checkpoint: str | Path | None = None) -> SpanetPredictor | FeaturePrior:
    """The network from ``checkpoint`` if given, else the shipped :class:`FeaturePrior`."""
    if checkpoint is None:
        return FeaturePrior()
    return SpanetPredictor.from_checkpoint(checkpoint)
