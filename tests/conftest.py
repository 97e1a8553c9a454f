"""Test-suite settings: property tests are derandomized, so every run checks the same examples."""

from hypothesis import settings

settings.register_profile("uvservo", derandomize=True, print_blob=True)
settings.load_profile("uvservo")
