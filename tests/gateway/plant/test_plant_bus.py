"""Plant bus over real Zenoh sessions on loopback."""

from __future__ import annotations

import json
import threading

from gateway.plant_bus import PlantBus, query_json
from runtime.zenoh_session import ZenohEndpoints, loopback, open_session
from tests.conftest import free_tcp_port


def test_runs_are_published_and_status_is_queryable() -> None:
    port = free_tcp_port()
    # as in a cell: the plant's Zenoh router listens, the gateway and the plant system are clients
    router = open_session(ZenohEndpoints(mode="router", listen=(loopback(port),)))
    gateway_session = open_session(ZenohEndpoints(mode="client", connect=(loopback(port),)))
    plant_session = open_session(ZenohEndpoints(mode="client", connect=(loopback(port),)))
    try:
        bus = PlantBus(gateway_session, prefix="plant", cell_id="c7")
        received: list[tuple[str, dict]] = []
        got = threading.Event()

        def on_sample(sample) -> None:
            received.append((str(sample.key_expr), json.loads(sample.payload.to_string())))
            got.set()

        sub = plant_session.declare_subscriber("plant/cell/c7/runs/*", on_sample)
        first = None
        for _ in range(20):  # the queryable's declaration needs a moment to reach the other session
            first = query_json(plant_session, "plant/cell/c7/status", timeout_s=1.0)
            if first is not None:
                break
        assert first is not None and first["state"] == "starting"
        bus.set_state(state="idle", calibration_version=3)
        for _ in range(50):  # the subscription needs a moment to propagate
            bus.publish_run(41, {"kind": "inspection", "passed": False})
            if got.wait(0.1):
                break
        assert received[0] == ("plant/cell/c7/runs/41", {"run_id": 41, "kind": "inspection", "passed": False})
        status = query_json(plant_session, "plant/cell/c7/status")
        assert status["state"] == "idle" and status["calibration_version"] == 3
        assert status["latest_run"]["run_id"] == 41
        assert query_json(plant_session, "plant/cell/c7/runs/latest")["passed"] is False
        sub.undeclare()
        bus.close()
    finally:
        plant_session.close()
        gateway_session.close()
        router.close()
