"""The command line of the studies: ``uvservo reproduce``, ``uvservo compare`` and ``uvservo sweep``.

:func:`add_commands` adds the three subcommands to an ``argparse``
subparsers object. Each handler returns an exit code and raises
:class:`~uvservo.errors.ConfigError` or :class:`~uvservo.errors.RegistryError`
for a bad file or usage (exit 2) and :class:`~uvservo.errors.OutputError` for
results that could not be written (exit 4), for the CLI's ``main`` to map.

Exit codes:

- ``reproduce``: 0 every run ends as the paper reports; 1 some do not, or
  interrupted (the finished runs are kept: running again resumes).
- ``compare``: 0 every variant ran (whatever their statuses); 1 interrupted
  (the variants that finished are written); 3 a variant ended with
  ``component_error``.
- ``sweep``: 0 every trial finished; 1 some did not (interrupted,
  ``--limit``, or lost with a worker process that died); 3 every trial
  finished but some ended ``component_error``. With ``--trial``: 0 the run
  reproduces the stored row (or there is none), 1 it differs.

SIGINT, SIGTERM and SIGHUP (a closed terminal) interrupt: the first stops the
study as Ctrl-C does; later ones, and any while the final files are being
written or the outcome reported, are noted on stderr and change nothing: the
handlers in place before the command are given back only once it has
reported, and while the process exits after a study a signal is ignored
(Python's shutdown would otherwise reset its handlers to the default, under
which a late signal kills the process and replaces the exit code).
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

from uvservo.errors import ConfigError
from uvservo.exits import INTERRUPTING_SIGNALS, ignore_signals_at_exit

__all__ = ["add_commands", "Interrupts", "EXIT_OK", "EXIT_NOT_OK", "EXIT_COMPONENT_ERROR"]

EXIT_OK, EXIT_NOT_OK, EXIT_COMPONENT_ERROR = 0, 1, 3


class Interrupts:
    """SIGINT, SIGTERM and SIGHUP as Ctrl-C, once; later ones, and any after :meth:`hold`, are noted and do not interrupt.

    Parameters
    ----------
    outer : object, optional
        The command line's own interrupt handling (``args.interrupts`` of
        ``uvservo.cli.main``), whose handlers are the ones given back on
        leaving: it is told to :meth:`hold` as well, so that a signal after
        the study reported cannot interrupt what is left of the command.

    Attributes
    ----------
    raised : bool
        The first signal raised KeyboardInterrupt.
    late : list of int
        The signals noted without interrupting (after the first, or after :meth:`hold`).
    """

    SIGNALS = INTERRUPTING_SIGNALS

    def __init__(self, outer=None):
        self.raised = self.held = False
        self.late: list[int] = []
        self._outer = outer
        self._previous: dict = {}

    @property
    def pending(self) -> int | None:
        """The last signal noted without interrupting (None: none was)."""
        return self.late[-1] if self.late else None

    def _handle(self, signum, frame) -> None:
        if self.raised or self.held:
            self.late.append(signum)
            return
        self.raised = True
        raise KeyboardInterrupt

    def hold(self) -> None:
        """From now on every signal is noted, never raised: the study's results are written and being reported."""
        self.held = True

    def __enter__(self) -> "Interrupts":
        for s in self.SIGNALS:
            try:
                self._previous[s] = signal.signal(s, self._handle)
            except (OSError, ValueError):  # not the main thread
                pass
        return self

    def __exit__(self, *exc) -> None:
        self.held = True  # what is left until the handlers are given back is the exit itself
        if self.late:
            names = ", ".join(dict.fromkeys(signal.Signals(s).name for s in self.late))
            print(f"uvservo: {names} received while the study's results were written or reported; "
                  "ignored, what was written is complete", file=sys.stderr, flush=True)
        hold = getattr(self._outer, "hold", None)
        if callable(hold):
            hold()
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        ignore_signals_at_exit()


def _fmt(value, spec: str) -> str:
    return "n/a" if value is None or value != value else f"{value:{spec}}"


def _positive_workers(workers) -> None:
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers takes a number of processes >= 1; got {workers}")


# ---------------------------------------------------------------- reproduce
def _cmd_reproduce(args) -> int:
    from uvservo.study.core import Interrupted
    from uvservo.study.reproduce import CONFIGS, reproduce, update_doc

    _positive_workers(args.workers)
    out = Path(args.out)
    configs = Path(args.configs) if args.configs else CONFIGS
    with Interrupts(getattr(args, "interrupts", None)) as interrupts:
        try:
            rows = reproduce(out, args.robot, only=args.only, nu=not args.no_nu, workers=args.workers, configs=configs,
                             overwrite=args.overwrite)
        except Interrupted as err:
            interrupts.hold()
            if err.written:
                print(f"uvservo: interrupted after every run and the table were written to {out}", file=sys.stderr)
            else:
                print(f"uvservo: interrupted: {err.finished} of {err.total} runs are finished and kept in {out / 'runs'}; "
                      "run the same command to resume", file=sys.stderr)
            return EXIT_NOT_OK
        except KeyboardInterrupt:
            interrupts.hold()
            print(f"uvservo: interrupted; the runs that finished are kept in {out / 'runs'}", file=sys.stderr)
            return EXIT_NOT_OK
        interrupts.hold()
        if args.update_doc:
            update_doc(args.update_doc, args.robot, rows)
            print(f"wrote the {args.robot} table into {args.update_doc}")
        claimed = [r for r in rows if r.paper]
        print(f"{'experiment':<40} {'status':<16} {'iterations':>10}  {'paper':<10} as in paper")
        for r in rows:
            print(f"{r.experiment:<40} {r.status:<16} {r.iterations:>10}  {r.paper or '-':<10} {r.as_in_paper or '-'}")
        agree = sum(r.as_in_paper == "yes" for r in claimed)
        print(f"{agree} of {len(claimed)} runs end as the paper reports; table in {out / 'summary.md'}")
    return EXIT_OK if agree == len(claimed) else EXIT_NOT_OK


# ---------------------------------------------------------------- compare
def _cmd_compare(args) -> int:
    from uvservo.study.compare import compare
    from uvservo.study.core import Interrupted

    _positive_workers(args.workers)
    out = Path(args.out)
    with Interrupts(getattr(args, "interrupts", None)) as interrupts:
        try:
            rows = compare(
                args.config, args.vary, out, overrides=args.set, adds=args.add, workers=args.workers,
                figures=not args.no_figures, command=getattr(args, "command_line", ""), overwrite=args.overwrite,
            )
        except Interrupted as err:
            interrupts.hold()
            print(f"uvservo: interrupted; the {err.finished} of {err.total} variants that finished are in {out / 'variants'} "
                  f"(table in {out / 'summary.md'})", file=sys.stderr)
            return EXIT_NOT_OK
        except KeyboardInterrupt:
            interrupts.hold()
            print("uvservo: interrupted before any variant finished; nothing was written", file=sys.stderr)
            return EXIT_NOT_OK
        interrupts.hold()
        width = max(len(r.variant) for r in rows)
        print(f"{'variant':<{width}}  {'status':<20} {'iterations':>10} {'position (mm)':>14} {'rotation (deg)':>15} "
              f"{'retreat (mm)':>12}")
        for r in rows:
            print(
                f"{r.variant:<{width}}  {r.status:<20} {r.iterations:>10} {_fmt(r.position_error_mm, '.3f'):>14} "
                f"{_fmt(r.rotation_error_deg, '.4f'):>15} {_fmt(r.max_retreat_mm, '.1f'):>12}"
            )
        where = f"table in {out / 'summary.md'} and {out / 'summary.csv'}"
        print(where + ("" if args.no_figures else f"; figures in {out / 'figures'}"))
    return EXIT_COMPONENT_ERROR if any(r.status == "component_error" for r in rows) else EXIT_OK


# ---------------------------------------------------------------- sweep
def _cmd_sweep(args) -> int:
    from uvservo.study.plan import load_sweep
    from uvservo.study.sweep import rerun_trial, run_sweep

    _positive_workers(args.workers)
    with Interrupts(getattr(args, "interrupts", None)) as interrupts:
        try:
            return _sweep(args, load_sweep(args.sweep), rerun_trial, run_sweep, interrupts)
        except KeyboardInterrupt:  # before the trials ran, or in --trial's one run: nothing half written
            interrupts.hold()
            print("uvservo: interrupted before the sweep's trials ran; the stored trials are as they were", file=sys.stderr)
            return EXIT_NOT_OK


def _sweep(args, sweep, rerun_trial, run_sweep, interrupts: Interrupts) -> int:
    out = Path(args.out) if args.out else Path("results") / "sweeps" / Path(args.sweep).stem
    if args.trial is not None:
        if args.scheduler or args.dask or args.limit is not None:
            raise ConfigError("--trial runs one trial here: it takes no --scheduler, --dask or --limit")
        rerun = rerun_trial(sweep, args.trial, out)
        interrupts.hold()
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
            return EXIT_OK
        if rerun.reproduces:
            print("  stored row      reproduced: every field but the wall time is identical")
            return EXIT_OK
        print("  stored row      DIFFERS:\n    " + "\n    ".join(rerun.differences))
        return EXIT_NOT_OK
    workers = args.workers if args.workers is not None else ((os.cpu_count() or 1) if args.dask else 8 if args.scheduler else 1)
    outcome = run_sweep(
        sweep, out, workers=workers, scheduler=args.scheduler, dask_local=args.dask == "local",
        records=args.records, limit=args.limit, figures=not args.no_figures, command=getattr(args, "command_line", ""),
    )
    interrupts.hold()
    for s in outcome.statistics:
        rate = "n/a" if s["success_rate"] is None else f"{100 * s['success_rate']:.1f} %"
        print(
            f"{s['method']:<24} {sweep.condition_label(s['condition']):<28} success {s['success']:>5} / {s['reachable']:<5} "
            f"reachable = {rate:>8}  (unreachable {s['unreachable']})"
        )
    print(f"success: {sweep.spec.criteria.describe()}")
    lost = f", {len(outcome.lost)} lost with a worker process" if outcome.lost else ""
    print(f"{outcome.finished} of {outcome.total} trials finished{lost}; summary in {out / 'summary.md'}, rows in {out / 'trials.csv'}")
    if not outcome.complete or outcome.interrupted:
        return EXIT_NOT_OK
    if outcome.component_errors:
        print(f"uvservo: {outcome.component_errors} of {outcome.total} trials ended component_error (a component raised an "
              f"unexpected error; the reasons are in {out / 'summary.md'})", file=sys.stderr)
        return EXIT_COMPONENT_ERROR
    return EXIT_OK


# ---------------------------------------------------------------- the parsers
def add_commands(subparsers) -> None:
    """Add ``reproduce``, ``compare`` and ``sweep`` to ``subparsers`` (from ``ArgumentParser.add_subparsers``)."""
    p_rep = subparsers.add_parser("reproduce", help="run the paper's experiments B-F, write figures and the summary table")
    p_rep.add_argument("--out", metavar="DIR", default="results",
                       help="results directory (default: results); a reproduction's own directory is resumed")
    p_rep.add_argument("--robot", choices=("kinematic", "pybullet"), default="kinematic",
                       help="kinematic PUMA 560 with a pinhole camera, or PyBullet with rendered images (default kinematic)")
    p_rep.add_argument("--only", nargs="+", metavar="KEY", help="run only these experiments (e.g. B F_beta1 nu_broyden)")
    p_rep.add_argument("--no-nu", action="store_true", help="skip the runs that measure nu for every estimator")
    p_rep.add_argument("--workers", type=int, default=1, help="experiments run side by side in processes (default 1)")
    p_rep.add_argument("--configs", metavar="DIR",
                       help="directory of trifocal_[b-f].toml (default: the configs installed with uvservo)")
    p_rep.add_argument("--update-doc", metavar="FILE", help="also write the table into FILE between its markers (docs/reproduction.md)")
    p_rep.add_argument("--overwrite", action="store_true",
                       help="replace what DIR holds and run everything again (default: refuse a DIR of other files, resume a reproduction)")
    p_rep.set_defaults(func=_cmd_reproduce)
    p_cmp = subparsers.add_parser("compare", help="run a config's scenario once per value (or combination) of --vary; overlaid figures and a table")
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
    p_cmp.add_argument("--overwrite", action="store_true", help="replace the contents of a DIR that holds files (default: refuse it)")
    p_cmp.set_defaults(func=_cmd_compare)
    p_sw = subparsers.add_parser("sweep", help="run a sweep file: random scenarios x conditions x methods, success rates per method")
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
