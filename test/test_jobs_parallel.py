"""run_processes: bounded side-by-side job processes, exit codes and last log lines."""
import os
import sys

import pytest

from lfd_nodes.jobs.parallel import run_processes


def _gone(pid: int, timeout_s: float) -> bool:
    """True once ``pid`` no longer runs (gone, or a zombie its new parent has not reaped yet),
    polled until ``timeout_s``."""
    import time

    end = time.monotonic() + timeout_s
    while True:
        try:
            os.kill(pid, 0)
            with open(f"/proc/{pid}/stat") as f:
                if f.read().rsplit(")", 1)[1].split()[0] == "Z":
                    return True
        except (ProcessLookupError, FileNotFoundError):
            return True
        if time.monotonic() > end:
            return False
        time.sleep(0.05)


def test_runs_every_job_and_reports_codes_and_last_lines(tmp_path):
    jobs = [(f"j{i}", [sys.executable, "-c", f"print('first'); print('last {i}'); raise SystemExit({i})"],
             dict(os.environ), tmp_path / f"j{i}.log") for i in range(3)]
    lines = []
    codes = run_processes(jobs, 2, lines.append)
    assert codes == {"j0": 0, "j1": 1, "j2": 2}
    assert "trials: j2 finished (exit 2): last 2" in lines
    assert (tmp_path / "j1.log").read_text().splitlines() == ["first", "last 1"]


def test_parallel_must_be_positive(tmp_path):
    with pytest.raises(ValueError, match="parallel"):
        run_processes([], 0)


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_a_job_that_recorded_first_stops_on_a_signal_with_its_children(tmp_path, sig):
    """The ball-in-box job records (an rclpy monitor, then closed) and then runs its trial graphs
    here. rclpy's signal handlers outlived the monitor and swallowed SIGTERM: the job could not
    be stopped by `kill`. Now either signal stops it and the processes it started."""
    import signal
    import subprocess
    import time

    from graph_util import fresh_domain_id

    pid_file = tmp_path / "child.pid"
    code = f"""
import os, sys
from lfd_nodes.jobs.record import EpisodeMonitor
from lfd_nodes.jobs.parallel import run_processes
m = EpisodeMonitor(); m.close()
child = [sys.executable, "-c", "import os, time; open({str(pid_file)!r}, 'w').write(str(os.getpid())); time.sleep(120)"]
try:
    run_processes([("sleeper", child, dict(os.environ), {str(tmp_path / 'c.log')!r})], 1, print)
except KeyboardInterrupt:
    raise SystemExit(130)
"""
    env = dict(os.environ, ROS_DOMAIN_ID=str(fresh_domain_id()))
    # a fresh session with Ctrl-C's default action, as a terminal's foreground job has: a
    # session alone keeps SIGINT ignored when the suite itself was started in the background
    # (`cmd &` from a script ignores SIGINT, and exec keeps an ignored signal ignored)
    parent = subprocess.Popen([sys.executable, "-c", code], env=env, start_new_session=True,
                              preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        end = time.monotonic() + 60
        while not (pid_file.exists() and pid_file.read_text()) and time.monotonic() < end:
            time.sleep(0.1)
        assert pid_file.exists(), parent.communicate(timeout=5)[0] if parent.poll() is not None else "no child"
        child = int(pid_file.read_text())
        parent.send_signal(getattr(signal, sig))
        out, _ = parent.communicate(timeout=30)
        assert parent.returncode == 130, out
        assert _gone(child, timeout_s=10.0), f"trial graph process {child} outlived the job"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait(timeout=10)
        if pid_file.exists() and pid_file.read_text():
            try:
                os.kill(int(pid_file.read_text()), signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_a_job_and_its_trial_graphs_keep_to_the_safe_domains():
    # a picked domain leaves room for the trial graphs; a job set to 100 wraps its graphs to 101, 1,
    # 2, ... (they went to 101..109, whose Fast DDS ports meet Linux's ephemeral ports)
    from lfd_nodes.jobs.record import MAX_SAFE_DOMAIN, TRIAL_DOMAINS, ensure_domain_id, trial_domain

    for pid in (0, 89, 90, 91, 100, 12345):
        env = {}
        own = ensure_domain_id(env, pid=pid)
        assert env["ROS_DOMAIN_ID"] == str(own) and 1 <= own <= MAX_SAFE_DOMAIN - TRIAL_DOMAINS
        assert all(own < trial_domain(own, k) <= MAX_SAFE_DOMAIN for k in range(TRIAL_DOMAINS))
    assert ensure_domain_id({"ROS_DOMAIN_ID": "100"}) == 100
    assert [trial_domain(100, k) for k in range(4)] == [101, 1, 2, 3]
    assert [trial_domain(61, k) for k in range(3)] == [62, 63, 64]   # as before for every job that fits
    graphs = [trial_domain(37, k) for k in range(MAX_SAFE_DOMAIN - 1)]
    assert len(set(graphs)) == len(graphs) and 37 not in graphs
