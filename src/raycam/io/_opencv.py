"""Reading OpenCV FileStorage files (XML / YAML / JSON) without giving OpenCV a file name."""

from __future__ import annotations

import os

from .._validate import read_input_file


def printable(text: str) -> str:
    """``text`` with what UTF-8 cannot encode (the surrogates of a file name that is not UTF-8)
    as backslash escapes: OpenCV crashes (a segmentation fault) on a string holding them."""
    return text.encode("utf-8", "backslashreplace").decode("utf-8")


def open_file_storage(func: str, path: str | os.PathLike):
    """``cv2.FileStorage`` over the file's text, read by Python: ``cv2.FileStorage(name)`` with a
    name that is not UTF-8 crashed the process, and a pipe would block. Raises ValueError when
    OpenCV cannot parse it (its parser raises cv2.error or SystemError on text that is not
    XML/YAML/JSON), OSError when the file cannot be read."""
    import cv2

    text = read_input_file(func, path).decode("utf-8", errors="replace")
    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except (cv2.error, SystemError) as exc:
        raise ValueError(f"{func}: {printable(str(path))} is not an OpenCV XML/YAML/JSON file "
                         f"({type(exc).__name__})") from None
    if not fs.isOpened():
        raise ValueError(f"{func}: cv2.FileStorage cannot read {printable(str(path))}")
    return fs
