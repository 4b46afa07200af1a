"""Trial logger: attempts written in the SPANet-soft dataset format (read back by its reader)."""
import numpy as np
import pytest

from hw_bridge.errors import ConfigError
from hw_bridge.food_on_fork import on_fork
from perception.spanet_soft import read_dataset
from repeat_feeding.trial_logger import TrialLogger
from skills import FoodItem


def test_on_fork_needs_three_seconds_of_load():
    t = np.arange(0, 4.0, 0.01)
    held = np.full_like(t, 0.08)
    assert on_fork(t, held, min_load_n=0.05)
    dropped = held.copy()
    dropped[t > 2.5] = 0.0  # fell off after 2.5 s
    assert not on_fork(t, dropped, min_load_n=0.05)
    blip = held.copy()
    blip[150] = 0.0  # a dip restarts the count: 1.5 s + 2.49 s, neither >= 3 s
    assert not on_fork(t, blip, min_load_n=0.05)
    with pytest.raises(ConfigError, match="min_load_n"):
        on_fork(t, held, 0.0)
    with pytest.raises(ConfigError, match="one length"):
        on_fork(t, held[:-1], 0.05)


def test_attempts_land_in_the_spanet_soft_dataset(tmp_path):
    log = TrialLogger(tmp_path)
    item = FoodItem(food_class="banana", centroid_m=(0.01, 0.0, 0.0), extent_m=(0.03, 0.028), height_m=0.012)
    crop = np.random.default_rng(0).integers(0, 255, (64, 48, 3), dtype=np.uint8)
    t = np.arange(0, 3.5, 0.01)
    log.log_from_wrench(crop, item, "skewer", t, np.full_like(t, 0.1), min_load_n=0.05)
    log.log(crop, item, "scoop", False)
    ds = read_dataset(tmp_path)
    assert len(ds) == 2
    assert [(r.food_class, r.attempt_action, r.attempt_success) for r in ds.records] == [
        ("banana", "skewer", True), ("banana", "scoop", False)]
    assert all(r.image.is_file() for r in ds.records)
