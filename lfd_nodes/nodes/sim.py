"""`sim` node: MuJoCo robot + F/T sensor + task objects, and the owner of time.

One node for every rig (the rig is a parameter, :func:`lfd_nodes.sim.make_rig`).
Each tick k (dt = 1 ms) it publishes ``/clock`` = t_k, then ``joint_states``
and ``ft_sensor/raw`` stamped t_k (and ``task/<name>`` every ``task_every``
ticks), then applies the command due at k and steps the physics to t_{k+1}.
Time starts at t_0 = 1 s (DESIGN.md §3: t > 0).

Pacing (DESIGN.md §3):
- ``realtime``: ticks paced to the wall clock; the newest valid command is
  applied; a command older than ``command_timeout_s`` of sim time is dropped
  and the arm holds its position (safe state).
- ``lockstep``: as fast as the graph answers; at tick k the command stamped
  t_{k-d} (``command_delay_ticks`` = d) is applied, waiting for it if it has
  not arrived (the first command of a run up to ``start_timeout_s``: a controller
  may hold it until every subscriber matched). A wait longer than ``lockstep_timeout_s`` is logged, the
  input's safe value is applied for that tick (``rig.hold_input``, as for a stale realtime command), and
  the episode is marked non-deterministic.

Command inputs: one per name in the rig's ``accepts`` (:data:`INPUT_TOPICS`):
``robot/joint_command`` (JointState), ``robot/wrench_command``,
``partner/wrench``, ``teacher/wrench`` (WrenchStamped, ``frame_id`` checked
against ``rig.input_frames``). Every input follows the same rules: a bad
message is rejected with a throttled logged reason; in lockstep the inputs
named by ``lockstep_inputs`` (default ``auto``: the joint command on a
joint-commanded rig, else every accepted input with a matched publisher
when the graph is complete) are applied at tick k with the stamp k−d,
waited for, and replaced by the safe value on a timeout; in realtime the newest message is
applied at once, and one older than ``command_timeout_s`` is replaced by
the rig's safe value (``rig.hold_input``: joints hold, the impedance arm
goes compliant, the people let go).

Episodes: ``episodes`` boundaries are announced on ``episode``
(:mod:`lfd_nodes.episode`); the sim waits until every subscriber has
acknowledged a notice before publishing the next tick.

One rig per ``ROS_DOMAIN_ID`` (DESIGN.md §2): two graphs in one domain hear
each other's topics (the other rig's ``joint_states`` reach this rig's filter
and controller, which reject them, and both sims then wait out every tick).
Another ``/clock`` publisher is how the sim sees a second rig (``/clock`` is
global: namespaces do not separate it). At the start it waits for it to leave
(a graph just stopped may linger in discovery for a few seconds) and gives up
after ``start_timeout_s``, naming it; during a run it checks once per second
of sim time and, when one appears, logs an error naming it and marks the
episode non-deterministic (its bags may hold the other rig's samples). The
start check sees only what discovery has found by then: a sim that starts
within the discovery delay of another rig (seen in a suite run under load) is
caught by the run-time check instead, on both sides.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field

import numpy as np
from geometry_msgs.msg import PointStamped, PoseStamped, WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from lfd_nodes import topics
from lfd_nodes.bag.cdr_fast import (JointStateView, clock_template, joint_state_template, wrench_template,
                                    wrench_view)
from lfd_nodes.bag.errors import CdrDecodeError
from lfd_nodes.episode import EpisodeNotice
from lfd_nodes.nodes import qos
from lfd_nodes.nodes.runtime import NodeLoop, ns_to_stamp, run_node
from lfd_nodes.sim import make_rig
from lfd_nodes.sim.rig import CommandError, resolve_joint_command

T0_NS = 1_000_000_000  # first tick at t = 1 s: sim time starts at t > 0

#: Command inputs a rig may accept (``rig.accepts``): topic and message type.
INPUT_TOPICS = {
    "joint_command": (topics.JOINT_COMMAND, JointState),
    "wrench_command": (topics.WRENCH_COMMAND, WrenchStamped),
    "partner_wrench": (topics.PARTNER_WRENCH, WrenchStamped),
    "teacher_wrench": (topics.TEACHER_WRENCH, WrenchStamped),
}


@dataclass
class CommandInput:
    """One command input of the sim: parse at receipt, apply at its tick."""

    name: str
    topic: str
    read: object           # raw CDR -> (stamp_ns, frame_id, ...) (lfd_nodes.bag.cdr_fast; CdrDecodeError)
    parse: object          # what read gave -> value (raises CommandError)
    apply: object          # value -> None (into the rig)
    hold: object           # () -> the safe value of a stale input
    sub: object = None
    pending: dict = field(default_factory=dict)   # lockstep: stamp -> value
    latest_stamp: int | None = None               # realtime: stamp of the applied value
    held: object = None                           # lockstep: the value applied
    waited: bool = False                          # lockstep: the sim waits for it
    delivered: bool = False                       # lockstep: a command came since the run started
    rejected: int = 0
    received: int = 0                             # decoded this episode (the end notice's `received`)
    last_log: float = 0.0


def make_inputs(rig) -> dict:
    """The :class:`CommandInput` of each input in ``rig.accepts``. Commands are taken as raw
    CDR and read by :mod:`lfd_nodes.bag.cdr_fast` (rclpy's JointState object cost ~15 µs a
    tick more, measured 2026-12-20: 22.5 against 7.6 µs)."""
    frames = getattr(rig, "input_frames", {})

    def wrench_parser(name):
        allowed = frames.get(name)

        def parse(decoded):
            _, frame, w = decoded
            w = np.array(w)
            if not np.all(np.isfinite(w)):
                raise CommandError(f"{name} contains a non-finite value: {w.tolist()}")
            if allowed is not None and frame not in allowed:
                raise CommandError(f"{name} frame_id {frame!r} is not one of {list(allowed)}")
            return w, frame
        return parse

    inputs = {}
    for name in rig.accepts:
        if name not in INPUT_TOPICS:
            raise ValueError(f"rig {rig.name!r} accepts unknown input {name!r}; known: {list(INPUT_TOPICS)}")
        topic = INPUT_TOPICS[name][0]
        if name == "joint_command":
            inputs[name] = CommandInput(
                name, topic, read=JointStateView().read,
                parse=lambda d: resolve_joint_command(rig.joint_names, d[2], d[3], d[4]),
                apply=rig.apply_joint_command, hold=rig.hold_command)
        elif name == "wrench_command":
            inputs[name] = CommandInput(
                name, topic, read=wrench_view, parse=wrench_parser(name),
                apply=lambda v: rig.apply_wrench_command(None) if v is None else rig.apply_wrench_command(*v),
                hold=lambda: rig.hold_input("wrench_command"))
        elif name == "partner_wrench":
            inputs[name] = CommandInput(
                name, topic, read=wrench_view, parse=wrench_parser(name),
                apply=lambda v: rig.apply_partner_wrench(*v),
                hold=lambda: (rig.hold_input("partner_wrench"), "table"))
        else:
            inputs[name] = CommandInput(
                name, topic, read=wrench_view, parse=wrench_parser(name),
                apply=lambda v: rig.apply_teacher_wrench(*v),
                hold=lambda: (rig.hold_input("teacher_wrench"), frames.get(name, ("",))[0]))
    return inputs


@dataclass(frozen=True)
class SimConfig:
    rig: str
    rig_params: dict
    pacing: str
    command_delay_ticks: int
    lockstep_timeout_s: float
    command_timeout_s: float
    episodes: int
    episode_duration_s: float
    seed: int
    initial_conditions: list
    splits: list
    episode_extras: list
    first_index: int
    wait_for_commands: bool
    max_lead_ticks: int
    wait_for_subscribers: int
    wait_for_episode_subscribers: int
    wait_for_topics: dict
    start_settle_s: float
    start_timeout_s: float
    episode_gap_s: float
    on_finish: str
    task_every: int
    lockstep_inputs: object = "auto"


def validate_config(c: SimConfig) -> SimConfig:
    """Raise ValueError naming the parameter and the bad value."""
    if c.pacing not in ("realtime", "lockstep"):
        raise ValueError(f"pacing must be 'realtime' or 'lockstep', got {c.pacing!r}")
    if not 0 <= c.command_delay_ticks <= 100:
        raise ValueError(f"command_delay_ticks must be in 0..100, got {c.command_delay_ticks}")
    for key in ("lockstep_timeout_s", "command_timeout_s", "episode_duration_s", "start_timeout_s"):
        if not getattr(c, key) > 0:
            raise ValueError(f"{key} must be > 0, got {getattr(c, key)}")
    if c.episodes < 0:
        raise ValueError(f"episodes must be >= 0 (0: one endless episode), got {c.episodes}")
    if c.on_finish not in ("exit", "idle"):
        raise ValueError(f"on_finish must be 'exit' or 'idle', got {c.on_finish!r}")
    if not 1 <= c.max_lead_ticks < qos.STREAM_DEPTH:
        raise ValueError(f"max_lead_ticks must be in 1..{qos.STREAM_DEPTH - 1} (below the stream "
                         f"QoS depth, or a lagging recorder loses messages), got {c.max_lead_ticks}")
    if c.lockstep_inputs != "auto" and not (
            isinstance(c.lockstep_inputs, list) and all(isinstance(x, str) for x in c.lockstep_inputs)):
        raise ValueError(f"lockstep_inputs must be 'auto' or a JSON list of input names, got {c.lockstep_inputs!r}")
    if c.task_every < 1:
        raise ValueError(f"task_every must be >= 1, got {c.task_every}")
    if not all(isinstance(e, dict) for e in c.episode_extras):
        raise ValueError(f"episode_extras must be a JSON list of objects, got {c.episode_extras!r}")
    if c.episode_gap_s < 0 or c.wait_for_subscribers < 0:
        raise ValueError("episode_gap_s and wait_for_subscribers must be >= 0")
    return c


def _json_param(node, name, text):
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"parameter {name} is not valid JSON ({e}): {text!r}") from None


class SimNode(Node):
    def __init__(self):
        super().__init__("sim")
        d = ParameterDescriptor
        p = self.declare_parameter
        p("rig", "arm", d(description="rig name: arm, ball_in_box, ..."))
        p("rig_params", "{}", d(description="JSON object of rig parameters"))
        p("pacing", "realtime", d(description="realtime | lockstep"))
        p("command_delay_ticks", 2, d(description="lockstep: apply at tick k the command stamped k-d"))
        p("lockstep_timeout_s", 2.0, d(description="lockstep: wall time to wait for a command"))
        p("command_timeout_s", 0.1, d(description="realtime: sim time after which a command is stale"))
        p("episodes", 0, d(description="number of episodes; 0 = one endless episode"))
        p("episode_duration_s", 10.0, d(description="cap on an episode's sim time"))
        p("seed", 0, d(description="episode i uses seed + i"))
        p("initial_conditions", "[]", d(description="JSON list, one per episode (cycled); [] = rig default"))
        p("splits", "[]", d(description="JSON list of splits per episode (cycled): train|query|test; [] = train"))
        p("episode_extras", "[]", d(description="JSON list of dicts merged into each start notice's extra (cycled), e.g. operator_profile"))
        p("first_index", 0, d(description="index of the first episode"))
        p("max_lead_ticks", 100, d(description="lockstep: most ticks the sim may run ahead of a recorder"))
        p("wait_for_commands", False, d(description="wait for a robot/joint_command publisher"))
        p("wait_for_subscribers", 0, d(description="wait until joint_states has this many subscribers"))
        p("wait_for_topics", "{}", d(description="JSON {topic: n}: wait until each has n subscribers"))
        p("start_settle_s", 0.5, d(description="wall time to wait once the graph is complete"))
        p("wait_for_episode_subscribers", 0, d(description="wait until episode has this many subscribers"))
        p("start_timeout_s", 30.0, d(description="give up waiting for the graph after this wall time"))
        # 0: nothing needs a pause at a boundary. The sim waits until every subscriber has
        # acknowledged each notice (_announce), nodes dispatch notices before data, and a
        # node drops a late sample of the previous episode by its stamp (ExactStampSync.reset).
        # The 0.3 s this was before cost ~18 s of wall time per 56-trial graph.
        p("episode_gap_s", 0.0, d(description="wall pause between episodes (none needed)"))
        p("on_finish", "exit", d(description="exit | idle after the last episode"))
        p("task_every", 10, d(description="publish task/... ground truth every N ticks"))
        p("lockstep_inputs", "auto", d(description="lockstep: JSON list of the inputs to wait for "
                                       "(joint_command, wrench_command, partner_wrench, teacher_wrench) "
                                       "or auto"))
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        self.cfg = validate_config(SimConfig(
            rig=g("rig"), rig_params=_json_param(self, "rig_params", g("rig_params")),
            pacing=g("pacing"), command_delay_ticks=g("command_delay_ticks"),
            lockstep_timeout_s=float(g("lockstep_timeout_s")),
            command_timeout_s=float(g("command_timeout_s")),
            episodes=g("episodes"), episode_duration_s=float(g("episode_duration_s")),
            seed=g("seed"),
            initial_conditions=_json_param(self, "initial_conditions", g("initial_conditions")),
            splits=_json_param(self, "splits", g("splits")), first_index=g("first_index"),
            episode_extras=_json_param(self, "episode_extras", g("episode_extras")),
            wait_for_commands=g("wait_for_commands"), max_lead_ticks=g("max_lead_ticks"),
            wait_for_subscribers=g("wait_for_subscribers"),
            wait_for_episode_subscribers=g("wait_for_episode_subscribers"),
            wait_for_topics=_json_param(self, "wait_for_topics", g("wait_for_topics")),
            start_settle_s=float(g("start_settle_s")),
            start_timeout_s=float(g("start_timeout_s")), episode_gap_s=float(g("episode_gap_s")),
            on_finish=g("on_finish"), task_every=g("task_every"),
            lockstep_inputs=(g("lockstep_inputs") if g("lockstep_inputs") == "auto"
                             else _json_param(self, "lockstep_inputs", g("lockstep_inputs")))))
        self.rig = make_rig(self.cfg.rig, **self.cfg.rig_params)
        self.loop = NodeLoop(self)
        self.dt_ns = int(round(self.rig.dt * 1e9))

        self.pub_clock = self.create_publisher(Clock, topics.CLOCK, qos.CLOCK)
        self.pub_joints = self.create_publisher(JointState, topics.JOINT_STATES, qos.STREAM)
        self.pub_raw = self.create_publisher(WrenchStamped, topics.FT_RAW, qos.STREAM)
        self.pub_events = self.create_publisher(String, topics.TASK_EVENTS, qos.EVENTS)
        self.pub_episode = self.create_publisher(String, topics.EPISODE, qos.EVENTS)
        self.pub_task = {}
        self._undeclared = set()
        # Ground-truth publishers exist before the run, so subscribers match
        # them before the first tick (a publisher made on first use loses the
        # samples published before discovery completes).
        self.rig.reset(None, seed=0)
        for name, value in self.rig.ground_truth().items():
            self._task_publisher(f"task/{name}", np.asarray(value))
        for name, size in self.rig.extras.items():   # mocap frames too (Rig.extras)
            self._task_publisher(f"mocap/{name}", np.zeros(size))
        self.inputs = make_inputs(self.rig)
        if isinstance(self.cfg.lockstep_inputs, list):
            unknown = [n for n in self.cfg.lockstep_inputs if n not in self.inputs]
            if unknown:
                raise ValueError(f"lockstep_inputs {unknown} are not inputs of rig {self.cfg.rig!r} "
                                 f"(it accepts {list(self.inputs)})")
        for inp in self.inputs.values():
            inp.sub = self.loop.subscribe(INPUT_TOPICS[inp.name][1], inp.topic, qos.STREAM,
                                          lambda cdr, inp=inp: self.on_command(inp, cdr), raw=True)
        self.loop.subscribe(String, topics.RECORDER_PROGRESS, qos.STREAM, self.on_recorder_progress)
        self._recorder_progress: dict[str, int] = {}

        self._clock_template = clock_template(serialize_message(Clock()))
        self._msg_joints = JointState()
        self._msg_joints.header.frame_id = topics.FRAME_BASE
        self._msg_joints.name = list(self.rig.joint_names)
        raw = WrenchStamped()
        raw.header.frame_id = topics.FRAME_FT
        proto = serialize_message(raw)
        self._raw_template = wrench_template(proto)
        self._js_template = None  # made at the first tick, from the rig's array lengths
        self._episode_start_ns = 0
        self.k = 0
        self._pub_wall: dict[int, float] = {}   # realtime: stamp -> wall time published
        self.latencies_s: list[float] = []
        self.published: dict[str, int] = {}
        self.finished = False

    # -- commands -------------------------------------------------------------------
    def on_command(self, inp: CommandInput, cdr: bytes):
        stamp = None
        try:
            decoded = inp.read(cdr)
            stamp = decoded[0]
            if stamp < self._episode_start_ns:
                return  # answers a tick of an earlier episode
            inp.received += 1
            value = inp.parse(decoded)
        except (CdrDecodeError, CommandError) as e:
            if isinstance(e, CdrDecodeError):
                e = f"undecodable payload: {e}"
            inp.rejected += 1
            now = time.monotonic()
            if now - inp.last_log > 1.0:
                inp.last_log = now
                self.get_logger().warning(
                    f"rejected {inp.topic} stamped {stamp if stamp is not None else '?'} ns: {e} "
                    f"({inp.rejected} rejected so far)")
            return
        if self.cfg.pacing == "lockstep":
            if not inp.waited:
                now = time.monotonic()
                if now - inp.last_log > 5.0:
                    inp.last_log = now
                    self.get_logger().warning(
                        f"lockstep: ignoring {inp.topic} (not in lockstep_inputs; it had no publisher "
                        "when the run started)")
                return
            inp.pending[stamp] = value
        elif inp.latest_stamp is None or stamp >= inp.latest_stamp:
            # Realtime: applied at once (effective from the next physics step),
            # and the loop latency sample published -> command applied is kept.
            inp.latest_stamp = stamp
            inp.apply(value)
            sent = self._pub_wall.get(stamp)
            if sent is not None and inp.name in ("joint_command", "wrench_command"):
                self.latencies_s.append(time.perf_counter() - sent)

    def on_recorder_progress(self, msg: String):
        try:
            d = json.loads(msg.data)
            self._recorder_progress[str(d["node"])] = int(d["stamp_ns"])
        except (ValueError, KeyError, TypeError):
            self.get_logger().warning(f"ignoring bad recorder/progress message {msg.data[:80]!r}")

    def _wait_for_recorders(self, stamp_ns: int, start_ns: int):
        """Lockstep flow control: stay within `max_lead_ticks` of every recorder."""
        if not self._recorder_progress:
            return
        lead_ns = self.cfg.max_lead_ticks * self.dt_ns
        deadline = None
        while True:
            behind = [n for n, s in self._recorder_progress.items()
                      if stamp_ns - max(s, start_ns) > lead_ns]
            if not behind:
                return
            if deadline is None:
                deadline = time.monotonic() + self.cfg.lockstep_timeout_s
            elif time.monotonic() > deadline:
                self.get_logger().warning(
                    f"lockstep: recorder(s) {behind} more than {self.cfg.max_lead_ticks} ticks "
                    f"behind for {self.cfg.lockstep_timeout_s} s; continuing without them")
                for n in behind:
                    del self._recorder_progress[n]
                return
            self.loop.spin_once(0.01)

    # -- publishing -----------------------------------------------------------------
    def _count(self, topic):
        self.published[topic] = self.published.get(topic, 0) + 1

    def _publish_tick(self, stamp_ns: int, local_tick: int):
        self.pub_clock.publish(self._clock_template.fill(stamp_ns))   # raw: 3.5 µs against 7 µs typed
        frame = self.rig.read_sensors()
        # Mocap frames before the tick's joints and wrench: a node that uses the latest frame
        # at each tick (the impedance controller) then has it ahead of the tick's inputs (DDS
        # does not promise an order across writers: nodes/controller_impedance.py notes).
        for name, value in frame.extra.items():
            if name not in self.rig.extras and name not in self._undeclared:
                self._undeclared.add(name)
                self.get_logger().warning(f"rig {self.cfg.rig!r} sends mocap/{name}, not in its Rig.extras: "
                                          "its publisher is made now, and its first samples may be late or lost")
            self._publish_array(f"mocap/{name}", value, stamp_ns, topics.FRAME_MOCAP)
        # Refilled CDR payloads (lfd_nodes.bag.cdr_fast: rclpy's layout, zeroed padding):
        # converting a JointState to C and serializing it cost ~25 µs a tick.
        pos, vel, eff = frame.position.tolist(), frame.velocity.tolist(), frame.effort.tolist()
        sizes = (len(pos), len(vel), len(eff))
        if self._js_template is None or self._js_template[0] != sizes:
            js = self._msg_joints
            js.position, js.velocity, js.effort = pos, vel, eff
            # (an empty array would carry rclpy's non-standard padding, DESIGN.md §7: typed path)
            self._js_template = (sizes, joint_state_template(serialize_message(js)) if all(sizes) else None)
        if self._js_template[1] is not None:
            self.pub_joints.publish(self._js_template[1].fill(stamp_ns, position=pos, velocity=vel, effort=eff))
        else:
            js = self._msg_joints
            ns_to_stamp(stamp_ns, js.header.stamp)
            js.position, js.velocity, js.effort = pos, vel, eff
            self.pub_joints.publish(js)
        self._count(topics.JOINT_STATES)
        self.pub_raw.publish(self._raw_template.fill(stamp_ns, wrench=frame.wrench.tolist()))
        self._count(topics.FT_RAW)
        if self.cfg.pacing == "realtime":
            self._pub_wall[stamp_ns] = time.perf_counter()
            self._pub_wall.pop(stamp_ns - 200 * self.dt_ns, None)
        if local_tick % self.cfg.task_every == 0:
            for name, value in self.rig.ground_truth().items():
                self._publish_array(f"task/{name}", value, stamp_ns, topics.FRAME_MOCAP)
        for event in self.rig.pop_events():
            event = dict(event, stamp_ns=stamp_ns)
            self.pub_events.publish(String(data=json.dumps(event, sort_keys=True)))
            self._count(topics.TASK_EVENTS)
            self.get_logger().info(f"task event: {event}")

    def _task_publisher(self, topic, value):
        pub = self.pub_task.get(topic)
        if pub is None:
            kind = PointStamped if value.size == 3 else PoseStamped
            # (publisher, type, the message refilled at each publish)
            pub = self.pub_task[topic] = (self.create_publisher(kind, topic, qos.STREAM), kind, kind())
        return pub

    def _publish_array(self, topic, value, stamp_ns, frame_id):
        value = np.asarray(value, dtype=float)
        publisher, kind, msg = self._task_publisher(topic, value)
        msg.header.frame_id = frame_id
        ns_to_stamp(stamp_ns, msg.header.stamp)
        v = value.tolist()
        if kind is PointStamped:
            msg.point.x, msg.point.y, msg.point.z = v[:3]
        else:  # position (3) + quaternion (x, y, z, w), ROS order (rig.py)
            p, q = msg.pose.position, msg.pose.orientation
            p.x, p.y, p.z = v[:3]
            q.x, q.y, q.z, q.w = v[3:7]
        publisher.publish(msg)
        self._count(topic)

    def _announce(self, notice: EpisodeNotice):
        self.pub_episode.publish(String(data=notice.to_json()))
        if not self.pub_episode.wait_for_all_acked(Duration(seconds=5.0)):
            self.get_logger().warning(
                f"episode {notice.index} {notice.event}: not every subscriber acknowledged "
                "the notice within 5 s")

    # -- the run ------------------------------------------------------------------
    def _wait_for_graph(self):
        deadline = time.monotonic() + self.cfg.start_timeout_s
        while True:
            waiting = []
            if self.pub_joints.get_subscription_count() < self.cfg.wait_for_subscribers:
                waiting.append(f"{self.cfg.wait_for_subscribers} subscribers on joint_states "
                               f"(have {self.pub_joints.get_subscription_count()})")
            for topic, n in self.cfg.wait_for_topics.items():
                pub = self.pub_task.get(topic, (None,))[0] or {
                    topics.JOINT_STATES: self.pub_joints, topics.FT_RAW: self.pub_raw}.get(topic)
                # Our own publishers count matched subscriptions; for another
                # node's topic, the subscriptions this process has discovered.
                name = self.resolve_topic_name(topic)
                have = pub.get_subscription_count() if pub is not None else self.count_subscribers(name)
                if have < n:
                    waiting.append(f"{n} subscribers on {topic} (have {have})")
                if pub is None and self.count_publishers(name) == 0:
                    waiting.append(f"a publisher of {topic}")
            others = self._other_rigs()
            if others:
                waiting.append(f"the other rig in ROS_DOMAIN_ID {self.context.get_domain_id()} to leave "
                               f"({_publish(others)} /clock too: one rig per domain, DESIGN.md §2; give each job "
                               "its own domain, at least 10 apart, since a job's trial graphs take the next ids)")
            have = self.pub_episode.get_subscription_count()
            if have < self.cfg.wait_for_episode_subscribers:
                waiting.append(f"{self.cfg.wait_for_episode_subscribers} subscribers on episode "
                               f"(have {have})")
            # Matched by our own subscription, not merely seen in the graph:
            # a command written before the match would be lost.
            if self.cfg.wait_for_commands:
                for inp in self._commanded_inputs():
                    if inp.sub.get_publisher_count() == 0:
                        waiting.append(f"a {inp.topic} publisher")
            if not waiting:
                # Discovery is pairwise: give the other nodes' own matches
                # (e.g. ft_filter -> recorder) a moment to complete too.
                settle = time.monotonic() + self.cfg.start_settle_s
                while time.monotonic() < settle:
                    self.loop.spin_once(0.05)
                if not self._other_rigs():   # discovered while settling: wait for it to leave
                    return
                continue
            if time.monotonic() > deadline:
                raise RuntimeError(f"sim: gave up after {self.cfg.start_timeout_s} s waiting for "
                                   + " and ".join(waiting))
            self.loop.spin_once(0.05)

    def _other_rigs(self) -> list:
        """The nodes besides this one that publish ``/clock`` (``namespace/name``): another rig in
        this domain (module docstring). The count first: 5 µs against 0.6 ms for the names
        (measured here), and it runs once per sim second."""
        topic = self.pub_clock.topic_name
        if self.count_publishers(topic) <= 1:
            return []
        names = [f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in self.get_publishers_info_by_topic(topic)]
        own = f"{self.get_namespace().rstrip('/')}/{self.get_name()}"
        if own in names:
            names.remove(own)
        # discovery can know the endpoint before the node's name (seen in a suite run under load)
        return [UNNAMED if "_NODE_NAME_UNKNOWN_" in n else n for n in names]

    def _commanded_inputs(self):
        """The inputs ``wait_for_commands`` waits for: those of ``lockstep_inputs``,
        else the joint command, else (auto on a wrench rig) none in particular."""
        if isinstance(self.cfg.lockstep_inputs, list):
            return [self.inputs[n] for n in self.cfg.lockstep_inputs]
        return [self.inputs[n] for n in ("joint_command",) if n in self.inputs]

    def _choose_waited_inputs(self):
        """Lockstep: mark the inputs the sim waits for at each tick (class docstring)."""
        if isinstance(self.cfg.lockstep_inputs, list):
            names = list(self.cfg.lockstep_inputs)
        elif set(self.inputs) == {"joint_command"}:
            names = ["joint_command"]
        else:
            names = [n for n, inp in self.inputs.items() if inp.sub.get_publisher_count() > 0]
        for n, inp in self.inputs.items():
            inp.waited = n in names
        if self.cfg.pacing == "lockstep":
            self.get_logger().info(f"lockstep: waiting at each tick for {names or 'no input'}")

    def _episode_plan(self, i):
        c = self.cfg
        ic = c.initial_conditions[i % len(c.initial_conditions)] if c.initial_conditions else None
        split = c.splits[i % len(c.splits)] if c.splits else "train"
        extra = c.episode_extras[i % len(c.episode_extras)] if c.episode_extras else {}
        return ic, split, dict(extra)

    def run(self):
        self._wait_for_graph()
        self._choose_waited_inputs()
        n = self.cfg.episodes if self.cfg.episodes > 0 else 1
        for i in range(n):
            if not self.loop.ok():
                return
            self.run_episode(self.cfg.first_index + i, endless=self.cfg.episodes == 0)
            if self.cfg.episode_gap_s and i < n - 1:
                end = time.monotonic() + self.cfg.episode_gap_s
                while time.monotonic() < end:
                    self.loop.spin_once(0.02)
        self._wait_for_acks()
        self.finished = True
        self.get_logger().info(f"finished {n} episode(s)")
        if self.cfg.on_finish == "idle":
            self.loop.spin()

    def _wait_for_acks(self, timeout_s: float = 5.0):
        """Before the sim exits: every reliable stream delivered to every matched reader (the
        last ticks' samples too; the recorder then finishes the last bag from them)."""
        pubs = [self.pub_clock, self.pub_joints, self.pub_raw, self.pub_events,
                *(v[0] for v in self.pub_task.values())]
        deadline = time.monotonic() + timeout_s
        for pub in pubs:
            left = max(0.0, deadline - time.monotonic())
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                self.get_logger().warning(f"{pub.topic_name}: not every subscriber acknowledged the "
                                          f"last samples within {timeout_s:g} s")

    def run_episode(self, index: int, endless: bool = False):
        c = self.cfg
        ic, split, extra = self._episode_plan(index - c.first_index)
        seed = c.seed + index
        used_ic = self.rig.reset(ic, seed)
        start_ns = T0_NS + self.k * self.dt_ns
        self._episode_start_ns = start_ns
        for inp in self.inputs.values():
            inp.pending.clear()
            inp.latest_stamp = None
            inp.held = None
            inp.received = 0
        self.published = {}
        common = dict(index=index, rig=c.rig, seed=seed, initial_condition=used_ic, split=split,
                      pacing=c.pacing, command_delay_ticks=c.command_delay_ticks)
        self._announce(EpisodeNotice(event="start", stamp_ns=start_ns, extra=extra, **common))
        self.get_logger().info(f"episode {index} start (seed {seed}, initial condition {used_ic})")
        max_ticks = int(round(c.episode_duration_s / self.rig.dt))
        deterministic = True
        outcome = "timeout"
        wall0 = time.monotonic()
        d = c.command_delay_ticks
        waited = [inp for inp in self.inputs.values() if inp.waited]
        other_rig = False   # seen in this episode (then logged once, and no longer checked)
        j = 0
        while endless or j < max_ticks:
            stamp = start_ns + j * self.dt_ns
            self._publish_tick(stamp, j)
            if c.pacing == "lockstep":
                if j % 20 == 0:
                    self._wait_for_recorders(stamp, start_ns)
                if j >= d:
                    due = stamp - d * self.dt_ns
                    for inp in waited:
                        value = self._wait_for_command(inp, due)
                        if value is None:
                            # No command for this tick (late, rejected, or its sender gone): the
                            # input's safe value, as a stale one gets in realtime. Holding the last
                            # command instead kept a velocity or a force acting (a dead
                            # controller's last F_d pushed the table on, uncorrected).
                            deterministic = False
                            inp.apply(inp.hold())
                            inp.held = None
                        else:
                            inp.held = value
                        self._drop_commands_before(inp, due)
                else:
                    self.loop.poll()
                for inp in waited:
                    if inp.held is not None:
                        inp.apply(inp.held)
            else:
                # Wait for the tick's wall deadline on the wait set, so a
                # command is taken (and applied) the moment it arrives.
                target = wall0 + (j + 1) * self.rig.dt
                self.loop.poll()
                while (slack := target - time.monotonic()) > 0:
                    self.loop.spin_once(slack)
                self._check_stale(stamp)
            if j % 1000 == 999 and not other_rig and (others := self._other_rigs()):
                other_rig, deterministic = True, False
                self.get_logger().error(
                    f"episode {index}: another rig in ROS_DOMAIN_ID {self.context.get_domain_id()} "
                    f"({_publish(others)} /clock too): its topics reach this graph; episode marked "
                    "non-deterministic (one rig per domain, DESIGN.md §2)")
            self.rig.step()
            self.k += 1
            j += 1
            if self.rig.done():
                outcome = "success"
                break
            if not self.loop.ok():
                outcome = "aborted"
                break
        end_ns = start_ns + j * self.dt_ns
        wall = time.monotonic() - wall0
        rtf = (j * self.rig.dt) / wall if wall > 0 else float("inf")
        if self.loop.ok():
            self._announce(EpisodeNotice(
                event="end", stamp_ns=end_ns, outcome=outcome, deterministic=deterministic,
                published=dict(self.published),
                received={inp.topic: inp.received for inp in self.inputs.values() if inp.received},
                extra={"ticks": j, "wall_s": round(wall, 4), "real_time_factor": round(rtf, 4),
                       "rejected_commands": sum(i.rejected for i in self.inputs.values()),
                       **self._latency_stats()}, **common))
        self.get_logger().info(
            f"episode {index} end: {outcome}, {j} ticks, real-time factor {rtf:.2f}"
            + ("" if deterministic else ", NON-DETERMINISTIC (a lockstep wait timed out, or another rig in the domain)"))

    def _latency_stats(self) -> dict:
        if not self.latencies_s:
            return {}
        lat = np.asarray(self.latencies_s) * 1e3
        self.latencies_s = []
        return {"loop_latency_ms": {"n": int(lat.size), "p50": round(float(np.percentile(lat, 50)), 4),
                                    "p99": round(float(np.percentile(lat, 99)), 4),
                                    "max": round(float(lat.max()), 4)}}

    def _wait_for_command(self, inp: CommandInput, due_ns):
        value = inp.pending.get(due_ns)
        if value is None:
            self.loop.poll()
            value = inp.pending.get(due_ns)
        if value is not None:
            inp.delivered = True
            return value
        # The first command of a run may take as long as the graph's start: a controller
        # holds its first answer until the recorder has matched its publisher too
        # (controller `wait_for_subscribers`), which can take seconds of discovery.
        timeout_s = self.cfg.lockstep_timeout_s if inp.delivered else max(
            self.cfg.lockstep_timeout_s, self.cfg.start_timeout_s)
        deadline = time.monotonic() + timeout_s
        while value is None:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self.get_logger().warning(
                    f"lockstep: no {inp.topic} stamped {due_ns} ns after "
                    f"{timeout_s} s; applying its safe value, episode marked "
                    "non-deterministic")
                return None
            self.loop.spin_once(min(remaining, 0.05))
            value = inp.pending.get(due_ns)
        inp.delivered = True
        return value

    def _drop_commands_before(self, inp: CommandInput, due_ns):
        pending = inp.pending
        if len(pending) > 1:
            for s in [s for s in pending if s <= due_ns]:
                del pending[s]
        else:
            pending.pop(due_ns, None)

    def _check_stale(self, stamp_ns):
        for inp in self.inputs.values():
            if inp.latest_stamp is None:
                continue
            if stamp_ns - inp.latest_stamp > self.cfg.command_timeout_s * 1e9:
                self.get_logger().warning(
                    f"realtime: last {inp.topic} is {(stamp_ns - inp.latest_stamp) / 1e6:.0f} ms old "
                    f"(> command_timeout_s {self.cfg.command_timeout_s}); applying its safe value")
                inp.apply(inp.hold())
                inp.latest_stamp = None


UNNAMED = "a node discovery has not named yet"


def _publish(names) -> str:
    return ", ".join(names) + (" publishes" if len(names) == 1 else " publish")


def main(args=None):
    run_node(SimNode, args)


if __name__ == "__main__":
    main()
