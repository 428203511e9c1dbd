"""The node loop: exact-stamp matching, the security check, and the order it dispatches in."""
import time

import pytest

from lfd_nodes.episode import EpisodeError, EpisodeNotice
from lfd_nodes.nodes.runtime import ExactStampSync


def test_exact_stamp_sync_answers_only_complete_ticks_in_order():
    out = []
    sync = ExactStampSync(2, lambda t, m: out.append((t, tuple(m))))
    sync.add(0, 10, "a10")
    sync.add(0, 11, "a11")
    assert out == []              # slot 1 has not delivered 10 yet: wait
    sync.add(1, 10, "b10")
    sync.add(1, 11, "b11")
    assert out == [(10, ("a10", "b10")), (11, ("a11", "b11"))]
    sync.add(0, 12, "a12")
    sync.add(1, 13, "b13")        # slot 1 skipped 12: it is lost, tick 12 is given up
    assert sync.incomplete == 1 and len(out) == 2
    sync.add(0, 9, "late")        # older than what was answered: stale, dropped
    assert sync.stale == 1


def test_exact_stamp_sync_reset_at_an_episode_start_drops_the_previous_episodes_late_samples():
    # The sim starts the next episode without a wall pause: the start notice is dispatched
    # first, and a sample of the previous episode still queued behind it must not be answered
    # (nor make the new episode's first tick look lost).
    out = []
    sync = ExactStampSync(2, lambda t, m: out.append(t))
    sync.add(0, 100, "a")
    sync.reset(start_ns=200)
    sync.add(1, 100, "late b")    # the previous episode's: dropped, never paired with "a"
    sync.add(0, 199, "late a")
    assert out == [] and sync.stale == 2
    sync.add(0, 200, "a")
    sync.add(1, 200, "b")
    assert out == [200] and sync.incomplete == 0
    sync.reset()                  # no start stamp: anything goes again
    sync.add(0, 5, "a")
    sync.add(1, 5, "b")
    assert out == [200, 5]


def test_exact_stamp_sync_start_episode_finishes_the_previous_episode_then_resets():
    # The filter in a table-assembly demonstration: the sim does not wait for it, and the start
    # notice comes while the previous episode's last ticks are still queued (s18's demo_000 lost
    # its last 68 compensated samples to the dropping reset above).
    events = []
    sync = ExactStampSync(2, lambda t, m: events.append(t))
    sync.add(0, 100, "a")
    sync.start_episode(200, lambda: events.append("reset"))
    sync.add(1, 100, "late b")     # the previous episode's: answered, with its state
    sync.add(0, 199, "late a")
    sync.add(0, 200, "a")          # the new episode's first samples, raw ahead of joints
    sync.add(1, 199, "late b")
    assert events == [100, 199]
    sync.add(1, 200, "b")
    assert events == [100, 199, "reset", 200] and sync.stale == 0 and sync.incomplete == 0
    # a lost last tick of the previous episode is given up before the reset, not after it
    sync.add(0, 300, "a")
    sync.start_episode(301, lambda: events.append("reset 2"))
    sync.add(0, 301, "a")
    sync.add(1, 301, "b")          # slot 1 never had 300: given up, then the reset, then 301
    assert events[-2:] == ["reset 2", 301] and sync.incomplete == 1
    # a start at or before what was answered (a new run from T0): reset at once
    sync.start_episode(50, lambda: events.append("new run"))
    assert events[-1] == "new run"
    sync.add(0, 50, "a")
    sync.add(1, 50, "b")
    assert events[-1] == 50 and sync.stale == 0


def test_exact_stamp_sync_optional_slot_and_lost_input():
    out = []
    every_10 = lambda slot, t: slot != 2 or t % 10 == 0  # noqa: E731
    sync = ExactStampSync(3, lambda t, m: out.append((t, m[2])), required=every_10, optional={2})
    for t in range(1, 5):
        sync.add(0, t, "a")
        sync.add(1, t, "b")
    assert [t for t, _ in out] == [1, 2, 3, 4]        # slot 2 not expected at these stamps
    sync.add(0, 10, "a")
    sync.add(1, 10, "b")
    assert out[-1][0] == 4                              # 10 waits for its slot-2 message
    sync.add(2, 10, "ball")
    assert out[-1] == (10, "ball")
    # A lost message: slot 1 of tick 11 never comes; once slot 1 delivers tick 12,
    # tick 11 is given up and 12 answered.
    sync.add(0, 11, "a")
    sync.add(0, 12, "a")
    assert out[-1][0] == 10
    sync.add(1, 12, "b")
    assert sync.incomplete == 1 and out[-1][0] == 12
    # A lost optional sample: slot 2 of tick 20 never comes, slot 2 of tick 30 does.
    for t in range(20, 31):
        sync.add(0, t, "a")
        sync.add(1, t, "b")
    assert out[-1][0] == 12                             # 20 waits for its ball
    sync.add(2, 30, "ball30")
    assert [t for t, _ in out][-11:] == list(range(20, 31))
    assert dict(out)[20] is None and dict(out)[30] == "ball30"


def test_exact_stamp_sync_a_burst_of_one_input_drops_nothing():
    out = []
    sync = ExactStampSync(2, lambda t, m: out.append(t))
    for t in range(300):          # a whole queue of one topic taken before the other
        sync.add(0, t, "raw")
    for t in range(300):
        sync.add(1, t, "js")
    assert out == list(range(300)) and sync.incomplete == 0


class _ScriptedLoop:
    """A NodeLoop stand-in for spin_reporting_stalls: each spin_once sleeps
    its timeout and then delivers the script's inputs that are due."""

    class _Stop(Exception):
        pass

    def __init__(self, script, stop_after_s):
        import time
        self.t0, self.script, self.stop_after_s = time.monotonic(), list(script), stop_after_s
        self.node = self
        self.warnings = []

    def get_logger(self):
        return self

    def warning(self, text):
        self.warnings.append(text)

    def spin_once(self, timeout_s):
        import time
        time.sleep(timeout_s)
        t = time.monotonic() - self.t0
        while self.script and self.script[0][0] <= t:
            self.script.pop(0)[1]()
        if t > self.stop_after_s:
            raise self._Stop


def test_optional_input_wait_counts_from_when_the_tick_is_pending_not_from_the_last_answer():
    """After an idle spell (node start, between episodes) the first tick's
    ball may arrive a moment after its other inputs; it must be waited for
    (the ball_in_box haptic answered tick 0 without task/ball, so a
    single-host and a split lockstep run differed)."""
    from lfd_nodes.nodes.runtime import spin_reporting_stalls

    out = []
    sync = ExactStampSync(3, lambda t, m: out.append((t, m[2])), optional={2})
    script = [(0.40, lambda: (sync.add(0, 1, "a"), sync.add(1, 1, "b"))),   # idle for 0.4 s first
              (0.50, lambda: sync.add(2, 1, "ball")),                        # 0.1 s behind
              (0.60, lambda: (sync.add(0, 2, "a"), sync.add(1, 2, "b")))]    # ball 2 is lost
    loop = _ScriptedLoop(script, stop_after_s=1.1)
    with pytest.raises(_ScriptedLoop._Stop):
        spin_reporting_stalls(loop, sync, ["a", "b", "ball"], optional={2}, optional_timeout_s=0.2)
    assert out == [(1, "ball"), (2, None)], out
    assert len(loop.warnings) == 1 and "tick 2 ns waits for input slot(s) [2]" in loop.warnings[0]


def test_episode_notice_round_trip_and_errors():
    n = EpisodeNotice(event="start", index=3, stamp_ns=5, seed=7, initial_condition={"position": 2})
    assert EpisodeNotice.from_json(n.to_json()) == n
    for bad in ("nope", "[]", '{"event": "start"}', '{"schema_version": 1, "event": "middle"}'):
        with pytest.raises(EpisodeError):
            EpisodeNotice.from_json(bad)


def test_wait_for_matched_subscribers_blocks_until_matched_or_times_out():
    # a real rclpy publisher in a domain of its own; two subscriptions appear from another thread
    import threading

    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String

    from graph_util import fresh_domain_id
    from lfd_nodes.nodes.runtime import wait_for_matched_subscribers

    class Log:
        def __init__(self):
            self.lines = []

        def warning(self, text):
            self.lines.append(text)

    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx, domain_id=fresh_domain_id())
    node = Node("matched_wait_test", context=ctx)
    try:
        pub = node.create_publisher(String, "/ft_sensor/compensated", 10)
        log = Log()
        assert wait_for_matched_subscribers(pub, 0, log, timeout_s=0.0)      # nothing wanted
        assert not wait_for_matched_subscribers(pub, 1, log, timeout_s=0.05)
        assert "0 matched subscriber(s)" in log.lines[-1] and "1 wanted" in log.lines[-1]
        subs = []
        later = threading.Timer(0.3, lambda: subs.extend(
            node.create_subscription(String, "/ft_sensor/compensated", lambda m: None, 10) for _ in range(2)))
        later.start()
        n_lines = len(log.lines)
        assert wait_for_matched_subscribers(pub, 2, log, timeout_s=20.0)
        assert pub.get_subscription_count() == 2 and len(log.lines) == n_lines   # waited, no warning
        later.join()
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def test_matched_waits_parses_the_nodes_wait_for_topics_and_names_what_is_wrong():
    from lfd_nodes.nodes.runtime import matched_waits

    cmd, pose = object(), object()
    pubs = {"robot/joint_command": cmd, "haptic/device_pose": pose}
    assert matched_waits("{}", pubs) == [] and matched_waits("", pubs) == []
    assert matched_waits('{"robot/joint_command": 2, "haptic/device_pose": 1}', pubs) == [(cmd, 2), (pose, 1)]
    for bad, words in [('{"task/ball": 1}', "does not publish"), ('{"robot/joint_command": -1}', ">= 0"),
                       ('{"robot/joint_command": 1.5}', "integer"), ('{"robot/joint_command": true}', "integer"),
                       ("[1]", "JSON object"), ("{nope", "not JSON")]:
        with pytest.raises(ValueError, match=words):
            matched_waits(bad, pubs)


def test_answer_waits_count_every_reader_of_each_teacher_output():
    import json

    from lfd_nodes.jobs.record import answer_waits
    from lfd_nodes.launch import load_config

    def waits(rig, recorded=None):
        cfg = load_config(rig)
        w = answer_waits(rig, recorded if recorded is not None else cfg["recorder"]["topics"], cfg)
        return {k: (json.loads(v["wait_for_topics"]) if "wait_for_topics" in v else v) for k, v in w.items()}

    # arm: the sim and the recorder take the commands; the recorder alone the device pose
    w = waits("arm")
    assert w["haptic"] == {"robot/joint_command": 2, "haptic/device_pose": 1}
    assert w["ft_filter"] == {"wait_for_subscribers": 0}          # compensated is not recorded there
    # ball_in_box: the rendered feedback is recorded too; the filter feeds the person and the recorder
    w = waits("ball_in_box")
    assert w["haptic"] == {"robot/joint_command": 2, "haptic/device_pose": 1, "haptic/feedback": 1}
    assert w["ft_filter"] == {"wait_for_subscribers": 2}
    # table_assembly: both people's wrenches go to the sim and the recorder; nobody feels the sensor
    w = waits("table_assembly")
    assert w["partner"] == {"partner/wrench": 2, "teacher/wrench": 2}
    assert w["ft_filter"] == {"wait_for_subscribers": 1}
    # a trial that records only the commands
    assert waits("ball_in_box", ["robot/joint_command"])["haptic"] == {"robot/joint_command": 2}


def test_a_notice_arriving_while_data_is_taken_runs_before_that_data():
    """The wait returns for data alone; while that queue is taken, a start notice arrives and
    after it (the sim waits for the notice's acknowledgement) the episode's first sample. The
    notice must run before both samples: on the old loop the first sample of the episode ran
    first (CI, session 19: the filter's reset then dropped a half-paired first tick)."""
    import os

    import rclpy
    from rclpy.duration import Duration
    from rclpy.node import Node
    from std_msgs.msg import String

    from graph_util import fresh_domain_id
    from lfd_nodes.episode import EPISODE_TOPIC
    from lfd_nodes.nodes import qos
    from lfd_nodes.nodes.runtime import NodeLoop

    os.environ["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    try:
        sender = Node("sender", context=context)
        receiver = Node("receiver", context=context)
        pub_episode = sender.create_publisher(String, EPISODE_TOPIC, qos.EVENTS)
        pub_data = sender.create_publisher(String, "data", qos.STREAM)
        loop = NodeLoop(receiver, reads_clock=False)
        order = []
        loop.follow_episodes(lambda notice: order.append(f"start {notice.index}"))
        loop.subscribe(String, "data", qos.STREAM, lambda m: order.append(m.data))
        deadline = time.monotonic() + 10.0
        while (pub_episode.get_subscription_count() < 1 or pub_data.get_subscription_count() < 1) \
                and time.monotonic() < deadline:
            time.sleep(0.01)
        assert pub_data.get_subscription_count() == 1, "the receiver never matched on data"
        assert pub_episode.get_subscription_count() == 1, "the receiver never matched on episode"

        def send(pub, text):
            pub.publish(String(data=text))
            assert pub.wait_for_all_acked(Duration(seconds=5.0))

        send(pub_data, "last sample of episode 0")
        notice = EpisodeNotice(event="start", index=1, rig="arm", seed=1, stamp_ns=5)
        build = loop._build_wait_set

        class ArrivingAfterTheWait:
            def __init__(self, ws):
                self.ws = ws

            def wait(self, timeout_ns):
                self.ws.wait(timeout_ns)
                send(pub_episode, notice.to_json())     # what the sim does at a boundary:
                send(pub_data, "first sample of episode 1")   # the notice, its ack, then data

            def __getattr__(self, name):
                return getattr(self.ws, name)

        loop._build_wait_set = lambda subs, guards: ArrivingAfterTheWait(build(subs, guards))
        handled = loop.spin_once(5.0)
        assert order == ["start 1", "last sample of episode 0", "first sample of episode 1"], order
        assert handled == 3
    finally:
        loop.destroy()
        rclpy.try_shutdown(context=context)
