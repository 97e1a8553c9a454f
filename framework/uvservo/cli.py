"""The ``uvservo`` command line.

Exit codes of ``uvservo run``: 0 converged; 1 ran but did not converge (the
status says why); 2 bad config or usage (the message names the key); 3 a
component raised an unexpected error (status ``component_error``; the record
is kept and the traceback printed and written to ``log.txt``).

``uvservo compare`` exits 0 when every variant ran (whatever their statuses),
1 when interrupted, 3 when a variant ended with ``component_error``.
``uvservo sweep`` exits 0 when every trial is finished, 1 when some are not
(interrupted, or ``--limit``); with ``--trial``, 0 when the run reproduces the
stored row (or there is none), 1 when it differs. Both exit 2 on a bad file
or usage. The logic is in :mod:`uvservo.compare` and :mod:`uvservo.sweep`.
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import sys
from pathlib import Path
from types import UnionType
from typing import Literal, Union, get_args, get_origin

from uvservo.config import load_config
from uvservo.errors import ConfigError, RegistryError
from uvservo.registry import KINDS, list_components

__all__ = ["main"]

EXIT_CONVERGED, EXIT_NOT_CONVERGED, EXIT_USAGE, EXIT_COMPONENT_ERROR = 0, 1, 2, 3


def _cmd_list(args) -> int:
    comps = list_components()
    for kind in KINDS:
        print(f"{kind}:")
        for entry in comps[kind]:
            print(f"  {entry.name:<16} {entry.value:<64} [{entry.distribution}]")
        if not comps[kind]:
            print("  (none)")
    return 0


def _type_name(annotation) -> str:
    """A readable type: Literal choices spelt out, ``X | None`` kept."""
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
        print(f"  {name:<28} {kind:<24} default {default}")
        extra = [c for c in (_constraints(field),) if c]
        alias = field.validation_alias
        names = [a for a in getattr(alias, "choices", [alias] if isinstance(alias, str) else []) if a != name]
        if names:
            extra.append("also accepted as " + ", ".join(f"'{a}'" for a in names))
        if field.description or extra:
            print(f"      {'; '.join(p for p in (field.description, *extra) if p)}")


def _cmd_describe(args) -> int:
    from uvservo.config import RunConfig, ScenarioConfig
    from uvservo.registry import default_registry

    if args.name is None:
        tables = {"run": RunConfig, "scenario": ScenarioConfig}
        if args.kind not in tables:
            raise ConfigError(
                f"describe takes a kind and a name (e.g. 'describe jacobian_estimators least-squares') "
                f"or one of {', '.join(tables)}; got '{args.kind}'"
            )
        print(f"[{args.kind}]")
        _describe_model(tables[args.kind])
        return 0
    cls = default_registry().load(args.kind, args.name)
    print(f"{args.name}: {cls.__module__}.{cls.__qualname__}")
    doc = (cls.__doc__ or "").strip().splitlines()
    if doc:
        print(f"  {doc[0]}")
    _describe_model(cls.Config)
    return 0


def _fmt(value, unit="", spec=".4g"):
    return "n/a" if value is None else f"{value:{spec}}{unit}"


def _cmd_run(args) -> int:
    from uvservo.pipeline import Pipeline

    config = load_config(args.config, args.set)
    out = Path(args.out) if args.out else None
    if out is not None:
        _check_out(out)
    observers = []
    saver = None
    if args.save_images is not None:
        if out is None:
            raise ConfigError("--save-images writes into the run's directory: give --out DIR too")
        if args.save_images < 1:
            raise ConfigError(f"--save-images takes the number of steps between images, >= 1; got {args.save_images}")
        from uvservo.images import ImageSaver

        saver = ImageSaver(out / "images", args.save_images)
        observers.append(saver)
    print(f"uvservo run {args.config}", flush=True)
    with _Interrupts() as interrupts:
        pipeline = Pipeline.from_config(config)
        record = pipeline.run(config.scenario, observers=observers)
        interrupts.hold()  # a signal from here on waits until the record is written
        summary = record.summary()
        if out is not None:
            record.save(out)
        images = saver.finish() if saver is not None else []
    names = ", ".join(f"{role}={pipeline.names[role]}" for role in ("robot", "camera", "feature", "estimator", "control"))
    step_ms = summary["mean_step_time_s"] and summary["mean_step_time_s"] * 1e3
    print(f"  pipeline        {names}")
    print(f"  status          {summary['status']}  ({summary['reason']})")
    print(
        f"  iterations      {summary['iterations']}  (exploration episodes: {summary['explorations']}, "
        f"exploratory travel {summary['exploratory_travel_rad']:.3g} rad)"
    )
    print(f"  feature error   {_fmt(summary['final_feature_error'], spec='.3e')}")
    print(f"  position error  {_fmt(summary['final_position_error_m'] and summary['final_position_error_m'] * 1e3, ' mm')}")
    print(f"  rotation error  {_fmt(summary['final_rotation_error_deg'], ' deg')}")
    print(f"  max retreat     {_fmt(summary['max_retreat_m'], ' m')}")
    print(f"  points left     {'yes' if summary['points_left_image'] else 'no'}")
    if "final_jacobian_error_nu" in summary:
        print(f"  final nu        {_fmt(summary['final_jacobian_error_nu'])}  (eq. 9, ||J_R - J||_F at the last command)")
    print(f"  step time       {_fmt(step_ms, ' ms')} (mean)")
    if out is not None:
        print(f"  wrote           {out / 'summary.json'}, {out / 'record.npz'}")
    if images:
        print(f"  images          {len(images)} in {out / 'images'}")
    if record.status == "component_error":
        print(f"uvservo: a component raised an unexpected error:\n{record.traceback}", file=sys.stderr, end="")
        if out is not None:
            (out / "log.txt").write_text(record.traceback)
        return EXIT_COMPONENT_ERROR
    return EXIT_CONVERGED if record.converged else EXIT_NOT_CONVERGED


def _check_out(out: Path) -> None:
    """Make sure ``--out`` can take the record before anything runs."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a directory; give a directory for summary.json and record.npz")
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
    """SIGINT and SIGTERM as Ctrl-C, once.

    The first signal raises KeyboardInterrupt: the loop stops the robot and
    ends the run as ``interrupted``, keeping the record. Later signals, and
    any after :meth:`hold` (while the record is written), are noted and do
    not interrupt: the files are always complete.
    """

    def __init__(self):
        self.raised = self.held = False
        self.pending: int | None = None

    def __enter__(self) -> "_Interrupts":
        self._previous = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def _handle(self, signum, frame) -> None:
        if self.raised or self.held:
            self.pending = signum
            return
        self.raised = True
        raise KeyboardInterrupt

    def hold(self) -> None:
        self.held = True

    def __exit__(self, *exc) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)


def _cmd_plot(args) -> int:
    from uvservo.plotting import plot_run

    paths = plot_run(args.run_dir, args.out)
    for path in paths:
        print(f"wrote {path}")
    return 0


def _cmd_reproduce(args) -> int:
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


def _cmd_compare(args) -> int:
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
    print(f"{'variant':<{width}}  {'status':<20} {'iterations':>10} {'position (mm)':>14} {'rotation (deg)':>15} {'retreat (m)':>12}")
    for r in rows:
        print(
            f"{r.variant:<{width}}  {r.status:<20} {r.iterations:>10} {_fmt(r.position_error_mm, spec='.3f'):>14} "
            f"{_fmt(r.rotation_error_deg, spec='.4f'):>15} {_fmt(r.max_retreat_m, spec='.3f'):>12}"
        )
    print(f"table in {out / 'summary.md'} and {out / 'summary.csv'}; figures in {out / 'figures'}")
    return EXIT_COMPONENT_ERROR if any(r.status == "component_error" for r in rows) else EXIT_CONVERGED


def _cmd_sweep(args) -> int:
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
    with _Interrupts():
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
    p_run.add_argument("--out", metavar="DIR", help="write summary.json and record.npz here")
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
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse exits 2 on usage errors already
        return int(exc.code or 0)
    args.command_line = shlex.join(["uvservo", *(sys.argv[1:] if argv is None else argv)])
    try:
        return args.func(args)
    except (ConfigError, RegistryError) as err:
        print(f"uvservo: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:  # before a run started: there is no record to keep
        print("uvservo: interrupted before the run started; nothing was written", file=sys.stderr)
        return EXIT_NOT_CONVERGED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
