"""Compare the projective feature types on the paper's experiments B-F.

Run::

    python examples/compare_features.py                            # print the table
    python examples/compare_features.py --out docs/features.md     # rewrite the doc page's table
    python examples/compare_features.py --plot runs/features       # also save figures

Each run is a paper experiment config (``examples/configs/trifocal_{b..f}.toml``:
least-squares Jacobian estimator, proportional law, ``run.seed = 0``; F with
its config's ``beta = 0.05``) with ``feature.name`` overridden to
``trifocal``, ``epipolar``, ``homography`` or ``image-points``. Every run is
deterministic; all twenty take a few seconds. ``--plot DIR`` needs
matplotlib and writes, per experiment, the overlaid figures of ``uvservo
compare`` into ``DIR/<experiment>/`` (PNG and SVG): the camera-centre
trajectories (world x-y-z, metres), the feature and image errors against the
iteration, one curve per feature type, and the image paths of the points.
``--out`` rewrites the page above its hand-written sections and keeps
everything from ``KEPT_FROM`` ("## Lens distortion") on as it is: those
sections are measured by ``benchmarks/distortion_goals.py`` and the
planar-target configs, not by this script. The same comparison on one experiment from the command line::

    uvservo compare examples/configs/trifocal_f.toml --vary feature.name=trifocal,epipolar,homography,image-points
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from uvservo.output import write_file
from uvservo.plotting import RunData
from uvservo.study import Row, run
from uvservo.study.figures import compare_figures
from uvservo.study.reproduce import PAPER_EXPERIMENTS
from uvservo.study.tables import failures, markdown_table, outcome_columns

__all__ = [
    "EXPERIMENTS",
    "FEATURES",
    "FEATURE_NOTES",
    "run_one",
    "run_all",
    "unlimited_reruns",
    "plot",
    "KEPT_FROM",
    "split_page",
    "doc_page",
    "main",
]

CONFIGS = Path(__file__).resolve().parent / "configs"
COMMAND = "python examples/compare_features.py --out docs/features.md"
#: the page from this heading on is written by hand (from other measurements); ``--out`` keeps it unchanged
KEPT_FROM = "\n## Lens distortion\n"

#: (label, config stem, overrides)
EXPERIMENTS = PAPER_EXPERIMENTS

FEATURES = ("trifocal", "epipolar", "homography", "image-points")

#: what each built-in feature is, from its docstring
FEATURE_NOTES: dict[str, str] = {
    "trifocal": (
        "the paper's feature: the 27 elements of the trifocal tensor `T(initial, current, desired)` in image "
        "coordinates normalized by a similarity fixed at teaching (`feature.coordinates = \"normalized\"`, the "
        "default; `\"pixel\"` is available), unit Frobenius norm, sign fixed by cheirality, vectorised as `T.reshape(27)` "
        "(`T[i, j, k] = T_i^{jk}`). `s_desired = T(initial, desired, desired)`, taken from the teaching frame "
        "(six points in two views do not determine it)."
    ),
    "epipolar": (
        "the two fundamental matrices and four epipoles of the pairs (initial, current) and (current, desired): "
        "`s = [vec F(i, c), vec F(c, d), e_i(c), e_c(i), e_c(d), e_d(c)]` (30 elements), in the same normalized "
        "image coordinates as `trifocal`, "
        "cheirality-signed and *not* normalised, since `F(c, d)` and the epipoles of (c, d) vanish at the goal."
    ),
    "homography": (
        "`vec H` (9 elements) of the homography from the current to the desired view induced by the virtual "
        "plane through three of the scene points (so the target need not be planar), unit Frobenius norm; at "
        "the goal `H = I / sqrt(3)`. On a planar target (`feature.planar = \"auto\"`, the default) `H` is fitted "
        "directly to all the points instead (see \"Planar and non-planar targets\" below)."
    ),
    "image-points": (
        "the classical uncalibrated image-based feature: the stacked pixel coordinates "
        "`[u1, v1, u2, v2, ...]` (12 elements for six points) of the current view. It needs no projective "
        "frame."
    ),
}


def run_one(label: str, stem: str, overrides: tuple[str, ...], feature: str, configs: Path = CONFIGS) -> Row:
    """Run config ``stem`` with ``overrides`` and ``feature.name=feature``; its row, with the record's arrays."""
    return run(configs / f"{stem}.toml", [*overrides, f"feature.name={feature}"], label=feature,
               tags={"experiment": label, "component": feature}, records=True)


def _centres(r: Row) -> np.ndarray:
    """(K, 3) camera centres, world, m."""
    return r.arrays["true_T_world_cam"][:, :3, 3].reshape(-1, 3)


def _goal(r: Row) -> np.ndarray:
    """(3,) desired camera centre."""
    Td = r.arrays["true_T_world_cam_desired"]
    return Td[:3, 3] if Td.shape == (4, 4) else np.full(3, np.nan)


def run_all(features=FEATURES, configs: Path = CONFIGS, verbose: bool = False) -> list[Row]:
    """Every (experiment, feature) pair, experiments outermost."""
    runs = []
    for label, stem, overrides in EXPERIMENTS:
        for feature in features:
            run = run_one(label, stem, overrides, feature, configs)
            if verbose:
                print(f"  {label} {feature:<13} {run.status}", file=sys.stderr)
            runs.append(run)
    return runs


def plot(runs: list[Row], directory: Path) -> list[Path]:
    """The overlaid figures of ``uvservo compare`` for each experiment, into ``directory/<experiment>/``; the paths."""
    paths = []
    for label in dict.fromkeys(r.experiment for r in runs):
        mine = [RunData(r.arrays, r.summary, r.component) for r in runs if r.experiment == label]
        d = Path(directory) / label.lower()
        paths += [d / p for p in compare_figures(mine, lambda rel, data: write_file(d, rel, data),
                                                 f"experiment {label}, one run per feature type")]
    return paths


#: joint limits lifted (degrees), to see where a run stopped by a joint limit would have gone
NO_LIMITS = "robot.joint_limits_deg=" + str([[-1000, 1000]] * 6).replace(" ", "")


def unlimited_reruns(runs: list[Row], configs: Path = CONFIGS) -> list[Row]:
    """Re-run every ``joint_limit`` failure of ``runs`` with the joint limits lifted."""
    stems = {label: (stem, overrides) for label, stem, overrides in EXPERIMENTS}
    out = []
    for r in runs:
        if r.status == "joint_limit" and r.experiment in stems:
            stem, overrides = stems[r.experiment]
            out.append(run_one(r.experiment, stem, (*overrides, NO_LIMITS), r.component, configs))
    return out


def _retreat(r: Row) -> str:
    return f"{r.max_retreat_m:.3f} m" if r.max_retreat_m >= 5e-4 else "none (below 1 mm)"


def _observations(runs: list[Row], reruns: list[Row] = ()) -> list[str]:
    """Facts computed from ``runs`` and ``reruns`` (no interpretation)."""
    out = [f"{sum(r.status == 'converged' for r in runs)} of {len(runs)} runs converged."]
    for name in dict.fromkeys(r.component for r in runs):
        mine = [r for r in runs if r.component == name]
        conv = [r for r in mine if r.status == "converged"]
        text = f"`{name}` converged on {len(conv)} of {len(mine)} experiments"
        if conv:
            its = [r.iterations for r in conv]
            worst = max(conv, key=lambda r: r.max_retreat_m)
            text += (
                f" ({min(its)}-{max(its)} iterations, at most {max(r.position_error_mm for r in conv):.3f} mm and "
                f"{max(r.rotation_error_deg for r in conv):.4f} deg from the goal; largest retreat "
                + (f"{worst.max_retreat_m:.3f} m, on {worst.experiment})" if worst.max_retreat_m >= 5e-4 else "below 1 mm)")
            )
        out.append(text + ".")
    for r in runs:
        if r.status != "converged":
            d = np.linalg.norm(_centres(r) - _goal(r), axis=1)
            out.append(
                f"On {r.experiment}, `{r.component}` stopped with `{r.status}` after {r.iterations} command(s): "
                f"{r.reason}. Retreat: {_retreat(r)}; the camera centre started "
                f"{d[0]:.3f} m and ended {d[-1]:.3f} m from the goal centre, "
                f"{r.rotation_error_deg:.1f} deg from the goal orientation; points "
                f"{'left' if r.points_left_image else 'never left'} the image."
            )
    for r in reruns:
        out.append(
            f"With the joint limits lifted (`{NO_LIMITS}`), `{r.component}` on {r.experiment} ends "
            f"`{r.status}` after {r.iterations} command(s) ({r.reason}); retreat {_retreat(r)}, "
            f"{r.rotation_error_deg:.1f} deg from the goal orientation."
        )
    return out


def split_page(text: str) -> tuple[str, str]:
    """Split a features page into its generated part and its hand-written part.

    Parameters
    ----------
    text : str
        The page, e.g. the committed ``docs/features.md``.

    Returns
    -------
    generated : str
        Everything before ``KEPT_FROM`` (the whole text when it has no such heading).
    kept : str
        ``KEPT_FROM`` and everything after it, unchanged; ``""`` when absent.
    """
    head, marker, tail = text.partition(KEPT_FROM)
    return head, marker + tail


def doc_page(runs: list[Row], reruns: list[Row] = (), previous: str = "") -> str:
    """The Markdown page ``docs/features.md``.

    Parameters
    ----------
    runs, reruns : list of Row
        From :func:`run_all` and :func:`unlimited_reruns`.
    previous : str, optional
        The page as it stands; its hand-written part (``KEPT_FROM`` on, see
        :func:`split_page`) is appended unchanged. Empty: the generated part only.
    """
    return _generated_page(runs, reruns) + split_page(previous)[1]


def _generated_page(runs: list[Row], reruns: list[Row]) -> str:
    names = list(dict.fromkeys(r.component for r in runs))
    intro = "\n".join(f"- **`{n}`**: {FEATURE_NOTES.get(n, '(third-party feature)')}" for n in names)
    return f"""# Projective features compared

A projective feature maps the image points of the initial, current and
desired views to a feature vector `s (M,)` whose goal value `s_desired` is
fixed at teaching; the controller drives `s - s_desired` to zero with an
estimated Jacobian. None of them uses the camera intrinsics or the scene
structure.

`trifocal`, `epipolar` and `homography` are computed in a *fixed projective
frame* (`uvservo.geometry.frame`): six points in two views do not determine
their epipolar geometry, so at teaching the six-point solver runs once on the
initial, desired and an auxiliary view and fixes the six scene points and the
initial and desired cameras up to a 3D projectivity, refined by alternating
resection and triangulation. Every later view's camera is then resected from
the points (linear, and well-posed whatever the current view is), and any
multi-view quantity of (initial, current, desired) follows from cameras.
Camera signs follow cheirality (the points lie in front of every camera), so
these features have a definite sign along any path.

{intro}

## Measured

Each row is one paper experiment config (`examples/configs/trifocal_{{b..f}}.toml`:
kinematic PUMA 560, pinhole camera, six points, the paper's least-squares
Jacobian estimator, the proportional law with `gain = 0.2`, `beta = 0.5`;
F with its config's `beta = 0.05`; `run.seed = 0`) with `feature.name`
overridden. B: translation [5.4, 5.4, -5.4] cm; C: 17.9 cm along the optical
axis; D: rotation [-35.2, -14.5, -12.8] deg about the target centroid and
translation [8.6, 8.6, -8.6] cm; E: 85 deg about and 25 cm along the optical
axis; F: 170 deg about and 50 cm along the optical axis.

Columns: *iterations* is the number of control commands sent; *explorations*
the number of exploration episodes during the loop, the initial one
included; position and rotation errors are those of the final camera pose
against the goal pose; *max retreat* is how far the camera centre got from
the target centroid beyond the larger of its start and goal distances;
*points left image* says whether any point was ever outside the image. A run
converges when every point stays within `run.tolerance_px` of its goal, so
the convergence test is the same whatever the feature.

{markdown_table(runs, outcome_columns("feature"))}

Runs that did not converge:

{failures(runs) or "- none"}

Reproduce (deterministic; a few seconds). `--plot DIR` also saves, per
experiment, the camera-centre trajectories and the feature and image errors
against the iteration:

```bash
{COMMAND}
python examples/compare_features.py --plot runs/features
```

## Observations

Classical image-point IBVS is expected to retreat or fail on F: under a
rotation of nearly 180 deg about the optical axis, driving each point along
a straight image line toward its goal passes near the image centre, and the
law on pixel coordinates answers with a large motion back along the optical
axis (the camera retreat of image-based servoing that the paper's projective
features are meant to avoid). The table's F rows are with the PUMA 560's
joint limits; the last observations re-run the joint-limit failures with
the limits lifted, to show where those runs were heading. What was measured:

{chr(10).join(f"- {o}" for o in _observations(runs, reruns))}
"""


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="write the doc page (Markdown) here, e.g. docs/features.md")
    parser.add_argument("--plot", type=Path, metavar="DIR", help="save one figure per experiment in DIR (needs matplotlib)")
    parser.add_argument("--features", nargs="+", default=list(FEATURES), metavar="NAME", help="feature types to compare")
    parser.add_argument("--configs", type=Path, default=CONFIGS, help="directory of the trifocal_{b..f}.toml configs")
    parser.add_argument("--verbose", action="store_true", help="report each run on stderr")
    args = parser.parse_args(argv)
    runs = run_all(args.features, args.configs, args.verbose)
    print(markdown_table(runs, outcome_columns("feature")))
    print()
    print(failures(runs))
    reruns = unlimited_reruns(runs, args.configs)
    for r in reruns:
        print(f"- {r.experiment}, {r.component}, joint limits lifted: `{r.status}` after {r.iterations}: {r.reason}")
    if args.out:
        previous = args.out.read_text() if args.out.is_file() else ""
        write_file(args.out.parent, args.out.name, doc_page(runs, reruns, previous))
        print(f"\nwrote {args.out}", file=sys.stderr)
    if args.plot:
        for path in plot(runs, args.plot):
            print(f"wrote {path}", file=sys.stderr)


if __name__ == "__main__":
    main()
