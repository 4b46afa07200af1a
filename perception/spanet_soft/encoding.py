"""The fixed vocabularies of SPANet-soft and the one-hot encodings of its side inputs.

The order of these tuples is part of every checkpoint's metadata: a network trained with one
order must never be read with another (see :mod:`.checkpoint`).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from skills import ACQUISITION, ENVIRONMENTS, FoodItem

from .errors import SpanetInputError

#: Output order of every success-rate vector (paper, "SPANet-soft": skewering, scooping,
#: twirling): :data:`skills.ACQUISITION` itself, the project's one list of action names.
ACTIONS: tuple[str, ...] = ACQUISITION
#: Environment one-hot order (paper: isolated / wall). Same order as :data:`skills.ENVIRONMENTS`.
ENVIRONMENT_ORDER: tuple[str, ...] = tuple(ENVIRONMENTS)
#: Bite-size one-hot order.
BITE_SIZE_ORDER: tuple[str, ...] = ("bite_sized", "not_bite_sized")
#: Side of the square crop the network takes, pixels (paper: 288 x 288 x 3).
CROP_SIZE: int = 288

__all__ = [
    "ACTIONS",
    "BITE_SIZE_ORDER",
    "CROP_SIZE",
    "ENVIRONMENT_ORDER",
    "action_index",
    "encode_bite_size",
    "encode_environment",
    "encode_items",
]


def action_index(action: str) -> int:
    """Index of ``action`` in :data:`ACTIONS`; :class:`SpanetInputError` if unknown."""
    if action not in ACTIONS:
        raise SpanetInputError(f"action {action!r} is not known; allowed: {', '.join(ACTIONS)}")
    return ACTIONS.index(action)


def encode_environment(environment: str) -> np.ndarray:
    """(2,) float32 one-hot of ``environment`` in :data:`ENVIRONMENT_ORDER`."""
    if environment not in ENVIRONMENT_ORDER:
        raise SpanetInputError(
            f"environment {environment!r} is not known; allowed: {', '.join(ENVIRONMENT_ORDER)}"
        )
    v = np.zeros(2, dtype=np.float32)
    v[ENVIRONMENT_ORDER.index(environment)] = 1.0
    return v


def encode_bite_size(bite_sized: bool) -> np.ndarray:
    """(2,) float32 one-hot in :data:`BITE_SIZE_ORDER`: [1, 0] bite-sized, [0, 1] not."""
    return np.array([1.0, 0.0] if bite_sized else [0.0, 1.0], dtype=np.float32)


def encode_items(items: Sequence[FoodItem]) -> tuple[np.ndarray, np.ndarray]:
    """Side inputs of the network for ``items``.

    Returns:
        env: (N, 2) float32 environment one-hots; size: (N, 2) float32 bite-size one-hots.
    """
    for i, item in enumerate(items):
        if not isinstance(item, FoodItem):
            raise SpanetInputError(f"items[{i}] is a {type(item).__name__}, expected skills.FoodItem")
    env = np.stack([encode_environment(it.environment) for it in items]) if items else np.zeros((0, 2), np.float32)
    size = np.stack([encode_bite_size(it.bite_sized) for it in items]) if items else np.zeros((0, 2), np.float32)
    return env, size
