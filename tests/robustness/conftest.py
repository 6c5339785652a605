"""Fixtures of the robustness tests."""

import os

import pytest


@pytest.fixture
def fifo(tmp_path):
    """A named pipe: opening it for reading blocks until a writer comes (the hang). A watchdog
    thread plays the writer should a reader ever open it (a regression): it then closes at
    once, the reader sees an empty file, and the test fails instead of hanging pytest."""
    import errno
    import threading
    import time

    path = tmp_path / "pipe.json"
    os.mkfifo(path)
    done = threading.Event()

    def writer():
        while not done.is_set():
            try:
                os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))  # ENXIO while no reader
            except OSError as exc:
                if exc.errno != errno.ENXIO:
                    return
            time.sleep(0.05)

    threading.Thread(target=writer, daemon=True).start()
    yield path
    done.set()
