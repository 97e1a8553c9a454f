"""KD-tree neighbourhood of the sample memory against brute force."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from helpers import brute_force_neighbours
from uvservo.estimation import SampleMemory


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    capacity=st.integers(1, 60),
    rebuild_every=st.integers(1, 20),
    n_inserts=st.integers(0, 200),
    discard=st.integers(0, 250),
    radius=st.floats(0.05, 1.5),
)
def test_neighbourhood_agrees_withbrute_force_neighbours(seed, capacity, rebuild_every, n_inserts, discard, radius):
    rng = np.random.default_rng(seed)
    memory = SampleMemory(3, 2, capacity, rebuild_every=rebuild_every)
    # coarse grid values make ties and duplicates likely
    points = np.round(rng.uniform(-1, 1, size=(n_inserts, 3)), 1)
    for k, q in enumerate(points):
        assert memory.add(q, np.r_[k, -k]) == k
        if k % 7 == 0:
            q_c = np.round(rng.uniform(-1, 1, size=3), 1)
            np.testing.assert_array_equal(memory.query(q_c, radius), brute_force_neighbours(memory, q_c, radius))
    assert len(memory) == min(n_inserts, capacity)
    memory.discard_before(discard)
    assert len(memory) == max(0, n_inserts - max(discard, n_inserts - capacity))
    for q_c in np.round(rng.uniform(-1, 1, size=(5, 3)), 1):
        expected = brute_force_neighbours(memory, q_c, radius)
        seqs, Q, S = memory.neighbours(q_c, radius)
        np.testing.assert_array_equal(seqs, expected)
        # the returned samples are the ones stored under those sequence numbers
        np.testing.assert_array_equal(S[:, 0], seqs)
        assert np.all(np.linalg.norm(Q - q_c, axis=1) < radius)
        assert np.all(seqs >= n_inserts - capacity)  # evicted samples never come back


def test_tree_is_not_rebuilt_on_every_insert():
    rng = np.random.default_rng(0)
    small = SampleMemory(6, 27, 200)
    for _ in range(1000):
        small.add(rng.normal(size=6), rng.normal(size=27))
    # up to 4 x 64 live samples are scanned, without an index
    assert small.rebuild_every == 64
    assert small.rebuilds == 0 and not small.indexed
    assert len(small) == 200 and small.oldest == 800
    memory = SampleMemory(6, 27, 5000)
    for _ in range(5000):
        memory.add(rng.normal(size=6), rng.normal(size=27))
    assert memory.indexed
    assert memory.rebuilds <= 5000 // 64 + 1


def test_strict_radius_and_errors():
    memory = SampleMemory(2, 1, 10)
    memory.add(np.array([1.0, 0.0]), np.array([0.0]))
    assert memory.query(np.zeros(2), 1.0).size == 0  # ||q_c - q_p|| < r is strict
    assert memory.query(np.zeros(2), 1.0 + 1e-12).tolist() == [0]
    with pytest.raises(ValueError, match=r"q must have shape \(2,\), got \(3,\)"):
        memory.add(np.zeros(3), np.zeros(1))
    with pytest.raises(ValueError, match="radius must be > 0"):
        memory.query(np.zeros(2), 0.0)
    with pytest.raises(ValueError, match="capacity must be an integer >= 1"):
        SampleMemory(2, 1, 0)
    memory.clear()
    assert len(memory) == 0 and memory.last() is None and memory.next_seq == 1
