"""One list of action names: skills defines it, everything else takes it from there."""
import ast
import tomllib
from pathlib import Path

import pytest

import skills
from perception.spanet_soft import encoding
from repeat_feeding import decision

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("skills", "robots", "mpm", "perception", "hw_bridge", "repeat_feeding")


def test_the_aliases_are_the_skills_tuples():
    assert decision.ACQUISITION_ACTIONS is skills.ACQUISITION
    assert decision.PRE_ACQUISITION_ACTIONS is skills.PRE_ACQUISITION
    assert encoding.ACTIONS is skills.ACQUISITION


def test_acquisition_order_is_spanet_soft_output_order():
    # SPANet's output order, which checkpoints and the bundled feature prior record.
    assert skills.ACQUISITION == ("skewer", "scoop", "twirl")
    prior = tomllib.loads((ROOT / "perception/spanet_soft/feature_prior.toml").read_text())
    assert tuple(prior["actions"]) == skills.ACQUISITION
    assert [encoding.action_index(a) for a in skills.ACQUISITION] == [0, 1, 2]
    assert skills.PRE_ACQUISITION == ("push_pos_x", "push_neg_x", "push_pos_y", "push_neg_y", "cut", "flip")


def test_no_other_module_writes_the_action_list_out():
    # A tuple, list or set literal holding two or more action names is a hard-coded copy of the
    # list (docstrings and messages that quote one are strings, not literals, and do not count).
    names = set(skills.available())
    hits = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            if path.parent == ROOT / "skills":
                continue
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
                    found = [e.value for e in node.elts if isinstance(e, ast.Constant) and e.value in names]
                    if len(found) >= 2:
                        hits.append(f"{path.relative_to(ROOT)}:{node.lineno}: {found}")
    assert not hits, "action names written out outside skills:\n" + "\n".join(hits)


def test_skill_kind_is_an_enum_that_still_reads_as_its_string():
    assert skills.Skewer.kind is skills.SkillKind.ACQUISITION and skills.Flip.kind is skills.SkillKind.PRE_ACQUISITION
    assert skills.SkillKind.ACQUISITION == "acquisition" and str(skills.SkillKind.PRE_ACQUISITION) == "pre_acquisition"
    assert skills.available("acquisition") == skills.available(skills.SkillKind.ACQUISITION) == list(skills.ACQUISITION)
    assert skills.available("pre_acquisition") == list(skills.PRE_ACQUISITION)
    with pytest.raises(ValueError, match=r"kind = 'bite'; allowed: None, 'acquisition', 'pre_acquisition', 'post_acquisition'"):
        skills.available("bite")


def test_a_step_given_its_purpose_as_a_string_holds_the_enum():
    step = decision.Step("skewer", "acquisition", 0.8)
    assert step.purpose is skills.SkillKind.ACQUISITION
    with pytest.raises(ValueError):
        decision.Step("skewer", "bite", 0.8)
