"""Figures on screen (``raycam show --display``): matplotlib's interactive backend, or a clear
reason why there is none.

The rule: figures go on screen only when asked (``--display``); without it they are written as
files (PNG by default), display or not, so that a script behaves the same everywhere. With
``--display`` and ``--out`` / ``--out-dir`` they are written and shown.
"""

from __future__ import annotations

import os
import sys

__all__ = ["BACKENDS", "interactive_pyplot"]

#: interactive backends tried in turn (the first that starts is used)
BACKENDS = ("MacOSX", "QtAgg", "GTK4Agg", "GTK3Agg", "TkAgg", "WXAgg")


def interactive_pyplot(func: str = "show"):
    """``matplotlib.pyplot`` switched to the first interactive backend of :data:`BACKENDS` that starts.

    Raises:
        ValueError: there is no display (a headless session: on Linux neither ``DISPLAY`` nor
            ``WAYLAND_DISPLAY`` is set, or the display does not answer), or no interactive
            backend is installed; the message says which and what to do instead.
        ImportError: matplotlib is not installed.
    """
    from .coverage import _pyplot

    plt = _pyplot()
    hint = "write the figure to a file instead (drop --display, or give --out FILE)"
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ValueError(f"{func}: --display needs a screen, and this is a headless session (neither DISPLAY nor "
                         f"WAYLAND_DISPLAY is set); {hint}")
    tried = []
    for name in BACKENDS:
        if name == "MacOSX" and sys.platform != "darwin":
            continue
        try:
            plt.switch_backend(name)
            return plt
        except (ImportError, RuntimeError, ValueError) as exc:
            tried.append(f"{name}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}")
    plt.switch_backend("Agg")
    raise ValueError(f"{func}: --display found no interactive matplotlib backend that starts ({'; '.join(tried)}); "
                     f"install one (tkinter: python3-tk; or PyQt6) or {hint}")
