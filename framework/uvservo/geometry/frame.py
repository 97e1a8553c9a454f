"""A fixed projective frame for servoing with few points.

Six points in two views do not determine their epipolar geometry, so the
trifocal tensor of (initial, desired, desired) cannot be had from the two
goal images alone, and the six-point solver degenerates whenever the current
view approaches the initial or the desired one. With a third view taken
during teaching, the six-point solver fixes a projective frame once: the six
scene points and the cameras of the initial and desired views, up to a 3D
projectivity. Every later view's camera is then *resected* from the points
(linear, and well-posed whatever the current view is), and any multi-view
quantity of (initial, current, desired) follows from cameras.

Camera signs follow cheirality: the points are oriented to lie in front of
the initial camera, and every camera is signed to see them in front. A
quantity built from cameras then has a definite sign along any path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations

import numpy as np
from scipy.linalg import lapack

from uvservo.errors import DegenerateGeometryError

from ._checks import as_points
from .homography import homography_dlt
from .normalization import hartley_normalization
from .reconstruction import ResectionViews, triangulate_points, triangulate_resected
from .sixpoint import six_point_cameras

__all__ = ["ProjectiveFrame", "projective_frame", "reprojection_errors", "six_point_indices"]


def reprojection_errors(P: np.ndarray, X: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Pixel distances ``(N,)`` between ``x (N, 2)`` and the projections of ``X (N, 4)`` by ``P (3, 4)``."""
    h = X @ P.T
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.linalg.norm(h[:, :2] / h[:, 2:3] - x, axis=1)


def _cheiral(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    return P if float(np.sum(X @ P[2])) >= 0 else -P


@dataclass(frozen=True, eq=False)
class ProjectiveFrame:
    """Scene points and the fixed cameras, in one projective frame.

    Attributes
    ----------
    points : (N, 4) homogeneous scene points, in front of every real camera
    initial, desired : (3, 4) cameras of the initial and desired views
    rms_px : RMS reprojection error over the teaching views, pixels
    """

    points: np.ndarray
    initial: np.ndarray
    desired: np.ndarray
    rms_px: float
    desired_points: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self):
        # resection in the hot path: the normalization of the desired view is
        # fixed once (current views stay in its pixel range), and the rows of
        # the DLT system that depend on the scene points alone are prebuilt
        _, H = hartley_normalization(self.desired_points)
        object.__setattr__(self, "_H", H)
        object.__setattr__(self, "_Hinv", np.linalg.inv(H))
        object.__setattr__(self, "_template", _dlt_template(self.points))
        object.__setattr__(self, "_points_sum", self.points.sum(axis=0))
        # the normalization's parts, and the image columns' factor -X, laid out for the products below
        object.__setattr__(self, "_H_linear", np.ascontiguousarray(H[:2, :2].T))
        object.__setattr__(self, "_H_offset", H[:2, 2].copy())
        object.__setattr__(self, "_minus_Xr", -self._template[1])

    def camera(self, x: np.ndarray, visible: np.ndarray | None = None) -> np.ndarray:
        """Resect the camera ``(3, 4)`` of a view ``x (N, 2)`` (rows ``visible`` only).

        Unit Frobenius norm, signed by cheirality. Raises
        DegenerateGeometryError when the points do not determine it.
        """
        if visible is None:
            X_sum = self._points_sum
            A = self._template[0].copy()
            minus_Xr = self._minus_Xr
        else:
            X = self.points[visible]
            X_sum = X.sum(axis=0)
            x = x[visible]
            A, Xr = _dlt_template(X)
            minus_Xr = -Xr
        xn = x @ self._H_linear + self._H_offset
        # the image columns -(u X, v X) row by row (a product with -X is exactly minus the product with X)
        np.multiply(xn.reshape(-1, 1), minus_Xr, out=A[:, 8:12])
        w, V = _eigh(A.T @ A)
        if not w[1] > 1e-20 * w[11]:
            raise DegenerateGeometryError(
                f"the current view does not determine its camera (resection eigenvalue ratio {w[1] / w[11]:.2e})"
            )
        P = self._Hinv @ V[:, 0].reshape(3, 4)
        flat = P.ravel()
        P /= math.sqrt(flat.dot(flat))  # np.linalg.norm(P), without its per-call overhead
        # cheirality: the points in front on average (sum_k X_k . P[2] = (sum_k X_k) . P[2])
        return P if float(X_sum.dot(P[2])) >= 0 else -P


    def camera_near(self, x: np.ndarray, visible: np.ndarray, x_hidden: np.ndarray) -> np.ndarray:
        """The camera ``(3, 4)`` of a view ``x (N, 2)`` with one point too few, given where that point should be.

        Five points give ten equations for the camera's eleven degrees of
        freedom: the cameras that fit them form a pencil (the two smallest
        eigenvectors of the DLT system). The one of those that images the
        hidden point (the one row not ``visible``) nearest ``x_hidden (2,)``,
        px, its predicted position, in the DLT's algebraic sense, is taken.
        Unit Frobenius norm, signed by cheirality.
        """
        X = self.points[visible]
        A, Xr = _dlt_template(X)
        xn = x[visible] @ self._H_linear + self._H_offset
        np.multiply(xn.reshape(-1, 1), -Xr, out=A[:, 8:12])
        w, V = _eigh(A.T @ A)
        if not w[2] > 1e-20 * w[11]:
            raise DegenerateGeometryError(
                f"the visible points do not determine a pencil of cameras (eigenvalue ratio {w[2] / w[11]:.2e})"
            )
        hidden = self.points[~visible]
        B, Br = _dlt_template(hidden)
        hn = np.asarray(x_hidden, dtype=float).reshape(1, 2) @ self._H_linear + self._H_offset
        np.multiply(hn.reshape(-1, 1), -Br, out=B[:, 8:12])
        BV = B @ V[:, :2]
        _, coefficients = np.linalg.eigh(BV.T @ BV)
        P = self._Hinv @ (V[:, :2] @ coefficients[:, 0]).reshape(3, 4)
        P /= np.linalg.norm(P)
        return P if float(self.points[visible].sum(axis=0).dot(P[2])) >= 0 else -P


def _eigh(G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending) and eigenvectors of a symmetric ``(12, 12)`` matrix.

    LAPACK's divide and conquer (what ``np.linalg.eigh`` calls) straight from
    scipy: at this size numpy's per-call overhead costs as much as the work.
    """
    w, V, info = lapack.dsyevd(G, compute_v=1, lower=1)
    if info != 0:
        return np.linalg.eigh(G)
    return w, V


def _dlt_template(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The DLT rows ``(2N, 12)`` of scene points ``X (N, 4)`` without the image
    terms, and ``X`` with every row repeated twice."""
    A = np.zeros((2 * X.shape[0], 12))
    A[0::2, 0:4] = X
    A[1::2, 4:8] = X
    return A, np.repeat(X, 2, axis=0)


def _check_not_homographic(x_i: np.ndarray, x_d: np.ndarray, tol_px: float = 1e-3) -> None:
    """Raise when one homography maps the initial view onto the desired one.

    That happens when the two camera centres coincide (a goal that is a pure
    rotation) or the target is planar; the trifocal tensor of (initial,
    current, desired) then carries no epipolar geometry and the frame is
    undetermined.
    """
    Ni = hartley_normalization(x_i)[1]
    Nd = hartley_normalization(x_d)[1]
    a = np.column_stack([x_i, np.ones(len(x_i))]) @ Ni.T
    b = np.column_stack([x_d, np.ones(len(x_d))]) @ Nd.T
    rows = []
    for (u, v, w), (x, y, z) in zip(a, b):
        rows.append([0, 0, 0, -z * u, -z * v, -z * w, y * u, y * v, y * w])
        rows.append([z * u, z * v, z * w, 0, 0, 0, -x * u, -x * v, -x * w])
    H = np.linalg.solve(Nd, np.linalg.svd(np.array(rows))[2][-1].reshape(3, 3)) @ Ni
    h = np.column_stack([x_i, np.ones(len(x_i))]) @ H.T
    with np.errstate(divide="ignore", invalid="ignore"):
        residual = np.linalg.norm(h[:, :2] / h[:, 2:3] - x_d, axis=1)
    if np.all(residual < tol_px):
        raise DegenerateGeometryError(
            "the initial and desired views are related by one homography (largest residual "
            f"{residual.max():.2e} px): the camera centres coincide (the goal is a pure rotation) or the "
            "target is planar; the tensor of (initial, current, desired) is then undetermined. Use "
            "features that need no projective frame, such as 'image-points'."
        )


def _coplanarity(views_n: list[np.ndarray], four: tuple[int, ...]) -> float:
    """How far four points are from coplanar, from their images (normalised coordinates).

    Plane plus parallax: the homography of the four from view 0 onto view v
    is plane-induced when they are coplanar, and then the parallax line of
    every other point (through its image and the homography's image of it)
    passes through the epipole. The smallest singular value of the stacked
    lines, per point, is how far they are from concurrent; the largest over
    the view pairs is returned (a pair without baseline shows no parallax).
    """
    four = list(four)
    x0 = views_n[0]
    others = np.ones(len(x0), dtype=bool)
    others[four] = False
    h0 = np.column_stack([x0[others], np.ones(int(others.sum()))])
    worst = 0.0
    for xv in views_n[1:]:
        try:
            H = homography_dlt(x0[four], xv[four], normalize=False)
        except DegenerateGeometryError:
            return 0.0
        hv = np.column_stack([xv[others], np.ones(int(others.sum()))])
        lines = np.cross(h0 @ H.T, hv)
        s = np.linalg.svd(lines, compute_uv=False)
        worst = max(worst, float(s[-1]) / math.sqrt(len(lines)))
    return worst


def _triangle_spread(views_n: list[np.ndarray], tri: tuple[int, ...]) -> float:
    """Smallest area over the views of the image triangle of three points (normalised coordinates)."""
    a, b, c = list(tri)
    return min(
        0.5 * abs((v[b, 0] - v[a, 0]) * (v[c, 1] - v[a, 1]) - (v[b, 1] - v[a, 1]) * (v[c, 0] - v[a, 0]))
        for v in views_n
    )


def six_point_indices(views) -> np.ndarray:
    """The six points ``(6,)`` (indices) the six-point solver fixes the frame from.

    With exactly six points they are those six. With more, they are chosen
    greedily among the points seen in every view: the two farthest apart in
    the first view, then each time the point that keeps every triangle of
    the chosen ones widest in every view (no three collinear, well spread;
    scored on the first four views)
    and, from the fourth on, every four of them farthest from coplanar in
    the images' plane-plus-parallax sense (the solver degenerates when four
    of its six are coplanar). The choice depends on the points, so a
    target's corner order does not matter.

    Parameters
    ----------
    views : sequence of (N, 2) array_like
        Pixels, N >= 6, the same points in every view (NaN rows: missing).

    Returns
    -------
    (6,) ndarray of int
        Increasing indices into the points.

    Raises
    ------
    DegenerateGeometryError
        Fewer than six points are seen in every view.
    """
    views = [np.asarray(v, dtype=float) for v in views]
    n = len(views[0])
    if n == 6:
        return np.arange(6)
    seen = np.flatnonzero(np.all([np.isfinite(v).all(axis=1) for v in views], axis=0))
    if len(seen) < 6:
        raise DegenerateGeometryError(
            f"six points seen in every teaching view are needed to fix a projective frame; {len(seen)} are"
        )
    views_n = []
    for v in views[:4]:  # the initial and desired views and two auxiliary ones: enough baselines, bounded cost
        N = hartley_normalization(v[seen])[1]
        views_n.append(v[seen] @ N[:2, :2].T + N[:2, 2])
    x0 = views_n[0]
    d = np.linalg.norm(x0[:, None] - x0[None], axis=2)
    first, second = np.unravel_index(int(np.argmax(d)), d.shape)
    chosen = [int(min(first, second)), int(max(first, second))]
    while len(chosen) < 6:
        best, best_score = None, -1.0
        for p in range(len(seen)):
            if p in chosen:
                continue
            score = min(_triangle_spread(views_n, (a, b, p)) for a, b in combinations(chosen, 2))
            if len(chosen) >= 3 and score > 0:
                score *= min(_coplanarity(views_n, (*t, p)) for t in combinations(chosen, 3))
            if score > best_score:
                best, best_score = p, score
        chosen.append(best)
    return np.sort(seen[chosen])


def _six_point_candidates(views):
    """The first six points when all are seen in every view, then the six :func:`six_point_indices` chooses."""
    first = np.arange(6)
    if all(np.isfinite(np.asarray(v, dtype=float)[:6]).all() for v in views):
        yield first
    chosen = six_point_indices(views)
    if not np.array_equal(chosen, first):
        yield chosen


def projective_frame(initial, desired, auxiliary, iterations: int = 10) -> ProjectiveFrame:
    """Fix a projective frame from the initial, desired and auxiliary views.

    For each auxiliary view the six-point solver runs on (initial,
    auxiliary, desired) over six of the points (the first six, or where
    they fix no frame those :func:`six_point_indices` chooses); each of its (up to three)
    solutions is triangulated and scored by how well every view is resected
    from it. The best is refined by alternating resection and triangulation
    over all views (a projective bundle adjustment that averages pixel noise
    over the views).

    Parameters
    ----------
    initial, desired : (N, 2) pixels, N >= 6
    auxiliary : sequence of (N, 2), at least one further view
    iterations : alternations of the refinement

    Raises
    ------
    DegenerateGeometryError
        No auxiliary view, too few points, or no view triple that the
        six-point solver accepts.
    """
    x_i = as_points(initial, "initial", 6)
    x_d = as_points(desired, "desired", 6)
    n = len(x_i)
    if len(x_d) != n:
        raise DegenerateGeometryError(f"initial and desired views must have the same points; got {n} and {len(x_d)}")
    aux = [as_points(a, f"auxiliary[{k}]", 6) for k, a in enumerate(auxiliary)]
    for k, a in enumerate(aux):
        if len(a) != n:
            raise DegenerateGeometryError(f"auxiliary[{k}] has {len(a)} points, expected {n}")
    if not aux:
        raise DegenerateGeometryError(
            "a projective frame from six points needs a third view, and no auxiliary teaching view was "
            "given (set run.teach_baseline_rad > 0)"
        )
    _check_not_homographic(x_i, x_d)
    views = [x_i, x_d] + aux
    # every view is resected from every candidate and along the refinement: prepared once
    resection = ResectionViews(views)
    stacked = np.stack(views)
    best = None
    reasons = []
    # The first six points first (the order the target's points come in, kept where it fixes a frame: with
    # wrong correspondences the widest-spread six would favour them); the six chosen by their spread when
    # the first six fix none (four of them coplanar, a tag's corners, points missing).
    for six in _six_point_candidates(views):
        for k, a in enumerate(aux):
            try:
                solutions = six_point_cameras(x_i[six], a[six], x_d[six])
            except DegenerateGeometryError as err:
                reasons.append(f"auxiliary[{k}]: {err}")
                continue
            for cams in solutions:
                try:
                    X = triangulate_points(list(cams), [x_i, a, x_d])
                    resected = resection.resect(X)
                    score = sum(float(np.sum(reprojection_errors(P, X, v) ** 2)) for P, v in zip(resected, views))
                except DegenerateGeometryError as err:
                    reasons.append(f"auxiliary[{k}]: {err}")
                    continue
                if best is None or score < best[0]:
                    best = (score, X)
        if best is not None:
            break
    if best is None:
        causes = sorted({r.split(": ", 1)[1] for r in reasons})
        raise DegenerateGeometryError(
            f"none of the {len(aux)} auxiliary views fixes a projective frame: " + "; ".join(causes)
        )
    X = best[1]
    for _ in range(iterations):
        X = triangulate_resected(resection.resect(X), stacked)
    cams = resection.resect(X)
    X = X * np.where(X @ cams[0][2] >= 0, 1.0, -1.0)[:, None]
    errs = np.concatenate([reprojection_errors(P, X, v) for P, v in zip(cams, views)])
    return ProjectiveFrame(
        points=X,
        initial=_cheiral(cams[0], X),
        desired=_cheiral(cams[1], X),
        rms_px=float(np.sqrt(np.mean(errs**2))),
        desired_points=x_d,
    )
