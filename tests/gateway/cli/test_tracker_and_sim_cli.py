"""`gateway sim tracker` in a subprocess, `gateway tracker ACTION` as a one-shot master against it."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from gateway.cli.main import main
from protocol.transforms import from_kuka
from tests.conftest import free_tcp_port

CONFIG = """
[zenoh]
endpoint = "tcp/127.0.0.1:{port}"

[tracker]
key_prefix = "clitest"
tracker_id = "t7"
offline_timeout_s = 5.0
state_timeouts = {{ requested = 5.0, started = 5.0, releasing = 5.0 }}

[sim.tracker]
noise = false
target_position_mm = [1000.0, -2000.0, 500.0]
target_abc_deg = [10.0, 20.0, 30.0]
"""


@pytest.fixture(scope="module")
def running_sim(tmp_path_factory):
    port = free_tcp_port()
    path = tmp_path_factory.mktemp("cli") / "tracker.toml"
    path.write_text(CONFIG.format(port=port), encoding="utf-8")
    proc = subprocess.Popen([sys.executable, "-m", "gateway", "sim", "tracker", "--config", str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    banner = json.loads(proc.stdout.readline())
    yield proc, banner, ["--config", str(path)]
    if proc.poll() is None:
        proc.terminate()
        proc.wait(timeout=10)


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_banner_names_the_keys(running_sim):
    _, banner, _ = running_sim
    assert banner["pdo_in"] == "clitest/tracker/t7/pdo/in" and banner["pdo_out"] == "clitest/tracker/t7/pdo/out"
    assert banner["rate_hz"] == 250.0 and banner["cycle_s"] == pytest.approx(0.004)


def test_every_command_from_the_cli(running_sim, capsys):
    proc, _, opts = running_sim
    code, out, _ = run(capsys, "tracker", "stationary", "--mode", "fast", *opts)
    assert code == 0
    doc = json.loads(out)
    for key in ("position_mm", "rotation", "quaternion", "status", "valid"):
        assert key in doc
    T = from_kuka(1000.0, -2000.0, 500.0, 10.0, 20.0, 30.0)
    np.testing.assert_allclose(doc["position_mm"], T[:3, 3], atol=1e-9)
    np.testing.assert_allclose(doc["rotation"], T[:3, :3], atol=1e-12)
    assert doc["valid"] and doc["source"] == "stationary"

    code, out, _ = run(capsys, "tracker", "go-to", "--hz", "5.18", "--v", "1.37", "--distance", "2.29",
                       "--find-target", *opts)
    assert code == 0 and json.loads(out)["completed"]
    code, out, _ = run(capsys, "tracker", "sample", *opts)
    assert code == 0 and json.loads(out)["valid"]
    code, out, _ = run(capsys, "tracker", "set-target", "1", *opts)
    assert code == 0 and json.loads(out) == {"command": "SET_TARGET", "completed": True, "target_id": 1}

    code, out, err = run(capsys, "tracker", "set-target", "99", *opts)
    assert code == 2 and out == ""
    assert "INVALID_ARGUMENTS (code 1)" in err

    code, out, _ = run(capsys, "tracker", "shutdown", *opts)
    assert code == 0 and json.loads(out)["completed"]
    assert proc.wait(timeout=20) == 0  # the simulated tracker ends all communication and exits
    assert "shut down" in proc.stderr.read()


def test_no_tracker_is_link_offline(capsys):
    code, out, err = run(capsys, "tracker", "shutdown", "--endpoint", f"tcp/127.0.0.1:{free_tcp_port()}",
                         "--ready-timeout", "1")
    assert code == 2 and out == "" and "link offline" in err


def test_bad_config_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[tracker]\nkey_prefix = 'a/*'\n", encoding="utf-8")
    code, _, err = run(capsys, "tracker", "sample", "--config", str(bad))
    assert code == 2 and "Zenoh key" in err
    bad.write_text("[sim.tracker]\nwarp = 9\n", encoding="utf-8")
    code, _, err = run(capsys, "sim", "tracker", "--config", str(bad))
    assert code == 2 and "warp" in err
    code, _, err = run(capsys, "tracker", "sample", "--config", str(tmp_path / "missing.toml"))
    assert code == 2 and "cannot read tracker config" in err
