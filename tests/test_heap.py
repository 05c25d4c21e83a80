"""pantomon_core.live.heap: the heap setting of the nodes and the judge's worker."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")

# Test-sized arrays freed between live ones, after a 4 MB block has been freed (which raises glibc's dynamic
# mmap threshold above 1 MB): the memory still resident beyond the 20 MB that stays in use, MB.
FRAGMENTATION = """
import sys
import numpy as np
from pantomon_core.live.heap import fix_mmap_threshold
print(fix_mmap_threshold() if sys.argv[1] == "fixed" else "-")
def anon_mb():
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("RssAnon")) / 1024
big = np.ones(4_000_000 // 8)
del big
before = anon_mb()
freed, kept = [], []
for _ in range(20):
    freed.append(np.ones(1_000_000 // 8))
    kept.append(np.ones(1_000_000 // 8))
del freed
print(anon_mb() - before - 20 * 1_000_000 / 2**20)
"""


def _resident_beyond_use(mode: str, env: dict[str, str] | None = None) -> tuple[str, float]:
    r = subprocess.run([sys.executable, "-c", FRAGMENTATION, mode], capture_output=True, text=True, timeout=120,
                       env=env)
    assert r.returncode == 0, r.stderr
    set_line, excess = r.stdout.split()
    return set_line, float(excess)


def test_fixed_mmap_threshold_returns_freed_test_sized_arrays_to_the_system() -> None:
    _, default_excess = _resident_beyond_use("default")
    fixed_set, fixed_excess = _resident_beyond_use("fixed")
    assert fixed_set == "True"
    # glibc's default keeps the 20 freed arrays resident (holes in the heap); the fixed threshold unmaps them
    assert default_excess > 15.0
    assert fixed_excess < 3.0


def test_a_users_malloc_setting_is_left_alone() -> None:
    env = dict(os.environ, MALLOC_MMAP_THRESHOLD_="33554432")
    fixed_set, excess = _resident_beyond_use("fixed", env)
    assert fixed_set == "False"
    assert excess > 15.0  # the user's 32 MiB threshold applies


def test_single_threaded_blas_sets_what_is_unset_and_keeps_the_users_choice() -> None:
    from pantomon_core.live.heap import BLAS_THREADS_VARIABLES, single_threaded_blas

    env = {"OMP_NUM_THREADS": "4", "PATH": "/bin"}
    out = single_threaded_blas(env)
    assert out == env  # changed in place, and returned
    assert env["OMP_NUM_THREADS"] == "4"
    assert all(env[name] == "1" for name in BLAS_THREADS_VARIABLES if name != "OMP_NUM_THREADS")
    assert env["PATH"] == "/bin"


def test_the_graph_and_the_judges_worker_run_single_threaded_blas(monkeypatch: pytest.MonkeyPatch) -> None:
    from pantomon_core.live.heap import BLAS_THREADS_VARIABLES
    from pantomon_core.live.worker import JudgeWorker

    for name in BLAS_THREADS_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    worker = JudgeWorker(processes=True)
    try:
        seen = worker.pool.submit(os.getenv, "OPENBLAS_NUM_THREADS").result(timeout=120)
    finally:
        worker.shutdown()
    assert seen == "1"
    pytest.importorskip("rclpy")
    from pantomon_ros.graph.dds import graph_env

    env = graph_env(7, {"OPENBLAS_NUM_THREADS": "2"})
    assert env["OPENBLAS_NUM_THREADS"] == "2" and env["MKL_NUM_THREADS"] == "1"
