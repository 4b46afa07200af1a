"""The SPANet-soft dataset format: reading, validation, training targets and the data hash.

Format (schema version 1). A dataset is a directory::

    DIR/records.jsonl     one JSON object per line, one line per item crop
    DIR/images/*.png      the crops (RGB, any size; resized to 288 x 288 when read)

Each line has these fields (unknown fields are an error, so typos do not pass silently)::

    schema_version  1
    image           crop path relative to DIR, e.g. "images/1765600000000000000-1a2b3c4d.png"
    food_class      one of skills.FOOD_CLASSES
    environment     "isolated" | "wall"
    bite_sized      true | false
    resting         "flat" | "on_side"                      (optional, default "flat")
    and exactly one of
    success_rates   {"skewer": r, "scoop": r, "twirl": r}   empirical rates in [0, 1]
    attempt         {"action": "skewer"|"scoop"|"twirl", "success": true|false}
    optional:
    item            skills.FoodItem.to_dict() of the item (the trial logger records it)
    time_unix_s     when the record was written, s since the epoch

``success_rates`` lines are used as they are (SPANet trained on per-food empirical rates).
``attempt`` lines (one robot trial each, written by :func:`append_record`) become rates by
pooling all attempts of the same (food_class, environment, bite_sized, resting) group, with
the :class:`FeaturePrior`'s rate as a prior worth ``pseudo_count`` attempts: actions never
tried in a group keep the prior's rate instead of an undefined 0/0. All targets are clipped to
[0.01, 0.99] as SPANet does.
"""
from __future__ import annotations

import hashlib
import json
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from skills import ENVIRONMENTS, FOOD_CLASSES
from skills.food import RESTING

from .encoding import ACTIONS
from .errors import DatasetFormatError

__all__ = [
    "IMAGES_DIR",
    "RECORDS_FILE",
    "SCHEMA_VERSION",
    "Record",
    "SpanetDataset",
    "parse_record",
    "read_dataset",
]

SCHEMA_VERSION = 1
RECORDS_FILE = "records.jsonl"
IMAGES_DIR = "images"
#: SPANet clips its target rates to this range.
TARGET_CLIP = (0.01, 0.99)
_REQUIRED = ("schema_version", "image", "food_class", "environment", "bite_sized")
_OPTIONAL = ("resting", "success_rates", "attempt", "item", "time_unix_s")


@dataclass(frozen=True)
class Record:
    """One validated dataset line.

    Attributes:
        image: absolute path of the crop image.
        food_class, environment, bite_sized, resting: the item's features.
        success_rates: (3,) rates in ACTIONS order, or None for an attempt line.
        attempt_action, attempt_success: the trial of an attempt line, or None.
        line: 1-based line number in records.jsonl (for messages).
    """

    image: Path
    food_class: str
    environment: str
    bite_sized: bool
    resting: str
    success_rates: tuple[float, float, float] | None
    attempt_action: str | None
    attempt_success: bool | None
    line: int

    @property
    def group(self) -> tuple[str, str, bool, str]:
        """Key under which attempts are pooled into rates."""
        return (self.food_class, self.environment, self.bite_sized, self.resting)


@dataclass(frozen=True)
class SpanetDataset:
    """A read dataset.

    Attributes:
        root: the dataset directory.
        records: the validated lines, in file order.
        targets: (N, 3) float32 training targets in [0.01, 0.99], ACTIONS order.
        data_hash: "sha256:<hex>" over records.jsonl and every referenced image, in order.
    """

    root: Path
    records: tuple[Record, ...]
    targets: np.ndarray
    data_hash: str

    def __len__(self) -> int:
        return len(self.records)


def _choice(where: str, field: str, value, allowed) -> str:
    if value not in allowed:
        raise DatasetFormatError(f"{where}: field {field!r} = {value!r}; allowed: {', '.join(map(str, allowed))}")
    return value


def _rate(where: str, field: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= float(value) <= 1.0:
        raise DatasetFormatError(f"{where}: field {field!r} = {value!r} must be a number in [0, 1]")
    return float(value)


def parse_record(obj: dict, root: Path, where: str, line: int = 0) -> Record:
    """Validate one decoded JSON line. ``where`` prefixes messages (``file:line``)."""
    if not isinstance(obj, dict):
        raise DatasetFormatError(f"{where}: a line must be a JSON object, got {type(obj).__name__}")
    for k in _REQUIRED:
        if k not in obj:
            raise DatasetFormatError(f"{where}: missing field {k!r}; required: {', '.join(_REQUIRED)}")
    extra = sorted(set(obj) - set(_REQUIRED) - set(_OPTIONAL))
    if extra:
        raise DatasetFormatError(
            f"{where}: unknown field(s) {', '.join(map(repr, extra))}; allowed: {', '.join(_REQUIRED + _OPTIONAL)}"
        )
    if obj["schema_version"] != SCHEMA_VERSION:
        raise DatasetFormatError(f"{where}: field 'schema_version' = {obj['schema_version']!r}; this code reads {SCHEMA_VERSION}")
    img = obj["image"]
    if not isinstance(img, str) or not img or Path(img).is_absolute():
        raise DatasetFormatError(f"{where}: field 'image' = {img!r} must be a path relative to the dataset directory")
    image = (root / img).resolve()
    if not image.is_file():
        raise DatasetFormatError(f"{where}: field 'image': crop image {image} does not exist")
    food = _choice(where, "food_class", obj["food_class"], FOOD_CLASSES)
    env = _choice(where, "environment", obj["environment"], ENVIRONMENTS)
    if not isinstance(obj["bite_sized"], bool):
        raise DatasetFormatError(f"{where}: field 'bite_sized' = {obj['bite_sized']!r} must be true or false")
    resting = _choice(where, "resting", obj.get("resting", "flat"), RESTING)

    has_rates, has_attempt = "success_rates" in obj, "attempt" in obj
    if has_rates == has_attempt:
        raise DatasetFormatError(f"{where}: exactly one of 'success_rates' or 'attempt' is required, got {'both' if has_rates else 'neither'}")
    rates: tuple[float, float, float] | None = None
    action: str | None = None
    success: bool | None = None
    if has_rates:
        sr = obj["success_rates"]
        if not isinstance(sr, dict) or set(sr) != set(ACTIONS):
            got = sorted(sr) if isinstance(sr, dict) else sr
            raise DatasetFormatError(f"{where}: field 'success_rates' = {got!r} must map each of {', '.join(ACTIONS)} to a rate")
        r0, r1, r2 = (_rate(where, f"success_rates.{a}", sr[a]) for a in ACTIONS)  # ACTIONS: skewer, scoop, twirl
        rates = (r0, r1, r2)
    else:
        at = obj["attempt"]
        if not isinstance(at, dict) or set(at) != {"action", "success"}:
            raise DatasetFormatError(f"{where}: field 'attempt' = {at!r} must be {{\"action\": ..., \"success\": true|false}}")
        action = _choice(where, "attempt.action", at["action"], ACTIONS)
        if not isinstance(at["success"], bool):
            raise DatasetFormatError(f"{where}: field 'attempt.success' = {at['success']!r} must be true or false")
        success = at["success"]
    return Record(image, food, env, obj["bite_sized"], resting, rates, action, success, line)


def _targets(records: tuple[Record, ...], prior, pseudo_count: float) -> np.ndarray:
    succ: dict = defaultdict(lambda: np.zeros(len(ACTIONS)))
    tries: dict = defaultdict(lambda: np.zeros(len(ACTIONS)))
    for r in records:
        if r.attempt_action is not None:
            a = ACTIONS.index(r.attempt_action)
            tries[r.group][a] += 1.0
            succ[r.group][a] += 1.0 if r.attempt_success else 0.0
    out = np.zeros((len(records), len(ACTIONS)), dtype=np.float32)
    for i, r in enumerate(records):
        if r.success_rates is not None:
            out[i] = r.success_rates
            continue
        p = np.array([prior.table.rate(r.food_class, a, r.environment, r.bite_sized, r.resting) for a in ACTIONS])
        out[i] = (succ[r.group] + pseudo_count * p) / (tries[r.group] + pseudo_count)
    return np.clip(out, *TARGET_CLIP)


def read_dataset(dataset_dir: str | Path, prior=None, pseudo_count: float = 2.0) -> SpanetDataset:
    """Read and validate a dataset directory (format in this module's docstring).

    Args:
        dataset_dir: directory holding ``records.jsonl`` and the crop images.
        prior: :class:`FeaturePrior` used for attempt pooling (default: the shipped table).
        pseudo_count: weight of the prior in attempts, >= 0.

    Raises:
        DatasetFormatError: naming the file, line and field of the first problem.
    """
    root = Path(dataset_dir)
    if not root.is_dir():
        raise DatasetFormatError(f"{root}: dataset directory does not exist")
    path = root / RECORDS_FILE
    if not path.is_file():
        raise DatasetFormatError(f"{path}: missing; a dataset needs {RECORDS_FILE} (one JSON line per crop)")
    if pseudo_count < 0:
        raise DatasetFormatError(f"pseudo_count = {pseudo_count} must be >= 0")
    raw = path.read_bytes()
    try:
        text_all = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise DatasetFormatError(f"{path}: not UTF-8 text (byte {e.start}); records must be JSON lines") from e
    records = []
    for n, text in enumerate(text_all.splitlines(), start=1):
        if not text.strip():
            continue
        where = f"{path}:{n}"
        try:
            obj = json.loads(text)
        except json.JSONDecodeError as e:
            raise DatasetFormatError(f"{where}: not valid JSON ({e.msg} at column {e.colno})") from e
        records.append(parse_record(obj, root, where, n))
    if not records:
        raise DatasetFormatError(f"{path}: no records")
    h = hashlib.sha256(raw)
    for r in records:
        blob = r.image.read_bytes()
        # Decode once here so a broken image fails the read (exit 2), not epoch 37 of training.
        if cv2.imdecode(np.frombuffer(blob, np.uint8), cv2.IMREAD_COLOR) is None:
            raise DatasetFormatError(f"{path}:{r.line}: field 'image': {r.image} is not a readable image")
        h.update(blob)
    if prior is None:
        from .prior import FeaturePrior  # the table loads only when attempts need it

        prior = FeaturePrior() if any(r.attempt_action for r in records) else None
    recs = tuple(records)
    return SpanetDataset(root, recs, _targets(recs, prior, pseudo_count), f"sha256:{h.hexdigest()}")
