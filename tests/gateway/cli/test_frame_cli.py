"""`gateway frame decode|encode` through the real console entry point (subprocess)."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.protocol.test_tracker_frames import GOLDEN_INPUT_HEX, GOLDEN_OUTPUT_HEX


def run(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gateway", *args], input=stdin, capture_output=True,
                          text=True, timeout=60)


def test_decode_golden_frame() -> None:
    result = run("frame", "decode", GOLDEN_INPUT_HEX)
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    assert doc["status"] == 2 and doc["valid"] is True
    assert (doc["angle_hz"], doc["angle_vt"], doc["distance"]) == (0.5, 1.0, 2.0)
    assert doc["quaternion"] == [1.0, 0.0, 0.0, 0.0]
    assert doc["timestamp"] == 0x0102030405060708
    assert abs(doc["position_mm"][2] - 2000 * 0.5403023058681398) < 1e-9
    assert doc["rotation"] == [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    r = doc["response"]
    assert (r["version"], r["command_id"], r["status"], r["job_id"]) == (0x11, 4, 0x0F, 2)
    assert r["status_name"] == "COMPLETED" and r["arguments"] == [5, 0, 0, 0x01020304]


def test_decode_from_stdin_and_error_status() -> None:
    raw = bytearray.fromhex(GOLDEN_INPUT_HEX)
    raw[70] = 0x13
    result = run("frame", "decode", "-", stdin=raw.hex() + "\n")
    assert result.returncode == 0, result.stderr
    response = json.loads(result.stdout)["response"]
    assert response["status_name"] == "ERROR" and response["error"].startswith("UNKNOWN_ERROR")


def test_decode_bad_input_one_line_error() -> None:
    for bad in ("00ff", "zz", GOLDEN_INPUT_HEX + "00"):
        result = run("frame", "decode", bad)
        assert result.returncode != 0
        assert result.stdout == ""
        assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr


def test_encode_example_from_issue() -> None:
    doc = {"version": 17, "command_id": 3, "control": 1, "job_id": 2,
           "arguments": [{"f32": 0.5}, {"f32": 1.2}, {"f32": 2.5}, {"u32": 1}]}
    result = run("frame", "encode", stdin=json.dumps(doc))
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == GOLDEN_OUTPUT_HEX


def test_encode_bad_input() -> None:
    for bad in ("not json", "[]", '{"job_id": 300}', '{"arguments": [{"f64": 1}]}'):
        result = run("frame", "encode", stdin=bad)
        assert result.returncode != 0
        assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr
