"""The in-process pouring loop (eval/pouring_offline.py): rig -> filter -> position policy -> rig, no ROS."""

import math

import numpy as np
import pytest

from lfd_nodes.eval.pouring_offline import run_offline_pouring
from lfd_nodes.sim.kinematics import ARM_JOINTS

J6 = ARM_JOINTS.index("joint_6")


class Scripted:
    """Holds for 0.5 s, tilts joint 6 to ``tilt_deg`` (ramped), holds it ``hold_s``, returns."""

    def __init__(self, tilt_deg, hold_s):
        self.tilt, self.hold_s = math.radians(tilt_deg), hold_s
        self.reset()

    def reset(self):
        self.t0 = self.q0 = None
        self.h = None
        self.wrench_seen = []

    def update(self, stamp_ns, wrench, q):
        if self.t0 is None:
            self.t0, self.q0 = stamp_ns, np.array(q, dtype=float)
        self.wrench_seen.append(np.array(wrench))
        t = (stamp_ns - self.t0) * 1e-9
        if t < 0.5:
            return None
        up = min(1.0, (t - 0.5) / 1.0)
        down = min(1.0, max(0.0, (t - 1.5 - self.hold_s) / 1.0))
        target = self.q0.copy()
        target[J6] += self.tilt * (up - down)
        return target


@pytest.fixture(scope="module")
def calibration(pouring_calibration):
    return pouring_calibration


def test_a_policy_that_never_moves_pours_nothing(calibration):
    class Hold:
        h = None

        def reset(self):
            pass

        def update(self, stamp_ns, wrench, q):
            return None

    r = run_offline_pouring(Hold(), calibration, 900.0, seed=1, cap_s=1.0)
    assert r.poured_ml == 0.0 and r.max_tilt_deg < 0.5 and r.returned_s is None


def test_tilt_pour_return_is_measured_and_deterministic(calibration):
    p = Scripted(86.0, 1.5)
    a = run_offline_pouring(p, calibration, 900.0, seed=3, cap_s=5.5)
    # the bottle went over the lip (73 deg at 900 ml), poured into the glass, came back
    assert 84.0 < a.max_tilt_deg < 88.0
    assert a.poured_ml > 5.0 and a.end_tilt_deg < 5.0 and a.returned_s is not None
    assert a.glass_ml[-1] == pytest.approx(a.poured_ml, abs=1.0)
    # the filter ran: at rest the compensated Fz is the content's weight (~ -0.9 kg * g)
    fz = np.array(p.wrench_seen)[200:500, 2].mean()
    assert fz == pytest.approx(-0.9 * 9.81, abs=0.6)
    b = run_offline_pouring(p, calibration, 900.0, seed=3, cap_s=5.5)
    assert b.poured_ml == a.poured_ml and np.array_equal(a.q6, b.q6)
    # below the lip nothing leaves
    c = run_offline_pouring(Scripted(65.0, 1.5), calibration, 900.0, seed=3, cap_s=4.0)
    assert c.poured_ml == 0.0 and c.max_tilt_deg == pytest.approx(65.0, abs=1.0)
