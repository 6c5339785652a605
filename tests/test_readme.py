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
    build = "pip install -r requirements-build.txt && pip install --no-build-isolation"
    tests = re.search(rf'{re.escape(build)} "\.\[test,bench,vision,plot\]" && (python -m pytest[^\n]*)\n', text)
    assert tests, "the README's test set-up command"
    assert 'pip install -q -r requirements-build.txt && pip install -q --no-build-isolation ".[test,bench,vision,plot]"' in ci
    # CI runs the README's test command as written (its cache kept out of the clone)
    assert re.search(rf"^{re.escape(tests.group(1))} -p no:cacheprovider$", ci, re.M), tests.group(1)
    assert f'{build} ".[plot]" && raycam calibrate' in text


def test_the_build_requirements_cover_pyproject_build_system():
    import tomllib

    requires = tomllib.loads((README.parent / "pyproject.toml").read_text())["build-system"]["requires"]
    listed = [ln.strip() for ln in (README.parent / "requirements-build.txt").read_text().splitlines()
              if ln.strip() and not ln.startswith("#")]
    assert set(requires) <= set(listed)
