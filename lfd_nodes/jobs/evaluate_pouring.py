"""Pouring: learn the HMM and the PHMM, reproduce drinks through the graph, write the report (issue 6).

``python -m lfd_nodes.jobs.evaluate_pouring DATASET [--results results/pouring] [--parallel 2]``

:func:`run_evaluation` (what ``scripts/lfd.sh pouring`` runs after recording
or reusing the dataset):

1. models: :func:`lfd_nodes.jobs.learn_pouring.learn_pouring` (MIFS-U on
   the wrench vs q(t+1), the HMM by BIC on the two train executions, the
   PHMM on execution 0's four drinks with θ = [Fz, Tx]);
2. the teacher: ml per drink of every execution and the fill level each
   drink started from (ground truth of the bags, evaluation only);
3. trials (:mod:`lfd_nodes.eval.pouring`: one drink per trial, the
   controller in mode ``gmra_position``, θ from the first 0.3 s of the
   compensated wrench): for each model and bottle ONE graph (``recorder``,
   ``ft_filter``, ``controller``, ``sim`` in lockstep), the sets
   ``query`` (the held-out execution's drink start levels), ``inside``
   (fill levels not seen in training between the trained ones),
   ``outside`` (emptier than any trained drink) in the 1 l bottle, and
   ``bottle_1.5l`` (the 1.5 l bottle of the same family: full and 1300 ml),
   up to ``parallel`` graphs at once, each in its own ``ROS_DOMAIN_ID``;
4. ``results_dir``: ``summary.json``, ``report.md``, PNG figures, the trial
   bags ``trials/<model>_<bottle>/trial_NNN.mcap``.

The "first state" test of the HMM (§4.4.2.2: it "performed successfully
for all the tests where the starting force-torque perception was covered
by the initial component"): for each trial the Mahalanobis distance of its
first learning-rate input (selected wrench + q, standardised) to the input
marginal of the HMM state that explains the training drinks' starts
(the state most probable at the first sample of the training drinks);
inside means d² below the χ² 95 % quantile of the input dimension. The
report lists every HMM trial nearest start first (d², d, inside or not,
ml, error, and the states its forward variable went through with the ml
poured at each first entry, :func:`state_analysis`) and plots ml against d²
(``first_state.png``); a table gives the HMM's states in physical units,
each state's load read as ml in the bottle, so a pour's end can be read
against the states' load bands (docs/pouring.md says what that
showed). ``--report-only [--results DIR]`` re-renders ``report.md`` and that
figure from ``summary.json`` (no trial is run), adding the state analysis
from the results' models and trial bags where the summary lacks it.

The thesis's bigger bottle is a rig parameter (``rig_params {"bottle":
"1.5l"}``); the filter keeps the tool calibrated with the EMPTY 1 l bottle
(the 1.5 l shell is 8 g heavier, left in the compensated wrench: the
thesis did not recalibrate either, as far as it says).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from lfd_nodes.eval.report import write_summary
from lfd_nodes.jobs.learn import bic_range_note
from lfd_nodes.jobs.parallel import run_processes
from lfd_nodes.eval import pouring as ev

TRIAL_SEED = 7000
INSIDE_FILLS = (950.0, 850.0, 750.0)       # 1 l: between the trained drink starts (~1000, 900, 800, 700)
OUTSIDE_BELOW = (100.0, 200.0)            # ml below the emptiest trained drink start
BIG_BOTTLE_FILLS = (1500.0, 1300.0)
MODELS = ("hmm", "phmm")


def _bag_meta(path):
    from lfd_nodes.bag.reader import open_bag

    m = open_bag(path).metadata.get("lfd_demo", {})
    tp = m.get("task_parameter", "{}")
    return m.get("split", ""), (json.loads(tp) if isinstance(tp, str) else tp) or {}


def teacher_facts(dataset) -> dict:
    """Per execution: split, PHMM flag, ml per drink, fill at each drink's start."""
    from lfd_nodes.jobs.pouring import drinks_from_bag

    rows = []
    for p in sorted(Path(dataset).glob("*.mcap")):
        split, tp = _bag_meta(p)
        d = drinks_from_bag(p)
        rows.append({"bag": p.name, "split": split, "execution": tp.get("execution"), "phmm": bool(tp.get("phmm")),
                     "drinks_ml": d["drinks_ml"], "starts_ml": ev.drink_starts(p)})
    return {"executions": rows}


def plan_sets(teacher: dict) -> dict:
    """The trial sets: {bottle: [(set, fill_ml), ...]} (see the module docstring)."""
    query = [e for e in teacher["executions"] if e["split"] == "query"]
    trained = [s for e in teacher["executions"] if e["split"] == "train" for s in e["starts_ml"]]
    lo, hi = min(trained), max(trained)
    one = [("query", round(f, 1)) for e in query for f in e["starts_ml"]]
    one += [("inside", f) for f in INSIDE_FILLS if lo < f < hi]
    one += [("outside", round(lo - d, 1)) for d in OUTSIDE_BELOW]
    return {"1l": one, "1.5l": [("bottle_1.5l", f) for f in BIG_BOTTLE_FILLS]}


def run_pouring_trials(out, model, plan, *, log_dir=None) -> dict:
    """One graph (recorder, ft_filter, controller in mode ``gmra_position`` with
    ``model``, sim in lockstep) running ``plan`` (``bottle``,
    ``initial_conditions``, ``seed``, ``cap_s``); returns the job summary."""
    from lfd_nodes.eval.trials import run_trials
    from lfd_nodes.launch import NodeSpec

    actor = NodeSpec("controller", params={"mode": "gmra_position", "model": str(model),
                                           "wait_for_subscribers": 2})  # sim + recorder
    extra = {"wait_for_topics": json.dumps({"task/volumes": 1, "ft_sensor/compensated": 2})}
    if plan["bottle"] != "1l":
        extra["rig_params"] = json.dumps({"bottle": plan["bottle"]})
    return run_trials(out, [actor], plan["initial_conditions"], seed=plan["seed"], cap_s=plan["cap_s"],
                      rig="pouring", topics=ev.TRIAL_TOPICS, watched_topic="task/volumes",
                      actor_joint_state_subscribers=1, extra_sim=extra, log_dir=log_dir)


def trials_main(argv=None) -> int:
    """``python -m lfd_nodes.jobs.evaluate_pouring --trials --model F --out DIR --plan P.json``: one graph."""
    from lfd_nodes.launch import LaunchError

    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", action="store_true")
    ap.add_argument("--model", required=True)
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--plan", required=True, type=Path)
    a = ap.parse_args(argv)
    plan = json.loads(a.plan.read_text())
    try:
        s = run_pouring_trials(a.out, a.model, plan)
    except LaunchError as e:
        print(f"pouring trials: {e}", file=sys.stderr)
        return 1
    outs = []
    for i, label in enumerate(plan["labels"]):
        p = a.out / f"trial_{i:03d}.mcap"
        if p.exists():
            o = ev.trial_outcome(p)
            o["set"] = label
            outs.append(o)
    (a.out / "summary.json").write_text(json.dumps(s, indent=2))
    (a.out / "outcomes.json").write_text(json.dumps(outs, indent=2))
    print(f"{a.out.name}: " + ", ".join(f"{o['fill_ml']:.0f}->{o['poured_ml']:.1f}" for o in outs)
          + f" ml; RTF {s['real_time_factor']}", flush=True)
    return 0 if len(outs) == len(plan["labels"]) and not s["problems"] else 1


def first_state_distance(hmm_path, bag_path) -> float:
    """d² of a trial's first learning-rate input to the HMM's start state's input marginal."""
    from lfd_nodes.bag.reader import read_joint_states, read_wrench
    from lfd_nodes.control.next_position import NextPositionSpec
    from lfd_nodes.learning.model_io import load_model

    model = load_model(hmm_path)
    spec = NextPositionSpec.from_header(model.header_extra_)
    start = int(model.header_extra_["first_state"])
    n = int(round(1000.0 / spec.learning_rate_hz))
    _, w, _ = read_wrench(bag_path, "/ft_sensor/compensated")
    _, names, pos, _, _ = read_joint_states(bag_path, "/joint_states")
    i = len(spec.selected_inputs)
    cols = [list(names).index(j) for j in spec.joints]
    a = int(round(spec.hold_s * 1000.0))      # the first model step's input: after the start hold
    x = np.r_[w[a:a + n, spec.input_index].mean(0), pos[a + n - 1, cols]]
    z = (x - spec.scale_mean[:i + len(spec.joints)]) / spec.scale_std[:i + len(spec.joints)]
    k = i + len(spec.joints)
    mu, cov = model.means_[start, :k], model.covars_[start][:k, :k]
    d = z - mu
    return float(d @ np.linalg.solve(cov, d))


def state_analysis(results, trials, teacher, notes) -> dict:
    """What the models' states did, from the trial bags and the model files in ``results``
    (no trial is run): every trial of ``trials`` ({model: [outcome]}) without ``state_entries``
    gets them (:func:`lfd_nodes.eval.pouring.state_entries`, replayed with its own model);
    returns the summary's ``learning`` keys ``load_map`` and ``hmm_state_bands`` (the HMM's
    states in physical units, the load read as ml through the rest map of the PHMM
    execution's drink starts: θ at rest against the ground-truth fill, evaluation only).
    A missing bag or model is a note, not an error: these are figures of the analysis."""
    from lfd_nodes.learning.model_io import load_model

    results = Path(results)
    for m, rows in trials.items():
        for o in rows:
            if o.get("state_entries") is not None:
                continue
            try:
                o["state_entries"] = ev.state_entries(results / "models" / f"{m}.npz",
                                                      results / "trials" / f"{m}_{o['bottle']}" / o["bag"])
            except Exception as e:
                o["state_entries"] = None
                notes.append(f"{o.get('bag')} ({m}): no state entries ({type(e).__name__}: {e})")
    try:
        hmm, phmm = load_model(results / "models" / "hmm.npz"), load_model(results / "models" / "phmm.npz")
    except Exception as e:
        notes.append(f"no HMM state table ({type(e).__name__}: {e})")
        return {"load_map": None, "hmm_state_bands": None}
    px = phmm.header_extra_
    starts = next((e["starts_ml"] for e in teacher["executions"] if e["execution"] == px["training"]["execution"]),
                  [])
    lm = ev.rest_load_map(px["theta"]["training"], px["theta"]["components"], starts,
                          hmm.header_extra_["features"]["selected"])
    return {"load_map": None if lm is None else {"component": lm[0], "slope_ml": lm[1], "intercept_ml": lm[2]},
            "hmm_state_bands": ev.state_bands(hmm, lm)}


def run_evaluation(dataset, results, *, parallel=2, command="", progress=print) -> dict:
    from scipy.stats import chi2

    from lfd_nodes.bag.dataset import load_dataset
    from lfd_nodes.bag.metadata import git_sha
    from lfd_nodes.jobs.learn_pouring import drink_sequences, learn_pouring, pouring_columns
    from lfd_nodes.jobs.record import ensure_domain_id, trial_domain
    from lfd_nodes.learning.model_io import load_model, save_model

    sha = git_sha()   # read at the start: a commit made during an hour-long run is not the code that ran it
    t0 = time.monotonic()
    dataset, results = Path(dataset), Path(results)
    results.mkdir(parents=True, exist_ok=True)
    notes = []
    models_dir = results / "models"
    if (models_dir / "hmm.npz").exists() and (models_dir / "phmm.npz").exists():
        progress(f"models reused from {models_dir}")
    else:
        learn_pouring(dataset, models_dir, progress=progress)
    t_learn = time.monotonic() - t0
    hmm_path, phmm_path = models_dir / "hmm.npz", models_dir / "phmm.npz"
    hmm, phmm = load_model(hmm_path), load_model(phmm_path)
    hx, px = hmm.header_extra_, phmm.header_extra_
    rate = hx["learning_rate_hz"]
    data = load_dataset(dataset, split="train", rate_hz=rate, rig="pouring")
    sel_idx = hx["features"]["selected_indices"]
    # the HMM state of the training drinks' starts (the thesis's "initial component")
    mean, scale = np.asarray(hx["scaling"]["mean"]), np.asarray(hx["scaling"]["scale"])
    starts, durations = [], []
    jidx = [list(data.joint_names).index(j) for j in hx["features"]["joints"]]
    for s in data.demo_slices():
        w, q = data.inputs[s], data.q[s][:, jidx]
        for lo, hi in drink_sequences(q, rate_hz=rate):
            z = (pouring_columns(w[lo:hi], q[lo:hi], sel_idx) - mean) / scale
            starts.append(int(np.argmax(hmm.predict_proba(z)[0])))
            durations.append((hi - lo) / rate)
    first_state = int(np.bincount(starts).argmax())
    if "first_state" not in hx:
        hx["first_state"] = first_state
        save_model(hmm_path, hmm, header_extra=hx)
    cap_s = round(1.5 * max(durations) + 1.0, 1)

    teacher = teacher_facts(dataset)
    sets = plan_sets(teacher)
    trials_dir = results / "trials"
    own = ensure_domain_id()
    jobs, plans = [], {}
    for b, (bottle, items) in enumerate(sets.items()):
        plan = {"bottle": bottle, "initial_conditions": [{"fill_ml": f} for _, f in items],
                "labels": [s for s, _ in items], "seed": TRIAL_SEED, "cap_s": cap_s}
        pp = results / f"plan_{bottle}.json"
        pp.write_text(json.dumps(plan, indent=1))
        plans[bottle] = plan
        for m in ("phmm", "hmm"):             # the PHMM first: the main target
            m_i = MODELS.index(m)
            name = f"{m}_{bottle}"
            out = trials_dir / name
            if (out / "outcomes.json").exists():
                progress(f"trials: {name} reused")
                continue
            argv = [sys.executable, "-m", "lfd_nodes.jobs.evaluate_pouring", "--trials", "--model",
                    str(models_dir / f"{m}.npz"), "--out", str(out), "--plan", str(pp)]
            # one graph at a time: every graph in the job's own domain (the next ids could be another user's)
            env = dict(os.environ, ROS_DOMAIN_ID=str(own if parallel == 1 else trial_domain(own, 2 * b + m_i)))
            jobs.append((name, argv, env, results / f"trials_{name}.log"))
    t1 = time.monotonic()
    codes = run_processes(jobs, parallel, progress)
    t_trials = time.monotonic() - t1

    outcomes = {}
    for bottle in sets:
        for m in MODELS:
            f = trials_dir / f"{m}_{bottle}" / "outcomes.json"
            if not f.exists():
                notes.append(f"{m}_{bottle}: no outcomes (exit {codes.get(f'{m}_{bottle}')}; "
                             f"see trials_{m}_{bottle}.log)")
                continue
            for o in json.loads(f.read_text()):
                o["model"], o["bottle"] = m, bottle
                bag = trials_dir / f"{m}_{bottle}" / o["bag"]
                try:
                    o["hmm_first_state_d2"] = round(first_state_distance(hmm_path, bag), 2)
                except Exception as e:  # a figure of the analysis, not the result
                    o["hmm_first_state_d2"] = None
                    notes.append(f"{o['bag']}: no first-state distance ({e})")
                outcomes.setdefault(m, []).append(o)
    states = state_analysis(results, outcomes, teacher, notes)
    k_in = len(hx["features"]["selected"]) + len(hx["features"]["joints"])
    d2_limit = float(chi2.ppf(0.95, k_in))

    # -- statistics
    teacher_ml = [x for e in teacher["executions"] for x in e["drinks_ml"]]
    t_stats = ev.volume_statistics(teacher_ml)
    stats = {}
    for m, rows in outcomes.items():
        stats[m] = {}
        for group, keep in (("query", ("query",)), ("inside", ("inside",)), ("trained_range", ("query", "inside")),
                            ("outside", ("outside",)), ("bottle_1.5l", ("bottle_1.5l",))):
            stats[m][group] = ev.volume_statistics([o["poured_ml"] for o in rows if o["set"] in keep])
        inside = [o for o in rows if o.get("hmm_first_state_d2") is not None and o["hmm_first_state_d2"] <= d2_limit]
        outside = [o for o in rows if o.get("hmm_first_state_d2") is not None and o["hmm_first_state_d2"] > d2_limit]
        stats[m]["start_in_hmm_first_state"] = ev.volume_statistics([o["poured_ml"] for o in inside])
        stats[m]["start_outside_hmm_first_state"] = ev.volume_statistics([o["poured_ml"] for o in outside])
    targets = _targets(stats, t_stats)

    # -- figures
    fig = {}
    try:
        fig.update(_figures(results, data, hx, px, hmm, phmm, sel_idx, outcomes, trials_dir, teacher, dataset))
    except Exception as e:  # pictures, not results: say why one is missing
        notes.append(f"figures incomplete: {type(e).__name__}: {e}")

    summary = {
        "command": command or f"run_evaluation({dataset}, {results})", "git_sha": sha,
        "dataset": str(dataset), "cap_s": cap_s, "trial_seed": TRIAL_SEED, "sets": sets,
        "learning": {"selected": hx["features"]["selected"], "mi_table": hx["selection"]["mi_table"],
                     "mifs_steps": hx["selection"]["steps"], "hmm_states": hx["n_states"], "bic": hx.get("bic"),
                     "bic_range_note": bic_range_note(hx) if hx.get("bic") else "",
                     "phmm_states": px["n_states"], "theta": {k: px["theta"][k] for k in
                                                             ("components", "training", "correlation",
                                                              "design_condition_number", "ridge", "rest_s")},
                     "hmm_first_state": first_state, "first_state_d2_limit": round(d2_limit, 2),
                     "topology": hx.get("topology", "ergodic"), "learning_rate_hz": rate,
                     "forward_inputs": hx.get("gmra", {}).get("forward_inputs", "all"),
                     **states},
        "teacher": {**teacher, "stats": t_stats}, "trials": outcomes, "stats": stats, "targets": targets,
        "timing_s": {"learn": round(t_learn, 1), "trials": round(t_trials, 1),
                     "total": round(time.monotonic() - t0, 1)},
        "notes": notes, "figures": {k: Path(v).name for k, v in fig.items()},
    }
    summary["learning"]["first_state_dim"] = k_in
    try:
        if first_state_figure(summary, results / "first_state.png") is not None:
            summary["figures"]["first_state"] = "first_state.png"
    except Exception as e:  # a picture, not a result
        notes.append(f"first-state figure missing: {type(e).__name__}: {e}")
    write_summary(results / "summary.json", summary)
    write_report(summary, results / "report.md")
    progress(f"report: {results / 'report.md'}")
    return summary


def _targets(stats, t_stats):
    rows = []

    def row(what, target, value, ok):
        rows.append({"what": what, "target": target, "value": value, "met": bool(ok)})

    p = stats.get("phmm", {})
    tr = p.get("trained_range", {"n": 0})
    if tr.get("n"):
        row("PHMM inside the trained range (query + unseen inside fills), every drink", "100 ± 15 ml",
            f"{tr['within_15']}/{tr['n']} within; {tr['min']}–{tr['max']} ml", tr["within_15"] == tr["n"])
        ratio = tr["std"] / t_stats["std"] if t_stats.get("std") else math.inf
        row("PHMM spread inside vs the teacher's (std of ml per drink; needs >= 3 drinks)", "≤ 1.5×",
            f"{tr['std']} vs {t_stats.get('std')} ml ({ratio:.2f}×, n = {tr['n']})", ratio <= 1.5 and tr["n"] >= 3)
        rms = tr["rms_error"] / math.sqrt(t_stats["rms_error"] ** 2) if t_stats.get("rms_error") else math.inf
        row("PHMM RMS error vs 100 ml inside vs the teacher's", "≤ 1.5×",
            f"{tr['rms_error']} vs {t_stats.get('rms_error')} ml ({rms:.2f}×)", rms <= 1.5 and tr["n"] >= 3)
    for g, what in (("outside", "PHMM outside the trained range"), ("bottle_1.5l", "PHMM, 1.5 l bottle")):
        s = p.get(g, {"n": 0})
        if s.get("n"):
            row(what + ", every drink", "100 ± 25 ml", f"{s['within_25']}/{s['n']} within; {s['min']}–{s['max']} ml",
                s["within_25"] == s["n"])
    h = stats.get("hmm", {})
    a, b = h.get("start_in_hmm_first_state", {"n": 0}), h.get("start_outside_hmm_first_state", {"n": 0})
    if a.get("n") or b.get("n"):
        ok = (a.get("n", 0) > 0 and a["within_15"] == a["n"]
              and (b.get("n", 0) == 0 or b["rms_error"] > a["rms_error"]))
        row("HMM works where the start lies in its first state, degrades outside",
            "in: all ±15 ml; out: larger error",
            f"in: {a.get('within_15', 0)}/{a.get('n', 0)} within ±15 (RMS {a.get('rms_error', '-')} ml); "
            f"out: {b.get('within_15', 0)}/{b.get('n', 0)} (RMS {b.get('rms_error', '-')} ml)", ok)
    return rows


def _figures(results, data, hx, px, hmm, phmm, sel_idx, outcomes, trials_dir, teacher, dataset):
    from lfd_nodes.eval import plots
    from lfd_nodes.jobs.learn_pouring import pouring_columns

    fig = {}
    sel = hx["selection"]
    fig["mi_bars"] = plots.mi_bars({**sel["mi_table"], "outputs": [o.replace("/position_next", "(t+1)")
                                                                   for o in sel["mi_table"]["outputs"]]},
                                   results / "mi_bars.png")
    fig["mifs"] = plots.mifs_iterations(sel["steps"], results / "mifs_iterations.png")
    if hx.get("bic"):
        fig["bic"] = plots.bic_curve(hx["bic"], results / "bic.png", hx["n_states"])
    mean, scale = np.asarray(hx["scaling"]["mean"]), np.asarray(hx["scaling"]["scale"])
    rows, lengths = [], []
    jidx = [list(data.joint_names).index(j) for j in hx["features"]["joints"]]
    for s in data.demo_slices():
        X = pouring_columns(data.inputs[s], data.q[s][:, jidx], sel_idx)
        rows.append(X)
        lengths.append(len(X))
    X = np.vstack(rows)
    thetas = np.asarray(px["theta"]["training"])
    big = [o for o in outcomes.get("phmm", []) if o["set"] == "bottle_1.5l"]
    theta_new = None
    if big:
        from lfd_nodes.bag.reader import read_wrench

        _, w, _ = read_wrench(trials_dir / "phmm_1.5l" / big[0]["bag"], "/ft_sensor/compensated")
        from lfd_nodes.bag.dataset import WRENCH_NAMES

        theta_new = w[:300, [WRENCH_NAMES.index(c) for c in px["theta"]["components"]]].mean(0)
    fig["models"] = ev.models_over_data(X, lengths, hmm, phmm, thetas, theta_new, hx["features"]["columns"],
                                        mean, scale, results / "models_over_data.png")
    # reproductions at two fill levels: one inside the trained range, one outside (and the big bottle)
    selected = hx["features"]["selected"]
    teacher_segments = []
    for p in sorted(Path(dataset).glob("*.mcap")):
        tj, q6, tw, w = ev._series(p, selected)
        from lfd_nodes.jobs.learn_pouring import segment_drinks

        q_rad = np.radians(q6)
        for a, b in segment_drinks(q_rad[:, None], stamps_ns=(tj * 1e9).astype(np.int64)):
            a0 = max(0, a - 300)
            t_seg = tj[a0:b + 300] - tj[a0]
            wi = np.searchsorted(tw, tj[a0:b + 300])
            wi = np.clip(wi, 0, len(w) - 1)
            teacher_segments.append((t_seg[::20], q6[a0:b + 300][::20], w[wi][::20]))
    cases = []
    for group, title in (("inside", "inside the trained range"), ("outside", "outside (emptier)"),
                         ("bottle_1.5l", "1.5 l bottle")):
        bags, fill = {}, None
        for m in MODELS:
            o = next((o for o in outcomes.get(m, []) if o["set"] == group), None)
            if o is not None:
                fill = o["fill_ml"]
                bags[m] = trials_dir / f"{m}_{o['bottle']}" / o["bag"]
        if bags:
            cases.append((f"{title}: {fill:.0f} ml", teacher_segments, bags))
    if cases:
        fig["reproductions"] = ev.reproductions(cases, selected, results / "reproductions.png")
    for m in MODELS:
        o = next((o for o in outcomes.get(m, []) if o["set"] == "bottle_1.5l"), None) or \
            next((o for o in outcomes.get(m, []) if o["set"] == "inside"), None)
        if o is not None:
            t, h, q6 = ev.replay_activation(results / "models" / f"{m}.npz",
                                            trials_dir / f"{m}_{o['bottle']}" / o["bag"])
            if len(h):
                fig[f"activation_{m}"] = ev.activation(
                    t, h, q6, f"{m.upper()} component activation, {o['bottle']} bottle from {o['fill_ml']:.0f} ml "
                              f"(poured {o['poured_ml']} ml)", results / f"activation_{m}.png")
    groups = {}
    for g in ("query", "inside", "outside", "bottle_1.5l"):
        fills = [o["fill_ml"] for o in outcomes.get("phmm", outcomes.get("hmm", [])) if o["set"] == g]
        groups[g] = {"fills": fills}
        for m in MODELS:
            groups[g][m] = [o["poured_ml"] for o in outcomes.get(m, []) if o["set"] == g]
    teacher_ml = [x for e in teacher["executions"] for x in e["drinks_ml"]]
    fig["volumes"] = ev.volumes_bar(groups, teacher_ml, results / "volumes.png")
    return fig


def _bic_states_tried(lr) -> str:
    """``, lo..hi tried`` (the numbers of states the sweep tried) and the learner's note on an extended
    sweep or a pick at the top of the range (:func:`lfd_nodes.jobs.learn.bic_range_note`); a summary
    written before the note was stored gets the top-of-range note from its rows."""
    rows = lr.get("bic") or []
    if not rows:
        return ""
    tried = [r["n_states"] for r in rows]
    note = lr.get("bic_range_note")
    if note is None:
        note = bic_range_note({"bic": rows, "n_states": lr["hmm_states"]})
    return f", {tried[0]}..{tried[-1]} tried{note}"


def write_report(s, path) -> Path:
    L = []
    a = L.append
    lr = s["learning"]
    a("# Pouring: HMM vs parametric HMM (thesis §1.4.2, §3.4.2, §4.4)\n")
    a(f"Generated by `{s['command']}` at git `{s['git_sha']}`; dataset `{s['dataset']}`; one drink per trial, "
      f"cap {s['cap_s']} s of sim time, episode seeds {s['trial_seed']}+i. Every number below is in `summary.json`.\n")
    a("## Targets\n")
    a("| what | target | reached | met |\n|---|---|---|---|")
    for r in s["targets"]:
        a(f"| {r['what']} | {r['target']} | {r['value']} | {'yes' if r['met'] else 'NO'} |")
    a("")
    a("## Volume per drink (ml)\n")
    ts = s["teacher"]["stats"]
    a(f"Teacher (the dataset's {ts.get('n')} drinks): mean {ts.get('mean')}, std {ts.get('std')}, "
      f"range {ts.get('min')}–{ts.get('max')}.\n")
    a("| set | bottle | fill ml | HMM ml | PHMM ml | HMM start d² (limit " + f"{lr['first_state_d2_limit']}) "
      "| PHMM states entered: state (ml poured then) |")
    a("|---|---|---|---|---|---|---|")
    by = {}
    for m, rows in s["trials"].items():
        for o in rows:
            by.setdefault((o["set"], o["bottle"], o["fill_ml"]), {})[m] = o
    for (st, bottle, fill), d in by.items():
        h, p = d.get("hmm"), d.get("phmm")
        a(f"| {st} | {bottle} | {fill:.0f} | {h['poured_ml'] if h else '-'} | {p['poured_ml'] if p else '-'} | "
          f"{(h or p or {}).get('hmm_first_state_d2', '-')} | {entries_text((p or {}).get('state_entries'))} |")
    a("")
    q = [e for e in s["teacher"]["executions"] if e["split"] == "query"]
    for e in q:
        a(f"Held-out execution `{e['bag']}`: the teacher poured {e['drinks_ml']} ml from {e['starts_ml']} ml.\n")
    a("| model | set | n | mean | std | min | max | within ±15 | within ±25 |\n|---|---|---|---|---|---|---|---|---|")
    for m, groups in s["stats"].items():
        for g, st in groups.items():
            if st.get("n"):
                a(f"| {m.upper()} | {g} | {st['n']} | {st['mean']} | {st['std']} | {st['min']} | {st['max']} | "
                  f"{st['within_15']} | {st['within_25']} |")
    a("")
    a("![volumes](volumes.png)\n")
    a("## Input selection (§3.4.2, Figs. 3.6–3.7)\n")
    a(f"MIFS-U (k = 3) of the six compensated wrench components against q(t+1) picked **{', '.join(lr['selected'])}** "
      "(the thesis: {Tx, Fz, Ty}).\n")
    mi = np.asarray(lr["mi_table"]["mi"])
    a("Mean MI with q(t+1) per component: " + ", ".join(
        f"{n} {v:.3f}" for n, v in zip(lr["mi_table"]["inputs"], mi.mean(axis=1))) + " nats.\n")
    a(PHYSICS + "\n")
    a("![MI](mi_bars.png) ![MIFS-U](mifs_iterations.png)\n")
    a("## Models (Figs. 4.7, 4.8, 4.11(a))\n")
    th = lr["theta"]
    a(f"Both models {lr.get('topology', 'ergodic')}, learned at {lr.get('learning_rate_hz')} Hz; GMRa's forward "
      f"variable on the inputs '{lr.get('forward_inputs', 'all')}' (see `lfd_nodes/jobs/learn_pouring.py`, "
      f"'Topology' and 'Learning rate'). HMM: {lr['hmm_states']} states by BIC over the two train executions "
      f"(the thesis: 5){_bic_states_tried(lr)}. PHMM: "
      f"{lr['phmm_states']} states on the four drinks of one execution, θ = {th['components']} averaged over the "
      f"{th['rest_s']} s of rest before each drink's onset; over the training drinks the two components correlate at "
      f"{th['correlation']:+.4f} (design condition number {th['design_condition_number']:.3g}): nearly collinear, "
      f"handled by standardising θ and a ridge {th['ridge']} on W (the effect split between Fz and Tx). "
      f"The reproduction takes θ from its own compensated samples over [0.3, 0.6) s, at rest.\n")
    a("![models](models_over_data.png)\n")
    if "bic" in s["figures"]:
        a("![BIC](bic.png)\n")
    a("## Reproductions (Figs. 4.9, 4.10) and component activation (Fig. 4.11(b))\n")
    a("Black: the teacher's drinks (all executions); red dashed: HMM; blue: PHMM.\n")
    a("![reproductions](reproductions.png)\n")
    for m in MODELS:
        if f"activation_{m}" in s["figures"]:
            a(f"![activation {m}](activation_{m}.png)\n")
    a("## HMM: where its first state covers the start\n")
    a(f"Start state of the training drinks: {lr['hmm_first_state'] + 1}; a trial's start counts as inside it when "
      f"d² of its first input (the selected wrench and q after the start hold, standardised) to that state's input "
      f"marginal ≤ {lr['first_state_d2_limit']} (χ² 95 % of {lr.get('first_state_dim', 'the input')} dimensions). "
      "Every HMM trial, nearest start first:\n")
    L.extend(first_state_lines(s))
    a("")
    if "first_state" in s["figures"]:
        a("![first state](first_state.png)\n")
    bands = state_band_lines(s)
    if bands:
        a("### The HMM's states in physical units\n")
        L.extend(bands)
        a("")
    a("## Timing and notes\n")
    a(f"Learning {s['timing_s']['learn']} s, trials {s['timing_s']['trials']} s, total {s['timing_s']['total']} s.\n")
    for n in s["notes"]:
        a(f"- {n}")
    Path(path).write_text("\n".join(L) + "\n")
    return Path(path)


def first_state_rows(s) -> list:
    """Every HMM trial of a summary as ``{set, bottle, fill_ml, d2, d, inside, hmm_ml, error_ml, within_15,
    state_entries}``, nearest start (smallest d²) first; trials without a distance last."""
    limit = s["learning"]["first_state_d2_limit"]
    rows = []
    for o in s["trials"].get("hmm", []):
        d2, ml = o.get("hmm_first_state_d2"), o.get("poured_ml")
        err = None if ml is None else round(ml - ev.DRINK_ML, 2)
        rows.append({"set": o["set"], "bottle": o["bottle"], "fill_ml": o["fill_ml"], "d2": d2,
                     "d": None if d2 is None else round(math.sqrt(max(d2, 0.0)), 2),
                     "inside": None if d2 is None else d2 <= limit, "hmm_ml": ml, "error_ml": err,
                     "within_15": None if err is None else abs(err) <= 15,
                     "state_entries": o.get("state_entries")})
    return sorted(rows, key=lambda r: (r["d2"] is None, r["d2"] if r["d2"] is not None else 0.0))


def entries_text(entries) -> str:
    """``state_entries`` as ``1 (0) → 2 (0) → 5 (4.4)``: each state on first becoming the likeliest, with
    the ml poured by then; ``-`` when there are none."""
    if not entries or not entries.get("entries"):
        return "-"
    return " → ".join(f"{e['state']} ({e['poured_ml']:g})" for e in entries["entries"])


def first_state_lines(s) -> list:
    """The report's per-trial table of the HMM first-state test and one sentence of what it shows."""
    rows = first_state_rows(s)
    out = ["| start d² | d (σ) | in first state | set | bottle | fill ml | HMM ml | error ml | within ±15 "
           "| states entered: state (ml poured then) | changes |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        yn = {True: "yes", False: "no", None: "-"}
        states = r["state_entries"] or {}
        out.append(f"| {r['d2'] if r['d2'] is not None else '-'} | {r['d'] if r['d'] is not None else '-'} | "
                   f"{yn[r['inside']]} | {r['set']} | {r['bottle']} | {r['fill_ml']:.0f} | "
                   f"{r['hmm_ml'] if r['hmm_ml'] is not None else '-'} | "
                   f"{r['error_ml'] if r['error_ml'] is not None else '-'} | {yn[r['within_15']]} | {entries_text(states)} | "
                   f"{states.get('changes', '-')} |")
    inside = [r for r in rows if r["inside"] and r["error_ml"] is not None]
    outside = [r for r in rows if r["inside"] is False and r["error_ml"] is not None]

    def rms(rs):
        return round(math.sqrt(sum(r["error_ml"] ** 2 for r in rs) / len(rs)), 2) if rs else None

    out.append("")
    out.append(f"Inside the first state: {sum(r['within_15'] for r in inside)}/{len(inside)} within ±15 ml "
               f"(RMS error {rms(inside)} ml); outside it: {sum(r['within_15'] for r in outside)}/{len(outside)} "
               f"(RMS error {rms(outside)} ml). "
               + ("The HMM degrades outside its first state but does not work inside it either: the claim "
                  "'works where the start lies inside its first state' is not shown by these trials."
                  if inside and outside and sum(r["within_15"] for r in inside) < len(inside)
                  and rms(outside) > rms(inside) else
                  "The HMM works inside its first state and degrades outside it."
                  if inside and all(r["within_15"] for r in inside) and (not outside or rms(outside) > rms(inside))
                  else "The first-state claim is not shown by these trials."))
    return out


def state_band_lines(s) -> list:
    """The report's table of the HMM's states in physical units (:func:`lfd_nodes.eval.pouring.state_bands`):
    expected stay, the load read as ml in the bottle, the selected wrench and the joints' means."""
    bands, lm = s["learning"].get("hmm_state_bands"), s["learning"].get("load_map")
    if not bands:
        return []
    wr = list(bands[0]["wrench"])
    js = list(bands[0]["joints_deg"])
    out = ["| state | expected stay s | load as ml in the bottle | " + " | ".join(f"{c} mean ± sd" for c in wr)
           + " | " + " | ".join(f"{j} deg" for j in js) + " |",
           "|---" * (3 + len(wr) + len(js)) + "|"]
    for b in bands:
        load = "-" if b.get("load_ml") is None else f"{b['load_ml'][0]:.0f} ± {b['load_ml'][1]:.0f}"
        stay = "absorbing" if b["stay_s"] is None else f"{b['stay_s']:g}"
        out.append(f"| {b['state']} | {stay} | {load} | "
                   + " | ".join(f"{b['wrench'][c][0]:+.4f} ± {b['wrench'][c][1]:.4f}" for c in wr) + " | "
                   + " | ".join(f"{b['joints_deg'][j]:.1f}" for j in js) + " |")
    out.append("")
    if lm:
        out.append(f"Load as ml: ml in the bottle = {lm['slope_ml']:.1f} · {lm['component']} {lm['intercept_ml']:+.1f}, "
                   f"the straight line through the PHMM execution's drinks at rest ({lm['component']} of θ against "
                   "the ground-truth fill each drink started from; evaluation only), applied to each state's mean "
                   "and sd. The trial table above lists, for every trial, each state the forward variable made its "
                   "likeliest for the first time and what had been poured by then (fill − poured = the load left), "
                   "to be read against these bands.")
    return out


def first_state_figure(s, path) -> Path | None:
    """HMM ml per trial against its start's d² to the first state (log x), the χ² limit and 100 ± 15 ml."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    rows = [r for r in first_state_rows(s) if r["d2"] is not None and r["hmm_ml"] is not None]
    if not rows:
        return None
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.axhspan(ev.DRINK_ML - 15, ev.DRINK_ML + 15, color="0.9", label="100 ± 15 ml")
    ax.axvline(s["learning"]["first_state_d2_limit"], color="k", ls="--", lw=1, label="χ² 95 % limit")
    for bottle, mk in (("1l", "o"), ("1.5l", "s")):
        rs = [r for r in rows if r["bottle"] == bottle]
        if rs:
            ax.scatter([max(r["d2"], 1e-2) for r in rs], [r["hmm_ml"] for r in rs], marker=mk, color="C3",
                       label=f"HMM, {bottle} bottle")
            for r in rs:
                ax.annotate(f"{r['fill_ml']:.0f}", (max(r["d2"], 1e-2), r["hmm_ml"]), fontsize=7,
                            xytext=(3, 3), textcoords="offset points")
    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax.set_xlabel("start d² to the HMM's first state")
    ax.set_ylabel("poured ml")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def rerender_report(results) -> Path:
    """Write ``report.md`` (and ``first_state.png``) again from ``results/summary.json``: the same
    trials, no new run (``--report-only``); what the summary lacks of the state analysis is added
    from the results' models and trial bags (:func:`state_analysis`), and nothing it holds is lost."""
    results = Path(results)
    path = results / "summary.json"
    if not path.is_file():
        raise ReportOnlyError(f"{path}: no such file (--results names a finished run's folder, the one "
                              "with summary.json and models/)")
    try:
        s = json.loads(path.read_text())
        trials, learning, teacher = s["trials"], s["learning"], s["teacher"]
        s.setdefault("notes", [])
        s.setdefault("figures", {})
    except (ValueError, KeyError, TypeError, AttributeError) as e:
        raise ReportOnlyError(f"{path}: not a pouring summary ({type(e).__name__}: {e}); the report cannot be "
                              "made from it") from None
    if first_state_figure(s, results / "first_state.png") is not None:
        s["figures"]["first_state"] = "first_state.png"
    if "first_state_dim" not in learning and (results / "models" / "hmm.npz").exists():
        from lfd_nodes.learning.model_io import read_header
        try:
            f = read_header(results / "models" / "hmm.npz")["extra"]["features"]
            learning["first_state_dim"] = len(f["selected"]) + len(f["joints"])
        except Exception as e:      # a figure's input, not a result: say why and go on
            s["notes"].append(f"first state's dimension unknown ({type(e).__name__}: {e})")
    models_there = all((results / "models" / f"{m}.npz").exists() for m in ("hmm", "phmm"))
    if ("hmm_state_bands" not in learning or (learning["hmm_state_bands"] is None and models_there)
            or any("state_entries" not in o for r in trials.values() for o in r)):
        for key, value in state_analysis(results, trials, teacher, s["notes"]).items():
            if value is not None or learning.get(key) is None:
                learning[key] = value          # a table computed before is never replaced by nothing
    write_summary(path, s)
    return write_report(s, results / "report.md")


class ReportOnlyError(Exception):
    """``--report-only`` cannot read the results folder it was given."""


PHYSICS = (
    "Physics: the tool is calibrated with the EMPTY bottle, so the compensated wrench is the content's load in "
    "base axes about the sensor. Its weight gives Fz ≈ −m g, and because the bottle hangs ≈ 0.1 m in front of the "
    "sensor along base y, Tx ≈ −m g·y_c: both fall drink after drink as the content leaves and say how far the "
    "bottle must turn (the emptier, the further, Fig. 4.7), so they carry nearly the same information about q(t+1) "
    "and MIFS-U's redundancy penalty tends to keep only one of them. Ty is the moment of the content's centroid "
    "swinging along x as joint 6 tilts the bottle: it moves WITHIN a drink with the tilt, the 'slight variations' "
    "of §3.4.2; Fx is the weight's component along the tilted tool as the bottle turns. Fy and Tz see only small "
    "inertial forces and noise.")


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--trials" in argv:
        return trials_main(argv)
    if "--report-only" in argv:      # re-render report.md from RESULTS/summary.json (no trial is run)
        argv.remove("--report-only")
        ap = argparse.ArgumentParser(description="re-render report.md from summary.json")
        ap.add_argument("--results", type=Path, default=Path("results/pouring"))
        a = ap.parse_args(argv)     # (parse_known_args took `--result DIR` for the default folder)
        try:
            print(rerender_report(a.results))
        except ReportOnlyError as e:
            print(f"evaluate_pouring --report-only: {e}", file=sys.stderr)
            return 1
        return 0
    import os

    from lfd_nodes.bag.dataset import dataset_bags
    from lfd_nodes.bag.errors import BagError
    from lfd_nodes.jobs.cli import count
    from lfd_nodes.launch import LaunchError, domain_id_from_env

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 epilog="--report-only [--results DIR]: no dataset and no trials; report.md made "
                                        "again from DIR/summary.json (and its models and trial bags)")
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--results", type=Path, default=Path("results/pouring"))
    ap.add_argument("--parallel", type=count(1), default=2)
    a = ap.parse_args(argv)
    try:
        domain_id_from_env(os.environ)
        dataset_bags(a.dataset)
        s = run_evaluation(a.dataset, a.results, parallel=a.parallel,
                           command="python -m lfd_nodes.jobs.evaluate_pouring " + " ".join(argv))
    except (BagError, LaunchError, ValueError) as e:     # DatasetError, LearningError too
        print(f"evaluate_pouring: {e}", file=sys.stderr)
        return 1
    for r in s["targets"]:
        print(f"{r['what']} | {r['target']} | {r['value']} | {'met' if r['met'] else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
