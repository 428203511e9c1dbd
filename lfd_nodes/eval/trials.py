"""Evaluation trials through the real graph, their outcomes and statistics (issue 5 item 3).

:func:`run_trials` starts ONE graph per method — ``recorder``, ``ft_filter``,
the method's actor (:mod:`lfd_nodes.eval.methods`) and ``sim`` in lockstep
with N episodes — exactly as :func:`lfd_nodes.jobs.record.record` records a
dataset, with the actor in the teacher's place; the controller resets on
each episode notice. Every trial is a bag (``trial_000.mcap`` ...).

:func:`trial_outcome` reads one trial bag: success (the ``lfd_demo``
outcome and a ``ball_out`` event), the time to success (sim seconds from the
episode's first tick to the tick the ball left), and where the ball was when
a failed trial stopped (``task/ball_in_box``, ground truth that the
evaluation may read and the controller never does). :func:`method_statistics`
reduces a method's trials: success rate, median and spread of the times
(failures count as "not within the cap": the median is over all trials
with failures at +inf, so a method that fails half its trials has an
infinite median), per start.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from lfd_nodes.launch import LaunchError, NodeSpec, load_config

TRIAL_TOPICS = ["joint_states", "ft_sensor/compensated", "robot/joint_command", "task/ball",
                "task/ball_in_box", "task/events", "episode"]


@dataclass(frozen=True)
class TrialOutcome:
    """One trial, from its bag.

    Attributes
    ----------
    bag : file name.
    index : episode index.
    start : start label (``"p3"`` for predefined position 3, ``"r07"`` for random start 7).
    seed : episode seed.
    success : ball out through the hole within the cap.
    time_s : sim seconds to success, or None.
    duration_s : sim seconds the trial ran.
    ball_uv_end : (u, v) of the ball when the trial stopped, m (box frame), or None.
    zone : where a failed trial's ball was at the end (:func:`ball_zone`), "" on success.
    deterministic : no lockstep wait timed out.
    hole_passes : times the ball rolled over the hole along the hole wall without going
        out (:func:`passes_over_the_hole`, the "surpassing" of thesis §4.3.3.2).
    """

    bag: str
    index: int
    start: str
    seed: int
    success: bool
    time_s: float | None
    duration_s: float
    ball_uv_end: tuple | None
    zone: str
    deterministic: bool
    hole_passes: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


def ball_zone(u: float, v: float) -> str:
    """Coarse place of the ball on the floor (m, box frame; the hole is at u = 0 on the +v wall).

    ``hole_wall`` — against the hole wall (v within 1.5 ball radii of the
    wall rest), the state the teacher's ``along_wall`` phase works in and in
    which the same torques call for different actions (aliased: resting
    there at the end of ``to_wall`` vs. rolling along it); ``corner`` — at a
    hole-wall corner; ``far_wall`` — against the opposite wall; ``interior``.
    """
    from lfd_nodes.sim.ball_in_box import BALL_RADIUS, FLOOR_HALF

    rest_v = FLOOR_HALF[1] - BALL_RADIUS
    if v > rest_v - 1.5 * BALL_RADIUS:
        return "corner" if abs(u) > FLOOR_HALF[0] - 2.5 * BALL_RADIUS else "hole_wall"
    if v < -rest_v + 1.5 * BALL_RADIUS:
        return "far_wall"
    return "interior"


def passes_over_the_hole(uv) -> int:
    """Passes over the hole in a (N, 2+) series of ball positions (u, v, ...), m, box frame.

    A pass: the ball against the hole wall (within 4 mm of its rest there) enters the hole's
    span (|u| < the opening's half width) from one side and leaves it on the other, still
    against the wall (not out) — the "surpassing" of thesis §4.3.3.2."""
    from lfd_nodes.sim.ball_in_box import BALL_RADIUS, FLOOR_HALF, HOLE_HALF_WIDTH

    uv = np.asarray(uv, dtype=float)
    if uv.ndim != 2 or uv.shape[0] == 0:
        return 0
    rest_v, near = FLOOR_HALF[1] - BALL_RADIUS, 0.004
    u, v = uv[:, 0], uv[:, 1]
    zone = (v > rest_v - near) & (np.abs(u) < HOLE_HALF_WIDTH)
    count, k, n = 0, 0, len(u)
    while k < n:
        if zone[k]:
            j = k
            while j < n and zone[j]:
                j += 1
            if 0 < k and j < n and np.sign(u[k - 1]) != np.sign(u[j]) and v[j] < rest_v + near:
                count += 1
            k = j
        k += 1
    return count


def start_label(initial_condition) -> str:
    ic = initial_condition or {}
    if isinstance(ic.get("position"), int):
        return f"p{ic['position']}"
    if "label" in ic:
        return str(ic["label"])
    return "random"


def trial_outcome(path, start: str | None = None) -> TrialOutcome:
    """Parse one trial bag (see the module notes)."""
    from lfd_nodes.bag.reader import open_bag

    path = Path(path)
    bag = open_bag(path)
    meta = bag.metadata.get("lfd_demo", {})
    if not meta:
        raise ValueError(f"{path}: no lfd_demo metadata: not a trial bag")
    start_ns, end_ns = int(meta["start_ns"]), int(meta["end_ns"])
    ic = json.loads(meta.get("initial_condition", "null")) or {}
    label = start or (f"p{ic['ball_position']}" if isinstance(ic.get("ball_position"), int) else "random")
    out_ns, uv = None, []
    topics = set(bag.topics)
    want = [t for t in ("/task/events", "/task/ball_in_box") if t in topics]
    for m in bag.decoded(want):
        if m.topic == "/task/events":
            ev = json.loads(m.data.data)
            if ev.get("event") == "ball_out" and out_ns is None:
                out_ns = m.log_time_ns
        else:
            uv.append((float(m.data.point.x), float(m.data.point.y)))
    last_uv = uv[-1] if uv else None
    success = meta.get("outcome") == "success" and (out_ns is not None or "/task/events" not in topics)
    time_s = (end_ns - start_ns) * 1e-9 if success else None
    losses = json.loads(meta.get("losses", "{}"))
    return TrialOutcome(bag=path.name, index=int(meta.get("index", -1)), start=label,
                        seed=int(meta.get("seed", 0)), success=bool(success),
                        time_s=None if time_s is None else round(time_s, 3),
                        duration_s=round((end_ns - start_ns) * 1e-9, 3),
                        ball_uv_end=last_uv, zone="" if success or last_uv is None else ball_zone(*last_uv),
                        deterministic=bool(losses.get("deterministic", True)),
                        hole_passes=passes_over_the_hole(uv))


def _spread(times: np.ndarray) -> dict:
    if times.size == 0:
        return {"n": 0}
    q1, med, q3 = np.percentile(times, [25, 50, 75])
    return {"n": int(times.size), "median": round(float(med), 3), "q1": round(float(q1), 3),
            "q3": round(float(q3), 3), "min": round(float(times.min()), 3), "max": round(float(times.max()), 3),
            "mean": round(float(times.mean()), 3), "std": round(float(times.std()), 3)}


def censored_median(outcomes) -> float:
    """Median time over all trials with failures at +inf (inf when half or more failed)."""
    t = np.array([o.time_s if o.success else math.inf for o in outcomes], dtype=float)
    return float(np.median(t)) if t.size else math.nan


def method_statistics(outcomes) -> dict:
    """Success rate, times (successes only, and censored median), per start group and position."""
    outcomes = list(outcomes)

    def group(os_):
        ok = [o for o in os_ if o.success]
        times = np.array([o.time_s for o in ok], dtype=float)
        med = censored_median(os_)
        zones = {}
        for o in os_:
            if not o.success:
                zones[o.zone or "unknown"] = zones.get(o.zone or "unknown", 0) + 1
        return {"trials": len(os_), "successes": len(ok),
                "success_rate": round(len(ok) / len(os_), 4) if os_ else None,
                "median_time_s_censored": None if not math.isfinite(med) else round(med, 3),
                "times_of_successes": _spread(times), "failure_zones": zones,
                "passed_the_hole": sum(o.hole_passes > 0 for o in os_),
                "out_after_passing_the_hole": sum(o.hole_passes > 0 and o.success for o in os_)}

    trained = [o for o in outcomes if o.start.startswith("p")]
    overshoot = [o for o in outcomes if o.start.startswith("o")]
    random_ = [o for o in outcomes if not o.start.startswith(("p", "o"))]
    per_position = {}
    for o in trained:
        per_position.setdefault(o.start, []).append(o)
    return {"all": group(outcomes), "trained": group(trained), "random": group(random_),
            "overshoot": group(overshoot),
            "per_position": {k: group(v) for k, v in sorted(per_position.items(), key=lambda kv: int(kv[0][1:]))},
            "non_deterministic": sum(not o.deterministic for o in outcomes)}


def paired_comparison(reference, other, cap_s: float) -> dict:
    """``other`` against ``reference`` trial by trial on the same starts and seeds.

    Both are lists of :class:`TrialOutcome` (or their dicts) of the same plan; a failed trial
    counts as ``cap_s`` (it was not out within the cap, so it ranks behind every success and two
    failures tie). Returns ``{"n", "slower", "faster", "ties", "median_ratio", "wilcoxon_p"}``:
    how many trials ``other`` took longer / shorter, the median of other / reference, and the
    two-sided Wilcoxon signed-rank p-value of the paired differences (None when every pair
    ties). A comparison beside the report's targets, not one of them: the issue's "measurably
    worse" is judged on successes (:func:`lfd_nodes.eval.report.targets`)."""
    from scipy.stats import wilcoxon

    def rows(outcomes):
        return [o if isinstance(o, dict) else o.as_dict() for o in outcomes]

    ref, oth = rows(reference), rows(other)
    if [(r["start"], r["seed"]) for r in ref] != [(o["start"], o["seed"]) for o in oth]:
        raise ValueError("paired_comparison: the two methods' trials are not on the same starts and seeds")

    def time(r):
        return float(r["time_s"]) if r["success"] and r["time_s"] is not None else float(cap_s)

    a = np.array([time(r) for r in ref])
    b = np.array([time(o) for o in oth])
    d = b - a
    out = {"n": int(len(d)), "slower": int((d > 0).sum()), "faster": int((d < 0).sum()),
           "ties": int((d == 0).sum()),
           "median_ratio": round(float(np.median(b / a)), 3) if len(d) and np.all(a > 0) else None,
           "wilcoxon_p": None}
    if np.any(d != 0):
        out["wilcoxon_p"] = float(f"{wilcoxon(b, a).pvalue:.3g}")
    return out


OVERSHOOT_SPEEDS = (0.15, 0.25)   # m/s, the range of the overshoot starts' rolling speed


def evaluation_starts(*, trials_per_position: int = 3, n_random: int = 20, seed: int = 1000,
                      n_overshoot: int = 0):
    """The starts, in order: each trained position ``trials_per_position`` times, then
    ``n_random`` seeded random floor positions (:func:`random_ball_position`: at least one ball
    diameter from every predefined position), labelled ``r00`` ..., then ``n_overshoot``
    overshoot starts ``o00`` ...: the ball at hole-wall position 7 or 8 (alternately, 50 mm
    either side of the hole) already rolling towards the hole at a seeded speed in
    :data:`OVERSHOOT_SPEEDS`. Left alone on the level box such a ball rolls over the hole and on
    to the far corner (0.15 and 0.2 m/s from position 7, the rig without commands: it stops at
    u = -0.09 m; at 0.1 m/s it stops at the hole's edge), so these starts make the situation of
    thesis §4.3.3.2 ("the ball reached and surpassed the hole") happen on purpose; whether the
    policy then gets it out is the recovery the thesis reports. Returns
    ``(initial_conditions, labels)``. Adding overshoot starts leaves the others unchanged (their
    own generator)."""
    from lfd_nodes.sim.ball_in_box import INITIAL_POSITIONS, random_ball_position

    ics, labels = [], []
    for rep in range(trials_per_position):
        for p in range(1, 11):
            ics.append({"position": p})
            labels.append(f"p{p}")
    rng = np.random.default_rng(seed)
    for i in range(n_random):
        u, v = random_ball_position(rng)
        ics.append({"ball_uv": [round(u, 5), round(v, 5)]})
        labels.append(f"r{i:02d}")
    rng_o = np.random.default_rng([seed, 1])
    for i in range(n_overshoot):
        position = 7 if i % 2 == 0 else 8
        u, v = INITIAL_POSITIONS[position]
        speed = float(rng_o.uniform(*OVERSHOOT_SPEEDS))
        ics.append({"ball_uv": [round(u, 5), round(v, 5)],
                    "ball_uv_velocity": [round(-math.copysign(speed, u), 4), 0.0]})
        labels.append(f"o{i:02d}")
    return ics, labels


def run_trials(out, actors, initial_conditions, *, seed: int, cap_s: float, rig: str = "ball_in_box",
               watched_by_actor: bool = False, log_dir=None, timeout_s: float = 7200.0, progress=print,
               topics=None, watched_topic: str = "task/ball", actor_joint_state_subscribers: int = 0,
               extra_sim=None) -> dict:
    """Run one graph with ``len(initial_conditions)`` episodes; returns the job summary.

    Parameters
    ----------
    out : folder for the trial bags (must hold none).
    actors : NodeSpecs of the method (:func:`lfd_nodes.eval.methods.actor_specs`).
    initial_conditions : one per trial.
    seed : episode i has seed ``seed + i`` (the same for every method).
    cap_s : the time cap (sim s).
    watched_by_actor : the actor subscribes ``watched_topic`` (the teacher does).
    topics : recorded topics (default :data:`TRIAL_TOPICS`, the ball-in-box's).
    watched_topic : the ground-truth topic the recorder (and a watching actor) takes.
    actor_joint_state_subscribers : ``joint_states`` subscriptions of the actors
        (the position controller takes q(t)), waited for by the sim.
    extra_sim : more sim parameters (e.g. the pouring rig's ``task_every``).
    """
    from lfd_nodes.jobs.record import answer_waits, run_episodes, summarize

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if list(out.glob("*.mcap")):
        raise LaunchError(f"{out} already holds trial bags; choose a new folder")
    log_dir = Path(log_dir or out / "logs")
    cfg = load_config(rig)
    n_actors = len(actors)
    # A teleoperating teacher answers once the sim and the recorder have matched its commands
    # (jobs.record.answer_waits says why); a controller gets its wait_for_subscribers from
    # eval.methods.
    teacher_wait = answer_waits(rig, topics or TRIAL_TOPICS, cfg)["haptic"]
    actors = [replace(a, params={**teacher_wait, **a.params}) if a.node == "haptic" else a for a in actors]
    from lfd_nodes.jobs.ball_in_box import ensure_calibration
    from lfd_nodes.jobs.record import ensure_domain_id

    ensure_calibration(rig)   # ft_filter needs the tool; made once (~30 s) on a fresh checkout
    ensure_domain_id()
    # joint_states: recorder + ft_filter (+ the haptic teacher, which watches the arm)
    sim_params = dict(episodes=len(initial_conditions), seed=seed, pacing="lockstep",
                      episode_duration_s=float(cap_s), initial_conditions=json.dumps(initial_conditions),
                      splits=json.dumps(["test"]),
                      wait_for_subscribers=2 + (1 if watched_by_actor else 0) + actor_joint_state_subscribers,
                      wait_for_episode_subscribers=3 + n_actors,
                      wait_for_topics=json.dumps({watched_topic: 2 if watched_by_actor else 1}),
                      wait_for_commands=True, on_finish="exit")
    sim_params.update(extra_sim or {})
    run_config = {"rig": rig, "config": cfg, "sim": sim_params,
                  "actors": [{"node": a.node, "params": a.params} for a in actors]}
    t0 = time.monotonic()
    recorder = NodeSpec("recorder", params={
        "output_dir": str(out), "topics": list(topics or TRIAL_TOPICS), "name_template": "trial_{index:03d}.mcap",
        "config_json": json.dumps(run_config, sort_keys=True, default=str)})
    # ft_filter answers only once the compensated wrench's readers we know of have matched it
    # (the recorder, every controller; runtime.wait_for_matched_subscribers says why)
    n_filtered = int("ft_sensor/compensated" in (topics or TRIAL_TOPICS)) + sum(a.node == "controller" for a in actors)
    monitor = run_episodes(rig, [recorder, NodeSpec("ft_filter", params={"wait_for_subscribers": n_filtered}),
                                 *actors],
                           NodeSpec("sim", params=sim_params), log_dir=log_dir,
                           timeout_s=timeout_s, what="trials")
    return summarize(out, monitor, time.monotonic() - t0, "lockstep")


def trials_command(method: str, out, plan_path, model_path=None) -> list:
    """The argv of one method's trial graph as its own process (:func:`main`); the evaluation job
    and ``bench/bench_graph_trial.py`` start graphs with it."""
    import sys

    argv = [sys.executable, "-m", "lfd_nodes.eval.trials", "--method", method, "--out", str(out),
            "--plan", str(plan_path)]
    return argv + (["--model", str(model_path)] if model_path is not None else [])


def main(argv=None) -> int:
    """``python -m lfd_nodes.eval.trials --method M [--model F] --out DIR --plan PLAN.json``:
    one method's trials as one graph (the evaluation job runs several at once, one
    ``ROS_DOMAIN_ID`` each); writes ``DIR/summary.json`` and ``DIR/outcomes.json``."""
    import argparse
    import sys

    from lfd_nodes.eval.methods import actor_specs

    ap = argparse.ArgumentParser(description=main.__doc__.split("\n")[0])
    ap.add_argument("--method", required=True)
    ap.add_argument("--model", default=None)
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--plan", required=True, type=Path,
                    help="JSON: initial_conditions, labels, seed, cap_s (and optionally extra_sim: more sim "
                         "parameters, e.g. command_delay_ticks, for benchmarks)")
    a = ap.parse_args(argv)
    plan = json.loads(a.plan.read_text())
    try:
        s = run_trials(a.out, actor_specs(a.method, a.model), plan["initial_conditions"], seed=plan["seed"],
                       cap_s=plan["cap_s"], watched_by_actor=a.method == "teacher",
                       extra_sim=plan.get("extra_sim"))
    except LaunchError as e:
        print(f"trials {a.method}: {e}", file=sys.stderr)
        return 1
    outcomes = [trial_outcome(a.out / f"trial_{i:03d}.mcap", start=label).as_dict()
                for i, label in enumerate(plan["labels"]) if (a.out / f"trial_{i:03d}.mcap").exists()]
    (a.out / "summary.json").write_text(json.dumps(s, indent=2))
    (a.out / "outcomes.json").write_text(json.dumps(outcomes, indent=2))
    ok = sum(o["success"] for o in outcomes)
    print(f"{a.method}: {ok}/{len(outcomes)} successes, {s['sim_s']} s sim in {s['episode_wall_s']} s "
          f"(RTF {s['real_time_factor']})", flush=True)
    return 0 if len(outcomes) == len(plan["labels"]) and not s["problems"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
