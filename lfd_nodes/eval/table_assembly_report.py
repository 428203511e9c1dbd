"""Figures and report of the table-assembly evaluation, in the spirit of thesis Figs. 3.8, 5.2–5.7.

:func:`evaluate` (called by :mod:`lfd_nodes.jobs.table_assembly`) reads the
dataset, the models and every trial bag, computes the numbers of
:mod:`lfd_nodes.eval.table_assembly`, draws the figures and writes
``report.md`` and returns the summary (``summary.json``). Every number in
the report comes from these bags and models.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from lfd_nodes.eval.plots import _save
from lfd_nodes.eval.table_assembly import (BEFORE_CAPTURE_S, demo_phases, evaluate_model_trials, leg_association,
                                           leg_pushed, read_trial, recovery, teacher_truth)

import matplotlib.pyplot as plt  # noqa: E402  (plots set the Agg backend)

MODELS = ("full", "force_only", "leg_only")
LABELS = {"full": "force + leg frame (full)", "force_only": "force only (robot frame)",
          "leg_only": "leg frame only (no wrench)"}
COLORS = plt.cm.tab10.colors


def fig_mi(selection, path):
    """Fig. 3.8: MI of each wrench component with each end-effector coordinate."""
    names = list(selection["mi"])
    mi = np.array([selection["mi"][n] for n in names])
    fig, ax = plt.subplots(figsize=(7, 3.2))
    w = 0.8 / mi.shape[1]
    for j, out in enumerate("xyz"):
        ax.bar(np.arange(len(names)) + (j - 1) * w, mi[:, j], w, label=out)
    ax.set_xticks(range(len(names)), names)
    ax.set_ylabel("MI [nats]")
    ax.set_title(f"MI with the end-effector position; phi={selection['phi']} selects "
                 f"{selection['threshold_names']}, K=3 {selection['k3_names']}", fontsize=9)
    ax.legend(fontsize=8)
    return _save(fig, path)


def fig_demo_streams(trial, path):
    """Fig. 5.2: one demonstration: position, velocity, forces, torques, leg relative to the tool."""
    t = (trial["t_ns"] - trial["t_ns"][0]) * 1e-9
    x = trial["x"]
    v = np.gradient(x, t, axis=0)
    li = np.searchsorted(trial["leg_t"], trial["t_ns"], side="right") - 1
    leg = trial["leg"][li.clip(0)]
    rel = leg[:, :3] - x
    compliant = trial["thread"] < 0
    fig, axes = plt.subplots(5, 1, figsize=(8, 9), sharex=True)
    rows = [(x, "x [m]"), (v, "dx/dt [m/s]"), (trial["wrench"][:, :3], "F [N]"),
            (trial["wrench"][:, 3:], "T [N m]"), (rel, "leg - tool [m]")]
    for ax, (y, label) in zip(axes, rows):
        for k, c in enumerate("xyz"):
            ax.plot(t, y[:, k], lw=0.8, label=c)
        ax.set_ylabel(label, fontsize=8)
        ax.fill_between(t, 0, 1, where=compliant, color="gold", alpha=0.25, transform=ax.get_xaxis_transform())
    axes[0].legend(fontsize=7, ncol=3)
    axes[0].set_title("a demonstration (shaded: before the leg is in its thread)", fontsize=9)
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def _ellipse(ax, mu, cov, color):
    w, V = np.linalg.eigh(cov)
    a = np.linspace(0, 2 * np.pi, 60)
    pts = mu[:, None] + V @ (np.sqrt(np.maximum(w, 0))[:, None] * np.array([np.cos(a), np.sin(a)]) * 2)
    ax.plot(pts[0], pts[1], color=color, lw=1.2)


def fig_components(dataset, model, phases, legs, path):
    """Fig. 5.3: training positions (x–y) coloured by their most influential component, with the
    product Gaussians (2 sigma, x–y) at each leg's mean frames while screwing and while carried."""
    h, _ = model.responsibilities(dataset.x, dataset.wrench, dataset.leg)
    best = h.argmax(axis=1)
    fig, ax = plt.subplots(figsize=(6, 5))
    for i in range(model.n_components):
        sel = best == i
        ax.scatter(dataset.x[sel, 0], dataset.x[sel, 1], s=2, color=COLORS[i], label=f"component {i}")
    for leg in range(4):
        sel = (phases == 1) & (legs == leg)
        if not sel.any():
            continue
        A, b = model.frames_for(dataset.leg[sel][:1], n=1)
        means, covs = model.pgmm.product(A[0], b[0])
        for i in range(model.n_components):
            _ellipse(ax, means[i, :2], covs[i, :2, :2], COLORS[i])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("PGMM components (ellipses: product Gaussians at a screwing frame of each leg)", fontsize=8)
    ax.legend(fontsize=7, markerscale=4)
    return _save(fig, path)


def fig_stiffness_bars(facts, path):
    """Fig. 5.4: trace of each component's stiffness, WLS vs inverse covariance, over the compliant one."""
    tw = np.asarray(facts["trace_wls"])
    ti = np.asarray(facts["trace_inv"])
    soft = facts.get("compliant_components", [facts["compliant_component"]])
    fig, ax = plt.subplots(figsize=(6, 3.2))
    idx = np.arange(len(tw))
    ax.bar(idx - 0.2, tw / max(float(np.mean(tw[soft])), 1e-9), 0.4, color="lightblue",
           label="WLS + nearest SPSD")
    ax.bar(idx + 0.2, ti / float(np.mean(ti[soft])), 0.4, color="lightcoral", label="inverse covariance")
    ax.set_yscale("log")
    ax.set_xticks(idx, [f"{i}{' (compliant)' if i in soft else ''}" for i in idx], fontsize=8)
    ax.set_ylabel("trace / mean trace(compliant)")
    ax.set_title(f"stiff/compliant trace ratio: WLS {facts['trace_ratio_wls']:.2f}, "
                 f"inverse covariance {facts['trace_ratio_inv']:.2f} (thesis 10.12 vs 5.19)", fontsize=8)
    ax.legend(fontsize=8)
    return _save(fig, path)


def fig_reproductions(replays, path, title):
    """Fig. 5.5: influences h_i and the blended stiffness trace over time, one trial per leg."""
    items = list(replays.items())[:4]   # (bag name, (trial, replay))
    fig, axes = plt.subplots(len(items), 1, figsize=(8, 2.2 * len(items) + 0.5), sharex=False, squeeze=False)
    for ax, (name, (trial, rep)) in zip(axes[:, 0], items):
        t = (trial["t_ns"] - trial["t_ns"][0]) * 1e-9
        for i in range(rep["h"].shape[1]):
            ax.plot(t, rep["h"][:, i], color=COLORS[i], lw=0.9, label=f"h{i}")
        ax2 = ax.twinx()
        ax2.plot(t, rep["trace"], "k--", lw=0.8, label="trace K")
        ax2.set_ylabel("trace K [N/m]", fontsize=7)
        captured = trial["thread"] >= 0
        ax.fill_between(t, 0, 1, where=captured, color="grey", alpha=0.15, transform=ax.get_xaxis_transform())
        ax.set_ylabel(f"{name}\nleg {trial['leg_index']}", fontsize=7)
        ax.set_ylim(-0.05, 1.05)
    axes[0, 0].legend(fontsize=6, ncol=6)
    axes[0, 0].set_title(title + " (grey: leg in its thread)", fontsize=9)
    axes[-1, 0].set_xlabel("t [s]")
    return _save(fig, path)


def fig_axes(trial, rep, path):
    """Fig. 5.6: stiffness along each Cartesian axis and the forces/torques of one reproduction."""
    t = (trial["t_ns"] - trial["t_ns"][0]) * 1e-9
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for k, c in enumerate("xyz"):
        axes[0].plot(t, trial["x"][:, k] - trial["x"][0, k], label=c, lw=0.8)
        axes[1].plot(t, rep["stiffness_diag"][:, k], label=f"K{c}{c}", lw=0.8)
        axes[2].plot(t, trial["wrench"][:, k], label=f"F{c}", lw=0.8)
        axes[2].plot(t, trial["wrench"][:, 3 + k], "--", label=f"T{c}", lw=0.8)
    axes[0].set_ylabel("x - x(0) [m]")
    axes[1].set_ylabel("K [N/m]")
    axes[2].set_ylabel("F [N], T [N m]")
    for ax in axes:
        ax.legend(fontsize=6, ncol=6)
    axes[0].set_title(f"reproduction, leg {trial['leg_index']}: stiffness per axis", fontsize=9)
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def fig_unseen(per_model, path):
    """Fig. 5.7: blended stiffness trace in the two unseen situations, for each model."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for ax, scenario in zip(axes, ("centre", "tilted")):
        for j, (name, res) in enumerate(per_model.items()):
            level = res["totals"]["levels"]["level"]
            first = True
            for bag, (trial, rep) in res["_replays"].items():
                if trial["scenario"] != scenario:
                    continue
                t = (trial["t_ns"] - trial["t_ns"][0]) * 1e-9
                ax.plot(t, rep["trace"] / level, color=COLORS[j], lw=0.8, label=LABELS[name] if first else None)
                first = False
        ax.axhline(1.0, color="k", lw=0.6, ls=":")
        ax.set_yscale("symlog", linthresh=0.1)
        ax.set_ylabel(f"{scenario}\ntrace K / model level")
        ax.legend(fontsize=7)
    axes[0].set_title("unseen situations: above 1 = stiffer than the middle of the model's levels", fontsize=9)
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def fig_unseen_scene(per_model, path):
    """Fig. 5.7's pictures: the full model's first centre and first tilted trial, rendered off-screen
    (:func:`lfd_nodes.eval.render.snapshots`, in a child process: the GL back-end must be chosen
    before MuJoCo is imported) in the middle of the time person 1 pushes the leg. Returns the path,
    or None with the reason printed when no GL back-end works here."""
    import subprocess
    import sys

    items = []
    for scenario in ("centre", "tilted"):
        for bag, (trial, rep) in per_model.get("full", {}).get("_replays", {}).items():
            if trial["scenario"] != scenario:
                continue
            pushing = leg_pushed(trial)
            if pushing.any():
                k = np.flatnonzero(pushing)
                at = (trial["t_ns"][k[len(k) // 2]] - trial["t_ns"][0]) * 1e-9
                items.append((str(trial["path"]), float(at), f"{scenario}: {bag}"))
                break
    if not items:
        return None
    code = f"from lfd_nodes.eval.render import snapshots; snapshots({items!r}, {str(path)!r})"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    if out.returncode != 0:
        print(f"unseen-situation pictures not rendered: {out.stderr.strip().splitlines()[-1:]}")
        return None
    return Path(path)


def _fmt(v, d=2):
    return "n/a" if v is None else (f"{v:.{d}f}" if isinstance(v, float) else str(v))


def evaluate(dataset_folder, models_dir, trials_root, results_dir, *, runs=None, progress=print,
             leg_gate=None) -> dict:
    """Numbers, figures and ``report.md`` (module notes); returns the summary dict.

    ``leg_gate``: the controllers' leg-frame gate in the trials (None: the controller's default),
    so the replays run the policy the trials ran."""
    from lfd_nodes.jobs.learn_table import load_table_dataset
    from lfd_nodes.learning.model_io import load_model

    results_dir = Path(results_dir)
    figs = results_dir / "figures"
    learn = json.loads((Path(models_dir) / "learn_summary.json").read_text())
    data = load_table_dataset(dataset_folder, rate_hz=learn["rate_hz"])
    phases, legs = demo_phases(data)
    full = load_model(Path(models_dir) / "full.npz")
    truth = teacher_truth(data)
    summary = {"dataset": str(dataset_folder), "models": str(models_dir), "selection": learn["selection"],
               "learning": {}, "reproduction": {}, "runs": runs or {}}
    from lfd_nodes.control.impedance_policy import DEFAULT_LEG_GATE, PolicyLimits, leg_gate_d2
    summary["leg_gate"] = DEFAULT_LEG_GATE if leg_gate is None else float(leg_gate)
    summary["leg_gate_d2"] = leg_gate_d2(summary["leg_gate"]) if summary["leg_gate"] < 1.0 else None
    for name in MODELS:
        if name not in learn["models"]:
            continue
        facts = learn["models"][name]
        model = load_model(Path(models_dir) / f"{name}.npz")
        summary["learning"][name] = {
            "features": facts["features"], "frames": facts["frames"], "converged": facts["converged"],
            "n_components": model.n_components,
            "compliant_component": facts["compliant_component"],
            "compliant_components": facts.get("compliant_components", [facts["compliant_component"]]),
            "association": leg_association(data, model, phases, legs),
            "recovery": recovery(facts, truth)}
    per_model = {}
    for name in MODELS:
        tdir = Path(trials_root) / name
        if not tdir.is_dir():
            continue
        progress(f"  evaluating the {name} trials")
        owners = summary["learning"].get(name, {}).get("association", {}).get("owner", {})
        per_model[name] = evaluate_model_trials(tdir, Path(models_dir) / f"{name}.npz", progress=progress,
                                                limits=PolicyLimits(leg_gate=summary["leg_gate"]),
                                                screw_components=sorted(set(owners.values())) or None)
        summary["reproduction"][name] = {"totals": per_model[name]["totals"], "trials": per_model[name]["trials"]}
    figures = {"mi": fig_mi(learn["selection"], figs / "mi.png"),
               "components": fig_components(data, full, phases, legs, figs / "components.png"),
               "stiffness_bars": fig_stiffness_bars(learn["models"]["full"], figs / "stiffness_bars.png")}
    first_demo = read_trial(data.bags[0])
    figures["demo"] = fig_demo_streams(first_demo, figs / "demo_streams.png")
    if "full" in per_model:
        reps = per_model["full"]["_replays"]
        by_leg = {}
        for bag, (trial, rep) in reps.items():
            if trial["scenario"] == "assemble" and trial["leg_index"] not in {tr["leg_index"] for tr, _ in by_leg.values()}:
                by_leg[bag] = (trial, rep)
        figures["reproduction"] = fig_reproductions(by_leg, figs / "reproduction.png",
                                                    "full model, one trial per leg")
        if by_leg:
            trial, rep = next(iter(by_leg.values()))
            figures["axes"] = fig_axes(trial, rep, figs / "stiffness_axes.png")
        scene = fig_unseen_scene(per_model, figs / "unseen_scene.png")
        if scene is not None:
            figures["unseen_scene"] = scene
    if per_model:
        figures["unseen"] = fig_unseen(per_model, figs / "unseen.png")
    summary["figures"] = {k: str(Path(v).relative_to(results_dir)) for k, v in figures.items()}
    summary["targets"] = targets(summary)
    write_report(summary, results_dir / "report.md")
    return summary


def targets(summary) -> list:
    """The issue's targets, measured (met or not)."""
    rows = []
    learn = summary["learning"].get("full", {})
    assoc = learn.get("association", {})
    owners = assoc.get("owner", {})
    soft = learn.get("compliant_components", [])
    cowners = assoc.get("compliant_owners", [])
    ok = (bool(cowners) and set(cowners) <= set(soft) and len(set(owners.values())) == len(owners) == 4
          and not set(owners.values()) & set(soft))
    n_k = learn.get("n_components")
    why = ("" if n_k == 5 else "; not 5: with 5, EM merged a leg's screwing into a compliant component "
           "(learn_table notes, step 3; bench/diag_table_components.py)")
    rows.append(("EM finds ONE compliant component, with the thesis's 5 components",
                 f"{n_k} components, {len(soft)} compliant ({soft}){why}",
                 ok and len(soft) == 1 and n_k == 5))
    rows.append(("EM ties the compliant phase to compliant components and one stiff component to each leg "
                 "(not assigned)",
                 f"compliant phase -> components {cowners} (compliant by their WLS traces: {soft}); "
                 f"legs -> {owners}", ok))
    rep = summary["reproduction"].get("full", {}).get("totals", {})
    rows.append(("stiff/compliant trace ratio in reproduction >= 5 (mean over assembly trials; min)",
                 f"{_fmt(rep.get('ratio_mean'))} (min {_fmt(rep.get('ratio_min'))})",
                 rep.get("ratio_min") is not None and rep["ratio_min"] >= 5))
    uc = rep.get("unseen_compliant", {})
    rows.append(("full model compliant in both unseen situations, every trial",
                 ", ".join(f"{s}: {k}/{n}" for s, (k, n) in uc.items()),
                 bool(uc) and all(k == n and n > 0 for k, n in uc.values())))
    for name in ("force_only", "leg_only"):
        t = summary["reproduction"].get(name, {}).get("totals", {})
        u = t.get("unseen_compliant", {})
        failed = [s for s, (k, n) in u.items() if k < n]
        measured = ", ".join(f"{s}: compliant {k}/{n}" for s, (k, n) in u.items()) or "not run"
        if u:
            measured += (f"; its assembly trials: trace ratio mean {_fmt(t.get('ratio_mean'))} "
                         f"(min {_fmt(t.get('ratio_min'))})")
        seen, screw = t.get("leg_d2_unseen_push"), t.get("leg_d2_screwing")
        if seen and screw:
            measured += (f"; leg-frame d² to the nearest component EM tied to a leg's screwing (median "
                         f"per trial): unseen pushes "
                         f"{seen[0]:.0f}–{seen[1]:.0f}, screwing {screw[0]:.1f}–{screw[1]:.1f}")
        rows.append((f"{name} fails at least one unseen situation", measured, bool(failed)))
    rec = learn.get("recovery", {})
    rows.append(("trace ratio of both estimators (thesis 10.12 WLS vs 5.19 inverse covariance)",
                 f"WLS {_fmt(rec.get('trace_ratio_wls'))}, inverse covariance {_fmt(rec.get('trace_ratio_inv'))}",
                 None))
    return [{"target": a, "measured": b, "met": c} for a, b, c in rows]


def _replay_ok(m) -> str:
    """Does the replay reproduce the recorded commands? When it does not (a lockstep wait timed
    out, or under heavy load a mocap frame reached the controller a tick after the tick it is
    stamped for: its model steps then start one tick later), the trial's traces are what the
    policy does with every input on time, not exactly what the controller did."""
    d = m.get("command_mismatch_n")
    return "n/a" if d is None else ("yes" if d < 1e-6 else f"**no** ({d:.2g} N)")


def write_report(summary, path) -> Path:
    path = Path(path)
    L = ["# table_assembly: people, learning, reproduction (thesis §1.4.3, §3.4.3, §5)", "",
         f"Dataset `{summary['dataset']}`, models `{summary['models']}`. Every number below comes from "
         "these bags and models (`python -m lfd_nodes.jobs.table_assembly`).", "",
         "## Targets (issue 7), measured", "", "| target | measured | met |", "|---|---|---|"]
    for t in summary["targets"]:
        met = {True: "yes", False: "**no**", None: "(reported)"}[t["met"]]
        L.append(f"| {t['target']} | {t['measured']} | {met} |")
    sel = summary["selection"]
    L += ["", "## Selection (§3.4.3, Fig. 3.8)", "",
          f"MIFS-U with phi = {sel['phi']}: {sel['threshold_names']} (ratios {[round(r, 3) for r in sel['ratios'] if r is not None]}); "
          f"K = 3: {sel['k3_names']}. Thesis: {{Tx, Ty, Fx}} with K = 3, {{Tx, Ty}} with phi = 0.4.", "",
          f"![MI]({summary['figures']['mi']})", "", "## Learning (§5.1–5.2)", ""]
    for name, l in summary["learning"].items():
        rec = l["recovery"]
        L += [f"### {name}: features {l['features']}, frames {l['frames']}, EM converged {l['converged']}", "",
              f"- compliant components (WLS trace < the stiffest's / 5): "
              f"{l.get('compliant_components', [l['compliant_component']])}; influences in the "
              f"compliant phase {l['association'].get('compliant')}; per leg while screwing "
              f"{l['association'].get('stiff')}",
              f"- stiff/compliant trace ratio: WLS {_fmt(rec['trace_ratio_wls'])}, inverse covariance "
              f"{_fmt(rec['trace_ratio_inv'])}",
              f"- teacher's true stiffness (mean over the demonstrations, N/m): hold {rec['true_hold_diag']}, "
              f"follow {rec['true_follow_diag']}; WLS of the compliant components {rec['compliant_wls_diag']}",
              "- stiff components, WLS diagonal and WLS / true hold: "
              + "; ".join(f"{r['component']}: {r['wls_diag']} ({r['wls_over_true']}, trace {r['trace_over_true']})"
                          for r in rec["stiff_components"]), ""]
    L += [f"![streams of a demonstration]({summary['figures']['demo']})", "",
          f"![components]({summary['figures']['components']})", "",
          f"![stiffness]({summary['figures']['stiffness_bars']})", "", "## Reproduction (§5.3.2)", "",
          f"The controller's leg-frame gate (`lfd_nodes/control/impedance_policy.py`, module notes): "
          f"leg_gate {summary.get('leg_gate', 'n/a')} — a component acts only while the end effector lies "
          f"within d² {_fmt(summary.get('leg_gate_d2'))} of its leg-frame Gaussian; \"gated\" columns: the "
          f"share of Eq. (5.2)'s influence removed (compliant), mean over the screwing / pushed window; "
          f"\"screw leg-frame d²\": the median, over the screwing window (assembly) or the pushed window "
          f"(unseen situations), of the end effector's smallest leg-frame d² to a component EM tied to a "
          f"leg's screwing (the learning section's \"per leg while screwing\") — how far, for vision alone, "
          f"the leg is from being screwed (`eval/table_assembly.screw_leg_d2`).", ""]
    for name, r in summary["reproduction"].items():
        t = r["totals"]
        L += [f"### {name}", "",
              f"{t['n_trials']} trials; legs screwed home {t['screwed_home']}/{t['assemble_trials']}; "
              f"trace ratio mean {_fmt(t['ratio_mean'])}, min {_fmt(t['ratio_min'])}; unseen compliant "
              f"{t['unseen_compliant']}; stiff in the {BEFORE_CAPTURE_S:g} s before a capture (the leg placed over "
              f"its thread, §1.4.3) {tuple(t.get('stiff_before_capture', ()))}; "
              f"model level {t['levels']['level']:.1f} N/m; replay vs recorded "
              f"command, max |diff| {_fmt(t['max_command_mismatch_n'], 6)} N; trials whose leg left the "
              f"workspace (> 2 m from the base: not valid) {t.get('legs_out_of_workspace', 'n/a')}", "",
              "| bag | scenario | leg | captured | home | trace compliant | trace before capture | trace stiff | ratio | trace pushed (mean) | compliant pushed | gated screwing | gated pushed | screw leg-frame d² | replay = commands | leg range m |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for m in r["trials"]:
            L.append(f"| {m['bag']} | {m['scenario']} | {m['leg']} | {m['captured']} | {m['screwed_home']} | "
                     f"{_fmt(m['trace_compliant_phase'], 1)} | {_fmt(m.get('trace_before_capture'), 1)} | "
                     f"{_fmt(m['trace_stiff_phase'], 1)} | "
                     f"{_fmt(m['ratio'])} | {_fmt(m.get('trace_push_mean'), 1)} | {m['compliant_while_pushed']} | "
                     f"{_fmt(m.get('gated_screwing'), 3)} | {_fmt(m.get('gated_push'), 3)} | "
                     f"{_fmt(m.get('leg_d2_screwing') if m['scenario'] == 'assemble' else m.get('leg_d2_push'), 1)} | "
                     f"{_replay_ok(m)} | {_fmt(m.get('leg_range_m'), 2)} |")
        L.append("")
    for key, cap in (("reproduction", "influences and stiffness in reproduction (Fig. 5.5)"),
                     ("axes", "stiffness per axis (Fig. 5.6)"), ("unseen", "unseen situations (Fig. 5.7)"),
                     ("unseen_scene", "the unseen situations, rendered from the full model's trial bags "
                                      "(`scripts/render.sh` makes the whole video)")):
        if key in summary["figures"]:
            L += [f"![{cap}]({summary['figures'][key]})", ""]
    if summary.get("runs"):
        L += ["## Runs", ""]
        for name, s in summary["runs"].items():
            L.append(f"- {name}: {s.get('demos')} bags, {s.get('losses')} lost, real-time factor "
                     f"{s.get('real_time_factor')}, job {s.get('job_wall_s')} s")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(L) + "\n")
    return path
