"""Figures written to disk: :func:`save_figure` and :func:`plot_run` (``uvservo plot``).

Every file goes through :func:`uvservo.output.write_file`: it appears whole
or not at all, and never through a symbolic link.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from uvservo.errors import ConfigError
from uvservo.output import write_file
from uvservo.plotting.data import RunData
from uvservo.plotting.figures import joint_velocity_figure, nu_figure, run_figure

__all__ = ["save_figure", "plot_run"]


def save_figure(fig, directory: str | Path, stem: str, dpi: int = 110) -> list[Path]:
    """Write ``stem.png`` and ``stem.svg`` into ``directory``; returns both paths.

    Raises :class:`~uvservo.errors.OutputError` naming the file that could
    not be written (a full disk, a file-size limit, a link in the way).
    """
    return [
        write_file(directory, f"{stem}.png", lambda f: fig.savefig(f, format="png", dpi=dpi)),
        write_file(directory, f"{stem}.svg", lambda f: fig.savefig(f, format="svg")),
    ]


def _check_out(out: Path, given: bool) -> None:
    """Refuse a figures directory that cannot be made or written, before anything is drawn."""
    how = "--out" if given else "the figures directory (RUN_DIR/figures by default; give --out DIR elsewhere)"
    if out.is_symlink():
        raise ConfigError(f"{how} '{out}' is a symbolic link; give a real directory (uvservo writes no output through a link)")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{how} '{out}' exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"{how} '{out}' cannot be created ({err.strerror or err})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise ConfigError(f"{how} '{out}' is not writable")


def plot_run(run_dir: str | Path, out: str | Path | None = None) -> list[Path]:
    """Every figure of the run in ``run_dir`` into ``out`` (default ``run_dir/figures``).

    Writes ``run`` (the four panels), ``joint_velocities`` and, when nu was
    recorded, ``nu``, each as PNG and SVG.

    Raises
    ------
    ConfigError
        ``run_dir`` holds no readable record, or ``out`` cannot be written.
    OutputError
        A figure could not be written; the figures before it are kept.
    """
    run = RunData.load(run_dir)
    target = Path(out) if out is not None else Path(run_dir) / "figures"
    _check_out(target, out is not None)
    paths = save_figure(run_figure(run), target, "run")
    paths += save_figure(joint_velocity_figure(run), target, "joint_velocities")
    nu = run.arrays.get("nu")
    if nu is not None and np.isfinite(nu).any():
        paths += save_figure(nu_figure([run], [run.label], f"{run.label}: nu (eq. 9) per iteration"), target, "nu")
    return paths
