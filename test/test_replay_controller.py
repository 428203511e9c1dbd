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
import time

import numpy as np
import pytest

from graph_util import fresh_domain_id
from lfd_nodes.bag.reader import open_bag, read_wrench
from lfd_nodes.control.gmra_policy import PolicySpec
from lfd_nodes.launch import Graph, NodeSpec
from lfd_nodes.learning.gmm import GaussianMixture
from lfd_nodes.learning.hmm import GaussianHMM
from test_gmra_policy import save_example
from test_replay_util import RawListener

EPISODE_S = 0.3
EPISODES = 2
TICKS = int(EPISODE_S * 1000)
COMMAND = "/robot/joint_command"
JOINT_STATE = "sensor_msgs/msg/JointState"
# The controller's parameters, live and replayed (the watchdog is armed in both).
PARAMS = {"input_frame": "ft_sensor", "watchdog_s": 0.05}
REMAPS = {"ft_sensor/compensated": "ft_sensor/raw"}
# Fz (tool weight + seeded bias, 6-7.5 N) -> joint_1 velocity, standardised around 6.8 N.
SPEC = PolicySpec(learning_rate_hz=100.0, selected_inputs=("Fz",), outputs=("joint_1",),
                  scale_mean=[6.8, 0.0], scale_std=[1.0, 1.0])


def _gmm_line():
    """One Gaussian: GMR is the line joint_1 = 0.4 + 0.2 (Fz - 6.8 N) rad/s (memoryless)."""
    gmm = GaussianMixture(n_components=1)
    gmm.weights_, gmm.means_ = np.ones(1), np.array([[0.0, 0.4]])
    gmm.covars_ = np.array([[[1.0, 0.2], [0.2, 1.0]]])
    gmm.log_likelihood_history_ = np.zeros(1)
    gmm.converged_, gmm.n_iter_, gmm.lower_bound_ = True, 1, 0.0
    return gmm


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


MODELS = {"gmm_line": _gmm_line, "hmm_two_states": _hmm_two_states}


def _controller(model, **extra):
    return NodeSpec("controller", params={"model": str(model), **PARAMS, **extra}, remaps=REMAPS)


def _record_live(tmp_path, model):
    out = tmp_path / "bags"
    with Graph("arm", domain_id=fresh_domain_id(), log_dir=tmp_path / "logs_live") as graph:
        graph.start(NodeSpec("recorder", params={
            "output_dir": str(out),
            "topics": ["joint_states", "ft_sensor/raw", "robot/joint_command", "episode"]}))
        # live: the commands must reach the sim and the recorder (controller wait_for_subscribers)
        graph.start(_controller(model, wait_for_subscribers=2))
        graph.start(NodeSpec("sim", params={
            "pacing": "lockstep", "command_delay_ticks": 2, "episodes": EPISODES, "episode_duration_s": EPISODE_S,
            "seed": 3, "wait_for_subscribers": 1, "wait_for_episode_subscribers": 2,
            "wait_for_commands": True, "on_finish": "exit"}))
        deadline = time.monotonic() + 40
        while graph.alive("sim"):
            graph.check_running()
            assert time.monotonic() < deadline, "the live closed loop did not finish"
            time.sleep(0.1)
        assert graph.wait("sim") == 0, graph._tail("sim")
        graph.stop()  # the recorder finishes its bag
    bags = sorted(out.glob("*.mcap"))
    assert [b.name for b in bags] == [f"demo_{i:03d}.mcap" for i in range(EPISODES)], bags
    return out, bags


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


@pytest.mark.parametrize("model_name", sorted(MODELS))
def test_replayed_episode_drives_a_fresh_controller_exactly_as_live(tmp_path, model_name):
    model = save_example(tmp_path / f"{model_name}.npz", model=MODELS[model_name](), spec=SPEC)
    folder, bags = _record_live(tmp_path, model)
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
            g.start(_controller(model))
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
