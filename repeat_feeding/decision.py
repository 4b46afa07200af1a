"""REPeat's decision rule for one food item, free of any simulator, camera or robot.

The rule (paper, "REPeat" and "Evaluation Procedure"):

1. predict the success of each bite-acquisition action on the observed item;
2. if the best is >= the threshold (0.7, after Gordon et al.), acquire directly;
3. otherwise simulate every pre-acquisition candidate from the same start state and re-predict
   on each outcome;
4. take the candidate whose outcome predicts the highest success if it beats direct
   acquisition; after executing it, if the re-observed success has not improved, repeat it
   once, then acquire;
5. every chosen skill must validate on the robot; an infeasible one is dropped with its reason
   and the next-best option is taken.

Rule 5 applies to every comparison: "the best" of rules 2 and 4 is the best option the robot
can run (a direct skill that does not validate cannot be what makes simulating unnecessary, nor
what a candidate must beat), and a candidate is worth its best acquisition that validates after
it.

The simulator, the predictor and the validator come in as callables, so the rule is tested on
its own and the pipeline supplies the real ones.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

import skills
from skills import SkillKind

#: The action names are skills' (aliases kept for the modules and tests that import them here).
ACQUISITION_ACTIONS: tuple[str, ...] = skills.ACQUISITION
PRE_ACQUISITION_ACTIONS: tuple[str, ...] = skills.PRE_ACQUISITION
DEFAULT_THRESHOLD = 0.7


@dataclass(frozen=True)
class Candidate:
    """One simulated pre-acquisition action.

    Attributes:
        action: skill name.
        success: (3,) predicted success of (skewer, scoop, twirl) on the simulated outcome, or
            None when the candidate could not be simulated.
        sim_time_s: wall time spent simulating it (its share of a batched run), s.
        error: why it has no outcome (e.g. the simulation diverged), or None.
    """

    action: str
    success: np.ndarray | None
    sim_time_s: float = 0.0
    error: str | None = None

    @property
    def best(self) -> float:
        return -1.0 if self.success is None else float(np.max(self.success))

    @property
    def best_action(self) -> str | None:
        return None if self.success is None else ACQUISITION_ACTIONS[int(np.argmax(self.success))]


@dataclass(frozen=True)
class Step:
    """A skill in the chosen sequence; ``repeat_if_not_improved`` marks the paper's repeat-once rule."""

    skill: str
    purpose: SkillKind
    predicted_success: float
    repeat_if_not_improved: bool = False

    def __post_init__(self) -> None:
        # A purpose given as its string ("acquisition") becomes the enum, so `is` comparisons hold.
        object.__setattr__(self, "purpose", SkillKind(self.purpose))


@dataclass(frozen=True)
class Decision:
    """What to do with one item and why.

    Attributes:
        direct: (3,) predicted success of direct acquisition.
        steps: the chosen skills in order (pre-acquisition first, if any).
        candidates: simulated candidates (empty when direct acquisition was good enough).
        dropped: (skill, reason) pairs for options rejected by validation.
        simulated: whether Real2Sim ran for this item.
        baseline: predicted success of the baseline, direct acquisition with the best skill
            that validates on the robot (0 when none does); None for a decision not made by
            :func:`decide` (see :attr:`baseline_success`).
    """

    direct: np.ndarray
    steps: tuple[Step, ...]
    candidates: tuple[Candidate, ...] = ()
    dropped: tuple[tuple[str, str], ...] = ()
    simulated: bool = False
    notes: tuple[str, ...] = field(default_factory=tuple)
    baseline: float | None = None

    @property
    def success_before(self) -> float:
        """The best predicted success of direct acquisition, feasible on the robot or not."""
        return float(np.max(self.direct))

    @property
    def baseline_success(self) -> float:
        """What the baseline (no pre-acquisition) is scored with: its best skill that validates
        on the robot, as REPeat's own steps must; :attr:`success_before` when that was not
        checked. A skill the robot cannot run scores for neither."""
        return self.success_before if self.baseline is None else self.baseline

    @property
    def success_after(self) -> float:
        return self.steps[-1].predicted_success if self.steps else 0.0


def _ranked_acquisitions(success: np.ndarray) -> list[tuple[str, float]]:
    order = np.argsort(-np.asarray(success), kind="stable")
    return [(ACQUISITION_ACTIONS[i], float(success[i])) for i in order]


def decide(
    direct: np.ndarray,
    simulate: Callable[[Sequence[str]], Sequence[Candidate]],
    feasible: Callable[[str, str | None], str | None],
    threshold: float = DEFAULT_THRESHOLD,
    candidates: Sequence[str] = PRE_ACQUISITION_ACTIONS,
) -> Decision:
    """Decide the skills for one item.

    Args:
        direct: (3,) predicted success of (skewer, scoop, twirl) on the observed item.
        simulate: actions -> candidates with re-predicted success (called at most once).
        feasible: (skill, preceding pre-acquisition or None) -> None if the skill validates on
            the robot, else the reason it does not.
        threshold: direct acquisition happens at or above this success.
        candidates: pre-acquisition actions to try.
    """
    direct = np.asarray(direct, dtype=float)
    if direct.shape != (3,) or not np.all(np.isfinite(direct)):
        raise ValueError(f"direct success must be 3 finite rates (skewer, scoop, twirl), got {direct!r}")
    dropped: list[tuple[str, str]] = []

    def first_feasible_acquisition(success: np.ndarray, after: str | None) -> tuple[str, float] | None:
        for action, s in _ranked_acquisitions(success):
            why = feasible(action, after)
            if why is None:
                return action, s
            dropped.append((action, why))
        return None

    # The baseline, and the fallback below: acquire directly with the best skill the robot can run.
    base = first_feasible_acquisition(direct, None)
    baseline = base[1] if base is not None else 0.0
    if base is not None and baseline >= threshold:
        return Decision(direct, (Step(base[0], SkillKind.ACQUISITION, base[1]),), dropped=tuple(dropped),
                        baseline=baseline)

    sims = tuple(simulate(list(candidates)))
    # Candidates by predicted outcome, best first. A candidate is worth its best acquisition that
    # validates after it, never more than its best prediction: once a candidate's best cannot
    # beat what is already had, no later one can (and none is validated for nothing).
    ranked = sorted(((c, c.success) for c in sims if c.success is not None), key=lambda cs: -cs[0].best)
    chosen: tuple[Candidate, tuple[str, float]] | None = None
    for c, success in ranked:
        if c.best <= (chosen[1][1] if chosen is not None else baseline):
            break
        why = feasible(c.action, None)
        if why is not None:
            dropped.append((c.action, why))
            continue
        acq = first_feasible_acquisition(success, c.action)
        if acq is not None and acq[1] > (chosen[1][1] if chosen is not None else baseline):
            chosen = (c, acq)
    if chosen is not None:
        c, acq = chosen
        steps: tuple[Step, ...] = (Step(c.action, SkillKind.PRE_ACQUISITION, acq[1], repeat_if_not_improved=True),
                                   Step(acq[0], SkillKind.ACQUISITION, acq[1]))
        return Decision(direct, steps, sims, tuple(dropped), simulated=True, baseline=baseline)
    # No pre-acquisition helps (or none is feasible): acquire directly with the best option.
    steps = (Step(base[0], SkillKind.ACQUISITION, base[1]),) if base else ()
    notes = () if base else ("no feasible skill for this item",)
    return Decision(direct, steps, sims, tuple(dropped), simulated=True, notes=notes, baseline=baseline)


def after_execution(decision: Decision, reobserved: np.ndarray,
                    execute_again: Callable[[str], np.ndarray]) -> tuple[Decision, np.ndarray, int]:
    """The repeat-once rule, after the pre-acquisition of ``decision`` has been executed.

    Args:
        reobserved: (3,) success predicted on the re-observed item after the first execution.
        execute_again: skill -> (3,) success re-observed after executing it once more.
    Returns:
        (decision with the acquisition step updated, final success vector, executions).
    """
    pre = [s for s in decision.steps if s.purpose is SkillKind.PRE_ACQUISITION]
    if not pre:
        return decision, decision.direct, 0
    reobserved = np.asarray(reobserved, dtype=float)
    runs = 1
    final = reobserved
    notes = list(decision.notes)
    # "Improved" against what acquiring directly could have done (rule 5's baseline).
    before = decision.baseline_success
    if float(np.max(reobserved)) <= before:
        final = np.asarray(execute_again(pre[0].skill), dtype=float)
        runs = 2
        notes.append(f"{pre[0].skill} did not improve the predicted success "
                     f"({np.max(reobserved):.2f} <= {before:.2f}): repeated once")
    best = int(np.argmax(final))
    acq = Step(ACQUISITION_ACTIONS[best], SkillKind.ACQUISITION, float(final[best]))
    steps = tuple(s for s in decision.steps if s.purpose is SkillKind.PRE_ACQUISITION) + (acq,)
    return Decision(decision.direct, steps, decision.candidates, decision.dropped, decision.simulated,
                    tuple(notes), decision.baseline), final, runs
