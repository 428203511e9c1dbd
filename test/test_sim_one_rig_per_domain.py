"""One rig per ROS_DOMAIN_ID (DESIGN.md §2): a second sim in a running rig's domain refuses to
start and names the rig it met (or, when discovery was slower than its start, names it during
its episode and marks the episode non-deterministic); the running sim logs the intruder and
marks its episode non-deterministic. Both real processes over Fast DDS; the second one is namespaced, because
namespaces do not separate /clock.

Found the hard way: two jobs started in domains 81 and 82 (the first job's trial graphs took 82
too) both hung, every lockstep tick waiting 30 s for commands that the other rig's joint_states
had made the controllers reject."""
import time

from graph_util import fresh_domain_id
from lfd_nodes.nodes.sim import UNNAMED
from lfd_nodes.launch import Graph, NodeSpec


def _wait_for_text(path, text, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return True
        time.sleep(0.1)
    return False


def test_a_second_rig_in_one_domain_is_refused_and_both_name_it(tmp_path):
    domain = fresh_domain_id()
    running = dict(pacing="realtime", episodes=1, episode_duration_s=60.0)
    with Graph("arm", domain_id=domain, log_dir=tmp_path / "a") as a, \
            Graph("arm", domain_id=domain, log_dir=tmp_path / "b") as b:
        a.start(NodeSpec("sim", params=running))
        log_a = tmp_path / "a" / "sim.log"
        assert _wait_for_text(log_a, "episode 0 start", 30), log_a.read_text(errors="replace")
        b.start(NodeSpec("sim", namespace="/other", params=dict(running, start_timeout_s=4.0,
                                                                 episode_duration_s=3.0)))
        rc = b.wait("sim", timeout=40)
        log_b = (tmp_path / "b" / "sim.log").read_text(errors="replace")
        if rc != 0:
            # the usual case: it discovered the running rig before its first tick and refused
            assert f"the other rig in ROS_DOMAIN_ID {domain} to leave (/sim publishes /clock too" in log_b, log_b
            assert "episode 0 start" not in log_b, log_b
        else:
            # discovery was slower than its start (seen once in a suite run under load): the
            # run-time check names the other rig and the episode is marked non-deterministic
            # (discovery may know the endpoint before the node's name: CI saw it once)
            assert any(f"episode 0: another rig in ROS_DOMAIN_ID {domain} ({who} publishes /clock too)" in log_b
                       for who in ("/sim", UNNAMED)), log_b
            assert "NON-DETERMINISTIC" in log_b, log_b
        assert (_wait_for_text(log_a, f"another rig in ROS_DOMAIN_ID {domain} (/other/sim publishes /clock too)", 10)
                or f"another rig in ROS_DOMAIN_ID {domain} ({UNNAMED} publishes /clock too)" in log_a.read_text(
                    errors="replace")), log_a.read_text(errors="replace")
        assert a.alive("sim"), "the running rig must keep running"
