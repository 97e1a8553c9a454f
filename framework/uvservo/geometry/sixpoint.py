"""Minimal six-point solver for the trifocal tensor.

Method (Quan 1995; Torr & Zisserman 1997; Hartley & Dano 2000; Schaffalitzky,
Zisserman, Hartley & Torr 2000; H&Z Sec. 20.2.4):

1. In every view, four of the points (the *basis*) are mapped to the canonical
   projective basis ``e1, e2, e3, (1, 1, 1)``; the same four scene points are
   taken as ``E1..E4`` of P^3, so each camera is ``[diag(a, b, c) | d 1]``.
   A fifth scene point is fixed at ``(1, 1, 1, 1)``; the sixth,
   ``X6 = (X, Y, Z, W)``, is unknown.
2. By Carlsson-Weinshall duality the camera vectors ``(a, b, c, d)`` are
   "points" seen by two dual cameras, whose fundamental matrix has a zero
   diagonal and zero entry sum. Each view gives one linear equation
   ``x6^T F x5 = 0``; the 4 x 6 system leaves a pencil ``F = alpha F1 + beta F2``
   and ``det F = 0`` is a cubic: up to three real solutions.
3. ``X6`` follows from ``F = [e']_x diag(X, Y, Z)`` with
   ``e' = (W - X, W - Y, W - Z)``; every camera from a 2-vector problem.

**Order invariance.** The correspondences are first sorted by their
coordinates, and the split into basis / fifth / sixth point is the one whose
20 image triangles that the elimination divides by are best conditioned: the
candidate maximizing the smallest |determinant| (Hartley-normalized
coordinates) over all views. The choice is therefore a function of the point
set, not of the indices, and the result is bit-identical for every ordering.
"""

from __future__ import annotations

import math
from itertools import combinations

import numpy as np
from scipy.linalg.lapack import dgesdd

from uvservo.errors import DegenerateGeometryError

from ._checks import MAX_COORDINATE_PX, as_point_views, check_no_duplicates, check_not_collinear
from .normalization import normalize_tensor

__all__ = ["trifocal_six_point", "six_point_cameras", "select_trifocal_solution"]

_NAMES = ("x1", "x2", "x3")
_TRIPLES = np.array(list(combinations(range(6), 3)))
_T0, _T1, _T2 = _TRIPLES.T
_T012 = np.concatenate([_T0, _T1, _T2])


def _parity_sorted(tri):
    """Sorted triple and the sign of the permutation that sorts it."""
    t = list(tri)
    sign = 1
    for i in range(3):
        for j in range(2 - i):
            if t[j] > t[j + 1]:
                t[j], t[j + 1] = t[j + 1], t[j]
                sign = -sign
    return tuple(t), sign


def _candidate_tables():
    index = {tuple(t): n for n, t in enumerate(_TRIPLES.tolist())}
    orders, triples, didx, dsgn = [], [], [], []
    for p5, p6 in combinations(range(6), 2):
        b0, b1, b2, b3 = [i for i in range(6) if i not in (p5, p6)]
        orders.append([b0, b1, b2, b3, p5, p6])
        triples.append([n for t, n in index.items() if not (p5 in t and p6 in t)])
        # Cramer: Delta(p) = (det(p,b1,b2), det(b0,p,b2), det(b0,b1,p)); D = det(b0,b1,b2)
        tris = [(b0, b1, b2)] + [t for p in (b3, p5, p6)
                                  for t in ((p, b1, b2), (b0, p, b2), (b0, b1, p))]
        srt = [_parity_sorted(t) for t in tris]
        didx.append([index[t] for t, _ in srt])
        dsgn.append([s for _, s in srt])
    return np.array(orders), np.array(triples), np.array(didx), np.array(dsgn, dtype=float)


#: For each of the 15 candidate splits: order ``(6,)`` (basis 0..3, fifth,
#: sixth point), the triangles ``(16,)`` its elimination divides by, and the
#: signed triangle indices ``(10,)`` of ``D`` and of ``Delta(b3), Delta(p5), Delta(p6)``.
_ORDERS, _CAND_TRIPLES, _DIDX, _DSGN = _candidate_tables()
_EXCLUDED = np.array([[n for n, t in enumerate(_TRIPLES.tolist()) if p in t and q in t]
                          for p, q in combinations(range(6), 2)])
#: Smallest admissible candidate score (|det| of a triangle / spread^2 of its view).
BASIS_TOL = 1e-9
#: Smallest admissible ratio s4/s1 of the 4 x 6 dual system.
RANK_TOL = 1e-11
_I6 = np.array([0, 0, 1, 1, 2, 2])
_J6 = np.array([1, 2, 0, 2, 0, 1])
_SQRT6 = 1.0 / math.sqrt(6.0)


def _prepare(x1, x2, x3):
    """Checked ``(3, 6, 2)`` points in canonical (coordinate-sorted) order."""
    try:
        pts = np.array((x1, x2, x3))
    except ValueError:
        pts = None
    if pts is not None and pts.dtype.kind in "biuf":
        pts = pts.astype(float, copy=False)
    else:
        pts = None  # text, objects, ragged: as_point_views names the argument
    if pts is None or pts.shape != (3, 6, 2):
        pts = as_point_views((x1, x2, x3), _NAMES, 6, exact=True)  # raises the precise error
    if not np.abs(pts).max() <= MAX_COORDINATE_PX:  # NaN, inf or overflowing: the precise error
        as_point_views((x1, x2, x3), _NAMES, 6, exact=True)
    keys = pts.transpose(0, 2, 1).reshape(6, 6)
    return pts.take(np.lexsort(keys[::-1]), axis=1)


def _triangle_dets(pts):
    """Signed doubled areas ``(3, 20)`` of all triangles, over each view's spread^2."""
    c = pts - pts[:, :1]
    spread = np.einsum("vni,vni->v", c, c)
    t = c.take(_T012, axis=1).reshape(3, 3, 20, 2)
    u = t[:, 1] - t[:, 0]
    v = t[:, 2] - t[:, 0]
    det = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    return det * (1.0 / (spread + 1e-300))[:, None]


def candidate_scores(dets: np.ndarray) -> np.ndarray:
    """Conditioning score ``(15,)`` of each candidate basis split (larger is better)."""
    worst = np.abs(dets).min(axis=0)
    return worst.take(_CAND_TRIPLES).min(axis=1)


def _cubic_roots(c3, c2, c1, c0):
    """Real roots ``(alpha, beta)`` of ``c3 a^3 + c2 a^2 b + c1 a b^2 + c0 b^3``."""
    flip = abs(c0) > abs(c3)
    if flip:
        c3, c2, c1, c0 = c0, c1, c2, c3
    if c3 == 0.0:
        return []
    a, b, c = c2 / c3, c1 / c3, c0 / c3
    p = b - a * a / 3.0
    q = 2.0 * a * a * a / 27.0 - a * b / 3.0 + c
    disc = 0.25 * q * q + p * p * p / 27.0
    if disc > 0.0:
        r = -0.5 * q - math.copysign(math.sqrt(disc), q)
        u = math.copysign(abs(r) ** (1.0 / 3.0), r)
        ts = [u - p / (3.0 * u)] if u != 0.0 else [0.0]
    elif p == 0.0:
        ts = [0.0]
    else:
        m = 2.0 * math.sqrt(-p / 3.0)
        arg = max(-1.0, min(1.0, 3.0 * q / (p * m)))
        th = math.acos(arg) / 3.0
        ts = [m * math.cos(th - 2.0 * math.pi * k / 3.0) for k in range(3)]
    roots = []
    for t in ts:
        s = t - a / 3.0
        for _ in range(2):  # Newton polish on the monic cubic
            fs = ((s + a) * s + b) * s + c
            ds = (3.0 * s + 2.0 * a) * s + b
            if ds == 0.0:
                break
            s -= fs / ds
        roots.append((1.0, s) if flip else (s, 1.0))
    return roots


def _point6(f0, f1, f2, f3, f4, f5):
    """Homogeneous sixth point ``(X, Y, Z, W)`` from a dual fundamental matrix.

    ``F = [e']_x diag(X, Y, Z)``, ``e' = (W - X, W - Y, W - Z)``, entries
    ``(F01, F02, F10, F12, F20, F21)``; ``(X, Y, Z)`` is the null vector of
    ``[[F01, F10, 0], [F02, 0, F20], [0, F12, F21]]`` (best row-pair cross
    product), then ``(lambda, lambda W)`` by linear least squares.
    """
    X, Y, Z = f2 * f4, -f0 * f4, -f1 * f2
    n = X * X + Y * Y + Z * Z
    a, b, c = f2 * f5, -f0 * f5, f0 * f3
    m = a * a + b * b + c * c
    if m > n:
        X, Y, Z, n = a, b, c, m
    a, b, c = -f3 * f4, -f1 * f5, f1 * f3
    if a * a + b * b + c * c > n:
        X, Y, Z = a, b, c
    XX, YY, ZZ = X * X, Y * Y, Z * Z
    g00 = 2.0 * (YY * ZZ + XX * ZZ + XX * YY)
    g11 = 2.0 * (XX + YY + ZZ)
    g01 = -(Z * YY + Y * ZZ + Z * XX + X * ZZ + XX * Y + X * YY)
    r0 = Z * Y * (f0 - f1) + Z * X * (f3 - f2) + X * Y * (f4 - f5)
    r1 = -Y * f0 + Z * f1 + X * f2 - Z * f3 - X * f4 + Y * f5
    det = g00 * g11 - g01 * g01
    if not det > 1e-300:
        return None
    lam = (g11 * r0 - g01 * r1) / det
    mu = (g00 * r1 - g01 * r0) / det
    return (lam * X, lam * Y, lam * Z, mu)


def _flat_tables():
    """Index tables of the tensor's bilinear form in three stacked cameras ``(36,)``.

    ``T = L @ W^T`` with ``L`` the dual Pluecker vectors ``(3, 6)`` of the cyclic
    row pairs of ``P1`` and ``W`` the Pluecker vectors ``(9, 6)`` of (row q of
    ``P2``, row r of ``P3``); each entry is ``p[i1] p[i2] - p[i3] p[i4]``.
    """
    ia, ib = [0, 0, 0, 1, 1, 2], [1, 2, 3, 2, 3, 3]
    sign = [1, -1, 1, 1, -1, 1]
    r1, r2 = [1, 2, 0], [2, 0, 1]
    idx = [[], [], [], []]
    for i in range(3):
        for m in range(6):
            a, b = ia[5 - m], ib[5 - m]
            e = [4 * r1[i] + a, 4 * r2[i] + b, 4 * r1[i] + b, 4 * r2[i] + a]
            if sign[m] < 0:
                e = [e[2], e[3], e[0], e[1]]
            for t in range(4):
                idx[t].append(e[t])
    for q in range(3):
        for r in range(3):
            for m in range(6):
                a, b = ia[m], ib[m]
                e = [12 + 4 * q + a, 24 + 4 * r + b, 12 + 4 * q + b, 24 + 4 * r + a]
                for t in range(4):
                    idx[t].append(e[t])
    return [np.array(x) for x in idx]


_BF_IDX = _flat_tables()
_SKEW_POS = np.array([7, 2, 3])
_SKEW_NEG = np.array([5, 6, 1])


def _tensor_flat(Pf):
    """Trifocal tensors ``(k, 27)`` of stacked camera triples ``(k, 36)``."""
    k = Pf.shape[0]
    i1, i2, i3, i4 = _BF_IDX
    R = Pf.take(i1, axis=1) * Pf.take(i2, axis=1) - Pf.take(i3, axis=1) * Pf.take(i4, axis=1)
    return np.matmul(R[:, :18].reshape(k, 3, 6), R[:, 18:].reshape(k, 9, 6).transpose(0, 2, 1)).reshape(k, 27)


def _solve_split(pts, dets, c):
    """Cameras ``(k, 36)`` (three stacked 3x4, pixels) for candidate split ``c``, or raise."""
    g = dets.take(_DIDX[c], axis=1) * _DSGN[c]  # (3, 10)
    d4 = g[:, 1:4]
    x56 = g[:, 4:].reshape(3, 2, 3) / d4[:, None, :]
    x5 = x56[:, 0]
    x6 = x56[:, 1]
    A = np.empty((4, 6))
    rows = x6.take(_I6, axis=1) * x5.take(_J6, axis=1)
    A[:3] = rows / np.sqrt(np.einsum("ij,ij->i", rows, rows))[:, None]
    A[3] = _SQRT6
    _, sv, Vt, info = dgesdd(A)
    if info != 0 or not sv[3] > RANK_TOL * sv[0]:
        raise DegenerateGeometryError(
            "the six correspondences do not determine the tensor: the dual "
            f"constraint system is rank-deficient (s4/s1 = {sv[3] / sv[0]:.2e}); two "
            "views are (nearly) identical, i.e. coincident camera centres."
        )
    u = Vt[4].tolist()
    v = Vt[5].tolist()
    u0, u1, u2, u3, u4, u5 = u
    v0, v1, v2, v3, v4, v5 = v
    c3 = u0 * u3 * u4 + u1 * u2 * u5
    c2 = (u0 * u3 * v4 + u0 * v3 * u4 + v0 * u3 * u4) + (u1 * u2 * v5 + u1 * v2 * u5 + v1 * u2 * u5)
    c1 = (u0 * v3 * v4 + v0 * u3 * v4 + v0 * v3 * u4) + (u1 * v2 * v5 + v1 * u2 * v5 + v1 * v2 * u5)
    c0 = v0 * v3 * v4 + v1 * v2 * v5
    X6 = []
    for al, be in _cubic_roots(c3, c2, c1, c0):
        p6 = _point6(al * u0 + be * v0, al * u1 + be * v1, al * u2 + be * v2,
                     al * u3 + be * v3, al * u4 + be * v4, al * u5 + be * v5)
        if p6 is not None:
            X6.append(p6)
    k = len(X6)
    if not k:
        raise DegenerateGeometryError(
            "six-point solver found no admissible root of the cubic; degenerate configuration."
        )
    X6 = np.array(X6)  # (k, 4)
    # camera vectors (a, b, c, d) = s (x5, 0) + d (-1, -1, -1, 1), per root and view:
    # s (X6 o x5) + d (W - X6) must be parallel to x6, i.e. s p + d q = 0.
    S6 = np.zeros((3, 9))
    S6[:, _SKEW_POS] = x6
    S6[:, _SKEW_NEG] = -x6
    R = np.empty((k, 3, 2, 3))
    R[:, :, 0] = X6[:, None, :3] * x5
    R[:, :, 1] = (X6[:, 3:] - X6[:, :3])[:, None]
    pq = np.matmul(R, S6.reshape(3, 3, 3))  # rows -(x6 x .), sign irrelevant
    G = np.matmul(pq, pq.transpose(0, 1, 3, 2))
    # null vector of [p q]: the sum of its two rank-1 expressions, sign-aligned
    apq = np.abs(G[..., 0, 1])
    s = G[..., 1, 1] + apq
    d = np.copysign(G[..., 0, 0] + apq, -G[..., 0, 1])
    hb = np.ones((3, 3, 4))
    hb[:, :2] = pts.take(_ORDERS[c, :4], axis=1).transpose(0, 2, 1)  # pixel basis, columns
    hl = hb[:, :, :3] * (d4 / g[:, :1])[:, None, :]  # scaled by the basis weights
    P = np.empty((k, 3, 3, 4))
    P[..., :3] = hl * (s[..., None] * x5 - d[..., None])[:, :, None, :]
    P[..., 3] = d[..., None] * hb[:, :, 3]
    return P.reshape(len(X6), 36)


def six_point_cameras(x1, x2, x3) -> np.ndarray:
    """Camera triples of the six-point problem, in pixel coordinates.

    Parameters
    ----------
    x1, x2, x3 : (6, 2) array_like
        Corresponding pixel coordinates in the three views.

    Returns
    -------
    (k, 3, 3, 4) ndarray
        ``k`` in 1..3 solutions, each three cameras in one projective frame.
    """
    P = _cameras_sorted(_prepare(x1, x2, x3))
    P = P[np.isfinite(P).all(axis=1)]
    if not len(P):
        raise DegenerateGeometryError("six-point solver found no finite solution; degenerate configuration.")
    return P.reshape(len(P), 3, 3, 4)


def _degenerate_reason(pts, dets):
    check_no_duplicates(pts, _NAMES)
    check_not_collinear(pts, _NAMES)
    return (
        "collinear points: in some view every choice of four basis points plus "
        "fifth and sixth point contains three (nearly) collinear points; six points "
        "in general position were expected."
    )


def _cameras_sorted(pts):
    dets = _triangle_dets(pts)
    absd = np.abs(dets)
    scores = absd.min(axis=0).take(_CAND_TRIPLES).min(axis=1)
    best = int(scores.argmax())
    # the 4 triangles the best split does not use: all ~0 means p5 = p6 in a view
    if not scores[best] > BASIS_TOL or not absd.take(_EXCLUDED[best], axis=1).max(axis=1).min() > BASIS_TOL:
        raise DegenerateGeometryError(_degenerate_reason(pts, dets))
    return _solve_split(pts, dets, best)


def _tensors(P):
    """Unit tensors ``(k, 3, 3, 3)`` (sign rule applied) of cameras ``(k, 36)``."""
    T = _tensor_flat(P)
    k = T.shape[0]
    n = np.sqrt(np.einsum("ki,ki->k", T, T))
    keep = [i for i, x in enumerate(n.tolist()) if 0.0 < x < math.inf]
    if len(keep) < k:
        T, n, k = T[keep], n[keep], len(keep)
        if not k:
            return T.reshape(0, 3, 3, 3)
    m = T.ravel().take(np.abs(T).argmax(axis=1) + _OFFSETS[:k])
    return (T * (np.copysign(1.0, m) / n)[:, None]).reshape(k, 3, 3, 3)


_OFFSETS = 27 * np.arange(3)


def trifocal_six_point(x1, x2, x3) -> list[np.ndarray]:
    """All trifocal tensors consistent with six correspondences.

    Parameters
    ----------
    x1, x2, x3 : (6, 2) array_like
        Corresponding pixel coordinates in views 1, 2, 3; any order (the
        result does not depend on it).

    Returns
    -------
    list of (3, 3, 3) ndarray
        One or three (real roots of the cubic) geometrically valid tensors, in
        pixel coordinates, unit norm, largest-magnitude element positive.

    Raises
    ------
    DegenerateGeometryError
        Not exactly six points per view, mismatched shapes, NaN/inf, duplicate
        points, no well-conditioned basis (collinear points), or two views
        (nearly) identical.
    """
    T = list(_tensors(_cameras_sorted(_prepare(x1, x2, x3))))
    if not T:
        raise DegenerateGeometryError("six-point solver found no finite solution; degenerate configuration.")
    return T


def select_trifocal_solution(solutions, reference=None, x1=None, x2=None, x3=None) -> np.ndarray:
    """Pick one tensor of a six-point solution list.

    Parameters
    ----------
    solutions : sequence of (3, 3, 3) array_like
    reference : (3, 3, 3) array_like, optional
        The solution closest to it (largest ``|<T, reference>|`` of unit
        tensors) is returned, sign-matched to it. Typical use: the previous
        control step's tensor.
    x1, x2, x3 : (N, 2) array_like, optional
        Used when ``reference`` is None: the solution with the smallest median
        transfer error on these points is returned.

    Returns
    -------
    (3, 3, 3) ndarray
        Unit norm.
    """
    sols = [normalize_tensor(T) for T in solutions]
    if not sols:
        raise DegenerateGeometryError("no solutions to select from; got an empty list.")
    if len(sols) == 1 and reference is None:
        return sols[0]
    if reference is not None:
        ref = np.asarray(reference, dtype=float)
        ref = normalize_tensor(ref, reference=ref)  # unit norm, sign kept
        k = int(np.argmax([abs(float((T * ref).sum())) for T in sols]))
        return normalize_tensor(sols[k], reference=ref)
    if x1 is None or x2 is None or x3 is None:
        raise DegenerateGeometryError(
            "select_trifocal_solution needs a reference tensor or points x1, x2, x3; got neither."
        )
    from .transfer import transfer_error

    err = [float(np.median(transfer_error(T, x1, x2, x3))) for T in sols]
    return sols[int(np.argmin(err))]
