"""REPeat's decision rule on its own (fake simulator, predictor and validator)."""
import numpy as np
import pytest

from repeat_feeding.decision import Candidate, after_execution, decide

ALWAYS = lambda skill, after: None  # noqa: E731


def never_simulate(actions):
    raise AssertionError("simulation must not run when direct acquisition is good enough")


def test_direct_acquisition_when_above_threshold_and_no_simulation():
    d = decide(np.array([0.9, 0.3, 0.1]), never_simulate, ALWAYS)
    assert [s.skill for s in d.steps] == ["skewer"]
    assert not d.simulated and d.candidates == ()


def test_push_toward_wall_wins_for_a_granular_item():
    def sim(actions):
        table = {"push_pos_x": [0.1, 0.82, 0.1], "push_neg_x": [0.1, 0.6, 0.1], "cut": [0.2, 0.5, 0.1]}
        return [Candidate(a, np.array(table.get(a, [0.1, 0.45, 0.1]))) for a in actions]

    d = decide(np.array([0.2, 0.5, 0.1]), sim, ALWAYS)
    assert [s.skill for s in d.steps] == ["push_pos_x", "scoop"]
    assert d.steps[0].repeat_if_not_improved and d.simulated
    assert len(d.candidates) == 6


def test_candidate_that_does_not_beat_direct_is_not_taken():
    sim = lambda actions: [Candidate(a, np.array([0.5, 0.4, 0.1])) for a in actions]  # noqa: E731
    d = decide(np.array([0.6, 0.2, 0.1]), sim, ALWAYS)
    assert [s.skill for s in d.steps] == ["skewer"] and d.simulated


def test_infeasible_skill_is_dropped_with_reason_and_next_best_taken():
    sim = lambda actions: [Candidate(a, np.array([0.9 if a == "flip" else 0.1, 0.1, 0.1])) if a in ("flip", "cut")  # noqa: E731
                           else Candidate(a, None, error="diverged") for a in actions]

    def feasible(skill, after):
        return "waypoint 3 unreachable" if skill == "flip" else None

    d = decide(np.array([0.3, 0.2, 0.1]), sim, feasible)
    assert ("flip", "waypoint 3 unreachable") in d.dropped
    assert [s.skill for s in d.steps] == ["skewer"]  # cut (0.1) does not beat direct (0.3)


def test_diverged_candidate_is_skipped_not_fatal():
    sim = lambda actions: [Candidate(a, None, error="SimulationDiverged at t=0.1 s") if a == "cut"  # noqa: E731
                           else Candidate(a, np.array([0.75, 0.1, 0.1]) if a == "flip" else None) for a in actions]
    d = decide(np.array([0.3, 0.2, 0.1]), sim, ALWAYS)
    assert [s.skill for s in d.steps] == ["flip", "skewer"]
    assert any(c.error for c in d.candidates)


def test_repeat_once_rule():
    sim = lambda actions: [Candidate(a, np.array([0.8, 0.1, 0.1]) if a == "flip" else None) for a in actions]  # noqa: E731
    d = decide(np.array([0.35, 0.2, 0.1]), sim, ALWAYS)
    calls = []

    def again(skill):
        calls.append(skill)
        return np.array([0.78, 0.1, 0.1])

    # First execution did not improve: repeated exactly once, then acquire.
    d2, final, runs = after_execution(d, np.array([0.3, 0.2, 0.1]), again)
    assert calls == ["flip"] and runs == 2
    assert [s.skill for s in d2.steps] == ["flip", "skewer"] and np.isclose(final[0], 0.78)
    # First execution improved: no repeat.
    calls.clear()
    d3, _, runs = after_execution(d, np.array([0.7, 0.2, 0.1]), again)
    assert calls == [] and runs == 1


def test_bad_direct_vector():
    with pytest.raises(ValueError, match="3 finite rates"):
        decide(np.array([0.5, np.nan, 0.1]), never_simulate, ALWAYS)


def test_the_baseline_is_scored_with_a_skill_the_robot_can_run():
    """A direct skill that does not validate scores for neither side: the baseline takes the best
    one that does (here the plate's crowding rules out scooping)."""
    no_scoop = lambda skill, after: "scoop: the bowl hits a neighbour" if skill == "scoop" else None  # noqa: E731
    nothing_helps = lambda actions: [Candidate(a, np.array([0.1, 0.1, 0.1])) for a in actions]  # noqa: E731
    d = decide(np.array([0.15, 0.85, 0.1]), nothing_helps, no_scoop, threshold=0.7)
    assert d.success_before == pytest.approx(0.85)  # what was predicted
    assert d.baseline_success == pytest.approx(0.15)  # what acquiring directly can do here
    assert [s.skill for s in d.steps] == ["skewer"] and d.success_after == pytest.approx(0.15)

    def sim(actions):
        return [Candidate(a, np.array([0.1, 0.8 if a == "push_pos_x" else 0.3, 0.1])) for a in actions]

    def no_scoop_directly(skill, after):
        return "scoop: blocked" if skill == "scoop" and after is None else None

    d = decide(np.array([0.2, 0.5, 0.1]), sim, no_scoop_directly)
    assert [s.skill for s in d.steps] == ["push_pos_x", "scoop"]
    assert d.baseline_success == pytest.approx(0.2) and d.success_after == pytest.approx(0.8)
    nothing = decide(np.array([0.2, 0.5, 0.1]), lambda a: [], lambda s, after: "out of reach")
    assert nothing.steps == () and nothing.baseline_success == 0.0
    # a decision built by hand (no validation ran) is scored on its prediction
    from repeat_feeding.decision import Decision

    assert Decision(np.array([0.3, 0.6, 0.1]), ()).baseline_success == pytest.approx(0.6)


def test_a_direct_skill_the_robot_cannot_run_does_not_stop_the_simulation():
    """Rule 2 thresholds on the best skill that validates: a 0.85 scoop the robot cannot run
    leaves a 0.15 skewer, below 0.7, so the candidates are simulated, and the push that makes the
    scoop feasible (and likely) is chosen."""
    def no_scoop_directly(skill, after):
        return "scoop: the bowl hits a neighbour" if skill == "scoop" and after is None else None

    def sim(actions):
        return [Candidate(a, np.array([0.1, 0.8 if a == "push_pos_x" else 0.2, 0.1])) for a in actions]

    d = decide(np.array([0.15, 0.85, 0.1]), sim, no_scoop_directly)
    assert d.simulated and [s.skill for s in d.steps] == ["push_pos_x", "scoop"]
    assert d.baseline_success == pytest.approx(0.15) and d.success_after == pytest.approx(0.8)


def test_a_candidate_is_worth_its_best_acquisition_that_validates():
    """Flip predicts 0.9 for a skewer that does not validate after it (0.3 by scooping, below the
    0.4 of acquiring directly); cut predicts 0.6 and validates: cut is chosen, and the flip's
    feasible outcome never beats direct acquisition."""
    def sim(actions):
        table = {"flip": [0.9, 0.3, 0.1], "cut": [0.6, 0.2, 0.1]}
        return [Candidate(a, np.array(table.get(a, [0.1, 0.1, 0.1]))) for a in actions]

    def feasible(skill, after):
        return "skewer after flip: wrist limit" if skill == "skewer" and after == "flip" else None

    d = decide(np.array([0.4, 0.2, 0.1]), sim, feasible)
    assert [s.skill for s in d.steps] == ["cut", "skewer"] and d.success_after == pytest.approx(0.6)
    assert ("skewer", "skewer after flip: wrist limit") in d.dropped
    # alone, the flip's 0.3 does not beat direct acquisition's 0.4
    only_flip = lambda actions: [Candidate(a, np.array([0.9, 0.3, 0.1]) if a == "flip" else None) for a in actions]  # noqa: E731
    d = decide(np.array([0.4, 0.2, 0.1]), only_flip, feasible)
    assert [s.skill for s in d.steps] == ["skewer"] and d.success_after == pytest.approx(0.4)


def test_candidates_are_validated_only_while_they_can_still_win():
    """Sorted by their best prediction, the candidates stop being validated once one of them is
    worth more than any later one could be."""
    checked = []

    def feasible(skill, after):
        checked.append((skill, after))
        return None

    table = {"push_pos_x": 0.9, "cut": 0.8, "flip": 0.75}
    sim = lambda actions: [Candidate(a, np.array([table.get(a, 0.5), 0.1, 0.1])) for a in actions]  # noqa: E731
    d = decide(np.array([0.3, 0.2, 0.1]), sim, feasible)
    assert [s.skill for s in d.steps] == ["push_pos_x", "skewer"]
    assert [c for c in checked if c[0] in table] == [("push_pos_x", None)]


def test_improvement_after_execution_is_judged_against_the_feasible_baseline():
    """The repeat-once rule asks whether the pre-acquisition improved on acquiring directly: on
    the baseline the robot can run (0.15), not on a prediction it could not (0.85)."""
    no_scoop = lambda skill, after: "blocked" if skill == "scoop" and after is None else None  # noqa: E731
    sim = lambda actions: [Candidate(a, np.array([0.1, 0.8 if a == "push_pos_x" else 0.1, 0.1])) for a in actions]  # noqa: E731
    d = decide(np.array([0.15, 0.85, 0.1]), sim, no_scoop)
    again = []
    _, final, runs = after_execution(d, np.array([0.1, 0.6, 0.1]), lambda s: again.append(s) or np.zeros(3))
    assert runs == 1 and again == [] and final[1] == pytest.approx(0.6)  # 0.6 > 0.15: improved
