"""The collection of the docs' commands and the comparison of their output (``tests/doc_commands.py``), on a
document written for it: what is a command, a reference, a unit and shown output, and which differences in output
count."""

from __future__ import annotations

import re
from pathlib import Path

from doc_commands import REPO, VARIES, Shown, collect, mismatch

DOC = '''# A page

Run `pantomon modal` to print the modes:

```
mode  pole
   1  -1.0861
```

The option `pantomon analyse --db` and the tool `ros2 param set` are named; `pantomon simulate --out a.bag --noise
0.02` is a command, and so is `ros2 run pantomon_ros exciter`.

| task | command |
|---|---|
| judge | `pantomon analyse a.bag` |
| keep | `pantomon analyse a.bag --db f.db` |

```bash
export ROS_DOMAIN_ID=7
ros2 launch pantomon_ros rig.launch.py \\
    fault:=dashpot_leak=0.9   # a comment
# a comment line
for n in a b; do
    ros2 security create_enclave ks /p/$n
done
cd ~/ws
ros2 run pantomon_ros exciter --version
```

```
$ pantomon analyse bags/
bags/healthy: HEALTHY
...
bag  verdict
```

```
usage: pantomon history [-h] --db PATH
```
'''


def test_commands_references_units_and_shown_output_are_collected(tmp_path: Path) -> None:
    (tmp_path / "page.md").write_text(DOC)
    found = collect(tmp_path / "page.md", root=tmp_path)
    assert [(c.line, c.text) for c in found] == [
        (3, "pantomon modal"),
        (10, "pantomon analyse --db"),
        (10, "ros2 param set"),
        (10, "pantomon simulate --out a.bag --noise 0.02"),
        (11, "ros2 run pantomon_ros exciter"),
        (15, "pantomon analyse a.bag"),
        (16, "pantomon analyse a.bag --db f.db"),
        (20, "ros2 launch pantomon_ros rig.launch.py fault:=dashpot_leak=0.9"),
        (23, "for n in a b; do ros2 security create_enclave ks /p/$n; done"),
        (27, "ros2 run pantomon_ros exciter --version"),
        (31, "pantomon analyse bags/"),
        (38, "pantomon history --help"),
    ]
    by_text = {c.text: c for c in found}
    assert [c.text for c in found if c.is_reference] == ["pantomon analyse --db", "ros2 param set"]
    # a paragraph is one unit, each table row another, a code block another
    units = [c.unit for c in found]
    assert units[1] == units[2] == units[3] == units[4] != units[5] != units[6] != units[7]
    assert units[7] == units[8] == units[9] != units[10] != units[11]
    launch = by_text["ros2 launch pantomon_ros rig.launch.py fault:=dashpot_leak=0.9"]
    assert launch.exports == ("export ROS_DOMAIN_ID=7",)
    assert by_text["ros2 run pantomon_ros exciter --version"].before == ("cd ~/ws",)
    modal = by_text["pantomon modal"].shown
    assert modal == Shown(("mode  pole", "   1  -1.0861"), 6)
    analysed = by_text["pantomon analyse bags/"].shown
    assert analysed is not None and analysed.lines == ("bags/healthy: HEALTHY", "...", "bag  verdict")
    usage = by_text["pantomon history --help"].shown
    assert usage is not None and usage.is_help and usage.lines == ("usage: pantomon history [-h] --db PATH",)


def _readme_demo() -> Shown:
    (shown,) = [c.shown for c in collect(REPO / "README.md") if c.text == "pantomon demo" and c.shown is not None]
    return shown


def test_output_that_only_varies_where_runs_differ_matches() -> None:
    shown = _readme_demo()
    printed = "\n".join(shown.lines)
    assert mismatch(shown, printed, VARIES) is None
    test_id = re.search(r"test-\d{8}T\d{6}-\d{4}", printed)
    domain = re.search(r"ROS domain \d+", printed)
    wall = re.search(r"done in [\d.]+ s", printed)
    assert test_id and domain and wall, printed
    other_run = (printed.replace(test_id.group(0), "test-20270101T000000-0042")
                 .replace(domain.group(0), "ROS domain 113").replace(wall.group(0), "done in 131.2 s"))
    assert other_run != printed
    assert mismatch(shown, other_run, VARIES) is None


def test_a_verdict_or_a_figure_that_differs_does_not_match() -> None:
    shown = _readme_demo()
    printed = "\n".join(shown.lines)
    for old, new in (("dashpot_leak 90.0 % +- 0.4 %", "dashpot_leak 90.0 % +- 0.5 %"), ("HEALTHY", "DEGRADED"),
                     ("samples lost: exciter 0", "samples lost: exciter 3"), ("threshold 2.91", "threshold 2.94")):
        assert old in printed
        problem = mismatch(shown, printed.replace(old, new, 1), VARIES)
        assert problem is not None and new.split()[-1] in problem, (old, problem)


def test_an_ellipsis_stands_for_any_lines_and_nothing_else() -> None:
    shown = Shown(("a", "...", "c 1.0", "d", "...", "z"), 1)
    assert mismatch(shown, "a\nb\nb\nc 1.0\nd\ne\nz\n") is None
    assert mismatch(shown, "a\nc 1.0\nd\nz") is None
    assert mismatch(shown, "a\nc 1.0\nx\nd\nz") is not None  # the lines between two ellipses stay together
    assert mismatch(shown, "x\na\nc 1.0\nd\nz") is not None  # the docs start with "a", not with "..."
    assert mismatch(shown, "a\nc 1.0\nd\nz\nmore") is not None  # nor end with "..."
    assert mismatch(shown, "a\nc 1.1\nd\nz") is not None


def test_help_output_must_be_equal_line_for_line() -> None:
    shown = Shown(("usage: pantomon x [-h]", "", "options:", "  -h, --help  show"), 1, is_help=True)
    assert mismatch(shown, "usage: pantomon x [-h]\n\noptions:\n  -h, --help  show\n") is None
    longer = mismatch(shown, "usage: pantomon x [-h]\n\noptions:\n  -h, --help  show\n  --new  an option\n")
    assert longer is not None and "--new" in longer
