"""Run job processes side by side (e.g. one trial graph per method), a bounded number at once."""
from __future__ import annotations

import signal
import subprocess
import threading
import time
from pathlib import Path


def run_processes(jobs, parallel: int, progress=print) -> dict:
    """Run ``jobs``, at most ``parallel`` at once; returns ``{name: exit code}``.

    Parameters
    ----------
    jobs : list of ``(name, argv, env, log_path)``; each process's stdout and stderr go to
        ``log_path``, whose last line is reported when it finishes.
    parallel : int >= 1.
    progress : callable taking one line of text.

    Ctrl-C or SIGTERM stops the running processes (terminate, then kill after 20 s) and raises
    ``KeyboardInterrupt``.
    """
    if parallel < 1:
        raise ValueError(f"parallel must be >= 1, got {parallel!r}")
    running, pending, codes = [], list(jobs), {}
    # SIGTERM (`kill`, a batch system's stop) takes Ctrl-C's path: the running graphs are stopped
    # below, not left as orphans. Only the main thread may set a handler.
    main = threading.current_thread() is threading.main_thread()
    old_term = signal.signal(signal.SIGTERM, _term_as_interrupt) if main else None
    try:
        while pending or running:
            while pending and len(running) < parallel:
                name, argv, env, log = pending.pop(0)
                progress(f"trials: {name} started")
                out = open(log, "w")
                running.append((name, subprocess.Popen(argv, env=env, stdout=out, stderr=subprocess.STDOUT),
                                log, out))
            time.sleep(1.0)
            for item in list(running):
                name, proc, log, out = item
                if proc.poll() is not None:
                    running.remove(item)
                    out.close()
                    codes[name] = proc.returncode
                    tail = Path(log).read_text().strip().splitlines()[-1:] or [""]
                    progress(f"trials: {name} finished (exit {proc.returncode}): {tail[0]}")
    finally:
        # interrupted (Ctrl-C): stop what is still running rather than leave orphan graphs
        for name, proc, log, out in running:
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    proc.kill()
            out.close()
        if main:   # (None: a handler set outside Python, e.g. rclpy's; the default then)
            signal.signal(signal.SIGTERM, signal.SIG_DFL if old_term is None else old_term)
    return codes


def _term_as_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")
