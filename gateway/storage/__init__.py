"""Durable storage of runs, points, features, results, calibrations and events (SQLite, WAL)."""

from gateway.storage.store import RunRecord, Store

__all__ = ["RunRecord", "Store"]
