"""Multi-view matching tensors on Plücker coordinates (seed section 6, Table 2)."""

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

__all__ = [name for name in dir() if not name.startswith("_")]
