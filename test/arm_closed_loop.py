"""One live closed loop of the arm rig, recorded for the tests that read it.

sim (arm, lockstep, ``command_delay_ticks`` 2, seed 3) + controller (its input remapped to
``ft_sensor/raw``, the watchdog armed) + recorder: two short episodes, one controller across both
(the second runs after an episode reset). ``test_controller_node`` checks the commands and the
arm's motion on it, ``test_replay_controller`` replays it into a fresh controller; the
``arm_closed_loop_gmm_line`` fixture (conftest) records it once for the suite with the one-
Gaussian model below, and a test with another model calls :func:`record_live` itself.
"""
import time

import numpy as np

from graph_util import fresh_domain_id
from lfd_nodes.control.gmra_policy import PolicySpec
from lfd_nodes.launch import Graph, NodeSpec
from lfd_nodes.learning.gmm import GaussianMixture

EPISODE_S = 0.3
EPISODES = 2
TICKS = int(EPISODE_S * 1000)
DELAY_TICKS = 2
# The controller's parameters, live and replayed (the watchdog is armed in both).
PARAMS = {"input_frame": "ft_sensor", "watchdog_s": 0.05}
REMAPS = {"ft_sensor/compensated": "ft_sensor/raw"}
# Fz (tool weight + seeded bias, 6-7.5 N) -> joint_1 velocity, standardised around 6.8 N.
SPEC = PolicySpec(learning_rate_hz=100.0, selected_inputs=("Fz",), outputs=("joint_1",),
                  scale_mean=[6.8, 0.0], scale_std=[1.0, 1.0])


def gmm_line():
    """One Gaussian: GMR is the line joint_1 = 0.4 + 0.2 (Fz - 6.8 N) rad/s (memoryless)."""
    gmm = GaussianMixture(n_components=1)
    gmm.weights_, gmm.means_ = np.ones(1), np.array([[0.0, 0.4]])
    gmm.covars_ = np.array([[[1.0, 0.2], [0.2, 1.0]]])
    gmm.log_likelihood_history_ = np.zeros(1)
    gmm.converged_, gmm.n_iter_, gmm.lower_bound_ = True, 1, 0.0
    return gmm


def controller(model, **extra):
    return NodeSpec("controller", params={"model": str(model), **PARAMS, **extra}, remaps=REMAPS)


def record_live(folder, model):
    """Record the closed loop with ``model`` into ``folder/bags`` (logs in ``folder/logs_live``);
    returns the bags' folder, the bags, and the sim's log text."""
    out, logs = folder / "bags", folder / "logs_live"
    with Graph("arm", domain_id=fresh_domain_id(), log_dir=logs) as graph:
        graph.start(NodeSpec("recorder", params={
            "output_dir": str(out),
            "topics": ["joint_states", "ft_sensor/raw", "robot/joint_command", "episode"]}))
        # wait_for_subscribers 2: its commands reach the sim AND the recorder (under load the
        # recorder once matched the controller late and the bag had no robot/joint_command)
        graph.start(controller(model, wait_for_subscribers=2))
        graph.start(NodeSpec("sim", params={
            "pacing": "lockstep", "command_delay_ticks": DELAY_TICKS, "episodes": EPISODES,
            "episode_duration_s": EPISODE_S, "seed": 3, "wait_for_subscribers": 1,
            "wait_for_episode_subscribers": 2, "wait_for_commands": True, "on_finish": "exit"}))
        deadline = time.monotonic() + 40
        while graph.alive("sim"):   # a bounded poll for the end of the run, not a synchronisation
            graph.check_running()
            assert time.monotonic() < deadline, "the live closed loop did not finish"
            time.sleep(0.1)
        assert graph.wait("sim") == 0, graph._tail("sim")
        graph.stop()  # the recorder finishes its bag
    bags = sorted(out.glob("*.mcap"))
    assert [b.name for b in bags] == [f"demo_{i:03d}.mcap" for i in range(EPISODES)], bags
    return out, bags, (logs / "sim.log").read_text()
