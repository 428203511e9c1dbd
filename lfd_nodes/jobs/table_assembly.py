"""The table-assembly job (thesis §1.4.3, §5.3): record, learn, reproduce, report.

``python -m lfd_nodes.jobs.table_assembly [--name NAME] [--seed S] [--demos 16] [--trials 3]``
(what ``scripts/lfd.sh table_assembly`` runs). ``--dataset DIR`` skips the
recording and learns from an existing dataset; ``--models DIR`` also skips
the learning; ``--report-only`` (with both) skips the trials too and makes the
report of the trial bags already under ``--results`` again.

1. Tool calibration (the table top on the sensor) unless
   ``data/calibration/table_assembly.json`` exists.
2. The dataset through the real graph (``sim``, ``ft_filter``, ``partner``
   in ``role:=demonstration``, ``recorder``), lockstep, seeded: ``--demos``
   demonstrations (16: four per leg, §5.3.1), leg ``i % 4``, operator
   profiles cycled, every one ``train``. The arm is in gravity-compensation
   mode (no ``controller``: nothing publishes ``robot/wrench_command``).
3. Learning (:mod:`lfd_nodes.jobs.learn_table`): MI selection, PGMM (5
   components, robot + leg frames), WLS + nearest-SPSD stiffness and the
   inverse-covariance estimate; the full model and the force-only and
   leg-only ablations.
4. Reproduction (:func:`run_reproduction`): the graph with person 1 alone
   (``partner`` in ``role:=reproduction``) and the ``controller`` in
   ``impedance`` mode in the teacher's place (its leg-frame gate
   ``--leg-gate``, default 0.999; 1.0 = off, recorded in each bag's run
   config); ``--trials`` trials of each leg
   and of each unseen situation (§5.3.2: the leg pushed at the centre of
   the table; a leg in a thread tilted so it cannot be screwed) with the
   full model, and the unseen situations (plus one trial per leg) with each
   ablation. Every trial is a bag in ``results/table_assembly/trials/<model>/``.
5. Evaluation and report (:mod:`lfd_nodes.eval.table_assembly`):
   ``results/table_assembly/report.md``, ``summary.json``, figures.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from lfd_nodes.control.impedance_policy import DEFAULT_LEG_GATE as LEG_GATE, PolicyLimits
from lfd_nodes.eval.report import write_summary
from lfd_nodes.launch import ROOT, LaunchError, NodeSpec, load_config

RIG = "table_assembly"
DEMOS = 16                  # §5.3.1: "sixteen demonstrations (four ... for each of the legs)"
TRIALS = 3
DEMO_CAP_S = 45.0           # s of sim time per demonstration (a demonstration takes ~20 s)
TRIAL_CAP_S = 40.0          # s of sim time per trial
PROFILES = ("steady", "quick", "hesitant")
UNSEEN = ("centre", "tilted")
TRIAL_TOPICS = ["joint_states", "ft_sensor/compensated", "robot/wrench_command", "partner/wrench",
                "mocap/leg", "task/table", "task/leg", "task/assembly", "task/events", "episode"]


def dataset_plan(demos: int = DEMOS):
    """Initial conditions, splits and episode extras of the demonstrations, in order."""
    if demos < 4:
        raise ValueError(f"demos must be >= 4 (one per leg), got {demos}")
    ics = [{"leg": i % 4} for i in range(demos)]
    extras = [_extra("assemble", i % 4, PROFILES[(i // 4) % len(PROFILES)]) for i in range(demos)]
    return ics, ["train"] * demos, extras


def trial_plan(trials: int, *, legs=(0, 1, 2, 3), unseen=UNSEEN, legs_trials: int | None = None):
    """(initial conditions, extras) of a set of trials: each leg ``legs_trials`` times
    (default ``trials``), then each unseen situation ``trials`` times (the centre push on
    leg 0's turn, the tilted leg at thread ``k % 4``)."""
    ics, extras = [], []
    for k in range(trials if legs_trials is None else legs_trials):
        for leg in legs:
            ics.append({"leg": leg})
            extras.append(_extra("assemble", leg, PROFILES[k % len(PROFILES)]))
    for scenario in unseen:
        for k in range(trials):
            leg = (k + (1 if scenario == "tilted" else 0)) % 4
            ics.append({"leg": leg})
            extras.append(_extra(scenario, leg, PROFILES[k % len(PROFILES)]))
    return ics, extras


def _extra(scenario, leg, profile):
    """An episode's extra: the partner reads ``scenario``; the recorder keeps ``task_parameter``."""
    return {"scenario": scenario, "operator_profile": profile,
            "task_parameter": {"scenario": scenario, "leg": leg}}


#: What each node of this rig reads before its first answer, for the sim's start waits: the
#: partner watches task/...; ft_filter takes the raw wrench; the controller the compensated one
#: and mocap/leg (its publisher exists before the run, Rig.extras); every one joint_states and
#: the episode notices. A recorder reads what it records.
READS = {"ft_filter": ("joint_states", "episode", "ft_sensor/raw"),
         "partner": ("joint_states", "episode", "task/leg", "task/assembly"),
         "controller": ("joint_states", "episode", "ft_sensor/compensated", "mocap/leg")}
WAITED_TOPICS = ("task/leg", "task/assembly", "ft_sensor/raw", "ft_sensor/compensated", "mocap/leg")


def start_waits(nodes, recorded=()) -> dict:
    """The sim's start waits for a graph of ``nodes`` (and a recorder of ``recorded`` topics, if
    any): ``wait_for_subscribers`` (joint_states), ``wait_for_episode_subscribers`` and
    ``wait_for_topics`` (JSON), each the number of those nodes that read it (:data:`READS`), so
    the first tick goes out only once every reader has matched it."""
    reads = [t for n in nodes for t in READS.get(n, ())] + [t.lstrip("/") for t in recorded]
    count = reads.count
    return {"wait_for_subscribers": count("joint_states"), "wait_for_episode_subscribers": count("episode"),
            "wait_for_topics": json.dumps({t: count(t) for t in WAITED_TOPICS if count(t)})}


def _wait_topics(*, controller: bool) -> str:
    """The sim's ``wait_for_topics`` in the job's graphs: demonstrations (ft_filter, the partner,
    the recorder of the config's topics) and trials (the controller too, the recorder of
    :data:`TRIAL_TOPICS`, which lacks the raw wrench)."""
    if controller:
        return start_waits(("ft_filter", "partner", "controller"), TRIAL_TOPICS)["wait_for_topics"]
    return start_waits(("ft_filter", "partner"), load_config(RIG)["recorder"]["topics"])["wait_for_topics"]


def ensure_calibration() -> Path:
    from lfd_nodes.jobs.ball_in_box import ensure_calibration as ensure

    return ensure(RIG)


def record_dataset(out: Path, *, demos: int, seed: int, cap_s: float = DEMO_CAP_S) -> dict:
    from lfd_nodes.jobs.record import record

    ics, splits, extras = dataset_plan(demos)
    return record(RIG, out, episodes=len(ics), seed=seed, pacing="lockstep", duration_s=cap_s,
                  initial_conditions=ics, splits=splits,
                  extra_sim={"episode_extras": json.dumps(extras),
                             "wait_for_topics": _wait_topics(controller=False),
                             # named, not "auto": auto takes the inputs that have a publisher when
                             # the run starts, which races the people's discovery
                             "lockstep_inputs": json.dumps(["partner_wrench", "teacher_wrench"])},
                  extra_teacher={"role": "demonstration"})


def run_reproduction(out: Path, model: Path, initial_conditions, extras, *, seed: int,
                     cap_s: float = TRIAL_CAP_S, timeout_s: float = 7200.0, first_index: int = 0,
                     leg_gate: float = LEG_GATE) -> dict:
    """One graph: ``recorder``, ``ft_filter``, ``partner`` (person 1 alone), ``controller``
    (impedance, ``model``, its leg-frame gate ``leg_gate``) and ``sim`` in lockstep with one
    episode per initial condition."""
    from lfd_nodes.jobs.record import ensure_domain_id, run_episodes, summarize

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if list(out.glob("*.mcap")):
        raise LaunchError(f"{out} already holds trial bags; choose a new folder")
    ensure_calibration()
    ensure_domain_id()
    sim_params = dict(episodes=len(initial_conditions), seed=seed, pacing="lockstep",
                      episode_duration_s=float(cap_s), initial_conditions=json.dumps(initial_conditions),
                      splits=json.dumps(["test"]), episode_extras=json.dumps(extras),
                      # joint_states: recorder, ft_filter, partner, controller
                      wait_for_subscribers=4, wait_for_episode_subscribers=5,
                      wait_for_topics=_wait_topics(controller=True), wait_for_commands=True,
                      # named inputs: wait_for_commands then waits for their publishers (with
                      # "auto" a controller discovered late lost the first ticks' commands)
                      lockstep_inputs=json.dumps(["wrench_command", "partner_wrench"]),
                      on_finish="exit", first_index=int(first_index))
    run_config = {"rig": RIG, "config": load_config(RIG), "sim": sim_params, "model": str(model),
                  "controller": {"leg_gate": float(leg_gate)}}
    t0 = time.monotonic()
    recorder = NodeSpec("recorder", params={
        "output_dir": str(out), "topics": TRIAL_TOPICS, "name_template": "trial_{index:03d}.mcap",
        "config_json": json.dumps(run_config, sort_keys=True, default=str)})
    actors = [NodeSpec("partner", params={"role": "reproduction",  # its wrench: sim + recorder
                                          "wait_for_topics": json.dumps({"partner/wrench": 2})}),
              NodeSpec("controller", params={"mode": "impedance", "model": str(model), "leg_gate": float(leg_gate),
                                               "wait_for_subscribers": 2})]  # its commands: sim + recorder
    # the filter answers once the controller and the recorder have matched its output
    # (lfd_nodes.nodes.runtime.wait_for_matched_subscribers: under load a trial lost its first three)
    monitor = run_episodes(RIG, [recorder, NodeSpec("ft_filter", params={"wait_for_subscribers": 2}), *actors],
                           NodeSpec("sim", params=sim_params), log_dir=out / "logs",
                           timeout_s=timeout_s, what="trials")
    return summarize(out, monitor, time.monotonic() - t0, "lockstep")


def report_only(a) -> int:
    """``--report-only``: the report of trial bags already recorded (after a change to the
    evaluation). The runs' figures (bags, losses, real-time factor), the timing and — unless
    ``--leg-gate`` is given — the leg-frame gate the replays use are taken from the previous
    ``summary.json`` when there is one."""
    from lfd_nodes.bag.errors import BagError
    from lfd_nodes.eval.table_assembly_report import evaluate

    if a.dataset is None or a.models is None:
        print("table_assembly: --report-only needs --dataset and --models", file=sys.stderr)
        return 2
    trials_root = a.results / "trials"
    missing = [p for p in (a.dataset, a.models / "learn_summary.json", trials_root) if not p.exists()]
    if missing:
        print(f"table_assembly: --report-only: not found: {', '.join(map(str, missing))}", file=sys.stderr)
        return 1
    previous = a.results / "summary.json"
    try:
        old = json.loads(previous.read_text()) if previous.is_file() else {}
        if not isinstance(old, dict):
            raise ValueError("not a JSON object")
        # the replays must run the policy the trials ran: the previous report's gate unless told otherwise
        gate = a.leg_gate if a.leg_gate is not None else float(old.get("leg_gate", LEG_GATE))
    except ValueError as e:           # JSONDecodeError is a ValueError
        print(f"table_assembly: --report-only: {previous} cannot be read ({type(e).__name__}: {e}); it holds the "
              "previous run's settings (leg_gate, runs): fix it or move it away", file=sys.stderr)
        return 1
    try:
        summary = evaluate(a.dataset, a.models, trials_root, a.results, runs=old.get("runs"), leg_gate=gate)
    except (BagError, ValueError, OSError) as e:      # a bad bag, model file or dataset, named
        print(f"table_assembly: {e}", file=sys.stderr)
        return 1
    if "timing" in old:
        summary["timing"] = old["timing"]
    write_summary(previous, summary, default=str)
    print(f"report: {a.results / 'report.md'}")
    return 0


def check_inputs(a) -> None:
    """``--dataset`` (a folder of bags) and ``--models`` (the three variants' files) checked before
    anything runs (but with ``--report-only``); LaunchError naming what is missing. (A missing dataset used to stop the job with
    a traceback after the calibration; missing models, inside the first trial graph.)"""
    from lfd_nodes.bag.dataset import DatasetError, dataset_bags
    from lfd_nodes.jobs.learn_table import VARIANTS

    if a.report_only:
        return   # report_only names what it needs (dataset, models' summary, trials) itself
    if a.dataset is not None:
        try:
            dataset_bags(a.dataset)
        except DatasetError as e:
            raise LaunchError(f"--dataset {e}") from None
    if a.models is not None:
        if not a.models.is_dir():
            raise LaunchError(f"--models {a.models}: no such models folder")
        missing = [f"{v}.npz" for v in VARIANTS if not (a.models / f"{v}.npz").is_file()]
        if missing:
            raise LaunchError(f"--models {a.models}: no {', '.join(missing)} (learn them with "
                              f"scripts/learn.sh table_assembly DATASET --out {a.models})")


def main(argv=None) -> int:
    import os

    from lfd_nodes.bag.errors import BagError
    from lfd_nodes.jobs.cli import count, dataset_name, folder_to_write
    from lfd_nodes.jobs.learn_table import learn_table
    from lfd_nodes.launch import domain_id_from_env

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--name", type=dataset_name, default=time.strftime("%Y%m%d-%H%M%S"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--demos", type=count(4), default=None, help=f"default {DEMOS} (at least one per leg)")
    ap.add_argument("--trials", type=count(1), default=TRIALS)
    ap.add_argument("--ablation-leg-trials", type=count(0), default=1,
                    help="assembly trials per leg for each ablation (the unseen situations get --trials)")
    ap.add_argument("--dataset", type=Path, default=None, help="learn from this dataset (skip recording)")
    ap.add_argument("--models", type=Path, default=None, help="use these models (skip learning)")
    ap.add_argument("--results", type=folder_to_write, default=ROOT / "results" / RIG)
    ap.add_argument("--report-only", action="store_true",
                    help="no trials: evaluate the trial bags already under RESULTS/trials again (needs "
                         "--dataset and --models) and rewrite the report")
    ap.add_argument("--leg-gate", type=float, default=None,
                    help=f"the controller's leg-frame gate, a chi-square quantile (1.0 = off: Eq. (5.2) alone; "
                         f"default {LEG_GATE}, with --report-only the one of the previous report)")
    a = ap.parse_args(argv)
    try:
        PolicyLimits(leg_gate=LEG_GATE if a.leg_gate is None else a.leg_gate)   # the policy's own rule
    except ValueError as e:
        ap.error(f"--leg-gate: {e}")
    if a.demos is not None and a.dataset is not None:
        ap.error("--demos shapes a recording, and with --dataset nothing is recorded")
    a.demos = DEMOS if a.demos is None else a.demos
    try:
        domain_id_from_env(os.environ)
        check_inputs(a)
    except LaunchError as e:
        print(f"table_assembly: {e}", file=sys.stderr)
        return 2
    if a.report_only:
        return report_only(a)
    a.leg_gate = LEG_GATE if a.leg_gate is None else a.leg_gate
    t_start = time.monotonic()
    timing = {}
    try:
        ensure_calibration()
        dataset = a.dataset or ROOT / "data" / RIG / a.name
        if a.dataset is None:
            print(f"recording {a.demos} table-assembly demonstrations (lockstep, seed {a.seed}) into "
                  f"{dataset}", flush=True)
            t = time.monotonic()
            s = record_dataset(dataset, demos=a.demos, seed=a.seed)
            timing["record_s"] = round(time.monotonic() - t, 1)
            (dataset / "summary.json").write_text(json.dumps(s, indent=2))
            if s["problems"] or s["losses"]:
                for p in s["problems"]:
                    print(f"problem: {p}", file=sys.stderr)
                return 1
        models = a.models or ROOT / "models" / RIG / dataset.name
        if a.models is None:
            t = time.monotonic()
            learn_table(dataset, models, seed=a.seed)
            timing["learn_s"] = round(time.monotonic() - t, 1)
        trials_root = a.results / "trials"
        runs = {}
        plans = {"full": trial_plan(a.trials),
                 "force_only": trial_plan(a.trials, legs_trials=a.ablation_leg_trials),
                 "leg_only": trial_plan(a.trials, legs_trials=a.ablation_leg_trials)}
        for name, (ics, extras) in plans.items():
            print(f"reproduction with the {name} model: {len(ics)} trials", flush=True)
            t = time.monotonic()
            runs[name] = run_reproduction(trials_root / name, models / f"{name}.npz", ics, extras,
                                          seed=10_000 + a.seed, leg_gate=a.leg_gate)
            timing[f"trials_{name}_s"] = round(time.monotonic() - t, 1)
        from lfd_nodes.eval.table_assembly_report import evaluate

        t = time.monotonic()
        summary = evaluate(dataset, models, trials_root, a.results, runs=runs, leg_gate=a.leg_gate)
        timing["evaluate_s"] = round(time.monotonic() - t, 1)
        timing["total_s"] = round(time.monotonic() - t_start, 1)
        summary["timing"] = timing
        write_summary(a.results / "summary.json", summary, default=str)
        print(f"report: {a.results / 'report.md'}; timing {timing}")
    except (LaunchError, ValueError, BagError) as e:     # BagError: DatasetError too
        print(f"table_assembly: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    from lfd_nodes.jobs.cli import exit_code

    sys.exit(exit_code(main, "table_assembly"))
