"""The ``uvservo`` command line.

Exit codes (docs/reliability.md gives them for every command):

- 0: ``run`` converged (``list``, ``describe``, ``plot``: done);
- 1: the run ended without converging (its status says why), or was
  interrupted (SIGINT, SIGTERM or SIGHUP);
- 2: a bad config, file or usage, refused before anything runs (the
  message names the key or the file and what was expected);
- 3: a component raised an unexpected error (status ``component_error``;
  the record is kept, the traceback printed and written to ``log.txt``);
- 4: results could not all be written (a full disk, a file-size limit, a
  link in the way); what could be written is kept, and 4 wins over 0, 1, 3.

Signals: the first SIGINT, SIGTERM or SIGHUP interrupts the run, which stops
the robot and ends as ``interrupted`` with its record. Signals that arrive
after the run ended (while its results are written, or later) are reported
on standard error and do not change the exit code: the results are always
complete. This module imports only the standard library at import time, so
that a Ctrl-C while the command starts prints one line, not a traceback.
"""

from __future__ import annotations

import os
import sys

import _signal  # the C module, loaded with the interpreter: ``signal`` itself imports enum, slow to load

#: the first signal that arrived while the console script imported this module (None: none did)
_EARLY: int | None = None


def _early(signum, frame) -> None:
    global _EARLY
    _EARLY = _EARLY or signum


# Run as the console script (or ``python -m uvservo.cli``), a Ctrl-C during the imports below is noted here
# and main() ends with one line; imported as a library, signals are left alone.
if __name__ == "__main__" or os.path.basename(sys.argv[0] if sys.argv else "") == "uvservo":
    for _name in ("SIGINT", "SIGTERM", "SIGHUP"):
        if hasattr(_signal, _name):
            _signal.signal(getattr(_signal, _name), _early)

import argparse  # noqa: E402  (after the handlers: these imports are most of the start-up time)
import shlex  # noqa: E402
import signal  # noqa: E402
from pathlib import Path  # noqa: E402

__all__ = ["main", "build_parser"]

EXIT_CONVERGED, EXIT_NOT_CONVERGED, EXIT_USAGE, EXIT_COMPONENT_ERROR = 0, 1, 2, 3
#: the same as :data:`uvservo.output.EXIT_OUTPUT_ERROR`
EXIT_OUTPUT_ERROR = 4
#: every exit code a command returns
EXIT_CODES = (EXIT_CONVERGED, EXIT_NOT_CONVERGED, EXIT_USAGE, EXIT_COMPONENT_ERROR, EXIT_OUTPUT_ERROR)

#: the signals that interrupt a command: Ctrl-C, kill, a closed terminal
_SIGNALS = tuple(s for s in (getattr(signal, n, None) for n in ("SIGINT", "SIGTERM", "SIGHUP")) if s is not None)


def _say(text: str = "", err: bool = False) -> None:
    """Print a line; a stream that is gone (a closed terminal, a closed pipe) is dropped, not raised."""
    stream = sys.stderr if err else sys.stdout
    try:
        print(text, file=stream, flush=True)
    except (OSError, ValueError):
        _silence(stream)


def _silence(stream) -> None:
    try:
        fd = stream.fileno()
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, fd)  # Python's own flush at exit then writes nowhere instead of failing
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


def _cmd_list(args, interrupts) -> int:
    from uvservo.kinds import KINDS
    from uvservo.registry import list_components

    comps = list_components()
    for kind in KINDS:
        _say(f"{kind.kind}:")
        for entry in comps[kind.kind]:
            _say(f"  {entry.name:<16} {entry.value:<64} [{entry.distribution}]")
        if not comps[kind.kind]:
            _say("  (none)")
    return EXIT_CONVERGED


def _type_name(annotation) -> str:
    """A readable type: Literal choices spelt out, ``X | None`` kept."""
    from types import UnionType
    from typing import Literal, Union, get_args, get_origin

    origin, args = get_origin(annotation), get_args(annotation)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin in (Union, UnionType):
        return " | ".join(_type_name(a) for a in args)
    if annotation is type(None):
        return "None"
    if origin is not None and args:
        return str(annotation).replace("typing.", "")
    return getattr(annotation, "__name__", None) or str(annotation).replace("typing.", "")


def _constraints(field) -> str:
    out = []
    for m in field.metadata:
        for name, symbol in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
            value = getattr(m, name, None)
            if value is not None:
                out.append(f"{symbol} {value}")
        pattern = getattr(m, "pattern", None)
        if pattern:
            choices = pattern.strip("^$").strip("()").split("|")
            out.append("one of " + ", ".join(repr(c) for c in choices))
    return ", ".join(out)


def _describe_model(model) -> None:
    for name, field in model.model_fields.items():
        kind = _type_name(field.annotation)
        default = "required" if field.is_required() else repr(field.default)
        _say(f"  {name:<28} {kind:<24} default {default}")
        extra = [c for c in (_constraints(field),) if c]
        alias = field.validation_alias
        names = [a for a in getattr(alias, "choices", [alias] if isinstance(alias, str) else []) if a != name]
        if names:
            extra.append("also accepted as " + ", ".join(f"'{a}'" for a in names))
        if field.description or extra:
            _say(f"      {'; '.join(p for p in (field.description, *extra) if p)}")


def _cmd_describe(args, interrupts) -> int:
    from uvservo.config import RunConfig, ScenarioConfig
    from uvservo.errors import ConfigError
    from uvservo.registry import default_registry

    if args.name is None:
        tables = {"run": RunConfig, "scenario": ScenarioConfig}
        if args.kind not in tables:
            raise ConfigError(
                f"describe takes a kind and a name (e.g. 'describe jacobian_estimators least-squares') "
                f"or one of {', '.join(tables)}; got '{args.kind}'"
            )
        _say(f"[{args.kind}]")
        _describe_model(tables[args.kind])
        return 0
    cls = default_registry().load(args.kind, args.name)
    _say(f"{args.name}: {cls.__module__}.{cls.__qualname__}")
    doc = (cls.__doc__ or "").strip().splitlines()
    if doc:
        _say(f"  {doc[0]}")
    _describe_model(cls.Config)
    return 0


def _fmt(value, unit="", spec=".4g", scale=1.0):
    return "n/a" if value is None else f"{value * scale:{spec}}{unit}"


class _Witness:
    """Observer keeping a reference to the run's record, so that a record is never lost once a step ran."""

    def __init__(self):
        self.record = None
        self.steps = 0

    def __call__(self, k, servo, world, record) -> None:
        self.record, self.steps = record, k + 1


def _recover(witness: _Witness):
    """The record of a run a signal cut short outside the loop's own handling (None when no step ran)."""
    record = witness.record
    if record is None:
        return None
    was = f"{record.status}: {record.reason}" if record.reason else str(record.status)
    record.status = "interrupted"
    record.reason = f"interrupted by the user while the run was ending (it had ended as {was})"
    return record


def _cmd_run(args, interrupts) -> int:
    from uvservo.config import load_config
    from uvservo.errors import ConfigError
    from uvservo.output import OutputDir

    interrupts.phase = "setup"
    config = load_config(args.config, args.set)
    if args.save_images is not None:
        if args.out is None:
            raise ConfigError("--save-images writes into the run's directory: give --out DIR too")
        if args.save_images < 1:
            raise ConfigError(f"--save-images takes the number of steps between images, >= 1; got {args.save_images}")
    if args.overwrite and args.out is None:
        raise ConfigError("--overwrite replaces the contents of --out DIR: give --out DIR too")
    if args.overwrite:
        _check_replaceable(Path(args.out))
    output = OutputDir(args.out, overwrite=args.overwrite) if args.out else None
    try:
        return _run(args, config, output, interrupts)
    finally:
        if output is not None and not output.committed:
            output.discard()


#: what ``uvservo run --out`` and ``uvservo plot`` put in a run's directory
_RUN_FILES = frozenset({"summary.json", "record.npz", "log.txt", "images", "figures"})


def _check_replaceable(out: Path) -> None:
    """``--overwrite`` replaces an earlier run's directory, never one that holds anything else (a home, a project)."""
    from uvservo.errors import ConfigError

    try:
        held = {p.name for p in out.iterdir()} if out.is_dir() and not out.is_symlink() else set()
    except OSError as err:
        raise ConfigError(f"--out {out}: cannot be listed ({err.strerror or err})") from None
    others = sorted(held - _RUN_FILES)
    if others:
        shown = ", ".join(others[:5]) + (", ..." if len(others) > 5 else "")
        raise ConfigError(
            f"--out {out}: --overwrite replaces only an earlier run's directory ({', '.join(sorted(_RUN_FILES))}), "
            f"and this one also holds {shown}; give a new directory"
        )


def _run(args, config, output, interrupts) -> int:
    from uvservo.errors import OutputError
    from uvservo.kinds import KINDS
    from uvservo.pipeline import Pipeline
    from uvservo.record import json_dumps

    witness = _Witness()
    observers = [witness]
    saver = None
    if args.save_images is not None:
        from uvservo.images import ImageSaver

        saver = ImageSaver(output.path("images", directory=True), args.save_images,
                           write=lambda name, data: output.write(f"images/{name}", data))
        observers.append(saver)
    _say(f"uvservo run {args.config}")
    for item in args.set:
        _say(f"  --set           {item if item.isprintable() else repr(item)}")
    interrupts.phase = "setup"
    pipeline = Pipeline.from_config(config)
    interrupts.phase = "running"
    try:
        record = pipeline.run(config.scenario, observers=observers)
    except KeyboardInterrupt:
        record = _recover(witness)
        if record is None:
            raise
    interrupts.hold()  # a signal from here on is noted: the results are written whole
    interrupts.phase = "writing"
    summary = record.summary()
    images = []
    failure = None
    if output is not None:
        import numpy as np

        output.write("summary.json", json_dumps(summary) + "\n")
        if record.status == "component_error" and record.traceback:
            output.write("log.txt", record.traceback)
        output.write("record.npz", lambda f: np.savez_compressed(f, **record.arrays()))
        if saver is not None:
            images = saver.finish()
            if saver.skipped:
                output.failed.append(f"images/ ({saver.skipped} later image(s) not attempted after the first failure)")
        try:
            output.commit()
        except OutputError as err:
            failure = err
        except OSError as err:  # the swap itself failed: the staged files stay beside the target
            failure = OutputError(f"could not put the results in place at {output.target}: {err.strerror or err}; "
                                  f"they are in {output.staging}", [str(output.target)])
    interrupts.phase = "done"
    names = ", ".join(f"{k.table}={pipeline.names.get(k.table, '?')}" for k in KINDS)
    _say(f"  pipeline        {names}")
    _say(f"  status          {summary['status']}  ({summary['reason']})")
    _say(
        f"  iterations      {summary['iterations']}  (exploration episodes: {summary['explorations']}, "
        f"exploratory travel {summary['exploratory_travel_rad']:.3g} rad)"
    )
    _say(f"  feature error   {_fmt(summary['final_feature_error'], spec='.3e')}")
    _say(f"  image error     {_fmt(summary.get('final_image_error_px'), ' px', '.3g')}  (largest of any point, "
         "at the last step; the progress line shows the last step it drew)")
    _say(f"  position error  {_fmt(summary.get('final_position_error_m'), ' mm', scale=1e3)}")
    _say(f"  rotation error  {_fmt(summary.get('final_rotation_error_deg'), ' deg')}")
    _say(f"  max retreat     {_fmt(summary.get('max_retreat_m'), ' mm', scale=1e3)}")
    _say(f"  points left     {'yes' if summary['points_left_image'] else 'no'}")
    if "final_jacobian_error_nu" in summary:
        _say(f"  final nu        {_fmt(summary['final_jacobian_error_nu'])}  (eq. 9, ||J_R - J||_F at the last command)")
    _say(f"  step time       {_fmt(summary['mean_step_time_s'], ' ms', scale=1e3)} (mean)")
    if output is not None and output.committed:
        written = [n for n in ("summary.json", "record.npz", "log.txt") if (output.target / n).is_file()]
        _say(f"  wrote           {', '.join(str(output.target / n) for n in written) or 'nothing'}")
        kept = [p for p in images if (output.target / "images" / p.name).is_file()]
        if kept:
            _say(f"  images          {len(kept)} in {output.target / 'images'}")
    if record.status == "component_error":
        _say(f"uvservo: a component raised an unexpected error:\n{(record.traceback or record.reason).rstrip()}", err=True)
    if failure is not None:
        _say(f"uvservo: error: {failure}", err=True)
        return EXIT_OUTPUT_ERROR
    if record.status == "component_error":
        return EXIT_COMPONENT_ERROR
    return EXIT_CONVERGED if record.converged else EXIT_NOT_CONVERGED


def _check_out(out: Path) -> None:
    """Make sure ``--out`` can take the results before anything runs (compare, sweep)."""
    from uvservo.errors import ConfigError

    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a directory; give a directory for the results")
    for parent in out.parents:
        if parent.exists() and not parent.is_dir():
            raise ConfigError(f"--out {out}: {parent} is a file, not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"--out {out}: cannot create the directory ({err.strerror or err})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {out}: the directory is not writable")


class _Interrupts:
    """SIGINT, SIGTERM and SIGHUP as Ctrl-C, once.

    The first signal raises KeyboardInterrupt: during a run, the loop stops
    the robot and ends the run as ``interrupted``, keeping the record. Later
    signals, and any after :meth:`hold` (once the run ended: its results are
    being written), are noted in :attr:`received` and do not interrupt, so
    the files are always complete; :meth:`report` says so on stderr.
    ``phase`` says where the command is, for the message of an interruption.
    """

    def __init__(self):
        self.raised = self.held = False
        self.received: list[int] = []
        self.phase = "starting"
        self._previous: dict[int, object] = {}

    def install(self) -> "_Interrupts":
        for s in _SIGNALS:
            try:
                self._previous[s] = signal.signal(s, self._handle)
            except (ValueError, OSError):  # not the main thread: signals stay as they were
                pass
        return self

    def _handle(self, signum, frame) -> None:
        self.received.append(signum)
        if self.raised or self.held:
            return
        self.raised = True
        raise KeyboardInterrupt

    def hold(self) -> None:
        self.held = True

    def restore(self) -> None:
        for s, handler in self._previous.items():
            try:
                signal.signal(s, handler)
            except (ValueError, OSError, TypeError):
                pass
        self._previous = {}

    def late(self) -> list[str]:
        """Names of the signals that arrived without interrupting (after the first, or after :meth:`hold`)."""
        late = self.received[1:] if self.raised else self.received
        return [signal.Signals(s).name for s in late]

    def report(self) -> None:
        names = self.late()
        if names and self.held:
            _say(f"uvservo: {', '.join(names)} received after the run ended; its results were written whole "
                 "first and the exit code is the run's", err=True)
        elif names:
            _say(f"uvservo: {', '.join(names)} received while stopping; ignored so that what was done is kept", err=True)

    def interrupted_message(self) -> str:
        if self.phase == "running":
            return "interrupted as the run ended; its record could not be kept and nothing was written"
        if self.phase in ("writing", "done"):
            return "interrupted while the results were written; what was written is complete"
        if self.phase == "setup":
            return "interrupted before the run started; nothing was written"
        return "interrupted while starting; nothing was written" if self.phase == "starting" else "interrupted"


def _cmd_plot(args, interrupts) -> int:
    from uvservo.plotting import plot_run

    interrupts.phase = "plotting"
    paths = plot_run(args.run_dir, args.out)
    for path in paths:
        _say(f"wrote {path}")
    return EXIT_CONVERGED


def _cmd_reproduce(args, interrupts) -> int:
    from uvservo.errors import ConfigError
    from uvservo.reproduce import CONFIGS, reproduce

    configs = Path(args.configs) if args.configs else CONFIGS
    if not (configs / "trifocal_b.toml").is_file():
        raise ConfigError(
            f"reproduce needs the paper's configs (trifocal_b.toml ... trifocal_f.toml) in '{configs}'; "
            "pass --configs DIR (examples/configs of the uvservo repository)"
        )
    rows = reproduce(args.out, args.robot, only=args.only, nu=not args.no_nu, workers=args.workers, configs=configs)
    if args.update_doc:
        from uvservo.reproduce import update_doc

        update_doc(args.update_doc, args.robot, rows)
        print(f"wrote the {args.robot} table into {args.update_doc}")
    claimed = [r for r in rows if r.paper]
    print(f"{'experiment':<40} {'status':<16} {'iterations':>10}  {'paper':<10} as in paper")
    for r in rows:
        print(f"{r.experiment:<40} {r.status:<16} {r.iterations:>10}  {r.paper or '-':<10} {r.as_in_paper or '-'}")
    agree = sum(r.as_in_paper == "yes" for r in claimed)
    print(f"{agree} of {len(claimed)} runs end as the paper reports; table in {Path(args.out) / 'summary.md'}")
    return EXIT_CONVERGED if agree == len(claimed) else EXIT_NOT_CONVERGED


def _cmd_compare(args, interrupts) -> int:
    from uvservo.compare import compare

    out = Path(args.out)
    _check_out(out)
    try:
        rows = compare(
            args.config, args.vary, out, overrides=args.set, adds=args.add, workers=args.workers,
            figures=not args.no_figures, command=args.command_line,
        )
    except KeyboardInterrupt:
        print(f"uvservo: interrupted; the variants that finished are in {out / 'variants'}", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    width = max(len(r.variant) for r in rows)
    print(f"{'variant':<{width}}  {'status':<20} {'iterations':>10} {'position (mm)':>14} {'rotation (deg)':>15} {'retreat (mm)':>12}")
    for r in rows:
        print(
            f"{r.variant:<{width}}  {r.status:<20} {r.iterations:>10} {_fmt(r.position_error_mm, spec='.3f'):>14} "
            f"{_fmt(r.rotation_error_deg, spec='.4f'):>15} {_fmt(r.max_retreat_m, spec='.1f', scale=1e3):>12}"
        )
    print(f"table in {out / 'summary.md'} and {out / 'summary.csv'}; figures in {out / 'figures'}")
    return EXIT_COMPONENT_ERROR if any(r.status == "component_error" for r in rows) else EXIT_CONVERGED


def _cmd_sweep(args, interrupts) -> int:
    from uvservo.errors import ConfigError
    from uvservo.sweep import load_sweep, rerun_trial, run_sweep

    sweep = load_sweep(args.sweep)
    out = Path(args.out) if args.out else Path("results") / "sweeps" / Path(args.sweep).stem
    _check_out(out)
    if args.trial is not None:
        if args.scheduler or args.dask or args.limit is not None:
            raise ConfigError("--trial runs one trial here: it takes no --scheduler, --dask or --limit")
        rerun = rerun_trial(sweep, args.trial, out)
        row = rerun.row
        print(f"trial {row['trial']} (index {row['index']}): method {row['method']}, scenario {row['scenario']}, "
              f"condition {row['condition']}, seed {row['seed']}")
        print(f"  status          {row['status']}  ({row['reason']})")
        print(f"  success         {'yes' if row['success'] else 'no: ' + row['failure']}")
        print(f"  iterations      {row['iterations']}  (exploration episodes: {row['explorations']})")
        print(f"  record          {rerun.directory}")
        print(f"  the same run    {rerun.command}")
        if rerun.stored is None:
            print(f"  stored row      none in {out / 'trials'} (the sweep has not run this trial there)")
            return EXIT_CONVERGED
        if rerun.reproduces:
            print("  stored row      reproduced: every field but the wall time is identical")
            return EXIT_CONVERGED
        print("  stored row      DIFFERS:\n    " + "\n    ".join(rerun.differences))
        return EXIT_NOT_CONVERGED
    workers = args.workers if args.workers is not None else ((os.cpu_count() or 1) if args.dask else 8 if args.scheduler else 1)
    outcome = run_sweep(
        sweep, out, workers=workers, scheduler=args.scheduler, dask_local=args.dask == "local",
        records=args.records, limit=args.limit, figures=not args.no_figures, command=args.command_line,
    )
    for s in outcome.statistics:
        rate = "n/a" if s["success_rate"] is None else f"{100 * s['success_rate']:.1f} %"
        print(
            f"{s['method']:<24} {sweep.condition_label(s['condition']):<28} success {s['success']:>5} / {s['reachable']:<5} "
            f"reachable = {rate:>8}  (unreachable {s['unreachable']})"
        )
    print(f"success: {sweep.spec.criteria.describe()}")
    print(f"{len(outcome.rows)} of {outcome.total} trials finished; summary in {out / 'summary.md'}, rows in {out / 'trials.csv'}")
    return EXIT_CONVERGED if outcome.complete else EXIT_NOT_CONVERGED


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="uvservo", description="Uncalibrated visual servoing")
    sub = parser.add_subparsers(dest="command", required=True)
    p_list = sub.add_parser("list", help="list registered components by kind")
    p_list.set_defaults(func=_cmd_list)
    p_describe = sub.add_parser("describe", help="a component's parameters, or the [run] / [scenario] keys")
    p_describe.add_argument("kind", help="component kind (e.g. jacobian_estimators), or run, or scenario")
    p_describe.add_argument("name", nargs="?", help="component name (e.g. least-squares)")
    p_describe.set_defaults(func=_cmd_describe)
    p_run = sub.add_parser("run", help="run a pipeline config")
    p_run.add_argument("config", help="pipeline TOML file")
    p_run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key, e.g. control.gain=0.3")
    p_run.add_argument("--out", metavar="DIR", help="write summary.json and record.npz here (a new or empty directory)")
    p_run.add_argument("--overwrite", action="store_true", help="replace the contents of a --out DIR that holds files")
    p_run.add_argument(
        "--save-images",
        type=int,
        metavar="EVERY",
        help="write the camera's view every EVERY steps (and the last) to DIR/images, detected points and goals drawn",
    )
    p_run.set_defaults(func=_cmd_run)
    p_plot = sub.add_parser("plot", help="draw the figures of a run written by 'uvservo run --out'")
    p_plot.add_argument("run_dir", metavar="RUN_DIR", help="directory holding record.npz and summary.json")
    p_plot.add_argument("--out", metavar="DIR", help="where the PNG and SVG files go (default RUN_DIR/figures)")
    p_plot.set_defaults(func=_cmd_plot)
    _add_study_commands(sub)
    return parser


def _add_study_commands(sub) -> None:
    """reproduce, compare and sweep."""
    p_rep = sub.add_parser("reproduce", help="run the paper's experiments B-F, write figures and the summary table")
    p_rep.add_argument("--out", metavar="DIR", default="results", help="results directory (default: results)")
    p_rep.add_argument("--robot", choices=("kinematic", "pybullet"), default="kinematic",
                       help="kinematic PUMA 560 with a pinhole camera, or PyBullet with rendered images (default kinematic)")
    p_rep.add_argument("--only", nargs="+", metavar="KEY", help="run only these experiments (e.g. B F_beta1 nu_broyden)")
    p_rep.add_argument("--no-nu", action="store_true", help="skip the runs that measure nu for every estimator")
    p_rep.add_argument("--workers", type=int, default=1, help="experiments run side by side in processes (default 1)")
    p_rep.add_argument("--configs", metavar="DIR", help="directory of trifocal_[b-f].toml (default: the repository's examples/configs)")
    p_rep.add_argument("--update-doc", metavar="FILE", help="also write the table into FILE between its markers (docs/reproduction.md)")
    p_rep.set_defaults(func=_cmd_reproduce)
    p_cmp = sub.add_parser("compare", help="run a config's scenario once per value (or combination) of --vary; overlaid figures and a table")
    p_cmp.add_argument("config", help="base pipeline TOML file; its [scenario] is every variant's")
    p_cmp.add_argument(
        "--vary", action="append", default=[], metavar="KEY=V1,V2,...",
        help="a config key and its values, e.g. feature.name=trifocal,image-points or control.beta=0,0.5; "
        "pipeline=A.toml,B.toml takes whole pipeline files (their components and [run], the base's scenario); "
        "several --vary run every combination",
    )
    p_cmp.add_argument(
        "--add", action="append", default=[], metavar="KEY=V1,V2,...",
        help="one more variant per value, not crossed with --vary (e.g. pipeline=examples/configs/pbvs_f.toml)",
    )
    p_cmp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a key in every variant")
    p_cmp.add_argument("--out", metavar="DIR", default="results/compare", help="results directory (default: results/compare)")
    p_cmp.add_argument("--workers", type=int, default=1, help="variants run side by side in processes (default 1)")
    p_cmp.add_argument("--no-figures", action="store_true", help="write the table and records only")
    p_cmp.set_defaults(func=_cmd_compare)
    p_sw = sub.add_parser("sweep", help="run a sweep file: random scenarios x conditions x methods, success rates per method")
    p_sw.add_argument("sweep", metavar="SWEEP", help="sweep TOML file (docs/sweeps.md)")
    p_sw.add_argument("--workers", type=int, metavar="N",
                      help="worker processes (default 1; with --dask local, the number of CPUs)")
    where = p_sw.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS", help="run on the Dask scheduler at ADDRESS, e.g. tcp://host:8786")
    where.add_argument("--dask", choices=("local",), help="run on a Dask LocalCluster of --workers processes")
    p_sw.add_argument("--out", metavar="DIR", help="results directory (default: results/sweeps/<SWEEP's stem>); a second run resumes")
    p_sw.add_argument("--records", action="store_true", help="also write every trial's record.npz (the summary is always written)")
    p_sw.add_argument("--limit", type=int, metavar="N", help="run at most N of the trials not yet finished")
    p_sw.add_argument("--trial", metavar="ID", help="run the trial ID (e.g. s00012-c0-reference) alone, into DIR/reruns/ID, and compare with its row")
    p_sw.add_argument("--no-figures", action="store_true", help="write no figures")
    p_sw.set_defaults(func=_cmd_sweep)


def main(argv: list[str] | None = None) -> int:
    """Run the command line on ``argv`` (default ``sys.argv[1:]``) and return the exit code.

    Called without ``argv`` (the ``uvservo`` console script), the signal
    handlers stay in place after the command returned, so that a signal
    arriving while the process exits cannot replace the exit code; with
    ``argv``, the previous handlers are restored.
    """
    interrupts = _Interrupts()
    try:
        interrupts.install()
        if _EARLY is not None:  # arrived while the console script imported this module
            interrupts.received.append(_EARLY)
            interrupts.raised = True
            raise KeyboardInterrupt
        code = _main(argv, interrupts)
    except KeyboardInterrupt:  # a signal outside a run's own handling, or while the command started
        interrupts.hold()
        _say(f"uvservo: {interrupts.interrupted_message()}", err=True)
        code = EXIT_NOT_CONVERGED
    except RecursionError:  # a document nested thousands of levels deep, wherever it is read
        interrupts.hold()
        _say("uvservo: error: the input is nested too deeply to be processed (tables or arrays thousands of "
             "levels deep); give a config of ordinary depth", err=True)
        code = EXIT_USAGE
    finally:
        interrupts.hold()
        if argv is not None:
            interrupts.restore()
    interrupts.report()
    return code


def _main(argv, interrupts) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse exits 2 on usage errors, 0 after --help
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    args.command_line = shlex.join(["uvservo", *(sys.argv[1:] if argv is None else argv)])
    from uvservo.errors import ConfigError, OutputError, RegistryError

    try:
        return args.func(args, interrupts)
    except (ConfigError, RegistryError) as err:
        _say(f"uvservo: error: {err}", err=True)
        return EXIT_USAGE
    except OutputError as err:
        _say(f"uvservo: error: {err}", err=True)
        return EXIT_OUTPUT_ERROR


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
