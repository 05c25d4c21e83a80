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


# 40 chunk-sized blocks (about 2 MB, a decompressed mcap chunk; each a little larger than the one before, as a
# file's chunks differ in size), each freed before the next: the page faults it costs.
REUSE = """
import resource, sys
import numpy as np
from pantomon_core.live.heap import reuse_freed_memory
print(reuse_freed_memory() if sys.argv[1] == "reuse" else "-")
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for k in range(40):
    block = np.ones((2_000_000 + 16_384 * k) // 8)
    del block
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(mode: str, env: dict[str, str] | None = None) -> tuple[str, int]:
    r = subprocess.run([sys.executable, "-c", REUSE, mode], capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 0, r.stderr
    set_line, faults = r.stdout.split()
    return set_line, int(faults)


def test_a_command_reuses_the_pages_of_freed_blocks() -> None:
    """The command line's setting (``pantomon analyse``): a freed block's pages serve the next block instead of
    being unmapped, and the next one faulting in fresh pages. 40 x 2 MB is about 20 000 pages."""
    default_set, default_faults = _faults("default")
    reuse_set, reuse_faults = _faults("reuse")
    assert (default_set, reuse_set) == ("-", "True")
    assert default_faults > 15_000  # each block mapped afresh
    assert reuse_faults < 2_000  # about one block's pages
    env = dict(os.environ, MALLOC_TRIM_THRESHOLD_="131072")
    user_set, user_faults = _faults("reuse", env)
    assert user_set == "False" and user_faults > 15_000  # the user's setting stands


def test_the_judging_verbs_set_the_command_heap_and_blas() -> None:
    """``pantomon analyse`` (and the other verbs that judge bags) keep freed memory and run BLAS single-threaded;
    the others leave both alone."""
    probe = ("import os, sys\n"
             "import pantomon_core.live.heap as heap\n"
             "seen = []\n"
             "heap.reuse_freed_memory = lambda: seen.append('reuse') or True\n"
             "from pantomon_cli.main import main\n"
             "try:\n"
             "    main([sys.argv[1], '--help'])\n"
             "except SystemExit:\n"
             "    pass\n"
             "print(seen, os.environ.get('OPENBLAS_NUM_THREADS'), file=sys.stderr)\n")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    for verb, expected in (("analyse", "['reuse'] 1"), ("simulate", "[] None")):
        r = subprocess.run([sys.executable, "-c", probe, verb], capture_output=True, text=True, timeout=120,
                           env=env)
        assert r.stderr.strip().splitlines()[-1] == expected, r.stderr
