"""DDS isolation of a rig on one host: a domain id of its own (held by a lock file while it runs), discovery on this
host only, and with Fast DDS a transport profile that keeps bursts of samples from being dropped."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from pantomon_ros.errors import RigError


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


FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<!-- pantomon's simulated rig: Fast DDS on this host only (shared memory, and UDP on the loopback interface for
     what cannot go through shared memory), with a shared-memory segment and port queue large enough that a burst
     of accelerometer samples is not dropped when a receiving process is briefly descheduled on a busy machine. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>pantomon_shm</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
      <port_queue_capacity>8192</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>pantomon_udp_localhost</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="pantomon_rig" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>pantomon_shm</transport_id>
        <transport_id>pantomon_udp_localhost</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""


def fastdds_profile_file() -> Path:
    """:data:`FASTDDS_PROFILE` written once per user in the temporary directory."""
    import tempfile

    path = Path(tempfile.gettempdir()) / f"pantomon_fastdds_{os.getuid()}.xml"
    if not path.exists() or path.read_text() != FASTDDS_PROFILE:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(FASTDDS_PROFILE)
        tmp.replace(path)
    return path


def graph_env(domain_id: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of the rig's processes: DDS on this host (localhost discovery; with Fast DDS, the profile
    :data:`FASTDDS_PROFILE` unless one is configured already or ``PANTOMON_FASTDDS_PROFILE=0``), the rig's
    domain id."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env["PYTHONUNBUFFERED"] = "1"
    if env.get("PANTOMON_FASTDDS_PROFILE", "1") != "0" and "FASTRTPS_DEFAULT_PROFILES_FILE" not in env \
            and "FASTDDS_DEFAULT_PROFILES_FILE" not in env \
            and env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") == "rmw_fastrtps_cpp":
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(fastdds_profile_file())
    return env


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
