"""`gateway sim tracker` in a subprocess, `gateway tracker ACTION` as a one-shot master against it, both
configured by one cell configuration file (the strict schema of `gateway up`), over plain TCP.
The same over mutual TLS and the ACL: test_tracker_cli_tls.py."""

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
[tracker]
kind = "external"
endpoint = "tcp/127.0.0.1:{port}"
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
    path = tmp_path_factory.mktemp("cli") / "cell.toml"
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
    assert banner["role"] == "listens" and banner["security"] == "plain TCP"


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


def test_no_tracker_is_a_one_line_connection_error(capsys):
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    code, out, err = run(capsys, "tracker", "shutdown", "--endpoint", endpoint)
    assert code == 2 and out == ""
    assert err.startswith(f"gateway: error: cannot connect to {endpoint} over plain TCP") and err.count("\n") == 1
    assert ".rs:" not in err and "Traceback" not in err


@pytest.mark.parametrize(("command", "text", "message"), [
    ("tracker", "[tracker]\nkind = 'external'\nkey_prefix = 'a/*'", "Zenoh key"),
    ("sim", "[tracker]\nkind = 'external'\n[sim.tracker]\nwarp = 9", "unknown key 'sim.tracker.warp'"),
    ("tracker", "[tracker]\nkind = 'external'\nofline_timeout_s = 2.0",
     "unknown key 'tracker.ofline_timeout_s'; did you mean 'offline_timeout_s'?"),
    ("sim", "[tracker]\nkind = 'external'\n[sim.tracker]\nrate_hz = 5000.0", "[sim.tracker] rate_hz must be in"),
    ("tracker", "[zenoh]\nendpoint = 'tcp/127.0.0.1:7447'\n[tracker]\nkey_prefix = 'a'",  # the old link file
     "[tracker] kind is required"),
    ("sim", "[tracker]\nkind = 'none'", "this cell has no tracker"),
    ("tracker", "[tracker]\nkind = 'external'\nendpoint = 'tls/127.0.0.1:7447'", "no [zenoh.tls] table"),
])
def test_a_bad_cell_config_exits_2_naming_the_key(tmp_path, capsys, command, text, message):
    bad = tmp_path / "bad.toml"
    bad.write_text(text + "\n", encoding="utf-8")
    argv = ["tracker", "sample"] if command == "tracker" else ["sim", "tracker"]
    code, out, err = run(capsys, *argv, "--config", str(bad))
    assert code == 2 and out == ""
    assert message in err and err.startswith(f"gateway: error: {bad}") and err.count("\n") == 1


def test_options_that_do_not_fit_the_cell_are_refused(tmp_path, capsys):
    plain = tmp_path / "plain.toml"
    plain.write_text("[tracker]\nkind = 'external'\n", encoding="utf-8")
    code, _, err = run(capsys, "tracker", "sample", "--config", str(plain), "--endpoint", "tls/127.0.0.1:7447")
    assert code == 2 and "has no [zenoh.tls] (plain TCP)" in err
    code, _, err = run(capsys, "sim", "tracker", "--config", str(plain), "--cert", "a.pem", "--key", "a.key")
    assert code == 2 and "need a cell with [zenoh.tls]" in err
    code, _, err = run(capsys, "tracker", "sample", "--config", str(plain), "--cert", "a.pem")
    assert code == 2 and "--cert and --key go together" in err
    code, _, err = run(capsys, "tracker", "sample", "--config", str(tmp_path / "missing.toml"))
    assert code == 2 and "cannot read cell configuration" in err
