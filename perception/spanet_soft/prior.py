"""The feature prior: success rates looked up in a documented table instead of learned.

The table is data, so it lives in ``feature_prior.toml`` (package data), not in Python: a
user who measures their own robot's rates edits numbers and the reasons next to them
without touching code, TOML keeps a comment and a ``why`` beside every number, and the
loader below checks the file is complete (every food x action x environment x bite size)
before anything uses it. The numbers, their sources and the reasoning are in the file.
"""
from __future__ import annotations

import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from skills import FOOD_CLASSES, FoodItem
from skills.food import RESTING

from .crop import validate_crops
from .encoding import ACTIONS, BITE_SIZE_ORDER, ENVIRONMENT_ORDER
from .errors import PriorTableError, SpanetInputError

__all__ = ["DEFAULT_TABLE", "FeaturePrior", "PriorTable", "load_prior_table"]

#: The shipped table: ``perception/spanet_soft/feature_prior.toml``.
DEFAULT_TABLE = "feature_prior.toml"
SCHEMA_VERSION = 1
_TOP_KEYS = {"schema_version", "actions", "columns", "threshold", "sources"}
_FOOD_KEYS = {"why", *ACTIONS}
_ACTION_KEYS = {"isolated", "wall", "on_side", "sources", "why"}


@dataclass(frozen=True)
class PriorTable:
    """A validated prior table.

    Attributes:
        rates: (10, 3, 2, 2, 2) success rates in [0, 1], indexed
            [food (FOOD_CLASSES), action (ACTIONS), environment (ENVIRONMENT_ORDER),
            bite size (BITE_SIZE_ORDER), resting (skills RESTING: flat, on_side)].
        why: ``{(food, action): reasoning}`` and ``{(food, ""): food-level reasoning}``.
        sources: ``{(food, action): (source keys)}``.
        citations: ``{source key: citation text}``.
        path: where the table was read from.
    """

    rates: np.ndarray
    why: dict
    sources: dict
    citations: dict
    path: str

    def rate(self, food_class: str, action: str, environment: str, bite_sized: bool, resting: str = "flat") -> float:
        """Success rate of one (food, action, environment, bite size, resting) cell."""
        if food_class not in FOOD_CLASSES:
            raise SpanetInputError(f"food class {food_class!r} is not known; allowed: {', '.join(FOOD_CLASSES)}")
        if action not in ACTIONS:
            raise SpanetInputError(f"action {action!r} is not known; allowed: {', '.join(ACTIONS)}")
        if environment not in ENVIRONMENT_ORDER:
            raise SpanetInputError(f"environment {environment!r} is not known; allowed: {', '.join(ENVIRONMENT_ORDER)}")
        if resting not in RESTING:
            raise SpanetInputError(f"resting {resting!r} is not known; allowed: {', '.join(RESTING)}")
        return float(
            self.rates[
                FOOD_CLASSES.index(food_class),
                ACTIONS.index(action),
                ENVIRONMENT_ORDER.index(environment),
                0 if bite_sized else 1,
                RESTING.index(resting),
            ]
        )


def _fail(path: str, key: str, msg: str) -> PriorTableError:
    return PriorTableError(f"{path}: {key}: {msg}")


def _pair(path: str, key: str, value) -> list[float]:
    if not isinstance(value, list) or len(value) != 2:
        raise _fail(path, key, f"must be a list of 2 rates [{', '.join(BITE_SIZE_ORDER)}], got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= float(v) <= 1.0:
            raise _fail(path, key, f"rate {v!r} must be a number in [0, 1]")
        out.append(float(v))
    return out


def _unknown(path: str, key: str, table: dict, allowed: set) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise _fail(path, key, f"unknown key(s) {', '.join(extra)}; allowed: {', '.join(sorted(allowed))}")


def load_prior_table(path: str | Path | None = None) -> PriorTable:
    """Read and validate a prior table (default: the shipped ``feature_prior.toml``).

    Checks: schema version; ``actions`` and ``columns`` equal this code's orders; every food of
    :data:`skills.FOOD_CLASSES` present with every action; every action table has
    ``isolated`` and ``wall`` rate pairs in [0, 1], a non-empty ``why`` and ``sources`` that
    are keys of ``[sources]``; ``on_side`` (optional) has both environments; no unknown keys.
    Raises :class:`PriorTableError` naming the file and key.
    """
    if path is None:
        ref = resources.files(__package__).joinpath(DEFAULT_TABLE)
        text, where = ref.read_text(encoding="utf-8"), str(ref)
    else:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as e:
            raise PriorTableError(f"{p}: cannot read the prior table: {e.strerror}") from e
        where = str(p)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise PriorTableError(f"{where}: not valid TOML: {e}") from e

    _unknown(where, "(top level)", doc, _TOP_KEYS | set(FOOD_CLASSES))
    if doc.get("schema_version") != SCHEMA_VERSION:
        raise _fail(where, "schema_version", f"= {doc.get('schema_version')!r}; this code reads {SCHEMA_VERSION}")
    if doc.get("actions") != list(ACTIONS):
        raise _fail(where, "actions", f"= {doc.get('actions')!r}; must be {list(ACTIONS)}")
    if doc.get("columns") != list(BITE_SIZE_ORDER):
        raise _fail(where, "columns", f"= {doc.get('columns')!r}; must be {list(BITE_SIZE_ORDER)}")
    citations = doc.get("sources")
    if not isinstance(citations, dict) or not citations:
        raise _fail(where, "sources", "missing: a table of source key = citation")

    rates = np.zeros((len(FOOD_CLASSES), len(ACTIONS), 2, 2, 2))
    why: dict = {}
    sources: dict = {}
    for fi, food in enumerate(FOOD_CLASSES):
        ft = doc.get(food)
        if not isinstance(ft, dict):
            raise _fail(where, food, f"missing: every food must have a table; foods: {', '.join(FOOD_CLASSES)}")
        _unknown(where, food, ft, _FOOD_KEYS)
        if not isinstance(ft.get("why"), str) or not ft["why"].strip():
            raise _fail(where, f"{food}.why", "missing: say why this food behaves as it does")
        why[(food, "")] = ft["why"]
        for ai, action in enumerate(ACTIONS):
            key = f"{food}.{action}"
            at = ft.get(action)
            if not isinstance(at, dict):
                raise _fail(where, key, f"missing: every food needs rates for all actions ({', '.join(ACTIONS)})")
            _unknown(where, key, at, _ACTION_KEYS)
            for ei, env in enumerate(ENVIRONMENT_ORDER):
                if env not in at:
                    raise _fail(where, f"{key}.{env}", "missing: rates [bite_sized, not_bite_sized] are required")
                flat = _pair(where, f"{key}.{env}", at[env])
                rates[fi, ai, ei, :, 0] = flat
                rates[fi, ai, ei, :, 1] = flat  # orientation does not matter unless on_side says so
            if "on_side" in at:
                side = at["on_side"]
                if not isinstance(side, dict):
                    raise _fail(where, f"{key}.on_side", "must be a table { isolated = [..], wall = [..] }")
                _unknown(where, f"{key}.on_side", side, set(ENVIRONMENT_ORDER))
                for ei, env in enumerate(ENVIRONMENT_ORDER):
                    if env not in side:
                        raise _fail(where, f"{key}.on_side.{env}", "missing: on_side needs both environments")
                    rates[fi, ai, ei, :, 1] = _pair(where, f"{key}.on_side.{env}", side[env])
            if not isinstance(at.get("why"), str) or not at["why"].strip():
                raise _fail(where, f"{key}.why", "missing: give the reasoning next to the numbers")
            src = at.get("sources")
            if not isinstance(src, list) or not src:
                raise _fail(where, f"{key}.sources", "missing: list the [sources] keys these numbers come from")
            for s in src:
                if s not in citations:
                    raise _fail(where, f"{key}.sources", f"{s!r} is not a key of [sources]; known: {', '.join(citations)}")
            why[(food, action)] = at["why"]
            sources[(food, action)] = tuple(src)
    rates.setflags(write=False)
    return PriorTable(rates=rates, why=why, sources=sources, citations=dict(citations), path=where)


class FeaturePrior:
    """Default success predictor: the documented table, no learning.

    ``predict(items, crops)`` has the interface of the network's predictor
    (:class:`perception.spanet_soft.SpanetPredictor`); the crops are validated when given but
    not used: the table's features (food class, environment, bite size, resting) come from
    the items.
    """

    def __init__(self, table: PriorTable | str | Path | None = None) -> None:
        self.table = table if isinstance(table, PriorTable) else load_prior_table(table)

    @property
    def description(self) -> str:
        """One line for reports: which predictor made the numbers."""
        return f"feature prior (table {self.table.path})"

    def predict(self, items: Sequence[FoodItem], crops: np.ndarray | None = None) -> np.ndarray:
        """Success rates of each item.

        Args:
            items: N :class:`skills.FoodItem`.
            crops: (N, 3, 288, 288) float crops in [0, 1], or None (not used by the table).

        Returns:
            (N, 3) float64 rates in [0, 1] for :data:`ACTIONS` = (skewer, scoop, twirl).
        """
        items = list(items)
        for i, it in enumerate(items):
            if not isinstance(it, FoodItem):
                raise SpanetInputError(f"items[{i}] is a {type(it).__name__}, expected skills.FoodItem")
        if crops is not None:
            validate_crops(crops, n=len(items))
        out = np.zeros((len(items), len(ACTIONS)))
        for i, it in enumerate(items):
            for a, action in enumerate(ACTIONS):
                out[i, a] = self.table.rate(it.food_class, action, it.environment, it.bite_sized, it.resting)
        return out

    def explain(self, food_class: str, action: str) -> str:
        """The table's reasoning for one food and action, with its sources."""
        if (food_class, action) not in self.table.why:
            raise SpanetInputError(
                f"no entry for ({food_class!r}, {action!r}); foods: {', '.join(FOOD_CLASSES)}; actions: {', '.join(ACTIONS)}"
            )
        src = ", ".join(self.table.sources[(food_class, action)])
        return f"{self.table.why[(food_class, action)]} [{src}]"
