"""GMRaPolicy (decimation, hold, scaling, clipping, reset), the model header
spec, the input validator and the watchdog, against direct computations."""
import json

import numpy as np
import pytest

from lfd_nodes.control.gmra_policy import (HEADER_KEYS, GMRaPolicy, InputValidator, PolicySpec,
                                           Watchdog)
from lfd_nodes.learning.errors import ModelFileError
from lfd_nodes.learning.gmm import GaussianMixture
from lfd_nodes.learning.gmr import GMRa, gmr
from lfd_nodes.learning.hmm import GaussianHMM
from lfd_nodes.learning.lwr import LocallyWeightedRegression
from lfd_nodes.learning.model_io import load_model, save_model

T0 = 1_000_000_000
DT = 1_000_000  # 1 ms
WIDE = np.full(6, 100.0)  # rad/s: limits that never clip


# -- fixtures shared with test_controller_node.py --------------------------------------
def example_spec(**kw) -> PolicySpec:
    """Inputs deliberately out of wrench order, outputs out of joint order."""
    args = dict(learning_rate_hz=100.0, selected_inputs=("Tz", "Fx"), outputs=("joint_6", "joint_5"),
                scale_mean=[0.1, -2.0, 0.0, 0.05], scale_std=[0.02, 1.5, 0.3, 0.2])
    args.update(kw)
    return PolicySpec(**args)


def _random_mixture(rng, k, d):
    means = rng.normal(scale=1.5, size=(k, d))
    a = rng.normal(size=(k, d, d))
    covars = a @ np.swapaxes(a, 1, 2) / d + 0.3 * np.eye(d)
    return means, covars


def example_hmm(seed=0) -> GaussianHMM:
    """A 3-state, 4-D HMM set by hand: sticky left-to-right transitions so the
    forward variable carries memory."""
    rng = np.random.default_rng(seed)
    model = GaussianHMM(n_states=3)
    model.means_, model.covars_ = _random_mixture(rng, 3, 4)
    model.startprob_ = np.array([0.8, 0.1, 0.1])
    model.transmat_ = np.array([[0.95, 0.05, 0.0], [0.0, 0.95, 0.05], [0.05, 0.0, 0.95]])
    model.log_likelihood_history_ = np.zeros(1)
    return model


def example_gmm(seed=1) -> GaussianMixture:
    rng = np.random.default_rng(seed)
    model = GaussianMixture(n_components=3)
    model.means_, model.covars_ = _random_mixture(rng, 3, 4)
    model.weights_ = np.array([0.5, 0.3, 0.2])
    model.log_likelihood_history_ = np.zeros(1)
    model.converged_, model.n_iter_, model.lower_bound_ = True, 1, 0.0
    return model


def example_wrenches(n, seed=2):
    """(stamps (n,), wrenches (n, 6)): a slow sine in Fx and Tz plus noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    w = rng.normal(scale=0.05, size=(n, 6))
    w[:, 0] += -2.0 + 1.5 * np.sin(2 * np.pi * 2.0 * t)
    w[:, 5] += 0.1 + 0.03 * np.cos(2 * np.pi * 3.0 * t) + rng.normal(scale=0.01, size=n)
    return T0 + np.arange(n) * DT, w


def save_example(path, model=None, spec=None, **extra):
    spec = spec or example_spec()
    header = {**spec.to_header(), "provenance": {"test": True}, **extra}
    return save_model(path, model if model is not None else example_hmm(), header_extra=header)


def _run(policy, stamps, wrenches):
    return np.array([policy.update(int(s), w) for s, w in zip(stamps, wrenches)])


def _reference(model_step, spec, wrenches, n=10, sample=False):
    """Per learning period: mean (or last sample) of the selected inputs,
    standardised, stepped, un-standardised, in joint order."""
    i = spec.n_inputs
    sel = wrenches[:, spec.input_index]
    blocks = sel[: len(sel) // n * n].reshape(-1, n, i)
    x = blocks[:, -1] if sample else blocks.mean(axis=1)
    z = (x - spec.scale_mean[:i]) / spec.scale_std[:i]
    y = np.array([model_step(zj) for zj in z]) * spec.scale_std[i:] + spec.scale_mean[i:]
    out = np.zeros((len(y), 6))
    out[:, 5], out[:, 4] = y[:, 0], y[:, 1]  # outputs are (joint_6, joint_5)
    return out


# -- decimation, hold, equality with GMRa -------------------------------------------------
def test_model_steps_once_per_learning_period_and_holds_in_between():
    policy = GMRaPolicy(example_hmm(), example_spec(), velocity_limits=WIDE)
    assert policy.period_ticks == 10 and policy.kind == "GaussianHMM"
    stamps, w = example_wrenches(95)
    steps, outs = [], []
    for s, wk in zip(stamps, w):
        outs.append(policy.update(int(s), wk))
        steps.append(policy.n_steps)
    steps, outs = np.array(steps), np.array(outs)
    expected_steps = (np.arange(95) + 1) // 10
    np.testing.assert_array_equal(steps, expected_steps)
    assert np.all(outs[:9] == 0.0), "no output before the first learning period is complete"
    for k in range(9, 95):
        if k % 10 != 9:
            np.testing.assert_array_equal(outs[k], outs[k - 1], err_msg=f"tick {k} not held")
        else:
            assert not np.array_equal(outs[k], outs[k - 1]), f"tick {k}: model output did not change"
    # Only the model's output joints move.
    assert np.all(outs[:, :4] == 0.0) and np.all(outs[9:, 4:] != 0.0)


def test_hmm_policy_equals_gmra_on_decimated_standardised_inputs():
    model, spec = example_hmm(), example_spec()
    stamps, w = example_wrenches(400)
    outs = _run(GMRaPolicy(model, spec, velocity_limits=WIDE), stamps, w)
    gmra = GMRa(model, [0, 1], [2, 3], min_transition=1e-4)
    ref = _reference(gmra.step, spec, w)
    np.testing.assert_allclose(outs[9::10], ref, rtol=1e-12, atol=1e-12)
    # Averaging is what the policy does, not sampling the period's last value.
    gmra.reset()
    sampled = _reference(gmra.step, spec, w, sample=True)
    assert np.max(np.abs(sampled - ref)) > 1e-3


def test_state_probabilities_are_the_forward_variable_and_none_without_memory():
    model, spec = example_hmm(), example_spec()
    stamps, w = example_wrenches(200)
    policy = GMRaPolicy(model, spec, velocity_limits=WIDE)
    _run(policy, stamps, w)
    gmra = GMRa(model, [0, 1], [2, 3], min_transition=1e-4)
    _reference(gmra.step, spec, w)
    np.testing.assert_allclose(policy.state_probabilities, gmra.h, rtol=1e-12, atol=1e-15)
    assert policy.state_probabilities.sum() == pytest.approx(1.0)
    assert GMRaPolicy(example_gmm(), spec, velocity_limits=WIDE).state_probabilities is None


def test_sample_decimation_takes_the_periods_last_value():
    model, spec = example_hmm(), example_spec(decimation="sample")
    stamps, w = example_wrenches(200)
    outs = _run(GMRaPolicy(model, spec, velocity_limits=WIDE), stamps, w)
    gmra = GMRa(model, [0, 1], [2, 3], min_transition=1e-4)
    np.testing.assert_allclose(outs[9::10], _reference(gmra.step, spec, w, sample=True), rtol=1e-12, atol=1e-12)


def test_gmm_policy_is_plain_gmr_and_lwr_policy_is_lwr():
    spec = example_spec()
    stamps, w = example_wrenches(200)
    gmm = example_gmm()
    outs = _run(GMRaPolicy(gmm, spec, velocity_limits=WIDE), stamps, w)
    ref = _reference(lambda z: gmr(gmm.means_, gmm.covars_, gmm.weights_, z, [0, 1], [2, 3])[0], spec, w)
    np.testing.assert_allclose(outs[9::10], ref, rtol=1e-10, atol=1e-12)

    rng = np.random.default_rng(3)
    X = rng.normal(size=(300, 2))
    Y = np.column_stack([np.sin(X[:, 0]) + X[:, 1], X[:, 0] * X[:, 1]])
    lwr = LocallyWeightedRegression(n_receptive_fields=8, random_state=0).fit(X, Y)
    policy = GMRaPolicy(lwr, spec, velocity_limits=WIDE)
    assert policy.kind == "LocallyWeightedRegression"
    outs = _run(policy, stamps, w)
    ref = _reference(lambda z: lwr.predict(z[None])[0], spec, w)
    np.testing.assert_allclose(outs[9::10], ref, rtol=1e-12, atol=1e-12)


def test_output_is_clipped_to_velocity_limits():
    stamps, w = example_wrenches(300)
    free = _run(GMRaPolicy(example_hmm(), example_spec(), velocity_limits=WIDE), stamps, w)
    limits = np.array([1.0, 1.0, 1.0, 1.0, 0.3, 0.05])
    assert np.any(np.abs(free) > limits), "the test needs outputs beyond the limits"
    clipped = _run(GMRaPolicy(example_hmm(), example_spec(), velocity_limits=limits), stamps, w)
    np.testing.assert_allclose(clipped, np.clip(free, -limits, limits))
    assert np.any(np.abs(clipped[:, 5]) == 0.05)


def test_reset_clears_decimation_buffer_and_forward_variable():
    model, spec = example_hmm(), example_spec()
    stamps, w = example_wrenches(600)
    a, b = (stamps[:305], w[:305]), (stamps[305:], w[305:][::-1].copy())
    fresh = _run(GMRaPolicy(model, spec, velocity_limits=WIDE), *b)
    policy = GMRaPolicy(model, spec, velocity_limits=WIDE)
    _run(policy, *a)  # ends mid-period: 5 samples in the buffer
    continued = _run(GMRaPolicy(model, spec, velocity_limits=WIDE), np.concatenate([a[0], b[0]]),
                     np.concatenate([a[1], b[1]]))[305:]
    assert np.max(np.abs(continued - fresh)) > 1e-3, "the history must matter for this test"
    policy.reset()
    assert np.all(policy.output == 0.0) and policy.n_steps == 0
    np.testing.assert_array_equal(_run(policy, *b), fresh)


def test_incomplete_period_is_stepped_when_the_next_one_starts():
    model, spec = example_hmm(), example_spec()
    stamps, w = example_wrenches(30)
    keep = np.ones(30, bool)
    keep[[3, 19]] = False  # tick 19 is the last of period 1
    policy = GMRaPolicy(model, spec, velocity_limits=WIDE)
    outs = {int(s): policy.update(int(s), wk) for s, wk, k in zip(stamps, w, keep) if k}
    assert policy.n_steps == 3
    gmra = GMRa(model, [0, 1], [2, 3], min_transition=1e-4)
    i = spec.n_inputs
    for period, tick_out in ((0, 9), (1, 20), (2, 29)):
        ticks = [t for t in range(10 * period, 10 * period + 10) if keep[t]]
        x = w[ticks][:, spec.input_index].mean(axis=0)
        y = gmra.step((x - spec.scale_mean[:i]) / spec.scale_std[:i]) * spec.scale_std[i:] + spec.scale_mean[i:]
        np.testing.assert_allclose(outs[int(stamps[tick_out])][[5, 4]], y, rtol=1e-12)


def test_update_refuses_bad_samples():
    policy = GMRaPolicy(example_hmm(), example_spec(), velocity_limits=WIDE)
    policy.update(T0, np.zeros(6))
    with pytest.raises(ValueError, match="not after"):
        policy.update(T0, np.zeros(6))
    with pytest.raises(ValueError, match="finite"):
        policy.update(T0 + DT, [0, np.nan, 0, 0, 0, 0])


# -- the header spec and model files ----------------------------------------------------
def test_spec_header_round_trip_through_a_model_file(tmp_path):
    path = save_example(tmp_path / "m.npz")
    policy = GMRaPolicy.from_file(path, velocity_limits=WIDE)
    assert policy.spec.selected_inputs == ("Tz", "Fx") and policy.spec.outputs == ("joint_6", "joint_5")
    stamps, w = example_wrenches(100)
    np.testing.assert_array_equal(_run(policy, stamps, w),
                                  _run(GMRaPolicy(example_hmm(), example_spec(), velocity_limits=WIDE),
                                       stamps, w))
    header = json.loads(json.dumps(example_spec().to_header()))
    for key in HEADER_KEYS:
        node = header
        for part in key.split("."):
            node = node[part]
    assert header["features"]["outputs"] == ["joint_6/velocity", "joint_5/velocity"]
    assert PolicySpec.from_header(header).columns == header["scaling"]["columns"]


@pytest.mark.parametrize("edit, key", [
    (lambda h: h.pop("learning_rate_hz"), "learning_rate_hz"),
    (lambda h: h.pop("scaling"), "scaling.mean"),
    (lambda h: h["features"].pop("selected"), "features.selected"),
    (lambda h: h.update(learning_rate_hz=-5), "learning_rate_hz"),
    (lambda h: h["features"].update(selected=["Tz", "Fw"]), "features.selected"),
    (lambda h: h["features"].update(selected=["Tz", "Tz"]), "features.selected"),
    (lambda h: h["features"].update(outputs=[]), "features.outputs"),
    (lambda h: h["features"].update(outputs=["joint_6/position", "joint_5/position"]), "features.outputs"),
    (lambda h: h.update(decimation="median"), "decimation"),
    (lambda h: h["scaling"].update(scale=[1.0, 0.0, 1.0, 1.0]), "scaling.scale"),
    (lambda h: h["scaling"].update(mean=[1.0, 2.0]), "scaling.mean"),
    (lambda h: h["scaling"].update(mean=[1.0, 2.0, None, 1.0]), "scaling.mean"),
    (lambda h: h["scaling"].update(columns=["Fx", "Tz", "joint_6/velocity", "joint_5/velocity"]),
     "scaling.columns"),
    (lambda h: h["features"].update(input_columns=[2, 3]), "features.input_columns"),
])
def test_bad_header_names_file_and_key(tmp_path, edit, key):
    header = example_spec().to_header()
    edit(header)
    path = save_model(tmp_path / "bad.npz", example_hmm(), header_extra=header)
    with pytest.raises(ModelFileError) as e:
        GMRaPolicy.from_file(path, velocity_limits=WIDE)
    assert str(path) in str(e.value) and key in str(e.value), str(e.value)


def test_model_that_does_not_match_its_header_is_refused(tmp_path):
    spec = example_spec(selected_inputs=("Tz", "Fx", "Fy"), scale_mean=[0] * 5, scale_std=[1] * 5)
    path = save_example(tmp_path / "m.npz", spec=spec)
    with pytest.raises(ModelFileError, match="4 features.*3 inputs") as e:
        GMRaPolicy.from_file(path, velocity_limits=WIDE)
    assert str(path) in str(e.value)
    with pytest.raises(ModelFileError, match="no such model file"):
        GMRaPolicy.from_file(tmp_path / "missing.npz", velocity_limits=WIDE)
    (tmp_path / "corrupt.npz").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(ModelFileError, match="corrupt.npz"):
        GMRaPolicy.from_file(tmp_path / "corrupt.npz", velocity_limits=WIDE)


def test_constructor_checks_rates_limits_and_joints():
    with pytest.raises(ValueError, match="integer multiple"):
        GMRaPolicy(example_hmm(), example_spec(learning_rate_hz=300.0), velocity_limits=WIDE)
    with pytest.raises(ValueError, match="velocity_limits"):
        GMRaPolicy(example_hmm(), example_spec(), velocity_limits=[1.0] * 5)
    with pytest.raises(ValueError, match="joint_7"):
        GMRaPolicy(example_hmm(), example_spec(outputs=("joint_7", "joint_5")), velocity_limits=WIDE)
    p = GMRaPolicy(example_hmm(), example_spec(learning_rate_hz=50.0), velocity_limits=WIDE)
    assert p.period_ticks == 20


# -- validator and watchdog --------------------------------------------------------------
def test_validator_reasons():
    v = InputValidator()
    ok = np.arange(6.0)
    assert v.check(T0, "ft_sensor_base_aligned", ok) is None
    r = v.check(T0 + DT, "ft_sensor_base_aligned", [0, np.nan, 0, np.inf, 0, 0])
    assert r.answer and r.kind == "non_finite" and "Fy" in r.reason and "Tx" in r.reason
    r = v.check(T0 + 2 * DT, "ft_sensor", ok)
    assert r.answer and r.kind == "frame" and "'ft_sensor'" in r.reason and "ft_sensor_base_aligned" in r.reason
    r = v.check(T0 + 2 * DT, "ft_sensor_base_aligned", ok)
    assert not r.answer and "not after" in r.reason
    r = v.check(T0, "ft_sensor_base_aligned", ok)
    assert not r.answer and "not after" in r.reason
    r = v.check(0, "ft_sensor_base_aligned", ok)
    assert not r.answer and r.kind == "stamp" and "unstamped" in r.reason
    assert v.check(T0 + 3 * DT, "ft_sensor_base_aligned", ok) is None
    v.reset()
    assert v.check(T0, "ft_sensor_base_aligned", ok) is None
    assert InputValidator("ft_sensor").check(T0, "ft_sensor", ok) is None


def test_watchdog_detects_a_stall_within_timeout_plus_one_cycle():
    wd = Watchdog(0.05)
    timeout_ticks = 50
    assert wd.poll(T0 + 10_000 * DT) == (False, False), "nothing is stale before the first input"
    first_stale, began = None, []
    for k in range(300):
        now = T0 + k * DT
        if k < 100:
            wd.feed(now)
        stale, b = wd.poll(now)
        if b:
            began.append(k)
        if stale and first_stale is None:
            first_stale = k
        if first_stale is not None:
            assert stale, f"tick {k}: stall ended without input"
    last_fed = 99
    assert timeout_ticks < first_stale - last_fed <= timeout_ticks + 1, first_stale
    assert began == [first_stale], "a stall begins once"
    assert wd.feed(T0 + 300 * DT) is True
    assert wd.poll(T0 + 301 * DT) == (False, False) and not wd.stalled
    with pytest.raises(ValueError, match="timeout"):
        Watchdog(0.0)


# -- the learner's model files ---------------------------------------------------------
def test_policy_decimates_like_the_learner_and_reads_its_model(tmp_path):
    """A model from lfd_nodes.jobs.learn on synthetic bags: feeding a bag's
    1 kHz wrench to the policy steps GMRa on exactly the learner's resampled
    inputs (lfd_nodes.bag.dataset), standardised with the stored scaling."""
    from test_dataset import ramps, write_bag

    from lfd_nodes.bag.dataset import load_dataset
    from lfd_nodes.jobs.learn import learn

    data = tmp_path / "data"
    data.mkdir()
    for i in range(3):
        wrench, vel, q = ramps(2000, seed=10 + i)
        vel[:, 0] = 0.5 * wrench[:, 2] - 0.2 * wrench[:, 4]  # a skill the MI selection can find
        write_bag(data / f"demo_{i:03d}.mcap", wrench, vel, q, index=i, seed=i)
    model_path = tmp_path / "model.npz"
    learn(data, model_path, rig="ball_in_box", output_kind="velocity", n_states_range=(2, 2), k=2, sensitivity=False,
          progress=lambda line: None)
    policy = GMRaPolicy.from_file(model_path, velocity_limits=WIDE)
    spec = policy.spec
    assert policy.kind == "GaussianHMM" and spec.learning_rate_hz == 50.0 and policy.period_ticks == 20
    assert spec.outputs == tuple(f"joint_{j}" for j in range(1, 7))

    wrench, vel, q = ramps(2000, seed=10)
    vel[:, 0] = 0.5 * wrench[:, 2] - 0.2 * wrench[:, 4]
    stamps = 2_000_000_000 + np.arange(2000) * DT
    outs = _run(policy, stamps, wrench)
    d = load_dataset(data, rate_hz=50)
    x = d.inputs[: d.lengths[0]][:, spec.input_index]
    i = spec.n_inputs
    gmra = GMRa(load_model(model_path), np.arange(i), np.arange(i, i + 6), min_transition=1e-4)
    y = np.array([gmra.step(z) for z in (x - spec.scale_mean[:i]) / spec.scale_std[:i]])
    y = y * spec.scale_std[i:] + spec.scale_mean[i:]
    np.testing.assert_allclose(outs[19::20], y, rtol=1e-9, atol=1e-12)
    # The learned skill: joint_1 follows 0.5 Fz - 0.2 Ty (period means), roughly.
    target = (0.5 * wrench[:, 2] - 0.2 * wrench[:, 4]).reshape(-1, 20).mean(axis=1)
    assert np.corrcoef(outs[19::20, 0], target)[0, 1] > 0.9


def test_an_input_beyond_every_state_stops_for_its_step_and_is_forgotten():
    # a finite input so far from every state that its likelihood underflows (or one beyond float
    # range once standardised) gives no output for its step (zero velocity, counted) and leaves no
    # trace: the steps after it equal a fresh policy's on the same inputs (before the fix the
    # forward variable stayed NaN for the rest of the episode, and LWR raised out of update)
    spec = example_spec()
    stamps, w = example_wrenches(200)
    rng = np.random.default_rng(3)
    X = rng.normal(size=(300, 2))
    lwr = LocallyWeightedRegression(n_receptive_fields=8, random_state=0).fit(X, np.column_stack([X[:, 0], X[:, 1]]))
    for model, huge in ((example_hmm(), 1e160), (lwr, 1.7e308)):
        bad = w.copy()
        bad[:10] = huge                                   # the whole first learning period
        policy = GMRaPolicy(model, spec, velocity_limits=WIDE)
        outs = _run(policy, stamps, bad)
        assert np.all(outs[:10] == 0.0) and policy.n_nonfinite == 1
        fresh = _run(GMRaPolicy(model, spec, velocity_limits=WIDE), stamps[10:], w[10:])
        np.testing.assert_allclose(outs[10:], fresh, rtol=1e-12, atol=1e-12)


def test_gmra_forgets_a_step_that_left_no_forward_variable():
    hmm = example_hmm()
    a, b = GMRa(hmm, [0, 1], [2, 3]), GMRa(hmm, [0, 1], [2, 3])
    assert np.all(np.isnan(a.step([1e160, 0.0]))) and a.n_lost == 1
    assert np.all(np.isfinite(a.h))
    for x in ([0.1, -0.2], [0.3, 0.1]):
        np.testing.assert_allclose(a.step(x), b.step(x), rtol=1e-12)
