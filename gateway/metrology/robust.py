"""Outlier rejection: RANSAC on minimal samples, or iterative MAD trimming, then a least-squares refit.

RANSAC (line, plane, circle, sphere) draws minimal samples with a seeded generator, keeps the
consensus set with the most points within `threshold_mm` (ties: smaller sum of squares), refits
it by least squares and takes as inliers every point within the threshold of the refit.
Trimming (every feature, the only choice for cylinders, which have no closed-form minimal
solver) alternates a least-squares fit and the rejection of points beyond
max(k * 1.4826 * MAD, min_threshold_mm) until the inlier set stops changing: a hard-redescending
M-estimator.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gateway.metrology._points import as_points
from gateway.metrology.circles import fit_circle_3d
from gateway.metrology.cylinders import fit_cylinder
from gateway.metrology.distances import feature_distances
from gateway.metrology.errors import DegenerateGeometryError
from gateway.metrology.planes import fit_line, fit_plane
from gateway.metrology.results import CircleFit, CylinderFit, LineFit, PlaneFit, SphereFit
from gateway.metrology.spheres import fit_sphere

Array = NDArray[np.float64]
Kind = Literal["line", "plane", "circle", "sphere", "cylinder"]
AnyFit = LineFit | PlaneFit | CircleFit | SphereFit | CylinderFit

FITS: dict[str, Callable[..., Any]] = {
    "line": fit_line,
    "plane": fit_plane,
    "circle": fit_circle_3d,
    "sphere": fit_sphere,
    "cylinder": fit_cylinder,
}
MIN_POINTS = {"line": 2, "plane": 3, "circle": 3, "sphere": 4, "cylinder": 5}


@dataclass(frozen=True, eq=False)
class RobustFit:
    """A least-squares refit on the inliers, and which input points were kept or rejected."""

    fit: AnyFit
    inliers: NDArray[np.intp]
    rejected: NDArray[np.intp]
    threshold_mm: float
    method: str


def _minimal_distances(kind: str, sample: Array, p: Array) -> Array | None:
    """|distance| of all points to the feature through a minimal sample, or None if degenerate."""
    if kind == "line":
        d = sample[1] - sample[0]
        norm = np.linalg.norm(d)
        if norm == 0.0:
            return None
        d /= norm
        q = p - sample[0]
        return np.linalg.norm(q - np.outer(q @ d, d), axis=1)
    if kind == "plane":
        n = np.cross(sample[1] - sample[0], sample[2] - sample[0])
        norm = np.linalg.norm(n)
        if norm < 1e-12 * max(np.linalg.norm(sample[1] - sample[0]), 1.0) ** 2:
            return None
        return np.abs((p - sample[0]) @ (n / norm))
    if kind == "circle":
        a, b = sample[0] - sample[2], sample[1] - sample[2]
        axb = np.cross(a, b)
        denom = 2.0 * (axb @ axb)
        if denom < 1e-18 * max(a @ a, 1.0) ** 2:
            return None
        center = sample[2] + np.cross(np.dot(a, a) * b - np.dot(b, b) * a, axb) / denom
        n = axb / np.sqrt(axb @ axb)
        radius = np.linalg.norm(sample[2] - center)
        d = p - center
        h = d @ n
        return np.hypot(h, np.linalg.norm(d - np.outer(h, n), axis=1) - radius)
    if kind == "sphere":
        A = 2.0 * (sample[1:] - sample[0])
        b = np.sum(sample[1:] ** 2 - sample[0] ** 2, axis=1)
        if abs(np.linalg.det(A)) < 1e-12 * max(np.abs(A).max(), 1.0) ** 3:
            return None
        center = np.linalg.solve(A, b)
        radius = np.linalg.norm(sample[0] - center)
        return np.abs(np.linalg.norm(p - center, axis=1) - radius)
    raise DegenerateGeometryError(f"RANSAC has no minimal solver for a {kind}; use trim_outliers")


def ransac(
    kind: Kind,
    points: ArrayLike,
    threshold_mm: float,
    *,
    confidence: float = 0.999,
    max_iterations: int = 2000,
    seed: int = 0,
    **fit_kwargs: Any,
) -> RobustFit:
    """RANSAC for a line, plane, circle or sphere, then a least-squares refit on the inliers."""
    if kind not in FITS:
        raise DegenerateGeometryError(f"unknown feature {kind!r}; expected one of {', '.join(FITS)}")
    if kind == "cylinder":
        return trim_outliers(kind, points, min_threshold_mm=threshold_mm, **fit_kwargs)
    if not threshold_mm > 0.0:
        raise DegenerateGeometryError("RANSAC threshold must be a positive distance in mm")
    s = MIN_POINTS[kind]
    p = as_points(points, s, kind)
    n = p.shape[0]
    rng = np.random.default_rng(seed)
    best_mask: Array | None = None
    best_key = (-1, 0.0)
    needed, iteration = max_iterations, 0
    while iteration < min(needed, max_iterations):
        iteration += 1
        dist = _minimal_distances(kind, p[rng.choice(n, size=s, replace=False)], p)
        if dist is None:
            continue
        mask = dist <= threshold_mm
        count = int(mask.sum())
        key = (count, -float(np.sum(dist[mask] ** 2)))
        if key > best_key:
            best_key, best_mask = key, mask
            w = count / n
            if w >= 1.0:
                break
            needed = math.ceil(math.log(1.0 - confidence) / math.log(1.0 - w**s)) if w > 0 else max_iterations
    if best_mask is None or best_key[0] < s:
        raise DegenerateGeometryError(f"{kind}: RANSAC found no consensus; check the threshold or the points")
    fit = FITS[kind](p[best_mask], **fit_kwargs)
    for _ in range(3):  # the refit may gather or drop points near the threshold
        mask = np.abs(feature_distances(fit, p)) <= threshold_mm
        if mask.sum() < s or np.array_equal(mask, best_mask):
            break
        best_mask = mask
        fit = FITS[kind](p[best_mask], **fit_kwargs)
    return RobustFit(fit, np.flatnonzero(best_mask), np.flatnonzero(~best_mask), float(threshold_mm), "ransac")


def trim_outliers(
    kind: Kind,
    points: ArrayLike,
    *,
    k: float = 3.0,
    min_threshold_mm: float = 0.0,
    max_rounds: int = 10,
    rings: ArrayLike | None = None,
    **fit_kwargs: Any,
) -> RobustFit:
    """Least-squares fit with iterative rejection beyond max(k * robust sigma, min_threshold_mm)."""
    if kind not in FITS:
        raise DegenerateGeometryError(f"unknown feature {kind!r}; expected one of {', '.join(FITS)}")
    p = as_points(points, MIN_POINTS[kind], kind)
    labels = None if rings is None else np.asarray(rings).reshape(-1)

    def fit_subset(mask: Array) -> AnyFit:
        if kind == "cylinder":
            return fit_cylinder(p[mask], None if labels is None else labels[mask], **fit_kwargs)
        return FITS[kind](p[mask], **fit_kwargs)

    mask = np.ones(p.shape[0], dtype=bool)
    fit = fit_subset(mask)
    threshold = math.inf
    for _ in range(max_rounds):
        dist = feature_distances(fit, p)
        inlier_dist = dist[mask]
        sigma = 1.4826 * float(np.median(np.abs(inlier_dist - np.median(inlier_dist))))
        threshold = max(k * sigma, min_threshold_mm)
        new_mask = np.abs(dist) <= threshold
        if new_mask.sum() < MIN_POINTS[kind] or np.array_equal(new_mask, mask):
            break
        mask = new_mask
        fit = fit_subset(mask)
    return RobustFit(fit, np.flatnonzero(mask), np.flatnonzero(~mask), float(threshold), "trim")
