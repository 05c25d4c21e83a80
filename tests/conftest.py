"""Shared test helpers.

``spec_model`` is an independent build of SPEC.md's lumped model, typed from the spec (not from
pantomon_core), so the tests compare the code with the physics rather than with itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

# SPEC.md, "The lumped model": parameters at the operating point s_p = 2.166 m
SPEC_PARAMS = {"m_p": 8.0621, "m_s": 15.0, "k_p": 256.99, "k_s": 3242.0, "c_p": 52.81}


@dataclass(frozen=True)
class SpecModel:
    """``M q'' + C q' + K q = f`` in chain form, plus the shaker's servo coupling on the frame."""

    m_p: float = SPEC_PARAMS["m_p"]
    m_s: float = SPEC_PARAMS["m_s"]
    k_p: float = SPEC_PARAMS["k_p"]
    k_s: float = SPEC_PARAMS["k_s"]
    c_p: float = SPEC_PARAMS["c_p"]
    c_s: float = 0.0

    def mck(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        m = np.diag([self.m_p, self.m_s])
        c = np.array([[self.c_p + self.c_s, -self.c_s], [-self.c_s, self.c_s]])
        k = np.array([[self.k_p + self.k_s, -self.k_s], [-self.k_s, self.k_s]])
        return m, c, k

    def state_space(self, k_c: float = 0.0, c_c: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B)`` for ``z = (x_p, x_s, v_p, v_s)`` and inputs ``(u, u_dot, f)``: the coupling
        ``k_c (u - x_p) + c_c (u_dot - v_p)`` and the force ``f`` act on the frame."""
        m, c, k = self.mck()
        k = k.copy()
        c = c.copy()
        k[0, 0] += k_c
        c[0, 0] += c_c
        minv = np.linalg.inv(m)
        a = np.zeros((4, 4))
        a[:2, 2:] = np.eye(2)
        a[2:, :2] = -minv @ k
        a[2:, 2:] = -minv @ c
        b = np.zeros((4, 3))
        b[2] = [k_c / self.m_p, c_c / self.m_p, 1.0 / self.m_p]
        return a, b


@pytest.fixture
def spec_model() -> type[SpecModel]:
    """The independent reference model class (instantiate with other parameters if needed)."""
    return SpecModel
