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

from lfd_nodes.signal.ft_filter_core import CALIBRATION_DIR_ENV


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


@pytest.fixture(scope="session", autouse=True)
def _suite_calibrations(tmp_path_factory):
    """The tool calibrations the suite's graphs use live in a folder of the suite's own
    (``LFD_CALIBRATION_DIR``, inherited by every node a test starts): a test never reads a
    checkout's data/calibration (a stale or hand-edited file there passed on one machine and not
    on another) nor writes one into it."""
    saved = os.environ.get(CALIBRATION_DIR_ENV)
    os.environ[CALIBRATION_DIR_ENV] = str(tmp_path_factory.mktemp("calibration"))
    yield
    if saved is None:
        os.environ.pop(CALIBRATION_DIR_ENV, None)
    else:
        os.environ[CALIBRATION_DIR_ENV] = saved


def _calibration(rig):
    from lfd_nodes.jobs.ball_in_box import ensure_calibration

    return ensure_calibration(rig)


# Each rig's calibration made once, in a fixture's setup (20-30 s each in a fresh folder), so that
# no test's own run time includes it; a graph test asks for the rigs it runs.
@pytest.fixture(scope="session")
def ball_in_box_calibration():
    return _calibration("ball_in_box")


@pytest.fixture(scope="session")
def pouring_calibration():
    return _calibration("pouring")


@pytest.fixture(scope="session")
def table_assembly_calibration():
    return _calibration("table_assembly")


@pytest.fixture(scope="session")
def arm_closed_loop_gmm_line(tmp_path_factory):
    """The arm's live closed loop with the one-Gaussian model (``arm_closed_loop``), recorded once
    for ``test_controller_node`` and ``test_replay_controller``: a namespace of ``model`` (path),
    ``folder`` (of the bags), ``bags`` and ``sim_log``. The tests only read it."""
    import types

    import arm_closed_loop as loop
    from test_gmra_policy import save_example

    folder = tmp_path_factory.mktemp("arm_closed_loop")
    model = save_example(folder / "gmm_line.npz", model=loop.gmm_line(), spec=loop.SPEC)
    out, bags, sim_log = loop.record_live(folder, model)
    return types.SimpleNamespace(model=model, folder=out, bags=bags, sim_log=sim_log)
