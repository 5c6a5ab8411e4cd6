"""Benchmark: our least-squares fits next to scikit-spatial and the source thesis' methods.

Same data in one run for every method: time (best of several runs), error against the ground
truth, and peak memory (tracemalloc, which sees numpy's buffers) at 100 / 10,000 / 100,000 points.

Data (mm): realistic probe noise sigma = 0.01 mm per coordinate, features about 3 m from the
origin (the tracker frame), and the sampling a probe gives:
- plane: a 200 mm patch tilted 20 deg;
- circle: a 30 mm radius circle in a plane tilted 10 deg, sampled on a 180 deg arc;
- sphere: a 12.7 mm sphere sampled on its upper hemisphere;
- cylinder: a 30 mm radius bore with its axis tilted 2 deg, three rings 9 mm apart (SPEC 6.2),
  random angles; cylinder-8x3 the same with the source's 24 points, 8 evenly spaced per ring.

Baselines: scikit-spatial 10 (Plane.best_fit, Cylinder.best_fit) and the source's methods
(plane by regressing z on x, y; circle centre = centroid, radius = mean distance to it;
cylinder = ring centroids and mean ring radius). scikit-spatial's default SVD builds an n x n
matrix, so its plane is called with full_matrices=False (linear memory); its cylinder fit (which
calls the default SVD inside and evaluates its objective in Python loops) is run only up to
CYLINDER_SKSPATIAL_MAX points and reported as skipped above.

Run: .venv/bin/python benchmarks/fits.py [--sizes 100 10000 100000]
"""

from __future__ import annotations

import argparse
import json
import math
import time
import tracemalloc
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
from skspatial.objects import Cylinder, Plane

from gateway.metrology import fit_circle_3d, fit_cylinder, fit_plane, fit_sphere

#: scikit-spatial's cylinder fit is O(n^2) in memory (17 MB at 1,000 points, ~1.7 GB at 10,000)
#: and takes about 2.5 s per 1,000 points; above this size it is skipped.
CYLINDER_SKSPATIAL_MAX = 1000
SIGMA_MM = 0.01
FAR = np.array([3000.0, -1500.0, 800.0])


def unit(v: np.ndarray) -> np.ndarray:
    """v / |v|."""
    return v / np.linalg.norm(v)


def basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing n to an orthonormal frame."""
    u = unit(np.cross([0.0, 1.0, 0.0] if abs(n[1]) < 0.9 else [1.0, 0.0, 0.0], n))
    return u, np.cross(n, u)


def make_data(feature: str, n: int, rng: np.random.Generator) -> tuple[np.ndarray, dict[str, Any], Any]:
    """(points, truth, extra) for one feature."""
    noise = rng.normal(0.0, SIGMA_MM, (n, 3))
    if feature == "plane":
        normal = np.array([math.sin(math.radians(20)), 0.0, math.cos(math.radians(20))])
        u, v = basis(normal)
        xy = rng.uniform(-100, 100, (n, 2))
        return FAR + xy[:, :1] * u + xy[:, 1:] * v + noise, {"point": FAR, "normal": normal}, None
    if feature == "circle":
        normal = np.array([0.0, math.sin(math.radians(10)), math.cos(math.radians(10))])
        u, v = basis(normal)
        t = rng.uniform(0, math.pi, n)
        pts = FAR + 30.0 * (np.outer(np.cos(t), u) + np.outer(np.sin(t), v)) + noise
        return pts, {"center": FAR, "normal": normal, "radius": 30.0}, None
    if feature == "sphere":
        s = rng.normal(size=(n, 3))
        s[:, 2] = np.abs(s[:, 2])
        s /= np.linalg.norm(s, axis=1)[:, None]
        return FAR + 12.7 * s + noise, {"center": FAR, "radius": 12.7}, None
    axis = np.array([math.sin(math.radians(2)), 0.0, math.cos(math.radians(2))])
    u, v = basis(axis)
    rings = np.arange(n) % 3
    if feature == "cylinder-8x3":  # the source's sampling: 8 evenly spaced points per ring
        t = np.repeat(np.linspace(0, 2 * math.pi, 8, endpoint=False), 3)[:n] + 0.3
    else:
        t = rng.uniform(0, 2 * math.pi, n)
    pts = FAR + np.outer(rings * 9.0, axis) + 30.0 * (np.outer(np.cos(t), u) + np.outer(np.sin(t), v)) + noise
    return pts, {"point": FAR, "axis": axis, "radius": 30.0}, rings


def angle_urad(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two lines, urad."""
    return 1e6 * math.atan2(float(np.linalg.norm(np.cross(a, b))), abs(float(a @ b)))


def line_distance_um(p: np.ndarray, point: np.ndarray, direction: np.ndarray) -> float:
    """Distance from p to a line, um."""
    d = p - point
    return 1e3 * float(np.linalg.norm(d - (d @ direction) * direction))


# ---- methods: each returns a dict of the estimated parameters ------------------------------


def ours(feature: str, pts: np.ndarray, rings: Any) -> dict[str, Any]:
    """Our orthogonal least-squares fits."""
    if feature == "plane":
        f = fit_plane(pts)
        return {"point": f.point, "normal": f.normal}
    if feature == "circle":
        c = fit_circle_3d(pts)
        return {"center": c.center, "normal": c.normal, "radius": c.radius}
    if feature == "sphere":
        s = fit_sphere(pts)
        return {"center": s.center, "radius": s.radius}
    y = fit_cylinder(pts, rings)
    return {"point": y.point_on_axis, "axis": y.axis, "radius": y.radius}


def skspatial(feature: str, pts: np.ndarray, rings: Any) -> dict[str, Any]:
    """scikit-spatial 10."""
    if feature == "plane":
        p = Plane.best_fit(pts, full_matrices=False)
        return {"point": np.asarray(p.point), "normal": unit(np.asarray(p.normal))}
    c = Cylinder.best_fit(pts)
    return {"point": np.asarray(c.point), "axis": unit(np.asarray(c.vector)), "radius": float(c.radius)}


def source(feature: str, pts: np.ndarray, rings: Any) -> dict[str, Any]:
    """The thesis' methods: z-regression plane, centroid circles."""
    if feature == "plane":
        A = np.column_stack([pts[:, 0], pts[:, 1], np.ones(len(pts))])
        a, b, c = np.linalg.lstsq(A, pts[:, 2], rcond=None)[0]
        normal = unit(np.array([-a, -b, 1.0]))
        return {"point": np.array([0.0, 0.0, c]), "normal": normal}
    if feature == "circle":
        centre = pts.mean(axis=0)
        return {"center": centre, "radius": float(np.mean(np.linalg.norm(pts - centre, axis=1)))}
    centres = np.array([pts[rings == k].mean(axis=0) for k in np.unique(rings)])
    radii = [np.mean(np.linalg.norm(pts[rings == k] - centres[i], axis=1)) for i, k in enumerate(np.unique(rings))]
    axis = unit(np.linalg.svd(centres - centres.mean(axis=0))[2][0])
    return {"point": centres.mean(axis=0), "axis": axis, "radius": float(np.mean(radii))}


def errors(feature: str, est: dict[str, Any], truth: dict[str, Any], centroid: np.ndarray) -> dict[str, float]:
    """Errors against the truth: um for lengths, urad for angles (axis position at the data centroid)."""
    if feature == "plane":
        return {
            "normal_urad": angle_urad(est["normal"], truth["normal"]),
            "offset_um": 1e3 * abs(float((est["point"] - truth["point"]) @ truth["normal"])),
        }
    if feature in ("circle", "sphere"):
        out = {
            "center_um": 1e3 * float(np.linalg.norm(est["center"] - truth["center"])),
            "radius_um": 1e3 * abs(est["radius"] - truth["radius"]),
        }
        if "normal" in est:
            out["normal_urad"] = angle_urad(est["normal"], truth["normal"])
        return out
    d = centroid - est["point"]
    foot = est["point"] + (d @ est["axis"]) * est["axis"]  # the estimated axis at the centroid's height
    return {
        "axis_urad": angle_urad(est["axis"], truth["axis"]),
        "axis_position_um": line_distance_um(foot, truth["point"], truth["axis"]),
        "radius_um": 1e3 * abs(est["radius"] - truth["radius"]),
    }


def measure(fn: Callable[[], dict[str, Any]], repeats: int) -> tuple[dict[str, Any], float, float]:
    """(result, best time in ms, peak memory in MB) of fn."""
    tracemalloc.start()
    result = fn()
    peak = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.stop()
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return result, 1e3 * best, peak


BASELINES = {
    "plane": ["skspatial", "source"],
    "circle": ["source"],
    "sphere": [],
    "cylinder": ["skspatial", "source"],
    "cylinder-8x3": ["skspatial", "source"],
}
METHODS = {"ours": ours, "skspatial": skspatial, "source": source}


def run(sizes: list[int], seed: int = 1) -> list[dict[str, Any]]:
    """All measurements as rows."""
    rows = []
    for feature in BASELINES:
        for n in sizes if feature != "cylinder-8x3" else [24]:
            rng = np.random.default_rng(seed + n)
            pts, truth, rings = make_data(feature, n, rng)
            repeats = 5 if n <= 10_000 else 2
            for name in ["ours", *BASELINES[feature]]:
                row: dict[str, Any] = {"feature": feature, "n": n, "method": name}
                if name == "skspatial" and feature.startswith("cylinder") and n > CYLINDER_SKSPATIAL_MAX:
                    row["skipped"] = f"O(n^2) memory and ~2.5 s per 1,000 points; run up to {CYLINDER_SKSPATIAL_MAX}"
                    rows.append(row)
                    continue
                reps = 1 if name == "skspatial" and feature.startswith("cylinder") else repeats
                try:
                    est, ms, mb = measure(partial(METHODS[name], feature, pts, rings), reps)
                except (ValueError, np.linalg.LinAlgError) as exc:
                    row["failed"] = str(exc)
                    rows.append(row)
                    continue
                row.update({"time_ms": ms, "peak_mb": mb, "errors": errors(feature, est, truth, pts.mean(axis=0))})
                rows.append(row)
    return rows


def summary_line(row: dict[str, Any]) -> str:
    """One human-readable line per row."""
    head = f"{row['feature']:8s} n={row['n']:>7,d} {row['method']:9s}"
    if "skipped" in row:
        return f"{head} skipped: {row['skipped']}"
    if "failed" in row:
        return f"{head} failed: {row['failed']}"
    errs = ", ".join(f"{k} {v:.3g}" for k, v in row["errors"].items())
    return f"{head} {row['time_ms']:9.3f} ms {row['peak_mb']:8.2f} MB  {errs}"


def markdown_table(rows: list[dict[str, Any]]) -> str:
    """The benchmark table for docs/metrology.md."""
    lines = [
        "| feature | n | method | time (ms) | peak memory (MB) | errors vs truth (um, urad) |",
        "|---|---:|---|---:|---:|---|",
    ]
    for row in rows:
        if "skipped" in row or "failed" in row:
            note = row.get("skipped") or "failed: " + row["failed"]
            lines.append(f"| {row['feature']} | {row['n']:,} | {row['method']} | - | - | {note} |")
            continue
        errs = ", ".join(f"{k} {v:.3g}" for k, v in row["errors"].items())
        cells = [row["feature"], f"{row['n']:,}", row["method"], f"{row['time_ms']:.3f}", f"{row['peak_mb']:.2f}", errs]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    """Run the benchmark; print JSON, then one line per measurement (and a markdown table with --markdown)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 10_000, 100_000])
    parser.add_argument("--markdown", action="store_true", help="also print the table for docs/metrology.md")
    args = parser.parse_args()
    rows = run(args.sizes)
    print(json.dumps({"sigma_mm": SIGMA_MM, "rows": rows}, indent=1))
    for row in rows:
        print(summary_line(row))
    if args.markdown:
        print(markdown_table(rows))


if __name__ == "__main__":
    main()
