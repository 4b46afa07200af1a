"""The skill registry: names -> skill classes, and the one list of action names.

:data:`ACQUISITION` and :data:`PRE_ACQUISITION` are the action vocabularies of the whole project
(the decision rule and SPANet-soft take them from here). ``ACQUISITION``'s order is SPANet's
output order (skewer, scoop, twirl): index i of every predicted success vector is
``ACQUISITION[i]``, and checkpoints record that order, so it must never change.
"""
from __future__ import annotations

from .acquisition import Scoop, Skewer, Twirl
from .base import Skill, SkillKind
from .errors import UnknownSkillError
from .post_acquisition import Dip
from .pre_acquisition import Cut, Flip, PushNegX, PushNegY, PushPosX, PushPosY

_SKILLS: dict[str, type[Skill]] = {
    cls.name: cls for cls in (Skewer, Scoop, Twirl, PushPosX, PushNegX, PushPosY, PushNegY, Cut, Flip, Dip)
}
#: Bite-acquisition action names in SPANet's output order.
ACQUISITION: tuple[str, ...] = tuple(n for n, c in _SKILLS.items() if c.kind is SkillKind.ACQUISITION)
#: Pre-acquisition action names (the candidates REPeat simulates), in the order ties are broken.
PRE_ACQUISITION: tuple[str, ...] = tuple(n for n, c in _SKILLS.items() if c.kind is SkillKind.PRE_ACQUISITION)
#: Skills for the bite on the fork (the dip): validated like the others, never REPeat candidates.
POST_ACQUISITION: tuple[str, ...] = tuple(n for n, c in _SKILLS.items() if c.kind is SkillKind.POST_ACQUISITION)


def available(kind: SkillKind | str | None = None) -> list[str]:
    """Skill names, optionally only one kind (a :class:`SkillKind` or its string value)."""
    if kind is not None:
        try:
            kind = SkillKind(kind)
        except ValueError:
            allowed = ", ".join(repr(k.value) for k in SkillKind)
            raise ValueError(f"kind = {kind!r}; allowed: None, {allowed}") from None
    return [n for n, c in _SKILLS.items() if kind is None or c.kind is kind]


def get(name: str) -> type[Skill]:
    """The skill class of a name; raises UnknownSkillError listing the known names."""
    try:
        return _SKILLS[name]
    except KeyError:
        raise UnknownSkillError(f"unknown skill {name!r}; available: {', '.join(_SKILLS)}") from None
