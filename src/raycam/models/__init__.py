"""Camera models: the generic ray-based camera and parametric central models."""

from .generic import KINDS, GenericCamera, PixelGrid
from .parametric import KannalaBrandt, PinholeBrown, UnifiedOmni

__all__ = ["GenericCamera", "KINDS", "KannalaBrandt", "PinholeBrown", "PixelGrid", "UnifiedOmni"]
