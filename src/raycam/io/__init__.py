"""File formats: camera files (JSON header + NPZ sidecar)."""

from .camera_file import FORMAT_VERSION, read_camera_file, write_camera_file

__all__ = ["FORMAT_VERSION", "read_camera_file", "write_camera_file"]
