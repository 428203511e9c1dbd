"""Throughput of the ball-in-box evaluation graph (issue 5's trials, issue 2's
lockstep target): ``sim`` → ``ft_filter`` → ``controller`` → ``sim`` in
lockstep, plus the ``recorder``, exactly as :func:`lfd_nodes.eval.trials.run_trials`
starts it (one graph, ``--trials`` episodes with a ``--cap`` s cap).

    .venv/bin/python bench/bench_graph_trial.py [--method rules] [--trials 2] [--cap 5]
        [--parallel 1] [--threads] [--command-delay-ticks D]

``--parallel N`` runs N such graphs at once (one ROS_DOMAIN_ID each), as the
evaluation job does with ``--parallel``. Prints ``figure | target | value |
pass/fail``: the real-time factor (sim s / episode wall s) of each graph, the
sim seconds per wall second of all graphs together (start-up included: what
sets an evaluation's time), the share of CPU time the hypervisor took during
the run (``/proc/stat`` steal: on a VM, whether the figure measured the code or
the host), CPU per node and context switches per simulated tick per node (and both per thread
with ``--threads``; the switches count the wakes a tick's messages cost, which the host's speed
changes far less than the real-time factor: docs/ball_in_box_learning.md §10).
``--command-delay-ticks`` sets the sim's d (DESIGN.md §3) for this run only.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_graph import cpu_seconds, thread_stats  # noqa: E402
from common import cpu_ticks, machine, row, steal_share  # noqa: E402

from lfd_nodes.jobs.parallel import run_processes  # noqa: E402


SIM_DT_S = 1e-3  # the sim's tick (DESIGN.md §3)


def _sample_cpu(stop, samples, domains):
    """Per-process and per-thread CPU and context switches of every lfd node process, sampled
    until ``stop``: ``samples[node@domain] = (cpu share, {thread: cpu share}, {thread: (vol, invol)
    switches between the first and the last sample})``."""
    import subprocess

    first = {}
    last = {}
    while not stop.is_set():
        out = subprocess.run(["pgrep", "-f", "lfd_nodes.nodes."], capture_output=True, text=True).stdout
        for pid in (int(p) for p in out.split()):
            try:
                with open(f"/proc/{pid}/cmdline") as f:
                    argv = f.read().split("\0")
                node = next(a.rsplit(".", 1)[1] for a in argv if a.startswith("lfd_nodes.nodes."))
                env_domain = ""
                with open(f"/proc/{pid}/environ") as f:
                    for kv in f.read().split("\0"):
                        if kv.startswith("ROS_DOMAIN_ID="):
                            env_domain = kv.split("=", 1)[1]
                if env_domain not in domains:
                    continue  # another graph on this machine
                key = f"{node}@{env_domain}"
                st = thread_stats(pid)   # one /proc read for both
                snap = (time.monotonic(), cpu_seconds(pid), {t: s[0] for t, s in st.items()},
                        {t: (s[1], s[2]) for t, s in st.items()})
            except (OSError, StopIteration, IndexError):
                continue
            first.setdefault((key, pid), snap)
            prev = last.get((key, pid))
            if prev is not None:
                # Fast DDS's threads end before the process does: keep each thread's last counts
                snap = (*snap[:2], {**prev[2], **snap[2]}, {**prev[3], **snap[3]})
            last[(key, pid)] = snap
        stop.wait(0.5)
    for k, (t1, c1, th1, sw1) in last.items():
        t0, c0, th0, sw0 = first[k]
        if t1 - t0 > 1.0:
            samples[k[0]] = ((c1 - c0) / (t1 - t0),
                             {t: (c - th0.get(t, 0.0)) / (t1 - t0) for t, c in th1.items()
                              if c - th0.get(t, 0.0) > 0.005 * (t1 - t0)},
                             {t: (v - sw0.get(t, (0, 0))[0], iv - sw0.get(t, (0, 0))[1])
                              for t, (v, iv) in sw1.items()})


def graph_job(out: Path, method: str, trials: int, cap: float, domain: int, delay=None):
    """One trial graph as the evaluation job starts it: its own process
    (:func:`lfd_nodes.eval.trials.trials_command`) and ``ROS_DOMAIN_ID`` — rclpy's context is one
    per process, so graphs at once cannot share one. Returns a job for ``run_processes``."""
    from lfd_nodes.eval.trials import evaluation_starts, trials_command

    ics, labels = evaluation_starts(trials_per_position=1, n_random=0)
    plan = {"initial_conditions": ics[:trials], "labels": labels[:trials], "seed": 5000, "cap_s": cap}
    if delay is not None:
        plan["extra_sim"] = {"command_delay_ticks": delay}
    out.mkdir(parents=True)
    (out / "plan.json").write_text(json.dumps(plan))
    return (str(domain), trials_command(method, out / "bags", out / "plan.json"),
            dict(os.environ, ROS_DOMAIN_ID=str(domain)), out / "trials.log")


def graph_summary(out: Path) -> dict:
    """The graph's job summary (``bags/summary.json``), or ``{"error": last log line}``."""
    try:
        return json.loads((out / "bags" / "summary.json").read_text())
    except (OSError, ValueError):
        tail = (out / "trials.log").read_text().strip().splitlines()[-1:] or ["no summary, empty log"]
        return {"error": tail[0]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--method", default="rules", choices=("rules", "random"))
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--cap", type=float, default=5.0, help="sim s per trial")
    ap.add_argument("--parallel", type=int, default=1)
    ap.add_argument("--threads", action="store_true")
    ap.add_argument("--command-delay-ticks", type=int, default=None,
                    help="the sim's d (DESIGN.md §3; default: the rig config's, 2)")
    ap.add_argument("--keep", type=Path, default=None, help="keep bags and logs in this folder")
    a = ap.parse_args(argv)
    print(f"machine: {machine()}")
    base = int(os.environ.get("ROS_DOMAIN_ID", str(100 + os.getpid() % 40)))
    samples = {}
    stop = threading.Event()
    sampler = threading.Thread(target=_sample_cpu, daemon=True,
                               args=(stop, samples, {str(base + i) for i in range(a.parallel)}))
    with tempfile.TemporaryDirectory() as tmp:
        if a.keep is not None:
            tmp = a.keep
            tmp.mkdir(parents=True, exist_ok=False)
        sampler.start()
        ticks0, wall0 = cpu_ticks(), time.monotonic()
        # one graph per domain and process, as the evaluation job runs them
        dirs = {base + i: Path(tmp) / f"g{i}" for i in range(a.parallel)}
        run_processes([graph_job(d, a.method, a.trials, a.cap, dom, a.command_delay_ticks)
                       for dom, d in dirs.items()], a.parallel, progress=lambda *_: None)
        results = {dom: graph_summary(d) for dom, d in dirs.items()}
        stop.set()
        sampler.join()
        ticks1, wall = cpu_ticks(), time.monotonic() - wall0
    ok_all = True
    for domain, s in sorted(results.items()):
        if "error" in s:
            row(f"trial graph {a.method} (domain {domain})", ">= 2.0 x real time", s["error"][:120], False)
            ok_all = False
            continue
        rtf = s["real_time_factor"]
        ok = rtf is not None and rtf >= 2.0 and not s["problems"] and s["losses"] == 0
        ok_all &= ok
        row(f"lockstep trial graph, ball_in_box {a.method}, {a.parallel} graph(s) at once "
            f"(sim + ft_filter + controller + recorder, d={a.command_delay_ticks or 2})", ">= 2.0 x real time",
            f"{rtf:.2f} x ({s['sim_s']} s sim in {s['episode_wall_s']} s, {s['messages']} msgs, "
            f"{s['losses']} lost{', ' + '; '.join(s['problems']) if s['problems'] else ''})", ok)
    done = [s for s in results.values() if "error" not in s]
    for s in done:
        # what a graph costs besides its episodes: its start and stop, and any
        # wall pause between episodes (sim episode_gap_s, 0 since 2026-12-21; it was 0.3 s each)
        row("trial graph: wall time beyond its episodes (graph start and stop)", "report",
            f"{s['job_wall_s'] - s['episode_wall_s']:.1f} s for {s['demos']} episode(s)", None)
    if done:
        sim = sum(s["sim_s"] for s in done)
        row(f"trial graphs, all {a.parallel} together: sim s per wall s (what sets the evaluation's time)",
            "report", f"{sim / wall:.2f} ({sim:.1f} s sim in {wall:.1f} s wall, graph start-up included)", None)
    steal = steal_share(ticks0, ticks1)
    row("host CPU time taken by the hypervisor during the run (/proc/stat steal)", "report",
        "unknown" if steal is None else f"{100 * steal:.1f} %", None)
    for key, (cpu, th, sw) in sorted(samples.items()):
        row(f"trial graph CPU {key}", "report", f"{100 * cpu:.0f} % of a core", None)
        if a.threads:
            print("  threads: " + ", ".join(f"{t} {100 * c:.0f} %" for t, c in
                                            sorted(th.items(), key=lambda x: -x[1])))
        # Context switches per simulated tick: how often the node's threads sleep and wake for one
        # tick's messages — a figure of the graph's structure that the host's speed changes far less
        # than the real-time factor (start-up included: from the node's first sample to its last).
        s = results.get(int(key.rsplit("@", 1)[1]), {})
        if s.get("sim_s"):
            ticks = s["sim_s"] / SIM_DT_S
            vol, invol = (sum(x[i] for x in sw.values()) / ticks for i in (0, 1))
            row(f"trial graph context switches per tick {key}", "report",
                f"{vol:.1f} voluntary, {invol:.1f} involuntary", None)
            if a.threads:
                print("  voluntary per tick: " + ", ".join(
                    f"{t} {v / ticks:.1f}" for t, (v, _) in sorted(sw.items(), key=lambda x: -x[1][0])
                    if v / ticks >= 0.05))
    return 0 if ok_all else 1


if __name__ == "__main__":
    sys.exit(main())
