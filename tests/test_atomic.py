"""Atomic writes: a folder exists complete or not at all."""

from __future__ import annotations

import os
import stat

import pytest

from raycam import _atomic
from raycam._atomic import write_folder_atomic


def _tree(p):
    return {str(f.relative_to(p)): f.read_bytes() for f in sorted(p.rglob("*")) if f.is_file()}


class TestWriteFolderAtomic:
    def test_writes_every_file_with_the_umask(self, tmp_path):
        old = os.umask(0o027)
        try:
            out = write_folder_atomic(tmp_path / "cam", {"a.txt": "hé", "sub/b.bin": b"\x00\x01"})
        finally:
            os.umask(old)
        assert out == tmp_path / "cam"
        assert _tree(out) == {"a.txt": "hé".encode(), "sub/b.bin": b"\x00\x01"}
        assert stat.S_IMODE(out.stat().st_mode) == 0o750 == stat.S_IMODE((out / "sub").stat().st_mode)
        assert [p.name for p in tmp_path.iterdir()] == ["cam"]

    def test_replaces_a_folder_whole(self, tmp_path):
        write_folder_atomic(tmp_path / "cam", {"old.txt": "1", "keep.txt": "1"})
        write_folder_atomic(tmp_path / "cam", {"keep.txt": "2"})
        assert _tree(tmp_path / "cam") == {"keep.txt": b"2"}
        assert [p.name for p in tmp_path.iterdir()] == ["cam"]

    def test_failure_while_writing_keeps_the_old_folder(self, tmp_path):
        write_folder_atomic(tmp_path / "cam", {"a.txt": "old"})
        with pytest.raises(TypeError):
            write_folder_atomic(tmp_path / "cam", {"a.txt": "new", "b.txt": 3})
        assert _tree(tmp_path / "cam") == {"a.txt": b"old"}
        assert [p.name for p in tmp_path.iterdir()] == ["cam"]

    def test_failure_at_the_rename_puts_the_old_folder_back(self, tmp_path, monkeypatch):
        # where renameat2 is missing: the old folder is moved aside, then the new one in
        write_folder_atomic(tmp_path / "cam", {"a.txt": "old"})
        real = os.rename
        calls = []

        def rename(src, dst):
            calls.append(dst)
            if len(calls) == 2:  # the new folder into place
                raise OSError("disk gone")
            return real(src, dst)

        monkeypatch.setattr(_atomic, "_exchange", lambda a, b: False)
        monkeypatch.setattr(_atomic.os, "rename", rename)
        with pytest.raises(OSError, match="disk gone"):
            write_folder_atomic(tmp_path / "cam", {"a.txt": "new"})
        assert _tree(tmp_path / "cam") == {"a.txt": b"old"}
        assert [p.name for p in tmp_path.iterdir()] == ["cam"]

    @pytest.mark.parametrize("name", ["", "/abs.txt", "../up.txt", "a/../../b"])
    def test_names_stay_inside(self, tmp_path, name):
        with pytest.raises(ValueError, match="file names must be relative and stay inside"):
            write_folder_atomic(tmp_path / "cam", {name: "x"})
        assert not list(tmp_path.iterdir())


class TestKeepPrevious:
    def test_the_previous_files_and_folders_survive_and_new_ones_replace(self, tmp_path):
        out = tmp_path / "res"
        write_folder_atomic(out, {"a.md": "1", "sub/notes.txt": "the user's"})
        with _atomic.atomic_directory(out, keep_previous=True) as stage:
            _atomic.write_atomic(stage / "a.md", "2")
            _atomic.write_atomic(stage / "b.md", "new")
        assert _tree(out) == {"a.md": b"2", "b.md": b"new", "sub/notes.txt": b"the user's"}
        assert [p.name for p in tmp_path.iterdir()] == ["res"]

    def test_an_error_leaves_the_previous_folder_as_it_was(self, tmp_path):
        out = tmp_path / "res"
        write_folder_atomic(out, {"a.md": "1"})
        with pytest.raises(RuntimeError, match="boom"):
            with _atomic.atomic_directory(out, keep_previous=True) as stage:
                _atomic.write_atomic(stage / "a.md", "2")  # a new file: the linked old one is intact
                raise RuntimeError("boom")
        assert _tree(out) == {"a.md": b"1"}
        assert [p.name for p in tmp_path.iterdir()] == ["res"]


class TestCheckOutputFolder:
    def test_refuses_a_folder_holding_other_names_when_it_is_replaced_whole(self, tmp_path):
        (tmp_path / "res").mkdir()
        (tmp_path / "res" / "camera.json").write_text("{}")
        assert _atomic.check_output_folder(tmp_path / "res", ["camera.json"]) == tmp_path / "res"
        (tmp_path / "res" / "photo.png").write_text("x")
        with pytest.raises(ValueError, match=r"--out .* holds files this command does not write \(photo.png\)"):
            _atomic.check_output_folder(tmp_path / "res", ["camera.json"])
        assert _atomic.check_output_folder(tmp_path / "res") == tmp_path / "res"  # kept: anything goes

    @pytest.mark.parametrize("bad, match", [(".", "must name a folder of its own"),
                                            ("afile", "exists and is not a folder"),
                                            ("afile/x", "lies under .*, which is not a folder")])
    def test_unusable_places(self, tmp_path, monkeypatch, bad, match):
        monkeypatch.chdir(tmp_path)
        (tmp_path / "afile").write_text("x")
        with pytest.raises(ValueError, match=match):
            _atomic.check_output_folder(bad, option="--report")
