"""Outlier rejection: the injected outliers are exactly the rejected points, and the refit is clean."""

from __future__ import annotations

import numpy as np
import pytest

from gateway.metrology import DegenerateGeometryError, fit_plane, ransac, trim_outliers


def with_outliers(clean: np.ndarray, rng: np.random.Generator, count: int, size: float) -> tuple[np.ndarray, set]:
    """Copy of clean with `count` points pushed by about `size` mm."""
    pts = clean.copy()
    idx = rng.choice(len(pts), count, replace=False)
    pts[idx] += rng.choice([-1, 1], (count, 1)) * rng.uniform(size, 2 * size, (count, 3))
    return pts, set(idx.tolist())


def sphere_points(rng: np.random.Generator, n: int) -> np.ndarray:
    """Noisy points on a sphere of radius 10 about (5, 5, 5)."""
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    return 10 * v + 5 + rng.normal(0, 0.005, (n, 3))


@pytest.mark.parametrize("kind", ["plane", "circle", "sphere", "line"])
def test_ransac_rejects_injected_outliers(kind: str) -> None:
    rng = np.random.default_rng(1)
    n = 60
    if kind == "plane":
        clean = np.column_stack([rng.uniform(-50, 50, (n, 2)), rng.normal(0, 0.005, n)])
    elif kind == "circle":
        t = rng.uniform(0, 2 * np.pi, n)
        clean = np.column_stack([20 * np.cos(t), 20 * np.sin(t), np.zeros(n)]) + rng.normal(0, 0.005, (n, 3))
    elif kind == "line":
        clean = np.outer(rng.uniform(-50, 50, n), [0.6, 0.8, 0.0]) + rng.normal(0, 0.005, (n, 3))
    else:
        clean = sphere_points(rng, n)
    pts, bad = with_outliers(clean, rng, 12, 1.0)
    result = ransac(kind, pts, threshold_mm=0.05)  # type: ignore[arg-type]
    assert set(result.rejected.tolist()) == bad
    assert len(result.inliers) + len(result.rejected) == n
    assert result.fit.rms < 0.01
    assert result.method == "ransac"


def test_ransac_matches_plain_fit_on_inliers_and_is_reproducible() -> None:
    rng = np.random.default_rng(2)
    clean = np.column_stack([rng.uniform(-50, 50, (40, 2)), rng.normal(0, 0.005, 40)])
    pts, _ = with_outliers(clean, rng, 5, 2.0)
    a = ransac("plane", pts, 0.05, seed=3)
    b = ransac("plane", pts, 0.05, seed=3)
    assert np.array_equal(a.inliers, b.inliers)
    direct = fit_plane(pts[a.inliers])
    assert np.allclose(a.fit.normal, direct.normal) and np.allclose(a.fit.point, direct.point)


def test_trimming_cleans_a_cylinder() -> None:
    rng = np.random.default_rng(3)
    t = rng.uniform(0, 2 * np.pi, 48)
    z = np.repeat([0.0, 9.0, 18.0], 16)
    clean = np.column_stack([30 * np.cos(t), 30 * np.sin(t), z]) + rng.normal(0, 0.01, (48, 3))
    pts, bad = with_outliers(clean, rng, 4, 0.5)
    result = trim_outliers("cylinder", pts, rings=np.repeat([0, 1, 2], 16))
    assert set(result.rejected.tolist()) == bad
    assert abs(result.fit.radius - 30.0) < 0.01
    # ransac on a cylinder falls back to trimming (no minimal solver)
    assert ransac("cylinder", pts, 0.05).method == "trim"


def test_robust_refuses_bad_arguments() -> None:
    pts = np.random.default_rng(4).normal(size=(10, 3))
    with pytest.raises(DegenerateGeometryError, match="unknown feature"):
        ransac("cone", pts, 0.1)  # type: ignore[arg-type]
    with pytest.raises(DegenerateGeometryError, match="positive"):
        ransac("plane", pts, 0.0)
