"""Least-squares query cost against the number of remembered samples (issue 12: 10^5 costs < 2x 10^2).

M = 27 features, n = 6 joints, neighbourhood radius 0.1 rad. The memory
(``memory_size`` = P) is first filled with P samples of a random walk in
joint space (steps of 0.01 rad per joint, the spacing of servo steps) over a
smooth map; then the walk goes on, and each step is timed:

- the estimator's step, ``update(q, s)`` (it stores the sample and refits
  ``J`` from the samples within the radius) then ``jacobian(q)``, as the
  loop calls them;
- the memory alone: storing one sample and querying the neighbourhood of
  the next.

Means include the index rebuilds, which fall on a few steps only; the goal
is on the mean. Both sizes are timed in turns, in one run. Run:

    python benchmarks/bench_memory_query.py [--steps 3000] [--sizes 100 100000] [--rounds 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from uvservo.estimation import exploratory_jacobian
from uvservo_plugins.jacobian_estimators.least_squares import LeastSquaresJacobianEstimator

__all__ = ["main"]

M, N = 27, 6
STEP_RAD = 0.01
GOAL_RATIO = 2.0


def _map(seed: int):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(M, N))
    B = rng.normal(size=(M, N))
    b = rng.normal(size=M)
    return lambda q: A @ q + 0.1 * np.sin(B @ q) + b


class _Case:
    """An estimator and a bare memory, both holding ``size`` samples of a walk, and the walk's state."""

    def __init__(self, size: int, seed: int):
        self.size = size
        self.f = f = _map(seed)
        self.rng = np.random.default_rng(seed + 1)
        est = LeastSquaresJacobianEstimator(memory_size=max(size, 2), radius_rad=0.1)
        est.reset(N, M)
        q = np.zeros(N)
        samples = []
        J = exploratory_jacobian(lambda x: samples.append((x, f(x))) or samples[-1][1], q, 1e-3)
        walk = np.cumsum(self.rng.normal(0.0, STEP_RAD, (size, N)), axis=0)
        memory = est.memory
        for x in walk:  # the walk so far, stored directly (no fits)
            memory.add(x, f(x))
        q = walk[-1]
        est.initialize(q, f(q), J)
        self.est, self.q = est, q
        # the same walk in a memory of its own, for the query alone
        from uvservo.estimation import SampleMemory

        self.memory = SampleMemory(N, M, max(size, 2))
        for x in walk:
            self.memory.add(x, f(x))

    def step_estimator(self, steps: int) -> tuple[np.ndarray, float]:
        """Per-step times (s) of update + jacobian, and the mean neighbourhood size."""
        est, f, rng = self.est, self.f, self.rng
        q = self.q
        times = np.empty(steps)
        sizes = []
        for k in range(steps):
            q = q + rng.normal(0.0, STEP_RAD, N)
            s = f(q)
            t0 = time.perf_counter()
            est.update(q, s)
            est.jacobian(q)
            times[k] = time.perf_counter() - t0
            if k % 100 == 0:
                sizes.append(est.memory.query(q, 0.1).size)
        self.q = q
        return times, float(np.mean(sizes))

    def step_memory(self, steps: int) -> np.ndarray:
        """Per-step times (s) of storing one sample and querying the neighbourhood of the next."""
        memory, f, rng = self.memory, self.f, self.rng
        q = memory.last()[0]
        s = f(q)
        times = np.empty(steps)
        for k in range(steps):
            q_next = q + rng.normal(0.0, STEP_RAD, N)
            t0 = time.perf_counter()
            memory.add_unchecked(q, s)
            memory.neighbourhood_unchecked(q_next, 0.1)
            times[k] = time.perf_counter() - t0
            q, s = q_next, f(q_next)
        return times


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="timed steps per size and round")
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 100_000], help="samples remembered")
    parser.add_argument("--rounds", type=int, default=3, help="turns over the sizes (interleaved)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    cases = [_Case(size, args.seed) for size in args.sizes]
    est_times: dict[int, list[np.ndarray]] = {c.size: [] for c in cases}
    mem_times: dict[int, list[np.ndarray]] = {c.size: [] for c in cases}
    neighbours: dict[int, list[float]] = {c.size: [] for c in cases}
    per_round = max(1, args.steps // args.rounds)
    for _ in range(args.rounds):
        for c in cases:
            t, k = c.step_estimator(per_round)
            est_times[c.size].append(t)
            neighbours[c.size].append(k)
            mem_times[c.size].append(c.step_memory(per_round))

    print(f"least squares, M = {M}, n = {N}, radius 0.1 rad, walk steps {STEP_RAD} rad/joint, "
          f"{per_round * args.rounds} steps per size in {args.rounds} interleaved rounds")
    print(f"{'samples':>9} {'neighbours':>11} {'step median us':>15} {'step mean us':>13} "
          f"{'memory median us':>17} {'memory mean us':>15}")
    rows = {}
    for c in cases:
        t = np.concatenate(est_times[c.size]) * 1e6
        m = np.concatenate(mem_times[c.size]) * 1e6
        rows[c.size] = (np.median(t), np.mean(t), np.median(m), np.mean(m))
        print(f"{c.size:>9} {np.mean(neighbours[c.size]):>11.1f} {rows[c.size][0]:>15.1f} {rows[c.size][1]:>13.1f} "
              f"{rows[c.size][2]:>17.1f} {rows[c.size][3]:>15.1f}")
    small, large = min(rows), max(rows)
    ratio = rows[large][1] / rows[small][1]
    print(f"estimator step, mean: {large} samples / {small} samples = {ratio:.2f} (goal < {GOAL_RATIO:g}: "
          f"{'met' if ratio < GOAL_RATIO else 'not met'}); median ratio {rows[large][0] / rows[small][0]:.2f}")
    print(f"memory alone (store + query), mean ratio {rows[large][3] / rows[small][3]:.2f}, "
          f"median ratio {rows[large][2] / rows[small][2]:.2f}")


if __name__ == "__main__":
    main()
