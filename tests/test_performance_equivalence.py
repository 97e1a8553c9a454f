"""The fast paths give what the plain computations give.

Each test runs a fast path of issue 12 against the straightforward
computation it replaces: the sample memory's indexed neighbourhood query
against brute force, and the least-squares estimator with and without the
index. No timing here: the figures are in ``benchmarks/``.
"""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from uvservo.estimation import SampleMemory
from uvservo_plugins.jacobian_estimators.least_squares import LeastSquaresJacobianEstimator


def _brute_force(memory, q_c, radius):
    seqs, Q, _ = memory.samples()
    return seqs[np.linalg.norm(Q - q_c, axis=1) < radius]


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    capacity=st.integers(2, 400),
    rebuild_every=st.integers(1, 6),
    n_inserts=st.integers(0, 900),
    radius=st.floats(0.02, 0.6),
    step=st.sampled_from([0.0, 0.01, 0.05]),
)
def test_memory_neighbourhood_is_the_brute_force_one(seed, capacity, rebuild_every, n_inserts, radius, step):
    """Scanned, one-tree and two-tree queries, through wrap-around and eviction, return the brute-force set."""
    rng = np.random.default_rng(seed)
    memory = SampleMemory(4, 3, capacity, rebuild_every=rebuild_every)
    # a walk (step > 0) or a coarse grid (step 0: ties and duplicates)
    if step:
        points = np.cumsum(rng.normal(0.0, step, size=(n_inserts, 4)), axis=0)
    else:
        points = np.round(rng.uniform(-0.5, 0.5, size=(n_inserts, 4)), 1)
    seen_two_trees = False
    for k, q in enumerate(points):
        memory.add(q, np.array([k, -k, 0.0]))
        if k % 5 == 0:
            q_c = q + (rng.normal(0.0, radius / 2, 4) if step else 0.0)
            seqs, slots, dist, diff = memory.neighbourhood_unchecked(q_c, radius)
            np.testing.assert_array_equal(seqs, _brute_force(memory, q_c, radius))
            np.testing.assert_array_equal(memory.s_buffer[slots, 0], seqs)  # the slots hold those samples
            np.testing.assert_array_equal(diff, memory.q_buffer[slots] - q_c)
            np.testing.assert_array_equal(dist, np.linalg.norm(diff, axis=1))
            seen_two_trees |= memory._recent is not None
        if k == n_inserts // 2 and k % 3 == 0:
            memory.discard_before(k - capacity // 3)
    assert len(memory) <= capacity
    if n_inserts > 64 * rebuild_every + 2 * capacity and capacity > 64 * rebuild_every:
        assert memory.indexed


def test_memory_goes_through_every_regime():
    """One memory, filled well past its capacity, is scanned, then indexed by one tree, then by two."""
    rng = np.random.default_rng(1)
    memory = SampleMemory(6, 2, 2000, rebuild_every=4)
    regimes = set()
    walk = np.cumsum(rng.normal(0.0, 0.01, size=(3000, 6)), axis=0)
    for k, q in enumerate(walk):
        memory.add(q, np.array([k, 0.0]))
        regimes.add("scan" if not memory.indexed else ("two trees" if memory._recent is not None else "one tree"))
        if k % 37 == 0:
            np.testing.assert_array_equal(memory.query(q, 0.1), _brute_force(memory, q, 0.1))
    assert regimes == {"scan", "one tree", "two trees"}


def _walk_estimates(rebuild_every: int, steps: int = 400) -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    A = rng.normal(size=(5, 6))
    f = lambda q: A @ q + 0.1 * np.sin(q).sum()  # noqa: E731
    est = LeastSquaresJacobianEstimator(memory_size=300, rebuild_every=rebuild_every, radius_rad=0.08)
    est.reset(6, 5)
    q = np.zeros(6)
    est.initialize(q, f(q), A + 0.01)
    out = []
    for _ in range(steps):
        q = q + rng.normal(0.0, 0.01, 6)
        est.update(q, f(q))
        out.append(est.jacobian(q))
    return out


def test_least_squares_estimates_do_not_depend_on_the_index():
    """The same samples give bit-identical Jacobians whether the memory is scanned or indexed."""
    scanned = _walk_estimates(rebuild_every=10**6)
    indexed = _walk_estimates(rebuild_every=1)
    for J_scan, J_index in zip(scanned, indexed):
        np.testing.assert_array_equal(J_scan, J_index)
