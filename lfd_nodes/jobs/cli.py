"""Argument types the jobs' command lines share, so that a mistake on the command line ends in
one ``error: argument --X: ...`` line naming the value (argparse, exit 2) before anything starts
-- not in a node's traceback, a hang (a sim with ``episodes`` 0 runs one endless episode) or a
failure an hour later."""
from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path


def count(minimum: int = 1):
    """An argparse type: a whole number >= ``minimum``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {minimum}, got {text!r}")
        return value
    parse.__name__ = "count"   # argparse names the type in its "invalid ... value" fallback
    return parse


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0 (seconds, Hz)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def folder_to_write(text: str) -> Path:
    """An argparse type: a folder to create or fill -- refused when the path is an existing file."""
    if os.path.exists(text) and not os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"{text} is a file, not a folder")
    return Path(text)


def dataset_name(text: str) -> str:
    """An argparse type: the dataset's name, a folder under ``--out-root`` (not empty, not ``.``
    or ``..``: those would record into, or reuse, the root itself or its parent)."""
    if text.strip() in ("", ".", ".."):
        raise argparse.ArgumentTypeError(f"must name a dataset folder, got {text!r}")
    return text


def recording_only(ap: argparse.ArgumentParser, a, options: dict) -> None:
    """With ``--reuse`` nothing is recorded: ``options`` (``{dest: default}``, parsed with
    default None) given with it are an error (they would be ignored); otherwise each None is
    set to its default."""
    given = [f"--{k.replace('_', '-')}" for k in options if getattr(a, k) is not None]
    if a.reuse and given:
        ap.error(f"{', '.join(given)}: recording options, which --reuse would ignore (the dataset is "
                 "already recorded); leave them out")
    for k, default in options.items():
        if getattr(a, k) is None:
            setattr(a, k, default)


class ArgumentsError(ValueError):
    """Raised instead of exiting by :class:`CheckingParser` (checking arguments meant for later)."""


class CheckingParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise :class:`ArgumentsError` instead of exiting, for
    arguments a job passes on to a later stage (``--eval-args``): checked at the start, not
    after the hour of recording that comes before that stage."""

    def error(self, message):
        raise ArgumentsError(message)


def exit_code(main, name: str, argv=None) -> int:
    """``main(argv)``, with Ctrl-C (or a SIGTERM the job turned into KeyboardInterrupt) ending in
    one line and exit 130 instead of a traceback. The graphs a job starts are context managers
    that stop every node on the way out, and each recorder closes its bag when stopped, so what
    was recorded is kept; the line says so, and where the job's own message (if any) said more."""
    try:
        return main(argv)
    except KeyboardInterrupt:
        print(f"{name}: interrupted; every node it started was stopped, and the bags recorded so far "
              "are kept", file=sys.stderr)
        return 130
