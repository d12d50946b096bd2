"""Guidance: path generation, path tracking, the central unit (pre-eminence) and safety (paper §2 b, d)."""
