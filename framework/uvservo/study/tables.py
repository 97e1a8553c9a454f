"""Table cells, Markdown and CSV tables of rows, and TOML text of config mappings: one writer of each.

A table is a sequence of :class:`Column`; a row is anything with a
``get(name)`` (a :class:`~uvservo.study.core.Row`, or a dict).
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from uvservo.errors import ConfigError

__all__ = ["Column", "cell", "markdown_table", "csv_table", "csv_cell", "dump_toml", "escape", "outcome_columns", "failures"]


@dataclass(frozen=True)
class Column:
    """One column: its header, the row's column name, a format and the text of a value not measured.

    ``spec`` is a format spec (``".3f"``, ``"d"``), ``"s"`` for text or
    ``"b"`` for yes / no.
    """

    header: str
    name: str
    spec: str = "s"
    missing: str = "n/a"


def _get(row: Any, name: str) -> Any:
    return row.get(name) if hasattr(row, "get") else getattr(row, name)


def cell(value: Any, spec: str, missing: str = "n/a") -> str:
    """``value`` as a table cell: ``spec`` applied, yes / no for ``"b"``, ``missing`` for None and non-finite numbers."""
    if spec == "b":
        return "yes" if value else "no"
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return missing
    return str(value) if spec == "s" else f"{value:{spec}}"


def escape(text: str) -> str:
    """``text`` safe in a Markdown table cell (its pipes escaped)."""
    return str(text).replace("|", "\\|")


def markdown_table(rows: Sequence[Any], columns: Sequence[Column], status: str | None = "status") -> str:
    """A Markdown table, numbers right-aligned; the ``status`` column in bold where a row did not converge."""
    lines = [
        "| " + " | ".join(escape(c.header) for c in columns) + " |",
        "|" + "|".join("---" if c.spec in ("s", "b") else "---:" for c in columns) + "|",
    ]
    for r in rows:
        cells = []
        for c in columns:
            text = escape(cell(_get(r, c.name), c.spec, c.missing))
            if c.name == status and not _get(r, "converged"):
                text = f"**{text}**"
            cells.append(text)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def csv_cell(value: Any, bools: tuple[str, str] = ("true", "false")) -> str:
    """A CSV field: floats exactly (``repr``), empty for None and non-finite numbers, bools as ``bools``."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return bools[0] if value else bools[1]
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def csv_table(rows: Sequence[Any], names: Sequence[str], bools: tuple[str, str] = ("true", "false")) -> str:
    """The rows as CSV, one column per name, raw values (:func:`csv_cell`)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(names)
    for r in rows:
        writer.writerow([csv_cell(_get(r, n), bools) for n in names])
    return buf.getvalue()


# ---------------------------------------------------------------- TOML
def _toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def _toml_value(value: Any) -> str:
    if value is None:
        return '"none"'  # the config spelling of None
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(value, str):
        # a JSON string is a TOML basic string once DEL is escaped too; other characters are written as they are
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise ConfigError(f"cannot write a {type(value).__name__} ({value!r}) to TOML")


def dump_toml(data: dict[str, Any], header: str = "") -> str:
    """``data`` (top-level keys, then one table per dict) as TOML text that reads back equal.

    Floats are written with ``repr``, so every value reads back exactly;
    None is written as ``"none"``, the config files' spelling of it.
    ``header`` lines are written first as comments.
    """
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    for key, value in data.items():
        if key not in tables:
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for name, table in tables.items():
        lines += ["", f"[{_toml_key(name)}]"]
        lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines).lstrip("\n") + "\n"


#: the table of the example scripts' runs over the paper's experiments (docs/features.md, docs/estimators.md)
def outcome_columns(component_header: str = "component") -> tuple[Column, ...]:
    """Experiment, the component varied, status, iterations, explorations, pose errors, retreat, points left."""
    return (
        Column("experiment", "experiment"),
        Column(component_header, "component"),
        Column("status", "status"),
        Column("iterations", "iterations", "d"),
        Column("explorations", "explorations", "d"),
        Column("position error (mm)", "position_error_mm", ".3f"),
        Column("rotation error (deg)", "rotation_error_deg", ".4f"),
        Column("max retreat (m)", "max_retreat_m", ".3f"),
        Column("points left image", "points_left_image", "b"),
    )


def failures(rows: Sequence[Any], label: str = "experiment", component: str = "component") -> str:
    """A bullet list of the runs that did not converge, with their reasons."""
    return "\n".join(
        f"- {_get(r, label)}, {_get(r, component)}: `{_get(r, 'status')}`: {_get(r, 'reason')}" for r in rows
        if _get(r, "status") != "converged"
    )
