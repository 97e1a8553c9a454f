"""Lens distortion: OpenCV's radial-tangential model ``(k1, k2, p1, p2, k3)`` and its inverse.

A point ``(x, y)`` in normalized image coordinates (``x = X / Z``,
``y = Y / Z`` in the camera frame) is distorted as OpenCV's
``projectPoints`` does::

    r2 = x^2 + y^2
    radial = 1 + k1 r2 + k2 r2^2 + k3 r2^3
    x_d = x radial + 2 p1 x y + p2 (r2 + 2 x^2)
    y_d = y radial + p1 (r2 + 2 y^2) + 2 p2 x y

and the pixel is ``K [x_d, y_d, 1]``. The inverse (undistortion) has no
closed form: :func:`undistort_normalized` solves it by Newton's method. The
model is a lens only where it is one-to-one: :func:`check_monotonic` tells
whether it is over an image, and where it folds back when it is not.

Coefficients are a sequence of five floats in OpenCV's order
``(k1, k2, p1, p2, k3)``; all zero is the ideal pinhole.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "NO_DISTORTION",
    "is_zero",
    "distort_normalized",
    "distortion_jacobian",
    "undistort_normalized",
    "distort_pixels",
    "undistort_pixels",
    "radial_fold_radius",
    "image_corner_radius",
    "check_monotonic",
]

#: ``(k1, k2, p1, p2, k3)`` of the ideal pinhole
NO_DISTORTION = (0.0, 0.0, 0.0, 0.0, 0.0)


def _coefficients(coeffs) -> tuple[float, float, float, float, float]:
    c = np.asarray(coeffs, dtype=float)
    if c.shape != (5,) or not np.isfinite(c).all():
        raise ValueError(f"distortion coefficients must be five finite numbers (k1, k2, p1, p2, k3), got {coeffs!r}")
    return tuple(float(v) for v in c)  # type: ignore[return-value]


def is_zero(coeffs) -> bool:
    """Whether ``coeffs (5,)`` is the ideal pinhole (every coefficient zero)."""
    return not any(_coefficients(coeffs))


def distort_normalized(xy: np.ndarray, coeffs) -> np.ndarray:
    """Distorted normalized coordinates ``(N, 2)`` of undistorted ones ``xy (N, 2)``; NaN rows stay NaN.

    Parameters
    ----------
    xy : (N, 2) array_like
        Undistorted normalized image coordinates ``(X / Z, Y / Z)``.
    coeffs : (5,) array_like
        ``(k1, k2, p1, p2, k3)``, OpenCV's order.
    """
    k1, k2, p1, p2, k3 = _coefficients(coeffs)
    xy = np.asarray(xy, dtype=float)
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([xd, yd], axis=-1)


def distortion_jacobian(xy: np.ndarray, coeffs) -> np.ndarray:
    """``(N, 2, 2)`` derivative of :func:`distort_normalized` at ``xy (N, 2)``: ``J[n, i, j] = d xd_i / d x_j``."""
    k1, k2, p1, p2, k3 = _coefficients(coeffs)
    xy = np.asarray(xy, dtype=float)
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
    cross = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
    J = np.empty(xy.shape[:-1] + (2, 2))
    J[..., 0, 0] = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
    J[..., 0, 1] = cross
    J[..., 1, 0] = cross
    J[..., 1, 1] = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
    return J


def undistort_normalized(xy_distorted: np.ndarray, coeffs, tol: float = 1e-12, max_iterations: int = 30) -> np.ndarray:
    """Undistorted normalized coordinates ``(N, 2)`` whose distortion is ``xy_distorted (N, 2)``.

    The radial terms alone first: the radius, solved on the range where the
    radial model grows (safeguarded Newton). With tangential terms, Newton's
    method on :func:`distort_normalized` from there. Both run until every
    residual is below ``tol`` (normalized units: 1e-12 is about 1e-9 px at a
    focal length of 1000 px) or ``max_iterations`` have run. A point where
    the iteration has not converged, or that has no preimage inside the
    radial model's fold (:func:`radial_fold_radius`), is NaN. With all
    coefficients zero the points are returned as they came.
    """
    c = _coefficients(coeffs)
    target = np.asarray(xy_distorted, dtype=float)
    if not any(c):
        return target.copy()
    radial = _undistort_radial(target, c, tol, max_iterations)
    if c[2] == 0.0 and c[3] == 0.0:
        return radial
    # Newton on the whole model from the radial terms' solution (the tangential terms are small)
    x = np.where(np.isfinite(radial), radial, target)
    live = np.isfinite(target).all(axis=-1)
    for _ in range(max_iterations):
        residual = distort_normalized(x, c) - target
        err = np.abs(residual).max(axis=-1)
        live &= np.isfinite(err)
        active = live & (err > tol)
        if not active.any():
            break
        J = distortion_jacobian(x[active], c)
        r = residual[active]
        det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            dx = (J[:, 1, 1] * r[:, 0] - J[:, 0, 1] * r[:, 1]) / det
            dy = (J[:, 0, 0] * r[:, 1] - J[:, 1, 0] * r[:, 0]) / det
        x[active, 0] -= dx
        x[active, 1] -= dy
    residual = np.abs(distort_normalized(x, c) - target).max(axis=-1)
    x[~(live & (residual <= max(tol, 1e-9)))] = np.nan
    return x


def _undistort_radial(target: np.ndarray, c, tol: float, max_iterations: int) -> np.ndarray:
    """:func:`undistort_normalized` of the radial terms of ``c`` alone: the point keeps its direction, and its
    radius solves ``r (1 + k1 r^2 + k2 r^4 + k3 r^6) = r_d`` on ``[0, fold)``, where the left side grows
    (:func:`radial_fold_radius`). Newton's method, safeguarded by bisection on the bracket of the root:
    a few operations per point and iteration."""
    k1, k2, _, _, k3 = c
    fold = radial_fold_radius(c)
    rd = np.hypot(target[..., 0], target[..., 1])
    live = np.isfinite(rd)
    rd0 = np.where(live, rd, 0.0)
    lo = np.zeros_like(rd0)
    hi = np.full_like(rd0, fold)
    r = np.minimum(rd0, 0.5 * fold) if np.isfinite(fold) else rd0.copy()
    for _ in range(max_iterations + 60):
        s = r * r
        residual = r * (1.0 + s * (k1 + s * (k2 + s * k3))) - rd0
        if not (np.abs(residual[live]) > tol).any():
            break
        lo = np.where(residual < 0.0, r, lo)
        hi = np.where(residual > 0.0, r, hi)
        slope = 1.0 + s * (3.0 * k1 + s * (5.0 * k2 + s * 7.0 * k3))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            step = r - residual / slope
        inside = (slope > 0.0) & (step > lo) & (step < hi)
        fallback = np.where(np.isfinite(hi), 0.5 * (lo + hi), 2.0 * r + 1.0)
        r = np.where(inside, step, fallback)
    s = r * r
    good = live & (np.abs(r * (1.0 + s * (k1 + s * (k2 + s * k3))) - rd0) <= max(tol, 1e-9)) & (r < fold)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(rd0 > 0.0, r / np.where(rd0 > 0.0, rd0, 1.0), 1.0)
    out = target * scale[..., None]
    out[~good] = np.nan
    return out


def _normalize(uv: np.ndarray, K: np.ndarray) -> np.ndarray:
    uv = np.asarray(uv, dtype=float)
    K = np.asarray(K, dtype=float)
    return np.stack([(uv[..., 0] - K[0, 2]) / K[0, 0], (uv[..., 1] - K[1, 2]) / K[1, 1]], axis=-1)


def _to_pixels(xy: np.ndarray, K: np.ndarray) -> np.ndarray:
    K = np.asarray(K, dtype=float)
    return np.stack([K[0, 0] * xy[..., 0] + K[0, 2], K[1, 1] * xy[..., 1] + K[1, 2]], axis=-1)


def distort_pixels(uv: np.ndarray, K: np.ndarray, coeffs) -> np.ndarray:
    """Pixels ``(N, 2)`` where a lens ``coeffs`` puts the ideal pinhole pixels ``uv (N, 2)`` of ``K (3, 3)``.

    ``K`` has no skew (``K[0, 1] = 0``), as every camera here.
    """
    return _to_pixels(distort_normalized(_normalize(uv, K), coeffs), K)


def undistort_pixels(uv_distorted: np.ndarray, K: np.ndarray, coeffs, tol: float = 1e-12) -> np.ndarray:
    """Ideal pinhole pixels ``(N, 2)`` that the lens ``coeffs`` puts at ``uv_distorted (N, 2)``; NaN where none."""
    return _to_pixels(undistort_normalized(_normalize(uv_distorted, K), coeffs, tol), K)


def _radial(r: float, k1: float, k2: float, k3: float) -> float:
    s = r * r
    return r * (1.0 + s * (k1 + s * (k2 + s * k3)))


def radial_fold_radius(coeffs) -> float:
    """The smallest undistorted radius ``r > 0`` (normalized) where ``r (1 + k1 r^2 + k2 r^4 + k3 r^6)`` stops
    growing, or ``inf`` when it grows for every ``r``.

    The derivative ``1 + 3 k1 s + 5 k2 s^2 + 7 k3 s^3`` (``s = r^2``) is 1 at
    the centre; the fold is at its first positive root.
    """
    k1, k2, _, _, k3 = _coefficients(coeffs)
    poly = np.trim_zeros([7.0 * k3, 5.0 * k2, 3.0 * k1, 1.0], "f")
    if len(poly) < 2:
        return float("inf")
    with np.errstate(all="ignore"):  # a vanishing leading coefficient puts a root out at infinity
        roots = np.roots(poly)
    s = [
        float(z.real)
        for z in roots
        if np.isfinite(z) and abs(z.imag) <= 1e-12 * max(1.0, abs(z)) and z.real > 0.0
    ]
    return float(np.sqrt(min(s))) if s else float("inf")


def image_corner_radius(K: np.ndarray, width: int, height: int) -> float:
    """Normalized distance from the principal point of ``K (3, 3)`` to the farthest corner of a
    ``width x height`` image (pixels span ``[0, width] x [0, height]``)."""
    corners = np.array([[0.0, 0.0], [width, 0.0], [0.0, height], [width, height]])
    return float(np.linalg.norm(_normalize(corners, K), axis=1).max())


def _reach(radius: float, k1: float, k2: float, k3: float, below: float) -> float:
    """The undistorted radius in ``(0, below)`` whose radial distortion is ``radius``, where the radial
    model grows up to ``below`` (bisection)."""
    hi = max(1.0, radius)
    with np.errstate(over="ignore", invalid="ignore"):
        while hi < below and _radial(hi, k1, k2, k3) < radius:
            hi *= 2.0
        hi = min(hi, below)
        lo = 0.0
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            if _radial(mid, k1, k2, k3) < radius:
                lo = mid
            else:
                hi = mid
    return hi


def check_monotonic(coeffs, max_radius: float, focal_length_px: float | None = None) -> None:
    """Raise ValueError unless the lens ``coeffs`` is one-to-one over the image.

    The image's farthest corner is at normalized radius ``max_radius`` (see
    :func:`image_corner_radius`). The radial model must keep growing until
    it reaches it: a fold at an undistorted radius ``r*`` whose distorted
    radius is inside the image would show the scene beyond ``r*`` folded back
    over the image, which no lens does. With tangential terms, the
    distortion's Jacobian determinant must also stay positive over the
    undistorted disc that reaches the corner. ``focal_length_px``, when
    given, adds the radii in pixels to the message.
    """
    k1, k2, p1, p2, k3 = _coefficients(coeffs)
    if not (max_radius > 0 and np.isfinite(max_radius)):
        raise ValueError(f"max_radius must be a positive finite number, got {max_radius!r}")
    if not any((k1, k2, p1, p2, k3)):
        return

    def px(r: float) -> str:
        return f" ({r * focal_length_px:.0f} px)" if focal_length_px else ""

    fold = radial_fold_radius(coeffs)
    with np.errstate(over="ignore", invalid="ignore"):
        reached = _radial(fold, k1, k2, k3) if np.isfinite(fold) else np.inf
    if reached <= max_radius:
        raise ValueError(
            f"distortion {[k1, k2, p1, p2, k3]} is not monotonic over the image: the distorted radius "
            f"r (1 + k1 r^2 + k2 r^4 + k3 r^6) stops growing at undistorted radius r = {fold:.4g}{px(fold)}, "
            f"normalized, where it has reached {reached:.4g}{px(reached)}, inside the image, whose farthest corner "
            f"is at {max_radius:.4g}{px(max_radius)}; the scene beyond that radius would fold back over the "
            f"image. Expected a distortion that grows out to the corners: a smaller |k1|, or a k2 > 0 that "
            f"compensates it (a typical webcam: [-0.25, 0.08, 0, 0, 0])"
        )
    if p1 == 0.0 and p2 == 0.0:
        return
    reach = _reach(max_radius, k1, k2, k3, fold)
    if not (np.isfinite(reach) and reach > 0.0):
        raise ValueError(
            f"distortion {[k1, k2, p1, p2, k3]} is not monotonic over the image: no radius in floating point "
            f"reaches the image's farthest corner at {max_radius:.4g}{px(max_radius)}; expected coefficients of "
            f"the size of a lens's (a typical webcam: [-0.25, 0.08, 0, 0, 0])"
        )
    r = np.linspace(0.0, reach, 401)[1:]
    angle = np.linspace(0.0, 2 * np.pi, 256, endpoint=False)
    R, A = np.meshgrid(r, angle, indexing="ij")
    xy = np.stack([R * np.cos(A), R * np.sin(A)], axis=-1)
    with np.errstate(all="ignore"):  # absurd coefficients overflow: not finite is not > 0
        J = distortion_jacobian(xy, coeffs)
        det = J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0]
    bad = ~(det > 0.0)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ValueError(
            f"distortion {[k1, k2, p1, p2, k3]} is not monotonic over the image: with its tangential terms the "
            f"lens folds (Jacobian determinant {det[i, j]:.3g}, not > 0) at undistorted radius r = {r[i]:.4g}{px(r[i])}, "
            f"normalized, angle {np.degrees(angle[j]):.0f} deg, inside the disc of radius {reach:.4g} that reaches "
            f"the image's farthest corner; expected a determinant > 0 out to the corners (smaller p1, p2)"
        )
