"""Errors of the metrology engine: bad or degenerate input data."""

from __future__ import annotations

from runtime.errors import InputDataError


class DegenerateGeometryError(InputDataError):
    """The points do not determine the feature (collinear points for a plane, too few points, ...)."""


class FitDidNotConvergeError(InputDataError):
    """An iterative fit stopped without reaching its optimum; the points probably do not show the feature."""
