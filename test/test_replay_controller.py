"""Replaying into the `controller` drives it exactly as live input would (issue 8).

Live: sim (arm rig, lockstep) + controller (input remapped to ft_sensor/raw)
+ recorder record two short closed-loop episodes, one controller across both
(so the second runs after an episode reset: decimation phase, GMRa's forward
variable, the stamp check). Replay: the two bags' `episode` and
`ft_sensor/raw`, in order, with the bags' /clock, go into a FRESH controller
with the same model and parameters; its `robot/joint_command` must be the
live recorded commands, stamp for stamp and bit for bit, for every tick.
"""
import os

import numpy as np
import pytest

from arm_closed_loop import EPISODES, SPEC, TICKS, controller, record_live
from graph_util import fresh_domain_id
from lfd_nodes.bag.reader import open_bag, read_wrench
from lfd_nodes.launch import Graph, NodeSpec
from lfd_nodes.learning.hmm import GaussianHMM
from test_gmra_policy import save_example
from test_replay_util import RawListener

COMMAND = "/robot/joint_command"
JOINT_STATE = "sensor_msgs/msg/JointState"


def _hmm_two_states():
    """Two sticky states (low Fz -> slow, high Fz -> fast): GMRa's forward
    variable carries memory across model steps, so a shifted decimation phase
    or a reset at the wrong sample would show in every later command."""
    hmm = GaussianHMM(n_states=2)
    hmm.means_ = np.array([[-0.4, 0.2], [0.4, 0.6]])
    hmm.covars_ = np.array([[[0.3, 0.05], [0.05, 0.2]], [[0.3, -0.05], [-0.05, 0.2]]])
    hmm.startprob_ = np.array([0.7, 0.3])
    hmm.transmat_ = np.array([[0.97, 0.03], [0.03, 0.97]])
    hmm.log_likelihood_history_ = np.zeros(1)
    return hmm


def _recorded_commands(bags):
    return [bytes(cdr) for bag in bags for _t, _type, _lt, cdr in open_bag(bag).messages([COMMAND])]


def _decode(payloads):
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    stamps, velocities = [], []
    for p in payloads:
        m = deserialize_message(p, JointState)
        stamps.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
        velocities.append(list(m.velocity))
    return np.array(stamps, dtype=np.int64), np.array(velocities)


@pytest.mark.parametrize("model_name", ["gmm_line", "hmm_two_states"])
def test_replayed_episode_drives_a_fresh_controller_exactly_as_live(tmp_path, model_name, request):
    if model_name == "gmm_line":   # the suite's recording, shared with test_controller_node
        live_run = request.getfixturevalue("arm_closed_loop_gmm_line")
        model, folder, bags = live_run.model, live_run.folder, live_run.bags
    else:
        model = save_example(tmp_path / f"{model_name}.npz", model=_hmm_two_states(), spec=SPEC)
        folder, bags, _ = record_live(tmp_path, model)
    for bag in bags:
        meta = open_bag(bag).metadata["lfd_demo"]
        assert meta["outcome"] == "timeout", meta  # ran its full episode
    w_t = np.concatenate([read_wrench(bag, "/ft_sensor/raw")[0] for bag in bags])
    live = _recorded_commands(bags)
    live_t, live_v = _decode(live)
    assert len(w_t) == EPISODES * TICKS
    # The live controller answered every tick with its stamp (and nothing else: no watchdog).
    assert np.array_equal(live_t, w_t), (len(live_t), len(w_t))
    assert np.ptp(live_v[10:, 0]) > 0.01, "the commands vary with the wrench (not a constant)"

    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    listener = RawListener({COMMAND: JOINT_STATE})
    try:
        with Graph("arm", log_dir=tmp_path / "logs_replay") as g:
            g.start(controller(model))
            assert listener.spin_until(lambda: listener.publishers(COMMAND) > 0, 20), "no controller"
            g.start(NodeSpec("replay", params={"bag": str(folder), "topics": "episode,ft_sensor/raw",
                                               "wait_for_subscribers": 1, "rate": 0.25}))
            got = listener.got[COMMAND]
            listener.spin_until(lambda: len(got) >= len(live), 30, alive=lambda: g.alive("replay"))
            assert g.wait("replay", timeout=15) == 0, g._tail("replay")
            listener.spin_until(lambda: False, 0.3)  # an extra (watchdog) command would arrive now
            g.check_running()
    finally:
        listener.close()
    rep_t, rep_v = _decode(got)
    print(f"{model_name}: {len(live)} live commands, {len(got)} replayed, "
          f"{int(np.sum(np.any(rep_v != live_v, axis=1))) if len(got) == len(live) else '?'} differ")
    assert len(got) == len(live), f"{len(got)} replayed commands, {len(live)} live"
    assert np.array_equal(rep_t, live_t), "replayed command stamps differ from the live ones"
    differ = np.flatnonzero(np.any(rep_v.view(np.int64) != live_v.view(np.int64), axis=1))
    assert differ.size == 0, (f"{differ.size} ticks differ, first at tick {differ[0]}: "
                              f"live {live_v[differ[0]]}, replayed {rep_v[differ[0]]}")
    assert got == live, "replayed commands are not byte-identical to the live ones"
    second = live_v[TICKS:TICKS + 9]
    assert np.all(second == 0), "the second episode started from a reset policy (zero until a period is complete)"
