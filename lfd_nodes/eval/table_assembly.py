"""Evaluation of the table-assembly reproduction (thesis §5.3, issue 7 item 5).

Everything is read back from bags. A trial bag holds what the controller
used (``ft_sensor/compensated``, ``joint_states``, ``mocap/leg``), what it
commanded (``robot/wrench_command``), person 1's hand (``partner/wrench``)
and the ground truth the evaluation may read (``task/assembly``,
``task/events``).

:func:`replay_trial` runs the model's policy
(:class:`~lfd_nodes.control.impedance_policy.ImpedancePolicy`, the very code
of the controller) over the recorded inputs, tick by tick, to recover what
the controller computed inside — the influences ``h_i`` and the blended
stiffness ``K(t) = sum_i h_i K_i`` (Fig. 5.5) — and checks that it gives the
recorded commands (``command_mismatch_n``, max over ticks: a replay that does
not reproduce the commands would be a wrong account of the trial).

Phases (ground truth, ``task/assembly``): *compliant* = before the leg is
captured by a thread (the table positioned, the leg carried and held over
its thread); *stiff* = captured and not yet home. For the unseen situations
(no capture ever happens) the window that matters is person 1 pushing the
leg down (``partner/wrench`` on the leg with ``Fz < -2 N``).

Criteria (the issue's targets), per model, with the model's own levels:
``level = mean_i trace(K_stiff,i) / STIFF_COMPLIANT_RATIO`` — a spring at
least 5 times softer than the model's stiff springs, the issue's own
stiff/compliant ratio. (A first version used the geometric middle between
the compliant and the stiff traces; the learned compliant spring is nearly
zero, ~0.1 N/m, which put that middle at a few N/m and called every trial
stiff, however soft.)

* stiff/compliant ratio of the blended trace in reproduction:
  ``mean trace(K(t)) over stiff / mean over compliant`` (target >= 5);
* compliant in an unseen situation: the blended trace stays below
  ``level`` for at least 90 % of the pushing window (and its mean is below);
* "fails an unseen situation": not compliant there in at least one trial.

What vision alone sees (a diagnostic, no target): ``leg_d2_screwing`` /
``leg_d2_push``, the end effector's leg-frame d² to the nearest component
EM tied to a leg's screwing (:func:`screw_leg_d2`), in the screwing and the
pushed windows. The thesis expects a vision-only model to fail where the leg
is "close enough to one of the screw threads but without being assembled"
(§1.4.3); these two numbers say whether an unseen situation is that case in
our rig, or visibly different from every screwing.

Physical validity: ``leg_range_m``, the largest distance of the mocap leg
from the base over the trial; beyond :data:`LEG_WORKSPACE_M` the trial is
not a valid account of the task (until session 5 a free leg could spin up
and be thrown off the table: rig notes) and its unseen-situation verdict
is None — it never counts as compliant.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from lfd_nodes.control.impedance_policy import ImpedancePolicy, PolicyLimits
from lfd_nodes.learning.model_io import load_model
from lfd_nodes.learning.stiffness import split_compliant
from lfd_nodes.sim import lwr_kinematics as kin

PUSH_FZ = -2.0          # N, person 1 pushing the leg down
COMPLIANT_SHARE = 0.9   # of the pushing window below the model's compliant level
STIFF_COMPLIANT_RATIO = 5.0  # the stiff/compliant trace ratio
BEFORE_CAPTURE_S = 1.0  # s before a thread captures the leg: person 1 placing it over the thread
LEG_WORKSPACE_M = 2.0   # m from the base: the arm reaches ~1.2 m, the leg stand is at 1.1 m


def _topic(bag, suffix):
    hits = [t for t in bag.topics if t.lstrip("/") == suffix or t.endswith("/" + suffix)]
    return hits[0] if hits else None


def _points(bag, topic):
    stamps, vals = [], []
    for m in bag.decoded(topics=[topic]):
        h = m.data.header.stamp
        stamps.append(h.sec * 10 ** 9 + h.nanosec)
        p = m.data.point
        vals.append((p.x, p.y, p.z))
    return np.asarray(stamps, dtype=np.int64), np.asarray(vals, dtype=float).reshape(-1, 3)


def read_trial(path) -> dict:
    """The streams of one table-assembly bag (trial or demonstration), tick-aligned to joint_states."""
    from lfd_nodes.bag.reader import open_bag, read_joint_states, read_wrench
    from lfd_nodes.jobs.learn_table import read_leg_poses

    from lfd_nodes.bag.metadata import read_demo_metadata

    bag = open_bag(path)
    js_t, _, q, qd, _ = read_joint_states(bag, _topic(bag, "joint_states"))
    wt, w, _ = read_wrench(bag, _topic(bag, "ft_sensor/compensated"))
    meta = read_demo_metadata(bag)
    tp = meta.task_parameter if isinstance(meta.task_parameter, dict) else {}
    out = {"path": str(path), "t_ns": js_t, "q": q, "qd": qd, "meta": meta,
           "leg_index": int(meta.initial_condition.get("leg", tp.get("leg", -1))),
           "scenario": tp.get("scenario", "assemble"), "seed": meta.seed,
           "profile": meta.operator_profile}
    idx = np.searchsorted(wt, js_t).clip(0, len(wt) - 1)
    out["wrench"] = w[idx]
    out["wrench_stamp_ok"] = bool(np.array_equal(wt[idx], js_t))
    out["x"] = np.array([kin.fk(row)[0] for row in q])
    leg_topic = _topic(bag, "mocap/leg")
    out["leg_t"], out["leg"] = read_leg_poses(bag, leg_topic) if leg_topic else (np.zeros(0, np.int64), np.zeros((0, 7)))
    for name, key in (("robot/wrench_command", "command"), ("partner/wrench", "partner"),
                      ("teacher/wrench", "teacher")):
        topic = _topic(bag, name)
        if topic is None:
            continue
        ts, v, frames = read_wrench(bag, topic)
        i = np.searchsorted(ts, js_t).clip(0, len(ts) - 1)
        out[key] = v[i]
        if key == "partner":
            out["partner_frame"] = np.asarray(frames)[i]
    at, av = _points(bag, _topic(bag, "task/assembly"))
    i = (np.searchsorted(at, js_t, side="right") - 1).clip(0, max(0, len(at) - 1))
    out["thread"] = av[i, 1] if len(av) else np.full(len(js_t), -1.0)
    out["turns"] = av[i, 2] if len(av) else np.zeros(len(js_t))
    events = []
    et = _topic(bag, "task/events")
    if et:
        for m in bag.decoded(topics=[et]):
            try:
                events.append(json.loads(m.data.data))
            except (ValueError, AttributeError):
                pass
    out["events"] = events
    return out


def replay_trial(trial: dict, model, limits: PolicyLimits = PolicyLimits()) -> dict:
    """The policy over the recorded inputs: per tick ``h`` (K,), trace, diag of K(t), F_d."""
    policy = ImpedancePolicy(model, limits=limits)
    n = len(trial["t_ns"])
    k = model.n_components
    h = np.zeros((n, k))
    diag = np.zeros((n, 3))
    gated = np.zeros(n)
    fd = np.zeros((n, 6))
    legs_t, legs = trial["leg_t"], trial["leg"]
    j = -1
    for i in range(n):
        t = int(trial["t_ns"][i])
        while j + 1 < len(legs_t) and legs_t[j + 1] <= t:
            j += 1
        leg, leg_t = (legs[j], int(legs_t[j])) if j >= 0 else (None, None)
        fd[i] = policy.update(t, trial["wrench"][i], trial["x"][i], leg, leg_t)
        h[i] = policy.h
        gated[i] = 1.0 - policy.h.sum() if policy.engaged else 0.0
        diag[i] = np.diag(policy.stiffness_now)
    out = {"h": h, "stiffness_diag": diag, "trace": diag.sum(axis=1), "command": fd, "gated": gated}
    if "command" in trial:
        out["command_mismatch_n"] = float(np.abs(trial["command"] - fd).max())
    return out


def replay_trial_fast(trial: dict, model, limits: PolicyLimits = PolicyLimits()) -> dict:
    """:func:`replay_trial` vectorised (the evaluation's version; same numbers when no input is
    refused mid-trial, which ``command_mismatch_n`` checks against the recorded commands).

    The policy starts accumulating at the first tick with a leg frame (models with a leg frame)
    and steps the model at the last tick of each learning period: the period's mean wrench,
    that tick's ``x`` and latest leg frame; between steps it holds ``h`` and ``mu``; the force is
    recomputed each tick from the current ``x`` and clipped to the force limit."""
    from lfd_nodes.control.impedance_policy import clip_stiffness

    policy = ImpedancePolicy(model, limits=limits)
    n = len(trial["t_ns"])
    K = clip_stiffness(model.stiffness, policy.limits.stiffness_limit)
    kc = model.n_components
    li = np.searchsorted(trial["leg_t"], trial["t_ns"], side="right") - 1
    i0 = int(np.argmax(li >= 0)) if "leg" in model.frames and (li >= 0).any() else 0
    if "leg" in model.frames and not (li >= 0).any():
        i0 = n
    p = policy.period_ticks
    steps = np.arange(i0 + p - 1, n, p)
    h = np.zeros((n, kc))
    mu = np.zeros((n, kc, 3))
    gated = np.zeros(n)
    if len(steps):
        csum = np.vstack([np.zeros((1, 6)), np.cumsum(trial["wrench"], axis=0)])
        wmean = (csum[steps + 1] - csum[steps + 1 - p]) / p
        legs = trial["leg"][li[steps]] if "leg" in model.frames else None
        hs, mus, _ = model.influences(trial["x"][steps], wmean, legs, leg_gate=policy.limits.leg_gate)
        idx = np.searchsorted(steps, np.arange(n), side="right") - 1      # last step at or before
        ok = idx >= 0
        h[ok], mu[ok] = hs[idx[ok]], mus[idx[ok]]
        gated[ok] = 1.0 - hs[idx[ok]].sum(axis=1)
    f = np.einsum("nk,kij,nkj->ni", h, K, mu - trial["x"][:, None, :])
    norm = np.linalg.norm(f, axis=1)
    over = norm > policy.limits.force_limit
    f[over] *= (policy.limits.force_limit / norm[over])[:, None]
    fd = np.hstack([f, np.zeros((n, 3))])
    diag = np.einsum("nk,kii->ni", h, K)
    out = {"h": h, "stiffness_diag": diag, "trace": diag.sum(axis=1), "command": fd, "gated": gated}
    if "command" in trial:
        out["command_mismatch_n"] = float(np.abs(trial["command"] - fd).max())
    return out


def model_levels(model) -> dict:
    """Compliant components (:func:`~lfd_nodes.learning.stiffness.split_compliant`), stiff traces,
    the compliant level (module notes)."""
    traces = np.trace(model.stiffness, axis1=1, axis2=2)
    soft = split_compliant(model.stiffness)
    stiff = [float(traces[i]) for i in range(len(traces)) if i not in soft]
    level = float(np.mean(stiff)) / STIFF_COMPLIANT_RATIO
    return {"compliant": soft, "trace_compliant": [float(traces[i]) for i in soft],
            "trace_stiff": stiff, "level": level}


def leg_pushed(trial: dict) -> np.ndarray:
    """Per joint-state tick: person 1's hand on the leg, pushing it down (``partner/wrench`` frame
    ``leg``, Fz below :data:`PUSH_FZ`); all False for a trial without the partner's wrench."""
    if "partner" not in trial:
        return np.zeros(len(trial["t_ns"]), bool)
    return (trial.get("partner_frame") == "leg") & (trial["partner"][:, 2] < PUSH_FZ)


def screw_leg_d2(trial: dict, model, components, window, stride: int = 20):
    """Median over ``window`` (ticks, every ``stride``-th: one per learning period at 1 kHz and
    50 Hz) of the smallest leg-frame Mahalanobis d² from the end effector to one of
    ``components`` (:meth:`~lfd_nodes.control.impedance_policy.ImpedanceModel.leg_frame_d2`) —
    given the components EM tied to the legs' screwing, how far, for vision alone, the leg is
    from being screwed. None for a model without a leg frame, no component, or no tick of the
    window with a leg pose."""
    if model is None or "leg" not in model.frames or not len(components) or "leg_t" not in trial:
        return None
    idx = np.nonzero(window)[0][::stride]
    li = np.searchsorted(trial["leg_t"], trial["t_ns"][idx], side="right") - 1
    idx, li = idx[li >= 0], li[li >= 0]
    if not len(idx):
        return None
    d2 = model.leg_frame_d2(trial["x"][idx], trial["leg"][li])[:, list(components)]
    return float(np.median(d2.min(axis=1)))


def trial_metrics(trial: dict, replay: dict, levels: dict, scenario: str, model=None,
                  screw_components=None) -> dict:
    """Numbers of one trial (module notes). With ``model`` (one with a leg frame), also
    ``leg_d2_screwing`` / ``leg_d2_push`` / ``leg_d2_before_capture``: :func:`screw_leg_d2` over the
    screwing, the pushing and the before-capture windows, to ``screw_components`` (default: the
    model's stiff components); and ``leg_drop_before_capture_m``, how far the leg came down over
    the before-capture window."""
    trace = replay["trace"]
    captured = trial["thread"] >= 0
    home = any(e.get("event") == "screwed_home" for e in trial["events"])
    out = {"bag": Path(trial["path"]).name, "scenario": scenario, "leg": trial.get("leg_index"),
           "captured": bool(captured.any()), "screwed_home": home,
           "duration_s": round(len(trace) * 1e-3, 3),
           "command_mismatch_n": replay.get("command_mismatch_n")}
    leg = np.asarray(trial.get("leg", np.zeros((0, 7))), dtype=float)      # mocap poses (N, 7)
    has = leg.ndim == 2 and leg.shape[0] > 0 and leg.shape[1] >= 3
    out["leg_range_m"] = round(float(np.linalg.norm(leg[:, :3], axis=1).max()), 3) if has else None
    out["leg_in_workspace"] = None if out["leg_range_m"] is None else out["leg_range_m"] <= LEG_WORKSPACE_M
    before = ~captured & (np.cumsum(captured) == 0)
    screwing = captured & (trial["turns"] < 2.97)
    out["trace_compliant_phase"] = float(trace[before].mean()) if before.any() else None
    # thesis §1.4.3: with vision alone the robot "may become stiff" while the leg is close to its
    # thread but not yet in it (person 1 placing it): the last BEFORE_CAPTURE_S before the capture
    first = int(np.argmax(captured)) if captured.any() else None
    placing = np.zeros(len(trace), bool)
    if first:
        placing[max(0, first - int(BEFORE_CAPTURE_S * 1e3)):first] = True
        out["trace_before_capture"] = float(trace[placing].mean())
        out["stiff_before_capture"] = bool(out["trace_before_capture"] >= levels["level"])
    else:
        out["trace_before_capture"] = out["stiff_before_capture"] = None
    out["trace_stiff_phase"] = float(trace[screwing].mean()) if screwing.any() else None
    g = replay.get("gated")
    out["gated_screwing"] = float(g[screwing].mean()) if g is not None and screwing.any() else None
    if out["trace_compliant_phase"] and out["trace_stiff_phase"] is not None:
        out["ratio"] = out["trace_stiff_phase"] / max(out["trace_compliant_phase"], 1e-9)
    else:
        out["ratio"] = None
    pushing = leg_pushed(trial)
    if scenario != "assemble":
        pushing &= ~captured
    out["push_window_s"] = round(float(pushing.sum()) * 1e-3, 3)
    if pushing.any():
        below = float((trace[pushing] < levels["level"]).mean())
        out["trace_push_mean"] = float(trace[pushing].mean())
        out["trace_push_p95"] = float(np.percentile(trace[pushing], 95))
        out["share_below_level"] = below
        g = replay.get("gated")
        out["gated_push"] = float(g[pushing].mean()) if g is not None else None
        out["compliant_while_pushed"] = bool(below >= COMPLIANT_SHARE and out["trace_push_mean"] < levels["level"])
    else:
        out["compliant_while_pushed"] = None
    if out["leg_in_workspace"] is False:
        out["compliant_while_pushed"] = None      # not a valid trial (module notes)
    comps = screw_components
    if comps is None and model is not None:
        comps = [i for i in range(model.n_components) if i not in levels["compliant"]]
    out["leg_d2_screwing"] = screw_leg_d2(trial, model, comps, screwing)
    out["leg_d2_push"] = screw_leg_d2(trial, model, comps, pushing)
    out["leg_d2_before_capture"] = screw_leg_d2(trial, model, comps, placing)
    # how far the leg came down over that last second (m): it is that far above its thread at its start
    out["leg_drop_before_capture_m"] = None
    if first and len(trial.get("leg_t", ())):
        li = np.searchsorted(trial["leg_t"], trial["t_ns"][[int(np.argmax(placing)), first]], side="right") - 1
        if (li >= 0).all():
            out["leg_drop_before_capture_m"] = float(trial["leg"][li[0], 2] - trial["leg"][li[1], 2])
    return out


def evaluate_model_trials(trials_dir, model_path, progress=print, limits: PolicyLimits = PolicyLimits(),
                          screw_components=None) -> dict:
    """Replay and measure every trial bag of one model (the policy with ``limits``, as the trials'
    controller ran it); returns per-trial metrics and totals. ``screw_components``: see
    :func:`trial_metrics`."""
    model = load_model(model_path)
    levels = model_levels(model)
    rows, keep = [], {}
    for path in sorted(Path(trials_dir).glob("trial_*.mcap")):
        trial = read_trial(path)
        scenario = trial["scenario"]
        rep = replay_trial_fast(trial, model, limits)
        m = trial_metrics(trial, rep, levels, scenario, model=model, screw_components=screw_components)
        rows.append(m)
        keep[path.name] = (trial, rep)
        progress(f"    {path.name}: {scenario:8s} leg {m['leg']} ratio {m['ratio']} mismatch {m['command_mismatch_n']} "
                 f"compliant while pushed {m['compliant_while_pushed']} home {m['screwed_home']}")
    assemble = [r for r in rows if r["scenario"] == "assemble"]
    ratios = [r["ratio"] for r in assemble if r["ratio"] is not None]
    unseen = {s: [r["compliant_while_pushed"] for r in rows if r["scenario"] == s] for s in ("centre", "tilted")}
    totals = {"levels": levels, "n_trials": len(rows),
              "ratio_mean": float(np.mean(ratios)) if ratios else None,
              "ratio_min": float(np.min(ratios)) if ratios else None,
              "screwed_home": sum(r["screwed_home"] for r in assemble), "assemble_trials": len(assemble),
              "unseen_compliant": {s: (sum(bool(v) for v in vs), len(vs)) for s, vs in unseen.items()},
              "stiff_before_capture": (sum(bool(r["stiff_before_capture"]) for r in assemble),
                                       sum(r["stiff_before_capture"] is not None for r in assemble)),
              "max_command_mismatch_n": max((r["command_mismatch_n"] or 0.0) for r in rows) if rows else None,
              "legs_out_of_workspace": sum(r.get("leg_in_workspace") is False for r in rows),
              "leg_d2_unseen_push": _span(r.get("leg_d2_push") for r in rows if r["scenario"] != "assemble"),
              "leg_d2_screwing": _span(r.get("leg_d2_screwing") for r in assemble)}
    return {"trials": rows, "totals": totals, "_replays": keep, "_model": model}


def _span(values):
    """``[min, max]`` of the values that are not None, or None."""
    v = [x for x in values if x is not None]
    return [float(min(v)), float(max(v))] if v else None


# ----------------------------------------------------------------------------- teacher truth

def teacher_truth(dataset) -> dict:
    """The simulated teacher's true stiffness in the demonstrations (evaluation only).

    The people of a demonstration are drawn from its seed and profile
    (:class:`lfd_nodes.teachers.table_assembly.TablePeople`), so the stiffness
    the teacher held each demonstration with is known exactly: ``hold`` =
    ``TEACHER_STIFFNESS["hold"] x stiffness_factor``. Returns the mean over
    the demonstrations of each phase's diagonal (N/m) and their spread.
    """
    from lfd_nodes.teachers.table_assembly import TablePeople

    diag = {"follow": [], "hold": []}
    for meta in dataset.metadata:
        people = TablePeople(profile=meta.get("profile") or "steady")
        people.reset(int(meta["seed"]), "assemble")
        for phase in diag:
            diag[phase].append(np.diag(people.arm_teacher.true_stiffness[phase]))
    return {p: {"mean_diag": np.mean(v, axis=0).tolist(), "min_trace": float(np.min(np.sum(v, axis=1))),
                "max_trace": float(np.max(np.sum(v, axis=1)))} for p, v in diag.items()}


def recovery(facts: dict, truth: dict) -> dict:
    """How well the estimators recover the teacher: per stiff component, WLS diag / true hold diag,
    and the trace ratios (the inverse-covariance estimate is in 1/m²: only its ratio compares)."""
    K = np.asarray(facts["stiffness_wls"])
    soft = facts.get("compliant_components", [facts["compliant_component"]])
    true_hold = np.asarray(truth["hold"]["mean_diag"])
    true_follow = np.asarray(truth["follow"]["mean_diag"])
    rows = []
    for i in range(len(K)):
        if i in soft:
            continue
        rows.append({"component": i, "wls_diag": np.diag(K[i]).round(1).tolist(),
                     "wls_over_true": (np.diag(K[i]) / true_hold).round(3).tolist(),
                     "trace_over_true": round(float(np.trace(K[i]) / true_hold.sum()), 3)})
    return {"true_hold_diag": true_hold.round(1).tolist(), "true_follow_diag": true_follow.round(1).tolist(),
            "true_trace_ratio_hold_over_follow": round(float(true_hold.sum() / true_follow.sum()), 3),
            "compliant_wls_diag": {int(i): np.diag(K[i]).round(1).tolist() for i in soft},
            "stiff_components": rows,
            "trace_ratio_wls": facts["trace_ratio_wls"], "trace_ratio_inv": facts["trace_ratio_inv"]}


def demo_phases(dataset) -> tuple:
    """Ground truth on the learning grid (evaluation only): per sample, 1 while the leg is in a
    thread (``task/assembly``), else 0, and the demonstration's leg. Shapes (N,), (N,)."""
    from lfd_nodes.bag.reader import open_bag

    phases, legs = [], []
    for path, sl, meta in zip(dataset.bags, dataset.demo_slices(), dataset.metadata):
        at, av = _points(open_bag(path), _topic(open_bag(path), "task/assembly"))
        stamps = dataset.stamps_ns[sl]
        i = (np.searchsorted(at, stamps, side="right") - 1).clip(0, len(at) - 1)
        phases.append((av[i, 1] >= 0).astype(int))
        legs.append(np.full(len(stamps), int(meta["initial_condition"].get("leg", -1))))
    return np.concatenate(phases), np.concatenate(legs)


def leg_association(dataset, model, phases, legs) -> dict:
    """Mean influences per leg while its leg is in the thread, and in the compliant phase, on the
    training data: which component EM tied to which leg (none is assigned by hand)."""
    h, _ = model.responsibilities(dataset.x, dataset.wrench, dataset.leg)
    out = {"stiff": {}, "owner": {}}
    for leg in range(4):
        sel = (phases == 1) & (legs == leg)
        if sel.any():
            m = h[sel].mean(axis=0)
            out["stiff"][leg] = m.round(3).tolist()
            out["owner"][leg] = int(np.argmax(m))
    sel = phases == 0
    out["compliant"] = h[sel].mean(axis=0).round(3).tolist() if sel.any() else None
    out["compliant_owner"] = int(np.argmax(h[sel].mean(axis=0))) if sel.any() else None
    # every component that is the most influential one on >= 5 % of the compliant-phase samples
    if sel.any():
        top = np.bincount(h[sel].argmax(axis=1), minlength=h.shape[1]) / sel.sum()
        out["compliant_owners"] = [int(i) for i in np.nonzero(top >= 0.05)[0]]
    else:
        out["compliant_owners"] = []
    return out
