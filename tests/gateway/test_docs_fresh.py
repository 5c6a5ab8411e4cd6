"""Generated docs in docs/ must equal what the code generates now."""

from __future__ import annotations

from pathlib import Path

from gateway.docs_gen import GENERATED_DOCS, discover_state_tables, stale

ROOT = Path(__file__).resolve().parents[2]


def test_generated_docs_are_fresh() -> None:
    assert stale(ROOT) == [], "run `gateway docs generate` and commit docs/"


def test_every_generated_doc_is_listed() -> None:
    assert "docs/state-machines.md" in GENERATED_DOCS


def test_state_tables_render_every_transition() -> None:
    for table in discover_state_tables():
        diagram = table.mermaid()
        for t in table.transitions:
            assert f": {t.trigger}" in diagram
