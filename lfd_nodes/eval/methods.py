"""The methods the ball-in-box evaluation compares (thesis §4.3.3.3, issue 5).

Each method is an ``actor``: the node(s) that close the loop in place of the
teacher — the ``haptic`` node (the teleoperating person) or a ``controller``
in one of its modes. The learned ones get a model file built here from the
SAME training split, selected inputs and standardisation:

``hmm_bic``  HMM + GMRa, the number of states picked by BIC (:func:`lfd_nodes.jobs.learn.learn`)
``hmm_2``    HMM + GMRa with 2 states
``hmm_8``    HMM + GMRa with 8 states
``gmm``      GMM + GMR (no memory), as many components as the BIC pick has states
``lwr``      locally weighted regression (no memory), as many receptive fields
``rules``    the hand-coded if-then rules (:mod:`lfd_nodes.control.rules`)
``random``   the seeded random strategy (:mod:`lfd_nodes.control.random_policy`)
``teacher``  the scripted person through the haptic device
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from pathlib import Path

from lfd_nodes.launch import NodeSpec

METHODS = ("teacher", "hmm_bic", "hmm_2", "hmm_8", "gmm", "lwr", "rules", "random")
LEARNED = ("hmm_bic", "hmm_2", "hmm_8", "gmm", "lwr")
LABELS = {"teacher": "teacher (teleoperation)", "hmm_bic": "HMM + GMRa (BIC)", "hmm_2": "HMM + GMRa, 2 states",
          "hmm_8": "HMM + GMRa, 8 states", "gmm": "GMM + GMR", "lwr": "LWR", "rules": "if-then rules",
          "random": "random"}


@dataclass(frozen=True)
class Method:
    """One method: a name and the actor node(s) that stand where the teacher stood."""

    name: str
    actors: tuple
    model_path: str | None = None
    info: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        return LABELS.get(self.name, self.name)


def actor_specs(name: str, model_path=None, *, teacher_params: dict | None = None) -> tuple:
    """The NodeSpecs of a method's actor (without ``ft_filter``, which every method needs)."""
    if name == "teacher":
        return (NodeSpec("haptic", params=dict(teacher_params or {})),)
    if name in ("rules", "random"):
        return (NodeSpec("controller", params={"mode": name, "wait_for_subscribers": 2}),)
    if name in LEARNED:
        if model_path is None:
            raise ValueError(f"method {name} needs a model file")
        return (NodeSpec("controller", params={"mode": "gmra", "model": str(model_path),
                                                "wait_for_subscribers": 2}),)
    raise ValueError(f"unknown method {name!r}; known: {list(METHODS)}")


def build_models(dataset_folder, models_dir, *, rig="ball_in_box", n_states_range=(2, 10), seed=0,
                 split="train", sensitivity=True, fixed_states=(2, 8), methods=None, progress=print, **learn_kw):
    """Learn the models of :data:`LEARNED` from one dataset; returns (paths, learn report, infos).

    ``methods`` (names, None = all of :data:`LEARNED`) limits which are fitted; the HMM picked by
    BIC is always learned, as it carries the selection every other model uses. ``learn_kw``: further
    keywords of :func:`lfd_nodes.jobs.learn.learn` for it (e.g. ``states_cap``).

    The HMM picked by BIC comes from :func:`lfd_nodes.jobs.learn.learn` (its
    report carries the MI tables, MIFS-U iterations and BIC curve); the other
    models are fitted on the same standardised columns ``[selected inputs,
    outputs]`` (the learner's: poses or velocities) and saved with the same header (a controller reads
    only :data:`lfd_nodes.control.gmra_policy.HEADER_KEYS`), with their own
    ``n_states``/``method`` entries.
    """
    import numpy as np

    from lfd_nodes.jobs.learn import (HMM_SETTINGS, learn, load_training_data, model_columns, standardise,
                                      training_settings)
    from lfd_nodes.learning.gmm import GaussianMixture
    from lfd_nodes.learning.hmm import select_n_states_by_bic
    from lfd_nodes.learning.lwr import LocallyWeightedRegression
    from lfd_nodes.learning.model_io import save_model

    models_dir = Path(models_dir)
    models_dir.mkdir(parents=True, exist_ok=True)
    paths, infos = {}, {}
    t0 = time.monotonic()
    wanted = set(LEARNED if methods is None else methods)
    model, report = learn(dataset_folder, models_dir / "hmm_bic.npz", rig=rig, n_states_range=n_states_range,
                          seed=seed, split=split, sensitivity=sensitivity, progress=progress, **learn_kw)
    paths["hmm_bic"] = models_dir / "hmm_bic.npz"
    infos["hmm_bic"] = {"n_states": int(model.n_states), "seconds": round(time.monotonic() - t0, 1)}
    data = load_training_data(dataset_folder, split=split, rig=rig, **training_settings(report))
    selected = report["features"]["selected_indices"]
    z, mean, scale = standardise(model_columns(data, selected))
    if not (np.allclose(mean, report["scaling"]["mean"]) and np.allclose(scale, report["scaling"]["scale"])):
        raise RuntimeError("the re-read training data does not standardise like the learner's")
    n_in = len(selected)
    base = {k: v for k, v in report.items() if k not in ("model_path", "model_sha256", "seconds")}

    def save(name, estimator, **facts):
        t = time.monotonic()
        extra = copy.deepcopy(base)
        extra.update(facts, method=name)
        path = models_dir / f"{name}.npz"
        save_model(path, estimator, header_extra=extra)
        paths[name] = path
        infos[name] = dict(facts, seconds=round(time.monotonic() - t, 1))
        progress(f"model {name}: {facts} -> {path}")

    k = int(model.n_states)
    for n in fixed_states:
        if f"hmm_{n}" not in wanted:
            continue
        t = time.monotonic()
        hmm, (row,) = select_n_states_by_bic(z, data.lengths, [n], random_state=seed, **HMM_SETTINGS)
        save(f"hmm_{n}", hmm, n_states=n, bic=row.bic, log_likelihood=row.log_likelihood)
        infos[f"hmm_{n}"]["seconds"] = round(time.monotonic() - t, 1)
    if "gmm" in wanted:
        gmm = GaussianMixture(n_components=k, reg_covar=HMM_SETTINGS["reg_covar"], max_iter=HMM_SETTINGS["max_iter"],
                              random_state=seed, n_init=HMM_SETTINGS["n_init"]).fit(z)
        save("gmm", gmm, n_states=k, bic=float(gmm.bic(z)))
    if "lwr" in wanted:
        lwr = LocallyWeightedRegression(n_receptive_fields=k, random_state=seed).fit(z[:, :n_in], z[:, n_in:])
        save("lwr", lwr, n_states=k)
    return paths, report, infos
