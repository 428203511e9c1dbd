"""A node stopped by SIGINT or SIGTERM at any moment of its life exits cleanly.

A suite run once saw the ``haptic`` node answer neither SIGINT nor SIGTERM at
stop (killed, empty log). These tests send the signal at seeded random
moments of start-up (imports, ``rclpy.init``, node construction, the first
waits) and while it runs, and require an exit within a bound with a code a
launch accepts, never a hang: 0, or death by the signal itself (-2 or -15) when it
came before the node's own handling existed. SIGINT: -2 only in the interpreter's
first moments, before ``lfd_nodes.nodes`` is imported (from then on a SIGINT while
importing exits 0); SIGTERM: -15 until ``rclpy.init`` installs rclpy's handler, on
purpose (``lfd_nodes.nodes``, ``run_node``: a start-up stuck in C must stay
killable). A SIGINT never ends it by SIGTERM's default action, nor a SIGTERM by
SIGINT's."""
import os
import random
import signal
import subprocess
import time

import pytest

from graph_util import fresh_domain_id
from lfd_nodes.launch import NodeSpec

EXIT_BOUND_S = 15.0   # generous: the machine is shared and loaded


def _start(domain: int, log):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
    spec = NodeSpec("haptic")
    return subprocess.Popen(spec.argv("arm"), env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


def _stop_and_check(p, sig, log_path):
    os.killpg(p.pid, sig)
    try:
        rc = p.wait(timeout=EXIT_BOUND_S)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
        with open(log_path, errors="replace") as f:
            tail = f.read()[-3000:]
        pytest.fail(f"node ignored {sig.name} for {EXIT_BOUND_S} s; its log:\n{tail}")
    return rc


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_at_random_startup_moments_gives_a_clean_exit(tmp_path, sig):
    rng = random.Random(1234 + int(sig))
    domain = fresh_domain_id()
    # A start-up takes ~1-3 s here (imports, DDS participant, node); spread the
    # signals over it and a little after. The imports take only the first ~0.5 s
    # (quiet machine), which the seeded SIGINT draws (all >= 1.6 s) missed: two
    # fixed moments in them.
    delays = sorted([0.05, 0.3] + [rng.uniform(0.0, 3.5) for _ in range(6)])
    codes = []
    for i, delay in enumerate(delays):
        log_path = tmp_path / f"haptic_{i}.log"
        with open(log_path, "wb") as log:
            p = _start(domain, log)
            try:
                time.sleep(delay)      # the moment of the signal under test, not a synchronisation
            finally:
                rc = _stop_and_check(p, sig, log_path)
        codes.append((round(delay, 2), rc))
        text = log_path.read_text(errors="replace")
        assert rc in (0, -sig), f"{sig.name} after {delay:.2f} s: exit {rc}; log:\n{text[-3000:]}"
        if rc == 0:
            assert "Traceback" not in text, f"{sig.name} after {delay:.2f} s: exit 0 with a traceback:\n{text}"
    # And once the node is surely running (its publisher is in the graph): exit 0.
    from test_replay_util import RawListener

    os.environ["ROS_DOMAIN_ID"] = str(domain)
    listener = RawListener({"/robot/joint_command": "sensor_msgs/msg/JointState"})
    try:
        log_path = tmp_path / "haptic_running.log"
        with open(log_path, "wb") as log:
            p = _start(domain, log)
            try:
                assert listener.spin_until(lambda: listener.publishers("/robot/joint_command") > 0, 60)
            finally:
                rc = _stop_and_check(p, sig, log_path)
    finally:
        listener.close()
    text = log_path.read_text(errors="replace")
    assert rc == 0 and "Traceback" not in text, (rc, codes, text[-3000:])
