"""Decode + convert tracker input frames: single-frame path and batch path vs a naive baseline.

The baseline is what a straightforward port of the source would do: unpack each field on its
own with `struct.unpack_from`, then convert with per-frame Python math through axis-angle and
Rodrigues' formula (the source's route, 3.3.5). All three run on the same frames in one run.

Prints one JSON object and one human-readable line per path. Targets: single-frame path under
10 us per frame, batch path over 2 million frames/s; the tracker's bus maximum is 1 kHz.
"""

from __future__ import annotations

import json
import math
import struct
import time

import numpy as np

from protocol.tracker_frames import InputFrame, convert_batch, convert_measurement, decode_input_frames

N_SINGLE = 50_000
N_BATCH = 1_000_000


def make_frames(n: int, seed: int = 1) -> bytes:
    """n realistic valid frames back to back."""
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    arr = np.zeros(n, dtype=[("status", "<u4"), ("hz", "<f8"), ("vt", "<f8"), ("d", "<f8"), ("q", "<f8", (4,)),
                             ("ts", "<u8"), ("resp", "u1", (4,)), ("args", "<u4", (4,))])
    arr["status"] = 2
    arr["hz"] = rng.uniform(0, 2 * np.pi, n)
    arr["vt"] = rng.uniform(0.5, 2.5, n)
    arr["d"] = rng.uniform(1.0, 10.0, n)
    arr["q"] = q
    arr["ts"] = np.arange(n)
    assert arr.dtype.itemsize == 88
    return arr.tobytes()


def naive_decode_convert(raw: bytes) -> tuple[tuple[float, float, float], list[list[float]]]:
    """Field-by-field unpacking and the source's axis-angle route, per frame."""
    status = struct.unpack_from("<I", raw, 0)[0]
    hz = struct.unpack_from("<d", raw, 4)[0]
    vt = struct.unpack_from("<d", raw, 12)[0]
    d = struct.unpack_from("<d", raw, 20)[0] * 1000.0
    q = [struct.unpack_from("<d", raw, 28 + 8 * i)[0] for i in range(4)]
    struct.unpack_from("<Q", raw, 60)
    [struct.unpack_from("<B", raw, 68 + i)[0] for i in range(4)]
    [struct.unpack_from("<I", raw, 72 + 4 * i)[0] for i in range(4)]
    x, y, z = d * math.sin(vt) * math.cos(hz), d * math.sin(vt) * math.sin(hz), d * math.cos(vt)
    theta = 2.0 * math.acos(max(-1.0, min(1.0, q[0])))
    s = math.sin(theta / 2.0) or 1e-300
    sx, sy, sz = q[1] / s, q[2] / s, q[3] / s
    S = [[0.0, -sz, sy], [sz, 0.0, -sx], [-sy, sx, 0.0]]
    S2 = [[sum(S[i][k] * S[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    R = [[(1.0 if i == j else 0.0) + math.sin(theta) * S[i][j] + (1 - math.cos(theta)) * S2[i][j]
          for j in range(3)] for i in range(3)]
    _ = status
    return (x, y, z), R


def best_of(repeats: int, fn) -> float:
    """Shortest wall time of `repeats` runs of fn()."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> int:
    buf = make_frames(N_BATCH)
    singles = [buf[i * 88:(i + 1) * 88] for i in range(N_SINGLE)]

    # correctness: all three paths agree on the same frames
    batch = convert_batch(decode_input_frames(buf[: 1000 * 88]))
    for i in range(0, 1000, 97):
        m = convert_measurement(InputFrame.decode(singles[i]))
        p, R = naive_decode_convert(singles[i])
        assert np.allclose(m.position_mm, batch.positions_mm[i]) and np.allclose(p, m.position_mm)
        assert np.allclose(R, m.rotation, atol=1e-9) and np.allclose(batch.rotations[i], m.rotation)

    t_naive = best_of(3, lambda: [naive_decode_convert(r) for r in singles])
    t_single = best_of(3, lambda: [convert_measurement(InputFrame.decode(r)) for r in singles])
    t_batch = best_of(3, lambda: convert_batch(decode_input_frames(buf)))

    result = {
        "benchmark": "frames",
        "frames_single_path": N_SINGLE,
        "frames_batch_path": N_BATCH,
        "baseline_naive_us_per_frame": t_naive / N_SINGLE * 1e6,
        "single_frame_us_per_frame": t_single / N_SINGLE * 1e6,
        "batch_frames_per_s": N_BATCH / t_batch,
        "baseline_naive_frames_per_s": N_SINGLE / t_naive,
        "single_speedup_vs_baseline": t_naive / t_single,
        "batch_speedup_vs_baseline": (N_BATCH / t_batch) / (N_SINGLE / t_naive),
        "bus_maximum_frames_per_s": 1000,
        "targets": {"single_frame_us_per_frame": 10.0, "batch_frames_per_s": 2_000_000},
    }
    print(json.dumps(result, indent=2))
    print(
        f"naive baseline {result['baseline_naive_us_per_frame']:.2f} us/frame | "
        f"single-frame path {result['single_frame_us_per_frame']:.2f} us/frame "
        f"({result['single_speedup_vs_baseline']:.1f}x) | "
        f"batch path {result['batch_frames_per_s'] / 1e6:.2f} M frames/s "
        f"({result['batch_speedup_vs_baseline']:.0f}x) | bus maximum 1 kHz",
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
