"""The README's tour must run as written."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_tour_runs(capsys):
    code = re.search(r"## A short tour\n\n```python\n(.*?)```", README.read_text(), re.S).group(1)
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    out = capsys.readouterr().out
    assert "axial" in out and "central calibration" in out
    assert scope["result"].success and scope["valid"].all()


def test_readme_set_up_commands_are_what_ci_runs():
    text = README.read_text()
    ci = (README.parent / ".ci" / "run").read_text()
    assert 'pip install ".[test,bench,vision,plot]" && python -m pytest -q' in text
    assert 'pip install -q ".[test,bench,vision,plot]"' in ci and "python -m pytest -q" in ci
    assert 'pip install ".[plot]" && raycam calibrate' in text
