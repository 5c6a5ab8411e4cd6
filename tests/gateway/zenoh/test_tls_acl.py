"""Mutual TLS and the access-control list over real Zenoh sessions on loopback.

A simulated-tracker cell runs with [zenoh.tls]: its simulated side's router session listens on a
``tls/127.0.0.1:PORT`` endpoint, requires client certificates of the cell's CA and enforces the
ACL generated from the cell's keys; the gateway connects with its certificate (CN "gateway").
Outside sessions play the tracker, a plant reader, an intruder with a valid certificate of the
wrong role and a rogue with a certificate of another CA. Each refusal is checked beside a
control that the same traffic from the right role does get through.
"""

from __future__ import annotations

import asyncio
import json
import time
from pathlib import Path

import pytest
import zenoh

from gateway.cell import build_cell, parse_config
from gateway.plant_bus import PlantBus
from gateway.zenoh_certs import write_cell_certificates
from protocol.tracker_frames import CommandResponse, InputFrame, OutputFrame
from runtime.clock import Clock
from tests.conftest import free_tcp_port

pytestmark = pytest.mark.wall_clock  # outside Zenoh sessions, waits in wall time

ROLES = ("router", "gateway", "tracker", "plant-reader", "intruder")
PDO_IN, PDO_OUT = "cell/tracker/1/pdo/in", "cell/tracker/1/pdo/out"
FORGED_DISTANCE_M = 12.3456


@pytest.fixture(scope="module")
def certs(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("certs")
    write_cell_certificates(out / "cell", ROLES)
    write_cell_certificates(out / "other-ca", ("tracker",))  # the right name, signed by another CA
    return out


def secure_config_text(certs: Path, zenoh_port: int, plc_port: int, storage: Path) -> str:
    c = certs / "cell"
    return f"""
[plc]
port = {plc_port}
[tracker]
kind = "simulated"
endpoint = "tls/127.0.0.1:{zenoh_port}"
offline_timeout_s = 1.0
[sim.tracker]
rate_hz = 50.0
[storage]
path = "{storage}"
[zenoh.tls]
root_ca_certificate = "{c / 'ca.pem'}"
certificate = "{c / 'gateway.pem'}"
private_key = "{c / 'gateway.key'}"
router_certificate = "{c / 'router.pem'}"
router_private_key = "{c / 'router.key'}"
"""


def client_session(certs: Path, port: int, name: str, ca_dir: str = "cell") -> zenoh.Session:
    """An outside session connecting to the cell's router with NAME's certificate."""
    d = certs / ca_dir
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("transport/link/tls", json.dumps({
        "root_ca_certificate": str(certs / "cell" / "ca.pem"), "enable_mtls": True,
        "connect_certificate": str(d / f"{name}.pem"), "connect_private_key": str(d / f"{name}.key")}))
    return zenoh.open(conf)


async def wait_until(predicate, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        await asyncio.sleep(0.02)
    return True


def forged_completed_frame(job_id: int = 7) -> bytes:
    """A frame a forger would send: valid bit, invented position, a stationary result COMPLETED."""
    return InputFrame(status=2, angle_hz=0.5, angle_vt=1.2, distance=FORGED_DISTANCE_M,
                      quaternion=(1.0, 0.0, 0.0, 0.0), timestamp=123,
                      response=CommandResponse(version=1, command_id=3, status=3, job_id=job_id)).encode()


@pytest.fixture
async def secure_cell(certs, tmp_path):
    zenoh_port, plc_port = free_tcp_port(), free_tcp_port()
    config = parse_config(secure_config_text(certs, zenoh_port, plc_port, tmp_path / "store.sqlite3"), "secure.toml")
    cell = build_cell(config, Clock())
    async with cell:
        assert cell.tracker is not None
        assert await wait_until(lambda: cell.tracker.online), "the gateway never saw the tracker over TLS"
        yield cell, zenoh_port


async def test_a_session_without_a_certificate_of_the_cell_ca_cannot_connect(secure_cell, certs):
    cell, port = secure_cell
    with pytest.raises(zenoh.ZError):
        client_session(certs, port, "tracker", ca_dir="other-ca")
    plain = zenoh.Config()
    plain.insert_json5("mode", '"client"')
    plain.insert_json5("connect/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
    plain.insert_json5("scouting/multicast/enabled", "false")
    plain.insert_json5("transport/link/tls", json.dumps({"root_ca_certificate": str(certs / "cell" / "ca.pem")}))
    with pytest.raises(zenoh.ZError):  # no client certificate at all
        zenoh.open(plain)
    tcp = zenoh.Config()
    tcp.insert_json5("mode", '"client"')
    tcp.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    tcp.insert_json5("scouting/multicast/enabled", "false")
    with pytest.raises(zenoh.ZError):  # plain TCP to the TLS port
        zenoh.open(tcp)
    assert cell.tracker.online


async def test_only_the_tracker_role_may_publish_tracker_frames(secure_cell, certs, caplog):
    cell, port = secure_cell
    consumer = cell.tracker.client.consumer
    seen: list[InputFrame] = []
    consumer.frame_listeners.append(lambda frame, m: seen.append(frame))
    intruder = client_session(certs, port, "intruder")
    reader = client_session(certs, port, "plant-reader")
    tracker = client_session(certs, port, "tracker")
    try:
        await asyncio.sleep(0.5)  # routes set up
        malformed_before = consumer.malformed
        for job in range(3):
            intruder.put(PDO_IN, forged_completed_frame(job + 1))
            reader.put(PDO_IN, forged_completed_frame(job + 1))
            intruder.put(PDO_IN, b"short")
        await asyncio.sleep(1.0)
        assert not [f for f in seen if f.distance == FORGED_DISTANCE_M], "a forged frame reached the gateway"
        assert consumer.malformed == malformed_before
        frames_before = len(seen)
        assert await wait_until(lambda: len(seen) > frames_before + 5)  # the real tracker's frames still flow
        # control: the same bytes from a session with the tracker's certificate do arrive
        tracker.put(PDO_IN, b"short")
        assert await wait_until(lambda: consumer.malformed == malformed_before + 1)
    finally:
        for s in (intruder, reader, tracker):
            s.close()
    assert "Traceback" not in caplog.text


async def test_only_the_gateway_role_may_command_the_tracker(secure_cell, certs):
    cell, port = secure_cell
    sim = cell.devices.tracker
    shutdown = OutputFrame(version=1, command_id=4, control=1, job_id=1).encode()
    intruder = client_session(certs, port, "intruder")
    tracker_role = client_session(certs, port, "tracker")
    second_gateway = client_session(certs, port, "gateway")
    try:
        await asyncio.sleep(0.5)
        malformed = sim.malformed_requests  # (the gateway's master writes its request image every cycle)
        for s in (intruder, tracker_role):
            s.put(PDO_OUT, shutdown)
            s.put(PDO_OUT, b"xyz")
        await asyncio.sleep(1.0)
        assert not sim.shut_down and cell.tracker.online
        assert sim.malformed_requests == malformed
        assert [entry for entry in sim.command_log if entry[2] == "SHUTDOWN"] == []
        second_gateway.put(PDO_OUT, b"xyz")  # control: the gateway's certificate may write requests
        assert await wait_until(lambda: sim.malformed_requests == malformed + 1)
        assert not sim.shut_down
    finally:
        for s in (intruder, tracker_role, second_gateway):
            s.close()


async def test_plant_readers_read_results_but_not_tracker_frames(secure_cell, certs):
    cell, port = secure_cell
    bus = PlantBus(cell.devices.sessions.gateway_session(), "plant", "cell1")
    bus.set_state(state="idle")
    reader = client_session(certs, port, "plant-reader")
    intruder = client_session(certs, port, "intruder")
    got: dict[str, list[bytes]] = {"runs": [], "frames": [], "intruder_runs": []}
    try:
        subs = [
            reader.declare_subscriber("plant/cell/cell1/runs/**", lambda s: got["runs"].append(s.payload.to_bytes())),
            reader.declare_subscriber(PDO_IN, lambda s: got["frames"].append(s.payload.to_bytes())),
            reader.declare_subscriber("cell/**", lambda s: got["frames"].append(s.payload.to_bytes())),
            intruder.declare_subscriber("plant/cell/cell1/runs/**",
                                        lambda s: got["intruder_runs"].append(s.payload.to_bytes())),
        ]
        await asyncio.sleep(0.5)
        frames_before = cell.tracker.client.frames
        bus.publish_run(41, {"result": "pass"})
        assert await wait_until(lambda: len(got["runs"]) == 1)
        assert json.loads(got["runs"][0]) == {"run_id": 41, "result": "pass"}
        answers: dict[str, list[str]] = {"reader": [], "intruder": []}
        for name, session in (("reader", reader), ("intruder", intruder)):
            session.get("plant/cell/cell1/status", lambda r, name=name: answers[name].append(r.ok.payload.to_string())
                        if r.ok is not None else None, timeout=1.0)
        assert await wait_until(lambda: len(answers["reader"]) == 1)
        await asyncio.sleep(1.0)  # the intruder's query times out
        assert [json.loads(r)["state"] for r in answers["reader"]] == ["idle"] and answers["intruder"] == []
        assert cell.tracker.client.frames > frames_before + 10  # the tracker streamed all along
        assert got["frames"] == [] and got["intruder_runs"] == []
        for s in subs:
            s.undeclare()
    finally:
        bus.close()
        reader.close()
        intruder.close()


def test_the_acl_names_every_key_of_the_cell():
    from gateway.zenoh_security import access_control

    config = parse_config("""
[tracker]
kind = "simulated"
key_prefix = "line4"
tracker_id = "at960-2"
[robot]
kind = "simulated"
[plant]
prefix = "factory"
cell_id = "c7"
[zenoh.acl]
plant_readers = ["mes", "quality-db"]
""")
    acl = access_control(config)
    assert acl["default_permission"] == "deny" and acl["enabled"] is True
    by_subject = {s["id"]: s["cert_common_names"] for s in acl["subjects"]}
    assert by_subject == {"tracker": ["tracker"], "gateway": ["gateway"], "plant_readers": ["mes", "quality-db"]}
    rules = {r["id"]: r for r in acl["rules"]}
    policy = {p["subjects"][0]: set(p["rules"]) for p in acl["policies"]}

    def allowed(role: str, flow: str, message: str) -> set[str]:
        return {k for rid in policy[role] for k in rules[rid]["key_exprs"]
                if flow in rules[rid]["flows"] and message in rules[rid]["messages"]}

    assert allowed("tracker", "ingress", "put") == {"line4/tracker/at960-2/pdo/in"}
    assert allowed("gateway", "ingress", "put") == {"line4/tracker/at960-2/pdo/out", "factory/cell/c7/runs/**"}
    assert allowed("plant_readers", "ingress", "put") == set()
    assert allowed("plant_readers", "egress", "put") == {"factory/cell/c7/runs/**"}
    assert allowed("plant_readers", "ingress", "query") == {"factory/cell/c7/runs/**", "factory/cell/c7/status",
                                                            "factory/cell/c7/runs/latest"}
    assert allowed("gateway", "egress", "put") == {"line4/tracker/at960-2/pdo/in"}
    assert allowed("tracker", "egress", "put") == {"line4/tracker/at960-2/pdo/out"}


def test_cli_prints_the_acl_and_a_router_config(capsys, certs, tmp_path):
    from gateway.cli.main import main

    config = tmp_path / "cell.toml"
    config.write_text(secure_config_text(certs, 27999, 25999, tmp_path / "s.sqlite3"))
    assert main(["zenoh", "acl", "--config", str(config)]) == 0
    acl = json.loads(capsys.readouterr().out)["access_control"]
    assert {s["id"] for s in acl["subjects"]} == {"tracker", "gateway", "plant_readers"}
    assert main(["zenoh", "router-config", "--config", str(config), "--listen", "tls/0.0.0.0:7447"]) == 0
    router = json.loads(capsys.readouterr().out)
    assert router["listen"]["endpoints"] == ["tls/0.0.0.0:7447"]
    tls = router["transport"]["link"]["tls"]
    assert tls["enable_mtls"] is True and tls["listen_certificate"].endswith("router.pem")
    assert router["transport"]["link"]["rx"]["max_message_size"] == 1 << 20
    assert router["access_control"] == acl
    zenoh.Config.from_json5(json.dumps(router))  # Zenoh itself accepts it


def test_cli_writes_certificates_that_verify(tmp_path, capsys):
    from cryptography import x509

    from gateway.cli.main import main

    assert main(["zenoh", "certs", "--out", str(tmp_path), "--name", "gateway", "--name", "mes"]) == 0
    written = json.loads(capsys.readouterr().out)["written"]
    assert sorted(Path(p).name for p in written) == ["ca.key", "ca.pem", "gateway.key", "gateway.pem", "mes.key",
                                                     "mes.pem"]
    ca = x509.load_pem_x509_certificate((tmp_path / "ca.pem").read_bytes())
    mes = x509.load_pem_x509_certificate((tmp_path / "mes.pem").read_bytes())
    mes.verify_directly_issued_by(ca)
    assert mes.subject.rfc4514_string() == "CN=mes"
    assert (tmp_path / "mes.key").stat().st_mode & 0o077 == 0
    assert main(["zenoh", "certs", "--out", str(tmp_path), "--name", "../evil"]) == 2


@pytest.mark.parametrize(("text", "message"), [
    ("[tracker]\nkind = 'none'\nendpoint = 'tls/127.0.0.1:7447'", "is TLS but there is no [zenoh.tls]"),
    ("[zenoh.tls]\nroot_ca_certificate = 'a'\ncertificate = 'b'\nprivate_key = 'c'", "is not TLS"),
    ("[zenoh.tls]\nroot_ca_certificate = 'a'", "[zenoh.tls] certificate is required"),
    ("[zenoh.tls]\nroot_ca_certificate = 'a'\ncertificate = 'b'\nprivate_key = 'c'\nrouter_certificate = 'd'",
     "go together"),
    ("[zenoh.tls]\nroot_ca_certificate = 'a'\ncertificate = 'b'\nprivate_key = 'c'\ntracker_private_key = 'd'",
     "tracker_certificate and tracker_private_key go together"),
    ("[zenoh.tls]\nroot_ca = 'a'", "unknown key 'zenoh.tls.root_ca'; did you mean 'root_ca_certificate'?"),
    ("[zenoh.acl]\ngateway = 'gw'", "[zenoh.acl] gateway must be an array"),
    ("[zenoh.acl]\nplant = ['x']", "unknown key 'zenoh.acl.plant'"),
    ("[zenoh.limits]\ntracker_frame_bytes = 0", "[zenoh.limits] tracker_frame_bytes must be in 1.."),
    ("[zenoh]\ntsl = 1", "unknown key 'zenoh.tsl'; did you mean 'tls'?"),
])
def test_bad_zenoh_settings_say_what_to_fix(text, message):
    import re

    from runtime.errors import ConfigError

    with pytest.raises(ConfigError, match=re.escape(message)):
        parse_config(text if text.startswith("[tracker]") else "[tracker]\nkind = 'none'\n" + text, "cell.toml")


def test_the_default_cell_needs_no_certificates():
    from gateway.zenoh_security import gateway_endpoints, router_endpoints

    config = parse_config("[tracker]\nkind = 'simulated'\n")
    assert config.zenoh.tls is None
    for endpoints in (router_endpoints(config), gateway_endpoints(config)):
        assert "transport/link/tls" not in endpoints.extra and "access_control" not in endpoints.extra
        assert endpoints.extra["transport/link/rx/max_message_size"] == str(1 << 20)



async def test_the_documented_secure_example_runs_the_whole_simulated_cell(certs, tmp_path):
    """docs/examples/secure_cell.toml (certificates from `gateway zenoh certs`): the gateway reaches
    the simulated tracker through the ACL (the robot over EthernetKRL) and answers a plant reader."""
    example = (Path(__file__).parents[3] / "docs" / "examples" / "secure_cell.toml").read_text()
    zenoh_port, plc_port, io_port = free_tcp_port(), free_tcp_port(), free_tcp_port()
    text = (example.replace("../../var/zenoh-certs/", f"{certs / 'cell'}/")
            .replace("tls/127.0.0.1:7447", f"tls/127.0.0.1:{zenoh_port}")
            .replace("port = 5020", f"port = {plc_port}").replace("port = 5021", f"port = {io_port}")
            .replace("port = 54600", f"port = {free_tcp_port()}")
            .replace('path = "gateway.sqlite3"', f'path = "{tmp_path / "store.sqlite3"}"')
            .replace('mode = "virtual"', 'mode = "wall"'))
    config = parse_config(text, "secure_cell.toml")
    assert config.zenoh.tls is not None and config.tracker.endpoint.startswith("tls/")
    cell = build_cell(config, Clock())
    async with cell:
        assert await wait_until(lambda: cell.tracker.online and cell.robot.side.supervisor.ready)
        await cell.robot.side.link.wait_stream_ready(5.0)  # the KR C4 connected over EthernetKRL
        measured = await cell.tracker.stationary("fast")
        assert measured.valid
        reader = client_session(certs, zenoh_port, "plant-reader")
        try:
            answers: list[str] = []
            reader.get("plant/cell/cell1/status", lambda r: answers.append(r.ok.payload.to_string())
                       if r.ok is not None else None, timeout=2.0)
            assert await wait_until(lambda: len(answers) == 1)
            assert json.loads(answers[0])["state"] == "idle"
        finally:
            reader.close()


def test_a_missing_certificate_file_is_named(certs, tmp_path):
    from gateway.zenoh_security import gateway_endpoints
    from runtime.errors import ConfigError

    text = secure_config_text(certs, 27998, 25998, tmp_path / "s.sqlite3").replace("gateway.key", "missing.key")
    with pytest.raises(ConfigError, match=r"connect_private_key '.*missing.key' is not a file"):
        gateway_endpoints(parse_config(text))


async def test_gateway_zenoh_router_serves_the_acl_to_outside_sessions(certs, tmp_path):
    """`gateway zenoh router` (the plant's router where there is no zenohd): tracker -> gateway frames
    pass, an intruder's do not."""
    import signal
    import sys

    port = free_tcp_port()
    config = tmp_path / "cell.toml"
    config.write_text(secure_config_text(certs, port, free_tcp_port(), tmp_path / "s.sqlite3"))
    proc = await asyncio.create_subprocess_exec(sys.executable, "-m", "gateway", "zenoh", "router", "--config",
                                                str(config), stdout=asyncio.subprocess.PIPE,
                                                stderr=asyncio.subprocess.PIPE)
    try:
        started = json.loads(await asyncio.wait_for(proc.stdout.readline(), 30))
        assert started["listen"] == [f"tls/127.0.0.1:{port}"] and started["security"] == "mutual TLS, access control on"
        gateway, tracker, intruder = (client_session(certs, port, n) for n in ("gateway", "tracker", "intruder"))
        got: list[bytes] = []
        sub = gateway.declare_subscriber(PDO_IN, lambda s: got.append(s.payload.to_bytes()))
        await asyncio.sleep(0.5)
        intruder.put(PDO_IN, b"forged")
        tracker.put(PDO_IN, b"genuine")
        assert await wait_until(lambda: got == [b"genuine"])
        await asyncio.sleep(0.3)
        assert got == [b"genuine"]
        sub.undeclare()
        for s in (gateway, tracker, intruder):
            s.close()
        proc.send_signal(signal.SIGINT)
        assert await asyncio.wait_for(proc.wait(), 20) == 0
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
