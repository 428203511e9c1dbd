"""Topic-level test of the learner node: a real process, its Trigger service and latched notice."""
import hashlib
import json
import os
import time

import pytest

from graph_util import fresh_domain_id
from lfd_nodes.launch import Graph, NodeSpec
from lfd_nodes.learning.model_io import load_model
from test_learn import write_phase_dataset


def _spin_until(rclpy, node, done, timeout_s, what):
    end = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > end:
            pytest.fail(f"timed out after {timeout_s} s waiting for {what}")
        rclpy.spin_once(node, timeout_sec=0.05)


def test_trigger_learns_publishes_a_latched_notice_and_survives_a_failure(tmp_path):
    import rclpy
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from lfd_nodes.nodes import qos
    from lfd_nodes.nodes.learner import MODEL_TOPIC

    dataset = write_phase_dataset(tmp_path / "run0", n_demos=4, seed=1)
    (tmp_path / "empty").mkdir()
    model_path = tmp_path / "models" / "ball_in_box" / "run0.npz"
    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    # velocity outputs, raw (output_cutoff_hz 0): the synthetic commands are piecewise constant velocities
    common = {"rig": "ball_in_box", "states": "3:5", "k": 2, "sensitivity": False, "output_cutoff_hz": 0.0,
              "output_kind": "velocity"}
    with Graph(None, log_dir=tmp_path / "logs") as graph:
        graph.start(NodeSpec("learner", params=dict(common, dataset=str(dataset), out=str(model_path))))
        graph.start(NodeSpec("learner", name="learner_bad", params=dict(common, dataset=str(tmp_path / "empty"))))
        rclpy.init(args=[])
        node = rclpy.create_node("test_learner_client")
        try:
            good = node.create_client(Trigger, "/learner/learn")
            bad = node.create_client(Trigger, "/learner_bad/learn")
            for client in (good, bad):
                _spin_until(rclpy, node, client.service_is_ready, 30, f"service {client.srv_name}")

            # A failing dataset: success=false with the reason, and the node stays up.
            for _ in range(2):
                future = bad.call_async(Trigger.Request())
                _spin_until(rclpy, node, future.done, 30, "the failing learn call")
                assert not future.result().success
                assert "no *.mcap bags" in future.result().message
            graph.check_running()
            assert graph.alive("learner_bad")

            future = good.call_async(Trigger.Request())
            _spin_until(rclpy, node, future.done, 50, "the learn call")
            result = future.result()
            assert result.success, result.message
            assert str(model_path) in result.message

            # Subscribe only now: the notice is latched, so a late joiner still gets it.
            notices = []
            node.create_subscription(String, "/" + MODEL_TOPIC, lambda m: notices.append(json.loads(m.data)), qos.LATCHED)
            _spin_until(rclpy, node, lambda: notices, 20, f"the latched notice on {MODEL_TOPIC}")
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
        assert graph.alive("learner")
        log = (tmp_path / "logs" / "learner.log").read_text()
    notice = notices[0]
    assert notice["model"] == str(model_path) and notice["n_states"] == 4
    assert notice["sha256"] == hashlib.sha256(model_path.read_bytes()).hexdigest()
    assert notice["selected"][1] == "Ty" and notice["selected"][0] in ("Tx", "Fy")
    assert isinstance(notice["stamp_ns"], int) and notice["learning_rate_hz"] == 50.0
    model = load_model(model_path)
    assert model.means_.shape == (4, 8) and model.header_extra_["features"]["selected"] == notice["selected"]
    # Progress reached the node's log: one line per number of states.
    assert sum(f"{k} states: log-likelihood" in log for k in (3, 4, 5)) == 3, log


def test_parameters_choose_the_output_kind_and_refuse_an_unknown_one():
    from lfd_nodes.nodes.learner import validate_params

    raw = {"rig": "ball_in_box", "dataset": "d", "out": "", "rate_hz": 50, "states": "2:10",
           "selection": "mifs_u", "k": 3, "phi": 0.4, "seed": 0, "split": "train", "inputs": "a",
           "outputs": "b", "sensitivity": False}
    assert validate_params(raw).output_kind == "pose" and validate_params(raw).pose_lead_s == 0.4
    p = validate_params(dict(raw, output_kind="velocity", pose_lead_s=0.2))
    assert (p.output_kind, p.pose_lead_s) == ("velocity", 0.2)
    with pytest.raises(ValueError, match="output_kind 'speed'"):
        validate_params(dict(raw, output_kind="speed"))
    with pytest.raises(ValueError, match="pose_lead_s"):
        validate_params(dict(raw, pose_lead_s="soon"))


def test_parameter_states_cap_extends_or_keeps_the_range():
    from lfd_nodes.jobs.learn import DEFAULT_STATES_CAP
    from lfd_nodes.nodes.learner import validate_params

    raw = {"rig": "ball_in_box", "dataset": "d", "out": "", "rate_hz": 50, "states": "2:10",
           "selection": "mifs_u", "k": 3, "phi": 0.4, "seed": 0, "split": "train", "inputs": "a",
           "outputs": "b", "sensitivity": False}
    assert validate_params(raw).states_cap == DEFAULT_STATES_CAP
    assert validate_params(dict(raw, states_cap=0)).states_cap is None
    assert validate_params(dict(raw, states_cap=14)).states_cap == 14
    for bad in (-1, "20", True):
        with pytest.raises(ValueError, match="states_cap"):
            validate_params(dict(raw, states_cap=bad))
