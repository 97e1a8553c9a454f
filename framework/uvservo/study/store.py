"""A sweep's store: the per-trial files it writes as trials finish, and what a resume may take from them.

Part of :mod:`uvservo.study`. ``OUT/trials/<ID>/summary.json`` holds the
trial's summary and a ``sweep`` entry with the hash of its config; with
records, ``record.npz`` beside it, the two swapped in together. A stored
trial counts as finished only when its summary reads back whole: a JSON
object with the trial's hash, a ``status`` a run ends with (not
``interrupted``) and values of the types a run writes. Anything else (a
hand-edited, truncated or wrong-typed file) is reported and run again.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterable

from uvservo.errors import ConfigError
from uvservo.study.core import Row, json_dumps
from uvservo.study.report import trial_row
from uvservo.study.tables import dump_toml

__all__ = ["SWEEP_ENTRIES", "check_out", "write_methods", "store_trial", "stored_row"]

#: what a sweep writes into its OUT
SWEEP_ENTRIES = frozenset({"trials", "methods", "figures", "reruns", "trials.csv", "summary.md", "summary.json"})


def check_out(out: Path) -> None:
    """Refuse an ``out`` that is not a directory, or holds files that are not a sweep's (a sweep's own resumes)."""
    from uvservo.output import OutputDir

    if out.is_symlink() or (out.exists() and not out.is_dir()):
        OutputDir(out)  # raises the ConfigError that says what is wrong
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"--out {out}: cannot create the directory ({err.strerror or err})") from None
    foreign = sorted(p.name for p in out.iterdir() if p.name not in SWEEP_ENTRIES and not p.name.startswith("."))
    if foreign:
        shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
        raise ConfigError(
            f"--out {out}: holds files that are not a sweep's ({shown}); give a new or empty directory "
            "(a sweep's own directory is resumed)"
        )


def write_methods(sweep, out: Path, methods: Iterable[str]) -> None:
    """``out/methods/<name>.toml``: each method's whole pipeline config, which :meth:`Sweep.command` may name."""
    from uvservo.output import write_file

    for name in methods:
        m = sweep.methods[name]
        text = dump_toml(m.data, f"method '{m.name}' of sweep {sweep.path.name}: the pipeline of every trial but the scenario and seed")
        write_file(out, f"methods/{m.name}.toml", text)


def _savez(arrays):
    import numpy as np

    return lambda f: np.savez_compressed(f, **arrays)


def store_trial(trial, row: Row, config_hash: str, out: Path, criteria, where: str = "trials") -> Row:
    """Write one trial's ``summary.json`` (and ``record.npz``) into ``out/<where>/<ID>``; its row, read back from the text.

    The row is built from the file's text, so a resumed sweep gives the very same row.

    Raises
    ------
    OutputError
        A file that could not be written.
    """
    from uvservo.output import OutputDir, write_file

    summary = dict(row.summary)
    summary["sweep"] = {
        "trial": trial.id,
        "index": trial.index,
        "method": trial.method,
        "scenario": trial.scenario,
        "condition": trial.condition,
        "seed": trial.seed,
        "overrides": trial.overrides(),
        "config_hash": config_hash,
    }
    text = json_dumps(summary, indent=1) + "\n"
    if row.arrays is not None:
        d = OutputDir(out / where / trial.id, overwrite=True)
        with d:
            d.write("record.npz", _savez(row.arrays))
            d.write("summary.json", text)
            d.commit()
    else:
        write_file(out, f"{where}/{trial.id}/summary.json", text)
    return trial_row(trial, json.loads(text), criteria)


def stored_row(trial, path: Path, expected_hash: str, criteria) -> tuple[Row | None, str]:
    """The row of a trial stored at ``path`` by the same config, or None and why not (``""``: nothing stored).

    Never raises on a damaged file: the trial is then run again.
    """
    from uvservo.record import STATUSES

    if not path.exists() and not path.is_symlink():
        return None, ""
    try:
        if path.is_symlink() or not path.is_file():
            return None, f"{path} is not a regular file"
        if path.stat().st_size > 16 * 2**20:
            return None, f"{path} is larger than a trial summary can be"
        summary: Any = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as err:
        return None, f"{path} cannot be read as JSON ({type(err).__name__}: {str(err)[:80]})"
    if not isinstance(summary, dict):
        return None, f"{path} holds a JSON {type(summary).__name__}, not an object"
    stored = summary.get("sweep")
    if not isinstance(stored, dict) or stored.get("config_hash") != expected_hash:
        return None, ""  # another config: the trial is simply run again
    status = summary.get("status")
    if not isinstance(status, str) or status not in STATUSES or status == "interrupted":
        return None, f"{path} has no finished run's 'status' (got {status!r})"
    try:
        return trial_row(trial, summary, criteria), ""
    except (TypeError, ValueError) as err:
        return None, f"{path}: {err}"
