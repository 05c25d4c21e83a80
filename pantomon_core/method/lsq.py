"""Nonlinear least squares by Levenberg-Marquardt, for the method's small fits.

The fits have a few to ten unknowns and thousands of residuals. ``scipy.optimize.least_squares(method="lm",
x_scale="jac")`` solves the same problems (the tests compare the two); importing scipy.optimize takes about a
second and 70 MB, which is more than ``pantomon analyse`` may spend on a whole bag and more than the judge's
worker may hold, so the loop is written here with numpy: each step solves the
damped Gauss-Newton system on the column-scaled Jacobian ``J D^-1`` (its normal equations while they are well
conditioned, else ``numpy.linalg.lstsq`` of the stacked ``[J D^-1; sqrt(mu) I]``: :func:`_damped_step`), the
damping ``mu`` follows Nielsen's rule, and the stopping tests are MINPACK's (``ftol``, ``xtol``, ``gtol``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pantomon_core.typing import FloatArray

ResidualAndJacobian = Callable[[FloatArray], tuple[FloatArray, FloatArray]]


@dataclass(frozen=True)
class LsqResult:
    """A least-squares solution.

    Parameters
    ----------
    x : ndarray of float, shape (n,)
        The solution, in the unknowns' units.
    fun : ndarray of float, shape (m,)
        The residuals at ``x``.
    jac : ndarray of float, shape (m, n)
        The Jacobian at ``x``.
    cost : float
        ``0.5 sum(fun^2)``.
    nfev : int
        Residual evaluations.
    status : int
        1 gtol, 2 ftol, 3 xtol met; 0 the evaluation budget ran out.
    """

    x: FloatArray
    fun: FloatArray
    jac: FloatArray
    cost: float
    nfev: int
    status: int

    @property
    def success(self) -> bool:
        """Whether a stopping test was met (else the evaluation budget ran out)."""
        return self.status > 0


def forward_difference(fun: Callable[[FloatArray], FloatArray], rel_step: float = 1.5e-8) -> ResidualAndJacobian:
    """Residuals and a forward-difference Jacobian from a residual function alone.

    Parameters
    ----------
    fun : callable
        ``fun(x)``: the residuals, shape (m,), at the unknowns ``x``, shape (n,).
    rel_step : float
        The difference step relative to each unknown (at least 1 times it).

    Returns
    -------
    callable
        ``both(x)``: the residuals, shape (m,), and the Jacobian, shape (m, n), as :func:`levenberg_marquardt`
        takes them.
    """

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


NORMAL_EQUATIONS_RCOND = 1e-10
"""The damped normal matrix ``J' J + mu I`` (column-scaled) is solved directly when its smallest eigenvalue is at
least this much of its largest (the Jacobian's condition number ``kappa`` at most 1e5), else the stacked
least-squares problem. A fit to noisy data has residuals as large as the noise, and then the least-squares step
itself moves by ``kappa^2 eps`` with the rounding of the data, QR or not: the normal equations lose nothing more
(the method's fits have ``kappa`` below about 1e3, so the steps agree with a QR solution's to 1e-10)."""


def _damped_step(js: FloatArray, r: FloatArray, gradient: FloatArray, gram: FloatArray, mu: float) -> FloatArray:
    """The step ``s`` minimising ``|js s + r|^2 + mu |s|^2``, with ``gradient = js' r`` and ``gram = js' js``.

    From the normal equations (a product of the Jacobian's size once per Jacobian instead of a factorisation of it
    per step), or by least squares on ``[js; sqrt(mu) I]`` when they are ill-conditioned
    (:data:`NORMAL_EQUATIONS_RCOND`).
    """
    n = gram.shape[0]
    normal = gram + mu * np.eye(n)
    if np.all(np.isfinite(normal)):
        eig = np.linalg.eigvalsh(normal)
        if eig[0] > NORMAL_EQUATIONS_RCOND * eig[-1] > 0:
            return np.asarray(np.linalg.solve(normal, -gradient))
    system = np.vstack([js, np.sqrt(mu) * np.eye(n)])
    return np.asarray(np.linalg.lstsq(system, np.concatenate([-r, np.zeros(n)]), rcond=None)[0])


def levenberg_marquardt(fun: ResidualAndJacobian, x0: FloatArray, max_nfev: int = 200, ftol: float = 1e-8,
                        xtol: float = 1e-8, gtol: float = 1e-8) -> LsqResult:
    """Minimise ``0.5 |r(x)|^2`` from ``x0``.

    Parameters
    ----------
    fun : callable
        ``fun(x)``: the residuals, shape (m,), and the Jacobian, shape (m, n), at ``x``, shape (n,).
    x0 : ndarray of float, shape (n,)
        The first guess.
    max_nfev : int
        The budget of residual evaluations.
    ftol : float
        Stop when a step lowers the cost by at most this fraction of it (and predicted so).
    xtol : float
        Stop when a step is at most this fraction of the scaled unknowns' norm.
    gtol : float
        Stop when the scaled gradient's largest entry is at most this fraction of the residuals' norm.

    Returns
    -------
    LsqResult
        The solution and how the search stopped.

    Notes
    -----
    Scale invariant like MINPACK with ``x_scale="jac"``: the unknowns are scaled by the largest column norms of
    the Jacobian seen so far. Each step solves the damped Gauss-Newton system (:func:`_damped_step`).

    Examples
    --------
    The decay rate and amplitude of ``y = 2 exp(-0.5 t)``, from a first guess of 1 and 1:

    >>> import numpy as np
    >>> t = np.linspace(0.0, 4.0, 50)
    >>> y = 2.0 * np.exp(-0.5 * t)
    >>> def residual(p):
    ...     model = p[1] * np.exp(-p[0] * t)
    ...     return model - y, np.column_stack([-t * model, model / p[1]])
    >>> fit = levenberg_marquardt(residual, np.array([1.0, 1.0]))
    >>> fit.success, np.round(fit.x, 6).tolist()
    (True, [0.5, 2.0])
    """
    x = np.array(x0, float)
    r, jac = fun(x)
    nfev = 1
    cost = 0.5 * float(r @ r)
    scale = np.maximum(np.linalg.norm(jac, axis=0), np.finfo(float).tiny)
    mu = 1e-3
    nu = 2.0
    status = 0
    fresh = True  # whether jac is new since the scaled Jacobian and the gradient were formed
    while nfev < max_nfev:
        if fresh:  # after a rejected step the Jacobian, its scaling and the gradient are those of the last try
            scale = np.maximum(scale, np.linalg.norm(jac, axis=0))
            js = jac / scale
            gradient = js.T @ r
            gram = js.T @ js
            fresh = False
        if float(np.max(np.abs(gradient))) <= gtol * max(np.sqrt(2.0 * cost), np.finfo(float).tiny):
            status = 1
            break
        step_scaled = _damped_step(js, r, gradient, gram, mu)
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
            fresh = True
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
