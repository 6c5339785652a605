import json

import pytest

from raycam.cli import main


def test_reproduce_table5_quick_writes_table_json_and_plot(tmp_path, capsys):
    pytest.importorskip("cv2")
    pytest.importorskip("matplotlib")
    assert main(["reproduce", "table5", "--quick", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "Table 5" in out and "Center" in out
    assert (tmp_path / "table5.png").stat().st_size > 1000
    assert "raycam reproduce table5" in (tmp_path / "table5.md").read_text()
    data = json.loads((tmp_path / "table5.json").read_text())
    assert data["success"] and len(data["rows"]) == 3


def test_reproduce_rejects_unknown_experiment(capsys):
    with pytest.raises(SystemExit):
        main(["reproduce", "table9"])
    assert "invalid choice" in capsys.readouterr().err
