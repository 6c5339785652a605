"""Imports flow one way (DESIGN.md: capture sits below calib; issue 10 found them importing each
other): read from the source, lazy imports inside functions included."""

import ast
from pathlib import Path

import pytest

import raycam

SRC = Path(raycam.__file__).parent


def _imported(path: Path, package: str) -> set[str]:
    """Absolute names of the raycam modules ``path`` (in ``raycam.<package>``) imports."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("raycam")}
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                base = node.module or ""
            else:
                parts = ["raycam", package][: 3 - node.level] if node.level <= 2 else []
                base = ".".join(parts + ([node.module] if node.module else []))
            if base.startswith("raycam"):
                out.add(base)
                out |= {f"{base}.{a.name}" for a in node.names}
    return out


def test_the_import_reader_sees_lazy_relative_imports(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from ..calib.pipeline import calibrate\n    from .real import x\n")
    names = _imported(f, "capture")
    assert "raycam.calib.pipeline" in names and "raycam.capture.real" in names


def test_capture_imports_nothing_from_calib():
    bad = {p.name: sorted(n for n in _imported(p, "capture") if n.startswith("raycam.calib"))
           for p in (SRC / "capture").glob("*.py")}
    assert {k: v for k, v in bad.items() if v} == {}


@pytest.mark.parametrize("module, below", [
    ("calibration", ("starts", "engine", "pipeline")),
    ("starts", ("engine", "pipeline")),
    ("engine", ("pipeline",)),
])
def test_calibration_modules_import_downwards_only(module, below):
    names = _imported(SRC / "calib" / f"{module}.py", "calib")
    assert not {f"raycam.calib.{m}" for m in below} & names
