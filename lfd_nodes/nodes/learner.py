"""`learner` node: the learning stage behind a trigger (DESIGN.md §2).

A ``std_srvs/Trigger`` service ``~/learn`` runs :func:`lfd_nodes.jobs.learn.learn`
on the bags of the ``dataset`` folder with the node's parameters and writes
the model file. The work runs inside the node's loop, so the node answers
nothing else while it learns (seconds to minutes); progress goes to the node
logger, one line per fitted number of states.

On success the response has ``success=True`` and a summary, and a latched
notice (``qos.LATCHED``, so a controller started later still gets it) is
published on ``learner/model``: std_msgs/String with JSON
``{"model": path, "sha256": ..., "selected": [...], "n_states": K,
"learning_rate_hz": ..., "stamp_ns": ...}`` (``stamp_ns``: the node's ROS
clock, sim time when ``/clock`` runs, else 0). On failure (no bags, a
truncated bag, bad settings...) the response has ``success=False`` and the
reason; the node keeps running and can be triggered again. The learner never
subscribes to ``task/...``; it reads only the topics it is told to (DESIGN.md §2).
"""
from __future__ import annotations

import json
import traceback
from dataclasses import dataclass
from pathlib import Path

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from lfd_nodes import topics
from lfd_nodes.bag.dataset import DatasetError
from lfd_nodes.jobs.learn import (DEFAULT_OUTPUT_CUTOFF_HZ, DEFAULT_OUTPUT_KIND, DEFAULT_POSE_LEAD_S,
                                  DEFAULT_RATE_HZ, DEFAULT_STATES, DEFAULT_STATES_CAP, check_settings,
                                  default_model_path, learn, parse_states)
from lfd_nodes.learning.errors import LearningError
from lfd_nodes.nodes import qos
from lfd_nodes.nodes.runtime import NodeLoop, run_node

#: The latched model notice (relative, like every topic).
MODEL_TOPIC = "learner/model"


@dataclass(frozen=True)
class LearnerParams:
    rig: str
    dataset: str
    out: str
    rate_hz: float
    states: tuple
    selection: str
    k: int
    phi: float
    seed: int
    split: str
    inputs: str
    outputs: str
    sensitivity: bool
    output_cutoff_hz: float | None = DEFAULT_OUTPUT_CUTOFF_HZ
    output_kind: str = DEFAULT_OUTPUT_KIND
    pose_lead_s: float = DEFAULT_POSE_LEAD_S
    states_cap: int | None = DEFAULT_STATES_CAP

    def model_path(self) -> Path:
        """``out``, or ``models/<rig>/<dataset name>.npz`` in the checkout."""
        return Path(self.out) if self.out else default_model_path(self.rig, self.dataset)


def validate_params(raw: dict) -> LearnerParams:
    """Parameters → :class:`LearnerParams`; raises ValueError naming the key and the value."""
    if not raw["rig"]:
        raise ValueError("rig '' must name a rig (ball_in_box or arm; pouring and table_assembly have "
                         "their own learners, scripts/learn.sh)")
    try:
        rate_hz = float(raw["rate_hz"])
        phi = float(raw["phi"])
    except (TypeError, ValueError):
        raise ValueError(f"rate_hz {raw['rate_hz']!r} and phi {raw['phi']!r} must be numbers") from None
    states = parse_states(raw["states"])
    try:
        cutoff = float(raw.get("output_cutoff_hz", DEFAULT_OUTPUT_CUTOFF_HZ)) or None
    except (TypeError, ValueError):
        raise ValueError(f"output_cutoff_hz {raw.get('output_cutoff_hz')!r} must be a number of Hz (0 = raw)") from None
    kind = raw.get("output_kind", DEFAULT_OUTPUT_KIND)
    try:
        lead = float(raw.get("pose_lead_s", DEFAULT_POSE_LEAD_S))
    except (TypeError, ValueError):
        raise ValueError(f"pose_lead_s {raw.get('pose_lead_s')!r} must be a number of s") from None
    check_settings(rate_hz, raw["selection"], int(raw["k"]), phi, cutoff, kind, lead)
    cap = raw.get("states_cap", DEFAULT_STATES_CAP)
    if not isinstance(cap, int) or isinstance(cap, bool) or cap < 0:
        raise ValueError(f"states_cap {cap!r} must be an int >= 0 (0 = keep to the range)")
    return LearnerParams(rig=raw["rig"], dataset=raw["dataset"], out=raw["out"], rate_hz=rate_hz, states=states,
                         selection=raw["selection"], k=int(raw["k"]), phi=phi, seed=int(raw["seed"]),
                         split=raw["split"], inputs=raw["inputs"], outputs=raw["outputs"],
                         sensitivity=bool(raw["sensitivity"]), output_cutoff_hz=cutoff, output_kind=kind,
                         pose_lead_s=lead, states_cap=cap or None)


class LearnerNode(Node):
    def __init__(self):
        super().__init__("learner")
        d = ParameterDescriptor
        number = dict(dynamic_typing=True)  # `-p rate_hz:=50` and `:=50.0` both work
        self.declare_parameter("rig", "ball_in_box", d(description="rig of the demonstrations"))
        self.declare_parameter("dataset", "", d(description="folder of demonstration bags"))
        self.declare_parameter("out", "", d(description="model file; '' = models/<rig>/<dataset name>.npz"))
        self.declare_parameter("rate_hz", DEFAULT_RATE_HZ, d(description="learning rate, Hz", **number))
        self.declare_parameter("states", f"{DEFAULT_STATES[0]}:{DEFAULT_STATES[1]}",
                               d(description="numbers of HMM states tried, MIN:MAX"))
        self.declare_parameter("states_cap", DEFAULT_STATES_CAP,
                               d(description="extend the sweep up to this many states when the lowest BIC is "
                                             "at MAX (0 = keep to MIN:MAX)"))
        self.declare_parameter("selection", "mifs_u", d(description="mifs_u (k inputs) | threshold (phi)"))
        self.declare_parameter("k", 3, d(description="inputs kept by MIFS-U"))
        self.declare_parameter("phi", 0.4, d(description="threshold of Algorithm 2", **number))
        self.declare_parameter("seed", 0, d(description="seed of the HMM initialisation"))
        self.declare_parameter("split", "train", d(description="which bags train"))
        self.declare_parameter("inputs", topics.FT_COMPENSATED, d(description="wrench topic in the bags"))
        self.declare_parameter("outputs", topics.JOINT_COMMAND, d(description="joint command topic in the bags"))
        self.declare_parameter("sensitivity", True, d(description="also report the BIC pick at 0.5x and 2x the rate"))
        self.declare_parameter("output_cutoff_hz", DEFAULT_OUTPUT_CUTOFF_HZ,
                               d(description="Hz, zero-phase low-pass on velocity outputs (0 = raw)", **number))
        self.declare_parameter("output_kind", DEFAULT_OUTPUT_KIND,
                               d(description="pose (the pose pose_lead_s ahead) | velocity (the commands)"))
        self.declare_parameter("pose_lead_s", DEFAULT_POSE_LEAD_S,
                               d(description="s, how far ahead the demonstrated pose is taken", **number))
        names = ("rig", "dataset", "out", "rate_hz", "states", "selection", "k", "phi", "seed", "split",
                 "inputs", "outputs", "sensitivity", "output_cutoff_hz", "output_kind", "pose_lead_s", "states_cap")
        self.params = validate_params({n: self.get_parameter(n).value for n in names})
        self.loop = NodeLoop(self)
        self.pub = self.create_publisher(String, MODEL_TOPIC, qos.LATCHED)
        self.create_service(Trigger, "~/learn", self.on_learn)
        self.get_logger().info(f"ready: call ~/learn to learn {self.params.rig} from {self.params.dataset or '(no dataset set)'}")

    def on_learn(self, request, response):
        p = self.params
        log = self.get_logger()
        try:
            if not p.dataset:
                raise DatasetError("parameter 'dataset' is empty: set it to a folder of bags")
            out = p.model_path()
            log.info(f"learning {p.rig} from {p.dataset} into {out}")
            _, report = learn(p.dataset, out, rig=p.rig, rate_hz=p.rate_hz, n_states_range=p.states,
                              selection=p.selection, k=p.k, phi=p.phi, seed=p.seed, split=p.split,
                              inputs=p.inputs, outputs=p.outputs, sensitivity=p.sensitivity,
                              output_cutoff_hz=p.output_cutoff_hz, output_kind=p.output_kind,
                              pose_lead_s=p.pose_lead_s, states_cap=p.states_cap, progress=log.info)
        except (DatasetError, LearningError, OSError) as exc:
            log.error(f"learning failed: {exc}")
            response.success, response.message = False, str(exc)
            return response
        except Exception as exc:  # noqa: BLE001 - a bug must not take the node down; the trace is logged
            log.error(f"learning failed unexpectedly: {exc!r}\n{traceback.format_exc()}")
            response.success, response.message = False, f"unexpected error: {exc!r}"
            return response
        notice = {"model": report["model_path"], "sha256": report["model_sha256"],
                  "selected": report["features"]["selected"], "n_states": report["n_states"],
                  "learning_rate_hz": report["learning_rate_hz"], "rig": p.rig,
                  "stamp_ns": self.get_clock().now().nanoseconds}
        self.pub.publish(String(data=json.dumps(notice, sort_keys=True)))
        response.success = True
        response.message = (f"{report['model_path']}: {report['n_states']} states on "
                            f"{', '.join(report['features']['selected'])} ({report['seconds']} s)")
        log.info(f"model ready: {response.message}")
        return response

    def run(self):
        self.loop.spin()


def main(args=None):
    run_node(LearnerNode, args)


if __name__ == "__main__":
    main()
