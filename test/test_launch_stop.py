"""Graph.stop's escalation (lfd_nodes/launch.py): SIGINT, then SIGTERM, then SIGKILL, each
sent to the node's whole process group after its timeout, the process reaped and its code
returned. The node here is a stubborn stand-in process (no ROS) with a child of its own,
both ignoring the signals they are told to, started through the public Graph.start."""
import os
import signal
import sys
import time
from dataclasses import dataclass

import pytest

from graph_util import fresh_domain_id
from lfd_nodes.launch import Graph, NodeSpec

# argv: role, then the names of the signals to ignore. The "node" starts a child in its own
# process group (no new session); both note each signal they ignore on the log.
STUBBORN = """\
import os, signal, subprocess, sys, time
role, ignored = sys.argv[1], sys.argv[2:]
def say(text):   # one write(2) per line: both processes share the log's file offset
    os.write(1, (text + "\\n").encode())
def note(sig, frame):
    say(f"{role} got {signal.Signals(sig).name}")
for name in ignored:
    signal.signal(getattr(signal, name), note)
if role == "node":
    subprocess.Popen([sys.executable, __file__, "child", *ignored])
say(f"{role} ready")
while True:
    time.sleep(1.0)
"""
SIGINT_TIMEOUT_S = 1.0   # Graph.stop(timeout=): SIGINT's wait; SIGTERM and SIGKILL wait 3 s each
TERM_WAIT_S = KILL_WAIT_S = 3.0


@dataclass
class StubbornSpec(NodeSpec):
    """A NodeSpec whose process is the stand-in above (Graph.start only asks for argv)."""

    script: str = ""
    ignored: tuple = ()

    def argv(self, rig):
        return [sys.executable, self.script, "node", *self.ignored]


def _live_members(pgid):
    """Pids of the processes of group ``pgid`` that are not zombies (/proc/<pid>/stat)."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        state, pgrp = fields[0], int(fields[2])
        if pgrp == pgid and state != "Z":
            out.append(int(entry))
    return out


def _wait_for(predicate, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f"timed out after {timeout_s} s waiting for {what}"
        time.sleep(0.02)   # polling a file / /proc: nothing to wait on


@pytest.mark.parametrize("ignored, code, signals_seen", [
    (("SIGINT",), -signal.SIGTERM, ["SIGINT"]),
    (("SIGINT", "SIGTERM"), -signal.SIGKILL, ["SIGINT", "SIGTERM"]),
], ids=["sigint_ignored", "sigint_and_sigterm_ignored"])
def test_stop_escalates_to_the_next_signal_for_the_whole_process_group(tmp_path, ignored, code, signals_seen):
    log = tmp_path / "logs" / "stubborn.log"
    script = tmp_path / "stubborn.py"
    script.write_text(STUBBORN)
    with Graph(domain_id=fresh_domain_id(), log_dir=tmp_path / "logs") as g:
        p = g.start(StubbornSpec("stubborn", script=str(script), ignored=ignored))
        pgid = p.pid   # Graph.start: a new session, so the group of the node's pid
        try:
            _wait_for(lambda: {"node ready", "child ready"} <= set(log.read_text().splitlines()), 20,
                      "the stand-in and its child to ignore their signals")
            assert len(_live_members(pgid)) == 2
            t0 = time.monotonic()
            codes = g.stop(timeout=SIGINT_TIMEOUT_S)
            took = time.monotonic() - t0
            assert codes == {"stubborn": code}, codes
            waited = SIGINT_TIMEOUT_S + (TERM_WAIT_S if code == -signal.SIGKILL else 0.0)
            assert waited <= took < waited + (KILL_WAIT_S if code == -signal.SIGKILL else TERM_WAIT_S), took
            assert g.procs == {}
            lines = log.read_text().splitlines()
            got = [line for line in lines if " got " in line]
            # each signal reached both processes of the group, SIGINT first
            assert sorted(got) == sorted(f"{r} got {s}" for s in signals_seen for r in ("node", "child")), lines
            assert [line.split(" got ")[1] for line in got] == [s for s in signals_seen for _ in (0, 1)], lines
            with pytest.raises(ProcessLookupError):
                os.kill(p.pid, 0)        # reaped by stop
            # the child too is dead (init reaps it: a zombie is no member left running)
            _wait_for(lambda: not _live_members(pgid), 2.0, f"no live process in group {pgid}")
        finally:
            try:
                os.killpg(pgid, signal.SIGKILL)   # only if the test failed with the group alive
            except ProcessLookupError:
                pass
