"""A small Levenberg-Marquardt loop on a manifold (local parameters, retraction after each step).

The fits evaluate residuals and an analytic Jacobian in local coordinates around the current
estimate, so the normal equations stay small (p x p, p <= 7) and memory grows linearly with the
point count. The optimum is where J^T r = 0; its accuracy depends on evaluating J^T r well, not
on the conditioning of the step, so the normal equations are adequate here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from gateway.metrology.errors import FitDidNotConvergeError

State = TypeVar("State")
Evaluate = Callable[[State], tuple[NDArray[np.float64], NDArray[np.float64]]]
Retract = Callable[[State, NDArray[np.float64]], State]

#: Iteration cap of the fits' Levenberg-Marquardt loop.
MAX_ITERATIONS = 200
#: A step whose largest component (mm or rad, scaled by the feature size) is below this ends the loop.
STEP_TOLERANCE = 1e-11
#: A last step above this after MAX_ITERATIONS means the fit did not converge, mm.
NOT_CONVERGED_STEP = 1e-6


def levenberg_marquardt(
    evaluate: Evaluate,
    retract: Retract,
    state: State,
    scale: NDArray[np.float64],
    feature: str,
) -> tuple[State, NDArray[np.float64], NDArray[np.float64], int]:
    """Minimize |r|^2 from `state`; return (state, residuals, Jacobian, iterations).

    `scale` converts each local parameter into a length comparable to the feature size, so the
    stopping test treats angles and lengths alike.
    """
    r, J = evaluate(state)
    cost = float(r @ r)
    damping = 0.0
    step = np.inf
    for iteration in range(1, MAX_ITERATIONS + 1):
        g = J.T @ r
        H = J.T @ J
        diag = np.diag(H).copy()
        diag[diag == 0.0] = 1.0
        while True:
            try:
                delta = -np.linalg.solve(H + damping * np.diag(diag), g)
            except np.linalg.LinAlgError:
                damping = max(1e-6, damping * 10.0)
                if damping > 1e12:
                    raise FitDidNotConvergeError(
                        f"{feature}: singular normal equations; the points do not determine it"
                    ) from None
                continue
            candidate = retract(state, delta)
            r_new, J_new = evaluate(candidate)
            cost_new = float(r_new @ r_new)
            step = float(np.max(np.abs(delta * scale)))
            if cost_new <= cost * (1.0 + 1e-15) or step < STEP_TOLERANCE:
                break
            damping = max(1e-6, damping * 10.0)
            if damping > 1e12:
                return state, r, J, iteration
        state, r, J, cost = candidate, r_new, J_new, cost_new
        damping = damping / 10.0 if damping > 1e-6 else 0.0
        if step < STEP_TOLERANCE:
            return state, r, J, iteration
    if step > NOT_CONVERGED_STEP:
        raise FitDidNotConvergeError(
            f"{feature}: no convergence after {MAX_ITERATIONS} iterations (last step {step:.2g}); "
            "the points probably do not show this feature"
        )
    return state, r, J, MAX_ITERATIONS  # converged to well below any tolerance, just not to 1e-11
