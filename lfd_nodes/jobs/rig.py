"""Start a rig's graph, or a subset of its nodes, and keep it running.

``python -m lfd_nodes.jobs.rig arm --nodes sim,haptic --pacing realtime``

Each node is its own process (:class:`lfd_nodes.launch.Graph`) with the rig's
parameter file; ``--set node.param=value`` overrides one parameter. Ctrl-C
(or SIGTERM) stops every node cleanly; if a node dies the others are stopped
and the exit code says so. With ``--nodes`` a rig can be split across hosts:
run a different subset on each, with the same ``ROS_DOMAIN_ID``
(``--discovery``, ``--peers`` and ``--transport`` set how the hosts find
each other; docs/multihost.md).
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path

import yaml

from lfd_nodes.jobs.record import TEACHERS
from lfd_nodes.launch import DISCOVERY_RANGES, NODES, Graph, LaunchError, NodeSpec, check_parameter

DEFAULT_NODES = {rig: ["sim", *teachers, "recorder"] for rig, teachers in TEACHERS.items()}


def parse_sets(items):
    """``["node.param=value", ...]`` -> ``{node: {param: value}}``, the value read as YAML (as
    rcl reads ``-p``). Raises LaunchError naming the item: not ``node.param=value``, an unknown
    node, a parameter the node does not declare (rclpy would ignore it), a value that is not
    YAML or not of the parameter's type (:func:`lfd_nodes.launch.check_parameter`)."""
    out: dict[str, dict] = {}
    for item in items:
        key, sep, value = item.partition("=")
        node, dot, param = key.strip().partition(".")
        if not sep or not dot or node not in NODES or not param:
            raise LaunchError(f"--set wants node.param=value with node in {list(NODES)}, got {item!r}")
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError as e:
            first = str(e).splitlines()[0] if str(e) else type(e).__name__
            raise LaunchError(f"--set {item!r}: the value is not valid YAML ({first}); quote a "
                              "string, write a mapping as JSON (rig_params='{\"bottle\": \"1.5l\"}')") from None
        out.setdefault(node, {})[param] = check_parameter(node, param, parsed, text=value)
    return out


def parse_nodes(text: str | None, rig: str) -> list[str]:
    """``--nodes a,b`` -> ``["a", "b"]`` (None: the rig's graph), every name checked before any
    node starts: an unknown name, a repeated one or an empty list is a LaunchError."""
    if text is None:
        return list(DEFAULT_NODES[rig])
    nodes = [n.strip() for n in text.split(",") if n.strip()]
    if not nodes:
        raise LaunchError(f"--nodes {text!r} names no node; nodes are {list(NODES)}")
    unknown = [n for n in nodes if n not in NODES]
    if unknown:
        raise LaunchError(f"--nodes: unknown node(s) {unknown}; nodes are {list(NODES)}")
    repeated = sorted({n for n in nodes if nodes.count(n) > 1})
    if repeated:
        raise LaunchError(f"--nodes names {repeated} more than once (one process per node)")
    return nodes


def lockstep_params(rig: str, nodes, sets: dict) -> dict:
    """The sim parameters that make a lockstep table-assembly sim wait for the inputs this graph's
    nodes write (``robot/wrench_command`` from a controller; ``partner/wrench``, and in the
    demonstration role ``teacher/wrench``, from the partner) and, before its first tick, for
    every reader of what it publishes (:func:`lfd_nodes.jobs.table_assembly.start_waits`), as
    the jobs do; ``{}`` on the other rigs, without a sim, or when ``--set sim.lockstep_inputs``
    is given. With the config's ``auto`` the sim took the inputs that had a publisher when it
    started, and a controller still loading its model then was ignored for the whole run (the
    arm stayed in gravity compensation); without the waits its first ticks could go out before
    the controller had matched them, and each then waited out ``lockstep_timeout_s``."""
    from lfd_nodes.jobs.table_assembly import start_waits
    from lfd_nodes.launch import load_config

    sim = sets.get("sim", {})
    if rig != "table_assembly" or "sim" not in nodes or "lockstep_inputs" in sim:
        return {}
    recorded = sets.get("recorder", {}).get("topics", load_config(rig)["recorder"]["topics"]) \
        if "recorder" in nodes else ()
    waits = {k: v for k, v in start_waits(nodes, recorded).items() if k not in sim}
    names = []
    if "controller" in nodes:
        names.append("wrench_command")
    if "partner" in nodes:
        role = sets.get("partner", {}).get("role", "demonstration")
        names += ["partner_wrench"] + (["teacher_wrench"] if role == "demonstration" else [])
    if not names:
        return {}
    return {"lockstep_inputs": json.dumps(names), "wait_for_commands": sim.get("wait_for_commands", True), **waits}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rig", choices=list(DEFAULT_NODES))
    ap.add_argument("--nodes", default=None, help="comma-separated subset (default: the rig's graph)")
    ap.add_argument("--pacing", choices=["realtime", "lockstep"], default=None)
    ap.add_argument("--domain", type=int, default=None, help="ROS_DOMAIN_ID (default: from the environment)")
    ap.add_argument("--discovery", type=str.upper, default=None, choices=list(DISCOVERY_RANGES),
                    help="ROS_AUTOMATIC_DISCOVERY_RANGE for every node (default: from the environment, "
                         "else SUBNET); see docs/multihost.md")
    ap.add_argument("--peers", default=None, metavar="HOST[;HOST...]",
                    help="ROS_STATIC_PEERS: hosts to contact by unicast (e.g. when multicast is blocked)")
    ap.add_argument("--transport", default=None, metavar="KIND",
                    help="FASTDDS_BUILTIN_TRANSPORTS, e.g. UDPv4 to keep traffic off shared memory")
    ap.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE")
    ap.add_argument("--log-dir", default=None, help="write each node's output to DIR/<node>.log")
    a = ap.parse_args(argv)
    try:
        nodes = parse_nodes(a.nodes, a.rig)
        sets = parse_sets(a.set)
        if absent := [f"{n}.{k}" for n, params in sets.items() if n not in nodes for k in params]:
            raise LaunchError(f"--set {', '.join(absent)}: not among the nodes started ({', '.join(nodes)})")
        if a.pacing:
            if "sim" not in nodes:
                raise LaunchError(f"--pacing sets the sim's pacing, and sim is not among the nodes started "
                                  f"({', '.join(nodes)})")
            sets.setdefault("sim", {})["pacing"] = a.pacing
        if a.log_dir and Path(a.log_dir).exists() and not Path(a.log_dir).is_dir():
            raise LaunchError(f"--log-dir {a.log_dir} is a file, not a folder")
        if extra := lockstep_params(a.rig, nodes, sets):
            sets.setdefault("sim", {}).update(extra)
        graph = Graph(a.rig, domain_id=a.domain, log_dir=a.log_dir, discovery_range=a.discovery,
                      static_peers=a.peers, transports=a.transport)
    except LaunchError as e:
        print(f"rig: {e}", file=sys.stderr)
        return 2
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    rc = 0
    try:
        for n in nodes:
            graph.start(NodeSpec(n, params=sets.get(n, {})))
        env = graph.env
        print(f"rig {a.rig}: started {', '.join(nodes)} (domain {env.get('ROS_DOMAIN_ID', '0')}, "
              f"discovery {env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')}"
              + (f", peers {env['ROS_STATIC_PEERS']}" if env.get("ROS_STATIC_PEERS") else "")
              + (f", transports {env['FASTDDS_BUILTIN_TRANSPORTS']}" if env.get("FASTDDS_BUILTIN_TRANSPORTS") else "")
              + "); Ctrl-C stops", flush=True)
        while not stop["now"]:
            time.sleep(0.2)
            if "sim" in graph.procs and not graph.alive("sim"):
                rc = graph.wait("sim")
                print(f"rig {a.rig}: sim exited ({rc}); stopping the rest", flush=True)
                break
            graph.check_running()
    except KeyboardInterrupt:
        pass
    except LaunchError as e:
        print(f"rig: {e}", file=sys.stderr)
        rc = 1
    finally:
        graph.stop()
    return rc


if __name__ == "__main__":
    sys.exit(main())
