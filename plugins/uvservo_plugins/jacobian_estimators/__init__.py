"""Built-in jacobian estimators."""
