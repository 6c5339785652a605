"""Camera models: the generic ray-based camera, parametric central models, continuous splines."""

from .camera import Camera
from .generic import KINDS, GenericCamera, PixelGrid
from .parametric import PARAMETRIC_MODELS, KannalaBrandt, KannalaBrandtAxial, PinholeBrown, UnifiedOmni
from .spline import SplineCentral, SplineGrid
from .spline_noncentral import SplineAxial, SplineNoncentral


def load_camera(path):
    """Read any camera file: a :class:`GenericCamera`, a parametric or a spline model, by its ``model``.

    Raises:
        ValueError: an unknown model string, or any error of the model's ``load``.
    """
    from ..io.camera_file import read_camera_file

    model = read_camera_file(path)[0]["model"]
    if isinstance(model, str) and model.startswith("generic-"):
        return GenericCamera.load(path)
    splines = {cls.MODEL: cls for cls in (SplineCentral, SplineNoncentral, SplineAxial)}
    if model in splines:
        return splines[model].load(path)
    if model not in PARAMETRIC_MODELS:
        choices = [f"generic-{k}" for k in KINDS] + list(PARAMETRIC_MODELS) + list(splines)
        raise ValueError(f"load_camera: model must be one of {', '.join(map(repr, choices))}, got {model!r}")
    return PARAMETRIC_MODELS[model].load(path)


__all__ = ["Camera", "GenericCamera", "KINDS", "KannalaBrandt", "KannalaBrandtAxial", "PARAMETRIC_MODELS", "PinholeBrown", "PixelGrid",
           "SplineAxial", "SplineCentral", "SplineGrid", "SplineNoncentral", "UnifiedOmni", "load_camera"]
