"""raycam detect: images in, corners file out."""

from __future__ import annotations

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from raycam.capture.boards import parse_board  # noqa: E402
from raycam.cli import main  # noqa: E402
from raycam.cli.cmd_detect import expand_images  # noqa: E402
from raycam.io.corners import load_corners  # noqa: E402
from raycam.sim.board_images import board_homography, render_board  # noqa: E402


def test_detect_cli(tmp_path, capsys):
    b = parse_board("chessboard:9x6:25mm")
    truths = []
    for i, tilt in enumerate((0.0, 30.0)):
        img, truth = render_board(b, board_homography(b, 320, 240, tilt_deg=tilt), 320, 240, supersample=2)
        cv2.imwrite(str(tmp_path / f"shot{i + 9}.png"), img)
        truths.append(truth)
    cv2.imwrite(str(tmp_path / "shot11.png"), np.full((240, 320), 128, np.uint8))
    out = tmp_path / "corners.json"
    assert main(["detect", "--board", b.spec, str(tmp_path / "shot*.png"), "--out", str(out), "--quiet"]) == 0
    cs = load_corners(out)
    assert [v.name for v in cs.views] == ["shot9.png", "shot10.png"] and cs.image_size == (320, 240)
    for v, truth in zip(cs.views, truths):
        assert np.linalg.norm(v.pixels - truth[v.ids], axis=1).max() < 0.25
    assert "found in 2 of 3 images" in capsys.readouterr().err


def test_detect_cli_errors(tmp_path, capsys):
    assert main(["detect", "--board", "chessboard:9x6", "x.png", "--out", str(tmp_path / "c.json")]) == 2
    assert "expected chessboard:COLSxROWS:SQUARE" in capsys.readouterr().err
    assert main(["detect", "--board", "chessboard:9x6:25mm", str(tmp_path / "*.png"), "--out", "c.json"]) == 2
    assert "no image matches" in capsys.readouterr().err
    with pytest.raises(ValueError, match="no image matches"):
        expand_images([str(tmp_path / "none*.jpg")])


def test_detect_cli_missing_image(tmp_path, capsys):
    # a named image that does not exist is refused before any detection, naming the argument
    # (was: an OpenCV warning, a progress bar, then "found in none of 1 images")
    out = tmp_path / "c.json"
    assert main(["detect", "--board", "chessboard:9x6:25mm", str(tmp_path / "missing.png"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == f"raycam detect: error: IMAGE: No such file: {tmp_path / 'missing.png'}\n" and not out.exists()
    with pytest.raises(FileNotFoundError, match="Not a file"):
        expand_images([str(tmp_path)])


def test_detect_names_what_failed_per_image(tmp_path, capsys):
    """An unreadable file is reported as such, not as a board that was not found."""
    b = parse_board("chessboard:9x6:25mm")
    img, _ = render_board(b, board_homography(b, 320, 240, tilt_deg=10.0), 320, 240, supersample=2)
    cv2.imwrite(str(tmp_path / "a.png"), img)
    cv2.imwrite(str(tmp_path / "b.png"), img)
    cv2.imwrite(str(tmp_path / "c.png"), np.full((240, 320), 128, np.uint8))
    (tmp_path / "d.png").write_bytes(b"not a png")
    assert main(["detect", "--board", b.spec, str(tmp_path / "*.png"), "--out", str(tmp_path / "c.json")]) == 0
    out = capsys.readouterr()
    text = out.out + out.err
    assert "d.png: skipped: cannot read the file as an image" in text
    assert "c.png: skipped: no 9x6 chessboard found" in text
