"""Estimator behaviour as the current view approaches the desired one.

Run:  python benchmarks/near_convergence.py

For each experiment (B-F) and distance d = 1 - s along the path, the error of
each estimate of T(i, c, d) (unit tensors, Frobenius distance up to sign) on
noise-free data, and in the last table with 0.5 px noise (median of 20
trials, seeded):

* six-point: :func:`trifocal_six_point` on the paper's six points;
* linear-8: :func:`trifocal_linear` on the six points plus two more;
* resection: six-point once on (initial, auxiliary at s = 0.3, desired),
  triangulate, then resect the current camera from the six current points;
* and, for the desired feature T(i, d, d): linear on (i, d, d) with 8 points,
  and :func:`trifocal_from_fundamental` of the 8-point F(i, d).
"""

from __future__ import annotations

import numpy as np

from uvservo.errors import DegenerateGeometryError
from uvservo.geometry import (
    fundamental_eight_point,
    resect_camera,
    select_trifocal_solution,
    triangulate_points,
    trifocal_from_cameras,
    trifocal_from_fundamental,
    trifocal_linear,
    trifocal_six_point,
)
from uvservo.geometry.synthetic import PAPER_POINTS, path_cameras, project

DISTANCES = (0.3, 1e-1, 1e-2, 1e-3, 1e-4, 1e-6, 0.0)
EXTRA = np.array([[0.1, -0.12, 1.15], [-0.12, 0.02, 0.9]])
X8 = np.vstack([PAPER_POINTS, EXTRA])


def dist(A, B):
    A, B = A / np.linalg.norm(A), B / np.linalg.norm(B)
    return float(min(np.linalg.norm(A - B), np.linalg.norm(A + B)))


def estimates(exp, d, sigma, rng):
    Pi, Pc, Pd = path_cameras(exp, 1.0 - d)
    Pa = path_cameras(exp, 0.3)[1]
    T_true = trifocal_from_cameras(Pi, Pc, Pd)
    x = {k: project(P, X8) + rng.normal(scale=sigma, size=(8, 2)) for k, P in
         (("i", Pi), ("c", Pc), ("d", Pd), ("a", Pa))}
    out = {}
    try:
        out["six-point"] = dist(select_trifocal_solution(
            trifocal_six_point(x["i"][:6], x["c"][:6], x["d"][:6]), reference=T_true), T_true)
    except DegenerateGeometryError:
        out["six-point"] = "raises"
    try:
        out["linear-8"] = dist(trifocal_linear(x["i"], x["c"], x["d"]), T_true)
    except DegenerateGeometryError:
        out["linear-8"] = "raises"
    # teaching: frame from (i, a, d), pick the solution that resects best (no ground truth)
    best = None
    for P in cameras_from_trifocal_list(x["i"][:6], x["a"][:6], x["d"][:6]):
        X = triangulate_points(list(P), [x["i"][:6], x["a"][:6], x["d"][:6]])
        r = sum(reproj(resect_camera(X, v), X, v) for v in (x["i"][:6], x["a"][:6], x["d"][:6]))
        if best is None or r < best[0]:
            best = (r, X, P)
    _, X, P = best
    out["resection"] = dist(trifocal_from_cameras(P[0], resect_camera(X, x["c"][:6]), P[2]), T_true)
    T_dd = trifocal_from_cameras(Pi, Pd, Pd)
    out["T(i,d,d) linear-8"] = dist(trifocal_linear(x["i"], x["d"], x["d"]), T_dd)
    out["T(i,d,d) from F8"] = dist(trifocal_from_fundamental(fundamental_eight_point(x["i"], x["d"])), T_dd)
    return out


def cameras_from_trifocal_list(x1, x2, x3):
    from uvservo.geometry import six_point_cameras

    return six_point_cameras(x1, x2, x3)


def reproj(P, X, x):
    h = X @ P.T
    return float(np.sum((h[:, :2] / h[:, 2:] - x) ** 2))


def fmt(v):
    return v if isinstance(v, str) else f"{v:.1e}"


def main():
    cols = ["six-point", "linear-8", "resection", "T(i,d,d) linear-8", "T(i,d,d) from F8"]
    print("Noise-free, error of unit tensors (Frobenius, up to sign)\n")
    print("| exp | d = 1 - s | " + " | ".join(cols) + " |")
    print("|---" * (len(cols) + 2) + "|")
    for exp in "BCDEF":
        for d in DISTANCES:
            e = estimates(exp, d, 0.0, np.random.default_rng(0))
            print(f"| {exp} | {d:g} | " + " | ".join(fmt(e[c]) for c in cols) + " |")
    print("\nExperiment D, 0.5 px noise, median of 20 trials (seed 1)\n")
    print("| d = 1 - s | " + " | ".join(cols) + " |")
    print("|---" * (len(cols) + 1) + "|")
    rng = np.random.default_rng(1)
    for d in DISTANCES:
        rows = [estimates("D", d, 0.5, rng) for _ in range(20)]
        med = {}
        for c in cols:
            vals = [r[c] for r in rows if not isinstance(r[c], str)]
            med[c] = f"{np.median(vals):.2g}" + ("" if len(vals) == 20 else f" ({20 - len(vals)} raise)") if vals else "raises"
        print(f"| {d:g} | " + " | ".join(med[c] for c in cols) + " |")


if __name__ == "__main__":
    main()
