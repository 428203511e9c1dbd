"""Topic-level tests of the `controller` node: a real process over Fast DDS,
fed and watched by an rclpy node in the test process (which also owns /clock)."""
import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from graph_util import fresh_domain_id
from lfd_nodes.control.gmra_policy import GMRaPolicy
from lfd_nodes.episode import EpisodeNotice
from lfd_nodes.launch import Graph, NodeSpec
from lfd_nodes.nodes import qos
from lfd_nodes.nodes.runtime import NodeLoop, ns_to_stamp, stamp_to_ns, use_lfd_fastdds_profile
from lfd_nodes.sim.kinematics import ARM_JOINTS, ArmKinematics
from test_gmra_policy import example_wrenches, save_example

LIMITS = [2.0, 2.0, 2.0, 2.0, 0.8, 0.6]  # rad/s; low enough that some outputs are clipped
WATCHDOG_S = 0.05
DT = 1_000_000


class ControllerIO:
    """The controller's world: /clock, ft_sensor/compensated and episode in,
    robot/joint_command out (every command kept, in arrival order)."""

    def __init__(self, domain_id, input_topic="ft_sensor/compensated"):
        use_lfd_fastdds_profile()
        self.ctx = rclpy.Context()
        rclpy.init(args=[], context=self.ctx, domain_id=domain_id)
        self.node = Node("controller_test_io", context=self.ctx)
        self.loop = NodeLoop(self.node)
        self.pub_clock = self.node.create_publisher(Clock, "/clock", qos.CLOCK)
        self.pub_wrench = self.node.create_publisher(WrenchStamped, input_topic, qos.STREAM)
        self.pub_episode = self.node.create_publisher(String, "episode", qos.EVENTS)
        self.pub_joints = self.node.create_publisher(JointState, "joint_states", qos.STREAM)  # gmra_position
        self.commands = []
        self.loop.subscribe(JointState, "robot/joint_command", qos.STREAM, self.commands.append)
        self._clock = Clock()
        self._wrench = WrenchStamped()
        self._joints = JointState()

    def spin_until(self, predicate, timeout_s=20.0, what="condition"):
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
            self.loop.spin_once(0.01)

    def spin_for(self, seconds):
        """Serve the subscription for a while (to see that nothing more comes)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.loop.spin_once(0.01)

    def wait_matched(self, graph, joint_states=False):
        def matched():
            graph.check_running()
            return ((not joint_states or self.pub_joints.get_subscription_count() >= 1)
                    and self.pub_wrench.get_subscription_count() >= 1
                    and self.pub_clock.get_subscription_count() >= 1
                    and self.pub_episode.get_subscription_count() >= 1
                    and self.node.count_publishers("/robot/joint_command") >= 1)
        self.spin_until(matched, 30.0, "the controller's endpoints")

    def clock(self, stamp_ns):
        ns_to_stamp(stamp_ns, self._clock.clock)
        self.pub_clock.publish(self._clock)

    def wrench(self, stamp_ns, w, frame="ft_sensor_base_aligned"):
        m = self._wrench
        ns_to_stamp(stamp_ns, m.header.stamp)
        m.header.frame_id = frame
        f, t = m.wrench.force, m.wrench.torque
        f.x, f.y, f.z, t.x, t.y, t.z = (float(v) for v in w)
        self.pub_wrench.publish(m)

    def joints(self, stamp_ns, position, names=ARM_JOINTS):
        m = self._joints
        ns_to_stamp(stamp_ns, m.header.stamp)
        m.name = list(names)
        m.position = [float(v) for v in position]
        m.velocity = m.effort = [0.0] * len(m.name)
        self.pub_joints.publish(m)

    def tick(self, stamp_ns, w, frame="ft_sensor_base_aligned"):
        self.clock(stamp_ns)
        self.wrench(stamp_ns, w, frame)

    def episode_start(self, index, stamp_ns, seed=0):
        notice = EpisodeNotice(event="start", index=index, stamp_ns=stamp_ns, seed=seed)
        self.pub_episode.publish(String(data=notice.to_json()))
        assert self.pub_episode.wait_for_all_acked(Duration(seconds=5.0))

    def by_stamp(self):
        return {stamp_to_ns(c.header.stamp): c for c in self.commands}

    def close(self):
        self.loop.destroy()
        self.node.destroy_node()
        self.ctx.try_shutdown()


@pytest.fixture
def world(tmp_path):
    domain = fresh_domain_id()
    io = ControllerIO(domain)
    graph = Graph(domain_id=domain, log_dir=tmp_path / "logs")
    try:
        yield io, graph
    finally:
        graph.stop()
        io.close()


def _start_controller(graph, model, **params):
    return graph.start(NodeSpec("controller", params={"model": str(model), "velocity_limits": LIMITS,
                                                      "watchdog_s": WATCHDOG_S, **params}))


def _log(tmp_path):
    return (tmp_path / "logs" / "controller.log").read_text(errors="replace")


def _wait_for_log(io, tmp_path, text, timeout_s=10.0):
    io.spin_until(lambda: text in _log(tmp_path), timeout_s, f"{text!r} in the controller's log")


def test_one_command_per_input_with_its_stamp_and_the_policys_output(world, tmp_path):
    io, graph = world
    model = save_example(tmp_path / "model.npz")
    _start_controller(graph, model)
    io.wait_matched(graph)
    stamps, w = example_wrenches(300)
    stamps = [int(s) for s in stamps]
    nan_at, frame_at, dup_at, reset_at = 37, 58, 80, 150
    w[nan_at, 1] = np.nan
    policy = GMRaPolicy.from_file(model, velocity_limits=LIMITS)
    expected = {}
    for k, (s, wk) in enumerate(zip(stamps, w)):
        if k == reset_at:
            policy.reset()
        expected[s] = np.zeros(6) if k in (nan_at, frame_at) else policy.update(s, wk)
    for k, (s, wk) in enumerate(zip(stamps, w)):
        if k == reset_at:
            io.episode_start(1, s)
            # a sample of the previous episode arriving after the notice: dropped, not answered
            # from the new episode's state (the sim starts the next episode without a pause)
            io.wrench(stamps[k - 1], w[k - 1])
        io.tick(s, wk, frame="ft_sensor" if k == frame_at else "ft_sensor_base_aligned")
        if k == dup_at:
            io.wrench(s, wk)  # the same tick again: not a new tick, no second answer
        if k % 25 == 24:  # flow control: stay within the stream depth
            io.spin_until(lambda: len(io.commands) >= k + 1, what=f"answers to {k + 1} ticks")
    io.spin_until(lambda: len(io.commands) >= len(stamps), what="one answer per tick")
    io.spin_for(0.3)  # a second answer to the repeated tick would arrive now
    got = [stamp_to_ns(c.header.stamp) for c in io.commands]
    assert got == stamps, "exactly one command per input tick, in order, with the input's stamp"
    velocities = np.array([c.velocity for c in io.commands])
    np.testing.assert_allclose(velocities, np.array([expected[s] for s in stamps]), rtol=1e-12, atol=0)
    assert np.any(np.abs(velocities) == 0.6), "some outputs hit the velocity limit"
    assert np.all(velocities[nan_at] == 0) and np.all(velocities[frame_at] == 0)
    assert np.any(velocities[nan_at - 1] != 0), "the safe command must differ from the policy's"
    assert np.all(velocities[reset_at:reset_at + 9] == 0), "the episode start reset the policy"
    for c in io.commands:
        assert list(c.name) == list(ARM_JOINTS)
        assert len(c.position) == len(c.effort) == 6
        assert np.all(np.isnan(c.position)) and np.all(np.isnan(c.effort))
    _wait_for_log(io, tmp_path, f"stamped {stamps[nan_at]} ns: non-finite wrench component(s) ['Fy']")
    log = _log(tmp_path)
    assert f"stamped {stamps[frame_at]} ns: wrench in frame 'ft_sensor', expected 'ft_sensor_base_aligned'" in log
    assert f"stamped {stamps[dup_at]} ns: stamp {stamps[dup_at]} ns is not after" in log
    graph.check_running()


def test_watchdog_commands_zero_velocity_once_input_is_stale(world, tmp_path):
    io, graph = world
    _start_controller(graph, save_example(tmp_path / "model.npz"))
    io.wait_matched(graph)
    stamps, w = example_wrenches(100)
    for s, wk in zip(stamps, w):
        io.tick(int(s), wk)
    io.spin_until(lambda: len(io.commands) >= 100, what="answers to 100 ticks")
    last = int(stamps[-1])
    assert np.any(np.array(io.commands[-1].velocity) != 0), "moving before the stall"
    io.clock(last + int(WATCHDOG_S * 1e9))  # input exactly watchdog_s old: not stale yet
    io.spin_for(0.3)
    assert len(io.commands) == 100, "no watchdog command before the timeout"
    first_stale = last + int(WATCHDOG_S * 1e9) + DT  # one control cycle later
    io.clock(first_stale)
    io.spin_until(lambda: len(io.commands) > 100, what="a watchdog command")
    cmd = io.commands[100]
    assert stamp_to_ns(cmd.header.stamp) == first_stale, "stamped with the current sim time"
    assert list(cmd.velocity) == [0.0] * 6 and np.all(np.isnan(cmd.position))
    for k in range(1, 11):
        io.clock(first_stale + k * DT)
        io.spin_until(lambda: len(io.commands) > 100 + k, what=f"watchdog command {k + 1}")
    assert all(list(c.velocity) == [0.0] * 6 for c in io.commands[100:])
    io.spin_for(0.2)
    watchdog_stamps = [stamp_to_ns(c.header.stamp) for c in io.commands[100:]]
    assert watchdog_stamps == [first_stale + k * DT for k in range(11)], "one zero command per cycle"
    resume = first_stale + 20 * DT
    io.tick(resume, w[0])
    io.spin_until(lambda: resume in io.by_stamp(), what="the answer to the resumed input")
    _wait_for_log(io, tmp_path, "input resumed")
    assert _log(tmp_path).count("watchdog: no usable") == 1, "one log line per stall"


def test_corrupt_model_file_exits_non_zero_naming_the_file(world, tmp_path):
    _io, graph = world
    bad = tmp_path / "corrupt_model.npz"
    bad.write_bytes(b"PK\x03\x04" + bytes(range(256)) * 4)
    _start_controller(graph, bad)
    assert graph.wait("controller", timeout=30) != 0
    log = _log(tmp_path)
    assert str(bad) in log and "FATAL" in log, log


@pytest.mark.parametrize("change, message", [
    ({"model": ""}, "model is empty"),
    ({"mode": "no_such_mode"}, "mode must be one of"),
    ({"watchdog_s": 0.0}, "watchdog_s"),
    ({"velocity_limits": (1.0,) * 5}, "velocity_limits"),
    ({"use_sim_time": False}, "use_sim_time must be true"),
    ({"leg_gate": 0.0}, "leg_gate"),
    ({"leg_gate": float("nan")}, "leg_gate"),
])
def test_parameters_are_validated_by_name(change, message):
    from lfd_nodes.nodes.controller import ControllerConfig, validate_config

    good = dict(model="m.npz", mode="gmra", watchdog_s=0.05, velocity_limits=(1.0,) * 6,
                control_rate_hz=1000.0, input_frame="ft_sensor_base_aligned", min_transition=1e-4,
                use_sim_time=True)
    validate_config(ControllerConfig(**good))
    with pytest.raises(ValueError, match=message):
        validate_config(ControllerConfig(**{**good, **change}))


def test_closed_loop_with_the_arm_moves_as_the_model_says(arm_closed_loop_gmm_line):
    """sim (arm, lockstep) + controller (input remapped to ft_sensor/raw) +
    recorder, two episodes (``arm_closed_loop``, recorded once for the suite): every tick
    answered, commands equal the policy run offline on the recorded wrenches (reset at each
    episode), and joint_1 turns by the integral of its commands."""
    import arm_closed_loop as loop
    from lfd_nodes.bag.reader import open_bag, read_joint_states, read_wrench

    run, d = arm_closed_loop_gmm_line, loop.DELAY_TICKS
    assert "NON-DETERMINISTIC" not in run.sim_log
    assert len(run.bags) == loop.EPISODES == 2
    for bag in run.bags:
        assert open_bag(bag).metadata["lfd_demo"]["outcome"] == "timeout"  # ran its full episode
        w_t, wrench, frames = read_wrench(bag, "/ft_sensor/raw")
        c_t, names, _, c_vel, _ = read_joint_states(bag, "/robot/joint_command")
        j_t, _, q, _, _ = read_joint_states(bag, "/joint_states")
        assert len(w_t) == loop.TICKS and set(frames) == {"ft_sensor"}
        np.testing.assert_array_equal(c_t[:len(w_t) - d], w_t[:len(w_t) - d])
        assert names == list(ARM_JOINTS)
        # joint_1 velocity = 0.4 + 0.2 (Fz - 6.8 N) rad/s: one Gaussian, so GMR is this line
        # (Fz is the tool's weight plus a seeded bias, 6-7.5 N).
        policy = GMRaPolicy(loop.gmm_line(), loop.SPEC, velocity_limits=np.full(6, 10.0))
        expected = np.array([policy.update(int(s), wk) for s, wk in zip(w_t, wrench)])
        n = len(c_t)
        np.testing.assert_allclose(c_vel, expected[:n], rtol=1e-12, atol=0)
        line = 0.4 + 0.2 * (wrench[:, 2].reshape(-1, 10).mean(axis=1) - 6.8)
        np.testing.assert_allclose(c_vel[9::10, 0], line[: len(c_vel[9::10])], rtol=1e-9)
        assert np.all(c_vel[:, 1:] == 0) and 0.1 < c_vel[10:, 0].mean() < 0.7
        # The sim applies at tick k the command stamped k - d and integrates it for one tick.
        k_end = len(j_t) - 1
        turned = q[k_end, 0] - q[0, 0]
        commanded = 1e-3 * c_vel[: k_end - d, 0].sum()
        assert commanded > 0.05, commanded
        assert abs(turned - commanded) < 0.03 * commanded + 2e-4, (turned, commanded)
        assert np.all(np.abs(q[k_end, 1:] - q[0, 1:]) < 2e-3)


def _position_model(tmp_path):
    """The smallest q(t+1) model: a 2-state HMM driving joint_6 at 100 Hz (period 10 ticks),
    no start hold (test_next_position_pouring's)."""
    from lfd_nodes.learning.model_io import save_model
    from test_next_position_pouring import _header, hmm

    return save_model(tmp_path / "position_hmm.npz", hmm(), header_extra=_header(theta=False))


def _config(mode, model="", **kw):
    from lfd_nodes.nodes.controller import ControllerConfig

    return ControllerConfig(model=str(model), mode=mode, watchdog_s=WATCHDOG_S, velocity_limits=tuple(LIMITS),
                            control_rate_hz=kw.pop("control_rate_hz", 1000.0),
                            input_frame="ft_sensor_base_aligned", min_transition=1e-4, use_sim_time=True, **kw)


def _feed(io, ticks, send, batch=25, answered=None):
    """``send(k)`` for each tick k, waiting every ``batch`` ticks for the answers so far
    (flow control: stay within the stream depth). The node may take a batch's clock before
    its inputs: ``batch`` ticks must stay within the watchdog's timeout. ``answered()``
    counts the answers (default: the commands since the call)."""
    base = len(io.commands)
    if answered is None:
        answered = lambda: len(io.commands) - base  # noqa: E731
    for k in range(ticks):
        send(k)
        if k % batch == batch - 1 or k == ticks - 1:
            io.spin_until(lambda: answered() >= k + 1, what=f"answers to {k + 1} ticks")


LOWER_1, UPPER_1 = (float(v) for v in ArmKinematics().joint_limits[0])   # joint_1's limits, rad
T0_EPISODES = 2_000_000_000


@pytest.mark.parametrize("fault", ["nan_position", "missing_joint", "beyond_limit"])
def test_gmra_position_refuses_unusable_joint_states_with_a_hold_answer(world, tmp_path, fault):
    """Mode gmra_position: a joint_states with a NaN position, without joint_3, or with a joint
    more than 0.1 rad beyond its limit gets position NaN / velocity 0 for its tick and a log line
    naming the reason; the ticks around it are answered with the policy's targets, and a joint
    within the 0.1 rad margin is accepted."""
    from lfd_nodes.nodes.controller import make_policy

    io, graph = world
    model = _position_model(tmp_path)
    _start_controller(graph, model, mode="gmra_position")
    io.wait_matched(graph, joint_states=True)
    n, bad_at, margin_at = 40, 25, 32
    stamps, w = example_wrenches(n)
    stamps = [int(s) for s in stamps]
    rng = np.random.default_rng(5)
    q = np.array([0.1, 0.7, 1.7, 0.0, -0.8, 0.5]) + rng.normal(scale=0.05, size=(n, 6))
    q[margin_at, 0] = UPPER_1 + 0.05
    names = [list(ARM_JOINTS)] * n
    if fault == "nan_position":
        q[bad_at, 2] = np.nan
        reason = "non-finite joint positions ["
    elif fault == "missing_joint":
        names[bad_at] = [j for j in ARM_JOINTS if j != "joint_3"]
        reason = f"joint_states lacks some of {list(ARM_JOINTS)}: names {names[bad_at]}"
    else:
        q[bad_at, 0] = UPPER_1 + 0.15
        reason = (f"joint_states joint_1 = {UPPER_1 + 0.15:.6g} rad is outside its limits "
                  f"[{LOWER_1:.3f}, {UPPER_1:.3f}]")
    policy = make_policy(_config("gmra_position", model))
    nan6, zero6 = [np.nan] * 6, [0.0] * 6
    expected = []                                     # (position, velocity) per tick
    for k in range(n):
        target = None if k == bad_at else policy.update(stamps[k], w[k], q[k])
        expected.append((nan6, zero6) if target is None else (target, nan6))
    assert np.all(np.isfinite(expected[bad_at - 1][0])) and np.all(np.isfinite(expected[bad_at + 1][0])), \
        "the neighbours of the bad tick have targets: the hold answer there is the refusal's"

    def send(k):
        io.clock(stamps[k])
        io.wrench(stamps[k], w[k])
        io.joints(stamps[k], [v for j, v in zip(ARM_JOINTS, q[k]) if j in names[k]], names[k])

    _feed(io, n, send)
    got = [stamp_to_ns(c.header.stamp) for c in io.commands]
    assert got == stamps, "one command per tick, the refused one included"
    np.testing.assert_array_equal(np.array([c.position for c in io.commands]),
                                  np.array([p for p, _ in expected]))
    np.testing.assert_array_equal(np.array([c.velocity for c in io.commands]),
                                  np.array([v for _, v in expected]))
    bad = io.commands[bad_at]
    assert np.all(np.isnan(bad.position)) and list(bad.velocity) == zero6
    assert np.all(np.isfinite(io.commands[margin_at].position)), "within the margin: answered normally"
    _wait_for_log(io, tmp_path, f"rejected ft_sensor/compensated sample stamped {stamps[bad_at]} ns: {reason}")
    assert "commanding zero velocity for its tick (1 rejected so far)" in _log(tmp_path)
    graph.check_running()


def test_random_mode_reseeds_from_each_episode_notice(world, tmp_path):
    """Mode random: each episode notice reseeds the strategy with the notice's seed (not the
    node's seed parameter), so two episodes with one seed give the same commands for the
    same inputs, and another seed other commands."""
    from lfd_nodes.control.random_policy import RandomStrategy

    io, graph = world
    _start_controller(graph, "", mode="random", seed=3)
    io.wait_matched(graph)
    n = 150
    _, w = example_wrenches(n)
    streams = []
    for index, seed in enumerate((7, 7, 8)):
        start = T0_EPISODES + index * n * DT      # contiguous: no clock jump for the watchdog
        io.episode_start(index, start, seed=seed)
        first = len(io.commands)
        _feed(io, n, lambda k: io.tick(start + k * DT, w[k]))
        cmds = io.commands[first:]
        assert [stamp_to_ns(c.header.stamp) for c in cmds] == [start + k * DT for k in range(n)]
        streams.append(np.array([c.velocity for c in cmds]))
    reference = RandomStrategy(7, control_rate_hz=1000.0, velocity_limits=LIMITS)
    np.testing.assert_array_equal(streams[0], [reference.update(0, wk) for wk in w])
    assert np.any(streams[0] != 0)
    np.testing.assert_array_equal(streams[1], streams[0])
    assert not np.array_equal(streams[2], streams[0]), "another seed, another trial"
    graph.check_running()



def test_rules_mode_answers_as_the_rules_run_in_process(world, tmp_path):
    """Mode rules: the node's commands equal IfThenRules run here on the same inputs, through
    all four phases and an episode reset. The inputs close a toy loop on the in-process rules'
    own commanded tilts (Tx, Ty follow roll and pitch), so the rules leave 'roll'; 50 Hz
    control (the rules' decision rate) keeps it to a few hundred ticks."""
    from lfd_nodes.control.rules import IfThenRules

    io, graph = world
    # watchdog_s: a batch of 25 ticks is 0.5 s of sim time (the node may take its clock first)
    _start_controller(graph, "", mode="rules", control_rate_hz=50.0, watchdog_s=2.0)
    io.wait_matched(graph)
    n, dt = 220, 20_000_000
    rules = IfThenRules(control_rate_hz=50.0, velocity_limits=LIMITS)
    rng = np.random.default_rng(4)
    for index in range(2):
        start = T0_EPISODES + index * n * dt      # contiguous: no clock jump for the watchdog
        rules.reset()
        io.episode_start(index, start)
        first = len(io.commands)
        expected, phases = [], set()

        def send(k):
            wk = np.r_[rng.normal(scale=0.05, size=3), 0.3 * rules.roll, 0.5 * rules.pitch, 0.0]
            expected.append(rules.update(start + k * dt, wk))
            phases.add(rules.phase)
            io.tick(start + k * dt, wk)

        _feed(io, n, send)
        cmds = io.commands[first:]
        assert [stamp_to_ns(c.header.stamp) for c in cmds] == [start + k * dt for k in range(n)]
        assert phases == {"roll", "ease", "sweep", "centre"}
        np.testing.assert_array_equal(np.array([c.velocity for c in cmds]), np.array(expected))
        assert all(np.all(np.isnan(c.position)) for c in cmds)
    graph.check_running()


def test_gmra_position_watchdog_holds_the_arm_once_its_input_pairs_stop(world, tmp_path):
    """Mode gmra_position: when the wrench/joint-state pairs stop, the controller commands the
    hold (position NaN, velocity 0) from one control cycle after watchdog_s, stamped with the sim
    time, once per cycle, and logs the stall once."""
    io, graph = world
    _start_controller(graph, _position_model(tmp_path), mode="gmra_position")
    io.wait_matched(graph, joint_states=True)
    n = 20
    stamps, w = example_wrenches(n)
    stamps = [int(s) for s in stamps]
    q = np.array([0.1, 0.7, 1.7, 0.0, -0.8, 0.5])

    def send(k):
        io.clock(stamps[k])
        io.wrench(stamps[k], w[k])
        io.joints(stamps[k], list(q), list(ARM_JOINTS))

    _feed(io, n, send)
    assert np.all(np.isfinite(io.commands[-1].position)), "targets before the stall"
    io.clock(stamps[-1] + int(WATCHDOG_S * 1e9))          # exactly watchdog_s old: not stale yet
    io.spin_for(0.3)
    assert len(io.commands) == n, "no watchdog command before the timeout"
    first_stale = stamps[-1] + int(WATCHDOG_S * 1e9) + DT
    for k in range(5):
        io.clock(first_stale + k * DT)
        io.spin_until(lambda: len(io.commands) > n + k, what=f"watchdog command {k + 1}")
    held = io.commands[n:]
    assert [stamp_to_ns(c.header.stamp) for c in held] == [first_stale + k * DT for k in range(5)]
    assert all(np.all(np.isnan(c.position)) and list(c.velocity) == [0.0] * 6 for c in held)
    _wait_for_log(io, tmp_path, "watchdog: no usable")
    assert _log(tmp_path).count("watchdog: no usable") == 1, "one log line per stall"
