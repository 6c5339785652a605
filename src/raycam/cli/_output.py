"""What the commands write: JSON that is always valid (NaN and inf become null), atomically."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Iterable

import numpy as np


def jsonable(x: Any, drop: Iterable[str] = ()) -> Any:
    """``x`` as plain JSON values: numpy scalars and arrays unpacked, non-finite floats None,
    dict keys in ``drop`` left out, anything else by its ``str``."""
    drop = frozenset(drop)
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, np.ndarray):
        return [jsonable(v, drop) for v in x.tolist()]
    if isinstance(x, dict):
        return {str(k): jsonable(v, drop) for k, v in x.items() if k not in drop}
    if isinstance(x, (list, tuple)):
        return [jsonable(v, drop) for v in x]
    if isinstance(x, str) or x is None:
        return x
    return str(x)


def check_output_file(out: str, option: str = "--out") -> Path:
    """``out`` as a Path if a command may write a file there (its folder exists, it is not a
    folder), else ValueError naming the option; call it before any work (a missing folder was
    reported at the end, under the temporary file's name)."""
    path = Path(out)
    if path.is_dir():
        raise ValueError(f"{option} {out!r} is a folder: give a file name")
    parent = path.parent
    if not parent.is_dir():
        raise ValueError(f"{option} {out!r}: the folder {str(parent)!r} does not exist")
    return path


def write_json(path: Path, payload: Any, *, indent: int = 2, drop: Iterable[str] = ()) -> None:
    """Write ``jsonable(payload)`` to ``path`` atomically (strict JSON: no NaN)."""
    from .._atomic import write_atomic

    write_atomic(path, json.dumps(jsonable(payload, drop), indent=indent, allow_nan=False) + "\n")


def save_cameras(folder: Path, cameras: dict, report: dict) -> None:
    """Save each ``cameras[model]`` as ``folder/camera_<model>.json``; a camera that cannot be
    saved turns ``report["models"][model]`` into a failure (status NOT_SAVABLE), never success."""
    for model, cam in cameras.items():
        try:
            cam.save(str(folder / f"camera_{model}.json"))
        except ValueError as exc:
            report["models"][model].update(success=False, status="NOT_SAVABLE",
                                           diagnosis=f"the calibrated camera cannot be saved: {exc}")


def usable(cal) -> tuple[bool, str, str]:
    """``(success, status, diagnosis)`` of a calibration as the commands report it: a success
    whose statistics are not finite (an RMS of NaN: no observation left to measure it) is not
    usable and is reported as NOT_USABLE."""
    if cal.success and not (cal.statistics is not None and math.isfinite(cal.statistics.rms)):
        return False, "NOT_USABLE", f"the calibration has no finite RMS (images posed: {cal.statistics.images if cal.statistics else 0}); {cal.diagnosis}"
    return bool(cal.success), cal.status, cal.diagnosis


def print_outcome(out: Path, dest: Path, elapsed_s: float, written: Iterable[str] | None) -> int:
    """A calibration's last line and exit status: what was written in ``out`` (0), or, with
    ``written`` None, that nothing was (1; ``dest`` left as it was or not created)."""
    if written is None:
        print(f"calibration failed: nothing written ({out} {'left as it was' if dest.exists() else 'not created'}) in "
              f"{elapsed_s:.1f} s")
        return 1
    print(f"wrote {out}/ ({', '.join(written)}) in {elapsed_s:.1f} s")
    return 0
