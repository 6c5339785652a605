"""Ray-traced simulated devices, calibration targets and observation generators.

``device(name, **params)`` builds any device of :data:`DEVICES`; see docs/devices.md.
"""

from .cameras import (
    Catadioptric,
    Device,
    Fisheye,
    NoncentralFisheye,
    Omnivergent,
    Pinhole,
    Pushbroom,
    Rig,
    Row,
    XSlit,
)
from .registry import DEVICES, SEED_DEVICES, device
from .scenes import Observation, intersect_target, observe, project_target_points, random_target_poses
from .targets import Object3D, PlanarGrid, Screen, Target

__all__ = [name for name in dir() if not name.startswith("_")]
