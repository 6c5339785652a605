"""Argument types shared by the commands: a bad value is a one-line usage error naming the
option (``raycam demo: error: argument --seed: must be an integer from 0 to 2^63 - 1, got '-1'``)."""

from __future__ import annotations

import argparse


def seed(text: str) -> int:
    """``--seed``: what ``numpy.random.default_rng`` takes (it said only "expected non-negative
    integer", after the work before it had run)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value < 1 << 63:
        raise argparse.ArgumentTypeError(f"must be an integer from 0 to 2^63 - 1, got {text!r}")
    return value


#: the largest ``--step`` (sample pixel spacing): beyond it an image holds a sample pixel or none
#: (99999999999999999999 overflowed a C long in a traceback; 10^20 gave "0 sample pixels")
MAX_STEP_PX = 1024


def check_step(value: int, shown: str = ">= 1 and at most") -> int:
    """``--step`` from 1 to :data:`MAX_STEP_PX` (``shown`` words the range in the message)."""
    if not 1 <= value <= MAX_STEP_PX:
        raise ValueError(f"--step must be {shown} {MAX_STEP_PX}, got {value}")
    return value


def check_threads(option: str, value: int | None) -> int | None:
    """A thread or worker count from 1 to 4 per core of this machine (None: the default)."""
    from .._validate import resolve_threads

    most = 4 * resolve_threads("raycam", option, None)
    if value is not None and not 1 <= value <= most:
        raise ValueError(f"{option} must be a positive integer up to {most} (4 per core of this machine), got {value}")
    return value
