"""Statistics of an evaluation: intervals over plates (bootstrap), per food and level, and which
plates REPeat changed (repeat_feeding.evaluate_stats), checked against known distributions."""
import numpy as np
import pytest

from repeat_feeding.evaluate_stats import group_scores, plate_changes


def _rows(gains, base=0.5, food="tofu", level="medium", steps="push_pos_x + scoop", items=2, prefix="p"):
    out = []
    for p, g in enumerate(gains):
        for _ in range(items):
            out.append({"plate": f"{prefix}{p}", "level": level, "food_class": food, "steps": steps,
                        "baseline_predicted_success": str(base), "repeat_predicted_success": str(base + g)})
    return out


def test_a_constant_gain_has_no_spread_and_every_group_is_scored():
    g = {x.group: x for x in group_scores(_rows([0.2] * 10))}
    assert set(g) == {"tofu", "level:medium", "overall"}
    o = g["overall"]
    assert (o.items, o.plates) == (20, 10)
    assert o.gain == pytest.approx(0.2) and o.gain_ci == pytest.approx((0.2, 0.2))
    assert o.baseline_ci == pytest.approx((0.5, 0.5)) and o.repeat_ci == pytest.approx((0.7, 0.7))


def test_the_interval_over_plates_is_the_mean_s_standard_error_wide():
    # 60 plates whose gain is normal with sd 0.05: the mean's 95 % interval is +-1.96 * 0.05 / sqrt(60)
    rng = np.random.default_rng(3)
    gains = rng.normal(0.1, 0.05, 60)
    o = next(x for x in group_scores(_rows(gains)) if x.group == "overall")
    half = 1.96 * gains.std(ddof=1) / np.sqrt(60)
    assert o.gain_ci[0] < o.gain < o.gain_ci[1]
    assert (o.gain_ci[1] - o.gain_ci[0]) / 2 == pytest.approx(half, rel=0.15)
    assert o.gain_ci[0] < 0.1 < o.gain_ci[1]


def test_plates_are_the_unit_of_resampling_not_items():
    # ten items per plate, the same gain within a plate: as wide as one item per plate
    rng = np.random.default_rng(4)
    gains = rng.normal(0.1, 0.05, 30)
    one = next(x for x in group_scores(_rows(gains, items=1)) if x.group == "overall")
    ten = next(x for x in group_scores(_rows(gains, items=10)) if x.group == "overall")
    assert ten.gain_ci == pytest.approx(one.gain_ci, abs=0.003)


def test_plates_gained_lost_and_unchanged_and_the_steps_behind_them():
    rows = _rows([0.2, 0.1], steps="push_pos_x + scoop") + _rows([0.0], steps="skewer", prefix="same")
    rows += _rows([-0.1], steps="cut + skewer", prefix="lost")
    ch = plate_changes(rows)
    assert (ch.gained, ch.lost, ch.unchanged) == (2, 1, 1)
    assert ch.why["gained"] == {"push_pos_x + scoop": 4} and ch.why["lost"] == {"cut + skewer": 2}
