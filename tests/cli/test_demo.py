import re

import pytest

from raycam.cli import main


def test_demo_runs_and_reports_errors(capsys):
    assert main(["demo", "--points", "300", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    assert "non-central camera" in out
    median_mm = float(re.search(r"median\s+([0-9.]+) mm", out).group(1))
    # 0.5 px at f = 500 px and 3-8 m depth with a 0.3-0.5 m baseline: centimetres, not metres
    assert 1.0 < median_mm < 200.0


def test_demo_noise_free_is_exact(capsys):
    assert main(["demo", "--points", "200", "--noise-px", "0"]) == 0
    out = capsys.readouterr().out
    assert float(re.search(r"median\s+([0-9.]+) mm", out).group(1)) < 1e-6


def test_bad_arguments_are_clear(capsys):
    assert main(["demo", "--points", "0"]) == 2
    assert "--points must be positive" in capsys.readouterr().err


def test_no_command_prints_help(capsys):
    assert main([]) == 2
    assert "usage" in capsys.readouterr().out


def test_version(capsys):
    with pytest.raises(SystemExit):
        main(["--version"])
    assert "raycam" in capsys.readouterr().out
