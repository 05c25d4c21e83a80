"""Every command the documentation shows runs: each ``pantomon ...`` and ``ros2 ...`` in README.md and docs/*.md (code
blocks and inline code, collected by ``tests/doc_commands.py``) is run, file by file and in the order of each file,
in a directory of its own that holds the repository's ``bags/``; where the docs show its output, the output is
compared (``--help`` exactly; other output with only what legitimately varies masked: :data:`VARIES`). A command
added to the docs is tested by default.

What the docs write for the reader to fill in is filled from :data:`PLACEHOLDERS`, which also shortens the few runs
whose documented values would take long. The few commands that cannot run on a test machine are in
:data:`EXCLUDED`, each with the reason. A span that only names a verb and its options (``pantomon analyse --db``) is
checked to name a verb and options that exist.

The commands that need the ROS 2 command line or a live graph (``ros2 ...``, ``pantomon record``, ``pantomon demo``,
and the other commands of their block, paragraph or table row) run in :func:`test_documented_ros_commands`, which
needs the real ``ros2`` on PATH (CI installs it), against graphs started as a user starts them (``ros2 launch``, one
function: :func:`launched`); the rest in :func:`test_documented_commands`.
"""

from __future__ import annotations

import contextlib
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from doc_commands import DOCS, REPO, VARIES, Command, Shown, all_commands, mismatch

from pantomon_cli.main import VERBS

VENV_BIN = Path(__file__).resolve().parents[2] / ".venv" / "bin"
COMMAND_TIMEOUT_S = 300.0
READY_TIMEOUT_S = 90.0
STOP_TIMEOUT_S = 30.0


@dataclass(frozen=True)
class Fill:
    """A placeholder of the docs (a regular expression) and what the test puts there; ``{domain}`` is the test's own
    ROS domain id."""

    pattern: str
    value: str | tuple[str, ...]
    why: str


PLACEHOLDERS = (
    Fill(r"\bVERB\b", tuple(VERBS), "each verb in turn"),
    Fill(r"--params FILE\b", "--params params.yaml", "a parameter file the test writes (PARAMS_FILE)"),
    Fill(r"--out FILE\b", "--out out.json", "a file to write"),
    Fill(r"--out BAG\b", "--out unit.bag", "a bag to write"),
    Fill(r"\bBAG\.\.\.", "bags/baseline_healthy/*", "the five healthy sample recordings"),
    Fill(r"\bBAG\b", "bags/healthy", "a sample recording"),
    Fill(r"\bKIND=SEVERITY\b", "dashpot_leak=0.9", "a fault"),
    Fill(r"--db PATH\b", "--db fleet.db", "a fleet store in the test's directory"),
    Fill(r"\[(--[\w-]+(?: [A-Z]+)?)\]", r"\1", "a synopsis' optional options, given"),
    Fill(r"--unit-id ID\b", "--unit-id PX-1", "a unit"),
    Fill(r"--min-history N\b", "--min-history 5", "the default"),
    Fill(r"variation_seed N\b", "variation_seed 7", "a seed"),
    Fill(r"/<node> <name>", "/exciter duration_s", "a node and one of its parameters"),
    Fill(r"/console NAME\b", "/console port", "one of the console's parameters"),
    Fill(r"/etc/pantomon/token\b", "console_token", "a token file the test writes (the console refuses a missing one)"),
    Fill(r"/var/lib/pantomon/fleet\.db", "live_fleet.db", "a store the test can write"),
    Fill(r"~/pantomon_keystore", "keystore", "in the test's directory, not the home directory"),
    Fill(r"\bdomain_id:=42\b", "domain_id:={domain}", "the test's own free domain, which the commands after it use"),
)

RIG_BAG = ("--frame-sensor", "mount=+x", "--frame-sensor", "clock_ppm=150", "--head-sensor", "rate_hz=800",
           "--head-sensor", "delay_s=0.002")
"""``rig.bag``'s two accelerometers: the frame's x up on a clock 150 ppm fast, the head's at 800 Hz, 2 ms late."""

PARAMS_FILE = "m_p: 8.0621\nm_s: 15.0\nk_p: 256.99\nk_s: 3242.0\nc_p: 47.5\n"
"""``params.yaml`` for ``--params FILE``: the paper's operating point with ``c_p`` 10 % lower."""


@dataclass(frozen=True)
class Excluded:
    """Commands that cannot run on a test machine: in ``path`` (any file when empty), written ``text`` (any, ``*``),
    after a line of their code block starting with ``after`` when given, only the one the docs show output of with
    ``shown``."""

    path: str
    text: str
    why: str
    after: str = ""
    shown: bool = False

    def matches(self, c: Command) -> bool:
        if (self.path and c.path != self.path) or (self.shown and c.shown is None):
            return False
        if self.text != "*" and c.text != self.text:
            return False
        if not self.after:
            return True
        earlier = [*c.before, *c.exports]
        return any(line.startswith(self.after) for line in earlier)


EXCLUDED = (
    Excluded("docs/bad-input.md", "pantomon VERB ... | head -1", "the form of any verb's command line, its output "
             "read by a reader that goes away: tests/cli/test_cli_output.py runs it for every verb"),
    Excluded("", "ros2 bag", "rosbag2 (C++) is not installable without a ROS 2 distribution; the bags' format is "
                             "tested by tests/core/io/bag/ and tests/core/io/test_record.py"),
    Excluded("", "ros2 bag play", "as `ros2 bag`"),
    Excluded("README.md", "pantomon demo", "run by tests/project/test_demo.py (with --domain-id, a free domain: the "
                                           "same demo), which checks its verdicts, bags and figures and compares its "
                                           "output with the README's", shown=True),
    Excluded("docs/live-graph.md", "pantomon demo --domain-id N", "as the README's `pantomon demo`: "
                                                                  "tests/project/test_demo.py runs it, N a free "
                                                                  "domain"),
    Excluded("docs/live-graph.md", "*", "a colcon workspace on ROS 2 Jazzy from the distribution (/opt/ros/jazzy, "
                                        "rosdep), which a test machine does not have; tests/project/test_colcon.py "
                                        "builds such a workspace with the environment's colcon",
             after="source /opt/ros/jazzy/setup.bash"),
    Excluded("docs/live-graph.md", "ros2 launch pantomon_ros rig.launch.py simulated:=false",
             "SROS2 enforced needs Fast DDS's security plugins, which the middleware's wheels are built without (the "
             "docs say so); the keystore and the enclaves before it are made", after="export ROS_SECURITY_KEYSTORE"),
)

# --- running them --------------------------------------------------------------------------------------------------

def filled(text: str, domain: int | None = None) -> list[str]:
    """The command with the placeholders filled (several commands where a placeholder stands for each of several
    values)."""
    out = [text]
    for fill in PLACEHOLDERS:
        values = fill.value if isinstance(fill.value, tuple) else (fill.value,)
        nxt = []
        for t in out:
            if re.search(fill.pattern, t):
                nxt += [re.sub(fill.pattern, v.replace("{domain}", str(domain)), t) for v in values]
            else:
                nxt.append(t)
        out = nxt
    return out


def needs_ros(c: Command) -> bool:
    """A command that needs the ROS 2 command line, or rclpy and a live graph (a reference to a ``ros2`` verb is
    checked by the ROS test, wherever it is)."""
    if c.is_reference:
        return False
    return c.tool == "ros2" or (re.match(r"pantomon (record|demo)\b", c.text) is not None and "--help" not in c.words)


def units(path: Path) -> list[list[Command]]:
    """The file's blocks, paragraphs and rows that hold a command, each a list of its commands in order."""
    grouped: dict[int, list[Command]] = {}
    for c in all_commands():
        if c.path == str(path.relative_to(REPO)):
            grouped.setdefault(c.unit, []).append(c)
    return [cs for _, cs in sorted(grouped.items())]


def has_work(path: Path, ros: bool) -> bool:
    """Whether the file has commands for the ROS test (``ros``) or for the other."""
    return any(any(needs_ros(c) for c in group) == ros or any(c.is_reference and (c.tool == "ros2") == ros
                                                                for c in group) for group in units(path))


def excluded(c: Command) -> Excluded | None:
    return next((e for e in EXCLUDED if e.matches(c)), None)


def base_env(tmp: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{VENV_BIN}{os.pathsep}{env.get('PATH', '')}"
    env["COLUMNS"] = "80"  # --help wraps at the width the docs show
    env["PYTHONUNBUFFERED"] = "1"
    env["ROS_LOG_DIR"] = str(tmp / "ros_log")
    env.pop("PANTOMON_DOMAIN_ID", None)
    return env


def workdir(tmp: Path) -> Path:
    """A directory like the repository's root for the docs' commands: ``bags/`` and ``.venv`` as there, and the files
    the placeholders name."""
    cwd = tmp / "cwd"
    cwd.mkdir()
    (cwd / "bags").symlink_to(REPO / "bags")
    if (REPO / ".venv").exists():
        (cwd / ".venv").symlink_to(REPO / ".venv")
    (cwd / "params.yaml").write_text(PARAMS_FILE)
    (cwd / "console_token").write_text("a-token-of-the-rig-0123456789abcdef\n")
    (cwd / "console_token").chmod(0o600)
    # `pantomon analyse recordings/ ...` comes before `pantomon record --split-per-test --out recordings/`: five
    # recordings of one unit, as the recorder leaves them
    shutil.copytree(REPO / "bags" / "baseline_healthy", cwd / "recordings")
    # `pantomon analyse rig.bag --frame-mount +x ...`: a rig of two drivers, the frame's mounted x up
    subprocess.run([sys.executable, "-m", "pantomon_cli.main", "simulate", "--out", str(cwd / "rig.bag"), *RIG_BAG],
                   check=True, capture_output=True, timeout=120)
    return cwd


def _default_sigint() -> None:  # pragma: no cover - runs in the child before exec
    signal.signal(signal.SIGINT, signal.SIG_DFL)  # as a terminal's job has it, even where pytest's parent ignores it


@dataclass
class Background:
    """A command that runs until Ctrl-C, in its own process group (as a shell's job), its output in a file."""

    text: str
    proc: subprocess.Popen[bytes]
    log: Path

    def output(self) -> str:
        return self.log.read_text(errors="replace")

    def wait_for(self, pattern: str, timeout_s: float = READY_TIMEOUT_S) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if re.search(pattern, self.output(), re.M):
                return True
            if self.proc.poll() is not None:
                return False
            time.sleep(0.2)
        return False

    def stop(self) -> int:
        """Ctrl-C (SIGINT to the process group), as a terminal sends it; SIGKILL if it does not end."""
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
                return -signal.SIGKILL
        # whatever it left in its group (a node a launch did not end)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        return self.proc.returncode


def start(argv: Sequence[str], cwd: Path, env: dict[str, str], log: Path) -> Background:
    with log.open("wb") as out:
        proc = subprocess.Popen(list(argv), cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, process_group=0, preexec_fn=_default_sigint)
    return Background(" ".join(argv), proc, log)


DAEMON_DISCOVERY_S = 30.0
"""How long a fresh ``ros2`` daemon is given to list a launched graph's nodes before it is started again."""


def _ros2_daemon(cwd: Path, env: dict[str, str], verb: str) -> None:
    subprocess.run(["ros2", "daemon", verb], cwd=cwd, env=env, capture_output=True, timeout=60,
                   stdin=subprocess.DEVNULL)


@contextlib.contextmanager
def launched(arguments: Sequence[str], cwd: Path, env: dict[str, str], log: Path) -> Iterator[Background]:
    """``ros2 launch pantomon_ros rig.launch.py ARGUMENTS``, as a user starts it from a shell, until every node it
    started says it is ready (and the exciter, when it arms itself, is active) and the ``ros2`` daemon lists it: the
    ``ros2`` commands ask the daemon, and ``ros2 param`` gives a node the daemon has not discovered yet 1 s before it
    says "Node not found" (a daemon the command itself started has discovered nothing); ended by Ctrl-C. The one place
    this test launches the graph."""
    graph = start(["ros2", "launch", "pantomon_ros", "rig.launch.py", *arguments], cwd, env, log)
    try:
        if not graph.wait_for(r"process started with pid"):
            raise AssertionError(f"the launch started no node:\n{graph.output()[-3000:]}")
        time.sleep(0.5)
        nodes = re.findall(r"\[INFO\] \[(\w+)-\d+\]: process started", graph.output())
        for node in nodes:
            if not graph.wait_for(rf"\[{node}\]: ready"):
                raise AssertionError(f"{node} never said it was ready:\n{graph.output()[-3000:]}")
        if "exciter" in nodes and "arm_exciter:=false" not in arguments and not graph.wait_for(r"\[exciter\]: active"):
            raise AssertionError(f"the exciter never became active:\n{graph.output()[-3000:]}")
        # a daemon that ran while an earlier graph did may never list this one's nodes (Fast DDS): a fresh one for
        # each graph, which takes a few seconds to discover them all; started once more if it has not by then
        listing_since = time.monotonic()
        restarted = False
        listed: set[str] = set()
        _ros2_daemon(cwd, env, "stop")
        _ros2_daemon(cwd, env, "start")
        while not {f"/{n}" for n in nodes} <= listed:
            waited = time.monotonic() - listing_since
            if waited > READY_TIMEOUT_S or graph.proc.poll() is not None:
                raise AssertionError(f"`ros2 node list` lists {sorted(listed)}, not all of {nodes}")
            if waited > DAEMON_DISCOVERY_S and not restarted:
                _ros2_daemon(cwd, env, "stop")
                _ros2_daemon(cwd, env, "start")
                restarted = True
            time.sleep(0.5)
            done = subprocess.run(["ros2", "node", "list"], cwd=cwd, env=env, capture_output=True, text=True,
                                  timeout=60, stdin=subprocess.DEVNULL)
            listed = set(done.stdout.split())
        yield graph
    finally:
        code = graph.stop()
        if code != 0:
            raise AssertionError(f"`ros2 launch` ended with {code} at Ctrl-C:\n{graph.output()[-3000:]}")


@dataclass
class Session:
    """The commands of one file, run in order in one directory; failures collected, not raised, so that one run
    lists every drift."""

    tmp: Path
    cwd: Path
    env: dict[str, str]
    domain: int | None = None
    failures: list[str] = field(default_factory=list)
    ran: list[str] = field(default_factory=list)
    helps: dict[str, subprocess.CompletedProcess[str]] = field(default_factory=dict)
    logs: int = 0

    def log_file(self, name: str) -> Path:
        self.logs += 1
        return self.tmp / f"{self.logs:03d}_{re.sub(r'[^A-Za-z0-9]+', '_', name)[:40]}.log"

    def fail(self, c: Command, text: str, why: str) -> None:
        self.failures.append(f"{c.where}: `{text}`: {why}")

    def shell(self, text: str, exports: Sequence[str] = (), timeout_s: float = COMMAND_TIMEOUT_S
              ) -> subprocess.CompletedProcess[str]:
        script = "\n".join([*exports, text])
        return subprocess.run(["bash", "-c", script], cwd=self.cwd, env=self.env, capture_output=True, text=True,
                              timeout=timeout_s, stdin=subprocess.DEVNULL, preexec_fn=_default_sigint)

    def help_of(self, words: Sequence[str]) -> subprocess.CompletedProcess[str]:
        key = " ".join(words)
        if key not in self.helps:
            self.helps[key] = self.shell(f"{shlex.join(words)} --help", timeout_s=60.0)
        return self.helps[key]

    def env_with(self, exports: Sequence[str]) -> dict[str, str]:
        """The environment after the block's ``export`` lines, as bash evaluates them here."""
        if not exports:
            return self.env
        done = self.shell("env -0", exports, timeout_s=30.0)
        return dict(item.split("=", 1) for item in done.stdout.split("\0") if "=" in item)

    # a reference: `pantomon analyse --db`, `ros2 param set`
    def check_reference(self, c: Command) -> None:
        words = c.words
        if words[0] == "ros2":
            done = self.help_of(words)
            if done.returncode != 0:
                self.fail(c, c.text, f"`{c.text} --help` exits {done.returncode}: {done.stderr.strip()[-300:]}")
            return
        verb = [w for w in words[1:3] if not w.startswith("-")]
        done = self.help_of(["pantomon", *verb])
        if done.returncode != 0:
            self.fail(c, c.text, f"no such verb: {done.stderr.strip()[-300:]}")
            return
        for option in (w for w in words[1:] if w.startswith("-")):
            if not re.search(rf"(?:^|[\s,\[]){re.escape(option)}(?=[\s,\]=]|$)", done.stdout, re.M):
                self.fail(c, c.text, f"`{' '.join(['pantomon', *verb])} --help` has no option {option}")

    def compare(self, c: Command, text: str, shown: Shown, stdout: str) -> None:
        diff = mismatch(shown, stdout, VARIES)
        if diff is not None:
            self.fail(c, text, f"the output differs from the docs' (line {shown.line}): {diff}")


# --- the test of the commands without ROS --------------------------------------------------------------------------

def _last_lines(text: str, n: int = 3) -> str:
    return " / ".join(text.strip().splitlines()[-n:])[-600:]


def _run_plain(s: Session, c: Command) -> None:
    for text in filled(c.text, s.domain):
        t0 = time.monotonic()
        done = s.shell(text, c.exports)
        s.ran.append(f"{time.monotonic() - t0:6.2f} s  {text}")
        if done.returncode != c.exit_code:
            s.fail(c, text, f"exit {done.returncode} (the docs: {c.exit_code}): "
                            f"{_last_lines(done.stderr or done.stdout)}")
        elif c.shown is not None:
            s.compare(c, text, c.shown, done.stdout)


def _check_runnable(s: Session, c: Command) -> bool:
    """False (and a failure) for a command its block prepares in ways this test does not do (``cd``, ``source``)."""
    prepared = [line for line in c.before if re.match(r"(cd|source|\.)\s", line)]
    if prepared:
        s.fail(c, c.text, f"runs after `{prepared[0]}`, which this test does not do: fill it in PLACEHOLDERS or list "
                          "it in EXCLUDED with the reason")
        return False
    return True


def run_units(s: Session, path: Path, run: Callable[[Session, list[Command]], None], ros: bool) -> None:
    """The file's units in order: with ``ros`` those that need ROS run and the references to ``ros2`` verbs are
    checked, without it the others."""
    for group in units(path):
        runs = any(needs_ros(c) for c in group) == ros
        todo = []
        for c in group:
            if excluded(c) is not None:
                continue
            if c.is_reference:
                if (c.tool == "ros2") == ros:
                    s.check_reference(c)
            elif runs and _check_runnable(s, c):
                todo.append(c)
        if todo:
            run(s, todo)


def _plain_unit(s: Session, group: list[Command]) -> None:
    for c in group:
        _run_plain(s, c)


PLAIN_FILES = [p for p in DOCS if has_work(p, ros=False)]
ROS_FILES = [p for p in DOCS if has_work(p, ros=True)]


@pytest.mark.parametrize("path", PLAIN_FILES, ids=[str(p.relative_to(REPO)) for p in PLAIN_FILES])
def test_documented_commands(path: Path, tmp_path: Path) -> None:
    """The file's commands that need no ROS, run in order, their output compared where the docs show it."""
    s = Session(tmp_path, workdir(tmp_path), base_env(tmp_path))
    run_units(s, path, _plain_unit, ros=False)
    print("\n".join(s.ran))
    if s.failures:
        pytest.fail("\n".join(["the docs and what the commands do differ:", *s.failures]), pytrace=False)


# --- the test of the commands with ROS -------------------------------------------------------------------------------

LONG_RUNNING = re.compile(r"^(ros2 launch |ros2 run (?!.*--(version|help)\b)"
                          r"|pantomon record (?!.*--(duration|help)\b))")
NEEDS_GRAPH = re.compile(r"^(ros2 (service|param|lifecycle|node|topic|action) |pantomon record )")
OWN_GRAPH = re.compile(r"^ros2 run (?!.*--(version|help)\b)")
"""Commands that start nodes of their own in the test's domain: what runs there is stopped first."""

DEFAULT_GRAPH: tuple[str, ...] = ()
"""The graph for the commands that need one where their block, paragraph or row launches none: the README's
``ros2 launch pantomon_ros rig.launch.py``."""


@dataclass
class Running:
    """What runs in the test's ROS domain, kept from command to command as a user's terminal keeps it: at most one
    graph (``ros2 launch``) or node (``ros2 run``), replaced when a command needs another."""

    stack: contextlib.ExitStack | None = None
    args: tuple[str, ...] | None = None  # a launch's arguments; None for a node
    unit: tuple[str, int] | None = None
    command: str = ""
    launches: list[str] = field(default_factory=list)
    verified: set[str] = field(default_factory=set)
    """The long-running commands that ran and were ready in this run: one that nothing after it in its unit uses is
    not started again (it would start the same graph or node again)."""

    def stop(self) -> str | None:
        """Ctrl-C; what went wrong, if anything."""
        stack, self.stack, self.args, self.unit = self.stack, None, None, None
        if stack is None:
            return None
        try:
            stack.close()
        except AssertionError as exc:
            return f"`{self.command}`: {exc}"
        return None

    def launch(self, s: Session, c: Command, args: Sequence[str], env: dict[str, str]) -> bool:
        """``ros2 launch pantomon_ros rig.launch.py ARGS``; a graph launched with the same arguments and running is
        kept (the command would start the same graph again). Whether the graph is up."""
        unit = (c.path, c.unit)
        if self.stack is not None and self.args == tuple(args):
            self.unit = unit
            return True
        self.replace(s, c)
        stack = contextlib.ExitStack()
        text = " ".join(["ros2 launch pantomon_ros rig.launch.py", *args])
        t0 = time.monotonic()
        try:
            stack.enter_context(launched(args, s.cwd, env, s.log_file(text)))
        except AssertionError as exc:
            stack.close()
            s.fail(c, text, str(exc))
            return False
        self.launches.append(f"{time.monotonic() - t0:5.1f} s to ready: {text}")
        self.stack, self.args, self.unit, self.command = stack, tuple(args), unit, text
        return True

    def node(self, s: Session, c: Command, text: str, job: Background) -> None:
        self.replace(s, c)
        self.stack = contextlib.ExitStack()
        self.stack.callback(_stopped, job)
        self.unit, self.command = (c.path, c.unit), text

    def replace(self, s: Session, c: Command) -> None:
        problem = self.stop()
        if problem:
            s.fail(c, c.text, f"the graph before it: {problem}")

    def ensure(self, s: Session, c: Command) -> None:
        """A graph for a command that needs one: the one its unit launched, else a running one like the default (the
        simulated rig, its exciter armed), else :data:`DEFAULT_GRAPH` launched."""
        own = self.unit == (c.path, c.unit) and self.args is not None
        like_default = self.args is not None and not {"simulated:=false", "arm_exciter:=false"} & set(self.args)
        if self.stack is not None and (own or like_default):
            return
        self.launch(s, c, DEFAULT_GRAPH, s.env)


def _stopped(job: Background) -> None:
    code = job.stop()
    if code != 0:
        raise AssertionError(f"ended with {code} at Ctrl-C:\n{job.output()[-2000:]}")


@dataclass(frozen=True)
class RosEnv:
    """The docs' ROS commands' environment and the test's ROS domain in it (held while the test runs)."""

    env: dict[str, str]
    domain: int


@pytest.fixture
def ros_env(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RosEnv]:
    """The environment of the docs' ROS commands: the docs' set-up (``.venv`` on PATH and on the ament prefix path)
    in a ROS domain of the test's own, kept on this host; at the end the ``ros2`` daemon of that domain stopped."""
    from pantomon_ros.graph.dds import DomainLock

    lock = DomainLock()
    env = base_env(tmp_path_factory.mktemp("ros_env"))
    prefix = str(VENV_BIN.parent)
    if prefix not in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        env["AMENT_PREFIX_PATH"] = os.pathsep.join(p for p in (prefix, env.get("AMENT_PREFIX_PATH", "")) if p)
    env["ROS_DOMAIN_ID"] = str(lock.domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    try:
        yield RosEnv(env, lock.domain_id)
    finally:
        if shutil.which("ros2", path=env["PATH"]):
            subprocess.run(["ros2", "daemon", "stop"], env=env, capture_output=True, timeout=60)
        lock.release()


@pytest.fixture
def running() -> Iterator[Running]:
    """What the test runs in its domain, all of it ended at the test's end (other tests, and a demo in a domain of
    its process id, must not meet it)."""
    r = Running()
    try:
        yield r
    finally:
        problem = r.stop()
        print("\n".join(r.launches))
        assert problem is None, problem


def _ros_unit(s: Session, group: list[Command], running: Running) -> None:
    for k, c in enumerate(group):
        for text in filled(c.text, s.domain):
            env = s.env_with(c.exports)
            t0 = time.monotonic()
            if LONG_RUNNING.match(text) and not text.startswith("pantomon record ") and text in running.verified \
                    and not _used_later(group[k + 1:]):
                s.ran.append(f"{0.0:6.1f} s  {text}  (ran and was ready earlier; nothing after it uses it)")
                continue
            if OWN_GRAPH.match(text):
                running.replace(s, c)
            if text.startswith("ros2 launch "):
                words = shlex.split(text)
                if words[2:4] != ["pantomon_ros", "rig.launch.py"]:
                    s.fail(c, text, "a launch file this test does not know")
                elif running.launch(s, c, words[4:], env):
                    running.verified.add(text)
            elif NEEDS_GRAPH.match(text):
                running.ensure(s, c)
            if not LONG_RUNNING.match(text):
                done = subprocess.run(["bash", "-c", text], cwd=s.cwd, env=env, capture_output=True, text=True,
                                      timeout=COMMAND_TIMEOUT_S, stdin=subprocess.DEVNULL, preexec_fn=_default_sigint)
                if done.returncode != 0:
                    s.fail(c, text, f"exit {done.returncode}: {_last_lines(done.stderr or done.stdout)}")
                elif c.shown is not None:  # as a terminal shows it: ros2 param set says a refusal on stderr
                    s.compare(c, text, c.shown, _without_waiting(done.stdout + done.stderr))
            elif text.startswith("ros2 run "):
                job = start(["bash", "-c", f"exec {text}"], s.cwd, env, s.log_file(text))
                running.node(s, c, text, job)
                if not job.wait_for(r"\]: ready"):
                    s.fail(c, text, f"never said it was ready:\n{job.output()[-2000:]}")
                else:
                    running.verified.add(text)
            elif text.startswith("pantomon record "):
                job = start(["bash", "-c", f"exec {text}"], s.cwd, env, s.log_file(text))
                _record(s, c, text, job, recorded_later=bool(group[k + 1:]))
            s.ran.append(f"{time.monotonic() - t0:6.1f} s  {text}")


def _without_waiting(output: str) -> str:
    """A ``ros2`` command's output without the line it prints while the service it calls is not discovered yet
    (how long that takes varies from run to run)."""
    return "".join(line for line in output.splitlines(keepends=True)
                   if line.strip() != "waiting for service to become available...")


def _used_later(later: Sequence[Command]) -> bool:
    """Whether the commands after a long-running one in its unit use it: any but another launch or node."""
    return bool(later) and not re.match(r"ros2 (launch|run) ", later[0].text)


def _record(s: Session, c: Command, text: str, job: Background, recorded_later: bool) -> None:
    """`pantomon record` as the docs run it: connected to the graph; when a later command of its block reads what it
    wrote, a test started and aborted once recorded (a whole test takes 83 s at the launch's real time; the bag of an
    aborted one is judged too, UNKNOWN; tests/ros/test_record_ros.py records whole ones); then Ctrl-C."""
    if not job.wait_for(r"connected to /pantomon/test_events") or not job.wait_for(r"receiving /pantograph/accel/head"):
        s.fail(c, text, f"never connected to the graph:\n{job.output()[-2000:]}")
    elif recorded_later:
        started = s.shell("ros2 service call /exciter/start std_srvs/srv/Trigger", timeout_s=60.0)
        test = re.search(r"started test (\S+?)'", started.stdout)
        if test is None:
            s.fail(c, text, f"the test to record did not start: {started.stdout[-500:]}")
        else:
            job.wait_for(rf"test {re.escape(test.group(1))}: start", 30.0)
            s.shell("ros2 service call /exciter/abort std_srvs/srv/Trigger", timeout_s=60.0)
            if not job.wait_for(rf"test {re.escape(test.group(1))}: abort", 60.0):
                s.fail(c, text, f"the recorded test's abort never came:\n{job.output()[-2000:]}")
    try:
        _stopped(job)
    except AssertionError as exc:
        s.fail(c, text, str(exc))
    if recorded_later and "wrote " not in job.output():
        s.fail(c, text, f"wrote no bag:\n{job.output()[-2000:]}")


@pytest.mark.ros
@pytest.mark.parametrize("path", ROS_FILES, ids=[str(p.relative_to(REPO)) for p in ROS_FILES])
def test_documented_ros_commands(path: Path, tmp_path: Path, ros_env: RosEnv, running: Running) -> None:
    """The file's commands that need the ROS 2 command line or a live graph, run in order against the graphs they
    launch (or :data:`DEFAULT_GRAPH`), their output compared where the docs show it."""
    if shutil.which("ros2", path=ros_env.env["PATH"]) is None:
        pytest.skip("the ROS 2 command line (`ros2`) is not on PATH: a ROS 2 Jazzy install, or ros2cli and launch "
                    "installed into .venv")
    s = Session(tmp_path, workdir(tmp_path), dict(ros_env.env), domain=ros_env.domain)
    run_units(s, path, lambda s, group: _ros_unit(s, group, running), ros=True)
    print("\n".join(s.ran))
    if s.failures:
        pytest.fail("\n".join(["the docs and what the commands do differ:", *s.failures]), pytrace=False)


# --- the collection itself -----------------------------------------------------------------------------------------

def test_every_exclusion_and_placeholder_is_used() -> None:
    """An exclusion or placeholder nothing in the docs needs any more is removed, not kept."""
    commands = all_commands()
    for e in EXCLUDED:
        assert any(e.matches(c) for c in commands), f"EXCLUDED matches no command: {e}"
    texts = [c.text for c in commands if not excluded(c)]
    for fill in PLACEHOLDERS:
        assert any(re.search(fill.pattern, t) for t in texts), f"PLACEHOLDERS: nothing uses {fill.pattern}"
