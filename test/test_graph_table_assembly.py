"""Topic-level tests of the table-assembly people and the impedance controller through the real graph.

1. A demonstration recorded by ``record`` (sim, ft_filter, partner with both people, recorder):
   every tick has a partner and a teacher wrench with the tick's stamp and a valid frame, the arm
   is in gravity compensation (no wrench command), person 1 moves the table, lockstep is
   deterministic.
2. A reproduction (person 1 alone, the controller in impedance mode with a model fitted to
   synthetic data): a robot/wrench_command per tick, stamped like it, bounded, no teacher wrench.
"""
import json
import os

import numpy as np

from graph_util import fresh_domain_id
from lfd_nodes.bag.reader import open_bag, read_joint_states, read_wrench
from lfd_nodes.sim import lwr_kinematics as kin

DURATION_S = 2.0


def _counts(path):
    bag = open_bag(path)
    return bag, {t.lstrip("/"): info.count for t, info in bag.topics.items()}


def test_demonstration_through_the_graph(tmp_path, table_assembly_calibration):
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    from lfd_nodes.jobs.record import record
    from lfd_nodes.jobs.table_assembly import _wait_topics, ensure_calibration

    ensure_calibration()

    s = record("table_assembly", tmp_path / "demos", episodes=1, seed=3, pacing="lockstep",
               duration_s=DURATION_S, initial_conditions=[{"leg": 2}], splits=["train"],
               extra_sim={"wait_for_topics": _wait_topics(controller=False)},
               extra_teacher={"role": "demonstration"})
    assert not s["problems"] and s["losses"] == 0, s
    bag, counts = _counts(tmp_path / "demos" / "demo_000.mcap")
    n = int(round(DURATION_S / 0.001))
    assert counts["joint_states"] == n
    assert counts["partner/wrench"] == n and counts["teacher/wrench"] == n, counts
    assert counts.get("robot/wrench_command", 0) == 0
    assert abs(counts["mocap/leg"] - 30 * DURATION_S) <= 1
    ts, w, frames = read_wrench(bag, next(t for t in bag.topics if t.endswith("partner/wrench")))
    js_t, _, q, _, _ = read_joint_states(bag, next(t for t in bag.topics if t.endswith("joint_states")))
    assert np.array_equal(ts, js_t)                       # answered with the tick's stamp
    assert set(frames) <= {"table", "leg"} and "table" in set(frames)
    tt, tw, tframes = read_wrench(bag, next(t for t in bag.topics if t.endswith("teacher/wrench")))
    assert set(tframes) == {"flange_base_aligned"} and np.abs(tw).max() > 0.05
    moved = np.linalg.norm(kin.fk(q[-1], "table")[0] - kin.fk(q[0], "table")[0])
    assert moved > 0.005, moved                           # person 1 pushed the table somewhere
    meta = json.loads(bag.metadata["lfd_demo"]["losses"])
    assert meta.get("deterministic", False)


def test_reproduction_with_the_impedance_controller(tmp_path, table_assembly_calibration):
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    import sys

    sys.path.insert(0, os.path.dirname(__file__))
    from table_synthetic import dataset

    from lfd_nodes.jobs.learn_table import fit_impedance_model
    from lfd_nodes.jobs.table_assembly import run_reproduction
    from lfd_nodes.learning.model_io import save_model

    data, _, _ = dataset(n_demos=4, seed=1, n_compliant=60, n_stiff=60)
    model, _ = fit_impedance_model(data, selected=[3, 4], frames=("robot", "leg"), n_init=1)
    path = save_model(tmp_path / "model.npz", model)
    # the leg-frame gate off: this synthetic model's leg frames lie far from the rig's legs, and with
    # the gate its influence was removed on every tick (F_d = 0 throughout, measured)
    s = run_reproduction(tmp_path / "trials", path, [{"leg": 1}], [{"scenario": "assemble"}],
                         seed=5, cap_s=DURATION_S, leg_gate=1.0)
    assert not s["problems"] and s["losses"] == 0, s
    bag, counts = _counts(tmp_path / "trials" / "trial_000.mcap")
    n = int(round(DURATION_S / 0.001))
    assert counts["robot/wrench_command"] == n and counts["partner/wrench"] == n, counts
    assert "teacher/wrench" not in counts
    tc, wc, frames = read_wrench(bag, next(t for t in bag.topics if t.endswith("robot/wrench_command")))
    js_t, *_ = read_joint_states(bag, next(t for t in bag.topics if t.endswith("joint_states")))
    assert np.array_equal(tc, js_t) and set(frames) == {"ft_sensor_base_aligned"}
    assert np.all(np.isfinite(wc)) and np.all(wc[:, 3:] == 0)
    assert np.linalg.norm(wc[:, :3], axis=1).max() <= 60.0 + 1e-9
    assert json.loads(bag.metadata["lfd_demo"]["losses"]).get("deterministic", False)
    # the controller commanded what the model says: the policy replayed offline over the bag's own
    # inputs gives the recorded commands, and they are not all zero (a controller that sent F_d = 0
    # throughout passed every check above)
    from lfd_nodes.control.impedance_policy import PolicyLimits
    from lfd_nodes.eval.table_assembly import read_trial, replay_trial

    replay = replay_trial(read_trial(tmp_path / "trials" / "trial_000.mcap"), model, PolicyLimits(leg_gate=1.0))
    assert replay["command_mismatch_n"] < 1e-6, replay["command_mismatch_n"]
    assert np.abs(wc[:, :3]).max() > 1.0, np.abs(wc[:, :3]).max()
