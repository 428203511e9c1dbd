"""Pouring evaluation pieces (issue 6 item 4): trial plan, outcomes from bags, statistics, figures.

A reproduction trial is ONE drink: an episode of the ``pouring`` rig from a
fill level (``{"fill_ml": V}``, the bottle as a rig parameter), the robot at
the start pose, the controller (``mode gmra_position``) pouring with the
HMM or the PHMM and returning; the trial runs to its cap. The volume poured
is what the glass holds at the end plus what is still in flight
(``task/volumes``: ground truth the evaluation reads, the controller never).

Why one drink per trial, when the teacher poured four in a row: the
thesis's PHMM takes θ "at the start of the demonstration m" (§4.4.2.1) and
the reproductions of Figs. 4.9–4.10 are single drinks from given fill
levels; a drink from a fill level is the unit both models are judged on.
For the held-out execution the fill levels are those its drinks started
from (read from its bag's ground truth, to set the sim's initial
condition only), so each reproduction starts where the teacher's drink did.

Figures (thesis Figs. 4.7–4.11): :func:`models_over_data` (the states'
ellipses over the training data in the (Tx, q6) and (Fz, q6) planes; the
PHMM's at each training θ and at an unseen θ), :func:`reproductions`
(q6 and the selected wrench over time, teacher drinks vs reproductions at
two fill levels), :func:`activation` (GMRa's normalised forward variable
over a trial, replayed on the trial bag's own recorded inputs by the same
:class:`~lfd_nodes.control.next_position.NextPositionPolicy`),
:func:`volumes_bar` (ml per drink, every set, both models, the teacher).

Tables of the states (the report's "states entered" and "The HMM's states in
physical units"): :func:`state_entries` (the states a trial's forward variable
went through, replayed as the activation figure is, with the ml poured at each
first entry), :func:`state_bands` (an HMM's states in physical units) and
:func:`rest_load_map` (the line that reads a state's load as ml in the bottle).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lfd_nodes.eval.plots import _save  # noqa: E402  (one figure writer for every report)

DRINK_ML = 100.0
ABSORBING = 0.999      # a self-transition at least this: the state is reported as absorbing, not as a stay
TRIAL_TOPICS = ["joint_states", "ft_sensor/compensated", "robot/joint_command", "task/volumes", "task/pour",
                "task/events", "episode"]




def _volumes(bag):
    """(stamps_ns, (N, 3) ml [bottle, glass, in flight]) of ``task/volumes``."""
    topic = next((t for t in bag.topics if t.endswith("task/volumes")), None)
    if topic is None:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 3))
    t, v = [], []
    for m in bag.decoded(topics=[topic]):
        st = m.data.header.stamp
        t.append(st.sec * 10 ** 9 + st.nanosec)
        v.append((m.data.point.x, m.data.point.y, m.data.point.z))
    return np.asarray(t, dtype=np.int64), np.asarray(v, dtype=float)


def trial_outcome(path) -> dict:
    """One reproduction trial bag → fill, poured ml, spill, how far joint 6 turned."""
    from lfd_nodes.bag.reader import open_bag, read_joint_states

    path = Path(path)
    bag = open_bag(path)
    meta = bag.metadata.get("lfd_demo", {})
    if not meta:
        raise ValueError(f"{path}: no lfd_demo metadata: not a trial bag")
    ic = json.loads(meta.get("initial_condition", "null")) or {}
    _, v = _volumes(bag)
    if len(v) == 0:
        raise ValueError(f"{path}: no task/volumes: cannot say what was poured")
    _, names, pos, _, _ = read_joint_states(bag, next(t for t in bag.topics if t.endswith("/joint_states")))
    j6 = list(names).index("joint_6")
    losses = json.loads(meta.get("losses", "{}"))
    pour = None
    topic = next((t for t in bag.topics if t.endswith("task/pour")), None)
    spilled = 0.0
    if topic is not None:
        for m in bag.decoded(topics=[topic]):
            pour = m.data.point
        spilled = float(pour.z) if pour is not None else 0.0
    return {"bag": path.name, "index": int(meta.get("index", -1)), "fill_ml": float(ic.get("fill_ml", math.nan)),
            "label": ic.get("label", ""), "poured_ml": round(float(v[-1, 1] + v[-1, 2]), 2),
            "spilled_ml": round(spilled, 2), "bottle_end_ml": round(float(v[-1, 0]), 2),
            "max_tilt_deg": round(float(np.degrees(np.max(np.abs(pos[:, j6] - pos[0, j6])))), 2),
            "end_tilt_deg": round(float(np.degrees(abs(pos[-1, j6] - pos[0, j6]))), 2),
            "duration_s": round((int(meta["end_ns"]) - int(meta["start_ns"])) * 1e-9, 3),
            "deterministic": bool(losses.get("deterministic", True))}


def drink_starts(path) -> list:
    """ml in the bottle at the start of each drink of one execution bag (ground
    truth at the rest before each excursion; evaluation only)."""
    from lfd_nodes.bag.reader import open_bag, read_joint_states
    from lfd_nodes.jobs.learn_pouring import segment_drinks

    bag = open_bag(path)
    stamps, _, pos, _, _ = read_joint_states(bag, next(t for t in bag.topics if t.endswith("/joint_states")))
    vt, v = _volumes(bag)
    return [round(float(np.interp(stamps[a], vt, v[:, 0])), 1) for a, _ in segment_drinks(pos, stamps_ns=stamps)]


def volume_statistics(ml) -> dict:
    """Per-drink ml → mean, std, error vs 100 ml, count within ±15 / ±25 ml."""
    a = np.asarray([x for x in ml if x is not None and math.isfinite(x)], dtype=float)
    if a.size == 0:
        return {"n": 0}
    err = a - DRINK_ML
    return {"n": int(a.size), "mean": round(float(a.mean()), 2), "std": round(float(a.std()), 2),
            "min": round(float(a.min()), 2), "max": round(float(a.max()), 2),
            "mean_abs_error": round(float(np.abs(err).mean()), 2),
            "rms_error": round(float(np.sqrt((err ** 2).mean())), 2),
            "within_15": int((np.abs(err) <= 15).sum()), "within_25": int((np.abs(err) <= 25).sum())}


# -- figures ------------------------------------------------------------------------------

def _ellipse(ax, mean, cov, color, **kw):
    vals, vecs = np.linalg.eigh(cov)
    t = np.linspace(0, 2 * math.pi, 60)
    pts = (vecs @ (np.sqrt(np.maximum(vals, 0))[:, None] * 2.0 * np.vstack([np.cos(t), np.sin(t)]))).T + mean
    ax.plot(pts[:, 0], pts[:, 1], color=color, **kw)


def models_over_data(X, lengths, hmm, phmm, thetas, theta_new, columns, mean, scale, path) -> Path:
    """Figs. 4.7/4.8: states (2σ ellipses, raw units) over the training columns.

    ``X`` raw ``[selected, q, q_next]`` rows (the HMM's training data),
    ``hmm`` over standardised columns; ``phmm`` drawn at each training θ
    (thin) and at ``theta_new`` (thick, Fig. 4.11(a))."""
    names = list(columns)
    q6 = names.index("joint_6/position")
    pairs = [(names.index(c), q6) for c in names if c in ("Tx", "Fz", "Ty")][:2]
    fig, axes = plt.subplots(2, len(pairs), figsize=(5.2 * len(pairs), 7.6), squeeze=False)
    colors = plt.cm.tab10(np.arange(10))
    for col, (a, b) in enumerate(pairs):
        idx = [a, b]
        s = scale[idx]
        m = mean[idx]
        for row, title in ((0, f"HMM ({hmm.n_states} states) over the training executions"),
                           (1, f"PHMM ({phmm.n_states} states): training θ (thin), unseen θ (thick)")):
            ax = axes[row, col]
            ax.plot(X[:, a], np.degrees(X[:, b]), ".", ms=1.5, color="0.3", alpha=0.4)
            if row == 0:
                for k in range(hmm.n_states):
                    mu = hmm.means_[k, idx] * s + m
                    cov = hmm.covars_[k][np.ix_(idx, idx)] * np.outer(s, s)
                    _ellipse_deg(ax, mu, cov, colors[k % 10], lw=1.5)
            else:
                for th, lw in [(t, 0.8) for t in thetas] + ([(theta_new, 2.2)] if theta_new is not None else []):
                    means = phmm.means_for(th)
                    for k in range(phmm.n_states):
                        mu = means[k, idx] * s + m
                        cov = phmm.covars_[k][np.ix_(idx, idx)] * np.outer(s, s)
                        _ellipse_deg(ax, mu, cov, colors[k % 10], lw=lw)
            ax.set_xlabel(names[a] + (" [N]" if names[a].startswith("F") else " [N m]"))
            ax.set_ylabel("q6 [deg]")
            ax.set_title(title, fontsize=9)
    return _save(fig, path)


def _ellipse_deg(ax, mu, cov, color, **kw):
    conv = np.array([1.0, math.degrees(1.0)])
    _ellipse(ax, mu * conv, cov * np.outer(conv, conv), color, **kw)


def _series(path, selected):
    from lfd_nodes.bag.dataset import WRENCH_NAMES
    from lfd_nodes.bag.reader import read_joint_states, read_wrench

    ws, w, _ = read_wrench(path, "/ft_sensor/compensated")
    js, names, pos, _, _ = read_joint_states(path, "/joint_states")
    j6 = list(names).index("joint_6")
    t0 = js[0]
    return ((js - t0) * 1e-9, np.degrees(pos[:, j6] - pos[0, j6]), (ws - t0) * 1e-9,
            w[:, [WRENCH_NAMES.index(c) for c in selected]])


def reproductions(cases, selected, path) -> Path:
    """Figs. 4.9/4.10: for each case ``(title, teacher_segments, {label: bag})``, q6 and
    the selected wrench over time; teacher drinks as ``(t, q6_deg, w)`` segments."""
    fig, axes = plt.subplots(1 + len(selected), len(cases), figsize=(5.4 * len(cases), 2.1 * (1 + len(selected))),
                             squeeze=False, sharex="col")
    styles = {"hmm": dict(color="tab:red", ls="--"), "phmm": dict(color="tab:blue", ls="-")}
    for c, (title, teacher, bags) in enumerate(cases):
        for seg in teacher:
            t, q6, w = seg
            axes[0, c].plot(t, q6, color="k", lw=0.8, alpha=0.6)
            for r in range(len(selected)):
                axes[r + 1, c].plot(t, w[:, r], color="k", lw=0.6, alpha=0.5)
        for label, bag in bags.items():
            if bag is None:
                continue
            tj, q6, tw, w = _series(bag, selected)
            st = styles.get(label, {})
            axes[0, c].plot(tj, q6, lw=1.4, label=label.upper(), **st)
            for r in range(len(selected)):
                axes[r + 1, c].plot(tw[::20], w[::20, r], lw=1.0, **st)
        axes[0, c].set_title(title, fontsize=9)
        axes[0, c].set_ylabel("q6 - q6(0) [deg]")
        axes[0, c].legend(fontsize=7)
        for r, n in enumerate(selected):
            axes[r + 1, c].set_ylabel(n)
        axes[-1, c].set_xlabel("t [s]")
    return _save(fig, path)


def activation(t, h, q6_deg, title, path) -> Path:
    """Fig. 4.11(b): GMRa's normalised forward variable h_i(t) over a trial, with q6."""
    fig, (a0, a1) = plt.subplots(2, 1, figsize=(7, 4.6), sharex=True)
    a0.plot(t[: len(q6_deg)], q6_deg, color="k")
    a0.set_ylabel("q6 - q6(0) [deg]")
    a0.set_title(title, fontsize=9)
    for k in range(h.shape[1]):
        a1.plot(t[: len(h)], h[:, k], label=f"state {k + 1}")
    a1.set_ylabel("h_i (GMRa weight)")
    a1.set_xlabel("t [s]")
    a1.legend(fontsize=7, ncol=h.shape[1])
    return _save(fig, path)


def _replay(model_path, bag_path):
    """(wrench stamp at each model step ns, h (steps, K), q6 at the steps deg from the first sample,
    the bag's first wrench stamp ns) of :func:`replay_activation`."""
    from lfd_nodes.bag.reader import read_joint_states, read_wrench
    from lfd_nodes.control.next_position import NextPositionPolicy

    policy = NextPositionPolicy.from_file(model_path, velocity_limits=np.full(6, 10.0))
    ws, w, _ = read_wrench(bag_path, "/ft_sensor/compensated")
    js, names, pos, _, _ = read_joint_states(bag_path, "/joint_states")
    pos_at = {int(s): p for s, p in zip(js, pos)}
    ss, hs, qs = [], [], []
    steps = 0
    for s, x in zip(ws, w):
        q = pos_at.get(int(s))
        if q is None:
            continue
        policy.update(int(s), x, q)
        if policy.n_steps != steps:
            steps = policy.n_steps
            ss.append(int(s))
            hs.append(policy.h)
            qs.append(math.degrees(q[5] - pos[0, 5]))
    return np.asarray(ss, dtype=np.int64), np.asarray(hs), np.asarray(qs), int(ws[0])


def replay_activation(model_path, bag_path):
    """Run :class:`NextPositionPolicy` on a trial bag's recorded (wrench, q) stream;
    returns (t at each model step s, h (steps, K), q6 at the steps deg). The same
    policy object the controller ran, on the same inputs."""
    ss, h, q6, origin = _replay(model_path, bag_path)
    return (ss - origin) * 1e-9, h, q6


def state_entries(model_path, bag_path) -> dict:
    """Where GMRa's forward variable went in a trial, replayed as :func:`replay_activation`
    does: ``{"entries": [{"state" (1-based), "t_s", "poured_ml"}], "changes": n}`` — the
    first model step at which each state became the likeliest, in order, with what the
    glass held (plus what was in flight) at that step (``task/volumes``, ground truth:
    evaluation only), and how often the likeliest state changed over the trial."""
    from lfd_nodes.bag.reader import open_bag

    ss, h, _, origin = _replay(model_path, bag_path)
    vt, v = _volumes(open_bag(bag_path))
    poured = (np.interp(ss, vt, v[:, 1] + v[:, 2]) if len(vt) and len(ss) else np.full(len(ss), np.nan))
    best = np.argmax(h, axis=1) if len(h) else np.zeros(0, dtype=int)
    entries, seen = [], set()
    for s, k, ml in zip(ss, best, poured):
        if int(k) not in seen:
            seen.add(int(k))
            entries.append({"state": int(k) + 1, "t_s": round((int(s) - origin) * 1e-9, 2),
                            "poured_ml": round(float(ml), 1)})
    return {"entries": entries, "changes": int(np.count_nonzero(np.diff(best)))}


def rest_load_map(thetas, components, starts_ml, selected):
    """ml in the bottle as a straight line of one load component of the compensated wrench at
    rest: ``(component, slope, intercept)`` fitted to the PHMM's training θ (``components``,
    one row per drink, at rest before the drink) and the ground-truth ml each of those drinks
    started from (evaluation only). The component is Tx if the model selected it, else Fz,
    else None is returned (no selected input is a load); None also with fewer than 2 drinks."""
    comp = next((c for c in ("Tx", "Fz") if c in selected and c in components), None)
    thetas = np.asarray(thetas, dtype=float)
    if comp is None or len(starts_ml) != len(thetas) or len(thetas) < 2:
        return None
    x = thetas[:, list(components).index(comp)]
    if np.ptp(x) <= 0:
        return None
    slope, icpt = np.polyfit(x, np.asarray(starts_ml, dtype=float), 1)
    return comp, float(slope), float(icpt)


def state_bands(model, load_map=None) -> list:
    """Each state of a ``q(t+1)`` HMM (header ``features``, ``scaling``, ``learning_rate_hz``)
    in physical units: ``{"state" (1-based), "stay_s"`` (expected stay from its
    self-transition, ``1 / (1 - a_ii)`` steps; None when ``a_ii >= ABSORBING``: a last
    state left only through GMRa's transition floor), ``"wrench"`` ({component: [mean, sd]}),
    ``"joints_deg"`` ({joint: mean}), and with ``load_map`` (:func:`rest_load_map`)
    ``"load_ml"`` [mean, sd]: the state's load read as ml in the bottle}."""
    hx = model.header_extra_
    sel, joints = hx["features"]["selected"], hx["features"]["joints"]
    mean, scale = np.asarray(hx["scaling"]["mean"]), np.asarray(hx["scaling"]["scale"])
    rate = float(hx["learning_rate_hz"])
    rows = []
    for k in range(model.n_states):
        mu = model.means_[k] * scale + mean
        sd = np.sqrt(np.diag(model.covars_[k])) * scale
        stay = float(model.transmat_[k, k])
        r = {"state": k + 1, "stay_s": None if stay >= ABSORBING else round(1.0 / (1.0 - stay) / rate, 2),
             "wrench": {c: [round(float(mu[i]), 4), round(float(sd[i]), 4)] for i, c in enumerate(sel)},
             "joints_deg": {j: round(math.degrees(mu[len(sel) + i]), 1) for i, j in enumerate(joints)}}
        if load_map is not None:
            c, slope, icpt = load_map
            i = sel.index(c)
            r["load_ml"] = [round(slope * float(mu[i]) + icpt, 1), round(abs(slope) * float(sd[i]), 1)]
        rows.append(r)
    return rows


def volumes_bar(groups, teacher_ml, path) -> Path:
    """ml per drink: for each set ``{set: {"hmm": [...], "phmm": [...], "fills": [...]}}``."""
    fig, ax = plt.subplots(figsize=(9, 3.8))
    x0 = 0
    ticks, labels = [], []
    ax.axhspan(85, 115, color="tab:green", alpha=0.12, label="100 ± 15 ml")
    ax.axhspan(75, 125, color="tab:olive", alpha=0.06, label="100 ± 25 ml")
    ax.plot(np.full(len(teacher_ml), x0), teacher_ml, "k^", label="teacher (dataset drinks)")
    ticks.append(x0)
    labels.append("teacher")
    x0 += 1.5
    for name, g in groups.items():
        for k, fill in enumerate(g["fills"]):
            for m, off, style in (("hmm", -0.15, "rs"), ("phmm", 0.15, "bo")):
                v = g[m][k] if k < len(g.get(m, [])) else None
                if v is not None:
                    ax.plot(x0 + off, v, style, label=m.upper() if (name, k) == (next(iter(groups)), 0) else None)
            ticks.append(x0)
            labels.append(f"{name}\n{fill:.0f} ml")
            x0 += 1
        x0 += 0.5
    ax.axhline(100, color="0.5", lw=0.8)
    ax.set_xticks(ticks, labels, fontsize=6)
    ax.set_ylabel("ml poured")
    ax.legend(fontsize=7, loc="upper right")
    return _save(fig, path)


# The in-process reproduction loop is lfd_nodes.eval.pouring_offline.run_offline_pouring (the graph's
# own filter and policy; it replaced run_policy_drink, whose stand-in filter saw the noise-free wrench).
