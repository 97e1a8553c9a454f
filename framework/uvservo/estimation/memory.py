"""Bounded sensory-motor memory with joint-space neighbourhood queries.

The paper's ``N(q_c) = {q_p : ||q_c - q_p|| < r, p = 1..P}`` (eq. 6) over the
last ``P`` samples. Samples live in a ring buffer (FIFO eviction: the oldest
goes when a sample beyond ``P`` comes). Every query is exact: the samples it
returns are those whose distance, computed as ``np.linalg.norm(Q - q_c,
axis=1)`` computes it, is below ``r``, in insertion order, whatever index
found them.

How they are found depends on how many samples are live:

- up to ``4 rebuild_every`` (256 by default), by one vectorized scan of them
  all: no index to build, and the cheapest query at that size;
- beyond, through ``scipy.spatial.cKDTree`` indexes and an unindexed tail,
  the samples added since the last rebuild, which is scanned. When the tail
  outgrows ``rebuild_every``, it is indexed: up to ``64 rebuild_every``
  (4096) live samples, by rebuilding one tree over them all; beyond, by rebuilding a *recent* tree
  over itself and the tail, and only once that tree outgrows
  ``sqrt(4 rebuild_every P)`` samples, the *old* tree over every live
  sample. A query then costs two tree queries and a scan of at most
  ``rebuild_every`` samples, and rebuilds ``O(sqrt(P / rebuild_every) log
  P)`` per insert on average, so that a memory of 10^5 samples answers at
  about the cost of one of 10^2 (``benchmarks/bench_memory_query.py``).
  Indexed samples evicted since a rebuild are filtered out by sequence
  number.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from uvservo.estimation.checks import as_vector

__all__ = ["SampleMemory"]

# candidates come from the trees with a slightly larger radius and are then
# filtered with the exact strict test, so the trees' own rounding never decides
_RADIUS_SLACK = 1e-9
#: default size of the unindexed tail
_DEFAULT_REBUILD_EVERY = 64
#: live samples up to this many times ``rebuild_every`` are scanned, never indexed
_LINEAR_FACTOR = 4
#: up to this many times ``rebuild_every`` live samples, one tree over all of them is rebuilt each time
#: (cheaper than querying two trees)
_ONE_TREE_FACTOR = 64


class _Tree:
    """A KD-tree over the samples with sequence numbers ``first .. upto - 1``."""

    __slots__ = ("tree", "first", "upto")

    def __init__(self, points: np.ndarray, first: int, upto: int):
        # unbalanced and not compacted: about twice as fast to build, as fast to query
        self.tree = cKDTree(points, leafsize=32, balanced_tree=False, compact_nodes=False)
        self.first, self.upto = first, upto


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
        Size of the unindexed recent tail that triggers a rebuild of the
        recent tree (default 64); memories of up to four times as many live
        samples are not indexed at all.
    """

    def __init__(self, n_joints: int, n_features: int, capacity: int, *, rebuild_every: int | None = None):
        for name, value, low in (("n_joints", n_joints, 1), ("n_features", n_features, 1), ("capacity", capacity, 1)):
            if int(value) != value or value < low:
                raise ValueError(f"SampleMemory: {name} must be an integer >= {low}, got {value!r}")
        if rebuild_every is None:
            rebuild_every = _DEFAULT_REBUILD_EVERY
        if int(rebuild_every) != rebuild_every or rebuild_every < 1:
            raise ValueError(f"SampleMemory: rebuild_every must be an integer >= 1, got {rebuild_every!r}")
        self.n_joints = int(n_joints)
        self.n_features = int(n_features)
        self.capacity = int(capacity)
        self.rebuild_every = int(rebuild_every)
        self._linear_limit = _LINEAR_FACTOR * self.rebuild_every
        self._one_tree_limit = _ONE_TREE_FACTOR * self.rebuild_every
        # the recent tree is folded into the old one beyond this size
        self._recent_limit = max(self._linear_limit, math.isqrt(_LINEAR_FACTOR * self.rebuild_every * self.capacity))
        self._q = np.empty((self.capacity, self.n_joints))
        self._s = np.empty((self.capacity, self.n_features))
        self.clear()

    # ------------------------------------------------------------ state

    def clear(self) -> None:
        """Forget every sample (sequence numbers keep counting)."""
        count = getattr(self, "_count", 0)
        self._count = count
        self._first = count
        self._old: _Tree | None = None
        self._recent: _Tree | None = None
        #: sequence number of the first sample of the unindexed tail
        self._tail = count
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

    @property
    def indexed(self) -> bool:
        """Whether queries go through the trees (more than ``4 rebuild_every`` live samples)."""
        return self._old is not None or self._recent is not None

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
        self._count = count = seq + 1
        if count - self._tail > self.rebuild_every:
            self._reindex()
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
        self._reindex(force=True)

    # ------------------------------------------------------------ the index

    def _tree(self, first: int, upto: int) -> _Tree:
        seqs = np.arange(first, upto, dtype=np.int64)
        self.rebuilds += 1
        return _Tree(self._q[seqs % self.capacity], first, upto)

    def _reindex(self, force: bool = False) -> None:
        """Fold the tail into the index (or drop the index while few samples are live)."""
        count, oldest = self._count, self.oldest
        self._tail = count
        if count - oldest <= self._linear_limit:
            self._old = self._recent = None
            return
        old = self._old
        if force or old is None or count - oldest <= self._one_tree_limit or count - old.upto > self._recent_limit:
            # no old tree yet, samples dropped, few samples, or the recent tree grown too large: index every
            # live sample anew
            self._old, self._recent = self._tree(oldest, count), None
        else:
            self._recent = self._tree(old.upto, count)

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
        count, capacity = self._count, self.capacity
        oldest = max(self._first, count - capacity)
        old, recent = self._old, self._recent
        if old is None:
            # every live sample, scanned in place: they fill slots a .. b of the ring, or a .. end and 0 .. b
            a, b = oldest % capacity, count % capacity
            full = count - oldest == capacity
            if full:
                diff = self._q - q_c  # every slot is live: scanned by slot, reordered below
            elif a < b or count == oldest:
                diff = self._q[a:b] - q_c
            else:
                diff = np.concatenate((self._q[a:], self._q[:b])) - q_c
            # the arithmetic of np.linalg.norm(Q - q_c, axis=1), so ties at the radius agree with it
            d = np.add.reduce(diff * diff, axis=1)
            np.sqrt(d, out=d)
            index = (d < radius).nonzero()[0]
            if full:
                if a:  # slots a .. end hold the older samples
                    split = int(np.searchsorted(index, a))
                    index = np.concatenate((index[split:], index[:split]))
                slots = index
                seqs = slots - a
                np.remainder(seqs, capacity, out=seqs)
                seqs += oldest
            else:
                seqs = index + oldest
                slots = index + a
                if a >= b:
                    np.remainder(slots, capacity, out=slots)
            return seqs, slots, d.take(index), diff.take(index, axis=0)
        # sorted tree indices, then the unindexed tail: ascending sequence numbers
        wide = radius * (1.0 + _RADIUS_SLACK)
        idx = old.tree.query_ball_point(q_c, wide, return_sorted=True)
        parts = [np.asarray(idx, dtype=np.int64) + old.first] if idx else []
        if recent is not None:
            idx = recent.tree.query_ball_point(q_c, wide, return_sorted=True)
            if idx:
                parts.append(np.asarray(idx, dtype=np.int64) + recent.first)
        tail = max(self._tail, oldest)
        if tail < count:
            parts.append(np.arange(tail, count, dtype=np.int64))
        seqs = np.concatenate(parts) if len(parts) > 1 else (parts[0] if parts else np.empty(0, dtype=np.int64))
        if seqs.size and seqs[0] < oldest:  # evicted since the rebuild
            seqs = seqs.compress(seqs >= oldest)
        slots = seqs % capacity
        diff = self._q.take(slots, axis=0)
        diff -= q_c
        d = np.add.reduce(diff * diff, axis=1)
        np.sqrt(d, out=d)
        keep = d < radius
        if np.count_nonzero(keep) == keep.size:
            return seqs, slots, d, diff
        return seqs.compress(keep), slots.compress(keep), d.compress(keep), diff.compress(keep, axis=0)
