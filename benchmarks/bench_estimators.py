"""Median wall time of one control step (update + jacobian) per Jacobian estimator.

M = 27 features, n = 6 joints, memory 500 samples (memory-based estimators),
on a random walk over an affine map after the usual exploratory start.

Run: ``python benchmarks/bench_estimators.py [--repeats 2000] [--seed 0] [--radius-rad 0.1]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from uvservo.estimation import exploratory_jacobian
from uvservo_plugins.jacobian_estimators.broyden import BroydenJacobianEstimator
from uvservo_plugins.jacobian_estimators.kalman import KalmanJacobianEstimator
from uvservo_plugins.jacobian_estimators.least_squares import LeastSquaresJacobianEstimator
from uvservo_plugins.jacobian_estimators.rls import RlsJacobianEstimator
from uvservo_plugins.jacobian_estimators.robust import RobustJacobianEstimator

__all__ = ["bench", "main"]

M, N, MEMORY = 27, 6, 500


def _cases(radius_rad: float):
    return [
        ("broyden", lambda: BroydenJacobianEstimator()),
        ("rls", lambda: RlsJacobianEstimator()),
        ("kalman", lambda: KalmanJacobianEstimator()),
        ("kalman (full)", lambda: KalmanJacobianEstimator(covariance="full")),
        ("least-squares", lambda: LeastSquaresJacobianEstimator(memory_size=MEMORY, radius_rad=radius_rad)),
        ("robust (tukey)", lambda: RobustJacobianEstimator(memory_size=MEMORY, radius_rad=radius_rad)),
        ("robust (huber)", lambda: RobustJacobianEstimator(memory_size=MEMORY, radius_rad=radius_rad, loss="huber")),
    ]


def bench(make, repeats: int, seed: int, step_rad: float = 0.01) -> tuple[np.ndarray, int]:
    """Per-step times (s) of ``update(q, s); jacobian(q)`` and the mean neighbourhood size."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(M, N))
    b = rng.normal(size=M)

    def f(q):
        return A @ q + b + 1e-6 * rng.normal(size=M)

    est = make()
    est.reset(N, M)
    q = np.zeros(N)
    samples = []
    J = exploratory_jacobian(lambda x: samples.append((x, f(x))) or samples[-1][1], q, 1e-3)
    for x, s in samples:
        est.update(x, s)
    est.initialize(q, f(q), J)
    # fill the memory first, so the timed steps see a full one with evictions
    for _ in range(MEMORY):
        q = q + step_rad * rng.normal(size=N)
        est.update(q, f(q))
        est.jacobian(q)
    times = np.empty(repeats)
    sizes = []
    for k in range(repeats):
        q = q + step_rad * rng.normal(size=N)
        s = f(q)
        t0 = time.perf_counter()
        est.update(q, s)
        est.jacobian(q)
        times[k] = time.perf_counter() - t0
        memory = getattr(est, "memory", None)
        if memory is not None and k % 50 == 0:
            sizes.append(memory.query(q, est.config.radius_rad).size)
    return times, int(np.mean(sizes)) if sizes else 0


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--radius-rad", type=float, default=0.1, help="neighbourhood radius of the memory-based ones")
    args = parser.parse_args(argv)
    print(f"update + jacobian, M = {M}, n = {N}, memory = {MEMORY}, {args.repeats} repeats, seed {args.seed}, "
          f"radius {args.radius_rad} rad")
    print(f"{'estimator':<16} {'median us':>10} {'p90 us':>10} {'neighbours':>11}")
    for name, make in _cases(args.radius_rad):
        repeats = args.repeats if "full" not in name else max(50, args.repeats // 10)
        times, neighbours = bench(make, repeats, args.seed)
        nb = str(neighbours) if neighbours else "-"
        print(f"{name:<16} {np.median(times) * 1e6:>10.1f} {np.percentile(times, 90) * 1e6:>10.1f} {nb:>11}")


if __name__ == "__main__":
    main()
