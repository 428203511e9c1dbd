"""Helpers for topic-level graph tests: one ROS_DOMAIN_ID per test, real
processes started through lfd_nodes.launch.Graph and always stopped."""
import itertools
import os

_counter = itertools.count()


def fresh_domain_id() -> int:
    """A domain id no other test of this run uses (1..101: above 101 Fast DDS's
    ports meet Linux's ephemeral range), spread by pid so two test runs on one
    machine are unlikely to collide. ``LFD_TEST_AVOID_DOMAINS`` (e.g. ``61,62,63``)
    names domains a job on this machine is using: the tests never take them."""
    avoid = _avoided()
    while True:
        d = 1 + (os.getpid() * 7 + next(_counter)) % 101
        if d not in avoid:
            return d


def _avoided() -> set:
    return {int(x) for x in os.environ.get("LFD_TEST_AVOID_DOMAINS", "").split(",") if x.strip()}


def fresh_domain_pair() -> tuple:
    """Two adjacent domain ids (x, x + 1), both fresh (:func:`fresh_domain_id`): for the tests that
    check one domain does not hear the next."""
    x = fresh_domain_id()
    while True:
        y = fresh_domain_id()
        if y == x + 1:
            return x, y
        x = y


def range_end_domains() -> tuple:
    """The lowest id from 7 up and the highest from 101 down that no job on this machine uses
    (``LFD_TEST_AVOID_DOMAINS``): the two ends of the port blocks the tests may take."""
    avoid = _avoided()
    low = next(d for d in range(7, 102) if d not in avoid)
    high = next(d for d in range(101, low, -1) if d not in avoid)
    return low, high
