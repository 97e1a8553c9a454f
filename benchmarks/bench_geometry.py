"""Timing of the geometry estimators: median time per estimate.

Run:  python benchmarks/bench_geometry.py [--repeats N]

Plain ``time.perf_counter`` loops; every case runs on fixed, seeded data
(scene of docs/geometry.md: experiment D, s = 0.5).
"""

from __future__ import annotations

import argparse

import numpy as np

from uvservo.geometry import (
    fundamental_eight_point,
    fundamental_robust,
    homography_robust,
    normalize_tensor,
    trifocal_algebraic,
    trifocal_from_fundamental,
    trifocal_linear,
    trifocal_ransac,
    trifocal_six_point,
)
from _timing import median_time_us
from uvservo.geometry.synthetic import PAPER_POINTS, path_cameras, project


def main(repeats: int = 2000) -> None:
    rng = np.random.default_rng(0)
    Ps = path_cameras("D", 0.5)
    six = [project(P, PAPER_POINTS) for P in Ps]

    def scene(n):
        X = rng.uniform([-0.3, -0.3, 0.8], [0.3, 0.3, 1.4], size=(n, 3))
        return [project(P, X) + rng.normal(scale=0.5, size=(n, 2)) for P in Ps]

    v8, v20, v100 = scene(8), scene(20), scene(100)
    out = scene(20)
    bad = rng.choice(20, 6, replace=False)
    out[2][bad] += rng.uniform(30, 80, size=(6, 2))
    T = trifocal_six_point(*six)[0]
    F = fundamental_eight_point(v20[0], v20[2])
    Xp = rng.uniform(-1, 1, size=(50, 2))
    plane = [project(P, np.column_stack([0.3 * Xp, 1.0 + 0.1 * Xp[:, 0]])) for P in Ps[:2]]
    cases = [
        ("six-point (6 pts, all solutions)", lambda: trifocal_six_point(*six), repeats),
        ("normalize_tensor", lambda: normalize_tensor(T, reference=T), repeats),
        ("trifocal_from_fundamental", lambda: trifocal_from_fundamental(F), repeats),
        ("linear N=8", lambda: trifocal_linear(*v8), repeats // 2),
        ("linear N=20", lambda: trifocal_linear(*v20), repeats // 2),
        ("linear N=100", lambda: trifocal_linear(*v100), repeats // 4),
        ("linear+algebraic N=20", lambda: trifocal_algebraic(*v20), max(20, repeats // 40)),
        ("RANSAC N=20, 30% outl., no refine", lambda: trifocal_ransac(*out, threshold_px=3.0, seed=1, refine=False), max(20, repeats // 40)),
        ("RANSAC N=20, 30% outl., refined", lambda: trifocal_ransac(*out, threshold_px=3.0, seed=1), max(10, repeats // 100)),
        ("F eight-point N=20", lambda: fundamental_eight_point(v20[0], v20[1]), repeats // 2),
        ("F robust (USAC_MAGSAC) N=20", lambda: fundamental_robust(v20[0], v20[1], threshold_px=2.0), repeats // 4),
        ("H robust (USAC_MAGSAC) N=50", lambda: homography_robust(plane[0], plane[1], threshold_px=2.0), repeats // 4),
    ]
    print(f"{'estimate':40s} {'median':>12s} {'repeats':>8s}")
    for name, fn, n in cases:
        t = median_time_us(fn, n)
        unit = f"{t:9.1f} us" if t < 1e4 else f"{t / 1e3:9.2f} ms"
        print(f"{name:40s} {unit:>12s} {n:8d}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2000)
    main(ap.parse_args().repeats)
