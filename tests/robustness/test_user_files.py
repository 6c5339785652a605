"""Every reader of a file a user names, on the files a user may have: a named pipe, a folder, an
empty file, bytes that are not UTF-8, a truncated file, a number too large. Each is one error
naming the reader and the file (through the CLI: exit 2, one line, no traceback), never a hang,
a traceback from inside Python (UnicodeDecodeError, IndexError) or a camera of infinite size."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

from raycam._validate import read_input_file
from raycam.capture.datasets import read_orpc
from raycam.cli import main
from raycam.io.corner_formats import load_matlab_corners, load_mrcal_vnl, load_orpc
from raycam.io.export import import_camera

posix_only = pytest.mark.skipif(sys.platform == "win32", reason="named pipes")

DSC = "0,2,2,1\nfam,1\n-1,0,0,0,0,0\n-1,0,1,1,0,0\n-1,1,0,0,1,0\n-1,1,1,1,1,0\n"
ORPC = "filename: a.png\nwidth: 640\nheight: 480\nnum_corners: 2\nencoding: ascii\n0,0,0,10.5,20.5\n0,1,0,30.5,40.5\n"
VNL = "".join(f"a.png {u} {v} 0\n" for u, v in [(1, 2), (3, 4), (5, 6), (7, 8)])
COLMAP = "# camera list\n1 PINHOLE 640 480 500 500 320 240\n"
MRCAL = "{'lensmodel': 'LENSMODEL_PINHOLE', 'intrinsics': [500, 500, 319.5, 239.5], 'imagersize': [640, 480]}\n"


def _dsc(tmp_path: Path) -> Path:
    (tmp_path / "t.dsc").write_text(DSC)
    return tmp_path / "t.dsc"


#: reader name, its call on a path, its good text, and per fault (truncated, huge) the text
READERS = {
    "load_orpc": (lambda p: load_orpc([p], _dsc(p.parent)), ORPC,
                  ORPC[:60], ORPC.replace("10.5", "1e999")),
    "load_orpc-dsc": (lambda p: load_orpc([_write(p.parent / "a.orpc", ORPC)], p), DSC,
                      DSC[:30], DSC.replace("-1,1,1,1,1,0", "-1,1,1,1e999,1,0")),
    "load_babelcalib": (read_orpc, ORPC, ORPC[:60], ORPC.replace("480", "9" * 400)),
    "load_mrcal_vnl": (lambda p: load_mrcal_vnl(p, "chessboard:2x2:10mm", (640, 480)), VNL,
                       VNL[:30], VNL.replace("3 4", "3e999 4")),
    "import_camera-colmap": (lambda p: import_camera(p, "colmap"), COLMAP,
                             COLMAP[:30], COLMAP.replace("640", "9" * 30)),
    "import_camera-mrcal": (lambda p: import_camera(p, "mrcal"), MRCAL,
                            MRCAL[:40], MRCAL.replace("500, 500", "1e999, 500")),
}
#: what each fault's message says (after "<reader>: ")
FAULTS = {
    "empty": r"is empty",
    "not-utf8": r"is not UTF-8 text \(byte 0xff at offset \d+\)",
    "truncated": r"(line \d|expected 'filename x y|is not an mrcal \.cameramodel|is not in|needs \d+ parameters)",
    "huge": r"(finite|whole number of pixels from 1 to 1048576)",
}


def _write(path: Path, text: str | bytes) -> Path:
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return path


def _content(reader: str, fault: str) -> bytes:
    _, good, truncated, huge = READERS[reader]
    return {"empty": b"", "not-utf8": b"\xff" + good.encode(), "truncated": truncated.encode(),
            "huge": huge.encode()}[fault]


@pytest.mark.parametrize("reader", list(READERS))
def test_each_reader_reads_its_good_file(tmp_path, reader):
    call, good, _, _ = READERS[reader]
    assert call(_write(tmp_path / "f.txt", good)) is not None


@pytest.mark.parametrize("fault", list(FAULTS))
@pytest.mark.parametrize("reader", list(READERS))
def test_a_bad_file_is_one_error_naming_the_reader_and_the_file(tmp_path, reader, fault):
    call = READERS[reader][0]
    path = _write(tmp_path / "f.txt", _content(reader, fault))
    with pytest.raises(ValueError, match=rf"^{reader.split('-')[0]}: (?=.*f\.txt).*{FAULTS[fault]}"):
        call(path)


@posix_only
@pytest.mark.parametrize("reader", list(READERS))
def test_a_pipe_or_a_folder_is_refused_not_read(tmp_path, fifo, reader):
    call = READERS[reader][0]
    name = reader.split("-")[0]
    with pytest.raises(OSError, match=rf"^\[Errno 22\] {name}: not a regular file \(a pipe, a socket or a device\)"):
        call(fifo)
    (tmp_path / "d").mkdir()
    with pytest.raises(IsADirectoryError):
        call(tmp_path / "d")


@posix_only
def test_a_pipe_as_a_matlab_file_is_refused_as_such(fifo):
    # it was handed to scipy.io.loadmat by name (a hang), and its OSError would have become "not a .mat"
    with pytest.raises(OSError, match=r"load_matlab_corners: not a regular file"):
        load_matlab_corners(fifo, (640, 480))


@posix_only
def test_the_check_is_made_on_what_was_opened_not_on_the_name(fifo, monkeypatch):
    # a name that looked like a regular file when stat'ed and was a pipe when opened was read
    # (a hang): what was opened is checked (fstat of the descriptor)
    regular = os.stat(__file__)
    monkeypatch.setattr(os, "stat", lambda *a, **k: regular)
    with pytest.raises(OSError, match=r"f: not a regular file"):
        read_input_file("f", fifo)


def _cli(argv, capsys) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as exc:
        code = int(exc.code or 0)
    return code, capsys.readouterr().err


@posix_only
@pytest.mark.parametrize("fault", ["pipe", "folder", "empty", "not-utf8", "truncated", "huge"])
def test_convert_corners_and_undistort_exit_2_in_one_line(tmp_path, fifo, capsys, fault):
    files = {}
    for reader, suffix in (("load_mrcal_vnl", ".vnl"), ("import_camera-colmap", ".txt")):
        if fault == "pipe":
            files[suffix] = str(fifo)
        elif fault == "folder":
            (tmp_path / f"d{suffix}").mkdir()
            files[suffix] = str(tmp_path / f"d{suffix}")
        else:
            files[suffix] = str(_write(tmp_path / f"f{suffix}", _content(reader, fault)))
    out = tmp_path / "out"
    for argv in (["convert-corners", files[".vnl"], "--format", "mrcal", "--board", "chessboard:2x2:10mm",
                  "--image-size", "640x480", "--out", str(out)],
                 ["undistort", files[".txt"], str(tmp_path / "no-image.png"), "--out", str(out)]):
        code, err = _cli(argv, capsys)
        assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
        assert err.startswith(f"raycam {argv[0]}: error: ")
        if fault == "pipe":
            assert "not a regular file" in err
        assert not out.exists()


def test_an_orpc_of_too_many_digits_names_the_line(tmp_path):
    # a 5000-digit field is past Python's int/str conversion limit: still the line's error
    path = _write(tmp_path / "a.orpc", ORPC.replace("10.5", "1" * 5000))
    with pytest.raises(ValueError, match=r"load_babelcalib: .*a\.orpc: line 6 must be 5 comma-separated numbers"):
        read_orpc(path)
    assert np.isfinite(read_orpc(_write(tmp_path / "b.orpc", ORPC))[4]).all()


def test_a_whole_number_too_large_for_a_float_is_named(tmp_path):
    """A 400-digit integer passes the 'is a number' check and overflowed in NumPy: a traceback."""
    big = "9" * 400
    with pytest.raises(ValueError, match=r"import_camera: .*intrinsics must be finite numbers, got one too large"):
        import_camera(_write(tmp_path / "m.cameramodel", MRCAL.replace("500, 500", f"{big}, 500")), "mrcal")
    from raycam.io.corners import load_corners

    doc = ('{"format": "raycam-corners", "version": 1, "image_size": [640, 480], "views": [{"name": "a", '
           f'"pixels": [[1, 2], [3, 4], [5, 6], [7, 8]], "points": [[{big}, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]}}]}}')
    with pytest.raises(ValueError, match="load_corners: .*too large for a float"):
        load_corners(_write(tmp_path / "c.json", doc))
    assert main(["calibrate", "--corners", str(tmp_path / "c.json"), "--out", str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out").exists()


def test_a_byte_order_mark_is_not_content(tmp_path):
    cam = import_camera(_write(tmp_path / "cameras.txt", b"\xef\xbb\xbf" + COLMAP.encode()), "colmap")
    assert cam.width == 640


def test_a_socket_is_refused_as_not_a_regular_file(tmp_path):
    import socket

    path = tmp_path / "s.sock"
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.bind(str(path))
        with pytest.raises(OSError, match="f: not a regular file"):
            read_input_file("f", path)


@pytest.mark.parametrize("text", ["--5", "5-", "", "1" * 18, "x"])
def test_a_bad_board_id_is_named(text):
    from raycam.io.corner_formats import _board_id

    with pytest.raises(ValueError, match="a board id must be an integer"):
        _board_id("load_orpc", Path("b.dsc"), text)
