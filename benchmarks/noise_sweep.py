"""Transfer error of each trifocal estimator under Gaussian pixel noise.

Run:  python benchmarks/noise_sweep.py [--trials N]

Scene (seeded): cameras of experiment D at s = 0.5 (initial, current,
desired); the paper's six points for the six-point solver, and 20 random
points in the same volume (x, y in [-0.3, 0.3] m, z in [0.8, 1.4] m) for the
other methods. Noise of standard deviation sigma is added to every image
coordinate of every view. The metric is the RMS transfer error (pixels) of 50
noise-free test points (true x1, x2 -> x3 with the estimated tensor, compared
with the true x3); the table gives its median over the trials. The six-point
solution is picked against the true tensor (the servo picks against the
previous step's tensor).
"""

from __future__ import annotations

import argparse

import numpy as np

from uvservo.errors import DegenerateGeometryError
from uvservo.geometry import (
    select_trifocal_solution,
    transfer_error,
    trifocal_algebraic,
    trifocal_from_cameras,
    trifocal_linear,
    trifocal_ransac,
    trifocal_six_point,
)
from uvservo.geometry.synthetic import PAPER_POINTS, path_cameras, project

SIGMAS = (0.0, 0.5, 1.0, 1.5, 2.0)


def main(trials: int = 30, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    Ps = path_cameras("D", 0.5)
    T_true = trifocal_from_cameras(*Ps)
    box = ([-0.3, -0.3, 0.8], [0.3, 0.3, 1.4])
    X_test = rng.uniform(*box, size=(50, 3))
    test = [project(P, X_test) for P in Ps]
    six = [project(P, PAPER_POINTS) for P in Ps]

    def rms(T):
        return float(np.sqrt(np.mean(transfer_error(T, *test) ** 2)))

    methods = {
        "six-point (6 pts)": lambda s6, s20, sig: select_trifocal_solution(trifocal_six_point(*s6), reference=T_true),
        "linear (20 pts)": lambda s6, s20, sig: trifocal_linear(*s20),
        "linear+algebraic (20 pts)": lambda s6, s20, sig: trifocal_algebraic(*s20),
        "RANSAC+refine (20 pts)": lambda s6, s20, sig: trifocal_ransac(
            *s20, threshold_px=max(1.0, 5.0 * sig), seed=rng)[0],
    }
    table = {m: [] for m in methods}
    for sig in SIGMAS:
        errs = {m: [] for m in methods}
        for _ in range(trials):
            X = rng.uniform(*box, size=(20, 3))
            s20 = [project(P, X) + rng.normal(scale=sig, size=(20, 2)) for P in Ps]
            s6 = [x + rng.normal(scale=sig, size=x.shape) for x in six]
            for m, f in methods.items():
                try:
                    errs[m].append(rms(f(s6, s20, sig)))
                except DegenerateGeometryError:
                    errs[m].append(np.inf)
        for m in methods:
            table[m].append(float(np.median(errs[m])))
    head = "| method | " + " | ".join(f"sigma = {s:g} px" for s in SIGMAS) + " |"
    print(head)
    print("|---" * (len(SIGMAS) + 1) + "|")
    for m, row in table.items():
        print(f"| {m} | " + " | ".join(f"{v:.3g}" for v in row) + " |")
    print(f"\n(median over {trials} trials of the RMS transfer error of 50 noise-free test points, pixels; seed {seed})")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    main(a.trials, a.seed)
