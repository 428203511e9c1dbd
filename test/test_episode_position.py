"""An episode is a function of its seed, initial condition and extras, not of its place in the run.

The same demonstration recorded as the second episode of a run and alone (``first_index=1``, so
the same seed) must carry the same values, tick for tick, on every stream the people and the sim
produce; only the stamps differ (the second starts later in sim time). Until session 18 the
partner and the haptic operator were given absolute sim time: a timer ``t - since`` then rounded
differently at 1 s than at 78 s, and a chaotic trial's outcome depended on the trials before it
(a table-assembly verdict changed when the job's episode timing changed).

Real processes over Fast DDS in lockstep (``lfd_nodes.jobs.record.record``).
"""
import os

import numpy as np
import pytest

from graph_util import fresh_domain_id
from lfd_nodes.bag.reader import open_bag, read_joint_states, read_wrench

DURATION_S = 2.0
N_TICKS = 2000
IC = {"ball_in_box": [None, None], "table_assembly": [{"leg": 1}, {"leg": 2}]}
STREAMS = {"ball_in_box": ["ft_sensor/compensated"],
           "table_assembly": ["partner/wrench", "teacher/wrench", "ft_sensor/compensated"]}
JOINT_STREAMS = {"ball_in_box": ["joint_states", "robot/joint_command"], "table_assembly": ["joint_states"]}


def _record(rig, out, ics, first_index):
    from lfd_nodes.jobs.record import record

    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    extra_sim, extra_teacher = {"first_index": first_index}, {}
    if rig == "table_assembly":
        from lfd_nodes.jobs.table_assembly import _wait_topics, ensure_calibration

        extra_sim["wait_for_topics"] = _wait_topics(controller=False)
        extra_teacher["role"] = "demonstration"
    else:
        from lfd_nodes.jobs.ball_in_box import ensure_calibration
    ensure_calibration()
    kw = {"initial_conditions": ics} if any(ic is not None for ic in ics) else {}
    s = record(rig, out, episodes=len(ics), seed=11, pacing="lockstep", duration_s=DURATION_S,
               splits=["train"] * len(ics), extra_sim=extra_sim, extra_teacher=extra_teacher, **kw)
    assert not s["problems"] and s["losses"] == 0, s
    return s


def _topic(bag, suffix):
    return next(t for t in bag.topics if t.endswith(suffix))


@pytest.mark.parametrize("rig", ["ball_in_box", "table_assembly"])
def test_an_episode_does_not_depend_on_the_episodes_before_it(tmp_path, rig, ball_in_box_calibration,
                                                            table_assembly_calibration):
    _record(rig, tmp_path / "run", IC[rig], 0)
    _record(rig, tmp_path / "alone", IC[rig][1:], 1)
    a, b = open_bag(tmp_path / "run" / "demo_001.mcap"), open_bag(tmp_path / "alone" / "demo_001.mcap")
    first = open_bag(tmp_path / "run" / "demo_000.mcap")
    for stream in STREAMS[rig]:   # the first episode is whole too (the filter finishes it)
        assert len(read_wrench(first, _topic(first, stream))[0]) == N_TICKS, stream
    for stream in STREAMS[rig]:
        ta, wa, fa = read_wrench(a, _topic(a, stream))
        tb, wb, fb = read_wrench(b, _topic(b, stream))
        assert len(wa) == len(wb) == N_TICKS, (stream, len(wa), len(wb))
        assert ta[0] > tb[0]                      # the second episode of a run starts later
        assert np.array_equal(ta - ta[0], tb - tb[0])
        diff = np.abs(wa - wb).max(axis=1)
        assert not diff.any(), (f"{stream}: episode 1 differs from the same episode recorded alone "
                                f"from tick {int(np.argmax(diff > 0))} on (max {diff.max():.3g})")
        assert list(fa) == list(fb)
    for stream in JOINT_STREAMS[rig]:
        _, _, qa, va, _ = read_joint_states(a, _topic(a, stream))
        _, _, qb, vb, _ = read_joint_states(b, _topic(b, stream))
        assert len(qa) == len(qb) == N_TICKS, (stream, len(qa), len(qb))
        assert np.array_equal(qa, qb, equal_nan=True) and np.array_equal(va, vb, equal_nan=True), \
            f"{stream} differs from the episode alone"


def test_a_trial_does_not_depend_on_the_trials_before_it(tmp_path, table_assembly_calibration):
    """The same, for a reproduction trial: the impedance controller with a model that uses the
    leg's mocap frame (30 Hz). Until session 18 the mocap publisher was made at the first frame,
    so in a run's first trial the controller got that frame a few ticks late (the trial alone
    differed from the same trial run second, from tick 33 on)."""
    from table_synthetic import dataset

    from lfd_nodes.jobs.learn_table import fit_impedance_model
    from lfd_nodes.jobs.table_assembly import run_reproduction
    from lfd_nodes.learning.model_io import save_model

    data, _, _ = dataset(n_demos=4, seed=1, n_compliant=60, n_stiff=60)
    model, _ = fit_impedance_model(data, selected=[3, 4], frames=("robot", "leg"), n_init=1)
    path = save_model(tmp_path / "model.npz", model)
    ics, extras = [{"leg": 1}, {"leg": 2}], [{"scenario": "assemble"}, {"scenario": "assemble"}]
    # leg_gate 1.0 (off): this synthetic model's leg frames are far from the rig's legs, and the
    # gate would zero every command (an empty check).
    for name, first in (("run", 0), ("alone", 1)):
        os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
        s = run_reproduction(tmp_path / name, path, ics[first:], extras[first:], seed=5,
                             cap_s=DURATION_S, first_index=first, leg_gate=1.0)
        assert not s["problems"] and s["losses"] == 0, s
    a, b = open_bag(tmp_path / "run" / "trial_001.mcap"), open_bag(tmp_path / "alone" / "trial_001.mcap")
    for stream in ("robot/wrench_command", "partner/wrench", "ft_sensor/compensated"):
        _, wa, _ = read_wrench(a, _topic(a, stream))
        _, wb, _ = read_wrench(b, _topic(b, stream))
        assert len(wa) == len(wb) == N_TICKS, (stream, len(wa), len(wb))
        diff = np.abs(wa - wb).max(axis=1)
        assert not diff.any(), (f"{stream}: trial 1 differs from the same trial alone from tick "
                                f"{int(np.argmax(diff > 0))} on (max {diff.max():.3g})")
        if stream == "robot/wrench_command":
            assert np.abs(wa).max() > 0.1, "the controller never commanded a force: the check is empty"
