"""What does vision alone tell a table-assembly model? (issue 7, session 21;
docs/results_table_assembly.md, "What vision alone sees in the unseen situations").

A diagnostic, not a target. For each model with a leg frame (``full``, ``leg_only``) and each of
its trial bags it prints:

* the end effector's leg-frame d² to the nearest component EM tied to a leg's screwing
  (:func:`lfd_nodes.eval.table_assembly.screw_leg_d2`; the components from the training
  association, :func:`~lfd_nodes.eval.table_assembly.leg_association`) over the screwing window
  (assembly trials), the pushed window (unseen situations), and — the thesis's case for vision
  failing, the leg "close enough to one of the screw threads but without being assembled"
  (§1.4.3) — over the last second before a thread captures the leg, with the leg's height above
  where it was captured;
* the trial replayed open loop (:func:`~lfd_nodes.eval.table_assembly.replay_trial_fast`) with the
  controller's leg-frame gate and with the gate off (``leg_gate`` 1.0): the mean stiffness trace
  in the screwing / pushed window and the unseen-situation verdict. Open loop: with the gate off
  the arm would have moved otherwise, so that column says what the policy asks for on the same
  inputs, not what a trial without the gate would do.

    .venv/bin/python bench/diag_table_vision.py data/table_assembly/s20 models/table_assembly/s20 \\
        results/table_assembly/trials
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lfd_nodes.control.impedance_policy import DEFAULT_LEG_GATE, PolicyLimits  # noqa: E402
from lfd_nodes.eval.table_assembly import (BEFORE_CAPTURE_S, demo_phases, leg_association,  # noqa: E402
                                           model_levels, read_trial, replay_trial_fast, trial_metrics)
from lfd_nodes.jobs.learn_table import load_table_dataset  # noqa: E402
from lfd_nodes.learning.model_io import load_model  # noqa: E402


def _f(v, d=1):
    return "n/a" if v is None else f"{v:.{d}f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("models", type=Path, help="the folder with full.npz, leg_only.npz")
    ap.add_argument("trials", type=Path, help="the folder with trials/<model>/trial_*.mcap")
    ap.add_argument("--models-to-check", default="full,leg_only")
    a = ap.parse_args(argv)
    data = load_table_dataset(a.dataset)
    phases, legs = demo_phases(data)
    for name in a.models_to_check.split(","):
        model = load_model(a.models / f"{name}.npz")
        if "leg" not in model.frames:
            print(f"{name}: no leg frame, nothing to see with")
            continue
        owners = sorted(set(leg_association(data, model, phases, legs)["owner"].values()))
        levels = model_levels(model)
        bags = sorted((a.trials / name).glob("trial_*.mcap"))
        print(f"{name}: components tied to the legs' screwing {owners}; compliant level {levels['level']:.1f} N/m; "
              f"{len(bags)} trial bags")
        for bag in bags:
            tr = read_trial(bag)
            m = trial_metrics(tr, replay_trial_fast(tr, model, PolicyLimits(leg_gate=DEFAULT_LEG_GATE)), levels,
                              tr["scenario"], model=model, screw_components=owners)
            # the gate off: only the traces and verdicts (the d² do not depend on the gate)
            mo = trial_metrics(tr, replay_trial_fast(tr, model, PolicyLimits(leg_gate=1.0)), levels, tr["scenario"])
            line = f"  {bag.name} {tr['scenario']:8s} leg {tr['leg_index']}"
            if tr["scenario"] == "assemble" and m["captured"]:
                drop = m["leg_drop_before_capture_m"]
                line += (f": d² screwing {_f(m['leg_d2_screwing'])}, last {BEFORE_CAPTURE_S:g} s before capture "
                         f"{_f(m['leg_d2_before_capture'])} (leg {_f(None if drop is None else drop * 100)} "
                         f"cm above at its start); trace screwing, gate {_f(m['trace_stiff_phase'])} / off "
                         f"{_f(mo['trace_stiff_phase'])} N/m")
            else:
                line += (f": d² pushed {_f(m['leg_d2_push'])}; trace pushed, gate {_f(m.get('trace_push_mean'))} / off "
                         f"{_f(mo.get('trace_push_mean'))} N/m; compliant, gate {m['compliant_while_pushed']} / off "
                         f"{mo['compliant_while_pushed']}")
            print(line, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
