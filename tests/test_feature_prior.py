"""The feature prior: table completeness, REPeat's decisions, validation, predict interface."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from perception.spanet_soft import ACTIONS, FeaturePrior, PriorTableError, SpanetInputError, load_prior_table
from perception.spanet_soft.prior import DEFAULT_TABLE
from skills import FOOD_CLASSES, FoodItem

THRESHOLD = 0.7  # REPeat: acquire directly at >= 0.7 (Gordon et al.)
TABLE_TEXT = (Path(__file__).parents[1] / "perception" / "spanet_soft" / DEFAULT_TABLE).read_text()


@pytest.fixture(scope="module")
def prior() -> FeaturePrior:
    return FeaturePrior()


def _rates(prior, food, env="isolated", bite=True, resting="flat"):
    r = prior.predict([FoodItem(food, (0.0, 0.0), environment=env, bite_sized=bite, resting=resting)])[0]
    return dict(zip(ACTIONS, r, strict=True))


def test_table_is_complete_and_documented():
    table = load_prior_table()
    assert table.rates.shape == (len(FOOD_CLASSES), len(ACTIONS), 2, 2, 2)
    assert np.all((table.rates >= 0) & (table.rates <= 1))
    for food in FOOD_CLASSES:
        assert table.why[(food, "")].strip()
        for action in ACTIONS:
            assert table.why[(food, action)].strip()
            assert all(s in table.citations for s in table.sources[(food, action)])


@pytest.mark.parametrize("food", ["rice", "mashed_potato", "mac_and_cheese", "oatmeal"])
def test_granular_and_paste_foods_need_a_wall_to_scoop(prior, food):
    for bite in (True, False):
        iso, wall = _rates(prior, food, "isolated", bite), _rates(prior, food, "wall", bite)
        assert max(iso.values()) < THRESHOLD, "isolated: REPeat must try a push"
        assert iso["scoop"] == max(iso.values())
        assert wall["scoop"] >= THRESHOLD > iso["scoop"], "pushed to a wall: direct scoop"


def test_banana_on_its_side_needs_a_flip(prior):
    side, flat = _rates(prior, "banana", resting="on_side"), _rates(prior, "banana", resting="flat")
    assert max(side.values()) < THRESHOLD
    assert flat["skewer"] >= THRESHOLD > side["skewer"]
    assert flat["skewer"] == max(flat.values())


@pytest.mark.parametrize("food", ["jello", "banana", "tofu", "red_velvet_cake", "avocado"])
def test_cutting_makes_solids_acquirable(prior, food):
    big, small = _rates(prior, food, bite=False), _rates(prior, food, bite=True)
    assert max(big.values()) < THRESHOLD
    assert small["skewer"] >= THRESHOLD > big["skewer"]


@pytest.mark.parametrize("env", ["isolated", "wall"])
@pytest.mark.parametrize("bite", [True, False])
def test_spaghetti_twirls_best(prior, env, bite):
    r = _rates(prior, "spaghetti", env, bite)
    assert r["twirl"] == max(r.values()) and r["twirl"] >= THRESHOLD


def test_orientation_matters_only_where_the_table_says(prior):
    for food in FOOD_CLASSES:
        if food == "banana":
            continue
        assert _rates(prior, food, resting="on_side") == _rates(prior, food, resting="flat")


def test_predict_interface_matches_the_network(prior):
    items = [FoodItem("rice", (0.0, 0.0), environment="wall"), FoodItem("spaghetti", (0.02, 0.0))]
    out = prior.predict(items, np.zeros((2, 3, 288, 288), np.float32))
    assert out.shape == (2, 3)
    np.testing.assert_array_equal(out, prior.predict(items, None))
    assert prior.predict([], None).shape == (0, 3)
    assert "feature prior" in prior.description


def test_predict_errors(prior):
    item = FoodItem("rice", (0.0, 0.0))
    with pytest.raises(SpanetInputError, match=r"crops must have shape \(N, 3, 288, 288\)"):
        prior.predict([item], np.zeros((1, 3, 64, 64), np.float32))
    with pytest.raises(SpanetInputError, match="crops has 2 crops but 1 items"):
        prior.predict([item], np.zeros((2, 3, 288, 288), np.float32))
    with pytest.raises(SpanetInputError, match=r"items\[0\] is a str, expected skills.FoodItem"):
        prior.predict(["rice"], None)
    with pytest.raises(SpanetInputError, match="food class 'pizza' is not known; allowed: jello"):
        prior.table.rate("pizza", "scoop", "wall", True)
    with pytest.raises(SpanetInputError, match="action 'stab' is not known"):
        prior.table.rate("rice", "stab", "wall", True)


def test_explain_cites_sources(prior):
    text = prior.explain("rice", "scoop")
    assert "wall" in text and "repeat_result" in text


def _edited(tmp_path, old: str, new: str, count: int = 1) -> Path:
    assert old in TABLE_TEXT
    p = tmp_path / "prior.toml"
    p.write_text(TABLE_TEXT.replace(old, new, count))
    return p


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("[rice.twirl]", "[rice.twirl_x]", r"rice: unknown key\(s\) twirl_x"),
        ("[spaghetti.twirl]\nisolated = [0.80, 0.75]\n", "[spaghetti.twirl]\n", r"spaghetti.twirl.isolated: missing"),
        ("isolated = [0.45, 0.45]", "isolated = [0.45, 1.45]", r"rice.scoop.isolated: rate 1.45 must be a number in \[0, 1\]"),
        ("isolated = [0.45, 0.45]", "isolated = [0.45]", r"rice.scoop.isolated: must be a list of 2 rates"),
        ('actions = ["skewer", "scoop", "twirl"]', 'actions = ["scoop", "skewer", "twirl"]', r"actions: .* must be"),
        ('sources  = ["flair_skills"]', 'sources  = ["nowhere"]', r"'nowhere' is not a key of \[sources\]"),
        ("on_side  = { isolated = [0.30, 0.25], wall = [0.40, 0.30] }", "on_side  = { isolated = [0.30, 0.25] }",
         r"banana.skewer.on_side.wall: missing"),
    ],
)
def test_loader_names_the_broken_key(tmp_path, old, new, message):
    with pytest.raises(PriorTableError, match=message):
        load_prior_table(_edited(tmp_path, old, new))


def test_loader_requires_every_food(tmp_path):
    start = TABLE_TEXT.index("[tofu]")
    end = TABLE_TEXT.index("[mashed_potato]")
    p = tmp_path / "prior.toml"
    p.write_text(TABLE_TEXT[:start] + TABLE_TEXT[end:])
    with pytest.raises(PriorTableError, match="tofu: missing: every food must have a table"):
        load_prior_table(p)


def test_loader_refuses_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(PriorTableError, match="cannot read the prior table"):
        load_prior_table(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("rice = [")
    with pytest.raises(PriorTableError, match="not valid TOML"):
        load_prior_table(bad)
