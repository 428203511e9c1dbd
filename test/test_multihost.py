"""A rig split across namespaced hosts over DDS (issue 9, docs/multihost.md).

The ``ball_in_box`` graph (issue 9) runs with ``sim`` and ``recorder`` on host
A and ``ft_filter`` and ``haptic`` on host B; the ``arm`` rig with ``haptic``
alone on B. The hosts talk over a veth link only
(``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: namespaces share ``/dev/shm``). The reference is the same graph on one host (a namespace with
loopback only, default transports). In lockstep the graph is deterministic,
so the bags must hold the same payloads byte for byte.

Needs CAP_NET_ADMIN; without it the tests fail with NetnsError saying so.
"""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from graph_util import fresh_domain_id, fresh_domain_pair
from lfd_nodes.bag.reader import open_bag
from lfd_nodes.jobs.record import RELAYED, TEACHERS, WATCHED
from lfd_nodes.launch import Graph, LaunchError, NodeSpec
from lfd_nodes.netns import NETWORK_ONLY_ENV, TestNetwork, existing_namespaces, on_host

EPISODES = 2
SEED = 11
DURATION_S = 1.0
TICKS = int(DURATION_S * 1000)
COMPARED = ("/joint_states", "/ft_sensor/raw", "/robot/joint_command")


def _wait_for_finished_bags(log: Path, n: int, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        text = log.read_text(errors="replace") if log.exists() else ""
        if text.count("finished ") >= n:
            return
        time.sleep(0.05)
    raise AssertionError(f"recorder did not finish {n} bag(s) in {timeout_s} s:\n{text[-2000:]}")


def run_rig(rig: str, out: Path, placement: dict, env_extra: dict, domain_id: int,
            episodes: int = EPISODES, duration_s: float = DURATION_S, sim_extra: dict | None = None,
            node_params: dict | None = None, timeout_s: float = 45.0) -> float:
    """Record seeded lockstep demonstrations of ``rig`` with each node on the
    host ``placement[node]`` (``recorder``, ``sim`` and the rig's teachers);
    returns when every bag is finished, with the wall time the sim ran (s).

    The sim waits, as ``jobs.record`` does, for the teachers and the recorder
    on ``joint_states`` and the episode notices, and on each topic of
    ``WATCHED``/``RELAYED`` (ground truth the teacher watches, streams a
    teacher relays) for both of its consumers, so no tick is missed at the
    start. ``node_params`` adds parameters per node, ``sim_extra`` to the sim."""
    env = dict(os.environ, **env_extra)
    teachers = TEACHERS[rig]
    sim_params = dict(episodes=episodes, seed=SEED, pacing="lockstep", episode_duration_s=duration_s,
                      wait_for_subscribers=1 + len(teachers),
                      wait_for_episode_subscribers=1 + len(teachers),
                      wait_for_commands=True, on_finish="exit")
    waited = {t: 2 for t in WATCHED.get(rig, []) + RELAYED.get(rig, [])}
    if waited:
        sim_params["wait_for_topics"] = json.dumps(waited)
    # Over UDP discovery between namespaced hosts, writers that are not the
    # sim's (ft_filter's compensated wrench, the haptic's command towards the
    # recorder) may match their readers seconds after the sim sees every
    # endpoint, and a volatile writer does not resend to a late reader: give
    # the graph 4 s to finish matching before tick 0 (2 s was not always enough).
    sim_params.setdefault("start_settle_s", 4.0)
    sim_params.update(sim_extra or {})
    node_params = node_params or {}
    logs = out / "logs"
    with Graph(rig, domain_id=domain_id, log_dir=logs, env=env) as g:
        g.start(on_host(placement["recorder"], NodeSpec(
            "recorder", params={"output_dir": str(out), **node_params.get("recorder", {})})))
        for t in teachers:
            g.start(on_host(placement[t], NodeSpec(t, params=dict(node_params.get(t, {})))))
        t0 = time.monotonic()
        g.start(on_host(placement["sim"], NodeSpec("sim", params=sim_params)))
        deadline = t0 + timeout_s
        while g.alive("sim"):
            g.check_running()
            if time.monotonic() > deadline:
                tails = "".join(g._tail(n) for n in ["sim", *teachers])
                raise AssertionError(f"sim did not finish its episodes within {timeout_s} s" + tails)
            time.sleep(0.1)
        wall = time.monotonic() - t0
        rc = g.wait("sim")
        if rc != 0:
            raise LaunchError(f"sim exited with {rc}" + g._tail("sim"))
        _wait_for_finished_bags(logs / "recorder.log", episodes)
        g.check_running()
    return wall


def payloads(path: Path) -> dict:
    out = {}
    for topic, _type, log_time, cdr in open_bag(path).messages():
        out.setdefault(topic, []).append((log_time, bytes(cdr)))
    return out


def test_arm_split_across_two_hosts_matches_single_host(tmp_path):
    domain = fresh_domain_id()
    with TestNetwork(1, tag="ref") as single:
        host = single.hosts[0]
        run_rig("arm", tmp_path / "single", {"sim": host, "recorder": host, "haptic": host}, {}, domain)
    with TestNetwork(2, tag="mh") as net:
        a, b = net.hosts
        before = {h.name: h.counters() for h in (a, b)}
        run_rig("arm", tmp_path / "split", {"sim": a, "recorder": a, "haptic": b}, NETWORK_ONLY_ENV, domain)
        after = {h.name: h.counters() for h in (a, b)}
        namespaces = net.namespaces()
    assert not set(namespaces) & existing_namespaces(), "test namespaces left behind"

    # The link carried the rig: every tick's joint_states and raw wrench went
    # A -> B (haptic listens to the scene) and every command B -> A. A
    # JointState of the 6-joint arm is > 200 bytes of CDR alone.
    sent_a = after[a.name]["tx_bytes"] - before[a.name]["tx_bytes"]
    sent_b = after[b.name]["tx_bytes"] - before[b.name]["tx_bytes"]
    got_b = after[b.name]["rx_bytes"] - before[b.name]["rx_bytes"]
    ticks = EPISODES * TICKS
    assert abs(got_b - sent_a) <= 1500, "a direct veth pair delivers what one end sends (one MTU may be in flight)"
    assert sent_a > ticks * 200, (sent_a, ticks)
    assert sent_b > ticks * 100, (sent_b, ticks)

    for i in range(EPISODES):
        name = f"demo_{i:03d}.mcap"
        ref, split = payloads(tmp_path / "single" / name), payloads(tmp_path / "split" / name)
        for topic in COMPARED:
            assert len(ref[topic]) == TICKS, (name, topic, len(ref[topic]))
            assert split[topic] == ref[topic], f"{name} {topic}: split run differs from single host"
        meta = open_bag(tmp_path / "split" / name).metadata["lfd_demo"]
        assert meta["rig"] == "arm"
    # Two episodes differ, so equal bags are not equal by accident.
    a0 = payloads(tmp_path / "split" / "demo_000.mcap")["/robot/joint_command"]
    a1 = payloads(tmp_path / "split" / "demo_001.mcap")["/robot/joint_command"]
    assert [p for _, p in a0] != [p for _, p in a1]


BIB_DURATION_S = 2.0
BIB_TICKS = int(BIB_DURATION_S * 1000)
BIB_COMPARED = ("/joint_states", "/ft_sensor/raw", "/ft_sensor/compensated", "/robot/joint_command",
                "/task/ball")


def nominal_calibration(path: Path) -> Path:
    """A tool calibration from the ball-in-box rig's NOMINAL payload (the
    container and its adapter as one rigid body, zero bias): ``ft_filter``
    needs one, this test needs a filter, not a good calibration, and the
    calibration job takes tens of seconds."""
    from lfd_nodes.signal.compensation import ToolParameters
    from lfd_nodes.signal.ft_filter_core import Calibration
    from lfd_nodes.sim import make_rig

    rig = make_rig("ball_in_box", with_ball=False)
    mass, com, inertia = rig.rigid_payload(rig.nominal_payload)
    cal = Calibration(tool=ToolParameters(mass=mass, com=com, inertia=(inertia + inertia.T) / 2),
                      bias=np.zeros(6), rig="ball_in_box", info={"source": "nominal, test_multihost"})
    path.write_text(cal.to_json())
    return path


def _warnings(root: Path) -> str:
    """Every WARN/ERROR line the nodes of the runs under ``root`` logged."""
    lines = []
    for log in sorted(root.glob("*/logs/*.log")):
        lines += [f"{log.parent.parent.name}/{log.name}: {line}"
                  for line in log.read_text(errors="replace").splitlines()
                  if "[WARN]" in line or "[ERROR]" in line]
    return "\n".join(lines)


def test_ball_in_box_split_across_two_hosts_matches_single_host(tmp_path):
    """sim + recorder on host A, ft_filter + haptic (the operator's station)
    on host B: the raw wrench and the joint states cross the link to B, the
    compensated wrench and the operator's commands come back, and the sim
    waits for each command in lockstep. Every recorded data topic equals a
    single-host run with the same seed, byte for byte."""
    domain = fresh_domain_id()
    params = {"ft_filter": {"calibration_file": str(nominal_calibration(tmp_path / "cal.json"))}}
    sim = {"initial_conditions": json.dumps([{"position": 3}])}
    kw = dict(episodes=1, duration_s=BIB_DURATION_S, sim_extra=sim, node_params=params)
    with TestNetwork(1, tag="bref") as single:
        h = single.hosts[0]
        wall_single = run_rig("ball_in_box", tmp_path / "single",
                              dict(sim=h, recorder=h, ft_filter=h, haptic=h), {}, domain, **kw)
    with TestNetwork(2, tag="bmh") as net:
        a, b = net.hosts
        before = {h.name: h.counters() for h in (a, b)}
        wall_split = run_rig("ball_in_box", tmp_path / "split",
                             dict(sim=a, recorder=a, ft_filter=b, haptic=b), NETWORK_ONLY_ENV, domain, **kw)
        after = {h.name: h.counters() for h in (a, b)}
        namespaces = net.namespaces()
    assert not set(namespaces) & existing_namespaces(), "test namespaces left behind"
    print(f"ball_in_box {BIB_TICKS} ticks: single host {wall_single:.1f} s, two hosts {wall_split:.1f} s; "
          f"veth A->B {after[a.name]['tx_bytes'] - before[a.name]['tx_bytes']} B, "
          f"B->A {after[b.name]['tx_bytes'] - before[b.name]['tx_bytes']} B")

    # Per tick A sends joint_states and the raw wrench to B (ft_filter and the
    # haptic consume both; a 6-joint JointState alone is > 200 bytes of CDR)
    # and B sends back the compensated wrench (the recorder on A) and the command.
    sent_a = after[a.name]["tx_bytes"] - before[a.name]["tx_bytes"]
    sent_b = after[b.name]["tx_bytes"] - before[b.name]["tx_bytes"]
    # What A sent arrived at B (a packet may still be in flight when the
    # counters are read: allow one MTU).
    assert abs(after[b.name]["rx_bytes"] - before[b.name]["rx_bytes"] - sent_a) <= 1500
    assert sent_a > BIB_TICKS * 300, (sent_a, BIB_TICKS)
    assert sent_b > BIB_TICKS * 250, (sent_b, BIB_TICKS)

    name = "demo_000.mcap"
    ref, split = payloads(tmp_path / "single" / name), payloads(tmp_path / "split" / name)
    assert set(split) == set(ref)
    for topic in BIB_COMPARED:
        assert len(ref.get(topic, [])) > 0, (topic, sorted(ref))
    for topic in ("/joint_states", "/ft_sensor/raw", "/ft_sensor/compensated", "/robot/joint_command"):
        assert len(ref[topic]) == BIB_TICKS, (topic, len(ref[topic]))
    for topic in sorted(set(ref) - {"/episode"}):  # notices carry wall-clock figures
        assert split[topic] == ref[topic], (f"{topic}: split run differs from single host; warnings:\n"
                                            + _warnings(tmp_path))
    for run in ("single", "split"):
        meta = open_bag(tmp_path / run / name).metadata["lfd_demo"]
        assert meta["rig"] == "ball_in_box"
        losses = json.loads(meta["losses"])
        assert losses["deterministic"] is True, (run, losses)
        assert not any(losses[k] for k in ("sequence_gaps", "unrecorded", "unwritten")), (run, losses)
    # A tick answered without an input (or given up on) would not show in the
    # bag, yet makes a run depend on the machine's timing: none may be logged.
    # ("stalled:" reports and the sim's "lockstep: recorder(s) ... behind" are
    # about pace only: they may appear on a loaded machine.)
    for needle in ("answered without", "non-deterministic"):
        assert needle not in _warnings(tmp_path), _warnings(tmp_path)
    # The operator acted: the commands are not all one value.
    assert len({p for _, p in ref["/robot/joint_command"]}) > 1


def test_network_is_removed_even_when_the_body_fails():
    names = []
    try:
        with TestNetwork(3, tag="fail") as net:
            names = net.namespaces()
            assert len(names) == 4  # three hosts and the bridge
            p = subprocess.Popen(net.hosts[0].exec_prefix() + ["sleep", "30"])
            raise RuntimeError("boom")
    except RuntimeError as e:
        assert str(e) == "boom"
    assert names and not set(names) & existing_namespaces()
    assert p.wait(timeout=5) != 0, "the process inside the namespace was killed"


# -- discovery settings across hosts (probe from test_isolation.py) ----------------

def _probe(host, args, env, **kw):
    me = str(Path(__file__).with_name("test_isolation.py"))
    return subprocess.Popen(host.exec_prefix() + [sys.executable, me, *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _result(proc, timeout=40):
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err[-2000:]
    return json.loads(out.strip().splitlines()[-1])


def _probe_env(**extra):
    env = dict(os.environ, RMW_IMPLEMENTATION="rmw_fastrtps_cpp", **NETWORK_ONLY_ENV)
    for var in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY"):
        env.pop(var, None)
    env.update(extra)
    return env


@pytest.mark.parametrize("mode", ["SUBNET multicast", "LOCALHOST + static peers"])
def test_hosts_discover_each_other(mode):
    x, _ = fresh_domain_pair()   # x + 1: the domain that must hear nothing
    with TestNetwork(2, tag="disc") as net:
        a, b = net.hosts
        env_a, env_b = _probe_env(), _probe_env()
        if mode.startswith("LOCALHOST"):
            env_a.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS=b.address)
            env_b.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS=a.address)
        pub = _probe(a, ["pub", str(x), "25"], env_a)
        try:
            r = _result(_probe(b, ["listen", str(x), str(x + 1)], env_b))
        finally:
            pub.kill()
            pub.communicate()
    assert r["control"] > 0 and r["control_publishers"] == 1, r
    assert r["other"] == 0, r


def test_localhost_range_does_not_reach_the_other_host():
    """LOCALHOST without peers: a listener on the publisher's host hears it
    (the control), one on the other host, listening longer, hears nothing."""
    x, _ = fresh_domain_pair()   # x + 1: the domain that must hear nothing
    with TestNetwork(2, tag="loc") as net:
        a, b = net.hosts
        env = _probe_env(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        pub = _probe(a, ["pub", str(x), "25"], env)
        try:
            far = _probe(b, ["listen", str(x), str(x + 1), "3.0"], env)
            near = _result(_probe(a, ["listen", str(x), str(x + 1)], env))
            far = _result(far)
        finally:
            pub.kill()
            pub.communicate()
    assert near["control"] > 0, near
    assert far["control"] == 0 and far["control_publishers"] == 0, far
    assert far["listened_s"] > near["listened_s"], (near, far)


# -- discovery settings as the launcher validates them -------------------------

def test_discovery_env_validates_and_fails_closed():
    from lfd_nodes.launch import discovery_env
    assert discovery_env({}) == {}
    assert discovery_env({}, discovery_range="LOCALHOST", static_peers=["10.231.0.2", " h2 "],
                         transports="UDPv4") == {
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "10.231.0.2;h2",
        "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
    # a flag wins over the environment
    assert discovery_env({"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"}, discovery_range="SUBNET") == {
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    assert discovery_env({"FASTDDS_BUILTIN_TRANSPORTS": "LARGE_DATA?max_msg_size=1MB"}) == {
        "FASTDDS_BUILTIN_TRANSPORTS": "LARGE_DATA?max_msg_size=1MB"}
    bad = [({"ROS_AUTOMATIC_DISCOVERY_RANGE": "subnet"}, {}, "did you mean SUBNET"),
           ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LAN"}, {}, "LAN"),
           ({}, {"transports": "udp"}, "udp"),
           ({}, {"discovery_range": "OFF", "static_peers": "10.231.0.2"}, "ignores static peers"),
           ({"ROS_LOCALHOST_ONLY": "1"}, {"discovery_range": "SUBNET"}, "ROS_LOCALHOST_ONLY"),
           ({}, {"static_peers": "a b"}, "bad static peer")]
    for env, kw, needle in bad:
        with pytest.raises(LaunchError, match=needle):
            discovery_env(env, **kw)
    with pytest.raises(LaunchError, match="LAN"):
        Graph("arm", env={"ROS_AUTOMATIC_DISCOVERY_RANGE": "LAN"})
    g = Graph("arm", env={}, discovery_range="LOCALHOST", static_peers="10.231.0.9")
    assert g.env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and g.env["ROS_STATIC_PEERS"] == "10.231.0.9"
