"""Structure-from-motion with mixed camera types (seed section 7, Figs. 5-6)."""
