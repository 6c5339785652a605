"""``import raycam.classify`` (and ``import raycam``, ``raycam --help``) import neither scipy.optimize
nor matplotlib: scipy.optimize cost 0.35 s of the 0.43 s of ``import raycam.classify`` quiet,
2.5-3.2 s on the loaded machine; it is imported by the one function that refines a fit."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

import raycam

SRC = str(Path(raycam.__file__).resolve().parents[1])  # the raycam under test


def _modules_after(code: str) -> set[str]:
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys\nprint(' '.join(sys.modules))"],
                         capture_output=True, text=True, env=env, check=True).stdout
    return set(out.split())


def test_import_classify_and_help_stay_light():
    for code in ("import raycam.classify", "import raycam",
                 "from raycam.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass"):
        mods = _modules_after(code)
        assert not {"scipy.optimize", "matplotlib"} & mods, code


def test_the_refinement_still_finds_scipy_when_it_runs():
    from raycam.classify.fits import _refine

    x = _refine(lambda p: np.array([p[0] - 2.0, p[1] + 1.0, p[0] + p[1] - 1.0]), np.zeros(2))
    np.testing.assert_allclose(x, [2.0, -1.0], atol=1e-8)
