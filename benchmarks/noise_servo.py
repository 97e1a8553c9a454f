"""Experiment F with pixel noise over many seeds: how often and how well it converges.

    python benchmarks/noise_servo.py [--seeds 20] [--noise-px 0.5] [--estimators least-squares robust] [--set KEY=VALUE]

Runs examples/configs/trifocal_f_noise.toml with each estimator and seed and
prints, per estimator: converged fraction, median and worst final position
and rotation errors of the converged runs, median iterations and exploration
episodes, and the statuses of the others.
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> None:
    import uvservo
    from uvservo import Pipeline

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--noise-px", type=float, default=0.5)
    parser.add_argument("--estimators", nargs="+", default=["least-squares", "robust"])
    parser.add_argument("--config", default=str(ROOT / "examples/configs/trifocal_f_noise.toml"))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override, as in uvservo run")
    args = parser.parse_args(argv)

    print(f"{args.config}, noise {args.noise_px} px, seeds 0..{args.seeds - 1}\n")
    print("| estimator | converged | position error mm (median / max) | rotation error deg (median / max) | iterations (median) | explorations (median) | other statuses |")
    print("|---|---|---|---|---|---|---|")
    for name in args.estimators:
        rows = []
        for seed in range(args.seeds):
            config = uvservo.load_config(
                args.config,
                ["run.progress=false", f"run.seed={seed}", f"estimator.name='{name}'", f"camera.noise_std_px={args.noise_px}", *args.set],
            )
            rec = Pipeline.from_config(config).run(config.scenario)
            rows.append(rec)
        ok = [r for r in rows if r.converged]
        pos = np.array([r.final_position_error_m * 1e3 for r in ok])
        rot = np.array([r.final_rotation_error_deg for r in ok])
        others = Counter(r.status for r in rows if not r.converged)
        fmt = lambda a: f"{np.median(a):.2f} / {np.max(a):.2f}" if a.size else "-"  # noqa: E731
        print(
            f"| {name} | {len(ok)}/{len(rows)} | {fmt(pos)} | {fmt(rot)} | "
            f"{np.median([r.iterations for r in ok]) if ok else '-'} | "
            f"{np.median([len(r.explorations) for r in ok]) if ok else '-'} | "
            f"{', '.join(f'{k}: {v}' for k, v in others.items()) or '-'} |"
        )


if __name__ == "__main__":
    main()
