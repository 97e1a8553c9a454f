"""Compare pipelines on one scenario: the logic of ``uvservo compare``.

``uvservo compare CONFIG --vary KEY=v1,v2,... [--vary ...] [--add KEY=v1,...]``
runs the scenario of ``CONFIG`` once per value of ``KEY``, or once per
combination (the cartesian product, the first ``--vary`` outermost) of
several, then once per value of each ``--add`` (not crossed with anything:
the baselines beside the feature types, say):

- ``KEY`` is a dotted config key, ``feature.name``, ``estimator.name``,
  ``control.beta``, ``scenario.rotation_deg``, ...; each value is a TOML value
  as after ``uvservo run --set`` (``0.05``, ``[0,0,90]``, ``robust``), and
  values are split at the commas outside brackets and quotes;
- ``KEY = pipeline`` takes pipeline config files: each value replaces every
  component table and ``[run]`` of ``CONFIG`` by the file's, while the
  ``[scenario]`` of ``CONFIG`` is kept (so that every variant servos to the
  same goal; to compare on a pipeline's own scenario, give that file as
  ``CONFIG``).

Changing a component's name makes its table follow (:func:`assemble`): the
parameters of the table that the new component does not take are dropped,
and reported, so ``--vary estimator.name=broyden`` on a config that sets
``estimator.radius_rad`` runs Broyden with its defaults instead of failing.
Parameters the new component takes are kept.

The two layers: :func:`split_values`, :func:`parse_vary`, :func:`variants`,
:func:`assemble` and :func:`dump_toml` are pure functions over strings and
dicts; :func:`run_variant` runs one, :func:`compare` runs them all and writes
``OUT/variants/NN_<variant>/`` (``summary.json``, ``record.npz`` and the
variant's ``config.toml``, which ``uvservo run`` takes as it is), the
overlaid figures in ``OUT/figures/`` (PNG and SVG) and the table in
``OUT/summary.md`` and ``OUT/summary.csv``.
"""

from __future__ import annotations

import copy
import csv
import io
import itertools
import json
import math
import re
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence, TextIO

import numpy as np

from uvservo.config import apply_overrides, parse_config, read_toml, tomllib
from uvservo.errors import ConfigError
from uvservo.plotting import equal_axes_3d, new_figure

__all__ = [
    "PIPELINE_KEY",
    "Variant",
    "Row",
    "split_values",
    "parse_vary",
    "variants",
    "read_toml",
    "assemble",
    "dump_toml",
    "run_variant",
    "compare",
    "markdown_table",
    "csv_table",
    "relative_feature_error",
    "image_error_px",
    "feature_error_figure",
    "image_error_figure",
    "camera_path_figure",
    "image_paths_figure",
    "write_figures",
]

#: the ``--vary`` key whose values are whole pipeline config files
PIPELINE_KEY = "pipeline"

_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*(\.[A-Za-z_][A-Za-z0-9_-]*)+$")


# ---------------------------------------------------------------- variants
def split_values(text: str) -> list[str]:
    """Split ``text`` at the commas outside brackets, braces and quotes.

    ``"0,0.05,0.5"`` gives three values, ``"[0,0,90],[0,0,170]"`` two, and
    ``"'a,b',c"`` two. Surrounding spaces are stripped.

    Raises
    ------
    ConfigError
        Unbalanced brackets or quotes, or an empty value.
    """
    out, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
            if depth < 0:
                raise ConfigError(f"unbalanced '{ch}' in values '{text}'")
        elif ch == "," and depth == 0:
            out.append(text[start:i].strip())
            start = i + 1
    if quote or depth:
        raise ConfigError(f"unclosed {'quote' if quote else 'bracket'} in values '{text}'")
    out.append(text[start:].strip())
    if any(not v for v in out):
        raise ConfigError(f"empty value in '{text}': expected comma-separated values such as 0,0.05,0.5")
    return out


def parse_vary(item: str) -> tuple[str, list[str]]:
    """``"KEY=v1,v2"`` as ``(KEY, [v1, v2])``.

    Raises
    ------
    ConfigError
        No ``=``, a key that is neither ``pipeline`` nor ``table.key``, or a
        value given twice.
    """
    if "=" not in item:
        raise ConfigError(f"--vary expects KEY=v1,v2,..., e.g. feature.name=trifocal,image-points; got '{item}'")
    key, text = (p.strip() for p in item.split("=", 1))
    if key != PIPELINE_KEY and not _KEY.match(key):
        raise ConfigError(
            f"--vary {item}: the key must be a dotted config key such as feature.name or control.beta, "
            f"or '{PIPELINE_KEY}' for whole pipeline files; got '{key}'"
        )
    values = split_values(text)
    repeated = sorted({v for v in values if values.count(v) > 1})
    if repeated:
        raise ConfigError(f"--vary {key}: value(s) given twice: {', '.join(repeated)}")
    return key, values


@dataclass(frozen=True)
class Variant:
    """One run of a comparison.

    Attributes
    ----------
    label : str
        What it varies, ``"feature.name=trifocal, control.beta=0.5"``; a
        pipeline file is named by its stem.
    pipeline : str or None
        A pipeline config file replacing the base's components and ``[run]``.
    overrides : tuple of str
        ``--set`` items, applied after the pipeline.
    """

    label: str
    pipeline: str | None = None
    overrides: tuple[str, ...] = ()

    @property
    def slug(self) -> str:
        """The label as a file name: ``feature.name-trifocal_control.beta-0.5``."""
        text = self.label.replace(", ", "_").replace("=", "-")
        return re.sub(r"[^A-Za-z0-9_.+-]+", "_", text).strip("_") or "variant"


def _variant(pairs: Sequence[tuple[str, str]]) -> Variant:
    pipeline, overrides, parts = None, [], []
    for key, value in pairs:
        if key == PIPELINE_KEY:
            pipeline = value
            parts.append(f"{PIPELINE_KEY}={Path(value).stem}")
        else:
            overrides.append(f"{key}={value}")
            parts.append(f"{key}={value}")
    return Variant(", ".join(parts), pipeline, tuple(overrides))


def variants(varies: Sequence[str], adds: Sequence[str] = ()) -> list[Variant]:
    """Every combination of the ``--vary`` items (the first one outermost), then one variant per ``--add`` value.

    ``--add`` values are not crossed with anything: ``--vary
    feature.name=trifocal,image-points --add pipeline=ibvs.toml`` gives three
    variants, the two features and the pipeline file as it is.

    Raises
    ------
    ConfigError
        A malformed item (:func:`parse_vary`), no item at all, a key varied
        twice, or the same variant twice.
    """
    if not varies and not adds:
        raise ConfigError("compare needs at least one --vary KEY=v1,v2,... (e.g. --vary feature.name=trifocal,image-points)")
    parsed = [parse_vary(v) for v in varies]
    keys = [k for k, _ in parsed]
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        raise ConfigError(f"--vary {twice[0]} is given twice; give its values once, comma-separated")
    out = [_variant(list(zip(keys, combo))) for combo in itertools.product(*(values for _, values in parsed))] if parsed else []
    for item in adds:
        key, values = parse_vary(item)
        out += [_variant([(key, v)]) for v in values]
    labels = [v.label for v in out]
    same = sorted({label for label in labels if labels.count(label) > 1})
    if same:
        raise ConfigError(f"the variant '{same[0]}' is asked for twice (by --vary and --add)")
    return out


# ---------------------------------------------------------------- configs
def assemble(
    base: dict[str, Any],
    overrides: Sequence[str] = (),
    pipeline: dict[str, Any] | None = None,
    registry=None,
) -> tuple[dict[str, Any], list[str]]:
    """The config mapping of a variant, and the keys dropped when a component's name changed.

    Parameters
    ----------
    base : dict
        The base pipeline config, as read from TOML (not modified).
    overrides : sequence of str
        ``--set`` items, ``table.key=value``, applied last.
    pipeline : dict, optional
        A whole pipeline config: its component tables and ``[run]`` replace
        the base's; the base's ``[scenario]`` is kept.
    registry : uvservo.registry.Registry, optional
        Where component names are looked up (default: the installed one).

    Returns
    -------
    data : dict
        The mapping to pass to :func:`uvservo.config.parse_config`.
    dropped : list of str
        ``table.key`` of every parameter dropped because an override renamed
        the table's component to one that does not take it.

    Raises
    ------
    ConfigError, RegistryError
        A malformed override, or a renamed component that does not exist.
    """
    from uvservo.kinds import TABLES

    data = copy.deepcopy(base)
    if pipeline is not None:
        data = {k: copy.deepcopy(v) for k, v in pipeline.items() if k != "scenario"}
        if "scenario" in base:
            data["scenario"] = copy.deepcopy(base["scenario"])
    data = apply_overrides(data, list(overrides))
    set_keys = {item.split("=", 1)[0].strip() for item in overrides}
    dropped: list[str] = []
    for table, kind in TABLES.items():
        if f"{table}.name" not in set_keys or not isinstance(data.get(table), dict):
            continue
        name = data[table].get("name")
        before = (pipeline if pipeline is not None else base).get(table) or {}
        if not isinstance(name, str) or name == before.get("name"):
            continue
        if registry is None:
            from uvservo.registry import default_registry

            registry = default_registry()
        fields = registry.load(kind.kind, name).Config.model_fields
        for key in list(data[table]):
            if key != "name" and key not in fields and f"{table}.{key}" not in set_keys:
                del data[table][key]
                dropped.append(f"{table}.{key}")
    return data, dropped


def _toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def _toml_value(value: Any) -> str:
    if value is None:
        return '"none"'  # the config spelling of None
    if isinstance(value, bool):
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


# ---------------------------------------------------------------- running
@dataclass
class Row:
    """One line of the comparison table (NaN where not measured)."""

    variant: str
    components: str  # feature / estimator / control
    status: str
    converged: bool
    iterations: int
    explorations: int
    position_error_mm: float
    rotation_error_deg: float
    path_length_m: float
    max_retreat_m: float
    points_stayed_in_view: bool
    wall_time_s: float
    reason: str
    dropped: str  # parameters dropped when a component's name changed


def _number(value) -> float:
    return float("nan") if value is None else float(value)


def run_variant(data: dict[str, Any], directory: str | Path, source: str = "variant") -> dict[str, Any]:
    """Run the config mapping ``data`` on its scenario; write ``directory/{summary.json,record.npz,config.toml}``.

    Returns the record's summary with ``wall_time_s`` (s) and
    ``path_length_m`` (camera-centre path, metres) added.
    """
    from uvservo.pipeline import Pipeline
    from uvservo.plotting import path_length_m
    from uvservo.record import _json_default, write_atomic

    data = apply_overrides(data, ["run.progress=false"])
    config = parse_config(data, source=source)
    pipeline = Pipeline.from_config(config)
    t0 = time.perf_counter()
    record = pipeline.run(config.scenario)
    wall = time.perf_counter() - t0
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    summary = record.summary()
    summary["wall_time_s"] = wall
    summary["path_length_m"] = path_length_m(np.asarray(record.T_world_cam).reshape(-1, 4, 4))
    arrays = record.arrays()
    text = json.dumps(summary, indent=2, default=_json_default) + "\n"
    write_atomic(d / "config.toml", lambda f: f.write(dump_toml(data, f"{source}: run it again with 'uvservo run {d / 'config.toml'}'").encode()))
    write_atomic(d / "record.npz", lambda f: np.savez_compressed(f, **arrays))
    write_atomic(d / "summary.json", lambda f: f.write(text.encode()))
    return summary


def _row(variant: Variant, summary: dict[str, Any], dropped: Sequence[str]) -> Row:
    cfg = summary.get("config") or {}
    names = " / ".join(str((cfg.get(t) or {}).get("name", "?")) for t in ("feature", "estimator", "control"))
    return Row(
        variant=variant.label,
        components=names,
        status=summary.get("status", ""),
        converged=bool(summary.get("converged")),
        iterations=int(summary.get("iterations", 0)),
        explorations=int(summary.get("explorations", 0)),
        position_error_mm=1e3 * _number(summary.get("final_position_error_m")),
        rotation_error_deg=_number(summary.get("final_rotation_error_deg")),
        path_length_m=_number(summary.get("path_length_m")),
        max_retreat_m=_number(summary.get("max_retreat_m")),
        points_stayed_in_view=not summary.get("points_left_image", False),
        wall_time_s=_number(summary.get("wall_time_s")),
        reason=summary.get("reason", ""),
        dropped=", ".join(dropped),
    )


def _job(data: dict[str, Any], directory: str, source: str) -> dict[str, Any]:
    return run_variant(data, directory, source)


def compare(
    config: str | Path,
    varies: Sequence[str],
    out: str | Path,
    overrides: Sequence[str] = (),
    adds: Sequence[str] = (),
    workers: int = 1,
    figures: bool = True,
    stream: TextIO | None = None,
    command: str = "",
) -> list[Row]:
    """Run every variant of ``config``; write the records, figures and table into ``out``; the table's rows.

    Parameters
    ----------
    config : path of the base pipeline config (its ``[scenario]`` is every variant's)
    varies : ``--vary`` items, ``KEY=v1,v2,...`` (see the module doc)
    out : results directory
    overrides : ``--set`` items applied to every variant (after a pipeline value, before the varied keys)
    adds : ``--add`` items, ``KEY=v1,v2,...``: one more variant per value, not crossed with ``varies``
    workers : variants run side by side in this many processes
    figures : write the overlaid figures (needs matplotlib)
    stream : where progress goes (default standard error)
    command : the command line, quoted in ``summary.md``

    Raises
    ------
    ConfigError, RegistryError
        A malformed ``--vary``, a missing or invalid config, or a variant
        whose config is invalid: all found before anything runs.
    """
    from uvservo.pipeline import Pipeline
    from uvservo.record import write_atomic

    if workers < 1:
        raise ConfigError(f"--workers takes a number of processes >= 1; got {workers}")
    stream = stream or sys.stderr
    out = Path(out)
    todo = variants(varies, adds)
    base = read_toml(config)
    pipelines: dict[str, dict[str, Any]] = {}
    jobs = []
    for i, v in enumerate(todo, 1):
        pipe = None
        if v.pipeline is not None:
            pipe = pipelines.setdefault(v.pipeline, read_toml(v.pipeline, f"Pipeline file (--vary {PIPELINE_KEY})"))
        data, dropped = assemble(base, [*overrides, *v.overrides], pipe)
        source = f"variant '{v.label}' of '{config}'"
        # a bad variant fails here, before anything runs
        Pipeline.from_config(parse_config(apply_overrides(data, ["run.progress=false"]), source=source))
        jobs.append((v, data, dropped, out / "variants" / f"{i:02d}_{v.slug}", source))
    print(f"comparing {len(jobs)} variant(s) of {config}", file=stream, flush=True)
    summaries: list[dict[str, Any]] = [None] * len(jobs)  # type: ignore[list-item]

    def report(i: int, summary: dict[str, Any]) -> None:
        if summary.get("status") == "interrupted":  # Ctrl-C: the loop kept the record; the comparison stops here
            raise KeyboardInterrupt
        summaries[i] = summary
        v, _, dropped, _, _ = jobs[i]
        note = f" (dropped {', '.join(dropped)})" if dropped else ""
        print(
            f"  {v.label:<44} {summary.get('status')} after {summary.get('iterations')} iterations "
            f"({summary.get('wall_time_s', float('nan')):.1f} s){note}",
            file=stream,
            flush=True,
        )

    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
            futures = [pool.submit(_job, data, str(d), source) for _, data, _, d, source in jobs]
            for i, future in enumerate(futures):
                report(i, future.result())
    else:
        for i, (_, data, _, d, source) in enumerate(jobs):
            report(i, run_variant(data, d, source))
    rows = [_row(v, s, dropped) for (v, _, dropped, _, _), s in zip(jobs, summaries)]
    if figures:
        from uvservo.plotting import RunData

        runs = [RunData.load(d, v.label) for v, _, _, d, _ in jobs]
        paths = write_figures(runs, out / "figures", _scenario_text(base))
        print(f"wrote {len(paths)} figure files in {out / 'figures'}", file=stream, flush=True)
    md = markdown_table(rows, str(config), command, [str(d.relative_to(out)) for *_, d, _ in jobs])
    write_atomic(out / "summary.md", lambda f: f.write(md.encode()))
    write_atomic(out / "summary.csv", lambda f: f.write(csv_table(rows).encode()))
    print(f"wrote {out / 'summary.md'} and {out / 'summary.csv'}", file=stream, flush=True)
    return rows


def _scenario_text(base: dict[str, Any]) -> str:
    sc = base.get("scenario") or {}
    rot, tr = sc.get("rotation_deg", [0, 0, 0]), sc.get("translation_m", [0, 0, 0])
    return f"goal: rotation {list(rot)} deg about the {sc.get('pivot', 'camera')}, translation {list(tr)} m"


# ---------------------------------------------------------------- tables
#: (header, Row attribute, format)
_COLUMNS = (
    ("variant", "variant", "s"),
    ("feature / estimator / control", "components", "s"),
    ("status", "status", "s"),
    ("converged", "converged", "b"),
    ("iterations", "iterations", "d"),
    ("exploration episodes", "explorations", "d"),
    ("position error (mm)", "position_error_mm", ".3f"),
    ("rotation error (deg)", "rotation_error_deg", ".4f"),
    ("camera path (m)", "path_length_m", ".3f"),
    ("max retreat (m)", "max_retreat_m", ".3f"),
    ("points stayed in view", "points_stayed_in_view", "b"),
    ("wall time (s)", "wall_time_s", ".2f"),
)


def _cell(value, spec: str) -> str:
    if spec == "b":
        return "yes" if value else "no"
    if isinstance(value, float) and not math.isfinite(value):
        return "n/a"
    return str(value) if spec == "s" else f"{value:{spec}}"


def markdown_table(rows: Sequence[Row], config: str = "", command: str = "", directories: Sequence[str] = ()) -> str:
    """The comparison as a Markdown page: the table, then the runs that did not converge and the dropped keys."""
    head = "| " + " | ".join(h for h, _, _ in _COLUMNS) + " |"
    rule = "|" + "|".join("---" if spec in ("s", "b") else "---:" for _, _, spec in _COLUMNS) + "|"
    lines = [head, rule]
    for r in rows:
        cells = [_cell(getattr(r, attr), spec).replace("|", "\\|") for _, attr, spec in _COLUMNS]
        if not r.converged:
            cells[2] = f"**{cells[2]}**"
        lines.append("| " + " | ".join(cells) + " |")
    failed = "\n".join(f"- {r.variant}: `{r.status}`: {r.reason}" for r in rows if not r.converged) or "- none"
    dropped = "\n".join(f"- {r.variant}: {r.dropped}" for r in rows if r.dropped)
    runs = "\n".join(f"- {r.variant}: `{d}/`" for r, d in zip(rows, directories))
    parts = [f"# Comparison on the scenario of `{config}`" if config else "# Comparison", ""]
    if command:
        parts += ["```bash", command, "```", ""]
    parts += [
        "Position and rotation errors are those of the final camera pose against the goal; the camera path is the "
        "length of the camera centre's path; the retreat is how far the camera centre got from the target centroid "
        "beyond the larger of its start and goal distances.",
        "",
        *lines,
        "",
        "Runs that did not converge:",
        "",
        failed,
    ]
    if dropped:
        parts += ["", "Parameters dropped because the component named does not take them:", "", dropped]
    if runs:
        parts += ["", "Records (`uvservo plot DIR` draws one; `uvservo run DIR/config.toml` runs it again):", "", runs]
    return "\n".join(parts) + "\n"


def csv_table(rows: Sequence[Row]) -> str:
    """The comparison as CSV, one row per variant, raw numbers (empty where not measured)."""
    buf = io.StringIO()
    fields = list(Row.__dataclass_fields__)
    writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(r).items()})
    return buf.getvalue()


# ---------------------------------------------------------------- figures
def relative_feature_error(error: np.ndarray) -> np.ndarray:
    """``|s_k - s*| / |s_0 - s*|`` per step, ``(K,)`` unitless, from ``error (K, M)``; comparable across features."""
    e = np.asarray(error, dtype=float)
    if e.ndim != 2 or len(e) == 0:
        return np.empty(0)
    norm = np.linalg.norm(e, axis=1)
    return norm / norm[0] if norm[0] > 0 else norm


def image_error_px(points: np.ndarray, points_desired: np.ndarray) -> np.ndarray:
    """Largest distance of a point from its desired position per step, ``(K,)`` px (NaN where a point is missing).

    Parameters
    ----------
    points : (K, N, 2) image points per step, px
    points_desired : (N, 2) desired image points, px
    """
    p, pd = np.asarray(points, dtype=float), np.asarray(points_desired, dtype=float)
    if p.ndim != 3 or len(p) == 0 or pd.shape != p.shape[1:]:
        return np.empty(0)
    return np.max(np.linalg.norm(p - pd, axis=2), axis=1)


def _tag(run) -> str:
    status = run.summary.get("status", "")
    return run.label if status == "converged" else f"{run.label} ({status})"


def _legend_rows(n: int) -> int:
    return -(-n // 2)


def _bottom_legend(fig, ax, height_in: float, entries: int) -> None:
    """The legend in two columns under the axes, whatever the labels' length."""
    ax.legend(fontsize=8, ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.1 - 0.5 / height_in), frameon=False)


def _log_lines(runs, values, title: str, ylabel: str):
    rows = _legend_rows(len(runs))
    height = 5.0 + 0.22 * rows
    fig = new_figure(9.0, height, left=0.09, right=0.97, bottom=(0.9 + 0.22 * rows) / height, top=1.0 - 0.75 / height)
    ax = fig.add_subplot(1, 1, 1)
    for i, (run, y) in enumerate(zip(runs, values)):
        ok = np.isfinite(y) & (y > 0)
        if ok.any():
            ax.semilogy(np.arange(len(y))[ok], y[ok], color=f"C{i % 10}", lw=1.4, label=_tag(run))
        else:
            ax.plot([], [], color=f"C{i % 10}", lw=1.4, label=f"{_tag(run)}: no steps")
    ax.set_xlabel("iteration k")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=11)
    ax.grid(True, which="major", alpha=0.3)
    _bottom_legend(fig, ax, height, len(runs))
    return fig


def feature_error_figure(runs, title: str = ""):
    """Relative feature error per iteration, log scale, one line per run (``runs``: :class:`uvservo.plotting.RunData`)."""
    values = [relative_feature_error(r.arrays.get("error", np.empty((0, 0)))) for r in runs]
    return _log_lines(
        runs,
        values,
        title or "feature error per iteration, relative to its initial value",
        "|s - s*| / |s0 - s*| (unitless)",
    )


def image_error_figure(runs, title: str = ""):
    """Largest image distance of a point from its goal per iteration (px), log scale, one line per run."""
    values = [image_error_px(r.arrays.get("points", np.empty((0, 0, 2))), r.arrays.get("points_desired", np.empty((0, 2)))) for r in runs]
    return _log_lines(runs, values, title or "image error per iteration", "max point distance to its goal (px)")


def camera_path_figure(runs, title: str = ""):
    """The camera-centre paths in 3-D (world frame, metres), the start, the goal(s) and the target points."""
    rows = _legend_rows(len(runs) + 3)
    height = 7.5 + 0.22 * rows
    fig = new_figure(8.0, height, left=0.0, right=0.95, bottom=(0.3 + 0.22 * rows) / height, top=1.0 - 0.6 / height)
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    pts = []
    goals: list[np.ndarray] = []
    target = None
    for i, run in enumerate(runs):
        T = run.arrays.get("true_T_world_cam")
        if T is None or len(T) == 0:
            ax.plot([], [], [], color=f"C{i % 10}", label=f"{_tag(run)}: no steps")
            continue
        c = T[:, :3, 3]
        ax.plot(c[:, 0], c[:, 1], c[:, 2], color=f"C{i % 10}", lw=1.3, label=_tag(run))
        ax.scatter(*c[-1], color=f"C{i % 10}", marker="x", s=30)
        pts.append(c)
        Td = run.arrays.get("true_T_world_cam_desired")
        if Td is not None and Td.shape == (4, 4) and not any(np.allclose(Td[:3, 3], g) for g in goals):
            goals.append(Td[:3, 3])
        tw = run.arrays.get("true_target_world")
        if target is None and tw is not None and len(tw):
            target = tw
    note = ""
    if pts:
        start = pts[0][0]
        ax.scatter(*start, color="k", marker="o", s=40, label="start")
        for j, g in enumerate(goals):
            ax.scatter(*g, color="k", marker="*", s=90, label="goal" if j == 0 else None)
        cams = np.vstack([*pts, *goals])
        # the target is drawn when it does not shrink the paths to a speck
        if target is not None and np.ptp(np.vstack([cams, target]), axis=0).max() < 2.0 * max(np.ptp(cams, axis=0).max(), 1e-3):
            ax.scatter(target[:, 0], target[:, 1], target[:, 2], color="tab:green", s=12, depthshade=False, label="target points")
            cams = np.vstack([cams, target])
        elif target is not None:
            note = " (target out of the box)"
        equal_axes_3d(ax, cams)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title((title or "camera centre paths (world frame); x marks where each run ended") + note, fontsize=11)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, ncol=2, loc="lower center", frameon=False)
    return fig


def image_paths_figure(runs, title: str = ""):
    """The image paths of the points, one panel per run (pixels, v down), initial and desired points marked."""
    from uvservo.plotting import image_panel

    n = max(1, len(runs))
    cols = min(3, n)
    rows = -(-n // cols)
    fig = new_figure(4.6 * cols + 0.6, 4.6 * rows + 0.8, left=0.06, right=0.98, bottom=0.06, top=0.9, wspace=0.3, hspace=0.35)
    for i, run in enumerate(runs):
        image_panel(fig.add_subplot(rows, cols, i + 1), run, title=_tag(run))
    fig.suptitle(title or "image paths of the target points", fontsize=12)
    return fig


def write_figures(runs, directory: str | Path, subtitle: str = "") -> list[Path]:
    """The four overlaid figures of ``runs`` as PNG and SVG in ``directory``; the paths written.

    ``feature_error``, ``image_error``, ``camera_paths``, ``image_paths``.
    """
    from uvservo.plotting import save_figure

    sub = f"\n{subtitle}" if subtitle else ""
    paths = save_figure(feature_error_figure(runs, f"feature error per iteration, relative to its initial value{sub}"), directory, "feature_error")
    paths += save_figure(image_error_figure(runs, f"image error per iteration{sub}"), directory, "image_error")
    paths += save_figure(camera_path_figure(runs, f"camera centre paths (world frame); x: where each run ended{sub}"), directory, "camera_paths")
    paths += save_figure(image_paths_figure(runs, f"image paths of the target points{sub}"), directory, "image_paths")
    return paths
