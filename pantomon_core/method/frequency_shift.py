"""The frequency-shift method, the baseline the phase-plot method is claimed to beat: the two modes' damped
frequencies and damping ratios identified from a free response, against the healthy model's."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pantomon_core.errors import AnalysisError
from pantomon_core.method.identification import FitData, fit_data
from pantomon_core.method.lsq import forward_difference, levenberg_marquardt
from pantomon_core.method.reconstruction import Reconstruction
from pantomon_core.model.lumped import modal_analysis
from pantomon_core.model.params import PantographParams

FloatArray = npt.NDArray[np.float64]

@dataclass(frozen=True)
class ModeShift:
    """An identified mode against the healthy model's."""

    damped_frequency_hz: float
    damping_ratio: float
    reference_damped_frequency_hz: float
    reference_damping_ratio: float

    @property
    def shift_percent(self) -> float:
        return 100.0 * (self.damped_frequency_hz - self.reference_damped_frequency_hz) / \
            self.reference_damped_frequency_hz

    def as_dict(self) -> dict[str, float]:
        return {"damped_frequency_hz": self.damped_frequency_hz, "damping_ratio": self.damping_ratio,
                "reference_damped_frequency_hz": self.reference_damped_frequency_hz,
                "reference_damping_ratio": self.reference_damping_ratio, "shift_percent": self.shift_percent}


def identify_modes(rec: Reconstruction, guess: PantographParams, data: FitData | None = None
                   ) -> list[tuple[float, float]]:
    """Damped frequency (Hz) and damping ratio of the two modes, fitted to both DOFs' accelerations.

    Variable projection: for trial poles the modal amplitudes of each DOF are linear (weighted least squares); the
    poles are found by Levenberg-Marquardt (:mod:`pantomon_core.method.lsq`) from the reference model's as first
    guess. The samples are the identification's (:func:`pantomon_core.method.identification.fit_data`).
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

    columns: dict[tuple[float, float], FloatArray] = {}

    def mode_columns(decay: float, frequency: float) -> FloatArray:
        """A mode's two weighted columns, kept for the next evaluations: a forward difference moves one mode at
        a time, so the other's columns are those of the point it differentiates about."""
        key = (decay, frequency)
        cols = columns.get(key)
        if cols is None:
            env = np.exp(-decay * tt)
            cols = np.column_stack([env * np.cos(frequency * tt), env * np.sin(frequency * tt)]) * w
            if len(columns) >= 8:
                columns.clear()
            columns[key] = cols
        return cols

    def basis(p: FloatArray) -> FloatArray:
        """The modes' weighted columns (envelope times cosine and sine), (n, len(p))."""
        return np.hstack([mode_columns(float(p[k]), float(p[k + 1])) for k in range(0, p.shape[0], 2)])

    def residual(p: FloatArray) -> FloatArray:
        b = basis(p)
        coef, *_ = np.linalg.lstsq(b, y, rcond=None)
        return np.asarray((b @ coef - y).ravel())

    scale = float(np.max(np.abs(y))) or 1.0
    fit = levenberg_marquardt(forward_difference(lambda p: residual(p) / scale), p0)
    out = []
    for k in range(0, fit.x.shape[0], 2):
        sigma, wd = float(fit.x[k]), abs(float(fit.x[k + 1]))
        out.append((wd / (2 * np.pi), sigma / float(np.hypot(sigma, wd))))
    out.sort()
    return out


def mode_shifts(identified: list[tuple[float, float]], params: PantographParams) -> list[ModeShift]:
    """Identified modes (damped frequency, Hz; damping ratio) against the healthy model's."""
    return [ModeShift(fd, zeta, m.damped_frequency_hz, m.damping_ratio)
            for (fd, zeta), m in zip(identified, modal_analysis(params).modes, strict=False)]


def try_identify_modes(rec: Reconstruction, guess: PantographParams, data: FitData | None = None
                       ) -> list[tuple[float, float]] | None:
    """:func:`identify_modes`, or None when the fit fails."""
    try:
        return identify_modes(rec, guess, data)
    except (AnalysisError, np.linalg.LinAlgError, ValueError):
        return None


def frequency_shift(rec: Reconstruction, params: PantographParams) -> list[ModeShift]:
    """Both modes identified from the response against the healthy model's (empty when the fit fails)."""
    identified = try_identify_modes(rec, params)
    return [] if identified is None else mode_shifts(identified, params)
