"""The node loop every lfd_nodes node uses (DESIGN.md §7).

Why not ``rclpy.spin``: an executor's ``spin_once`` costs ~235 µs of Python
machinery per wake-up, which caps a 4-process graph near 550 Hz on 2 cores.
:class:`NodeLoop` keeps one reusable wait set and does what the executor does
for each ready entity — take the message and call the subscription's
callback; take the request, call the service callback, send the response —
with none of the task/coroutine overhead (~1.5 µs per wait, ~3 µs per empty
take). It serves every entity of the node, so rclpy's own parameter
services and the sim-time ``/clock`` subscription keep working.

It also provides

- sim-time timers (:meth:`NodeLoop.create_sim_timer`), fired from the
  node's ROS clock, which follows ``/clock`` when ``use_sim_time`` is set;
- per-subscription counters of messages and callback time
  (:meth:`NodeLoop.stats`), so per-message work stays visible;
- priorities: control topics (priority 0: the episode protocol) are
  dispatched before every data message taken in the same wake, so a reset
  announced before tick k is applied before tick k is answered (see
  :meth:`NodeLoop._dispatch`);
- :func:`run_node`, the Jazzy ``main()`` pattern (STYLE.md) in one place;
- :class:`ExactStampSync`, the lockstep rule "answer a tick only when all
  inputs with that stamp are in" (DESIGN.md §3).
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerGuardCondition
from rclpy.subscription import Subscription

from lfd_nodes.launch import LaunchError, check_security_env


# s between two polls of the node's services (a request waits at most this long). A poll over the
# seven parameter services costs ~100 µs here (measured 2026-12-20: 99-113 µs), so 0.02 s cost each
# node ~0.5 % of a core; 0.1 s costs 0.1 %, and 100 ms is nothing to a person or script calling
# ~/start, ~/stop or ~/learn.
SERVICE_POLL_S = 0.1


@dataclass
class _SubStats:
    topic: str
    messages: int = 0
    busy_s: float = 0.0


@dataclass
class _SimTimer:
    period_ns: int
    callback: object
    next_ns: int | None = None


class _SigintGuard(SignalHandlerGuardCondition):
    """rclpy's SIGINT guard condition, quiet when a signal shut the context
    down during its construction (rclpy's ``__del__`` then raised
    AttributeError on the half-built object, printing a traceback)."""

    def __del__(self):
        try:
            super().__del__()
        except AttributeError:
            pass


class NodeLoop:
    """Wait on every entity of ``node`` and dispatch without an executor.

    Parameters
    ----------
    node : rclpy.node.Node
        The node whose subscriptions, services and guard conditions are served.
    reads_clock : bool, default True
        False for a node that reads no clock: every output carries the stamp of
        the input it answers (DESIGN.md §3) and nothing calls
        ``node.get_clock()``. rclpy's time source then stops following
        ``/clock`` (``use_sim_time`` stays declared as the launcher set it):
        in lockstep ``/clock`` comes every tick, and each sample delivered costs
        the process a wake of Fast DDS's receive thread for nothing — one of
        the ~5-7 voluntary switches a tick of the filter and of the recorder
        (``bench/bench_graph_trial.py``; README "Benchmarks"). The node's clock
        is then the system clock, and a sim-time timer is refused.
    """

    def __init__(self, node, *, reads_clock: bool = True):
        self.node = node
        # the current episode's start stamp (follow_episodes): a sample stamped before it is a
        # late one of the previous episode, which a node drops
        self.episode_start_ns = 0
        self.reads_clock = bool(reads_clock)
        if not self.reads_clock:
            time_source = getattr(node, "_time_source", None)
            if time_source is not None and time_source.ros_time_is_active:
                time_source.ros_time_is_active = False   # destroys the /clock subscription
        self._context = node.context
        self._sigint_gc = _SigintGuard(self._context)
        self._wake_gc = node.create_guard_condition(lambda: None)
        self._priority: dict[int, int] = {}
        self._control = []             # priority-0 subscriptions (NodeLoop._dispatch)
        self._stats: dict[int, _SubStats] = {}
        self._timers: list[_SimTimer] = []
        self._wait_set = None
        self._counts = None
        self._service_ws = None
        self._service_count = 0
        self._has_services = True
        self._next_service_poll = 0.0
        self._lazy: set[int] = set()   # subscriptions that never wake a wait
        self._subs_seen = None         # (subscriptions tuple, waking, lazy) cache

    # -- entities -------------------------------------------------------------------
    def subscribe(self, msg_type, topic, qos, callback, *, raw=False, priority=10, wake=True):
        """Create a subscription served by this loop; lower ``priority`` runs first.

        ``wake=False``: the subscription is not in the wait set, so its
        messages never wake :meth:`spin_once`; they are taken (first) whenever
        the loop wakes for anything else, polls, or times out (at most
        ``SERVICE_POLL_S`` apart). For inputs that only need to be current
        when something else happens (the sim's view of the recorders'
        progress): each message that wakes a process costs two thread
        switches (Fast DDS's receive thread, then the waiting thread).
        """
        sub = self.node.create_subscription(msg_type, topic, callback, qos, raw=raw)
        self._priority[sub.handle.pointer] = priority
        if priority == 0:
            self._control.append(sub)
        self._stats[sub.handle.pointer] = _SubStats(topic=sub.topic_name)
        if not wake:
            self._lazy.add(sub.handle.pointer)
        return sub

    def follow_episodes(self, on_start, on_end=None):
        """Subscribe to the episode protocol (:mod:`lfd_nodes.episode`):
        ``on_start(notice)`` / ``on_end(notice)`` get parsed notices, before any
        data message taken in the same wake (:meth:`_dispatch`); a bad notice is
        logged and ignored."""
        from std_msgs.msg import String

        from lfd_nodes.episode import EPISODE_TOPIC, EpisodeError, EpisodeNotice
        from lfd_nodes.nodes import qos

        def callback(msg):
            try:
                notice = EpisodeNotice.from_json(msg.data)
            except EpisodeError as e:
                self.node.get_logger().error(f"ignoring bad episode notice: {e}")
                return
            if notice.event == "start":
                self.episode_start_ns = notice.stamp_ns
            handler = on_start if notice.event == "start" else on_end
            if handler is not None:
                handler(notice)

        return self.subscribe(String, EPISODE_TOPIC, qos.EVENTS, callback, priority=0)

    def create_sim_timer(self, period_s: float, callback):
        """Call ``callback(now_ns)`` every ``period_s`` of the node's ROS clock
        (sim time when ``use_sim_time`` is true). The first call is one period
        after the clock first reads non-zero."""
        if not self.reads_clock:
            raise RuntimeError(f"node {self.node.get_name()!r}: a sim-time timer needs the clock "
                               "(NodeLoop(reads_clock=False) stopped following /clock)")
        timer = _SimTimer(period_ns=int(round(period_s * 1e9)), callback=callback)
        self._timers.append(timer)
        return timer

    def wake(self):
        """Make a blocked :meth:`spin_once` return (thread-safe)."""
        self._wake_gc.trigger()

    def stats(self) -> dict:
        """``{topic: (messages, mean callback µs)}`` since start."""
        out = {}
        for s in self._stats.values():
            mean_us = 1e6 * s.busy_s / s.messages if s.messages else 0.0
            out[s.topic] = (s.messages, mean_us)
        return out

    def ok(self) -> bool:
        return self._context.ok()

    # -- waiting and dispatching ----------------------------------------------------
    def _split_subscriptions(self):
        """``(waking, lazy)`` subscriptions, lazy ones sorted by priority.

        rclpy's time source ``/clock`` subscription (``use_sim_time``) is lazy
        while the node has no sim-time timer: such a node reads sim time only
        from the stamps it answers (and for log lines), so the clock need only
        be current when the node wakes for data. Each tick then wakes it once
        instead of twice. A node with a sim-time timer (the controller's
        watchdog) is woken by ``/clock`` as before."""
        subs = tuple(self.node.subscriptions)
        if self._subs_seen is not None and self._subs_seen[0] == subs \
                and self._subs_seen[3] == bool(self._timers):
            return self._subs_seen[1], self._subs_seen[2]
        lazy_ptrs = set(self._lazy)
        clock_sub = getattr(getattr(self.node, "_time_source", None), "_clock_sub", None)
        if clock_sub is not None and not self._timers:
            lazy_ptrs.add(clock_sub.handle.pointer)
        waking = [s for s in subs if s.handle.pointer not in lazy_ptrs]
        lazy = sorted((s for s in subs if s.handle.pointer in lazy_ptrs),
                      key=lambda s: self._priority.get(s.handle.pointer, -1))
        self._subs_seen = (subs, waking, lazy, bool(self._timers))
        return waking, lazy

    def _build_wait_set(self, subs, guards):
        counts = (len(subs), len(guards))
        if self._wait_set is None or counts != self._counts:
            self._wait_set = _rclpy.WaitSet(counts[0], counts[1], 0, 0, 0, 0, self._context.handle)
            self._counts = counts
        ws = self._wait_set
        ws.clear_entities()
        for s in subs:
            ws.add_subscription(s.handle)
        for g in guards:
            ws.add_guard_condition(g.handle)
        return ws

    def _poll_services(self) -> int:
        """Serve ready service requests. Services live in a wait set of their
        own, polled at most every SERVICE_POLL_S: with rmw_fastrtps a wait
        over the node's seven parameter services costs ~100 µs (measured),
        against ~1.5 µs for a wait over subscriptions alone."""
        services = list(self.node.services)
        if not services:
            return 0
        if self._service_ws is None or len(services) != self._service_count:
            self._service_ws = _rclpy.WaitSet(0, 0, 0, 0, len(services), 0, self._context.handle)
            self._service_count = len(services)
        ws = self._service_ws
        ws.clear_entities()
        for srv in services:
            ws.add_service(srv.handle)
        ws.wait(0)
        ready = set(ws.get_ready_entities("service"))
        return sum(self._serve(srv) for srv in services if srv.handle.pointer in ready)

    def spin_once(self, timeout_s: float | None = 0.1) -> int:
        """Wait up to ``timeout_s`` (None: forever) and handle whatever is ready.

        Returns the number of messages and requests handled. Raises
        :class:`rclpy.executors.ExternalShutdownException` once the context is
        shut down (SIGINT/SIGTERM), like an executor does. Service requests
        are answered within ``SERVICE_POLL_S`` plus one call.
        """
        if not self._context.ok():
            raise ExternalShutdownException()
        subs, lazy = self._split_subscriptions()
        ws = self._build_wait_set(subs, [self._sigint_gc, self._wake_gc])
        cap = SERVICE_POLL_S if self._timers or self._has_services or lazy else None
        if timeout_s is None:
            timeout_s = cap if cap is not None else -1e-9
        elif cap is not None:
            timeout_s = min(timeout_s, cap)
        ws.wait(int(timeout_s * 1e9) if timeout_s >= 0 else -1)
        if not self._context.ok():
            raise ExternalShutdownException()
        ready_subs = set(ws.get_ready_entities("subscription"))
        order = list(lazy)
        if ready_subs:
            ready = [s for s in subs if s.handle.pointer in ready_subs]
            ready.sort(key=lambda s: self._priority.get(s.handle.pointer, 10))
            order += ready
        handled = self._dispatch(order)
        now = time.monotonic()
        if now >= self._next_service_poll:
            self._next_service_poll = now + SERVICE_POLL_S
            handled += self._poll_services()
            self._has_services = self._service_count > 0
        if self._timers:
            self._fire_timers()
        return handled

    def poll(self) -> int:
        """Take what is already queued on every subscription, without waiting.

        A wait with a zero timeout that finds nothing ready costs ~100 µs with
        rmw_fastrtps (measured), an empty take ~3 µs: a loop that only needs
        to pick up what has arrived (the sim between ticks) polls instead.
        Services and sim-time timers are served as in :meth:`spin_once`.
        """
        if not self._context.ok():
            raise ExternalShutdownException()
        subs = sorted(self.node.subscriptions, key=lambda s: self._priority.get(s.handle.pointer, 10))
        handled = self._dispatch(subs)
        now = time.monotonic()
        if now >= self._next_service_poll:
            self._next_service_poll = now + SERVICE_POLL_S
            handled += self._poll_services()
        if self._timers:
            self._fire_timers()
        return handled

    def _dispatch(self, subs) -> int:
        """Take every queued message of ``subs`` (in that order), then run the callbacks.

        Control subscriptions (priority 0: the episode protocol) run as they are taken. Data
        messages are taken first, then every control subscription of the node is drained
        once more, then the data callbacks run in the order taken. Why: the wait may have
        returned for data alone, and a notice with the first samples after it may arrive
        while those queues are being taken (a take empties a queue, newer samples too). The
        sim publishes nothing after a notice until every reader has acknowledged it
        (``sim._announce``), so any sample taken here that the notice precedes was published
        after the notice was in this node's reader: the second drain finds it. Without it,
        a node lagging behind the sim took an episode's first sample before its start notice
        (CI, session 19: the filter's reset then dropped a half-paired first tick, and the
        episode's compensated stream lost it and began from another filter state).
        """
        handled = 0
        batch = []
        for sub in subs:
            if self._priority.get(sub.handle.pointer, 10) == 0:
                handled += self._run(sub, self._take_all(sub))
            else:
                taken = self._take_all(sub)
                if taken:
                    batch.append((sub, taken))
        if batch:
            for sub in self._control:
                handled += self._run(sub, self._take_all(sub))
            for sub, taken in batch:
                handled += self._run(sub, taken)
        return handled

    def _take_all(self, sub) -> list:
        take = sub.handle.take_message
        trace = _TRACE
        out = []
        while (taken := take(sub.msg_type, sub.raw)) is not None:
            if trace is not None:
                trace.append((time.time_ns(), sub.topic_name, taken[1].get("source_timestamp", 0)))
            out.append(taken)
        return out

    def _run(self, sub, taken) -> int:
        """Run ``sub``'s callback on each taken ``(message, info)``, counting its time."""
        if not taken:
            return 0
        stats = self._stats.get(sub.handle.pointer)
        callback = sub.callback
        with_info = sub._callback_type is Subscription.CallbackType.WithMessageInfo
        for msg, info in taken:
            t0 = time.perf_counter()
            if with_info:
                callback(msg, info)
            else:
                callback(msg)
            if stats is not None:
                stats.messages += 1
                stats.busy_s += time.perf_counter() - t0
        return len(taken)

    @staticmethod
    def _serve(srv) -> int:
        taken = srv.handle.service_take_request(srv.srv_type.Request)
        if taken is None:
            return 0
        request, header = taken
        if header is None:
            return 0
        response = srv.callback(request, srv.srv_type.Response())
        srv.send_response(response, header)
        return 1

    def _fire_timers(self):
        now = self.node.get_clock().now().nanoseconds
        if now <= 0:
            return
        for t in self._timers:
            if t.next_ns is None:
                t.next_ns = now + t.period_ns
            elif now >= t.next_ns:
                # Catch up without firing a burst after a pause of the clock.
                t.next_ns = max(t.next_ns + t.period_ns, now - t.period_ns)
                t.callback(now)

    def spin(self, until=None):
        """Spin until shutdown, or until ``until()`` returns True."""
        while until is None or not until():
            self.spin_once(0.1)

    def destroy(self):
        """Release the wait sets before the node's entities are destroyed (a
        wait set still holding a destroyed service or subscription handle
        crashed the process at exit)."""
        for ws in (self._wait_set, self._service_ws):
            if ws is not None:
                ws.clear_entities()
                ws.destroy_when_not_in_use()
        self._wait_set = self._service_ws = None
        self._sigint_gc.destroy()


class ExactStampSync:
    """Lockstep input matching: call ``handler(stamp_ns, msgs)`` once every
    required slot holds a message with the same stamp (DESIGN.md §3).

    Never "latest received": a tick is answered only from inputs carrying its
    own stamp, and ticks are answered in stamp order. ``required(slot,
    stamp_ns)`` says whether a slot is expected at a stamp (default: always),
    for inputs published at a lower rate. Slots in ``optional`` may be
    answered without (None) once their message is known lost.

    Each input topic arrives in stamp order (one reliable publisher per
    topic), so once a slot has delivered a stamp newer than a pending tick,
    that tick's message on the slot is lost: the tick is given up (counted in
    :attr:`incomplete`) if a required slot lost it, or answered without an
    optional one. Taking a burst of one topic before another therefore never
    drops anything. At most ``max_pending`` ticks are held.
    """

    def __init__(self, n_inputs: int, handler, *, required=None, optional=(),
                 max_pending: int = 2000):
        self.n_inputs = n_inputs
        self.handler = handler
        self.required = required
        self.optional = frozenset(optional)
        self.max_pending = max_pending
        self._pending: dict[int, list] = {}
        self._newest = [-1] * n_inputs
        self._last_done = -1
        self._boundary = None   # (start_ns, on_start) of start_episode, until its first tick
        self.incomplete = 0
        self.stale = 0

    def _needed(self, slot: int, stamp_ns: int) -> bool:
        return self.required is None or self.required(slot, stamp_ns)

    def raw_input(self, slot: int, read, on_undecodable):
        """A ``raw=True`` subscription callback feeding ``slot``: ``read(cdr)``
        (:mod:`lfd_nodes.bag.cdr_fast`) decodes the payload to ``(stamp_ns, ...)``,
        which is added under its stamp; a payload that does not decode goes to
        ``on_undecodable(error)`` (log it) and is not added, so its tick is
        answered only once the slot is known to have lost it (see the class)."""
        from lfd_nodes.bag.errors import CdrDecodeError

        def callback(cdr: bytes):
            try:
                decoded = read(cdr)
            except CdrDecodeError as e:
                on_undecodable(e)
                return
            self.add(slot, decoded[0], decoded)
        return callback

    def add(self, slot: int, stamp_ns: int, msg) -> None:
        if stamp_ns <= self._last_done:
            self.stale += 1
            return
        if stamp_ns > self._newest[slot]:
            self._newest[slot] = stamp_ns
        entry = self._pending.get(stamp_ns)
        if entry is None:
            entry = self._pending[stamp_ns] = [None] * self.n_inputs
        entry[slot] = msg
        self._drain()

    def _drain(self) -> None:
        while self._pending:
            oldest = min(self._pending)
            entry = self._pending[oldest]
            missing = [i for i, m in enumerate(entry) if m is None]
            lost = [i for i in missing if self._newest[i] > oldest]
            waiting_required = [i for i in missing if i not in lost and self._needed(i, oldest)]
            if waiting_required and len(self._pending) <= self.max_pending:
                return
            del self._pending[oldest]
            self._last_done = oldest
            self._cross_boundary(oldest)
            if waiting_required or any(self._needed(i, oldest) and i not in self.optional
                                       for i in lost):
                self.incomplete += 1   # a required input of this tick is lost
                continue
            self.handler(oldest, entry)

    def _cross_boundary(self, stamp_ns: int) -> None:
        if self._boundary is not None and stamp_ns >= self._boundary[0]:
            on_start = self._boundary[1]
            self._boundary = None
            on_start()

    def start_episode(self, start_ns: int, on_start) -> None:
        """An episode starts at ``start_ns``: ``on_start()`` (the node's state reset) runs just
        before the first tick stamped at or after it is answered or given up; the previous
        episode's ticks still pending or arriving late are answered first, with its state.

        For a node the sim does not wait for (the filter in a table-assembly demonstration:
        nobody in the loop feels the compensated wrench), which may still be finishing the
        previous episode when the notice comes: :meth:`reset` drops that episode's late
        ticks (measured: ``data/table_assembly/s18/demo_000.mcap`` lost its last 68
        compensated samples). Sim time only moves on across episodes; a start at or before a
        tick already answered (a new run) resets at once, as :meth:`reset` does."""
        start_ns = int(start_ns)
        if start_ns <= self._last_done:
            self.reset(start_ns)
            on_start()
            return
        self._boundary = (start_ns, on_start)

    def reset(self, start_ns: int | None = None) -> None:
        """Forget every pending tick. With ``start_ns`` (an episode's start stamp) a sample
        stamped before it is dropped as :attr:`stale` from now on: a late sample of the
        previous episode taken after the start notice (the notice runs before the data
        taken in the same wake: NodeLoop._dispatch) must not enter the new episode's state."""
        self._pending.clear()
        self._newest = [-1] * self.n_inputs
        self._boundary = None
        self._last_done = -1 if start_ns is None else int(start_ns) - 1

    def answer_oldest_without(self, slots) -> bool:
        """Answer the oldest pending tick with None in ``slots`` if only those
        are missing: a lost lower-rate input must not stall a lockstep node
        until that input's next sample (with d ticks in flight, the graph
        waits for this answer before it publishes more)."""
        if not self._pending:
            return False
        oldest = min(self._pending)
        entry = self._pending[oldest]
        if any(m is None and i not in slots for i, m in enumerate(entry)):
            return False
        del self._pending[oldest]
        self._last_done = oldest
        self._cross_boundary(oldest)
        self.incomplete += 1
        self.handler(oldest, entry)
        self._drain()
        return True

    def waiting_for(self) -> str | None:
        """Which slots the oldest pending tick still lacks (None: nothing pending)."""
        if not self._pending:
            return None
        oldest = min(self._pending)
        entry = self._pending[oldest]
        missing = [i for i, m in enumerate(entry) if m is None
                   and (self.required is None or self.required(i, oldest))]
        return (f"tick {oldest} ns waits for input slot(s) {missing}; "
                f"{len(self._pending)} tick(s) pending, last answered {self._last_done} ns")


def spin_reporting_stalls(loop: NodeLoop, sync: ExactStampSync, names, period_s: float = 2.0,
                          optional=(), optional_timeout_s: float = 0.2):
    """Spin forever; when no tick has been answered for ``period_s`` of wall
    time while inputs are pending, log which input the oldest tick lacks.
    A tick that lacks only ``optional`` slots for ``optional_timeout_s`` is
    answered without them (logged).

    Both waits count from when the oldest pending tick was first seen
    waiting, not from the last answer: after an idle spell (before the first
    tick, between episodes) a tick whose optional input is simply a moment
    behind its other inputs must still get the full ``optional_timeout_s``,
    or a lockstep run would answer it without that input depending on the
    machine's timing."""
    def progress():
        return sync._last_done, (min(sync._pending) if sync._pending else None)

    last, last_change = progress(), time.monotonic()
    while True:
        loop.spin_once(0.05 if optional else 0.2)
        now = progress()
        if now != last or now[1] is None:
            last, last_change = now, time.monotonic()
        elif optional and time.monotonic() - last_change > optional_timeout_s:
            why = sync.waiting_for()
            if sync.answer_oldest_without(optional):
                loop.node.get_logger().warning(f"answered without a lost input: {why}")
                last, last_change = progress(), time.monotonic()
                continue
        if time.monotonic() - last_change > period_s:
            why = sync.waiting_for()
            if why:
                named = why
                for i, n in enumerate(names):
                    named = named.replace(f"[{i}]", f"[{i}] ({n})")
                loop.node.get_logger().warning(f"stalled: {named}")
            last_change = time.monotonic()


def wait_for_matched_subscribers(publisher, want: int, logger, timeout_s: float = 60.0) -> bool:
    """Block until ``publisher`` has matched ``want`` subscriptions (``want <= 0``: at once).

    A node whose outputs the lockstep sim or a recorder must not miss calls
    this before it starts answering: DDS discovery is pairwise, so a
    subscription the ROS graph already lists may not be matched by this
    writer yet, and a volatile writer drops what it publishes before the
    match — under load a trial lost its first three filtered wrenches this
    way and the sim waited 30 s for each of their commands. Inputs are not
    lost meanwhile: they wait in the readers' history (``qos.STREAM``).
    Returns False (logged) when ``timeout_s`` of wall time passed first.
    """
    deadline = time.monotonic() + timeout_s
    while publisher.get_subscription_count() < want:
        if time.monotonic() > deadline:
            logger.warning(f"{publisher.topic_name} has {publisher.get_subscription_count()} matched "
                           f"subscriber(s) after {timeout_s:g} s, {want} wanted; answering anyway")
            return False
        time.sleep(0.005)
    return True


WAIT_FOR_TOPICS_HELP = ("JSON {topic: n} over our outputs: before answering any tick, wait until each has n "
                        "matched subscriptions (the sim and the recorder), so none of its first messages is lost")


def matched_waits(value: str, publishers: dict) -> list:
    """``[(publisher, n)]`` from a node's ``wait_for_topics`` parameter, a JSON object
    ``{topic: n}`` over the node's own ``publishers`` (``{topic: publisher}``), for
    :func:`wait_for_matched_subscribers`; ValueError naming what is wrong."""
    import json

    try:
        wanted = json.loads(value or "{}")
    except ValueError as e:
        raise ValueError(f"wait_for_topics is not JSON ({e}): {value!r}") from None
    if not isinstance(wanted, dict):
        raise ValueError(f"wait_for_topics must be a JSON object {{topic: n}}, got {value!r}")
    waits = []
    for topic, n in wanted.items():
        if topic not in publishers:
            raise ValueError(f"wait_for_topics names {topic!r}, which this node does not publish "
                             f"(it publishes {sorted(publishers)})")
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise ValueError(f"wait_for_topics[{topic!r}] must be an integer >= 0, got {n!r}")
        waits.append((publishers[topic], n))
    return waits


def hold_until_matched(waits, logger) -> None:
    """:func:`wait_for_matched_subscribers` for each ``(publisher, n)`` of :func:`matched_waits`."""
    for publisher, n in waits:
        wait_for_matched_subscribers(publisher, n, logger)


FASTDDS_PROFILE = os.path.join(os.path.dirname(__file__), "fastdds_profile.xml")


def use_lfd_fastdds_profile(env=os.environ) -> None:
    """Point Fast DDS at our writer profile unless the user chose their own
    (see ``fastdds_profile.xml`` for why); must run before ``rclpy.init``."""
    env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", FASTDDS_PROFILE)


SHUTDOWN_GRACE_S = 8.0  # s a node may take to finish after SIGINT/SIGTERM (launch: 10 s, then SIGTERM)


def _watch_shutdown(context, grace_s: float = SHUTDOWN_GRACE_S) -> None:
    """Bound the exit once the context is shut down (SIGINT/SIGTERM).

    A daemon thread waits for the shutdown, then arms :mod:`faulthandler`'s
    C watchdog: if the process is still alive ``grace_s`` later, it prints
    every thread's Python stack to stderr (the node's log) and exits with
    code 1. A node that hangs in its shutdown therefore leaves a log saying
    where, instead of ignoring SIGINT and SIGTERM until a SIGKILL (exit -9,
    empty log: seen once for ``haptic`` in a suite run; the watchdog works
    even when the main thread is stuck inside a C call)."""
    import faulthandler
    import threading

    def watch():
        while context.ok():
            time.sleep(0.2)
        faulthandler.dump_traceback_later(grace_s, exit=True)

    threading.Thread(target=watch, name="lfd-shutdown-watchdog", daemon=True).start()


def run_node(node_factory, args=None) -> None:
    """The Jazzy ``main()`` pattern (STYLE.md) for a node that owns a
    :class:`NodeLoop` as ``node.loop`` and may define ``close()``.

    ``close()`` runs before the node is destroyed on every exit path (SIGINT,
    SIGTERM, an exception), so a recorder finishes its bag. A node started by
    hand refuses, like a launch, any request for DDS security (exit 2).

    Signals, at any moment (``test/test_node_signals.py``):

    - while importing, a SIGINT ends the process at once (exit 0,
      :mod:`lfd_nodes.nodes`); one during ``rclpy.init`` is recorded and the
      node stops right after it (exit 0); SIGTERM has its default action
      until rclpy's handler is installed (exit -15);
    - during the node's construction, rclpy shuts the context down and the
      next rcl call fails (RCLError): that is a requested stop, exit 0, not a
      crash with a traceback;
    - once the stop has begun, a second SIGINT cannot abort ``close()``
      halfway (a recorder would leave its bag unfinished), and SIGTERM gets
      its default action back: rclpy's handler only shuts down a context that
      is already shut down, so a launcher's SIGTERM after a hung cleanup was
      ignored; now it ends the process. :func:`_watch_shutdown` bounds the
      exit and logs the stacks of a hang.
    """
    import signal

    try:
        check_security_env(os.environ)
    except LaunchError as e:
        print(f"{os.path.basename(sys.argv[0])}: {e}", file=sys.stderr)
        sys.exit(2)
    use_lfd_fastdds_profile()
    from lfd_nodes.nodes import EARLY_SIGNALS, STARTED

    STARTED[0] = True  # from here a SIGINT is recorded, then handled by rclpy
    rclpy.init(args=args)
    context = rclpy.get_default_context()
    _watch_shutdown(context)
    node = None
    profiler = _start_profile()
    try:
        if EARLY_SIGNALS:
            return  # SIGINT while importing: stop before starting (finally cleans up)
        node = node_factory()
        node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if context.ok():
            raise
        # Stopped while starting or running: an rcl call failed because the
        # signal handler shut the context down. A requested stop, not a crash.
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.loop.destroy()
            node.destroy_node()
        rclpy.try_shutdown()
        _stop_profile(profiler, node_factory)


PROFILE_ENV = "LFD_PROFILE_DIR"
TRACE_ENV = "LFD_TRACE_DIR"
# With $LFD_TRACE_DIR set, every take is logged as (wall ns at take, topic,
# publisher's source timestamp ns): publish-to-take latency per hop.
_TRACE: list | None = [] if os.environ.get(TRACE_ENV) else None


def _start_profile():
    """cProfile the whole node when ``$LFD_PROFILE_DIR`` is set (there is no
    py-spy here): the stats go to ``<dir>/<node class>.<pid>.prof`` at exit.
    Show them with ``python -m pstats <file>`` (``sort tottime``, ``stats 30``)."""
    if not os.environ.get(PROFILE_ENV):
        return None
    import cProfile

    # LFD_PROFILE_CLOCK=cpu: this thread's CPU time (what the work costs)
    # instead of wall time (which counts waits and preemption by other processes).
    timer = time.thread_time if os.environ.get("LFD_PROFILE_CLOCK") == "cpu" else time.perf_counter
    profiler = cProfile.Profile(timer)
    profiler.enable()
    return profiler


def _stop_profile(profiler, node_factory):
    name = getattr(node_factory, "__name__", "node")
    if _TRACE is not None:
        folder = os.environ[TRACE_ENV]
        os.makedirs(folder, exist_ok=True)
        with open(os.path.join(folder, f"{name}.{os.getpid()}.trace"), "w") as f:
            f.writelines(f"{t} {topic} {src}\n" for t, topic, src in _TRACE)
    if profiler is None:
        return
    profiler.disable()
    folder = os.environ[PROFILE_ENV]
    os.makedirs(folder, exist_ok=True)
    profiler.dump_stats(os.path.join(folder, f"{name}.{os.getpid()}.prof"))


def stamp_to_ns(stamp) -> int:
    """builtin_interfaces/Time → integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_stamp(ns: int, stamp) -> None:
    """Write integer nanoseconds into a builtin_interfaces/Time in place."""
    stamp.sec = ns // 1_000_000_000
    stamp.nanosec = ns % 1_000_000_000
