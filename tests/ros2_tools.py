"""The real ROS 2 command line for the tests: ``ros2`` (ros2cli and its verbs, ros2launch, launch_ros) as a user
runs it, against the rig's nodes.

Which tools: with ``PANTOMON_SYSTEM_ROS=1`` (ROS 2 Jazzy from the distribution, sourced) the ``ros2`` on PATH, else
the one installed in this environment beside its Python (Jazzy's command line built from its sources; the package
index has none of it). Either way it runs with this environment's Python, so that a launch file importing pantomon
finds it, and with this environment's prefix first on ``AMENT_PREFIX_PATH``, where ``tools/setup.sh`` links the
package's ROS files. Without the tools the tests that need them skip with the reason, and fail under CI (``CI``
set), where ``.ci/run`` installs them.

The tools' shell is the operator's: the rig's ``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (what
the launch file sets for a simulated rig), no Fast DDS profile of pantomon's. Each launched graph gets a ros2 daemon
of its own domain, started when the graph is and stopped with it, so the verbs answer from a daemon that has seen
the whole graph (a daemon started by the first verb has not, and answers "Node not found").
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import IO, NoReturn

import pytest

from pantomon_ros.graph.dds import DomainLock

SYSTEM_ROS = os.environ.get("PANTOMON_SYSTEM_ROS", "0") == "1"
NODES = ("/plant_sim", "/exciter", "/phase_space", "/health_judge")


def unavailable(why: str, module: bool = False) -> NoReturn:
    """Skip (the whole module, when called at its import) with the reason; under CI, where ``.ci/run`` installs
    the tools, fail."""
    message = f"the ROS 2 command line cannot be run: {why}"
    if os.environ.get("CI"):
        pytest.fail(message)
    pytest.skip(message, allow_module_level=module)


def ros2_script() -> Path:
    """The ``ros2`` entry point the tests run (see the module docstring)."""
    if SYSTEM_ROS:
        found = shutil.which("ros2")
        if found is None:
            unavailable("PANTOMON_SYSTEM_ROS=1, but no ros2 on PATH (source /opt/ros/jazzy/setup.bash)")
        return Path(found)
    script = Path(sys.executable).with_name("ros2")
    try:
        import launch_ros  # noqa: F401
        import ros2cli  # noqa: F401
    except ImportError as exc:
        unavailable(f"{exc.name} is not installed in {sys.prefix} (Jazzy's ros2cli, launch and launch_ros; the "
                    "package index has none of them: install them into the environment, or set "
                    "PANTOMON_SYSTEM_ROS=1 with ROS 2 Jazzy sourced)")
    if not script.is_file():
        unavailable(f"no ros2 beside {sys.executable}")
    return script


def tools_env(domain_id: int) -> dict[str, str]:
    """The operator's shell for domain ``domain_id``: this environment's prefix first on AMENT_PREFIX_PATH and PATH,
    discovery on this host."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("ROS_STATIC_PEERS", "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")}
    prefix = sys.prefix
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([prefix, *[p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
                                                           if p and p != prefix]])
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def free_domain(tries: int = 5) -> tuple[DomainLock, list[DomainLock]]:
    """A domain id of this host's own (:class:`pantomon_ros.graph.dds.DomainLock`) in which ``ros2 node list -a``
    finds nothing: a machine shared with other ROS users may have processes in a domain without its lock (a
    leftover ``ros2 service call``, a graph started with an id of its own). The lock, and those of the domains
    passed over (held too, so that no other test takes them; release them all at the end)."""
    passed: list[DomainLock] = []
    for _ in range(tries):
        lock = DomainLock()
        listed = Ros2(lock.domain_id)("node", "list", "-a", "--no-daemon", "--spin-time", "1").split()
        tools = [n for n in listed if n.startswith("/_ros2cli_")]  # the first: the one that listed them
        found = [n for n in listed if not n.startswith("/_ros2cli_")] + tools[1:]
        if not found:
            return lock, passed
        print(f"domain {lock.domain_id} is in use without its lock ({' '.join(found)}): another one")
        passed.append(lock)
    pytest.fail(f"no empty ROS domain found in {tries} tries")


class Ros2:
    """``ros2 ...`` in an operator's shell of one domain; each command and the first lines of its output printed
    (``pytest -s`` shows them)."""

    def __init__(self, domain_id: int) -> None:
        self.script = ros2_script()
        self.domain_id = domain_id
        self.env = tools_env(domain_id)

    def argv(self, *args: str) -> list[str]:
        return [sys.executable, str(self.script), *args]

    def __call__(self, *args: str, timeout_s: float = 60.0, ok: bool = True) -> str:
        """Run ``ros2 ARGS``; its stdout (and stderr after it). ``ok``: a non-zero exit fails the test."""
        return self.all([args], timeout_s, ok)[0]

    def all(self, commands: Sequence[Sequence[str]], timeout_s: float = 60.0, ok: bool = True) -> list[str]:
        """Run the ``ros2`` commands ``commands`` at once (each mostly waits for discovery, not for the CPU); their
        outputs, in order."""
        started = time.monotonic()
        procs = [subprocess.Popen(self.argv(*args), env=self.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  stdin=subprocess.DEVNULL, text=True) for args in commands]
        outputs = []
        for args, proc in zip(commands, procs, strict=True):
            try:
                stdout, stderr = proc.communicate(timeout=max(1.0, started + timeout_s - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                stdout, stderr = proc.communicate()
                pytest.fail(f"ros2 {' '.join(args)} did not finish within {timeout_s:g} s:\n{stdout}{stderr}")
            out = stdout + stderr
            shown = "\n    ".join(out.strip().splitlines()[:6])
            took = time.monotonic() - started
            print(f"$ ros2 {' '.join(args)}    # {took:.1f} s, exit {proc.returncode}\n    {shown}")
            if ok:
                assert proc.returncode == 0, f"ros2 {' '.join(args)} exited with {proc.returncode}:\n{out}"
            outputs.append(out)
        return outputs

    def popen(self, *args: str, log: Path) -> Background:
        """``ros2 ARGS`` in the background, in a session of its own, its output in ``log``."""
        return Background(self.argv(*args), self.env, log, f"ros2 {' '.join(args)}")

    def wait_for_nodes(self, nodes: Sequence[str], timeout_s: float = 60.0) -> list[str]:
        """Until ``ros2 node list`` lists ``nodes``; the list."""
        deadline = time.monotonic() + timeout_s
        while True:
            listed = self("node", "list").split()
            if set(nodes) <= set(listed):
                return listed
            assert time.monotonic() < deadline, f"ros2 node list did not list {nodes} within {timeout_s:g} s: {listed}"
            time.sleep(0.5)

    @contextmanager
    def daemon(self) -> Iterator[None]:
        """A ros2 daemon of this domain while the block runs (started, then stopped)."""
        self("daemon", "start")
        try:
            yield
        finally:
            self("daemon", "stop", ok=False)


class Background:
    """A process in a session of its own (as a terminal's foreground job), stopped as Ctrl-C stops it."""

    def __init__(self, argv: list[str], env: dict[str, str], log: Path, label: str) -> None:
        self.label = label
        self.log_path = log
        log.parent.mkdir(parents=True, exist_ok=True)
        self._log: IO[bytes] = open(log, "wb")  # noqa: SIM115
        print(f"$ {label} &")
        self.proc = subprocess.Popen(argv, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)

    def output(self) -> str:
        return self.log_path.read_text(errors="replace")

    def wait_output(self, pattern: str, timeout_s: float) -> re.Match[str]:
        """Until the output matches the regular expression ``pattern``; the match."""
        deadline = time.monotonic() + timeout_s
        while True:
            found = re.search(pattern, self.output(), re.M)
            if found:
                return found
            assert self.proc.poll() is None, f"{self.label} exited ({self.proc.returncode}):\n{self.output()[-3000:]}"
            assert time.monotonic() < deadline, \
                f"{self.label}: no {pattern!r} within {timeout_s:g} s:\n{self.output()[-3000:]}"
            time.sleep(0.2)

    def stop(self, timeout_s: float = 20.0) -> int:
        """SIGINT to its process group (Ctrl-C), SIGKILL after ``timeout_s``; the exit code."""
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=10.0)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)  # anything left in its group
        self._log.close()
        return self.proc.returncode
