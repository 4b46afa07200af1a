"""Embodiment porting by config only: the UR5 (not used by the paper) needs no code."""
from pathlib import Path

import numpy as np

import robots
from robots.config import CONFIG_DIR

ROBOTS_PKG = Path(robots.__file__).parent


def test_ur5_is_a_config_file_and_nothing_else():
    assert "ur5" in robots.available()
    # No line of robots' code mentions the UR5: the config file is the whole port.
    for py in ROBOTS_PKG.rglob("*.py"):
        text = py.read_text().lower()
        assert "ur5" not in text and "shoulder_pan" not in text, py
    files = [p for p in ROBOTS_PKG.rglob("*") if p.is_file() and "ur5" in p.name.lower()]
    assert files == [CONFIG_DIR / "ur5.toml"]


def test_a_copied_config_loads_from_any_path(tmp_path):
    dst = tmp_path / "my_ur5.toml"
    text = (CONFIG_DIR / "ur5.toml").read_text().replace('name = "ur5"', 'name = "my_ur5"')
    dst.write_text(text)
    r = robots.load(str(dst))
    assert r.name == "my_ur5" and len(r.arm_joints) == 6
    # Its flange FK equals UR's published DH (the [dh] table of the config).
    from robots.dh import dh_fk

    q = np.array([0.3, -1.2, 1.1, -0.4, 0.7, 0.2])
    assert np.linalg.norm(r.fk(np.concatenate([q, [0, 0]]), "flange").p - dh_fk(r.config.dh, q).p) < 1e-6
