"""Ctrl-C in a long job (``scripts/lfd.sh pouring`` here, while it calibrates the tool) ends in one
line and exit 130, never a traceback, with every node stopped and nothing half-written
(``lfd_nodes.jobs.cli.exit_code``)."""
import os
import signal
import subprocess
import sys
import time

from graph_util import fresh_domain_id
from lfd_nodes.launch import ROOT


def test_ctrl_c_while_the_pouring_job_calibrates(tmp_path):
    env = dict(os.environ, ROS_DOMAIN_ID=str(fresh_domain_id()), LFD_CALIBRATION_DIR=str(tmp_path / "cal"),
               PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "lfd_nodes.jobs.pouring", "--name", "c", "--out-root",
                          str(tmp_path / "data"), "--results", str(tmp_path / "results")],
                         cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True,
                         # Ctrl-C's default action, as a terminal's foreground job has: a suite started in
                         # the background (`cmd &` from a script, as CI may) ignores SIGINT, and a child
                         # keeps an ignored signal ignored (test_jobs_parallel does the same)
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        lines = []
        for line in p.stdout:            # the job has started its calibration graph
            lines.append(line)
            if line.startswith("calibrating the tool of pouring"):
                break
        assert lines and lines[-1].startswith("calibrating"), "".join(lines)
        time.sleep(1.0)                  # (not synchronisation: Ctrl-C at some moment of the calibration)
        os.killpg(p.pid, signal.SIGINT)
        out, _ = p.communicate(timeout=45)
    finally:
        marker = f"LFD_CALIBRATION_DIR={tmp_path / 'cal'}"
        if p.poll() is None:             # a failed check: SIGTERM lets the job stop its graph first
            os.killpg(p.pid, signal.SIGTERM)
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
            for pid in _processes_with(marker):   # the job's nodes, in sessions of their own
                os.kill(pid, signal.SIGKILL)
    text = "".join(lines) + out
    assert p.returncode == 130, text
    assert "pouring: interrupted; every node it started was stopped" in out, text
    assert "Traceback" not in text, text
    assert not (tmp_path / "cal" / "pouring.json").exists()
    assert _processes_with(f"LFD_CALIBRATION_DIR={tmp_path / 'cal'}") == []


def _processes_with(entry: str) -> list:
    """Pids of this user's processes whose environment holds ``entry`` (the job's nodes inherit it)."""
    found = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/environ", "rb") as f:
                if entry.encode() in f.read().split(b"\0"):
                    found.append(int(d))
        except OSError:
            continue
    return found
