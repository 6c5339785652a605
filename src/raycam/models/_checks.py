"""Scalar checks shared by the models (array checks live in raycam._validate)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def finite_number(func: str, name: str, value: Any) -> float:
    """A finite real number (bool rejected), as float."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) or not math.isfinite(value):
        raise ValueError(f"{func}: {name} must be a finite number, got {value!r}")
    return float(value)


def positive_int(func: str, name: str, value: Any) -> int:
    """An integer >= 1 (bool rejected)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{func}: {name} must be a positive integer, got {value!r}")
    return int(value)
