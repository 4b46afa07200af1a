"""``--quality``: an enum with frozen, unit-named settings; strings still work where users type them."""
import dataclasses
import json

import pytest

from repeat_feeding.cli import main
from repeat_feeding.pipeline import LoopConfig
from repeat_feeding.simulate import QUALITY, Quality, QualitySettings


def test_every_quality_has_frozen_settings():
    assert set(QUALITY) == set(Quality) and all(isinstance(q, QualitySettings) for q in QUALITY.values())
    assert Quality.FAST.settings is QUALITY[Quality.FAST] and QUALITY["fast"] is QUALITY[Quality.FAST]
    assert Quality.FAST.settings.dx_m > Quality.FULL.settings.dx_m  # fast is coarser
    with pytest.raises(dataclasses.FrozenInstanceError):
        Quality.FAST.settings.dx_m = 0.001  # type: ignore[misc]


def test_strings_are_taken_and_an_unknown_one_lists_the_allowed():
    assert LoopConfig(quality="full").quality is Quality.FULL
    assert json.dumps({"quality": LoopConfig().quality}) == '{"quality": "fast"}'  # plan.json is unchanged
    with pytest.raises(ValueError, match=r"quality = 'ultra'; allowed: fast, full"):
        LoopConfig(quality="ultra")
    with pytest.raises(ValueError, match=r"allowed: fast, full"):
        Quality("ultra")


def test_cli_quality_unknown_value_lists_the_allowed(capsys):
    with pytest.raises(SystemExit) as e:
        main(["demo", "--quality", "ultra"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--quality" in err and "'ultra'" in err and "'fast'" in err and "'full'" in err
