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

``reproduce``, ``compare`` and ``sweep`` are :mod:`uvservo.study.commands`
(their exit codes are in its docstring); it is imported only when one of
them, or the list of commands, is asked for.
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

from uvservo.exits import (  # noqa: E402  (standard library only)
    INTERRUPTING_SIGNALS,
    EXIT_CODES,
    EXIT_COMPONENT_ERROR,
    EXIT_CONVERGED,
    EXIT_NOT_CONVERGED,
    EXIT_OUTPUT_ERROR,
    EXIT_USAGE,
    run_exit_code,
)
from uvservo.exits import ignore_signals_at_exit  # noqa: E402
from uvservo.exits import say as _say  # noqa: E402

#: the signals that interrupt a command: Ctrl-C, kill, a closed terminal
_SIGNALS = INTERRUPTING_SIGNALS


def _cmd_list(args) -> int:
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


def _cmd_describe(args) -> int:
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


def _cmd_run(args) -> int:
    interrupts = args.interrupts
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
    video = None
    if args.video:
        from uvservo.errors import ConfigError
        from uvservo.video import VideoWriter

        try:
            video = VideoWriter(args.video)
        except ValueError as err:
            raise ConfigError(f"--video {args.video}: {err}") from None
        observers.append(video)
    _say(f"uvservo run {args.config}")
    for item in args.set:
        _say(f"  --set           {item if item.isprintable() else repr(item)}")
    interrupts.phase = "setup"
    pipeline = Pipeline.from_config(config)
    interrupts.phase = "running"
    try:
        record = pipeline.run(config.scenario, observers=observers)
    except BaseException as exc:
        record = _recover(witness) if isinstance(exc, KeyboardInterrupt) else None
        if record is None:
            if video is not None:
                video.discard()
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
    if video is not None and failure is None:
        try:
            video_path = video.finish()
        except OutputError as err:
            failure = err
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
    if video is not None and failure is None:
        _say(f"  video           {video_path} ({video.frames} frames)")
    return run_exit_code(record.status, record.traceback, record.reason, failure)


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
        if self.phase == "starting":
            return "interrupted while starting; nothing was written"
        if self.phase == "plot":
            return "interrupted; the figures written before it are complete"
        return "interrupted"


def _cmd_plot(args) -> int:
    from uvservo.plotting import plot_run

    paths = plot_run(args.run_dir, args.out)
    if args.video:
        from uvservo.errors import ConfigError
        from uvservo.video import video_from_record

        try:
            paths.append(video_from_record(args.run_dir, args.video))
        except (FileNotFoundError, ValueError) as err:
            raise ConfigError(f"plot --video {args.video}: {err}") from None
    for path in paths:
        _say(f"wrote {path}")
    return EXIT_CONVERGED


#: the commands of this module; the others (reproduce, compare, sweep) are uvservo.study.commands'
_OWN = ("list", "describe", "run", "plot")


def build_parser(studies: bool = True) -> argparse.ArgumentParser:
    """The parser of every command; ``studies=False`` leaves out reproduce, compare and sweep (and their imports)."""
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
    p_run.add_argument(
        "--video", metavar="FILE", help="write a video of the run (.mp4 or .avi): the image, tracked and goal points, "
        "their image paths, the error and the iteration, one frame per iteration"
    )
    p_run.set_defaults(func=_cmd_run)
    p_plot = sub.add_parser("plot", help="draw the figures of a run written by 'uvservo run --out'")
    p_plot.add_argument("run_dir", metavar="RUN_DIR", help="directory holding record.npz and summary.json")
    p_plot.add_argument("--out", metavar="DIR", help="where the PNG and SVG files go (default RUN_DIR/figures)")
    p_plot.add_argument("--video", metavar="FILE", help="also write a video of the run (.mp4 or .avi), over the "
                        "images kept with --save-images where there are any")
    p_plot.set_defaults(func=_cmd_plot)
    if studies:
        from uvservo.hardware_commands import add_commands as add_hardware_commands
        from uvservo.study.commands import add_commands

        add_commands(sub)
        add_hardware_commands(sub)
        for name in ("teach", "servo"):  # their handlers take the interrupts as an argument
            command = sub.choices[name]
            handler = command.get_default("func")
            command.set_defaults(func=lambda args, handler=handler: handler(args, args.interrupts))
    return parser


def _studies_needed(argv: list[str]) -> bool:
    """Whether ``argv`` may name a study command (or asks for the list of commands): else they are not imported."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return first not in _OWN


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
        else:  # the console script: a signal while Python shuts down must not replace the exit code
            ignore_signals_at_exit()
    interrupts.report()
    return code


def _main(argv, interrupts) -> int:
    given = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(studies=_studies_needed(given))
    try:
        args = parser.parse_args(given)
    except SystemExit as exc:  # argparse exits 2 on usage errors, 0 after --help
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    args.command_line = shlex.join(["uvservo", *given])
    args.interrupts = interrupts
    interrupts.phase = "setup" if args.command == "run" else args.command
    from uvservo.errors import ConfigError, OutputError, RegistryError

    try:
        return args.func(args)
    except (ConfigError, RegistryError) as err:
        _say(f"uvservo: error: {err}", err=True)
        return EXIT_USAGE
    except OutputError as err:
        _say(f"uvservo: error: {err}", err=True)
        return EXIT_OUTPUT_ERROR


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
