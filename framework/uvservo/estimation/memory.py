"""Bounded sensory-motor memory with joint-space neighbourhood queries.

The paper's ``N(q_c) = {q_p : ||q_c - q_p|| < r, p = 1..P}`` (eq. 6) over the
last ``P`` samples. Samples live in a ring buffer (FIFO eviction). A
``scipy.spatial.cKDTree`` indexes the samples present at its last rebuild;
samples added since then sit in a small unindexed buffer that is searched by
brute force, and the tree is rebuilt only when that buffer outgrows
``rebuild_every``. A query thus costs ``O(log P + rebuild_every + K)``, and
a rebuild ``O(P log P)`` every ``rebuild_every`` inserts. Indexed samples
evicted since the rebuild are filtered out by sequence number.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from uvservo.estimation.checks import as_vector

__all__ = ["SampleMemory"]

# candidates come from the tree with a slightly larger radius and are then
# filtered with the exact strict test, so the tree's own rounding never decides
_RADIUS_SLACK = 1e-9


class SampleMemory:
    """FIFO memory of ``(q, s)`` samples with radius queries in joint space.

    Every sample gets a sequence number (0, 1, 2, ... in insertion order);
    queries return sequence numbers in increasing order.

    Parameters
    ----------
    n_joints : int
        n, length of ``q``.
    n_features : int
        M, length of ``s``.
    capacity : int
        P, samples kept; the oldest is evicted beyond it.
    rebuild_every : int, optional
        Size of the unindexed recent buffer that triggers a tree rebuild;
        default ``max(16, sqrt(capacity))``.
    """

    def __init__(self, n_joints: int, n_features: int, capacity: int, *, rebuild_every: int | None = None):
        for name, value, low in (("n_joints", n_joints, 1), ("n_features", n_features, 1), ("capacity", capacity, 1)):
            if int(value) != value or value < low:
                raise ValueError(f"SampleMemory: {name} must be an integer >= {low}, got {value!r}")
        if rebuild_every is None:
            rebuild_every = max(16, int(math.isqrt(int(capacity))))
        if int(rebuild_every) != rebuild_every or rebuild_every < 1:
            raise ValueError(f"SampleMemory: rebuild_every must be an integer >= 1, got {rebuild_every!r}")
        self.n_joints = int(n_joints)
        self.n_features = int(n_features)
        self.capacity = int(capacity)
        self.rebuild_every = int(rebuild_every)
        self._q = np.empty((self.capacity, self.n_joints))
        self._s = np.empty((self.capacity, self.n_features))
        self.clear()

    # ------------------------------------------------------------ state

    def clear(self) -> None:
        """Forget every sample (sequence numbers keep counting)."""
        count = getattr(self, "_count", 0)
        self._count = count
        self._first = count
        self._tree: cKDTree | None = None
        self._tree_seq = np.empty(0, dtype=np.int64)
        self._tree_first = count
        self._tree_upto = count
        self.rebuilds = 0

    @property
    def oldest(self) -> int:
        """Sequence number of the oldest live sample (== ``next_seq`` when empty)."""
        return max(self._first, self._count - self.capacity)

    @property
    def next_seq(self) -> int:
        """Sequence number the next added sample will get."""
        return self._count

    def __len__(self) -> int:
        return self._count - self.oldest

    def add(self, q: np.ndarray, s: np.ndarray) -> int:
        """Store a sample ``q (n,)`` rad, ``s (M,)``; return its sequence number."""
        q = as_vector(q, self.n_joints, "q", "SampleMemory.add")
        s = as_vector(s, self.n_features, "s", "SampleMemory.add")
        return self._add(q, s)

    def _add(self, q: np.ndarray, s: np.ndarray) -> int:
        """:meth:`add` for an already checked sample."""
        seq = self._count
        slot = seq % self.capacity
        self._q[slot] = q
        self._s[slot] = s
        self._count += 1
        oldest = max(self._first, self._count - self.capacity)
        if self._count - max(self._tree_upto, oldest) > self.rebuild_every:
            self._rebuild()
        return seq

    # -- the unchecked fast path for estimators that call it every step
    def add_unchecked(self, q: np.ndarray, s: np.ndarray) -> int:
        """:meth:`add` without input checks: ``q (n,)`` and ``s (M,)`` must be finite float arrays of the
        memory's sizes (the caller checked them)."""
        return self._add(q, s)

    def neighbourhood_unchecked(self, q_c: np.ndarray, radius: float):
        """The samples with ``||q_c - q_p|| < radius``, unchecked: ``q_c (n,)`` finite, ``radius > 0``.

        Returns ascending sequence numbers ``(K,)``, their ring slots ``(K,)``
        (rows of :attr:`q_buffer` and :attr:`s_buffer`), the distances ``(K,)``
        and ``Q - q_c (K, n)`` (a fresh array the caller may overwrite).
        """
        return self._neighbourhood(q_c, radius)

    @property
    def q_buffer(self) -> np.ndarray:
        """``(capacity, n)`` the ring of joint samples, by slot (read only: not a copy)."""
        return self._q

    @property
    def s_buffer(self) -> np.ndarray:
        """``(capacity, M)`` the ring of feature samples, by slot (read only: not a copy)."""
        return self._s

    def discard_before(self, seq: int) -> None:
        """Drop every sample with a sequence number below ``seq``."""
        self._first = max(self._first, min(int(seq), self._count))
        if self._tree is not None and self._tree_seq.size and self._tree_seq[0] < self.oldest:
            self._rebuild()

    def _rebuild(self) -> None:
        seqs = np.arange(self.oldest, self._count, dtype=np.int64)
        self._tree_seq = seqs
        self._tree_first = self.oldest  # the tree's point i is sample _tree_first + i
        self._tree_upto = self._count
        self._tree = cKDTree(self._q[seqs % self.capacity]) if seqs.size else None
        self.rebuilds += 1

    # ------------------------------------------------------------ reading

    def get(self, seqs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joints ``(K, n)`` and features ``(K, M)`` of live samples ``seqs (K,)``."""
        seqs = np.asarray(seqs, dtype=np.int64)
        if seqs.size and (seqs.min() < self.oldest or seqs.max() >= self._count):
            raise KeyError(
                f"SampleMemory.get: live sequence numbers are [{self.oldest}, {self._count}), "
                f"got values in [{seqs.min()}, {seqs.max()}]"
            )
        slots = seqs % self.capacity
        return self._q[slots], self._s[slots]  # fancy indexing copies

    def samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All live samples in insertion order: ``seqs (P,)``, ``Q (P, n)``, ``S (P, M)``."""
        seqs = np.arange(self.oldest, self._count, dtype=np.int64)
        Q, S = self.get(seqs)
        return seqs, Q, S

    def last(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The most recent live sample ``(q, s)``, or None when empty."""
        if len(self) == 0:
            return None
        slot = (self._count - 1) % self.capacity
        return self._q[slot].copy(), self._s[slot].copy()

    def query(self, q_c: np.ndarray, radius: float) -> np.ndarray:
        """Sequence numbers ``(K,)`` of live samples with ``||q_c - q_p|| < radius``, ascending."""
        q_c = as_vector(q_c, self.n_joints, "q_c", "SampleMemory.query")
        if not radius > 0:
            raise ValueError(f"SampleMemory.query: radius must be > 0, got {radius}")
        return self._neighbourhood(q_c, radius)[0]

    def neighbours(self, q_c: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``seqs (K,)``, ``Q (K, n)``, ``S (K, M)`` of the samples within ``radius`` of ``q_c``."""
        q_c = as_vector(q_c, self.n_joints, "q_c", "SampleMemory.neighbours")
        if not radius > 0:
            raise ValueError(f"SampleMemory.neighbours: radius must be > 0, got {radius}")
        seqs, slots, _, _ = self._neighbourhood(q_c, radius)
        return seqs, self._q.take(slots, axis=0), self._s.take(slots, axis=0)

    def _neighbourhood(self, q_c: np.ndarray, radius: float):
        """Unchecked query of the samples with ``||q_c - q_p|| < radius``.

        Returns ascending ``seqs (K,)``, their ring ``slots (K,)`` (rows of
        ``_q`` and ``_s``), the distances ``(K,)`` and ``Q - q_c (K, n)``.
        """
        count = self._count
        oldest = max(self._first, count - self.capacity)
        start = max(self._tree_upto, oldest)
        if self._tree is not None:
            # sorted tree indices, then the recent samples: ascending sequence numbers
            idx = self._tree.query_ball_point(q_c, radius * (1.0 + _RADIUS_SLACK), return_sorted=True)
            base = self._tree_first
            idx.extend(range(start - base, count - base))
            seqs = np.fromiter(idx, np.int64, len(idx))
            seqs += base
            if seqs.size and seqs[0] < oldest:  # evicted since the rebuild
                seqs = seqs.compress(seqs >= oldest)
        else:
            seqs = np.arange(start, count, dtype=np.int64)
        slots = seqs % self.capacity
        diff = self._q.take(slots, axis=0)
        diff -= q_c
        # the arithmetic of np.linalg.norm(Q - q_c, axis=1), so ties at the radius agree with it
        d = np.add.reduce(diff * diff, axis=1)
        np.sqrt(d, out=d)
        keep = d < radius
        if np.count_nonzero(keep) == keep.size:
            return seqs, slots, d, diff
        return seqs.compress(keep), slots.compress(keep), d.compress(keep), diff.compress(keep, axis=0)
