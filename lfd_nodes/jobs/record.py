"""Record a dataset of seeded demonstrations through the real graph.

``python -m lfd_nodes.jobs.record --rig arm --out data/arm/run0 --episodes 3``

Starts ``recorder``, the teacher node(s) and ``sim`` as separate processes
(:class:`lfd_nodes.launch.Graph`), prints one progress line per
demonstration from the episode notices, waits for the sim to finish its
episodes, stops the rest, then opens every bag and prints a summary (demos,
messages, losses, real-time factor). Exits non-zero if a bag is missing or
unreadable, a message was lost, or (in lockstep) an episode was marked
non-deterministic — a dataset must be complete and repeatable.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from lfd_nodes import topics
from lfd_nodes.launch import Graph, LaunchError, NodeSpec, domain_id_from_env, load_config

# Ground truth the teacher watches: the sim waits for the teacher and the recorder on it.
WATCHED = {"ball_in_box": ["task/ball"], "pouring": ["task/volumes"],
           "table_assembly": ["task/leg", "task/assembly"]}
# Streams a teacher and the recorder both take from another node than the sim.
RELAYED = {"ball_in_box": ["ft_sensor/raw", "ft_sensor/compensated"],
           "pouring": ["ft_sensor/raw", "ft_sensor/compensated"],
           "table_assembly": ["ft_sensor/raw"]}   # the people do not feel the sensor: the recorder alone takes compensated
TEACHERS = {"arm": ["haptic"], "ball_in_box": ["ft_filter", "haptic"], "pouring": ["ft_filter", "haptic"],
            "table_assembly": ["ft_filter", "partner"]}


def answer_waits(rig: str, recorded, cfg: dict) -> dict:
    """Parameters that hold each teacher node's first answer until every reader of its outputs
    has matched them (:func:`lfd_nodes.nodes.runtime.wait_for_matched_subscribers`): the sim
    for commands, the recorder for what it records, the teleoperator for the filtered wrench.

    Without them the sim's start check (the subscriptions *it* has discovered, then a 0.5 s
    settle) was all that stood between a loaded machine and a bag without its first commands:
    ``test_lockstep_records_identical_payloads_twice`` failed 4 times in 12 beside a trial graph
    (2026-12-20), one bag of a pair lacking ``robot/joint_command`` and ``haptic/device_pose``
    for a whole episode, and the recorder counted nothing lost (it counts from the first sample
    it got). ``recorded``: the recorder's topics; ``cfg``: the rig's config."""
    rec = {t.lstrip("/") for t in recorded}
    r = lambda topic: int(topic in rec)  # noqa: E731
    haptic = {topics.JOINT_COMMAND: 1 + r(topics.JOINT_COMMAND)}
    for topic in (topics.HAPTIC_POSE,) + (() if cfg.get("haptic", {}).get("mode", "joint_space") == "joint_space"
                                           else (topics.HAPTIC_FEEDBACK,)):
        if r(topic):
            haptic[topic] = 1
    partner = {topics.PARTNER_WRENCH: 1 + r(topics.PARTNER_WRENCH),
               topics.TEACHER_WRENCH: 1 + r(topics.TEACHER_WRENCH)}
    felt = int("haptic" in TEACHERS.get(rig, []) and topics.FT_COMPENSATED in RELAYED.get(rig, []))
    return {"haptic": {"wait_for_topics": json.dumps(haptic, sort_keys=True)},
            "partner": {"wait_for_topics": json.dumps(partner, sort_keys=True)},
            "ft_filter": {"wait_for_subscribers": r(topics.FT_COMPENSATED) + felt}}


class EpisodeMonitor:
    """A tiny rclpy node that prints a line per finished episode."""

    def __init__(self):
        import rclpy
        from rclpy.node import Node
        from std_msgs.msg import String

        from lfd_nodes.episode import EpisodeNotice
        from lfd_nodes.nodes import qos
        from lfd_nodes.nodes.runtime import NodeLoop

        rclpy.init(args=[])
        self._rclpy = rclpy
        self.node = Node("record_job_monitor")
        self.loop = NodeLoop(self.node)
        self.ends: dict[int, EpisodeNotice] = {}
        self.starts: dict[int, EpisodeNotice] = {}
        self._parse = EpisodeNotice.from_json
        self.loop.subscribe(String, "episode", qos.EVENTS, self._on)

    def _on(self, msg):
        n = self._parse(msg.data)
        (self.starts if n.event == "start" else self.ends)[n.index] = n
        if n.event == "end":
            ex = n.extra
            print(f"  demo {n.index:3d}  {n.outcome:8s}  {ex.get('ticks', 0) * 1e-3:6.2f} s sim  "
                  f"{ex.get('wall_s', 0):6.2f} s wall  RTF {ex.get('real_time_factor', 0):5.2f}"
                  + ("" if n.deterministic else "  NON-DETERMINISTIC"), flush=True)

    def spin(self, seconds: float):
        """Take notices for ``seconds``. Ctrl-C or SIGTERM (rclpy's handler shuts the context
        down, and the next wait raises ExternalShutdownException) raises KeyboardInterrupt."""
        from rclpy.executors import ExternalShutdownException

        end = time.monotonic() + seconds
        try:
            while time.monotonic() < end:
                self.loop.spin_once(min(0.05, max(0.0, end - time.monotonic())))
        except ExternalShutdownException:
            raise KeyboardInterrupt("the job was stopped") from None

    def close(self):
        self.loop.destroy()
        self.node.destroy_node()
        self._rclpy.try_shutdown()
        # try_shutdown leaves rclpy's SIGINT/SIGTERM handlers in place, and with no context
        # left they swallow the signal: a job that went on to its trial graphs could not be
        # stopped by `kill` (session 18). Back to the process's own handlers.
        from rclpy.signals import uninstall_signal_handlers
        uninstall_signal_handlers()


#: The highest domain whose Fast DDS ports (7400 + 250 d and up) stay below Linux's ephemeral
#: ports (32768 on): docs/multihost.md.
MAX_SAFE_DOMAIN = 101
#: Domains a job may take after its own, one per trial graph (ball-in-box: one per method, 8;
#: pouring: 4): a domain picked for the job leaves room for them below MAX_SAFE_DOMAIN.
TRIAL_DOMAINS = 10


def ensure_domain_id(env=os.environ, pid: int | None = None) -> int:
    """The domain a simulated rig runs in: ``ROS_DOMAIN_ID`` if set, else one
    picked from the process id (1..91, room for the trial graphs'
    :func:`trial_domain`) and set, so a job run on a machine with another rig
    in the default domain 0 does not hear it (DESIGN.md §2: one rig per
    domain). A set ``ROS_DOMAIN_ID`` that is not a domain id (``abc``, ``-1``, ``010``, 300)
    raises LaunchError naming it (:func:`lfd_nodes.launch.check_domain_id`)."""
    own = domain_id_from_env(env)
    if own is None:
        pid = os.getpid() if pid is None else pid
        own = 1 + pid % (MAX_SAFE_DOMAIN - TRIAL_DOMAINS)
        env["ROS_DOMAIN_ID"] = str(own)
        print(f"ROS_DOMAIN_ID was not set: this job's rig runs in domain {own}", flush=True)
    return own


def trial_domain(own: int, k: int) -> int:
    """The domain of a job's ``k``-th trial graph (k = 0, 1, ...): the ids after the job's own,
    ``own + 1 + k``, wrapped past :data:`MAX_SAFE_DOMAIN` to 1 (a job set to domain 100 put its
    graphs at 101..109, whose ports meet the ephemeral range); never ``own`` for k < 100."""
    if not 0 <= k < MAX_SAFE_DOMAIN - 1:
        raise ValueError(f"trial graph index {k} out of 0..{MAX_SAFE_DOMAIN - 2}")
    return (own + k) % MAX_SAFE_DOMAIN + 1


def record(rig: str, out: Path, *, episodes: int, seed: int, pacing: str, duration_s: float | None,
           initial_conditions: list | None = None, splits: list | None = None,
           extra_sim: dict | None = None, extra_teacher: dict | None = None,
           extra_filter: dict | None = None, extra_nodes: list | None = None,
           log_dir: Path | None = None, timeout_s: float = 3600.0) -> dict:
    """Record ``episodes`` demonstrations into ``out``; returns the summary dict.

    ``extra_sim``, ``extra_teacher`` and ``extra_filter`` are parameters added
    to the ``sim``, ``haptic`` and ``ft_filter`` nodes (e.g.
    ``extra_filter={"filter": "thesis"}``). ``extra_nodes``: ``(NodeSpec,
    [topics])`` pairs, more nodes that, like ``ft_filter``, subscribe
    ``joint_states`` and ``episode``; the recorder also records their
    ``topics`` and the sim waits until it has subscribed them (e.g. a second
    ``ft_filter`` with another design, its output remapped).
    """
    out = Path(out)
    if not (isinstance(episodes, int) and episodes >= 1):
        # the sim reads 0 as one endless episode: a job asking for none would never end
        raise LaunchError(f"episodes must be a whole number >= 1, got {episodes!r}")
    if out.exists() and not out.is_dir():
        raise LaunchError(f"{out} is a file, not a folder for the bags")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise LaunchError(f"cannot make the dataset folder {out}: {e.strerror or e}") from None
    existing = sorted(out.glob("*.mcap"))
    if existing:
        raise LaunchError(f"{out} already holds {len(existing)} bag(s); choose a new folder "
                          "(recorded data is never overwritten)")
    log_dir = Path(log_dir or out / "logs")
    teachers = TEACHERS.get(rig, ["haptic"])
    extra_nodes = list(extra_nodes or [])
    extra_topics = [t for _, ts in extra_nodes for t in ts]
    cfg = load_config(rig)
    # Wait for every node and this job's monitor, so no notice or tick is missed.
    sim_params = dict(episodes=episodes, seed=seed, pacing=pacing,
                      wait_for_subscribers=1 + len(teachers) + len(extra_nodes),
                      wait_for_episode_subscribers=2 + len(teachers) + len(extra_nodes),
                      wait_for_topics=json.dumps({**{t: 2 for t in WATCHED.get(rig, []) + RELAYED.get(rig, [])},
                                                  **{t: 1 for t in extra_topics}}),
                      wait_for_commands=pacing == "lockstep", on_finish="exit")
    if duration_s is not None:
        sim_params["episode_duration_s"] = float(duration_s)
    if initial_conditions:
        sim_params["initial_conditions"] = json.dumps(initial_conditions)
    if splits:
        sim_params["splits"] = json.dumps(splits)
    sim_params.update(extra_sim or {})
    ensure_domain_id()
    run_config = {"rig": rig, "config": cfg, "sim": sim_params, "teacher": extra_teacher or {}}
    if extra_filter:
        run_config["ft_filter"] = extra_filter
    if extra_nodes:
        run_config["extra_nodes"] = [{"node": n.node, "name": n.name, "params": n.params,
                                      "remaps": n.remaps} for n, _ in extra_nodes]
    recorder_params = {"output_dir": str(out), "config_json": json.dumps(run_config, sort_keys=True)}
    from lfd_nodes.nodes.recorder import DEFAULT_TOPICS

    recorded = list(cfg.get("recorder", {}).get("topics", DEFAULT_TOPICS))
    if extra_topics:
        recorded += extra_topics
        recorder_params["topics"] = recorded
    waits = answer_waits(rig, recorded, cfg)
    t0 = time.monotonic()
    specs = [NodeSpec("recorder", params=recorder_params)]
    for t in teachers:
        params = {"haptic": extra_teacher, "partner": extra_teacher, "ft_filter": extra_filter}.get(t) or {}
        specs.append(NodeSpec(t, params={**waits[t], **params}))
    specs += [spec for spec, _ in extra_nodes]
    monitor = run_episodes(rig, specs, NodeSpec("sim", params=sim_params), log_dir=log_dir,
                           timeout_s=timeout_s, what="recording")
    return summarize(out, monitor, time.monotonic() - t0, pacing)


def run_episodes(rig: str, nodes, sim: NodeSpec, *, log_dir: Path, timeout_s: float,
                 what: str) -> EpisodeMonitor:
    """Start ``nodes`` then ``sim`` as one graph, follow the episode notices
    until the sim has run its episodes and exited, stop every node, and return
    the monitor (its ``starts``/``ends`` notices). Raises LaunchError naming a
    node that failed, or when ``what`` takes longer than ``timeout_s``, and before starting
    anything when ``sim`` is given no episodes (the sim reads ``episodes`` 0 as one endless
    episode: a job with nothing to run would never end)."""
    episodes = sim.params.get("episodes")
    if episodes is not None and not episodes >= 1:
        raise LaunchError(f"{what}: no episodes to run (episodes={episodes!r}); nothing started")
    t0 = time.monotonic()
    with Graph(rig, log_dir=log_dir) as graph:
        monitor = EpisodeMonitor()
        try:
            for spec in nodes:
                graph.start(spec)
            graph.start(sim)
            while graph.alive("sim"):
                monitor.spin(0.2)
                graph.check_running()
                if time.monotonic() - t0 > timeout_s:
                    raise LaunchError(f"{what} did not finish within {timeout_s} s")
            rc = graph.wait("sim")
            if rc != 0:
                raise LaunchError(f"sim exited with code {rc}" + graph._tail("sim"))
            monitor.spin(1.0)  # last notices; the recorder finishes on settle
            codes = graph.stop()
        finally:
            monitor.close()
    bad = {n: c for n, c in codes.items() if c not in (0, -2)}
    if bad:
        raise LaunchError(f"nodes exited with errors: {bad}; logs in {log_dir}")
    return monitor


def unanswered_ticks(counts: dict) -> int:
    """Raw sensor ticks of a bag without their compensated wrench: the filter answers every
    ``ft_sensor/raw`` tick once (``nodes/ft_filter.py``), but the sim does not count its output,
    so neither the recorder's losses nor the sequence gaps see one it never sent (session 19:
    ``data/table_assembly/s18/demo_000.mcap`` lacked 68 with "0 lost" reported)."""
    def count(suffix):
        return next((n for t, n in counts.items() if t.endswith(suffix)), None)
    raw, compensated = count(topics.FT_RAW), count(topics.FT_COMPENSATED)
    return max(0, raw - compensated) if raw is not None and compensated is not None else 0


def summarize(out: Path, monitor: EpisodeMonitor, wall_s: float, pacing: str) -> dict:
    from lfd_nodes.bag.reader import open_bag

    bags = sorted(out.glob("*.mcap"))
    demos, messages, losses, problems = [], 0, 0, []
    for path in bags:
        bag = open_bag(path)
        meta = bag.metadata.get("lfd_demo", {})
        counts = {t: info.count for t, info in bag.topics.items()}
        lost = json.loads(meta.get("losses", "{}")) if meta else {}
        n_lost = sum(lost.get("unrecorded", {}).values()) + sum(lost.get("sequence_gaps", {}).values())
        n_lost += unanswered_ticks(counts)
        messages += sum(counts.values())
        losses += n_lost
        demos.append({"bag": path.name, "messages": sum(counts.values()), "lost": n_lost,
                      "outcome": meta.get("outcome", "")})
        if not meta:
            problems.append(f"{path.name}: no lfd_demo metadata")
        if pacing == "lockstep" and not lost.get("deterministic", False):
            problems.append(f"{path.name}: marked non-deterministic")
    missing = sorted(set(monitor.ends) - {int(p.stem.split("_")[-1]) for p in bags if p.stem.split("_")[-1].isdigit()})
    if missing:
        problems.append(f"no bag for episode(s) {missing}")
    sim_s = sum(n.extra.get("ticks", 0) for n in monitor.ends.values()) * 1e-3
    ep_wall = sum(n.extra.get("wall_s", 0) for n in monitor.ends.values())
    summary = {"folder": str(out), "demos": len(bags), "messages": messages, "losses": losses,
               "sim_s": round(sim_s, 3), "episode_wall_s": round(ep_wall, 3),
               "real_time_factor": round(sim_s / ep_wall, 3) if ep_wall else None,
               "job_wall_s": round(wall_s, 1), "problems": problems, "bags": demos}
    return summary


def main(argv=None) -> int:
    from lfd_nodes.jobs.cli import count, folder_to_write, positive_float

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rig", required=True, choices=list(TEACHERS))
    ap.add_argument("--out", required=True, type=folder_to_write)
    ap.add_argument("--episodes", type=count(1), default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pacing", choices=["realtime", "lockstep"], default="lockstep")
    ap.add_argument("--duration", type=positive_float, default=None, help="episode cap, s of sim time")
    a = ap.parse_args(argv)
    try:
        domain_id_from_env(os.environ)
    except LaunchError as e:
        print(f"record: {e}", file=sys.stderr)
        return 2
    print(f"recording {a.episodes} {a.rig} demonstration(s) ({a.pacing}, seed {a.seed}) into {a.out}",
          flush=True)
    try:
        s = record(a.rig, a.out, episodes=a.episodes, seed=a.seed, pacing=a.pacing,
                   duration_s=a.duration)
    except LaunchError as e:
        print(f"record: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"record: interrupted; every node was stopped (the bags so far are in {a.out})",
              file=sys.stderr)
        return 130
    print(f"summary: {s['demos']} demos, {s['messages']} messages, {s['losses']} lost, "
          f"{s['sim_s']:.1f} s of sim time in {s['episode_wall_s']:.1f} s "
          f"(real-time factor {s['real_time_factor']}), job {s['job_wall_s']} s")
    (a.out / "summary.json").write_text(json.dumps(s, indent=2))
    for p in s["problems"]:
        print(f"problem: {p}", file=sys.stderr)
    return 1 if s["problems"] or s["losses"] else 0


if __name__ == "__main__":
    sys.exit(main())
