"""Argument types the jobs' command lines share, so that a mistake on the command line ends in
one ``error: argument --X: ...`` line naming the value (argparse, exit 2) before anything starts
-- not in a node's traceback, a hang (a sim with ``episodes`` 0 runs one endless episode) or a
failure an hour later."""
from __future__ import annotations

import argparse
import math
import os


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


def folder_to_write(text: str) -> str:
    """An argparse type: a folder to create or fill -- refused when the path is an existing file."""
    if os.path.exists(text) and not os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"{text} is a file, not a folder")
    return text
