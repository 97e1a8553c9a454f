"""Projective geometry of two and three views, as pure functions over numpy arrays."""
