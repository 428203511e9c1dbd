"""Suite-wide guards for the graph tests (one ROS_DOMAIN_ID per test).

Graph tests set ``os.environ["ROS_DOMAIN_ID"]`` to a domain of their own (graph_util.fresh_domain_id)
before starting processes; without this guard that domain stayed set for every later test, so the
domain a test ran in depended on the order of the tests. After each test the variable is put back
as it was, and rclpy's default context, if a test left it initialised, is shut down, so the next
in-process listener starts in its own test's domain instead of reusing the last one.
"""
import os
import sys

import pytest


#: The domain the suite was started in (usually unset): what every test's teardown puts back,
#: also after a module fixture that set one for its recording.
_SUITE_DOMAIN = os.environ.get("ROS_DOMAIN_ID")


@pytest.fixture(autouse=True)
def _one_ros_domain_per_test():
    yield
    if _SUITE_DOMAIN is None:
        os.environ.pop("ROS_DOMAIN_ID", None)
    else:
        os.environ["ROS_DOMAIN_ID"] = _SUITE_DOMAIN
    rclpy = sys.modules.get("rclpy")
    if rclpy is not None and rclpy.ok():
        rclpy.try_shutdown()
