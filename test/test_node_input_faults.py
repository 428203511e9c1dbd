"""Bad inputs to the real haptic, partner and controller processes (audit F12): a non-finite
joint state or wrench, a joint state of the wrong size, an undecodable payload. Each is
answered the way the node's safety rule says (zero velocity, hands off, or no answer for an
unreadable sample), logged, and the node answers the next good sample.

The test process plays the sim: it publishes the node's inputs tick by tick (stamps on the
1 kHz grid, task topics every ``task_every`` ticks as the sim does) through
test_controller_node's ControllerIO (its own rclpy context in the test's domain)."""
import numpy as np
from geometry_msgs.msg import PointStamped, PoseStamped, WrenchStamped
from rclpy.serialization import serialize_message

from lfd_nodes.control.gmra_policy import GMRaPolicy
from lfd_nodes.launch import NodeSpec
from lfd_nodes.nodes import qos
from lfd_nodes.nodes.runtime import ns_to_stamp, stamp_to_ns
from lfd_nodes.sim.kinematics import ARM_JOINTS
from test_controller_node import (LIMITS, _feed, _log, _start_controller, _wait_for_log,  # noqa: F401
                                  world)  # world: the fixture
from test_gmra_policy import example_wrenches, save_example

T0 = 1_000_000_000
DT = 1_000_000
TASK_EVERY = 10


def _listen(io, msg_type, topic):
    got = []
    io.loop.subscribe(msg_type, topic, qos.STREAM, got.append)
    return got


def _matched(io, graph, publishers, topics):
    def ok():
        graph.check_running()
        return (all(p.get_subscription_count() >= 1 for p in publishers)
                and all(io.node.count_publishers(t) >= 1 for t in topics))
    io.spin_until(ok, 30.0, "the node's endpoints")


def _text(tmp_path, name):
    return (tmp_path / "logs" / f"{name}.log").read_text(errors="replace")


def _wait_for_text(io, tmp_path, name, text, timeout_s=10.0):
    io.spin_until(lambda: text in _text(tmp_path, name), timeout_s, f"{text!r} in the {name} log")


def test_haptic_commands_zero_velocity_for_a_non_finite_joint_state_or_wrench(world, tmp_path):
    """haptic in ball_in_box mode: a NaN joint position, a NaN wrench component and a joint
    state without joint_3 each get zero velocity (and zero rendered feedback) for their tick,
    with a log line naming the tick; the person's non-zero answers resume at the next tick."""
    io, graph = world
    graph.start(NodeSpec("haptic", params={"mode": "ball_in_box", "rig": "ball_in_box", "profile": "careful",
                                           "task_every": TASK_EVERY}))
    pub_ball = io.node.create_publisher(PointStamped, "task/ball", qos.STREAM)
    feedback = _listen(io, WrenchStamped, "haptic/feedback")
    _matched(io, graph, [io.pub_wrench, io.pub_joints, pub_ball, io.pub_episode],
             ["/robot/joint_command", "/haptic/feedback"])
    n, nan_q_at, nan_w_at, missing_at = 60, 21, 33, 40
    home = [0.0, 0.698132, 1.745329, 0.0, -0.872665, 0.0]    # the ball_in_box rig's home pose
    ball = PointStamped()
    ball.point.x, ball.point.y = 0.05, 0.02

    def send(k):
        s = T0 + k * DT
        w = [0.0, 0.0, -5.0, 0.01, 0.0, 0.0]
        q, names = list(home), list(ARM_JOINTS)
        if k == nan_q_at:
            q[1] = float("nan")
        if k == nan_w_at:
            w[2] = float("nan")
        if k == missing_at:
            q, names = q[:2] + q[3:], names[:2] + names[3:]
        io.wrench(s, w)
        io.joints(s, q, names)
        if k % TASK_EVERY == 0:       # the sim's task/ball ticks (haptic waits for them)
            ns_to_stamp(s, ball.header.stamp)
            pub_ball.publish(ball)

    _feed(io, n, send, answered=lambda: min(len(io.commands), len(feedback)))
    assert [stamp_to_ns(c.header.stamp) for c in io.commands] == [T0 + k * DT for k in range(n)]
    assert [stamp_to_ns(f.header.stamp) for f in feedback] == [T0 + k * DT for k in range(n)]
    velocity = np.array([c.velocity for c in io.commands])
    felt = np.array([[f.wrench.force.x, f.wrench.force.y, f.wrench.force.z,
                      f.wrench.torque.x, f.wrench.torque.y, f.wrench.torque.z] for f in feedback])
    for bad in (nan_q_at, nan_w_at, missing_at):
        assert np.all(velocity[bad] == 0.0), (bad, velocity[bad])
        assert np.all(felt[bad] == 0.0), (bad, felt[bad])
        assert np.any(velocity[bad - 1] != 0) and np.any(velocity[bad + 1] != 0), \
            "the person moves on the good ticks around it: zero is the refusal's answer"
        assert np.any(felt[bad + 1] != 0)
    assert np.all(np.isfinite(velocity)) and np.all(np.isfinite(felt))
    assert np.count_nonzero(np.all(velocity == 0.0, axis=1)) == 3, "only the bad ticks are zero"
    for bad in (nan_q_at, nan_w_at, missing_at):
        _wait_for_text(io, tmp_path, "haptic", f"tick {T0 + bad * DT}: non-finite joint state or wrench; "
                                               "commanding zero velocity")
    graph.check_running()


def test_partner_goes_hands_off_without_seven_finite_joint_positions(world, tmp_path):
    """partner (demonstration role): a joint state with a NaN position, or with 6 positions,
    gets a zero partner/wrench (frame table) and a zero teacher/wrench for its tick, logged
    once; the people push the table again at the next tick."""
    io, graph = world
    graph.start(NodeSpec("partner", params={"role": "demonstration", "profile": "steady",
                                            "task_every": TASK_EVERY}))
    pub_leg = io.node.create_publisher(PoseStamped, "task/leg", qos.STREAM)
    pub_asm = io.node.create_publisher(PointStamped, "task/assembly", qos.STREAM)
    partner = _listen(io, WrenchStamped, "partner/wrench")
    teacher = _listen(io, WrenchStamped, "teacher/wrench")
    _matched(io, graph, [io.pub_joints, pub_leg, pub_asm, io.pub_episode],
             ["/partner/wrench", "/teacher/wrench"])
    # The table_assembly rig at its reset (TableAssemblyRig().reset({"leg": 0}, seed=1)):
    # the arm's joints, the leg lying beside the table, no leg in a thread.
    q_rig = [0.0, 0.28695028, 0.0, 1.41226301, 0.0, 1.44237936, 0.0]
    joints7 = [f"lwr_joint_{i}" for i in range(1, 8)]
    leg = PoseStamped()
    leg.pose.position.x, leg.pose.position.y, leg.pose.position.z = 0.95, -0.6, -0.2
    leg.pose.orientation.w = 1.0
    assembly = PointStamped()
    assembly.point.x, assembly.point.y, assembly.point.z = 0.0, -1.0, 0.0
    n, nan_at, short_at = 50, 25, 33

    def send(k):
        s = T0 + k * DT
        q, names = list(q_rig), list(joints7)
        if k == nan_at:
            q[3] = float("nan")
        if k == short_at:
            q, names = q[:6], names[:6]
        io.joints(s, q, names)
        if k % TASK_EVERY == 0:       # the sim's task/leg and task/assembly ticks
            for pub, m in ((pub_leg, leg), (pub_asm, assembly)):
                ns_to_stamp(s, m.header.stamp)
                pub.publish(m)

    _feed(io, n, send, answered=lambda: min(len(partner), len(teacher)))
    stamps = [T0 + k * DT for k in range(n)]
    assert [stamp_to_ns(m.header.stamp) for m in partner] == stamps
    assert [stamp_to_ns(m.header.stamp) for m in teacher] == stamps

    def w6(m):
        f, t = m.wrench.force, m.wrench.torque
        return np.array([f.x, f.y, f.z, t.x, t.y, t.z])

    for bad in (nan_at, short_at):
        assert np.all(w6(partner[bad]) == 0.0) and partner[bad].header.frame_id == "table", partner[bad]
        assert np.all(w6(teacher[bad]) == 0.0), teacher[bad]
        for good in (bad - 1, bad + 1):
            assert np.linalg.norm(w6(partner[good])) > 1.0, ("the person pushes on the good ticks", partner[good])
    assert sum(np.all(w6(m) == 0.0) for m in partner) == 2, "only the bad ticks are hands off"
    _wait_for_text(io, tmp_path, "partner", f"tick {T0 + nan_at * DT}: joint_states without 7 finite positions "
                                            "and velocities; hands off for such ticks")
    assert _text(tmp_path, "partner").count("without 7 finite positions") == 1, "logged once"
    graph.check_running()


def test_controller_logs_an_undecodable_wrench_and_answers_the_next_sample(world, tmp_path):
    """controller (gmra): a truncated WrenchStamped payload is logged as undecodable and not
    answered (its stamp cannot be read); the node stays up and answers every later tick with
    the policy's output, as if that sample had never come."""
    io, graph = world
    model = save_example(tmp_path / "model.npz")
    _start_controller(graph, model)
    pub_raw = io.node.create_publisher(WrenchStamped, "ft_sensor/compensated", qos.STREAM)
    io.wait_matched(graph)
    io.spin_until(lambda: pub_raw.get_subscription_count() >= 1, 30.0, "the raw publisher's match")
    n, bad_at = 60, 25
    stamps, w = example_wrenches(n)
    stamps = [int(s) for s in stamps]
    good = WrenchStamped()
    good.header.frame_id = "ft_sensor_base_aligned"
    ns_to_stamp(stamps[bad_at], good.header.stamp)
    truncated = serialize_message(good)[:-8]          # ends inside the wrench
    for k in range(bad_at):
        io.tick(stamps[k], w[k])
    io.clock(stamps[bad_at])
    pub_raw.publish(truncated)
    io.spin_until(lambda: len(io.commands) >= bad_at, what=f"answers to {bad_at} ticks")
    _wait_for_log(io, tmp_path, f"rejected ft_sensor/compensated sample stamped ? ns: undecodable input: "
                                f"geometry_msgs/msg/WrenchStamped CDR payload of {len(truncated)} bytes ends "
                                "inside wrench")
    assert "; not answered (1 rejected so far)" in _log(tmp_path)
    for k in range(bad_at + 1, n):
        io.tick(stamps[k], w[k])
    io.spin_until(lambda: len(io.commands) >= n - 1, what="the answers after the undecodable sample")
    kept = [k for k in range(n) if k != bad_at]
    assert [stamp_to_ns(c.header.stamp) for c in io.commands] == [stamps[k] for k in kept]
    policy = GMRaPolicy.from_file(model, velocity_limits=LIMITS)
    expected = np.array([policy.update(stamps[k], w[k]) for k in kept])
    np.testing.assert_allclose(np.array([c.velocity for c in io.commands]), expected, rtol=1e-12, atol=0)
    assert np.any(expected[bad_at:] != 0), "the answers after it are the policy's, not zero"
    graph.check_running()
