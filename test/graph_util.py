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
    avoid = {int(x) for x in os.environ.get("LFD_TEST_AVOID_DOMAINS", "").split(",") if x.strip()}
    while True:
        d = 1 + (os.getpid() * 7 + next(_counter)) % 101
        if d not in avoid:
            return d
