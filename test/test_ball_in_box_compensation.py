"""Issue 3 checks as pure tests: the ball_in_box rig without the ball, the
calibration job's tool, the ft_filter core (lfd_nodes.eval.compensation_check)."""
import pytest

from calibration_fixtures import calibrated
from lfd_nodes.eval.compensation_check import (MODE_BAND_HZ, ball_static_wrench_at_edge,
                                               figure_rows, run_compensation_check)
from lfd_nodes.sim import make_rig


@pytest.fixture(scope="module")
def check():
    result, _ = calibrated("ball_in_box")
    out = run_compensation_check(result.calibration, seed=1, motion_s=6.0)
    for row in figure_rows(out):              # shown with pytest -s; bench/bench_compensation.py prints the same rows
        print(" | ".join(str(x) for x in row))
    return out


def test_yardstick_is_the_nominal_ball_at_the_front_wall():
    force, torque = ball_static_wrench_at_edge(make_rig("ball_in_box", with_ball=False))
    assert force == pytest.approx(0.0329 * 9.81)
    # about 0.20 m from the sensing plane along the tool axis (ball_in_box.py docstring)
    assert 0.18 * force < torque < 0.22 * force


def test_no_contact_and_residual_below_a_tenth_of_the_ball(check):
    assert check.max_contacts == 0           # nothing but the sensor holds the container
    assert check.residual_force <= 0.1 * check.ball_force
    assert check.residual_torque <= 0.1 * check.ball_torque


def test_raw_wrench_is_dominated_by_the_container(check):
    assert check.raw_force >= 20 * check.residual_force
    assert check.raw_torque >= 20 * check.residual_torque
    assert check.raw_force > 5 * check.ball_force


def test_container_mode_in_the_raw_wrench_and_what_each_filter_does(check):
    assert MODE_BAND_HZ[0] <= check.mode_hz <= MODE_BAND_HZ[1]
    assert check.attenuation_db["default"] >= 20
    assert check.attenuation_db["thesis"] < 20
    for name in ("default", "thesis"):        # measured agrees with the design
        assert check.attenuation_db[name] == pytest.approx(check.design_attenuation_db[name], abs=6)
        assert check.group_delay_s[name] == pytest.approx(check.design_group_delay_s[name],
                                                          rel=0.3)
    assert check.group_delay_s["default"] > check.group_delay_s["thesis"]
