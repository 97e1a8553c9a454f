"""Every feature with every estimator under every fault: the reliability matrix.

Run::

    python benchmarks/fault_matrix.py                             # print the table
    python benchmarks/fault_matrix.py --out docs/reliability.md   # write it into the doc page

With ``--out``, only the part between the page's :data:`BEGIN` and :data:`END`
markers is replaced; the hand-written sections around it (exit codes,
signals, resume) are kept. A file without the markers is written whole: a
title, then the markers and the matrix.

Each run is the kinematic ``puma560`` with the ``pinhole`` camera and the
``projected`` extractor, the proportional law (gain 0.2, beta 0.5, at most
0.5 rad/s per joint) and at most 40 iterations, under one fault of
:data:`FAULTS`. What is checked (``tests/test_fault_matrix.py`` runs the same
matrix): every run ends in a named status of ``uvservo.STATUSES`` and every
command is finite and within the law's ``max_joint_speed_rad_s``. Runs are
deterministic (``run.seed = 0``); the whole matrix takes under a minute.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import uvservo
from uvservo import Pipeline, RunConfig, ScenarioConfig

__all__ = ["FEATURES", "ESTIMATORS", "FAULTS", "Fault", "Outcome", "run_case", "run_matrix", "doc_page", "write_page",
           "BEGIN", "END", "main"]

COMMAND = "python benchmarks/fault_matrix.py --out docs/reliability.md"
#: the markers around the generated part of docs/reliability.md
BEGIN = f"<!-- the fault matrix: written by `{COMMAND}`; edit the text outside these markers -->"
END = "<!-- end of the fault matrix -->"
FEATURES = ("trifocal", "epipolar", "homography", "image-points")
ESTIMATORS = ("least-squares", "robust", "broyden", "rls", "kalman")
MAX_ITERATIONS = 40
MAX_JOINT_SPEED_RAD_S = 0.5

#: twelve points about 1 m ahead of the initial camera, well spread in x, y and depth
POINTS_12 = (
    (-0.20, -0.15, 0.90), (0.00, -0.18, 1.05), (0.20, -0.14, 0.95), (-0.18, 0.00, 1.10),
    (0.02, 0.02, 0.85), (0.19, 0.01, 1.15), (-0.21, 0.16, 0.95), (0.00, 0.19, 1.00),
    (0.18, 0.17, 1.08), (-0.10, -0.08, 1.20), (0.11, 0.09, 0.80), (-0.08, 0.10, 1.25),
)
#: the puma560's default start, degrees
Q_START_DEG = (0.0, 45.0, -185.0, -20.0, -60.0, 0.0)
SMALL_GOAL = ScenarioConfig(translation_m=(0.03, 0.03, -0.03), rotation_deg=(0.0, 0.0, 10.0))


@dataclass(frozen=True)
class Fault:
    """One fault: what is wrong, and the component parameters and scenario that make it."""

    name: str
    what: str
    robot: dict
    camera: dict
    scenario: ScenarioConfig


#: joint motion from the start to the goal of SMALL_GOAL, degrees (from the puma560's inverse kinematics)
SMALL_GOAL_MOTION_DEG = (5.0, 3.0, -2.4, 2.2, -1.6, 13.3)


def _narrow_limits(margin_deg: float) -> tuple[tuple[float, float], ...]:
    """Limits spanning the start and the goal with ``margin_deg`` to spare: any detour meets one."""
    return tuple(
        (q + min(0.0, d) - margin_deg, q + max(0.0, d) + margin_deg) for q, d in zip(Q_START_DEG, SMALL_GOAL_MOTION_DEG)
    )


FAULTS: tuple[Fault, ...] = (
    Fault("lost points", "the goal view leaves the image: desired camera turned 35 deg about its y axis",
          {}, {}, ScenarioConfig(rotation_deg=(0.0, 35.0, 0.0))),
    Fault("30 % outliers", "12 points; in every view each point, with probability 0.3, moves to a random pixel",
          {}, {"outlier_fraction": 0.3}, ScenarioConfig(points_m=POINTS_12, translation_m=(0.03, 0.03, -0.03))),
    Fault("1 px noise", "Gaussian image noise of 1 px on every coordinate",
          {}, {"noise_std_px": 1.0}, SMALL_GOAL),
    Fault("joint limit", "every joint limited to the span of its start and goal angles, 0.5 deg to spare: the "
          "teaching views about the goal (2.9 deg away) cross a limit",
          {"joint_limits_deg": _narrow_limits(0.5)}, {}, SMALL_GOAL),
    Fault("narrow joint range", "every joint limited to the span of its start and goal angles, 3.5 deg to spare",
          {"joint_limits_deg": _narrow_limits(3.5)}, {}, SMALL_GOAL),
    Fault("singular", "the start at the wrist singularity q5 = 0 (joints 4 and 6 aligned)",
          {"q_start_rad": tuple(np.deg2rad((0.0, 45.0, -185.0, -20.0, 0.0, 0.0)).tolist())}, {}, SMALL_GOAL),
)


@dataclass(frozen=True)
class Outcome:
    feature: str
    estimator: str
    fault: str
    status: str
    iterations: int
    max_speed_rad_s: float
    finite: bool
    reason: str


def run_case(feature: str, estimator: str, fault: Fault) -> Outcome:
    """One run of the matrix."""
    pipeline = Pipeline(
        robot=uvservo.make("robots", "puma560", **fault.robot),
        camera=uvservo.make("cameras", "pinhole", **fault.camera),
        extractor=uvservo.make("feature_extractors", "projected"),
        feature=uvservo.make("projective_features", feature),
        estimator=uvservo.make("jacobian_estimators", estimator),
        control=uvservo.make("control_laws", "proportional", gain=0.2, beta=0.5,
                             max_joint_speed_rad_s=MAX_JOINT_SPEED_RAD_S),
        run=RunConfig(progress=False, max_iterations=MAX_ITERATIONS, seed=0),
    )
    record = pipeline.run(fault.scenario)
    qdot = np.asarray(record.qdot, dtype=float)
    return Outcome(
        feature, estimator, fault.name, str(record.status), int(record.iterations),
        float(np.abs(qdot).max()) if qdot.size else 0.0, bool(np.isfinite(qdot).all()), str(record.reason or ""),
    )


def run_matrix(features=FEATURES, estimators=ESTIMATORS, faults=FAULTS) -> list[Outcome]:
    return [run_case(f, e, fault) for fault in faults for f in features for e in estimators]


def doc_page(outcomes: list[Outcome]) -> str:
    """The generated part of docs/reliability.md: the faults tried, one table of statuses per fault and the checks."""
    lines = [
        "## The fault matrix",
        "",
        f"Written by `{COMMAND}`; `tests/test_fault_matrix.py` runs the same matrix and checks it.",
        "",
        f"Every feature with every estimator under each fault below: the kinematic `puma560`, the `pinhole` "
        f"camera, the `projected` extractor, the `proportional` law (gain 0.2, beta 0.5, at most "
        f"{MAX_JOINT_SPEED_RAD_S} rad/s per joint), at most {MAX_ITERATIONS} iterations, `run.seed = 0`. A run "
        "passes when it ends in a named status (`uvservo.STATUSES`) with every command finite and within the "
        "law's `max_joint_speed_rad_s`. Cells give the status and the iterations run (0: the run stopped at "
        "teaching); `max_iterations` says only that 40 iterations were not enough.",
        "",
        "| fault | what is done |",
        "|---|---|",
        *[f"| {f.name} | {f.what} |" for f in FAULTS],
        "",
    ]
    passed = sum(o.finite and o.max_speed_rad_s <= MAX_JOINT_SPEED_RAD_S + 1e-12 and o.status in uvservo.STATUSES
                 for o in outcomes)
    for fault in FAULTS:
        rows = [o for o in outcomes if o.fault == fault.name]
        if not rows:
            continue
        lines += [f"## {fault.name}", "", "| feature | " + " | ".join(ESTIMATORS) + " |",
                  "|---|" + "---|" * len(ESTIMATORS)]
        for feature in FEATURES:
            cells = {o.estimator: f"{o.status} ({o.iterations})" for o in rows if o.feature == feature}
            lines.append(f"| {feature} | " + " | ".join(cells.get(e, "") for e in ESTIMATORS) + " |")
        peak = max(o.max_speed_rad_s for o in rows)
        lines += ["", f"Largest joint speed commanded: {peak:.3f} rad/s.", ""]
    lines += [
        "## Degenerate target",
        "",
        "Six coincident target points: every feature raises `DegenerateGeometryError` at `start()` (fewer "
        "than 4 distinct points for `image-points`, 6 for the others), so the run ends in "
        "`degenerate_geometry` after 0 iterations, never in `converged`.",
        "",
        f"{passed} of {len(outcomes)} runs end in a named status with finite, bounded commands.",
    ]
    return "\n".join(lines)


def write_page(path: Path, generated: str) -> None:
    """Put ``generated`` between the markers of the page at ``path``, keeping the rest; a new page when it has none."""
    text = path.read_text() if path.is_file() else ""
    if BEGIN in text and END in text and text.index(BEGIN) < text.index(END):
        head, rest = text.split(BEGIN, 1)
        tail = rest.split(END, 1)[1]
        page = f"{head}{BEGIN}\n{generated}\n{END}{tail}"
    else:
        page = f"# Reliability: what is tried and what it gives\n\n{BEGIN}\n{generated}\n{END}\n"
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(page)
    tmp.replace(path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="write the doc page here instead of printing it")
    args = parser.parse_args(argv)
    page = doc_page(run_matrix())
    if args.out:
        write_page(args.out, page)
    else:
        sys.stdout.write(page + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
