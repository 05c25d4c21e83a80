"""The frequency-shift method, the baseline the phase-plot method is claimed to beat.

The two modes' damped frequencies and damping ratios identified from a free response, against the healthy model's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pantomon_core.errors import AnalysisError
from pantomon_core.method.identification import FitData, fit_data
from pantomon_core.method.lsq import levenberg_marquardt
from pantomon_core.method.reconstruction import Reconstruction
from pantomon_core.model.lumped import modal_analysis
from pantomon_core.model.params import PantographParams
from pantomon_core.typing import FloatArray


@dataclass(frozen=True)
class ModeShift:
    """An identified mode against the healthy model's.

    Parameters
    ----------
    damped_frequency_hz : float
        The identified damped frequency, Hz.
    damping_ratio : float
        The identified damping ratio.
    reference_damped_frequency_hz : float
        The healthy model's, Hz.
    reference_damping_ratio : float
        The healthy model's.
    """

    damped_frequency_hz: float
    damping_ratio: float
    reference_damped_frequency_hz: float
    reference_damping_ratio: float

    @property
    def shift_percent(self) -> float:
        """The damped frequency's shift from the healthy model's, % of it."""
        return 100.0 * (self.damped_frequency_hz - self.reference_damped_frequency_hz) / \
            self.reference_damped_frequency_hz

    def as_dict(self) -> dict[str, float]:
        """The mode as the JSON results carry it.

        Returns
        -------
        dict of str to float
            The fields and ``shift_percent``.
        """
        return {"damped_frequency_hz": self.damped_frequency_hz, "damping_ratio": self.damping_ratio,
                "reference_damped_frequency_hz": self.reference_damped_frequency_hz,
                "reference_damping_ratio": self.reference_damping_ratio, "shift_percent": self.shift_percent}


def _projected_residual(p: FloatArray, t_s: FloatArray, w: FloatArray, y: FloatArray, scale: float
                        ) -> tuple[FloatArray, FloatArray]:
    """The variable-projection residual of the modes ``p`` and its Jacobian, both over ``scale``.

    ``p`` = (decay 1/s, angular frequency rad/s) per mode; ``r = B c - y`` with ``B`` the modes' weighted columns
    (envelope times cosine and sine, ``w`` the samples' weights, (n, 1)), ``c`` the amplitudes that fit ``y`` (n, 2)
    best (least squares; the singular values below numpy's ``lstsq`` cut-off left out), flattened sample by sample.
    The Jacobian is Kaufman's, ``P dB/dp c`` with ``P`` the projection off the columns' span: it leaves out a term
    orthogonal to the residual, so the gradient ``J' r``, and with it where the fit stops, is exact, and one
    evaluation replaces a forward difference's one per unknown.
    """
    columns = []
    for k in range(0, p.shape[0], 2):
        env = np.exp(-float(p[k]) * t_s)
        phase = float(p[k + 1]) * t_s
        columns += [env * np.cos(phase), env * np.sin(phase)]
    b = np.column_stack(columns) * w  # (n, 2 modes)
    u, s, vt = np.linalg.svd(b, full_matrices=False)
    kept = s > np.finfo(float).eps * max(b.shape) * s[0]
    u = u[:, kept]
    coef = vt[kept].T @ ((u.T @ y) / s[kept, None])  # (columns, 2)
    r = b @ coef - y
    # d(B c) / d(decay) = -t (b_cos c_cos + b_sin c_sin), d(B c) / d(frequency) = t (b_cos c_sin - b_sin c_cos):
    # the columns times a (columns, DOF, unknown) matrix, then times -t or t
    mix = np.zeros((b.shape[1], y.shape[1], p.shape[0]))
    for k in range(0, p.shape[0], 2):
        mix[k, :, k], mix[k + 1, :, k] = -coef[k], -coef[k + 1]
        mix[k, :, k + 1], mix[k + 1, :, k + 1] = coef[k + 1], -coef[k]
    moved = (b @ mix.reshape(b.shape[1], -1)) * t_s[:, None]  # (n, DOF x unknown)
    off = moved - u @ (u.T @ moved)
    jac = off.reshape(-1, p.shape[0])  # rows sample by sample, each DOF's in turn, as the residual
    return np.asarray(r.ravel() / scale), np.asarray(jac / scale)


def identify_modes(rec: Reconstruction, guess: PantographParams, data: FitData | None = None
                   ) -> list[tuple[float, float]]:
    """Damped frequency and damping ratio of the two modes, fitted to both DOFs' accelerations.

    Parameters
    ----------
    rec : Reconstruction
        The test's reconstruction.
    guess : PantographParams
        The model whose modes are the fit's first guess (the reference model).
    data : FitData, optional
        The samples to fit; default: the identification's
        (:func:`pantomon_core.method.identification.fit_data` of ``rec``).

    Returns
    -------
    list of tuple of (float, float)
        Each mode's damped frequency (Hz) and damping ratio, by increasing frequency.

    Raises
    ------
    AnalysisError
        Fewer than 20 samples to fit.

    Notes
    -----
    Variable projection: for trial poles the modal amplitudes of each DOF are linear (weighted least squares); the
    poles are found by Levenberg-Marquardt (:mod:`pantomon_core.method.lsq`, with the Jacobian of
    :func:`_projected_residual`) from the reference model's as first guess.
    """
    if data is None:  # low-passed and decimated; raw next to the release, where the low-pass would reach back
        data = fit_data(rec)
    tt = data.t_s
    w = (data.weight[:, 0] / np.max(data.weight[:, 0]))[:, None]  # the raw samples next to the release weigh less
    y = data.accel_mps2 * w
    if tt.shape[0] < 20:
        raise AnalysisError("too little response to identify the modes")
    modes0 = modal_analysis(guess).modes
    p0 = np.array([v for m in modes0 for v in (-m.pole.real, m.pole.imag)])
    scale = float(np.max(np.abs(y))) or 1.0
    fit = levenberg_marquardt(lambda p: _projected_residual(p, tt, w, y, scale), p0)
    out = []
    for k in range(0, fit.x.shape[0], 2):
        sigma, wd = float(fit.x[k]), abs(float(fit.x[k + 1]))
        out.append((wd / (2 * np.pi), sigma / float(np.hypot(sigma, wd))))
    out.sort()
    return out


def mode_shifts(identified: list[tuple[float, float]], params: PantographParams) -> list[ModeShift]:
    """Identified modes against the healthy model's.

    Parameters
    ----------
    identified : list of tuple of (float, float)
        Each mode's damped frequency (Hz) and damping ratio, by increasing frequency.
    params : PantographParams
        The healthy model.

    Returns
    -------
    list of ModeShift
        One per mode, by increasing frequency.
    """
    return [ModeShift(fd, zeta, m.damped_frequency_hz, m.damping_ratio)
            for (fd, zeta), m in zip(identified, modal_analysis(params).modes, strict=False)]


def try_identify_modes(rec: Reconstruction, guess: PantographParams, data: FitData | None = None
                       ) -> list[tuple[float, float]] | None:
    """The modes as :func:`identify_modes` fits them, or None when the fit fails.

    Parameters
    ----------
    rec : Reconstruction
        The test's reconstruction.
    guess : PantographParams
        The model whose modes are the fit's first guess.
    data : FitData, optional
        The samples to fit; default: the identification's.

    Returns
    -------
    list of tuple of (float, float) or None
        Each mode's damped frequency (Hz) and damping ratio; None when the fit fails (too few samples, a singular
        system, values out of range).
    """
    try:
        return identify_modes(rec, guess, data)
    except (AnalysisError, np.linalg.LinAlgError, ValueError):
        return None


def frequency_shift(rec: Reconstruction, params: PantographParams) -> list[ModeShift]:
    """Both modes identified from the response against the healthy model's.

    Parameters
    ----------
    rec : Reconstruction
        The test's reconstruction.
    params : PantographParams
        The healthy model (also the fit's first guess).

    Returns
    -------
    list of ModeShift
        One per mode, by increasing frequency; empty when the fit fails.
    """
    identified = try_identify_modes(rec, params)
    return [] if identified is None else mode_shifts(identified, params)
