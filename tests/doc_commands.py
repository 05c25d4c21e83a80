"""The commands the documentation shows, collected from README.md and docs/*.md, and the output it shows for them.

A Markdown file is read as units that run in order, one after another: a code block, a paragraph or a table row.
In a shell code block (```bash) every line that starts with ``pantomon`` or ``ros2`` is a command (a ``for`` loop
around one is one command, ``export`` lines before it are its environment); in prose and tables every inline code
span that does is one. A code block without a language is output: after a ``$ COMMAND`` line, that command's; a
``usage: pantomon VERB`` block, ``pantomon VERB --help``'s; otherwise, when the paragraph just before it ends with a
colon, the output of the last command that paragraph names. A line ``...`` in shown output stands for any lines.

An inline span naming only a verb and option names (``pantomon analyse --db``, ``ros2 param set``) is a reference to
them, not a command: it is checked that they exist. Everything else is a command to run.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
DOCS = (REPO / "README.md", *sorted((REPO / "docs").glob("*.md")))
TOOLS = ("pantomon", "ros2")
SHELL_LANGUAGES = ("bash", "sh", "shell", "console")
FENCE = re.compile(r"^```(\S*)\s*$")
SPAN = re.compile(r"`([^`]+)`")
ELLIPSIS = "..."
SUBVERBS = ("store",)
"""The verbs whose first argument is a step of their own (``pantomon store check``)."""
VERB_MESSAGE = re.compile(r"pantomon(?: [A-Za-z]+)*:(?:\s|$)")
"""A line a verb prints, quoted in prose (``pantomon analyse: 40 bags to be judged ...``): output, not a command."""


@dataclass(frozen=True)
class Shown:
    """Output the docs show for a command: its lines, where they start, and whether they are ``--help`` output
    (compared exactly) or a command's (compared with the variable fields masked, ``...`` for any lines)."""

    lines: tuple[str, ...]
    line: int
    is_help: bool = False


@dataclass
class Command:
    """One command of the docs: where it is, as written (one logical line, its comment removed), the unit it runs in
    and that unit's earlier ``export`` lines and other shell lines, whether it is an inline span, and what output the
    docs show for it."""

    path: str
    line: int
    text: str
    unit: int
    inline: bool
    exports: tuple[str, ...] = ()
    before: tuple[str, ...] = ()
    shown: Shown | None = None
    block_lines: tuple[str, ...] = field(default=(), repr=False)
    exit_code: int = 0
    """The exit code the docs give it: a table row's ``exit N`` (the bad-input tables), else 0."""

    @property
    def where(self) -> str:
        return f"{self.path}:{self.line}"

    @property
    def words(self) -> list[str]:
        return self.text.split()

    @property
    def tool(self) -> str:
        m = re.search(r"(?:^|;\s*do\s+|;\s*)(pantomon|ros2)\b", self.text)
        return m.group(1) if m else ""

    @property
    def is_reference(self) -> bool:
        """An inline span of a verb (and sub-verb) and option names only, with no output shown for it."""
        if not self.inline or self.shown is not None:
            return False
        words = self.words
        if words[0] == "pantomon":  # the verb (and its step: ``pantomon store check``), then option names only
            names = [w for w in words[1:3] if not w.startswith("-")]
            return (all(w.startswith("-") for w in words[1 + len(names):])
                    and all(re.fullmatch(r"[a-z][a-z-]*", w) is not None for w in names)
                    and (len(names) < 2 or words[1] in SUBVERBS))
        # ``ros2 run PKG EXECUTABLE`` and ``ros2 launch PKG FILE`` name what they run: commands
        return words[0] == "ros2" and all(re.fullmatch(r"[a-z_]+", w) for w in words[1:]) and not (
            len(words) > 2 and words[1] in ("run", "launch"))


def _logical_lines(body: list[str], first: int) -> list[tuple[int, str]]:
    """A shell block's lines: continuations joined, comments and blank lines dropped, a ``$`` prompt removed, a
    ``for``/``while`` loop joined into one line."""
    out: list[tuple[int, str]] = []
    pending = ""
    start = loop_start = first
    loop: list[str] = []
    for k, raw in enumerate(body):
        line = raw.rstrip()
        if not pending:
            start = first + k
        if line.endswith("\\"):
            pending += line[:-1].strip() + " "
            continue
        line = (pending + line.strip()).strip()
        pending = ""
        line = re.sub(r"^\$\s+", "", line)
        line = re.sub(r"\s+#.*$", "", line)
        if not line or line.startswith("#"):
            continue
        if loop or re.match(r"(for|while)\s", line):
            if not loop:
                loop_start = start
            loop.append(line)
            if line == "done" or line.endswith("; done"):
                joined = "; ".join(loop[:-1]) + "; done" if loop[-1] == "done" else "; ".join(loop)
                out.append((loop_start, " ".join(joined.replace("do;", "do").split())))
                loop = []
            continue
        out.append((start, line))
    return out


def _is_command(text: str) -> bool:
    if VERB_MESSAGE.match(text):
        return False
    return re.match(r"(pantomon|ros2)(\s|$)", text) is not None or (
        re.match(r"(for|while)\s", text) is not None and re.search(r"\bdo\s+(pantomon|ros2)\s", text) is not None)


def collect(path: Path, root: Path = REPO) -> list[Command]:
    """Every command of one Markdown file, in the order of the file (``path`` named relative to ``root``)."""
    rel = str(path.relative_to(root))
    lines = path.read_text(encoding="utf-8").splitlines()
    commands: list[Command] = []
    unit = 0
    paragraph: list[tuple[int, str]] = []
    last_paragraph: list[Command] = []
    last_paragraph_colon = False

    def flush() -> None:
        nonlocal unit, paragraph, last_paragraph, last_paragraph_colon
        if not paragraph:
            return
        unit += 1
        text = "\n".join(line for _, line in paragraph)
        first = paragraph[0][0]
        found = []
        row = text.lstrip().startswith("|")
        exit_code = re.search(r"\|\s*exit (\d+)\b", text) if row else None
        for m in SPAN.finditer(text):
            span = " ".join(m.group(1).split())
            if row:  # a pipe in a table's cell is written \|
                span = span.replace("\\|", "|")
            if _is_command(span):
                found.append(Command(rel, first + text.count("\n", 0, m.start()), span, unit, inline=True,
                                     exit_code=int(exit_code.group(1)) if exit_code else 0))
        commands.extend(found)
        last_paragraph = found
        last_paragraph_colon = text.rstrip().endswith(":")
        paragraph = []

    i = 0
    while i < len(lines):
        line = lines[i]
        fence = FENCE.match(line)
        if fence:
            flush()
            j = i + 1
            while j < len(lines) and not lines[j].startswith("```"):
                j += 1
            body = lines[i + 1:j]
            language = fence.group(1)
            if language in SHELL_LANGUAGES:
                unit += 1
                exports: list[str] = []
                before: list[str] = []
                for n, text in _logical_lines(body, i + 2):
                    if _is_command(text):
                        commands.append(Command(rel, n, text, unit, inline=False, exports=tuple(exports),
                                                before=tuple(before), block_lines=tuple(body)))
                    elif text.startswith("export "):
                        exports.append(text)
                    else:
                        before.append(text)
            elif not language and body:
                if body[0].startswith(("$ ", "usage: pantomon ")):
                    unit += 1
                _attach_output(commands, rel, body, i + 2, unit, last_paragraph if last_paragraph_colon else [])
            last_paragraph, last_paragraph_colon = [], False
            i = j + 1
            continue
        if not line.strip():
            flush()
        elif line.lstrip().startswith("|"):
            flush()
            paragraph = [(i + 1, line)]
            flush()
        else:
            paragraph.append((i + 1, line))
        i += 1
    flush()
    return commands


def _attach_output(commands: list[Command], rel: str, body: list[str], first: int, unit: int,
                   before: list[Command]) -> None:
    """The output a plain code block shows, given to its command (a new one for ``$ COMMAND`` lines)."""
    if body[0].startswith("$ "):
        k = 0
        while k < len(body):
            text = body[k][2:].strip()
            n = first + k
            k += 1
            out: list[str] = []
            while k < len(body) and not body[k].startswith("$ "):
                out.append(body[k])
                k += 1
            commands.append(Command(rel, n, text, unit, inline=False, shown=Shown(tuple(out), n + 1)))
        return
    usage = re.match(r"usage: pantomon (\w+)", body[0])
    if usage:
        commands.append(Command(rel, first, f"pantomon {usage.group(1)} --help", unit, inline=False,
                                shown=Shown(tuple(body), first, is_help=True)))
        return
    if before:
        before[-1].shown = Shown(tuple(body), first)


def all_commands() -> list[Command]:
    return [c for path in DOCS for c in collect(path)]


# --- comparing output ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Varies:
    """A field of a command's output that legitimately differs from run to run, masked before the comparison."""

    pattern: str
    mask: str
    why: str


def masked(text: str, varies: tuple[Varies, ...]) -> str:
    for v in varies:
        text = re.sub(v.pattern, v.mask, text)
    return text


def mismatch(shown: Shown, actual: str, varies: tuple[Varies, ...] = ()) -> str | None:
    """None when ``actual`` is what the docs show, else a description of the first difference. ``--help`` output must
    be equal line for line (trailing spaces aside). Other output: each run of shown lines between ``...`` lines must
    appear in the output in order, consecutively; the first at the output's start unless the docs begin with
    ``...``, the last at its end unless they end with it; the ``varies`` fields masked on both sides."""
    got = [line.rstrip() for line in actual.rstrip("\n").splitlines()]
    want = [line.rstrip() for line in shown.lines]
    if shown.is_help:
        if got == want:
            return None
        k = next((k for k, (a, b) in enumerate(zip(got, want, strict=False)) if a != b), min(len(got), len(want)))
        docs = want[k] if k < len(want) else "(nothing)"
        prints = got[k] if k < len(got) else "(nothing)"
        return (f"line {k + 1} of the --help output differs: the docs (line {shown.line + k}) show {docs!r}, the "
                f"command prints {prints!r}")
    got = [masked(line, varies) for line in got]
    chunks: list[list[str]] = [[]]
    for line in want:
        if line.strip() == ELLIPSIS:
            chunks.append([])
        else:
            chunks[-1].append(masked(line, varies))
    anchored_start = bool(want) and want[0].strip() != ELLIPSIS
    anchored_end = bool(want) and want[-1].strip() != ELLIPSIS
    pos = 0
    for c, chunk in enumerate(chunks):
        if not chunk:
            continue
        last = c == len(chunks) - 1
        starts = [pos] if c == 0 and anchored_start else range(pos, len(got) - len(chunk) + 1)
        found = next((s for s in starts if got[s:s + len(chunk)] == chunk
                      and (not (last and anchored_end) or s + len(chunk) == len(got))), None)
        if found is None:
            return _closest(chunk, got[pos:])
        pos = found + len(chunk)
    return None


def _closest(chunk: list[str], got: list[str]) -> str:
    """The first shown line of ``chunk`` that the output lacks, beside the output line most like it."""
    import difflib

    for line in chunk:
        if line not in got:
            near = difflib.get_close_matches(line, got, n=1, cutoff=0.0)
            return f"the docs show {line!r}; the nearest line the command prints is {near[0] if near else '(none)'!r}"
    return "the docs' lines appear, but not together and in this order: " + " / ".join(chunk[:3])


VARIES = (  # the fields of the live graph's output that differ from run to run; everything else is compared
    Varies(r"test-\d{8}T\d{6}-\d{4}", "test-<id>", "a live test's id holds the date and time of its start"),
    Varies(r"ROS domain \d+", "ROS domain <id>", "the demo's domain comes from its process id"),
    Varies(r"firm after [\d.]+ s of response, published [\d.]+ s before",
           "firm after <s> s of response, published <s> s before",
           "live, the judge looks at the newest window it can reach: when the firm verdict comes depends on the CPU "
           "it gets"),
    Varies(r"verdict [\d.]+ s after the test's end reached the judge", "verdict <s> s after the test's end reached "
           "the judge", "a latency"),
    Varies(r"done in [\d.]+ s", "done in <s> s", "a wall-clock time"),
    Varies(r"the plant published \d+ samples", "the plant published <n> samples",
           "the plant publishes from its start, before and between the tests, for as long as the graph runs"),
)
