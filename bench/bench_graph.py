"""Graph benchmarks (issue 2, item 8): does the graph hold the thesis's 1 kHz?

    .venv/bin/python bench/bench_graph.py [--seconds 60] [--lockstep-seconds 20]

1. Bare round trip: two Python processes ping-pong a WrenchStamped over Fast
   DDS (the floor every hop pays), p50/p99.
2. Realtime graph (`sim` realtime at 1 kHz + `haptic` + `recorder`) for
   ``--seconds`` of sim time: rate of every recorded stream, messages
   recorded vs published, drops, real-time factor, CPU per node, and the loop
   latency sample published -> answering command applied (measured inside
   the sim) against the round-trip floor scaled to the loop's hops.
3. Lockstep throughput with command_delay_ticks = 2.

Prints one row per figure: ``figure | target | value | pass/fail``.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, row  # noqa: E402

from lfd_nodes.launch import Graph, NodeSpec  # noqa: E402

CLK_TCK = os.sysconf("SC_CLK_TCK")
LOOP_HOPS = 2  # sim -> haptic -> sim


def cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def thread_stats(pid: int) -> dict:
    """``{thread name: [cpu s, voluntary, involuntary context switches]}`` of one process so far:
    the main thread as ``main``, Fast DDS's threads by name without their numeric suffix
    (``dds.shm.31417`` -> ``dds.shm``); threads of one name summed."""
    out = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{tid}/comm") as f:
                name = f.read().strip()
            with open(f"/proc/{pid}/task/{tid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            with open(f"/proc/{pid}/task/{tid}/status") as f:
                counts = dict(line.split(":") for line in f if line.startswith(("voluntary_ctxt",
                                                                                 "nonvoluntary_ctxt")))
        except (OSError, ValueError):
            continue
        name = "main" if tid == str(pid) else re.sub(r"\.\d+$", "", name)
        acc = out.setdefault(name, [0.0, 0, 0])
        acc[0] += (int(fields[11]) + int(fields[12])) / CLK_TCK
        acc[1] += int(counts.get("voluntary_ctxt_switches", 0))
        acc[2] += int(counts.get("nonvoluntary_ctxt_switches", 0))
    return out


def round_trip(n: int = 3000) -> np.ndarray:
    """RTT samples (ms) between this process and bench/_echo.py."""
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node

    from lfd_nodes.nodes import qos
    from lfd_nodes.nodes.runtime import NodeLoop, use_lfd_fastdds_profile

    env = dict(os.environ)
    use_lfd_fastdds_profile(env)
    echo = subprocess.Popen([sys.executable, str(Path(__file__).parent / "_echo.py")], env=env,
                            start_new_session=True)
    use_lfd_fastdds_profile()
    rclpy.init(args=[])
    node = Node("bench_ping")
    loop = NodeLoop(node)
    got = {}
    loop.subscribe(WrenchStamped, "pong", qos.STREAM,
                   lambda m: got.__setitem__(m.header.stamp.nanosec, time.perf_counter()))
    pub = node.create_publisher(WrenchStamped, "ping", qos.STREAM)
    deadline = time.monotonic() + 30
    while (pub.get_subscription_count() == 0 or node.count_publishers("pong") == 0
           or len(list(node.subscriptions)) == 0):
        loop.spin_once(0.05)
        if time.monotonic() > deadline:
            raise RuntimeError("echo process did not appear")
    # Wait until the echo's subscription is matched both ways (a ping returns).
    rtts = []
    msg = WrenchStamped()
    for i in range(1, n + 200):
        msg.header.stamp.nanosec = i
        t0 = time.perf_counter()
        pub.publish(msg)
        while i not in got and time.perf_counter() - t0 < 1.0:
            loop.spin_once(0.001)
        if i in got and i > 200:  # the first 200 warm up
            rtts.append((got[i] - t0) * 1e3)
        while time.perf_counter() - t0 < 0.001:  # ~1 kHz, like the loop
            pass
    loop.destroy()
    node.destroy_node()
    rclpy.try_shutdown()
    os.killpg(echo.pid, 2)
    echo.wait(10)
    return np.asarray(rtts)


def run_graph(pacing: str, seconds: float, out: Path, delay: int = 2, recorder: bool = True) -> dict:
    """One episode of the arm rig; returns the end notice, CPU per node, bag counts."""
    from lfd_nodes.bag.reader import open_bag
    from lfd_nodes.jobs.record import EpisodeMonitor

    sim_params = dict(pacing=pacing, episodes=1, episode_duration_s=seconds, seed=1,
                      command_delay_ticks=delay, wait_for_subscribers=2 if recorder else 1,
                      wait_for_episode_subscribers=3 if recorder else 2, wait_for_commands=True,
                      on_finish="idle")
    with Graph("arm", log_dir=out / "logs") as g:
        mon = EpisodeMonitor()
        try:
            if recorder:
                g.start(NodeSpec("recorder", params={"output_dir": str(out)}))
            g.start(NodeSpec("haptic"))
            g.start(NodeSpec("sim", params=sim_params))
            cpu0 = None
            deadline = time.monotonic() + seconds * 4 + 60
            while 0 not in mon.ends:
                mon.spin(0.05)
                if cpu0 is None and 0 in mon.starts:
                    cpu0 = {n: cpu_seconds(p.pid) for n, p in g.procs.items()}
                    st0 = {n: thread_stats(p.pid) for n, p in g.procs.items()}
                g.check_running()
                if time.monotonic() > deadline:
                    raise RuntimeError(f"{pacing} episode did not finish")
            cpu1 = {n: cpu_seconds(p.pid) for n, p in g.procs.items()}
            st1 = {n: thread_stats(p.pid) for n, p in g.procs.items()}
            end = mon.ends[0]
            mon.spin(1.0)
        finally:
            mon.close()
    counts, meta = {}, {}
    if recorder:
        bag = open_bag(out / "demo_000.mcap")
        counts = {t: i.count for t, i in bag.topics.items()}
        meta = bag.metadata.get("lfd_demo", {})
    wall = end.extra["wall_s"]
    cpu = {n: (cpu1[n] - cpu0[n]) / wall for n in cpu1} if cpu0 else {}
    # one /proc read per snapshot: st[n][thread] = [cpu s, voluntary, involuntary switches]
    threads = {n: {t: (s[0] - st0[n].get(t, [0.0])[0]) / wall for t, s in st1[n].items()
                   if s[0] - st0[n].get(t, [0.0])[0] > 0.005 * wall} for n in st1} if cpu0 else {}
    switches = lambda st: sum(v + iv for _, v, iv in st.values())  # noqa: E731
    ticks = max(1, end.extra["ticks"])
    per_tick = {n: ((cpu1[n] - cpu0[n]) * 1e6 / ticks, (switches(st1[n]) - switches(st0[n])) / ticks)
                for n in cpu1} if cpu0 else {}
    return {"end": end, "counts": counts, "meta": meta, "cpu": cpu, "wall": wall,
            "threads": threads, "per_tick": per_tick}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--lockstep-seconds", type=float, default=20.0)
    ap.add_argument("--delay", type=int, default=2, help="lockstep command_delay_ticks")
    ap.add_argument("--only", choices=("all", "lockstep", "realtime"), default="all",
                    help="run only the lockstep (or realtime + round-trip) part")
    ap.add_argument("--threads", action="store_true", help="print CPU per thread of each node")
    ap.add_argument("--no-recorder", action="store_true", help="lockstep without the recorder")
    a = ap.parse_args(argv)
    os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))
    print(f"machine: {machine()}")
    ok_all = True

    with tempfile.TemporaryDirectory() as tmp:
        if a.only in ("all", "realtime"):
            ok_all &= realtime_part(a, Path(tmp))
        if a.only in ("all", "lockstep"):
            ok_all &= lockstep_part(a, Path(tmp))
    return 0 if ok_all else 1


def realtime_part(a, tmp: Path) -> bool:
    ok_all = True
    rtt = round_trip()
    p50, p99 = np.percentile(rtt, 50), np.percentile(rtt, 99)
    row("bare round trip p50 / p99 (2 processes)", "reference", f"{p50:.3f} / {p99:.3f} ms", None)
    floor50, floor99 = p50 * LOOP_HOPS / 2, p99 * LOOP_HOPS / 2
    r = run_graph("realtime", a.seconds, tmp / "rt")
    end = r["end"]
    sim_s = end.extra["ticks"] * 1e-3
    for topic, n in sorted(r["counts"].items()):
        if topic in ("/episode", "/task/events"):
            continue
        rate = n / sim_s
        expect = 1000.0 if topic in ("/joint_states", "/ft_sensor/raw", "/robot/joint_command") else None
        if expect:
            ok = rate >= 990
            ok_all &= ok
            row(f"realtime rate {topic}", ">= 990 Hz", f"{rate:.1f} Hz", ok)
        else:
            row(f"realtime rate {topic}", "as configured", f"{rate:.1f} Hz", None)
    losses = json.loads(r["meta"].get("losses", "{}"))
    unrec = sum(losses.get("unrecorded", {}).values())
    gaps = sum(losses.get("sequence_gaps", {}).values())
    both = [k for k in end.published if "/" + k in r["counts"]]
    published = sum(end.published[k] for k in both)
    recorded = sum(r["counts"]["/" + k] for k in both)
    ok = unrec == 0 and gaps == 0 and recorded == published
    ok_all &= ok
    row("realtime recorded / published (sim topics)", "equal, 0 drops",
        f"{recorded} / {published}, {unrec} unrecorded, {gaps} sequence gaps", ok)
    rtf = end.extra["real_time_factor"]
    ok = rtf >= 0.99
    ok_all &= ok
    row("realtime real-time factor", ">= 0.99", f"{rtf:.4f}", ok)
    for n, c in sorted(r["cpu"].items()):
        row(f"realtime CPU {n}", "report", f"{100 * c:.0f} % of a core", None)
    lat = end.extra.get("loop_latency_ms", {})
    if lat:
        ok = lat["p50"] <= 1.5 * floor50
        ok_all &= ok
        row("loop latency p50 (sample -> command applied)", f"<= 1.5 x {floor50:.3f} ms",
            f"{lat['p50']:.3f} ms", ok)
        ok = lat["p99"] <= 2 * floor99
        ok_all &= ok
        row("loop latency p99", f"<= 2 x {floor99:.3f} ms", f"{lat['p99']:.3f} ms", ok)
        row("loop latency max", "report", f"{lat['max']:.3f} ms", None)
    return ok_all


def lockstep_part(a, tmp: Path) -> bool:
    ok_all = True
    r = run_graph("lockstep", a.lockstep_seconds, tmp / "ls", delay=a.delay,
                  recorder=not a.no_recorder)
    rtf = r["end"].extra["real_time_factor"]
    ok = rtf >= 2.0 and a.delay <= 5
    ok_all &= ok
    what = "sim + haptic, no recorder" if a.no_recorder else "sim + haptic + recorder"
    row(f"lockstep throughput, {what} (command_delay_ticks={a.delay})", ">= 2.0 x real time",
        f"{rtf:.2f} x", ok)
    for n, c in sorted(r["cpu"].items()):
        us, csw = r["per_tick"][n]
        row(f"lockstep CPU {n}", "report",
            f"{100 * c:.0f} % of a core, {us:.0f} us CPU and {csw:.1f} context switches per tick", None)
    total = sum(us for us, _ in r["per_tick"].values())
    row("lockstep CPU per tick, all nodes", "report (<= 1000 us for 2x on 2 cores)", f"{total:.0f} us", None)
    if a.threads:
        for n, th in sorted(r["threads"].items()):
            print(f"  threads of {n}: " + ", ".join(f"{t} {100 * c:.0f} %" for t, c in
                                                   sorted(th.items(), key=lambda x: -x[1])))
    return ok_all


if __name__ == "__main__":
    sys.exit(main())
