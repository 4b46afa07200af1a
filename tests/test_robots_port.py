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


def test_the_jaco2_is_a_config_file_whose_dae_meshes_are_converted(capsys):
    # The ADA arm from example-robot-data: its collision meshes are DAE, which MuJoCo cannot read.
    import json

    from repeat_feeding.cli import main
    from robots.model import urdf_mesh_conversions

    r = robots.load("kinova_jaco2_6dof")
    assert r.n_arm == 6 and r.model.nmesh >= 9
    pairs = urdf_mesh_conversions(r.config)
    assert len(pairs) == 9 and all(src.suffix == ".dae" and stl.suffix == ".stl" and stl.is_file() for src, stl in pairs)
    files = [p for p in ROBOTS_PKG.rglob("*") if p.is_file() and "jaco" in p.name.lower()]
    assert files == [CONFIG_DIR / "kinova_jaco2_6dof.toml"]
    assert main(["robots", "--json"]) == 0
    row = next(x for x in json.loads(capsys.readouterr().out) if x["name"] == "kinova_jaco2_6dof")
    assert row["converted_meshes"] == 9 and row["dof"] == 6


def test_a_converted_mesh_is_cached_and_redone_when_its_source_changes(tmp_path, monkeypatch):
    import os
    import shutil

    import pytest

    from robots.errors import ModelFileError
    from robots.model import converted_mesh, example_robot_data_root

    monkeypatch.setenv("REPEAT_FEEDING_CACHE", str(tmp_path / "cache"))
    src = tmp_path / "ring.dae"
    shutil.copy(example_robot_data_root() / "kinova_description" / "meshes" / "ring_small.dae", src)
    first = converted_mesh(src)
    assert first.is_relative_to(tmp_path / "cache") and first.stat().st_size > 0
    t = first.stat().st_mtime_ns
    assert converted_mesh(src) == first and first.stat().st_mtime_ns == t  # taken from the cache
    os.utime(src, ns=(src.stat().st_atime_ns, src.stat().st_mtime_ns + 10**9))
    assert converted_mesh(src) != first  # an edited source is converted again
    bad = tmp_path / "broken.dae"
    bad.write_text("<COLLADA>not a mesh")
    with pytest.raises(ModelFileError, match="broken.dae"):
        converted_mesh(bad)
    with pytest.raises(ModelFileError, match="does not exist"):
        converted_mesh(tmp_path / "nowhere.dae")


def test_without_a_dae_reader_the_error_names_the_mesh_and_the_fix(tmp_path, monkeypatch):
    import shutil

    import pytest
    import trimesh

    from robots.errors import ModelFileError
    from robots.model import converted_mesh, example_robot_data_root

    monkeypatch.setenv("REPEAT_FEEDING_CACHE", str(tmp_path / "cache"))
    src = tmp_path / "base.dae"
    shutil.copy(example_robot_data_root() / "kinova_description" / "meshes" / "ring_big.dae", src)

    def no_collada(*a, **k):
        raise ImportError("No module named 'collada'", name="collada")

    monkeypatch.setattr(trimesh, "load", no_collada)
    with pytest.raises(ModelFileError, match=r"base\.dae: trimesh needs collada .*pip install pycollada"):
        converted_mesh(src)
