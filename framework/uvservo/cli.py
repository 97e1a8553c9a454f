"""The ``uvservo`` command line.

Exit codes of ``uvservo run``: 0 converged; 1 ran but did not converge (the
status says why); 2 bad config or usage (the message names the key); 3 a
component raised an unexpected error (status ``component_error``; the record
is kept and the traceback printed and written to ``log.txt``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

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


def _describe_model(model) -> None:
    for name, field in model.model_fields.items():
        kind = getattr(field.annotation, "__name__", None) or str(field.annotation).replace("typing.", "")
        default = "required" if field.is_required() else repr(field.default)
        print(f"  {name:<28} {kind:<24} default {default}")
        if field.description:
            print(f"      {field.description}")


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
    pipeline = Pipeline.from_config(config)
    record = pipeline.run(config.scenario)
    summary = record.summary()
    out = Path(args.out) if args.out else None
    if out is not None:
        record.save(out)
    names = ", ".join(f"{role}={pipeline.names[role]}" for role in ("robot", "camera", "feature", "estimator", "control"))
    print(f"uvservo run {args.config}")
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
    print(f"  step time       {_fmt(summary['mean_step_time_s'] and summary['mean_step_time_s'] * 1e3, ' ms')} (mean)")
    if out is not None:
        print(f"  wrote           {out / 'summary.json'}, {out / 'record.npz'}")
    if record.status == "component_error":
        print(f"uvservo: a component raised an unexpected error:\n{record.traceback}", file=sys.stderr, end="")
        if out is not None:
            (out / "log.txt").write_text(record.traceback)
        return EXIT_COMPONENT_ERROR
    return EXIT_CONVERGED if record.converged else EXIT_NOT_CONVERGED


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
    p_run.set_defaults(func=_cmd_run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse exits 2 on usage errors already
        return int(exc.code or 0)
    try:
        return args.func(args)
    except (ConfigError, RegistryError) as err:
        print(f"uvservo: error: {err}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
