"""Learning the table-assembly skill: MI selection, PGMM, virtual-spring stiffness (thesis §3.4.3, §5).

``python -m lfd_nodes.jobs.learn_table --dataset data/table_assembly/<name> --out models/table_assembly/<name>``

Table 5.1, steps 1–3, on the demonstrations recorded through the graph:

1. **Data** (:func:`load_table_dataset`). Per bag, on a grid at
   ``rate_hz`` (default 50 Hz): the compensated wrench
   (``ft_sensor/compensated``, base-aligned axes, moments about the sensor)
   averaged over each period; the end-effector position ``x`` from the
   measured joints (``joint_states``) through the rig's nominal forward
   kinematics, at the period's last tick; the leg pose (``mocap/leg``,
   30 Hz) held from its latest frame at or before that tick — exactly what
   :class:`lfd_nodes.control.impedance_policy.ImpedancePolicy` sees online.
   ``task/...`` is never read (:func:`lfd_nodes.bag.dataset.is_forbidden_topic`).
2. **Selection** (§3.4.3): MIFS-U with the threshold rule (φ = 0.4) of the
   six wrench components against the three end-effector coordinates; the
   thesis found {Tx, Ty, Fx} with K = 3 and {Tx, Ty} with φ = 0.4. Both
   are computed and reported; the model uses the threshold selection.
3. **PGMM** (§5.1.1, §5.3.1): the thesis's ``N_K = 5`` components on
   ``xi = [x, selected]`` with the robot and leg frames (``N_P = 2``), EM of
   Eqs. (5.2)–(5.3), best of ``n_init = 10`` k-means starts.
   CHOICE, made after measuring (session 20, ``data/table_assembly/s20``):
   a covariance floor on the wrench features of σ = 0.2 N·m
   (``WRENCH_FLOOR_NM``; the position features keep 1e-5 m², 3 mm).
   Our demonstrations have two compliant behaviours: the table pushed to its
   place (selected torques spread 0.33 N·m) and then a third of every
   demonstration in which nothing touches the table — the leg carried from
   its rack, the arm still — whose torques vary by 0.001 N·m, the sensor's
   noise averaged over a learning period. Without a floor that 300× sharper
   cluster takes a component of its own and EM, short of one, merges a
   leg's screwing into the pushes (every seed: leg 2 → a component of WLS
   trace 75 N/m against 900–1060 for the other legs). A floor says a
   wrench difference finer than σ is not a behaviour to model. Swept on
   s20 (floor variance on Ty, Tx): 1e-3, 3e-3 (σ 0.03, 0.05 N·m) split the
   compliant phase (seeds 0 and 1, 10 starts each); 1e-2 (σ 0.1) gave one
   compliant component and four legs with seeds 2 and 3 (3 starts; mean
   log-likelihood 12.58) but not with 0 and 1 (10 starts; 12.25, a leg
   merged); 4e-2 (σ 0.2) one compliant component and one stiff component
   per leg with seeds 0 and 1 (10 starts) and 2 and 3 (3 starts) — seed 1
   with 3 starts stopped at a poorer optimum (10.10 against 11.64, a leg
   merged), hence 10 starts; 3e-2 and 1e-1 with seed 0 and 3 starts gave
   the same one-compliant split. σ = 0.2 N·m is 10 % of a
   screwing torque (median 2 N·m) and 60 % of the pushes' spread. Until
   session 19 the same problem was met with ``N_K = 6`` (two compliant
   components); ``--components 6 --wrench-floor 0 --n-init 3`` still gives that model.
   ``bench/diag_table_components.py`` measures why the floor is needed.
4. **Stiffness** (§5.2): per component, WLS of Eq. (5.4) with the
   responsibilities as weights, then the nearest SPSD matrix (Eq. (5.5));
   and the inverse-covariance estimate of §5.3.2. The force in Eq. (5.4) is
   the force the robot (the teacher, in a demonstration) exerts on the table,
   i.e. MINUS the compensated force (the sensor reads what the table side
   exerts on the wrist). CHOICE, written here: with the thesis's sign the
   estimate of a spring that holds against a push would be negative definite.
5. **The compliant components** are found, not assigned: those whose WLS
   trace is at least 5 times below the stiffest one's
   (:func:`lfd_nodes.learning.stiffness.split_compliant`). Stiff/compliant
   trace ratios (mean stiff trace over mean compliant trace, the same
   grouping for both estimators) are reported (thesis: 10.12 WLS vs 5.19
   inverse covariance).

Besides the full model, two ablations of §5.3.2 / issue 7 item 5:
``force_only`` (the robot frame only: nothing from vision) and ``leg_only``
(both frames, no wrench features: vision and position only). Every model is
an :class:`~lfd_nodes.control.impedance_policy.ImpedanceModel` file.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lfd_nodes.bag.dataset import (WRENCH_NAMES, DatasetError, check_rig, check_wrench_frames, dataset_bags,
                                 is_forbidden_topic, open_demo_bag)
from lfd_nodes.control.impedance_policy import ImpedanceModel, model_columns
from lfd_nodes.learning.errors import LearningError
from lfd_nodes.learning.model_io import save_model
from lfd_nodes.learning.pgmm import ParametricGMM
from lfd_nodes.learning.selection import mifs_threshold, mifs_u
from lfd_nodes.learning.stiffness import (estimate_stiffness, inverse_covariance_stiffness,
                                          split_compliant, wls_stiffness)

DEFAULT_RATE_HZ = 50.0
N_COMPONENTS = 5          # §5.3.1: 1 compliant + 4 legs
WRENCH_FLOOR_NM = 0.2     # σ of the covariance floor on the wrench features (notes, step 3)
POSITION_FLOOR_M2 = 1e-5  # the position features' floor, m² (3 mm)
N_INIT = 10               # k-means starts of EM; the best likelihood is kept
PHI = 0.4                 # §3.4.4: the threshold of Algorithm 2
K_SELECT = 3              # §3.4.3: Omega = {Tx, Ty, Fx}
OUTPUT_NAMES = ("x", "y", "z")
#: model name -> (frames, use the wrench features)
VARIANTS = {"full": (("robot", "leg"), True),
            "force_only": (("robot",), True),
            "leg_only": (("robot", "leg"), False)}
TOPIC_WRENCH = "ft_sensor/compensated"
TOPIC_JOINTS = "joint_states"
TOPIC_LEG = "mocap/leg"


@dataclass(frozen=True, eq=False)
class TableDataset:
    """Demonstrations on the learning grid, stacked with ``lengths``.

    Attributes
    ----------
    x : (N, 3) end-effector positions, m, base coordinates.
    wrench : (N, 6) compensated wrench, N and N·m (base-aligned axes).
    leg : (N, 7) leg pose ``[x, y, z, qx, qy, qz, qw]`` held from mocap.
    stamps_ns : (N,) grid stamps.
    lengths : (M,) grid points per demonstration.
    rate_hz : float.
    bags : tuple of str; sha256 : tuple of str; metadata : tuple of dicts.
    """

    x: np.ndarray
    wrench: np.ndarray
    leg: np.ndarray
    stamps_ns: np.ndarray
    lengths: np.ndarray
    rate_hz: float
    bags: tuple = ()
    sha256: tuple = ()
    metadata: tuple = ()

    def demo_slices(self):
        ends = np.cumsum(self.lengths)
        return [slice(int(e - n), int(e)) for e, n in zip(ends, self.lengths)]


def resample_demo(js_stamps, x, w_stamps, wrench, leg_stamps, leg, *, rate_hz):
    """One demonstration on the learning grid (what the controller sees online).

    Grid point k covers the wrench samples stamped in ``[t0 + kT, t0 + (k+1)T)``
    (their mean); ``x`` is the joint-derived position at the period's last
    tick and the leg pose is the latest mocap frame stamped at or before it.
    ``t0`` is the first joint-state stamp at or after the first mocap frame.

    Parameters
    ----------
    js_stamps : (J,) int ns; x : (J, 3) m.
    w_stamps : (W,) int ns; wrench : (W, 6).
    leg_stamps : (L,) int ns; leg : (L, 7).

    Returns
    -------
    stamps (G,), x (G, 3), wrench (G, 6), leg (G, 7)
    """
    js_stamps = np.asarray(js_stamps, dtype=np.int64)
    w_stamps = np.asarray(w_stamps, dtype=np.int64)
    leg_stamps = np.asarray(leg_stamps, dtype=np.int64)
    if len(leg_stamps) == 0 or len(js_stamps) < 2 or len(w_stamps) < 2:
        raise DatasetError("a demonstration needs joint states, wrenches and at least one mocap/leg frame")
    dt = int(np.median(np.diff(js_stamps)))
    period = int(round(1e9 / rate_hz))
    if period % dt:
        raise DatasetError(f"the learning period {period} ns is not a multiple of the tick {dt} ns")
    t0 = max(int(js_stamps[np.searchsorted(js_stamps, leg_stamps[0])]) if leg_stamps[0] <= js_stamps[-1]
             else int(js_stamps[-1]), int(w_stamps[0]))
    n = int((min(js_stamps[-1], w_stamps[-1]) - t0 + dt) // period)
    if n < 1:
        raise DatasetError("a demonstration is shorter than one learning period after the first mocap frame")
    ends = t0 + (np.arange(n) + 1) * period - dt                         # last tick of each period
    edges = t0 + np.arange(n + 1) * period
    idx = np.searchsorted(w_stamps, edges)
    counts = np.diff(idx)
    if np.any(counts == 0):
        raise DatasetError("a learning period holds no wrench sample (a gap in ft_sensor/compensated)")
    csum = np.vstack([np.zeros((1, 6)), np.cumsum(wrench, axis=0)])
    w_mean = (csum[idx[1:]] - csum[idx[:-1]]) / counts[:, None]
    j = np.searchsorted(js_stamps, ends, side="right") - 1
    li = np.searchsorted(leg_stamps, ends, side="right") - 1
    return ends, np.asarray(x)[j], w_mean, np.asarray(leg)[np.maximum(li, 0)]


def _resolve(topics, name, path):
    if is_forbidden_topic(name):
        raise DatasetError(f"{path}: {name} is ground truth the learner may not read")
    hits = [t for t in topics if t == name or t.endswith("/" + name) or t.lstrip("/") == name]
    if not hits:
        raise DatasetError(f"{path}: no topic {name!r} (topics: {sorted(topics)})")
    return hits[0]


def read_leg_poses(bag, topic):
    """``(stamps_ns (L,), poses (L, 7))`` of a PoseStamped topic."""
    stamps, poses = [], []
    for m in bag.decoded(topics=[topic]):
        msg = m.data
        p, o = msg.pose.position, msg.pose.orientation
        stamps.append(msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec)
        poses.append((p.x, p.y, p.z, o.x, o.y, o.z, o.w))
    return np.asarray(stamps, dtype=np.int64), np.asarray(poses, dtype=float).reshape(-1, 7)


def default_fk():
    """The rig's nominal forward kinematics: the F/T sensor origin (the end-effector point about
    which the wrench command acts, :mod:`lfd_nodes.sim.lwr_kinematics`), m, for joint rows (J, 7)."""
    from lfd_nodes.sim.lwr_kinematics import fk

    return lambda q: np.array([fk(row)[0] for row in np.asarray(q, dtype=float)]).reshape(-1, 3)


def load_table_dataset(folder, *, rate_hz=DEFAULT_RATE_HZ, split="train", fk=None) -> TableDataset:
    """Read every bag of ``split`` in ``folder`` onto the learning grid (see :func:`resample_demo`).

    ``fk(q (J, 7)) -> (J, 3)``: the end-effector positions of joint vectors
    (default: the rig's nominal kinematics, :func:`default_fk`).
    """
    from lfd_nodes.bag.metadata import read_demo_metadata
    from lfd_nodes.bag.reader import read_joint_states, read_wrench

    if not (isinstance(rate_hz, (int, float)) and np.isfinite(rate_hz) and rate_hz > 0):
        raise DatasetError(f"rate_hz {rate_hz!r} must be a positive number of Hz")
    folder = Path(folder)
    paths = dataset_bags(folder)
    fk = fk or default_fk()
    parts, lengths, bags, shas, metas = [], [], [], [], []
    for path in paths:
        bag, sha = open_demo_bag(path)
        meta = read_demo_metadata(bag)
        check_rig(path, meta, "table_assembly")       # by name, before any topic
        if split is not None and meta.split != split:
            continue
        topics = list(bag.topics)
        w_topic = _resolve(topics, TOPIC_WRENCH, path)
        w_stamps, wrench, w_frames = read_wrench(bag, w_topic)
        check_wrench_frames(path, w_topic, w_frames)
        js_stamps, _, q, _, _ = read_joint_states(bag, _resolve(topics, TOPIC_JOINTS, path))
        leg_stamps, leg = read_leg_poses(bag, _resolve(topics, TOPIC_LEG, path))
        x = np.asarray(fk(q), dtype=float)
        try:
            part = resample_demo(js_stamps, x, w_stamps, wrench, leg_stamps, leg, rate_hz=rate_hz)
        except DatasetError as e:
            raise DatasetError(f"{path}: {e}") from None
        if not all(np.all(np.isfinite(a)) for a in part[1:]):
            raise DatasetError(f"{path}: non-finite samples on the learning grid")
        parts.append(part)
        lengths.append(len(part[0]))
        bags.append(str(path))
        shas.append(sha)
        metas.append({"index": meta.index, "initial_condition": meta.initial_condition,
                      "seed": meta.seed, "outcome": meta.outcome, "profile": meta.operator_profile})
    if not parts:
        raise DatasetError(f"{folder}: no bag of split {split!r}")
    cat = [np.concatenate([p[k] for p in parts]) for k in range(4)]
    return TableDataset(x=cat[1], wrench=cat[2], leg=cat[3], stamps_ns=cat[0],
                        lengths=np.asarray(lengths), rate_hz=float(rate_hz), bags=tuple(bags),
                        sha256=tuple(shas), metadata=tuple(metas))


def select_features(wrench, x, *, phi=PHI, k=K_SELECT):
    """MIFS-U of the wrench against the end-effector position (§3.4.3).

    Returns
    -------
    dict with ``threshold`` (indices chosen with φ), ``k3`` (K = 3), the
    first-step MI table and the per-step ratios (Figs. 3.8–3.9).
    """
    thr = mifs_threshold(wrench, x, phi=phi, names=WRENCH_NAMES)
    top = mifs_u(wrench, x, k, names=WRENCH_NAMES)
    first = thr.steps[0]
    return {"threshold": list(thr.selected), "threshold_names": list(thr.selected_names),
            "k3": list(top.selected), "k3_names": list(top.selected_names), "phi": phi,
            "mi": {WRENCH_NAMES[c]: [float(v) for v in first.mi[r]] for r, c in enumerate(first.candidates)},
            "ratios": [s.ratio for s in thr.steps[1:]],
            "conditional": [{WRENCH_NAMES[c]: float(m) for c, m in zip(s.candidates, s.mean_mi)}
                            for s in top.steps[1:]]}


def spring_force_of(wrench):
    """The force the robot exerts on the table: minus the compensated force (module notes, step 4)."""
    return -np.asarray(wrench, dtype=float)[:, :3]


def covariance_floor(n_selected, *, wrench_floor_nm=WRENCH_FLOOR_NM, position_floor_m2=POSITION_FLOOR_M2):
    """The PGMM's per-feature ``reg_covar``: ``position_floor_m2`` on x, y, z (one value: the
    leg frame rotates them), ``wrench_floor_nm²`` on each selected wrench feature (notes, step 3)."""
    if not (np.isfinite(wrench_floor_nm) and wrench_floor_nm >= 0):
        raise LearningError(f"the wrench floor must be a finite σ >= 0 N·m, got {wrench_floor_nm}")
    return np.array([position_floor_m2] * 3 + [max(wrench_floor_nm ** 2, position_floor_m2)] * n_selected)


def fit_impedance_model(data: TableDataset, *, selected, frames, n_components=N_COMPONENTS,
                        seed=0, n_init=N_INIT, wrench_floor_nm=WRENCH_FLOOR_NM, max_iter=200):
    """PGMM + both stiffness estimates on ``data``; returns ``(ImpedanceModel, facts dict)``."""
    X = model_columns(data.x, data.wrench, selected)
    reg_covar = covariance_floor(len(selected), wrench_floor_nm=wrench_floor_nm)
    pgmm = ParametricGMM(n_components=n_components, reg_covar=reg_covar, max_iter=max_iter,
                         n_init=n_init, random_state=seed)
    A, b = _frames(frames, X.shape[1], data.leg)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pgmm.fit(X, A, b)
    means, covars = pgmm.product(A, b)
    h = pgmm.predict_proba(X, A, b)
    force = spring_force_of(data.wrench)
    K_wls = wls_stiffness(data.x, force, means[..., :3], h)
    K = estimate_stiffness(data.x, force, means[..., :3], h)
    K_inv = inverse_covariance_stiffness(covars[..., :3, :3])
    model = ImpedanceModel(pgmm, K, K_inv, selected=selected, frames=frames,
                           learning_rate_hz=data.rate_hz)
    traces = np.trace(K, axis1=1, axis2=2)
    traces_inv = np.trace(K_inv, axis1=1, axis2=2)
    compliant_set = split_compliant(K)
    compliant = int(np.argmin(traces))
    stiff = [i for i in range(n_components) if i not in compliant_set]
    t_c, t_ci = float(np.mean(traces[compliant_set])), float(np.mean(traces_inv[compliant_set]))
    facts = {
        "n_samples": int(X.shape[0]), "n_demos": int(len(data.lengths)),
        "features": ["x", "y", "z"] + [WRENCH_NAMES[i] for i in selected], "frames": list(frames),
        "lower_bound": float(pgmm.lower_bound_), "converged": bool(pgmm.converged_),
        "n_iter": int(pgmm.n_iter_), "warnings": [str(w.message) for w in caught],
        "reg_covar": np.asarray(reg_covar, dtype=float).tolist(), "n_init": int(n_init),
        "weights": [float(v) for v in pgmm.weights_],
        "compliant_component": compliant, "compliant_components": compliant_set,
        "stiff_components": stiff,
        "trace_wls": [float(v) for v in traces], "trace_inv": [float(v) for v in traces_inv],
        "trace_ratio_wls": float(np.mean(traces[stiff]) / t_c) if t_c > 0 else None,
        "trace_ratio_inv": float(np.mean(traces_inv[stiff]) / t_ci),
        "trace_ratio_wls_each": [float(traces[i] / t_c) if t_c > 0 else None for i in stiff],
        "trace_ratio_inv_each": [float(traces_inv[i] / t_ci) for i in stiff],
        "stiffness_wls": K.tolist(), "stiffness_wls_unprojected": K_wls.tolist(),
        "stiffness_inv": K_inv.tolist(),
        "mean_h_per_demo": [[float(v) for v in h[s].mean(axis=0)] for s in data.demo_slices()],
    }
    return model, facts


def _frames(frames, d, leg):
    from lfd_nodes.control.impedance_policy import frames_for

    return frames_for(frames, d, leg if "leg" in frames else None, n=len(leg))


def _git_sha():
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).resolve().parent, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def learn_table(dataset_folder, out_dir, *, rate_hz=DEFAULT_RATE_HZ, n_components=N_COMPONENTS,
                phi=PHI, seed=0, n_init=N_INIT, wrench_floor_nm=WRENCH_FLOOR_NM, variants=tuple(VARIANTS),
                fk=None, data=None, progress=print) -> dict:
    """Learn every model of ``variants`` from ``dataset_folder`` into ``out_dir``; the summary dict.

    Writes ``<variant>.npz`` (ImpedanceModel) and ``learn_summary.json``.
    """
    out_dir = Path(out_dir)
    data = data or load_table_dataset(dataset_folder, rate_hz=rate_hz, fk=fk)
    out_dir.mkdir(parents=True, exist_ok=True)      # only once there is something to learn from
    progress(f"learn_table: {len(data.lengths)} demonstrations, {len(data.x)} samples at {rate_hz:g} Hz")
    sel = select_features(data.wrench, data.x, phi=phi)
    progress(f"  MI selection: phi={phi} -> {sel['threshold_names']}; K=3 -> {sel['k3_names']}")
    summary = {"dataset": str(dataset_folder), "rate_hz": rate_hz, "n_components": n_components,
               "wrench_floor_nm": wrench_floor_nm, "n_init": n_init,
               "selection": sel, "models": {}}
    for name in variants:
        frames, with_wrench = VARIANTS[name]
        selected = sel["threshold"] if with_wrench else []
        model, facts = fit_impedance_model(data, selected=selected, frames=frames,
                                           n_components=n_components, seed=seed, n_init=n_init,
                                           wrench_floor_nm=wrench_floor_nm)
        path = out_dir / f"{name}.npz"
        save_model(path, model, header_extra={
            "rig": "table_assembly", "variant": name, "learning_rate_hz": rate_hz,
            "features": facts["features"], "frames": list(frames),
            "force_sign": "spring force = -compensated force (the robot's force on the table)",
            "training": {k: facts[k] for k in ("n_samples", "n_demos", "lower_bound", "converged", "reg_covar", "n_init",
                                               "compliant_component", "compliant_components", "trace_ratio_wls",
                                               "trace_ratio_inv")},
            "provenance": {"bags": [Path(b).name for b in data.bags], "sha256": list(data.sha256),
                           "git_sha": _git_sha(), "seed": seed}})
        facts["model"] = str(path)
        summary["models"][name] = facts
        progress(f"  {name}: frames {list(frames)}, features {facts['features']}, compliant components "
                 f"{facts['compliant_components']}, stiff/compliant trace ratio WLS "
                 f"{_fmt(facts['trace_ratio_wls'])}, inverse covariance {_fmt(facts['trace_ratio_inv'])}")
    (out_dir / "learn_summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _fmt(v):
    return "n/a" if v is None else f"{v:.2f}"


def main(argv=None) -> int:
    from lfd_nodes.jobs.cli import count, positive_float

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", required=True, type=Path)
    ap.add_argument("--out", type=Path, default=None, help="models folder (default models/table_assembly/<dataset name>)")
    ap.add_argument("--rate", type=positive_float, default=DEFAULT_RATE_HZ)
    ap.add_argument("--components", type=count(1), default=N_COMPONENTS)
    ap.add_argument("--wrench-floor", type=float, default=WRENCH_FLOOR_NM,
                    help="σ (N·m) of the covariance floor on the wrench features (0.2; 0 = the position floor)")
    ap.add_argument("--n-init", type=count(1), default=N_INIT)
    ap.add_argument("--phi", type=float, default=PHI)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    if a.out is None:
        from lfd_nodes.launch import ROOT

        a.out = ROOT / "models" / "table_assembly" / a.dataset.resolve().name
    try:
        learn_table(a.dataset, a.out, rate_hz=a.rate, n_components=a.components, phi=a.phi, seed=a.seed,
                    n_init=a.n_init, wrench_floor_nm=a.wrench_floor)
    except (DatasetError, LearningError) as e:
        print(f"learn_table: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
