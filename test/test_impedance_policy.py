"""The impedance mode's policy (thesis §5.2, Table 5.1 step 4): springs, limits, safe states."""
import numpy as np
import pytest

from lfd_nodes.control.impedance_policy import (ImpedanceModel, ImpedancePolicy, PolicyLimits,
                                                clip_stiffness, frames_for, quat_to_matrix,
                                                swing_rotation)
from lfd_nodes.jobs.learn_table import fit_impedance_model
from lfd_nodes.learning.errors import ModelFileError
from lfd_nodes.learning.model_io import load_model, save_model

from table_synthetic import dataset

MS = 1_000_000


@pytest.fixture(scope="module")
def trained():
    data, phase, legs = dataset(n_demos=8, seed=3)
    model, facts = fit_impedance_model(data, selected=[3, 4], frames=("robot", "leg"), n_init=2)
    return model, facts, data, phase, legs


def _run(policy, x, w, leg, ticks=40, t0=10 ** 9, leg_age_ns=0):
    out = None
    for k in range(ticks):
        t = t0 + k * MS
        out = policy.update(t, w, x, leg, t - leg_age_ns)
    return out


def test_swing_ignores_the_twist_and_sees_the_tilt():
    twist = quat_to_matrix([0, 0, np.sin(1.0), np.cos(1.0)])
    assert np.allclose(swing_rotation(twist), np.eye(3))
    tilt = quat_to_matrix([np.sin(0.2), 0, 0, np.cos(0.2)])        # 0.4 rad about x
    S = swing_rotation(tilt @ twist)
    assert np.allclose(S @ [0, 0, 1], tilt @ [0, 0, 1])
    assert np.allclose(S.T @ S, np.eye(3))
    A, b = frames_for(("robot", "leg"), 5, np.array([[1, 2, 3, 0, 0, 0, 1.0]]))
    assert A.shape == (1, 2, 5, 5) and np.allclose(A[0, 0], np.eye(5)) and np.allclose(b[0, 1, :3], [1, 2, 3])


def test_stiff_at_a_thread_compliant_while_moving(trained):
    model, facts, data, phase, legs = trained
    pol = ImpedancePolicy(model)
    i_stiff = int(np.flatnonzero(phase == 1)[30])
    i_comp = int(np.flatnonzero(phase == 0)[60])
    _run(pol, data.x[i_stiff], data.wrench[i_stiff], data.leg[i_stiff])
    stiff = np.trace(pol.stiffness_now)
    pol.reset()
    _run(pol, data.x[i_comp], data.wrench[i_comp], data.leg[i_comp])
    compliant = np.trace(pol.stiffness_now)
    assert stiff > 5 * compliant
    # the spring pulls towards the attractor, and the command has no torque
    pol.reset()
    f = _run(pol, data.x[i_stiff] + [0, 0, -0.01], data.wrench[i_stiff], data.leg[i_stiff])
    assert f[2] > 0 and np.all(f[3:] == 0)


def test_invalid_or_stale_inputs_leave_the_arm_compliant(trained):
    model, _, data, phase, _ = trained
    pol = ImpedancePolicy(model, limits=PolicyLimits(stale_s=0.2))
    i = int(np.flatnonzero(phase == 1)[30])
    x, w, leg = data.x[i] + [0, 0, -0.02], data.wrench[i], data.leg[i]
    assert np.linalg.norm(_run(pol, x, w, leg)) > 1.0            # engaged and pulling
    for bad in [dict(leg_age_ns=300 * MS), dict(w=np.r_[w[:5], np.nan]),
                dict(x=np.r_[x[:2], np.inf]), dict(leg=None), dict(leg=np.r_[leg[:3], 0, 0, 0, 0])]:
        pol.reset()
        _run(pol, x, w, leg)
        args = dict(x=x, w=w, leg=leg, leg_age_ns=0)
        args.update(bad)
        f = pol.update(2 * 10 ** 9, args["w"], args["x"], args["leg"],
                       None if args["leg"] is None else 2 * 10 ** 9 - args["leg_age_ns"])
        assert np.all(f == 0), bad
        assert np.trace(pol.stiffness_now) == 0 and pol.reason
    # before the first complete learning period: nothing commanded
    pol.reset()
    assert np.all(pol.update(10 ** 9, w, x, leg, 10 ** 9) == 0)


def test_force_and_stiffness_limits(trained):
    model, _, data, phase, _ = trained
    i = int(np.flatnonzero(phase == 1)[30])
    pol = ImpedancePolicy(model, limits=PolicyLimits(force_limit=5.0, stiffness_limit=500.0))
    assert np.all(np.linalg.eigvalsh(pol.K) <= 500.0 + 1e-9)
    f = _run(pol, data.x[i] + [0.0, 0.0, -0.02], data.wrench[i], data.leg[i])
    assert np.linalg.norm(f) == pytest.approx(5.0)
    K = clip_stiffness(np.array([[[1.0, 0, 0], [0, -2.0, 0], [0, 0, 9.0]]]), 4.0)
    assert np.allclose(np.linalg.eigvalsh(K[0]), [0.0, 1.0, 4.0])
    with pytest.raises(ValueError):
        PolicyLimits(force_limit=float("nan"))
    with pytest.raises(ValueError):
        ImpedancePolicy(model, control_rate_hz=1001.0)


def test_model_file_roundtrip_and_wrong_kind(trained, tmp_path):
    model, _, data, _, _ = trained
    path = save_model(tmp_path / "m.npz", model)
    back = load_model(path)
    assert isinstance(back, ImpedanceModel) and back.selected == model.selected
    h1, _ = model.responsibilities(data.x[:50], data.wrench[:50], data.leg[:50])
    h2, _ = back.responsibilities(data.x[:50], data.wrench[:50], data.leg[:50])
    assert np.array_equal(h1, h2)
    save_model(tmp_path / "p.npz", model.pgmm)
    with pytest.raises(ModelFileError, match="ImpedanceModel"):
        ImpedancePolicy.from_file(tmp_path / "p.npz")


def test_fast_replay_equals_the_tick_by_tick_policy(trained):
    from lfd_nodes.eval.table_assembly import replay_trial, replay_trial_fast

    model, _, data, phase, _ = trained
    rng = np.random.default_rng(0)
    n = 700
    i = int(np.flatnonzero(phase == 1)[30])
    j = int(np.flatnonzero(phase == 0)[60])
    src = np.r_[np.full(350, j), np.full(350, i)]
    t_ns = 10 ** 9 + np.arange(n) * MS
    trial = {"t_ns": t_ns, "x": data.x[src] + rng.normal(0, 1e-3, (n, 3)),
             "wrench": data.wrench[src] + rng.normal(0, 0.2, (n, 6)),
             "leg_t": t_ns[5::33], "leg": data.leg[src][5::33]}
    slow, fast = replay_trial(trial, model), replay_trial_fast(trial, model)
    assert np.allclose(slow["h"], fast["h"]) and np.allclose(slow["command"], fast["command"])
    assert np.allclose(slow["trace"], fast["trace"]) and np.allclose(slow["gated"], fast["gated"])
    assert fast["trace"][-1] > 5 * fast["trace"][340]


def _tilted(leg7, degrees=25.0):
    """The same leg pose tilted about a horizontal axis through its screw end (Fig. 5.7b)."""
    a = np.radians(degrees) / 2
    q = np.array([np.sin(a), 0.0, 0.0, np.cos(a)])               # about x, [qx, qy, qz, qw]
    x1, y1, z1, w1 = q
    x2, y2, z2, w2 = leg7[3:]
    prod = [w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2]
    return np.r_[leg7[:3], prod]


def test_leg_frame_gate_keeps_the_screwing_and_refuses_a_leg_no_component_has_seen(trained):
    from lfd_nodes.control.impedance_policy import leg_gate_d2

    model, _, data, phase, _ = trained
    i = int(np.flatnonzero(phase == 1)[30])
    x, w, leg = data.x[i], data.wrench[i], data.leg[i]
    # at a demonstrated screwing datapoint only components with no influence anyway are gated
    h, _, gated = model.influences(x[None], w[None], leg[None])
    h52, _ = model.responsibilities(x[None], w[None], leg[None])
    assert not gated[0, h52[0].argmax()] and h52[0].max() > 0.99
    assert np.all(h52[gated] < 1e-6) and np.allclose(h, h52, atol=1e-6)
    on = ImpedancePolicy(model)
    _run(on, x, w, leg)
    stiff = np.trace(on.stiffness_now)
    # the same wrench and tip, the leg tilted 25 degrees: far from every component in the leg frame
    tilted = _tilted(leg)
    d2 = model.leg_frame_d2(x[None], tilted[None])[0]
    assert d2.min() > leg_gate_d2(0.999) == pytest.approx(16.266, abs=1e-3)
    on.reset()
    f = _run(on, x + [0, 0, -0.01], w, tilted)
    assert on.gated.all() and np.all(on.h == 0) and np.all(f == 0)
    assert np.trace(on.stiffness_now) == 0 < stiff
    # the gate off (1.0): Eq. (5.2) alone, the influences sum to one again
    off = ImpedancePolicy(model, limits=PolicyLimits(leg_gate=1.0))
    _run(off, x, w, tilted)
    assert not off.gated.any() and off.h.sum() == pytest.approx(1.0)
    for bad in (0.0, 1.5, float("nan"), True):
        with pytest.raises(ValueError, match="leg_gate"):
            PolicyLimits(leg_gate=bad)


def test_a_model_without_a_leg_frame_is_never_gated(trained):
    _, _, data, phase, _ = trained
    model, _ = fit_impedance_model(data, selected=[3, 4], frames=("robot",), n_init=1)
    i = int(np.flatnonzero(phase == 1)[30])
    h, _, gated = model.influences(data.x[i:i + 1], data.wrench[i:i + 1], None)
    assert not gated.any() and h.sum() == pytest.approx(1.0)
    with pytest.raises(Exception, match="no leg frame"):
        model.leg_frame_d2(data.x[i:i + 1], data.leg[i:i + 1])


def test_load_model_knows_the_impedance_kind_in_a_fresh_interpreter(trained, tmp_path):
    # load_model imports the modules that register model kinds; ImpedanceModel lives beside its
    # policy, so a script that only imports model_io once got "unknown model kind"
    import subprocess
    import sys

    model, *_ = trained
    path = save_model(tmp_path / "m.npz", model)
    code = ("from lfd_nodes.learning.model_io import load_model; "
            f"print(type(load_model({str(path)!r})).__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ImpedanceModel"


def test_no_module_is_imported_once_the_ticks_run(trained, tmp_path):
    """The first model step must not pay a first-call cost in the middle of a lockstep run: the
    leg gate's scipy.stats import took 14 s at load ~10 and held the sim past its 2 s timeout.
    In a fresh interpreter: build the policy, then the ticks up to and after the first model
    step import nothing."""
    import subprocess
    import sys

    model = trained[0]
    path = save_model(tmp_path / "m.npz", model)
    code = f"""
import sys
from lfd_nodes.control.impedance_policy import ImpedancePolicy
p = ImpedancePolicy.from_file({str(path)!r})
before = set(sys.modules)
for k in range(3 * p.period_ticks):
    p.update(10**9 + k * 10**6, [0.0] * 6, [0.5, 0.0, 0.4], [0.6, 0.0, 0.3, 0, 0, 0, 1.0], 10**9)
assert p.engaged, p.reason
new = sorted(set(sys.modules) - before)
assert not new, new
print("ok")
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]


def test_a_wrench_whose_period_sum_overflows_leaves_the_arm_compliant(trained):
    # finite samples of 1.7e308 N: their period mean is beyond float range; no model step (it
    # raised out of update before), a compliant arm, a reason
    model, _, data, phase, _ = trained
    pol = ImpedancePolicy(model)
    i = int(np.flatnonzero(phase == 1)[30])
    f = _run(pol, data.x[i], np.full(6, 1.7e308), data.leg[i])
    assert np.all(f == 0) and pol.n_nonfinite >= 1 and "beyond float range" in pol.reason
