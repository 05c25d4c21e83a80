"""DDS isolation of a rig on one host: a domain id of its own (held by a lock file while it runs), discovery on this
host only, and with Fast DDS a transport profile that keeps bursts of samples from being dropped."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from pantomon_core.live.heap import single_threaded_blas
from pantomon_ros.errors import RigError
from pantomon_ros.graph.description import config_file


def default_domain_id() -> int:
    """``PANTOMON_DOMAIN_ID``, else one derived from this process id (1..200), so parallel runs differ."""
    env = os.environ.get("PANTOMON_DOMAIN_ID")
    if env:
        value = int(env)
        if not 0 <= value <= 232:
            raise RigError(f"PANTOMON_DOMAIN_ID must be 0..232, got {value}")
        return value
    return 1 + os.getpid() % 200


class DomainLock:
    """A domain id reserved on this host for one rig: an exclusive ``flock`` on a file per id in the temporary
    directory, held while the rig runs (released when closed or when this process dies). Rigs started through
    :class:`Rig` without an explicit id take the first free one from :func:`default_domain_id` on, so two runs on
    one machine (tests, demos, benchmarks, of any user) never share a domain."""

    def __init__(self, preferred: int | None = None) -> None:
        import fcntl
        import tempfile

        folder = Path(tempfile.gettempdir()) / "pantomon_ros_domains"
        folder.mkdir(mode=0o777, exist_ok=True)
        with contextlib.suppress(OSError):
            folder.chmod(0o777)
        first = default_domain_id() if preferred is None else preferred
        self.fd: int | None = None
        self.domain_id = first
        candidates = [first] if preferred is not None else [1 + (first - 1 + k) % 200 for k in range(200)]
        for domain in candidates:
            path = folder / f"{domain}.lock"
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                continue
            self.fd, self.domain_id = fd, domain
            return
        if preferred is None:
            raise RigError("no free ROS domain id on this host (200 rigs running?)")
        # an explicit id in use by another rig: used anyway (the caller chose it), without the lock

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


PROFILES = {True: "fastdds_localhost.xml", False: "fastdds.xml"}
"""The Fast DDS profiles in ``config/``, for a rig on this host only (True) or across hosts (False)."""


def fastdds_profile_file(localhost: bool = True) -> Path:
    """The Fast DDS profile for a rig on this host only or across hosts (``config/``, source tree or install)."""
    return config_file(PROFILES[localhost])


def fastdds_env(env: dict[str, str], localhost: bool) -> dict[str, str]:
    """``env`` with pantomon's Fast DDS profile (:data:`PROFILES`) unless another is configured, the middleware is
    another, or ``PANTOMON_FASTDDS_PROFILE=0``."""
    if env.get("PANTOMON_FASTDDS_PROFILE", "1") != "0" and "FASTRTPS_DEFAULT_PROFILES_FILE" not in env \
            and "FASTDDS_DEFAULT_PROFILES_FILE" not in env \
            and env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") == "rmw_fastrtps_cpp":
        profile = fastdds_profile_file(localhost)
        if profile.is_file():
            return {**env, "FASTRTPS_DEFAULT_PROFILES_FILE": str(profile)}
    return env


def graph_env(domain_id: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of the rig's processes: DDS on this host (localhost discovery; with Fast DDS, the localhost
    profile, :func:`fastdds_env`), the rig's domain id, numpy's BLAS single-threaded
    (:func:`pantomon_core.live.heap.single_threaded_blas`)."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env["PYTHONUNBUFFERED"] = "1"
    single_threaded_blas(env)
    return fastdds_env(env, localhost=True)


def clean_shared_memory(env: dict[str, str] | None = None) -> bool:
    """Remove the Fast DDS shared-memory segments and ports that killed processes left behind (``fastdds shm
    clean``: only those whose owner is gone; a running graph's are kept), so that a new graph's participants do not
    inherit stale ports (a known Fast DDS problem). Best effort: False when the tool is not there or fails."""
    import subprocess
    import sys

    if (env or os.environ).get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") != "rmw_fastrtps_cpp":
        return False
    tool = Path(sys.prefix) / "tools" / "fastdds" / "fastdds.py"
    if not tool.is_file():
        return False
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        done = subprocess.run([sys.executable, str(tool), "shm", "clean"], capture_output=True, timeout=20.0,
                              check=False)
        return done.returncode == 0
    return False
