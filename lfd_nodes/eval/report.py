"""Numbers and text of the ball-in-box report (``results/ball_in_box/``).

:func:`open_loop_query` runs a model offline on a recorded demonstration's
inputs (the held-out query split) and compares it with the recorded
commands; :func:`targets` checks the issue's "what must hold" against the
measured statistics and says by how much a target was missed;
:func:`write_report` writes ``report.md`` from ``summary.json``'s dict.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from lfd_nodes.eval.methods import LABELS


def json_default(o):
    """``json.dumps(..., default=json_default)`` for a report's summary: numpy scalars and
    arrays, and paths."""
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o))


def write_summary(path, summary, default=json_default) -> Path:
    """Write ``summary`` as indented JSON (``default``: :func:`json_default`) to ``path`` atomically: a
    temporary file beside it, renamed over it when complete, so an interrupted write never
    leaves a cut summary in place of a good one."""
    import json
    import os

    path = Path(path)
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    try:
        tmp.write_text(json.dumps(summary, indent=2, default=default))
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def open_loop_query(model_path, bag_path) -> dict:
    """The policy on a recorded demonstration's compensated wrench, tick by tick.

    Returns per-joint RMSE (rad/s) and correlation between the policy's
    output and the recorded command, over the demonstration, and the series
    (at the learning rate) for the streams figure. Also ``rmse_intended`` and
    ``correlation_intended``, against what the model was fitted to
    (``intended_kind`` says which):

    - a pose model (header ``output_kind`` ``"pose"``): its learned pose
      (:attr:`GMRaPolicy.target`) against the demonstration's measured joint angles
      since its start ``output_lead_s`` ahead (:func:`lfd_nodes.jobs.learn.pose_lead`), rad. Its
      velocity in open loop servoes the policy's own integrated command, which drifts from the
      demonstrated arm with no arm to close the loop, so the velocity comparison says little;
    - a velocity model with ``output_filter``: against the recorded command sampled the
      same way and low-passed with the learner's filter (:func:`lfd_nodes.jobs.learn.intended_motion`), rad/s.
    """
    from lfd_nodes import topics
    from lfd_nodes.jobs.learn import intended_motion
    from lfd_nodes.learning.model_io import load_model
    from lfd_nodes.bag.reader import read_joint_states, read_wrench
    from lfd_nodes.control.gmra_policy import GMRaPolicy
    from lfd_nodes.sim.arm import ArmParams

    policy = GMRaPolicy.from_file(model_path, velocity_limits=ArmParams().velocity_limits)
    ws, wrench, _ = read_wrench(bag_path, "/ft_sensor/compensated")
    cs, _, _, cmd_vel, _ = read_joint_states(bag_path, "/robot/joint_command")
    index = {int(s): i for i, s in enumerate(cs)}
    out, rec, t, pose = [], [], [], []
    for s, w in zip(ws, wrench):
        y = policy.update(int(s), w)
        i = index.get(int(s))
        if i is not None and policy.n_steps and (len(t) == 0 or s - t[-1] >= 1e9 / policy.spec.learning_rate_hz):
            out.append(y)
            rec.append(cmd_vel[i])
            t.append(int(s))
            pose.append(policy.target)
    out, rec = np.asarray(out), np.asarray(rec)

    def compare(pred, ref):
        rmse = np.sqrt(np.mean((pred - ref) ** 2, axis=0))
        corr = [float(np.corrcoef(pred[:, j], ref[:, j])[0, 1]) if pred[:, j].std() > 0 and ref[:, j].std() > 0
                else math.nan for j in range(pred.shape[1])]
        return rmse.round(4).tolist(), [round(c, 3) for c in corr]

    rmse, corr = compare(out, rec)
    result = {"bag": Path(bag_path).name, "n": int(len(t)), "rmse": rmse, "correlation": corr,
              "t_ns": t, "policy": out, "recorded": rec}
    extra = load_model(model_path).header_extra_ or {}
    filt = extra.get("output_filter")
    if policy.spec.output_kind == "pose" and len(t) and all(p is not None for p in pose):
        js, names, q, _, _ = read_joint_states(bag_path, "/" + topics.JOINT_STATES)
        cols = [names.index(j) for j in policy.spec.outputs]
        lead_ns = float(extra.get("output_lead_s") or 0.0) * 1e9
        tq = (js - js[0]).astype(float)
        at = np.asarray(t, dtype=float) - js[0] + lead_ns
        demo = np.column_stack([np.interp(at, tq, q[:, c] - q[0, c]) for c in cols])   # held after the end
        out_cols = [policy.joint_names.index(j) for j in policy.spec.outputs]
        full, ref = np.zeros_like(out), np.zeros_like(out)
        full[:, out_cols], ref[:, out_cols] = np.asarray(pose), demo
        result["rmse_intended"], result["correlation_intended"] = compare(full, ref)
        result["intended"], result["intended_kind"] = ref, "pose_lead_rad"
        result["pose"] = full
    elif filt and len(t):
        intended = intended_motion(rec, np.array([len(rec)]), policy.spec.learning_rate_hz, filt["cutoff_hz"])
        result["rmse_intended"], result["correlation_intended"] = compare(out, intended)
        result["intended"], result["intended_kind"] = intended, "velocity_lowpassed_rad_s"
    return result


def _median(stats, group="trained"):
    return stats[group]["median_time_s_censored"]


def targets(methods: dict, learned="hmm_bic") -> list:
    """The issue's measurable targets: one dict per target with measured values and a verdict."""
    out = []
    m = methods.get(learned)
    if m is None:
        return out
    tr, rnd = m["trained"], m["random"]
    out.append({"target": "HMM + GMRa succeeds on every trial from the trained positions",
                "measured": f"{tr['successes']}/{tr['trials']}", "met": tr["successes"] == tr["trials"],
                "missed_by": None if tr["successes"] == tr["trials"] else f"{tr['trials'] - tr['successes']} trial(s)"})
    rate = rnd["success_rate"] or 0.0
    out.append({"target": "HMM + GMRa succeeds on >= 90 % of the random starts",
                "measured": f"{rnd['successes']}/{rnd['trials']} ({100 * rate:.0f} %)", "met": rate >= 0.9,
                "missed_by": None if rate >= 0.9 else f"{100 * (0.9 - rate):.0f} percentage points"})
    if "random" in methods:
        lm, rm = methods[learned]["all"]["median_time_s_censored"], methods["random"]["all"]["median_time_s_censored"]
        ratio = (math.inf if rm is None else rm / lm) if lm else None
        met = ratio is not None and ratio >= 3
        out.append({"target": "random median time >= 3x the learned policy's",
                    "measured": f"random {rm if rm is not None else 'inf (>= half failed)'} s vs learned {lm} s",
                    "met": met, "missed_by": None if met else (f"ratio {ratio:.2f}" if ratio else "learned median infinite")})
    if "rules" in methods:
        wins, n = 0, 0
        for p, st in methods[learned]["per_position"].items():
            rs = methods["rules"]["per_position"].get(p)
            if rs is None:
                continue
            n += 1
            lm, hm = st["median_time_s_censored"], rs["median_time_s_censored"]
            if lm is not None and (hm is None or lm <= 1.25 * hm):
                wins += 1
        out.append({"target": "learned median <= 1.25x the hand-coded one on >= 6 of 10 positions",
                    "measured": f"{wins} of {n} positions", "met": wins >= 6,
                    "missed_by": None if wins >= 6 else f"{6 - wins} position(s)"})
    ov = m.get("overshoot", {})
    passed, recovered = m["all"].get("passed_the_hole", 0), m["all"].get("out_after_passing_the_hole", 0)
    if ov.get("trials") or passed:
        met = passed > 0 and recovered == passed
        out.append({"target": "HMM + GMRa recovers when the ball overshoots the hole (thesis §4.3.3.2)",
                    "measured": f"{recovered} of the {passed} trials whose ball passed over the hole went out in "
                                f"the end; overshoot starts {ov.get('successes', 0)}/{ov.get('trials', 0)} out",
                    "met": met, "missed_by": None if met else (
                        "no trial passed the hole" if passed == 0 else f"{passed - recovered} trial(s)")})
    if "hmm_2" in methods:
        # Thesis §4.3.3.1 (after Fig. 4.2): "The two-components HMM showed the worst performance,
        # this model was not able to carry out the task starting at any place, even if it did it from
        # a pre-trained initial position" (and 4, 8, 9 states "sometimes failed starting at
        # non-trained initial configurations"). Where the thesis's failed is therefore the starts
        # never shown in training: the target is fewer successes than the BIC model there.
        b2, b2_tr = methods["hmm_2"]["random"], methods["hmm_2"]["trained"]
        met = (b2["success_rate"] or 0) < (rnd["success_rate"] or 0)
        out.append({"target": f"{LABELS['hmm_2']} fails where the thesis's did: from starts not shown in training "
                              "(thesis §4.3.3.1: it succeeded from the trained positions only)",
                    "measured": f"random starts {b2['successes']}/{b2['trials']} vs {rnd['successes']}/{rnd['trials']}"
                                f" with BIC; trained {b2_tr['successes']}/{b2_tr['trials']} vs "
                                f"{tr['successes']}/{tr['trials']}",
                    "met": met, "missed_by": None})
    for base in ("gmm", "lwr"):
        if base in methods:
            b, L = methods[base]["all"], methods[learned]["all"]
            worse = (b["success_rate"] or 0) < (L["success_rate"] or 0)
            zones = b["failure_zones"]
            fails = sum(zones.values())
            aliased = zones.get("hole_wall", 0) + zones.get("corner", 0)
            out.append({"target": f"{LABELS[base]} does measurably worse, failures on the aliased states",
                        "measured": f"success {b['successes']}/{b['trials']} vs {L['successes']}/{L['trials']}; "
                                    f"{aliased}/{fails} failures with the ball at the hole wall or its corners",
                        "met": worse and (fails == 0 or aliased / fails >= 0.5), "missed_by": None})
    return out


def _fmt(x, unit=" s"):
    return "—" if x is None else f"{x:g}{unit}"


def write_report(summary: dict, path) -> Path:
    """``report.md`` from the evaluation summary (every number comes from ``summary``)."""
    s = summary
    L = []
    a = L.append
    a("# Ball-in-box: learning, reproduction and the thesis's comparisons\n")
    a(f"Generated by `{s['command']}` at git `{s.get('git_sha', '?')}`; dataset `{s['dataset']}`; "
      f"{s['plan']['trials_per_position']} trial(s) per trained position, {s['plan']['n_random']} random starts, "
      f"{s['plan'].get('n_overshoot', 0)} overshoot starts (the ball sent rolling past the hole), "
      f"time cap {s['plan']['cap_s']:g} s of sim time, episode seeds {s['plan']['seed']}+i for every method.\n")
    a("![scene](scene.png)\n")
    a(f"Scene: {s.get('render', {}).get('note', '')}\n")
    lr = s["learning"]
    a("## Input selection (thesis §3.3, Figs. 3.3–3.5)\n")
    a(f"Selected inputs: **{', '.join(lr['selected'])}** (MIFS-U, k = {lr['k']}). The thesis found {{Tx, Ty, Fx}}.\n")
    a(lr.get("physics_note", "") + "\n")
    a("![MI](mi_bars.png) ![MIFS-U](mifs_iterations.png)\n")
    a("![clusters](torque_clusters.png)\n")
    a("## Model (thesis §4.3, Figs. 4.2–4.3)\n")
    picks = ", ".join(str(x.get("n_states")) for x in lr.get("sensitivity") or [])
    a(f"BIC picks **{lr['n_states']} states** over {lr['bic_range']}{lr.get('bic_range_note', '')}; "
      + (f"at 0.5x/2x the learning rate it picks {picks}.\n" if picks else
         "the 0.5x/2x learning-rate check was not run (--no-sensitivity).\n"))
    a("![BIC](bic.png) ![states](hmm_states.png) ![A](transition_matrix.png)\n")
    a("## Open-loop query data (held-out demonstrations)\n")
    a("Each learned model on a held-out demonstration's compensated wrench, without the arm (open loop). "
      "Velocity: the policy's command against the recorded command [rad/s]; a pose model's command servoes "
      "its own integrated command, which drifts from the demonstrated arm when nothing closes the loop, so "
      "this column says little for it. Fitted: against what the model was fitted to (jobs/learn.py, "
      "'Outputs') — a pose model's learned pose against the demonstration's joint angles since its start "
      "0.4 s ahead [rad]; a velocity model's command against the recorded command low-passed as the learner "
      "filtered it [rad/s].\n")
    a("| method | bags | velocity RMSE joint_5 / joint_6 (median over bags) | velocity correlation joint_5 / "
      "joint_6 | fitted RMSE | fitted correlation |")
    a("|---|---|---|---|---|---|")
    for m, q in s.get("open_loop", {}).items():
        a(f"| {LABELS.get(m, m)} | {q['n_bags']} | {q['rmse_j5']} / {q['rmse_j6']} | {q['corr_j5']} / {q['corr_j6']} | "
          f"{q.get('rmse_int_j5', '—')} / {q.get('rmse_int_j6', '—')} | "
          f"{q.get('corr_int_j5', '—')} / {q.get('corr_int_j6', '—')} |")
    a("\n![streams](streams.png)\n")
    a("## Closed-loop trials through the graph (Fig. 4.6)\n")
    a("| method | trained: success | trained: median [s] (censored) | q1–q3 of successes | random: success | "
      "random: median [s] | overshoot: success | passed the hole: out / trials | failure zones | "
      "wall time [s] | RTF |")
    a("|---|---|---|---|---|---|---|---|---|---|---|")
    for m, st in s["methods"].items():
        tr, rn, ov, al = st["trained"], st["random"], st.get("overshoot", {}), st["all"]
        ts = tr["times_of_successes"]
        spread = f"{ts['q1']}–{ts['q3']}" if ts.get("n") else "—"
        over = f"{ov['successes']}/{ov['trials']}" if ov.get("trials") else "—"
        passed = f"{al.get('out_after_passing_the_hole', 0)} / {al.get('passed_the_hole', 0)}"
        a(f"| {LABELS.get(m, m)} | {tr['successes']}/{tr['trials']} | {_fmt(tr['median_time_s_censored'])} | "
          f"{spread} | {rn['successes']}/{rn['trials']} | {_fmt(rn['median_time_s_censored'])} | {over} | "
          f"{passed} | {al['failure_zones'] or '—'} | {st.get('job_wall_s', '—')} | {st.get('real_time_factor', '—')} |")
    a("\nMedians count a failed trial as +inf (a method that failed half its trials of a group has no finite "
      "median, shown —). \"Passed the hole\": trials (of every start) in which the ball rolled over the hole "
      "along the hole wall at least once without going out (eval.trials.passes_over_the_hole), and how many of "
      "those went out in the end.\n")
    a("![times](time_comparison.png)\n")
    if s.get("paired_with_hmm_bic"):
        a("Paired with HMM + GMRa (BIC), trial by trial on the same starts and seeds (a failure counts as the "
          "cap; eval.trials.paired_comparison):\n")
        a("| method | slower / faster / tied | median time ratio | Wilcoxon signed-rank p |")
        a("|---|---|---|---|")
        for m, c in s["paired_with_hmm_bic"].items():
            a(f"| {LABELS.get(m, m)} | {c['slower']} / {c['faster']} / {c['ties']} of {c['n']} | "
              f"{_fmt(c['median_ratio'], '')} | {_fmt(c['wilcoxon_p'], '')} |")
        a("")
    a("## Targets of issue 5\n")
    a("| target | measured | met | missed by |")
    a("|---|---|---|---|")
    for t in s.get("targets", []):
        a(f"| {t['target']} | {t['measured']} | {'yes' if t['met'] else '**no**'} | {t['missed_by'] or ''} |")
    a("\n## Budget\n")
    a(f"{s.get('budget_note', '')}\n")
    for n in s.get("notes", []):
        a(f"- {n}")
    Path(path).write_text("\n".join(L) + "\n")
    return Path(path)
