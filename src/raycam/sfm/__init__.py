"""Structure-from-motion with mixed camera types (seed section 7, Figs. 5-6)."""

from .two_view import TwoViewReconstruction, reconstruct_two_view

__all__ = ["TwoViewReconstruction", "reconstruct_two_view"]
