"""The lock (constraints.txt) and tools/check-latest's pure parts (the full run installs the
newest releases from the registry and runs the whole suite: it is a tool, not a test)."""
import importlib.machinery
import importlib.util
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _load_tool():
    loader = importlib.machinery.SourceFileLoader("check_latest", str(ROOT / "tools" / "check-latest"))
    spec = importlib.util.spec_from_loader("check_latest", loader)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["check_latest"] = mod  # dataclasses look their module up there
    loader.exec_module(mod)
    return mod


cl = _load_tool()


def _requirement_names(reqs):
    import re

    return {cl.normalize(re.split(r"[ <>=!~;\[]", r, maxsplit=1)[0]) for r in reqs}


def test_lock_pins_every_dependency_exactly():
    pins = cl.parse_pins((ROOT / "constraints.txt").read_text())
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    direct = _requirement_names(project["dependencies"]) | _requirement_names(
        project["optional-dependencies"]["test"])
    missing = sorted(direct - set(pins))
    assert not missing, f"direct dependencies not in the lock: {missing}"
    assert pins["torch"] == "2.13.0"  # the CPU wheel; any other pulls a CUDA build


def test_installed_versions_are_the_locked_ones():
    from importlib.metadata import PackageNotFoundError, version

    pins = cl.parse_pins((ROOT / "constraints.txt").read_text())
    wrong = {}
    for name in ("mujoco", "numpy", "mink", "taichi", "scipy", "trimesh", "ruckig", "opencv-python-headless"):
        try:
            got = version(name).split("+", 1)[0]
        except PackageNotFoundError:
            continue
        if got != pins[name]:
            wrong[name] = (pins[name], got)
    assert not wrong, f"installed versions differ from the lock (locked, installed): {wrong}; install with -c constraints.txt"


def test_parse_pins_normalizes_and_drops_local_labels():
    pins = cl.parse_pins("# header\n\nJinja2==3.1.6\ntyping_extensions==4.16.0  # why\ntorch==2.13.0+cpu\n")
    assert pins == {"jinja2": "3.1.6", "typing-extensions": "4.16.0", "torch": "2.13.0"}


def test_parse_pins_names_the_bad_line():
    with pytest.raises(cl.LockFormatError, match=r"lock:2: 'numpy>=1.2' is not 'name==version'"):
        cl.parse_pins("mujoco==4.1.0\nnumpy>=1.2\n")


def test_diff_reports_upgrades_additions_and_removals():
    changes = cl.diff({"mujoco": "4.0.1", "numpy": "2.4.6", "gone": "1.0"}, {"mujoco": "4.1.0", "numpy": "2.4.6", "new": "0.1"})
    assert [str(c) for c in changes] == ["gone: 1.0 -> (not installed)", "mujoco: 4.0.1 -> 4.1.0",
                                         "new: (not locked) -> 0.1"]


def test_rewritten_lock_keeps_the_header_and_parses_back():
    text = "# the lock\n# more\n\nb==2\na==1\n"
    out = cl.render_lock(cl.header_of(text), {"b": "3", "a": "1"})
    assert out.startswith("# the lock\n# more\n")
    assert cl.parse_pins(out) == {"a": "1", "b": "3"}


def test_failures_are_pytests_summary_lines():
    out = "....F\n=== short test summary info ===\nFAILED tests/x.py::t - assert 0\nERROR tests/y.py\n1 failed\n"
    assert cl.failures(out) == ["FAILED tests/x.py::t - assert 0", "ERROR tests/y.py"]
