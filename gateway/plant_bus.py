"""The plant bus: finished runs published on Zenoh, and a queryable with the latest status.

Key expressions (``{prefix}`` and ``{cell}`` from the cell configuration):

- ``{prefix}/cell/{cell}/runs/{run_id}``: one JSON summary per finished run (put, BLOCK, so a
  slow subscriber slows the publisher instead of losing the result);
- ``{prefix}/cell/{cell}/status``: queryable answering ``{"state": ..., "latest_run": {...}}``;
- ``{prefix}/cell/{cell}/runs/latest``: queryable answering the latest finished run's summary.

Plant systems subscribe or query without touching the line PLC.
"""

from __future__ import annotations

import json
import threading
from typing import Any

import zenoh

from gateway.jsonable import to_jsonable


class PlantBus:
    """Publishes run summaries and answers status queries on one Zenoh session."""

    def __init__(self, session: zenoh.Session, prefix: str = "plant", cell_id: str = "cell1") -> None:
        self.session = session
        self.base = f"{prefix}/cell/{cell_id}"
        self._lock = threading.Lock()
        self._state: dict[str, Any] = {"state": "starting"}
        self._latest_run: dict[str, Any] | None = None
        self._queryables = [
            session.declare_queryable(f"{self.base}/status", self._answer_status),
            session.declare_queryable(f"{self.base}/runs/latest", self._answer_latest),
        ]

    def run_key(self, run_id: int) -> str:
        """Key expression of one run's summary."""
        return f"{self.base}/runs/{run_id}"

    def set_state(self, **state: Any) -> None:
        """Update the live status answered by the status queryable (e.g. state='idle')."""
        with self._lock:
            self._state.update(to_jsonable(state))

    def publish_run(self, run_id: int, summary: dict[str, Any]) -> None:
        """Publish a finished run's summary and remember it as the latest."""
        doc = to_jsonable({"run_id": run_id, **summary})
        with self._lock:
            self._latest_run = doc
        self.session.put(self.run_key(run_id), json.dumps(doc), congestion_control=zenoh.CongestionControl.BLOCK)

    def _answer_status(self, query: zenoh.Query) -> None:
        with self._lock:
            doc = {**self._state, "latest_run": self._latest_run}
        query.reply(query.key_expr, json.dumps(doc))

    def _answer_latest(self, query: zenoh.Query) -> None:
        with self._lock:
            doc = self._latest_run
        query.reply(query.key_expr, json.dumps(doc))

    def close(self) -> None:
        """Undeclare the queryables (the session belongs to the caller)."""
        for q in self._queryables:
            q.undeclare()
        self._queryables.clear()


def query_json(session: zenoh.Session, key: str, timeout_s: float = 2.0) -> Any:
    """Ask a queryable and decode its first JSON reply (None when nobody answers)."""
    for reply in session.get(key, timeout=timeout_s):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_string())
    return None
