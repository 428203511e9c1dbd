"""Evaluation trials through the real graph (sim -> ft_filter -> controller -> sim), one graph
with two episodes, and the outcome parsing of the bags it wrote."""
import os

from graph_util import fresh_domain_id
from lfd_nodes.eval.methods import actor_specs
from lfd_nodes.eval.trials import method_statistics, run_trials, trial_outcome
from test_gmra_policy import save_example


def test_two_trials_of_a_learned_model_in_one_graph(tmp_path, ball_in_box_calibration):
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    model = save_example(tmp_path / "model.npz")
    out = tmp_path / "trials"
    ics = [{"position": 3}, {"ball_uv": [0.0, 0.0]}]
    s = run_trials(out, actor_specs("hmm_bic", model), ics, seed=900, cap_s=0.5, log_dir=tmp_path / "logs")
    assert s["demos"] == 2 and s["losses"] == 0 and not s["problems"]
    outs = [trial_outcome(out / f"trial_{i:03d}.mcap", start=label) for i, label in enumerate(["p3", "r00"])]
    assert [o.seed for o in outs] == [900, 901]
    assert [o.index for o in outs] == [0, 1]
    for o in outs:
        # half a simulated second is far too short to get the ball out: timeout at the cap
        assert not o.success and o.time_s is None and abs(o.duration_s - 0.5) < 1e-6
        assert o.deterministic and o.ball_uv_end is not None and o.zone
        assert abs(o.ball_uv_end[0]) < 0.1 and abs(o.ball_uv_end[1]) < 0.07  # still on the floor
    st = method_statistics(outs)
    assert st["trained"]["trials"] == 1 and st["random"]["trials"] == 1 and st["all"]["successes"] == 0
