"""Shared test helpers.

``spec_model`` is an independent build of the lumped model as docs/physics.md states it, typed from there (not from
pantomon_core), so the tests compare the code with the physics rather than with itself.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent

# the lumped model's parameters at the operating point s_p = 2.166 m (docs/physics.md)
PAPER_PARAMS = {"m_p": 8.0621, "m_s": 15.0, "k_p": 256.99, "k_s": 3242.0, "c_p": 52.81}


@dataclass(frozen=True)
class SpecModel:
    """``M q'' + C q' + K q = f`` in chain form, plus the shaker's servo coupling on the frame."""

    m_p: float = PAPER_PARAMS["m_p"]
    m_s: float = PAPER_PARAMS["m_s"]
    k_p: float = PAPER_PARAMS["k_p"]
    k_s: float = PAPER_PARAMS["k_s"]
    c_p: float = PAPER_PARAMS["c_p"]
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


@pytest.fixture(scope="session")
def built_wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The project's wheel, built once per session (``pip wheel --no-deps``) from a copy of the source tree."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(".venv", ".git", "build", "*.egg-info", "out", "bags",
                                                             "__pycache__", ".*_cache", "dist", "docs"))
    wheels = tmp / "wheels"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "--disable-pip-version-check",
                            "-w", str(wheels), str(src)], capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout + build.stderr
    (wheel,) = wheels.glob("pantomon-*.whl")
    return wheel


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """With pytest-xdist (``-n 2 --dist loadgroup``, as tools/test.sh runs the suite), every test that starts ROS 2
    nodes runs on one worker, one after another, while the other worker takes the numerical tests: the live graph's
    tests meet at most one competing process, the load a rig computer is built to bear."""
    for item in items:
        if item.get_closest_marker("ros") is not None:
            item.add_marker(pytest.mark.xdist_group("ros"))
