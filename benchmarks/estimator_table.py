"""Every registered Jacobian estimator on every paper experiment (B-F).

Run::

    python benchmarks/estimator_table.py                          # print the table
    python benchmarks/estimator_table.py --out docs/estimators.md # write the doc page

Each run is a paper experiment config (``examples/configs/trifocal_{b..f}.toml``:
trifocal features, the proportional law, ``run.seed = 0``) with
``estimator.name`` overridden; experiment F runs with its config's
``beta = 0.05`` and also with ``control.beta=0`` and ``control.beta=1``.
Every run is deterministic, so the table is the same on every machine that
computes the same floating point; it takes a few seconds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uvservo.output import write_file
from uvservo.study import Row, run
from uvservo.study.reproduce import PAPER_EXPERIMENTS
from uvservo.study.tables import cell, failures, markdown_table, outcome_columns

__all__ = ["EXPERIMENTS", "ESTIMATOR_NOTES", "run_one", "run_table", "doc_page", "main"]

CONFIGS = Path(__file__).resolve().parents[1] / "examples" / "configs"
COMMAND = "python benchmarks/estimator_table.py --out docs/estimators.md"

#: (label, config stem, overrides): the paper's experiments, F also with beta 0 and 1
EXPERIMENTS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    *PAPER_EXPERIMENTS[:4],
    ("F (beta=0.05)", "trifocal_f", ()),
    ("F (beta=0)", "trifocal_f", ("control.beta=0",)),
    ("F (beta=1)", "trifocal_f", ("control.beta=1",)),
)

#: one-paragraph summaries of the built-in estimators, from their docstrings
ESTIMATOR_NOTES: dict[str, str] = {
    "least-squares": (
        "the paper's estimator (eq. 6, L2): every sample, exploratory ones included, goes to a bounded "
        "sample memory; at each new sample J is refitted by least squares to the remembered samples within "
        "`radius_rad` in joint space, regularised toward the prior so directions the neighbourhood does "
        "not excite keep the prior."
    ),
    "robust": (
        "as `least-squares`, but each sample's residual norm goes through a Huber or Tukey M-estimator "
        "(IRLS started from the prior); the weights of the last fit mark the outliers."
    ),
    "broyden": (
        "starts from the exploratory Jacobian, then one rank-one update per sample from the difference "
        "with the previous sample: `J <- J + alpha (ds - J dq) dq^T / (dq^T dq)` (Jägersand; Hosoda & Asada)."
    ),
    "rls": (
        "starts from the exploratory Jacobian, then one recursive-least-squares step with exponential "
        "forgetting per differenced sample (Hosoda & Asada 1994; Piepmeier, McMurray & Lipkin 2004)."
    ),
    "kalman": (
        "a Kalman filter on `vec(J)` with a random-walk model (`F = I`, `Q = process_variance I`), "
        "measurement `ds = (I kron dq^T) vec(J)`; by default it exploits the shared `(n, n)` covariance "
        "block of the isotropic model (filterpy `KalmanFilter`)."
    ),
}


def run_one(label: str, stem: str, overrides: tuple[str, ...], component: str, configs: Path = CONFIGS) -> Row:
    """Run config ``stem`` with ``overrides`` and ``estimator.name=component``."""
    return run(configs / f"{stem}.toml", [*overrides, f"estimator.name={component}"], label=component,
               tags={"experiment": label, "component": component})


def run_table(estimators: list[str] | None = None, configs: Path = CONFIGS, verbose: bool = False) -> list[Row]:
    """Every (experiment, estimator) pair, experiments outermost."""
    import uvservo

    # the analytic (calibrated) estimators need their own features and calibration: docs/baselines.md
    names = estimators or [
        e.name
        for e in uvservo.list_components()["jacobian_estimators"]
        if not uvservo.load("jacobian_estimator", e.name).analytic
    ]
    # the paper's estimator first, then the registry's (sorted) order
    names = sorted(names, key=lambda n: (n != "least-squares", n))
    rows = []
    for label, stem, overrides in EXPERIMENTS:
        for name in names:
            row = run_one(label, stem, overrides, name, configs)
            if verbose:
                print(f"  {label:<14} {name:<14} {row.status}", file=sys.stderr)
            rows.append(row)
    return rows


def _observations(rows: list[Row]) -> list[str]:
    """Facts computed from ``rows`` (no interpretation)."""
    out = []
    names = list(dict.fromkeys(r.component for r in rows))
    ok = [r for r in rows if r.status == "converged"]
    out.append(f"{len(ok)} of {len(rows)} runs converged.")
    for name in names:
        mine = [r for r in rows if r.component == name]
        bad = [r for r in mine if r.status != "converged"]
        conv = [r for r in mine if r.status == "converged"]
        text = f"`{name}` converged on {len(conv)} of {len(mine)}"
        if bad:
            text += " (not on " + ", ".join(f"{r.experiment}: {r.status}" for r in bad) + ")"
        if conv:
            its = [r.iterations for r in conv]
            text += (
                f"; where it converged, {min(its)}-{max(its)} iterations, at most "
                f"{max(r.position_error_mm for r in conv):.3f} mm and {max(r.rotation_error_deg for r in conv):.4f} deg "
                f"from the goal, largest retreat {max(r.max_retreat_m for r in conv):.3f} m"
            )
        out.append(text + ".")
    experiments = list(dict.fromkeys(r.experiment for r in rows))
    for label in experiments:
        mine = [r for r in rows if r.experiment == label]
        if all(r.status != "converged" for r in mine):
            statuses = sorted({r.status for r in mine})
            left = sum(r.points_left_image for r in mine)
            out.append(
                f"On {label} no estimator converged (statuses: {', '.join(statuses)}; points left the image in "
                f"{left} of {len(mine)} runs)."
            )
        outcomes = {
            (r.status, r.iterations, cell(r.position_error_mm, ".3f"), cell(r.rotation_error_deg, ".4f"), cell(r.max_retreat_m, ".3f"))
            for r in mine
        }
        if len(mine) > 1 and len(outcomes) == 1:
            why = ": with `beta = 1` the command uses `J_desired` alone" if "beta=1)" in label else ""
            out.append(
                f"On {label} every estimator ends the same to the table's precision ({mine[0].status} "
                f"after {mine[0].iterations} commands, same final pose){why}."
            )
        conv = [r for r in mine if r.status == "converged"]
        if conv:
            worst = max(conv, key=lambda r: r.max_retreat_m)
            if worst.max_retreat_m >= 0.01:
                out.append(
                    f"On {label} the largest retreat among converged runs is {worst.max_retreat_m:.3f} m "
                    f"(`{worst.component}`); the smallest is {min(r.max_retreat_m for r in conv):.3f} m."
                )
    return out


def doc_page(rows: list[Row]) -> str:
    """The Markdown page ``docs/estimators.md``."""
    names = list(dict.fromkeys(r.component for r in rows))
    intro = "\n".join(f"- **`{n}`**: {ESTIMATOR_NOTES.get(n, '(third-party estimator)')}" for n in names)
    return f"""# Jacobian estimators on the paper's experiments

uvservo estimates the image Jacobian `J (M, n)` online from the robot's own
`(q, s)` samples. Every estimator starts from, and can be re-started by,
orthogonal exploratory motions (paper eq. 7-8): the pipeline explores at the
first step and again whenever the estimator asks for it or the feature error
grows. The registered estimators:

{intro}

## Measured

Each row is one paper experiment config (`examples/configs/trifocal_{{b..f}}.toml`:
kinematic PUMA 560, pinhole camera, six points, trifocal features, the
proportional law with `gain = 0.2`, `run.seed = 0`) with `estimator.name`
overridden and every estimator at its default parameters. Experiment F runs
with its config's `beta = 0.05` and also with `control.beta=0` (estimated
Jacobian only) and `control.beta=1` (the constant `J_desired` only).

Columns: *iterations* is the number of control commands sent; *explorations*
the number of exploration episodes during the loop, the initial one
included; position and rotation errors are those of the final camera pose
against the goal pose; *max retreat* is how far the camera centre got from
the target centroid beyond the larger of its start and goal distances;
*points left image* says whether any point was ever outside the image. A run
converges when every point stays within `run.tolerance_px` of its goal.

{markdown_table(rows, outcome_columns("estimator"))}

Runs that did not converge:

{failures(rows) or "- none"}

Reproduce (deterministic; a few seconds):

```bash
{COMMAND}
```

## What the numbers show

{chr(10).join(f"- {o}" for o in _observations(rows))}
"""


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="write the doc page (Markdown) here, e.g. docs/estimators.md")
    parser.add_argument("--estimators", nargs="+", metavar="NAME", help="only these estimators (default: all registered)")
    parser.add_argument("--configs", type=Path, default=CONFIGS, help="directory of the trifocal_{b..f}.toml configs")
    parser.add_argument("--verbose", action="store_true", help="report each run on stderr")
    args = parser.parse_args(argv)
    rows = run_table(args.estimators, args.configs, args.verbose)
    print(markdown_table(rows, outcome_columns("estimator")))
    print()
    print(failures(rows))
    if args.out:
        write_file(args.out.parent, args.out.name, doc_page(rows))
        print(f"\nwrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
