"""A pouring reproduction trial through the real graph (sim -> ft_filter -> controller
in mode gmra_position -> sim, lockstep): q(t+1) position targets from [wrench, q(t)],
the start hold, the held joints, the trial bag and its outcome."""
import math
import os

import numpy as np

from graph_util import fresh_domain_id
from lfd_nodes.bag.reader import read_joint_states
from lfd_nodes.eval.pouring import state_entries, trial_outcome
from lfd_nodes.jobs.evaluate_pouring import run_pouring_trials
from lfd_nodes.learning.hmm import GaussianHMM
from lfd_nodes.learning.model_io import save_model

STEP = math.radians(0.8)   # rad per 40 ms learning step: 20 deg/s


def creeping_model(path):
    """One state whose GMR is q6(t+1) = q6(t) + STEP, whatever the wrench (raw units =
    model units: scale 1)."""
    m = GaussianHMM(n_states=1)
    m.startprob_, m.transmat_ = np.ones(1), np.ones((1, 1))
    m.means_ = np.array([[0.0, -8.0, 0.0, 0.0, STEP]])
    cov = np.eye(5)
    cov[3, 3] = cov[4, 4] = cov[3, 4] = cov[4, 3] = 1.0
    cov[4, 4] += 1e-6
    m.covars_ = cov[None]
    cols = ["Ty", "Fz", "Fx", "joint_6/position", "joint_6/position_next"]
    header = {"learning_rate_hz": 25.0, "decimation": "mean", "start": {"hold_s": 0.2},
              "features": {"selected": ["Ty", "Fz", "Fx"], "joints": ["joint_6"],
                           "outputs": ["joint_6/position_next"], "columns": cols},
              "scaling": {"columns": cols, "mean": [0.0] * 5, "scale": [1.0] * 5},
              "limits": {"max_step": [0.05], "q_range": [[-3.0], [3.0]]}}
    return save_model(path, m, header_extra=header)


def test_one_position_controlled_trial_tilts_the_bottle_after_the_hold(tmp_path, pouring_calibration):
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    model = creeping_model(tmp_path / "hmm.npz")
    out = tmp_path / "trials"
    plan = {"bottle": "1l", "initial_conditions": [{"fill_ml": 900.0}], "seed": 4100, "cap_s": 0.6}
    s = run_pouring_trials(out, model, plan, log_dir=tmp_path / "logs")
    assert s["demos"] == 1 and s["losses"] == 0 and not s["problems"]
    bag = out / "trial_000.mcap"
    cs, names, pos, vel, _ = read_joint_states(bag, "/robot/joint_command")
    t = (cs - cs[0]) * 1e-9
    held = t < 0.19
    assert np.all(np.isnan(pos[held])) and np.all(vel[held] == 0.0)        # the start hold: zero velocity
    moving = t > 0.25
    assert np.all(np.isfinite(pos[moving])) and np.all(np.isnan(vel[moving]))   # position targets
    js, jn, q, _, _ = read_joint_states(bag, "/joint_states")
    turned = math.degrees(q[-1, list(jn).index("joint_6")] - q[0, list(jn).index("joint_6")])
    # 0.4 s of model at 0.8 deg per 40 ms ~ 8 deg (less the servo lag), never more
    assert 3.0 < turned < 9.0, turned
    others = [i for i, n in enumerate(names) if n != "joint_6"]
    held_others = pos[moving][:, others]
    np.testing.assert_allclose(held_others, np.broadcast_to(held_others[0], held_others.shape))   # held
    o = trial_outcome(bag)
    assert o["fill_ml"] == 900.0 and o["poured_ml"] == 0.0 and o["deterministic"]
    assert abs(o["max_tilt_deg"] - turned) < 1.0
    # the forward variable replayed on the bag: one state, likeliest from the first model step on
    e = state_entries(model, bag)
    assert e == {"entries": [{"state": 1, "t_s": e["entries"][0]["t_s"], "poured_ml": 0.0}], "changes": 0}
    assert 0.19 < e["entries"][0]["t_s"] < 0.3      # the first step after the 0.2 s hold
