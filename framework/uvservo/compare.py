"""``uvservo compare``'s logic, kept at this name for the command line and older imports: see :mod:`uvservo.study.compare`."""

from uvservo.study.compare import PIPELINE_KEY, Variant, assemble, compare, parse_vary, split_values, variants
from uvservo.study.tables import dump_toml

__all__ = ["PIPELINE_KEY", "Variant", "split_values", "parse_vary", "variants", "assemble", "dump_toml", "compare"]
