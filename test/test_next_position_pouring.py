"""NextPositionPolicy (q(t+1) targets from [wrench, q]): decimation, hold, θ window,
safety clips, NaN rejection, header validation, controller registration."""
import numpy as np
import pytest

from lfd_nodes.control.next_position import NextPositionPolicy, NextPositionSpec
from lfd_nodes.learning.errors import ModelFileError
from lfd_nodes.learning.gmr import GMRa
from lfd_nodes.learning.hmm import GaussianHMM
from lfd_nodes.learning.model_io import save_model
from lfd_nodes.learning.phmm import ParametricHMM
from lfd_nodes.sim.kinematics import ARM_JOINTS

T0 = 1_000_000_000
DT = 1_000_000
JOINTS = ("joint_6",)
SEL = ("Tx", "Fz")


def spec(theta=None):
    return NextPositionSpec(learning_rate_hz=100.0, selected_inputs=SEL, joints=JOINTS,
                            scale_mean=[0.0, -5.0, 0.5, 0.5], scale_std=[0.1, 2.0, 0.3, 0.3],
                            theta_components=theta, theta_window_s=(0.01, 0.03))


def hmm(seed=0):
    rng = np.random.default_rng(seed)
    m = GaussianHMM(n_states=2)
    m.startprob_ = np.array([0.7, 0.3])
    m.transmat_ = np.array([[0.9, 0.1], [0.1, 0.9]])
    m.means_ = rng.normal(size=(2, 4))
    a = rng.normal(size=(2, 4, 4))
    m.covars_ = a @ np.swapaxes(a, 1, 2) / 4 + 0.5 * np.eye(4)
    return m


def feed(policy, n, wrench_of, q_of):
    out = []
    for k in range(n):
        out.append(policy.update(T0 + k * DT, wrench_of(k), q_of(k)))
    return out


def test_one_model_step_per_period_mean_wrench_last_q_held_target():
    m = hmm()
    p = NextPositionPolicy(m, spec(), velocity_limits=np.full(6, 100.0), max_step_factor=1e6)
    rng = np.random.default_rng(1)
    W = rng.normal(size=(30, 6))
    Q = rng.normal(scale=0.1, size=(30, 6)) + 0.5
    out = feed(p, 30, lambda k: W[k], lambda k: Q[k])
    assert p.period_ticks == 10 and p.n_steps == 3
    assert all(o is None for o in out[:9])
    ref = GMRa(m, [0, 1, 2], [3])
    s = spec()
    for j in range(3):
        w = W[10 * j:10 * j + 10][:, [3, 2]].mean(0)       # Tx, Fz: the mean over the period
        q = Q[10 * j + 9]                                   # q: the period's last sample
        x = np.r_[(w - s.scale_mean[:2]) / s.scale_std[:2], (q[5] - 0.5) / 0.3]
        y = ref.step(x)[0] * 0.3 + 0.5
        for k in range(10 * j + 9, min(10 * j + 19, 30)):
            assert out[k][5] == pytest.approx(y)            # held until the next step
            np.testing.assert_allclose(out[k][:5], Q[0][:5])   # joints not modelled: held at the start
    p.reset()
    assert p.target is None and p.n_steps == 0


def test_hmm_holds_still_for_the_start_window_then_counts_periods_from_there():
    s = spec()
    s2 = NextPositionSpec(learning_rate_hz=100.0, selected_inputs=SEL, joints=JOINTS, scale_mean=s.scale_mean,
                          scale_std=s.scale_std, hold_s=0.025)
    p = NextPositionPolicy(hmm(), s2, velocity_limits=np.full(6, 100.0))
    out = feed(p, 45, lambda k: np.zeros(6), lambda k: np.full(6, 0.5))
    assert all(o is None for o in out[:34]) and out[34] is not None   # 25 held + one 10-tick period
    assert p.n_steps == 2


def test_target_clipped_to_the_step_bound_and_the_joint_limits():
    m = hmm()
    m.means_[:, 3] = 50.0               # the model wants joint_6 far away
    vl = np.full(6, 1.0)
    p = NextPositionPolicy(m, spec(), velocity_limits=vl, max_step_factor=2.0,
                           position_limits=(np.full(6, -1.0), np.full(6, 0.52)))
    out = feed(p, 10, lambda k: np.zeros(6), lambda k: np.full(6, 0.5))
    assert out[-1][5] == pytest.approx(0.52)          # the limit (the step bound is 0.5 + 0.02)
    p2 = NextPositionPolicy(m, spec(), velocity_limits=vl, max_step_factor=2.0)
    out = feed(p2, 10, lambda k: np.zeros(6), lambda k: np.full(6, 0.5))
    assert out[-1][5] == pytest.approx(0.5 + 2.0 * 1.0 * 0.01)


def test_a_joint_reading_beyond_its_limit_is_named():
    # the controller refuses such a reading (zero velocity) instead of stepping the model on it
    p = NextPositionPolicy(hmm(), spec(), velocity_limits=np.full(6, 1.0),
                           position_limits=(np.full(6, -1.0), np.full(6, 0.52)))
    assert p.joints_problem(np.full(6, 0.5)) is None
    assert p.joints_problem(np.r_[np.full(5, 0.5), 0.6]) is None          # within the soft margin
    reason = p.joints_problem(np.r_[0.5, 1e6, np.full(4, 0.5)])
    assert reason.startswith("joint_states joint_2 = 1e+06 rad is outside its limits [-1.000, 0.520]")
    assert NextPositionPolicy(hmm(), spec(), velocity_limits=np.full(6, 1.0)).joints_problem(np.full(6, 1e6)) is None


def test_non_finite_output_holds_instead_of_sending_nan():
    # a real model and a wrench no state explains over the first learning period (its likelihood
    # underflows, GMRa gives no output): no target for it, counted once; the next periods answer
    m = hmm()
    p = NextPositionPolicy(m, spec(), velocity_limits=np.full(6, 100.0))
    out = [p.update(T0 + k * DT, np.full(6, 1e160) if k < 10 else np.zeros(6), np.full(6, 0.5)) for k in range(40)]
    assert out[9] is None and p.n_nonfinite == 1
    assert out[-1] is not None and np.all(np.isfinite(out[-1]))
    with pytest.raises(ValueError, match="finite"):
        p.update(T0 + 20 * DT, [np.nan] * 6, np.zeros(6))
    with pytest.raises(ValueError, match="joint angles"):
        p.update(T0 + 21 * DT, np.zeros(6), [0.0] * 5)


def _phmm(seed=0):
    rng = np.random.default_rng(seed)
    m = ParametricHMM(n_states=2)
    m.startprob_ = np.array([0.9, 0.1])
    m.transmat_ = np.array([[0.8, 0.2], [0.0, 1.0]])
    m.W_ = rng.normal(size=(2, 4, 2))
    m.mu_bar_ = rng.normal(size=(2, 4))
    m.covars_ = np.stack([np.eye(4)] * 2)
    m.theta_mean_, m.theta_scale_ = np.zeros(2), np.ones(2)
    m.converged_, m.n_iter_ = True, 1
    m.log_likelihood_history_, m.lower_bound_ = np.zeros(1), 0.0
    return m


def test_phmm_theta_from_the_first_samples_then_gmra_on_the_shifted_model():
    m = _phmm()
    p = NextPositionPolicy(m, spec(theta=("Fz", "Tx")), velocity_limits=np.full(6, 100.0), max_step_factor=1e6)
    rng = np.random.default_rng(3)
    W = rng.normal(size=(60, 6))
    out = feed(p, 60, lambda k: W[k], lambda k: np.full(6, 0.4))
    np.testing.assert_allclose(p.theta, W[10:30][:, [2, 3]].mean(0))   # [0.01, 0.03) s, [Fz, Tx]
    assert all(o is None for o in out[:39])                           # θ window + the first period
    assert out[39] is not None and p.n_steps == 3
    ref = GMRa(m.at(p.theta), [0, 1, 2], [3])
    s = spec()
    w = W[30:40][:, [3, 2]].mean(0)
    y = ref.step(np.r_[(w - s.scale_mean[:2]) / s.scale_std[:2], (0.4 - 0.5) / 0.3])[0] * 0.3 + 0.5
    assert out[39][5] == pytest.approx(y)
    assert p.h.shape == (2,) and p.h.sum() == pytest.approx(1.0)
    p.reset()
    assert p.theta is None


def _header(theta=True):
    s = spec(("Fz", "Tx") if theta else None)
    h = {"learning_rate_hz": 100.0, "decimation": "mean",
         "features": {"selected": list(SEL), "joints": list(JOINTS), "outputs": ["joint_6/position_next"],
                      "columns": s.columns},
         "scaling": {"mean": s.scale_mean.tolist(), "scale": s.scale_std.tolist(), "columns": s.columns}}
    if theta:
        h["theta"] = {"components": ["Fz", "Tx"], "window_s": [0.01, 0.03]}
    return h


def test_header_validation_names_the_key(tmp_path):
    bad = _header()
    bad["features"]["outputs"] = ["joint_6/velocity"]
    with pytest.raises(ModelFileError, match="features.outputs"):
        NextPositionSpec.from_header(bad)
    bad = _header()
    del bad["theta"]
    with pytest.raises(ModelFileError, match="theta.window_s"):
        NextPositionSpec.from_header(bad, parametric=True)
    bad = _header()
    bad["theta"]["window_s"] = [0.5, 0.2]
    with pytest.raises(ModelFileError, match="theta.window_s"):
        NextPositionSpec.from_header(bad, parametric=True)
    bad = _header()
    bad["scaling"]["scale"][0] = 0.0
    with pytest.raises(ModelFileError, match="scaling.scale"):
        NextPositionSpec.from_header(bad, source="m.npz")


def test_controller_gmra_position_mode_loads_both_kinds(tmp_path):
    from lfd_nodes.nodes.controller import ControllerConfig, make_policy

    for name, model, theta in (("hmm", hmm(), False), ("phmm", _phmm(), True)):
        path = save_model(tmp_path / f"{name}.npz", model, header_extra=_header(theta))
        c = ControllerConfig(model=str(path), mode="gmra_position", watchdog_s=0.05,
                             velocity_limits=(1.0,) * 6, control_rate_hz=1000.0, input_frame="x",
                             min_transition=1e-4, use_sim_time=True)
        policy = make_policy(c)
        assert policy.kind == ("ParametricHMM" if theta else "GaussianHMM")
        assert policy.joint_names == ARM_JOINTS
    bad = tmp_path / "velocity.npz"
    save_model(bad, hmm(), header_extra={**_header(False), "features": {**_header(False)["features"],
                                                                       "outputs": ["joint_6/velocity"]}})
    with pytest.raises(ModelFileError, match="velocity.npz"):
        make_policy(ControllerConfig(model=str(bad), mode="gmra_position", watchdog_s=0.05,
                                     velocity_limits=(1.0,) * 6, control_rate_hz=1000.0, input_frame="x",
                                     min_transition=1e-4, use_sim_time=True))
