"""uvservo: uncalibrated visual servoing with projective features."""
__version__ = "0.1.0"
