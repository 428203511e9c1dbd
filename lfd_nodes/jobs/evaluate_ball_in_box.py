"""Ball-in-box: learn every method's model, run the trials through the graph, write the report.

``python -m lfd_nodes.jobs.evaluate_ball_in_box DATASET [--results results/ball_in_box]
[--methods teacher,hmm_bic,...] [--trials-per-position 3] [--random 20] [--overshoot 6] [--cap 20]
[--parallel 2] [--states 2:10] [--states-cap 20]``

:func:`run_evaluation` (what the lead's ``lfd_nodes.jobs.ball_in_box.main``
calls after recording or reusing the dataset):

1. models (:func:`lfd_nodes.eval.methods.build_models`): HMM + GMRa by BIC
   over 2..10 states, extended up to 20 when the lowest BIC is at 10 (:func:`lfd_nodes.jobs.learn.bic_sweep`;
   with the 0.5x/2x rate check), HMM with 2 and 8 states,
   GMM + GMR and LWR with the BIC pick's size, all on the ``train`` split;
2. open-loop query data: every learned model on the inputs of the ``query``
   bags, against their recorded commands and against what each model was fitted to (a pose
   model: the demonstrated pose ahead; :func:`lfd_nodes.eval.report.open_loop_query`);
3. trials: for each method ONE graph (``recorder``, ``ft_filter``, the
   actor, ``sim`` in lockstep) with N episodes on the same starts and seeds
   (:func:`lfd_nodes.eval.trials.evaluation_starts`); up to ``parallel``
   graphs at once, each in its own ``ROS_DOMAIN_ID`` and process;
4. ``results_dir``: ``summary.json`` (every number), ``report.md``, PNG figures,
   ``scene.png``, ``trials/<method>/trial_NNN.mcap``.

Budget (issue 5: the whole ``scripts/lfd.sh ball_in_box`` ≤ 60 min on 2 idle cores)
-------------------------------------------------------------------------------
The trials are the job: sim seconds per method measured on f0 (56 trials each, cap 20 s,
2026-12-20): teacher 230, HMM BIC (10 states)/2/8 154/163/188, GMM 232, LWR 276, rules 449, random 1010
(2 702 s); learning takes under a minute, the report about one. A lockstep trial graph runs at a
real-time factor of about 1 at best (1.0-1.27 for one graph, 1.07-1.2 each for two at once, when
the shared host was quiet), so the whole job is ≈ 25-30 min with two graphs at once and ≈ 45 min
with one — when the host is quiet. It was not, in every timed run:

* 2026-12-18 (t0, the test suite beside it): 63.9 min, trials at RTF 0.45-0.55 two at a time;
* 2026-12-20 (f0, idle on our side): 63.6 min, RTF 0.30-0.42 two at once; one graph alone an hour
  later 0.95; the next run that day went from RTF 1.0-1.27 alone to 0.34-0.46 within a minute and
  stayed there (two at once: 0.20-0.28 each), with a CPU micro-benchmark unchanged — the host's
  state, not ours, sets the speed of the latency-bound graphs;
* 2026-12-20 18:49 (f0, from scratch but for the recording, nothing else running, steal 2.4 %):
  63.7 min — learning 1.1, trials 62.3 (2 842 sim s with the 19-state pick, RTF 0.33-0.66);
* 2026-12-20 21:00 (the same, steal 0.6 %): 62.5 min — learning 0.9, trials 61.4 (RTF 0.30-0.83;
  the host ~3× slower from its tenth minute on with steal still below 1 %);
* 2026-12-21 00:04 (the same, after fewer wakes a tick, docs/ball_in_box_learning.md §11; steal
  3.6 %): 61.1 min — learning 1.1, trials 59.7 (RTF 0.36-0.54), every outcome unchanged;
* 2026-12-21 02:17 (the same, no wall pause between episodes and the launch order below, docs §12;
  steal 2.1 %): 46.9 min — learning 1.0, trials 45.6 (RTF 0.46-0.59, the host faster than in the
  runs above), every outcome unchanged; by arithmetic the 00:04 run would have taken ~57.5 min.

So ≤ 60 min holds on this host in its faster states (measured once, 46.9 min) and by arithmetic
in the state of the 00:04 run; in its slowest states seen (RTF 0.2-0.3 two at once) it would not.
Trials already
run with the same plan, dataset and model are reused (``trials/<method>/reuse_key.json``), so a
re-run after a learner change runs only the methods whose model changed. ``--cap``,
``--trials-per-position``, ``--random``, ``--overshoot`` and ``--parallel`` are the knobs.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from lfd_nodes.eval.report import json_default
from lfd_nodes.eval.trials import trials_command
from lfd_nodes.jobs.parallel import run_processes
from lfd_nodes.jobs.record import ensure_domain_id, trial_domain
from lfd_nodes.eval.methods import LABELS, LEARNED, METHODS, build_models
from lfd_nodes.jobs.learn import DEFAULT_STATES_CAP, LearnError, check_start_motion, parse_states

DEFAULT_CAP_S = 20.0
TRIAL_SEED = 5000
# Overshoot starts per method (the ball sent rolling past the hole, eval.trials.evaluation_starts):
# 6 = 3 from each side, which adds 6 x 8 trials (≈ 12 % of the job's trials) to test the recovery of
# thesis §4.3.3.2 — the learned policy's own trials never passed the hole (session-7 measurement).
DEFAULT_OVERSHOOT = 6
# Trial graphs at once by default: 2 (one per core). A lockstep graph at 1 kHz is latency-bound (a
# chain of processes waking each other; ~1.5 cores busy, RTF ~1 at best). On this shared machine its
# speed follows the host's load, not ours: on 2026-12-20 one graph alone ran at RTF 1.0-1.27 for
# 4 minutes and at 0.34-0.46 from the next minute on (fresh graphs too, a CPU micro-benchmark
# unchanged). In the fast state two at once ran at 1.07-1.2 each (session 10), so two double the
# throughput. In the slower states one graph alone did as well as two at once: interleaved
# `bench/bench_graph_trial.py --method random --trials 3 --cap 20 --parallel 1|2` on 2026-12-20
# 18:36-18:48 gave 0.73 / 0.82 alone against 0.64 / 0.78 summed over two at once (docs/
# ball_in_box_learning.md §9). Two stays the default: a large gain when the host is fast, a small
# loss when it is not.
DEFAULT_PARALLEL = 2
# Launch order of the trial graphs, longest expected first (the classic longest-processing-time rule),
# so the two lanes stay busy to the end instead of one long method running alone last with a core idle.
# Expected sim seconds per trial, measured on f0 in the run of 2026-12-21 00:04 (56 trials each, cap
# 20 s, BIC's pick 19 states): random 18.0 (to the cap on most starts), rules 8.0, LWR 6.4, teacher
# 4.1, GMM 4.0, HMM BIC/8/2 3.9/3.4/2.9. Sim seconds, not wall: a method's wall/sim ratio swung
# between runs with the host (1.3-3.4 in two runs), not with the method. With these the two lanes
# end within 3 sim s of each other (random, GMM, HMM 8 | rules, LWR, teacher, BIC, HMM 2); the
# table before (LWR 4.9, BIC 2.7, from a 10-state pick) ordered BIC last, ~30 sim s (~1 min of wall)
# after the other lane. Only the order depends on it: every method runs the same starts and seeds.
EXPECTED_SIM_S_PER_TRIAL = {"random": 18.0, "rules": 8.0, "lwr": 6.4, "teacher": 4.1, "gmm": 4.0,
                            "hmm_bic": 3.9, "hmm_8": 3.4, "hmm_2": 2.9}


def launch_order(methods) -> list:
    """``methods`` sorted longest expected first (the sort is stable: ties and unknown methods keep
    their given order)."""
    return sorted(methods, key=lambda m: -EXPECTED_SIM_S_PER_TRIAL.get(m, 0.0))


PHYSICS_NOTE = (
    "Physics: the ball's weight (0.32 N) acting at its place on the floor gives a moment about the sensor's "
    "horizontal axes (Tx, Ty: ~0.036 N·m across the box, ~0.055 N·m along it) and, while it rolls and hits "
    "the walls, the force along the box (Fx); with the calibrated bias (no tare with the ball inside) "
    "these components say where the ball is. Fz and the moment about the vertical axis do not move with the "
    "ball's place on a level floor.")


def run_evaluation(dataset_folder, results_dir, *, methods=METHODS, trials_per_position=3, n_random=20,
                   n_overshoot=DEFAULT_OVERSHOOT,
                   cap_s=DEFAULT_CAP_S, parallel=DEFAULT_PARALLEL, n_states_range=(2, 10),
                   states_cap=DEFAULT_STATES_CAP, sensitivity=True, seed=TRIAL_SEED,
                   split="train", start_motion_rad=None, command="", progress=print) -> dict:
    """The whole evaluation; returns the summary dict (also written to ``summary.json``).
    ``start_motion_rad`` is the learner's (:func:`lfd_nodes.jobs.learn.learn`; None, the default,
    learns from every sample)."""
    from lfd_nodes.bag.metadata import git_sha
    from lfd_nodes.eval import plots
    from lfd_nodes.eval.report import open_loop_query, targets, write_report
    from lfd_nodes.eval.trials import TrialOutcome, evaluation_starts, method_statistics, paired_comparison
    from lfd_nodes.jobs.learn import bic_range_note, load_training_data, training_settings
    from lfd_nodes.learning.model_io import load_model

    sha = git_sha()   # read at the start: a commit made during an hour-long run is not the code that ran it
    t0 = time.monotonic()
    dataset_folder, results = Path(dataset_folder), Path(results_dir)
    results.mkdir(parents=True, exist_ok=True)
    notes = []
    paths, report, infos = {}, None, {}
    if any(m in LEARNED for m in methods):
        paths, report, infos = build_models(dataset_folder, results / "models", n_states_range=n_states_range,
                                            states_cap=states_cap, sensitivity=sensitivity, split=split,
                                            methods=[m for m in methods if m in LEARNED], progress=progress,
                                            start_motion_rad=start_motion_rad)
    t_learn = time.monotonic() - t0

    # -- open-loop query data
    query_bags = sorted(p for p in dataset_folder.glob("*.mcap") if _split(p) == "query")
    open_loop, ol_series = {}, None
    for m in [m for m in methods if m in LEARNED]:
        rows = [open_loop_query(paths[m], b) for b in query_bags]
        if rows:
            if m == "hmm_bic":
                ol_series = rows[0]
            med = lambda key, j: round(float(np.nanmedian([r[key][j] for r in rows])), 4)  # noqa: E731
            open_loop[m] = {"n_bags": len(rows), "rmse_j5": med("rmse", 4), "rmse_j6": med("rmse", 5),
                            "corr_j5": med("correlation", 4), "corr_j6": med("correlation", 5),
                            "per_bag": [{k: r[k] for k in ("bag", "n", "rmse", "correlation", "rmse_intended",
                                                           "correlation_intended", "intended_kind") if k in r}
                                        for r in rows]}
            if all("rmse_intended" in r for r in rows):
                open_loop[m].update(rmse_int_j5=med("rmse_intended", 4), rmse_int_j6=med("rmse_intended", 5),
                                    corr_int_j5=med("correlation_intended", 4),
                                    corr_int_j6=med("correlation_intended", 5),
                                    fitted_kind=rows[0].get("intended_kind"))
    if not query_bags:
        notes.append("the dataset has no query-split bags: no open-loop query evaluation")

    # -- trials
    ics, labels = evaluation_starts(trials_per_position=trials_per_position, n_random=n_random, seed=seed,
                                    n_overshoot=n_overshoot)
    plan = {"initial_conditions": ics, "labels": labels, "seed": seed, "cap_s": cap_s,
            "trials_per_position": trials_per_position, "n_random": n_random, "n_overshoot": n_overshoot}
    trials_dir = results / "trials"
    trials_dir.mkdir(parents=True, exist_ok=True)
    plan_path = results / "trial_plan.json"
    plan_path.write_text(json.dumps(plan, indent=1))
    jobs, reused = [], []
    for m in launch_order(methods):
        k = methods.index(m)    # the domain follows the method's place in the list, not the launch order
        out = trials_dir / m
        key = _reuse_key(m, plan, dataset_folder, paths.get(m))
        if (out / "outcomes.json").exists() and _read_json(out / REUSE_KEY_FILE) == key:
            progress(f"trials: {m} reused from {out} (same plan, dataset and model)")
            notes.append(f"{m}: trials reused from an earlier run with the same plan, dataset and model "
                         f"({out / REUSE_KEY_FILE})")
            reused.append(m)
            continue
        if out.exists():
            # trials of another plan, dataset or model (or of a run before the key existed): never mixed in
            progress(f"trials: {m}: removing stale trials in {out}")
            shutil.rmtree(out)
        out.mkdir(parents=True)
        (out / REUSE_KEY_FILE).write_text(json.dumps(key, indent=1))
        argv = trials_command(m, out, plan_path, paths[m] if m in LEARNED else None)
        env = dict(os.environ, ROS_DOMAIN_ID=str(trial_domain(ensure_domain_id(), k)))
        jobs.append((m, argv, env, results / f"trials_{m}.log"))
    t1 = time.monotonic()
    codes = run_processes(jobs, parallel, progress)
    t_trials = time.monotonic() - t1
    method_stats, per_method = {}, {}
    for m in methods:
        f = trials_dir / m / "outcomes.json"
        if not f.exists():
            notes.append(f"{m}: no outcomes (trial process exit {codes.get(m)}; see trials_{m}.log)")
            continue
        outs = [TrialOutcome(**{**o, "ball_uv_end": tuple(o["ball_uv_end"]) if o["ball_uv_end"] else None})
                for o in json.loads(f.read_text())]
        per_method[m] = [o.as_dict() for o in outs]
        st = method_statistics(outs)
        js = json.loads((trials_dir / m / "summary.json").read_text())
        st.update(job_wall_s=js.get("job_wall_s"), real_time_factor=js.get("real_time_factor"), sim_s=js.get("sim_s"))
        method_stats[m] = st

    paired = {m: paired_comparison(per_method["hmm_bic"], per_method[m], cap_s)
              for m in per_method if m != "hmm_bic" and "hmm_bic" in per_method}

    # -- figures
    fig = {}
    if report is not None:
        sel = report["selection"]
        fig["mi_bars"] = plots.mi_bars(sel["mi_table"], results / "mi_bars.png")
        fig["mifs"] = plots.mifs_iterations(sel["steps"], results / "mifs_iterations.png")
        fig["bic"] = plots.bic_curve(report["bic"], results / "bic.png", report["n_states"], report["sensitivity"])
        data = load_training_data(dataset_folder, split=split, **training_settings(report))
        pos = np.concatenate([np.full(n, (json.loads(md.initial_condition) if isinstance(md.initial_condition, str)
                                           else md.initial_condition or {}).get("ball_position", 0))
                              for n, md in zip(data.lengths, data.metadata)])
        idx = report["features"]["selected_indices"]
        fig["clusters"] = plots.torque_clusters(data.inputs[:, idx], pos, report["features"]["selected"],
                                                results / "torque_clusters.png")
        hmm = load_model(paths["hmm_bic"])
        mean, scale = np.asarray(report["scaling"]["mean"]), np.asarray(report["scaling"]["scale"])
        first = data.demo_slices()[0]
        z = (np.hstack([data.inputs[first][:, idx], data.outputs[first]]) - mean) / scale
        fig["states"] = plots.hmm_states_over_data(z, hmm.predict_proba(z), report["scaling"]["columns"],
                                                   results / "hmm_states.png", report["learning_rate_hz"])
        fig["transitions"] = plots.transition_matrix(np.asarray(hmm.transmat_), results / "transition_matrix.png")
        if ol_series is not None:
            fig["streams"] = _streams_figure(ol_series, query_bags[0], trials_dir, idx, results / "streams.png")
    if per_method:
        fig["times"] = plots.time_comparison(per_method, LABELS, cap_s, results / "time_comparison.png")
    render = {}
    try:
        from lfd_nodes.eval.render import choose_gl

        # MUJOCO_GL must be set before mujoco is imported, and this process has imported it: a child renders.
        backend = choose_gl()
        code = f"from lfd_nodes.eval.render import scene_picture; scene_picture({str(results / 'scene.png')!r}, {{'position': 3}})"
        done = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, MUJOCO_GL=backend),
                              capture_output=True, text=True, timeout=600)
        if done.returncode != 0:
            raise RuntimeError(done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"exit {done.returncode}")
        render = {"backend": backend, "note": f"MuJoCo off-screen, MUJOCO_GL={backend}; ball at position 3"}
    except Exception as e:  # rendering is a picture, not a result: report why it is missing
        render = {"backend": None, "note": f"no scene picture: {e}"}
        notes.append(render["note"])

    summary = {
        "command": command or f"run_evaluation({dataset_folder}, {results})", "git_sha": sha,
        "dataset": str(dataset_folder), "plan": {k: plan[k] for k in ("seed", "cap_s", "trials_per_position", "n_random",
                                                             "n_overshoot")},
        "starts": dict(zip(labels, ics)),
        "learning": None if report is None else {
            "selected": report["features"]["selected"], "k": report["selection"]["k"],
            "mi_table": report["selection"]["mi_table"], "mifs_steps": report["selection"]["steps"],
            "n_states": report["n_states"], "bic": report["bic"],
            "bic_range": f"{report['bic'][0]['n_states']}..{report['bic'][-1]['n_states']}",
            "bic_range_note": bic_range_note(report),
            "sensitivity": [{k: v for k, v in s.items() if k != "bic"} for s in report["sensitivity"]],
            "models": {m: {"path": str(p), **infos.get(m, {})} for m, p in paths.items()},
            "physics_note": PHYSICS_NOTE},
        "open_loop": open_loop, "methods": method_stats, "paired_with_hmm_bic": paired,
        "trials": per_method,
        "targets": targets(method_stats) if method_stats else [],
        "timing_s": {"learn": round(t_learn, 1), "trials": round(t_trials, 1),
                     "total": round(time.monotonic() - t0, 1)},
        "render": render, "notes": notes, "figures": {k: str(Path(v).name) for k, v in fig.items()},
        "budget_note": (f"This run: learning {t_learn / 60:.1f} min, trials {t_trials / 60:.1f} min "
                        f"({parallel} graph(s) at once"
                        + (f"; the trials of {', '.join(reused)} were reused, not run: their time is not in "
                           "these figures" if reused else "")
                        + f"), total {(time.monotonic() - t0) / 60:.1f} min "
                        "(the recording is timed by the caller). See the budget arithmetic in "
                        "lfd_nodes/jobs/evaluate_ball_in_box.py."),
    }
    if summary["learning"] is None:
        summary["learning"] = {"selected": [], "k": None, "n_states": None, "bic_range": "", "sensitivity": []}
    (results / "summary.json").write_text(json.dumps(summary, indent=2, default=json_default))
    write_report(summary, results / "report.md")
    progress(f"report: {results / 'report.md'}")
    return summary


REUSE_KEY_FILE = "reuse_key.json"


def _read_json(path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def _reuse_key(method, plan, dataset_folder, model_path):
    """What a method's trials depend on besides the code: the plan, the dataset and the model file.
    A method's trials are reused only when this is unchanged."""
    import hashlib

    key = {"method": method, "plan": plan, "dataset": str(Path(dataset_folder).resolve())}
    if model_path is not None:
        # the parameters and the controller's header keys, not the provenance (git SHA, times)
        from lfd_nodes.control.gmra_policy import HEADER_KEYS, _lookup
        from lfd_nodes.learning.model_io import load_model

        h = hashlib.sha256()
        with np.load(model_path, allow_pickle=False) as z:
            for name in sorted(f for f in z.files if f != "__header__"):
                h.update(name.encode() + np.ascontiguousarray(z[name]).tobytes())
        extra = load_model(model_path).header_extra_ or {}
        h.update(json.dumps({k: _lookup(extra, k) for k in HEADER_KEYS}, sort_keys=True, default=str).encode())
        key["model_parameters_sha256"] = h.hexdigest()
    return key


def _split(path) -> str:
    from lfd_nodes.bag.reader import open_bag

    return open_bag(path).metadata.get("lfd_demo", {}).get("split", "")


def _streams_figure(ol, query_bag, trials_dir, idx, path):
    """Demonstration (query bag) vs a reproduction from the same start, if there is one."""
    from lfd_nodes.bag.reader import open_bag, read_joint_states, read_wrench
    from lfd_nodes.eval import plots
    from lfd_nodes.sim.kinematics import ARM_JOINTS
    from lfd_nodes.bag.dataset import WRENCH_NAMES

    def series(bag):
        ws, w, _ = read_wrench(bag, "/ft_sensor/compensated")
        cs, _, _, v, _ = read_joint_states(bag, "/robot/joint_command")
        n = min(len(ws), len(cs))
        return (ws[:n] - ws[0]) * 1e-9, w[:n][:, idx], v[:n]

    td, wd, vd = series(query_bag)
    pos = json.loads(open_bag(query_bag).metadata["lfd_demo"].get("initial_condition", "{}")).get("ball_position")
    rep = None
    for b in sorted((trials_dir / "hmm_bic").glob("trial_*.mcap")):
        ic = json.loads(open_bag(b).metadata["lfd_demo"].get("initial_condition", "{}"))
        if ic.get("ball_position") == pos:
            rep = b
            break
    tr, wr, vr = series(rep) if rep else (td, wd * np.nan, vd * np.nan)
    t_ol = (np.asarray(ol["t_ns"]) - ol["t_ns"][0]) * 1e-9 if ol["t_ns"] else None
    q_off = None
    if t_ol is not None:
        q_off = np.vstack([np.interp(td, t_ol, ol["policy"][:, j]) for j in range(ol["policy"].shape[1])]).T
    return plots.streams(td, wd, vd, tr, wr, vr, [WRENCH_NAMES[i] for i in idx], list(ARM_JOINTS), path, q_off)


def build_parser(parser_class=argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The command line (``parser_class``: :class:`lfd_nodes.jobs.cli.CheckingParser` for the
    ball-in-box job's check of its ``--eval-args`` before it records)."""
    from lfd_nodes.jobs.cli import count, folder_to_write, positive_float

    ap = parser_class(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--results", type=folder_to_write, default="results/ball_in_box")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--trials-per-position", type=count(0), default=3)
    ap.add_argument("--random", type=count(0), default=20)
    ap.add_argument("--overshoot", type=count(0), default=DEFAULT_OVERSHOOT,
                    help="overshoot starts: the ball sent rolling past the hole (eval.trials.evaluation_starts)")
    ap.add_argument("--cap", type=positive_float, default=DEFAULT_CAP_S)
    ap.add_argument("--parallel", type=count(1), default=DEFAULT_PARALLEL,
                    help=f"trial graphs at once (default {DEFAULT_PARALLEL}; see DEFAULT_PARALLEL)")
    ap.add_argument("--states", default="2:10")
    ap.add_argument("--states-cap", type=count(0), default=DEFAULT_STATES_CAP,
                    help=f"extend the BIC sweep up to this many states when its lowest BIC is at the top of "
                         f"--states (default {DEFAULT_STATES_CAP}; 0 = keep to --states)")
    ap.add_argument("--split", default="train")
    ap.add_argument("--no-sensitivity", action="store_true")
    ap.add_argument("--start-motion", type=float, default=0.0,
                    help="rad: the learner's --start-motion (drop each demonstration's samples before the "
                         "person's first move; default 0 = keep every sample)")
    return ap


def check_args(a) -> tuple:
    """``(n_states_range, methods)`` of parsed arguments, or ValueError naming the bad one."""
    try:
        lo, hi = parse_states(a.states)
    except LearnError as e:
        raise ValueError(f"--states: {e}") from None
    methods = tuple(m for m in a.methods.split(",") if m)
    unknown = [m for m in methods if m not in METHODS]
    if not methods:
        raise ValueError(f"--methods {a.methods!r} names no method; known: {list(METHODS)}")
    if unknown:
        raise ValueError(f"--methods {a.methods!r}: unknown method(s) {unknown}; known: {list(METHODS)}")
    try:
        check_start_motion(a.start_motion or None)
    except LearnError:
        raise ValueError(f"--start-motion {a.start_motion:g}: must be a number of rad in [0, pi) "
                         "(0 keeps every sample)") from None
    if a.trials_per_position == 0 and a.random == 0 and a.overshoot == 0:
        raise ValueError("--trials-per-position, --random and --overshoot are all 0: no trial to run")
    return (lo, hi), methods


def main(argv=None) -> int:
    ap = build_parser()
    a = ap.parse_args(argv)
    from lfd_nodes.bag.dataset import DatasetError, dataset_bags
    from lfd_nodes.launch import LaunchError, domain_id_from_env

    try:
        (lo, hi), methods = check_args(a)
        dataset_bags(a.dataset)
        domain_id_from_env(os.environ)
    except (ValueError, DatasetError, LaunchError) as e:
        print(f"evaluate: {e}", file=sys.stderr)
        return 2
    try:
        s = run_evaluation(a.dataset, a.results, methods=methods, trials_per_position=a.trials_per_position,
                           n_random=a.random, n_overshoot=a.overshoot, cap_s=a.cap, parallel=a.parallel,
                           n_states_range=(lo, hi), states_cap=a.states_cap or None,
                           sensitivity=not a.no_sensitivity, split=None if a.split == "all" else a.split,
                           start_motion_rad=a.start_motion or None,
                           command="python -m lfd_nodes.jobs.evaluate_ball_in_box " + " ".join(argv or sys.argv[1:]))
    except KeyboardInterrupt:
        # run_processes has stopped the running trial graphs; a method's trials count only when complete
        print(f"evaluate: interrupted; any running trial graphs were stopped. Methods that finished keep their trials in "
              f"{a.results / 'trials'} and are reused by the next run with the same plan, dataset and model; "
              f"an interrupted method's trials are run again.", file=sys.stderr)
        return 130
    for m, st in s["methods"].items():
        print(f"{LABELS.get(m, m):28s} trained {st['trained']['successes']}/{st['trained']['trials']}  "
              f"random {st['random']['successes']}/{st['random']['trials']}  "
              f"overshoot {st['overshoot']['successes']}/{st['overshoot']['trials']}  "
              f"median {st['all']['median_time_s_censored']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
