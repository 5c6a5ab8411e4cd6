"""Self-contained HTML reports of stored runs."""

from gateway.report.html import write_report

__all__ = ["write_report"]
