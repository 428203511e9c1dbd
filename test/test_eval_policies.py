"""The hand-coded rules and the random strategy (pure), and the evaluation's statistics."""
import math

import numpy as np
import pytest

from lfd_nodes.control.random_policy import RandomSettings, RandomStrategy
from lfd_nodes.control.rules import PITCH_JOINT, ROLL_JOINT, IfThenRules, RuleSettings
from lfd_nodes.eval.report import targets
from lfd_nodes.eval.trials import (OVERSHOOT_SPEEDS, TrialOutcome, ball_zone, censored_median,
                                   evaluation_starts, method_statistics, paired_comparison,
                                   passes_over_the_hole)
from lfd_nodes.sim.ball_in_box import INITIAL_POSITIONS

DT_NS = 1_000_000


def drive(policy, wrenches, t0=1_000_000_000):
    return np.array([policy.update(t0 + k * DT_NS, w) for k, w in enumerate(wrenches)])


def test_rules_roll_towards_the_hole_wall_first_and_only_move_the_wrist():
    rules = IfThenRules()
    out = drive(rules, np.zeros((400, 6)))
    assert np.all(out[:, ROLL_JOINT] <= 0) and out[:, ROLL_JOINT].min() == pytest.approx(-0.15)
    others = np.delete(out, [ROLL_JOINT, PITCH_JOINT], axis=1)
    assert np.all(others == 0)
    assert rules.phase == "roll"


def test_rules_sweep_after_the_ball_settles_then_reverse_and_find_the_middle():
    s = RuleSettings()
    rules = IfThenRules(s)
    quiet = np.zeros((int(1000 * (s.roll_tilt / s.roll_speed + s.settle_s + 0.5)), 6))
    drive(rules, quiet)
    assert rules.phase in ("ease", "sweep")

    def until(condition, ty, limit_s=10.0):
        for k in range(int(limit_s * 1000)):
            rules.update(5_000_000_000 + k * DT_NS, [0, 0, 0, 0, ty, 0])
            if condition():
                return k * 1e-3
        raise AssertionError(f"not reached in {limit_s} s (phase {rules.phase}, ends {rules.ends})")

    # the ball rests at the +pitch end with Ty = +0.03, then at the other end with Ty = -0.02
    until(lambda: 1.0 in rules.ends, 0.03)
    assert rules.pitch == pytest.approx(s.sweep_tilt) and rules.ends[1.0] == pytest.approx(0.03)
    until(lambda: rules.phase == "centre", -0.02)
    assert rules.ends[-1.0] == pytest.approx(-0.02)
    # at Ty above the middle (0.005) the servo pitches negative (the ball's +pitch end has the larger Ty)
    w = np.zeros((1500, 6))
    w[:, 4] = 0.02
    out = drive(rules, w)
    assert rules.pitch < 0 and out[-1, PITCH_JOINT] <= 0


def test_rules_reset_forgets_the_episode():
    rules = IfThenRules()
    drive(rules, np.zeros((3000, 6)))
    rules.reset()
    assert rules.phase == "roll" and rules.roll == 0 and rules.ends == {}


def test_random_is_seeded_by_the_episode_and_keeps_the_tilt_bounded():
    a, b = RandomStrategy(3), RandomStrategy(3)
    x, y = drive(a, np.zeros((5000, 6))), drive(b, np.zeros((5000, 6)))
    np.testing.assert_array_equal(x, y)
    b.reset(seed=4)
    z = drive(b, np.zeros((5000, 6)))
    assert not np.array_equal(x, z)
    a.reset(seed=3)
    np.testing.assert_array_equal(drive(a, np.zeros((5000, 6))), x)
    tilt = np.cumsum(x[:, [PITCH_JOINT, ROLL_JOINT]], axis=0) * 1e-3
    assert np.abs(tilt).max() <= RandomSettings().max_tilt + 1e-9
    assert np.abs(x).max() <= RandomSettings().max_speed
    assert np.all(np.delete(x, [PITCH_JOINT, ROLL_JOINT], axis=1) == 0)


def _o(start, success, t=None, zone="", passes=0):
    return TrialOutcome(bag="b", index=0, start=start, seed=0, success=success, time_s=t,
                        duration_s=t if success else 20.0, ball_uv_end=None, zone=zone, deterministic=True,
                        hole_passes=passes)


def test_statistics_count_failures_as_not_within_the_cap():
    outs = [_o("p1", True, 4.0), _o("p1", True, 6.0), _o("p1", False, zone="hole_wall"),
            _o("p2", True, 5.0), _o("r00", False, zone="interior"), _o("r01", True, 9.0)]
    st = method_statistics(outs)
    assert st["all"]["trials"] == 6 and st["all"]["successes"] == 4
    assert st["trained"]["success_rate"] == pytest.approx(0.75)
    assert st["per_position"]["p1"]["median_time_s_censored"] == 6.0
    assert st["random"]["median_time_s_censored"] is None        # half failed: infinite median
    assert st["all"]["failure_zones"] == {"hole_wall": 1, "interior": 1}
    assert st["trained"]["times_of_successes"]["median"] == 5.0
    assert math.isinf(censored_median([_o("p1", False), _o("p1", True, 3.0)]))


def test_ball_zone():
    assert ball_zone(0.0, 0.06) == "hole_wall"
    assert ball_zone(0.09, 0.06) == "corner"
    assert ball_zone(0.0, -0.06) == "far_wall"
    assert ball_zone(0.0, 0.0) == "interior"


def test_evaluation_starts_are_seeded_and_away_from_the_trained_ones():
    ics, labels = evaluation_starts(trials_per_position=3, n_random=20, seed=7)
    assert len(ics) == 50 and labels[:10] == [f"p{i}" for i in range(1, 11)] and labels.count("p4") == 3
    assert (ics, labels) == evaluation_starts(trials_per_position=3, n_random=20, seed=7)
    predefined = np.array(list(INITIAL_POSITIONS.values()))
    for ic in ics[30:]:
        assert np.min(np.linalg.norm(predefined - np.array(ic["ball_uv"]), axis=1)) >= 0.02 - 1e-4


def test_overshoot_starts_are_their_own_group_and_leave_the_others_unchanged():
    base = evaluation_starts(trials_per_position=1, n_random=5, seed=7)
    ics, labels = evaluation_starts(trials_per_position=1, n_random=5, seed=7, n_overshoot=4)
    assert (ics[:15], labels[:15]) == base and labels[15:] == ["o00", "o01", "o02", "o03"]
    for ic in ics[15:]:
        (u, v), (du, dv) = ic["ball_uv"], ic["ball_uv_velocity"]
        assert abs(u) == pytest.approx(0.05) and v == pytest.approx(INITIAL_POSITIONS[7][1], abs=1e-5)
        assert OVERSHOOT_SPEEDS[0] <= abs(du) <= OVERSHOOT_SPEEDS[1] and dv == 0.0
        assert np.sign(du) == -np.sign(u)                         # towards the hole
    assert {np.sign(ic["ball_uv"][0]) for ic in ics[15:]} == {-1.0, 1.0}
    st = method_statistics([_o("p1", True, 3.0), _o("r00", True, 4.0), _o("o00", True, 6.0, passes=1),
                            _o("o01", False, zone="hole_wall", passes=2), _o("o02", True, 0.8)])
    assert st["overshoot"]["trials"] == 3 and st["random"]["trials"] == 1 and st["trained"]["trials"] == 1
    assert st["all"]["passed_the_hole"] == 2 and st["all"]["out_after_passing_the_hole"] == 1
    row = next(t for t in targets({"hmm_bic": st}) if "overshoots" in t["target"])
    assert not row["met"] and row["measured"].startswith("1 of the 2") and "2/3" in row["measured"]
    ok = method_statistics([_o("p1", True, 3.0), _o("o00", True, 6.0, passes=1)])
    assert next(t for t in targets({"hmm_bic": ok}) if "overshoots" in t["target"])["met"]
    never = method_statistics([_o("p1", True, 3.0), _o("o00", True, 0.7)])
    row = next(t for t in targets({"hmm_bic": never}) if "overshoots" in t["target"])
    assert not row["met"] and row["missed_by"] == "no trial passed the hole"


def test_a_pass_over_the_hole_is_counted_only_when_the_ball_crosses_it_along_the_wall():
    wall = 0.06
    u = np.linspace(0.05, -0.05, 101)
    across = np.c_[u, np.full_like(u, wall)]
    assert passes_over_the_hole(across) == 1
    assert passes_over_the_hole(np.vstack([across, across[::-1]])) == 2        # over and back
    assert passes_over_the_hole(np.c_[u, np.full_like(u, 0.0)]) == 0           # mid-floor, not along the wall
    out = np.vstack([across[:50], [[0.0, 0.075], [0.0, 0.09]]])                # went out through it
    assert passes_over_the_hole(out) == 0
    assert passes_over_the_hole(np.zeros((0, 2))) == 0


def test_paired_comparison_counts_a_failure_as_the_cap_and_refuses_other_starts():
    ref = [_o("p1", True, 2.0), _o("p2", True, 3.0), _o("r00", True, 4.0), _o("o00", False)]
    slow = [_o("p1", True, 3.0), _o("p2", True, 4.5), _o("r00", False), _o("o00", False)]
    c = paired_comparison(ref, slow, cap_s=20.0)
    assert (c["n"], c["slower"], c["faster"], c["ties"]) == (4, 3, 0, 1)
    assert c["median_ratio"] == pytest.approx(np.median([1.5, 1.5, 5.0, 1.0]))
    # the pairs as the function must form them, a failure counting as the 20 s cap
    from scipy.stats import wilcoxon
    assert c["wilcoxon_p"] == pytest.approx(wilcoxon([3.0, 4.5, 20.0, 20.0], [2.0, 3.0, 4.0, 20.0]).pvalue, rel=1e-2)
    same = paired_comparison(ref, ref, cap_s=20.0)
    assert same["slower"] == same["faster"] == 0 and same["wilcoxon_p"] is None
    with pytest.raises(ValueError, match="same starts and seeds"):
        paired_comparison(ref, slow[::-1], cap_s=20.0)


def test_the_two_state_target_is_judged_on_the_starts_not_shown_in_training():
    """Thesis §4.3.3.1: the 2-state HMM did the task from the trained positions only."""
    bic = method_statistics([_o("p1", True, 3.0), _o("r00", True, 4.0), _o("r01", True, 4.0)])
    like_thesis = method_statistics([_o("p1", True, 3.0), _o("r00", False, zone="interior"), _o("r01", True, 5.0)])
    trained_only_fail = method_statistics([_o("p1", False, zone="corner"), _o("r00", True, 4.0), _o("r01", True, 4.0)])

    def row(two):
        return next(t for t in targets({"hmm_bic": bic, "hmm_2": two}) if "2 states" in t["target"])
    assert row(like_thesis)["met"] and "random starts 1/2 vs 2/2" in row(like_thesis)["measured"]
    assert not row(trained_only_fail)["met"]                    # a failure from a trained start is not the thesis's
    assert not row(bic)["met"]                                  # as good as the BIC model: not met
