"""Rigs in different ROS_DOMAIN_IDs do not hear each other (issue 9,
docs/multihost.md), on one host and across namespaced hosts.

A publisher in domain X sends on ``iso``; one listener process holds two
participants created at the same moment, one in X (the control) and one in
Y. The listener runs until the control has received messages, and then for
``WINDOW_S`` more: the control proves that discovery and delivery worked
within the window, so Y's zero means isolation, not a slow start.

This file is also the probe: ``python test_isolation.py pub|listen ...``.
"""
import json
import os
import subprocess
import sys
import time

import pytest

from graph_util import fresh_domain_pair, range_end_domains
from lfd_nodes.netns import NETWORK_ONLY_ENV, TestNetwork

WINDOW_S = 0.5
TOPIC = "iso"
PY = sys.executable


def _participant(domain: int, name: str):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx, domain_id=domain)
    node = Node(name, context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    return node, ex


def probe_publish(domain: int, seconds: float) -> None:
    from std_msgs.msg import String

    node, ex = _participant(domain, "iso_pub")
    pub = node.create_publisher(String, TOPIC, 10)
    end, i = time.monotonic() + seconds, 0
    while time.monotonic() < end:
        pub.publish(String(data=f"domain {domain} message {i}"))
        i += 1
        ex.spin_once(timeout_sec=0.01)
    print(json.dumps({"sent": i}), flush=True)


def probe_listen(control_domain: int, other_domain: int, timeout_s: float = 20.0) -> None:
    from std_msgs.msg import String

    got = {"control": [], "other": []}
    parts = {}
    for role, domain in (("control", control_domain), ("other", other_domain)):
        node, ex = _participant(domain, f"iso_listen_{role}")
        node.create_subscription(String, TOPIC, lambda m, r=role: got[r].append(m.data), 10)
        parts[role] = (node, ex)
    t0, t_first = time.monotonic(), None
    while time.monotonic() - t0 < timeout_s:
        for _node, ex in parts.values():
            ex.spin_once(timeout_sec=0.005)
        if t_first is None and got["control"]:
            t_first = time.monotonic()
        if t_first is not None and time.monotonic() - t_first > WINDOW_S:
            break
    print(json.dumps({
        "control": len(got["control"]), "other": len(got["other"]), "other_samples": got["other"][:3],
        "control_publishers": parts["control"][0].count_publishers(TOPIC),
        "other_publishers": parts["other"][0].count_publishers(TOPIC),
        "listened_s": round(time.monotonic() - t0, 3)}), flush=True)


def _run_pair(pub_host, listen_host, x: int, y: int, env: dict) -> dict:
    me = os.path.abspath(__file__)
    pub = subprocess.Popen(pub_host.exec_prefix() + [PY, me, "pub", str(x), "25"], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lis = listen_host.run([PY, me, "listen", str(x), str(y)], env=env, capture_output=True,
                              text=True, timeout=40)
    finally:
        pub.kill()
        pub.wait()
    assert lis.returncode == 0, lis.stderr[-2000:]
    return json.loads(lis.stdout.strip().splitlines()[-1])


def _env(extra: dict) -> dict:
    env = dict(os.environ, RMW_IMPLEMENTATION="rmw_fastrtps_cpp", **extra)
    for var in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY"):
        env.pop(var, None)
    return env


def _check(r: dict, x: int, y: int) -> None:
    assert r["control"] > 0 and r["control_publishers"] == 1, f"control pair in domain {x} never matched: {r}"
    assert r["other"] == 0, f"domain {y} heard domain {x}: {r}"
    assert r["other_publishers"] == 0, f"domain {y} discovered the publisher of domain {x}: {r}"


# Adjacent ids share nothing: each domain has its own port block (250 apart); nor do the two ends
# of the range the tests use. Both fresh for each test, never a domain a job here uses
# (graph_util: LFD_TEST_AVOID_DOMAINS).
DOMAIN_PAIRS = {"adjacent": fresh_domain_pair, "range ends": range_end_domains}


@pytest.mark.parametrize("transports", ["default", "UDPv4"])
def test_domains_isolated_on_one_host(transports):
    extra = {} if transports == "default" else NETWORK_ONLY_ENV
    x, y = fresh_domain_pair()
    with TestNetwork(1, tag="iso1") as net:
        (h,) = net.hosts
        _check(_run_pair(h, h, x, y, _env(extra)), x, y)


@pytest.mark.parametrize("pair", DOMAIN_PAIRS)
def test_domains_isolated_across_hosts(pair):
    x, y = DOMAIN_PAIRS[pair]()
    with TestNetwork(2, tag="iso2") as net:
        a, b = net.hosts
        before = b.counters()
        r = _run_pair(a, b, x, y, _env(NETWORK_ONLY_ENV))
        after = b.counters()
    _check(r, x, y)
    # The control's messages crossed the veth: the link works, domain Y just ignores it.
    assert after["rx_bytes"] - before["rx_bytes"] > 40 * r["control"], (before, after, r)


if __name__ == "__main__":
    if sys.argv[1] == "pub":
        probe_publish(int(sys.argv[2]), float(sys.argv[3]))
    elif sys.argv[1] == "listen":
        probe_listen(int(sys.argv[2]), int(sys.argv[3]), *(float(v) for v in sys.argv[4:5]))
    else:
        sys.exit(f"usage: {sys.argv[0]} pub DOMAIN SECONDS | listen CONTROL_DOMAIN OTHER_DOMAIN [TIMEOUT_S]")
