"""Progress lines from deep inside a long computation, without passing a callback down.

A caller (the CLI, a user's script) gives :func:`report_to` a function of one line of text;
inside that ``with`` block :func:`report` hands each stage's line to it, and
:func:`heartbeat` does so at most once every ``HEARTBEAT_S`` seconds (an iterative solver
calls it every iteration, so that a stage of minutes is never silent). With no receiver both
cost one context-variable lookup.
"""

from __future__ import annotations

import contextlib
import contextvars
import time
from typing import Callable, Iterator

__all__ = ["HEARTBEAT_S", "heartbeat", "report", "report_to"]

#: the longest silence of :func:`heartbeat` (seconds)
HEARTBEAT_S = 10.0

_sink: contextvars.ContextVar = contextvars.ContextVar("raycam_progress", default=None)


@contextlib.contextmanager
def report_to(receiver: Callable[[str], object] | None) -> Iterator[None]:
    """Send the :func:`report` lines of the ``with`` block to ``receiver`` (None: nowhere)."""
    if receiver is not None and not callable(receiver):
        raise TypeError(f"progress must be a callable taking one str, or None, got {type(receiver).__name__}")
    token = _sink.set(None if receiver is None else [receiver, time.perf_counter()])
    try:
        yield
    finally:
        _sink.reset(token)


def report(line: str) -> None:
    """One progress line to the current receiver, if any."""
    s = _sink.get()
    if s is not None:
        s[1] = time.perf_counter()
        s[0](line)


def heartbeat(line: Callable[[], str]) -> None:
    """``report(line())`` if nothing was reported for :data:`HEARTBEAT_S` seconds (``line`` is
    only called then)."""
    s = _sink.get()
    if s is not None and time.perf_counter() - s[1] >= HEARTBEAT_S:
        report(line())
