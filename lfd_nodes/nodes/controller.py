"""`controller` node: reproduction of a learned force-based skill (thesis §4.3.3).

Mode ``gmra`` (the ball-in-box rig): subscribes ``ft_sensor/compensated``
(frame ``ft_sensor_base_aligned``) and, for every input sample, publishes one
``robot/joint_command`` stamped with the sample's stamp (the lockstep
exact-stamp rule, DESIGN.md §3): ``velocity`` from the learned model
(:class:`lfd_nodes.control.gmra_policy.GMRaPolicy`: decimation to the model's
learning rate, HMM + GMRa, GMM + GMR or LWR, output held between model steps,
clipped to ``velocity_limits``), ``position`` and ``effort`` NaN (not
commanded), names ``joint_1..joint_6``.

Safety:
- an input that is not usable (non-finite, wrong frame) is not fed to the
  model; its tick is answered with zero velocity and the reason is logged
  (at most once a second per kind of problem). An input whose stamp is not a
  new tick (unstamped, repeated, older) is logged and not answered: its tick
  has an answer already;
- a sim-time watchdog: when no usable input came for ``watchdog_s``, zero
  velocity is commanded every control cycle, stamped with the current sim
  time, and the stall is logged once;
- a missing or corrupt model file (or bad parameters) is logged naming the
  file and the node exits with code 1: there is nothing to control with.

Episode protocol: at each ``start`` notice on ``episode`` the policy (the
decimation buffer and GMRa's forward variable) and the stamp check reset.

The input topic can be remapped (``-r ft_sensor/compensated:=ft_sensor/raw``)
together with ``input_frame`` for tests on the bare ``arm`` rig.

Mode ``gmra_position`` (the pouring rig, thesis §4.4.2): inputs the selected
wrench AND ``joint_states`` (q(t)), paired by exact stamp
(:class:`~lfd_nodes.nodes.runtime.ExactStampSync`); outputs ``q(t+1)`` as
``position`` targets (:class:`lfd_nodes.control.next_position.NextPositionPolicy`:
an HMM or a PHMM whose θ is averaged over the first samples of the
episode), ``velocity`` NaN for those joints; while the policy holds (θ
window, non-finite output) ``position`` NaN and ``velocity`` 0. The same
validation, watchdog (zero velocity = the servo keeps its target) and
episode reset.

Modes ``rules`` and ``random`` (the evaluation's baselines, thesis §4.3.3.3)
take no model: :class:`lfd_nodes.control.rules.IfThenRules` (hand-coded
if-then rules on the same compensated wrench) and
:class:`lfd_nodes.control.random_policy.RandomStrategy` (seeded random wrist
motions; at each episode start it is reseeded with the episode's seed, so
the same starts and seeds give the same trials). Everything else (safety,
stamps, episode protocol) is the same.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from lfd_nodes import topics
from lfd_nodes.bag.cdr_fast import JointStateView, joint_state_template, wrench_view
from lfd_nodes.bag.errors import CdrDecodeError
from lfd_nodes.control.gmra_policy import InputValidator, Rejection, Watchdog
from lfd_nodes.control.impedance_policy import DEFAULT_LEG_GATE, PolicyLimits
from lfd_nodes.control.modes import build_policy
from lfd_nodes.nodes import qos
from lfd_nodes.nodes.runtime import ExactStampSync, NodeLoop, run_node, wait_for_matched_subscribers
from lfd_nodes.sim.arm import ArmParams
from lfd_nodes.sim.kinematics import ARM_JOINTS

MODES = ("gmra", "rules", "random", "gmra_position", "impedance")
MODEL_FREE_MODES = ("rules", "random")
NAN = float("nan")
REJECTION_LOG_PERIOD_S = 1.0  # wall seconds between two log lines of one kind of problem


@dataclass(frozen=True)
class ControllerConfig:
    model: str
    mode: str
    watchdog_s: float
    velocity_limits: tuple
    control_rate_hz: float
    input_frame: str
    min_transition: float
    use_sim_time: bool
    seed: int = 0
    wait_for_subscribers: int = 0
    leg_gate: float = DEFAULT_LEG_GATE


def validate_config(c: ControllerConfig) -> ControllerConfig:
    """Raise ValueError naming the parameter and the bad value."""
    if not c.model and c.mode not in MODEL_FREE_MODES:
        raise ValueError("parameter model is empty: pass -p model:=<path to a model file>")
    if not c.use_sim_time:
        # Input stamps are sim time and the watchdog compares them with this
        # node's clock: on the wall clock every input would look stale.
        raise ValueError("use_sim_time must be true: the controller runs on the sim clock (/clock)")
    if c.mode not in MODES:
        raise ValueError(f"mode must be one of {list(MODES)}, got {c.mode!r}")
    if c.wait_for_subscribers < 0:
        raise ValueError(f"wait_for_subscribers must be >= 0, got {c.wait_for_subscribers!r}")
    if not (math.isfinite(c.watchdog_s) and c.watchdog_s > 0):
        raise ValueError(f"watchdog_s must be > 0 s, got {c.watchdog_s!r}")
    if not (math.isfinite(c.control_rate_hz) and c.control_rate_hz > 0):
        raise ValueError(f"control_rate_hz must be > 0, got {c.control_rate_hz!r}")
    vl = c.velocity_limits
    if len(vl) != len(ARM_JOINTS) or not all(math.isfinite(v) and v > 0 for v in vl):
        raise ValueError(f"velocity_limits must be {len(ARM_JOINTS)} positive rad/s values, got {list(vl)!r}")
    if not c.input_frame:
        raise ValueError("input_frame must not be empty")
    if not (math.isfinite(c.min_transition) and c.min_transition >= 0):
        raise ValueError(f"min_transition must be >= 0, got {c.min_transition!r}")
    PolicyLimits(leg_gate=c.leg_gate)       # the impedance policy's own rule for leg_gate
    return c


def make_policy(c: ControllerConfig):
    """The policy object of a mode (``reset()``, ``update(stamp_ns, wrench)``):
    :func:`lfd_nodes.control.modes.build_policy` with this node's parameters."""
    return build_policy(c.mode, c.model, control_rate_hz=c.control_rate_hz, velocity_limits=c.velocity_limits,
                        min_transition=c.min_transition, seed=c.seed, leg_gate=c.leg_gate)


class ControllerNode(Node):
    def __init__(self):
        super().__init__("controller")
        d = ParameterDescriptor
        p = self.declare_parameter
        p("model", "", d(description="model file (.npz) written by the learner"))
        p("mode", "gmra", d(description=f"one of {list(MODES)}"))
        p("watchdog_s", 0.05, d(description="sim seconds without usable input before commanding zero velocity"))
        p("velocity_limits", list(ArmParams().velocity_limits), d(description="rad/s per joint, joint_1..joint_6"))
        p("control_rate_hz", 1000.0, d(description="rate of the input samples"))
        p("input_frame", topics.FRAME_FT_BASE_ALIGNED, d(description="frame_id the input wrench must carry"))
        p("min_transition", 1e-4, d(description="HMM: floor on transition probabilities (recovery, §4.3.3.2)"))
        p("leg_gate", DEFAULT_LEG_GATE, d(description="mode impedance: chi-square quantile of the leg-frame gate "
                                           "(a component acts only where its leg-frame Gaussian covers the "
                                           "end effector; 1.0 = off, Eq. (5.2) alone)"))
        p("seed", 0, d(description="mode random: seed before the first episode notice (then the episode's seed)"))
        p("wait_for_subscribers", 0, d(description="before answering any input, wait until the command topic has "
                                                   "this many matched subscribers (e.g. 2: the sim and a recorder)"))
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        log = self.get_logger()
        try:
            self.cfg = validate_config(ControllerConfig(
                model=g("model"), mode=g("mode"), watchdog_s=float(g("watchdog_s")),
                velocity_limits=tuple(float(v) for v in g("velocity_limits")),
                control_rate_hz=float(g("control_rate_hz")), input_frame=g("input_frame"),
                min_transition=float(g("min_transition")), use_sim_time=bool(g("use_sim_time")),
                seed=int(g("seed")), wait_for_subscribers=int(g("wait_for_subscribers")),
                leg_gate=float(g("leg_gate"))))
            self.policy = make_policy(self.cfg)
        except ValueError as e:  # ModelFileError is one, and names the file
            log.fatal(f"cannot start: {e}")
            raise SystemExit(1) from None
        if self.cfg.mode == "gmra_position":
            spec = self.policy.spec
            log.info(f"model {self.cfg.model}: {self.policy.kind}, inputs {list(spec.selected_inputs)} + q(t) -> "
                     f"q(t+1) of {list(spec.joints)} at {spec.learning_rate_hz:g} Hz"
                     + (f", theta {list(spec.theta_components)} over {list(spec.theta_window_s)} s"
                        if spec.theta_components else ""))
        elif self.cfg.mode == "impedance":
            m = self.policy.model
            log.info(f"model {self.cfg.model}: PGMM of {m.n_components} components, frames {list(m.frames)}, "
                     f"features x + {list(m.selected_names)} at {m.learning_rate_hz:g} Hz -> robot/wrench_command")
        elif self.cfg.mode == "gmra":
            spec = self.policy.spec
            log.info(f"model {self.cfg.model}: {self.policy.kind}, inputs {list(spec.selected_inputs)} -> "
                     f"velocities of {list(spec.outputs)}, learning rate {spec.learning_rate_hz:g} Hz "
                     f"(one model step per {self.policy.period_ticks} input samples, decimation {spec.decimation!r})")
        else:
            log.info(f"mode {self.cfg.mode}: {self.policy.kind} (no model)")
        self.validator = InputValidator(self.cfg.input_frame)
        self.watchdog = Watchdog(self.cfg.watchdog_s)
        self.loop = NodeLoop(self)
        # Subscriptions first: a lockstep sim starts once it sees our publisher.
        self.loop.follow_episodes(self.on_episode_start)
        # Raw subscriptions and a refilled command payload (lfd_nodes.bag.cdr_fast), as in
        # ft_filter and haptic: rclpy's message objects cost ~20-40 µs a JointState each way.
        if self.cfg.mode == "gmra_position":
            self.sync = ExactStampSync(2, self.on_wrench_and_q)
            self._js_view = JointStateView()
            self.loop.subscribe(WrenchStamped, topics.FT_COMPENSATED, qos.STREAM,
                                self.sync.raw_input(0, wrench_view, self._undecodable), raw=True)
            self.loop.subscribe(JointState, topics.JOINT_STATES, qos.STREAM,
                                self.sync.raw_input(1, self._js_view.read, self._undecodable), raw=True)
        elif self.cfg.mode == "impedance":
            from lfd_nodes.nodes.controller_impedance import ImpedanceIO

            self.impedance = ImpedanceIO(self, self.policy, input_frame=self.cfg.input_frame)
        else:
            self.loop.subscribe(WrenchStamped, topics.FT_COMPENSATED, qos.STREAM, self.on_wrench, raw=True)
        self.pub = self.create_publisher(JointState, topics.JOINT_COMMAND, qos.STREAM)
        self.loop.create_sim_timer(1.0 / self.cfg.control_rate_hz, self.on_control_cycle)
        n = len(ARM_JOINTS)
        proto = JointState()
        proto.name = list(ARM_JOINTS)
        proto.position, proto.velocity, proto.effort = [NAN] * n, [0.0] * n, [NAN] * n
        self._cmd = joint_state_template(serialize_message(proto))   # effort stays NaN
        self._nan = [NAN] * n
        self._zero = [0.0] * n
        self.answered = 0
        self.rejected = 0
        self.watchdog_commands = 0
        self.late = 0               # single-input path: samples of a previous episode taken after the next began
        self._nonfinite_seen = 0
        self._last_log: dict[str, float] = {}
        self._last_watchdog_ns = None

    def on_episode_start(self, notice):
        if self.cfg.mode == "random":
            self.policy.reset(seed=notice.seed)
        else:
            self.policy.reset()
        self.validator.reset()
        # A sample of the previous episode taken after this notice (the notice is dispatched
        # first in a wait, and the sim starts the next episode without a wall pause) is dropped,
        # never answered from the new episode's state (loop.episode_start_ns).
        if self.cfg.mode == "gmra_position":
            self.sync.reset(notice.stamp_ns)
        if self.cfg.mode == "impedance":
            self.impedance.reset(notice.stamp_ns)

    def _log_rejection(self, stamp_ns, rejection):
        self.rejected += 1
        now = time.monotonic()
        if now - self._last_log.get(rejection.kind, -math.inf) >= REJECTION_LOG_PERIOD_S:
            self._last_log[rejection.kind] = now
            action = "commanding zero velocity for its tick" if rejection.answer else "not answered"
            self.get_logger().warning(
                f"rejected {topics.FT_COMPENSATED} sample stamped {'?' if stamp_ns is None else stamp_ns} ns: "
                f"{rejection.reason}; "
                f"{action} ({self.rejected} rejected so far)")

    def _note_nonfinite(self, stamp_ns):
        """Log (at most every REJECTION_LOG_PERIOD_S) when the model gave no output for a period."""
        n = self.policy.n_nonfinite
        if n == self._nonfinite_seen:
            return
        self._nonfinite_seen = n
        now = time.monotonic()
        if now - self._last_log.get("nonfinite", -math.inf) >= REJECTION_LOG_PERIOD_S:
            self._last_log["nonfinite"] = now
            self.get_logger().warning(
                f"the model gave no output for the learning period ending at {stamp_ns} ns (an input beyond "
                f"every state it learned, or beyond float range): zero velocity or holding for that period, "
                f"its memory reset ({n} such periods so far)")

    def _undecodable(self, error):
        self._log_rejection(None, Rejection("decode", f"undecodable input: {error}", answer=False))

    def _command(self, stamp_ns: int, position, velocity):
        """Publish one ``robot/joint_command`` (both runs written every time: the template keeps
        what it was last filled with)."""
        self.pub.publish(self._cmd.fill(stamp_ns, position=position, velocity=velocity))

    def on_wrench(self, cdr: bytes):
        """Modes gmra, rules, random: one compensated-wrench sample (raw CDR) → one command."""
        try:
            stamp_ns, frame_id, wrench = wrench_view(cdr)
        except CdrDecodeError as e:
            self._undecodable(e)
            return
        if stamp_ns < self.loop.episode_start_ns:
            self.late += 1
            return
        rejection = self.validator.check(stamp_ns, frame_id, wrench)
        if rejection is None:
            velocity = self.policy.update(stamp_ns, wrench).tolist()
            self._note_nonfinite(stamp_ns)
            if self.watchdog.feed(stamp_ns):
                self.get_logger().info(f"input resumed at {stamp_ns} ns")
        else:
            self._log_rejection(stamp_ns, rejection)
            if not rejection.answer:
                return
            velocity = self._zero
        self._command(stamp_ns, self._nan, velocity)
        self.answered += 1

    def on_wrench_and_q(self, stamp_ns: int, msgs):
        """Mode gmra_position: one tick's wrench and joint states (same stamp), as decoded by
        ``wrench_view`` and ``JointStateView.read``."""
        (_, frame_id, wrench), (_, _, names, position, _, _) = msgs
        rejection = self.validator.check(stamp_ns, frame_id, wrench)
        target = None
        if rejection is None:
            try:
                q = [float(position[names.index(j)]) for j in ARM_JOINTS]
            except (ValueError, IndexError):
                rejection = Rejection("joints", f"joint_states lacks some of {list(ARM_JOINTS)}: "
                                      f"names {list(names)}", answer=True)
            else:
                if not all(math.isfinite(v) for v in q):
                    rejection = Rejection("non_finite", f"non-finite joint positions {q}", answer=True)
                elif (problem := self.policy.joints_problem(q)) is not None:
                    rejection = Rejection("joints", problem, answer=True)
                else:
                    target = self.policy.update(stamp_ns, wrench, q)
                    self._note_nonfinite(stamp_ns)
                    if self.watchdog.feed(stamp_ns):
                        self.get_logger().info(f"input resumed at {stamp_ns} ns")
        if rejection is not None:
            self._log_rejection(stamp_ns, rejection)
            if not rejection.answer:
                return
        if target is None:
            self._command(stamp_ns, self._nan, self._zero)
        else:
            self._command(stamp_ns, target.tolist(), self._nan)
        self.answered += 1

    def on_control_cycle(self, now_ns: int):
        stale, began = self.watchdog.poll(now_ns)
        if not stale or now_ns == self._last_watchdog_ns:
            return  # (the loop's timer may fire twice at one clock reading while the clock pauses)
        self._last_watchdog_ns = now_ns
        if began:
            age_ms = (now_ns - self.watchdog.last_ns) * 1e-6
            self.get_logger().warning(
                f"watchdog: no usable {topics.FT_COMPENSATED} input for {age_ms:.1f} ms of sim time "
                f"(last stamped {self.watchdog.last_ns} ns, timeout {1e3 * self.cfg.watchdog_s:g} ms); "
                "commanding zero velocity until input resumes")
        self._command(now_ns, self._nan, self._zero)
        self.watchdog_commands += 1

    def run(self):
        self._wait_for_subscribers()
        self.loop.spin()

    def _wait_for_subscribers(self, timeout_s: float = 60.0):
        """Hold every answer until the command publisher has matched ``wait_for_subscribers``
        subscriptions. In lockstep the sim waits for our commands, so this holds the whole
        graph; without it a recorder that discovers this publisher later than the sim does
        misses the first commands, and nothing counts them as lost (its sequence base is
        the first sample it got): a table-assembly trial once lost its first 910 commands."""
        pub = self.impedance.pub if self.cfg.mode == "impedance" else self.pub
        wait_for_matched_subscribers(pub, self.cfg.wait_for_subscribers, self.get_logger(), timeout_s)

    def _late_total(self) -> int:
        sync = self.impedance.sync if self.cfg.mode == "impedance" else getattr(self, "sync", None)
        return self.late + (sync.stale if sync is not None else 0)

    def close(self):
        if self.cfg.mode == "impedance":   # its inputs and answers are counted by ImpedanceIO
            self.get_logger().info(f"{self.impedance.summary()}, {self._late_total()} late samples dropped")
            return
        self.get_logger().info(
            f"answered {self.answered} input samples ({self.rejected} rejected, {self._late_total()} late "
            "ones dropped: of a previous episode, or of a tick already answered), "
            f"{self.watchdog_commands} watchdog zero commands, {self.policy.n_nonfinite} non-finite "
            "model outputs replaced by zero")


def main(args=None):
    run_node(ControllerNode, args)


if __name__ == "__main__":
    main()
