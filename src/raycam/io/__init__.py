"""File formats: camera files (JSON header + NPZ sidecar), corners files, other tools' corner
files (:mod:`.corner_formats`), the calibration block of a camera file (frame, per-image
poses, rig frames: :mod:`.calibration_file`) and camera exports to OpenCV / COLMAP / mrcal
(:mod:`.export`)."""

from .calibration_file import CameraCalibration, load_calibration, save_calibration
from .camera_file import FORMAT_VERSION, read_camera_file, write_camera_file
from .corners import RigCorners, load_corners, load_rig_corners, save_corners, save_rig_corners
from .export import export_camera, import_camera

__all__ = ["CameraCalibration", "FORMAT_VERSION", "RigCorners", "export_camera", "import_camera", "load_calibration",
           "load_corners", "load_rig_corners", "read_camera_file", "save_calibration", "save_corners",
           "save_rig_corners", "write_camera_file"]
