"""Pouring: the scripted person in a closed loop without ROS, the dataset plan, the learner.

One closed-loop execution (rig + stand-in filter + operator in one process,
two drinks from the full bottle) is shared by the teacher and learning tests.
"""
import math

import numpy as np
import pytest

from lfd_nodes.jobs.learn import DEFAULT_STATES_CAP
from lfd_nodes.jobs.learn_pouring import PHMM_STATES, THETA, learn_pouring, segment_drinks
from lfd_nodes.jobs.pouring import PHMM_EXECUTION, dataset_plan
from lfd_nodes.learning.hmm import GaussianHMM
from lfd_nodes.learning.model_io import load_model, read_header
from lfd_nodes.learning.phmm import ParametricHMM
from lfd_nodes.sim import make_rig
from lfd_nodes.sim.kinematics import ArmKinematics
from lfd_nodes.teachers.pouring import (PROFILES, PouringOperator, PouringPersonDraw,
                                        run_pouring_execution)
from test_dataset import write_bag

# Seeded. The careful person slows the flow over the last 45-60 ml (measured
# in-process, 4 drinks, seeds 0-7 of this profile: every drink 91.5-105.0 ml);
# this fixture (seed 5, 2 drinks) gave 102.3 and 95.1 ml.
SEED = 5


@pytest.fixture(scope="module")
def kinematics():
    return ArmKinematics()


@pytest.fixture(scope="module")
def execution(kinematics):
    rig = make_rig("pouring", unit_seed=1)
    operator = PouringOperator(kinematics, profile="careful", n_drinks=2)
    return run_pouring_execution(rig, operator, 1000.0, SEED, time_cap=45.0)


def test_two_drinks_of_100_ml_each(execution):
    assert execution.phases[-1][1] == "done", execution.phases
    assert len(execution.drinks_ml) == 2
    for ml in execution.drinks_ml:
        assert ml == pytest.approx(100.0, abs=15.0), execution.drinks_ml
    assert execution.spilled_ml < 5.0
    # what left the bottle is in the glass or was spilled
    assert execution.bottle_ml + execution.glass_ml[-1] + execution.spilled_ml == pytest.approx(1000.0, abs=0.5)


def test_phases_and_the_return_to_the_start_pose(execution):
    phases = [p for _, p, _ in execution.phases]
    assert phases == ["rest", "tilt", "pour", "return"] * 2 + ["done"]
    q, dt = execution.q, 1e-3
    rest_starts = [t for t, p, _ in execution.phases if p in ("rest", "done")][1:]
    for t in rest_starts:      # back at the start pose after each drink, every joint
        assert np.max(np.abs(q[int(t / dt)] - q[0])) < math.radians(2.0)
    # the emptier the bottle, the further it turns (thesis §4.4.2.1, Fig. 4.7)
    tilts = [(a, b) for (a, pa, _), (b, pb, _) in zip(execution.phases, execution.phases[1:])
             if pa == "pour"]
    peak = [np.max(q[int(a / dt):int(b / dt) + 1000, 5] - q[0, 5]) for a, b in tilts]
    assert peak[1] > peak[0] + math.radians(3.0)
    # joint 6 does the pouring; the other joints stay near the start pose
    assert np.max(np.abs(q[:, :5] - q[0, :5])) < math.radians(3.0)


def test_the_person_varies_with_the_seed_and_between_drinks():
    rng = lambda s: np.random.default_rng([s, 0x90B])  # noqa: E731
    a = PouringPersonDraw.from_profile(PROFILES["novice"], rng(1))
    b = PouringPersonDraw.from_profile(PROFILES["novice"], rng(1))
    c = PouringPersonDraw.from_profile(PROFILES["novice"], rng(2))
    assert a == b and a != c
    speeds = [d.speed for d in a.drinks]
    assert len(set(speeds)) == 4 and min(speeds) >= 0.8 and max(speeds) <= 1.2


def test_the_person_looks_at_the_glass_only(kinematics):
    """Bottle and in-flight volumes (what a person cannot read off the scene)
    never change the command; the glass volume does."""
    rig = make_rig("pouring")
    rig.reset(seed=0)
    q = rig.read_sensors().position

    def run(volumes):
        op = PouringOperator(kinematics, profile="brisk")
        op.reset(7)
        out = []
        for k in range(1500):
            t = 1.0 + k * 1e-3
            v = None if k % 10 else volumes(t)
            out.append(op.step(t, v, np.zeros(6), q))
        return np.array(out)

    base = run(lambda t: [1000.0, 0.0, 0.0])
    assert np.array_equal(base, run(lambda t: [500.0 + t, 0.0, 3.0 * t]))
    assert not np.array_equal(base, run(lambda t: [1000.0, 40.0 * max(0.0, t - 1.6), 0.0]))


def test_dataset_plan_splits():
    ics, splits, extras = dataset_plan(3)
    assert splits == ["train", "train", "query"]
    assert all(ic == {"fill_ml": 1000.0} for ic in ics)
    assert [e["task_parameter"]["execution"] for e in extras] == [0, 1, 2]
    assert [e["task_parameter"]["phmm"] for e in extras] == [i == PHMM_EXECUTION for i in range(3)]
    assert extras[PHMM_EXECUTION]["task_parameter"]["phmm"] and splits[PHMM_EXECUTION] == "train"
    assert all(e["operator_profile"] == "careful" for e in extras)   # three careful people, own draws
    with pytest.raises(ValueError, match="executions"):
        dataset_plan(1)


def test_segment_drinks_from_the_joints_alone():
    q = np.zeros((1000, 6))
    q[100:300, 5] = 1.0          # a drink of 2 s at 100 Hz
    q[400:420, 5] = 1.0          # 0.2 s: the hand's noise, not a drink
    q[600:900, 5] = 1.2
    assert segment_drinks(q, rate_hz=100.0) == [(100, 300), (600, 900)]


def _two_train_bags(execution, tmp_path):
    """Two copies of the execution as two train bags (different seeds of the same run);
    the PHMM takes the first."""
    data = tmp_path / "data"
    data.mkdir()
    for i in range(2):
        write_bag(data / f"demo_{i:03d}.mcap", execution.wrench, execution.qdot, execution.q,
                  rig="pouring", index=i, seed=i, task=True)
    return data


def test_learning_job_on_the_closed_loop_execution(execution, tmp_path):
    data = _two_train_bags(execution, tmp_path)
    out = tmp_path / "models"
    report = learn_pouring(data, out, rate_hz=25.0, n_states_range=(2, 4), k=3, seed=0,
                           progress=lambda s: None)
    assert report["drinks_per_execution"] == [2, 2]
    hmm, phmm = load_model(out / "hmm.npz"), load_model(out / "phmm.npz")
    # the content's weight and its moment about the sensor carry the most
    # information, about equally (thesis Fig. 3.6); MIFS-U starts with one of them
    mi = np.mean(read_header(out / "hmm.npz")["extra"]["selection"]["mi_table"]["mi"], axis=1)
    names = ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"]
    assert {names[i] for i in np.argsort(mi)[-2:]} == {"Fz", "Tx"}, mi
    assert report["selected"][0] in ("Fz", "Tx") and len(report["selected"]) == 3
    assert isinstance(hmm, GaussianHMM) and isinstance(phmm, ParametricHMM)
    header = read_header(out / "phmm.npz")["extra"]
    assert header["learning_rate_hz"] == 25.0 and header["theta"]["components"] == list(THETA)
    thetas = np.array(header["theta"]["training"])
    assert thetas.shape == (2, 2)
    # the second drink starts with ~100 ml less: Fz is less negative by ~1 N
    assert thetas[1, 0] - thetas[0, 0] == pytest.approx(0.98, abs=0.25)
    d = len(header["features"]["columns"])
    # only joint 6 moves in these demonstrations: the others are held, not modelled
    assert header["features"]["joints"] == ["joint_6"] and len(header["features"]["held_joints"]) == 5
    assert d == 3 + 2 and phmm.at(thetas[0]).means_.shape == (PHMM_STATES, d)
    assert header["start"]["hold_s"] == 0.6 and header["theta"]["window_s"] == [0.3, 0.6]
    assert 0 < header["limits"]["max_step"][0] < 0.5
    assert header["scaling"]["columns"] == header["features"]["columns"]
    # both models left-to-right (thesis Fig. 4.8); GMRa's forward variable on the wrench
    assert header["topology"] == "left_to_right" and header["gmra"]["forward_inputs"] == "wrench"
    # the HMM's states by the shared BIC sweep (learn.bic_sweep), extended past the range's top as
    # the ball-in-box learner's
    hx = read_header(out / "hmm.npz")["extra"]
    assert hx["provenance"]["config"]["states_cap"] == DEFAULT_STATES_CAP
    assert [r["n_states"] for r in hx["bic"]][:3] == [2, 3, 4]
    assert all(r["topology"] == "left_to_right" for r in hx["bic"]) and hx["n_states"] == hmm.n_states
    for m in (hmm, phmm):
        assert np.all(np.tril(m.transmat_, -1) < 1e-3) and m.startprob_[0] > 0.99


def test_hmm_on_whole_executions(execution, tmp_path):
    # the thesis's alternative reading (§4.4.2.1: one HMM over complete executions): one
    # training sequence per bag, said so in the header; anything else is refused by name
    data = _two_train_bags(execution, tmp_path)
    learn_pouring(data, tmp_path / "m", rate_hz=25.0, n_states_range=(2, 3), k=3, seed=0,
                  hmm_sequences="executions", progress=lambda s: None)
    training = read_header(tmp_path / "m" / "hmm.npz")["extra"]["training"]
    assert training["sequences"] == "executions" and len(training["lengths"]) == 2
    drinks = read_header(tmp_path / "m" / "phmm.npz")["extra"]["training"]
    assert drinks["sequences"] == "drinks" and drinks["n_drinks"] == 2
    with pytest.raises(ValueError, match="states_cap -1 must be an int >= 0"):
        learn_pouring(data, tmp_path / "x", rate_hz=25.0, n_states_range=(2, 3), states_cap=-1,
                      progress=lambda s: None)
    with pytest.raises(ValueError, match="hmm_sequences"):
        learn_pouring(data, tmp_path / "x", rate_hz=25.0, n_states_range=(2, 3), hmm_sequences="days",
                      progress=lambda s: None)


def test_rest_state_slope_shows_a_shrinking_ridge():
    """A PHMM whose rest state's load is θ itself (two collinear θ components, as Fz and Tx):
    a large ridge flattens the map (slope < 1), the learner's PHMM_RIDGE keeps it within 2 %."""
    from lfd_nodes.jobs.learn_pouring import PHMM_RIDGE, rest_state_slope

    rng = np.random.default_rng(3)
    tx = np.array([-0.69, -0.62, -0.55, -0.48])
    thetas = np.c_[tx / 0.0703 + rng.normal(0, 0.002, 4), tx]       # [Fz, Tx], nearly collinear
    seqs, lengths = [], []
    for t in tx:       # rest at the start load, then the load rises by 0.07 (the drink)
        rest = t + rng.normal(0, 0.003, 30)
        end = t + 0.07 + rng.normal(0, 0.003, 30)
        seqs.append(np.c_[np.r_[rest, end], np.r_[np.zeros(30), np.ones(30)] + rng.normal(0, 0.05, 60)])
        lengths.append(60)
    X = np.vstack(seqs)
    mean, scale = X.mean(0), X.std(0)
    z = (X - mean) / scale
    slopes = {}
    for ridge in (0.5, PHMM_RIDGE):
        phmm = ParametricHMM(n_states=2, ridge=ridge, random_state=0).fit(z, thetas, np.array(lengths))
        slopes[ridge] = rest_state_slope(phmm, thetas, [None, 0], mean, scale)["Tx"]
    assert slopes[0.5] < 0.9, slopes
    assert abs(slopes[PHMM_RIDGE] - 1.0) < 0.02, slopes


def test_a_failed_fit_leaves_the_previous_models(execution, tmp_path, monkeypatch):
    # the HMM fits, the PHMM fails: neither file of the previous pair is touched
    import lfd_nodes.jobs.learn_pouring as lp
    from lfd_nodes.learning.errors import LearningError

    data = _two_train_bags(execution, tmp_path)
    out = tmp_path / "models"
    out.mkdir()
    (out / "hmm.npz").write_bytes(b"previous hmm")
    (out / "phmm.npz").write_bytes(b"previous phmm")

    def fail(self, *a, **kw):
        raise LearningError("the PHMM's EM failed (test)")

    monkeypatch.setattr(lp.ParametricHMM, "fit", fail)
    with pytest.raises(LearningError, match="test"):
        learn_pouring(data, out, rate_hz=25.0, n_states_range=(2, 3), progress=lambda s: None)
    assert (out / "hmm.npz").read_bytes() == b"previous hmm" and (out / "phmm.npz").read_bytes() == b"previous phmm"
