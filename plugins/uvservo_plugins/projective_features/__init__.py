"""Built-in projective features."""
