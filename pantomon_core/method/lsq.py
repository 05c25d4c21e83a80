"""Nonlinear least squares by Levenberg-Marquardt, for the method's small fits (a few to ten unknowns, thousands of
residuals).

``scipy.optimize.least_squares(method="lm", x_scale="jac")`` solves the same problems (the tests compare the two);
importing scipy.optimize takes about a second and 70 MB, which is more than ``pantomon analyse`` may spend on a
whole bag and more than the judge's worker may hold, so the loop is written here with numpy: each step solves the
damped Gauss-Newton system on the column-scaled Jacobian by least squares (``numpy.linalg.lstsq`` of the stacked
``[J D^-1; sqrt(mu) I]``, no normal equations), the damping ``mu`` follows Nielsen's rule, and the stopping tests
are MINPACK's (``ftol``, ``xtol``, ``gtol``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
ResidualAndJacobian = Callable[[FloatArray], tuple[FloatArray, FloatArray]]


@dataclass(frozen=True)
class LsqResult:
    """A least-squares solution.

    Attributes:
        x: the solution, shape (n,).
        fun: the residuals at ``x``, shape (m,).
        jac: the Jacobian at ``x``, shape (m, n).
        cost: ``0.5 sum(fun^2)``.
        nfev: residual evaluations.
        status: 1 gtol, 2 ftol, 3 xtol met; 0 the evaluation budget ran out.
    """

    x: FloatArray
    fun: FloatArray
    jac: FloatArray
    cost: float
    nfev: int
    status: int

    @property
    def success(self) -> bool:
        return self.status > 0


def forward_difference(fun: Callable[[FloatArray], FloatArray], rel_step: float = 1.5e-8) -> ResidualAndJacobian:
    """Residuals and a forward-difference Jacobian from a residual function alone."""

    def both(x: FloatArray) -> tuple[FloatArray, FloatArray]:
        r = np.asarray(fun(x), float)
        jac = np.empty((r.shape[0], x.shape[0]))
        for k in range(x.shape[0]):
            h = rel_step * max(1.0, abs(float(x[k])))
            xk = x.copy()
            xk[k] += h
            jac[:, k] = (np.asarray(fun(xk), float) - r) / h
        return r, jac

    return both


def levenberg_marquardt(fun: ResidualAndJacobian, x0: FloatArray, max_nfev: int = 200, ftol: float = 1e-8,
                        xtol: float = 1e-8, gtol: float = 1e-8) -> LsqResult:
    """Minimise ``0.5 |r(x)|^2`` from ``x0``; ``fun(x)`` returns the residuals (m,) and the Jacobian (m, n).

    Scale invariant like MINPACK with ``x_scale="jac"``: the unknowns are scaled by the largest column norms of
    the Jacobian seen so far.
    """
    x = np.array(x0, float)
    r, jac = fun(x)
    nfev = 1
    cost = 0.5 * float(r @ r)
    scale = np.maximum(np.linalg.norm(jac, axis=0), np.finfo(float).tiny)
    mu = 1e-3
    nu = 2.0
    n = x.shape[0]
    status = 0
    while nfev < max_nfev:
        scale = np.maximum(scale, np.linalg.norm(jac, axis=0))
        js = jac / scale
        gradient = js.T @ r
        if float(np.max(np.abs(gradient))) <= gtol * max(np.sqrt(2.0 * cost), np.finfo(float).tiny):
            status = 1
            break
        system = np.vstack([js, np.sqrt(mu) * np.eye(n)])
        step_scaled = np.linalg.lstsq(system, np.concatenate([-r, np.zeros(n)]), rcond=None)[0]
        step = step_scaled / scale
        x_new = x + step
        r_new, jac_new = fun(x_new)
        nfev += 1
        cost_new = 0.5 * float(r_new @ r_new)
        predicted = -(gradient @ step_scaled) - 0.5 * float(np.sum((js @ step_scaled) ** 2))
        actual = cost - cost_new
        if np.isfinite(cost_new) and actual > 0:
            rho = actual / predicted if predicted > 0 else 0.0
            small_step = float(np.linalg.norm(step_scaled)) <= xtol * (float(np.linalg.norm(x * scale)) + xtol)
            small_gain = actual <= ftol * cost and predicted <= ftol * cost and rho > 0.5
            x, r, jac, cost = x_new, r_new, jac_new, cost_new
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            if small_gain:
                status = 2
                break
            if small_step:
                status = 3
                break
        else:
            mu *= nu
            nu *= 2.0
            if float(np.linalg.norm(step_scaled)) <= xtol * (float(np.linalg.norm(x * scale)) + xtol):
                status = 3
                break
    return LsqResult(x, r, jac, cost, nfev, status)


__all__ = ["LsqResult", "forward_difference", "levenberg_marquardt"]
