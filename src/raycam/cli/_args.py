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
