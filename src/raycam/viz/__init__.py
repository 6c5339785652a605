"""Figures (matplotlib, imported lazily; the ``plot`` extra)."""
