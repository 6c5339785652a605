"""File formats: camera files (JSON header + NPZ sidecar), corners files."""

from .camera_file import FORMAT_VERSION, read_camera_file, write_camera_file
from .corners import load_corners, save_corners

__all__ = ["FORMAT_VERSION", "load_corners", "read_camera_file", "save_corners", "write_camera_file"]
