"""Multi-view matching tensors on Plücker coordinates (seed section 6, Table 2).

Public lines are raycam's ``[d, m]`` (``convention="dm"``, the default); the seed's ``[d, -m]``
is available with ``convention="seed"``. See docs/tensors.md for the derivations and counts.
"""

from .axial import (
    axial_line_subspace,
    central_line_subspace,
    estimate_generalized_essential_axial,
    restrict_tensor,
    restricted_dimension,
    xslit_line_subspace,
)
from .construction import (
    SEED_PLUCKER_PAIRS,
    MatchingTensors,
    central_matching_matrix,
    dm_signs,
    generalized_essential_matrix,
    matching_tensor,
    matching_tensors,
    multilinear_form,
    noncentral_matching_matrix,
    row_count_patterns,
    useful_row_selections,
)
from .estimation import (
    FamilyEstimate,
    GeneralizedEssentialEstimate,
    TensorEstimate,
    design_matrix,
    estimate_generalized_essential,
    estimate_tensor,
    estimate_tensor_family,
    matching_residual,
    relative_pose_from_generalized_essential,
    tensor_residual,
    tensor_subspace,
)
from .trifocal import TRIFOCAL_ROWS, ThreeViewEstimate, estimate_three_view_poses, poses_from_trifocal_tensor

import types as _types

__all__ = [n for n, v in dict(globals()).items() if not n.startswith("_") and not isinstance(v, _types.ModuleType)]
