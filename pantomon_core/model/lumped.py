"""Matrices of the lumped 2-DOF model and its modal analysis.

State vector ``z = (x_p, x_s, v_p, v_s)`` (m, m, m/s, m/s), from static equilibrium, up positive.
The shaker acts on the frame DOF only: the input matrix maps a vertical force on the frame (N).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pantomon_core.model.params import PantographParams
from pantomon_core.typing import FloatArray

FRAME = 0


def mass_matrix(p: PantographParams) -> FloatArray:
    """M (kg), shape (2, 2)."""
    return np.array([[p.m_p, 0.0], [0.0, p.m_s]])


def damping_matrix(p: PantographParams) -> FloatArray:
    """C (N s/m), shape (2, 2): c_p frame to ground, c_s frame to head."""
    return np.array([[p.c_p + p.c_s, -p.c_s], [-p.c_s, p.c_s]])


def stiffness_matrix(p: PantographParams) -> FloatArray:
    """K (N/m), shape (2, 2), chain form: k_p frame to ground, k_s frame to head."""
    return np.array([[p.k_p + p.k_s, -p.k_s], [-p.k_s, p.k_s]])


def state_matrix(p: PantographParams, extra_frame_stiffness: float = 0.0, extra_frame_damping: float = 0.0
                 ) -> FloatArray:
    """A (1/s and 1/s^2 blocks), shape (4, 4): ``z' = A z + B f``.

    ``extra_frame_stiffness`` (N/m) and ``extra_frame_damping`` (N s/m) add a frame-to-ground coupling,
    used for the shaker holding the frame through its stiff coupling.
    """
    return state_matrix_of(p.m_p, p.m_s, p.k_p + extra_frame_stiffness, p.k_s, p.c_p + extra_frame_damping, p.c_s)


def state_matrix_of(m_p: float, m_s: float, k_p: float, k_s: float, c_p: float, c_s: float) -> FloatArray:
    """:func:`state_matrix` from the six values (kg, N/m, N s/m), without building a parameter set: the inner
    loop of the identification."""
    return np.array([
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [-(k_p + k_s) / m_p, k_s / m_p, -(c_p + c_s) / m_p, c_s / m_p],
        [k_s / m_s, -k_s / m_s, c_s / m_s, -c_s / m_s],
    ])


def state_matrix_log_derivatives(m_p: float, m_s: float, k_p: float, k_s: float, c_p: float, c_s: float
                                 ) -> dict[str, FloatArray]:
    """``q dA/dq`` (the derivative in ``log q``) of :func:`state_matrix_of` for each parameter ``q``, shape
    (4, 4) each: A is linear in the stiffnesses and dampings and in each mass's inverse."""
    a = state_matrix_of(m_p, m_s, k_p, k_s, c_p, c_s)
    d = {name: np.zeros((4, 4)) for name in ("m_p", "m_s", "k_p", "k_s", "c_p", "c_s")}
    d["m_p"][2] = -a[2]
    d["m_s"][3] = -a[3]
    d["k_p"][2, 0] = -k_p / m_p
    d["k_s"][2, :2] = (-k_s / m_p, k_s / m_p)
    d["k_s"][3, :2] = (k_s / m_s, -k_s / m_s)
    d["c_p"][2, 2] = -c_p / m_p
    d["c_s"][2, 2:] = (-c_s / m_p, c_s / m_p)
    d["c_s"][3, 2:] = (c_s / m_s, -c_s / m_s)
    return d


def force_input_matrix(p: PantographParams) -> FloatArray:
    """B (1/kg), shape (4, 1): a vertical force (N) on the frame DOF."""
    return np.array([[0.0], [0.0], [1.0 / p.m_p], [0.0]])


@dataclass(frozen=True)
class Mode:
    """One complex-conjugate mode of the damped system.

    Attributes:
        pole: the pole with positive imaginary part, 1/s.
        natural_frequency_hz: |pole| / 2 pi.
        damped_frequency_hz: Im(pole) / 2 pi.
        damping_ratio: -Re(pole) / |pole| (dimensionless).
    """

    pole: complex
    natural_frequency_hz: float
    damped_frequency_hz: float
    damping_ratio: float

    def as_dict(self) -> dict[str, float]:
        return {
            "pole_real": self.pole.real,
            "pole_imag": self.pole.imag,
            "natural_frequency_hz": self.natural_frequency_hz,
            "damped_frequency_hz": self.damped_frequency_hz,
            "damping_ratio": self.damping_ratio,
        }


@dataclass(frozen=True)
class ModalResult:
    """Modes sorted by natural frequency; overdamped (real) poles are listed in ``real_poles``."""

    modes: tuple[Mode, ...]
    real_poles: tuple[float, ...] = ()

    def as_dict(self) -> dict[str, object]:
        return {"modes": [m.as_dict() for m in self.modes], "real_poles": list(self.real_poles)}


def modal_analysis(p: PantographParams) -> ModalResult:
    """Modal quantities from the eigenvalues of the state matrix (damping is not proportional)."""
    poles = np.linalg.eigvals(state_matrix(p))
    tol = 1e-9 * max(1.0, float(np.max(np.abs(poles))))
    modes = []
    real_poles = []
    for lam in poles:
        if abs(lam.imag) <= tol:
            real_poles.append(float(lam.real))
        elif lam.imag > 0:
            wn = abs(lam)
            modes.append(
                Mode(
                    pole=complex(lam),
                    natural_frequency_hz=float(wn / (2 * np.pi)),
                    damped_frequency_hz=float(lam.imag / (2 * np.pi)),
                    damping_ratio=float(-lam.real / wn),
                )
            )
    modes.sort(key=lambda m: m.natural_frequency_hz)
    return ModalResult(modes=tuple(modes), real_poles=tuple(sorted(real_poles)))


def mechanical_energy(p: PantographParams, states: FloatArray) -> FloatArray:
    """Kinetic plus elastic energy (J) of states of shape (..., 4)."""
    q = states[..., :2]
    v = states[..., 2:]
    k = stiffness_matrix(p)
    m = mass_matrix(p)
    energy: FloatArray = (0.5 * np.einsum("...i,ij,...j->...", v, m, v)
                          + 0.5 * np.einsum("...i,ij,...j->...", q, k, q))
    return energy
