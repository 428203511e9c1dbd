"""The person's hand on the haptic handle (lfd_nodes.teachers.hand), without ROS."""
import math
from dataclasses import replace

import numpy as np
import pytest

from lfd_nodes.teachers.ball_in_box import PROFILES as BALL_PROFILES
from lfd_nodes.teachers.hand import Hand
from lfd_nodes.teachers.pouring import PROFILES as POUR_PROFILES

DT = 0.001
QUIET = replace(BALL_PROFILES["careful"], motor_noise=0.0, motor_noise_gain=0.0, tremor=0.0)


def _hand(profile=QUIET, seed=0):
    hand = Hand(profile, DT)
    hand.reset(np.random.default_rng(seed), [0.0, 1.0, 2.0])
    return hand


def test_rotation_follows_the_intent_at_the_bounded_rate_then_with_the_lag():
    hand = _hand()
    rate = math.radians(10.0)
    intent = [0.0, 0.0, 0.0, 0.0, 0.2, 0.0]
    plans, poses = [], []
    for k in range(3000):
        handle = hand.move(k * DT, intent, rate, 10.0, [0.0] * 6)
        plans.append(hand.plan[4])
        poses.append(hand.pose[4])
    # the plan turns at 10 deg/s until it reaches the intent (0.2 rad after 1.146 s)
    assert plans[499] == pytest.approx(0.5 * rate, rel=1e-6)
    assert plans[-1] == pytest.approx(0.2, abs=1e-12)
    # the hand lags the plan (first order, hand_lag), then settles on it; nothing else moves
    lag = QUIET.hand_lag
    assert plans[499] - poses[499] == pytest.approx(rate * lag, rel=0.05)   # a ramp's lag: rate × τ
    assert poses[-1] == pytest.approx(0.2, abs=1e-6)
    assert handle[4] == pytest.approx(0.2, abs=1e-4)
    assert max(abs(v) for i, v in enumerate(handle) if i != 4) < 1e-12


def test_a_braced_steady_load_does_not_move_the_handle_but_a_change_does():
    felt = [0.0, 0.0, 0.0, 0.05, 0.0, 0.0]
    braced = _hand()
    braced.brace(felt)
    unbraced = _hand()
    moved_b = max(abs(braced.move(k * DT, [0.0] * 6, 1.0, 10.0, felt)[3]) for k in range(200))
    moved_u = max(abs(unbraced.move(k * DT, [0.0] * 6, 1.0, 10.0, felt)[3]) for k in range(200))
    assert moved_b < 1e-12
    # an unbraced 0.05 N·m on the 2 N·m/rad arm pushes the handle by up to ~25 mrad
    assert 0.01 < moved_u < 0.06


def test_noise_and_tremor_are_seeded_and_scale_with_the_profile():
    profile = BALL_PROFILES["novice"]

    def run(seed):
        hand = _hand(profile, seed)
        return np.array([hand.move(k * DT, [0.0] * 6, 1.0, 10.0, [0.0] * 6) for k in range(2000)])

    a, b, c = run(1), run(1), run(2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    # rotation noise at rest of the order of motor_noise + tremor (0.6 + 0.15 deg), never degrees more
    assert 0.1 * profile.motor_noise < np.std(a[:, 3:]) < 3 * (profile.motor_noise + profile.tremor)
    # the position noise is the rotation noise over a 0.1 m lever
    assert np.std(a[:, :3]) < 0.2 * np.std(a[:, 3:])


def test_both_operators_profiles_carry_the_hand_fields_and_bad_use_is_refused():
    for profile in (*BALL_PROFILES.values(), *POUR_PROFILES.values()):
        Hand(profile, DT)
    with pytest.raises(ValueError, match="hand_lag"):
        Hand(object(), DT)
    with pytest.raises(RuntimeError, match="reset"):
        Hand(QUIET, DT).move(0.0, [0.0] * 6, 1.0, 10.0, [0.0] * 6)
    with pytest.raises(ValueError, match="3 angles"):
        Hand(QUIET, DT).reset(np.random.default_rng(0), [0.0])
