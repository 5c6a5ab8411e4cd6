"""`gateway sim tracker` and `gateway tracker` on a cell secured with mutual TLS and the ACL.

The cell's configuration is the documented docs/examples/secure_tracker_link.toml (certificates
written by `gateway.zenoh_certs`, the port changed). The cell's router (mutual TLS, access control
generated from the cell's keys) runs in the test process, as `gateway zenoh router` would run it;
`gateway sim tracker` connects to it from its own process with the tracker's certificate, and
`gateway tracker` (in process) with the gateway's. Refusals: a certificate of another CA, no
certificate (plain TCP), and certificates whose common name lacks the role.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gateway.cell_config import load_config
from gateway.cli.main import main
from gateway.zenoh_certs import write_cell_certificates
from gateway.zenoh_security import router_endpoints
from protocol.transforms import from_kuka
from runtime.zenoh_session import open_session
from tests.conftest import free_tcp_port

EXAMPLE = Path(__file__).parents[3] / "docs" / "examples" / "secure_tracker_link.toml"
TARGET_MM, TARGET_ABC = (1500.0, 1800.0, 700.0), (30.0, -10.0, 170.0)  # the example's [sim.tracker]


def secure_config(certs: Path, port: int) -> str:
    """The documented example with this test's certificates, port and no noise (exact ground truth)."""
    text = EXAMPLE.read_text(encoding="utf-8")
    for old, new in (("../../var/zenoh-certs/", f"{certs / 'cell'}/"), ("tls/127.0.0.1:7447", f"tls/127.0.0.1:{port}"),
                     ("noise = true", "noise = false")):
        assert old in text, old
        text = text.replace(old, new)
    return text + f"\n[plc]\nport = {free_tcp_port()}\n"  # for `gateway check`: a free PLC port


@pytest.fixture(scope="module")
def secure_link(tmp_path_factory):
    """(config path, certificate folder, port, sim tracker process, its banner) with the router up."""
    root = tmp_path_factory.mktemp("secure-link")
    write_cell_certificates(root / "cell", ("router", "gateway", "tracker", "intruder"))
    write_cell_certificates(root / "other-ca", ("gateway",))  # the right name, signed by another CA
    port = free_tcp_port()
    path = root / "cell.toml"
    path.write_text(secure_config(root, port), encoding="utf-8")
    router = open_session(router_endpoints(load_config(path)))
    proc = subprocess.Popen([sys.executable, "-m", "gateway", "sim", "tracker", "--config", str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line, f"gateway sim tracker did not start: {proc.stderr.read()}"
        yield path, root, port, proc, json.loads(line)
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=10)
        router.close()


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err: str) -> bool:
    return err.startswith("gateway: error: ") and err.count("\n") == 1 and "Traceback" not in err


def test_the_sim_tracker_and_the_one_shot_master_meet_through_the_tls_router(secure_link, capsys):
    path, _, port, proc, banner = secure_link
    assert banner["endpoint"] == f"tls/127.0.0.1:{port}" and banner["role"] == "connects"
    assert banner["security"] == "mutual TLS as CN=tracker" and banner["pdo_in"] == "cell/tracker/1/pdo/in"
    code, out, err = run(capsys, "tracker", "stationary", "--mode", "fast", "--config", str(path))
    assert code == 0, err
    doc = json.loads(out)
    T = from_kuka(*TARGET_MM, *TARGET_ABC)
    np.testing.assert_allclose(doc["position_mm"], T[:3, 3], atol=1e-9)
    np.testing.assert_allclose(doc["rotation"], T[:3, :3], atol=1e-12)
    assert doc["valid"] and doc["source"] == "stationary"
    assert proc.poll() is None


def test_gateway_check_reaches_the_tracker_through_the_tls_router(secure_link, capsys):
    path, _, _, _, _ = secure_link
    code, out, _ = run(capsys, "check", "--config", str(path), "--timeout", "5")
    report = json.loads(out)
    assert code == 0 and report["ok"] is True, out
    assert [(d["device"], d["kind"], d["ok"]) for d in report["devices"]] == [("plc", "modbus-tcp", True),
                                                                              ("tracker", "external", True)]
    assert report["devices"][1]["seen"]["command_status"] in {"ENTRY", "INITIALIZED"}


def test_a_sim_tracker_without_a_tracker_certificate_is_told_where_to_set_one(secure_link, capsys, tmp_path):
    path, _, _, _, _ = secure_link
    edited = tmp_path / "no-tracker-cert.toml"
    edited.write_text("\n".join(line for line in path.read_text().splitlines()
                                if not line.startswith("tracker_")) + "\n")
    code, _, err = run(capsys, "sim", "tracker", "--config", str(edited))
    assert code == 2 and one_line_error(err)
    assert "[zenoh.tls] names no tracker certificate: set tracker_certificate and tracker_private_key" in err


def test_a_certificate_of_another_ca_cannot_connect(secure_link, capsys):
    path, root, port, _, _ = secure_link
    other = root / "other-ca"
    code, out, err = run(capsys, "tracker", "sample", "--config", str(path),
                         "--cert", str(other / "gateway.pem"), "--key", str(other / "gateway.key"))
    assert code == 2 and out == "" and one_line_error(err)
    assert f"cannot connect to the cell's Zenoh router at tls/127.0.0.1:{port} over mutual TLS" in err
    assert "signed by the cell's CA" in err and ".rs:" not in err


def test_no_certificate_cannot_connect(secure_link, capsys, tmp_path):
    _, _, port, _, _ = secure_link
    plain = tmp_path / "plain.toml"  # the same cell without [zenoh.tls]: plain TCP to the TLS port
    plain.write_text(f"[tracker]\nkind = 'external'\nendpoint = 'tcp/127.0.0.1:{port}'\n", encoding="utf-8")
    code, out, err = run(capsys, "tracker", "sample", "--config", str(plain))
    assert code == 2 and out == "" and one_line_error(err)
    assert f"cannot connect to tcp/127.0.0.1:{port} over plain TCP" in err and "refuses plain TCP" in err


def test_a_certificate_without_the_role_is_named_before_connecting(secure_link, capsys):
    path, root, _, _, _ = secure_link
    cell = root / "cell"
    code, _, err = run(capsys, "tracker", "shutdown", "--config", str(path),
                       "--cert", str(cell / "intruder.pem"), "--key", str(cell / "intruder.key"))
    assert code == 2 and one_line_error(err)
    assert "common name 'intruder', which [zenoh.acl] does not grant the gateway role" in err
    code, _, err = run(capsys, "sim", "tracker", "--config", str(path),
                       "--cert", str(cell / "gateway.pem"), "--key", str(cell / "gateway.key"))
    assert code == 2 and one_line_error(err)
    assert "common name 'gateway', which [zenoh.acl] does not grant the tracker role" in err


def test_the_router_denies_a_role_the_router_does_not_grant(secure_link, capsys, tmp_path):
    """A config that lists the intruder as a gateway, against a router whose ACL does not: connected, but
    the router passes it no tracker frame, and the error says where to look."""
    path, root, _, proc, _ = secure_link
    cell = root / "cell"
    edited = tmp_path / "edited.toml"
    edited.write_text(path.read_text().replace('gateway = ["gateway"]', 'gateway = ["gateway", "intruder"]'))
    code, out, err = run(capsys, "tracker", "shutdown", "--config", str(edited), "--ready-timeout", "0.5",
                         "--cert", str(cell / "intruder.pem"), "--key", str(cell / "intruder.key"))
    assert code == 2 and out == "" and one_line_error(err)
    assert "link offline" in err and "mutual TLS as CN=intruder" in err and "access-control list" in err
    assert proc.poll() is None  # the shutdown never reached the tracker
    code, out, _ = run(capsys, "tracker", "shutdown", "--config", str(path))  # control: the gateway's may
    assert code == 0 and json.loads(out)["completed"]
    assert proc.wait(timeout=20) == 0
