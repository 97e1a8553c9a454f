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

:func:`split_values`, :func:`parse_vary`, :func:`variants` and
:func:`assemble` are pure functions over strings and dicts; :func:`compare`
runs every variant through :func:`uvservo.study.run` on the study executor
and writes ``OUT`` whole (:class:`uvservo.output.OutputDir`):
``variants/NN_<variant>/`` (``summary.json``, ``record.npz`` and the variant's
``config.toml``, which ``uvservo run`` takes as it is), the overlaid figures in
``figures/`` (PNG and SVG) and the table in ``summary.md`` and ``summary.csv``.
"""

from __future__ import annotations

import copy
import itertools
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence, TextIO

from uvservo.config import apply_overrides, parse_config, read_toml
from uvservo.errors import ConfigError
from uvservo.study.core import Interrupted, Job, Row, json_dumps, run_jobs
from uvservo.study.tables import Column, csv_table, dump_toml, escape, markdown_table

__all__ = [
    "PIPELINE_KEY",
    "Variant",
    "COLUMNS",
    "split_values",
    "parse_vary",
    "variants",
    "assemble",
    "compare",
    "summary_page",
    "scenario_text",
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
    if not text:
        raise ConfigError(f"--vary {key}: no values after '='; expected {key}=v1,v2,... (e.g. control.beta=0,0.5)")
    try:
        values = split_values(text)
    except ConfigError as err:
        raise ConfigError(f"--vary {key}: {err}") from None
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


# ---------------------------------------------------------------- running
#: the comparison's table: (header, row column, format)
COLUMNS = (
    Column("variant", "variant"),
    Column("feature / estimator / control", "components"),
    Column("status", "status"),
    Column("converged", "converged", "b"),
    Column("iterations", "iterations", "d"),
    Column("exploration episodes", "explorations", "d"),
    Column("position error (mm)", "position_error_mm", ".3f"),
    Column("rotation error (deg)", "rotation_error_deg", ".4f"),
    Column("camera path (m)", "path_length_m", ".3f"),
    Column("max retreat (mm)", "max_retreat_mm", ".1f"),
    Column("points stayed in view", "points_stayed_in_view", "b"),
    Column("wall time (s)", "wall_time_s", ".2f"),
)
#: the columns of summary.csv
CSV_COLUMNS = (
    "variant", "components", "status", "converged", "iterations", "explorations", "position_error_mm", "rotation_error_deg",
    "path_length_m", "max_retreat_mm", "points_stayed_in_view", "wall_time_s", "reason", "dropped",
)


def _numbers(values) -> str:
    return "[" + ", ".join(f"{float(v):g}" for v in values) + "]"


def scenario_text(rows: Sequence[Row]) -> str:
    """The goal the rows ran (from their resolved configs), in words; "as each variant sets it" when they differ."""
    goals = []
    for r in rows:
        sc = r.config.get("scenario") or {}
        goal = (tuple(sc.get("rotation_deg") or (0, 0, 0)), tuple(sc.get("translation_m") or (0, 0, 0)), sc.get("pivot", "camera"))
        if goal not in goals:
            goals.append(goal)
    if len(goals) != 1:
        return "goal: as each variant sets it (see its config.toml)" if goals else ""
    rot, tr, pivot = goals[0]
    return f"goal: rotation {_numbers(rot)} deg about the {pivot}, translation {_numbers(tr)} m"


def summary_page(rows: Sequence[Row], config: str = "", command: str = "", directories: Sequence[str] = (),
                 interrupted: bool = False) -> str:
    """The comparison as a Markdown page: the goal, the table, the runs that did not converge and the dropped keys."""
    failed = "\n".join(f"- {r.variant}: `{r.status}`: {escape(r.reason)}" for r in rows if not r.converged) or "- none"
    dropped = "\n".join(f"- {r.variant}: {r.dropped}" for r in rows if r.dropped)
    runs = "\n".join(f"- {r.variant}: `{d}/`" for r, d in zip(rows, directories))
    parts = [f"# Comparison on the scenario of `{config}`" if config else "# Comparison", ""]
    if command:
        parts += ["```bash", command, "```", ""]
    goal = scenario_text(rows)
    if goal:
        parts += [goal[0].upper() + goal[1:] + " (as the variants ran it).", ""]
    if interrupted:
        parts += ["**Interrupted**: only the variants below finished; run the command again for the others.", ""]
    parts += [
        "Position and rotation errors are those of the final camera pose against the goal; the camera path is the "
        "length of the camera centre's path; the retreat is how far the camera centre got from the target centroid "
        "beyond the larger of its start and goal distances.",
        "",
        markdown_table(rows, COLUMNS),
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
    overwrite: bool = False,
) -> list[Row]:
    """Run every variant of ``config``; write the records, figures and table into ``out`` whole; the table's rows.

    Parameters
    ----------
    config : path of the base pipeline config (its ``[scenario]`` is every variant's)
    varies : ``--vary`` items, ``KEY=v1,v2,...`` (see the module doc)
    out : results directory; one holding files is refused unless ``overwrite``
    overrides : ``--set`` items applied to every variant (after a pipeline value, before the varied keys)
    adds : ``--add`` items, ``KEY=v1,v2,...``: one more variant per value, not crossed with ``varies``
    workers : variants run side by side in this many processes
    figures : write the overlaid figures (needs matplotlib)
    stream : where progress goes (default standard error)
    command : the command line, quoted in ``summary.md``
    overwrite : replace the contents of an ``out`` that holds files
    Ctrl-C writes the variants that finished (and their table) into ``out``,
    then raises :class:`~uvservo.study.core.Interrupted`; so does a signal
    that came while the final files were written (they are complete).

    Raises
    ------
    ConfigError, RegistryError
        A malformed ``--vary``, a missing or invalid config, a variant whose
        config is invalid, or a refused ``out``: all found before anything runs.
    OutputError
        Files that could not be written (what could be is in place).
    """
    from uvservo.output import OutputDir
    from uvservo.pipeline import Pipeline
    from uvservo.study.execute import Executor, held_signals

    executor = Executor(workers)
    stream = stream or sys.stderr
    out = Path(out)
    todo = variants(varies, adds)
    base = read_toml(config)
    pipelines: dict[str, dict[str, Any]] = {}
    jobs, dropped_by = [], []
    for i, v in enumerate(todo, 1):
        pipe = None
        if v.pipeline is not None:
            pipe = pipelines.setdefault(v.pipeline, read_toml(v.pipeline, f"Pipeline file (--vary {PIPELINE_KEY})"))
        data, dropped = assemble(base, [*overrides, *v.overrides], pipe)
        source = f"variant '{v.label}' of '{config}'"
        # a bad variant fails here, before anything runs
        Pipeline.from_config(parse_config(apply_overrides(data, ["run.progress=false"]), source=source))
        tags = {"variant": v.label, "dropped": ", ".join(dropped), "directory": f"variants/{i:02d}_{v.slug}"}
        jobs.append(Job(data, (), v.label, tags, True, source))
        dropped_by.append(dropped)
    target = OutputDir(out, overwrite)
    with target:
        print(f"comparing {len(jobs)} variant(s) of {config}", file=stream, flush=True)
        rows: list[Row | None] = [None] * len(jobs)

        def on_done(i: int, result: list[Row]) -> None:
            row = rows[i] = result[0]
            d = row.tags["directory"]
            rerun = f"uvservo run {out / d / 'config.toml'}"
            data = apply_overrides(jobs[i].config, ["run.progress=false"])
            target.write(f"{d}/config.toml", dump_toml(data, f"{jobs[i].source}: run it again with '{rerun}'"))
            target.write(f"{d}/record.npz", lambda f: _savez(f, row.arrays))
            target.write(f"{d}/summary.json", json_dumps(row.summary) + "\n")
            note = f" (dropped {row.dropped})" if row.dropped else ""
            print(f"  {row.variant:<44} {row.status} after {row.iterations} iterations ({row.wall_time_s:.1f} s){note}",
                  file=stream, flush=True)

        interrupted = False
        try:
            executor.run(run_jobs, [[job] for job in jobs], on_done)
        except KeyboardInterrupt:
            interrupted = True
        with held_signals() as held:
            done = [r for r in rows if r is not None]
            if figures and done and not interrupted:
                from uvservo.plotting import RunData
                from uvservo.study.figures import compare_figures

                runs = [RunData(r.arrays, r.summary, r.variant) for r in done]
                paths = compare_figures(runs, lambda rel, data: target.write(f"figures/{rel}", data), scenario_text(done))
                print(f"wrote {len(paths)} figure files in {out / 'figures'}", file=stream, flush=True)
            md = summary_page(done, str(config), command, [r.directory for r in done], interrupted)
            target.write("summary.md", md)
            target.write("summary.csv", csv_table(done, CSV_COLUMNS, ("True", "False")))
            for r in done:
                r.arrays = None  # written; the rows returned stay light
            target.commit()
            print(f"wrote {out / 'summary.md'} and {out / 'summary.csv'}", file=stream, flush=True)
    if interrupted or held.received:
        raise Interrupted(len(done), len(jobs), True)
    return done


def _savez(f, arrays) -> None:
    import numpy as np

    np.savez_compressed(f, **arrays)
